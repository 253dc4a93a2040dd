"""The jitted entry points of the track model: one scenario (:func:`simulate_jit`), a vmapped
batch (:func:`simulate_batch`), one scenario in chunks with progress and Ctrl-C safe points
(:func:`simulate_chunked`); each checks its arguments and its forces
(:mod:`vtts_jax.track.checks`). The compiled programs are module-level: one per model structure
(and batch size or chunk length), shared by every call."""

from __future__ import annotations

import equinox as eqx
import jax
import numpy as np

from vtts_jax.config import ConfigError
from vtts_jax.track import checks
from vtts_jax.track.params import TrackModel
from vtts_jax.track.simulate import advance, finish, geometry, prepare, simulate

_simulate_jit = eqx.filter_jit(simulate)


def simulate_jit(model: TrackModel, speed, track_class, key) -> dict:
    """Jitted :func:`simulate`, with the arguments checked against the model first
    (:func:`check_arguments`: speed in (0, max_speed], class 1..6, finite) and the result
    checked after (:func:`check_result`: a NaN/Inf force raises SimulationError naming the time
    and the wheel). Inside a user's jit/vmap/grad the values are traced and not checked; the
    result's ``finite`` flag (True when every wheel force is finite) is there for them."""
    checks.check_arguments(model, speed, track_class, "simulate_jit")
    return checks.check_result(model, _simulate_jit(model, speed, track_class, key), "simulate_jit")


_simulate_batch = eqx.filter_jit(jax.vmap(simulate, in_axes=(None, 0, 0, 0)))


def simulate_batch(model: TrackModel, speeds, classes, keys) -> dict:
    """vmap of :func:`simulate` over (speed, class, key) arrays of one length, jitted (one
    compiled program per model structure and batch size). Arguments and results are checked
    as in :func:`simulate_jit` (the message names the batch index); ``finite`` is per entry."""
    n = {np.shape(speeds)[:1], np.shape(classes)[:1], np.shape(keys)[:1]}
    if len(n) != 1 or np.ndim(speeds) != 1:
        raise ConfigError(
            f"simulate_batch: speeds, classes and keys must be 1-D arrays of one length (keys: "
            f"jax.random.split(key, n)); got shapes {np.shape(speeds)}, {np.shape(classes)}, "
            f"{np.shape(keys)}")
    checks.check_arguments(model, speeds, classes, "simulate_batch")
    out = _simulate_batch(model, speeds, classes, keys)
    return checks.check_result(model, out, "simulate_batch")


def _advance_chunk(model: TrackModel, ops, exc, carry, n: int):
    # the layout is rebuilt inside the trace (it holds numpy arrays that must stay constants)
    return advance(model, geometry(model), ops, exc, carry, n)


_prepare_jit = eqx.filter_jit(prepare)
_advance_jit = eqx.filter_jit(_advance_chunk)


def simulate_chunked(model: TrackModel, speed, track_class, key, n_chunks: int = 20,
                     progress=None) -> dict:
    """:func:`simulate` in ``n_chunks`` jitted pieces, calling ``progress.update(k)`` after each
    (for a progress line on long runs; also the safe point of a deferred Ctrl-C); same result as
    :func:`simulate`. Arguments are checked (:func:`~vtts_jax.track.checks.check_arguments`)
    and every chunk's forces too: the first NaN/Inf stops the run with a SimulationError naming
    the time and the wheel."""
    checks.check_arguments(model, speed, track_class, "simulate_chunked")
    geo = geometry(model)
    n_out = geo.n_out
    sizes = [n_out // n_chunks + (1 if i < n_out % n_chunks else 0) for i in range(n_chunks)]
    sizes = [s for s in sizes if s > 0]
    _, start = _prepare_jit(model, speed, track_class, key)
    carry = start.carry
    fws, ffs = [], []
    done = 0
    for n in sizes:
        carry, fw, ff = _advance_jit(model, start.ops, start.excitation, carry, n)
        fw.block_until_ready()
        fws.append(fw)
        ffs.append(ff)
        checks.check_chunk(model, fw, done)
        done += n
        if progress is not None:
            progress.update(n)
    return finish(model, geo, start, carry, fws, ffs)
