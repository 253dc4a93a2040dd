"""The set-up of a soil model: ``setup(mesh, materials, solver, time, absorbing) -> (Problem,
SetupInfo)``.

The set-up is numpy (float64) but for one compiled assembly of the materials: the absorbing
layer's geometry and the PML (:mod:`vtts_jax.soil.boundary`), the constraint mask, the first
pass (:func:`~vtts_jax.soil.solver.scheme.step_bounds`: element bounds, stiffness-damping
policy, PML cap, stable step), the scheme (:func:`~vtts_jax.soil.solver.scheme.choose_scheme`:
step, LTS split, fine-level beta, unstretched PML quads) and the stability check
(:func:`~vtts_jax.soil.solver.stability.spectral_radius`; a local time stepping that can grow
falls back to single rate under ``time_stepping = "auto"``, docs/soil_lts.md). Loads and
receivers are not part of it: they are the forcing and the :class:`~vtts_jax.soil.solver.solve.
SaveAt` of a run (:func:`~vtts_jax.soil.solver.solve.solve`,
:func:`~vtts_jax.soil.solver.stream.stream`).

The :class:`~vtts_jax.soil.solver.solve.Problem` is what runs compile (hashed by value); the
:class:`SetupInfo` is everything the set-up chose, the material arrays as set up and
:meth:`SetupInfo.system` to assemble other materials with the same choices.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from functools import partial

import equinox as eqx
import jax
import jax.numpy as jnp

from vtts_jax.soil.boundary.absorbing import absorbing_faces, absorbing_geometry
from vtts_jax.soil.boundary.base import DiagonalBoundary
from vtts_jax.soil.boundary.pml import PML
from vtts_jax.soil.boundary.pml_geometry import pml_geometry
from vtts_jax.soil.boundary.spec import AbsorbingSpec
from vtts_jax.soil.fem.materials import MaterialTable
from vtts_jax.soil.fem.operator import make_internal_force
from vtts_jax.soil.mesh.types import ExtrudedMesh
from vtts_jax.soil.run_config import SolverTable, TimeTable
from vtts_jax.soil.solver.assemble import first_pass_assembly, pml_system_arrays
from vtts_jax.soil.solver.explicit import SystemArrays, constraint_mask
from vtts_jax.soil.solver.scheme import (
    Scheme,
    choose_scheme,
    step_bounds,
)
from vtts_jax.soil.solver.setup import check_pml_strength, check_stiffness_damping
from vtts_jax.soil.solver.setup_info import (
    BETA_MODES,
    SetupInfo,
    check_choices,
    check_stability,
)
from vtts_jax.soil.solver.solve import Problem
from vtts_jax.soil.solver.stability import CHECK_STEPS


def setup(
    mesh: ExtrudedMesh,
    materials: MaterialTable,
    solver: SolverTable | None = None,
    time: TimeTable | None = None,
    absorbing: AbsorbingSpec | None = None,
    *,
    dt_divides: float | None = None,
    internal_force: Callable | None = None,
    pml_faces: Sequence[str] | None = None,
    cap_pml_beta: bool = True,
    lts_substep_cfl: float | None = None,
    lts_stretched_concrete: bool = False,
    lts_fine_beta: bool = True,
    check_steps: int = CHECK_STEPS,
) -> tuple[Problem, SetupInfo]:
    """The :class:`~vtts_jax.soil.solver.solve.Problem` of a soil model and what its set-up
    chose (see the module docstring).

    Args:
        mesh: the extruded mesh: hex8 (:class:`~vtts_jax.soil.mesh.types.ExtrudedMesh`), or
            order-N spectral elements (:class:`~vtts_jax.soil.fem.sem_extruded.ExtrudedSem`,
            set up by :func:`~vtts_jax.soil.solver.sem_setup.sem_setup`, with its PML and
            LTS, but no ``internal_force``, ``pml_faces`` or LTS study options).
        materials: the material table (concrete values: they set the stable step).
        solver: ``[solver]`` (formulation, Rayleigh frequencies, damping policy, constraints,
            time stepping, stability check); ``stiffness_damping`` may also be an (nq,) array
            of the fraction of its material's beta each section quad carries (the
            ``beta_keep`` of another set-up).
        time: ``[time]``: ``dt`` [s] or "auto" (``cfl`` x the stable step; a dt above the
            stable step is refused with a ConfigError naming ``time.dt``) and ``dtype``.
        absorbing: ``[absorbing]`` (``AbsorbingSpec(enabled=False)``: none).
        dt_divides: with dt = "auto", the largest step below ``cfl`` x the stable one that
            divides this interval [s] a whole number of times.
        internal_force: another matrix-free ``K u`` (default: the mesh's hex8 operator).
        pml_faces: the absorbing faces that carry the PML (default: all of them).
        cap_pml_beta: bound the PML's stabilising beta in the stiff concrete.
        lts_substep_cfl: the margin of the stabilised substep polynomial (default: ``cfl``).
        lts_stretched_concrete: keep the PML's stretching in the LTS fine level's concrete.
        lts_fine_beta: give the fine level's concrete its material's beta back as far as the
            fine step affords it (with ``stiffness_damping = "auto"``).
        check_steps: the stability check's power-iteration steps.

    The study options are those of :class:`~vtts_jax.soil.solver.simulate.SoilSolver`
    (docs/soil_pml.md, docs/soil_lts.md).
    """
    if not isinstance(mesh, ExtrudedMesh):
        # an order-N mesh (ExtrudedSem): its own set-up; imported here, it imports this module
        from vtts_jax.soil.solver.sem_setup import sem_setup

        if internal_force is not None or pml_faces is not None:
            raise ValueError("internal_force and pml_faces are hex8 (mesh.order = 1) options")
        return sem_setup(mesh, materials, solver, time, absorbing, dt_divides=dt_divides,
                         check_steps=check_steps, lts_fine_beta=lts_fine_beta)
    solver = SolverTable() if solver is None else solver
    time = TimeTable() if time is None else time
    absorbing = AbsorbingSpec() if absorbing is None else absorbing
    check_choices(solver)
    constant_q = solver.constant_q()
    dtype = jnp.dtype(time.dtype)
    rayleigh_hz = (float(solver.rayleigh_f1_hz), float(solver.rayleigh_f2_hz))
    geom = (absorbing_geometry(mesh, absorbing, solver.symmetry_x0)
            if absorbing.enabled else None)
    pml = None
    if absorbing.enabled and absorbing.kind == "pml":
        pspec = absorbing.pml_spec()
        unused = absorbing.unused_pml_keys(1)
        if unused:
            warnings.warn(unused, UserWarning, stacklevel=3)
        faces = (absorbing_faces(mesh, solver.symmetry_x0) if pml_faces is None
                 else tuple(pml_faces))
        pml = PML(mesh, pspec, pml_geometry(mesh, pspec, faces),
                  mechanisms=0 if constant_q is None else constant_q.mechanisms)
        check_pml_strength(mesh, pml)
    mask = constraint_mask(mesh, symmetry_x0=solver.symmetry_x0,
                           fixed_bottom=solver.fixed_bottom, dtype=dtype)
    internal_force = internal_force or make_internal_force(mesh, dtype=dtype)
    stiffness_damping = check_stiffness_damping(solver.stiffness_damping, mesh.n_section_quads)

    # One compiled call (all betas, per element) gives everything the set-up needs.
    raw = first_pass_assembly(
        mesh, dtype=dtype, mask=mask, rayleigh_hz=rayleigh_hz, formulation=solver.formulation,
        absorbing=absorbing if geom is not None else None, geom=geom, pml=pml,
        constant_q=constant_q)(materials)
    bounds = step_bounds(
        mesh, materials, raw, rayleigh_hz=rayleigh_hz, stiffness_damping=stiffness_damping,
        stiffness_xi_max=float(solver.stiffness_xi_max), beta_mode=solver.beta_mode, pml=pml,
        cap_pml_beta=cap_pml_beta, dtype=dtype, constant_q=constant_q is not None)
    fine_beta = bool(lts_fine_beta) and isinstance(stiffness_damping, str) and (
        stiffness_damping == "auto") and not bounds.uniform_beta
    substep_cfl = time.cfl if lts_substep_cfl is None else float(lts_substep_cfl)

    def scheme_for(time_stepping: str, dt) -> tuple[Scheme, SystemArrays]:
        scheme = choose_scheme(
            mesh, bounds.omega_q, bounds.beta_q, bounds.dt_stable, bounds.dt_undamped, dt=dt,
            cfl=time.cfl, time_stepping=time_stepping, dt_divides=dt_divides,
            keep=bounds.policy.keep, beta_material_q=bounds.beta_material_q,
            fine_beta=fine_beta, pml=pml, stretch_concrete=bool(lts_stretched_concrete),
            substep_cfl=substep_cfl, dtype=dtype)
        arrays = bounds.arrays
        if scheme.fine_beta_q is not None:
            arrays = eqx.tree_at(lambda s: s.beta_q, arrays,
                                 jnp.asarray(scheme.beta_keep, dtype) * raw.beta_q)
        if scheme.unstretched_q is not None:
            pml_arrays = jax.jit(partial(pml_system_arrays, mesh, pml, dtype=dtype,
                                         beta_cap=bounds.pml_beta_cap,
                                         unstretched_q=scheme.unstretched_q,
                                         constant_q=constant_q))
            arrays = eqx.tree_at(lambda s: s.boundary, arrays, pml_arrays(materials))
        return scheme, arrays

    boundary = pml if pml is not None else DiagonalBoundary()
    scheme, arrays = scheme_for(solver.time_stepping, time.dt)
    info = SetupInfo(mesh, materials, solver, time, absorbing, dtype, rayleigh_hz, geom, pml,
                     boundary, mask, internal_force, stiffness_damping, bounds, scheme, arrays)
    return check_stability(info, scheme_for, check_steps)


__all__ = ["BETA_MODES", "SetupInfo", "check_stability", "setup"]
