"""Running RMS: linear 1 s window and exponential 'Fast' / 'Slow' time weighting."""

import numpy as np
import pytest
from scipy import signal

from vtts_jax.metrics import (
    FAST_TAU_S,
    SLOW_TAU_S,
    peak,
    rms,
    running_mean_square_exp,
    running_rms_exp,
    running_rms_linear,
)

DT = 1e-3


def _sine(amplitude=2.0, f0=10.0, duration=5.0):
    t = np.arange(round(duration / DT)) * DT
    return amplitude * np.sin(2 * np.pi * f0 * t)


def test_linear_rms_of_a_sine_is_a_over_root_two_after_the_window():
    x = _sine()
    r = running_rms_linear(x, DT, window=1.0)
    # from one window on, every 1 s window holds 10 whole periods
    np.testing.assert_allclose(r[1000:], 2.0 / np.sqrt(2), rtol=1e-12)
    # before that the window is partly before the record (taken as zero): sqrt(t / T) of it
    assert r[499] == pytest.approx(2.0 / np.sqrt(2) * np.sqrt(0.5), rel=1e-3)


def test_linear_rms_other_window():
    x = _sine(f0=8.0)
    r = running_rms_linear(x, DT, window=0.25)  # two whole periods
    np.testing.assert_allclose(r[250:], 2.0 / np.sqrt(2), rtol=1e-12)


def test_exp_equals_first_order_recursion():
    rng = np.random.default_rng(3)
    x = rng.standard_normal((4, 6000))
    # tau = 2 ms forces many blocks (dt/tau = 0.5): the block hand-over is exercised too
    for tau in (FAST_TAU_S, SLOW_TAU_S, 2e-3):
        q = np.exp(-DT / tau)
        ref = signal.lfilter([1 - q], [1, -q], x * x, axis=-1)
        np.testing.assert_allclose(running_mean_square_exp(x, DT, tau), ref, rtol=1e-11)


@pytest.mark.parametrize("tau", [FAST_TAU_S, SLOW_TAU_S])
def test_exp_step_response_time_constant(tau):
    x = np.ones(round(8 * tau / DT))
    ms = running_mean_square_exp(x, DT, tau)
    t = (np.arange(x.size) + 1) * DT  # a^2 = 1 held over the step ending at each sample
    np.testing.assert_allclose(ms, 1 - np.exp(-t / tau), rtol=1e-12, atol=1e-15)
    # the mean square reaches 1 - 1/e one time constant after the step (within one sample)
    k = np.argmax(ms >= 1 - np.exp(-1))
    assert abs((k + 1) * DT - tau) <= DT


def test_exp_rms_of_a_sine():
    x = _sine(duration=12.0)
    r = running_rms_exp(x, DT, SLOW_TAU_S)
    tail = r[8000:]  # after 8 tau
    # the mean square ripples at 2 f0 by 1/|1 + j 4 pi f0 tau| around A^2/2
    ripple = 1 / abs(1 + 4j * np.pi * 10.0 * SLOW_TAU_S)
    assert np.max(tail) == pytest.approx(np.sqrt(2.0 * (1 + ripple)), rel=1e-3)
    assert np.min(tail) == pytest.approx(np.sqrt(2.0 * (1 - ripple)), rel=1e-3)


def test_batch_axes():
    rng = np.random.default_rng(4)
    x = rng.standard_normal((2, 3, 2500))
    for fn in (lambda y: running_rms_linear(y, DT), lambda y: running_rms_exp(y, DT, 0.125)):
        out = fn(x)
        assert out.shape == x.shape
        np.testing.assert_allclose(out[1, 0], fn(x[1, 0]), rtol=1e-13)
    assert peak(x).shape == (2, 3)
    assert peak(np.array([[1.0, -3.0, 2.0]]))[0] == 3.0
    assert rms(np.array([3.0, -3.0])) == 3.0


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="tau"):
        running_rms_exp(np.zeros(10), DT, 0.0)
    with pytest.raises(ValueError, match="window"):
        running_rms_linear(np.zeros(10), DT, -1.0)
    with pytest.raises(ValueError, match="dt"):
        running_rms_linear(np.zeros(10), float("nan"))
