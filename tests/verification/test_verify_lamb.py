"""Lamb's problem: the FE soil model against Pekeris's closed form (configs/verification/lamb.toml).

- fast: the config describes a Lamb problem (quarter model, quarter load); its receivers sit on
  nodes for every element size of the study; no reflection from the model's faces reaches a
  receiver before the record ends except through the absorbing layer; a coarse run (h = 0.5 m)
  against the closed form with a looser tolerance;
- slow: the shipped resolution (h = 0.25 m) through ``vtts soil`` (relative L2 error <= 5% per
  receiver, vertical and radial) and the error falling under refinement (h = 0.5, 0.4, 0.25 m).

Measured numbers are in docs/verification_lamb.md (made by benchmarks/lamb_study.py).
"""

from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
import pytest

from vtts_jax.config import ConfigError, load_toml
from vtts_jax.verification import lamb

CONFIG = Path(__file__).resolve().parents[2] / "configs" / "verification" / "lamb.toml"
STUDY_SIZES = (0.5, 0.4, 0.25, 0.2)  # [m] benchmarks/lamb_study.py
SHIPPED_TOL = 0.05
#: the coarse run's tolerance: measured errors at h = 0.5 m are 0.08 to 0.146 (dispersion: the
#: 25 Hz end of the Ricker has 8 elements per S wavelength); 0.2 still catches a wrong sign or
#: load factor (error >= 0.5), an arrival off by 10 ms or a 25% amplitude error.
COARSE_SIZE, COARSE_TOL = 0.5, 0.2


@pytest.fixture(scope="module")
def cfg():
    return load_toml(CONFIG)


def test_config_is_a_quarter_model_lamb_case(cfg):
    case = lamb.lamb_case(cfg)
    assert case.symmetry_factor == 4.0  # the load sits on both symmetry planes
    assert case.source.amplitude == pytest.approx(4 * cfg["loads"]["point"][0]["amplitude"])
    assert case.half_space.poisson_ratio == pytest.approx(0.25, abs=1e-12)
    assert case.half_space.shear_wave_speed == pytest.approx(100.0)
    assert case.load_xyz == (0.0, 0.0, 0.0)
    recs = cfg["receivers"]
    assert len({round(math.hypot(r["x"], r["y"]), 6) for r in recs}) >= 3  # >= 3 distances
    assert all(r["z"] == 0.0 for r in recs)


def test_reference_ricker_is_the_solvers_time_function(cfg):
    import jax
    import jax.numpy as jnp

    from vtts_jax.soil.run_config import make_time_function, parse_run

    case = lamb.lamb_case(cfg)
    tf = make_time_function(parse_run(cfg)["loads"]["point"][0])
    t = np.linspace(0.0, cfg["time"]["duration"], 501)
    fe = np.asarray(jax.vmap(tf)(jnp.asarray(t, jnp.float32)), dtype=float)
    ref = case.source.value(t) / case.symmetry_factor
    amp = abs(cfg["loads"]["point"][0]["amplitude"])
    assert np.max(np.abs(fe - ref)) < 1e-5 * amp  # float32 evaluation in the solver


def test_non_lamb_configs_are_refused(cfg):
    bad = copy.deepcopy(cfg)
    bad["materials"]["lamb_soil"]["damping_ratio"] = 0.02
    with pytest.raises(ConfigError, match="damping_ratio"):
        lamb.lamb_case(bad)
    bad = copy.deepcopy(cfg)
    bad["loads"]["point"][0]["position"] = [0.0, 0.0, -1.0]
    with pytest.raises(ConfigError, match="position"):
        lamb.lamb_case(bad)
    bad = copy.deepcopy(cfg)
    bad["loads"]["point"][0]["component"] = "x"
    with pytest.raises(ConfigError, match="component"):
        lamb.lamb_case(bad)
    bad = copy.deepcopy(cfg)
    bad["materials"]["lamb_soil"]["poisson_ratio"] = 0.35
    with pytest.raises(ConfigError, match="poisson_ratio"):
        lamb.lamb_case(bad)


def test_receivers_and_faces_on_nodes_for_every_study_size(cfg):
    d = cfg["domain"]
    for h in STUDY_SIZES:
        for v in (d["length_x"], d["width_y"] / 2, d["depth"], cfg["absorbing"]["thickness"]):
            assert abs(v / h - round(v / h)) < 1e-9, (h, v)
        for r in cfg["receivers"]:
            for v in (r["x"], r["y"]):
                assert abs(v / h - round(v / h)) < 1e-9, (h, r)


def test_reflections_reach_receivers_after_the_record_ends(cfg):
    """Travel-time bookkeeping of the box (see docs/verification_lamb.md, 'Sizes')."""
    case = lamb.lamb_case(cfg)
    hs = case.half_space
    cp, cr = hs.p_wave_speed, hs.rayleigh_wave_speed
    d = cfg["domain"]
    layer = cfg["absorbing"]["thickness"]
    t_end = cfg["time"]["duration"]
    # the Ricker's onset: |f| < 1e-3 of its peak before t0 - 1/f0
    src = case.source
    onset = src.t0 - 1.0 / src.peak_frequency
    tt = np.linspace(0, onset, 200)
    assert np.max(np.abs(src.value(tt))) < 1e-3 * abs(src.amplitude)
    inner_x = d["length_x"] - layer  # start of the absorbing layer (x and y sides)
    inner_y = d["width_y"] / 2 - layer
    for r in cfg["receivers"]:
        x, y = r["x"], r["y"]
        rr = math.hypot(x, y)
        # the signal has passed: the Rayleigh pulse ends t0 + 1.2/f0 after its arrival
        assert rr / cr + src.t0 + 1.2 / src.peak_frequency <= t_end + 1e-9
        # P wave reflected at the bottom (image source at depth 2 D), arriving at the receiver
        t_p_bottom = math.hypot(rr, 2 * d["depth"]) / cp + onset
        # Rayleigh wave reflected at the start of the layer on the x and y sides (image sources)
        t_r_side = min(math.hypot(2 * inner_x - x, y), math.hypot(x, 2 * inner_y - y)) / cr + onset
        assert t_p_bottom > t_end, (r, t_p_bottom)
        assert t_r_side > t_end, (r, t_r_side)


