"""The Section 4 study at H = 13 m on spectral elements against the hex8 study: what changed in
the peak accelerations, VLz, the 1/3-octave band levels and the amplification zones; with
``--every-depth DIR``, that study against the reference at every depth both have too.

Reads the per-scenario CSVs that ``benchmarks/paper_study.py`` writes (``docs/<study>/h13/
sweep.csv`` and ``sweep_spectra.csv``) for the reference study and each variant, and writes
``docs/paper_study_sem.md`` and ``benchmarks/results/paper_study_compare.json``.

    bash benchmarks/paper_study_sem.sh   # this page's studies, labels, tails and notes
    python benchmarks/paper_study_compare.py --reference docs/paper_study_hex8 \
        --every-depth docs/paper_study --every-depth-label "order 3, 3 m, Rayleigh" \
        --variants docs/paper_study docs/paper_study_n3_h3_constant_q \
        docs/paper_study_n4_h3_constant_q --labels "order 3, 3 m, Rayleigh" \
        "order 3, 3 m, constant Q" "order 4, 3 m, constant Q" \
        --tails benchmarks/results/greens_tail_h13_sem.json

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


def study(path: Path, depth: int = DEPTH) -> dict:
    """Everything compared, for one study directory at tunnel depth ``depth`` [m]."""
    from vtts_jax.response.zones import amplification_zones

    sweep = _read(path / f"h{depth}" / "sweep.csv")
    spec = _read(path / f"h{depth}" / "sweep_spectra.csv")
    line = sweep["z_m"] == 0.0
    sweep = {k: v[line] for k, v in sweep.items()}
    y = np.unique(sweep["y_m"])
    peak = _seed_means(sweep, "peak_a_z_m_s2")
    vlz = _seed_means(sweep, "vlz_max_db_re_1e-6_m_s2")
    zones = {f"{v:g} km/h class {c}": [(a / depth, b / depth) for a, b, _ in
                                        amplification_zones(y, peak[(v, c)])]
             for v, c in CASES}
    bands = {}
    for yr in (0.0, 10.0, 20.0):
        f, lev = _band_levels(spec, yr)
        bands[f"{yr:g}"] = {"f_nominal_hz": f.tolist(), "accel_leq_db": lev.tolist()}
    timings = json.loads((path / "timings.json").read_text()).get(str(depth), {})
    from study_report import trend_counts  # benchmarks/study_report.py

    up, n_classes, down, n_speeds = trend_counts({k: p[0] for k, p in peak.items()})
    return {"dir": str(path.relative_to(ROOT)), "depth_m": depth, "y_m": y.tolist(),
            "fmax_valid_hz": float(np.unique(sweep["fmax_valid_hz"])[0]),
            "peak_a_z": {f"{v:g}_{c}": p.tolist() for (v, c), p in peak.items()},
            "vlz_max_db": {f"{v:g}_{c}": p.tolist() for (v, c), p in vlz.items()},
            "zones_over_H": zones, "bands": bands, "speed_up": f"{up} of {n_classes}",
            "class_down": f"{down} of {n_speeds}", "timings": timings}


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
    stats = lambda x: {"min": float(x.min()), "median": float(np.median(x)),  # noqa: E731
                       "max": float(x.max())}
    return {"peak_ratio_above_tunnel": stats(r0), "peak_ratio_all_receivers": stats(r_all),
            "vlz_delta_db_above_tunnel": stats(dv0), "vlz_delta_db_all_receivers": stats(dv),
            "band_delta_db": bands}


def _fmt_zones(z) -> str:
    return ", ".join(f"{a:.2f}-{b:.2f} H" for a, b in z) or "none"


def rayleigh_xi(f_hz, xi: float = 0.02, f1: float = 5.0, f2: float = 40.0):
    """The damping ratio of Rayleigh damping fitted to ``xi`` at f1 and f2 [Hz] (the paper
    configs' [solver] rayleigh_f1_hz / rayleigh_f2_hz), at f [Hz]: alpha / (2 w) + beta w / 2."""
    w1, w2 = 2 * np.pi * f1, 2 * np.pi * f2
    alpha, beta = 2 * xi * w1 * w2 / (w1 + w2), 2 * xi / (w1 + w2)
    w = 2 * np.pi * np.asarray(f_hz, float)
    return alpha / (2 * w) + beta * w / 2


def _pair_section(a: dict, a_label: str, b: dict, b_label: str, cmp: dict) -> list[str]:
    pr, pa = cmp["peak_ratio_above_tunnel"], cmp["peak_ratio_all_receivers"]
    vd, va = cmp["vlz_delta_db_above_tunnel"], cmp["vlz_delta_db_all_receivers"]
    lines = [f"## {b_label} against {a_label}", "",
             f"- Peak vertical acceleration, ({b_label}) / ({a_label}) over the 18 (speed, "
             f"class) pairs: above the tunnel {pr['min']:.2f} to {pr['max']:.2f} (median "
             f"{pr['median']:.2f}); at every receiver {pa['min']:.2f} to {pa['max']:.2f} "
             f"(median {pa['median']:.2f}).",
             f"- VLz (max of the 1 s running rms, dB re 1e-6 m/s²), difference: above the "
             f"tunnel {vd['min']:+.1f} to {vd['max']:+.1f} dB (median {vd['median']:+.1f}); "
             f"at every receiver {va['min']:+.1f} to {va['max']:+.1f} dB "
             f"(median {va['median']:+.1f}).", "",
             "| case | peak a_z above the tunnel [m/s²], first / second | amplification zones, "
             "first | second |", "|---|---|---|---|"]
    for v, c in CASES:
        k, zk = f"{v:g}_{c}", f"{v:g} km/h class {c}"
        lines.append(f"| {v:g} km/h, class {c} | {a['peak_a_z'][k][0]:.3g} / "
                     f"{b['peak_a_z'][k][0]:.3g} | {_fmt_zones(a['zones_over_H'][zk])} | "
                     f"{_fmt_zones(b['zones_over_H'][zk])} |")
    fb = cmp["band_delta_db"]["0"]["f_nominal_hz"]
    lines += ["", "1/3-octave band levels of the vertical acceleration (energy mean over the 36 "
              f"scenarios), second - first [dB]; valid bands: first to {a['fmax_valid_hz']:.0f} "
              f"Hz, second to {b['fmax_valid_hz']:.0f} Hz (docs/response.md, \"The valid "
              "band\"; for the hex8 study the 1 m mesh's 14 Hz):", "",
              "| y [m] | " + " | ".join(f"{f:g}" for f in fb) + " |", "|---" * (len(fb) + 1) + "|"]
    for yr, d in cmp["band_delta_db"].items():
        lines.append(f"| {yr} | " + " | ".join(f"{x:+.1f}" for x in d["delta_db"]) + " |")
    return lines + [""]


def every_depth(ref_dir: Path, var_dir: Path) -> list[tuple[int, dict, dict, dict]]:
    """(depth, reference, variant, comparison) at every depth both studies have [m]."""
    depths = sorted(int(d.name[1:]) for d in var_dir.glob("h*")
                    if d.is_dir() and (ref_dir / d.name / "sweep.csv").exists())
    rows = []
    for h in depths:
        ref, var = study(ref_dir, h), study(var_dir, h)
        rows.append((h, ref, var, compare(ref, var)))
    return rows


def _every_depth_section(rows, ref_label: str, var_label: str) -> list[str]:
    """Per depth: cost, valid band, peaks, VLz, zones and the y = 0 bands, variant against
    reference."""
    lines = [f"## Every depth: {var_label} against {ref_label}", "",
             "Seed means as above, each depth's own receivers (every 2 m to the unabsorbed "
             "edge). Ratios and differences are second / first and second - first.", "",
             "| H [m] | valid band [Hz], first / second | Green's FE run [s], first / second | "
             "record [s], first / second | peak a_z above the tunnel, ratio | at every "
             "receiver, ratio | VLz above the tunnel [dB] | VLz at every receiver [dB] | "
             "speed up => peak up, first / second | class 1 -> 6 => peak down |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    rng = lambda s, f: (f"{s['min']:{f}} to {s['max']:{f}} "  # noqa: E731
                        f"(median {s['median']:{f}})")
    for h, ref, var, cmp in rows:
        tr, tv = ref["timings"], var["timings"]
        lines.append(
            f"| {h} | {ref['fmax_valid_hz']:.0f} / {var['fmax_valid_hz']:.0f} | "
            f"{tr.get('greens_fe_s') or 0:.0f} / {tv.get('greens_fe_s') or 0:.0f} | "
            f"{tr.get('greens_record_s', 0):.3f} / {tv.get('greens_record_s', 0):.3f} | "
            f"{rng(cmp['peak_ratio_above_tunnel'], '.2f')} | "
            f"{rng(cmp['peak_ratio_all_receivers'], '.2f')} | "
            f"{rng(cmp['vlz_delta_db_above_tunnel'], '+.1f')} | "
            f"{rng(cmp['vlz_delta_db_all_receivers'], '+.1f')} | "
            f"{ref['speed_up']} / {var['speed_up']} | {ref['class_down']} / "
            f"{var['class_down']} |")
    fb = rows[0][3]["band_delta_db"]["0"]["f_nominal_hz"]
    lines += ["", "1/3-octave band levels above the tunnel (y = 0; energy mean over the 36 "
              "scenarios), second - first [dB]:", "",
              "| H [m] | " + " | ".join(f"{f:g}" for f in fb) + " |",
              "|---" * (len(fb) + 1) + "|"]
    for h, _, _, cmp in rows:
        d = cmp["band_delta_db"]["0"]
        lines.append(f"| {h} | " + " | ".join(f"{x:+.1f}" for x in d["delta_db"]) + " |")
    lines += ["", "Amplification zones (80 km/h, class 1 and class 6; y / H), first | second:",
              "", "| H [m] | class 1, first | class 1, second | class 6, first | class 6, "
              "second |", "|---|---|---|---|---|"]
    for h, ref, var, _ in rows:
        z1, z6 = "80 km/h class 1", "80 km/h class 6"
        lines.append(f"| {h} | {_fmt_zones(ref['zones_over_H'][z1])} | "
                     f"{_fmt_zones(var['zones_over_H'][z1])} | "
                     f"{_fmt_zones(ref['zones_over_H'][z6])} | "
                     f"{_fmt_zones(var['zones_over_H'][z6])} |")
    return lines + [""]


def _soil_beta(timings: dict, label: str) -> str:
    """The least fraction over the soil layers of elements whose Rayleigh beta K the set-up
    kept, as the study's Green's info recorded it ("n/a" under constant Q, which the label
    says where the info does not)."""
    if timings.get("greens_damping", "constant_q" if "constant Q" in label else None) == \
            "constant_q":
        return "n/a (constant Q)"
    frac = timings.get("greens_beta_applied_fraction_of_elements")
    if not frac:
        return "not recorded"
    soil = [v for k, v in frac.items() if k.startswith("soil")] or list(frac.values())
    return f"{min(soil):.2f}"


def markdown(ref: dict, ref_label: str, variants: list[tuple[dict, dict, str]],
             tails: list[dict], notes: list[str] = (), depth_rows=None) -> str:
    """``depth_rows``: (rows of :func:`every_depth`, reference label, variant label) or
    None."""
    title = ("# The Section 4 study on spectral elements" if depth_rows else
             "# The Section 4 study at H = 13 m on spectral elements")
    lines = [title, "",
             "`bash benchmarks/paper_study_sem.sh` (`python benchmarks/paper_study_compare.py` "
             "with this page's arguments and notes) from the studies' CSVs "
             "(`python benchmarks/paper_study.py`, whose module docstring has the variant "
             "options). Seed means of the same 36 scenarios (60/80/100 km/h, AAR classes 1-6, "
             "2 seeds), the same surface receivers (every 2 m, 0-20 m from the tunnel axis) and "
             "the half model with its PML in every study.", "",
             "**What was run.** Each study's damping is in its label: Rayleigh damping is "
             "the hex8 study's (ξ = 0.02 at 5 and 40 Hz), so a Rayleigh study against it "
             "differs in the mesh only, and the two order-3 studies differ in the damping only. "
             "Each label is the damping the study's Green's runs had (their info and log line "
             "record it). A study whose acceleration Green's "
             "functions keep more than 1e-2 of their energy after 0.3 s (the tails table) "
             "carries late content that is not ground vibration: read its metrics as that.", ""]
    lines += [x for n in notes for x in (n, "")]
    lines += ["| study | soil discretisation | valid band [Hz] | Green's FE run [s] | "
              "record [s] | soil elements with Rayleigh β K, least over layers | "
              "speed up => peak up | class 1 -> 6 => peak down |",
              "|---|---|---|---|---|---|---|---|"]
    for s, _, label in [(ref, None, ref_label)] + variants:
        t = s["timings"]
        lines.append(f"| `{s['dir']}` | {label} | {s['fmax_valid_hz']:.0f} | "
                     f"{t.get('greens_fe_s') or 0:.0f} | {t.get('greens_record_s', 0):.3f} | "
                     f"{_soil_beta(t, label)} | {s['speed_up']} | {s['class_down']} |")
    lines += ["", "The valid band of the hex8 study is what its CSVs say (the rule then in "
              "force); the rule of docs/response.md (\"The valid band\") gives 14 Hz for that "
              "1 m hex8 mesh.", ""]
    f = np.array(ref["bands"]["0"]["f_nominal_hz"])
    xr = rayleigh_xi(f)
    lines += ["**Damping.** Rayleigh damping is fitted to the soil's ξ = 0.02 at 5 and 40 Hz; "
              "constant Q holds ξ = 0.02 within 5 % over 1-100 Hz (docs/soil_attenuation.md). "
              "The Rayleigh ξ per band (closed form):", "",
              "| band [Hz] | " + " | ".join(f"{x:g}" for x in f) + " |",
              "|---" * (f.size + 1) + "|",
              "| Rayleigh ξ | " + " | ".join(f"{x:.3f}" for x in xr) + " |", ""]
    if tails:
        lines += ["**What the 0.5 s record leaves out** (`python benchmarks/greens_tail.py`, "
                  "vertical surface Green's functions at every offset and receiver; the model's "
                  "own energy ratio counts the lining and the absorbing layers too):", "",
                  "| Green's file | order | track level z [m] | model energy left | "
                  "displacement energy after 0.3 s | acceleration energy after 0.3 s | "
                  "acceleration, last 50 ms / peak (median) | acceleration after 0.3 s: "
                  "spectral peak, power above 100 Hz |",
                  "|---|---|---|---|---|---|---|---|"]
        seen = set()
        for t in tails:
            if Path(t["file"]).name in seen:
                continue
            seen.add(Path(t["file"]).name)
            z = t.get("load_point_z_m")
            lines.append(
                f"| `{Path(t['file']).name}` | {t['order']} | "
                f"{'not recorded' if z is None else f'{z:.1f}'} | "
                f"{t['model_energy_ratio_at_end']:.2g} | "
                f"{t['G']['energy_fraction_after_s']['0.3']:.2g} | "
                f"{t['G_acceleration']['energy_fraction_after_s']['0.3']:.2g} | "
                f"{t['G_acceleration']['last_50ms_over_peak_median']:.2g} | "
                f"{t['G_acceleration']['after_0.3s_peak_frequency_hz']:.0f} Hz, "
                f"{t['G_acceleration']['after_0.3s_power_fraction_above_100hz']:.2f} |")
        lines.append("")
    if depth_rows:
        lines += _every_depth_section(*depth_rows)
        lines += [f"## H = {DEPTH} m", ""]
    for var, cmp, label in variants:
        lines += _pair_section(ref, ref_label, var, label, cmp)
    for k in range(1, len(variants)):
        a, _, la = variants[0]
        b, _, lb = variants[k]
        lines += _pair_section(a, la, b, lb, compare(a, b))
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reference", type=Path, default=ROOT / "docs" / "paper_study_hex8")
    ap.add_argument("--variants", type=Path, nargs="+", required=True)
    ap.add_argument("--labels", nargs="*", default=None,
                    help="one label per variant (default: its directory name)")
    ap.add_argument("--reference-label", default="hex8, 1 m, Rayleigh")
    ap.add_argument("--tails", type=Path, nargs="*", default=[],
                    help="benchmarks/greens_tail.py JSON files to quote")
    ap.add_argument("--note", action="append", default=[],
                    help="a paragraph on what was run, printed before the studies' table "
                         "(repeatable)")
    ap.add_argument("--notes-file", type=Path, default=None,
                    help="a markdown file of such paragraphs (separated by blank lines), "
                         "printed after the --note ones")
    ap.add_argument("--every-depth", type=Path, default=None,
                    help="a study compared with --reference at every depth both have")
    ap.add_argument("--every-depth-label", default=None,
                    help="its label (default: its directory name)")
    ap.add_argument("--md", type=Path, default=ROOT / "docs" / "paper_study_sem.md")
    ap.add_argument("--json", type=Path,
                    default=ROOT / "benchmarks" / "results" / "paper_study_compare.json")
    args = ap.parse_args(argv)
    notes = list(args.note)
    if args.notes_file is not None:
        notes += [p.strip() for p in args.notes_file.read_text().split("\n\n") if p.strip()]
    ref = study(args.reference.resolve())
    labels = args.labels or [p.name for p in args.variants]
    variants = []
    for p, label in zip(args.variants, labels, strict=True):
        var = study(p.resolve())
        variants.append((var, compare(ref, var), label))
    depth_rows = None
    if args.every_depth is not None:
        rows = every_depth(args.reference.resolve(), args.every_depth.resolve())
        depth_rows = (rows, args.reference_label,
                      args.every_depth_label or args.every_depth.name)
    from vtts_jax.io import atomic_path, write_json

    with atomic_path(args.md) as tmp:
        Path(tmp).write_text(markdown(ref, args.reference_label, variants, [
            t for p in args.tails for t in json.loads(p.read_text())], notes, depth_rows))
    out = {"reference": ref, "variants": [
        {"label": lab, **var, "against_reference": cmp} for var, cmp, lab in variants]}
    if depth_rows:
        out["every_depth"] = {"label": depth_rows[2], "depths": [
            {"depth_m": h, "reference": r, "variant": v, "against_reference": c}
            for h, r, v, c in depth_rows[0]]}
    write_json(args.json, out)
    print(f"wrote {args.md} and {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
