"""Lamb's problem: closed-form surface displacements of an elastic half-space under a vertical
point load, the reference solution of the FE soil model's verification.

A vertical point force ``F_z(t)`` acts at the origin of the surface ``z = 0`` of a homogeneous,
isotropic, linear-elastic half-space ``z <= 0``. This module gives the displacement of the surface
point at horizontal distance ``r``:

- the **step response** (force ``F_z(t) = P H(t)``) in closed form: Pekeris (1955) for Poisson's
  ratio 1/4 (purely algebraic vertical part; complete elliptic integrals of the first and third
  kinds in the radial part), in the general-nu form of Kausel (2012) that reduces to Pekeris's at
  nu = 1/4, valid while the Rayleigh cubic has three real roots (0 < nu < 0.2631);
- the **response to a band-limited force** (the convolution with the step response) is in
  :func:`vtts_jax.verification.lamb.convolved_response`.

Sign convention (the project's): z up, the force positive upward, ``u_z`` positive upward, ``u_r``
positive away from the load. A downward load of magnitude P is ``force = -P``; it pushes the
surface down (``u_z < 0`` in the static limit) and pulls surface points towards the load
(``u_r < 0``). In dimensionless time ``tau = t Cs / r`` the arrivals are ``tau_P = Cs/Cp``
(= 1/sqrt(3) for nu = 1/4), ``tau_S = 1`` and ``tau_R = gamma = Cs / C_R`` with
``gamma^2 = (3 + sqrt 3)/4`` for nu = 1/4.

Everything here is plain numpy in float64: the reference is never traced or differentiated.
This module holds the closed form (the Rayleigh constants, the elliptic integrals, the step
response, the half-space); :mod:`vtts_jax.verification.lamb` the convolution with a source and
the FE verification's helpers.
The elliptic integrals are Carlson's symmetric forms R_F, R_J, R_C by duplication (Carlson 1995,
Numer. Algorithms 10, 13-26; DLMF 19.36), so the package needs no scipy.

References:
    Pekeris, C. L. (1955). The seismic surface pulse. PNAS 41, 469-480.
    Kausel, E. (2012). Lamb's problem at its simplest. Proc. R. Soc. A 469, 20120462.
    Mooney, H. M. (1974). Some numerical solutions for Lamb's problem. BSSA 64, 473-491.
    Carlson, B. C. (1995). Numerical computation of real or complex elliptic integrals.
"""

from __future__ import annotations

import math
from typing import Any

import equinox as eqx
import numpy as np

from vtts_jax.config import ConfigError

#: Poisson's ratios for which the Rayleigh cubic has three distinct real roots below and above
#: the P arrival as the closed form needs (the upper end is where the two spurious roots merge,
#: nu = 0.2631...; computed in :func:`_nu_upper_limit`).
NU_MIN = 1e-3


def _nu_upper_limit() -> float:
    """Poisson's ratio at which the two small roots of the Rayleigh cubic merge (bisection)."""

    def disc(nu: float) -> float:
        a2 = (1 - 2 * nu) / (2 - 2 * nu)
        # cubic -16 (1-a2) x^3 + 8 (3 - 2 a2) x^2 - 8 x + 1; discriminant of a x^3+b x^2+c x+d
        a, b, c, d = -16 * (1 - a2), 8 * (3 - 2 * a2), -8.0, 1.0
        return 18 * a * b * c * d - 4 * b**3 * d + b**2 * c**2 - 4 * a * c**3 - 27 * a**2 * d**2

    lo, hi = 0.25, 0.30  # three real roots at 0.25 (disc > 0), a complex pair at 0.30
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if disc(mid) > 0 else (lo, mid)
    return lo


NU_MAX = _nu_upper_limit()


# ------------------------------------------------------------------------------------------
# Carlson symmetric elliptic integrals (real arguments), vectorised
# ------------------------------------------------------------------------------------------
def carlson_rf(x: Any, y: Any, z: Any) -> np.ndarray:
    """R_F(x, y, z) = 1/2 int_0^inf dt / sqrt((t+x)(t+y)(t+z)); x, y, z >= 0, at most one zero."""
    x, y, z = (np.array(v, dtype=float) for v in np.broadcast_arrays(x, y, z))
    for _ in range(60):
        sx, sy, sz = np.sqrt(x), np.sqrt(y), np.sqrt(z)
        lam = sx * sy + sy * sz + sz * sx
        x, y, z = 0.25 * (x + lam), 0.25 * (y + lam), 0.25 * (z + lam)
        a = (x + y + z) / 3.0
        if np.all(np.abs(np.stack([x, y, z]) - a) <= 1e-4 * np.abs(a)):
            break
    a = (x + y + z) / 3.0
    dx, dy, dz = 1 - x / a, 1 - y / a, 1 - z / a
    e2 = dx * dy - dz * dz
    e3 = dx * dy * dz
    return (1 - e2 / 10 + e3 / 14 + e2 * e2 / 24 - 3 * e2 * e3 / 44) / np.sqrt(a)


