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


def _reference_extra_force(sem, spec, u_hat, omega, beta_xi, relative_modulus=1.0):
    """``(K_F - K) u + p^2 M (S - 1) u + p B u`` [N] (complex, (3, n2N, nxn)) of the continuous
    CFS PML at every GLL point (B the stabilising beta's stiffness), from coordinates: the
    test's own profiles, the full ``C_ijkl F_jl`` and the force as the gradient of the
    bilinear form. ``relative_modulus`` m(w): the moduli of the stretched body are m(w) times
    the unrelaxed ones (constant Q; the stabilising beta keeps the unrelaxed)."""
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
    # the filter less the interior's, on the body's moduli, plus p beta
    W = relative_modulus * (F - 1.0) + p * beta[None, None]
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
        spec = AbsorbingSpec(kind="pml", thickness=2.0, pml_reflection=0.246,
                             pml_sem_stiffness_xi=0.35).pml_spec(order)
        pg = sem_pml_geometry(sem, spec, FACES)
        pml = SemPML(sem, spec, pg)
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


def test_with_constant_q_the_terms_reach_the_pml_operator_of_the_attenuating_body():
    """As above at N = 2 with constant Q (xi = 0.04, 1-100 Hz, 3 mechanisms): the memory fields
    z_l of the body (their harmonic steady state) drive the PML's Z and psi, and the extra force
    reaches the operator whose stretched moduli are m(w) M_U: within 2e-5 of its largest value
    (measured 2.7e-7). With the correction on the elastic displacement (the unrelaxed moduli)
    it is off by 0.14."""
    from vtts_jax.soil.fem.attenuation import ConstantQ, anelastic_coefficients
    from vtts_jax.soil.fem.attenuation import relative_modulus as rel_mod

    order = 2
    with jax.enable_x64(True):
        sem = _quarter(order)
        spec = AbsorbingSpec(kind="pml", thickness=2.0, pml_reflection=0.246,
                             pml_sem_stiffness_xi=0.35).pml_spec(order)
        pg = sem_pml_geometry(sem, spec, FACES)
        cq = ConstantQ(1.0, 100.0, 3, 10.0)
        y = np.asarray(anelastic_coefficients(jnp.asarray([0.04]), cq))[0]  # (L,)
        lam, mu = RHO * (CP**2 - 2 * CS**2), RHO * CS**2
        nq = sem.n_section_elements
        args = (sem, spec, pg, geometry(sem), jnp.full(nq, lam), jnp.full(nq, mu),
                jnp.full(nq, CP), jnp.full(nq, RHO), jnp.float64)
        y_q = jnp.asarray(np.repeat(y[:, None], nq, axis=1))
        rng = np.random.default_rng(3)
        u_hat = rng.standard_normal(sem.field_shape) + 1j * rng.standard_normal(sem.field_shape)
        omega, dt, steps = 2 * np.pi * 15.0, 2e-5, 12500
        mass = lumped_mass(sem, RHO)
        uh = jnp.asarray(u_hat)
        wl = jnp.asarray(cq.omega_l)
        zh = (wl / (wl + 1j * omega))[:, None, None, None] * uh[None]  # (L, 3, n2N, nxn)

        def at(f, t):
            return jnp.real(f * jnp.exp(1j * omega * t))

        m_w = complex(rel_mod(jnp.asarray(y), cq, omega))
        ref = _reference_extra_force(sem, spec, u_hat, omega, spec.stiffness_xi, m_w)
        t = steps * dt
        want = np.real(ref * np.exp(1j * omega * t))
        errs = {}
        for name, mech, yq in (("relaxed", cq.mechanisms, y_q), ("elastic", 0, None)):
            pml = SemPML(sem, spec, pg, mechanisms=mech)
            arrays = sem_pml_arrays(*args, y_q=yq)

            def body(mem, k, pml=pml, arrays=arrays):
                t0, t1 = k * dt, (k + 1) * dt
                return pml.update_memory(arrays, mem, at(uh, t0), at(uh, t1), dt,
                                         anelastic=(at(zh, t0), at(zh, t1))), None

            mem = jax.jit(lambda m, body=body: jax.lax.scan(body, m, jnp.arange(steps))[0])(
                pml.zero_memory(jnp.float64))
            u, v = at(uh, t), at(1j * omega * uh, t)
            got = (pml.force(arrays, mem, v)
                   + nodal_memory_force(arrays, mem.U, pg.memory_rows, mass)
                   + (mass * arrays.k1)[None] * u + (mass * arrays.e1)[None] * v)
            errs[name] = float(np.abs(np.asarray(got) - want).max() / np.abs(want).max())
        assert errs["relaxed"] < 2e-5, errs
        assert errs["elastic"] > 0.05, errs


