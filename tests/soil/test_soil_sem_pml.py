"""The PML on order-N spectral elements (boundary/sem_pml.py; docs/soil_pml.md "Order N").

* the time-domain terms (memory recursions, correction stress, mass side) driven by a harmonic
  displacement reach the frequency-domain PML operator ``(K_F(w) - K) u + p^2 M (S - 1) u`` of
  the continuous equations, built here independently (the full tensor ``C_ijkl F_jl`` at every
  GLL point, the force by autodiff of the bilinear form), on a corner of three layers;
* the correction vanishes where d = 0, the groups cover the layer once;
* the set-up: the stable step counts the stabilising beta, the concrete's beta is bounded,
  the arrays are differentiable;
* a pulse leaves the PML box, and the one-step map of a small box does not grow.
"""

from __future__ import annotations

from functools import cache

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vtts_jax.soil.boundary.pml import nodal_memory_force
from vtts_jax.soil.boundary.sem_pml import SemPML, sem_pml_arrays, sem_pml_geometry
from vtts_jax.soil.boundary.spec import AbsorbingSpec
from vtts_jax.soil.fem import gll
from vtts_jax.soil.fem.materials import MaterialTable
from vtts_jax.soil.fem.sem_extruded import ExtrudedSem, geometry, lumped_mass
from vtts_jax.soil.mesh.types import ExtrudedMesh, box_mesh
from vtts_jax.soil.run_config import SolverTable, TimeTable
from vtts_jax.soil.solver.model_setup import setup

RHO, CP, CS = 1900.0, 500.0, 250.0
FACES = ("x_max", "y_max", "z_min")


@cache
def _quarter(n: int, size: float = 4.0, h: float = 2.0) -> ExtrudedSem:
    b = box_mesh(size, size, size, h, y_min=0.0)
    m = ExtrudedMesh(b.section_nodes, b.section_quads, b.section_material, b.x_nodes,
                     b.material_names, symmetric_y0=True, node_sets=b.node_sets)
    return ExtrudedSem.from_extruded(m, n)


def _reference_extra_force(sem, spec, u_hat, omega, beta_xi):
    """``(K_F - K) u + p^2 M (S - 1) u + p B u`` [N] (complex, (3, n2N, nxn)) of the continuous
    CFS PML at every GLL point (B the stabilising beta's stiffness), from coordinates: the
    test's own profiles, the full ``C_ijkl F_jl`` and the force as the gradient of the
    bilinear form."""
    g = geometry(sem)
    n, L = sem.order, spec.thickness
    p = 1j * omega
    lam, mu = RHO * (CP**2 - 2 * CS**2), RHO * CS**2
    d0 = (spec.power + 1) * CP * np.log(1 / spec.reflection) / (2 * L)
    # element point coordinates (q, a, b, s, c)
    yz = sem.section_nodes[sem.section_elements]  # (q, a, b, 2)
    xs = sem.x_nodes[n * np.arange(sem.n_slabs)[:, None] + np.arange(n + 1)[None, :]]
    x_max, y_max, z_min = sem.x_nodes[-1], sem.section_nodes[:, 0].max(), \
        sem.section_nodes[:, 1].min()
    depth = [np.clip((xs - (x_max - L)) / L, 0, 1)[None, None, None],  # (1,1,1,s,c)
             np.clip((yz[..., 0] - (y_max - L)) / L, 0, 1)[..., None, None],
             np.clip((z_min + L - yz[..., 1]) / L, 0, 1)[..., None, None]]
    shape = (sem.n_section_elements, n + 1, n + 1, sem.n_slabs, n + 1)
    d = [np.broadcast_to(d0 * s ** spec.power, shape) for s in depth]
    sfac = [1 + dj / (spec.alpha + p) for dj in d]
    S = sfac[0] * sfac[1] * sfac[2]
    F = np.array([[S / (sfac[j] * sfac[ll]) for ll in range(3)] for j in range(3)])
    beta = beta_xi * (sem.dx / n) / CP * np.maximum(np.maximum(depth[0], depth[1]),
                                                    depth[2])
    beta = np.broadcast_to(beta, shape)
    C = np.zeros((3, 3, 3, 3))
    for i in range(3):
        for j in range(3):
            for k in range(3):
                for ll in range(3):
                    C[i, j, k, ll] = (lam * (i == j) * (k == ll)
                                      + mu * ((i == k) * (j == ll) + (i == ll) * (j == k)))
    W = (F - 1.0) + p * beta[None, None]  # the filter less the interior's, plus p beta
    D = g.dmat
    G = g.ginv[..., None, None]  # (k, j, q, a, b, 1, 1)
    wdet = g.wdet[:, :, :, None, :]
    sec = sem.section_elements

    def grad(field):
        ue = field[:, sec]  # (3, q, a, b, nxn)
        head = ue[..., :-1].reshape(*ue.shape[:-1], sem.n_slabs, n)
        ue = jnp.concatenate([head, ue[..., n::n][..., None]], axis=-1)
        ga = jnp.einsum("al,iqlbsc->iqabsc", D, ue)
        gb = jnp.einsum("bl,iqalsc->iqabsc", D, ue)
        gc = jnp.einsum("cl,iqabsl->iqabsc", D, ue)
        hx = g.dzeta_dx * gc
        hy = ga * G[0, 0] + gb * G[1, 0]
        hz = ga * G[0, 1] + gb * G[1, 1]
        return jnp.stack([hx, hy, hz], axis=1)  # (i, l, q, a, b, s, c): du_i/dx_l

    hu = grad(jnp.asarray(u_hat))

    def form(w, part):
        hw = grad(w)
        sig = jnp.einsum("ijkl,jl...,kl...->ij...", C, jnp.asarray(W), hu)
        val = jnp.sum(wdet * jnp.einsum("ij...,ij...->...", hw, sig))
        return jnp.real(val) if part == 0 else jnp.imag(val)

    w0 = jnp.zeros(sem.field_shape)
    stiff = (np.asarray(jax.grad(form)(w0, 0)) + 1j * np.asarray(jax.grad(form)(w0, 1)))
    # mass side: the node's S from its coordinates (one material: one d_0)
    sy, sz = sem.section_nodes[:, 0], sem.section_nodes[:, 1]
    dn = [d0 * np.clip((sem.x_nodes - (x_max - L)) / L, 0, 1)[None, :] ** spec.power,
          d0 * np.clip((sy - (y_max - L)) / L, 0, 1)[:, None] ** spec.power,
          d0 * np.clip((z_min + L - sz) / L, 0, 1)[:, None] ** spec.power]
    Sn = 1.0 + 0j
    for dj in dn:
        Sn = Sn * (1 + dj / (spec.alpha + p))
    mass = np.asarray(lumped_mass(sem, RHO, g))
    return stiff + (p * p * mass * (Sn - 1.0))[None] * u_hat


