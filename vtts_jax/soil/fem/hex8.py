"""Geometric parts of the extruded hex8 element (plain numpy, float64, never traced).

An element is a section quad (counter-clockwise in (y, z)) extruded by ``dx`` along x. Its local
nodes 0..3 are the quad's nodes at the lower x-plane, 4..7 the same at the upper one; natural
coordinates (xi, eta, zeta) map to (x, y, z) with x depending on xi only and (y, z) on
(eta, zeta) only (a right prism), so the Jacobian is block diagonal.

For small-strain isotropic elasticity the constitutive matrix is ``D = lam * D_lam + mu * D_mu``
with ``D_lam = m m^T`` (m = (1, 1, 1, 0, 0, 0)) and ``D_mu = diag(2, 2, 2, 1, 1, 1)`` (Voigt order
xx, yy, zz, yz, xz, xy with engineering shear strains), so every stiffness block is linear in
(lam, mu). This module returns the lam- and mu-parts; ``operator.py`` combines them in JAX.

Incompatible modes (Wilson et al. 1973; Taylor, Beresford & Wilson 1976): three bubble shapes
``1 - xi^2, 1 - eta^2, 1 - zeta^2`` per displacement component (9 internal dofs) whose physical
derivatives use the Jacobian at the element centre and the weight ``det J0`` (Taylor's
correction). Then ``integral of B_inc dV = 0`` exactly, so a constant stress does no work on the
internal modes and the element passes the patch test on distorted meshes.
"""

from __future__ import annotations

import numpy as np

from vtts_jax.soil.mesh import quad
from vtts_jax.soil.mesh.types import ExtrudedMesh

# the section quad's own geometry (natural coordinates, Jacobian, areas) is in quad.py
GAUSS_1D = quad.GAUSS_1D

D_LAM = np.zeros((6, 6))
D_LAM[:3, :3] = 1.0
D_MU = np.diag([2.0, 2.0, 2.0, 1.0, 1.0, 1.0])


def quad_coordinates(mesh: ExtrudedMesh) -> np.ndarray:
    """(nq, 4, 2) (y, z) of each section quad's nodes [m]."""
    return np.asarray(mesh.section_nodes, dtype=np.float64)[np.asarray(mesh.section_quads)]


def _b_matrix(grad: np.ndarray) -> np.ndarray:
    """Strain-displacement matrix from shape-function gradients.

    grad: (..., 3, n) physical gradients (d/dx, d/dy, d/dz) of n shape functions.
    Returns (..., 6, 3n), dof index 3*a + component, Voigt order xx, yy, zz, yz, xz, xy.
    """
    n = grad.shape[-1]
    b = np.zeros(grad.shape[:-2] + (6, 3 * n))
    gx, gy, gz = grad[..., 0, :], grad[..., 1, :], grad[..., 2, :]
    b[..., 0, 0::3] = gx
    b[..., 1, 1::3] = gy
    b[..., 2, 2::3] = gz
    b[..., 3, 1::3] = gz
    b[..., 3, 2::3] = gy
    b[..., 4, 0::3] = gz
    b[..., 4, 2::3] = gx
    b[..., 5, 0::3] = gy
    b[..., 5, 1::3] = gx
    return b


def quad_areas(mesh: ExtrudedMesh) -> np.ndarray:
    """(nq,) area of each section quad [m^2] (positive for counter-clockwise quads)."""
    return 0.5 * quad.signed_area2(quad_coordinates(mesh))


def quad_node_shares(mesh: ExtrudedMesh) -> np.ndarray:
    """(nq, 4) integral of each quad shape function over the quad [m^2] (row-sum lumping)."""
    return quad.shape_integrals(quad_coordinates(mesh))


def unique_shapes(mesh: ExtrudedMesh, rtol: float = 1e-9) -> tuple[np.ndarray, np.ndarray]:
    """Indices of geometrically distinct quads and, for every quad, its representative's index.

    Two quads are the same shape when their node coordinates relative to their node 0 agree to
    ``rtol`` times the section size (translation invariance of the element matrices).
    Returns (rep_quads (ns,), shape_id (nq,)) with ``rep_quads[shape_id[q]]`` a quad like q.
    """
    coords = quad_coordinates(mesh)
    rel = coords - coords[:, :1, :]
    scale = max(float(np.ptp(np.asarray(mesh.section_nodes), axis=0).max()), 1e-300)
    key = np.round(rel.reshape(len(rel), -1) / (rtol * scale)).astype(np.int64)
    _, rep, inv = np.unique(key, axis=0, return_index=True, return_inverse=True)
    return rep, inv.reshape(-1)


