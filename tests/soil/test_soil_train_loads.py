"""Train fastener forces as soil loads (vtts_jax.soil.sources.train_loads)."""

from __future__ import annotations

import copy
import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vtts_jax.config import ConfigError
from vtts_jax.io import write_npz
from vtts_jax.soil.mesh.build import build_mesh
from vtts_jax.soil.mesh.config import parse_geometry
from vtts_jax.soil.sources.loads import nodal_force_field
from vtts_jax.soil.sources.train_loads import (
    STANDARD_HALF_GAUGE,
    fastener_loads,
    parse_train_loads,
    read_forces,
    train_loads_from_config,
)

# A small tunnel model: 12 m along x, 2 m elements, H = 8 m, base top 1.9 m below the centre.
GEOM = {
    "domain": {"kind": "tunnel", "length_x": 12.0, "width_y": 24.0, "depth": 16.0},
    "mesh": {"element_size": 2.0, "fmax_hz": 10.0, "lining_elements": 1},
    "tunnel": {"centre_depth": 8.0},
    "layers": [{"top": 0.0, "bottom": 16.0, "material": "soil_16_36m"}],
    "absorbing": {"thickness": 2.0},
}
Z_TRACK = -8.0 - 1.9


@functools.lru_cache(maxsize=2)
def _mesh(half: bool):
    g = copy.deepcopy(GEOM)
    g["domain"]["half_model"] = half
    mesh, _, _ = build_mesh(parse_geometry(g))
    return mesh


def _series(n_s=40, n_t=101, dt=1e-3, seed=0):
    """Random fastener forces on supports every 0.6 m from x = -6 m (track coordinates)."""
    rng = np.random.default_rng(seed)
    t = 0.5 + dt * np.arange(n_t)
    sx = -6.0 + 0.6 * np.arange(n_s)
    ff = 1e4 * (1.0 + rng.standard_normal((n_s, n_t)))
    return t, ff, sx


def _interp_rows(t, ff, tq):
    return np.stack([np.interp(tq, t, row) for row in ff])


@pytest.mark.parametrize("half", [True, False])
def test_total_vertical_force_is_minus_the_sum_of_the_kept_fastener_forces(half):
    mesh = _mesh(half)
    t, ff, sx = _series()
    x_offset, t_start = 7.3, 0.5234
    with jax.enable_x64(True):  # float64 force storage for an exact comparison
        tl = fastener_loads(mesh, t, ff, sx, x_offset=x_offset, t_start=t_start)
    xs = sx + x_offset
    kept = np.flatnonzero((xs >= mesh.x_nodes[0]) & (xs <= mesh.x_nodes[-1]))
    np.testing.assert_array_equal(tl.support_index, kept)
    assert tl.n_rails == (1 if half else 2)
    tq = np.array([0.0, 0.0123, 0.04, 0.0555, 0.0766])
    expect = -tl.n_rails * _interp_rows(t, ff[kept], t_start + tq).sum(axis=0)
    with jax.enable_x64(True):
        for ti, e in zip(tq, expect, strict=True):
            f = np.asarray(nodal_force_field(tl.load, ti, mesh.field_shape, jnp.float64))
            np.testing.assert_allclose(f[2].sum(), e, rtol=1e-9)
            assert np.abs(f[:2]).max() == 0.0
        np.testing.assert_allclose(tl.total_vertical_force(tq), expect, rtol=1e-9)


def test_points_on_the_track_level_at_the_rails_and_moment_exact():
    with jax.enable_x64(True):
        for half in (True, False):
            mesh = _mesh(half)
            t, ff, sx = _series()
            tl = fastener_loads(mesh, t, ff, sx, x_offset=7.3, t_start=0.55, x_margin=2.0)
            pts = tl.points
            np.testing.assert_allclose(pts[:, 2], Z_TRACK, atol=1e-12)
            assert tl.z_track == pytest.approx(Z_TRACK)
            ys = sorted(set(np.round(pts[:, 1], 12)))
            assert ys == ([STANDARD_HALF_GAUGE] if half
                          else [-STANDARD_HALF_GAUGE, STANDARD_HALF_GAUGE])
            # loaded range: model x less the margin
            assert pts[:, 0].min() >= 2.0 and pts[:, 0].max() <= 10.0
            np.testing.assert_allclose(np.sort(np.unique(pts[:, 0])),
                                       np.sort(sx[tl.support_index] + 7.3))
            assert any("dropped" in n for n in tl.notes)
            # consistent nodal loads: their moment about x = 0 is that of the point forces
            f = np.asarray(nodal_force_field(tl.load, 0.01, mesh.field_shape, jnp.float64))[2]
            fs = -_interp_rows(t, ff[tl.support_index], np.array([0.56]))[:, 0]
            m_expect = tl.n_rails * np.sum(fs * (sx[tl.support_index] + 7.3))
            np.testing.assert_allclose(np.sum(f * mesh.x_nodes[None, :]), m_expect, rtol=1e-9)