def carlson_rc(x: Any, y: Any) -> np.ndarray:
    """R_C(x, y) = R_F(x, y, y) for x >= 0, y > 0 (closed form in atan / atanh, DLMF 19.2.17-18)."""
    x, y = (np.array(v, dtype=float) for v in np.broadcast_arrays(x, y))
    out = np.empty_like(x)
    d = x - y
    small = np.abs(d) <= 1e-4 * y
    # series about x = y: R_C(y(1+e), y) = (1 - e/6 + 3e^2/40 - 5e^3/112) / sqrt(y), e = d / y
    e = np.where(small, d / y, 0.0)
    out[small] = ((1 - e / 6 + 3 * e * e / 40 - 5 * e**3 / 112) / np.sqrt(y))[small]
    lt = (~small) & (x < y)
    gt = (~small) & (x > y)
    if np.any(lt):
        s = np.sqrt(y[lt] - x[lt])
        out[lt] = np.arccos(np.sqrt(x[lt] / y[lt])) / s
    if np.any(gt):
        s = np.sqrt(x[gt] - y[gt])
        out[gt] = np.arccosh(np.sqrt(x[gt] / y[gt])) / s
    return out


def carlson_rj(x: Any, y: Any, z: Any, p: Any) -> np.ndarray:
    """R_J(x, y, z, p) = 3/2 int_0^inf dt / ((t+p) sqrt((t+x)(t+y)(t+z))); x, y, z >= 0, p > 0.

    Duplication with the R_C sum (Carlson 1995, Algorithm for R_J; DLMF 19.36.2).
    """
    x, y, z, p = (np.array(v, dtype=float) for v in np.broadcast_arrays(x, y, z, p))
    delta = (p - x) * (p - y) * (p - z)
    total = np.zeros_like(x)
    fac = 1.0
    for m in range(60):
        sx, sy, sz, sp = np.sqrt(x), np.sqrt(y), np.sqrt(z), np.sqrt(p)
        lam = sx * sy + sy * sz + sz * sx
        d = (sp + sx) * (sp + sy) * (sp + sz)
        e = delta * 4.0 ** (-3 * m) / (d * d)
        total = total + fac * carlson_rc(1.0, 1.0 + e) / d
        fac *= 0.25
        x, y, z, p = 0.25 * (x + lam), 0.25 * (y + lam), 0.25 * (z + lam), 0.25 * (p + lam)
        a = (x + y + z + 2 * p) / 5.0
        if np.all(np.abs(np.stack([x, y, z, p]) - a) <= 1e-4 * np.abs(a)):
            break
    a = (x + y + z + 2 * p) / 5.0
    dx, dy, dz = (a - x) / a, (a - y) / a, (a - z) / a
    dp = -(dx + dy + dz) / 2
    e2 = dx * dy + dx * dz + dy * dz - 3 * dp * dp
    e3 = dx * dy * dz + 2 * e2 * dp + 4 * dp**3
    e4 = (2 * dx * dy * dz + e2 * dp + 3 * dp**3) * dp
    e5 = dx * dy * dz * dp * dp
    series = (
        1 - 3 * e2 / 14 + e3 / 6 + 9 * e2 * e2 / 88 - 3 * e4 / 22 - 9 * e2 * e3 / 52 + 3 * e5 / 26
    )
    return fac * series / (a * np.sqrt(a)) + 6 * total


def ellipk(m: Any) -> np.ndarray:
    """Complete elliptic integral of the first kind K(m) = int_0^{pi/2} (1 - m sin^2)^(-1/2)."""
    m = np.asarray(m, dtype=float)
    return carlson_rf(0.0, 1.0 - m, 1.0)


