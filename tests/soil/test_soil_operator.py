"""Tests of the matrix-free hex8 operator: element matrices, K u, lumped mass, stable dt."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tests.soil.meshes import apply_dense, dense_k, distorted_mesh, lame, material_lame
from vtts_jax.soil.fem import hex8
from vtts_jax.soil.fem import operator as op
from vtts_jax.soil.mesh.types import ExtrudedMesh, box_mesh, structured_section

FORMS = ("full", "incompatible")


# ---------------------------------------------------------------------------------------------
# element matrices


@pytest.mark.parametrize("form", FORMS)
@pytest.mark.parametrize("distorted", [False, True])
def test_element_symmetric_psd_six_rigid_modes(form, distorted):
    with jax.enable_x64(True):
        if distorted:
            nodes = np.array([[0.0, -1.0], [1.3, -1.2], [1.1, 0.1], [-0.2, 0.0]])
        else:
            nodes = np.array([[0.0, -1.0], [1.0, -1.0], [1.0, 0.0], [0.0, 0.0]])
        mesh = ExtrudedMesh(nodes, np.array([[0, 1, 2, 3]]), np.array([0]), np.array([0.0, 0.7]),
                            ("s",))
        lam, mu = lame(2e8, 0.3)
        ke = np.asarray(op.section_stiffness(mesh, jnp.array([lam]), jnp.array([mu]), form))[0]
        assert ke.dtype == np.float64
        np.testing.assert_allclose(ke, ke.T, rtol=0, atol=1e-12 * np.abs(ke).max())
        w = np.linalg.eigvalsh(ke)
        assert np.sum(np.abs(w) < 1e-9 * w[-1]) == 6
        assert w[6] > 1e-3 * w[-1]
        # the six rigid-body modes: 3 translations, 3 rotations about the element centroid
        xyz = mesh.nodes()
        for r in np.eye(3):
            t = np.tile(r, 8)
            assert np.linalg.norm(ke @ t) < 1e-9 * np.abs(ke).max()
            rot = np.cross(r[None, :], xyz - xyz.mean(0)).ravel()
            assert np.linalg.norm(ke @ rot) < 1e-9 * np.abs(ke).max()


def test_incompatible_exact_in_pure_bending():
    """A rectangular incompatible element represents pure bending exactly; the full one does not.

    Pure bending of a block in (y, z), moment about x: u_y = k*y*z, u_z = -k*y^2/2 - nu_eff...
    Here with nu = 0: u_y = -k*y*z, u_z = k*y^2/2, stress s_yy = -E*k*z only. Energy per volume
    = E k^2 z^2 / 2; over the element: E k^2 W * (integral z^2 dz) * dx / 2.
    """
    with jax.enable_x64(True):
        a, b, dx = 2.0, 0.5, 1.0
        nodes = np.array([[0.0, -b], [a, -b], [a, b], [0.0, b]])
        mesh = ExtrudedMesh(nodes, np.array([[0, 1, 2, 3]]), np.array([0]), np.array([0.0, dx]),
                            ("s",))
        e, kappa = 1e9, 1e-3
        lam, mu = lame(e, 0.0)
        xyz = mesh.nodes()
        y, z = xyz[:, 1], xyz[:, 2]
        u = np.stack([0 * y, -kappa * y * z, kappa * y**2 / 2], axis=1).ravel()
        exact = e * kappa**2 * a * (2 * b) ** 3 / 12 * dx / 2
        energies = {}
        for form in FORMS:
            ke = np.asarray(op.section_stiffness(mesh, jnp.array([lam]), jnp.array([mu]), form))[0]
            energies[form] = 0.5 * u @ ke @ u
        np.testing.assert_allclose(energies["incompatible"], exact, rtol=1e-10)
        assert energies["full"] > 1.5 * exact


# ---------------------------------------------------------------------------------------------
# K u


@pytest.mark.parametrize("layout", op.LAYOUTS)
@pytest.mark.parametrize("form", FORMS)
def test_matrix_free_equals_dense_float64(form, layout):
    with jax.enable_x64(True):
        mesh = distorted_mesh()
        lam_q, mu_q = material_lame(mesh)
        ke = op.section_stiffness(mesh, jnp.asarray(lam_q), jnp.asarray(mu_q), form)
        f = jax.jit(op.make_internal_force(mesh, dtype=jnp.float64, layout=layout))
        u = jax.random.normal(jax.random.PRNGKey(1), mesh.field_shape, jnp.float64)
        got = np.asarray(f(u, ke))
        want = apply_dense(mesh, dense_k(mesh, ke), np.asarray(u))
        assert got.shape == mesh.field_shape and got.dtype == np.float64
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-11 * np.abs(want).max())


@pytest.mark.parametrize("layout", op.LAYOUTS)
def test_matrix_free_float32_box(layout):
    mesh = box_mesh(4.0, 3.0, 2.0, 1.0)
    lam, mu = lame(1e8, 0.3)
    nq = mesh.n_section_quads
    ke = op.section_stiffness(mesh, jnp.full(nq, lam), jnp.full(nq, mu))
    assert ke.dtype == jnp.float32
    f = jax.jit(op.make_internal_force(mesh, layout=layout))
    u = jax.random.normal(jax.random.PRNGKey(2), mesh.field_shape, jnp.float32)
    got = np.asarray(f(u, ke))
    assert got.dtype == np.float32
    want = apply_dense(mesh, dense_k(mesh, ke), np.asarray(u, np.float64))
    np.testing.assert_allclose(got, want, rtol=0, atol=2e-5 * np.abs(want).max())


# ---------------------------------------------------------------------------------------------
# patch test


@pytest.mark.parametrize("form", FORMS)
def test_patch_linear_field(form):
    """A linear displacement field: zero force at interior nodes, exact constant strain/stress."""
    with jax.enable_x64(True):
        mesh = distorted_mesh(ny=4, nz=4, nx=4, seed=3, amp=0.3, n_mat=1)
        lam, mu = lame(5e8, 0.35)
        nq = mesh.n_section_quads
        lam_q, mu_q = np.full(nq, lam), np.full(nq, mu)
        ke = op.section_stiffness(mesh, jnp.asarray(lam_q), jnp.asarray(mu_q), form)
        grad_u = np.array([[1.0, 0.3, -0.2], [0.5, -0.7, 0.4], [0.1, 0.25, 0.6]]) * 1e-3
        xyz = mesh.nodes()
        u_flat = xyz @ grad_u.T + np.array([1e-3, -2e-3, 5e-4])
        u = mesh.flat_to_field(u_flat)
        fint = np.asarray(op.make_internal_force(mesh, dtype=jnp.float64)(jnp.asarray(u), ke))
        y, z = mesh.section_nodes[:, 0], mesh.section_nodes[:, 1]
        inner_sec = (np.abs(y) < 1.5 - 1e-9) & (z > -3 + 1e-9) & (z < -1e-9)
        scale = np.abs(fint).max()
        assert scale > 0
        interior = fint[:, inner_sec, 1:-1]
        assert np.abs(interior).max() < 1e-10 * scale
        # the boundary forces are those of the exact constant stress: total force is zero and
        # they balance the stress integral int B^T sigma dV element by element
        eps = 0.5 * (grad_u + grad_u.T)
        sig = lam * np.trace(eps) * np.eye(3) + 2 * mu * eps
        sig_v = np.array([sig[0, 0], sig[1, 1], sig[2, 2], sig[1, 2], sig[0, 2], sig[0, 1]])
        b, ba, wdet = hex8.gauss_b_matrices(hex8.quad_coordinates(mesh), mesh.dx)
        hexes = mesh.hexahedra()
        ue = u_flat[hexes].reshape(-1, nq, 24)  # (nx, nq, 24)
        strain = np.einsum("qgij,sqj->sqgi", b, ue)
        eps_v = np.array([eps[0, 0], eps[1, 1], eps[2, 2], 2 * eps[1, 2], 2 * eps[0, 2],
                          2 * eps[0, 1]])
        np.testing.assert_allclose(strain, np.broadcast_to(eps_v, strain.shape), atol=1e-15)
        if form == "incompatible":
            # internal modes stay unexcited: int B_inc^T sigma dV = 0 (Taylor's correction)
            work = np.einsum("qgij,i,qg->qj", ba, sig_v, wdet)
            assert np.abs(work).max() < 1e-12 * np.abs(sig_v).max() * wdet.sum(1).max()
        f_exact = np.zeros_like(u_flat)
        fe = np.einsum("qgij,i,qg->qj", b, sig_v, wdet)  # (nq, 24) per slab
        for s in range(mesh.n_x_elements):
            np.add.at(f_exact, hexes[s * nq : (s + 1) * nq], fe.reshape(nq, 8, 3))
        np.testing.assert_allclose(fint, mesh.flat_to_field(f_exact), atol=1e-10 * scale)


# ---------------------------------------------------------------------------------------------
# bending


def cantilever_tip(form, n_len, n_depth, length=10.0, depth=1.0, width=1.0, e=1e9):
    """Tip deflection of a clamped-free beam along y in the (y, z) section, one element in x.

    nu = 0 (no Poisson coupling, so Euler-Bernoulli with E is the reference); tip load P = 1 kN
    down, shared by the tip nodes in proportion to the consistent shear traction (parabolic).
    Returns (tip deflection [m] at the neutral axis, Euler-Bernoulli P L^3 / (3 E I) [m]).
    """
    nodes, quads, mat = structured_section(
        np.linspace(0.0, length, n_len + 1), np.linspace(-depth / 2, depth / 2, n_depth + 1)
    )
    mesh = ExtrudedMesh(nodes, quads, mat, np.array([0.0, width]), ("beam",))
    lam, mu = lame(e, 0.0)
    nq = mesh.n_section_quads
    ke = op.section_stiffness(mesh, jnp.full(nq, lam), jnp.full(nq, mu), form)
    k = dense_k(mesh, ke)
    xyz = mesh.nodes()
    p = 1e3
    f = np.zeros((mesh.n_nodes, 3))
    tip = np.flatnonzero(np.isclose(xyz[:, 1], length))
    # parabolic shear stress tau(z) = 1.5 P/A (1 - 4 z^2/h^2), lumped to nodes by the trapezoid
    # rule on the nodal values (exact enough with a few nodes; total is rescaled to P)
    zt = xyz[tip, 2]
    wgt = 1.0 - 4.0 * zt**2 / depth**2 + 1e-3
    f[tip, 2] = -p * wgt / wgt.sum()
    fixed = np.flatnonzero(np.isclose(xyz[:, 1], 0.0))
    fixed_dofs = (3 * fixed[:, None] + np.arange(3)).ravel()
    free = np.setdiff1d(np.arange(3 * mesh.n_nodes), fixed_dofs)
    uf = np.linalg.solve(k[np.ix_(free, free)], f.ravel()[free])
    u = np.zeros(3 * mesh.n_nodes)
    u[free] = uf
    u = u.reshape(-1, 3)
    mid = tip[np.argmin(np.abs(zt))]
    inertia = width * depth**3 / 12
    return -u[mid, 2], p * length**3 / (3 * e * inertia)


@pytest.mark.parametrize(
    ("n_len", "n_depth", "depth", "full_max"),
    [(10, 1, 1.0, 0.7), (20, 2, 1.0, 0.95), (10, 1, 0.3, 0.2)],
)
def test_cantilever_incompatible_vs_full(n_len, n_depth, depth, full_max):
    """L = 10 m; depth 0.3 m with 1 m long elements is the lining-like aspect ratio 3.3."""
    with jax.enable_x64(True):
        d_inc, d_eb = cantilever_tip("incompatible", n_len, n_depth, depth=depth)
        d_full, _ = cantilever_tip("full", n_len, n_depth, depth=depth)
    # Timoshenko shear adds h^2 / (2 k L^2) = 0.6% (h = 1) or 0.05% (h = 0.3) for nu = 0
    assert abs(d_inc / d_eb - 1) < 0.02
    assert d_full / d_eb < full_max  # the fully integrated element locks


# ---------------------------------------------------------------------------------------------
# mass and time step


def test_lumped_mass_total():
    with jax.enable_x64(True):
        mesh = distorted_mesh(seed=5)
        rho = np.array([1800.0, 2500.0])[mesh.section_material]
        m = np.asarray(op.lumped_mass(mesh, jnp.asarray(rho)))
        assert m.shape == (mesh.n_section_nodes, mesh.n_x_nodes)
        assert np.all(m > 0)
        total = np.sum(hex8.quad_areas(mesh) * rho) * (mesh.x_nodes[-1] - mesh.x_nodes[0])
        np.testing.assert_allclose(m.sum(), total, rtol=1e-12)
        # parallelepiped: volume * rho / 8 per element node
        box = box_mesh(2.0, 2.0, 2.0, 1.0)
        mb = np.asarray(op.lumped_mass(box, jnp.full(box.n_section_quads, 1000.0)))
        assert np.isclose(mb[0, 0], 1000.0 / 8)  # a corner node touches one element


def dense_omega_max(mesh, ke, mass):
    k = dense_k(mesh, ke)
    mflat = np.repeat(mesh.field_to_flat(np.broadcast_to(np.asarray(mass)[None], mesh.field_shape))
                      [:, 0], 3)
    s = 1 / np.sqrt(mflat)
    return np.sqrt(np.linalg.eigvalsh(k * s[:, None] * s[None, :])[-1])


@pytest.mark.parametrize("form", FORMS)
def test_stable_dt_bound(form):
    with jax.enable_x64(True):
        mesh = distorted_mesh(seed=7)
        lam_q, mu_q = material_lame(mesh)
        rho_q = np.array([1900.0, 2500.0])[mesh.section_material]
        ke = op.section_stiffness(mesh, jnp.asarray(lam_q), jnp.asarray(mu_q), form)
        mass = op.lumped_mass(mesh, jnp.asarray(rho_q))
        w_true = dense_omega_max(mesh, ke, mass)
        w_pow = op.power_iteration_omega_max(mesh, ke, mass, n_iter=2000)
        dt_rho = op.stable_time_step(mesh, ke, mass, rho_q=rho_q)
        dt_vol = op.stable_time_step(mesh, ke, mass)
        assert w_pow <= w_true * (1 + 1e-9)
        assert w_pow > 0.99 * w_true
        assert dt_rho <= 2 / w_true and dt_vol <= 2 / w_true
        assert dt_rho > 0.5 * 2 / w_true  # the bound is not uselessly loose


def _central_difference_growth(mesh, ke, mass, dt, n_steps=1000):
    f = op.make_internal_force(mesh, dtype=jnp.float64)
    minv = 1.0 / jnp.broadcast_to(jnp.asarray(mass)[None], mesh.field_shape)

    @jax.jit
    def run(u0):
        def step(c, _):
            u, up = c
            un = 2 * u - up - dt**2 * minv * f(u, ke)
            return (un, u), jnp.max(jnp.abs(un))

        return jax.lax.scan(step, (u0, u0), None, length=n_steps)[1]

    amp = np.asarray(run(jax.random.normal(jax.random.PRNGKey(3), mesh.field_shape, jnp.float64)))
    if not np.all(np.isfinite(amp)):
        return np.inf
    return amp[-200:].max() / amp[:200].max()


def test_central_differences_stable_below_bound_unstable_above_limit():
    with jax.enable_x64(True):
        mesh = distorted_mesh(seed=11)
        lam_q, mu_q = material_lame(mesh)
        rho_q = np.array([1900.0, 2500.0])[mesh.section_material]
        ke = op.section_stiffness(mesh, jnp.asarray(lam_q), jnp.asarray(mu_q))
        mass = op.lumped_mass(mesh, jnp.asarray(rho_q))
        dt = op.stable_time_step(mesh, ke, mass, rho_q=rho_q)
        assert _central_difference_growth(mesh, ke, mass, 0.99 * dt) < 3.0
        dt_true = 2 / dense_omega_max(mesh, ke, mass)
        assert _central_difference_growth(mesh, ke, mass, 1.05 * dt_true) > 1e6


# ---------------------------------------------------------------------------------------------
# gradients


@pytest.mark.parametrize("form", FORMS)
def test_grad_wrt_lame_matches_central_difference(form):
    with jax.enable_x64(True):
        mesh = distorted_mesh(seed=13)
        f = op.make_internal_force(mesh, dtype=jnp.float64)
        u = jax.random.normal(jax.random.PRNGKey(4), mesh.field_shape, jnp.float64)
        w = jax.random.normal(jax.random.PRNGKey(5), mesh.field_shape, jnp.float64)
        mat = jnp.asarray(mesh.section_material)

        def loss(params):
            lam, mu = params[:2], params[2:]
            ke = op.section_stiffness(mesh, lam[mat], mu[mat], form)
            r = f(u, ke)
            return jnp.sum(w * r) + 1e-9 * jnp.sum(r**2)

        p0 = jnp.array([1.5e8, 2.0e9, 0.8e8, 1.1e9])
        g = np.asarray(jax.jit(jax.grad(loss))(p0))
        loss = jax.jit(loss)
        for i in range(4):
            h = 1e-4 * float(p0[i])
            e = jnp.zeros(4).at[i].set(h)
            fd = (float(loss(p0 + e)) - float(loss(p0 - e))) / (2 * h)
            np.testing.assert_allclose(g[i], fd, rtol=1e-6)
