"""Point location in the extruded mesh and trilinear interpolation of nodal fields.

A point (x, y, z) is located at setup, in numpy (geometry is static): the x-slab from the uniform
x spacing, the section quad by a bounding-box filter followed by the inverse bilinear
(isoparametric) map solved with Newton's method. The result is, for every point, the 8 nodes of
the containing hex8 and their shape-function values ``N_a(point)``. The same weights serve two
purposes:

* receivers: ``u(point) = sum_a N_a u_a`` (exact for fields that are linear in each element);
* point loads: consistent nodal forces ``f_a = N_a F`` (see ``loads.py``).

Flat node index used here: ``j * n_x_nodes + ix`` (section node j, x-node ix), which is the
row-major index into the last two axes of the canonical field ``(3, n2, n_x_nodes)``.
"""

from __future__ import annotations

from collections.abc import Sequence

import jax.numpy as jnp
import numpy as np

from vtts_jax.config import ConfigError
from vtts_jax.soil.mesh.point_weights import PointWeights
from vtts_jax.soil.mesh.types import ExtrudedMesh

# Reference corners of the bilinear quad in the counter-clockwise node order of the section.
_R = np.array([-1.0, 1.0, 1.0, -1.0])
_S = np.array([-1.0, -1.0, 1.0, 1.0])

#: Relative tolerance (in reference coordinates) for a point on an element face to count as inside.
_INSIDE_TOL = 1e-9


