"""Geometry config and mesher of the soil model (fast: small boxes, section-only work)."""

import copy
import math
import warnings

import numpy as np
import pytest

from tests.soil.meshes import small_tunnel_cfg
from vtts_jax.config import ConfigError
from vtts_jax.soil.fem.materials import MATERIAL_KEYS, PAPER_MATERIALS
from vtts_jax.soil.mesh.build import build_mesh
from vtts_jax.soil.mesh.config import (
    GEOMETRY_TABLES,
    parse_geometry,
    resolved_geometry,
)


def build(cfg):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return build_mesh(parse_geometry(cfg))


def quad_scaled_jacobians(nodes, quads):
    p = nodes[quads]
    e1 = np.roll(p, -1, axis=1) - p
    e2 = np.roll(p, 1, axis=1) - p
    cross = e1[..., 0] * e2[..., 1] - e1[..., 1] * e2[..., 0]
    return cross / (np.linalg.norm(e1, axis=2) * np.linalg.norm(e2, axis=2))


def hex_volumes_positive(mesh):
    xyz = mesh.nodes()
    p = xyz[mesh.hexahedra()]
    # Jacobian at each of the 8 corners (VTK order): edges to the three neighbours
    nb = {0: (1, 3, 4), 1: (2, 0, 5), 2: (3, 1, 6), 3: (0, 2, 7),
          4: (7, 5, 0), 5: (4, 6, 1), 6: (5, 7, 2), 7: (6, 4, 3)}
    dets = []
    for c, (a, b, d) in nb.items():
        dets.append(np.einsum("ni,ni->n", np.cross(p[:, a] - p[:, c], p[:, b] - p[:, c]),
                              p[:, d] - p[:, c]))
    return np.array(dets)


def test_geometry_tables_name():
    assert GEOMETRY_TABLES == ("domain", "mesh", "tunnel", "layers", "materials")


def test_halfspace_counts_layers_and_sets():
    cfg = {
        "domain": {"kind": "halfspace", "length_x": 8.0, "width_y": 10.0, "depth": 6.0},
        "absorbing": {"thickness": 1.0},
        "mesh": {"element_size": 1.0, "fmax_hz": 20.0},
        "layers": [{"top": 0.0, "bottom": 2.5, "material": "soil_0_8m"},
                   {"top": 2.5, "bottom": 6.0, "material": "soil_36_70m"}],
    }
    mesh, table, report = build(cfg)
    # y: 10 cells; z: 0..2.5 in 3 cells, 2.5..5 in 3 (the bottom absorbing face at 5 m), 5..6 in 1
    assert mesh.n_section_quads == 10 * 7
    assert mesh.n_section_nodes == 11 * 8
    assert mesh.n_x_nodes == 9 and mesh.dx == pytest.approx(1.0)
    assert report.n_dofs == 3 * 11 * 8 * 9
    z_lines = np.unique(np.round(mesh.section_nodes[:, 1], 9))
    assert {-2.5, -5.0, -6.0, 0.0} <= set(z_lines.tolist())
    cen = mesh.section_nodes[mesh.section_quads].mean(axis=1)
    want = np.where(cen[:, 1] > -2.5, table.index("soil_0_8m"), table.index("soil_36_70m"))
    np.testing.assert_array_equal(mesh.section_material, want)
    assert report.interfaces == [dict(depth=2.5, n_cut_quads=0, misassigned_area=0.0,
                                      max_offset=0.0)]
    assert table.names == ("soil_0_8m", "soil_36_70m")
    sets = mesh.node_sets
    assert np.allclose(mesh.section_nodes[sets["surface"], 1], 0.0) and sets["surface"].size == 11
    assert np.allclose(mesh.section_nodes[sets["bottom"], 1], -6.0)
    assert np.allclose(mesh.section_nodes[sets["side_y_min"], 0], -5.0)
    assert "track" not in sets
    assert np.all(hex_volumes_positive(mesh) > 0)
    spec = parse_geometry({**cfg, "tunnel": {"centre_depth": 3.0}})
    assert any("[tunnel] table is not used" in n for n in spec.notes)
    assert spec.x_range == (0.0, 8.0) and spec.y_range == (-5.0, 5.0)
    assert spec.z_range == (-6.0, 0.0)


