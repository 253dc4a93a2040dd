"""``vtts forces CONFIG --out DIR``: run one vehicle-track scenario and write its results.

Writes ``forces.npz`` (t, wheel_force, fastener_force, support_x, irregularity_x,
irregularity_z), ``summary.json``, ``config.resolved.json`` and ``wheel_force.png``.
"""

from __future__ import annotations

import time

import jax
import numpy as np

from vtts_jax.config import load_toml
from vtts_jax.io import check_output_dir, run_folder, write_json, write_npz
from vtts_jax.progress import Progress, check_interrupt
from vtts_jax.track import config as tc
from vtts_jax.track import plots, runners
from vtts_jax.track import simulate as sm
from vtts_jax.track.factory import build_model, resolved_si


def summary_dict(out: dict, model, cfg: dict) -> dict:
    """summary.json content from a :func:`~vtts_jax.track.simulate.simulate` result."""
    s = model.settings
    wheels = []
    for w in range(np.asarray(out["max"]).shape[0]):
        wheels.append({
            "wheel": w + 1,
            "car": w // 4 + 1,
            "max_N": float(out["max"][w]),
            "min_N": float(out["min"][w]),
            "mean_N": float(out["mean"][w]),
            "std_N": float(out["std"][w]),
        })
    return {
        "static_wheel_load_N": float(out["static_wheel_load"]),
        "statistics_window_s": [s.stats_start, s.duration],
        "statistics_note": "per wheel, every time step with t >= stats_start (the start-up "
                           "transient from the static initial state is excluded)",
        "speed_kmh": cfg["scenario"]["speed_kmh"],
        "track_class": cfg["scenario"]["track_class"],
        "seed": cfg["scenario"]["seed"],
        "wheels": wheels,
        "all_wheels": {
            "max_N": float(np.max(out["max"])),
            "min_N": float(np.min(out["min"])),
            "mean_N": float(np.mean(out["mean"])),
        },
    }


def run_forces(config_path, out_dir, progress: bool = True) -> dict:
    """Run the scenario of ``config_path`` and write the result files into ``out_dir``.

    The files are staged and replace ``out_dir`` as a whole at the end
    (:func:`vtts_jax.io.run_folder`): an interrupted or failed run leaves ``out_dir`` as it was
    and its own files in ``<out_dir>.partial``. A NaN/Inf force stops the run with a
    :class:`~vtts_jax.config.SimulationError` naming the time and the wheel.
    """
    out_dir = check_output_dir(out_dir)
    cfg = tc.resolve(load_toml(config_path))
    model = build_model(cfg)
    speed, cls, seed = tc.scenario(cfg)
    check_interrupt()
    with run_folder(out_dir) as stage:
        write_json(stage / "config.resolved.json", resolved_si(cfg, model))
        geo = sm.geometry(model)
        prog = Progress(geo.n_out, label="vtts forces", enabled=progress)
        t0 = time.perf_counter()
        n_chunks = max(1, min(20, geo.n_out // 500))
        with jax.enable_x64(cfg["simulation"]["precision"] == "float64"):
            out = runners.simulate_chunked(model, speed, cls, jax.random.PRNGKey(seed), n_chunks,
                                      prog)
            out = {k: np.asarray(v) for k, v in out.items()}
        check_interrupt()
        arrays = {k: out[k] for k in ("t", "wheel_force", "support_x", "irregularity_x",
                                      "irregularity_z")}
        if "fastener_force" in out:
            arrays["fastener_force"] = out["fastener_force"]
        write_npz(stage / "forces.npz", **arrays)
        summ = summary_dict(out, model, cfg)
        summ["wall_s"] = time.perf_counter() - t0
        write_json(stage / "summary.json", summ)
        fig = plots.force_history_figure(
            out["t"], out["wheel_force"], out["static_wheel_load"],
            title=(f"wheel-rail force, {cfg['scenario']['speed_kmh']:g} km/h, AAR class {cls}, "
                   f"seed {seed}"),
            wheels=(0,), stats_start=model.settings.stats_start,
        )
        plots.save(fig, stage / "wheel_force.png")
    if progress:
        a = summ["all_wheels"]
        print(f"vtts forces: wrote {out_dir} (forces.npz, summary.json, config.resolved.json, "
              f"wheel_force.png) in {summ['wall_s']:.1f} s; wheel-rail force over the "
              f"statistics window: min {a['min_N'] / 1e3:.1f} kN, max {a['max_N'] / 1e3:.1f} kN "
              f"(static {summ['static_wheel_load_N'] / 1e3:.1f} kN)")
    return summ
