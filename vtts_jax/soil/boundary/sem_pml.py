"""The stabilised unsplit CFS PML on the order-N extruded spectral-element mesh.

The continuous equations are the hex8 PML's (docs/soil_pml.md, "Derivation"; e^{iwt},
p = i w, ``s_j = 1 + d_j / (alpha + p)``, ``S = s_x s_y s_z``, ``F_jl = S / (s_j s_l)``):

    p^2 rho S u_i = d/dx_j [ C_ijkl F_jl du_k/dx_l ],

but on GLL elements the stretching is evaluated at every quadrature point (the GLL nodes),
``d_j(x) = d_0 (s_j(x) / L)^n``, so the filter acts on the gradient point by point
(Xie, Komatitsch, Martin & Matzen 2014, GJI 198:1714, for SPECFEM; the memory per GLL point,
as the issue asks). With ``G = 1 / (alpha + p)``, ``G_j = 1 / (alpha + d_j + p)`` and the nodal
memory ``U1 = G u``, ``U2 = G U1``, ``U3 = G U2`` (d-independent, so ``G du/dx = d(G u)/dx``):

    F_jl - 1 = A_jl G + delta_jl (B_j G^2 - d_j G_j (1 + d_m G)(1 + d_n G)),
    A_jj = d_m + d_n,  A_jl = d_o (j != l, o the third direction),  B_j = d_m d_n

(m, n the two directions other than j), and per point and direction j the memory
``psi_j,k = G_j (du_k/dx_j + (d_m + d_n) dU1_k/dx_j + d_m d_n dU2_k/dx_j)`` (3 values). The
PML adds to the unchanged interior ``K u`` the force ``int dw_i/dx_j sigma^c_ij`` with the
(non-symmetric) correction stress of isotropic C:

    sigma^A_ij = lam delta_ij sum_k A_jk dU1_k/dx_k + mu (A_jj dU1_i/dx_j + A_ij dU1_j/dx_i),
    Y_j,k      = B_j dU2_k/dx_j - d_j psi_j,k,
    sigma^Y_ij = delta_ij (lam + mu) Y_j,j + mu Y_j,i,
    sigma^c    = sigma^A + sigma^Y + beta(x) sigma(v)

(the last term the stabilising ``beta K v`` of the layer, graded like the hex8 one). The mass
side is the hex8 PML's nodal ``m [u'' + e1 u' + k1 u + k2 U1 + k3 U2 + k4 U3]``: with the GLL
mass diagonal it is the same quadrature as the stiffness side, each coefficient the average
over the elements holding the node weighted by their share of its mass (d_0 is per element).
Everything vanishes where every d is zero. Derivation and measurements: docs/soil_pml.md,
"Order N".

**Constant Q.** The stretched body is the attenuating one, ``M(w) F_jl`` with
``M(w) = M_U (1 - sum_l Y_l w_l / (w_l + p))``: the interior's M(w) acts as M_U on the relaxed
displacement ``u_e - sum_l Y_l,e z_l,e`` of each element, so the correction stresses above
take M_U (``lam``, ``mu``, the unrelaxed moduli) and the relaxed fields: ``U1 - sum_l Y_l
Z1_l`` for U1, likewise U2, with ``Z1_l = G z_l``, ``Z2_l = G Z1_l`` (G and the relaxation
commute), and psi driven by the relaxed gradients. The mass side has no moduli and keeps u's
U1..U3; the stabilising beta acts on v. Correction stresses on the elastic displacement
(``M(w) + M_U (F - 1)``, not a stretched passive body) grew after high-frequency excitation
(docs/soil_attenuation.md, "With the PML").

Elements with a non-zero d at some GLL point are grouped by which directions stretch (x-end
slabs: x; side layer: y; bottom: z; edges and corners: two or three), each group gathered from
the canonical field (3, n2N, nxn) into element arrays (3, nq_g, N+1, N+1, ns_g, N+1) by index
along the section and by slicing along x. Geometry is numpy at set-up; the coefficients are
JAX functions of the material table (d_0 from each element's Cp, capped at the host soil's
largest as for hex8), so gradients flow through them.
"""

