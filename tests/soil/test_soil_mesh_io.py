"""Mesh files (meshio round trip) and a user's own cross-section file."""

import importlib.util
import json
import os
import warnings

import meshio
import numpy as np
import pytest

from vtts_jax.config import ConfigError
from vtts_jax.soil.mesh.build import build_mesh, mesh_from_config
from vtts_jax.soil.mesh.config import parse_geometry, resolved_geometry
from vtts_jax.soil.mesh.io import read_xdmf, sidecar_path, write_mesh
from vtts_jax.soil.mesh.types import box_mesh


def small_tunnel_mesh(half=False):
    cfg = {
        "domain": {"length_x": 4.0, "width_y": 20.0, "depth": 15.0, "half_model": half},
        "absorbing": {"thickness": 1.5},
        "tunnel": {"centre_depth": 6.5},
        "mesh": {"fmax_hz": 20.0},
        "layers": [{"top": 0.0, "bottom": 6.0, "material": "soil_8_12m"},
                   {"top": 6.0, "bottom": 15.0, "material": "soil_12_16m"}],
    }
    return build_mesh(parse_geometry(cfg))


@pytest.mark.parametrize("half", [False, True])
def test_vtu_round_trip_with_meshio(tmp_path, half):
    mesh, table, _ = small_tunnel_mesh(half)
    rng = np.random.default_rng(1)
    u = rng.normal(size=mesh.field_shape)
    path = write_mesh(mesh, tmp_path / "out" / "soil.vtu", point_data={"u": u}, node_sets=True)
    m = meshio.read(path)
    assert m.points.shape == (mesh.n_nodes, 3)
    hexes = m.get_cells_type("hexahedron")
    assert hexes.shape == (mesh.n_elements, 8)
    np.testing.assert_array_equal(hexes, mesh.hexahedra())
    np.testing.assert_allclose(m.points, mesh.nodes())
    ids = m.get_cell_data("material_id", "hexahedron")
    np.testing.assert_array_equal(ids, mesh.element_material())
    assert set(np.unique(ids)) == set(range(len(table.names)))
    np.testing.assert_allclose(m.point_data["u"], mesh.field_to_flat(u))
    surf = m.point_data["set_surface"].astype(bool)
    np.testing.assert_allclose(m.points[surf, 2], 0.0)
    assert surf.sum() == mesh.node_sets["surface"].size * mesh.n_x_nodes
    side = json.loads(sidecar_path(path).read_text())
    assert side["material_names"] == list(mesh.material_names)
    assert side["material_id"]["lining"] == table.index("lining")
    assert side["n_elements"] == mesh.n_elements
    # no temporary files left behind; the mesh is readable by others as any file (umask)
    assert sorted(p.name for p in path.parent.iterdir()) == ["soil.materials.json", "soil.vtu"]
    umask = os.umask(0)
    os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask


def test_xdmf_round_trip(tmp_path):
    mesh = box_mesh(3.0, 2.0, 2.0, 1.0, material_names=("soil",))
    path = write_mesh(mesh, tmp_path / "box.xdmf", point_data={"s": np.arange(mesh.n_nodes)})
    d = read_xdmf(path)
    np.testing.assert_array_equal(d["hexahedra"], mesh.hexahedra())
    np.testing.assert_allclose(d["points"], mesh.nodes(), rtol=0, atol=0)
    np.testing.assert_array_equal(d["cell_data"]["material_id"], mesh.element_material())
    np.testing.assert_array_equal(d["point_data"]["s"], np.arange(mesh.n_nodes))
    assert d["material_names"] == ["soil"]
    if importlib.util.find_spec("h5py") is not None:  # meshio's XDMF reader needs h5py
        m = meshio.read(path)
        np.testing.assert_array_equal(m.get_cells_type("hexahedron"), mesh.hexahedra())
        np.testing.assert_array_equal(m.get_cell_data("material_id", "hexahedron"),
                                      mesh.element_material())
        assert {k: int(v[0]) for k, v in m.field_data.items()} == {"soil": 0}


def test_write_mesh_refuses_unknown_suffix_and_bad_point_data(tmp_path):
    mesh = box_mesh(2.0, 2.0, 1.0, 1.0)
    with pytest.raises(ValueError, match="suffix"):
        write_mesh(mesh, tmp_path / "m.stl")
    with pytest.raises(ValueError, match="point data"):
        write_mesh(mesh, tmp_path / "m.vtu", point_data={"bad": np.zeros(5)})


