"""Tests of the order-N spectral element on the extruded layout (sem_extruded.py).

The reference is the generic order-N hex operator of sem.py (itself checked against closed
forms in test_soil_sem.py) on the same mesh; the measured values are in the comments and in
docs/soil_sem.md, "The extruded layout".
"""

from __future__ import annotations

from functools import cache

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tests.soil.meshes import lame
from vtts_jax.soil.fem import gll, sem
from vtts_jax.soil.fem import sem_extruded as se
from vtts_jax.soil.mesh.types import ExtrudedMesh, box_mesh

A_LIN = np.array([[1.0, 2.0, 3.0], [0.5, -1.0, 2.0], [0.3, 0.2, -0.7]]) * 1e-3  # du_i/dx_j
W, D, H = 2.0, 1.5, 0.5  # section width, depth, bilinear element size [m]


def _box() -> ExtrudedMesh:
    return box_mesh(1.0, W, D, H)  # 2 slabs, 4 x 3 section quads


def _distorted() -> ExtrudedMesh:
    """The box with its interior section nodes moved by a smooth field (up to 0.18 h, so every
    quad stays convex); the boundary stays in place, so the volume is unchanged."""
    m = _box()
    yz = m.section_nodes.copy()
    s = (yz[:, 0] + W / 2) / W, (yz[:, 1] + D) / D
    inner = (s[0] > 1e-9) & (s[0] < 1 - 1e-9) & (s[1] > 1e-9) & (s[1] < 1 - 1e-9)
    bump = inner * np.sin(np.pi * s[0]) * np.sin(np.pi * s[1])  # and exactly 0 on the boundary
    yz[:, 0] += 0.18 * H * bump * np.cos(2.0 * s[1] + 0.4)
    yz[:, 1] += 0.18 * H * bump * np.sin(3.0 * s[0] + 0.2)
    mat = np.arange(m.n_section_quads) % 3
    return ExtrudedMesh(section_nodes=yz, section_quads=m.section_quads, section_material=mat,
                        x_nodes=m.x_nodes, material_names=("a", "b", "c"))


MESHES = {"box": _box, "distorted": _distorted}


@cache
def _built(kind, n):
    mesh = MESHES[kind]()
    s = se.ExtrudedSem.from_extruded(mesh, n)
    return mesh, s, se.geometry(s)


def _materials(nq, seed=0):
    rng = np.random.default_rng(seed)
    return lame(rng.uniform(1e8, 3e9, nq), rng.uniform(0.15, 0.45, nq))


def _coords(s):
    """(3, n2N, nxn) node coordinates (x, y, z) [m] in the field layout."""
    out = np.empty(s.field_shape)
    out[0] = s.x_nodes[None, :]
    out[1:] = s.section_nodes.T[:, :, None]
    return out


# ---------------------------------------------------------------------------------------------
# numbering and geometry


