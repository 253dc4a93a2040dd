"""The run tables of a soil config: absorbing layer, time, solver, loads, receivers, output.

The geometry tables (``[domain]``, ``[mesh]``, ``[tunnel]``, ``[[layers]]``, ``[materials.*]``)
belong to :mod:`vtts_jax.soil.mesh.config`; this module owns

* ``[absorbing]``: enabled, thickness [m], power, reflection, reference_speed ("cs" | "cp"),
  dashpots, kind ("damping" | "pml"), pml_reflection, pml_power, pml_alpha_hz [Hz],
  pml_stiffness_xi, pml_stiffness_power -- see
  :mod:`vtts_jax.soil.boundary.absorbing` and :mod:`vtts_jax.soil.boundary.pml`;
* ``[time]``: duration [s], dt [s] or "auto", cfl (fraction of the stable step used by "auto"),
  chunk_steps, dtype ("float32" | "float64");
* ``[solver]``: formulation ("incompatible" | "full"), rayleigh_f1_hz, rayleigh_f2_hz,
  beta_mode ("auto" | "uniform" | "per_element"), stiffness_damping ("auto" | "all" | "none"),
  stiffness_xi_max, symmetry_x0, fixed_bottom;
* ``[[loads.point]]``: position [x, y, z] [m], component ("x" | "y" | "z"), time_function
  ("ricker" | "smoothed_step" | "sampled") and its parameters: amplitude [N], f0 [Hz], t0 [s],
  rise_time [s], times [s] / values [N];
* ``[[loads.moving]]``: x0 [m], y [m], z [m], speed [m/s] or speed_kmh [km/h], component and a
  time function as above (the amplitude history of the moving force);
* ``[train_loads]``: a train's fastener forces from ``vtts forces`` (``forces.npz``) as point
  loads on the track level (:mod:`vtts_jax.soil.sources.train_loads`, keys and checks there);
* ``[[receivers]]`` (name, x, y, z [m]) or ``[receivers]`` (a line: start, stop [m], n, prefix;
  optional extra ``points = [[x, y, z], ...]``);
* ``[output]``: snapshots (surface displacement field on/off), snapshot_interval [steps],
  figure (PNG of the receiver histories on/off).

:func:`parse_run` validates everything and raises a :class:`~vtts_jax.config.ConfigError` naming
the dotted key, the value and the allowed range; nothing is compiled before it returns.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from vtts_jax.config import (
    ConfigError,
    check_keys,
    require_choice,
    require_int_range,
    require_range,
)
from vtts_jax.config_schema import ConfigTable, option
from vtts_jax.soil.boundary.spec import AbsorbingSpec  # noqa: F401  (the [absorbing] table)
from vtts_jax.soil.mesh.types import ExtrudedMesh

# The parsers here import no JAX (vtts checks a config before JAX is imported); what builds
# solver objects (make_time_function, build_loads) imports them when called.

#: The tables this module owns.
RUN_TABLES: tuple[str, ...] = (
    "absorbing", "time", "solver", "loads", "train_loads", "receivers", "output",
)

#: Longest run accepted [s] (a typo guard: a train passage is a few seconds).
MAX_DURATION = 600.0
#: solver.time_stepping's choices (:class:`~vtts_jax.soil.solver.simulate.SoilSolver`)
TIME_STEPPING = ("auto", "lts", "single")
#: When the set-up estimates the spectral radius of the step map (docs/soil_lts.md)
STABILITY_CHECK = ("auto", "always", "off")


@dataclass(frozen=True)
class TimeTable(ConfigTable):
    """``[time]``: the run's length and step."""

    TABLE: ClassVar[str] = "time"
    duration: float = option(0.5, unit="s", lo=0.0, hi=MAX_DURATION, lo_open=True)
    #: [s] or "auto": cfl x the stable step (the LTS coarse step where LTS runs)
    dt: float | str = option("auto", unit="s", auto="auto", lo=0.0, hi="duration",
                             lo_open=True)
    #: fraction of the stable step that dt = "auto" takes
    cfl: float = option(0.9, lo=0.0, hi=1.0, lo_open=True)
    #: most steps per compiled chunk (progress, interrupt and streaming granularity)
    chunk_steps: int = option(200, lo=1, hi=100000)
    dtype: str = option("float32", choices=("float32", "float64"))


