"""Tests of the Lamb's-problem reference (vtts_jax/verification/lamb.py) against independent
evaluations.

Independent references used here (scipy is a test-only dependency):
- scipy's Carlson integrals for the package's own R_F / R_J / R_C;
- a Cagniard-de Hoop quadrature of the surface step response, derived separately from the
  transform-domain solution (see docs/verification_lamb.md, "Independent checks"), with
  scipy.integrate.quad: pointwise agreement with the closed form;
- the Laplace transform of the step response against the Hankel integral of the exact
  transform-domain kernel (no Cagniard path at all): a check of the whole function, sign included;
- Boussinesq's static solution, the arrival times, Pekeris's explicit constants at nu = 1/4.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate, special

from vtts_jax.config import ConfigError
from vtts_jax.verification import lamb

SQ3 = math.sqrt(3.0)


# ------------------------------------------------------------------------------------------
# independent Cagniard-de Hoop quadrature (mu = 1, r = 1, Cs = 1; downward load, down positive)
# ------------------------------------------------------------------------------------------
def _kernels(p2: complex, a2: float) -> tuple[complex, complex, complex]:
    """n_alpha / R, (2P^2 + 1 - 2 n_a n_b) / R and R at slowness^2 p2 (complex, Im = +0)."""
    na = np.sqrt(p2 + a2)
    nb = np.sqrt(p2 + 1.0)
    r = (2 * p2 + 1) ** 2 - 4 * p2 * na * nb
    return na / r, (2 * p2 + 1 - 2 * na * nb) / r, r


def _dehoop(tau: float, nu: float) -> tuple[float, float]:
    """(g_z, g_r) of an UPWARD load (up / outward positive) by Cagniard-de Hoop quadrature.

    For a downward load (z down): w(tau) = -(1/pi^2) int_0^Q Im W_z(q^2 - tau^2 + i0) dq,
    u_r(tau) = -(tau/pi^2) int_0^Q Im W_r(q^2 - tau^2 + i0) dq, Q = sqrt(tau^2 - a2); the
    Rayleigh pole (P^2 = -gamma^2) is a principal value for W_z and a delta for W_r.
    """
    a2 = (1 - 2 * nu) / (2 - 2 * nu)
    if tau <= math.sqrt(a2):
        return 0.0, 0.0
    # Rayleigh slowness^2 from the unsquared equation, by bisection on real slowness
    def ray(y: float) -> float:
        return (2 * y * y - 1) ** 2 - 4 * y * y * math.sqrt(y * y - a2) * math.sqrt(y * y - 1)

    lo, hi = 1.0 + 1e-12, 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ray(mid) * ray(lo) > 0 else (lo, mid)
    g = 0.5 * (lo + hi)
    q_end = math.sqrt(tau * tau - a2)

    def fz(q: float) -> float:
        return _kernels(complex(q * q - tau * tau, 0.0), a2)[0].imag

    def fr(q: float) -> float:
        return _kernels(complex(q * q - tau * tau, 0.0), a2)[1].imag

    q_b = [math.sqrt(tau * tau - 1)] if tau > 1 else []  # n_beta branch point
    if tau > g:
        # principal value at the pole q_r: subtract h(q_r) / (q^2 - q_r^2), h = f_z (q^2 - q_r^2),
        # and add back its PV integral ln|(Q - q_r)/(Q + q_r)| / (2 q_r) in closed form
        q_r = math.sqrt(tau * tau - g * g)
        p2 = complex(-g * g, 0.0)
        na, nb = np.sqrt(p2 + a2), np.sqrt(p2 + 1)
        drdp2 = 4 * (2 * p2 + 1) - 4 * na * nb - 2 * p2 * (nb / na + na / nb)
        h_r = (na / drdp2).imag
        wz = integrate.quad(lambda q: (fz(q) * (q * q - q_r * q_r) - h_r) / (q * q - q_r * q_r),
                            0, q_end, points=sorted([q_r, *q_b]), limit=400, epsabs=0,
                            epsrel=1e-12)[0]
        wz += h_r * math.log(abs((q_end - q_r) / (q_end + q_r))) / (2 * q_r)
    else:
        wz = integrate.quad(fz, 0, q_end, points=q_b or None, limit=400, epsabs=0,
                            epsrel=1e-12)[0]
    q_lo = math.sqrt(tau * tau - 1) if tau > 1 else 0.0  # W_r is real (no jump) for q < q_lo
    wr = integrate.quad(fr, q_lo, q_end, limit=400, epsabs=0, epsrel=1e-12)[0]
    uz_down = -wz / math.pi**2
    ur_down = -tau * wr / math.pi**2
    if tau > g:
        p2 = complex(-g * g, 0.0)
        na, nb = np.sqrt(p2 + a2), np.sqrt(p2 + 1)
        num = 2 * p2 + 1 - 2 * na * nb
        drdp2 = 4 * (2 * p2 + 1) - 4 * na * nb - 2 * p2 * (nb / na + na / nb)
        # Im[c / (x + i0)] = -pi c delta(x); delta(q^2 - q_r^2) = delta(q - q_r) / (2 q_r)
        q_r = math.sqrt(tau * tau - g * g)
        ur_down += tau / math.pi**2 * math.pi * (num / drdp2).real / (2 * q_r)
    # same vertical sign for down/down and up/up; radial flips with the load direction
    return uz_down, -ur_down


@pytest.mark.parametrize("nu", [0.25, 0.2])
def test_step_response_matches_cagniard_de_hoop(nu):
    c = lamb.lamb_constants(nu)
    taus = np.concatenate([
        np.linspace(c.tau_p + 1e-3, 0.999, 9),
        np.linspace(1.001, c.gamma - 2e-3, 6),
        c.gamma + np.array([1e-3, 0.02, 0.3, 1.0, 3.0, 10.0]),
    ])
    gz, gr = lamb.step_response_dimensionless(taus, c)
    for tau, z, r in zip(taus, gz, gr, strict=True):
        dz, dr = _dehoop(float(tau), nu)
        scale = (1 - nu) / (2 * math.pi)  # static vertical: a natural magnitude
        assert abs(z - dz) <= 1e-7 * max(abs(dz), scale * 1e-2), (tau, z, dz)
        assert abs(r - dr) <= 1e-7 * max(abs(dr), scale * 1e-2), (tau, r, dr)


def test_radial_after_rayleigh_is_not_only_the_pole_term():
    """For tau > gamma the elliptic part persists; dropping it is a ~1% error at tau = 2."""
    c = lamb.lamb_constants(0.25)
    tau = np.array([2.0])
    _, gr = lamb.step_response_dimensionless(tau, c)
    pole = c.rayleigh_residue * 2.0 / (4 * math.pi * math.sqrt(4.0 - c.gamma**2))
    assert abs(gr[0] - pole) / abs(gr[0]) > 5e-3
    assert gr[0] == pytest.approx(_dehoop(2.0, 0.25)[1], rel=1e-7)


# ------------------------------------------------------------------------------------------
# Laplace transform against the Hankel integral of the transform-domain solution
# ------------------------------------------------------------------------------------------
def _mapped_gauss(a: float, b: float, n: int = 200) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre on [a, b] through u -> 3u^2 - 2u^3 (smooths (end)^(-1/2) singularities)."""
    x, w = np.polynomial.legendre.leggauss(n)
    u, w = 0.5 * (x + 1), 0.5 * w
    return a + (b - a) * (3 * u * u - 2 * u**3), (b - a) * w * 6 * u * (1 - u)


