"""Writing the order-N spectral-element mesh for ParaView (soil/mesh/sem_io.py).

The VTK Lagrange node order is checked against VTK's own index function
(``vtkHigherOrderHexahedron::PointIndexFromIJK`` and ``NodeNumberingMappingFromVTK8To9``,
transcribed below) and against the documented corners/edges of VTK_TRIQUADRATIC_HEXAHEDRON;
the written cells are checked by mapping each point back through its element's reference
coordinates.
"""

from __future__ import annotations

import json
import os
from functools import cache

import meshio
import numpy as np
import pytest

from vtts_jax.soil.fem import gll
from vtts_jax.soil.fem.sem_extruded import ExtrudedSem
from vtts_jax.soil.mesh import sem_io
from vtts_jax.soil.mesh.io import read_xdmf, sidecar_path
from vtts_jax.soil.mesh.types import ExtrudedMesh, box_mesh

NAMES = ("a", "b", "c")
W, D, H = 2.0, 1.5, 0.5  # section width, depth, bilinear element size [m] (test_soil_sem_extruded)


def _box() -> ExtrudedMesh:
    return box_mesh(1.0, W, D, H)  # 2 slabs, 4 x 3 section quads


def _distorted() -> ExtrudedMesh:
    """The box with its interior section nodes moved by a smooth field (every quad convex, the
    volume unchanged) and three materials."""
    m = _box()
    yz = m.section_nodes.copy()
    s = (yz[:, 0] + W / 2) / W, (yz[:, 1] + D) / D
    inner = (s[0] > 1e-9) & (s[0] < 1 - 1e-9) & (s[1] > 1e-9) & (s[1] < 1 - 1e-9)
    bump = inner * np.sin(np.pi * s[0]) * np.sin(np.pi * s[1])
    yz[:, 0] += 0.18 * H * bump * np.cos(2.0 * s[1] + 0.4)
    yz[:, 1] += 0.18 * H * bump * np.sin(3.0 * s[0] + 0.2)
    mat = np.arange(m.n_section_quads) % 3
    return ExtrudedMesh(section_nodes=yz, section_quads=m.section_quads, section_material=mat,
                        x_nodes=m.x_nodes, material_names=NAMES)

MESHES = {"box": _box, "distorted": _distorted}
LAG = "VTK_LAGRANGE_HEXAHEDRON"


@cache
def _built(kind: str, n: int):
    mesh = MESHES[kind]()
    return mesh, ExtrudedSem.from_extruded(mesh, n)


def _vtk_index(i, j, k, o):
    """vtkHigherOrderHexahedron::PointIndexFromIJK (VTK 9) for a uniform order o."""
    ib, jb, kb = i in (0, o), j in (0, o), k in (0, o)
    nb = ib + jb + kb
    if nb == 3:
        return ((2 if j else 1) if i else (3 if j else 0)) + (4 if k else 0)
    off = 8
    if nb == 2:
        if not ib:
            return (i - 1) + (2 * o - 2 if j else 0) + (2 * (2 * o - 2) if k else 0) + off
        if not jb:
            return ((j - 1) + ((o - 1) if i else 2 * (o - 1) + o - 1)
                    + (2 * (2 * o - 2) if k else 0) + off)
        off += 8 * (o - 1)
        return (k - 1) + (o - 1) * ((2 if j else 1) if i else (3 if j else 0)) + off
    off += 4 * (3 * o - 3)
    f = (o - 1) ** 2
    if nb == 1:
        if ib:
            return (j - 1) + (o - 1) * (k - 1) + (f if i else 0) + off
        off += 2 * f
        if jb:
            return (i - 1) + (o - 1) * (k - 1) + (f if j else 0) + off
        off += 2 * f
        return (i - 1) + (o - 1) * (j - 1) + (f if k else 0) + off
    off += 6 * f
    return off + (i - 1) + (o - 1) * ((j - 1) + (o - 1) * (k - 1))


def _vtk8_to_9(o, node):
    """vtkHigherOrderHexahedron::NodeNumberingMappingFromVTK8To9 for a uniform order o: VTK 9
    reads a legacy file's cell as ``new[p] = old[map(p)]``."""
    off = 8 + 8 * (o - 1) + 2 * (o - 1)
    if node < off or node >= off + 2 * (o - 1):
        return node
    return node + (o - 1) if node < off + (o - 1) else node - (o - 1)


