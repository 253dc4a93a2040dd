"""Exact eigenmodes of a closed elastic box with sliding (roller) walls: normal displacement
zero on every face, tangential traction zero (the closed forms the order-N operator and the
constant-Q body are tested against; tests/soil/test_soil_sem_system.py,
tests/soil/test_soil_attenuation.py).

For the cube x in [0, L], y in [-L/2, L/2], z in [-L, 0] (x' = x, y' = y + L/2, z' = z + L),
k = pi / L:

* P: ``u = grad(cos k x' cos k y' cos k z')``, omega = cp k sqrt(3);
* S: ``u = curl(0, sin k x' sin k z', 0)`` (divergence free, u_y = 0), omega = cs k sqrt(2).
"""

from __future__ import annotations

import numpy as np


def roller_box_mode(kind: str, x, y, z, length: float, cp: float, cs: float,
                    amplitude: float = 1e-3) -> tuple[np.ndarray, float, float]:
    """(u (3, ...) [m], |k| [1/m], the wave speed [m/s]) of mode ``kind`` ("P" or "S") at the
    points (x, y, z) [m]; its circular frequency is speed x |k|."""
    xp, yp, zp = x, y + length / 2, z + length
    k = np.pi / length
    if kind == "P":
        u = np.stack([-k * np.sin(k * xp) * np.cos(k * yp) * np.cos(k * zp),
                      -k * np.cos(k * xp) * np.sin(k * yp) * np.cos(k * zp),
                      -k * np.cos(k * xp) * np.cos(k * yp) * np.sin(k * zp)])
        return amplitude * u, k * np.sqrt(3.0), cp
    if kind != "S":
        raise ValueError(f"kind must be 'P' or 'S', got {kind!r}")
    u = np.stack([-k * np.sin(k * xp) * np.cos(k * zp), 0.0 * xp,
                  k * np.cos(k * xp) * np.sin(k * zp)])
    return amplitude * u, k * np.sqrt(2.0), cs
