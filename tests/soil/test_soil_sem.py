"""Tests of the order-N spectral element (GLL points, diagonal mass, sum-factorised K u).

Each test checks against a closed form or a measured convergence rate; the measured values are
in the comments and in docs/soil_sem.md.
"""

from __future__ import annotations

from functools import cache
from math import factorial

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.sparse
import scipy.sparse.linalg

from tests.soil.meshes import dense_k, lame
from vtts_jax.soil.fem import gll, sem
from vtts_jax.soil.fem import operator as op
from vtts_jax.soil.mesh.types import box_mesh as hex8_box_mesh

L3 = (1.0, 1.5, 0.8)  # a non-cubic box [m]
A_LIN = np.array([[1.0, 2.0, 3.0], [0.5, -1.0, 2.0], [0.3, 0.2, -0.7]]) * 1e-3  # du_i/dx_j


def _mesh(order, counts=(2, 2, 2), amp=0.0, lengths=L3):
    mapping = sem.sine_mapping(lengths, amp) if amp else None
    m = sem.box_mesh(lengths, counts, order, mapping)
    return m, sem.geometry(m)


def _interior(order, counts=(2, 2, 2), lengths=L3):
    """Nodes off the box's faces, found on the unmapped lattice (the maps keep the numbering)."""
    x0 = sem.box_mesh(lengths, counts, order).nodes
    return np.all((x0 > 1e-9) & (x0 < np.asarray(lengths) - 1e-9), axis=1)


def _materials(n_el, seed=0):
    rng = np.random.default_rng(seed)
    lam, mu = lame(rng.uniform(1e8, 3e9, n_el), rng.uniform(0.15, 0.45, n_el))
    return lam, mu


# ---------------------------------------------------------------------------------------------
# GLL points, weights, derivative, interpolation


@pytest.mark.parametrize("n", range(1, 11))
def test_gll_quadrature_exact_to_2n_minus_1_and_its_defect_at_2n(n):
    x, w = gll.nodes_weights(n)
    for k in range(2 * n):
        exact = 2.0 / (k + 1) if k % 2 == 0 else 0.0
        assert abs(w @ x**k - exact) < 1e-14
    # degree 2N: E = int f - Q f = -(N+1) N^3 2^(2N+1) ((N-1)!)^4 / ((2N+1) ((2N)!)^3) f^(2N)
    # (Abramowitz & Stegun 25.4.32), f^(2N) = (2N)! for x^(2N)
    e = -(n + 1) * n**3 * 2 ** (2 * n + 1) * factorial(n - 1) ** 4 / (
        (2 * n + 1) * factorial(2 * n) ** 3
    ) * factorial(2 * n)
    defect = 2.0 / (2 * n + 1) - w @ x ** (2 * n)
    np.testing.assert_allclose(defect, e, rtol=1e-10)
    assert abs(defect) > 1e-6  # N = 10: 3.2e-6


def test_gll_nodes_weights_closed_forms():
    cases = {
        1: ([-1, 1], [1, 1]),
        2: ([-1, 0, 1], [1 / 3, 4 / 3, 1 / 3]),
        3: ([-1, -np.sqrt(1 / 5), np.sqrt(1 / 5), 1], [1 / 6, 5 / 6, 5 / 6, 1 / 6]),
        4: ([-1, -np.sqrt(3 / 7), 0, np.sqrt(3 / 7), 1],
            [1 / 10, 49 / 90, 32 / 45, 49 / 90, 1 / 10]),
    }
    for n, (xs, ws) in cases.items():
        x, w = gll.nodes_weights(n)
        np.testing.assert_allclose(x, xs, rtol=0, atol=1e-15)
        np.testing.assert_allclose(w, ws, rtol=1e-14)
    with pytest.raises(ValueError):
        gll.nodes_weights(0)
    with pytest.raises(ValueError):
        gll.nodes_weights(11)