def test_tunnel_quality_areas_and_symmetry():
    mesh, table, report = build(small_tunnel_cfg())
    nodes, quads = mesh.section_nodes, mesh.section_quads
    sj = quad_scaled_jacobians(nodes, quads)
    assert sj.min() > 0.5, sj.min()  # no inverted or badly distorted quads
    assert report.quality["min_scaled_jacobian"] == pytest.approx(sj.min())
    assert 30.0 < report.quality["min_angle_deg"] and report.quality["max_angle_deg"] < 150.0
    assert report.quality["max_aspect_ratio"] < 6.0
    assert np.all(hex_volumes_positive(mesh) > 0)
    # areas against closed forms (polygonal circles: relative error ~ (2 pi / n)^2 / 6)
    p = nodes[quads]
    area = 0.5 * np.sum(p[:, :, 0] * np.roll(p[:, :, 1], -1, 1)
                        - np.roll(p[:, :, 0], -1, 1) * p[:, :, 1], axis=1)
    assert np.all(area > 0)
    ri, ro, d = 2.7, 3.0, 1.9
    a_lining = area[mesh.section_material == table.index("lining")].sum()
    a_base = area[mesh.section_material == table.index("base")].sum()
    segment = ri**2 * math.acos(d / ri) - d * math.sqrt(ri**2 - d**2)
    assert a_lining == pytest.approx(math.pi * (ro**2 - ri**2), rel=0.01)
    assert a_base == pytest.approx(segment, rel=0.03)
    air = math.pi * ri**2 - segment
    assert area.sum() == pytest.approx(20.0 * 15.0 - air, rel=1e-3)
    # mirror symmetry about y = 0 (the half model relies on it)
    key = {tuple(np.round(v, 7)) for v in nodes}
    mirrored = {tuple(np.round([-y, z], 7)) for y, z in nodes}
    assert key == mirrored
    cen = {tuple(np.round(c, 7)): m for c, m in zip(p.mean(axis=1), mesh.section_material,
                                                    strict=True)}
    assert all(cen[(round(-y, 7) + 0.0, z)] == m for (y, z), m in cen.items())
    assert report.n_section_nodes == mesh.n_section_nodes


@pytest.mark.parametrize("n_lining", [1, 2, 3])
def test_lining_elements_through_thickness(n_lining):
    mesh, table, _ = build(small_tunnel_cfg(mesh={"lining_elements": n_lining}))
    lin = mesh.section_material == table.index("lining")
    ids = np.unique(mesh.section_quads[lin])
    r = np.hypot(mesh.section_nodes[ids, 0], mesh.section_nodes[ids, 1] + 6.5)
    radii = np.unique(np.round(r, 6))
    np.testing.assert_allclose(radii, np.linspace(2.7, 3.0, n_lining + 1), atol=1e-6)
    # each lining quad spans exactly one ring: through-thickness size 0.3 / n
    q = mesh.section_quads[lin]
    rq = np.hypot(mesh.section_nodes[q, 0], mesh.section_nodes[q, 1] + 6.5)
    np.testing.assert_allclose(rq.max(1) - rq.min(1), 0.3 / n_lining, rtol=1e-6)


def test_layer_interfaces_on_element_faces_and_staircase_report():
    mesh, table, report = build(small_tunnel_cfg())
    nodes, quads = mesh.section_nodes, mesh.section_quads
    p = nodes[quads]
    soil = np.isin(mesh.section_material, [table.index(n) for n in
                                           ("soil_8_12m", "soil_12_16m", "soil_16_36m")])
    # the O-grid block is y in [-4, 4], z in [-11, -2] here (grid lines outside 1.25 R)
    cen = p.mean(axis=1)
    in_block = (np.abs(cen[:, 0]) < 4.0) & (cen[:, 1] > -11.0) & (cen[:, 1] < -2.0)
    by_depth = {r["depth"]: r for r in report.interfaces}
    for zi in (-6.0, -10.0):
        straddle = (np.any(p[:, :, 1] > zi + 1e-9, axis=1)
                    & np.any(p[:, :, 1] < zi - 1e-9, axis=1) & soil)
        # Cartesian part: always on element faces
        assert not np.any(straddle & ~in_block)
        assert by_depth[-zi]["n_cut_quads"] == int(straddle.sum())
    # 6 m crosses the tunnel's outer circle: the rays are snapped to it, no staircase
    assert by_depth[6.0]["n_cut_quads"] == 0
    # 10 m passes below the tunnel (0.5 m under it) inside the block: a staircase, bounded
    assert by_depth[10.0]["n_cut_quads"] > 0
    assert by_depth[10.0]["max_offset"] <= 1.0 + 1e-9
    assert by_depth[10.0]["misassigned_area"] < 1.5
    # soil material of every cell outside the block follows its centroid depth exactly
    out = soil & ~in_block
    want = np.select([cen[:, 1] > -6.0, cen[:, 1] > -10.0], [0, 1], 2)
    got = np.array([("soil_8_12m", "soil_12_16m", "soil_16_36m").index(table.names[m])
                    for m in mesh.section_material[out]])
    np.testing.assert_array_equal(got, want[out])


def test_node_sets_tunnel():
    mesh, table, report = build(small_tunnel_cfg())
    nodes, sets = mesh.section_nodes, mesh.node_sets
    zc, ri, d = -6.5, 2.7, 1.9
    tr = nodes[sets["track"]]
    np.testing.assert_allclose(tr[:, 1], zc - d, atol=1e-9)  # flat base top
    half_chord = math.sqrt(ri**2 - d**2)
    assert tr[:, 0].min() == pytest.approx(-half_chord) and tr[:, 0].max() == pytest.approx(
        half_chord)
    assert tr.shape[0] >= 5
    li = nodes[sets["lining_inner"]]
    np.testing.assert_allclose(np.hypot(li[:, 0], li[:, 1] - zc), ri, atol=1e-9)
    assert np.all(li[:, 1] >= zc - d - 1e-9)
    lo = nodes[sets["lining_outer"]]
    np.testing.assert_allclose(np.hypot(lo[:, 0], lo[:, 1] - zc), 3.0, atol=1e-9)
    # every surface node is at z = 0 and the surface is complete (all 21 y lines)
    assert sets["surface"].size == 21
    assert report.node_sets["track"] == sets["track"].size


