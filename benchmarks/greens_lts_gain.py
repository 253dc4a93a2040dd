"""The Green's-function FE run with local time stepping against single rate, in one process:
FE wall time, record length (the energy criterion's), and the passage metrics of one scenario
superposed from each (docs/soil_lts.md, "Where it is the default": the response stage's
Green's functions).

    python benchmarks/greens_lts_gain.py --config configs/quickstart.toml
    python benchmarks/greens_lts_gain.py --depth 13      # a paper-study Green's run

Metrics are compared twice: each passage from its scheme's own energy-ended record (what a user
gets), and both from the records' common length (the schemes' own difference, without that of
their criteria). ``--record S`` caps both records at S seconds with the criterion at its
smallest (1e-8).
``--depth H`` takes the hex8 paper study's model of that depth (benchmarks/paper_study.py
--hex8: the half model of configs/paper/h{H}.toml on the paper's 1 m hex8 mesh, 1 ms samples).
Each scheme computes its Green's functions from an empty cache (``time_stepping = "auto"`` and
``"single"``, the rest of the config as given), then one passage (the config's [scenario]) is
superposed from each with the same track forces and its metrics compared at every receiver of
the surface line. Nothing else should run on the machine meanwhile. Writes
benchmarks/results/greens_lts_gain_<name>.json.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import tempfile
import time
import tomllib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

METRICS = ("peak_a_z_m_s2", "peak_v_z_m_s", "vlz_max_db_re_1e-6_m_s2", "vdb_max_db_re_2.54e-8_m_s")


def _config(args) -> tuple[dict, Path, str]:
    if args.depth is not None:
        from paper_study import Variant, paper_config

        cfg = paper_config(args.depth, Variant(hex8=True))  # the paper's hex8 mesh
        return cfg, ROOT / "configs" / "paper", f"h{args.depth}"
    path = Path(args.config)
    with open(path, "rb") as fh:
        cfg = tomllib.load(fh)
    return cfg, path.parent, path.stem


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=str(ROOT / "configs" / "quickstart.toml"))
    ap.add_argument("--depth", type=int, default=None)
    ap.add_argument("--record", type=float, default=None,
                    help="the same Green's record of this many seconds for both schemes (no "
                    "energy criterion): the schemes' own difference")
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)

    from vtts_jax.io import write_json
    from vtts_jax.metrics import receiver_metrics
    from vtts_jax.response.config import parse_run_config
    from vtts_jax.response.greens import ARRAYS
    from vtts_jax.response.passage import run_track, superpose_passage
    from vtts_jax.response.run import Stages, prepare, scenario_list

    cfg, base_dir, name = _config(args)
    cfg.setdefault("response", {})["map"] = False
    if args.record is not None:
        cfg["response"].update(max_record=args.record, energy_tolerance=1e-8)
        name += f"_record{args.record:g}"
    rows, preps, forces = {}, {}, None
    with tempfile.TemporaryDirectory() as tmp:
        for mode in ("auto", "single"):
            c = json.loads(json.dumps(cfg))
            c.setdefault("solver", {})["time_stepping"] = mode
            c["response"]["cache_dir"] = str(Path(tmp) / mode)
            rc = parse_run_config(c, base_dir)
            speeds, classes, seeds = scenario_list(rc, sweep=False)
            t0 = time.perf_counter()
            preps[mode] = prep = prepare(rc, speeds, Stages(5, enabled=False), progress=False)
            prep_s = time.perf_counter() - t0
            info = prep.greens.info
            ts = info["time_stepping"]
            rows[mode] = {
                "scheme": ts["scheme"], "time_stepping": ts,
                "elements": prep.soil.mesh.n_elements,
                "record_length_s": info["record_length_s"],
                "stopped_by": info.get("stopped_by"),
                "energy_ratio_at_end": info.get("energy_ratio_at_end"),
                "fe_wall_s": info.get("wall_s"),
                "fe_setup_s": info.get("setup_s"),
                "fe_compile_s": info.get("compile_s"),
                "fe_run_s": info.get("run_s"),
                "prepare_s": prep_s,
            }
            print(f"{name} {mode:6s} ({ts['scheme']}): record {info['record_length_s']:.3f} s, "
                  f"FE {info['wall_s']:.1f} s (set-up {info['setup_s']:.1f}, compile "
                  f"{info['compile_s']:.1f}, run {info['run_s']:.1f}), prepare (mesh, set-up, "
                  f"Green's, track model) {prep_s:.1f} s", flush=True)
            if forces is None:
                forces = run_track(prep.track_model, speeds, classes, seeds, batch=1)
    n_common = min(p.greens.t.size for p in preps.values())

    def passage_metrics(common: bool) -> dict:
        out = {}
        for mode, prep in preps.items():
            g = prep.greens
            if common:
                # equal records: the schemes' own difference, not their criteria's
                g = dataclasses.replace(g, t=g.t[:n_common], **{
                    a: getattr(g, a)[..., :n_common] for a in ARRAYS})
            rec = superpose_passage(g, forces, prep.layout, float(prep.soil.mesh.dx),
                                    prep.soil.n_line, False)
            dt = float(rec.t[1] - rec.t[0])
            m = receiver_metrics(dt, rec.line["velocity"], rec.line["acceleration"],
                                 fmax_valid_hz=prep.soil.fmax_hz)
            out[mode] = {k: np.asarray(m[k][0]) for k in METRICS}
        return out

    def differences(metrics: dict) -> dict:
        diff = {}
        for k in METRICS:
            a, s = metrics["auto"][k], metrics["single"][k]
            if "db" in k:
                diff[k + "_max_abs_db"] = float(np.max(np.abs(a - s)))
            else:
                diff[k + "_max_rel"] = float(np.max(np.abs(a / s - 1.0)))
        return diff

    metrics = passage_metrics(False)
    common = passage_metrics(True)
    diff, diff_common = differences(metrics), differences(common)
    record_common = float(n_common * preps["auto"].greens.dt)
    out = {
        "case": name, "auto": rows["auto"], "single": rows["single"],
        "fe_wall_ratio_single_over_auto": rows["single"]["fe_wall_s"] / rows["auto"]["fe_wall_s"],
        "fe_run_ratio_single_over_auto": rows["single"]["fe_run_s"] / rows["auto"]["fe_run_s"],
        "metrics_auto_vs_single": diff,
        "record_common_s": record_common,
        "metrics_auto_vs_single_common_record": diff_common,
        "metrics": {mode: {k: v.tolist() for k, v in m.items()} for mode, m in metrics.items()},
        "metrics_common_record": {mode: {k: v.tolist() for k, v in m.items()}
                                  for mode, m in common.items()},
        "load_average_1min_at_end": os.getloadavg()[0],
    }
    print(f"{name}: FE wall single / auto = {out['fe_wall_ratio_single_over_auto']:.2f} (run "
          f"loop {out['fe_run_ratio_single_over_auto']:.2f}); "
          + ", ".join(f"{k} {v:.3g}" for k, v in diff.items()), flush=True)
    print(f"{name}: over the common {record_common:.3f} s of both records: "
          + ", ".join(f"{k} {v:.3g}" for k, v in diff_common.items()), flush=True)
    path = Path(args.out or ROOT / "benchmarks" / "results" / f"greens_lts_gain_{name}.json")
    write_json(path, out)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
