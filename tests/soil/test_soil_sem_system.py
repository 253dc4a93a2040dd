"""The order-N extruded spectral element through the unchanged solver core (sem_system.py).

Every check is against a closed form: exact sampling of polynomials, the eigenfrequency of a
closed box with sliding (roller) walls, the leapfrog's conserved energy, and a central
difference of the gradient. Measured values are in the comments and in docs/soil_sem.md,
"Through the solver core".
"""

from __future__ import annotations

from functools import cache

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vtts_jax.soil.fem import operator as hex8
from vtts_jax.soil.fem import sem_system as ss
from vtts_jax.soil.fem.materials import MaterialTable
from vtts_jax.soil.fem.sem_extruded import ExtrudedSem
from vtts_jax.soil.mesh.types import ExtrudedMesh, box_mesh
from vtts_jax.soil.solver.explicit import State, discrete_energy
from vtts_jax.soil.solver.solve import Problem, solve
from vtts_jax.verification.box_modes import roller_box_mode

L = 1.0  # box edge [m]: x in [0, L], y in [-L/2, L/2], z in [-L, 0]
H = 0.5  # bilinear element size [m]
CP, CS, RHO = 300.0, 150.0, 1800.0
ALL_ROLLERS = ("x0", "x1", "y0", "y1", "z0", "z1")


def _materials(xi=0.0):
    return MaterialTable.from_velocities(("soil",), [CP], [CS], [RHO], [xi])


def _distorted_box() -> ExtrudedMesh:
    """The box with interior section nodes moved by a smooth field (quads stay convex)."""
    m = box_mesh(L, L, L, L / 4)
    yz = m.section_nodes.copy()
    s0, s1 = yz[:, 0] / L + 0.5, yz[:, 1] / L + 1.0
    bump = np.sin(np.pi * s0) * np.sin(np.pi * s1)  # 0 on the boundary
    yz[:, 0] += 0.05 * bump * np.cos(2.0 * s1 + 0.4)
    yz[:, 1] += 0.05 * bump * np.sin(3.0 * s0 + 0.2)
    return ExtrudedMesh(section_nodes=yz, section_quads=m.section_quads,
                        section_material=m.section_material, x_nodes=m.x_nodes,
                        material_names=m.material_names)


def _coords(sem):
    """(x, y, z) of the nodes, each broadcast to (n2N, nxn) [m]."""
    x = np.broadcast_to(sem.x_nodes[None, :], (sem.n_section_nodes, sem.n_x_nodes))
    y = np.broadcast_to(sem.section_nodes[:, :1], x.shape)
    z = np.broadcast_to(sem.section_nodes[:, 1:], x.shape)
    return x, y, z


# ---------------------------------------------------------------------------------------------
# receivers


@pytest.mark.parametrize("n", [2, 4])
def test_node_points_sample_polynomials_exactly(n):
    # degree n in x times total degree n in (y, z): on a straight-sided (bilinear) quad the
    # latter is degree <= n in each reference coordinate, so the GLL interpolant is exact
    sem = ExtrudedSem.from_extruded(_distorted_box(), n)
    rng = np.random.default_rng(1)
    c = rng.normal(size=(3, n + 1, n + 1))

    def poly(x, y, z, i):
        out = 0.0 * x
        for a in range(n + 1):
            for b in range(n + 1 - a):
                out = out + c[i, a, b] * y**a * z**b * (0.3 + x) ** (n - (a + b) % 2)
        return out

    x, y, z = _coords(sem)
    field = np.stack([poly(x, y, z, i) for i in range(3)])
    pts = np.column_stack([rng.uniform(0, L, 20), rng.uniform(-0.45, 0.45, 20),
                           rng.uniform(-0.95, -0.05, 20)])
    pts = np.vstack([pts, [[0.0, -0.5, -1.0], [L, 0.5, 0.0], [0.5, 0.0, -0.5]]])  # corners
    with jax.enable_x64(True):  # the weights are float64 only with x64 on (as hex8's)
        pw = ss.node_points(sem, pts)
        assert pw.nodes.shape == (len(pts), (n + 1) ** 3)
        np.testing.assert_allclose(np.asarray(pw.weights).sum(axis=1), 1.0, atol=1e-13)
        got = np.asarray(pw.sample(jnp.asarray(field)))
    want = np.stack([poly(pts[:, 0], pts[:, 1], pts[:, 2], i) for i in range(3)], axis=1)
    # measured max error 2.5e-16 (n = 2) and 7.0e-16 (n = 4) relative to the largest value
    np.testing.assert_allclose(got, want, atol=1e-12 * np.abs(want).max())
    with pytest.raises(ValueError):
        ss.node_points(sem, [[0.5, 0.7, -0.5]])


