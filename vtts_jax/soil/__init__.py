"""The 3D FE tunnel--soil model: mesh, materials, matrix-free operator, explicit solver.

Public API (re-exported from the modules below):

* geometry and materials: :class:`ExtrudedMesh`, :func:`box_mesh` (mesh_types),
  :class:`MaterialTable`, :func:`rayleigh_coefficients` (materials);
* the solver: :class:`SoilSolver`, :func:`simulate`, :class:`SimulationResult` (simulate),
  :class:`AbsorbingSpec` (absorbing), :func:`constraint_mask`, :func:`discrete_energy`
  (explicit);
* loads and receivers: :class:`PointLoad`, :class:`MovingLoad`, :class:`NodalSeries`,
  :class:`LoadSet`, :class:`Ricker`, :class:`SmoothedStep`, :class:`Sampled` (loads),
  :func:`locate_points`, :func:`line_receivers` (receivers);
* train loads from the track model: :func:`fastener_loads`, :class:`TrainLoads` (train_loads);
* Lamb's problem reference: :class:`HalfSpace`, :func:`step_response`,
  :func:`convolved_response` (lamb);
* the command line: :func:`run_soil`, :func:`run_mesh` (cli).
"""

from vtts_jax.soil.absorbing import AbsorbingSpec
from vtts_jax.soil.cli import run_mesh, run_soil
from vtts_jax.soil.explicit import constraint_mask, discrete_energy
from vtts_jax.soil.lamb import HalfSpace, convolved_response, step_response
from vtts_jax.soil.loads import (
    LoadSet,
    MovingLoad,
    NodalSeries,
    PointLoad,
    Ricker,
    Sampled,
    SmoothedStep,
)
from vtts_jax.soil.materials import MaterialTable, rayleigh_coefficients
from vtts_jax.soil.mesh_types import ExtrudedMesh, box_mesh
from vtts_jax.soil.receivers import line_receivers, locate_points
from vtts_jax.soil.simulate import SimulationResult, SoilSolver, simulate
from vtts_jax.soil.train_loads import TrainLoads, fastener_loads

__all__ = [
    "AbsorbingSpec",
    "ExtrudedMesh",
    "HalfSpace",
    "LoadSet",
    "MaterialTable",
    "MovingLoad",
    "NodalSeries",
    "PointLoad",
    "Ricker",
    "Sampled",
    "SimulationResult",
    "SmoothedStep",
    "SoilSolver",
    "TrainLoads",
    "box_mesh",
    "constraint_mask",
    "convolved_response",
    "discrete_energy",
    "fastener_loads",
    "line_receivers",
    "locate_points",
    "rayleigh_coefficients",
    "run_mesh",
    "run_soil",
    "simulate",
    "step_response",
]
