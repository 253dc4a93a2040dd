"""The typed entries of the soil config's arrays of tables: [[layers]], [materials.<name>],
[[loads.point]], [[loads.moving]], [[receivers]] / [receivers]. An out-of-range value is a
ConfigError naming the dotted key (with the entry's index), the value and the allowed range."""

import math
import re

import pytest

from vtts_jax.config import ConfigError
from vtts_jax.config_schema import ConfigTable, option, required
from vtts_jax.soil.fem.material_params import PAPER_MATERIALS
from vtts_jax.soil.mesh.tables import (
    LayerTable,
    MaterialEntryTable,
    parse_layers,
    parse_material,
)
from vtts_jax.soil.run_config import (
    MovingLoadTable,
    PointLoadTable,
    ReceiverLineTable,
    RickerTable,
    parse_run,
)

PAPER = [{"top": 0.0, "bottom": 8.0, "material": "soil_0_8m"},
         {"top": 8.0, "bottom": 70.0, "material": "soil_36_70m"}]


def _raises(fn, *parts):
    with pytest.raises(ConfigError) as info:
        fn()
    msg = str(info.value)
    for p in parts:
        assert p in msg, (p, msg)
    return msg


def test_required_keys_and_outside_bounds():
    from dataclasses import dataclass

    @dataclass(frozen=True)
    class T(ConfigTable):
        a: float = required(lo=0.0, hi="cap", missing="a number in m")
        n: int | None = option(None, kind=int, lo=1, hi=3)

    assert T.defaults() == {"n": None}
    assert T.parse({"a": 2}, "t[0]", bounds={"cap": 5.0}) == T(a=2.0, n=None)
    _raises(lambda: T.parse({}, "t[1]", bounds={"cap": 5.0}),
            "'t[1].a' is missing (a number in m)")
    _raises(lambda: T.parse({"a": 6.0}, "t[1]", bounds={"cap": 5.0}),
            "'t[1].a' = 6.0", "allowed [0, 5]")
    _raises(lambda: T.parse({"a": 1.0, "n": 2.0}, "t", bounds={"cap": 5.0}),
            "'t.n' must be an integer in [1, 3]")


@pytest.mark.parametrize(
    "i, key, value, allowed",
    [
        (1, "top", -1.0, "allowed [0, 70]"),
        (1, "bottom", 80.0, "allowed (8, 70]"),
        (1, "bottom", 8.0, "allowed (8, 70]"),
        (0, "top", 75.0, "allowed [0, 70]"),
    ],
)
def test_layer_value_out_of_range_names_its_key(i, key, value, allowed):
    layers = [dict(layer) for layer in PAPER]
    layers[i][key] = value
    _raises(lambda: parse_layers(layers, 70.0), f"'layers[{i}].{key}' = {value!r}", allowed)


def test_layers_parse_to_contiguous_tuples():
    layers = parse_layers([{"top": 0, "bottom": 8, "material": "a"},
                           {"top": 8.0 + 1e-12, "bottom": 70.0 - 1e-12, "material": "b"}], 70.0)
    assert layers == ((0.0, 8.0, "a"), (8.0, 70.0, "b"))
    assert all(type(v) is float for t, b, _ in layers for v in (t, b))
    _raises(lambda: parse_layers(PAPER[:1], 70.0), "'layers[0].bottom' = 8.0",
            "must end at domain.depth = 70 m")
    _raises(lambda: parse_layers([{"top": 0.0, "material": "a"}], 70.0),
            "'layers[0].bottom' is missing (keys: top, bottom, material")
    _raises(lambda: parse_layers([{**PAPER[0], "bottom": 70.0, "material": 3}], 70.0),
            "'layers[0].material' must be a string")
    _raises(lambda: LayerTable.parse({"top": 0.0}, "layers[4]", bounds={"depth": 1.0}),
            "'layers[4].bottom' is missing")


@pytest.mark.parametrize(
    "props, key, allowed",
    [
        ({"density": -1.0}, "density", "must be > 0"),
        ({"youngs_modulus": 0.0}, "youngs_modulus", "must be > 0"),
        ({"poisson_ratio": 0.5}, "poisson_ratio", "allowed [0, 0.5)"),
        ({"damping_ratio": 1.0}, "damping_ratio", "allowed [0, 1)"),
        ({"p_wave_speed": 250.0, "shear_wave_speed": 200.0}, "p_wave_speed",
         "allowed [282.843, inf)"),  # sqrt(2) Cs: nu >= 0
        ({"p_wave_speed": 500.0, "shear_wave_speed": -1.0}, "shear_wave_speed", "must be > 0"),
    ],
)
def test_material_value_out_of_range_names_its_key(props, key, allowed):
    _raises(lambda: parse_material("soil_0_8m", props),
            f"'materials.soil_0_8m.{key}' = {props[key]!r}", allowed)


def test_materials_keep_the_paper_defaults_and_their_four_properties():
    assert parse_material("lining", {}) == PAPER_MATERIALS["lining"]
    m = parse_material("soil_0_8m", {"p_wave_speed": 500.0, "shear_wave_speed": 200.0})
    assert list(m) == ["density", "youngs_modulus", "poisson_ratio", "damping_ratio"]
    assert m["density"] == PAPER_MATERIALS["soil_0_8m"]["density"]
    nu = (500.0**2 - 2 * 200.0**2) / (2 * (500.0**2 - 200.0**2))
    assert m["poisson_ratio"] == pytest.approx(nu)
    assert MaterialEntryTable.of("clay", {"density": 1, "youngs_modulus": 2, "poisson_ratio": 0,
                                          "damping_ratio": 0}).properties()["density"] == 1.0
    _raises(lambda: parse_material("clay", {"density": 1800.0}),
            "'materials.clay.youngs_modulus' is missing")
    _raises(lambda: parse_material("clay", 3), "'materials.clay' must be a table")