MAT = MaterialTable.from_velocities(("soil",), [CP], [CS], [RHO], [0.0])


def _elements_with_stretching(sem, pg):
    """(q, s) pairs with a non-zero d at some GLL point, from the nodal profiles."""
    n = sem.order
    xs = n * np.arange(sem.n_slabs)[:, None] + np.arange(n + 1)[None, :]
    in_x = (pg.node_px[xs] > 0).any(axis=1)
    el = sem.section_elements
    in_q = ((pg.node_py[el] > 0) | (pg.node_pz[el] > 0)).reshape(el.shape[0], -1).any(axis=1)
    return {(q, s) for q in range(el.shape[0]) for s in range(sem.n_slabs)
            if in_q[q] or in_x[s]}


def test_groups_cover_the_layer_once_and_the_correction_vanishes_with_d():
    sem = _quarter(2, size=8.0, h=2.0)
    spec = AbsorbingSpec(kind="pml", thickness=4.0).pml_spec()
    pg = sem_pml_geometry(sem, spec, FACES)
    seen = [(int(q), int(s)) for g in pg.groups for q in g.quads for s in g.slabs]
    assert len(seen) == len(set(seen)) == pg.n_pml_elements
    assert set(seen) == _elements_with_stretching(sem, pg)
    assert {g.active for g in pg.groups} == {("x",), ("y",), ("z",), ("x", "y"), ("x", "z"),
                                             ("y", "z"), ("x", "y", "z")}
    assert pg.order == 3
    nq = sem.n_section_elements
    lam, mu = RHO * (CP**2 - 2 * CS**2), RHO * CS**2
    arrays = sem_pml_arrays(sem, spec, pg, geometry(sem), jnp.full(nq, lam), jnp.full(nq, mu),
                            jnp.full(nq, CP), jnp.full(nq, RHO), jnp.float32,
                            unstretched_q=np.ones(nq, bool))
    pml = SemPML(sem, spec, pg)
    rng = np.random.default_rng(0)
    mem = jax.tree_util.tree_map(lambda z: jnp.asarray(rng.standard_normal(z.shape), z.dtype),
                                 pml.zero_memory(jnp.float32))
    # d_0 = 0 everywhere: no stretching force and no mass-side term, whatever the memory; the
    # stabilising beta alone remains
    no_beta = type(arrays)(tuple(type(g)(g.d0, g.lam, g.mu, None) for g in arrays.groups),
                           arrays.e1, arrays.k1, arrays.k2, arrays.k3, arrays.k4)
    assert float(jnp.abs(pml.force(no_beta, mem)).max()) == 0.0
    for c in (arrays.e1, arrays.k1, arrays.k2, arrays.k3, arrays.k4):
        assert float(jnp.abs(c).max()) == 0.0


def test_setup_counts_the_stabilising_beta_in_the_step_and_is_differentiable():
    sem = _quarter(2, size=8.0, h=2.0)
    solver = SolverTable(symmetry_x0=True)
    spec = AbsorbingSpec(kind="pml", thickness=4.0, pml_sem_stiffness_xi=0.35)
    _, info = setup(sem, MAT, solver, absorbing=spec)
    assert isinstance(info.pml, SemPML) and info.boundary is info.pml
    # the default at order N: no stabilising beta (hex8's pml_stiffness_xi does not apply)
    _, bare = setup(sem, MAT, solver, absorbing=AbsorbingSpec(kind="pml", thickness=4.0,
                                                             pml_stiffness_xi=1.0))
    assert bare.pml.spec.stiffness_xi == 0.0
    # the beta reaches xi_h at the outer face's grid frequency: a shorter step in a box that
    # the layer's elements govern, in closed form from the element bound
    beta = info.pml.beta_per_quad(info.arrays.boundary, sem.n_section_elements)
    assert beta.max() == pytest.approx(0.35 * 2.0 / 2 / CP, rel=1e-6)
    from vtts_jax.soil.solver.lts import quad_stable_steps

    assert info.dt_stable == pytest.approx(
        float(quad_stable_steps(info.bounds.omega_q, beta).min()), rel=1e-9)
    assert info.dt_stable < bare.dt_stable == pytest.approx(bare.dt_undamped, rel=1e-9)
    assert info.derived(10)["time_stepping"]["order"] == 2

    def total(cp):
        m = MaterialTable.from_velocities(("soil",), cp, [CS], [RHO], [0.0])
        return jnp.sum(info.system(m).boundary.e1)

    g = jax.grad(total)(jnp.asarray([CP]))
    # e1 is proportional to d_0, which is proportional to Cp
    assert float(g[0]) == pytest.approx(float(total(jnp.asarray([CP]))) / CP, rel=1e-4)


