"""The cross-section mesher of the soil model: half-space and tunnel sections, extruded along x.

:func:`build_mesh` turns a :class:`~vtts_jax.soil.mesh.config.GeometrySpec` into an
:class:`~vtts_jax.soil.mesh.types.ExtrudedMesh`, its
:class:`~vtts_jax.soil.fem.materials.MaterialTable` and a :class:`MeshReport` (counts, element
sizes against the Section 2.3 rule, element quality, how layer interfaces are represented, node
sets).

Section layout (docs/soil_mesh.md has figures and the numbers for the paper's model):

* Cartesian background: y lines at the box sides, the tunnel's centre line, the inner face of the
  absorbing layer; z lines at the surface, every layer interface, the top of the bottom absorbing
  layer and the bottom. Each interval is split into equal elements no larger than
  ``mesh.element_size``. Layer interfaces therefore lie on element faces here.
* Tunnel (``domain.kind = "tunnel"``): the background cells inside a rectangular block around the
  tunnel (the grid lines just outside ``1.25 outer_radius`` from the centre) are replaced by an
  O-grid. The block's boundary nodes are the background grid nodes (conforming). Each boundary
  node is joined by a straight ray to a node on the outer circle of the lining; the circle nodes
  are spaced by the boundary's arc length, with anchors moved exactly to (a) the two points where
  the track level meets the inner circle and (b) the points where a layer interface crosses the
  outer circle, so that the ray from the interface's grid node is horizontal and the interface
  stays on element faces (kept only where the ring cells stay good). Any other interface that
  crosses the block follows the cells as a staircase (cut cells take the layer holding most of
  their area; the report gives the misassigned area). Rings of soil cells fill the rays; the
  lining has ``mesh.lining_elements`` rings; the concrete base (the circular segment below the
  track level) is a TFI strip closed at each end by a curved triangle split into three patches
  (one interior vertex of valence 3 per end, the quad-mesh-of-a-lens topology; no degenerate
  cells), its row count and end split searched for the best worst cell. Above the track level the
  tunnel is air.
* Half model: the full section is built symmetric about y = 0 and cut there.

The section is extruded uniformly along x with spacing ``length_x / ceil(length_x / element_size)``.
"""

from __future__ import annotations

import math
import sys
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from vtts_jax.config import ConfigError
from vtts_jax.soil.fem import hex8
from vtts_jax.soil.fem.materials import MaterialTable, wave_speeds_from_dict
from vtts_jax.soil.mesh import quad
from vtts_jax.soil.mesh.config import GeometrySpec
from vtts_jax.soil.mesh.types import ExtrudedMesh, structured_section

_TOL = 1e-9


@dataclass
class MeshReport:
    """What :func:`build_mesh` made, with the checks a user should see.

    Sizes: an element's size is its longest edge (section edges and the x spacing) [m]; the
    Section 2.3 rule is ``max size < Cs / (6 fmax)`` per material (``rule_ok``), enforced for
    ``rule_material`` and warned about for the others.
    """

    n_section_nodes: int
    n_section_quads: int
    n_x_nodes: int
    n_nodes: int
    n_elements: int
    n_dofs: int
    dx: float
    fmax_hz: float
    rule_material: str
    materials: dict[str, dict[str, Any]]
    quality: dict[str, float]
    interfaces: list[dict[str, Any]]
    node_sets: dict[str, int]
    warnings: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def summary(self) -> str:
        """A human-readable table of the report."""
        lines = [
            f"section: {self.n_section_nodes} nodes, {self.n_section_quads} quads; "
            f"x: {self.n_x_nodes} node planes, dx = {self.dx:g} m",
            f"3D: {self.n_nodes} nodes, {self.n_elements} hex8 elements, {self.n_dofs} unknowns",
            f"size rule dx < Cs/(6 fmax), fmax = {self.fmax_hz:g} Hz, enforced for "
            f"{self.rule_material!r}:",
            f"  {'material':<14}{'elements':>9}{'Cs m/s':>9}{'Cp m/s':>9}{'min m':>8}"
            f"{'max m':>8}{'limit m':>9}  rule",
        ]
        for name, m in self.materials.items():
            lines.append(
                f"  {name:<14}{m['n_elements']:>9d}{m['cs']:>9.1f}{m['cp']:>9.1f}"
                f"{m['min_size']:>8.3f}{m['max_size']:>8.3f}{m['size_limit']:>9.3f}  "
                f"{'ok' if m['rule_ok'] else 'BROKEN'}"
            )
        q = self.quality
        lines.append(
            f"quality: min scaled Jacobian {q['min_scaled_jacobian']:.3f}, angles "
            f"{q['min_angle_deg']:.1f}..{q['max_angle_deg']:.1f} deg, max aspect ratio "
            f"(section) {q['max_aspect_ratio']:.2f}, (3D) {q['max_aspect_ratio_3d']:.2f}"
        )
        for it in self.interfaces:
            lines.append(
                f"interface at depth {it['depth']:g} m: "
                + ("on element faces" if it["n_cut_quads"] == 0 else
                   f"staircase through {it['n_cut_quads']} quads, misassigned area "
                   f"{it['misassigned_area']:.3f} m^2 (max offset {it['max_offset']:.3f} m)")
            )
        lines.append("node sets: " + ", ".join(f"{k} {v}" for k, v in self.node_sets.items()))
        lines += [f"note: {n}" for n in self.notes]
        lines += [f"WARNING: {w}" for w in self.warnings]
        return "\n".join(lines)


