"""plan, diff, sensitivity and calibrate: the command line's answers as
Python data."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pyarrow.parquet as pq
import pytest

import raceway
from conftest import SOLVER, cli, small_sweep


def test_plan_is_the_cli_plan_json(tmp_path: Path) -> None:
    (tmp_path / "s.toml").write_text(small_sweep())
    p = raceway.plan(tmp_path / "s.toml", threads=2)
    done = cli(["plan", "s.toml", "--json", "--threads", "2"], tmp_path)
    assert done.returncode == 0, done.stderr
    want = json.loads(done.stdout)
    # The same plan (the file named as given: the CLI ran in tmp_path).
    assert json.dumps(p, sort_keys=True).replace(str(tmp_path / "s.toml"), "s.toml") == json.dumps(
        want, sort_keys=True
    )
    assert len(p["cases"]) == 4


def test_diff_finds_a_moved_value(tmp_path: Path) -> None:
    raceway.run(small_sweep("d"), out=tmp_path / "a", progress=False)
    shutil.copytree(tmp_path / "a", tmp_path / "b")
    assert raceway.diff(tmp_path / "a", tmp_path / "b")["same"] is True
    # Another run with another model: the features move.
    other = small_sweep("d").replace("[grid]", "[model]\ndefect_amplitude_um = 25\n[grid]")
    raceway.run(other, out=tmp_path / "c", progress=False)
    report = raceway.diff(tmp_path / "a", tmp_path / "c")
    assert report["same"] is False
    with pytest.raises(raceway.InvalidArgumentError):
        raceway.diff(tmp_path / "a", tmp_path / "b", columns={"no_such_column": 0.1})


def test_sensitivity_of_a_small_saltelli_design(tmp_path: Path) -> None:
    text = (
        'name = "sa"\n[model]\ndefect_amplitude_um = 10\n[sample]\nmethod = "saltelli"\nn = 8\n'
        "speed_rpm = { min = 600, max = 1200 }\nload_n = { min = 500, max = 1500 }\n" + SOLVER
    )
    raceway.run(text, out=tmp_path / "sa", progress=False)
    s = raceway.sensitivity(tmp_path / "sa", features=["rms_ms2"], bootstrap=0)
    assert s["parameters"] == ["speed_rpm", "load_n"]
    assert s["features"][0]["feature"] == "rms_ms2"
    assert (tmp_path / "sa" / "sensitivity.json").is_file()
    grid = small_sweep("g")
    raceway.run(grid, out=tmp_path / "g", progress=False)
    with pytest.raises(raceway.RefusedError) as e:
        raceway.sensitivity(tmp_path / "g")
    assert e.value.reason == "NotADesign"


def test_calibrate_fits_and_writes_its_folder(tmp_path: Path) -> None:
    truth = raceway.run(small_sweep("truth", speeds="[600, 900]", loads="[1000]"), out=tmp_path / "t", progress=False)
    rms = truth.cases.column("rms_ms2").to_pylist()
    text = (
        'name = "fit"\n[model]\nload_n = 1000\n' + SOLVER
        + "[fit]\nseed = 1\nstarts = 4\nrefine = 1\nbudget = 12\n"
        "defect_amplitude_um = { min = 5, max = 20 }\n"
        f"[[measured]]\nspeed_rpm = 600\nrms_ms2 = {rms[0]!r}\n"
        f"[[measured]]\nspeed_rpm = 900\nrms_ms2 = {rms[1]!r}\n"
    )
    (tmp_path / "c.toml").write_text(text)
    result = raceway.calibrate(tmp_path / "c.toml", out=tmp_path / "cal", threads=2, progress=False)
    assert Path(result["folder"]) == tmp_path / "cal"
    assert (tmp_path / "cal" / "calibration.json").is_file()
    assert any(f.endswith("calibration.json") for f in result["files"])
    (tmp_path / "bad.toml").write_text(text.replace("rms_ms2 =", "rms_m =", 1))
    with pytest.raises(raceway.SweepError) as e:
        raceway.calibrate(tmp_path / "bad.toml", out=tmp_path / "cal2", progress=False)
    assert e.value.kind == "calibration"
    assert not (tmp_path / "cal2").exists()
