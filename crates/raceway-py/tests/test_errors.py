"""Errors carry the command line's text and their structured fields."""

from __future__ import annotations

from pathlib import Path

import pytest

import raceway
from conftest import cli, small_sweep


def cli_error(tmp_path: Path, args: list) -> str:
    done = cli(args, tmp_path)
    assert done.returncode == 2, done.stderr
    line = done.stderr
    assert line.startswith("error: "), line
    return line[len("error: "):].rstrip("\n")


def test_a_bad_sweep_file_raises_sweep_error_with_the_cli_text(tmp_path: Path) -> None:
    (tmp_path / "typo.toml").write_text('name = "t"\n[model]\nspeed_rp = 600\nload_n = -5\n')
    with pytest.raises(raceway.SweepError) as e:
        raceway.run(tmp_path / "typo.toml", out=tmp_path / "out", progress=False)
    assert isinstance(e.value, ValueError) and isinstance(e.value, raceway.RacewayError)
    assert str(e.value) == cli_error(tmp_path, ["run", str(tmp_path / "typo.toml"), "--out", "out"])
    assert e.value.file == str(tmp_path / "typo.toml")
    assert e.value.kind == "sweep"
    assert e.value.problems[0][:2] == (3, 1)
    assert "speed_rp" in e.value.problems[0][2]
    assert not (tmp_path / "out").exists(), "nothing was run"


def test_a_bad_sweep_text_is_placed_in_the_string(tmp_path: Path) -> None:
    with pytest.raises(raceway.SweepError) as e:
        raceway.plan('name = "t"\n[grid]\nload_n = [1, "x"]\n')
    assert str(e.value).startswith("invalid sweep file <string> (")
    assert e.value.problems[0][0] == 3


def test_a_missing_sweep_file_is_an_os_error(tmp_path: Path) -> None:
    missing = tmp_path / "nope.toml"
    with pytest.raises(OSError) as e:
        raceway.run(missing, out=tmp_path / "o", progress=False)
    assert str(missing) in str(e.value)
    assert e.value.errno == 2


def test_a_dict_with_a_value_toml_cannot_hold_is_a_type_error() -> None:
    with pytest.raises(TypeError, match="model.speed_rpm"):
        raceway.plan({"name": "x", "model": {"speed_rpm": object()}})


def test_a_folder_of_something_else_is_refused(tmp_path: Path) -> None:
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep me")
    with pytest.raises(raceway.NotOwnedError) as e:
        raceway.run(small_sweep("x"), out=tmp_path / "mine", progress=False)
    assert "nothing was changed" in str(e.value)
    assert (tmp_path / "mine" / "notes.txt").read_text() == "keep me"
