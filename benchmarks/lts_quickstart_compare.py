"""The README's main job (`vtts run configs/quickstart.toml`) with single-rate and with local time
stepping, back to back, each with an empty Green's cache: the Green's-function run of each
(steps, record length, wall time) and the relative change of every metric at every receiver.

    python benchmarks/lts_quickstart_compare.py [--config configs/quickstart.toml] [--record S]

``--record S`` gives both schemes the same Green's record of S seconds (no energy criterion), to
separate the schemes' difference from that of the record lengths their criteria choose.
``--reference S`` runs each scheme twice, with its energy criterion and with a record of S
seconds, and reports each criterion's truncation error: the change of every metric from the
criterion's record to the long one, per scheme (written to lts_quickstart_truncation.json).

Writes benchmarks/results/lts_quickstart_compare.json; docs/soil_lts.md ("Envelope") quotes it.
"""

from __future__ import annotations

import argparse
import csv
import glob
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from vtts_jax.io import write_json  # noqa: E402


def _run(config: Path, mode: str, tmp: Path, record: float | None = None) -> dict:
    # the copy sits next to the original so that relative paths in it still resolve
    cfg = config.with_name(f".{config.stem}_{mode}_{os.getpid()}.toml")
    text = config.read_text()
    if record is not None:
        # the same Green's record length for both schemes: no energy criterion
        fixed = f"[response]\nmax_record = {record!r}\nenergy_tolerance = 1e-8\n"
        text = "".join(line for line in text.splitlines(keepends=True)
                       if not line.lstrip().startswith(("max_record", "energy_tolerance")))
        text = text.replace("[response]\n", fixed, 1) if "[response]\n" in text else (
            text + "\n" + fixed)
    cfg.write_text(text + f'\n[solver]\ntime_stepping = "{mode}"\n')
    out, cache = tmp / f"out_{mode}", tmp / f"cache_{mode}"
    env = dict(os.environ, VTTS_CACHE_DIR=str(cache), PYTHONPATH=str(ROOT))
    try:
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "vtts_jax.cli", "run", str(cfg), "--out", str(out)],
                       check=True, env=env, capture_output=True)
        wall = time.perf_counter() - t0
    finally:
        cfg.unlink(missing_ok=True)
    info = json.loads(str(np.load(glob.glob(str(cache / "*.npz"))[0])["info"]))
    rows = list(csv.DictReader(open(out / "metrics.csv")))
    return {"wall_s": wall, "greens": {k: info.get(k) for k in (
        "steps", "dt", "record_length_s", "energy_ratio_at_end", "wall_s", "compile_s",
        "time_stepping")}, "metrics": rows}


def _change(rows_a: list[dict], rows_b: list[dict]) -> dict:
    """Per receiver, b against a: dB metrics as differences [dB], the others relative."""
    change = {}
    for a, b in zip(rows_a, rows_b, strict=True):
        d = {}
        for k, x in a.items():
            try:
                x, y = float(x), float(b[k])
            except ValueError:
                continue
            if "_db_re_" in k:
                d[k + "_change_db"] = y - x
            elif x != 0.0 and not k.endswith("_m") and k != "y_over_H":
                d[k + "_change_rel"] = (y - x) / abs(x)
        change[a["receiver"]] = d
    return change


def _summary(change: dict) -> dict:
    """The largest |change| over the surface receivers and at each other receiver."""
    surface = [d for r, d in change.items() if r.startswith("y")]
    others = [(r, [d]) for r, d in change.items() if not r.startswith("y")]
    out = {}
    for name, ds in [("surface", surface)] + others:
        out[name] = {
            "vlz_max_abs_db": max(abs(d["vlz_max_db_re_1e-6_m_s2_change_db"]) for d in ds),
            "vdb_max_abs_db": max(abs(d["vdb_max_db_re_2.54e-8_m_s_change_db"]) for d in ds),
            "peak_max_abs_rel": max(abs(v) for d in ds for k, v in d.items()
                                    if k.startswith("peak_")),
            "vdv_z_max_abs_rel": max(abs(d["vdv_z_m_s1.75_change_rel"]) for d in ds),
        }
    return out


