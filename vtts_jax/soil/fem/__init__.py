"""Finite elements of the soil model: materials, the hex8 element, the matrix-free operator.

* :mod:`~vtts_jax.soil.fem.material_params`: material keys and wave speeds (JAX-free);
* :mod:`~vtts_jax.soil.fem.materials`: :class:`MaterialTable`, Rayleigh coefficients;
* :mod:`~vtts_jax.soil.fem.hex8`: the trilinear hexahedron (full and incompatible modes);
* :mod:`~vtts_jax.soil.fem.operator`: section stiffness, lumped mass, the matrix-free ``K u``,
  element frequency bounds;
* :mod:`~vtts_jax.soil.fem.operator_grid`: the structured (box-stencil) part of ``K u``.
"""

from __future__ import annotations

from vtts_jax.lazy import lazy_exports

_EXPORTS = {
    "MaterialTable": ("materials", "MaterialTable"),
    "rayleigh_coefficients": ("materials", "rayleigh_coefficients"),
}

__all__ = sorted(_EXPORTS)

__getattr__, __dir__ = lazy_exports(__name__, globals(), _EXPORTS)
