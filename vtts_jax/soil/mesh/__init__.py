"""The soil model's geometry: config tables, the mesher, the mesh types, mesh files, point
location.

* :mod:`~vtts_jax.soil.mesh.config`: the ``[domain]``, ``[mesh]``, ``[tunnel]``, ``[[layers]]``
  and ``[materials.*]`` tables (JAX-free; the layer and material entries in
  :mod:`~vtts_jax.soil.mesh.tables`);
* :mod:`~vtts_jax.soil.mesh.build`: the extruded tunnel / layered-soil mesh
  (:func:`build_mesh`; ``python -m vtts_jax.soil.mesh`` writes it to a file);
* :mod:`~vtts_jax.soil.mesh.types`: :class:`ExtrudedMesh`, :func:`box_mesh`, node tables;
* :mod:`~vtts_jax.soil.mesh.quad`: bilinear-quad geometry (areas, Jacobians, shape integrals);
* :mod:`~vtts_jax.soil.mesh.io`: ``.vtu`` / ``.xdmf`` output, user cross-sections in;
* :mod:`~vtts_jax.soil.mesh.receivers`: points in the mesh and their interpolation weights.
"""

from __future__ import annotations

from vtts_jax.lazy import lazy_exports

_EXPORTS = {
    "ExtrudedMesh": ("types", "ExtrudedMesh"),
    "box_mesh": ("types", "box_mesh"),
    "build_mesh": ("build", "build_mesh"),
    "mesh_from_config": ("build", "mesh_from_config"),
    "parse_geometry": ("config", "parse_geometry"),
    "locate_points": ("receivers", "locate_points"),
    "line_receivers": ("receivers", "line_receivers"),
}

__all__ = sorted(_EXPORTS)

__getattr__, __dir__ = lazy_exports(__name__, globals(), _EXPORTS)
