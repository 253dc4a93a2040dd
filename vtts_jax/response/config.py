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
from typing import Any

from vtts_jax.config import (
    ConfigError,
    check_keys,
    merge_defaults,
    require_choice,
    require_int_range,
    require_range,
)

TRACK_TABLES = ("scenario", "train", "vehicle", "track", "contact", "irregularity", "simulation")
SOIL_RUN_TABLES = ("absorbing", "solver", "time")
RESPONSE_TABLES = ("response", "metrics", "sweep")

RESPONSE_DEFAULTS: dict[str, Any] = {
    "mode": "superposition",  # or "direct" (fastener forces inside the FE loop)
    "cache_dir": "",  # "" -> $VTTS_CACHE_DIR or ~/.cache/vtts
    "receiver_y_step": 2.0,  # [m] surface receivers from the tunnel axis every this
    "receiver_y_max": "auto",  # [m] or "auto": the unabsorbed edge of the model
    # Green's record ends when this fraction of the energy is left: metrics within 3 % and
    # 0.06 dB of a 1.6 s record on the quickstart (1e-4: 17 % and 0.8 dB; docs/response.md)
    "energy_tolerance": 1e-6,
    "max_record": 4.0,  # [s] longest Green's record
    "settle_time": "auto",  # [s] track start-up transient kept away from the receivers
    "map": True,  # peak maps over the surface (Fig. 9)
    "map_x_half_length": 20.0,  # [m] map sections from -this to +this around the receivers
    "map_x_step": 2.0,  # [m] (a whole multiple of the element size)
    "receivers": [],  # extra receivers: [[response.receivers]] name, y, z
    "histories": True,  # write histories.npz
    # a forces.npz of `vtts forces` to use instead of running the track model (vtts run only);
    # it must be of the config's train and cover the passage (checked before anything compiles)
    "forces_file": "",
}
METRICS_DEFAULTS: dict[str, Any] = {
    "vlz_curve": "wk",  # or "iso2631_1985" (the z curve of GB 10070/10071)
    # [Hz] zero-phase high-pass applied to every history before the metrics (0: none): below
    # it the finite model's quasi-static response to the train's weight is not trusted
    "highpass_hz": 1.0,
}
SWEEP_DEFAULTS: dict[str, Any] = {
    "speed_kmh": [60.0, 80.0, 100.0],
    "track_class": [1, 2, 3, 4, 5, 6],
    "seeds": 3,
    "batch": 6,  # scenarios per vmapped track-model batch (memory: fastener forces)
}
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


def parse_response(table: Mapping[str, Any] | None) -> dict[str, Any]:
    r = merge_defaults(dict(table or {}), RESPONSE_DEFAULTS, "response")
    r["mode"] = require_choice("response.mode", r["mode"], ("superposition", "direct"))
    if not isinstance(r["cache_dir"], str):
        raise ConfigError(f"config key 'response.cache_dir' must be a path string, got "
                          f"{r['cache_dir']!r}")
    r["cache_dir"] = r["cache_dir"] or _vtts_cache_default()
    r["receiver_y_step"] = require_range("response.receiver_y_step", r["receiver_y_step"],
                                         0.1, 100.0)
    if r["receiver_y_max"] != "auto":
        r["receiver_y_max"] = require_range("response.receiver_y_max", r["receiver_y_max"],
                                            0.0, 1e4)
    r["energy_tolerance"] = require_range("response.energy_tolerance", r["energy_tolerance"],
                                          1e-8, 0.1)
    r["max_record"] = require_range("response.max_record", r["max_record"], 0.05, 20.0)
    if r["settle_time"] != "auto":
        r["settle_time"] = require_range("response.settle_time", r["settle_time"], 0.0, 10.0)
    for k in ("map", "histories"):
        if not isinstance(r[k], bool):
            raise ConfigError(f"config key 'response.{k}' must be true or false, got {r[k]!r}")
    r["map_x_half_length"] = require_range("response.map_x_half_length", r["map_x_half_length"],
                                           0.0, 500.0)
    r["map_x_step"] = require_range("response.map_x_step", r["map_x_step"], 0.1, 100.0)
    r["receivers"] = _parse_receivers(r["receivers"])
    if not isinstance(r["forces_file"], str):
        raise ConfigError(f"config key 'response.forces_file' must be a path string, got "
                          f"{r['forces_file']!r}")
    return r


def parse_sweep(table: Mapping[str, Any] | None) -> dict[str, Any]:
    s = merge_defaults(dict(table or {}), SWEEP_DEFAULTS, "sweep")
    for k in ("speed_kmh", "track_class"):
        if not isinstance(s[k], list) or not s[k]:
            raise ConfigError(f"config key 'sweep.{k}' must be a non-empty list, got {s[k]!r}")
    s["speed_kmh"] = [require_range(f"sweep.speed_kmh[{i}]", v, *SPEED_RANGE_KMH)
                      for i, v in enumerate(s["speed_kmh"])]
    s["track_class"] = [require_int_range(f"sweep.track_class[{i}]", v, 1, 6)
                        for i, v in enumerate(s["track_class"])]
    s["seeds"] = require_int_range("sweep.seeds", s["seeds"], 1, 1000)
    s["batch"] = require_int_range("sweep.batch", s["batch"], 1, 256)
    return s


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
    metrics = merge_defaults(dict(cfg.get("metrics", {})), METRICS_DEFAULTS, "metrics")
    metrics["vlz_curve"] = require_choice("metrics.vlz_curve", metrics["vlz_curve"],
                                          ("wk", "iso2631_1985"))
    metrics["highpass_hz"] = require_range("metrics.highpass_hz", metrics["highpass_hz"], 0.0,
                                           10.0)
    return RunConfig(
        raw=dict(cfg), track_user=track_user, soil_cfg=soil_cfg,
        response=parse_response(cfg.get("response")), metrics=metrics,
        sweep=parse_sweep(cfg.get("sweep")), base_dir=Path(base_dir),
    )
