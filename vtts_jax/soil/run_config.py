"""The run tables of a soil config: absorbing layer, time, solver, loads, receivers, output.

The geometry tables (``[domain]``, ``[mesh]``, ``[tunnel]``, ``[[layers]]``, ``[materials.*]``)
belong to :mod:`vtts_jax.soil.mesh.config`; this module owns

* ``[absorbing]``: enabled, thickness [m], power, reflection, reference_speed ("cs" | "cp"),
  dashpots, kind ("damping" | "pml"), pml_reflection, pml_power, pml_alpha_hz [Hz],
  pml_stiffness_xi, pml_stiffness_power, pml_sem_stiffness_xi, pml_sem_alpha_hz [Hz] -- see
  :mod:`vtts_jax.soil.boundary.absorbing`, :mod:`vtts_jax.soil.boundary.pml` and
  :mod:`vtts_jax.soil.boundary.sem_pml`;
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

Each entry of ``[[loads.point]]``, ``[[loads.moving]]`` and ``[[receivers]]`` is a typed table
(:class:`PointLoadTable`, :class:`MovingLoadTable`, :class:`ReceiverTable`; the line form
:class:`ReceiverLineTable`) parsed with ``where = "loads.point[2]"``, and a load's time-function
keys are the table of its kind (:data:`TIME_FUNCTION_TABLES`); the parsed run keeps plain dicts.

:func:`parse_run` validates everything and raises a :class:`~vtts_jax.config.ConfigError` naming
the dotted key, the value and the allowed range; nothing is compiled before it returns.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from vtts_jax.config import ConfigError, check_keys, require_range
from vtts_jax.config_schema import ConfigTable, option, required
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
    #: "rayleigh": C = alpha M + beta K with each material's damping_ratio at rayleigh_f1_hz
    #: and rayleigh_f2_hz; "constant_q": each material's damping_ratio as a frequency-
    #: independent xi (Q^-1 = 2 xi) over [constant_q_f1_hz, constant_q_f2_hz], a generalised
    #: Maxwell body of constant_q_mechanisms relaxation mechanisms, its wave speeds the phase
    #: velocities at constant_q_reference_hz (hex8 and order N; docs/soil_attenuation.md)
    damping: str = option("rayleigh", choices=("rayleigh", "constant_q"))
    constant_q_f1_hz: float = option(1.0, unit="Hz", positive=True)
    constant_q_f2_hz: float = option(100.0, unit="Hz", lo="constant_q_f1_hz", lo_open=True,
                                     hi=10000.0)
    constant_q_mechanisms: int = option(3, lo=1, hi=8)
    constant_q_reference_hz: float = option(10.0, unit="Hz", positive=True, hi=10000.0)

    def constant_q(self):
        """The :class:`~vtts_jax.soil.fem.attenuation.ConstantQ` of ``damping =
        "constant_q"``, else None."""
        if self.damping != "constant_q":
            return None
        from vtts_jax.soil.fem.attenuation import ConstantQ

        return ConstantQ(float(self.constant_q_f1_hz), float(self.constant_q_f2_hz),
                         int(self.constant_q_mechanisms), float(self.constant_q_reference_hz))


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
COMPONENTS = ("x", "y", "z")
#: The output order of a [[receivers]] entry in config.resolved.json.
RECEIVER_KEYS = ("name", "x", "y", "z")

#: Largest load amplitude accepted [N] (a typo guard: a metro axle load is ~1.4e5 N).
MAX_AMPLITUDE = 1e9
#: Highest Ricker frequency accepted [Hz] (ground vibration: < 100 Hz; the mesh resolves less).
MAX_F0_HZ = 1000.0


def _vec3(key: str, value: Any) -> list[float]:
    if not isinstance(value, list | tuple) or len(value) != 3:
        raise ConfigError(f"config key {key!r} must be a list [x, y, z] in m, got {value!r}")
    return [require_range(f"{key}[{i}]", v) for i, v in enumerate(value)]


def _vec3_or_none(key: str, value: Any) -> list[float] | None:
    return None if value is None else _vec3(key, value)


def _points(key: str, value: Any) -> list[list[float]]:
    if not isinstance(value, list | tuple):
        raise ConfigError(f"config key {key!r} must be a list of [x, y, z] points in m, "
                          f"got {value!r}")
    return [_vec3(f"{key}[{k}]", p) for k, p in enumerate(value)]


def _as_given(key: str, value: Any) -> Any:
    return value


def _name_or_none(key: str, value: Any) -> str | None:
    return None if value is None else str(value)


def _tables(key: str, value: Any) -> list[Mapping[str, Any]]:
    if isinstance(value, Mapping):
        value = [value]
    if not isinstance(value, list) or not all(isinstance(v, Mapping) for v in value):
        raise ConfigError(f"config key {key!r} must be an array of tables ([[{key}]])")
    return value


# -- time functions: their keys sit in the load's own table, beside position / component --------
@dataclass(frozen=True)
class _PulseTable(ConfigTable):
    """The peak force of a Ricker wavelet or a smoothed step."""

    amplitude: float = option(-1.0e4, unit="N", lo=-MAX_AMPLITUDE, hi=MAX_AMPLITUDE,
                              doc="peak force (negative: downwards for component z)")


@dataclass(frozen=True)
class RickerTable(_PulseTable):
    """``time_function = "ricker"`` (:class:`~vtts_jax.soil.sources.loads.Ricker`)."""

    f0: float = option(20.0, unit="Hz", lo=0.0, hi=MAX_F0_HZ, lo_open=True,
                       doc="peak frequency of the spectrum")
    t0: float | None = option(None, unit="s", lo=0.0, hi=MAX_DURATION,
                              doc="centre; not given: 1.5 / f0")

    @classmethod
    def parse(cls, user: Any = None, where: str | None = None,
              bounds: Mapping[str, Any] | None = None) -> RickerTable:
        table = super().parse(user, where, bounds)
        if table.t0 is None:
            # 1.5 periods after t = 0 the wavelet starts from rest (f(0)/A = -1e-8); a tiny f0
            # puts that past the longest run, refused as the key's value
            where = cls.TABLE if where is None else where
            table = table.replace(t0=require_range(f"{where}.t0", 1.5 / table.f0, 0.0,
                                                   MAX_DURATION))
        return table


@dataclass(frozen=True)
class SmoothedStepTable(_PulseTable):
    """``time_function = "smoothed_step"`` (:class:`~vtts_jax.soil.sources.loads.SmoothedStep`):
    a step of height ``amplitude`` [N]."""

    rise_time: float = option(0.02, unit="s", lo=0.0, hi=MAX_DURATION, lo_open=True,
                              doc="half-cosine rise")
    t0: float = option(0.0, unit="s", lo=0.0, hi=MAX_DURATION, doc="start of the rise")


@dataclass(frozen=True)
class SampledTable(ConfigTable):
    """``time_function = "sampled"`` (:class:`~vtts_jax.soil.sources.loads.Sampled`): ``values``
    [N] at ``times`` [s] (at least two, increasing), linear between, zero outside."""

    times: list | None = option(None, unit="s", parse=_as_given)
    values: list | None = option(None, unit="N", parse=_as_given)
    amplitude: float = option(1.0, doc="factor on the values")

    @classmethod
    def parse(cls, user: Any = None, where: str | None = None,
              bounds: Mapping[str, Any] | None = None) -> SampledTable:
        table = super().parse(user, where, bounds)
        key = cls.TABLE if where is None else where
        times, values = table.times, table.values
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
        vv = [require_range(f"{key}.values[{i}]", v) for i, v in enumerate(values)]
        return table.replace(times=tt, values=vv)


TIME_FUNCTION_TABLES: dict[str, type[ConfigTable]] = {
    "ricker": RickerTable, "smoothed_step": SmoothedStepTable, "sampled": SampledTable,
}
#: every time function's keys, in the order a stray one is reported
_TF_PARAMS = tuple(dict.fromkeys(k for t in TIME_FUNCTION_TABLES.values() for k in t.options()))


def _time_function(kind: str, t: Mapping[str, Any], key: str) -> dict[str, Any]:
    """The parameters of time function ``kind`` from a load's table ``t`` (its ``key``)."""
    table = TIME_FUNCTION_TABLES[kind]
    own = table.options()
    unused = [k for k in _TF_PARAMS if k in t and k not in own]
    if unused:
        raise ConfigError(
            f"config key '{key}.{unused[0]}' is not a parameter of time_function = {kind!r}; "
            f"its keys are: {', '.join(own)}"
        )
    return table.parse({k: v for k, v in t.items() if k in own}, key).resolved()


