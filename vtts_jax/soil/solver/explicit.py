"""Explicit central differences for ``M u'' + C u' + K u = f(t)`` with a lumped (diagonal) M.

Velocities live at half steps (leapfrog form of the central difference method):

    v_{n+1/2} = v_{n-1/2} + dt M^-1 ( f(t_n) - K (u_n + beta v_{n-1/2})
                                      - C_d (v_{n-1/2} + v_{n+1/2}) / 2 )
    u_{n+1}   = u_n + dt v_{n+1/2}

``C = alpha M + beta K + C_d``: Rayleigh damping (alpha M is diagonal and goes into C_d with the
absorbing layer's graded damping and the Lysmer dashpots); the beta K term costs no extra
operator application because it rides on the internal force of ``u_n + beta v_{n-1/2}``. Where
beta differs between elements, ``K u + sum_e beta_e K_e v`` is evaluated element by element as
``K_e (u_e + beta_e v_e)`` (exact, still one product and one scatter per element).

The beta K term uses the lagged velocity v_{n-1/2}, so the scheme stays explicit; the diagonal
C_d is centred, which costs nothing (it is solved per dof:
``v_{n+1/2} (1 + g) = v_{n-1/2} (1 - g) + dt M^-1 (...)``, ``g = dt C_d / (2 M)``), is second
order, and does not shorten the stable step. For one mode (omega, diagonal damping c_d per
unit mass, g = c_d dt / 2, b = beta omega^2 dt) the characteristic polynomial is

    (1 + g) z^2 - (2 - b - omega^2 dt^2) z + (1 - g - b) = 0

and the Jury conditions reduce to ``omega^2 dt^2 + 2 beta omega^2 dt <= 4`` (c_d drops out;
with a lagged c_d it would be ``omega^2 dt^2 + 2 (c_d + beta omega^2) dt <= 4``, which cost the
paper's model 12 % of its step to the dashpots on the concrete at the x ends and 24 % with the
PML). For a system this is ``4 M - 2 dt sum_e beta_e K_e - dt^2 K >= 0``: the undamped condition
for ``K' = sum_e (1 + 2 beta_e / dt) K_e``, which :func:`damped_stable_time_step` solves by
bisection using the operator's rigorous element bound (``operator.element_omega_max``).

Recording at step n: ``u_n``, ``v_n = (v_{n-1/2} + v_{n+1/2}) / 2`` and
``a_n = (v_{n+1/2} - v_{n-1/2}) / dt`` (the central-difference velocity and acceleration).

Dirichlet and symmetry constraints are per-component masks (1 free, 0 fixed) folded into
``M^-1``: a fixed dof starts at zero and never moves.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from vtts_jax.soil.boundary.base import AbstractBoundary, DiagonalBoundary
from vtts_jax.soil.fem.attenuation import update_memory
from vtts_jax.soil.mesh.receivers import PointWeights
from vtts_jax.soil.mesh.types import ExtrudedMesh
from vtts_jax.soil.sources.loads import Load


class SystemArrays(eqx.Module):
    """Everything the step needs that depends on the materials (a differentiable pytree).

    Attributes:
        ke: (nq, 24, 24) element stiffness per section quad [N/m].
        beta_q: (nq,) Rayleigh stiffness coefficient of each section quad [s] when beta differs
            between quads, else None.
        beta: () Rayleigh stiffness coefficient [s] used when it is the same everywhere.
        inv_mass: (3, n2, nxn) ``mask / m`` [1/kg] (0 at fixed dofs).
        damping: (3, n2, nxn) diagonal damping C_d [N s/m] (alpha M + layer + dashpots).
        mass: (n2, nxn) lumped nodal mass [kg].
        mask: (3, n2, nxn) 1 for a free dof, 0 for a fixed one.
        boundary: the boundary's material-dependent arrays (the PML's
            :class:`~vtts_jax.soil.boundary.pml.PMLArrays`), or None for a boundary without
            explicit terms.
        attenuation: the constant-Q body's
            :class:`~vtts_jax.soil.fem.attenuation.AttenuationArrays` (hex8 or order N), or
            None.
    """

    ke: jax.Array
    beta_q: jax.Array | None
    beta: jax.Array
    inv_mass: jax.Array
    damping: jax.Array
    mass: jax.Array
    mask: jax.Array
    boundary: Any = None
    attenuation: Any = None


class State(eqx.Module):
    """Displacement u_n [m] and the velocity v_{n-1/2} [m/s], canonical layout (3, n2, nxn);
    ``memory``: the boundary's memory variables at t_n (the PML's
    :class:`~vtts_jax.soil.boundary.pml.PMLMemory`), or None for a boundary without memory;
    ``anelastic``: the constant-Q memory fields z_l at t_n (L, 3, n2, nxn) [m], or None."""

    u: jax.Array
    v: jax.Array
    memory: Any = None
    anelastic: Any = None


def zero_state(mesh: ExtrudedMesh, dtype=jnp.float32,
               boundary: AbstractBoundary | None = None) -> State:
    """The state at rest, with the zero memory of ``boundary`` (none for the default
    :class:`~vtts_jax.soil.boundary.base.DiagonalBoundary`)."""
    z = jnp.zeros(mesh.field_shape, dtype)
    return State(z, z, None if boundary is None else boundary.zero_memory(dtype))


def constraint_mask(
    mesh: ExtrudedMesh,
    *,
    symmetry_x0: bool = False,
    fixed_bottom: bool = False,
    dtype=jnp.float32,
) -> jax.Array:
    """Per-component mask (3, n2, nxn): 1 free, 0 fixed.

    * half model (``mesh.symmetric_y0``): u_y = 0 on the plane y = 0 (symmetry);
    * ``symmetry_x0`` (quarter model, e.g. Lamb): u_x = 0 on the plane x = x_min;
    * ``fixed_bottom``: all components zero on the bottom face (a rigid base).
    """
    mask = np.ones(mesh.field_shape)
    y = mesh.section_nodes[:, 0]
    z = mesh.section_nodes[:, 1]
    size = float(np.ptp(mesh.section_nodes, axis=0).max())
    tol = 1e-9 * max(size, 1.0)
    if mesh.symmetric_y0:
        mask[1, np.abs(y) < tol, :] = 0.0
    if symmetry_x0:
        mask[0, :, 0] = 0.0
    if fixed_bottom:
        mask[:, np.abs(z - z.min()) < tol, :] = 0.0
    return jnp.asarray(mask, dtype)


def damped_stable_time_step(
    mesh: ExtrudedMesh,
    ke: np.ndarray,
    mass: np.ndarray,
    beta_q: np.ndarray,
    rho_q: np.ndarray | None = None,
    iters: int = 40,
) -> tuple[float, float]:
    """(dt_damped, dt_undamped) [s]: the stable step with Rayleigh beta K (lagged velocity).

    Solves ``dt = 2 / omega_max(K'(dt), M)``, ``K' = sum_e (1 + 2 beta_e / dt) K_e`` (see the
    module docstring) by bisection, with ``omega_max`` the operator's rigorous element bound.
    The diagonal damping is centred in the step and does not enter. Not traced.
    """
    from vtts_jax.soil.fem.operator import element_omega_max

    ke = np.asarray(ke, dtype=np.float64)
    mass = np.asarray(mass, dtype=np.float64)
    beta_q = np.broadcast_to(np.asarray(beta_q, dtype=np.float64), (ke.shape[0],))

    def dt_limit(dt: float) -> float:
        k_mod = ke * (1.0 + 2.0 * beta_q / dt)[:, None, None] if dt > 0 else ke
        return float(2.0 / element_omega_max(mesh, k_mod, mass, rho_q).max())

    dt0 = dt_limit(0.0)
    if not np.any(beta_q > 0):
        return dt0, dt0
    lo, hi = 0.0, dt0
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        if mid <= dt_limit(mid):
            lo = mid
        else:
            hi = mid
    return lo, dt0


def make_step(
    internal_force: Callable[[jax.Array, jax.Array], jax.Array],
    dt: float,
    loads: Load | None,
    receivers: PointWeights | None,
    boundary: AbstractBoundary | None = None,
    lts=None,
) -> Callable[[SystemArrays, State, jax.Array], tuple[State, tuple]]:
    """:func:`make_forced_step` with ``loads`` and ``receivers`` fixed:
    ``step(sys, state, n) -> (state', (u_r, v_r, a_r))`` (they become constants of a program
    that traces it)."""
    forced = make_forced_step(internal_force, dt, boundary=boundary, lts=lts)

    def step(sys: SystemArrays, state: State, n):
        return forced(sys, loads, receivers, state, n)

    return step


def make_forced_step(
    internal_force: Callable[[jax.Array, jax.Array], jax.Array],
    dt: float,
    boundary: AbstractBoundary | None = None,
    lts=None,
) -> Callable[[SystemArrays, Load | None, PointWeights | None, State, jax.Array],
              tuple[State, tuple]]:
    """One central-difference step
    ``step(sys, loads, receivers, state, n) -> (state', (u_r, v_r, a_r))``.

    ``n`` is the step index (t_n = n dt); ``loads`` (a :class:`~vtts_jax.soil.sources.loads.Load`
    pytree, or None) and ``receivers`` (a :class:`~vtts_jax.soil.mesh.receivers.PointWeights`, or
    None) are arguments, so a program traced from it takes another load or receiver set of the
    same shapes without recompiling. The records are the receivers' (P, 3) displacement,
    velocity and acceleration at t_n (empty tuple without receivers).

    ``boundary`` (:class:`~vtts_jax.soil.boundary.base.AbstractBoundary`; default
    :class:`~vtts_jax.soil.boundary.base.DiagonalBoundary`, all in ``sys.damping``): a boundary
    with explicit terms, the :class:`~vtts_jax.soil.boundary.pml.PML` (arrays in
    ``sys.boundary``, memory in ``state.memory``), has its element and memory forces explicit at
    t_n, its diagonal damping ``m e1`` centred (``(v_{n-1/2} + v_{n+1/2}) / 2``) and its
    diagonal stiffness ``m k1`` averaged ``(u_{n+1} + 2 u_n + u_{n-1}) / 4`` (Newmark
    beta = 1/4), both solved per dof, so neither shortens the stable step (docs/soil_pml.md,
    "Time stepping"):

        v_{n+1/2} (1 + g + h) = v_{n-1/2} (1 - g + h) + dt/m (r_n - m k1 u_n),
        g = e1 dt / 2,  h = k1 dt^2 / 4.

    ``lts`` (a :class:`vtts_jax.soil.solver.lts.LTSFilter`, ``dt`` its coarse step): local time
    stepping; the acceleration ``M^-1 r_n`` of every explicit force is replaced by its filtered
    ``G(M^-1 r_n)`` (p substeps on the fine level), the diagonal terms stay as above
    (docs/soil_lts.md).
    """
    boundary = DiagonalBoundary() if boundary is None else boundary
    explicit_terms = boundary.explicit_terms

    def step(sys: SystemArrays, loads: Load | None, receivers: PointWeights | None,
             state: State, n):
        u, v = state.u, state.v
        dtype = u.dtype
        t = n.astype(dtype) * jnp.asarray(dt, dtype)
        att = sys.attenuation
        extra = {} if att is None else {"memory": state.anelastic, "y_q": att.y_q}
        if sys.beta_q is None:
            ku = internal_force(u + sys.beta.astype(dtype) * v, sys.ke, **extra)
        else:
            ku = internal_force(u, sys.ke, v, sys.beta_q, **extra)
        r = -ku
        h = jnp.asarray(dt, dtype)
        # centred diagonal damping (module docstring): g = dt C_d / (2 m) per dof
        gd = (0.5 * h) * sys.damping * sys.inv_mass
        if loads is not None:
            idx, vals = loads.nodal(t)
        if not explicit_terms and lts is None:
            # the few loaded dofs are added to v_new in place: adding them to r first would make
            # XLA write and read the whole residual once more per step
            v_new = ((1.0 - gd) * v + h * sys.inv_mass * r) / (1.0 + gd)
            if loads is not None:
                v_new = v_new.reshape(-1)
                gi = gd.reshape(-1)[idx]
                v_new = v_new.at[idx].add(
                    h * sys.inv_mass.reshape(-1)[idx] * vals.astype(dtype) / (1.0 + gi))
                v_new = v_new.reshape(v.shape)
        else:
            # the one update (the path above is it with g_b = kk = 0 and the loads in place): a
            # boundary without explicit terms returns r unchanged and (0, 0), which leave the
            # arithmetic bit for bit as without them
            if loads is not None:
                r = r.reshape(-1).at[idx].add(vals.astype(dtype)).reshape(r.shape)
            r = boundary.subtract_forces(sys.boundary, state.memory, r, u, v, sys.mass)
            acc = sys.inv_mass * r
            if lts is not None:
                acc = lts(acc, sys.ke, sys.inv_mass)
            gb, kk = boundary.diagonal(sys.boundary, h)
            g = gb + gd
            v_new = ((1.0 - g + kk) * v + h * acc) / (1.0 + g + kk)
        u_new = u + h * v_new
        anel_new = (None if att is None
                    else update_memory(att, dt, state.anelastic, u, u_new))
        mem_new = boundary.update_memory(
            sys.boundary, state.memory, u, u_new, dt,
            anelastic=None if att is None else (state.anelastic, anel_new))
        if receivers is None:
            rec = ()
        else:
            rec = (
                receivers.sample(u),
                receivers.sample(0.5 * (v + v_new)),
                receivers.sample((v_new - v) / jnp.asarray(dt, dtype)),
            )
        return State(u_new, v_new, mem_new, anel_new), rec

    return step


def make_chunk(
    step: Callable,
    chunk_steps: int,
    snapshot_every: int = 0,
    snapshot_nodes: np.ndarray | None = None,
    record_every: int = 1,
    quiet_step: Callable | None = None,
    record_mean: bool = False,
) -> Callable:
    """``chunk(sys, state, n0) -> (state', records, snapshots)``: ``chunk_steps`` steps from n0.

    records: the step's records stacked along a leading time axis (chunk_steps, ...), or with
    ``record_every = k > 1`` those of every k-th step only (chunk_steps // k, ...): the group's
    first step is ``step``, the other k - 1 are ``quiet_step`` (the same step built without
    receivers), so the skipped samples cost nothing. With ``record_mean`` every step of a group
    is sampled and the records are twice as many, ``first + rest``: the first step's sample and
    the sum over the other k - 1 (:func:`trailing_means` makes the box means of them).
    snapshots: u at ``snapshot_nodes`` (section nodes, all x) every ``snapshot_every`` steps,
    (chunk_steps // snapshot_every, 3, n_nodes, nxn), or None.
    """
    if snapshot_every and chunk_steps % snapshot_every:
        raise ValueError("chunk_steps must be a multiple of snapshot_every")
    if record_every > 1:
        if snapshot_every:
            raise ValueError("record_every > 1 and snapshots cannot be combined")
        if chunk_steps % record_every or quiet_step is None:
            raise ValueError("record_every needs a quiet_step and chunk_steps a multiple of it")

    def chunk(sys, state, n0):
        def body(s, n):
            return step(sys, s, n)

        if record_every > 1 and record_mean:
            def group(s, g0):
                s, first = step(sys, s, g0)
                s, rest = jax.lax.scan(
                    lambda c, n: step(sys, c, n), s, g0 + 1 + jnp.arange(record_every - 1)
                )
                return s, tuple(first) + tuple(jnp.sum(r, axis=0) for r in rest)

            n_groups = chunk_steps // record_every
            state, recs = jax.lax.scan(group, state, n0 + record_every * jnp.arange(n_groups))
            return state, recs, None
        if record_every > 1:
            def group(s, g0):
                s, rec = step(sys, s, g0)
                s, _ = jax.lax.scan(
                    lambda c, n: quiet_step(sys, c, n), s, g0 + 1 + jnp.arange(record_every - 1)
                )
                return s, rec

            n_groups = chunk_steps // record_every
            state, recs = jax.lax.scan(group, state, n0 + record_every * jnp.arange(n_groups))
            return state, recs, None
        if not snapshot_every:
            state, recs = jax.lax.scan(body, state, n0 + jnp.arange(chunk_steps))
            return state, recs, None
        n_groups = chunk_steps // snapshot_every
        nodes = jnp.asarray(snapshot_nodes)

        def group(s, g0):
            snap = s.u[:, nodes, :]
            s, recs = jax.lax.scan(body, s, g0 + jnp.arange(snapshot_every))
            return s, (recs, snap)

        state, (recs, snaps) = jax.lax.scan(
            group, state, n0 + snapshot_every * jnp.arange(n_groups)
        )
        recs = jax.tree_util.tree_map(lambda a: a.reshape((-1,) + a.shape[2:]), recs)
        return state, recs, snaps

    return chunk


def trailing_means(first: np.ndarray, rest: np.ndarray, k: int) -> np.ndarray:
    """Box means over the k steps (t_j - k dt, t_j] from :func:`make_chunk`'s ``record_mean``
    records (time on axis 0): record j is ``(first_j + rest_{j-1}) / k`` with ``rest_{-1} = 0``
    (a run from rest: nothing happened before t = 0). numpy in, numpy out; JAX in (also traced,
    in :func:`~vtts_jax.soil.solver.solve.solve`), JAX out.

    Why: a record of every k-th sample aliases whatever the model carries above 1 / (2 k dt)
    into the band; the k-step mean is a box filter whose zeros sit at the multiples of
    1 / (k dt), exactly the frequencies that alias to near zero, at the price of a delay of
    (k - 1) dt / 2 and sinc(f k dt) in the band (-0.09 dB at 80 Hz for k dt = 1 ms).
    """
    xp = jnp if isinstance(first, jax.Array) or isinstance(rest, jax.Array) else np
    first, rest = xp.asarray(first), xp.asarray(rest)
    shifted = xp.concatenate([xp.zeros_like(rest[:1]), rest[:-1]], axis=0)
    return (first + shifted) / k


def balanced_chunk_steps(n_steps: int, chunk_max: int, group: int = 1) -> int:
    """Steps per chunk for a run of ``n_steps``: as many chunks as ``chunk_max`` needs, of equal
    length (a multiple of ``group``, the record or snapshot group; ``chunk_max`` is one), so the
    padded steps of the last chunk are fewer than ``group`` per chunk instead of up to
    ``chunk_max - 1`` (e.g. 256 steps with chunk_max 200: two chunks of 128, not 200 + 200).
    """
    if n_steps < 1:
        return chunk_max
    n_chunks = -(-n_steps // chunk_max)
    steps = -(-n_steps // n_chunks)
    return min(chunk_max, -(-steps // group) * group)


def discrete_energy(
    mass: jax.Array, u: jax.Array, v_minus: jax.Array, v_plus: jax.Array, ku: jax.Array
) -> jax.Array:
    """The leapfrog's conserved energy ``1/2 v_{n-1/2}^T M v_{n+1/2} + 1/2 u_n^T K u_n`` [J].

    For the undamped, unloaded scheme this quantity is exactly constant (the kinetic part is the
    product of the two staggered velocities, not the square of their average); ``mass`` is
    (n2, nxn), the fields canonical, ``ku`` = K u_n.
    """
    return 0.5 * jnp.sum(mass[None] * v_minus * v_plus) + 0.5 * jnp.sum(u * ku)
