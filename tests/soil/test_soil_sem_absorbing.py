"""The absorbing boundary on order-N extruded spectral elements (boundary/sem_absorbing.py).

Checks: the dashpot tributary areas integrate each face exactly, order 1 is the hex8
``absorbing_damping`` on rectangular section quads, the graded layer node by node, the gradient
against a central difference, and the physics: a P-wave pulse leaving a 1D column through
bottom dashpots. Measured values are in the comments and in docs/soil_sem.md, "Absorbing
boundary on order-N elements".
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tests.soil.meshes import distorted_mesh
from vtts_jax.soil.boundary import absorbing as ab
from vtts_jax.soil.boundary import sem_absorbing as sa
from vtts_jax.soil.boundary.spec import AbsorbingSpec
from vtts_jax.soil.fem import sem_system as ss
from vtts_jax.soil.fem.materials import MaterialTable
from vtts_jax.soil.fem.sem_extruded import ExtrudedSem, lumped_mass
from vtts_jax.soil.mesh.types import ExtrudedMesh, structured_section
from vtts_jax.soil.solver.explicit import State, discrete_energy
from vtts_jax.soil.solver.solve import Problem

RHO = np.array([1800.0, 2000.0, 2200.0])  # [kg/m^3] per material
CP = np.array([300.0, 500.0, 800.0])  # [m/s]
CS = np.array([150.0, 250.0, 400.0])  # [m/s]


def _per_element(mesh):
    """(rho, cp, cs) (nq,) per section element of ``mesh``'s materials (float64 under
    ``jax.enable_x64``, else float32)."""
    q = mesh.section_material
    return tuple(jnp.asarray(a[q]) for a in (RHO, CP, CS))


def _distorted() -> ExtrudedMesh:
    """3 m x 3 m section (y in [-1.5, 1.5], z in [-3, 0]) of 4 x 3 quads with moved interior
    nodes and two materials, 3 slabs of 0.8 m: curved-free but non-rectangular quads."""
    return distorted_mesh(ny=4, nz=3, nx=3, seed=2, amp=0.2)


# ---------------------------------------------------------------------------------------------
# geometry: face areas


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5])
def test_dashpot_areas_sum_to_face_areas(n):
    mesh = _distorted()
    sem = ExtrudedSem.from_extruded(mesh, n)
    faces = ab.absorbing_faces(mesh)
    g = sa.sem_absorbing_geometry(sem, AbsorbingSpec(thickness=1.0), faces)
    width, depth = 3.0, 3.0
    length = float(mesh.x_nodes[-1] - mesh.x_nodes[0])
    want = {"x_min": width * depth, "x_max": width * depth, "y_min": depth * length,
            "y_max": depth * length, "z_min": width * length}
    np.testing.assert_allclose(g.mx.sum(), length, rtol=1e-14)
    for i, face in enumerate(g.faces):
        rows = g.dp_face == i
        got = g.dp_area[rows].sum() * (1.0 if face.startswith("x") else g.mx.sum())
        # measured relative error <= 4.4e-16 (N = 1..5): det J2 of a straight-sided quad and an
        # edge's |d(y, z)/dt| are within the GLL rule's degree 2N - 1
        assert abs(got / want[face] - 1.0) < 1e-13, (n, face, got, want[face])
        # x-face rows sit at one x node, side rows at all of them
        assert np.all((g.dp_ix[rows] >= 0) == face.startswith("x"))
    assert np.all(g.dp_area > 0.0)


# ---------------------------------------------------------------------------------------------
# order 1 = hex8


def _rect_mesh(model: str) -> tuple[ExtrudedMesh, bool]:
    """A non-uniform rectangular grid with three materials: full, half (y >= 0, symmetric
    y = 0) or quarter (half, and x = 0 a symmetry plane) model; (mesh, symmetry_x0)."""
    y = np.array([0.0, 1.5, 4.0, 8.0])
    if model == "full":
        y = np.concatenate([-y[:0:-1], y])
    nodes, quads, _ = structured_section(y, np.array([-10.0, -7.0, -4.5, -2.0, 0.0]))
    mat = np.arange(len(quads)) % 3
    mesh = ExtrudedMesh(nodes, quads, mat, np.linspace(0.0, 14.0, 8), ("a", "b", "c"),
                        symmetric_y0=model != "full")
    return mesh, model == "quarter"


@pytest.mark.parametrize("model", ["full", "half", "quarter"])
@pytest.mark.parametrize("kind", ["damping", "pml"])
def test_order_one_equals_hex8(kind, model):
    mesh, sym_x0 = _rect_mesh(model)
    spec = AbsorbingSpec(kind=kind, thickness=3.0)
    sem = ExtrudedSem.from_extruded(mesh, 1)
    assert sem.n_section_nodes == mesh.n_section_nodes  # corners keep their numbers
    with jax.enable_x64(True):
        rho, cp, cs = _per_element(mesh)
        mass = lumped_mass(sem, rho)  # the same mass to both: the layer is d * mass
        g8 = ab.absorbing_geometry(mesh, spec, sym_x0)
        want = np.asarray(ab.absorbing_damping(mesh, spec, g8, mass, rho, cp, cs))
        faces = ab.absorbing_faces(mesh, sym_x0)
        g = sa.sem_absorbing_geometry(sem, spec, faces)
        got = np.asarray(sa.sem_absorbing_damping(sem, spec, g, mass, rho, cp, cs))
    np.testing.assert_array_equal(g.profile, g8.profile)
    # measured max difference 3.5e-16 (damping) and 2.8e-16 (pml) of the largest entry
    np.testing.assert_allclose(got, want, rtol=0.0, atol=1e-14 * np.abs(want).max())
    assert np.count_nonzero(want) > 0


# ---------------------------------------------------------------------------------------------
# the graded layer


def test_graded_layer_node_by_node():
    n = 3
    mesh = _distorted()
    sem = ExtrudedSem.from_extruded(mesh, n)
    spec = AbsorbingSpec(thickness=1.0, power=2.0, dashpots=False)
    faces = ab.absorbing_faces(mesh)
    with jax.enable_x64(True):
        rho, cp, cs = _per_element(mesh)
        mass = np.asarray(lumped_mass(sem, rho))
        g = sa.sem_absorbing_geometry(sem, spec, faces)
        assert g.dp_node.size == 0  # dashpots off
        c = np.asarray(sa.sem_absorbing_damping(sem, spec, g, mass, rho, cp, cs))
    np.testing.assert_array_equal(c[0], c[1])
    np.testing.assert_array_equal(c[0], c[2])
    y, z = sem.section_nodes[:, 0], sem.section_nodes[:, 1]
    x = sem.x_nodes
    depth_sec = np.minimum.reduce([y + 1.5, 1.5 - y, z + 3.0])  # to y_min, y_max, z_min [m]
    depth_x = np.minimum(x - x[0], x[-1] - x)
    depth = np.minimum(depth_sec[:, None], depth_x[None, :])
    inside = depth < spec.thickness
    assert np.all(c[0][~inside] == 0.0) and np.any(~inside)
    assert np.all(c[0][inside & (depth > 0)] > 0.0)
    rng = np.random.default_rng(0)
    picks = [(int(j), int(ix)) for j, ix in zip(*np.nonzero(inside), strict=True)]
    picks = [picks[k] for k in rng.choice(len(picks), 8, replace=False)]
    cs_np = np.asarray(cs)
    for j, ix in picks:
        elems = np.flatnonzero((sem.section_elements == j).any(axis=(1, 2)))
        d_max = spec.d_max_factor() * cs_np[elems].mean()
        profile = (1.0 - depth[j, ix] / spec.thickness) ** spec.power
        np.testing.assert_allclose(c[0, j, ix], profile * d_max * mass[j, ix], rtol=1e-12)


def test_pml_kind_and_disabled():
    mesh = _distorted()
    sem = ExtrudedSem.from_extruded(mesh, 2)
    faces = ab.absorbing_faces(mesh)
    rho, cp, cs = _per_element(mesh)
    mass = lumped_mass(sem, rho)
    g = sa.sem_absorbing_geometry(sem, AbsorbingSpec(), faces)
    pml = sa.sem_absorbing_damping(sem, AbsorbingSpec(kind="pml"), g, mass, rho, cp, cs)
    np.testing.assert_allclose(np.asarray(pml),
                               np.asarray(sa.sem_dashpot_damping(sem, g, rho, cp, cs)))
    off = sa.sem_absorbing_damping(sem, AbsorbingSpec(enabled=False), g, mass, rho, cp, cs)
    assert not np.any(np.asarray(off))
    with pytest.raises(ValueError):
        sa.sem_absorbing_geometry(sem, AbsorbingSpec(), ("y0",))


# ---------------------------------------------------------------------------------------------
# gradient


def test_gradient_wrt_rho_matches_central_difference():
    mesh = _distorted()
    sem = ExtrudedSem.from_extruded(mesh, 2)
    spec = AbsorbingSpec(thickness=1.0)
    g = sa.sem_absorbing_geometry(sem, spec, ab.absorbing_faces(mesh))
    with jax.enable_x64(True):
        rho, cp, cs = _per_element(mesh)

        def total(rho_q):
            # the mass depends on rho too: the layer term is quadratic in it
            mass = lumped_mass(sem, rho_q)
            return jnp.sum(sa.sem_absorbing_damping(sem, spec, g, mass, rho_q, cp, cs))

        grad = jax.grad(total)(rho)
        d = jnp.asarray(np.random.default_rng(1).uniform(-1.0, 1.0, rho.shape)) * rho
        eps = 1e-4
        fd = (total(rho + eps * d) - total(rho - eps * d)) / (2.0 * eps)
        ad = jnp.vdot(grad, d)
    assert np.all(np.isfinite(np.asarray(grad)))
    # measured relative difference 4.8e-11 (the sum is linear in rho, through the mass and the
    # impedances: the central difference is exact but for round-off / eps)
    assert abs(float(ad - fd)) < 1e-9 * abs(float(fd)), (float(ad), float(fd))


# ---------------------------------------------------------------------------------------------
# physics: a P pulse through bottom dashpots


def _column_energy_fraction(bottom: str) -> float:
    """E_end / E_0 of a down-going Gaussian P pulse in a 1D column.

    A 2 m x 2 m x 32 m column of N = 4 elements (one 2 m element across x and y, 16 along z;
    4875 dofs) with rollers on its four sides, so u_z(z, t) is a plane P wave; free top.
    ``bottom``: "fixed" (all components held) or "dashpot" (free, with Lysmer dashpots on
    z_min only). The start is the exact down-going wave ``u_z = g(z + Cp t)``, a Gaussian of
    sigma = one element centred 20 m above the bottom (its tail at the surface, 6 sigma up, is
    e^-18), and the run ends when the centre has gone 5 sigma past the bottom, so the incident
    pulse has left to e^-12.5 of its amplitude and what remains is the reflection.
    """
    h, depth, n = 2.0, 32.0, 4
    cp, cs, rho = CP[0], CS[0], RHO[0]
    nodes, quads, mat = structured_section(np.array([0.0, h]),
                                           np.linspace(-depth, 0.0, int(depth / h) + 1))
    mesh = ExtrudedMesh(nodes, quads, mat, np.array([0.0, h]), ("soil",))
    sem = ExtrudedSem.from_extruded(mesh, n)
    mats = MaterialTable.from_velocities(("soil",), [cp], [cs], [rho], [0.0])
    fixed = ("z0",) if bottom == "fixed" else ()
    force, system = ss.sem_problem_parts(sem, mats, jnp.float64,
                                         rollers=("x0", "x1", "y0", "y1"), fixed=fixed)
    if bottom == "dashpot":
        g = sa.sem_absorbing_geometry(sem, AbsorbingSpec(), ("z_min",))
        nq = sem.n_section_elements
        c = sa.sem_dashpot_damping(sem, g, *(jnp.full(nq, v) for v in (rho, cp, cs)))
        system = type(system)(ke=system.ke, beta_q=None, beta=system.beta,
                              inv_mass=system.inv_mass, damping=system.damping + c,
                              mass=system.mass, mask=system.mask, boundary=None)
    # the centred diagonal damping does not change the stable step (explicit.py)
    _, dt0 = ss.sem_stable_step(sem, system, n_iter=200)
    dt = 0.9 * dt0
    sigma, z_c = h, -depth + 20.0
    z = np.broadcast_to(sem.section_nodes[:, 1:], (sem.n_section_nodes, sem.n_x_nodes))

    def pulse(zz):
        return 1e-3 * np.exp(-0.5 * ((zz - z_c) / sigma) ** 2)

    u0 = np.zeros(sem.field_shape)
    v0 = np.zeros(sem.field_shape)
    u0[2] = pulse(z)
    zs = z - cp * 0.5 * dt  # the staggered velocity is at t = -dt/2
    v0[2] = cp * (-(zs - z_c) / sigma**2) * pulse(zs)
    state = State(jnp.asarray(u0) * system.mask, jnp.asarray(v0) * system.mask)
    problem = Problem.build(force, dt, sem.field_shape, jnp.float64)
    n_steps = int(np.ceil((z_c + depth + 5.0 * sigma) / cp / dt))

    @jax.jit
    def run(st):
        def body(s, k):
            return problem.step(system, None, None, s, k)[0], None

        return jax.lax.scan(body, st, jnp.arange(n_steps))[0]

    def energy(st):
        # the leapfrog's conserved 1/2 v_{n-1/2} M v_{n+1/2} + 1/2 u K u: exactly constant
        # without damping, so the fixed bottom's fraction is 1 to round-off
        nxt = problem.step(system, None, None, st, jnp.asarray(0))[0]
        ku = force(st.u, system.ke)
        return float(discrete_energy(system.mass, st.u, st.v, nxt.v, ku))

    return energy(run(state)) / energy(state)


def test_p_pulse_absorbed_by_bottom_dashpots():
    """Measured (conserved leapfrog energy, float64): the fixed bottom keeps all of it
    (1 - 2e-16); the dashpots leave 1.7e-6 of it, an amplitude reflection of 0.13 %, for a
    pulse of sigma = one element (its spectrum is down to e^-2 at a wavelength of pi sigma,
    3 elements of N = 4). A pulse of half that sigma (not run here) left 4.7e-4 (2.2 %): the
    lumped dashpot is exact for the continuum's plane wave, and what reflects is the
    discretisation's share, growing as the wavelength nears the element size."""
    with jax.enable_x64(True):
        fixed = _column_energy_fraction("fixed")
        absorbed = _column_energy_fraction("dashpot")
    assert abs(fixed - 1.0) < 1e-10, fixed
    assert absorbed < 1e-4, absorbed
