"""The ``[calibration]`` table of ``vtts calibrate`` and its cross-checks against the soil tables
and the FRF data: parsing, defaults, validation (no JAX, so that a bad value is reported before
anything is imported). The model, the misfit and the optimiser use these names.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vtts_jax.calibrate.data import FRFData
from vtts_jax.config import (
    ConfigError,
    check_keys,
    merge_defaults,
    require_choice,
    require_int_range,
    require_positive,
    require_range,
)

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


CAL_DEFAULTS: dict[str, Any] = {
    "parameters": [],
    "band": [5.0, 40.0],
    "points": [],
    "point_weights": {},
    "misfit": "log",
    "phase_weight": 1.0,
    "optimiser": "lbfgs",
    "iterations": 30,
    "tol": 1e-5,
    "gtol": 1e-7,
    "learning_rate": 0.05,
    "memory_size": 10,
    "max_linesearch_steps": 12,
    "uncertainty": True,
    "gradient": "reverse",
}


def parse_calibration(cfg: Mapping[str, Any]) -> dict[str, Any]:
    """Validate ``[calibration]`` (not the parameters' materials; see :func:`check_setup`)."""
    if "calibration" not in cfg:
        raise ConfigError("config has no [calibration] table: add [[calibration.parameters]]")
    c = merge_defaults(cfg["calibration"], CAL_DEFAULTS, "calibration")
    band = c["band"]
    if not isinstance(band, list) or len(band) != 2:
        raise ConfigError(f"config key 'calibration.band' must be [f_lo, f_hi] in Hz, got "
                          f"{band!r}")
    lo = require_positive("calibration.band[0]", band[0])
    hi = require_range("calibration.band[1]", band[1], lo, None, lo_open=True)
    c["band"] = [lo, hi]
    c["misfit"] = require_choice("calibration.misfit", c["misfit"], MISFIT_KINDS)
    c["phase_weight"] = require_range("calibration.phase_weight", c["phase_weight"], 0.0, None)
    c["gradient"] = require_choice("calibration.gradient", c["gradient"], ("forward", "reverse"))
    c["optimiser"] = require_choice("calibration.optimiser", c["optimiser"], METHODS)
    c["iterations"] = require_int_range("calibration.iterations", c["iterations"], 1, 100000)
    c["tol"] = require_range("calibration.tol", c["tol"], 0.0, 1.0)
    c["gtol"] = require_range("calibration.gtol", c["gtol"], 0.0, None)
    c["learning_rate"] = require_positive("calibration.learning_rate", c["learning_rate"])
    c["memory_size"] = require_int_range("calibration.memory_size", c["memory_size"], 1, 100)
    c["max_linesearch_steps"] = require_int_range(
        "calibration.max_linesearch_steps", c["max_linesearch_steps"], 1, 100)
    if not isinstance(c["uncertainty"], bool):
        raise ConfigError(f"config key 'calibration.uncertainty' must be true or false, got "
                          f"{c['uncertainty']!r}")
    if not isinstance(c["points"], list) or not all(isinstance(p, str) for p in c["points"]):
        raise ConfigError(f"config key 'calibration.points' must be a list of point names, got "
                          f"{c['points']!r}")
    pw = c["point_weights"]
    if not isinstance(pw, Mapping):
        raise ConfigError("config key 'calibration.point_weights' must be a table {A = 1.0}")
    c["point_weights"] = {k: require_range(f"calibration.point_weights.{k}", v, 0.0, None)
                          for k, v in pw.items()}
    return c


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
