"""1/3-octave bands: IEC 61260-1 midbands, class-1 filter limits, band levels of known signals."""

import numpy as np
import pytest

from vtts_jax.metrics import band_gain, band_levels, band_mean_squares, third_octave_bands

G = 10**0.3
NOMINAL = [1, 1.25, 1.6, 2, 2.5, 3.15, 4, 5, 6.3, 8, 10, 12.5, 16, 20, 25, 31.5, 40, 50, 63, 80]

# IEC 61260-1:2014 Table 1, class 1: relative attenuation limits (dB) at Omega = G^x for an
# octave filter (x = exponent). The upper limit is None where the standard sets none.
CLASS1 = [
    (0.0, -0.4, 0.4),
    (1 / 8, -0.4, 0.5),
    (1 / 4, -0.4, 0.7),
    (3 / 8, -0.4, 1.4),
    (1 / 2, 1.2, 5.3),
    (1.0, 16.6, None),
    (2.0, 40.5, None),
    (3.0, 60.0, None),
    (4.0, 70.0, None),
    (5.0, 70.0, None),
]


def _omega_third_octave(x):
    """IEC 61260-1:2014 eq. (6): an octave's breakpoint G^x mapped onto a 1/3-octave band."""
    return 1 + (G ** (1 / 6) - 1) / (G**0.5 - 1) * (G**x - 1)


def _attenuation_db(f, fc):
    return -20 * np.log10(band_gain(f, fc))


def test_band_table():
    b = third_octave_bands()
    np.testing.assert_array_equal(b["index"], np.arange(-30, -10))
    exact = 1000 * 10 ** (np.arange(-30, -10) / 10)
    np.testing.assert_allclose(b["f_centre_hz"], exact, rtol=1e-15)
    np.testing.assert_array_equal(b["f_nominal_hz"], NOMINAL)
    np.testing.assert_allclose(b["f_upper_hz"] / b["f_lower_hz"], 10**0.1, rtol=1e-14)
    np.testing.assert_allclose(np.sqrt(b["f_upper_hz"] * b["f_lower_hz"]), b["f_centre_hz"])
    np.testing.assert_allclose(b["f_upper_hz"][:-1], b["f_lower_hz"][1:], rtol=1e-14)


@pytest.mark.parametrize("x, lo, hi", CLASS1)
def test_class1_limits_at_normative_frequencies(x, lo, hi):
    fc = third_octave_bands()["f_centre_hz"]
    for side in (1, -1):
        omega = _omega_third_octave(x) ** side  # above and below midband
        att = _attenuation_db(omega * fc, fc)
        assert np.all(att >= lo), (x, side, att.min())
        if hi is not None:
            assert np.all(att <= hi), (x, side, att.max())


def test_class1_limits_between_the_breakpoints():
    # between breakpoints the pass band may not exceed the next breakpoint's upper limit, and the
    # stop band must attenuate at least the previous breakpoint's lower limit (a looser, always
    # implied reading of the table)
    fc = 10.0
    for (x0, lo0, hi0), (x1, _lo1, hi1) in zip(CLASS1[:-1], CLASS1[1:], strict=True):
        xs = np.linspace(x0, x1, 200)
        for side in (1, -1):
            att = _attenuation_db(_omega_third_octave(xs) ** side * fc, fc)
            if x1 <= 0.5:
                assert np.all(att <= max(hi0, hi1) + 1e-12) and np.all(att >= -0.4)
            if x0 >= 0.5:
                assert np.all(att >= lo0)


def test_band_edges_are_the_3_db_points():
    b = third_octave_bands()
    np.testing.assert_allclose(_attenuation_db(b["f_upper_hz"], b["f_centre_hz"]),
                               10 * np.log10(2), atol=1e-12)
    np.testing.assert_allclose(_attenuation_db(b["f_lower_hz"], b["f_centre_hz"]),
                               10 * np.log10(2), atol=1e-12)


def _tapered_sine(f0, amplitude=1.0, duration=30.0, ramp=5.0, dt=1e-3):
    t = np.arange(round(duration / dt)) * dt
    w = np.ones_like(t)
    r = t < ramp
    w[r] = 0.5 - 0.5 * np.cos(np.pi * t[r] / ramp)
    w[::-1][r] = w[r]
    return amplitude * w * np.sin(2 * np.pi * f0 * t), w


