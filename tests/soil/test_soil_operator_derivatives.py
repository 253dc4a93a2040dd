"""The internal force's hand-written derivatives (``operator._bilinear_derivatives``) against
autodiff of the same layout's kernel: JVP, VJP in u, v, the materials and beta, float64, for the
naive and the grid layout; ``vmap`` of derivatives (jacfwd / jacrev) works."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tests.soil.meshes import distorted_mesh, lame_q, material_lame, mixed_mesh
from vtts_jax.soil.fem import operator as op
from vtts_jax.soil.fem import operator_grid as og


def _kernels(layout):
    """(mesh, fast f, plain kernel, (lam_q, mu_q)) for a layout."""
    if layout == "naive":
        mesh = distorted_mesh(seed=4)
        lam, mu = (jnp.asarray(a) for a in material_lame(mesh))
        plain = op._element_forces(mesh, None, jnp.float64)[0]
    else:
        mesh = mixed_mesh(seed=2)
        lam, mu = lame_q(mesh)
        plain = op._internal_force_grid(mesh, og.find_box_grid(mesh), jnp.float64)
    fast = op.make_internal_force(mesh, jnp.float64, layout=layout)
    return mesh, fast, plain, (lam, mu)


# the grid kernel's own autodiff (the reference) takes minutes to compile: opt-in
@pytest.mark.parametrize("layout", ["naive", pytest.param("grid", marks=pytest.mark.slow)])
@pytest.mark.parametrize("with_beta", [False, True])
def test_gradients_equal_autodiff_of_the_kernel(layout, with_beta):
    with jax.enable_x64(True):
        mesh, fast, plain, (lam, mu) = _kernels(layout)
        rng = np.random.default_rng(1)
        u = jnp.asarray(rng.normal(size=mesh.field_shape))
        v = jnp.asarray(rng.normal(size=mesh.field_shape))
        w = jnp.asarray(rng.normal(size=mesh.field_shape))
        beta = jnp.asarray(rng.uniform(1e-4, 5e-3, mesh.n_section_quads))

        def loss(f):
            def g(u, v, lam, mu, beta):
                ke = op.section_stiffness(mesh, lam, mu, "incompatible")
                out = f(u, ke, v, beta) if with_beta else f(u, ke)
                return jnp.sum(w * out) + 0.1 * jnp.sum(out**2) / jnp.sum(w**2)
            return g

        args = (u, v, lam, mu, beta)
        got = jax.jit(jax.grad(loss(fast), argnums=(0, 1, 2, 3, 4)))(*args)
        want = jax.jit(jax.grad(loss(plain), argnums=(0, 1, 2, 3, 4)))(*args)
        for name, a, b in zip("u v lam mu beta".split(), got, want, strict=True):
            scale = float(jnp.abs(b).max()) or 1.0
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=0,
                                       atol=1e-10 * scale, err_msg=name)
        tangents = tuple(jnp.asarray(rng.normal(size=np.shape(a))) * (
            1.0 if i < 2 else 1e-3 * jnp.abs(a)) for i, a in enumerate(args))
        _, jf = jax.jit(lambda a, t: jax.jvp(loss(fast), a, t))(args, tangents)
        _, jp = jax.jit(lambda a, t: jax.jvp(loss(plain), a, t))(args, tangents)
        np.testing.assert_allclose(float(jf), float(jp), rtol=1e-10)


def test_naive_layout_ke_cotangent_equals_autodiff():
    with jax.enable_x64(True):
        mesh, fast, plain, (lam, mu) = _kernels("naive")
        ke = op.section_stiffness(mesh, lam, mu, "incompatible")
        rng = np.random.default_rng(2)
        u = jnp.asarray(rng.normal(size=mesh.field_shape))
        w = jnp.asarray(rng.normal(size=mesh.field_shape))
        got = jax.grad(lambda k: jnp.sum(w * fast(u, k)))(ke)
        want = jax.grad(lambda k: jnp.sum(w * plain(u, k)))(ke)
        np.testing.assert_allclose(np.asarray(got), np.asarray(want), rtol=1e-12, atol=1e-12)


def test_jacfwd_and_jacrev_through_vmap_agree():
    with jax.enable_x64(True):
        mesh, fast, _, (lam, mu) = _kernels("grid")
        rng = np.random.default_rng(3)
        u = jnp.asarray(rng.normal(size=mesh.field_shape))

        def g(s):  # a few outputs of K(s1 lam, s2 mu) (s0 u)
            ke = op.section_stiffness(mesh, s[1] * lam, s[2] * mu, "incompatible")
            return fast(s[0] * u, ke)[:, :4, 1].ravel() * 1e-9

        s = jnp.array([1.0, 1.1, 0.9])
        # under jit, as users call them: eager vmap of the grid kernel compiles op by op (3x)
        jf = jax.jit(jax.jacfwd(g))(s)
        jr = jax.jit(jax.jacrev(g))(s)
        assert jf.shape == (12, 3)
        np.testing.assert_allclose(np.asarray(jf), np.asarray(jr), rtol=1e-10, atol=1e-12)
