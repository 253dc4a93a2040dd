"""Coupled vehicle-track runs on small models: statics, mean load, end effects, Newmark vs
Zhai, vmap vs loop, gradients vs finite differences, trends over an ensemble."""

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vtts_jax.track import config as tc
from vtts_jax.track import runners
from vtts_jax.track import simulate as sm
from vtts_jax.track.factory import build_model

P0 = (39540 + 2 * 3520 + 4 * 1539) / 8 * 9.81


def small(sim=None, scenario=None, **tables):
    """A 1-car model, short rail and run (SI; speed in km/h)."""
    user = {"train": {"n_cars": 1}, "scenario": {"speed_kmh": 60.0, "track_class": 1},
            "simulation": {"duration": 1.0, "margin": 20.0, "stats_start": 0.3}}
    user["simulation"].update(sim or {})
    user["scenario"].update(scenario or {})
    user.update(tables)
    cfg = tc.resolve(user)
    return cfg, build_model(cfg)


def run(model, cfg, key=0):
    speed, cls, _ = tc.scenario(cfg)
    return runners.simulate_jit(model, speed, cls, jax.random.PRNGKey(key))


def test_static_equilibrium_without_irregularity():
    """No irregularity, (nearly) standing train: every wheel carries P0, the fasteners pass the
    whole train weight to the base, and nothing moves."""
    with jax.enable_x64(True):
        cfg, model = small(sim={"precision": "float64", "duration": 0.05, "stats_start": 0.0},
                           scenario={"speed_kmh": 1e-3}, irregularity={"k": 1e-30})
        out = run(model, cfg)
        wf = np.asarray(out["wheel_force"])
        assert float(out["static_wheel_load"]) == pytest.approx(P0, rel=1e-12)
        np.testing.assert_allclose(wf, P0, rtol=1e-4)
        ff = np.asarray(out["fastener_force"])
        np.testing.assert_allclose(ff.sum(axis=0), 4 * P0, rtol=1e-6)


def test_mean_force_equals_static_load():
    """Issue 2: the mean wheel-rail force equals the static wheel load within 0.5 %."""
    cfg, model = small(sim={"duration": 3.0, "stats_start": 0.5},
                       scenario={"speed_kmh": 80.0, "track_class": 1})
    out = run(model, cfg)
    mean = np.asarray(out["mean"])
    assert np.all(np.abs(mean / P0 - 1) < 5e-3), mean
    # and it is a dynamic run: class 1 at 80 km/h moves the force by several kN
    assert np.all(np.asarray(out["std"]) > 2e3)


@pytest.mark.slow
def test_no_end_effects_margin_independence():
    """The rail is fixed in space and longer than the run: lengthening the margins at both
    ends (by whole fastener spans, so the wheels pass the supports at the same phase) leaves
    the forces unchanged to < 1e-3 of the dynamic force at the default 30 m, and the small
    remainder (bending waves of the start-up transient reflected at the rail ends) shrinks
    as the margin grows. No irregularity here, because the generated profile depends on the
    grid length: the excitation is the passing of the discrete supports plus the start-up."""
    with jax.enable_x64(True):
        outs = {}
        for margin in (15.0, 30.0, 60.0):
            cfg, model = small(sim={"precision": "float64", "margin": margin, "duration": 1.0},
                               scenario={"speed_kmh": 80.0}, irregularity={"k": 1e-30})
            outs[margin] = run(model, cfg)
        ref = np.asarray(outs[60.0]["wheel_force"])
        dyn = np.max(np.abs(ref - P0))
        assert dyn > 100.0  # there is something to compare
        err = {m: np.max(np.abs(np.asarray(outs[m]["wheel_force"]) - ref)) / dyn
               for m in (15.0, 30.0)}
        assert err[30.0] < 1e-3 and err[30.0] < 0.5 * err[15.0], err
        # fastener forces at the same physical supports (shifted by 30 m = 50 supports)
        fa = np.asarray(outs[30.0]["fastener_force"])
        fb = np.asarray(outs[60.0]["fastener_force"])
        np.testing.assert_allclose(fb[50:50 + fa.shape[0]], fa, atol=1e-3 * np.abs(fa).max())


