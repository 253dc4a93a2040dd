"""The functional core: solve(problem, system, forcing, saveat, n_steps)."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vtts_jax.soil.boundary.absorbing import AbsorbingSpec
from vtts_jax.soil.fem.materials import MaterialTable
from vtts_jax.soil.mesh.receivers import locate_points
from vtts_jax.soil.mesh.types import box_mesh
from vtts_jax.soil.run_config import SolverTable, TimeTable
from vtts_jax.soil.solver.model_setup import setup
from vtts_jax.soil.solver.result import SimulationResult
from vtts_jax.soil.solver.saveat import SaveAt
from vtts_jax.soil.solver.simulate import SoilSolver
from vtts_jax.soil.solver.solve import _solve, solve
from vtts_jax.soil.sources.loads import PointLoad, Ricker

N = 120


@pytest.fixture(scope="module")
def model():
    mesh = box_mesh(6.0, 6.0, 4.0, 1.0)
    with jax.enable_x64(True):  # float64 leaves, as the float64 solvers below set up
        mat = MaterialTable.from_dicts(
            {"soil": {"density": 1800.0, "youngs_modulus": 100e6, "poisson_ratio": 0.3,
                      "damping_ratio": 0.02}}
        )
    return mesh, mat


def _load(mesh, x, amp=-1e3):
    return PointLoad(mesh, (x, 0.0, 0.0), "z", Ricker(amp, 40.0))


REC = np.array([[3.0, 2.0, 0.0], [1.0, -2.0, -1.0]])


def _solver(mesh, mat, load, rec=REC):
    return SoilSolver(mesh, mat, loads=load, receivers=rec, dtype=jnp.float64,
                      absorbing=AbsorbingSpec(enabled=False), dt=1e-4)


def test_another_load_or_receiver_set_runs_the_same_program(model):
    """Two loads at other points with other amplitudes and two receiver sets through one
    compiled solve; each equals the run of a solver set up for it."""
    mesh, mat = model
    with jax.enable_x64(True):
        s = _solver(mesh, mat, _load(mesh, 3.0))
        sys = s.system(mat)
        cases = [(_load(mesh, 3.0), REC), (_load(mesh, 2.0, -4e3), REC),
                 (_load(mesh, 4.0, 2e3), REC + np.array([0.5, -1.0, 0.0]))]
        before = None
        for load, rec in cases:
            pw = locate_points(mesh, rec)
            sol = solve(s.problem, sys, load, pw, N)
            size = _solve._cache_size()
            before = size if before is None else before
            assert size == before  # no new compile for the 2nd and 3rd case
            ref = _solver(mesh, mat, load, rec).run(N, progress=False)
            got = np.asarray(sol.displacement)
            assert np.abs(ref.displacement).max() > 0
            # the same steps; only XLA's fusion of the two programs differs (rounding)
            assert np.linalg.norm(got - ref.displacement) <= 1e-12 * np.linalg.norm(
                ref.displacement)
            np.testing.assert_allclose(sol.t, ref.t, rtol=0, atol=1e-15)
            np.testing.assert_allclose(sol.coords, rec)
    assert sol.dt == s.dt


def test_solve_is_differentiable_in_the_forcing(model):
    """The response is linear in the load's amplitude: d/dA sum(w u) = sum(w u(A = 1))."""
    mesh, mat = model
    with jax.enable_x64(True):
        s = _solver(mesh, mat, _load(mesh, 3.0))
        sys, pw = s.system(mat), locate_points(mesh, REC)
        w = np.random.default_rng(0).standard_normal((2, N, 3))

        def obj(amp):
            load = PointLoad(mesh, (3.0, 0.0, 0.0), "z", Ricker(1.0, 40.0))
            load = eqx.tree_at(lambda ld: ld.time_function.amplitude, load, amp)
            return jnp.sum(w * solve(s.problem, sys, load, pw, N).displacement)

        g = jax.grad(obj)(jnp.asarray(-2e3))
        unit = obj(jnp.asarray(1.0))
    assert float(g) == pytest.approx(float(unit), rel=1e-10)
    assert abs(float(unit)) > 0


def test_the_free_set_up_is_the_solvers_and_its_solve_its_records(model):
    """setup(mesh, materials, tables) -> (Problem, SetupInfo) without SoilSolver: the same
    problem (equal by value) and, solved, the solver's records to the last bit; one result
    type, receivers first."""
    mesh, mat = model
    with jax.enable_x64(True):
        load = _load(mesh, 3.0)
        s = _solver(mesh, mat, load)
        problem, info = setup(mesh, mat, SolverTable(), TimeTable(dt=1e-4, dtype="float64"),
                              AbsorbingSpec(enabled=False))
        assert problem == s.problem and hash(problem) == hash(s.problem)
        assert info.dt == s.dt == 1e-4 and info.dt_stable == s.dt_stable
        assert info.time_stepping_info() == s.time_stepping_info()
        got = solve(problem, info.system(mat), load, SaveAt(locate_points(mesh, REC)), N)
        ref = s.records(mat, N)
        # the solver takes the tables too (its keywords replace their keys)
        by_tables = SoilSolver(mesh, mat, loads=load, receivers=REC,
                               solver=SolverTable(), time=TimeTable(dt=1e-4, dtype="float64"),
                               absorbing=AbsorbingSpec(enabled=False))
        assert by_tables.problem == s.problem
    assert isinstance(got, SimulationResult) and isinstance(ref, SimulationResult)
    assert got.displacement.shape == (2, N, 3) and got.t.shape == (N,)
    assert np.abs(np.asarray(ref.displacement)).max() > 0
    np.testing.assert_array_equal(np.asarray(got.displacement), np.asarray(ref.displacement))