def _reference_ijk(o):
    """((o+1)^3, 3) lattice (i, j, k) of each VTK 9 point index, from _vtk_index."""
    out = -np.ones(((o + 1) ** 3, 3), dtype=np.int64)
    for i in range(o + 1):
        for j in range(o + 1):
            for k in range(o + 1):
                out[_vtk_index(i, j, k, o)] = (i, j, k)
    assert out.min() >= 0
    return out


def _element_map(mesh, s, q, ref):
    """Physical (x, y, z) of reference points ref (m, 3) in [-1, 1]^3 of element (slab s, quad q)
    of the bilinear mesh (section (y, z) bilinear in (ref_0, ref_1), x linear in ref_2)."""
    yz = mesh.section_nodes[mesh.section_quads[q]]  # (4, 2), at (-1,-1), (1,-1), (1,1), (-1,1)
    u, v, w = ref.T
    sh = np.stack([(1 - u) * (1 - v), (1 + u) * (1 - v), (1 + u) * (1 + v), (1 - u) * (1 + v)]) / 4
    x = mesh.x_nodes[s] + 0.5 * (1 + w) * mesh.dx
    return np.column_stack([x, sh.T @ yz])


def _mesh_volume(mesh):
    yz = mesh.section_nodes[mesh.section_quads]  # (nq, 4, 2)
    y, z = yz[..., 0], yz[..., 1]
    area = 0.5 * np.sum(y * np.roll(z, -1, axis=1) - np.roll(y, -1, axis=1) * z, axis=1)
    return float(np.ptp(mesh.x_nodes) * area.sum())


# ---------------------------------------------------------------------------------------------
# the node order


