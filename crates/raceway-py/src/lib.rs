//! `raceway._raceway`: the compiled half of the Python package `raceway`.
//!
//! Thin bindings of the `raceway` library: each function takes plain
//! Python values (paths, texts, numbers, a progress callback), calls the
//! library with the GIL released, and returns plain Python values (dicts,
//! JSON texts the Python half loads, `pyarrow.Table`s through the Arrow C
//! stream interface, no copies of the columns). The friendly API (input
//! conversion, progress bars, the `Results` class, docstrings) is
//! `python/raceway/__init__.py`; the exceptions are `python/raceway/_errors.py`
//! (`errors.rs` raises them).

#![warn(missing_docs)]

mod errors;
mod simulate;
mod sink;
mod sweep_text;
mod tables;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use pyo3::prelude::*;
use pyo3::types::PyDict;
use raceway::run::{self, RunOptions};
use raceway::store::parts::Mode;
use raceway::sweep::Sweep;

use crate::errors::{dict, to_py};
use crate::sink::PySink;

/// The sweep of `file` (its text read from disk when `text` is None), with
/// its text: as `raceway run FILE` loads it, or parsed from `text` named
/// `file` in messages.
fn load_sweep(file: &str, text: Option<String>) -> raceway::Result<(Sweep, String)> {
    match text {
        None => raceway::sweep::load_with_text(Path::new(file)),
        Some(text) => Ok((Sweep::parse(file, &text)?, text)),
    }
}

/// `--threads N`, or every core (the command line's default).
fn thread_count(threads: Option<usize>) -> usize {
    threads
        .filter(|&n| n > 0)
        .unwrap_or_else(run::default_threads)
}

/// Runs `f` with the GIL released, a [`PySink`] of `progress` as its events
/// and its stop flag: a `KeyboardInterrupt` (or the callback's exception)
/// during the call stops it and is raised once it returns.
fn with_sink<T: Send>(
    py: Python<'_>,
    progress: Option<Py<PyAny>>,
    f: impl FnOnce(Arc<PySink>, Arc<AtomicBool>) -> raceway::Result<T> + Send,
) -> PyResult<T> {
    let stop = Arc::new(AtomicBool::new(false));
    let sink = Arc::new(PySink::new(progress, Arc::clone(&stop)));
    let result = py.detach(|| f(Arc::clone(&sink), stop));
    if let Some(e) = sink.take_error() {
        return Err(e);
    }
    result.map_err(|e| to_py(py, &e))
}

/// Runs a sweep into its results folder as `raceway run` does: `file` the
/// sweep file (read from disk unless `text` is given, then only its name),
/// `out` the folder (None: `results/<name>`), `resume` the command line's
/// default mode (resume a partial run; else `--force`: start over).
/// Returns the run's report as a dict.
#[pyfunction]
#[pyo3(name = "run", signature = (file, text, out, threads, resume, progress))]
fn py_run<'py>(
    py: Python<'py>,
    file: &str,
    text: Option<String>,
    out: Option<PathBuf>,
    threads: Option<usize>,
    resume: bool,
    progress: Option<Py<PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    let threads = thread_count(threads);
    let (sweep, text) = py
        .detach(|| load_sweep(file, text))
        .map_err(|e| to_py(py, &e))?;
    let out_dir = out.unwrap_or_else(|| run::default_out_dir(&sweep, None));
    let mode = if resume { Mode::Default } else { Mode::Force };
    let dir = out_dir.clone();
    let report = with_sink(py, progress, move |sink, stop| {
        let opts = RunOptions::new(dir, text)
            .threads(threads)
            .mode(mode)
            .stop(stop)
            .events(sink);
        run::run(&sweep, &opts)
    })?;
    let files: Vec<String> = report
        .files
        .iter()
        .map(|f| f.display().to_string())
        .collect();
    dict(
        py,
        &[
            (
                "dir",
                out_dir.display().to_string().into_pyobject(py)?.into_any(),
            ),
            ("total", report.total.into_pyobject(py)?.into_any()),
            ("failed", report.failed.into_pyobject(py)?.into_any()),
            ("wall_s", report.wall_s.into_pyobject(py)?.into_any()),
            (
                "interrupted",
                report.interrupted.into_pyobject(py)?.into_any(),
            ),
            ("files", files.into_pyobject(py)?.into_any()),
        ],
    )
}

/// `raceway plan --json` of the sweep (`file`, or `text` named `file`),
/// its estimates for `threads` threads: the JSON text.
#[pyfunction]
#[pyo3(name = "plan", signature = (file, text, threads))]
fn py_plan(
    py: Python<'_>,
    file: &str,
    text: Option<String>,
    threads: Option<usize>,
) -> PyResult<String> {
    let threads = thread_count(threads);
    let planned = py.detach(|| -> raceway::Result<Vec<u8>> {
        let (sweep, _) = load_sweep(file, text)?;
        let memory = run::plan_memory(&sweep, threads);
        let mut out = Vec::new();
        raceway::sweep::plan::write_json(&sweep, &memory, &mut out)
            .map_err(|e| raceway::Error::io("writing the plan to", "memory", e))?;
        Ok(out)
    });
    let bytes = planned.map_err(|e| to_py(py, &e))?;
    Ok(String::from_utf8_lossy(&bytes).into_owned())
}

