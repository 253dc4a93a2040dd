"""``vtts run CONFIG --out DIR`` (one scenario) and ``vtts sweep CONFIG --out DIR`` (a table of
scenarios): the main job, forces -> Green's functions (or the cache) -> superposition -> metrics.

``vtts run`` writes ``metrics.csv`` (one row per receiver: position, peak a and v per
component, VLz, VdB, VDV, running RMS), ``spectra.csv`` (1/3-octave levels per receiver and
band), ``histories.npz``, ``map.csv`` (peak vertical acceleration and velocity over the surface),
``summary.json``, ``config.resolved.json``, the figures (``histories.png``,
``peak_vs_distance.png``, ``map_peak_acceleration.png``, ``vlz_vs_distance.png``,
``spectra.png``) and ``report.md``. ``vtts sweep`` writes ``sweep.csv`` (one row per scenario
and receiver), ``summary.json``, ``config.resolved.json``, figures and ``report.md``.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from vtts_jax.config import load_toml
from vtts_jax.io import write_json, write_npz
from vtts_jax.response.greens import element_order


def _load(config_path):
    from vtts_jax.response.config import parse_run_config

    cfg = load_toml(config_path)
    return parse_run_config(cfg, Path(config_path).parent)


def _check_tables(rc) -> None:
    """The soil and track tables' checks, before JAX is imported."""
    from vtts_jax.response.model import parse_soil
    from vtts_jax.track.config import check

    parse_soil(rc)
    check(rc.track_user)


def _resolved(prep) -> dict[str, Any]:
    from vtts_jax.soil.mesh.config import resolved_geometry
    from vtts_jax.soil.run_config import resolved_run
    from vtts_jax.track.factory import resolved_si

    out: dict[str, Any] = {"track": resolved_si(prep.track_cfg, prep.track_model)}
    soil = resolved_geometry(prep.soil.spec)
    soil.update(resolved_run(prep.soil.run))
    soil.pop("_extra", None)
    soil.pop("_response", None)
    out["soil"] = soil
    r = dict(prep.soil.run["_response"])
    out["response"] = r
    out["metrics"] = dict(prep.rc.metrics)
    out["sweep"] = dict(prep.rc.sweep)
    lay = prep.layout
    g = prep.greens
    out["derived"] = {
        "x_section_track_m": lay.x_section,
        "track_duration_s": lay.duration,
        "settle_time_s": lay.settle_time,
        "train_length_m": lay.train_length,
        "reach_m": lay.reach,
        "receiver_y": prep.soil.setup.receiver_y,
        "receiver_z": prep.soil.setup.receiver_z,
        "fmax_valid_hz": prep.soil.fmax_valid_hz,
        "valid_band": prep.soil.valid_band_info(),
        "element_order": element_order(prep.soil.mesh),
    }
    if g is not None:
        out["derived"]["greens"] = {
            "key": g.key, "file": str(prep.greens_path), "reused": prep.greens_reused,
            "sample_interval_s": g.dt, "dt_soil_s": g.dt_soil,
            "record_length_s": g.info.get("record_length_s"),
            "energy_ratio_at_end": g.info.get("energy_ratio_at_end"),
            "reach_m": g.reach, "n_dx": int(g.dx.size), "receiver_y": g.receiver_y,
            "receiver_z": g.receiver_z, "load_point": g.load_point,
            "damping": g.info.get("damping"),
        }
    return out


