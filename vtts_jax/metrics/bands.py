"""1/3-octave band levels (IEC 61260-1:2014 base-10 bands), equivalent and maximum 1 s RMS.

Bands: exact midband frequencies ``f_m = 1000 * 10^(n/10)`` Hz (IEC 61260-1:2014 eq. (2) with
G = 10^(3/10), b = 3), edges ``f_m * 10^(+-1/20)``; nominal labels 1, 1.25, 1.6, ... 80 Hz (the R10
preferred numbers). Default set: nominal 1-80 Hz, n = -30 ... -11, 20 bands.

Filter: each band is the magnitude of a 6th-order Butterworth band pass (a 3rd-order low-pass
prototype through the low-pass to band-pass transform), with its -3 dB points at the band edges::

    |H_b(f)|^2 = 1 / (1 + ((W - 1/W) / (G^(1/6) - G^(-1/6)))^6),   W = f / f_m

applied exactly at every DFT frequency of a zero-padded record as a zero-phase gain. It meets the
IEC 61260-1:2014 class-1 acceptance limits (tests/metrics/test_metrics_bands.py checks them at the
normative frequencies). A zero-phase filter does not change band energy; it only makes the band
signal symmetric in time, so a 1 s maximum is not delayed as a meter's would be.

Levels (dB, ``20 log10(rms / ref)``; acceleration re 1e-6 m/s^2, velocity re 1e-9 m/s):

* ``"max"`` (default): the maximum over time of the band signal's linear 1 s running RMS, the band
  counterpart of VLz,max and VdB. It does not depend on how much quiet record surrounds the
  passage, which a simulated record sets arbitrarily; JGJ/T 170 style practice also takes the
  1/3-octave spectrum of the loudest 1 s of a passage.
* ``"leq"``: the equivalent level over the record, ``(1/T) integral y_b^2 dt`` with T = n_t dt the
  record's duration (the band signal's ringing beyond the record is included, so band energies add
  up to the record's energy).

Valid band: a band whose upper edge exceeds ``fmax_valid_hz`` (the band the mesh resolves) or the
record's Nyquist frequency is computed but flagged ``valid = False``.
"""

from __future__ import annotations

import math

import numpy as np

from vtts_jax.metrics._fft import buffer_length, check_record, next_fast_len
from vtts_jax.metrics.levels import level_db

G10 = 10.0 ** 0.3  # octave frequency ratio, base 10 (IEC 61260-1:2014 §5.2)
BANDS_PER_OCTAVE = 3
BUTTERWORTH_ORDER = 3  # low-pass prototype order: a 6th-order band pass
_R10 = (1.0, 1.25, 1.6, 2.0, 2.5, 3.15, 4.0, 5.0, 6.3, 8.0)  # nominal labels within a decade
_HALF_BAND = G10 ** (1.0 / (2 * BANDS_PER_OCTAVE))  # edge ratio 10^(1/20)
_EDGE_SPAN = _HALF_BAND - 1.0 / _HALF_BAND  # W - 1/W at the band edge

KINDS = ("max", "leq")