def _laplace_of_closed_form(s: float, nu: float) -> tuple[float, float]:
    """int_0^inf exp(-s tau) g(tau) dtau of the closed form: mapped Gauss-Legendre on
    [tau_P, 1], [1, gamma], [gamma, gamma + 1], Gauss-Laguerre beyond."""
    c = lamb.lamb_constants(nu)
    g = c.gamma
    pieces = [_mapped_gauss(a, b) for a, b in ((c.tau_p, 1.0), (1.0, g), (g, g + 1.0))]
    nodes = [nd for nd, _ in pieces]
    xl, wl = np.polynomial.laguerre.laggauss(80)
    tau = np.concatenate([*nodes, g + 1.0 + xl / s])
    w = np.concatenate([*(wt * np.exp(-s * nd) for nd, wt in pieces),
                        wl * np.exp(-s * (g + 1.0)) / s])
    gz, gr = lamb.step_response_dimensionless(tau, c)
    return float(np.sum(w * gz)), float(np.sum(w * gr))


def _laplace_of_hankel(s: float, nu: float) -> tuple[float, float]:
    """Laplace transform of the step response from the transform-domain surface solution:
    w(k, s) = s^2 nu_a / R(k), Phi(k, s) = -(2k^2 + s^2 - 2 nu_a nu_b) / R(k) (downward unit
    impulse, z down, mu = Cs = r = 1), u_z = H0[w], u_r = d/dr H0[Phi]; the static parts are
    subtracted and added back in closed form (Boussinesq). For real s > 0, R(k) has no real
    zero, so the integrands are smooth: Gauss-Legendre on unit-length panels."""
    a2 = (1 - 2 * nu) / (2 - 2 * nu)
    xg, wg = np.polynomial.legendre.leggauss(16)
    kmax = 10000.0  # the truncated tail is O(s^2 kmax^-2.5): ~5e-7 relative at s = 4
    left = np.arange(0.0, kmax, 1.0)
    k = (left[:, None] + 0.5 * (xg + 1)).ravel()
    wk = np.tile(0.5 * wg, left.size)
    na, nb = np.sqrt(k * k + s * s * a2), np.sqrt(k * k + s * s)
    r = (2 * k * k + s * s) ** 2 - 4 * k * k * na * nb
    w_hat = s * s * na / r
    phi_hat = -(2 * k * k + s * s - 2 * na * nb) / r
    iz = np.sum(wk * (w_hat * k - (1 - nu)) * special.j0(k))
    ir = np.sum(wk * -(phi_hat * k * k - (1 - 2 * nu) / 2) * special.j1(k))
    wz = ((1 - nu) + iz) / (2 * math.pi)  # H0[(1 - nu)/k](r = 1) = (1 - nu) / (2 pi)
    wr = (-(1 - 2 * nu) / 2 + ir) / (2 * math.pi)  # -(1/2pi) int (1-2nu)/2 J1 dk, int J1 = 1
    # impulse -> step: divide by s; downward -> upward load: the vertical (up/up) keeps its
    # sign, the radial flips
    return wz / s, -wr / s


