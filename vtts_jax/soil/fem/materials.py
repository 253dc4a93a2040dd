"""Isotropic linear-elastic materials of the soil model, as a differentiable pytree.

A :class:`MaterialTable` holds one entry per material (soil layer, tunnel lining, concrete base):
density, Young's modulus, Poisson's ratio and the Rayleigh damping ratio. The four arrays are JAX
leaves, so ``jax.grad`` of a simulation result with respect to them (or to wave speeds through
:meth:`MaterialTable.from_velocities`) works; the names are static.

Defaults: the paper's Table 3 (soil layers) and Table 4 (lining and base) of Liang et al.,
Appl. Sci. 2026, 16, 4668. The rail of Table 4 belongs to the track model, not to this table.

Relations used (isotropic elasticity, e.g. Achenbach, *Wave Propagation in Elastic Solids*, 1973):

    mu = E / (2 (1 + nu)),   lam = E nu / ((1 + nu) (1 - 2 nu)),
    cs = sqrt(mu / rho),     cp = sqrt((lam + 2 mu) / rho),
    nu = (cp^2 - 2 cs^2) / (2 (cp^2 - cs^2)),   E = 2 rho cs^2 (1 + nu).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from vtts_jax.soil.fem.material_params import (  # noqa: F401  (re-exported: one definition)
    MATERIAL_KEYS,
    PAPER_LAYERS,
    PAPER_MATERIALS,
    e_nu_from_velocities,
    lame_from_e_nu,
    wave_speeds_from_dict,
)


def _leaf(values: Any, dtype: Any) -> Any:
    return jnp.asarray(values, dtype=dtype) if dtype is not None else jnp.asarray(values)


class MaterialTable(eqx.Module):
    """Per-material properties; index ``i`` is the material id used by the mesh.

    Attributes:
        density: (n,) mass density rho [kg/m^3].
        youngs_modulus: (n,) Young's modulus E [Pa].
        poisson_ratio: (n,) Poisson's ratio nu [-].
        damping_ratio: (n,) Rayleigh damping ratio xi [-] (applied at two frequencies, see
            :func:`rayleigh_coefficients`).
        names: (static) material names, ``names[i]`` is material id ``i``.
    """

    density: Any
    youngs_modulus: Any
    poisson_ratio: Any
    damping_ratio: Any
    names: tuple[str, ...] = eqx.field(static=True)

    def __check_init__(self) -> None:
        n = len(self.names)
        for name in MATERIAL_KEYS:
            shape = jnp.shape(getattr(self, name))
            if shape != (n,):
                raise ValueError(f"MaterialTable.{name} has shape {shape}, expected ({n},)")

    @property
    def n_materials(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        """Material id of ``name``."""
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"no material {name!r}; materials are {list(self.names)}") from None

    def lame(self) -> tuple[Any, Any]:
        """Lame parameters (lam, mu) [Pa], each (n,)."""
        e, nu = self.youngs_modulus, self.poisson_ratio
        mu = e / (2.0 * (1.0 + nu))
        lam = e * nu / ((1.0 + nu) * (1.0 - 2.0 * nu))
        return lam, mu

    def wave_speeds(self) -> tuple[Any, Any]:
        """Body-wave speeds (cp, cs) [m/s], each (n,)."""
        lam, mu = self.lame()
        cp = jnp.sqrt((lam + 2.0 * mu) / self.density)
        cs = jnp.sqrt(mu / self.density)
        return cp, cs

    def to_dicts(self) -> dict[str, dict[str, float]]:
        """``{name: {density, youngs_modulus, poisson_ratio, damping_ratio}}`` as floats (SI)."""
        arrays = {k: np.asarray(getattr(self, k), dtype=float) for k in MATERIAL_KEYS}
        return {
            name: {k: float(arrays[k][i]) for k in MATERIAL_KEYS}
            for i, name in enumerate(self.names)
        }

    @classmethod
    def from_dicts(
        cls, materials: Mapping[str, Mapping[str, float]], dtype: Any = None
    ) -> MaterialTable:
        """Build from ``{name: {density, youngs_modulus, poisson_ratio, damping_ratio}}`` (SI).

        The order of ``materials`` gives the material ids. No range checks here (this is also
        called under tracing); config input is validated by :mod:`geometry_config`.
        """
        names = tuple(materials)
        cols = {k: [materials[n][k] for n in names] for k in MATERIAL_KEYS}
        return cls(*(_leaf(cols[k], dtype) for k in MATERIAL_KEYS), names=names)

    @classmethod
    def from_velocities(
        cls,
        names: Sequence[str],
        cp: Any,
        cs: Any,
        density: Any,
        damping_ratio: Any,
        dtype: Any = None,
    ) -> MaterialTable:
        """Build from P- and S-wave speeds [m/s], density [kg/m^3] and damping ratio [-].

        Differentiable in all four (so a calibration can work in wave speeds).
        """
        cp, cs = _leaf(cp, dtype), _leaf(cs, dtype)
        rho, xi = _leaf(density, dtype), _leaf(damping_ratio, dtype)
        cp, cs, rho, xi = jnp.broadcast_arrays(cp, cs, rho, xi)
        nu = (cp**2 - 2.0 * cs**2) / (2.0 * (cp**2 - cs**2))
        e = 2.0 * rho * cs**2 * (1.0 + nu)
        return cls(rho, e, nu, xi, names=tuple(names))


def rayleigh_coefficients(damping_ratio: Any, f1: Any, f2: Any) -> tuple[Any, Any]:
    """Rayleigh coefficients with damping ratio ``xi`` at the frequencies f1 and f2 [Hz].

    With C = alpha M + beta K the modal damping ratio is xi(w) = alpha / (2 w) + beta w / 2.
    Requiring xi(w1) = xi(w2) = xi (Chowdhury & Dasgupta 2003, the paper's Ref. [26], eq. for
    two modes i, j with equal ratios) gives

        alpha = 2 xi w1 w2 / (w1 + w2)   [1/s],   beta = 2 xi / (w1 + w2)   [s],

    with w = 2 pi f. Between f1 and f2 the ratio is below xi (minimum 2 xi sqrt(w1 w2)/(w1 + w2)
    at sqrt(f1 f2)); outside it rises. Works elementwise on arrays and is differentiable.
    """
    w1 = 2.0 * jnp.pi * jnp.asarray(f1)
    w2 = 2.0 * jnp.pi * jnp.asarray(f2)
    xi = jnp.asarray(damping_ratio)
    alpha = 2.0 * xi * w1 * w2 / (w1 + w2)
    beta = 2.0 * xi / (w1 + w2)
    return alpha, beta


def rayleigh_damping_ratio(alpha: Any, beta: Any, f: Any) -> Any:
    """Damping ratio [-] of C = alpha M + beta K at frequency f [Hz]: alpha/(2w) + beta w/2."""
    w = 2.0 * jnp.pi * jnp.asarray(f)
    return alpha / (2.0 * w) + beta * w / 2.0
