"""Wheel-rail normal contact: the linear spring of the paper's Eq. 9 and nonlinear Hertz.

Hertz law for a conical (worn-profile) tread after Zhai (2020, Ref. [25] of the paper,
"Vehicle-Track Coupled Dynamics: Theory and Applications", Sect. 2.4):

    delta = G * P^(2/3),   G = 4.57 R^-0.149 * 1e-8  [m / N^(2/3)],  R wheel radius [m]

so P(delta) = (delta / G)^(3/2) for delta > 0 and 0 otherwise (loss of contact). The linear
contact stiffness is the tangent of that law at the static wheel load P0:

    Kcr = dP/d delta |_P0 = 1.5 * P0^(1/3) / G   [N/m]

Compression is positive; delta [m] is the interpenetration
``z_rail + eta - z_wheel`` (z up, eta the rail-top irregularity) plus the static one.
"""

from __future__ import annotations

import jax.numpy as jnp


def hertz_coefficient(wheel_radius):
    """G [m/N^(2/3)] of Zhai's conical-tread Hertz law for wheel radius R [m]."""
    return 4.57 * wheel_radius ** (-0.149) * 1e-8


def linear_stiffness(wheel_radius, static_load):
    """Kcr = 1.5 P0^(1/3) / G [N/m]: the Hertz tangent stiffness at the static load P0 [N]."""
    return 1.5 * static_load ** (1.0 / 3.0) / hertz_coefficient(wheel_radius)


def hertz_force(delta, g_coef):
    """P = (delta/G)^(3/2) for delta > 0, else 0 [N]; safe derivative at delta <= 0."""
    pos = delta > 0
    d = jnp.where(pos, delta, 1.0)
    return jnp.where(pos, (d / g_coef) ** 1.5, 0.0)


def hertz_tangent(delta, g_coef):
    """dP/d delta [N/m] of :func:`hertz_force` (0 without contact)."""
    pos = delta > 0
    d = jnp.where(pos, delta, 1.0)
    return jnp.where(pos, 1.5 * jnp.sqrt(d / g_coef) / g_coef, 0.0)


def static_compression(model: str, static_load, g_coef, k_lin):
    """The static interpenetration [m] that carries P0: P0/Kcr (linear), G P0^(2/3) (Hertz)."""
    if model == "hertz":
        return g_coef * static_load ** (2.0 / 3.0)
    return static_load / k_lin
