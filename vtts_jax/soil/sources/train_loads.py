"""A train's fastener forces (from ``vtts forces``) as loads of the soil model.

The track model (``vtts_jax.track``, one-way coupling as in the paper) gives, for every rail
support s at ``support_x[s]`` [m, track coordinates], the force ``F_s(t)`` [N] it passes to the
rigid base, positive pushing the base down, sampled every ``dt_track`` [s] (``forces.npz``:
``t``, ``fastener_force`` (n_supports x n_t), ``support_x``). The soil model gets, per support
inside its x-range and per rail, a vertical point force

    f_s(t) = -F_s(t_track0 + t) e_z      at  (support_x[s] + x_offset, y_rail, z_track)

* ``x_offset`` [m] maps track x to soil x; ``t_track0`` [s] is the track-model time at soil time
  t = 0 (so the soil run sees the window ``[t_track0, t_track0 + duration]``).
* ``y_rail = y_c +- rail_half_gauge`` (default 0.7175 m: half of the 1435 mm standard gauge,
  rail centre lines as load lines): the vertical track model is symmetric, so both rails carry
  the same per-rail force F_s. ``y_c`` is the centre of the ``track`` node set (0 for the
  paper's single tunnel). In a half model (``mesh.symmetric_y0``) only the rail at y > 0 is
  loaded, with the full per-rail force: the symmetry plane supplies its mirror image. The total
  vertical force is therefore ``-2 sum_s F_s`` (full model) or ``-sum_s F_s`` (half model: half
  of the full model's, as the half model is half of the structure).
* ``z_track`` is the z of the mesh's ``track`` node set (the top face of the concrete base) at
  ``y_rail``, interpolated along the set (exactly the track level for the built-in flat base).
* Time: the series is interpolated linearly between the track model's samples at every soil
  step t_n inside the scan (``loads.NodalSeries``): that *is* resampling from ``dt_track`` to
  the soil dt by linear interpolation, without storing the resampled (n_s x n_steps) array.
* Supports outside ``[x_min + x_margin, x_max - x_margin]`` of the soil mesh are dropped (with a
  note). ``x_margin`` = the absorbing layer's thickness applies the loads only in the
  unabsorbed region, as the paper does ("dynamic wheel-rail forces are applied from the point
  where the finite element region and infinite element region meet", its Section 2.2).

Every check raises :class:`~vtts_jax.config.ConfigError` naming the key (``train_loads.*``),
the value and the allowed range, before anything compiles.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vtts_jax.config import (
    ConfigError,
    merge_defaults,
    require_positive,
    require_range,
)
from vtts_jax.soil.mesh.types import ExtrudedMesh
from vtts_jax.soil.sources import STANDARD_HALF_GAUGE
from vtts_jax.soil.sources.loads import NodalSeries

#: The keys of a ``[train_loads]`` table and their defaults (SI).
TRAIN_LOADS_DEFAULTS: dict[str, Any] = {
    "forces": "",  # path of a forces.npz written by `vtts forces`
    "x_offset": 0.0,  # [m] soil x = support_x + x_offset
    "t_start": 0.0,  # [s] track-model time at soil t = 0
    "rail_half_gauge": STANDARD_HALF_GAUGE,  # [m]
    "x_margin": 0.0,  # [m] no loads within this distance of the model's x ends
    "track_set": "track",  # mesh node set of the track level (e.g. "track_1" for twin tubes)
}


@dataclass
class TrainLoads:
    """The soil loads of a train and how they were made.

    Attributes:
        load: one :class:`~vtts_jax.soil.sources.loads.NodalSeries` with every (support, rail)
            point.
        points: (n_points, 3) [m] soil coordinates of the point forces (rail-major: all
            supports of the first rail, then the second's).
        support_index: (n_kept,) indices into the track model's supports that were kept.
        n_rails: 2 (full model) or 1 (half model).
        rail_y: the rails' y [m]; z_track: the load level [m].
        t_track0: track-model time at soil t = 0 [s]; dt_track: the series' interval [s].
        notes: human-readable notes (dropped supports, the time window).
    """

    load: NodalSeries
    points: np.ndarray
    support_index: np.ndarray
    n_rails: int
    rail_y: tuple[float, ...]
    z_track: float
    t_track0: float
    dt_track: float
    t_end: float
    notes: list[str] = field(default_factory=list)

    def total_vertical_force(self, t: np.ndarray) -> np.ndarray:
        """Sum of the applied z forces [N] at soil times ``t`` (what the scan applies)."""
        import jax

        return np.asarray(jax.vmap(self.load.amplitude)(np.asarray(t, dtype=float)))

    def info(self) -> dict[str, Any]:
        """JSON-able description (for summaries and config.resolved.json)."""
        return {
            "n_supports_kept": int(self.support_index.size),
            "n_rails": self.n_rails,
            "rail_y": list(self.rail_y),
            "z_track": self.z_track,
            "x_loaded": [float(self.points[:, 0].min()), float(self.points[:, 0].max())],
            "t_track0": self.t_track0,
            "dt_track": self.dt_track,
            "t_end_soil": self.t_end,
            "time_interpolation": "linear between the track model's samples, at every soil step",
            "notes": list(self.notes),
        }


def parse_train_loads(table: Mapping[str, Any] | None, key: str = "train_loads") -> dict:
    """Validate a ``[train_loads]`` table (defaults :data:`TRAIN_LOADS_DEFAULTS`)."""
    cfg = merge_defaults(dict(table or {}), TRAIN_LOADS_DEFAULTS, key)
    if not isinstance(cfg["forces"], str):
        raise ConfigError(f"config key '{key}.forces' must be a path string, got {cfg['forces']!r}")
    cfg["x_offset"] = require_range(f"{key}.x_offset", cfg["x_offset"])
    cfg["t_start"] = require_range(f"{key}.t_start", cfg["t_start"])
    cfg["rail_half_gauge"] = require_positive(f"{key}.rail_half_gauge", cfg["rail_half_gauge"])
    cfg["x_margin"] = require_range(f"{key}.x_margin", cfg["x_margin"], 0.0)
    if not isinstance(cfg["track_set"], str) or not cfg["track_set"]:
        raise ConfigError(
            f"config key '{key}.track_set' must be a node-set name, got {cfg['track_set']!r}"
        )
    return cfg


def read_forces(path: str | Path, key: str = "train_loads.forces") -> dict[str, np.ndarray]:
    """``t``, ``fastener_force``, ``support_x`` from a ``forces.npz`` of ``vtts forces``."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"config key {key!r} = {str(path)!r}: no such file")
    with np.load(p) as z:
        missing = [k for k in ("t", "fastener_force", "support_x") if k not in z.files]
        if missing:
            raise ConfigError(
                f"config key {key!r} = {str(path)!r} lacks {missing} (has {sorted(z.files)}); "
                "write it with `vtts forces` and simulation.record_fasteners = true"
            )
        return {k: np.asarray(z[k], dtype=float) for k in ("t", "fastener_force", "support_x")}


def _track_level(mesh: ExtrudedMesh, set_name: str, key: str) -> tuple[np.ndarray, np.ndarray]:
    if set_name not in mesh.node_sets:
        raise ConfigError(
            f"config key '{key}.track_set' = {set_name!r} is not a node set of the mesh: "
            f"allowed {sorted(k for k in mesh.node_sets if k.startswith('track'))}"
        )
    yz = mesh.section_nodes[np.asarray(mesh.node_sets[set_name])]
    order = np.argsort(yz[:, 0])
    ys, zs = yz[order, 0], yz[order, 1]
    gaps = np.diff(ys)
    # a union of several tunnels' track faces has a gap far wider than its node spacing
    if ys.size < 2 or gaps.max() > 4.0 * max(float(np.median(gaps)), 1e-12):
        others = sorted(k for k in mesh.node_sets if k.startswith("track_"))
        raise ConfigError(
            f"config key '{key}.track_set' = {set_name!r} is not one connected track face "
            f"(several tunnels?): allowed one of {others or ['a set with one track face']}"
        )
    return ys, zs


def fastener_loads(
    mesh: ExtrudedMesh,
    t: np.ndarray,
    fastener_force: np.ndarray,
    support_x: np.ndarray,
    *,
    x_offset: float = 0.0,
    t_start: float = 0.0,
    duration: float | None = None,
    rail_half_gauge: float = STANDARD_HALF_GAUGE,
    x_margin: float = 0.0,
    track_set: str = "track",
    key: str = "train_loads",
) -> TrainLoads:
    """The track model's fastener forces as soil point loads; see the module docstring.

    Args:
        mesh: the soil mesh (with a ``track_set`` node set).
        t: (n_t,) [s] the track model's output times, uniformly spaced.
        fastener_force: (n_supports, n_t) [N], + pushes the base down.
        support_x: (n_supports,) [m] track coordinates of the supports.
        x_offset: [m] soil x = support_x + x_offset.
        t_start: [s] track time at soil t = 0; must lie in [t[0], t[-1]).
        duration: [s] the soil run's length, if known: checked to lie within the series
            (after its last sample the force would drop to zero).
        rail_half_gauge: [m] rail centre line to the track centre line.
        x_margin: [m] supports closer than this to the mesh's x ends are dropped.
        track_set: node set whose z gives the load level.
        key: prefix of the config keys named in errors.
    """
    t = np.asarray(t, dtype=float)
    ff = np.asarray(fastener_force, dtype=float)
    sx = np.asarray(support_x, dtype=float)
    if t.ndim != 1 or t.size < 2:
        raise ConfigError(f"{key}: forces 't' must be 1-D with at least 2 samples, got {t.shape}")
    dt_track = float(t[-1] - t[0]) / (t.size - 1)
    # judged by the offsets from the line t0 + k dt: a float32 time axis passes
    line = t[0] + dt_track * np.arange(t.size)
    if not dt_track > 0 or np.max(np.abs(t - line)) > 1e-3 * dt_track:
        raise ConfigError(f"{key}: forces 't' must be uniformly spaced and increasing")
    if sx.ndim != 1 or ff.shape != (sx.size, t.size):
        raise ConfigError(
            f"{key}: 'fastener_force' must have shape (n_supports, n_t) = ({sx.size}, {t.size}),"
            f" got {ff.shape}"
        )
    if not (np.all(np.isfinite(ff)) and np.all(np.isfinite(sx))):
        raise ConfigError(f"{key}: 'fastener_force' and 'support_x' must be finite")
    x_offset = require_range(f"{key}.x_offset", x_offset)
    t_start = require_range(f"{key}.t_start", t_start, float(t[0]), float(t[-1]), hi_open=True)
    rail_half_gauge = require_positive(f"{key}.rail_half_gauge", rail_half_gauge)
    x0, x1 = float(mesh.x_nodes[0]), float(mesh.x_nodes[-1])
    x_margin = require_range(f"{key}.x_margin", x_margin, 0.0, 0.5 * (x1 - x0), hi_open=True)
    t_end = float(t[-1]) - t_start
    if duration is not None:
        duration = require_positive("time.duration", duration)
        if duration > t_end * (1.0 + 1e-9):
            raise ConfigError(
                f"config key 'time.duration' = {duration:g} s is out of range: the fastener "
                f"forces end {t_end:g} s after {key}.t_start = {t_start:g} s: allowed (0, "
                f"{t_end:g}] (run the track model longer or start earlier)"
            )

    # rails
    ys, zs = _track_level(mesh, track_set, key)
    if mesh.symmetric_y0:
        yc = 0.0
        rail_y: tuple[float, ...] = (rail_half_gauge,)
    else:
        yc = 0.5 * (ys[0] + ys[-1])
        rail_y = (yc - rail_half_gauge, yc + rail_half_gauge)
    half_width = float(ys[-1] - yc)
    if rail_half_gauge > half_width * (1.0 + 1e-12):
        raise ConfigError(
            f"config key '{key}.rail_half_gauge' = {rail_half_gauge!r} is out of range: the rails "
            f"must stand on the track face '{track_set}' (y {ys[0]:g} .. {ys[-1]:g} m): allowed "
            f"(0, {half_width:g}]"
        )
    z_rail = [float(np.interp(y, ys, zs)) for y in rail_y]
    z_track = float(np.mean(z_rail))

    # supports inside the loaded x-range
    xs = sx + x_offset
    lo, hi = x0 + x_margin, x1 - x_margin
    eps = 1e-9 * max(1.0, abs(x1 - x0))
    inside = (xs >= lo - eps) & (xs <= hi + eps)
    kept = np.flatnonzero(inside)
    if kept.size == 0:
        raise ConfigError(
            f"config key '{key}.x_offset' = {x_offset:g} m puts no support inside the loaded "
            f"range x in [{lo:g}, {hi:g}] m of the soil model (supports at soil x "
            f"{xs.min():g} .. {xs.max():g} m): allowed ({lo - sx.max():g}, {hi - sx.min():g})"
        )
    notes = []
    n_drop = sx.size - kept.size
    if n_drop:
        notes.append(
            f"{n_drop} of {sx.size} supports fall outside x in [{lo:g}, {hi:g}] m of the soil "
            "model (its x-range less x_margin) and are dropped"
        )
    notes.append(
        f"soil t = 0 .. {t_end:g} s is track time {t_start:g} .. {float(t[-1]):g} s; forces "
        f"interpolated linearly between the track samples (dt = {dt_track:g} s) at each soil step"
    )

    # keep the samples from the one just before t_start on (less to carry into the scan)
    k0 = int(np.clip(np.floor((t_start - t[0]) / dt_track + 1e-9), 0, t.size - 2))
    series = -ff[kept, k0:]  # soil z-forces (up positive) of one rail
    n_rails = len(rail_y)
    pts = np.concatenate(
        [np.stack([xs[kept], np.full(kept.size, y), np.full(kept.size, z)], axis=1)
         for y, z in zip(rail_y, z_rail, strict=True)]
    )
    load = NodalSeries(
        mesh,
        pts,
        np.tile(series, (n_rails, 1)),
        dt_series=dt_track,
        component="z",
        t_start=float(t[k0]) - t_start,
        key=key,
    )
    return TrainLoads(
        load=load,
        points=pts,
        support_index=kept,
        n_rails=n_rails,
        rail_y=rail_y,
        z_track=z_track,
        t_track0=t_start,
        dt_track=dt_track,
        t_end=t_end,
        notes=notes,
    )


def train_loads_from_config(
    mesh: ExtrudedMesh,
    table: Mapping[str, Any],
    *,
    duration: float | None = None,
    base_dir: str | Path | None = None,
    key: str = "train_loads",
) -> TrainLoads:
    """:func:`fastener_loads` from a ``[train_loads]`` table (its ``forces`` file relative to
    ``base_dir``)."""
    cfg = parse_train_loads(table, key)
    if not cfg["forces"]:
        raise ConfigError(f"config key '{key}.forces' is missing: give the path of a forces.npz")
    path = Path(cfg["forces"])
    if not path.is_absolute() and base_dir is not None:
        path = Path(base_dir) / path
    f = read_forces(path, f"{key}.forces")
    return fastener_loads(
        mesh,
        f["t"],
        f["fastener_force"],
        f["support_x"],
        x_offset=cfg["x_offset"],
        t_start=cfg["t_start"],
        duration=duration,
        rail_half_gauge=cfg["rail_half_gauge"],
        x_margin=cfg["x_margin"],
        track_set=cfg["track_set"],
        key=key,
    )
