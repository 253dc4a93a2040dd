"""The absorbing boundary: graded mass-proportional damping (``kind = "damping"``, default) or a
stabilised CFS PML (``kind = "pml"``, :mod:`vtts_jax.soil.boundary.pml`; more accurate and set
by the paper configs, but not the library default: it costs more than twice the damping layer's
time per step on the paper model and its stability is measured for nu <= 0.37 only,
docs/soil_pml.md, "Cost" and "Known limits"), plus Lysmer--Kuhlemeyer dashpots.

This module holds the settings, the dashpots and the graded damping; with ``kind = "pml"`` the
graded damping is off and the PML's stretching terms come from :mod:`vtts_jax.soil.boundary.pml`.

The layer lies inside the model box, on the four vertical sides and the bottom (not on the free
surface, and not on a symmetry plane: y = 0 of a half model, x = x_min of a quarter model). Two
mechanisms act together, both as diagonal damping ``C_d`` in the explicit update:

1. Graded mass-proportional damping ``c_j = d(s_j) m_j`` (all components) at node j, with
   ``d(s) = d_max (s / L)^p``, s the depth of the node into the layer (at edges and corners
   the largest of the depths normal to each absorbing face, so d never exceeds d_max there),
   L the layer thickness, p the grading power.

   Choice of d_max: in ``rho u_tt + rho d u_t = div sigma`` a plane wave of speed c and angular
   frequency omega >> d decays like ``exp(-int d / (2 c) ds)``. Going through the layer, off the
   outer face and back (a rigid or free face reflecting everything) gives the theoretical
   normal-incidence reflection ``R = exp(-d_max L / ((p + 1) c))``, hence
   ``d_max = (p + 1) c ln(1 / R) / L``. c is the local S-wave speed by default (the surface and
   shear waves carry most of the energy; P waves are attenuated less: ``R_P = R^(Cs/Cp)``).
   For omega < d the layer is overdamped and its damping gradient itself reflects. Measured
   against a model three times as large (docs/soil_solver.md), a strong layer (R = 1e-3)
   reflected more than a weak one; the defaults (R = 0.5, p = 1, i.e. d_max = 0.28 Cs [1/s] for
   L = 5 m) were the best of the combinations tried: the damping takes the short waves, the
   dashpots the rest. For long waves (wavelength >> L) no 5 m layer of damping works, which is
   what the dashpots are for.

2. Viscous dashpots on the outer faces (Lysmer & Kuhlemeyer 1969, J. Eng. Mech. Div. ASCE 95,
   859-877): traction ``t = -rho Cp v_n n - rho Cs v_t``, lumped to nodes with the face's
   tributary area ``A_j = int N_j dA``: ``c = rho Cp A_j`` for the normal component and
   ``rho Cs A_j`` for the two tangential ones. Exact for plane P and S waves at normal incidence,
   at all frequencies (including the near-static part that no damping layer removes).

Geometry (which nodes, depths, areas) is numpy at setup; the coefficients are built in JAX from
the material table, so they are differentiable with respect to rho, E, nu.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from vtts_jax.soil.boundary.spec import AbsorbingSpec
from vtts_jax.soil.mesh.quad import shape_integrals
from vtts_jax.soil.mesh.types import ExtrudedMesh, node_average, node_quad_table


@dataclass(frozen=True)
class AbsorbingGeometry:
    """Static (numpy) geometry of the layer and the dashpot faces of one mesh."""

    profile: np.ndarray  # (n2, nxn) (s / L)^p, 0 outside the layer
    node_quads: np.ndarray  # (n2, kmax) adjacent quads of each section node, -1 padded
    # dashpot contributions, one row each: (section node, x-node or -1 for all, quad, area
    # coefficient [m^2] (per x-node weight applied separately for -1), normal component)
    dp_node: np.ndarray
    dp_ix: np.ndarray
    dp_quad: np.ndarray
    dp_area: np.ndarray
    dp_normal: np.ndarray
    faces: tuple[str, ...]


def absorbing_faces(mesh: ExtrudedMesh, symmetry_x0: bool = False) -> tuple[str, ...]:
    """The outer faces that absorb: x_min (not for a symmetry plane), x_max, y_min (not for a
    half model), y_max, z_min."""
    faces = []
    if not symmetry_x0:
        faces.append("x_min")
    faces.append("x_max")
    if not mesh.symmetric_y0:
        faces.append("y_min")
    faces += ["y_max", "z_min"]
    return tuple(faces)


def points_in_layer(mesh: ExtrudedMesh, thickness: float, points: np.ndarray,
                    symmetry_x0: bool = False) -> list[tuple[str, ...]]:
    """Per point (P, 3) [m], the absorbing faces whose layer of ``thickness`` [m] holds it
    (empty where it is in the interior): a receiver there records a field the layer damps."""
    faces = absorbing_faces(mesh, symmetry_x0)
    y, z = mesh.section_nodes[:, 0], mesh.section_nodes[:, 1]
    lo = {"x_min": mesh.x_nodes[0], "y_min": y.min(), "z_min": z.min()}
    hi = {"x_max": mesh.x_nodes[-1], "y_max": y.max()}
    axis = {"x": 0, "y": 1, "z": 2}
    tol = 1e-9 * max(float(np.ptp(mesh.section_nodes, axis=0).max()), 1.0)
    out = []
    for p in np.atleast_2d(np.asarray(points, dtype=float)):
        inside = []
        for f in faces:
            c = p[axis[f[0]]]
            if f in lo and c < lo[f] + thickness - tol:
                inside.append(f)
            if f in hi and c > hi[f] - thickness + tol:
                inside.append(f)
        out.append(tuple(inside))
    return out


def warn_receivers_in_layer(mesh: ExtrudedMesh, spec: AbsorbingSpec, points: np.ndarray,
                            names, keys, symmetry_x0: bool = False) -> None:
    """A RuntimeWarning naming each receiver (``names``, config ``keys``) whose point (P, 3)
    [m] is inside the absorbing layer: its record is damped by the layer."""
    inside = points_in_layer(mesh, spec.thickness, points, symmetry_x0)
    for p, name, key, faces in zip(points, names, keys, inside, strict=True):
        if faces:
            xyz = ", ".join(f"{float(c):g}" for c in p)
            warnings.warn(
                f"receiver {name!r} ({key}) at (x, y, z) = ({xyz}) m is inside the absorbing "
                f"layer ({spec.kind}, absorbing.thickness = {spec.thickness:g} m at "
                f"{', '.join(faces)}): its record is damped by the layer; move it into the "
                "interior", RuntimeWarning, stacklevel=3)


def _boundary_edges(mesh: ExtrudedMesh) -> list[tuple[int, int, int]]:
    """(node a, node b, quad) of every section edge that belongs to one quad only."""
    count: dict[tuple[int, int], list[int]] = {}
    for q, quad in enumerate(mesh.section_quads):
        for k in range(4):
            a, b = int(quad[k]), int(quad[(k + 1) % 4])
            count.setdefault((min(a, b), max(a, b)), []).append(q)
    return [(a, b, qs[0]) for (a, b), qs in count.items() if len(qs) == 1]


def absorbing_geometry(
    mesh: ExtrudedMesh, spec: AbsorbingSpec, symmetry_x0: bool = False
) -> AbsorbingGeometry:
    """Depth profile of the damping layer and the dashpot face areas for ``mesh``."""
    faces = absorbing_faces(mesh, symmetry_x0)
    y = mesh.section_nodes[:, 0]
    z = mesh.section_nodes[:, 1]
    x = mesh.x_nodes
    L, p = spec.thickness, spec.power
    x0, x1 = x[0], x[-1]
    y0, y1 = y.min(), y.max()
    z0 = z.min()
    # depth into the layer normal to each absorbing face, as a fraction of L
    s_sec = np.zeros(mesh.n_section_nodes)
    s_x = np.zeros(mesh.n_x_nodes)
    if "x_min" in faces:
        s_x = np.maximum(s_x, np.clip((x0 + L - x) / L, 0.0, 1.0))
    if "x_max" in faces:
        s_x = np.maximum(s_x, np.clip((x - (x1 - L)) / L, 0.0, 1.0))
    if "y_min" in faces:
        s_sec = np.maximum(s_sec, np.clip((y0 + L - y) / L, 0.0, 1.0))
    if "y_max" in faces:
        s_sec = np.maximum(s_sec, np.clip((y - (y1 - L)) / L, 0.0, 1.0))
    if "z_min" in faces:
        s_sec = np.maximum(s_sec, np.clip((z0 + L - z) / L, 0.0, 1.0))
    profile = np.maximum(s_sec[:, None], s_x[None, :]) ** p

    # adjacency section node -> quads (for node values of per-quad wave speeds)
    node_quads = node_quad_table(mesh.section_quads, mesh.n_section_nodes)

    rows_node, rows_ix, rows_quad, rows_area, rows_normal = [], [], [], [], []
    if spec.dashpots:
        size = float(np.ptp(mesh.section_nodes, axis=0).max())
        tol = 1e-9 * max(size, 1.0)
        # int N_k dA of each quad node, the same shares as the lumped mass; abs() so that a
        # clockwise quad still gives its dashpots positive areas
        areas = np.abs(shape_integrals(mesh.section_nodes[mesh.section_quads]))
        for face, ix in (("x_min", 0), ("x_max", mesh.n_x_nodes - 1)):
            if face in faces:
                for q, quad in enumerate(mesh.section_quads):
                    for k in range(4):
                        rows_node.append(int(quad[k]))
                        rows_ix.append(ix)
                        rows_quad.append(q)
                        rows_area.append(areas[q, k])
                        rows_normal.append(0)
        edges = _boundary_edges(mesh)
        for face, coord, value, normal in (
            ("y_min", 0, y0, 1),
            ("y_max", 0, y1, 1),
            ("z_min", 1, z0, 2),
        ):
            if face not in faces:
                continue
            for a, b, q in edges:
                pa, pb = mesh.section_nodes[a], mesh.section_nodes[b]
                if abs(pa[coord] - value) < tol and abs(pb[coord] - value) < tol:
                    half = 0.5 * float(np.hypot(*(pa - pb)))
                    for n in (a, b):
                        rows_node.append(n)
                        rows_ix.append(-1)  # every x-node, with tributary length along x
                        rows_quad.append(q)
                        rows_area.append(half)
                        rows_normal.append(normal)
    return AbsorbingGeometry(
        profile=profile,
        node_quads=node_quads,
        dp_node=np.asarray(rows_node, dtype=np.int32),
        dp_ix=np.asarray(rows_ix, dtype=np.int32),
        dp_quad=np.asarray(rows_quad, dtype=np.int32),
        dp_area=np.asarray(rows_area, dtype=float),
        dp_normal=np.asarray(rows_normal, dtype=np.int32),
        faces=faces,
    )


def absorbing_damping(
    mesh: ExtrudedMesh,
    spec: AbsorbingSpec,
    geom: AbsorbingGeometry,
    mass: jnp.ndarray,
    rho_q: jnp.ndarray,
    cp_q: jnp.ndarray,
    cs_q: jnp.ndarray,
) -> jnp.ndarray:
    """Diagonal damping of the absorbing boundary, (3, n2, nxn) [N s/m]: the dashpots, plus the
    graded layer for ``kind = "damping"`` (a PML's terms are :mod:`vtts_jax.soil.boundary.pml`'s).

    ``mass`` (n2, nxn) lumped nodal mass [kg]; ``rho_q``, ``cp_q``, ``cs_q`` (nq,) per section
    quad [kg/m^3, m/s, m/s]. Differentiable in the material arrays.
    """
    dtype = mass.dtype
    out = jnp.zeros((3, mesh.n_section_nodes, mesh.n_x_nodes), dtype)
    if not spec.enabled:
        return out
    if spec.kind == "damping":
        c_ref = cs_q if spec.reference_speed == "cs" else cp_q
        d_max = spec.d_max_factor() * node_average(geom.node_quads, c_ref)  # (n2,) [1/s]
        d = d_max[:, None] * jnp.asarray(geom.profile, dtype)
        out = out + (d * mass)[None, :, :]
    if geom.dp_node.size == 0:
        return out
    normal_imp = (rho_q * cp_q)[geom.dp_quad] * geom.dp_area  # (rows,)
    shear_imp = (rho_q * cs_q)[geom.dp_quad] * geom.dp_area
    dx = mesh.dx
    wx = np.full(mesh.n_x_nodes, dx)
    wx[[0, -1]] = 0.5 * dx
    for comp in range(3):
        coef = jnp.where(geom.dp_normal == comp, normal_imp, shear_imp).astype(dtype)
        fixed = geom.dp_ix >= 0
        # x-face rows: one x-node
        if np.any(fixed):
            sel = np.flatnonzero(fixed)
            out = out.at[comp, geom.dp_node[sel], geom.dp_ix[sel]].add(coef[sel])
        if np.any(~fixed):
            sel = np.flatnonzero(~fixed)
            line = jax.ops.segment_sum(coef[sel], geom.dp_node[sel], mesh.n_section_nodes)
            out = out.at[comp].add(line[:, None] * jnp.asarray(wx, dtype)[None, :])
    return out