# ---------------------------------------------------------------------------------------------
# the closed box with rollers: eigenmodes


def _mode(kind, x, y, z):
    """An exact eigenmode of the box with sliding walls, (3, ...), and its omega [rad/s]
    (:func:`~vtts_jax.verification.box_modes.roller_box_mode`)."""
    u, k, c = roller_box_mode(kind, x, y, z, L, CP, CS)
    return u, c * k


@cache
def _box_model(n, dtype_name="float64"):
    dtype = jnp.dtype(dtype_name)
    sem = ExtrudedSem.from_extruded(box_mesh(L, L, L, H), n)
    force, system = ss.sem_problem_parts(sem, _materials(), dtype, rollers=ALL_ROLLERS)
    dt_d, dt0 = ss.sem_stable_step(sem, system)
    return sem, force, system, dt_d, dt0


def _rayleigh_omega(force_ke, mass, u):
    """sqrt(u K u / u M u) [rad/s]."""
    ku = force_ke(u)
    return float(np.sqrt(np.sum(u * ku) / np.sum(mass[None] * u * u)))


def _prony_theta(sig):
    """theta = omega_d dt of a signal u_n = A cos(n theta + phi): the least-squares solution of
    ``u_{n+1} + u_{n-1} = 2 cos(theta) u_n`` over all n (exact for one mode)."""
    sig = np.asarray(sig)
    c = np.sum((sig[2:] + sig[:-2]) * sig[1:-1]) / (2.0 * np.sum(sig[1:-1] ** 2))
    return float(np.arccos(c))


@pytest.mark.parametrize("kind", ["P", "S"])
def test_box_eigenmode_frequency_through_solve(kind):
    n = 4
    with jax.enable_x64(True):
        sem, force, system, dt_d, dt0 = _box_model(n)
        assert dt_d == dt0  # undamped
        dt = 0.9 * dt0
        x, y, z = _coords(sem)
        u0, omega = _mode(kind, x, y, z)
        u0 = jnp.asarray(u0) * system.mask
        problem = Problem.build(force, dt, sem.field_shape, jnp.float64)
        pts = np.array([[0.31, 0.13, -0.27], [0.77, -0.21, -0.61]])
        pw_pts = ss.node_points(sem, pts)
        at_pts = np.asarray(pw_pts.sample(u0))
        pw = _with_modal_receivers(pw_pts, np.asarray(system.mass), np.asarray(u0))
        n_steps = 400  # ~ 15 periods of the P mode, 10 of the S mode
        res = solve(problem, system, None, pw, n_steps,
                    state=State(u0, jnp.zeros_like(u0)), checkpoint=False)
        u_r = np.asarray(res.displacement)  # (P + 3, n_t, 3)
        omega_rq = _rayleigh_omega(lambda u: force(u, system.ke), np.asarray(system.mass),
                                   u0)
    # modal record: (u_n, M u0), the sum of the 3 modal receivers' own components
    modal = sum(u_r[len(pts) + c, :, c] for c in range(3))
    # u_n = A cos(n theta + phi) for a discrete eigenmode (the free phase: v_{-1/2} = 0 is the
    # turning point of the staggered scheme only to O(dt^2))
    theta = _fit_theta(modal)
    omega_d = theta / dt
    omega_h = (2.0 / dt) * np.sin(0.5 * theta)  # invert omega_d = (2/dt) asin(omega_h dt/2)
    err = abs(omega_h / omega - 1.0)
    # measured |omega_h / omega - 1| = 8.9e-7 (P) and 2.0e-6 (S) at N = 4 with 2 elements
    # per half wavelength (hex8 at equal dofs: 3.8e-2, the test below); it agrees with the
    # Rayleigh quotient of the interpolated mode to 6.7e-8 (P) and 1.4e-7 (S) (an
    # eigenvalue's error is the square of its eigenvector's: the quotient is sharp)
    assert err < 5e-6, (kind, err)
    assert abs(omega_h / omega_rq - 1.0) < 5e-7
    # the leapfrog's dispersion against the exact omega: omega_d = (2/dt) asin(omega dt/2) to
    # the spatial error, while the time error itself (omega^2 dt^2 / 24) is 3.3e-3 here
    want_d = (2.0 / dt) * np.arcsin(0.5 * omega * dt)
    assert abs(omega_d / want_d - 1.0) < 5e-6
    assert abs(omega_d / omega - 1.0) > 100 * err
    # the point receivers follow cos(omega_d t) to the eigenvector error: the interpolated mode
    # carries O(h^N) ~ 1e-3 of other discrete modes, which shift a 15-period fit at one point
    # (measured theta error 4.8e-5 and 3.3e-5 (P), 1.8e-7 and 1.5e-7 (S)); the sample at
    # t = 0 is the field's value there
    for p in range(len(pts)):
        comp = int(np.argmax(np.abs(u_r[p, 0])))
        th_p = _fit_theta(u_r[p, :, comp])
        assert abs(th_p / theta - 1.0) < 2e-4
    np.testing.assert_allclose(u_r[: len(pts), 0], at_pts, rtol=1e-12)


