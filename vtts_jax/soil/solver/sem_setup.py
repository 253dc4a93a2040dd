"""The set-up of an order-N spectral-element soil model: :func:`sem_setup`, which
:func:`~vtts_jax.soil.solver.model_setup.setup` calls for an
:class:`~vtts_jax.soil.fem.sem_extruded.ExtrudedSem` mesh.

The same choices as the hex8 set-up, made on the order-N element (docs/soil_sem.md, "Set-up"):

* the constraint mask: u_y = 0 on y = 0 of a half model, u_x = 0 on x = x_min of a quarter
  model (``solver.symmetry_x0``), all components on the bottom with ``solver.fixed_bottom``;
* the stiffness-damping policy (``solver.stiffness_damping``): "auto" takes beta K from the
  structural concrete only (:func:`~vtts_jax.soil.solver.setup.structural_quads`), where the
  element's highest frequency (the Irons bound,
  :func:`~vtts_jax.soil.fem.sem_system.sem_element_omega_max`) gets
  ``beta omega / 2 > solver.stiffness_xi_max`` from it. Unlike hex8's rule, every soil
  element keeps it: the order-N bound is ~N^2 hex8's, so the soil's elements pass
  ``stiffness_xi_max`` too (xi up to 1.05 on the paper's model at order 4, 2.3 m), and without
  beta K the soil would be damped by alpha M alone (xi = 0.0022 at 40 Hz for 0.02);
* the stable step from the same bound, per element and in closed form for per-element beta
  (:func:`~vtts_jax.soil.fem.sem_system.sem_element_stable_step`), and ``time.dt`` from it
  (:func:`~vtts_jax.soil.solver.setup.choose_time_step`, single rate);
* the absorbing boundary's damping layer and dashpots at the GLL nodes
  (:mod:`vtts_jax.soil.boundary.sem_absorbing`);
* the PML (``absorbing.kind = "pml"``) with the stretching at every GLL point
  (:mod:`vtts_jax.soil.boundary.sem_pml`), refused where its low-frequency stretch
  ``d_0 / alpha`` is above the measured stable bound (:func:`check_pml_stretch`): d_0 from the
  host soil's Cp in stiffer elements,
  its stabilising beta bounded in the stiff concrete as for hex8 (:func:`pml_beta_cap`) and
  counted in the stable step, the fine level's concrete unstretched under LTS;
* local time stepping where it pays (``solver.time_stepping``: the hex8 level choice on the
  element bounds, :class:`~vtts_jax.soil.solver.sem_lts.SemLTSFilter`), with the stability
  check of the one-step map and, under "auto", the fallback to single rate;
* under LTS the fine level's concrete gets its material's beta back as far as its substeps
  allow (:func:`~vtts_jax.soil.solver.setup.lts_fine_beta_keep`, as hex8; ``lts_fine_beta =
  False`` keeps the policy's beta), so that it does not ring undamped above the band.

The hex8 ``solver.formulation`` does not apply (the GLL element has one formulation), nor the
other LTS study options of the hex8 set-up (``lts_substep_cfl``, ``lts_stretched_concrete``;
the substeps use ``time.cfl``).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from vtts_jax.config import ConfigError
from vtts_jax.soil.boundary.absorbing import absorbing_faces
from vtts_jax.soil.boundary.base import DiagonalBoundary
from vtts_jax.soil.boundary.sem_absorbing import sem_absorbing_damping, sem_absorbing_geometry
from vtts_jax.soil.boundary.sem_pml import (
    STABLE_SEM_STRETCH,
    SemPML,
    low_frequency_stretch,
    sem_pml_arrays,
    sem_pml_geometry,
)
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
    PML_STIFF_STEP_FRACTION,
    check_stiffness_damping,
    choose_time_step,
    lts_unstretched_quads,
    stiff_pml_quads,
    stiffness_damping_policy,
    structural_quads,
    with_fine_beta,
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


def check_pml_stretch(pml: SemPML, cp_q: np.ndarray) -> None:
    """ConfigError when the order-N PML's low-frequency stretch ``d_0 / alpha``
    (:func:`~vtts_jax.soil.boundary.sem_pml.low_frequency_stretch`, the elements' P-wave speeds
    ``cp_q`` [m/s]) is above the largest measured stable
    (:data:`~vtts_jax.soil.boundary.sem_pml.STABLE_SEM_STRETCH`), naming the allowed ranges of
    ``absorbing.pml_sem_alpha_hz`` and ``absorbing.pml_reflection``."""
    spec = pml.spec
    stretch, d0_max = low_frequency_stretch(spec, pml.geom, cp_q)
    if stretch <= STABLE_SEM_STRETCH:
        return
    alpha_min_hz = d0_max / (2.0 * np.pi * STABLE_SEM_STRETCH)
    # d_0 is proportional to ln(1/R): the weakest layer within the bound at this alpha
    r_min = float(np.exp(-np.log(1.0 / spec.reflection) * STABLE_SEM_STRETCH / stretch))
    raise ConfigError(
        f"config key 'absorbing.pml_sem_alpha_hz' = {spec.alpha_hz:g} is too low for this "
        f"model's order-N PML: its stiffest stretched soil gets d_0 = {d0_max:.4g} /s "
        f"(absorbing.pml_reflection = {spec.reflection:g}, thickness {spec.thickness:g} m), "
        f"a low-frequency stretch d_0 / (2 pi alpha) = {stretch:.3g}, above "
        f"{STABLE_SEM_STRETCH:g}, the largest measured stable (docs/soil_pml.md, 'Order N'): "
        f"allowed pml_sem_alpha_hz >= {alpha_min_hz:.3g} Hz, or pml_reflection in "
        f"[{r_min:.3g}, 1) at this alpha")


def pml_beta_cap(pml: SemPML, omega_q: np.ndarray, beta_q: np.ndarray) -> np.ndarray:
    """(nq,) bound [s] of the PML's stabilising beta per section element: in the stiff
    concrete (:func:`~vtts_jax.soil.solver.setup.stiff_pml_quads`) the largest beta that keeps
    the element's own damped step (closed form, ``omega^2 dt^2 + 2 b omega^2 dt <= 4``) at
    PML_STIFF_STEP_FRACTION of the step without the PML's beta, less its Rayleigh ``beta_q``;
    elsewhere unbounded (the hex8 rule, docs/soil_pml.md "Stiff inclusions")."""
    dt = PML_STIFF_STEP_FRACTION * float(quad_stable_steps(omega_q, beta_q).min())
    room = (4.0 / (omega_q * omega_q) - dt * dt) / (2.0 * dt) - beta_q
    cap = np.full(omega_q.shape, np.inf)
    stiff = stiff_pml_quads(pml.mesh, pml, omega_q)
    cap[stiff] = np.maximum(room[stiff], 0.0)
    return cap


def _element_arrays(sem: ExtrudedSem, materials: MaterialTable, constant_q=None):
    """(lam_q, mu_q, rho_q) per section element, float64 numpy: with ``constant_q`` the
    unrelaxed moduli (what the stable step is bounded by)."""
    q = np.asarray(sem.section_material)
    lam, mu = (np.asarray(x, np.float64) for x in materials.lame())
    if constant_q is not None:
        from vtts_jax.soil.fem import attenuation as at

        with jax.enable_x64(True):
            r = np.asarray(at.unrelaxed_factor(at.anelastic_coefficients(
                np.asarray(materials.damping_ratio, np.float64), constant_q), constant_q))
        lam, mu = lam * r, mu * r
    return lam[q], mu[q], np.asarray(materials.density, np.float64)[q]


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
        ``uncapped``: the PML's stabilising beta without the set-up's bound."""
        return sem_system_arrays(self.mesh, materials, self.dtype, self.rayleigh_hz,
                                 self.beta_keep if keep is None else keep, self.solver,
                                 self.absorbing, self.geom, self.sem_geom,
                                 per_element=(not self.uniform_beta) if per_element_beta is None
                                 else per_element_beta, pml=self.pml,
                                 pml_beta_cap=None if uncapped else self.pml_beta_cap,
                                 pml_unstretched_q=None if uncapped else self.pml_unstretched_q)

    def time_stepping_info(self):
        info = super().time_stepping_info()
        info["order"] = self.order
        return info