def truncation(config: Path, reference: float, out: str) -> dict:
    """Each scheme's criterion record against its own record of ``reference`` seconds."""
    with tempfile.TemporaryDirectory() as tmp:
        runs = {(m, r): _run(config, m, Path(tmp) / f"{m}_{r}", r)
                for m in ("single", "lts") for r in (None, reference)}
    result = {"config": str(config), "reference_record_s": reference}
    for m in ("single", "lts"):
        ch = _change(runs[m, reference]["metrics"], runs[m, None]["metrics"])
        result[m] = {"criterion": runs[m, None]["greens"], "reference": runs[m, reference][
            "greens"], "error_of_criterion_record": _summary(ch),
            "error_of_criterion_record_per_receiver": ch}
    ch = _change(runs["single", reference]["metrics"], runs["lts", reference]["metrics"])
    result["lts_vs_single_at_reference"] = _summary(ch)
    write_json(out, result)
    for m in ("single", "lts"):
        c, r = result[m]["criterion"], result[m]["reference"]
        print(f"[{m}] criterion record {c['record_length_s']:.3f} s ({c['wall_s']:.1f} s), "
              f"reference {r['record_length_s']:.3f} s ({r['wall_s']:.1f} s)")
        for name, e in result[m]["error_of_criterion_record"].items():
            print(f"  {name}: VLz {e['vlz_max_abs_db']:.2f} dB, VdB {e['vdb_max_abs_db']:.2f} "
                  f"dB, peaks {100 * e['peak_max_abs_rel']:.1f} %, "
                  f"VDV {100 * e['vdv_z_max_abs_rel']:.1f} %")
    print(f"wrote {out}")
    return result


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=str(ROOT / "configs" / "quickstart.toml"))
    ap.add_argument("--record", type=float, default=None,
                    help="[s] a fixed Green's record for both schemes (response.max_record, "
                         "no energy criterion); default: the config's criterion")
    ap.add_argument("--out", default=None,
                    help="default benchmarks/results/lts_quickstart_compare.json, with --record "
                         "lts_quickstart_compare_record.json")
    ap.add_argument("--reference", type=float, default=None,
                    help="[s] also run each scheme with a record of S s and report each "
                         "criterion's truncation error (lts_quickstart_truncation.json)")
    args = ap.parse_args(argv)
    if args.reference is not None:
        return truncation(Path(args.config).resolve(), args.reference, args.out or str(
            ROOT / "benchmarks/results/lts_quickstart_truncation.json"))
    if args.out is None:
        args.out = str(ROOT / "benchmarks/results" / (
            "lts_quickstart_compare.json" if args.record is None
            else "lts_quickstart_compare_record.json"))
    with tempfile.TemporaryDirectory() as tmp:
        runs = {m: _run(Path(args.config).resolve(), m, Path(tmp), args.record)
                for m in ("single", "lts")}
    change = _change(runs["single"]["metrics"], runs["lts"]["metrics"])
    result = {"config": args.config, "fixed_record_s": args.record,
              "single": {k: v for k, v in runs["single"].items() if k != "metrics"},
              "lts": {k: v for k, v in runs["lts"].items() if k != "metrics"},
              "change_lts_vs_single": change}
    write_json(args.out, result)
    for m in ("single", "lts"):
        g = runs[m]["greens"]
        print(f"[{m}] vtts run {runs[m]['wall_s']:.1f} s; Green's run {g['steps']} steps of "
              f"{g['dt']:.3g} s, record {g['record_length_s']:.3f} s, {g['wall_s']:.1f} s")
    for r, d in change.items():
        vl = d.get("vlz_max_db_re_1e-6_m_s2_change_db", float("nan"))
        pk = max(abs(v) for k, v in d.items() if k.startswith("peak_"))
        print(f"{r}: VLz {vl:+.2f} dB, largest peak change {100 * pk:.1f} %")
    print(f"wrote {args.out}")
    return result


if __name__ == "__main__":
    main()