# --------------------------------------------------------------------------------------------
# grid lines
def _split(breaks: list[float], h: float) -> np.ndarray:
    """Sorted unique breakpoints, each interval split into equal parts no longer than h."""
    b = np.unique(np.asarray(breaks, dtype=float))
    out = [b[:1]]
    for lo, hi in zip(b[:-1], b[1:], strict=True):
        n = max(1, math.ceil((hi - lo) / h - 1e-9))
        out.append(np.linspace(lo, hi, n + 1)[1:])
    return np.concatenate(out)


def _add_optional(breaks: list[float], value: float, h: float, lo: float, hi: float) -> None:
    """Add a breakpoint unless it is outside (lo, hi) or closer than 0.3 h to another (sliver)."""
    if lo < value < hi and all(abs(value - b) >= 0.3 * h for b in breaks):
        breaks.append(value)


def _y_lines(spec: GeometrySpec, h: float) -> np.ndarray:
    half_w = spec.domain["width_y"] / 2.0
    t = spec.absorbing_thickness
    centres = tunnel_centres(spec.tunnel) if spec.tunnel is not None else [0.0]
    symmetric = np.allclose(np.sort(centres), np.sort(-np.asarray(centres)), atol=_TOL)
    if symmetric:
        # build y >= 0 and mirror, so the section is exactly symmetric about y = 0
        breaks = [0.0, half_w] + [abs(y) for y in centres if abs(y) > _TOL]
        if t > 0:
            _add_optional(breaks, half_w - t, h, 0.0, half_w)
        pos = _split(breaks, h)
        return np.concatenate([-pos[:0:-1], pos])
    breaks = [-half_w, half_w] + centres
    if t > 0:
        _add_optional(breaks, -half_w + t, h, -half_w, half_w)
        _add_optional(breaks, half_w - t, h, -half_w, half_w)
    return _split(breaks, h)


def _z_lines(spec: GeometrySpec, h: float) -> np.ndarray:
    depth = spec.domain["depth"]
    breaks = [0.0, -depth] + [-b for _, b, _ in spec.layers[:-1]]
    if spec.absorbing_thickness > 0:
        _add_optional(breaks, -(depth - spec.absorbing_thickness), h, -depth, 0.0)
    return _split(breaks, h)


def _layer_of_depth(spec: GeometrySpec, depth_m: np.ndarray) -> np.ndarray:
    """Index into spec.layers of each depth [m below surface] (interfaces belong below)."""
    bottoms = np.array([b for _, b, _ in spec.layers])
    return np.minimum(np.searchsorted(bottoms, depth_m, side="right"), len(bottoms) - 1)


def _soil_material(spec: GeometrySpec, names: list[str], zc: np.ndarray) -> np.ndarray:
    layer = _layer_of_depth(spec, -zc)
    layer_mat = np.array([names.index(m) for _, _, m in spec.layers])
    return layer_mat[layer]


