"""Constant-Q (frequency-independent) damping: a generalised Maxwell body of L relaxation
mechanisms with memory variables (Emmerich & Korn 1987; Moczo & Kristek 2005).

Every modulus M of a material (both Lame parameters: Q_P = Q_S, as the hysteretic
``lam, mu x (1 + 2 i xi)`` of frequency-domain models) relaxes as

    sigma(t) = M_U [eps(t) - sum_l Y_l zeta_l(t)],      d zeta_l / dt + w_l zeta_l = w_l eps(t),

so that, with the time factor e^{+i w t},

    M(w) = M_U [1 - sum_l Y_l w_l / (w_l + i w)],
    Q^-1(w) = Im M / Re M = sum_l Y_l w_l w / (w_l^2 + w^2)
                            / (1 - sum_l Y_l w_l^2 / (w_l^2 + w^2)).

**The fit.** The relaxation frequencies ``w_l`` are spaced evenly in log between the band's
ends ``f1, f2`` (Emmerich & Korn). For a target ``Q^-1 = 2 xi`` (the hysteretic damping ratio
xi) the condition ``Q^-1(w_k) = 2 xi`` at K frequencies w_k, written as

    sum_l Y_l (w_l w_k + w_l^2 Q^-1) / (w_l^2 + w_k^2) = Q^-1,

is *linear* in the Y_l (Moczo & Kristek 2005, eq. 133); it is solved in least squares at
K = 4 L + 1 frequencies spaced in log over [f1, f2], per material, in JAX (differentiable in
xi). :func:`quality_inverse` gives the exact Q^-1(w) of the fitted body, which the tests and
docs/soil_attenuation.md measure against 2 xi.

**The moduli.** The config's E and nu (hence Cs, Cp) are the phase velocities at the reference
frequency ``f_r``: ``c(w) = sqrt(M_U / rho) / Re[m(w)^-1/2]`` with ``m = M / M_U``, so

    M_U = M_r [Re m(w_r)^-1/2]^2

for both Lame parameters (the same m). A causal constant-Q body is dispersive (Kramers-Kronig):
``c(f) ~ c_r (1 + ln(f / f_r) / (pi Q))`` within the band.

**The memory variables.** Strain is linear in the nodal displacement, so ``zeta_l`` of the
strain is the strain of a nodal field ``z_l`` (3, n2, nxn) that obeys the same equation with u
in place of eps: ``K_U u - sum_l K_U^{Y_l} z_l = sum_e K_U,e (u_e - sum_l Y_{l,e} z_{l,e})``,
one product per element with the per-element Y (materials differ). The step integrates
``dz/dt = w (u - z)`` exactly for u linear over the step:

    z_{n+1} = a z_n + (1 - a - c) u_n + c u_{n+1},   a = e^{-w dt},   c = 1 - (1 - a) / (w dt),

second order, unconditionally stable. The stable step is that of the unrelaxed moduli.
"""

from __future__ import annotations

from dataclasses import dataclass

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np


@dataclass(frozen=True)
class ConstantQ:
    """The constant-Q body of a run (``[solver] damping = "constant_q"``).

    Attributes:
        f1_hz, f2_hz: the band [Hz] over which Q^-1 = 2 xi is fitted.
        mechanisms: L, the number of relaxation mechanisms.
        reference_hz: the frequency [Hz] at which the materials' wave speeds are the phase
            velocities.
    """

    f1_hz: float = 1.0
    f2_hz: float = 100.0
    mechanisms: int = 3
    reference_hz: float = 10.0

    @property
    def omega_l(self) -> np.ndarray:
        """(L,) relaxation frequencies [rad/s], even in log over [f1, f2]."""
        return relaxation_frequencies(self.f1_hz, self.f2_hz, self.mechanisms)

    def fit_frequencies(self) -> np.ndarray:
        """(K,) the frequencies [rad/s] of the least-squares fit."""
        return 2 * np.pi * np.geomspace(self.f1_hz, self.f2_hz, 4 * self.mechanisms + 1)


def relaxation_frequencies(f1_hz: float, f2_hz: float, n: int) -> np.ndarray:
    """(n,) relaxation frequencies [rad/s] spaced evenly in log from f1 to f2 (one: their
    geometric mean)."""
    if n == 1:
        return np.array([2 * np.pi * np.sqrt(f1_hz * f2_hz)])
    return 2 * np.pi * np.geomspace(f1_hz, f2_hz, n)


def anelastic_coefficients(xi, cq: ConstantQ):
    """(..., L) the Y_l of target Q^-1 = 2 ``xi`` (any shape, JAX, differentiable): the
    least-squares solution of the module docstring's linear conditions."""
    wl = jnp.asarray(cq.omega_l)
    wk = jnp.asarray(cq.fit_frequencies())
    q = 2.0 * jnp.asarray(xi)[..., None, None]  # (..., 1, 1)
    den = wl[None, :] ** 2 + wk[:, None] ** 2  # (K, L)
    a = (wl[None, :] * wk[:, None] + wl[None, :] ** 2 * q) / den  # (..., K, L)
    rhs = jnp.broadcast_to(q[..., 0], a.shape[:-1])  # (..., K)
    ata = jnp.einsum("...kl,...km->...lm", a, a)
    atb = jnp.einsum("...kl,...k->...l", a, rhs)
    return jnp.linalg.solve(ata, atb[..., None])[..., 0]


