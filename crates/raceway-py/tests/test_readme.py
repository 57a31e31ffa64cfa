"""The README's notebook session type-checks (mypy --strict) against the
package's stubs, the package itself too, and the README documents the
install command."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

from conftest import REPO

MARK = "<!-- python-session -->"


def readme_session() -> str:
    """The python block that follows the marker in README.md."""
    text = (REPO / "README.md").read_text(encoding="utf-8")
    assert MARK in text, f"README.md has no {MARK}"
    after = text[text.index(MARK):]
    m = re.search(r"```python\n(.*?)```", after, re.S)
    assert m, "no python block after the marker"
    return m.group(1)


def test_the_session_is_five_lines_and_it_and_the_package_pass_mypy_strict(tmp_path: Path) -> None:
    session = readme_session()
    assert len(session.strip().splitlines()) == 5, session
    (tmp_path / "session.py").write_text(session)
    for target in (["session.py"], ["-p", "raceway"]):
        done = subprocess.run(
            [sys.executable, "-m", "mypy", "--strict", "--no-incremental", *target],
            cwd=tmp_path, capture_output=True, text=True, timeout=300,
        )
        assert done.returncode == 0, done.stdout + done.stderr


def test_the_readme_gives_the_install_command() -> None:
    assert "pip install ./crates/raceway-py" in (REPO / "README.md").read_text(encoding="utf-8")