def test_resampling_is_exact_for_a_linear_in_time_series():
    mesh = _mesh(True)
    dt = 1e-3
    t = dt * np.arange(60)
    sx = np.array([3.0, 6.0, 9.0])
    a = np.array([1e3, -2e3, 5e2])
    b = np.array([4e5, 1e5, -3e5])
    ff = a[:, None] + b[:, None] * t[None, :]
    t_start = 0.0137
    # soil steps that do not fall on the track samples
    tq = 2.9e-5 * np.arange(1, 1500, 97)
    with jax.enable_x64(True):
        tl = fastener_loads(mesh, t, ff, sx, t_start=t_start)
        got = np.asarray(jax.vmap(tl.load.force_at)(jnp.asarray(tq)))  # (n_t, S)
    np.testing.assert_allclose(got, -(a[None, :] + b[None, :] * (t_start + tq[:, None])),
                               rtol=1e-10)


def test_float32_time_axis_and_a_short_soil_run():
    """A float32 track time axis passes; the loads run in the solver's scan (float32)."""
    from vtts_jax.soil.solver.simulate import SoilSolver

    mesh = _mesh(True)
    t, ff, sx = _series(n_t=201)
    t32 = np.asarray(jnp.arange(t.size, dtype=jnp.float32) * jnp.float32(1e-3) + 0.5)
    tl = fastener_loads(mesh, t32, ff, sx, x_offset=7.3, t_start=0.5, duration=0.1)
    # single rate: what is checked is the loads' time axis, not the scheme (no LTS check)
    solver = SoilSolver(mesh, mesh_materials(), loads=[tl.load],
                        receivers=np.array([[6.0, 0.0, 0.0]]), chunk_steps=20,
                        time_stepping="single")
    res = solver.run(40, progress=False)
    assert np.all(np.isfinite(res.acceleration)) and np.abs(res.displacement).max() > 0
    np.testing.assert_allclose(res.load, tl.total_vertical_force(res.t), rtol=1e-5)


def mesh_materials():
    g = copy.deepcopy(GEOM)
    g["domain"]["half_model"] = True
    return build_mesh(parse_geometry(g))[1]


def test_bad_input_errors():
    mesh = _mesh(True)
    t, ff, sx = _series()
    with pytest.raises(ConfigError, match=r"train_loads\.x_offset.*no support"):
        fastener_loads(mesh, t, ff, sx, x_offset=100.0, t_start=0.5)
    with pytest.raises(ConfigError, match=r"train_loads\.t_start.*allowed \[0\.5, 0\.6\)"):
        fastener_loads(mesh, t, ff, sx, t_start=0.7)
    with pytest.raises(ConfigError, match=r"train_loads\.rail_half_gauge.*allowed \(0, 1\.9"):
        fastener_loads(mesh, t, ff, sx, t_start=0.5, rail_half_gauge=2.5)
    with pytest.raises(ConfigError, match=r"train_loads\.rail_half_gauge.*> 0"):
        fastener_loads(mesh, t, ff, sx, t_start=0.5, rail_half_gauge=0.0)
    with pytest.raises(ConfigError, match=r"train_loads\.x_margin.*allowed \[0, 6\)"):
        fastener_loads(mesh, t, ff, sx, t_start=0.5, x_margin=-1.0)
    with pytest.raises(ConfigError, match=r"time\.duration.*allowed \(0, 0\.05\]"):
        fastener_loads(mesh, t, ff, sx, x_offset=7.3, t_start=0.55, duration=0.2)
    with pytest.raises(ConfigError, match=r"shape \(n_supports, n_t\)"):
        fastener_loads(mesh, t, ff[:, :-1], sx, t_start=0.5)
    t_bad = t.copy()
    t_bad[5] += 4e-4
    with pytest.raises(ConfigError, match="uniformly spaced"):
        fastener_loads(mesh, t_bad, ff, sx, t_start=0.5)
    ff_nan = ff.copy()
    ff_nan[0, 0] = np.nan
    with pytest.raises(ConfigError, match="finite"):
        fastener_loads(mesh, t, ff_nan, sx, t_start=0.5)
    with pytest.raises(ConfigError, match=r"train_loads\.track_set.*allowed \['track'"):
        fastener_loads(mesh, t, ff, sx, t_start=0.5, track_set="rails")
    # two tunnels' track faces in one set (a gap much wider than the node spacing)
    j = np.asarray(mesh.node_sets["track"])
    far = np.flatnonzero(mesh.section_nodes[:, 0] > 8.0)[:3]
    twin = dataclasses.replace(mesh, node_sets={**mesh.node_sets,
                                                "track": np.concatenate([j, far])})
    with pytest.raises(ConfigError, match=r"train_loads\.track_set.*not one connected"):
        fastener_loads(twin, t, ff, sx, t_start=0.5)