def _with_modal_receivers(pw, mass, u0):
    """``pw`` padded (node 0, weight 0) to all n_nodes columns, plus 3 "receivers" whose
    weights are ``M u0[c]`` over every node: receiver c's component c is (u_c, M u0_c), so the
    three sum to the modal coordinate (u, M u0), recorded by the unchanged core."""
    n_nodes = mass.size
    k = pw.nodes.shape[1]
    nodes = np.zeros((pw.nodes.shape[0] + 3, n_nodes), np.int32)
    w = np.zeros(nodes.shape)
    nodes[: len(pw.coords), :k] = np.asarray(pw.nodes)
    w[: len(pw.coords), :k] = np.asarray(pw.weights)
    nodes[len(pw.coords):] = np.arange(n_nodes)[None]
    mu0 = mass[None] * u0
    w[len(pw.coords):] = mu0.reshape(3, -1) / np.sum(mu0 * u0)
    coords = np.vstack([pw.coords, np.full((3, 3), np.nan)])
    return type(pw)(jnp.asarray(nodes), jnp.asarray(w), coords)


def _fit_theta(sig):
    """theta = omega_d dt of a record u_n ~ A cos(n theta) + B sin(n theta): least squares in
    (A, B) for each theta, minimised over theta (bounded, about the Prony estimate)."""
    from scipy.optimize import minimize_scalar

    sig = np.asarray(sig)
    n = np.arange(len(sig))
    th0 = _prony_theta(sig)

    def residual(th):
        a = np.column_stack([np.cos(n * th), np.sin(n * th)])
        c, *_ = np.linalg.lstsq(a, sig, rcond=None)
        return float(np.sum((a @ c - sig) ** 2))

    r = minimize_scalar(residual, bounds=(0.99 * th0, 1.01 * th0), method="bounded",
                        options={"xatol": 1e-15})
    return float(r.x)


