"""Writing the extruded soil mesh for ParaView: VTU (through meshio) or XDMF.

:func:`write_mesh` writes hexahedra (VTK node order, as :class:`ExtrudedMesh`) with the cell data
``material_id`` and, optionally, point data; the material names (``material_id`` -> name) and the
node-set sizes go to a JSON sidecar ``<stem>.materials.json`` next to the mesh, because neither
format carries a string lookup table that meshio reads back.

* ``.vtu``: meshio's VTU writer (binary, zlib-compressed).
* ``.xdmf``: XDMF 3 with the data inline as XML text, written here. meshio's XDMF writer and
  reader import h5py even for inline data, and h5py is not a dependency of this project; with
  h5py installed, ``meshio.read`` reads these files too (checked with h5py 3.16), the material
  names then in its ``field_data`` as {name: [id, 3]}.

Both files are written atomically (temporary file in the same folder, then rename).
"""

from __future__ import annotations

import io
from collections.abc import Mapping
from pathlib import Path
from typing import Any
from xml.sax.saxutils import escape, quoteattr

import numpy as np

from vtts_jax.io import atomic_path, write_json
from vtts_jax.soil.mesh.types import ExtrudedMesh

SUFFIXES = (".vtu", ".xdmf")


def sidecar_path(path: str | Path) -> Path:
    """The JSON sidecar of a mesh file: ``mesh.vtu`` -> ``mesh.materials.json``."""
    path = Path(path)
    return path.with_name(path.stem + ".materials.json")


def _point_array(mesh: ExtrudedMesh, name: str, values: Any) -> np.ndarray:
    v = np.asarray(values)
    if v.shape == mesh.field_shape:
        return mesh.field_to_flat(v)
    if v.shape[:1] == (mesh.n_nodes,):
        return v
    if v.shape == (mesh.n_section_nodes, mesh.n_x_nodes):
        return v.T.reshape(-1)
    raise ValueError(
        f"point data {name!r} has shape {v.shape}; expected (n_nodes, ...) = ({mesh.n_nodes}, "
        f"...), the canonical field {mesh.field_shape} or a nodal scalar "
        f"({mesh.n_section_nodes}, {mesh.n_x_nodes})"
    )


