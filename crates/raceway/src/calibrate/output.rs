//! A calibration's results folder: `calibration.json` (the fit and every
//! row's errors), `trace.parquet` (every evaluation), `calibrated.toml` (a
//! runnable sweep file with the fitted values fixed) and
//! `calibration.png` (measured against model). Each file is written to a
//! temporary name and renamed into place.

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{Context, Result};
use arrow::array::{ArrayRef, Float64Array, Int64Array, RecordBatch, StringArray};
use arrow::datatypes::{DataType, Field, Schema};
use raceway_core::FEATURE_COLUMNS;
use serde_json::json;

use crate::analysis::render::{Figure, Series, Style, render_png};
use crate::calibrate::{Calibration, CalibrationOutcome, determined_threshold};
use crate::store::calibration::{
    CALIBRATION_JSON, CalibrationRecord, FeatureAtFit, FitRecord, FittedGain, FittedParameter,
    RowAtFit,
};
use crate::store::output::{self, VERSION};
use crate::store::ownership::{self, CalibrationSet, Claim, SetFile};
use crate::sweep::keys::{self, KEYS, Value};

/// The fitted value of every searched parameter, file units.
pub fn fitted_values(cal: &Calibration, outcome: &CalibrationOutcome) -> Vec<f64> {
    let best = &outcome.trace[outcome.best];
    cal.params
        .iter()
        .zip(&best.unit)
        .map(|(p, u)| p.value(*u))
        .collect()
}

/// 100 (model − measured)/measured, %.
fn error_pct(model: Option<f64>, measured: f64) -> Option<f64> {
    model.map(|m| 100.0 * (m - measured) / measured)
}

/// Mean |error| % over the fitted (or held-out) rows' features.
fn mean_abs_error_pct(
    cal: &Calibration,
    outcome: &CalibrationOutcome,
    holdout: bool,
) -> Option<f64> {
    let best = &outcome.trace[outcome.best];
    let errors: Vec<f64> = cal
        .rows
        .iter()
        .zip(&best.model)
        .filter(|(row, _)| row.holdout == holdout)
        .flat_map(|(row, model)| {
            row.features
                .iter()
                .zip(model)
                .filter_map(|((_, y), m)| error_pct(*m, *y).map(f64::abs))
        })
        .collect();
    (!errors.is_empty()).then(|| errors.iter().sum::<f64>() / errors.len() as f64)
}

/// `calibration.json`'s content (its `run_id` set by [`fn@write`]).
pub fn calibration_json(
    cal: &Calibration,
    outcome: &CalibrationOutcome,
    file_text: &str,
) -> CalibrationRecord {
    let best = &outcome.trace[outcome.best];
    let evaluations = outcome.trace.len();
    CalibrationRecord {
        name: cal.base.name().to_string(),
        file: cal.base.file().to_string(),
        file_sha256: cal.base.sha256().to_string(),
        file_text: file_text.into(),
        raceway_version: VERSION.into(),
        git_commit: output::GIT_COMMIT.into(),
        run_id: None,
        objective: best.objective,
        objective_definition: "mean over fitted rows and features of (ln(model/measured))^2; a failed case or model <= 0 counts (ln 1e-6)^2 (MODEL.md §10)".into(),
        parameters: fitted_parameters(cal, outcome),
        sensor_gain: cal.gain.as_ref().map(|g| FittedGain {
            value: best.gain,
            min: g.min,
            max: g.max,
            closed_form: true,
        }),
        determined_threshold: determined_threshold(best.objective),
        rows: rows_at_fit(cal, outcome),
        mean_abs_error_percent_fitted: mean_abs_error_pct(cal, outcome, false),
        mean_abs_error_percent_holdout: mean_abs_error_pct(cal, outcome, true),
        evaluations,
        cases_run: evaluations * cal.rows.len(),
        wall_s: outcome.wall_s,
        evaluations_per_s: evaluations as f64 / outcome.wall_s.max(1e-9),
        interrupted: outcome.interrupted,
        fit: FitRecord {
            seed: cal.fit.seed,
            starts: cal.fit.starts,
            refine: cal.fit.refine,
            budget: cal.fit.budget,
        },
    }
}