def test_box_eigenmode_sem_beats_hex8_at_equal_dofs():
    # hex8 on the same box with the same number of nodes per direction (h / N), same mode:
    # its discrete omega from the Rayleigh quotient of the nodal interpolant (the interpolant
    # of a separable sine mode on a uniform grid is a discrete eigenvector, so this is its
    # omega_h); the core's SoilSolver is not used (no roller constraint in its set-up)
    n = 4
    with jax.enable_x64(True):
        sem, force, system, _, _ = _box_model(n)
        u_sem, omega = _mode("P", *_coords(sem))
        e_sem = abs(_rayleigh_omega(lambda u: force(u, system.ke), np.asarray(system.mass),
                                    jnp.asarray(u_sem)) / omega - 1.0)
        mesh = box_mesh(L, L, L, H / n)
        assert mesh.n_section_nodes == sem.n_section_nodes and mesh.n_x_nodes == sem.n_x_nodes
        lam, mu = _materials().lame()
        q = jnp.asarray(mesh.section_material)
        ke = hex8.section_stiffness(mesh, jnp.asarray(lam)[q], jnp.asarray(mu)[q])
        mass = hex8.lumped_mass(mesh, jnp.asarray(_materials().density)[q])
        f8 = hex8.make_internal_force(mesh, jnp.float64, layout="naive")
        x = np.broadcast_to(mesh.x_nodes[None, :], (mesh.n_section_nodes, mesh.n_x_nodes))
        y = np.broadcast_to(mesh.section_nodes[:, :1], x.shape)
        z = np.broadcast_to(mesh.section_nodes[:, 1:], x.shape)
        u8, _ = _mode("P", x, y, z)
        e_hex = abs(_rayleigh_omega(lambda u: f8(u, ke), np.asarray(mass), jnp.asarray(u8))
                    / omega - 1.0)
    # measured: SEM N = 4 9.6e-7, hex8 (incompatible modes, lumped) 3.8e-2, both at 2187 dofs
    assert e_sem < 1e-5 and e_sem < 1e-3 * e_hex, (e_sem, e_hex)


def test_energy_conserved_undamped():
    n = 3
    with jax.enable_x64(True):
        sem = ExtrudedSem.from_extruded(box_mesh(L, L, L, H), n)
        force, system = ss.sem_problem_parts(sem, _materials(), jnp.float64,
                                             rollers=("z0",))
        _, dt0 = ss.sem_stable_step(sem, system)
        problem = Problem.build(force, 0.95 * dt0, sem.field_shape, jnp.float64)
        rng = np.random.default_rng(3)
        u0 = 1e-3 * jnp.asarray(rng.normal(size=sem.field_shape)) * system.mask
        state = State(u0, jnp.zeros_like(u0))

        @jax.jit
        def run(st):
            def body(s, k):
                s2, _ = problem.step(system, None, None, s, k)
                ku = force(s.u, system.ke)
                return s2, discrete_energy(system.mass, s.u, s.v, s2.v, ku)

            return jax.lax.scan(body, st, jnp.arange(500))[1]

        e = np.asarray(run(state))
    drift = np.max(np.abs(e / e[0] - 1.0))
    # measured 1.6e-15 over 500 steps of a random (grid-scale) start at 0.95 dt_stable
    assert drift < 1e-13, drift


def test_damped_parts_and_step():
    sem = ExtrudedSem.from_extruded(box_mesh(L, L, L, H), 2)
    with jax.enable_x64(True):
        mat = _materials(xi=0.05)
        _, sys0 = ss.sem_problem_parts(sem, mat, jnp.float64)
        _, sys1 = ss.sem_problem_parts(sem, mat, jnp.float64, rayleigh_hz=(5.0, 50.0))
        dt_d, dt0 = ss.sem_stable_step(sem, sys1, n_iter=200)
    omega = 2.0 / dt0
    beta = float(sys1.beta)
    w1, w2 = 2 * np.pi * 5.0, 2 * np.pi * 50.0
    assert beta == pytest.approx(2 * 0.05 / (w1 + w2))
    alpha = 2 * 0.05 * w1 * w2 / (w1 + w2)
    np.testing.assert_allclose(np.asarray(sys1.damping), alpha * np.asarray(sys0.mass)[None]
                               * np.ones((3, 1, 1)), rtol=1e-12)
    # the root of omega^2 dt^2 + 2 beta omega^2 dt = 4
    assert omega**2 * dt_d**2 + 2 * beta * omega**2 * dt_d == pytest.approx(4.0, rel=1e-10)
    assert dt_d < dt0