def record_check_summary(prep, spec) -> dict[str, Any]:
    """summary.json's ``record_check``: the settings, and the bands of the mesh's band that the
    check flags above the tunnel (receiver 0) and at any receiver, in any scenario."""
    from vtts_jax.response.record_check import unresolved_bands

    m = prep.rc.metrics
    on = prep.greens is not None and bool(m["record_check"])
    out: dict[str, Any] = {"checked": on}
    if not on:
        out["why_not"] = ("direct FE run: no Green's record" if prep.greens is None
                          else "[metrics] record_check = false")
        return out
    res = np.asarray(spec["resolved_by_record"], bool)
    in_band = np.asarray(spec["valid"], bool)
    anywhere = ~res.all(axis=(0, 1)) & in_band
    change = np.asarray(spec["record_change_db"])[..., in_band]
    out.update({
        "cuts": list(m["record_check_cuts"]), "tol_db": m["record_check_tol_db"],
        "greens_record_s": prep.greens.info.get("record_length_s"),
        "unresolved_bands_hz_above_tunnel": unresolved_bands(spec, 0),
        "unresolved_bands_hz_any_receiver": [float(f) for f in
                                             np.asarray(spec["f_nominal_hz"])[anywhere]],
        "largest_change_db": float(change.max()) if change.size else 0.0,
    })
    return out


def _receiver_columns(prep, rec) -> dict[str, Any]:
    names = prep.soil.receiver_names
    h = prep.soil.tunnel_depth
    y0 = 0.0
    cols: dict[str, Any] = {
        "receiver": names,
        "x_m": np.zeros(len(names)),
        "y_m": rec.receiver_y,
        "z_m": rec.receiver_z,
    }
    if h:
        cols["y_over_H"] = (np.asarray(rec.receiver_y) - y0) / h
    return cols


