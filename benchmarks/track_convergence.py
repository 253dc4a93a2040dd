"""Time-step and rail-element convergence of the wheel-rail force statistics (docs/track.md).

One car, 4 s at 80 km/h on AAR class 1 (the largest dynamic force of Table 5's range), float64,
statistics over t >= 1 s. Prints a table and writes benchmarks/results/track_convergence.json.
Usage: python benchmarks/track_convergence.py
"""

from __future__ import annotations

import time
from pathlib import Path

import jax
import numpy as np

from vtts_jax.io import write_json
from vtts_jax.track import config as tc
from vtts_jax.track import runners
from vtts_jax.track.factory import build_model


def run(dt, eps, seed=3):
    cfg = tc.resolve({
        "scenario": {"speed_kmh": 80.0, "track_class": 1},
        "train": {"n_cars": 1},
        "track": {"elements_per_span": eps},
        "simulation": {"duration": 4.0, "dt": dt, "output_interval": 2e-3, "stats_start": 1.0,
                       "precision": "float64", "record_fasteners": False},
    })
    model = build_model(cfg)
    out = runners.simulate_jit(model, 80 / 3.6, 1, jax.random.PRNGKey(seed))
    return {k: np.asarray(out[k]).tolist() for k in ("max", "min", "std")}


def main() -> None:
    res = {"dt": {}, "elements_per_span": {}}
    t0 = time.perf_counter()
    with jax.enable_x64(True):
        for dt in (2e-3, 1e-3, 5e-4, 2.5e-4, 1.25e-4, 6.25e-5):
            res["dt"][f"{dt:g}"] = run(dt, 1)
            print("dt", dt, {k: np.round(v, 0).tolist() for k, v in res["dt"][f"{dt:g}"].items()},
                  flush=True)
        for eps in (1, 2, 4):
            res["elements_per_span"][str(eps)] = run(5e-4, eps)
            print("eps", eps, res["elements_per_span"][str(eps)], flush=True)
    ref = res["dt"]["6.25e-05"]
    print("\nrelative deviation from dt = 6.25e-5 s (max over the 4 wheels):")
    for dt, r in res["dt"].items():
        dev = {k: float(np.max(np.abs(np.array(r[k]) / np.array(ref[k]) - 1))) for k in r}
        res["dt"][dt]["deviation"] = dev
        print(dt, {k: f"{100 * v:.2f} %" for k, v in dev.items()})
    ref = res["elements_per_span"]["4"]
    for e, r in res["elements_per_span"].items():
        dev = {k: float(np.max(np.abs(np.array(r[k]) / np.array(ref[k]) - 1)))
               for k in ("max", "min", "std")}
        res["elements_per_span"][e]["deviation"] = dev
        print("eps", e, {k: f"{100 * v:.2f} %" for k, v in dev.items()})
    res["wall_s"] = time.perf_counter() - t0
    write_json(Path(__file__).parent / "results" / "track_convergence.json", res)


if __name__ == "__main__":
    main()
