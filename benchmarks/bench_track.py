"""Speed of the vehicle-track model: a 6-car train running 10 s at 80 km/h (issue 2).

Prints and writes benchmarks/results/bench_track.json: compile time, wall per scenario after
compilation (median of repeats), and the wall of 24 scenarios (4 speeds x 6 classes) as one
vmapped batch. Usage: python benchmarks/bench_track.py [--dt 5e-4] [--repeats 3] [--no-batch]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from vtts_jax.io import write_json
from vtts_jax.track import config as tc
from vtts_jax.track import runners
from vtts_jax.track import simulate as sm
from vtts_jax.track.factory import build_model


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dt", type=float, default=None, help="time step [s] (default: config)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-batch", action="store_true")
    ap.add_argument("--record-fasteners-batch", action="store_true",
                    help="keep fastener forces in the batch (memory: 24 x n_s x n_t)")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "bench_track.json"))
    args = ap.parse_args()

    sim = {"duration": 10.0, "max_speed_kmh": 80.0}
    if args.dt:
        sim["dt"] = args.dt
    cfg = tc.resolve({"scenario": {"speed_kmh": 80.0, "track_class": 6, "seed": 0},
                      "train": {"n_cars": 6}, "simulation": sim})
    model = build_model(cfg)
    res: dict = {
        "case": "6-car type-B train, 10 s at 80 km/h, Newmark, linear contact, float32",
        "dt_s": model.settings.dt,
        "n_steps": int(round(model.settings.duration / model.settings.dt)),
        "rail_dofs": sm.geometry(model).mesh.n_dof,
        "inverse_halfband_dofs": model.settings.inverse_halfband,
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
        "jax": jax.__version__,
        "backend": jax.default_backend(),
    }
    key = jax.random.PRNGKey(0)
    fn = runners.simulate_jit
    t0 = time.perf_counter()
    out = fn(model, 80 / 3.6, 6, key)
    jax.block_until_ready(out)
    first = time.perf_counter() - t0
    walls = []
    for r in range(args.repeats):
        t0 = time.perf_counter()
        out = fn(model, 80 / 3.6, 6, jax.random.PRNGKey(r + 1))
        jax.block_until_ready(out)
        walls.append(time.perf_counter() - t0)
    res["single_first_call_s"] = first
    res["single_wall_s_runs"] = walls
    res["single_wall_s_median"] = statistics.median(walls)
    res["compile_s_estimate"] = first - res["single_wall_s_median"]
    med = statistics.median(walls)
    print(f"single: first call {first:.2f} s, after compilation median {med:.3f} s "
          f"({walls})", flush=True)

    if not args.no_batch:
        bm = model
        if not args.record_fasteners_batch:
            import dataclasses

            bm = dataclasses.replace(model, settings=dataclasses.replace(
                model.settings, record_fasteners=False))
        speeds = jnp.repeat(jnp.array([50.0, 60.0, 70.0, 80.0]) / 3.6, 6)
        classes = jnp.tile(jnp.arange(1, 7), 4)
        keys = jax.random.split(jax.random.PRNGKey(7), 24)
        import equinox as eqx

        bfn = eqx.filter_jit(jax.vmap(sm.simulate, in_axes=(None, 0, 0, 0)))
        t0 = time.perf_counter()
        out = bfn(bm, speeds, classes, keys)
        jax.block_until_ready(out)
        bfirst = time.perf_counter() - t0
        bwalls = []
        for _ in range(max(1, args.repeats - 1)):
            t0 = time.perf_counter()
            out = bfn(bm, speeds, classes, jax.random.split(jax.random.PRNGKey(8), 24))
            jax.block_until_ready(out)
            bwalls.append(time.perf_counter() - t0)
        res["batch24_first_call_s"] = bfirst
        res["batch24_wall_s_runs"] = bwalls
        res["batch24_wall_s_median"] = statistics.median(bwalls)
        res["batch24_records_fasteners"] = bool(args.record_fasteners_batch)
        res["batch24_max_force_N"] = np.asarray(out["max"]).max(axis=1).round(0).tolist()
        print(f"batch of 24: first call {bfirst:.2f} s, after compilation median "
              f"{statistics.median(bwalls):.3f} s ({bwalls})", flush=True)
    write_json(args.out, res)
    print(json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
