"""Order-N models through the product's set-up: ``setup`` on an ExtrudedSem (sem_setup.py),
SoilSolver, the config's ``[mesh] order``, loads and receivers with the element basis, and
``vtts mesh`` / ``vtts soil`` at order N."""

from __future__ import annotations

import copy
from functools import cache

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vtts_jax.config import ConfigError
from vtts_jax.soil.boundary.spec import AbsorbingSpec
from vtts_jax.soil.fem.materials import MaterialTable
from vtts_jax.soil.fem.sem_extruded import ExtrudedSem
from vtts_jax.soil.mesh.types import ExtrudedMesh, box_mesh
from vtts_jax.soil.run_config import SolverTable, TimeTable
from vtts_jax.soil.solver.model_setup import setup
from vtts_jax.soil.solver.sem_setup import SemSetupInfo
from vtts_jax.soil.solver.simulate import SoilSolver
from vtts_jax.soil.sources.loads import PointLoad, Ricker
from vtts_jax.soil.sources.sem_loads import SemMovingLoad

ONE = MaterialTable.from_velocities(("soil",), [300.0], [150.0], [1800.0], [0.03])
TWO = MaterialTable.from_velocities(("a", "b"), [300.0, 600.0], [150.0, 300.0],
                                    [1800.0, 2000.0], [0.03, 0.01])


@cache
def _box(n: int = 2, half: bool = False, two: bool = False) -> ExtrudedSem:
    m = box_mesh(6.0, 6.0, 6.0, 1.5, y_min=0.0 if half else None)
    m = ExtrudedMesh(section_nodes=m.section_nodes, section_quads=m.section_quads,
                     section_material=(np.arange(m.n_section_quads) % 2 if two
                                       else m.section_material),
                     x_nodes=m.x_nodes, material_names=("a", "b") if two else ("soil",),
                     symmetric_y0=half, node_sets=m.node_sets)
    return ExtrudedSem.from_extruded(m, n)


def test_setup_dispatches_and_chooses_a_stable_step():
    sem = _box()
    problem, info = setup(sem, ONE, absorbing=AbsorbingSpec(thickness=1.5))
    assert isinstance(info, SemSetupInfo) and info.order == 2
    assert info.dt == pytest.approx(0.9 * info.dt_stable)
    assert info.dt_stable <= info.dt_undamped
    derived = info.derived(10)
    assert derived["time_stepping"]["scheme"] == "single"
    assert derived["time_stepping"]["order"] == 2
    assert derived["absorbing_faces"] == ["x_min", "x_max", "y_min", "y_max", "z_min"]
    # value-hashed: an equal set-up is the same problem (one compiled program)
    problem2, _ = setup(_box(), ONE, absorbing=AbsorbingSpec(thickness=1.5))
    assert problem == problem2 and hash(problem) == hash(problem2)
    # the absorbing boundary adds damping on the faces only
    d = np.asarray(info.arrays.damping)
    _, bare = setup(sem, ONE, absorbing=AbsorbingSpec(enabled=False))
    extra = d - np.asarray(bare.arrays.damping)
    assert extra.min() >= 0.0 and extra.max() > 0.0
    inner = (np.abs(sem.section_nodes[:, 0]) < 1.4) & (sem.section_nodes[:, 1] > -4.4)
    xin = (sem.x_nodes > 1.6) & (sem.x_nodes < 4.4)
    assert np.all(extra[:, inner][:, :, xin] == 0.0)


def test_dt_above_the_stable_step_is_refused():
    _, info = setup(_box(), ONE, absorbing=AbsorbingSpec(enabled=False))
    with pytest.raises(ConfigError, match=r"time\.dt"):
        setup(_box(), ONE, time=TimeTable(dt=1.01 * info.dt_stable),
              absorbing=AbsorbingSpec(enabled=False))


def test_constraints_of_half_and_quarter_models_and_a_fixed_bottom():
    sem = _box(half=True)
    solver = SolverTable(symmetry_x0=True, fixed_bottom=True)
    _, info = setup(sem, ONE, solver, absorbing=AbsorbingSpec(enabled=False))
    mask = np.asarray(info.mask)
    y, z = sem.section_nodes[:, 0], sem.section_nodes[:, 1]
    assert np.all(mask[1, np.abs(y) < 1e-12, :] == 0.0)
    assert np.all(mask[0, :, 0] == 0.0)
    assert np.all(mask[:, np.abs(z - z.min()) < 1e-12, :] == 0.0)
    free = (np.abs(y) > 1e-9) & (z > z.min() + 1e-9)
    assert np.all(mask[:, free][:, :, 1:] == 1.0)


