"""Tests of curved (isoparametric) section elements: sem_curved.py and sem_locate.py.

Meshes: the built-in twin-tunnel mesh of ``small_tunnel_cfg`` (two lining elements, so three
circles per tunnel; one x-slab), its half model, and a hand-made annulus (8 elements around,
2 through, 1 slab). Measured values are in the docstrings and in docs/soil_sem.md, "Curved
sections".
"""

from __future__ import annotations

from functools import cache

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tests.soil.meshes import lame, small_tunnel_cfg
from vtts_jax.soil.fem import gll
from vtts_jax.soil.fem import sem_extruded as se
from vtts_jax.soil.fem.sem_curved import Circle, _arc_edges, curve_sections, tunnel_circles
from vtts_jax.soil.fem.sem_locate import locate_points
from vtts_jax.soil.mesh.build import build_mesh
from vtts_jax.soil.mesh.config import parse_geometry
from vtts_jax.soil.mesh.receivers import _inverse_bilinear
from vtts_jax.soil.mesh.tunnel import ring_nodes, ring_quads
from vtts_jax.soil.mesh.types import ExtrudedMesh

RI, RO = 2.7, 3.0  # the tunnel table's default radii [m]
A_LIN = np.array([[1.0, 2.0, 3.0], [0.5, -1.0, 2.0], [0.3, 0.2, -0.7]]) * 1e-3  # du_i/dx_j
ANN_C, ANN_RI, ANN_RO, ANN_AROUND = (0.5, -4.0), 1.0, 2.0, 8  # the hand-made annulus [m]


def _locate(sem, pts: np.ndarray, keys) -> tuple[np.ndarray, np.ndarray]:
    # the straight-sided search (inverse bilinear map of the corners): the reference that
    # locate_points must equal on straight meshes
    """(nodes (P, (N+1)^3) int32, weights (P, (N+1)^3)) of ``pts`` (P, 3) [m]."""
    n = sem.order
    p1 = n + 1
    nxn = sem.n_x_nodes
    el = sem.section_elements
    # corners of each (straight-sided) section element at reference (-1,-1), (1,-1), (1,1),
    # (-1,1): its map is their bilinear one (from_extruded places the GLL nodes by it)
    corners = sem.section_nodes[np.stack([el[:, 0, 0], el[:, n, 0], el[:, n, n], el[:, 0, n]],
                                         axis=1)]  # (nq, 4, 2)
    lo, hi = corners.min(axis=1), corners.max(axis=1)
    eps = 1e-9 * max(float(np.max(hi - lo)), 1.0)
    x0, x1 = float(sem.x_nodes[0]), float(sem.x_nodes[-1])
    nodes_out = np.empty((len(pts), p1**3), np.int32)
    w_out = np.empty((len(pts), p1**3))
    for i, (p, key) in enumerate(zip(pts, keys, strict=True)):
        x, y, z = p
        if not (x0 - eps <= x <= x1 + eps):
            raise ValueError(f"{key} = ({x:g}, {y:g}, {z:g}): x outside [{x0:g}, {x1:g}] m")
        cand = np.flatnonzero(np.all((lo - eps <= [y, z]) & ([y, z] <= hi + eps), axis=1))
        found = None
        if cand.size:
            rs = _inverse_bilinear(corners[cand], np.array([y, z]))
            ok = np.all(np.abs(rs) <= 1.0 + 1e-9, axis=1)
            if np.any(ok):
                k = int(np.flatnonzero(ok)[0])
                found = int(cand[k]), np.clip(rs[k], -1.0, 1.0)
        if found is None:
            raise ValueError(f"{key} = ({x:g}, {y:g}, {z:g}) is not inside any section element")
        q, (r, s) = found
        slab = int(np.clip(np.floor((x - x0) / sem.dx), 0, sem.n_slabs - 1))
        zeta = float(np.clip(2.0 * (x - (x0 + slab * sem.dx)) / sem.dx - 1.0, -1.0, 1.0))
        la, lb, lc = (gll.lagrange_weights(n, [c])[0] for c in (r, s, zeta))
        ix = slab * n + np.arange(p1)
        nodes_out[i] = (el[q][:, :, None] * nxn + ix[None, None, :]).ravel()
        w_out[i] = (la[:, None, None] * lb[None, :, None] * lc[None, None, :]).ravel()
    return nodes_out, w_out