@pytest.mark.slow
def test_newmark_and_zhai_agree():
    """Both integrators on the same (lumped-mass) model at dt = 5e-5 s: wheel forces agree to
    2 % of the dynamic force range; the Newmark default (consistent mass, dt = 5e-4 s) agrees
    with them in the summary statistics to 2 % of the dynamic amplitude."""
    with jax.enable_x64(True):
        res = {}
        for name, sim in {
            "zhai": {"method": "zhai", "dt": 5e-5},
            "newmark_lumped": {"method": "newmark", "dt": 5e-5, "rail_mass": "lumped"},
            "newmark": {"method": "newmark", "dt": 5e-4},
        }.items():
            sim.update({"precision": "float64", "duration": 1.0, "stats_start": 0.3})
            cfg, model = small(sim=sim, scenario={"speed_kmh": 70.0, "track_class": 1})
            res[name] = run(model, cfg)
        z = np.asarray(res["zhai"]["wheel_force"])
        nl = np.asarray(res["newmark_lumped"]["wheel_force"])
        span = z[:, 300:].max() - z[:, 300:].min()
        assert np.max(np.abs(z[:, 300:] - nl[:, 300:])) < 0.02 * span
        for k in ("max", "min"):
            dz = np.asarray(res["zhai"][k]) - P0
            dn = np.asarray(res["newmark"][k]) - P0
            assert np.max(np.abs(dz - dn)) < 0.02 * np.max(np.abs(dz)), k


def test_vmap_equals_python_loop():
    # float64: in float32 the two compiled programs round differently and the undamped
    # high-frequency rail modes carry the difference (~1e-4 of the force) along
    with jax.enable_x64(True):
        _vmap_vs_loop()


def _vmap_vs_loop():
    cfg, model = small(sim={"duration": 0.6, "stats_start": 0.2, "precision": "float64"})
    speeds = jnp.array([40.0, 60.0, 80.0]) / 3.6
    classes = jnp.array([1, 4, 6])
    keys = jax.random.split(jax.random.PRNGKey(3), 3)
    batch = runners.simulate_batch(model, speeds, classes, keys)
    for i in range(3):
        one = runners.simulate_jit(model, speeds[i], classes[i], keys[i])
        for k in ("wheel_force", "fastener_force", "max", "min", "mean", "std"):
            np.testing.assert_allclose(np.asarray(batch[k][i]), np.asarray(one[k]),
                                       rtol=1e-9, atol=1e-6, err_msg=k)


@pytest.mark.slow
def test_chunked_equals_single_call():
    with jax.enable_x64(True):
        cfg, model = small(sim={"duration": 0.4, "stats_start": 0.1, "precision": "float64"})
        speed, cls, _ = tc.scenario(cfg)
        a = runners.simulate_jit(model, speed, cls, jax.random.PRNGKey(0))
        b = runners.simulate_chunked(model, speed, cls, jax.random.PRNGKey(0), n_chunks=3)
        for k in ("wheel_force", "fastener_force", "max", "std"):
            np.testing.assert_allclose(np.asarray(a[k]), np.asarray(b[k]), rtol=1e-9,
                                       atol=1e-6)


@pytest.mark.slow
def test_jacobi_contact_solve_equals_direct():
    with jax.enable_x64(True):
        cfg, model = small(sim={"duration": 0.4, "stats_start": 0.1, "precision": "float64"})
        assert model.settings.jacobi_iterations >= 2
        direct = dataclasses.replace(model, settings=dataclasses.replace(
            model.settings, jacobi_iterations=0))
        a, b = run(model, cfg), run(direct, cfg)
        np.testing.assert_allclose(np.asarray(a["wheel_force"]), np.asarray(b["wheel_force"]),
                                   rtol=1e-10)


def _rms_fn(model, cfg):
    speed, cls, _ = tc.scenario(cfg)

    def rms(kp, kf):
        m = eqx.tree_at(lambda m: (m.vehicle.primary_stiffness, m.track.fastener_stiffness),
                        model, (kp, kf))
        out = sm.simulate(m, speed, cls, jax.random.PRNGKey(1))
        return jnp.sqrt(jnp.mean(out["rms_dynamic"] ** 2))

    return rms


