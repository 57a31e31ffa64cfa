"""raceway.read: the tables as written, units in the field metadata, and
their pandas and polars conversions keep the dtypes."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import polars as pl
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

import raceway
from conftest import same_bits, small_sweep


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("read") / "r"
    text = small_sweep("r", speeds="[600]", loads="[800, 1000]") + "waveforms = true\npoincare = true\n"
    raceway.run(text, out=out, progress=False)
    return out


def test_read_gives_every_table_as_written_with_units(folder: Path) -> None:
    t = raceway.read(folder)
    for name in ("cases", "spectra", "waveforms", "poincare"):
        table = t[name]
        assert isinstance(table, pa.Table), name
        assert same_bits(table, pq.read_table(folder / f"{name}.parquet")), name
    assert t.cases.num_rows == 2
    assert t.cases.schema.field("speed_rpm").metadata[b"unit"] == b"rpm"
    assert t.spectra is not None and t.spectra.schema.field("freq_hz").metadata[b"unit"] == b"Hz"
    assert isinstance(t.summary, dict) and t.summary


def test_every_table_keeps_its_dtypes_in_pandas_and_polars(folder: Path) -> None:
    t = raceway.read(folder)
    for name in ("cases", "spectra", "waveforms", "poincare"):
        table = t[name]
        frame = table.to_pandas()
        polars_frame = pl.from_arrow(table)
        assert isinstance(polars_frame, pl.DataFrame)
        for field in table.schema:
            if pa.types.is_float64(field.type):
                assert frame[field.name].dtype == "float64", (name, field.name)
                assert polars_frame[field.name].dtype == pl.Float64, (name, field.name)
            elif pa.types.is_int64(field.type):
                want = "int64" if not field.nullable or table.column(field.name).null_count == 0 else "float64"
                assert frame[field.name].dtype == want, (name, field.name)
                assert polars_frame[field.name].dtype == pl.Int64, (name, field.name)
            elif pa.types.is_string(field.type) or pa.types.is_large_string(field.type):
                assert polars_frame[field.name].dtype == pl.String, (name, field.name)
                assert pd.api.types.is_string_dtype(frame[field.name]) or frame[field.name].dtype == object
            elif pa.types.is_dictionary(field.type):
                assert polars_frame[field.name].dtype in (pl.Categorical, pl.Enum), (name, field.name)


def test_reading_a_damaged_folder_names_the_file(folder: Path, tmp_path: Path) -> None:
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(folder, copy)
    data = bytearray((copy / "spectra.parquet").read_bytes())
    data[len(data) // 2] ^= 0xFF
    (copy / "spectra.parquet").write_bytes(bytes(data))
    with pytest.raises(raceway.DamagedError) as e:
        raceway.read(copy)
    assert "spectra.parquet" in str(e.value)
