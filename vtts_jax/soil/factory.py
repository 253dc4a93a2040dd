"""A soil config to a :class:`~vtts_jax.soil.solver.simulate.SoilSolver`: the one wiring of the
parsed tables (``[time]``, ``[solver]``, ``[absorbing]``, loads, receivers) into the solver's
arguments, shared by ``vtts soil``, the Lamb verification, the calibration model, the
benchmarks and the tests.

The solver computes in the run's ``[time] dtype``; float64 needs ``jax.enable_x64`` around both
the call and the run (:func:`solver_dtype` gives the dtype, the caller the context).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import jax.numpy as jnp

from vtts_jax.soil.fem.materials import MaterialTable
from vtts_jax.soil.mesh.build import build_mesh
from vtts_jax.soil.mesh.config import GeometrySpec, parse_geometry
from vtts_jax.soil.mesh.types import ExtrudedMesh
from vtts_jax.soil.run_config import build_loads, parse_run, receiver_points
from vtts_jax.soil.solver.simulate import SoilSolver


def solver_dtype(run: dict[str, Any]):
    """The JAX dtype of a parsed run's ``[time] dtype``."""
    return jnp.float64 if run["time"].dtype == "float64" else jnp.float32


def solver_from_run(mesh: ExtrudedMesh, materials: MaterialTable, run: dict[str, Any],
                    **overrides) -> SoilSolver:
    """The solver of a parsed run (:func:`~vtts_jax.soil.run_config.parse_run`) on ``mesh``:
    its loads, its receivers (names and config keys for the messages) and its ``[time]``
    (dtype included), ``[solver]`` and ``[absorbing]`` tables; ``overrides`` are
    :class:`SoilSolver` keyword arguments that replace their keys (``loads=...`` for loads built
    otherwise, ``time_stepping="single"`` for a reference run, ...)."""
    pts, names, keys = receiver_points(run)
    kw: dict[str, Any] = {"receivers": pts, "receiver_names": names, "receiver_keys": keys,
                          "solver": run["solver"], "time": run["time"],
                          "absorbing": run["absorbing"]}
    if "loads" not in overrides:
        kw["loads"] = build_loads(mesh, run)
    kw.update(overrides)
    return SoilSolver(mesh, materials, **kw)


def element_mesh(mesh: ExtrudedMesh, spec: GeometrySpec):
    """The mesh the model runs on: ``mesh`` itself at ``[mesh] order = 1`` (hex8), else the
    order-N GLL mesh on it with the tunnel's circles exact to the element's order
    (:func:`~vtts_jax.soil.fem.sem_curved.curve_sections`; a user section's edges stay
    straight)."""
    order = int(spec.mesh.get("order", 1))
    if order == 1:
        return mesh
    from vtts_jax.soil.fem.sem_curved import curve_sections, tunnel_circles
    from vtts_jax.soil.fem.sem_extruded import ExtrudedSem

    return curve_sections(ExtrudedSem.from_extruded(mesh, order), tunnel_circles(spec))


def from_config(cfg: dict[str, Any], base_dir: str | Path | None = None, **overrides
                ) -> tuple[SoilSolver, dict[str, Any], Any]:
    """(solver, run, mesh report) of a soil config (a TOML dict): its geometry meshed
    (:func:`~vtts_jax.soil.mesh.build.build_mesh`), its run tables parsed and wired by
    :func:`solver_from_run`. ``base_dir``: where the config's relative paths (a user
    cross-section) are found."""
    spec = parse_geometry(cfg, base_dir=base_dir)
    run = parse_run(cfg)
    mesh, materials, report = build_mesh(spec)
    mesh = element_mesh(mesh, spec)
    return solver_from_run(mesh, materials, run, **overrides), run, report
