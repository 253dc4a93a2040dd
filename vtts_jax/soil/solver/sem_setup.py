"""The set-up of an order-N spectral-element soil model: :func:`sem_setup`, which
:func:`~vtts_jax.soil.solver.model_setup.setup` calls for an
:class:`~vtts_jax.soil.fem.sem_extruded.ExtrudedSem` mesh.

The same choices as the hex8 set-up, made on the order-N element (docs/soil_sem.md, "Set-up"):

* the constraint mask: u_y = 0 on y = 0 of a half model, u_x = 0 on x = x_min of a quarter
  model (``solver.symmetry_x0``), all components on the bottom with ``solver.fixed_bottom``;
* the stiffness-damping policy (``solver.stiffness_damping``: "auto" keeps beta K where the
  element's highest frequency gets ``beta omega / 2 <= solver.stiffness_xi_max`` from it, as
  the hex8 set-up), with the element frequencies of the Irons bound
  (:func:`~vtts_jax.soil.fem.sem_system.sem_element_omega_max`);
* the stable step from the same bound, per element and in closed form for per-element beta
  (:func:`~vtts_jax.soil.fem.sem_system.sem_element_stable_step`), and ``time.dt`` from it
  (:func:`~vtts_jax.soil.solver.setup.choose_time_step`, single rate);
* the absorbing boundary's damping layer and dashpots at the GLL nodes
  (:mod:`vtts_jax.soil.boundary.sem_absorbing`);
* local time stepping where it pays (``solver.time_stepping``: the hex8 level choice on the
  element bounds, :class:`~vtts_jax.soil.solver.sem_lts.SemLTSFilter`), with the stability
  check of the one-step map and, under "auto", the fallback to single rate.

Not available at order N > 1, refused with a ConfigError naming the key: the PML
(``absorbing.kind = "pml"``). The hex8 ``solver.formulation`` does not apply (the GLL element
has one formulation), nor the LTS study options of the hex8 set-up (``lts_substep_cfl``,
``lts_fine_beta``, ...; the substeps use ``time.cfl``).
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from vtts_jax.config import ConfigError
from vtts_jax.soil.boundary.absorbing import absorbing_faces
from vtts_jax.soil.boundary.base import DiagonalBoundary
from vtts_jax.soil.boundary.sem_absorbing import sem_absorbing_damping, sem_absorbing_geometry
from vtts_jax.soil.boundary.spec import AbsorbingSpec
from vtts_jax.soil.fem import sem_system as ss
from vtts_jax.soil.fem.materials import MaterialTable, rayleigh_coefficients
from vtts_jax.soil.fem.sem_extruded import ExtrudedSem, geometry
from vtts_jax.soil.run_config import SolverTable, TimeTable
from vtts_jax.soil.solver.explicit import SystemArrays
from vtts_jax.soil.solver.lts import quad_stable_steps
from vtts_jax.soil.solver.scheme import Scheme, StepBounds
from vtts_jax.soil.solver.sem_lts import SemLTSFilter
from vtts_jax.soil.solver.setup import (
    check_stiffness_damping,
    choose_time_step,
    stiffness_damping_policy,
)
from vtts_jax.soil.solver.setup_info import SetupInfo, check_choices, check_stability
from vtts_jax.soil.solver.solve import Problem
from vtts_jax.soil.solver.stability import CHECK_STEPS


def constraint_faces(sem: ExtrudedSem, solver: SolverTable) -> tuple[tuple[str, ...],
                                                                       tuple[str, ...]]:
    """(roller faces, fixed faces) of :func:`~vtts_jax.soil.fem.sem_system.sem_constraint_mask`
    for this model: "y0" for a half model's symmetry plane, "x0" for ``symmetry_x0``, the
    bottom "z0" fixed for ``fixed_bottom``."""
    rollers = (("y0",) if sem.symmetric_y0 else ()) + (("x0",) if solver.symmetry_x0 else ())
    return rollers, (("z0",) if solver.fixed_bottom else ())


def _refuse(absorbing: AbsorbingSpec, order: int) -> None:
    if absorbing.enabled and absorbing.kind == "pml":
        raise ConfigError(
            f"config key 'absorbing.kind' = 'pml' is not available with mesh.order = {order} "
            "(the PML is implemented for hex8, mesh.order = 1): allowed 'damping' (the graded "
            "damping layer with dashpots), or absorbing.enabled = false")


def _element_arrays(sem: ExtrudedSem, materials: MaterialTable):
    """(lam_q, mu_q, rho_q) per section element, float64 numpy."""
    q = np.asarray(sem.section_material)
    lam, mu = (np.asarray(x, np.float64)[q] for x in materials.lame())
    return lam, mu, np.asarray(materials.density, np.float64)[q]


@dataclass
class SemSetupInfo(SetupInfo):
    """:class:`~vtts_jax.soil.solver.setup_info.SetupInfo` of an order-N model: the same
    choices by the same names (``dt``, ``dt_stable``, ``bounds``, ``scheme``, ``arrays``,
    :meth:`derived`, :meth:`time_stepping_info`); ``mesh`` is the
    :class:`~vtts_jax.soil.fem.sem_extruded.ExtrudedSem`, ``geom`` the absorbing boundary's
    :class:`~vtts_jax.soil.boundary.sem_absorbing.SemAbsorbingGeometry` (or None)."""

    sem_geom: object = None

    @property
    def order(self) -> int:
        return int(self.mesh.order)

    def system(self, materials: MaterialTable, per_element_beta: bool | None = None, keep=None,
               uncapped: bool = False) -> SystemArrays:
        """The arrays of ``materials`` with this set-up's choices (pure, differentiable): the
        stiffness, GLL mass, mask, Rayleigh damping with the policy's beta and the absorbing
        boundary. ``per_element_beta``: force the per-element form (default: as set up);
        ``uncapped`` has no meaning here (no PML)."""
        return sem_system_arrays(self.mesh, materials, self.dtype, self.rayleigh_hz,
                                 self.beta_keep if keep is None else keep, self.solver,
                                 self.absorbing, self.geom, self.sem_geom,
                                 per_element=(not self.uniform_beta) if per_element_beta is None
                                 else per_element_beta)

    def time_stepping_info(self):
        info = super().time_stepping_info()
        info["order"] = self.order
        return info


def sem_system_arrays(sem: ExtrudedSem, materials: MaterialTable, dtype, rayleigh_hz, keep,
                      solver: SolverTable, absorbing: AbsorbingSpec, absorbing_geom, geom,
                      per_element: bool | None = None) -> SystemArrays:
    """``SystemArrays`` of ``materials`` on ``sem`` (pure in ``materials``): the parts of
    :func:`~vtts_jax.soil.fem.sem_system.sem_problem_parts` with each element's beta times
    ``keep`` (nq,), plus the absorbing boundary's diagonal damping."""
    rollers, fixed = constraint_faces(sem, solver)
    sys = ss.sem_arrays(sem, materials, dtype, rayleigh_hz=rayleigh_hz, rollers=rollers,
                        fixed=fixed, geom=geom, keep=keep, per_element=per_element)
    if absorbing_geom is None:
        return sys
    q = jnp.asarray(sem.section_material, jnp.int32)
    cp, cs = materials.wave_speeds()
    rho_q = jnp.asarray(materials.density)[q].astype(dtype)
    extra = sem_absorbing_damping(sem, absorbing, absorbing_geom, sys.mass, rho_q,
                                  jnp.asarray(cp)[q].astype(dtype),
                                  jnp.asarray(cs)[q].astype(dtype))
    return SystemArrays(ke=sys.ke, beta_q=sys.beta_q, beta=sys.beta, inv_mass=sys.inv_mass,
                        damping=sys.damping + extra.astype(dtype), mass=sys.mass,
                        mask=sys.mask, boundary=None)