# -- loads and receivers --------------------------------------------------------------------------
# the keys every load table has (a dataclass field cannot be shared between two classes)
_COMPONENT = dict(default="z", choices=COMPONENTS, doc="direction of the force")
_TIME_FUNCTION = dict(default="ricker", choices=TIME_FUNCTIONS,
                      doc="its keys: TIME_FUNCTION_TABLES[time_function]")


@dataclass(frozen=True)
class PointLoadTable(ConfigTable):
    """One ``[[loads.point]]`` entry: a force at a fixed point, its history set by
    ``time_function`` and that function's keys (:data:`TIME_FUNCTION_TABLES`) in the same
    table."""

    TABLE: ClassVar[str] = "loads.point"
    position: list = required(list, unit="m", parse=_vec3, missing="give [x, y, z] in m")
    component: str = option(**_COMPONENT)
    time_function: str = option(**_TIME_FUNCTION)


@dataclass(frozen=True)
class MovingLoadTable(ConfigTable):
    """One ``[[loads.moving]]`` entry: a force moving along x at constant speed (exactly one of
    ``speed``, ``speed_kmh``) from (x0, y, z); ``time_function`` and its keys as for a point
    load. :meth:`resolved` gives the speed in m/s only."""

    TABLE: ClassVar[str] = "loads.moving"
    x0: float = required(unit="m", missing="a number in m", doc="x at t = 0")
    y: float = required(unit="m", missing="a number in m")
    z: float = required(unit="m", missing="a number in m")
    speed: float | None = option(None, unit="m/s", lo=-500.0, hi=500.0)
    speed_kmh: float | None = option(None, unit="km/h", lo=-1800.0, hi=1800.0)
    component: str = option(**_COMPONENT)
    time_function: str = option(**_TIME_FUNCTION)

    def check(self, where: str) -> None:
        if (self.speed is None) == (self.speed_kmh is None):
            raise ConfigError(f"give exactly one of '{where}.speed' [m/s] or '{where}.speed_kmh'")

    def resolved(self) -> dict[str, Any]:
        out = super().resolved()
        kmh = out.pop("speed_kmh")
        if kmh is not None:
            out["speed"] = kmh / 3.6
        return out