@pytest.mark.parametrize(
    "load, key, allowed",
    [
        ({"amplitude": 2e9}, "amplitude", "allowed [-1e+09, 1e+09]"),
        ({"f0": 0.0}, "f0", "allowed (0, 1000]"),
        ({"t0": -1.0}, "t0", "allowed [0, 600]"),
        ({"f0": 1e-3}, "t0", "allowed [0, 600]"),  # the default t0 = 1.5 / f0 is checked too
        ({"time_function": "smoothed_step", "rise_time": 0.0}, "rise_time", "allowed (0, 600]"),
    ],
)
def test_point_load_value_out_of_range_names_its_key(load, key, allowed):
    ok = {"position": [0.0, 0.0, 0.0]}
    cfg = {"loads": {"point": [ok, {**ok, **load}]}}
    _raises(lambda: parse_run(cfg), f"'loads.point[1].{key}' = ", allowed)


def test_load_entries_keep_their_dicts():
    run = parse_run({"loads": {
        "point": [{"position": [1, 2, 3], "f0": 10}],
        "moving": [{"x0": 0, "y": 1, "z": -1, "speed_kmh": 72, "time_function": "sampled",
                    "times": [0, 1], "values": [2, 3]}]}})
    assert run["loads"]["point"] == [{"position": [1.0, 2.0, 3.0], "component": "z",
                                      "time_function": "ricker", "amplitude": -1e4, "f0": 10.0,
                                      "t0": 0.15}]
    m = run["loads"]["moving"][0]
    assert list(m) == ["x0", "y", "z", "speed", "component", "time_function", "times", "values",
                       "amplitude"]
    assert m["speed"] == pytest.approx(20.0) and m["times"] == [0.0, 1.0]
    assert RickerTable.parse({"f0": 20.0}, "loads.point[0]").t0 == pytest.approx(0.075)
    assert PointLoadTable.defaults() == {"component": "z", "time_function": "ricker"}


@pytest.mark.parametrize(
    "load, match",
    [
        ({"speed": 600.0}, r"'loads.moving\[0\].speed' = 600.0 .*allowed \[-500, 500\]"),
        ({"speed_kmh": -2000}, r"'loads.moving\[0\].speed_kmh' = -2000 .*\[-1800, 1800\]"),
        ({"speed": 1.0, "component": "w"}, r"'loads.moving\[0\].component' = 'w'.*x, y, z"),
        ({}, r"exactly one of 'loads.moving\[0\].speed'"),
    ],
)
def test_moving_load_value_out_of_range_names_its_key(load, match):
    cfg = {"loads": {"moving": [{"x0": 0.0, "y": 0.0, "z": 0.0, **load}]}}
    with pytest.raises(ConfigError, match=match):
        parse_run(cfg)
    with pytest.raises(ConfigError, match="'loads.moving.y' is missing"):
        MovingLoadTable.parse({"x0": 0.0, "z": 0.0, "speed": 1.0})


@pytest.mark.parametrize(
    "receivers, match",
    [
        ([{"x": 0, "y": 0, "z": 0}, {"x": math.inf, "y": 0, "z": 0}],
         r"'receivers\[1\].x' must be finite"),
        ([{"x": 0, "y": 0}], r"'receivers\[0\].z' is missing \(a number in m\)"),
        ({"start": [0, 0, 0], "stop": [0, 1, 0], "n": 0},
         r"'receivers.n' = 0 is out of range: allowed integers 1..100000"),
        ({"start": [0, 0, 0], "stop": [0, 1, 0], "n": 2.5},
         r"'receivers.n' must be an integer in \[1, 100000\]"),
        ({"points": [[0, 0, 0], [1, 2]]}, r"'receivers.points\[1\]' must be a list \[x, y, z\]"),
        ({"stop": [0, 1, 0], "n": 3}, r"'receivers.start' is missing"),
    ],
)
def test_receiver_value_out_of_range_names_its_key(receivers, match):
    with pytest.raises(ConfigError, match=match):
        parse_run({"receivers": receivers})


def test_receivers_keep_their_names_and_keys():
    recs = parse_run({"receivers": [{"x": 1, "y": 2, "z": 0}, {"name": 7, "x": 0, "y": 0,
                                                                "z": 0}]})["receivers"]
    assert recs == [{"name": "r0", "x": 1.0, "y": 2.0, "z": 0.0, "key": "receivers[0] ('r0')"},
                    {"name": "7", "x": 0.0, "y": 0.0, "z": 0.0, "key": "receivers[1] ('7')"}]
    line = ReceiverLineTable.parse({"start": [0, 0, 0], "stop": [0, 2, 0], "n": 3,
                                    "points": [[1, 1, 1]]}).receivers()
    assert [r["name"] for r in line] == ["r0", "r1", "r2", "p0"]
    assert line[1]["y"] == pytest.approx(1.0) and line[3]["key"] == "receivers.points[0]"
    assert re.search("unique", _raises(lambda: parse_run(
        {"receivers": [{"name": "a", "x": 0, "y": 0, "z": 0}] * 2})))
