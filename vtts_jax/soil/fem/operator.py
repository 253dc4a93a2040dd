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

from vtts_jax.soil.fem import hex8, operator_grid
from vtts_jax.soil.mesh.types import ExtrudedMesh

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


def _element_columns(quads: np.ndarray, dtype) -> Callable[[jax.Array], jax.Array]:
    """``columns(u)``: the (nq, 24, nx) element dof values of the field u (3, n2, nx+1) for the
    section quads ``quads`` (nq, 4), local dof ``3 * (4 face + corner) + component``."""
    quads = jnp.asarray(np.asarray(quads), jnp.int32)
    nq = quads.shape[0]

    def columns(u):
        ug = u.astype(dtype)[:, quads, :]  # (3, nq, 4, nxn)
        ue = jnp.stack([ug[..., :-1], ug[..., 1:]], axis=0)  # (2 face, 3, nq, 4, nx)
        return jnp.transpose(ue, (2, 0, 3, 1, 4)).reshape(nq, 24, -1)  # dof 3*(4f+k)+c

    return columns


def combined_columns(columns: Callable, v, c, field_ndim: int, dtype) -> jax.Array:
    """``sum_j c_je columns(v_j)``: the element columns of the extra fields ``v`` weighted per
    element. ``v`` is one field (the layout of u, ``field_ndim`` axes) with ``c`` (nq,), or a
    stack of J fields (J, ...) with ``c`` (J, nq) (Rayleigh's v and the constant-Q memory
    fields of one product)."""
    c = c.astype(dtype)
    if v.ndim == field_ndim:
        return c[:, None, None] * columns(v)
    out = None
    for j in range(v.shape[0]):
        t = c[j][:, None, None] * columns(v[j])
        out = t if out is None else out + t
    return out


def _element_forces(mesh: ExtrudedMesh, quad_ids: np.ndarray | None, dtype):
    """Dense per-element product on the quads ``quad_ids`` (all if None): gather the (nq, 24, nx)
    element columns, one batched 24x24 product, pad-add along x, segment-sum over the nodes.

    Returns (f, nodes): ``f(u, ke, v=None, beta_q=None)`` gives the forces (3, len(nodes), nx+1)
    [N] on the section nodes ``nodes`` that those quads touch (all nodes if None), so a small
    subset costs only its own size; ``v`` one field with ``beta_q`` (nq,) or a stack (J, ...)
    with (J, nq) (:func:`combined_columns`).
    """
    all_quads = np.asarray(mesh.section_quads)
    ids = None if quad_ids is None else jnp.asarray(np.asarray(quad_ids), jnp.int32)
    sub = all_quads if quad_ids is None else all_quads[np.asarray(quad_ids)]
    if quad_ids is None:
        nodes, local = None, sub
        n_out = mesh.n_section_nodes
    else:
        nodes, inverse = np.unique(sub, return_inverse=True)
        local = inverse.reshape(sub.shape)
        n_out = len(nodes)
    seg = jnp.asarray(local.ravel(), jnp.int32)
    nq = len(sub)
    columns = _element_columns(sub, dtype)

    def f(u, ke, v=None, beta_q=None):
        if ids is not None:
            ke = ke[ids]
            beta_q = None if beta_q is None else beta_q[..., ids]
        ue = columns(u)
        if v is not None:
            # per-element Rayleigh stiffness damping (and the constant-Q memory) rides on the
            # same product: K_e u_e + beta_e K_e v_e = K_e (u_e + beta_e v_e), one matmul and
            # one scatter
            ue = ue + combined_columns(columns, v, beta_q, u.ndim, dtype)
        fe = jnp.einsum("qab,qbi->qai", ke.astype(dtype), ue)
        fe = fe.reshape(nq, 2, 4, 3, -1)
        fn = jnp.pad(fe[:, 0], ((0, 0), (0, 0), (0, 0), (0, 1))) + jnp.pad(
            fe[:, 1], ((0, 0), (0, 0), (0, 0), (1, 0))
        )  # (nq, 4, 3, nxn)
        out = jax.ops.segment_sum(fn.reshape(nq * 4, 3, -1), seg, num_segments=n_out)
        return jnp.transpose(out, (1, 0, 2))

    return f, nodes


def _internal_force_grid(mesh: ExtrudedMesh, grid: operator_grid.BoxGrid, dtype) -> Callable:
    """Box cells by the parity-block stencil (``operator_grid``), the other quads densely."""
    boxes = operator_grid.make_grid_force(mesh, grid, dtype)
    if len(grid.general):
        rest, nodes = _element_forces(mesh, grid.general, dtype)
        nodes = jnp.asarray(nodes, jnp.int32)

        def forward(u, ke, v=None, beta_q=None):
            return boxes(u, ke, v, beta_q).at[:, nodes, :].add(rest(u, ke, v, beta_q))
    else:
        forward = boxes
    return forward


