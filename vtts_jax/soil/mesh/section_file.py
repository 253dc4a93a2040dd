"""A user's 2D cross-section file (``[mesh] section_file``): read with meshio, checked (quad
cells only, planar, the top at z = 0, every material id named) and oriented counter-clockwise
in (y, z). Every refusal is a ConfigError naming the config key. No JAX."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vtts_jax.config import ConfigError
from vtts_jax.soil.mesh.quad import signed_area2

#: The cell-data names searched for material ids when [mesh] section_material_data is empty
_CELL_DATA_CANDIDATES = ("material_id", "gmsh:physical", "medit:ref", "CellEntityIds", "cell_tags")


@dataclass(frozen=True)
class UserSection:
    """A user-supplied 2D section (already oriented counter-clockwise, coordinates (y, z))."""

    path: str
    nodes: np.ndarray  # (n2, 2) [m]
    quads: np.ndarray  # (nq, 4)
    material: np.ndarray  # (nq,) index into GeometrySpec.material_names
    id_to_name: dict[str, str]


def read_section(path_s: str, base_dir: str | Path | None, cell_data: str,
                  sec_map: dict[str, str], half: bool) -> UserSection:
    """Read a user's 2D quad section with meshio; map file coordinates (1st, 2nd) -> (y, z)."""
    import meshio

    path = Path(path_s)
    if not path.is_absolute() and base_dir is not None:
        path = Path(base_dir) / path
    if not path.is_file():
        raise ConfigError(f"config key 'mesh.section_file' = {path_s!r}: file {str(path)!r} "
                          "does not exist")
    try:
        m = meshio.read(path)
    except Exception as exc:  # meshio raises many types for unreadable files
        raise ConfigError(f"config key 'mesh.section_file' = {path_s!r} could not be read by "
                          f"meshio: {exc}") from exc
    kinds = [c.type for c in m.cells]
    quad_blocks = [i for i, c in enumerate(m.cells) if c.type == "quad"]
    other = [k for k in kinds if k not in ("quad", "line", "vertex")]
    if not quad_blocks or other:
        raise ConfigError(
            f"config key 'mesh.section_file' = {path_s!r}: the section must be made of 'quad' "
            f"cells only (line/vertex cells are ignored), found cell types {sorted(set(kinds))}"
        )
    pts = np.asarray(m.points, dtype=float)
    if pts.shape[1] == 3 and np.ptp(pts[:, 2]) > 1e-9 * max(np.ptp(pts[:, :2]), 1.0):
        raise ConfigError(f"config key 'mesh.section_file' = {path_s!r}: the section must be "
                          "planar (third coordinate constant)")
    quads = np.concatenate([m.cells[i].data for i in quad_blocks]).astype(int)
    names_avail = [cell_data] if cell_data else [
        k for k in _CELL_DATA_CANDIDATES if k in m.cell_data
    ]
    if not names_avail or names_avail[0] not in m.cell_data:
        raise ConfigError(
            f"config key 'mesh.section_material_data' = {cell_data!r}: the section file has no "
            f"such cell data; it has {sorted(m.cell_data)} (material ids are looked up in "
            f"{list(_CELL_DATA_CANDIDATES)} when the key is empty)"
        )
    key = names_avail[0]
    ids = np.concatenate([np.asarray(m.cell_data[key][i]).ravel() for i in quad_blocks])
    ids = ids.astype(int)
    id_to_name = dict(sec_map)
    if not id_to_name:
        # gmsh physical names: field_data {name: [tag, dim]}
        for name, val in (m.field_data or {}).items():
            arr = np.asarray(val).ravel()
            if arr.size >= 2 and int(arr[1]) == 2:
                id_to_name[str(int(arr[0]))] = name
    missing = sorted({str(i) for i in ids.tolist()} - set(id_to_name))
    if missing:
        raise ConfigError(
            f"config key 'mesh.section_materials' does not name the material of id(s) "
            f"{missing} found in cell data {key!r} of {path_s!r}; give e.g. "
            f"section_materials = {{ \"{missing[0]}\" = \"soil\" }}"
        )
    id_to_name = {k: v for k, v in id_to_name.items() if int(k) in set(ids.tolist())}
    nodes = pts[:, :2].copy()
    # orient every quad counter-clockwise in (y, z)
    p = nodes[quads]
    area2 = signed_area2(p)
    if np.any(np.abs(area2) < 1e-12 * max(np.ptp(nodes), 1.0) ** 2):
        raise ConfigError(f"config key 'mesh.section_file' = {path_s!r}: the section has "
                          "degenerate (zero-area) quads")
    quads = np.where(area2[:, None] < 0, quads[:, ::-1], quads)
    used_nodes = np.unique(quads)
    remap = -np.ones(len(nodes), dtype=int)
    remap[used_nodes] = np.arange(used_nodes.size)
    nodes, quads = nodes[used_nodes], remap[quads]
    zmax = nodes[:, 1].max()
    scale = max(float(np.ptp(nodes)), 1.0)
    if abs(zmax) > 1e-9 * scale:
        raise ConfigError(f"config key 'mesh.section_file' = {path_s!r}: the section's top "
                          f"must be the ground surface z = 0 (second coordinate), got max "
                          f"{zmax:g} m")
    if half and abs(nodes[:, 0].min()) > 1e-9 * scale:
        raise ConfigError(f"config key 'domain.half_model' = true needs a section file with "
                          f"y_min = 0 (first coordinate), got {nodes[:, 0].min():g} m")
    return UserSection(str(path.resolve()), nodes, quads, ids, id_to_name)
