//! Sweep files: TOML parsed into wire structs at the boundary, then validated
//! once into a [`Sweep`] whose cases are the cartesian product of its axes.
//!
//! Validation is complete before anything runs: every key, every value and
//! every case's physics (the core's [`CaseParams::new`]) is checked, and the
//! problems are reported together, each with file, line and column.
//!
//! Expansion order: the axes in the order they appear in `[grid]`, the last
//! one varying fastest (as nested loops read top to bottom). A case's
//! `case_id` is its index in that order, so it is stable for a given file.
//! Cases are computed on demand from their id, so a sweep of any size takes
//! the same memory.
//!
//! The sweep file format, and what it expands to: the wire structs and
//! value readers (`wire`, at the boundary), validation (`parse`), the
//! keys and their units ([`keys`]), sampled parameters ([`sample`]), the
//! listing of cases ([`plan`]) and the split into shards ([`shard`]).
//! Entry points: [`load`] (a file) and [`Sweep::parse`] (a string).
//! Imports: only [`crate::text`] and raceway-core; nothing else of the crate.

pub mod cases;
pub mod compare;
pub mod inert;
pub mod init;
pub mod keys;
pub(crate) mod parse;
pub mod plan;
pub mod sample;
pub mod schema;
pub mod shard;
#[cfg(test)]
mod tests;
pub(crate) mod wire;

use std::fmt;
use std::ops::Range;
use std::path::Path;
use std::time::Duration;

use raceway_core::{CaseParams, SolverConfig};

use crate::sweep::keys::{KEYS, Value};
use crate::sweep::sample::Sample;
use crate::sweep::wire::LineIndex;

pub use crate::sweep::cases::CaseTable;
pub use crate::sweep::wire::MAX_AXIS_LEN;

/// Most cases one sweep may have.
pub const MAX_CASES: usize = 10_000_000;
pub use crate::error::{FileError, FileKind, Problem};

/// Where a key's value comes from.
#[derive(Clone, Debug, PartialEq)]
pub enum Origin {
    /// MODEL.md's default.
    Default,
    /// Fixed in `[model]` or `[solver]`.
    Fixed,
    /// A grid axis.
    Axis,
    /// Sampled in `[sample]`.
    Sampled,
    /// A column of the `[cases]` table.
    Cases,
}

/// One grid axis.
#[derive(Clone, Debug, PartialEq)]
pub struct Axis {
    /// Index into [`KEYS`].
    pub key: usize,
    /// Its values, in file order.
    pub values: Vec<Value>,
}

/// `[output]` settings.
#[derive(Clone, Debug, PartialEq)]
pub struct OutputSettings {
    /// Write `spectra.parquet`.
    pub spectra: bool,
    /// Highest frequency written to `spectra.parquet`, Hz (None: all bins).
    pub spectra_max_hz: Option<f64>,
    /// Write `waveforms.parquet` (ÿ of every ok case).
    pub waveforms: bool,
    /// Write `poincare.parquet` (the stroboscopic section of every ok case).
    pub poincare: bool,
}

/// A validated sweep: read through its accessors (it is built only by
/// validation, and its cases' hash is cached).
#[derive(Clone, Debug)]
pub struct Sweep {
    /// Name (also the default results folder).
    name: String,
    /// Free text.
    description: String,
    /// The file as named to the user.
    file: String,
    /// sha256 of the text a run records (the file's bytes, unless its
    /// `[cases]` table is read from a file or given in memory), lower-case
    /// hex.
    sha256: String,
    /// Every key's value before the axes are applied.
    base: Vec<Value>,
    /// Where each key's value comes from.
    origin: Vec<Origin>,
    /// Grid axes in expansion order.
    axes: Vec<Axis>,
    /// `[sample]`, when given (its points vary fastest).
    sample: Option<Sample>,
    /// `[cases]`, when given (its rows vary fastest).
    table: Option<std::sync::Arc<CaseTable>>,
    /// The text a run records when it is not the file's: the file's with
    /// its `[cases]` rows written in.
    recorded_text: Option<String>,
    /// `[output]`.
    output: OutputSettings,
    /// Number of cases (product of the axis lengths, times the sample's n).
    case_count: usize,
    /// The most memory any one case needs (found when its cases were
    /// validated).
    memory: CaseMemory,
    /// The cases' work (found when they were validated).
    work: CaseWork,
    /// [`Sweep::cases_sha256`], once computed.
    cases_hash: std::sync::OnceLock<String>,
    /// Byte span of each key in the file, for messages.
    spans: Vec<Option<Range<usize>>>,
    text_lines: LineIndex,
}

/// The validation of a big sweep reports progress after this long (and
/// then as often; RACEWAY_PROGRESS_AFTER_MS overrides it, for tests).
pub const PROGRESS_AFTER: Duration = Duration::from_secs(1);

/// How far the validation of a sweep's cases has come.
#[derive(Clone, Copy, Debug)]
pub struct Validation {
    /// Cases validated.
    pub done: usize,
    /// Cases in all.
    pub total: usize,
    /// Time since the validation of the cases began.
    pub elapsed: Duration,
}

