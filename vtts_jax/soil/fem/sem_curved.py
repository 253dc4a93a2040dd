"""Curved (isoparametric) section elements for the order-N extruded spectral element.

``ExtrudedSem.from_extruded`` places the GLL nodes of every section quad by its bilinear map,
so the tunnel's lining, whose rings are true circles, is meshed as a polygon: a geometric error
of order (h / R)^2 that no polynomial order removes. :func:`curve_sections` moves the GLL nodes
of every section edge that is an arc of a known circle onto that arc (at GLL-spaced angles) and
re-places each affected element's interior nodes by Gordon-Hall transfinite interpolation of
its four edges, so the element map (the order-N Lagrange interpolant of its nodes) represents
the circle to order N: the lining area converges exponentially in N (docs/soil_sem.md, "Curved
sections"). Numbering and topology are those of ``from_extruded``; only ``section_nodes``
changes, and the kernel (``sem_extruded.make_internal_force``) takes any node coordinates.

:func:`tunnel_circles` gives the circles of the built-in tunnel mesh (``soil/mesh/tunnel.py``):
the lining rings only. The soil ring between the outer circle and the O-grid block is a linear
blend of the circle and the block's perimeter, whose intermediate rings are not circles.

Plain numpy, set-up only (never traced).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from vtts_jax.soil.fem import gll
from vtts_jax.soil.fem.sem_extruded import ExtrudedSem
from vtts_jax.soil.mesh.config import GeometrySpec
from vtts_jax.soil.mesh.tunnel import tunnel_centres

#: relative distance tolerance |dist - r| <= ON_CIRCLE_RTOL r of a node "on" a circle
ON_CIRCLE_RTOL = 1e-9


@dataclass(frozen=True)
class Circle:
    """A circle in the section plane: ``centre`` (y, z) [m] and ``radius`` [m]."""

    centre: tuple[float, float]
    radius: float


def tunnel_circles(spec: GeometrySpec) -> tuple[Circle, ...]:
    """Every true circle of the built-in tunnel mesh of ``spec``.

    For each tunnel centre (y_c, -centre_depth): the lining rings, radii
    ``linspace(inner_radius, outer_radius, lining_elements + 1)`` [m] (``tunnel.ring_nodes``).
    Empty for a half-space (``spec.tunnel`` None) and for a user section file (its geometry is
    the file's, not the tunnel table's).
    """
    if spec.tunnel is None or spec.section is not None:
        return ()
    tn = spec.tunnel
    zc = -float(tn["centre_depth"])
    radii = np.linspace(float(tn["inner_radius"]), float(tn["outer_radius"]),
                        int(spec.mesh["lining_elements"]) + 1)
    return tuple(Circle((yc, zc), float(r)) for yc in tunnel_centres(tn) for r in radii)


# local (a, b) of the element's corners 0..3 at reference (-1,-1), (1,-1), (1,1), (-1,1)
def _corner_ab(n: int) -> tuple[tuple[int, int], ...]:
    return ((0, 0), (n, 0), (n, n), (0, n))


def _edge_ab(n: int, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Local (a, b) of the N - 1 interior nodes of local edge k (corner k -> corner k + 1)."""
    ab = _corner_ab(n)
    (a0, b0), (a1, b1) = ab[k], ab[(k + 1) % 4]
    t = np.arange(1, n)
    return a0 + (a1 - a0) // n * t, b0 + (b1 - b0) // n * t


def _wrap(angle: np.ndarray) -> np.ndarray:
    """Angle [rad] wrapped into (-pi, pi]."""
    return np.pi - np.mod(np.pi - angle, 2.0 * np.pi)


def _edges(sem: ExtrudedSem) -> tuple[np.ndarray, np.ndarray]:
    """(keys (ne, 2) corner pairs low < high, ids (ne, N-1) interior node ids low -> high).

    One row per distinct section edge, in the numbering convention of ``from_extruded``: an
    edge's interior nodes run from its lower to its higher corner number.
    """
    n, el = sem.order, sem.section_elements
    ab = _corner_ab(n)
    keys, ids = [], []
    for k in range(4):
        v0 = el[:, ab[k][0], ab[k][1]]
        v1 = el[:, ab[(k + 1) % 4][0], ab[(k + 1) % 4][1]]
        a_t, b_t = _edge_ab(n, k)
        along = el[:, a_t, b_t]  # (nq, N-1), corner k -> corner k + 1
        flip = v0 > v1
        along = np.where(flip[:, None], along[:, ::-1], along)
        keys.append(np.stack([np.minimum(v0, v1), np.maximum(v0, v1)], axis=1))
        ids.append(along)
    keys, ids = np.concatenate(keys), np.concatenate(ids)
    keys, first = np.unique(keys, axis=0, return_index=True)
    return keys, ids[first]


