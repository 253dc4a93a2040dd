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
from typing import Any

import numpy as np

from vtts_jax.config import ConfigError
from vtts_jax.soil.fem.materials import MaterialTable, wave_speeds_from_dict
from vtts_jax.soil.mesh import quad
from vtts_jax.soil.mesh.config import GeometrySpec, size_rule_text
from vtts_jax.soil.mesh.layers import soil_material
from vtts_jax.soil.mesh.report import (
    MeshReport,
    free_boundary_nodes,
    interface_report,
    section_quality,
)
from vtts_jax.soil.mesh.tunnel import tunnel_centres, tunnel_section
from vtts_jax.soil.mesh.types import ExtrudedMesh, structured_section

_TOL = 1e-9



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
            mat = soil_material(spec, names, nodes[quads].mean(axis=1)[:, 1])
        else:
            parts, extra = tunnel_section(spec, ys, zs, names, h, dx, notes)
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
            sets[set_name] = free_boundary_nodes(nodes, quads, mat, names.index(mname), bbox, tol)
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

    quality, edges = section_quality(nodes, quads, dx)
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
            msg = (f"material {name!r}: largest element {mx:.3f} m breaks "
                   f"{size_rule_text(spec.mesh.get('order', 1))} = {limit:.3f} m "
                   f"(Cs {cs:.1f} m/s, fmax {spec.mesh['fmax_hz']:g} Hz)")
            # parse_geometry already warned about the nominal size; this is the measured one
            report_warnings.append(msg)
    soil_ids = [names.index(m) for _, _, m in spec.layers]
    interfaces = interface_report(spec, nodes, quads, mat, names, soil_ids) if spec.layers else []
    for info in extra:
        blk = info["block"]
        notes.append(
            f"tunnel O-grid at y = {info['centre_y']:g} m: block y {blk[0]:g}..{blk[1]:g} m, "
            f"z {blk[2]:g}..{blk[3]:g} m, {info['n_around']} nodes around, {info['n_ring']} soil "
            f"rings, {spec.mesh['lining_elements']} lining rings; track level z = "
            f"{info['z_track']:.3f} m"
        )
    order = int(spec.mesh.get("order", 1))
    # the node counts of the model as run: the GLL nodes at order N (numbered on the
    # skeleton's edges: corners + N - 1 per edge + (N - 1)^2 per quad; N slabs' worth in x)
    n_edges = len({(min(a, b), max(a, b)) for quad in mesh.section_quads
                   for a, b in zip(quad, np.roll(quad, -1), strict=True)})
    n2_run = (mesh.n_section_nodes + (order - 1) * n_edges
              + (order - 1) ** 2 * mesh.n_section_quads)
    nxn_run = order * mesh.n_x_elements + 1
    report = MeshReport(
        n_section_nodes=n2_run,
        n_section_quads=mesh.n_section_quads,
        n_x_nodes=nxn_run,
        n_nodes=n2_run * nxn_run,
        n_elements=mesh.n_elements,
        n_dofs=3 * n2_run * nxn_run,
        order=order,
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
