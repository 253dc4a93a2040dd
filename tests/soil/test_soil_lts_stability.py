"""Local time stepping with the PML on a bare lining ring (docs/soil_lts.md, "Why it diverged",
"Stability check"): the benchmark geometry's split (p = 11 at 7.75e-4 s, the coarse step `auto`
takes on the 70 m calibration box and the Section 3 benchmark) on a 14 m quarter model.

With the PML's stretching in the lining of the fine level (the scheme before the fix) the
one-step map has a growing mode near 100 Hz in the lining inside the x-end layer (spectral
radius 1.105 per coarse step); the stability check finds it, `auto` falls back to single rate
and a loaded run of it is stopped by the growth watch before it is NaN. With the lining
unstretched (the default) the spectral radius is below 1 and the loaded run ends.
"""

import tomllib
import warnings
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

from vtts_jax.config import SimulationError
from vtts_jax.soil.factory import solver_from_run
from vtts_jax.soil.mesh.build import build_mesh
from vtts_jax.soil.mesh.config import parse_geometry
from vtts_jax.soil.run_config import parse_run

ROOT = Path(__file__).resolve().parents[2]
#: the coarse step `auto` takes on the benchmark's bare ring (configs/paper/mfs_benchmark.toml)
DT_BENCHMARK = 7.7537e-4


@pytest.fixture(scope="module")
def ring_model():
    """(mesh, materials, run) of the benchmark geometry cut to a 14 x 30 x 25 m quarter box."""
    cfg = tomllib.loads((ROOT / "configs/paper/mfs_benchmark.toml").read_text())
    cfg["domain"].update(length_x=14.0, width_y=30.0, depth=25.0)
    cfg["layers"][0]["bottom"] = 25.0
    cfg["time"]["dt"] = DT_BENCHMARK
    cfg["receivers"] = [{"name": "A", "x": 0.0, "y": 0.0, "z": 0.0},
                        {"name": "crown_x8", "x": 8.0, "y": 0.0, "z": -6.0}]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the cut box breaks the mesher's size rules: warned
        mesh, materials, _ = build_mesh(parse_geometry(cfg))
    return mesh, materials, parse_run(cfg)


def _solver(ring_model, **kw):
    mesh, materials, run = ring_model
    return solver_from_run(mesh, materials, run, **{"dtype": jnp.float32, **kw})


def test_the_stretched_lining_grows_and_auto_falls_back_to_single_rate(ring_model):
    with pytest.warns(RuntimeWarning, match="fell back to single rate"):
        s = _solver(ring_model, lts_stretched_concrete=True)
    assert s.lts is None and s.fallback is not None
    assert "spectral radius of 1.1" in s.fallback
    info = s.time_stepping_info()
    assert info["scheme"] == "single" and "fallback" in info


def test_lts_requested_on_a_growing_split_is_refused(ring_model):
    with pytest.raises(SimulationError, match="time_stepping' = 'lts'"):
        _solver(ring_model, lts_stretched_concrete=True, time_stepping="lts")


def test_a_growing_run_is_stopped_before_nan(ring_model):
    s = _solver(ring_model, lts_stretched_concrete=True, stability_check="off")
    assert s.lts is not None and s.lts_levels.p == 11
    with pytest.raises(SimulationError, match="grows without a load to feed it") as e:
        s.run(s.n_steps_for(1.0), progress=False)
    assert "growth rate" in str(e.value) and "x, y, z" in str(e.value)


def test_the_unstretched_lining_is_stable_and_its_loaded_run_ends(ring_model):
    s = _solver(ring_model)
    assert s.lts is not None and s.lts_levels.p == 11 and s.fallback is None
    est = s.stability
    assert est is not None and est.stable and est.spectral_radius <= 1.0 + est.tolerance
    info = s.time_stepping_info()
    assert info["stability"]["spectral_radius"] == est.spectral_radius
    assert info["pml_unstretched_elements"] > 0
    res = s.run(s.n_steps_for(1.0), progress=False)
    assert res.complete and np.all(np.isfinite(res.velocity))
    # the response has died away by the end (the Ricker is over by 0.15 s): no growth
    v = np.linalg.norm(res.velocity, axis=2)  # (receivers, time)
    late = res.t > 0.8
    assert np.all(v[:, late].max(axis=1) < 0.05 * v.max(axis=1))


def test_a_cfl_below_the_substep_polynomials_range_runs_single_rate():
    """time.cfl <= 1/sqrt(2) leaves the stabilised substep polynomial no margin (its bound
    1 / (2 cfl^2 - 1) must exceed 1): "auto" runs single rate at cfl x the stable step,
    "lts" is a ConfigError naming time.cfl (it crashed in acosh before)."""
    from vtts_jax.config import ConfigError
    from vtts_jax.soil.mesh.types import box_mesh
    from vtts_jax.soil.solver.lts import MIN_CFL, chebyshev_parameters
    from vtts_jax.soil.solver.setup import choose_time_step

    mesh = box_mesh(8.0, 8.0, 8.0, 1.0)
    omega_q = np.full(mesh.n_section_quads, 1.0e3)
    omega_q[:3] = 1.0e4  # three stiff quads: a split pays at cfl = 0.9
    beta_q = np.zeros(mesh.n_section_quads)
    dt_stable = 2.0 / omega_q.max()
    split = choose_time_step(mesh, omega_q, beta_q, dt_stable, dt_stable, "auto", 0.9,
                             "auto", None)
    assert split.levels is not None
    single = choose_time_step(mesh, omega_q, beta_q, dt_stable, dt_stable, "auto", 0.5,
                              "auto", None)
    assert single.levels is None and single.dt == pytest.approx(0.5 * dt_stable)
    with pytest.raises(ConfigError, match=r"time\.cfl"):
        choose_time_step(mesh, omega_q, beta_q, dt_stable, dt_stable, "auto", 0.5, "lts", None)
    with pytest.raises(ValueError, match="CFL factor"):
        chebyshev_parameters(4, MIN_CFL)