def test_stiffness_damping_policy_and_per_element_beta():
    sem = _box(two=True)
    off = AbsorbingSpec(enabled=False)
    _, none = setup(sem, TWO, SolverTable(stiffness_damping="none"), absorbing=off)
    assert none.dt_stable == pytest.approx(none.dt_undamped, rel=1e-12)
    _, full = setup(sem, TWO, SolverTable(stiffness_damping="all"), absorbing=off)
    assert not full.uniform_beta and full.arrays.beta_q is not None
    assert full.dt_stable < full.dt_undamped
    # the closed-form per-element damped step at the governing element
    k = int(np.argmin(full.bounds.omega_q))
    assert full.bounds.omega_q.shape == (sem.n_section_elements,) and k >= 0
    with pytest.raises(ConfigError, match=r"solver\.beta_mode"):
        setup(sem, TWO, SolverTable(stiffness_damping="all", beta_mode="uniform"),
              absorbing=off)


def test_system_is_the_set_up_arrays_and_differentiable():
    sem = _box()
    _, info = setup(sem, ONE, absorbing=AbsorbingSpec(thickness=1.5))
    again = info.system(ONE)
    for a, b in zip(jax.tree_util.tree_leaves(info.arrays), jax.tree_util.tree_leaves(again),
                    strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-6)

    def total_damping(rho):
        m = MaterialTable.from_velocities(("soil",), [300.0], [150.0], rho, [0.03])
        return jnp.sum(info.system(m).damping)

    g = jax.grad(total_damping)(jnp.asarray([1800.0]))
    assert np.isfinite(float(g[0])) and float(g[0]) > 0.0


def test_point_and_moving_loads_use_the_element_basis():
    sem = _box(3)
    p = [2.3, 0.4, -1.1]
    point = PointLoad(sem, p, "z", Ricker(1.0, 10.0))
    moving = SemMovingLoad(sem, p[0], p[1], p[2], 0.0, "z", Ricker(1.0, 10.0))
    t = jnp.asarray(0.1)
    i1, v1 = point.nodal(t)
    i2, v2 = moving.nodal(t)
    f1 = np.zeros(sem.n_dofs)
    f2 = np.zeros(sem.n_dofs)
    np.add.at(f1, np.asarray(i1), np.asarray(v1))
    np.add.at(f2, np.asarray(i2), np.asarray(v2))
    # float32: the moving load's x weights are evaluated in JAX (product form)
    np.testing.assert_allclose(f2, f1, atol=1e-6 * np.abs(f1).max())
    # moving: the force is conserved along the way, and off outside the model
    ride = SemMovingLoad(sem, -1.0, 0.4, -1.1, 20.0, "z", Ricker(1.0, 10.0))
    for tt in (0.06, 0.12, 0.2, 0.3):
        _, v = ride.nodal(jnp.asarray(tt))
        assert float(v.sum()) == pytest.approx(float(ride.amplitude(jnp.asarray(tt))), abs=1e-7)
    _, v = ride.nodal(jnp.asarray(0.01))
    assert float(jnp.abs(v).max()) == 0.0


def test_receivers_outside_are_config_errors_naming_the_key():
    with pytest.raises(ConfigError, match=r"receivers\[1\]"):
        SoilSolver(_box(), ONE, receivers=[[1.0, 0.0, 0.0], [1.0, 0.0, 2.0]],
                   absorbing=AbsorbingSpec(enabled=False))


def _tunnel_cfg(order: int) -> dict:
    from vtts_jax.config import load_toml

    cfg = load_toml("configs/quickstart_soil.toml")
    cfg = copy.deepcopy(cfg)
    cfg["domain"].update(length_x=8.0, width_y=24.0, depth=14.0)
    # 2 m elements at order 2 and 3 keep the size rule up to 15 Hz
    cfg["mesh"].update(element_size=2.0, order=order, fmax_hz=15.0)
    cfg["absorbing"]["thickness"] = 2.0
    cfg["tunnel"]["centre_depth"] = 6.0
    cfg["layers"][0]["bottom"] = 6.0
    cfg["layers"][1]["top"] = 6.0
    cfg["layers"][1]["bottom"] = 14.0
    # on the track level (centre depth 6 m, base top 1.9 m below it), receivers on the surface
    cfg["loads"]["point"][0]["position"] = [4.0, 0.0, -7.9]
    cfg["receivers"] = {"start": [4.0, 0.0, 0.0], "stop": [4.0, 8.0, 0.0], "n": 5,
                        "prefix": "S"}
    return cfg