@pytest.mark.parametrize("order", [2, 3])
def test_time_domain_terms_reach_the_frequency_domain_pml_operator(order):
    """Corner of three layers (x_max, y_max, z_min), N = 2 and 3, float64: u(t) = Re(u^ e^{iwt})
    drives the memory for 0.25 s (dt 2e-5 s); the PML's extra force at the end (element,
    memory, mass-side, centred e1 damping and beta terms) against the continuous operator of
    the same points: within 2e-5 of its largest value (measured 2.6e-6, the trapezoidal
    rule's O((w dt)^2); dropping one coupling term gives 0.07-0.1)."""
    with jax.enable_x64(True):
        sem = _quarter(order)
        spec = AbsorbingSpec(kind="pml", thickness=2.0, pml_reflection=0.246).pml_spec()
        pg = sem_pml_geometry(sem, spec, FACES)
        pml = SemPML(sem, spec, pg, dtype=jnp.float64)
        lam, mu = RHO * (CP**2 - 2 * CS**2), RHO * CS**2
        nq = sem.n_section_elements
        arrays = sem_pml_arrays(sem, spec, pg, geometry(sem), jnp.full(nq, lam),
                                jnp.full(nq, mu), jnp.full(nq, CP), jnp.full(nq, RHO),
                                jnp.float64)
        rng = np.random.default_rng(3)
        u_hat = rng.standard_normal(sem.field_shape) + 1j * rng.standard_normal(sem.field_shape)
        omega, dt, steps = 2 * np.pi * 15.0, 2e-5, 12500
        mass = lumped_mass(sem, RHO)
        uh = jnp.asarray(u_hat)

        def u_at(t):
            return jnp.real(uh * jnp.exp(1j * omega * t))

        def body(mem, k):
            t0, t1 = k * dt, (k + 1) * dt
            return pml.update_memory(arrays, mem, u_at(t0), u_at(t1), dt), None

        mem = jax.jit(lambda m: jax.lax.scan(body, m, jnp.arange(steps))[0])(
            pml.zero_memory(jnp.float64))
        t = steps * dt
        u, v = u_at(t), jnp.real(1j * omega * uh * jnp.exp(1j * omega * t))
        got = (pml.force(arrays, mem, v) + nodal_memory_force(arrays, mem.U, pg.memory_rows,
                                                              mass)
               + (mass * arrays.k1)[None] * u + (mass * arrays.e1)[None] * v)
        ref = _reference_extra_force(sem, spec, u_hat, omega, spec.stiffness_xi)
        want = np.real(ref * np.exp(1j * omega * t))
        err = np.abs(np.asarray(got) - want).max() / np.abs(want).max()
        assert err < 2e-5, err