def test_lagrange_order_n2_agrees_with_triquadratic_corners_edges_and_vtk_faces():
    # VTK_TRIQUADRATIC_HEXAHEDRON: corners 0-7, then the mid-edge nodes of (0,1), (1,2), (2,3),
    # (3,0), (4,5), (5,6), (6,7), (7,4), (0,4), (1,5), (2,6), (3,7); Lagrange agrees there.
    corner = np.array([[0, 0, 0], [2, 0, 0], [2, 2, 0], [0, 2, 0],
                       [0, 0, 2], [2, 0, 2], [2, 2, 2], [0, 2, 2]])
    edges = [(0, 1), (1, 2), (2, 3), (3, 0), (4, 5), (5, 6), (6, 7), (7, 4),
             (0, 4), (1, 5), (2, 6), (3, 7)]
    expect = np.concatenate([corner, [(corner[a] + corner[b]) // 2 for a, b in edges]])
    ijk = sem_io.vtk_lagrange_hex_ijk(2)
    np.testing.assert_array_equal(ijk[:20], expect)
    # faces: the Lagrange cell orders them i=0, i=N, j=0, j=N, k=0, k=N (the triquadratic cell
    # does not: its 20..25 are y-min, x-max, y-max, x-min, z-min, z-max); then the body node
    np.testing.assert_array_equal(
        ijk[20:], [[0, 1, 1], [2, 1, 1], [1, 0, 1], [1, 2, 1], [1, 1, 0], [1, 1, 2], [1, 1, 1]])
    # the legacy (VTK 8) file order swaps the two last k-edges, (2,6) and (3,7)
    legacy = sem_io.vtk_lagrange_hex_ijk(2, legacy=True)
    np.testing.assert_array_equal(legacy[[18, 19]], ijk[[19, 18]])
    np.testing.assert_array_equal(np.delete(legacy, [18, 19], 0), np.delete(ijk, [18, 19], 0))


@pytest.mark.parametrize("n", [1, 2, 3, 4, 6])
def test_lagrange_order_is_vtks_point_index_from_ijk(n):
    ref = _reference_ijk(n)
    np.testing.assert_array_equal(sem_io.vtk_lagrange_hex_ijk(n), ref)
    # what VTK 9 makes of the legacy order written to the file is its own order
    legacy = sem_io.vtk_lagrange_hex_ijk(n, legacy=True)
    seen = legacy[[_vtk8_to_9(n, p) for p in range(ref.shape[0])]]
    np.testing.assert_array_equal(seen, ref)


# ---------------------------------------------------------------------------------------------
# files


@pytest.mark.parametrize("kind, n", [("box", 1), ("box", 2), ("distorted", 3)])
def test_vtu_lagrange_round_trip_with_meshio(tmp_path, kind, n):
    mesh, s = _built(kind, n)
    rng = np.random.default_rng(n)
    u = rng.normal(size=s.field_shape)
    p = rng.normal(size=(s.n_section_nodes, s.n_x_nodes))
    path = sem_io.write_sem_mesh(s, tmp_path / "out" / "sem.vtu", NAMES,
                                 point_data={"u": u, "p": p})
    m = meshio.read(path)
    assert m.points.shape == (s.n_nodes, 3)
    cells = m.get_cells_type(LAG)
    n_el = s.n_slabs * s.n_section_elements
    assert cells.shape == (n_el, (n + 1) ** 3)
    assert len(m.cells) == 1
    np.testing.assert_array_equal(np.unique(cells), np.arange(s.n_nodes))  # every node used
    mat = m.get_cell_data("material_id", LAG)
    np.testing.assert_array_equal(mat, np.tile(mesh.section_material, s.n_slabs))
    np.testing.assert_array_equal(m.get_cell_data("element_id", LAG), np.arange(n_el))
    # point j * nxn + ix is section node j at plane ix
    for j, ix in [(0, 0), (s.n_section_nodes - 1, s.n_x_nodes - 1), (s.n_section_nodes // 2, 1)]:
        pid = j * s.n_x_nodes + ix
        np.testing.assert_allclose(m.points[pid], [s.x_nodes[ix], *s.section_nodes[j]])
        np.testing.assert_allclose(m.point_data["u"][pid], u[:, j, ix])
        np.testing.assert_allclose(m.point_data["p"][pid], p[j, ix])
    side = json.loads(sidecar_path(path).read_text())
    assert side["material_names"] == list(NAMES) and side["material_id"]["c"] == 2
    assert (side["order"], side["cells"], side["n_nodes"], side["n_elements"],
            side["n_cells"]) == (n, "lagrange", s.n_nodes, n_el, n_el)
    assert sorted(q.name for q in path.parent.iterdir()) == ["sem.materials.json", "sem.vtu"]
    umask = os.umask(0)
    os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask


@pytest.mark.parametrize("n", [2, 3])
def test_written_lagrange_cells_sit_at_vtks_reference_positions(tmp_path, n):
    """Each cell as VTK 9 reads it (legacy swap undone): point p is the element's GLL node at
    the reference lattice (i, j, k) that VTK assigns to p."""
    mesh, s = _built("distorted", n)
    m = meshio.read(sem_io.write_sem_mesh(s, tmp_path / "sem.vtu", NAMES))
    cells = m.get_cells_type(LAG)
    npts = (n + 1) ** 3
    cells = cells[:, [_vtk8_to_9(n, p) for p in range(npts)]]  # as vtkUpdateCellsV8toV9
    ijk = _reference_ijk(n)
    xi, _ = gll.nodes_weights(n)
    ref = xi[ijk]  # (npts, 3) reference coordinates of each VTK point
    nq = s.n_section_elements
    for e in range(cells.shape[0]):
        sl, q = divmod(e, nq)
        np.testing.assert_allclose(m.points[cells[e]], _element_map(mesh, sl, q, ref),
                                   atol=1e-12)


@pytest.mark.parametrize("kind", ["box", "distorted"])
@pytest.mark.parametrize("n", [1, 2, 4])
def test_linear_subdivision_covers_the_volume(tmp_path, kind, n):
    mesh, s = _built(kind, n)
    u = np.random.default_rng(0).normal(size=s.field_shape)
    m = meshio.read(sem_io.write_sem_mesh(s, tmp_path / "lin.vtu", NAMES, cells="linear"))
    hexes = m.get_cells_type("hexahedron")
    n_el = s.n_slabs * s.n_section_elements
    assert hexes.shape == (n_el * n**3, 8)
    pts = m.points[hexes]  # (nc, 8, 3); an extruded quad: nodes 4..7 are 0..3 one plane on
    np.testing.assert_allclose(pts[:, 4:, 1:], pts[:, :4, 1:])
    y, z = pts[:, :4, 1], pts[:, :4, 2]
    area = 0.5 * np.sum(y * np.roll(z, -1, axis=1) - np.roll(y, -1, axis=1) * z, axis=1)
    vol = area * (pts[:, 4, 0] - pts[:, 0, 0])
    assert vol.min() > 0  # right-handed (VTK order)
    np.testing.assert_allclose(vol.sum(), _mesh_volume(mesh), rtol=1e-12)
    eid = m.get_cell_data("element_id", "hexahedron")
    np.testing.assert_array_equal(eid, np.repeat(np.arange(n_el), n**3))
    # each element's sub-hexes fill exactly its own volume (the bilinear quad x dx)
    el_vol = np.bincount(eid, weights=vol)
    nq = s.n_section_elements
    quad = _mesh_volume(mesh) / np.ptp(mesh.x_nodes)
    np.testing.assert_allclose(el_vol.reshape(s.n_slabs, nq).sum(axis=1), quad * s.dx,
                               rtol=1e-12)
    np.testing.assert_array_equal(m.get_cell_data("material_id", "hexahedron"),
                                  np.repeat(np.tile(mesh.section_material, s.n_slabs), n**3))
    # the XDMF file (linear only) holds the same cells and data
    path = sem_io.write_sem_mesh(s, tmp_path / "lin.xdmf", NAMES, point_data={"u": u})
    x = read_xdmf(path)
    np.testing.assert_array_equal(x["hexahedra"], hexes)
    np.testing.assert_allclose(x["points"], m.points)
    np.testing.assert_allclose(x["point_data"]["u"], u.reshape(3, -1).T)
    np.testing.assert_array_equal(x["cell_data"]["element_id"], eid)
    assert x["material_names"] == list(NAMES)
    assert json.loads(sidecar_path(path).read_text())["cells"] == "linear"


# ---------------------------------------------------------------------------------------------
# atomicity and errors


@pytest.mark.parametrize("suffix, target", [(".vtu", "meshio.write"),
                                            (".xdmf", "vtts_jax.soil.mesh.sem_io._write_xdmf")])
def test_failed_write_leaves_no_partial_file(tmp_path, monkeypatch, suffix, target):
    _, s = _built("box", 2)
    path = tmp_path / f"sem{suffix}"
    sem_io.write_sem_mesh(s, path, NAMES)
    before = path.read_bytes()

    def broken(tmp, *args, **kwargs):
        with open(tmp, "w") as fh:
            fh.write("<partial")
        raise OSError("disk full")

    monkeypatch.setattr(target, broken)
    with pytest.raises(OSError, match="disk full"):
        sem_io.write_sem_mesh(s, path, NAMES, point_data={"p": np.zeros(s.n_nodes)})
    assert path.read_bytes() == before  # the old file stands, whole
    assert sorted(q.name for q in tmp_path.iterdir()) == ["sem.materials.json", path.name]
    new = tmp_path / f"new{suffix}"
    with pytest.raises(OSError):
        sem_io.write_sem_mesh(s, new, NAMES)
    assert not new.exists() and not sidecar_path(new).exists()


def test_bad_arguments_raise_before_writing(tmp_path):
    _, s = _built("distorted", 2)
    cases = [
        (dict(path=tmp_path / "a.xdmf", cells="lagrange"), "vtu only"),
        (dict(path=tmp_path / "a.vtu", cells="quadratic"), "cells="),
        (dict(path=tmp_path / "a.vtk"), "suffix"),
        (dict(path=tmp_path / "a.vtu", material_names=("a", "b")), "material names"),
        (dict(path=tmp_path / "a.vtu", point_data={"u": np.zeros((3, 5))}), "point data 'u'"),
    ]
    for kwargs, msg in cases:
        kwargs = {"material_names": NAMES, **kwargs}
        with pytest.raises(ValueError, match=msg):
            sem_io.write_sem_mesh(s, **kwargs)
    assert list(tmp_path.iterdir()) == []


def test_vtk_reads_the_lagrange_cells_right(tmp_path):
    """With VTK installed (not a dependency): VTK's reader and its own parametric coordinates."""
    vtk = pytest.importorskip("vtk")
    n = 3
    mesh, s = _built("distorted", n)
    path = sem_io.write_sem_mesh(s, tmp_path / "sem.vtu", NAMES)
    r = vtk.vtkXMLUnstructuredGridReader()
    r.SetFileName(str(path))
    r.Update()
    g = r.GetOutput()
    ids = sem_io.element_nodes(s).reshape(-1, n + 1, n + 1, n + 1)
    for c in range(g.GetNumberOfCells()):
        cell = g.GetCell(c)
        pc = np.array([cell.GetParametricCoords()[i] for i in range(3 * (n + 1) ** 3)])
        lat = np.rint(pc.reshape(-1, 3) * n).astype(int)
        got = [cell.GetPointId(p) for p in range(cell.GetNumberOfPoints())]
        np.testing.assert_array_equal(got, ids[c, lat[:, 0], lat[:, 1], lat[:, 2]])
