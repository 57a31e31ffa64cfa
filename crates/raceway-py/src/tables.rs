//! Arrow tables across to Python: `raceway.read` of a results folder, and
//! the tables of an in-memory run, as `pyarrow.Table`s.

use std::path::PathBuf;

use arrow::record_batch::RecordBatch;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use pyo3_arrow::PyTable;
use raceway::store::Tables;

use crate::errors::to_py;

/// A `pyarrow.Table` of `batch` (through the Arrow C stream: no copy).
pub fn to_pyarrow<'py>(py: Python<'py>, batch: RecordBatch) -> PyResult<Bound<'py, PyAny>> {
    let schema = batch.schema();
    PyTable::try_new(vec![batch], schema)?.into_pyarrow(py)
}

/// `tables` as a dict: `cases` and each long table present (`spectra`,
/// `waveforms`, `poincare`) as `pyarrow.Table`s.
pub fn tables_dict<'py>(py: Python<'py>, tables: Tables) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new(py);
    out.set_item("cases", to_pyarrow(py, tables.cases)?)?;
    for (name, batch) in [
        ("spectra", tables.spectra),
        ("waveforms", tables.waveforms),
        ("poincare", tables.poincare),
    ] {
        if let Some(batch) = batch {
            out.set_item(name, to_pyarrow(py, batch)?)?;
        }
    }
    Ok(out)
}

/// The finished results folder `folder` (checked as the command line's
/// readers check it: `store::read_tables`) as a dict: `cases` and each long
/// table it holds as `pyarrow.Table`s (each field's unit in its metadata
/// under `unit`), `summary` as summary.json's text.
#[pyfunction]
pub fn read(py: Python<'_>, folder: PathBuf) -> PyResult<Bound<'_, PyDict>> {
    let read = py.detach(|| -> raceway::Result<(Tables, String)> {
        let tables = raceway::store::read_tables(&folder)?;
        let summary_path = folder.join(raceway::store::summary::SUMMARY);
        let summary = std::fs::read_to_string(&summary_path)
            .map_err(|e| raceway::Error::io("reading", &summary_path, e))?;
        Ok((tables, summary))
    });
    let (tables, summary) = read.map_err(|e| to_py(py, &e))?;
    let out = tables_dict(py, tables)?;
    out.set_item("summary", summary)?;
    Ok(out)
}
