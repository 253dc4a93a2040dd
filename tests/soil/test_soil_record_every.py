"""SoilSolver.run with decimated recording (record_every) and an early stop (stop_when)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vtts_jax.soil.boundary.absorbing import AbsorbingSpec
from vtts_jax.soil.fem.materials import MaterialTable
from vtts_jax.soil.mesh.types import box_mesh
from vtts_jax.soil.solver.simulate import SoilSolver
from vtts_jax.soil.sources.loads import PointLoad, Ricker


@pytest.fixture(scope="module")
def model():
    mesh = box_mesh(6.0, 6.0, 4.0, 1.0)
    mat = MaterialTable.from_dicts(
        {"soil": {"density": 1800.0, "youngs_modulus": 100e6, "poisson_ratio": 0.3,
                  "damping_ratio": 0.02}}
    )
    return mesh, mat


def _solver(mesh, mat, **kw):
    load = PointLoad(mesh, (3.0, 0.0, 0.0), "z", Ricker(-1e3, 40.0))
    return SoilSolver(
        mesh, mat, loads=load, receivers=np.array([[3.0, 2.0, 0.0], [1.0, -2.0, -1.0]]),
        absorbing=AbsorbingSpec(enabled=False), dt=1e-4, dtype=jnp.float64,
        **{"chunk_steps": 30, **kw},
    )


def test_record_every_samples_the_full_record(model):
    mesh, mat = model
    with jax.enable_x64(True):
        full = _solver(mesh, mat).run(200, progress=False)
        dec = _solver(mesh, mat, record_every=4).run(200, progress=False)
    assert dec.displacement.shape[1] == 50
    np.testing.assert_allclose(dec.t, full.t[::4], rtol=0, atol=1e-15)
    for a, b in ((dec.displacement, full.displacement), (dec.velocity, full.velocity),
                 (dec.acceleration, full.acceleration)):
        np.testing.assert_allclose(a, b[:, ::4], rtol=1e-12, atol=1e-20)
        assert np.abs(a).max() > 0


def test_stop_when_ends_the_run_early(model):
    mesh, mat = model
    seen = []

    def stop(state, done):
        seen.append(done)
        return done >= 90

    with jax.enable_x64(True):
        res = _solver(mesh, mat, record_every=2).run(600, progress=False, stop_when=stop)
    assert res.complete and res.steps_done == 90 and res.n_steps == 90  # whole chunks of 30
    assert res.displacement.shape[1] == 45
    assert seen == [30, 60, 90]


def test_balanced_chunks_waste_fewer_steps_than_a_group():
    from vtts_jax.soil.solver.explicit import balanced_chunk_steps

    assert balanced_chunk_steps(256, 200) == 128
    assert balanced_chunk_steps(169, 200) == 169
    assert balanced_chunk_steps(3510, 200) == 195  # 18 chunks, none padded (not 90)
    for n in range(1, 700, 7):
        for cmax, group in ((200, 1), (30, 3), (64, 8)):
            c = balanced_chunk_steps(n, cmax, group)
            n_chunks = -(-n // c)
            assert c <= cmax and c % group == 0
            assert n_chunks == -(-n // cmax)  # no more chunks (calls) than chunk_max needs
            assert n_chunks * c - n < group * n_chunks


def test_a_run_of_any_length_ends_in_its_own_state(model):
    """Equal chunks: 69 steps with chunk_steps 30 run as 3 x 23, so the final state is the
    state after step 69 (a padded 30 + 30 + 30 would have stepped on to 90)."""
    mesh, mat = model
    with jax.enable_x64(True):
        s = _solver(mesh, mat)
        res = s.run(69, progress=False)
        ref = _solver(mesh, mat, chunk_steps=69)
        ref_res = ref.run(69, progress=False)
    assert s.last_chunk_steps == 23 and res.displacement.shape[1] == 69
    np.testing.assert_allclose(res.velocity, ref_res.velocity, rtol=1e-12, atol=1e-20)
    np.testing.assert_allclose(np.asarray(s.last_state.u), np.asarray(ref.last_state.u),
                               rtol=1e-12, atol=1e-20)
    assert np.abs(np.asarray(s.last_state.u)).max() > 0


def test_record_mean_is_the_box_mean_of_the_full_record(model):
    """record_mean: record j is the mean of the full-rate samples j k - k + 1 .. j k (zero
    before t = 0), so a sinusoid at the multiples of 1 / (k dt), which the k-th samples alias to
    a constant, is removed."""
    mesh, mat = model
    k = 4
    with jax.enable_x64(True):
        full = _solver(mesh, mat).run(200, progress=False)
        box = _solver(mesh, mat, record_every=k, record_mean=True).run(200, progress=False)
    assert box.displacement.shape[1] == 50
    np.testing.assert_allclose(box.t, full.t[::k], rtol=0, atol=1e-15)
    for a, b in ((box.displacement, full.displacement), (box.velocity, full.velocity),
                 (box.acceleration, full.acceleration)):
        padded = np.concatenate([np.zeros_like(b[:, : k - 1]), b], axis=1)
        want = np.stack([padded[:, j * k: j * k + k].mean(axis=1) for j in range(50)], axis=1)
        np.testing.assert_allclose(a, want, rtol=1e-12, atol=1e-14 * np.abs(b).max())
        assert np.abs(a).max() > 0
    # the filter itself: a record of every k-th sample of cos(2 pi n / k) is all ones, its mean 0
    from vtts_jax.soil.solver.explicit import trailing_means

    n = np.arange(8 * k)
    s = np.cos(2 * np.pi * n / k)[:, None]
    first, rest = s[::k], np.stack([s[j * k + 1: j * k + k].sum(axis=0) for j in range(8)])
    np.testing.assert_allclose(first, 1.0)
    np.testing.assert_allclose(trailing_means(first, rest, k)[1:], 0.0, atol=1e-12)
