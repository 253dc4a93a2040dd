"""Broadband levels of sines of known amplitude: VLz,max, VdB, VDV; dB references."""

import numpy as np
import pytest

from vtts_jax.metrics import (
    A_REF_M_S2,
    SLOW_TAU_S,
    VDB_REF_M_S,
    apply_weighting,
    level_db,
    vdb_max,
    vdv,
    vdv_weighted,
    vlz_max,
    weighting_gain,
)

DT = 1e-3
T = np.arange(20000) * DT  # 20 s


def test_references():
    assert A_REF_M_S2 == 1e-6
    assert VDB_REF_M_S == pytest.approx(1e-6 * 0.0254)  # 1 micro-inch per second
    assert level_db(np.array([1e-5]), 1e-6)[0] == pytest.approx(20.0)
    assert level_db(0.0, 1.0) == -np.inf


@pytest.mark.parametrize(
    "curve, f0", [("wk", 10.0), ("iso2631_1985", 10.0), ("iso2631_1985", 16.0)]
)
def test_vlz_of_a_sine(curve, f0):
    a = 0.05  # m/s^2
    # 2 s raised-cosine ramps at both ends: an abrupt stop would make the zero-phase 1985 curve
    # overshoot (Gibbs) by ~0.04 dB just before it; the flat 16 s between are steady for 'Slow'
    w = np.ones_like(T)
    ramp = T < 2.0
    w[ramp] = 0.5 - 0.5 * np.cos(np.pi * T[ramp] / 2.0)
    w[::-1][ramp] = w[ramp]
    lv = vlz_max(a * w * np.sin(2 * np.pi * f0 * T), DT, curve)
    # by hand: weighted RMS a |W| / sqrt 2, and the 'Slow' mean square's ripple at 2 f0 on top
    ripple = 1 / abs(1 + 4j * np.pi * f0 * SLOW_TAU_S)
    by_hand = 20 * np.log10(a * weighting_gain(f0, curve) / np.sqrt(2) / 1e-6)
    by_hand += 10 * np.log10(1 + ripple)
    assert lv == pytest.approx(by_hand, abs=0.002)


def test_vlz_wk_10_hz_number():
    # 0.05 m/s^2 at 10 Hz: Wk(10 Hz) = 0.988 (ISO 2631-1 Table 3) -> 90.9 dB re 1e-6 m/s^2
    assert vlz_max(0.05 * np.sin(2 * np.pi * 10 * T), DT) == pytest.approx(90.9, abs=0.05)


def test_vdb_of_a_sine():
    v = 1e-4  # m/s
    lv = vdb_max(v * np.sin(2 * np.pi * 10.0 * T), DT)
    assert lv == pytest.approx(20 * np.log10(v / np.sqrt(2) / 2.54e-8), abs=1e-9)  # 68.9 VdB


def test_vdv_of_a_sine():
    a, duration = 0.3, T.size * DT
    x = a * np.sin(2 * np.pi * 10.0 * T)
    # unweighted, whole periods: integral of sin^4 over T is 3T/8
    assert vdv_weighted(x, DT) == pytest.approx(a * (3 * duration / 8) ** 0.25, rel=1e-12)
    # weighted: the same with a |Wk|; the filter's switch-on transient is below 0.1 %
    assert vdv(x, DT) == pytest.approx(
        a * weighting_gain(10.0) * (3 * duration / 8) ** 0.25, rel=1e-3
    )
    # VDV grows as T^(1/4): four times the record, sqrt 2 times the VDV
    x4 = np.tile(x, 4)
    assert vdv_weighted(x4, DT) == pytest.approx(np.sqrt(2) * vdv_weighted(x, DT), rel=1e-12)


def test_vdv_uses_the_weighted_signal():
    x = np.random.default_rng(8).standard_normal((2, 4000))
    aw = apply_weighting(x, DT, "wk")
    np.testing.assert_allclose(vdv(x, DT), (np.sum(aw**4, axis=-1) * DT) ** 0.25, rtol=1e-12)


def test_batch_axes():
    x = np.random.default_rng(9).standard_normal((2, 3, 3000)) * 0.01
    for fn in (lambda y: vlz_max(y, DT), lambda y: vdb_max(y, DT), lambda y: vdv(y, DT)):
        out = fn(x)
        assert out.shape == (2, 3)
        assert out[1, 2] == pytest.approx(fn(x[1, 2]), rel=1e-12)
