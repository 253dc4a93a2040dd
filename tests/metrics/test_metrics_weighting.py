"""Frequency weightings: ISO 2631-1 Wk and the ISO 2631-1:1985 z curve, gains and time domain."""

import numpy as np
import pytest
from scipy import signal

from vtts_jax.metrics import (
    WK_PARAMS,
    apply_weighting,
    energy_fraction_above,
    weighting_gain,
    weighting_response,
)
from vtts_jax.metrics._fft import filter_record

NOMINAL_HZ = [0.5, 0.63, 0.8, 1, 1.25, 1.6, 2, 2.5, 3.15, 4, 5, 6.3, 8, 10, 12.5, 16, 20, 25,
              31.5, 40, 50, 63, 80]
# ISO 2631-1:1997 Table 3, Wk (factor x 1000 in the standard), at the nominal 1/3-octave
# frequencies; the same numbers in several independent public transcriptions (docs/metrics.md)
WK_TABLE3 = [0.418, 0.459, 0.477, 0.482, 0.484, 0.494, 0.531, 0.631, 0.804, 0.967, 1.039, 1.054,
             1.036, 0.988, 0.902, 0.768, 0.636, 0.513, 0.405, 0.314, 0.246, 0.186, 0.132]
# ISO 2631-1:1985 z weighting in dB as GB 10071-88 / GB/T 13441-1992 tabulate it, 1-80 Hz
Z1985_NOMINAL_HZ = NOMINAL_HZ[3:]
Z1985_DB = [-6, -5, -4, -3, -2, -1, 0, 0, 0, 0, -2, -4, -6, -8, -10, -12, -14, -16, -18, -20]


def test_wk_matches_table3_within_its_last_digit():
    g = weighting_gain(np.array(NOMINAL_HZ), "wk")
    # one unit of the table's last place (it is rounded to 3 decimals); ISO 8041 instrument
    # tolerances are far wider, so this is the stricter check
    np.testing.assert_allclose(g, WK_TABLE3, atol=1.0e-3, rtol=0)


def test_wk_parameters_are_table_a2():
    assert WK_PARAMS == pytest.approx({
        "f1": 0.4, "q1": 2**-0.5, "f2": 100.0, "q2": 2**-0.5, "f3": 12.5, "f4": 12.5,
        "q4": 0.63, "f5": 2.37, "q5": 0.91, "f6": 3.35, "q6": 0.91, "k": 1.0})


def test_iso1985_z_curve_matches_its_table():
    g_db = 20 * np.log10(weighting_gain(np.array(Z1985_NOMINAL_HZ), "iso2631_1985"))
    # the table is in whole dB; the straight-line curve lies within 0.12 dB of every entry
    np.testing.assert_allclose(g_db, Z1985_DB, atol=0.15, rtol=0)


def test_iso1985_is_band_limited_outside_1_to_80_hz():
    f = np.array([0.0, 0.25, 0.5, 160.0, 320.0])
    g_db = 20 * np.log10(np.maximum(weighting_gain(f, "iso2631_1985"), 1e-300))
    # straight line times the 4th-order corners an octave outside: -3 dB more at each corner
    line_db = 20 * np.log10([1e-300, (0.25 / 4) ** 0.5, (0.5 / 4) ** 0.5, 8 / 160, 8 / 320])
    assert g_db[0] < -1000
    np.testing.assert_allclose(g_db[[2, 3]], line_db[[2, 3]] - 3.01, atol=0.01)
    np.testing.assert_allclose(g_db[[1, 4]], line_db[[1, 4]] - 24.1, atol=0.1)


def _wk_analogue():
    """Wk as numerator/denominator polynomials in s, built independently for scipy."""
    p = WK_PARAMS
    w = {k: 2 * np.pi * p[k] for k in ("f1", "f2", "f3", "f4", "f5", "f6")}
    num = np.polymul([1, 0, 0], [w["f2"] ** 2])
    den = np.polymul([1, w["f1"] / p["q1"], w["f1"] ** 2], [1, w["f2"] / p["q2"], w["f2"] ** 2])
    num = np.polymul(num, [1 / w["f3"], 1])
    den = np.polymul(den, [1 / w["f4"] ** 2, 1 / (p["q4"] * w["f4"]), 1])
    num = np.polymul(num, np.array([1 / w["f5"] ** 2, 1 / (p["q5"] * w["f5"]), 1])
                     * (w["f5"] / w["f6"]) ** 2)
    den = np.polymul(den, [1 / w["f6"] ** 2, 1 / (p["q6"] * w["f6"]), 1])
    return num, den


