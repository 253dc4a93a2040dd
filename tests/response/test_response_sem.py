"""The response stage on order-N spectral elements: the superposition of the N plane-class
Green's runs equals a direct FE run with the same fastener forces (float64, <= 1e-5 of the
peak) at fasteners everywhere inside the elements, and the plane weights along x are the GLL
Lagrange polynomials (order 1: hex8's linear pair)."""

import dataclasses

import jax
import numpy as np
import pytest

from vtts_jax.response.direct import direct_record
from vtts_jax.response.greens import GreensSetup, compute_greens, load_greens, save_greens
from vtts_jax.response.model import SoilModel
from vtts_jax.response.passage import PassageLayout, superpose_passage
from vtts_jax.response.superpose import plane_weights
from vtts_jax.soil.boundary.absorbing import AbsorbingSpec
from vtts_jax.soil.fem.materials import MaterialTable
from vtts_jax.soil.fem.sem_extruded import ExtrudedSem
from vtts_jax.soil.mesh.types import box_mesh

T = 2e-3  # [s]
SOIL = {"density": 1900.0, "youngs_modulus": 200e6, "poisson_ratio": 0.3, "damping_ratio": 0.02}
ORDER = 3
H = 2.0  # [m] element size


@pytest.fixture(scope="module")
def sem_model():
    """A homogeneous half model (y >= 0) of order-3 elements 2 m long, surface = track level:
    x 0..40 m, 4 m damping layers; supports 12-28 m along the track, receivers at mid length."""
    mesh = box_mesh(40.0, 8.0, 6.0, H, y_min=0.0)
    mesh = dataclasses.replace(
        mesh, symmetric_y0=True, node_sets={**mesh.node_sets, "track": mesh.node_sets["surface"]}
    )
    sem = ExtrudedSem.from_extruded(mesh, ORDER)
    materials = {"soil": SOIL}
    setup = GreensSetup(
        sample_interval=T, receiver_y=(0.0, 2.0, 4.0, 1.0), receiver_z=(0.0, 0.0, 0.0, -2.0),
        absorbing=AbsorbingSpec(enabled=True, thickness=4.0, kind="damping"),
        solver={"cfl": 0.9}, dtype="float64", rail_half_gauge=0.75, energy_tolerance=1e-2,
        max_record=0.3, chunk_steps=40,
    )
    with jax.enable_x64(True):
        table = MaterialTable.from_dicts(materials)
        greens = compute_greens(sem, table, materials, setup, progress=False, log=lambda s: None)
    return sem, table, materials, setup, greens