def test_the_concretes_beta_is_bounded_to_keep_its_step():
    """A stiff column crossing the x-end layers: its elements' PML beta is bounded so that their
    own damped step stays PML_STIFF_STEP_FRACTION of the step without the PML's beta."""
    from vtts_jax.soil.solver.lts import quad_stable_steps
    from vtts_jax.soil.solver.sem_setup import pml_beta_cap
    from vtts_jax.soil.solver.setup import PML_STIFF_STEP_FRACTION

    b = box_mesh(12.0, 12.0, 12.0, 2.0)
    cen = b.section_nodes[b.section_quads].mean(axis=1)
    col = (np.abs(cen[:, 0]) < 2.0) & (np.abs(cen[:, 1] + 5.0) < 1.0)
    m = ExtrudedMesh(b.section_nodes, b.section_quads, col.astype(b.section_material.dtype),
                     b.x_nodes, ("soil", "concrete"), node_sets=b.node_sets)
    sem = ExtrudedSem.from_extruded(m, 2)
    mat = MaterialTable.from_velocities(("soil", "concrete"), [CP, 3600.0], [CS, 2200.0],
                                        [RHO, 2500.0], [0.0, 0.0])
    _, info = setup(sem, mat, absorbing=AbsorbingSpec(kind="pml", pml_sem_stiffness_xi=0.35))
    omega = info.bounds.omega_q
    cap = pml_beta_cap(info.pml, omega, np.zeros_like(omega))
    assert np.all(np.isinf(cap[~col])) and np.all(np.isfinite(cap[col]))
    beta = info.pml.beta_per_quad(info.arrays.boundary, sem.n_section_elements)
    stiff_in_pml = col & (beta > 0)
    assert stiff_in_pml.any()
    ref = float(quad_stable_steps(omega, np.zeros_like(omega)).min())
    own = quad_stable_steps(omega[stiff_in_pml], beta[stiff_in_pml])
    assert own.min() >= PML_STIFF_STEP_FRACTION * ref * (1 - 1e-6)  # float32 beta
    # d_0 in the concrete is the host soil's
    d0 = {int(q): float(d) for g, ga in zip(info.pml.geom.groups, info.arrays.boundary.groups,
                                             strict=True) for q, d in zip(g.quads, ga.d0,
                                                                          strict=True)}
    assert max(d0.values()) == pytest.approx(min(d0.values()), rel=1e-6)


def _energy(info, s):
    ku = info.internal_force(s.u, info.arrays.ke)
    return float(0.5 * jnp.sum(s.u * ku) + 0.5 * jnp.sum(info.arrays.mass[None] * s.v * s.v))


def test_a_pulse_leaves_the_pml_box():
    """8 m quarter box of 2 m elements, N = 2, a 4 m PML on x_max, y_max, z_min: a displacement
    bump at the surface corner has left (energy < 2 % of the start) after 0.4 s, while the box
    without absorbing boundary keeps it (> 90 %)."""
    from vtts_jax.soil.solver.explicit import State

    sem = _quarter(2, size=8.0, h=2.0)
    x = sem.x_nodes[None, :]
    y, z = sem.section_nodes[:, 0][:, None], sem.section_nodes[:, 1][:, None]
    bump = np.exp(-((x**2 + y**2 + z**2) / 2.0**2))
    left = {}
    for name, spec in (("pml", AbsorbingSpec(kind="pml", thickness=4.0)),
                       ("free", AbsorbingSpec(enabled=False))):
        problem, info = setup(sem, MAT, SolverTable(symmetry_x0=True), absorbing=spec)
        u0 = jnp.asarray(1e-3 * np.stack([bump, bump, bump]), info.dtype) * info.mask
        st = State(u0, jnp.zeros_like(u0), problem.zero_state().memory)
        e0 = _energy(info, st)
        n = int(0.4 / info.dt)
        st = jax.jit(lambda s, p=problem, a=info.arrays, n=n: jax.lax.scan(
            lambda c, k: (p.step(a, None, None, c, k)[0], None), s, jnp.arange(n))[0])(st)
        left[name] = _energy(info, st) / e0
    assert left["free"] > 0.9, left
    assert left["pml"] < 0.02, left