def relative_modulus(y, cq: ConstantQ, omega):
    """m(w) = M(w) / M_U (complex, ``y`` (..., L), ``omega`` [rad/s] broadcast against y's
    leading axes)."""
    wl = jnp.asarray(cq.omega_l)
    w = jnp.asarray(omega)[..., None]
    return 1.0 - jnp.sum(y * wl / (wl + 1j * w), axis=-1)


def quality_inverse(y, cq: ConstantQ, omega):
    """Q^-1(w) of the body with coefficients ``y`` (..., L) at ``omega`` [rad/s]."""
    m = relative_modulus(y, cq, omega)
    return jnp.imag(m) / jnp.real(m)


def unrelaxed_factor(y, cq: ConstantQ):
    """(...,) M_U / M_r: the unrelaxed modulus over the modulus whose wave speed is the phase
    velocity at ``cq.reference_hz`` (module docstring)."""
    m = relative_modulus(y, cq, 2 * np.pi * cq.reference_hz)
    return jnp.real(1.0 / jnp.sqrt(m)) ** 2


def phase_velocity_ratio(y, cq: ConstantQ, omega):
    """c(w) / c(w_r): the body's dispersion (both wave types); ``y`` (L,), ``omega`` any
    shape [rad/s]."""
    m = relative_modulus(y, cq, omega)
    return jnp.sqrt(unrelaxed_factor(y, cq)) / jnp.real(1.0 / jnp.sqrt(m))


class AttenuationArrays(eqx.Module):
    """What the step needs of a constant-Q body (a differentiable pytree).

    Attributes:
        y_q: (L, nq) the anelastic coefficients of each section element's material.
        omega_l: (L,) the relaxation frequencies [rad/s].
    """

    y_q: jax.Array
    omega_l: jax.Array

    @property
    def mechanisms(self) -> int:
        return int(self.y_q.shape[0])


def update_memory(att: AttenuationArrays, dt: float, z, u, u_new):
    """z_{n+1} of the memory fields ``z`` (L, 3, n2, nxn) from u_n, u_{n+1} over the step
    ``dt`` [s] (module docstring: exact for u linear over the step)."""
    wdt = att.omega_l * jnp.asarray(dt, att.omega_l.dtype)
    a = jnp.exp(-wdt)
    c = 1.0 - (1.0 - a) / wdt
    shape = (-1,) + (1,) * u.ndim
    return (a.reshape(shape) * z + (1.0 - a - c).reshape(shape) * u[None]
            + c.reshape(shape) * u_new[None])


def unrelaxed_lame(materials, cq: ConstantQ, material_index, dtype):
    """(lam, mu, attenuation) of a constant-Q run: each material's unrelaxed Lame parameters
    [Pa] (n_mat,) (the config's moduli are those at ``cq.reference_hz``) and the
    :class:`AttenuationArrays` of the elements whose materials ``material_index`` (nq,) gives.
    JAX, differentiable in the material table (a
    :class:`~vtts_jax.soil.fem.materials.MaterialTable`)."""
    y_m = anelastic_coefficients(materials.damping_ratio, cq)  # (n_mat, L)
    r_m = unrelaxed_factor(y_m, cq)
    lam, mu = materials.lame()
    att = AttenuationArrays(jnp.asarray(y_m)[material_index].T.astype(dtype),
                            jnp.asarray(cq.omega_l, dtype))
    return lam * r_m, mu * r_m, att


def describe(names, damping_ratio, cq: ConstantQ, n_check: int = 200) -> dict:
    """What ``config.resolved.json`` lists of a constant-Q run: the body and, per material,
    its Y_l, M_U / M_r and the fitted xi's range over the band (numpy, float64)."""
    with jax.enable_x64(True):
        xi = np.asarray(damping_ratio, np.float64)
        y = np.asarray(anelastic_coefficients(xi, cq))
        r = np.asarray(unrelaxed_factor(y, cq))
        w = 2 * np.pi * np.geomspace(cq.f1_hz, cq.f2_hz, n_check)
        got = np.stack([np.asarray(quality_inverse(y[i], cq, w)) / 2 for i in range(xi.size)])
    return {
        "band_hz": [cq.f1_hz, cq.f2_hz], "mechanisms": cq.mechanisms,
        "reference_hz": cq.reference_hz,
        "relaxation_hz": (cq.omega_l / (2 * np.pi)).tolist(),
        "materials": {
            name: {"damping_ratio": float(xi[i]), "anelastic_coefficients": y[i].tolist(),
                   "unrelaxed_over_reference_modulus": float(r[i]),
                   "xi_in_band_min": float(got[i].min()), "xi_in_band_max": float(got[i].max())}
            for i, name in enumerate(names)
        },
    }
