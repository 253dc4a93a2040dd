"""The record check (vtts_jax/response/record_check.py): a Green's record whose tail still rings
gets its low bands flagged, one that has died out long before the cut passes every band."""

import numpy as np
import pytest

from vtts_jax.response.greens import Greens
from vtts_jax.response.passage import PassageLayout, superpose_passage
from vtts_jax.response.record_check import cut_greens, level_change, not_checked, record_check
from vtts_jax.response.run import band_limit, scenario_metrics

T = 0.002  # [s] sample interval
N_G = 250  # a 0.5 s Green's record


def _greens():
    """Two receivers: y = 0 a 2 Hz oscillation decaying over 1 s (cut off at 0.5 s while it
    still rings), y = 10 m a 30 Hz one decaying over 20 ms (gone long before any cut)."""
    t = T * np.arange(N_G)
    slow = np.sin(2 * np.pi * 2.0 * t) * np.exp(-t / 1.0)
    fast = np.sin(2 * np.pi * 30.0 * t) * np.exp(-t / 0.02)
    u = np.zeros((1, 2, 3, N_G))
    u[0, 0, 2], u[0, 1, 2] = 1e-9 * slow, 1e-9 * fast
    v = np.gradient(u, T, axis=-1)
    a = np.gradient(v, T, axis=-1)
    return Greens(t=t, dx=np.array([0.0]), receiver_y=np.array([0.0, 10.0]),
                  receiver_z=np.zeros(2), displacement=u, velocity=v, acceleration=a, dt=T,
                  dt_soil=T / 4, load_point=np.zeros((1, 3)), key="synthetic",
                  info={"record_length_s": float(t[-1])}, element_size=1.0)


@pytest.fixture(scope="module")
def passage(burst_forces):
    g = _greens()
    forces = burst_forces(T, 15.0, 25.0, n_t=2000)  # 4 s of passage
    layout = PassageLayout(x_section=20.0, map_x=np.zeros(0), duration=4.0, max_speed_kmh=60,
                           train_length=0.0, reach=0.0, settle_time=0.0)
    rec = band_limit(superpose_passage(g, forces, layout, 1.0, 2, False), 1.0)
    _, spec = scenario_metrics(rec, 80.0, "wk")
    return g, forces, layout, spec


def test_cut_greens_zeroes_the_tail_and_keeps_the_length():
    g = _greens()
    c = cut_greens(g, 0.75)
    k = round(0.75 * N_G)
    for name in ("displacement", "velocity", "acceleration"):
        a, b = getattr(g, name), getattr(c, name)
        assert b.shape == a.shape
        np.testing.assert_array_equal(b[..., :k], a[..., :k])
        assert not b[..., k:].any() and a[..., k:].any()  # the original is untouched
    assert c.info["cut_at_s"] == pytest.approx(T * (k - 1))
    with pytest.raises(ValueError, match="fraction"):
        cut_greens(g, 1.0)


def test_level_change_takes_the_largest_column_and_counts_silence_as_unchanged():
    cols = ("accel_leq_db_re_1e-6_m_s2", "accel_max_db_re_1e-6_m_s2",
            "velocity_leq_db_re_1e-9_m_s", "velocity_max_db_re_1e-9_m_s")
    a = {k: np.array([[10.0, -np.inf, 5.0]]) for k in cols}
    b = {k: np.array([[10.5, -np.inf, -np.inf]]) for k in cols}
    b[cols[2]] = np.array([[12.0, -np.inf, -np.inf]])
    np.testing.assert_array_equal(level_change(a, b), [[2.0, 0.0, np.inf]])


def test_a_ringing_tail_flags_the_low_bands_and_a_dead_one_passes(passage):
    g, forces, layout, spec = passage
    out = record_check(g, forces, layout, 2, spec, highpass_hz=1.0, fmax_valid_hz=80.0,
                       cuts=(0.75, 0.875), tol_db=1.0)
    change, ok = out["record_change_db"], out["resolved_by_record"]
    assert change.shape == ok.shape == spec["accel_max_db_re_1e-6_m_s2"].shape
    f = spec["f_nominal_hz"]
    two = int(np.flatnonzero(f == 2.0)[0])
    # y = 0: its 2 Hz band loses a quarter of a ringing oscillation's record
    assert change[0, 0, two] > 1.0 and not ok[0, 0, two]
    # y = 10 m: exp(-0.375 / 0.02) = 7e-9 of its amplitude is past the first cut
    assert change[0, 1].max() < 1e-3 and ok[0, 1].all()  # float32 rounding
    np.testing.assert_array_equal(ok, change <= 1.0)


def test_the_check_is_off_without_a_record(passage):
    *_, spec = passage
    out = not_checked(spec)
    assert np.isnan(out["record_change_db"]).all() and out["resolved_by_record"].all()