def _soil_material_by_area(spec: GeometrySpec, names: list[str], polys: np.ndarray) -> np.ndarray:
    """Layer material of each cell (k, 4, 2): the layer holding most of its area.

    For a cell that an interface crosses (a staircase cell in the O-grid) this minimises the
    cell's misassigned area (at most half the cell); elsewhere it equals the centroid rule.
    """
    mat = _soil_material(spec, names, polys.mean(axis=1)[:, 1])
    layer_mat = np.array([names.index(m) for _, _, m in spec.layers])
    for c in range(len(polys)):
        z = polys[c, :, 1]
        crossed = [i for i, (top, bottom, _) in enumerate(spec.layers)
                   if z.min() < -top - 1e-9 and z.max() > -bottom + 1e-9]
        if len(crossed) < 2:
            continue
        areas = [_clip_area_above(polys[c], -spec.layers[i][1])
                 - _clip_area_above(polys[c], -spec.layers[i][0]) for i in crossed]
        mat[c] = layer_mat[crossed[int(np.argmax(areas))]]
    return mat


# --------------------------------------------------------------------------------------------
# node merging and orientation
def _merge(parts: list[tuple[np.ndarray, np.ndarray, np.ndarray]], scale: float):
    """Concatenate (nodes, quads, material) parts and merge coincident nodes."""
    nodes = np.concatenate([p[0] for p in parts])
    offsets = np.cumsum([0] + [len(p[0]) for p in parts[:-1]])
    quads = np.concatenate([p[1] + o for p, o in zip(parts, offsets, strict=True)])
    mat = np.concatenate([p[2] for p in parts])
    q = 1e-7 * scale
    keys = np.round(nodes / q).astype(np.int64)
    _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    merged = nodes[first]
    quads = inverse.reshape(-1)[quads]
    return merged, quads, mat


def _orient_ccw(nodes: np.ndarray, quads: np.ndarray) -> np.ndarray:
    area2 = quad.signed_area2(nodes[quads])
    return np.where(area2[:, None] < 0, quads[:, ::-1], quads)


def _renumber(nodes: np.ndarray, quads: np.ndarray, mat: np.ndarray):
    """Drop unused nodes; order nodes by (z, y) rows and quads by their first node (locality)."""
    used = np.unique(quads)
    nodes = nodes[used]
    remap = np.full(used.max() + 1, -1)
    remap[used] = np.arange(used.size)
    quads = remap[quads]
    order = np.lexsort((nodes[:, 0], np.round(nodes[:, 1], 9)))
    inv = np.empty_like(order)
    inv[order] = np.arange(order.size)
    nodes, quads = nodes[order], inv[quads]
    qorder = np.lexsort((quads.max(axis=1), quads.min(axis=1)))
    return nodes, quads[qorder], mat[qorder]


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


