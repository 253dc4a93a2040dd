"""The FRF errors of a calibration config's model against the data at the parameters of one row
of a fit's ``history.csv``, and at the start: an interrupted fit (Ctrl-C keeps history.csv and
state.npz, not summary.json) measured like a finished one.

    python benchmarks/calibration_errors.py CONFIG --data FILE --history DIR/history.csv \
        [--iteration N] [--json OUT]

Per point over the ``[calibration] band``: dB rms, dB max and phase rms, the fields of
summary.json's ``error_db_initial`` / ``error_db_final`` (``vtts_jax.calibrate.cli``). One
forward run of the model each (no gradient). Prints them and, with ``--json``, writes them with
the row's parameters and loss.
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def history_row(path: Path, iteration: int | None) -> dict:
    """The row of ``iteration`` (the last when None) of a history.csv, values as floats."""
    rows = list(csv.DictReader(open(path)))
    if not rows:
        raise SystemExit(f"{path}: no iterations")
    row = rows[-1] if iteration is None else next(
        (r for r in rows if int(r["iteration"]) == iteration), None)
    if row is None:
        raise SystemExit(f"{path}: no iteration {iteration} (has 0..{rows[-1]['iteration']})")
    return {k: float(v) for k, v in row.items()}


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("config")
    ap.add_argument("--data", required=True, help="FRF csv (as vtts calibrate --data)")
    ap.add_argument("--history", required=True, help="a fit's history.csv")
    ap.add_argument("--iteration", type=int, default=None, help="default: the last row")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)

    from vtts_jax.calibrate.cli import _db_stats, check_setup, parse_calibration
    from vtts_jax.calibrate.data import read_frf_csv
    from vtts_jax.calibrate.model import FRFModel
    from vtts_jax.config import load_toml
    from vtts_jax.io import write_json

    path = Path(args.config)
    cfg = load_toml(path)
    cal = parse_calibration(cfg)
    params, data, freqs = check_setup(cfg, cal, read_frf_csv(args.data), path.parent)
    row = history_row(Path(args.history), args.iteration)
    labels = [p.label for p in params]
    theta = np.array([row[lab] for lab in labels])
    t0 = time.perf_counter()
    model = FRFModel(cfg, params, freqs, base_dir=path.parent)
    lo, hi = cal["band"]
    band = (freqs >= lo - 1e-9) & (freqs <= hi + 1e-9)
    out = {"config": str(path), "history": args.history, "iteration": int(row["iteration"]),
           "loss": row["loss"], "parameters": dict(zip(labels, theta.tolist(), strict=True)),
           "band_hz": [lo, hi], "points": data.points}
    for name, th in (("start", model.start_theta()), ("row", theta)):
        stats = _db_stats(model.predict_complex(th), data.h, band)
        out[f"error_db_{name}"] = {
            p: {"rms": float(stats["db_rms"][i]), "max": float(stats["db_max"][i]),
                "phase_rms_deg": float(stats["phase_rms_deg"][i])}
            for i, p in enumerate(data.points)}
    out["wall_s"] = time.perf_counter() - t0
    out["command"] = "python benchmarks/calibration_errors.py " + " ".join(
        argv if argv is not None else sys.argv[1:])
    for name in ("start", "row"):
        for p, e in out[f"error_db_{name}"].items():
            print(f"{name:5s} {p}: {e['rms']:.2f} dB rms, {e['max']:.2f} dB max, "
                  f"phase {e['phase_rms_deg']:.1f} deg rms")
    if args.json:
        write_json(args.json, out)
    return out


if __name__ == "__main__":
    main()
