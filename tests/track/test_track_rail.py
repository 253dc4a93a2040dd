"""Rail: Hermite elements, band storage, truncated Khat^-1, static deflection vs Winkler."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vtts_jax.track import config as tc
from vtts_jax.track import contact as ct
from vtts_jax.track import rail as rl
from vtts_jax.track import simulate as sm
from vtts_jax.track.factory import build_model
from vtts_jax.track.integrate import newmark_constants

EI = 210e9 * 3.217e-5
M = 7830 * 7.745e-3


def test_hermite_partition_of_unity_and_cubic_exactness():
    with jax.enable_x64(True):
        le = 0.6
        xi = jnp.linspace(0, 1, 11)
        n = rl.hermite(xi, le)
        np.testing.assert_allclose(n[:, 0] + n[:, 2], 1.0, atol=1e-14)
        # w(x) = x^3 - 2 x^2 + x / 3 on [0, le]: nodal values and slopes reproduce it exactly
        w = lambda x: x**3 - 2 * x**2 + x / 3  # noqa: E731
        dw = lambda x: 3 * x**2 - 4 * x + 1 / 3  # noqa: E731
        nodal = jnp.array([w(0.0), dw(0.0), w(le), dw(le)])
        np.testing.assert_allclose(n @ nodal, w(xi * le), atol=1e-14)


def test_band_matvec_blockop_and_dense_agree():
    with jax.enable_x64(True):
        mesh = rl.make_mesh(12.0, 0.6, 2)
        kb, mb, cd = rl.rail_matrices(mesh, EI, M, 60e6, 5e4, lumped=False)
        x = jax.random.normal(jax.random.PRNGKey(0), (mesh.n_dof,))
        dense = rl.band_dense(kb)
        np.testing.assert_allclose(rl.band_matvec(kb, x), dense @ x, rtol=1e-12, atol=1e-3)
        np.testing.assert_allclose(dense, dense.T, atol=1e-6)
        op = rl.BlockOp.from_band(kb, 5)
        np.testing.assert_allclose(op(x), dense @ x, rtol=1e-12, atol=1e-3)
        # total rail mass from the consistent and the lumped matrices
        ones_w = jnp.zeros(mesh.n_dof).at[0::2].set(1.0)
        for lumped in (False, True):
            _, mb, _ = rl.rail_matrices(mesh, EI, M, 60e6, 5e4, lumped=lumped)
            assert float(ones_w @ rl.band_matvec(mb, ones_w)) == pytest.approx(M * mesh.length)


@pytest.mark.parametrize("eps", [1, pytest.param(2, marks=pytest.mark.slow)])
def test_truncated_inverse_band_matches_dense_inverse(eps):
    """Patch-built band of Khat^-1 (rail long enough for the patch path) against the dense
    inverse: entries inside the band to ~tol, the discarded tail below tol."""
    with jax.enable_x64(True):
        a = newmark_constants(5e-4)
        tol = 1e-8
        wd = rl.choose_inverse_halfband(EI, M, 60e6, 5e4, 0.6, eps, a[0], a[1], False, tol)
        mesh = rl.make_mesh(90.0, 0.6, eps)
        kb, mb, cd = rl.rail_matrices(mesh, EI, M, 60e6, 5e4, lumped=False)
        khat = (kb + a[0] * mb).at[:, rl.B_BEAM].add(a[1] * cd)
        hb, pattern = eqx.filter_jit(lambda k: rl.inverse_band(mesh, k, wd))(khat)
        h = np.linalg.inv(np.asarray(rl.band_dense(khat)))
        hb_dense = np.asarray(rl.band_dense(hb))
        n = mesh.n_dof
        inside = np.abs(np.arange(n)[:, None] - np.arange(n)[None, :]) <= wd
        scale = np.sqrt(np.outer(np.abs(np.diag(h)), np.abs(np.diag(h))))
        assert np.max(np.abs(hb_dense - h)[inside] / scale[inside]) < 10 * tol
        # interior rows decay below tol by construction; the end rows slightly slower
        assert np.max(np.abs(h)[~inside] / scale[~inside]) < 3 * tol
        # the pattern basis gives the wheel columns: N . column sum
        q = rl.pattern_basis(pattern)
        e = n // 4 // eps * eps  # an interior element at a support phase
        nn = rl.hermite(jnp.asarray(0.3), mesh.element_length)
        col = np.asarray(nn @ q[0])
        ref = h[2 * e - wd: 2 * e + wd + 4, 2 * e: 2 * e + 4] @ np.asarray(nn)
        np.testing.assert_allclose(col, ref, atol=10 * tol * np.max(np.abs(ref)))


def _static_deflection(spacing, eps, frac):
    cfg = tc.resolve({
        "train": {"n_cars": 1},
        "track": {"fastener_spacing": spacing, "elements_per_span": eps,
                  "fastener_stiffness": 60e6 * spacing / 0.6},
        "simulation": {"duration": 0.01, "output_interval": 1e-3, "stats_start": 0.0,
                       "precision": "float64", "method": "zhai", "dt": 1e-3},
        "scenario": {"speed_kmh": 10.0},
    })
    # statics only: the explicit method's model skips the Newmark set-up (dt is not used)
    model = build_model(cfg, check_stability=False)
    x = np.array([30.0 + frac * spacing])

    @eqx.filter_jit
    def deflection(model):
        geo = sm.geometry(model)
        ops = sm.operators(model, geo)
        e, xi = sm._split_coord(x, geo.mesh.element_length, geo.mesh.n_elements)
        nn, d = sm._contact_shape(geo.mesh, jnp.asarray(e), jnp.asarray(xi))
        u = sm.static_rail(model, geo, ops, nn, d)  # one wheel carrying P0
        return -jnp.sum(nn * u[d]), ops.p0

    w, p0 = deflection(model)
    return float(w), float(p0)


@pytest.mark.parametrize("frac", [0.0, 0.5])
def test_static_deflection_against_winkler_beam(frac):
    """Under one static wheel load P0, the rail on discrete fasteners (k = k_f / spacing) is
    within 2 % of P lambda / (2k), lambda = (k / 4EI)^(1/4), at a support and mid-span; and
    converges to it as the supports get denser at the same k per metre."""
    with jax.enable_x64(True):
        w, p0 = _static_deflection(0.6, 1, frac)
        ref = float(rl.winkler_static_deflection(p0, EI, 60e6 / 0.6))
        assert abs(w / ref - 1) < 0.02, (w, ref)
        w_fine, _ = _static_deflection(0.2, 2, frac)
        assert abs(w_fine / ref - 1) < 5e-4, (w_fine, ref)


def test_contact_stiffness_is_hertz_tangent_at_p0():
    with jax.enable_x64(True):
        r, p0 = 0.42, 64667.5
        g = ct.hertz_coefficient(r)
        assert g == pytest.approx(4.57 * 0.42**-0.149 * 1e-8)
        delta0 = g * p0 ** (2 / 3)
        assert float(ct.hertz_force(jnp.asarray(delta0), g)) == pytest.approx(p0, rel=1e-12)
        k_ad = jax.grad(lambda d: ct.hertz_force(d, g))(jnp.asarray(delta0))
        assert float(k_ad) == pytest.approx(float(ct.linear_stiffness(r, p0)), rel=1e-12)
        assert float(ct.hertz_tangent(jnp.asarray(delta0), g)) == pytest.approx(float(k_ad))
        assert 1.0e9 < float(ct.linear_stiffness(r, p0)) < 1.3e9
        assert float(ct.hertz_force(jnp.asarray(-1e-5), g)) == 0.0  # loss of contact
        assert float(jax.grad(lambda d: ct.hertz_force(d, g))(jnp.asarray(-1e-5))) == 0.0