def test_a_tunnel_config_at_order_3_runs_on_curved_lining():
    from vtts_jax.soil.factory import from_config
    from vtts_jax.soil.fem.sem_curved import tunnel_circles
    from vtts_jax.soil.mesh.config import parse_geometry

    cfg = _tunnel_cfg(3)
    solver, run, report = from_config(cfg)
    sem = solver.mesh
    assert isinstance(sem, ExtrudedSem) and sem.order == 3
    assert report.order == 3 and report.n_dofs == sem.n_dofs
    # every lining node of an arc edge is on its circle: the section is curved
    spec = parse_geometry(cfg)
    yz = sem.section_nodes
    for c in tunnel_circles(spec):
        r = np.hypot(yz[:, 0] - c.centre[0], yz[:, 1] - c.centre[1])
        on = np.abs(r - c.radius) < 1e-9 * c.radius
        assert on.sum() > np.sum(np.abs(np.hypot(*(sem.skeleton.section_nodes
                                                   - np.asarray(c.centre)).T) - c.radius)
                                 < 1e-9 * c.radius)
    res = solver.run(20, progress=False)
    u = np.asarray(res.displacement)
    assert u.shape == (len(run["receivers"]), 20, 3) and np.all(np.isfinite(u))


def test_vtts_mesh_writes_the_gll_nodes(tmp_path):
    import meshio

    from vtts_jax.calibrate.tomlw import dumps
    from vtts_jax.soil.cli import run_mesh

    cfg = _tunnel_cfg(2)
    path = tmp_path / "t.toml"
    path.write_text(dumps(cfg))
    out = run_mesh(path, tmp_path / "mesh.vtu")
    m = meshio.read(out)
    from vtts_jax.soil.factory import element_mesh
    from vtts_jax.soil.mesh.build import build_mesh
    from vtts_jax.soil.mesh.config import parse_geometry

    spec = parse_geometry(cfg)
    sem = element_mesh(build_mesh(spec)[0], spec)
    assert m.points.shape[0] == sem.n_nodes
    assert sum(len(c.data) for c in m.cells) == sem.n_elements


def test_order_is_checked_and_sets_the_size_rule():
    from vtts_jax.soil.mesh.config import element_size_limit, parse_geometry

    cfg = _tunnel_cfg(7)
    with pytest.raises(ConfigError, match=r"mesh\.order"):
        parse_geometry(cfg)
    mat = {"density": 1800.0, "youngs_modulus": 1.0e8, "poisson_ratio": 0.3,
           "damping_ratio": 0.0}
    h1 = element_size_limit(mat, 40.0, 1)
    assert element_size_limit(mat, 40.0, 4) == pytest.approx(4.0 * h1)  # 4 Cs / (6 fmax)
    assert element_size_limit(mat, 40.0, 2) == pytest.approx(h1)  # 2 Cs / (12 fmax)
    cfg = _tunnel_cfg(2)
    cfg["mesh"].update(element_size=2.5, fmax_hz=30.0)  # above 2 Cs/(12 fmax) = 1.14 m
    with pytest.raises(ConfigError, match="order 2"):
        parse_geometry(cfg)


def test_local_time_stepping_at_order_2_follows_single_rate():
    """LTS on order-N elements (SemLTSFilter): a coarse step 4x the single-rate one, the fine
    level (the concrete) substepped, the stability check passed; the surface records follow
    the single-rate run's (measured 3.0e-4 relative L2 over 0.05 s; p = 5 on 11 of 61
    section elements)."""
    from vtts_jax.soil.factory import from_config

    cfg = _tunnel_cfg(2)
    single, _, _ = from_config(cfg, time_stepping="single")
    cfg_lts = copy.deepcopy(cfg)
    cfg_lts["time"]["dt"] = 4.0 * single.dt
    lts, _, _ = from_config(cfg_lts, time_stepping="lts")
    info = lts.info.time_stepping_info()
    assert info["scheme"] == "lts" and info["stability"]["stable"]
    assert lts.lts_levels.p >= 4 and 0 < len(lts.lts_levels.fine_quads) < lts.mesh.n_section_quads
    t_end = 0.05
    a = lts.run(lts.n_steps_for(t_end), progress=False)
    b = single.run(single.n_steps_for(t_end), progress=False)
    ta, tb = np.asarray(a.t), np.asarray(b.t)
    ua, ub = np.asarray(a.displacement), np.asarray(b.displacement)
    ub_at_a = np.stack([np.stack([np.interp(ta, tb, ub[p, :, c]) for c in range(3)], -1)
                        for p in range(ub.shape[0])])
    rel = np.linalg.norm(ua - ub_at_a) / np.linalg.norm(ub_at_a)
    assert np.linalg.norm(ub_at_a) > 0.0
    assert rel < 5e-3, rel


