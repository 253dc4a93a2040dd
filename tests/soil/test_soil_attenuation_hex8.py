"""Constant-Q damping on the hex8 mesh (``[mesh] order = 1``): the memory fields ride on the
hex8 operator's one product (its hand-written derivatives included), an eigenmode of a closed
box decays at the fitted Q with the complex frequency of the body, the PML's correction forces
relax as the interior's, and the set-up (PML, damping layer, local time stepping, the
stability check) takes it."""

from __future__ import annotations

import warnings
from functools import cache

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tests.soil.meshes import distorted_mesh, lame_q, material_lame, mixed_mesh
from tests.soil.test_soil_attenuation import CP, CQ, CS, RHO, _complex_roots, _ring_cut
from vtts_jax.soil.fem import attenuation as at
from vtts_jax.soil.fem import operator as op
from vtts_jax.soil.fem.materials import MaterialTable
from vtts_jax.soil.mesh.types import box_mesh
from vtts_jax.soil.solver.assemble import assemble
from vtts_jax.soil.solver.explicit import State
from vtts_jax.soil.solver.solve import Problem, solve
from vtts_jax.verification.box_modes import roller_box_mode


@pytest.mark.parametrize("layout", ["naive", "grid"])
def test_memory_term_is_the_relaxation_of_each_element_with_its_derivatives(layout):
    """``f(u, Ke, v, beta, memory=z, y_q=Y) = K u + sum_e beta_e K_e v - sum_l sum_e Y_le
    K_e z_le`` to round-off, and its gradients in u, v, beta, z, Y and Ke equal those of that
    sum written with the plain product."""
    with jax.enable_x64(True):
        if layout == "naive":
            mesh = distorted_mesh(seed=4)
            lam, mu = (jnp.asarray(a) for a in material_lame(mesh))
        else:
            mesh = mixed_mesh(seed=2)
            lam, mu = lame_q(mesh)
        f = op.make_internal_force(mesh, jnp.float64, layout=layout)
        ke = op.section_stiffness(mesh, lam, mu, "incompatible")
        rng = np.random.default_rng(0)
        nq = mesh.n_section_quads
        u, v, w = (jnp.asarray(rng.normal(size=mesh.field_shape)) for _ in range(3))
        z = jnp.asarray(rng.normal(size=(3,) + mesh.field_shape))
        y = jnp.asarray(rng.uniform(0.0, 0.1, (3, nq)))
        b = jnp.asarray(rng.uniform(0.0, 1e-3, nq))

        def fused(z, y, ke, u, v, b):
            return jnp.sum(w * f(u, ke, v, b, memory=z, y_q=y))

        def plain(z, y, ke, u, v, b):
            out = f(u, ke, v, b)
            for ll in range(3):
                out = out - f(z[ll], ke * y[ll][:, None, None])
            return jnp.sum(w * out)

        args = (z, y, ke, u, v, b)
        np.testing.assert_allclose(float(fused(*args)), float(plain(*args)), rtol=1e-13)
        got = jax.jit(jax.grad(fused, argnums=tuple(range(6))))(*args)
        want = jax.jit(jax.grad(plain, argnums=tuple(range(6))))(*args)
        for name, a, c in zip("z y ke u v beta".split(), got, want, strict=True):
            scale = float(jnp.abs(c).max())
            np.testing.assert_allclose(np.asarray(a), np.asarray(c), rtol=0,
                                       atol=1e-12 * scale, err_msg=name)


def _roller_mask(mesh):
    """(3, n2, nxn) mask of sliding walls: the normal component fixed on every face."""
    y, z = mesh.section_nodes[:, 0], mesh.section_nodes[:, 1]
    mask = np.ones(mesh.field_shape)
    mask[0, :, 0] = mask[0, :, -1] = 0.0
    mask[1, np.isclose(np.abs(y), np.abs(y).max()), :] = 0.0
    mask[2, np.isclose(z, 0.0) | np.isclose(z, z.min()), :] = 0.0
    return jnp.asarray(mask)


BOX_L, BOX_H = 20.0, 1.25  # the box's edge and its hex8 elements [m]: 16 per edge


@cache
def _hex8_box(xi):
    mesh = box_mesh(BOX_L, BOX_L, BOX_L, BOX_H)
    mat = MaterialTable.from_velocities(("soil",), [CP], [CS], [RHO], [xi])
    with jax.enable_x64(True):
        system = assemble(mesh, mat, dtype=jnp.float64, mask=_roller_mask(mesh),
                          rayleigh_hz=(1.0, 10.0), keep=1.0, formulation="incompatible",
                          per_element_beta=False, constant_q=CQ)
        force = op.make_internal_force(mesh, jnp.float64)
    return mesh, force, system


