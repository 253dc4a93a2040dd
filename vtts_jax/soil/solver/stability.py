"""Stability check of the scheme a model actually runs: the spectral radius of its one-step map.

Without a load the explicit step (u, v, the PML memory; damping, the absorbing layer and local
time stepping included) is a linear map ``x_{n+1} = S x_n``. A run can grow without bound iff
S has an eigenvalue of modulus above 1, so the spectral radius, estimated by power iteration
(a few hundred matrix-free steps from a random state, no assembly), tells before a run whether
it can diverge. What it cannot tell: the transient growth of a non-normal S (the PML's memory
coupling makes S non-normal), which is bounded but can amplify a state by a finite factor
before it decays; and a mode whose modulus exceeds 1 by less than the estimate's noise, which
grows by less than ``exp(n_steps * tolerance)`` over a run (docs/soil_lts.md, "Stability
check").
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from vtts_jax.soil.solver.solve import Problem

#: Power-iteration steps of the check: the estimate is the mean growth per step over the second
#: half, when the dominant mode has taken over (the growing splits measured, 1.039 and 1.105 per
#: step, stood out within 80 steps; docs/soil_lts.md, "Stability check").
CHECK_STEPS = 400
#: Growth per step above which a scheme is refused: on schemes that decay the estimate was at
#: most 0.9998 in the measured cases (their 20-step blocks scatter by up to 1.5 %: transients,
#: beats of nearly equal modes), on the growing ones 1.039 and more.
CHECK_TOLERANCE = 1e-3


@dataclass(frozen=True)
class StabilityEstimate:
    """The power-iteration estimate of a step map's spectral radius.

    Attributes:
        spectral_radius: estimated largest eigenvalue modulus of the one-step map (per step).
        growth_rate: ``ln(spectral_radius) / dt`` [1/s]: the amplitude growth rate (< 0 decays).
        dt: the step [s] of the map.
        steps: steps of the power iteration.
        tolerance: the growth per step above which the scheme counts as unstable.
        wall_time: wall-clock time of the check [s] (compilation included).
        history: growth per step over each block of the iteration (the convergence).
    """

    spectral_radius: float
    growth_rate: float
    dt: float
    steps: int
    tolerance: float
    wall_time: float
    history: tuple[float, ...]

    @property
    def stable(self) -> bool:
        return self.spectral_radius <= 1.0 + self.tolerance

    def resolved(self) -> dict[str, Any]:
        """What ``config.resolved.json`` lists under ``derived.time_stepping.stability``."""
        return {
            "spectral_radius": self.spectral_radius,
            "growth_rate_per_s": self.growth_rate,
            "stable": self.stable,
            "tolerance": self.tolerance,
            "power_iteration_steps": self.steps,
            "wall_time_s": self.wall_time,
        }


def _random_like(key, state, mask):
    leaves, treedef = jax.tree_util.tree_flatten(state)
    keys = jax.random.split(key, len(leaves))
    out = [jax.random.normal(k, x.shape, x.dtype) for k, x in zip(keys, leaves, strict=True)]
    state = jax.tree_util.tree_unflatten(treedef, out)
    # fixed dofs never move: a random value there would be a constant (eigenvalue 1) mode
    return type(state)(state.u * mask, state.v * mask, state.memory, state.anelastic)


def _norm(x):
    return jnp.sqrt(sum(jnp.sum(jnp.square(a)) for a in jax.tree_util.tree_leaves(x)))


@partial(jax.jit, static_argnums=(0, 1))
def _advance(step, block, arrays, x):
    """``block`` steps from x (unit norm), renormalised: (x', the norm before)."""
    fn = step.step if isinstance(step, Problem) else step

    def body(s, n):
        return fn(arrays, None, None, s, n)[0], None

    x, _ = jax.lax.scan(body, x, jnp.arange(block))
    nrm = _norm(x)
    return jax.tree_util.tree_map(lambda a: a / nrm.astype(a.dtype), x), nrm


def spectral_radius(
    step: Callable | Problem, arrays, zero_state, mask: jax.Array, dt: float, *,
    steps: int = CHECK_STEPS, block: int = 20, seed: int = 0,
    tolerance: float = CHECK_TOLERANCE,
) -> StabilityEstimate:
    """Estimate the spectral radius of ``state -> step(arrays, None, None, state, n)[0]``.

    ``step``: a :class:`~vtts_jax.soil.solver.solve.Problem` (its step; the iteration's program
    is then shared by every equal problem) or a forced step of
    :func:`~vtts_jax.soil.solver.explicit.make_forced_step` (called without loads and
    receivers); ``zero_state``: its state at rest (the shapes); ``mask``: the constraint mask
    (3, n2, nxn). The state is renormalised every ``block`` steps; the estimate
    is the mean growth per step over the second half of the ``steps``.
    """
    t0 = time.perf_counter()
    block = max(1, min(block, steps // 2))
    n_blocks = max(2, steps // block)

    x = _random_like(jax.random.PRNGKey(seed), zero_state, mask)
    n0 = _norm(x)
    x = jax.tree_util.tree_map(lambda a: a / n0.astype(a.dtype), x)
    logs = []
    for _ in range(n_blocks):
        x, nrm = _advance(step, block, arrays, x)
        nrm = float(nrm)
        if not math.isfinite(nrm) or nrm == 0.0:
            logs.append(math.inf if not math.isfinite(nrm) else -math.inf)
            break
        logs.append(math.log(nrm) / block)
    tail = logs[len(logs) // 2:]
    mean_log = float(np.mean(tail)) if all(math.isfinite(v) for v in tail) else tail[-1]
    rho = math.exp(mean_log) if math.isfinite(mean_log) else (math.inf if mean_log > 0 else 0.0)
    rate = mean_log / dt if math.isfinite(mean_log) else mean_log
    return StabilityEstimate(
        spectral_radius=rho, growth_rate=rate, dt=float(dt), steps=len(logs) * block,
        tolerance=float(tolerance), wall_time=time.perf_counter() - t0,
        history=tuple(math.exp(v) if math.isfinite(v) else v for v in logs),
    )