def _tunnel_section(spec: GeometrySpec, ys: np.ndarray, zs: np.ndarray, names: list[str],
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
    parts = [(nodes_bg, quads_bg[~inside], _soil_material(spec, names, cen[~inside, 1]))]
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
    mat_ring = _soil_material_by_area(spec, names, ring.reshape(-1, 2)[q_ring])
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


# --------------------------------------------------------------------------------------------
def _free_boundary_nodes(nodes, quads, mat, mat_id, bbox, tol):
    """Nodes on free (one-quad) edges of material ``mat_id`` quads, off the outer box."""
    e = np.concatenate([quads[:, [0, 1]], quads[:, [1, 2]], quads[:, [2, 3]], quads[:, [3, 0]]])
    owner = np.tile(np.arange(len(quads)), 4)
    key = np.sort(e, axis=1)
    _, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    inv = inv.reshape(-1)
    free = (cnt[inv] == 1) & (mat[owner] == mat_id)
    ends = nodes[e[free]]  # (k, 2, 2)
    y0, y1, z0, z1 = bbox
    on_box = np.zeros(len(ends), dtype=bool)
    for c, v in ((0, y0), (0, y1), (1, z0), (1, z1)):
        on_box |= np.all(np.abs(ends[:, :, c] - v) < tol, axis=1)
    return np.unique(e[free][~on_box])


def _quality(nodes: np.ndarray, quads: np.ndarray, dx: float) -> tuple[dict, np.ndarray]:
    p = nodes[quads]
    sj = quad.scaled_jacobian(p)
    ang = quad.corner_angles(p)
    edges = quad.edge_lengths(p)  # (nq, 4)
    q = dict(
        min_scaled_jacobian=float(sj.min()),
        min_angle_deg=float(ang.min()),
        max_angle_deg=float(ang.max()),
        max_aspect_ratio=float((edges.max(1) / edges.min(1)).max()),
        max_aspect_ratio_3d=float((np.maximum(edges.max(1), dx)
                                   / np.minimum(edges.min(1), dx)).max()),
        min_section_area=float((0.5 * quad.signed_area2(p)).min()),
    )
    return q, edges


def _clip_area_above(poly: np.ndarray, z0: float) -> float:
    """Area of the part of polygon ``poly`` (k, 2) with z > z0 (Sutherland-Hodgman)."""
    out = []
    k = len(poly)
    for i in range(k):
        p, q = poly[i], poly[(i + 1) % k]
        pin, qin = p[1] > z0, q[1] > z0
        if pin:
            out.append(p)
        if pin != qin:
            t = (z0 - p[1]) / (q[1] - p[1])
            out.append(p + t * (q - p))
    if len(out) < 3:
        return 0.0
    return quad.polygon_area(np.array(out))


def _interface_report(spec, nodes, quads, mat, names, soil_ids):
    out = []
    for _, bottom, upper_name in spec.layers[:-1]:
        zi = -bottom
        upper = names.index(upper_name)
        p = nodes[quads]
        above = np.any(p[:, :, 1] > zi + 1e-9, axis=1)
        below = np.any(p[:, :, 1] < zi - 1e-9, axis=1)
        cut = np.flatnonzero(above & below & np.isin(mat, soil_ids))
        wrong = 0.0
        offset = 0.0
        for c in cut:
            poly = p[c]
            a_tot = quad.polygon_area(poly)
            a_up = _clip_area_above(poly, zi)
            assigned_above = mat[c] == upper
            wrong += (a_tot - a_up) if assigned_above else a_up
            offset = max(offset, float(np.max(np.abs(poly[:, 1] - zi))))
        out.append(dict(depth=float(bottom), n_cut_quads=int(cut.size),
                        misassigned_area=float(wrong), max_offset=offset))
    return out


def build_mesh(spec: GeometrySpec) -> tuple[ExtrudedMesh, MaterialTable, MeshReport]:
    """Mesh the geometry of ``spec``: (ExtrudedMesh, MaterialTable, MeshReport).

    Node sets (section-node indices): "surface" (z = 0), "bottom" (z = -depth), "side_y_min",
    "side_y_max" (the vertical side faces; for a half model side_y_min is the symmetry plane and
    also "symmetry_y0"); for tunnels "track" (top face of the concrete base, where the fastener
    loads go), "lining_inner" (the exposed inner face of the lining, above the track level) and
    "lining_outer" (the lining-soil interface). The x end faces are the first and last x planes.
    """
    h = spec.mesh["element_size"]
    names = list(spec.material_names)
    notes = list(spec.notes)
    length = spec.domain["length_x"]
    nx = max(1, math.ceil(length / h - 1e-9))
    x_nodes = spec.domain["x_min"] + np.linspace(0.0, length, nx + 1)
    dx = length / nx
    depth = spec.domain["depth"]
    extra: list[dict[str, Any]] = []

    if spec.section is not None:
        nodes, quads, mat = spec.section.nodes, spec.section.quads, spec.section.material
        nodes, quads, mat = _renumber(nodes, quads, mat)
    else:
        ys = _y_lines(spec, h)
        zs = _z_lines(spec, h)
        scale = max(spec.domain["width_y"], depth)
        if spec.tunnel is None:
            nodes, quads, _ = structured_section(ys, zs)
            mat = _soil_material(spec, names, nodes[quads].mean(axis=1)[:, 1])
        else:
            parts, extra = _tunnel_section(spec, ys, zs, names, h, dx, notes)
            nodes, quads, mat = _merge(parts, scale)
        quads = _orient_ccw(nodes, quads)
        if spec.domain["half_model"]:
            keep = nodes[quads].mean(axis=1)[:, 0] > 0.0
            quads, mat = quads[keep], mat[keep]
            nodes = nodes.copy()
            nodes[np.abs(nodes[:, 0]) < 1e-9 * scale, 0] = 0.0
        nodes, quads, mat = _renumber(nodes, quads, mat)
    quads = _orient_ccw(nodes, quads)

    y_min, y_max = float(nodes[:, 0].min()), float(nodes[:, 0].max())
    z_min = float(nodes[:, 1].min())
    tol = 1e-7 * max(y_max - y_min, -z_min)
    sets: dict[str, np.ndarray] = {
        "surface": np.flatnonzero(np.abs(nodes[:, 1]) < tol),
        "bottom": np.flatnonzero(np.abs(nodes[:, 1] - z_min) < tol),
        "side_y_min": np.flatnonzero(np.abs(nodes[:, 0] - y_min) < tol),
        "side_y_max": np.flatnonzero(np.abs(nodes[:, 0] - y_max) < tol),
    }
    if spec.domain["half_model"]:
        sets["symmetry_y0"] = sets["side_y_min"]
    bbox = (y_min, y_max, z_min, 0.0)
    for set_name, mname in (("track", spec.base_material), ("lining_inner", spec.lining_material)):
        if mname in names:
            sets[set_name] = _free_boundary_nodes(nodes, quads, mat, names.index(mname), bbox, tol)
    if "lining_inner" in sets and "track" not in sets and spec.tunnel is not None:
        # no base: loads go to the invert, the lowest node(s) of each lining's inner face
        li = sets["lining_inner"]
        zl = nodes[li, 1]
        sets["track"] = li[zl < zl.min() + tol]
    if spec.tunnel is not None and len(tunnel_centres(spec.tunnel)) > 1:
        # several tunnels: their own track and lining faces, numbered by increasing y
        zc, ri = -spec.tunnel["centre_depth"], spec.tunnel["inner_radius"]
        kept = [y for y in sorted(tunnel_centres(spec.tunnel))
                if not spec.domain["half_model"] or y >= -_TOL]
        for i, yc in enumerate(kept):
            near = np.hypot(nodes[:, 0] - yc, nodes[:, 1] - zc) <= ri * (1 + 1e-9)
            for name in ("track", "lining_inner"):
                if name in sets:
                    sets[f"{name}_{i}"] = sets[name][near[sets[name]]]
    if spec.lining_material in names:
        lin = names.index(spec.lining_material)
        lin_nodes = np.unique(quads[mat == lin])
        other = np.unique(quads[mat != lin])
        sets["lining_outer"] = np.setdiff1d(np.intersect1d(lin_nodes, other),
                                            sets.get("track", np.array([], int)))
        if spec.base_material in names:
            base_nodes = np.unique(quads[mat == names.index(spec.base_material)])
            sets["lining_outer"] = np.setdiff1d(sets["lining_outer"], base_nodes)

    mesh = ExtrudedMesh(
        section_nodes=nodes,
        section_quads=quads,
        section_material=mat,
        x_nodes=x_nodes,
        material_names=tuple(names),
        symmetric_y0=bool(spec.domain["half_model"]),
        node_sets=sets,
    )
    table = spec.material_table()

    quality, edges = _quality(nodes, quads, dx)
    if quality["min_scaled_jacobian"] <= 0:
        raise ConfigError("the section mesh has inverted or degenerate quads (min scaled "
                          f"Jacobian {quality['min_scaled_jacobian']:.3g}); check the geometry")
    report_warnings = []
    mat_report: dict[str, dict[str, Any]] = {}
    for i, name in enumerate(names):
        sel = mat == i
        cp, cs = wave_speeds_from_dict(spec.materials[name])
        limit = spec.size_limit(name)
        if sel.any():
            mn = float(min(edges[sel].min(), dx))
            mx = float(max(edges[sel].max(), dx))
        else:
            mn = mx = float("nan")
        ok = bool(mx < limit) if sel.any() else True
        mat_report[name] = dict(
            n_section_quads=int(sel.sum()), n_elements=int(sel.sum()) * nx, cs=cs, cp=cp,
            min_size=mn, max_size=mx, size_limit=limit, rule_ok=ok,
            governing=name == spec.rule_material,
        )
        if not ok:
            msg = (f"material {name!r}: largest element {mx:.3f} m breaks dx < Cs/(6 fmax) = "
                   f"{limit:.3f} m (Cs {cs:.1f} m/s, fmax {spec.mesh['fmax_hz']:g} Hz)")
            # parse_geometry already warned about the nominal size; this is the measured one
            report_warnings.append(msg)
    soil_ids = [names.index(m) for _, _, m in spec.layers]
    interfaces = _interface_report(spec, nodes, quads, mat, names, soil_ids) if spec.layers else []
    for info in extra:
        blk = info["block"]
        notes.append(
            f"tunnel O-grid at y = {info['centre_y']:g} m: block y {blk[0]:g}..{blk[1]:g} m, "
            f"z {blk[2]:g}..{blk[3]:g} m, {info['n_around']} nodes around, {info['n_ring']} soil "
            f"rings, {spec.mesh['lining_elements']} lining rings; track level z = "
            f"{info['z_track']:.3f} m"
        )
    report = MeshReport(
        n_section_nodes=mesh.n_section_nodes,
        n_section_quads=mesh.n_section_quads,
        n_x_nodes=mesh.n_x_nodes,
        n_nodes=mesh.n_nodes,
        n_elements=mesh.n_elements,
        n_dofs=3 * mesh.n_nodes,
        dx=dx,
        fmax_hz=spec.mesh["fmax_hz"],
        rule_material=spec.rule_material,
        materials=mat_report,
        quality=quality,
        interfaces=interfaces,
        node_sets={k: int(v.size) for k, v in sets.items()},
        warnings=report_warnings,
        notes=notes,
    )
    return mesh, table, report


def mesh_from_config(path: str) -> tuple[ExtrudedMesh, MaterialTable, MeshReport]:
    """Load a TOML config, parse its geometry (section files relative to it) and mesh it."""
    from pathlib import Path

    from vtts_jax.config import load_toml
    from vtts_jax.soil.mesh.config import parse_geometry

    cfg = load_toml(path)
    return build_mesh(parse_geometry(cfg, base_dir=Path(path).parent))


def plot_section(mesh: ExtrudedMesh, ax: Any = None, zoom: tuple | None = None) -> Any:
    """Draw the section quads coloured by material (matplotlib); returns the axes."""
    import matplotlib.pyplot as plt
    from matplotlib.collections import PolyCollection

    if ax is None:
        _, ax = plt.subplots(figsize=(8, 6))
    polys = mesh.section_nodes[mesh.section_quads]
    cmap = plt.get_cmap("tab10")
    pc = PolyCollection(polys, facecolors=[cmap(m % 10) for m in mesh.section_material],
                        edgecolors="k", linewidths=0.3)
    ax.add_collection(pc)
    ax.set_aspect("equal")
    if zoom is not None:
        ax.set_xlim(zoom[0], zoom[1])
        ax.set_ylim(zoom[2], zoom[3])
    else:
        ax.autoscale_view()
    ax.set_xlabel("y [m]")
    ax.set_ylabel("z [m]")
    handles = [plt.Rectangle((0, 0), 1, 1, color=cmap(i % 10))
               for i in range(len(mesh.material_names))]
    ax.legend(handles, mesh.material_names, fontsize=7, loc="lower right")
    return ax


def main(argv: list[str] | None = None) -> int:
    """``python -m vtts_jax.soil.mesh CONFIG [--json FILE] [--figure FILE]``: print the report."""
    import argparse

    from vtts_jax.io import save_figure, write_json

    ap = argparse.ArgumentParser(prog="python -m vtts_jax.soil.mesh.build",
                                 description="Mesh a soil config and print the mesh report.")
    ap.add_argument("config")
    ap.add_argument("--json", help="write the report as JSON")
    ap.add_argument("--figure", help="write a figure of the section (whole + tunnel zoom)")
    args = ap.parse_args(argv)
    try:
        mesh, _, report = mesh_from_config(args.config)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(report.summary())
    if args.json:
        write_json(args.json, report.to_dict())
    if args.figure:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(1, 2, figsize=(13, 5))
        plot_section(mesh, axes[0])
        axes[0].set_title(f"section: {mesh.n_section_quads} quads")
        sets = mesh.node_sets
        if "lining_inner" in sets and sets["lining_inner"].size:
            c = mesh.section_nodes[sets["lining_inner"]]
            yc = 0.0 if mesh.symmetric_y0 else 0.5 * (c[:, 0].min() + c[:, 0].max())
            zc = 0.5 * (c[:, 1].min() + c[:, 1].max())
            plot_section(mesh, axes[1], zoom=(yc - 6, yc + 6, zc - 6, zc + 6))
            tr = mesh.section_nodes[sets["track"]]
            axes[1].plot(tr[:, 0], tr[:, 1], "r.", ms=4, label="track")
            axes[1].set_title("tunnel")
        else:
            axes[1].axis("off")
        fig.tight_layout()
        save_figure(fig, args.figure, dpi=130)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