def sem_system_arrays(sem: ExtrudedSem, materials: MaterialTable, dtype, rayleigh_hz, keep,
                      solver: SolverTable, absorbing: AbsorbingSpec, absorbing_geom, geom,
                      per_element: bool | None = None, pml: SemPML | None = None,
                      pml_beta_cap: np.ndarray | None = None,
                      pml_unstretched_q: np.ndarray | None = None) -> SystemArrays:
    """``SystemArrays`` of ``materials`` on ``sem`` (pure in ``materials``): the parts of
    :func:`~vtts_jax.soil.fem.sem_system.sem_problem_parts` with each element's beta times
    ``keep`` (nq,), plus the absorbing boundary's diagonal damping and, with ``pml``, its
    arrays (:func:`~vtts_jax.soil.boundary.sem_pml.sem_pml_arrays`, the stabilising beta
    bounded by ``pml_beta_cap``, the elements of ``pml_unstretched_q`` unstretched)."""
    rollers, fixed = constraint_faces(sem, solver)
    sys = ss.sem_arrays(sem, materials, dtype, rayleigh_hz=rayleigh_hz, rollers=rollers,
                        fixed=fixed, geom=geom, keep=keep, per_element=per_element,
                        constant_q=solver.constant_q())
    if absorbing_geom is None:
        return sys
    q = jnp.asarray(sem.section_material, jnp.int32)
    cp, cs = materials.wave_speeds()
    rho_q = jnp.asarray(materials.density)[q].astype(dtype)
    cp_q = jnp.asarray(cp)[q].astype(dtype)
    extra = sem_absorbing_damping(sem, absorbing, absorbing_geom, sys.mass, rho_q, cp_q,
                                  jnp.asarray(cs)[q].astype(dtype))
    boundary = None
    if pml is not None:
        lam_q, mu_q = sys.ke
        boundary = sem_pml_arrays(sem, pml.spec, pml.geom, geom, lam_q, mu_q, cp_q, rho_q,
                                  dtype, beta_cap_q=pml_beta_cap,
                                  unstretched_q=pml_unstretched_q,
                                  y_q=None if sys.attenuation is None else sys.attenuation.y_q)
    return SystemArrays(ke=sys.ke, beta_q=sys.beta_q, beta=sys.beta, inv_mass=sys.inv_mass,
                        damping=sys.damping + extra.astype(dtype), mass=sys.mass,
                        mask=sys.mask, boundary=boundary, attenuation=sys.attenuation)


