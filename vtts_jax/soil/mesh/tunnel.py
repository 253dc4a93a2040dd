"""The tunnel part of the cross-section: the O-grid of soil rings around the lining, the lining,
and the concrete base below the track level (module docstring of
:mod:`vtts_jax.soil.mesh.build`, "Tunnel"; docs/soil_mesh.md), and the element stable-step
length the mesher optimises the base for.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from vtts_jax.config import ConfigError
from vtts_jax.soil.fem import hex8
from vtts_jax.soil.fem.materials import wave_speeds_from_dict
from vtts_jax.soil.mesh import quad
from vtts_jax.soil.mesh.config import GeometrySpec
from vtts_jax.soil.mesh.layers import soil_material, soil_material_by_area
from vtts_jax.soil.mesh.types import structured_section

_TOL = 1e-9


# --------------------------------------------------------------------------------------------
# the tunnel O-grid
def ring_nodes(centre, r_in: float, r_out: float, theta: np.ndarray, n_thick: int) -> np.ndarray:
    """(n_thick + 1, n, 2) nodes of a ring on the radial lines at angles ``theta`` [rad]
    (increasing), radii ``r_in + j (r_out - r_in) / n_thick`` [m]: the tunnel lining's layout."""
    radii = np.linspace(r_in, r_out, n_thick + 1)
    unit = np.stack([np.cos(theta), np.sin(theta)], axis=1)
    return np.asarray(centre, dtype=float) + radii[:, None, None] * unit[None]


def ring_quads(n_rings: int, n: int) -> np.ndarray:
    """(n_rings n, 4) quads of a closed ring grid whose nodes are numbered ``ring * n + k`` (k
    along the circle, increasing angle; ring outwards). They are clockwise (along the inner arc
    first); ``build_mesh`` orients all quads counter-clockwise at the end."""
    i = np.arange(n_rings)[:, None]
    k = np.arange(n)[None, :]
    k1 = (k + 1) % n
    return np.stack([i * n + k, i * n + k1, (i + 1) * n + k1, (i + 1) * n + k],
                    axis=-1).reshape(-1, 4)


def _block_perimeter(ys: np.ndarray, zs: np.ndarray, yc: float):
    """Grid nodes on the block boundary, counter-clockwise from the bottom node at y = yc."""
    y0, y1, z0, z1 = ys[0], ys[-1], zs[0], zs[-1]
    bottom_r = [(y, z0) for y in ys if y >= yc - _TOL]
    right = [(y1, z) for z in zs[1:]]
    top = [(y, z1) for y in ys[::-1][1:]]
    left = [(y0, z) for z in zs[::-1][1:]]
    bottom_l = [(y, z0) for y in ys[1:] if y < yc - _TOL]
    # each side starts after the corner that ends the previous one
    return np.array(bottom_r + right + top + left + bottom_l, dtype=float)


def tunnel_centres(tunnel: dict[str, Any]) -> list[float]:
    """The y of every tunnel centre [m] (``tunnel.centre_y`` is a number or a list)."""
    yc = tunnel["centre_y"]
    return [float(v) for v in yc] if isinstance(yc, list | tuple) else [float(yc)]


def _block(ys: np.ndarray, zs: np.ndarray, yc: float, zc: float, ro: float):
    """The O-grid block around a tunnel: the grid lines just outside 1.25 R_o from the centre."""
    a_min = 1.25 * ro
    yl = ys[ys <= yc - a_min + _TOL]
    yr = ys[ys >= yc + a_min - _TOL]
    zb = zs[zs <= zc - a_min + _TOL]
    zt = zs[zs >= zc + a_min - _TOL]
    return (float(yl.max() if yl.size else ys[0]), float(yr.min() if yr.size else ys[-1]),
            float(zb.max() if zb.size else zs[0]), float(zt.min() if zt.size else zs[-1]))


