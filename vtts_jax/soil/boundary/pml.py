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

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from vtts_jax.soil.boundary.base import AbstractBoundary
from vtts_jax.soil.boundary.pml_geometry import (  # noqa: F401  (the layout's names, here too)
    DIRS,
    STABLE_STRENGTH,
    PMLGeometry,
    PMLGroup,
    PMLSpec,
    min_stable_reflection,
    pml_geometry,
    pml_strength,
    slab_runs,
    split_block_parts,
    third_direction,
)
from vtts_jax.soil.mesh.types import ExtrudedMesh, node_average


class PMLGroupArrays(eqx.Module):
    """The material-dependent arrays of one PML element group (:class:`PMLGroup`).

    Attributes:
        mats: the quad matrices [N/m] by block name (``K``, ``T_x`` .. ``zz``), each
            (nq_g, 24, 24).
        d: the stretching [1/s] of the group's elements by active direction: ``x`` (nq_g, ns_g),
            ``y`` and ``z`` (nq_g, 1).
        beta: (nq_g, ns_g) the stabilising beta [s] of its elements, or None (stiffness_xi = 0).
        y: (L, nq_g) the constant-Q anelastic coefficients of its elements, or None (elastic
            moduli).
    """

    mats: dict[str, jax.Array]
    d: dict[str, jax.Array]
    beta: jax.Array | None = None
    y: jax.Array | None = None


class PMLArrays(eqx.Module):
    """The PML's material-dependent arrays (``SystemArrays.boundary``; a pytree, differentiable).

    Attributes:
        groups: per element group, its :class:`PMLGroupArrays` (at order N,
            :class:`~vtts_jax.soil.boundary.sem_pml.SemPMLGroupArrays`).
        e1: (n2, nxn) [1/s], k1 [1/s^2], k2 [1/s^3]: the nodal mass-side coefficients
            (multiplied by the nodal mass in the step).
        k3: [1/s^4] on ``geom.memory_rows[0]`` (n_rows, nxn), or None; k4 [1/s^5] on
            ``memory_rows[1]``, or None.
    """

    groups: tuple[PMLGroupArrays, ...]
    e1: jax.Array
    k1: jax.Array
    k2: jax.Array
    k3: jax.Array | None = None
    k4: jax.Array | None = None


class PMLMemory(eqx.Module):
    """The PML's memory variables at t_n (``State.memory``).

    Attributes:
        U: nodal ``U1 = G u`` (3, n2, nxn), ``U2``, ``U3`` on ``geom.memory_rows``
            (3, n_rows, nxn), as many as the groups' largest number of stretched directions.
        psi: per group, per active direction j, the element memory ``psi_j`` (nq_g, 24, ns_g).
        Z: with constant Q, the same filters of the soil's memory fields z_l: ``Z1 = G z_l``
            (3 L, n2, nxn) and ``Z2 = G Z1`` on U2's rows where U2 is kept; None without.
    """

    U: tuple[jax.Array, ...]
    psi: tuple[tuple[jax.Array, ...], ...]
    Z: tuple[jax.Array, ...] | None = None


