"""AAR vertical track irregularity: the spectrum of the paper's Table 1 and random profiles from it.

Spectrum (paper Eq. 1, AAR/FRA form, one-sided in the spatial angular frequency Omega)::

    S(Omega) = k * Av * Omega_c**2 / (Omega**2 * (Omega**2 + Omega_c**2))

With Av in cm^2*rad/m and Omega, Omega_c in rad/m this is in cm^2/(rad/m); everything here is SI,
so :func:`aar_psd` returns m^2/(rad/m) (factor 1e-4). "One-sided" means the profile variance is
``integral_0^inf S dOmega`` (over the band, ``integral_{Omega_1}^{Omega_2}``).

Profiles are made by the spectral representation method with random phases and deterministic
amplitudes, evaluated on the discrete Fourier grid of the profile's own sampling grid by one
inverse real FFT: every frequency bin gets exactly the energy ``integral_bin S dOmega`` (closed
form, see :func:`band_variance`), so each realisation has exactly zero mean and exactly the band
variance, and repeats only after the grid length plus one step. See docs/irregularity.md.

All functions are pure and jit/vmap/grad-able; ``track_class`` may be a traced integer (it indexes
jnp arrays), the band edges and ``k`` may be traced floats.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from vtts_jax.config import ConfigError, require_int_range
from vtts_jax.track.irregularity_config import (  # noqa: F401  (re-exported: one definition)
    AAR_K_DEFAULT,
    DEFAULTS,
    WAVELENGTH_MAX_DEFAULT,
    WAVELENGTH_MIN_DEFAULT,
    check_band,
    resolve_table,
)

__all__ = [
    "AAR_AV_CM2_RAD_PER_M",
    "AAR_OMEGA_C_RAD_PER_M",
    "AAR_K_DEFAULT",
    "CM2_TO_M2",
    "DEFAULTS",
    "IrregularityParams",
    "aar_psd",
    "band_variance",
    "band_rms",
    "generate_profile",
    "profile_at",
    "make_grid",
    "from_config",
    "validate",
    "frequency_band_hz",
]

#: Table 1, Av for classes 1..6 [cm^2*rad/m, as printed].
AAR_AV_CM2_RAD_PER_M = np.array([1.2107, 1.0181, 0.6816, 0.5376, 0.2095, 0.0339])
#: Table 1, cut-off angular frequency Omega_c for classes 1..6 [rad/m].
AAR_OMEGA_C_RAD_PER_M = np.array([0.8245, 0.8245, 0.8245, 0.8245, 0.8245, 0.8245])
#: cm^2 -> m^2.
CM2_TO_M2 = 1.0e-4

N_CLASSES = 6


def _float_dtype(*xs: Any) -> jnp.dtype:
    dt = jnp.result_type(*xs)
    if not jnp.issubdtype(dt, jnp.floating):
        dt = jnp.result_type(float)  # float32, or float64 under enable_x64
    return dt


def _class_params(track_class: Any, dtype: Any) -> tuple[jax.Array, jax.Array]:
    """Av [m^2*rad/m] and Omega_c [rad/m] for a (possibly traced) class index 1..6.

    A class outside 1..6 gives NaN (a traced value cannot raise; indexing alone would wrap class 0
    to class 6 and clamp 7 to 6 without a trace). Check configs with :func:`validate`.
    """
    i = jnp.asarray(track_class, dtype=jnp.int32) - 1
    ok = (i >= 0) & (i < N_CLASSES)
    ic = jnp.clip(i, 0, N_CLASSES - 1)
    av = jnp.asarray(AAR_AV_CM2_RAD_PER_M * CM2_TO_M2, dtype=dtype)[ic]
    oc = jnp.asarray(AAR_OMEGA_C_RAD_PER_M, dtype=dtype)[ic]
    return jnp.where(ok, av, jnp.nan), oc


def aar_psd(omega: Any, track_class: Any, k: Any = AAR_K_DEFAULT) -> jax.Array:
    """One-sided AAR vertical irregularity PSD S(Omega) [m^2/(rad/m)].

    Args:
        omega: spatial angular frequency Omega = 2*pi/wavelength [rad/m], > 0.
        track_class: AAR class 1..6 (int or traced integer array; broadcasts with ``omega``).
        k: correction coefficient [-], default 0.25.
    """
    dtype = _float_dtype(omega, k)
    omega = jnp.asarray(omega, dtype)
    av, oc = _class_params(track_class, dtype)
    return k * av * oc**2 / (omega**2 * (omega**2 + oc**2))


def _w_minus_atan(w: jax.Array) -> jax.Array:
    """w - atan(w) for w >= 0 without cancellation at small w (series there)."""
    w2 = w * w
    series = w * w2 * (1.0 / 3.0 - w2 * (1.0 / 5.0 - w2 * (1.0 / 7.0 - w2 / 9.0)))
    # At w < 0.1 the series' truncation error is < w^11/11, far below float64 rounding of w^3/3.
    return jnp.where(w < 0.1, series, w - jnp.arctan(w))


def _unit_integral(a: jax.Array, b: jax.Array, oc: jax.Array) -> jax.Array:
    """integral_a^b Omega_c^2 / (W^2 (W^2 + Omega_c^2)) dW for 0 < a <= b [1/(rad/m)].

    Antiderivative -1/W - atan(W/Omega_c)/Omega_c, rearranged so that narrow bins at large W do not
    cancel catastrophically (in float32 the naive difference loses ~all digits at W ~ 10 rad/m):
    1/a - 1/b = (b-a)/(ab) and atan(b/c) - atan(a/c) = atan(w), w = c (b-a)/(c^2 + ab).
    """
    d = b - a
    ab = a * b
    w = oc * d / (oc**2 + ab)
    return d * oc**2 / (ab * (oc**2 + ab)) + _w_minus_atan(w) / oc


def _band_integral(a: Any, b: Any, track_class: Any, k: Any, dtype: Any) -> jax.Array:
    av, oc = _class_params(track_class, dtype)
    return k * av * _unit_integral(a, b, oc)


def band_variance(
    track_class: Any,
    wavelength_min: Any = WAVELENGTH_MIN_DEFAULT,
    wavelength_max: Any = WAVELENGTH_MAX_DEFAULT,
    k: Any = AAR_K_DEFAULT,
) -> jax.Array:
    """Variance of the profile over the band, integral S dOmega from 2pi/wl_max to 2pi/wl_min [m^2].

    Closed form: k Av [1/W1 - 1/W2 - (atan(W2/Wc) - atan(W1/Wc))/Wc].
    """
    dtype = _float_dtype(wavelength_min, wavelength_max, k)
    w1 = 2.0 * jnp.pi / jnp.asarray(wavelength_max, dtype)
    w2 = 2.0 * jnp.pi / jnp.asarray(wavelength_min, dtype)
    return _band_integral(w1, w2, track_class, k, dtype)


def band_rms(
    track_class: Any,
    wavelength_min: Any = WAVELENGTH_MIN_DEFAULT,
    wavelength_max: Any = WAVELENGTH_MAX_DEFAULT,
    k: Any = AAR_K_DEFAULT,
) -> jax.Array:
    """RMS of the profile over the band [m] (square root of :func:`band_variance`)."""
    return jnp.sqrt(band_variance(track_class, wavelength_min, wavelength_max, k))


def _safe_sqrt(v: jax.Array) -> jax.Array:
    # sqrt has an infinite derivative at 0; bins outside the band have v == 0 exactly.
    # (0 * v keeps a NaN from an invalid class visible)
    pos = v > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, v, 1.0)), 0.0 * v)


def generate_profile(
    key: jax.Array,
    x: Any,
    track_class: Any,
    wavelength_min: Any = WAVELENGTH_MIN_DEFAULT,
    wavelength_max: Any = WAVELENGTH_MAX_DEFAULT,
    k: Any = AAR_K_DEFAULT,
) -> jax.Array:
    """Random vertical irregularity z(x) [m] of AAR class ``track_class`` on the grid ``x`` [m].

    ``x`` must be 1D and uniformly spaced (only its length, ``x[0]`` and ``x[-1]`` are used;
    check with :func:`validate`). The result is

        z_j = sum_n A_n cos(Omega_n j dx + phi_n),  Omega_n = n * 2 pi / (M dx),

    with M = len(x), phases phi_n ~ U[0, 2 pi) from ``key``, and A_n = sqrt(2 E_n), E_n the exact
    integral of S over bin n = [Omega_n - dOmega/2, Omega_n + dOmega/2] clipped to the band
    [2 pi / wavelength_max, 2 pi / wavelength_min]. No DC term, so sum_j z_j = 0 and
    mean_j z_j^2 = sum_n E_n = :func:`band_variance` exactly (Parseval), for every key.
    The Nyquist bin (even M) is a (-1)^j term with amplitude sqrt(E) and a random sign.

    Pure; jit- and vmap-able over ``key``, ``track_class``, the band, ``k`` and ``x`` (fixed
    shape); differentiable in the band edges and ``k``. dtype follows ``x`` (float32 default).
    """
    x = jnp.asarray(x)
    dtype = _float_dtype(x, wavelength_min, wavelength_max, k)
    x = x.astype(dtype)
    if x.ndim != 1 or x.shape[0] < 4:
        raise ValueError(f"x must be a 1D grid of at least 4 points, got shape {x.shape}")
    m = x.shape[0]
    # from the ends: x[1] - x[0] in float32 can be off by ~1e-5 relative (e.g. x0 = -10)
    dx = (x[-1] - x[0]) / (m - 1)
    n_bins = m // 2 + 1
    d_om = 2.0 * jnp.pi / (m * dx)
    n = jnp.arange(n_bins, dtype=dtype)
    w_lo_band = 2.0 * jnp.pi / jnp.asarray(wavelength_max, dtype)
    w_hi_band = 2.0 * jnp.pi / jnp.asarray(wavelength_min, dtype)
    nyquist = jnp.pi / dx
    lo = jnp.clip((n - 0.5) * d_om, w_lo_band, w_hi_band)
    hi = jnp.clip(jnp.minimum((n + 0.5) * d_om, nyquist), w_lo_band, w_hi_band)
    hi = jnp.maximum(hi, lo)
    energy = _band_integral(lo, hi, track_class, k, dtype)
    energy = energy.at[0].set(0.0)  # no DC, whatever the band

    phase = jax.random.uniform(key, (n_bins,), dtype=dtype, maxval=2.0 * jnp.pi)
    amp = _safe_sqrt(2.0 * energy)
    coef = (0.5 * m) * amp * jnp.exp(1j * phase)
    if m % 2 == 0:
        # irfft keeps only the real part of the Nyquist coefficient: give it amplitude sqrt(E)
        # (so its variance is exactly E) with a random sign.
        sign = jnp.where(jnp.cos(phase[-1]) >= 0, 1.0, -1.0).astype(dtype)
        coef = coef.at[-1].set(m * _safe_sqrt(energy[-1]) * sign)
    return jnp.fft.irfft(coef, n=m).astype(dtype)


def profile_at(xq: Any, x: Any, z: Any, method: str = "linear") -> jax.Array:
    """Profile z at arbitrary positions ``xq`` [m] (any shape) on the uniform grid ``x`` [m].

    ``method="linear"`` (default): piecewise linear, error O(dx^2); a sinusoid of wavelength
    ``wl`` is attenuated by up to 1 - cos(pi dx / wl) between nodes (4.9 % at dx = wl / 10).
    ``method="cubic"``: Catmull-Rom cubic (C1 continuous, error O(dx^3)), for grids coarser than
    wl_min / 10 or when the contact force must not see the slope kinks of the linear interpolant
    at the nodes. O(1) per query (no search); differentiable in ``xq`` and ``z``. Positions
    outside [x[0], x[-1]] take the end value: size the grid so that never happens
    (:func:`make_grid`, :func:`validate` with ``xq_range``).
    """
    if method not in ("linear", "cubic"):
        raise ValueError(f"profile_at method must be 'linear' or 'cubic', got {method!r}")
    x = jnp.asarray(x)
    z = jnp.asarray(z)
    xq = jnp.asarray(xq, z.dtype)
    m = z.shape[-1]
    # from the ends: x[1] - x[0] in float32 can be off by ~1e-5 relative (e.g. x0 = -10)
    dx = (x[-1] - x[0]) / (m - 1)
    s = jnp.clip((xq - x[0]) / dx, 0.0, m - 1.0)
    i = jnp.clip(jnp.floor(s).astype(jnp.int32), 0, m - 2)
    t = s - i
    p1, p2 = z[i], z[i + 1]
    if method == "linear":
        return p1 * (1.0 - t) + p2 * t
    # end segments reuse the end node as the missing neighbour
    p0 = z[jnp.maximum(i - 1, 0)]
    p3 = z[jnp.minimum(i + 2, m - 1)]
    return p1 + 0.5 * t * (
        (p2 - p0) + t * ((2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3) + t * (3.0 * (p1 - p2) + p3 - p0))
    )


def make_grid(x_min: float, x_max: float, dx: float) -> np.ndarray:
    """Uniform grid from ``x_min`` covering at least ``x_max`` with spacing ``dx`` [m] (float64)."""
    n = int(math.ceil((x_max - x_min) / dx - 1e-9)) + 1
    return x_min + dx * np.arange(max(n, 4), dtype=np.float64)


def frequency_band_hz(speed: float, wavelength_min: float, wavelength_max: float) -> tuple:
    """Temporal frequency band (f_min, f_max) [Hz] excited at ``speed`` [m/s]: f = v / wl."""
    return speed / wavelength_max, speed / wavelength_min


class IrregularityParams(eqx.Module):
    """AAR irregularity settings (SI). Leaves are differentiable; build from config with
    :func:`from_config` and check with :func:`validate`.

    Attributes:
        k: correction coefficient of the AAR formula [-] (default 0.25).
        wavelength_min: shortest wavelength in the profile [m] (default 0.5).
        wavelength_max: longest wavelength in the profile [m] (default 50).
    """

    k: Any = AAR_K_DEFAULT
    wavelength_min: Any = WAVELENGTH_MIN_DEFAULT
    wavelength_max: Any = WAVELENGTH_MAX_DEFAULT

    def generate(self, key: jax.Array, x: Any, track_class: Any) -> jax.Array:
        """:func:`generate_profile` with these settings [m]."""
        return generate_profile(
            key, x, track_class, self.wavelength_min, self.wavelength_max, self.k
        )

    def psd(self, omega: Any, track_class: Any) -> jax.Array:
        """:func:`aar_psd` with this ``k`` [m^2/(rad/m)]."""
        return aar_psd(omega, track_class, self.k)

    def variance(self, track_class: Any) -> jax.Array:
        """:func:`band_variance` for this band [m^2]."""
        return band_variance(track_class, self.wavelength_min, self.wavelength_max, self.k)

    def to_dict(self) -> dict[str, float]:
        """Plain dict for config.resolved.json (SI)."""
        return {
            "k": float(self.k),
            "wavelength_min": float(self.wavelength_min),
            "wavelength_max": float(self.wavelength_max),
        }


def _as_int_class(key: str, value: Any) -> int:
    if isinstance(value, np.integer):
        value = int(value)
    elif isinstance(value, np.ndarray | jax.Array) and np.ndim(value) == 0:
        v = np.asarray(value)
        if np.issubdtype(v.dtype, np.integer):
            value = int(v)
    return require_int_range(key, value, 1, N_CLASSES)


def validate(
    params: IrregularityParams,
    x: Any = None,
    track_class: Any = None,
    *,
    xq_range: tuple[float, float] | None = None,
    where: str = "irregularity",
    class_key: str = "scenario.track_class",
) -> IrregularityParams:
    """Check settings (and optionally the grid, the class and the query range) before compiling.

    Raises :class:`vtts_jax.config.ConfigError` naming the key (``irregularity.wavelength_min``
    etc.), the value and the allowed range, for: non-positive ``k`` or wavelengths; a band out of
    order; with ``x``: a grid that is not 1D, uniform and increasing, ``wavelength_min < 2 dx``
    (above Nyquist) or ``wavelength_max`` longer than the grid ``x[-1] - x[0]``; with
    ``track_class`` (an int or a sequence of ints): a class outside 1..6; with ``xq_range``
    (min, max wheel position [m]): positions outside the grid. Returns ``params`` unchanged.
    """
    kmin, kmax = f"{where}.wavelength_min", f"{where}.wavelength_max"
    _, wmin, wmax = check_band(_py(params.k), _py(params.wavelength_min),
                               _py(params.wavelength_max), where)
    if track_class is not None:
        classes = np.ravel(np.asarray(track_class, dtype=object)) if np.ndim(track_class) else [
            track_class
        ]
        for c in classes:
            _as_int_class(class_key, c)
    if x is not None:
        x_in = np.asarray(x)
        xa = x_in.astype(np.float64)
        if xa.ndim != 1 or xa.size < 4:
            raise ConfigError(f"irregularity grid x must be 1D with >= 4 points, got {xa.shape}")
        dx = float(xa[-1] - xa[0]) / (xa.size - 1)
        # the generator and profile_at use only x[0], x[-1] and len(x): what matters is how far
        # the nodes are from that ideal line (float32 rounding of the positions is fine)
        eps = np.finfo(x_in.dtype).eps if np.issubdtype(x_in.dtype, np.floating) else 0.0
        off = np.abs(xa - (xa[0] + dx * np.arange(xa.size)))
        if not dx > 0 or off.max() > 1e-3 * dx + 8 * eps * np.abs(xa).max():
            steps = np.diff(xa)
            raise ConfigError(
                "irregularity grid x must be uniformly spaced and increasing "
                f"(steps range {steps.min():g}..{steps.max():g} m)"
            )
        length = float(xa[-1] - xa[0])
        if wmin < 2.0 * dx * (1.0 - 1e-6):
            raise ConfigError(
                f"config key {kmin!r} = {wmin:g} is out of range for grid spacing dx = {dx:g} m: "
                f"allowed [{2.0 * dx:g}, {wmax:g}) (at least 2 dx, the Nyquist wavelength)"
            )
        if wmax > length * (1.0 + 1e-6):
            raise ConfigError(
                f"config key {kmax!r} = {wmax:g} is out of range for a grid of length "
                f"{length:g} m: allowed ({wmin:g}, {length:g}] (not longer than the grid)"
            )
        if xq_range is not None:
            lo, hi = float(xq_range[0]), float(xq_range[1])
            if lo < xa[0] - 1e-9 or hi > xa[-1] + 1e-9:
                raise ConfigError(
                    f"irregularity grid [{xa[0]:g}, {xa[-1]:g}] m does not cover the wheel "
                    f"positions [{lo:g}, {hi:g}] m"
                )
    return params


def _py(v: Any) -> Any:
    """A 0-d array (numpy or concrete jax) as a Python number, for the config checks."""
    if isinstance(v, np.ndarray | np.generic | jax.Array) and np.ndim(v) == 0:
        return np.asarray(v).item()
    return v


def from_config(table: Mapping[str, Any] | None = None, where: str = "irregularity"):
    """Build :class:`IrregularityParams` from the ``[irregularity]`` TOML table (defaults filled,
    unknown keys refused, values checked); returns (params, resolved dict)."""
    params = IrregularityParams(**resolve_table(table, where))
    return params, params.to_dict()
