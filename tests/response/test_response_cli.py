"""``vtts run`` and ``vtts sweep`` end to end on a tiny tunnel model (one car, a short model):
the files the issue names and their fields, the Green's cache reused by the second command,
bad input refused before anything compiles."""

import json
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]


def _config(tmp: Path) -> Path:
    with open(ROOT / "configs" / "quickstart.toml", "rb") as fh:
        cfg = tomllib.load(fh)
    text = (ROOT / "configs" / "quickstart.toml").read_text()
    # a shorter, narrower model and a one-car train at 80 km/h keep this a test
    text = text.replace("length_x = 40.0", "length_x = 24.0").replace(
        "width_y = 40.0", "width_y = 28.0").replace("n_cars = 6", "n_cars = 1").replace(
        "speed_kmh = 60.0\n", "speed_kmh = 80.0\n", 1).replace(
        "thickness = 5.0", "thickness = 4.0").replace(
        "map_x_half_length = 10.0", "map_x_half_length = 4.0").replace(
        "speed_kmh = [60.0, 80.0, 100.0]", "speed_kmh = [60.0, 100.0]").replace(
        "track_class = [1, 6]", "track_class = [2, 6]").replace("seeds = 2", "seeds = 1")
    # the record ends at 1e-4 of the peak energy instead of the default 1e-6: half the record,
    # enough for the files and fields checked here
    text = text.replace("[response]\n", "[response]\nsettle_time = 0.3\nenergy_tolerance = 1e-4\n"
                        f"cache_dir = {json.dumps(str(tmp / 'cache'))}\n")
    assert cfg["train"]["n_cars"] == 6  # the replacements above matched the shipped config
    p = tmp / "tiny.toml"
    p.write_text(text)
    return p


def _vtts(*args, cwd=None):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "vtts_jax.cli", *args], capture_output=True,
                          text=True, env=env, cwd=cwd, timeout=1800)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("run")
    cfg = _config(tmp)
    r1 = _vtts("run", str(cfg), "--out", str(tmp / "run"))
    r2 = _vtts("sweep", str(cfg), "--out", str(tmp / "sweep"))
    return tmp, cfg, r1, r2


