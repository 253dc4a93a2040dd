"""The grid layout of K u (operator_grid): box cells by 3x3 parity blocks on a tensor grid,
the other quads densely. Checked against the dense assembled matrices and the naive layout."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tests.soil.meshes import (
    apply_dense,
    dense_k,
    distorted_mesh,
    lame_q,
    mixed_mesh,
    small_tunnel_cfg,
)
from vtts_jax.soil.fem import operator as op
from vtts_jax.soil.fem import operator_grid as og

FORMS = ("full", "incompatible")


def test_box_grid_found_and_partitions_the_quads():
    mesh = mixed_mesh()
    grid = og.find_box_grid(mesh)
    assert grid is not None
    nq = mesh.n_section_quads
    assert len(grid.box) + len(grid.general) == nq
    assert len(grid.general) >= 4  # the moved nodes' quads
    assert np.array_equal(np.sort(np.concatenate([grid.box, grid.general])), np.arange(nq))
    # every box quad's canonical corners are at (-,-), (+,-), (+,+), (-,+) of its centre
    quads = np.asarray(mesh.section_quads)[grid.box]
    local = grid.dofperm[:, 0:12:3] // 3  # canonical corner k of the lower face -> local node
    yz = mesh.section_nodes[quads[np.arange(len(quads))[:, None], local]]
    d = yz - yz.mean(axis=1, keepdims=True)
    np.testing.assert_array_equal(np.sign(d), np.broadcast_to(og.CORNER_SIGNS, d.shape))


def test_no_grid_for_a_fully_distorted_section():

    assert og.find_box_grid(distorted_mesh(amp=0.3)) is None


@pytest.mark.parametrize("form", FORMS)
def test_box_element_is_block_diagonal_in_the_parity_basis(form):
    """The premise of the layout: a box element's Ke has no coupling between parity classes."""
    with jax.enable_x64(True):
        mesh = mixed_mesh()
        grid = og.find_box_grid(mesh)
        lam, mu = lame_q(mesh)
        ke = np.asarray(op.section_stiffness(mesh, lam, mu, form))[grid.box]
        kb = np.take_along_axis(ke, grid.dofperm[:, :, None], 1)
        kb = np.take_along_axis(kb, grid.dofperm[:, None, :], 2).reshape(-1, 2, 4, 3, 2, 4, 3)
        t = np.einsum("mk,qfkcgld,nl->qfmcgnd", og.H4, kb, og.H4)
        parity = np.array([[ms ^ og.EYZ[c] for c in range(3)] for ms in range(4)])  # (ms, c)
        same = parity[None, None, :, :, None, None, None] == parity[None, None, None, None, None]
        same = np.broadcast_to(same.reshape(1, 1, 4, 3, 1, 4, 3), t.shape)
        assert np.abs(t[~same]).max() < 1e-12 * np.abs(t).max()


@pytest.mark.parametrize("half", [False, True])
@pytest.mark.parametrize("form", FORMS)
def test_grid_layout_equals_dense_float64(form, half):
    with jax.enable_x64(True):
        mesh = mixed_mesh(seed=1, half=half)
        lam, mu = lame_q(mesh)
        ke = op.section_stiffness(mesh, lam, mu, form)
        f = jax.jit(op.make_internal_force(mesh, jnp.float64, layout="grid"))
        rng = np.random.default_rng(3)
        u = rng.normal(size=mesh.field_shape)
        v = rng.normal(size=mesh.field_shape)
        beta_q = rng.uniform(1e-4, 5e-3, mesh.n_section_quads)
        k = dense_k(mesh, ke)
        want = apply_dense(mesh, k, u)
        got = np.asarray(f(jnp.asarray(u), ke))
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * np.abs(want).max())
        got_b = np.asarray(f(jnp.asarray(u), ke, jnp.asarray(v), jnp.asarray(beta_q)))
        want_b = want + apply_dense(mesh, dense_k(mesh, np.asarray(ke) * beta_q[:, None, None]), v)
        np.testing.assert_allclose(got_b, want_b, rtol=0, atol=1e-12 * np.abs(want_b).max())


def test_grid_layout_float32_matches_naive_on_a_tunnel_section():
    """The built-in mesher's section (O-grid around a lined tunnel in a layered box)."""
    import warnings

    from vtts_jax.soil.mesh.build import build_mesh
    from vtts_jax.soil.mesh.config import parse_geometry

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mesh, mats, _ = build_mesh(parse_geometry(small_tunnel_cfg()))
    grid = og.find_box_grid(mesh)
    assert grid is not None and len(grid.box) > len(grid.general)
    lam, mu = (np.asarray(a)[mesh.section_material] for a in mats.lame())
    ke = op.section_stiffness(mesh, jnp.asarray(lam, jnp.float32), jnp.asarray(mu, jnp.float32))
    u = jax.random.normal(jax.random.PRNGKey(0), mesh.field_shape, jnp.float32)
    want = np.asarray(op.make_internal_force(mesh, layout="naive")(u, ke), np.float64)
    got = np.asarray(jax.jit(op.make_internal_force(mesh))(u, ke), np.float64)
    np.testing.assert_allclose(got, want, rtol=0, atol=2e-6 * np.abs(want).max())


def test_grid_layout_gradients_match_naive():
    """d/d(lam, mu) of a functional of K u through section_stiffness, and d/du (= K w)."""
    with jax.enable_x64(True):
        mesh = mixed_mesh(seed=2)
        lam, mu = lame_q(mesh)
        u = jax.random.normal(jax.random.PRNGKey(4), mesh.field_shape, jnp.float64)
        w = jax.random.normal(jax.random.PRNGKey(5), mesh.field_shape, jnp.float64)

        def loss(layout):
            f = op.make_internal_force(mesh, jnp.float64, layout=layout)

            def g(lam, mu, u):
                ke = op.section_stiffness(mesh, lam, mu)
                return jnp.sum(w * f(u, ke)) + 0.5 * jnp.sum(f(u, ke) ** 2) * 1e-20

            return jax.jit(jax.grad(g, argnums=(0, 1, 2)))(lam, mu, u)

        for a, b in zip(loss("grid"), loss("naive"), strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-10 * np.abs(b).max())


def test_grid_layout_gradients_with_the_beta_term_match_naive():
    """d/d(lam, mu, u, v, beta) of a functional of K u + sum_e beta_e K_e v (reverse mode goes
    through the recomputing checkpoint and the lax.cond of the grid kernel). Gradients with
    respect to the raw Ke differ by design: the grid kernel reads only the entries a box
    element can have, so they agree on every Ke an element can produce, as here."""
    with jax.enable_x64(True):
        mesh = mixed_mesh(seed=4)
        lam, mu = lame_q(mesh)
        rng = np.random.default_rng(6)
        u, v, w = (jnp.asarray(rng.normal(size=mesh.field_shape)) for _ in range(3))
        beta = jnp.asarray(rng.uniform(1e-4, 5e-3, mesh.n_section_quads))

        def grads(layout):
            f = op.make_internal_force(mesh, jnp.float64, layout=layout)

            def g(lam, mu, u, v, beta):
                y = f(u, op.section_stiffness(mesh, lam, mu), v, beta)
                return jnp.sum(w * y) + jnp.sum(y**2) * 1e-22

            return jax.jit(jax.grad(g, argnums=(0, 1, 2, 3, 4)))(lam, mu, u, v, beta)

        for a, b in zip(grads("grid"), grads("naive"), strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-10 * np.abs(b).max())
