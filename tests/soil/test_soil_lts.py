"""Local time stepping (vtts_jax.soil.solver.lts): against the single-rate solver and against
physics.

The models are reduced tunnel models with the paper's layers, lining and base (the elements that
set the single-rate step); docs/soil_lts.md has the derivation these tests check.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vtts_jax.config import ConfigError, SimulationError
from vtts_jax.soil.boundary.absorbing import AbsorbingSpec
from vtts_jax.soil.solver.explicit import State
from vtts_jax.soil.solver.lts import chebyshev_parameters, quad_stable_steps
from vtts_jax.soil.solver.simulate import SoilSolver
from vtts_jax.soil.sources.loads import PointLoad, Ricker


@pytest.fixture(scope="module")
def short_tunnel(reduced_tunnel):
    """4 m long, no absorbing layer (the energy tests)."""
    return reduced_tunnel(4.0, absorbing=0.0)


def _undamped(mat):
    return dataclasses.replace(mat, damping_ratio=0.0 * mat.damping_ratio)


def test_chebyshev_parameters_reduce_to_the_leapfrog_lts_and_bound_the_filtered_operator():
    # cfl = 1: delta = 1, beta_nu = 1/2, kappa = 1 (Diaz & Grote's LTS-LF)
    assert chebyshev_parameters(5, 1.0) == (1.0, 0.5, 1.0)
    for p in (2, 3, 7, 16):
        delta, beta_nu, kappa = chebyshev_parameters(p, 0.9)
        omega = p * p / beta_nu
        x = np.linspace(0.0, omega * (1.0 + delta), 20001)  # x = dt^2 lambda, stable range
        t = np.cosh(p * np.arccosh(np.clip(delta - x / omega, 1.0, None)))
        inner = np.abs(delta - x / omega) <= 1.0
        t[inner] = np.cos(p * np.arccos(delta - x[inner] / omega))
        t_delta = math.cosh(p * math.acosh(delta))
        x_eff = 2.0 * (1.0 - t / t_delta)
        assert x_eff.max() <= 4.0 * 0.81 * (1 + 1e-9)  # the single-rate margin at cfl 0.9
        assert np.all(x_eff >= -1e-12)
        # consistent: x_eff = x + O(x^2)
        xs = 1e-5
        xs_eff = 2.0 * (1.0 - math.cosh(p * math.acosh(delta - xs / omega)) / t_delta)
        assert abs(xs_eff / xs - 1.0) < 1e-4
        assert abs(kappa - (1.0 + delta) * omega / (4.0 * p * p)) < 1e-12


def test_quad_stable_steps_is_the_single_rate_damped_bound():
    w, b = np.array([1e4, 3e4]), np.array([0.0, 1e-4])
    dt = quad_stable_steps(w, b)
    np.testing.assert_allclose(dt**2 * w**2 + 2 * b * w**2 * dt, 4.0)
    np.testing.assert_allclose(quad_stable_steps(w, 0.0, 3), 6.0 / w)


@pytest.fixture(scope="module")
def undamped_lts(short_tunnel):
    mesh, mat = short_tunnel
    with jax.enable_x64(True):
        s = SoilSolver(mesh, _undamped(mat), absorbing=AbsorbingSpec(enabled=False),
                       dtype=jnp.float64, time_stepping="lts")
    return s


def test_levels_come_from_the_mesh_and_are_listed(undamped_lts):
    s = undamped_lts
    lv = s.lts_levels
    assert lv is not None and lv.p > 1
    names = {s.mesh.material_names[m] for m in np.unique(s.mesh.section_material[lv.fine_quads])}
    assert {"lining", "base"} <= names
    r = lv.resolved()
    assert r["levels"][0]["elements"] + r["levels"][1]["elements"] == s.mesh.n_elements
    assert r["levels"][1]["dt"] == pytest.approx(s.dt / lv.p)
    assert s.dt > 3 * s.dt_stable


def test_the_filtered_operator_is_symmetric_and_within_the_stable_range(undamped_lts):
    """K_p = M G(M^-1 K .): symmetric (so the discrete energy below is conserved) and
    0 <= dt^2 lambda(M^-1 K_p) <= 4 cfl^2 (power iteration)."""
    s = undamped_lts
    with jax.enable_x64(True):
        sa, f, g = s.arrays, s.internal_force, s.lts

        @jax.jit
        def kp(x):
            return sa.mass[None] * g(sa.inv_mass * f(x, sa.ke), sa.ke, sa.inv_mass)

        rng = np.random.default_rng(0)
        x, y = (jnp.asarray(rng.standard_normal(s.mesh.field_shape)) * sa.mask for _ in "xy")
        a, b = float(jnp.vdot(x, kp(y))), float(jnp.vdot(y, kp(x)))
        assert abs(a - b) <= 1e-12 * abs(a)
        sq = sa.mask / jnp.sqrt(sa.mass[None])
        v = x
        for _ in range(300):
            w = sq * kp(sq * v)
            lam = float(jnp.vdot(v, w) / jnp.vdot(v, v))
            v = w / jnp.linalg.norm(w)
    assert 3.0 < s.dt**2 * lam <= 4.0 * 0.81 * (1 + 1e-6)


def _lts_energy(mass, u, v_minus, v_plus, dt):
    """1/2 v_-^T M v_+ + 1/2 u^T K_p u, with K_p u = M (v_- - v_+) / dt from the step itself."""
    return 0.5 * jnp.sum(mass[None] * v_minus * v_plus) + 0.5 * jnp.sum(
        u * mass[None] * (v_minus - v_plus)) / dt


def _energy_history(s, st, n_steps):
    step, sa, dt = s.step, s.arrays, s.dt

    @jax.jit
    def run(st):
        def body(c, n):
            new, _ = step(sa, c, n)
            return new, _lts_energy(sa.mass, c.u, c.v, new.v, dt)

        return jax.lax.scan(body, st, jnp.arange(n_steps))[1]

    return run(st)


def test_discrete_energy_is_conserved_undamped_and_decays_with_damping(short_tunnel):
    mesh, mat = short_tunnel
    n_steps = 10000
    out = {}
    with jax.enable_x64(True):
        for name, m in (("undamped", _undamped(mat)), ("damped", mat)):
            s = SoilSolver(mesh, m, absorbing=AbsorbingSpec(enabled=False), dtype=jnp.float64,
                           time_stepping="lts")
            assert s.lts is not None
            if name == "damped":
                # alpha M and beta K only: the same energy must fall
                assert float(jnp.max(s.arrays.damping)) > 0
            u0 = 1e-6 * np.random.default_rng(3).standard_normal(mesh.field_shape)
            st = State(jnp.asarray(u0) * s.mask, jnp.zeros(mesh.field_shape), None)
            out[name] = np.asarray(_energy_history(s, st, n_steps))
    e = out["undamped"]
    assert e.min() > 0
    assert np.abs(e / e[0] - 1.0).max() <= 1e-10
    d = out["damped"]
    # The lagged beta K v_{n-1/2} term is not dissipative step by step for the modes near the
    # step's bound (their velocity alternates in sign from step to step), and under LTS the fine
    # level's concrete carries beta K exactly there (setup.lts_fine_beta_keep): the energy falls
    # over every 50 steps, and rises in a single step by at most 1e-3 of itself (measured
    # 5.1e-4; with lts_fine_beta=False it falls at every step, 1e-4 of its start in 10,000 steps
    # against 1.2e-6 with it).
    assert d[-1] < 1e-5 * d[0]
    assert np.all(np.diff(d[::50]) < 0.0)
    assert np.max(np.diff(d) / d[:-1]) <= 1e-3


def test_solver_energy_is_the_schemes_own_energy(short_tunnel):
    """SoilSolver.energy with LTS weighs u by the filtered operator the step integrates: from
    rest, 1/2 u^T K_p u with K_p u = M (v_- - v_+) / dt of one step. For a noise field, whose
    grid-scale fine modes the filter slows down, the true K gives about twice as much."""
    mesh, mat = short_tunnel
    with jax.enable_x64(True):
        s = SoilSolver(mesh, _undamped(mat), absorbing=AbsorbingSpec(enabled=False),
                       dtype=jnp.float64, time_stepping="lts")
        u0 = 1e-6 * np.random.default_rng(5).standard_normal(mesh.field_shape)
        st = State(jnp.asarray(u0) * s.mask, jnp.zeros(mesh.field_shape), None)
        new, _ = jax.jit(s.step)(s.arrays, st, jnp.asarray(0, jnp.int32))
        exact = float(_lts_energy(s.arrays.mass, st.u, st.v, new.v, s.dt))
        true_k = 0.5 * float(jnp.sum(st.u * s.internal_force(st.u, s.arrays.ke)))
        assert s.energy(st) == pytest.approx(exact, rel=1e-10)
    assert 1.5 < true_k / exact < 3.0


@pytest.fixture(scope="module")
def reduced_paper_runs(reduced_tunnel):
    """The reduced paper case (14 m long half model, PML, 20 Hz Ricker on the track), float64:
    single rate, LTS at its own step and LTS at half of it. The LTS runs keep the single-rate
    model (the concrete stretched in the PML, no beta given back to the fine level's concrete),
    so that what differs is the time stepping alone: the LTS defaults change the model there
    (test_fine_concrete_gets_its_beta_back_within_the_substeps_bound, docs/soil_lts.md)."""
    mesh, mat = reduced_tunnel(14.0)
    track = mesh.section_nodes[mesh.node_sets["track"]]
    load = PointLoad(mesh, (7.0, 0.0, float(track[:, 1].max())), "z", Ricker(-1e4, 20.0))
    rec = np.array([[7.0, y, 0.0] for y in (0.0, 4.0, 8.0, 12.0)])
    out = {}
    with jax.enable_x64(True):
        for key, kw in (("single", {"time_stepping": "single"}),
                        ("lts", {"time_stepping": "lts"}), ("half", None)):
            if kw is None:
                kw = {"dt": 0.5 * out["lts"][1].dt, "time_stepping": "lts"}
            if kw["time_stepping"] == "lts":
                kw = {**kw, "lts_stretched_concrete": True, "lts_fine_beta": False}
            s = SoilSolver(mesh, mat, loads=load, receivers=rec,
                           absorbing=AbsorbingSpec(kind="pml"), dtype=jnp.float64, **kw)
            out[key] = (s.run(s.n_steps_for(0.3), progress=False), s)
    return out


def _rel_l2(ref, res):
    u = np.stack([np.stack([np.interp(ref.t, res.t, res.velocity[k, :, c]) for c in range(3)], -1)
                  for k in range(ref.velocity.shape[0])])
    return np.linalg.norm(u - ref.velocity) / np.linalg.norm(ref.velocity)


@pytest.mark.slow
def test_receivers_follow_the_single_rate_solver_and_converge_with_the_coarse_step(
    reduced_paper_runs,
):
    """The time stepping alone (the fixture keeps the single-rate model): LTS (p = 4, 4.3x the
    single-rate step) 0.54 % relative L2 of the receiver velocities, at half the coarse step
    0.18 % (measured): the coarse step's time error, falling about as dt^1.6."""
    r = reduced_paper_runs
    assert r["lts"][1].lts_levels.p > 1 and r["half"][1].lts_levels is not None
    assert r["lts"][1].dt > 4 * r["single"][1].dt
    e_lts, e_half = _rel_l2(r["single"][0], r["lts"][0]), _rel_l2(r["single"][0], r["half"][0])
    assert e_lts < 0.01
    assert e_half < e_lts


@pytest.mark.slow
def test_lts_is_stable_over_50000_coarse_steps_with_the_pml_and_a_control_above_grows(
        reduced_tunnel):
    mesh, mat = reduced_tunnel(14.0)
    s = SoilSolver(mesh, mat, absorbing=AbsorbingSpec(kind="pml"), dtype=jnp.float32,
                   time_stepping="lts")
    e = s.noise_energy_history(50000, chunk=5000, seed=1)
    assert np.all(np.isfinite(e)) and e[-1] < e[0] and e[-1] < 1e-3
    # control: the plain LTS-LF polynomial (cfl = 1 in the substeps: fine modes reach the
    # boundary dt^2 lambda = 4) grows from the same noise; the set-up's stability check would
    # refuse it (spectral radius 1.14 per step), so it is off for the control
    bare = SoilSolver(mesh, mat, absorbing=AbsorbingSpec(kind="pml"), dtype=jnp.float32,
                      cfl=0.9, time_stepping="lts", lts_substep_cfl=1.0, stability_check="off")
    assert bare.dt == s.dt  # the same levels and coarse step; only the polynomial differs
    e_bare = bare.noise_energy_history(20000, chunk=2000, seed=1)
    assert not np.all(np.isfinite(e_bare)) or e_bare[-1] > 1e3 * e_bare[0]
    # and the check, on, refuses it before any run
    with pytest.raises(SimulationError, match="a run would grow"):
        SoilSolver(mesh, mat, absorbing=AbsorbingSpec(kind="pml"), dtype=jnp.float32,
                   cfl=0.9, time_stepping="lts", lts_substep_cfl=1.0)


def test_fine_concrete_gets_its_beta_back_within_the_substeps_bound(short_tunnel):
    """Under LTS the fine level's concrete, which the single-rate policy leaves without beta K,
    gets its material's beta back as far as its substeps stay within their polynomial's bound:
    the split and its p are unchanged, the system arrays carry the beta, single rate does not."""
    mesh, mat = short_tunnel
    off = AbsorbingSpec(enabled=False)
    s = SoilSolver(mesh, mat, absorbing=off, time_stepping="lts", stability_check="off")
    plain = SoilSolver(mesh, mat, absorbing=off, time_stepping="lts", stability_check="off",
                       lts_fine_beta=False)
    single = SoilSolver(mesh, mat, absorbing=off, time_stepping="single")
    lv = s.lts_levels
    assert lv is not None and s.lts_fine_beta_q is not None
    assert (s.dt, lv.p) == (plain.dt, plain.lts_levels.p)
    np.testing.assert_array_equal(lv.fine_quads, plain.lts_levels.fine_quads)
    got = np.flatnonzero(s.lts_fine_beta_q > 0)
    assert np.all(np.isin(got, lv.fine_quads)) and np.all(plain.beta_keep[got] == 0.0)
    beta_material = s.bounds.beta_material_q[got]
    total = np.asarray(s.lts_beta_q)
    kappa = chebyshev_parameters(lv.p, 0.9)[2]
    fine = np.asarray(lv.fine_quads)
    bound = quad_stable_steps(s.bounds.omega_q[fine], total[fine], lv.p * math.sqrt(kappa))
    assert np.all(bound >= lv.dt * (1.0 - 1e-9))
    # the quads with room (not those that set p) get a large part of their beta back
    assert s.beta_keep[got].max() > 0.5
    np.testing.assert_allclose(np.asarray(s.arrays.beta_q), s.beta_keep * s.bounds.beta_material_q,
                               rtol=1e-5, atol=1e-12)
    np.testing.assert_allclose(total[got] - np.asarray(plain.lts_beta_q)[got],
                               s.lts_fine_beta_q[got] * beta_material, rtol=1e-9)
    np.testing.assert_array_equal(single.beta_keep, plain.beta_keep)
    info = s.time_stepping_info()["fine_beta"]
    assert info["elements"] == got.size * mesh.n_x_elements


def test_a_dt_above_the_single_rate_step_is_taken_with_substeps_or_refused(short_tunnel):
    mesh, mat = short_tunnel
    s1 = SoilSolver(mesh, mat, absorbing=AbsorbingSpec(enabled=False), time_stepping="single")
    with pytest.raises(ConfigError, match="time.dt"):
        SoilSolver(mesh, mat, absorbing=AbsorbingSpec(enabled=False), time_stepping="single",
                   dt=2 * s1.dt_stable)
    s2 = SoilSolver(mesh, mat, absorbing=AbsorbingSpec(enabled=False), dt=2 * s1.dt_stable,
                    time_stepping="lts")
    assert s2.lts_levels is not None and s2.lts_levels.p >= 2
    with pytest.raises(ConfigError, match="solver.time_stepping"):
        SoilSolver(mesh, mat, absorbing=AbsorbingSpec(enabled=False), time_stepping="multi")


def test_a_homogeneous_half_space_stays_single_rate():
    from vtts_jax.soil.fem.materials import MaterialTable
    from vtts_jax.soil.mesh.types import box_mesh

    mesh = box_mesh(6.0, 6.0, 6.0, 1.0)
    mat = MaterialTable.from_velocities(("soil",), [500.0], [250.0], [1900.0], [0.02])
    s = SoilSolver(mesh, mat, absorbing=AbsorbingSpec(enabled=False), time_stepping="lts")
    assert s.lts is None and s.dt == pytest.approx(0.9 * s.dt_stable)


@pytest.mark.slow
def test_gradient_through_lts_matches_central_differences(short_tunnel):
    mesh, mat = short_tunnel
    track = mesh.section_nodes[mesh.node_sets["track"]]
    load = PointLoad(mesh, (2.0, 0.0, float(track[:, 1].max())), "z", Ricker(-1e4, 40.0))
    with jax.enable_x64(True):
        s = SoilSolver(mesh, mat, loads=load, receivers=np.array([[2.0, 3.0, 0.0]]),
                       absorbing=AbsorbingSpec(enabled=False), dtype=jnp.float64,
                       time_stepping="lts")
        assert s.lts is not None
        n = 200

        e64 = jnp.asarray(np.asarray(s.materials.youngs_modulus), jnp.float64)

        def loss(scale):
            m = dataclasses.replace(s.materials, youngs_modulus=e64 * scale)
            return jnp.sum(s.records(m, n).velocity ** 2)

        g = float(jax.grad(loss)(jnp.asarray(1.0)))
        h = 1e-3
        fd = (float(loss(jnp.asarray(1.0 + h))) - float(loss(jnp.asarray(1.0 - h)))) / (2 * h)
    assert abs(g - fd) <= 1e-4 * abs(fd)