def test_fine_concrete_gets_its_beta_back_at_order_n():
    """Under LTS the order-N fine level's concrete, which the single-rate policy leaves without
    beta K, gets its material's beta back within its substeps' bound, as on hex8
    (setup.lts_fine_beta_keep): the split and p are unchanged, the arrays carry the beta and
    every fine element keeps its stable substep; single rate and ``lts_fine_beta=False`` keep
    the policy's beta."""
    import math

    from vtts_jax.soil.factory import from_config
    from vtts_jax.soil.solver.lts import chebyshev_parameters, quad_stable_steps

    cfg = _tunnel_cfg(2)
    single, _, _ = from_config(cfg, time_stepping="single")
    cfg["time"]["dt"] = 4.0 * single.dt
    s, _, _ = from_config(cfg, time_stepping="lts", stability_check="off")
    plain, _, _ = from_config(cfg, time_stepping="lts", stability_check="off",
                              lts_fine_beta=False)
    lv = s.lts_levels
    assert lv is not None and s.lts_fine_beta_q is not None and plain.lts_fine_beta_q is None
    assert (s.dt, lv.p) == (plain.dt, plain.lts_levels.p)
    np.testing.assert_array_equal(lv.fine_quads, plain.lts_levels.fine_quads)
    got = np.flatnonzero(s.lts_fine_beta_q > 0)
    assert got.size > 0 and np.all(np.isin(got, lv.fine_quads))
    assert np.all(plain.beta_keep[got] == 0.0)
    fine = np.asarray(lv.fine_quads)
    total = np.asarray(s.lts_beta_q)
    kappa = chebyshev_parameters(lv.p, 0.9)[2]
    bound = quad_stable_steps(s.bounds.omega_q[fine], total[fine], lv.p * math.sqrt(kappa))
    assert np.all(bound >= lv.dt * (1.0 - 1e-9))
    np.testing.assert_allclose(np.asarray(s.arrays.beta_q),
                               s.beta_keep * s.bounds.beta_material_q, rtol=1e-5, atol=1e-12)
    np.testing.assert_allclose(total[got] - np.asarray(plain.lts_beta_q)[got],
                               s.lts_fine_beta_q[got] * s.bounds.beta_material_q[got],
                               rtol=1e-9)
    np.testing.assert_array_equal(single.beta_keep, plain.beta_keep)
    assert s.time_stepping_info()["fine_beta"]["elements"] == got.size * s.mesh.n_x_elements


def test_order_n_soil_keeps_its_rayleigh_beta_where_hex8s_rule_would_drop_it():
    """At order N the element bound puts the soil above ``stiffness_xi_max`` (0.30-0.33 at
    order 2, 2 m, here): hex8's rule would leave part of it damped by alpha M alone; "auto"
    takes beta K from the structural concrete only (setup.structural_quads)."""
    from vtts_jax.soil.factory import from_config
    from vtts_jax.soil.solver.setup import stiffness_damping_policy, structural_quads

    s, _, _ = from_config(_tunnel_cfg(2), time_stepping="single")
    frac, xi = s.stiffness_damping_fraction, s.stiffness_xi_at_omega_max
    soil = [n for n in frac if n.startswith("soil")]
    assert soil and all(frac[n] == 1.0 for n in soil)
    assert all(xi[n] > s.stiffness_xi_max for n in soil)
    assert frac["lining"] == 0.0 and frac["base"] == 0.0
    b = s.bounds
    hex8_rule = stiffness_damping_policy(s.mesh, s.info.materials.names, b.beta_material_q,
                                         b.omega_q, "auto", s.stiffness_xi_max)
    assert min(hex8_rule.fraction[n] for n in soil) < 1.0
    # under constant Q every beta is 0: no element carries beta K, whatever the rule keeps
    no_beta = stiffness_damping_policy(s.mesh, s.info.materials.names,
                                       np.zeros_like(b.beta_material_q), b.omega_q, "auto",
                                       s.stiffness_xi_max)
    assert set(no_beta.fraction.values()) == {0.0} and no_beta.keep.min() == 1.0
    cp = np.asarray(s.info.materials.wave_speeds()[0])[np.asarray(s.mesh.section_material)]
    names = np.asarray(s.info.materials.names)[np.asarray(s.mesh.section_material)]
    np.testing.assert_array_equal(structural_quads(cp), np.isin(names, ["lining", "base"]))