def test_run_writes_the_named_files(runs):
    tmp, _, r1, _ = runs
    assert r1.returncode == 0, r1.stderr[-3000:]
    out = tmp / "run"
    for f in ("metrics.csv", "spectra.csv", "histories.npz", "map.csv", "summary.json",
              "config.resolved.json", "report.md", "histories.png", "peak_vs_distance.png",
              "map_peak_acceleration.png", "vlz_vs_distance.png", "spectra.png"):
        assert (out / f).is_file(), f
    head = (out / "metrics.csv").read_text().splitlines()[0].split(",")
    for col in ("receiver", "y_m", "peak_a_z_m_s2", "peak_v_z_m_s", "vlz_max_db_re_1e-6_m_s2",
                "vdb_max_db_re_2.54e-8_m_s", "vdv_z_m_s1.75"):
        assert col in head
    spec = (out / "spectra.csv").read_text().splitlines()
    assert "valid_in_mesh_band" in spec[0] and "accel_max_db_re_1e-6_m_s2" in spec[0]
    # a band above the mesh's 30 Hz is flagged
    assert any(",false," in line for line in spec[1:]) and any(",true," in line
                                                             for line in spec[1:])
    # the record check's columns: a band is resolved when cutting the Green's record short
    # moves it by no more than the tolerance
    head = spec[0].split(",")
    i_ok, i_dl = head.index("resolved_by_record"), head.index("record_change_db")
    rows = [line.split(",") for line in spec[1:]]
    assert all((r[i_ok] == "true") == (float(r[i_dl]) <= 1.0) for r in rows)
    assert all(float(r[i_dl]) >= 0.0 for r in rows)
    s = json.loads((out / "summary.json").read_text())
    chk = s["record_check"]
    assert chk["checked"] is True and chk["cuts"] == [0.75, 0.875] and chk["tol_db"] == 1.0
    assert chk["greens_record_s"] == s["greens"]["record_length_s"]
    assert set(chk["unresolved_bands_hz_above_tunnel"]) <= set(
        chk["unresolved_bands_hz_any_receiver"])
    assert "Record check" in (out / "report.md").read_text()
    assert s["greens"]["reused"] is False
    assert s["greens"]["energy_ratio_at_end"] <= 1e-4
    assert 0 < s["above_tunnel"]["peak_a_z_m_s2"] < 1.0
    h = np.load(out / "histories.npz")
    assert h["acceleration"].shape[:2] == (len(h["receiver"]), 3)
    assert h["t"].size == h["acceleration"].shape[-1]
    # the whole passage: quiet at the start and the end, loud in the middle
    a = np.abs(h["acceleration"][0, 2])
    n = a.size
    assert a[: n // 20].max() < 0.05 * a.max() and a[-n // 20:].max() < 0.05 * a.max()
    res = json.loads((out / "config.resolved.json").read_text())
    assert res["derived"]["greens"]["reach_m"] > 0
    assert res["soil"]["solver"]["fixed_bottom"] is True
    assert "vtts run: done" in r1.stdout


def test_sweep_reuses_the_greens_and_writes_a_tidy_table(runs):
    tmp, _, _, r2 = runs
    assert r2.returncode == 0, r2.stderr[-3000:]
    out = tmp / "sweep"
    s = json.loads((out / "summary.json").read_text())
    assert s["greens"]["reused"] is True and s["n_scenarios"] == 4
    lines = (out / "sweep.csv").read_text().splitlines()
    head = lines[0].split(",")
    n_rec = len(json.loads((tmp / "run" / "config.resolved.json").read_text())[
        "derived"]["greens"]["receiver_y"])
    assert len(lines) - 1 == 4 * n_rec
    i_v, i_c, i_a = head.index("speed_kmh"), head.index("track_class"), head.index(
        "peak_a_z_m_s2")
    rows = [r.split(",") for r in lines[1:]]
    above = {(float(r[i_v]), int(r[i_c])): float(r[i_a]) for r in rows if r[head.index(
        "receiver")] == "y0"}
    # a rougher track gives more vibration at both speeds (AAR class 2 is worse than class 6)
    assert above[(60.0, 2)] > above[(60.0, 6)] and above[(100.0, 2)] > above[(100.0, 6)]
    for f in ("peak_a_vs_speed.png", "peak_v_vs_speed.png", "sweep_spectra.csv"):
        assert (out / f).is_file()
    head = (out / "sweep_spectra.csv").read_text().splitlines()[0].split(",")
    assert "resolved_by_record" in head and "record_change_db" in head
    assert s["record_check"]["checked"] is True and "Record check" in (
        out / "report.md").read_text()


def test_bad_input_is_refused_before_compiling(tmp_path):
    cfg = _config(tmp_path)
    text = cfg.read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("receiver_y_step = 2.0", "receiver_y_step = -1.0"))
    r = _vtts("run", str(bad), "--out", str(tmp_path / "o"))
    assert r.returncode == 2
    assert "response.receiver_y_step" in r.stderr and "allowed" in r.stderr
    bad.write_text(text.replace("speed_kmh = 80.0\n", "speed_kmh = 900.0\n", 1))
    r = _vtts("run", str(bad), "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and "speed_kmh" in r.stderr
    bad.write_text(text + "\n[time]\nduration = 1.0\n")
    r = _vtts("run", str(bad), "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and "time.duration" in r.stderr
    assert not (tmp_path / "o").exists()


def test_bad_receiver_and_forces_file_are_refused(tmp_path):
    cfg = _config(tmp_path)
    text = cfg.read_text()
    bad = tmp_path / "bad.toml"
    # a receiver in the air inside the tunnel (centre at 8 m depth)
    bad.write_text(text.replace('z = -9.9', 'z = -8.0'))
    r = _vtts("run", str(bad), "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and "response.receivers[0]" in r.stderr, r.stderr[-2000:]
    # a forces file of another train (2 cars for the config's 1)
    t = 1e-3 * np.arange(4000)
    np.savez(tmp_path / "forces.npz", t=t, support_x=0.6 * np.arange(400),
             fastener_force=np.zeros((400, t.size)), wheel_force=np.zeros((8, t.size)))
    bad.write_text(text.replace("[response]\n", '[response]\nforces_file = "forces.npz"\n'))
    r = _vtts("run", str(bad), "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and "response.forces_file" in r.stderr
    assert "2-car train" in r.stderr and "1-car" in r.stderr
    assert not (tmp_path / "o").exists()


def test_run_on_hex8_with_constant_q(tmp_path):
    """`vtts run` on the hex8 mesh with constant-Q damping: the Green's run has the body (its
    log line and the resolved config's ``derived.greens.damping`` say so), the files are
    written."""
    cfg = _config(tmp_path)
    text = cfg.read_text().replace(
        "[absorbing]", '[solver]\ndamping = "constant_q"\n\n[absorbing]', 1)
    assert 'damping = "constant_q"' in text and "order =" not in text
    cfg.write_text(text)
    r = _vtts("run", str(cfg), "--out", str(tmp_path / "run"))
    assert r.returncode == 0, r.stderr[-3000:]
    assert "constant-Q damping)" in r.stderr
    res = json.loads((tmp_path / "run" / "config.resolved.json").read_text())
    assert res["derived"]["greens"]["damping"] == "constant_q"
    assert res["derived"]["element_order"] == 1
    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert 0 < s["above_tunnel"]["peak_a_z_m_s2"] < 1.0


def test_run_on_order_n_elements_with_constant_q(tmp_path):
    """`vtts run` on order-2 spectral elements with constant-Q damping: N = 2 Green's runs, the
    valid band of the order-2 rule, the files written."""
    cfg = _config(tmp_path)
    text = cfg.read_text().replace("element_size = 1.0", "element_size = 2.0\norder = 2", 1)
    text = text.replace("fmax_hz = 30.0", "fmax_hz = 15.0", 1)
    text = text.replace("[absorbing]", '[solver]\ndamping = "constant_q"\n\n[absorbing]', 1)
    text = text.replace("energy_tolerance = 1e-4", "energy_tolerance = 1e-3\nmax_record = 0.4")
    assert "order = 2" in text and 'damping = "constant_q"' in text
    cfg.write_text(text)
    r = _vtts("run", str(cfg), "--out", str(tmp_path / "run"))
    assert r.returncode == 0, r.stderr[-3000:]
    # order 2 has no class pair to mirror: both classes run
    assert "2 runs for the 2 node-plane classes of the order-2 elements" in r.stderr
    assert "mirror images" not in r.stderr
    # the Green's runs have the config's constant Q: [solver] damping has no SoilSolver
    # keyword of its own, so it reaches them only in the table
    assert "constant-Q damping)" in r.stderr
    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    vb = s["valid_band"]
    assert vb["order"] == 2 and vb["points_per_wavelength"] == 8.9
    assert s["fmax_valid_hz"] == pytest.approx(2 * vb["cs_m_s"] / (8.9 * 2.0))
    assert 0 < s["above_tunnel"]["peak_a_z_m_s2"] < 1.0
    res = json.loads((tmp_path / "run" / "config.resolved.json").read_text())
    assert res["derived"]["element_order"] == 2
    assert "valid_in_mesh_band" in (tmp_path / "run" / "spectra.csv").read_text()
