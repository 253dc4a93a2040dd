"""Is one incompatible-mode element through the 0.3 m lining enough? The lining ring alone under
an ovalising load, against the plane-strain elasticity closed form (docs/verification_lining.md).

The ring: mean radius 2.85 m, thickness 0.3 m (R_i = 2.7, R_o = 3.0 m), Table 4's lining
concrete (E = 31.5 GPa, nu = 0.18), plane strain, loaded on its outer face by the radial
pressure p cos(2 theta) (theta from the +y axis in the section plane), inner face free. This is
the load a ring in soil sees from a passing wave or an ovalising ground stress: it bends the
ring (the n = 2 mode), which is where a coarse, locking element would be too stiff.

Closed form (Michell's solution of plane elasticity for n = 2, e.g. Timoshenko & Goodier,
*Theory of Elasticity*, 3rd ed., 1970, Sec. 43; Barber, *Elasticity*, 3rd ed., 2010, Ch. 9):
Airy function phi = (A r^2 + B r^4 + C r^-2 + D) cos 2 theta,

    sigma_rr = -(2A + 6C r^-4 + 4D r^-2) cos 2t,   sigma_tt = (2A + 12B r^2 + 6C r^-4) cos 2t,
    sigma_rt = 2 (A + 3B r^2 - 3C r^-4 - D r^-2) sin 2t,

with the four constants from sigma_rr(R_o) = -p, sigma_rr(R_i) = 0, sigma_rt(R_o) =
sigma_rt(R_i) = 0. Plane strain: eps = (sigma - nu' sigma_other) / E', E' = E / (1 - nu^2),
nu' = nu / (1 - nu); integrating eps_rr gives the radial displacement u_r = g(r) cos 2 theta,

    g(r) = [-2A (1 + nu') r - 4 nu' B r^3 + 2C (1 + nu') r^-3 + 4D r^-1] / E'

(no integration constant: it would violate the shear-strain equation, which the helper checks).
"""

import numpy as np
import pytest

E, NU = 31.5e9, 0.18
RI, RO = 2.7, 3.0
P = 1.0e5  # [Pa] amplitude of the ovalising pressure


def michell_ring(r_in, r_out, p, e, nu):
    """(g(r), sigma_tt amplitude(r)): u_r = g(r) cos 2t [m] and the hoop stress [Pa]."""
    e1, nu1 = e / (1 - nu**2), nu / (1 - nu)
    rows, rhs = [], []
    for r, s_rr in ((r_out, -p), (r_in, 0.0)):
        rows.append([-2.0, 0.0, -6.0 / r**4, -4.0 / r**2])  # sigma_rr / cos
        rhs.append(s_rr)
        rows.append([2.0, 6.0 * r**2, -6.0 / r**4, -2.0 / r**2])  # sigma_rt / sin
        rhs.append(0.0)
    a, b, c, d = np.linalg.solve(np.array(rows), np.array(rhs))

    def g(r):
        return (-2 * a * (1 + nu1) * r - 4 * nu1 * b * r**3 + 2 * c * (1 + nu1) / r**3
                + 4 * d / r) / e1

    def s_tt(r):
        return 2 * a + 12 * b * r**2 + 6 * c / r**4

    # self-check: u_t = h(r) sin 2t from eps_tt, then gamma_rt must equal sigma_rt / mu
    r = np.linspace(r_in, r_out, 7)
    s_rr = -(2 * a + 6 * c / r**4 + 4 * d / r**2)
    eps_tt = (s_tt(r) - nu1 * s_rr) / e1
    h = (r * eps_tt - g(r)) / 2.0
    dr = 1e-6
    dh = ((r + dr) * ((s_tt(r + dr) + nu1 * (2 * a + 6 * c / (r + dr)**4 + 4 * d / (r + dr)**2))
                      / e1) - g(r + dr)) / 2.0
    gamma = -2 * g(r) / r + (dh - h) / dr - h / r
    mu = e / (2 * (1 + nu))
    s_rt = 2 * (a + 3 * b * r**2 - 3 * c / r**4 - d / r**2)
    assert np.allclose(gamma, s_rt / mu, rtol=1e-4, atol=1e-6 * np.abs(g(r)).max() / r_out)
    return g, s_tt


def thin_ring_g(r_mean, t, p_line, e, nu):
    """Curved-beam (inextensional) radial amplitude for a line load p_line cos 2t [N/m per m of
    arc]: w = p R^4 / (E' I (n^2 - 1)^2), n = 2, I = t^3 / 12 (e.g. Timoshenko & Gere)."""
    return p_line * r_mean**4 / (e / (1 - nu**2) * t**3 / 12.0 * 9.0)


