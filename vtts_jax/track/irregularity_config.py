"""The ``[irregularity]`` config table: defaults and checks (no JAX, so that ``vtts`` reports a bad
value before anything is imported). The spectrum and the profiles are in
:mod:`vtts_jax.track.irregularity`; docs/irregularity.md gives the reasons for the defaults.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

from vtts_jax.config import ConfigError, require_positive
from vtts_jax.config_schema import ConfigTable, option

#: Empirical correction coefficient k ('Kc' in the paper; not printed there) [-].
AAR_K_DEFAULT = 0.25
#: Default band [m]: see docs/irregularity.md for why 0.5-50 m.
WAVELENGTH_MIN_DEFAULT = 0.5
WAVELENGTH_MAX_DEFAULT = 50.0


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


@dataclass(frozen=True)
class IrregularityTable(ConfigTable):
    """``[irregularity]``: the AAR spectrum's correction coefficient and the profile's band."""

    TABLE: ClassVar[str] = "irregularity"
    k: float = option(AAR_K_DEFAULT, positive=True, doc="AAR correction coefficient")
    wavelength_min: float = option(WAVELENGTH_MIN_DEFAULT, unit="m", positive=True,
                                   doc="shortest wavelength in the profile")
    wavelength_max: float = option(WAVELENGTH_MAX_DEFAULT, unit="m", positive=True,
                                   doc="longest wavelength in the profile")

    def check(self, where: str) -> None:
        # the order is checked here, not as a bound of wavelength_max, so that the message
        # names wavelength_min, as docs/irregularity.md quotes it
        check_band(self.k, self.wavelength_min, self.wavelength_max, where)


#: Defaults of the ``[irregularity]`` config table (SI units).
DEFAULTS: dict[str, float] = IrregularityTable.defaults()


def resolve_table(table: Mapping[str, Any] | None = None,
                  where: str = "irregularity") -> dict[str, float]:
    """The ``[irregularity]`` table with defaults filled, unknown keys refused and the values
    checked (:func:`check_band`), as floats."""
    return IrregularityTable.parse(table, where).resolved()
