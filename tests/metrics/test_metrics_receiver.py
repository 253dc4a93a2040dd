"""receiver_metrics / receiver_spectra: columns, shapes, batch = single, known values, flags."""

import subprocess
import sys

import numpy as np
import pytest

from vtts_jax.metrics import (
    receiver_metrics,
    receiver_spectra,
    vdb_max,
    vdv,
    vlz_max,
)

DT = 1e-3
N = 6000
REQUIRED_METRICS = {
    "peak_a_x_m_s2", "peak_a_y_m_s2", "peak_a_z_m_s2", "peak_v_x_m_s", "peak_v_y_m_s",
    "peak_v_z_m_s", "vlz_max_db_re_1e-6_m_s2", "vdb_max_db_re_2.54e-8_m_s", "vdv_z_m_s1.75",
    "rms_a_z_max_1s_m_s2", "rms_a_z_fast_max_m_s2", "rms_a_z_slow_max_m_s2",
}
REQUIRED_SPECTRA = {
    "f_centre_hz", "f_nominal_hz", "valid", "accel_leq_db_re_1e-6_m_s2",
    "accel_max_db_re_1e-6_m_s2", "velocity_leq_db_re_1e-9_m_s", "velocity_max_db_re_1e-9_m_s",
}


def _histories(lead=(2, 4), seed=10):
    rng = np.random.default_rng(seed)
    a = rng.standard_normal(lead + (3, N)) * 0.01
    v = np.cumsum(a, axis=-1) * DT
    return v, a


def test_metric_columns_and_shapes():
    v, a = _histories()
    out = receiver_metrics(DT, v, a, fmax_valid_hz=40.0)
    assert REQUIRED_METRICS <= set(out)
    for key, col in out.items():
        assert col.shape == (2, 4), key
        assert "_db" not in key or "_db_re_" in key, key  # every dB column names its reference


def test_metrics_batch_equals_single_receiver():
    v, a = _histories()
    out = receiver_metrics(DT, v, a, fmax_valid_hz=40.0, vlz_curve="iso2631_1985")
    one = receiver_metrics(DT, v[1, 3], a[1, 3], fmax_valid_hz=40.0, vlz_curve="iso2631_1985")
    for key in out:
        np.testing.assert_allclose(out[key][1, 3], one[key], rtol=1e-12, err_msg=key)


def test_metric_values_are_the_building_blocks():
    v, a = _histories(lead=(3,))
    for curve in ("wk", "iso2631_1985"):
        out = receiver_metrics(DT, v, a, fmax_valid_hz=40.0, vlz_curve=curve)
        np.testing.assert_allclose(out["vlz_max_db_re_1e-6_m_s2"], vlz_max(a[:, 2], DT, curve))
    np.testing.assert_allclose(out["vdb_max_db_re_2.54e-8_m_s"], vdb_max(v[:, 2], DT))
    np.testing.assert_allclose(out["vdv_z_m_s1.75"], vdv(a[:, 2], DT, "wk"))
    np.testing.assert_array_equal(out["peak_a_y_m_s2"], np.abs(a[:, 1]).max(axis=-1))
    np.testing.assert_array_equal(out["peak_v_x_m_s"], np.abs(v[:, 0]).max(axis=-1))


def test_sine_receiver_by_hand():
    t = np.arange(N) * DT
    a = np.zeros((1, 3, N))
    v = np.zeros((1, 3, N))
    amp, f0 = 0.02, 10.0
    a[0, 2] = amp * np.sin(2 * np.pi * f0 * t)
    v[0, 2] = -amp / (2 * np.pi * f0) * np.cos(2 * np.pi * f0 * t)
    out = receiver_metrics(DT, v, a, fmax_valid_hz=40.0)
    assert out["peak_a_z_m_s2"][0] == pytest.approx(amp, rel=1e-6)
    assert out["peak_a_x_m_s2"][0] == 0.0
    assert out["rms_a_z_max_1s_m_s2"][0] == pytest.approx(amp / np.sqrt(2), rel=1e-9)
    vdb = 20 * np.log10(amp / (2 * np.pi * f0) / np.sqrt(2) / 2.54e-8)
    assert out["vdb_max_db_re_2.54e-8_m_s"][0] == pytest.approx(vdb, abs=1e-6)
    assert out["vlz_valid"][0] and out["vlz_energy_frac_above_fmax"][0] < 1e-6


