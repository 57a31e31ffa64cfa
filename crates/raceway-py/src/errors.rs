//! `raceway::Error` → the Python exceptions of `raceway._errors`.
//!
//! The exception classes are defined in Python (`python/raceway/_errors.py`,
//! so that `SweepError` can be both a `RacewayError` and a `ValueError`);
//! this module looks them up when an error crosses, builds one with the
//! message the command line prints for the same error, and sets the error's
//! structured fields as attributes.

use pyo3::exceptions::{PyOSError, PyRuntimeError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyTuple};

/// An instance of `raceway._errors.<class>` with `message` and the
/// attributes `attrs` (name, value) set on it.
fn raceway_exception<'py>(
    py: Python<'py>,
    class: &str,
    message: &str,
    attrs: &[(&str, Bound<'py, PyAny>)],
) -> PyResult<PyErr> {
    let errors = py.import("raceway._errors")?;
    let exception = errors.getattr(class)?.call1((message,))?;
    for (name, value) in attrs {
        exception.setattr(*name, value)?;
    }
    Ok(PyErr::from_value(exception))
}

/// The Python exception of `e`: its class by variant (`SweepError`,
/// `FolderInUseError`, `DamagedError`, `RefusedError`, `NotOwnedError`,
/// `InvalidArgumentError`, `OSError` for I/O, `RacewayError` otherwise),
/// its message the command line's.
pub fn to_py(py: Python<'_>, e: &raceway::Error) -> PyErr {
    let message = raceway::error::chain(e);
    to_py_inner(py, e, &message)
        .unwrap_or_else(|lookup| PyRuntimeError::new_err(format!("{message} ({lookup})")))
}

/// [`to_py`], the lookup of the class failing as a `PyErr`.
fn to_py_inner(py: Python<'_>, e: &raceway::Error, message: &str) -> PyResult<PyErr> {
    use raceway::Error;
    let path = |p: &std::path::Path| {
        p.display()
            .to_string()
            .into_pyobject(py)
            .map(Bound::into_any)
    };
    match e {
        Error::InvalidFile(file) => {
            let problems = PyList::empty(py);
            for p in &file.problems {
                let (line, column) = p.at.unzip();
                problems.append(PyTuple::new(
                    py,
                    [
                        line.into_pyobject(py)?.into_any(),
                        column.into_pyobject(py)?.into_any(),
                        p.message.clone().into_pyobject(py)?.into_any(),
                    ],
                )?)?;
            }
            let attrs = [
                ("file", file.file.clone().into_pyobject(py)?.into_any()),
                ("kind", file.kind.word().into_pyobject(py)?.into_any()),
                ("problems", problems.into_any()),
            ];
            raceway_exception(py, "SweepError", message, &attrs)
        }
        Error::FolderInUse { dir, pid, started } => {
            let attrs = [
                ("dir", path(dir)?),
                ("pid", pid.into_pyobject(py)?.into_any()),
                ("started", started.clone().into_pyobject(py)?.into_any()),
            ];
            raceway_exception(py, "FolderInUseError", message, &attrs)
        }
        Error::Damaged { path: p, .. } => {
            raceway_exception(py, "DamagedError", message, &[("path", path(p)?)])
        }
        Error::Refused { dir, reason, .. } => {
            // The variant's name: "FinishedRunDiffers", "NothingToResume", …
            let debug = format!("{reason:?}");
            let reason = debug.split([' ', '{', '(']).next().unwrap_or_default();
            let attrs = [
                ("dir", path(dir)?),
                ("reason", reason.into_pyobject(py)?.into_any()),
            ];
            raceway_exception(py, "RefusedError", message, &attrs)
        }
        Error::NotOwned { path: p, .. } => {
            raceway_exception(py, "NotOwnedError", message, &[("path", path(p)?)])
        }
        Error::InvalidArgument { argument, .. } => {
            let attrs = [("argument", argument.clone().into_pyobject(py)?.into_any())];
            raceway_exception(py, "InvalidArgumentError", message, &attrs)
        }
        Error::Io {
            path: p, source, ..
        } => {
            let errno = source.raw_os_error().unwrap_or(0);
            Ok(PyOSError::new_err((
                errno,
                message.to_string(),
                p.display().to_string(),
            )))
        }
        _ => raceway_exception(py, "RacewayError", message, &[]),
    }
}

/// A dict of `pairs` (for the JSON-shaped answers built in Rust).
pub fn dict<'py>(
    py: Python<'py>,
    pairs: &[(&str, Bound<'py, PyAny>)],
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (k, v) in pairs {
        d.set_item(*k, v)?;
    }
    Ok(d)
}
