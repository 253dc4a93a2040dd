import json

import numpy as np
import pytest

from vtts_jax.config import (
    ConfigError,
    check_keys,
    load_toml,
    merge_defaults,
    require_int_range,
    require_positive,
    require_range,
)
from vtts_jax.io import write_json, write_npz


def test_merge_defaults_fills_and_refuses_unknown():
    defaults = {"a": 1.0, "sub": {"b": 2, "c": 3}}
    out = merge_defaults({"sub": {"b": 5}}, defaults)
    assert out == {"a": 1.0, "sub": {"b": 5, "c": 3}}
    with pytest.raises(ConfigError, match=r"sub\.zz.*allowed keys are: b, c"):
        merge_defaults({"sub": {"zz": 1}}, defaults)


def test_range_messages_name_key_value_and_range():
    with pytest.raises(ConfigError, match=r"'m' = -1 .*> 0"):
        require_positive("m", -1)
    with pytest.raises(ConfigError, match=r"'nu' = 0.5 .*\[0, 0.5\)"):
        require_range("nu", 0.5, 0.0, 0.5, hi_open=True)
    with pytest.raises(ConfigError, match=r"1\.\.6"):
        require_int_range("track_class", 7, 1, 6)
    with pytest.raises(ConfigError, match="must be a number"):
        require_positive("m", "heavy")
    check_keys({"a": 1}, ["a", "b"])


def test_load_toml_errors(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        load_toml(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("a = [")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_toml(bad)


def test_atomic_writers_leave_no_temp_files(tmp_path):
    write_json(tmp_path / "s.json", {"x": np.arange(3), "y": np.float32(1.5)})
    write_npz(tmp_path / "a.npz", t=np.linspace(0, 1, 5))
    assert json.loads((tmp_path / "s.json").read_text()) == {"x": [0, 1, 2], "y": 1.5}
    assert np.load(tmp_path / "a.npz")["t"].shape == (5,)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.npz", "s.json"]


def test_atomic_writer_uses_umask_permissions(tmp_path):
    import os

    mask = os.umask(0o022)
    try:
        p = write_json(tmp_path / "p.json", {"a": 1})
    finally:
        os.umask(mask)
    assert (p.stat().st_mode & 0o777) == 0o644


def test_the_passage_solver_table_fixes_the_bottom_by_default():
    from vtts_jax.soil.run_config import PassageSolverTable, SolverTable, parse_run

    assert SolverTable.parse({}).fixed_bottom is False
    assert parse_run({}, PassageSolverTable)["solver"].fixed_bottom is True
    assert parse_run({"solver": {"fixed_bottom": False}}, PassageSolverTable)[
        "solver"].fixed_bottom is False
    with pytest.raises(ConfigError, match="solver.fixed_bottom"):
        parse_run({"solver": {"fixed_bottom": "yes"}}, PassageSolverTable)