def tunnel_section(spec: GeometrySpec, ys: np.ndarray, zs: np.ndarray, names: list[str],
                    h: float, dx: float, notes: list[str]):
    """The background grid with one O-grid block per tunnel: (parts, info per tunnel)."""
    zc = -spec.tunnel["centre_depth"]
    ro = spec.tunnel["outer_radius"]
    centres = tunnel_centres(spec.tunnel)
    blocks = [_block(ys, zs, yc, zc, ro) for yc in centres]
    order = np.argsort(centres)
    for i, j in zip(order[:-1], order[1:], strict=True):
        if blocks[i][1] > blocks[j][0] + _TOL:
            raise ConfigError(
                f"config key 'tunnel.centre_y' = {spec.tunnel['centre_y']!r}: tunnels "
                f"{centres[i]:g} and {centres[j]:g} m are too close for their O-grid blocks "
                f"(about 2.5 outer radii wide each) not to overlap; keep them at least "
                f"{2.5 * ro + 2 * spec.mesh['element_size']:g} m apart"
            )
    nodes_bg, quads_bg, _ = structured_section(ys, zs)
    cen = nodes_bg[quads_bg].mean(axis=1)
    inside = np.zeros(len(quads_bg), dtype=bool)
    for by0, by1, bz0, bz1 in blocks:
        inside |= (cen[:, 0] > by0) & (cen[:, 0] < by1) & (cen[:, 1] > bz0) & (cen[:, 1] < bz1)
    parts = [(nodes_bg, quads_bg[~inside], soil_material(spec, names, cen[~inside, 1]))]
    infos = []
    for yc, blk in zip(centres, blocks, strict=True):
        p, info = _tunnel_ogrid(spec, ys, zs, names, h, dx, notes, yc, blk)
        parts += p
        infos.append(info)
    return parts, infos


def _tunnel_ogrid(spec: GeometrySpec, ys: np.ndarray, zs: np.ndarray, names: list[str],
                  h: float, dx: float, notes: list[str], yc: float, block: tuple[float, ...]):
    """The O-grid, lining and base of the tunnel at y = yc inside ``block``: (parts, info)."""
    tn = spec.tunnel
    zc = -tn["centre_depth"]
    ri, ro = tn["inner_radius"], tn["outer_radius"]
    has_base = tn["base_material"] != ""
    by0, by1, bz0, bz1 = block
    bys = ys[(ys >= by0 - _TOL) & (ys <= by1 + _TOL)]
    bzs = zs[(zs >= bz0 - _TOL) & (zs <= bz1 + _TOL)]

    perim = _block_perimeter(bys, bzs, yc)
    n = len(perim)
    seg = np.linalg.norm(np.diff(np.vstack([perim, perim[:1]]), axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)[:-1]])
    theta_u = -np.pi / 2 + 2 * np.pi * s / seg.sum()

    # anchors: (perimeter index, circle angle). The track points are required; an interface
    # anchor is kept only where it does not crush or stretch the angular spacing.
    fixed: dict[int, float] = {0: -np.pi / 2}
    top_mid = np.flatnonzero((np.abs(perim[:, 0] - yc) < _TOL) & (np.abs(perim[:, 1] - bz1) < _TOL))
    fixed[int(top_mid[0])] = np.pi / 2
    step_u = 2 * np.pi / n

    def compatible(anchors: dict[int, float]) -> bool:
        ks = sorted(anchors)
        ang = [anchors[k] for k in ks] + [3 * np.pi / 2]
        ks = ks + [n]
        rate = np.diff(ang) / np.diff(ks) / step_u
        return bool(np.all(rate > 0.3) and np.all(rate < 3.0))

    centre = np.array([yc, zc])

    def angles(anchors: dict[int, float]) -> np.ndarray:
        ks = np.array(sorted(anchors))
        angs = np.array([anchors[k] for k in ks])
        return np.interp(theta_u, np.append(theta_u[ks], 3 * np.pi / 2),
                         np.append(angs, 3 * np.pi / 2))

    def ring_quality(anchors: dict[int, float]) -> float:
        """Min corner scaled Jacobian of the soil-ring cells the anchors give."""
        th = angles(anchors)
        outer_ = centre + ro * np.stack([np.cos(th), np.sin(th)], axis=1)
        nr = max(1, math.ceil(np.max(np.linalg.norm(perim - outer_, axis=1)) / h - 1e-9))
        sr_ = np.linspace(0.0, 1.0, nr + 1)[:, None, None]
        pts = (1 - sr_) * outer_[None] + sr_ * perim[None]
        # counter-clockwise: outward first, then along the circle
        cells = np.stack([pts[:-1], pts[1:], np.roll(pts[1:], -1, 1), np.roll(pts[:-1], -1, 1)],
                         axis=2).reshape(-1, 4, 2)
        return float(np.min(quad.scaled_jacobian(cells)))

    # 1. the track points (required): the nearest boundary nodes that keep the spacing
    a_t = math.asin(tn["base_top_below_centre"] / ri)
    track: dict[int, float] = {}
    track_k = []
    for ang in ((-a_t, np.pi + a_t) if has_base else ()):
        base = {**fixed, **track}
        order = [int(j) for j in np.argsort(np.abs(theta_u - ang))]
        pick = next((k for k in order if k not in base and compatible({**base, k: ang})), None)
        if pick is None:
            raise ConfigError(
                "the tunnel O-grid cannot place the track level on its nodes with config key "
                f"'mesh.element_size' = {spec.mesh['element_size']!r}; use a smaller element size"
            )
        track[pick] = ang
        track_k.append(pick)
    # The base arc then spans about a quarter of the circle's nodes, and its end cells, squeezed
    # into the 45-degree corners where the track level meets the lining, can set the stable
    # step with one lining element. Moving the track anchors s rays towards the invert gives
    # the base fewer, longer arc cells and larger corner cells: take the smallest s (up to 3)
    # whose base cells allow a step at least as long as a one-element lining's, while the
    # soil-ring cells stay good. The choice does not depend on lining_elements (same soil mesh).
    options = [track_k]
    if has_base:
        k_b, k_a = track_k
        for shift in (1, 2, 3):
            ks = [(k_b - shift) % n, (k_a + shift) % n]
            trial = {**fixed, ks[0]: -a_t, ks[1]: np.pi + a_t}
            if (ks[0] - ks[1]) % n < 4 or len(trial) < len(fixed) + 2 or not compatible(trial):
                break
            options.append(ks)
    cp_lin, _ = wave_speeds_from_dict(spec.materials[tn["lining_material"]])
    cp_base = (wave_speeds_from_dict(spec.materials[tn["base_material"]])[0] if has_base
               else cp_lin)
    built = []
    for ks in options:
        own_notes: list[str] = []
        anchors = {**fixed, **({ks[0]: -a_t, ks[1]: np.pi + a_t} if has_base else {})}
        q_track = ring_quality(anchors)
        if built and q_track < min(0.5, built[0][3]):
            break
        parts, info, base_len, lin1_len = _ogrid_parts(
            spec, names, h, dx, own_notes, yc, block, perim, centre, anchors, ks, angles,
            compatible, ring_quality)
        built.append((parts, info, base_len / cp_base, q_track, own_notes, lin1_len / cp_lin))
        if built[-1][2] >= built[-1][5]:
            break
    best = (len(built) - 1 if built[-1][2] >= built[-1][5]
            else max(range(len(built)), key=lambda i: built[i][2]))
    parts, info, _, _, own_notes, _ = built[best]
    notes.extend(own_notes)
    return parts, info


