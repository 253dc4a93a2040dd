"""The PML's layout: its settings, which elements it covers and how deep, its strength.

:func:`pml_geometry` (numpy, at set-up) groups the elements with a non-zero stretching by which
directions stretch (x-end slabs: only x; side layer: y; bottom: z; edges and corners: two or
three), with each group's depth profiles; :func:`pml_strength` is the largest per-element
stretching strength, which the set-up holds below :data:`STABLE_STRENGTH`. The arrays and the
step's terms are in :mod:`vtts_jax.soil.boundary.pml` (derivation: docs/soil_pml.md).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from vtts_jax.soil.fem import hex8
from vtts_jax.soil.mesh.quad import edge_lengths
from vtts_jax.soil.mesh.types import ExtrudedMesh, node_quad_table

DIRS = ("x", "y", "z")
_AX = {"x": 0, "y": 1, "z": 2}


def third_direction(m: str, n: str) -> str:
    return next(d for d in DIRS if d not in (m, n))


def split_block_parts(coords: np.ndarray, dx: float) -> dict[str, np.ndarray]:
    """lam- and mu-parts of the derivative-direction blocks K^{jl} (2x2x2 Gauss) [m].

    Returns ``lam`` and ``mu``, each (ns, 3, 3, 24, 24): ``K^{jl} = lam * lam[:, j, l] + mu *
    mu[:, j, l]`` with ``K^{jl}_{(a,i),(b,k)} = int dN_a/dx_j C_ijkl dN_b/dx_l dV``,
    ``C_ijkl = lam d_ij d_kl + mu (d_ik d_jl + d_il d_jk)``. Their sum over (j, l) is the fully
    integrated element stiffness.
    """
    b, _, wdet = hex8.gauss_b_matrices(coords, dx)
    # physical gradients of the 8 shape functions from the B matrix rows xx, yy, zz
    grad = np.stack([b[:, :, 0, 0::3], b[:, :, 1, 1::3], b[:, :, 2, 2::3]], axis=2)  # (ns,g,3,8)
    ns = coords.shape[0]
    # h[q, j, l, a, b] = sum_g w_g dN_a/dx_j dN_b/dx_l
    h = np.einsum("qgja,qglb,qg->qjlab", grad, grad, wdet)
    lam = np.zeros((ns, 3, 3, 8, 3, 8, 3))
    mu = np.zeros((ns, 3, 3, 8, 3, 8, 3))
    for j in range(3):
        for ll in range(3):
            # lam d_ij d_kl: row component i = j, column component k = l
            lam[:, j, ll, :, j, :, ll] += h[:, j, ll]
            # mu d_ik d_jl: j = l, i = k
            if j == ll:
                for i in range(3):
                    mu[:, j, ll, :, i, :, i] += h[:, j, ll]
            # mu d_il d_jk: i = l, k = j
            mu[:, j, ll, :, ll, :, j] += h[:, j, ll]
    return {"lam": lam.reshape(ns, 3, 3, 24, 24), "mu": mu.reshape(ns, 3, 3, 24, 24)}


@dataclass(frozen=True)
class PMLSpec:
    """PML settings (the ``[absorbing]`` keys ``thickness``, ``pml_*``; their defaults are
    :class:`~vtts_jax.soil.boundary.spec.AbsorbingSpec`'s, whose ``pml_spec()`` builds this).

    Attributes:
        thickness: layer thickness L [m].
        reflection: theoretical normal-incidence reflection R of the continuous layer (rigid
            back): ``d_0 = (n + 1) Cp ln(1/R) / (2 L)`` [1/s].
        power: grading power n of ``d(s) = d_0 (s/L)^n``.
        alpha_hz: CFS frequency f_a [Hz]; ``alpha = 2 pi f_a`` [1/s] (0: classical PML).
        stiffness_xi: damping ratio xi_h of the stabilising Rayleigh ``beta K`` in the PML
            elements at each element's grid frequency ``omega_h = 2 Cp / h`` (h its smallest
            edge): ``beta_e = 2 xi_h (s/L)^q / omega_h`` [s] (0: none). docs/soil_pml.md.
        stiffness_power: grading power q of beta over the depth s (0: constant in the layer).
    """

    thickness: float
    reflection: float
    power: float
    alpha_hz: float
    stiffness_xi: float
    stiffness_power: float

    @property
    def alpha(self) -> float:
        return 2.0 * math.pi * self.alpha_hz

    def d0_factor(self) -> float:
        """``(n + 1) ln(1/R) / (2 L)`` [1/m]: d_0 = this times Cp [1/s]."""
        return (self.power + 1.0) * math.log(1.0 / self.reflection) / (2.0 * self.thickness)


@dataclass(frozen=True)
class PMLGroup:
    """Elements (quads x slabs) with the same non-zero stretching directions ``active``."""

    active: tuple[str, ...]
    quads: np.ndarray  # (nq_g,) int32
    slabs: np.ndarray  # (ns_g,) int32 x-slab indices (both x ends in one group)
    prof_x: np.ndarray  # (ns_g,) (s/L)^n at slab centres
    prof_y: np.ndarray  # (nq_g,) at quad centroids
    prof_z: np.ndarray  # (nq_g,)
    blocks: tuple[str, ...]  # names of the quad matrices needed: "T_x", "xx", ...
    parts: dict  # name -> (lam (ns, 24, 24), mu (ns, 24, 24)) per shape
    shape_id: np.ndarray  # (nq_g,) shape index per quad
    nodes: np.ndarray  # (nn_g,) section nodes touched (sorted)
    local: np.ndarray  # (nq_g, 4) local index into nodes
    beta_prof: np.ndarray  # (nq_g, ns_g) (s/L)^q, s the largest depth of the element centre
    h: np.ndarray  # (nq_g,) smallest edge of each element (quad edges and dx) [m]
    # positions of ``nodes`` in the rows of U2 (groups with two or more active directions)
    u2_local: np.ndarray | None = None

    @property
    def n_elements(self) -> int:
        return int(self.quads.size * self.slabs.size)


@dataclass(frozen=True)
class PMLGeometry:
    """Static (numpy) PML layout of one mesh."""

    faces: tuple[str, ...]
    groups: tuple[PMLGroup, ...]
    node_px: np.ndarray  # (nxn,) (s/L)^n at x-planes
    node_py: np.ndarray  # (n2,)
    node_pz: np.ndarray  # (n2,)
    node_quads: np.ndarray  # (n2, kmax) adjacent quads, -1 padded
    el_px: np.ndarray  # (nx,) (s/L)^n at slab centres
    el_py: np.ndarray  # (nq,) at quad centroids
    el_pz: np.ndarray  # (nq,)
    order: int  # 1, 2 or 3: how many nodal memory fields (U1, U2, U3) are needed
    n_pml_elements: int
    # section quads touching an outer side or bottom face (the host soil); empty without one
    host_quads: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int32))
    # section-node rows (sorted) on which U2, U3 are kept (U1 is a full field)
    memory_rows: tuple = ()


def layer_depth(coord: np.ndarray, lo: float | None, hi: float | None, L: float) -> np.ndarray:
    """Depth into the layers of thickness ``L`` [m] at the faces ``lo`` and ``hi`` (None: no
    layer there), over L, clipped to [0, 1]."""
    s = np.zeros_like(coord, dtype=float)
    if lo is not None:
        s = np.maximum(s, np.clip((lo + L - coord) / L, 0.0, 1.0))
    if hi is not None:
        s = np.maximum(s, np.clip((coord - (hi - L)) / L, 0.0, 1.0))
    return s


def layer_quads(groups, n_quads: int) -> np.ndarray:
    """(n_quads,) bool: the section elements of any of the PML's element ``groups`` (hex8's or
    order N's: each with its ``quads``)."""
    out = np.zeros(n_quads, bool)
    for g in groups:
        out[g.quads] = True
    return out