@dataclass(frozen=True)
class SolverTable(ConfigTable):
    """``[solver]``: element formulation, Rayleigh damping, constraints, time stepping
    (the :class:`~vtts_jax.soil.solver.simulate.SoilSolver` arguments of the same names)."""

    TABLE: ClassVar[str] = "solver"
    formulation: str = option("incompatible", choices=("incompatible", "full"))
    rayleigh_f1_hz: float = option(5.0, unit="Hz", positive=True)
    rayleigh_f2_hz: float = option(40.0, unit="Hz", lo="rayleigh_f1_hz", lo_open=True)
    beta_mode: str = option("auto", choices=("auto", "uniform", "per_element"))
    stiffness_damping: str = option("auto", choices=("auto", "all", "none"))
    stiffness_xi_max: float = option(0.25, positive=True)
    symmetry_x0: bool = option(False)
    fixed_bottom: bool = option(False)
    #: LTS where it is predicted faster, except the response stage's Green's functions
    #: (docs/soil_lts.md, "Where it is the default")
    time_stepping: str = option("auto", choices=TIME_STEPPING)
    #: the spectral radius of the step map, estimated at set-up: "auto" where local time
    #: stepping runs (docs/soil_lts.md, "Stability check")
    stability_check: str = option("auto", choices=STABILITY_CHECK)


@dataclass(frozen=True)
class PassageSolverTable(SolverTable):
    """``[solver]`` of ``vtts run`` and ``vtts sweep``: the bottom face is fixed by default. A
    train's weight is a static load: with dashpots alone (no static stiffness) the whole model
    sinks under it, and the truncated Green's functions turn that drift into a mean
    acceleration over the passage; a fixed bottom face behind the absorbing layer carries it
    (docs/response.md)."""

    fixed_bottom: bool = option(True)


@dataclass(frozen=True)
class OutputTable(ConfigTable):
    """``[output]`` of ``vtts soil``."""

    TABLE: ClassVar[str] = "output"
    snapshots: bool = option(False)  # the surface displacement field
    snapshot_interval: int = option(50, unit="steps", lo=1, hi=100000)
    figure: bool = option(True)  # PNG of the receiver histories


TIME_FUNCTIONS = ("ricker", "smoothed_step", "sampled")
_TF_KEYS = ("time_function", "amplitude", "f0", "t0", "rise_time", "times", "values")
POINT_LOAD_KEYS = ("position", "component") + _TF_KEYS
MOVING_LOAD_KEYS = ("x0", "y", "z", "speed", "speed_kmh", "component") + _TF_KEYS
RECEIVER_KEYS = ("name", "x", "y", "z")
RECEIVER_LINE_KEYS = ("start", "stop", "n", "prefix", "points")

#: Largest load amplitude accepted [N] (a typo guard: a metro axle load is ~1.4e5 N).
MAX_AMPLITUDE = 1e9
#: Highest Ricker frequency accepted [Hz] (ground vibration: < 100 Hz; the mesh resolves less).
MAX_F0_HZ = 1000.0


def _vec3(key: str, value: Any) -> list[float]:
    if not isinstance(value, list | tuple) or len(value) != 3:
        raise ConfigError(f"config key {key!r} must be a list [x, y, z] in m, got {value!r}")
    return [require_range(f"{key}[{i}]", v) for i, v in enumerate(value)]


def _tables(key: str, value: Any) -> list[Mapping[str, Any]]:
    if isinstance(value, Mapping):
        value = [value]
    if not isinstance(value, list) or not all(isinstance(v, Mapping) for v in value):
        raise ConfigError(f"config key {key!r} must be an array of tables ([[{key}]])")
    return value


def _time_function(key: str, t: Mapping[str, Any]) -> dict[str, Any]:
    kind = require_choice(f"{key}.time_function", t.get("time_function", "ricker"), TIME_FUNCTIONS)
    out: dict[str, Any] = {"time_function": kind}
    if kind == "ricker":
        out["amplitude"] = require_range(f"{key}.amplitude", t.get("amplitude", -1.0e4),
                                         -MAX_AMPLITUDE, MAX_AMPLITUDE)
        out["f0"] = require_range(f"{key}.f0", t.get("f0", 20.0), 0.0, MAX_F0_HZ, lo_open=True)
        out["t0"] = require_range(
            f"{key}.t0", t.get("t0", 1.5 / out["f0"]), 0.0, MAX_DURATION
        )
    elif kind == "smoothed_step":
        out["amplitude"] = require_range(f"{key}.amplitude", t.get("amplitude", -1.0e4),
                                         -MAX_AMPLITUDE, MAX_AMPLITUDE)
        out["rise_time"] = require_range(f"{key}.rise_time", t.get("rise_time", 0.02), 0.0,
                                         MAX_DURATION, lo_open=True)
        out["t0"] = require_range(f"{key}.t0", t.get("t0", 0.0), 0.0, MAX_DURATION)
    else:
        times, values = t.get("times"), t.get("values")
        if not isinstance(times, list) or not isinstance(values, list) or len(times) < 2:
            raise ConfigError(
                f"config keys '{key}.times' and '{key}.values' must be lists of >= 2 numbers "
                f"(a sampled time function), got {times!r} and {values!r}"
            )
        if len(times) != len(values):
            raise ConfigError(
                f"config key '{key}.values' has {len(values)} entries; '{key}.times' has "
                f"{len(times)}: they must have the same length"
            )
        tt = [require_range(f"{key}.times[{i}]", v) for i, v in enumerate(times)]
        if np.any(np.diff(tt) <= 0):
            raise ConfigError(f"config key '{key}.times' = {times!r} must be strictly increasing")
        out["times"] = tt
        out["values"] = [require_range(f"{key}.values[{i}]", v) for i, v in enumerate(values)]
        out["amplitude"] = require_range(f"{key}.amplitude", t.get("amplitude", 1.0))
    unused = [k for k in ("f0", "rise_time", "times", "values", "t0") if k in t and k not in out]
    if unused:
        raise ConfigError(
            f"config key '{key}.{unused[0]}' is not a parameter of time_function = {kind!r}; "
            f"its keys are: {', '.join(k for k in out if k != 'time_function')}"
        )
    return out


