"""The order-N extruded spectral element through the unchanged solver core.

``solve.Problem.build(internal_force, dt, field_shape, dtype)`` wraps any ``internal_force(u,
ke)`` whose ``ke`` is a pytree: here ``ke = (lam_q, mu_q)`` [Pa] per section element and
``internal_force(u, ke, v=None, beta_q=None)`` the sum-factorised operator of
``sem_extruded.make_internal_force`` (:func:`sem_internal_force`). With a uniform Rayleigh beta
the core calls it on ``u + beta v`` (``beta_q = None``), else with the per-element ``beta_q``,
so the step, the records, checkpointed reverse mode and the energy are the hex8 ones,
unchanged. This module gives the rest:

* :func:`sem_problem_parts`: the ``SystemArrays`` (lumped GLL mass, constraint mask, Rayleigh
  ``alpha M`` as the centred diagonal damping, uniform or per-element beta) and the adapter;
* :func:`sem_constraint_mask`: roller (normal component) and fixed faces of a box-shaped
  model, by node coordinate;
* :func:`sem_element_omega_max` / :func:`sem_element_stable_step`: the element (Irons) bound
  of the highest frequency and the stable step from it, per-element beta in closed form (what
  the set-up uses); :func:`sem_omega_max` / :func:`sem_stable_step`: the global power-iteration
  estimate (float64, for studies);
* :func:`node_points` (from :mod:`~vtts_jax.soil.fem.sem_locate`): receiver weights of the
  element basis; :class:`SemNodalSeries`: the ``NodalSeries`` load with the same consistent
  weights ``f_a = l_a(p) F``.

The absorbing boundary is :mod:`vtts_jax.soil.boundary.sem_absorbing`, the set-up
:mod:`vtts_jax.soil.solver.sem_setup`, the PML :mod:`vtts_jax.soil.boundary.sem_pml`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from vtts_jax.soil.fem import gll
from vtts_jax.soil.fem.materials import MaterialTable, rayleigh_coefficients
from vtts_jax.soil.fem.sem_extruded import (
    ExtrudedSem,
    ExtrudedSemGeometry,
    geometry,
    lumped_mass,
    make_internal_force,
)
from vtts_jax.soil.fem.sem_locate import node_points
from vtts_jax.soil.solver.explicit import SystemArrays
from vtts_jax.soil.solver.lts import quad_stable_steps
from vtts_jax.soil.sources.loads import NodalSeries

#: face names of a box-shaped model: (axis, side), axis 0/1/2 = x/y/z, side 0 = min, 1 = max
FACES = {"x0": (0, 0), "x1": (0, 1), "y0": (1, 0), "y1": (1, 1), "z0": (2, 0), "z1": (2, 1)}


def _node_coords(sem: ExtrudedSem) -> list[np.ndarray]:
    """[x (nxn,), y (n2N,), z (n2N,)] of the nodes [m]."""
    return [sem.x_nodes, sem.section_nodes[:, 0], sem.section_nodes[:, 1]]


def sem_constraint_mask(sem: ExtrudedSem, *, rollers: Sequence[str] = (),
                        fixed: Sequence[str] = (), dtype=jnp.float32) -> jax.Array:
    """Per-component mask (3, n2N, nxn): 1 free, 0 fixed.

    ``rollers``: faces (names of :data:`FACES`, e.g. "z0" the bottom z = z_min) on which the
    normal component is fixed and the tangential ones slide (a symmetry plane, or the sliding
    walls of a closed box). ``fixed``: faces on which all three components are zero. A face is
    the set of nodes whose coordinate equals the model's min / max to 1e-9 of its size (the GLL
    nodes of a straight edge on a face lie on it exactly).
    """
    mask = np.ones(sem.field_shape)
    coords = _node_coords(sem)
    size = max(float(np.ptp(c)) for c in coords)
    tol = 1e-9 * max(size, 1.0)
    for names, roller in ((rollers, True), (fixed, False)):
        for name in names:
            if name not in FACES:
                raise ValueError(f"unknown face {name!r}; faces are {sorted(FACES)}")
            axis, side = FACES[name]
            c = coords[axis]
            on = np.abs(c - (c.max() if side else c.min())) <= tol
            for comp in ((axis,) if roller else (0, 1, 2)):
                if axis == 0:
                    mask[comp, :, on] = 0.0
                else:
                    mask[comp, on, :] = 0.0
    return jnp.asarray(mask, dtype)


def _concrete(x) -> np.ndarray | None:
    """numpy value of ``x``, or None when it is traced (then a set-up check is skipped)."""
    try:
        return np.asarray(x)
    except (jax.errors.TracerArrayConversionError, jax.errors.ConcretizationTypeError):
        return None


def sem_internal_force(sem: ExtrudedSem, dtype=jnp.float32, *,
                       geom: ExtrudedSemGeometry | None = None,
                       contraction: str = "unrolled") -> Callable:
    """The core's ``internal_force(u, ke, v=None, beta_q=None)`` of the order-N operator:
    ``ke = (lam_q, mu_q)``; the core calls ``internal_force(u + beta v, ke)`` with one beta,
    else ``internal_force(u, ke, v, beta_q)`` (``explicit.make_forced_step``)."""
    f = make_internal_force(sem, dtype, geom=geom, contraction=contraction)

    def internal_force(u, ke, v=None, beta_q=None, memory=None, y_q=None):
        return f(u, *ke, v, beta_q, memory, y_q)

    return internal_force


def sem_problem_parts(
    sem: ExtrudedSem,
    materials: MaterialTable,
    dtype=jnp.float32,
    *,
    rayleigh_hz: tuple[float, float] | None = None,
    rollers: Sequence[str] = (),
    fixed: Sequence[str] = (),
    geom: ExtrudedSemGeometry | None = None,
    contraction: str = "unrolled",
    keep=None,
    per_element: bool | None = None,
) -> tuple[Callable, SystemArrays]:
    """(``internal_force(u, ke)``, ``SystemArrays``) of the order-N model for the core:
    :func:`sem_internal_force` and :func:`sem_arrays` (the arguments are those of both)."""
    geom = geometry(sem) if geom is None else geom
    return (sem_internal_force(sem, dtype, geom=geom, contraction=contraction),
            sem_arrays(sem, materials, dtype, rayleigh_hz=rayleigh_hz, rollers=rollers,
                       fixed=fixed, geom=geom, keep=keep, per_element=per_element))


def sem_arrays(
    sem: ExtrudedSem,
    materials: MaterialTable,
    dtype=jnp.float32,
    *,
    rayleigh_hz: tuple[float, float] | None = None,
    rollers: Sequence[str] = (),
    fixed: Sequence[str] = (),
    geom: ExtrudedSemGeometry | None = None,
    keep=None,
    per_element: bool | None = None,
    constant_q=None,
) -> SystemArrays:
    """The ``SystemArrays`` of the order-N model for the core.

    ``ke = (lam_q, mu_q)`` [Pa], (nq,) each, gathered from ``materials.lame()`` with
    ``sem.section_material``; ``mass`` (n2N, nxn) [kg] the GLL lumped mass;
    ``mask`` from :func:`sem_constraint_mask` (``rollers``, ``fixed``); ``inv_mass = mask / m``
    [1/kg]; ``damping`` = alpha M [N s/m] (Rayleigh alpha per section element, centred in the
    step as the hex8 path's); ``beta`` [s] the Rayleigh beta when it is the same for every
    section element (``beta_q = None``), else ``beta_q`` (nq,) [s] per section element (the
    kernel's ``K_e (u_e + beta_e v_e)``) and ``beta = 0``; ``boundary = None``.
    ``rayleigh_hz = None``: undamped (alpha = beta = 0). With traced materials the betas are
    taken as per element (the uniform test needs values). ``keep`` (nq,): the fraction of its
    material's beta each section element carries (the set-up's stiffness-damping policy;
    default 1); ``per_element``: True / False forces the per-element / uniform form (None:
    uniform where the kept betas are equal).

    ``constant_q`` (a :class:`~vtts_jax.soil.fem.attenuation.ConstantQ`): each material's
    damping ratio as constant Q instead of Rayleigh damping (``rayleigh_hz`` is then unused):
    ``ke`` the unrelaxed moduli, ``attenuation`` the per-element anelastic coefficients, no
    alpha M and no beta K.

    Differentiable in ``materials``.
    """
    geom = geometry(sem) if geom is None else geom
    q = jnp.asarray(sem.section_material, jnp.int32)
    lam, mu = materials.lame()
    attenuation = None
    if constant_q is not None:
        from vtts_jax.soil.fem import attenuation as at

        lam, mu, attenuation = at.unrelaxed_lame(materials, constant_q, q, dtype)
        rayleigh_hz = None
    lam_q = jnp.asarray(lam)[q].astype(dtype)
    mu_q = jnp.asarray(mu)[q].astype(dtype)
    rho_q = jnp.asarray(materials.density)[q].astype(dtype)
    mass = lumped_mass(sem, rho_q, geom).astype(dtype)
    mask = sem_constraint_mask(sem, rollers=rollers, fixed=fixed, dtype=dtype)
    inv_mass = mask / mass[None]
    beta_el = None
    if rayleigh_hz is None:
        damping = jnp.zeros(sem.field_shape, dtype)
        beta = jnp.zeros((), dtype)
    else:
        alpha, beta_m = rayleigh_coefficients(materials.damping_ratio, *rayleigh_hz)
        alpha_q = jnp.asarray(alpha)[q].astype(dtype)
        beta_q = jnp.asarray(beta_m)[q].astype(dtype)
        if keep is not None:
            beta_q = beta_q * jnp.asarray(keep, dtype)
        values = _concrete(beta_q)
        uniform = values is not None and np.ptp(values) <= 1e-12 * max(
            float(np.abs(values).max()), 1e-300)
        if per_element is not None:
            uniform = not per_element
        # one beta: the core's single product K (u + beta v); else K_e (u_e + beta_e v_e)
        beta = beta_q[0] if uniform else jnp.zeros((), dtype)
        beta_el = None if uniform else beta_q
        # alpha M is diagonal: the mass of rho alpha (alpha per element, as hex8's assemble)
        damping = jnp.broadcast_to(lumped_mass(sem, rho_q * alpha_q, geom).astype(dtype)[None],
                                   sem.field_shape)
    return SystemArrays(ke=(lam_q, mu_q), beta_q=beta_el, beta=beta, inv_mass=inv_mass,
                        damping=damping, mass=mass, mask=mask, boundary=None,
                        attenuation=attenuation)


def sem_omega_max(sem: ExtrudedSem, system: SystemArrays, *, n_iter: int = 400,
                  seed: int = 0, geom: ExtrudedSemGeometry | None = None) -> float:
    """Estimate [rad/s] of the highest circular frequency of the masked ``M^-1 K``.

    Power iteration on the symmetric ``S = P M^-1/2 K M^-1/2 P`` (P the mask) in float64 (a
    float64 operator is built here, whatever the system's dtype), from a random start; returns
    ``sqrt`` of the final Rayleigh quotient, a lower bound that converges to omega_max (as
    ``operator.power_iteration_omega_max``). Not traced.
    """
    geom = geometry(sem) if geom is None else geom
    with jax.enable_x64(True):
        # einsum: set-up code, and it compiles 2x faster than the unrolled form
        f = make_internal_force(sem, jnp.float64, geom=geom, contraction="einsum")
        lam_q, mu_q = (jnp.asarray(np.asarray(x, np.float64)) for x in system.ke)
        m = np.broadcast_to(np.asarray(system.mass, np.float64)[None], sem.field_shape)
        s = jnp.asarray(1.0 / np.sqrt(m))
        mask = jnp.asarray(np.asarray(system.mask, np.float64))

        @jax.jit
        def run(v0, lam_q, mu_q, s, mask):
            def apply(v):
                return mask * s * f(mask * s * v, lam_q, mu_q)

            def body(_, v):
                w = apply(v)
                return w / jnp.linalg.norm(w)

            v = jax.lax.fori_loop(0, n_iter, body, v0 / jnp.linalg.norm(v0))
            return jnp.vdot(v, apply(v)) / jnp.vdot(v, v)

        v0 = mask * jax.random.normal(jax.random.PRNGKey(seed), sem.field_shape, jnp.float64)
        return float(np.sqrt(float(run(v0, lam_q, mu_q, s, mask))))


def sem_stable_step(sem: ExtrudedSem, system: SystemArrays, *, n_iter: int = 400,
                    seed: int = 0, geom: ExtrudedSemGeometry | None = None
                    ) -> tuple[float, float]:
    """(dt_damped, dt_undamped) [s]: the largest stable central-difference step.

    ``dt_undamped = 2 / omega_max`` (:func:`sem_omega_max`). With a uniform Rayleigh beta on the
    lagged velocity the condition is ``omega^2 dt^2 + 2 beta omega^2 dt <= 4``
    (``explicit.py``'s module docstring; the centred diagonal damping drops out), whose root
    for one beta everywhere is closed form: ``dt = (2 / omega) (sqrt(1 + xi^2) - xi)``,
    ``xi = beta omega / 2`` (the bisection of ``damped_stable_time_step`` is for per-element
    beta). The power iteration approaches omega_max from below, so use a safety factor
    (e.g. 0.9) on the result.
    """
    omega = sem_omega_max(sem, system, n_iter=n_iter, seed=seed, geom=geom)
    beta = float(np.asarray(system.beta))
    return float(quad_stable_steps(omega, beta)), 2.0 / omega


def sem_element_omega_max(sem: ExtrudedSem, lam_q, mu_q, rho_q, *, n_iter: int = 200,
                          seed: int = 0, geom: ExtrudedSemGeometry | None = None
                          ) -> np.ndarray:
    """(nq,) [rad/s]: the highest circular frequency of each section element on its own,
    ``sqrt(lambda_max(M_e^-1 K_e))`` with ``M_e`` its own GLL mass (``rho w det J``).

    The elements' largest one bounds the assembled model's from above (Irons & Treharne 1971:
    ``lambda_max(K, M) <= max_e lambda_max(K_e, M_e)`` for ``K = sum K_e``, ``M = sum M_e``,
    M_e > 0; constraints only lower it). Every slab of a section element is the same element,
    so one slab per section element is iterated: all nq at once, by power iteration on
    ``M_e^-1/2 K_e M_e^-1/2`` (float64, ``n_iter`` products of the kernel's
    ``element_forces``), the Rayleigh quotient of the last iterate (it approaches each
    element's lambda_max from below; its error shrinks like (lambda_2 / lambda_1)^(2 n_iter)).
    Not traced.
    """
    geom = geometry(sem) if geom is None else geom
    n, nq = sem.order, sem.n_section_elements
    p = n + 1
    _, w = gll.nodes_weights(n)
    rho = np.broadcast_to(np.asarray(rho_q, np.float64), (nq,))
    # (q, a, b, 1, c): the element's own diagonal mass at each of its nodes [kg]
    m_e = (rho[:, None, None, None] * geom.wdet)[:, :, :, None, :]
    with jax.enable_x64(True):
        # einsum: set-up code, and it compiles 2x faster than the unrolled form
        f = make_internal_force(sem, jnp.float64, geom=geom, contraction="einsum")
        lam = jnp.asarray(np.broadcast_to(np.asarray(lam_q, np.float64), (nq,)))
        mu = jnp.asarray(np.broadcast_to(np.asarray(mu_q, np.float64), (nq,)))
        s = jnp.asarray(1.0 / np.sqrt(m_e))[None]
        shape = (3, nq, p, p, 1, p)

        def norms(v):
            return jnp.sqrt(jnp.sum(v * v, axis=(0, 2, 3, 4, 5), keepdims=True))

        @jax.jit
        def run(v0, lam, mu, s):
            def apply(v):
                return s * f.element_forces(s * v, lam, mu)

            def body(_, v):
                w_ = apply(v)
                return w_ / norms(w_)

            v = jax.lax.fori_loop(0, n_iter, body, v0 / norms(v0))
            return jnp.sum(v * apply(v), axis=(0, 2, 3, 4, 5))

        # a numpy start: jax.random in float64 compiles for seconds
        v0 = jnp.asarray(np.random.default_rng(seed).standard_normal(shape))
        lam_max = np.asarray(run(v0, lam, mu, s))
    return np.sqrt(np.maximum(lam_max, 0.0))


def sem_element_stable_step(sem: ExtrudedSem, lam_q, mu_q, rho_q, beta_q=0.0, *,
                            n_iter: int = 200, geom: ExtrudedSemGeometry | None = None
                            ) -> tuple[float, float]:
    """(dt_damped, dt_undamped) [s] from the element bound (:func:`sem_element_omega_max`).

    The damped condition ``4 M - 2 dt sum_e beta_e K_e - dt^2 K >= 0`` (``explicit.py``) holds
    when every element's part ``4 M_e - (2 dt beta_e + dt^2) K_e`` is positive semi-definite,
    i.e. ``dt <= dt_e = (2 / omega_e) (sqrt(1 + xi_e^2) - xi_e)``, ``xi_e = beta_e omega_e /
    2``: the minimum over elements is stable for per-element beta without a bisection.
    ``beta_q`` (nq,) or scalar [s].
    """
    omega = sem_element_omega_max(sem, lam_q, mu_q, rho_q, n_iter=n_iter, geom=geom)
    # quad_stable_steps' -beta + sqrt(beta^2 + 4 / omega^2) is this dt_e, rewritten
    return float(quad_stable_steps(omega, beta_q).min()), float((2.0 / omega).min())


class SemNodalSeries(NodalSeries):
    """:class:`~vtts_jax.soil.sources.loads.NodalSeries` on the order-N mesh: point forces with
    sampled histories, spread with the consistent weights ``f_a = l_a(p) F`` of
    :func:`node_points` over each point's (N+1)^3 element nodes (time interpolation, ``nodal``
    and the rest inherited)."""

    def __init__(self, sem: ExtrudedSem, points, forces, dt_series, component="z",
                 t_start=0.0, key="loads.series"):
        super().__init__(sem, points, forces, dt_series, component, t_start, key,
                         locate=node_points)


__all__ = [
    "FACES",
    "SemNodalSeries",
    "node_points",
    "sem_constraint_mask",
    "sem_element_omega_max",
    "sem_arrays",
    "sem_element_stable_step",
    "sem_internal_force",
    "sem_omega_max",
    "sem_problem_parts",
    "sem_stable_step",
]