def third_octave_bands(f_min_nominal_hz: float = 1.0, f_max_nominal_hz: float = 80.0) -> dict:
    """The 1/3-octave bands whose nominal midbands lie in [f_min, f_max] (Hz).

    Returns ``index`` (n), ``f_nominal_hz``, ``f_centre_hz`` (exact), ``f_lower_hz``,
    ``f_upper_hz``, each shaped (n_b,).
    """
    n_lo = round(10 * math.log10(f_min_nominal_hz / 1000.0))
    n_hi = round(10 * math.log10(f_max_nominal_hz / 1000.0))
    if n_hi < n_lo:
        raise ValueError(f"band range {f_min_nominal_hz}-{f_max_nominal_hz} Hz holds no band")
    n = np.arange(n_lo, n_hi + 1)
    f_c = 1000.0 * 10.0 ** (n / 10.0)
    nominal = np.array([_R10[k % 10] * 10.0 ** (k // 10 + 3) for k in n])
    return {
        "index": n,
        "f_nominal_hz": np.round(nominal, 10),
        "f_centre_hz": f_c,
        "f_lower_hz": f_c / _HALF_BAND,
        "f_upper_hz": f_c * _HALF_BAND,
    }


def band_gain(f_hz, f_centre_hz, order: int = BUTTERWORTH_ORDER) -> np.ndarray:
    """|H| of the 1/3-octave band filter(s): shape broadcast(f_centre, f); 0 at f = 0."""
    f = np.abs(np.asarray(f_hz, dtype=np.float64))
    fc = np.asarray(f_centre_hz, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        w = f / fc
        u = (w - 1.0 / w) / _EDGE_SPAN
        g = 1.0 / np.sqrt(1.0 + u ** (2 * order))
    return np.where(f > 0, g, 0.0)


def valid_bands(f_upper_hz, fmax_valid_hz: float, dt: float) -> np.ndarray:
    """True where a band's upper edge is <= ``fmax_valid_hz`` and below the Nyquist frequency."""
    f_upper_hz = np.asarray(f_upper_hz, dtype=np.float64)
    return (f_upper_hz <= fmax_valid_hz) & (f_upper_hz < 0.5 / dt)


def _cut_ratio(gain: float = 1e-5, order: int = BUTTERWORTH_ORDER) -> float:
    """W = f/f_m above which a band's gain is below ``gain`` (1e-5: -100 dB)."""
    u = (1.0 / gain**2 - 1.0) ** (1.0 / (2 * order)) * _EDGE_SPAN  # W - 1/W there
    return 0.5 * (u + math.sqrt(u * u + 4.0))


_W_CUT = _cut_ratio()

# A band signal is resampled at no fewer than this many samples per running-RMS window: the
# window's rectangle sum of y^2 has an O(dt / window) error at its two ends.
_SAMPLES_PER_WINDOW = 400

# Bands sharing one padded FFT: padding is set by the lowest band, so a group spans two octaves
_BANDS_PER_GROUP = 6


def _max_circular_window_sum(c: np.ndarray, m: int) -> np.ndarray:
    """Max over j of the sum of the m samples ending at j, circularly, from the cumsum ``c``."""
    m = min(m, c.shape[-1])
    inner = np.max(c[..., m:] - c[..., :-m], axis=-1) if c.shape[-1] > m else c[..., -1]
    # windows that wrap past the buffer's end into its start (the ringing before the record)
    wrap = np.max(c[..., :m] + c[..., -1:] - c[..., c.shape[-1] - m:], axis=-1)
    return np.maximum(inner, wrap)


def band_mean_squares(x, dt: float, f_centre_hz, *, window: float = 1.0) -> tuple:
    """Band mean squares of ``x`` (..., n_t): (whole-record, maximum ``window``-s running).

    Both shaped (..., n_b), units of x^2. The bands go in groups of 6 (two octaves); each group
    takes one rfft of the record zero-padded for its lowest band's ringing, and each band one
    irfft of that spectrum cut where the band's gain falls below 1e-5 (-100 dB): its signal is
    resampled exactly (band limited) at the coarsest step that still holds it (and gives at least
    400 samples per window), on the circular buffer of the padded record (the ringing before the
    record sits at the buffer's end).
    """
    x = check_record(x, dt, "x")
    if not window > 0:
        raise ValueError(f"window = {window!r}: must be > 0 (s)")
    f_c = np.atleast_1d(np.asarray(f_centre_hz, dtype=np.float64))
    n = x.shape[-1]
    duration = n * dt
    ms_eq = np.empty(x.shape[:-1] + (f_c.size,))
    ms_max = np.empty_like(ms_eq)
    order = np.argsort(f_c)
    for g in range(0, f_c.size, _BANDS_PER_GROUP):
        group = order[g : g + _BANDS_PER_GROUP]
        # the band pass rings with decay rate ~ 0.36 f_m (its slowest pole): 20 / f_m s of
        # padding leaves its impulse response < 1e-3 of its peak where it would wrap around; half
        # a window more on each side keeps a window from spanning the record's end and start
        pad = 20.0 / f_c[group].min() + 0.5 * window
        n_fft, _ = buffer_length(n, dt, pad, pad)
        spec = np.fft.rfft(x, n=n_fft, axis=-1)
        f = np.fft.rfftfreq(n_fft, dt)
        t_buf = n_fft * dt
        for b in group:
            # a loop over the (20) bands, each vectorised over every receiver and component
            fc = f_c[b]
            m_keep = int(np.searchsorted(f, _W_CUT * fc)) + 1
            n_out = max(2 * m_keep, math.ceil(_SAMPLES_PER_WINDOW * t_buf / window))
            n_out = next_fast_len(n_out)
            n_out = min(n_out + n_out % 2, n_fft)
            k = n_out // 2 + 1
            y = np.fft.irfft(spec[..., :k] * band_gain(f[:k], fc), n=n_out, axis=-1)
            dt_out = t_buf / n_out
            y *= y
            y *= (n_out / n_fft) ** 2  # irfft normalises by its own length, not the record's
            np.cumsum(y, axis=-1, out=y)
            ms_eq[..., b] = y[..., -1] * dt_out / duration
            m = max(1, round(window / dt_out))
            ms_max[..., b] = _max_circular_window_sum(y, m) / m
    return ms_eq, ms_max


def band_levels(x, dt: float, *, ref: float, fmax_valid_hz: float, kind: str = "max",
                window: float = 1.0, f_min_nominal_hz: float = 1.0,
                f_max_nominal_hz: float = 80.0) -> dict:
    """1/3-octave band levels of ``x`` (..., n_t), dB re ``ref`` (same units as x).

    Returns the band table of :func:`third_octave_bands`, ``valid`` (n_b,) and ``level_db``
    (..., n_b). ``kind``: ``"max"`` (default, max ``window``-s running RMS) or ``"leq"``.
    """
    if kind not in KINDS:
        raise ValueError(f"kind = {kind!r}: must be one of {KINDS}")
    bands = third_octave_bands(f_min_nominal_hz, f_max_nominal_hz)
    ms_eq, ms_max = band_mean_squares(x, dt, bands["f_centre_hz"], window=window)
    ms = ms_max if kind == "max" else ms_eq
    return {
        **bands,
        "valid": valid_bands(bands["f_upper_hz"], fmax_valid_hz, dt),
        "level_db": level_db(np.sqrt(ms), ref),
    }