def sem_setup(
    sem: ExtrudedSem,
    materials: MaterialTable,
    solver: SolverTable | None = None,
    time: TimeTable | None = None,
    absorbing: AbsorbingSpec | None = None,
    *,
    dt_divides: float | None = None,
    check_steps: int = CHECK_STEPS,
    lts_fine_beta: bool = True,
) -> tuple[Problem, SemSetupInfo]:
    """The :class:`~vtts_jax.soil.solver.solve.Problem` of an order-N model and its set-up's
    choices (the module docstring; the arguments as
    :func:`~vtts_jax.soil.solver.model_setup.setup`'s)."""
    solver = SolverTable() if solver is None else solver
    time = TimeTable() if time is None else time
    absorbing = AbsorbingSpec() if absorbing is None else absorbing
    check_choices(solver)
    dtype = jnp.dtype(time.dtype)
    rayleigh_hz = (float(solver.rayleigh_f1_hz), float(solver.rayleigh_f2_hz))
    geom = geometry(sem)
    faces = absorbing_faces(sem, solver.symmetry_x0)
    absorbing_geom = (sem_absorbing_geometry(sem, absorbing, faces, geom=geom)
                      if absorbing.enabled else None)
    mode = check_stiffness_damping(solver.stiffness_damping, sem.n_section_elements)

    constant_q = solver.constant_q()
    lam, mu, rho = _element_arrays(sem, materials, constant_q)
    _, beta_m = rayleigh_coefficients(np.asarray(materials.damping_ratio, np.float64),
                                      *rayleigh_hz)
    if constant_q is not None:
        beta_m = np.zeros_like(beta_m)  # constant Q replaces Rayleigh's alpha M and beta K
    beta_material_q = np.asarray(beta_m, np.float64)[np.asarray(sem.section_material)]
    omega_q = ss.sem_element_omega_max(sem, lam, mu, rho, geom=geom)
    cp_q = np.sqrt((lam + 2.0 * mu) / rho)
    policy = stiffness_damping_policy(sem, materials.names, beta_material_q, omega_q, mode,
                                      float(solver.stiffness_xi_max),
                                      droppable_q=structural_quads(cp_q))
    beta_q = policy.beta_q
    uniform = solver.beta_mode == "uniform" or (
        solver.beta_mode == "auto" and np.ptp(beta_q) <= 1e-12 * max(np.abs(beta_q).max(),
                                                                       1e-300))
    if solver.beta_mode == "uniform" and np.ptp(beta_q) > 0:
        raise ConfigError(
            "config key 'solver.beta_mode' = 'uniform': the elements' Rayleigh betas differ "
            f"(from {beta_q.min():g} to {beta_q.max():g} s): allowed 'auto' or 'per_element'")
    pml, cap = None, None
    if absorbing.enabled and absorbing.kind == "pml":
        pspec = absorbing.pml_spec(sem.order)
        unused = absorbing.unused_pml_keys(sem.order)
        if unused:
            warnings.warn(unused, UserWarning, stacklevel=3)
        pml = SemPML(sem, pspec, sem_pml_geometry(sem, pspec, faces), geom,
                     mechanisms=0 if constant_q is None else constant_q.mechanisms)
        check_pml_stretch(pml, cp_q)
        if pspec.stiffness_xi > 0:
            cap = pml_beta_cap(pml, omega_q, beta_q)

    def arrays_for(unstretched, keep):
        return jax.jit(lambda m: sem_system_arrays(
            sem, m, dtype, rayleigh_hz, keep, solver, absorbing, absorbing_geom, geom,
            per_element=not uniform, pml=pml, pml_beta_cap=cap,
            pml_unstretched_q=unstretched))(materials)

    arrays = arrays_for(None, policy.keep)
    # the PML's stabilising beta acts on the lagged velocity like the Rayleigh term: it enters
    # the same per-element bound (its largest value over the element's points: conservative)
    beta_dt = beta_q if pml is None else beta_q + pml.beta_per_quad(
        arrays.boundary, sem.n_section_elements)
    dt_stable = float(quad_stable_steps(omega_q, beta_dt).min())
    dt_undamped = float(np.min(2.0 / omega_q))
    bounds = StepBounds(omega_q, policy, beta_material_q, bool(uniform), cap, beta_dt,
                        dt_stable, dt_undamped, arrays)

    fine_beta = bool(lts_fine_beta) and isinstance(mode, str) and mode == "auto" and not uniform

    def scheme_for(time_stepping: str, dt) -> tuple[Scheme, SystemArrays]:
        step = choose_time_step(sem, omega_q, beta_dt, dt_stable, dt_undamped, dt, time.cfl,
                                time_stepping, dt_divides)
        keep, beta_step, fine_q = (with_fine_beta(omega_q, beta_material_q, policy.keep,
                                                  beta_dt, step.levels, time.cfl)
                                   if fine_beta else (policy.keep, beta_dt, None))
        lts = (None if step.levels is None else
               SemLTSFilter(sem, step.levels, beta_step, dtype, cfl=time.cfl))
        unstretched = lts_unstretched_quads(sem, pml, omega_q, step.levels)
        same = unstretched is None and fine_q is None
        return (Scheme(step.dt, step.levels, step.predicted_gain, lts, keep, beta_step, fine_q,
                       unstretched),
                arrays if same else arrays_for(unstretched, keep))

    internal_force = ss.sem_internal_force(sem, dtype, geom=geom)
    scheme, arrays = scheme_for(solver.time_stepping, time.dt)
    info = SemSetupInfo(sem, materials, solver, time, absorbing, dtype, rayleigh_hz,
                        absorbing_geom, pml, DiagonalBoundary() if pml is None else pml,
                        arrays.mask, internal_force, mode, bounds, scheme, arrays,
                        sem_geom=geom)
    return check_stability(info, scheme_for, check_steps)


__all__ = ["SemSetupInfo", "check_pml_stretch", "constraint_faces", "pml_beta_cap", "sem_setup",
           "sem_system_arrays"]
