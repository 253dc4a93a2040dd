"""The paper's Fig. 2: wheel–rail force histories of one wheel at several speeds.

Runs the 6-car type-B train on one AAR class and seed at each speed as one vmapped batch and
writes ``docs/track_fig2.png`` (leading wheel, first 5 s after the start-up window).

Usage:  python benchmarks/fig2_speeds.py [--track-class 6] [--seed 0] [--out docs/track_fig2.png]
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np

import vtts_jax.track as vt
from vtts_jax.track import plots

SPEEDS_KMH = (50.0, 60.0, 70.0, 80.0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--track-class", type=int, default=6)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--duration", type=float, default=6.0, help="simulated time [s]")
    ap.add_argument("--out", default="docs/track_fig2.png")
    args = ap.parse_args()
    cfg = vt.resolve({
        "scenario": {"track_class": args.track_class, "seed": args.seed},
        "simulation": {"duration": args.duration, "record_fasteners": False,
                       "max_speed_kmh": max(SPEEDS_KMH)},
    })
    model = vt.build_model(cfg)
    n = len(SPEEDS_KMH)
    t0 = time.perf_counter()
    out = vt.simulate_batch(
        model,
        jnp.asarray(SPEEDS_KMH) / 3.6,
        jnp.full((n,), args.track_class),
        jnp.stack([jax.random.PRNGKey(args.seed)] * n),
    )
    wheel = np.asarray(out["wheel_force"])  # (n, n_wheels, n_t)
    wall = time.perf_counter() - t0
    t = np.asarray(out["t"][0])
    keep = t >= cfg["simulation"]["stats_start"]
    curves = [
        (f"{v:.0f} km/h: max {wheel[i, 0, keep].max() / 1e3:.1f} kN, "
         f"min {wheel[i, 0, keep].min() / 1e3:.1f} kN", t[keep], wheel[i, 0, keep])
        for i, v in enumerate(SPEEDS_KMH)
    ]
    fig = plots.speeds_figure(
        curves, float(out["static_wheel_load"][0]),
        title=f"leading wheel, 6-car type-B train, AAR class {args.track_class}, seed {args.seed}",
    )
    plots.save(fig, args.out)
    print(f"wrote {args.out} ({n} speeds, one vmapped batch, {wall:.1f} s incl. compile)")


if __name__ == "__main__":
    main()
