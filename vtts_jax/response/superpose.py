"""Superposition of Green's functions over fasteners: every scenario's receiver histories.

For node planes k along the (infinite, uniform) tunnel (hex8: ``x_k = x_0 + k h``; order N:
plane ``k = e N + j`` at the GLL point j of element e, ``x = x_0 + e h + (1 + zeta_j) h / 2``),
receivers at element-boundary planes ``r`` and the per-rail soil force on plane k,
``P_k(t) = sum_s w_sk (-F_s(t))`` (``F_s`` the fastener force, + pushing the base down;
``w_sk`` the element's shape functions along x at the support's position: hex8's linear pair,
order N's GLL Lagrange polynomials on the element's N + 1 planes),

    u(x_r, y, z, t_n) = sum_o sum_j G(o, y, z, n - j) P_{r - p_o}(j)

over the Green's functions' offsets o, each with its offset in node planes ``p_o`` (hex8: the
plane offset d; order N: ``N d - c`` for load-plane class c, :mod:`.greens`),

a discrete convolution in time, done by FFT with zero padding (no wrap-around), for all
scenarios at once (a leading batch axis: ``vmap`` of the same function). Forces farther than
the Green's functions' reach from a receiver are left out (the absorbing layer makes the
finite model look like an infinite tunnel; docs/response.md measures the error).
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from vtts_jax.metrics._fft import next_fast_len
from vtts_jax.response.greens import Greens


def plane_weights(support_x: np.ndarray, x0: float, h: float, n_planes: int,
                  order: int = 1) -> np.ndarray:
    """(n_planes, n_s) shape-function weights along x of supports at ``support_x`` [m] on the
    node planes of elements ``[x0 + e h, x0 + (e + 1) h]``: hex8 (``order`` 1) the linear pair
    on planes e, e + 1; order N the GLL Lagrange polynomials on planes ``e N .. e N + N``. A
    support outside the planes' range gets no weight (a weight on a plane past ``n_planes``
    is dropped)."""
    from vtts_jax.soil.fem.gll import lagrange_weights

    n = int(order)
    s = (np.asarray(support_x, float) - x0) / h
    e = np.floor(s + 1e-9).astype(int)
    xi = np.clip(s - e, 0.0, 1.0)
    # (n_s, N + 1): the element's 1D basis at the support (order 1: 1 - xi, xi)
    lw = np.stack([1.0 - xi, xi], axis=1) if n == 1 else lagrange_weights(n, 2.0 * xi - 1.0)
    w = np.zeros((n_planes, s.size))
    cols = np.arange(s.size)
    for j in range(n + 1):
        kk, ww = e * n + j, lw[:, j]
        ok = (kk >= 0) & (kk < n_planes) & (ww != 0)
        w[kk[ok], cols[ok]] += ww[ok]
    return w


def receiver_histories(
    greens: Greens,
    plane_force: np.ndarray,
    receiver_planes: np.ndarray,
    *,
    receivers: np.ndarray | None = None,
    quantities: tuple[str, ...] = ("displacement", "velocity", "acceleration"),
    components: tuple[int, ...] = (0, 1, 2),
    max_bytes: float = 2.5e8,
) -> dict[str, np.ndarray]:
    """Histories at receiver planes x receivers of every scenario.

    Args:
        greens: the Green's functions (their sample interval is the forces' interval).
        plane_force: (B, n_planes, n_t) per-rail upward soil force on each plane [N]
            (B scenarios).
        receiver_planes: (n_xr,) plane indices of the receiver cross-sections.
        receivers: indices into ``greens.receiver_y`` (default all).
        quantities / components: which of u, v, a and x, y, z to compute.
        max_bytes: the gathered force spectra are processed in groups of receiver planes no
            larger than this.

    Returns: ``{quantity: (B, n_xr, n_rec, n_comp, n_t)}`` [m, m/s, m/s^2] at ``t_k = k dt``.
    """
    pf = jnp.asarray(plane_force)
    n_b, n_planes, n_t = pf.shape
    d = greens.plane_offsets
    n_g = greens.t.size
    nfft = next_fast_len(n_t + n_g - 1)
    nf = nfft // 2 + 1
    recv = np.arange(greens.receiver_y.size) if receivers is None else np.asarray(receivers)
    rp = np.asarray(receiver_planes, int)
    # plane index of each (receiver plane, offset) pair; outside the track: a zero plane
    idx = rp[:, None] - d[None, :]
    idx = np.where((idx >= 0) & (idx < n_planes), idx, n_planes)
    cdtype = jnp.complex128 if pf.dtype == jnp.float64 else jnp.complex64
    p_hat = jnp.fft.rfft(pf, n=nfft, axis=-1).astype(cdtype)
    p_hat = jnp.concatenate([p_hat, jnp.zeros((n_b, 1, nf), cdtype)], axis=1)
    per_plane = n_b * d.size * nf * np.dtype(cdtype).itemsize
    group = max(1, int(max_bytes // max(per_plane, 1)))
    stacked = np.stack([getattr(greens, q)[:, :, list(components), :] for q in quantities], 2)
    # stacked: (n_dx, n_r, n_q, n_c, n_g)
    g_all = jnp.asarray(stacked[:, recv], pf.dtype)
    out = []
    for a in range(0, rp.size, group):
        sel = jnp.asarray(idx[a:a + group])
        out.append(_convolve(g_all, p_hat, sel, nfft, n_t))
    res = jnp.concatenate(out, axis=1)  # (B, n_xr, n_rec, n_q, n_c, n_t)
    res = np.asarray(jax.device_get(res))
    return {q: res[:, :, :, i] for i, q in enumerate(quantities)}


@partial(jax.jit, static_argnums=(3, 4))
def _convolve(g_all, p_hat, sel, nfft: int, n_t: int):
    pw = p_hat[:, sel, :]  # (B, n_xr, n_dx, nf)

    def one_receiver(g):  # g: (n_dx, n_q, n_c, n_g)
        gh = jnp.fft.rfft(g, n=nfft, axis=-1).astype(p_hat.dtype)
        u = jnp.einsum("dqcf,bxdf->bxqcf", gh, pw)
        return jnp.fft.irfft(u, n=nfft, axis=-1)[..., :n_t]

    # one receiver at a time: only its G's spectra are in memory at once
    res = jax.lax.map(one_receiver, jnp.moveaxis(g_all, 1, 0))  # (n_rec, B, n_xr, n_q, n_c, n_t)
    return jnp.moveaxis(res, 0, 2)