/// Each searched parameter at the fit, with whether the data determine it.
fn fitted_parameters(cal: &Calibration, outcome: &CalibrationOutcome) -> Vec<FittedParameter> {
    let values = fitted_values(cal, outcome);
    cal.params
        .iter()
        .enumerate()
        .map(|(j, p)| {
            let d = outcome.determination.get(j);
            FittedParameter {
                key: p.name().into(),
                unit: KEYS[p.key].unit.into(),
                value: values[j],
                min: p.min,
                max: p.max,
                scale: p.scale.into(),
                determined: d.map(|d| d.determined),
                objective_rise_at_5_percent: d.map(|d| d.objective_rise),
            }
        })
        .collect()
}

/// Every measured row against the model at the fit.
fn rows_at_fit(cal: &Calibration, outcome: &CalibrationOutcome) -> Vec<RowAtFit> {
    let best = &outcome.trace[outcome.best];
    cal.rows
        .iter()
        .zip(&best.model)
        .zip(&best.errors)
        .map(|((row, model), error)| RowAtFit {
            line: row.line,
            holdout: row.holdout,
            error: error.clone(),
            conditions: row
                .conditions
                .iter()
                .map(|(k, v)| (KEYS[*k].name.to_string(), value_json(v)))
                .collect(),
            features: row
                .features
                .iter()
                .zip(model)
                .map(|((k, y), m)| FeatureAtFit {
                    feature: FEATURE_COLUMNS[*k].0.into(),
                    unit: FEATURE_COLUMNS[*k].1.into(),
                    measured: *y,
                    model: *m,
                    error_percent: error_pct(*m, *y),
                })
                .collect(),
        })
        .collect()
}

fn value_json(v: &Value) -> serde_json::Value {
    match v {
        Value::Real(x) => json!(x),
        Value::Count(n) => json!(n),
        other => json!(other.to_string()),
    }
}

