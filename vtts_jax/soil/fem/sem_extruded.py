"""Spectral elements of order N on the extruded layout: a 2D GLL section mesh times GLL along x.

The order-N extruded mesh is today's bilinear ``ExtrudedMesh`` with Gauss-Lobatto-Legendre
nodes placed inside every section quad ((N+1)^2 per quad, nodes on shared edges and corners
numbered once) and inside every x-slab (N+1 per slab, the slab end nodes shared, so
``nxn = N * n_slabs + 1``). Nodal vector fields keep the canonical layout
``(3, n_section_nodes, n_x_nodes)`` with x innermost (``mesh/types.py``).

A 3D element is (section element q, slab s); its local node (a, b, c) sits at the section
reference point (xi_a, eta_b) of quad q and at the x reference point zeta_c of slab s. The map
is ``(y, z) = F_q(xi, eta)`` (bilinear: the section quads are straight-sided) and
``x = x_s + (1 + zeta) dx / 2``, so the 3D Jacobian is block diagonal: the section Jacobian
``J2`` (2 x 2) and the constant ``dx / 2``. Every geometric factor therefore depends on the
section element only, and is stored per (q, a, b) [, c]: a factor n_slabs less memory than
the generic ``sem.py`` per-3D-element factors.

Materials are per section quad (constant along x, as everywhere in the soil model): Lame
parameters ``lam_q, mu_q`` [Pa] and density ``rho_q`` [kg/m^3].

Equations: docs/soil_sem.md, "The extruded layout".
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from vtts_jax.soil.fem import gll
from vtts_jax.soil.mesh.types import ExtrudedMesh


@dataclass(frozen=True)
class ExtrudedSem:
    """An extruded mesh of order-N spectral elements (numpy; static, never traced).

    Attributes:
        order: N >= 1.
        section_nodes: (n2N, 2) float64, (y, z) of each section GLL node [m]. The first n2
            are the bilinear mesh's section nodes, in its order (corners keep their numbers).
        section_elements: (nq, N+1, N+1) int, section node of local node (a, b); a runs along
            the quad's first edge (q0 -> q1), b along its last (q0 -> q3).
        section_material: (nq,) int, material index per section element.
        x_nodes: (nxn,) float64, x of each GLL node plane [m], nxn = N * n_slabs + 1.
        dx: slab width along x [m].
        n_slabs: number of x-slabs.
        skeleton: the bilinear mesh it was built from (its corners, quads, material names,
            symmetry and node sets), or None.
    """

    order: int
    section_nodes: np.ndarray
    section_elements: np.ndarray
    section_material: np.ndarray
    x_nodes: np.ndarray
    dx: float
    n_slabs: int
    skeleton: ExtrudedMesh | None = None

    @property
    def symmetric_y0(self) -> bool:
        """A half model (y >= 0) whose plane y = 0 is a symmetry plane (the skeleton's)."""
        return bool(self.skeleton is not None and self.skeleton.symmetric_y0)

    @property
    def material_names(self) -> tuple[str, ...]:
        return () if self.skeleton is None else tuple(self.skeleton.material_names)

    @property
    def node_sets(self) -> dict[str, np.ndarray]:
        """The skeleton's named section-node sets with the GLL nodes of every section edge
        whose two corners are in the set added (sorted section-node indices)."""
        if self.skeleton is None:
            return {}
        n = self.order
        el = self.section_elements
        # the four edges of each element as (corner, corner, local (a, b) of its nodes)
        edges = (
            (el[:, 0, 0], el[:, n, 0], el[:, :, 0]),
            (el[:, n, 0], el[:, n, n], el[:, n, :]),
            (el[:, 0, n], el[:, n, n], el[:, :, n]),
            (el[:, 0, 0], el[:, 0, n], el[:, 0, :]),
        )
        out = {}
        for name, nodes in self.skeleton.node_sets.items():
            members = np.zeros(self.n_section_nodes, bool)
            members[np.asarray(nodes, np.int64)] = True
            for c0, c1, line in edges:
                both = members[c0] & members[c1]
                members[line[both].ravel()] = True
            out[name] = np.flatnonzero(members)
        return out

    @property
    def n_x_elements(self) -> int:
        return self.n_slabs

    @property
    def section_quads(self) -> np.ndarray:
        """(nq, 4) corner nodes of each section element, counter-clockwise as the skeleton's
        quads (local (0, 0), (N, 0), (N, N), (0, N)): element adjacency by shared corners."""
        n, el = self.order, self.section_elements
        return np.stack([el[:, 0, 0], el[:, n, 0], el[:, n, n], el[:, 0, n]], axis=1)

    @property
    def n_section_quads(self) -> int:
        """Section elements (the name the hex8 set-up's helpers use)."""
        return self.n_section_elements

    @property
    def n_elements(self) -> int:
        """3D elements (section elements x slabs)."""
        return self.n_section_elements * self.n_slabs

    @property
    def n_section_nodes(self) -> int:
        return int(self.section_nodes.shape[0])

    @property
    def n_section_elements(self) -> int:
        return int(self.section_elements.shape[0])

    @property
    def n_x_nodes(self) -> int:
        return int(self.x_nodes.shape[0])

    @property
    def n_nodes(self) -> int:
        """Nodes of the 3D mesh (n2N x nxn), as ``ExtrudedMesh.n_nodes``."""
        return self.n_section_nodes * self.n_x_nodes

    @property
    def field_shape(self) -> tuple[int, int, int]:
        """Shape of a nodal vector field, (3, n2N, nxn)."""
        return (3, self.n_section_nodes, self.n_x_nodes)

    @property
    def n_dofs(self) -> int:
        return 3 * self.n_section_nodes * self.n_x_nodes

    @classmethod
    def from_extruded(cls, mesh: ExtrudedMesh, order: int) -> ExtrudedSem:
        """Order-N GLL nodes in every (straight-sided) section quad and every x-slab of ``mesh``.

        Numbering is topological, never by coordinates: corners keep the bilinear mesh's node
        numbers; an edge's N - 1 interior nodes are numbered once, in the direction from its
        lower to its higher corner number, and a quad that runs the edge the other way takes
        them reversed (the GLL points are symmetric, so both quads put them at the same place);
        each quad's (N-1)^2 interior nodes come last. Coordinates are the bilinear map of the
        quad at the GLL points (an edge's nodes depend only on its two corners, so the two
        quads sharing it agree to round-off; the first quad's values are kept).
        """
        n = int(order)
        xi, _ = gll.nodes_weights(n)
        p = n + 1
        quads = np.asarray(mesh.section_quads, dtype=np.int64)
        corners = np.asarray(mesh.section_nodes, dtype=np.float64)
        nq, n2 = quads.shape[0], corners.shape[0]
        elements = -np.ones((nq, p, p), dtype=np.int64)
        coords = [corners]
        next_id = n2
        edges: dict[tuple[int, int], np.ndarray] = {}
        # local (a, b) of the quad's corners q0..q3 at reference (-1,-1), (1,-1), (1,1), (-1,1)
        corner_ab = ((0, 0), (n, 0), (n, n), (0, n))
        for q in range(nq):
            x_el = _bilinear_points(corners[quads[q]], xi)  # (p, p, 2)
            for k, (a, b) in enumerate(corner_ab):
                elements[q, a, b] = quads[q, k]
            for k in range(4):
                v0, v1 = int(quads[q, k]), int(quads[q, (k + 1) % 4])
                (a0, b0), (a1, b1) = corner_ab[k], corner_ab[(k + 1) % 4]
                # local positions t = 1..N-1 along the edge from corner k to corner k+1
                a_t = a0 + (a1 - a0) // n * np.arange(1, n)
                b_t = b0 + (b1 - b0) // n * np.arange(1, n)
                key = (min(v0, v1), max(v0, v1))
                if key not in edges:
                    ids = np.arange(next_id, next_id + n - 1)
                    next_id += n - 1
                    pts = x_el[a_t, b_t]
                    edges[key] = ids  # in the canonical (low -> high corner) direction
                    coords.append(pts if v0 < v1 else pts[::-1])
                ids = edges[key]
                elements[q, a_t, b_t] = ids if v0 < v1 else ids[::-1]
            inner = (n - 1) ** 2
            elements[q, 1:n, 1:n] = np.arange(next_id, next_id + inner).reshape(n - 1, n - 1)
            coords.append(x_el[1:n, 1:n].reshape(-1, 2))
            next_id += inner
        nodes = np.concatenate(coords, axis=0)
        assert nodes.shape[0] == next_id and elements.min() >= 0
        n_slabs = mesh.n_x_elements
        dx = mesh.dx
        x0 = float(mesh.x_nodes[0])
        slab = x0 + dx * np.arange(n_slabs)[:, None] + 0.5 * (1.0 + xi[None, :]) * dx
        x_nodes = np.concatenate([slab[:, :-1].ravel(), [float(mesh.x_nodes[-1])]])
        return cls(
            order=n,
            section_nodes=nodes,
            section_elements=elements,
            section_material=np.asarray(mesh.section_material).copy(),
            x_nodes=x_nodes,
            dx=float(dx),
            n_slabs=int(n_slabs),
            skeleton=mesh,
        )

    def surface_nodes(self, z_surface: float = 0.0) -> np.ndarray:
        """Section node indices on the free surface z = ``z_surface`` [m] (sorted by y).

        By coordinate, to 1e-9 of the section size: the bilinear map of an edge with both
        corners at z = 0 puts its GLL nodes at z = 0 exactly.
        """
        yz = self.section_nodes
        tol = 1e-9 * max(float(np.ptp(yz[:, 0])), float(np.ptp(yz[:, 1])), 1.0)
        idx = np.flatnonzero(np.abs(yz[:, 1] - z_surface) <= tol)
        return idx[np.argsort(yz[idx, 0], kind="stable")]


def _bilinear_points(quad_yz: np.ndarray, xi: np.ndarray) -> np.ndarray:
    """(p, p, 2) image of the GLL lattice (xi_a, xi_b) under the bilinear map of one quad
    (corners (4, 2) counter-clockwise, at reference (-1,-1), (1,-1), (1,1), (-1,1))."""
    s, t = xi[:, None], xi[None, :]
    shape = (
        0.25 * (1 - s) * (1 - t),
        0.25 * (1 + s) * (1 - t),
        0.25 * (1 + s) * (1 + t),
        0.25 * (1 - s) * (1 + t),
    )
    return sum(sk[..., None] * quad_yz[k] for k, sk in enumerate(shape))


@dataclass(frozen=True)
class ExtrudedSemGeometry:
    """Geometric factors per section element (numpy float64, never traced).

    Attributes:
        dmat: (N+1, N+1) GLL derivative matrix ``D[i, j] = l_j'(x_i)``.
        jac: (nq, N+1, N+1, 2, 2), ``jac[..., i, k] = d y_i / d xi_k`` [m] with
            (y_0, y_1) = (y, z) and (xi_0, xi_1) = (xi, eta).
        ginv: (2, 2, nq, N+1, N+1), ``ginv[k, j] = d xi_k / d y_j`` [1/m] (reference axis
            first, as ``sem.SemGeometry.ginv``).
        det: (nq, N+1, N+1), ``det J2`` [m^2].
        wdet: (nq, N+1, N+1, N+1), ``w_a w_b w_c det J2 dx / 2`` [m^3]: the quadrature weight of
            point (a, b, c) of every slab of section element q (the same for all slabs).
        dzeta_dx: ``2 / dx`` [1/m], the x-direction factor (the same everywhere).
    """

    dmat: np.ndarray
    jac: np.ndarray
    ginv: np.ndarray
    det: np.ndarray
    wdet: np.ndarray
    dzeta_dx: float

    @property
    def nbytes(self) -> int:
        """Bytes of the per-point factors as stored here (float64)."""
        return int(self.ginv.nbytes + self.wdet.nbytes)


def geometry(sem: ExtrudedSem) -> ExtrudedSemGeometry:
    """Section Jacobian, its inverse, det and the 3D weights (float64).

    ``J2[i, k] = d y_i / d xi_k`` is D applied along a (k = 0) and b (k = 1) to the section
    element's node coordinates: exact for the isoparametric map of the nodes. The 3D Jacobian
    is ``diag(dx/2, J2)`` (x along zeta; (y, z) along (xi, eta)), so ``det J = det J2 dx/2``
    and ``d zeta / d x = 2/dx``. Raises ValueError on a non-positive det J2 (a tangled or
    clockwise quad).
    """
    n = sem.order
    dmat = gll.derivative_matrix(n)
    _, w = gll.nodes_weights(n)
    yz = np.moveaxis(sem.section_nodes[sem.section_elements], -1, 0)  # (2, q, a, b)
    d_a = np.einsum("al,iqlb->iqab", dmat, yz)
    d_b = np.einsum("bl,iqal->iqab", dmat, yz)
    jac = np.stack([d_a, d_b], axis=-1)  # (i, q, a, b, k)
    jac = np.moveaxis(jac, 0, -2)  # (q, a, b, i, k)
    det = np.linalg.det(jac)
    if np.any(det <= 0.0):
        raise ValueError("section element with a non-positive Jacobian at a GLL point")
    ginv = np.moveaxis(np.linalg.inv(jac), (-2, -1), (0, 1))  # (k, j, q, a, b)
    w3 = w[:, None, None] * w[None, :, None] * w[None, None, :]
    wdet = det[..., None] * w3[None] * (0.5 * sem.dx)
    return ExtrudedSemGeometry(
        dmat=dmat, jac=jac, ginv=ginv, det=det, wdet=wdet, dzeta_dx=2.0 / sem.dx
    )


def _float_dtype(*arrays):
    dtype = jnp.result_type(*arrays)
    return dtype if jnp.issubdtype(dtype, jnp.floating) else jnp.dtype(jnp.float32)


def lumped_mass(sem: ExtrudedSem, rho_q, geom: ExtrudedSemGeometry | None = None) -> jax.Array:
    """Diagonal GLL mass [kg] per node, shape (n2N, nxn) (the same for all 3 components).

    ``M(j, ix) = sum_{q, s} rho_q w_a w_b det J2 w_c dx/2`` over the elements holding the node.
    Because rho is constant along x, this factorises exactly into a section mass
    ``m2(j) = sum_q rho_q w_a w_b det J2`` [kg/m] and an x weight ``mx(ix) = sum_s w_c dx/2``
    [m]: ``M = m2 mx^T``, assembled without forming any 3D element array. ``rho_q`` (nq,)
    [kg/m^3] (or a scalar); differentiable with respect to it.
    """
    geom = geometry(sem) if geom is None else geom
    rho_q = jnp.asarray(rho_q)
    dtype = _float_dtype(rho_q)
    nq, n = sem.n_section_elements, sem.order
    _, w = gll.nodes_weights(n)
    rho_q = jnp.broadcast_to(rho_q.astype(dtype), (nq,))
    w2det = jnp.asarray(geom.det * (w[:, None] * w[None, :])[None], dtype)  # (q, a, b) [m^2]
    m2 = jax.ops.segment_sum(
        (rho_q[:, None, None] * w2det).ravel(),
        jnp.asarray(sem.section_elements.ravel(), jnp.int32),
        num_segments=sem.n_section_nodes,
    )
    mx = np.zeros(sem.n_x_nodes)
    for s in range(sem.n_slabs):  # static numpy: shared slab ends get both halves
        mx[s * n : s * n + n + 1] += w * (0.5 * sem.dx)
    return m2[:, None] * jnp.asarray(mx, dtype)[None, :]


def _split_slabs(u, n: int, n_slabs: int):
    """(..., nxn) -> (..., n_slabs, N+1) by slicing (no gather): the first N nodes of each slab
    are a reshape of ``u[..., :-1]``, the last is the next slab's first (or the end node)."""
    head = u[..., :-1].reshape(*u.shape[:-1], n_slabs, n)
    tail = u[..., n::n][..., None]
    return jnp.concatenate([head, tail], axis=-1)


def _join_slabs(f, n: int):
    """Transpose of ``_split_slabs``: (..., n_slabs, N+1) -> (..., nxn), adding each slab's
    last-node value to the next slab's first node (shifted slices, no scatter)."""
    head, tail = f[..., :n], f[..., n]
    head = head.at[..., 1:, 0].add(tail[..., :-1])
    flat = head.reshape(*f.shape[:-2], -1)
    return jnp.concatenate([flat, tail[..., -1:]], axis=-1)


def _along(dmat: np.ndarray, x, axis: int):
    """``out[.., a, ..] = sum_l dmat[a, l] x[.., l, ..]`` along ``axis``, unrolled.

    The (N+1)^2 coefficients are Python constants, so XLA fuses the whole contraction (and
    its neighbours) into one elementwise loop. On the CPU this measured 2.3x to 6.5x (N = 2,
    4; two runs on a loaded machine) faster than ``einsum``, whose compiled form transposes
    and copies the 6-axis element arrays around small dots (docs/soil_sem.md). Zero
    coefficients are skipped.
    """
    p = dmat.shape[0]
    xs = [jax.lax.index_in_dim(x, ll, axis, keepdims=False) for ll in range(p)]
    rows = []
    for a in range(p):
        terms = [float(dmat[a, ll]) * xs[ll] for ll in range(p) if dmat[a, ll] != 0.0]
        rows.append(sum(terms[1:], terms[0]))
    return jnp.stack(rows, axis=axis)


CONTRACTIONS = ("unrolled", "einsum")


def make_internal_force(
    sem: ExtrudedSem,
    dtype=jnp.float32,
    geom: ExtrudedSemGeometry | None = None,
    contraction: str = "unrolled",
) -> Callable:
    """``f(u, lam_q, mu_q, v=None, beta_q=None) -> K u`` [N], matrix-free, sum-factorised.

    ``u`` (3, n2N, nxn) [m] in the canonical layout; ``lam_q, mu_q`` (nq,) [Pa] per section
    element (scalars broadcast; may be traced). With ``v`` (the layout of u) and ``beta_q``
    (nq,) [s] it returns ``K u + sum_e beta_e K_e v``, evaluated per element as
    ``K_e (u_e + beta_e v_e)`` (the solver core's per-element Rayleigh beta, ``explicit.py``);
    with ``memory`` (L, 3, n2N, nxn) [m] and ``y_q`` (L, nq) it subtracts
    ``sum_e K_e sum_l Y_le z_le`` in the same product (constant Q, ``fem/attenuation.py``).
    ``f.element_forces(ue, lam_q, mu_q)`` is the element part alone, on element arrays
    (3, nq, N+1, N+1, n_slabs, N+1) (or with 1 in place of n_slabs: one slab of every section
    element, as the element stable-step bound uses). Materials are arguments rather than closed
    over so that one compiled operator serves a calibration's changing materials (as the
    hex8 ``f(u, Ke)``). Steps, with element values laid out (i, q, a, b, s, c):

    1. gather: section nodes by index (``u[:, section_elements]``), x by slicing into slabs;
    2. reference gradient ``g_ik``: D along a, b and c (one (N+1)^4 contraction each);
    3. physical gradient: ``du_i/dx = (2/dx) g_i2``,
       ``du_i/dy_j = g_i0 G_0j + g_i1 G_1j`` (G per section element, broadcast over slabs);
    4. isotropic stress ``sigma = lam tr(eps) I + 2 mu eps``;
    5. flux ``F_i2 = wdet (2/dx) sigma_ix``, ``F_ik = wdet (sigma_iy G_k0 + sigma_iz G_k1)``;
    6. ``D^T`` along a, b, c, join the slabs (shifted adds) and scatter-add over section nodes.

    ``contraction``: how the 1D D contractions are done, "unrolled" (default: fused
    multiply-adds with constant coefficients, see ``_along``) or "einsum" (batched matmuls;
    kept for comparison and for accelerators, where it has not been measured yet). Both give
    the same K u to round-off.

    Pure JAX: jit-able, vmap-able, reverse-mode differentiable in u, lam_q and mu_q. The
    geometric factors are cast to ``dtype`` once, here (float64 needs ``jax.enable_x64``).
    """
    if contraction not in CONTRACTIONS:
        raise ValueError(f"contraction must be one of {CONTRACTIONS}, got {contraction!r}")
    geom = geometry(sem) if geom is None else geom
    n, ns, nq = sem.order, sem.n_slabs, sem.n_section_elements
    n2, nxn = sem.n_section_nodes, sem.n_x_nodes
    dmat = jnp.asarray(geom.dmat, dtype)
    # (k, j, q, a, b) -> broadcast over (s, c): trailing singleton axes
    g = jnp.asarray(geom.ginv, dtype)[..., None, None]
    # (q, a, b, c) -> (q, a, b, 1, c): the same weights in every slab
    wdet = jnp.asarray(geom.wdet, dtype)[:, :, :, None, :]
    hx = jnp.asarray(geom.dzeta_dx, dtype)
    sec = jnp.asarray(sem.section_elements, jnp.int32)
    sec_flat = sec.ravel()
    if contraction == "unrolled":
        d_np = np.asarray(geom.dmat)
        d_t = np.ascontiguousarray(d_np.T)

        def grad_k(x, axis):
            return _along(d_np, x, axis)

        def div_k(x, axis):
            return _along(d_t, x, axis)
    else:
        # D's row index is the output axis' label, l the contracted one
        grad_spec = {2: "al,iqlbsc->iqabsc", 3: "bl,iqalsc->iqabsc", 5: "cl,iqabsl->iqabsc"}
        div_spec = {2: "al,iqabsc->iqlbsc", 3: "bl,iqabsc->iqalsc", 5: "cl,iqabsc->iqabsl"}

        def grad_k(x, axis):
            return jnp.einsum(grad_spec[axis], dmat, x)

        def div_k(x, axis):
            return jnp.einsum(div_spec[axis], dmat, x)

    def element_forces(ue, lam_q, mu_q):
        """Element forces (i, q, a, b, s, c) of element displacements of the same layout."""
        lam = jnp.broadcast_to(jnp.asarray(lam_q).astype(dtype), (nq,))[:, None, None, None, None]
        mu = jnp.broadcast_to(jnp.asarray(mu_q).astype(dtype), (nq,))[:, None, None, None, None]
        g0, g1, g2 = grad_k(ue, 2), grad_k(ue, 3), grad_k(ue, 5)  # along a, b, c
        hxx = hx * g2  # du_i/dx (i = x, y, z along axis 0)
        hy = g0 * g[0, 0] + g1 * g[1, 0]  # du_i/dy
        hz = g0 * g[0, 1] + g1 * g[1, 1]  # du_i/dz
        # strain from the physical gradient H_ij, j = (x, y, z) <- (hxx, hy, hz)
        exx, eyy, ezz = hxx[0], hy[1], hz[2]
        gxy, gxz, gyz = hy[0] + hxx[1], hz[0] + hxx[2], hz[1] + hy[2]  # engineering shears
        ltr = lam * (exx + eyy + ezz)
        sxx, syy, szz = ltr + 2 * mu * exx, ltr + 2 * mu * eyy, ltr + 2 * mu * ezz
        sxy, sxz, syz = mu * gxy, mu * gxz, mu * gyz
        s_x = jnp.stack([sxx, sxy, sxz])  # sigma_ix
        s_y = jnp.stack([sxy, syy, syz])  # sigma_iy
        s_z = jnp.stack([sxz, syz, szz])  # sigma_iz
        f0 = wdet * (s_y * g[0, 0] + s_z * g[0, 1])
        f1 = wdet * (s_y * g[1, 0] + s_z * g[1, 1])
        f2 = wdet * hx * s_x
        return div_k(f0, 2) + div_k(f1, 3) + div_k(f2, 5)  # D^T along a, b, c

    def gather(u):
        return _split_slabs(jnp.asarray(u).astype(dtype)[:, sec], n, ns)  # (i, q, a, b, s, c)

    def internal_force(u, lam_q, mu_q, v=None, beta_q=None, memory=None, y_q=None):
        ue = gather(u)
        if beta_q is not None:
            # K u + sum_e beta_e K_e v = sum_e K_e (u_e + beta_e v_e): one product per element
            b = jnp.broadcast_to(jnp.asarray(beta_q).astype(dtype), (nq,))
            ue = ue + b[:, None, None, None, None] * gather(v)
        if memory is not None:
            # constant Q: K_U u - sum_l K_U^{Y_l} z_l = sum_e K_e (u_e - sum_l Y_le z_le)
            # (fem/attenuation.py); z (L, 3, n2N, nxn), y_q (L, nq)
            y = jnp.asarray(y_q).astype(dtype)
            for ll in range(y.shape[0]):  # one gather per mechanism, like u's
                ue = ue - y[ll][:, None, None, None, None] * gather(memory[ll])
        fe = element_forces(ue, lam_q, mu_q)
        fx = _join_slabs(fe, n).reshape(3, nq * (n + 1) ** 2, nxn)
        return jnp.zeros((3, n2, nxn), dtype).at[:, sec_flat].add(fx)

    internal_force.element_forces = element_forces
    return internal_force


def to_sem_mesh(sem: ExtrudedSem):
    """The same mesh as a generic ``sem.SemMesh`` (for tests and comparisons).

    Element number ``q * n_slabs + s``; local axes (a, b, c) along (xi, eta, zeta) = section
    a, section b, x, and coordinates (x, y, z), which is right-handed (``det = dx/2 det J2``).
    Global node ``j * nxn + ix``, so ``u.reshape(3, -1)`` of a (3, n2N, nxn) field is its
    (3, n_nodes) field.
    """
    from vtts_jax.soil.fem.sem import SemMesh

    n, ns, nxn = sem.order, sem.n_slabs, sem.n_x_nodes
    xi = n * np.arange(ns)[:, None] + np.arange(n + 1)[None, :]  # (s, c)
    ids = sem.section_elements[:, None, :, :, None] * nxn + xi[None, :, None, None, :]
    ids = ids.reshape(-1, n + 1, n + 1, n + 1)  # (q s, a, b, c)
    nodes = np.empty((sem.n_section_nodes, nxn, 3))
    nodes[:, :, 0] = sem.x_nodes[None, :]
    nodes[:, :, 1:] = sem.section_nodes[:, None, :]
    nodes = nodes.reshape(-1, 3)
    return SemMesh(order=n, x_e=nodes[ids], ids=ids, nodes=nodes)
