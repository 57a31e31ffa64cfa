//! `calibration.json`, a calibration folder's record of its fit (written by
//! `raceway calibrate`, read by `raceway report`), as the typed
//! [`CalibrationRecord`]. The file's text: every object's keys sorted (the
//! layout of raceway before the type, kept: [`CalibrationRecord::to_json`]),
//! two-space indented.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{Context, Result};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::store::summary::ParameterScale;

/// The calibration record's file name.
pub const CALIBRATION_JSON: &str = "calibration.json";

/// `calibration.json`: the calibration file, the fitted parameters, every
/// measured row's errors at the fit, and what the search cost.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct CalibrationRecord {
    /// The calibration's (base sweep's) name.
    pub name: String,
    /// The calibration file as named.
    pub file: String,
    /// sha256 of the calibration file, hex.
    pub file_sha256: String,
    /// The calibration file's text.
    pub file_text: String,
    /// raceway's version.
    pub raceway_version: String,
    /// The git commit raceway was built from.
    pub git_commit: String,
    /// This calibration's id (also in its calibration-set.json). Absent in
    /// folders of raceway before the set.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub run_id: Option<String>,
    /// The objective at the fit.
    pub objective: f64,
    /// What the objective is.
    pub objective_definition: String,
    /// Each searched parameter at the fit.
    pub parameters: Vec<FittedParameter>,
    /// The sensor gain, when it is fitted (in closed form).
    #[serde(default)]
    pub sensor_gain: Option<FittedGain>,
    /// The objective rise above which a parameter counts as determined.
    pub determined_threshold: f64,
    /// Every measured row, in file order.
    pub rows: Vec<RowAtFit>,
    /// Mean |error| over the fitted rows' features, % (null: none).
    pub mean_abs_error_percent_fitted: Option<f64>,
    /// Mean |error| over the held-out rows' features, % (null: none).
    pub mean_abs_error_percent_holdout: Option<f64>,
    /// Objective evaluations made.
    pub evaluations: usize,
    /// Cases run (evaluations × rows).
    pub cases_run: usize,
    /// Wall time of the search, s.
    pub wall_s: f64,
    /// Evaluations per second of `wall_s`.
    pub evaluations_per_s: f64,
    /// Whether the search was stopped before its budget.
    pub interrupted: bool,
    /// The search's settings.
    pub fit: FitRecord,
}

/// One searched parameter at the fit.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct FittedParameter {
    /// The key.
    pub key: String,
    /// Its unit.
    pub unit: String,
    /// The fitted value, file units.
    pub value: f64,
    /// Lower bound of the search, file units.
    pub min: f64,
    /// Upper bound of the search, file units.
    pub max: f64,
    /// How the search maps its unit coordinate to the range.
    pub scale: ParameterScale,
    /// Whether the data determine it (null: not assessed).
    pub determined: Option<bool>,
    /// The objective's rise at ±5 % of the range from the fit (null: not
    /// assessed).
    pub objective_rise_at_5_percent: Option<f64>,
}

/// The fitted sensor gain.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct FittedGain {
    /// The gain at the fit (null when no row had a model value).
    pub value: Option<f64>,
    /// Lower bound.
    pub min: f64,
    /// Upper bound.
    pub max: f64,
    /// Always true: the gain is solved in closed form, not searched.
    pub closed_form: bool,
}

/// One measured row at the fit.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct RowAtFit {
    /// Its line in the calibration file.
    pub line: usize,
    /// Whether it is held out of the fit.
    pub holdout: bool,
    /// Why its case failed at the fit (null: it ran).
    pub error: Option<String>,
    /// Its conditions (key → value, file units).
    pub conditions: BTreeMap<String, serde_json::Value>,
    /// Each measured feature against the model's.
    pub features: Vec<FeatureAtFit>,
}

/// One measured feature of a row against the model's at the fit.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct FeatureAtFit {
    /// The feature column.
    pub feature: String,
    /// Its unit.
    pub unit: String,
    /// The measured value.
    pub measured: f64,
    /// The model's value (null: the case failed).
    pub model: Option<f64>,
    /// 100 (model − measured)/measured, % (null: no model value).
    pub error_percent: Option<f64>,
}

/// The search's settings (the file's `[fit]`).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub struct FitRecord {
    /// The seed of the start design.
    pub seed: u64,
    /// Starts of the design.
    pub starts: usize,
    /// Starts refined by Nelder–Mead.
    pub refine: usize,
    /// Evaluation budget.
    pub budget: usize,
}

impl CalibrationRecord {
    /// The record as the file holds it: every object's keys sorted (the
    /// text of raceway before this type).
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::to_value(self).unwrap_or_default()
    }

    /// Reads `dir/calibration.json`.
    pub fn read(dir: &Path) -> Result<CalibrationRecord> {
        let path = dir.join(CALIBRATION_JSON);
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("reading {}", path.display()))?;
        serde_json::from_str(&text).map_err(|e| match e.classify() {
            serde_json::error::Category::Data => anyhow::anyhow!(
                "parsing {}: not a raceway calibration.json: {e}",
                path.display()
            ),
            _ => anyhow::anyhow!("parsing {}: {e}", path.display()),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// calibration.json as raceway wrote it before the type (format 1), of
    /// `raceway calibrate sweeps/paper-calibration.toml`.
    const TODAYS: &str = include_str!("../../tests/fixtures/format-1/calibration.json");

    #[test]
    fn todays_calibration_reads_and_writes_back_the_same_json() {
        let record: CalibrationRecord = serde_json::from_str(TODAYS).unwrap();
        let value: serde_json::Value = serde_json::from_str(TODAYS).unwrap();
        assert_eq!(record.to_json(), value);
        let written = serde_json::to_string_pretty(&record.to_json()).unwrap() + "\n";
        assert!(written == TODAYS, "the text differs:\n{written}");
    }

    #[test]
    fn todays_calibration_has_its_fields() {
        let record: CalibrationRecord = serde_json::from_str(TODAYS).unwrap();
        assert_eq!(record.file, "paper-calibration.toml");
        assert!(record.file_text.contains("[[measured]]"));
        assert!(record.run_id.is_some());
        assert!(!record.parameters.is_empty());
        assert!(
            record
                .parameters
                .iter()
                .all(|p| p.min <= p.value && p.value <= p.max)
        );
        assert!(!record.rows.is_empty());
        assert!(record.rows.iter().all(|r| !r.features.is_empty()));
        assert_eq!(record.cases_run, record.evaluations * record.rows.len());
        assert!(record.objective.is_finite() && record.objective >= 0.0);
    }
}
