"""The PML (vtts_jax/soil/boundary/pml.py): split blocks, zero correction where d = 0, plane-wave
reflection in a column against the continuous theory, long-run stability, gradient."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vtts_jax.soil.boundary.pml import PML, PMLSpec, pml_arrays, pml_geometry, split_block_parts
from vtts_jax.soil.fem import hex8
from vtts_jax.soil.fem.materials import MaterialTable
from vtts_jax.soil.fem.operator import lumped_mass, section_stiffness
from vtts_jax.soil.mesh.types import ExtrudedMesh, box_mesh
from vtts_jax.soil.solver.explicit import State, SystemArrays, make_step

RHO, CP, CS = 1900.0, 400.0, 200.0
LAM, MU = RHO * (CP**2 - 2 * CS**2), RHO * CS**2


def _distorted():
    nodes = np.array([[0.0, -1.0], [1.2, -1.1], [1.0, 0.0], [-0.1, 0.1]])
    return ExtrudedMesh(nodes, np.array([[0, 1, 2, 3]]), np.array([0]), np.array([0.0, 0.7]),
                        ("soil",))


def test_split_blocks_sum_to_the_full_stiffness_and_are_transposes():
    with jax.enable_x64(True):
        mesh = _distorted()
        sp = split_block_parts(hex8.quad_coordinates(mesh), mesh.dx)
        k = LAM * sp["lam"][0] + MU * sp["mu"][0]  # (3, 3, 24, 24)
        full = np.asarray(section_stiffness(mesh, jnp.array([LAM]), jnp.array([MU]), "full"))[0]
        np.testing.assert_allclose(k.sum(axis=(0, 1)), full, rtol=0, atol=1e-12 * abs(full).max())
        # K^{lj} = (K^{jl})^T (C_ijkl = C_klij), the diagonal blocks symmetric PSD
        for j in range(3):
            for ll in range(3):
                np.testing.assert_allclose(k[ll, j], k[j, ll].T, atol=1e-9 * abs(full).max())
            assert np.linalg.eigvalsh(k[j, j]).min() > -1e-9 * abs(full).max()


def test_groups_cover_the_layer_once_and_the_correction_vanishes_with_d():
    from vtts_jax.soil.boundary.absorbing import absorbing_faces

    mesh = box_mesh(10.0, 10.0, 8.0, 1.0)
    spec = PMLSpec(thickness=3.0, reflection=1e-3, power=2.0, alpha_hz=0.0, stiffness_xi=0.0,
                   stiffness_power=0.0)  # the classical PML
    geom = pml_geometry(mesh, spec, absorbing_faces(mesh))
    # every element within 3 m of x_min, x_max, y_min, y_max or the bottom, exactly once
    seen = np.zeros((mesh.n_section_quads, mesh.n_x_elements), int)
    for g in geom.groups:
        seen[np.ix_(g.quads, g.slabs)] += 1
    cen = mesh.section_nodes[mesh.section_quads].mean(axis=1)
    xc = 0.5 * (mesh.x_nodes[1:] + mesh.x_nodes[:-1])
    inside = (np.abs(cen[:, :1]) > 2.0) | (cen[:, 1:] < -5.0) | (np.abs(xc - 5.0) > 2.0)[None]
    np.testing.assert_array_equal(seen, inside.astype(int))
    assert {g.active for g in geom.groups} >= {("x",), ("y",), ("z",), ("x", "y", "z")}
    assert geom.order == 3
    with jax.enable_x64(True):
        pml = PML(mesh, spec, geom)
        nq = mesh.n_section_quads
        lam, mu = jnp.full(nq, LAM), jnp.full(nq, MU)
        rng = np.random.default_rng(0)
        mem = jax.tree_util.tree_map(
            lambda z: jnp.asarray(rng.normal(size=z.shape)), pml.zero_memory(jnp.float64)
        )
        mass = lumped_mass(mesh, jnp.full(nq, RHO))
        # jitted: op-by-op dispatch of the PML's terms compiles each small op on its own (5x)
        arrays = jax.jit(lambda cp: pml_arrays(mesh, spec, geom, lam, mu, jnp.full(nq, cp),
                                               jnp.full(nq, RHO), jnp.float64))
        force = jax.jit(lambda arr, mem: pml.force(arr, mem) + pml.nodal_force(arr, mem, mass))
        for cp, nonzero in ((0.0, False), (CP, True)):
            arr = arrays(cp)
            f = np.asarray(force(arr, mem))
            k1 = np.asarray(arr.k1)
            if nonzero:
                assert np.abs(f).max() > 1e3 and np.abs(k1).max() > 0
                # none outside the layer's elements' nodes
                ys, zs = mesh.section_nodes.T
                far = (np.abs(ys) < 2.0 - 1e-9) & (zs > -5.0 + 1e-9)
                assert np.all(f[:, far][:, :, 4:7] == 0)
            else:
                assert np.all(f == 0) and np.all(k1 == 0) and np.all(np.asarray(arr.e1) == 0)


def _column(comp: int, spec: PMLSpec | None, n_steps: int, h: float = 0.5, length: float = 60.0):
    """1D plane wave along x in a one-element column (other components fixed), PML at x_max
    with a fixed end; returns (t, u at x = 20 m). Initial right-going Gaussian pulse at 10 m."""
    mesh = box_mesh(length, h, h, h)
    nq = mesh.n_section_quads
    c = CP if comp == 0 else CS
    lam, mu = jnp.full(nq, LAM), jnp.full(nq, MU)
    ke = section_stiffness(mesh, lam, mu, "full")
    mass = lumped_mass(mesh, jnp.full(nq, RHO))
    mask = np.zeros(mesh.field_shape)
    mask[comp] = 1.0
    mask[:, :, -1] = 0.0  # rigid end behind the layer
    mask = jnp.asarray(mask)
    pml, arr = None, None
    if spec is not None:
        geom = pml_geometry(mesh, spec, ("x_max",))
        pml = PML(mesh, spec, geom)
        arr = pml_arrays(mesh, spec, geom, lam, mu, jnp.full(nq, CP), jnp.full(nq, RHO),
                         jnp.float64)
    from vtts_jax.soil.fem.operator import make_internal_force

    f = make_internal_force(mesh, jnp.float64)
    sys = SystemArrays(ke, None, jnp.zeros(()), mask / mass[None], jnp.zeros(mesh.field_shape),
                       mass, mask, arr)
    dt = 0.2 * h / CP
    x = mesh.x_nodes
    w = 2.0  # [m] pulse width (wavelength ~ 4 w >> h)
    u0 = np.zeros(mesh.field_shape)
    v0 = np.zeros(mesh.field_shape)
    u0[comp] = np.exp(-(((x - 10.0) / w) ** 2))[None, :]
    # v_{-1/2} of the right-going u = g(x - c t): -c g'(x + c dt / 2)
    xs = x - 10.0 + c * dt / 2
    v0[comp] = (2 * c * xs / w**2 * np.exp(-((xs / w) ** 2)))[None, :]
    u0, v0 = jnp.asarray(u0) * mask, jnp.asarray(v0) * mask
    st = State(u0, v0, None if pml is None else pml.zero_memory(jnp.float64))
    step = make_step(f, dt, None, None, boundary=pml)
    ir = int(np.argmin(np.abs(x - 20.0)))

    @jax.jit
    def run(sys, st):
        def body(s, n):
            s2, _ = step(sys, s, n)
            return s2, s.u[comp, 0, ir]

        return jax.lax.scan(body, st, jnp.arange(n_steps))

    st, rec = run(sys, st)
    return np.arange(n_steps) * dt, np.asarray(rec), st


@pytest.mark.parametrize("comp", [0, 1])
def test_plane_wave_reflection_at_normal_incidence_matches_theory(comp):
    """Column 60 m, h = 0.5 m, PML of L = 10 m (20 elements) at x_max with a rigid end; the
    reflection of a Gaussian pulse (width 2 m) is measured at x = 20 m. Continuous theory:
    R = exp(-2 d0 L / ((n + 1) c)), d0 = (n + 1) Cp ln(1/R_P) / (2 L), so R_S = R_P^(Cp/Cs)."""
    with jax.enable_x64(True):
        c = CP if comp == 0 else CS
        # the incident pulse has passed x = 20 m by t_split; the reflection (off x = 50..60 m
        # and back) arrives after (40 + 40 - 10) / c
        t_split = 25.0 / c
        t_end = 95.0 / c
        n_steps = int(t_end / (0.2 * 0.5 / CP))
        out = {}
        for name, spec in (("rigid", None),
                           ("weak", PMLSpec(10.0, 0.3, 2.0, 0.0, 0.0, 0.0)),
                           ("strong", PMLSpec(10.0, 1e-3, 2.0, 0.0, 0.0, 0.0))):
            t, u, _ = _column(comp, spec, n_steps)
            inc = np.abs(u[t < t_split]).max()
            out[name] = np.abs(u[t > t_split]).max() / inc
        print(comp, out)
        # the rigid end returns the pulse whole up to the grid dispersion of its 70 m path
        assert 0.85 < out["rigid"] <= 1.0
        r_th = 0.3 if comp == 0 else 0.3 ** (CP / CS)
        assert out["weak"] / out["rigid"] == pytest.approx(r_th, rel=0.1)
        assert out["strong"] / out["rigid"] < 5e-3


@pytest.mark.slow  # ~50 s on 2 cores; the solver's own gradient tests stay in the default suite
def test_gradient_through_the_pml_matches_central_differences():
    """jax.grad of a receiver misfit w.r.t. E and rho through SoilSolver.records with the PML
    (d0 from Cp, so the layer's coefficients depend on E, rho too): float64, 80 steps."""
    from vtts_jax.soil.boundary.absorbing import AbsorbingSpec
    from vtts_jax.soil.solver.simulate import SoilSolver
    from vtts_jax.soil.sources.loads import PointLoad, Ricker

    with jax.enable_x64(True):
        mesh = box_mesh(6.0, 6.0, 4.0, 1.0)
        def mat(e, rho):
            return MaterialTable(jnp.array([rho]), jnp.array([e]), jnp.array([0.3]),
                                 jnp.array([0.0]), ("soil",))
        m0 = (2e8, 1900.0)
        s = SoilSolver(mesh, mat(*m0), loads=PointLoad(mesh, (3.0, 0.0, 0.0), "z",
                                                        Ricker(-1e3, 60.0)),
                       receivers=np.array([[1.0, 2.0, 0.0], [5.0, -1.0, -2.0]]),
                       absorbing=AbsorbingSpec(kind="pml", thickness=2.0, pml_reflection=0.063),
                       dt=2e-4,
                       dtype=jnp.float64)
        data = s.records(mat(1.1 * m0[0], m0[1]), 80).displacement

        def misfit(p):
            u = s.records(mat(p[0] * m0[0], p[1] * m0[1]), 80).displacement
            return jnp.sum((u - data) ** 2)

        p0 = jnp.array([1.0, 1.0])
        g = np.asarray(jax.grad(misfit)(p0))
        for k in range(2):
            e = np.zeros(2)
            e[k] = 1e-5
            fd = (float(misfit(p0 + e)) - float(misfit(p0 - e))) / 2e-5
            assert g[k] == pytest.approx(fd, rel=1e-4), (k, g[k], fd)