def cap_beta(groups: tuple[PMLGroupArrays, ...], geom: PMLGeometry, cap_q,
             ) -> tuple[PMLGroupArrays, ...]:
    """The groups' stabilising beta [s] limited to ``cap_q`` (nq,) [s] per section quad."""
    out = []
    for g, ga in zip(geom.groups, groups, strict=True):
        if ga.beta is not None:
            cap = jnp.asarray(cap_q, ga.beta.dtype)[g.quads][:, None]
            ga = PMLGroupArrays(ga.mats, ga.d, jnp.minimum(ga.beta, cap), ga.y)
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
    y_q=None,
) -> PMLArrays:
    """Material-dependent PML arrays (:class:`PMLArrays`; differentiable in lam_q, mu_q, cp_q).

    ``lam_q, mu_q`` [Pa], ``cp_q`` [m/s], ``rho_q`` [kg/m^3] per section quad. ``beta_cap_q``
    (nq,) [s]: an upper bound of the stabilising beta per section quad (the solver's, so that
    the structural concrete inside the layer does not shorten the stable step; None: no bound).
    ``unstretched_q`` (nq,) bool: section quads whose elements get no stretching (d_0 = 0;
    their nodes' mass-side d is the average over the adjacent quads as everywhere): the
    structural concrete on the fine level of local time stepping, where the stretched concrete
    grows (docs/soil_lts.md, "Why it diverged"). ``y_q`` (L, nq): the constant-Q anelastic
    coefficients of each section quad (``lam_q, mu_q`` then the unrelaxed moduli), whose
    correction forces then relax as the interior's (None: elastic).
    """
    a = spec.alpha
    # d_0 from each element's Cp, but not above the host soil's largest (the quads on the outer
    # side and bottom faces): the stiff lining and base cross the x-end layers, and a d_0 from
    # their own Cp (~8x the soil's) makes a layer that grows 1e15-fold in 0.05 s at the base
    # (docs/soil_pml.md, "Stiff inclusions")
    d0_q = element_d0(spec, cp_q, geom.host_quads, unstretched_q, dtype)  # (nq,) [1/s]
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
        beta = None
        if spec.stiffness_xi > 0:
            # beta_e = 2 xi_h / omega_h, omega_h = 2 Cp / h: xi_h at the element's grid frequency
            bq = spec.stiffness_xi * jnp.asarray(g.h, dtype) / cp_q[g.quads].astype(dtype)
            beta = bq[:, None] * jnp.asarray(g.beta_prof, dtype)  # (nq_g, ns_g) [s]
        y = None if y_q is None else jnp.asarray(y_q)[:, g.quads].astype(dtype)
        groups.append(PMLGroupArrays(mats, {m: d[m] for m in g.active}, beta, y))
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
    return PMLArrays(groups, e1, *mass_side_coefficients(e1, e2, e3, a, geom.memory_rows))


def element_d0(spec: PMLSpec, cp_q: jax.Array, host_quads: np.ndarray,
               unstretched_q: np.ndarray | None, dtype) -> jax.Array:
    """(nq,) d_0 [1/s] per section element: ``spec.d0_factor()`` times its Cp [m/s], but not
    above the host soil's largest Cp (``host_quads``, the elements on the outer side and bottom
    faces), and 0 on ``unstretched_q`` (nq,) bool (or None). JAX in ``cp_q``."""
    cp_d = cp_q
    if host_quads.size:
        cp_d = jnp.minimum(cp_q, jnp.max(cp_q[jnp.asarray(host_quads)]))
    d0_q = (spec.d0_factor() * cp_d).astype(dtype)
    if unstretched_q is not None and np.any(unstretched_q):
        d0_q = jnp.where(jnp.asarray(unstretched_q), jnp.zeros((), dtype), d0_q)
    return d0_q


def mass_side_coefficients(e1: jax.Array, e2: jax.Array, e3: jax.Array, alpha: float,
                           memory_rows: tuple) -> tuple:
    """(k1, k2, k3, k4) of the mass side ``m [u'' + e1 u' + k1 u + k2 U1 + k3 U2 + k4 U3]``
    from the nodal ``e1 = sum d``, ``e2 = sum_{i<j} d_i d_j``, ``e3 = d_x d_y d_z`` [1/s^k]
    (n2, nxn); k3 on ``memory_rows[0]``, k4 on ``memory_rows[1]`` (None where absent)."""
    a = alpha
    rows = memory_rows
    k3 = (a * a * e2 - 2 * a * e3)[jnp.asarray(rows[0])] if len(rows) >= 1 else None
    k4 = (a * a * e3)[jnp.asarray(rows[1])] if len(rows) >= 2 else None
    return e2 - a * e1, a * a * e1 - 2 * a * e2 + e3, k3, k4


def nodal_memory_force(arrays, U: tuple, memory_rows: tuple, mass: jax.Array) -> jax.Array:
    """Mass-side memory terms ``m (k2 U1 + k3 U2 + k4 U3)`` (3, n2, nxn) [N]: ``arrays`` has
    ``k2`` (n2, nxn) and ``k3``, ``k4`` on ``memory_rows`` (or None), ``U`` the nodal memory
    (U1 a full field, U2, U3 on the rows)."""
    f = arrays.k2[None] * U[0]
    for k, coef in ((1, arrays.k3), (2, arrays.k4)):
        if k < len(U):
            rows = jnp.asarray(memory_rows[k - 1])
            f = f.at[:, rows, :].add(coef[None] * U[k])
    return mass[None] * f


