"""What a soil model's set-up chose, and the checks every set-up shares: :class:`SetupInfo`,
:func:`check_choices`, :func:`check_stability` (the spectral-radius check of the one-step map
and the single-rate fallback of ``time_stepping = "auto"``).

Used by the hex8 set-up (:func:`~vtts_jax.soil.solver.model_setup.setup`) and the order-N one
(:func:`~vtts_jax.soil.solver.sem_setup.sem_setup`).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import jax
import numpy as np

from vtts_jax.config import ConfigError, SimulationError
from vtts_jax.soil.boundary.base import AbstractBoundary
from vtts_jax.soil.boundary.pml import PML
from vtts_jax.soil.boundary.spec import AbsorbingSpec
from vtts_jax.soil.fem.materials import MaterialTable, rayleigh_coefficients
from vtts_jax.soil.mesh.types import ExtrudedMesh
from vtts_jax.soil.run_config import STABILITY_CHECK, TIME_STEPPING, SolverTable, TimeTable
from vtts_jax.soil.solver.assemble import assemble
from vtts_jax.soil.solver.explicit import SystemArrays
from vtts_jax.soil.solver.scheme import Scheme, StepBounds, scheme_info
from vtts_jax.soil.solver.solve import Problem
from vtts_jax.soil.solver.stability import CHECK_STEPS, StabilityEstimate, spectral_radius

BETA_MODES = ("auto", "uniform", "per_element")


@dataclass
class SetupInfo:
    """What :func:`setup` chose (numpy, SI), and the material arrays as set up.

    Attributes:
        mesh, materials: the set-up's mesh and the materials its step was chosen for.
        solver, time, absorbing: the tables it was set up from.
        dtype: the compute dtype.
        rayleigh_hz: (f1, f2) [Hz] of the Rayleigh damping.
        geom: the absorbing layer's geometry, or None.
        pml: the PML (:class:`~vtts_jax.soil.boundary.pml.PML`; at order N
            :class:`~vtts_jax.soil.boundary.sem_pml.SemPML`), or None.
        boundary: the boundary terms of the step (the PML, or the diagonal dashpots only).
        mask: (3, n2, nxn) the constraint mask.
        internal_force: the matrix-free ``K u``.
        stiffness_damping: the checked policy ("auto", "all", "none" or an (nq,) array).
        bounds: the first pass (:class:`~vtts_jax.soil.solver.scheme.StepBounds`).
        scheme: the scheme run (:class:`~vtts_jax.soil.solver.scheme.Scheme`).
        arrays: the :class:`~vtts_jax.soil.solver.explicit.SystemArrays` of ``materials`` with
            the scheme's damping and PML (what a run uses by default).
        stability: the stability check's estimate of the scheme run, or None where none was
            made (or where the run fell back to single rate, the scheme of the rigorous bound).
        fallback: why the scheme is not the one ``solver.time_stepping`` chose, or None.
        fallback_stability: the estimate of the split given up for single rate, or None.
    """

    mesh: ExtrudedMesh
    materials: MaterialTable
    solver: SolverTable
    time: TimeTable
    absorbing: AbsorbingSpec
    dtype: Any
    rayleigh_hz: tuple[float, float]
    geom: Any
    pml: PML | None
    boundary: AbstractBoundary
    mask: jax.Array
    internal_force: Callable
    stiffness_damping: Any
    bounds: StepBounds
    scheme: Scheme
    arrays: SystemArrays
    stability: StabilityEstimate | None = None
    fallback: str | None = None
    fallback_stability: StabilityEstimate | None = None

    # -- the choices, by their names in the solver's API and config.resolved.json ------------
    @property
    def dt(self) -> float:
        """The time step [s] (the coarse one with local time stepping)."""
        return self.scheme.dt

    @property
    def dt_stable(self) -> float:
        """The damped stable single-rate step [s]."""
        return self.bounds.dt_stable

    @property
    def dt_undamped(self) -> float:
        """The stable step without beta K [s]."""
        return self.bounds.dt_undamped

    @property
    def lts(self):
        """The LTS filter, or None for single rate."""
        return self.scheme.lts

    @property
    def lts_levels(self):
        """The LTS split, or None for single rate."""
        return self.scheme.levels

    @property
    def lts_predicted_gain(self) -> float | None:
        return self.scheme.predicted_gain

    @property
    def beta_keep(self) -> np.ndarray:
        """(nq,) the fraction of its material's beta K each section quad carries."""
        return self.scheme.beta_keep

    @property
    def lts_beta_q(self) -> np.ndarray:
        """(nq,) beta [s] per section quad that the stable steps account for."""
        return self.scheme.beta_q

    @property
    def lts_fine_beta_q(self) -> np.ndarray | None:
        return self.scheme.fine_beta_q

    @property
    def pml_unstretched_q(self) -> np.ndarray | None:
        return self.scheme.unstretched_q

    @property
    def uniform_beta(self) -> bool:
        """One beta everywhere (the step's single-product path)."""
        return self.bounds.uniform_beta

    @property
    def pml_beta_cap(self) -> np.ndarray | None:
        return self.bounds.pml_beta_cap

    @property
    def stiffness_xi_at_omega_max(self) -> dict[str, float]:
        return self.bounds.policy.xi_at_omega_max

    @property
    def stiffness_damping_fraction(self) -> dict[str, float]:
        return self.bounds.policy.fraction

    @property
    def n_used_materials(self) -> int:
        return int(np.unique(self.mesh.section_material).size)

    @property
    def time_stepping(self) -> str:
        """The scheme asked for (``solver.time_stepping``)."""
        return self.solver.time_stepping

    @property
    def symmetry_x0(self) -> bool:
        return self.solver.symmetry_x0

    @property
    def fixed_bottom(self) -> bool:
        return self.solver.fixed_bottom

    @property
    def formulation(self) -> str:
        return self.solver.formulation

    @property
    def stiffness_xi_max(self) -> float:
        return float(self.solver.stiffness_xi_max)

    def time_stepping_info(self) -> dict[str, Any]:
        """The scheme as run (``config.resolved.json``'s ``derived.time_stepping``;
        :func:`~vtts_jax.soil.solver.scheme.scheme_info`)."""
        return scheme_info(self.scheme, self.mesh, self.time_stepping, self.stability,
                           self.fallback, self.fallback_stability)

    def derived(self, n_steps: int | None = None) -> dict[str, Any]:
        """What the set-up derived, as ``config.resolved.json``'s ``derived`` lists it: the
        steps [s], the Rayleigh coefficients and the damping policy per material, the absorbing
        faces, the scheme (:meth:`time_stepping_info`); ``n_steps``: the run's length, listed
        after the steps."""
        alpha, beta = rayleigh_coefficients(
            np.asarray(self.materials.damping_ratio), *self.rayleigh_hz)
        policy = self.bounds.policy
        out: dict[str, Any] = {"dt": self.dt, "dt_stable": self.dt_stable,
                               "dt_stable_undamped": self.dt_undamped}
        if n_steps is not None:
            out["n_steps"] = int(n_steps)
        out["beta_uniform"] = self.uniform_beta
        out["rayleigh"] = {
            name: {"alpha": float(a), "beta": float(b),
                   "beta_applied_fraction_of_elements": policy.fraction.get(name),
                   "xi_of_beta_at_element_omega_max": policy.xi_at_omega_max.get(name)}
            for name, a, b in zip(self.materials.names, np.asarray(alpha), np.asarray(beta),
                                  strict=True)
        }
        cq = self.solver.constant_q()
        if cq is not None:
            from vtts_jax.soil.fem.attenuation import describe

            out["rayleigh"] = "not applied: solver.damping = 'constant_q'"
            out["constant_q"] = describe(self.materials.names, self.materials.damping_ratio, cq)
        out["absorbing_faces"] = list(self.geom.faces) if self.geom is not None else []
        out["time_stepping"] = self.time_stepping_info()
        return out

    def system(self, materials: MaterialTable, per_element_beta: bool | None = None, keep=None,
               uncapped: bool = False) -> SystemArrays:
        """Stiffness, mass and damping arrays for ``materials`` (pure, differentiable;
        :func:`~vtts_jax.soil.solver.assemble.assemble` with this set-up's choices).

        ``keep`` (nq,) overrides the fraction of its beta K each section quad gets (default:
        the set-up's); ``uncapped``: the PML's stabilising beta without the set-up's bound.
        """
        per_element = (not self.uniform_beta) if per_element_beta is None else per_element_beta
        return assemble(
            self.mesh, materials, dtype=self.dtype, mask=self.mask, rayleigh_hz=self.rayleigh_hz,
            keep=self.beta_keep if keep is None else keep, formulation=self.formulation,
            per_element_beta=per_element, absorbing=self.absorbing, geom=self.geom,
            pml=self.pml, pml_beta_cap=None if uncapped else self.pml_beta_cap,
            pml_unstretched_q=None if uncapped else self.pml_unstretched_q,
            constant_q=self.solver.constant_q(),
        )


