"""The response stage: superposition of Green's functions equals a direct FE run with the same
fastener forces (float64) while no echo of the model's x ends has reached the receivers; the
Green's-function cache is reused and refuses a file that does not match its hash."""

import dataclasses

import jax
import numpy as np
import pytest

from vtts_jax.config import ConfigError
from vtts_jax.response.direct import direct_record
from vtts_jax.response.greens import (
    GreensSetup,
    cached_greens,
    compute_greens,
    load_greens,
    save_greens,
)
from vtts_jax.response.model import SoilModel
from vtts_jax.response.passage import PassageLayout, superpose_passage
from vtts_jax.soil.boundary.absorbing import AbsorbingSpec
from vtts_jax.soil.fem.materials import MaterialTable
from vtts_jax.soil.mesh.types import box_mesh

T = 2e-3  # [s] sample interval of the forces (two soil steps each: see the assertion below)
SOIL = {"density": 1900.0, "youngs_modulus": 200e6, "poisson_ratio": 0.3, "damping_ratio": 0.02}


def _setup(**kw):
    base = dict(
        sample_interval=T, receiver_y=(0.0, 2.0, 4.0, 1.0), receiver_z=(0.0, 0.0, 0.0, -2.0),
        absorbing=AbsorbingSpec(enabled=True, thickness=3.0, kind="damping"),
        solver={"cfl": 0.9}, dtype="float64", rail_half_gauge=0.75, energy_tolerance=1e-2,
        max_record=0.3, chunk_steps=40,
    )
    base.update(kw)
    return GreensSetup(**base)


@pytest.fixture(scope="module")
def model():
    """A homogeneous half model (y >= 0) whose surface is the track level: x 0..40 m, 3 m
    damping layers; the loads act 14-26 m along the track, the receivers at the mid plane."""
    mesh = box_mesh(40.0, 8.0, 6.0, 1.0, y_min=0.0)
    mesh = dataclasses.replace(
        mesh, symmetric_y0=True, node_sets={**mesh.node_sets, "track": mesh.node_sets["surface"]}
    )
    materials = {"soil": SOIL}
    with jax.enable_x64(True):
        table = MaterialTable.from_dicts(materials)
        setup = _setup()
        greens = compute_greens(mesh, table, materials, setup, progress=False, log=lambda s: None)
    return mesh, table, materials, setup, greens



def test_superposition_equals_direct_run(model, burst_forces):
    mesh, table, materials, setup, greens = model
    assert greens.info["steps_per_sample"] >= 2  # the hat spans several soil steps
    assert greens.dx.min() == -17.0 and greens.dx.max() == 17.0
    forces = burst_forces(T, 14.0, 26.0, seed=0)
    layout = PassageLayout(x_section=20.0, map_x=np.zeros(0), duration=0.12, max_speed_kmh=60,
                           reach=greens.reach, settle_time=0.0, train_length=0.0)
    soil = SoilModel(mesh=mesh, materials_table=table, materials=materials, report=None,
                     spec=None, run={}, absorbing=setup.absorbing, setup=setup,
                     receiver_names=["a", "b", "c", "d"], tunnel_depth=None, fmax_hz=40.0)
    with jax.enable_x64(True):
        sup = superpose_passage(greens, forces, layout, 1.0, 3, with_map=False)
        sup64 = {q: v for q, v in sup.line.items()}
        ref = direct_record(soil, forces, layout, progress=False)
    # the nearest load is 11 m from the absorbing layer and its echo 28 m from the receivers:
    # at Cp = 376 m/s it cannot arrive before 0.074 s
    n = int(0.06 / T)
    assert greens.t.size >= n
    for q in ("displacement", "velocity", "acceleration"):
        a = ref.line[q][0, :, :, :n]
        b = sup64[q][0, :, :, :n]
        scale = np.abs(a).max()
        assert scale > 0
        assert np.abs(b - a).max() <= 1e-5 * scale, q
    # and it is not a coincidence of zero signals: the vertical response is large at y = 0
    assert np.abs(ref.line["velocity"][0, 0, 2, :n]).max() > 0.1 * np.abs(
        ref.line["velocity"][0, :, :, :n]).max()


def test_superposition_is_linear_and_shift_invariant(model, burst_forces):
    """Doubling the forces doubles the response; delaying them by k samples delays it."""
    _, _, _, _, greens = model
    f = burst_forces(T, 14.0, 26.0, seed=0)
    layout = PassageLayout(x_section=20.0, map_x=np.zeros(0), duration=0.12, max_speed_kmh=60,
                           reach=greens.reach, settle_time=0.0, train_length=0.0)
    with jax.enable_x64(True):
        a = superpose_passage(greens, f, layout, 1.0, 3, False).line["acceleration"]
        f2 = dataclasses.replace(f, fastener_force=np.concatenate(
            [np.zeros((1, f.support_x.size, 5)), 2 * f.fastener_force[..., :-5]], axis=-1))
        b = superpose_passage(greens, f2, layout, 1.0, 3, False).line["acceleration"]
    np.testing.assert_allclose(b[..., 5:], 2 * a[..., :-5], rtol=0, atol=1e-9 * np.abs(a).max())


def test_cache_reuse_and_hash_mismatch(model, tmp_path):
    mesh, table, materials, setup, greens = model
    save_greens(tmp_path / f"greens-{greens.key[:20]}.npz", greens)
    logs = []
    g, path, reused = cached_greens(mesh, table, materials, setup, tmp_path, log=logs.append)
    assert reused and "reused" in logs[0]
    np.testing.assert_array_equal(g.acceleration, greens.acceleration)
    assert g.dt == greens.dt and g.key == greens.key
    # another soil gives another key (the cached file is not taken for it)
    other = {"soil": {**SOIL, "youngs_modulus": 210e6}}
    from vtts_jax.response.greens import greens_key

    assert greens_key(mesh, other, setup) != greens.key
    assert greens_key(mesh, materials, _setup(energy_tolerance=1e-4)) != greens.key
    # a file whose arrays were changed is refused, naming the file
    with np.load(path) as z:
        d = dict(z)
    d["G"] = d["G"] * 1.01
    np.savez(path, **d)
    with pytest.raises(ConfigError, match="does not match its hash"):
        load_greens(path, greens.key)


def test_green_record_ends_on_the_energy_criterion(model):
    _, _, _, setup, greens = model
    info = greens.info
    assert info["stopped_by"] == "energy"
    assert info["energy_ratio_at_end"] <= setup.energy_tolerance
    assert greens.t.size == round(info["record_length_s"] / T)
    # the response at the load's plane has decayed by the end of the record
    v = np.abs(greens.velocity[:, 0, 2])
    assert v[:, -10:].max() < 0.05 * v.max()