def test_half_model_is_the_half_of_the_full_model():
    full, _, _ = build(small_tunnel_cfg())
    half, table, report = build(small_tunnel_cfg(domain={"half_model": True}))
    assert half.symmetric_y0
    assert 2 * half.n_section_quads == full.n_section_quads
    keep = {tuple(np.round(v, 7)) for v in full.section_nodes if v[0] >= -1e-9}
    assert keep == {tuple(np.round(v, 7)) for v in half.section_nodes}
    assert half.section_nodes[:, 0].min() == 0.0
    np.testing.assert_array_equal(half.node_sets["symmetry_y0"], half.node_sets["side_y_min"])
    assert np.all(half.section_nodes[half.node_sets["symmetry_y0"], 0] == 0.0)
    # the track includes its centre node on the symmetry plane
    assert np.any(half.section_nodes[half.node_sets["track"], 0] == 0.0)
    assert np.all(quad_scaled_jacobians(half.section_nodes, half.section_quads) > 0.5)


def test_extrusion_spacing_and_x_min():
    mesh, _, report = build(small_tunnel_cfg(domain={"length_x": 5.0, "x_min": -2.5},
                                             mesh={"element_size": 0.75}))
    assert mesh.n_x_elements == 7  # ceil(5 / 0.75)
    assert mesh.dx == pytest.approx(5.0 / 7)
    assert mesh.x_nodes[0] == -2.5 and mesh.x_nodes[-1] == pytest.approx(2.5)
    # background section cells are no larger than the element size
    assert max(m["max_size"] for m in report.materials.values()) <= 0.75 + 1e-9


def test_paper_model_counts_and_size_rule():
    with pytest.warns(UserWarning, match="soil_0_8m"):
        spec = parse_geometry({})
    assert spec.kind == "tunnel" and spec.tunnel["centre_depth"] == 13.0
    assert spec.rule_material == "soil_12_16m"  # the layer holding the tunnel centre
    mesh, table, report = build_mesh(spec)
    # the paper: 100 x 100 x 70 m box of 1 m elements holds about 2.2 million unknowns
    assert report.n_dofs == pytest.approx(2.2e6, rel=0.03)
    m = report.materials
    assert m["soil_12_16m"]["rule_ok"] and m["soil_12_16m"]["governing"]
    assert m["soil_12_16m"]["size_limit"] == pytest.approx(280.254 / 240, rel=1e-4)
    assert not m["soil_0_8m"]["rule_ok"] and not m["soil_8_12m"]["rule_ok"]
    assert any("soil_0_8m" in w for w in report.warnings)
    # one lining element by default (docs/verification_lining.md): the lining is 0.3 m thick
    assert m["lining"]["min_size"] == pytest.approx(0.3)
    assert report.quality["min_scaled_jacobian"] > 0.5
    assert "soil_12_16m" in report.summary()


def test_size_rule_errors_name_the_key():
    with pytest.raises(ConfigError, match=r"mesh\.element_size.*soil_12_16m.*allowed"):
        parse_geometry({"mesh": {"element_size": 1.2}})
    with pytest.raises(ConfigError, match=r"mesh\.element_size.*fmax_hz"):
        parse_geometry({"mesh": {"fmax_hz": 50.0}})
    # the governing layer can be named explicitly
    with pytest.raises(ConfigError, match="soil_0_8m"):
        parse_geometry({"mesh": {"rule_material": "soil_0_8m"}})
    with pytest.warns(UserWarning, match="soil_8_12m"):
        parse_geometry({})


def _expect(cfg, key, *more):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(ConfigError) as info:
            parse_geometry(cfg)
    msg = str(info.value)
    assert key in msg, msg
    for m in more:
        assert m in msg, msg
    return msg


def _with(path, value, cfg=None):
    cfg = copy.deepcopy(cfg if cfg is not None else {})
    table, key = path.split(".")
    cfg.setdefault(table, {})[key] = value
    return cfg