def _arc_edges(yz: np.ndarray, corner_ids: np.ndarray, keys: np.ndarray,
               circle: Circle) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Edges of ``keys`` that are arcs of ``circle``: (edge rows, start angle, signed span).

    An edge is an arc when both corners lie on the circle (|dist - r| <= 1e-9 r) and no other
    section corner on it lies angularly between them the short way: two corners of one ring
    are then neighbours along it, while a chord (the base's track level, a diagonal) skips the
    ring nodes in between and stays straight. Angles [rad] from the low corner's.
    """
    c, r = np.asarray(circle.centre, float), float(circle.radius)
    d = yz[corner_ids] - c
    on = np.abs(np.hypot(d[:, 0], d[:, 1]) - r) <= ON_CIRCLE_RTOL * r
    on_ids = corner_ids[on]
    theta = np.full(yz.shape[0], np.nan)
    theta[on_ids] = np.arctan2(d[on, 1], d[on, 0])
    rows = np.flatnonzero(~np.isnan(theta[keys[:, 0]]) & ~np.isnan(theta[keys[:, 1]]))
    t0 = theta[keys[rows, 0]]
    span = _wrap(theta[keys[rows, 1]] - t0)
    # angular offset of every on-circle corner from each candidate's start, in the span's sense
    off = _wrap(theta[on_ids][None, :] - t0[:, None]) * np.sign(span)[:, None]
    own = (on_ids[None, :] == keys[rows, :1]) | (on_ids[None, :] == keys[rows, 1:])
    tol = 1e-12 * np.pi
    between = (off > tol) & (off < np.abs(span)[:, None] - tol) & ~own
    keep = ~between.any(axis=1)
    return rows[keep], t0[keep], span[keep]


def _gordon_hall(edges_b, edges_r, edges_t, edges_l, xi: np.ndarray) -> np.ndarray:
    """Interior lattice nodes (k, N-1, N-1, 2) of elements from their four edges.

    Edges (k, N+1, 2) in local order: bottom b = 0 and top b = N along a, left a = 0 and right
    a = N along b. Gordon-Hall (transfinite) interpolation on the GLL lattice:
    ``X = P_a + P_b - P_a P_b`` with linear blends in each reference direction and the bilinear
    corner correction; it reproduces all four edges and, for straight edges, is the bilinear
    map (so a straight element keeps its from_extruded nodes to round-off).
    """
    u = 0.5 * (1.0 + xi)[None, :, None, None]  # along a
    v = 0.5 * (1.0 + xi)[None, None, :, None]  # along b
    b, t = edges_b[:, :, None], edges_t[:, :, None]
    left, right = edges_l[:, None, :], edges_r[:, None, :]
    c00, c10 = edges_b[:, None, None, 0], edges_b[:, None, None, -1]
    c01, c11 = edges_t[:, None, None, 0], edges_t[:, None, None, -1]
    x = ((1 - v) * b + v * t + (1 - u) * left + u * right
         - ((1 - u) * (1 - v) * c00 + u * (1 - v) * c10 + (1 - u) * v * c01 + u * v * c11))
    return x[:, 1:-1, 1:-1]


def curve_sections(sem: ExtrudedSem, circles) -> ExtrudedSem:
    """``sem`` with its section elements bent onto ``circles`` (sequence of :class:`Circle`).

    The GLL nodes of every section edge that is an arc of a circle (:func:`_arc_edges`) are
    moved onto it at the angles ``theta_0 + (1 + xi_t) / 2 * span``, computed once per edge in
    its canonical (low -> high corner) direction; the interior nodes of every element touching
    such an edge are re-placed by Gordon-Hall interpolation of its four edges. Other elements
    keep their nodes bitwise (Gordon-Hall of four straight edges is their bilinear placement).
    Numbering, corners, materials and x are unchanged. An edge on two circles (coincident
    circles) takes the first. The result is checked for nothing here: ``sem_extruded.geometry``
    raises on a non-positive Jacobian.
    """
    n = sem.order
    xi, _ = gll.nodes_weights(n)
    yz = np.array(sem.section_nodes, dtype=np.float64, copy=True)
    if n == 1 or not circles:  # no edge-interior nodes to move
        return dataclasses.replace(sem, section_nodes=yz)
    el = sem.section_elements
    ab = _corner_ab(n)
    corners = np.stack([el[:, a, b] for a, b in ab], axis=1)  # (nq, 4)
    corner_ids = np.unique(corners)
    keys, edge_ids = _edges(sem)
    done = np.zeros(len(keys), dtype=bool)
    for circle in circles:
        rows, t0, span = _arc_edges(yz, corner_ids, keys, circle)
        fresh = ~done[rows]
        rows, t0, span = rows[fresh], t0[fresh], span[fresh]
        ang = t0[:, None] + 0.5 * (1.0 + xi[None, 1:-1]) * span[:, None]  # (ne, N-1)
        c = np.asarray(circle.centre, float)
        yz[edge_ids[rows]] = c + circle.radius * np.stack([np.cos(ang), np.sin(ang)], axis=-1)
        done[rows] = True
    moved = np.zeros(yz.shape[0], dtype=bool)
    moved[edge_ids[done].ravel()] = True
    bent = np.flatnonzero(moved[el].any(axis=(1, 2)))
    e = el[bent]
    inner = _gordon_hall(yz[e[:, :, 0]], yz[e[:, n, :]], yz[e[:, :, n]], yz[e[:, 0, :]], xi)
    yz[e[:, 1:n, 1:n]] = inner
    return dataclasses.replace(sem, section_nodes=yz)


__all__ = ["ON_CIRCLE_RTOL", "Circle", "curve_sections", "tunnel_circles"]