def slab_runs(slabs: np.ndarray) -> tuple[tuple[int, int, int], ...]:
    """Contiguous runs of the sorted slab indices ``slabs``: (first slab, end slab, offset of
    the run's first slab in ``slabs``)."""
    cut = np.flatnonzero(np.diff(slabs) != 1) + 1
    starts = np.concatenate([[0], cut])
    ends = np.concatenate([cut, [slabs.size]])
    return tuple((int(slabs[a]), int(slabs[b - 1]) + 1, int(a))
                 for a, b in zip(starts, ends, strict=True))


def face_bounds(x: np.ndarray, y: np.ndarray, z: np.ndarray, faces: tuple[str, ...]) -> tuple:
    """(x_min, x_max, y_min, y_max, z_min) [m] of the node coordinates for the absorbing
    ``faces`` that carry a layer, None for the others."""
    return (x.min() if "x_min" in faces else None, x.max() if "x_max" in faces else None,
            y.min() if "y_min" in faces else None, y.max() if "y_max" in faces else None,
            z.min() if "z_min" in faces else None)


def nodal_memory_rows(cnt: np.ndarray, group_nodes: list[tuple[int, np.ndarray]],
                      order: int) -> tuple:
    """The section-node rows (sorted) that keep U2 and U3: where two (three) d's are non-zero
    together in some x plane (``cnt`` (n2, nxn): how many at each node) and the nodes of the
    groups with that many stretched directions (``group_nodes``: (count, section nodes)); U3's
    rows are within U2's. As many as ``order - 1`` (the nodal memory fields beyond U1)."""
    rows_k = []
    for k in (2, 3):
        rows = [np.flatnonzero((cnt >= k).any(axis=1))]
        rows += [nodes for n_act, nodes in group_nodes if n_act >= k]
        rows_k.append(np.unique(np.concatenate(rows)).astype(np.int32))
    rows_k[0] = np.union1d(rows_k[0], rows_k[1]).astype(np.int32)
    return tuple(rows_k[: max(order - 1, 0)])


