"""The fused per-element stiffness-damping form of the operator:
``f(u, Ke, v, beta_q) = K u + sum_e beta_e K_e v`` against the dense assembled matrices."""

import jax
import jax.numpy as jnp
import numpy as np

from tests.soil.meshes import apply_dense, dense_k, distorted_mesh, material_lame
from vtts_jax.soil.fem import operator as op


def test_fused_beta_term_equals_dense_sum_of_scaled_element_matrices():
    with jax.enable_x64(True):
        mesh = distorted_mesh(seed=3)
        lam_q, mu_q = material_lame(mesh)
        ke = op.section_stiffness(mesh, jnp.asarray(lam_q), jnp.asarray(mu_q), "incompatible")
        rng = np.random.default_rng(7)
        beta_q = rng.uniform(1e-4, 5e-3, mesh.n_section_quads)  # differs per quad
        u = rng.normal(size=mesh.field_shape)
        v = rng.normal(size=mesh.field_shape)
        f = op.make_internal_force(mesh, jnp.float64)
        got = np.asarray(f(jnp.asarray(u), ke, jnp.asarray(v), jnp.asarray(beta_q)))
        k = dense_k(mesh, np.asarray(ke))
        k_beta = dense_k(mesh, np.asarray(ke) * beta_q[:, None, None])
        want = apply_dense(mesh, k, u) + apply_dense(mesh, k_beta, v)
        np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-10 * np.abs(want).max())