/// `calibrated.toml`: the base `[model]` and `[solver]` with the fitted
/// values fixed, and a `[grid]` of the measured conditions (each varying
/// condition an axis of its distinct values; the grid is their product,
/// which holds every measured row).
pub fn calibrated_toml(cal: &Calibration, outcome: &CalibrationOutcome) -> String {
    let best = &outcome.trace[outcome.best];
    let mut model: Vec<(usize, Value)> = Vec::new();
    let base = cal.base.case_values(0);
    for (i, origin) in cal.base.origin().iter().enumerate() {
        if *origin == crate::sweep::Origin::Fixed {
            model.push((i, base[i].clone()));
        }
    }
    for (p, x) in cal.params.iter().zip(fitted_values(cal, outcome)) {
        model.push((p.key, Value::Real(keys::tidy(x))));
    }
    if let (Some(g), Some(x)) = (&cal.gain, best.gain) {
        model.push((g.key, Value::Real(keys::tidy(x))));
    }
    // Conditions: a key every row gives the same value is fixed; the
    // others are axes.
    let mut axes: Vec<(usize, Vec<Value>)> = Vec::new();
    let mut condition_keys: Vec<usize> = Vec::new();
    for row in &cal.rows {
        for (k, _) in &row.conditions {
            if !condition_keys.contains(k) {
                condition_keys.push(*k);
            }
        }
    }
    for k in condition_keys {
        let mut distinct: Vec<Value> = Vec::new();
        for row in &cal.rows {
            let v = row
                .conditions
                .iter()
                .find(|(c, _)| *c == k)
                .map_or_else(|| base[k].clone(), |(_, v)| v.clone());
            if !distinct.contains(&v) {
                distinct.push(v);
            }
        }
        model.retain(|(m, _)| *m != k);
        if distinct.len() == 1 {
            model.push((k, distinct.remove(0)));
        } else {
            axes.push((k, distinct));
        }
    }
    let toml_value = |v: &Value| match v {
        Value::Real(x) => keys::fmt_real(*x),
        Value::Count(n) => n.to_string(),
        Value::Choice(word) => format!("\"{word}\""),
        Value::Absent => String::new(),
    };
    let mut out = String::new();
    let _ = writeln!(
        out,
        "# Written by `raceway calibrate {}` (raceway {VERSION}): the base model\n# with the fitted values fixed, objective {:.4e}. Run it with\n# `raceway run calibrated.toml`.",
        cal.base.file(),
        best.objective
    );
    let _ = writeln!(out, "name = \"{}-calibrated\"", cal.base.name());
    let _ = writeln!(out, "\n[model]");
    model.sort_by_key(|(k, _)| *k);
    for (k, v) in &model {
        if KEYS[*k].section == keys::Section::Model && !matches!(v, Value::Absent) {
            let _ = writeln!(out, "{} = {}", KEYS[*k].name, toml_value(v));
        }
    }
    if !axes.is_empty() {
        let _ = writeln!(out, "\n[grid]");
        for (k, values) in &axes {
            let list: Vec<String> = values.iter().map(toml_value).collect();
            let _ = writeln!(out, "{} = [{}]", KEYS[*k].name, list.join(", "));
        }
    }
    let solver: Vec<(usize, Value)> = KEYS
        .iter()
        .enumerate()
        .filter(|(i, k)| {
            k.section == keys::Section::Solver
                && cal.base.origin()[*i] == crate::sweep::Origin::Fixed
        })
        .map(|(i, _)| (i, base[i].clone()))
        .collect();
    if !solver.is_empty() {
        let _ = writeln!(out, "\n[solver]");
        for (k, v) in &solver {
            let _ = writeln!(out, "{} = {}", KEYS[*k].name, toml_value(v));
        }
    }
    out
}

/// `trace.parquet`'s batch: evaluation, phase, start, each parameter
/// (file units, its unit in the field metadata), the gain, the objective.
pub fn trace_batch(cal: &Calibration, outcome: &CalibrationOutcome) -> Result<RecordBatch> {
    let trace = &outcome.trace;
    let mut fields = vec![
        Field::new("evaluation", DataType::Int64, false),
        Field::new("phase", DataType::Utf8, false),
        Field::new("start", DataType::Int64, true),
    ];
    let mut columns: Vec<ArrayRef> = vec![
        Arc::new(Int64Array::from_iter_values(0..trace.len() as i64)),
        Arc::new(StringArray::from_iter_values(
            trace.iter().map(|e| e.phase.as_str()),
        )),
        Arc::new(Int64Array::from_iter(
            trace.iter().map(|e| e.start.map(|s| s as i64)),
        )),
    ];
    for (j, p) in cal.params.iter().enumerate() {
        fields.push(
            Field::new(p.name(), DataType::Float64, false)
                .with_metadata([("unit", KEYS[p.key].unit)]),
        );
        columns.push(Arc::new(Float64Array::from_iter_values(
            trace.iter().map(|e| p.value(e.unit[j])),
        )));
    }
    if let Some(g) = &cal.gain {
        fields.push(Field::new(g.name(), DataType::Float64, true));
        columns.push(Arc::new(Float64Array::from_iter(
            trace.iter().map(|e| e.gain),
        )));
    }
    fields.push(Field::new("objective", DataType::Float64, false));
    columns.push(Arc::new(Float64Array::from_iter_values(
        trace.iter().map(|e| e.objective),
    )));
    RecordBatch::try_new(Arc::new(Schema::new(fields)), columns).context("building the trace table")
}