def quad_shape(r: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Bilinear shape functions of the 4-node quad at reference (r, s) -> (..., 4)."""
    r = np.asarray(r, dtype=float)[..., None]
    s = np.asarray(s, dtype=float)[..., None]
    return 0.25 * (1.0 + _R * r) * (1.0 + _S * s)


def _inverse_bilinear(corners: np.ndarray, p: np.ndarray, iters: int = 30) -> np.ndarray:
    """Reference coordinates (r, s) of point ``p`` (2,) in each quad of ``corners`` (k, 4, 2)."""
    rs = np.zeros((corners.shape[0], 2))
    for _ in range(iters):
        r, s = rs[:, 0], rs[:, 1]
        n = quad_shape(r, s)  # (k, 4)
        dn_dr = 0.25 * _R * (1.0 + _S * s[:, None])
        dn_ds = 0.25 * _S * (1.0 + _R * r[:, None])
        x = np.einsum("ka,kad->kd", n, corners)
        jac = np.stack(
            [np.einsum("ka,kad->kd", dn_dr, corners), np.einsum("ka,kad->kd", dn_ds, corners)],
            axis=2,
        )  # (k, 2 [y, z], 2 [r, s])
        res = p[None, :] - x
        step = np.linalg.solve(jac, res[..., None])[..., 0]
        rs = rs + step
        # Far-away candidates can run off; clamp keeps Newton bounded (they are rejected anyway).
        rs = np.clip(rs, -3.0, 3.0)
        if np.max(np.abs(step)) < 1e-14:
            break
    return rs


def model_bounds(mesh: ExtrudedMesh) -> tuple[tuple[float, float], ...]:
    """((x_min, x_max), (y_min, y_max), (z_min, z_max)) of the mesh [m]."""
    yz = mesh.section_nodes
    return (
        (float(mesh.x_nodes[0]), float(mesh.x_nodes[-1])),
        (float(yz[:, 0].min()), float(yz[:, 0].max())),
        (float(yz[:, 1].min()), float(yz[:, 1].max())),
    )


def _bounds_text(mesh: ExtrudedMesh) -> str:
    (x0, x1), (y0, y1), (z0, z1) = model_bounds(mesh)
    return f"x in [{x0:g}, {x1:g}], y in [{y0:g}, {y1:g}], z in [{z0:g}, {z1:g}] m"


def locate_points(
    mesh: ExtrudedMesh, points: np.ndarray, keys: Sequence[str] | None = None
) -> PointWeights:
    """Locate ``points`` (P, 3) [m] in ``mesh`` and return their hex8 interpolation weights.

    ``keys`` (one per point, e.g. ``"receivers[2]"``) name the points in the error raised for a
    point outside the model: a :class:`ConfigError` naming the key, the point and the model's
    bounds. A point inside the bounding box but not inside any element (e.g. in the air inside
    the tunnel) is refused the same way.
    """
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    if pts.shape[1] != 3:
        raise ValueError("points must have shape (P, 3)")
    keys = list(keys) if keys is not None else [f"points[{i}]" for i in range(len(pts))]
    if not isinstance(mesh, ExtrudedMesh):
        return _locate_order_n(mesh, pts, keys)
    x_nodes = mesh.x_nodes
    dx = mesh.dx
    nxn = mesh.n_x_nodes
    corners_all = mesh.section_nodes[mesh.section_quads]  # (nq, 4, 2)
    lo = corners_all.min(axis=1)
    hi = corners_all.max(axis=1)
    size = np.max(hi - lo)
    eps = 1e-9 * max(size, 1.0)
    nodes_out = np.empty((len(pts), 8), dtype=np.int32)
    w_out = np.empty((len(pts), 8))
    cache: dict[tuple[float, float], tuple[int, np.ndarray]] = {}
    for p_i, (p, key) in enumerate(zip(pts, keys, strict=True)):
        x, y, z = p
        if not (x_nodes[0] - eps <= x <= x_nodes[-1] + eps):
            raise ConfigError(
                f"{key} = ({x:g}, {y:g}, {z:g}) is outside the model: allowed {_bounds_text(mesh)}"
            )
        found = cache.get((y, z))
        if found is None:
            cand = np.flatnonzero(np.all((lo - eps <= [y, z]) & ([y, z] <= hi + eps), axis=1))
            found = None
            if cand.size:
                rs = _inverse_bilinear(corners_all[cand], np.array([y, z]))
                ok = np.all(np.abs(rs) <= 1.0 + _INSIDE_TOL, axis=1)
                if np.any(ok):
                    k = int(np.flatnonzero(ok)[0])
                    found = (int(cand[k]), quad_shape(rs[k, 0], rs[k, 1]))
            if found is None:
                raise ConfigError(
                    f"{key} = ({x:g}, {y:g}, {z:g}) is outside the model (not inside any "
                    f"element of the cross-section): allowed {_bounds_text(mesh)}, in the soil "
                    "or the tunnel structure"
                )
            cache[(y, z)] = found
        q, n2d = found
        ix = int(np.clip(np.floor((x - x_nodes[0]) / dx), 0, nxn - 2))
        t = float(np.clip((x - x_nodes[ix]) / dx, 0.0, 1.0))
        sec = mesh.section_quads[q]
        nodes_out[p_i, :4] = sec * nxn + ix
        nodes_out[p_i, 4:] = sec * nxn + ix + 1
        w_out[p_i, :4] = n2d * (1.0 - t)
        w_out[p_i, 4:] = n2d * t
    return PointWeights(jnp.asarray(nodes_out), jnp.asarray(w_out), pts.copy())


def _locate_order_n(sem, pts: np.ndarray, keys: list[str]) -> PointWeights:
    """An order-N mesh's weights (its element basis, ``sem_locate.node_points``), with the
    hex8 path's ConfigError naming the key for a point outside the model."""
    from vtts_jax.soil.fem.sem_locate import node_points

    try:
        return node_points(sem, pts, keys)
    except ValueError as err:
        raise ConfigError(f"{err}: outside the model, allowed {_bounds_text(sem)}, in the "
                          "soil or the tunnel structure") from None


def section_weights(
    mesh: ExtrudedMesh, y: float, z: float, key: str
) -> tuple[np.ndarray, np.ndarray]:
    """Section quad nodes (4,) and bilinear weights (4,) of the point (y, z) (for moving loads)."""
    pw = locate_points(mesh, np.array([[mesh.x_nodes[0], y, z]]), [key])
    nodes = np.asarray(pw.nodes)[0, :4] // mesh.n_x_nodes
    weights = np.asarray(pw.weights)[0, :4]
    return nodes, weights


def line_receivers(start: Sequence[float], stop: Sequence[float], n: int) -> np.ndarray:
    """``n`` points evenly spaced from ``start`` to ``stop`` (both included) -> (n, 3) [m]."""
    return np.linspace(np.asarray(start, float), np.asarray(stop, float), int(n))

