"""Reverse mode through the explicit solver: gradients vs float64 central differences, and the
memory of checkpointed reverse mode as the number of steps grows."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vtts_jax.soil.boundary.absorbing import AbsorbingSpec
from vtts_jax.soil.fem.materials import MaterialTable
from vtts_jax.soil.mesh.types import ExtrudedMesh, structured_section
from vtts_jax.soil.sources.loads import PointLoad, Ricker


def two_layer_mesh():
    mat = np.zeros((3, 4), int)
    mat[2:, :] = 1  # the top row of elements is material 1
    nodes, quads, m = structured_section(np.linspace(-2, 2, 5), np.linspace(-3, 0, 4), mat)
    return ExtrudedMesh(nodes, quads, m, np.linspace(0, 4, 5), ("deep", "top"),
                        node_sets={"surface": np.flatnonzero(nodes[:, 1] == 0)})


def setup(dtype=jnp.float64):
    from vtts_jax.soil.solver.simulate import SoilSolver

    mesh = two_layer_mesh()
    mat = MaterialTable.from_dicts(
        {
            "deep": dict(density=2000.0, youngs_modulus=4e8, poisson_ratio=0.3,
                         damping_ratio=0.03),
            "top": dict(density=1700.0, youngs_modulus=2e8, poisson_ratio=0.35,
                        damping_ratio=0.02),
        },
        dtype=dtype,
    )
    load = PointLoad(mesh, (2.0, 0.3, 0.0), "z", Ricker(-1e4, 60.0))
    rec = np.array([[2.5, 1.2, 0.0], [1.0, -1.0, -1.5]])
    solver = SoilSolver(mesh, mat, loads=load, receivers=rec,
                        absorbing=AbsorbingSpec(thickness=1.0), dtype=dtype)
    return solver, mat


def test_gradient_matches_float64_central_difference():
    with jax.enable_x64(True):
        solver, mat = setup()
        n = 100
        # a receiver misfit against "observed" data from other parameters
        observed = jax.jit(lambda m: solver.records(m, n))(
            eqx.tree_at(lambda m: m.youngs_modulus, mat, mat.youngs_modulus * 1.1)
        )

        def misfit(m, checkpoint=True):
            r = solver.records(m, n, checkpoint=checkpoint)
            return 1e12 * jnp.sum((r.displacement - observed.displacement) ** 2) + 1e8 * jnp.sum(
                (r.velocity - observed.velocity) ** 2
            )

        grad = jax.jit(jax.grad(misfit))(mat)
        f = jax.jit(misfit)
        for name in ("youngs_modulus", "density", "damping_ratio", "poisson_ratio"):
            x = np.asarray(getattr(mat, name))
            for i in range(2):
                h = 1e-5 * x[i]
                plus, minus = x.copy(), x.copy()
                plus[i] += h
                minus[i] -= h
                def at(v, name=name):
                    return eqx.tree_at(lambda m: getattr(m, name), mat, jnp.asarray(v))

                fd = (f(at(plus)) - f(at(minus))) / (2 * h)
                g = float(getattr(grad, name)[i])
                assert abs(g - fd) <= 1e-4 * abs(fd), (name, i, g, float(fd))
                assert abs(g) > 0


@pytest.mark.slow
def test_gradient_with_respect_to_wave_speeds():
    with jax.enable_x64(True):
        solver, mat = setup()
        cp, cs = (np.asarray(v) for v in mat.wave_speeds())

        def misfit(cs_):
            m = MaterialTable.from_velocities(mat.names, cp, cs_, mat.density, mat.damping_ratio)
            return 1e12 * jnp.sum(solver.records(m, 80).displacement ** 2)

        g = jax.jit(jax.grad(misfit))(jnp.asarray(cs))
        h = 1e-5 * cs[1]
        e = np.array([0.0, h])
        f = jax.jit(misfit)
        fd = (f(jnp.asarray(cs + e)) - f(jnp.asarray(cs - e))) / (2 * h)
        assert abs(float(g[1]) - float(fd)) <= 1e-4 * abs(float(fd))


def _temp_bytes(solver, mat, n, checkpoint):
    def loss(m):
        return jnp.sum(solver.records(m, n, checkpoint=checkpoint).displacement ** 2)

    return jax.jit(jax.grad(loss)).lower(mat).compile().memory_analysis().temp_size_in_bytes


@pytest.mark.slow
def test_checkpointed_reverse_mode_memory_grows_like_sqrt_steps():
    with jax.enable_x64(True):
        solver, mat = setup()
        steps = (100, 400, 1600)
        ck = [_temp_bytes(solver, mat, n, True) for n in steps]
        plain = [_temp_bytes(solver, mat, n, False) for n in steps]
        # checkpointing changes the memory, not the numbers
        def loss(m, checkpoint):
            return jnp.sum(solver.records(m, 150, checkpoint=checkpoint).displacement ** 2)

        g1 = jax.jit(jax.grad(lambda m: loss(m, True)))(mat)
        g2 = jax.jit(jax.grad(lambda m: loss(m, False)))(mat)
        np.testing.assert_allclose(
            np.asarray(g1.youngs_modulus), np.asarray(g2.youngs_modulus), rtol=1e-10
        )
    print("steps", steps, "checkpointed temp MB", [b / 1e6 for b in ck],
          "plain temp MB", [b / 1e6 for b in plain])
    # plain storage grows linearly in the steps (1500 more steps store ~5x what 300 more do),
    # checkpointed (chunk = sqrt(n)) grows far less; both have a fixed part (one step's buffers)
    assert (plain[2] - plain[0]) > 4.0 * (plain[1] - plain[0]) > 0
    assert (ck[2] - ck[0]) < 0.25 * (plain[2] - plain[0])
    assert ck[2] / ck[0] < 4.0