def host_quads(section_nodes: np.ndarray, quads: np.ndarray, ylo, yhi, zlo) -> np.ndarray:
    """(k,) int32: the section quads (or elements, corners ``quads`` (nq, 4)) that touch an
    outer side face (y = ylo, y = yhi) or the bottom (z = zlo) of the absorbing layer (None:
    not absorbing): the host soil, whose largest Cp caps d_0 in stiffer inclusions."""
    y, z = section_nodes[:, 0], section_nodes[:, 1]
    tol = 1e-9 * max(float(np.ptp(section_nodes, axis=0).max()), 1.0)
    on_face = np.zeros(section_nodes.shape[0], bool)
    for lim in (ylo, yhi):
        if lim is not None:
            on_face |= np.abs(y - lim) < tol
    if zlo is not None:
        on_face |= np.abs(z - zlo) < tol
    return np.flatnonzero(on_face[quads].any(axis=1)).astype(np.int32)


def pml_geometry(mesh: ExtrudedMesh, spec: PMLSpec, faces: tuple[str, ...]) -> PMLGeometry:
    """Group the PML elements of ``mesh`` for the absorbing ``faces`` (see absorbing_faces)."""
    L, n = spec.thickness, spec.power
    y = mesh.section_nodes[:, 0]
    z = mesh.section_nodes[:, 1]
    x = mesh.x_nodes
    xlo, xhi, ylo, yhi, zlo = face_bounds(x, y, z, faces)
    node_px = layer_depth(x, xlo, xhi, L) ** n
    node_py = layer_depth(y, ylo, yhi, L) ** n
    node_pz = layer_depth(z, zlo, None, L) ** n
    xc = 0.5 * (x[:-1] + x[1:])
    cen = mesh.section_nodes[mesh.section_quads].mean(axis=1)  # (nq, 2)
    el_px = layer_depth(xc, xlo, xhi, L) ** n
    el_py = layer_depth(cen[:, 0], ylo, yhi, L) ** n
    el_pz = layer_depth(cen[:, 1], zlo, None, L) ** n
    # depth of the element centre into the layer (largest over the faces) for the beta K grading
    sx_el = layer_depth(xc, xlo, xhi, L)
    sq_el = np.maximum(layer_depth(cen[:, 0], ylo, yhi, L), layer_depth(cen[:, 1], zlo, None, L))
    corners = mesh.section_nodes[mesh.section_quads]
    edge = edge_lengths(corners).min(axis=1)
    h_q = np.minimum(edge, mesh.dx)

    coords = hex8.quad_coordinates(mesh)
    rep, shape_id_all = hex8.unique_shapes(mesh)
    quads_all = np.asarray(mesh.section_quads)
    slab_x = np.flatnonzero(el_px > 0)
    slab_in = np.flatnonzero(el_px == 0)
    qy, qz = el_py > 0, el_pz > 0
    quad_classes = {
        (): np.flatnonzero(~qy & ~qz),
        ("y",): np.flatnonzero(qy & ~qz),
        ("z",): np.flatnonzero(~qy & qz),
        ("y", "z"): np.flatnonzero(qy & qz),
    }
    groups = []
    order = 0
    for qact, qsel in quad_classes.items():
        if qsel.size == 0:
            continue
        for in_x, slabs_all in ((False, slab_in), (True, slab_x)):
            act = (("x",) if in_x else ()) + qact
            if not act or slabs_all.size == 0:
                continue
            order = max(order, len(act))
            blocks = {f"T_{m}" for m in act} | {f"{m}{m}" for m in act}
            if spec.stiffness_xi > 0:
                blocks.add("K")
            for i, m in enumerate(act):
                for nn in act[i + 1:]:
                    o = third_direction(m, nn)
                    blocks.add(f"{o}{o}")
            blocks = tuple(sorted(blocks))
            used = np.unique(shape_id_all[qsel])
            remap = np.full(rep.size, -1, np.int64)
            remap[used] = np.arange(used.size)
            sp = split_block_parts(coords[rep[used]], mesh.dx)
            parts = {}
            for name in blocks:
                if name.startswith("T_"):
                    m = _AX[name[2]]
                    keep = [a for a in range(3) if a != m]
                    pl = sum(sp["lam"][:, j, ll] for j in keep for ll in keep)
                    pm = sum(sp["mu"][:, j, ll] for j in keep for ll in keep)
                elif name == "K":
                    pl, pm = sp["lam"].sum(axis=(1, 2)), sp["mu"].sum(axis=(1, 2))
                else:
                    a = _AX[name[0]]
                    pl, pm = sp["lam"][:, a, a], sp["mu"][:, a, a]
                parts[name] = (pl, pm)
            nodes, inv = np.unique(quads_all[qsel], return_inverse=True)
            # one group for both x ends (their quads and matrices are the same): each matrix is
            # read once per step for 10 slabs instead of twice for 5 (the per-quad products are
            # bandwidth-bound; docs/soil_pml.md, "Layout of the PML step")
            run = slabs_all
            groups.append(PMLGroup(
                active=act,
                quads=qsel.astype(np.int32),
                slabs=run.astype(np.int32),
                prof_x=el_px[run] if in_x else np.zeros(run.size),
                prof_y=el_py[qsel],
                prof_z=el_pz[qsel],
                blocks=blocks,
                parts=parts,
                shape_id=remap[shape_id_all[qsel]].astype(np.int32),
                nodes=nodes.astype(np.int32),
                local=inv.reshape(-1, 4).astype(np.int32),
                beta_prof=np.maximum(sq_el[qsel][:, None], sx_el[run][None, :])
                ** spec.stiffness_power,
                h=h_q[qsel],
            ))
    # nodal order: how many d's are non-zero together at a node
    cnt = (
        (node_px[None, :] > 0).astype(int)
        + (node_py[:, None] > 0).astype(int)
        + (node_pz[:, None] > 0).astype(int)
    )
    order = max(order, int(cnt.max()) if cnt.size else 0)
    # U2 (U3) are needed only where two (three) d's are non-zero together: the nodes of the
    # groups with that many active directions and the section nodes where the nodal count
    # reaches it in some plane. Kept on those section-node rows only (all planes): the full
    # fields cost two full-field passes per step each (docs/soil_pml.md, "Layout of the PML step")
    memory_rows = nodal_memory_rows(cnt, [(len(g.active), g.nodes) for g in groups], order)
    groups = [
        dataclasses.replace(g, u2_local=np.searchsorted(memory_rows[0], g.nodes).astype(np.int32))
        if len(g.active) >= 2 else g
        for g in groups
    ]

    node_quads = node_quad_table(quads_all, mesh.n_section_nodes)
    return PMLGeometry(
        faces=tuple(faces),
        groups=tuple(groups),
        node_px=node_px,
        node_py=node_py,
        node_pz=node_pz,
        node_quads=node_quads,
        el_px=el_px,
        el_py=el_py,
        el_pz=el_pz,
        order=order,
        n_pml_elements=int(sum(g.n_elements for g in groups)),
        host_quads=host_quads(mesh.section_nodes, quads_all, ylo, yhi, zlo),
        memory_rows=memory_rows,
    )


