"""The 3D FE tunnel--soil model, in the order the data flow through it (docs/architecture.md):

* ``mesh/``: geometry config, mesher, mesh types, quad geometry, mesh files, point location;
* ``fem/``: materials, the hex8 element, the matrix-free operator;
* ``boundary/``: damping layer and dashpots, PML;
* ``sources/``: loads and time functions, a train's fastener loads;
* ``solver/``: the explicit step, local time stepping, ``solve`` and the ``SoilSolver`` driver;
* ``run_config``: the run tables (``[absorbing]``, ``[time]``, ``[solver]``, loads, receivers,
  ``[output]``), ``cli``: ``vtts soil``.

Public API (re-exported from those modules, each imported on first use, so that importing a
config parser such as ``vtts_jax.soil.mesh.config`` does not import JAX):

* geometry and materials: :class:`ExtrudedMesh`, :func:`box_mesh` (mesh.types),
  :class:`MaterialTable`, :func:`rayleigh_coefficients` (fem.materials);
* the solver: :func:`setup` and :class:`SetupInfo` (solver.model_setup: ``setup(mesh,
  materials, solver, time, absorbing) -> (Problem, SetupInfo)``), :class:`Problem`,
  :func:`solve` (solver.solve: the differentiable entry point), :func:`stream`
  (solver.stream: the streaming run), :class:`SaveAt` (solver.saveat), the one result type
  :class:`SimulationResult` (solver.result; ``Solution`` is the same class), the facade
  :class:`SoilSolver` (solver.simulate),
  :class:`AbsorbingSpec` (boundary.spec), :func:`constraint_mask`,
  :func:`discrete_energy` (solver.explicit);
* from a config: :func:`from_config`, :func:`solver_from_run` (factory);
* loads and receivers: :class:`PointLoad`, :class:`MovingLoad`, :class:`NodalSeries`,
  :class:`LoadSet`, :class:`Ricker`, :class:`SmoothedStep`, :class:`Sampled`
  (sources.loads), :func:`locate_points`, :func:`line_receivers` (mesh.receivers);
* train loads from the track model: :func:`fastener_loads`, :class:`TrainLoads`
  (sources.train_loads).

The command line (``vtts_jax.soil.cli``) and Lamb's closed-form reference
(``vtts_jax.verification.lamb``) are not part of it: import those modules themselves.
"""

from __future__ import annotations

from vtts_jax.lazy import lazy_exports

#: public name -> (module, attribute)
_EXPORTS = {
    "AbsorbingSpec": ("boundary.spec", "AbsorbingSpec"),
    "ExtrudedMesh": ("mesh.types", "ExtrudedMesh"),
    "box_mesh": ("mesh.types", "box_mesh"),
    "MaterialTable": ("fem.materials", "MaterialTable"),
    "rayleigh_coefficients": ("fem.materials", "rayleigh_coefficients"),
    "SoilSolver": ("solver.simulate", "SoilSolver"),
    "from_config": ("factory", "from_config"),
    "solver_from_run": ("factory", "solver_from_run"),
    "SimulationResult": ("solver.result", "SimulationResult"),
    "solve": ("solver.solve", "solve"),
    "Problem": ("solver.solve", "Problem"),
    "Solution": ("solver.solve", "Solution"),
    "SaveAt": ("solver.saveat", "SaveAt"),
    "setup": ("solver.model_setup", "setup"),
    "SetupInfo": ("solver.model_setup", "SetupInfo"),
    "stream": ("solver.stream", "stream"),
    "constraint_mask": ("solver.explicit", "constraint_mask"),
    "discrete_energy": ("solver.explicit", "discrete_energy"),
    "LoadSet": ("sources.loads", "LoadSet"),
    "MovingLoad": ("sources.loads", "MovingLoad"),
    "NodalSeries": ("sources.loads", "NodalSeries"),
    "PointLoad": ("sources.loads", "PointLoad"),
    "Ricker": ("sources.loads", "Ricker"),
    "Sampled": ("sources.loads", "Sampled"),
    "SmoothedStep": ("sources.loads", "SmoothedStep"),
    "line_receivers": ("mesh.receivers", "line_receivers"),
    "locate_points": ("mesh.receivers", "locate_points"),
    "TrainLoads": ("sources.train_loads", "TrainLoads"),
    "fastener_loads": ("sources.train_loads", "fastener_loads"),
}

__all__ = sorted(_EXPORTS)


__getattr__, __dir__ = lazy_exports(__name__, globals(), _EXPORTS)
