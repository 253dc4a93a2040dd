"""The ``vtts forces`` config: TOML tables, defaults and validation (a leaf: it imports nothing
of the model; :mod:`vtts_jax.track.factory` builds the model from a resolved config).

The tables are :class:`~vtts_jax.config_schema.ConfigTable` dataclasses
(:mod:`vtts_jax.track.tables`, :class:`~vtts_jax.track.irregularity_config.IrregularityTable`);
here are the checks across tables and the run's size, and :func:`resolve`, which gives the
resolved config as a dict of dicts. Every value is checked (key as a dotted path, value, allowed
range) before anything compiles. All keys are SI except ``speed_kmh`` / ``max_speed_kmh``.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Mapping
from typing import Any

import numpy as np

from vtts_jax.config import ConfigError, check_keys
from vtts_jax.config_schema import ConfigTable
from vtts_jax.track.irregularity_config import IrregularityTable  # noqa: F401  (re-exported)
from vtts_jax.track.tables import (  # noqa: F401  (re-exported: the tables live there)
    AUTO_RAIL_MASS,
    MAX_DURATION,
    MAX_SPEED_KMH,
    TABLES,
    ContactTable,
    ScenarioTable,
    SimulationTable,
    TrackTable,
    TrainTable,
    VehicleTable,
)

# resolve() (every check of the tables) imports no JAX: vtts reports a bad value before JAX is
# imported; build_model() imports the model's modules.

#: Every table's defaults, as an empty config gives them to :func:`resolve` (before "auto" and
#: the 0 of max_speed_kmh are resolved). Derived from the tables: each default is written once,
#: in :mod:`vtts_jax.track.tables`.
DEFAULTS: dict[str, dict[str, Any]] = {t.TABLE: t.defaults() for t in TABLES}

VEHICLE_POSITIVE = list(DEFAULTS["vehicle"])
TRACK_POSITIVE = [k for k in DEFAULTS["track"] if k != "elements_per_span"]

#: (lo, hi) of every float key with two numeric bounds (SI but the km/h speeds; which end is
#: open is in the tables' options). A typo guard: one to two orders of magnitude around metro
#: values (docs/reliability.md); values outside are refused with the range.
RANGES: dict[str, tuple[float, float]] = {
    f"{t.TABLE}.{k}": (o.lo, o.hi)
    for t in TABLES for k, o in t.options().items()
    if isinstance(o.lo, float) and isinstance(o.hi, float)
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


def parse_tables(user: Mapping[str, Any] | None = None) -> dict[str, ConfigTable]:
    """The typed tables of a ``vtts forces`` config (each table's own checks done; unknown
    tables and keys refused), by table name in :data:`TABLES` order."""
    user = {} if user is None else user
    if not isinstance(user, Mapping):
        raise ConfigError(f"a config must be a table of tables, got {user!r}")
    check_keys(user, DEFAULTS)
    return {t.TABLE: t.parse(user.get(t.TABLE)) for t in TABLES}


def resolve(user: dict[str, Any] | None = None) -> dict[str, Any]:
    """Defaults filled in and every value checked; returns the resolved config (SI; the
    speeds in km/h): a dict of dicts, ``rail_mass = "auto"`` and ``max_speed_kmh = 0``
    replaced by what they stand for."""
    tables = parse_tables(user)
    sc, ir, si = tables["scenario"], tables["irregularity"], tables["simulation"]
    # the checks across tables (each table's own are in its parse)
    max_speed = sc.speed_kmh if si.max_speed_kmh == 0.0 else si.max_speed_kmh
    if max_speed < sc.speed_kmh:
        raise ConfigError(
            f"config key 'simulation.max_speed_kmh' = {max_speed!r} is out of range: "
            f"allowed [scenario.speed_kmh = {sc.speed_kmh!r}, {MAX_SPEED_KMH:g}] (the rail is "
            "sized for it)"
        )
    if ir.wavelength_min < 2.0 * si.profile_dx:
        raise ConfigError(
            f"config key 'irregularity.wavelength_min' = {ir.wavelength_min!r} is out of "
            f"range: allowed [2 * simulation.profile_dx = {2 * si.profile_dx:g}, "
            f"irregularity.wavelength_max)"
        )
    cfg = {name: t.resolved() for name, t in tables.items()}
    cfg["simulation"].update(rail_mass=si.rail_mass_resolved, max_speed_kmh=max_speed)
    _check_size(cfg)
    if si.method == "newmark" and si.dt > CONVERGED_DT * (1 + 1e-9):
        warnings.warn(
            f"simulation.dt = {si.dt:g} s is {si.dt / CONVERGED_DT:.3g}x the converged "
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


__all__ = ["DEFAULTS", "RANGES", "TABLES", "parse_tables", "resolve", "check", "scenario", "np"]