@pytest.mark.parametrize("n", [1, 2, 4, 7, 10])
def test_derivative_matrix_exact_to_degree_n(n):
    x, _ = gll.nodes_weights(n)
    d = gll.derivative_matrix(n)
    rng = np.random.default_rng(n)
    c = rng.normal(size=n + 1)  # a random polynomial of degree n
    p, dp = np.polynomial.Polynomial(c), np.polynomial.Polynomial(c).deriv()
    np.testing.assert_allclose(d @ p(x), dp(x), rtol=0, atol=1e-12 * np.abs(c).sum() * n**2)
    np.testing.assert_allclose(d.sum(axis=1), 0.0, atol=1e-14)  # constants -> 0
    # degree n + 1 is not exact: x^(n+1) - its interpolant is (a multiple of) (1 - x^2) P_n'
    err = d @ x ** (n + 1) - (n + 1) * x**n
    assert np.abs(err).max() > 1e-3
    # the Legendre closed form (Canuto et al. 2006, ch. 2)
    pn, _ = gll.legendre(n, x)
    diff = x[:, None] - x[None, :]
    np.fill_diagonal(diff, 1.0)
    closed = pn[:, None] / (pn[None, :] * diff)
    np.fill_diagonal(closed, 0.0)
    closed[0, 0], closed[-1, -1] = -n * (n + 1) / 4, n * (n + 1) / 4
    np.testing.assert_allclose(d, closed, rtol=0, atol=1e-13 * n**2)


@pytest.mark.parametrize("n", [1, 3, 6])
def test_lagrange_weights_interpolate_degree_n_exactly(n):
    x, _ = gll.nodes_weights(n)
    rng = np.random.default_rng(1)
    pts = np.concatenate([rng.uniform(-1, 1, 50), x])  # also exactly on the nodes
    lw = gll.lagrange_weights(n, pts)
    np.testing.assert_allclose(lw.sum(axis=1), 1.0, atol=1e-14)
    np.testing.assert_array_equal(lw[-(n + 1):], np.eye(n + 1))
    p = np.polynomial.Polynomial(rng.normal(size=n + 1))
    np.testing.assert_allclose(lw @ p(x), p(pts), atol=1e-13)


# ---------------------------------------------------------------------------------------------
# mass


@pytest.mark.parametrize("n", [1, 2, 4, 5])
def test_mass_box_exact(n):
    with jax.enable_x64(True):
        m, g = _mesh(n)
        rho = np.random.default_rng(0).uniform(1500, 2500, m.n_elements)
        mass = np.asarray(sem.lumped_mass(m, g, rho))
        assert mass.shape == (m.n_nodes,) and mass.dtype == np.float64 and np.all(mass > 0)
        # every element is 1/8 of the box
        np.testing.assert_allclose(mass.sum(), rho.sum() * np.prod(L3) / 8, rtol=1e-14)


def test_mass_curved_converges_spectrally():
    """The sine-mapped box keeps its volume, so sum M = rho V is only missed by the quadrature
    of det J (degree 3N - 1 per axis against the rule's 2N - 1). Measured relative errors:
    N=2 3.9e-5, 3 4.3e-6, 4 8.9e-8, 6 1.8e-11."""
    with jax.enable_x64(True):
        errs = {}
        for n in (2, 3, 4, 6):
            m, g = _mesh(n, amp=0.08)
            errs[n] = abs(float(sem.lumped_mass(m, g, 2000.0).sum()) / (2000 * np.prod(L3)) - 1)
        assert errs[2] < 1e-4 and errs[4] < 3e-7 and errs[6] < 1e-10
        assert errs[6] < 1e-5 * errs[2]


# ---------------------------------------------------------------------------------------------
# stiffness


