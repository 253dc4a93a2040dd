"""Geometry of the bilinear 4-node section quad (plain numpy, never traced).

One home for the formulas that the mesher (``mesh.py``), the element (``hex8.py``), the section
file reader (``geometry_config.py``), the absorbing layer (``absorbing.py``) and the PML
(``pml.py``) all need, so that they cannot drift apart: the mesher picks cells by the same
shape-function integrals that become the operator's lumped mass.

Corners are arrays (..., 4, 2) of (y, z) [m]; local nodes 0..3 run counter-clockwise for a
positively oriented quad, and node k sits at the natural coordinates
``(eta, zeta) = (QUAD_ETA[k], QUAD_ZETA[k])``. The area and edge functions also take polygons
(..., k, 2) with any number k >= 3 of vertices.

The expressions are those the mesher and the element had (same operands, same order of
operations), so the meshes and the operator did not change by a bit when they moved here; the
dashpot areas, which had their own 2x2 determinant, moved by a few ulps (5e-16 relative). The
arrays are not converted: results come in the corners' own dtype (float64 in the package).
"""

from __future__ import annotations

import numpy as np

# natural coordinates of local quad nodes 0..3 (counter-clockwise)
QUAD_ETA = np.array([-1.0, 1.0, 1.0, -1.0])
QUAD_ZETA = np.array([-1.0, -1.0, 1.0, 1.0])
# 2-point Gauss abscissae (weights 1): exact for the bilinear N_k times the linear det J
GAUSS_1D = np.array([-1.0, 1.0]) / np.sqrt(3.0)


def signed_area2(corners: np.ndarray) -> np.ndarray:
    """(...,) twice the signed shoelace area of polygons ``corners`` (..., k, 2) [m^2].

    Positive for counter-clockwise vertices, negative for clockwise ones: callers that orient
    quads need the sign, so the factor 1/2 and abs() are left to them (see polygon_area).
    """
    c = np.asarray(corners)
    y, z = c[..., 0], c[..., 1]
    # sum over the edges k -> k+1 of y_k z_{k+1} - y_{k+1} z_k, in vertex order
    return np.sum(y * np.roll(z, -1, axis=-1) - np.roll(y, -1, axis=-1) * z, axis=-1)


def polygon_area(corners: np.ndarray) -> np.ndarray:
    """(...,) area of polygons ``corners`` (..., k, 2) in either orientation [m^2]."""
    return 0.5 * np.abs(signed_area2(corners))


def edge_lengths(corners: np.ndarray) -> np.ndarray:
    """(..., k) length of edge k -> k+1 of polygons ``corners`` (..., k, 2) [m]."""
    c = np.asarray(corners)
    return np.linalg.norm(np.roll(c, -1, axis=-2) - c, axis=-1)


def _corner_edges(corners: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The edge vectors (..., 4, 2) [m] from each corner to the next and to the previous one."""
    c = np.asarray(corners)
    return np.roll(c, -1, axis=-2) - c, np.roll(c, 1, axis=-2) - c


def scaled_jacobian(corners: np.ndarray, orientation_free: bool = False) -> np.ndarray:
    """(..., 4) scaled Jacobian of each corner of quads ``corners`` (..., 4, 2) (dimensionless).

    The cross product of the two edges at a corner (to the next corner, then to the previous
    one) over their lengths: sin of the corner angle, 1 for a rectangle, <= 0 at a reflex or
    degenerate corner, negative everywhere for a clockwise quad. With ``orientation_free`` a
    clockwise quad (summed cross products < 0) has its values negated, so that only the shape is
    judged (for cells whose orientation is fixed later).
    """
    e_next, e_prev = _corner_edges(corners)
    cross = e_next[..., 0] * e_prev[..., 1] - e_next[..., 1] * e_prev[..., 0]
    sj = cross / (np.linalg.norm(e_next, axis=-1) * np.linalg.norm(e_prev, axis=-1))
    if orientation_free:
        return np.where(np.sum(cross, axis=-1, keepdims=True) < 0, -sj, sj)
    return sj


def corner_angles(corners: np.ndarray) -> np.ndarray:
    """(..., 4) interior angle at each corner of quads ``corners`` (..., 4, 2) [deg]."""
    e_next, e_prev = _corner_edges(corners)
    cosang = np.sum(e_next * e_prev, axis=-1) / (
        np.linalg.norm(e_next, axis=-1) * np.linalg.norm(e_prev, axis=-1))
    # rounding can put a straight corner's cosine just outside [-1, 1]
    return np.degrees(np.arccos(np.clip(cosang, -1, 1)))


def shape_functions(eta: float, zeta: float) -> np.ndarray:
    """(4,) bilinear shape functions N_k at the natural point (eta, zeta) (dimensionless)."""
    return (1.0 + eta * QUAD_ETA) * (1.0 + zeta * QUAD_ZETA) / 4.0


def jacobian(corners: np.ndarray, eta: float, zeta: float) -> tuple[np.ndarray, np.ndarray]:
    """The quad map's Jacobian at the natural point (eta, zeta) for quads ``corners`` (nq, 4, 2).

    Returns ``jac`` (nq, 2, 2) with ``jac[q, i, j] = d(y, z)_j / d(eta, zeta)_i`` [m] (det J is
    the area per unit natural area, a quarter of the area for a parallelogram; positive inside
    a valid counter-clockwise quad) and ``dn`` (2, 4) the natural derivatives dN_k/d(eta, zeta).
    """
    dn_deta = QUAD_ETA * (1.0 + zeta * QUAD_ZETA) / 4.0
    dn_dzeta = QUAD_ZETA * (1.0 + eta * QUAD_ETA) / 4.0
    dn = np.stack([dn_deta, dn_dzeta])  # (2, 4)
    jac = np.einsum("ik,qkj->qij", dn, corners)
    return jac, dn


def shape_integrals(corners: np.ndarray) -> np.ndarray:
    """(nq, 4) ``int N_k dA`` over each quad ``corners`` (nq, 4, 2) by 2x2 Gauss [m^2].

    Exact for a bilinear quad (N_k det J is at most biquadratic); the row sum is the signed
    area, and each entry is a quarter of it for a parallelogram. This is each node's share of
    the quad in the row-sum lumped mass and in the dashpot face areas. Signed like det J:
    negative for a clockwise quad.
    """
    c = np.asarray(corners)
    out = np.zeros(c.shape[:2])
    for eta in GAUSS_1D:
        for zeta in GAUSS_1D:
            jac, _ = jacobian(c, eta, zeta)
            out += np.linalg.det(jac)[:, None] * shape_functions(eta, zeta)[None, :]
    return out
