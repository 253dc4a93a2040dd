"""The absorbing boundary of :mod:`vtts_jax.soil.boundary.absorbing` on the order-N extruded
spectral-element mesh (:class:`~vtts_jax.soil.fem.sem_extruded.ExtrudedSem`).

The same two mechanisms as the hex8 path, both as the diagonal damping ``C_d``
(3, n2N, nxn) [N s/m] of the explicit core (``SystemArrays.damping``), at the GLL nodes:

1. Graded mass-proportional damping ``c_j = d_max(j) (s_j / L)^p m_j`` (``kind = "damping"``
   only): the hex8 formula node by node, with s the largest depth normal to an absorbing face
   (by node coordinate), ``d_max = d_max_factor * c_ref`` and c_ref the mean of the reference
   speed over the section elements that hold the node (all (N+1)^2 nodes of an element count,
   as a hex8 quad's 4 corners do). ``m_j`` is the GLL lumped mass.

2. Lysmer--Kuhlemeyer dashpots ``rho Cp A_j`` (normal component) and ``rho Cs A_j``
   (tangential) with the tributary area ``A_j = int l_j dA`` by the GLL rule on the face, the
   same quadrature that makes the GLL mass diagonal:

   * x faces (x_min at the first x node, x_max at the last): per section node, the section
     weights ``sum_q w_a w_b det J2`` [m^2];
   * y / z faces: per GLL node of each section boundary edge (an edge of one section element
     only) whose two corners lie on the face, ``w_t |d(y, z)/d t|`` along the edge [m], times
     the x weight ``mx(ix) = sum_s w_c dx / 2`` [m] of every x node.

   Both are exact for the face area: det J2 of a straight-sided quad is of degree 1 in each
   reference coordinate and the edge's |d(y, z)/d t| is constant, within GLL's degree 2N - 1.

At N = 1 the GLL weights are the corner shares of a bilinear quad, so on rectangular section
quads this is the hex8 :func:`~vtts_jax.soil.boundary.absorbing.absorbing_damping` (the tests
compare them). With ``kind = "pml"`` only the dashpots are returned, as the hex8 path does;
the PML's own terms on GLL elements are not here.

Geometry is numpy at set-up; the coefficients are JAX in ``rho``, ``Cp``, ``Cs`` and the mass,
so they are differentiable in the materials.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from vtts_jax.soil.boundary.spec import AbsorbingSpec
from vtts_jax.soil.fem import gll
from vtts_jax.soil.fem.sem_extruded import ExtrudedSem, ExtrudedSemGeometry, geometry
from vtts_jax.soil.mesh.types import node_average, node_quad_table

#: the absorbing faces on the section boundary: (name, coordinate axis (0 = y, 1 = z), which
#: extreme, normal field component)
_SIDE_FACES = (("y_min", 0, "min", 1), ("y_max", 0, "max", 1), ("z_min", 1, "min", 2))
_ALL_FACES = ("x_min", "x_max", "y_min", "y_max", "z_min")


@dataclass(frozen=True)
class SemAbsorbingGeometry:
    """Static (numpy) geometry of the layer and the dashpot faces of one order-N mesh.

    Attributes:
        profile: (n2N, nxn) ``(s / L)^p``, 0 outside the layer.
        node_elements: (n2N, kmax) int32, the section elements holding each section node,
            -1 padded (for node averages of per-element wave speeds).
        dp_node, dp_ix, dp_elem, dp_area, dp_normal, dp_face: the dashpot contributions, one
            row each: section node; x node (or -1 on a y / z face: every x node, times ``mx``);
            section element (its rho, Cp, Cs); the weight, [m^2] on an x face and [m] on a
            y / z face; the field component normal to the face (0, 1, 2); the index of the
            face in ``faces``.
        mx: (nxn,) x weight ``sum_s w_c dx / 2`` of each x node [m].
        faces: the absorbing faces, as :func:`~vtts_jax.soil.boundary.absorbing.
            absorbing_faces` names them.
    """

    profile: np.ndarray
    node_elements: np.ndarray
    dp_node: np.ndarray
    dp_ix: np.ndarray
    dp_elem: np.ndarray
    dp_area: np.ndarray
    dp_normal: np.ndarray
    dp_face: np.ndarray
    mx: np.ndarray
    faces: tuple[str, ...]


def layer_profile(sem: ExtrudedSem, spec: AbsorbingSpec, faces: tuple[str, ...]) -> np.ndarray:
    """(n2N, nxn) ``(s / L)^p`` of the graded layer: s the largest of the depths [m] of the
    node normal to each absorbing face, clipped to [0, L] (the hex8 formula, by coordinate)."""
    y, z = sem.section_nodes[:, 0], sem.section_nodes[:, 1]
    x = sem.x_nodes
    L = spec.thickness
    s_sec = np.zeros(sem.n_section_nodes)
    s_x = np.zeros(sem.n_x_nodes)
    if "x_min" in faces:
        s_x = np.maximum(s_x, np.clip((x[0] + L - x) / L, 0.0, 1.0))
    if "x_max" in faces:
        s_x = np.maximum(s_x, np.clip((x - (x[-1] - L)) / L, 0.0, 1.0))
    if "y_min" in faces:
        s_sec = np.maximum(s_sec, np.clip((y.min() + L - y) / L, 0.0, 1.0))
    if "y_max" in faces:
        s_sec = np.maximum(s_sec, np.clip((y - (y.max() - L)) / L, 0.0, 1.0))
    if "z_min" in faces:
        s_sec = np.maximum(s_sec, np.clip((z.min() + L - z) / L, 0.0, 1.0))
    return np.maximum(s_sec[:, None], s_x[None, :]) ** spec.power


def x_weights(sem: ExtrudedSem) -> np.ndarray:
    """(nxn,) ``mx(ix) = sum_s w_c dx / 2`` [m]: the GLL line weight of each x node (a slab end
    shared by two slabs gets both halves), summing to the model length."""
    n = sem.order
    _, w = gll.nodes_weights(n)
    mx = np.zeros(sem.n_x_nodes)
    for s in range(sem.n_slabs):
        mx[s * n : s * n + n + 1] += w * (0.5 * sem.dx)
    return mx


def _edge_local(n: int, k: int) -> tuple[np.ndarray, np.ndarray, int]:
    """(a (N+1,), b (N+1,), axis) of the GLL nodes of a section element's edge k, from its
    corner k to corner k + 1 (corners at local (0,0), (N,0), (N,N), (0,N)); ``axis`` is the
    reference direction along the edge (0: a varies, 1: b varies)."""
    t = np.arange(n + 1)
    full, zero, rev = np.full(n + 1, n), np.zeros(n + 1, int), t[::-1]
    return ((t, zero, 0), (full, t, 1), (rev, full, 0), (zero, rev, 1))[k]


def _corner_ids(sem: ExtrudedSem) -> np.ndarray:
    """(nq, 4) section node of each element's corners at local (0,0), (N,0), (N,N), (0,N)."""
    el, n = sem.section_elements, sem.order
    return np.stack([el[:, 0, 0], el[:, n, 0], el[:, n, n], el[:, 0, n]], axis=1)


