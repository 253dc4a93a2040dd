"""Local time stepping against single rate over a whole record, both in one process: wall time
per simulated second, peak memory and the receivers' difference (docs/soil_lts.md, "Whole
records").

    python benchmarks/lts_whole_record.py [--cases NAME ...] [--duration S] [--out FILE.json]

Each case is its shipped config with its own loads and receivers, set up as `vtts soil` sets it
up (float32, its [solver] table; the record ``--duration`` long, 1 s by default), run once with
``time_stepping = "auto"`` (LTS where it pays, after the stability check) and once with
``"single"``, one after the other in this process. Wall times are the run loops' own
(compilation excluded, reported apart); set-up includes the stability check. Peak memory is the
process's resident set sampled every 50 ms during each set-up and run, minus the resident set
before the first set-up. Nothing else should run on the machine meanwhile.
Writes benchmarks/results/lts_whole_record.json (one entry per case, rewritten after each).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import threading
import time
import warnings
from pathlib import Path

import numpy as np
from paper_hex8 import load_config

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

CASES = {
    "h13": ("configs/paper/h13.toml", {}),
    "h13_no_base": ("configs/paper/h13.toml", {"base_material": ""}),
    "mfs_benchmark_70m": ("configs/calibration/mfs_benchmark_70m.toml", {}),
    "mfs_benchmark": ("configs/paper/mfs_benchmark.toml", {}),
}


def _rss_bytes() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


class PeakRSS:
    """The largest resident set [bytes] seen while the block runs (sampled every 50 ms)."""

    def __enter__(self):
        self.peak = _rss_bytes()
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._watch, daemon=True)
        self._t.start()
        return self

    def _watch(self):
        while not self._stop.wait(0.05):
            self.peak = max(self.peak, _rss_bytes())

    def __exit__(self, *exc):
        self._stop.set()
        self._t.join()
        self.peak = max(self.peak, _rss_bytes())


def _one(cfg: dict, mode: str, duration: float, base_rss: int) -> tuple[dict, np.ndarray]:
    import jax.numpy as jnp

    from vtts_jax.soil.mesh.build import build_mesh
    from vtts_jax.soil.mesh.config import parse_geometry
    from vtts_jax.soil.run_config import build_loads, parse_run, receiver_points, solver_options
    from vtts_jax.soil.solver.simulate import SoilSolver

    cfg = json.loads(json.dumps(cfg))
    cfg.setdefault("solver", {})["time_stepping"] = mode
    cfg.setdefault("time", {})["duration"] = duration
    spec = parse_geometry(cfg)
    run = parse_run(cfg)
    with PeakRSS() as mem_setup, warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        t0 = time.perf_counter()
        mesh, materials, _ = build_mesh(spec)
        pts, names, keys = receiver_points(run)
        solver = SoilSolver(mesh, materials, loads=build_loads(mesh, run), receivers=pts,
                            receiver_keys=keys, receiver_names=names, dtype=jnp.float32,
                            **solver_options(run))
        setup_s = time.perf_counter() - t0
    n_steps = solver.n_steps_for(duration)
    with PeakRSS() as mem_run:
        res = solver.run(n_steps, progress=False)
    info = solver.time_stepping_info()
    row = {
        "time_stepping": mode,
        "scheme": info["scheme"],
        "time_stepping_info": info,
        "warnings": [str(w.message) for w in caught],
        "n_elements": mesh.n_elements,
        "n_dofs": 3 * mesh.n_nodes,
        "dt": solver.dt,
        "n_steps": n_steps,
        "steps_done": res.steps_done,
        "complete": res.complete,
        "setup_s": setup_s,
        "compile_s": res.compile_time,
        "run_s": res.wall_time,
        "run_s_per_simulated_s": res.wall_time / (res.steps_done * solver.dt),
        "peak_rss_setup_gb": (mem_setup.peak - base_rss) / 1e9,
        "peak_rss_run_gb": (mem_run.peak - base_rss) / 1e9,
        "receivers": names,
    }
    v = np.asarray(res.velocity)
    t = np.asarray(res.t)
    del solver, res
    return row, (t, v)


def case(name: str, duration: float) -> dict:
    path, tunnel = CASES[name]
    cfg = load_config(path)  # the depth configs on the paper's hex8 mesh
    cfg["tunnel"].update(tunnel)
    cfg.setdefault("output", {})["figure"] = False
    base = _rss_bytes()
    rows, recs = {}, {}
    for mode in ("auto", "single"):
        rows[mode], recs[mode] = _one(cfg, mode, duration, base)
        r = rows[mode]
        print(f"{name:18s} {mode:6s} ({r['scheme']:6s}) {r['steps_done']:6d} steps of "
              f"{r['dt']:.3g} s: run {r['run_s']:.1f} s ({r['run_s_per_simulated_s']:.1f} s per "
              f"simulated s), set-up {r['setup_s']:.1f} s, compile {r['compile_s']:.1f} s, "
              f"peak RSS {r['peak_rss_run_gb']:.2f} GB", flush=True)
    # the receivers' v_z of both schemes on the coarser record's times
    (ta, va), (ts, vs) = recs["auto"], recs["single"]
    diff = {}
    for i, rn in enumerate(rows["auto"]["receivers"]):
        ref = np.interp(ta, ts, vs[i, :, 2])
        diff[rn] = float(np.linalg.norm(va[i, :, 2] - ref) / np.linalg.norm(ref))
    a, s = rows["auto"], rows["single"]
    out = {
        "config": path, "tunnel": tunnel, "duration_s": duration, "auto": a, "single": s,
        "speedup_run_per_simulated_s": s["run_s_per_simulated_s"] / a["run_s_per_simulated_s"],
        "speedup_incl_setup_and_compile": (s["run_s"] + s["setup_s"] + s["compile_s"])
        / (a["run_s"] + a["setup_s"] + a["compile_s"]),
        "peak_rss_ratio": a["peak_rss_run_gb"] / s["peak_rss_run_gb"],
        "rel_l2_vz_auto_vs_single": diff,
        "load_average_1min_at_end": os.getloadavg()[0],
    }
    print(f"{name:18s} speed-up {out['speedup_run_per_simulated_s']:.2f}x per simulated s "
          f"({out['speedup_incl_setup_and_compile']:.2f}x with set-up and compilation); "
          f"largest rel. L2 of v_z {max(diff.values()):.3%}", flush=True)
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases", nargs="+", default=["mfs_benchmark_70m", "h13"],
                    choices=list(CASES))
    ap.add_argument("--duration", type=float, default=1.0)
    ap.add_argument("--out", default=str(ROOT / "benchmarks/results/lts_whole_record.json"))
    args = ap.parse_args(argv)
    out = Path(args.out)
    results = json.loads(out.read_text()) if out.exists() else {}
    results["host_cpus"] = os.cpu_count()
    results.setdefault("cases", {})
    for name in args.cases:
        results["cases"][name] = case(name, args.duration)
        tmp = out.with_suffix(".tmp")
        tmp.write_text(json.dumps(results, indent=1))
        tmp.replace(out)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
