"""The ``[calibration]`` table of ``vtts calibrate`` and its cross-checks against the soil tables
and the FRF data: parsing, defaults, validation (no JAX, so that a bad value is reported before
anything is imported). The model, the misfit and the optimiser use these names.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from vtts_jax.calibrate.data import FRFData
from vtts_jax.config import (
    ConfigError,
    check_keys,
    require_positive,
    require_range,
)
from vtts_jax.config_schema import ConfigTable, option

#: The soil config tables a calibration config may hold (besides [calibration]).
SOIL_TABLES = ("domain", "mesh", "tunnel", "layers", "materials", "absorbing", "time", "solver",
               "loads", "receivers", "output")
#: ``calibration.misfit``: log-amplitude + phase, or relative complex (calibrate/misfit.py).
MISFIT_KINDS = ("log", "complex")
#: ``calibration.optimiser`` (calibrate/optimise.py).
METHODS = ("adam", "lbfgs")

#: allowed (lo, hi, lo_open, hi_open) of each parameter kind
PARAMETER_KINDS: dict[str, tuple[float, float | None, bool, bool]] = {
    "cs": (0.0, None, True, False),
    "cp": (0.0, None, True, False),
    "nu": (0.0, 0.5, True, True),
    "rho": (0.0, None, True, False),
    "xi": (0.0, 1.0, False, True),
}
CP_MARGIN = np.sqrt(2.0) * (1.0 + 1e-3)


@dataclass(frozen=True)
class Parameter:
    """One calibrated property: material name, kind, bounds and start value."""

    material: str
    kind: str
    lower: float
    upper: float
    start: float

    @property
    def label(self) -> str:
        return f"{self.material}.{self.kind}"


def parse_parameters(raw: Any, materials: Sequence[str], key: str = "calibration.parameters"
                     ) -> list[Parameter]:
    """Validate ``[[calibration.parameters]]`` (material, name, lower, upper, start)."""
    if isinstance(raw, Mapping):
        raw = [raw]
    if not isinstance(raw, list) or not raw:
        raise ConfigError(f"config key {key!r} must be a non-empty array of tables "
                          "[[calibration.parameters]] with material, name, lower, upper, start")
    out: list[Parameter] = []
    for i, t in enumerate(raw):
        k = f"{key}[{i}]"
        if not isinstance(t, Mapping):
            raise ConfigError(f"config key {k!r} must be a table")
        extra = [x for x in t if x not in ("material", "name", "lower", "upper", "start")]
        if extra:
            raise ConfigError(f"unknown config key '{k}.{extra[0]}'; allowed keys are: "
                              "lower, material, name, start, upper")
        for need in ("material", "name", "lower", "upper", "start"):
            if need not in t:
                raise ConfigError(f"config key '{k}.{need}' is missing")
        mat = t["material"]
        if mat not in materials:
            raise ConfigError(f"config key '{k}.material' = {mat!r} is not a material of the "
                              f"model; the model's materials are: {', '.join(materials)}")
        kind = t["name"]
        if kind not in PARAMETER_KINDS:
            raise ConfigError(f"config key '{k}.name' = {kind!r} is not a parameter of the "
                              f"model; choose one of: {', '.join(PARAMETER_KINDS)}")
        lo_a, hi_a, lo_open, hi_open = PARAMETER_KINDS[kind]
        lo = require_range(f"{k}.lower", t["lower"], lo_a, hi_a, lo_open=lo_open,
                           hi_open=hi_open)
        hi = require_range(f"{k}.upper", t["upper"], lo, hi_a, lo_open=True, hi_open=hi_open)
        # the start strictly inside (the sigmoid reaches the bounds only at infinity)
        start = require_range(f"{k}.start", t["start"], lo, hi, lo_open=True, hi_open=True)
        p = Parameter(mat, kind, lo, hi, start)
        if any(q.label == p.label for q in out):
            raise ConfigError(f"config key '{k}': parameter {p.label!r} is given twice")
        out.append(p)
    labels = {p.label for p in out}
    for p in out:
        if p.kind == "cp" and f"{p.material}.nu" in labels:
            raise ConfigError(f"config key {key!r}: give cp or nu of material {p.material!r}, "
                              "not both")
        if p.kind == "cp" and f"{p.material}.cs" in labels:
            cs = next(q for q in out if q.label == f"{p.material}.cs")
            i = out.index(p)
            if p.upper <= CP_MARGIN * cs.upper:
                raise ConfigError(
                    f"config key '{key}[{i}].upper' = {p.upper:g} is out of range: with Cs "
                    f"up to {cs.upper:g} m/s it must be > sqrt(2) x 1.001 x {cs.upper:g} = "
                    f"{CP_MARGIN * cs.upper:.6g} (Cp > sqrt(2) Cs, nu > 0)")
            if p.start <= CP_MARGIN * cs.start:
                raise ConfigError(
                    f"config key '{key}[{i}].start' = {p.start:g} is out of range: with Cs "
                    f"starting at {cs.start:g} m/s it must be > {CP_MARGIN * cs.start:.6g} "
                    "(Cp > sqrt(2) Cs)")
    return out


def _band(key: str, band: Any) -> list[float]:
    if not isinstance(band, list | tuple) or len(band) != 2:
        raise ConfigError(f"config key {key!r} must be [f_lo, f_hi] in Hz, got {band!r}")
    lo = require_positive(f"{key}[0]", band[0])
    return [lo, require_range(f"{key}[1]", band[1], lo, None, lo_open=True)]


def _point_names(key: str, points: Any) -> list[str]:
    points = list(points) if isinstance(points, tuple) else points
    if not isinstance(points, list) or not all(isinstance(p, str) for p in points):
        raise ConfigError(f"config key {key!r} must be a list of point names, got {points!r}")
    return points


def _point_weights(key: str, pw: Any) -> dict[str, float]:
    pw = {} if pw is None else pw
    if not isinstance(pw, Mapping):
        raise ConfigError(f"config key {key!r} must be a table {{A = 1.0}}")
    return {k: require_range(f"{key}.{k}", v, 0.0, None) for k, v in pw.items()}


@dataclass(frozen=True)
class CalibrationTable(ConfigTable):
    """``[calibration]`` of ``vtts calibrate`` (docs/calibration.md); the parameters are
    checked against the model's materials by :func:`check_setup`."""

    TABLE: ClassVar[str] = "calibration"
    parameters: tuple = option((), parse=lambda key, v: list(v) if isinstance(v, tuple) else v,
                               doc="[[calibration.parameters]] material, name, lower, upper, "
                                   "start (parse_parameters)")
    band: tuple = option((5.0, 40.0), unit="Hz", parse=_band, doc="[f_lo, f_hi] of the misfit")
    points: tuple = option((), parse=_point_names, doc="data points used (default: all)")
    point_weights: Mapping | None = option(None, parse=_point_weights,
                                           doc="weight per point (default: 1 each)")
    misfit: str = option("log", choices=MISFIT_KINDS)
    phase_weight: float = option(1.0, lo=0.0)
    optimiser: str = option("lbfgs", choices=METHODS)
    iterations: int = option(30, lo=1, hi=100000)
    tol: float = option(1e-5, lo=0.0, hi=1.0)
    gtol: float = option(1e-7, lo=0.0)
    learning_rate: float = option(0.05, positive=True)
    memory_size: int = option(10, lo=1, hi=100)
    max_linesearch_steps: int = option(12, lo=1, hi=100)
    uncertainty: bool = option(True)
    gradient: str = option("reverse", choices=("forward", "reverse"))


