"""The extruded hexahedral mesh shared by the soil modules.

A 2D cross-section mesh of quadrilaterals in the (y, z) plane is extruded uniformly along the
track axis x. Every 3D element is (x-slab ``i``, section quad ``q``); every 3D node is (x-node
``i``, section node ``j``).

Canonical field layout: a nodal vector field (displacement, velocity, force) is an array of shape
``(3, n_section_nodes, n_x_nodes)``: component (x, y, z), section node, x-node. x is the innermost
(contiguous) axis, so the two faces of an x-slab are the shifted slices ``[..., :-1]`` and
``[..., 1:]``.

Hex8 local node order (as VTK_HEXAHEDRON): the section quad's four nodes ``q0..q3`` at x-node ``i``
are local nodes 0..3, the same four at ``i + 1`` are local nodes 4..7. Section quads are stored
counter-clockwise in (y, z), which makes the hex right-handed in (x, y, z).

Geometry is plain numpy (it is static: never traced, never differentiated). Material properties
live elsewhere (``materials.py``) as JAX pytrees, indexed by ``section_material``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True)
class ExtrudedMesh:
    """A cross-section quad mesh extruded along x.

    Attributes:
        section_nodes: (n2, 2) float64, (y, z) of each section node [m]; z = 0 is the surface.
        section_quads: (nq, 4) int, section-node indices of each quad, counter-clockwise in (y, z).
        section_material: (nq,) int, material index of each quad (constant along x).
        x_nodes: (nx + 1,) float64, x of each node plane [m]; uniform spacing.
        material_names: name of each material index.
        symmetric_y0: True for a half model (y >= 0) whose plane y = 0 is a symmetry plane.
        node_sets: named sets of section-node indices (e.g. "surface", "bottom").
    """

    section_nodes: np.ndarray
    section_quads: np.ndarray
    section_material: np.ndarray
    x_nodes: np.ndarray
    material_names: tuple[str, ...]
    symmetric_y0: bool = False
    node_sets: dict[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        dx = np.diff(self.x_nodes)
        if dx.size == 0 or np.any(dx <= 0):
            raise ValueError("x_nodes must be strictly increasing with at least two planes")
        if not np.allclose(dx, dx[0], rtol=1e-9, atol=0.0):
            raise ValueError("x_nodes must be uniformly spaced (extrusion is uniform along x)")
        if self.section_quads.ndim != 2 or self.section_quads.shape[1] != 4:
            raise ValueError("section_quads must have shape (nq, 4)")
        if self.section_material.shape != (self.section_quads.shape[0],):
            raise ValueError("section_material must have one entry per section quad")

    # -- sizes -------------------------------------------------------------------------------
    @property
    def n_section_nodes(self) -> int:
        return int(self.section_nodes.shape[0])

    @property
    def n_section_quads(self) -> int:
        return int(self.section_quads.shape[0])

    @property
    def n_x_nodes(self) -> int:
        return int(self.x_nodes.shape[0])

    @property
    def n_x_elements(self) -> int:
        return self.n_x_nodes - 1

    @property
    def dx(self) -> float:
        """Element length along x [m]."""
        return float(self.x_nodes[1] - self.x_nodes[0])

    @property
    def n_nodes(self) -> int:
        return self.n_section_nodes * self.n_x_nodes

    @property
    def n_elements(self) -> int:
        return self.n_section_quads * self.n_x_elements

    @property
    def field_shape(self) -> tuple[int, int, int]:
        """Shape of a nodal vector field in the canonical layout."""
        return (3, self.n_section_nodes, self.n_x_nodes)

    # -- 3D views (for IO, receivers, tests; not for the hot loop) --------------------------
    def node_id(self, ix: np.ndarray, j: np.ndarray) -> np.ndarray:
        """Flat 3D node id of (x-node ``ix``, section node ``j``): ``ix * n2 + j``."""
        return np.asarray(ix) * self.n_section_nodes + np.asarray(j)

    def nodes(self) -> np.ndarray:
        """(n_nodes, 3) coordinates (x, y, z) [m], flat ids as :meth:`node_id`."""
        n2, nxn = self.n_section_nodes, self.n_x_nodes
        xyz = np.empty((nxn, n2, 3))
        xyz[:, :, 0] = self.x_nodes[:, None]
        xyz[:, :, 1:] = self.section_nodes[None, :, :]
        return xyz.reshape(-1, 3)

    def hexahedra(self) -> np.ndarray:
        """(n_elements, 8) flat node ids, element order (x-slab major, then section quad)."""
        ix = np.arange(self.n_x_elements)[:, None, None]
        q = self.section_quads[None, :, :]
        lower = self.node_id(ix, q)
        upper = self.node_id(ix + 1, q)
        return np.concatenate([lower, upper], axis=2).reshape(-1, 8)

    def element_material(self) -> np.ndarray:
        """(n_elements,) material index, same order as :meth:`hexahedra`."""
        return np.tile(self.section_material, self.n_x_elements)

    def flat_to_field(self, values: np.ndarray) -> np.ndarray:
        """(n_nodes, 3) -> canonical (3, n2, nx+1)."""
        v = np.asarray(values).reshape(self.n_x_nodes, self.n_section_nodes, 3)
        return np.transpose(v, (2, 1, 0))

    def field_to_flat(self, field_values: np.ndarray) -> np.ndarray:
        """canonical (3, n2, nx+1) -> (n_nodes, 3)."""
        return np.transpose(np.asarray(field_values), (2, 1, 0)).reshape(-1, 3)


def structured_section(
    y_edges: np.ndarray, z_edges: np.ndarray, material: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A structured rectangular section: nodes, counter-clockwise quads, material ids.

    ``y_edges`` (ny+1,) and ``z_edges`` (nz+1,) are increasing; ``material`` has shape (nz, ny)
    (row 0 is the lowest z) and defaults to zeros. Node index = iz * (ny + 1) + iy.
    """
    y_edges = np.asarray(y_edges, dtype=float)
    z_edges = np.asarray(z_edges, dtype=float)
    ny, nz = y_edges.size - 1, z_edges.size - 1
    yy, zz = np.meshgrid(y_edges, z_edges)  # (nz+1, ny+1)
    nodes = np.stack([yy.ravel(), zz.ravel()], axis=1)
    iy, iz = np.meshgrid(np.arange(ny), np.arange(nz))
    n0 = (iz * (ny + 1) + iy).ravel()
    # counter-clockwise in (y, z): (y0,z0) -> (y1,z0) -> (y1,z1) -> (y0,z1)
    quads = np.stack([n0, n0 + 1, n0 + ny + 2, n0 + ny + 1], axis=1)
    mat = np.zeros((nz, ny), dtype=int) if material is None else np.asarray(material, dtype=int)
    return nodes, quads, mat.ravel()


