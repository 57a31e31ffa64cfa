"""raceway.simulate: cases in memory, bit for bit the cases of a sweep."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import polars as pl
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

import raceway
from conftest import same_bits, SOLVER, SOLVER_DICT, cases_file, cli, without_timings

# 16 conditions: 4 speeds x 4 loads, in a table (not a grid).
CONDITIONS = pd.DataFrame(
    {
        "speed_rpm": [600.0, 750.0, 900.0, 1050.0] * 4,
        "load_n": [800.0] * 4 + [900.0] * 4 + [1000.0] * 4 + [1100.0] * 4,
    }
)


def test_simulate_of_a_dataframe_equals_a_cases_sweep_bit_for_bit(tmp_path: Path) -> None:
    table = raceway.simulate(CONDITIONS, solver=SOLVER_DICT, threads=2)
    assert isinstance(table, pa.Table) and table.num_rows == 16
    pq.write_table(pa.Table.from_pandas(CONDITIONS, preserve_index=False), tmp_path / "conditions.parquet")
    (tmp_path / "c.toml").write_text(f'name = "c"\n[cases]\nfile = "conditions.parquet"\n{SOLVER}')
    done = cli(["run", "c.toml", "--out", "c", "--threads", "2"], tmp_path)
    assert done.returncode == 0, done.stderr
    swept = cases_file(tmp_path / "c")
    assert same_bits(without_timings(table), without_timings(swept))
    assert table.schema.field("speed_rpm").metadata[b"unit"] == b"rpm"


def test_a_single_case_equals_the_same_case_in_a_batch() -> None:
    batch = raceway.simulate(CONDITIONS, solver=SOLVER_DICT, threads=2)
    one = raceway.simulate(dict(CONDITIONS.iloc[5]), solver=SOLVER_DICT, threads=1)
    row = without_timings(batch).slice(5, 1).drop_columns(["case_id"])
    assert same_bits(without_timings(one).drop_columns(["case_id"]), row)


def test_every_input_form_gives_the_same_table() -> None:
    rows = CONDITIONS.head(3)
    want = without_timings(raceway.simulate(rows, solver=SOLVER_DICT))
    forms = [
        rows.to_dict("records"),
        pa.Table.from_pandas(rows, preserve_index=False),
        pl.from_pandas(rows),
    ]
    for form in forms:
        assert same_bits(without_timings(raceway.simulate(form, solver=SOLVER_DICT)), want), type(form)


def test_long_tables_on_request() -> None:
    t = raceway.simulate({"speed_rpm": 900}, solver=SOLVER_DICT, outputs=("spectra", "waveforms"))
    assert isinstance(t, raceway.Tables)
    assert t.spectra is not None and t.waveforms is not None and t.poincare is None
    assert t.waveforms.column("accel_y_ms2").to_numpy().size > 100


def test_bad_keys_and_values_raise_sweep_error_with_the_cli_text(tmp_path: Path) -> None:
    bad_tables = [
        pd.DataFrame({"speed_rp": [600.0]}),
        pd.DataFrame({"speed_rpm": [600.0, 900.0], "defect_amplitude_um": [10.0, -5.0]}),
    ]
    for i, bad in enumerate(bad_tables):
        with pytest.raises(raceway.SweepError) as e:
            raceway.simulate(bad, solver=SOLVER_DICT)
        assert isinstance(e.value, ValueError)
        pq.write_table(pa.Table.from_pandas(bad, preserve_index=False), tmp_path / f"bad{i}.parquet")
        (tmp_path / f"bad{i}.toml").write_text(f'name = "b"\n[cases]\nfile = "bad{i}.parquet"\n{SOLVER}')
        done = cli(["run", f"bad{i}.toml", "--out", f"b{i}"], tmp_path)
        assert done.returncode == 2, done.stderr
        # The same problem, word for word; the table is called "cases" here
        # and by its file name there.
        ours = str(e.value).splitlines()[-1].strip()
        theirs = done.stderr.strip().splitlines()[-1].strip()
        assert ours.split("cases ", 1)[1] == theirs.split(f"bad{i}.parquet ", 1)[1], (ours, theirs)


def test_a_failed_case_is_a_row_with_its_status_and_error() -> None:
    # RK4 at 1 ms is far above its stability limit: that case diverges.
    solver = {"method": "rk4", "settle_s": 0.01, "record_s": 0.1, "sample_rate_hz": 1000, "oversample": 1}
    t = raceway.simulate([{"speed_rpm": 600, "step_s": 1e-5}, {"speed_rpm": 600, "step_s": 1e-3}], solver=solver)
    assert t.column("status").to_pylist() == ["ok", "failed"]
    error = t.column("error").to_pylist()
    assert error[0] is None and "diverged" in error[1]
