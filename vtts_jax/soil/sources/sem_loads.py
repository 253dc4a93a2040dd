"""A moving point force on the order-N mesh: :class:`SemMovingLoad`.

The hex8 :class:`~vtts_jax.soil.sources.loads.MovingLoad` spreads the force over its section
quad's 4 nodes and the 2 x-planes around it with linear weights. On order-N elements the
consistent nodal forces of a point force are the element's shape functions at the point,
``f_abc = l_a(r) l_b(s) l_c(zeta(t)) F``: the section part is fixed (the load runs along x at
fixed (y, z)) and found once by the element's own inverse map; the x part moves, so the
Lagrange weights of the slab's N + 1 x-planes are evaluated in JAX at every step, from the
product form ``l_c(zeta) = prod_{k != c} (zeta - zeta_k) / (zeta_c - zeta_k)`` (N + 1 <= 11
factors; exact at the nodes, and the weights sum to 1).
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from vtts_jax.soil.fem import gll
from vtts_jax.soil.mesh.receivers import locate_points
from vtts_jax.soil.sources.loads import MovingLoad, _component


def _lagrange_1d(zeta: jnp.ndarray, nodes: np.ndarray) -> jnp.ndarray:
    """(N+1,) Lagrange weights l_c(zeta) of the 1D nodes (traceable; product form)."""
    rows = []
    for c, zc in enumerate(nodes):
        w = jnp.ones_like(zeta)
        for k, zk in enumerate(nodes):
            if k != c:
                w = w * (zeta - float(zk)) / float(zc - zk)
        rows.append(w)
    return jnp.stack(rows)


class SemMovingLoad(MovingLoad):
    """A point force moving along x on an order-N mesh: x(t) = x0 + speed t at fixed (y, z),
    amplitude f(t); off (zero) outside [x_min, x_max], as its base
    :class:`~vtts_jax.soil.sources.loads.MovingLoad` (whose ``x_of_t``, ``amplitude`` and
    ``position`` it keeps). ``section_nodes`` / ``section_weights`` are the ((N+1)^2,) nodes
    and weights ``l_a(r) l_b(s)`` of the point's section element."""

    order: int = eqx.field(static=True)

    def __init__(self, sem, x0, y, z, speed, component, time_function, key="loads.moving"):
        n = int(sem.order)
        # the section part: the weights of the point at x_min, summed over its x-planes
        # (they sum to 1 along x at any x), grouped by section node
        pw = locate_points(sem, np.array([[float(sem.x_nodes[0]), float(y), float(z)]]), [key])
        nodes = np.asarray(pw.nodes)[0] // sem.n_x_nodes
        weights = np.asarray(pw.weights)[0]
        uniq, inv = np.unique(nodes, return_inverse=True)
        self.section_nodes = jnp.asarray(uniq, jnp.int32)
        self.section_weights = jnp.asarray(np.bincount(inv, weights, len(uniq)))
        self.x0 = jnp.asarray(x0, dtype=float)
        self.speed = jnp.asarray(speed, dtype=float)
        self.time_function = time_function
        self.y, self.z = float(y), float(z)
        self.component = _component(component)
        self.order = n
        self.mesh_x0 = float(sem.x_nodes[0])
        self.mesh_x1 = float(sem.x_nodes[-1])
        self.dx = float(sem.dx)
        self.n_x_nodes = int(sem.n_x_nodes)
        self.n_field = int(sem.n_nodes)

    def nodal(self, t):
        n = self.order
        x = self.x_of_t(t)
        s = (x - self.mesh_x0) / self.dx
        slab = jnp.clip(jnp.floor(s), 0, (self.n_x_nodes - 1) // n - 1).astype(jnp.int32)
        zeta = jnp.clip(2.0 * (s - slab) - 1.0, -1.0, 1.0)
        inside = (x >= self.mesh_x0) & (x <= self.mesh_x1)
        f = jnp.where(inside, self.time_function(t), 0.0)
        lx = _lagrange_1d(zeta, gll.nodes_weights(n)[0])  # (N+1,)
        ix = slab * n + jnp.arange(n + 1)
        base = self.component * self.n_field + self.section_nodes * self.n_x_nodes
        idx = (base[:, None] + ix[None, :]).ravel()
        vals = (self.section_weights[:, None] * lx[None, :]).ravel()
        return idx, vals * f


__all__ = ["SemMovingLoad"]