def run_main(config_path, out_dir, progress: bool = True) -> dict[str, Any]:
    """``vtts run``: one scenario ([scenario]) end to end into ``out_dir``."""
    from vtts_jax.io import check_output_dir, run_folder

    # every table is checked before JAX is imported
    rc = _load(config_path)
    _check_tables(rc)
    check_output_dir(out_dir)
    from vtts_jax.report import figures
    from vtts_jax.report.markdown import run_report
    from vtts_jax.report.tables import write_csv
    from vtts_jax.response.run import (
        Stages,
        map_peaks,
        prepare,
        record_checked,
        scenario_list,
        scenario_metrics,
        simulate,
        track_force_summary,
    )
    from vtts_jax.response.zones import amplification_zones

    t_all = time.perf_counter()
    speeds, classes, seeds = scenario_list(rc, sweep=False)
    stages = Stages(5 if rc.response["mode"] == "superposition" else 4, enabled=progress)
    prep = prepare(rc, speeds, stages, progress=progress)
    rec = simulate(prep, speeds, classes, seeds, stages)
    stages.start("metrics and report")
    cols, spec = scenario_metrics(rec, prep.soil.fmax_valid_hz, rc.metrics["vlz_curve"])
    spec = record_checked(prep, rec, spec)
    mp = map_peaks(rec)
    names = prep.soil.receiver_names
    n_line = prep.soil.n_line
    y = np.asarray(rec.receiver_y)
    with run_folder(out_dir) as out:
        write_json(out / "config.resolved.json", _resolved(prep))
        base = _receiver_columns(prep, rec)
        write_csv(out / "metrics.csv", {**base, **{k: v[0] for k, v in cols.items()}})
        rows = {k: [] for k in ("receiver", "y_m", "z_m", "f_nominal_hz", "f_centre_hz",
                                "valid_in_mesh_band", "resolved_by_record", "record_change_db")}
        lev_keys = [k for k in spec if k.endswith("_m_s") or k.endswith("_m_s2")]
        for k in lev_keys:
            rows[k] = []
        for i, name in enumerate(names):
            for b, fc in enumerate(spec["f_centre_hz"]):
                rows["receiver"].append(name)
                rows["y_m"].append(y[i])
                rows["z_m"].append(rec.receiver_z[i])
                rows["f_nominal_hz"].append(spec["f_nominal_hz"][b])
                rows["f_centre_hz"].append(fc)
                rows["valid_in_mesh_band"].append(bool(spec["valid"][b]))
                rows["resolved_by_record"].append(bool(spec["resolved_by_record"][0, i, b]))
                rows["record_change_db"].append(float(spec["record_change_db"][0, i, b]))
                for k in lev_keys:
                    rows[k].append(spec[k][0, i, b])
        write_csv(out / "spectra.csv", rows)
        if rc.response["histories"]:
            write_npz(
                out / "histories.npz", t=rec.t, receiver=np.array(names, dtype=str),
                receiver_y=y, receiver_z=rec.receiver_z,
                displacement=rec.line["displacement"][0], velocity=rec.line["velocity"][0],
                acceleration=rec.line["acceleration"][0],
                wheel_force=rec.forces.wheel_force[0, :4], axes="[receiver, component, t]",
            )
        if mp is not None:
            xs = np.repeat(rec.map_x, n_line)
            ys = np.tile(y[:n_line], rec.map_x.size)
            write_csv(out / "map.csv", {
                "x_m": xs, "y_m": ys,
                "peak_a_z_m_s2": mp["peak_a_z_m_s2"][0].reshape(-1),
                "peak_v_z_m_s": mp["peak_v_z_m_s"][0].reshape(-1),
            })
        # figures
        a_line = cols["peak_a_z_m_s2"][0][:n_line]
        hH = prep.soil.tunnel_depth or 1.0
        zones = amplification_zones(y[:n_line], a_line)
        sel = [0, n_line // 2, n_line - 1]
        figures.histories(
            rec.t, {names[i]: rec.line["acceleration"][0, i, 2] for i in sel},
            "a_z [m/s$^2$]", out / "histories.png",
            title=f"vertical surface acceleration, {speeds[0]:g} km/h, AAR class {classes[0]}",
        )
        figures.profile(
            y[:n_line] / hH, {"peak a_z": a_line}, "distance from the tunnel axis / H",
            "peak vertical acceleration [m/s$^2$]", out / "peak_vs_distance.png",
            zones=[(z0 / hH, z1 / hH) for z0, z1, _ in zones], hline=0.04,
            title="peak surface acceleration vs distance (shaded: amplification zones)",
        )
        figures.profile(
            y[:n_line] / hH, {"VLz,max": cols["vlz_max_db_re_1e-6_m_s2"][0][:n_line]},
            "distance from the tunnel axis / H", "VLz,max [dB re 1e-6 m/s$^2$]",
            out / "vlz_vs_distance.png", title=f"VLz ({rc.metrics['vlz_curve']})",
        )
        figures.band_spectra(
            spec["f_centre_hz"], {names[i]: spec["accel_max_db_re_1e-6_m_s2"][0, i]
                                  for i in sel},
            spec["valid"], "max 1 s band level [dB re 1e-6 m/s$^2$]", out / "spectra.png",
            title="1/3-octave acceleration spectra (vertical)",
            unresolved=~spec["resolved_by_record"][0, sel].all(axis=0),
        )
        if mp is not None:
            figures.surface_map(
                rec.map_x, y[:n_line], mp["peak_a_z_m_s2"][0], "peak a_z [m/s$^2$]",
                out / "map_peak_acceleration.png", title="peak vertical surface acceleration",
            )
        fsum = track_force_summary(rec.forces, prep.layout)
        stages.stop()
        summary = {
            "scenario": {"speed_kmh": float(speeds[0]), "track_class": int(classes[0]),
                         "seed": int(seeds[0])},
            "stages_s": dict(stages.times),
            "wall_s": time.perf_counter() - t_all,
            "mode": rc.response["mode"],
            "greens": None if prep.greens is None else {
                "file": str(prep.greens_path), "reused": prep.greens_reused,
                "record_length_s": prep.greens.info.get("record_length_s"),
                "energy_ratio_at_end": prep.greens.info.get("energy_ratio_at_end"),
                "fe_wall_s": prep.greens.info.get("wall_s")},
            "direct": rec.info if prep.greens is None else None,
            "passage": {"duration_s": prep.layout.duration, "n_t": int(rec.t.size)},
            "fmax_valid_hz": prep.soil.fmax_valid_hz,
            "valid_band": prep.soil.valid_band_info(),
            "record_check": record_check_summary(prep, spec),
            "tunnel_depth_m": prep.soil.tunnel_depth,
            "above_tunnel": {k: float(v[0][0]) for k, v in cols.items()
                             if np.asarray(v[0][0]).dtype.kind in "fb"},
            "amplification_zones_m": [list(z[:2]) for z in zones],
            "amplification_zones_over_H": [[z[0] / hH, z[1] / hH] for z in zones],
            "wheel_force": {k: (float(np.asarray(v).reshape(-1)[0])) for k, v in fsum.items()},
        }
        write_json(out / "summary.json", summary)
        (out / "report.md").write_text(run_report(summary, prep, cols, spec, names, n_line))
    print(f"vtts run: done in {summary['wall_s']:.1f} s: peak a_z above the tunnel "
          f"{summary['above_tunnel']['peak_a_z_m_s2']:.3g} m/s^2; results in {out_dir} "
          "(report.md)", flush=True)
    return summary


def sweep_main(config_path, out_dir, progress: bool = True) -> dict[str, Any]:
    """``vtts sweep``: every scenario of ``[sweep]`` (speeds x classes x seeds) into ``out_dir``."""
    from vtts_jax.io import check_output_dir, run_folder

    rc = _load(config_path)
    _check_tables(rc)
    check_output_dir(out_dir)
    if rc.response["mode"] == "direct":
        from vtts_jax.config import ConfigError

        raise ConfigError(
            "config key 'response.mode' = 'direct' is not allowed for vtts sweep (one FE run of "
            "the whole passage per scenario): allowed 'superposition'"
        )
    from vtts_jax.report.markdown import record_check_line
    from vtts_jax.response.run import Stages
    from vtts_jax.response.sweep import run_sweep, write_sweep
    t0 = time.perf_counter()
    stages = Stages(3, enabled=progress)
    res = run_sweep(rc, stages, progress=progress)
    with run_folder(out_dir) as out:
        write_json(out / "config.resolved.json", _resolved(res.prep))
        files = write_sweep(out, res)
        summary = {
            "n_scenarios": int(res.speed_kmh.size),
            "speed_kmh": sorted({float(v) for v in res.speed_kmh}),
            "track_class": sorted({int(c) for c in res.track_class}),
            "seeds": int(rc.sweep["seeds"]),
            "stages_s": res.times,
            "wall_s": time.perf_counter() - t0,
            "greens": {"file": str(res.prep.greens_path), "reused": res.prep.greens_reused,
                       "record_length_s": res.prep.greens.info.get("record_length_s")},
            "fmax_valid_hz": res.prep.soil.fmax_valid_hz,
            "valid_band": res.prep.soil.valid_band_info(),
            "record_check": record_check_summary(res.prep, res.spectra),
            "files": files["files"],
        }
        write_json(out / "summary.json", summary)
        (out / "report.md").write_text(
            "# Sweep\n\n"
            f"{summary['n_scenarios']} scenarios: speeds {summary['speed_kmh']} km/h, AAR "
            f"classes {summary['track_class']}, {summary['seeds']} seeds each; one Green's-"
            f"function run ({'reused' if res.prep.greens_reused else 'computed'}: "
            f"`{res.prep.greens_path}`), superposition per scenario.\n\n"
            "`sweep.csv` has one row per scenario and receiver (columns as metrics.csv of "
            "vtts run, every dB column names its reference); `sweep_spectra.csv` the 1/3-octave "
            "levels (bands above the mesh's band flagged, and the record check's "
            "`resolved_by_record`); `sweep_map.csv` the peak maps.\n\n"
            + record_check_line(summary["record_check"]) + "\n\n"
            + "".join(f"![{f}]({f})\n\n" for f in files["files"] if f.endswith(".png"))
        )
    print(f"vtts sweep: done in {summary['wall_s']:.1f} s: {summary['n_scenarios']} scenarios; "
          f"results in {out_dir} (sweep.csv, report.md)", flush=True)
    return summary
