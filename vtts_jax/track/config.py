"""The ``vtts forces`` config: TOML tables, defaults and validation (a leaf: it imports nothing
of the model; :mod:`vtts_jax.track.factory` builds the model from a resolved config).

Every value is checked (key as a dotted path, value, allowed range) before anything compiles.
All keys are SI except ``speed_kmh`` / ``max_speed_kmh``.
"""

from __future__ import annotations

import os
import warnings
from typing import Any

import numpy as np

from vtts_jax.config import (
    ConfigError,
    merge_defaults,
    require_choice,
    require_int_range,
    require_positive,
    require_range,
)
from vtts_jax.track import irregularity_config as irc

# resolve() (every check of the tables) imports no JAX: vtts reports a bad value before JAX is
# imported; build_model() imports the model's modules.

DEFAULTS: dict[str, Any] = {
    "scenario": {"speed_kmh": 60.0, "track_class": 6, "seed": 0},
    "train": {"n_cars": 6},
    "vehicle": {
        "car_body_mass": 39540.0,
        "car_body_pitch_inertia": 1328e3,
        "bogie_mass": 3520.0,
        "bogie_pitch_inertia": 1760.0,
        "wheelset_mass": 1539.0,
        "primary_stiffness": 1.7e6,
        "primary_damping": 10e3,
        "secondary_stiffness": 0.45e6,
        "secondary_damping": 60e3,
        "bogie_centre_spacing": 12.6,
        "fixed_wheelbase": 2.2,
        "car_length": 19.0,
        "wheel_radius": 0.42,
    },
    "track": {
        "youngs_modulus": 210e9,
        "density": 7830.0,
        "area": 7.745e-3,
        "second_moment": 3.217e-5,
        "fastener_stiffness": 60e6,
        "fastener_damping": 50e3,
        "fastener_spacing": 0.6,
        "elements_per_span": 1,
    },
    "contact": {"model": "linear"},
    "irregularity": dict(irc.DEFAULTS),
    "simulation": {
        "method": "newmark",
        "dt": 5e-4,
        "duration": 10.0,
        "output_interval": 1e-3,
        "margin": 30.0,
        "max_speed_kmh": 0.0,
        "stats_start": 1.0,
        "rail_mass": "auto",
        "inverse_tolerance": 1e-8,
        "newton_iterations": 4,
        "contact_solver": "auto",
        "profile_dx": 0.05,
        "gravity": 9.81,
        "record_fasteners": True,
        "precision": "float32",
    },
}

VEHICLE_POSITIVE = [k for k in DEFAULTS["vehicle"]]
TRACK_POSITIVE = [k for k in DEFAULTS["track"] if k != "elements_per_span"]

#: Allowed range of every physical quantity (SI; a typo guard: one to two orders of magnitude
#: around metro values, docs/reliability.md). Values outside are refused with the range.
RANGES: dict[str, tuple[float, float]] = {
    "scenario.speed_kmh": (0.0, 200.0),  # (0, 200] km/h: metro and suburban trains
    "vehicle.car_body_mass": (1e3, 2e5),
    "vehicle.car_body_pitch_inertia": (1e3, 1e8),
    "vehicle.bogie_mass": (1e2, 2e4),
    "vehicle.bogie_pitch_inertia": (1.0, 1e5),
    "vehicle.wheelset_mass": (1e2, 1e4),
    "vehicle.primary_stiffness": (1e4, 1e9),
    "vehicle.primary_damping": (1.0, 1e7),
    "vehicle.secondary_stiffness": (1e3, 1e8),
    "vehicle.secondary_damping": (1.0, 1e7),
    "vehicle.bogie_centre_spacing": (1.0, 50.0),
    "vehicle.fixed_wheelbase": (0.5, 10.0),
    "vehicle.car_length": (2.0, 60.0),
    "vehicle.wheel_radius": (0.2, 0.75),
    "track.youngs_modulus": (1e9, 1e12),
    "track.density": (1e3, 2e4),
    "track.area": (1e-4, 0.1),
    "track.second_moment": (1e-7, 1e-3),
    "track.fastener_stiffness": (1e5, 1e10),
    "track.fastener_damping": (1.0, 1e7),
    "track.fastener_spacing": (0.1, 2.0),
    "simulation.duration": (0.0, 600.0),  # (0, 600] s: a train passage lasts seconds
    "simulation.margin": (1.0, 1000.0),
    "simulation.gravity": (1.0, 20.0),
}
#: Longest run in time steps (about 1e3-1e4 s of wall time at metro sizes).
MAX_STEPS = 10_000_000
#: The converged Newmark step [s] (docs/track.md, time-step study: max, min and std within
#: 0.21 % of dt = 6.25e-5 s; dt = 1e-3 s within 1.2 %). A coarser step is run with a warning.
CONVERGED_DT = 5e-4