def _user_section(tmp_path, name="section.vtu", flip=True, tri=False):
    """A 6 x 4 m section of 1 m quads (first coordinate y, second z), with a 2 x 1 m air hole
    at y 2..4, z -2..-1, a lining ring of cells around it, a base cell row under it, soil ids
    1 (top 2 m) and 7 (below). Some quads are written clockwise."""
    ny, nz = 6, 4
    yy, zz = np.meshgrid(np.arange(ny + 1.0), -nz + np.arange(nz + 1.0))
    pts = np.column_stack([yy.ravel(), zz.ravel(), np.zeros(yy.size)])
    quads, ids = [], []
    for iz in range(nz):
        for iy in range(ny):
            z0 = -nz + iz
            if 2 <= iy <= 3 and z0 == -2:
                continue  # air
            n0 = iz * (ny + 1) + iy
            q = [n0, n0 + 1, n0 + ny + 2, n0 + ny + 1]
            if flip and (iy + iz) % 2:
                q = q[::-1]
            quads.append(q)
            if 2 <= iy <= 3 and z0 == -3:
                ids.append(3)  # base
            elif (iy in (1, 4) and z0 >= -3) or (2 <= iy <= 3 and z0 == -1):
                ids.append(2)  # lining
            else:
                ids.append(1 if z0 >= -2 else 7)
    cells = [("quad", np.array(quads))]
    if tri:
        cells.append(("triangle", np.array([[0, 1, 8]])))
    m = meshio.Mesh(pts, cells, cell_data={"gmsh:physical": [np.array(ids)]
                                           + ([np.array([1])] if tri else [])})
    path = tmp_path / name
    meshio.write(path, m)
    return path


def _section_cfg(path, **mesh_keys):
    return {
        "domain": {"length_x": 3.0},
        "absorbing": {"thickness": 1.0},
        "mesh": {"section_file": str(path), "fmax_hz": 10.0,
                 "section_materials": {"1": "soil_0_8m", "7": "soil_16_36m",
                                       "2": "lining", "3": "base"}, **mesh_keys},
    }


def test_user_section_file(tmp_path):
    path = _user_section(tmp_path)
    spec = parse_geometry(_section_cfg(path))
    assert spec.domain["width_y"] == 6.0 and spec.domain["depth"] == 4.0
    mesh, table, report = build_mesh(spec)
    assert mesh.n_section_quads == 22 and mesh.n_x_nodes == 4
    assert set(table.names) == {"soil_0_8m", "soil_16_36m", "lining", "base"}
    # every quad is counter-clockwise after reading, materials by the ids written
    p = mesh.section_nodes[mesh.section_quads]
    area = 0.5 * np.sum(p[:, :, 0] * np.roll(p[:, :, 1], -1, 1)
                        - np.roll(p[:, :, 0], -1, 1) * p[:, :, 1], axis=1)
    np.testing.assert_allclose(area, 1.0)
    cen = p.mean(axis=1)
    base = mesh.section_material == table.index("base")
    np.testing.assert_allclose(np.sort(cen[base, 0]), [2.5, 3.5])
    np.testing.assert_allclose(cen[base, 1], -2.5)
    soil_top = mesh.section_material == table.index("soil_0_8m")
    assert np.all(cen[soil_top, 1] > -2.0)
    # node sets from the free boundary: track on the base top, lining faces the air
    nodes = mesh.section_nodes
    tr = nodes[mesh.node_sets["track"]]
    np.testing.assert_allclose(tr[np.argsort(tr[:, 0])], [[2, -2], [3, -2], [4, -2]])
    li = {tuple(v) for v in nodes[mesh.node_sets["lining_inner"]]}
    assert li == {(2.0, -2.0), (2.0, -1.0), (3.0, -1.0), (4.0, -1.0), (4.0, -2.0)}
    assert mesh.node_sets["surface"].size == 7
    assert report.rule_material == "soil_0_8m"  # the slowest soil
    # the resolved geometry names the file and the id map and round-trips
    res = resolved_geometry(spec)
    assert res["mesh"]["section_file"] == str(path.resolve())
    again = build_mesh(parse_geometry({**res, "absorbing": {"thickness": 1.0}}))[0]
    np.testing.assert_array_equal(again.section_quads, mesh.section_quads)


def test_user_section_relative_to_config(tmp_path):
    _user_section(tmp_path, "sec.vtu")
    cfg_text = (
        '[domain]\nlength_x = 3.0\n[absorbing]\nthickness = 1.0\n'
        '[mesh]\nsection_file = "sec.vtu"\nfmax_hz = 10.0\n'
        '[mesh.section_materials]\n"1" = "soil_0_8m"\n"7" = "soil_16_36m"\n'
        '"2" = "lining"\n"3" = "base"\n'
    )
    (tmp_path / "c.toml").write_text(cfg_text)
    mesh, _, _ = mesh_from_config(str(tmp_path / "c.toml"))
    assert mesh.n_section_quads == 22


