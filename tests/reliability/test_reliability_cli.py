"""`vtts forces|soil|mesh` as a user meets them (subprocesses): bad files and paths, out-of-range
values, Ctrl-C during compilation and during stepping (exit 130, no crash, nothing mixed)."""

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from tests.configs import HALFSPACE_SOIL
from vtts_jax.cli import MESH_SUFFIXES, main
from vtts_jax.io import STATUS_FILE

ROOT = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}

FORCES_SMALL = """
[scenario]
speed_kmh = 60.0
[train]
n_cars = 1
[simulation]
duration = {duration}
margin = 20.0
stats_start = 0.2
record_fasteners = false
"""

SOIL_SMALL = HALFSPACE_SOIL + """[[loads.point]]
position = [4.0, 0.0, 0.0]
f0 = 60.0
[[receivers]]
name = "A"
x = 4.0
y = 2.0
z = 0.0
[output]
figure = false
"""


def vtts(*args, timeout=600):
    """Run the CLI of this tree; (exit status, stdout, stderr)."""
    p = subprocess.run([sys.executable, "-m", "vtts_jax.cli", *map(str, args)], env=ENV,
                       capture_output=True, text=True, timeout=timeout)
    return p.returncode, p.stdout, p.stderr


def no_crash(err):
    assert "Traceback" not in err and "Fatal Python error" not in err, err


def test_help_and_version_read_as_plain_text(capsys):
    import vtts_jax

    for flag in ("--version", "--help"):
        with pytest.raises(SystemExit) as exc:
            main([flag])
        assert exc.value.code == 0
    out = capsys.readouterr().out
    assert f"vtts-jax {vtts_jax.__version__}" in out
    assert "``" not in out and ":func:" not in out  # no RST markup in the help
    for command in ("run", "sweep", "forces", "mesh", "soil", "calibrate"):
        assert command in out


def test_missing_binary_and_malformed_config_files(tmp_path):
    binary = tmp_path / "forces.npz"
    binary.write_bytes(b"PK\x03\x04\x00\x00\x00\x00" + bytes(range(256)))
    bad = tmp_path / "bad.toml"
    bad.write_text("[scenario]\nspeed_kmh = = 3\n")
    for cmd in ("forces", "soil", "mesh"):
        out = "m.vtu" if cmd == "mesh" else "o"
        rc, _, err = vtts(cmd, tmp_path / "none.toml", "--out", tmp_path / out)
        assert rc == 2 and "does not exist" in err, err
        rc, _, err = vtts(cmd, binary, "--out", tmp_path / out)
        assert rc == 2 and "is not a TOML file" in err, err
        no_crash(err)
    rc, _, err = vtts("forces", bad, "--out", tmp_path / "o")
    assert rc == 2 and "is not valid TOML" in err and "line 2" in err, err
    assert not (tmp_path / "o").exists()


def test_bad_output_paths_refused_before_any_work(tmp_path):
    cfg = tmp_path / "f.toml"
    cfg.write_text(FORCES_SMALL.format(duration=1.0))
    existing = tmp_path / "existing.txt"
    existing.write_text("keep me")
    ro = "/sys/vtts-test" if os.geteuid() == 0 else str(tmp_path / "ro" / "out")
    if os.geteuid() != 0:
        (tmp_path / "ro").mkdir(mode=0o500)
    cases = [
        ("forces", existing, "is an existing file"),
        ("soil", existing, "is an existing file"),
        ("forces", existing / "sub", "is an existing file, not a folder"),
        ("forces", ro, "not writable"),
        ("soil", ro, "not writable"),
        ("mesh", tmp_path / "mesh", "has no suffix"),
        ("mesh", tmp_path / "mesh.vtk", "has suffix '.vtk'"),
        ("mesh", tmp_path, "is an existing folder"),
        ("mesh", ro + ".vtu", "not writable"),
    ]
    for cmd, out, msg in cases:
        rc, _, err = vtts(cmd, cfg, "--out", out)
        assert rc == 2 and msg in err and "--out" in err, (cmd, out, err)
        no_crash(err)
    assert existing.read_text() == "keep me"
    assert MESH_SUFFIXES == __import__("vtts_jax.soil.mesh.io", fromlist=["x"]).SUFFIXES


