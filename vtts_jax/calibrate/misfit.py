"""FRF misfit: log-amplitude + phase (default) or relative complex, over a band, weighted.

Residuals per (point p, frequency k) with weight ``w[p, k]`` (zero outside the band):

* ``kind = "log"``: ``sqrt(w) (ln|H| - ln|D|)`` and ``sqrt(w c) arg(H conj(D))`` (c the
  ``phase_weight``; the phase difference is wrapped to (-pi, pi]: a start more than half a cycle
  off at the top of the band sees a wrong minimum there -- docs/calibration.md);
* ``kind = "complex"``: ``sqrt(w) Re, Im of (H - D) / |D|``.

``loss = 1/2 sum r^2 / sum w``. The residual vector is what the Gauss-Newton covariance uses.
H and D are divided by the median |D| first: FRFs of ~1e-10 m/N have products of ~1e-40 in
arg's derivative, below float32's range (the gradient was NaN before this scaling).
"""

from __future__ import annotations

from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from vtts_jax.calibrate.config import MISFIT_KINDS as KINDS


@dataclass
class Misfit:
    """Data D (P, n_f) complex, weights (P, n_f) >= 0, kind, phase weight."""

    data: np.ndarray
    weights: np.ndarray
    kind: str = "log"
    phase_weight: float = 1.0

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"misfit kind must be one of {KINDS}, got {self.kind!r}")
        self.data = np.asarray(self.data, complex)
        self.weights = np.asarray(self.weights, float)
        self.scale = float(np.median(np.abs(self.data)))
        d = self.data / self.scale
        self._dr = d.real
        self._di = d.imag
        self._logabs = np.log(np.abs(d))
        self._abs = np.abs(d)
        self._sw = np.sqrt(self.weights)
        self.norm = float(self.weights.sum())

    def residuals(self, re, im):
        """Flat residual vector (2 P n_f,) of model (re, im) of H."""
        dt = re.dtype
        sw = jnp.asarray(self._sw, dt)
        re, im = re / self.scale, im / self.scale
        if self.kind == "log":
            amp = 0.5 * jnp.log(re**2 + im**2) - jnp.asarray(self._logabs, dt)
            dr, di = jnp.asarray(self._dr, dt), jnp.asarray(self._di, dt)
            ph = jnp.arctan2(im * dr - re * di, re * dr + im * di)
            r = (sw * amp, sw * np.sqrt(self.phase_weight) * ph)
        else:
            a = jnp.asarray(self._abs, dt)
            r = (sw * (re - self._dr) / a, sw * (im - self._di) / a)
        return jnp.concatenate([x.ravel() for x in r])

    def loss(self, re, im):
        r = self.residuals(re, im)
        return 0.5 * jnp.sum(r**2) / self.norm


def error_db(h_model: np.ndarray, h_data: np.ndarray) -> np.ndarray:
    """Amplitude error 20 log10(|H_model| / |H_data|) [dB]."""
    return 20.0 * np.log10(np.abs(h_model) / np.abs(h_data))


def phase_error_deg(h_model: np.ndarray, h_data: np.ndarray) -> np.ndarray:
    """Phase error arg(H_model conj(H_data)) [deg], wrapped to (-180, 180]."""
    return np.degrees(np.angle(h_model * np.conj(h_data)))