@pytest.mark.parametrize(
    "path,value,key",
    [
        ("tunnel.centre_depth", 2.5, "tunnel.centre_depth"),  # crosses the surface
        ("tunnel.centre_depth", 3.0, "tunnel.centre_depth"),  # touches it
        ("tunnel.centre_depth", 80.0, "tunnel.centre_depth"),  # below the box
        ("tunnel.centre_depth", 63.0, "tunnel.centre_depth"),  # in the bottom absorbing layer
        ("tunnel.centre_y", 60.0, "tunnel.centre_y"),  # outside the box
        ("tunnel.centre_y", -43.0, "tunnel.centre_y"),  # in the side absorbing layer
        ("tunnel.inner_radius", 3.5, "tunnel.inner_radius"),  # lining thicker than the radius
        ("tunnel.inner_radius", 3.0, "tunnel.inner_radius"),
        ("tunnel.inner_radius", 0.0, "tunnel.inner_radius"),
        ("tunnel.outer_radius", -1.0, "tunnel.outer_radius"),
        ("tunnel.base_top_below_centre", 2.7, "tunnel.base_top_below_centre"),
        ("absorbing.thickness", 50.0, "absorbing.thickness"),
        ("absorbing.thickness", -1.0, "absorbing.thickness"),
        ("domain.kind", "box", "domain.kind"),
        ("domain.depth", 0.0, "domain.depth"),
        ("domain.width_y", -5.0, "domain.width_y"),
        ("domain.half_model", "yes", "domain.half_model"),
        ("domain.colour", 1, "domain.colour"),
        ("mesh.element_size", 0.0, "mesh.element_size"),
        ("mesh.lining_elements", 0, "mesh.lining_elements"),
        ("mesh.lining_elements", 1.5, "mesh.lining_elements"),
        ("mesh.fmax_hz", -40.0, "mesh.fmax_hz"),
        ("tunnel.lining_material", "steel", "tunnel.lining_material"),
    ],
)
def test_bad_geometry_names_the_key(path, value, key):
    _expect(_with(path, value), key)


def test_half_model_needs_centred_tunnel():
    _expect({"domain": {"half_model": True}, "tunnel": {"centre_y": 5.0}}, "tunnel.centre_y")


def test_absorbing_thicker_than_the_model():
    msg = _expect({"absorbing": {"thickness": 35.0},
                   "domain": {"length_x": 60.0}}, "absorbing.thickness")
    assert "30" in msg  # half the length is the binding limit
    _expect({"absorbing": {"thickness": 9.0}, "domain": {"kind": "halfspace", "depth": 8.0},
             "layers": [{"top": 0.0, "bottom": 8.0, "material": "soil_36_70m"}]},
            "absorbing.thickness")


@pytest.mark.parametrize(
    "layers,key",
    [
        ([{"top": 1.0, "bottom": 70.0, "material": "soil_0_8m"}], "layers[0].top"),
        ([{"top": 0.0, "bottom": 8.0, "material": "soil_0_8m"},
          {"top": 9.0, "bottom": 70.0, "material": "soil_16_36m"}], "layers[1].top"),  # gap
        ([{"top": 0.0, "bottom": 8.0, "material": "soil_0_8m"},
          {"top": 7.0, "bottom": 70.0, "material": "soil_16_36m"}], "layers[1].top"),  # overlap
        ([{"top": 0.0, "bottom": 8.0, "material": "soil_0_8m"},
          {"top": 8.0, "bottom": 60.0, "material": "soil_16_36m"}], "layers[1].bottom"),
        ([{"top": 0.0, "bottom": 80.0, "material": "soil_0_8m"}], "layers[0].bottom"),
        ([{"top": 0.0, "bottom": 0.0, "material": "soil_0_8m"}], "layers[0].bottom"),
        ([{"top": 0.0, "bottom": 70.0, "material": "clay"}], "layers[0].material"),
        ([{"top": 0.0, "bottom": 70.0}], "layers[0].material"),
        ([{"top": 0.0, "bottom": 70.0, "material": "soil_0_8m", "color": 1}], "layers[0].color"),
        ([], "layers"),
    ],
)
def test_layers_must_cover_the_depth(layers, key):
    _expect({"layers": layers}, key)


@pytest.mark.parametrize(
    "props,key",
    [
        ({"poisson_ratio": 0.5}, "materials.soil_0_8m.poisson_ratio"),
        ({"poisson_ratio": 0.6}, "materials.soil_0_8m.poisson_ratio"),
        ({"poisson_ratio": -0.2}, "materials.soil_0_8m.poisson_ratio"),
        ({"youngs_modulus": 0.0}, "materials.soil_0_8m.youngs_modulus"),
        ({"youngs_modulus": -1e6}, "materials.soil_0_8m.youngs_modulus"),
        ({"density": 0.0}, "materials.soil_0_8m.density"),
        ({"density": -1600.0}, "materials.soil_0_8m.density"),
        ({"damping_ratio": 1.0}, "materials.soil_0_8m.damping_ratio"),
        ({"damping_ratio": -0.01}, "materials.soil_0_8m.damping_ratio"),
        ({"shear_wave_speed": 200.0, "p_wave_speed": 250.0}, "materials.soil_0_8m.p_wave_speed"),
        ({"shear_wave_speed": 200.0}, "p_wave_speed"),
        ({"shear_wave_speed": 200.0, "p_wave_speed": 500.0, "poisson_ratio": 0.3},
         "materials.soil_0_8m"),
        ({"stiffness": 1.0}, "materials.soil_0_8m.stiffness"),
    ],
)
def test_bad_material_names_the_key(props, key):
    msg = _expect({"materials": {"soil_0_8m": props}}, key)
    if "poisson_ratio" in props and len(props) == 1:
        assert "[0, 0.5)" in msg


def test_new_material_needs_all_properties():
    _expect({"materials": {"clay": {"density": 1800.0}},
             "layers": [{"top": 0.0, "bottom": 70.0, "material": "clay"}]}, "clay", "missing")


