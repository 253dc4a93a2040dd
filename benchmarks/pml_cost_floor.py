"""How fast the paper model's step could be with the PML: the floor set by what it must touch.

The element-rate target (30 M element updates/s, issue 3) leaves ``n_elements / 30e6`` s per
step: 23.6 ms on configs/paper/h13.toml. This script measures, in one process and alternating
the variants so that the machine's noise falls on all of them alike (medians over ``--reps``):

* ``damping``: the step with the damping layer and dashpots (the interior operator plus diagonal
  terms: what the step costs without a PML);
* ``pml``: the step with the PML (the paper configs' absorbing layer);
* ``pml_without_element_force``: the same with the PML's element force replaced by zeros (an
  ablation, physically wrong: what the rest of the PML costs, its memory update included);
* ``memory_pass``: one read and one write, in place, of a buffer as large as the PML's memory
  state (U1, U2, U3, psi): the least that updating that state each step can cost;
* ``gemm``: one large (24, 24) x (24, 59,240) float32 product, the machine's best rate for the
  PML's 24 x 24 element products (``gemm_gflop_per_s``, from the fastest of the runs).

``floor = damping + memory_pass + pml_flops / gemm rate`` (pml_flops: the PML's dense 24 x 24
element products per step, 2 x 576 flop each) is then an optimistic lower bound of a PML step
of this formulation on this machine: its non-PML part as fast as the step without a PML, its
memory touched once, its products at the large-GEMM rate. Prints the figures and writes JSON.

Usage:  python benchmarks/pml_cost_floor.py [--config configs/paper/h13.toml] [--steps 30]
        [--reps 5] [--out benchmarks/results/pml_cost_floor.json]
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
from pathlib import Path

import numpy as np

TARGET_MEU_PER_S = 30.0


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="configs/paper/h13.toml")
    ap.add_argument("--steps", type=int, default=30, help="steps per timed scan")
    ap.add_argument("--reps", type=int, default=5, help="timed scans per variant")
    ap.add_argument("--out", default="benchmarks/results/pml_cost_floor.json")
    args = ap.parse_args(argv)

    import jax
    import jax.numpy as jnp
    from paper_hex8 import load_config

    from vtts_jax.io import write_json
    from vtts_jax.soil.boundary.pml import PML
    from vtts_jax.soil.mesh.build import build_mesh
    from vtts_jax.soil.mesh.config import parse_geometry
    from vtts_jax.soil.run_config import parse_run
    from vtts_jax.soil.solver.explicit import make_chunk, make_step
    from vtts_jax.soil.solver.simulate import SoilSolver

    cfg = load_config(args.config)  # the depth configs on the paper's hex8 mesh
    mesh, materials, _ = build_mesh(parse_geometry(cfg, base_dir=Path(args.config).parent))
    absorbing = dict(cfg.get("absorbing", {}))

    def solver(kind: str) -> SoilSolver:
        spec = parse_run({"absorbing": {**absorbing, "kind": kind}})["absorbing"]
        return SoilSolver(mesh, materials, absorbing=spec, dtype=jnp.float32)

    class WithoutElementForce(PML):
        """The PML with its element force left out (ablation only)."""

        def force(self, arrays, mem, v=None):
            return jnp.zeros(self.mesh.field_shape, jax.tree_util.tree_leaves(mem)[0].dtype)

    s_pml, s_damp = solver("pml"), solver("damping")
    ablated = WithoutElementForce(mesh, s_pml.pml.spec, s_pml.pml.geom)
    steps = {
        "damping": (s_damp, s_damp.step),
        "pml": (s_pml, s_pml.step),
        "pml_without_element_force": (
            s_pml, make_step(s_pml.internal_force, s_pml.dt, None, None, boundary=ablated)
        ),
    }
    n = args.steps
    runs = {}
    for name, (s, step) in steps.items():
        st = s.zero_state()
        # a non-zero state, so that nothing is trivially zero
        st = type(st)(st.u + 1e-6 * s.mask, st.v, st.memory)

        chunk = jax.jit(make_chunk(step, n))
        zero = jnp.asarray(0, jnp.int32)

        def fn(sy, st, chunk=chunk, zero=zero):
            return chunk(sy, st, zero)[0]

        jax.block_until_ready(fn(s.arrays, st))
        runs[name] = (fn, s.arrays, st)

    mem_leaves = jax.tree_util.tree_leaves(s_pml.zero_state().memory)
    mem_bytes = int(sum(x.size * x.dtype.itemsize for x in mem_leaves))
    # in place (donated), as the scan reuses its buffers: a fresh 29 MB output each call was
    # 1.3-2.4 ms or, when its pages were new, 13-22 ms
    touch = jax.jit(lambda a: a * 1.0001 + 1e-7, donate_argnums=0)
    buf = jax.block_until_ready(touch(jnp.ones(mem_bytes // 4, jnp.float32)))
    n_cols = 59_240  # the paper model's x-end group: 5,924 quads x 10 slabs
    rng = np.random.default_rng(0)
    mat = jnp.asarray(rng.standard_normal((24, 24)), jnp.float32)
    cols = jnp.asarray(rng.standard_normal((24, n_cols)), jnp.float32)
    gemm = jax.jit(lambda m, c: m @ c)
    jax.block_until_ready(gemm(mat, cols))
    pml_flops = 2 * 576 * sum(
        g.n_elements * (
            int("K" in g.blocks) + 2 * len(g.active) + len(g.active) * (len(g.active) - 1) // 2
        )
        for g in s_pml.pml.geom.groups
    )

    times: dict[str, list[float]] = {k: [] for k in (*runs, "memory_pass", "gemm")}
    for _ in range(args.reps):
        for name, (fn, sy, st) in runs.items():
            t0 = time.perf_counter()
            jax.block_until_ready(fn(sy, st))
            times[name].append((time.perf_counter() - t0) / n)
        for _ in range(5):
            t0 = time.perf_counter()
            buf = jax.block_until_ready(touch(buf))
            times["memory_pass"].append(time.perf_counter() - t0)
        for _ in range(5):  # back to back: its output buffer is then reused
            t0 = time.perf_counter()
            jax.block_until_ready(gemm(mat, cols))
            times["gemm"].append(time.perf_counter() - t0)
    med = {k: statistics.median(v) for k, v in times.items()}
    n_el = mesh.n_elements
    # optimistic: the fastest product seen
    gemm_rate = 2 * 24 * 24 * n_cols / min(times["gemm"])  # flop/s
    products = pml_flops / gemm_rate
    floor = med["damping"] + med["memory_pass"] + products
    result = {
        "config": args.config,
        "machine": {
            "platform": platform.platform(),
            "cpu_count": os.cpu_count(),
            "jax": jax.__version__,
            "load_average_1min_at_end": os.getloadavg()[0],
        },
        "n_elements": n_el,
        "n_pml_elements": s_pml.pml.geom.n_pml_elements,
        "pml_memory_state_mb": mem_bytes / 1e6,
        "target_million_element_updates_per_s": TARGET_MEU_PER_S,
        "target_time_per_step_s": n_el / (TARGET_MEU_PER_S * 1e6),
        "time_per_step_s": {k: med[k] for k in runs},
        "memory_pass_s": med["memory_pass"],
        "pml_product_gflop_per_step": pml_flops / 1e9,
        "gemm_gflop_per_s": gemm_rate / 1e9,
        "pml_products_at_gemm_rate_s": products,
        "million_element_updates_per_s": {k: n_el / med[k] / 1e6 for k in runs},
        "floor_time_per_step_s": floor,
        "floor_million_element_updates_per_s": n_el / floor / 1e6,
        "all_times_s": times,
    }
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    write_json(args.out, result)
    print(f"elements {n_el}, PML elements {result['n_pml_elements']}, "
          f"PML memory state {result['pml_memory_state_mb']:.1f} MB")
    print(f"target {TARGET_MEU_PER_S:g} M element updates/s = "
          f"{1e3 * result['target_time_per_step_s']:.1f} ms per step")
    for k in runs:
        print(f"{k:28s} {1e3 * med[k]:6.1f} ms per step  "
              f"{result['million_element_updates_per_s'][k]:5.1f} M element updates/s")
    print(f"{'memory_pass':28s} {1e3 * med['memory_pass']:6.1f} ms")
    print(f"PML products {pml_flops / 1e9:.2f} GFLOP per step at the large-GEMM rate "
          f"{gemm_rate / 1e9:.0f} GFLOP/s: {1e3 * products:.1f} ms")
    print(f"floor (damping + memory pass + products) {1e3 * floor:.1f} ms per step = "
          f"{result['floor_million_element_updates_per_s']:.1f} M element updates/s")
    print(f"wrote {args.out}")
    return result


if __name__ == "__main__":
    main()