@cache
def _tunnel(half: bool = False):
    """(spec, mesh) of a small twin-tunnel model (or a single tunnel's half model)."""
    if half:
        tables = dict(domain={"length_x": 1.0, "half_model": True})
    else:
        tables = dict(domain={"length_x": 1.0, "width_y": 30.0}, tunnel={"centre_y": [-6.0, 6.0]})
    spec = parse_geometry(small_tunnel_cfg(absorbing={"thickness": 0.0},
                                           mesh={"lining_elements": 2}, **tables))
    return spec, build_mesh(spec)[0]


@cache
def _annulus() -> ExtrudedMesh:
    """A closed ring grid (tunnel.ring_nodes / ring_quads), 8 x 2 elements, one 1 m slab."""
    theta = 0.1 + np.linspace(0.0, 2 * np.pi, ANN_AROUND, endpoint=False)
    nodes = ring_nodes(ANN_C, ANN_RI, ANN_RO, theta, 2).reshape(-1, 2)
    quads = ring_quads(2, ANN_AROUND)[:, ::-1]  # ring_quads are clockwise
    return ExtrudedMesh(nodes, quads, np.zeros(len(quads), int), np.array([0.0, 1.0]), ("a",))


def _annulus_circles():
    return [Circle(ANN_C, r) for r in np.linspace(ANN_RI, ANN_RO, 3)]


@cache
def _sems(kind: str, n: int):
    """(straight, curved) order-n meshes of 'tunnel', 'half' or 'annulus'."""
    if kind == "annulus":
        mesh, circles = _annulus(), _annulus_circles()
    else:
        spec, mesh = _tunnel(kind == "half")
        circles = tunnel_circles(spec)
    s = se.ExtrudedSem.from_extruded(mesh, n)
    return s, curve_sections(s, circles)


def _section_area(s: se.ExtrudedSem, elements) -> float:
    """sum over ``elements`` of w_a w_b det J2 [m^2] (the GLL section mass with rho = 1)."""
    _, w = gll.nodes_weights(s.order)
    return float((se.geometry(s).det[elements] * (w[:, None] * w[None, :])).sum())


def _coords(s: se.ExtrudedSem) -> np.ndarray:
    """(n2N nxn, 3) node coordinates (x, y, z) [m] by flat index j * nxn + ix."""
    out = np.empty((s.n_section_nodes, s.n_x_nodes, 3))
    out[..., 0] = s.x_nodes[None, :]
    out[..., 1:] = s.section_nodes[:, None, :]
    return out.reshape(-1, 3)


def _radius(yz: np.ndarray, c: Circle) -> np.ndarray:
    return np.hypot(yz[..., 0] - c.centre[0], yz[..., 1] - c.centre[1])


def _local_edges(n: int):
    """Local (a, b) index arrays of the 4 element edges, corner k -> corner k + 1."""
    t = np.arange(n + 1)
    return [(t, 0 * t), (n + 0 * t, t), (t[::-1], n + 0 * t), (0 * t, t[::-1])]


# ---------------------------------------------------------------------------------------------
# circles of the tunnel mesh