def test_materials_from_velocities_and_overrides():
    cfg = {
        "domain": {"kind": "halfspace", "length_x": 10.0, "width_y": 10.0, "depth": 10.0},
        "absorbing": {"thickness": 2.0},
        "mesh": {"fmax_hz": 20.0},
        "layers": [{"top": 0.0, "bottom": 10.0, "material": "mfs_soil"}],
        "materials": {"mfs_soil": {"density": 1900.0, "p_wave_speed": 468.0,
                                   "shear_wave_speed": 250.0, "damping_ratio": 0.04}},
    }
    spec = parse_geometry(cfg)
    m = spec.materials["mfs_soil"]
    assert set(m) == set(MATERIAL_KEYS)
    assert m["poisson_ratio"] == pytest.approx((468**2 - 2 * 250**2) / (2 * (468**2 - 250**2)))
    assert m["youngs_modulus"] == pytest.approx(2 * 1900 * 250**2 * (1 + m["poisson_ratio"]))
    # a partial override of a paper material keeps its other Table 3/4 values
    spec2 = parse_geometry({"materials": {"lining": {"youngs_modulus": 30e9}}})
    assert spec2.materials["lining"]["youngs_modulus"] == 30e9
    assert spec2.materials["lining"]["density"] == PAPER_MATERIALS["lining"]["density"]


@pytest.mark.parametrize("half", [False, True])
def test_resolved_geometry_round_trips(half):
    cfg = small_tunnel_cfg(domain={"half_model": half},
                           materials={"soil_8_12m": {"damping_ratio": 0.03}})
    spec = parse_geometry(cfg)
    res = resolved_geometry(spec)
    assert set(res) <= set(GEOMETRY_TABLES)
    for props in res["materials"].values():
        assert tuple(props) == MATERIAL_KEYS
    assert res["materials"]["soil_8_12m"]["damping_ratio"] == 0.03
    again = parse_geometry({**res, "absorbing": {"thickness": 2.0}})
    assert resolved_geometry(again) == res
    m1, t1, _ = build(cfg)
    m2, t2, _ = build({**res, "absorbing": {"thickness": 2.0}})
    np.testing.assert_array_equal(m1.section_nodes, m2.section_nodes)
    np.testing.assert_array_equal(m1.section_quads, m2.section_quads)
    np.testing.assert_array_equal(m1.section_material, m2.section_material)
    assert t1.names == t2.names
    # and the mesh itself is deterministic
    m3, _, _ = build(cfg)
    np.testing.assert_array_equal(m1.section_nodes, m3.section_nodes)


def test_other_tables_are_left_to_the_solver():
    cfg = small_tunnel_cfg()
    cfg["time"] = {"duration": 1.0}
    cfg["absorbing"]["kind"] = "graded"
    spec = parse_geometry(cfg)
    assert spec.absorbing_thickness == 2.0


@pytest.mark.parametrize("depth,h", [(9.0, 0.8), (13.0, 1.0), (17.0, 1.0), (21.0, 1.0)])
def test_paper_depths_mesh_cleanly(depth, h):
    # a short model (length 12 m): the paper's layers with the tunnel at the study's depths. At
    # 9 m the tunnel's layer (8-12 m, Cs 205 m/s) needs dx < 0.854 m for fmax = 40 Hz.
    if h == 0.8:
        with pytest.raises(ConfigError, match="soil_8_12m"):
            parse_geometry({"tunnel": {"centre_depth": depth}})
    spec = parse_geometry({"tunnel": {"centre_depth": depth}, "domain": {"length_x": 12.0},
                           "mesh": {"element_size": h}})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mesh, table, report = build_mesh(spec)
    assert report.quality["min_scaled_jacobian"] > 0.5
    assert report.materials[spec.rule_material]["rule_ok"]
    for it in report.interfaces:
        assert it["misassigned_area"] < 2.0


def test_tunnel_without_base():
    mesh, table, report = build(small_tunnel_cfg(tunnel={"base_material": ""}))
    assert "base" not in table.names
    nodes, sets = mesh.section_nodes, mesh.node_sets
    # the whole inner face is free; 'track' is the invert node
    np.testing.assert_allclose(np.hypot(nodes[sets["lining_inner"], 0],
                                        nodes[sets["lining_inner"], 1] + 6.5), 2.7, atol=1e-9)
    np.testing.assert_allclose(nodes[sets["track"]], [[0.0, -6.5 - 2.7]], atol=1e-9)
    assert report.quality["min_scaled_jacobian"] > 0.5
    _expect(small_tunnel_cfg(tunnel={"base_material": "lining"}), "tunnel.base_material")


def _paper_config(name):
    from pathlib import Path

    from vtts_jax.config import load_toml

    return load_toml(Path(__file__).resolve().parents[2] / "configs" / "paper" / name)


#: The depth configs' soil discretisation: order-3 spectral elements at 3 m, the size rule
#: checked at 24 Hz (their [mesh] comments; docs/paper_study_sem.md)
PAPER_MESH = {"order": 3, "element_size": 3.0, "fmax_hz": 24.0}