@pytest.mark.parametrize("s", [0.5, 1.5, 4.0])
def test_laplace_transform_matches_hankel_integral(s):
    cz, cr = _laplace_of_closed_form(s, 0.25)
    hz, hr = _laplace_of_hankel(s, 0.25)
    assert cz == pytest.approx(hz, rel=2e-6)
    assert cr == pytest.approx(hr, rel=2e-6)


# ------------------------------------------------------------------------------------------
# structure: constants, static limit, arrivals
# ------------------------------------------------------------------------------------------
def test_pekeris_constants_at_quarter():
    c = lamb.lamb_constants(0.25)
    assert c.a2 == pytest.approx(1 / 3, rel=1e-15)
    assert c.roots == pytest.approx((0.25, (3 - SQ3) / 4, (3 + SQ3) / 4), rel=1e-15)
    a1, a2, a3 = c.vertical_coeffs
    # Pekeris (1955): u_z = P/(32 pi mu r) [6 - sqrt3/sqrt(tau^2 - 1/4)
    #   + sqrt(3 sqrt3 - 5)/sqrt(tau^2 - (3 - sqrt3)/4) - sqrt(3 sqrt3 + 5)/sqrt(gamma^2 - tau^2)]
    assert 6 * a1 == pytest.approx(SQ3, rel=1e-14)
    assert 6 * a2 == pytest.approx(-math.sqrt(3 * SQ3 - 5), rel=1e-13)
    assert 6 * a3 == pytest.approx(math.sqrt(3 * SQ3 + 5), rel=1e-14)
    assert c.rayleigh_residue == pytest.approx(0.5, rel=1e-14)
    # the general-nu root finder agrees with the exact roots next to nu = 1/4
    c2 = lamb.lamb_constants(0.25 + 1e-9)
    assert c2.roots == pytest.approx(c.roots, rel=1e-7)
    tau = np.linspace(0.6, 1.5, 50)
    assert np.allclose(lamb.step_response_dimensionless(tau, c2)[0],
                       lamb.step_response_dimensionless(tau, c)[0], rtol=1e-6)


