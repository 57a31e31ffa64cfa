//! A results folder read back for analysis: every column of
//! `cases.parquet` by name (numbers and words), its units and varying keys
//! (from `summary.json`), and the long tables grouped by case.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use anyhow::{Context, anyhow};
use arrow::array::{Array, AsArray, RecordBatch};
use arrow::datatypes::{DataType, Float64Type, Int64Type};

use crate::error::{Error, Result};
use crate::store::integrity;
use crate::store::output::LongTable;
use crate::store::results;
use crate::store::summary::{ParameterScale, SUMMARY, Summary};
use crate::sweep::keys::{self, KEYS};

/// A column of `cases.parquet`, as read.
#[derive(Clone, Debug)]
pub enum Column {
    /// Numbers (Int64 columns are widened).
    Num(Vec<Option<f64>>),
    /// Words.
    Text(Vec<Option<String>>),
}

/// A results folder, read for plotting.
#[derive(Debug)]
pub struct Results {
    /// The folder.
    pub dir: PathBuf,
    /// summary.json (None when absent).
    pub summary: Option<Summary>,
    /// case_id of each row.
    pub ids: Vec<usize>,
    /// Every column by name.
    pub columns: BTreeMap<String, Column>,
    /// Unit of each column (Arrow field metadata).
    pub units: BTreeMap<String, String>,
    /// Keys that vary between cases, in the sweep's order.
    pub varying: Vec<String>,
    /// Of those, the ones that were sampled (continuous).
    pub sampled: Vec<String>,
    /// Sampled keys on a log scale.
    pub log_sampled: Vec<String>,
}

/// `return Err(`[`Error::InvalidArgument`]`)` of `--where`, the message `format!`ted.
macro_rules! where_invalid {
    ($($arg:tt)*) => {
        return Err(Error::invalid_argument("--where", format!($($arg)*)))
    };
}

fn num_column(batch: &RecordBatch, name: &str) -> Option<Vec<Option<f64>>> {
    let a = batch.column_by_name(name)?;
    match a.data_type() {
        DataType::Float64 => Some(a.as_primitive::<Float64Type>().iter().collect()),
        DataType::Int64 => Some(
            a.as_primitive::<Int64Type>()
                .iter()
                .map(|v| v.map(|x| x as f64))
                .collect(),
        ),
        _ => None,
    }
}

impl Results {
    /// Reads `dir/cases.parquet` and `dir/summary.json`, once the folder
    /// is found finished and whole ([`integrity::check_folder`]: every final
    /// file of its sweep and as its run wrote it).
    pub fn read(dir: &Path) -> Result<Results> {
        integrity::check_folder(dir)?;
        let cases = dir.join("cases.parquet");
        if !cases.exists() {
            return Err(Error::damaged(
                &cases,
                format!(
                    "{} has no cases.parquet: is it a results folder of `raceway run`?",
                    dir.display()
                ),
            ));
        }
        let batch = results::read_cases(&cases)?.file.batch;
        let summary = match std::fs::read_to_string(dir.join(SUMMARY)) {
            Ok(text) => Some(Summary::parse(&text).context("reading summary.json")?),
            Err(_) => None,
        };
        let mut columns = BTreeMap::new();
        let mut units = BTreeMap::new();
        for field in batch.schema().fields() {
            let name = field.name().clone();
            if let Some(u) = field.metadata().get("unit") {
                units.insert(name.clone(), u.clone());
            }
            let col = match field.data_type() {
                DataType::Utf8 => Column::Text(
                    batch
                        .column_by_name(&name)
                        .map(|a| {
                            a.as_string::<i32>()
                                .iter()
                                .map(|s| s.map(str::to_string))
                                .collect()
                        })
                        .unwrap_or_default(),
                ),
                _ => match num_column(&batch, &name) {
                    Some(v) => Column::Num(v),
                    None => continue,
                },
            };
            columns.insert(name, col);
        }
        let ids: Vec<usize> = match columns.get("case_id") {
            Some(Column::Num(v)) => v.iter().map(|x| x.unwrap_or(0.0) as usize).collect(),
            _ => return Err(anyhow!("cases.parquet has no case_id column").into()),
        };
        // The sweep's own order of its varying keys (axes, then sampled),
        // then any other key column that varies (e.g. merged results).
        let mut varying: Vec<String> = Vec::new();
        let mut sampled = Vec::new();
        let mut log_sampled = Vec::new();
        if let Some(s) = &summary {
            varying.extend(s.axes.iter().map(|a| a.key.clone()));
            for p in s.sample.iter().flat_map(|sm| &sm.parameters) {
                varying.push(p.key.clone());
                sampled.push(p.key.clone());
                if p.scale == ParameterScale::Log {
                    log_sampled.push(p.key.clone());
                }
            }
        }
        let mut results = Results {
            dir: dir.to_path_buf(),
            summary,
            ids,
            columns,
            units,
            varying,
            sampled,
            log_sampled,
        };
        for k in KEYS {
            if !results.varying.iter().any(|v| v == k.name) && results.distinct(k.name).len() > 1 {
                results.varying.push(k.name.to_string());
            }
        }
        let varying = std::mem::take(&mut results.varying);
        results.varying = varying
            .into_iter()
            .filter(|k| results.distinct(k).len() > 1)
            .collect();
        Ok(results)
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.ids.len()
    }