def _check(results, tol):
    for c in results:
        assert c["error_uz"] <= tol, (c["r"], c["error_uz"])
        assert c["error_ur"] <= tol, (c["r"], c["error_ur"])
        assert c["tangential_over_radial_peak"] < 1e-3  # axisymmetric on these azimuths


def test_coarse_fe_run_against_pekeris(cfg):
    case = lamb.lamb_case(cfg)
    res = lamb.solve_config(cfg, element_size=COARSE_SIZE)
    results = lamb.compare_with_reference(case, res.t, res.coords, res.displacement)
    _check(results, COARSE_TOL)


@pytest.mark.slow
def test_shipped_resolution_within_5_percent_and_error_falls_under_refinement(cfg, tmp_path):
    from vtts_jax.soil.cli import run_soil

    case = lamb.lamb_case(cfg)
    run_soil(CONFIG, tmp_path, progress=False)
    with np.load(tmp_path / "receivers.npz") as f:
        shipped = lamb.compare_with_reference(case, f["t"], f["coords"], f["displacement"])
    _check(shipped, SHIPPED_TOL)
    h_shipped = cfg["mesh"]["element_size"]
    errors = {}
    for h in (0.5, 0.4):
        res = lamb.solve_config(cfg, element_size=h)
        errors[h] = lamb.compare_with_reference(case, res.t, res.coords, res.displacement)
    errors[h_shipped] = shipped
    for i in range(len(shipped)):
        for key in ("error_uz", "error_ur"):
            e = [errors[h][i][key] for h in (0.5, 0.4, h_shipped)]
            assert e[0] > e[1] > e[2], (i, key, e)
            rate = math.log(e[0] / e[2]) / math.log(0.5 / h_shipped)
            assert rate > 1.5, (i, key, e, rate)  # second order expected (dispersion)


@pytest.mark.slow
def test_order_4_spectral_elements_within_1_percent_and_converge_in_n(cfg):
    """Issue 23's target on Lamb's problem: mesh.order = 4 at h = 2 m (the unknowns of hex8 at
    0.5 m) within 1 % per receiver and component (measured 0.19-0.54 %, docs/soil_sem.md,
    "The product path"), and N = 3 at the same elements worse (measured 0.69-1.37 %). The
    size rule is lowered (mesh.fmax_hz, which sets nothing else) so that N = 3 may run at 2 m."""
    case = lamb.lamb_case(cfg)
    errors = {}
    for n in (3, 4):
        c = copy.deepcopy(cfg)
        c["mesh"].update(order=n, fmax_hz=5.0)
        res = lamb.solve_config(c, element_size=2.0)
        errors[n] = lamb.compare_with_reference(case, res.t, res.coords, res.displacement)
    _check(errors[4], 0.01)
    for e3, e4 in zip(errors[3], errors[4], strict=True):
        for key in ("error_uz", "error_ur"):
            assert e4[key] < e3[key], (e3["r"], key, e3[key], e4[key])


def test_long_range_config_reaches_15_wavelengths_before_side_reflections():
    """configs/verification/lamb_long.toml: a Lamb case at order 4 whose farthest receivers are
    15 S wavelengths out at 25 Hz, whose record holds every Rayleigh pulse, and where the
    Rayleigh waves reflected at the side layers arrive after the record ends (the bottom P
    reflection arrives inside it, as the config says)."""
    cfg = load_toml(CONFIG.with_name("lamb_long.toml"))
    case = lamb.lamb_case(cfg)
    assert cfg["mesh"]["order"] == 4
    hs, src = case.half_space, case.source
    cs = hs.shear_wave_speed
    cr, cp = hs.rayleigh_wave_speed, hs.p_wave_speed
    d, layer, t_end = cfg["domain"], cfg["absorbing"]["thickness"], cfg["time"]["duration"]
    onset = src.t0 - 1.0 / src.peak_frequency
    inner_x, inner_y = d["length_x"] - layer, d["width_y"] / 2 - layer
    r_max = 0.0
    for r in cfg["receivers"]:
        x, y = r["x"], r["y"]
        rr = math.hypot(x, y)
        r_max = max(r_max, rr)
        assert rr / cr + src.t0 + 1.2 / src.peak_frequency <= t_end + 1e-9, r
        t_r_side = min(math.hypot(2 * inner_x - x, y), math.hypot(x, 2 * inner_y - y)) / cr + onset
        assert t_r_side > t_end, (r, t_r_side)
        assert math.hypot(rr, 2 * d["depth"]) / cp + onset < t_end  # inside, as documented
    assert r_max >= 15 * cs / 25.0 - 1e-9
