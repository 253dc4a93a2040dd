"""The ``[irregularity]`` config table: defaults and checks (no JAX, so that ``vtts`` reports a bad
value before anything is imported). The spectrum and the profiles are in
:mod:`vtts_jax.track.irregularity`; docs/irregularity.md gives the reasons for the defaults.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from vtts_jax.config import ConfigError, merge_defaults, require_positive

#: Empirical correction coefficient k ('Kc' in the paper; not printed there) [-].
AAR_K_DEFAULT = 0.25
#: Default band [m]: see docs/irregularity.md for why 0.5-50 m.
WAVELENGTH_MIN_DEFAULT = 0.5
WAVELENGTH_MAX_DEFAULT = 50.0

#: Defaults of the ``[irregularity]`` config table (SI units).
DEFAULTS: dict[str, float] = {
    "k": AAR_K_DEFAULT,
    "wavelength_min": WAVELENGTH_MIN_DEFAULT,
    "wavelength_max": WAVELENGTH_MAX_DEFAULT,
}


def check_band(k: float, wavelength_min: float, wavelength_max: float,
               where: str = "irregularity") -> tuple[float, float, float]:
    """``k > 0`` and ``0 < wavelength_min < wavelength_max`` [m], else a ConfigError naming the
    key, the value and the allowed range; returns the three values."""
    kk, kmin, kmax = f"{where}.k", f"{where}.wavelength_min", f"{where}.wavelength_max"
    k = require_positive(kk, k)
    wmin = require_positive(kmin, wavelength_min)
    wmax = require_positive(kmax, wavelength_max)
    if not wmin < wmax:
        raise ConfigError(
            f"config key {kmin!r} = {wmin:g} is out of range: the band is out of order, "
            f"allowed (0, {kmax} = {wmax:g})"
        )
    return k, wmin, wmax


def resolve_table(table: Mapping[str, Any] | None = None,
                  where: str = "irregularity") -> dict[str, float]:
    """The ``[irregularity]`` table with defaults filled, unknown keys refused and the values
    checked (:func:`check_band`), as floats."""
    resolved = merge_defaults(dict(table or {}), DEFAULTS, where)
    k, wmin, wmax = check_band(resolved["k"], resolved["wavelength_min"],
                               resolved["wavelength_max"], where)
    return {"k": float(k), "wavelength_min": float(wmin), "wavelength_max": float(wmax)}
