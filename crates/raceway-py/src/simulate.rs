//! `raceway.simulate`: a table of cases run in memory.

use pyo3::prelude::*;
use pyo3::types::PyDict;
use pyo3_arrow::PyTable;
use raceway::run::{self, SimulateOptions};
use raceway::sweep::{CaseTable, Sweep};

use crate::tables::tables_dict;
use crate::{thread_count, with_sink};

/// Runs the cases of `cases` (one per row, its columns sweep keys) with
/// the sweep `sweep_text` (its name, `[solver]` and `[output]`) in memory:
/// the dict of `cases` and the long tables its `[output]` asks for, as
/// `pyarrow.Table`s. The table crosses through the Arrow C stream (no copy).
#[pyfunction]
#[pyo3(signature = (sweep_text, cases, threads, progress))]
pub fn simulate<'py>(
    py: Python<'py>,
    sweep_text: String,
    cases: PyTable,
    threads: Option<usize>,
    progress: Option<Py<PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    let threads = thread_count(threads);
    let (batches, _schema) = cases.into_inner();
    let tables = with_sink(py, progress, move |sink, stop| {
        let table = CaseTable::from_batches("cases", &batches)?;
        let sweep = Sweep::parse_with_cases("<simulate>", &sweep_text, table)?;
        let opts = SimulateOptions::new()
            .threads(threads)
            .stop(stop)
            .events(sink);
        run::simulate(&sweep, &opts)
    })?;
    tables_dict(py, tables)
}
