"""The soil model's Python API: a mesh + materials + loads + receivers, set up and run.

:class:`SoilSolver` is the facade of :func:`~vtts_jax.soil.solver.model_setup.setup` (the
absorbing layer, the constraint mask, the damping policy and stable step, the scheme, the
stability check) with the loads and receivers of one model (point location, names); its
``problem`` (:class:`~vtts_jax.soil.solver.solve.Problem`) is what every run compiles and its
``info`` (:class:`~vtts_jax.soil.solver.model_setup.SetupInfo`) what the set-up chose, whose
attributes are the solver's (``solver.dt``, ``solver.scheme``, ``solver.arrays``, ...):

* :meth:`SoilSolver.run` -- the streaming forward run (:func:`~vtts_jax.soil.solver.stream.
  stream`): progress, checks, records written atomically as it goes, interruptible;
* :meth:`SoilSolver.records` -- the differentiable run (:func:`~vtts_jax.soil.solver.solve.solve`);
* :meth:`SoilSolver.system` -- the material-dependent arrays (:mod:`~vtts_jax.soil.solver.
  assemble`). :func:`simulate` wraps set-up and run for a one-off run.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from vtts_jax.soil.boundary.absorbing import warn_receivers_in_layer
from vtts_jax.soil.boundary.spec import AbsorbingSpec
from vtts_jax.soil.fem.materials import MaterialTable
from vtts_jax.soil.mesh.receivers import PointWeights, locate_points
from vtts_jax.soil.mesh.types import ExtrudedMesh
from vtts_jax.soil.run_config import SolverTable, TimeTable
from vtts_jax.soil.solver.explicit import State, SystemArrays, balanced_chunk_steps, make_step
from vtts_jax.soil.solver.growth import (
    GrowthWatch,
    growth_error,
    noise_energy_history,
    nonfinite_error,
)
from vtts_jax.soil.solver.model_setup import setup
from vtts_jax.soil.solver.result import (
    SimulationResult,
    load_histories,
    simulation_result,
    write_records,
)
from vtts_jax.soil.solver.saveat import SaveAt
from vtts_jax.soil.solver.solve import solve
from vtts_jax.soil.solver.stream import Streamed, stream
from vtts_jax.soil.sources.loads import Load, LoadSet

#: Default Rayleigh frequencies [Hz] (``[solver]``'s; docs/soil_solver.md for the choice).
RAYLEIGH_HZ = (SolverTable().rayleigh_f1_hz, SolverTable().rayleigh_f2_hz)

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

    The settings of ``[solver]`` and ``[time]`` come from ``solver`` (a
    :class:`~vtts_jax.soil.run_config.SolverTable`) and ``time`` (a
    :class:`~vtts_jax.soil.run_config.TimeTable`), by default the tables' defaults; each of the
    keywords of the same names below that is given (not None) replaces its table's key.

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
        dtype: float32 or float64 (inside ``jax.enable_x64``); default: ``time.dtype``.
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
            at set-up wherever local time stepping is run
            (:func:`~vtts_jax.soil.solver.model_setup.setup`: a split that can grow falls
            back to single rate, or is refused under ``time_stepping = "lts"``);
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
        dt: float | str | None = None,
        cfl: float | None = None,
        absorbing: AbsorbingSpec | None = None,
        rayleigh_hz: tuple[float, float] | None = None,
        symmetry_x0: bool | None = None,
        fixed_bottom: bool | None = None,
        formulation: str | None = None,
        dtype: Any = None,
        beta_mode: str | None = None,
        stiffness_damping: str | np.ndarray | None = None,
        stiffness_xi_max: float | None = None,
        chunk_steps: int | None = None,
        snapshot_every: int = 0,
        record_every: int | None = 1,
        record_mean: bool = False,
        dt_divides: float | None = None,
        internal_force: Callable | None = None,
        time_stepping: str | None = None,
        pml_faces: Sequence[str] | None = None,
        cap_pml_beta: bool = True,
        lts_substep_cfl: float | None = None,
        stability_check: str | None = None,
        lts_stretched_concrete: bool = False,
        lts_fine_beta: bool = True,
        solver: SolverTable | None = None,
        time: TimeTable | None = None,
    ):
        solver = SolverTable() if solver is None else solver
        time = TimeTable() if time is None else time
        # a keyword given replaces its table's key (None: the table's value)
        given = {"formulation": formulation, "beta_mode": beta_mode,
                 "stiffness_damping": stiffness_damping, "stiffness_xi_max": stiffness_xi_max,
                 "symmetry_x0": symmetry_x0, "fixed_bottom": fixed_bottom,
                 "time_stepping": time_stepping, "stability_check": stability_check}
        if rayleigh_hz is not None:
            given["rayleigh_f1_hz"], given["rayleigh_f2_hz"] = map(float, rayleigh_hz)
        solver = solver.replace(**{k: v for k, v in given.items() if v is not None})
        given = {"dt": dt, "cfl": cfl, "chunk_steps": chunk_steps,
                 "dtype": None if dtype is None else jnp.dtype(dtype).name}
        time = time.replace(**{k: v for k, v in given.items() if v is not None})
        if isinstance(loads, Load):
            loads = [loads]
        self.loads = LoadSet(list(loads)) if loads else None
        absorbing = absorbing if absorbing is not None else AbsorbingSpec()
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
        if absorbing.enabled and self.receivers is not None:
            warn_receivers_in_layer(mesh, absorbing, self.receivers.coords,
                                    self.receiver_names, keys, solver.symmetry_x0)
        #: the static part of the model (:class:`~vtts_jax.soil.solver.solve.Problem`) and what
        #: the set-up chose (:class:`~vtts_jax.soil.solver.model_setup.SetupInfo`; its
        #: attributes are this solver's: ``dt``, ``dt_stable``, ``scheme``, ``arrays``, ...)
        self.problem, self.info = setup(
            mesh, materials, solver, time, absorbing, dt_divides=dt_divides,
            internal_force=internal_force, pml_faces=pml_faces, cap_pml_beta=cap_pml_beta,
            lts_substep_cfl=lts_substep_cfl, lts_stretched_concrete=lts_stretched_concrete,
            lts_fine_beta=lts_fine_beta)
        dt = self.info.dt
        self.snapshot_every = int(snapshot_every)
        self.chunk_steps = int(time.chunk_steps)
        if self.snapshot_every:  # whole snapshot groups per chunk
            self.chunk_steps = max(1, round(self.chunk_steps / self.snapshot_every)) * (
                self.snapshot_every)
        if record_every is None:
            record_every = int(round(float(dt_divides) / dt)) if dt_divides else 1
        self.record_every = int(record_every)
        self.record_mean = bool(record_mean) and self.record_every > 1
        if self.record_every < 1:
            raise ValueError(f"record_every must be >= 1, got {record_every!r}")
        if self.record_every > 1:
            self.chunk_steps = max(1, round(self.chunk_steps / self.record_every)) * (
                self.record_every)
        #: ``step(system, state, n) -> (state, records)``: one step of this model with its own
        #: loads and receivers
        self.step = make_step(self.internal_force, dt, self.loads, self.receivers,
                              boundary=self.boundary, lts=self.lts)

    def __getattr__(self, name: str) -> Any:
        # the set-up's choices are the solver's attributes (solver.dt, solver.scheme, ...)
        if name == "info":
            raise AttributeError(name)
        return getattr(self.info, name)

    def system(self, materials: MaterialTable, per_element_beta: bool | None = None, keep=None,
               uncapped: bool = False) -> SystemArrays:
        """Stiffness, mass and damping arrays for ``materials`` (pure, differentiable;
        :meth:`~vtts_jax.soil.solver.model_setup.SetupInfo.system`)."""
        return self.info.system(materials, per_element_beta, keep, uncapped)

    def zero_state(self) -> State:
        """The state at rest (with zero PML memory when the PML is on)."""
        return self.problem.zero_state()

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

    def _load_peak(self, t0: float, t1: float, loads=None) -> float:
        """The largest absolute amplitude [N] of ``loads`` (default the set-up's) at 16 times in
        [t0, t1] (0 without loads)."""
        loads = self.loads if loads is None else loads
        if loads is None:
            return 0.0
        tt = jnp.linspace(t0, t1, 16).astype(self.dtype)
        return float(_loads_peak(loads, tt))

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
    ) -> SimulationResult:
        """Receiver histories (P, n_steps, 3) as a pure function of ``materials``: the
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
        loads: Load | Sequence[Load] | None = None,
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
        ``loads`` replaces the set-up's loads for this run (the same kinds and shapes run
        without a new compile: e.g. one unit load after another on one set-up).
        """
        loads = self.loads if loads is None else LoadSet(
            [loads] if isinstance(loads, Load) else list(loads))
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
                grown = watch.update(t_b, float(energy(sys, state)),
                                     self._load_peak(t_a, t_b, loads))
                if grown is not None:
                    raise growth_error(grown, self.mesh, np.asarray(state.u),
                                       f"{self.scheme.words()}, stable step "
                                       f"{self.dt_stable:.4g} s")

        def result(run: Streamed, complete: bool) -> SimulationResult:
            return simulation_result(
                run.records, run.snapshots, run.steps_done, run.n_steps, saveat=saveat,
                mesh=self.mesh, loads=loads, dt=self.dt, dt_stable=self.dt_stable,
                dt_undamped=self.dt_undamped, dtype=self.dtype, wall=run.wall_time,
                compile_time=run.compile_time, complete=complete)

        def save(run: Streamed) -> None:
            self.write_records(out, result(run, False))

        self.last_state = state
        run = stream(self.problem, sys, loads, saveat, n_steps, chunk_steps=chunk_steps,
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
