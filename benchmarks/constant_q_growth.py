"""Constant Q with each absorbing layer: does the whole model's energy keep decaying after a
high-frequency pulse? A cut of the benchmark ring (21 x 42 x 30 m quarter model, order 3 at
3 m), a 150 Hz Ricker at the invert (t0 = 0.01 s), 0.4 s, under local time stepping and single
rate, for each ``--absorbing`` kind ("off": no absorbing layer, a closed box) and ``--damping``.
The energy (kinetic + strain, the scheme's) after every chunk, over its maximum.

    python benchmarks/constant_q_growth.py [--absorbing pml damping off] [--damping constant_q]
        [--update]

Writes benchmarks/results/constant_q_growth.json; with ``--update`` the rows run replace those
of the same (absorbing, damping, time stepping) in it and the others are kept, each row with the
command and date that produced it.
"""

from __future__ import annotations

import argparse
import sys
import time
import tomllib
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
TIMES = (0.05, 0.1, 0.2, 0.3, 0.39)  # [s] where the energy ratio is reported


def energy_history(absorbing: str, damping: str, time_stepping: str, duration: float = 0.4):
    from vtts_jax.soil.factory import from_config

    cfg = tomllib.loads((ROOT / "configs/paper/mfs_benchmark.toml").read_text())
    cfg["domain"].update(length_x=21.0, width_y=42.0, depth=30.0)
    cfg["layers"][0]["bottom"] = 30.0
    cfg["mesh"].update(element_size=3.0, order=3, fmax_hz=12.0)
    cfg["solver"].update(damping=damping, time_stepping=time_stepping)
    if absorbing == "off":
        cfg["absorbing"] = {"enabled": False}
    else:
        cfg["absorbing"]["kind"] = absorbing
    cfg["loads"]["point"][0].update(f0=150.0, t0=0.01)
    cfg["time"]["duration"] = duration
    cfg.pop("output", None)
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the cut breaks the size rule of the 12 Hz check
        solver, _, _ = from_config(cfg)
    hist = []

    def record(state, done):
        hist.append((done * solver.dt, solver.energy(state)))
        return False

    solver.run(solver.n_steps_for(duration), progress=False, stop_when=record)
    h = np.array(hist)
    e = h[:, 1] / h[:, 1].max()
    late = h[:, 0] >= 0.2
    rate = float(np.polyfit(h[late, 0], np.log(np.maximum(e[late], 1e-300)), 1)[0])
    return {"absorbing": absorbing, "damping": damping, "time_stepping": time_stepping,
            "dt_s": float(solver.dt), "wall_s": time.perf_counter() - t0,
            "energy_over_max_at": {f"{t:g}": float(e[np.argmin(abs(h[:, 0] - t))])
                                   for t in TIMES},
            "log_energy_slope_after_0.2s_per_s": rate, "t_s": h[:, 0].tolist(),
            "energy_over_max": e.tolist()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--absorbing", nargs="+", default=["pml", "damping", "off"])
    ap.add_argument("--damping", nargs="+", default=["constant_q"])
    ap.add_argument("--time-stepping", nargs="+", default=["lts", "single"])
    ap.add_argument("--json", type=Path, default=ROOT / "benchmarks/results/constant_q_growth.json")
    ap.add_argument("--update", action="store_true",
                    help="replace the rows run in the existing JSON, keep the others")
    args = ap.parse_args(argv)
    command = "python benchmarks/constant_q_growth.py " + " ".join(sys.argv[1:])
    rows = []
    for a in args.absorbing:
        for d in args.damping:
            for ts in args.time_stepping:
                r = energy_history(a, d, ts)
                r.update(command=command, date=time.strftime("%Y-%m-%d"))
                rows.append(r)
                print(f"{a:8s} {d:10s} {ts:6s} dt {r['dt_s']:.3g} s: energy/max at "
                      + ", ".join(f"{k} s {v:.2e}" for k, v in r["energy_over_max_at"].items())
                      + f"; slope after 0.2 s {r['log_energy_slope_after_0.2s_per_s']:+.1f} /s",
                      flush=True)
    import json

    from vtts_jax.io import write_json

    if args.update and args.json.is_file():
        old = json.loads(args.json.read_text())
        key = lambda r: (r["absorbing"], r["damping"], r["time_stepping"])  # noqa: E731
        ran = {key(r) for r in rows}
        rows = [r for r in old["rows"] if key(r) not in ran] + rows
    write_json(args.json, {"rows": rows})
    return 0


if __name__ == "__main__":
    sys.exit(main())
