"""vtts calibrate's input checks (no model is built or compiled here): the data file, the
[calibration] table, the bounded transforms, the TOML writer."""

import copy
import tomllib
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

from vtts_jax.calibrate.cli import check_setup, parse_calibration
from vtts_jax.calibrate.data import COLUMNS, FRFData, read_frf_csv, write_frf_csv
from vtts_jax.calibrate.frf import spectrum
from vtts_jax.calibrate.misfit import Misfit
from vtts_jax.calibrate.tomlw import dumps
from vtts_jax.calibrate.transforms import CP_MARGIN, Transform, parse_parameters
from vtts_jax.cli import main
from vtts_jax.config import ConfigError, load_toml

ROOT = Path(__file__).resolve().parents[2]
CFG = ROOT / "configs" / "calibration" / "mfs_benchmark.toml"
DATA = Path("/work/shared/benchmark/mfs_case_frf.csv")
if not DATA.exists():
    DATA = ROOT.parent / "shared" / "benchmark" / "mfs_case_frf.csv"


def _data(tmp_path):
    d = FRFData(np.arange(1.0, 41.0), ["A", "B"], np.array([0.0, 10.0]),
                np.ones((2, 40)) * (1e-10 - 2e-11j))
    p = tmp_path / "d.csv"
    write_frf_csv(p, d)
    return p


def test_frf_csv_roundtrip_and_the_benchmark_file(tmp_path):
    p = _data(tmp_path)
    d = read_frf_csv(p)
    assert d.points == ["A", "B"] and d.freqs[0] == 1.0 and d.h.shape == (2, 40)
    np.testing.assert_allclose(d.h, 1e-10 - 2e-11j, rtol=1e-5)
    if DATA.exists():
        b = read_frf_csv(DATA)
        assert b.points == ["A", "B"] and b.freqs.tolist() == list(range(1, 41))
        assert b.y.tolist() == [0.0, 10.0]


def test_bad_data_files_name_the_column(tmp_path):
    p = tmp_path / "bad.csv"
    p.write_text("f_Hz,point,y_m,re,im,abs\n1,A,0,1,1,1\n")
    with pytest.raises(ConfigError, match="unknown column 're'"):
        read_frf_csv(p)
    p.write_text(",".join(COLUMNS) + "\n1,A,0,x,1,1\n")
    with pytest.raises(ConfigError, match="'re_uz_m_per_N' = 'x'"):
        read_frf_csv(p)
    p.write_text(",".join(COLUMNS) + "\n-1,A,0,1,1,1\n")
    with pytest.raises(ConfigError, match="'f_Hz' = -1 is out of range"):
        read_frf_csv(p)


def test_config_errors_before_anything_is_built(tmp_path):
    cfg = load_toml(CFG)
    data = read_frf_csv(_data(tmp_path))

    def check(mod, match):
        c = copy.deepcopy(cfg)
        mod(c)
        with pytest.raises(ConfigError, match=match):
            check_setup(c, parse_calibration(c), data, CFG.parent)

    def band(c):
        c["calibration"]["band"] = [2.0, 40.0]
    check(band, r"'calibration.band' = \[2, 40\] Hz is outside the model's band: allowed "
                r"\[4, 40\]")

    def start(c):
        c["calibration"]["parameters"][0]["start"] = 400.0
    check(start, r"parameters\[0\].start' = 400.0 is out of range: allowed \(150, 350\)")

    def material(c):
        c["calibration"]["parameters"][0]["material"] = "clay"
    check(material, "'clay' is not a material of the model")

    def kind(c):
        c["calibration"]["parameters"][0]["name"] = "E"
    check(kind, "'E' is not a parameter of the model; choose one of: cs, cp, nu, rho, xi")

    def cp_upper(c):
        c["calibration"]["parameters"][1]["upper"] = 450.0
    check(cp_upper, r"parameters\[1\].upper' = 450 is out of range")

    def point(c):
        c["receivers"][1]["name"] = "C"
    check(point, "data column 'point' = 'B' is not a receiver of the model")

    c = copy.deepcopy(cfg)
    c["calibration"]["optimiser"] = "sgd"
    with pytest.raises(ConfigError, match="'calibration.optimiser' = 'sgd'"):
        parse_calibration(c)


def test_cli_exit_status_2_on_bad_input(tmp_path, capsys):
    p = tmp_path / "bad.csv"
    p.write_text("freq,point\n")
    assert main(["calibrate", str(CFG), "--data", str(p), "--out", str(tmp_path / "o")]) == 2
    assert "unknown column 'freq'" in capsys.readouterr().err


