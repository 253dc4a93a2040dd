"""The cost of one depth's Green's functions on the shipped order-3 configs against the paper's
1 m hex8 mesh, in one process, each from an empty cache, with the same 0.5 s record
(paper_study.STUDY_MAX_RECORD) and today's defaults otherwise (local time stepping where it is
predicted faster, the stability check at set-up).

    python benchmarks/paper_greens_cost.py [--depth 13] [--json benchmarks/results/...json]

Nothing else should run on the machine meanwhile. Prints and writes (atomically) per
discretisation the set-up, compile and run walls [s], the steps and the scheme, and the ratio of
the order-3 walls to hex8's.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def one(depth: int, hex8: bool, cache_dir: str) -> dict:
    from paper_study import STUDY_MAX_RECORD, Variant, greens_of, paper_config

    cfg = paper_config(depth, Variant(hex8=hex8))
    cfg["response"].update(max_record=STUDY_MAX_RECORD, cache_dir=cache_dir)
    t0 = time.perf_counter()
    _, _, g, _, reused, t_build = greens_of(cfg, progress=False)
    wall = time.perf_counter() - t0 - t_build
    assert not reused, "the cache must be empty"
    info = g.info
    ts = info.get("time_stepping", {})
    return {"mesh": "hex8, 1 m" if hex8 else "order 3, 3 m (configs)",
            "elements": int(info["n_elements"]), "record_s": info["record_length_s"],
            "runs": int(info.get("class_runs", info.get("load_plane_classes", 1))),
            "steps_per_run": int(info["steps"]), "dt_s": info["dt"],
            "scheme": ts.get("scheme"), "build_s": t_build, "greens_wall_s": wall,
            "setup_s": info.get("setup_s"), "compile_s": info.get("compile_s"),
            "run_s": info.get("run_s"), "energy_ratio_at_end": info["energy_ratio_at_end"]}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--depth", type=int, default=13)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    out = {"command": "python benchmarks/paper_greens_cost.py " + " ".join(sys.argv[1:]),
           "depth_m": args.depth, "rows": []}
    for hex8 in (True, False):
        with tempfile.TemporaryDirectory() as tmp:
            row = one(args.depth, hex8, tmp)
        out["rows"].append(row)
        print(f"{row['mesh']}: {row['elements']:,} elements, {row['runs']} run(s) x "
              f"{row['steps_per_run']} steps of {row['dt_s']:.3g} s ({row['scheme']}), "
              f"Green's {row['greens_wall_s']:.0f} s (set-up {row['setup_s']:.0f}, compile "
              f"{row['compile_s']:.0f}, run {row['run_s']:.0f}); model built in "
              f"{row['build_s']:.0f} s", flush=True)
    h, n = out["rows"]
    out["order3_over_hex8"] = {k: n[k] / h[k] for k in ("greens_wall_s", "run_s")}
    print("order 3 / hex8: Green's wall {greens_wall_s:.2f}x, run {run_s:.2f}x".format(
        **out["order3_over_hex8"]))
    path = args.json or ROOT / "benchmarks" / "results" / f"paper_greens_cost_h{args.depth}.json"
    from vtts_jax.io import write_json

    write_json(path, out)
    print(f"wrote {path}")
    return out


if __name__ == "__main__":
    main()