from __future__ import annotations

from dataclasses import dataclass

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from vtts_jax.soil.boundary.base import AbstractBoundary
from vtts_jax.soil.boundary.pml import (
    PMLArrays,
    element_d0,
    mass_side_coefficients,
    nodal_memory_force,
    update_nodal_memory,
    update_relaxed_memory,
    zero_relaxed_memory,
)
from vtts_jax.soil.boundary.pml_geometry import (
    DIRS,
    PMLSpec,
    face_bounds,
    host_quads,
    layer_depth,
    layer_quads,
    nodal_memory_rows,
    slab_runs,
    third_direction,
)
from vtts_jax.soil.fem import gll
from vtts_jax.soil.fem.sem_extruded import (
    ExtrudedSem,
    ExtrudedSemGeometry,
    _along,
    _join_slabs,
    _split_slabs,
    geometry,
)
from vtts_jax.soil.mesh.quad import edge_lengths

_AX = {"x": 0, "y": 1, "z": 2}

#: The largest low-frequency stretch ``d_0 / alpha`` of the order-N PML measured stable: below
#: its CFS frequency the stretching is real, ``s = 1 + d / alpha``, and an edge where two layers
#: meet carries a growing mode above it (noise-seeded runs of 60-200 m edges at N = 2-4 with
#: 2.5 m elements: stable to 6.94, growing from 8.1; docs/soil_pml.md, "Order N").
STABLE_SEM_STRETCH = 7.0


@dataclass(frozen=True)
class SemPMLGroup:
    """Elements (section elements x slabs) with the same stretched directions ``active``.

    Attributes:
        active: the stretched directions, a tuple of "x", "y", "z".
        quads: (nq_g,) section elements.
        slabs: (ns_g,) x-slabs (both x ends in one group), in the order of ``runs``.
        runs: ((first slab, end slab, offset in ``slabs``), ...) contiguous runs of ``slabs``.
        sec: (nq_g, N+1, N+1) section node of each local node.
        rows2: (nq_g, N+1, N+1) position of ``sec`` in the rows of U2, or None.
        px: (ns_g, N+1) ``(s_x/L)^n`` at the x nodes of each slab; py, pz (nq_g, N+1, N+1)
            at the section nodes.
        bprof: (nq_g, N+1, N+1, ns_g, N+1) ``(s/L)^q`` of the stabilising beta, s the largest
            depth of the point into the layer [m] / L.
        h: (nq_g,) smallest edge of each section element and dx [m].
    """

    active: tuple[str, ...]
    quads: np.ndarray
    slabs: np.ndarray
    runs: tuple[tuple[int, int, int], ...]
    sec: np.ndarray
    rows2: np.ndarray | None
    px: np.ndarray
    py: np.ndarray
    pz: np.ndarray
    bprof: np.ndarray
    h: np.ndarray

    @property
    def n_elements(self) -> int:
        return int(self.quads.size * self.slabs.size)

    @property
    def beta_top(self) -> np.ndarray:
        """(nq_g,) the largest ``bprof`` of each section element over its slabs and points."""
        return self.bprof.reshape(self.quads.size, -1).max(axis=1)


@dataclass(frozen=True)
class SemPMLGeometry:
    """Static (numpy) PML layout of one order-N mesh.

    Attributes:
        faces: the faces that carry the PML.
        groups: the element groups (:class:`SemPMLGroup`).
        node_px: (nxn,) ``(s/L)^n`` at the x nodes; node_py, node_pz (n2N,) at the section
            nodes.
        memory_rows: the section-node rows (sorted) on which U2 (and U3) are kept.
        order: how many nodal memory fields (U1, U2, U3) are needed.
        host_quads: section elements touching an outer side or bottom face.
        n_pml_elements: elements in the groups.
    """

    faces: tuple[str, ...]
    groups: tuple[SemPMLGroup, ...]
    node_px: np.ndarray
    node_py: np.ndarray
    node_pz: np.ndarray
    memory_rows: tuple
    order: int
    host_quads: np.ndarray
    n_pml_elements: int


