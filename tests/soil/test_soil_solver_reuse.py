"""Solvers that share a mesh, and runs with other materials: the compiled system function is
shared only between solvers whose arrays it computes alike, and ``run(materials=...)`` runs."""

import dataclasses

import jax
import numpy as np

from vtts_jax.soil.boundary.absorbing import AbsorbingSpec
from vtts_jax.soil.fem.materials import MaterialTable
from vtts_jax.soil.mesh.types import box_mesh
from vtts_jax.soil.solver.simulate import SoilSolver
from vtts_jax.soil.sources.loads import PointLoad, Ricker


def _model():
    mesh = box_mesh(8.0, 8.0, 8.0, 1.0)
    mat = MaterialTable.from_velocities(("soil",), [500.0], [250.0], [1900.0], [0.02])
    return mesh, mat


def test_solvers_on_one_mesh_with_other_pml_faces_get_their_own_pml_arrays():
    mesh, mat = _model()
    pml = AbsorbingSpec(kind="pml", thickness=3.0)
    # the first solver on this mesh fills the shared compiled-system cache
    SoilSolver(mesh, mat, absorbing=pml, pml_faces=("x_min", "x_max"),
               stability_check="off")
    two = SoilSolver(mesh, mat, absorbing=pml, pml_faces=("y_max", "z_min"),
                     stability_check="off")
    fresh = SoilSolver(box_mesh(8.0, 8.0, 8.0, 1.0), mat, absorbing=pml,
                       pml_faces=("y_max", "z_min"), stability_check="off")
    assert two.pml.geom.faces == ("y_max", "z_min")
    got, want = (jax.tree_util.tree_flatten(x.arrays.boundary) for x in (two, fresh))
    assert got[1] == want[1]
    for g, w in zip(got[0], want[0], strict=True):
        np.testing.assert_array_equal(np.asarray(g), np.asarray(w))


def test_run_with_other_materials_runs_and_with_the_same_ones_matches_the_default():
    mesh, mat = _model()
    load = PointLoad(mesh, (4.0, 0.0, 0.0), "z", Ricker(-1e3, 30.0))
    s = SoilSolver(mesh, mat, loads=load, receivers=np.array([[4.0, 2.0, 0.0]]),
                   absorbing=AbsorbingSpec(enabled=False), time_stepping="single")
    n = 60
    ref = s.run(n, progress=False)
    same = s.run(n, progress=False, materials=mat)
    np.testing.assert_allclose(same.velocity, ref.velocity, rtol=1e-5, atol=1e-12)
    softer = dataclasses.replace(mat, youngs_modulus=0.8 * mat.youngs_modulus)
    other = s.run(n, progress=False, materials=softer)
    assert np.all(np.isfinite(other.velocity))
    assert np.linalg.norm(other.velocity - ref.velocity) > 1e-3 * np.linalg.norm(ref.velocity)


def test_equal_set_ups_share_one_compiled_chunk_and_unequal_ones_do_not():
    """The Problem is hashed by value: a second solver with the same set-up (another mesh
    object with the same arrays) runs the first one's compiled chunk, with the same records; a
    solver with another PML face set or another step gets its own."""
    from vtts_jax.soil.solver import solve as core

    mesh, mat = _model()
    pml = AbsorbingSpec(kind="pml", thickness=3.0)
    rec = np.array([[4.0, 2.0, 0.0]])
    kw = dict(absorbing=pml, stability_check="off", receivers=rec, chunk_steps=20)
    load = lambda m: PointLoad(m, (4.0, 0.0, 0.0), "z", Ricker(-1e3, 30.0))  # noqa: E731
    one = SoilSolver(mesh, mat, loads=load(mesh), **kw)
    mesh2 = box_mesh(8.0, 8.0, 8.0, 1.0)
    two = SoilSolver(mesh2, mat, loads=load(mesh2), **kw)
    assert one.problem == two.problem and hash(one.problem) == hash(two.problem)
    r1 = one.run(40, progress=False)
    n_chunks = len(core._CHUNKS)
    r2 = two.run(40, progress=False)
    assert len(core._CHUNKS) == n_chunks  # no new compile
    np.testing.assert_array_equal(r1.displacement, r2.displacement)
    assert np.abs(r1.displacement).max() > 0
    faces = SoilSolver(mesh, mat, pml_faces=("x_min", "x_max"), **kw)
    step = SoilSolver(mesh, mat, dt=0.5 * one.dt, **kw)
    assert len({one.problem, faces.problem, step.problem}) == 3
