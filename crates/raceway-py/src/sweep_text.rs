//! A sweep given as a Python dict (shaped like the file) → its TOML text.

use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};

/// The TOML value of `value`, at `place` (the dotted key, for messages).
fn toml_value(value: &Bound<'_, PyAny>, place: &str) -> PyResult<toml::Value> {
    if value.is_instance_of::<PyBool>() {
        Ok(toml::Value::Boolean(value.extract()?))
    } else if value.is_instance_of::<PyInt>() {
        Ok(toml::Value::Integer(value.extract()?))
    } else if value.is_instance_of::<PyFloat>() {
        Ok(toml::Value::Float(value.extract()?))
    } else if value.is_instance_of::<PyString>() {
        Ok(toml::Value::String(value.extract()?))
    } else if let Ok(d) = value.cast::<PyDict>() {
        Ok(toml::Value::Table(toml_table(d, place)?))
    } else if value.is_instance_of::<PyList>() || value.is_instance_of::<PyTuple>() {
        let items = value
            .try_iter()?
            .enumerate()
            .map(|(i, item)| toml_value(&item?, &format!("{place}[{i}]")))
            .collect::<PyResult<Vec<_>>>()?;
        Ok(toml::Value::Array(items))
    } else {
        Err(PyTypeError::new_err(format!(
            "sweep key {place}: a {} is not a TOML value; give a number, a string, a bool, a list or a dict",
            value.get_type().name()?
        )))
    }
}

/// The TOML table of `dict`, at `place` ("" at the top).
fn toml_table(dict: &Bound<'_, PyDict>, place: &str) -> PyResult<toml::Table> {
    let mut table = toml::Table::new();
    for (key, value) in dict.iter() {
        let key: String = key.extract().map_err(|_| {
            PyTypeError::new_err(format!(
                "sweep dict{}: keys must be strings",
                if place.is_empty() {
                    String::new()
                } else {
                    format!(" at {place}")
                }
            ))
        })?;
        let here = if place.is_empty() {
            key.clone()
        } else {
            format!("{place}.{key}")
        };
        table.insert(key, toml_value(&value, &here)?);
    }
    Ok(table)
}

/// The sweep file's text of `sweep`, a dict shaped like the file
/// (`{"name": "s", "model": {...}, "grid": {...}}`).
#[pyfunction]
pub fn toml_from_dict(sweep: &Bound<'_, PyDict>) -> PyResult<String> {
    let table = toml_table(sweep, "")?;
    toml::to_string(&table).map_err(|e| PyTypeError::new_err(format!("sweep dict: {e}")))
}