def sem_pml_geometry(sem: ExtrudedSem, spec: PMLSpec, faces: tuple[str, ...]) -> SemPMLGeometry:
    """Group the PML elements of ``sem`` for the absorbing ``faces`` (names as
    :func:`~vtts_jax.soil.boundary.absorbing.absorbing_faces` gives them)."""
    L, n, n_ord = spec.thickness, spec.power, sem.order
    y, z = sem.section_nodes[:, 0], sem.section_nodes[:, 1]
    x = sem.x_nodes
    xlo, xhi, ylo, yhi, zlo = face_bounds(x, y, z, faces)
    sx, sy, sz = (layer_depth(x, xlo, xhi, L), layer_depth(y, ylo, yhi, L),
                  layer_depth(z, zlo, None, L))
    node_px, node_py, node_pz = sx ** n, sy ** n, sz ** n
    el = sem.section_elements
    xs = n_ord * np.arange(sem.n_slabs)[:, None] + np.arange(n_ord + 1)[None, :]  # (s, c)
    slab_x = np.flatnonzero((node_px[xs] > 0).any(axis=1))
    slab_in = np.flatnonzero(~(node_px[xs] > 0).any(axis=1))
    qy = (node_py[el] > 0).reshape(el.shape[0], -1).any(axis=1)
    qz = (node_pz[el] > 0).reshape(el.shape[0], -1).any(axis=1)
    classes = {(): ~qy & ~qz, ("y",): qy & ~qz, ("z",): ~qy & qz, ("y", "z"): qy & qz}
    corners = sem.section_nodes[sem.section_quads]
    h_q = np.minimum(edge_lengths(corners).min(axis=1), sem.dx)
    sq = np.maximum(sy, sz)  # (n2N,) section depth fraction for the beta grading
    raw = []
    for qact, qsel in classes.items():
        quads = np.flatnonzero(qsel)
        if quads.size == 0:
            continue
        for in_x, slabs in ((False, slab_in), (True, slab_x)):
            act = (("x",) if in_x else ()) + qact
            if not act or slabs.size == 0:
                continue
            raw.append((act, quads, slabs))
    order = max((len(a) for a, _, _ in raw), default=0)
    cnt = ((node_px[None, :] > 0).astype(int) + (node_py[:, None] > 0).astype(int)
           + (node_pz[:, None] > 0).astype(int))
    order = max(order, int(cnt.max()) if cnt.size else 0)
    memory_rows = nodal_memory_rows(cnt, [(len(a), np.unique(el[q])) for a, q, _ in raw], order)
    groups = []
    for act, quads, slabs in raw:
        sec = el[quads]
        px = node_px[xs[slabs]] if "x" in act else np.zeros((slabs.size, n_ord + 1))
        bx = sx[xs[slabs]]  # (ns, c)
        bprof = np.maximum(sq[sec][:, :, :, None, None], bx[None, None, None]) ** (
            spec.stiffness_power)
        groups.append(SemPMLGroup(
            active=act,
            quads=quads.astype(np.int32),
            slabs=slabs.astype(np.int32),
            runs=slab_runs(slabs),
            sec=sec.astype(np.int32),
            rows2=(np.searchsorted(memory_rows[0], sec).astype(np.int32)
                   if len(act) >= 2 else None),
            px=px,
            py=node_py[sec] if "y" in act else np.zeros(sec.shape),
            pz=node_pz[sec] if "z" in act else np.zeros(sec.shape),
            bprof=bprof,
            h=h_q[quads],
        ))
    host = host_quads(sem.section_nodes, sem.section_quads, ylo, yhi, zlo)
    return SemPMLGeometry(tuple(faces), tuple(groups), node_px, node_py, node_pz, memory_rows,
                          order, host, int(sum(g.n_elements for g in groups)))


class SemPMLGroupArrays(eqx.Module):
    """Material-dependent arrays of one group: ``d0`` (nq_g,) [1/s], ``lam``, ``mu`` (nq_g,)
    [Pa], ``beta0`` (nq_g,) [s] the stabilising beta at the outer face (None: none), ``y``
    (L, nq_g) the constant-Q anelastic coefficients of the elements (None: elastic moduli)."""

    d0: jax.Array
    lam: jax.Array
    mu: jax.Array
    beta0: jax.Array | None = None
    y: jax.Array | None = None


