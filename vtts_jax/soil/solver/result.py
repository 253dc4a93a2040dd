"""The result of a soil run and its files.

:func:`simulation_result` turns the per-chunk records of :func:`~vtts_jax.soil.solver.stream.
stream` into a :class:`SimulationResult` (receivers first: (n_rec, n_t, 3)); :func:`write_records`
writes it as ``receivers.npz`` (and ``surface_snapshots.npz``), atomically.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from vtts_jax.io import write_npz
from vtts_jax.soil.mesh.types import ExtrudedMesh
from vtts_jax.soil.solver.explicit import trailing_means
from vtts_jax.soil.solver.saveat import SaveAt
from vtts_jax.soil.sources.loads import Load


class SimulationResult(eqx.Module):
    """Receiver histories of a soil run and what the run knows of itself (SI), the result of
    both :func:`~vtts_jax.soil.solver.solve.solve` (JAX arrays: differentiable, a pytree) and
    the streaming run (:meth:`SoilSolver.run <vtts_jax.soil.solver.simulate.SoilSolver.run>`,
    numpy).

    Attributes:
        t: (n_t,) record times t = k every dt [s].
        coords: (n_rec, 3) the receivers' points [m].
        displacement, velocity, acceleration: (n_rec, n_t, 3) [m], [m/s], [m/s^2] (velocity at
            t_n: the mean of the two staggered ones; acceleration their difference over dt;
            with box-mean records the means over each record's k steps).
        dt: the time step [s].
        load: (n_t,) force of the first load [N]; load_xyz: (3,) its point of application at
            t = 0 [m]; loads: (n_loads, n_t); loads_xyz: (n_loads, n_t, 3) (moving loads move).
            None from :func:`~vtts_jax.soil.solver.solve.solve`, whose forcing may be any
            load pytree.
        snapshots: u on a node set every few steps, or None: ``{"t": (n_snap,) [s], "u":
            (n_snap, 3, n_nodes, nxn) [m]}``, and from the streaming run also the nodes'
            ``section_nodes`` (n_nodes, 2) and ``x_nodes`` (nxn,) [m] (surface_snapshots.npz).
        info: what a caller adds (``simulate`` adds its solver).
        dt_stable, dt_undamped: the set-up's stable steps with and without beta K [s] (streaming
            run; None from ``solve``).
        n_steps, steps_done: the steps asked for and done; complete: whether the run finished
            (an interrupted streaming run returns what it had).
        wall_time, compile_time: [s] of the streaming run (0 from ``solve``).
    """

    t: Any
    coords: Any
    displacement: Any
    velocity: Any
    acceleration: Any
    dt: float = eqx.field(static=True)
    load: Any = None
    load_xyz: Any = None
    loads: Any = None
    loads_xyz: Any = None
    snapshots: dict[str, Any] | None = None
    info: dict[str, Any] = eqx.field(default_factory=dict)
    dt_stable: float | None = eqx.field(static=True, default=None)
    dt_undamped: float | None = eqx.field(static=True, default=None)
    n_steps: int = eqx.field(static=True, default=0)
    steps_done: int = eqx.field(static=True, default=0)
    wall_time: float = eqx.field(static=True, default=0.0)
    compile_time: float = eqx.field(static=True, default=0.0)
    complete: bool = eqx.field(static=True, default=True)


def load_histories(loads: Load | None, t: np.ndarray, dtype) -> tuple[np.ndarray, np.ndarray]:
    """(n_loads, n_t) forces [N] and (n_loads, n_t, 3) points [m] of every load at ``t``."""
    if loads is None or t.size == 0:
        return np.zeros((0, t.size)), np.zeros((0, t.size, 3))
    tt = jnp.asarray(t, dtype)
    amp = jax.vmap(loads.amplitudes)(tt)  # (n_t, n_loads)
    pos = jax.vmap(loads.positions)(tt)  # (n_t, n_loads, 3)
    return np.asarray(amp).T, np.transpose(np.asarray(pos), (1, 0, 2))


def simulation_result(recs: list[tuple[np.ndarray, ...]], snaps: list[np.ndarray], done: int,
                      n_steps: int, *, saveat: SaveAt, mesh: ExtrudedMesh, loads: Load | None,
                      dt: float, dt_stable: float, dt_undamped: float, dtype, wall: float,
                      compile_time: float, complete: bool) -> SimulationResult:
    """The :class:`SimulationResult` of ``done`` steps: ``recs`` and ``snaps`` are the per-chunk
    records (time first) and snapshots of :func:`~vtts_jax.soil.solver.stream.stream`."""
    every = int(saveat.every)
    p = 0 if saveat.points is None else saveat.points.n_points
    if recs:
        u, v, a = (np.concatenate([r[k] for r in recs], axis=0) for k in range(3))
        if saveat.mean and every > 1:
            u, v, a = (trailing_means(x, np.concatenate([r[k + 3] for r in recs], axis=0),
                                      every) for k, x in enumerate((u, v, a)))
        u, v, a = (np.transpose(x, (1, 0, 2)) for x in (u, v, a))
    else:
        u = v = a = np.zeros((p, -(-done // every), 3))
    t = np.arange(u.shape[1]) * (every * dt)
    loads_t, loads_xyz = load_histories(loads, t, dtype)
    snapshots = None
    if snaps:
        nodes = mesh.node_sets["surface"]
        s = np.concatenate(snaps, axis=0)
        snapshots = {
            "t": np.arange(s.shape[0]) * int(saveat.snapshot_every) * dt,
            "u": s,
            "section_nodes": mesh.section_nodes[nodes],
            "x_nodes": mesh.x_nodes,
        }
    return SimulationResult(
        t=t,
        coords=np.zeros((0, 3)) if saveat.points is None else saveat.points.coords,
        displacement=u,
        velocity=v,
        acceleration=a,
        load=loads_t[0] if len(loads_t) else np.zeros(done),
        load_xyz=loads_xyz[0, 0] if len(loads_t) and done else np.zeros(3),
        loads=loads_t,
        loads_xyz=loads_xyz,
        dt=dt,
        dt_stable=dt_stable,
        dt_undamped=dt_undamped,
        n_steps=n_steps,
        steps_done=done,
        wall_time=wall,
        compile_time=compile_time,
        complete=complete,
        snapshots=snapshots,
    )


def write_records(out: Path, res: SimulationResult, names) -> None:
    """Write receivers.npz (and surface_snapshots.npz) atomically; ``names``: the receivers'."""
    write_npz(
        out / "receivers.npz",
        t=res.t,
        coords=res.coords,
        names=np.array(list(names), dtype=str),
        displacement=res.displacement,
        velocity=res.velocity,
        acceleration=res.acceleration,
        load=res.load,
        load_xyz=res.load_xyz,
        loads=res.loads,
        loads_xyz=res.loads_xyz,
        dt=res.dt,
        steps_done=res.steps_done,
        n_steps=res.n_steps,
        complete=res.complete,
    )
    if res.snapshots is not None:
        write_npz(out / "surface_snapshots.npz", **res.snapshots)