def check_choices(solver: SolverTable) -> None:
    """The choices a table built in code (``replace``, not parsed) may get wrong."""
    if solver.time_stepping not in TIME_STEPPING:
        raise ConfigError(
            f"config key 'solver.time_stepping' = {solver.time_stepping!r}: allowed "
            + ", ".join(repr(c) for c in TIME_STEPPING))
    if solver.stability_check not in STABILITY_CHECK:
        raise ConfigError(
            f"config key 'solver.stability_check' = {solver.stability_check!r}: allowed "
            + ", ".join(repr(c) for c in STABILITY_CHECK))
    if solver.beta_mode not in BETA_MODES:
        raise ValueError(f"beta_mode must be auto, uniform or per_element, got "
                         f"{solver.beta_mode!r}")


def check_stability(info: SetupInfo, scheme_for: Callable, check_steps: int = CHECK_STEPS
                    ) -> tuple[Problem, SetupInfo]:
    """(the problem to run, ``info``) after the stability check of ``info.scheme`` where
    ``solver.stability_check`` asks for it ("always", or "auto" with local time stepping).

    A scheme whose one-step map grows is a SimulationError, except a local time stepping under
    ``time_stepping = "auto"``, which falls back to single rate (``scheme_for("single", dt)``
    gives the scheme and arrays; ``info`` records the fallback and warns)."""
    problem = problem_of(info)
    solver, time, scheme = info.solver, info.time, info.scheme
    check = solver.stability_check
    if not (check == "always" or (check == "auto" and scheme.lts is not None)):
        return problem, info
    est = spectral_radius(problem, info.arrays, problem.zero_state(), info.mask, scheme.dt,
                          steps=check_steps)
    info.stability = est
    if est.stable:
        return problem, info
    what = (f"the one-step map of this model's scheme ({scheme.words()}) has a "
            f"spectral radius of {est.spectral_radius:.6g} per step (growth "
            f"{est.growth_rate:.3g} /s), above 1 + {est.tolerance:g}: a run would grow")
    if scheme.lts is None or solver.time_stepping != "auto":
        raise SimulationError(
            what + (" (config key 'solver.time_stepping' = 'lts': use 'auto' or 'single')"
                    if scheme.lts is not None else ""))
    too_long = not isinstance(time.dt, str) and time.dt > info.bounds.dt_stable
    info.fallback = what + "; fell back to single rate" + (
        f" at the automatic step (time.dt = {time.dt:g} s is above its stable limit)"
        if too_long else "")
    warnings.warn(f"solver.time_stepping = 'auto': {info.fallback}", RuntimeWarning,
                  stacklevel=3)
    info.scheme, info.arrays = scheme_for("single", "auto" if too_long else time.dt)
    info.fallback_stability = est
    info.stability = None  # single rate: the scheme of the rigorous step bound
    return problem_of(info), info


def problem_of(info: SetupInfo) -> Problem:
    """The :class:`~vtts_jax.soil.solver.solve.Problem` of a set-up's choices."""
    att = getattr(info.arrays, "attenuation", None)
    return Problem.build(info.internal_force, info.dt, info.mesh.field_shape, info.dtype,
                         info.boundary, info.lts,
                         anelastic=0 if att is None else att.mechanisms)
