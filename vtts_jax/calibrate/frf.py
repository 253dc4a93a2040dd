"""Time domain -> frequency response: a broadband pulse in, its spectrum divided out.

With the record ``u(t_n)``, ``t_n = n dt``, and the applied force ``F(t_n)``, the FRF at any
frequency f (not only the FFT bins) is

    H(f) = U(f) / F(f),   X(f) = sum_n x(t_n) exp(-i 2 pi f t_n) dt,

numpy's rfft sign convention (``np.fft.rfft`` gives the same sums on its bins). The record must
be long enough for the response to have died out (the truncation error is what is left at the
end); the pulse must have energy at every f used (a Ricker with f0 = 20 Hz keeps >= 16 % of its
peak over 5-40 Hz). Everything is jnp and differentiable in ``u``.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np


def dft_matrix(n_t: int, dt: float, freqs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(cos, sin) matrices (n_t, n_f), float64: X = x @ cos - i x @ sin, times dt."""
    t = np.arange(n_t) * dt
    ph = 2.0 * np.pi * np.outer(t, np.asarray(freqs, float))
    return np.cos(ph) * dt, np.sin(ph) * dt


def spectrum(x: np.ndarray, dt: float, freqs: np.ndarray) -> np.ndarray:
    """X(f) of a numpy record (n_t,) or (n_t, P) (complex, float64)."""
    c, s = dft_matrix(x.shape[0], dt, freqs)
    x = np.asarray(x, float)
    return (x.T @ c) - 1j * (x.T @ s)


class FRFTransform:
    """``H = U / F`` on fixed frequencies for records of a fixed length (jnp, differentiable).

    Args:
        force: (n_t,) the full force history [N] (for a symmetric model: the model's force
            times the symmetry factor).
        dt: time step [s].
        freqs: (n_f,) frequencies [Hz].
        dtype: dtype of the DFT matrices (the record's).
    """

    def __init__(self, force: np.ndarray, dt: float, freqs: np.ndarray, dtype=jnp.float32):
        self.n_t = int(np.asarray(force).shape[0])
        self.freqs = np.asarray(freqs, float)
        c, s = dft_matrix(self.n_t, dt, self.freqs)
        fspec = np.asarray(force, float) @ c - 1j * (np.asarray(force, float) @ s)
        if np.any(np.abs(fspec) < 1e-6 * np.abs(fspec).max()):
            raise ValueError("the force spectrum vanishes at some frequency: use a broader pulse")
        self.force_spectrum = fspec
        self._c = jnp.asarray(c, dtype)
        self._s = jnp.asarray(s, dtype)
        inv = 1.0 / fspec
        self._inv_re = jnp.asarray(inv.real, dtype)
        self._inv_im = jnp.asarray(inv.imag, dtype)

    def __call__(self, u):
        """(P, n_t) records -> (re, im) of H, each (P, n_f)."""
        ur = u @ self._c
        ui = -(u @ self._s)
        return ur * self._inv_re - ui * self._inv_im, ur * self._inv_im + ui * self._inv_re

    def complex(self, u) -> np.ndarray:
        re, im = self(u)
        return np.asarray(re, float) + 1j * np.asarray(im, float)
