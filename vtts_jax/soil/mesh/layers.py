"""Which soil layer holds a point or a cell of the cross-section (numpy; the mesher's helpers).

Layers are ``spec.layers`` (top, bottom [m below the surface], material); an interface depth
belongs to the layer below it. Cells cut by an interface take the layer holding most of their
area (:func:`soil_material_by_area`, with :func:`clip_area_above`).
"""

from __future__ import annotations

import numpy as np

from vtts_jax.soil.mesh import quad
from vtts_jax.soil.mesh.config import GeometrySpec


def layer_of_depth(spec: GeometrySpec, depth_m: np.ndarray) -> np.ndarray:
    """Index into spec.layers of each depth [m below surface] (interfaces belong below)."""
    bottoms = np.array([b for _, b, _ in spec.layers])
    return np.minimum(np.searchsorted(bottoms, depth_m, side="right"), len(bottoms) - 1)


def soil_material(spec: GeometrySpec, names: list[str], zc: np.ndarray) -> np.ndarray:
    layer = layer_of_depth(spec, -zc)
    layer_mat = np.array([names.index(m) for _, _, m in spec.layers])
    return layer_mat[layer]


def soil_material_by_area(spec: GeometrySpec, names: list[str], polys: np.ndarray) -> np.ndarray:
    """Layer material of each cell (k, 4, 2): the layer holding most of its area.

    For a cell that an interface crosses (a staircase cell in the O-grid) this minimises the
    cell's misassigned area (at most half the cell); elsewhere it equals the centroid rule.
    """
    mat = soil_material(spec, names, polys.mean(axis=1)[:, 1])
    layer_mat = np.array([names.index(m) for _, _, m in spec.layers])
    for c in range(len(polys)):
        z = polys[c, :, 1]
        crossed = [i for i, (top, bottom, _) in enumerate(spec.layers)
                   if z.min() < -top - 1e-9 and z.max() > -bottom + 1e-9]
        if len(crossed) < 2:
            continue
        areas = [clip_area_above(polys[c], -spec.layers[i][1])
                 - clip_area_above(polys[c], -spec.layers[i][0]) for i in crossed]
        mat[c] = layer_mat[crossed[int(np.argmax(areas))]]
    return mat


def clip_area_above(poly: np.ndarray, z0: float) -> float:
    """Area of the part of polygon ``poly`` (k, 2) with z > z0 (Sutherland-Hodgman)."""
    out = []
    k = len(poly)
    for i in range(k):
        p, q = poly[i], poly[(i + 1) % k]
        pin, qin = p[1] > z0, q[1] > z0
        if pin:
            out.append(p)
        if pin != qin:
            t = (z0 - p[1]) / (q[1] - p[1])
            out.append(p + t * (q - p))
    if len(out) < 3:
        return 0.0
    return quad.polygon_area(np.array(out))
