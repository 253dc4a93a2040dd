"""Matrix-free hex8 elasticity on an extruded mesh: element stiffness, lumped mass, K u, stable dt.

Every 3D element is a section quad extruded by ``mesh.dx``; all x-slabs of one quad share one
24x24 stiffness matrix ``Ke[q]`` (local dof ``3 * local_node + component``, local nodes 0..3 at
the lower x-plane and 4..7 at the upper one, as ``mesh_types``). Nodal vector fields use the
canonical layout ``(3, n_section_nodes, n_x_nodes)`` with x innermost.

Equations and sources: docs/soil_operator.md.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from vtts_jax.soil import hex8
from vtts_jax.soil.mesh_types import ExtrudedMesh

FORMULATIONS = ("full", "incompatible")


def _float_dtype(*arrays):
    """The arrays' common dtype, float32 if they are not floating (ints, bools)."""
    dtype = jnp.result_type(*arrays)
    return dtype if jnp.issubdtype(dtype, jnp.floating) else jnp.dtype(jnp.float32)


def _geometry_parts(mesh: ExtrudedMesh) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Element parts for the distinct quad shapes of ``mesh`` and each quad's shape id."""
    rep, shape_id = hex8.unique_shapes(mesh)
    parts = hex8.element_parts(hex8.quad_coordinates(mesh)[rep], mesh.dx)
    return parts, shape_id


def section_stiffness(
    mesh: ExtrudedMesh, lam_q, mu_q, formulation: str = "incompatible"
) -> jax.Array:
    """Element stiffness of every section quad extruded by ``mesh.dx``.

    Args:
        mesh: the extruded mesh (geometry is static numpy).
        lam_q, mu_q: (nq,) Lame parameters of each section quad [Pa] (gather them from
            ``MaterialTable.lame()`` with ``mesh.section_material``); may be traced.
        formulation: "full" (2x2x2 Gauss; locks in bending) or "incompatible" (Wilson-Taylor
            incompatible modes, statically condensed to 24x24; no shear/bending locking).

    Returns:
        Ke: (nq, 24, 24) [N/m] in the dtype of ``lam_q`` (promoted with ``mu_q``), symmetric.
        Differentiable with respect to ``lam_q`` and ``mu_q``.
    """
    if formulation not in FORMULATIONS:
        raise ValueError(f"formulation must be one of {FORMULATIONS}, got {formulation!r}")
    lam_q = jnp.asarray(lam_q)
    mu_q = jnp.asarray(mu_q)
    dtype = _float_dtype(lam_q, mu_q)
    lam_q, mu_q = lam_q.astype(dtype), mu_q.astype(dtype)
    nq = mesh.n_section_quads
    if lam_q.shape != (nq,) or mu_q.shape != (nq,):
        raise ValueError(f"lam_q and mu_q must have shape ({nq},)")
    parts, shape_id = _geometry_parts(mesh)

    def combine(name: str) -> jax.Array:
        # gather the per-shape geometric part to quads, then scale by the per-quad modulus
        pl = jnp.asarray(parts[name + "_lam"], dtype)[shape_id]
        pm = jnp.asarray(parts[name + "_mu"], dtype)[shape_id]
        return lam_q[:, None, None] * pl + mu_q[:, None, None] * pm

    kuu = combine("uu")
    if formulation == "full":
        return kuu
    kua = combine("ua")
    kaa = combine("aa")
    # static condensation of the 9 internal (incompatible) dofs: Ke = Kuu - Kua Kaa^-1 Kau
    sol = jnp.linalg.solve(kaa, jnp.swapaxes(kua, 1, 2))
    ke = kuu - kua @ sol
    return 0.5 * (ke + jnp.swapaxes(ke, 1, 2))


