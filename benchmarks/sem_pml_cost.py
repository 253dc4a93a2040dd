"""Cost of the order-N PML per step against the damping layer (one process, back to back).

A quarter box (symmetry planes x = 0 and y = 0, absorbing faces x_max, y_max, z_min) of one
soil, order N, element size h, 5 m layer; the same step for both boundaries (the smaller of the
two automatic ones). Each is compiled, then ``--repeats`` chunks of ``--chunk`` steps are timed;
the figures are medians. Writes benchmarks/results/sem_pml_cost.json (atomic).

    python benchmarks/sem_pml_cost.py --order 4 --h 2 --size 20
"""

from __future__ import annotations

import argparse
import statistics
import time


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--order", type=int, default=4)
    ap.add_argument("--h", type=float, default=2.0)
    ap.add_argument("--size", type=float, default=20.0)
    ap.add_argument("--chunk", type=int, default=50)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--out", default="benchmarks/results/sem_pml_cost.json")
    args = ap.parse_args(argv)

    import jax
    import jax.numpy as jnp

    from vtts_jax.io import write_json
    from vtts_jax.soil.boundary.spec import AbsorbingSpec
    from vtts_jax.soil.fem.materials import MaterialTable
    from vtts_jax.soil.fem.sem_extruded import ExtrudedSem
    from vtts_jax.soil.mesh.types import ExtrudedMesh, box_mesh
    from vtts_jax.soil.run_config import SolverTable, TimeTable
    from vtts_jax.soil.solver.model_setup import setup

    b = box_mesh(args.size, args.size, args.size, args.h, y_min=0.0)
    m = ExtrudedMesh(b.section_nodes, b.section_quads, b.section_material, b.x_nodes,
                     b.material_names, symmetric_y0=True, node_sets=b.node_sets)
    sem = ExtrudedSem.from_extruded(m, args.order)
    mat = MaterialTable.from_velocities(("soil",), [500.0], [250.0], [1900.0], [0.0])
    specs = {"damping": AbsorbingSpec(kind="damping"), "pml": AbsorbingSpec(kind="pml")}
    solver = SolverTable(symmetry_x0=True)
    dt = min(setup(sem, mat, solver, absorbing=s)[1].dt for s in specs.values())
    out = {"order": args.order, "h_m": args.h, "size_m": args.size, "dofs": sem.n_dofs,
           "elements": sem.n_elements, "dt_s": dt, "chunk": args.chunk,
           "repeats": args.repeats, "device": jax.devices()[0].device_kind, "runs": {}}
    for name, spec in specs.items():
        problem, info = setup(sem, mat, solver, TimeTable(dt=dt), absorbing=spec)
        arrays = info.arrays

        @jax.jit
        def advance(s, n0, problem=problem, arrays=arrays):
            def body(c, n):
                return problem.step(arrays, None, None, c, n)[0], None

            return jax.lax.scan(body, s, n0 + jnp.arange(args.chunk))[0]

        st = problem.zero_state()
        t0 = time.perf_counter()
        st = jax.block_until_ready(advance(st, jnp.asarray(0)))
        compile_s = time.perf_counter() - t0
        times = []
        for k in range(args.repeats):
            t0 = time.perf_counter()
            st = jax.block_until_ready(advance(st, jnp.asarray((k + 1) * args.chunk)))
            times.append((time.perf_counter() - t0) / args.chunk)
        med = statistics.median(times)
        mem = sum(x.nbytes for x in jax.tree_util.tree_leaves(st))
        pml_el = info.pml.geom.n_pml_elements if info.pml is not None else 0
        out["runs"][name] = {"ms_per_step_median": 1e3 * med,
                             "ms_per_step_all": [1e3 * t for t in times],
                             "element_updates_per_s": sem.n_elements / med,
                             "state_bytes": mem, "pml_elements": pml_el,
                             "compile_and_first_chunk_s": compile_s}
        print(f"N={args.order} h={args.h} size={args.size} ({sem.n_dofs} dofs, "
              f"{sem.n_elements} elements, {pml_el} in the PML) {name}: "
              f"{1e3 * med:.1f} ms/step, state {mem / 2**20:.0f} MiB", flush=True)
    out["pml_over_damping"] = (out["runs"]["pml"]["ms_per_step_median"]
                               / out["runs"]["damping"]["ms_per_step_median"])
    print(f"PML / damping layer per step: {out['pml_over_damping']:.2f}")
    write_json(args.out, out)
    return out


if __name__ == "__main__":
    main()