def _ogrid_parts(spec, names, h, dx, notes, yc, block, perim, centre, anchors, track_k, angles,
                 compatible, ring_quality):
    """Soil rings, lining and base of one tunnel for given track anchors: (parts, info, smallest
    base step length [m] (inf without a base), smallest step length of a one-element lining)."""
    tn = spec.tunnel
    zc = -tn["centre_depth"]
    ri, ro = tn["inner_radius"], tn["outer_radius"]
    z_track = zc - tn["base_top_below_centre"]
    i_lining = names.index(tn["lining_material"])
    has_base = tn["base_material"] != ""
    by0, by1, bz0, bz1 = block
    n = len(perim)
    # 2. layer interfaces crossing the outer circle, a left/right pair at a time, kept where the
    #    spacing and the ring cells stay good (else that interface is a staircase)
    q_ref = min(0.5, ring_quality(anchors))
    for _, bottom, _ in spec.layers[:-1]:
        zi = -bottom
        dz = zi - zc
        if abs(dz) >= 0.95 * ro:
            continue
        a = math.asin(dz / ro)
        pair = {}
        for side_y, ang in ((by1, a), (by0, np.pi - a)):
            k = np.flatnonzero((np.abs(perim[:, 0] - side_y) < _TOL)
                               & (np.abs(perim[:, 1] - zi) < _TOL))
            if k.size and int(k[0]) not in anchors:
                pair[int(k[0])] = ang
        trial = {**anchors, **pair}
        if pair and compatible(trial) and ring_quality(trial) >= q_ref:
            anchors = trial
            notes.append(f"layer interface at depth {-zi:g} m meets the tunnel at y = "
                         f"{yc:g} m: rays snapped to it")
        elif pair:
            notes.append(f"layer interface at depth {-zi:g} m meets the tunnel at y = "
                         f"{yc:g} m: snapping it would distort the O-grid, staircase instead")
    theta = angles(anchors)
    if np.any(np.diff(theta) <= 0):
        raise ConfigError("internal: non-monotone O-grid angles")

    unit = np.stack([np.cos(theta), np.sin(theta)], axis=1)
    outer = centre + ro * unit
    # soil ring between the outer circle and the block boundary
    n_r = max(1, math.ceil(np.max(np.linalg.norm(perim - outer, axis=1)) / h - 1e-9))
    sr = np.linspace(0.0, 1.0, n_r + 1)
    ring = (1 - sr[:, None, None]) * outer[None] + sr[:, None, None] * perim[None]  # (n_r+1, n, 2)
    ring[-1] = perim
    # lining rings
    lining = ring_nodes(centre, ri, ro, theta, spec.mesh["lining_elements"])
    lining[-1] = outer
    if has_base:
        k_b, k_a = track_k
        lining[0, k_a, 1] = lining[0, k_b, 1] = z_track  # exactly on the track level
    ring[0] = outer
    k_next = (np.arange(n) + 1) % n

    q_ring = ring_quads(n_r, n)
    mat_ring = soil_material_by_area(spec, names, ring.reshape(-1, 2)[q_ring])
    q_lin = ring_quads(spec.mesh["lining_elements"], n)
    mat_lin = np.full(len(q_lin), i_lining)

    parts = [
        (ring.reshape(-1, 2), q_ring, mat_ring),
        (lining.reshape(-1, 2), q_lin, mat_lin),
    ]
    info = dict(centre_y=yc, z_track=z_track if has_base else zc - ri, n_ring=n_r, n_around=n,
                block=(float(by0), float(by1), float(bz0), float(bz1)))
    lin1 = float(step_length(np.stack([lining[0], lining[0][k_next], lining[-1][k_next],
                                       lining[-1]], axis=1), dx).min())
    if not has_base:
        return parts, info, math.inf, lin1

    # concrete base: the circular segment below the track level
    inner = lining[0]
    arc_k = [(k_a + j) % n for j in range((k_b - k_a) % n + 1)]
    m = len(arc_k) - 1
    if m < 4:
        raise ConfigError(
            f"config key 'mesh.element_size' = {spec.mesh['element_size']!r} is too coarse for "
            f"the concrete base: {m} lining element(s) along it, at least 4 needed"
        )
    arc = inner[arc_k]
    base_nodes, q_base, base_len = _base_section(arc, z_track, dx)
    mat_base = np.full(len(q_base), names.index(tn["base_material"]))
    parts.append((base_nodes, q_base, mat_base))
    return parts, info, base_len, lin1


