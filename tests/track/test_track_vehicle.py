"""Vehicle model: static wheel load, matrices, clamped free vibration against closed forms."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vtts_jax.track import vehicle as vh
from vtts_jax.track.integrate import (
    newmark_constants,
    newmark_linear,
    zhai_critical_omega_dt,
    zhai_linear,
)
from vtts_jax.track.params import VehicleParams


def test_static_wheel_load_table2():
    vp = VehicleParams()
    p0 = float(vh.static_wheel_load(vp, 9.81))
    assert p0 == pytest.approx((39540 + 2 * 3520 + 4 * 1539) / 8 * 9.81, rel=1e-12)
    assert abs(p0 - 64667) < 1.0


def test_static_state_balances_gravity_with_p0_on_each_wheel():
    with jax.enable_x64(True):
        vp = VehicleParams()
        zw = jnp.array([[1e-3, -2e-3, 0.5e-3, 3e-3]])
        u = vh.static_state(vp, 9.81, zw)
        m, _, k = vh.matrices(vp)
        f = vh.gravity_force(vp, 9.81)
        p0 = vh.static_wheel_load(vp, 9.81)
        resid = f - k @ u[0]
        resid = resid.at[6:].add(p0)  # contact force on every wheel
        assert float(jnp.max(jnp.abs(resid))) < 1e-6 * float(p0)


def _clamped(vp):
    m, c, k = vh.matrices(vp)
    idx = vh.BODY_DOFS
    return m[np.ix_(idx, idx)], c[np.ix_(idx, idx)], k[np.ix_(idx, idx)]


def test_clamped_eigenfrequencies_match_closed_form():
    with jax.enable_x64(True):
        vp = VehicleParams()
        m, _, k = _clamped(vp)
        w2 = np.linalg.eigvals(np.linalg.solve(np.asarray(m), np.asarray(k))).real
        f_num = np.sort(np.sqrt(w2)) / (2 * np.pi)
        cf = vh.clamped_frequencies_closed_form(vp)
        # two bogie pitch modes (identical) + bounce and pitch pairs
        f_ref = np.sort([*cf["bounce"], *cf["pitch"], cf["bogie_pitch"], cf["bogie_pitch"]])
        np.testing.assert_allclose(f_num, f_ref, rtol=1e-10)
        # the car body modes are where a metro car's are (about 1 Hz)
        assert 0.5 < cf["bounce"][0] < 2.0 and 0.5 < cf["pitch"][0] < 2.0


def _measured_frequency(t, x):
    """Frequency from the mean spacing of upward zero crossings (linear interpolation)."""
    s = np.sign(x)
    i = np.nonzero((s[:-1] < 0) & (s[1:] >= 0))[0]
    tc = t[i] - x[i] * (t[i + 1] - t[i]) / (x[i + 1] - x[i])
    return (len(tc) - 1) / (tc[-1] - tc[0])


@pytest.mark.parametrize("method", ["newmark", "zhai"])
def test_free_vibration_bounce_and_pitch(method):
    """Car body released from a modal displacement on its suspensions (wheels held fixed,
    undamped) vibrates at the closed-form frequency (0.3 % for the period-elongation of the
    integrators at dt = 1e-3 s, about 1e-3 of a period)."""
    with jax.enable_x64(True):
        vp = VehicleParams(primary_damping=0.0, secondary_damping=0.0)
        m, c, k = _clamped(vp)
        w2, vecs = np.linalg.eig(np.linalg.solve(np.asarray(m), np.asarray(k)))
        cf = vh.clamped_frequencies_closed_form(vp)
        dt, n = 1e-3, 20000
        run = newmark_linear if method == "newmark" else zhai_linear
        for name, dof in (("bounce", 0), ("pitch", 1)):
            target = cf[name][0]
            j = int(np.argmin(np.abs(np.sqrt(w2.real) / (2 * np.pi) - target)))
            u0 = jnp.asarray(vecs[:, j].real / vecs[dof, j].real * 0.01)
            us = run(m, c, k, lambda t: jnp.zeros(6), u0, jnp.zeros(6), dt, n)
            f = _measured_frequency(np.arange(n + 1) * dt, np.asarray(us[:, dof]))
            assert f == pytest.approx(target, rel=3e-3), (name, f, target)


def test_newmark_constants_and_zhai_limit():
    a = newmark_constants(1e-3)
    assert a[0] == pytest.approx(4e6) and a[1] == pytest.approx(2e3)
    assert a[3] == pytest.approx(1.0) and a[4] == pytest.approx(1.0) and a[5] == 0.0
    lim = zhai_critical_omega_dt()
    assert lim == pytest.approx(2.0, abs=1e-6)  # psi = phi = 1/2, undamped
    # just below the limit a single undamped mode stays bounded, just above it grows
    for factor, bounded in ((0.98, True), (1.05, False)):
        w = factor * lim / 1e-3
        us = zhai_linear(jnp.eye(1), jnp.zeros((1, 1)), jnp.eye(1) * w * w,
                         lambda t: jnp.zeros(1), jnp.ones(1), jnp.zeros(1), 1e-3, 2000)
        assert (float(jnp.max(jnp.abs(us))) < 10.0) == bounded


def test_train_wheel_layout():
    vp = VehicleParams()
    x = vh.train_wheel_offsets(vp, 2)
    np.testing.assert_allclose(np.diff(x[:4]), [-2.2, -10.4, -2.2])
    assert x[4] - x[3] == pytest.approx(-(19.0 - 12.6 - 2.2))
