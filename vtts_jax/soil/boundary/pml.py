"""Unsplit complex-frequency-shifted PML for the explicit displacement-based hex8 model.

Derivation and sources: docs/soil_pml.md. Summary (e^{iwt}, p = i w, CFS stretching
``s_j = 1 + d_j / (alpha + p)``, ``S = s_x s_y s_z``):

    p^2 rho S u_i = d/dx_j [ C_ijkl (S / (s_j s_l)) du_k/dx_l ]

so the element stiffness splits by derivative-direction pair, ``K_e = sum_jl K^{jl}`` (2x2x2
Gauss), each block filtered by ``F_jl = S / (s_j s_l)``. With G = 1/(alpha + p) and the nodal
memory fields ``U1 = G u``, ``U2 = G U1``, ``U3 = G U2`` (d-independent, so they are nodal even
though d is constant per element), and per-element memory ``psi_j = G_j z_j``,
``G_j = 1/(alpha + d_j + p)``, ``z_j = (1 + d_m G)(1 + d_n G) u``, the PML adds per element

    f_e = sum_m d_m K^{T_m} U1 + sum_{m<n} d_m d_n K^{oo} U2 - sum_j d_j K^{jj} psi_j

(K^{T_m} = the blocks with derivatives transverse to m, o = the third direction of (m, n)), and
per node the mass-side terms of ``p^2 m S u``:

    m [u'' + e1 u' + (e2 - alpha e1) u + (alpha^2 e1 - 2 alpha e2 + e3) U1
       + (alpha^2 e2 - 2 alpha e3) U2 + alpha^2 e3 U3],   e1 = sum d, e2 = sum_{i<j} d_i d_j,
                                                          e3 = d_x d_y d_z (nodal d).

Where every d is zero all of it vanishes and the interior operator is unchanged. Only elements
with a non-zero d get the correction; they are grouped by which d's are non-zero (x-end slabs:
only d_x; side layer: d_y; bottom: d_z; edges and corners: two or three), so each group carries
only the blocks and memory variables it needs, in the operator's (nq, 24, n_slabs) layout.

Geometry is numpy at setup; the coefficients are JAX functions of the material table
(d_0 = (n + 1) Cp ln(1/R) / (2 L) from each element's Cp), so gradients flow through them.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

from vtts_jax.soil.boundary.base import AbstractBoundary
from vtts_jax.soil.fem import hex8
from vtts_jax.soil.mesh.quad import edge_lengths
from vtts_jax.soil.mesh.types import ExtrudedMesh, node_average, node_quad_table

DIRS = ("x", "y", "z")
_AX = {"x": 0, "y": 1, "z": 2}


def _third(m: str, n: str) -> str:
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


def _depth(coord: np.ndarray, lo: float | None, hi: float | None, L: float) -> np.ndarray:
    s = np.zeros_like(coord, dtype=float)
    if lo is not None:
        s = np.maximum(s, np.clip((lo + L - coord) / L, 0.0, 1.0))
    if hi is not None:
        s = np.maximum(s, np.clip((coord - (hi - L)) / L, 0.0, 1.0))
    return s


def pml_geometry(mesh: ExtrudedMesh, spec: PMLSpec, faces: tuple[str, ...]) -> PMLGeometry:
    """Group the PML elements of ``mesh`` for the absorbing ``faces`` (see absorbing_faces)."""
    L, n = spec.thickness, spec.power
    y = mesh.section_nodes[:, 0]
    z = mesh.section_nodes[:, 1]
    x = mesh.x_nodes
    xlo = x[0] if "x_min" in faces else None
    xhi = x[-1] if "x_max" in faces else None
    ylo = y.min() if "y_min" in faces else None
    yhi = y.max() if "y_max" in faces else None
    zlo = z.min() if "z_min" in faces else None
    node_px = _depth(x, xlo, xhi, L) ** n
    node_py = _depth(y, ylo, yhi, L) ** n
    node_pz = _depth(z, zlo, None, L) ** n
    xc = 0.5 * (x[:-1] + x[1:])
    cen = mesh.section_nodes[mesh.section_quads].mean(axis=1)  # (nq, 2)
    el_px = _depth(xc, xlo, xhi, L) ** n
    el_py = _depth(cen[:, 0], ylo, yhi, L) ** n
    el_pz = _depth(cen[:, 1], zlo, None, L) ** n
    # depth of the element centre into the layer (largest over the faces) for the beta K grading
    sx_el = _depth(xc, xlo, xhi, L)
    sq_el = np.maximum(_depth(cen[:, 0], ylo, yhi, L), _depth(cen[:, 1], zlo, None, L))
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
                    o = _third(m, nn)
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
    memory_rows = []
    for k in (2, 3):
        rows = [np.flatnonzero((cnt >= k).any(axis=1))]
        rows += [g.nodes for g in groups if len(g.active) >= k]
        memory_rows.append(np.unique(np.concatenate(rows)).astype(np.int32))
    memory_rows[0] = np.union1d(memory_rows[0], memory_rows[1]).astype(np.int32)
    groups = [
        dataclasses.replace(g, u2_local=np.searchsorted(memory_rows[0], g.nodes).astype(np.int32))
        if len(g.active) >= 2 else g
        for g in groups
    ]

    node_quads = node_quad_table(quads_all, mesh.n_section_nodes)
    tol = 1e-9 * max(float(np.ptp(mesh.section_nodes, axis=0).max()), 1.0)
    on_face = np.zeros(mesh.n_section_nodes, bool)
    for lim in (ylo, yhi):
        if lim is not None:
            on_face |= np.abs(y - lim) < tol
    if zlo is not None:
        on_face |= np.abs(z - zlo) < tol
    host_quads = np.flatnonzero(on_face[quads_all].any(axis=1)).astype(np.int32)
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
        host_quads=host_quads,
        memory_rows=tuple(memory_rows[: max(order - 1, 0)]),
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


def cap_beta(groups: tuple, geom: PMLGeometry, cap_q) -> tuple:
    """The groups' stabilising beta [s] limited to ``cap_q`` (nq,) [s] per section quad."""
    out = []
    for g, ga in zip(geom.groups, groups, strict=True):
        if "beta" in ga:
            cap = jnp.asarray(cap_q, ga["beta"].dtype)[g.quads][:, None]
            ga = {**ga, "beta": jnp.minimum(ga["beta"], cap)}
        out.append(ga)
    return tuple(out)