@pytest.mark.parametrize("kind", ["P", "S"])
def test_hex8_box_mode_decays_at_the_fitted_q(kind):
    """The sampled eigenmode of the roller box (a discrete eigenvector of the uniform hex8
    mesh to within its Rayleigh quotient's residual) decays as ``Omega^2 = lambda_h m(Omega)``,
    lambda_h its Rayleigh quotient on the unrelaxed stiffness: the body's complex frequency on
    the hex8 operator, and its damping ratio the fitted xi."""
    xi = 0.04
    with jax.enable_x64(True):
        mesh, force, system = _hex8_box(xi)
        assert system.attenuation is not None and system.attenuation.mechanisms == 3
        assert float(jnp.abs(system.damping).max()) == 0.0  # no alpha M under constant Q
        x = np.broadcast_to(mesh.x_nodes[None, :], (mesh.n_section_nodes, mesh.n_x_nodes))
        y = np.broadcast_to(mesh.section_nodes[:, :1], x.shape)
        z = np.broadcast_to(mesh.section_nodes[:, 1:], x.shape)
        u0, _, _ = roller_box_mode(kind, x, y, z, BOX_L, CP, CS)
        u0 = jnp.asarray(u0) * system.mask
        mass = np.asarray(system.mass)[None]
        ku = np.asarray(force(u0, system.ke))
        lam_h = float(np.sum(np.asarray(u0) * ku) / np.sum(mass * np.asarray(u0) ** 2))
        resid = np.linalg.norm(np.asarray(system.mask) * (ku - lam_h * mass * np.asarray(u0)))
        assert resid < 1e-6 * np.linalg.norm(ku), resid / np.linalg.norm(ku)
        dt = 0.5 * op.stable_time_step(mesh, np.asarray(system.ke), np.asarray(system.mass))
        w = (mass * np.asarray(u0)).reshape(3, -1) / np.sum(mass * np.asarray(u0) ** 2)
        from vtts_jax.soil.mesh.point_weights import PointWeights

        n_nodes = mass.size
        pw = PointWeights(jnp.asarray(np.tile(np.arange(n_nodes), (3, 1)), jnp.int32),
                          jnp.asarray(w), np.zeros((3, 3)))
        problem = Problem.build(force, dt, mesh.field_shape, jnp.float64, anelastic=3)
        st = problem.zero_state()
        st = State(u0, jnp.zeros_like(u0), st.memory, jnp.broadcast_to(u0, st.anelastic.shape))
        n_steps = int(12 * 2 * np.pi / np.sqrt(lam_h) / dt)
        res = solve(problem, system, None, pw, n_steps, state=st, checkpoint=False)
    modal = sum(np.asarray(res.displacement)[i, :, i] for i in range(3))
    roots = _complex_roots(modal, 2 + 3)
    zc = roots[np.argmax(np.abs(roots.imag))]
    om2 = -(zc - 2.0 + 1.0 / zc) / dt**2
    # e^{+i w t} with M(w) = M_U m(w), Im m > 0: the decaying root has Im(w^2) > 0 (either
    # root of the conjugate pair is picked)
    om2 = om2.real + 1j * abs(om2.imag)
    y_m = np.asarray(at.anelastic_coefficients(xi, CQ))
    wl = CQ.omega_l
    omega = np.sqrt(lam_h) + 0j
    for _ in range(50):
        omega = np.sqrt(lam_h * (1.0 - np.sum(y_m * wl / (wl + 1j * omega))))
    want = omega**2
    # measured |om2 / want - 1| = 2.4e-4 (P) and 4.7e-5 (S): the leapfrog beyond its closed
    # form and the memory update's O((w_l dt)^2); the mode's residual is 2e-15 (P), 7e-15 (S)
    assert abs(om2 / want - 1.0) < 2e-3, (kind, om2, want)
    q_inv = om2.imag / om2.real
    # measured xi = 0.0424 (P, 13 Hz on this mesh) and 0.0407 (S, 5.3 Hz), as at order N
    assert abs(q_inv / (2 * xi) - 1.0) < 0.06, (kind, q_inv / 2)


