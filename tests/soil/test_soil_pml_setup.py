"""PML setup safeguards (docs/soil_pml.md "Stability constants", "Stiff inclusions"): the
stretching-strength guard, d_0 limited to the host soil's Cp in stiff inclusions, and the beta
bound that keeps the concrete from shortening the stable step."""

import jax.numpy as jnp
import numpy as np
import pytest

from vtts_jax.config import ConfigError
from vtts_jax.soil.boundary.absorbing import AbsorbingSpec, absorbing_faces
from vtts_jax.soil.boundary.pml import (
    STABLE_STRENGTH,
    min_stable_reflection,
    pml_arrays,
    pml_geometry,
    pml_strength,
)
from vtts_jax.soil.fem.materials import MaterialTable
from vtts_jax.soil.mesh.types import ExtrudedMesh, box_mesh
from vtts_jax.soil.solver.setup import PML_STIFF_STEP_FRACTION
from vtts_jax.soil.solver.simulate import SoilSolver

SOIL = (500.0, 250.0, 1900.0)
CONCRETE = (3600.0, 2200.0, 2500.0)


def _box_with_inclusion(n: float = 12.0) -> ExtrudedMesh:
    """n x n x n m box of 1 m elements; a 2 x 2 m column of quads (y in [-1, 1], z in [-6, -4])
    is material 1 (stiff, like the lining and base that cross the x-end layers)."""
    b = box_mesh(n, n, n, 1.0)
    cen = b.section_nodes[b.section_quads].mean(axis=1)
    mat = np.where((np.abs(cen[:, 0]) < 1.0) & (np.abs(cen[:, 1] + 5.0) < 1.0), 1, 0)
    return ExtrudedMesh(b.section_nodes, b.section_quads, mat.astype(b.section_material.dtype),
                        b.x_nodes, ("soil", "concrete"), node_sets=b.node_sets)


def _materials():
    return MaterialTable.from_velocities(("soil", "concrete"), [SOIL[0], CONCRETE[0]],
                                         [SOIL[1], CONCRETE[1]], [SOIL[2], CONCRETE[2]],
                                         [0.0, 0.0])


def test_strength_is_the_closed_form_for_a_box_of_cubes():
    mesh = box_mesh(12.0, 12.0, 12.0, 1.0)
    spec = AbsorbingSpec(kind="pml").pml_spec()  # n = 2, L = 5 m
    geom = pml_geometry(mesh, spec, absorbing_faces(mesh, False))
    # outermost element centre at s/L = 0.9: (n + 1) ln(1/R) / (2 L) * h * 0.9^2
    want = 3.0 * np.log(1.0 / spec.reflection) / 10.0 * 1.0 * 0.81
    assert pml_strength(mesh, spec, geom) == pytest.approx(want, rel=1e-12)
    assert want < STABLE_STRENGTH
    # the smallest allowed R puts the strength exactly on the bound
    r_min = min_stable_reflection(mesh, spec, geom)
    geom_min = pml_geometry(mesh, AbsorbingSpec(kind="pml", pml_reflection=r_min).pml_spec(),
                            geom.faces)
    strength = pml_strength(mesh, AbsorbingSpec(kind="pml", pml_reflection=r_min).pml_spec(),
                            geom_min)
    assert strength == pytest.approx(STABLE_STRENGTH, rel=1e-9)


def test_a_too_strong_pml_is_refused_before_compiling():
    mesh = box_mesh(12.0, 12.0, 12.0, 1.0)
    mat = MaterialTable.from_velocities(("soil",), [SOIL[0]], [SOIL[1]], [SOIL[2]], [0.0])
    with pytest.raises(ConfigError) as err:
        SoilSolver(mesh, mat, absorbing=AbsorbingSpec(kind="pml", pml_reflection=1e-3), dt=5e-4)
    msg = str(err.value)
    assert "absorbing.pml_reflection" in msg and "0.001" in msg and "allowed" in msg
    # the quoted bound is accepted
    r_min = float(msg.split("allowed pml_reflection in [")[1].split(",")[0])
    SoilSolver(mesh, mat, absorbing=AbsorbingSpec(kind="pml", pml_reflection=r_min * 1.01),
               dt=5e-4)


def test_d0_in_a_stiff_inclusion_is_the_host_soils():
    mesh = _box_with_inclusion()
    spec = AbsorbingSpec(kind="pml").pml_spec()
    geom = pml_geometry(mesh, spec, absorbing_faces(mesh, False))
    mat = _materials()
    lam, mu = mat.lame()
    cp, _ = mat.wave_speeds()
    q = jnp.asarray(mesh.section_material)
    arr = pml_arrays(mesh, spec, geom, jnp.asarray(lam)[q], jnp.asarray(mu)[q],
                     jnp.asarray(cp)[q], jnp.asarray(mat.density)[q], jnp.float32)
    stiff = np.flatnonzero(mesh.section_material == 1)
    assert stiff.size == 4
    seen = 0
    for g, ga in zip(geom.groups, arr.groups, strict=True):
        if g.active != ("x",):
            continue
        d = np.asarray(ga.d["x"])  # (nq_g, ns_g)
        for k in np.flatnonzero(np.isin(g.quads, stiff)):
            want = spec.d0_factor() * SOIL[0] * g.prof_x
            np.testing.assert_allclose(d[k], want, rtol=1e-6)
            seen += 1
    assert seen == 4  # the 4 quads, both x ends in one group
    assert all(g.slabs.size == 10 for g in geom.groups if g.active == ("x",))


def test_beta_of_the_stiff_inclusion_is_bounded_so_the_step_is_shortened_only_so_far():
    mesh = _box_with_inclusion()
    mat = _materials()
    # no dashpots: then the concrete governs the step (with them the soil at the outer faces
    # does, and its beta is paid for in dt by design)
    # the bound and the stable step are the set-up's first pass: no scheme choice, no check
    kw = dict(time_stepping="single", stability_check="off")
    bare = SoilSolver(mesh, mat, absorbing=AbsorbingSpec(kind="pml", pml_stiffness_xi=0.0,
                                                         dashpots=False), **kw)
    s = SoilSolver(mesh, mat, absorbing=AbsorbingSpec(kind="pml", dashpots=False), **kw)
    cap = s.pml_beta_cap
    stiff = mesh.section_material == 1
    assert np.all(np.isfinite(cap[stiff])) and np.all(np.isinf(cap[~stiff]))
    # the concrete governs the step, shortened only to the set fraction; the soil's beta does
    # not reach it
    assert s.dt_stable == pytest.approx(PML_STIFF_STEP_FRACTION * bare.dt_stable, rel=1e-3)
    beta = s.pml.beta_per_quad(s.arrays.boundary, mesh.n_section_quads)
    assert np.all(beta[stiff] <= cap[stiff] * (1 + 1e-6))
    assert beta[~stiff].max() > 0
    # without the bound the concrete's beta would shorten the step
    free = SoilSolver(mesh, mat, absorbing=AbsorbingSpec(kind="pml", dashpots=False),
                      cap_pml_beta=False, **kw)
    assert free.dt_stable < 0.95 * s.dt_stable