def pml_arrays(
    mesh: ExtrudedMesh,
    spec: PMLSpec,
    geom: PMLGeometry,
    lam_q: jax.Array,
    mu_q: jax.Array,
    cp_q: jax.Array,
    rho_q: jax.Array,
    dtype,
    beta_cap_q: np.ndarray | None = None,
    unstretched_q: np.ndarray | None = None,
) -> dict:
    """Material-dependent PML arrays (a pytree; differentiable in lam_q, mu_q, cp_q).

    ``lam_q, mu_q`` [Pa], ``cp_q`` [m/s], ``rho_q`` [kg/m^3] per section quad. Returns
    ``groups``: per group the quad matrices [N/m] and the stretching d of its elements [1/s];
    ``e1`` [1/s], ``k1`` [1/s^2], ``k2`` [1/s^3] (n2, nxn), ``k3`` [1/s^4], ``k4`` [1/s^5] (on
    ``geom.memory_rows``, (n_rows, nxn)): the nodal mass-side coefficients
    (multiplied by the nodal mass in the step). ``beta_cap_q`` (nq,) [s]: an upper bound of the
    stabilising beta per section quad (the solver's, so that the structural concrete inside the
    layer does not shorten the stable step; None: no bound). ``unstretched_q`` (nq,) bool: section
    quads whose elements get no stretching (d_0 = 0; their nodes' mass-side d is the average
    over the adjacent quads as everywhere): the structural concrete on the fine level of local
    time stepping, where the stretched concrete grows (docs/soil_lts.md, "Why it diverged").
    """
    a = spec.alpha
    # d_0 from each element's Cp, but not above the host soil's largest (the quads on the outer
    # side and bottom faces): the stiff lining and base cross the x-end layers, and a d_0 from
    # their own Cp (~8x the soil's) makes a layer that grows 1e15-fold in 0.05 s at the base
    # (docs/soil_pml.md, "Stiff inclusions")
    cp_d = cp_q
    if geom.host_quads.size:
        cp_d = jnp.minimum(cp_q, jnp.max(cp_q[jnp.asarray(geom.host_quads)]))
    d0_q = (spec.d0_factor() * cp_d).astype(dtype)  # (nq,) [1/s]
    if unstretched_q is not None and np.any(unstretched_q):
        d0_q = jnp.where(jnp.asarray(unstretched_q), jnp.zeros((), dtype), d0_q)
    groups = []
    for g in geom.groups:
        lam = lam_q[g.quads].astype(dtype)[:, None, None]
        mu = mu_q[g.quads].astype(dtype)[:, None, None]
        mats = {}
        for name in g.blocks:
            pl, pm = g.parts[name]
            pl = jnp.asarray(pl, dtype)[g.shape_id]
            pm = jnp.asarray(pm, dtype)[g.shape_id]
            mats[name] = lam * pl + mu * pm
        d0 = d0_q[g.quads]
        d = {
            "x": d0[:, None] * jnp.asarray(g.prof_x, dtype)[None, :],  # (nq_g, ns_g)
            "y": (d0 * jnp.asarray(g.prof_y, dtype))[:, None],  # (nq_g, 1)
            "z": (d0 * jnp.asarray(g.prof_z, dtype))[:, None],
        }
        ga = {"mats": mats, "d": {m: d[m] for m in g.active}}
        if spec.stiffness_xi > 0:
            # beta_e = 2 xi_h / omega_h, omega_h = 2 Cp / h: xi_h at the element's grid frequency
            bq = spec.stiffness_xi * jnp.asarray(g.h, dtype) / cp_q[g.quads].astype(dtype)
            ga["beta"] = bq[:, None] * jnp.asarray(g.beta_prof, dtype)  # (nq_g, ns_g) [s]
        groups.append(ga)
    groups = tuple(groups)
    if beta_cap_q is not None:
        groups = cap_beta(groups, geom, beta_cap_q)
    # mass side with nodal d (d_0 averaged over the adjacent quads, the profile at the node):
    # measured more accurate than the mass-weighted element values (docs/soil_pml.md,
    # "Variants tried and not kept")
    del rho_q
    d0_n = node_average(geom.node_quads, d0_q)  # (n2,)
    dx_ = d0_n[:, None] * jnp.asarray(geom.node_px, dtype)[None, :]
    dy_ = (d0_n * jnp.asarray(geom.node_py, dtype))[:, None]
    dz_ = (d0_n * jnp.asarray(geom.node_pz, dtype))[:, None]
    shape = (mesh.n_section_nodes, mesh.n_x_nodes)
    e1 = jnp.broadcast_to(dx_ + dy_ + dz_, shape)
    e2 = jnp.broadcast_to(dx_ * dy_ + dx_ * dz_ + dy_ * dz_, shape)
    e3 = jnp.broadcast_to(dx_ * dy_ * dz_, shape)
    out = {
        "groups": groups,
        "e1": e1,
        "k1": e2 - a * e1,
        "k2": a * a * e1 - 2 * a * e2 + e3,
    }
    rows = geom.memory_rows
    if len(rows) >= 1:
        out["k3"] = (a * a * e2 - 2 * a * e3)[jnp.asarray(rows[0])]
    if len(rows) >= 2:
        out["k4"] = (a * a * e3)[jnp.asarray(rows[1])]
    return out