def parse_calibration(cfg: Mapping[str, Any]) -> dict[str, Any]:
    """Validate ``[calibration]`` (not the parameters' materials; see :func:`check_setup`)."""
    if "calibration" not in cfg:
        raise ConfigError("config has no [calibration] table: add [[calibration.parameters]]")
    return CalibrationTable.parse(cfg["calibration"]).resolved()


def check_setup(cfg: Mapping[str, Any], cal: Mapping[str, Any], data: FRFData,
                base_dir: Path | None) -> tuple[list[Parameter], FRFData, np.ndarray]:
    """Cross-checks of config, parameters and data before anything is built.

    Returns the parameters, the data of the used points and the frequencies the model
    computes (the data's inside the model's band)."""
    from vtts_jax.soil.mesh.config import parse_geometry
    from vtts_jax.soil.run_config import parse_run

    check_keys(cfg, SOIL_TABLES + ("calibration",))
    soil = {k: v for k, v in cfg.items() if k in SOIL_TABLES}
    spec = parse_geometry(soil, base_dir=base_dir)
    run = parse_run(soil)
    params = parse_parameters(cal["parameters"], list(spec.materials))
    names = [r["name"] for r in run["receivers"]]
    points = cal["points"] or list(data.points)
    for p in points:
        if p not in data.points:
            raise ConfigError(f"config key 'calibration.points' names {p!r}, which is not in "
                              f"the data's column 'point' ({', '.join(data.points)})")
        if p not in names:
            raise ConfigError(f"data column 'point' = {p!r} is not a receiver of the model; "
                              f"its [[receivers]] are: {', '.join(names)} (or set "
                              "calibration.points)")
    for k in cal["point_weights"]:
        if k not in points:
            raise ConfigError(f"config key 'calibration.point_weights.{k}': no such point; "
                              f"the points are: {', '.join(points)}")
    f_lo, f_hi = 2.0 / run["time"].duration, float(spec.mesh["fmax_hz"])
    lo, hi = cal["band"]
    if lo < f_lo - 1e-9 or hi > f_hi + 1e-9:
        raise ConfigError(
            f"config key 'calibration.band' = [{lo:g}, {hi:g}] Hz is outside the model's band: "
            f"allowed [{f_lo:g}, {f_hi:g}] Hz (2 / time.duration .. mesh.fmax_hz)")
    in_band = (data.freqs >= lo - 1e-9) & (data.freqs <= hi + 1e-9)
    if not in_band.any():
        raise ConfigError(f"data column 'f_Hz' has no frequency in calibration.band = "
                          f"[{lo:g}, {hi:g}] Hz (data: {data.freqs.min():g}.."
                          f"{data.freqs.max():g} Hz)")
    modelled = (data.freqs >= f_lo - 1e-9) & (data.freqs <= f_hi + 1e-9)
    sub = data.select(points)
    sub = FRFData(sub.freqs[modelled], sub.points, sub.y, sub.h[:, modelled])
    if np.any(np.abs(sub.h) == 0):
        raise ConfigError("data columns 're_uz_m_per_N', 'im_uz_m_per_N': |H| = 0 somewhere in "
                          "the model's band (the log misfit needs |H| > 0)")
    return params, sub, sub.freqs