    /// Whether the folder holds no case.
    pub fn is_empty(&self) -> bool {
        self.ids.is_empty()
    }

    /// Row of case `id`.
    pub fn row_of(&self, id: usize) -> Option<usize> {
        self.ids.iter().position(|&i| i == id)
    }

    /// Numeric value of `col` in `row`.
    pub fn num(&self, col: &str, row: usize) -> Option<f64> {
        match self.columns.get(col)? {
            Column::Num(v) => v[row],
            Column::Text(_) => None,
        }
    }

    /// `col` in `row` as display text.
    pub fn text(&self, col: &str, row: usize) -> String {
        match self.columns.get(col) {
            Some(Column::Num(v)) => v[row].map_or_else(|| "-".into(), keys::fmt_real),
            Some(Column::Text(v)) => v[row].clone().unwrap_or_else(|| "-".into()),
            None => "-".into(),
        }
    }

    /// Whether case in `row` ran ok.
    pub fn ok(&self, row: usize) -> bool {
        self.text("status", row) == "ok"
    }

    /// Distinct display values of `col`, in first-seen order.
    pub fn distinct(&self, col: &str) -> Vec<String> {
        let mut seen: Vec<String> = Vec::new();
        if !self.columns.contains_key(col) {
            return seen;
        }
        for r in 0..self.len() {
            let t = self.text(col, r);
            if !seen.contains(&t) {
                seen.push(t);
            }
        }
        seen
    }

