"""The soil model's Python API: set up a mesh + materials + loads + receivers, run it.

:class:`SoilSolver` is the set-up (point location, the absorbing layer, constraint masks, the
damping policy and the stable step of :func:`~vtts_jax.soil.solver.scheme.step_bounds`, the
scheme of :func:`~vtts_jax.soil.solver.scheme.choose_scheme`, the stability check); its
``problem`` (:class:`~vtts_jax.soil.solver.solve.Problem`) is what every run compiles:

* :meth:`SoilSolver.run` -- the streaming forward run (:func:`~vtts_jax.soil.solver.stream.
  stream`): progress, checks, records written atomically as it goes, interruptible;
* :meth:`SoilSolver.records` -- the differentiable run (:func:`~vtts_jax.soil.solver.solve.solve`);
* :meth:`SoilSolver.system` -- the material-dependent arrays (:mod:`~vtts_jax.soil.solver.
  assemble`). :func:`simulate` wraps set-up and run for a one-off run.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from vtts_jax.config import ConfigError, SimulationError
from vtts_jax.soil.boundary.absorbing import (
    AbsorbingSpec,
    absorbing_faces,
    absorbing_geometry,
    warn_receivers_in_layer,
)
from vtts_jax.soil.boundary.base import AbstractBoundary, DiagonalBoundary
from vtts_jax.soil.boundary.pml import PML
from vtts_jax.soil.boundary.pml_geometry import pml_geometry
from vtts_jax.soil.fem.materials import MaterialTable
from vtts_jax.soil.fem.operator import make_internal_force
from vtts_jax.soil.mesh.receivers import PointWeights, locate_points
from vtts_jax.soil.mesh.types import ExtrudedMesh
from vtts_jax.soil.run_config import STABILITY_CHECK, TIME_STEPPING, SolverTable, TimeTable
from vtts_jax.soil.solver.assemble import assemble, first_pass_assembly, pml_system_arrays
from vtts_jax.soil.solver.explicit import (
    State,
    SystemArrays,
    balanced_chunk_steps,
    constraint_mask,
    make_step,
    zero_state,
)
from vtts_jax.soil.solver.growth import (
    GrowthWatch,
    growth_error,
    noise_energy_history,
    nonfinite_error,
)
from vtts_jax.soil.solver.result import (
    SimulationResult,
    load_histories,
    simulation_result,
    write_records,
)
from vtts_jax.soil.solver.scheme import choose_scheme, scheme_info, step_bounds
from vtts_jax.soil.solver.setup import check_pml_strength, check_stiffness_damping
from vtts_jax.soil.solver.solve import Problem, SaveAt, Solution, solve
from vtts_jax.soil.solver.stability import CHECK_STEPS, StabilityEstimate, spectral_radius
from vtts_jax.soil.solver.stream import Streamed, stream
from vtts_jax.soil.sources.loads import Load, LoadSet

# The keyword defaults are the config tables' (one place for each default)
_TIME, _SOLVER = TimeTable(), SolverTable()
#: Default Rayleigh frequencies [Hz] (see docs/soil_solver.md for the choice).
RAYLEIGH_HZ = (_SOLVER.rayleigh_f1_hz, _SOLVER.rayleigh_f2_hz)

@jax.jit
def _all_finite(u: jax.Array) -> jax.Array:
    """The NaN/Inf check of SoilSolver.run after every chunk (one compile per field shape)."""
    return jnp.all(jnp.isfinite(u))


@jax.jit
def _loads_peak(loads: Load, tt: jax.Array) -> jax.Array:
    """The loads' largest absolute amplitude [N] at the times ``tt`` (the growth watch's)."""
    return jnp.max(jnp.abs(jax.vmap(loads.amplitudes)(tt)))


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
        self.geom = (absorbing_geometry(mesh, self.absorbing, symmetry_x0)
                     if self.absorbing.enabled else None)
        if self.absorbing.enabled and self.receivers is not None:
            warn_receivers_in_layer(mesh, self.absorbing, self.receivers.coords,
                                    self.receiver_names, keys, symmetry_x0)
        self.pml: PML | None = None
        if self.absorbing.enabled and self.absorbing.kind == "pml":
            pspec = self.absorbing.pml_spec()
            faces = absorbing_faces(mesh, symmetry_x0) if pml_faces is None else tuple(pml_faces)
            self.pml = PML(mesh, pspec, pml_geometry(mesh, pspec, faces))
            check_pml_strength(mesh, self.pml)
        self.mask = constraint_mask(
            mesh, symmetry_x0=symmetry_x0, fixed_bottom=fixed_bottom, dtype=self.dtype
        )
        self.internal_force = internal_force or make_internal_force(mesh, dtype=self.dtype)
        self.chunk_steps = int(chunk_steps)
        self.snapshot_every = int(snapshot_every)
        if self.snapshot_every:  # whole snapshot groups per chunk
            self.chunk_steps = max(1, round(self.chunk_steps / self.snapshot_every)) * (
                self.snapshot_every)
        used = np.unique(mesh.section_material)
        self.n_used_materials = int(used.size)
        self.materials = materials
        stiffness_damping = check_stiffness_damping(stiffness_damping, mesh.n_section_quads)
        self.stiffness_damping = stiffness_damping
        self.stiffness_xi_max = float(stiffness_xi_max)

        # One compiled call (all betas, per element) gives everything the setup needs.
        raw = self._system_jit()(materials)
        #: the first pass of the set-up (:class:`~vtts_jax.soil.solver.scheme.StepBounds`)
        self.bounds = step_bounds(
            mesh, materials, raw, rayleigh_hz=self.rayleigh_hz,
            stiffness_damping=stiffness_damping, stiffness_xi_max=self.stiffness_xi_max,
            beta_mode=beta_mode, pml=self.pml, cap_pml_beta=cap_pml_beta, dtype=self.dtype)
        b = self.bounds
        #: (nq,) 1 where a section quad carries Rayleigh beta K, 0 where only alpha M
        self.beta_keep = b.policy.keep
        self.stiffness_xi_at_omega_max = b.policy.xi_at_omega_max
        self.stiffness_damping_fraction = b.policy.fraction
        self.uniform_beta, self.pml_beta_cap = b.uniform_beta, b.pml_beta_cap
        self.dt_stable, self.dt_undamped = b.dt_stable, b.dt_undamped
        self._raw_beta_q = raw.beta_q
        self._fine_beta = bool(lts_fine_beta) and isinstance(stiffness_damping, str) and (
            stiffness_damping == "auto")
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
        mesh, b = self.mesh, self.bounds
        self.chunk_steps = self._chunk_steps0
        #: the scheme run (:class:`~vtts_jax.soil.solver.scheme.Scheme`)
        self.scheme = choose_scheme(
            mesh, b.omega_q, b.beta_q, b.dt_stable, b.dt_undamped, dt=dt, cfl=cfl,
            time_stepping=time_stepping, dt_divides=dt_divides, keep=b.policy.keep,
            beta_material_q=b.beta_material_q,
            fine_beta=self._fine_beta and not self.uniform_beta, pml=self.pml,
            stretch_concrete=self._stretch_concrete,
            substep_cfl=cfl if lts_substep_cfl is None else float(lts_substep_cfl),
            dtype=self.dtype)
        sc = self.scheme
        self.dt, self.lts_levels, self.lts_predicted_gain, self.lts = (
            sc.dt, sc.levels, sc.predicted_gain, sc.lts)
        self.beta_keep, self.lts_beta_q = sc.beta_keep, sc.beta_q
        self.lts_fine_beta_q, self.pml_unstretched_q = sc.fine_beta_q, sc.unstretched_q
        sys0 = b.arrays
        if self.lts_fine_beta_q is not None:
            sys0 = eqx.tree_at(lambda s: s.beta_q, sys0,
                               jnp.asarray(sc.beta_keep, self.dtype) * self._raw_beta_q)
        if self.pml_unstretched_q is not None:
            sys0 = eqx.tree_at(lambda s: s.boundary, sys0,
                               jax.jit(self._pml_arrays)(self.materials))
        if record_every is None:
            record_every = int(round(float(dt_divides) / self.dt)) if dt_divides else 1
        self.record_every = int(record_every)
        self.record_mean = bool(record_mean) and self.record_every > 1
        if self.record_every < 1:
            raise ValueError(f"record_every must be >= 1, got {record_every!r}")
        if self.record_every > 1:
            self.chunk_steps = max(1, round(self.chunk_steps / self.record_every)) * (
                self.record_every)
        #: the SystemArrays of ``materials`` as set up (what :meth:`run` uses by default)
        self.arrays = sys0
        #: the boundary's terms of the step (:mod:`vtts_jax.soil.boundary.base`)
        self.boundary: AbstractBoundary = self.pml if self.pml is not None else DiagonalBoundary()
        #: the static part of the model for :func:`vtts_jax.soil.solver.solve.solve`
        self.problem = Problem.build(self.internal_force, self.dt, mesh.field_shape, self.dtype,
                                     self.boundary, self.lts)
        self._forced_step = self.problem.step
        #: ``step(system, state, n) -> (state, records)``: one step of this model with its own
        #: loads and receivers (the building block of :meth:`run`'s chunks)
        self.step = make_step(self.internal_force, self.dt, self.loads, self.receivers,
                              boundary=self.boundary, lts=self.lts)

    def check_stability(self, steps: int = CHECK_STEPS) -> StabilityEstimate:
        """Estimate the spectral radius of this model's one-step map (no load) by power
        iteration (:mod:`vtts_jax.soil.solver.stability`) and act on it: a local time stepping
        that can grow falls back to single rate under ``time_stepping = "auto"`` (with a
        warning that says so) and is refused (SimulationError) under ``"lts"``; a single-rate
        scheme that can grow is refused. The estimate of the scheme finally run is
        :attr:`stability` and goes into :meth:`time_stepping_info`."""
        est = spectral_radius(self.problem, self.arrays, self.zero_state(), self.mask,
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
        return self.scheme.words()

    def time_stepping_info(self) -> dict[str, Any]:
        """The scheme as run (``config.resolved.json``'s ``derived.time_stepping``;
        :func:`~vtts_jax.soil.solver.scheme.scheme_info`)."""
        return scheme_info(self.scheme, self.mesh, self.time_stepping, self.stability,
                           self.fallback, self.fallback_stability)

    # -- material-dependent arrays ---------------------------------------------------------
    def _system_jit(self) -> Callable:
        return first_pass_assembly(
            self.mesh, dtype=self.dtype, mask=self.mask, rayleigh_hz=self.rayleigh_hz,
            formulation=self.formulation, absorbing=self.absorbing if self.geom is not None
            else None, geom=self.geom, pml=self.pml)

    def system(
        self, materials: MaterialTable, per_element_beta: bool | None = None, keep=None,
        uncapped: bool = False,
    ) -> SystemArrays:
        """Stiffness, mass and damping arrays for ``materials`` (pure, differentiable;
        :func:`~vtts_jax.soil.solver.assemble.assemble` with this set-up's choices).

        ``keep`` (nq,) 0/1 overrides which section quads get beta K (default: the setup's);
        ``uncapped``: the PML's stabilising beta without the setup's bound (the setup's pass).
        """
        per_element = (not self.uniform_beta) if per_element_beta is None else per_element_beta
        return assemble(
            self.mesh, materials, dtype=self.dtype, mask=self.mask, rayleigh_hz=self.rayleigh_hz,
            keep=self.beta_keep if keep is None else keep, formulation=self.formulation,
            per_element_beta=per_element, absorbing=self.absorbing, geom=self.geom,
            pml=self.pml, pml_beta_cap=None if uncapped else self.pml_beta_cap,
            pml_unstretched_q=None if uncapped else self.pml_unstretched_q,
        )

    def _pml_arrays(self, materials: MaterialTable) -> dict:
        """The PML's arrays for ``materials`` with the set-up's bound and unstretched quads."""
        return pml_system_arrays(self.mesh, self.pml, materials, self.dtype, self.pml_beta_cap,
                                 self.pml_unstretched_q)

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
        return float(self.problem.energy(self.arrays, state))

    def _load_peak(self, t0: float, t1: float) -> float:
        """The loads' largest absolute amplitude [N] at 16 times in [t0, t1] (0 without loads)."""
        if self.loads is None:
            return 0.0
        tt = jnp.linspace(t0, t1, 16).astype(self.dtype)
        return float(_loads_peak(self.loads, tt))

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
        return noise_energy_history(self.problem, self.arrays, self.mask, self.loads, steps,
                                    chunk, seed, amplitude, on_chunk, stop_above)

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
            sys = self.arrays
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
        saveat = SaveAt(self.receivers, self.record_every, self.record_mean,
                        None if nodes is None else jnp.asarray(nodes, jnp.int32),
                        self.snapshot_every)
        #: steps per chunk of the last run (padding of its last chunk: n_chunks * it - n_steps)
        self.last_chunk_steps = chunk_steps
        out = Path(out_dir) if out_dir is not None else None
        watch = GrowthWatch() if watch_growth else None
        energy = self.problem.energy

        def check(state, recs, done, take):
            self.last_state = state  # also where a later check or the caller's callback raises
            if not bool(_all_finite(state.u)):
                self._raise_nonfinite(state, recs, done, take)
            if watch is not None:
                t_a, t_b = (done - take) * self.dt, done * self.dt
                grown = watch.update(t_b, float(energy(sys, state)), self._load_peak(t_a, t_b))
                if grown is not None:
                    raise growth_error(grown, self.mesh, np.asarray(state.u),
                                       f"{self._scheme_words()}, stable step "
                                       f"{self.dt_stable:.4g} s")

        def result(run: Streamed, complete: bool) -> SimulationResult:
            return simulation_result(
                run.records, run.snapshots, run.steps_done, run.n_steps, saveat=saveat,
                mesh=self.mesh, loads=self.loads, dt=self.dt, dt_stable=self.dt_stable,
                dt_undamped=self.dt_undamped, dtype=self.dtype, wall=run.wall_time,
                compile_time=run.compile_time, complete=complete)

        def save(run: Streamed) -> None:
            self.write_records(out, result(run, False))

        self.last_state = state
        run = stream(self.problem, sys, self.loads, saveat, n_steps, chunk_steps=chunk_steps,
                     state=state, check=check, save=save if out is not None else None,
                     write_every_s=write_every_s, callback=callback, stop_when=stop_when,
                     progress=progress)
        res = result(run, run.complete)
        if out is not None:
            self.write_records(out, res)
        return res

    def _raise_nonfinite(self, state: State, recs, done: int, take: int) -> None:
        raise nonfinite_error(self.mesh, np.asarray(state.u), recs, done, take, self.dt,
                              self.dt_stable, self.record_every,
                              self.receiver_names if self.receivers is not None else None)

    def load_histories(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(n_loads, n_t) forces [N] and (n_loads, n_t, 3) points [m] of every load at ``t``."""
        return load_histories(self.loads, t, self.dtype)

    def write_records(self, out: Path, res: SimulationResult) -> None:
        """Write receivers.npz (and surface_snapshots.npz) atomically."""
        write_records(out, res, self.receiver_names)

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