@pytest.mark.parametrize("nu", [0.05, 0.25, 0.26])
def test_rayleigh_root_solves_unsquared_equation(nu):
    c = lamb.lamb_constants(nu)
    for i, x in enumerate(c.roots):
        xi = 1 / x  # (c / Cs)^2
        lhs = (2 - xi) ** 2
        rhs = 4 * np.sqrt(complex(1 - c.a2 * xi)) * np.sqrt(complex(1 - xi))
        if i == 2:
            assert abs(lhs - rhs) < 1e-12  # the true Rayleigh root
        else:
            assert abs(lhs - rhs) > 1e-3  # spurious roots of the squared equation
    if nu == 0.25:
        assert 1 / c.gamma == pytest.approx(0.919401, abs=1e-6)  # C_R / Cs


def test_static_limit_boussinesq():
    nu = 0.25
    c = lamb.lamb_constants(nu)
    hs = lamb.HalfSpace(150.0, 1900.0, nu)
    r, force = 7.0, -3.0e4  # a downward load
    uz_st, ur_st = hs.static_displacement(r, force)
    mu = hs.shear_modulus
    assert uz_st == pytest.approx(-3.0e4 * (1 - nu) / (2 * math.pi * mu * r))
    assert ur_st == pytest.approx(-3.0e4 * (1 - 2 * nu) / (4 * math.pi * mu * r))
    assert uz_st < 0 and ur_st < 0  # down, and towards the load
    t_r = hs.arrivals(r)[2]
    # vertical: exactly static after the Rayleigh arrival
    uz, _ = lamb.step_response(hs, r, t_r * np.array([1.001, 1.5, 10.0]), force)
    assert np.allclose(uz, uz_st, rtol=1e-14)
    # radial: tends to static as 1/tau^2
    errs = []
    for f in (10.0, 100.0, 1000.0):
        _, ur = lamb.step_response(hs, r, np.array([f * t_r]), force)
        errs.append(abs(ur[0] / ur_st - 1))
    assert errs[2] < 1e-5
    assert errs[0] / errs[1] == pytest.approx(100, rel=0.05)
    assert errs[1] / errs[2] == pytest.approx(100, rel=0.05)
    # the dimensionless form, for the record
    gz, gr = lamb.step_response_dimensionless(np.array([1e4]), c)
    assert gz[0] == pytest.approx((1 - nu) / (2 * math.pi), rel=1e-14)
    assert gr[0] == pytest.approx((1 - 2 * nu) / (4 * math.pi), rel=1e-7)


def test_arrivals_zero_before_p_and_rayleigh_singularity():
    hs = lamb.HalfSpace(100.0, 2000.0, 0.25)
    r = 10.0
    tp, ts, tr = hs.arrivals(r)
    assert tp == pytest.approx(r / (100.0 * SQ3))
    assert ts == pytest.approx(r / 100.0)
    assert tr == pytest.approx(r / (0.919401 * 100.0), rel=1e-6)
    assert hs.p_wave_speed == pytest.approx(100 * SQ3)
    t = np.linspace(0, tp * (1 - 1e-12), 200)
    uz, ur = lamb.step_response(hs, r, t)
    assert np.all(uz == 0) and np.all(ur == 0)
    # both start continuously from zero at the P arrival (linearly in t - t_P)
    eps = np.array([1e-6, 1e-5])
    uz, ur = lamb.step_response(hs, r, tp * (1 + eps))
    assert np.all(np.abs(uz) < 1e-3 * abs(hs.static_displacement(r)[0]))
    assert uz[1] / uz[0] == pytest.approx(10, rel=1e-2)
    assert ur[1] / ur[0] == pytest.approx(10, rel=1e-2)
    # vertical: -(gamma - tau)^(-1/2) singularity just before t_R, the static value after
    c = hs.constants
    g = c.gamma
    d = np.array([1e-6, 1e-8, 1e-10])
    gz, _ = lamb.step_response_dimensionless(g - d, c)
    f_st = (1 - 0.25) / (2 * math.pi)
    assert np.allclose((gz - f_st) * np.sqrt(2 * g * d), -f_st * c.vertical_coeffs[2], rtol=1e-4)
    # radial: +(tau - gamma)^(-1/2) just after, finite before
    _, gr_after = lamb.step_response_dimensionless(g + d, c)
    assert np.allclose(gr_after * np.sqrt(2 * g * d), c.rayleigh_residue * g / (4 * math.pi),
                       rtol=1e-3)
    _, gr_before = lamb.step_response_dimensionless(g - d, c)
    assert np.all(np.abs(gr_before) < 0.01)
    # the vertical's steepest point in a sampled record sits at the Rayleigh arrival
    tt = np.linspace(0.5 * tp, 2 * tr, 4001)
    uz, _ = lamb.step_response(hs, r, tt)
    assert abs(tt[np.argmin(uz)] - tr) <= tt[1] - tt[0]