def boundary_edges(sem: ExtrudedSem) -> list[tuple[int, int]]:
    """(section element, local edge k) of every section edge that belongs to one element only
    (edges are matched by their two corner nodes, which the numbering shares)."""
    corners = _corner_ids(sem)
    count: dict[tuple[int, int], list[tuple[int, int]]] = {}
    for q, c in enumerate(corners):
        for k in range(4):
            a, b = int(c[k]), int(c[(k + 1) % 4])
            count.setdefault((min(a, b), max(a, b)), []).append((q, k))
    return [qk[0] for qk in count.values() if len(qk) == 1]


def _x_face_rows(sem: ExtrudedSem, geom: ExtrudedSemGeometry, ix: int) -> dict[str, np.ndarray]:
    """Dashpot rows of an x face at x node ``ix``: every section GLL node of every element with
    its weight ``w_a w_b det J2`` [m^2] (det J2 > 0: ``geometry`` refuses the rest)."""
    nq, p = sem.n_section_elements, sem.order + 1
    _, w = gll.nodes_weights(sem.order)
    w2det = geom.det * (w[:, None] * w[None, :])[None]  # (q, a, b) [m^2]
    return {
        "node": sem.section_elements.reshape(-1),
        "ix": np.full(nq * p * p, ix),
        "elem": np.repeat(np.arange(nq), p * p),
        "area": w2det.reshape(-1),
        "normal": np.zeros(nq * p * p, int),
    }