# --------------------------------------------------------------------------------------------
# element stable-step length (what the explicit solver's time step sees of a cell's shape)
STEP_LENGTH_POISSON = 0.2  # concrete-like; the length depends on nu only weakly


def step_length(cells: np.ndarray, dx: float, nu: float = STEP_LENGTH_POISSON) -> np.ndarray:
    """(k,) stable-step length ``c_p dt_e`` [m] of section quads ``cells`` (k, 4, 2) extruded by dx.

    ``dt_e = 2 / omega_e`` is the operator's element bound (``operator.element_omega_max``): the
    largest eigenvalue of the incompatible-mode hex8 stiffness against the element's own
    row-sum lumped mass, for an isotropic material of Poisson ratio ``nu``. Since omega_e scales
    with ``c_p = sqrt((lam + 2 mu) / rho)``, ``c_p dt_e`` is a length of the shape alone: about the
    cell's smallest width for a well-shaped cell (0.985 x 0.3 m for a 0.3 x 0.5 x 1 m brick), less
    for a skewed one. A material's stable step is ``min(step_length) / c_p`` over its cells.
    Plain numpy (float64); cells in any orientation.
    """
    c = np.asarray(cells, dtype=float)
    c = np.where(quad.signed_area2(c)[:, None, None] < 0, c[:, ::-1], c)
    b, ba, wdet = hex8.gauss_b_matrices(c, dx)
    lam, mu = nu / ((1 + nu) * (1 - 2 * nu)), 1.0 / (2 * (1 + nu))  # E = 1, rho = 1
    d = lam * hex8.D_LAM + mu * hex8.D_MU
    w = wdet[:, :, None, None]
    bt = np.swapaxes(b, 2, 3)
    kuu = np.sum(bt @ ((d @ b) * w), axis=1)
    kua = np.sum(bt @ ((d @ ba) * w), axis=1)
    kaa = np.sum(np.swapaxes(ba, 2, 3) @ ((d @ ba) * w), axis=1)
    ke = kuu - kua @ np.linalg.solve(kaa, np.swapaxes(kua, 1, 2))
    shares = quad.shape_integrals(c)  # the operator's row-sum lumped mass per unit rho [m^2]
    s = 1.0 / np.sqrt(np.repeat(np.concatenate([shares, shares], axis=1) * dx / 2.0, 3, axis=1))
    w2 = np.linalg.eigvalsh(0.5 * (ke + np.swapaxes(ke, 1, 2)) * s[:, :, None] * s[:, None, :])
    return 2.0 * math.sqrt(lam + 2 * mu) / np.sqrt(w2[:, -1])