def test_config_errors_come_back_before_jax_is_imported(tmp_path):
    """A bad value in a soil, track or calibration table is reported by vtts soil, mesh,
    forces, run, sweep and calibrate without importing JAX (the 1.5 s that import costs is the
    whole wait otherwise)."""
    root = Path(__file__).resolve().parents[2]
    soil = (root / "configs" / "verification" / "lamb.toml").read_text()
    run = (root / "configs" / "quickstart.toml").read_text()
    (tmp_path / "soil.toml").write_text(soil.replace("element_size = 0.25", "element_size = -1.0"))
    (tmp_path / "run.toml").write_text(run.replace("poisson_ratio = 0.37", "poisson_ratio = 0.6",
                                                   1))
    assert "poisson_ratio = 0.6" in (tmp_path / "run.toml").read_text()
    (tmp_path / "track.toml").write_text(run.replace("speed_kmh = 60.0", "speed_kmh = -60.0", 1))
    forces = (root / "configs" / "forces.toml").read_text()
    (tmp_path / "forces.toml").write_text(forces.replace("n_cars = ", "n_cars = 0 #", 1))
    assert "n_cars = 0" in (tmp_path / "forces.toml").read_text()
    cal = (root / "configs" / "calibration" / "twin_small.toml").read_text()
    (tmp_path / "cal.toml").write_text(cal.replace("iterations = 80", "iterations = -3", 1))
    assert "iterations = -3" in (tmp_path / "cal.toml").read_text()
    data = ["--data", str(root / "configs" / "calibration" / "twin_small_data.csv")]
    probe = (
        "import sys; from vtts_jax.cli import main; "
        "rc = main(sys.argv[1:]); print('JAX_IMPORTED' if 'jax' in sys.modules else 'NO_JAX'); "
        "sys.exit(rc)"
    )
    for cmd, cfg, out, key in (
        ("soil", "soil.toml", "o", "mesh.element_size"),
        ("mesh", "soil.toml", "m.vtu", "mesh.element_size"),
        ("run", "run.toml", "o", "poisson_ratio"),
        ("sweep", "run.toml", "o", "poisson_ratio"),
        ("run", "track.toml", "o", "scenario.speed_kmh"),
        ("sweep", "track.toml", "o", "scenario.speed_kmh"),
        ("forces", "forces.toml", "o", "train.n_cars"),
        ("calibrate", "cal.toml", "o", "calibration.iterations"),
    ):
        extra = data if cmd == "calibrate" else []
        p = subprocess.run([sys.executable, "-c", probe, cmd, str(tmp_path / cfg), "--out",
                            str(tmp_path / out), *extra], capture_output=True, text=True,
                           timeout=120)
        assert p.returncode == 2 and key in p.stderr, (cmd, p.stderr)
        assert "NO_JAX" in p.stdout, (cmd, p.stdout, p.stderr)
    assert not (tmp_path / "o").exists()


def test_absurd_values_refused_up_front_with_the_figure(tmp_path, capsys):
    """In-process (the same code path as the program; JAX already imported here)."""
    cases = [
        ("[scenario]\nspeed_kmh = 1e6\n", "scenario.speed_kmh' = 1000000.0 is out of range: "
         "allowed (0, 200]"),
        ("[scenario]\nspeed_kmh = nan\n", "scenario.speed_kmh' must be finite"),
        ("[scenario]\ntrack_class = 7\n", "allowed integers 1..6"),
        ("[simulation]\nduration = 1e5\n", "simulation.duration' = 100000.0 is out of range: "
         "allowed (0, 600]"),
        ("[simulation]\nduration = 500.0\ndt = 4e-5\noutput_interval = 1e-3\n",
         "make 1.25e+07 time steps: allowed at most 1e+07"),
        ("[simulation]\nduration = 500.0\n", "GB of memory"),
        ("[vehicle]\ncar_body_mass = 4e7\n", "vehicle.car_body_mass' = 40000000.0 is out of "
         "range: allowed [1000, 200000]"),
    ]
    for text, msg in cases:
        cfg = tmp_path / "c.toml"
        cfg.write_text(text)
        assert main(["forces", str(cfg), "--out", str(tmp_path / "o")]) == 2
        err = capsys.readouterr().err
        assert msg in err, (text, err)
    soil = tmp_path / "s.toml"
    soil.write_text(SOIL_SMALL.format(duration=0.01).replace("element_size = 1.0",
                                                             "element_size = 0.01"))
    assert main(["soil", str(soil), "--out", str(tmp_path / "o")]) == 2
    assert "elements on the 8 x 8 x 6 m domain" in capsys.readouterr().err
    soil.write_text(SOIL_SMALL.format(duration=1e5))
    assert main(["soil", str(soil), "--out", str(tmp_path / "o")]) == 2
    assert "time.duration' = 100000.0 is out of range" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def _popen(args):
    return subprocess.Popen(
        [sys.executable, "-m", "vtts_jax.cli", *map(str, args)], env=ENV,
        stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )


def _reader(stream, buf):
    def run():
        for chunk in iter(lambda: os.read(stream.fileno(), 4096), b""):
            buf.append(chunk.decode(errors="replace"))

    t = threading.Thread(target=run, daemon=True)
    t.start()
    return t


def _previous_run(out):
    """A complete earlier run in ``out`` (a run folder with one result file)."""
    out.mkdir()
    (out / "forces.npz").write_text("earlier result")
    (out / STATUS_FILE).write_text(json.dumps({"status": "complete"}))