def update_nodal_memory(U_old: tuple, u0: jax.Array, u1: jax.Array, memory_rows: tuple,
                        order: int, alpha: float, dt: float) -> tuple:
    """The nodal memory ``U1 = G u``, ``U2 = G U1``, ``U3 = G U2`` at t_{n+1} from t_n
    (``G = 1 / (alpha + p)``, the trapezoidal rule of :meth:`PML.update`); ``order`` fields,
    U2 and U3 on ``memory_rows`` (U3's rows within U2's)."""
    dtype = u0.dtype
    h = jnp.asarray(dt, dtype)
    a = jnp.asarray(alpha, dtype)
    ca, cb = 1.0 - a * h / 2, 1.0 / (1.0 + a * h / 2)
    U_new = []
    src_old, src_new = u0, u1
    rows_prev = None  # U1 is a full field; U2, U3 live on memory_rows (U3's within U2's)
    for k in range(order):
        if k >= 1:
            rows = memory_rows[k - 1]
            pick = jnp.asarray(rows if rows_prev is None else np.searchsorted(rows_prev, rows))
            src_old, src_new = src_old[:, pick, :], src_new[:, pick, :]
            rows_prev = rows
        y = (ca * U_old[k] + h * 0.5 * (src_old + src_new)) * cb
        U_new.append(y)
        src_old, src_new = U_old[k], y
    return tuple(U_new)


def zero_relaxed_memory(mechanisms: int, relaxed_order: int, field_shape: tuple,
                        memory_rows: tuple, dtype) -> tuple | None:
    """The PML's ``Z`` at rest under constant Q: Z1 (3 L, n2, nxn) and, with ``relaxed_order``
    2, Z2 on U2's rows (3 L, n_rows, nxn); None without constant Q (``relaxed_order`` 0)."""
    if not relaxed_order:
        return None
    lz, nxn = 3 * mechanisms, field_shape[-1]
    return (jnp.zeros((lz,) + tuple(field_shape[1:]), dtype),) + tuple(
        jnp.zeros((lz, r.size, nxn), dtype) for r in memory_rows[: relaxed_order - 1])


def update_relaxed_memory(Z: tuple, anelastic: tuple | None, memory_rows: tuple, order: int,
                          alpha: float, dt: float) -> tuple:
    """(Z_{n+1}, zbar, Zbar) of a PML under constant Q: the nodal filters ``Z`` of the soil's
    memory fields (:func:`update_nodal_memory` of ``order``) from ``anelastic = (z_n,
    z_{n+1})`` (L, 3, ...), their mid-step average zbar (3 L, ...) and the filters' mid-step
    averages Zbar (padded with None to two), which relax the element memory's sources."""
    if anelastic is None:
        raise ValueError("a PML with constant Q needs the memory fields anelastic = "
                         "(z_n, z_{n+1}) in its memory update")
    z0, z1 = (z.reshape((-1,) + z.shape[2:]) for z in anelastic)
    Z_new = update_nodal_memory(Z, z0, z1, memory_rows, order, alpha, dt)
    Zbar = tuple(0.5 * (Z[k] + Z_new[k]) for k in range(len(Z_new))) + (None,)
    return Z_new, 0.5 * (z0 + z1), Zbar


