"""The main job as Python: config -> soil model -> Green's functions -> track forces ->
superposition -> metrics, for one scenario (``vtts run``) or a sweep (``vtts sweep``)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from vtts_jax.response.band_limit import band_limit  # noqa: F401 - the stages' band limit
from vtts_jax.response.config import RunConfig
from vtts_jax.response.greens import Greens, cached_greens, greens_planes
from vtts_jax.response.model import SoilModel, build_soil, parse_soil
from vtts_jax.response.passage import (
    PassageLayout,
    PassageRecord,
    TrackForces,
    passage_layout,
    resolve_track,
    run_track,
    superpose_passage,
)


class Stages:
    """Progress per stage on stderr (``[2/5] Green's functions ... 12.3 s``) and timings."""

    def __init__(self, n: int, enabled: bool = True, log=None):
        import sys

        self.n = n
        self.i = 0
        self.enabled = enabled
        self.times: dict[str, float] = {}
        self._t = None
        self._name = None
        self._log = log or (lambda s: print(s, file=sys.stderr, flush=True))

    def start(self, name: str) -> None:
        self.stop()
        self.i += 1
        self._name = name
        self._t = time.perf_counter()
        if self.enabled:
            self._log(f"[{self.i}/{self.n}] {name} ...")

    def stop(self) -> None:
        if self._name is not None:
            dt = time.perf_counter() - self._t
            self.times[self._name] = dt
            if self.enabled:
                self._log(f"[{self.i}/{self.n}] {self._name}: {dt:.1f} s")
            self._name = None

    def log(self, msg: str) -> None:
        if self.enabled:
            self._log(f"      {msg}")


@dataclass
class Prepared:
    """Everything before the scenarios: the soil model, its Green's functions, the track
    model sized for the passage."""

    rc: RunConfig
    soil: SoilModel
    greens: Greens | None  # None in direct mode
    greens_path: Any
    greens_reused: bool
    track_cfg: dict[str, Any]
    track_model: Any
    layout: PassageLayout
    file_forces: TrackForces | None = None  # [response] forces_file, read and checked
    info: dict[str, Any] = field(default_factory=dict)


def scenario_list(rc: RunConfig, sweep: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(speeds_kmh, classes, seeds) of a run (the [scenario]) or a sweep ([sweep])."""
    if not sweep:
        from vtts_jax.track import config as tc

        sc = tc.resolve({k: v for k, v in rc.track_user.items() if k == "scenario"})["scenario"]
        return (np.array([sc["speed_kmh"]]), np.array([sc["track_class"]]),
                np.array([sc["seed"]]))
    s = rc.sweep
    combos = [(v, c, k) for v in s["speed_kmh"] for c in s["track_class"]
              for k in range(s["seeds"])]
    a = np.array(combos, dtype=float)
    return a[:, 0], a[:, 1].astype(int), a[:, 2].astype(int)


def prepare(rc: RunConfig, speeds_kmh, stages: Stages, progress: bool = True) -> Prepared:
    """Mesh, Green's functions (or the cache; not in direct mode) and the track model for the
    passage."""
    from vtts_jax.track import config as tc
    from vtts_jax.track.factory import build_model

    spec, run = parse_soil(rc)
    cfg0 = tc.resolve(rc.track_user)
    T = cfg0["simulation"]["output_interval"]
    stages.start("soil mesh")
    soil = build_soil(rc, T, spec=spec, run=run)
    h = float(soil.mesh.dx)
    ic, planes = greens_planes(soil.mesh, soil.absorbing.thickness
                               if soil.absorbing.enabled else 0.0)
    xc = soil.mesh.x_nodes[ic]
    reach = float(np.abs(soil.mesh.x_nodes[planes] - xc).max())
    stages.log(f"{soil.mesh.n_elements} elements, x step {h:g} m, Green's reach {reach:g} m")
    track_cfg, layout = resolve_track(
        rc.track_user,
        lambda cfg: passage_layout(cfg, reach, speeds_kmh, soil.run["_response"], h),
        speeds_kmh,
    )
    file_forces = None
    if rc.response["forces_file"]:
        from pathlib import Path

        from vtts_jax.response.passage import read_track_forces

        ff = Path(rc.response["forces_file"])
        file_forces = read_track_forces(ff if ff.is_absolute() else rc.base_dir / ff, track_cfg,
                                        layout)
    if rc.response["mode"] == "direct":
        greens, path, reused = None, None, False
    else:
        stages.start("Green's functions")
        greens, path, reused = cached_greens(
            soil.mesh, soil.materials_table, soil.materials, soil.setup,
            rc.response["cache_dir"], progress=progress, log=stages.log,
        )
    track_model = build_model(track_cfg)
    return Prepared(rc, soil, greens, path, reused, track_cfg, track_model, layout, file_forces)


def simulate(prep: Prepared, speeds_kmh, classes, seeds, stages: Stages,
             with_map: bool = True) -> PassageRecord:
    """Track forces of the scenarios and their receiver histories."""
    if prep.file_forces is not None:
        stages.start("track forces from a file")
        forces = prep.file_forces
    else:
        stages.start(f"track model ({len(speeds_kmh)} scenario"
                     f"{'s' if len(speeds_kmh) > 1 else ''}, {prep.layout.duration:g} s each)")
        batch = min(prep.rc.sweep["batch"], len(speeds_kmh))
        forces = run_track(prep.track_model, speeds_kmh, classes, seeds, batch=batch,
                           progress=lambda k, n: stages.log(f"{k}/{n} scenarios"))
    if prep.greens is None:
        from vtts_jax.response.direct import direct_record

        stages.start("direct FE run of the passage")
        rec = direct_record(prep.soil, forces, prep.layout)
    else:
        stages.start("superposition")
        rec = superpose_passage(prep.greens, forces, prep.layout, float(prep.soil.mesh.dx),
                                prep.soil.n_line, with_map and prep.rc.response["map"])
    return band_limit(rec, prep.rc.metrics["highpass_hz"])


def scenario_metrics(rec: PassageRecord, fmax_hz: float, vlz_curve: str
                     ) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Metrics (B, n_rec) and 1/3-octave spectra (B, n_rec, n_b) of a passage record."""
    from vtts_jax.metrics import receiver_metrics, receiver_spectra

    dt = float(rec.t[1] - rec.t[0])
    v, a = rec.line["velocity"], rec.line["acceleration"]
    cols = receiver_metrics(dt, v, a, fmax_valid_hz=fmax_hz, vlz_curve=vlz_curve)
    spec = receiver_spectra(dt, v, a, fmax_valid_hz=fmax_hz)
    return cols, spec


def record_checked(prep: Prepared, rec: PassageRecord, spec: dict[str, np.ndarray]
                   ) -> dict[str, np.ndarray]:
    """``spec`` (of :func:`scenario_metrics`) with the record check's columns,
    ``record_change_db`` and ``resolved_by_record`` (B, n_rec, n_b): the passage superposed
    again with the Green's records cut at ``[metrics] record_check_cuts``
    (:mod:`vtts_jax.response.record_check`). A direct run has no Green's record to check."""
    from vtts_jax.response.record_check import not_checked, record_check

    m = prep.rc.metrics
    if prep.greens is None or not m["record_check"]:
        return {**spec, **not_checked(spec)}
    return {**spec, **record_check(
        prep.greens, rec.forces, prep.layout, prep.soil.n_line, spec,
        highpass_hz=m["highpass_hz"], fmax_valid_hz=prep.soil.fmax_valid_hz,
        cuts=m["record_check_cuts"], tol_db=m["record_check_tol_db"])}


def map_peaks(rec: PassageRecord) -> dict[str, np.ndarray] | None:
    """(B, n_map, n_line) peak vertical acceleration [m/s^2] and velocity [m/s] of the map."""
    if rec.map is None:
        return None
    return {
        "peak_a_z_m_s2": np.abs(rec.map["acceleration"]).max(axis=-1),
        "peak_v_z_m_s": np.abs(rec.map["velocity"]).max(axis=-1),
    }


def track_force_summary(forces: TrackForces, layout: PassageLayout) -> dict[str, Any]:
    """Per-scenario wheel-force statistics over the steady part (after the settle time)."""
    k0 = int(np.searchsorted(forces.t, layout.settle_time))
    w = forces.wheel_force[..., k0:]
    return {
        "static_wheel_load_N": forces.static_wheel_load,
        "wheel_force_max_N": w.max(axis=(1, 2)),
        "wheel_force_min_N": w.min(axis=(1, 2)),
        "wheel_force_mean_N": w.mean(axis=(1, 2)),
    }
