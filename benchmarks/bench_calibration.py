"""Cost of calibration: one misfit + gradient evaluation, and a whole fit.

    python benchmarks/bench_calibration.py [--config configs/calibration/twin_small.toml]
        [--repeats 3] [--time-stepping auto|lts|single] [--fit-dir DIR ...]

For the config's model: compile time and wall time (median of --repeats) of the forward run
(loss only), of loss + gradient in forward mode (one tangent per parameter) and in reverse mode
(jax.grad through the checkpointed scan, the default of `vtts calibrate`), the XLA temporary
memory of each, the ratio reverse / forward mode in the same run, and the process's peak
resident memory. --time-stepping overrides the config's `[solver] time_stepping`, so the
two schemes can be compared on one model. For each --fit-dir (the output folder of a
`vtts calibrate` run) the whole fit's wall time and number of iterations are read from its
summary.json.
Writes benchmarks/results/bench_calibration.json.
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _timed(fn, *args, repeats=3):
    import jax

    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        out.append(time.perf_counter() - t0)
    return out


def main() -> None:
    import jax
    import jax.numpy as jnp

    from vtts_jax.calibrate.cli import check_setup, parse_calibration
    from vtts_jax.calibrate.data import FRFData
    from vtts_jax.calibrate.fit import forward_mode
    from vtts_jax.calibrate.misfit import Misfit
    from vtts_jax.calibrate.model import FRFModel
    from vtts_jax.config import load_toml
    from vtts_jax.io import write_json

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=str(ROOT / "configs/calibration/twin_small.toml"))
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--time-stepping", choices=("auto", "lts", "single"), default=None,
                    help="override [solver] time_stepping (default: the config's)")
    ap.add_argument("--fit-dir", nargs="*", default=[])
    ap.add_argument("--out", default=str(ROOT / "benchmarks/results/bench_calibration.json"))
    args = ap.parse_args()
    cfg_path = Path(args.config)
    cfg = load_toml(cfg_path)
    if args.time_stepping is not None:
        cfg.setdefault("solver", {})["time_stepping"] = args.time_stepping
    cal = parse_calibration(cfg)
    f = np.arange(1.0, cfg["mesh"]["fmax_hz"] + 0.5)
    dummy = FRFData(f, [r["name"] for r in cfg["receivers"]], np.zeros(len(cfg["receivers"])),
                    np.ones((len(cfg["receivers"]), f.size), complex))
    params, data, freqs = check_setup(cfg, cal, dummy, cfg_path.parent)
    t0 = time.perf_counter()
    m = FRFModel(cfg, params, freqs, base_dir=cfg_path.parent)
    setup = time.perf_counter() - t0
    res_scheme = m.solver.time_stepping_info()
    h = m.predict_complex(m.true_theta())
    inside = (freqs >= cal["band"][0]) & (freqs <= cal["band"][1])
    mis = Misfit(h, np.ones(h.shape) * inside[None], cal["misfit"], cal["phase_weight"])

    def loss(z):
        re, im = m.predict(m.transform.to_physical(z))
        return mis.loss(re, im)

    z0 = jnp.asarray(m.transform.start(), m.dtype)
    res: dict = {"config": str(cfg_path.relative_to(ROOT)) if cfg_path.is_absolute() else
                 str(cfg_path), "n_elements": m.mesh.n_elements, "n_dofs": 3 * m.mesh.n_nodes,
                 "n_steps": m.n_steps, "dt": m.dt, "n_parameters": len(params),
                 "setup_s": setup, "repeats": args.repeats,
                 "time_stepping": cfg.get("solver", {}).get("time_stepping", "auto"),
                 "time_stepping_info": res_scheme}
    for name, fn in (("forward_loss", jax.jit(loss)),
                     ("loss_and_grad_forward_mode",
                      jax.jit(jax.value_and_grad(forward_mode(loss))))):
        t0 = time.perf_counter()
        c = fn.lower(z0).compile()
        comp = time.perf_counter() - t0
        times = _timed(c, z0, repeats=args.repeats)
        mem = c.memory_analysis()
        res[name] = dict(compile_s=comp, wall_s=times, median_s=statistics.median(times),
                         xla_temp_mb=mem.temp_size_in_bytes / 1e6 if mem else None)
        print(name, res[name], flush=True)
    rev = jax.jit(jax.value_and_grad(loss))
    t0 = time.perf_counter()
    c = rev.lower(z0).compile()
    comp = time.perf_counter() - t0
    mem = c.memory_analysis()
    times = _timed(c, z0, repeats=args.repeats)
    res["loss_and_grad_reverse_mode"] = dict(compile_s=comp, wall_s=times,
                                             median_s=statistics.median(times),
                                             xla_temp_mb=mem.temp_size_in_bytes / 1e6)
    res["reverse_over_forward_mode"] = (res["loss_and_grad_reverse_mode"]["median_s"]
                                        / res["loss_and_grad_forward_mode"]["median_s"])
    print("reverse", res["loss_and_grad_reverse_mode"], flush=True)
    state_mb = 2 * 3 * m.mesh.n_nodes * jnp.dtype(m.dtype).itemsize / 1e6
    res["one_state_mb"] = state_mb
    res["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    fits = {}
    for d in args.fit_dir:
        s = json.loads((Path(d) / "summary.json").read_text())
        fits[str(d)] = dict(fit_time_s=s["fit_time_s"], setup_time_s=s["setup_time_s"],
                            iterations=s["iterations"], n_elements=s["n_elements"],
                            n_steps=s["n_steps"], stop_reason=s["stop_reason"],
                            peak_rss_mb=s.get("peak_rss_mb"))
    res["fits"] = fits
    write_json(args.out, res)
    print(json.dumps({k: v for k, v in res.items() if k != "fits"}, indent=1, default=str))


if __name__ == "__main__":
    main()
