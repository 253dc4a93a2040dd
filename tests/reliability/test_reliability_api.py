"""The Python API's argument and result checks: vtts_jax.track (speed within the rail's
max_speed, class 1..6, finite values; NaN/Inf forces stop the run) and the soil solver's NaN
check; valid inputs still work under jit/vmap (traced values are not checked)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import vtts_jax.track as vt
from vtts_jax.config import ConfigError, SimulationError
from vtts_jax.track import checks

SMALL = {"train": {"n_cars": 1}, "scenario": {"speed_kmh": 80.0, "track_class": 5},
         "simulation": {"duration": 2.0, "margin": 20.0, "stats_start": 0.05}}


@pytest.fixture(scope="module")
def model():
    return vt.build_model(vt.resolve(SMALL))


def keys(n):
    return jax.random.split(jax.random.PRNGKey(1), n)


@pytest.mark.parametrize(
    "speeds, classes, match",
    [
        # rail for 80 km/h over 2 s with 20 m of margin, 7.2 m of which must stay clear
        ([50.0, 120.0], [1, 6], r"speed\[1\] = 33.3333 m/s \(120 km/h\) is out of range: "
                                r"allowed \(0, 28.6\d*\] m/s \(103 km/h\)"),
        ([np.nan, 60.0], [1, 6], r"speed\[0\] = nan"),
        ([-10.0, 60.0], [1, 6], r"speed\[0\] = -2.7"),
        ([50.0, 60.0], [0, 6], r"track_class\[0\] = 0 is out of range: allowed integers 1..6"),
        ([50.0, 60.0], [1.0, 2.5], r"track_class\[1\] = 2.5"),
        ([50.0, 60.0], [3, 7], r"track_class\[1\] = 7"),
    ],
)
def test_simulate_batch_refuses_out_of_range_arguments(model, speeds, classes, match):
    with pytest.raises(ConfigError, match=match):
        vt.simulate_batch(model, jnp.asarray(speeds) / 3.6, jnp.asarray(classes), keys(2))


def test_speed_above_max_speed_but_within_the_margin_warns(model):
    with pytest.warns(UserWarning, match=r"speed\[1\] = 95 km/h is above the max_speed 80 km/h "
                                         r"the rail was sized for: the front wheel ends 11.7 m"):
        checks.check_arguments(model, np.array([50.0, 95.0]) / 3.6, np.array([1, 2]), "x")


def test_simulate_jit_and_chunked_check_scalars_and_shapes(model):
    with pytest.raises(ConfigError, match=r"simulate_jit: speed = inf"):
        vt.simulate_jit(model, np.inf, 3, jax.random.PRNGKey(0))
    with pytest.raises(ConfigError, match=r"simulate_chunked: track_class = 9"):
        vt.simulate_chunked(model, 20.0, 9, jax.random.PRNGKey(0))
    with pytest.raises(ConfigError, match="1-D arrays of one length"):
        vt.simulate_batch(model, jnp.array([10.0, 20.0]), jnp.array([1, 2, 3]), keys(2))
    assert isinstance(ConfigError("x"), ValueError)  # API users may catch ValueError


def test_valid_inputs_still_work_traced_under_vmap(model):
    """Inside a user's vmap the values are tracers: not checked, the result says `finite`."""
    f = jax.vmap(lambda v, c, k: vt.simulate_jit(model, v, c, k)["finite"])
    ok = f(jnp.array([50.0, 80.0]) / 3.6, jnp.array([1, 6]), keys(2))
    assert ok.shape == (2,) and bool(ok.all())


def test_nan_force_stops_the_run_naming_time_and_wheel():
    """Zhai's explicit method above its stability limit (the check skipped) diverges."""
    cfg = vt.resolve({**SMALL, "simulation": {**SMALL["simulation"], "method": "zhai",
                                              "dt": 2e-4, "duration": 0.2}})
    unstable = vt.build_model(cfg, check_stability=False)
    with pytest.raises(SimulationError,
                       match=r"wheel-rail force became (nan|inf|-inf) at t = [0-9.e-]+ s, wheel "
                             r"\d \(car 1"):
        vt.simulate_chunked(unstable, 80 / 3.6, 5, jax.random.PRNGKey(0), n_chunks=4)


def test_check_result_names_the_batch_entry(model):
    wf = np.full((3, 4, 11), 6.4e4, np.float32)
    wf[2, 3, 7] = np.nan
    out = {"finite": np.isfinite(wf).all(axis=(1, 2)), "wheel_force": wf,
           "t": np.tile(np.arange(11) * 1e-3, (3, 1))}
    with pytest.raises(SimulationError, match=r"\(batch entry 2\): the wheel-rail force became "
                                              r"nan at t = 0.007 s, wheel 4 \(car 1, wheel 4"):
        checks.check_result(model, out, "simulate_batch")
    out["finite"] = np.ones(3, bool)
    assert checks.check_result(model, out) is out


def test_newmark_step_coarser_than_converged_warns_by_how_much():
    with pytest.warns(UserWarning, match=r"simulation.dt = 0.01 s is 20x the converged"):
        vt.resolve({"simulation": {"dt": 0.01, "output_interval": 0.01, "duration": 1.0,
                                   "stats_start": 0.1}})


def test_soil_nan_stops_the_run_naming_time_and_place():
    from vtts_jax.soil.boundary.absorbing import AbsorbingSpec
    from vtts_jax.soil.fem.materials import MaterialTable
    from vtts_jax.soil.mesh.types import box_mesh
    from vtts_jax.soil.solver.simulate import SoilSolver
    from vtts_jax.soil.sources.loads import PointLoad, Ricker

    mesh = box_mesh(4.0, 4.0, 3.0, 1.0)
    mat = MaterialTable.from_dicts({"soil": {"density": 1800.0, "youngs_modulus": 100e6,
                                             "poisson_ratio": 0.3, "damping_ratio": 0.02}})
    solver = SoilSolver(mesh, mat, loads=PointLoad(mesh, (2.0, 0.0, 0.0), "z", Ricker(-1e3, 40.0)),
                        receivers=np.array([[2.0, 1.0, 0.0]]), receiver_names=["R1"],
                        absorbing=AbsorbingSpec(enabled=False), dt=1e-4, chunk_steps=20)
    state = solver.zero_state()
    u = np.zeros(state.u.shape, np.float32)
    u[2, 3, 1] = np.nan  # a corrupted value in the field, away from the receiver
    state = state.__class__(u=jnp.asarray(u), v=state.v, memory=state.memory)
    with pytest.raises(SimulationError, match=r"became NaN/Inf at t = .* s \(step \d+\) at "
                                              r"receiver .R1.*e.g. at the node \(x, y, z\)"):
        solver.run(100, state=state, progress=False)