def test_user_section_errors(tmp_path):
    path = _user_section(tmp_path)
    cfg = _section_cfg(path)
    del cfg["mesh"]["section_materials"]["7"]
    with pytest.raises(ConfigError, match=r"mesh\.section_materials.*'7'"):
        parse_geometry(cfg)
    with pytest.raises(ConfigError, match=r"mesh\.section_file.*does not exist"):
        parse_geometry(_section_cfg(tmp_path / "nope.vtu"))
    tri = _user_section(tmp_path, "tri.vtu", tri=True)
    with pytest.raises(ConfigError, match=r"mesh\.section_file.*quad"):
        parse_geometry(_section_cfg(tri))
    with pytest.raises(ConfigError, match=r"mesh\.section_material_data"):
        parse_geometry(_section_cfg(path, section_material_data="zone"))
    with pytest.raises(ConfigError, match=r"mesh\.section_materials\.1.*clay"):
        cfg = _section_cfg(path)
        cfg["mesh"]["section_materials"]["1"] = "clay"
        parse_geometry(cfg)
    with pytest.raises(ConfigError, match=r"domain\.half_model"):
        cfg = _section_cfg(path)
        cfg["domain"]["half_model"] = True
        cfg["domain"]["width_y"] = 4.0
        shifted = meshio.read(path)
        shifted.points[:, 0] -= 3.0
        meshio.write(tmp_path / "shifted.vtu", shifted)
        cfg["mesh"]["section_file"] = str(tmp_path / "shifted.vtu")
        parse_geometry(cfg)
    with pytest.raises(ConfigError, match=r"mesh\.section_file.*z = 0"):
        moved = meshio.read(path)
        moved.points[:, 1] -= 1.0
        meshio.write(tmp_path / "moved.vtu", moved)
        parse_geometry(_section_cfg(tmp_path / "moved.vtu"))
    # the file's own 1 m edges break the rule for the slowest soil at 40 Hz (limit 0.82 m)
    with pytest.raises(ConfigError, match=r"mesh\.section_file.*longest edge 1 m.*soil_0_8m"):
        parse_geometry(_section_cfg(path, fmax_hz=40.0, element_size=0.5))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(ConfigError, match=r"absorbing\.thickness"):
            cfg = _section_cfg(path)
            cfg["absorbing"]["thickness"] = 3.5  # the file is 6 m wide: < 3 m allowed
            parse_geometry(cfg)


@pytest.mark.parametrize("suffix", [".msh", ".vtu"])
def test_built_in_section_round_trips_through_a_section_file(tmp_path, suffix):
    # the tunnel section written to a file and read back as a user's section gives the same
    # mesh: nodes, quads, materials and node sets (gmsh physical names map themselves)
    mesh, table, _ = small_tunnel_mesh()
    from vtts_jax.soil.mesh.io import write_section

    path = write_section(mesh, tmp_path / f"section{suffix}")
    cfg = {"domain": {"length_x": 4.0}, "absorbing": {"thickness": 1.5},
           "mesh": {"section_file": str(path), "fmax_hz": 20.0}}
    if suffix == ".vtu":
        cfg["mesh"]["section_materials"] = {str(i): n for i, n in enumerate(table.names)}
    again, table2, report = build_mesh(parse_geometry(cfg))
    assert set(table2.names) == set(table.names)
    key = {tuple(np.round(v, 9)) for v in mesh.section_nodes}
    assert key == {tuple(np.round(v, 9)) for v in again.section_nodes}

    def cells(m, t):
        c = m.section_nodes[m.section_quads].mean(axis=1)
        return sorted((round(y, 9), round(z, 9), t.names[k])
                      for (y, z), k in zip(c, m.section_material, strict=True))

    assert cells(mesh, table) == cells(again, table2)
    for name in ("surface", "bottom", "track", "lining_inner", "lining_outer"):
        a = {tuple(np.round(v, 9)) for v in mesh.section_nodes[mesh.node_sets[name]]}
        b = {tuple(np.round(v, 9)) for v in again.section_nodes[again.node_sets[name]]}
        assert a == b, name
    assert report.quality["min_scaled_jacobian"] > 0.5


