"""Writing the order-N spectral-element mesh (``ExtrudedSem``) for ParaView: VTU or XDMF.

:func:`write_sem_mesh` writes every GLL node of the order-N mesh as a point (``sem.n_nodes``
points, point ``j * nxn + ix`` is section node ``j`` at x-plane ``ix``, as ``to_sem_mesh``, so a
canonical (3, n2N, nxn) field is ``u.reshape(3, -1).T``) and one of two cell representations:

* ``cells="lagrange"`` (default for ``.vtu``): one ``VTK_LAGRANGE_HEXAHEDRON`` (type 72) of
  (N+1)^3 points per element. This is what a user wants to look at: one cell per spectral
  element (cell data per element, element edges drawn where they are), ParaView interpolates
  the field inside the cell with a degree-N polynomial and tessellates it as finely as its
  "Nonlinear Subdivision Level" asks, and the GLL nodes are written as they are (the nodal
  values are the solver's, not a resampling). VTK places the nodes of a Lagrange cell at
  *equispaced* parameters, ours are at GLL points, so inside a cell ParaView shows the degree-N
  interpolant through the same nodal values in its own parametrisation (exact at the nodes; the
  geometry stays the straight-sided element: the GLL positions as a polynomial of the
  equispaced parameter are monotone, checked for N <= 10).
* ``cells="linear"`` (default and only choice for ``.xdmf``): every element cut at its GLL
  planes into N^3 linear hexahedra (``VTK_HEXAHEDRON``/XDMF ``Hexahedron``) on the same points.
  Readable by every tool (XDMF readers have no arbitrary-order hexahedron); the field is
  trilinear between neighbouring nodes. The sub-hexes tile the element exactly (a bilinear map
  restricted to a sub-rectangle is bilinear, so the straight sub-quads are its image); cell
  data ``element_id`` names the spectral element of each sub-hex.

Element (cell) order: x-slab major, then section element, ``e = s * nq + q`` (as
:meth:`ExtrudedMesh.hexahedra`); for ``"linear"`` the N^3 sub-hexes of element e follow one
another, local (a, b, c) with a fastest. Cell data ``material_id`` (the section element's) and
``element_id``; point data as ``point_data`` gives it.

**Node order of the Lagrange hexahedron.** VTK's local axes (i, j, k) are the element's (a, b, c)
(a along the section quad's first edge q0 -> q1, b along its last q0 -> q3, c along x; right-
handed, as the bilinear hex8). VTK 9 numbers the points (``vtkHigherOrderHexahedron::
PointIndexFromIJK``): the 8 corners as VTK_HEXAHEDRON; the edge-interior points, each edge in the
direction of increasing parameter (not around the face), edges (0,1), (1,2), (3,2), (0,3) at
k = 0, the same at k = N, then (0,4), (1,5), (2,6), (3,7); the face-interior points of the faces
i = 0, i = N (j fastest, then k), j = 0, j = N (i fastest, then k), k = 0, k = N (i fastest,
then j); the interior (i fastest, then j, then k). VTK 8 had the last two k-edges swapped,
(3,7) before (2,6), and VTK 9 reads XML files of version < 2.1 as VTK 8 files (it swaps them
back, ``vtkUpdateCellsV8toV9``). meshio writes (and only reads) version 0.1, so the file holds
the VTK 8 numbering (:func:`vtk_lagrange_hex_ijk` with ``legacy=True``): ParaView 5.9+ and
VTK 8 then both see the right cell. A reader that takes the file's connectivity at face value
in the VTK 9 numbering (meshio does not reorder) must apply the same swap, which is its own
inverse.

The material names (``material_id`` -> name) go to the JSON sidecar ``<stem>.materials.json``
as for :func:`vtts_jax.soil.mesh.io.write_mesh`, with ``order`` and ``cells`` added. Both files
are written atomically (temporary file beside it, then rename).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from vtts_jax.io import atomic_path, write_json
from vtts_jax.soil.fem.sem_extruded import ExtrudedSem
from vtts_jax.soil.mesh.io import SUFFIXES, _write_xdmf, sidecar_path

CELLS = ("lagrange", "linear")
VTK_LAGRANGE_HEXAHEDRON = 72


def vtk_lagrange_hex_ijk(order: int, legacy: bool = False) -> np.ndarray:
    """((N+1)^3, 3) lattice indices (i, j, k) in 0..N of the points of a VTK Lagrange hexahedron
    of order N, in VTK 9's point order (``legacy=True``: VTK 8's, as written to a version-0.1
    VTU file; see the module docstring)."""
    n = int(order)
    if n < 1:
        raise ValueError(f"order must be >= 1, got {order}")
    t = list(range(1, n))
    corners4 = [(0, 0), (n, 0), (n, n), (0, n)]
    pts: list[tuple[int, int, int]] = [(i, j, k) for k in (0, n) for i, j in corners4]
    for k in (0, n):  # edges in the i-j planes, each in increasing parameter direction
        pts += [(s, 0, k) for s in t] + [(n, s, k) for s in t]
        pts += [(s, n, k) for s in t] + [(0, s, k) for s in t]
    k_edges = [[(i, j, s) for s in t] for i, j in corners4]
    if legacy:
        k_edges[2], k_edges[3] = k_edges[3], k_edges[2]
    pts += [p for e in k_edges for p in e]
    for i in (0, n):
        pts += [(i, j, k) for k in t for j in t]
    for j in (0, n):
        pts += [(i, j, k) for k in t for i in t]
    for k in (0, n):
        pts += [(i, j, k) for j in t for i in t]
    pts += [(i, j, k) for k in t for j in t for i in t]
    out = np.array(pts, dtype=np.int64)
    assert out.shape == ((n + 1) ** 3, 3)
    return out


def element_nodes(sem: ExtrudedSem) -> np.ndarray:
    """(n_slabs, nq, N+1, N+1, N+1) global point id of local node (a, b, c) of element (s, q)."""
    n, nxn = sem.order, sem.n_x_nodes
    el = np.asarray(sem.section_elements, dtype=np.int64)  # (nq, a, b)
    xi = n * np.arange(sem.n_slabs)[:, None] + np.arange(n + 1)[None, :]  # (s, c)
    return el[None, :, :, :, None] * nxn + xi[:, None, None, None, :]


def lagrange_cells(sem: ExtrudedSem, legacy: bool = True) -> np.ndarray:
    """(n_slabs * nq, (N+1)^3) connectivity of the VTK Lagrange hexahedra (see the module
    docstring; ``legacy=True``, the default, is the order written to the file)."""
    ijk = vtk_lagrange_hex_ijk(sem.order, legacy=legacy)
    ids = element_nodes(sem)
    return ids[:, :, ijk[:, 0], ijk[:, 1], ijk[:, 2]].reshape(-1, ijk.shape[0])


def linear_cells(sem: ExtrudedSem) -> np.ndarray:
    """(n_slabs * nq * N^3, 8) linear hexahedra (VTK order) cutting each element at its GLL
    planes; the sub-hexes of one element are consecutive, local (a, b, c) with a fastest."""
    n = sem.order
    ids = element_nodes(sem)  # (s, q, a, b, c)
    r = np.arange(n)
    c, b, a = np.meshgrid(r, r, r, indexing="ij")  # a fastest in the flattened order
    a, b, c = a.ravel(), b.ravel(), c.ravel()
    corner = [(0, 0), (1, 0), (1, 1), (0, 1)]
    cols = [ids[:, :, a + da, b + db, c + dc] for dc in (0, 1) for da, db in corner]
    return np.stack(cols, axis=-1).reshape(-1, 8)


def sem_points(sem: ExtrudedSem) -> np.ndarray:
    """(n_nodes, 3) coordinates (x, y, z) [m] of point ``j * nxn + ix``."""
    pts = np.empty((sem.n_section_nodes, sem.n_x_nodes, 3))
    pts[:, :, 0] = sem.x_nodes[None, :]
    pts[:, :, 1:] = sem.section_nodes[:, None, :]
    return pts.reshape(-1, 3)


def _sem_point_array(sem: ExtrudedSem, name: str, values: Any) -> np.ndarray:
    v = np.asarray(values)
    n2, nxn = sem.n_section_nodes, sem.n_x_nodes
    if v.shape == sem.field_shape:
        return v.reshape(3, -1).T
    if v.shape[:1] == (sem.n_nodes,):
        return v
    if v.shape == (n2, nxn):
        return v.reshape(-1)
    raise ValueError(
        f"point data {name!r} has shape {v.shape}; expected (n_nodes, ...) = ({sem.n_nodes}, "
        f"...) in the order j * nxn + ix, the canonical field {sem.field_shape} or a nodal "
        f"scalar ({n2}, {nxn})"
    )


def write_sem_mesh(
    sem: ExtrudedSem,
    path: str | Path,
    material_names: Sequence[str],
    point_data: Mapping[str, Any] | None = None,
    cells: str | None = None,
) -> Path:
    """Write the order-N mesh ``sem`` to ``path`` (.vtu or .xdmf) plus its JSON sidecar.

    ``material_names[i]`` names material id i (``sem.section_material``). ``point_data`` values
    may be canonical (3, n2N, nxn) fields, (n2N, nxn) nodal scalars or (n_nodes, ...) arrays in
    point order ``j * nxn + ix``. ``cells``: "lagrange" (VTK Lagrange hexahedra, .vtu only) or
    "linear" (N^3 linear hexahedra per element); default "lagrange" for .vtu, "linear" for
    .xdmf. Returns the mesh file's path.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise ValueError(f"mesh file {str(path)!r}: suffix must be one of {SUFFIXES}")
    if cells is None:
        cells = "lagrange" if suffix == ".vtu" else "linear"
    if cells not in CELLS:
        raise ValueError(f"cells={cells!r}: must be one of {CELLS}")
    if cells == "lagrange" and suffix != ".vtu":
        raise ValueError("Lagrange hexahedra are written to .vtu only; use cells='linear' for "
                         f"{suffix}")
    names = tuple(str(n) for n in material_names)
    mat_q = np.asarray(sem.section_material, dtype=np.int32)
    if mat_q.size and (mat_q.min() < 0 or mat_q.max() >= len(names)):
        raise ValueError(f"material ids {mat_q.min()}..{mat_q.max()} need "
                         f"{mat_q.max() + 1} material names, got {len(names)}")
    pdata = {k: _sem_point_array(sem, k, v) for k, v in (point_data or {}).items()}
    points = sem_points(sem)
    n_el = sem.n_slabs * sem.n_section_elements
    element_id = np.arange(n_el, dtype=np.int32)
    if cells == "lagrange":
        conn, per = lagrange_cells(sem), 1
    else:
        conn, per = linear_cells(sem), sem.order**3
    element_id = np.repeat(element_id, per)
    mat = np.repeat(np.tile(mat_q, sem.n_slabs), per)
    with atomic_path(path) as tmp:
        if suffix == ".vtu":
            import meshio

            kind = "VTK_LAGRANGE_HEXAHEDRON" if cells == "lagrange" else "hexahedron"
            m = meshio.Mesh(points, [(kind, conn)], point_data=pdata,
                            cell_data={"material_id": [mat], "element_id": [element_id]})
            meshio.write(tmp, m, file_format="vtu")
        else:
            _write_xdmf(tmp, points, conn, {"material_id": mat, "element_id": element_id},
                        pdata, names)
    write_json(
        sidecar_path(path),
        {
            "mesh_file": path.name,
            "material_names": list(names),
            "material_id": {name: i for i, name in enumerate(names)},
            "order": sem.order,
            "cells": cells,
            "vtk_node_order": "vtk8 (legacy file version)" if cells == "lagrange" else "hex8",
            "n_nodes": sem.n_nodes,
            "n_elements": n_el,
            "n_cells": int(conn.shape[0]),
            "dx": sem.dx,
            "units": "m",
        },
    )
    return path


__all__ = [
    "CELLS",
    "VTK_LAGRANGE_HEXAHEDRON",
    "element_nodes",
    "lagrange_cells",
    "linear_cells",
    "sem_points",
    "vtk_lagrange_hex_ijk",
    "write_sem_mesh",
]
