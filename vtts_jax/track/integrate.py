"""Time integrators: Newmark-beta (the paper's Eqs. 2-8) and Zhai's explicit two-step method.

Newmark (beta = 1/4, gamma = 1/2, average acceleration, unconditionally stable):

    Khat u1 = f1 + M (a0 u + a2 v + a3 a) + C (a1 u + a4 v + a5 a),  Khat = K + a0 M + a1 C
    a1_ = a0 (u1 - u) - a2 v - a3 a,   v1 = v + a6 a + a7 a1_
    a0 = 1/(beta dt^2), a1 = gamma/(beta dt), a2 = 1/(beta dt), a3 = 1/(2 beta) - 1,
    a4 = gamma/beta - 1, a5 = dt/2 (gamma/beta - 2), a6 = dt (1 - gamma), a7 = gamma dt.

Zhai (1996, Int. J. Numer. Meth. Eng. 39:4199-4214), psi = phi = 1/2:

    X1 = X + V dt + (1/2 + psi) A dt^2 - psi A_prev dt^2
    V1 = V + (1 + phi) A dt - phi A_prev dt
    A1 = M^-1 (F(X1, V1, t1) - K X1 - C V1)

It is explicit (no solve with a lumped M) and conditionally stable: the undamped limit
omega_max dt <= Omega_crit is computed here from the amplification matrix.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

ZHAI_PSI = 0.5
ZHAI_PHI = 0.5


def newmark_constants(dt, beta: float = 0.25, gamma: float = 0.5):
    """(a0, ..., a7) of the paper's Eqs. 6-8 for time step dt [s]."""
    return (
        1.0 / (beta * dt * dt),
        gamma / (beta * dt),
        1.0 / (beta * dt),
        0.5 / beta - 1.0,
        gamma / beta - 1.0,
        0.5 * dt * (gamma / beta - 2.0),
        dt * (1.0 - gamma),
        gamma * dt,
    )


def zhai_amplification(omega_dt: float, zeta: float = 0.0, psi: float = ZHAI_PSI,
                       phi: float = ZHAI_PHI):
    """Amplification matrix of Zhai's method on x'' + 2 zeta w x' + w^2 x = 0, state
    (x, v dt, a_prev dt^2), with a_n dt^2 = -W^2 x_n - 2 zeta W v_n dt, W = w dt."""
    w2 = omega_dt**2
    wz = 2.0 * zeta * omega_dt
    return np.array(
        [
            [1.0 - (0.5 + psi) * w2, 1.0 - (0.5 + psi) * wz, -psi],
            [-(1.0 + phi) * w2, 1.0 - (1.0 + phi) * wz, -phi],
            [-w2, -wz, 0.0],
        ]
    )


@functools.cache
def zhai_critical_omega_dt(zeta: float = 0.0, psi: float = ZHAI_PSI,
                           phi: float = ZHAI_PHI) -> float:
    """Largest omega*dt for which Zhai's method is stable (spectral radius <= 1) for a mode of
    damping ratio ``zeta`` (2.0 undamped with psi = phi = 1/2; the explicit velocity makes
    damping lower it)."""

    def rho(x):
        return np.max(np.abs(np.linalg.eigvals(zhai_amplification(x, zeta, psi, phi))))

    lo, hi = 1e-3, 1e-3
    while rho(hi) <= 1.0 + 1e-9:
        lo, hi = hi, hi * 1.1
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if rho(mid) <= 1.0 + 1e-9:
            lo = mid
        else:
            hi = mid
    return lo


def newmark_linear(m, c, k, force, u0, v0, dt: float, n_steps: int):
    """Newmark on a small dense linear system M u'' + C u' + K u = f(t); returns u (n+1, n_dof).

    ``force(t)`` gives f [N]; used for the vehicle free-vibration tests.
    """
    a = newmark_constants(dt)
    khat_inv = jnp.linalg.inv(k + a[0] * m + a[1] * c)
    acc0 = jnp.linalg.solve(m, force(0.0) - c @ v0 - k @ u0)

    def step(carry, n):
        u, v, acc = carry
        t1 = (n + 1) * dt
        fhat = force(t1) + m @ (a[0] * u + a[2] * v + a[3] * acc) + c @ (
            a[1] * u + a[4] * v + a[5] * acc
        )
        u1 = khat_inv @ fhat
        acc1 = a[0] * (u1 - u) - a[2] * v - a[3] * acc
        v1 = v + a[6] * acc + a[7] * acc1
        return (u1, v1, acc1), u1

    _, us = jax.lax.scan(step, (u0, v0, acc0), jnp.arange(n_steps))
    return jnp.concatenate([u0[None], us], axis=0)


def zhai_linear(m, c, k, force, u0, v0, dt: float, n_steps: int):
    """Zhai's explicit method on a small dense linear system; returns u (n+1, n_dof)."""
    m_inv = jnp.linalg.inv(m)
    acc0 = m_inv @ (force(0.0) - c @ v0 - k @ u0)

    def step(carry, n):
        u, v, acc, acc_prev = carry
        t1 = (n + 1) * dt
        u1 = u + v * dt + ((0.5 + ZHAI_PSI) * acc - ZHAI_PSI * acc_prev) * dt * dt
        v1 = v + ((1.0 + ZHAI_PHI) * acc - ZHAI_PHI * acc_prev) * dt
        acc1 = m_inv @ (force(t1) - c @ v1 - k @ u1)
        return (u1, v1, acc1, acc), u1

    # first step with psi = phi = 0 (Zhai): equivalent to acc_prev = acc
    _, us = jax.lax.scan(step, (u0, v0, acc0, acc0), jnp.arange(n_steps))
    return jnp.concatenate([u0[None], us], axis=0)
