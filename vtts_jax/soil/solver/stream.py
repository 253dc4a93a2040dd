"""The streaming forward run: the compiled chunk of :mod:`~vtts_jax.soil.solver.solve`, called
chunk after chunk from a Python loop.

:func:`stream` is what :meth:`SoilSolver.run <vtts_jax.soil.solver.simulate.SoilSolver.run>`
and through it ``vtts soil``, the Green's functions, the direct runs and Lamb's problem run:
the same program as :func:`~vtts_jax.soil.solver.solve.solve` (one :func:`~vtts_jax.soil.solver.
solve.compiled_chunk` per problem, record layout and chunk length), but with the records brought
to the host after every chunk, so that a run

* shows its progress, checks every chunk (``check``: NaN/Inf, energy growth) and can stop
  early (``stop_when``: an energy criterion);
* keeps what it had: ``save(partial)`` at most every ``write_every_s`` of wall time, and once
  more when an exception (KeyboardInterrupt included) ends the loop, which is then re-raised.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import jax.numpy as jnp
import numpy as np

from vtts_jax.progress import Progress
from vtts_jax.soil.solver.explicit import State, SystemArrays
from vtts_jax.soil.solver.saveat import SaveAt
from vtts_jax.soil.solver.solve import Problem, compiled_chunk
from vtts_jax.soil.sources.loads import Load


@dataclass
class Streamed:
    """What a :func:`stream` has run so far.

    Attributes:
        records: per chunk, the records brought to the host (time first; ``saveat.mean`` runs
            carry six arrays, see :func:`~vtts_jax.soil.solver.explicit.make_chunk`).
        snapshots: per chunk, the snapshots (time first), or nothing.
        steps_done: steps run.
        n_steps: steps asked for (``steps_done`` where ``stop_when`` ended the run).
        complete: the run reached ``n_steps``.
        wall_time: wall time of the loop [s] (compilation excluded).
        compile_time: wall time of getting the compiled chunk [s] (0 on a cache hit, nearly).
        chunk_steps: steps per chunk.
        state: the state after the last chunk run.
    """

    records: list[tuple[np.ndarray, ...]]
    snapshots: list[np.ndarray]
    steps_done: int
    n_steps: int
    complete: bool
    wall_time: float
    compile_time: float
    chunk_steps: int
    state: State


def stream(
    problem: Problem,
    system: SystemArrays,
    forcing: Load | None,
    saveat: SaveAt,
    n_steps: int,
    *,
    chunk_steps: int,
    state: State | None = None,
    check: Callable[[State, list, int, int], None] | None = None,
    save: Callable[[Streamed], None] | None = None,
    write_every_s: float = 2.0,
    callback: Callable[[dict[str, Any]], None] | None = None,
    stop_when: Callable[[State, int], bool] | None = None,
    progress: bool = False,
    progress_label: str = "vtts soil",
) -> Streamed:
    """Run ``n_steps`` steps in chunks of ``chunk_steps`` (see the module docstring).

    After every chunk: ``check(state, records, steps_done, steps_of_chunk)`` (raises to stop the
    run), the progress bar, ``save(partial)`` (at most every ``write_every_s`` [s]),
    ``callback({"chunk", "steps_done", "n_steps", "t"})`` and ``stop_when(state, steps_done)``.
    The progress line (``progress``; its elapsed time counts from the end of compilation) is
    updated after every chunk whether shown or not: the update is the run's safe point for a
    deferred Ctrl-C (:func:`vtts_jax.progress.check_interrupt`).
    """
    state = problem.zero_state() if state is None else state
    t0 = time.perf_counter()
    compiled, _ = compiled_chunk(problem, saveat, chunk_steps, system, forcing, state)
    compile_time = time.perf_counter() - t0
    bar = Progress(n_steps, progress_label, enabled=progress)
    every, snap_every = int(saveat.every), int(saveat.snapshot_every)
    out = Streamed([], [], 0, int(n_steps), False, 0.0, compile_time, int(chunk_steps), state)
    n_chunks = -(-out.n_steps // chunk_steps)
    t_start = time.perf_counter()
    saved, last_save = 0, -np.inf
    try:
        for c in range(n_chunks):
            n0 = jnp.asarray(c * chunk_steps, jnp.int32)
            out.state, rec, snap = compiled(system, forcing, saveat, out.state, n0)
            take = min(chunk_steps, out.n_steps - out.steps_done)
            if rec:
                n_rec = -(-take // every)
                out.records.append(tuple(np.asarray(r)[:n_rec] for r in rec))
            if snap is not None:
                out.snapshots.append(np.asarray(snap)[:-(-take // snap_every)])
            out.steps_done += take
            if check is not None:
                check(out.state, out.records, out.steps_done, take)
            bar.update(take)
            if save is not None and time.perf_counter() - last_save >= write_every_s:
                out.wall_time = time.perf_counter() - t_start
                save(out)
                last_save, saved = time.perf_counter(), out.steps_done
            if callback is not None:
                callback({"chunk": c, "steps_done": out.steps_done, "n_steps": out.n_steps,
                          "t": out.steps_done * problem.dt})
            if (stop_when is not None and out.steps_done < out.n_steps
                    and stop_when(out.state, out.steps_done)):
                out.n_steps = out.steps_done
                break
        out.complete = True
    finally:
        out.wall_time = time.perf_counter() - t_start
        if not out.complete and save is not None and out.steps_done > saved:
            save(out)
    return out