def test_paper_configs():
    # the depth configs are the built-in geometry (the paper's) on their order-3 mesh, and every
    # element of every depth passes the size rule: no warning from the spec or the built mesh
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        h13 = parse_geometry(_paper_config("h13.toml"))
        assert resolved_geometry(h13) == resolved_geometry(parse_geometry({"mesh": PAPER_MESH}))
        for name, depth in (("h9.toml", 9.0), ("h13.toml", 13.0), ("h17.toml", 17.0),
                            ("h21.toml", 21.0)):
            spec = parse_geometry(_paper_config(name))
            assert spec.tunnel["centre_depth"] == depth
            assert {k: spec.mesh[k] for k in PAPER_MESH} == PAPER_MESH
            assert spec.materials == h13.materials
            _, _, report = build_mesh(spec)
            assert report.warnings == [] and all(m["rule_ok"] for m in report.materials.values())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mfs = parse_geometry(_paper_config("mfs_benchmark.toml"))
    # the depth configs are runnable impulse-response runs: the solver accepts their run tables,
    # the load sits on a track node, the receivers on the surface out to about 1.5 H
    from vtts_jax.soil.run_config import parse_run

    for name, depth in (("h9.toml", 9.0), ("h13.toml", 13.0), ("h17.toml", 17.0),
                        ("h21.toml", 21.0)):
        cfg = _paper_config(name)
        run = parse_run(cfg)
        (load,) = run["loads"]["point"]
        assert load["position"] == [50.0, 0.0, -(depth + 1.9)]
        ys = [r["y"] for r in run["receivers"]]
        assert all(r["z"] == 0.0 for r in run["receivers"])
        assert ys[1] - ys[0] == 2.0 and 1.4 * depth <= ys[-1] <= 1.6 * depth
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mesh, _, _ = build_mesh(parse_geometry({"domain": {"length_x": 12.0}}))
    tr = mesh.section_nodes[mesh.node_sets["track"]]
    assert np.min(np.hypot(tr[:, 0] - 0.0, tr[:, 1] + 14.9)) < 1e-9
    t = mfs.material_table()
    cp, cs = (np.asarray(v) for v in t.wave_speeds())
    i = t.index("mfs_soil")
    assert (cp[i], cs[i]) == pytest.approx((468.0, 250.0), rel=1e-5)
    assert mfs.materials["mfs_lining"]["youngs_modulus"] == 30e9
    assert mfs.tunnel["centre_depth"] == 9.0 and mfs.tunnel["base_material"] == ""


def test_layer_areas_and_staircase_convergence():
    # the 6 m interface crosses the tunnel 0.5 m above its centre: layer 0-6 m is the 20 x 6 m
    # strip minus the circular cap of radius 3 m above that chord (exact on faces, the circle
    # polygonal); the 10 m interface is a staircase whose misassigned area falls ~ h
    ro, c = 3.0, 0.5
    cap = ro**2 * math.acos(c / ro) - c * math.sqrt(ro**2 - c**2)
    wrong = []
    for h in (1.0, 0.5, 0.25):
        mesh, table, report = build(small_tunnel_cfg(mesh={"element_size": h, "fmax_hz": 10.0}))
        p = mesh.section_nodes[mesh.section_quads]
        area = 0.5 * np.sum(p[:, :, 0] * np.roll(p[:, :, 1], -1, 1)
                            - np.roll(p[:, :, 0], -1, 1) * p[:, :, 1], axis=1)
        a1 = area[mesh.section_material == table.index("soil_8_12m")].sum()
        assert a1 == pytest.approx(20.0 * 6.0 - cap, rel=2e-3)
        wrong.append({r["depth"]: r for r in report.interfaces}[10.0]["misassigned_area"])
    assert wrong[0] > wrong[1] > wrong[2] > 0
    assert wrong[0] / wrong[2] > 3.0  # about first order in h


def test_tunnel_depth_sweep_quality():
    # every depth from 0.3 m of cover to 0.5 m above the bottom absorbing layer meshes with good
    # quads; interfaces near the tunnel are snapped where that keeps the spacing, else staircased
    for depth in np.arange(3.3, 10.0, 0.2):
        mesh, table, report = build(small_tunnel_cfg(tunnel={"centre_depth": float(depth)}))
        assert report.quality["min_scaled_jacobian"] > 0.5, depth
        for it in report.interfaces:
            assert it["misassigned_area"] < 1.5, (depth, it)
        tr = mesh.section_nodes[mesh.node_sets["track"]]
        np.testing.assert_allclose(tr[:, 1], -depth - 1.9, atol=1e-9)