def test_tunnel_circles_are_the_lining_rings():
    """Every returned circle holds a closed ring of lining nodes (n_around of them, each on a
    lining quad, to round-off); the first soil ring outside the lining, a blend of the outer
    circle and the O-grid block, is not a circle (its radii spread by > 2 %)."""
    spec, mesh = _tunnel()
    circles = tunnel_circles(spec)
    assert len(circles) == 6  # 2 tunnels x 3 lining radii
    yz, quads = mesh.section_nodes, mesh.section_quads
    lining = mesh.section_material == mesh.material_names.index("lining")
    lining_nodes = np.unique(quads[lining])
    centroids = yz[quads].mean(axis=1)
    for c in circles:
        on = np.flatnonzero(np.abs(_radius(yz, c) - c.radius) <= 1e-9 * c.radius)
        own = lining & (_radius(centroids, c) < RO)  # this tunnel's lining quads, 2 rings
        assert len(on) == own.sum() // 2  # n_around nodes
        assert np.isin(on, lining_nodes).all()
        # the soil ring next to the outer circle: nodes of soil quads touching it, off it
        if c.radius == RO:
            touching = np.isin(quads, on).any(axis=1) & ~lining & (
                mesh.section_material != mesh.material_names.index("base"))
            off = np.setdiff1d(quads[touching], on)
            r = _radius(yz[off], c)
            assert np.ptp(r) > 0.02 * c.radius
    half = parse_geometry(small_tunnel_cfg(domain={"kind": "halfspace", "length_x": 1.0},
                                           absorbing={"thickness": 0.0}))
    assert tunnel_circles(half) == ()


@pytest.mark.parametrize("kind", ["tunnel", "half"])
def test_lining_edges_on_circles_and_base_chords_straight(kind):
    """N = 4: every node of a lining edge whose corners lie on one circle is on it to 1e-12 m
    (each lining element has two such edges); the base's edges on the track level keep their
    nodes on it (z = z_track to 1e-12 m) and its interior, off-arc nodes are not moved."""
    n = 4
    spec, mesh = _tunnel(kind == "half")
    s, c = _sems(kind, n)
    se.geometry(c)  # positive Jacobians, else ValueError
    circles = tunnel_circles(spec)
    names = mesh.material_names
    yz = c.section_nodes
    el = c.section_elements
    for q in np.flatnonzero(mesh.section_material == names.index("lining")):
        n_arcs = 0
        for a, b in _local_edges(n):
            ends = yz[el[q, a[[0, -1]], b[[0, -1]]]]
            for circ in circles:
                if np.all(np.abs(_radius(ends, circ) - circ.radius) <= 1e-9 * circ.radius):
                    np.testing.assert_allclose(_radius(yz[el[q, a, b]], circ), circ.radius,
                                               rtol=0, atol=1e-12)
                    n_arcs += 1
        assert n_arcs == 2
    z_track = -spec.tunnel["centre_depth"] - spec.tunnel["base_top_below_centre"]
    n_chords = 0
    for q in np.flatnonzero(mesh.section_material == names.index("base")):
        for a, b in _local_edges(n):
            ends = s.section_nodes[el[q, a[[0, -1]], b[[0, -1]]]]
            if np.all(np.abs(ends[:, 1] - z_track) <= 1e-9):
                np.testing.assert_allclose(yz[el[q, a, b], 1], z_track, rtol=0, atol=1e-12)
                n_chords += 1
    assert n_chords >= 4


