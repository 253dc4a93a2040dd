"""Reflection of the order-N PML against a model three times as large (the hex8 comparison of
docs/soil_pml.md, "Reflection", on spectral elements).

Half-space Cs = 200, Cp = 400 m/s, rho 1900, undamped; a vertical Ricker force at the surface
on the symmetry axis; quarter models (symmetry planes x = 0 and y = 0) of edge 20 m with a
5 m absorbing layer, and a 60 m reference whose own reflections return after the record
(0.3 s); receivers 2 m inside the layer's inner edge: axis (13, 0, 0), corner (13, 13, 0),
deep (3, 3, -13). Error = max_t |u - u_ref| / max_t |u_ref| over all components, per receiver,
in % of the peak. Every model is order N, element size h, float32, its own automatic step;
the reference has the damping layer (its reflections arrive after the record). All models
run at one step, the smallest of their automatic ones.

    python benchmarks/sem_pml_reflection.py --order 4 --h 2 --f0 20 9 \\
        --variants pml "pml,pml_sem_stiffness_xi=0.35" damping

Writes benchmarks/results/sem_pml_reflection.json (atomic) after every model.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

RECEIVERS = [[13.0, 0.0, 0.0], [13.0, 13.0, 0.0], [3.0, 3.0, -13.0]]
NAMES = ("axis", "corner", "deep")


def _spec(text: str):
    """'pml' / 'damping' / 'none', then ``key=value`` pairs of ``[absorbing]``."""
    from vtts_jax.soil.boundary.spec import AbsorbingSpec

    kind, *pairs = text.split(",")
    keys = {k: float(v) for k, v in (p.split("=") for p in pairs)}
    if kind == "none":
        return AbsorbingSpec(enabled=False)
    return AbsorbingSpec(kind=kind, **keys)


def _sem(order: int, h: float, size: float):
    from vtts_jax.soil.fem.sem_extruded import ExtrudedSem
    from vtts_jax.soil.mesh.types import ExtrudedMesh, box_mesh

    b = box_mesh(size, size, size, h, y_min=0.0)
    m = ExtrudedMesh(b.section_nodes, b.section_quads, b.section_material, b.x_nodes,
                     b.material_names, symmetric_y0=True, node_sets=b.node_sets)
    return ExtrudedSem.from_extruded(m, order)


def _setup(sem, spec, dt="auto"):
    from vtts_jax.soil.fem.materials import MaterialTable
    from vtts_jax.soil.run_config import SolverTable, TimeTable
    from vtts_jax.soil.solver.model_setup import setup

    mat = MaterialTable.from_velocities(("soil",), [400.0], [200.0], [1900.0], [0.0])
    return setup(sem, mat, SolverTable(symmetry_x0=True), TimeTable(dt=dt), absorbing=spec)


def run_model(order: int, h: float, size: float, spec, f0: float, t_end: float, dt):
    import numpy as np

    from vtts_jax.soil.mesh.receivers import locate_points
    from vtts_jax.soil.solver.solve import solve
    from vtts_jax.soil.sources.loads import PointLoad, Ricker

    sem = _sem(order, h, size)
    t0 = time.perf_counter()
    problem, info = _setup(sem, spec, dt)
    # a quarter of the force: the quarter model's symmetry planes pass through it
    load = PointLoad(sem, (0.0, 0.0, 0.0), "z", Ricker(-2.5e3, f0))
    rec = locate_points(sem, np.asarray(RECEIVERS))
    n_steps = int(np.ceil(t_end / info.dt))
    res = solve(problem, info.arrays, load, rec, n_steps)
    u = np.asarray(res.displacement)
    return u, {"dt_s": info.dt, "n_steps": n_steps, "dofs": sem.n_dofs,
                  "wall_s": time.perf_counter() - t0}


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--order", type=int, default=4)
    ap.add_argument("--h", type=float, default=2.0)
    ap.add_argument("--f0", type=float, nargs="+", default=[20.0, 9.0])
    ap.add_argument("--t-end", type=float, default=0.3)
    ap.add_argument("--variants", nargs="+", default=["pml", "damping"])
    ap.add_argument("--out", default="benchmarks/results/sem_pml_reflection.json")
    args = ap.parse_args(argv)
    import numpy as np

    from vtts_jax.io import write_json

    out_path = Path(args.out)
    out = json.loads(out_path.read_text()) if out_path.exists() else {"runs": []}
    # one step for every model, the smallest of their automatic ones: the leapfrog's phase
    # error is then the same in all of them and drops out of the comparison
    small = _sem(args.order, args.h, 20.0)
    dt = min([_setup(small, _spec(v))[1].dt for v in args.variants]
             + [_setup(_sem(args.order, args.h, 60.0), _spec("damping"))[1].dt])
    for f0 in args.f0:
        ref, meta = run_model(args.order, args.h, 60.0, _spec("damping"), f0, args.t_end, dt)
        print(f"N={args.order} h={args.h} f0={f0}: reference 60 m, {meta['dofs']} dofs, "
              f"dt {meta['dt_s']:.3g} s, {meta['wall_s']:.0f} s", flush=True)
        for v in args.variants:
            u, meta = run_model(args.order, args.h, 20.0, _spec(v), f0, args.t_end, dt)
            err = [float(np.abs(u[i] - ref[i]).max() / np.abs(ref[i]).max())
                   for i in range(len(RECEIVERS))]
            row = {"order": args.order, "h_m": args.h, "f0_hz": f0, "variant": v,
                   "error_of_peak": dict(zip(NAMES, err, strict=True)), **meta}
            spec = _spec(v)
            if spec.enabled and spec.kind == "pml":
                pspec = spec.pml_spec(args.order)
                row["order_n_alpha_hz"] = pspec.alpha_hz
                row["order_n_stabilising_xi"] = pspec.stiffness_xi
            print(f"  {v}: " + " / ".join(f"{100 * e:.2f}" for e in err)
                  + f" % (axis / corner / deep), dt {meta['dt_s']:.3g} s", flush=True)
            out["runs"] = [r for r in out["runs"] if not (
                r["order"] == args.order and r["h_m"] == args.h and r["f0_hz"] == f0
                and r["variant"] == v)] + [row]
            write_json(out_path, out)
    return out


if __name__ == "__main__":
    main()
