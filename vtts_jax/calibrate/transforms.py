"""Bounded parameters: a scaled sigmoid between physical bounds, so no iterate leaves them.

A parameter is one property of one material: ``cs`` (S-wave speed [m/s]), ``cp`` (P-wave speed
[m/s]), ``nu`` (Poisson's ratio), ``rho`` (density [kg/m^3]) or ``xi`` (damping ratio). The
optimiser works on unbounded ``z``; the physical value is

    theta = lo + (hi - lo) sigmoid(z).

``cp`` together with ``cs`` of the same material: its lower bound moves with Cs,
``lo_cp(Cs) = max(lo, sqrt(2) (1 + 1e-3) Cs)``, so Cp > sqrt(2) Cs (nu > 0) at every iterate; the
config check requires hi > sqrt(2) (1 + 1e-3) x the upper bound of Cs. Bounds: cs, cp, rho > 0;
nu in (0, 0.5); xi in [0, 1). ``cp`` and ``nu`` of one material are exclusive.
"""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from vtts_jax.calibrate.config import (  # noqa: F401  (re-exported: one definition)
    CP_MARGIN,
    PARAMETER_KINDS,
    Parameter,
    parse_parameters,
)
from vtts_jax.config import ConfigError


class Transform:
    """z (unbounded, (n,)) <-> theta (physical, (n,)) for a list of parameters."""

    def __init__(self, params: Sequence[Parameter]):
        self.params = list(params)
        self.lo = np.array([p.lower for p in params])
        self.hi = np.array([p.upper for p in params])
        labels = [p.label for p in params]
        # index of the Cs that moves each Cp's lower bound (-1: none)
        self.cs_of = np.array([
            labels.index(f"{p.material}.cs") if p.kind == "cp" and f"{p.material}.cs" in labels
            else -1 for p in params
        ])

    @property
    def labels(self) -> list[str]:
        return [p.label for p in self.params]

    def _lower(self, theta_cs):
        lo = jnp.asarray(self.lo)
        for i, j in enumerate(self.cs_of):
            if j >= 0:
                lo = lo.at[i].set(jnp.maximum(self.lo[i], CP_MARGIN * theta_cs[j]))
        return lo

    def to_physical(self, z):
        z = jnp.asarray(z)
        s = jax.nn.sigmoid(z)
        hi = jnp.asarray(self.hi, s.dtype)
        theta = jnp.asarray(self.lo, s.dtype) + (hi - jnp.asarray(self.lo, s.dtype)) * s
        if np.any(self.cs_of >= 0):
            lo = self._lower(theta).astype(s.dtype)
            theta = lo + (hi - lo) * s
        return theta

    def to_unbounded(self, theta) -> np.ndarray:
        theta = np.asarray(theta, float)
        lo = np.asarray(self._lower(jnp.asarray(theta)), float)
        s = (theta - lo) / (self.hi - lo)
        if np.any(s <= 0) or np.any(s >= 1):
            bad = int(np.flatnonzero((s <= 0) | (s >= 1))[0])
            raise ConfigError(f"parameter {self.labels[bad]!r} = {theta[bad]:g} is outside its "
                              f"bounds ({lo[bad]:g}, {self.hi[bad]:g})")
        return np.log(s) - np.log1p(-s)

    def start(self) -> np.ndarray:
        return self.to_unbounded([p.start for p in self.params])

    def corner(self) -> dict[str, dict[str, float]]:
        """Per material the values of the stiffest corner of the bounds (for the time step):
        the upper bounds of cs, cp, nu and xi, the lower bound of rho."""
        out: dict[str, dict[str, float]] = {}
        for p in self.params:
            out.setdefault(p.material, {})[p.kind] = p.lower if p.kind == "rho" else p.upper
        return out