def _side_face_rows(sem: ExtrudedSem, geom: ExtrudedSemGeometry, axis: int, value: float,
                    normal: int, edges: list[tuple[int, int]], tol: float
                    ) -> dict[str, np.ndarray]:
    """Dashpot rows of the y / z face ``coordinate[axis] = value`` [m]: the GLL nodes of each
    boundary edge whose two corners lie on it, weight ``w_t |d(y, z)/d t|`` [m] (the x weight
    is applied per x node later)."""
    n = sem.order
    _, w = gll.nodes_weights(n)
    corners = _corner_ids(sem)
    yz = sem.section_nodes
    rows: dict[str, list] = {"node": [], "elem": [], "area": []}
    for q, k in edges:
        ends = yz[[corners[q, k], corners[q, (k + 1) % 4]], axis]
        if np.all(np.abs(ends - value) < tol):
            a, b, ref = _edge_local(n, k)
            tangent = geom.jac[q, a, b, :, ref]  # (N+1, 2) d(y, z)/d t [m]
            rows["node"].append(sem.section_elements[q, a, b])
            rows["elem"].append(np.full(n + 1, q))
            rows["area"].append(w * np.linalg.norm(tangent, axis=1))
    out = {key: np.concatenate(v) if v else np.zeros(0) for key, v in rows.items()}
    out["ix"] = np.full(out["node"].size, -1)
    out["normal"] = np.full(out["node"].size, normal)
    return out


def sem_absorbing_geometry(sem: ExtrudedSem, spec: AbsorbingSpec, faces: tuple[str, ...],
                           geom: ExtrudedSemGeometry | None = None) -> SemAbsorbingGeometry:
    """Depth profile, node -> element adjacency and dashpot weights of ``sem``'s absorbing
    ``faces`` (a tuple of "x_min", "x_max", "y_min", "y_max", "z_min": the caller leaves out a
    symmetry plane, as :func:`~vtts_jax.soil.boundary.absorbing.absorbing_faces` does)."""
    unknown = set(faces) - set(_ALL_FACES)
    if unknown:
        raise ValueError(f"unknown absorbing faces {sorted(unknown)}; faces are {_ALL_FACES}")
    faces = tuple(faces)
    geom = geometry(sem) if geom is None else geom
    nq = sem.n_section_elements
    node_elements = node_quad_table(sem.section_elements.reshape(nq, -1), sem.n_section_nodes)
    blocks: list[tuple[int, dict[str, np.ndarray]]] = []
    if spec.dashpots:
        for face, ix in (("x_min", 0), ("x_max", sem.n_x_nodes - 1)):
            if face in faces:
                blocks.append((faces.index(face), _x_face_rows(sem, geom, ix)))
        yz = sem.section_nodes
        tol = 1e-9 * max(float(np.ptp(yz, axis=0).max()), 1.0)
        edges = boundary_edges(sem)
        for face, axis, side, normal in _SIDE_FACES:
            if face in faces:
                value = yz[:, axis].min() if side == "min" else yz[:, axis].max()
                rows = _side_face_rows(sem, geom, axis, value, normal, edges, tol)
                blocks.append((faces.index(face), rows))

    def column(key, dtype):
        parts = [b[key] for _, b in blocks]
        return np.concatenate(parts).astype(dtype) if parts else np.zeros(0, dtype)

    face_idx = [np.full(b["node"].size, i) for i, b in blocks]
    return SemAbsorbingGeometry(
        profile=layer_profile(sem, spec, faces),
        node_elements=node_elements,
        dp_node=column("node", np.int32),
        dp_ix=column("ix", np.int32),
        dp_elem=column("elem", np.int32),
        dp_area=column("area", np.float64),
        dp_normal=column("normal", np.int32),
        dp_face=(np.concatenate(face_idx) if face_idx else np.zeros(0)).astype(np.int32),
        mx=x_weights(sem),
        faces=faces,
    )


