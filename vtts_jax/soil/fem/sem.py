"""Spectral elements of order N for 3D isotropic elasticity: diagonal mass and matrix-free K u.

An element of order N has (N + 1)^3 nodes at the tensor-product Gauss-Lobatto-Legendre points
(``gll.py``) of the reference cube; local node (a, b, c) sits at (xi_a, xi_b, xi_c) and the
shape function is ``l_a(xi) l_b(eta) l_c(zeta)``. Elements are isoparametric: the map to
physical space is interpolated from the nodes' coordinates ``x_e`` (n_el, N+1, N+1, N+1, 3)
[m], so elements may be curved. Quadrature is on the same GLL points, which makes the mass
matrix exactly diagonal. ``ids`` (n_el, N+1, N+1, N+1) numbers the nodes globally; nodes shared
by neighbouring elements carry one number, and assembly adds their element contributions.

Nodal vector fields have the layout ``(3, n_nodes)`` (component first, as the hex8 operator's
``(3, ...)``). Materials are per element: Lame parameters ``lam_e, mu_e`` [Pa] (from
``MaterialTable.lame()`` gathered by element) and density ``rho_e`` [kg/m^3].

Equations and sources: docs/soil_sem.md (Komatitsch & Tromp 1999; Deville, Fischer & Mund
2002 for sum factorisation).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from vtts_jax.soil.fem import gll


@dataclass(frozen=True)
class SemMesh:
    """Hexahedral mesh of order-N elements.

    Attributes:
        order: N (1 is the trilinear hex with nodal quadrature).
        x_e: (n_el, N+1, N+1, N+1, 3) coordinates of each element's GLL nodes [m].
        ids: (n_el, N+1, N+1, N+1) global node number of each local node.
        nodes: (n_nodes, 3) coordinates of the global nodes [m].
    """

    order: int
    x_e: np.ndarray
    ids: np.ndarray
    nodes: np.ndarray

    @property
    def n_elements(self) -> int:
        return int(self.ids.shape[0])

    @property
    def n_nodes(self) -> int:
        return int(self.nodes.shape[0])


@dataclass(frozen=True)
class SemGeometry:
    """Geometric factors at the GLL points of every element (numpy float64, never traced).

    Attributes:
        dmat: (N+1, N+1) GLL derivative matrix ``D[i, j] = l_j'(x_i)``.
        ginv: (3, 3, n_el, N+1, N+1, N+1), ``ginv[k, j] = d xi_k / d x_j`` [1/m] (inverse
            Jacobian; reference axis k first so that it contracts like the reference gradient).
        det: (n_el, N+1, N+1, N+1) Jacobian determinant ``det(d x / d xi)`` [m^3].
        wdet: (n_el, N+1, N+1, N+1) ``w_a w_b w_c det J`` [m^3]: the quadrature weight of the
            point in physical space (their sum over an element is its volume to quadrature
            accuracy).
    """

    dmat: np.ndarray
    ginv: np.ndarray
    det: np.ndarray
    wdet: np.ndarray


def reference_gradient(dmat, f):
    """Derivatives of ``f`` (..., n_el, p, p, p) along the three reference axes.

    Sum factorisation: the 3D derivative of a tensor-product interpolant along xi is D applied
    along the first element axis only, (N+1)^4 flops per element and axis instead of (N+1)^6.
    Returns (..., 3, n_el, p, p, p) with the reference axis k before the element axis.
    Works for numpy and JAX arrays (``einsum`` of the array's own library).
    """
    xp = jnp if isinstance(f, jax.Array) else np
    g0 = xp.einsum("al,...elbc->...eabc", dmat, f)
    g1 = xp.einsum("bl,...ealc->...eabc", dmat, f)
    g2 = xp.einsum("cl,...eabl->...eabc", dmat, f)
    return xp.stack([g0, g1, g2], axis=-5)


def reference_divergence(dmat, flux):
    """Transpose of ``reference_gradient``: ``sum_k D_k^T flux[..., k, ...]``.

    ``flux`` (..., 3, n_el, p, p, p) -> (..., n_el, p, p, p): the weak form's test-function
    derivative, ``sum_q flux_k(q) d l_node / d xi_k (q)``, again one axis at a time.
    """
    xp = jnp if isinstance(flux, jax.Array) else np
    f0, f1, f2 = flux[..., 0, :, :, :, :], flux[..., 1, :, :, :, :], flux[..., 2, :, :, :, :]
    return (
        xp.einsum("al,...eabc->...elbc", dmat, f0)
        + xp.einsum("bl,...eabc->...ealc", dmat, f1)
        + xp.einsum("cl,...eabc->...eabl", dmat, f2)
    )


def geometry(mesh: SemMesh) -> SemGeometry:
    """Jacobian, its inverse and the weighted determinant at every GLL point (float64).

    ``J[i, k] = d x_i / d xi_k`` is the reference gradient of the interpolated coordinates, so
    it is exact for the isoparametric map. Raises ValueError on a non-positive determinant
    (a tangled or left-handed element).
    """
    n = mesh.order
    dmat = gll.derivative_matrix(n)
    _, w = gll.nodes_weights(n)
    x = np.moveaxis(np.asarray(mesh.x_e, dtype=np.float64), -1, 0)  # (3, e, a, b, c)
    jac = reference_gradient(dmat, x)  # (i, k, e, a, b, c)
    jac = np.moveaxis(jac, (0, 1), (-2, -1))  # (e, a, b, c, i, k)
    det = np.linalg.det(jac)
    if np.any(det <= 0.0):
        raise ValueError("element with a non-positive Jacobian determinant at a GLL point")
    ginv = np.moveaxis(np.linalg.inv(jac), (-2, -1), (0, 1))  # (k, j, e, a, b, c)
    w3 = w[:, None, None] * w[None, :, None] * w[None, None, :]
    return SemGeometry(dmat=dmat, ginv=ginv, det=det, wdet=det * w3[None])


def _float_dtype(*arrays):
    dtype = jnp.result_type(*arrays)
    return dtype if jnp.issubdtype(dtype, jnp.floating) else jnp.dtype(jnp.float32)


def lumped_mass(mesh: SemMesh, geom: SemGeometry, rho_e) -> jax.Array:
    """Diagonal mass [kg] per global node, shape (n_nodes,) (the same for all 3 components).

    With GLL quadrature on the GLL nodes, ``M_ab = sum_q rho w_q detJ_q l_a(q) l_b(q) =
    delta_ab rho_a w_a detJ_a``: the mass matrix is diagonal by construction (no lumping
    step). ``rho_e`` (n_el,) [kg/m^3]; differentiable with respect to it.
    """
    rho_e = jnp.asarray(rho_e)
    dtype = _float_dtype(rho_e)
    rho_e = jnp.broadcast_to(rho_e.astype(dtype), (mesh.n_elements,))
    me = rho_e[:, None, None, None] * jnp.asarray(geom.wdet, dtype)
    return jax.ops.segment_sum(
        me.ravel(), jnp.asarray(mesh.ids.ravel(), jnp.int32), num_segments=mesh.n_nodes
    )


def stress_flux(grad, lam, mu):
    """Isotropic Hooke's law, ``sigma = lam tr(eps) I + 2 mu eps``, ``eps = sym(grad)``.

    ``grad`` (3, 3, ...) physical displacement gradient ``du_i/dx_j``; ``lam, mu`` broadcast
    against its trailing axes [Pa]. Returns sigma (3, 3, ...) [Pa].
    """
    eps = 0.5 * (grad + jnp.swapaxes(grad, 0, 1))
    tr = eps[0, 0] + eps[1, 1] + eps[2, 2]
    return 2.0 * mu * eps + (lam * tr) * jnp.eye(3, dtype=grad.dtype)[:, :, None, None, None, None]


def make_element_force(geom: SemGeometry, dtype=jnp.float32) -> Callable:
    """``fe(ue, lam_e, mu_e) -> K_e u_e`` per element [N], before assembly.

    ``ue`` (3, n_el, N+1, N+1, N+1) element nodal displacements [m]; ``lam_e, mu_e`` (n_el,)
    [Pa]. Reference gradient by sum factorisation, physical gradient by the inverse Jacobian,
    stress, the flux ``F_ik = w detJ sigma_ij d xi_k/d x_j``, back through ``D^T`` along each
    axis. The geometric constants are cast to ``dtype`` once, here.
    """
    dmat = jnp.asarray(geom.dmat, dtype)
    ginv = jnp.asarray(geom.ginv, dtype)
    wdet = jnp.asarray(geom.wdet, dtype)
    n_el = geom.wdet.shape[0]

    def element_force(ue, lam_e, mu_e):
        lam = jnp.broadcast_to(jnp.asarray(lam_e).astype(dtype), (n_el,))[:, None, None, None]
        mu = jnp.broadcast_to(jnp.asarray(mu_e).astype(dtype), (n_el,))[:, None, None, None]
        gref = reference_gradient(dmat, ue.astype(dtype))  # (i, k, e, a, b, c)
        grad = jnp.einsum("ikeabc,kjeabc->ijeabc", gref, ginv)
        sigma = stress_flux(grad, lam, mu)
        flux = jnp.einsum("ijeabc,kjeabc->ikeabc", sigma, ginv) * wdet
        return reference_divergence(dmat, flux)  # (i, e, a, b, c)

    return element_force


def make_internal_force(mesh: SemMesh, geom: SemGeometry, dtype=jnp.float32) -> Callable:
    """``f(u, lam_e, mu_e) -> K u`` [N], matrix-free, in ``dtype``.

    ``u`` (3, n_nodes) [m]; ``lam_e, mu_e`` (n_el,) [Pa] (may be traced). Gathers the element
    values, applies ``make_element_force`` and scatter-adds to the global nodes. ``K`` is
    symmetric; the function is linear in u and in (lam_e, mu_e), jit-able, vmap-able and
    differentiable in all inputs (plain autodiff).
    """
    element_force = make_element_force(geom, dtype)
    ids = jnp.asarray(mesh.ids, jnp.int32)
    flat = ids.ravel()
    n_nodes = mesh.n_nodes

    def internal_force(u, lam_e, mu_e):
        fe = element_force(jnp.asarray(u).astype(dtype)[:, ids], lam_e, mu_e)
        return jnp.zeros((3, n_nodes), dtype).at[:, flat].add(fe.reshape(3, -1))

    return internal_force


def element_matrices(geom: SemGeometry, lam_e, mu_e, dtype=jnp.float64) -> np.ndarray:
    """Dense element stiffness matrices (n_el, 3 p^3, 3 p^3) [N/m], p = N + 1, local dof
    ``i * p^3 + (a * p + b) * p + c`` (component-major, as ``ue.reshape(3, n_el, -1)``).

    For tests and small eigenvalue studies only: the operator never forms them. Built by the
    element force on the 3 p^3 local unit vectors, all elements at once.
    """
    element_force = make_element_force(geom, dtype)
    p = geom.dmat.shape[0]
    n_el, n_loc = geom.wdet.shape[0], 3 * p**3

    def column(e_loc):
        ue = jnp.broadcast_to(e_loc.reshape(3, 1, p, p, p), (3, n_el, p, p, p))
        return jnp.moveaxis(element_force(ue, lam_e, mu_e).reshape(3, n_el, -1), 1, 0)

    cols = jax.jit(jax.vmap(column))(jnp.eye(n_loc, dtype=dtype))  # (col, e, i, abc)
    return np.moveaxis(np.asarray(cols).reshape(n_loc, n_el, n_loc), 0, 2)


# --------------------------------------------------------------------------------------------
# structured meshes for tests and verification


def _axis_coordinates(edges: np.ndarray, order: int) -> np.ndarray:
    """GLL node positions along one axis: element e's nodes at edges[e] + (1 + xi)/2 h_e, the
    shared end nodes once; length n_el * order + 1."""
    xi, _ = gll.nodes_weights(order)
    h = np.diff(edges)
    pts = edges[:-1, None] + 0.5 * (1.0 + xi[None, :]) * h[:, None]  # (n_el, N+1)
    return np.concatenate([pts[:, :-1].ravel(), edges[-1:]])


def box_mesh(
    lengths: tuple[float, float, float],
    counts: tuple[int, int, int],
    order: int,
    mapping: Callable[[np.ndarray], np.ndarray] | None = None,
) -> SemMesh:
    """Structured mesh of order-N elements on [0, Lx] x [0, Ly] x [0, Lz] [m].

    ``counts = (nx, ny, nz)`` equal elements per axis. Global nodes form the lattice
    (nx N + 1, ny N + 1, nz N + 1) with z innermost: node (I, J, K) is number
    ``(I * (ny N + 1) + J) * (nz N + 1) + K``; element (ex, ey, ez) is number
    ``(ex * ny + ey) * nz + ez`` and its local axes (a, b, c) run along (x, y, z).
    ``mapping`` (optional) moves the global nodes, ``(n, 3) -> (n, 3)`` [m]; the elements are
    then isoparametric images of the mapped nodes (curved for a non-affine map).
    """
    axes = [
        _axis_coordinates(np.linspace(0.0, float(length), int(n) + 1), order)
        for length, n in zip(lengths, counts, strict=True)
    ]
    shape = tuple(len(a) for a in axes)
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    nodes = grid if mapping is None else np.asarray(mapping(grid), dtype=np.float64)
    numbers = np.arange(len(nodes)).reshape(shape)
    loc = np.arange(order + 1)
    ex, ey, ez = (np.arange(int(n)) * order for n in counts)
    ii = ex[:, None, None, None, None, None] + loc[None, None, None, :, None, None]
    jj = ey[None, :, None, None, None, None] + loc[None, None, None, None, :, None]
    kk = ez[None, None, :, None, None, None] + loc[None, None, None, None, None, :]
    ids = numbers[ii, jj, kk].reshape(-1, order + 1, order + 1, order + 1)
    return SemMesh(order=int(order), x_e=nodes[ids], ids=ids, nodes=nodes)


def sine_mapping(
    lengths: tuple[float, float, float], amplitude: float
) -> Callable[[np.ndarray], np.ndarray]:
    """A smooth map of the box onto itself that curves every interior element.

    ``x_i' = x_i + A L_i sin(pi s_i) sin(pi s_j + pi/4) cos(pi s_k)`` with ``s = x / L`` and
    (i, j, k) cyclic (the phase and the cosine keep it far from any symmetry). Each component's
    shift vanishes on the two faces normal to it, so the boundary faces stay plane and in place
    and the domain is still the box: its volume is Lx Ly Lz exactly. ``amplitude``
    (dimensionless) below ~0.1 keeps the map one-to-one.
    """
    lengths = np.asarray(lengths, dtype=np.float64)

    def mapping(x: np.ndarray) -> np.ndarray:
        s = x / lengths
        out = x.copy()
        for i in range(3):
            j, k = (i + 1) % 3, (i + 2) % 3
            bump = np.sin(np.pi * s[:, i]) * np.sin(np.pi * s[:, j] + 0.25 * np.pi) * np.cos(
                np.pi * s[:, k]
            )
            out[:, i] += amplitude * lengths[i] * bump
        return out

    return mapping