def _slab_runs(g: PMLGroup) -> list[tuple[int, int, int]]:
    """Contiguous runs of the group's slabs: (first slab, end slab, offset into g.slabs)."""
    cut = np.flatnonzero(np.diff(g.slabs) != 1) + 1
    starts = np.concatenate([[0], cut])
    ends = np.concatenate([cut, [g.slabs.size]])
    return [(int(g.slabs[a]), int(g.slabs[b - 1]) + 1, int(a))
            for a, b in zip(starts, ends, strict=True)]


def _gather(g: PMLGroup, f: jax.Array, rows: np.ndarray | None = None) -> jax.Array:
    """Element columns (nq_g, 24, ns_g) of field f (3, n2, nxn) for group g (dof 3*(4f+k)+c);
    ``rows``: where g's nodes are in f when f holds only some section-node rows."""
    sub = f[:, g.nodes if rows is None else rows, :]
    parts = []
    for s0, s1, _ in _slab_runs(g):  # static slices (index gathers along x measure slower)
        ug = sub[:, :, s0: s1 + 1][:, g.local, :]  # (3, nq, 4, planes of the run)
        parts.append(jnp.stack([ug[..., :-1], ug[..., 1:]], axis=0))  # (2, 3, nq, 4, run)
    ue = parts[0] if len(parts) == 1 else jnp.concatenate(parts, axis=-1)
    nq = g.quads.size
    return jnp.transpose(ue, (2, 0, 3, 1, 4)).reshape(nq, 24, -1)


