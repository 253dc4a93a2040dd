"""Half of a type-B metro car on one rail: a vertical 10-dof multibody model.

Dofs per car (z up [m], pitch [rad], positive pitch lifts the front):
``[z_c, phi_c, z_b1, phi_b1, z_b2, phi_b2, z_w1, z_w2, z_w3, z_w4]``. Bogie 1 leads at
+l_c from the car centre, bogie 2 trails at -l_c; wheelset j of bogie i sits at +-l_b from the
bogie centre. Because every wheel of the train runs on the same rail, the model is half a car:
masses and pitch inertias are half of Table 2's full-car values, each primary spring/damper is
one axle box (one wheel on this rail), each secondary spring/damper is one bogie side.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

N_DOF = 10
WHEEL_DOFS = np.arange(6, 10, dtype=np.int32)  # int32: int64 constants break after an x64 context
BODY_DOFS = np.arange(0, 6, dtype=np.int32)


def _springs(lc, lb):
    """Connection vectors g (dof weights of the spring elongation) of the 2 secondary and the
    4 primary springs: elongation = g . u, energy 1/2 k (g . u)^2."""
    sec = [[1.0, lc, -1.0, 0, 0, 0, 0, 0, 0, 0], [1.0, -lc, 0, 0, -1.0, 0, 0, 0, 0, 0]]
    pri = [
        [0, 0, 1.0, lb, 0, 0, -1.0, 0, 0, 0],
        [0, 0, 1.0, -lb, 0, 0, 0, -1.0, 0, 0],
        [0, 0, 0, 0, 1.0, lb, 0, 0, -1.0, 0],
        [0, 0, 0, 0, 1.0, -lb, 0, 0, 0, -1.0],
    ]
    return sec, pri


def matrices(vp):
    """(M, C, K) 10x10 of one half car for :class:`~vtts_jax.track.params.VehicleParams` [SI]."""
    lc = 0.5 * vp.bogie_centre_spacing
    lb = 0.5 * vp.fixed_wheelbase
    sec, pri = _springs(lc, lb)
    gs = jnp.asarray(np.array(sec, dtype=np.float64))
    gp = jnp.asarray(np.array(pri, dtype=np.float64))
    dtype = jnp.result_type(vp.car_body_mass)
    gs, gp = gs.astype(dtype), gp.astype(dtype)
    k = vp.secondary_stiffness * gs.T @ gs + vp.primary_stiffness * gp.T @ gp
    c = vp.secondary_damping * gs.T @ gs + vp.primary_damping * gp.T @ gp
    half = 0.5
    m = jnp.stack([
        half * vp.car_body_mass, half * vp.car_body_pitch_inertia,
        half * vp.bogie_mass, half * vp.bogie_pitch_inertia,
        half * vp.bogie_mass, half * vp.bogie_pitch_inertia,
        half * vp.wheelset_mass, half * vp.wheelset_mass,
        half * vp.wheelset_mass, half * vp.wheelset_mass,
    ])
    return jnp.diag(m), c, k


def gravity_force(vp, g):
    """Gravity load vector (10,) [N, N*m]: -m g on the bounce dofs, 0 on pitch."""
    mask = jnp.array([1.0, 0, 1.0, 0, 1.0, 0, 1.0, 1.0, 1.0, 1.0], dtype=jnp.result_type(g))
    m = jnp.diag(matrices(vp)[0])
    return -g * m * mask


def static_wheel_load(vp, g):
    """Static wheel load [N] on one wheel: (M_c + 2 M_b + 4 M_w) g / 8 (symmetric car)."""
    return (vp.car_body_mass + 2.0 * vp.bogie_mass + 4.0 * vp.wheelset_mass) * g / 8.0


def wheel_offsets(vp) -> np.ndarray:
    """Wheel x positions relative to the car centre [m] (wheel 1 leads): (4,)."""
    lc = 0.5 * vp.bogie_centre_spacing
    lb = 0.5 * vp.fixed_wheelbase
    return np.array([lc + lb, lc - lb, -lc + lb, -lc - lb])


def train_wheel_offsets(vp, n_cars: int) -> np.ndarray:
    """Wheel x positions relative to the front of the train [m], (4 n_cars,), leading first.

    Car c (0-based) spans [-(c+1) L, -c L]; its centre is at -(c + 1/2) L, L = car length.
    """
    centres = -(np.arange(n_cars) + 0.5) * vp.car_length
    return (centres[:, None] + wheel_offsets(vp)[None, :]).reshape(-1)


def static_state(vp, g, wheel_z):
    """Static displacements (n_cars, 10) of cars whose wheels sit at ``wheel_z`` (n_cars, 4)
    [m] under gravity: solves K_ff u_f = f_f - K_fw u_w for the body and bogie dofs."""
    _, _, k = matrices(vp)
    f = gravity_force(vp, g)
    kff = k[np.ix_(BODY_DOFS, BODY_DOFS)]
    kfw = k[np.ix_(BODY_DOFS, WHEEL_DOFS)]
    rhs = f[BODY_DOFS][None, :] - wheel_z @ kfw.T
    uf = jnp.linalg.solve(kff, rhs.T).T
    return jnp.concatenate([uf, wheel_z], axis=1)


def clamped_frequencies_closed_form(vp):
    """Closed-form natural frequencies [Hz] with the wheelsets held fixed (rigid track, rigid
    contact), undamped. Bounce (z_c with the bogies in phase) and pitch (phi_c with the bogies
    in antiphase) are each a 2-dof system:

    bounce: M = diag(Mc/2, Mb), K = [[2ks, -2ks], [-2ks, 2ks + 4kp]]
    pitch:  M = diag(Jc/2, Mb), K = [[2ks lc^2, -2ks lc], [-2ks lc, 2ks + 4kp]]
    (generalised coordinates z_c, z_b and phi_c, z_a with z_b1 = -z_b2 = z_a; Mb/2 per bogie
    side, two bogies), and the bogie pitch is single-dof: w^2 = 2 kp lb^2 / (Jb/2).
    Returns dict with 'bounce' (low, high), 'pitch' (low, high), 'bogie_pitch'.
    """
    ks, kp = float(vp.secondary_stiffness), float(vp.primary_stiffness)
    mc, jc = 0.5 * float(vp.car_body_mass), 0.5 * float(vp.car_body_pitch_inertia)
    mb, jb = float(vp.bogie_mass), 0.5 * float(vp.bogie_pitch_inertia)
    lc, lb = 0.5 * vp.bogie_centre_spacing, 0.5 * vp.fixed_wheelbase

    def two_dof(m1, m2, k11, k12, k22):
        # det(K - w^2 M) = 0: m1 m2 w^4 - (k11 m2 + k22 m1) w^2 + (k11 k22 - k12^2) = 0
        a, b, c = m1 * m2, -(k11 * m2 + k22 * m1), k11 * k22 - k12 * k12
        disc = np.sqrt(b * b - 4 * a * c)
        w2 = np.array([(-b - disc) / (2 * a), (-b + disc) / (2 * a)])
        return tuple(np.sqrt(w2) / (2 * np.pi))

    return {
        "bounce": two_dof(mc, mb, 2 * ks, -2 * ks, 2 * ks + 4 * kp),
        "pitch": two_dof(jc, mb, 2 * ks * lc**2, -2 * ks * lc, 2 * ks + 4 * kp),
        "bogie_pitch": float(np.sqrt(2 * kp * lb**2 / jb) / (2 * np.pi)),
    }