def test_broadband_flags_follow_the_valid_band():
    t = np.arange(N) * DT
    a = np.zeros((2, 3, N))
    a[0, 2] = np.sin(2 * np.pi * 10 * t)
    a[1, 2] = np.sin(2 * np.pi * 10 * t) + np.sin(2 * np.pi * 60 * t)  # half its energy at 60 Hz
    out = receiver_metrics(DT, a * 0.01, a, fmax_valid_hz=40.0)
    np.testing.assert_array_equal(out["vdb_valid"], [True, False])
    assert out["vdb_energy_frac_above_fmax"][1] == pytest.approx(0.5, abs=1e-3)
    np.testing.assert_array_equal(out["fmax_valid_hz"], [40.0, 40.0])


def test_spectra_columns_shapes_and_flags():
    v, a = _histories()
    out = receiver_spectra(DT, v, a, fmax_valid_hz=25.0)
    assert REQUIRED_SPECTRA <= set(out)
    assert out["f_centre_hz"].shape == out["valid"].shape == (20,)
    for key in REQUIRED_SPECTRA - {"f_centre_hz", "f_nominal_hz", "valid"}:
        assert out[key].shape == (2, 4, 20), key
        assert np.all(np.isfinite(out[key])), key
        assert np.all(out[key.replace("leq", "max")] >= out[key.replace("max", "leq")] - 1e-9)
    np.testing.assert_array_equal(out["valid"], out["f_upper_hz"] <= 25.0)
    x = receiver_spectra(DT, v, a, fmax_valid_hz=25.0, component=0)
    assert not np.allclose(x["accel_max_db_re_1e-6_m_s2"], out["accel_max_db_re_1e-6_m_s2"])


def test_spectra_of_a_sine():
    t = np.arange(20000) * DT
    env = np.sin(np.pi * t / t[-1]) ** 2  # smooth on and off
    amp, f0 = 0.02, 10.0
    a = np.zeros((3, t.size))
    v = np.zeros((3, t.size))
    a[2] = amp * env * np.sin(2 * np.pi * f0 * t)
    v[2] = 1e-4 * env * np.sin(2 * np.pi * f0 * t)
    out = receiver_spectra(DT, v, a, fmax_valid_hz=40.0)
    k = list(out["f_nominal_hz"]).index(10.0)
    # equivalent level: mean of env^2 over the record is 3/8
    leq = 20 * np.log10(amp / np.sqrt(2) / 1e-6) + 10 * np.log10(3 / 8)
    assert out["accel_leq_db_re_1e-6_m_s2"][k] == pytest.approx(leq, abs=0.02)
    lv = 20 * np.log10(1e-4 / np.sqrt(2) / 1e-9) + 10 * np.log10(3 / 8)
    assert out["velocity_leq_db_re_1e-9_m_s"][k] == pytest.approx(lv, abs=0.02)


def test_bad_input_is_refused():
    v, a = _histories(lead=(2,))
    with pytest.raises(ValueError, match="3, n_t"):
        receiver_metrics(DT, v[:, :2], a[:, :2], fmax_valid_hz=40.0)
    with pytest.raises(ValueError, match="differs"):
        receiver_metrics(DT, v, a[..., :-1], fmax_valid_hz=40.0)
    with pytest.raises(ValueError, match="fmax_valid_hz"):
        receiver_spectra(DT, v, a, fmax_valid_hz=0.0)
    with pytest.raises(ValueError, match="vlz_curve"):
        receiver_metrics(DT, v, a, fmax_valid_hz=40.0, vlz_curve="wd")
    with pytest.raises(ValueError, match="component"):
        receiver_spectra(DT, v, a, fmax_valid_hz=40.0, component=3)


def test_import_is_light():
    code = "import sys, vtts_jax.metrics; assert 'jax' not in sys.modules, 'jax imported'"
    subprocess.run([sys.executable, "-c", code], check=True)