def _width(cells: np.ndarray) -> np.ndarray:
    """(k,) area over the longer of the two mid-lines [m]: a cheap screen for step_length."""
    area2 = np.abs(quad.signed_area2(cells))
    m1 = np.linalg.norm(cells[:, 1] + cells[:, 2] - cells[:, 0] - cells[:, 3], axis=1)
    m2 = np.linalg.norm(cells[:, 2] + cells[:, 3] - cells[:, 0] - cells[:, 1], axis=1)
    return area2 / np.maximum(m1, m2)


# --------------------------------------------------------------------------------------------
# the concrete base: a quad mesh of a circular segment (a two-cornered lens)
def _tfi(bottom: np.ndarray, right: np.ndarray, top: np.ndarray, left: np.ndarray) -> np.ndarray:
    """Transfinite (Coons) interpolation of a four-sided patch -> nodes (n2+1, n1+1, 2).

    ``bottom`` P00->P10 and ``top`` P01->P11 have n1+1 points, ``left`` P00->P01 and ``right``
    P10->P11 have n2+1; the boundary nodes are kept exactly.
    """
    n1, n2 = len(bottom) - 1, len(left) - 1
    u = np.linspace(0.0, 1.0, n1 + 1)[None, :, None]
    v = np.linspace(0.0, 1.0, n2 + 1)[:, None, None]
    p00, p10, p01, p11 = bottom[0], bottom[-1], top[0], top[-1]
    x = ((1 - v) * bottom[None] + v * top[None] + (1 - u) * left[:, None] + u * right[:, None]
         - ((1 - u) * (1 - v) * p00 + u * (1 - v) * p10 + (1 - u) * v * p01 + u * v * p11))
    x[0], x[-1], x[:, 0], x[:, -1] = bottom, top, left, right
    return x


def _grid_cells(x: np.ndarray) -> np.ndarray:
    """The quads of a TFI node grid (n2+1, n1+1, 2) as coordinates (n1 n2, 4, 2)."""
    return np.stack([x[:-1, :-1], x[:-1, 1:], x[1:, 1:], x[1:, :-1]], axis=2).reshape(-1, 4, 2)


def _lerp(p: np.ndarray, q: np.ndarray, n: int) -> np.ndarray:
    return p + np.linspace(0.0, 1.0, n + 1)[:, None] * (q - p)


def _base_end(arc_end: np.ndarray, c1: np.ndarray, a: int, b: int, c: int) -> list[np.ndarray]:
    """The curved triangle (corner A = arc_end[0], C1 on the chord, D1 = arc_end[-1]) as three
    TFI patches around an interior node G of valence 3.

    Side counts: chord A-C1 a + c, strip side C1-D1 a + b (the strip's rows), arc A-D1 b + c
    (= len(arc_end) - 1); the patches are a x b (at A), b x c (at C1) and c x a (at D1).
    """
    corner, d1 = arc_end[0], arc_end[-1]
    chord = _lerp(corner, c1, a + c)
    side = _lerp(c1, d1, a + b)
    s_c, s_s, s_a = chord[a], side[b], arc_end[b]
    g = 0.5 * (corner + c1 + d1) / 3.0 + 0.5 * (s_c + s_s + s_a) / 3.0
    g_c, g_a, g_s = _lerp(s_c, g, b), _lerp(s_a, g, a), _lerp(s_s, g, c)
    return [
        _tfi(chord[: a + 1], g_c, g_a, arc_end[: b + 1]),  # at the corner A
        _tfi(side[: b + 1], g_s, g_c, chord[a:][::-1]),  # at C1
        _tfi(arc_end[b:][::-1], g_a, g_s, side[b:][::-1]),  # at D1
    ]