def test_hex8_pml_correction_forces_relax_as_the_interior():
    """A harmonic u (15 Hz) and the body's memory fields z_l in their steady state drive the
    hex8 PML with constant Q (one material, so one Y everywhere): its element forces are
    m(w) times the elastic PML's (the stretched body is the attenuating one): measured within
    1.0e-7 of their largest value; the elastic PML's own forces are off by 0.20 (|m - 1| =
    0.17)."""
    from vtts_jax.soil.boundary.pml import PML, PMLSpec, pml_arrays, pml_geometry

    with jax.enable_x64(True):
        mesh = box_mesh(8.0, 8.0, 6.0, 1.0, y_min=0.0)
        # alpha 2 pi 40 /s: the memories' start-up transient is e^-16 by the end
        spec = PMLSpec(thickness=2.0, reflection=1e-3, power=2.0, alpha_hz=40.0,
                       stiffness_xi=0.0, stiffness_power=0.0)
        geom = pml_geometry(mesh, spec, ("x_min", "x_max", "y_max", "z_min"))
        nq = mesh.n_section_quads
        lam, mu = RHO * (CP**2 - 2 * CS**2), RHO * CS**2
        y = np.asarray(at.anelastic_coefficients(jnp.asarray([0.04]), CQ))[0]
        args = (mesh, spec, geom, jnp.full(nq, lam), jnp.full(nq, mu), jnp.full(nq, CP),
                jnp.full(nq, RHO), jnp.float64)
        rng = np.random.default_rng(5)
        uh = jnp.asarray(rng.standard_normal(mesh.field_shape)
                         + 1j * rng.standard_normal(mesh.field_shape))
        # a quarter period is 1,000 steps
        omega, dt, steps = 2 * np.pi * 15.0, 1.0 / (15.0 * 4000), 3750
        wl = jnp.asarray(CQ.omega_l)
        zh = (wl / (wl + 1j * omega))[:, None, None, None] * uh[None]

        def at_t(f, t):
            return jnp.real(f * jnp.exp(1j * omega * t))

        forces = {}
        for name, mech, yq in (("relaxed", CQ.mechanisms, np.repeat(y[:, None], nq, 1)),
                               ("elastic", 0, None)):
            pml = PML(mesh, spec, geom, mechanisms=mech)
            arrays = pml_arrays(*args, y_q=None if yq is None else jnp.asarray(yq))

            def body(mem, k, pml=pml, arrays=arrays):
                t0, t1 = k * dt, (k + 1) * dt
                return pml.update_memory(arrays, mem, at_t(uh, t0), at_t(uh, t1), dt,
                                         anelastic=(at_t(zh, t0), at_t(zh, t1))), None

            mem = jax.jit(lambda m, body=body: jax.lax.scan(body, m, jnp.arange(steps))[0])(
                pml.zero_memory(jnp.float64))
            # the element forces at t and a quarter period later: the phasor of the force
            t = steps * dt
            f0 = np.asarray(pml.force(arrays, mem))
            mem2 = jax.jit(lambda m, body=body: jax.lax.scan(
                body, m, steps + jnp.arange(1000))[0])(mem)
            f1 = np.asarray(pml.force(arrays, mem2))
            # f(t) = Re(F e^{iwt}): F e^{iwt} = f(t) - i f(t + T/4)
            forces[name] = (f0 - 1j * f1) * np.exp(-1j * omega * t)
        m_w = complex(at.relative_modulus(jnp.asarray(y), CQ, omega))
        want = m_w * forces["elastic"]
        err = np.abs(forces["relaxed"] - want).max() / np.abs(want).max()
        assert err < 2e-4, err
        off = np.abs(forces["elastic"] - want).max() / np.abs(want).max()
        assert off > 0.5 * abs(m_w - 1.0), (off, abs(m_w - 1.0))


@pytest.mark.parametrize("kind", [pytest.param("pml", marks=pytest.mark.slow), "damping"])
def test_hex8_constant_q_tunnel_under_lts_is_stable_and_decays(kind):
    """The benchmark's ring cut to a 21 x 42 x 30 m quarter model on 1.5 m hex8 elements with
    constant Q: the set-up keeps local time stepping, its stability check (memory fields
    included) passes, no Rayleigh damping is applied, and the record decays after the 20 Hz
    pulse."""
    from vtts_jax.soil.factory import from_config

    cfg = _ring_cut(1, 21.0, 42.0, 30.0, 0.3)
    cfg["mesh"]["element_size"] = 1.5
    cfg["absorbing"]["kind"] = kind
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the cut breaks the size rule of the 12 Hz check
        solver, _, _ = from_config(cfg)
    assert solver.arrays.attenuation is not None and solver.arrays.attenuation.mechanisms == 3
    assert float(jnp.abs(solver.arrays.damping).max()) > 0.0 if kind == "damping" else True
    derived = solver.info.derived()
    assert derived["rayleigh"] == "not applied: solver.damping = 'constant_q'"
    info = solver.time_stepping_info()
    assert info["scheme"] == "lts" and info["stability"]["stable"], info
    res = solver.run(solver.n_steps_for(0.3), progress=False)
    v = np.abs(np.asarray(res.velocity)[:, :, 2])
    n = v.shape[1]
    assert np.all(np.isfinite(v)) and v.max() > 0
    assert v[:, int(0.85 * n):].max() < 0.2 * v.max()
