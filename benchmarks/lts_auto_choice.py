"""Which time stepping `solver.time_stepping = "auto"` picks for each shipped soil model: the
levels found from the mesh, the predicted speed-up and the scheme, from the solver's setup alone
(nothing is time stepped).

    python benchmarks/lts_auto_choice.py [CONFIG ...]

Default: every config under configs/ with a soil model. The response stage's Green's functions
run single rate under "auto" whatever this says (docs/soil_lts.md, "Where it is the default").
Writes benchmarks/results/lts_auto_choice.json.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from vtts_jax.io import write_json  # noqa: E402

CONFIGS = (
    "configs/quickstart.toml", "configs/quickstart_soil.toml",
    "configs/calibration/mfs_benchmark.toml", "configs/calibration/mfs_benchmark_70m.toml",
    "configs/calibration/twin_small.toml", "configs/verification/lamb.toml",
    "configs/paper/convergence.toml", "configs/paper/h13.toml",
)
SOIL_TABLES = ("domain", "mesh", "tunnel", "layers", "materials", "absorbing", "time", "solver")


def choice(path: Path) -> dict:
    """The setup's time stepping for the soil model of the config at ``path``."""
    import jax.numpy as jnp
    from paper_hex8 import load_config

    from vtts_jax.soil.mesh.build import build_mesh
    from vtts_jax.soil.mesh.config import parse_geometry
    from vtts_jax.soil.run_config import parse_run, solver_options
    from vtts_jax.soil.solver.simulate import SoilSolver

    cfg = load_config(path)  # the depth configs on the paper's hex8 mesh
    soil = {k: v for k, v in cfg.items() if k in SOIL_TABLES}
    spec = parse_geometry(soil, base_dir=path.parent)
    run = parse_run({k: v for k, v in soil.items() if k in ("absorbing", "time", "solver")})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mesh, table, _ = build_mesh(spec)
    opts = solver_options(run)
    t0 = time.perf_counter()
    solver = SoilSolver(mesh, table, dtype=jnp.float32, **opts)
    info = solver.time_stepping_info()
    return {"config": str(path.relative_to(ROOT)), "elements": mesh.n_elements,
            "absorbing": run["absorbing"].kind if run["absorbing"].enabled else "none",
            "requested": opts["time_stepping"], "setup_s": time.perf_counter() - t0, **info}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("configs", nargs="*", default=list(CONFIGS))
    ap.add_argument("--out", default=str(ROOT / "benchmarks/results/lts_auto_choice.json"))
    args = ap.parse_args(argv)
    rows = []
    for c in args.configs:
        row = choice((ROOT / c).resolve() if not Path(c).is_absolute() else Path(c))
        rows.append(row)
        gain = row.get("predicted_speedup")
        print(f"{row['config']}: {row['elements']:,} elements, {row['absorbing']}: "
              f"{row['scheme']}" + (f" (p = {row['levels'][1]['substeps']}, predicted "
                                    f"{gain:.2f}x)" if gain else ""))
    write_json(args.out, {"rows": rows})
    print(f"wrote {args.out}")
    return {"rows": rows}


if __name__ == "__main__":
    main()