def _interrupt(args, out, ready):
    """Start the CLI, wait until ``ready(stderr_so_far)``, send SIGINT; (rc, stderr)."""
    p = _popen(args)
    err: list[str] = []
    threads = [_reader(p.stderr, err), _reader(p.stdout, [])]
    while not ready("".join(err)):
        assert p.poll() is None, "".join(err)
        time.sleep(0.05)
    p.send_signal(signal.SIGINT)
    rc = p.wait()
    for t in threads:
        t.join(timeout=10)
    return rc, "".join(err)


def _staged(out):
    return lambda err: any((p / "config.resolved.json").exists()
                           for p in out.parent.glob(f".{out.name}.staging-*"))


def _check_interrupted(rc, err, out):
    assert rc == 130, err
    no_crash(err)
    assert "interrupted" in err
    # the earlier complete run is untouched; the interrupted run's files are beside it
    assert sorted(p.name for p in out.iterdir()) == ["forces.npz", STATUS_FILE]
    assert (out / "forces.npz").read_text() == "earlier result"
    partial = out.with_name(out.name + ".partial")
    assert (partial / "config.resolved.json").exists()
    assert json.loads((partial / STATUS_FILE).read_text())["status"] == "partial"
    assert not list(out.parent.glob(f".{out.name}.staging-*"))
    return partial


def test_forces_rerun_interrupted_during_compilation_keeps_the_complete_run(tmp_path):
    """A complete run (coarse dt: one-line note, final line), then a rerun into the same folder
    interrupted while JAX compiles: exit 130, no crash, the first run untouched."""
    cfg = tmp_path / "f.toml"
    cfg.write_text(FORCES_SMALL.format(duration=0.4) + "dt = 0.01\noutput_interval = 0.01\n")
    out = tmp_path / "o"
    rc, stdout, err = vtts("forces", cfg, "--out", out)
    assert rc == 0, err
    notes = [ln for ln in err.splitlines() if "note:" in ln]
    assert len(notes) == 1 and "20x the converged Newmark step 0.0005 s" in notes[0], err
    assert "UserWarning" not in err and "warnings.warn" not in err
    assert f"vtts forces: wrote {out}" in stdout  # the final line
    first = {p.name: p.read_bytes() for p in out.iterdir()}
    assert {"forces.npz", "summary.json", "config.resolved.json", STATUS_FILE} <= set(first)
    cfg.write_text(FORCES_SMALL.format(duration=2.0))
    # config.resolved.json is staged right before the run's first jit compiles
    rc, err = _interrupt(["forces", cfg, "--out", out], out, _staged(out))
    assert rc == 130, err
    no_crash(err)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == first
    partial = out.with_name("o.partial")
    assert sorted(p.name for p in partial.iterdir()) == ["config.resolved.json", STATUS_FILE]


def test_forces_ctrl_c_during_stepping(tmp_path):
    cfg = tmp_path / "f.toml"
    cfg.write_text(FORCES_SMALL.format(duration=10.0))
    out = tmp_path / "o"
    _previous_run(out)
    rc, err = _interrupt(["forces", cfg, "--out", out], out,
                         lambda e: "vtts forces: " in e and "%)" in e)
    assert "100.0%" not in err  # stopped while stepping
    _check_interrupted(rc, err, out)


def test_soil_ctrl_c_during_compilation(tmp_path):
    cfg = tmp_path / "s.toml"
    cfg.write_text(SOIL_SMALL.format(duration=0.05))
    out = tmp_path / "o"
    _previous_run(out)
    rc, err = _interrupt(["soil", cfg, "--out", out], out, _staged(out))
    _check_interrupted(rc, err, out)


@pytest.mark.slow
def test_soil_ctrl_c_during_stepping_keeps_the_streamed_receivers(tmp_path):
    cfg = tmp_path / "s.toml"
    cfg.write_text(SOIL_SMALL.format(duration=2.0))
    out = tmp_path / "o"
    _previous_run(out)
    rc, err = _interrupt(["soil", cfg, "--out", out], out,
                         lambda e: "vtts soil: " in e and "%)" in e)
    partial = _check_interrupted(rc, err, out)
    import numpy as np

    rec = np.load(partial / "receivers.npz")
    assert not rec["complete"] and 0 < rec["steps_done"] < rec["n_steps"]


@pytest.mark.slow
def test_ctrl_c_at_any_moment_never_crashes(tmp_path):
    """SIGINT 0.5 .. 12 s into `vtts forces` (imports, build, compilation, stepping)."""
    cfg = tmp_path / "f.toml"
    cfg.write_text(FORCES_SMALL.format(duration=10.0))
    for k, delay in enumerate((0.5, 1.5, 3.0, 5.0, 8.0, 12.0)):
        out = tmp_path / f"o{k}"
        p = _popen(["forces", cfg, "--out", out])
        time.sleep(delay)
        p.send_signal(signal.SIGINT)
        _, err = p.communicate()
        err = err.decode()
        assert p.returncode in (130, 0), (delay, err)
        no_crash(err)
