"""Fast path of ``K u`` for the rectangular section quads that lie on a tensor grid ("box" cells).

In the paper's model 97.6 % of the section quads are axis-aligned 1 m rectangles of the layered
soil (only the O-grid around the tunnel, the lining and the base are not). An element that is a
rectangular box is symmetric under the reflections y -> -y and z -> -z about its centre planes
(and x -> -x), so its stiffness commutes with those reflections. In the basis of the section
Hadamard modes of the four corner values (sums and differences, ``H4`` below) the 24 x 24
element matrix splits into 4 independent parity classes; within a class each x-face pair
(lower/upper) couples 3 x 3 blocks. So instead of one dense 24 x 24 product per element:

    h_ms,c = sum_k H4[ms, k] u_c(corner k)                     (section modes, per x-plane)
    G_ms,c(i) = sum_c' [ A00 h(i) [i < nx] + A11 h(i) [i > 0]  + A01 h(i+1) + A10 h(i-1) ]
                                                                  (3-point stencil along x)
    f_c(corner k) = sum_ms H4[ms, k] G_ms,c / 16, then the four corners are pad-added onto the
    grid nodes

with ``ms = p xor e(c)`` for the parity class p (``EYZ``). That is 144 multiply-adds per element
instead of 576, all on contiguous slices of a (3, NY, NZ, nx+1) grid field: no per-element
gather and no scatter. The quads that are not boxes on the grid keep the dense per-element
product (``operator``'s naive kernel on that subset).

The block coefficients are taken from the caller's Ke (so they stay differentiable and follow
any per-quad material), which therefore must be the element's own stiffness, symmetric under the
element's reflections, as ``operator.section_stiffness`` gives for the isotropic prism. Arbitrary
24 x 24 matrices (e.g. a direction-split block that is odd under a reflection) need the naive
layout. Equations: docs/soil_operator.md ("Grid layout").
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from vtts_jax.soil.mesh.types import ExtrudedMesh

# canonical corner order of a box quad: (sign y, sign z) relative to its centre, counter-clockwise
CORNER_SIGNS = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]])
# section Hadamard modes, ms = 2 * my + mz: H4[ms, k] = sy_k^my * sz_k^mz
H4 = np.array(
    [[sy**my * sz**mz for sy, sz in CORNER_SIGNS] for my in (0, 1) for mz in (0, 1)], dtype=float
)
# parity flip of each displacement component: u_y is odd under y -> -y (flips my, ms bit 2),
# u_z under z -> -z (flips mz, ms bit 1), u_x under neither
EYZ = (0, 2, 1)
FACE_PAIRS = ((0, 0), (0, 1), (1, 0), (1, 1))  # (test face, trial face): lower = 0, upper = 1


@dataclass(frozen=True)
class BoxGrid:
    """Which section quads are box cells of a tensor grid, and the maps between layouts.

    Attributes:
        box: (nb,) quad ids of the box cells.
        general: (ng,) quad ids of all other quads.
        dofperm: (nb, 24) local dof of the mesh's node order for each canonical local dof
            ``3 * (4 f + k) + c`` (k in ``CORNER_SIGNS`` order).
        perm_groups: ((positions in ``box``, dofperm (24,)), ...): the box cells grouped by
            their corner order (a mesher numbers most quads alike), so Ke is reordered by
            static row and column selections instead of a per-element gather.
        cell_src: (NY-1) * (NZ-1) index into ``box`` of the quad filling each cell, nb if empty.
        node_grid: (NY * NZ,) section node at each grid node, n2 where there is none.
        grid_of_node: (n2,) grid node of each section node, NY * NZ where it is not one.
        shape: (NY, NZ) grid nodes along y and z.
    """

    box: np.ndarray
    general: np.ndarray
    dofperm: np.ndarray
    perm_groups: tuple
    cell_src: np.ndarray
    node_grid: np.ndarray
    grid_of_node: np.ndarray
    shape: tuple[int, int]


def _canonical_corners(mesh: ExtrudedMesh, rtol: float) -> tuple[np.ndarray, np.ndarray]:
    """(is_box (nq,), perm (nq, 4)): axis-aligned rectangles and their corner order."""
    yz = np.asarray(mesh.section_nodes, dtype=np.float64)[np.asarray(mesh.section_quads)]
    d = yz - yz.mean(axis=1, keepdims=True)
    size = np.abs(d).max(axis=(1, 2))
    tol = rtol * np.maximum(size, 1e-300)[:, None]
    hy, hz = np.abs(d[..., 0]), np.abs(d[..., 1])
    is_box = (np.abs(hy - hy[:, :1]) <= tol).all(1) & (np.abs(hz - hz[:, :1]) <= tol).all(1)
    is_box &= (hy > tol).all(1) & (hz > tol).all(1)
    s = np.sign(d)
    perm = np.zeros((len(yz), 4), dtype=np.int64)
    for kc, (sy, sz) in enumerate(CORNER_SIGNS):
        hit = (s[..., 0] == sy) & (s[..., 1] == sz)
        is_box &= hit.sum(axis=1) == 1
        perm[:, kc] = hit.argmax(axis=1)
    return is_box, perm


def find_box_grid(mesh: ExtrudedMesh, rtol: float = 1e-9, min_fill: float = 0.5) -> BoxGrid | None:
    """The box cells of ``mesh``'s section on the tensor grid of their corner coordinates.

    Returns None when there are none, or when they fill less than ``min_fill`` of that grid's
    cells (the grid arrays would then cost more than they save).
    """
    n2, nq = mesh.n_section_nodes, mesh.n_section_quads
    quads = np.asarray(mesh.section_quads)
    is_box, perm = _canonical_corners(mesh, rtol)
    box = np.flatnonzero(is_box)
    if len(box) == 0:
        return None
    qc = quads[box][np.arange(len(box))[:, None], perm[box]]  # canonical corner node ids
    yz = np.asarray(mesh.section_nodes, dtype=np.float64)
    scale = max(float(np.ptp(yz, axis=0).max()), 1e-300)

    def key(a):
        return np.round(a / (rtol * scale)).astype(np.int64)

    ys = np.unique(key(yz[qc[:, [0, 2]], 0]))
    zs = np.unique(key(yz[qc[:, [0, 2]], 1]))
    iy0 = np.searchsorted(ys, key(yz[qc[:, 0], 0]))
    iz0 = np.searchsorted(zs, key(yz[qc[:, 0], 1]))
    iy2 = np.searchsorted(ys, key(yz[qc[:, 2], 0]))
    iz2 = np.searchsorted(zs, key(yz[qc[:, 2], 1]))
    one_cell = (iy2 == iy0 + 1) & (iz2 == iz0 + 1)  # spans exactly one grid cell
    box, qc, iy0, iz0, perm_b = box[one_cell], qc[one_cell], iy0[one_cell], iz0[one_cell], perm[
        box[one_cell]
    ]
    ny, nz = len(ys), len(zs)
    nb = len(box)
    if nb == 0 or nb < min_fill * (ny - 1) * (nz - 1):
        return None
    cell = np.full((ny - 1, nz - 1), nb, dtype=np.int64)
    cell[iy0, iz0] = np.arange(nb)
    if np.any(cell[iy0, iz0] != np.arange(nb)):
        return None  # overlapping quads: not a conforming section mesh, leave it to the naive path
    node_grid = np.full((ny, nz), n2, dtype=np.int64)
    for k, (dy, dz) in enumerate(((0, 0), (1, 0), (1, 1), (0, 1))):
        node_grid[iy0 + dy, iz0 + dz] = qc[:, k]
    flat = node_grid.ravel()
    grid_of_node = np.full(n2, ny * nz, dtype=np.int64)
    grid_of_node[flat[flat < n2]] = np.flatnonzero(flat < n2)
    node_perm = np.concatenate([perm_b, perm_b + 4], axis=1)  # (nb, 8) lower then upper face
    dofperm = (3 * node_perm[:, :, None] + np.arange(3)).reshape(nb, 24)
    general = np.setdiff1d(np.arange(nq), box)
    uniq, which = np.unique(dofperm, axis=0, return_inverse=True)
    groups = tuple((np.flatnonzero(which.ravel() == g), uniq[g]) for g in range(len(uniq)))
    return BoxGrid(box, general, dofperm, groups, cell.ravel(), flat, grid_of_node, (ny, nz))


def box_blocks(ke: jax.Array, grid: BoxGrid) -> jax.Array:
    """Parity-class blocks of the box cells' stiffness, (4 face pairs, 4 classes, 3, 3, NY-1, NZ-1).

    ``ke`` (nq, 24, 24) [N/m]; entry [fp, p, c, c'] of a cell couples component c' of section
    mode ``p ^ EYZ[c']`` on the trial face to component c of mode ``p ^ EYZ[c]`` on the test face
    (face pair ``FACE_PAIRS[fp]``), including the 1/16 of the two unnormalised transforms. Empty
    cells get zeros. Differentiable in ``ke``.
    """
    nb = len(grid.box)
    ny, nz = grid.shape
    parts, order = [], []
    for pos, dofs in grid.perm_groups:
        dofs = np.asarray(dofs)
        parts.append(ke[jnp.asarray(grid.box[pos], jnp.int32)][:, dofs][:, :, dofs])
        order.append(pos)
    kb = parts[0] if len(parts) == 1 else jnp.concatenate(parts)
    if len(parts) > 1:
        kb = kb[jnp.asarray(np.argsort(np.concatenate(order)), jnp.int32)]
    kb = kb.reshape(nb, 2, 4, 3, 2, 4, 3)  # (q, f, k, c, g, l, c')
    t = _hadamard4(_hadamard4(kb, axis=2), axis=5) / 16.0  # (q, f, ms, c, g, ns, c')
    entries = []
    for fp, gp in FACE_PAIRS:
        for p in range(4):
            for c in range(3):
                for c2 in range(3):
                    entries.append(t[:, fp, p ^ EYZ[c], c, gp, p ^ EYZ[c2], c2])
    blocks = jnp.stack(entries, axis=-1)  # (nb, 4 * 4 * 3 * 3)
    blocks = jnp.concatenate([blocks, jnp.zeros((1, blocks.shape[1]), blocks.dtype)])
    blocks = blocks[jnp.asarray(grid.cell_src, jnp.int32)]  # (cells, 144): empty cells zero
    return blocks.T.reshape(4, 4, 3, 3, ny - 1, nz - 1)


def _signed_sum(terms, signs):
    """``sum_k signs[k] * terms[k]`` for signs of +-1, by additions and subtractions."""
    out = terms[0] if signs[0] > 0 else -terms[0]
    for t, sg in zip(terms[1:], signs[1:], strict=True):
        out = out + t if sg > 0 else out - t
    return out


def _hadamard4(a: jax.Array, axis: int) -> jax.Array:
    """``sum_k H4[ms, k] a[..., k, ...]`` along ``axis`` (length 4), by sums and differences."""
    w = [jnp.take(a, k, axis=axis) for k in range(4)]
    return jnp.stack([_signed_sum(w, H4[ms]) for ms in range(4)], axis=axis)


def _section_modes(g: jax.Array, o_ms: np.ndarray, o_c: jax.Array, dtype) -> jax.Array:
    """(12, NY-1, NZ-1, nxn') section Hadamard modes of each cell, entry 3 ms + c, from the grid
    field g (3, NY, NZ, nxn')."""
    corners = (g[:, :-1, :-1], g[:, 1:, :-1], g[:, 1:, 1:], g[:, :-1, 1:])
    out = None
    for k, ck in enumerate(corners):
        w = jnp.asarray(H4[o_ms, k], dtype)[:, None, None, None]
        t = w * ck[o_c]
        out = t if out is None else out + t
    return out


def make_grid_force(mesh: ExtrudedMesh, grid: BoxGrid, dtype) -> Callable:
    """``f(u, ke, v=None, beta_q=None)``: the box cells' part of ``K u (+ sum beta_e K_e v)``.

    u, v (3, n2, nx+1) in the canonical layout, ke (nq, 24, 24), beta_q (nq,) (or a stack of
    fields v (J, 3, n2, nx+1) with beta_q (J, nq): ``sum_j beta_je K_e v_je``); returns the
    nodal forces of the box cells only (3, n2, nx+1) [N]. Pure, jit-able, differentiable.
    """
    ny, nz = grid.shape
    nxn = mesh.n_x_nodes
    node_grid = jnp.asarray(grid.node_grid, jnp.int32)
    grid_of_node = jnp.asarray(grid.grid_of_node, jnp.int32)
    box = jnp.asarray(grid.box, jnp.int32)
    cell_src = jnp.asarray(grid.cell_src, jnp.int32)

    # the 12 (mode, component) outputs o = 3 ms + c, their parity classes, and for each trial
    # component c2 the mode of hs it reads
    o_ms = np.repeat(np.arange(4), 3)
    o_c_np = np.tile(np.arange(3), 4)
    o_c = jnp.asarray(o_c_np, jnp.int32)
    o_p = o_ms ^ np.array(EYZ)[o_c_np]
    trial_mode = [jnp.asarray(3 * (o_p ^ EYZ[c2]) + c2, jnp.int32) for c2 in range(3)]
    lower = np.arange(nxn) < nxn - 1  # plane i is the lower face of slab i
    upper = np.arange(nxn) > 0  # ... and the upper face of slab i - 1

    def to_grid(a):
        # row n2 of the padded field: zeros for grid nodes of no quad; one zero plane at each x
        # end, so the x-stencil below reads plain slices
        a = jnp.pad(a, ((0, 0), (0, 1), (1, 1)))
        return a[:, node_grid, :].reshape(3, ny, nz, nxn + 2)

    def f(u, ke, v=None, beta_q=None):
        blocks = box_blocks(ke.astype(dtype), grid)
        # section modes hs[3 ms + c] (12, NY-1, NZ-1, nxn + 2) in one fusion: each mode is a
        # signed sum of the four corner slices of the grid field, gathered by component with
        # static indices (a stack of 12 separately computed modes costs XLA 12 passes and a copy)
        hs = _section_modes(to_grid(u.astype(dtype)), o_ms, o_c, dtype)
        if v is not None:
            # one extra field (v, beta_q (nq,)) or a stack of J (J, ..., beta_q (J, nq)): the
            # Rayleigh velocity and the constant-Q memory fields of one product
            vs, bs = (v[None], beta_q[None]) if v.ndim == u.ndim else (v, beta_q)
            for vj, bj in zip(vs, bs, strict=True):
                beta_b = jnp.concatenate([bj.astype(dtype)[box], jnp.zeros((1,), dtype)])
                beta_cell = beta_b[cell_src].reshape(ny - 1, nz - 1)[None, :, :, None]
                hs = hs + beta_cell * _section_modes(to_grid(vj.astype(dtype)), o_ms, o_c,
                                                     dtype)
            # With u and v, recomputing the modes inside G (XLA's choice) reads 16 corner values
            # per mode; materialise them once instead. XLA expands optimisation barriers before
            # it fuses, but keeps a conditional on a runtime value as a fusion boundary (measured
            # faster on the paper model, docs/soil_operator.md "Grid layout"; without v,
            # recomputing is faster).
            hs = jax.lax.cond(jnp.isfinite(hs[0, 0, 0, 0]), lambda a: a, jnp.zeros_like, hs)
        # output o = 3 ms + c of G takes, for each trial component c2, mode ns of hs and the block
        # of class p = ms ^ e(c): gathers along the leading axis with static indices, so the
        # whole G is one fusion whose root is not a concatenation (that one XLA does not vectorise)
        bsel = blocks[:, o_p, o_c_np]  # (4 face pairs, 12, 3 c2, NY-1, NZ-1)
        lo = jnp.asarray(lower, dtype)
        up = jnp.asarray(upper, dtype)
        acc = None
        for c2 in range(3):
            hsel = hs[trial_mode[c2]]  # (12, ..., nxn + 2)
            b = bsel[:, :, c2, :, :, None]  # (4, 12, NY-1, NZ-1, 1)
            t = (b[0] * lo + b[3] * up) * hsel[..., 1:-1] + b[1] * hsel[..., 2:] + b[2] * hsel[
                ..., :-2
            ]
            acc = t if acc is None else acc + t
        g = acc.reshape(4, 3, ny - 1, nz - 1, nxn)
        corners = [_signed_sum([g[ms] for ms in range(4)], H4[:, k]) for k in range(4)]
        pads = (((0, 1), (0, 1)), ((1, 0), (0, 1)), ((1, 0), (1, 0)), ((0, 1), (1, 0)))
        out = None
        for ck, (py, pz) in zip(corners, pads, strict=True):
            t = jnp.pad(ck, ((0, 0), py, pz, (0, 0)))
            out = t if out is None else out + t
        out = jnp.pad(out.reshape(3, ny * nz, nxn), ((0, 0), (0, 1), (0, 0)))
        return out[:, grid_of_node, :]

    return f