#: Largest per-element stretching strength ``d_e h_e / Cp_e`` measured stable (noise-seeded
#: 30,000-step runs of a 14 m quarter box, nu = 1/3, with a 5 m layer on a corner, CFS alpha and
#: beta K; docs/soil_pml.md, "Stability constants"): 1.12 and 1.29 decayed, 1.41 and 1.68 grew.
#: Above it :class:`SoilSolver` refuses the layer; the default layer of 1 m elements is at 0.85.
STABLE_STRENGTH = 1.3


def pml_strength(mesh: ExtrudedMesh, spec: PMLSpec, geom: PMLGeometry) -> float:
    """Largest ``d_e h_e / Cp_e`` over the PML elements (dimensionless; d_0 is proportional to
    Cp, so this is geometric): d_e the largest stretching at the element centre [1/s], h_e the
    element's largest edge [m]. ``(n + 1) ln(1/R) / (2 L) * max(h_e (s_e/L)^n)``."""
    corners = mesh.section_nodes[mesh.section_quads]
    edge = edge_lengths(corners).max(axis=1)
    h_q = np.maximum(edge, mesh.dx)
    worst = 0.0
    for g in geom.groups:
        prof = np.zeros((g.quads.size, g.slabs.size))
        if "x" in g.active:
            prof = np.maximum(prof, g.prof_x[None, :])
        if "y" in g.active:
            prof = np.maximum(prof, g.prof_y[:, None])
        if "z" in g.active:
            prof = np.maximum(prof, g.prof_z[:, None])
        worst = max(worst, float((h_q[g.quads][:, None] * prof).max()))
    return spec.d0_factor() * worst


def min_stable_reflection(mesh: ExtrudedMesh, spec: PMLSpec, geom: PMLGeometry) -> float:
    """The smallest ``reflection`` R whose :func:`pml_strength` is within STABLE_STRENGTH."""
    per_log = pml_strength(mesh, spec, geom) / math.log(1.0 / spec.reflection)
    return math.exp(-STABLE_STRENGTH / per_log) if per_log > 0 else 0.0