class SemPMLMemory(eqx.Module):
    """Memory at t_n: nodal ``U`` (U1 (3, n2N, nxn); U2, U3 on the memory rows) and per group,
    per active direction j, ``psi_j`` (3, nq_g, N+1, N+1, ns_g, N+1) at the GLL points; with
    constant Q, ``Z`` the same filters of the soil's memory fields z_l (``Z1 = G z_l``
    (3 L, n2N, nxn), ``Z2 = G Z1`` on U2's rows where U2 is kept), None without."""

    U: tuple[jax.Array, ...]
    psi: tuple[tuple[jax.Array, ...], ...]
    Z: tuple[jax.Array, ...] | None = None


def sem_pml_arrays(sem: ExtrudedSem, spec: PMLSpec, pgeom: SemPMLGeometry,
                   geom: ExtrudedSemGeometry, lam_q, mu_q, cp_q, rho_q, dtype,
                   beta_cap_q: np.ndarray | None = None,
                   unstretched_q: np.ndarray | None = None, y_q=None) -> PMLArrays:
    """The :class:`~vtts_jax.soil.boundary.pml.PMLArrays` (groups of
    :class:`SemPMLGroupArrays`, the nodal coefficients as hex8's) from per-element
    ``lam_q, mu_q`` [Pa], ``cp_q`` [m/s], ``rho_q`` [kg/m^3] (nq,) (JAX; differentiable).
    ``beta_cap_q`` (nq,) [s]: a bound of the stabilising beta per section element (None:
    none); ``unstretched_q`` (nq,) bool: elements with d_0 = 0 (the stiff concrete of the LTS
    fine level, as for hex8); ``y_q`` (L, nq): the constant-Q anelastic coefficients of each
    element, whose correction stresses then relax as the interior's (None: elastic)."""
    d0_q = element_d0(spec, cp_q, pgeom.host_quads, unstretched_q, dtype)
    groups = []
    for g in pgeom.groups:
        beta0 = None
        if spec.stiffness_xi > 0:
            # beta = 2 xi_h / omega_h, omega_h = 2 Cp N / h: the grid frequency of the mean GLL
            # spacing h / N (hex8's 2 Cp / h at N = 1)
            beta0 = (spec.stiffness_xi * jnp.asarray(g.h / sem.order, dtype)
                     / cp_q[g.quads].astype(dtype))
            if beta_cap_q is not None:
                # the cap bounds the element's largest beta, beta0 times its largest profile
                cap = (np.asarray(beta_cap_q, np.float64)[g.quads]
                       / np.maximum(g.beta_top, 1e-300))
                beta0 = jnp.minimum(beta0, jnp.asarray(cap, dtype))
        y = None if y_q is None else jnp.asarray(y_q)[:, g.quads].astype(dtype)
        groups.append(SemPMLGroupArrays(d0_q[g.quads], lam_q[g.quads].astype(dtype),
                                        mu_q[g.quads].astype(dtype), beta0, y))
    # mass-side coefficients: the averages of d_0^k over the elements at each node, weighted
    # by the element's share of the node's GLL mass
    n = sem.order
    _, w = gll.nodes_weights(n)
    w2 = (geom.det * (w[:, None] * w[None, :])[None])  # (q, a, b) [m^2]
    mw = (jnp.asarray(rho_q).astype(dtype)[:, None, None] * jnp.asarray(w2, dtype))
    idx = jnp.asarray(sem.section_elements.ravel(), jnp.int32)
    m2 = jax.ops.segment_sum(mw.ravel(), idx, num_segments=sem.n_section_nodes)
    avg = [jax.ops.segment_sum((mw * (d0_q ** k)[:, None, None]).ravel(), idx,
                               num_segments=sem.n_section_nodes) / m2 for k in (1, 2, 3)]
    px = jnp.asarray(pgeom.node_px, dtype)[None, :]
    py = jnp.asarray(pgeom.node_py, dtype)[:, None]
    pz = jnp.asarray(pgeom.node_pz, dtype)[:, None]
    e1 = avg[0][:, None] * (px + py + pz)
    e2 = avg[1][:, None] * (px * py + px * pz + py * pz)
    e3 = avg[2][:, None] * (px * py * pz)
    return PMLArrays(tuple(groups), e1, *mass_side_coefficients(
        e1, e2, e3, spec.alpha, pgeom.memory_rows))


