"""Long-run stability of the PML on order-N spectral elements: noise-seeded energy histories.

A quarter box (symmetry planes x = 0 and y = 0; PML and dashpots on x_max, y_max, z_min)
of one soil, order N, element size h, is seeded with a random displacement in every free dof
(every mode, the grid-scale ones included) and run unloaded; the energy
(1/2 v^T M v + 1/2 u^T K u) over the initial one is printed every chunk. A growing layer shows
as a rising tail (docs/soil_pml.md, "Order N"). Each variant is a set of ``[absorbing]`` keys
on top of ``kind = "pml"`` (``key=value`` pairs joined by ``,``; "default" for none).

    python benchmarks/sem_pml_stability.py --order 4 --h 2 --size 14 --steps 20000 \\
        --variants default "pml_sem_alpha_hz=10" "pml_sem_stiffness_xi=0.35"

Writes benchmarks/results/sem_pml_stability.json (atomic) after every variant.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path


def _variant(text: str) -> dict:
    if text == "default":
        return {}
    out = {}
    for item in text.split(","):
        key, value = item.split("=")
        out[key.strip()] = float(value)
    return out


def run_variant(order: int, h: float, size: float, cp: float, cs: float, keys: dict,
                steps: int, chunk: int, seed: int, thickness: float,
                length_x: float | None = None, damping: float = 0.0) -> dict:
    import jax
    import jax.numpy as jnp
    import numpy as np

    from vtts_jax.soil.boundary.sem_pml import low_frequency_stretch
    from vtts_jax.soil.boundary.spec import AbsorbingSpec
    from vtts_jax.soil.fem.materials import MaterialTable
    from vtts_jax.soil.fem.sem_extruded import ExtrudedSem
    from vtts_jax.soil.mesh.types import ExtrudedMesh, box_mesh
    from vtts_jax.soil.run_config import SolverTable
    from vtts_jax.soil.solver.explicit import State
    from vtts_jax.soil.solver.model_setup import setup

    length_x = size if length_x is None else length_x
    b = box_mesh(length_x, size, size, h, y_min=0.0)
    m = ExtrudedMesh(b.section_nodes, b.section_quads, b.section_material, b.x_nodes,
                     b.material_names, symmetric_y0=True, node_sets=b.node_sets)
    # order 1: the hex8 model itself (its PML, for comparison)
    sem = m if order == 1 else ExtrudedSem.from_extruded(m, order)
    mat = MaterialTable.from_velocities(("soil",), [cp], [cs], [1900.0], [damping])
    spec = AbsorbingSpec(kind="pml", thickness=thickness, **keys)
    problem, info = setup(sem, mat, SolverTable(symmetry_x0=True), absorbing=spec)
    arrays = info.arrays
    rng = np.random.default_rng(seed)
    u0 = jnp.asarray(1e-6 * rng.standard_normal(sem.field_shape), info.dtype) * info.mask
    state = State(u0, jnp.zeros_like(u0), problem.zero_state().memory)

    def energy(s):
        ku = info.internal_force(s.u, arrays.ke)
        return 0.5 * jnp.sum(s.u * ku) + 0.5 * jnp.sum(arrays.mass[None] * s.v * s.v)

    @jax.jit
    def advance(s, n0):
        def body(c, n):
            return problem.step(arrays, None, None, c, n)[0], None

        s = jax.lax.scan(body, s, n0 + jnp.arange(chunk))[0]
        return s, energy(s)

    e0 = float(energy(state))
    hist = []
    t0 = time.perf_counter()
    for k in range(steps // chunk):
        state, e = advance(state, jnp.asarray(k * chunk))
        hist.append(float(e) / e0)
        if not np.isfinite(hist[-1]) or hist[-1] > 1e6:
            break
    tail = hist[-3:]
    grows = (not np.all(np.isfinite(hist))) or (len(hist) >= 3 and tail[-1] > tail[0])
    pspec = spec.pml_spec(order)
    cp_q = np.full(sem.n_section_elements, cp)
    stretch = low_frequency_stretch(pspec, info.pml.geom, cp_q)[0] if order > 1 else None
    return {"low_frequency_stretch": stretch, "order": order, "h_m": h, "size_m": size,
            "length_x_m": length_x,
            "alpha_hz": pspec.alpha_hz, "stabilising_xi": pspec.stiffness_xi,
            "damping_ratio": damping, "cp": cp, "cs": cs, "keys": keys,
            "thickness_m": thickness, "dt_s": info.dt, "dt_stable_s": info.dt_stable,
            "dt_undamped_s": info.dt_undamped, "steps": chunk * len(hist), "chunk": chunk,
            "energy_over_initial": hist, "grows": bool(grows),
            "wall_s": time.perf_counter() - t0, "pml_elements": info.pml.geom.n_pml_elements}


def main(argv: list[str] | None = None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--order", type=int, default=4)
    ap.add_argument("--h", type=float, default=2.0, help="element size [m]")
    ap.add_argument("--size", type=float, default=14.0, help="box edge [m]")
    ap.add_argument("--thickness", type=float, default=5.0, help="PML thickness [m]")
    ap.add_argument("--cp", type=float, default=500.0)
    ap.add_argument("--cs", type=float, default=250.0)
    ap.add_argument("--length-x", type=float, default=None,
                    help="box length along x [m] (default --size): a long edge of two layers")
    ap.add_argument("--beyond-stable-stretch", action="store_true",
                    help="run layers whose d_0 / alpha is above the set-up's bound "
                         "(sem_pml.STABLE_SEM_STRETCH) instead of refusing them")
    ap.add_argument("--damping", type=float, default=0.0,
                    help="the soil's damping ratio (Rayleigh, the solver's defaults)")
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--chunk", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--variants", nargs="+", default=["default"])
    ap.add_argument("--out", default="benchmarks/results/sem_pml_stability.json")
    args = ap.parse_args(argv)
    from vtts_jax.io import write_json

    if args.beyond_stable_stretch:
        import vtts_jax.soil.solver.sem_setup as sem_setup

        sem_setup.STABLE_SEM_STRETCH = float("inf")

    out_path = Path(args.out)
    results = json.loads(out_path.read_text()) if out_path.exists() else []
    for v in args.variants:
        r = run_variant(args.order, args.h, args.size, args.cp, args.cs, _variant(v),
                        args.steps, args.chunk, args.seed, args.thickness,
                        args.length_x, args.damping)
        r["variant"] = v
        hist = r["energy_over_initial"]
        print(f"N={r['order']} h={r['h_m']} size={r['size_m']} x={r['length_x_m']}"
              f" xi={r['damping_ratio']} d0/alpha={r['low_frequency_stretch']}"
              f" cp={r['cp']} cs={r['cs']}"
              f" {v}: dt {r['dt_s']:.3g} s (undamped {r['dt_undamped_s']:.3g}), energy "
              + " ".join(f"{e:.2g}" for e in hist[:: max(1, len(hist) // 10)])
              + f" last {hist[-1]:.2g} -> {'GROWS' if r['grows'] else 'decays'}"
              f" ({r['wall_s']:.0f} s)", flush=True)
        results = [x for x in results if not (
            x.get("variant") == v and x.get("order") == r["order"] and x.get("h_m") == r["h_m"]
            and x.get("size_m") == r["size_m"] and x.get("cp") == r["cp"]
            and x.get("cs") == r["cs"] and x.get("steps") == r["steps"]
            and x.get("length_x_m", x.get("size_m")) == r["length_x_m"]
            and x.get("damping_ratio", 0.0) == r["damping_ratio"]
            and x.get("alpha_hz") == r["alpha_hz"]
            and x.get("stabilising_xi") == r["stabilising_xi"])] + [r]
        write_json(out_path, results)
    return results


if __name__ == "__main__":
    main()
