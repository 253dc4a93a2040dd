"""Convergence study of the FE soil model on Lamb's problem (configs/verification/lamb.toml).

Runs the verification config at several element sizes, compares every receiver's vertical and
radial surface displacement with Pekeris's closed form convolved with the same Ricker force
(vtts_jax.verification.lamb), prints a table, writes JSON and a figure:

    python benchmarks/lamb_study.py                       # h = 0.5, 0.4, 0.25 m
    python benchmarks/lamb_study.py --sizes 0.5 0.4 0.25 0.2 --out out/lamb_study \
        --figure docs/verification_lamb.png
    python benchmarks/lamb_study.py --formulation full --out out/lamb_study_full
    python benchmarks/lamb_study.py --order 4 --sizes 2 1.333 1 --out out/lamb_sem4

JSON (``OUT/lamb_study.json``): per size the mesh counts, dt, steps, wall/compile time, million
element updates per second, and per receiver r [m] and the relative L2 errors of u_z and u_r
over the whole record; per receiver the observed convergence rates (log-log slopes between
successive sizes and a least-squares fit over all).
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np

from vtts_jax.config import load_toml
from vtts_jax.io import save_figure, write_json
from vtts_jax.verification import lamb

ROOT = Path(__file__).resolve().parents[1]


def run(config: Path, sizes: list[float], formulation: str | None = None,
        order: int | None = None, rule_fmax: float | None = None) -> dict:
    cfg = load_toml(config)
    if rule_fmax is not None:
        # mesh.fmax_hz only sets the element size rule: a lower value lets a convergence
        # study use elements coarser than the rule allows at the config's frequency
        cfg.setdefault("mesh", {})["fmax_hz"] = float(rule_fmax)
    if formulation is not None:
        cfg.setdefault("solver", {})["formulation"] = formulation
    if order is not None:
        cfg.setdefault("mesh", {})["order"] = int(order)
    case = lamb.lamb_case(cfg)
    study: dict = {"config": str(config), "sizes": sizes, "runs": [],
                   "order": int(cfg.get("mesh", {}).get("order", 1)),
                   "rule_fmax_hz": cfg.get("mesh", {}).get("fmax_hz"),
                   "formulation": cfg.get("solver", {}).get("formulation", "incompatible")}
    traces = {}
    for h in sizes:
        t0 = time.perf_counter()
        res = lamb.solve_config(cfg, element_size=h, progress=True)
        total = time.perf_counter() - t0
        cmp = lamb.compare_with_reference(case, res.t, res.coords, res.displacement)
        mesh = res.info["mesh"]
        per_step = res.wall_time / max(res.steps_done, 1)
        entry = {
            "element_size": h,
            "n_elements": mesh.n_elements,
            "n_dofs": 3 * mesh.n_nodes,
            "dt": res.dt,
            "n_steps": res.steps_done,
            "wall_time_s": res.wall_time,
            "compile_time_s": res.compile_time,
            "total_time_s": total,
            "million_element_updates_per_s": mesh.n_elements / per_step / 1e6,
            "receivers": [
                {k: c[k] for k in ("r", "coords", "error_uz", "error_ur",
                                   "tangential_over_radial_peak")}
                for c in cmp
            ],
        }
        study["runs"].append(entry)
        traces[h] = (res.t, cmp, res.info["names"])
        print(f"h = {h:g} m: {mesh.n_elements} elements, {res.steps_done} steps of "
              f"{res.dt:.3e} s, wall {res.wall_time:.1f} s (compile {res.compile_time:.1f} s), "
              f"{entry['million_element_updates_per_s']:.1f} M element updates/s", flush=True)
        for name, c in zip(res.info["names"], cmp, strict=True):
            print(f"   {name:>9s} r = {c['r']:5.2f} m   u_z {100 * c['error_uz']:6.2f} %   "
                  f"u_r {100 * c['error_ur']:6.2f} %", flush=True)
    study["rates"] = rates(study)
    return study, traces


def rates(study: dict) -> list[dict]:
    """Observed orders per receiver and component: successive slopes and a least-squares fit."""
    hs = np.array([r["element_size"] for r in study["runs"]])
    out = []
    for i, rec in enumerate(study["runs"][0]["receivers"]):
        row = {"r": rec["r"]}
        for key in ("error_uz", "error_ur"):
            e = np.array([r["receivers"][i][key] for r in study["runs"]])
            slopes = [math.log(e[k] / e[k + 1]) / math.log(hs[k] / hs[k + 1])
                      for k in range(len(hs) - 1)]
            fit = float(np.polyfit(np.log(hs), np.log(e), 1)[0]) if len(hs) > 1 else float("nan")
            row[key.replace("error", "rate")] = {"successive": slopes, "fit": fit}
        out.append(row)
    return out


def figure(study: dict, traces: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    h_fine = min(traces)
    t, cmp, names = traces[h_fine]
    n = len(cmp)
    fig = plt.figure(figsize=(12, 2.2 * n + 3.5))
    gs = fig.add_gridspec(n + 2, 2)
    for i, (c, name) in enumerate(zip(cmp, names, strict=True)):
        for j, comp in enumerate(("uz", "ur")):
            ax = fig.add_subplot(gs[i, j])
            ax.plot(t, 1e6 * c[f"{comp}_ref"], "k-", lw=1.6, label="Pekeris * Ricker")
            for h in sorted(traces, reverse=True):
                ax.plot(traces[h][0], 1e6 * traces[h][1][i][f"{comp}_fe"], lw=0.9,
                        label=f"FE h = {h:g} m")
            label = "u_z" if comp == "uz" else "u_r"
            ax.set_ylabel(f"{label} [um]")
            ax.set_title(f"{name}: r = {c['r']:.2f} m, {label} (error at h = {h_fine:g} m: "
                         f"{100 * c['error_' + comp]:.2f} %)", fontsize=8)
            ax.grid(alpha=0.3)
            if i == 0 and j == 0:
                ax.legend(fontsize=7)
            if i == n - 1:
                ax.set_xlabel("t [s]")
    hs = np.array([r["element_size"] for r in study["runs"]])
    for j, key in enumerate(("error_uz", "error_ur")):
        ax = fig.add_subplot(gs[n:, j])
        for i, name in enumerate(names):
            e = [r["receivers"][i][key] for r in study["runs"]]
            ax.loglog(hs, e, "o-", label=name)
        ax.loglog(hs, 0.05 * (hs / hs.min()) ** 2, "k--", lw=0.8, label="slope 2")
        ax.axhline(0.05, color="r", lw=0.8, ls=":", label="5 %")
        ax.set_xlabel("element size h [m]")
        ax.set_ylabel("relative L2 error " + ("u_z" if j == 0 else "u_r"))
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--config", default=str(ROOT / "configs" / "verification" / "lamb.toml"))
    ap.add_argument("--sizes", type=float, nargs="+", default=[0.5, 0.4, 0.25])
    ap.add_argument("--out", default=str(ROOT / "out" / "lamb_study"))
    ap.add_argument("--figure", default=None, help="PNG path (default OUT/lamb_study.png)")
    ap.add_argument("--formulation", choices=("incompatible", "full"), default=None,
                    help="override solver.formulation (default: the config's)")
    ap.add_argument("--order", type=int, default=None,
                    help="override mesh.order (1 hex8, 2..6 GLL spectral elements)")
    ap.add_argument("--rule-fmax", type=float, default=None,
                    help="override mesh.fmax_hz, which sets only the element size rule (to "
                         "study elements coarser than the rule allows)")
    args = ap.parse_args()
    sizes = sorted(args.sizes, reverse=True)
    study, traces = run(Path(args.config), sizes, args.formulation, args.order, args.rule_fmax)
    out = Path(args.out)
    write_json(out / "lamb_study.json", study)
    fig_path = Path(args.figure) if args.figure else out / "lamb_study.png"
    figure(study, traces, fig_path)
    print("observed orders (least-squares slope of log error vs log h):")
    for row in study["rates"]:
        print(f"   r = {row['r']:5.2f} m   u_z {row['rate_uz']['fit']:.2f}   "
              f"u_r {row['rate_ur']['fit']:.2f}")
    print(f"wrote {out / 'lamb_study.json'} and {fig_path}")


if __name__ == "__main__":
    main()