@pytest.mark.parametrize("d", [0.0, 0.6, 1.2, 1.9, 2.2])
def test_base_for_any_track_level(d):
    # from a half-filled invert (d = 0) to a thin base: good quads, exact segment area (up to
    # the polygonal arc), a flat track across the whole chord
    mesh, table, report = build(small_tunnel_cfg(tunnel={"base_top_below_centre": d}))
    ri, zc = 2.7, -6.5
    base = mesh.section_material == table.index("base")
    sj = quad_scaled_jacobians(mesh.section_nodes, mesh.section_quads[base])
    # the segment's corner angle acos(d / ri) bounds the corner cell: sin of it at best
    assert sj.min() > min(0.5, 0.8 * math.sin(math.acos(d / ri)))
    p = mesh.section_nodes[mesh.section_quads[base]]
    area = 0.5 * np.sum(p[:, :, 0] * np.roll(p[:, :, 1], -1, 1)
                        - np.roll(p[:, :, 0], -1, 1) * p[:, :, 1], axis=1)
    assert np.all(area > 0)
    # exactly the polygon of its arc nodes (on the lining's inner circle) closed by the chord
    ids = np.unique(mesh.section_quads[base])
    q = mesh.section_nodes[ids]
    on_arc = q[np.abs(np.hypot(q[:, 0], q[:, 1] - zc) - ri) < 1e-9]
    poly = on_arc[np.argsort(np.arctan2(on_arc[:, 1] - zc, on_arc[:, 0]))]
    poly_area = 0.5 * abs(np.sum(poly[:, 0] * np.roll(poly[:, 1], -1)
                                 - np.roll(poly[:, 0], -1) * poly[:, 1]))
    assert area.sum() == pytest.approx(poly_area, rel=1e-12)
    segment = ri**2 * math.acos(d / ri) - d * math.sqrt(ri**2 - d**2)
    assert area.sum() == pytest.approx(segment, rel=0.05)
    tr = mesh.section_nodes[mesh.node_sets["track"]]
    np.testing.assert_allclose(tr[:, 1], zc - d, atol=1e-9)
    assert np.ptp(tr[:, 0]) == pytest.approx(2 * math.sqrt(ri**2 - d**2))


def test_off_centre_tunnel():
    mesh, table, report = build(small_tunnel_cfg(tunnel={"centre_y": 2.5}))
    assert report.quality["min_scaled_jacobian"] > 0.5
    tr = mesh.section_nodes[mesh.node_sets["track"]]
    half_chord = math.sqrt(2.7**2 - 1.9**2)
    assert tr[:, 0].min() == pytest.approx(2.5 - half_chord)
    assert tr[:, 0].max() == pytest.approx(2.5 + half_chord)
    li = mesh.section_nodes[mesh.node_sets["lining_inner"]]
    np.testing.assert_allclose(np.hypot(li[:, 0] - 2.5, li[:, 1] + 6.5), 2.7, atol=1e-9)
    _expect(small_tunnel_cfg(tunnel={"centre_y": 2.5}, domain={"half_model": True}),
            "tunnel.centre_y")


def test_patch_test_on_the_tunnel_mesh(formulation="incompatible"):
    # the O-grid and base cells are not parallelograms: a linear displacement field must still
    # give zero internal force at every interior node (agreed operator interface, homogeneous)
    import jax
    import jax.numpy as jnp

    from vtts_jax.soil.fem.operator import make_internal_force, section_stiffness

    mesh, _, _ = build(small_tunnel_cfg(domain={"length_x": 3.0}, absorbing={"thickness": 1.0}))
    with jax.enable_x64(True):
        nq = mesh.n_section_quads
        ke = section_stiffness(mesh, jnp.full(nq, 1e8), jnp.full(nq, 5e7),
                               formulation=formulation)
        a = np.array([[1e-3, 2e-4, -3e-4], [5e-4, -2e-3, 1e-4], [-1e-4, 3e-4, 1.5e-3]])
        u = mesh.flat_to_field(mesh.nodes() @ a.T)
        f = np.asarray(make_internal_force(mesh, dtype=jnp.float64)(jnp.asarray(u), ke))
    boundary = np.zeros(mesh.n_section_nodes, dtype=bool)
    for name in ("surface", "bottom", "side_y_min", "side_y_max", "track", "lining_inner"):
        boundary[mesh.node_sets[name]] = True
    assert np.abs(f[:, ~boundary, 1:-1]).max() < 1e-10 * np.abs(f).max()
    assert np.abs(f[:, boundary]).max() > 1e-3 * np.abs(f).max()  # the test can fail