def test_rigid_modes_symmetry_curved():
    with jax.enable_x64(True):
        m, g = _mesh(3, amp=0.08)
        lam, mu = _materials(m.n_elements)
        f = jax.jit(sem.make_internal_force(m, g, jnp.float64))
        x = m.nodes
        scale = np.abs(np.asarray(f(x.T * 1e-3, lam, mu))).max()  # a strained state's forces
        for r in np.eye(3):
            for u in (np.tile(r[:, None], (1, m.n_nodes)), np.cross(r, x - 0.5).T):
                ku = np.asarray(f(1e-3 * u, lam, mu))
                assert np.abs(ku).max() < 1e-12 * scale
        rng = np.random.default_rng(2)
        u, v = rng.normal(size=(2, 3, m.n_nodes))
        uv, vu = float(jnp.vdot(u, f(v, lam, mu))), float(jnp.vdot(v, f(u, lam, mu)))
        np.testing.assert_allclose(uv, vu, rtol=1e-12)
        assert float(jnp.vdot(u, f(u, lam, mu))) > 0


def _trilinear_mapping(counts, lengths, amp, seed=0):
    """A piecewise-trilinear map: the element corners moved at random, straight-sided elements
    (each element's map is trilinear, whatever the order of its nodes)."""
    edges = [np.linspace(0, ln, n + 1) for ln, n in zip(lengths, counts, strict=True)]
    corners = np.stack(np.meshgrid(*edges, indexing="ij"), axis=-1)
    h = np.asarray(lengths) / np.asarray(counts)
    inner = np.all((corners > 1e-9) & (corners < np.asarray(lengths) - 1e-9), axis=-1)
    rng = np.random.default_rng(seed)
    corners = corners + inner[..., None] * amp * h * rng.uniform(-1, 1, corners.shape)

    def mapping(x):
        s = x / h
        i = np.minimum(np.floor(s).astype(int), np.asarray(counts) - 1)
        t = s - i
        out = np.zeros_like(x)
        for da in (0, 1):
            for db in (0, 1):
                for dc in (0, 1):
                    wt = (
                        (t[:, 0] if da else 1 - t[:, 0])
                        * (t[:, 1] if db else 1 - t[:, 1])
                        * (t[:, 2] if dc else 1 - t[:, 2])
                    )
                    out += wt[:, None] * corners[i[:, 0] + da, i[:, 1] + db, i[:, 2] + dc]
        return out

    return mapping


def _patch_residual(m, g):
    f = sem.make_internal_force(m, g, jnp.float64)
    lam, mu = lame(2e8, 0.3)  # one material: a constant strain is then in equilibrium
    u = A_LIN @ m.nodes.T + np.array([[1e-3], [2e-3], [-1e-3]])
    r = np.asarray(f(u, lam, mu))
    return np.abs(r[:, _interior(m.order, (3, 3, 3))]).max() / np.abs(r).max()


@pytest.mark.parametrize("n", [1, 2, 3, 5])
def test_patch_test_straight_sided_distorted(n):
    """Constant strain on randomly distorted trilinear elements: zero force at interior nodes.

    Exact for N >= 2 (measured 1.5e-14, 3.3e-14, 6.7e-14 relative to the boundary forces at
    N = 2, 3, 5): the cofactors of a trilinear map are quadratic along each axis, so their GLL
    interpolant is exact and the discrete metric identity holds. N = 1 (hex8 with corner
    quadrature) fails it (measured 3.3e-2): the quadratic cofactors are then interpolated at two
    points. The Gauss-integrated hex8 of operator.py passes it."""
    with jax.enable_x64(True):
        m = sem.box_mesh(L3, (3, 3, 3), n, _trilinear_mapping((3, 3, 3), L3, 0.3))
        res = _patch_residual(m, sem.geometry(m))
        assert res > 1e-2 if n == 1 else res < 3e-13