def box_mesh(
    length_x: float,
    width_y: float,
    depth_z: float,
    h: float,
    *,
    y_min: float | None = None,
    material: int = 0,
    material_names: tuple[str, ...] = ("soil",),
) -> ExtrudedMesh:
    """A homogeneous box of cubes of size ``h``: x in [0, L], y in [y_min, y_min + W], z in [-D, 0].

    ``y_min`` defaults to ``-W/2`` (centred on the track plane). Used for tests and the half-space
    verification cases; the tunnel mesher builds richer sections with the same structure.
    """
    nx, ny, nz = (round(v / h) for v in (length_x, width_y, depth_z))
    y0 = -width_y / 2 if y_min is None else y_min
    nodes, quads, mat = structured_section(
        np.linspace(y0, y0 + width_y, ny + 1), np.linspace(-depth_z, 0.0, nz + 1)
    )
    mat[:] = material
    sets = {
        "surface": np.flatnonzero(np.isclose(nodes[:, 1], 0.0)),
        "bottom": np.flatnonzero(np.isclose(nodes[:, 1], -depth_z)),
    }
    return ExtrudedMesh(
        section_nodes=nodes,
        section_quads=quads,
        section_material=mat,
        x_nodes=np.linspace(0.0, length_x, nx + 1),
        material_names=material_names,
        node_sets=sets,
    )


def node_quad_table(quads: np.ndarray, n_nodes: int) -> np.ndarray:
    """(n_nodes, kmax) int32: the quads touching each section node, padded with -1."""
    adj: list[list[int]] = [[] for _ in range(n_nodes)]
    for q, quad in enumerate(np.asarray(quads)):
        for a in quad:
            adj[int(a)].append(q)
    kmax = max(len(a) for a in adj)
    table = -np.ones((n_nodes, kmax), dtype=np.int32)
    for j, a in enumerate(adj):
        table[j, : len(a)] = a
    return table


def node_average(node_quads: np.ndarray, per_quad: Any) -> Any:
    """(n2,) mean over the adjacent quads (``node_quads`` (n2, kmax), -1 padded) of a per-quad
    quantity (nq,): a numpy or a JAX array (traced and differentiated like any product)."""
    idx = node_quads
    valid = idx >= 0
    vals = per_quad[np.maximum(idx, 0)] * valid
    return vals.sum(axis=1) / valid.sum(axis=1)
