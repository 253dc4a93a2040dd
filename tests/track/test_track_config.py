"""Config validation (bad input refused before anything compiles) and the CLI output files."""

import json

import numpy as np
import pytest

from vtts_jax.cli import main as vtts_main
from vtts_jax.config import ConfigError
from vtts_jax.track import config as tc
from vtts_jax.track.factory import build_model

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


@pytest.mark.parametrize(
    "user, key",
    [
        ({"vehicle": {"car_body_mass": 0.0}}, "vehicle.car_body_mass"),
        ({"vehicle": {"wheelset_mass": -1.0}}, "vehicle.wheelset_mass"),
        ({"vehicle": {"primary_stiffness": 0}}, "vehicle.primary_stiffness"),
        ({"vehicle": {"secondary_damping": -5.0}}, "vehicle.secondary_damping"),
        ({"track": {"fastener_stiffness": -1.0}}, "track.fastener_stiffness"),
        ({"track": {"fastener_spacing": 0.0}}, "track.fastener_spacing"),
        ({"track": {"density": 0.0}}, "track.density"),
        ({"scenario": {"speed_kmh": 0.0}}, "scenario.speed_kmh"),
        ({"scenario": {"speed_kmh": -60.0}}, "scenario.speed_kmh"),
        ({"scenario": {"track_class": 0}}, "scenario.track_class"),
        ({"scenario": {"track_class": 7}}, "scenario.track_class"),
        ({"scenario": {"track_class": 2.5}}, "scenario.track_class"),
        ({"irregularity": {"wavelength_min": 60.0}}, "irregularity.wavelength_min"),
        ({"simulation": {"dt": 0.0}}, "simulation.dt"),
        ({"simulation": {"dt": 3e-4}}, "simulation.output_interval"),
        ({"simulation": {"method": "euler"}}, "simulation.method"),
        ({"contact": {"model": "spring"}}, "contact.model"),
        ({"train": {"n_cars": 0}}, "train.n_cars"),
    ],
)
def test_bad_values_name_the_key_and_range(user, key):
    with pytest.raises(ConfigError) as exc:
        tc.resolve(user)
    msg = str(exc.value)
    assert key in msg
    assert "range" in msg or "choose one of" in msg or "multiple" in msg or "integer" in msg


def test_unknown_key_lists_allowed_keys():
    with pytest.raises(ConfigError) as exc:
        tc.resolve({"vehicle": {"car_mass": 1.0}})
    msg = str(exc.value)
    assert "vehicle.car_mass" in msg and "car_body_mass" in msg and "primary_stiffness" in msg
    with pytest.raises(ConfigError, match="allowed keys are"):
        tc.resolve({"vehicles": {}})


def test_band_out_of_order():
    with pytest.raises(ConfigError, match="irregularity.wavelength_min"):
        tc.resolve({"irregularity": {"wavelength_min": 10.0, "wavelength_max": 5.0}})


def test_dt_above_explicit_stability_limit():
    cfg = tc.resolve({"train": {"n_cars": 1}, "simulation": {
        "method": "zhai", "dt": 5e-4, "duration": 1.0, "stats_start": 0.2}})
    with pytest.raises(ConfigError) as exc:
        build_model(cfg)
    assert "simulation.dt" in str(exc.value) and "stability" in str(exc.value)
    # below the limit it builds
    cfg = tc.resolve({"train": {"n_cars": 1}, "simulation": {
        "method": "zhai", "dt": 5e-5, "duration": 1.0, "stats_start": 0.2}})
    build_model(cfg)


def test_zhai_refuses_consistent_mass():
    with pytest.raises(ConfigError, match="simulation.rail_mass"):
        tc.resolve({"simulation": {"method": "zhai", "rail_mass": "consistent", "dt": 5e-5}})


