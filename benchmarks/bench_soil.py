"""Benchmark of the explicit soil solver on the paper's full model (about 2.2 million unknowns).

Builds configs/paper/h13.toml's mesh (100 x 100 x 70 m, 1 m soil elements, tunnel at H = 13 m),
sets up the solver as ``vtts soil`` does (float32, absorbing layer, Rayleigh damping, a point
load on the track, surface receivers) and measures

* setup time (mesh, element matrices, stable step), compile time of one chunk,
* wall time per step: the median over several chunks after compilation,
* million element updates per second (elements / time per step; one fused operator call per
  step also with a per-element beta),
* peak resident memory of the process (ru_maxrss),
* the stable step and the projected wall time for 1 s of simulated time at 0.9 x that step.

* with ``--time-stepping both``: the local-time-stepping and the single-rate solver in one
  process, alternating chunk by chunk, their wall time per simulated second and the ratio.

* with ``--damping both``: the Rayleigh and the constant-Q solver (``[solver] damping``) in one
  process, alternating chunk by chunk, and the ratio of their wall time per step and per
  simulated second (the unrelaxed moduli shorten the step).

* with ``--mesh halfspace|quickstart``: the small models the tests, the verification and the
  calibration run on, with their own config's loads, receivers and solver options:
  ``halfspace`` is configs/verification/lamb.toml (Lamb's quarter model) at 0.5 m elements
  (129,024 elements; ``--element-size`` changes it), ``quickstart`` is
  configs/quickstart_soil.toml (8,740 elements). ``paper`` (the default) is the paper model above.

Usage:  python benchmarks/bench_soil.py [--mesh paper|halfspace|quickstart] [--config PATH]
        [--element-size M] [--chunk 20] [--chunks 5] [--layout LAYOUT]
        [--absorbing-kind pml|damping] [--time-stepping lts|single|both]
        [--damping rayleigh|constant_q|both]
Prints a summary and writes benchmarks/results/bench_soil.json. The machine is shared: quote
medians and say when other jobs were running.
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import statistics
import time
from pathlib import Path

import numpy as np


def peak_rss_gb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024**2  # KiB -> GiB


# preset -> (config, element size override [m] or None, use the config's run tables)
MESH_PRESETS = {
    "paper": ("configs/paper/h13.toml", None, False),
    "halfspace": ("configs/verification/lamb.toml", 0.5, True),
    "quickstart": ("configs/quickstart_soil.toml", None, True),
}


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mesh", choices=tuple(MESH_PRESETS), default="paper",
                    help="model preset: paper (h13, a point load on the track), halfspace or "
                         "quickstart (their config's loads, receivers and solver options)")
    ap.add_argument("--config", default=None, help="config of the preset's kind instead")
    ap.add_argument("--element-size", type=float, default=None,
                    help="[m] override [mesh] element_size")
    ap.add_argument("--chunk", type=int, default=20, help="steps per compiled chunk")
    ap.add_argument("--chunks", type=int, default=5, help="timed chunks after the first")
    ap.add_argument("--layout", default=None, help="operator layout (make_internal_force)")
    ap.add_argument("--no-operator", action="store_true",
                    help="ablation: replace K u by zeros, to time the rest of the step")
    ap.add_argument("--const-system", action="store_true",
                    help="experiment: close the chunk over the system arrays (XLA constants)")
    ap.add_argument("--absorbing-kind", choices=("pml", "damping"), default=None,
                    help="override the config's [absorbing] kind (the paper configs set pml)")
    ap.add_argument("--time-stepping", choices=("lts", "single", "both"), default="single",
                    help="solver.time_stepping; both: the two in one process, alternating")
    ap.add_argument("--damping", choices=("rayleigh", "constant_q", "both"), default=None,
                    help="solver.damping (default: the config's); both: the two in one "
                         "process, alternating")
    ap.add_argument("--out", default="benchmarks/results/bench_soil.json")
    args = ap.parse_args(argv)
    if args.damping == "both" and args.time_stepping == "both":
        ap.error("--damping both and --time-stepping both: compare one pair at a time")

    import jax
    import jax.numpy as jnp
    from paper_hex8 import load_config

    from vtts_jax.io import write_json
    from vtts_jax.soil.fem.operator import make_internal_force
    from vtts_jax.soil.mesh.build import build_mesh
    from vtts_jax.soil.mesh.config import parse_geometry
    from vtts_jax.soil.run_config import (
        build_loads,
        parse_run,
        receiver_points,
        solver_options,
    )
    from vtts_jax.soil.solver.simulate import SoilSolver
    from vtts_jax.soil.sources.loads import PointLoad, Ricker

    t0 = time.perf_counter()
    preset_config, preset_h, config_run = MESH_PRESETS[args.mesh]
    args.config = args.config or preset_config
    cfg = load_config(args.config)  # the depth configs on the paper's hex8 mesh
    h = args.element_size if args.element_size is not None else preset_h
    if h is not None:
        cfg.setdefault("mesh", {})["element_size"] = h
    spec = parse_geometry(cfg, base_dir=Path(args.config).parent)
    absorbing = dict(cfg.get("absorbing", {}))
    if args.absorbing_kind:
        absorbing["kind"] = args.absorbing_kind
        absorbing["enabled"] = True
    mesh, materials, report = build_mesh(spec)
    t_mesh = time.perf_counter() - t0
    kw = {}
    if config_run:
        run = parse_run({**cfg, "absorbing": absorbing})
        load = build_loads(mesh, run)
        rec = receiver_points(run)[0]
        kw.update({k: v for k, v in solver_options(run).items()
                   if k in ("rayleigh_hz", "symmetry_x0", "fixed_bottom", "formulation",
                            "beta_mode", "stiffness_damping", "stiffness_xi_max")})
    else:
        run = parse_run({"absorbing": absorbing} if absorbing else {})
        track = mesh.section_nodes[mesh.node_sets["track"]]
        x_mid = 0.5 * (mesh.x_nodes[0] + mesh.x_nodes[-1])
        load = PointLoad(mesh, (x_mid, 0.0, float(track[:, 1].max())), "z", Ricker(-1e4, 20.0))
        rec = np.array([[x_mid, y, 0.0] for y in np.arange(0.0, 21.0, 2.0)])
    if args.layout:
        kw["internal_force"] = make_internal_force(mesh, dtype=jnp.float32, layout=args.layout)
    if args.no_operator:
        kw["internal_force"] = lambda u, ke, v=None, beta_q=None: jnp.zeros_like(u)
    from vtts_jax.soil.solver.explicit import make_chunk

    table = run["solver"]
    if args.damping == "both":
        modes = ("rayleigh", "constant_q")
        variants = {m: (args.time_stepping, m) for m in modes}
    else:
        modes = ("single", "lts") if args.time_stepping == "both" else (args.time_stepping,)
        variants = {m: (m, args.damping or table.damping) for m in modes}
    runs = {}
    for mode in modes:
        t1 = time.perf_counter()
        stepping, damping = variants[mode]
        solver = SoilSolver(
            mesh, materials, loads=load, receivers=rec, absorbing=run["absorbing"],
            dtype=jnp.float32, chunk_steps=args.chunk, time_stepping=stepping,
            solver=table.replace(damping=damping), **kw,
        )
        t_setup = time.perf_counter() - t1
        rss_setup = peak_rss_gb()
        chunk = jax.jit(make_chunk(solver.step, solver.chunk_steps))
        sys = solver.arrays
        state = solver.zero_state()
        t2 = time.perf_counter()
        if args.const_system:
            plain = make_chunk(solver.step, solver.chunk_steps)
            chunk_c = jax.jit(lambda state, n0, plain=plain, sys=sys: plain(sys, state, n0))
            compiled_c = chunk_c.lower(state, jnp.asarray(0, jnp.int32)).compile()

            def compiled(_sys, state, n0, compiled_c=compiled_c):
                return compiled_c(state, n0)
        else:
            compiled = chunk.lower(sys, state, jnp.asarray(0, jnp.int32)).compile()
        runs[mode] = {"solver": solver, "compiled": compiled, "sys": sys, "state": state,
                      "times": [], "setup": t_setup, "compile": time.perf_counter() - t2,
                      "rss_setup": rss_setup, "rss_after_compile": peak_rss_gb()}
    # alternate the modes chunk by chunk, so both see the same machine load
    for c in range(args.chunks + 1):
        for mode in modes:
            r = runs[mode]
            ts = time.perf_counter()
            r["state"], recs, _ = r["compiled"](
                r["sys"], r["state"], jnp.asarray(c * r["solver"].chunk_steps, jnp.int32))
            jax.block_until_ready(r["state"].u)
            r["times"].append((time.perf_counter() - ts) / r["solver"].chunk_steps)
            r["recs"] = recs
    n_el = mesh.n_elements
    operator_calls = 1  # the per-element beta K v rides on the same product (fused operator)
    per_mode = {}
    for mode in modes:
        r = runs[mode]
        solver = r["solver"]
        per_step = statistics.median(r["times"][1:])  # the first call includes transfers
        dt = solver.dt
        steps_1s = int(np.ceil(1.0 / dt))
        per_mode[mode] = {
            "time_stepping": variants[mode][0],
            "damping": variants[mode][1],
            "setup_time_s": r["setup"],
            "compile_time_s": r["compile"],
            "wall_time_per_step_s": per_step,
            "wall_time_per_step_all_s": r["times"],
            "million_element_updates_per_s": n_el / per_step / 1e6,
            "dt_used_s": dt,
            "steps_per_simulated_second": steps_1s,
            "wall_time_per_simulated_second_s": steps_1s * per_step,
            "lts_levels": None if solver.lts_levels is None else solver.lts_levels.resolved(),
            "peak_rss_after_setup_gb": r["rss_setup"],
            "peak_rss_after_compile_gb": r["rss_after_compile"],
            "receiver_peak_uz_m": np.abs(np.asarray(r["recs"][0])[..., 2]).max(axis=0).tolist(),
        }
    mode = modes[0] if len(modes) == 1 or args.damping == "both" else "single"
    pm = per_mode[mode]
    solver = runs[mode]["solver"]
    per_step = pm["wall_time_per_step_s"]
    result = {
        "mesh_preset": args.mesh,
        "config": args.config,
        "element_size_m": h,
        "absorbing_kind": solver.absorbing.kind if solver.absorbing.enabled else "none",
        "machine": {
            "platform": platform.platform(),
            "cpu_count": os.cpu_count(),
            "jax": jax.__version__,
            "device": str(jax.devices()[0]),
            "load_average_1min_at_end": os.getloadavg()[0],
        },
        "mesh": {
            "n_nodes": mesh.n_nodes,
            "n_elements": n_el,
            "n_dofs": 3 * mesh.n_nodes,
            "n_section_quads": mesh.n_section_quads,
            "n_x_elements": mesh.n_x_elements,
        },
        "dtype": "float32",
        "time_stepping": args.time_stepping,
        "chunk_steps": solver.chunk_steps,
        "mesh_time_s": t_mesh,
        "setup_time_s": pm["setup_time_s"],
        "compile_time_s": pm["compile_time_s"],
        "wall_time_per_step_s": per_step,
        "wall_time_per_step_all_s": pm["wall_time_per_step_all_s"],
        "million_element_updates_per_s": n_el / per_step / 1e6,
        "operator_calls_per_step": operator_calls,
        "million_element_operator_applications_per_s": operator_calls * n_el / per_step / 1e6,
        "dt_stable_s": solver.dt_stable,
        "dt_stable_undamped_s": solver.dt_undamped,
        "dt_used_s": pm["dt_used_s"],
        "steps_per_simulated_second": pm["steps_per_simulated_second"],
        "projected_wall_time_1s_simulated_s": pm["wall_time_per_simulated_second_s"],
        "peak_rss_after_setup_gb": pm["peak_rss_after_setup_gb"],
        "peak_rss_gb": peak_rss_gb(),
        "stiffness_damping_fraction_of_elements": solver.stiffness_damping_fraction,
        "receiver_peak_uz_m": pm["receiver_peak_uz_m"],
        "modes": per_mode,
    }
    if args.damping == "both":
        r_, q_ = per_mode["rayleigh"], per_mode["constant_q"]
        result["constant_q_cost_ratio_per_step"] = (
            q_["wall_time_per_step_s"] / r_["wall_time_per_step_s"])
        result["constant_q_cost_ratio_per_simulated_second"] = (
            q_["wall_time_per_simulated_second_s"] / r_["wall_time_per_simulated_second_s"])
    elif len(modes) == 2:
        s_, l_ = per_mode["single"], per_mode["lts"]
        result["lts_speedup_per_simulated_second"] = (
            s_["wall_time_per_simulated_second_s"] / l_["wall_time_per_simulated_second_s"])
        result["lts_memory_note"] = (
            "peak RSS is per process: the lts figures include the single-rate solver set up "
            "first; peak_rss_after_compile_gb of each mode bounds its own need")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    write_json(args.out, result)
    for k, v in result.items():
        if k not in ("wall_time_per_step_all_s", "receiver_peak_uz_m", "modes"):
            print(f"{k}: {v}")
    for mode, pm in per_mode.items():
        print(f"[{mode}] dt {pm['dt_used_s']:.4g} s, {pm['wall_time_per_step_s'] * 1e3:.1f} ms per "
              f"step, {pm['wall_time_per_simulated_second_s']:.0f} s per simulated second, "
              f"levels {pm['lts_levels']}")
    print(f"wrote {args.out}")
    return result


if __name__ == "__main__":
    main()