def test_config_table_and_forces_file(tmp_path):
    mesh = _mesh(True)
    t, ff, sx = _series()
    write_npz(tmp_path / "forces.npz", t=t, fastener_force=ff, support_x=sx,
              wheel_force=ff[:8])
    cfg = parse_train_loads({"forces": "forces.npz", "x_offset": 7.3, "t_start": 0.5})
    assert cfg["rail_half_gauge"] == STANDARD_HALF_GAUGE and cfg["x_margin"] == 0.0
    tl = train_loads_from_config(mesh, {"forces": "forces.npz", "x_offset": 7.3,
                                        "t_start": 0.5}, base_dir=tmp_path, duration=0.1)
    ref = fastener_loads(mesh, t, ff, sx, x_offset=7.3, t_start=0.5)
    np.testing.assert_allclose(tl.total_vertical_force([0.02]), ref.total_vertical_force([0.02]))
    with pytest.raises(ConfigError, match=r"train_loads.*allowed keys|gauge"):
        parse_train_loads({"gauge": 1.435})
    with pytest.raises(ConfigError, match=r"train_loads\.rail_half_gauge"):
        parse_train_loads({"rail_half_gauge": -1.0})
    with pytest.raises(ConfigError, match=r"train_loads\.forces.*missing"):
        train_loads_from_config(mesh, {"x_offset": 7.3})
    with pytest.raises(ConfigError, match=r"train_loads\.forces.*no such file"):
        read_forces(tmp_path / "nope.npz")
    write_npz(tmp_path / "wheels.npz", t=t, wheel_force=ff[:8], support_x=sx)
    with pytest.raises(ConfigError, match=r"lacks \['fastener_force'\]"):
        read_forces(tmp_path / "wheels.npz")


def test_real_track_output_total_force_equals_the_wheel_loads(tmp_path):
    """`vtts forces` output -> soil loads: with every support inside the model, the force on
    the base at t = 0 (static equilibrium) is the sum of the wheel loads, on each rail."""
    from vtts_jax.track.cli import run_forces

    cfg = tmp_path / "forces.toml"
    cfg.write_text("[train]\nn_cars = 1\n[simulation]\nduration = 0.02\nstats_start = 0.0\n"
                   "margin = 20.0\n")
    run_forces(cfg, tmp_path / "out", progress=False)
    z = np.load(tmp_path / "out" / "forces.npz")
    g = copy.deepcopy(GEOM)
    g["domain"]["length_x"] = 64.0  # the 60 m rail of this run fits with 2 m to spare
    mesh, _, _ = build_mesh(parse_geometry(g))
    tl = train_loads_from_config(mesh, {"forces": "out/forces.npz", "x_offset": 2.0},
                                 base_dir=tmp_path, duration=0.02)
    assert tl.support_index.size == z["support_x"].size and tl.n_rails == 2
    wheels = z["wheel_force"].sum(axis=0)
    got = tl.total_vertical_force(np.array([0.0, 0.02]))
    np.testing.assert_allclose(got[0], -2.0 * wheels[0], rtol=1e-5)
    # moving: the rail's inertia and damping take a little of it
    np.testing.assert_allclose(got[1], -2.0 * wheels[-1], rtol=1e-2)
    np.testing.assert_allclose(got, -2.0 * z["fastener_force"].sum(axis=0)[[0, -1]], rtol=1e-5)