def _bilinear_derivatives(mesh: ExtrudedMesh, forward: Callable, dtype) -> Callable:
    """``forward`` (any layout) with its derivatives written out instead of traced.

    ``f(u, Ke) = K(Ke) u`` is bilinear, and ``f(u, Ke, v, beta) = sum_e K_e (u_e + beta_e v_e)``
    linear in each of u, v, Ke and beta (v may be a stack of J fields with beta (J, nq):
    ``sum_e K_e (u_e + sum_j beta_je v_je)``, each field's transpose its own;
    ``f(u, Ke, memory=z, y_q=Y)`` is that stack with v_l = z_l, beta_l = -Y_l, the constant-Q
    relaxation). The JVP is the sum of the linear maps in each tangent,
    and each map is a ``linear_call`` with its transpose given:

    * in u (and v): K is symmetric, so the transpose is K itself (``forward`` again; v's is
      ``sum_e beta_e K_e ct_e``);
    * in Ke: ``ct_Ke[q] = sum_x ct_e (u_e + beta_e v_e)^T`` over the slabs of quad q;
    * in beta: ``ct_beta[q] = sum_x ct_e^T K_e v_e``.

    Forward mode evaluates ``forward``; reverse mode evaluates these transposes, never the
    autodiff transpose of the layout's kernel, which on XLA's CPU backend costs two to four
    orders of magnitude more than the product itself (docs/calibration.md, "Reverse mode").
    The residuals are the inputs (u, v per step; Ke, beta are loop constants of the solver's
    scan). For the grid layout the Ke cotangent is the dense one: exact along every
    perturbation that keeps each element's reflection symmetry, which every change of the
    materials does.
    """
    from jax.custom_derivatives import linear_call

    _register_linear_call_batching()
    columns = _element_columns(mesh.section_quads, dtype)

    def ke_cotangent(ct, w):
        return jnp.einsum("qai,qbi->qab", columns(ct), w)

    # ---- f(u, Ke) ----
    @jax.custom_jvp
    def f2(u, ke):
        return forward(u, ke)

    @f2.defjvp
    def f2_jvp(primals, tangents):
        u, ke = primals
        du, dke = tangents
        out = forward(u, ke)
        symmetric = lambda k, x: forward(x, k)  # noqa: E731  (K is its own transpose)
        t = linear_call(symmetric, symmetric, ke, du)
        t = t + linear_call(
            lambda uu, dk: forward(uu, dk),
            lambda uu, ct: ke_cotangent(ct, columns(uu)).astype(ke.dtype),
            u, dke)
        return out, t

    # ---- f(u, Ke, v, beta) ----
    @jax.custom_jvp
    def f4(u, ke, v, beta_q):
        return forward(u, ke, v, beta_q)

    @f4.defjvp
    def f4_jvp(primals, tangents):
        u, ke, v, beta_q = primals
        du, dke, dv, dbeta = tangents
        out = forward(u, ke, v, beta_q)

        def uv(res, x):
            k, b = res
            return forward(x[0], k, x[1], b)

        def extra_transpose(y, k, b):
            # the map v -> sum_e b_e K_e v_e is its own transpose (K_e symmetric), per field
            zero = jnp.zeros_like(y)
            if b.ndim == 1:
                return forward(zero, k, y, b)
            return jnp.stack([forward(zero, k, y, b[j]) for j in range(b.shape[0])])

        def uv_t(res, y):
            k, b = res
            return forward(y, k), extra_transpose(y, k, b)

        t = linear_call(uv, uv_t, (ke, beta_q), (du, dv))

        def in_ke(res, dk):
            uu, vv, b = res
            return forward(uu, dk, vv, b)

        def in_ke_t(res, ct):
            uu, vv, b = res
            w = columns(uu) + combined_columns(columns, vv, b, uu.ndim, dtype)
            return ke_cotangent(ct, w).astype(ke.dtype)

        t = t + linear_call(in_ke, in_ke_t, (u, v, beta_q), dke)

        def in_beta(res, db):
            k, uu, vv = res
            return forward(jnp.zeros_like(uu), k, vv, db)

        def in_beta_t(res, ct):
            k, uu, vv = res
            ctc = columns(ct)

            def one(vj):
                kv = jnp.einsum("qab,qbi->qai", k.astype(dtype), columns(vj))
                return jnp.einsum("qai,qai->q", ctc, kv)

            if vv.ndim == uu.ndim:
                return one(vv).astype(beta_q.dtype)
            return jnp.stack([one(vv[j]) for j in range(vv.shape[0])]).astype(beta_q.dtype)

        t = t + linear_call(in_beta, in_beta_t, (ke, u, v), dbeta)
        return out, t

    def f(u, ke, v=None, beta_q=None, memory=None, y_q=None):
        if memory is not None:
            # constant Q: K_U u - sum_l K_U^{Y_l} z_l = sum_e K_e (u_e - sum_l Y_le z_le)
            # (fem/attenuation.py), the memory fields as extra fields of the one product
            extra_v, extra_c = memory, -jnp.asarray(y_q)
            if v is not None:
                extra_v = jnp.concatenate([v[None].astype(memory.dtype), extra_v])
                extra_c = jnp.concatenate([jnp.asarray(beta_q)[None].astype(extra_c.dtype),
                                           extra_c])
            return f4(u, ke, extra_v, extra_c)
        if v is None:
            return f2(u, ke)
        return f4(u, ke, v, beta_q)

    return f


