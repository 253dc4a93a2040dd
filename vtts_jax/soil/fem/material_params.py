"""Material parameters of the soil model as plain numbers: the config keys, the paper's tables
and the elastic relations (no JAX: the config parsers use them before anything is imported).

Defaults: the paper's Table 3 (soil layers) and Table 4 (lining and base) of Liang et al.,
Appl. Sci. 2026, 16, 4668. The rail of Table 4 belongs to the track model.

Relations (isotropic elasticity, e.g. Achenbach, *Wave Propagation in Elastic Solids*, 1973):

    mu = E / (2 (1 + nu)),   lam = E nu / ((1 + nu) (1 - 2 nu)),
    cs = sqrt(mu / rho),     cp = sqrt((lam + 2 mu) / rho),
    nu = (cp^2 - 2 cs^2) / (2 (cp^2 - cs^2)),   E = 2 rho cs^2 (1 + nu).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

#: The config keys of one material, in SI units; also what config.resolved.json writes.
MATERIAL_KEYS: tuple[str, ...] = ("density", "youngs_modulus", "poisson_ratio", "damping_ratio")

#: Table 3 of the paper: (top depth [m], bottom depth [m], material). The last layer is printed as
#: '<36 m'; the model is 70 m deep, so it runs to 70 m.
PAPER_LAYERS: tuple[tuple[float, float, str], ...] = (
    (0.0, 8.0, "soil_0_8m"),
    (8.0, 12.0, "soil_8_12m"),
    (12.0, 16.0, "soil_12_16m"),
    (16.0, 36.0, "soil_16_36m"),
    (36.0, 70.0, "soil_36_70m"),
)

#: Tables 3 and 4 of the paper in SI units. Table 4 gives no damping ratio for the concrete; the
#: soil's 0.02 is used for it too (an assumption, stated in docs/soil_mesh.md).
PAPER_MATERIALS: dict[str, dict[str, float]] = {
    "soil_0_8m": dict(density=1600.0, youngs_modulus=168e6, poisson_ratio=0.35,
                      damping_ratio=0.02),
    "soil_8_12m": dict(density=1800.0, youngs_modulus=207e6, poisson_ratio=0.37,
                       damping_ratio=0.02),
    "soil_12_16m": dict(density=1900.0, youngs_modulus=388e6, poisson_ratio=0.30,
                        damping_ratio=0.02),
    "soil_16_36m": dict(density=2000.0, youngs_modulus=592e6, poisson_ratio=0.37,
                        damping_ratio=0.02),
    "soil_36_70m": dict(density=2100.0, youngs_modulus=828e6, poisson_ratio=0.30,
                        damping_ratio=0.02),
    "lining": dict(density=2500.0, youngs_modulus=31.5e9, poisson_ratio=0.18,
                   damping_ratio=0.02),
    "base": dict(density=2500.0, youngs_modulus=28.0e9, poisson_ratio=0.20,
                 damping_ratio=0.02),
}


def lame_from_e_nu(youngs_modulus: float, poisson_ratio: float) -> tuple[float, float]:
    """(lam, mu) [Pa] from E [Pa] and nu [-], plain floats."""
    mu = youngs_modulus / (2.0 * (1.0 + poisson_ratio))
    lam = youngs_modulus * poisson_ratio / ((1.0 + poisson_ratio) * (1.0 - 2.0 * poisson_ratio))
    return lam, mu


def wave_speeds_from_dict(m: Mapping[str, float]) -> tuple[float, float]:
    """(cp, cs) [m/s] of one material dict (plain floats, for reports and config checks)."""
    lam, mu = lame_from_e_nu(m["youngs_modulus"], m["poisson_ratio"])
    return float(np.sqrt((lam + 2 * mu) / m["density"])), float(np.sqrt(mu / m["density"]))


def e_nu_from_velocities(cp: float, cs: float, density: float) -> tuple[float, float]:
    """(E [Pa], nu [-]) from cp, cs [m/s] and density [kg/m^3], plain floats."""
    nu = (cp**2 - 2.0 * cs**2) / (2.0 * (cp**2 - cs**2))
    return 2.0 * density * cs**2 * (1.0 + nu), nu