def test_applied_filter_is_the_designed_gain():
    # whole-record band energies of a random record against Parseval on a long zero-padded DFT
    # with the designed gain: checks the padding, the per-band resampling and the cumulative sums
    dt, n = 1e-3, 5000
    x = np.random.default_rng(7).standard_normal((2, n))
    fc = third_octave_bands()["f_centre_hz"]
    ms_eq, ms_max = band_mean_squares(x, dt, fc)
    n_fft = 32 * n
    spec = np.abs(np.fft.rfft(x, n=n_fft, axis=-1)) ** 2
    spec[..., 1:] *= 2  # one-sided
    f = np.fft.rfftfreq(n_fft, dt)
    expected = np.stack([(spec * band_gain(f, c) ** 2).sum(axis=-1) for c in fc], axis=-1)
    expected *= dt / n_fft / (n * dt)  # Parseval: sum y^2 dt, over the record's duration
    np.testing.assert_allclose(ms_eq, expected, rtol=2e-5)
    # a 1 s window cannot hold more than the band's whole energy, nor less than its share
    energy = ms_eq * n * dt
    assert np.all(ms_max * 1.0 <= energy * (1 + 1e-9)) and np.all(ms_max * n * dt >= energy)


def test_sine_band_level_and_neighbours():
    a = 0.02
    x, _ = _tapered_sine(10.0, amplitude=a)
    r = band_levels(x, 1e-3, ref=1e-6, fmax_valid_hz=40.0)  # kind "max"
    k = list(r["f_nominal_hz"]).index(10.0)
    expected = 20 * np.log10(a / np.sqrt(2) / 1e-6)
    assert r["level_db"][k] == pytest.approx(expected, abs=0.02)
    # the neighbours see the sine 1/3 octave off their midband: 18.3 dB down for this filter
    assert r["level_db"][k - 1] <= expected - 18.0
    assert r["level_db"][k + 1] <= expected - 18.0
    assert np.all(np.delete(r["level_db"], k) <= expected - 18.0)


def test_leq_and_max_of_a_burst():
    dt = 1e-3
    t = np.arange(20000) * dt
    burst = (t > 8.0) & (t < 10.0)
    x = np.where(burst, np.sin(2 * np.pi * 20 * t) * np.sin(np.pi * (t - 8.0) / 2.0) ** 2, 0.0)
    k = NOMINAL.index(20)
    lmax = band_levels(x, dt, ref=1.0, fmax_valid_hz=100.0, kind="max")["level_db"][k]
    leq = band_levels(x, dt, ref=1.0, fmax_valid_hz=100.0, kind="leq")["level_db"][k]
    # energy of the burst: 1/2 * integral sin^4 over 2 s = 1/2 * 0.75; Leq spreads it over 20 s
    assert leq == pytest.approx(10 * np.log10(0.5 * 0.75 / 20.0), abs=0.02)
    # the best 1 s window (centred on the burst): 1/2 * integral_{-1/2}^{1/2} cos^4(pi v / 2) dv
    assert lmax == pytest.approx(10 * np.log10(0.5 * (3 / 8 + 1 / np.pi)), abs=0.02)


def test_valid_flags():
    x = np.random.default_rng(5).standard_normal(3000)
    r = band_levels(x, 1e-3, ref=1.0, fmax_valid_hz=40.0)
    np.testing.assert_array_equal(r["valid"], r["f_upper_hz"] <= 40.0)
    assert r["valid"].sum() == 16 and r["f_nominal_hz"][r["valid"]][-1] == 31.5
    assert np.all(np.isfinite(r["level_db"]))  # computed, only flagged
    # a record sampled at 100 Hz cannot hold the bands reaching its Nyquist frequency (50 Hz)
    r = band_levels(x, 1e-2, ref=1.0, fmax_valid_hz=1000.0)
    np.testing.assert_array_equal(r["valid"], r["f_upper_hz"] < 50.0)


def test_batch_axes():
    x = np.random.default_rng(6).standard_normal((2, 3, 3000))
    r = band_levels(x, 1e-3, ref=1.0, fmax_valid_hz=40.0)
    assert r["level_db"].shape == (2, 3, 20)
    one = band_levels(x[1, 2], 1e-3, ref=1.0, fmax_valid_hz=40.0)["level_db"]
    np.testing.assert_allclose(r["level_db"][1, 2], one, atol=1e-10)


def test_bad_kind():
    with pytest.raises(ValueError, match="kind"):
        band_levels(np.zeros(100), 1e-3, ref=1.0, fmax_valid_hz=40.0, kind="peak")


def test_max_level_does_not_depend_on_where_the_event_is():
    # the same short pulse at the very start, in the middle and at the very end of a record: the
    # band signals ring on both sides of it (zero-phase filter), so the best 1 s window of a low
    # band straddles the record's start or end and must still hold the ringing outside it
    dt, n = 1e-3, 12000
    pulse = np.hanning(41)  # 40 ms
    levels = []
    for start in (0, 6000, n - pulse.size):
        x = np.zeros(n)
        x[start : start + pulse.size] = pulse
        levels.append(band_levels(x, dt, ref=1.0, fmax_valid_hz=40.0)["level_db"])
    np.testing.assert_allclose(levels[0], levels[1], atol=0.001)
    np.testing.assert_allclose(levels[2], levels[1], atol=0.001)
