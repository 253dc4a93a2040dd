"""The ``vtts run`` / ``vtts sweep`` config: track tables + soil tables + ``[response]``.

One TOML file holds the vehicle--track scenario (``[scenario]``, ``[train]``, ``[vehicle]``,
``[track]``, ``[contact]``, ``[irregularity]``, ``[simulation]``: as ``vtts forces``), the soil
model (``[domain]``, ``[mesh]``, ``[tunnel]``, ``[[layers]]``, ``[materials.*]``,
``[absorbing]``, ``[solver]``, ``[time]``: as ``vtts soil``, without loads and receivers: the
train is the load), and the response stage's ``[response]``, ``[metrics]`` and ``[sweep]``.
Every value is checked (key, value, allowed range) before anything compiles.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

from vtts_jax.config import (
    ConfigError,
    check_keys,
    require_range,
)
from vtts_jax.config_schema import ConfigTable, option

TRACK_TABLES = ("scenario", "train", "vehicle", "track", "contact", "irregularity", "simulation")
SOIL_RUN_TABLES = ("absorbing", "solver", "time")
RESPONSE_TABLES = ("response", "metrics", "sweep")

#: speeds the response stage accepts [km/h] (a metro line; the track model's own checks apply)
SPEED_RANGE_KMH = (5.0, 200.0)


@dataclass
class RunConfig:
    """A parsed ``vtts run`` config (plain Python values, SI except ``*_kmh``)."""

    raw: dict[str, Any]
    track_user: dict[str, Any]  # the track tables as the user gave them
    soil_cfg: dict[str, Any]  # geometry + run tables for the soil parsers
    response: dict[str, Any]
    metrics: dict[str, Any]
    sweep: dict[str, Any]
    base_dir: Path


def _vtts_cache_default() -> str:
    import os

    return os.environ.get("VTTS_CACHE_DIR") or str(Path("~/.cache/vtts").expanduser())


def _parse_receivers(raw: Any) -> list[dict[str, Any]]:
    if not isinstance(raw, list):
        raise ConfigError(
            f"config key 'response.receivers' must be an array of tables, got {raw!r}"
        )
    out = []
    for i, r in enumerate(raw):
        key = f"response.receivers[{i}]"
        if not isinstance(r, Mapping):
            raise ConfigError(f"config key {key!r} must be a table with name, y, z; got {r!r}")
        check_keys(r, ("name", "y", "z"), key)
        if "y" not in r or "z" not in r:
            raise ConfigError(f"config key {key!r} needs y and z [m]")
        out.append({
            "name": str(r.get("name", f"R{i}")),
            "y": require_range(f"{key}.y", r["y"]),
            "z": require_range(f"{key}.z", r["z"], None, 0.0),
        })
    return out


def _path_string(key: str, value: Any) -> str:
    if not isinstance(value, str):
        raise ConfigError(f"config key {key!r} must be a path string, got {value!r}")
    return value


@dataclass(frozen=True)
class ResponseTable(ConfigTable):
    """``[response]``: how the passage is computed and what is written (docs/response.md)."""

    TABLE: ClassVar[str] = "response"
    mode: str = option("superposition", choices=("superposition", "direct"),
                       doc="direct: the fastener forces inside the FE loop")
    cache_dir: str = option("", parse=_path_string, doc='"": $VTTS_CACHE_DIR or ~/.cache/vtts')
    receiver_y_step: float = option(2.0, unit="m", lo=0.1, hi=100.0,
                                    doc="surface receivers from the tunnel axis every this")
    receiver_y_max: float | str = option("auto", unit="m", auto="auto", lo=0.0, hi=1e4,
                                         doc="auto: the unabsorbed edge of the model")
    # Green's record ends when this fraction of the energy is left: metrics within 3 % and
    # 0.06 dB of a 1.6 s record on the quickstart (1e-4: 17 % and 0.8 dB; docs/response.md)
    energy_tolerance: float = option(1e-6, lo=1e-8, hi=0.1)
    max_record: float = option(4.0, unit="s", lo=0.05, hi=20.0, doc="longest Green's record")
    settle_time: float | str = option("auto", unit="s", auto="auto", lo=0.0, hi=10.0,
                                      doc="track start-up transient kept from the receivers")
    map: bool = option(True, doc="peak maps over the surface (Fig. 9)")
    map_x_half_length: float = option(20.0, unit="m", lo=0.0, hi=500.0,
                                      doc="map sections from -this to +this")
    map_x_step: float = option(2.0, unit="m", lo=0.1, hi=100.0,
                               doc="rounded to a whole multiple of the element size")
    receivers: tuple = option((), parse=lambda key, v: _parse_receivers(
        list(v) if isinstance(v, tuple) else v),
                              doc="extra receivers: [[response.receivers]] name, y, z")
    histories: bool = option(True, doc="write histories.npz")
    # a forces.npz of `vtts forces` to use instead of running the track model (vtts run only);
    # it must be of the config's train and cover the passage (checked before anything compiles)
    forces_file: str = option("", parse=_path_string)


@dataclass(frozen=True)
class MetricsTable(ConfigTable):
    """``[metrics]`` (docs/metrics.md)."""

    TABLE: ClassVar[str] = "metrics"
    vlz_curve: str = option("wk", choices=("wk", "iso2631_1985"),
                            doc="iso2631_1985: the z curve of GB 10070/10071")
    # zero-phase high-pass applied to every history before the metrics (0: none): below it the
    # finite model's quasi-static response to the train's weight is not trusted
    highpass_hz: float = option(1.0, unit="Hz", lo=0.0, hi=10.0)
    # the record check (vtts_jax/response/record_check.py): every band's level change when the
    # Green's records are cut to these fractions; a band that moves by more than the tolerance
    # is flagged resolved_by_record = false in spectra.csv. Two cuts, because one alone can pass
    # a band whose level happens to cross the full record's between the two truncations
    # (benchmarks/record_check_skill.py: the largest error one cut at 0.75 passed was 21 dB,
    # this pair's 3.3 dB)
    record_check: bool = option(True, doc="superpose again with the Green's records cut short")
    record_check_cuts: tuple = option((0.75, 0.875), lo=0.05, hi=0.95, sequence=True)
    record_check_tol_db: float = option(1.0, unit="dB", lo=0.01, hi=20.0)


@dataclass(frozen=True)
class SweepTable(ConfigTable):
    """``[sweep]``: the scenarios of ``vtts sweep``."""

    TABLE: ClassVar[str] = "sweep"
    speed_kmh: tuple = option((60.0, 80.0, 100.0), unit="km/h", lo=SPEED_RANGE_KMH[0],
                              hi=SPEED_RANGE_KMH[1], sequence=True)
    track_class: tuple = option((1, 2, 3, 4, 5, 6), lo=1, hi=6, sequence=True)
    seeds: int = option(3, lo=1, hi=1000)
    batch: int = option(6, lo=1, hi=256,
                        doc="scenarios per vmapped track-model batch (memory: fastener forces)")


def parse_response(table: Mapping[str, Any] | None) -> dict[str, Any]:
    """The ``[response]`` table with its defaults filled (a dict: the stage's working copy)."""
    r = ResponseTable.parse(table).resolved()
    r["cache_dir"] = r["cache_dir"] or _vtts_cache_default()
    return r


def parse_sweep(table: Mapping[str, Any] | None) -> dict[str, Any]:
    """The ``[sweep]`` table with its defaults filled."""
    return SweepTable.parse(table).resolved()


def parse_run_config(cfg: Mapping[str, Any], base_dir: str | Path = ".") -> RunConfig:
    """Split and validate a ``vtts run`` config (no JAX compilation)."""
    from vtts_jax.soil.mesh.config import GEOMETRY_TABLES

    check_keys(cfg, TRACK_TABLES + GEOMETRY_TABLES + SOIL_RUN_TABLES + RESPONSE_TABLES)
    track_user = {k: copy.deepcopy(cfg[k]) for k in TRACK_TABLES if k in cfg}
    soil_cfg = {k: copy.deepcopy(cfg[k]) for k in GEOMETRY_TABLES + SOIL_RUN_TABLES if k in cfg}
    if "duration" in soil_cfg.get("time", {}):
        raise ConfigError(
            "config key 'time.duration' is not used by vtts run: the passage sets the track "
            "model's [simulation] duration and the Green's record its own length "
            "([response] energy_tolerance, max_record); remove it"
        )
    sc = track_user.get("scenario", {})
    if "speed_kmh" in sc:
        require_range("scenario.speed_kmh", sc["speed_kmh"], *SPEED_RANGE_KMH)
    metrics = MetricsTable.parse(cfg.get("metrics")).resolved()
    return RunConfig(
        raw=dict(cfg), track_user=track_user, soil_cfg=soil_cfg,
        response=parse_response(cfg.get("response")), metrics=metrics,
        sweep=parse_sweep(cfg.get("sweep")), base_dir=Path(base_dir),
    )