def gauss_b_matrices(coords: np.ndarray, dx: float):
    """Strain-displacement matrices at the 2x2x2 Gauss points of quads ``coords`` extruded by dx.

    Returns ``b`` (ns, 8, 6, 24) (compatible), ``b_inc`` (ns, 8, 6, 9) (incompatible modes, dof
    ``3 * mode + component``, with Taylor's centre-Jacobian correction) [1/m] and ``wdet``
    (ns, 8) the Gauss weight times det J [m^3]. Gauss point g = 4*i_xi + 2*i_eta + i_zeta.
    """
    ns = coords.shape[0]
    jac0, _ = quad.jacobian(coords, 0.0, 0.0)
    det0 = (dx / 2.0) * np.linalg.det(jac0)
    if np.any(det0 <= 0):
        raise ValueError("section quads must be counter-clockwise and non-degenerate")
    inv0 = np.linalg.inv(jac0)
    bs, bas, dets = [], [], []
    for xi in GAUSS_1D:
        for eta in GAUSS_1D:
            for zeta in GAUSS_1D:
                jac2, dn2 = quad.jacobian(coords, eta, zeta)
                det = (dx / 2.0) * np.linalg.det(jac2)
                if np.any(det <= 0):
                    raise ValueError("section quad with non-positive Jacobian at a Gauss point")
                n2 = quad.shape_functions(eta, zeta)  # (4,)
                grad2 = np.einsum("qij,jk->qik", np.linalg.inv(jac2), dn2)  # (ns, 2, 4) d/dy,dz
                nx = np.array([(1.0 - xi) / 2.0, (1.0 + xi) / 2.0])
                dnx = np.array([-0.5, 0.5]) * (2.0 / dx)
                grad = np.zeros((ns, 3, 8))
                for f in range(2):
                    grad[:, 0, 4 * f : 4 * f + 4] = dnx[f] * n2[None, :]
                    grad[:, 1:, 4 * f : 4 * f + 4] = nx[f] * grad2
                bs.append(_b_matrix(grad))
                # incompatible modes: natural derivatives of 1-xi^2, 1-eta^2, 1-zeta^2 mapped
                # with the centre Jacobian and reweighted by det0/det (Taylor's correction).
                dnat = np.diag([-2.0 * xi, -2.0 * eta, -2.0 * zeta])  # (3 natural, 3 modes)
                grad_a = np.zeros((ns, 3, 3))
                grad_a[:, 0, :] = (2.0 / dx) * dnat[0]
                grad_a[:, 1:, :] = np.einsum("qij,jk->qik", inv0, dnat[1:])
                grad_a *= (det0 / det)[:, None, None]
                bas.append(_b_matrix(grad_a))
                dets.append(det)
    return np.stack(bs, 1), np.stack(bas, 1), np.stack(dets, 1)


def element_parts(coords: np.ndarray, dx: float) -> dict[str, np.ndarray]:
    """lam- and mu-parts of the element blocks for quads ``coords`` (ns, 4, 2) extruded by dx.

    Returns float64 arrays: ``uu_lam, uu_mu`` (ns, 24, 24) (the fully integrated 2x2x2-Gauss
    stiffness is ``lam * uu_lam + mu * uu_mu``), ``ua_lam, ua_mu`` (ns, 24, 9) and ``aa_lam,
    aa_mu`` (ns, 9, 9) (the incompatible-mode coupling and internal blocks). Units: [m] (the
    stiffness is these times a modulus in Pa, giving N/m).
    """
    b, ba, wdet = gauss_b_matrices(coords, dx)
    parts = {}
    for name, d in (("lam", D_LAM), ("mu", D_MU)):
        parts["uu_" + name] = np.einsum("qgki,kl,qglj,qg->qij", b, d, b, wdet)
        parts["ua_" + name] = np.einsum("qgki,kl,qglj,qg->qij", b, d, ba, wdet)
        parts["aa_" + name] = np.einsum("qgki,kl,qglj,qg->qij", ba, d, ba, wdet)
    return parts