def memory_limit_bytes() -> int:
    """Largest run accepted: half of this machine's physical memory (8 GiB if unknown)."""
    try:
        return int(0.5 * os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return 8 << 30


def _ranged(key: str, value: Any) -> float:
    lo, hi = RANGES[key]
    return require_range(key, value, lo, hi, lo_open=(lo == 0.0))


def run_size(cfg: dict[str, Any]) -> dict[str, float]:
    """Steps, rail length [m] and the memory [bytes] a resolved config's run needs (recorded
    forces on the device, concatenated and copied to numpy: three copies; state and rail)."""
    si, tk, ve = cfg["simulation"], cfg["track"], cfg["vehicle"]
    n_cars = cfg["train"]["n_cars"]
    item = 8 if si["precision"] == "float64" else 4
    length = 2.0 * si["margin"] + n_cars * ve["car_length"] + si["max_speed_kmh"] / 3.6 * \
        si["duration"]
    n_sup = length / tk["fastener_spacing"] + 1
    n_dof = 2 * (n_sup - 1) * tk["elements_per_span"] + 2
    n_out = si["duration"] / si["output_interval"] + 1
    n_rec = 4 * n_cars + (n_sup if si["record_fasteners"] else 0)
    memory = 3 * n_out * n_rec * item + 40 * n_dof * item + 4 * length / si["profile_dx"] * item
    return {"steps": si["duration"] / si["dt"], "rail_length": length, "memory": memory,
            "n_out": n_out}


def _check_size(cfg: dict[str, Any]) -> None:
    si = cfg["simulation"]
    size = run_size(cfg)
    if size["steps"] > MAX_STEPS:
        raise ConfigError(
            f"config keys 'simulation.duration' = {si['duration']!r} and 'simulation.dt' = "
            f"{si['dt']!r} make {size['steps']:.3g} time steps: allowed at most {MAX_STEPS:.0e} "
            "(shorten the run or use the converged step dt = 5e-4 s)"
        )
    limit = memory_limit_bytes()
    if size["memory"] > limit:
        raise ConfigError(
            f"the run would need about {size['memory'] / 1e9:.3g} GB of memory (limit "
            f"{limit / 1e9:.3g} GB, half of this machine's): {size['n_out']:.3g} recorded "
            f"instants of the wheel and fastener forces on a {size['rail_length']:.4g} m rail "
            f"(simulation.duration = {si['duration']!r}, simulation.output_interval = "
            f"{si['output_interval']!r}); shorten simulation.duration, raise "
            "simulation.output_interval or set simulation.record_fasteners = false"
        )


def _multiple(key: str, value: float, of_key: str, of: float) -> int:
    n = value / of
    if abs(n - round(n)) > 1e-6 * max(1.0, n) or round(n) < 1:
        raise ConfigError(
            f"config key {key!r} = {value!r} must be a whole multiple of {of_key} = {of!r}"
        )
    return int(round(n))


def resolve(user: dict[str, Any] | None = None) -> dict[str, Any]:
    """Defaults filled in and every value checked; returns the resolved config (SI)."""
    cfg = merge_defaults(dict(user or {}), DEFAULTS)
    sc, tr, ve, tk, co, ir, si = (cfg[k] for k in (
        "scenario", "train", "vehicle", "track", "contact", "irregularity", "simulation"))
    sc["speed_kmh"] = _ranged("scenario.speed_kmh", sc["speed_kmh"])
    sc["track_class"] = require_int_range("scenario.track_class", sc["track_class"], 1, 6)
    sc["seed"] = require_int_range("scenario.seed", sc["seed"], 0, 2**31 - 1)
    tr["n_cars"] = require_int_range("train.n_cars", tr["n_cars"], 1, 100)
    for k in VEHICLE_POSITIVE:
        ve[k] = _ranged(f"vehicle.{k}", require_positive(f"vehicle.{k}", ve[k]))
    for k in TRACK_POSITIVE:
        tk[k] = _ranged(f"track.{k}", require_positive(f"track.{k}", tk[k]))
    tk["elements_per_span"] = require_int_range("track.elements_per_span",
                                                tk["elements_per_span"], 1, 16)
    if ve["fixed_wheelbase"] >= ve["bogie_centre_spacing"]:
        raise ConfigError(
            f"config key 'vehicle.fixed_wheelbase' = {ve['fixed_wheelbase']!r} is out of range: "
            f"allowed (0, vehicle.bogie_centre_spacing = {ve['bogie_centre_spacing']!r})"
        )
    if ve["bogie_centre_spacing"] + ve["fixed_wheelbase"] >= ve["car_length"]:
        raise ConfigError(
            f"config key 'vehicle.car_length' = {ve['car_length']!r} is out of range: must exceed "
            "bogie_centre_spacing + fixed_wheelbase (the wheels must lie inside the car)"
        )
    co["model"] = require_choice("contact.model", co["model"], ["linear", "hertz"])
    ir_res = irc.resolve_table(ir)
    cfg["irregularity"] = ir_res
    si["method"] = require_choice("simulation.method", si["method"], ["newmark", "zhai"])
    si["rail_mass"] = require_choice("simulation.rail_mass", si["rail_mass"],
                                     ["auto", "consistent", "lumped"])
    if si["rail_mass"] == "auto":
        si["rail_mass"] = "consistent" if si["method"] == "newmark" else "lumped"
    if si["method"] == "zhai" and si["rail_mass"] != "lumped":
        raise ConfigError(
            "config key 'simulation.rail_mass' = 'consistent' is not allowed with "
            "simulation.method = 'zhai' (explicit: choose one of: lumped, auto)"
        )
    for k in ("dt", "duration", "output_interval", "margin", "inverse_tolerance", "profile_dx",
              "gravity"):
        si[k] = require_positive(f"simulation.{k}", si[k])
        if f"simulation.{k}" in RANGES:
            si[k] = _ranged(f"simulation.{k}", si[k])
    si["inverse_tolerance"] = require_range("simulation.inverse_tolerance",
                                            si["inverse_tolerance"], 0.0, 1e-3, lo_open=True)
    si["stats_start"] = require_range("simulation.stats_start", si["stats_start"], 0.0,
                                      si["duration"], hi_open=True)
    si["newton_iterations"] = require_int_range("simulation.newton_iterations",
                                                si["newton_iterations"], 1, 50)
    si["contact_solver"] = require_choice("simulation.contact_solver", si["contact_solver"],
                                          ["auto", "direct"])
    si["max_speed_kmh"] = require_range("simulation.max_speed_kmh", si["max_speed_kmh"], 0.0,
                                        RANGES["scenario.speed_kmh"][1])
    if si["max_speed_kmh"] == 0.0:
        si["max_speed_kmh"] = sc["speed_kmh"]
    if si["max_speed_kmh"] < sc["speed_kmh"]:
        raise ConfigError(
            f"config key 'simulation.max_speed_kmh' = {si['max_speed_kmh']!r} is out of range: "
            f"allowed [scenario.speed_kmh = {sc['speed_kmh']!r}, inf) (the rail is sized for it)"
        )
    if not isinstance(si["record_fasteners"], bool):
        raise ConfigError("config key 'simulation.record_fasteners' must be true or false, "
                          f"got {si['record_fasteners']!r}")
    si["precision"] = require_choice("simulation.precision", si["precision"],
                                     ["float32", "float64"])
    if si["dt"] > si["output_interval"]:
        raise ConfigError(
            f"config key 'simulation.dt' = {si['dt']!r} is out of range: allowed (0, "
            f"simulation.output_interval = {si['output_interval']!r}]"
        )
    _multiple("simulation.output_interval", si["output_interval"], "simulation.dt", si["dt"])
    _multiple("simulation.duration", si["duration"], "simulation.output_interval",
              si["output_interval"])
    if ir_res["wavelength_min"] < 2.0 * si["profile_dx"]:
        raise ConfigError(
            f"config key 'irregularity.wavelength_min' = {ir_res['wavelength_min']!r} is out of "
            f"range: allowed [2 * simulation.profile_dx = {2 * si['profile_dx']:g}, "
            f"irregularity.wavelength_max)"
        )
    _check_size(cfg)
    if si["method"] == "newmark" and si["dt"] > CONVERGED_DT * (1 + 1e-9):
        warnings.warn(
            f"simulation.dt = {si['dt']:g} s is {si['dt'] / CONVERGED_DT:.3g}x the converged "
            f"Newmark step {CONVERGED_DT:g} s (docs/track.md, time-step study: 1e-3 s is "
            "within 1.2 %, coarser steps are not converged; 0.01 s gave a 75 % larger force "
            "spread): the forces may be inaccurate",
            UserWarning, stacklevel=2,
        )
    return cfg


def check(user: dict[str, Any] | None = None) -> None:
    """Every check of :func:`resolve` and nothing else: the commands' first step, before JAX
    is imported (its warnings are silenced here; the run's own :func:`resolve` gives them)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        resolve(user)


def scenario(cfg: dict[str, Any]):
    """(speed [m/s], track_class, seed) of a resolved config."""
    sc = cfg["scenario"]
    return sc["speed_kmh"] / 3.6, int(sc["track_class"]), int(sc["seed"])


__all__ = ["DEFAULTS", "resolve", "check", "scenario", "np"]
