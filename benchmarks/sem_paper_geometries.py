"""The set-up of the paper's layered tunnel models at order N: the time-stepping scheme it
chooses and the stability check of its one-step map.

Each of configs/paper/h9.toml, h13, h17 and h21 (layered soil, lining and base, the concrete
base crossing the x-end layers, PML, 100 m long) is set up with ``[mesh] order`` and
``element_size`` changed, and ``mesh.fmax_hz`` lowered to ``--rule-fmax`` (it sets only the size
rule, so that the order-N element size is allowed); nothing is run. Prints and writes per model
the scheme ("lts" or "single"), the step, the spectral radius per step of the set-up's check,
any fallback, the unknowns and the set-up wall:

    python benchmarks/sem_paper_geometries.py --order 3 --element-size 3 --rule-fmax 20

Writes benchmarks/results/sem_paper_geometries.json (atomic) after every model.
"""

from __future__ import annotations

import argparse
import copy
import json
import time
import warnings
from pathlib import Path

from vtts_jax.config import load_toml
from vtts_jax.io import write_json

ROOT = Path(__file__).resolve().parents[1]
MODELS = ("h9", "h13", "h17", "h21")


def set_up(name: str, order: int, element_size: float, rule_fmax: float) -> dict:
    from vtts_jax.soil.factory import from_config

    path = ROOT / "configs" / "paper" / f"{name}.toml"
    cfg = copy.deepcopy(load_toml(path))
    cfg["mesh"].update(order=order, element_size=element_size, fmax_hz=rule_fmax)
    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        solver, _, report = from_config(cfg, base_dir=path.parent)
    info = solver.info
    ts = info.time_stepping_info()
    stability = ts.get("stability") or {}
    return {"model": name, "order": order, "element_size_m": element_size,
            "rule_fmax_hz": rule_fmax, "scheme": ts.get("scheme"), "dt_s": info.dt,
            "spectral_radius": stability.get("spectral_radius"),
            "growth_rate_per_s": stability.get("growth_rate"),
            "fallback": ts.get("fallback"),
            "fallback_spectral_radius": (ts.get("fallback_stability") or {}).get(
                "spectral_radius"),
            "unknowns": int(report.n_dofs),
            "warnings": [str(w.message) for w in caught],
            "setup_wall_s": time.perf_counter() - t0}


def main(argv: list[str] | None = None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--order", type=int, default=3)
    ap.add_argument("--element-size", type=float, default=3.0)
    ap.add_argument("--rule-fmax", type=float, default=20.0)
    ap.add_argument("--models", nargs="+", default=list(MODELS))
    ap.add_argument("--out", default=str(ROOT / "benchmarks/results/sem_paper_geometries.json"))
    args = ap.parse_args(argv)
    out_path = Path(args.out)
    rows = json.loads(out_path.read_text()) if out_path.exists() else []
    for name in args.models:
        r = set_up(name, args.order, args.element_size, args.rule_fmax)
        print(f"{name} N={r['order']} h={r['element_size_m']} m: {r['scheme']}, dt "
              f"{r['dt_s']:.3g} s, spectral radius {r['spectral_radius']}, fallback "
              f"{r['fallback'] is not None}, {r['unknowns']} unknowns, set-up "
              f"{r['setup_wall_s']:.0f} s", flush=True)
        rows = [x for x in rows if not (x["model"] == name and x["order"] == r["order"]
                                        and x["element_size_m"] == r["element_size_m"])] + [r]
        write_json(out_path, rows)
    return rows


if __name__ == "__main__":
    main()
