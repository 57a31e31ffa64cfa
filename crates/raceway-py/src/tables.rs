//! `raceway.read`: a results folder's tables as `pyarrow.Table`s.

use std::path::PathBuf;

use arrow::record_batch::RecordBatch;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use pyo3_arrow::PyTable;
use raceway::store::output::LongTable;
use raceway::store::results;

use crate::errors::to_py;

/// The tables of a finished folder, checked as the command line's readers
/// check them, and summary.json's text.
struct FolderTables {
    /// `cases.parquet`.
    cases: RecordBatch,
    /// The long tables the folder holds, by name.
    long: Vec<(&'static str, RecordBatch)>,
    /// `summary.json`, as written.
    summary: String,
}

/// Reads `dir` after `store::integrity::check_folder` (the folder whole,
/// its files those its manifest recorded).
fn read_folder(dir: &std::path::Path) -> raceway::Result<FolderTables> {
    raceway::store::integrity::check_folder(dir)?;
    let cases = results::read_cases(&dir.join("cases.parquet"))?.file.batch;
    let mut long = Vec::new();
    for table in LongTable::ALL {
        let path = dir.join(table.file());
        if path.is_file() {
            long.push((table.name(), results::read_long_table(&path, table)?));
        }
    }
    let summary_path = dir.join(raceway::store::summary::SUMMARY);
    let summary = std::fs::read_to_string(&summary_path)
        .map_err(|e| raceway::Error::io("reading", &summary_path, e))?;
    Ok(FolderTables {
        cases,
        long,
        summary,
    })
}

/// A `pyarrow.Table` of `batch` (through the Arrow C stream: no copy).
pub fn to_pyarrow<'py>(py: Python<'py>, batch: RecordBatch) -> PyResult<Bound<'py, PyAny>> {
    let schema = batch.schema();
    PyTable::try_new(vec![batch], schema)?.into_pyarrow(py)
}

/// The results folder `folder` as a dict: `cases` and each long table it
/// holds (`spectra`, `waveforms`, `poincare`) as `pyarrow.Table`s (the
/// units in each field's metadata under `unit`), `summary` as
/// summary.json's text.
#[pyfunction]
pub fn read(py: Python<'_>, folder: PathBuf) -> PyResult<Bound<'_, PyDict>> {
    let tables = py.detach(|| read_folder(&folder)).map_err(|e| to_py(py, &e))?;
    let out = PyDict::new(py);
    out.set_item("cases", to_pyarrow(py, tables.cases)?)?;
    for (name, batch) in tables.long {
        out.set_item(name, to_pyarrow(py, batch)?)?;
    }
    out.set_item("summary", tables.summary)?;
    Ok(out)
}
