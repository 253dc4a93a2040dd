"""The numpy set-up of a soil model: the choices made once from concrete values, before
anything is traced (:class:`~vtts_jax.soil.solver.simulate.SoilSolver` calls these).

* :func:`stiffness_damping_policy`: which elements carry Rayleigh ``beta K``;
* :func:`check_pml_strength`: a PML too strong for the mesh is refused;
* :func:`pml_beta_cap`: the bound of the PML's stabilising beta in the stiff concrete;
* :func:`choose_time_step`: the step (single rate or the LTS coarse step), the LTS levels.

Each is a function of numpy arrays (float64) and settings; none imports a compiled program.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vtts_jax.config import ConfigError
from vtts_jax.soil.boundary.pml_geometry import (
    STABLE_STRENGTH,
    layer_quads,
    min_stable_reflection,
    pml_strength,
)
from vtts_jax.soil.mesh.types import ExtrudedMesh
from vtts_jax.soil.solver.explicit import damped_stable_time_step
from vtts_jax.soil.solver.lts import (
    MAX_SUBSTEPS,
    MIN_CFL,
    MIN_GAIN,
    LTSLevels,
    choose_levels,
    levels_for_dt,
)

#: The PML's beta in elements stiffer than the soil is bounded so that their own stable step is
#: this fraction of the step without the PML's beta. Reduced tunnel model (the paper's layers,
#: lining and base crossing the x-end layers), noise-seeded, 20,000 steps at 0.9 x the resulting
#: step: 0.8 and 0.9 decayed, 0.95 grew (1e-3 -> 3.6e3) and 1.0 grew 1e6-fold within 4,000 steps
#: (the concrete's grid-scale mode keeps too little beta); 0.85 leaves a margin
#: (docs/soil_pml.md, "Stiff inclusions").
PML_STIFF_STEP_FRACTION = 0.85

#: a section quad is structural concrete (:func:`structural_quads`) where its P-wave speed is
#: above this times the median quad's: the paper's and the benchmark's concrete is 5-10x its
#: soil, their soil layers within 2x of each other
STRUCTURAL_CP_RATIO = 3.0


@dataclass(frozen=True)
class StiffnessDamping:
    """Where Rayleigh ``beta K`` is applied.

    Attributes:
        keep: (nq,) 1 where a section quad carries beta K, 0 where it keeps only alpha M.
        beta_q: (nq,) the beta [s] applied per section quad (``keep`` times the material's).
        xi_at_omega_max: per used material, the largest damping ratio beta K gives an
            element's highest frequency (before the policy).
        fraction: per used material, the fraction of its elements that carry beta K (0 for
            a material whose beta is 0, as every material's under constant Q).
    """

    keep: np.ndarray
    beta_q: np.ndarray
    xi_at_omega_max: dict[str, float]
    fraction: dict[str, float]


def check_stiffness_damping(mode, n_quads: int):
    """``mode`` of :func:`stiffness_damping_policy` checked: "auto", "all", "none", or an
    (n_quads,) array of fractions in [0, 1] (returned as float64); ValueError otherwise."""
    if isinstance(mode, str):
        if mode not in ("auto", "all", "none"):
            raise ValueError(f"stiffness_damping must be auto, all or none, got {mode!r}")
        return mode
    keep = np.asarray(mode, np.float64)
    if keep.shape != (n_quads,) or not (np.all(keep >= 0.0) and np.all(keep <= 1.0)):
        raise ValueError(
            "stiffness_damping as an array must have one fraction in [0, 1] per section quad, "
            f"shape ({n_quads},); got shape {keep.shape}, range [{keep.min():g}, "
            f"{keep.max():g}]"
        )
    return keep


def structural_quads(cp_q: np.ndarray) -> np.ndarray:
    """(nq,) bool: the section quads of a stiff inclusion (the tunnel's concrete), those whose
    P-wave speed ``cp_q`` [m/s] is more than STRUCTURAL_CP_RATIO times the median over the
    section's quads (the soil's). A homogeneous or layered soil has none."""
    cp_q = np.asarray(cp_q, np.float64)
    return cp_q > STRUCTURAL_CP_RATIO * np.median(cp_q)


def stiffness_damping_policy(mesh: ExtrudedMesh, names, beta_all_q: np.ndarray,
                             omega_q: np.ndarray, mode, xi_max: float,
                             droppable_q: np.ndarray | None = None) -> StiffnessDamping:
    """The elements that carry beta K: "all", "none" or "auto" (those whose highest element
    frequency ``omega_q`` [rad/s] gets a damping ratio ``beta omega / 2 <= xi_max`` from it;
    beta K shortens the stable step by ``sqrt(1 + xi^2) - xi``, so the thin stiff lining would
    cut it ~5x), or an (nq,) array of the fractions of their beta the quads carry.
    ``beta_all_q`` (nq,) [s]: each quad's material beta; ``droppable_q`` (nq,) bool: the quads
    "auto" may take beta K from (None: all; the order-N set-up passes the structural ones,
    :func:`structural_quads`, because its element bound puts every soil element above
    ``xi_max`` and the soil would be damped by alpha M alone)."""
    keep = np.ones(mesh.n_section_quads)
    xi_q = beta_all_q * omega_q / 2.0
    if not isinstance(mode, str):
        keep = np.asarray(mode, np.float64).copy()
    elif mode == "none":
        keep[:] = 0.0
    elif mode == "auto":
        drop = xi_q > xi_max
        if droppable_q is not None:
            drop &= np.asarray(droppable_q, bool)
        keep[drop] = 0.0
    xi, frac = {}, {}
    for m in np.unique(mesh.section_material):
        sel = mesh.section_material == m
        xi[names[m]] = float(xi_q[sel].max())
        frac[names[m]] = float((keep[sel] * (beta_all_q[sel] > 0.0)).mean())
    return StiffnessDamping(keep, beta_all_q * keep, xi, frac)


def check_pml_strength(mesh: ExtrudedMesh, pml) -> None:
    """ConfigError when the PML's largest element damping ``d h / Cp`` is above the largest
    measured stable (:data:`~vtts_jax.soil.boundary.pml.STABLE_STRENGTH`), naming the range of
    ``absorbing.pml_reflection`` that is allowed."""
    spec = pml.spec
    strength = pml_strength(mesh, spec, pml.geom)
    if strength > STABLE_STRENGTH:
        r_min = min_stable_reflection(mesh, spec, pml.geom)
        raise ConfigError(
            f"config key 'absorbing.pml_reflection' = {spec.reflection:g} is too strong "
            f"for this mesh: with absorbing.thickness = {spec.thickness:g} m and "
            f"absorbing.pml_power = {spec.power:g} its largest element gets "
            f"d h / Cp = {strength:.3g}, above {STABLE_STRENGTH:g}, the largest measured "
            "stable (docs/soil_pml.md): allowed pml_reflection in "
            f"[{r_min:.3g}, 1), or a thicker layer or smaller elements in it"
        )


def stiff_pml_quads(mesh: ExtrudedMesh, pml, omega_q: np.ndarray) -> np.ndarray:
    """(nq,) bool: the section quads stiffer than the PML's soil, those whose highest element
    frequency ``omega_q`` [rad/s] is more than twice the median over the PML's quads (the
    structural concrete that crosses the x-end layers)."""
    in_pml = layer_quads(pml.geom.groups, mesh.n_section_quads)
    return omega_q > 2.0 * np.median(omega_q[in_pml])


def lts_unstretched_quads(mesh: ExtrudedMesh, pml, omega_q: np.ndarray,
                          levels: LTSLevels | None) -> np.ndarray | None:
    """(nq,) bool, the section quads that cross the PML unstretched under local time stepping:
    the stiff concrete (:func:`stiff_pml_quads`) of the fine level. Stretched, its elements'
    PML forces, evaluated at the coarse step and filtered, make a growing mode of the lining
    near 100 Hz (x 1.105 per coarse step on the benchmark box); unstretched, the scheme's
    spectral radius is 1 (docs/soil_lts.md, "Why it diverged"). None where nothing changes
    (single rate, or no stiff quad on the fine level)."""
    if levels is None or pml is None:
        return None
    out = np.zeros(mesh.n_section_quads, bool)
    out[np.asarray(levels.fine_quads)] = True
    out &= stiff_pml_quads(mesh, pml, omega_q)
    return out if out.any() else None


def lts_fine_beta_keep(omega_q: np.ndarray, beta_material_q: np.ndarray, keep: np.ndarray,
                       beta_dt_q: np.ndarray, levels: LTSLevels | None,
                       substep_cfl: float) -> np.ndarray | None:
    """(nq,) the fraction of its material's Rayleigh beta each section quad carries under local
    time stepping, or None where nothing changes (single rate; no fine quad without beta).

    The stiffness-damping policy (:func:`stiffness_damping_policy`) takes beta K from the stiff
    concrete because it would cut the single-rate step ~5x. On the LTS fine level the concrete
    is stepped at Δt / p, and each fine quad is stable under the substeps' polynomial while
    ``(Δt / s)² ω² (1 + 2 b / Δt) <= 4`` with ``s = p sqrt(κ)``
    (:func:`~vtts_jax.soil.solver.lts.quad_stable_steps`), i.e. for a total beta
    ``b <= (4 s² / ω² - Δt²) / (2 Δt)``. A fine quad the policy left without beta K gets its
    material's beta back up to that bound, less the beta it already has (``beta_dt_q``: the
    PML's stabilising beta): the split, its p and its margin are unchanged. The quads that set
    p keep ~0; those with slack (the base, the thicker lining segments) damp the concrete's
    ringing above the band (~435 Hz in the base of the paper's model: docs/soil_lts.md,
    "Damping, loads and the absorbing layers")."""
    if levels is None:
        return None
    fine = np.asarray(levels.fine_quads)
    keep = np.asarray(keep, np.float64)
    cand = fine[(keep[fine] < 1.0) & (np.asarray(beta_material_q)[fine] > 0.0)]
    if cand.size == 0:
        return None
    from vtts_jax.soil.solver.lts import chebyshev_parameters

    s = levels.p * np.sqrt(chebyshev_parameters(levels.p, substep_cfl)[2])
    dt = levels.dt
    w = np.asarray(omega_q, np.float64)[cand]
    room = (4.0 * s * s / (w * w) - dt * dt) / (2.0 * dt) - np.asarray(beta_dt_q)[cand]
    add = np.clip(room / np.asarray(beta_material_q)[cand], 0.0, 1.0 - keep[cand])
    if not np.any(add > 0.0):
        return None
    out = keep.copy()
    out[cand] += add
    return out


def with_fine_beta(omega_q: np.ndarray, beta_material_q: np.ndarray, keep: np.ndarray,
                   beta_q: np.ndarray, levels: LTSLevels | None, substep_cfl: float
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """(keep, beta_q, fine_beta_q) once the fine level's concrete has its beta back
    (:func:`lts_fine_beta_keep`): the fractions of their material's beta the quads carry, the
    beta [s] the stable steps account for, and the fraction each quad got back (None, with
    ``keep`` and ``beta_q`` unchanged, where nothing changes)."""
    more = lts_fine_beta_keep(omega_q, beta_material_q, keep, beta_q, levels, substep_cfl)
    if more is None:
        return keep, beta_q, None
    return more, beta_q + beta_material_q * (more - keep), more - keep


def pml_beta_cap(mesh: ExtrudedMesh, pml, ke: np.ndarray, mass: np.ndarray, beta_q: np.ndarray,
                 rho_q: np.ndarray, omega_q: np.ndarray) -> np.ndarray:
    """(nq,) upper bound [s] of the PML's stabilising beta per section quad.

    The structural concrete (lining, base) crosses the x-end layers, and its elements are
    the stiffest of the mesh: there the full beta would shorten the stable step (by 26 % on
    configs/paper/h13.toml's 1 m hex8 mesh). The PML's growing mode is a grid-scale mode of the
    soil (docs/soil_pml.md, "Why the discrete PML needs stabilising"; "Stiff inclusions"), so
    in elements whose highest frequency is more than twice the median of the PML's
    elements the beta is limited to what keeps their own stable step
    (``dt <= 2 / (omega sqrt(1 + 2 beta / dt))``) at PML_STIFF_STEP_FRACTION of the step
    without the PML's beta (with less beta the concrete's own grid-scale mode grows);
    elsewhere it is not limited (a homogeneous model keeps its full beta and pays for it
    in dt).
    """
    dt_ref, _ = damped_stable_time_step(mesh, ke, mass, beta_q, rho_q=rho_q)
    dt_ref *= PML_STIFF_STEP_FRACTION
    stiff = stiff_pml_quads(mesh, pml, omega_q)
    r = 0.5 * omega_q * dt_ref
    allowed = np.where(r < 1.0, (1.0 - r**2) / (r * omega_q) - beta_q, 0.0)
    return np.where(stiff, np.maximum(allowed, 0.0), np.inf)


@dataclass(frozen=True)
class TimeStep:
    """The step a model runs at.

    Attributes:
        dt: the step [s] (with LTS the coarse step).
        levels: the LTS split, or None for single rate.
        predicted_gain: the best split's predicted speed-up over single rate (None: not looked
            for, or no split exists); below :data:`~vtts_jax.soil.solver.lts.MIN_GAIN` the run
            is single rate.
    """

    dt: float
    levels: LTSLevels | None
    predicted_gain: float | None


def choose_time_step(mesh: ExtrudedMesh, omega_q: np.ndarray, beta_q: np.ndarray,
                     dt_stable: float, dt_undamped: float, dt: float | str, cfl: float,
                     time_stepping: str, dt_divides: float | None) -> TimeStep:
    """The step for ``time.dt`` (a number [s] or "auto": ``cfl`` x the stable step, or the LTS
    coarse step where ``time_stepping`` allows LTS and a split pays), fitted to ``dt_divides``
    (the largest step below it that divides that interval a whole number of times). A number
    above the stable step takes LTS substeps where few elements need them, or is refused."""
    levels, gain = None, None
    if time_stepping == "lts" and cfl <= MIN_CFL:
        raise ConfigError(
            f"config key 'time.cfl' = {cfl!r} is out of range for solver.time_stepping = "
            f"'lts': allowed ({MIN_CFL:.4f}, 1] (the stabilised substeps' margin, "
            "docs/soil_lts.md), or time_stepping = 'auto' / 'single'")
    if cfl <= MIN_CFL:
        # a step this far below the stable one is run single rate (no stabilised substeps)
        time_stepping = "single"
    if isinstance(dt, str):
        if dt != "auto":
            raise ConfigError(f"config key 'time.dt' = {dt!r}: give a number [s] or 'auto'")
        step = cfl * dt_stable
        if time_stepping != "single":
            best = choose_levels(mesh, omega_q, beta_q, cfl, cfl * dt_stable, min_gain=0.0)
            gain = None if best is None else best.predicted_gain
            if best is not None and best.predicted_gain >= MIN_GAIN:
                levels, step = best, best.dt
        if dt_divides is not None:
            p = int(np.ceil(float(dt_divides) / step - 1e-9))
            step = float(dt_divides) / p
            if levels is not None:
                # a smaller coarse step needs no more substeps than the chosen one
                levels = levels_for_dt(mesh, omega_q, beta_q, step, cfl * dt_stable, cfl, cfl)
                assert levels is not None
        return TimeStep(step, levels, gain)
    step = float(dt)
    if not step > 0:
        raise ConfigError(f"config key 'time.dt' = {step!r} is out of range: must be > 0")
    if step > dt_stable and time_stepping != "single":
        # substeps where only a few elements need them; a dt that most of the mesh cannot
        # take is refused as for single rate
        lv = levels_for_dt(mesh, omega_q, beta_q, step, dt_stable, cfl)
        if lv is not None and len(lv.fine_quads) <= 0.5 * mesh.n_section_quads:
            levels = lv
    if step > dt_stable and levels is None:
        raise ConfigError(
            f"config key 'time.dt' = {step:g} s is above the stable limit "
            f"{dt_stable:.6g} s of this mesh and materials (explicit central "
            f"differences; undamped limit {dt_undamped:.6g} s, reduced by Rayleigh "
            "beta K and the absorbing layer): allowed (0, "
            f"{dt_stable:.6g}], or use dt = 'auto'" + (
                f" (local time stepping: more than half of the elements would need "
                f"substeps, or more than {MAX_SUBSTEPS})" if time_stepping != "single"
                else " or solver.time_stepping = 'auto'")
        )
    return TimeStep(step, levels, gain)