def test_gradient_matches_central_difference():
    """d RMS(dynamic wheel force) / d (primary stiffness, fastener stiffness) by reverse mode
    through the whole run against float64 central differences: relative error < 1e-4."""
    with jax.enable_x64(True):
        cfg, model = small(sim={"precision": "float64", "duration": 0.3, "stats_start": 0.05},
                           scenario={"speed_kmh": 70.0, "track_class": 1})
        rms = _rms_fn(model, cfg)
        kp0, kf0 = jnp.asarray(1.7e6), jnp.asarray(60e6)
        val, (gkp, gkf) = jax.jit(jax.value_and_grad(rms, argnums=(0, 1)))(kp0, kf0)
        f = jax.jit(rms)
        for g, (x0, which) in ((gkp, (kp0, 0)), (gkf, (kf0, 1))):
            h = 1e-4 * float(x0)
            args_p = [kp0, kf0]
            args_m = [kp0, kf0]
            args_p[which] = x0 + h
            args_m[which] = x0 - h
            fd = (float(f(*args_p)) - float(f(*args_m))) / (2 * h)
            assert abs(float(g) - fd) < 1e-4 * abs(fd), (which, float(g), fd)
            assert abs(fd) * float(x0) > 1e-3 * float(val)  # a real sensitivity


@pytest.mark.slow
def test_hertz_contact_close_to_linear_for_small_dynamics():
    """Nonlinear Hertz vs its linearisation Kcr at P0: on smooth track (class 6, 40 km/h, the
    dynamic force a few % of P0) the two agree to a small fraction of the dynamic force."""
    with jax.enable_x64(True):
        out = {}
        for model_name in ("linear", "hertz"):
            cfg, model = small(sim={"precision": "float64", "duration": 0.8},
                               scenario={"speed_kmh": 40.0, "track_class": 6},
                               contact={"model": model_name})
            out[model_name] = np.asarray(run(model, cfg)["wheel_force"])
        lin, her = out["linear"], out["hertz"]
        dyn = np.max(np.abs(lin - P0))
        assert np.max(np.abs(lin - her)) < 0.1 * dyn


@pytest.mark.slow
def test_hertz_loss_of_contact_gives_zero_force():
    """A large wheel flat-like dip (class 1 with exaggerated amplitude, k = 400) at 80 km/h
    lifts wheels off: the Hertz force never goes negative, the linear one does."""
    out = {}
    for model_name in ("linear", "hertz"):
        cfg, model = small(sim={"duration": 1.0}, scenario={"speed_kmh": 80.0},
                           contact={"model": model_name}, irregularity={"k": 400.0})
        out[model_name] = np.asarray(run(model, cfg)["wheel_force"])
    assert out["linear"].min() < 0.0
    assert out["hertz"].min() >= 0.0 and np.any(out["hertz"] == 0.0)


@pytest.mark.slow
def test_trends_speed_and_class_over_ensemble():
    """Issue 2: higher speed and a worse class give a larger dynamic force (ensemble of 8 seeds,
    median of the per-run std of the leading wheel's force)."""
    _trends(n_seeds=8, duration=3.0)


@pytest.mark.slow
def test_trends_speed_and_class_small_ensemble():
    _trends(n_seeds=4, duration=1.5)


def _trends(n_seeds, duration):
    cfg, model = small(sim={"duration": duration, "stats_start": 0.5, "max_speed_kmh": 80.0,
                            "record_fasteners": False})
    cases = [(40.0, 1), (80.0, 1), (80.0, 6)]
    med = {}
    for v, c in cases:
        keys = jax.random.split(jax.random.PRNGKey(11), n_seeds)
        out = runners.simulate_batch(model, jnp.full(n_seeds, v / 3.6), jnp.full(n_seeds, c), keys)
        med[(v, c)] = float(np.median(np.asarray(out["std"])[:, 0]))
    assert med[(80.0, 1)] > 1.2 * med[(40.0, 1)], med
    assert med[(80.0, 1)] > 2.0 * med[(80.0, 6)], med