def _scatter(g: PMLGroup, fe: jax.Array, out: jax.Array) -> jax.Array:
    """Add element vectors fe (nq_g, 24, ns_g) into the field ``out`` (3, n2, nxn)."""
    nq = g.quads.size
    fe = fe.reshape(nq, 2, 4, 3, -1)
    seg = jnp.asarray(g.local.ravel())
    for s0, s1, off in _slab_runs(g):
        run = fe[..., off: off + s1 - s0]
        fn = jnp.pad(run[:, 0], ((0, 0), (0, 0), (0, 0), (0, 1))) + jnp.pad(
            run[:, 1], ((0, 0), (0, 0), (0, 0), (1, 0))
        )  # (nq, 4, 3, planes of the run)
        acc = jax.ops.segment_sum(fn.reshape(nq * 4, 3, -1), seg, num_segments=g.nodes.size)
        out = out.at[:, g.nodes, s0: s1 + 1].add(jnp.transpose(acc, (1, 0, 2)))
    return out


def _mv(m: jax.Array, x: jax.Array) -> jax.Array:
    return jnp.einsum("qab,qbi->qai", m, x)


class PML(AbstractBoundary):
    """The PML terms of the explicit step for one mesh (static layout; arrays passed in): an
    :class:`~vtts_jax.soil.boundary.base.AbstractBoundary` with explicit terms."""

    explicit_terms = True

    def __init__(self, mesh: ExtrudedMesh, spec: PMLSpec, geom: PMLGeometry):
        self.mesh, self.spec, self.geom = mesh, spec, geom
        self.order = max(geom.order, 1)

    def subtract_forces(self, arrays: dict, memory: dict, r: jax.Array, u: jax.Array,
                        v: jax.Array, mass: jax.Array) -> jax.Array:
        """``r`` less the element, memory and diagonal-stiffness forces ``m k1 u_n`` at t_n."""
        r = r - self.force(arrays, memory, v) - self.nodal_force(arrays, memory, mass)
        return r - (mass * arrays["k1"])[None] * u

    def diagonal(self, arrays: dict, dt) -> tuple[jax.Array, jax.Array]:
        """(e1 dt / 2, k1 dt^2 / 4) per node, (1, n2, nxn): the centred damping and the
        averaged stiffness of the stretching."""
        return (0.5 * dt * arrays["e1"])[None], (0.25 * dt * dt * arrays["k1"])[None]

    def update_memory(self, arrays: dict, memory: dict, u: jax.Array, u_new: jax.Array,
                      dt: float) -> dict:
        """:meth:`update`."""
        return self.update(arrays, memory, u, u_new, dt)

    def beta_per_quad(self, arrays: dict, n_quads: int) -> np.ndarray:
        """(nq,) largest stabilising beta [s] of each section quad over its PML slabs (numpy,
        not traced; zeros without it): what :func:`explicit.damped_stable_time_step` needs."""
        out = np.zeros(n_quads)
        for g, ga in zip(self.geom.groups, arrays["groups"], strict=True):
            if "beta" in ga:
                b = np.asarray(ga["beta"], dtype=np.float64).max(axis=1)
                out[g.quads] = np.maximum(out[g.quads], b)
        return out

    def zero_memory(self, dtype) -> dict:
        """Memory variables at rest: nodal U1 (3, n2, nxn), U2, U3 on ``geom.memory_rows``
        (3, n_rows, nxn), per group psi_j."""
        z = jnp.zeros(self.mesh.field_shape, dtype)
        nxn = self.mesh.n_x_nodes
        nodal = (z,) + tuple(jnp.zeros((3, r.size, nxn), dtype) for r in self.geom.memory_rows)
        psi = tuple(
            tuple(jnp.zeros((g.quads.size, 24, g.slabs.size), dtype) for _ in g.active)
            for g in self.geom.groups
        )
        return {"U": nodal, "psi": psi}

    def force(self, arrays: dict, mem: dict, v: jax.Array | None = None) -> jax.Array:
        """Element part of the PML force, sum of f_e (3, n2, nxn) [N] at the current step.

        With ``stiffness_xi > 0`` it includes the stabilising ``beta_e K_e v_e`` of the PML
        elements (``v`` the lagged velocity v_{n-1/2}, like the interior Rayleigh term).
        """
        U = mem["U"]
        out = jnp.zeros(self.mesh.field_shape, U[0].dtype)
        for g, ga, psi in zip(self.geom.groups, arrays["groups"], mem["psi"], strict=True):
            mats, d = ga["mats"], ga["d"]
            u1 = _gather(g, U[0])
            # the per-element coefficients scale the products' outputs, not their inputs: a dot's
            # operand is materialised, so scaling it first cost one more pass over every gathered
            # column array; scaled outputs fuse into the one sum below
            fe = None
            if "beta" in ga:
                if v is None:
                    raise ValueError("PML with stiffness_xi > 0: force() needs the velocity v")
                fe = ga["beta"][:, None, :] * _mv(mats["K"], _gather(g, v))
            for m in g.active:
                t = d[m][:, None, :] * _mv(mats[f"T_{m}"], u1)
                fe = t if fe is None else fe + t
            if len(g.active) > 1:
                u2 = _gather(g, U[1], g.u2_local)
                for i, m in enumerate(g.active):
                    for nn in g.active[i + 1:]:
                        o = _third(m, nn)
                        fe = fe + (d[m] * d[nn])[:, None, :] * _mv(mats[f"{o}{o}"], u2)
            for j, p in zip(g.active, psi, strict=True):
                fe = fe - d[j][:, None, :] * _mv(mats[f"{j}{j}"], p)
            out = _scatter(g, fe, out)
        return out

    def nodal_force(self, arrays: dict, mem: dict, mass: jax.Array) -> jax.Array:
        """Mass-side memory terms ``m (k2 U1 + k3 U2 + k4 U3)`` (3, n2, nxn) [N]."""
        U = mem["U"]
        f = arrays["k2"][None] * U[0]
        for k, key in ((1, "k3"), (2, "k4")):
            if k < len(U):
                rows = jnp.asarray(self.geom.memory_rows[k - 1])
                f = f.at[:, rows, :].add(arrays[key][None] * U[k])
        return mass[None] * f

    def update(self, arrays: dict, mem: dict, u0: jax.Array, u1: jax.Array, dt: float) -> dict:
        """Memory at t_{n+1} from memory at t_n and u_n, u_{n+1} (trapezoidal rule).

        ``y' + c y = z``: ``y_{n+1} = ((1 - c dt/2) y_n + dt (z_n + z_{n+1})/2) / (1 + c dt/2)``,
        second order, unconditionally stable for c >= 0, and zero gain at the Nyquist frequency.
        """
        dtype = u0.dtype
        h = jnp.asarray(dt, dtype)
        a = jnp.asarray(self.spec.alpha, dtype)
        ca, cb = 1.0 - a * h / 2, 1.0 / (1.0 + a * h / 2)
        U_old = mem["U"]
        U_new = []
        src_old, src_new = u0, u1
        rows_prev = None  # U1 is a full field; U2, U3 live on memory_rows (U3's within U2's)
        for k in range(self.order):
            if k >= 1:
                rows = self.geom.memory_rows[k - 1]
                pick = jnp.asarray(rows if rows_prev is None else np.searchsorted(rows_prev, rows))
                src_old, src_new = src_old[:, pick, :], src_new[:, pick, :]
                rows_prev = rows
            y = (ca * U_old[k] + h * 0.5 * (src_old + src_new)) * cb
            U_new.append(y)
            src_old, src_new = U_old[k], y
        U_new = tuple(U_new)
        # mid-step averages of u, U1, U2 drive the element memory
        ubar = 0.5 * (u0 + u1)
        Ubar = [0.5 * (U_old[k] + U_new[k]) for k in range(self.order)]
        psi_new = []
        for g, ga, psi in zip(self.geom.groups, arrays["groups"], mem["psi"], strict=True):
            d = ga["d"]
            zu = _gather(g, ubar)
            z1 = _gather(g, Ubar[0]) if len(g.active) > 1 else None
            z2 = _gather(g, Ubar[1], g.u2_local) if len(g.active) > 2 else None
            new = []
            for j, p in zip(g.active, psi, strict=True):
                others = [m for m in g.active if m != j]
                z = zu
                if others:
                    z = z + sum(d[m] for m in others)[:, None, :] * z1
                if len(others) == 2:
                    z = z + (d[others[0]] * d[others[1]])[:, None, :] * z2
                c = (a + d[j])[:, None, :] * h
                new.append(((1.0 - c / 2) * p + h * z) / (1.0 + c / 2))
            psi_new.append(tuple(new))
        return {"U": U_new, "psi": tuple(psi_new)}
