"""Element updates per second of the order-N kernel against the machine's floating-point rate.

For each order N, a box of order-N elements with about ``--dofs`` unknowns: the median wall
time of one ``K u`` (jit, float32 and float64, ``--samples`` samples of ``--calls`` calls after
a warm-up), the element updates per second, the floating-point operations and bytes accessed
per call as XLA counts them (``compiled.cost_analysis()``), the rates reached, and that rate as a
fraction of the nominal peak ``cores x GHz x flops per cycle`` (``--flops-per-cycle``: 32 in
float32 and 16 in float64 for two 256-bit FMA units per core, AVX2; the nominal clock from
/proc/cpuinfo). Writes JSON:

    python benchmarks/sem_flops.py --out benchmarks/results/sem_flops.json
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from vtts_jax.io import write_json
from vtts_jax.soil.fem.sem_extruded import ExtrudedSem, make_internal_force
from vtts_jax.soil.mesh.types import box_mesh


def _clock_ghz() -> float:
    with open("/proc/cpuinfo") as f:
        for line in f:
            if line.startswith("cpu MHz"):
                return float(line.split(":")[1]) / 1000.0
    return float("nan")


def _box(order: int, dofs: float) -> ExtrudedSem:
    # a cube of n^3 elements with about `dofs` unknowns: 3 (N n + 1)^3
    n = max(1, round(((dofs / 3.0) ** (1.0 / 3.0) - 1.0) / order))
    return ExtrudedSem.from_extruded(box_mesh(float(n), float(n), float(n), 1.0), order)


def measure(order: int, dofs: float, dtype, calls: int, samples: int) -> dict:
    sem = _box(order, dofs)
    f = make_internal_force(sem, dtype)
    nq = sem.n_section_elements
    lam = jnp.full((nq,), 1.0e8, dtype)
    mu = jnp.full((nq,), 4.0e7, dtype)
    u = jnp.asarray(np.random.default_rng(0).standard_normal(sem.field_shape), dtype)

    @jax.jit
    def many(u, lam, mu):
        def body(_, x):
            return x + 1e-12 * f(x, lam, mu)
        return jax.lax.fori_loop(0, calls, body, u)

    one = jax.jit(f).lower(u, lam, mu).compile()
    cost = one.cost_analysis()
    cost = cost[0] if isinstance(cost, list) else cost
    flops = float(cost.get("flops", float("nan")))
    nbytes = float(cost.get("bytes accessed", float("nan")))
    many(u, lam, mu).block_until_ready()
    walls = []
    for _ in range(samples):
        t0 = time.perf_counter()
        many(u, lam, mu).block_until_ready()
        walls.append((time.perf_counter() - t0) / calls)
    wall = statistics.median(walls)
    return {"order": order, "dtype": jnp.dtype(dtype).name, "elements": sem.n_elements,
            "dofs": sem.n_dofs, "wall_per_call_s": wall, "ns_per_dof": 1e9 * wall / sem.n_dofs,
            "element_updates_per_s": sem.n_elements / wall, "xla_flops_per_call": flops,
            "flops_per_element": flops / sem.n_elements, "gflops": flops / wall / 1e9,
            "xla_bytes_accessed_per_call": nbytes, "flops_per_byte": flops / nbytes,
            "effective_gb_per_s": nbytes / wall / 1e9}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--orders", type=int, nargs="+", default=[2, 4, 6])
    ap.add_argument("--dofs", type=float, default=3.0e5)
    ap.add_argument("--calls", type=int, default=10)
    ap.add_argument("--samples", type=int, default=5)
    ap.add_argument("--flops-per-cycle", type=float, nargs=2, default=[32.0, 16.0],
                    metavar=("F32", "F64"))
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    cores = len(os.sched_getaffinity(0))
    ghz = _clock_ghz()
    peak = {"float32": cores * ghz * args.flops_per_cycle[0],
            "float64": cores * ghz * args.flops_per_cycle[1]}
    rows = []
    load0 = os.getloadavg()
    for dtype, x64 in ((jnp.float32, False), (jnp.float64, True)):
        with jax.enable_x64(x64):
            for n in args.orders:
                r = measure(n, args.dofs, dtype, args.calls, args.samples)
                r["fraction_of_peak"] = r["gflops"] / peak[r["dtype"]]
                rows.append(r)
                print(f"N = {n} {r['dtype']}: {r['elements']} elements, {r['dofs']} dofs, "
                      f"{r['ns_per_dof']:.1f} ns/dof, {r['element_updates_per_s'] / 1e6:.3f} M "
                      f"element updates/s, {r['flops_per_element']:.0f} flops/element (XLA), "
                      f"{r['gflops']:.2f} GFLOP/s = {100 * r['fraction_of_peak']:.1f} % of "
                      f"{peak[r['dtype']]:.0f}; {r['flops_per_byte']:.2f} flop/byte (XLA), "
                      f"{r['effective_gb_per_s']:.1f} GB/s", flush=True)
    out = {"command": "python benchmarks/sem_flops.py " + " ".join(
               f"--{k.replace('_', '-')} {v}" for k, v in vars(args).items()
               if v is not None and k != "out"),
           "cores": cores, "clock_ghz_nominal": ghz, "peak_gflops": peak,
           "flops_per_cycle_assumed": {"float32": args.flops_per_cycle[0],
                                       "float64": args.flops_per_cycle[1]},
           "load_average_before": load0, "load_average_after": os.getloadavg(),
           "jax": jax.__version__, "rows": rows}
    if args.out:
        write_json(Path(args.out), out)


if __name__ == "__main__":
    main()