def test_chord_between_circle_nodes_stays_straight():
    """A circular segment as one quad, corners A, P, R, B at 200, 260, 280, 340 degrees on
    the circle: the closing edge B -> A has both corners on the circle but P and R between
    them the short way, so it is the chord and stays straight, while A-P, P-R, R-B become
    arcs. (Only node positions are checked: two arcs meeting at P make a 180-degree corner,
    det J = 0 there, so this quad is no mesh to compute on; the tunnel's base cells have one
    arc edge each.) Without P and R the same edge would be an arc: the rule needs the ring's
    nodes, which the lining always provides."""
    r, centre = 2.0, (1.0, -3.0)
    circle = Circle(centre, r)
    ang = np.deg2rad([200.0, 260.0, 280.0, 340.0])
    nodes = np.asarray(centre) + r * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    mesh = ExtrudedMesh(nodes, np.array([[0, 1, 2, 3]]), np.zeros(1, int), np.array([0.0, 1.0]),
                        ("a",))
    n = 4
    c = curve_sections(se.ExtrudedSem.from_extruded(mesh, n), [circle])
    chord = c.section_nodes[c.section_elements[0, 0, :]]  # edge a = 0: corner 0 -> 3
    np.testing.assert_allclose(chord[:, 1], nodes[0, 1], rtol=0, atol=1e-12)
    for a, b in _local_edges(n)[:3]:
        np.testing.assert_allclose(_radius(c.section_nodes[c.section_elements[0, a, b]], circle),
                                   r, rtol=0, atol=1e-12)
    keys = np.array([[0, 3]])
    rows, _, span = _arc_edges(nodes, np.array([0, 1, 2, 3]), keys, circle)
    assert rows.size == 0
    rows, _, span = _arc_edges(nodes, np.array([0, 3]), keys, circle)  # P, R not corners
    np.testing.assert_array_equal(rows, [0])
    np.testing.assert_allclose(span, np.deg2rad(140.0), rtol=1e-12)


# ---------------------------------------------------------------------------------------------
# numbering and area


@pytest.mark.parametrize("n", [1, 3])
def test_numbering_corners_and_straight_elements_unchanged(n):
    """The curved mesh has the straight one's numbering, materials, x nodes and corner
    coordinates (bitwise); elements off the circles keep every node bitwise."""
    s, c = _sems("tunnel", n)
    np.testing.assert_array_equal(c.section_elements, s.section_elements)
    np.testing.assert_array_equal(c.section_material, s.section_material)
    np.testing.assert_array_equal(c.x_nodes, s.x_nodes)
    assert c.skeleton is s.skeleton  # the bilinear mesh: corners, node sets, symmetry
    n2 = _tunnel()[1].n_section_nodes
    np.testing.assert_array_equal(c.section_nodes[:n2], s.section_nodes[:n2])
    moved = np.any(c.section_nodes != s.section_nodes, axis=1)
    touched = moved[c.section_elements].any(axis=(1, 2))
    assert (touched.sum() > 0) == (n > 1)
    same = ~touched
    np.testing.assert_array_equal(c.section_nodes[c.section_elements[same]],
                                  s.section_nodes[s.section_elements[same]])


def test_annulus_area_converges_exponentially():
    """The annulus pi (ro^2 - ri^2) from the GLL section weights (rho = 1 mass per metre).

    Curved, relative error at N = 1..6 (measured): 1.0e-1, 7.8e-4, 3.1e-6, 7.0e-9, 1.1e-11,
    1.1e-14 (GLL integrates det J2, of degree 2N - 1 per axis, exactly, so this is the arc's
    interpolation error alone). Straight-sided: 9.97e-2 at every N, the octagon's area error
    1 - sin(2 pi / 8) / (2 pi / 8).
    """
    exact = np.pi * (ANN_RO**2 - ANN_RI**2)
    polygon = 1.0 - np.sin(2 * np.pi / ANN_AROUND) / (2 * np.pi / ANN_AROUND)
    errors = []
    for n in range(1, 7):
        s, c = _sems("annulus", n)
        all_q = np.arange(c.n_section_elements)
        errors.append(abs(_section_area(c, all_q) - exact) / exact)
        np.testing.assert_allclose(abs(_section_area(s, all_q) - exact) / exact, polygon,
                                   rtol=1e-10)
    assert errors[3] < 1e-6 and errors[5] < 1e-12
    assert all(e1 < 0.01 * e0 for e0, e1 in zip(errors[:-1], errors[1:], strict=True))
    with jax.enable_x64(True):  # the same through the lumped mass, summed over the slab
        _, c = _sems("annulus", 4)
        m = float(jnp.sum(se.lumped_mass(c, jnp.float64(1.0))))
    assert abs(m - exact) / exact < 1e-6


