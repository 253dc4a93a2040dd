"""The soil model's differentiable entry point: ``solve(problem, system, forcing, saveat, n)``.

The split follows the diffrax / equinox pattern:

* a :class:`Problem` is what is fixed once the mesh, the boundary, the time step and the
  time-stepping scheme are: the step function (matrix-free operator, PML terms, local time
  stepping) and the shape of the rest state. :class:`~vtts_jax.soil.solver.simulate.SoilSolver`
  builds it in its set-up (numpy: element matrices, stable step, PML caps, LTS levels) as
  ``solver.problem``. It is hashed by value (:func:`vtts_jax.fingerprint.value_digest` of its
  step), so two set-ups that give the same step share one compiled program;
* the *system* (:class:`~vtts_jax.soil.solver.explicit.SystemArrays`) is what the materials give:
  ``solver.system(materials)``, differentiable;
* the *forcing* (a :class:`~vtts_jax.soil.sources.loads.Load` pytree, e.g. a
  :class:`~vtts_jax.soil.sources.loads.LoadSet`) and what is recorded, :class:`SaveAt` (the
  points, a :class:`~vtts_jax.soil.mesh.receivers.PointWeights` from
  :func:`~vtts_jax.soil.mesh.receivers.locate_points`; every how many steps; box means; surface
  snapshots), are arguments.

One chunk of steps (:func:`chunk_function`) serves both runs: :func:`solve` scans it under
``jax.checkpoint`` (reverse mode in bounded memory), and the streaming, interruptible forward run
of the CLI (:meth:`SoilSolver.run <vtts_jax.soil.solver.simulate.SoilSolver.run>`) calls it
compiled (:func:`compiled_chunk`), chunk after chunk. Both are compiled once per problem, record
layout and chunk length: another load or receiver set with the same shapes (and the same static
fields: load kind, component) runs the same program.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable
from functools import partial
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from vtts_jax.fingerprint import value_digest
from vtts_jax.soil.boundary.base import AbstractBoundary, DiagonalBoundary
from vtts_jax.soil.mesh.receivers import PointWeights
from vtts_jax.soil.solver.explicit import (
    State,
    SystemArrays,
    make_chunk,
    make_forced_step,
    trailing_means,
)
from vtts_jax.soil.solver.result import SimulationResult
from vtts_jax.soil.solver.saveat import SaveAt, as_saveat
from vtts_jax.soil.sources.loads import Load


class Problem(eqx.Module):
    """The static part of a soil model, hashed by value: one compile per distinct problem.

    Attributes:
        step: ``step(sys, forcing, points, state, n) -> (state', records)``
            (:func:`~vtts_jax.soil.solver.explicit.make_forced_step` of the fields below).
        internal_force: the matrix-free ``K u`` (:func:`~vtts_jax.soil.fem.operator.
            make_internal_force`).
        dt: the time step [s] (the coarse one with local time stepping).
        field_shape: (3, n2, nxn), the displacement field's shape.
        dtype: the compute dtype's name ("float32" or "float64").
        boundary: the boundary terms of the step (their memory is part of the state).
        lts: the local time stepping filter (:class:`~vtts_jax.soil.solver.lts.LTSFilter`), or
            None for single rate.
        key: the digest of all of the above (what ``==`` and ``hash`` compare).
    """

    step: Callable = eqx.field(static=True)
    internal_force: Callable = eqx.field(static=True)
    dt: float = eqx.field(static=True)
    field_shape: tuple[int, int, int] = eqx.field(static=True)
    dtype: str = eqx.field(static=True)
    boundary: AbstractBoundary = eqx.field(static=True)
    lts: Any = eqx.field(static=True)
    key: str = eqx.field(static=True)
    anelastic: int = eqx.field(static=True, default=0)

    @classmethod
    def build(cls, internal_force: Callable, dt: float, field_shape, dtype,
              boundary: AbstractBoundary | None = None, lts=None,
              anelastic: int = 0) -> Problem:
        """The problem of these parts; its key is their digest. ``anelastic``: the number of
        constant-Q memory fields of the state (0: none)."""
        boundary = DiagonalBoundary() if boundary is None else boundary
        shape = tuple(int(n) for n in field_shape)
        name = jnp.dtype(dtype).name
        step = make_forced_step(internal_force, float(dt), boundary=boundary, lts=lts)
        key = value_digest((internal_force, float(dt), shape, name, boundary, lts,
                            int(anelastic)))
        return cls(step, internal_force, float(dt), shape, name, boundary, lts, key,
                   int(anelastic))

    def zero_state(self) -> State:
        """The state at rest (with the boundary's zero memory and zero constant-Q memory)."""
        z = jnp.zeros(self.field_shape, self.dtype)
        anel = (jnp.zeros((self.anelastic,) + self.field_shape, self.dtype) if self.anelastic
                else None)
        return State(z, z, self.boundary.zero_memory(jnp.dtype(self.dtype)), anel)

    def energy(self, system: SystemArrays, state: State) -> jax.Array:
        """Kinetic + strain energy [J] of ``state``: ``1/2 v^T M v + 1/2 u^T K u`` with the
        scheme's own K (with local time stepping ``K_p = -M G(-M^-1 K)``, docs/soil_lts.md,
        "Energy"); jitted once per problem."""
        return _energy(self, system, state)

    def __hash__(self) -> int:
        return hash(self.key)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Problem) and other.key == self.key


@partial(jax.jit, static_argnums=0)
def _energy(problem: Problem, sys: SystemArrays, st: State) -> jax.Array:
    ku = problem.internal_force(st.u, sys.ke)
    if problem.lts is not None:
        ku = -sys.mass[None] * problem.lts(-sys.inv_mass * ku, sys.ke, sys.inv_mass)
    return 0.5 * jnp.sum(sys.mass[None] * st.v**2) + 0.5 * jnp.sum(st.u * ku)


def chunk_function(problem: Problem, saveat: SaveAt, chunk_steps: int) -> Callable:
    """``chunk(sys, forcing, saveat, state, n0) -> (state', records, snapshots)``: the
    ``chunk_steps`` steps from n0 (:func:`~vtts_jax.soil.solver.explicit.make_chunk`) with the
    record layout of ``saveat`` (its static fields; its arrays are the chunk's arguments)."""
    every, mean = int(saveat.every), bool(saveat.mean) and int(saveat.every) > 1
    snap_every = int(saveat.snapshot_every)
    step_fn = problem.step

    def chunk(sys, forcing, save, state, n0):
        def step(s, st, n):
            return step_fn(s, forcing, save.points, st, n)

        def quiet(s, st, n):
            return step_fn(s, forcing, None, st, n)

        return make_chunk(step, chunk_steps, snap_every, save.snapshot_nodes, every,
                          quiet if every > 1 else None, mean)(sys, state, n0)

    return chunk


#: compiled chunks by (problem, record layout, chunk length, argument signature): shared by
#: every solver whose set-up gives the same problem (tests and studies build many)
_CHUNKS: OrderedDict[tuple, Any] = OrderedDict()
_CHUNKS_SIZE = 32


def _signature(args) -> tuple:
    leaves, tree = jax.tree_util.tree_flatten(args)
    return tree, tuple((jnp.shape(x), jnp.result_type(x).name, getattr(x, "weak_type", False))
                       for x in leaves), bool(jax.config.jax_enable_x64)


def compiled_chunk(problem: Problem, saveat: SaveAt, chunk_steps: int, system: SystemArrays,
                   forcing: Load | None, state: State) -> tuple[Callable, bool]:
    """(the compiled :func:`chunk_function` for these arguments' shapes, whether it was
    compiled now): ``f(system, forcing, saveat, state, n0)`` with ``n0`` an int32 scalar."""
    n0 = jnp.asarray(0, jnp.int32)
    # saveat's static fields (every, mean, snapshot_every) are in its tree structure
    key = (problem, int(chunk_steps), _signature((system, forcing, saveat, state, n0)))
    hit = _CHUNKS.get(key)
    if hit is not None:
        _CHUNKS.move_to_end(key)
        return hit, False
    fn = jax.jit(chunk_function(problem, saveat, int(chunk_steps)))
    compiled = fn.lower(system, forcing, saveat, state, n0).compile()
    _CHUNKS[key] = compiled
    if len(_CHUNKS) > _CHUNKS_SIZE:
        _CHUNKS.popitem(last=False)
    return compiled, True


#: The result of :func:`solve` (one result type for every soil run; the name stays for users)
Solution = SimulationResult


def solve(
    problem: Problem,
    system: SystemArrays,
    forcing: Load | None,
    saveat: SaveAt | PointWeights,
    n_steps: int,
    *,
    state: State | None = None,
    chunk_steps: int | None = None,
    checkpoint: bool = True,
) -> SimulationResult:
    """``n_steps`` steps from ``state`` (default: rest) under ``forcing``, recorded as ``saveat``
    says (a :class:`SaveAt`, or a PointWeights: those points at every step): a
    :class:`~vtts_jax.soil.solver.result.SimulationResult` of JAX arrays, receivers first
    ((P, n_t, 3)), differentiable.

    ``chunk_steps`` (default ~sqrt(n_steps), the memory optimum of checkpointing; rounded up to
    whole record groups): steps per checkpointed chunk; the last chunk is padded and its extra
    records dropped.
    """
    saveat = as_saveat(saveat)
    if saveat.points is None:
        raise ValueError("solve() needs output points (saveat: a PointWeights, or a SaveAt "
                         "with points)")
    n_steps = int(n_steps)
    group = saveat.group
    chunk = int(chunk_steps or max(1, int(round(np.sqrt(n_steps)))))
    chunk = -(-chunk // group) * group
    state = problem.zero_state() if state is None else state
    u, v, a, snaps = _solve(problem, n_steps, chunk, bool(checkpoint), system, forcing, saveat,
                            state)
    dt = float(problem.dt)
    # float64 whatever the compute dtype
    t = np.arange(u.shape[0]) * (int(saveat.every) * dt)
    if snaps is not None:
        snaps = {"t": np.arange(snaps.shape[0]) * (int(saveat.snapshot_every) * dt), "u": snaps}
    u, v, a = (jnp.swapaxes(x, 0, 1) for x in (u, v, a))
    return SimulationResult(t, saveat.points.coords, u, v, a, dt, snapshots=snaps,
                            n_steps=n_steps, steps_done=n_steps)


@partial(jax.jit, static_argnums=(0, 1, 2, 3))
def _solve(problem, n_steps, chunk, checkpoint, system, forcing, saveat, state):
    chunk_fn = chunk_function(problem, saveat, chunk)

    def body(s, n0):
        s, recs, snaps = chunk_fn(system, forcing, saveat, s, n0)
        return s, (recs, snaps)

    if checkpoint:
        body = jax.checkpoint(body)
    n_chunks = -(-n_steps // chunk)
    _, (recs, snaps) = jax.lax.scan(body, state, chunk * jnp.arange(n_chunks))
    every = int(saveat.every)
    n_rec = -(-n_steps // every)
    recs = [r.reshape((-1,) + r.shape[2:])[:n_rec] for r in recs]
    if bool(saveat.mean) and every > 1:
        recs = [trailing_means(x, recs[k + 3], every) for k, x in enumerate(recs[:3])]
    if snaps is not None:
        snaps = snaps.reshape((-1,) + snaps.shape[2:])[:-(-n_steps // saveat.snapshot_every)]
    return recs[0], recs[1], recs[2], snaps