def test_wk_response_equals_scipy_freqs():
    num, den = _wk_analogue()
    f = np.geomspace(0.05, 400, 200)
    _, h = signal.freqs(num, den, worN=2 * np.pi * f)
    np.testing.assert_allclose(weighting_response(f, "wk"), h, rtol=1e-10)


def test_wk_in_time_domain_equals_analogue_simulation():
    # a band-limited random record, weighted here (FFT) and by scipy's continuous-time lsim
    dt, n = 1e-3, 8000
    rng = np.random.default_rng(1)
    # content below 15 Hz: lsim interpolates the input linearly between samples, this method
    # band-limits it; the two agree to O((2 pi f dt)^2) at the top of the content
    b, a = signal.butter(4, 15.0, fs=1 / dt)
    x = signal.lfilter(b, a, rng.standard_normal(n))
    x[:200] = 0.0  # start from rest, as lsim does
    t = np.arange(n) * dt
    num, den = _wk_analogue()
    _, y_ref, _ = signal.lsim((num, den), x, t)
    y = apply_weighting(x, dt, "wk")
    assert np.max(np.abs(y - y_ref)) < 5e-4 * np.max(np.abs(y_ref))


def test_weighted_sine_has_the_weighted_amplitude():
    dt = 1e-3
    t = np.arange(20000) * dt
    for curve, f0 in (("wk", 10.0), ("iso2631_1985", 16.0), ("iso2631_1985", 2.0)):
        y = apply_weighting(3.0 * np.sin(2 * np.pi * f0 * t), dt, curve)
        steady = np.max(np.abs(y[10000:15000]))  # far from both ends' transients
        assert steady == pytest.approx(3.0 * weighting_gain(f0, curve), rel=2e-3), curve


def test_padding_prevents_wrap_around():
    # an impulse near the end of the record, weighted with the built-in padding, against the same
    # product on a buffer 50 times longer (no wrap-around at all); without padding the response
    # wraps into the record's start at ~0.7 (Wk) and ~0.2 (1985) of its peak
    dt, n = 1e-3, 4000
    x = np.zeros(n)
    x[-10] = 1.0
    for curve in ("wk", "iso2631_1985"):
        y = apply_weighting(x, dt, curve)
        ref = filter_record(x, dt, lambda f, c=curve: weighting_response(f, c),
                            pad_before_s=100.0, pad_after_s=100.0)
        assert np.max(np.abs(y - ref)) < 1e-5 * np.max(np.abs(ref)), curve
        bare = filter_record(x, dt, lambda f, c=curve: weighting_response(f, c),
                             pad_before_s=0.0, pad_after_s=0.0)
        assert np.max(np.abs(bare - ref)) > 0.1 * np.max(np.abs(ref))  # the check can fail


def test_batch_axes_match_single_rows():
    rng = np.random.default_rng(2)
    x = rng.standard_normal((2, 3, 1500))
    for curve in ("wk", "iso2631_1985"):
        y = apply_weighting(x, 1e-3, curve)
        assert y.shape == x.shape
        np.testing.assert_allclose(y[1, 2], apply_weighting(x[1, 2], 1e-3, curve), atol=1e-13)


def test_energy_fraction_above():
    dt = 1e-3
    t = np.arange(10000) * dt
    x = np.sin(2 * np.pi * 10 * t) + np.sin(2 * np.pi * 60 * t)
    assert energy_fraction_above(x, dt, 40.0) == pytest.approx(0.5, abs=1e-6)
    gw = weighting_gain(np.array([10.0, 60.0]))
    expected = gw[1] ** 2 / (gw**2).sum()
    assert energy_fraction_above(x, dt, 40.0, "wk") == pytest.approx(expected, rel=1e-3)
    assert energy_fraction_above(np.zeros(100), dt, 40.0) == 0.0


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="curve"):
        weighting_gain(1.0, "wd")
    with pytest.raises(ValueError, match="dt"):
        apply_weighting(np.zeros(10), 0.0)