def test_patch_test_curved_converges_spectrally():
    """On curved (sine-mapped) elements the isoparametric SEM misses the patch test by the
    discrete metric-identity defect (Kopriva 2006), which decays spectrally. Measured
    (relative to the boundary forces, 3x3x3 elements): N=2 3.4e-3, 3 9.0e-4, 4 8.2e-5,
    6 6.5e-7, 8 2.7e-9."""
    with jax.enable_x64(True):
        res = {}
        for n in (2, 4, 6):
            m = sem.box_mesh(L3, (3, 3, 3), n, sem.sine_mapping(L3, 0.08))
            res[n] = _patch_residual(m, sem.geometry(m))
        assert res[2] < 1e-2 and res[4] < 2e-4 and res[6] < 2e-6
        assert res[6] < 1e-3 * res[2]


def _assembled(m, g, lam, mu):
    """Sparse K (3 n_nodes)^2 [N/m] from the element matrices, dof = 3 * node + component."""
    ke = sem.element_matrices(g, np.broadcast_to(lam, m.n_elements),
                              np.broadcast_to(mu, m.n_elements))
    dof = 3 * m.ids.reshape(m.n_elements, 1, -1) + np.arange(3)[None, :, None]  # (e, i, abc)
    dof = dof.reshape(m.n_elements, -1)
    rows = np.broadcast_to(dof[:, :, None], ke.shape).ravel()
    cols = np.broadcast_to(dof[:, None, :], ke.shape).ravel()
    n = 3 * m.n_nodes
    return scipy.sparse.coo_matrix((ke.ravel(), (rows, cols)), shape=(n, n)).tocsr()


def _hex8_lobatto(xc, lam, mu):
    """Direct numpy hex8 stiffness with 2x2x2 Gauss-Lobatto (corner) quadrature, local node
    order a + 2 b + 4 c for corner (a, b, c), dof 3 * node + component."""
    ke = np.zeros((24, 24))
    corners = [(a, b, c) for c in (0, 1) for b in (0, 1) for a in (0, 1)]
    s = np.array([[-1.0, -1.0, -1.0]]) + 2 * np.array(corners, float)
    dmat_voigt = lam * np.outer([1, 1, 1, 0, 0, 0], [1, 1, 1, 0, 0, 0]) + mu * np.diag(
        [2, 2, 2, 1, 1, 1]
    )
    for q in s:  # quadrature points = corners, weights 1
        dn = np.stack([s[:, k] / 8 * np.prod(1 + np.delete(s, k, 1) * np.delete(q, k), 1)
                       for k in range(3)])  # (3 ref, 8)
        jac = dn @ xc  # (k, i) = d x_i / d xi_k
        grad = np.linalg.solve(jac, dn)  # (3 phys, 8)
        b = np.zeros((6, 24))
        for a in range(8):
            gx, gy, gz = grad[:, a]
            b[:, 3 * a:3 * a + 3] = [[gx, 0, 0], [0, gy, 0], [0, 0, gz],
                                      [0, gz, gy], [gz, 0, gx], [gy, gx, 0]]
        ke += b.T @ dmat_voigt @ b * np.linalg.det(jac)
    return ke


