"""The absorbing boundary: layer profile, dashpot areas and impedances, energy removal; slow:
the reflection measured against a model three times as large."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vtts_jax.soil.boundary.absorbing import (
    AbsorbingSpec,
    absorbing_damping,
    absorbing_faces,
    absorbing_geometry,
)
from vtts_jax.soil.fem.materials import MaterialTable
from vtts_jax.soil.fem.operator import lumped_mass
from vtts_jax.soil.mesh.types import ExtrudedMesh, box_mesh

RHO, CP, CS = 1900.0, 500.0, 250.0


def _coefficients(mesh, spec, symmetry_x0=False):
    geom = absorbing_geometry(mesh, spec, symmetry_x0)
    nq = mesh.n_section_quads
    rho_q = jnp.full(nq, RHO, jnp.float64)
    mass = lumped_mass(mesh, rho_q)
    c = absorbing_damping(
        mesh, spec, geom, mass, rho_q, jnp.full(nq, CP, jnp.float64), jnp.full(nq, CS, jnp.float64)
    )
    return np.asarray(c), np.asarray(mass), geom


def half(mesh):
    return ExtrudedMesh(mesh.section_nodes, mesh.section_quads, mesh.section_material,
                        mesh.x_nodes, mesh.material_names, symmetric_y0=True,
                        node_sets=mesh.node_sets)


def test_dashpots_integrate_the_lysmer_tractions_over_the_faces():
    with jax.enable_x64(True):
        L, W, D = 6.0, 4.0, 3.0
        mesh = box_mesh(L, W, D, 0.5)
        spec = AbsorbingSpec(reflection=1.0, kind="damping")  # ln(1/R) = 0: dashpots only
        c, _, geom = _coefficients(mesh, spec)
        assert geom.faces == ("x_min", "x_max", "y_min", "y_max", "z_min")
        # each component: normal impedance on the faces normal to it, shear on the others
        ax, ay, az = W * D, L * D, L * W  # areas of the faces normal to x, y, z
        want = [
            RHO * CP * 2 * ax + RHO * CS * (2 * ay + az),
            RHO * CP * 2 * ay + RHO * CS * (2 * ax + az),
            RHO * CP * az + RHO * CS * (2 * ax + 2 * ay),
        ]
        np.testing.assert_allclose(c.reshape(3, -1).sum(axis=1), want, rtol=1e-12)
        # the free surface carries none: an interior surface node has no damping
        y, z = mesh.section_nodes.T
        j = int(np.flatnonzero((z == 0) & (y == 0))[0])
        assert np.all(c[:, j, 3] == 0)


def test_symmetry_planes_get_no_layer_and_no_dashpots():
    with jax.enable_x64(True):
        mesh = half(box_mesh(6.0, 4.0, 3.0, 0.5, y_min=0.0))
        spec = AbsorbingSpec(thickness=1.0, kind="damping")
        c, _, geom = _coefficients(mesh, spec, symmetry_x0=True)
        assert geom.faces == absorbing_faces(mesh, True) == ("x_max", "y_max", "z_min")
        y, z = mesh.section_nodes.T
        inner = (y < 3.0 - 1e-9) & (z > -2.0 + 1e-9)  # more than L = 1 m from y_max, bottom
        assert np.all(c[:, inner][:, :, :-3] == 0)  # and more than 1 m from x_max
        assert np.all(c[:, inner][:, :, -1] > 0)  # the x_max face


def test_graded_profile_and_d_max():
    with jax.enable_x64(True):
        mesh = box_mesh(20.0, 20.0, 10.0, 1.0)
        spec = AbsorbingSpec(thickness=5.0, power=2.0, reflection=1e-3, dashpots=False,
                             kind="damping")
        c, mass, geom = _coefficients(mesh, spec)
        d = c[2] / mass  # [1/s]
        d_max = 3.0 * CS * np.log(1e3) / 5.0
        assert spec.d_max_factor() * CS == pytest.approx(d_max)
        y, z = mesh.section_nodes.T
        col = np.flatnonzero(np.isclose(y, 0.0))  # a vertical line of nodes at y = 0
        zc = z[col]
        for ix in (10,):  # the middle x plane: only the bottom layer acts
            s = np.clip((-10.0 + 5.0 - zc) / 5.0, 0.0, 1.0)
            np.testing.assert_allclose(d[col, ix], d_max * s**2, rtol=1e-12, atol=1e-9)
        # at a corner the depths do not add: max(s_k), so d <= d_max everywhere
        assert d.max() == pytest.approx(d_max)
        assert np.all(c[0] == c[2])  # the layer is isotropic (mass proportional)


def test_absorbing_boundary_removes_the_energy_of_a_pulse():
    from vtts_jax.soil.solver.explicit import State
    from vtts_jax.soil.solver.simulate import SoilSolver

    mesh = box_mesh(10.0, 10.0, 6.0, 1.0)
    mat = MaterialTable.from_velocities(("soil",), [CP], [CS], [RHO], [0.0])
    xyz = mesh.nodes()
    u0 = np.zeros((mesh.n_nodes, 3))
    u0[:, 2] = 1e-4 * np.exp(-(((xyz - [5.0, 0.0, -3.0]) ** 2).sum(axis=1)) / 2.0)
    energies = {}
    for name, spec in (("free", AbsorbingSpec(enabled=False)),
                       ("damping", AbsorbingSpec(thickness=3.0, reflection=0.1, kind="damping"))):
        s = SoilSolver(mesh, mat, absorbing=spec, dt=6e-4)
        sys = s.arrays
        st = State(jnp.asarray(mesh.flat_to_field(u0), jnp.float32), jnp.zeros(mesh.field_shape),
                   s.zero_state().memory)

        @jax.jit
        def _energy(sys, st, s=s):
            ku = s.internal_force(st.u, sys.ke)
            return 0.5 * jnp.sum(sys.mass[None] * st.v**2) + 0.5 * jnp.sum(st.u * ku)

        def energy(st, sys=sys, f=_energy):
            return float(f(sys, st))

        e0 = energy(st)
        # sys as an argument, not a closure: closed-over arrays become constants that XLA
        # folds at compile time (slow)
        run = jax.jit(lambda sys, st, s=s: jax.lax.scan(
            lambda c, n: (s.step(sys, c, n)[0], None), st, jnp.arange(250))[0])
        energies[name] = energy(run(sys, st)) / e0  # after 0.15 s: ~4 crossings of the box by P
    assert energies["free"] > 0.9  # undamped, closed box: the energy stays
    assert energies["damping"] < 0.05, energies


def _quarter(L):
    b = box_mesh(L, L, L, 1.0, y_min=0.0)
    return half(b)


def _quarter_run(L, spec, t_end, rec, dt, f0=20.0):
    from vtts_jax.soil.solver.simulate import SoilSolver
    from vtts_jax.soil.sources.loads import PointLoad, Ricker

    mesh = _quarter(L)
    mat = MaterialTable.from_velocities(("soil",), [400.0], [200.0], [RHO], [0.0])
    # quarter model (symmetry planes x = 0 and y = 0 through the load): a quarter of the force
    s = SoilSolver(mesh, mat, loads=PointLoad(mesh, (0, 0, 0), "z", Ricker(-2.5e3, f0)),
                   receivers=rec, symmetry_x0=True, absorbing=spec, dt=dt, chunk_steps=100)
    res = s.run(s.n_steps_for(t_end), progress=False)
    return res.displacement, s.energy()


@pytest.mark.slow
def test_reflection_measured_against_a_model_three_times_as_large():
    """Half-space, Cs = 200 m/s, Cp = 400 m/s, 1 m elements, Ricker 20 Hz vertical surface force;
    quarter models 20^3 m (standard) and 60^3 m (reference) with the same absorbing layer;
    receivers 2 m inside the layer's inner edge. Results in docs/soil_solver.md."""
    rec = np.array([[13.0, 0, 0], [13.0, 13.0, 0], [3.0, 3.0, -13.0]])
    t_end, dt = 0.3, 6e-4  # before the reference model's own first reflection returns
    damping = AbsorbingSpec(kind="damping")
    ref, e_ref = _quarter_run(60.0, damping, t_end, rec, dt)
    err, left = {}, {}
    for name, L, spec in (("5 m damping", 20.0, damping),
                          ("5 m PML", 20.0, AbsorbingSpec(kind="pml")),
                          ("5 m bare PML", 20.0, AbsorbingSpec(kind="pml", pml_alpha_hz=0.0,
                                                               pml_stiffness_xi=0.0)),
                          ("10 m damping", 25.0, AbsorbingSpec(thickness=10.0, kind="damping")),
                          ("none", 20.0, AbsorbingSpec(enabled=False))):
        u, e_end = _quarter_run(L, spec, t_end, rec, dt)
        left[name] = e_end / e_ref  # the reference still holds all the energy put in
        err[name] = [float(np.abs(u[i] - ref[i]).max() / np.abs(ref[i]).max())
                     for i in range(len(rec))]
    # a lower-frequency source (9 Hz Ricker), same boxes
    ref9, _ = _quarter_run(60.0, damping, t_end, rec, dt, f0=9.0)
    for name, spec in (("9 Hz: 5 m PML", AbsorbingSpec(kind="pml")),
                       ("9 Hz: 5 m damping", damping)):
        u, _ = _quarter_run(20.0, spec, t_end, rec, dt, f0=9.0)
        err[name] = [float(np.abs(u[i] - ref9[i]).max() / np.abs(ref9[i]).max())
                     for i in range(len(rec))]
    print("max |u - u_ref| / max |u_ref| per receiver (axis, diagonal corner, deep):", err)
    print("energy left in the standard box at t_end / energy put in:", left)
    assert max(err["10 m damping"][0], err["10 m damping"][2]) <= 0.05
    assert err["5 m damping"][0] <= 0.08  # the graded damping layer: ~7 % (not 5 %)
    # the stabilised 5 m PML (not the default, docs/soil_pml.md): 5 % at all three, both sources
    assert max(err["5 m PML"]) <= 0.05  # measured 0.7 / 1.0 / 1.6 % (bare: 0.5 / 0.5 / 0.5)
    assert max(err["9 Hz: 5 m PML"]) <= 0.05  # measured 2.9 / 3.3 / 2.7 %
    assert all(a < 0.5 * b for a, b in zip(err["5 m damping"], err["none"], strict=True))