def _register_linear_call_batching() -> None:
    """Give ``linear_call`` a batching rule: evaluate its callee under ``vmap``.

    JAX has none, so ``vmap`` of a derivative of the internal force (``jacfwd``, ``jacrev``, the
    calibration's vmapped forward mode) would fail. Inlining the callee is exact; it only drops
    the custom transpose for a transpose taken outside the ``vmap``, where autodiff's applies.
    """
    from jax._src import core
    from jax._src.custom_derivatives import linear_call_p
    from jax._src.interpreters import batching

    if linear_call_p in batching.fancy_primitive_batchers:
        return

    def rule(args, dims, *, callee, transpose_thunk, num_callee_consts, num_res):
        fun = core.jaxpr_as_fun(callee)
        axes = tuple(dims)  # None: not mapped
        out = jax.vmap(fun, in_axes=axes)(*args)
        return out, [0] * len(out)

    batching.primitive_batchers[linear_call_p] = rule


LAYOUTS = ("auto", "grid", "naive")


def make_internal_force(
    mesh: ExtrudedMesh, dtype=jnp.float32, layout: str = "auto"
) -> Callable[..., jax.Array]:
    """The matrix-free internal force ``f(u, Ke) = K u`` (or ``K u + sum_e beta_e K_e v``).

    Args:
        mesh: the extruded mesh.
        dtype: compute dtype (float32 default; float64 needs ``jax.enable_x64``).
        layout: "naive": gather the (nq, 24, nx) element columns, one batched 24x24 product per
            element, pad-add along x, segment-sum over section nodes; correct for any per-quad
            24x24 matrices. "grid": the axis-aligned rectangular quads that tile a tensor grid
            of the section are done by a 3-point stencil along x of 3x3 parity blocks on the
            grid (``operator_grid``; 144 instead of 576 multiply-adds per element, no gather or
            scatter per element), the other quads as "naive"; it requires each box quad's Ke to
            be the element's own stiffness (symmetric under the element's reflections, as
            :func:`section_stiffness` gives), and falls back to "naive" if the section has no
            such grid. "auto" (default): "grid" where the section has one, else "naive".
            Other layouts (x-stencil of dense blocks, grouped GEMMs, banded blocked GEMMs,
            even/odd split) measured slower and are not provided; docs/soil_operator.md has the
            numbers.

    Returns:
        ``f(u, Ke)``: u (3, n2, nx+1) [m] in the canonical layout, Ke (nq, 24, 24) [N/m] from
        :func:`section_stiffness` (any per-quad values) -> K u (3, n2, nx+1) [N]. Pure,
        jit-able, differentiable in both arguments (K is symmetric, so the VJP in u is K v).
        ``f(u, Ke, v, beta_q)`` with v (3, n2, nx+1) [m/s] and beta_q (nq,) [s] adds the
        per-element Rayleigh stiffness-damping force ``sum_e beta_e K_e v`` [N] at no extra
        matmul or scatter (the element columns of u and v are combined before the product).
        ``f(u, Ke, v=None, beta_q=None, memory=z, y_q=Y)`` with the constant-Q memory fields z
        (L, 3, n2, nx+1) [m] and anelastic coefficients Y (L, nq) subtracts
        ``sum_e K_e sum_l Y_le z_le`` in the same product (``fem/attenuation.py``; Ke then holds
        the unrelaxed moduli).
    """
    if layout not in LAYOUTS:
        raise ValueError(f"layout must be one of {LAYOUTS}, got {layout!r}")
    if layout in ("auto", "grid"):
        grid = operator_grid.find_box_grid(mesh)
        if grid is not None:
            return _bilinear_derivatives(mesh, _internal_force_grid(mesh, grid, dtype), dtype)
    return _bilinear_derivatives(mesh, _element_forces(mesh, None, dtype)[0], dtype)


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

    # the arrays are arguments, not closed-over constants, so XLA does not constant-fold them
    @jax.jit
    def run(v0, ke, s, mask):
        def apply(v):
            return mask * s * internal_force(mask * s * v, ke)

        def body(_, v):
            w = apply(v)
            return w / jnp.linalg.norm(w)

        v = jax.lax.fori_loop(0, n_iter, body, v0 / jnp.linalg.norm(v0))
        return jnp.vdot(v, apply(v)) / jnp.vdot(v, v)

    v0 = mask * jax.random.normal(key, mesh.field_shape, dtype)
    return float(jnp.sqrt(run(v0, ke, s, mask)))