def test_order_n_greens_have_one_run_per_plane_class(sem_model):
    sem, _, _, _, g = sem_model
    assert g.order == ORDER and g.element_size == H
    assert g.info["load_plane_classes"] == ORDER
    # every class's receivers sit on element-boundary planes; the offsets in planes follow
    recv_planes = g.plane_offsets + np.repeat(np.arange(ORDER), g.dx.size // ORDER)
    assert np.all((recv_planes - recv_planes[0]) % ORDER == 0)
    np.testing.assert_allclose(np.diff(np.unique(np.rint(g.dx[: g.dx.size // ORDER] / H))), 1.0)
    # the classes differ (they are not shifts of one another)
    n_d = g.dx.size // ORDER
    a, b = g.displacement[:n_d], g.displacement[n_d:2 * n_d]
    assert np.abs(a - b).max() > 0.05 * np.abs(a).max()


def test_order_n_superposition_equals_direct_run(sem_model, burst_forces):
    sem, table, materials, setup, greens = sem_model
    forces = burst_forces(T, 12.0, 28.0, seed=1)
    layout = PassageLayout(x_section=20.0, map_x=np.zeros(0), duration=0.12, max_speed_kmh=60,
                           reach=greens.reach, settle_time=0.0, train_length=0.0)
    soil = SoilModel(mesh=sem, materials_table=table, materials=materials, report=None,
                     spec=None, run={}, absorbing=setup.absorbing, setup=setup,
                     receiver_names=["a", "b", "c", "d"], tunnel_depth=None, fmax_hz=40.0)
    with jax.enable_x64(True):
        sup = superpose_passage(greens, forces, layout, H, 3, with_map=False)
        ref = direct_record(soil, forces, layout, progress=False)
    # nearest load 8 m from the absorbing layer, its echo >= 24 m from the receivers: at
    # Cp = 376 m/s not before 0.064 s
    n = int(0.055 / T)
    for q in ("displacement", "velocity", "acceleration"):
        a = ref.line[q][0, :, :, :n]
        b = sup.line[q][0, :, :, :n]
        scale = np.abs(a).max()
        assert scale > 0
        assert np.abs(b - a).max() <= 1e-5 * scale, (q, np.abs(b - a).max() / scale)


def test_mirrored_plane_class_equals_its_run(sem_model):
    """Order 3 on a model symmetric in x runs classes 0 and 1 and takes class 2 as class 1
    reflected; running class 2 instead gives the same records (float64) until the absorbing
    layers answer, at the offsets both have."""
    sem, table, materials, setup, g = sem_model
    assert g.info["class_runs"] == 2 and g.info["mirrored_classes"] == [2]
    with jax.enable_x64(True):
        run = compute_greens(sem, table, materials, setup, progress=False, log=lambda s: None,
                             mirror=False)
    assert run.info["class_runs"] == ORDER and run.info["mirrored_classes"] == []
    np.testing.assert_array_equal(np.sort(g.plane_offsets % ORDER),
                                  np.sort(run.plane_offsets % ORDER))
    # the load 16 m from either layer, receivers within 8 m of it: no echo before 0.064 s at
    # Cp = 376 m/s (the mirrored load and the run's sit one element apart). The explicit
    # scheme's exponentially small precursors of the echo reach 4e-11 of the peak here by
    # 0.04 s; after the echo the two differ by up to 6e-4 of the peak (0.1 s record)
    n = int(0.04 / T)
    for c in range(ORDER):
        sel_g = np.flatnonzero((-g.plane_offsets) % ORDER == c)
        sel_r = np.flatnonzero((-run.plane_offsets) % ORDER == c)
        common = np.intersect1d(g.plane_offsets[sel_g], run.plane_offsets[sel_r])
        common = common[np.abs(common) <= 4 * ORDER]
        assert common.size >= 8
        ig = [int(np.flatnonzero(g.plane_offsets == o)[0]) for o in common]
        ir = [int(np.flatnonzero(run.plane_offsets == o)[0]) for o in common]
        np.testing.assert_allclose(g.dx[ig], run.dx[ir], atol=1e-9)
        for name in ("displacement", "velocity", "acceleration"):
            a = getattr(run, name)[ir, ..., :n]
            b = getattr(g, name)[ig, ..., :n]
            scale = np.abs(a).max()
            assert scale > 0
            assert np.abs(b - a).max() <= 1e-9 * scale, (c, name, np.abs(b - a).max() / scale)


def test_the_model_with_its_pml_is_its_own_mirror_image_in_x():
    """The premise of the mirrored classes on the kind of model users run (PML layers): a unit
    load on plane L and one on its mirror plane give records that are each other's reflection
    (u_x negated) at mirrored receivers, over the whole record, echoes included (float64)."""
    from vtts_jax.response.greens import greens_planes, x_mirror_symmetric
    from vtts_jax.soil.solver.simulate import SoilSolver
    from vtts_jax.soil.sources.train_loads import fastener_loads

    mesh = box_mesh(24.0, 6.0, 6.0, H, y_min=0.0)
    mesh = dataclasses.replace(
        mesh, symmetric_y0=True, node_sets={**mesh.node_sets, "track": mesh.node_sets["surface"]}
    )
    sem = ExtrudedSem.from_extruded(mesh, ORDER)
    absorbing = AbsorbingSpec(enabled=True, thickness=4.0, kind="pml")
    setup = GreensSetup(sample_interval=T, receiver_y=(0.0,), receiver_z=(0.0,),
                        absorbing=absorbing, solver={}, energy_tolerance=1e-2, max_record=0.1)
    assert x_mirror_symmetric(sem, setup)
    ic, planes = greens_planes(sem, absorbing.thickness)
    last = sem.x_nodes.size - 1
    load, mirror = ic + 1, last - (ic + 1)  # class 1 and its mirror plane (class 2)
    assert mirror % ORDER == ORDER - 1
    pts = np.array([[sem.x_nodes[p], y, 0.0] for p in planes for y in (0.0, 2.0)])

    def unit(plane):
        return fastener_loads(sem, T * np.arange(4), np.array([[0.0, -1.0, 0.0, 0.0]]),
                              np.array([float(sem.x_nodes[plane])]), rail_half_gauge=0.75,
                              key="response").load

    with jax.enable_x64(True):
        table = MaterialTable.from_dicts({"soil": SOIL})
        solver = SoilSolver(sem, table, loads=unit(load), receivers=pts, dt="auto",
                            dt_divides=T, record_every=None, record_mean=True,
                            absorbing=absorbing, dtype=jax.numpy.float64, chunk_steps=40)
        n = int(0.1 / solver.dt)
        a = solver.run(n, progress=False).displacement
        b = solver.run(n, progress=False, loads=unit(mirror)).displacement
    # receiver k on plane p is receiver (n_planes - 1 - k // 2) * 2 + k % 2 on plane last - p
    k = np.arange(pts.shape[0])
    mirrored = (planes.size - 1 - k // 2) * 2 + k % 2
    np.testing.assert_allclose(sem.x_nodes[planes] + sem.x_nodes[planes[::-1]],
                               sem.x_nodes[0] + sem.x_nodes[-1], atol=1e-9)
    b = np.asarray(b)[mirrored].copy()
    b[..., 0] *= -1.0
    a = np.asarray(a)
    scale = np.abs(a).max()
    assert scale > 0
    assert np.abs(b - a).max() <= 1e-9 * scale, np.abs(b - a).max() / scale


def test_order_n_greens_file_round_trip(sem_model, tmp_path):
    *_, g = sem_model
    path = save_greens(tmp_path / "g.npz", g)
    back = load_greens(path, g.key)
    assert back.order == ORDER and back.element_size == H
    np.testing.assert_array_equal(back.plane_offsets, g.plane_offsets)
    np.testing.assert_array_equal(back.displacement, g.displacement)


@pytest.mark.parametrize("order", [1, 2, 4])
def test_plane_weights_interpolate_polynomials_of_the_order(order):
    """Weights on the planes of 2 m elements reproduce x^k (k <= N) at any support position,
    sum to one, and at order 1 are the linear hat pair."""
    from vtts_jax.soil.fem.gll import nodes_weights

    h, n_el = 2.0, 5
    z, _ = nodes_weights(order)
    x_planes = np.concatenate([e * h + (1 + z[:order]) * h / 2 for e in range(n_el)]
                              + [[n_el * h]])
    sx = np.linspace(0.05, n_el * h - 0.05, 37)
    w = plane_weights(sx, 0.0, h, x_planes.size, order)
    np.testing.assert_allclose(w.sum(axis=0), 1.0, atol=1e-12)
    for k in range(order + 1):
        np.testing.assert_allclose(x_planes ** k @ w, sx ** k, rtol=1e-10, atol=1e-10)
    if order == 1:
        s = sx / h
        e = np.floor(s).astype(int)
        np.testing.assert_allclose(w[e, np.arange(sx.size)], 1 - (s - e), atol=1e-12)


def test_an_interrupted_order_n_greens_run_resumes_after_its_finished_classes(sem_model,
                                                                            tmp_path):
    sem, table, materials, setup, g = sem_model
    logs = []
    with jax.enable_x64(True):
        first = compute_greens(sem, table, materials, setup, progress=False, log=logs.append,
                               parts_dir=tmp_path)
        # every class run but the last is kept: what an interruption during the last leaves
        n_run = g.info["class_runs"]
        parts = sorted(p.name for p in tmp_path.glob("greens-*.class*.npz"))
        assert parts == [f"greens-{g.key[:20]}.class{j}.npz" for j in range(n_run - 1)]
        again = compute_greens(sem, table, materials, setup, progress=False, log=logs.append,
                               parts_dir=tmp_path)
    assert first.info["resumed_classes"] == []
    assert again.info["resumed_classes"] == list(range(n_run - 1))
    assert sum("reused from" in m for m in logs) == n_run - 1
    for name in ("displacement", "velocity", "acceleration"):
        np.testing.assert_array_equal(getattr(again, name), getattr(g, name))
        np.testing.assert_array_equal(getattr(first, name), getattr(g, name))
    assert again.info["steps"] == g.info["steps"]
    assert again.info["resumed_run_s"] > 0 and first.info["resumed_run_s"] == 0
    assert again.info["wall_s"] >= again.info["resumed_run_s"]
    assert again.info["energy_ratio_at_end"] == g.info["energy_ratio_at_end"]
