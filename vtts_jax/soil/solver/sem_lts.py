"""Local time stepping on order-N spectral elements: :class:`SemLTSFilter`.

The scheme is the hex8 one (:mod:`vtts_jax.soil.solver.lts`, docs/soil_lts.md): the levels
come from the element stable-step bounds (here the order-N elements' Irons bounds,
:func:`~vtts_jax.soil.fem.sem_system.sem_element_omega_max`), and the filter ``G`` runs the
p - 1 substeps on the halo, the section elements that touch a fine node. Only the halo's
operator differs: the order-N kernel on the halo's sub-mesh, whose stiffness is the pytree
``(lam_q, mu_q)`` scaled by the substeps' ``1 + 2 beta / dt`` per element (the scale of K_e).
A section element touches a fine node exactly when it shares a corner with a fine element
(nodes on an edge or face are shared only by the elements sharing that edge), so the halo is
found on the corners (``ExtrudedSem.section_quads``) as for hex8; the fine nodes are all the
GLL nodes of the fine elements.
"""

from __future__ import annotations

import numpy as np

from vtts_jax.soil.fem.sem_extruded import ExtrudedSem
from vtts_jax.soil.fem.sem_system import sem_internal_force
from vtts_jax.soil.solver.lts import LTSFilter


class SemLTSFilter(LTSFilter):
    """:class:`~vtts_jax.soil.solver.lts.LTSFilter` on an order-N mesh (same arguments, the
    mesh an :class:`~vtts_jax.soil.fem.sem_extruded.ExtrudedSem`)."""

    def _halo_operator(self, sem: ExtrudedSem, halo: np.ndarray, fine: np.ndarray, dtype):
        el = np.asarray(sem.section_elements)
        nodes, inverse = np.unique(el[halo], return_inverse=True)
        sub = ExtrudedSem(
            order=sem.order,
            section_nodes=sem.section_nodes[nodes],
            section_elements=inverse.reshape(el[halo].shape),
            section_material=np.asarray(sem.section_material)[halo],
            x_nodes=sem.x_nodes,
            dx=sem.dx,
            n_slabs=sem.n_slabs,
        )
        self.sub_mesh = sub
        return nodes, sem_internal_force(sub, dtype), np.unique(el[fine])

    def _halo_ke(self, ke):
        lam_q, mu_q = ke
        scale = self._k_scale.astype(lam_q.dtype)
        return lam_q[self._halo] * scale, mu_q[self._halo] * scale


__all__ = ["SemLTSFilter"]
