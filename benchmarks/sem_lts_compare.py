"""Local time stepping against single rate on an order-N tunnel model (issue 23).

The same config is run twice in one process, back to back: ``solver.time_stepping = "auto"``
(local time stepping where the set-up predicts a gain) and ``"single"``. Prints and writes
(JSON) each run's scheme, step, steps, run wall and compile time, the gain (single-rate run wall
over LTS run wall) and the relative L2 difference of the receivers' displacement (the
single-rate record interpolated to the LTS record's times):

    python benchmarks/sem_lts_compare.py --order 2 --duration 0.25 \
        --out benchmarks/results/sem_lts_compare_n2.json

Default config: configs/quickstart_soil.toml with ``--element-size`` 2 m and ``mesh.fmax_hz``
lowered to ``--rule-fmax`` (it sets only the size rule) so that the order-N element size is
allowed.
"""

from __future__ import annotations

import argparse
import copy
import platform
import time
from pathlib import Path

import numpy as np

from vtts_jax.config import load_toml
from vtts_jax.io import write_json

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--config", default=str(ROOT / "configs" / "quickstart_soil.toml"))
    ap.add_argument("--order", type=int, default=2)
    ap.add_argument("--element-size", type=float, default=2.0)
    ap.add_argument("--rule-fmax", type=float, default=10.0)
    ap.add_argument("--duration", type=float, default=0.25)
    ap.add_argument("--out", default=None)
    args = ap.parse_args()

    from vtts_jax.soil.factory import from_config

    cfg = load_toml(args.config)
    cfg["mesh"].update(order=args.order, element_size=args.element_size,
                       fmax_hz=args.rule_fmax)
    cfg["time"]["duration"] = args.duration
    runs, records = {}, {}
    for ts in ("auto", "single"):
        c = copy.deepcopy(cfg)
        c.setdefault("solver", {})["time_stepping"] = ts
        t0 = time.perf_counter()
        solver, _, _ = from_config(c)
        setup_s = time.perf_counter() - t0
        n = solver.n_steps_for(args.duration)
        res = solver.run(n, progress=False)
        info = solver.info.time_stepping_info()
        runs[ts] = {"scheme": info["scheme"], "time_stepping": info, "dt": solver.dt,
                    "n_steps": n, "setup_s": setup_s, "run_wall_s": res.wall_time,
                    "compile_s": res.compile_time, "n_dofs": solver.mesh.n_dofs}
        records[ts] = (np.asarray(res.t), np.asarray(res.displacement))
        print(f"{ts:>6}: {info['scheme']}, dt {solver.dt:.3e} s, {n} steps, run "
              f"{res.wall_time:.1f} s (compile {res.compile_time:.1f} s), set-up {setup_s:.1f} s, "
              f"{solver.mesh.n_dofs} dofs", flush=True)
    (ta, ua), (tb, ub) = records["auto"], records["single"]
    ub_at_a = np.stack([np.stack([np.interp(ta, tb, ub[p, :, k]) for k in range(3)], -1)
                        for p in range(ub.shape[0])])
    rel = float(np.linalg.norm(ua - ub_at_a) / np.linalg.norm(ub_at_a))
    gain = runs["single"]["run_wall_s"] / runs["auto"]["run_wall_s"]
    print(f"gain (run wall, single / auto) {gain:.2f}; receivers' u, relative L2 {rel:.2e}")
    out = {"command": "python benchmarks/sem_lts_compare.py " + " ".join(
               f"--{k.replace('_', '-')} {v}" for k, v in vars(args).items() if v is not None),
           "machine": f"{platform.machine()}, shared 2-core machine (timings: same process, "
                      "back to back)",
           "runs": runs, "gain_run_wall": gain, "receivers_relative_l2": rel}
    if args.out:
        write_json(Path(args.out), out)


if __name__ == "__main__":
    main()