def test_order_one_is_hex8_with_lobatto_quadrature_and_exact_linear_energy():
    with jax.enable_x64(True):
        lam, mu = lame(2e8, 0.3)
        m = sem.box_mesh((1.0, 1.0, 1.0), (1, 1, 1), 1)
        xc = m.nodes + np.random.default_rng(3).uniform(-0.15, 0.15, (8, 3))  # distorted hex
        m = sem.SemMesh(order=1, x_e=xc[m.ids], ids=m.ids, nodes=xc)
        g = sem.geometry(m)
        k = _assembled(m, g, lam, mu)
        u = np.random.default_rng(5).normal(size=(3, 8))  # the element matrices are K u's
        ku = np.asarray(sem.make_internal_force(m, g, jnp.float64)(u, lam, mu))
        np.testing.assert_allclose(k @ u.T.ravel(), ku.T.ravel(), rtol=1e-12)
        k = k.toarray()
        # the box lattice numbers corner (a, b, c) as 4 a + 2 b + c; the reference as a + 2b + 4c
        perm = np.array([4 * a + 2 * b + c for c in (0, 1) for b in (0, 1) for a in (0, 1)])
        dof = (3 * perm[:, None] + np.arange(3)).ravel()
        ref = _hex8_lobatto(xc[perm], lam, mu)
        np.testing.assert_allclose(k[np.ix_(dof, dof)], ref, rtol=0, atol=1e-12 * np.abs(ref).max())
        # energy of a constant strain: u^T K u / 2 = V (lam tr(e)^2 / 2 + mu e:e), any order
        eps = 0.5 * (A_LIN + A_LIN.T)
        w_exact = np.prod(L3) * (0.5 * lam * np.trace(eps) ** 2 + mu * np.sum(eps * eps))
        for n in (1, 3):
            mb, gb = _mesh(n)
            fb = sem.make_internal_force(mb, gb, jnp.float64)
            u = A_LIN @ mb.nodes.T
            w = 0.5 * float(jnp.vdot(u, fb(u, lam, mu)))
            np.testing.assert_allclose(w, w_exact, rtol=1e-13)


def test_float32_jit_vmap_and_gradient():
    m, g = _mesh(3, amp=0.05)
    lam, mu = _materials(m.n_elements)
    rng = np.random.default_rng(4)
    u, v = rng.normal(size=(2, 3, m.n_nodes)) * 1e-3
    with jax.enable_x64(True):
        f64 = sem.make_internal_force(m, g, jnp.float64)
        ref = np.asarray(f64(u, lam, mu))

        def s(lam_e, mu_e):  # a scalar of K u: the work of K u on v [J]
            return jnp.vdot(v, f64(u, lam_e, mu_e))

        g_lam, g_mu = jax.grad(s, argnums=(0, 1))(jnp.asarray(lam), jnp.asarray(mu))
        for e in (0, 5):
            h = 1e-3 * mu[e]
            d = np.zeros(m.n_elements)
            d[e] = h
            fd_mu = (s(lam, mu + d) - s(lam, mu - d)) / (2 * h)
            fd_lam = (s(lam + d, mu) - s(lam - d, mu)) / (2 * h)
            np.testing.assert_allclose(g_mu[e], fd_mu, rtol=1e-9)
            np.testing.assert_allclose(g_lam[e], fd_lam, rtol=1e-9)
    f32 = jax.jit(sem.make_internal_force(m, g, jnp.float32))
    u32, lam32, mu32 = (jnp.asarray(a, jnp.float32) for a in (u, lam, mu))
    out = f32(u32, lam32, mu32)
    assert out.dtype == jnp.float32
    np.testing.assert_allclose(np.asarray(out), ref, rtol=0, atol=1e-5 * np.abs(ref).max())
    batched = jax.vmap(f32, in_axes=(0, None, None))(jnp.stack([u, v]).astype(jnp.float32),
                                                     lam.astype(np.float32), mu.astype(np.float32))
    np.testing.assert_allclose(np.asarray(batched[0]), np.asarray(out), rtol=0,
                               atol=1e-6 * np.abs(ref).max())


# ---------------------------------------------------------------------------------------------
# accuracy: eigenfrequencies of a unit cube with roller (sliding) boundaries on all six faces

RHO, CS = 2000.0, 200.0
MU_C = RHO * CS**2
LAM_C = 2.0 * MU_C  # nu = 1/3: cp = 2 cs
N_MODES = 12