def test_bounded_transform_keeps_cp_above_sqrt2_cs():
    params = parse_parameters(
        [dict(material="s", name="cs", lower=150.0, upper=350.0, start=200.0),
         dict(material="s", name="cp", lower=300.0, upper=700.0, start=400.0),
         dict(material="s", name="xi", lower=0.0, upper=0.1, start=0.02)], ["s"])
    t = Transform(params)
    z0 = t.start()
    np.testing.assert_allclose(np.asarray(t.to_physical(jnp.asarray(z0))),
                               [200.0, 400.0, 0.02], rtol=1e-5)
    rng = np.random.default_rng(1)
    for z in rng.normal(0, 8, (30, 3)):
        th = np.asarray(t.to_physical(jnp.asarray(z)))
        assert 150 <= th[0] <= 350 and th[1] <= 700 and 0 <= th[2] <= 0.1
        assert th[1] >= CP_MARGIN * th[0] * (1 - 1e-6)
    assert t.corner() == {"s": {"cs": 350.0, "cp": 700.0, "xi": 0.1}}


def test_dft_matches_numpy_rfft_and_log_misfit_is_zero_on_the_data():
    x = np.random.default_rng(0).standard_normal(64)
    dt = 0.01
    f = np.fft.rfftfreq(64, dt)[1:5]
    np.testing.assert_allclose(spectrum(x, dt, f), np.fft.rfft(x)[1:5] * dt, rtol=1e-10)
    d = np.array([[1e-10 + 2e-11j, -3e-11 + 1e-12j]])
    m = Misfit(d, np.ones(d.shape))
    assert float(m.loss(jnp.asarray(d.real), jnp.asarray(d.imag))) == pytest.approx(0, abs=1e-12)


def test_toml_writer_roundtrip():
    cfg = load_toml(CFG)
    assert tomllib.loads(dumps(cfg)) == cfg


def test_lbfgs_step_compiles_once_and_minimises_a_quadratic(tmp_path):
    """The optimiser's jitted step keeps one compiled program across iterations (its state's
    leaf types do not change) and L-BFGS reaches the minimum of a quadratic; the state file
    resumes where it stopped."""
    import jax.numpy as jnp

    from vtts_jax.calibrate.optimise import Optimiser, _make, _strong, minimise

    scale = jnp.array([1.0, 10.0, 100.0])

    def loss(z):
        return jnp.sum(scale * (z - 1.0) ** 2)

    opt = Optimiser(method="lbfgs", iterations=30, tol=0.0, gtol=1e-6)
    tx, step = _make(opt, loss)
    z = jnp.zeros(3, jnp.float32)
    state = _strong(tx.init(z))
    for _ in range(3):
        z, state, _, _ = step(z, state)
    assert step._cache_size() == 1
    res = minimise(loss, np.zeros(3), opt, state_path=tmp_path / "state.npz")
    np.testing.assert_allclose(res.z, 1.0, atol=1e-4)
    # the state file holds the iterate after the last finished iteration: a resumed run keeps
    # the history and evaluates from there (one more entry, at the optimum)
    again = minimise(loss, np.zeros(3), opt, state_path=tmp_path / "state.npz", resume=True)
    assert again.iterations == res.iterations + 1
    assert [h["loss"] for h in again.history[:res.iterations]] == pytest.approx(
        [h["loss"] for h in res.history])
    np.testing.assert_allclose(again.z, 1.0, atol=1e-4)


@pytest.mark.parametrize("name", sorted(p.name for p in (ROOT / "configs" / "calibration")
                                        .glob("*.toml")))
def test_every_shipped_calibration_config_passes_the_input_checks(name, tmp_path):
    path = ROOT / "configs" / "calibration" / name
    cfg = load_toml(path)
    data = read_frf_csv(DATA) if "mfs" in name and DATA.exists() else None
    if data is None:
        data = read_frf_csv(_data(tmp_path))
    check_setup(cfg, parse_calibration(cfg), data, path.parent)


def test_constant_q_benchmark_box_is_the_rayleigh_one_but_for_its_damping():
    cq = load_toml(ROOT / "configs" / "calibration" / "mfs_benchmark_70m_cq.toml")
    ray = load_toml(ROOT / "configs" / "calibration" / "mfs_benchmark_70m.toml")
    assert cq["solver"].pop("damping") == "constant_q"
    assert cq["solver"].pop("constant_q_reference_hz") == pytest.approx(14.14)
    assert cq == ray
