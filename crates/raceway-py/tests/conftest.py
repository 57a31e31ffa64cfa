"""Shared helpers of the raceway pytest suite: short sweeps (a few
milliseconds of integration per case) and the ``raceway`` binary."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path
from typing import List

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

REPO = Path(__file__).resolve().parents[3]

#: The short solver settings of the library's doc example.
SOLVER = (
    '[solver]\nmethod = "rk4"\nstep_s = 5e-6\nsettle_s = 0.01\nrecord_s = 0.05\n'
    "sample_rate_hz = 5000\noversample = 4\n"
)
SOLVER_DICT = {
    "method": "rk4",
    "step_s": 5e-6,
    "settle_s": 0.01,
    "record_s": 0.05,
    "sample_rate_hz": 5000,
    "oversample": 4,
}

#: Columns that hold timings (differ between any two runs).
TIMING_COLUMNS = ("wall_s",)


def small_sweep(name: str = "small", speeds: str = "[600, 900]", loads: str = "[800, 1000]") -> str:
    """A sweep of len(speeds) x len(loads) short cases."""
    return f'name = "{name}"\n[grid]\nspeed_rpm = {speeds}\nload_n = {loads}\n{SOLVER}[output]\nspectra = true\n'


def raceway_bin() -> str:
    """The ``raceway`` binary: $RACEWAY_BIN (set by .ci/run), else the
    workspace's target/release/raceway."""
    path = os.environ.get("RACEWAY_BIN") or str(REPO / "target" / "release" / "raceway")
    if not os.access(path, os.X_OK):
        pytest.fail(f"no raceway binary at {path}: build it (cargo build --release) or set RACEWAY_BIN")
    return path


def cli(args: List[str], cwd: Path) -> "subprocess.CompletedProcess[str]":
    """Runs the raceway binary in ``cwd``."""
    return subprocess.run([raceway_bin(), *args], cwd=cwd, capture_output=True, text=True, timeout=300)


def without_timings(table: pa.Table) -> pa.Table:
    """``table`` without its timing columns."""
    return table.drop_columns([c for c in TIMING_COLUMNS if c in table.column_names])


def same_bits(a: pa.Table, b: pa.Table) -> bool:
    """Whether two tables hold the same columns (names, types, field
    metadata) and the same values bit for bit (NaN equal to the same NaN,
    which ``pa.Table.equals`` does not give)."""
    if a.schema != b.schema or not all(
        x.metadata == y.metadata for x, y in zip(a.schema, b.schema)
    ):
        return False
    for name in a.column_names:
        x, y = a.column(name).combine_chunks(), b.column(name).combine_chunks()
        if pa.types.is_float64(x.type):
            x, y = x.view(pa.int64()), y.view(pa.int64())
        if not x.equals(y):
            return False
    return True


def cases_file(folder: Path) -> pa.Table:
    """A folder's cases.parquet read with pyarrow (not through raceway)."""
    return pq.read_table(folder / "cases.parquet")
