"""A sweep over speed, track class and seed: one Green's-function run, the track model vmapped
in batches, superposition and metrics per batch (only the metrics are kept, so memory does not
grow with the number of scenarios)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vtts_jax.response.run import (
    Prepared,
    Stages,
    band_limit,
    map_peaks,
    prepare,
    record_checked,
    scenario_list,
    scenario_metrics,
    track_force_summary,
)


@dataclass
class SweepResult:
    """Metrics of every scenario (axis 0) and receiver (axis 1).

    metrics: column -> (B, n_rec); spectra: level column -> (B, n_rec, n_b) plus the band
    columns (n_b,); map: column -> (B, n_map, n_line) or None; wheel: column -> (B,).
    """

    speed_kmh: np.ndarray
    track_class: np.ndarray
    seed: np.ndarray
    metrics: dict[str, np.ndarray]
    spectra: dict[str, np.ndarray]
    map: dict[str, np.ndarray] | None
    wheel: dict[str, np.ndarray]
    prep: Prepared
    times: dict[str, float] = field(default_factory=dict)
    forces: list = field(default_factory=list)  # per batch, trimmed (reuse: run_sweep(forces=))


def run_sweep(rc, stages: Stages, progress: bool = True, forces: list | None = None,
              keep_forces: bool = False, with_map: bool | None = None,
              layout=None) -> SweepResult:
    """Every scenario of ``rc.sweep`` (see the module docstring). ``forces``: the trimmed
    track forces of an earlier sweep with the same scenarios and passage layout (another soil
    model), one per batch; ``keep_forces`` returns them in ``SweepResult.forces``;
    ``with_map=False`` skips the maps' superposition (the layout still makes room for them);
    ``layout``: the passage layout those forces were made for (another mesh may have another
    x spacing and reach: its receivers are put at that layout's sections)."""
    from vtts_jax.config import ConfigError
    from vtts_jax.response.passage import run_track, superpose_passage, trim_supports

    speeds, classes, seeds = scenario_list(rc, sweep=True)
    prep = prepare(rc, speeds, stages, progress=progress)
    if layout is not None:
        prep.layout = layout
    batch = min(rc.sweep["batch"], speeds.size)
    cols: dict[str, list] = {}
    specs: dict[str, list] = {}
    maps: dict[str, list] = {}
    wheel: dict[str, list] = {}
    band_cols: dict[str, np.ndarray] = {}
    t_track = t_sup = t_met = 0.0
    kept: list = []
    stages.start(f"{speeds.size} scenarios: track model, superposition, metrics "
                 f"(batches of {batch})")
    for a in range(0, speeds.size, batch):
        sl = slice(a, a + batch)
        t0 = time.perf_counter()
        if forces is not None:
            f = forces[a // batch]
            if not (np.array_equal(f.speed_kmh, speeds[sl])
                    and np.array_equal(f.track_class, classes[sl])):
                raise ConfigError("the reused track forces are of other scenarios")
        else:
            f = trim_supports(run_track(prep.track_model, speeds[sl], classes[sl], seeds[sl],
                                        batch=batch), prep.layout)
        if keep_forces:
            kept.append(f)
        t1 = time.perf_counter()
        rec = band_limit(superpose_passage(
            prep.greens, f, prep.layout, float(prep.soil.mesh.dx), prep.soil.n_line,
            rc.response["map"] if with_map is None else with_map), rc.metrics["highpass_hz"])
        t2 = time.perf_counter()
        c, s = scenario_metrics(rec, prep.soil.fmax_valid_hz, rc.metrics["vlz_curve"])
        s = record_checked(prep, rec, s)
        m = map_peaks(rec)
        t3 = time.perf_counter()
        t_track, t_sup, t_met = t_track + t1 - t0, t_sup + t2 - t1, t_met + t3 - t2
        for k, v in c.items():
            cols.setdefault(k, []).append(np.asarray(v))
        for k, v in s.items():
            if np.ndim(v) == 1:
                band_cols[k] = np.asarray(v)
            else:
                specs.setdefault(k, []).append(np.asarray(v))
        if m is not None:
            for k, v in m.items():
                maps.setdefault(k, []).append(v)
        for k, v in track_force_summary(f, prep.layout).items():
            wheel.setdefault(k, []).append(np.broadcast_to(np.asarray(v), (f.speed_kmh.size,)))
        stages.log(f"{min(a + batch, speeds.size)}/{speeds.size} scenarios "
                   f"(track {t1 - t0:.1f} s, superposition {t2 - t1:.1f} s, metrics "
                   f"{t3 - t2:.1f} s)")
    stages.stop()
    cat = lambda d: {k: np.concatenate(v) for k, v in d.items()}  # noqa: E731
    return SweepResult(
        speed_kmh=speeds, track_class=classes, seed=seeds, metrics=cat(cols),
        spectra={**band_cols, **cat(specs)}, map=cat(maps) if maps else None, wheel=cat(wheel),
        prep=prep,
        times={"track_s": t_track, "superposition_s": t_sup, "metrics_s": t_met,
               **stages.times},
        forces=kept,
    )


def mean_over_seeds(res: SweepResult, values: np.ndarray) -> dict[tuple[float, int], np.ndarray]:
    """{(speed, class): mean over seeds of values[scenario, ...]}."""
    out = {}
    for v in np.unique(res.speed_kmh):
        for c in np.unique(res.track_class):
            sel = (res.speed_kmh == v) & (res.track_class == c)
            if sel.any():
                out[(float(v), int(c))] = values[sel].mean(axis=0)
    return out


def write_sweep(out: Path, res: SweepResult, figures_too: bool = True) -> dict[str, Any]:
    """sweep.csv, sweep_spectra.csv, sweep_map.csv and the figures into ``out``; returns the
    figure/CSV names written."""
    from vtts_jax.report import figures
    from vtts_jax.report.tables import write_csv

    prep = res.prep
    names = prep.soil.receiver_names
    y = np.asarray(prep.greens.receiver_y)
    z = np.asarray(prep.greens.receiver_z)
    H = prep.soil.tunnel_depth or 1.0
    n_b, n_r = res.speed_kmh.size, len(names)
    rows = {
        "speed_kmh": np.repeat(res.speed_kmh, n_r), "track_class": np.repeat(res.track_class, n_r),
        "seed": np.repeat(res.seed, n_r), "receiver": np.tile(names, n_b),
        "y_m": np.tile(y, n_b), "z_m": np.tile(z, n_b), "y_over_H": np.tile(y / H, n_b),
    }
    rows.update({k: v.reshape(-1) for k, v in res.metrics.items()})
    write_csv(out / "sweep.csv", rows)
    fb = res.spectra["f_centre_hz"]
    nb = fb.size
    srows = {
        "speed_kmh": np.repeat(res.speed_kmh, n_r * nb),
        "track_class": np.repeat(res.track_class, n_r * nb),
        "seed": np.repeat(res.seed, n_r * nb),
        "receiver": np.tile(np.repeat(names, nb), n_b), "y_m": np.tile(np.repeat(y, nb), n_b),
        "f_nominal_hz": np.tile(res.spectra["f_nominal_hz"], n_b * n_r),
        "f_centre_hz": np.tile(fb, n_b * n_r),
        "valid_in_mesh_band": np.tile(res.spectra["valid"], n_b * n_r),
    }
    for k, v in res.spectra.items():
        if np.ndim(v) == 3:
            srows[k] = v.reshape(-1)
    write_csv(out / "sweep_spectra.csv", srows)
    written = ["sweep.csv", "sweep_spectra.csv"]
    n_line = prep.soil.n_line
    if res.map is not None:
        mx = prep.layout.map_x
        nm = mx.size
        write_csv(out / "sweep_map.csv", {
            "speed_kmh": np.repeat(res.speed_kmh, nm * n_line),
            "track_class": np.repeat(res.track_class, nm * n_line),
            "seed": np.repeat(res.seed, nm * n_line),
            "x_m": np.tile(np.repeat(mx, n_line), n_b), "y_m": np.tile(y[:n_line], n_b * nm),
            **{k: v.reshape(-1) for k, v in res.map.items()},
        })
        written.append("sweep_map.csv")
    if not figures_too:
        return {"files": written}
    speeds = np.unique(res.speed_kmh)
    cls = np.unique(res.track_class)
    for key, label, fname in (("peak_a_z_m_s2", "peak vertical acceleration [m/s$^2$]",
                               "peak_a_vs_speed.png"),
                              ("peak_v_z_m_s", "peak vertical velocity [m/s]",
                               "peak_v_vs_speed.png")):
        m = mean_over_seeds(res, res.metrics[key][:, 0])
        figures.speed_trend(speeds, {f"class {c}": np.array([m[(float(v), int(c))]
                                                            for v in speeds]) for c in cls},
                            label, out / fname, title="above the tunnel (mean over seeds)")
        written.append(fname)
    pk = mean_over_seeds(res, res.metrics["peak_a_z_m_s2"][:, :n_line])
    vl = mean_over_seeds(res, res.metrics["vlz_max_db_re_1e-6_m_s2"][:, :n_line])
    for v in speeds:
        fname = f"peak_a_vs_distance_{v:g}kmh.png"
        figures.profile(y[:n_line] / H, {f"class {c}": pk[(float(v), int(c))] for c in cls},
                        "distance from the tunnel axis / H", "peak vertical acceleration "
                        "[m/s$^2$]", out / fname, hline=0.04,
                        title=f"{v:g} km/h (mean over seeds)")
        fname2 = f"vlz_vs_distance_{v:g}kmh.png"
        figures.profile(y[:n_line] / H, {f"class {c}": vl[(float(v), int(c))] for c in cls},
                        "distance from the tunnel axis / H", "VLz,max [dB re 1e-6 m/s$^2$]",
                        out / fname2, title=f"{v:g} km/h (mean over seeds)")
        written += [fname, fname2]
    if res.map is not None:
        for v in speeds:
            for c in (cls.min(), cls.max()):
                sel = np.flatnonzero((res.speed_kmh == v) & (res.track_class == c))[0]
                fname = f"map_{v:g}kmh_class{c}.png"
                figures.surface_map(prep.layout.map_x, y[:n_line],
                                    res.map["peak_a_z_m_s2"][sel], "peak a_z [m/s$^2$]",
                                    out / fname, title=f"{v:g} km/h, class {c}, seed "
                                    f"{res.seed[sel]}")
                written.append(fname)
    return {"files": written}
