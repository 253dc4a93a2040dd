"""The soil side of a ``vtts run``: mesh, materials and the Green's-function setup of a config."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from vtts_jax.config import ConfigError
from vtts_jax.response.config import RunConfig
from vtts_jax.response.greens import GreensSetup, element_boundary_planes
from vtts_jax.soil.sources import STANDARD_HALF_GAUGE


@dataclass
class SoilModel:
    """A meshed soil model and how its Green's functions are computed."""

    mesh: Any
    materials_table: Any
    materials: dict[str, dict[str, float]]
    report: Any
    spec: Any
    run: dict[str, Any]
    absorbing: Any
    setup: GreensSetup
    receiver_names: list[str]
    tunnel_depth: float | None  # H [m] (tunnel centre depth) or None
    fmax_hz: float  # [mesh] fmax_hz: the frequency the mesher's size rule is checked at
    valid_band: Any = None  # :class:`~vtts_jax.soil.mesh.valid_band.ValidBand`

    @property
    def fmax_valid_hz(self) -> float:
        """The valid band's upper end [Hz] (the measured points-per-wavelength rule for the
        softest material the receivers see; ``fmax_hz`` where no band was derived)."""
        return self.fmax_hz if self.valid_band is None else float(self.valid_band.fmax_hz)

    def valid_band_info(self) -> dict[str, Any] | None:
        """The valid band as ``summary.json`` lists it (None where none was derived)."""
        return None if self.valid_band is None else self.valid_band.as_dict()

    @property
    def n_line(self) -> int:
        """The surface line receivers come first; the config's extra receivers after them."""
        return len(self.receiver_names) - len(self.run.get("_extra", []))


def parse_soil(rc: RunConfig) -> tuple[Any, dict[str, Any]]:
    """Validated geometry spec and run tables (no meshing)."""
    from vtts_jax.soil.mesh.config import parse_geometry
    from vtts_jax.soil.run_config import PassageSolverTable, parse_run

    spec = parse_geometry(rc.soil_cfg, base_dir=rc.base_dir)
    run = parse_run({k: v for k, v in rc.soil_cfg.items()
                     if k in ("absorbing", "solver", "time")}, PassageSolverTable)
    return spec, run


def build_soil(rc: RunConfig, sample_interval: float,
               rail_half_gauge: float = STANDARD_HALF_GAUGE,
               spec=None, run=None) -> SoilModel:
    """Mesh the config's soil model and fix its Green's-function setup."""
    from vtts_jax.soil.factory import element_mesh
    from vtts_jax.soil.mesh.build import build_mesh
    from vtts_jax.soil.run_config import solver_options

    if spec is None:
        spec, run = parse_soil(rc)
    mesh, materials_table, report = build_mesh(spec)
    mesh = element_mesh(mesh, spec)  # [mesh] order N: the GLL mesh on the mesher's section
    absorbing = run["absorbing"]
    r = rc.response
    ys = mesh.section_nodes[:, 0]
    y_edge = float(ys.max()) - (absorbing.thickness if absorbing.enabled else 0.0)
    y0 = 0.0 if mesh.symmetric_y0 else float(spec.tunnel["centre_y"]) if spec.tunnel else 0.0
    y_max = y_edge if r["receiver_y_max"] == "auto" else float(r["receiver_y_max"])
    if y_max > y_edge + 1e-9 or y_max < y0:
        raise ConfigError(
            f"config key 'response.receiver_y_max' = {y_max:g} m is out of range: allowed "
            f"[{y0:g}, {y_edge:g}] (the model's unabsorbed edge)"
        )
    line_y = y0 + np.arange(0.0, y_max - y0 + 1e-9, r["receiver_y_step"])
    extra = r["receivers"]
    if extra:
        from vtts_jax.soil.mesh.receivers import locate_points

        # refused here, before any FE setup, naming the key (a point in the air, outside, ...)
        locate_points(mesh, np.array([[float(mesh.x_nodes[mesh.x_nodes.size // 2]), e["y"],
                                       e["z"]] for e in extra]),
                      [f"response.receivers[{i}] (y, z)" for i in range(len(extra))])
    ry = [float(y) for y in line_y] + [e["y"] for e in extra]
    rz = [0.0] * line_y.size + [e["z"] for e in extra]
    names = [f"y{y - y0:g}" for y in line_y] + [e["name"] for e in extra]
    planes = element_boundary_planes(mesh, absorbing.thickness if absorbing.enabled else 0.0)
    h = float(mesh.dx)
    # map sections lie on node planes: the step is rounded to a whole number of elements
    r = dict(r)
    r["map_x_step"] = max(1, round(r["map_x_step"] / h)) * h
    sv = run["solver"]
    # the run's [solver] and [time] settings; dt, the absorbing spec and the chunking are the
    # Green's run's own (GreensSetup)
    solver = {k: v for k, v in solver_options(run).items()
              if k not in ("dt", "absorbing", "chunk_steps")}
    # the whole [solver] table too: its damping (Rayleigh or constant Q, and the constant-Q
    # keys) has no SoilSolver keyword of its own
    solver.update({"solver": sv, "time_stepping": sv.time_stepping, "symmetry_x0": False})
    # fixed_bottom: PassageSolverTable's default (true) unless the config sets it
    if sv.symmetry_x0:
        raise ConfigError(
            "config key 'solver.symmetry_x0' = true is not allowed for vtts run: a train "
            "passage is not symmetric about a cross-section; allowed false"
        )
    setup = GreensSetup(
        sample_interval=float(sample_interval), receiver_y=tuple(ry), receiver_z=tuple(rz),
        absorbing=absorbing, solver=solver, dtype=run["time"].dtype,
        rail_half_gauge=float(rail_half_gauge), energy_tolerance=r["energy_tolerance"],
        max_record=r["max_record"], chunk_steps=run["time"].chunk_steps,
    )
    run = dict(run)
    run["_extra"] = extra
    run["_response"] = r
    if planes.size < 3:
        raise ConfigError(
            f"config key 'domain.length_x' = {spec.domain['length_x']:g} m leaves no unabsorbed "
            "length for the Green's functions: allowed > 2 x absorbing.thickness + 2 elements"
        )
    from vtts_jax.soil.mesh.valid_band import valid_band

    depth_seen = max([-z for z in rz] + ([float(spec.tunnel["centre_depth"])
                                          + float(spec.tunnel["outer_radius"])]
                                         if spec.tunnel else []))
    return SoilModel(
        mesh=mesh, materials_table=materials_table, materials=dict(spec.materials),
        report=report, spec=spec, run=run, absorbing=absorbing, setup=setup,
        receiver_names=names,
        tunnel_depth=float(spec.tunnel["centre_depth"]) if spec.tunnel else None,
        fmax_hz=float(spec.mesh["fmax_hz"]), valid_band=valid_band(spec, depth_seen),
    )
