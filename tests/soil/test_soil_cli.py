"""`vtts soil` / `vtts mesh`: files and fields written, bad input refused before compiling."""

import json

import numpy as np
import pytest

from tests.configs import HALFSPACE_SOIL
from vtts_jax.cli import main
from vtts_jax.config import ConfigError
from vtts_jax.soil.cli import run_soil
from vtts_jax.soil.run_config import parse_run

BASE = HALFSPACE_SOIL.format(duration=0.03)

LOADS = """
[[loads.point]]
position = [4.0, 0.0, 0.0]
component = "z"
time_function = "ricker"
amplitude = -1.0e4
f0 = 60.0
[[loads.moving]]
x0 = 1.0
y = 0.0
z = -1.0
speed_kmh = 72.0
time_function = "smoothed_step"
amplitude = -2.0e3
rise_time = 0.01
"""

RECEIVERS = """
[[receivers]]
name = "A"
x = 4.0
y = 2.0
z = 0.0
[[receivers]]
name = "B"
x = 4.0
y = 3.5
z = -0.5
"""


def write(tmp_path, text, name="c.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_vtts_soil_writes_all_files_and_fields(tmp_path):
    cfg = write(tmp_path, BASE + LOADS + RECEIVERS + "[output]\nsnapshots = true\n"
                "snapshot_interval = 5\n")
    out = tmp_path / "out"
    assert main(["soil", str(cfg), "--out", str(out)]) == 0
    for f in ("receivers.npz", "summary.json", "config.resolved.json", "receivers.png",
              "surface_snapshots.npz"):
        assert (out / f).is_file(), f
    d = np.load(out / "receivers.npz")
    n_t = d["t"].size
    assert n_t >= 0.03 / float(d["dt"])
    np.testing.assert_allclose(d["t"][1] - d["t"][0], d["dt"])
    np.testing.assert_allclose(d["coords"], [[4, 2, 0], [4, 3.5, -0.5]])
    for k in ("displacement", "velocity", "acceleration"):
        assert d[k].shape == (2, n_t, 3)
        assert np.all(np.isfinite(d[k])) and np.abs(d[k]).max() > 0
    assert d["load"].shape == (n_t,)
    np.testing.assert_allclose(d["load_xyz"], [4.0, 0.0, 0.0])
    assert abs(d["load"].min() + 1.0e4) < 100.0  # the Ricker's peak (t0 = 25 ms), downward
    assert d["loads"].shape == (2, n_t) and d["loads_xyz"].shape == (2, n_t, 3)
    np.testing.assert_allclose(d["loads_xyz"][1, :, 0], 1.0 + 20.0 * d["t"], rtol=1e-5)
    assert list(d["names"]) == ["A", "B"] and bool(d["complete"])
    # velocity is the time derivative of displacement (central differences)
    u, v = d["displacement"][0, :, 2], d["velocity"][0, :, 2]
    dt = float(d["dt"])
    np.testing.assert_allclose(
        (u[2:] - u[:-2]) / (2 * dt), v[1:-1], atol=0.05 * np.abs(v).max()
    )
    s = json.loads((out / "summary.json").read_text())
    assert s["steps_done"] == n_t and s["dt"] <= s["dt_stable"]
    assert s["mesh"]["n_elements"] == 8 * 8 * 6
    assert s["receivers"][0]["name"] == "A"
    np.testing.assert_allclose(
        s["receivers"][0]["peak_acceleration"], np.abs(d["acceleration"][0]).max(axis=0),
        rtol=1e-6,
    )
    r = json.loads((out / "config.resolved.json").read_text())
    assert set(r["materials"]["soil"]) == {"density", "youngs_modulus", "poisson_ratio",
                                           "damping_ratio"}
    for table in ("domain", "mesh", "absorbing", "time", "solver", "loads", "receivers",
                  "output", "derived"):
        assert table in r, table
    assert r["time"]["dt"] == "auto" and r["derived"]["dt"] == s["dt"]
    assert r["loads"]["moving"][0]["speed"] == pytest.approx(20.0)
    snap = np.load(out / "surface_snapshots.npz")
    assert snap["u"].shape[1:] == (3, 9, 9)


@pytest.mark.parametrize(
    "extra, match",
    [
        ("[bogus]\na = 1\n", "unknown config key 'bogus'.*allowed keys are: absorbing"),
        ("[[receivers]]\nname = 'far'\nx = 4.0\ny = 9.0\nz = 0.0\n",
         r"receivers\[0\] \('far'\).*outside the model.*y in \[-4, 4\]"),
        ("[[receivers]]\nname = 'up'\nx = 4.0\ny = 0.0\nz = 1.0\n", "outside the model"),
    ],
)
def test_bad_input_is_refused(tmp_path, extra, match):
    cfg = write(tmp_path, BASE + LOADS + extra)
    with pytest.raises(ConfigError, match=match):
        run_soil(cfg, tmp_path / "out", progress=False)


def test_dt_above_the_limit_is_refused_with_exit_status_2(tmp_path, capsys):
    cfg = write(tmp_path, BASE.replace("chunk_steps = 25", "chunk_steps = 25\ndt = 0.01")
                + LOADS + RECEIVERS)
    assert main(["soil", str(cfg), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "'time.dt' = 0.01 s is above the stable limit" in err


@pytest.mark.parametrize(
    "table, match",
    [
        ({"time": {"dt": "fast"}}, "'time.dt' = 'fast'"),
        ({"time": {"duration": -1.0}}, "'time.duration' = -1.0 is out of range"),
        ({"time": {"cfl": 1.5}}, r"'time.cfl' = 1.5 is out of range: allowed \(0, 1\]"),
        ({"time": {"dtype": "float16"}}, "'time.dtype'.*float32, float64"),
        ({"absorbing": {"reflection": 0.0}}, "'absorbing.reflection'"),
        ({"loads": {"point": [{"position": [1, 2]}]}}, r"'loads.point\[0\].position'"),
        ({"loads": {"point": [{"position": [1, 2, 0], "f00": 3}]}},
         r"unknown config key 'loads.point\[0\].f00'"),
        ({"loads": {"point": [{"position": [1, 2, 0], "time_function": "sampled",
                               "times": [0, 1], "values": [1]}]}}, "same length"),
        ({"loads": {"point": [{"position": [1, 2, 0], "rise_time": 0.1}]}},
         "not a parameter of time_function = 'ricker'"),
        ({"loads": {"moving": [{"x0": 0, "y": 0, "z": 0}]}}, "exactly one of"),
        ({"receivers": {"start": [0, 0, 0], "n": 3}}, "'receivers.stop' is missing"),
        ({"receivers": [{"name": "a", "x": 0, "y": 0, "z": 0},
                        {"name": "a", "x": 1, "y": 0, "z": 0}]}, "unique"),
        ({"solver": {"rayleigh_f1_hz": 10.0, "rayleigh_f2_hz": 5.0}},
         r"'solver.rayleigh_f2_hz' = 5.0 is out of range: allowed \(10, inf\)"),
        ({"output": {"snapshot_interval": 0}}, "'output.snapshot_interval'"),
    ],
)
def test_run_tables_validation(table, match):
    with pytest.raises(ConfigError, match=match):
        parse_run(table)


def test_receiver_line_spec_and_defaults():
    run = parse_run({"receivers": {"start": [0, 0, 0], "stop": [0, 10, 0], "n": 6,
                                   "prefix": "S", "points": [[1, 2, -3]]}})
    assert [r["name"] for r in run["receivers"]] == ["S0", "S1", "S2", "S3", "S4", "S5", "p0"]
    assert run["receivers"][2]["y"] == pytest.approx(4.0)
    assert run["absorbing"].thickness == 5.0 and run["time"].dt == "auto"


def test_vtts_mesh_writes_a_mesh(tmp_path, capsys):
    cfg = write(tmp_path, BASE)
    out = tmp_path / "m.vtu"
    assert main(["mesh", str(cfg), "--out", str(out)]) == 0
    import meshio

    m = meshio.read(out)
    assert m.points.shape == (9 * 9 * 7, 3)
    assert "hex8" in capsys.readouterr().out


def test_vtts_soil_with_train_loads_from_a_forces_file(tmp_path):
    from vtts_jax.io import write_npz

    t = np.arange(0.0, 0.1, 1e-3)
    sx = np.array([2.0, 2.6, 3.2, 3.8, 4.4])
    ff = 1e4 * (1.0 + np.outer(np.arange(5), t))  # [N], pushing the base down
    write_npz(tmp_path / "forces.npz", t=t, fastener_force=ff, support_x=sx)
    cfg = write(tmp_path, BASE + RECEIVERS + '[train_loads]\nforces = "forces.npz"\n'
                'track_set = "surface"\n[output]\nfigure = false\n')
    out = tmp_path / "out"
    run_soil(cfg, out, progress=False)
    d = np.load(out / "receivers.npz")
    # full model: both rails, each carrying the per-rail force, downward
    want = -2.0 * np.array([np.interp(tt, t, ff.sum(axis=0)) for tt in d["t"]])
    np.testing.assert_allclose(d["load"], want, rtol=1e-5)
    assert np.abs(d["displacement"]).max() > 0
    r = json.loads((out / "config.resolved.json").read_text())
    assert r["train_loads"]["forces"] == "forces.npz"
    assert r["derived"]["train_loads"]["n_rails"] == 2