def sem_dashpot_damping(sem: ExtrudedSem, geom: SemAbsorbingGeometry, rho_q, cp_q, cs_q,
                        dtype=None) -> jax.Array:
    """Lysmer dashpots alone, (3, n2N, nxn) [N s/m]: ``rho Cp A`` on the component normal to
    each face and ``rho Cs A`` on the two tangential ones, A the GLL tributary area [m^2].

    ``rho_q``, ``cp_q``, ``cs_q`` (nq,) per section element [kg/m^3, m/s, m/s]; ``dtype``
    defaults to theirs. Differentiable in them.
    """
    dtype = jnp.result_type(rho_q, cp_q, cs_q) if dtype is None else dtype
    out = jnp.zeros(sem.field_shape, dtype)
    if geom.dp_node.size == 0:
        return out
    rho_q, cp_q, cs_q = (jnp.asarray(a).astype(dtype) for a in (rho_q, cp_q, cs_q))
    area = jnp.asarray(geom.dp_area, dtype)
    normal_imp = (rho_q * cp_q)[geom.dp_elem] * area  # (rows,)
    shear_imp = (rho_q * cs_q)[geom.dp_elem] * area
    on_x = np.flatnonzero(geom.dp_ix >= 0)  # one x node each
    on_side = np.flatnonzero(geom.dp_ix < 0)  # every x node, times mx
    mx = jnp.asarray(geom.mx, dtype)
    for comp in range(3):
        coef = jnp.where(geom.dp_normal == comp, normal_imp, shear_imp)
        if on_x.size:
            out = out.at[comp, geom.dp_node[on_x], geom.dp_ix[on_x]].add(coef[on_x])
        if on_side.size:
            line = jax.ops.segment_sum(coef[on_side], geom.dp_node[on_side],
                                       num_segments=sem.n_section_nodes)
            out = out.at[comp].add(line[:, None] * mx[None, :])
    return out


def sem_layer_damping(spec: AbsorbingSpec, geom: SemAbsorbingGeometry, mass, cp_q, cs_q
                      ) -> jax.Array:
    """Graded mass-proportional damping alone, (n2N, nxn) [N s/m] (the same for the three
    components): ``d_max (s/L)^p m`` with ``d_max = d_max_factor * c_ref`` [1/s], c_ref the node
    average of the reference speed (``spec.reference_speed``) [m/s]; ``mass`` (n2N, nxn) [kg]."""
    mass = jnp.asarray(mass)
    c_ref = cs_q if spec.reference_speed == "cs" else cp_q
    c_node = node_average(geom.node_elements, jnp.asarray(c_ref).astype(mass.dtype))  # (n2N,)
    d_max = spec.d_max_factor() * c_node
    return d_max[:, None] * jnp.asarray(geom.profile, mass.dtype) * mass


def sem_absorbing_damping(sem: ExtrudedSem, spec: AbsorbingSpec, geom: SemAbsorbingGeometry,
                          mass, rho_q, cp_q, cs_q) -> jax.Array:
    """Diagonal damping of the absorbing boundary on the order-N mesh, (3, n2N, nxn) [N s/m]:
    the dashpots, plus the graded layer for ``kind = "damping"`` (for ``kind = "pml"`` the
    dashpots only, as the hex8 path; zero when ``spec.enabled`` is False).

    ``mass`` (n2N, nxn) GLL lumped mass [kg] (``sem_extruded.lumped_mass``); ``rho_q``,
    ``cp_q``, ``cs_q`` (nq,) per section element [kg/m^3, m/s, m/s]. Pure JAX in these (so
    differentiable), static numpy geometry ``geom`` from :func:`sem_absorbing_geometry`.
    """
    mass = jnp.asarray(mass)
    dtype = mass.dtype
    out = jnp.zeros(sem.field_shape, dtype)
    if not spec.enabled:
        return out
    if spec.kind == "damping":
        out = out + sem_layer_damping(spec, geom, mass, cp_q, cs_q)[None]
    return out + sem_dashpot_damping(sem, geom, rho_q, cp_q, cs_q, dtype)


__all__ = [
    "SemAbsorbingGeometry",
    "boundary_edges",
    "layer_profile",
    "sem_absorbing_damping",
    "sem_absorbing_geometry",
    "sem_dashpot_damping",
    "sem_layer_damping",
    "x_weights",
]
