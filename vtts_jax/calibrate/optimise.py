"""The optimiser loop: optax Adam or L-BFGS (zoom line search), restartable, per-iteration output.

:func:`minimise` runs ``loss(z)`` (a jax function of the unbounded parameters) with

* ``method = "adam"``: ``optax.adam(learning_rate)``, one value + gradient per iteration;
* ``method = "lbfgs"``: ``optax.lbfgs`` with ``optax.scale_by_zoom_linesearch``; the line
  search evaluates ``loss`` (and its gradient) as often as it needs inside one jitted update.

After every iteration: ``callback(record)`` (progress line, history file) and, when
``state_path`` is given, a state file written atomically (``z``, the iteration, the loss and
the optax state's leaves). With ``resume=True`` a matching state file (same method, same
number of parameters) is continued. Stops when the relative loss decrease of an iteration is
below ``tol`` (after ``min_iterations``), when ``|grad_z| < gtol``, or after ``iterations``.
A KeyboardInterrupt leaves the last state file and history as they were after the last
finished iteration, and is re-raised.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax

from vtts_jax.calibrate.config import METHODS, CalibrationTable
from vtts_jax.io import write_npz

_CAL = CalibrationTable()  # the defaults: one place, the [calibration] table


@dataclass
class Optimiser:
    """Settings of :func:`minimise` (``[calibration]`` keys of the same names; ``method`` is
    ``optimiser`` there)."""

    method: str = _CAL.optimiser
    iterations: int = _CAL.iterations
    tol: float = _CAL.tol
    gtol: float = _CAL.gtol
    learning_rate: float = _CAL.learning_rate  # adam
    memory_size: int = _CAL.memory_size  # lbfgs
    max_linesearch_steps: int = _CAL.max_linesearch_steps  # lbfgs
    min_iterations: int = 2


@dataclass
class OptimiseResult:
    z: np.ndarray
    loss: float
    iterations: int
    history: list[dict[str, Any]] = field(default_factory=list)
    stop_reason: str = ""


def _make(opt: Optimiser, loss: Callable) -> tuple[Any, Callable]:
    if opt.method == "adam":
        tx = optax.adam(opt.learning_rate)
        vg = jax.value_and_grad(loss)

        def step(z, state):
            value, grad = vg(z)
            updates, state = tx.update(grad, state, z)
            return optax.apply_updates(z, updates), state, value, grad
    elif opt.method == "lbfgs":
        tx = optax.lbfgs(
            memory_size=opt.memory_size,
            linesearch=optax.scale_by_zoom_linesearch(
                max_linesearch_steps=opt.max_linesearch_steps),
        )
        vg = optax.value_and_grad_from_state(loss)

        def step(z, state):
            value, grad = vg(z, state=state)
            updates, state = tx.update(grad, state, z, value=value, grad=grad, value_fn=loss)
            return optax.apply_updates(z, updates), state, value, grad
    else:
        raise ValueError(f"method must be one of {METHODS}, got {opt.method!r}")
    return tx, jax.jit(step)


def _strong(tree):
    """``tree`` with every leaf strongly typed. optax's line-search state starts with weakly
    typed scalars and comes back from its first update strongly typed: left as they are, the
    jitted step compiles twice."""
    return jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype=jnp.asarray(x).dtype), tree)


def _save_state(path: Path, method: str, z, it: int, loss: float, state, history) -> None:
    leaves = jax.tree_util.tree_leaves(state)
    write_npz(
        path, method=method, z=np.asarray(z), iteration=it, loss=loss,
        n_leaves=len(leaves), **{f"leaf_{i}": np.asarray(x) for i, x in enumerate(leaves)},
        history_loss=np.array([h["loss"] for h in history]),
        history_z=np.array([h["z"] for h in history]).reshape(len(history), -1),
        history_gnorm=np.array([h["grad_norm"] for h in history]),
    )


def load_state(path: str | Path, method: str, z0: np.ndarray, template_state) -> tuple | None:
    """(z, iteration, loss, state, history) from a state file, or None if it does not match."""
    path = Path(path)
    if not path.is_file():
        return None
    with np.load(path) as f:
        if str(f["method"]) != method or f["z"].shape != np.shape(z0):
            return None
        leaves, treedef = jax.tree_util.tree_flatten(template_state)
        if int(f["n_leaves"]) != len(leaves):
            return None
        new = [jnp.asarray(f[f"leaf_{i}"], dtype=jnp.asarray(x).dtype)
               for i, x in enumerate(leaves)]
        history = [dict(iteration=i, loss=float(lo), z=np.asarray(zz), grad_norm=float(g))
                   for i, (lo, zz, g) in enumerate(zip(
                       f["history_loss"], f["history_z"], f["history_gnorm"], strict=True))]
        return (np.asarray(f["z"]), int(f["iteration"]), float(f["loss"]),
                jax.tree_util.tree_unflatten(treedef, new), history)


def minimise(
    loss: Callable,
    z0: np.ndarray,
    opt: Optimiser,
    *,
    state_path: str | Path | None = None,
    resume: bool = False,
    callback: Callable[[dict[str, Any]], None] | None = None,
    dtype: Any = jnp.float32,
) -> OptimiseResult:
    """Minimise ``loss(z)``; see the module docstring. The history's entry i is the loss and
    gradient at the i-th iterate (entry 0: the start)."""
    tx, step = _make(opt, loss)
    z = jnp.asarray(z0, dtype)
    state = _strong(tx.init(z))
    it0, history = 0, []
    if resume and state_path is not None:
        got = load_state(state_path, opt.method, np.asarray(z0), state)
        if got is not None:
            zz, it0, _, state, history = got
            z = jnp.asarray(zz, dtype)
    reason = "iterations"
    last = history[-1]["loss"] if history else None
    for it in range(it0, opt.iterations):
        t0 = time.perf_counter()
        z_new, state_new, value, grad = step(z, state)
        value = float(value)
        gnorm = float(jnp.linalg.norm(grad))
        rec = dict(iteration=it, loss=value, z=np.asarray(z, float), grad_norm=gnorm,
                   grad=np.asarray(grad, float), wall_s=time.perf_counter() - t0)
        if not np.isfinite(value):
            reason = "non-finite loss"
            break
        history.append(rec)
        if callback is not None:
            callback(rec)
        z, state = z_new, state_new
        if state_path is not None:
            _save_state(Path(state_path), opt.method, z, it + 1, value, state, history)
        if gnorm < opt.gtol:
            reason = f"gradient norm {gnorm:.3g} < gtol {opt.gtol:g}"
            break
        if last is not None and it + 1 >= opt.min_iterations:
            if abs(last - value) <= opt.tol * max(abs(value), 1e-30):
                reason = f"relative loss change < tol {opt.tol:g}"
                break
        last = value
    return OptimiseResult(np.asarray(z, float), history[-1]["loss"] if history else np.nan,
                          len(history), history, reason)
