"""Point location in order-N extruded meshes whose section elements may be curved.

A section element's bilinear corner map is its map only when it is straight-sided
(``ExtrudedSem.from_extruded``). After ``sem_curved.curve_sections`` the map is the
isoparametric one, the order-N Lagrange interpolant of the element's (N+1)^2 section nodes,
and an inverse of the corner map would give a point near an arc the wrong reference
coordinates (or the wrong element). :func:`locate_points` inverts the isoparametric map by
Newton's method (from the corner map's inverse as the start).

Set-up code (numpy, never traced); vectorised over all (point, candidate element) pairs.
"""

from __future__ import annotations

from collections.abc import Sequence

import jax.numpy as jnp
import numpy as np

from vtts_jax.soil.fem import gll
from vtts_jax.soil.fem.sem_extruded import ExtrudedSem
from vtts_jax.soil.mesh.point_weights import PointWeights

#: accept a point in an element when |r|, |s| <= 1 + INSIDE_TOL
INSIDE_TOL = 1e-9
#: bounding-box padding, as a fraction of the element's box size: GLL nodes need not be the
#: extreme points of a curved edge (an arc bulges past the chord between two nodes)
BOX_PAD = 0.1
#: entries of the (points, elements) candidate table per chunk of points
CHUNK_CELLS = 4_000_000