def _load(table: type[ConfigTable], t: Mapping[str, Any], key: str) -> dict[str, Any]:
    """One load entry as the run stores it: the table's keys, then its time function's."""
    own = table.options()
    check_keys(t, [*own, *_TF_PARAMS], key)
    load = table.parse({k: v for k, v in t.items() if k in own}, key)
    return {**load.resolved(), **_time_function(load.time_function, t, key)}


@dataclass(frozen=True)
class ReceiverTable(ConfigTable):
    """One ``[[receivers]]`` entry: a point whose history is recorded."""

    TABLE: ClassVar[str] = "receivers"
    x: float = required(unit="m", missing="a number in m")
    y: float = required(unit="m", missing="a number in m")
    z: float = required(unit="m", missing="a number in m")
    name: str | None = option(None, parse=_name_or_none, doc='any value, as text; default "r<i>"')


@dataclass(frozen=True)
class ReceiverLineTable(ConfigTable):
    """``[receivers]`` as one table: ``n`` points evenly from ``start`` to ``stop`` (both
    included), named ``<prefix>0``, ``<prefix>1``, ...; and/or extra ``points`` named p0, p1,
    ...."""

    TABLE: ClassVar[str] = "receivers"
    start: list | None = option(None, unit="m", parse=_vec3_or_none, doc="[x, y, z]")
    stop: list | None = option(None, unit="m", parse=_vec3_or_none, doc="[x, y, z]")
    n: int | None = option(None, kind=int, lo=1, hi=100000)
    prefix: str = option("r")
    points: tuple = option((), unit="m", parse=_points, doc="[[x, y, z], ...]")

    def check(self, where: str) -> None:
        line = (self.start, self.stop, self.n)
        if any(v is not None for v in line):
            for k, v in zip(("start", "stop", "n"), line, strict=True):
                if v is None:
                    raise ConfigError(
                        f"config key '{where}.{k}' is missing: a receiver line needs start, "
                        "stop ([x, y, z] in m) and n"
                    )

    def receivers(self) -> list[dict[str, Any]]:
        """The line's points, then the extra points (name, x, y, z [m], key)."""
        out = []
        if self.n is not None:
            for k, p in enumerate(np.linspace(self.start, self.stop, self.n)):
                out.append({"name": f"{self.prefix}{k}", "x": p[0], "y": p[1], "z": p[2],
                            "key": f"receivers (line point {k})"})
        for k, v in enumerate(self.points):
            out.append({"name": f"p{k}", "x": v[0], "y": v[1], "z": v[2],
                        "key": f"receivers.points[{k}]"})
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
    points = [_load(PointLoadTable, t, f"loads.point[{i}]")
              for i, t in enumerate(_tables("loads.point", loads_raw.get("point", [])))]
    moving = [_load(MovingLoadTable, t, f"loads.moving[{i}]")
              for i, t in enumerate(_tables("loads.moving", loads_raw.get("moving", [])))]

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
    if isinstance(raw, Mapping):
        out = ReceiverLineTable.parse(raw).receivers()
    else:
        out = []
        for i, t in enumerate(_tables("receivers", raw) if raw else []):
            key = f"receivers[{i}]"
            rec = ReceiverTable.parse(t, key)
            name = f"r{i}" if rec.name is None else rec.name
            out.append({"name": name, "x": rec.x, "y": rec.y, "z": rec.z,
                        "key": f"{key} ({name!r})"})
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
    from vtts_jax.soil.sources.sem_loads import SemMovingLoad

    # PointLoad locates its point with the mesh's own element basis; a moving load's x
    # weights are the element's too (linear for hex8, GLL Lagrange at order N)
    moving = MovingLoad if isinstance(mesh, ExtrudedMesh) else SemMovingLoad
    loads = []
    for i, p in enumerate(run["loads"]["point"]):
        loads.append(
            PointLoad(mesh, p["position"], p["component"], make_time_function(p),
                      key=f"loads.point[{i}].position")
        )
    for i, m in enumerate(run["loads"]["moving"]):
        loads.append(
            moving(mesh, m["x0"], m["y"], m["z"], m["speed"], m["component"],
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