/// What one case needs in memory, bytes: the largest of a sweep's cases
/// (see [`SolverConfig::workspace_bytes`], [`SolverConfig::result_bytes`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CaseMemory {
    /// A worker's buffers while it runs one batch of such cases.
    pub workspace_bytes: u64,
    /// One finished case waiting to be written.
    pub result_bytes: u64,
}

/// The work of a sweep's cases, in [`shard::cost`]'s units (integration
/// steps × state size), found when its cases were validated: what the run
/// time is estimated from (`run::time`).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CaseWork {
    /// Every case's cost, summed.
    pub total: f64,
    /// The largest one case's.
    pub largest: f64,
}

/// Why one case is invalid.
#[derive(Clone, Debug, PartialEq)]
pub struct CaseProblem {
    /// Where the offending key is set in the file (None for a default).
    pub span: Option<Range<usize>>,
    /// "case 3 (speed_rpm = 600, load_n = -5)".
    pub case: String,
    /// The parameter and what is wrong with it.
    pub detail: String,
}

impl fmt::Display for CaseProblem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.case, self.detail)
    }
}

/// One case, ready to run.
#[derive(Clone, Debug)]
pub struct Case {
    /// Validated physics.
    pub params: CaseParams,
    /// Solver settings.
    pub config: SolverConfig,
}

/// Reads the sweep file at `path` and validates it (see [`Sweep::parse`]);
/// the error names the file and every problem in it.
pub fn load(path: &Path) -> crate::error::Result<Sweep> {
    Ok(load_with_text(path)?.0)
}

/// [`load`], also returning the file's text (which a run records in its
/// manifest).
pub fn load_with_text(path: &Path) -> crate::error::Result<(Sweep, String)> {
    load_with_progress(path, &|_| {})
}

/// [`load_with_text`], reporting the validation's progress (see
/// [`Sweep::parse_with_progress`]).
pub fn load_with_progress(
    path: &Path,
    progress: &(dyn Fn(&Validation) + Sync),
) -> crate::error::Result<(Sweep, String)> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| crate::error::Error::io("reading sweep file", path, e))?;
    let sweep = Sweep::parse_with_progress(&path.display().to_string(), &text, progress)?;
    Ok((sweep, text))
}

impl Sweep {
    /// Name (also the default results folder).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Free text.
    pub fn description(&self) -> &str {
        &self.description
    }

    /// The file as named to the user.
    pub fn file(&self) -> &str {
        &self.file
    }

    /// sha256 of the file's bytes, lower-case hex; for a sweep whose
    /// `[cases]` table is read from a file or given in memory, of the text
    /// a run records ([`Sweep::text_to_record`]), so the table's content is
    /// part of it.
    pub fn sha256(&self) -> &str {
        &self.sha256
    }

    /// Every key's value before the axes are applied ([`KEYS`] order, file
    /// units).
    pub fn base(&self) -> &[Value] {
        &self.base
    }

    /// Where each key's value comes from ([`KEYS`] order).
    pub fn origin(&self) -> &[Origin] {
        &self.origin
    }

    /// Grid axes in expansion order.
    pub fn axes(&self) -> &[Axis] {
        &self.axes
    }

    /// `[sample]`, when given (its points vary fastest).
    pub fn sample(&self) -> Option<&Sample> {
        self.sample.as_ref()
    }

    /// `[cases]`, when given (its rows vary fastest).
    pub fn cases(&self) -> Option<&CaseTable> {
        self.table.as_deref()
    }

    /// The text of the sweep a run records (in its manifest), given the
    /// sweep file's `text`: `text` itself, unless the sweep's `[cases]`
    /// table was read from a file or given in memory; then the text with
    /// the table's rows written in (`row = [ … ]`), which reads back to the
    /// same cases (and the same [`Sweep::sha256`]) with no file.
    pub fn text_to_record<'a>(&'a self, text: &'a str) -> &'a str {
        self.recorded_text.as_deref().unwrap_or(text)
    }

    /// `[output]`.
    pub fn output(&self) -> &OutputSettings {
        &self.output
    }

    /// Number of cases (product of the axis lengths, times the sample's n
    /// or the `[cases]` table's rows).
    pub fn case_count(&self) -> usize {
        self.case_count
    }

    /// The most memory any one case needs (found when its cases were
    /// validated; zero for a sweep parsed without its cases).
    pub fn memory(&self) -> CaseMemory {
        self.memory
    }

    /// The cases' work (found when they were validated; zero for a sweep
    /// parsed without its cases).
    pub fn work(&self) -> CaseWork {
        self.work
    }

