"""Loads: consistent nodal forces (force and moment exact), time functions, moving and series."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from test_soil_receivers import distorted_mesh

from vtts_jax.soil.mesh.types import box_mesh
from vtts_jax.soil.sources.loads import (
    LoadSet,
    MovingLoad,
    NodalSeries,
    PointLoad,
    Ricker,
    Sampled,
    SmoothedStep,
    nodal_force_field,
)


@pytest.mark.parametrize("component", [0, 1, 2])
def test_point_load_force_and_moment_are_exact(component):
    with jax.enable_x64(True):
        mesh = distorted_mesh(seed=3)
        p = np.array([1.3, 0.7, -2.2])
        ld = PointLoad(mesh, p, component, SmoothedStep(1000.0, 0.01))
        f = np.asarray(nodal_force_field(ld, 1.0, mesh.field_shape, jnp.float64))
        flat = mesh.field_to_flat(f)  # (n_nodes, 3)
        xyz = mesh.nodes()
        force = np.zeros(3)
        force[component] = 1000.0
        np.testing.assert_allclose(flat.sum(axis=0), force, atol=1e-9)
        np.testing.assert_allclose(
            np.cross(xyz, flat).sum(axis=0), np.cross(p, force), atol=1e-8
        )
        assert np.count_nonzero(np.abs(flat).sum(axis=1)) <= 8


def test_time_functions():
    with jax.enable_x64(True):
        r = Ricker(2.0, 10.0)
        assert float(r(0.15)) == pytest.approx(2.0)  # peak at t0 = 1.5 / f0
        assert abs(float(r(0.0))) < 2.0 * 1e-8  # 1e-8 relative at t = 0
        # zero mean (the Ricker is the second derivative of a Gaussian)
        t = np.linspace(0, 0.3, 30001)
        assert abs(np.trapezoid(np.asarray(r(jnp.asarray(t))), t)) < 1e-9
        s = SmoothedStep(5.0, 0.2, t0=0.1)
        assert float(s(0.05)) == 0.0 and float(s(0.2)) == pytest.approx(2.5)
        assert float(s(0.31)) == 5.0
        q = Sampled([0.0, 1.0, 2.0], [0.0, 10.0, 4.0])
        np.testing.assert_allclose(
            np.asarray(q(jnp.asarray([-0.5, 0.5, 1.5, 2.5]))), [0, 5, 7, 0], atol=1e-12
        )


def test_moving_load_equals_a_sequence_of_point_loads():
    with jax.enable_x64(True):
        mesh = box_mesh(10.0, 6.0, 4.0, 1.0)
        tf = Sampled([0.0, 1.0], [-1.0e4, -2.0e4])
        mv = MovingLoad(mesh, x0=-1.0, y=0.3, z=-0.5, speed=16.0, component="z", time_function=tf)
        for t in [0.0, 0.05, 0.1, 0.3, 0.55, 0.6875, 0.7]:
            x = -1.0 + 16.0 * t
            got = np.asarray(nodal_force_field(mv, t, mesh.field_shape, jnp.float64))
            if 0.0 <= x <= 10.0:
                pt = PointLoad(mesh, (x, 0.3, -0.5), "z", tf)
                want = np.asarray(nodal_force_field(pt, t, mesh.field_shape, jnp.float64))
            else:
                want = np.zeros(mesh.field_shape)  # off the model
            np.testing.assert_allclose(got, want, atol=1e-9, err_msg=f"t = {t}")
        assert float(mv.amplitude(0.0)) == 0.0  # x = -1 m: outside
        np.testing.assert_allclose(np.asarray(mv.position(0.5)), [7.0, 0.3, -0.5])


def test_nodal_series_equals_sum_of_point_loads():
    with jax.enable_x64(True):
        mesh = box_mesh(10.0, 6.0, 4.0, 1.0)
        pts = np.array([[1.2, 0.0, -1.0], [3.7, 0.0, -1.0], [6.1, 0.5, -1.0]])
        dt_s = 0.01
        forces = np.random.default_rng(0).normal(size=(3, 50)) * 1e3
        series = NodalSeries(mesh, pts, forces, dt_s, component="z")
        times = np.arange(50) * dt_s
        points = LoadSet(
            [PointLoad(mesh, p, "z", Sampled(times, forces[i])) for i, p in enumerate(pts)]
        )
        for t in [0.0, 0.123, 0.25, 0.49]:
            a = np.asarray(nodal_force_field(series, t, mesh.field_shape, jnp.float64))
            b = np.asarray(nodal_force_field(points, t, mesh.field_shape, jnp.float64))
            np.testing.assert_allclose(a, b, atol=1e-9)
        assert float(series.amplitude(0.6)) == 0.0  # after the record
        # jit-able as a function of time (evaluated inside the scan)
        f = jax.jit(lambda t: series.nodal(t)[1])
        assert f(0.1).shape == (24,)
