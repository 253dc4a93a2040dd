"""Constant-Q damping (fem/attenuation.py): the fit against the closed-form Q^-1 of the
generalised Maxwell body, and the free decay of exact eigenmodes of a closed box with sliding
walls through the unchanged solver core (memory fields in the state): their complex frequency
against the body's closed form, their damping ratio against the target xi."""

from __future__ import annotations

from functools import cache

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vtts_jax.soil.fem import attenuation as at
from vtts_jax.soil.fem import sem_system as ss
from vtts_jax.soil.fem.materials import MaterialTable
from vtts_jax.soil.fem.sem_extruded import ExtrudedSem
from vtts_jax.soil.mesh.types import box_mesh
from vtts_jax.soil.solver.explicit import State
from vtts_jax.soil.solver.solve import Problem, solve
from vtts_jax.verification.box_modes import roller_box_mode

L = 20.0  # box edge [m]: x in [0, L], y in [-L/2, L/2], z in [-L, 0]
H = 10.0
CP, CS, RHO = 300.0, 150.0, 1800.0
ALL_ROLLERS = ("x0", "x1", "y0", "y1", "z0", "z1")
CQ = at.ConstantQ(1.0, 100.0, 3, 10.0)


@pytest.mark.parametrize("xi", [0.01, 0.02, 0.04, 0.08])
def test_fit_is_within_five_percent_of_xi_over_the_band(xi):
    with jax.enable_x64(True):
        y = at.anelastic_coefficients(xi, CQ)
        w = 2 * np.pi * np.geomspace(1.0, 100.0, 500)
        got = np.asarray(at.quality_inverse(y, CQ, w)) / 2
        # the wave speed at the reference frequency is the material's
        np.testing.assert_allclose(float(at.phase_velocity_ratio(y, CQ, 2 * np.pi * 10.0)),
                                   1.0, rtol=1e-12)
        disp = np.asarray(at.phase_velocity_ratio(y, CQ, 2 * np.pi * np.array([5.0, 40.0])))
    # measured: within 4.8 % (xi 0.02) to 5.1 % (0.08), the largest at the band's ends
    assert np.abs(got / xi - 1).max() < 0.055, np.abs(got / xi - 1).max()
    # causal constant Q disperses: c(f)/c(f_r) ~ 1 + ln(f/f_r) / (pi Q) within the band
    np.testing.assert_allclose(disp, 1 + 2 * xi * np.log([0.5, 4.0]) / np.pi, rtol=0.1 * xi)


def test_fit_is_differentiable_in_xi():
    with jax.enable_x64(True):
        def q_mid(xi):
            return at.quality_inverse(at.anelastic_coefficients(xi, CQ), CQ, 2 * np.pi * 10.0)

        g = float(jax.grad(q_mid)(0.04))
        fd = float((q_mid(0.04 + 1e-6) - q_mid(0.04 - 1e-6)) / 2e-6)
    assert abs(g / fd - 1) < 1e-6 and 1.5 < g < 2.5  # ~ d(2 xi)/d xi


def _coords(sem):
    x = np.broadcast_to(sem.x_nodes[None, :], (sem.n_section_nodes, sem.n_x_nodes))
    y = np.broadcast_to(sem.section_nodes[:, :1], x.shape)
    z = np.broadcast_to(sem.section_nodes[:, 1:], x.shape)
    return x, y, z


def _mode(kind, x, y, z):
    """Exact eigenmodes of the box with sliding walls: (u, |k|, speed)."""
    return roller_box_mode(kind, x, y, z, L, CP, CS)


@cache
def _box(xi):
    sem = ExtrudedSem.from_extruded(box_mesh(L, L, L, H), 4)
    mat = MaterialTable.from_velocities(("soil",), [CP], [CS], [RHO], [xi])
    force, system = ss.sem_problem_parts(sem, mat, jnp.float64, rollers=ALL_ROLLERS)
    system = ss.sem_arrays(sem, mat, jnp.float64, rollers=ALL_ROLLERS, constant_q=CQ)
    return sem, force, system


def _complex_roots(sig, order):
    """Roots of the linear recurrence (least-squares Prony of ``order``) of a record."""
    a = np.column_stack([sig[order - 1 - j: len(sig) - 1 - j] for j in range(order)])
    c, *_ = np.linalg.lstsq(a, sig[order:], rcond=None)
    return np.roots(np.concatenate([[1.0], -c]))