def _madd(acc, term):
    """``acc + term`` where either may be None (a zero)."""
    if term is None:
        return acc
    return term if acc is None else acc + term


def _mul(a, b):
    return None if a is None or b is None else a * b


class SemPML(AbstractBoundary):
    """The PML terms of the explicit step on an order-N mesh (static layout; arrays passed in):
    the :class:`~vtts_jax.soil.boundary.pml.PML` interface (``subtract_forces``, ``diagonal``,
    ``update_memory``, ``zero_memory``, ``beta_per_quad``) with the point-wise stretching of the
    module docstring. With ``mechanisms`` L > 0 (constant Q) the correction stresses act on
    the relaxed displacement of each element, ``u_e - sum_l Y_l,e z_l,e``, as the interior's
    (module docstring, "Constant Q"), and the memory carries the filters ``Z`` of the z_l."""

    explicit_terms = True

    def __init__(self, sem: ExtrudedSem, spec: PMLSpec, geom: SemPMLGeometry,
                 sem_geom: ExtrudedSemGeometry | None = None, mechanisms: int = 0):
        self.mesh, self.spec, self.geom = sem, spec, geom
        self.order = max(geom.order, 1)
        self.mechanisms = int(mechanisms)
        # the stiffness side reads U1 in every group and U2 in groups of two or three
        # stretched directions; U3 is the mass side's only, which does not relax
        self.relaxed_order = min(self.order, 2) if self.mechanisms else 0
        sg = geometry(sem) if sem_geom is None else sem_geom
        self._dm = np.asarray(sg.dmat)
        self._dmt = np.ascontiguousarray(self._dm.T)
        self._hx = float(sg.dzeta_dx)
        # per group: ginv (2, 2, nq_g, p, p, 1, 1) and wdet (nq_g, p, p, 1, p), numpy
        self._ginv = tuple(sg.ginv[:, :, g.quads][..., None, None] for g in geom.groups)
        self._wdet = tuple(sg.wdet[g.quads][:, :, :, None, :] for g in geom.groups)

    # -- element arrays of a group ------------------------------------------------------------
    def _gather(self, k: int, f: jax.Array, rows: bool = False) -> jax.Array:
        """(3, nq_g, p, p, ns_g, p) of the field f (3, n2N, nxn), or of a field on the U2 rows."""
        g, n = self.geom.groups[k], self.mesh.order
        sub = f[:, g.rows2 if rows else g.sec]  # (3, nq, p, p, nxn)
        parts = [_split_slabs(sub[..., s0 * n: s1 * n + 1], n, s1 - s0) for s0, s1, _ in g.runs]
        return parts[0] if len(parts) == 1 else jnp.concatenate(parts, axis=-2)

    def _scatter(self, k: int, fe: jax.Array, out: jax.Array) -> jax.Array:
        g, n = self.geom.groups[k], self.mesh.order
        sec = g.sec.reshape(-1)
        for s0, s1, off in g.runs:
            part = _join_slabs(fe[..., off: off + s1 - s0, :], n)  # (3, nq, p, p, nx_run)
            out = out.at[:, sec, s0 * n: s1 * n + 1].add(part.reshape(3, sec.size, -1))
        return out

    def _relaxed(self, k: int, ga: SemPMLGroupArrays, f: jax.Array, zf: jax.Array | None,
                 rows: bool = False) -> jax.Array:
        """Element arrays of the field ``f`` (3, ...) less ``sum_l Y_l,e zf_l``, ``zf``
        (3 L, ...) the same field of the memory fields z_l (None, or no ``ga.y``: ``f``'s)."""
        fe = self._gather(k, f, rows)
        if zf is None or ga.y is None:
            return fe
        ze = self._gather(k, zf, rows)
        ze = ze.reshape((self.mechanisms, 3) + ze.shape[1:])
        y = ga.y.astype(fe.dtype)[:, None, :, None, None, None, None]
        return fe - jnp.sum(y * ze, axis=0)

    def _grad(self, k: int, ue: jax.Array, dirs=DIRS) -> dict[str, jax.Array]:
        """Physical derivatives {"x": du/dx, ...} (each (3, ...), the components along axis 0)
        of element arrays, only those in ``dirs``."""
        gi = self._ginv[k]
        dtype = ue.dtype
        out = {}
        if "x" in dirs:
            out["x"] = jnp.asarray(self._hx, dtype) * _along(self._dm, ue, 5)
        if "y" in dirs or "z" in dirs:
            g0, g1 = _along(self._dm, ue, 2), _along(self._dm, ue, 3)
            for name, col in (("y", 0), ("z", 1)):
                if name in dirs:
                    out[name] = (g0 * jnp.asarray(gi[0, col], dtype)
                                 + g1 * jnp.asarray(gi[1, col], dtype))
        return out

    def _div(self, k: int, s: dict[str, jax.Array]) -> jax.Array:
        """``sum_j int dw_i/dx_j s_j[i]``: element forces of the stress columns s_j (3, ...)."""
        gi, wdet = self._ginv[k], self._wdet[k]
        dtype = s["x"].dtype
        w = jnp.asarray(wdet, dtype)
        f0 = w * (s["y"] * jnp.asarray(gi[0, 0], dtype) + s["z"] * jnp.asarray(gi[0, 1], dtype))
        f1 = w * (s["y"] * jnp.asarray(gi[1, 0], dtype) + s["z"] * jnp.asarray(gi[1, 1], dtype))
        f2 = w * jnp.asarray(self._hx, dtype) * s["x"]
        return _along(self._dmt, f0, 2) + _along(self._dmt, f1, 3) + _along(self._dmt, f2, 5)

    def _stretch(self, k: int, ga: SemPMLGroupArrays, dtype) -> dict[str, jax.Array]:
        """The stretching [1/s] at the group's points, broadcastable to (nq, p, p, ns, p)."""
        g = self.geom.groups[k]
        d0 = ga.d0.astype(dtype)
        out = {}
        if "x" in g.active:
            out["x"] = d0[:, None, None, None, None] * jnp.asarray(g.px, dtype)[None, None, None]
        for name, prof in (("y", g.py), ("z", g.pz)):
            if name in g.active:
                out[name] = (d0[:, None, None] * jnp.asarray(prof, dtype))[..., None, None]
        return out

    # -- the boundary interface ---------------------------------------------------------------
    def zero_memory(self, dtype) -> SemPMLMemory:
        z = jnp.zeros(self.mesh.field_shape, dtype)
        nxn = self.mesh.n_x_nodes
        nodal = (z,) + tuple(jnp.zeros((3, r.size, nxn), dtype) for r in self.geom.memory_rows)
        p = self.mesh.order + 1
        psi = tuple(
            tuple(jnp.zeros((3, g.quads.size, p, p, g.slabs.size, p), dtype) for _ in g.active)
            for g in self.geom.groups)
        Z = zero_relaxed_memory(self.mechanisms, self.relaxed_order, self.mesh.field_shape,
                                self.geom.memory_rows, dtype)
        return SemPMLMemory(nodal, psi, Z)

    def beta_per_quad(self, arrays: PMLArrays, n_quads: int) -> np.ndarray:
        """(nq,) largest stabilising beta [s] of each section element over its PML points
        (numpy; zeros without it)."""
        out = np.zeros(n_quads)
        for g, ga in zip(self.geom.groups, arrays.groups, strict=True):
            if ga.beta0 is not None:
                b = np.asarray(ga.beta0, np.float64) * g.beta_top
                out[g.quads] = np.maximum(out[g.quads], b)
        return out

    def force(self, arrays: PMLArrays, mem: SemPMLMemory, v: jax.Array | None = None
              ) -> jax.Array:
        """The element part of the PML force (3, n2N, nxn) [N] at t_n (``v``: the lagged
        velocity of the stabilising beta term)."""
        U, Z = mem.U, mem.Z
        dtype = U[0].dtype
        out = jnp.zeros(self.mesh.field_shape, dtype)
        for k, (g, ga, psi) in enumerate(zip(self.geom.groups, arrays.groups, mem.psi,
                                              strict=True)):
            d = self._stretch(k, ga, dtype)
            lam = ga.lam.astype(dtype)[:, None, None, None, None]
            mu = ga.mu.astype(dtype)[:, None, None, None, None]
            h1 = self._grad(k, self._relaxed(k, ga, U[0], None if Z is None else Z[0]))
            # A_jl: A_jj = sum of the other active d's, A_jl = d of the third direction
            A = {}
            for j in DIRS:
                for ll in DIRS:
                    if j == ll:
                        terms = [d[m] for m in g.active if m != j]
                        A[j, ll] = sum(terms[1:], terms[0]) if terms else None
                    else:
                        A[j, ll] = d.get(third_direction(j, ll))
            # sigma_ij, i the component, j the test derivative direction
            sig = {(i, j): None for i in DIRS for j in DIRS}
            for i in DIRS:
                for j in DIRS:
                    t = None
                    if i == j:
                        for kk in DIRS:
                            t = _madd(t, _mul(A[j, kk], h1[kk][_AX[kk]]))
                        t = _mul(lam, t)
                    t = _madd(t, _mul(A[j, j], mu * h1[j][_AX[i]]))
                    t = _madd(t, _mul(A[i, j], mu * h1[i][_AX[j]]))
                    sig[i, j] = t
            # Y_j,k = B_j dU2_k/dx_j - d_j psi_j,k
            two = [j for j in DIRS if sum(m in g.active for m in DIRS if m != j) == 2]
            h2 = (self._grad(k, self._relaxed(k, ga, U[1], None if Z is None else Z[1],
                                              rows=True), two) if two else {})
            for j in DIRS:
                y = None
                if j in two:
                    m, nn = (m for m in DIRS if m != j)
                    y = d[m] * d[nn] * h2[j]
                if j in g.active:
                    y = _madd(y, -d[j] * psi[g.active.index(j)])
                if y is None:
                    continue
                for i in DIRS:
                    t = mu * y[_AX[i]]
                    if i == j:
                        t = t + (lam + mu) * y[_AX[j]]
                    sig[i, j] = _madd(sig[i, j], t)
            if ga.beta0 is not None:
                if v is None:
                    raise ValueError("PML with stiffness_xi > 0: force() needs the velocity v")
                hv = self._grad(k, self._gather(k, v))
                beta = (ga.beta0.astype(dtype)[:, None, None, None, None]
                        * jnp.asarray(g.bprof, dtype))
                tr = hv["x"][0] + hv["y"][1] + hv["z"][2]
                for i in DIRS:
                    for j in DIRS:
                        t = mu * (hv[j][_AX[i]] + hv[i][_AX[j]])
                        if i == j:
                            t = t + lam * tr
                        sig[i, j] = _madd(sig[i, j], beta * t)
            full = h1["x"].shape[1:]
            cols = {j: jnp.stack([jnp.broadcast_to(sig[i, j], full) if sig[i, j] is not None
                                  else jnp.zeros(full, dtype) for i in DIRS])
                    for j in DIRS}
            out = self._scatter(k, self._div(k, cols), out)
        return out

    def subtract_forces(self, arrays: PMLArrays, memory: SemPMLMemory, r: jax.Array,
                        u: jax.Array, v: jax.Array, mass: jax.Array) -> jax.Array:
        """``r`` less the element, memory and diagonal-stiffness forces ``m k1 u_n`` at t_n."""
        r = r - self.force(arrays, memory, v) - nodal_memory_force(
            arrays, memory.U, self.geom.memory_rows, mass)
        return r - (mass * arrays.k1)[None] * u

    def diagonal(self, arrays: PMLArrays, dt) -> tuple[jax.Array, jax.Array]:
        """(e1 dt / 2, k1 dt^2 / 4) per node, (1, n2N, nxn)."""
        return (0.5 * dt * arrays.e1)[None], (0.25 * dt * dt * arrays.k1)[None]

    def update_memory(self, arrays: PMLArrays, mem: SemPMLMemory, u0: jax.Array,
                      u1: jax.Array, dt: float, anelastic: tuple | None = None
                      ) -> SemPMLMemory:
        """Memory at t_{n+1} (the trapezoidal rule of :meth:`~vtts_jax.soil.boundary.pml.PML.
        update`, point by point for psi); ``anelastic = (z_n, z_{n+1})``, the constant-Q
        memory fields (L, 3, n2N, nxn), drive ``Z`` and relax psi's sources."""
        dtype = u0.dtype
        h = jnp.asarray(dt, dtype)
        a = jnp.asarray(self.spec.alpha, dtype)
        U_new = update_nodal_memory(mem.U, u0, u1, self.geom.memory_rows, self.order,
                                    self.spec.alpha, dt)
        ubar = 0.5 * (u0 + u1)
        Ubar = [0.5 * (mem.U[k] + U_new[k]) for k in range(len(U_new))]
        Z_new, zbar, Zbar = None, None, (None, None)
        if self.relaxed_order:
            Z_new, zbar, Zbar = update_relaxed_memory(mem.Z, anelastic, self.geom.memory_rows,
                                                      self.relaxed_order, self.spec.alpha, dt)
        psi_new = []
        for k, (g, ga, psi) in enumerate(zip(self.geom.groups, arrays.groups, mem.psi,
                                              strict=True)):
            d = self._stretch(k, ga, dtype)
            act = g.active
            hu = self._grad(k, self._relaxed(k, ga, ubar, zbar), act)
            h1 = (self._grad(k, self._relaxed(k, ga, Ubar[0], Zbar[0]), act)
                  if len(act) > 1 else {})
            h2 = (self._grad(k, self._relaxed(k, ga, Ubar[1], Zbar[1], rows=True), act)
                  if len(act) > 2 else {})
            new = []
            for j, p in zip(act, psi, strict=True):
                others = [m for m in act if m != j]
                z = hu[j]
                if others:
                    z = z + sum(d[m] for m in others) * h1[j]
                if len(others) == 2:
                    z = z + d[others[0]] * d[others[1]] * h2[j]
                c = (a + d[j]) * h
                new.append(((1.0 - c / 2) * p + h * z) / (1.0 + c / 2))
            psi_new.append(tuple(new))
        return SemPMLMemory(U_new, tuple(psi_new), Z_new)


