//! A calibration's results folder: `calibration.json` (the fit and every
//! row's errors, the intervals, the cross-validation, the variants'
//! ranking), `trace.parquet` (every evaluation, each variant's and refit's
//! too), `calibrated.toml` (a runnable sweep file with the chosen fit's
//! values fixed; `calibrated-<variant>.toml` beside it for every other
//! variant), `calibration.png` (measured against model) and `profile.png`
//! (the objective along each parameter). Each file is written to a
//! temporary name and renamed into place.

use std::collections::BTreeMap;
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
use crate::calibrate::{
    Calibration, CalibrationOutcome, Fit, Interval, JACOBIAN_STEP, PROBE_OFFSETS, Phase,
    determined_threshold,
};
use crate::store::calibration::{
    CALIBRATION_JSON, CalibrationRecord, FeatureAtFit, FitRecord, FittedGain, FittedParameter,
    FoldRecord, IntervalsRecord, LooRecord, RowAtFit, VariantRecord,
};
use crate::store::output::{self, VERSION};
use crate::store::ownership::{self, CalibrationSet, Claim, SetFile};
use crate::sweep::keys::{self, KEYS, Value};

/// The calibration `cal` as fitted by `fit` (its variant applied).
pub fn form_of(cal: &Calibration, fit: &Fit) -> Calibration {
    match fit.variant {
        Some(v) => cal.variant(v),
        None => cal.clone(),
    }
}

/// The fitted value of every searched parameter of the chosen fit, file
/// units.
pub fn fitted_values(cal: &Calibration, outcome: &CalibrationOutcome) -> Vec<f64> {
    values_of(cal, outcome.fit())
}

