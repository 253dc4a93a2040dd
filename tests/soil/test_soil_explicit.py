"""Explicit stepping: stable step and its refusal, chunking, interruption, masks, snapshots."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vtts_jax.config import ConfigError
from vtts_jax.soil.boundary.absorbing import AbsorbingSpec
from vtts_jax.soil.fem.materials import MaterialTable, rayleigh_coefficients
from vtts_jax.soil.fem.operator import power_iteration_omega_max
from vtts_jax.soil.mesh.types import ExtrudedMesh, box_mesh
from vtts_jax.soil.solver.explicit import State
from vtts_jax.soil.solver.simulate import SoilSolver
from vtts_jax.soil.sources.loads import PointLoad, Ricker

NO_ABS = AbsorbingSpec(enabled=False)


def soil(xi=0.02, dtype=None):
    return MaterialTable.from_velocities(("soil",), [500.0], [250.0], [1900.0], [xi], dtype=dtype)


_MESH = box_mesh(8.0, 8.0, 6.0, 1.0)


def small_mesh():
    return _MESH  # one object: solvers on it share the compiled system function


def test_dt_above_the_stable_limit_is_refused():
    mesh = small_mesh()
    ref = SoilSolver(mesh, soil())
    with pytest.raises(ConfigError, match=r"'time\.dt' = .* above the stable limit") as exc:
        SoilSolver(mesh, soil(), dt=1.01 * ref.dt_stable)
    assert f"{ref.dt_stable:.6g}" in str(exc.value)
    SoilSolver(mesh, soil(), dt=0.99 * ref.dt_stable)  # accepted
    with pytest.raises(ConfigError, match="time.dt"):
        SoilSolver(mesh, soil(), dt=-1e-4)


def test_damped_stable_step_matches_the_modal_formula():
    # Rayleigh only (no absorbing layer): alpha M is centred (it does not enter) and beta K
    # lagged, so the bisection must reproduce the root of w^2 dt^2 + 2 beta w^2 dt = 4,
    # w = 2/dt0.
    mesh = small_mesh()
    for xi in (0.02, 0.2):
        s = SoilSolver(mesh, soil(xi), absorbing=NO_ABS, stiffness_damping="all")
        _, beta = (float(v) for v in rayleigh_coefficients(xi, 5.0, 40.0))
        w = 2.0 / s.dt_undamped
        a, b = w**2, 2.0 * beta * w**2
        want = (-b + np.sqrt(b * b + 16.0 * a)) / (2.0 * a)
        assert s.dt_stable == pytest.approx(want, rel=1e-9)
        assert s.dt_stable < s.dt_undamped
    # "auto" keeps beta K only where it damps the highest element frequency by <= 25 %
    s = SoilSolver(mesh, soil(0.2), absorbing=NO_ABS)
    assert s.stiffness_xi_at_omega_max["soil"] > 0.25 and np.all(s.beta_keep == 0.0)
    assert s.stiffness_damping_fraction["soil"] == 0.0
    assert np.all(SoilSolver(mesh, soil(0.02), absorbing=NO_ABS).beta_keep == 1.0)
    # an array of per-quad fractions is applied as given, and the step accounts for it
    half = np.full(mesh.n_section_quads, 0.5)
    s = SoilSolver(mesh, soil(0.2), absorbing=NO_ABS, stiffness_damping=half)
    _, beta = (float(v) for v in rayleigh_coefficients(0.2, 5.0, 40.0))
    w = 2.0 / s.dt_undamped
    a, b = w**2, 2.0 * 0.5 * beta * w**2
    assert np.all(s.beta_keep == 0.5)
    assert s.dt_stable == pytest.approx((-b + np.sqrt(b * b + 16.0 * a)) / (2.0 * a), rel=1e-9)
    for bad in (np.full(mesh.n_section_quads, 1.5), np.ones(3)):
        with pytest.raises(ValueError, match="one fraction in \\[0, 1\\] per section quad"):
            SoilSolver(mesh, soil(0.2), absorbing=NO_ABS, stiffness_damping=bad)


def _blow_up_ratio(solver, sys, dt_run, n_steps, seed=0):
    """max |u| after n_steps / max |u| at the start, free vibration from a random state."""
    u0 = jax.random.normal(jax.random.PRNGKey(seed), solver.mesh.field_shape) * 1e-6
    from vtts_jax.soil.solver.explicit import make_step

    step = make_step(solver.internal_force, dt_run, None, None)

    @jax.jit
    def run(sys, s):  # sys as an argument: closed-over arrays would be folded as constants
        return jax.lax.scan(lambda c, n: (step(sys, c, n)[0], None), s, jnp.arange(n_steps))[0]

    out = run(sys, State(u0 * sys.mask, jnp.zeros_like(u0)))
    return float(jnp.max(jnp.abs(out.u)) / jnp.max(jnp.abs(u0)))


def test_stability_limit_is_sharp_with_strong_stiffness_damping():
    with jax.enable_x64(True):
        mesh = small_mesh()
        mat = soil(0.3, jnp.float64)
        s = SoilSolver(mesh, mat, absorbing=NO_ABS, dtype=jnp.float64, stiffness_damping="all")
        sys = s.arrays
        # true highest frequency (power iteration) and the true damped limit for it
        w = power_iteration_omega_max(mesh, sys.ke, sys.mass, n_iter=2000)
        _, beta = (float(v) for v in rayleigh_coefficients(0.3, 5.0, 40.0))
        a, b = w**2, 2.0 * beta * w**2  # centred alpha M drops out of the limit
        dt_true = (-b + np.sqrt(b * b + 16.0 * a)) / (2.0 * a)
        assert s.dt_stable <= dt_true * (1 + 1e-6)  # the setup's step is on the safe side
        assert _blow_up_ratio(s, sys, s.dt_stable, 3000) < 10.0
        assert _blow_up_ratio(s, sys, 1.05 * dt_true, 3000) > 1e3


def test_absorbing_layer_run_at_auto_dt_is_stable():
    mesh = small_mesh()
    spec = AbsorbingSpec(thickness=3.0)
    s = SoilSolver(mesh, soil(), absorbing=spec, cfl=0.99)
    assert s.dt_stable < s.dt_undamped
    assert _blow_up_ratio(s, s.arrays, s.dt, 2000) < 10.0


@functools.cache
def _solver(chunk_steps):
    mesh = small_mesh()
    ld = PointLoad(mesh, (4.0, 0.0, 0.0), "z", Ricker(-1e4, 30.0))
    rec = np.array([[4.0, 2.0, 0.0], [4.0, 3.5, -1.0], [6.5, 1.0, 0.0]])
    return SoilSolver(mesh, soil(), loads=ld, receivers=rec, chunk_steps=chunk_steps)


def test_chunked_run_equals_one_long_scan(tmp_path):
    s = _solver(37)
    n = 150  # not a multiple of the chunk
    res = s.run(n, progress=False, out_dir=tmp_path)
    long = jax.jit(lambda m: s.records(m, n, chunk_steps=n, checkpoint=False))(s.materials)
    np.testing.assert_allclose(
        res.displacement, np.asarray(long.displacement),
        rtol=1e-5, atol=1e-6 * np.abs(res.displacement).max(),
    )
    assert res.displacement.shape == (3, n, 3) and res.complete
    assert np.abs(res.displacement).max() > 0
    data = np.load(tmp_path / "receivers.npz")
    assert data["t"].shape == (n,) and bool(data["complete"])


def test_interrupted_run_keeps_the_partial_record(tmp_path):
    s = _solver(20)

    def stop(info):
        if info["chunk"] == 1:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        s.run(100, progress=False, out_dir=tmp_path, callback=stop)
    data = np.load(tmp_path / "receivers.npz")
    assert int(data["steps_done"]) == 40 and not bool(data["complete"])
    assert data["displacement"].shape == (3, 40, 3) and data["t"].shape == (40,)
    # what was written equals the first 40 steps of a full run
    full = s.run(100, progress=False)
    np.testing.assert_allclose(data["displacement"], full.displacement[:, :40], rtol=1e-6)


def test_half_model_with_symmetry_mask_equals_full_model():
    # the load on the symmetry plane y = 0 carries half the full load in the half model
    full = box_mesh(8.0, 8.0, 6.0, 1.0)
    half_ = box_mesh(8.0, 4.0, 6.0, 1.0, y_min=0.0)
    half = ExtrudedMesh(
        half_.section_nodes, half_.section_quads, half_.section_material, half_.x_nodes,
        half_.material_names, symmetric_y0=True, node_sets=half_.node_sets,
    )
    rec = np.array([[4.0, 0.0, 0.0], [4.0, 2.5, -1.0], [6.0, 3.0, 0.0]])
    kw = dict(receivers=rec, absorbing=AbsorbingSpec(thickness=2.0), dt=2e-4)
    a = SoilSolver(full, soil(), loads=PointLoad(full, (4, 0, 0), "z", Ricker(-1e4, 30.0)), **kw)
    b = SoilSolver(half, soil(), loads=PointLoad(half, (4, 0, 0), "z", Ricker(-5e3, 30.0)), **kw)
    ra, rb = a.run(200, progress=False), b.run(200, progress=False)
    scale = np.abs(ra.displacement).max()
    np.testing.assert_allclose(rb.displacement, ra.displacement, atol=2e-5 * scale)
    assert np.all(rb.displacement[0, :, 1] == 0.0)  # u_y = 0 on the symmetry plane


def test_symmetry_x0_mask_and_snapshots():
    mesh = small_mesh()
    s = SoilSolver(
        mesh, soil(), loads=PointLoad(mesh, (0.0, 0.0, 0.0), "z", Ricker(-1e4, 30.0)),
        receivers=np.array([[0.0, 1.0, 0.0], [2.0, 1.0, 0.0]]), symmetry_x0=True,
        chunk_steps=40, snapshot_every=10,
    )
    res = s.run(100, progress=False)
    assert np.all(res.displacement[0, :, 0] == 0.0)
    assert np.abs(res.displacement[1, :, 0]).max() > 0
    snap = res.snapshots
    assert snap["u"].shape == (10, 3, mesh.node_sets["surface"].size, mesh.n_x_nodes)
    # receiver 1 sits on surface node (x = 2, y = 1): the snapshot there equals its record
    j = int(np.flatnonzero(np.isclose(snap["section_nodes"][:, 0], 1.0))[0])
    np.testing.assert_allclose(
        snap["u"][:, :, j, 2], res.displacement[1, ::10, :], rtol=1e-5, atol=1e-12
    )


def test_centred_diagonal_damping_does_not_limit_the_step():
    # a diagonal damping with g = dt c / (2 m) = 5 at every free dof: lagged (v_{n-1/2}) it
    # would amplify the velocity by |1 - 2 g| = 9 per step; centred, the undamped step holds and
    # the motion decays
    mesh = small_mesh()
    s = SoilSolver(mesh, soil(), absorbing=NO_ABS, stiffness_damping="none")
    assert s.dt_stable == s.dt_undamped
    sys = s.arrays
    c = 10.0 * sys.mass[None] / s.dt * sys.mask
    strong = type(sys)(sys.ke, sys.beta_q, sys.beta, sys.inv_mass, c, sys.mass, sys.mask,
                       sys.boundary)
    assert _blow_up_ratio(s, strong, s.dt, 500) < 1.0
