"""Interpolation weights of points in a mesh (:class:`PointWeights`): what receivers sample and
point loads spread with, for any element family (hex8: ``receivers.locate_points``; order N:
``fem.sem_locate.node_points``)."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np


class PointWeights(eqx.Module):
    """Interpolation weights of a set of points in the canonical field (k = 8 nodes per point
    for hex8, (N+1)^3 for an order-N element).

    Attributes:
        nodes: (P, k) int32 flat node index ``j * n_x_nodes + ix`` of the containing element.
        weights: (P, k) shape-function values at the points (each row sums to 1).
        coords: (P, 3) the points (x, y, z) [m] (numpy leaf, for output only).
    """

    nodes: jnp.ndarray
    weights: jnp.ndarray
    coords: np.ndarray

    @property
    def n_points(self) -> int:
        return int(self.coords.shape[0])

    def sample(self, field: jnp.ndarray) -> jnp.ndarray:
        """Interpolate a canonical field (3, n2, nxn) at the points -> (P, 3)."""
        flat = field.reshape(field.shape[0], -1)
        vals = flat[:, self.nodes]  # (3, P, k)
        return jnp.einsum("cpa,pa->pc", vals, self.weights.astype(field.dtype))
