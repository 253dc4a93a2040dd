"""The time-stepping scheme a set-up runs: the stable step, the local-time-stepping split and
what the split changes in the damping and the PML.

:func:`step_bounds` is the set-up's first pass (numpy, float64, from one compiled assembly of
the materials with every beta per element): the element frequency bounds, the stiffness-damping
policy (:func:`~vtts_jax.soil.solver.setup.stiffness_damping_policy`), the bound of the PML's
stabilising beta in the stiff concrete (:func:`~vtts_jax.soil.solver.setup.pml_beta_cap`) and
the damped stable step (:func:`~vtts_jax.soil.solver.explicit.damped_stable_time_step`).
:func:`choose_scheme` is the second pass (numpy, not traced): from the element
frequencies and the stable steps of the first pass it picks the step and the levels
(:func:`~vtts_jax.soil.solver.setup.choose_time_step`), gives the fine level's concrete its
material's beta back as far as the fine step affords it
(:func:`~vtts_jax.soil.solver.setup.lts_fine_beta_keep`), builds the filter
(:class:`~vtts_jax.soil.solver.lts.LTSFilter`) and marks the quads that cross the PML
unstretched (:func:`~vtts_jax.soil.solver.setup.lts_unstretched_quads`). The stability check
may send a set-up back here for single rate (``SoilSolver.check_stability``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from vtts_jax.soil.boundary.pml import PML, cap_beta
from vtts_jax.soil.fem.materials import MaterialTable, rayleigh_coefficients
from vtts_jax.soil.fem.operator import element_omega_max
from vtts_jax.soil.mesh.types import ExtrudedMesh
from vtts_jax.soil.solver.explicit import SystemArrays, damped_stable_time_step
from vtts_jax.soil.solver.lts import LTSFilter, LTSLevels
from vtts_jax.soil.solver.setup import (
    StiffnessDamping,
    choose_time_step,
    lts_unstretched_quads,
    pml_beta_cap,
    stiffness_damping_policy,
    with_fine_beta,
)
from vtts_jax.soil.solver.stability import StabilityEstimate


@dataclass
class StepBounds:
    """The first pass of a set-up (see the module docstring).

    Attributes:
        omega_q: (nq,) the element frequency bound of each section quad [rad/s].
        policy: which quads carry their material's beta K.
        beta_material_q: (nq,) each quad's material Rayleigh beta [s].
        uniform_beta: one beta everywhere (the step's single-product path).
        pml_beta_cap: (nq,) the bound [s] of the PML's stabilising beta, or None.
        beta_q: (nq,) the beta [s] the stable step accounts for (the policy's + the PML's).
        dt_stable, dt_undamped: the stable steps with and without beta K [s].
        arrays: the SystemArrays of the materials with the policy's beta and the PML's bound.
    """

    omega_q: np.ndarray
    policy: StiffnessDamping
    beta_material_q: np.ndarray
    uniform_beta: bool
    pml_beta_cap: np.ndarray | None
    beta_q: np.ndarray
    dt_stable: float
    dt_undamped: float
    arrays: SystemArrays


def step_bounds(mesh: ExtrudedMesh, materials: MaterialTable, raw: SystemArrays, *,
                rayleigh_hz: tuple[float, float], stiffness_damping, stiffness_xi_max: float,
                beta_mode: str, pml: PML | None, cap_pml_beta: bool, dtype,
                constant_q: bool = False) -> StepBounds:
    """The first pass from ``raw``: the assembly of ``materials`` with every beta per element
    (keep = 1) and the PML's beta unbounded; ``constant_q``: the materials carry no Rayleigh
    beta (constant Q replaces it)."""
    ke = np.asarray(raw.ke, dtype=np.float64)
    mass = np.asarray(raw.mass, dtype=np.float64)
    rho_q = np.asarray(materials.density, dtype=np.float64)[mesh.section_material]
    omega_q = element_omega_max(mesh, ke, mass, rho_q)
    _, beta_m = rayleigh_coefficients(
        np.asarray(materials.damping_ratio, dtype=np.float64), *rayleigh_hz)
    if constant_q:
        beta_m = np.zeros_like(beta_m)
    beta_material_q = np.asarray(beta_m, np.float64)[mesh.section_material]
    policy = stiffness_damping_policy(mesh, materials.names, beta_material_q, omega_q,
                                      stiffness_damping, stiffness_xi_max)
    beta_q = policy.beta_q
    equal = bool(np.allclose(beta_q, beta_q[0], rtol=1e-12, atol=0.0))
    uniform = beta_mode == "uniform" or (beta_mode == "auto" and equal)
    if uniform:
        arrays = eqx.tree_at(lambda s: (s.beta_q, s.beta), raw,
                             (None, jnp.asarray(beta_q[0], dtype)), is_leaf=lambda x: x is None)
    else:
        arrays = eqx.tree_at(lambda s: s.beta_q, raw,
                             jnp.asarray(policy.keep, dtype) * raw.beta_q)
    cap = None
    if pml is not None and pml.spec.stiffness_xi > 0:
        cap = (pml_beta_cap(mesh, pml, ke, mass, beta_q, rho_q, omega_q) if cap_pml_beta
               else np.full(mesh.n_section_quads, np.inf))
        arrays = eqx.tree_at(lambda s: s.boundary.groups, arrays,
                             cap_beta(arrays.boundary.groups, pml.geom, cap))
    # the PML's stabilising beta K acts on the lagged velocity like the Rayleigh term, so it
    # enters the same bound; per quad its largest value over the slabs (conservative)
    beta_dt = beta_q
    if pml is not None:
        beta_dt = beta_q + pml.beta_per_quad(arrays.boundary, mesh.n_section_quads)
    dt_stable, dt_undamped = damped_stable_time_step(mesh, ke, mass, beta_dt, rho_q=rho_q)
    return StepBounds(omega_q, policy, beta_material_q, uniform, cap, beta_dt, dt_stable,
                      dt_undamped, arrays)


@dataclass
class Scheme:
    """The scheme of a set-up.

    Attributes:
        dt: the step [s] (the coarse one with local time stepping).
        levels: the LTS split, or None for single rate.
        predicted_gain: the best split's predicted speed-up over single rate (None: not looked
            for, or no split exists); below :data:`~vtts_jax.soil.solver.lts.MIN_GAIN` the run
            is single rate.
        lts: the filter of the split, or None.
        beta_keep: (nq,) the fraction of its material's Rayleigh beta each section quad carries.
        beta_q: (nq,) beta [s] per section quad that the stable steps account for (Rayleigh +
            PML).
        fine_beta_q: (nq,) the fraction of its material's beta that a fine concrete quad got
            back under LTS, or None.
        unstretched_q: (nq,) bool, the section quads that cross the PML unstretched (the stiff
            concrete of the LTS fine level), or None.
    """

    dt: float
    levels: LTSLevels | None
    predicted_gain: float | None
    lts: LTSFilter | None
    beta_keep: np.ndarray
    beta_q: np.ndarray
    fine_beta_q: np.ndarray | None
    unstretched_q: np.ndarray | None

    def words(self) -> str:
        """The scheme in a few words (for errors and warnings)."""
        if self.levels is None:
            return f"single rate, dt = {self.dt:.4g} s"
        return f"local time stepping, dt = {self.dt:.4g} s, p = {self.levels.p}"


def choose_scheme(
    mesh: ExtrudedMesh, omega_q: np.ndarray, beta_q: np.ndarray, dt_stable: float,
    dt_undamped: float, *, dt: float | str, cfl: float, time_stepping: str,
    dt_divides: float | None, keep: np.ndarray, beta_material_q: np.ndarray, fine_beta: bool,
    pml: PML | None, stretch_concrete: bool, substep_cfl: float, dtype,
) -> Scheme:
    """The scheme for ``time_stepping`` ("auto", "lts" or "single"; see the module docstring).

    ``omega_q``: (nq,) element frequency bounds [rad/s]; ``beta_q``: (nq,) the beta [s] of the
    stiffness-damping policy ``keep`` plus the PML's, which the stable steps ``dt_stable`` and
    ``dt_undamped`` [s] account for; ``beta_material_q``: (nq,) each quad's material beta [s];
    ``fine_beta``: whether the fine level's concrete may get its beta back.
    """
    step = choose_time_step(mesh, omega_q, beta_q, dt_stable, dt_undamped, dt, cfl,
                            time_stepping, dt_divides)
    levels = step.levels if step.levels is not None and step.levels.p > 1 else None
    fine_beta_q = None
    if fine_beta:
        keep, beta_q, fine_beta_q = with_fine_beta(omega_q, beta_material_q, keep, beta_q,
                                                   levels, substep_cfl)
    lts = None if levels is None else LTSFilter(mesh, levels, beta_q, dtype, substep_cfl)
    unstretched = None if stretch_concrete else lts_unstretched_quads(mesh, pml, omega_q, levels)
    return Scheme(step.dt, levels, step.predicted_gain, lts, keep, beta_q, fine_beta_q,
                  unstretched)


def scheme_info(scheme: Scheme, mesh: ExtrudedMesh, requested: str,
                stability: StabilityEstimate | None, fallback: str | None,
                fallback_stability: StabilityEstimate | None) -> dict[str, Any]:
    """The scheme as run (``config.resolved.json``'s ``derived.time_stepping``): the LTS levels
    (:meth:`~vtts_jax.soil.solver.lts.LTSLevels.resolved`) or the single-rate step, what was
    asked, the stability estimate and any fallback."""
    if scheme.levels is not None:
        info = scheme.levels.resolved()
    else:
        info = {"scheme": "single", "dt": scheme.dt, "elements": mesh.n_elements}
        if scheme.predicted_gain is not None:
            info["lts_predicted_speedup"] = scheme.predicted_gain
    info["requested"] = requested
    if stability is not None:
        info["stability"] = stability.resolved()
    if fallback is not None:
        info["fallback"] = fallback
        info["fallback_stability"] = fallback_stability.resolved()
    if scheme.unstretched_q is not None:
        info["pml_unstretched_elements"] = int(scheme.unstretched_q.sum() * mesh.n_x_elements)
    if scheme.fine_beta_q is not None:
        got = scheme.fine_beta_q > 0
        info["fine_beta"] = {
            "elements": int(got.sum() * mesh.n_x_elements),
            "fraction_of_material_beta_mean": float(scheme.beta_keep[got].mean()),
            "fraction_of_material_beta_min": float(scheme.beta_keep[got].min()),
        }
    return info
