"""raceway: batch parameter sweeps of the ball-bearing vibration model.

The Python face of the ``raceway`` Rust library (the compiled module
:mod:`raceway._raceway`)::

    import raceway
    res = raceway.run("sweeps/speed.toml", out="results/speed")
    cases = res.cases.to_pandas()          # one row per case, units in the schema
    table = raceway.simulate({"speed_rpm": 900, "load_n": 1200})

- :func:`run` runs a sweep into its results folder, exactly as ``raceway run``;
- :func:`read` reads a results folder back as ``pyarrow.Table`` s;
- :func:`simulate` runs cases in memory (nothing on disk);
- :func:`plan`, :func:`diff`, :func:`calibrate`, :func:`sensitivity`: the
  command line's ``plan --json``, ``diff --json``, ``calibrate`` and
  ``sensitivity --json`` as Python data.

The cases run with the GIL released; Ctrl-C (``KeyboardInterrupt``) stops a
run as it stops ``raceway run``: the finished cases are committed and the
same call with ``resume=True`` finishes the run.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path
from typing import (
    TYPE_CHECKING,
    Any,
    Callable,
    Dict,
    List,
    Mapping,
    Optional,
    Sequence,
    Tuple,
    Union,
    overload,
)

import pyarrow as pa

from raceway import _raceway
from raceway._errors import (
    DamagedError,
    FolderInUseError,
    InvalidArgumentError,
    NotOwnedError,
    RacewayError,
    RefusedError,
    SweepError,
)

if TYPE_CHECKING:  # pragma: no cover
    SweepSource = Union[str, "os.PathLike[str]", Mapping[str, Any]]

#: The package's version: the Rust crate's.
__version__: str = _raceway.__version__

#: What the long tables are called, as ``outputs=`` names them.
LONG_TABLES: Tuple[str, ...] = ("spectra", "waveforms", "poincare")

ProgressCallback = Callable[[str, Dict[str, Any]], None]


class Tables:
    """The tables of a results folder (:func:`read`) or of an in-memory run
    (:func:`simulate` with ``outputs``).

    ``cases`` has one row per case in ``case_id`` order (the columns of
    ``cases.parquet``); ``spectra``, ``waveforms`` and ``poincare`` are the
    long tables, None when not written (not asked for in ``[output]``).
    Every numeric field's unit is in its metadata under ``b"unit"``.
    """

    cases: pa.Table
    spectra: Optional[pa.Table]
    waveforms: Optional[pa.Table]
    poincare: Optional[pa.Table]
    #: ``summary.json`` (None for :func:`simulate`).
    summary: Optional[Dict[str, Any]]

    def __init__(
        self,
        cases: pa.Table,
        spectra: Optional[pa.Table] = None,
        waveforms: Optional[pa.Table] = None,
        poincare: Optional[pa.Table] = None,
        summary: Optional[Dict[str, Any]] = None,
    ) -> None:
        self.cases = cases
        self.spectra = spectra
        self.waveforms = waveforms
        self.poincare = poincare
        self.summary = summary

    def __getitem__(self, name: str) -> Any:
        if name not in ("cases", "summary") + LONG_TABLES:
            raise KeyError(name)
        return getattr(self, name)

    def __repr__(self) -> str:
        have = [n for n in ("cases",) + LONG_TABLES if getattr(self, n) is not None]
        return f"Tables({', '.join(f'{n}: {getattr(self, n).num_rows} rows' for n in have)})"


class Results:
    """What :func:`run` did, and its results folder (read lazily)."""

    #: The results folder.
    folder: Path
    #: Cases run by this call.
    total: int
    #: Of those, failed (their ``status``/``error`` in ``cases.parquet``).
    failed: int
    #: Wall time of this call, s.
    wall_s: float
    #: The files written.
    files: List[Path]

    def __init__(self, report: Mapping[str, Any]) -> None:
        self.folder = Path(report["dir"])
        self.total = int(report["total"])
        self.failed = int(report["failed"])
        self.wall_s = float(report["wall_s"])
        self.files = [Path(f) for f in report["files"]]
        self._tables: Optional[Tables] = None

    def tables(self) -> Tables:
        """Every table of the folder (:func:`read`), read once."""
        if self._tables is None:
            self._tables = read(self.folder)
        return self._tables

    @property
    def cases(self) -> pa.Table:
        """``cases.parquet``: one row per case."""
        return self.tables().cases

    @property
    def summary(self) -> Dict[str, Any]:
        """``summary.json``."""
        summary = self.tables().summary
        assert summary is not None
        return summary

    def __repr__(self) -> str:
        return f"Results({str(self.folder)!r}, total={self.total}, failed={self.failed})"


class _Progress:
    """The run's progress: a tqdm bar when tqdm is installed, else one line
    on stderr rewritten in place (a terminal) or printed now and then."""

    def __init__(self, what: str) -> None:
        self.what = what
        self.bar: Any = None
        self.last = 0.0
        self.done = 0
        try:
            from tqdm.auto import tqdm  # type: ignore[import-untyped, unused-ignore]
        except ImportError:
            self.tqdm: Any = None
        else:
            self.tqdm = tqdm

    def __call__(self, kind: str, info: Dict[str, Any]) -> None:
        if kind == "started":
            self._start(int(info["total"]), int(info["already_committed"]))
        elif kind in ("case", "waiting"):
            self._update(int(info["done"]), int(info["failed"]), int(info["total"]))
        elif kind in ("ended", "stopped"):
            self.close()
        elif kind == "note":
            self._write(f"raceway: {info['message']}")

    def _write(self, line: str) -> None:
        if self.tqdm is not None:
            self.tqdm.write(line, file=sys.stderr)
        else:
            print(line, file=sys.stderr, flush=True)

    def _start(self, total: int, committed: int) -> None:
        if committed:
            self._write(f"raceway: {committed} cases committed earlier")
        if self.tqdm is not None:
            self.bar = self.tqdm(total=total, desc=self.what, unit="case")
        else:
            print(f"raceway: {self.what}: {total} cases", file=sys.stderr, flush=True)

    def _update(self, done: int, failed: int, total: int) -> None:
        if self.bar is not None:
            self.bar.update(done - self.done)
            if failed:
                self.bar.set_postfix(failed=failed, refresh=False)
        elif done != self.done and (time.monotonic() - self.last > 1.0 or done == total):
            self.last = time.monotonic()
            end = "\r" if sys.stderr.isatty() else "\n"
            print(f"raceway: {done}/{total} cases, {failed} failed", end=end, file=sys.stderr, flush=True)
        self.done = done

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None
        elif self.done and sys.stderr.isatty():
            print(file=sys.stderr, flush=True)
        self.done = 0


def _progress(what: str, progress: Union[bool, ProgressCallback]) -> Optional[ProgressCallback]:
    if progress is True:
        return _Progress(what)
    if progress is False or progress is None:
        return None
    return progress


def _sweep_source(sweep: "SweepSource") -> Tuple[str, Optional[str]]:
    """(the file name, its text or None to read the file) of a sweep given
    as a path, a TOML string or a dict shaped like the file."""
    if isinstance(sweep, Mapping):
        return "<dict>", _raceway.toml_from_dict(dict(sweep))
    if isinstance(sweep, os.PathLike):
        return os.fspath(sweep), None
    if isinstance(sweep, str):
        if "\n" in sweep or "=" in sweep:
            return "<string>", sweep
        return sweep, None
    raise TypeError(
        f"sweep: a {type(sweep).__name__}; give a path, a TOML string or a dict shaped like the sweep file"
    )


def run(
    sweep: "SweepSource",
    out: Optional[Union[str, "os.PathLike[str]"]] = None,
    threads: Optional[int] = None,
    resume: bool = True,
    progress: Union[bool, ProgressCallback] = True,
) -> Results:
    """Runs a sweep and writes its results folder, as ``raceway run`` does.

    ``sweep``: a path to a sweep file, a TOML string (one with a newline or
    an ``=``) or a dict shaped like the file. ``out``: the results folder
    (None: ``results/<name>`` under the current directory, the command
    line's default). ``threads``: worker threads (None: every core).
    ``resume=True`` is ``raceway run``'s default: a partial run there is
    resumed, a finished run of the same sweep is left as it is (nothing
    runs), another sweep's results are refused; ``resume=False`` is
    ``--force``: whatever raceway wrote there is discarded and the run
    starts over. ``progress``: a bar (tqdm when installed), False for
    none, or a callable ``(kind, info)``.

    Raises :class:`SweepError` for an invalid sweep (the command line's
    text), :class:`FolderInUseError`, :class:`RefusedError`, ... and
    ``KeyboardInterrupt`` when interrupted (the finished cases are
    committed: the same call resumes).
    """
    file, text = _sweep_source(sweep)
    callback = _progress("raceway run", progress)
    out_dir = None if out is None else os.fspath(out)
    try:
        report = _raceway.run(file, text, out_dir, threads, resume, callback)
    finally:
        if isinstance(callback, _Progress):
            callback.close()
    return Results(report)


def read(folder: Union[str, "os.PathLike[str]"]) -> Tables:
    """A finished results folder's tables, checked as ``raceway``'s readers
    check them (every file the one the manifest recorded).

    ``cases``, ``spectra``, ``waveforms``, ``poincare`` are ``pyarrow.Table``
    s (the long ones None when the folder has none), with each column's unit
    in its field metadata (``field.metadata[b"unit"]``); ``summary`` is
    ``summary.json`` as a dict.
    """
    raw = _raceway.read(os.fspath(folder))
    return Tables(
        raw["cases"],
        raw.get("spectra"),
        raw.get("waveforms"),
        raw.get("poincare"),
        json.loads(raw["summary"]),
    )


def _cases_table(cases: Any) -> pa.Table:
    """The cases as a ``pyarrow.Table``: a dict is one case, a list of dicts
    one case each, a pandas or polars DataFrame or an Arrow table (anything
    with ``__arrow_c_stream__``) one case per row."""
    if isinstance(cases, pa.Table):
        return cases
    if isinstance(cases, pa.RecordBatch):
        return pa.Table.from_batches([cases])
    if isinstance(cases, Mapping):
        return pa.Table.from_pylist([dict(cases)])
    if isinstance(cases, (list, tuple)):
        return pa.Table.from_pylist([dict(c) for c in cases])
    module = type(cases).__module__.split(".")[0]
    if module == "pandas":
        return pa.Table.from_pandas(cases, preserve_index=False)
    if module == "polars":
        table: pa.Table = cases.to_arrow()
        return table
    if hasattr(cases, "__arrow_c_stream__"):
        return pa.table(cases)
    raise TypeError(
        f"cases: a {type(cases).__name__}; give a dict, a list of dicts, a pyarrow.Table, "
        "or a pandas or polars DataFrame of sweep keys"
    )


@overload
def simulate(
    cases: Any,
    solver: Optional[Mapping[str, Any]] = None,
    threads: Optional[int] = None,
    outputs: None = None,
    progress: Union[bool, ProgressCallback] = False,
) -> pa.Table: ...


@overload
def simulate(
    cases: Any,
    solver: Optional[Mapping[str, Any]] = None,
    threads: Optional[int] = None,
    *,
    outputs: Sequence[str],
    progress: Union[bool, ProgressCallback] = False,
) -> Tables: ...


def simulate(
    cases: Any,
    solver: Optional[Mapping[str, Any]] = None,
    threads: Optional[int] = None,
    outputs: Optional[Sequence[str]] = None,
    progress: Union[bool, ProgressCallback] = False,
) -> Union[pa.Table, Tables]:
    """Runs cases in memory, as a sweep runs them (the same lanes and
    threads), writing nothing.

    ``cases``: a dict (one case), a list of dicts, a ``pyarrow.Table``, or a
    pandas or polars DataFrame whose columns are sweep keys (``speed_rpm``,
    ``load_n``, ...; a key that is not a column takes its default).
    ``solver``: the ``[solver]`` keys (``{"method": "rk4", "step_s": 5e-6}``).
    ``outputs``: long tables to compute too (``"spectra"``, ``"waveforms"``,
    ``"poincare"``); then a :class:`Tables` is returned, else the
    ``pyarrow.Table`` of the ``cases.parquet`` columns (one row per case, in
    order; a failed case is a row with its ``status`` and ``error``).

    Raises :class:`SweepError` (a ``ValueError``) for unknown keys or
    invalid values, with the text ``raceway run`` prints for the same
    ``[cases]`` table.
    """
    if not hasattr(_raceway, "simulate"):
        raise NotImplementedError("this raceway build has no in-memory simulate yet")
    table = _cases_table(cases)
    wanted = list(outputs or ())
    for name in wanted:
        if name not in LONG_TABLES:
            raise ValueError(f"outputs: {name!r} is not a long table; give some of {', '.join(LONG_TABLES)}")
    sweep: Dict[str, Any] = {"name": "simulate"}
    if solver:
        sweep["solver"] = dict(solver)
    if wanted:
        sweep["output"] = {name: True for name in wanted}
    callback = _progress("raceway simulate", progress)
    try:
        raw = _raceway.simulate(_raceway.toml_from_dict(sweep), table, threads, callback)
    finally:
        if isinstance(callback, _Progress):
            callback.close()
    cases_table = raw["cases"]
    assert cases_table is not None
    if outputs is None:
        return cases_table
    return Tables(cases_table, raw.get("spectra"), raw.get("waveforms"), raw.get("poincare"))


def plan(sweep: "SweepSource", threads: Optional[int] = None) -> Dict[str, Any]:
    """``raceway plan --json``: the sweep's parameters, axes, cases and the
    run's memory and time estimates (for ``threads``, None: every core)."""
    file, text = _sweep_source(sweep)
    return dict(json.loads(_raceway.plan(file, text, threads)))


def diff(
    a: Union[str, "os.PathLike[str]"],
    b: Union[str, "os.PathLike[str]"],
    rtol: Optional[float] = None,
    atol: Optional[float] = None,
    columns: Optional[Mapping[str, float]] = None,
    ignore: Sequence[str] = (),
) -> Dict[str, Any]:
    """``raceway diff A B --json``: the report comparing results folder
    ``b`` with the baseline ``a`` (its ``"same"`` entry is whether they are
    equal within the tolerances). ``rtol``/``atol``: the tolerances (None:
    the command line's defaults); ``columns``: a relative tolerance per
    column (``--column COL=RTOL``); ``ignore``: sweep keys left out of the
    case matching (``--ignore``)."""
    rtol_value = _DIFF_DEFAULTS["rtol"] if rtol is None else float(rtol)
    atol_value = _DIFF_DEFAULTS["atol"] if atol is None else float(atol)
    per_column = [f"{k}={v!r}" for k, v in (columns or {}).items()]
    text, same = _raceway.diff(
        os.fspath(a), os.fspath(b), rtol_value, atol_value, per_column, list(ignore)
    )
    report = dict(json.loads(text))
    report.setdefault("same", same)
    return report


def calibrate(
    file: Union[str, "os.PathLike[str]"],
    out: Optional[Union[str, "os.PathLike[str]"]] = None,
    threads: Optional[int] = None,
    progress: Union[bool, ProgressCallback] = True,
) -> Dict[str, Any]:
    """``raceway calibrate FILE``: fits the calibration file's free
    parameters to its measured rows, writes the calibration folder (``out``,
    None: ``results/<name>-calibration``) and returns ``calibration.json``
    as a dict, with ``"folder"`` and ``"files"`` added. ``KeyboardInterrupt``
    stops the search: the best point so far is written, then it is raised."""
    callback = _progress("raceway calibrate", progress)
    folder, files = _raceway.calibrate(
        os.fspath(file), None if out is None else os.fspath(out), threads, callback
    )
    with open(os.path.join(folder, "calibration.json"), encoding="utf-8") as f:
        result = dict(json.load(f))
    result["folder"] = folder
    result["files"] = files
    return result


def sensitivity(
    folder: Union[str, "os.PathLike[str]"],
    features: Sequence[str] = (),
    bootstrap: Optional[int] = None,
    seed: Optional[int] = None,
    out: Optional[Union[str, "os.PathLike[str]"]] = None,
) -> Dict[str, Any]:
    """``raceway sensitivity DIR --json``: the Sobol (Saltelli designs) or
    Morris indices of a design's results folder, also written to
    ``sensitivity.json`` and ``sensitivity.parquet`` (in ``out``, None: the
    results folder). ``features``: the feature columns (empty: the command
    line's defaults); ``bootstrap``, ``seed``: the intervals' resamples and
    seed (None: the defaults). Returns sensitivity.json as a dict."""
    text, _files, _warnings = _raceway.sensitivity(
        os.fspath(folder), list(features), bootstrap, seed, None if out is None else os.fspath(out)
    )
    return dict(json.loads(text))


_DIFF_DEFAULTS: Dict[str, float] = dict(_raceway.diff_defaults())

__all__ = [
    "__version__",
    "run",
    "read",
    "simulate",
    "plan",
    "diff",
    "calibrate",
    "sensitivity",
    "Results",
    "Tables",
    "RacewayError",
    "SweepError",
    "FolderInUseError",
    "DamagedError",
    "RefusedError",
    "NotOwnedError",
    "InvalidArgumentError",
]
