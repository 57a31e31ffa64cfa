"""A KeyboardInterrupt stops a run as Ctrl-C stops the command line: the
finished cases are committed, and the same call resumes to the clean
result."""

from __future__ import annotations

import _thread
import threading
from pathlib import Path

import pytest

import raceway
from conftest import SOLVER, cli, cases_file, without_timings

# 48 cases of 0.2 s of record each on one thread: a few seconds in all, so
# that an interrupt after 0.5 s falls in the middle.
LONG = (
    'name = "long"\n[grid]\nspeed_rpm = { start = 600, stop = 1200, num = 12 }\n'
    "load_n = [800, 900, 1000, 1100]\n" + SOLVER.replace("record_s = 0.05", "record_s = 0.2")
)


def test_an_interrupt_stops_the_run_and_a_resume_gives_the_clean_result(tmp_path: Path) -> None:
    (tmp_path / "long.toml").write_text(LONG)
    done = cli(["run", "long.toml", "--out", "clean", "--threads", "1"], tmp_path)
    assert done.returncode == 0, done.stderr

    events: list = []
    timer = threading.Timer(0.5, _thread.interrupt_main)
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            raceway.run(tmp_path / "long.toml", out=tmp_path / "py", threads=1,
                        progress=lambda kind, info: events.append((kind, dict(info))))
    finally:
        timer.cancel()
    stopped = [i for k, i in events if k == "stopped"]
    assert stopped, f"the run told it stopped: {[k for k, _ in events][-5:]}"
    assert 0 < stopped[0]["committed"] < 48, stopped
    assert not (tmp_path / "py" / "cases.parquet").exists(), "not finished"

    res = raceway.run(tmp_path / "long.toml", out=tmp_path / "py", threads=1, progress=False)
    assert res.total == 48 - stopped[0]["committed"]
    assert without_timings(cases_file(tmp_path / "py")).equals(without_timings(cases_file(tmp_path / "clean")))
