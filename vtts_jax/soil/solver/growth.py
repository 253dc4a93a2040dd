"""A run that grows is stopped early: energy growth that no load feeds.

A damped, stable model's energy grows only while its loads do work on it; with loads that have
ended or stay bounded, it stays bounded. An unstable mode grows exponentially whatever the load,
and is NaN/Inf some hundreds of steps later. :class:`GrowthWatch` sees the energy at the end of
every chunk of a run and the loads' largest amplitude over the chunk, and reports a run whose
energy has grown by :data:`GROWTH_FACTOR` over :data:`GROWTH_WINDOW` chunks, rising in each of
them, while the loads have died down: their squared amplitude over the window at most a tenth
of its peak before it. A load that is still on (a step load, a train) may keep raising the
energy from a small start, so growth under it is not judged here (the stability check at set-up
is the guard there).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import jax.numpy as jnp
import numpy as np

from vtts_jax.config import SimulationError
from vtts_jax.soil.solver.explicit import State
from vtts_jax.soil.solver.saveat import SaveAt
from vtts_jax.soil.solver.solve import compiled_chunk

#: Energy growth over the window that stops a run (orders of magnitude, not a drift).
GROWTH_FACTOR = 1e4
#: Chunks over which the growth is measured.
GROWTH_WINDOW = 3
#: The loads' squared amplitude over the window, relative to its peak before the window, above
#: which the loads count as still feeding the field.
LOAD_SHARE = 0.1


@dataclass(frozen=True)
class Growth:
    """An energy growth that no load feeds.

    Attributes:
        t0, t1: the window [s].
        ratio: energy at t1 over energy at t0.
        rate: amplitude growth rate ``ln(ratio) / (2 (t1 - t0))`` [1/s].
    """

    t0: float
    t1: float
    ratio: float
    rate: float


@dataclass
class GrowthWatch:
    """Feed :meth:`update` after every chunk; it returns a :class:`Growth` once one is found."""

    factor: float = GROWTH_FACTOR
    window: int = GROWTH_WINDOW
    load_share: float = LOAD_SHARE
    _t: list = field(default_factory=list)
    _e: list = field(default_factory=list)
    _f: list = field(default_factory=list)

    def update(self, t: float, energy: float, load_peak: float) -> Growth | None:
        """``t`` [s] the chunk's end, ``energy`` [J] there, ``load_peak`` [N] the loads' largest
        absolute amplitude over the chunk."""
        self._t.append(float(t))
        self._e.append(float(energy))
        self._f.append(abs(float(load_peak)))
        w = self.window
        if len(self._e) <= w:
            return None
        e = self._e[-w - 1:]
        if not (e[0] > 0.0 and all(b > a for a, b in zip(e, e[1:], strict=False))):
            return None
        ratio = e[-1] / e[0]
        if not ratio > self.factor:
            return None
        before = max(self._f[:-w])
        recent = max(self._f[-w:])
        if recent > 0.0 and (before == 0.0 or (recent / before) ** 2 > self.load_share):
            return None  # the loads are still on: they may be what feeds it
        t0, t1 = self._t[-w - 1], self._t[-1]
        return Growth(t0, t1, ratio, math.log(ratio) / (2.0 * (t1 - t0)))


def growth_error(g: Growth, mesh, u: np.ndarray, scheme: str) -> SimulationError:
    """The SimulationError for ``g``: when, how fast, and where (the node of the largest
    displacement of ``u`` (3, n2, nxn) on ``mesh``); ``scheme`` describes the time stepping."""
    mag = np.sqrt(np.sum(np.asarray(u, np.float64) ** 2, axis=0))
    sec, ix = np.unravel_index(int(np.argmax(mag)), mag.shape)
    y, z = mesh.section_nodes[sec]
    return SimulationError(
        f"the soil solution grows without a load to feed it: its energy grew "
        f"{g.ratio:.3g}-fold between t = {g.t0:.6g} s and {g.t1:.6g} s (amplitude growth "
        f"rate {g.rate:.3g} /s) after the loads had died down; the largest displacement is at "
        f"the node (x, y, z) = ({mesh.x_nodes[ix]:.3g}, {y:.3g}, {z:.3g}) m ({scheme}): the "
        "run was stopped before it diverged (docs/soil_lts.md, \"Growth watch\")"
    )


def nonfinite_error(mesh, u: np.ndarray, recs: list, done: int, take: int, dt: float,
                    dt_stable: float, record_every: int,
                    receiver_names: list[str] | None) -> SimulationError:
    """The SimulationError of a run whose field ``u`` (3, n2, nxn) is NaN/Inf after the chunk of
    ``take`` steps that ended at step ``done``: when (the first receiver sample, else the chunk)
    and where (the first receiver, and the field node with a NaN/Inf) it stopped being finite.
    ``recs``: the run's per-chunk records (time first); ``receiver_names``: None without
    receivers."""
    bad = ~np.isfinite(u)
    comp, sec, ix = (int(i[0]) for i in np.nonzero(bad))
    y, z = mesh.section_nodes[sec]
    where = (f"at the chunk's end {int(bad.sum())} of {u.size} displacement values are "
             f"NaN/Inf, e.g. at the node (x, y, z) = ({mesh.x_nodes[ix]:.3g}, {y:.3g}, "
             f"{z:.3g}) m, component {'xyz'[comp]}")
    t0, t1 = (done - take) * dt, done * dt
    when = f"between t = {t0:.6g} s and {t1:.6g} s (steps {done - take}..{done})"
    if recs and receiver_names is not None:
        rec_u = recs[-1][0]  # (n_t_chunk, n_rec, 3) of the last chunk
        rbad = ~np.isfinite(rec_u)
        if rbad.any():
            k, r = (int(i[0]) for i in np.nonzero(rbad.any(axis=2)))
            step = done - take + k * record_every
            when = (f"at t = {step * dt:.6g} s (step {step}) at receiver "
                    f"{receiver_names[r]!r}")
    return SimulationError(
        f"the soil solution became NaN/Inf {when}; {where} (dt = {dt:.4g} s, stable "
        f"step {dt_stable:.4g} s): the run diverged"
    )


def noise_energy_history(problem, arrays, mask, loads, steps: int, chunk: int = 1000,
                         seed: int = 0, amplitude: float = 1e-6, on_chunk=None,
                         stop_above: float = 1e3) -> np.ndarray:
    """Energy / initial energy after every ``chunk`` steps of ``problem`` (a
    :class:`~vtts_jax.soil.solver.solve.Problem` with its ``arrays``, constraint ``mask`` and
    ``loads``) from a random initial displacement: ``SoilSolver.noise_energy_history``."""
    u0 = amplitude * np.random.default_rng(seed).standard_normal(problem.field_shape)
    rest = problem.zero_state()
    state = State(jnp.asarray(u0, problem.dtype) * mask, rest.v, rest.memory, rest.anelastic)
    e0 = float(problem.energy(arrays, state))
    run, _ = compiled_chunk(problem, SaveAt(), chunk, arrays, loads, state)
    ratios = []
    for i in range(steps // chunk):
        state = run(arrays, loads, SaveAt(), state, jnp.asarray(i * chunk, jnp.int32))[0]
        ratios.append(float(problem.energy(arrays, state)) / e0)
        if on_chunk is not None:
            on_chunk((i + 1) * chunk, ratios[-1])
        if not np.isfinite(ratios[-1]) or ratios[-1] > stop_above:
            break
    return np.array(ratios)