def test_scaling_and_linearity():
    hs = lamb.HalfSpace(80.0, 1800.0, 0.25)
    t = np.linspace(0.01, 0.5, 37)
    uz1, ur1 = lamb.step_response(hs, 5.0, t, 2.0)
    uz2, ur2 = lamb.step_response(hs, 10.0, 2 * t, 1.0)
    assert np.allclose(uz1, 4 * uz2, rtol=1e-13) and np.allclose(ur1, 4 * ur2, rtol=1e-13)


# ------------------------------------------------------------------------------------------
# elliptic integrals
# ------------------------------------------------------------------------------------------
def test_carlson_integrals_match_scipy():
    rng = np.random.default_rng(1)
    x, y = rng.uniform(0, 3, 500), rng.uniform(0, 3, 500)
    z, p = rng.uniform(1e-3, 3, 500), rng.uniform(1e-2, 4, 500)
    assert np.allclose(lamb.carlson_rf(x, y, z), special.elliprf(x, y, z), rtol=1e-13)
    assert np.allclose(lamb.carlson_rj(x, y, z, p), special.elliprj(x, y, z, p), rtol=1e-11)
    assert np.allclose(lamb.carlson_rc(x, z), special.elliprc(x, z), rtol=1e-13)
    m = np.concatenate([rng.uniform(0, 1, 200), 1 - np.logspace(-14, -1, 20)])
    assert np.allclose(lamb.ellipk(m), special.ellipk(m), rtol=1e-13)
    for n, mm in [(0.7, 0.3), (-0.78, 0.999999), (3.0, 0.5), (-0.5, 0.0)]:
        ref = integrate.quad(
            lambda th, n=n, mm=mm: 1 / ((1 + n * math.sin(th) ** 2)
                                        * math.sqrt(1 - mm * math.sin(th) ** 2)),
            0, math.pi / 2, epsabs=0, epsrel=1e-13, limit=200)[0]
        assert float(lamb.ellippi_plus(n, mm)) == pytest.approx(ref, rel=1e-11)


# ------------------------------------------------------------------------------------------
# convolution with a band-limited source
# ------------------------------------------------------------------------------------------
def test_ricker_derivative_and_zero_mean():
    src = lamb.Ricker(10.0)
    t = np.linspace(1e-3, 0.4, 301)
    h = 1e-7
    fd = (src.value(t + h) - src.value(t - h)) / (2 * h)
    assert np.allclose(src.derivative(t), fd, atol=1e-6 * np.max(np.abs(fd)))
    tt = np.linspace(0, src.support[1], 20001)
    assert abs(np.trapezoid(src.value(tt), tt)) < 1e-9
    assert abs(src.value(0.0)) < 1e-8 and abs(src.value(src.support[1])) < 1e-15


def test_convolution_converges_with_quadrature_order():
    hs = lamb.HalfSpace(100.0, 2000.0, 0.25)
    src = lamb.Ricker(10.0, amplitude=-1.0e3)
    t = np.linspace(0.0, 0.35, 351)
    ref = lamb.convolved_response(hs, 8.0, t, src, n_gauss=128)
    errs = []
    for n in (8, 16, 24, 32, 48):
        u = lamb.convolved_response(hs, 8.0, t, src, n_gauss=n)
        errs.append(max(lamb.relative_l2_error(u[k], ref[k]) for k in (0, 1)))
    # spectral convergence (measured: 3.0, 6.5e-2, 3.0e-4, 2.5e-7, 7e-12)
    assert all(e1 < 0.05 * e0 for e0, e1 in zip(errs[1:4], errs[2:5], strict=True))
    assert errs[4] < 1e-9  # the default order