def test_cli_writes_all_files(tmp_path):
    cfgfile = tmp_path / "f.toml"
    cfgfile.write_text(
        "[scenario]\nspeed_kmh = 50.0\ntrack_class = 3\nseed = 2\n"
        "[train]\nn_cars = 1\n"
        "[simulation]\nduration = 0.5\nstats_start = 0.1\nmargin = 20.0\n"
    )
    out = tmp_path / "out"
    assert vtts_main(["forces", str(cfgfile), "--out", str(out)]) == 0
    d = np.load(out / "forces.npz")
    assert set(d.files) == {"t", "wheel_force", "fastener_force", "support_x",
                            "irregularity_x", "irregularity_z"}
    assert d["wheel_force"].shape == (4, d["t"].shape[0])
    assert d["fastener_force"].shape == (d["support_x"].shape[0], d["t"].shape[0])
    assert d["irregularity_x"].shape == d["irregularity_z"].shape
    assert d["t"][1] - d["t"][0] == pytest.approx(1e-3)
    summ = json.loads((out / "summary.json").read_text())
    assert summ["static_wheel_load_N"] == pytest.approx(64667.5, abs=0.5)
    assert len(summ["wheels"]) == 4
    for w in summ["wheels"]:
        assert set(w) >= {"max_N", "min_N", "mean_N", "std_N"}
        assert w["min_N"] < w["mean_N"] < w["max_N"]
    res = json.loads((out / "config.resolved.json").read_text())
    assert res["vehicle"]["car_body_mass"] == 39540.0
    assert res["simulation"]["rail_mass"] == "consistent"
    assert res["derived"]["contact_stiffness_linear"] > 1e9
    assert (out / "wheel_force.png").stat().st_size > 10_000


def test_cli_bad_config_exits_2(tmp_path, capsys):
    cfgfile = tmp_path / "bad.toml"
    cfgfile.write_text("[scenario]\ntrack_class = 9\n")
    assert vtts_main(["forces", str(cfgfile), "--out", str(tmp_path / "o")]) == 2
    assert "scenario.track_class" in capsys.readouterr().err


def test_defaults_are_the_tables():
    """DEFAULTS (and so the pytrees' defaults) are the typed tables' defaults, written once."""
    from vtts_jax.track.params import Settings, TrackParams, VehicleParams

    assert [t.TABLE for t in tc.TABLES] == list(tc.DEFAULTS)
    for table in tc.TABLES:
        assert tc.DEFAULTS[table.TABLE] == table.defaults() == table().resolved()
        assert tc.parse_tables()[table.TABLE] == table()
    # the pytrees hold the resolved defaults ("auto" and max_speed_kmh = 0 filled in)
    cfg = tc.resolve()
    assert VehicleParams().car_body_mass == cfg["vehicle"]["car_body_mass"]
    assert TrackParams().elements_per_span == cfg["track"]["elements_per_span"]
    s = Settings()
    assert s.rail_mass == cfg["simulation"]["rail_mass"] == "consistent"
    assert s.max_speed == cfg["scenario"]["speed_kmh"] / 3.6
    assert (s.dt, s.n_cars, s.contact) == (cfg["simulation"]["dt"], cfg["train"]["n_cars"],
                                           cfg["contact"]["model"])


@pytest.mark.parametrize(
    "table, key, value, allowed",
    [
        ("scenario", "speed_kmh", 250.0, "(0, 200]"),
        ("scenario", "track_class", 0, "1..6"),
        ("train", "n_cars", 101, "1..100"),
        ("train", "n_cars", 0, "1..100"),
        ("vehicle", "car_body_mass", 0.0, "[1000, 200000]"),
        ("vehicle", "wheel_radius", 1.0, "[0.2, 0.75]"),
        ("track", "fastener_spacing", 5.0, "[0.1, 2]"),
        ("track", "elements_per_span", 17, "1..16"),
        ("contact", "model", "spring", "linear, hertz"),
        ("irregularity", "k", -1.0, "> 0"),
        ("irregularity", "wavelength_max", 0.0, "> 0"),
        ("simulation", "duration", 700.0, "(0, 600]"),
        ("simulation", "gravity", 0.5, "[1, 20]"),
        ("simulation", "inverse_tolerance", 0.1, "(0, 0.001]"),
        ("simulation", "stats_start", 10.0, "[0, 10)"),
    ],
)
def test_table_out_of_range_names_key_value_and_range(table, key, value, allowed):
    with pytest.raises(ConfigError) as exc:
        tc.resolve({table: {key: value}})
    msg = str(exc.value)
    assert f"'{table}.{key}' = {value!r}" in msg and allowed in msg
    # the typed table alone refuses it with the same message
    cls = {t.TABLE: t for t in tc.TABLES}[table]
    with pytest.raises(ConfigError, match="range|choose one of"):
        cls.parse({key: value})


def test_ranges_are_the_tables_bounds():
    assert tc.RANGES["scenario.speed_kmh"] == (0.0, tc.MAX_SPEED_KMH)
    assert tc.RANGES["vehicle.car_body_mass"] == (1e3, 2e5)
    assert tc.RANGES["simulation.duration"] == (0.0, tc.MAX_DURATION)
    opts = tc.VehicleTable.options()
    assert all(f"vehicle.{k}" in tc.RANGES for k in opts)
    assert opts["car_body_mass"].unit == "kg"