def test_hex8_pml_keys_set_on_an_order_n_model_are_named_in_a_warning():
    """``pml_alpha_hz`` and ``pml_stiffness_xi`` are the hex8 layer's: set on an order-N model
    they are not read, and the set-up says which key is read instead; the defaults warn
    nothing."""
    import warnings

    spec = AbsorbingSpec(kind="pml", thickness=2.0, pml_reflection=0.246, pml_alpha_hz=15.0)
    with pytest.warns(UserWarning, match=r"'absorbing.pml_alpha_hz' = 15 is not read at "
                                         r"mesh.order = 2.*'absorbing.pml_sem_alpha_hz' = 20"):
        setup(_quarter(2), MAT, SolverTable(symmetry_x0=True), absorbing=spec)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        setup(_quarter(2), MAT, SolverTable(symmetry_x0=True),
              absorbing=AbsorbingSpec(kind="pml", thickness=2.0, pml_reflection=0.246))


def test_a_layer_whose_low_frequency_stretch_is_above_the_bound_is_refused_naming_its_key():
    """d_0 grows with Cp: at nu = 0.48 (Cp / Cs = 5.1) a 2 m layer with the default R and alpha
    has d_0 / alpha = 26.7, above STABLE_SEM_STRETCH; the error names the key, its value, the
    smallest alpha and R allowed (their closed forms), and each of those sets up."""
    import re

    from vtts_jax.config import ConfigError
    from vtts_jax.soil.boundary.sem_pml import STABLE_SEM_STRETCH

    mat = MaterialTable.from_velocities(("soil",), [1275.0], [250.0], [RHO], [0.0])
    spec = AbsorbingSpec(kind="pml", thickness=2.0)
    with pytest.raises(ConfigError, match=r"'absorbing.pml_sem_alpha_hz' = 20 is too low") as e:
        setup(_quarter(2), mat, SolverTable(symmetry_x0=True), absorbing=spec)
    text = str(e.value)
    assert f"above {STABLE_SEM_STRETCH:g}" in text
    alpha_min = float(re.search(r"pml_sem_alpha_hz >= ([0-9.]+) Hz", text).group(1))
    r_min = float(re.search(r"pml_reflection in \[([0-9.]+), 1\)", text).group(1))
    # d_0 = 3 Cp ln(1/R) / (2 L) at the 2 m layer: the closed forms of the two bounds
    d0 = 3 * 1275.0 * np.log(1 / 3e-2) / (2 * 2.0)
    assert alpha_min == pytest.approx(d0 / (2 * np.pi * STABLE_SEM_STRETCH), rel=2e-3)
    assert r_min == pytest.approx(np.exp(-2 * 2.0 * STABLE_SEM_STRETCH * 2 * np.pi * 20.0
                                         / (3 * 1275.0)), rel=2e-3)
    for ok in (AbsorbingSpec(kind="pml", thickness=2.0, pml_sem_alpha_hz=1.01 * alpha_min),
               AbsorbingSpec(kind="pml", thickness=2.0, pml_reflection=1.01 * r_min)):
        setup(_quarter(2), mat, SolverTable(symmetry_x0=True), absorbing=ok)