def fe_ring(n_around, n_thick, formulation="incompatible"):
    """Static FE solution of the ring: (theta, u_r at the outer nodes, u_r at the inner nodes)."""
    import jax
    import jax.numpy as jnp

    from vtts_jax.soil.fem.operator import section_stiffness
    from vtts_jax.soil.mesh.tunnel import ring_nodes, ring_quads
    from vtts_jax.soil.mesh.types import ExtrudedMesh

    theta = 2 * np.pi * np.arange(n_around) / n_around
    nodes = ring_nodes((0.0, 0.0), RI, RO, theta, n_thick).reshape(-1, 2)
    quads = ring_quads(n_thick, n_around)[:, ::-1]  # counter-clockwise
    mesh = ExtrudedMesh(nodes, quads, np.zeros(len(quads), np.int32), np.array([0.0, 1.0]),
                        ("lining",))
    lam, mu = E * NU / ((1 + NU) * (1 - 2 * NU)), E / (2 * (1 + NU))
    with jax.enable_x64(True):
        nq = len(quads)
        ke = np.asarray(section_stiffness(mesh, jnp.full(nq, lam), jnp.full(nq, mu),
                                          formulation=formulation))
    hexa = mesh.hexahedra()
    ndof = 3 * mesh.n_nodes
    k = np.zeros((ndof, ndof))
    dofs = (3 * hexa[:, :, None] + np.arange(3)).reshape(len(hexa), 24)
    for e_, d in enumerate(dofs):
        k[np.ix_(d, d)] += ke[e_ % nq]  # x-slab major: element e is quad e % nq
    xyz = mesh.nodes()
    # consistent load of the traction -p cos(2 theta) e_r on the outer face, per outer chord,
    # theta linear along it; each section node's share goes half to each of the two x planes
    f = np.zeros(ndof)
    outer = n_thick * n_around + np.arange(n_around)
    gp, gw = np.polynomial.legendre.leggauss(6)
    s, w = 0.5 * (gp + 1), 0.5 * gw
    for j in range(n_around):
        a, b = outer[j], outer[(j + 1) % n_around]
        t0, t1 = theta[j], theta[j] + 2 * np.pi / n_around
        th = t0 + s * (t1 - t0)
        tr = -P * np.cos(2 * th)[:, None] * np.stack([np.cos(th), np.sin(th)], 1) * RO * (t1 - t0)
        for node, shape in ((a, 1 - s), (b, s)):
            fy, fz = (w * shape) @ tr
            for plane in (0, 1):
                gid = mesh.node_id(np.array([plane]), np.array([node]))[0]
                f[3 * gid + 1] += 0.5 * fy
                f[3 * gid + 2] += 0.5 * fz
    # plane strain: u_x = 0 everywhere; the n = 2 symmetry planes remove the rigid motions
    # (u_z = 0 where theta = 0, pi; u_y = 0 where theta = +-pi/2), consistent with the exact
    # solution (u_theta ~ sin 2 theta vanishes there)
    fixed = np.zeros(ndof, dtype=bool)
    fixed[0::3] = True
    ang = np.arctan2(xyz[:, 2], xyz[:, 1])
    on_y = np.isclose(np.abs(np.sin(ang)), 0.0, atol=1e-9)
    on_z = np.isclose(np.abs(np.cos(ang)), 0.0, atol=1e-9)
    fixed[3 * np.flatnonzero(on_y) + 2] = True
    fixed[3 * np.flatnonzero(on_z) + 1] = True
    free = ~fixed
    u = np.zeros(ndof)
    u[free] = np.linalg.solve(k[np.ix_(free, free)], f[free])
    u = u.reshape(-1, 3)
    sec = np.arange(mesh.n_section_nodes)
    ids = mesh.node_id(np.zeros(len(sec), int), sec)
    ur = u[ids, 1] * np.cos(np.arctan2(nodes[:, 1], nodes[:, 0])) + u[ids, 2] * np.sin(
        np.arctan2(nodes[:, 1], nodes[:, 0]))
    return theta, ur[outer], ur[:n_around]


def cos2_amplitude(theta, v):
    c = np.cos(2 * theta)
    return float(v @ c / (c @ c))


def test_closed_form_is_consistent_and_near_the_thin_ring():
    g, _ = michell_ring(RI, RO, P, E, NU)
    r_m, t = 0.5 * (RI + RO), RO - RI
    thin = thin_ring_g(r_m, t, P * RO / r_m, E, NU)
    # t / R = 0.105: the curved-beam value is 0.9 % below plane elasticity (shear, thickness)
    assert g(r_m) == pytest.approx(-thin, rel=0.02)
    assert g(RO) < 0 and g(RI) < 0  # inward where the pressure pushes (theta = 0)


@pytest.fixture(scope="module")
def ring_amplitudes():
    """cos 2 theta amplitude of u_r at the outer face over the closed form, per (around, thick)."""
    g, _ = michell_ring(RI, RO, P, E, NU)
    out = {}
    for n_around, n_thick, form in ((32, 1, "incompatible"), (32, 2, "incompatible"),
                                    (32, 3, "incompatible"), (64, 1, "incompatible"),
                                    (64, 3, "incompatible"), (32, 1, "full")):
        theta, ur_o, ur_i = fe_ring(n_around, n_thick, form)
        amp_o, amp_i = cos2_amplitude(theta, ur_o), cos2_amplitude(theta, ur_i)
        # the n = 2 shape: no other harmonics beyond round-off
        assert np.abs(ur_o - amp_o * np.cos(2 * theta)).max() < 1e-6 * abs(amp_o)
        out[n_around, n_thick, form] = (amp_o / g(RO), amp_i / g(RI))
    return out


def test_lining_ring_against_plane_strain_closed_form(ring_amplitudes):
    r = ring_amplitudes
    # 32 elements around (the paper's 1 m O-grid): 3.3-3.9 % too stiff whatever the count
    # through the thickness; the error is the circumferential discretisation (0.8-1.0 % at 64)
    for n_thick in (1, 2, 3):
        for v in r[32, n_thick, "incompatible"]:
            assert 0.955 < v < 0.975, (n_thick, v)
    for n_thick in (1, 3):
        for v in r[64, n_thick, "incompatible"]:
            assert 0.985 < v < 0.995, (n_thick, v)


def test_one_lining_element_is_as_good_as_three(ring_amplitudes):
    r = ring_amplitudes
    for n_around in (32, 64):
        one, three = r[n_around, 1, "incompatible"][0], r[n_around, 3, "incompatible"][0]
        assert abs(one / three - 1) < 0.003, (n_around, one, three)
    # the fully integrated hex8 through one element locks (0.39 of the closed form): the check
    # can tell a locking element from a good one
    assert r[32, 1, "full"][0] < 0.5