@pytest.mark.parametrize("kind", ["box", "distorted"])
@pytest.mark.parametrize("n", [1, 2, 4])
def test_numbering_shares_edges_and_places_gll_points(kind, n):
    mesh, s, g = _built(kind, n)
    n_edges = len({tuple(sorted((int(q[k]), int(q[(k + 1) % 4]))))
                   for q in mesh.section_quads for k in range(4)})
    nq = mesh.n_section_quads
    assert s.n_section_nodes == mesh.n_section_nodes + (n - 1) * n_edges + (n - 1) ** 2 * nq
    assert s.n_x_nodes == n * mesh.n_x_elements + 1 and s.n_slabs == mesh.n_x_elements
    np.testing.assert_array_equal(s.section_nodes[: mesh.n_section_nodes], mesh.section_nodes)
    # every node used, none twice at one place
    assert np.array_equal(np.unique(s.section_elements), np.arange(s.n_section_nodes))
    key = np.round(s.section_nodes / H * 1e9).astype(np.int64)
    assert np.unique(key, axis=0).shape[0] == s.n_section_nodes
    # each element's nodes are its quad's bilinear image of the GLL lattice, independently
    xi, _ = gll.nodes_weights(n)
    s_, t_ = xi[:, None], xi[None, :]
    sh = np.stack([(1 - s_) * (1 - t_), (1 + s_) * (1 - t_), (1 + s_) * (1 + t_),
                   (1 - s_) * (1 + t_)]) / 4
    ref = np.einsum("kab,qki->qabi", sh, mesh.section_nodes[mesh.section_quads])
    np.testing.assert_allclose(s.section_nodes[s.section_elements], ref, rtol=0, atol=1e-14)
    xs = mesh.x_nodes[0] + mesh.dx * (np.arange(s.n_slabs)[:, None] + (1 + xi[None, :]) / 2)
    np.testing.assert_allclose(s.x_nodes[s.order * np.arange(s.n_slabs)[:, None]
                                         + np.arange(n + 1)], xs, rtol=0, atol=1e-14)
    # geometry: stored per section element; the weights sum to the element volumes
    assert g.ginv.shape == (2, 2, nq, n + 1, n + 1) and g.wdet.shape == (nq, n + 1, n + 1, n + 1)
    np.testing.assert_allclose(np.einsum("qabik,kjqab->qabij", g.jac, g.ginv),
                               np.broadcast_to(np.eye(2), g.jac.shape), atol=1e-13)
    np.testing.assert_allclose(g.wdet.sum() * s.n_slabs, W * D * 1.0, rtol=1e-13)
    surf = s.surface_nodes()
    assert surf.size == (mesh.n_section_quads // round(D / H)) * n + 1
    assert np.all(s.section_nodes[surf, 1] == 0.0) and np.all(np.diff(s.section_nodes[surf, 0]) > 0)


def test_tangled_section_refused():
    m = _box()
    quads = m.section_quads[:, ::-1].copy()  # clockwise
    bad = ExtrudedMesh(section_nodes=m.section_nodes, section_quads=quads,
                       section_material=m.section_material, x_nodes=m.x_nodes,
                       material_names=m.material_names)
    with pytest.raises(ValueError):
        se.geometry(se.ExtrudedSem.from_extruded(bad, 2))
    with pytest.raises(ValueError):
        se.make_internal_force(se.ExtrudedSem.from_extruded(m, 2), contraction="dense")


# ---------------------------------------------------------------------------------------------
# the operator equals the generic order-N hex operator on the same mesh


@pytest.mark.parametrize("kind", ["box", "distorted"])
@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_equals_generic_sem_operator_and_mass(kind, n):
    """Measured max |difference| / max |K u|: 3e-16 .. 1.1e-15 (round-off) on both sections,
    N = 1..4; the masses agree to 1e-15 and sum to rho V to 2e-16. N = 1 is the generic
    order-1 element, i.e. the hex8 with corner (Lobatto) quadrature of test_soil_sem.py."""
    with jax.enable_x64(True):
        mesh, s, g = _built(kind, n)
        m = se.to_sem_mesh(s)
        gm = sem.geometry(m)
        lam, mu = _materials(s.n_section_elements)
        rho = np.random.default_rng(1).uniform(1500, 2500, s.n_section_elements)
        u = np.random.default_rng(2).normal(size=s.field_shape)
        f = se.make_internal_force(s, jnp.float64, g)(u, lam, mu)
        assert f.shape == s.field_shape and f.dtype == jnp.float64
        f_einsum = se.make_internal_force(s, jnp.float64, g, contraction="einsum")(u, lam, mu)
        np.testing.assert_allclose(np.asarray(f_einsum), np.asarray(f), rtol=0,
                                   atol=1e-13 * np.abs(np.asarray(f)).max())
        ref = sem.make_internal_force(m, gm, jnp.float64)(
            u.reshape(3, -1), np.repeat(lam, s.n_slabs), np.repeat(mu, s.n_slabs))
        ref = np.asarray(ref)
        np.testing.assert_allclose(np.asarray(f).reshape(3, -1), ref, rtol=0,
                                   atol=1e-12 * np.abs(ref).max())
        mass = np.asarray(se.lumped_mass(s, rho, g))
        mref = np.asarray(sem.lumped_mass(m, gm, np.repeat(rho, s.n_slabs)))
        assert mass.shape == s.field_shape[1:]
        np.testing.assert_allclose(mass.ravel(), mref, rtol=1e-12)
        vol_q = g.wdet.sum(axis=(1, 2, 3)) * s.n_slabs  # exact for bilinear quads
        np.testing.assert_allclose(mass.sum(), rho @ vol_q, rtol=1e-13)
        m1 = float(se.lumped_mass(s, 2000.0, g).sum())
        np.testing.assert_allclose(m1, 2000.0 * W * D * 1.0, rtol=1e-13)


def test_box_equals_independent_lattice_numbering():
    """On the box, sem.box_mesh's own lattice (numbered without sem_extruded) gives the same
    K u once the nodes are matched by position: this checks the numbering, not only the
    operator (measured 4e-16 relative at N = 3)."""
    with jax.enable_x64(True):
        mesh, s, g = _built("box", 3)
        lat = sem.box_mesh((1.0, W, D), (2, 4, 3), 3)
        lat_nodes = lat.nodes - np.array([0.0, W / 2, D])  # box_mesh's origin is (0, -W/2, -D)
        ours = _coords(s).reshape(3, -1).T
        key = {tuple(np.round(p * 1e8).astype(np.int64)): i for i, p in enumerate(lat_nodes)}
        perm = np.array([key[tuple(np.round(p * 1e8).astype(np.int64))] for p in ours])
        lam, mu = lame(2e8, 0.3)
        u = np.random.default_rng(3).normal(size=s.field_shape)
        f = np.asarray(se.make_internal_force(s, jnp.float64, g)(u, lam, mu)).reshape(3, -1)
        ul = np.zeros((3, lat.n_nodes))
        ul[:, perm] = u.reshape(3, -1)
        fl = np.asarray(sem.make_internal_force(lat, sem.geometry(lat), jnp.float64)(ul, lam, mu))
        np.testing.assert_allclose(f, fl[:, perm], rtol=0, atol=1e-12 * np.abs(fl).max())


# ---------------------------------------------------------------------------------------------
# properties of K


@pytest.mark.parametrize("n", [1, 3])
def test_rigid_modes_and_symmetry(n):
    """|K u| of the 6 rigid modes below 1e-13 of a strained state's forces (measured 2e-16 at
    N = 1, 1.6e-15 at N = 3) on the distorted section with 3 materials; u^T K v = v^T K u to
    1e-13; u^T K u > 0."""
    with jax.enable_x64(True):
        _, s, g = _built("distorted", n)
        lam, mu = _materials(s.n_section_elements)
        f = jax.jit(se.make_internal_force(s, jnp.float64, g))
        x = _coords(s)
        scale = np.abs(np.asarray(f(1e-3 * x, lam, mu))).max()
        for r in np.eye(3):
            trans = np.broadcast_to(r[:, None, None], x.shape)
            rot = np.cross(r, (x - 0.3).reshape(3, -1).T).T.reshape(x.shape)
            for u in (trans, rot):
                assert np.abs(np.asarray(f(1e-3 * u, lam, mu))).max() < 1e-13 * scale
        u, v = np.random.default_rng(4).normal(size=(2, *s.field_shape))
        uv, vu = float(jnp.vdot(u, f(v, lam, mu))), float(jnp.vdot(v, f(u, lam, mu)))
        np.testing.assert_allclose(uv, vu, rtol=1e-13)
        assert float(jnp.vdot(u, f(u, lam, mu))) > 0


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_patch_test_distorted_section(n):
    """A linear field on the distorted section (one material): zero force at interior nodes.

    Measured 2.0e-15, 6.2e-15, 1.7e-14, 2.9e-14 relative to the boundary forces at N = 1..4.
    Unlike a general trilinear hex (which fails at N = 1 with corner quadrature,
    test_soil_sem.py), the extruded element passes at N = 1 too: its cofactors (det J2 and
    dx/2 J2 entries) are of degree <= 1 in each reference variable, so even the 2-point
    interpolant satisfies the discrete metric identity."""
    with jax.enable_x64(True):
        _, s, g = _built("distorted", n)
        lam, mu = lame(2e8, 0.3)
        x = _coords(s)
        u = np.einsum("ij,jab->iab", A_LIN, x) + np.array([1e-3, 2e-3, -1e-3])[:, None, None]
        r = np.asarray(se.make_internal_force(s, jnp.float64, g)(u, lam, mu))
        yz = s.section_nodes
        tol = 1e-9
        sec_in = ((np.abs(yz[:, 0]) < W / 2 - tol) & (yz[:, 1] > -D + tol) & (yz[:, 1] < -tol))
        x_in = np.zeros(s.n_x_nodes, bool)
        x_in[1:-1] = True
        res = np.abs(r[:, sec_in][:, :, x_in]).max() / np.abs(r).max()
        assert res < 1e-13
        # energy of the constant strain: u^T K u / 2 = V (lam tr(e)^2 / 2 + mu e:e)
        eps = 0.5 * (A_LIN + A_LIN.T)
        w_exact = W * D * 1.0 * (0.5 * lam * np.trace(eps) ** 2 + mu * np.sum(eps * eps))
        np.testing.assert_allclose(0.5 * float(np.vdot(u, r)), w_exact, rtol=1e-12)


# ---------------------------------------------------------------------------------------------
# dtypes, vmap, gradient


def test_gradient_float32_and_vmap():
    _, s, g = _built("distorted", 2)
    nq = s.n_section_elements
    lam, mu = _materials(nq, seed=5)
    rng = np.random.default_rng(6)
    u, v = rng.normal(size=(2, *s.field_shape)) * 1e-3
    with jax.enable_x64(True):
        f64 = se.make_internal_force(s, jnp.float64, g)
        ref = np.asarray(f64(u, lam, mu))

        def work(lam_q, mu_q):  # v . K u [J]
            return jnp.vdot(v, f64(u, lam_q, mu_q))

        g_lam, g_mu = jax.jit(jax.grad(work, argnums=(0, 1)))(jnp.asarray(lam), jnp.asarray(mu))
        for q in (0, 7):
            d = np.zeros(nq)
            d[q] = 1e-3 * mu[q]
            fd_mu = (work(lam, mu + d) - work(lam, mu - d)) / (2 * d[q])
            fd_lam = (work(lam + d, mu) - work(lam - d, mu)) / (2 * d[q])
            np.testing.assert_allclose(g_mu[q], fd_mu, rtol=1e-9)
            np.testing.assert_allclose(g_lam[q], fd_lam, rtol=1e-9)
        # the mass's gradient in rho_q is the section element's share of it
        g_rho = jax.grad(lambda r: se.lumped_mass(s, r, g).sum())(jnp.full(nq, 2000.0))
        np.testing.assert_allclose(g_rho, g.wdet.sum(axis=(1, 2, 3)) * s.n_slabs, rtol=1e-13)
    f32 = jax.jit(se.make_internal_force(s, jnp.float32, g))
    l32, m32 = lam.astype(np.float32), mu.astype(np.float32)
    out = f32(u.astype(np.float32), l32, m32)
    assert out.dtype == jnp.float32
    np.testing.assert_allclose(np.asarray(out), ref, rtol=0, atol=1e-5 * np.abs(ref).max())
    both = jax.vmap(f32, in_axes=(0, None, None))(jnp.stack([u, v]).astype(jnp.float32), l32, m32)
    np.testing.assert_allclose(np.asarray(both[0]), np.asarray(out), rtol=0,
                               atol=1e-6 * np.abs(ref).max())