def test_tunnel_lining_area():
    """The built mesh's lining (34 elements around): relative area error 5.7e-3 straight at any
    N; curved 2.5e-6, 5.5e-10, 7.2e-14 at N = 2, 3, 4 (measured)."""
    spec, mesh = _tunnel()
    lining = np.flatnonzero(mesh.section_material == mesh.material_names.index("lining"))
    exact = 2 * np.pi * (RO**2 - RI**2)  # two tunnels
    s, c = _sems("tunnel", 4)
    assert abs(_section_area(s, lining) - exact) / exact > 1e-3
    assert abs(_section_area(c, lining) - exact) / exact < 1e-11


# ---------------------------------------------------------------------------------------------
# point location


def _points_in(c: se.ExtrudedSem, elements, seed=0):
    """Random points (P, 3) [m] inside the given section elements (their isoparametric map at
    random reference points in [-0.99, 0.99]^2) and at random x."""
    rng = np.random.default_rng(seed)
    rs = rng.uniform(-0.99, 0.99, (len(elements), 2))
    la, lb = (gll.lagrange_weights(c.order, rs[:, k]) for k in (0, 1))
    yz = np.einsum("ka,kb,kabd->kd", la, lb, c.section_nodes[c.section_elements[elements]])
    x = rng.uniform(c.x_nodes[0], c.x_nodes[-1], len(elements))
    return np.column_stack([x, yz])


@pytest.mark.parametrize("kind, n", [("annulus", 3), ("tunnel", 5)])
def test_locate_points_reproduces_coordinates_in_curved_elements(kind, n):
    """Sampling the node coordinates with the weights returns random points inside curved
    elements to 1e-10 m (measured about 1e-14); each row of weights sums to 1."""
    s, c = _sems(kind, n)
    moved = np.any(c.section_nodes != s.section_nodes, axis=1)
    curved = np.flatnonzero(moved[c.section_elements].any(axis=(1, 2)))
    pts = _points_in(c, np.repeat(curved, 2)[:80])
    nodes, w = locate_points(c, pts, [f"p{i}" for i in range(len(pts))])
    assert nodes.dtype == np.int32 and nodes.shape == w.shape == (len(pts), (n + 1) ** 3)
    back = np.einsum("pk,pkd->pd", w, _coords(c)[nodes])
    np.testing.assert_allclose(back, pts, rtol=0, atol=1e-10)
    np.testing.assert_allclose(w.sum(axis=1), 1.0, rtol=0, atol=1e-12)


def test_locate_points_finds_points_the_bilinear_search_misses():
    """A point between the octagon's chord and the arc is inside the curved annulus only: the
    bilinear ``_locate`` refuses it, ``locate_points`` returns it."""
    _, c = _sems("annulus", 4)
    mid = 0.1 + np.pi / ANN_AROUND  # half-way between two ring rays, just inside the outer arc
    r = ANN_RO * (1 - 1e-3)
    p = np.array([[0.5, ANN_C[0] + r * np.cos(mid), ANN_C[1] + r * np.sin(mid)]])
    with pytest.raises(ValueError, match="arc_point"):
        _locate(c, p, ["arc_point"])
    nodes, w = locate_points(c, p, ["arc_point"])
    np.testing.assert_allclose(w[0] @ _coords(c)[nodes[0]], p[0], rtol=0, atol=1e-12)


@pytest.mark.parametrize("n", [1, 4])
def test_locate_points_equals_bilinear_locate_on_straight_mesh(n):
    """On straight-sided elements the isoparametric map is the bilinear one: the same nodes
    and weights as ``sem_system._locate`` (measured 6.2e-14 at N = 4), corner and edge points
    included."""
    s, _ = _sems("tunnel", n)
    rng = np.random.default_rng(3)
    q = rng.integers(0, s.n_section_elements, 60)
    corners = s.section_nodes[s.section_elements[q][:, [0, n, n, 0], [0, 0, n, n]]]
    t = rng.uniform(0, 1, (60, 4))
    t[:5] = [1, 0, 0, 0]  # on corners
    t[5:10, 2:] = 0  # on the edge between corners 0 and 1
    t /= t.sum(axis=1, keepdims=True)
    yz = np.einsum("pk,pkd->pd", t, corners)  # convex combinations: inside the (convex) quads
    pts = np.column_stack([rng.uniform(s.x_nodes[0], s.x_nodes[-1], 60), yz])
    keys = [f"p{i}" for i in range(60)]
    nodes_ref, w_ref = _locate(s, pts, keys)
    nodes, w = locate_points(s, pts, keys)
    np.testing.assert_array_equal(nodes, nodes_ref)
    np.testing.assert_allclose(w, w_ref, rtol=0, atol=1e-12)


