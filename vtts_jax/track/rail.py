"""The rail: Euler-Bernoulli beam elements with Hermite shape functions on discrete fasteners.

Degrees of freedom: per node (w [m], theta [rad]), nodes ``0..n_nodes-1`` at x = i*le, dof
``2i`` is w, ``2i+1`` is theta = dw/dx. Fasteners (spring k_f [N/m] + dashpot c_f [N*s/m] to a
rigid base) sit at every ``elements_per_span``-th node, node 0 and the last node included.

Symmetric banded matrices are kept in band storage ``band[i, k] = A[i, i + k - b]`` (half
bandwidth ``b``; 3 for the assembled beam). Everything here is pure JAX and differentiable in the
material and fastener values; index arrays are numpy (static shapes).

The Newmark step needs ``Khat^-1`` (Khat = K + a0 M + a1 C). It is not formed densely: its rows
decay exponentially away from the diagonal (the decay length is the smaller of
(EI/(a0 m))^(1/4) and the Winkler length), so it is truncated to a half bandwidth ``wd`` chosen
from a tolerance (:func:`choose_inverse_halfband`) and computed from small dense patches: one
period of interior rows (the rail is periodic with period one fastener span) and the rows near
each end (:func:`inverse_band`). It is applied as a block-tridiagonal matrix (:func:`BlockOp`),
which becomes a matrix-matrix product under ``vmap``.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np

B_BEAM = 3  # half bandwidth of the assembled Hermite beam matrices (2 dofs per node)


def hermite(xi, le):
    """Hermite cubic shape functions at local coordinate xi in [0, 1] for element length le [m].

    Returns (N1, N2, N3, N4) for (w1, theta1, w2, theta2); the paper's Eq. 10.
    """
    xi2 = xi * xi
    xi3 = xi2 * xi
    return jnp.stack(
        [1.0 - 3.0 * xi2 + 2.0 * xi3, le * (xi - 2.0 * xi2 + xi3), 3.0 * xi2 - 2.0 * xi3,
         le * (xi3 - xi2)],
        axis=-1,
    )


def element_stiffness(ei, le):
    """4x4 Euler-Bernoulli element stiffness [N/m, N, N*m] for bending stiffness ei [N*m^2]."""
    l2 = le * le
    k = jnp.array(
        [[12.0, 6.0 * le, -12.0, 6.0 * le],
         [6.0 * le, 4.0 * l2, -6.0 * le, 2.0 * l2],
         [-12.0, -6.0 * le, 12.0, -6.0 * le],
         [6.0 * le, 2.0 * l2, -6.0 * le, 4.0 * l2]]
    )
    return ei / le**3 * k


def element_mass_consistent(m, le):
    """4x4 consistent element mass for mass per length m [kg/m]."""
    l2 = le * le
    mm = jnp.array(
        [[156.0, 22.0 * le, 54.0, -13.0 * le],
         [22.0 * le, 4.0 * l2, 13.0 * le, -3.0 * l2],
         [54.0, 13.0 * le, 156.0, -22.0 * le],
         [-13.0 * le, -3.0 * l2, -22.0 * le, 4.0 * l2]]
    )
    return m * le / 420.0 * mm


def element_mass_lumped(m, le):
    """4x4 HRZ-lumped element mass: m le/2 per translation, m le^3/78 per rotation.

    HRZ (Hinton, Rock & Zienkiewicz 1976): the consistent diagonal scaled so the translational
    entries sum to the element mass; 4 l^2 * (m l / 312) = m l^3 / 78 for the rotations.
    """
    d = jnp.array([0.5 * le, le**3 / 78.0, 0.5 * le, le**3 / 78.0])
    return m * jnp.diag(d)


class RailMesh(eqx.Module):
    """Static geometry of the rail model (all numpy / Python: it fixes array shapes)."""

    n_nodes: int = eqx.field(static=True)
    element_length: float = eqx.field(static=True)
    elements_per_span: int = eqx.field(static=True)
    fastener_spacing: float = eqx.field(static=True)

    @property
    def n_dof(self) -> int:
        return 2 * self.n_nodes

    @property
    def n_elements(self) -> int:
        return self.n_nodes - 1

    @property
    def n_supports(self) -> int:
        return (self.n_nodes - 1) // self.elements_per_span + 1

    @property
    def length(self) -> float:
        return self.n_elements * self.element_length

    @property
    def support_nodes(self) -> np.ndarray:
        return np.arange(self.n_supports) * self.elements_per_span

    @property
    def support_x(self) -> np.ndarray:
        return self.support_nodes * self.element_length


def make_mesh(length_min: float, fastener_spacing: float, elements_per_span: int) -> RailMesh:
    """A rail of whole fastener spans, at least ``length_min`` [m] long, supports at both ends."""
    n_spans = max(int(math.ceil(length_min / fastener_spacing - 1e-9)), 1)
    return RailMesh(
        n_nodes=n_spans * elements_per_span + 1,
        element_length=fastener_spacing / elements_per_span,
        elements_per_span=elements_per_span,
        fastener_spacing=fastener_spacing,
    )


def _element_index(mesh: RailMesh):
    """Rows and band columns of the 16 entries of every element (numpy, static)."""
    e = np.arange(mesh.n_elements)
    g = 2 * e[:, None] + np.arange(4)[None, :]  # (ne, 4)
    rows = np.broadcast_to(g[:, :, None], (mesh.n_elements, 4, 4))
    cols = np.broadcast_to(g[:, None, :], (mesh.n_elements, 4, 4))
    return rows.reshape(-1), (cols - rows + B_BEAM).reshape(-1)


def assemble_band(mesh: RailMesh, ke):
    """Band storage (n_dof, 7) of the assembly of the same 4x4 element matrix ``ke``."""
    rows, cols = _element_index(mesh)
    vals = jnp.broadcast_to(ke, (mesh.n_elements, 4, 4)).reshape(-1)
    band = jnp.zeros((mesh.n_dof, 2 * B_BEAM + 1), dtype=vals.dtype)
    return band.at[rows, cols].add(vals)


def support_diagonal(mesh: RailMesh, value, dtype=None):
    """Diagonal (n_dof,) with ``value`` at the w dof of every support node, 0 elsewhere."""
    d = jnp.zeros(mesh.n_dof, dtype=dtype if dtype is not None else jnp.result_type(value))
    return d.at[2 * mesh.support_nodes].set(value)


def rail_matrices(mesh: RailMesh, ei, m, k_f, c_f, lumped: bool):
    """Stiffness (band), mass (band) and fastener damping (diagonal) of the rail.

    Args:
        ei: bending stiffness E*I [N*m^2]; m: mass per length rho*A [kg/m];
        k_f, c_f: fastener stiffness [N/m] and damping [N*s/m] per fastener (per rail).
        lumped: HRZ-lumped mass (needed by the explicit method) instead of consistent.
    Returns:
        (K_band, M_band, C_diag): K includes the fastener springs.
    """
    le = mesh.element_length
    kb = assemble_band(mesh, element_stiffness(ei, le))
    kb = kb.at[:, B_BEAM].add(support_diagonal(mesh, k_f, kb.dtype))
    me = element_mass_lumped(m, le) if lumped else element_mass_consistent(m, le)
    mb = assemble_band(mesh, me)
    cd = support_diagonal(mesh, c_f, kb.dtype)
    return kb, mb, cd


def band_matvec(band, x):
    """y = A x for A in band storage (n, 2b+1), by 2b+1 shifted slices."""
    n, w = band.shape
    b = (w - 1) // 2
    xp = jnp.pad(x, (b, b))
    y = band[:, 0] * xp[0:n]
    for k in range(1, w):
        y = y + band[:, k] * xp[k:k + n]
    return y


def band_to_dense(band, start: int, size: int):
    """Dense ``size x size`` block A[start:start+size, start:start+size] from band storage."""
    n, w = band.shape
    b = (w - 1) // 2
    i = np.arange(size)[:, None]
    j = np.arange(size)[None, :]
    off = j - i + b
    ok = (off >= 0) & (off < w)
    rows = jnp.broadcast_to(start + i, (size, size))
    vals = band[rows, np.clip(off, 0, w - 1)]
    return jnp.where(ok, vals, 0.0)


def band_dense(band):
    """The whole matrix, dense (small rails and tests only)."""
    return band_to_dense(band, 0, band.shape[0])


def _rows_to_band(hinv_rows, row_start: int, patch_start: int, wd: int):
    """Band (nr, 2wd+1) rows of a dense patch inverse: rows ``row_start..`` of the rail,
    patch covering dofs ``patch_start..patch_start+q``; entries outside the patch are 0."""
    nr = hinv_rows.shape[0]
    q = hinv_rows.shape[1]
    i = row_start + np.arange(nr)[:, None]
    k = np.arange(2 * wd + 1)[None, :]
    j = i + k - wd - patch_start
    ok = (j >= 0) & (j < q)
    vals = hinv_rows[np.broadcast_to(np.arange(nr)[:, None], j.shape), np.clip(j, 0, q - 1)]
    return jnp.where(ok, vals, 0.0)


def inverse_band(mesh: RailMesh, khat_band, wd: int):
    """Band storage (n_dof, 2wd+1) of Khat^-1 truncated to half bandwidth ``wd`` dofs, and the
    rows of one interior period (2 elements_per_span, 2wd+1), row 0 at a support node.

    Interior rows: one period (one fastener span, 2*elements_per_span dofs) from a dense patch
    extending ``2 wd`` dofs beyond it on each side, tiled. End rows (the first and last ``R``
    dofs, R >= wd, a whole number of periods): from dense patches at the true free ends. The
    patch cuts change entries by O(tol^2) at the rows used (decay over 2 wd dofs), the
    truncation itself by O(tol). Small rails: exact dense inverse, then truncated.
    """
    n = mesh.n_dof
    period = 2 * mesh.elements_per_span
    r_end = period * int(math.ceil(wd / period))
    h = 2 * wd
    if n <= 2 * (r_end + h) + 2 * period + 2 * h:
        hinv = jnp.linalg.inv(band_dense(khat_band))
        full = _rows_to_band(hinv, 0, 0, wd)
        return full, interior_pattern(full, mesh.elements_per_span)
    # interior period: rows [r0, r0 + period), r0 a support-node dof, patch [r0 - h, r0+period+h)
    r0 = period * int(math.ceil((r_end + h) / period))
    ps = r0 - h
    q = period + 2 * h
    hp = jnp.linalg.inv(band_to_dense(khat_band, ps, q))
    pattern = _rows_to_band(hp[h:h + period], r0, ps, wd)  # (period, 2wd+1)
    full = jnp.tile(pattern, (n // period + 1, 1))[:n]
    # left end
    ql = r_end + h
    hl = jnp.linalg.inv(band_to_dense(khat_band, 0, ql))
    left = _rows_to_band(hl[:r_end], 0, 0, wd)
    # right end
    prs = n - ql
    hr = jnp.linalg.inv(band_to_dense(khat_band, prs, ql))
    right = _rows_to_band(hr[ql - r_end:], n - r_end, prs, wd)
    full = full.at[:r_end].set(left)
    full = full.at[n - r_end:].set(right)
    # entries pointing outside the rail
    i = np.arange(n)[:, None]
    j = i + np.arange(2 * wd + 1)[None, :] - wd
    return jnp.where((j >= 0) & (j < n), full, 0.0), pattern


def interior_pattern(band, elements_per_span: int):
    """The rows of one interior period (support-node phase) of a periodic band matrix, taken
    from the middle of the rail: (2 elements_per_span, 2wd+1)."""
    n = band.shape[0]
    period = 2 * elements_per_span
    r0 = period * (n // (2 * period))
    return band[r0:r0 + period]


def choose_inverse_halfband(
    ei: float, m: float, k_f: float, c_f: float, fastener_spacing: float,
    elements_per_span: int, a0: float, a1: float, lumped: bool, tol: float,
) -> int:
    """Smallest half bandwidth wd [dofs] at which the interior rows of Khat^-1, scaled as
    |H_ij| / sqrt(H_ii H_jj) (unit-free), fall below ``tol`` (numpy float64)."""
    span_guess = 40
    while True:
        mesh = make_mesh(span_guess * fastener_spacing, fastener_spacing, elements_per_span)
        kb, mb, cd = rail_matrices(
            mesh, np.float64(ei), np.float64(m), np.float64(k_f), np.float64(c_f), lumped
        )
        kb, mb, cd = (np.asarray(a, dtype=np.float64) for a in (kb, mb, cd))
        khat = kb + a0 * mb
        khat[:, B_BEAM] += a1 * cd
        h = np.linalg.inv(np.asarray(band_dense(jnp.asarray(khat))))
        n = h.shape[0]
        period = 2 * elements_per_span
        c0 = period * (span_guess // 2)
        d = np.sqrt(np.abs(np.diag(h)))
        worst = np.zeros(n)
        for r in range(c0, c0 + period):
            s = np.abs(h[r]) / (d[r] * d)
            worst = np.maximum(worst, np.roll(s, n // 2 - r))
        dist = np.abs(np.arange(n) - n // 2)
        beyond = [np.max(worst[dist > w]) if np.any(dist > w) else 0.0 for w in range(n // 2)]
        ok = [w for w in range(n // 2 - 2 * period) if beyond[w] < tol]
        if ok:
            return int(max(ok[0], 3))
        span_guess *= 2
        if span_guess > 2000:
            raise ValueError("Khat^-1 does not decay: check the rail parameters and dt")


class BlockOp(eqx.Module):
    """A banded matrix as block-tridiagonal dense blocks (nb, bs, 3 bs): y_I = sum of 3 blocks.

    Under ``vmap`` over the vector this is a batched matrix-matrix product (the blocks are
    shared), which is what makes 24 scenarios per batch cheap on a CPU.
    """

    blocks: jnp.ndarray
    n: int = eqx.field(static=True)
    bs: int = eqx.field(static=True)

    @staticmethod
    def from_band(band, bs: int | None = None) -> BlockOp:
        n, w = band.shape
        wd = (w - 1) // 2
        bs = int(bs or max(wd, 8))
        nb = -(-n // bs)
        ib = np.arange(nb)[:, None, None]
        r = np.arange(bs)[None, :, None]
        c = np.arange(3 * bs)[None, None, :]
        i = ib * bs + r
        j = (ib - 1) * bs + c
        k = j - i + wd
        ok = (k >= 0) & (k < w) & (i < n) & (j >= 0) & (j < n)
        vals = band[np.clip(i, 0, n - 1), np.clip(k, 0, w - 1)]
        return BlockOp(blocks=jnp.where(ok, vals, 0.0), n=n, bs=bs)

    def __call__(self, x):
        nb = self.blocks.shape[0]
        bs = self.bs
        xp = jnp.pad(x, (bs, (nb + 1) * bs - self.n))
        xb = xp.reshape(nb + 2, bs)
        x3 = jnp.concatenate([xb[:-2], xb[1:-1], xb[2:]], axis=1)
        y = jnp.einsum("irc,ic->ir", self.blocks, x3)
        return y.reshape(-1)[: self.n]


def pattern_basis(pattern):
    """Q (elements_per_span, 4, 2wd+4): for a contact in element e (r = e mod
    elements_per_span) with shape functions N, sum_a N_a A[:, 2e+a] on rows 2e-wd .. 2e+wd+3
    is N @ Q[r] (no per-step gather of band rows)."""
    period = pattern.shape[0]
    qs = []
    for r in range(period // 2):
        rows = [pattern[(2 * r + a) % period] for a in range(4)]
        qs.append(jnp.stack([jnp.pad(rows[a], (a, 3 - a)) for a in range(4)]))
    return jnp.stack(qs)


def winkler_static_deflection(load, ei, k_per_length):
    """Closed form: peak deflection P*lambda/(2k) of an infinite beam on a Winkler foundation,
    lambda = (k/(4 EI))^(1/4) [m] (Timoshenko)."""
    lam = (k_per_length / (4.0 * ei)) ** 0.25
    return load * lam / (2.0 * k_per_length)
