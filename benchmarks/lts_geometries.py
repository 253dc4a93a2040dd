"""Local time stepping against single rate on every kind of shipped geometry, the slow test's
cases (tests/soil/test_soil_lts_geometries.py; docs/soil_lts.md, "Measured stability"): a 20 Hz
Ricker at the invert for 1.5 s (the cut's length as the test's ``loaded_length``: 40 m half,
80 m full), surface receivers at y = 0, 4, 8 m, relative L2 of each receiver's velocity:

* ``like_for_like``: LTS against single rate with the same Rayleigh beta per section quad (the
  LTS run's ``beta_keep``, which gives the fine level's concrete its beta back): the test's
  comparison;
* ``policy``: LTS against single rate with its own stiffness-damping policy (no beta K in the
  concrete);
* ``lts_without_fine_beta``: LTS with ``lts_fine_beta=False`` against the policy reference;
* ``fine_beta_in_single_rate`` / ``fine_beta_in_lts``: what the fine level's beta changes in
  each scheme (single rate like-for-like against policy; LTS with against without).

``--dt-study`` also runs LTS at half and a quarter of its coarse step against the like-for-like
reference: an O(dt²) time error falls ~4x per halving, a spatial difference (the unstretched
concrete's reflection) does not. ``--length L`` overrides the cut's length.

    python benchmarks/lts_geometries.py [--cases ring-False-pml ...] [--dt-study] [--length L]
        [--out FILE.json]

Writes benchmarks/results/lts_geometries.json (atomically, after each case; a subset of cases
updates the file's other cases in place).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "soil"))
DURATION = 1.5


def relative_l2(a, b) -> list[float]:
    """Per receiver, ||v_a - v_b|| / ||v_b|| with ``b`` interpolated onto ``a``'s times."""
    import numpy as np

    out = []
    for k in range(a.velocity.shape[0]):
        bb = np.stack([np.interp(a.t, b.t, b.velocity[k, :, c]) for c in range(3)], axis=1)
        out.append(float(np.linalg.norm(a.velocity[k] - bb) / np.linalg.norm(bb)))
    return out


def main(argv=None) -> None:
    import numpy as np
    from test_soil_lts_geometries import CASES, _config, _solver, loaded_length

    names = [f"{k}-{h}-{a}" for k, h, a in CASES]
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases", nargs="*", default=names, choices=names)
    ap.add_argument("--dt-study", action="store_true")
    ap.add_argument("--length", type=float, default=None)
    ap.add_argument("--out", default=str(ROOT / "benchmarks/results/lts_geometries.json"))
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")  # the cut boxes break the mesher's size rules
    out = Path(args.out)
    rows = json.loads(out.read_text())["cases"] if out.exists() else {}  # a subset updates

    def timed_run(s):
        t0 = time.perf_counter()
        rec = s.run(s.n_steps_for(DURATION), progress=False)
        return rec, time.perf_counter() - t0

    def show(name, what, errs):
        print(f"{name:22s} {what:28s} {np.round(np.array(errs) * 100, 3)} %", flush=True)

    for name in args.cases:
        kind, half, absorbing = CASES[names.index(name)]
        length = loaded_length(half) if args.length is None else args.length
        cfg = _config(kind, half, absorbing, length=length)
        lts = _solver(cfg, time_stepping="lts")
        rec, wall = timed_run(lts)
        row = {"length_m": length,
               "lts": {"p": lts.lts_levels.p, "dt_s": lts.dt, "loop_wall_s": wall,
                       "spectral_radius": lts.stability.spectral_radius,
                       "fine_beta_quads": 0 if lts.lts_fine_beta_q is None
                       else int((lts.lts_fine_beta_q > 0).sum()),
                       "fine_beta_fraction_max": 0.0 if lts.lts_fine_beta_q is None
                       else float(lts.lts_fine_beta_q.max())}}
        refs = {}
        for ref_name, kw in (("like_for_like", {"stiffness_damping": lts.beta_keep}),
                             ("policy", {})):
            s = _solver(cfg, time_stepping="single", stability_check="off", **kw)
            refs[ref_name], wall = timed_run(s)
            row[ref_name] = {"dt_s": s.dt, "loop_wall_s": wall,
                             "relative_l2": relative_l2(rec, refs[ref_name])}
            show(name, f"LTS vs single ({ref_name})", row[ref_name]["relative_l2"])
        plain = _solver(cfg, time_stepping="lts", stability_check="off", lts_fine_beta=False)
        rec_plain, _ = timed_run(plain)
        row["lts_without_fine_beta"] = {"relative_l2": relative_l2(rec_plain, refs["policy"])}
        row["fine_beta_in_single_rate"] = {
            "relative_l2": relative_l2(refs["like_for_like"], refs["policy"])}
        row["fine_beta_in_lts"] = {"relative_l2": relative_l2(rec, rec_plain)}
        for key in ("lts_without_fine_beta", "fine_beta_in_single_rate", "fine_beta_in_lts"):
            show(name, key, row[key]["relative_l2"])
        if args.dt_study:
            row["dt_study"] = {}
            for f in (2, 4):
                s = _solver(cfg, time_stepping="lts", stability_check="off", dt=lts.dt / f,
                            stiffness_damping=lts.beta_keep)
                r, _ = timed_run(s)
                row["dt_study"][f"dt/{f}"] = {
                    "dt_s": s.dt, "p": None if s.lts_levels is None else s.lts_levels.p,
                    "relative_l2": relative_l2(r, refs["like_for_like"])}
                show(name, f"LTS at dt/{f} vs like-for-like", row["dt_study"][f"dt/{f}"][
                    "relative_l2"])
        rows[name] = row
        tmp = out.with_suffix(".tmp")
        tmp.write_text(json.dumps({"duration_s": DURATION, "receivers_y_m": [0, 4, 8],
                                   "dtype": "float32", "cases": rows}, indent=2))
        tmp.replace(out)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