def _roller_exact():
    """The modes are u = (a sin(p x) cos(q y) cos(r z), b cos sin cos, c cos cos sin), k =
    pi (l, m, n) / L: one P mode (omega = cp |k|) per k != 0 and (nonzero indices - 1) S modes
    (omega = cs |k|). Returns the lowest N_MODES omega [rad/s] (L = 1 m)."""
    cp = np.sqrt((LAM_C + 2 * MU_C) / RHO)
    w2 = []
    for k in np.ndindex(5, 5, 5):
        nz = np.count_nonzero(k)
        if nz:
            k2 = np.pi**2 * np.sum(np.square(k))
            w2 += [cp**2 * k2] + [CS**2 * k2] * (nz - 1)
    return np.sqrt(np.sort(w2)[:N_MODES])


def _roller_omegas(k, mass, xyz):
    """Lowest omega of K phi = omega^2 M phi with the normal component held on every face
    (shift-invert Lanczos about 0: K is positive definite once the faces slide)."""
    on_face = np.isclose(xyz, xyz.min(0)) | np.isclose(xyz, xyz.max(0))  # (n, 3): normal i
    free = np.flatnonzero(~on_face.ravel())
    k = scipy.sparse.csr_matrix(k)[free][:, free].tocsc()
    m = scipy.sparse.diags(np.repeat(mass, 3)[free]).tocsc()
    # a fixed start vector (ARPACK's own random start depends on earlier calls in the process)
    # and three modes more than compared, so that no degenerate group is cut at the last one
    v0 = np.random.default_rng(0).standard_normal(free.size)
    w2 = scipy.sparse.linalg.eigsh(k, k=N_MODES + 3, M=m, sigma=0.0, v0=v0,
                                   return_eigenvectors=False)
    return np.sqrt(np.sort(w2))[:N_MODES]


@cache
def _sem_errors(n, ne):
    with jax.enable_x64(True):
        m, g = _mesh(n, (ne, ne, ne), lengths=(1.0, 1.0, 1.0))
        k = _assembled(m, g, LAM_C, MU_C)
        mass = np.asarray(sem.lumped_mass(m, g, RHO))
    return np.abs(_roller_omegas(k, mass, m.nodes) / _roller_exact() - 1)


def test_eigenfrequencies_converge_spectrally_in_order():
    """Relative frequency errors, 2x2x2 elements (lowest mode S(1,1,0) / worst of 12):
    N=2 1.0e-2 / 4.6e-2, N=3 2.0e-4 / 3.0e-3, N=4 2.0e-6 / 1.3e-4 (N=5: 1.3e-8 / 3.4e-6).
    At the same 1701 free dofs as N=4: N=2 on 4^3 elements 7.9e-4 / 3.2e-3, N=1 (corner
    quadrature) on 8^3 2.2e-2 / 2.2e-2."""
    e2, e3, e4 = (_sem_errors(n, 2) for n in (2, 3, 4))
    assert e4[0] < 5e-6 and e4.max() < 3e-4
    assert e2[0] > 20 * e3[0] > 400 * e4[0]  # lowest mode: x50 per order measured
    assert e2.max() > 10 * e3.max() > 100 * e4.max()
    assert _sem_errors(1, 8).max() > 1e-2


def test_hex8_at_equal_dofs_is_two_orders_worse():
    """The Gauss-integrated hex8 of operator.py with its lumped mass on 8^3 cubes (1701 free
    dofs, as N = 4 on 2^3): lowest mode 9.6e-3, worst of 12 2.7e-2 (N = 4: 2.0e-6, 1.3e-4)."""
    with jax.enable_x64(True):
        hm = hex8_box_mesh(1.0, 1.0, 1.0, 0.125, y_min=0.0)
        nq = hm.n_section_quads
        ke = op.section_stiffness(hm, jnp.full(nq, LAM_C), jnp.full(nq, MU_C), "full")
        mass = np.asarray(op.lumped_mass(hm, jnp.full(nq, RHO))).T.ravel()  # x-slab major
        err = np.abs(_roller_omegas(dense_k(hm, ke), mass, hm.nodes()) / _roller_exact() - 1)
    assert err[0] > 5e-3 and err.max() > 1e-2
    assert err.max() > 50 * _sem_errors(4, 2).max()