    /// Every key's value in case `id` (file units, [`KEYS`] order), with the
    /// keys that do not apply to its method blanked.
    pub fn case_values(&self, id: usize) -> Vec<Value> {
        let mut values = self.base.clone();
        let mut rest = id;
        if let Some(sample) = &self.sample {
            let point = rest % sample.n;
            rest /= sample.n;
            for (j, p) in sample.params.iter().enumerate() {
                values[p.key] = Value::Real(sample.value(point, j));
            }
        }
        if let Some(table) = &self.table {
            let row = rest % table.rows();
            rest /= table.rows();
            for (c, &key) in table.columns().iter().enumerate() {
                values[key] = table.value(row, c).clone();
            }
        }
        for axis in self.axes.iter().rev() {
            let n = axis.values.len();
            values[axis.key] = axis.values[rest % n].clone();
            rest /= n;
        }
        keys::blank_inapplicable(&mut values);
        values
    }

    /// "case 3 (speed_rpm = 600, load_n = 500)": the varying values of case
    /// `id` (with its `[cases]` row first: "case 3 (conditions.csv row 4
    /// (line 5): speed_rpm = 600)").
    pub fn describe_case(&self, id: usize) -> String {
        let values = self.case_values(id);
        let axes: Vec<String> = self
            .varying_keys()
            .into_iter()
            .map(|k| format!("{} = {}", KEYS[k].name, values[k]))
            .collect();
        let row = self
            .table
            .as_ref()
            .map(|t| format!("{}: ", t.row_name(self.table_row(id))));
        match (axes.is_empty(), row) {
            (true, _) => format!("case {id}"),
            (false, None) => format!("case {id} ({})", axes.join(", ")),
            (false, Some(row)) => format!("case {id} ({row}{})", axes.join(", ")),
        }
    }

    /// The `[cases]` row (0-based) of case `id` (0 without a table).
    pub fn table_row(&self, id: usize) -> usize {
        let points = self.sample.as_ref().map_or(1, |s| s.n);
        self.table.as_ref().map_or(0, |t| (id / points) % t.rows())
    }

    /// The keys that vary between cases: the grid axes in expansion order,
    /// then the sampled parameters in file order, or the `[cases]` columns
    /// in the table's order.
    pub fn varying_keys(&self) -> Vec<usize> {
        let mut keys: Vec<usize> = self.axes.iter().map(|a| a.key).collect();
        if let Some(s) = &self.sample {
            keys.extend(s.params.iter().map(|p| p.key));
        }
        if let Some(t) = &self.table {
            keys.extend(t.columns());
        }
        keys
    }

    /// "file:line:col" of where `key` is set, or "" for a default.
    fn key_at(&self, key: usize) -> Option<Range<usize>> {
        self.spans[key].clone()
    }

    /// Where `key` is set for case `id`: its cell, for a column of inline
    /// `[[cases.row]]` tables; else [`Sweep::key_at`].
    fn key_at_in_case(&self, key: usize, id: usize) -> Option<Range<usize>> {
        self.table
            .as_ref()
            .and_then(|t| {
                t.column_of(key)
                    .and_then(|c| t.cell_span(self.table_row(id), c))
            })
            .or_else(|| self.key_at(key))
    }

    /// Builds and validates case `id`.
    pub fn case(&self, id: usize) -> Result<Case, CaseProblem> {
        let values = self.case_values(id);
        let (spec, mut config) = keys::assemble(&values, self.output.spectra);
        config.keep_signals = self.output.waveforms;
        // A problem with a key the file does not set has no place in the
        // file: it names the key and says its default applies.
        let problem = |key: Option<usize>, detail: String| CaseProblem {
            span: key.and_then(|i| self.key_at_in_case(i, id)),
            case: self.describe_case(id),
            detail: match key {
                Some(i) if self.origin[i] == Origin::Default => format!(
                    "{detail} (`{}` is not set in the file: its default applies)",
                    KEYS[i].name
                ),
                _ => detail,
            },
        };
        match CaseParams::new(spec) {
            // The core's own checks of the solver settings for this case
            // (ranges; an RK4 step must divide the internal sample period).
            Ok(params) => match config.check(&params) {
                Ok(()) => Ok(Case { params, config }),
                Err(e) => {
                    let key = SolverConfig::error_setting(&e).and_then(keys::index);
                    Err(problem(key, e.to_string()))
                }
            },
            Err(e) => {
                // In the file's words: sweep keys, the values as written,
                // bounds in the keys' units.
                let written = |i: usize| {
                    let shown = match &values[i] {
                        Value::Real(x) => keys::fmt_real(*x),
                        other => other.to_string(),
                    };
                    if self.origin[i] == Origin::Default {
                        format!("{shown} (default)")
                    } else {
                        shown
                    }
                };
                let detail = keys::param_error_in_file_terms(&e, &written);
                // The place: the offending key where the file sets it, else
                // a key its bound names that the file sets (the 70 mm balls
                // that a default pitch cannot hold).
                let involved = keys::param_error_keys(&e);
                let key = involved
                    .iter()
                    .copied()
                    .find(|&i| self.origin[i] != Origin::Default)
                    .or(involved.first().copied());
                Err(problem(key, detail))
            }
        }
    }

    /// The line where the key is set (None for defaults).
    pub fn line_of(&self, key: usize) -> Option<usize> {
        self.spans[key]
            .as_ref()
            .map(|s| self.text_lines.at(s.start).0)
    }
}
