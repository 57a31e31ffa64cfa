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
    /// The chosen `[[variant]]` (absent: the file has none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub variant: Option<String>,
    /// What the parameters' intervals rest on (MODEL.md §10; absent when
    /// a stop came before the probes, or in folders of raceway before
    /// intervals).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub intervals: Option<IntervalsRecord>,
    /// The chosen fit's leave-one-out cross-validation (absent: none ran).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub loo: Option<LooRecord>,
    /// Every variant, best first (absent: the file has none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ranking: Option<Vec<VariantRecord>>,
}

/// What the 95 % intervals rest on: s² = Σ r²/(m − p), covariance
/// s² (JᵀJ)⁻¹, Student's t with m − p degrees of freedom.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct IntervalsRecord {
    /// The intervals' confidence (0.95).
    pub confidence: f64,
    /// m: fitted residuals (features of fitted rows).
    pub residuals: usize,
    /// p: free parameters (searched, and the gain when free).
    pub parameters: usize,
    /// s, the residuals' standard deviation (null when m ≤ p).
    pub residual_sd: Option<f64>,
    /// t(0.975; m − p) (null when m ≤ p).
    pub t_quantile: Option<f64>,
    /// The Jacobian's central-difference step, fraction of each range.
    pub jacobian_step: f64,
}

/// A fit's leave-one-out cross-validation (MODEL.md §10).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct LooRecord {
    /// Mean |error| % of the left-out rows' features, each predicted by
    /// the fit without it (null: no fold done).
    pub mean_abs_error_percent: Option<f64>,
    /// Folds done (a stop may leave some out).
    pub folds_done: usize,
    /// Folds in all (fitted rows; rows of the same conditions together).
    pub folds_total: usize,
    /// Most evaluations of one refit.
    pub refit_budget: usize,
    /// Each fold done.
    pub folds: Vec<FoldRecord>,
}

/// One refit without a fold's rows, and its prediction of them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct FoldRecord {
    /// The left-out rows' lines in the calibration file.
    pub lines: Vec<usize>,
    /// The refit's objective (over the other fitted rows).
    pub objective: f64,
    /// The refit's evaluations.
    pub evaluations: usize,
    /// The refit's parameters (key → value, file units; the gain too when
    /// free).
    pub parameters: BTreeMap<String, f64>,
    /// The left-out features against the refit's predictions.
    pub features: Vec<FeatureAtFit>,
}

/// One `[[variant]]`'s fit, as ranked.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct VariantRecord {
    /// Its name.
    pub variant: String,
    /// Its place, 1 = best (by loo when every variant has one, else by the
    /// objective).
    pub rank: usize,
    /// Whether it is the chosen one (`calibrated.toml`).
    pub chosen: bool,
    /// The `[model]` keys it sets (key → value, file units).
    pub settings: BTreeMap<String, serde_json::Value>,
    /// Its objective at its fit.
    pub objective: f64,
    /// Mean |error| over the fitted rows' features, % (null: none).
    pub mean_abs_error_percent_fitted: Option<f64>,
    /// Mean |error| over the held-out rows' features, % (null: none).
    pub mean_abs_error_percent_holdout: Option<f64>,
    /// Its leave-one-out error, % (null: no cross-validation).
    pub loo_percent: Option<f64>,
    /// Its fitted parameters.
    pub parameters: Vec<FittedParameter>,
    /// Its gain, when free.
    pub sensor_gain: Option<FittedGain>,
    /// Its sweep file of the fitted values, in the folder.
    pub calibrated_toml: String,
    /// Its cross-validation (null: none ran).
    pub loo: Option<LooRecord>,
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
    /// The 95 % interval's lower end, file units (absent: not determined).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub interval_low: Option<f64>,
    /// The 95 % interval's upper end, file units (absent: not determined).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub interval_high: Option<f64>,
    /// What the interval says: "determined", "singular", "wider than the
    /// bounds", "no degrees of freedom", "a case failed" (absent: not
    /// assessed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub interval: Option<String>,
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
    /// The 95 % interval's lower end (absent: not determined).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub interval_low: Option<f64>,
    /// The 95 % interval's upper end (absent: not determined).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub interval_high: Option<f64>,
    /// What the interval says (as a parameter's; absent: not assessed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub interval: Option<String>,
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