/// `raceway diff A B --json`: (the JSON report's text, whether the folders
/// are the same within the tolerances).
#[pyfunction]
#[pyo3(name = "diff", signature = (baseline, new, rtol, atol, columns, ignore))]
fn py_diff(
    py: Python<'_>,
    baseline: PathBuf,
    new: PathBuf,
    rtol: f64,
    atol: f64,
    columns: Vec<String>,
    ignore: Vec<String>,
) -> PyResult<(String, bool)> {
    use raceway::analysis::diff;
    let compared = py.detach(|| -> raceway::Result<(String, bool)> {
        let tol = diff::Tolerances::new(rtol, atol, &columns)?;
        let ignore = diff::ignored_keys(&ignore)?;
        let report = diff::diff(&baseline, &new, tol, &ignore)?;
        let json = serde_json::to_string(&diff::json(&report)).map_err(anyhow::Error::from)?;
        Ok((json, report.same()))
    });
    compared.map_err(|e| to_py(py, &e))
}

/// `raceway sensitivity DIR --json`: analyses the Saltelli or Morris design
/// in `results`, writes sensitivity.json and sensitivity.parquet into
/// `out` (None: the results folder) and returns (sensitivity.json's text,
/// the files written, the warnings).
#[pyfunction]
#[pyo3(name = "sensitivity", signature = (results, features, bootstrap, seed, out))]
fn py_sensitivity(
    py: Python<'_>,
    results: PathBuf,
    features: Vec<String>,
    bootstrap: Option<usize>,
    seed: Option<u64>,
    out: Option<PathBuf>,
) -> PyResult<(String, Vec<String>, Vec<String>)> {
    use raceway::analysis::sensitivity::{self, output};
    let analysed = py.detach(|| -> raceway::Result<(String, Vec<String>, Vec<String>)> {
        let dir = out.clone().unwrap_or_else(|| results.clone());
        // As the command line: the lock (or the claim of --out) first, so
        // that the files written are of what was read.
        let _claim = match &out {
            Some(o) => Some(raceway::store::ownership::claim(
                o,
                &output::SENSITIVITY_FOLDER,
            )?),
            None => None,
        };
        let _lock = if out.is_none() && dir.is_dir() {
            Some(raceway::store::lock::FolderLock::acquire(&dir)?)
        } else {
            None
        };
        let (analysis, sweep) = sensitivity::analyse(&sensitivity::Options {
            dir: results.clone(),
            features,
            bootstrap: bootstrap.unwrap_or(sensitivity::DEFAULT_BOOTSTRAP),
            seed: seed.unwrap_or(sensitivity::DEFAULT_SEED),
        })?;
        let files = output::write(&dir, &sweep, &analysis)?;
        let json = serde_json::to_string(&analysis).map_err(anyhow::Error::from)?;
        let files = files.iter().map(|f| f.display().to_string()).collect();
        Ok((json, files, analysis.warnings.clone()))
    });
    analysed.map_err(|e| to_py(py, &e))
}

/// `raceway calibrate FILE`: fits the calibration file's free parameters,
/// writes its folder (`out`, None: `results/<name>-calibration`) and
/// returns (the folder, the files written). A `KeyboardInterrupt` stops the
/// search early: the best point so far and the trace are written (as the
/// command line does on Ctrl-C), then it is raised.
#[pyfunction]
#[pyo3(name = "calibrate", signature = (file, out, threads, progress))]
fn py_calibrate(
    py: Python<'_>,
    file: PathBuf,
    out: Option<PathBuf>,
    threads: Option<usize>,
    progress: Option<Py<PyAny>>,
) -> PyResult<(String, Vec<String>)> {
    let threads = thread_count(threads);
    with_sink(py, progress, move |sink, stop| {
        let (cal, text) = raceway::calibrate::load(&file)?;
        let out_dir = out.unwrap_or_else(|| raceway::calibrate::default_out_dir(&cal));
        let claim =
            raceway::store::ownership::claim(&out_dir, &raceway::store::ownership::CALIBRATION)?;
        let opts = raceway::calibrate::CalibrateOptions::new(threads).events(sink);
        let outcome = raceway::calibrate::calibrate(&cal, &opts, &stop)?;
        let files = raceway::calibrate::output::write(&claim, &cal, &outcome, &text)?;
        let files = files.iter().map(|f| f.display().to_string()).collect();
        Ok((out_dir.display().to_string(), files))
    })
}

/// The command line's `raceway diff` defaults: {"rtol": …, "atol": …}.
#[pyfunction]
#[pyo3(name = "diff_defaults")]
fn py_diff_defaults() -> Vec<(&'static str, f64)> {
    use raceway::analysis::diff;
    vec![("rtol", diff::DEFAULT_RTOL), ("atol", diff::DEFAULT_ATOL)]
}

/// The Python module `raceway._raceway`.
#[pymodule]
fn _raceway(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_function(wrap_pyfunction!(py_run, m)?)?;
    m.add_function(wrap_pyfunction!(py_plan, m)?)?;
    m.add_function(wrap_pyfunction!(py_diff, m)?)?;
    m.add_function(wrap_pyfunction!(py_diff_defaults, m)?)?;
    m.add_function(wrap_pyfunction!(py_sensitivity, m)?)?;
    m.add_function(wrap_pyfunction!(py_calibrate, m)?)?;
    m.add_function(wrap_pyfunction!(tables::read, m)?)?;
    m.add_function(wrap_pyfunction!(simulate::simulate, m)?)?;
    m.add_function(wrap_pyfunction!(sweep_text::toml_from_dict, m)?)?;
    Ok(())
}