def write_mesh(
    mesh: ExtrudedMesh,
    path: str | Path,
    point_data: Mapping[str, Any] | None = None,
    node_sets: bool = False,
) -> Path:
    """Write ``mesh`` to ``path`` (format by suffix: .vtu or .xdmf) plus its JSON sidecar.

    ``point_data`` values may be (n_nodes, ...) arrays in :meth:`ExtrudedMesh.nodes` order,
    canonical (3, n2, nx+1) vector fields or (n2, nx+1) nodal scalars. ``node_sets=True`` adds one
    0/1 point array ``set_<name>`` per node set (useful to check loads and receivers in ParaView).
    Returns the mesh file's path.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise ValueError(f"mesh file {str(path)!r}: suffix must be one of {SUFFIXES}")
    points = mesh.nodes()
    hexes = mesh.hexahedra()
    mat = mesh.element_material().astype(np.int32)
    pdata = {k: _point_array(mesh, k, v) for k, v in (point_data or {}).items()}
    if node_sets:
        for name, ids in mesh.node_sets.items():
            mask = np.zeros(mesh.n_section_nodes, dtype=np.int8)
            mask[ids] = 1
            pdata[f"set_{name}"] = np.tile(mask, mesh.n_x_nodes)
    with atomic_path(path) as tmp:
        if suffix == ".vtu":
            import meshio

            m = meshio.Mesh(points, [("hexahedron", hexes)], point_data=pdata,
                            cell_data={"material_id": [mat]})
            meshio.write(tmp, m, file_format="vtu")
        else:
            _write_xdmf(tmp, points, hexes, {"material_id": mat}, pdata, mesh.material_names)
    write_json(
        sidecar_path(path),
        {
            "mesh_file": path.name,
            "material_names": list(mesh.material_names),
            "material_id": {name: i for i, name in enumerate(mesh.material_names)},
            "n_nodes": mesh.n_nodes,
            "n_elements": mesh.n_elements,
            "dx": mesh.dx,
            "symmetric_y0": mesh.symmetric_y0,
            "node_sets": {k: int(np.size(v)) for k, v in mesh.node_sets.items()},
            "units": "m",
        },
    )
    return path


def write_section(mesh: ExtrudedMesh, path: str | Path) -> Path:
    """Write the 2D cross-section (quads, coordinates (y, z) as the file's first two) with meshio.

    Cell data ``material_id`` (0-based ids of ``mesh.material_names``); for a ``.msh`` file also
    ``gmsh:physical`` = id + 1 with the material names as physical groups, so the file can be
    edited (e.g. in gmsh) and read back through ``[mesh] section_file`` (the names map
    themselves; elsewhere give ``[mesh] section_materials``). Written atomically.
    """
    import meshio

    path = Path(path)
    pts = np.column_stack([mesh.section_nodes, np.zeros(mesh.n_section_nodes)])
    ids = np.asarray(mesh.section_material, dtype=np.int32)
    if path.suffix.lower() == ".msh":
        cell_data = {"gmsh:physical": [ids + 1], "gmsh:geometrical": [ids + 1]}
        field_data = {name: np.array([i + 1, 2]) for i, name in enumerate(mesh.material_names)}
        kwargs: dict[str, Any] = {"file_format": "gmsh22", "binary": False}
    else:
        cell_data, field_data, kwargs = {"material_id": [ids]}, {}, {}
    m = meshio.Mesh(pts, [("quad", np.asarray(mesh.section_quads))], cell_data=cell_data,
                    field_data=field_data)
    with atomic_path(path) as tmp:
        meshio.write(tmp, m, **kwargs)
    return path


def _text(a: np.ndarray, fmt: str) -> str:
    buf = io.StringIO()
    np.savetxt(buf, a.reshape(a.shape[0], -1), fmt=fmt)
    return buf.getvalue()


def _xdmf_item(a: np.ndarray) -> str:
    a = np.asarray(a)
    if np.issubdtype(a.dtype, np.integer):
        kind, prec, fmt = "Int", a.dtype.itemsize, "%d"
    else:
        a = a.astype(np.float64)
        kind, prec, fmt = "Float", 8, "%.17g"
    dims = " ".join(str(d) for d in a.shape)
    return (f'<DataItem Dimensions="{dims}" NumberType="{kind}" Precision="{prec}" '
            f'Format="XML">\n{_text(a, fmt)}</DataItem>')


def _write_xdmf(path, points, hexes, cell_data, point_data, names) -> None:
    parts = [
        '<?xml version="1.0"?>',
        '<Xdmf Version="3.0">',
        "<Domain>",
        '<Grid Name="soil" GridType="Uniform">',
        # text: meshio's field-data encoding (<main><map key=name dim=3>id</map>...</main>)
        f'<Information Name="material_names" Value={quoteattr(",".join(names))}>'
        + escape("<main>" + "".join(f'<map key={quoteattr(n)} dim="3">{i}</map>'
                                    for i, n in enumerate(names)) + "</main>")
        + "</Information>",
        f'<Topology TopologyType="Hexahedron" NumberOfElements="{len(hexes)}" '
        'NodesPerElement="8">',
        _xdmf_item(hexes.astype(np.int64)),
        "</Topology>",
        '<Geometry GeometryType="XYZ">',
        _xdmf_item(points),
        "</Geometry>",
    ]
    for center, data in (("Cell", cell_data), ("Node", point_data)):
        for name, arr in data.items():
            arr = np.asarray(arr)
            atype = {1: "Scalar", 3: "Vector"}.get(1 if arr.ndim == 1 else arr.shape[1], "Matrix")
            parts += [f'<Attribute Name={quoteattr(name)} AttributeType="{atype}" '
                      f'Center="{center}">', _xdmf_item(arr), "</Attribute>"]
    parts += ["</Grid>", "</Domain>", "</Xdmf>", ""]
    with open(path, "w") as fh:
        fh.write("\n".join(parts))


def read_xdmf(path: str | Path) -> dict[str, Any]:
    """Read a file written by :func:`write_mesh` as XDMF (no h5py needed).

    Returns ``{"points", "hexahedra", "cell_data", "point_data", "material_names"}``.
    """
    import xml.etree.ElementTree as ET

    root = ET.parse(path).getroot()
    grid = root.find("Domain/Grid")

    def item(el) -> np.ndarray:
        d = el.find("DataItem")
        dims = [int(x) for x in d.get("Dimensions").split()]
        dtype = np.int64 if d.get("NumberType") == "Int" else np.float64
        return np.array(d.text.split(), dtype=dtype).reshape(dims)

    out: dict[str, Any] = {
        "points": item(grid.find("Geometry")),
        "hexahedra": item(grid.find("Topology")),
        "cell_data": {},
        "point_data": {},
        "material_names": [],
    }
    info = grid.find("Information[@Name='material_names']")
    if info is not None and info.get("Value"):
        out["material_names"] = info.get("Value").split(",")
    for att in grid.findall("Attribute"):
        key = "cell_data" if att.get("Center") == "Cell" else "point_data"
        out[key][att.get("Name")] = item(att)
    return out
