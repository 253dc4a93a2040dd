"""How well the record check (vtts_jax/response/record_check.py) predicts a Green's record's error.

    python benchmarks/record_check_skill.py [--depth 13] [--cuts 0.75 0.75,0.875 ...]
    python benchmarks/record_check_skill.py --runs SHORT_RUN LONG_RUN --json OUT.json

The paper study's model at one depth (the configs' order-3 mesh, its cached Green's functions
of ``benchmarks/paper_study.py``) with two record lengths, the study's 0.5 s and 1 s
(``--max-record 1.0``; both must be in the cache), and the study's track forces (cached by the
study). Every scenario's line receivers are superposed with the short record, with the long
record (the reference) and, for each set of cuts, as ``vtts run``'s record check does it
(``record_check.record_check``: the short record cut at each fraction of the set). Per
scenario, receiver and 1/3-octave band inside the mesh's valid band:

- error: the short record's level change against the long record (``record_check.level_change``);
- check: its change against its own cut (what ``vtts run`` reports as ``record_change_db``).

For a tolerance (1 dB, ``[metrics] record_check_tol_db``'s default) it counts how many bands
with an error above it the check flags (detected), the largest error among the bands it passes
(missed; also among the bands within 10 and 20 dB of the receiver's strongest band, the ones
that make its broadband level) and how many it flags whose error is within it (false alarms);
and per band the median and largest error and check.
Writes benchmarks/results/record_check_skill.json.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from vtts_jax.io import write_json  # noqa: E402


def spectra_of(greens, batch, layout, n_line, fmax_hz, highpass_hz, vlz_curve):
    """The line receivers' spectra of one batch of scenarios."""
    from vtts_jax.response.passage import superpose_passage
    from vtts_jax.response.run import band_limit, scenario_metrics

    rec = superpose_passage(greens, batch, layout, float(greens.element_size), n_line, False)
    return scenario_metrics(band_limit(rec, highpass_hz), fmax_hz, vlz_curve)[1]


def _cat(parts: list[dict]) -> dict:
    return {k: (v if np.ndim(v) == 1 else np.concatenate([p[k] for p in parts]))
            for k, v in parts[0].items()}