def _base_section(arc: np.ndarray, z_track: float,
                  dx: float) -> tuple[np.ndarray, np.ndarray, float]:
    """Quad mesh of the segment between the arc nodes ``arc`` (A .. B, increasing angle) and the
    chord z = z_track: a middle strip of ``rows`` rows (TFI between chord and arc) closed at both
    ends by :func:`_base_end`. A quad mesh of a disc obeys
    sum_interior (4 - valence) + sum_boundary (2 - cells) = 4; the lens has two corners (A, B)
    of one cell each, so it needs two more irregular vertices: the two valence-3 nodes G, which
    keeps every boundary cell to one arc or chord edge (no near-180 degree cells on the arc).

    The row count (about the centre thickness over the arc spacing), the split of the end
    triangles and the position of C1 on the chord are searched; among the candidates whose worst
    cell (scaled Jacobian) is within 90% of the best, the one with the largest smallest
    :func:`step_length` (cells extruded by ``dx``) is taken, because with one lining element the
    base's smallest cells otherwise set the explicit solver's time step. Returns (nodes, quads,
    smallest step length [m]).
    """
    m = len(arc) - 1
    thick = z_track - arc[:, 1].min()
    spacing = float(np.mean(np.linalg.norm(np.diff(arc, axis=0), axis=1)))
    rows0 = max(2, round(thick / spacing))
    candidates = []
    # search the small space of row counts, end-triangle splits and C1 positions for the best
    # worst cell (a few hundred tiny candidates, geometry only)
    for rows in range(2, rows0 + 2):
        for a in range(1, rows):
            b = rows - a
            for c in (1, 2):
                n_t = b + c
                n_mid = m - 2 * n_t
                if n_mid < 0:
                    continue
                span_a = np.linalg.norm(arc[n_t] - arc[0])
                span_b = np.linalg.norm(arc[m - n_t] - arc[m])
                alphas = [None] if n_mid == 0 else list(np.linspace(0.3, 1.3, 11))
                for alpha in alphas:
                    if alpha is None:  # the two ends meet on the column under D1 = D2
                        c1 = c2 = np.array([arc[n_t, 0], z_track])
                    else:
                        c1 = np.array([arc[0, 0] + alpha * span_a, z_track])
                        c2 = np.array([arc[m, 0] - alpha * span_b, z_track])
                        if c2[0] - c1[0] <= 0.2 * spacing:
                            continue
                    grids = (_base_end(arc[: n_t + 1], c1, a, b, c)
                             + _base_end(arc[m - n_t:][::-1], c2, a, b, c))
                    if n_mid > 0:
                        grids.append(_tfi(arc[n_t: m - n_t + 1], _lerp(arc[m - n_t], c2, rows),
                                          _lerp(c1, c2, n_mid), _lerp(arc[n_t], c1, rows)))
                    cells = np.concatenate([_grid_cells(x) for x in grids])
                    # orientation is fixed later: judge the shape only
                    q = float(quad.scaled_jacobian(cells, orientation_free=True).min())
                    candidates.append((q, float(_width(cells).min()), cells))
    if not candidates:
        raise ConfigError("the concrete base has too few lining nodes along it (at least 4 "
                          "elements); use a smaller 'mesh.element_size'")
    # among the near-best shapes take the one whose smallest cell allows the longest stable
    # step; the cheap width screen keeps the exact element eigenvalues to a dozen candidates
    q_best = max(c[0] for c in candidates)
    good = sorted((c for c in candidates if c[0] >= 0.9 * q_best), key=lambda c: -c[1])[:12]
    lengths = step_length(np.concatenate([c[2] for c in good]), dx)
    ends = np.cumsum([len(c[2]) for c in good])
    smallest = [float(seg.min()) for seg in np.split(lengths, ends[:-1])]
    i_best = int(np.argmax(smallest))
    nodes = good[i_best][2].reshape(-1, 2)
    return nodes, np.arange(len(nodes)).reshape(-1, 4), smallest[i_best]
