"""A soil config as a differentiable FRF model: theta (physical parameters) -> H at the receivers.

:class:`FRFModel` builds the mesh, the loads and the receivers of a soil config once, and the
:class:`~vtts_jax.soil.solver.simulate.SoilSolver` at the **stiffest corner of the parameter
bounds**
(upper Cs, Cp, nu, xi): its stable time step (``cfl`` x the damped limit) and the elements that
carry Rayleigh beta K are fixed there and hold for every iterate inside the bounds; nothing of the
time step is re-derived inside the gradient. :meth:`FRFModel.predict` is then a pure function of
theta: materials -> ``SoilSolver.records`` (checkpointed scan) -> u_z at the receivers ->
``H = U / F`` (:mod:`.frf`) on the data's frequencies.

Symmetric models: with ``[domain] half_model`` (plane y = 0) and ``[solver] symmetry_x0``
(plane x = x_min) the model carries 1/2 or 1/4 of a load on those planes; the FRF divides by the
full force (``symmetry_factor`` x the model's). A load off a symmetry plane that is switched on
is refused (the FRF would not be that of a point force).
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from vtts_jax.calibrate.config import SOIL_TABLES
from vtts_jax.calibrate.frf import FRFTransform
from vtts_jax.calibrate.transforms import Parameter, Transform
from vtts_jax.config import ConfigError, check_keys
from vtts_jax.soil.fem.materials import MaterialTable, wave_speeds_from_dict


def cp_from_nu(cs, nu):
    return cs * jnp.sqrt((2.0 - 2.0 * nu) / (1.0 - 2.0 * nu))


class FRFModel:
    """The forward model; see the module docstring.

    Args:
        cfg: the config dict (soil tables; other top-level tables listed in ``extra_tables``
            are ignored here).
        params: the calibrated parameters (their bounds set the time step).
        freqs: (n_f,) frequencies [Hz] of H.
        base_dir: folder of the config (for relative paths in it).
        duration: record length [s] (default: ``[time] duration``).
    """

    def __init__(self, cfg: Mapping[str, Any], params: Sequence[Parameter], freqs: np.ndarray,
                 *, base_dir: str | Path | None = None, duration: float | None = None,
                 extra_tables: Sequence[str] = ("calibration",), progress: bool = False):
        from vtts_jax.soil.factory import element_mesh, solver_dtype, solver_from_run
        from vtts_jax.soil.mesh.build import build_mesh
        from vtts_jax.soil.mesh.config import parse_geometry
        from vtts_jax.soil.run_config import parse_run

        check_keys(cfg, SOIL_TABLES + tuple(extra_tables))
        soil_cfg = {k: v for k, v in cfg.items() if k in SOIL_TABLES}
        spec = parse_geometry(soil_cfg, base_dir=base_dir)
        run = parse_run(soil_cfg)
        self.spec, self.run = spec, run
        if not run["loads"]["point"] or run["loads"]["moving"] or run["train_loads"] is not None:
            raise ConfigError("config key 'loads': calibration needs exactly one "
                              "[[loads.point]] (the broadband pulse) and no other loads")
        if len(run["loads"]["point"]) != 1:
            raise ConfigError(f"config key 'loads.point' has {len(run['loads']['point'])} "
                              "loads; calibration needs exactly 1")
        if not run["receivers"]:
            raise ConfigError("config has no receivers: add [[receivers]]")
        load = run["loads"]["point"][0]
        x0, y0 = spec.x_range[0], 0.0
        self.symmetry_factor = 1.0
        if spec.domain["half_model"]:
            if abs(load["position"][1] - y0) > 1e-9:
                raise ConfigError(f"config key 'loads.point[0].position' = {load['position']}: "
                                  "with domain.half_model = true the load must lie on y = 0")
            self.symmetry_factor *= 2.0
        if run["solver"].symmetry_x0:
            if abs(load["position"][0] - x0) > 1e-9:
                raise ConfigError(f"config key 'loads.point[0].position' = {load['position']}: "
                                  f"with solver.symmetry_x0 = true the load must lie on x = "
                                  f"{x0:g}")
            self.symmetry_factor *= 2.0
        if load["component"] != "z":
            raise ConfigError("config key 'loads.point[0].component' must be 'z' (H = u_z/F_z)")

        self.params = list(params)
        self.transform = Transform(self.params)
        self.float64 = run["time"].dtype == "float64"
        self.dtype = solver_dtype(run)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            mesh, base_table, self.report = build_mesh(spec)
        mesh = element_mesh(mesh, spec)  # [mesh] order N: the GLL mesh
        self.mesh = mesh
        self.names = tuple(base_table.names)
        d = base_table.to_dicts()
        self.base = {}
        for n in self.names:
            cp, cs = wave_speeds_from_dict(d[n])
            self.base[n] = dict(cs=cs, cp=cp, rho=d[n]["density"], xi=d[n]["damping_ratio"])
        used = {self.names[i] for i in np.unique(mesh.section_material)}
        for i, p in enumerate(self.params):
            if p.material not in used:
                raise ConfigError(
                    f"config key 'calibration.parameters[{i}].material' = {p.material!r} is "
                    f"not in the meshed model; its materials are: {', '.join(sorted(used))}")
        corner = self.transform.corner()
        corner_vals = {n: dict(v) for n, v in self.base.items()}
        for m, vals in corner.items():
            corner_vals[m].update(vals)
            if "nu" in vals:
                corner_vals[m]["cp"] = float(cp_from_nu(corner_vals[m]["cs"], vals["nu"]))
            if "cs" in vals and "cp" not in vals and "nu" not in vals:
                # nu fixed: Cp scales with Cs
                b = self.base[m]
                corner_vals[m]["cp"] = b["cp"] / b["cs"] * vals["cs"]
        self.corner_materials = self._table(corner_vals)
        with jax.enable_x64(self.float64):
            self.solver = solver_from_run(mesh, self.corner_materials, run)
            self.receiver_names = list(self.solver.receiver_names)
            self.duration = float(run["time"].duration if duration is None else duration)
            self.n_steps = self.solver.n_steps_for(self.duration)
            self.dt = self.solver.dt
            t = np.arange(self.n_steps) * self.dt
            force = self.solver.load_histories(t)[0].sum(axis=0) * self.symmetry_factor
        self.force = force
        self.freqs = np.asarray(freqs, float)
        self.frf = FRFTransform(force, self.dt, self.freqs, self.dtype)
        self.band = (2.0 / self.duration, float(spec.mesh["fmax_hz"]))

    # -- parameters -> materials ------------------------------------------------------------
    def _table(self, vals: Mapping[str, Mapping[str, float]]) -> MaterialTable:
        cols = {k: np.array([vals[n][k] for n in self.names], float)
                for k in ("cp", "cs", "rho", "xi")}
        return MaterialTable.from_velocities(self.names, cols["cp"], cols["cs"], cols["rho"],
                                             cols["xi"], dtype=self.dtype)

    def values(self, theta) -> dict[str, dict[str, Any]]:
        """Per material {cs, cp, rho, xi} with theta applied (jnp scalars where calibrated)."""
        vals: dict[str, dict[str, Any]] = {n: dict(v) for n, v in self.base.items()}
        nus = {}
        for i, p in enumerate(self.params):
            if p.kind == "nu":
                nus[p.material] = theta[i]
            else:
                vals[p.material][p.kind] = theta[i]
        for m, nu in nus.items():
            vals[m]["cp"] = cp_from_nu(vals[m]["cs"], nu)
        for m in {p.material for p in self.params}:
            kinds = {p.kind for p in self.params if p.material == m}
            if "cs" in kinds and not kinds & {"cp", "nu"}:
                b = self.base[m]
                vals[m]["cp"] = vals[m]["cs"] * (b["cp"] / b["cs"])  # nu fixed
        return vals

    def materials(self, theta) -> MaterialTable:
        vals = self.values(theta)
        cols = {k: jnp.stack([jnp.asarray(vals[n][k], self.dtype) for n in self.names])
                for k in ("cp", "cs", "rho", "xi")}
        return MaterialTable.from_velocities(self.names, cols["cp"], cols["cs"], cols["rho"],
                                             cols["xi"])

    # -- forward ----------------------------------------------------------------------------
    def predict(self, theta):
        """(re, im) of H [m/N], each (P, n_f), at the receivers; pure, differentiable."""
        rec = self.solver.records(self.materials(theta), self.n_steps)
        uz = rec.displacement[..., 2]  # (P, n_t)
        return self.frf(uz)

    def predict_complex(self, theta) -> np.ndarray:
        with jax.enable_x64(self.float64):
            re, im = jax.jit(self.predict)(jnp.asarray(theta, self.dtype))
        return np.asarray(re, float) + 1j * np.asarray(im, float)

    def start_theta(self) -> np.ndarray:
        return np.array([p.start for p in self.params])

    def true_theta(self) -> np.ndarray:
        """theta at the config's own material values (the uncalibrated model)."""
        out = []
        for p in self.params:
            b = self.base[p.material]
            if p.kind == "nu":
                r2 = (b["cp"] / b["cs"]) ** 2
                out.append((r2 - 2.0) / (2.0 * (r2 - 1.0)))
            else:
                out.append(b[p.kind])
        return np.array(out)
