"""The Section 4 study at H = 13 m on spectral elements against the hex8 study: what changed in
the peak accelerations, VLz, the 1/3-octave band levels and the amplification zones.

Reads the per-scenario CSVs that ``benchmarks/paper_study.py`` writes (``docs/<study>/h13/
sweep.csv`` and ``sweep_spectra.csv``) for the reference study and each variant, and writes
``docs/paper_study_sem.md`` and ``benchmarks/results/paper_study_compare.json``.

    python benchmarks/paper_study_compare.py --reference docs/paper_study \\
        --variants docs/paper_study_n3_h3_constant_q docs/paper_study_n4_h2p3_constant_q

Every comparison is of seed means (the same track forces' seeds in both studies) at the same
receivers (every 2 m across the track at the surface, above the tunnel to 20 m).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DEPTH = 13
CASES = ((60.0, 1), (60.0, 6), (80.0, 1), (80.0, 6), (100.0, 1), (100.0, 6))


def _read(path: Path) -> dict[str, np.ndarray]:
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    out = {}
    for k in rows[0]:
        col = [r[k] for r in rows]
        try:
            out[k] = np.array(col, float)
        except ValueError:
            out[k] = np.array(col)
    return out


def _seed_means(tab: dict, key: str) -> dict[tuple[float, int], np.ndarray]:
    """{(speed, class): seed mean of ``key`` per receiver y (sorted by y)} [unit of key]."""
    out = {}
    ys = np.unique(tab["y_m"])
    for v in np.unique(tab["speed_kmh"]):
        for c in np.unique(tab["track_class"]):
            sel = (tab["speed_kmh"] == v) & (tab["track_class"] == c)
            out[(float(v), int(c))] = np.array(
                [tab[key][sel & (tab["y_m"] == y)].mean() for y in ys])
    return out


def _band_levels(spec: dict, y: float) -> tuple[np.ndarray, np.ndarray]:
    """(nominal band centres [Hz], accel Leq [dB re 1e-6 m/s2] averaged in energy over every
    scenario) at receiver y [m]."""
    sel = spec["y_m"] == y
    f = np.unique(spec["f_nominal_hz"][sel])
    lev = np.array([10 * np.log10(np.mean(10 ** (spec["accel_leq_db_re_1e-6_m_s2"][
        sel & (spec["f_nominal_hz"] == fb)] / 10))) for fb in f])
    return f, lev


def _trend_counts(peak0: dict) -> tuple[str, str]:
    speeds = sorted({v for v, _ in peak0})
    classes = sorted({c for _, c in peak0})
    up = sum(all(peak0[(b, c)] > peak0[(a, c)]
                 for a, b in zip(speeds, speeds[1:], strict=False)) for c in classes)
    down = sum(all(peak0[(v, b)] < peak0[(v, a)]
                   for a, b in zip(classes, classes[1:], strict=False)) for v in speeds)
    return f"{up} of {len(classes)}", f"{down} of {len(speeds)}"


def study(path: Path) -> dict:
    """Everything compared, for one study directory."""
    from vtts_jax.response.zones import amplification_zones

    sweep = _read(path / f"h{DEPTH}" / "sweep.csv")
    spec = _read(path / f"h{DEPTH}" / "sweep_spectra.csv")
    line = sweep["z_m"] == 0.0
    sweep = {k: v[line] for k, v in sweep.items()}
    y = np.unique(sweep["y_m"])
    peak = _seed_means(sweep, "peak_a_z_m_s2")
    vlz = _seed_means(sweep, "vlz_max_db_re_1e-6_m_s2")
    zones = {f"{v:g} km/h class {c}": [(a / DEPTH, b / DEPTH) for a, b, _ in
                                        amplification_zones(y, peak[(v, c)])]
             for v, c in CASES}
    bands = {}
    for yr in (0.0, 10.0, 20.0):
        f, lev = _band_levels(spec, yr)
        bands[f"{yr:g}"] = {"f_nominal_hz": f.tolist(), "accel_leq_db": lev.tolist()}
    timings = json.loads((path / "timings.json").read_text()).get(str(DEPTH), {})
    speed_up, class_down = _trend_counts({k: p[0] for k, p in peak.items()})
    return {"dir": str(path.relative_to(ROOT)), "y_m": y.tolist(),
            "fmax_valid_hz": float(np.unique(sweep["fmax_valid_hz"])[0]),
            "peak_a_z": {f"{v:g}_{c}": p.tolist() for (v, c), p in peak.items()},
            "vlz_max_db": {f"{v:g}_{c}": p.tolist() for (v, c), p in vlz.items()},
            "zones_over_H": zones, "bands": bands, "speed_up": speed_up,
            "class_down": class_down, "timings": timings}


def compare(ref: dict, var: dict) -> dict:
    """Variant against reference: peak ratios, VLz and band differences [dB]."""
    keys = list(ref["peak_a_z"])
    r0 = np.array([var["peak_a_z"][k][0] / ref["peak_a_z"][k][0] for k in keys])
    r_all = np.concatenate([np.array(var["peak_a_z"][k]) / np.array(ref["peak_a_z"][k])
                            for k in keys])
    dv = np.concatenate([np.array(var["vlz_max_db"][k]) - np.array(ref["vlz_max_db"][k])
                         for k in keys])
    dv0 = np.array([var["vlz_max_db"][k][0] - ref["vlz_max_db"][k][0] for k in keys])
    bands = {}
    for yr, b in ref["bands"].items():
        f = np.array(b["f_nominal_hz"])
        fv = np.array(var["bands"][yr]["f_nominal_hz"])
        common = np.intersect1d(f, fv)
        lr = np.array(b["accel_leq_db"])[np.isin(f, common)]
        lv = np.array(var["bands"][yr]["accel_leq_db"])[np.isin(fv, common)]
        bands[yr] = {"f_nominal_hz": common.tolist(), "delta_db": (lv - lr).tolist()}
    return {"peak_ratio_above_tunnel": {"min": r0.min(), "median": float(np.median(r0)),
                                        "max": r0.max()},
            "peak_ratio_all_receivers": {"min": r_all.min(), "median": float(np.median(r_all)),
                                         "max": r_all.max()},
            "vlz_delta_db_above_tunnel": {"min": dv0.min(), "median": float(np.median(dv0)),
                                          "max": dv0.max()},
            "vlz_delta_db_all_receivers": {"min": dv.min(), "median": float(np.median(dv)),
                                           "max": dv.max()},
            "band_delta_db": bands}


def _fmt_zones(z) -> str:
    return ", ".join(f"{a:.2f}-{b:.2f} H" for a, b in z) or "none"


def markdown(ref: dict, variants: list[tuple[dict, dict, str]]) -> str:
    lines = ["# The Section 4 study at H = 13 m on spectral elements", "",
             "`python benchmarks/paper_study_compare.py` from the studies' CSVs "
             "(`python benchmarks/paper_study.py`, whose module docstring has the variant "
             "options). Seed means of the same 36 scenarios (60/80/100 km/h, AAR classes 1-6, "
             "2 seeds), the same surface receivers (every 2 m, 0-20 m from the tunnel axis) and "
             "the half model with its PML in every study.", ""]
    lines += ["| study | soil discretisation | valid band [Hz] | Green's FE run [s] | "
              "record [s] | speed up => peak up | class 1 -> 6 => peak down |",
              "|---|---|---|---|---|---|---|"]
    for s, _, label in [(ref, None, "hex8 (the configs' 1 m mesh, Rayleigh)")] + variants:
        t = s["timings"]
        lines.append(f"| `{s['dir']}` | {label} | {s['fmax_valid_hz']:g} | "
                     f"{t.get('greens_fe_s') or 0:.0f} | {t.get('greens_record_s', 0):.3f} | "
                     f"{s['speed_up']} | {s['class_down']} |")
    lines += ["", "The valid band of the hex8 study is what its CSVs say (the rule then in "
              "force); the rule of docs/response.md (\"The valid band\") gives 14 Hz for that "
              "1 m hex8 mesh.", ""]
    for var, cmp, label in variants:
        lines += [f"## {label} against hex8", ""]
        pr, pa = cmp["peak_ratio_above_tunnel"], cmp["peak_ratio_all_receivers"]
        vd, va = cmp["vlz_delta_db_above_tunnel"], cmp["vlz_delta_db_all_receivers"]
        lines += [
            f"- Peak vertical acceleration above the tunnel, variant / hex8 over the 18 "
            f"(speed, class) pairs: {pr['min']:.2f} to "
            f"{pr['max']:.2f} (median {pr['median']:.2f}); at every receiver "
            f"{pa['min']:.2f} to {pa['max']:.2f} (median {pa['median']:.2f}).",
            f"- VLz (max of the 1 s running rms, dB re 1e-6 m/s²), variant - hex8: above the "
            f"tunnel {vd['min']:+.1f} to {vd['max']:+.1f} dB (median {vd['median']:+.1f}); "
            f"at every receiver {va['min']:+.1f} to {va['max']:+.1f} dB "
            f"(median {va['median']:+.1f}).", ""]
        lines += ["| case | peak a_z above the tunnel hex8 / variant [m/s²] | "
                  "amplification zones hex8 | variant |", "|---|---|---|---|"]
        for v, c in CASES:
            k = f"{v:g}_{c}"
            zk = f"{v:g} km/h class {c}"
            lines.append(f"| {v:g} km/h, class {c} | {ref['peak_a_z'][k][0]:.3g} / "
                         f"{var['peak_a_z'][k][0]:.3g} | {_fmt_zones(ref['zones_over_H'][zk])} "
                         f"| {_fmt_zones(var['zones_over_H'][zk])} |")
        lines += ["", "1/3-octave band levels of the vertical acceleration (energy mean over "
                  "the 36 scenarios), variant - hex8 [dB]; hex8's 1 m mesh is valid to 14 Hz, "
                  f"the variant to {var['fmax_valid_hz']:g} Hz (docs/response.md, \"The valid "
                  "band\"): above 14 Hz the difference is mostly hex8's dispersion error.", ""]
        fb = cmp["band_delta_db"]["0"]["f_nominal_hz"]
        lines.append("| y [m] | " + " | ".join(f"{f:g}" for f in fb) + " |")
        lines.append("|---" * (len(fb) + 1) + "|")
        for yr, b in cmp["band_delta_db"].items():
            lines.append(f"| {yr} | " + " | ".join(f"{d:+.1f}" for d in b["delta_db"]) + " |")
        lines.append("")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reference", type=Path, default=ROOT / "docs" / "paper_study")
    ap.add_argument("--variants", type=Path, nargs="+", required=True)
    ap.add_argument("--labels", nargs="*", default=None,
                    help="one label per variant (default: its directory name)")
    ap.add_argument("--md", type=Path, default=ROOT / "docs" / "paper_study_sem.md")
    ap.add_argument("--json", type=Path,
                    default=ROOT / "benchmarks" / "results" / "paper_study_compare.json")
    args = ap.parse_args(argv)
    ref = study(args.reference.resolve())
    labels = args.labels or [p.name for p in args.variants]
    variants = []
    for p, label in zip(args.variants, labels, strict=True):
        var = study(p.resolve())
        variants.append((var, compare(ref, var), label))
    from vtts_jax.io import atomic_path, write_json

    with atomic_path(args.md) as tmp:
        Path(tmp).write_text(markdown(ref, variants))
    write_json(args.json, {"reference": ref, "variants": [
        {"label": lab, **var, "against_reference": cmp} for var, cmp, lab in variants]})
    print(f"wrote {args.md} and {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
