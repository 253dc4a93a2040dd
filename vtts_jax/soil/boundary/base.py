"""What a boundary adds to the explicit step, as one small class hierarchy.

Every boundary's diagonal damping (the damping layer's graded ``d m``, the Lysmer dashpots,
Rayleigh ``alpha M``) is in ``SystemArrays.damping`` and centred in the step
(:mod:`vtts_jax.soil.solver.explicit`); a boundary class says what comes on top:

* :class:`DiagonalBoundary`: free faces, or the damping layer with dashpots: nothing on top, so
  the step takes its fast path (the few loaded dofs added in place);
* :class:`~vtts_jax.soil.boundary.pml.PML`: explicit element and memory forces at t_n, a
  centred diagonal damping ``m e1`` and an averaged diagonal stiffness ``m k1``
  (docs/soil_pml.md, "Time stepping"), and memory variables carried in ``State.memory``.

The instances are static (numpy geometry and settings); the material-dependent arrays are
``SystemArrays.boundary`` and the memory ``State.memory``, so the step stays a pure function of
them. A new boundary is one class: its terms here, its arrays from the set-up's assembly
(:mod:`vtts_jax.soil.solver.assemble`), its memory from :meth:`AbstractBoundary.zero_memory`.
"""

from __future__ import annotations

from typing import Any, ClassVar

import jax


class AbstractBoundary:
    """The boundary terms of the explicit step beyond the centred diagonal damping.

    ``explicit_terms`` False: the boundary adds nothing (the step's fast path does not call it;
    with local time stepping its defaults return ``r`` unchanged and ``(0, 0)``). Per step, with
    ``arrays`` (``SystemArrays.boundary``) and ``memory`` (``State.memory``) at t_n:
    ``r <- subtract_forces(arrays, memory, r, u, v, mass)``, then the update
    ``v_{n+1/2} (1 + g + kk) = v_{n-1/2} (1 - g + kk) + dt a`` with
    ``(g_b, kk) = diagonal(arrays, dt)`` and ``g = g_b + g_damping``, and finally
    ``memory' = update_memory(arrays, memory, u_n, u_{n+1}, dt, anelastic)``, ``anelastic``
    the constant-Q memory fields ``(z_n, z_{n+1})`` (None without constant Q).
    """

    explicit_terms: ClassVar[bool] = False

    def zero_memory(self, dtype) -> Any:
        """The memory at rest (None: the boundary has none)."""
        return None

    def subtract_forces(self, arrays: Any, memory: Any, r: jax.Array, u: jax.Array,
                        v: jax.Array, mass: jax.Array) -> jax.Array:
        """``r`` [N] (3, n2, nxn) less the boundary's explicit forces at t_n."""
        return r

    def diagonal(self, arrays: Any, dt) -> tuple[Any, Any]:
        """(g_b, kk): the extra centred damping ``e dt / 2`` and the averaged diagonal
        stiffness ``k dt^2 / 4`` per dof (broadcast to (3, n2, nxn)), dimensionless."""
        return 0.0, 0.0

    def update_memory(self, arrays: Any, memory: Any, u: jax.Array, u_new: jax.Array,
                      dt: float, anelastic: tuple | None = None) -> Any:
        """The memory at t_{n+1} from u_n and u_{n+1} (and the constant-Q memory fields
        ``anelastic = (z_n, z_{n+1})``, where the boundary's terms relax with the soil)."""
        return memory


class DiagonalBoundary(AbstractBoundary):
    """Free (or fixed) faces, or the damping layer with dashpots: all of it is the diagonal
    damping in ``SystemArrays.damping``."""