def lumped_mass(mesh: ExtrudedMesh, rho_q) -> jax.Array:
    """Row-sum lumped nodal mass [kg], shape (n_section_nodes, n_x_nodes).

    ``rho_q`` (nq,) is the density of each section quad [kg/m^3]. Each element gives node a the
    mass ``rho * integral of N_a dV`` (= volume * rho / 8 for a parallelepiped). Differentiable
    with respect to ``rho_q``.
    """
    rho_q = jnp.asarray(rho_q)
    dtype = _float_dtype(rho_q)
    shares = hex8.quad_node_shares(mesh)  # (nq, 4) [m^2]
    per_length = jax.ops.segment_sum(
        (rho_q.astype(dtype)[:, None] * jnp.asarray(shares, dtype)).ravel(),
        jnp.asarray(np.asarray(mesh.section_quads).ravel()),
        num_segments=mesh.n_section_nodes,
    )  # [kg/m] per section node
    wx = np.full(mesh.n_x_nodes, mesh.dx)
    wx[0] = wx[-1] = mesh.dx / 2.0
    return per_length[:, None] * jnp.asarray(wx, dtype)[None, :]


# --------------------------------------------------------------------------------------------
# internal force K u


def _internal_force_naive(mesh: ExtrudedMesh, dtype) -> Callable:
    """Gather (nq, 24, nx) element columns, batched matmul, segment-sum scatter, pad-add in x."""
    quads = jnp.asarray(np.asarray(mesh.section_quads), jnp.int32)
    seg = jnp.asarray(np.asarray(mesh.section_quads).ravel(), jnp.int32)
    n2, nq = mesh.n_section_nodes, mesh.n_section_quads

    def f(u, ke):
        u = u.astype(dtype)
        ug = u[:, quads, :]  # (3, nq, 4, nxn)
        ue = jnp.stack([ug[..., :-1], ug[..., 1:]], axis=0)  # (2 face, 3, nq, 4, nx)
        ue = jnp.transpose(ue, (2, 0, 3, 1, 4)).reshape(nq, 24, -1)  # dof 3*(4f+k)+c
        fe = jnp.einsum("qab,qbi->qai", ke.astype(dtype), ue)
        fe = fe.reshape(nq, 2, 4, 3, -1)
        fn = jnp.pad(fe[:, 0], ((0, 0), (0, 0), (0, 0), (0, 1))) + jnp.pad(
            fe[:, 1], ((0, 0), (0, 0), (0, 0), (1, 0))
        )  # (nq, 4, 3, nxn)
        out = jax.ops.segment_sum(fn.reshape(nq * 4, 3, -1), seg, num_segments=n2)
        return jnp.transpose(out, (1, 0, 2))

    return f


def quad_groups(mesh: ExtrudedMesh, min_group: int = 16):
    """Partition of the section quads into groups that share one element matrix.

    Quads with the same shape (up to translation) and the same material id have identical
    ``Ke`` when it comes from :func:`section_stiffness` with per-material Lame parameters.
    Returns (order (nq,) quad indices, groups [(start, stop, representative quad)] over
    ``order`` for groups of at least ``min_group`` quads, misc_start: ``order[misc_start:]``
    are the remaining quads, handled one matrix per quad).
    """
    _, shape_id = hex8.unique_shapes(mesh)
    mat = np.asarray(mesh.section_material, dtype=np.int64)
    key = shape_id.astype(np.int64) * (int(mat.max()) + 1) + mat
    _, inv, counts = np.unique(key, return_inverse=True, return_counts=True)
    inv = inv.reshape(-1)
    order: list[int] = []
    groups = []
    for g in np.flatnonzero(counts >= min_group):
        qs = np.flatnonzero(inv == g)
        groups.append((len(order), len(order) + qs.size, int(qs[0])))
        order.extend(qs.tolist())
    misc_start = len(order)
    order.extend(np.flatnonzero(counts[inv] < min_group).tolist())
    return np.asarray(order, dtype=np.int64), groups, misc_start


def _face_blocks(ke: jax.Array):
    """Split Ke (..., 24, 24) into its 12x12 face blocks (rows/cols local dof 3k + c of a face).

    Returns (A, B, Bt, C): A couples the lower face to itself, C the upper face to itself, B the
    lower-face rows to the upper-face columns and Bt = B^T the reverse.
    """
    k = ke.reshape(ke.shape[:-2] + (2, 12, 2, 12))
    return k[..., 0, :, 0, :], k[..., 0, :, 1, :], k[..., 1, :, 0, :], k[..., 1, :, 1, :]