def test_twin_tunnels():
    cfg = small_tunnel_cfg(domain={"width_y": 40.0}, tunnel={"centre_y": [-8.0, 8.0]})
    mesh, table, report = build(cfg)
    single, t1, _ = build(small_tunnel_cfg())
    assert report.quality["min_scaled_jacobian"] > 0.5
    nodes, sets = mesh.section_nodes, mesh.node_sets

    def area(m, t, name):
        p = m.section_nodes[m.section_quads[m.section_material == t.index(name)]]
        return (0.5 * np.sum(p[:, :, 0] * np.roll(p[:, :, 1], -1, 1)
                             - np.roll(p[:, :, 0], -1, 1) * p[:, :, 1], axis=1)).sum()

    for name in ("lining", "base"):
        assert area(mesh, table, name) == pytest.approx(2 * area(single, t1, name), rel=1e-9)
    for i, yc in enumerate((-8.0, 8.0)):
        tr = nodes[sets[f"track_{i}"]]
        np.testing.assert_allclose(tr[:, 1], -8.4, atol=1e-9)
        assert tr[:, 0].mean() == pytest.approx(yc)
        li = nodes[sets[f"lining_inner_{i}"]]
        np.testing.assert_allclose(np.hypot(li[:, 0] - yc, li[:, 1] + 6.5), 2.7, atol=1e-9)
    assert sets["track"].size == sets["track_0"].size + sets["track_1"].size
    # the half model (loads symmetric about y = 0) holds the tunnel at +8 m
    half, _, _ = build({**cfg, "domain": {**cfg["domain"], "half_model": True}})
    assert 2 * half.n_section_quads == mesh.n_section_quads
    assert half.section_nodes[half.node_sets["track_0"], 0].mean() == pytest.approx(8.0)
    # an asymmetric pair, and the checks
    m2, _, r2 = build(small_tunnel_cfg(domain={"width_y": 40.0}, tunnel={"centre_y": [-9.0, 4.0]}))
    assert r2.quality["min_scaled_jacobian"] > 0.5 and m2.node_sets["track_1"].size > 0
    wide = {"width_y": 40.0}
    _expect(small_tunnel_cfg(domain=wide, tunnel={"centre_y": [-3.0, 3.0]}), "tunnel.centre_y",
            "closer than")
    _expect(small_tunnel_cfg(domain={**wide, "half_model": True},
                             tunnel={"centre_y": [-9.0, 4.0]}), "tunnel.centre_y", "symmetric")
    _expect(small_tunnel_cfg(domain=wide, tunnel={"centre_y": [-8.0, 16.0]}), "tunnel.centre_y[1]")
    _expect(small_tunnel_cfg(domain=wide, tunnel={"centre_y": []}), "tunnel.centre_y")
    spec = parse_geometry(cfg)
    assert resolved_geometry(parse_geometry({**resolved_geometry(spec),
                                             "absorbing": {"thickness": 2.0}})) == \
        resolved_geometry(spec)


def test_step_length_is_the_operator_element_bound():
    # the mesher's geometric step length equals c_p x the operator's element bound 2 / omega_e
    # (own lumped mass, incompatible modes), so it measures what the solver's time step sees
    import jax
    import jax.numpy as jnp

    from vtts_jax.soil.fem.operator import element_omega_max, lumped_mass, section_stiffness
    from vtts_jax.soil.mesh.tunnel import STEP_LENGTH_POISSON, step_length

    mesh, _, _ = build(small_tunnel_cfg(domain={"length_x": 2.0}, absorbing={"thickness": 0.5}))
    e, nu, rho = 1.0e9, STEP_LENGTH_POISSON, 2000.0
    lam, mu = e * nu / ((1 + nu) * (1 - 2 * nu)), e / (2 * (1 + nu))
    nq = mesh.n_section_quads
    with jax.enable_x64(True):
        ke = np.asarray(section_stiffness(mesh, jnp.full(nq, lam), jnp.full(nq, mu)))
        mass = np.asarray(lumped_mass(mesh, jnp.full(nq, rho)))
    dt_e = 2.0 / element_omega_max(mesh, ke, mass, np.full(nq, rho))
    cp = math.sqrt((lam + 2 * mu) / rho)
    got = step_length(mesh.section_nodes[mesh.section_quads], mesh.dx)
    np.testing.assert_allclose(got, cp * dt_e, rtol=1e-9)
    # a 0.3 x 0.5 m brick extruded by 1 m: close to its 0.3 m thickness
    brick = np.array([[[0.0, 0.0], [0.5, 0.0], [0.5, 0.3], [0.0, 0.3]]])
    assert 0.97 * 0.3 < step_length(brick, 1.0)[0] < 0.3


@pytest.mark.parametrize("depth,h,ratio", [(13.0, 1.0, 1.0), (21.0, 1.0, 1.0), (9.0, 0.8, 0.9)])
def test_base_cells_do_not_set_the_step_with_one_lining_element(depth, h, ratio):
    # the base's corner cells used to set the concrete's stable step with one lining element
    # (h13: 6.42e-5 s against the lining's 7.96e-5 s). At 1 m every base cell now allows a longer
    # step than the thinnest lining cell; at 0.8 m (h9) the base still governs, by < 10 %
    # (it was 24 % before: 5.9e-5 against 7.7e-5 s)
    from vtts_jax.soil.mesh.tunnel import step_length

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        spec = parse_geometry({"tunnel": {"centre_depth": depth}, "domain": {"length_x": 12.0},
                               "mesh": {"element_size": h, "lining_elements": 1}})
        mesh, table, report = build_mesh(spec)
    lengths = step_length(mesh.section_nodes[mesh.section_quads], mesh.dx)
    cp, _ = (np.asarray(v) for v in table.wave_speeds())
    dt = lengths / cp[mesh.section_material]
    lin = mesh.section_material == table.index("lining")
    base = mesh.section_material == table.index("base")
    assert dt[base].min() > ratio * dt[lin].min()
    if ratio == 1.0:
        assert dt.min() == dt[lin].min()  # the lining governs the whole section
    assert report.quality["min_scaled_jacobian"] > 0.5