def _two_material_sem(n: int) -> ExtrudedSem:
    mesh = box_mesh(L, L, L, H)
    mesh = ExtrudedMesh(section_nodes=mesh.section_nodes, section_quads=mesh.section_quads,
                        section_material=np.arange(mesh.n_section_quads) % 2,
                        x_nodes=mesh.x_nodes, material_names=("a", "b"))
    return ExtrudedSem.from_extruded(mesh, n)


TWO = dict(names=("a", "b"), cp=[CP, 2 * CP], cs=[CS, 2 * CS], rho=[RHO, 0.8 * RHO],
           xi=[0.05, 0.02])


def _two():
    return MaterialTable.from_velocities(TWO["names"], TWO["cp"], TWO["cs"], TWO["rho"],
                                         TWO["xi"])


def test_per_element_beta_is_the_sum_of_the_element_parts():
    # the core's per-element form f(u, ke, v, beta_q) = K u + sum_e beta_e K_e v, against the
    # operator of each material alone (lam, mu zero elsewhere) times its beta
    sem = _two_material_sem(3)
    with jax.enable_x64(True):
        force, sys1 = ss.sem_problem_parts(sem, _two(), jnp.float64, rayleigh_hz=(5.0, 50.0))
        assert sys1.beta_q is not None and float(sys1.beta) == 0.0
        rng = np.random.default_rng(3)
        u, v = (jnp.asarray(rng.normal(size=sem.field_shape)) for _ in range(2))
        lam_q, mu_q = sys1.ke
        got = force(u, sys1.ke, v, sys1.beta_q)
        want = force(u, sys1.ke)
        mat = np.asarray(sem.section_material)
        for k in (0, 1):
            on = jnp.asarray(mat == k, jnp.float64)
            b_k = float(np.asarray(sys1.beta_q)[mat == k][0])
            want = want + b_k * force(v, (lam_q * on, mu_q * on))
        scale = float(jnp.max(jnp.abs(want)))
    np.testing.assert_allclose(np.asarray(got), np.asarray(want), atol=1e-12 * scale)


@pytest.mark.parametrize("n", [2, 4])
def test_element_bound_is_above_the_models_highest_frequency(n):
    sem = _two_material_sem(n)
    with jax.enable_x64(True):
        _, sys0 = ss.sem_problem_parts(sem, _two(), jnp.float64)
        omega_global = ss.sem_omega_max(sem, sys0, n_iter=400)
        rho_q = np.asarray(TWO["rho"])[sem.section_material]
        omega_e = ss.sem_element_omega_max(sem, *sys0.ke, rho_q)
    ratio = omega_e.max() / omega_global
    # measured 1.111 (N = 2) and 1.029 (N = 4) on this unconstrained two-material box (the
    # global estimate after 400 iterations is within 0.08 % of that after 1200; the element
    # iteration after 200 within 2e-7 of that after 1000): the bound is above the assembled
    # model's and close to it
    assert 1.0 <= ratio < 1.4, ratio


