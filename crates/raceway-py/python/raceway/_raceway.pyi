"""The compiled half of :mod:`raceway` (``crates/raceway-py/src``).

Use the functions of :mod:`raceway` instead: these take the plain values the
Python half prepares (a file name and its text, paths as strings, a progress
callback) and return plain values (dicts, JSON texts, ``pyarrow.Table`` s).
"""

from typing import Any, Callable, Dict, List, Optional, Tuple

import pyarrow as pa

#: The crate's version.
__version__: str

_Progress = Optional[Callable[[str, Dict[str, Any]], None]]

def run(
    file: str,
    text: Optional[str],
    out: Optional[str],
    threads: Optional[int],
    resume: bool,
    progress: _Progress,
) -> Dict[str, Any]:
    """Runs the sweep ``file`` (its ``text`` when given) into ``out`` (None:
    ``results/<name>``) as ``raceway run`` does (``resume=False``:
    ``--force``); the run's report (dir, total, failed, wall_s,
    interrupted, files)."""

def plan(file: str, text: Optional[str], threads: Optional[int]) -> str:
    """``raceway plan --json`` of the sweep: the JSON text."""

def diff(
    baseline: str, new: str, rtol: float, atol: float, columns: List[str], ignore: List[str]
) -> Tuple[str, bool]:
    """``raceway diff --json``: (the report's JSON text, same)."""

def diff_defaults() -> List[Tuple[str, float]]:
    """The command line's diff tolerances: [("rtol", …), ("atol", …)]."""

def sensitivity(
    results: str,
    features: List[str],
    bootstrap: Optional[int],
    seed: Optional[int],
    out: Optional[str],
) -> Tuple[str, List[str], List[str]]:
    """``raceway sensitivity --json``: (sensitivity.json's text, the files
    written, the warnings)."""

def calibrate(
    file: str, out: Optional[str], threads: Optional[int], progress: _Progress
) -> Tuple[str, List[str]]:
    """``raceway calibrate``: (the calibration folder, the files written)."""

def read(folder: str) -> Dict[str, Any]:
    """The folder's tables (``cases``, and ``spectra``/``waveforms``/
    ``poincare`` when written) as ``pyarrow.Table`` s, ``summary`` as
    summary.json's text."""

def simulate(
    sweep_text: str, cases: pa.Table, threads: Optional[int], progress: _Progress
) -> Dict[str, Optional[pa.Table]]:
    """Runs the ``cases`` table with the sweep ``sweep_text`` in memory:
    ``cases`` and the long tables its ``[output]`` asks for."""

def toml_from_dict(sweep: Dict[str, Any]) -> str:
    """The TOML text of a sweep dict shaped like the file."""
