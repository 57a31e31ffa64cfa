"""raceway.run against the command line: the same folder, the same values."""

from __future__ import annotations

from pathlib import Path

import pyarrow.parquet as pq
import pytest

import raceway
from conftest import same_bits, SOLVER_DICT, cases_file, cli, small_sweep, without_timings


def test_a_run_from_python_equals_the_cli_run_but_timings(tmp_path: Path) -> None:
    (tmp_path / "s.toml").write_text(small_sweep())
    done = cli(["run", "s.toml", "--out", "cli", "--threads", "2"], tmp_path)
    assert done.returncode == 0, done.stderr
    res = raceway.run(tmp_path / "s.toml", out=tmp_path / "py", threads=2, progress=False)
    assert (res.total, res.failed) == (4, 0)
    a, b = cases_file(tmp_path / "cli"), cases_file(tmp_path / "py")
    assert a.schema == b.schema, "same columns, types and units"
    assert same_bits(without_timings(a), without_timings(b))
    assert sorted(p.name for p in (tmp_path / "py").iterdir()) == sorted(
        p.name for p in (tmp_path / "cli").iterdir()
    )
    assert same_bits(pq.read_table(tmp_path / "py" / "spectra.parquet"), pq.read_table(tmp_path / "cli" / "spectra.parquet"))
    # raceway's own comparison agrees (nothing moved).
    assert raceway.diff(tmp_path / "cli", tmp_path / "py")["same"] is True


def test_a_sweep_as_text_or_dict_runs_the_same_cases(tmp_path: Path) -> None:
    text = small_sweep("t", speeds="[600]")
    as_dict = {"name": "t", "grid": {"speed_rpm": [600], "load_n": [800, 1000]}, "solver": SOLVER_DICT,
               "output": {"spectra": True}}
    a = raceway.run(text, out=tmp_path / "text", progress=False)
    b = raceway.run(as_dict, out=tmp_path / "dict", progress=False)
    assert same_bits(without_timings(a.cases), without_timings(b.cases))
    assert a.cases.num_rows == 2
    assert a.summary["cases"]["failed"] == 0


def test_out_defaults_to_results_name_and_a_finished_run_is_kept(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    res = raceway.run(small_sweep("deflt", speeds="[600]", loads="[900]"), progress=False)
    assert res.folder == Path("results") / "deflt"
    before = (tmp_path / "results/deflt/cases.parquet").read_bytes()
    seen: list = []
    again = raceway.run(small_sweep("deflt", speeds="[600]", loads="[900]"), progress=lambda k, i: seen.append(k))
    assert (tmp_path / "results/deflt/cases.parquet").read_bytes() == before, (
        "resume=True: the finished run is left as it is (a run again would change wall_s)"
    )
    assert "note" in seen
    forced = raceway.run(small_sweep("deflt", speeds="[600]", loads="[900]"), resume=False, progress=False)
    assert forced.total == 1
    assert (tmp_path / "results/deflt/cases.parquet").read_bytes() != before, "resume=False is --force: run again"


def test_progress_goes_to_the_callback(tmp_path: Path) -> None:
    events: list = []
    raceway.run(small_sweep(), out=tmp_path / "p", progress=lambda kind, info: events.append((kind, dict(info))))
    kinds = [k for k, _ in events]
    assert kinds[0] == "started" and "ended" in kinds
    cases = [i for k, i in events if k == "case"]
    assert [c["done"] for c in cases] == [1, 2, 3, 4]
    assert cases[-1]["total"] == 4


def test_the_default_progress_bar_writes_to_stderr(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    raceway.run(small_sweep(), out=tmp_path / "bar")
    err = capsys.readouterr().err
    assert "4" in err and "raceway" in err
    raceway.run(small_sweep(), out=tmp_path / "quiet", progress=False)
    assert capsys.readouterr().err == ""


def test_the_gil_is_released_while_cases_run(tmp_path: Path) -> None:
    import threading
    import time

    text = small_sweep("gil", speeds="[600, 700, 800, 900]").replace("record_s = 0.05", "record_s = 0.5")
    worker = threading.Thread(target=raceway.run, args=(text,), kwargs={"out": tmp_path / "gil", "threads": 1, "progress": False})
    ticks = 0
    start = time.perf_counter()
    worker.start()
    while worker.is_alive():
        ticks += 1
        time.sleep(0.001)
    elapsed = time.perf_counter() - start
    assert elapsed > 0.05, "the run is long enough to tell"
    # With the GIL held for the whole run this loop would not turn at all.
    assert ticks > elapsed / 0.001 / 4, (ticks, elapsed)
    assert (tmp_path / "gil" / "cases.parquet").is_file()