def test_the_default_alpha_removes_the_growing_mode_of_a_long_edge(monkeypatch):
    """A 60 m long quarter box (15 x 15 m section, 2.5 m elements, N = 2, 5 m PML on x_max,
    y_max, z_min; the bottom soil of the paper's layers, Cp 728, Cs 389 m/s), seeded with noise
    in every dof: with alpha = 10 Hz the edge where the y and z layers meet carries a mode that
    grows (measured: energy x 1e5 from step 1,000 to 2,000); with the default (20 Hz) the
    energy decays."""
    from vtts_jax.soil.solver import sem_setup as ssm
    from vtts_jax.soil.solver.explicit import State

    monkeypatch.setattr(ssm, "STABLE_SEM_STRETCH", np.inf)  # 10 Hz: d_0 / alpha = 12.2
    b = box_mesh(60.0, 15.0, 15.0, 2.5, y_min=0.0)
    m = ExtrudedMesh(b.section_nodes, b.section_quads, b.section_material, b.x_nodes,
                     b.material_names, symmetric_y0=True, node_sets=b.node_sets)
    sem = ExtrudedSem.from_extruded(m, 2)
    mat = MaterialTable.from_velocities(("soil",), [728.0], [389.0], [1900.0], [0.0])
    rng = np.random.default_rng(1)
    noise = rng.standard_normal(sem.field_shape)
    ratio = {}
    for name, keys in (("alpha 10 Hz", {"pml_sem_alpha_hz": 10.0}), ("default", {})):
        problem, info = setup(sem, mat, SolverTable(symmetry_x0=True),
                              absorbing=AbsorbingSpec(kind="pml", **keys))
        st = State(jnp.asarray(1e-6 * noise, info.dtype) * info.mask,
                   jnp.zeros(sem.field_shape, info.dtype), problem.zero_state().memory)
        advance = jax.jit(lambda s, n0, p=problem, a=info.arrays: jax.lax.scan(
            lambda c, k: (p.step(a, None, None, c, k)[0], None), s, n0 + jnp.arange(1000))[0])
        energies = []
        for chunk in range(2):
            st = advance(st, jnp.asarray(1000 * chunk))
            energies.append(_energy(info, st))
        ratio[name] = energies[1] / energies[0]
    assert ratio["alpha 10 Hz"] > 100.0, ratio
    assert ratio["default"] < 1.0, ratio


def _step_map_radius(problem, info):
    import jax.flatten_util

    flat, unravel = jax.flatten_util.ravel_pytree(problem.zero_state())

    def f(x):
        return jax.flatten_util.ravel_pytree(
            problem.step(info.arrays, None, None, unravel(x), jnp.asarray(0))[0])[0]

    ev = np.linalg.eigvals(np.asarray(jax.jit(jax.jacfwd(f))(flat)))
    osc = np.abs(np.angle(ev)) > 1e-6
    return float(np.abs(ev).max()), float(np.abs(ev[osc]).max())


@pytest.mark.slow  # 1-3 min each (dense eigenvalues of 5,000-7,000-unknown step maps)
@pytest.mark.parametrize(("order", "faces", "bare_grows"), [
    (3, ("x_max", "y_max"), True),
    (3, ("x_max", "y_max", "z_min"), False),
])
def test_one_step_map_of_the_order_n_pml_has_no_growing_mode(order, faces, bare_grows,
                                                             monkeypatch):
    """4 m quarter box of 2 m elements, a 2 m layer (R = 0.246, the d_0 of the default 5 m
    layer), float64: every oscillating eigenvalue of the step map decays with the default
    alpha (20 Hz) and with 10 Hz; the bare PML (no alpha) grows at the edge (measured +1.7e-2
    per step)."""
    from vtts_jax.soil.solver import sem_setup as ssm

    orig = ssm.sem_pml_geometry
    monkeypatch.setattr(ssm, "sem_pml_geometry", lambda s, spec, _f: orig(s, spec, faces))
    monkeypatch.setattr(ssm, "STABLE_SEM_STRETCH", np.inf)  # the 10 Hz and bare layers
    with jax.enable_x64(True):
        radius = {}
        for name, alpha in (("default", None), ("alpha 10 Hz", 10.0), ("bare", 0.0)):
            keys = {} if alpha is None else {"pml_sem_alpha_hz": alpha}
            spec = AbsorbingSpec(kind="pml", thickness=2.0, pml_reflection=0.246, **keys)
            problem, info = setup(_quarter(order), MAT, SolverTable(symmetry_x0=True),
                                  TimeTable(dtype="float64"), absorbing=spec)
            radius[name] = _step_map_radius(problem, info)
    for name in ("default", "alpha 10 Hz"):
        assert radius[name][0] <= 1.0 + 1e-9, radius
        assert radius[name][1] < 1.0 - 1e-4, radius
    if bare_grows:
        assert radius["bare"][1] > 1.0 + 1e-3, radius