def make_time_function(tf: Mapping[str, Any]):
    """The :mod:`~vtts_jax.soil.sources.loads` time function of a parsed time-function dict."""
    from vtts_jax.soil.sources.loads import Ricker, Sampled, SmoothedStep

    kind = tf["time_function"]
    if kind == "ricker":
        return Ricker(tf["amplitude"], tf["f0"], tf["t0"])
    if kind == "smoothed_step":
        return SmoothedStep(tf["amplitude"], tf["rise_time"], tf["t0"])
    return Sampled(tf["times"], tf["values"], tf["amplitude"])


def parse_run(cfg: Mapping[str, Any], solver_table: type[SolverTable] = SolverTable
              ) -> dict[str, Any]:
    """Validate the run tables of ``cfg`` and fill their defaults (plain Python values, SI).
    ``solver_table``: the ``[solver]`` table's class (default :class:`SolverTable`; a stage
    with other defaults passes its subclass)."""
    absorbing = AbsorbingSpec.parse(cfg.get("absorbing"))
    time_ = TimeTable.parse(cfg.get("time"))
    solver = solver_table.parse(cfg.get("solver"))

    loads_raw = cfg.get("loads", {})
    if not isinstance(loads_raw, Mapping):
        raise ConfigError(
            "config key 'loads' must be a table with [[loads.point]] / [[loads.moving]]"
        )
    check_keys(loads_raw, ("point", "moving"), "loads")
    points = []
    for i, t in enumerate(_tables("loads.point", loads_raw.get("point", []))):
        key = f"loads.point[{i}]"
        check_keys(t, POINT_LOAD_KEYS, key)
        if "position" not in t:
            raise ConfigError(f"config key '{key}.position' is missing: give [x, y, z] in m")
        p = {"position": _vec3(f"{key}.position", t["position"])}
        p["component"] = require_choice(f"{key}.component", t.get("component", "z"), "xyz")
        p.update(_time_function(key, t))
        points.append(p)
    moving = []
    for i, t in enumerate(_tables("loads.moving", loads_raw.get("moving", []))):
        key = f"loads.moving[{i}]"
        check_keys(t, MOVING_LOAD_KEYS, key)
        m: dict[str, Any] = {}
        for k in ("x0", "y", "z"):
            if k not in t:
                raise ConfigError(f"config key '{key}.{k}' is missing (a number in m)")
            m[k] = require_range(f"{key}.{k}", t[k])
        if ("speed" in t) == ("speed_kmh" in t):
            raise ConfigError(f"give exactly one of '{key}.speed' [m/s] or '{key}.speed_kmh'")
        if "speed" in t:
            m["speed"] = require_range(f"{key}.speed", t["speed"], -500.0, 500.0)
        else:
            m["speed"] = require_range(f"{key}.speed_kmh", t["speed_kmh"], -1800.0, 1800.0) / 3.6
        m["component"] = require_choice(f"{key}.component", t.get("component", "z"), "xyz")
        m.update(_time_function(key, t))
        moving.append(m)

    receivers = _parse_receivers(cfg.get("receivers", []))
    train = None
    if "train_loads" in cfg:
        from vtts_jax.soil.sources.train_loads import parse_train_loads

        train = parse_train_loads(cfg["train_loads"])

    output = OutputTable.parse(cfg.get("output"))
    return {
        "absorbing": absorbing,
        "time": time_,
        "solver": solver,
        "loads": {"point": points, "moving": moving},
        "train_loads": train,
        "receivers": receivers,
        "output": output,
    }