@pytest.mark.slow
def test_paper_model_vtu(tmp_path):
    # the paper's full 100 x 100 x 70 m model on its own 1 m hex8 mesh (Section 2.3;
    # configs/paper/h13.toml with the mesh benchmarks/paper_hex8.py puts back) through the writer
    from pathlib import Path

    from vtts_jax.config import load_toml

    cfg = load_toml(Path(__file__).resolve().parents[2] / "configs" / "paper" / "h13.toml")
    cfg["mesh"].update(order=1, element_size=1.0, fmax_hz=40.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mesh, table, report = build_mesh(parse_geometry(cfg))
    path = write_mesh(mesh, tmp_path / "h13.vtu")
    m = meshio.read(path)
    # one lining element through the 0.3 m (the default), 32 cells around
    assert m.points.shape == (mesh.n_nodes, 3) == (733_260, 3)
    hexes = m.get_cells_type("hexahedron")
    assert hexes.shape == (mesh.n_elements, 8) == (707_400, 8)
    ids = m.get_cell_data("material_id", "hexahedron")
    counts = {n: int((ids == i).sum()) for i, n in enumerate(table.names)}
    assert counts == {n: v["n_elements"] for n, v in report.materials.items()}
    assert counts["lining"] == 3_200 and counts["base"] == 1_000


@pytest.mark.slow
def test_shipped_paper_config_through_vtts_mesh(tmp_path):
    # configs/paper/h13.toml as shipped (order 3 at 3 m): `vtts mesh` writes one Lagrange
    # hexahedron of 4 x 4 x 4 GLL nodes per element, with every element's material
    from pathlib import Path

    from vtts_jax.soil.cli import run_mesh

    cfg = Path(__file__).resolve().parents[2] / "configs" / "paper" / "h13.toml"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mesh, table, report = mesh_from_config(str(cfg))
    vtu = run_mesh(cfg, tmp_path / "h13.vtu")
    m = meshio.read(vtu)
    lagrange = m.get_cells_type("VTK_LAGRANGE_HEXAHEDRON")
    assert lagrange.shape == (mesh.n_elements, 64) == (31_416, 64)
    assert m.points.shape == (report.n_nodes, 3)
    assert np.unique(lagrange).size == report.n_nodes  # every GLL node in a cell, none twice
    ids = m.get_cell_data("material_id", "VTK_LAGRANGE_HEXAHEDRON")
    counts = {n: int((ids == i).sum()) for i, n in enumerate(table.names)}
    assert counts == {n: v["n_elements"] for n, v in report.materials.items()}


def test_user_section_file_at_order_n_through_vtts_mesh_and_vtts_soil(tmp_path):
    """A user's straight-sided section at order 2: `vtts mesh` writes its GLL nodes as Lagrange
    hexahedra (one per section quad and x slab) and `vtts soil` runs it to a nonzero, finite
    response at a surface receiver."""
    from vtts_jax.soil.cli import run_mesh, run_soil

    _user_section(tmp_path, "sec.vtu")
    cfg_text = (
        '[domain]\nlength_x = 3.0\n[absorbing]\nthickness = 1.0\n'
        '[mesh]\nsection_file = "sec.vtu"\nfmax_hz = 10.0\norder = 2\n'
        '[mesh.section_materials]\n"1" = "soil_0_8m"\n"7" = "soil_16_36m"\n'
        '"2" = "lining"\n"3" = "base"\n'
        '[time]\nduration = 0.03\n[output]\nfigure = false\n'
        '[[loads.point]]\nposition = [1.5, 3.0, -2.0]\ncomponent = "z"\n'
        'time_function = "ricker"\namplitude = 1.0\nf0 = 60.0\nt0 = 0.02\n'
        '[[receivers]]\nname = "S"\nx = 1.5\ny = 1.0\nz = 0.0\n'
    )
    (tmp_path / "c.toml").write_text(cfg_text)
    vtu = run_mesh(tmp_path / "c.toml", tmp_path / "mesh.vtu")
    m = meshio.read(vtu)
    lagrange = m.get_cells_type("VTK_LAGRANGE_HEXAHEDRON")
    assert lagrange.shape == (22 * 3, 27)
    assert {c.type for c in m.cells} == {"VTK_LAGRANGE_HEXAHEDRON"}
    out = run_soil(tmp_path / "c.toml", tmp_path / "run", progress=False)
    rec = np.load(out / "receivers.npz")
    uz = np.asarray(rec["displacement"])[0, :, 2]
    assert np.all(np.isfinite(uz)) and np.abs(uz).max() > 0.0
    resolved = json.loads((out / "config.resolved.json").read_text())
    assert resolved["derived"]["time_stepping"]["order"] == 2
