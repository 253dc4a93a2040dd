"""The soil model's differentiable entry point: ``solve(problem, system, forcing, saveat, n)``.

The split follows the diffrax / equinox pattern:

* a :class:`Problem` is what is fixed once the mesh, the boundary, the time step and the
  time-stepping scheme are: the step function (matrix-free operator, PML terms, local time
  stepping) and the rest state. :class:`~vtts_jax.soil.solver.simulate.SoilSolver` builds it in its
  set-up (numpy: element matrices, stable step, PML caps, LTS levels) as ``solver.problem``;
* the *system* (:class:`~vtts_jax.soil.solver.explicit.SystemArrays`) is what the materials give:
  ``solver.system(materials)``, differentiable;
* the *forcing* (a :class:`~vtts_jax.soil.sources.loads.Load` pytree, e.g. a
  :class:`~vtts_jax.soil.sources.loads.LoadSet`) and the output points ``saveat`` (a
  :class:`~vtts_jax.soil.mesh.receivers.PointWeights`, from
  :func:`~vtts_jax.soil.mesh.receivers.locate_points`) are arguments.

:func:`solve` is compiled once per problem, step count and chunking: another load or receiver set
with the same shapes (and the same static fields: load kind, component) runs the same program.
It is differentiable in ``system``, ``forcing`` and the initial state, with ``jax.checkpoint`` on
chunks for reverse mode in bounded memory (``run_checkpointed``). The streaming, chunked,
interruptible forward run of the CLI is :meth:`SoilSolver.run`, a driver over the same step.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import partial

import equinox as eqx
import jax
import numpy as np

from vtts_jax.soil.mesh.receivers import PointWeights
from vtts_jax.soil.solver.explicit import State, SystemArrays, run_checkpointed
from vtts_jax.soil.sources.loads import Load


@dataclass(frozen=True, eq=False)
class Problem:
    """The static part of a soil model (hashed by identity: one compile per problem).

    Attributes:
        step: ``step(sys, forcing, saveat, state, n) -> (state', records)``
            (:func:`~vtts_jax.soil.solver.explicit.make_forced_step`).
        dt: the time step [s] (the coarse one with local time stepping).
        zero_state: () -> the state at rest (with the PML's zero memory).
    """

    step: Callable
    dt: float
    zero_state: Callable[[], State]


class Solution(eqx.Module):
    """Receiver histories of one :func:`solve`.

    Attributes:
        t: (n_t,) times t_n = n dt [s] (numpy, float64).
        coords: (P, 3) the receivers' points [m] (``saveat.coords``).
        displacement, velocity, acceleration: (n_t, P, 3) [m], [m/s], [m/s^2]
            (velocity at t_n: the mean of the two staggered ones; acceleration their difference
            over dt).
        dt: the time step [s].
    """

    t: np.ndarray
    coords: np.ndarray
    displacement: jax.Array
    velocity: jax.Array
    acceleration: jax.Array
    dt: float = eqx.field(static=True)


def solve(
    problem: Problem,
    system: SystemArrays,
    forcing: Load | None,
    saveat: PointWeights,
    n_steps: int,
    *,
    state: State | None = None,
    chunk_steps: int | None = None,
    checkpoint: bool = True,
) -> Solution:
    """``n_steps`` steps from ``state`` (default: rest) under ``forcing``, recorded at ``saveat``.

    ``chunk_steps`` (default ~sqrt(n_steps), the memory optimum of checkpointing): steps per
    checkpointed chunk; the last chunk is padded and its extra records dropped.
    """
    if saveat is None:
        raise ValueError("solve() needs output points (saveat: a PointWeights)")
    n_steps = int(n_steps)
    chunk = int(chunk_steps or max(1, int(round(np.sqrt(n_steps)))))
    state = problem.zero_state() if state is None else state
    u, v, a = _solve(problem, n_steps, chunk, bool(checkpoint), system, forcing, saveat, state)
    t = np.arange(n_steps) * float(problem.dt)  # float64 whatever the compute dtype
    return Solution(t, saveat.coords, u, v, a, float(problem.dt))


@partial(jax.jit, static_argnums=(0, 1, 2, 3))
def _solve(problem, n_steps, chunk, checkpoint, system, forcing, saveat, state):
    def step(sys, st, n):
        return problem.step(sys, forcing, saveat, st, n)

    return run_checkpointed(step, system, state, n_steps, chunk, checkpoint)[1]
