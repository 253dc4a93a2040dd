"""Output paths, run folders and config files (vtts_jax.io, vtts_jax.config): no JAX needed."""

import json
import os

import pytest

from vtts_jax.config import ConfigError, load_toml
from vtts_jax.io import (
    STATUS_FILE,
    check_output_dir,
    check_output_file,
    is_run_folder,
    run_folder,
)


def unwritable(tmp_path):
    """A folder that cannot be written, also for root (who ignores permission bits)."""
    if os.geteuid() == 0:
        return "/sys/vtts-test-unwritable"  # sysfs refuses new entries even to root
    d = tmp_path / "ro"
    d.mkdir()
    d.chmod(0o500)
    return str(d / "out")


def test_check_output_dir_refuses_files_unwritable_and_foreign_folders(tmp_path):
    f = tmp_path / "file.txt"
    f.write_text("x")
    with pytest.raises(ConfigError, match=r"--out .*file.txt.* is an existing file"):
        check_output_dir(f)
    with pytest.raises(ConfigError, match=r"--out .*file.txt/sub.*is an existing file, not a"):
        check_output_dir(f / "sub")
    with pytest.raises(ConfigError, match=r"--out .*not writable"):
        check_output_dir(unwritable(tmp_path))
    foreign = tmp_path / "docs"
    foreign.mkdir()
    (foreign / "thesis.tex").write_text("x")
    with pytest.raises(ConfigError, match="folder of other files"):
        check_output_dir(foreign)
    with pytest.raises(ConfigError, match="--out is empty"):
        check_output_dir("")
    assert check_output_dir(tmp_path / "new" / "deeper") == tmp_path / "new" / "deeper"
    assert not (tmp_path / "new").exists()  # nothing created by the check


def test_check_output_file_suffix_folder_and_location(tmp_path):
    sfx = (".vtu", ".xdmf")
    with pytest.raises(ConfigError, match=r"has no suffix: .* \.vtu, \.xdmf"):
        check_output_file(tmp_path / "mesh", suffixes=sfx)
    with pytest.raises(ConfigError, match=r"has suffix '\.txt'"):
        check_output_file(tmp_path / "mesh.txt", suffixes=sfx)
    (tmp_path / "d.vtu").mkdir()
    with pytest.raises(ConfigError, match="is an existing folder"):
        check_output_file(tmp_path / "d.vtu", suffixes=sfx)
    with pytest.raises(ConfigError, match="not writable"):
        check_output_file(unwritable(tmp_path) + ".vtu", suffixes=sfx)
    assert check_output_file(tmp_path / "m.XDMF", suffixes=sfx).name == "m.XDMF"


def _complete_run(out):
    with run_folder(out) as stage:
        (stage / "result.txt").write_text("old")
    return out


def test_run_folder_replaces_a_complete_run_only_on_success(tmp_path):
    out = _complete_run(tmp_path / "run")
    assert (out / "result.txt").read_text() == "old"
    assert json.loads((out / STATUS_FILE).read_text())["status"] == "complete"
    assert is_run_folder(out)
    with run_folder(out) as stage:
        assert stage != out and stage.parent == out.parent
        (stage / "other.txt").write_text("new")
        assert (out / "result.txt").exists()  # the old run stays until the new one is complete
    assert sorted(p.name for p in out.iterdir()) == ["other.txt", STATUS_FILE]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # no staging folder left


@pytest.mark.parametrize("exc", [KeyboardInterrupt, RuntimeError])
def test_run_folder_keeps_the_previous_run_and_the_partial_files(tmp_path, exc, capsys):
    out = _complete_run(tmp_path / "run")
    with pytest.raises(exc), run_folder(out) as stage:
        (stage / "config.resolved.json").write_text("{}")
        raise exc("stop")
    assert sorted(p.name for p in out.iterdir()) == ["result.txt", STATUS_FILE]  # untouched
    partial = tmp_path / "run.partial"
    assert sorted(p.name for p in partial.iterdir()) == ["config.resolved.json", STATUS_FILE]
    status = json.loads((partial / STATUS_FILE).read_text())
    assert status["status"] == "partial"
    assert "run.partial" in capsys.readouterr().err
    # a later complete run supersedes the partial one
    _complete_run(out)
    assert not partial.exists()


def test_run_folder_that_wrote_nothing_leaves_nothing(tmp_path):
    with pytest.raises(ValueError), run_folder(tmp_path / "run"):
        raise ValueError("bad config value found late")
    assert list(tmp_path.iterdir()) == []


def test_load_toml_names_binary_non_utf8_folder_and_missing(tmp_path):
    b = tmp_path / "model.npz"
    b.write_bytes(b"PK\x03\x04\x00\x00binary")
    with pytest.raises(ConfigError, match="is not a TOML file .*binary"):
        load_toml(b)
    latin = tmp_path / "latin.toml"
    latin.write_bytes("name = 'caf\xe9'\n".encode("latin-1"))
    with pytest.raises(ConfigError, match="is not a TOML file .*not UTF-8"):
        load_toml(latin)
    with pytest.raises(ConfigError, match="is a folder, not a TOML file"):
        load_toml(tmp_path)
    with pytest.raises(ConfigError, match="does not exist"):
        load_toml(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[scenario\n")
    with pytest.raises(ConfigError, match="is not valid TOML"):
        load_toml(bad)