def low_frequency_stretch(spec: PMLSpec, geom: SemPMLGeometry, cp_q: np.ndarray
                          ) -> tuple[float, float]:
    """(the largest ``d_0 / alpha`` over the layer's elements, that largest d_0 [1/s]) for the
    elements' P-wave speeds ``cp_q`` (nq,) [m/s] (d_0 as the set-up takes it:
    :func:`~vtts_jax.soil.boundary.pml.element_d0`, the host soil's Cp in stiffer elements).
    The stretch is infinite for the classical PML (alpha = 0)."""
    in_pml = layer_quads(geom.groups, np.shape(cp_q)[0])
    if not in_pml.any():
        return 0.0, 0.0
    d0 = np.asarray(element_d0(spec, jnp.asarray(cp_q, jnp.float32), geom.host_quads, None,
                               jnp.float32), np.float64)
    d0_max = float(d0[in_pml].max())
    alpha = 2.0 * np.pi * spec.alpha_hz
    return (d0_max / alpha if alpha > 0 else float("inf")), d0_max


__all__ = [
    "STABLE_SEM_STRETCH",
    "low_frequency_stretch",
    "SemPML",
    "SemPMLGeometry",
    "SemPMLGroup",
    "SemPMLMemory",
    "sem_pml_arrays",
    "sem_pml_geometry",
]
