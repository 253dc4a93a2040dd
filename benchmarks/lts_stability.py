"""Spectral radius of the one-step map that `auto` runs, per shipped PML geometry, with the
stiff concrete of the LTS fine level unstretched (the default) and stretched (the scheme that
diverged): docs/soil_lts.md, "Why it diverged".

    python benchmarks/lts_stability.py [--configs NAME ...] [--out FILE.json]

Each config is set up as `vtts soil` sets it up (float32, its [time] and [solver] tables;
configs/paper/h13.toml without its base, as the bare-ring case of the layered model), the
stability check at set-up (400 power-iteration steps). Prints one line per case, writes JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings
from pathlib import Path

from paper_hex8 import load_config

ROOT = Path(__file__).resolve().parents[1]
CASES = {
    "mfs_benchmark": ("configs/paper/mfs_benchmark.toml", {}),
    "mfs_benchmark_70m": ("configs/calibration/mfs_benchmark_70m.toml", {}),
    "h13_no_base": ("configs/paper/h13.toml", {"base_material": ""}),
}


def case(name: str, stretched: bool) -> dict:
    import jax.numpy as jnp

    from vtts_jax.soil.mesh.build import build_mesh
    from vtts_jax.soil.mesh.config import parse_geometry
    from vtts_jax.soil.run_config import parse_run, solver_options
    from vtts_jax.soil.solver.simulate import SoilSolver

    path, tunnel = CASES[name]
    cfg = load_config(path)  # the depth configs on the paper's hex8 mesh
    cfg["tunnel"].update(tunnel)
    for k in ("loads", "receivers", "train_loads"):
        cfg.pop(k, None)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mesh, materials, _ = build_mesh(parse_geometry(cfg))
        t0 = time.perf_counter()
        s = SoilSolver(mesh, materials, dtype=jnp.float32, lts_stretched_concrete=stretched,
                       **solver_options(parse_run(cfg)))
    info = s.time_stepping_info()
    return {"config": path, "tunnel": tunnel, "elements": mesh.n_elements,
            "concrete": "stretched" if stretched else "unstretched",
            "setup_s": time.perf_counter() - t0, "time_stepping": info}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--configs", nargs="+", default=list(CASES), choices=list(CASES))
    ap.add_argument("--out", default=str(ROOT / "benchmarks/results/lts_stability.json"))
    args = ap.parse_args(argv)
    rows = []
    for name in args.configs:
        for stretched in (False, True):
            r = case(name, stretched)
            ts = r["time_stepping"]
            fb = ts.get("fallback", "")
            rho = (ts["fallback_stability"] if fb else ts["stability"])["spectral_radius"]
            print(f"{name:18s} {r['concrete']:11s} scheme={ts['scheme']:6s} "
                  f"spectral radius {rho:.5f}" + ("  (fell back)" if fb else ""), flush=True)
            rows.append({"case": name, **r})
    out = Path(args.out)
    tmp = out.with_suffix(".tmp")
    tmp.write_text(json.dumps({"host_cpus": os.cpu_count(), "python": sys.version.split()[0],
                               "cases": rows}, indent=1))
    tmp.replace(out)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
