"""Gauss-Lobatto-Legendre (GLL) points, weights, derivative and interpolation matrices.

Plain numpy, float64, never traced: the spectral element of order N (``sem.py``) builds its
geometric factors from these once and casts them.

For order N the N + 1 GLL points on [-1, 1] are ``x_0 = -1``, ``x_N = +1`` and the N - 1 roots
of ``P_N'`` (P_N the Legendre polynomial of degree N). The weights are

    w_i = 2 / (N (N + 1) P_N(x_i)^2),

and the rule ``sum_i w_i f(x_i)`` integrates every polynomial of degree <= 2N - 1 exactly
(degree 2N is not: for ``f = x^{2N}`` the rule overestimates). The Lagrange basis ``l_j`` of
degree N through the points is the element's shape function along one axis (``l_j(x_i) =
delta_ij``), and its derivative matrix is ``D[i, j] = l_j'(x_i)``, in closed form

    D[i, j] = P_N(x_i) / (P_N(x_j) (x_i - x_j))   (i != j),
    D[0, 0] = -N (N + 1) / 4,   D[N, N] = N (N + 1) / 4,   D[i, i] = 0 otherwise.

Sources: Canuto, Hussaini, Quarteroni & Zang, *Spectral Methods: Fundamentals in Single
Domains* (Springer 2006), chapter 2 (Legendre-Gauss-Lobatto nodes, weights and the
collocation derivative); Komatitsch & Tromp, *Introduction to the spectral element method for
three-dimensional seismic wave propagation*, GJI 139 (1999) 806-822 (GLL
quadrature, the diagonal mass); Karniadakis & Sherwin, *Spectral/hp Element Methods for CFD*
(2nd ed., OUP 2005), appendix B (Gauss-Lobatto-Legendre rules and differentiation). The
interpolation uses the barycentric form of Berrut & Trefethen, SIAM Review 46 (2004) 501-517.
"""

from __future__ import annotations

from functools import cache

import numpy as np

MAX_ORDER = 10


def legendre(n: int, x) -> tuple[np.ndarray, np.ndarray]:
    """``(P_n(x), P_{n-1}(x))`` by the three-term recurrence (n >= 1).

    ``(k + 1) P_{k+1} = (2k + 1) x P_k - k P_{k-1}``, ``P_0 = 1``, ``P_1 = x``.
    """
    x = np.asarray(x, dtype=np.float64)
    p_prev, p = np.ones_like(x), x.copy()
    for k in range(1, n):
        p_prev, p = p, ((2 * k + 1) * x * p - k * p_prev) / (k + 1)
    return p, p_prev


def _check_order(n: int) -> None:
    if not (isinstance(n, int | np.integer) and 1 <= n <= MAX_ORDER):
        raise ValueError(f"order must be an integer in 1..{MAX_ORDER}, got {n!r}")


@cache
def _nodes_weights(n: int) -> tuple[np.ndarray, np.ndarray]:
    # Newton on (1 - x^2) P_N'(x) = N (P_{N-1} - x P_N), started from the Chebyshev-Gauss-Lobatto
    # points cos(pi j / N), which interlace the GLL points, so each iterate stays in its bracket.
    # The update x <- x - (x P_N - P_{N-1}) / ((N + 1) P_N) is that Newton step written with the
    # Legendre ODE (the form of Canuto et al. 2006, ch. 2; von Winckel's lglnodes); it leaves
    # the end points, where x P_N = P_{N-1}, in place.
    x = -np.cos(np.pi * np.arange(n + 1) / n)
    for _ in range(100):
        p, p_prev = legendre(n, x)
        dx = (x * p - p_prev) / ((n + 1) * p)
        x = x - dx
        if np.max(np.abs(dx)) < 1e-15:
            break
    x[0], x[-1] = -1.0, 1.0
    if n % 2 == 0:
        x[n // 2] = 0.0
    # symmetrise: the points are symmetric about 0; averaging removes the last-bit asymmetry
    x = 0.5 * (x - x[::-1])
    p, _ = legendre(n, x)
    w = 2.0 / (n * (n + 1) * p**2)
    x.setflags(write=False)
    w.setflags(write=False)
    return x, w


def nodes_weights(n: int) -> tuple[np.ndarray, np.ndarray]:
    """GLL points (ascending) and weights for order ``n`` (n + 1 points), float64, read-only.

    ``1 <= n <= 10``. Dimensionless on the reference interval [-1, 1]; the weights sum to 2.
    """
    _check_order(n)
    return _nodes_weights(int(n))


def barycentric_weights(x: np.ndarray) -> np.ndarray:
    """``lambda_j = 1 / prod_{k != j} (x_j - x_k)`` for distinct points x."""
    x = np.asarray(x, dtype=np.float64)
    diff = x[:, None] - x[None, :]
    np.fill_diagonal(diff, 1.0)
    return 1.0 / np.prod(diff, axis=1)


@cache
def _derivative_matrix(n: int) -> np.ndarray:
    x, _ = _nodes_weights(n)
    lam = barycentric_weights(x)
    diff = x[:, None] - x[None, :]
    np.fill_diagonal(diff, 1.0)
    d = (lam[None, :] / lam[:, None]) / diff
    np.fill_diagonal(d, 0.0)
    # negative-sum diagonal: each row differentiates the constant 1 to exactly 0 (rigid modes)
    np.fill_diagonal(d, -d.sum(axis=1))
    d.setflags(write=False)
    return d


def derivative_matrix(n: int) -> np.ndarray:
    """``D[i, j] = l_j'(x_i)`` (n + 1, n + 1) on the GLL points of order n, float64, read-only.

    ``D @ f(x)`` is the exact derivative at the points of every polynomial f of degree <= n.
    Off-diagonal entries from the barycentric weights, ``D[i, j] = (lambda_j / lambda_i) /
    (x_i - x_j)`` (equal to the Legendre closed form in the module docstring); the diagonal is
    minus the row sum, so constants differentiate to zero to round-off. Units: 1 / (reference
    length); divide by the element's half-length (through the Jacobian) for physical units.
    """
    _check_order(n)
    return _derivative_matrix(int(n))


def lagrange_weights(n: int, points) -> np.ndarray:
    """Values ``l_j(p)`` (n_points, n + 1) of the order-n GLL Lagrange basis at ``points``.

    ``points`` are reference coordinates in [-1, 1] (any shape, flattened). Interpolating nodal
    values f_j is ``lagrange_weights(n, p) @ f`` (exact for polynomials of degree <= n). Uses the
    second barycentric form ``l_j(p) = (lambda_j / (p - x_j)) / sum_k lambda_k / (p - x_k)``; a
    point on a node gets that node's unit row exactly. For receivers at arbitrary positions the
    3D weights are the tensor product of three such rows.
    """
    x, _ = nodes_weights(n)
    p = np.asarray(points, dtype=np.float64).reshape(-1)
    lam = barycentric_weights(x)
    diff = p[:, None] - x[None, :]
    on_node = diff == 0.0
    diff = np.where(on_node, 1.0, diff)
    terms = lam[None, :] / diff
    out = terms / terms.sum(axis=1, keepdims=True)
    hit = on_node.any(axis=1)
    out[hit] = on_node[hit].astype(np.float64)
    return out