def compare_runs(short_dir: Path, long_dir: Path, tol_db: float) -> dict:
    """The same counts from two ``vtts run`` output folders of one config whose Green's records
    differ in length: the shorter run's own ``record_change_db`` (its config's cuts) against
    its level change to the longer run, per receiver and band of ``spectra.csv``."""
    import csv
    import json

    from vtts_jax.response.record_check import LEVEL_COLUMNS

    s, ref = (list(csv.DictReader(open(d / "spectra.csv", newline="")))
              for d in (short_dir, long_dir))
    if [(r["receiver"], r["f_nominal_hz"]) for r in s] != [(r["receiver"], r["f_nominal_hz"])
                                                          for r in ref]:
        raise SystemExit("the two runs have other receivers or bands")
    in_band = np.array([r["valid_in_mesh_band"] == "true" for r in s])
    err = np.array([max(abs(float(a[k]) - float(b[k])) for k in LEVEL_COLUMNS)
                    for a, b in zip(s, ref, strict=True)])[in_band]
    check = np.array([float(r["record_change_db"]) for r in s])[in_band]
    f = np.array([float(r["f_nominal_hz"]) for r in s])[in_band]
    summ = [json.loads((d / "summary.json").read_text()) for d in (short_dir, long_dir)]
    bad, flagged = err > tol_db, check > tol_db
    return {
        "short_run": str(short_dir), "long_run": str(long_dir),
        "short_record_s": summ[0]["greens"]["record_length_s"],
        "long_record_s": summ[1]["greens"]["record_length_s"],
        "energy_left_short": summ[0]["greens"]["energy_ratio_at_end"],
        "energy_left_long": summ[1]["greens"]["energy_ratio_at_end"],
        "cuts": summ[0]["record_check"]["cuts"], "tol_db": tol_db,
        "bands_over_tol": int(bad.sum()), "bands": int(bad.size),
        "detected": int((bad & flagged).sum()), "false_alarms": int((~bad & flagged).sum()),
        "flagged": int(flagged.sum()),
        "largest_missed_error_db": float(err[~flagged].max(initial=0.0)),
        "per_band": [{"f_nominal_hz": float(fb), "error_max_db": float(err[f == fb].max()),
                      "check_max_db": float(check[f == fb].max()),
                      "flagged": int(flagged[f == fb].sum()), "receivers": int((f == fb).sum())}
                     for fb in np.unique(f)],
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--depth", type=int, default=13)
    ap.add_argument("--short", type=float, default=0.5, help="short record [s]")
    ap.add_argument("--long", type=float, default=1.0, help="reference record [s]")
    ap.add_argument("--cuts", type=lambda v: tuple(float(x) for x in v.split(",")), nargs="*",
                    default=[(0.75,), (0.875,), (0.75, 0.875), (0.5,)],
                    help="cut sets to evaluate, each comma separated (default: 0.75 0.875 "
                         "0.75,0.875 0.5; vtts run's default is 0.75,0.875)")
    ap.add_argument("--tol-db", type=float, default=1.0)
    ap.add_argument("--json", type=Path,
                    default=ROOT / "benchmarks/results/record_check_skill.json")
    ap.add_argument("--runs", type=Path, nargs=2, metavar=("SHORT", "LONG"),
                    help="instead: two vtts run output folders (see compare_runs)")
    a = ap.parse_args(argv)
    if a.runs:
        out = compare_runs(*a.runs, a.tol_db)
        print(f"{a.runs[0]} ({out['short_record_s']:.3g} s) against {a.runs[1]} "
              f"({out['long_record_s']:.3g} s): {out['bands_over_tol']} of {out['bands']} "
              f"(receiver, band) over {a.tol_db:g} dB; the check flags {out['detected']} of them, "
              f"{out['false_alarms']} false alarms; largest error it passes "
              f"{out['largest_missed_error_db']:.2f} dB")
        for p in out["per_band"]:
            print(f"  {p['f_nominal_hz']:7g} Hz  error max {p['error_max_db']:6.2f}  check max "
                  f"{p['check_max_db']:6.2f}  flagged {p['flagged']} / {p['receivers']}")
        write_json(a.json, out)
        print(f"wrote {a.json}")
        return 0

    from paper_study import Variant, greens_for
    from study_report import SPEEDS, _forces_cache

    from vtts_jax.response.record_check import level_change, record_check

    t0 = time.perf_counter()
    rc, sm, g_short, _, reused_s, _ = greens_for(a.depth, variant=Variant(max_record=a.short))
    _, _, g_long, _, reused_l, _ = greens_for(a.depth, variant=Variant(max_record=a.long))
    if not (reused_s and reused_l):
        print("note: a Green's record was computed, not read from the cache", flush=True)
    fmax = sm.fmax_valid_hz
    hp, curve = rc.metrics["highpass_hz"], rc.metrics["vlz_curve"]
    batches, layout = [], None
    for v in SPEEDS:
        f, lay = _forces_cache(v)
        if f is None:
            raise SystemExit(f"no cached track forces at {v:g} km/h: run benchmarks/paper_study.py")
        batches += f
        layout = lay
    short, long_, checks = [], [], {tuple(c): [] for c in a.cuts}
    for f in batches:
        spec = spectra_of(g_short, f, layout, sm.n_line, fmax, hp, curve)
        short.append(spec)
        long_.append(spectra_of(g_long, f, layout, sm.n_line, fmax, hp, curve))
        for cuts in checks:
            checks[cuts].append(record_check(g_short, f, layout, sm.n_line, spec, highpass_hz=hp,
                                             fmax_valid_hz=fmax, cuts=cuts,
                                             tol_db=a.tol_db)["record_change_db"])
    spec_s, spec_l = _cat(short), _cat(long_)
    error = level_change(spec_s, spec_l)  # (B, n_rec, n_b)
    in_band = np.asarray(spec_s["valid"], bool)
    f_nom = spec_s["f_nominal_hz"]
    # each band's level against the receiver's strongest band in the valid band
    lev = spec_s["accel_max_db_re_1e-6_m_s2"]
    rel = (lev - lev[..., in_band].max(axis=-1, keepdims=True))[..., in_band]
    out = {
        "depth_m": a.depth, "short_record_s": g_short.info["record_length_s"],
        "long_record_s": g_long.info["record_length_s"],
        "energy_left_short": g_short.info.get("energy_ratio_at_end"),
        "energy_left_long": g_long.info.get("energy_ratio_at_end"),
        "n_scenarios": int(error.shape[0]), "n_receivers": int(error.shape[1]),
        "fmax_valid_hz": fmax, "tol_db": a.tol_db, "checks": [],
    }
    print(f"H = {a.depth} m: records {out['short_record_s']:.3g} s against "
          f"{out['long_record_s']:.3g} s, {error.shape[0]} scenarios x {error.shape[1]} "
          f"receivers, bands to {fmax:.0f} Hz; tolerance {a.tol_db:g} dB")
    e = error[..., in_band]
    for cuts, parts in checks.items():
        check = np.concatenate(parts)
        c = check[..., in_band]
        bad, flagged = e > a.tol_db, c > a.tol_db

        def missed(sel, e=e, flagged=flagged):
            return float(e[~flagged & sel].max(initial=0.0))

        row = {
            "cuts": list(cuts),
            "bands_over_tol": int(bad.sum()), "bands": int(bad.size),
            "detected": int((bad & flagged).sum()),
            "false_alarms": int((~bad & flagged).sum()), "flagged": int(flagged.sum()),
            "largest_missed_error_db": missed(np.ones_like(bad)),
            "largest_missed_error_db_within_10db_of_strongest_band": missed(rel >= -10.0),
            "largest_missed_error_db_within_20db_of_strongest_band": missed(rel >= -20.0),
            "per_band": [
                {"f_nominal_hz": float(f), "error_median_db": float(np.median(error[..., b])),
                 "error_max_db": float(error[..., b].max()),
                 "check_median_db": float(np.median(check[..., b])),
                 "check_max_db": float(check[..., b].max()),
                 "flagged_share": float((check[..., b] > a.tol_db).mean()),
                 "over_tol_share": float((error[..., b] > a.tol_db).mean())}
                for b, f in enumerate(f_nom) if in_band[b]],
        }
        out["checks"].append(row)
        print(f"cuts {', '.join(f'{x:g}' for x in cuts)}: {row['bands_over_tol']} of "
              f"{row['bands']} (scenario, receiver, band) over {a.tol_db:g} dB; the check flags "
              f"{row['detected']} of them, {row['false_alarms']} false alarms; largest error it "
              f"passes {row['largest_missed_error_db']:.2f} dB (within 10 / 20 dB of the "
              f"receiver's strongest band: "
              f"{row['largest_missed_error_db_within_10db_of_strongest_band']:.2f} / "
              f"{row['largest_missed_error_db_within_20db_of_strongest_band']:.2f} dB)")
        print("  band [Hz]  error median/max  check median/max  flagged  over tol")
        for p in row["per_band"]:
            print(f"  {p['f_nominal_hz']:7g}  {p['error_median_db']:6.2f} {p['error_max_db']:6.2f}"
                  f"  {p['check_median_db']:6.2f} {p['check_max_db']:6.2f}"
                  f"  {p['flagged_share']:6.1%}  {p['over_tol_share']:6.1%}")
    out["wall_s"] = time.perf_counter() - t0
    write_json(a.json, out)
    print(f"wrote {a.json} ({out['wall_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
