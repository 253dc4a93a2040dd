"""The soil model's Python API: set up a mesh + materials + loads + receivers, run it.

:class:`SoilSolver` does the static setup once (point location, absorbing-layer geometry,
constraint masks, the stable time step, the jitted chunk function) and then offers

* :meth:`SoilSolver.run` -- the forward run: an outer Python loop over chunks of a jitted
  ``lax.scan`` (the same compiled chunk every time), a progress line, the receiver histories
  (and optional surface snapshots) written to disk atomically after every chunk, so an
  interrupted run keeps what it had;
* :meth:`SoilSolver.records` -- a pure, differentiable function of the materials giving the
  receiver histories, with ``jax.checkpoint`` on chunks for reverse mode in bounded memory;
* :meth:`SoilSolver.system` -- the material-dependent arrays (stiffness, mass, damping).

:func:`simulate` wraps the two steps for a one-off run.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from vtts_jax.config import ConfigError, SimulationError
from vtts_jax.io import write_npz
from vtts_jax.progress import Progress
from vtts_jax.soil.boundary.absorbing import (
    AbsorbingSpec,
    absorbing_damping,
    absorbing_faces,
    absorbing_geometry,
    warn_receivers_in_layer,
)
from vtts_jax.soil.boundary.base import AbstractBoundary, DiagonalBoundary
from vtts_jax.soil.boundary.pml import (
    PML,
    cap_beta,
    pml_arrays,
    pml_geometry,
)
from vtts_jax.soil.fem.materials import MaterialTable, rayleigh_coefficients
from vtts_jax.soil.fem.operator import lumped_mass, make_internal_force, section_stiffness
from vtts_jax.soil.mesh.receivers import PointWeights, locate_points
from vtts_jax.soil.mesh.types import ExtrudedMesh
from vtts_jax.soil.run_config import STABILITY_CHECK, TIME_STEPPING, SolverTable, TimeTable
from vtts_jax.soil.solver.explicit import (
    State,
    SystemArrays,
    balanced_chunk_steps,
    constraint_mask,
    damped_stable_time_step,
    make_chunk,
    make_forced_step,
    make_step,
    trailing_means,
    zero_state,
)
from vtts_jax.soil.solver.growth import GrowthWatch, growth_error
from vtts_jax.soil.solver.lts import (
    LTSFilter,
    LTSLevels,
)
from vtts_jax.soil.solver.setup import (
    check_pml_strength,
    check_stiffness_damping,
    choose_time_step,
    lts_fine_beta_keep,
    lts_unstretched_quads,
    pml_beta_cap,
    stiffness_damping_policy,
)
from vtts_jax.soil.solver.solve import Problem, Solution, solve
from vtts_jax.soil.solver.stability import CHECK_STEPS, StabilityEstimate, spectral_radius
from vtts_jax.soil.sources.loads import Load, LoadSet

# The keyword defaults are the config tables' (one place for each default)
_TIME, _SOLVER = TimeTable(), SolverTable()
#: Default Rayleigh frequencies [Hz] (see docs/soil_solver.md for the choice).
RAYLEIGH_HZ = (_SOLVER.rayleigh_f1_hz, _SOLVER.rayleigh_f2_hz)

# Compiled SoilSolver.system functions, shared by solvers of the same mesh object and settings
# (the element stiffness with incompatible modes takes seconds to compile; tests and parameter
# studies build many solvers on one mesh). Values keep the mesh alive so its id stays unique.
_SYSTEM_CACHE: dict[tuple, tuple[ExtrudedMesh, Callable]] = {}
_SYSTEM_CACHE_SIZE = 16


@dataclass
class SimulationResult:
    """Receiver histories and run information (numpy, SI).

    displacement, velocity, acceleration: (n_rec, n_t, 3); t: (n_t,) [s]; coords (n_rec, 3) [m];
    load: (n_t,) force of the first load [N]; load_xyz: (3,) its point of application at t = 0
    [m]; loads: (n_loads, n_t); loads_xyz: (n_loads, n_t, 3) (moving loads move).
    """

    t: np.ndarray
    coords: np.ndarray
    displacement: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    load: np.ndarray
    load_xyz: np.ndarray
    loads: np.ndarray
    loads_xyz: np.ndarray
    dt: float
    dt_stable: float
    dt_undamped: float
    n_steps: int
    steps_done: int
    wall_time: float
    compile_time: float
    complete: bool
    snapshots: dict[str, np.ndarray] | None = None
    info: dict[str, Any] = field(default_factory=dict)


@jax.jit
def _all_finite(u: jax.Array) -> jax.Array:
    """The NaN/Inf check of SoilSolver.run after every chunk (one compile per field shape)."""
    return jnp.all(jnp.isfinite(u))


class SoilSolver:
    """Static setup of one soil model; see the module docstring.

    Args:
        mesh: the extruded mesh.
        materials: the material table (concrete values: they set the stable time step).
        loads: a :class:`~vtts_jax.soil.sources.loads.Load` or a sequence of them (built on
            ``mesh``).
        receivers: (P, 3) points [m] (or None); ``receiver_keys`` name them in errors,
            ``receiver_names`` in the output files.
        dt: time step [s] or "auto" (= ``cfl`` x the stable step); a dt above the stable
            step is refused with a ConfigError naming ``time.dt``.
        absorbing: the absorbing boundary settings (``AbsorbingSpec(enabled=False)``: none).
        rayleigh_hz: (f1, f2) [Hz], the two frequencies where the Rayleigh damping ratio
            equals each material's damping_ratio.
        symmetry_x0: quarter model: u_x = 0 on x = x_min (and no absorbing layer there).
        fixed_bottom: u = 0 on the bottom face.
        formulation: element formulation passed to ``operator.section_stiffness``.
        dtype: float32 (default) or float64 (inside ``jax.enable_x64``).
        beta_mode: "auto" (one operator call when all materials have the same Rayleigh beta),
            "uniform" or "per_element" (exact for any betas: K_e (u_e + beta_e v_e) per element,
            still one operator call).
        stiffness_damping: which elements get the Rayleigh beta K term: "all", "none" or
            "auto": those whose highest element frequency gets a damping ratio
            ``beta omega_max,e / 2 <= stiffness_xi_max`` from it (beta K shortens the stable
            step by ``sqrt(1 + xi^2) - xi``; the thin stiff lining would cut it ~5x). The
            others keep only alpha M. See docs/soil_solver.md. Or an (n_section_quads,) array:
            the fraction in [0, 1] of its material's beta each section quad carries (the
            ``beta_keep`` of another solver, for a single-rate reference with the damping of a
            local-time-stepping run).
        chunk_steps: the most steps per compiled chunk; a run of known length uses equal
            chunks of at most this (:func:`~vtts_jax.soil.solver.explicit.balanced_chunk_steps`).
        snapshot_every: record u on the "surface" node set every this many steps (0: off).
        record_every: record the receivers at every this many steps only (t = k record_every
            dt); the steps in between are built without receivers and cost nothing extra.
            None: at every ``dt_divides`` interval (the whole number of steps in it).
        record_mean: with record_every = k > 1, each record is the mean of the k step samples
            in (t - k dt, t] instead of the sample at t: an anti-aliasing box filter
            (:func:`~vtts_jax.soil.solver.explicit.trailing_means`; every step is then sampled).
        dt_divides: with dt = "auto", take the largest step below ``cfl`` x the stable one that
            divides this interval [s] a whole number of times (a force sampled at that
            interval then falls on steps: the response stage's exact superposition).
        time_stepping: "auto" (default) or "lts": local time stepping where it pays
            (:mod:`vtts_jax.soil.solver.lts`: the levels come from the element stable steps; ``dt``
            is then the coarse step, ``lts_levels`` the split; where no split is predicted
            :data:`~vtts_jax.soil.solver.lts.MIN_GAIN` times faster the scheme stays single rate);
            "single": every element at the single-rate step. The two differ in the response
            stage only, whose Green's functions "auto" runs single rate
            (:mod:`vtts_jax.response.model`; docs/soil_lts.md, "Where it is the default").
        pml_faces: the absorbing faces that carry the PML (default: all of them, as
            :func:`~vtts_jax.soil.boundary.absorbing.absorbing_faces`); the dashpots stay on
            every absorbing face. For studies of the layer (docs/soil_pml.md, "Spectral radius of
            the one-step map").
        cap_pml_beta: bound the PML's stabilising beta in the stiff concrete
            (:func:`~vtts_jax.soil.solver.setup.pml_beta_cap`; default True); False shows what
            the bound saves in dt.
        lts_substep_cfl: the margin of the stabilised substep polynomial (default: ``cfl``);
            1.0 is the plain LTS-LF of Diaz & Grote, whose fine modes reach the stability
            boundary (docs/soil_lts.md, "Stabilised polynomial").
        stability_check: "auto" (default): estimate the spectral radius of the one-step map
            at set-up wherever local time stepping is run (:meth:`check_stability`: a split that
            can grow falls back to single rate, or is refused under ``time_stepping = "lts"``);
            "always": for single rate too; "off": never (docs/soil_lts.md, "Stability check").
        lts_stretched_concrete: keep the PML's stretching in the stiff concrete of the LTS fine
            level (default False: it crosses the layer unstretched); True is the scheme that
            grows (docs/soil_lts.md, "Why it diverged"), for studies and the regression test.
        lts_fine_beta: under local time stepping with ``stiffness_damping = "auto"``, give the
            fine level's concrete its material's beta K back as far as the fine step affords it
            (default True; :func:`~vtts_jax.soil.solver.setup.lts_fine_beta_keep`); False keeps
            the single-rate policy's beta on every level, for studies.
    """

    def __init__(
        self,
        mesh: ExtrudedMesh,
        materials: MaterialTable,
        *,
        loads: Load | Sequence[Load] | None = None,
        receivers: np.ndarray | None = None,
        receiver_keys: Sequence[str] | None = None,
        receiver_names: Sequence[str] | None = None,
        dt: float | str = _TIME.dt,
        cfl: float = _TIME.cfl,
        absorbing: AbsorbingSpec | None = None,
        rayleigh_hz: tuple[float, float] = RAYLEIGH_HZ,
        symmetry_x0: bool = _SOLVER.symmetry_x0,
        fixed_bottom: bool = _SOLVER.fixed_bottom,
        formulation: str = _SOLVER.formulation,
        dtype: Any = None,
        beta_mode: str = _SOLVER.beta_mode,
        stiffness_damping: str | np.ndarray = _SOLVER.stiffness_damping,
        stiffness_xi_max: float = _SOLVER.stiffness_xi_max,
        chunk_steps: int = _TIME.chunk_steps,
        snapshot_every: int = 0,
        record_every: int | None = 1,
        record_mean: bool = False,
        dt_divides: float | None = None,
        internal_force: Callable | None = None,
        time_stepping: str = _SOLVER.time_stepping,
        pml_faces: Sequence[str] | None = None,
        cap_pml_beta: bool = True,
        lts_substep_cfl: float | None = None,
        stability_check: str = _SOLVER.stability_check,
        lts_stretched_concrete: bool = False,
        lts_fine_beta: bool = True,
    ):
        self.mesh = mesh
        self.dtype = jnp.dtype(jnp.float32 if dtype is None else dtype)
        self.absorbing = absorbing if absorbing is not None else AbsorbingSpec()
        self.rayleigh_hz = (float(rayleigh_hz[0]), float(rayleigh_hz[1]))
        self.symmetry_x0 = symmetry_x0
        self.fixed_bottom = fixed_bottom
        self.formulation = formulation
        if time_stepping not in TIME_STEPPING:
            raise ConfigError(
                f"config key 'solver.time_stepping' = {time_stepping!r}: allowed "
                + ", ".join(repr(c) for c in TIME_STEPPING)
            )
        self.time_stepping = time_stepping
        if stability_check not in STABILITY_CHECK:
            raise ConfigError(
                f"config key 'solver.stability_check' = {stability_check!r}: allowed "
                + ", ".join(repr(c) for c in STABILITY_CHECK)
            )
        if beta_mode not in ("auto", "uniform", "per_element"):
            raise ValueError(f"beta_mode must be auto, uniform or per_element, got {beta_mode!r}")
        if isinstance(loads, Load):
            loads = [loads]
        self.loads = LoadSet(list(loads)) if loads else None
        if receivers is not None:
            pts = np.atleast_2d(np.asarray(receivers, dtype=float))
            keys = receiver_keys or [f"receivers[{i}]" for i in range(len(pts))]
            self.receivers: PointWeights | None = locate_points(mesh, pts, keys)
        else:
            self.receivers = None
        n_rec = 0 if self.receivers is None else self.receivers.n_points
        self.receiver_names = (
            list(receiver_names) if receiver_names is not None else [f"r{i}" for i in range(n_rec)]
        )
        self.geom = (
            absorbing_geometry(mesh, self.absorbing, symmetry_x0)
            if self.absorbing.enabled
            else None
        )
        if self.absorbing.enabled and self.receivers is not None:
            warn_receivers_in_layer(mesh, self.absorbing, self.receivers.coords,
                                    self.receiver_names, keys, symmetry_x0)
        self.pml: PML | None = None
        if self.absorbing.enabled and self.absorbing.kind == "pml":
            pspec = self.absorbing.pml_spec()
            faces = absorbing_faces(mesh, symmetry_x0) if pml_faces is None else tuple(pml_faces)
            self.pml = PML(mesh, pspec, pml_geometry(mesh, pspec, faces))
            check_pml_strength(mesh, self.pml)
        # per section quad, an upper bound [s] of the PML's stabilising beta (set below)
        self.pml_beta_cap: np.ndarray | None = None
        self.mask = constraint_mask(
            mesh, symmetry_x0=symmetry_x0, fixed_bottom=fixed_bottom, dtype=self.dtype
        )
        self.internal_force = internal_force or make_internal_force(mesh, dtype=self.dtype)
        self.chunk_steps = int(chunk_steps)
        self.snapshot_every = int(snapshot_every)
        if self.snapshot_every:
            # whole snapshot groups per chunk
            self.chunk_steps = max(1, round(self.chunk_steps / self.snapshot_every)) * (
                self.snapshot_every
            )
        used = np.unique(mesh.section_material)
        self.n_used_materials = int(used.size)
        self.materials = materials
        stiffness_damping = check_stiffness_damping(stiffness_damping, mesh.n_section_quads)
        self.stiffness_damping = stiffness_damping
        self.stiffness_xi_max = float(stiffness_xi_max)

        # One compiled call (all betas, per element) gives everything the setup needs.
        self.beta_keep = np.ones(mesh.n_section_quads)  # per section quad: 1 = beta K applied
        self.uniform_beta = False
        raw = self._system_jit()(materials)
        ke = np.asarray(raw.ke, dtype=np.float64)
        mass = np.asarray(raw.mass, dtype=np.float64)
        rho_q = np.asarray(materials.density, dtype=np.float64)[mesh.section_material]
        from vtts_jax.soil.fem.operator import element_omega_max

        omega_q = element_omega_max(mesh, ke, mass, rho_q)
        _, beta_m = rayleigh_coefficients(
            np.asarray(materials.damping_ratio, dtype=np.float64), *self.rayleigh_hz
        )
        policy = stiffness_damping_policy(mesh, materials.names,
                                          np.asarray(beta_m)[mesh.section_material], omega_q,
                                          stiffness_damping, self.stiffness_xi_max)
        #: (nq,) 1 where a section quad carries Rayleigh beta K, 0 where only alpha M
        self.beta_keep = policy.keep
        self.stiffness_xi_at_omega_max = policy.xi_at_omega_max
        self.stiffness_damping_fraction = policy.fraction
        beta_q = policy.beta_q
        equal = bool(np.allclose(beta_q, beta_q[0], rtol=1e-12, atol=0.0))
        self.uniform_beta = beta_mode == "uniform" or (beta_mode == "auto" and equal)
        keep_q = jnp.asarray(self.beta_keep, self.dtype)
        if self.uniform_beta:
            sys0 = eqx.tree_at(
                lambda s: (s.beta_q, s.beta),
                raw,
                (None, jnp.asarray(beta_q[0], self.dtype)),
                is_leaf=lambda x: x is None,
            )
        else:
            sys0 = eqx.tree_at(lambda s: s.beta_q, raw, keep_q * raw.beta_q)

        if self.pml is not None and self.pml.spec.stiffness_xi > 0:
            self.pml_beta_cap = (
                pml_beta_cap(mesh, self.pml, ke, mass, beta_q, rho_q, omega_q) if cap_pml_beta
                else np.full(mesh.n_section_quads, np.inf)
            )
            sys0 = eqx.tree_at(
                lambda s: s.pml["groups"], sys0,
                cap_beta(sys0.pml["groups"], self.pml.geom, self.pml_beta_cap),
            )

        self._sys_setup = sys0
        # stable step from concrete values (float64 numpy)
        # the PML's stabilising beta K acts on the lagged velocity like the Rayleigh term, so it
        # enters the same bound; per quad its largest value over the slabs (conservative)
        beta_dt = beta_q
        if self.pml is not None:
            beta_dt = beta_q + self.pml.beta_per_quad(sys0.pml, mesh.n_section_quads)
        self.dt_stable, self.dt_undamped = damped_stable_time_step(
            mesh, ke, mass, beta_dt, rho_q=rho_q
        )
        self._beta_dt_policy = beta_dt
        self._keep_policy = policy.keep
        self._beta_material_q = np.asarray(beta_m, np.float64)[mesh.section_material]
        self._raw_beta_q = raw.beta_q
        self._fine_beta = bool(lts_fine_beta) and isinstance(stiffness_damping, str) and (
            stiffness_damping == "auto")
        self.pml_unstretched_q = None
        self._omega_q = omega_q
        self._chunk_steps0 = self.chunk_steps
        self._scheme_args = (dt, cfl, dt_divides, record_every, record_mean, lts_substep_cfl)
        self._stretch_concrete = bool(lts_stretched_concrete)
        self._set_scheme(time_stepping)
        #: the stability check's estimate (:class:`~vtts_jax.soil.solver.stability.
        #: StabilityEstimate`) of the scheme run, or None where none was made
        self.stability: StabilityEstimate | None = None
        #: why the scheme is not the one ``time_stepping`` chose (a fallback), or None
        self.fallback: str | None = None
        #: the estimate of the split that was given up for single rate, or None
        self.fallback_stability: StabilityEstimate | None = None
        if stability_check == "always" or (stability_check == "auto" and self.lts is not None):
            self.check_stability()

    def _set_scheme(self, time_stepping: str, dt_auto: bool = False) -> None:
        """The step, the LTS levels and the stepping functions for ``time_stepping`` (the
        materials' arrays as set up); ``dt_auto``: the automatic step whatever was asked."""
        dt, cfl, dt_divides, record_every, record_mean, lts_substep_cfl = self._scheme_args
        if dt_auto:
            dt = "auto"
        mesh, omega_q, beta_dt = self.mesh, self._omega_q, self._beta_dt_policy
        self.chunk_steps = self._chunk_steps0
        step = choose_time_step(mesh, omega_q, beta_dt, self.dt_stable, self.dt_undamped, dt,
                                cfl, time_stepping, dt_divides)
        self.dt = step.dt
        self.lts_levels: LTSLevels | None = step.levels
        #: the best split's predicted speed-up over single rate (None: not looked for, or no
        #: split exists); below :data:`~vtts_jax.soil.solver.lts.MIN_GAIN` the run is single rate
        self.lts_predicted_gain: float | None = step.predicted_gain
        self.lts: LTSFilter | None = None
        if self.lts_levels is not None and self.lts_levels.p <= 1:
            self.lts_levels = None
        substep_cfl = cfl if lts_substep_cfl is None else float(lts_substep_cfl)
        keep = self._keep_policy
        #: (nq,) the fraction of its material's beta that a fine concrete quad got back under
        #: LTS (:func:`~vtts_jax.soil.solver.setup.lts_fine_beta_keep`), or None
        self.lts_fine_beta_q = None
        if self._fine_beta and not self.uniform_beta:
            more = lts_fine_beta_keep(omega_q, self._beta_material_q, keep, beta_dt,
                                      self.lts_levels, substep_cfl)
            if more is not None:
                beta_dt = beta_dt + self._beta_material_q * (more - keep)
                self.lts_fine_beta_q = more - keep
                keep = more
        #: (nq,) the fraction of its material's Rayleigh beta each section quad carries
        self.beta_keep = keep
        #: (nq,) beta [s] per section quad that the stable steps account for (Rayleigh + PML)
        self.lts_beta_q = beta_dt
        if self.lts_levels is not None:
            self.lts = LTSFilter(mesh, self.lts_levels, beta_dt, self.dtype, substep_cfl)
        #: (nq,) bool: the section quads that cross the PML unstretched (the stiff concrete of
        #: the LTS fine level, :func:`~vtts_jax.soil.solver.setup.lts_unstretched_quads`), or None
        self.pml_unstretched_q = None if self._stretch_concrete else lts_unstretched_quads(
            mesh, self.pml, omega_q, self.lts_levels)
        sys0 = self._sys_setup
        if self.lts_fine_beta_q is not None:
            sys0 = eqx.tree_at(lambda s: s.beta_q, sys0,
                               jnp.asarray(keep, self.dtype) * self._raw_beta_q)
        if self.pml_unstretched_q is not None:
            sys0 = eqx.tree_at(lambda s: s.pml, sys0, jax.jit(self._pml_arrays)(self.materials))
        if record_every is None:
            record_every = (
                int(round(float(dt_divides) / self.dt)) if dt_divides is not None else 1
            )
        self.record_every = int(record_every)
        self.record_mean = bool(record_mean) and self.record_every > 1
        if self.record_every < 1:
            raise ValueError(f"record_every must be >= 1, got {record_every!r}")
        if self.record_every > 1:
            self.chunk_steps = max(1, round(self.chunk_steps / self.record_every)) * (
                self.record_every
            )
        self._sys0 = sys0
        #: the SystemArrays of ``materials`` as set up (what :meth:`run` uses by default)
        self.arrays = sys0
        #: the boundary's terms of the step (:mod:`vtts_jax.soil.boundary.base`)
        self.boundary: AbstractBoundary = self.pml if self.pml is not None else DiagonalBoundary()
        self._forced_step = make_forced_step(self.internal_force, self.dt, boundary=self.boundary,
                                             lts=self.lts)
        #: the static part of the model for :func:`vtts_jax.soil.solver.solve.solve`
        self.problem = Problem(step=self._forced_step, dt=self.dt, zero_state=self.zero_state)
        #: ``step(system, state, n) -> (state, records)``: one step of this model with its own
        #: loads and receivers (the building block of :meth:`run`'s chunks)
        self.step = make_step(
            self.internal_force, self.dt, self.loads, self.receivers, boundary=self.boundary,
            lts=self.lts
        )
        self._compiled: dict[Any, Any] = {}
        self.__dict__.pop("_energy_fn", None)

    def check_stability(self, steps: int = CHECK_STEPS) -> StabilityEstimate:
        """Estimate the spectral radius of this model's one-step map (no load) by power
        iteration (:mod:`vtts_jax.soil.solver.stability`) and act on it: a local time stepping
        that can grow falls back to single rate under ``time_stepping = "auto"`` (with a
        warning that says so) and is refused (SimulationError) under ``"lts"``; a single-rate
        scheme that can grow is refused. The estimate of the scheme finally run is
        :attr:`stability` and goes into :meth:`time_stepping_info`."""
        est = spectral_radius(self._forced_step, self.arrays, self.zero_state(), self.mask,
                              self.dt, steps=steps)
        self.stability = est
        if est.stable:
            return est
        what = (f"the one-step map of this model's scheme ({self._scheme_words()}) has a "
                f"spectral radius of {est.spectral_radius:.6g} per step (growth "
                f"{est.growth_rate:.3g} /s), above 1 + {est.tolerance:g}: a run would grow")
        if self.lts is not None and self.time_stepping == "auto":
            dt = self._scheme_args[0]
            too_long = not isinstance(dt, str) and dt > self.dt_stable
            self.fallback = what + "; fell back to single rate" + (
                f" at the automatic step (time.dt = {dt:g} s is above its stable limit)"
                if too_long else "")
            warnings.warn(f"solver.time_stepping = 'auto': {self.fallback}", RuntimeWarning,
                          stacklevel=2)
            self._set_scheme("single", dt_auto=too_long)
            self.fallback_stability = est
            self.stability = None  # single rate: the scheme of the rigorous step bound
            return est
        raise SimulationError(
            what + (" (config key 'solver.time_stepping' = 'lts': use 'auto' or 'single')"
                    if self.lts is not None else "")
        )

    def _scheme_words(self) -> str:
        if self.lts_levels is None:
            return f"single rate, dt = {self.dt:.4g} s"
        return f"local time stepping, dt = {self.dt:.4g} s, p = {self.lts_levels.p}"

    def time_stepping_info(self) -> dict[str, Any]:
        """The scheme as run (``config.resolved.json``'s ``derived.time_stepping``): the LTS
        levels (:meth:`~vtts_jax.soil.solver.lts.LTSLevels.resolved`) or the single-rate step."""
        if self.lts_levels is not None:
            info = self.lts_levels.resolved()
        else:
            info = {"scheme": "single", "dt": self.dt, "elements": self.mesh.n_elements}
            if self.lts_predicted_gain is not None:
                info["lts_predicted_speedup"] = self.lts_predicted_gain
        info["requested"] = self.time_stepping
        if self.stability is not None:
            info["stability"] = self.stability.resolved()
        if self.fallback is not None:
            info["fallback"] = self.fallback
            info["fallback_stability"] = self.fallback_stability.resolved()
        if self.pml_unstretched_q is not None:
            info["pml_unstretched_elements"] = int(self.pml_unstretched_q.sum()
                                                   * self.mesh.n_x_elements)
        if self.lts_fine_beta_q is not None:
            got = self.lts_fine_beta_q > 0
            info["fine_beta"] = {
                "elements": int(got.sum() * self.mesh.n_x_elements),
                "fraction_of_material_beta_mean": float(self.beta_keep[got].mean()),
                "fraction_of_material_beta_min": float(self.beta_keep[got].min()),
            }
        return info

    # -- material-dependent arrays ---------------------------------------------------------
    def _system_jit(self) -> Callable:
        key = (
            id(self.mesh), self.formulation, str(self.dtype), self.absorbing, self.rayleigh_hz,
            self.symmetry_x0, self.fixed_bottom,
            None if self.pml is None else tuple(self.pml.geom.faces),
        )
        hit = _SYSTEM_CACHE.get(key)
        if hit is None or hit[0] is not self.mesh:
            if len(_SYSTEM_CACHE) >= _SYSTEM_CACHE_SIZE:
                _SYSTEM_CACHE.pop(next(iter(_SYSTEM_CACHE)))
            hit = (self.mesh, jax.jit(
                lambda m: self.system(m, per_element_beta=True, keep=1.0, uncapped=True)
            ))
            _SYSTEM_CACHE[key] = hit
        return hit[1]

    def _quad_material(self) -> jax.Array:
        # explicit int32: numpy int64 indices trip JAX's caches across enable_x64 contexts
        return jnp.asarray(self.mesh.section_material, jnp.int32)

    def _beta_q(self, materials: MaterialTable, keep=None):
        q = self._quad_material()
        alpha, beta = rayleigh_coefficients(materials.damping_ratio, *self.rayleigh_hz)
        keep = self.beta_keep if keep is None else keep
        beta_q = jnp.asarray(beta)[q]
        return jnp.asarray(alpha)[q], beta_q * jnp.asarray(keep, beta_q.dtype)

    def system(
        self, materials: MaterialTable, per_element_beta: bool | None = None, keep=None,
        uncapped: bool = False,
    ) -> SystemArrays:
        """Stiffness, mass and damping arrays for ``materials`` (pure, differentiable).

        ``keep`` (nq,) 0/1 overrides which section quads get beta K (default: the setup's);
        ``uncapped``: the PML's stabilising beta without the setup's bound (the setup's pass).
        """
        dt_ = self.dtype
        q = self._quad_material()
        lam, mu = materials.lame()
        cp, cs = materials.wave_speeds()
        rho_q = jnp.asarray(materials.density, dt_)[q]
        lam_q, mu_q = jnp.asarray(lam, dt_)[q], jnp.asarray(mu, dt_)[q]
        alpha_q, beta_q = self._beta_q(materials, keep)
        alpha_q, beta_q = alpha_q.astype(dt_), beta_q.astype(dt_)
        ke = section_stiffness(self.mesh, lam_q, mu_q, self.formulation).astype(dt_)
        mass = lumped_mass(self.mesh, rho_q).astype(dt_)
        damping = jnp.broadcast_to(
            lumped_mass(self.mesh, rho_q * alpha_q).astype(dt_)[None], self.mesh.field_shape
        )
        if self.geom is not None:
            damping = damping + absorbing_damping(
                self.mesh,
                self.absorbing,
                self.geom,
                mass,
                rho_q,
                jnp.asarray(cp, dt_)[q],
                jnp.asarray(cs, dt_)[q],
            )
        per_element = (not self.uniform_beta) if per_element_beta is None else per_element_beta
        if per_element:
            beta_per_quad, beta = beta_q, jnp.zeros((), dt_)
        else:
            beta_per_quad, beta = None, beta_q[0]
        inv_mass = self.mask / mass[None]
        pml = None if self.pml is None else self._pml_arrays(materials, uncapped)
        return SystemArrays(
            ke, beta_per_quad, beta, inv_mass, damping * self.mask, mass, self.mask, pml
        )

    def _pml_arrays(self, materials: MaterialTable, uncapped: bool = False) -> dict:
        """The PML's arrays for ``materials`` (pure, differentiable): with the set-up's bound
        of the stabilising beta (not when ``uncapped``) and its unstretched quads."""
        dt_ = self.dtype
        q = self._quad_material()
        lam, mu = materials.lame()
        cp, _ = materials.wave_speeds()
        return pml_arrays(
            self.mesh, self.pml.spec, self.pml.geom, jnp.asarray(lam, dt_)[q],
            jnp.asarray(mu, dt_)[q], jnp.asarray(cp, dt_)[q],
            jnp.asarray(materials.density, dt_)[q], dt_,
            None if uncapped else self.pml_beta_cap,
            None if uncapped else self.pml_unstretched_q,
        )

    def zero_state(self) -> State:
        """The state at rest (with zero PML memory when the PML is on)."""
        return zero_state(self.mesh, self.dtype, self.boundary)

    def energy(self, state: State | None = None) -> float:
        """Kinetic + strain energy [J] of ``state`` (default: the state after the last run).

        Uses the stored half-step velocity: ``1/2 v^T M v + 1/2 u^T K u`` (for a state after
        the waves have passed, the O(dt) offset between u and v does not matter). With local
        time stepping the strain energy is that of the operator the scheme integrates,
        ``K_p = -M G(-M^-1 K)`` (docs/soil_lts.md, "Energy"): the true K would weigh the fine
        level's grid-scale modes, which the filter slows to the coarse step, by their true
        stiffness (for a noise field about twice the scheme's energy; tests/soil/test_soil_lts.py).
        """
        state = self.last_state if state is None else state
        return float(self._energy_jit()(self.arrays, state))

    def _energy_jit(self) -> Callable:
        """``e(system, state) -> energy`` [J] of :meth:`energy`, jitted once per scheme."""
        if "_energy_fn" not in self.__dict__:
            f = self.internal_force
            lts = self.lts

            def e(sys, st):
                ku = f(st.u, sys.ke)
                if lts is not None:
                    ku = -sys.mass[None] * lts(-sys.inv_mass * ku, sys.ke, sys.inv_mass)
                return 0.5 * jnp.sum(sys.mass[None] * st.v**2) + 0.5 * jnp.sum(st.u * ku)

            self._energy_fn = jax.jit(e)
        return self._energy_fn

    def _load_peak(self, t0: float, t1: float) -> float:
        """The loads' largest absolute amplitude [N] at 16 times in [t0, t1] (0 without loads)."""
        if self.loads is None:
            return 0.0
        if "_load_peak_fn" not in self.__dict__:
            self._load_peak_fn = jax.jit(
                lambda tt: jnp.max(jnp.abs(jax.vmap(self.loads.amplitudes)(tt))))
        tt = jnp.linspace(t0, t1, 16).astype(self.dtype)
        return float(self._load_peak_fn(tt))

    def noise_energy_history(
        self, steps: int, chunk: int = 1000, seed: int = 0, amplitude: float = 1e-6,
        on_chunk: Callable[[int, float], None] | None = None, stop_above: float = 1e3,
    ) -> np.ndarray:
        """Energy / initial energy after every ``chunk`` steps from a random initial displacement.

        A random displacement of ``amplitude`` [m] in every free dof (no loads, zero velocity and
        PML memory) seeds every mode, the grid-scale ones included, so a growing mode of the
        absorbing layer shows as a rising tail (docs/soil_pml.md, "Long runs"). Stops early once
        the ratio is above ``stop_above`` or not finite; ``on_chunk(steps_done, ratio)`` is
        called after every chunk (progress, partial results).
        """
        mesh = self.mesh
        u0 = amplitude * np.random.default_rng(seed).standard_normal(mesh.field_shape)
        state = State(jnp.asarray(u0, self.dtype) * self.mask,
                      jnp.zeros(mesh.field_shape, self.dtype), self.zero_state().pml)
        e0 = self.energy(state)
        run = jax.jit(make_chunk(self.step, chunk))
        ratios = []
        for i in range(steps // chunk):
            state = run(self.arrays, state, jnp.asarray(i * chunk, jnp.int32))[0]
            ratios.append(self.energy(state) / e0)
            if on_chunk is not None:
                on_chunk((i + 1) * chunk, ratios[-1])
            if not np.isfinite(ratios[-1]) or ratios[-1] > stop_above:
                break
        return np.array(ratios)

    # -- differentiable run ----------------------------------------------------------------
    def records(
        self,
        materials: MaterialTable,
        n_steps: int,
        *,
        chunk_steps: int | None = None,
        checkpoint: bool = True,
        state: State | None = None,
    ) -> Solution:
        """Receiver histories (n_steps, P, 3) as a pure function of ``materials``: the
        :func:`~vtts_jax.soil.solver.solve.solve` of this set-up's problem, loads and receivers.

        Differentiable (``jax.grad`` of a misfit of these w.r.t. the material table). The
        time step is the one fixed at setup. With several materials, beta is applied per
        element here whatever ``beta_mode`` (exact derivatives w.r.t. each damping ratio).
        ``chunk_steps`` defaults to ~sqrt(n_steps), the memory optimum of checkpointing.
        """
        if self.receivers is None:
            raise ValueError("records() needs receivers")
        per_element = self.n_used_materials > 1 or not self.uniform_beta
        sys = self.system(materials, per_element_beta=per_element)
        return solve(self.problem, sys, self.loads, self.receivers, n_steps, state=state,
                     chunk_steps=chunk_steps, checkpoint=checkpoint)

    # -- forward run -------------------------------------------------------------------------
    def n_steps_for(self, duration: float) -> int:
        """Number of steps covering ``duration`` [s] (t_n = n dt, n = 0 .. n_steps - 1)."""
        return int(np.floor(duration / self.dt + 1e-9)) + 1

    def run(
        self,
        n_steps: int,
        *,
        out_dir: str | Path | None = None,
        progress: bool = True,
        callback: Callable[[dict[str, Any]], None] | None = None,
        state: State | None = None,
        materials: MaterialTable | None = None,  # other values, same stable step (not checked)
        write_every_s: float = 2.0,
        stop_when: Callable[[State, int], bool] | None = None,
        watch_growth: bool = True,
    ) -> SimulationResult:
        """Run ``n_steps`` steps from rest (or ``state``) in chunks; see the module docstring.

        After every chunk the receiver record so far is written atomically to
        ``out_dir/receivers.npz`` (and the surface snapshots to ``surface_snapshots.npz``) --
        at most every ``write_every_s`` seconds of wall time, since each write rewrites the
        whole record -- then ``callback({"chunk", "steps_done", "n_steps", "t"})`` is called.
        An exception (e.g. KeyboardInterrupt, in the callback or anywhere in the loop) ends
        the run after the record up to the last finished chunk was written, and is re-raised.
        ``stop_when(state, steps_done)``, called after every chunk, ends the run early when it
        returns True (a complete run of ``steps_done`` steps: e.g. an energy criterion).
        With ``watch_growth`` a run whose energy grows by orders of magnitude while no load
        feeds it (:class:`~vtts_jax.soil.solver.growth.GrowthWatch`) is stopped with a
        SimulationError naming the time, the place and the growth rate, as a NaN/Inf is.
        """
        if materials is None:
            sys = self._sys0
        else:
            if "_run_system" not in self.__dict__:
                self._run_system = jax.jit(self.system)  # one compile per solver, not per run
            sys = self._run_system(materials)
        state = self.zero_state() if state is None else state
        nodes = self.mesh.node_sets.get("surface") if self.snapshot_every else None
        if self.snapshot_every and nodes is None:
            raise ValueError("snapshots need a 'surface' node set in the mesh")
        # a run that may stop early keeps chunk_steps, the cadence of its stop_when checks;
        # one of known length takes equal chunks, so the last one computes no wasted steps
        chunk_steps = self.chunk_steps if stop_when is not None else balanced_chunk_steps(
            n_steps, self.chunk_steps, max(self.record_every, self.snapshot_every or 1))
        key = (jax.tree_util.tree_structure((sys, state)), chunk_steps)
        t0 = time.perf_counter()
        forcing, saveat = self.loads, self.receivers
        if key not in self._compiled:
            forced, snap_every, rec_every, mean = (
                self._forced_step, self.snapshot_every, self.record_every, self.record_mean)

            def chunk_fn(sys, forcing, saveat, state, n0):
                def step(s, st, n):
                    return forced(s, forcing, saveat, st, n)

                def quiet(s, st, n):
                    return forced(s, forcing, None, st, n)

                return make_chunk(step, chunk_steps, snap_every, nodes, rec_every,
                                  quiet if rec_every > 1 else None, mean)(sys, state, n0)

            self._compiled[key] = jax.jit(chunk_fn).lower(
                sys, forcing, saveat, state, jnp.asarray(0, jnp.int32)).compile()
        compiled = self._compiled[key]
        compile_time = time.perf_counter() - t0
        n_chunks = -(-n_steps // chunk_steps)
        #: steps per chunk of the last run (padding of its last chunk: n_chunks * it - n_steps)
        self.last_chunk_steps = chunk_steps
        recs: list[tuple[np.ndarray, ...]] = []
        snaps: list[np.ndarray] = []
        bar = Progress(n_steps, "vtts soil", enabled=progress)
        t_start = time.perf_counter()
        done = 0
        written = 0
        last_write = -np.inf
        complete = False
        out = Path(out_dir) if out_dir is not None else None
        watch = GrowthWatch() if watch_growth else None
        energy = self._energy_jit() if watch_growth else None
        try:
            for c in range(n_chunks):
                n0 = jnp.asarray(c * chunk_steps, jnp.int32)
                state, rec, snap = compiled(sys, forcing, saveat, state, n0)
                take = min(chunk_steps, n_steps - done)
                if rec:
                    n_rec = -(-take // self.record_every)
                    recs.append(tuple(np.asarray(r)[:n_rec] for r in rec))
                if snap is not None:
                    n_snap = -(-take // self.snapshot_every)
                    snaps.append(np.asarray(snap)[:n_snap])
                done += take
                if not bool(_all_finite(state.u)):
                    self._raise_nonfinite(state, recs, done, take)
                if watch is not None:
                    t_a, t_b = (done - take) * self.dt, done * self.dt
                    grown = watch.update(t_b, float(energy(sys, state)),
                                         self._load_peak(t_a, t_b))
                    if grown is not None:
                        raise growth_error(grown, self.mesh, np.asarray(state.u),
                                           f"{self._scheme_words()}, stable step "
                                           f"{self.dt_stable:.4g} s")
                bar.update(take)
                if out is not None and time.perf_counter() - last_write >= write_every_s:
                    partial = self._result(recs, snaps, done, n_steps, 0.0, compile_time, False)
                    self.write_records(out, partial)
                    last_write = time.perf_counter()
                    written = done
                if callback is not None:
                    callback(
                        {"chunk": c, "steps_done": done, "n_steps": n_steps, "t": done * self.dt}
                    )
                if stop_when is not None and done < n_steps and stop_when(state, done):
                    n_steps = done
                    break
            complete = True
        finally:
            wall = time.perf_counter() - t_start
            self.last_state = state
            if not complete and out is not None and done > written:
                self.write_records(
                    out, self._result(recs, snaps, done, n_steps, wall, compile_time, False)
                )
        res = self._result(recs, snaps, done, n_steps, wall, compile_time, complete)
        if out is not None:
            self.write_records(out, res)
        return res

    def _raise_nonfinite(self, state: State, recs, done: int, take: int) -> None:
        """SimulationError naming when (the first receiver sample, else the chunk) and where (the
        first receiver, and the field node with a NaN/Inf) the solution stopped being finite."""
        u = np.asarray(state.u)
        bad = ~np.isfinite(u)
        comp, sec, ix = (int(i[0]) for i in np.nonzero(bad))
        y, z = self.mesh.section_nodes[sec]
        where = (f"at the chunk's end {int(bad.sum())} of {u.size} displacement values are "
                 f"NaN/Inf, e.g. at the node (x, y, z) = ({self.mesh.x_nodes[ix]:.3g}, {y:.3g}, "
                 f"{z:.3g}) m, component {'xyz'[comp]}")
        t0, t1 = (done - take) * self.dt, done * self.dt
        when = f"between t = {t0:.6g} s and {t1:.6g} s (steps {done - take}..{done})"
        if recs and self.receivers is not None:
            rec_u = recs[-1][0]  # (n_t_chunk, n_rec, 3) of the last chunk
            rbad = ~np.isfinite(rec_u)
            if rbad.any():
                k, r = (int(i[0]) for i in np.nonzero(rbad.any(axis=2)))
                step = done - take + k * self.record_every
                when = (f"at t = {step * self.dt:.6g} s (step {step}) at receiver "
                        f"{self.receiver_names[r]!r}")
        raise SimulationError(
            f"the soil solution became NaN/Inf {when}; {where} (dt = {self.dt:.4g} s, stable "
            f"step {self.dt_stable:.4g} s): the run diverged"
        )

    def _result(self, recs, snaps, done, n_steps, wall, compile_time, complete) -> SimulationResult:
        p = 0 if self.receivers is None else self.receivers.n_points
        if recs:
            u, v, a = (np.concatenate([r[k] for r in recs], axis=0) for k in range(3))
            if self.record_mean:
                u, v, a = (trailing_means(x, np.concatenate([r[k + 3] for r in recs], axis=0),
                                          self.record_every) for k, x in enumerate((u, v, a)))
            u, v, a = (np.transpose(x, (1, 0, 2)) for x in (u, v, a))
        else:
            u = v = a = np.zeros((p, -(-done // self.record_every), 3))
        t = np.arange(u.shape[1]) * (self.record_every * self.dt)
        loads, loads_xyz = self.load_histories(t)
        snapshots = None
        if snaps:
            nodes = self.mesh.node_sets["surface"]
            s = np.concatenate(snaps, axis=0)
            snapshots = {
                "t": np.arange(s.shape[0]) * self.snapshot_every * self.dt,
                "u": s,
                "section_nodes": self.mesh.section_nodes[nodes],
                "x_nodes": self.mesh.x_nodes,
            }
        return SimulationResult(
            t=t,
            coords=np.zeros((0, 3)) if self.receivers is None else self.receivers.coords,
            displacement=u,
            velocity=v,
            acceleration=a,
            load=loads[0] if len(loads) else np.zeros(done),
            load_xyz=loads_xyz[0, 0] if len(loads) and done else np.zeros(3),
            loads=loads,
            loads_xyz=loads_xyz,
            dt=self.dt,
            dt_stable=self.dt_stable,
            dt_undamped=self.dt_undamped,
            n_steps=n_steps,
            steps_done=done,
            wall_time=wall,
            compile_time=compile_time,
            complete=complete,
            snapshots=snapshots,
        )

    def load_histories(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(n_loads, n_t) forces [N] and (n_loads, n_t, 3) points [m] of every load at ``t``."""
        if self.loads is None or t.size == 0:
            return np.zeros((0, t.size)), np.zeros((0, t.size, 3))
        tt = jnp.asarray(t, self.dtype)
        amp = jax.vmap(self.loads.amplitudes)(tt)  # (n_t, n_loads)
        pos = jax.vmap(self.loads.positions)(tt)  # (n_t, n_loads, 3)
        return np.asarray(amp).T, np.transpose(np.asarray(pos), (1, 0, 2))

    def write_records(self, out: Path, res: SimulationResult) -> None:
        """Write receivers.npz (and surface_snapshots.npz) atomically."""
        write_npz(
            out / "receivers.npz",
            t=res.t,
            coords=res.coords,
            names=np.array(self.receiver_names, dtype=str),
            displacement=res.displacement,
            velocity=res.velocity,
            acceleration=res.acceleration,
            load=res.load,
            load_xyz=res.load_xyz,
            loads=res.loads,
            loads_xyz=res.loads_xyz,
            dt=res.dt,
            steps_done=res.steps_done,
            n_steps=res.n_steps,
            complete=res.complete,
        )
        if res.snapshots is not None:
            write_npz(out / "surface_snapshots.npz", **res.snapshots)


def simulate(
    mesh: ExtrudedMesh,
    materials: MaterialTable,
    *,
    n_steps: int | None = None,
    duration: float | None = None,
    out_dir: str | Path | None = None,
    progress: bool = False,
    callback: Callable[[dict[str, Any]], None] | None = None,
    **solver_kwargs: Any,
) -> SimulationResult:
    """One forward run: ``SoilSolver(mesh, materials, **solver_kwargs).run(...)``.

    Give ``n_steps`` or ``duration`` [s]. See :class:`SoilSolver` for the keyword arguments
    (loads, receivers, dt, absorbing, rayleigh_hz, symmetry_x0, dtype, chunk_steps, ...).
    """
    solver = SoilSolver(mesh, materials, **solver_kwargs)
    if n_steps is None:
        if duration is None:
            raise ValueError("give n_steps or duration")
        n_steps = solver.n_steps_for(duration)
    res = solver.run(n_steps, out_dir=out_dir, progress=progress, callback=callback)
    res.info["solver"] = solver
    return res