    /// "speed_rpm = 600, defect_amplitude_um = 10".
    pub fn describe(&self, row: usize) -> String {
        self.varying
            .iter()
            .map(|k| format!("{k} = {}", self.text(k, row)))
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// The unit of a column for an axis label: "speed_rpm (rpm)".
    pub fn label(&self, col: &str) -> String {
        match self.units.get(col).map(String::as_str) {
            None | Some("") | Some("1") => format!("{col} (1)"),
            Some(u) => format!("{col} ({})", pretty_unit(u)),
        }
    }

    /// Rows matching `--case` / `--where`; all rows when neither is given
    /// (a case or a condition that matches nothing:
    /// [`Error::InvalidArgument`]).
    pub fn select(&self, case: Option<usize>, filter: Option<&str>) -> Result<Vec<usize>> {
        let mut rows: Vec<usize> = (0..self.len()).collect();
        if let Some(id) = case {
            match self.row_of(id) {
                Some(r) => rows = vec![r],
                None => {
                    return Err(Error::invalid_argument(
                        "--case",
                        format!(
                            "no case {id} in {} (case_id 0..{})",
                            self.dir.display(),
                            self.len()
                        ),
                    ));
                }
            }
        }
        if let Some(filter) = filter {
            for cond in filter.split(',').map(str::trim).filter(|c| !c.is_empty()) {
                let Some((k, v)) = cond.split_once('=') else {
                    where_invalid!(
                        "--where: `{cond}` is not KEY=VALUE (e.g. speed_rpm=1200,defect_amplitude_um=10)"
                    );
                };
                let (k, v) = (k.trim(), v.trim().trim_matches('"'));
                let Some(col) = self.columns.get(k) else {
                    where_invalid!(
                        "--where: no column `{k}` in cases.parquet{}; the varying keys are: {}",
                        crate::text::closest(k, self.columns.keys().map(String::as_str))
                            .map(|c| format!(" (did you mean `{c}`?)"))
                            .unwrap_or_default(),
                        self.varying.join(", ")
                    );
                };
                rows.retain(|&r| match col {
                    Column::Num(vals) => match (vals[r], v.parse::<f64>()) {
                        (Some(a), Ok(b)) => (a - b).abs() <= 1e-9 * b.abs().max(1e-300),
                        _ => false,
                    },
                    Column::Text(vals) => vals[r].as_deref() == Some(v),
                });
            }
            if rows.is_empty() {
                where_invalid!(
                    "--where {filter}: no case matches; values of the varying keys: {}",
                    self.varying
                        .iter()
                        .map(|k| {
                            let d = self.distinct(k);
                            if d.len() > 8 {
                                format!("{k} ({} values)", d.len())
                            } else {
                                format!("{k} in [{}]", d.join(", "))
                            }
                        })
                        .collect::<Vec<_>>()
                        .join("; ")
                );
            }
        }
        Ok(rows)
    }
}

/// "m/s^2" → "m/s²", "um" → "µm".
pub fn pretty_unit(u: &str) -> String {
    match u {
        "um" => "µm".into(),
        "m/s^2" => "m/s²".into(),
        "(m/s^2)^2" => "(m/s²)²".into(),
        other => other.into(),
    }
}

/// One case's spectra as stored in `spectra.parquet`.
#[derive(Clone, Debug, Default)]
pub struct CaseSpectrum {
    /// Bin frequencies, Hz.
    pub freq_hz: Vec<f64>,
    /// Amplitude spectrum, m/s².
    pub amp_ms2: Vec<f64>,
    /// Squared-envelope spectrum, (m/s²)².
    pub env_amp_ms2sq: Vec<f64>,
}

/// Reads the long table `table` of the folder `dir` (`case_id` + numeric
/// columns) grouped by case, once the folder is checked
/// ([`integrity::check_folder`], done once per process); a row of a case
/// the folder's `cases.parquet` does not hold is refused.
fn read_long(dir: &Path, table: LongTable, cols: &[&str]) -> Result<HashMap<usize, Vec<Vec<f64>>>> {
    integrity::check_folder(dir)?;
    let path = &dir.join(table.file());
    let batch = read_long_of_folder(dir, table)?;
    let ids = num_column(&batch, "case_id").context("no case_id column")?;
    let data: Vec<Vec<Option<f64>>> = cols
        .iter()
        .map(|c| {
            num_column(&batch, c).with_context(|| format!("{}: no column {c}", path.display()))
        })
        .collect::<anyhow::Result<_>>()?;
    let mut out: HashMap<usize, Vec<Vec<f64>>> = HashMap::new();
    for (r, id) in ids.iter().enumerate() {
        let entry = out
            .entry(id.unwrap_or(0.0) as usize)
            .or_insert_with(|| vec![Vec::new(); cols.len()]);
        for (j, col) in data.iter().enumerate() {
            entry[j].push(col[r].unwrap_or(f64::NAN));
        }
    }
    Ok(out)
}

/// `dir`'s long table `table`, read whole and [`results::conform`]ed; a
/// row of a case the folder's `cases.parquet` does not hold is refused.
/// (The caller has checked the folder.)
fn read_long_of_folder(dir: &Path, table: LongTable) -> Result<RecordBatch> {
    let path = &dir.join(table.file());
    let batch = results::read_long_table(path, table)?;
    let ids = num_column(&batch, "case_id").context("no case_id column")?;
    let cases_path = dir.join("cases.parquet");
    let folder_ids: std::collections::BTreeSet<i64> =
        results::case_id_column(&cases_path)?.into_iter().collect();
    if let Some(foreign) = ids
        .iter()
        .flatten()
        .map(|&id| id as i64)
        .find(|id| !folder_ids.contains(id))
    {
        return Err(Error::damaged(
            path,
            format!(
                "{}: holds {} rows of case {foreign}, which {} does not have: it is not this \
             folder's {} file; put back the one its run wrote, or run the sweep again into this \
             folder with --force",
                path.display(),
                table.name(),
                cases_path.display(),
                table.name()
            ),
        ));
    }
    Ok(batch)
}

/// `spectra.parquet` by case, or None when the run did not write it.
pub fn read_spectra(dir: &Path) -> Result<Option<HashMap<usize, CaseSpectrum>>> {
    let path = dir.join("spectra.parquet");
    if !path.exists() {
        return Ok(None);
    }
    let long = read_long(
        dir,
        LongTable::Spectra,
        &["freq_hz", "amp_ms2", "env_amp_ms2sq"],
    )?;
    Ok(Some(
        long.into_iter()
            .map(|(id, mut v)| {
                let env = v.pop().unwrap_or_default();
                let amp = v.pop().unwrap_or_default();
                let freq = v.pop().unwrap_or_default();
                (
                    id,
                    CaseSpectrum {
                        freq_hz: freq,
                        amp_ms2: amp,
                        env_amp_ms2sq: env,
                    },
                )
            })
            .collect(),
    ))
}

/// Waveforms by case: (t_s, accel_y_ms2).
pub type Waveforms = HashMap<usize, (Vec<f64>, Vec<f64>)>;

/// `waveforms.parquet` by case.
pub fn read_waveforms(dir: &Path) -> Result<Option<Waveforms>> {
    let path = dir.join("waveforms.parquet");
    if !path.exists() {
        return Ok(None);
    }
    let long = read_long(dir, LongTable::Waveforms, &["t_s", "accel_y_ms2"])?;
    Ok(Some(
        long.into_iter()
            .map(|(id, mut v)| {
                let a = v.pop().unwrap_or_default();
                let t = v.pop().unwrap_or_default();
                (id, (t, a))
            })
            .collect(),
    ))
}

/// `poincare.parquet` by case: the section's y values, µm.
pub fn read_sections(dir: &Path) -> Result<Option<HashMap<usize, Vec<f64>>>> {
    let path = dir.join("poincare.parquet");
    if !path.exists() {
        return Ok(None);
    }
    let long = read_long(dir, LongTable::Poincare, &["y_um"])?;
    Ok(Some(
        long.into_iter()
            .map(|(id, mut v)| (id, v.pop().unwrap_or_default()))
            .collect(),
    ))
}

impl crate::store::output::Tables {
    /// Reads every table of the finished results folder `dir`, once it is
    /// found whole ([`integrity::check_folder`]), each [`results::conform`]ed
    /// to raceway's schema (a file another writer rewrote reads as raceway's).
    pub fn read(dir: &Path) -> Result<crate::store::output::Tables> {
        integrity::check_folder(dir)?;
        let cases_path = dir.join("cases.parquet");
        if !cases_path.exists() {
            return Err(Error::damaged(
                &cases_path,
                format!(
                    "{}: not found: {} is not a finished results folder; run the sweep into it \
                     (raceway run SWEEP.toml --out {})",
                    cases_path.display(),
                    dir.display(),
                    dir.display()
                ),
            ));
        }
        let cases = results::read_cases(&cases_path)?.file.batch;
        let failed = match cases.column_by_name("status") {
            Some(status) => status
                .as_string::<i32>()
                .iter()
                .filter(|s| *s == Some("failed"))
                .count(),
            None => 0,
        };
        let long = |table: LongTable| -> Result<Option<RecordBatch>> {
            if dir.join(table.file()).exists() {
                Ok(Some(read_long_of_folder(dir, table)?))
            } else {
                Ok(None)
            }
        };
        Ok(crate::store::output::Tables {
            cases,
            spectra: long(LongTable::Spectra)?,
            waveforms: long(LongTable::Waveforms)?,
            poincare: long(LongTable::Poincare)?,
            failed,
            interrupted: false,
        })
    }
}
