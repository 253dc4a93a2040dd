"""Shared helpers of the response-stage tests."""

import numpy as np
import pytest

from vtts_jax.response.passage import TrackForces


@pytest.fixture(scope="session")
def burst_forces():
    """``make(T, lo, hi, n_t=61, seed=0)``: smooth random fastener-force bursts on the supports
    in [lo, hi] m of a 40 m track (0.6 m spacing), zero at t = 0 (a direct run starts at rest:
    a force already acting at t = 0 would be a step there, which the hat of the first sample
    does not describe)."""

    def make(T, lo, hi, n_t=61, seed=0):
        rng = np.random.default_rng(seed)
        sx = 0.6 * np.arange(67)
        t = T * np.arange(n_t)
        ff = np.zeros((sx.size, n_t))
        for s in np.flatnonzero((sx >= lo) & (sx <= hi)):
            t0, f0 = rng.uniform(0.02, 0.05), rng.uniform(40.0, 80.0)
            ff[s] = rng.uniform(0.5, 1.5) * np.exp(-((t - t0) * f0) ** 2) * 1e4
        ff[:, 0] = 0.0
        return TrackForces(t=t, fastener_force=ff[None], support_x=sx,
                           wheel_force=np.zeros((1, 1, n_t)), speed_kmh=np.array([60.0]),
                           track_class=np.array([6]), seed=np.array([0]),
                           static_wheel_load=0.0)

    return make
