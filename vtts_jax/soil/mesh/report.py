"""The mesher's report: counts, element sizes against the Section 2.3 rule, section quality,
how the layer interfaces are represented, node sets (:class:`MeshReport`)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from vtts_jax.soil.mesh import quad
from vtts_jax.soil.mesh.config import size_rule_text
from vtts_jax.soil.mesh.layers import clip_area_above

_TOL = 1e-9


@dataclass
class MeshReport:
    """What :func:`build_mesh` made, with the checks a user should see.

    Sizes: an element's size is its longest edge (section edges and the x spacing) [m]; the
    size rule is ``max size < N Cs / (G_N fmax)`` per material (``rule_ok``; Section 2.3's
    ``Cs / (6 fmax)`` at order 1, :data:`~vtts_jax.soil.mesh.config.POINTS_PER_WAVELENGTH`),
    enforced for ``rule_material`` and warned about for the others. ``order``: the element
    order; the node counts (``n_section_nodes``, ``n_x_nodes``, ``n_nodes``, ``n_dofs``) are
    those of the model as run (the GLL nodes at order N > 1).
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
    order: int = 1

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def summary(self) -> str:
        """A human-readable table of the report."""
        lines = [
            f"section: {self.n_section_nodes} nodes, {self.n_section_quads} quads; "
            f"x: {self.n_x_nodes} node planes, dx = {self.dx:g} m",
            f"3D: {self.n_nodes} nodes, {self.n_elements} "
            + ("hex8" if self.order == 1 else f"order-{self.order} GLL")
            + f" elements, {self.n_dofs} unknowns",
            f"size rule {size_rule_text(self.order)}, fmax = {self.fmax_hz:g} Hz, enforced for "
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
def free_boundary_nodes(nodes, quads, mat, mat_id, bbox, tol):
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


def section_quality(nodes: np.ndarray, quads: np.ndarray, dx: float) -> tuple[dict, np.ndarray]:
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



def interface_report(spec, nodes, quads, mat, names, soil_ids):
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
            a_up = clip_area_above(poly, zi)
            assigned_above = mat[c] == upper
            wrong += (a_tot - a_up) if assigned_above else a_up
            offset = max(offset, float(np.max(np.abs(poly[:, 1] - zi))))
        out.append(dict(depth=float(bottom), n_cut_quads=int(cut.size),
                        misassigned_area=float(wrong), max_offset=offset))
    return out