def ellippi_plus(n: Any, m: Any) -> np.ndarray:
    """int_0^{pi/2} dtheta / ((1 + n sin^2 theta) sqrt(1 - m sin^2 theta)), n > -1, 0 <= m < 1.

    This is the complete integral of the third kind Pi(-n | m) in the DLMF sign convention
    (Kausel's 2012 notation uses +n): R_F(0, 1-m, 1) - (n/3) R_J(0, 1-m, 1, 1+n).
    """
    n, m = np.broadcast_arrays(np.asarray(n, dtype=float), np.asarray(m, dtype=float))
    return carlson_rf(0.0, 1.0 - m, 1.0) - (n / 3.0) * carlson_rj(0.0, 1.0 - m, 1.0, 1.0 + n)


# ------------------------------------------------------------------------------------------
# Rayleigh cubic and the dimensionless step responses
# ------------------------------------------------------------------------------------------
class LambConstants(eqx.Module):
    """The roots and coefficients of the closed form for one Poisson's ratio (all static floats).

    ``x1 < x2 < a2 < 1 < x3`` are the roots of ``16(1-a2) x^3 - 8(3-2 a2) x^2 + 8 x - 1 = 0`` in
    the variable ``x = (Cs / c)^2`` (the squared Rayleigh equation), ``a2 = (Cs/Cp)^2``;
    ``x3 = gamma^2`` is the true Rayleigh root, ``x1, x2`` are spurious roots of the squared
    equation. For nu = 1/4: ``x = 1/4, (3 - sqrt 3)/4, (3 + sqrt 3)/4`` and ``a2 = 1/3``.
    """

    poisson_ratio: float = eqx.field(static=True)
    a2: float = eqx.field(static=True)
    roots: tuple[float, float, float] = eqx.field(static=True)

    @property
    def b2(self) -> float:
        return 1.0 - self.a2

    @property
    def tau_p(self) -> float:
        """Dimensionless P arrival Cs/Cp."""
        return math.sqrt(self.a2)

    @property
    def gamma(self) -> float:
        """Dimensionless Rayleigh arrival Cs/C_R."""
        return math.sqrt(self.roots[2])

    def _others(self, i: int) -> float:
        xi = self.roots[i]
        return math.prod(xi - xj for j, xj in enumerate(self.roots) if j != i)

    @property
    def vertical_coeffs(self) -> tuple[float, float, float]:
        """A_i = (x_i - 1/2)^2 sqrt|a2 - x_i| / prod_{j != i} (x_i - x_j) (Kausel 2012)."""
        return tuple(
            (xi - 0.5) ** 2 * math.sqrt(abs(self.a2 - xi)) / self._others(i)
            for i, xi in enumerate(self.roots)
        )

    @property
    def radial_coeffs(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """(c_i, n_i): c_i = (1 - 2 x_i)(1 - x_i) / prod (x_i - x_j), n_i = b2 / (a2 - x_i)."""
        c = tuple(
            (1 - 2 * xi) * (1 - xi) / self._others(i) for i, xi in enumerate(self.roots)
        )
        n = tuple(self.b2 / (self.a2 - xi) for xi in self.roots)
        return c, n

    @property
    def rayleigh_residue(self) -> float:
        """C = (2 x3 - 1)^3 / (1 - 4 x3 + 8 b2 x3^3): the Rayleigh-pole term of u_r is
        C tau / (4 pi sqrt(tau^2 - gamma^2)) for tau > gamma (C = 1/2 at nu = 1/4)."""
        x3 = self.roots[2]
        return (2 * x3 - 1) ** 3 / (1 - 4 * x3 + 8 * self.b2 * x3**3)


def lamb_constants(poisson_ratio: float = 0.25) -> LambConstants:
    """Roots and coefficients of the closed form; exact (Pekeris) at nu = 1/4.

    Raises ConfigError naming ``poisson_ratio`` outside (NU_MIN, NU_MAX) = (0.001, 0.2631...),
    where the closed form in real roots holds.
    """
    nu = float(poisson_ratio)
    if not NU_MIN <= nu < NU_MAX:
        raise ConfigError(
            f"config key 'poisson_ratio' = {poisson_ratio!r} is out of range for the Lamb "
            f"closed form: allowed [{NU_MIN:g}, {NU_MAX:.4f})"
        )
    a2 = (1 - 2 * nu) / (2 - 2 * nu)
    if nu == 0.25:
        s3 = math.sqrt(3.0)
        roots = (0.25, (3 - s3) / 4, (3 + s3) / 4)
    else:
        r = np.roots([16 * (1 - a2), -8 * (3 - 2 * a2), 8.0, -1.0])
        roots = tuple(float(v) for v in np.sort(r.real))
        # polish with Newton steps on the cubic (np.roots is accurate to ~1e-12 only)
        def cub(x: float) -> float:
            return ((16 * (1 - a2) * x - 8 * (3 - 2 * a2)) * x + 8) * x - 1

        def dcub(x: float) -> float:
            return (48 * (1 - a2) * x - 16 * (3 - 2 * a2)) * x + 8

        roots = tuple(x - cub(x) / dcub(x) for x in roots)
        roots = tuple(x - cub(x) / dcub(x) for x in roots)
    if not (roots[0] < roots[1] < a2 < 1.0 < roots[2]):  # pragma: no cover - guarded by range
        raise ConfigError(f"config key 'poisson_ratio' = {poisson_ratio!r}: roots {roots} unusable")
    return LambConstants(poisson_ratio=nu, a2=a2, roots=roots)


def step_response_dimensionless(tau: Any, consts: LambConstants) -> tuple[np.ndarray, np.ndarray]:
    """Dimensionless surface step response (g_z, g_r) at ``tau = t Cs / r``.

    The displacement under an upward force P H(t) is ``u_z = P g_z / (mu r)`` (up positive) and
    ``u_r = P g_r / (mu r)`` (outward positive), mu the shear modulus. Pieces (x = roots,
    A_i = vertical_coeffs, (c_i, n_i) = radial_coeffs, b2 = 1 - a2):

    - tau < tau_P: g_z = g_r = 0.
    - tau_P < tau < 1: g_z = F/2 [1 - A1/sqrt(tau^2 - x1) - A2/sqrt(tau^2 - x2)
      - A3/sqrt(x3 - tau^2)], F = (1 - nu)/(2 pi);
      g_r = tau [2 K(m) - sum_i c_i Pi(n_i m | m)] / (8 pi^2 b2^1.5), m = (tau^2 - a2)/b2.
    - 1 < tau < gamma: g_z = F [1 - A3/sqrt(x3 - tau^2)];
      g_r = tau sqrt(m) [2 K(m) - sum_i c_i Pi(n_i | m)] / (8 pi^2 b2^1.5), m = b2/(tau^2 - a2).
    - tau > gamma: g_z = F (exactly the static value);
      g_r = (the same elliptic expression as for 1 < tau < gamma)
      + C tau / (4 pi sqrt(tau^2 - gamma^2)), C = rayleigh_residue (1/2 at nu = 1/4).

    Pi(n | m) here is :func:`ellippi_plus` (``1 + n sin^2`` in the denominator). The Rayleigh
    arrival is singular: g_z -> -inf as tau -> gamma from below (then jumps to F), g_r -> +inf
    as tau -> gamma from above, both as (distance)^(-1/2); at tau = gamma exactly this returns
    -inf / +inf. For tau > gamma the elliptic part of g_r does not vanish (it decays as
    1/tau^2): the Rayleigh-pole term alone is not the solution there (checked against a
    Cagniard-de Hoop quadrature in tests/verification/test_lamb_reference.py).
    """
    tau = np.asarray(tau, dtype=float)
    x1, x2, x3 = consts.roots
    a2, b2 = consts.a2, consts.b2
    a1c, a2c, a3c = consts.vertical_coeffs
    cc, nn = consts.radial_coeffs
    tp, g = consts.tau_p, consts.gamma
    f_static = (1 - consts.poisson_ratio) / (2 * math.pi)
    fr = 1.0 / (8 * math.pi**2 * b2**1.5)
    # m = 1 exactly (tau = 1) is a removable log-cancellation; nudge off it
    t = np.where(np.abs(tau - 1.0) < 1e-13, 1.0 + 1e-13, tau)
    t2 = np.where(np.isfinite(t), t, 0.0) ** 2
    gz = np.zeros_like(t)
    gr = np.zeros_like(t)

    ps = (t > tp) & (t < 1.0)
    if np.any(ps):
        tt2 = t2[ps]
        gz[ps] = 0.5 * f_static * (
            1 - a1c / np.sqrt(tt2 - x1) - a2c / np.sqrt(tt2 - x2) - a3c / np.sqrt(x3 - tt2)
        )
        m = (tt2 - a2) / b2
        pis = (ci * ellippi_plus(ni * m, m) for ci, ni in zip(cc, nn, strict=True))
        ell = 2 * ellipk(m) - sum(pis)
        gr[ps] = fr * t[ps] * ell

    after = t > 1.0
    if np.any(after):
        tt2 = t2[after]
        # m and tau sqrt(m) written to stay finite as tau -> inf
        inv = 1.0 / t[after]
        m = b2 * inv * inv / (1.0 - a2 * inv * inv)
        ell = 2 * ellipk(m) - sum(ci * ellippi_plus(ni, m) for ci, ni in zip(cc, nn, strict=True))
        gr[after] = fr * math.sqrt(b2) / np.sqrt(1.0 - a2 * inv * inv) * ell

    sr = (t > 1.0) & (t < g)
    if np.any(sr):
        gz[sr] = f_static * (1 - a3c / np.sqrt(x3 - t2[sr]))

    ra = t > g
    if np.any(ra):
        gz[ra] = f_static
        # (tau^2 - x3) from the difference (tau - gamma) keeps accuracy next to the arrival
        inv = 1.0 / t[ra]
        gr[ra] += consts.rayleigh_residue / (4 * math.pi * np.sqrt((1 - g * inv) * (1 + g * inv)))

    at = t == g
    gz[at] = -np.inf
    gr[at] = np.inf
    return gz, gr


# ------------------------------------------------------------------------------------------
# Physical half-space
# ------------------------------------------------------------------------------------------
class HalfSpace(eqx.Module):
    """A homogeneous elastic half-space: S-wave speed [m/s], density [kg/m^3], Poisson's ratio."""

    shear_wave_speed: float
    density: float
    poisson_ratio: float = 0.25

    def __check_init__(self) -> None:
        if not (self.shear_wave_speed > 0 and math.isfinite(self.shear_wave_speed)):
            raise ConfigError(
                f"config key 'shear_wave_speed' = {self.shear_wave_speed!r} is out of range: "
                "must be > 0"
            )
        if not (self.density > 0 and math.isfinite(self.density)):
            raise ConfigError(
                f"config key 'density' = {self.density!r} is out of range: must be > 0"
            )
        lamb_constants(self.poisson_ratio)  # validates the range

    @classmethod
    def from_moduli(cls, youngs_modulus: float, poisson_ratio: float, density: float) -> HalfSpace:
        """From E [Pa], nu [-], rho [kg/m^3] (the config keys of a material)."""
        mu = youngs_modulus / (2 * (1 + poisson_ratio))
        return cls(math.sqrt(mu / density), density, poisson_ratio)

    @property
    def shear_modulus(self) -> float:
        """mu = rho Cs^2 [Pa]."""
        return self.density * self.shear_wave_speed**2

    @property
    def constants(self) -> LambConstants:
        return lamb_constants(self.poisson_ratio)

    @property
    def p_wave_speed(self) -> float:
        """Cp [m/s]."""
        return self.shear_wave_speed / math.sqrt(self.constants.a2)

    @property
    def rayleigh_wave_speed(self) -> float:
        """C_R [m/s]."""
        return self.shear_wave_speed / self.constants.gamma

    def arrivals(self, r: float) -> tuple[float, float, float]:
        """(t_P, t_S, t_R) [s] at distance r [m]."""
        c = self.constants
        ts = r / self.shear_wave_speed
        return c.tau_p * ts, ts, c.gamma * ts

    def static_displacement(self, r: Any, force: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        """Boussinesq's static surface displacement (u_z, u_r) [m] under a force [N], up positive:
        u_z = F (1 - nu)/(2 pi mu r), u_r = F (1 - 2 nu)/(4 pi mu r)."""
        r = np.asarray(r, dtype=float)
        mu, nu = self.shear_modulus, self.poisson_ratio
        return (
            force * (1 - nu) / (2 * math.pi * mu * r),
            force * (1 - 2 * nu) / (4 * math.pi * mu * r),
        )


def step_response(
    half_space: HalfSpace, r: float, t: Any, force: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """Surface displacement (u_z, u_r) [m] at distance r [m], times t [s], under F_z = force H(t).

    ``force`` [N] is positive upward; u_z is up positive, u_r outward positive.
    """
    check_distance(r)
    tau = np.asarray(t, dtype=float) * half_space.shear_wave_speed / r
    gz, gr = step_response_dimensionless(tau, half_space.constants)
    scale = force / (half_space.shear_modulus * r)
    return scale * gz, scale * gr


def check_distance(r: float) -> None:
    if not (r > 0 and math.isfinite(r)):
        raise ConfigError(f"receiver distance r = {r!r} is out of range: must be > 0 [m]")