def test_element_step_is_stable_with_per_element_beta():
    # the element step for two betas: every element's dt_e is the root of its own condition,
    # and 2000 steps at the bound's step from a random start do not grow
    sem = _two_material_sem(2)
    with jax.enable_x64(True):
        force, sys1 = ss.sem_problem_parts(sem, _two(), jnp.float64, rayleigh_hz=(5.0, 50.0))
        rho_q = np.asarray(TWO["rho"])[sem.section_material]
        beta_q = np.asarray(sys1.beta_q)
        dt_d, dt0 = ss.sem_element_stable_step(sem, *sys1.ke, rho_q, beta_q)
        omega_e = ss.sem_element_omega_max(sem, *sys1.ke, rho_q)
        k = int(np.argmin(2.0 / omega_e * (np.sqrt(1 + (0.5 * beta_q * omega_e) ** 2)
                                           - 0.5 * beta_q * omega_e)))
        w, b = omega_e[k], beta_q[k]
        assert w**2 * dt_d**2 + 2 * b * w**2 * dt_d == pytest.approx(4.0, rel=1e-10)
        assert dt_d < dt0
        undamped = type(sys1)(ke=sys1.ke, beta_q=sys1.beta_q, beta=sys1.beta,
                              inv_mass=sys1.inv_mass, damping=0.0 * sys1.damping,
                              mass=sys1.mass, mask=sys1.mask, boundary=None)
        problem = Problem.build(force, dt_d, sem.field_shape, jnp.float64)
        rng = np.random.default_rng(0)
        state = State(jnp.asarray(rng.normal(size=sem.field_shape)),
                      jnp.zeros(sem.field_shape))
        step = problem.step

        @jax.jit
        def run(s):
            return jax.lax.fori_loop(0, 2000, lambda i, c: step(undamped, None, None, c, i)[0],
                                     s)

        u_end = np.asarray(run(state).u)
    assert np.all(np.isfinite(u_end))
    assert np.abs(u_end).max() <= np.abs(np.asarray(state.u)).max()


# ---------------------------------------------------------------------------------------------
# a load, and the gradient through solve


def test_nodal_load_response_and_grad_wrt_mu():
    n = 2
    with jax.enable_x64(True):
        sem = ExtrudedSem.from_extruded(box_mesh(L, L, L, H), n)
        mesh_mat = _materials(xi=0.02)
        force, system = ss.sem_problem_parts(sem, mesh_mat, jnp.float64,
                                             rayleigh_hz=(5.0, 50.0), rollers=("z0",))
        dt_d, _ = ss.sem_stable_step(sem, system, n_iter=200)
        dt = 0.8 * dt_d
        n_steps = 100
        t = np.arange(n_steps) * dt
        f0 = 3.0 / (n_steps * dt)  # a Ricker pulse [Hz] centred at a third of the run
        arg = (np.pi * f0 * (t - 1.0 / f0)) ** 2
        hist = 1e3 * (1 - 2 * arg) * np.exp(-arg)
        load = ss.SemNodalSeries(sem, [[0.5, 0.1, 0.0]], hist[None, :], dt, component="z")
        idx, vals = load.nodal(jnp.asarray(10 * dt))
        assert idx.shape == ((n + 1) ** 3,)
        np.testing.assert_allclose(float(vals.sum()), float(load.force_at(10 * dt)[0]),
                                   rtol=1e-12)
        problem = Problem.build(force, dt, sem.field_shape, jnp.float64)
        pw = ss.node_points(sem, [[0.2, -0.3, 0.0], [0.8, 0.25, -0.4]])
        res = solve(problem, system, load, pw, n_steps)
        u = np.asarray(res.displacement)
        assert np.all(np.isfinite(u)) and np.abs(u).max() > 0.0
        target = 0.7 * jnp.asarray(u)

        def misfit(mu_q):
            sys = _with_mu(system, mu_q)
            r = solve(problem, sys, load, pw, n_steps)
            return jnp.sum((r.displacement - target) ** 2)

        mu_q = system.ke[1]
        g = jax.grad(misfit)(mu_q)
        d = jnp.asarray(np.random.default_rng(0).uniform(-1, 1, mu_q.shape)) * mu_q
        eps = 1e-4
        fd = (misfit(mu_q + eps * d) - misfit(mu_q - eps * d)) / (2 * eps)
        ad = jnp.vdot(g, d)
    # measured relative difference 9.7e-8 (central difference, eps = 1e-4 relative)
    assert float(jnp.abs(ad - fd)) < 1e-6 * float(jnp.abs(fd)), (float(ad), float(fd))


def _with_mu(system, mu_q):
    """``system`` with ``ke = (lam_q, mu_q)``: the mass, mask and damping do not depend on mu."""
    return type(system)(ke=(system.ke[0], mu_q), beta_q=system.beta_q, beta=system.beta,
                        inv_mass=system.inv_mass, damping=system.damping, mass=system.mass,
                        mask=system.mask, boundary=None)