def sem_setup(
    sem: ExtrudedSem,
    materials: MaterialTable,
    solver: SolverTable | None = None,
    time: TimeTable | None = None,
    absorbing: AbsorbingSpec | None = None,
    *,
    dt_divides: float | None = None,
    check_steps: int = CHECK_STEPS,
) -> tuple[Problem, SemSetupInfo]:
    """The :class:`~vtts_jax.soil.solver.solve.Problem` of an order-N model and its set-up's
    choices (the module docstring; the arguments as
    :func:`~vtts_jax.soil.solver.model_setup.setup`'s)."""
    solver = SolverTable() if solver is None else solver
    time = TimeTable() if time is None else time
    absorbing = AbsorbingSpec() if absorbing is None else absorbing
    check_choices(solver)
    _refuse(absorbing, sem.order)
    dtype = jnp.dtype(time.dtype)
    rayleigh_hz = (float(solver.rayleigh_f1_hz), float(solver.rayleigh_f2_hz))
    geom = geometry(sem)
    faces = absorbing_faces(sem, solver.symmetry_x0)
    absorbing_geom = (sem_absorbing_geometry(sem, absorbing, faces, geom=geom)
                      if absorbing.enabled else None)
    mode = check_stiffness_damping(solver.stiffness_damping, sem.n_section_elements)

    lam, mu, rho = _element_arrays(sem, materials)
    _, beta_m = rayleigh_coefficients(np.asarray(materials.damping_ratio, np.float64),
                                      *rayleigh_hz)
    beta_material_q = np.asarray(beta_m, np.float64)[np.asarray(sem.section_material)]
    omega_q = ss.sem_element_omega_max(sem, lam, mu, rho, geom=geom)
    policy = stiffness_damping_policy(sem, materials.names, beta_material_q, omega_q, mode,
                                      float(solver.stiffness_xi_max))
    beta_q = policy.beta_q
    # each element's damped bound (sem_system.sem_element_stable_step's, on these omegas)
    dt_stable = float(quad_stable_steps(omega_q, beta_q).min())
    dt_undamped = float(np.min(2.0 / omega_q))
    uniform = solver.beta_mode == "uniform" or (
        solver.beta_mode == "auto" and np.ptp(beta_q) <= 1e-12 * max(np.abs(beta_q).max(),
                                                                       1e-300))
    if solver.beta_mode == "uniform" and np.ptp(beta_q) > 0:
        raise ConfigError(
            "config key 'solver.beta_mode' = 'uniform': the elements' Rayleigh betas differ "
            f"(from {beta_q.min():g} to {beta_q.max():g} s): allowed 'auto' or 'per_element'")
    arrays = jax.jit(lambda m: sem_system_arrays(
        sem, m, dtype, rayleigh_hz, policy.keep, solver, absorbing, absorbing_geom, geom,
        per_element=not uniform))(materials)
    bounds = StepBounds(omega_q, policy, beta_material_q, bool(uniform), None, beta_q,
                        dt_stable, dt_undamped, arrays)

    def scheme_for(time_stepping: str, dt) -> tuple[Scheme, SystemArrays]:
        step = choose_time_step(sem, omega_q, beta_q, dt_stable, dt_undamped, dt, time.cfl,
                                time_stepping, dt_divides)
        lts = (None if step.levels is None else
               SemLTSFilter(sem, step.levels, beta_q, dtype, cfl=time.cfl))
        return Scheme(step.dt, step.levels, step.predicted_gain, lts, policy.keep, beta_q,
                      None, None), arrays

    internal_force = ss.sem_internal_force(sem, dtype, geom=geom)
    scheme, _ = scheme_for(solver.time_stepping, time.dt)
    info = SemSetupInfo(sem, materials, solver, time, absorbing, dtype, rayleigh_hz,
                        absorbing_geom, None, DiagonalBoundary(), arrays.mask, internal_force,
                        mode, bounds, scheme, arrays, sem_geom=geom)
    return check_stability(info, scheme_for, check_steps)


__all__ = ["SemSetupInfo", "constraint_faces", "sem_setup", "sem_system_arrays"]