def _basis(n: int, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(l (k, N+1), dl/dr (k, N+1)) of the order-n GLL Lagrange basis at points r (k,).

    The derivative is ``l_j'(r) = sum_i l_i(r) D[i, j]``: l_j' has degree N - 1, so its
    interpolant through the GLL points is exact, and it has no singularity at a node.
    """
    lr = gll.lagrange_weights(n, r)
    return lr, lr @ gll.derivative_matrix(n)


def _newton(n: int, xe: np.ndarray, target: np.ndarray, rs: np.ndarray,
            iters: int = 40) -> tuple[np.ndarray, np.ndarray]:
    """Reference (r, s) (k, 2) with ``X_e(r, s) = target`` for lattices ``xe`` (k, n+1, n+1, 2).

    ``X_e(r, s) = sum_ab l_a(r) l_b(s) xe[a, b]`` [m]. Newton from ``rs`` (k, 2), clamped to
    [-3, 3] (far candidates can run off; they are rejected by the caller). Returns (rs,
    residual |X_e(rs) - target| (k,) [m]).
    """
    rs = np.array(rs, dtype=np.float64, copy=True)
    for _ in range(iters):
        la, da = _basis(n, rs[:, 0])
        lb, db = _basis(n, rs[:, 1])
        x = np.einsum("ka,kb,kabd->kd", la, lb, xe)
        jac = np.stack([np.einsum("ka,kb,kabd->kd", da, lb, xe),
                        np.einsum("ka,kb,kabd->kd", la, db, xe)], axis=2)  # (k, d, [r, s])
        res = target - x
        # a singular Jacobian (a far-off candidate's extrapolated map) must not stop the others
        ok = np.abs(np.linalg.det(jac)) > 1e-300
        step = np.zeros_like(rs)
        step[ok] = np.linalg.solve(jac[ok], res[ok][..., None])[..., 0]
        rs = np.clip(rs + step, -3.0, 3.0)
        if np.max(np.abs(step), initial=0.0) < 1e-15:
            break
    la, _ = _basis(n, rs[:, 0])
    lb, _ = _basis(n, rs[:, 1])
    x = np.einsum("ka,kb,kabd->kd", la, lb, xe)
    return rs, np.linalg.norm(target - x, axis=1)


def _section_reference(sem: ExtrudedSem, yz: np.ndarray, keys: Sequence[str],
                       pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(element (P,), reference (r, s) (P, 2)) of section points ``yz`` (P, 2) [m].

    Candidates: the padded bounding box of each element's section nodes. Newton first on the
    corners' bilinear map (order 1, the start ``receivers._inverse_bilinear`` would give),
    then on the order-N interpolant. The first candidate (lowest element number) with
    |r|, |s| <= 1 + 1e-9 and a converged residual is taken.
    """
    n, el = sem.order, sem.section_elements
    xe = sem.section_nodes[el]  # (nq, p, p, 2)
    lo, hi = xe.min(axis=(1, 2)), xe.max(axis=(1, 2))
    size = np.max(hi - lo, axis=1)  # (nq,)
    pad = (BOX_PAD * size + 1e-9 * max(float(size.max()), 1.0))[:, None]
    inside = np.all((lo[None] - pad[None] <= yz[:, None]) & (yz[:, None] <= hi[None] + pad[None]),
                    axis=2)  # (P, nq)
    ip, q = np.nonzero(inside)  # sorted by point, then element
    corners = xe[:, [0, n]][:, :, [0, n]]  # (nq, 2, 2, 2): the order-1 lattice
    rs0, _ = _newton(1, corners[q], yz[ip], np.zeros((len(q), 2)))
    rs, res = _newton(n, xe[q], yz[ip], rs0)
    ok = np.all(np.abs(rs) <= 1.0 + INSIDE_TOL, axis=1) & (res <= 1e-9 * np.maximum(size[q], 1.0))
    elem = np.full(len(yz), -1)
    ref = np.zeros((len(yz), 2))
    for k in np.flatnonzero(ok)[::-1]:  # reversed: the lowest element number is written last
        elem[ip[k]] = q[k]
        ref[ip[k]] = np.clip(rs[k], -1.0, 1.0)
    missing = np.flatnonzero(elem < 0)
    if missing.size:
        i = int(missing[0])
        x, y, z = pts[i]
        raise ValueError(f"{keys[i]} = ({x:g}, {y:g}, {z:g}) is not inside any section element")
    return elem, ref


def locate_points(sem: ExtrudedSem, pts: np.ndarray, keys: Sequence[str]
                  ) -> tuple[np.ndarray, np.ndarray]:
    """(nodes (P, (N+1)^3) int32, weights (P, (N+1)^3)) of points ``pts`` (P, 3) (x, y, z) [m].

    The flat indexing of ``sem_system.node_points`` (node ``j * nxn + ix``, local
    order (a, b, c) with c innermost; weights ``l_a(r) l_b(s) l_c(zeta)``), for isoparametric
    section elements: the section reference coordinates invert the order-N interpolant of
    the element's nodes (:func:`_section_reference`), x by slab from the uniform spacing. For
    straight-sided elements this is the bilinear inverse (the reference the tests compare with).
    Raises ValueError naming the key of a point outside the model (x range or section).
    """
    pts = np.atleast_2d(np.asarray(pts, dtype=np.float64))
    keys = list(keys)
    if pts.shape[1] != 3 or len(keys) != len(pts):
        raise ValueError("pts must have shape (P, 3) with one key per point")
    n, p1, nxn = sem.order, sem.order + 1, sem.n_x_nodes
    x0, x1 = float(sem.x_nodes[0]), float(sem.x_nodes[-1])
    span = float(np.ptp(sem.section_nodes, axis=0).max())
    eps = 1e-9 * max(span, 1.0)
    bad = np.flatnonzero((pts[:, 0] < x0 - eps) | (pts[:, 0] > x1 + eps))
    if bad.size:
        i = int(bad[0])
        x, y, z = pts[i]
        raise ValueError(f"{keys[i]} = ({x:g}, {y:g}, {z:g}): x outside [{x0:g}, {x1:g}] m")
    # the candidate filter is a (points, elements) boolean table: chunk the points so that it
    # stays near CHUNK_CELLS entries however many receivers a large mesh gets
    step = max(1, CHUNK_CELLS // max(sem.n_section_elements, 1))
    parts = [_section_reference(sem, pts[i:i + step, 1:], keys[i:i + step], pts[i:i + step])
             for i in range(0, len(pts), step)]
    q = np.concatenate([part[0] for part in parts])
    rs = np.concatenate([part[1] for part in parts])
    x = pts[:, 0]
    slab = np.clip(np.floor((x - x0) / sem.dx), 0, sem.n_slabs - 1).astype(np.int64)
    zeta = np.clip(2.0 * (x - (x0 + slab * sem.dx)) / sem.dx - 1.0, -1.0, 1.0)
    la, lb, lc = (gll.lagrange_weights(n, c) for c in (rs[:, 0], rs[:, 1], zeta))
    ix = slab[:, None] * n + np.arange(p1)[None, :]  # (P, p)
    sec = sem.section_elements[q]  # (P, p, p)
    nodes = (sec[:, :, :, None] * nxn + ix[:, None, None, :]).reshape(len(pts), -1)
    weights = (la[:, :, None, None] * lb[:, None, :, None] * lc[:, None, None, :])
    return nodes.astype(np.int32), weights.reshape(len(pts), -1)


__all__ = ["locate_points"]


def node_points(sem: ExtrudedSem, points, keys: Sequence[str] | None = None) -> PointWeights:
    """Receiver weights of ``points`` (P, 3) [m] in the order-N mesh, as a ``PointWeights``.

    Each point's section element and reference coordinates come from :func:`locate_points`
    (a bounding-box filter, then Newton on
    the element's own order-N map, so curved elements are inverted exactly), its slab from the
    uniform x spacing; the weights are ``l_a(r) l_b(s) l_c(zeta)`` over the element's (N+1)^3
    nodes, flat node index ``j * nxn + ix``. Sampling is exact for fields that are polynomials
    of degree <= N in each reference coordinate. A point on an element face takes the first
    element found (the interpolants agree there).
    """
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    if pts.shape[1] != 3:
        raise ValueError("points must have shape (P, 3)")
    keys = list(keys) if keys is not None else [f"points[{i}]" for i in range(len(pts))]
    nodes, weights = locate_points(sem, pts, keys)
    return PointWeights(jnp.asarray(nodes), jnp.asarray(weights), pts.copy())
