"""Behaviour of the shipped configs, recorded by one version of the code and compared with
another's: what a refactor must leave unchanged (to rounding).

    python benchmarks/behaviour_compare.py record OUT.npz [--duration 0.05] [--skip-main]
    python benchmarks/behaviour_compare.py compare BEFORE.npz AFTER.npz [--json FILE]

``record`` runs, with the code it is run with (run it from a checkout of each version):

* ``vtts soil``'s path (the config -> solver factory, ``SoilSolver.run``) on every shipped soil
  config, in float64, the first ``--duration`` seconds of each: the receivers' displacement and
  velocity, the step, the scheme;
* the differentiable path (``SoilSolver.records`` -> ``solve``) on the quickstart soil model,
  float64, 200 steps;
* the main job ``vtts run configs/quickstart.toml`` (float32, its own settings): the wheel-rail
  forces, the receivers' histories and the metrics.

``compare`` prints, per quantity, the largest relative difference ``max|a - b| / max|a|`` and
writes them as JSON (``--json``); float64 quantities should agree to 1e-12, float32 ones to
the rounding of a reordered sum.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import sys
import tempfile
import tomllib
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SOIL_CONFIGS = ["configs/quickstart_soil.toml", "configs/verification/lamb.toml",
                "configs/paper/mfs_benchmark.toml", "configs/paper/h13.toml"]


def _soil(out: dict, duration: float) -> None:
    import jax

    from vtts_jax.soil.factory import from_config

    for rel in SOIL_CONFIGS:
        cfg = tomllib.loads((ROOT / rel).read_text())
        cfg.setdefault("time", {})["dtype"] = "float64"
        cfg["time"]["duration"] = min(float(cfg["time"].get("duration", duration)), duration)
        name = Path(rel).stem
        with jax.enable_x64(True), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            solver, run, _ = from_config(cfg, (ROOT / rel).parent)
            res = solver.run(solver.n_steps_for(cfg["time"]["duration"]), progress=False)
        out[f"{name}.displacement"] = res.displacement
        out[f"{name}.velocity"] = res.velocity
        out[f"{name}.dt"] = np.array(res.dt)
        out[f"{name}.lts_p"] = np.array(0 if solver.lts_levels is None else solver.lts_levels.p)
        print(f"{name}: {res.steps_done} steps of {res.dt:.4g} s, |v|max "
              f"{np.abs(res.velocity).max():.4g} m/s", flush=True)
        if rel == "configs/quickstart_soil.toml":
            with jax.enable_x64(True):
                sol = solver.records(solver.materials, 200)
            # receivers first (versions before the one result type returned time first)
            first = (1, 0, 2) if sol.displacement.shape[0] == 200 else (0, 1, 2)
            out["solve.displacement"] = np.transpose(np.asarray(sol.displacement), first)
            out["solve.velocity"] = np.transpose(np.asarray(sol.velocity), first)


def _main_job(out: dict) -> None:
    from vtts_jax.cli import main

    with tempfile.TemporaryDirectory() as tmp:
        # a fresh Green's cache: a cached run of the other version would be read back
        text = (ROOT / "configs/quickstart.toml").read_text().replace(
            "[response]\n", f"[response]\ncache_dir = {json.dumps(str(Path(tmp) / 'cache'))}\n")
        cfg = Path(tmp) / "quickstart.toml"
        cfg.write_text(text)
        rc = main(["run", str(cfg), "--out", str(Path(tmp) / "run")])
        tmp = str(Path(tmp) / "run")
        if rc not in (0, None):
            raise SystemExit(f"vtts run failed: {rc}")
        h = np.load(Path(tmp) / "histories.npz")
        for k in h.files:
            if h[k].dtype.kind == "f":
                out[f"main.{k}"] = h[k]
        with open(Path(tmp) / "metrics.csv") as fh:
            rows = list(csv.DictReader(fh))
        for col in rows[0]:
            try:
                out[f"main.metrics.{col}"] = np.array([float(r[col]) for r in rows])
            except ValueError:
                pass
        forces = Path(tmp) / "forces.npz"
        if forces.is_file():
            f = np.load(forces)
            for k in f.files:
                if f[k].dtype.kind == "f":
                    out[f"main.forces.{k}"] = f[k]


def record(path: Path, duration: float, skip_main: bool) -> None:
    out: dict[str, np.ndarray] = {}
    _soil(out, duration)
    if not skip_main:
        _main_job(out)
    tmp = path.with_suffix(".tmp.npz")
    np.savez(tmp, **out)
    os.replace(tmp, path)
    print(f"wrote {path} ({len(out)} arrays)")


def compare(a_path: Path, b_path: Path, json_path: Path | None) -> int:
    a, b = np.load(a_path), np.load(b_path)
    rows = {}
    for k in sorted(set(a.files) | set(b.files)):
        if k not in a.files or k not in b.files:
            rows[k] = {"missing_in": "before" if k not in a.files else "after"}
            continue
        x, y = a[k].astype(np.float64), b[k].astype(np.float64)
        if x.shape != y.shape:
            rows[k] = {"shape_before": list(x.shape), "shape_after": list(y.shape)}
            continue
        scale = float(np.abs(x).max()) if x.size else 0.0
        diff = float(np.abs(x - y).max()) if x.size else 0.0
        rows[k] = {"max_abs": scale, "max_rel_diff": diff / scale if scale > 0 else diff}
    for k, r in rows.items():
        print(f"{k:48s} " + (f"{r['max_rel_diff']:.3e}" if "max_rel_diff" in r else str(r)))
    if json_path is not None:
        json_path.write_text(json.dumps({"before": str(a_path), "after": str(b_path),
                                         "quantities": rows}, indent=1))
    return 0


def _cli(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("record")
    r.add_argument("out", type=Path)
    r.add_argument("--duration", type=float, default=0.05, help="soil record length [s]")
    r.add_argument("--skip-main", action="store_true", help="not the vtts run main job")
    c = sub.add_parser("compare")
    c.add_argument("before", type=Path)
    c.add_argument("after", type=Path)
    c.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    if args.cmd == "record":
        record(args.out, args.duration, args.skip_main)
        return 0
    return compare(args.before, args.after, args.json)


if __name__ == "__main__":
    sys.exit(_cli(sys.argv[1:]))