def _parse_receivers(raw: Any) -> list[dict[str, Any]]:
    out: list[dict[str, Any]] = []
    if isinstance(raw, Mapping):  # a line spec
        check_keys(raw, RECEIVER_LINE_KEYS, "receivers")
        if "start" in raw or "stop" in raw or "n" in raw:
            for k in ("start", "stop", "n"):
                if k not in raw:
                    raise ConfigError(
                        f"config key 'receivers.{k}' is missing: a receiver line needs start, "
                        "stop ([x, y, z] in m) and n"
                    )
            a = _vec3("receivers.start", raw["start"])
            b = _vec3("receivers.stop", raw["stop"])
            n = require_int_range("receivers.n", raw["n"], 1, 100000)
            prefix = raw.get("prefix", "r")
            if not isinstance(prefix, str):
                raise ConfigError(f"config key 'receivers.prefix' must be a string, got {prefix!r}")
            for k, p in enumerate(np.linspace(a, b, n)):
                out.append({"name": f"{prefix}{k}", "x": p[0], "y": p[1], "z": p[2],
                            "key": f"receivers (line point {k})"})
        for k, p in enumerate(raw.get("points", [])):
            v = _vec3(f"receivers.points[{k}]", p)
            out.append({"name": f"p{k}", "x": v[0], "y": v[1], "z": v[2],
                        "key": f"receivers.points[{k}]"})
    else:
        for i, t in enumerate(_tables("receivers", raw) if raw else []):
            key = f"receivers[{i}]"
            check_keys(t, RECEIVER_KEYS, key)
            r = {"name": str(t.get("name", f"r{i}"))}
            for k in ("x", "y", "z"):
                if k not in t:
                    raise ConfigError(f"config key '{key}.{k}' is missing (a number in m)")
                r[k] = require_range(f"{key}.{k}", t[k])
            r["key"] = f"{key} ({r['name']!r})"
            out.append(r)
    names = [r["name"] for r in out]
    if len(set(names)) != len(names):
        raise ConfigError(f"config key 'receivers': receiver names must be unique, got {names}")
    return out


def solver_options(run: Mapping[str, Any]) -> dict[str, Any]:
    """The :class:`~vtts_jax.soil.solver.simulate.SoilSolver` keyword arguments that a parsed run's
    ``[time]``, ``[solver]`` and ``[absorbing]`` tables set (dtype is the caller's, since it
    needs ``jax.enable_x64``)."""
    sv, t = run["solver"], run["time"]
    return {
        "dt": t.dt,
        "cfl": t.cfl,
        "absorbing": run["absorbing"],
        "rayleigh_hz": (sv.rayleigh_f1_hz, sv.rayleigh_f2_hz),
        "symmetry_x0": sv.symmetry_x0,
        "fixed_bottom": sv.fixed_bottom,
        "formulation": sv.formulation,
        "beta_mode": sv.beta_mode,
        "stiffness_damping": sv.stiffness_damping,
        "stiffness_xi_max": sv.stiffness_xi_max,
        "time_stepping": sv.time_stepping,
        "stability_check": sv.stability_check,
        "chunk_steps": t.chunk_steps,
    }


def build_loads(mesh: ExtrudedMesh, run: Mapping[str, Any]) -> list:
    """The loads of a parsed run on ``mesh``; a point outside the model is a ConfigError."""
    from vtts_jax.soil.sources.loads import MovingLoad, PointLoad

    loads = []
    for i, p in enumerate(run["loads"]["point"]):
        loads.append(
            PointLoad(mesh, p["position"], p["component"], make_time_function(p),
                      key=f"loads.point[{i}].position")
        )
    for i, m in enumerate(run["loads"]["moving"]):
        loads.append(
            MovingLoad(mesh, m["x0"], m["y"], m["z"], m["speed"], m["component"],
                       make_time_function(m), key=f"loads.moving[{i}] (y, z)")
        )
    return loads


def receiver_points(run: Mapping[str, Any]) -> tuple[np.ndarray, list[str], list[str]]:
    """(P, 3) points [m], their names and their config keys."""
    recs = run["receivers"]
    pts = np.array([[r["x"], r["y"], r["z"]] for r in recs], dtype=float).reshape(-1, 3)
    return pts, [r["name"] for r in recs], [r["key"] for r in recs]


def resolved_run(run: Mapping[str, Any]) -> dict[str, Any]:
    """The run tables with every default filled, for config.resolved.json."""
    out = copy.deepcopy(dict(run))
    for name in ("absorbing", "time", "solver", "output"):
        out[name] = run[name].resolved()
    if out.get("train_loads") is None:
        out.pop("train_loads", None)
    out["receivers"] = [{k: r[k] for k in RECEIVER_KEYS} for r in run["receivers"]]
    return out