def _gather(g: PMLGroup, f: jax.Array, rows: np.ndarray | None = None) -> jax.Array:
    """Element columns (nq_g, 24, ns_g) of field f (3, n2, nxn) for group g (dof 3*(4f+k)+c);
    ``rows``: where g's nodes are in f when f holds only some section-node rows."""
    sub = f[:, g.nodes if rows is None else rows, :]
    parts = []
    for s0, s1, _ in slab_runs(g.slabs):  # static slices (index gathers along x measure slower)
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
    for s0, s1, off in slab_runs(g.slabs):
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

    def __init__(self, mesh: ExtrudedMesh, spec: PMLSpec, geom: PMLGeometry,
                 mechanisms: int = 0):
        self.mesh, self.spec, self.geom = mesh, spec, geom
        self.order = max(geom.order, 1)
        self.mechanisms = int(mechanisms)
        # the element side reads U1 in every group and U2 in groups of two or three stretched
        # directions; U3 is the mass side's only, which does not relax
        self.relaxed_order = min(self.order, 2) if self.mechanisms else 0

    def subtract_forces(self, arrays: PMLArrays, memory: PMLMemory, r: jax.Array, u: jax.Array,
                        v: jax.Array, mass: jax.Array) -> jax.Array:
        """``r`` less the element, memory and diagonal-stiffness forces ``m k1 u_n`` at t_n."""
        r = r - self.force(arrays, memory, v) - self.nodal_force(arrays, memory, mass)
        return r - (mass * arrays.k1)[None] * u

    def diagonal(self, arrays: PMLArrays, dt) -> tuple[jax.Array, jax.Array]:
        """(e1 dt / 2, k1 dt^2 / 4) per node, (1, n2, nxn): the centred damping and the
        averaged stiffness of the stretching."""
        return (0.5 * dt * arrays.e1)[None], (0.25 * dt * dt * arrays.k1)[None]

    def update_memory(self, arrays: PMLArrays, memory: PMLMemory, u: jax.Array, u_new: jax.Array,
                      dt: float, anelastic: tuple | None = None) -> PMLMemory:
        """:meth:`update`; ``anelastic = (z_n, z_{n+1})``, the constant-Q memory fields
        (L, 3, n2, nxn), drive ``Z`` and relax psi's sources (None without constant Q)."""
        return self.update(arrays, memory, u, u_new, dt, anelastic)

    def beta_per_quad(self, arrays: PMLArrays, n_quads: int) -> np.ndarray:
        """(nq,) largest stabilising beta [s] of each section quad over its PML slabs (numpy,
        not traced; zeros without it): what :func:`explicit.damped_stable_time_step` needs."""
        out = np.zeros(n_quads)
        for g, ga in zip(self.geom.groups, arrays.groups, strict=True):
            if ga.beta is not None:
                b = np.asarray(ga.beta, dtype=np.float64).max(axis=1)
                out[g.quads] = np.maximum(out[g.quads], b)
        return out

    def zero_memory(self, dtype) -> PMLMemory:
        """Memory variables at rest: nodal U1 (3, n2, nxn), U2, U3 on ``geom.memory_rows``
        (3, n_rows, nxn), per group psi_j."""
        z = jnp.zeros(self.mesh.field_shape, dtype)
        nxn = self.mesh.n_x_nodes
        nodal = (z,) + tuple(jnp.zeros((3, r.size, nxn), dtype) for r in self.geom.memory_rows)
        psi = tuple(
            tuple(jnp.zeros((g.quads.size, 24, g.slabs.size), dtype) for _ in g.active)
            for g in self.geom.groups
        )
        Z = zero_relaxed_memory(self.mechanisms, self.relaxed_order, self.mesh.field_shape,
                                self.geom.memory_rows, dtype)
        return PMLMemory(nodal, psi, Z)

    def _relaxed(self, g: PMLGroup, ga: PMLGroupArrays, f: jax.Array, zf: jax.Array | None,
                 rows: np.ndarray | None = None) -> jax.Array:
        """Element columns (nq_g, 24, ns_g) of the field ``f`` (3, ...) less
        ``sum_l Y_l,e zf_l``, ``zf`` (3 L, ...) the same field of the memory fields z_l
        (None, or no ``ga.y``: ``f``'s); ``rows`` as :func:`_gather`'s."""
        fe = _gather(g, f, rows)
        if zf is None or ga.y is None:
            return fe
        y = ga.y.astype(fe.dtype)
        zs = zf.reshape((self.mechanisms, 3) + zf.shape[1:])
        for ll in range(self.mechanisms):
            fe = fe - y[ll][:, None, None] * _gather(g, zs[ll], rows)
        return fe

    def force(self, arrays: PMLArrays, mem: PMLMemory, v: jax.Array | None = None) -> jax.Array:
        """Element part of the PML force, sum of f_e (3, n2, nxn) [N] at the current step.

        With ``stiffness_xi > 0`` it includes the stabilising ``beta_e K_e v_e`` of the PML
        elements (``v`` the lagged velocity v_{n-1/2}, like the interior Rayleigh term).
        """
        U, Z = mem.U, mem.Z
        out = jnp.zeros(self.mesh.field_shape, U[0].dtype)
        for g, ga, psi in zip(self.geom.groups, arrays.groups, mem.psi, strict=True):
            mats, d = ga.mats, ga.d
            # constant Q: the stiffness side acts on the relaxed displacement (module
            # docstring of sem_pml.py, "Constant Q"); the stabilising beta on v
            u1 = self._relaxed(g, ga, U[0], None if Z is None else Z[0])
            # the per-element coefficients scale the products' outputs, not their inputs: a dot's
            # operand is materialised, so scaling it first cost one more pass over every gathered
            # column array; scaled outputs fuse into the one sum below
            fe = None
            if ga.beta is not None:
                if v is None:
                    raise ValueError("PML with stiffness_xi > 0: force() needs the velocity v")
                fe = ga.beta[:, None, :] * _mv(mats["K"], _gather(g, v))
            for m in g.active:
                t = d[m][:, None, :] * _mv(mats[f"T_{m}"], u1)
                fe = t if fe is None else fe + t
            if len(g.active) > 1:
                u2 = self._relaxed(g, ga, U[1], None if Z is None else Z[1], g.u2_local)
                for i, m in enumerate(g.active):
                    for nn in g.active[i + 1:]:
                        o = third_direction(m, nn)
                        fe = fe + (d[m] * d[nn])[:, None, :] * _mv(mats[f"{o}{o}"], u2)
            for j, p in zip(g.active, psi, strict=True):
                fe = fe - d[j][:, None, :] * _mv(mats[f"{j}{j}"], p)
            out = _scatter(g, fe, out)
        return out

    def nodal_force(self, arrays: PMLArrays, mem: PMLMemory, mass: jax.Array) -> jax.Array:
        """Mass-side memory terms ``m (k2 U1 + k3 U2 + k4 U3)`` (3, n2, nxn) [N]."""
        return nodal_memory_force(arrays, mem.U, self.geom.memory_rows, mass)

    def update(self, arrays: PMLArrays, mem: PMLMemory, u0: jax.Array, u1: jax.Array,
               dt: float, anelastic: tuple | None = None) -> PMLMemory:
        """Memory at t_{n+1} from memory at t_n and u_n, u_{n+1} (trapezoidal rule).

        ``y' + c y = z``: ``y_{n+1} = ((1 - c dt/2) y_n + dt (z_n + z_{n+1})/2) / (1 + c dt/2)``,
        second order, unconditionally stable for c >= 0, and zero gain at the Nyquist frequency.
        """
        dtype = u0.dtype
        h = jnp.asarray(dt, dtype)
        a = jnp.asarray(self.spec.alpha, dtype)
        U_old = mem.U
        U_new = update_nodal_memory(U_old, u0, u1, self.geom.memory_rows, self.order,
                                    self.spec.alpha, dt)
        # mid-step averages of u, U1, U2 drive the element memory
        ubar = 0.5 * (u0 + u1)
        Ubar = [0.5 * (U_old[k] + U_new[k]) for k in range(self.order)]
        Z_new, zbar, Zbar = None, None, (None, None)
        if self.relaxed_order:
            Z_new, zbar, Zbar = update_relaxed_memory(mem.Z, anelastic, self.geom.memory_rows,
                                                      self.relaxed_order, self.spec.alpha, dt)
        psi_new = []
        for g, ga, psi in zip(self.geom.groups, arrays.groups, mem.psi, strict=True):
            d = ga.d
            zu = self._relaxed(g, ga, ubar, zbar)
            z1 = (self._relaxed(g, ga, Ubar[0], Zbar[0]) if len(g.active) > 1 else None)
            z2 = (self._relaxed(g, ga, Ubar[1], Zbar[1], g.u2_local)
                  if len(g.active) > 2 else None)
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
        return PMLMemory(U_new, tuple(psi_new), Z_new)