def test_locate_points_errors_name_the_key():
    _, c = _sems("annulus", 2)
    inside = [0.5, ANN_C[0] + 1.5, ANN_C[1]]
    with pytest.raises(ValueError, match=r"receivers\[1\].*not inside any section element"):
        locate_points(c, np.array([inside, [0.5, *ANN_C]]), ["receivers[0]", "receivers[1]"])
    with pytest.raises(ValueError, match=r"loads\[0\].*x outside"):
        locate_points(c, np.array([[2.0, inside[1], inside[2]]]), ["loads[0]"])


# ---------------------------------------------------------------------------------------------
# patch test


def _boundary_section_nodes(s: se.ExtrudedSem) -> np.ndarray:
    """Section node ids on the section's boundary: the nodes of edges held by one element."""
    n = s.order
    lines = np.concatenate([s.section_elements[:, a, b] for a, b in _local_edges(n)])
    ends = np.sort(lines[:, [0, -1]], axis=1)
    _, inv, count = np.unique(ends, axis=0, return_inverse=True, return_counts=True)
    return np.unique(lines[count[inv.ravel()] == 1])


@pytest.mark.parametrize("kind, n", [("annulus", 2), ("annulus", 3), ("annulus", 5),
                                     ("tunnel", 3)])
def test_patch_test_curved(kind, n):
    """A linear displacement u = A x + b on the curved mesh (one material): K u = 0 at the
    interior nodes. Measured (jit, float64) 9.3e-15, 2.4e-14, 8.3e-14 on the annulus at N = 2,
    3, 5 and 2.1e-13 on the twin-tunnel mesh at N = 3, relative to the largest (boundary)
    force: round-off. In 2D the discrete metric identity of an isoparametric map holds exactly
    (D_a z_b - D_b z_a = 0: the reference derivatives commute on the tensor lattice), and the
    extrusion adds only constants, so curved sections pass exactly."""
    _, c = _sems(kind, n)
    with jax.enable_x64(True):
        lam, mu = lame(2e8, 0.3)
        x = _coords(c).reshape(c.n_section_nodes, c.n_x_nodes, 3)
        u = np.einsum("ij,abj->iab", A_LIN, x) + np.array([1e-3, 2e-3, -1e-3])[:, None, None]
        # jit: the unrolled kernel run op by op takes seconds of dispatch
        f = jax.jit(se.make_internal_force(c, jnp.float64))
        r = np.asarray(f(jnp.asarray(u), lam, mu))
    sec_in = np.ones(c.n_section_nodes, bool)
    sec_in[_boundary_section_nodes(c)] = False
    res = np.abs(r[:, sec_in][:, :, 1:-1]).max() / np.abs(r).max()
    assert res < 1e-9
    # energy of the constant strain: u^T K u / 2 = V (lam tr(e)^2 / 2 + mu e:e), V the curved
    # mesh's volume (its GLL area times the length along x)
    eps = 0.5 * (A_LIN + A_LIN.T)
    vol = _section_area(c, np.arange(c.n_section_elements)) * (c.x_nodes[-1] - c.x_nodes[0])
    w_exact = vol * (0.5 * lam * np.trace(eps) ** 2 + mu * np.sum(eps * eps))
    np.testing.assert_allclose(0.5 * float(np.vdot(u, r)), w_exact, rtol=1e-11)