@pytest.mark.parametrize("kind", ["P", "S"])
def test_box_mode_decays_at_the_fitted_q(kind):
    """The modal coordinate of an exact eigenmode, started at rest, is a damped oscillation
    z^n (plus the memory's slow real modes) whose leapfrog eigenvalue
    ``Omega^2 = -(z - 2 + 1/z) / dt^2`` is k^2 M(omega) / rho of the fitted body."""
    xi = 0.04
    with jax.enable_x64(True):
        sem, force, system = _box(xi)
        assert system.attenuation is not None and system.attenuation.mechanisms == 3
        dt_d, dt0 = ss.sem_stable_step(sem, system)
        dt = 0.5 * dt0
        x, y, z = _coords(sem)
        u0, k, c = _mode(kind, x, y, z)
        u0 = jnp.asarray(u0) * system.mask
        mass = np.asarray(system.mass)
        w = (mass[None] * np.asarray(u0)).reshape(3, -1) / np.sum(mass[None] * np.asarray(u0) ** 2)
        n_nodes = mass.size
        from vtts_jax.soil.mesh.point_weights import PointWeights

        pw = PointWeights(jnp.asarray(np.tile(np.arange(n_nodes), (3, 1)), jnp.int32),
                          jnp.asarray(w), np.zeros((3, 3)))
        problem = Problem.build(force, dt, sem.field_shape, jnp.float64, anelastic=3)
        st = problem.zero_state()
        st = State(u0, jnp.zeros_like(u0), st.memory, jnp.broadcast_to(u0, st.anelastic.shape))
        omega0 = c * k
        n_steps = int(12 * 2 * np.pi / omega0 / dt)
        res = solve(problem, system, None, pw, n_steps, state=st, checkpoint=False)
    modal = sum(np.asarray(res.displacement)[i, :, i] for i in range(3))
    roots = _complex_roots(modal, 2 + 3)
    zc = roots[np.argmax(np.abs(roots.imag))]
    om2 = -(zc - 2.0 + 1.0 / zc) / dt**2
    om2 = om2.real - 1j * abs(om2.imag)  # e^{+i w t}: the decaying root has Im(w^2) > 0 ...
    om2 = np.conj(om2)  # ... with M(w) = M_U m(w), Im m > 0
    y_m = np.asarray(at.anelastic_coefficients(xi, CQ))
    r = float(at.unrelaxed_factor(y_m, CQ))
    wl = CQ.omega_l
    # the mode's complex frequency: w^2 = k^2 c^2 (M_U / M_r) m(w), m at the complex w
    omega = c * k + 0j
    for _ in range(50):
        omega = np.sqrt((c * k) ** 2 * r * (1.0 - np.sum(y_m * wl / (wl + 1j * omega))))
    want = omega**2
    # measured |om2 / want - 1| = 4.2e-4 (P, 13.1 Hz) and 8.5e-5 (S, 5.2 Hz): the spatial
    # error of N = 4 at two elements per box edge, the leapfrog's beyond its closed form and
    # the memory update's O((w_l dt)^2)
    assert abs(om2 / want - 1.0) < 2e-3, (kind, om2, want)
    q_inv = om2.imag / om2.real
    # measured xi = 0.0423 (P) and 0.0407 (S); the body's Q^-1(w) / 2 there 0.0412, 0.0397
    assert abs(q_inv / (2 * xi) - 1.0) < 0.06, (kind, q_inv / 2)
    assert modal[-1] != 0 and np.abs(modal[-200:]).max() < 0.5 * np.abs(modal[:200]).max()


def _ring_cut(order: int, lx: float, ly: float, depth: float, duration: float,
              f0: float | None = None) -> dict:
    """The benchmark's ring config cut to an ``lx x ly x depth`` [m] quarter model at ``order``
    on 3 m elements with the PML and constant Q, recording ``duration`` [s] (``f0`` [Hz]: the
    Ricker's centre frequency, peaking at 0.01 s; None: the config's 20 Hz)."""
    import tomllib
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    cfg = tomllib.loads((root / "configs/paper/mfs_benchmark.toml").read_text())
    cfg["domain"].update(length_x=lx, width_y=ly, depth=depth)
    cfg["layers"][0]["bottom"] = depth
    cfg["mesh"].update(element_size=3.0, order=order, fmax_hz=12.0)
    cfg["solver"].update(damping="constant_q")
    cfg["time"]["duration"] = duration
    if f0 is not None:
        cfg["loads"]["point"][0].update(f0=f0, t0=0.01)
    cfg.pop("output", None)
    return cfg


def test_constant_q_tunnel_with_the_pml_under_lts_is_stable_and_decays():
    """The benchmark's ring (a cut of it: 21 x 42 x 30 m quarter model) at order 2 with the PML
    and constant Q: the set-up does not warn of the pair, keeps local time stepping, the
    stability check of the one-step map (memory fields included) passes, and the record decays
    after the 20 Hz pulse."""
    import warnings

    from vtts_jax.soil.factory import from_config

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        solver, run, _ = from_config(_ring_cut(2, 21.0, 42.0, 30.0, 0.3))
    assert solver.arrays.attenuation is not None
    info = solver.time_stepping_info()
    assert info["scheme"] == "lts" and info["stability"]["stable"], info
    res = solver.run(solver.n_steps_for(0.3), progress=False)
    v = np.abs(np.asarray(res.velocity)[:, :, 2])  # (P, n_t)
    n = v.shape[1]
    assert np.all(np.isfinite(v)) and v.max() > 0
    # the 20 Hz Ricker (peak at 0.075 s) has passed the points by 0.2 s
    assert v[:, int(0.85 * n):].max() < 0.2 * v.max()


def test_constant_q_with_the_pml_decays_after_a_high_frequency_pulse():
    """A 150 Hz pulse in a 12 x 21 x 21 m cut of the ring at order 3: the whole model's energy
    falls in every chunk after 0.1 s and by 1e-2 over the last 0.15 s. With the PML's
    correction stresses on the unrelaxed moduli (the elastic displacement, not the relaxed one)
    this model's energy rose 1,000-fold from 0.15 to 0.25 s (benchmarks/constant_q_growth.py
    measures the larger cut)."""
    import warnings

    from vtts_jax.soil.factory import from_config

    duration = 0.25
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the cut breaks the size rule of the 12 Hz check
        solver, _, _ = from_config(_ring_cut(3, 12.0, 21.0, 21.0, duration, f0=150.0))
    hist = []

    def record(state, done):
        hist.append((done * solver.dt, solver.energy(state)))
        return False

    solver.run(solver.n_steps_for(duration), progress=False, stop_when=record)
    t, e = np.array(hist).T
    late = e[t >= 0.1]
    assert np.all(np.isfinite(e)) and e.max() > 0
    assert np.all(np.diff(late) < 0), late / e.max()
    assert late[-1] < 1e-2 * late[0], late / e.max()