def _banded_matrix(ke: jax.Array, block: int) -> jax.Array:
    """(12 b, 12 (b + 2)) matrix mapping planes i0-1 .. i0+b to the forces on planes i0 .. i0+b-1.

    Node plane i of a section quad receives ``B^T u_{i-1} + (A + C) u_i + B u_{i+1}`` from its two
    x-slabs (every slab of the quad has the same Ke), so ``block`` consecutive planes are one
    block-tridiagonal product.
    """
    a, b, bt, c = _face_blocks(ke)
    rows = []
    for p in range(block):
        blocks = [jnp.zeros_like(a)] * (block + 2)
        blocks[p], blocks[p + 1], blocks[p + 2] = bt, a + c, b
        rows.append(jnp.concatenate(blocks, axis=1))
    return jnp.concatenate(rows, axis=0)


def _internal_force_blocked(
    mesh: ExtrudedMesh, dtype, min_group: int, block: int
) -> Callable:
    """Grouped, x-blocked form: one large GEMM per group of quads with identical Ke.

    For a group, the columns of the GEMM are (quad, block of ``block`` node planes) and the rows
    the 12 (block + 2) displacements of the block and its two neighbour planes; the matrix is the
    banded ``_banded_matrix``. Compared with one 24x24 product per element this moves 18 + 12
    instead of 24 + 24 numbers per quad and node plane through the product and lets the GEMM run
    with 48 x 72 tiles (better use of the CPU's vector units), at 1.5x the flops. Quads in groups
    smaller than ``min_group`` (the distorted ones round a tunnel) take the per-element path.
    One segment-sum assembles all contributions over the section nodes.
    """
    n2, nxn = mesh.n_section_nodes, mesh.n_x_nodes
    order, groups, misc_start = quad_groups(mesh, min_group)
    quads_all = np.asarray(mesh.section_quads)
    gq, mq = order[:misc_start], order[misc_start:]
    ng, nm = gq.size, mq.size
    nb = -(-nxn // block)  # blocks of node planes along x
    pad_hi = nb * block + 1 - nxn  # zero planes after the last (and one before the first)
    quads_g = jnp.asarray(quads_all[gq], jnp.int32)
    quads_m = jnp.asarray(quads_all[mq], jnp.int32)
    seg = jnp.asarray(np.concatenate([quads_all[gq].ravel(), quads_all[mq].ravel()]), jnp.int32)
    reps = jnp.asarray([g[2] for g in groups], jnp.int32)
    gq_j, mq_j = jnp.asarray(gq, jnp.int32), jnp.asarray(mq, jnp.int32)

    def grouped(u, ke):
        up = jnp.pad(u, ((0, 0), (0, 0), (1, pad_hi)))  # plane i at index i + 1
        # window s of block beta holds node plane beta * block + s - 1
        win = jnp.stack(
            [up[:, :, s : s + (nb - 1) * block + 1 : block] for s in range(block + 2)]
        )  # (b + 2, 3, n2, nb)
        x = jnp.transpose(win[:, :, quads_g, :], (0, 3, 1, 2, 4))  # (b+2, 4, 3, ng, nb)
        x = x.reshape(12 * (block + 2), ng, nb)
        t_rep = jax.vmap(lambda k: _banded_matrix(k, block))(ke[reps])
        ys = []
        for gi, (s0, e0, _) in enumerate(groups):
            xg = x[:, s0:e0, :].reshape(12 * (block + 2), -1)
            ys.append((t_rep[gi] @ xg).reshape(12 * block, e0 - s0, nb))
        y = ys[0] if len(ys) == 1 else jnp.concatenate(ys, axis=1)  # rows (p, k, c)
        y = jnp.transpose(y.reshape(block, 4, 3, ng, nb), (3, 1, 2, 4, 0))
        y = y.reshape(ng * 4, 3, nb * block)[:, :, :nxn]
        # planes 0 and nx have one slab only: remove the C u_0 and A u_nx of the missing ones
        a, _, _, c = _face_blocks(ke[gq_j])
        u0 = jnp.transpose(u[:, quads_g, 0], (1, 2, 0)).reshape(ng, 12)
        u1 = jnp.transpose(u[:, quads_g, -1], (1, 2, 0)).reshape(ng, 12)
        e0 = jnp.einsum("qab,qb->qa", c, u0).reshape(ng * 4, 3)
        e1 = jnp.einsum("qab,qb->qa", a, u1).reshape(ng * 4, 3)
        return y.at[:, :, 0].add(-e0).at[:, :, -1].add(-e1)

    def per_element(u, ke):
        ug = u[:, quads_m, :]  # (3, nm, 4, nxn)
        ue = jnp.stack([ug[..., :-1], ug[..., 1:]], axis=0)
        ue = jnp.transpose(ue, (2, 0, 3, 1, 4)).reshape(nm, 24, -1)
        fe = jnp.einsum("qab,qbi->qai", ke[mq_j], ue).reshape(nm, 2, 4, 3, -1)
        fn = jnp.pad(fe[:, 0], ((0, 0), (0, 0), (0, 0), (0, 1))) + jnp.pad(
            fe[:, 1], ((0, 0), (0, 0), (0, 0), (1, 0))
        )
        return fn.reshape(nm * 4, 3, nxn)

    def f(u, ke):
        u = u.astype(dtype)
        ke = ke.astype(dtype)
        parts = []
        if ng:
            parts.append(grouped(u, ke))
        if nm:
            parts.append(per_element(u, ke))
        rows = parts[0] if len(parts) == 1 else jnp.concatenate(parts, axis=0)
        out = jax.ops.segment_sum(rows, seg, num_segments=n2)  # (n2, 3, nxn)
        return jnp.transpose(out, (1, 0, 2))

    return f


LAYOUTS = ("naive", "blocked")


def make_internal_force(
    mesh: ExtrudedMesh,
    dtype=jnp.float32,
    layout: str = "naive",
    min_group: int = 16,
    block: int = 4,
) -> Callable[[jax.Array, jax.Array], jax.Array]:
    """The matrix-free internal force ``f(u, Ke) = K u``.

    Args:
        mesh: the extruded mesh.
        dtype: compute dtype (float32 default; float64 needs ``jax.enable_x64``).
        layout: "naive" (default, the fastest measured on this project's 2-core CPU: one
            batched 24x24 product per element, any per-quad Ke; see docs/soil_operator.md) or
            "blocked" (one banded GEMM per group of >= ``min_group`` quads of equal shape and
            material id; it uses the group's first Ke for all its quads, so Ke must depend on
            a quad only through its shape and material, as it does for per-material
            properties; other quads as "naive"; slower on that CPU, kept for GPU-like
            back ends where large GEMMs are cheap).
        min_group: smallest group multiplied as one GEMM ("blocked" only).
        block: node planes per GEMM column ("blocked" only).

    Returns:
        ``f(u, Ke)``: u (3, n2, nx+1) [m] in the canonical layout, Ke (nq, 24, 24) [N/m] from
        :func:`section_stiffness` -> K u (3, n2, nx+1) [N]. Pure, jit-able, differentiable in
        both arguments (for "blocked", with respect to the Ke of each group's first quad).
    """
    if layout not in LAYOUTS:
        raise ValueError(f"layout must be one of {LAYOUTS}, got {layout!r}")
    if layout == "naive":
        return _internal_force_naive(mesh, dtype)
    if not (isinstance(block, int) and block >= 1):
        raise ValueError(f"block must be a positive int, got {block!r}")
    return _internal_force_blocked(mesh, dtype, int(min_group), block)


# --------------------------------------------------------------------------------------------
# stable time step


def _element_mass_shares(mesh: ExtrudedMesh, mass, rho_q=None) -> np.ndarray:
    """(nq, 4) share of each section node's mass given to each quad, per unit nodal mass.

    The element-eigenvalue bound holds for any split of the nodal mass into non-negative
    element parts that sum back to it; weighting by rho * integral(N) reproduces each
    element's own lumped mass, and without densities the volume weights do (homogeneous case).
    """
    shares = hex8.quad_node_shares(mesh)
    w = shares if rho_q is None else shares * np.asarray(rho_q, dtype=np.float64)[:, None]
    quads = np.asarray(mesh.section_quads)
    tot = np.zeros(mesh.n_section_nodes)
    np.add.at(tot, quads, w)
    return w / tot[quads]


def element_omega_max(mesh: ExtrudedMesh, ke, mass, rho_q=None) -> np.ndarray:
    """(nq,) largest circular frequency [rad/s] of each element with its part of the lumped mass.

    ``mass`` is the nodal mass (n2, nx+1) [kg] (e.g. :func:`lumped_mass`); every x-slab of a quad
    gets the share of each node's mass given by :func:`_element_mass_shares` (and half of an
    interior x-plane's mass to each neighbouring slab). The max over elements bounds the
    assembled omega_max from above.
    """
    ke = np.asarray(ke, dtype=np.float64)
    mass = np.asarray(mass, dtype=np.float64)
    quads = np.asarray(mesh.section_quads)
    frac = _element_mass_shares(mesh, mass, rho_q)  # (nq, 4)
    # mass of x-plane i given to one adjacent slab: all of it at the ends, half inside.
    wx = np.full(mesh.n_x_nodes, 0.5)
    wx[0] = wx[-1] = 1.0
    m_node = mass * wx[None, :]  # (n2, nxn)
    m_lo = m_node[quads][:, :, :-1] * frac[:, :, None]  # (nq, 4, nx)
    m_hi = m_node[quads][:, :, 1:] * frac[:, :, None]
    # the slab with the smallest mass per node is the critical one for each quad: take the
    # elementwise minimum over slabs (a smaller diagonal mass only raises the eigenvalue).
    me = np.concatenate([m_lo.min(axis=2), m_hi.min(axis=2)], axis=1)  # (nq, 8)
    if np.any(me <= 0):
        raise ValueError("non-positive nodal mass")
    s = np.repeat(1.0 / np.sqrt(me), 3, axis=1)  # (nq, 24)
    a = ke * s[:, :, None] * s[:, None, :]
    return np.sqrt(np.maximum(np.linalg.eigvalsh(a)[:, -1], 0.0))


def stable_time_step(mesh: ExtrudedMesh, ke, mass, rho_q=None) -> float:
    """Stable step of undamped central differences, ``2 / omega_bound`` [s].

    ``omega_bound`` = max over elements of :func:`element_omega_max`, a rigorous upper bound of
    the assembled system's highest frequency for a lumped (diagonal) mass: with
    ``M = sum_e M_e`` and ``K_e <= w_e^2 M_e``, ``u^T K u <= max_e w_e^2 u^T M u``.
    ``rho_q`` (nq,) [kg/m^3], if given, makes the element masses the elements' own lumped masses
    (tighter at material interfaces); the bound holds either way. Not traced (returns a float).
    Rayleigh stiffness damping beta K shortens the stable step further (the caller's business).
    """
    return float(2.0 / element_omega_max(mesh, ke, mass, rho_q).max())


def power_iteration_omega_max(
    mesh: ExtrudedMesh,
    ke,
    mass,
    *,
    n_iter: int = 300,
    key: jax.Array | None = None,
    constraint_mask=None,
    internal_force: Callable | None = None,
) -> float:
    """Estimate of the highest circular frequency [rad/s] of ``M^-1 K`` by power iteration.

    Iterates ``v <- M^-1/2 K M^-1/2 v`` (symmetric form) ``n_iter`` times from a random start and
    returns ``sqrt`` of the final Rayleigh quotient, a lower bound that converges to omega_max.
    ``constraint_mask`` (3, n2, nx+1) of 0/1 restricts to free dofs (Dirichlet / symmetry).
    """
    if internal_force is None:
        internal_force = make_internal_force(mesh, dtype=jnp.asarray(ke).dtype)
    ke = jnp.asarray(ke)
    dtype = ke.dtype
    key = jax.random.PRNGKey(0) if key is None else key
    m = jnp.broadcast_to(jnp.asarray(mass, dtype)[None], mesh.field_shape)
    s = 1.0 / jnp.sqrt(m)
    mask = jnp.ones(mesh.field_shape, dtype) if constraint_mask is None else jnp.asarray(
        constraint_mask, dtype
    )

    def apply(v):
        return mask * s * internal_force(mask * s * v, ke)

    def body(_, v):
        w = apply(v)
        return w / jnp.linalg.norm(w)

    @jax.jit
    def run(v0):
        v = jax.lax.fori_loop(0, n_iter, body, v0 / jnp.linalg.norm(v0))
        return jnp.vdot(v, apply(v)) / jnp.vdot(v, v)

    v0 = mask * jax.random.normal(key, mesh.field_shape, dtype)
    return float(jnp.sqrt(run(v0)))
