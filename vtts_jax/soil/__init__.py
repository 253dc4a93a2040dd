"""The 3D FE tunnel--soil model: mesh, materials, matrix-free operator, explicit solver.

Public API (re-exported from the modules below, each imported on first use, so that importing a
config parser such as ``vtts_jax.soil.geometry_config`` does not import JAX):

* geometry and materials: :class:`ExtrudedMesh`, :func:`box_mesh` (mesh_types),
  :class:`MaterialTable`, :func:`rayleigh_coefficients` (materials);
* the solver: :class:`SoilSolver`, :class:`SimulationResult` (simulate; its one-call helper
  is ``vtts_jax.soil.simulate.simulate``, since the package attribute ``simulate`` is that
  module), :class:`AbsorbingSpec` (absorbing), :func:`constraint_mask`,
  :func:`discrete_energy` (explicit);
* loads and receivers: :class:`PointLoad`, :class:`MovingLoad`, :class:`NodalSeries`,
  :class:`LoadSet`, :class:`Ricker`, :class:`SmoothedStep`, :class:`Sampled` (loads),
  :func:`locate_points`, :func:`line_receivers` (receivers);
* train loads from the track model: :func:`fastener_loads`, :class:`TrainLoads` (train_loads).

The command line (``vtts_jax.soil.cli``) and Lamb's closed-form reference
(``vtts_jax.soil.lamb``) are not part of it: import those modules themselves.
"""

from __future__ import annotations

from vtts_jax.lazy import lazy_exports

#: public name -> (module, attribute)
_EXPORTS = {
    "AbsorbingSpec": ("absorbing", "AbsorbingSpec"),
    "ExtrudedMesh": ("mesh_types", "ExtrudedMesh"),
    "box_mesh": ("mesh_types", "box_mesh"),
    "MaterialTable": ("materials", "MaterialTable"),
    "rayleigh_coefficients": ("materials", "rayleigh_coefficients"),
    "SoilSolver": ("simulate", "SoilSolver"),
    "SimulationResult": ("simulate", "SimulationResult"),
    "constraint_mask": ("explicit", "constraint_mask"),
    "discrete_energy": ("explicit", "discrete_energy"),
    "LoadSet": ("loads", "LoadSet"),
    "MovingLoad": ("loads", "MovingLoad"),
    "NodalSeries": ("loads", "NodalSeries"),
    "PointLoad": ("loads", "PointLoad"),
    "Ricker": ("loads", "Ricker"),
    "Sampled": ("loads", "Sampled"),
    "SmoothedStep": ("loads", "SmoothedStep"),
    "line_receivers": ("receivers", "line_receivers"),
    "locate_points": ("receivers", "locate_points"),
    "TrainLoads": ("train_loads", "TrainLoads"),
    "fastener_loads": ("train_loads", "fastener_loads"),
}

__all__ = sorted(_EXPORTS)


__getattr__, __dir__ = lazy_exports(__name__, globals(), _EXPORTS)
