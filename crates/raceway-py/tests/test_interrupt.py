"""A KeyboardInterrupt stops a run as Ctrl-C stops the command line: the
finished cases are committed, and the same call resumes to the clean
result."""

from __future__ import annotations

import _thread
import threading
from pathlib import Path

import pytest

import raceway
from conftest import same_bits, SOLVER, cli, cases_file, without_timings

# 48 cases of 1 s of record each on one thread: about 1.5 s in all.
LONG = (
    'name = "long"\n[grid]\nspeed_rpm = { start = 600, stop = 1200, num = 12 }\n'
    "load_n = [800, 900, 1000, 1100]\n" + SOLVER.replace("record_s = 0.05", "record_s = 1.0")
)


def test_an_interrupt_stops_the_run_and_a_resume_gives_the_clean_result(tmp_path: Path) -> None:
    (tmp_path / "long.toml").write_text(LONG)
    done = cli(["run", "long.toml", "--out", "clean", "--threads", "1"], tmp_path)
    assert done.returncode == 0, done.stderr

    # The interrupt comes from another thread once 10 cases are done (as a
    # Ctrl-C would, whatever the machine's speed).
    events: list = []
    ten_done = threading.Event()

    def progress(kind: str, info: dict) -> None:
        events.append((kind, dict(info)))
        if kind == "case" and info["done"] == 10:
            ten_done.set()

    def interrupter() -> None:
        if ten_done.wait(timeout=60):
            _thread.interrupt_main()

    watcher = threading.Thread(target=interrupter, daemon=True)
    watcher.start()
    with pytest.raises(KeyboardInterrupt):
        raceway.run(tmp_path / "long.toml", out=tmp_path / "py", threads=1, progress=progress)
    watcher.join()
    stopped = [i for k, i in events if k == "stopped"]
    assert stopped, f"the run told it stopped: {[k for k, _ in events][-5:]}"
    assert 10 <= stopped[0]["committed"] < 48, stopped
    assert not (tmp_path / "py" / "cases.parquet").exists(), "not finished"

    again: list = []
    raceway.run(tmp_path / "long.toml", out=tmp_path / "py", threads=1,
                progress=lambda kind, info: again.append((kind, dict(info))))
    started = [i for k, i in again if k == "started"][0]
    assert (started["already_committed"], started["total"]) == (
        stopped[0]["committed"], 48 - stopped[0]["committed"]
    ), "the resume ran only the cases left"
    assert same_bits(without_timings(cases_file(tmp_path / "py")), without_timings(cases_file(tmp_path / "clean")))