/// The fitted value of every searched parameter of `fit`, file units.
pub fn values_of(cal: &Calibration, fit: &Fit) -> Vec<f64> {
    let best = fit.best();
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
fn mean_abs_error_pct(cal: &Calibration, fit: &Fit, holdout: bool) -> Option<f64> {
    let best = fit.best();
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

/// `calibration.json`'s content (its `run_id` set by [`fn@write`]): the
/// chosen fit at the top level, the ranking of every variant beside it.
pub fn calibration_json(
    cal: &Calibration,
    outcome: &CalibrationOutcome,
    file_text: &str,
) -> CalibrationRecord {
    let fit = outcome.fit();
    let form = form_of(cal, fit);
    let best = fit.best();
    let evaluations = outcome.evaluations();
    CalibrationRecord {
        name: cal.base.name().to_string(),
        file: cal.base.file().to_string(),
        file_sha256: cal.base.sha256().to_string(),
        file_text: file_text.into(),
        raceway_version: VERSION.into(),
        git_commit: output::GIT_COMMIT.into(),
        run_id: None,
        objective: best.objective,
        objective_definition: "weighted mean over fitted rows and features of (ln(model/measured))^2 (each feature's weight, default 1); a failed case or model <= 0 counts (ln 1e-6)^2 (MODEL.md §10)".into(),
        parameters: fitted_parameters(&form, fit),
        sensor_gain: fitted_gain(&form, fit),
        determined_threshold: determined_threshold(best.objective),
        rows: rows_at_fit(&form, fit),
        mean_abs_error_percent_fitted: mean_abs_error_pct(&form, fit, false),
        mean_abs_error_percent_holdout: mean_abs_error_pct(&form, fit, true),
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
        variant: form.variant_name().map(str::to_string),
        intervals: fit.intervals.as_ref().map(|i| IntervalsRecord {
            confidence: 0.95,
            residuals: i.residuals,
            parameters: i.parameters,
            residual_sd: i.residual_sd,
            t_quantile: i.t_quantile,
            jacobian_step: JACOBIAN_STEP,
        }),
        loo: loo_record(&form, fit),
        ranking: (!cal.variants.is_empty()).then(|| ranking(cal, outcome)),
    }
}

/// Every variant's fit, best first.
fn ranking(cal: &Calibration, outcome: &CalibrationOutcome) -> Vec<VariantRecord> {
    outcome
        .ranking
        .iter()
        .enumerate()
        .map(|(place, &f)| {
            let fit = &outcome.fits[f];
            let form = form_of(cal, fit);
            let settings = fit
                .variant
                .map(|v| {
                    cal.variants[v]
                        .settings
                        .iter()
                        .map(|(k, x)| (KEYS[*k].name.to_string(), value_json(x)))
                        .collect()
                })
                .unwrap_or_default();
            let loo = loo_record(&form, fit);
            VariantRecord {
                variant: form.variant_name().unwrap_or("base").to_string(),
                rank: place + 1,
                chosen: f == outcome.chosen,
                settings,
                objective: fit.best().objective,
                mean_abs_error_percent_fitted: mean_abs_error_pct(&form, fit, false),
                mean_abs_error_percent_holdout: mean_abs_error_pct(&form, fit, true),
                loo_percent: loo.as_ref().and_then(|l| l.mean_abs_error_percent),
                parameters: fitted_parameters(&form, fit),
                sensor_gain: fitted_gain(&form, fit),
                calibrated_toml: calibrated_name(&form, f == outcome.chosen),
                loo,
            }
        })
        .collect()
}

/// The file name of a fit's calibrated sweep: `calibrated.toml` for the
/// chosen one, `calibrated-<variant>.toml` for the others.
pub fn calibrated_name(form: &Calibration, chosen: bool) -> String {
    match form.variant_name() {
        Some(v) if !chosen => format!("calibrated-{}.toml", file_safe(v)),
        _ => "calibrated.toml".into(),
    }
}

/// A variant's name as a file name's part: letters, digits, `-` and `_`
/// kept, anything else `_`.
fn file_safe(name: &str) -> String {
    name.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// A fit's cross-validation as recorded.
fn loo_record(form: &Calibration, fit: &Fit) -> Option<LooRecord> {
    let loo = fit.loo.as_ref()?;
    let folds = loo
        .folds
        .iter()
        .map(|fold| {
            let best = &fold.trace[fold.best];
            let mut parameters: BTreeMap<String, f64> = form
                .params
                .iter()
                .zip(&best.unit)
                .map(|(p, u)| (p.name().to_string(), p.value(*u)))
                .collect();
            if let (Some(g), Some(x)) = (&form.gain, best.gain) {
                parameters.insert(g.name().to_string(), x);
            }
            FoldRecord {
                lines: fold.rows.iter().map(|&r| form.rows[r].line).collect(),
                objective: best.objective,
                evaluations: fold.trace.len(),
                parameters,
                features: fold
                    .rows
                    .iter()
                    .flat_map(|&r| {
                        form.rows[r]
                            .features
                            .iter()
                            .zip(&best.model[r])
                            .map(|((k, y), m)| feature_at_fit(*k, *y, *m))
                    })
                    .collect(),
            }
        })
        .collect();
    Some(LooRecord {
        mean_abs_error_percent: loo.mean_abs_error_percent,
        folds_done: loo.folds.len(),
        folds_total: loo.folds_total,
        refit_budget: form.fit.refit_budget(form.params.len()),
        folds,
    })
}

fn feature_at_fit(k: usize, measured: f64, model: Option<f64>) -> FeatureAtFit {
    FeatureAtFit {
        feature: FEATURE_COLUMNS[k].0.into(),
        unit: FEATURE_COLUMNS[k].1.into(),
        measured,
        model,
        error_percent: error_pct(model, measured),
    }
}

/// An interval's ends and word, as recorded.
fn interval_fields(i: Option<&Interval>) -> (Option<f64>, Option<f64>, Option<String>) {
    match i {
        Some(i) => (i.low, i.high, Some(i.status.as_str().to_string())),
        None => (None, None, None),
    }
}

/// The fitted gain, when free.
fn fitted_gain(form: &Calibration, fit: &Fit) -> Option<FittedGain> {
    let g = form.gain.as_ref()?;
    let (interval_low, interval_high, interval) =
        interval_fields(fit.intervals.as_ref().and_then(|i| i.gain.as_ref()));
    Some(FittedGain {
        value: fit.best().gain,
        min: g.min,
        max: g.max,
        closed_form: true,
        interval_low,
        interval_high,
        interval,
    })
}

/// Each searched parameter at the fit, with whether the data determine it
/// and its interval.
fn fitted_parameters(cal: &Calibration, fit: &Fit) -> Vec<FittedParameter> {
    let values = values_of(cal, fit);
    cal.params
        .iter()
        .enumerate()
        .map(|(j, p)| {
            let d = fit.determination.get(j);
            let (interval_low, interval_high, interval) =
                interval_fields(fit.intervals.as_ref().and_then(|i| i.params.get(j)));
            FittedParameter {
                key: p.name().into(),
                unit: KEYS[p.key].unit.into(),
                value: values[j],
                min: p.min,
                max: p.max,
                scale: p.scale.into(),
                determined: d.map(|d| d.determined),
                objective_rise_at_5_percent: d.map(|d| d.objective_rise),
                interval_low,
                interval_high,
                interval,
            }
        })
        .collect()
}

/// Every measured row against the model at the fit.
fn rows_at_fit(cal: &Calibration, fit: &Fit) -> Vec<RowAtFit> {
    let best = fit.best();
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
                .map(|((k, y), m)| feature_at_fit(*k, *y, *m))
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
    calibrated_toml_of(cal, outcome.fit())
}

/// `calibrated.toml` of one fit (`cal`: the calibration, its variants not
/// applied): the variant's settings fixed too.
pub fn calibrated_toml_of(cal: &Calibration, fit: &Fit) -> String {
    let cal = &form_of(cal, fit);
    let best = fit.best();
    let mut model: Vec<(usize, Value)> = Vec::new();
    let base = cal.base.case_values(0);
    for (i, origin) in cal.base.origin().iter().enumerate() {
        if *origin == crate::sweep::Origin::Fixed {
            model.push((i, base[i].clone()));
        }
    }
    if let Some(v) = cal.active_variant {
        for (k, x) in &cal.variants[v].settings {
            model.retain(|(m, _)| m != k);
            model.push((*k, x.clone()));
        }
    }
    for (p, x) in cal.params.iter().zip(values_of(cal, fit)) {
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
    let variant = cal
        .variant_name()
        .map_or(String::new(), |v| format!(" (variant `{v}`)"));
    let _ = writeln!(
        out,
        "# Written by `raceway calibrate {}` (raceway {VERSION}): the base model{variant}\n# with the fitted values fixed, objective {:.4e}. Run it with\n# `raceway run` on this file.",
        cal.base.file(),
        best.objective,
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
/// (file units, its unit in the field metadata), the gain, the objective,
/// then (with variants or cross-validation) `variant` and `fold` (the
/// refit's fold, 0-based; null: the full fit): every fit's evaluations,
/// the variants in file order, each fit's then its refits' in fold order.
pub fn trace_batch(cal: &Calibration, outcome: &CalibrationOutcome) -> Result<RecordBatch> {
    let mut fits: Vec<&Fit> = outcome.fits.iter().collect();
    fits.sort_by_key(|f| f.variant);
    // (evaluation, variant, fold)
    let mut trace: Vec<(&crate::calibrate::Evaluation, Option<usize>, Option<usize>)> = Vec::new();
    for fit in &fits {
        trace.extend(fit.trace.iter().map(|e| (e, fit.variant, None)));
        if let Some(loo) = &fit.loo {
            for fold in &loo.folds {
                // The fold's index among all folds of the fit.
                let index = cal
                    .folds()
                    .iter()
                    .position(|f| *f == fold.rows)
                    .unwrap_or(0);
                trace.extend(fold.trace.iter().map(|e| (e, fit.variant, Some(index))));
            }
        }
    }
    let mut fields = vec![
        Field::new("evaluation", DataType::Int64, false),
        Field::new("phase", DataType::Utf8, false),
        Field::new("start", DataType::Int64, true),
    ];
    let mut columns: Vec<ArrayRef> = vec![
        Arc::new(Int64Array::from_iter_values(0..trace.len() as i64)),
        Arc::new(StringArray::from_iter_values(
            trace.iter().map(|(e, _, _)| e.phase.as_str()),
        )),
        Arc::new(Int64Array::from_iter(
            trace.iter().map(|(e, _, _)| e.start.map(|s| s as i64)),
        )),
    ];
    for (j, p) in cal.params.iter().enumerate() {
        fields.push(
            Field::new(p.name(), DataType::Float64, false)
                .with_metadata([("unit", KEYS[p.key].unit)]),
        );
        columns.push(Arc::new(Float64Array::from_iter_values(
            trace.iter().map(|(e, _, _)| p.value(e.unit[j])),
        )));
    }
    if let Some(g) = &cal.gain {
        fields.push(Field::new(g.name(), DataType::Float64, true));
        columns.push(Arc::new(Float64Array::from_iter(
            trace.iter().map(|(e, _, _)| e.gain),
        )));
    }
    fields.push(Field::new("objective", DataType::Float64, false));
    columns.push(Arc::new(Float64Array::from_iter_values(
        trace.iter().map(|(e, _, _)| e.objective),
    )));
    if !cal.variants.is_empty() || cal.fit.cross_validate {
        fields.push(Field::new("variant", DataType::Utf8, true));
        columns.push(Arc::new(StringArray::from_iter(
            trace
                .iter()
                .map(|(_, v, _)| v.map(|v| cal.variants[v].name.as_str())),
        )));
        fields.push(Field::new("fold", DataType::Int64, true));
        columns.push(Arc::new(Int64Array::from_iter(
            trace.iter().map(|(_, _, f)| f.map(|f| f as i64)),
        )));
    }
    RecordBatch::try_new(Arc::new(Schema::new(fields)), columns).context("building the trace table")
}

/// Measured against model, log–log, the fitted and the held-out features
/// as two series and the line model = measured.
pub fn figure(cal: &Calibration, outcome: &CalibrationOutcome) -> Figure {
    let best = outcome.fit().best();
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
    // Each left-out row as its refit predicted it.
    let fit = outcome.fit();
    if let Some(loo) = &fit.loo {
        let points: Vec<(f64, f64)> = loo
            .folds
            .iter()
            .flat_map(|fold| {
                let best = &fold.trace[fold.best];
                fold.rows.iter().flat_map(move |&r| {
                    cal.rows[r]
                        .features
                        .iter()
                        .zip(&best.model[r])
                        .filter_map(|((_, y), m)| m.filter(|m| *m > 0.0).map(|m| (*y, m)))
                })
            })
            .collect();
        if !points.is_empty() {
            series.push(Series {
                label: Some("left out (leave-one-out)".into()),
                points,
                style: Style::Points,
                colour: Some(2),
                variant: 2,
            });
        }
    }
    let variant = form_of(cal, fit)
        .variant_name()
        .map_or(String::new(), |v| format!(", variant {v}"));
    Figure {
        title: format!(
            "{}: measured against calibrated model (objective {:.3e}{variant})",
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

/// The objective along each searched parameter through the chosen fit's
/// best point: the best point and its six probes per parameter
/// ([`PROBE_OFFSETS`]), x the offset from the fit as a fraction of the
/// parameter's range (its scale's unit coordinate), one series per
/// parameter; None without searched parameters or probes.
pub fn profile_figure(cal: &Calibration, outcome: &CalibrationOutcome) -> Option<Figure> {
    let fit = outcome.fit();
    let best = fit.best();
    let probes: Vec<&crate::calibrate::Evaluation> = fit
        .trace
        .iter()
        .filter(|e| e.phase == Phase::Probe)
        .collect();
    let d = cal.params.len();
    if d == 0 || probes.len() != d * PROBE_OFFSETS.len() {
        return None;
    }
    let centre = fit.probe_centre.as_ref()?;
    let series = cal
        .params
        .iter()
        .enumerate()
        .map(|(j, p)| {
            let mut points: Vec<(f64, f64)> = probes
                [j * PROBE_OFFSETS.len()..(j + 1) * PROBE_OFFSETS.len()]
                .iter()
                .map(|e| (e.unit[j] - centre[j], e.objective))
                .chain([(best.unit[j] - centre[j], best.objective)])
                .filter(|(_, y)| *y > 0.0)
                .collect();
            points.sort_by(|a, b| a.0.total_cmp(&b.0));
            points.dedup_by(|a, b| a.0 == b.0);
            Series {
                label: Some(format!("{} ({})", p.name(), KEYS[p.key].unit)),
                points,
                style: Style::LinePoints,
                colour: Some(j),
                variant: 0,
            }
        })
        .collect();
    Some(Figure {
        title: format!(
            "{}: the objective along each parameter through the fit",
            cal.base.name()
        ),
        x_label: "offset from the fit (fraction of the parameter's range, in its scale)".into(),
        y_label: "objective".into(),
        x_log: false,
        y_log: true,
        x_range: None,
        series,
        markers: Vec::new(),
        legend: Vec::new(),
    })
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
    // The files of the calibration this one replaces: those it does not
    // write again (another variant's calibrated-<variant>.toml, a
    // profile.png) are removed once the new set is complete.
    let previous = CalibrationSet::read(dir)?;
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
    let mut files = vec![json_path, trace_path];
    for (f, fit) in outcome.fits.iter().enumerate() {
        let name = calibrated_name(&form_of(cal, fit), f == outcome.chosen);
        files.push(output::write_durably(dir, &name, |file| {
            Ok(file.write_all(calibrated_toml_of(cal, fit).as_bytes())?)
        })?);
    }
    let png = render_png(&figure(cal, outcome), (1000, 600))?;
    files.push(output::write_durably(dir, "calibration.png", |f| {
        Ok(f.write_all(&png)?)
    })?);
    if let Some(profile) = profile_figure(cal, outcome) {
        let png = render_png(&profile, (1000, 600))?;
        files.push(output::write_durably(dir, "profile.png", |f| {
            Ok(f.write_all(&png)?)
        })?);
    }
    output::sync_dir(dir)?;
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
    for old in previous.iter().flat_map(|p| &p.files) {
        if !set.files.iter().any(|f| f.name == old.name) && !old.name.contains('/') {
            let path = dir.join(&old.name);
            std::fs::remove_file(&path)
                .or_else(|e| {
                    if e.kind() == std::io::ErrorKind::NotFound {
                        Ok(())
                    } else {
                        Err(e)
                    }
                })
                .map_err(|e| crate::error::Error::io("removing a replaced file", &path, e))?;
        }
    }
    Ok(files)
}