@pytest.mark.slow  # ~1 min: thousands of scalar closed-form calls inside scipy's quad
def test_convolution_matches_adaptive_quadrature():
    hs = lamb.HalfSpace(100.0, 2000.0, 0.25)
    src = lamb.Ricker(10.0)
    r = 6.0
    tp, ts, tr = hs.arrivals(r)
    record = lamb.convolved_response(hs, r, np.linspace(0, 0.3, 301), src)
    times = np.array([0.16, 0.21])  # the P-S part and the Rayleigh pulse
    uz, ur = lamb.convolved_response(hs, r, times, src)
    for k, t in enumerate(times):
        for comp, u in ((0, uz), (1, ur)):
            def integrand(s, comp=comp, t=t):
                g = lamb.step_response(hs, r, np.array([s]))[comp][0]
                return g * float(src.derivative(t - s))

            edges = [tp, ts, tr, t]
            total = 0.0
            for a, b in zip(edges[:-1], edges[1:], strict=True):
                opts = dict(limit=100, epsabs=0, epsrel=1e-8)
                if comp == 0 and b == tr:  # (t_R - s)^(-1/2)
                    val = integrate.quad(lambda s: integrand(s) * math.sqrt(tr - s), a, b,
                                         weight="alg", wvar=(0.0, -0.5), **opts)
                elif comp == 1 and a == tr:  # (s - t_R)^(-1/2)
                    val = integrate.quad(lambda s: integrand(s) * math.sqrt(s - tr), a, b,
                                         weight="alg", wvar=(-0.5, 0.0), **opts)
                else:
                    val = integrate.quad(integrand, a, b, **opts)
                total += val[0]
            total += float(src.value(0.0)) * lamb.step_response(hs, r, np.array([t]))[comp][0]
            scale = np.max(np.abs(record[comp]))
            assert abs(u[k] - total) < 1e-7 * scale, (t, comp, u[k], total)


def test_smooth_ramp_reaches_static_and_sign():
    hs = lamb.HalfSpace(120.0, 2000.0, 0.25)
    r = 6.0
    src = lamb.SmoothRamp(0.02, amplitude=-5.0e3)  # a downward load switched on smoothly
    tr = hs.arrivals(r)[2]
    t = np.array([tr + 0.03, 10 * tr, 100 * tr])
    uz, ur = lamb.convolved_response(hs, r, t, src)
    uz_st, ur_st = hs.static_displacement(r, -5.0e3)
    assert np.allclose(uz, uz_st, rtol=1e-9)  # vertical is exactly static past t_R + rise
    assert ur[2] == pytest.approx(ur_st, rel=1e-4)
    assert abs(ur[1] / ur_st - 1) > abs(ur[2] / ur_st - 1)
    assert uz_st < 0 and ur_st < 0


def test_bad_input_is_refused():
    with pytest.raises(ConfigError, match="poisson_ratio"):
        lamb.lamb_constants(0.3)
    with pytest.raises(ConfigError, match="poisson_ratio"):
        lamb.HalfSpace(100.0, 2000.0, 0.45)
    with pytest.raises(ConfigError, match="shear_wave_speed"):
        lamb.HalfSpace(-1.0, 2000.0, 0.25)
    with pytest.raises(ConfigError, match="density"):
        lamb.HalfSpace(100.0, 0.0, 0.25)
    hs = lamb.HalfSpace(100.0, 2000.0, 0.25)
    with pytest.raises(ConfigError, match="r = "):
        lamb.step_response(hs, 0.0, np.array([0.1]))
    assert lamb.NU_MAX == pytest.approx(0.2631, abs=1e-4)


def test_from_moduli_matches_speeds():
    hs = lamb.HalfSpace.from_moduli(5.0e7, 0.25, 2000.0)
    assert hs.shear_modulus == pytest.approx(2.0e7)
    assert hs.shear_wave_speed == pytest.approx(100.0)
    assert hs.p_wave_speed == pytest.approx(100.0 * SQ3)