/// Measured against model, log–log, the fitted and the held-out features
/// as two series and the line model = measured.
pub fn figure(cal: &Calibration, outcome: &CalibrationOutcome) -> Figure {
    let best = &outcome.trace[outcome.best];
    let mut fitted = Vec::new();
    let mut held = Vec::new();
    for (row, model) in cal.rows.iter().zip(&best.model) {
        for ((_, y), m) in row.features.iter().zip(model) {
            if let Some(m) = m.filter(|m| *m > 0.0) {
                if row.holdout {
                    held.push((*y, m));
                } else {
                    fitted.push((*y, m));
                }
            }
        }
    }
    let all: Vec<f64> = fitted
        .iter()
        .chain(&held)
        .flat_map(|(a, b)| [*a, *b])
        .collect();
    let lo = all.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = all.iter().copied().fold(0.0, f64::max);
    let mut series = vec![Series {
        label: Some("model = measured".into()),
        points: if lo.is_finite() {
            vec![(lo, lo), (hi, hi)]
        } else {
            Vec::new()
        },
        style: Style::Line,
        colour: Some(7),
        variant: 1,
    }];
    series.push(Series {
        label: Some("fitted rows".into()),
        points: fitted,
        style: Style::Points,
        colour: Some(0),
        variant: 0,
    });
    if !held.is_empty() {
        series.push(Series {
            label: Some("held-out rows".into()),
            points: held,
            style: Style::Points,
            colour: Some(1),
            variant: 1,
        });
    }
    Figure {
        title: format!(
            "{}: measured against calibrated model (objective {:.3e})",
            cal.base.name(),
            best.objective
        ),
        x_label: "measured (feature units)".into(),
        y_label: "model (feature units)".into(),
        x_log: true,
        y_log: true,
        x_range: None,
        series,
        markers: Vec::new(),
        legend: Vec::new(),
    }
}

/// Writes the calibration's files into the folder of `claim` (taken
/// before the search: [`crate::store::ownership::claim`] with
/// [`ownership::CALIBRATION`]) as one set: `calibration-set.json` first
/// (running, a new run id), then calibration.json (with the run id),
/// trace.parquet, calibrated.toml and calibration.png, then the set again
/// (complete, each file with its sha256). A failure in between leaves a
/// set the report refuses, never a figure of another run beside new data.
pub fn write(
    claim: &Claim,
    cal: &Calibration,
    outcome: &CalibrationOutcome,
    file_text: &str,
) -> crate::error::Result<Vec<PathBuf>> {
    let dir = claim.dir();
    let mut set = CalibrationSet {
        state: "running".into(),
        run_id: ownership::new_run_id(),
        file: cal.base.file().to_string(),
        raceway_version: VERSION.into(),
        files: Vec::new(),
    };
    set.write(dir)?;
    let mut record = calibration_json(cal, outcome, file_text);
    record.run_id = Some(set.run_id.clone());
    let json_path = output::write_durably(dir, CALIBRATION_JSON, |f| {
        let text = serde_json::to_string_pretty(&record.to_json())?;
        Ok(f.write_all((text + "\n").as_bytes())?)
    })?;
    let trace_path = output::write_parquet_batch(
        dir,
        "trace.parquet",
        &trace_batch(cal, outcome)?,
        output::properties(&cal.base, "trace", 65_536)?,
    )?;
    let toml_path = output::write_durably(dir, "calibrated.toml", |f| {
        Ok(f.write_all(calibrated_toml(cal, outcome).as_bytes())?)
    })?;
    let png = render_png(&figure(cal, outcome), (1000, 600))?;
    let png_path = output::write_durably(dir, "calibration.png", |f| Ok(f.write_all(&png)?))?;
    output::sync_dir(dir)?;
    let files = vec![json_path, trace_path, toml_path, png_path];
    for p in &files {
        set.files.push(SetFile {
            name: p
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default(),
            sha256: output::file_sha256(p)?,
        });
    }
    set.state = "complete".into();
    set.write(dir)?;
    Ok(files)
}
