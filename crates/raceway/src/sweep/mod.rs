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

pub mod keys;
pub mod plan;
pub mod sample;
pub mod shard;

use std::collections::BTreeMap;
use std::fmt;
use std::ops::Range;

use raceway_core::{CaseParams, SolverConfig};
use serde::Deserialize;
use sha2::{Digest, Sha256};
use toml::Spanned;

use crate::sweep::keys::{KEYS, Kind, Section, Value};
use crate::sweep::sample::Sample;
use crate::text::closest;

/// Most values one axis may have.
pub const MAX_AXIS_LEN: usize = 1_000_000;
/// Most cases one sweep may have.
pub const MAX_CASES: usize = 10_000_000;
/// Case errors reported in full before "and N more".
const MAX_CASE_PROBLEMS: usize = 5;

/// Top-level keys of a sweep file.
const TOP_KEYS: &[&str] = &[
    "name",
    "description",
    "model",
    "grid",
    "sample",
    "solver",
    "output",
];
/// Keys of `[output]`.
const OUTPUT_KEYS: &[&str] = &["spectra", "spectra_max_hz", "waveforms", "poincare"];
/// Keys of a range axis.
const RANGE_KEYS: &[&str] = &["start", "stop", "num", "step"];

type WireTable = BTreeMap<Spanned<String>, Spanned<toml::Value>>;

/// The file as written (boundary type; validated into [`Sweep`]).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct WireSweep {
    name: Spanned<String>,
    description: Option<String>,
    model: Option<WireTable>,
    grid: Option<WireTable>,
    sample: Option<Spanned<WireTable>>,
    solver: Option<WireTable>,
    output: Option<WireOutput>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct WireOutput {
    spectra: Option<bool>,
    spectra_max_hz: Option<Spanned<f64>>,
    waveforms: Option<bool>,
    poincare: Option<bool>,
}

/// One problem in a sweep file.
#[derive(Clone, Debug, PartialEq)]
pub struct Problem {
    /// 1-based line and column, when known.
    pub at: Option<(usize, usize)>,
    /// What is wrong and what is allowed.
    pub message: String,
}

/// Everything wrong with a sweep file.
#[derive(Clone, Debug, PartialEq)]
pub struct SweepError {
    /// The file, as named to the user.
    pub file: String,
    /// The problems, in file order where possible.
    pub problems: Vec<Problem>,
}

impl fmt::Display for SweepError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let n = self.problems.len();
        write!(
            f,
            "invalid sweep file {} ({n} problem{}); nothing was run",
            self.file,
            if n == 1 { "" } else { "s" }
        )?;
        for p in &self.problems {
            match p.at {
                Some((line, col)) => write!(f, "\n  {}:{line}:{col}: {}", self.file, p.message)?,
                None => write!(f, "\n  {}: {}", self.file, p.message)?,
            }
        }
        Ok(())
    }
}

impl std::error::Error for SweepError {}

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

/// A validated sweep.
#[derive(Clone, Debug)]
pub struct Sweep {
    /// Name (also the default results folder).
    pub name: String,
    /// Free text.
    pub description: String,
    /// The file as named to the user.
    pub file: String,
    /// sha256 of the file's bytes, lower-case hex.
    pub sha256: String,
    /// Every key's value before the axes are applied.
    pub base: Vec<Value>,
    /// Where each key's value comes from.
    pub origin: Vec<Origin>,
    /// Grid axes in expansion order.
    pub axes: Vec<Axis>,
    /// `[sample]`, when given (its points vary fastest).
    pub sample: Option<Sample>,
    /// `[output]`.
    pub output: OutputSettings,
    /// Number of cases (product of the axis lengths, times the sample's n).
    pub case_count: usize,
    /// Byte span of each key in the file, for messages.
    spans: Vec<Option<Range<usize>>>,
    text_lines: LineIndex,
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

/// Byte offset to line and column.
#[derive(Clone, Debug)]
struct LineIndex {
    starts: Vec<usize>,
    text: String,
}

impl LineIndex {
    fn new(text: &str) -> LineIndex {
        let mut starts = vec![0];
        starts.extend(text.match_indices('\n').map(|(i, _)| i + 1));
        LineIndex {
            starts,
            text: text.to_string(),
        }
    }

    fn at(&self, offset: usize) -> (usize, usize) {
        let offset = offset.min(self.text.len());
        let line = self.starts.partition_point(|&s| s <= offset);
        let start = self.starts[line - 1];
        let col = self.text[start..offset].chars().count() + 1;
        (line, col)
    }
}

fn did_you_mean<'a>(word: &str, candidates: impl IntoIterator<Item = &'a str>) -> String {
    match closest(word, candidates) {
        Some(c) => format!("; did you mean `{c}`?"),
        None => String::new(),
    }
}

/// A short description of what a key accepts.
fn allowed(key: &keys::Key) -> String {
    match key.kind {
        Kind::Real if key.unit == "1" => "a number".into(),
        Kind::Real => format!("a number in {}", key.unit),
        Kind::Count => "a whole number".into(),
        Kind::Choice(words) => format!(
            "one of {}",
            words
                .iter()
                .map(|w| format!("\"{w}\""))
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

/// Reads one scalar value of `key`.
fn scalar(key: &keys::Key, v: &toml::Value) -> Result<Value, String> {
    let bad = || {
        format!(
            "`{}` must be {}, not {} `{}`",
            key.name,
            allowed(key),
            v.type_str(),
            v
        )
    };
    match key.kind {
        Kind::Real => {
            let x = match v {
                toml::Value::Integer(i) => *i as f64,
                toml::Value::Float(x) => *x,
                _ => return Err(bad()),
            };
            if x.is_finite() {
                Ok(Value::Real(x))
            } else {
                Err(format!("`{}` must be a finite number, not {x}", key.name))
            }
        }
        Kind::Count => match v {
            toml::Value::Integer(i) if *i >= 0 => Ok(Value::Count(*i as u64)),
            toml::Value::Float(x) if *x >= 0.0 && x.fract() == 0.0 && *x < 1e15 => {
                Ok(Value::Count(*x as u64))
            }
            _ => Err(bad()),
        },
        Kind::Choice(words) => match v {
            toml::Value::String(s) => match words.iter().find(|w| **w == s.as_str()) {
                Some(w) => Ok(Value::Choice(w)),
                None => Err(format!(
                    "`{}` must be {}, not \"{s}\"{}",
                    key.name,
                    allowed(key),
                    match closest(s, words.iter().copied()) {
                        Some(c) => format!("; did you mean \"{c}\"?"),
                        None => String::new(),
                    }
                )),
            },
            _ => Err(bad()),
        },
    }
}

fn range_number(key: &keys::Key, t: &toml::Table, field: &str) -> Result<Option<f64>, String> {
    match t.get(field) {
        None => Ok(None),
        Some(toml::Value::Integer(i)) => Ok(Some(*i as f64)),
        Some(toml::Value::Float(x)) if x.is_finite() => Ok(Some(*x)),
        Some(other) => Err(format!(
            "`{}`: range `{field}` must be a finite number, not {} `{other}`",
            key.name,
            other.type_str()
        )),
    }
}

/// Reads a grid axis: a list, `{start, stop, num}` or `{start, stop, step}`.
fn axis_values(key: &keys::Key, v: &toml::Value) -> Result<Vec<Value>, String> {
    let forms = "a list of values, { start, stop, num } or { start, stop, step }";
    match v {
        toml::Value::Array(items) => {
            if items.is_empty() {
                return Err(format!("grid axis `{}` is an empty list", key.name));
            }
            if items.len() > MAX_AXIS_LEN {
                return Err(format!(
                    "grid axis `{}` has {} values, at most {MAX_AXIS_LEN} allowed",
                    key.name,
                    items.len()
                ));
            }
            items.iter().map(|item| scalar(key, item)).collect()
        }
        toml::Value::Table(t) => {
            if let Kind::Choice(_) = key.kind {
                return Err(format!(
                    "grid axis `{}` takes a list of words ({}), not a range",
                    key.name,
                    allowed(key)
                ));
            }
            for k in t.keys() {
                if !RANGE_KEYS.contains(&k.as_str()) {
                    return Err(format!(
                        "grid axis `{}`: unknown range key `{k}`{}; a range is {forms}",
                        key.name,
                        did_you_mean(k, RANGE_KEYS.iter().copied())
                    ));
                }
            }
            let start = range_number(key, t, "start")?;
            let stop = range_number(key, t, "stop")?;
            let (Some(start), Some(stop)) = (start, stop) else {
                return Err(format!(
                    "grid axis `{}`: a range needs both `start` and `stop`; it is {forms}",
                    key.name
                ));
            };
            let reals = match (t.get("num"), range_number(key, t, "step")?) {
                (Some(_), Some(_)) => {
                    return Err(format!(
                        "grid axis `{}`: give either `num` or `step`, not both",
                        key.name
                    ));
                }
                (None, None) => {
                    return Err(format!(
                        "grid axis `{}`: a range needs `num` or `step`; it is {forms}",
                        key.name
                    ));
                }
                (Some(num), None) => {
                    let num = match num {
                        toml::Value::Integer(n) if *n >= 1 && *n as usize <= MAX_AXIS_LEN => {
                            *n as usize
                        }
                        _ => {
                            return Err(format!(
                                "grid axis `{}`: `num` must be a whole number in 1..={MAX_AXIS_LEN}, not `{num}`",
                                key.name
                            ));
                        }
                    };
                    if num == 1 && start != stop {
                        return Err(format!(
                            "grid axis `{}`: num = 1 needs start = stop",
                            key.name
                        ));
                    }
                    (0..num)
                        .map(|i| {
                            if i + 1 == num {
                                stop
                            } else {
                                keys::tidy(start + (stop - start) * i as f64 / (num - 1) as f64)
                            }
                        })
                        .collect::<Vec<f64>>()
                }
                (None, Some(step)) => {
                    let span = (stop - start) / step;
                    if step == 0.0 || span < -1e-9 {
                        return Err(format!(
                            "grid axis `{}`: step = {step} does not lead from start = {start} to stop = {stop}",
                            key.name
                        ));
                    }
                    let count = (span.max(0.0) * (1.0 + 1e-12) + 1e-9).floor() + 1.0;
                    if count > MAX_AXIS_LEN as f64 {
                        return Err(format!(
                            "grid axis `{}` would have {count} values, at most {MAX_AXIS_LEN} allowed",
                            key.name
                        ));
                    }
                    (0..count as usize)
                        .map(|i| keys::tidy(start + step * i as f64))
                        .collect()
                }
            };
            match key.kind {
                Kind::Count => reals
                    .into_iter()
                    .map(|x| {
                        if x >= 0.0 && x.fract() == 0.0 {
                            Ok(Value::Count(x as u64))
                        } else {
                            Err(format!(
                                "grid axis `{}`: the range gives {x}, but `{}` must be a whole number",
                                key.name, key.name
                            ))
                        }
                    })
                    .collect(),
                _ => Ok(reals.into_iter().map(Value::Real).collect()),
            }
        }
        other => Err(format!(
            "grid axis `{}` must be {forms}, not {} `{other}`; to fix one value write it in {}",
            key.name,
            other.type_str(),
            key.section.table()
        )),
    }
}

/// Adds a suggestion to serde's "unknown field" messages.
fn explain_unknown_field(message: &str) -> String {
    let Some(rest) = message.split("unknown field `").nth(1) else {
        return message.to_string();
    };
    let Some(field) = rest.split('`').next() else {
        return message.to_string();
    };
    if let Some(i) = keys::index(field) {
        return format!(
            "`{field}` is a parameter: fix it in {} or make it an axis in [grid]",
            KEYS[i].section.table()
        );
    }
    let head = message.split(", expected").next().unwrap_or(message);
    let candidates = TOP_KEYS.iter().chain(OUTPUT_KEYS).copied();
    match closest(field, candidates) {
        Some(c) => format!("{head}; did you mean `{c}`?"),
        None => format!(
            "{head}; allowed at the top level: {}; in [output]: {}",
            TOP_KEYS.join(", "),
            OUTPUT_KEYS.join(", ")
        ),
    }
}

/// The sha256 of `bytes` in lower-case hex.
pub fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

struct Problems<'a> {
    lines: &'a LineIndex,
    list: Vec<(usize, Problem)>,
}

impl Problems<'_> {
    fn push(&mut self, span: Option<Range<usize>>, message: String) {
        let at = span.as_ref().map(|s| self.lines.at(s.start));
        let order = span.map_or(usize::MAX, |s| s.start);
        self.list.push((order, Problem { at, message }));
    }
}

impl Sweep {
    /// Parses and validates the sweep file `text`, named `file` in messages.
    pub fn parse(file: &str, text: &str) -> Result<Sweep, SweepError> {
        let lines = LineIndex::new(text);
        let fail = |problems: Vec<Problem>| SweepError {
            file: file.to_string(),
            problems,
        };
        let wire: WireSweep = toml::from_str(text).map_err(|e| {
            let at = e.span().map(|s| lines.at(s.start));
            fail(vec![Problem {
                at,
                message: explain_unknown_field(e.message().trim()),
            }])
        })?;
        let mut problems = Problems {
            lines: &lines,
            list: Vec::new(),
        };
        let name = wire.name.get_ref().clone();
        let name_ok = !name.is_empty()
            && !name.starts_with('.')
            && name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'));
        if !name_ok {
            problems.push(
                Some(wire.name.span()),
                format!(
                    "`name` = \"{name}\" must be a folder name: letters, digits, '-', '_' and '.', not starting with '.'"
                ),
            );
        }

        let mut base = keys::defaults();
        let mut origin = vec![Origin::Default; KEYS.len()];
        let mut spans: Vec<Option<Range<usize>>> = vec![None; KEYS.len()];
        // Keys written in the file, valid or not (to avoid follow-on errors).
        let mut mentioned = vec![false; KEYS.len()];

        // Fixed values.
        for (section, table) in [
            (Section::Model, &wire.model),
            (Section::Solver, &wire.solver),
        ] {
            let Some(table) = table else { continue };
            for (k, v) in table {
                let Some(i) = keys::index(k.get_ref()) else {
                    let same: Vec<&str> = KEYS
                        .iter()
                        .filter(|key| key.section == section)
                        .map(|key| key.name)
                        .collect();
                    problems.push(
                        Some(k.span()),
                        format!(
                            "unknown key `{}` in {}{}",
                            k.get_ref(),
                            section.table(),
                            match closest(k.get_ref(), KEYS.iter().map(|key| key.name)) {
                                Some(c) => {
                                    // Presumably meant: no follow-on "missing" error.
                                    if let Some(j) = keys::index(c) {
                                        mentioned[j] = true;
                                    }
                                    format!("; did you mean `{c}`?")
                                }
                                None => format!("; allowed keys: {}", same.join(", ")),
                            }
                        ),
                    );
                    continue;
                };
                let key = &KEYS[i];
                mentioned[i] = true;
                if key.section != section {
                    problems.push(
                        Some(k.span()),
                        format!(
                            "`{}` belongs in {}, not {}",
                            key.name,
                            key.section.table(),
                            section.table()
                        ),
                    );
                    continue;
                }
                if matches!(v.get_ref(), toml::Value::Array(_) | toml::Value::Table(_)) {
                    problems.push(
                        Some(v.span()),
                        format!(
                            "`{}` in {} takes one value ({}); to sweep it, make it an axis in [grid]",
                            key.name,
                            section.table(),
                            allowed(key)
                        ),
                    );
                    continue;
                }
                match scalar(key, v.get_ref()) {
                    Ok(value) => {
                        base[i] = value;
                        origin[i] = Origin::Fixed;
                        spans[i] = Some(k.span());
                    }
                    Err(msg) => problems.push(Some(v.span()), msg),
                }
            }
        }

        // Axes, in file order.
        let mut axes: Vec<(usize, Axis)> = Vec::new();
        if let Some(grid) = &wire.grid {
            for (k, v) in grid {
                let Some(i) = keys::index(k.get_ref()) else {
                    problems.push(
                        Some(k.span()),
                        format!(
                            "unknown key `{}` in [grid]{}",
                            k.get_ref(),
                            match closest(k.get_ref(), KEYS.iter().map(|key| key.name)) {
                                Some(c) => {
                                    // Presumably meant: no follow-on "missing" error.
                                    if let Some(j) = keys::index(c) {
                                        mentioned[j] = true;
                                    }
                                    format!("; did you mean `{c}`?")
                                }
                                None => format!(
                                    "; allowed keys: {}",
                                    KEYS.iter()
                                        .map(|key| key.name)
                                        .collect::<Vec<_>>()
                                        .join(", ")
                                ),
                            }
                        ),
                    );
                    continue;
                };
                let key = &KEYS[i];
                mentioned[i] = true;
                if origin[i] == Origin::Fixed {
                    let (line, _) = spans[i].as_ref().map_or((0, 0), |s| lines.at(s.start));
                    problems.push(
                        Some(k.span()),
                        format!(
                            "`{}` is fixed in {} (line {line}) and also a grid axis; a key is either fixed or an axis",
                            key.name,
                            key.section.table()
                        ),
                    );
                    continue;
                }
                match axis_values(key, v.get_ref()) {
                    Ok(values) => {
                        origin[i] = Origin::Axis;
                        spans[i] = Some(k.span());
                        axes.push((k.span().start, Axis { key: i, values }));
                    }
                    Err(msg) => problems.push(Some(v.span()), msg),
                }
            }
        }
        axes.sort_by_key(|(start, _)| *start);
        let axes: Vec<Axis> = axes.into_iter().map(|(_, a)| a).collect();

        // Sampled parameters (design of experiments).
        let sample = wire.sample.as_ref().and_then(|table| {
            for k in table.get_ref().keys() {
                if let Some(i) = keys::index(k.get_ref()) {
                    mentioned[i] = true;
                }
            }
            match crate::sweep::sample::parse(table.get_ref(), Some(table.span())) {
                Err(list) => {
                    for (span, msg) in list {
                        problems.push(span, msg);
                    }
                    None
                }
                Ok((sample, keys_at)) => {
                    let mut ok = true;
                    for (i, span) in keys_at {
                        if origin[i] != Origin::Default {
                            ok = false;
                            let (line, _) =
                                spans[i].as_ref().map_or((0, 0), |s| lines.at(s.start));
                            let place = if origin[i] == Origin::Axis {
                                "a grid axis".to_string()
                            } else {
                                format!("fixed in {}", KEYS[i].section.table())
                            };
                            problems.push(
                                Some(span),
                                format!(
                                    "`{}` is {place} (line {line}) and also sampled in [sample]; a key is fixed, an axis or sampled",
                                    KEYS[i].name
                                ),
                            );
                        } else {
                            origin[i] = Origin::Sampled;
                            spans[i] = Some(span);
                        }
                    }
                    ok.then_some(sample)
                }
            }
        });

        let speed = keys::index("speed_rpm").unwrap_or_default();
        if !mentioned[speed] {
            problems.push(
                None,
                "`speed_rpm` has no default: set it in [model] or make it an axis in [grid]".into(),
            );
        }

        // Method-specific settings.
        let method_i = keys::index("method").unwrap_or_default();
        if origin[method_i] != Origin::Axis {
            let method = base[method_i].clone();
            for (setting, applies) in [("step_s", "rk4"), ("rtol", "adaptive")] {
                let i = keys::index(setting).unwrap_or_default();
                if origin[i] != Origin::Default && method != Value::Choice(applies) {
                    problems.push(
                        spans[i].clone(),
                        format!(
                            "`{setting}` applies only to method = \"{applies}\", but method is {method}"
                        ),
                    );
                }
            }
        }

        let output = match wire.output {
            None => OutputSettings {
                spectra: false,
                spectra_max_hz: None,
                waveforms: false,
                poincare: false,
            },
            Some(out) => {
                let spectra = out.spectra.unwrap_or(false);
                if let Some(max) = &out.spectra_max_hz {
                    let x = *max.get_ref();
                    if !spectra {
                        problems.push(
                            Some(max.span()),
                            "`spectra_max_hz` has no effect without `spectra = true` in [output]"
                                .into(),
                        );
                    } else if !(x.is_finite() && x > 0.0) {
                        problems.push(
                            Some(max.span()),
                            format!("`spectra_max_hz` must be a number of Hz > 0, not {x}"),
                        );
                    }
                }
                OutputSettings {
                    spectra,
                    spectra_max_hz: out.spectra_max_hz.map(|s| s.into_inner()),
                    waveforms: out.waveforms.unwrap_or(false),
                    poincare: out.poincare.unwrap_or(false),
                }
            }
        };

        let mut case_count: usize = 1;
        for axis in &axes {
            case_count = case_count.saturating_mul(axis.values.len());
        }
        if let Some(sample) = &sample {
            case_count = case_count.saturating_mul(sample.n);
        }
        if case_count > MAX_CASES {
            problems.push(
                None,
                format!(
                    "the grid has {case_count} cases ({}), at most {MAX_CASES} allowed",
                    axes.iter()
                        .map(|a| format!("{} × {}", KEYS[a.key].name, a.values.len()))
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            );
        }

        if !problems.list.is_empty() {
            let mut list = problems.list;
            list.sort_by_key(|(order, _)| *order);
            return Err(fail(list.into_iter().map(|(_, p)| p).collect()));
        }

        let sweep = Sweep {
            name,
            description: wire.description.unwrap_or_default(),
            file: file.to_string(),
            sha256: sha256_hex(text.as_bytes()),
            base,
            origin,
            axes,
            sample,
            output,
            case_count,
            spans,
            text_lines: lines.clone(),
        };

        // Every case's physics, before anything runs. A problem that does
        // not depend on the axes would repeat in every case: each distinct
        // problem is reported once, with its first case and a count.
        let mut distinct: Vec<(CaseProblem, usize)> = Vec::new();
        let mut failed_cases = 0usize;
        for id in 0..sweep.case_count {
            if let Err(p) = sweep.case(id) {
                failed_cases += 1;
                if let Some((_, n)) = distinct.iter_mut().find(|(q, _)| q.detail == p.detail) {
                    *n += 1;
                } else if distinct.len() < MAX_CASE_PROBLEMS {
                    distinct.push((p, 1));
                }
            }
        }
        if failed_cases > 0 {
            let mut shown = 0;
            let mut list: Vec<Problem> = distinct
                .into_iter()
                .map(|(p, n)| {
                    shown += n;
                    let more = match n {
                        1 => String::new(),
                        2 => " (and 1 more case)".to_string(),
                        n => format!(" (and {} more cases)", n - 1),
                    };
                    Problem {
                        at: p.span.map(|s| lines.at(s.start)),
                        message: format!("{}: {}{more}", p.case, p.detail),
                    }
                })
                .collect();
            if failed_cases > shown {
                // The count of the cases not listed goes with the last
                // listed problem, so that every problem keeps its place.
                let more = format!(
                    "; ... and {} more invalid cases ({failed_cases} of {} in all)",
                    failed_cases - shown,
                    sweep.case_count
                );
                if let Some(last) = list.last_mut() {
                    last.message.push_str(&more);
                }
            }
            return Err(fail(list));
        }
        Ok(sweep)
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
        for axis in self.axes.iter().rev() {
            let n = axis.values.len();
            values[axis.key] = axis.values[rest % n].clone();
            rest /= n;
        }
        keys::blank_inapplicable(&mut values);
        values
    }

    /// "speed_rpm = 600, load_n = 500": the axis values of case `id`.
    pub fn describe_case(&self, id: usize) -> String {
        let values = self.case_values(id);
        let axes: Vec<String> = self
            .varying_keys()
            .into_iter()
            .map(|k| format!("{} = {}", KEYS[k].name, values[k]))
            .collect();
        if axes.is_empty() {
            format!("case {id}")
        } else {
            format!("case {id} ({})", axes.join(", "))
        }
    }

    /// The keys that vary between cases: the grid axes in expansion order,
    /// then the sampled parameters in file order.
    pub fn varying_keys(&self) -> Vec<usize> {
        let mut keys: Vec<usize> = self.axes.iter().map(|a| a.key).collect();
        if let Some(s) = &self.sample {
            keys.extend(s.params.iter().map(|p| p.key));
        }
        keys
    }

    /// "file:line:col" of where `key` is set, or "" for a default.
    fn key_at(&self, key: usize) -> Option<Range<usize>> {
        self.spans[key].clone()
    }

    /// Builds and validates case `id`.
    pub fn case(&self, id: usize) -> Result<Case, CaseProblem> {
        let values = self.case_values(id);
        let (spec, mut config) = keys::assemble(&values, self.output.spectra);
        config.keep_signals = self.output.waveforms;
        // A problem with a key the file does not set has no place in the
        // file: it names the key and says its default applies.
        let problem = |key: Option<usize>, detail: String| CaseProblem {
            span: key.and_then(|i| self.key_at(i)),
            case: self.describe_case(id),
            detail: match key {
                Some(i) if self.key_at(i).is_none() => format!(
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
                let key = keys::key_of_spec_field(e.field());
                let detail = match key {
                    // Same name, same unit: the core's message says it all.
                    Some(i) if KEYS[i].name == e.field() => e.to_string(),
                    Some(i) => {
                        let shown = match &values[i] {
                            Value::Real(x) => keys::fmt_real(*x),
                            other => other.to_string(),
                        };
                        let note = if self.origin[i] == Origin::Default {
                            " (default)"
                        } else {
                            ""
                        };
                        format!(
                            "invalid {} = {shown}{note}; the solver says (SI units): {e}",
                            KEYS[i].name
                        )
                    }
                    None => e.to_string(),
                };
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

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Sweep, SweepError> {
        Sweep::parse("t.toml", text)
    }

    fn err(text: &str) -> SweepError {
        parse(text).expect_err("should be invalid")
    }

    fn reals(sweep: &Sweep, axis: usize) -> Vec<f64> {
        sweep.axes[axis]
            .values
            .iter()
            .map(|v| match v {
                Value::Real(x) => *x,
                Value::Count(n) => *n as f64,
                other => panic!("{other:?}"),
            })
            .collect()
    }

    #[test]
    fn grid_is_the_cartesian_product_last_axis_fastest() {
        let s = parse(
            "name = \"g\"\n[grid]\nspeed_rpm = [300, 600, 900]\nload_n = { start = 500, stop = 2000, num = 4 }\nballs = [\"inertial\", \"massless\"]\n",
        )
        .unwrap();
        assert_eq!(s.case_count, 24);
        assert_eq!(reals(&s, 1), vec![500.0, 1000.0, 1500.0, 2000.0]);
        let speed = keys::index("speed_rpm").unwrap();
        let load = keys::index("load_n").unwrap();
        let balls = keys::index("balls").unwrap();
        let v0 = s.case_values(0);
        assert_eq!(v0[speed], Value::Real(300.0));
        assert_eq!(v0[load], Value::Real(500.0));
        assert_eq!(v0[balls], Value::Choice("inertial"));
        let v1 = s.case_values(1);
        assert_eq!(v1[balls], Value::Choice("massless"));
        assert_eq!(v1[load], Value::Real(500.0));
        let v2 = s.case_values(2);
        assert_eq!(v2[load], Value::Real(1000.0));
        let last = s.case_values(23);
        assert_eq!(last[speed], Value::Real(900.0));
        assert_eq!(last[load], Value::Real(2000.0));
        assert_eq!(last[balls], Value::Choice("massless"));
        // Every combination exactly once.
        let mut seen = std::collections::BTreeSet::new();
        for id in 0..s.case_count {
            let v = s.case_values(id);
            seen.insert(format!("{} {} {}", v[speed], v[load], v[balls]));
        }
        assert_eq!(seen.len(), 24);
    }

    #[test]
    fn axes_follow_file_order_not_key_order() {
        let s = parse("name = \"g\"\n[grid]\nload_n = [1, 2]\nspeed_rpm = [300, 600]\n").unwrap();
        assert_eq!(KEYS[s.axes[0].key].name, "load_n");
        assert_eq!(KEYS[s.axes[1].key].name, "speed_rpm");
    }

    #[test]
    fn step_ranges_include_the_stop_and_are_tidy() {
        let s = parse(
            "name = \"g\"\n[model]\nspeed_rpm = 600\n[grid]\ndefect_amplitude_um = { start = 0, stop = 1, step = 0.1 }\n",
        )
        .unwrap();
        let v = reals(&s, 0);
        assert_eq!(v.len(), 11);
        assert_eq!(v[3], 0.3);
        assert_eq!(v[10], 1.0);
        let s = parse(
            "name = \"g\"\n[model]\nspeed_rpm = 600\n[grid]\nn_balls = { start = 6, stop = 9, step = 1 }\n",
        )
        .unwrap();
        assert_eq!(
            s.axes[0].values,
            (6..=9).map(Value::Count).collect::<Vec<_>>()
        );
    }

    const SAMPLED: &str = "name = \"s\"\n[grid]\nspeed_rpm = [600, 1200]\n[sample]\nmethod = \"latin-hypercube\"\nn = 4\nseed = 3\nload_n = { min = 500, max = 2000 }\ndefect_amplitude_um = { min = 1, max = 40, scale = \"log\" }\n";

    #[test]
    fn sample_cases_are_grid_times_sample_sample_fastest() {
        let s = parse(SAMPLED).unwrap();
        assert_eq!(s.case_count, 8);
        let speed = keys::index("speed_rpm").unwrap();
        let load = keys::index("load_n").unwrap();
        let amp = keys::index("defect_amplitude_um").unwrap();
        assert_eq!(s.origin[load], Origin::Sampled);
        assert_eq!(s.varying_keys(), vec![speed, load, amp]);
        let real = |v: &Value| match v {
            Value::Real(x) => *x,
            other => panic!("{other:?}"),
        };
        let mut strata = std::collections::BTreeSet::new();
        for id in 0..8 {
            let v = s.case_values(id);
            assert_eq!(real(&v[speed]), if id < 4 { 600.0 } else { 1200.0 });
            // The same sample under each grid point.
            assert_eq!(v[load], s.case_values(id % 4)[load]);
            let l = real(&v[load]);
            let a = real(&v[amp]);
            assert!(
                (500.0..2000.0).contains(&l) && (1.0..40.0).contains(&a),
                "{l} {a}"
            );
            if id < 4 {
                // Latin hypercube in load: one point per quarter of the range.
                strata.insert(((l - 500.0) / 1500.0 * 4.0) as usize);
            }
        }
        assert_eq!(strata.len(), 4);
        assert!(
            s.describe_case(5).contains("load_n = "),
            "{}",
            s.describe_case(5)
        );
        // Same file, same cases; another seed, other cases.
        let again = parse(SAMPLED).unwrap();
        for id in 0..8 {
            assert_eq!(s.case_values(id), again.case_values(id));
        }
        let other = parse(&SAMPLED.replace("seed = 3", "seed = 4")).unwrap();
        assert_ne!(s.case_values(0), other.case_values(0));
    }

    #[test]
    fn shipped_latin_hypercube_gives_pinned_cases() {
        // The same file gives these values on every machine (PRNG,
        // permutations, log mapping and rounding are all raceway's own): a
        // change here changes the cases of every sampled sweep.
        let s = parse(include_str!("../../../../sweeps/doe-lhs.toml")).unwrap();
        let keys = ["speed_rpm", "defect_amplitude_um", "load_n"].map(|k| keys::index(k).unwrap());
        let expect = [
            [310.682229598, 11.921563066, 1400.78476706],
            [752.410488872, 3.42994831438, 598.446863697],
            [955.465907847, 1.22710843068, 1930.82328032],
        ];
        for (id, row) in expect.iter().enumerate() {
            let v = s.case_values(id);
            for (k, x) in keys.iter().zip(row) {
                assert_eq!(v[*k], Value::Real(*x), "case {id} {}", KEYS[*k].name);
            }
        }
    }

    #[test]
    fn sample_without_grid_and_sobol_without_seed() {
        let s = parse(
            "name = \"s\"\n[sample]\nmethod = \"sobol\"\nn = 4\nspeed_rpm = { min = 300, max = 1200 }\n",
        )
        .unwrap();
        assert_eq!(s.case_count, 4);
        let speed = keys::index("speed_rpm").unwrap();
        let got: Vec<Value> = (0..4).map(|id| s.case_values(id)[speed].clone()).collect();
        // Sobol dimension 1: 0, 1/2, 3/4, 1/4 of the range.
        assert_eq!(got, [300.0, 750.0, 975.0, 525.0].map(Value::Real).to_vec());
    }

    #[test]
    fn sample_problems_are_explained() {
        let e = err(
            "name = \"x\"\n[model]\nspeed_rpm = 600\n[sample]\nmethod = \"random\"\nn = 3\nseed = 1\nspeed_rpm = { min = 1, max = 2 }\n",
        );
        assert!(
            e.to_string()
                .contains("fixed in [model] (line 3) and also sampled"),
            "{e}"
        );
        assert_eq!(e.problems[0].at, Some((8, 1)), "{e}");
        let e = err(
            "name = \"x\"\n[sample]\nmethod = \"random\"\nn = 3\nspeed_rpm = { min = 1, max = 2 }\n",
        );
        assert!(e.to_string().contains("needs `seed`"), "{e}");
        let e = err(
            "name = \"x\"\n[sample]\nmethod = \"lhs\"\nn = 3\nseed = 1\nspeed_rpm = { min = 1, max = 2, scale = \"log\" }\ndefect_amplitude_um = { min = 0, max = 2, scale = \"log\" }\nmethod_x = 1\n",
        );
        let text = e.to_string();
        assert!(text.contains("`method` must be one of"), "{text}");
        assert!(text.contains("needs min > 0"), "{text}");
        assert!(
            text.contains("unknown key `method_x` in [sample]"),
            "{text}"
        );
        // A sampled value the physics rejects is caught before running.
        let e = err(
            "name = \"x\"\n[sample]\nmethod = \"sobol\"\nn = 2\nspeed_rpm = { min = 600, max = 700 }\nball_diameter_mm = { min = 10, max = 80 }\n",
        );
        assert!(
            e.to_string()
                .contains("case 1 (speed_rpm = 650, ball_diameter_mm = 45)"),
            "{e}"
        );
    }

    #[test]
    fn no_axes_is_one_case() {
        let s = parse("name = \"one\"\n[model]\nspeed_rpm = 600\n").unwrap();
        assert_eq!(s.case_count, 1);
        assert_eq!(s.describe_case(0), "case 0");
    }

    #[test]
    fn fixed_values_and_defaults_fill_every_key() {
        let s = parse(
            "name = \"f\"\n[model]\nspeed_rpm = 600\nload_n = 1500\n[solver]\nrecord_s = 0.5\n",
        )
        .unwrap();
        let v = s.case_values(0);
        assert_eq!(v[keys::index("load_n").unwrap()], Value::Real(1500.0));
        assert_eq!(v[keys::index("record_s").unwrap()], Value::Real(0.5));
        assert_eq!(v[keys::index("n_balls").unwrap()], Value::Count(7));
        assert_eq!(v[keys::index("method").unwrap()], Value::Choice("rk4"));
        assert_eq!(v[keys::index("rtol").unwrap()], Value::Absent);
        assert_eq!(s.origin[keys::index("load_n").unwrap()], Origin::Fixed);
        assert_eq!(
            s.origin[keys::index("ball_mass_kg").unwrap()],
            Origin::Default
        );
    }

    #[test]
    fn misspelled_keys_get_a_suggestion_and_a_position() {
        let e = err("name = \"x\"\n[model]\nspeed_rpm = 600\n[grid]\nload_nn = [1, 2]\n");
        assert_eq!(e.problems.len(), 1);
        assert_eq!(e.problems[0].at, Some((5, 1)));
        assert!(
            e.problems[0].message.contains("did you mean `load_n`"),
            "{e}"
        );
        // A misspelled speed_rpm gives one error, not also "speed_rpm missing".
        let e = err("name = \"x\"\n[grid]\nsped_rpm = [1, 2]\n");
        assert_eq!(e.problems.len(), 1, "{e}");
        assert!(e.to_string().contains("did you mean `speed_rpm`"), "{e}");
        let e = err("name = \"x\"\n[model]\nspeed_rpm = 600\nball_diameter_m = 17\n");
        assert!(e.problems[0].message.contains("`ball_diameter_mm`"), "{e}");
        let e = err("name = \"x\"\n[grd]\nspeed_rpm = [1]\n");
        assert!(e.to_string().contains("did you mean `grid`"), "{e}");
        assert_eq!(e.problems[0].at.map(|a| a.0), Some(2));
        let e = err(
            "name = \"x\"\n[model]\nspeed_rpm = 600\n[output]\nspectra = true\nspectra_max = 5\n",
        );
        assert!(
            e.to_string().contains("did you mean `spectra_max_hz`"),
            "{e}"
        );
    }

    #[test]
    fn values_are_type_checked() {
        let e = err(
            "name = \"x\"\n[model]\nspeed_rpm = \"fast\"\nballs = \"inertal\"\nn_balls = 7.5\n",
        );
        assert_eq!(e.problems.len(), 3, "{e}");
        let text = e.to_string();
        assert!(
            text.contains("t.toml:3:13: `speed_rpm` must be a number in rpm"),
            "{text}"
        );
        assert!(text.contains("did you mean \"inertial\""), "{text}");
        assert!(text.contains("`n_balls` must be a whole number"), "{text}");
    }

    #[test]
    fn a_key_is_fixed_or_an_axis_not_both() {
        let e = err("name = \"x\"\n[model]\nspeed_rpm = 600\n[grid]\nspeed_rpm = [1, 2]\n");
        assert!(
            e.to_string()
                .contains("fixed in [model] (line 3) and also a grid axis"),
            "{e}"
        );
    }

    #[test]
    fn wrong_section_and_list_in_fixed_table() {
        let e = err("name = \"x\"\n[model]\nspeed_rpm = [600, 900]\nstep_s = 1e-6\n");
        let text = e.to_string();
        assert!(text.contains("make it an axis in [grid]"), "{text}");
        assert!(text.contains("`step_s` belongs in [solver]"), "{text}");
    }

    #[test]
    fn bad_ranges_are_explained() {
        for (range, expect) in [
            ("{ start = 1, stop = 2 }", "needs `num` or `step`"),
            ("{ start = 1, stop = 2, num = 3, step = 1 }", "not both"),
            ("{ start = 1, stop = 2, nm = 3 }", "did you mean `num`"),
            ("{ start = 2, stop = 1, step = 1 }", "does not lead"),
            ("{ start = 1, stop = 2, num = 0 }", "`num` must be"),
            ("[]", "empty list"),
            ("600", "to fix one value write it in [model]"),
        ] {
            let e = err(&format!("name = \"x\"\n[grid]\nspeed_rpm = {range}\n"));
            assert!(e.to_string().contains(expect), "{range}: {e}");
            assert_eq!(e.problems[0].at.map(|a| a.0), Some(3), "{range}");
        }
    }

    #[test]
    fn speed_is_required_and_method_settings_must_apply() {
        let e = err("name = \"x\"\n");
        assert!(e.to_string().contains("`speed_rpm` has no default"), "{e}");
        let e = err(
            "name = \"x\"\n[model]\nspeed_rpm = 600\n[solver]\nmethod = \"adaptive\"\nstep_s = 1e-6\n",
        );
        assert!(
            e.to_string()
                .contains("`step_s` applies only to method = \"rk4\""),
            "{e}"
        );
        let e = err("name = \"x\"\n[model]\nspeed_rpm = 600\n[solver]\nrtol = 1e-6\n");
        assert!(
            e.to_string()
                .contains("`rtol` applies only to method = \"adaptive\""),
            "{e}"
        );
        // With method as an axis both may be given; each case uses its own.
        let s = parse(
            "name = \"x\"\n[model]\nspeed_rpm = 600\n[solver]\nstep_s = 5e-7\nrtol = 1e-7\n[grid]\nmethod = [\"rk4\", \"adaptive\"]\n",
        )
        .unwrap();
        assert_eq!(
            s.case_values(0)[keys::index("rtol").unwrap()],
            Value::Absent
        );
        assert_eq!(
            s.case_values(1)[keys::index("step_s").unwrap()],
            Value::Absent
        );
        assert_eq!(
            s.case_values(1)[keys::index("rtol").unwrap()],
            Value::Real(1e-7)
        );
    }

    #[test]
    fn invalid_physics_names_case_parameter_and_line() {
        let e = err(
            "name = \"x\"\n[model]\nspeed_rpm = 600\n[grid]\nball_diameter_mm = [17.463, 70]\nload_n = [1000, 2000]\n",
        );
        let text = e.to_string();
        // Cases 2 and 3 have 70 mm balls, which exceed the default pitch:
        // one problem, reported once with its first case and a count.
        assert_eq!(e.problems.len(), 1, "{text}");
        assert!(text.contains("(and 1 more case)"), "{text}");
        assert_eq!(e.problems[0].at, None, "the offending key is a default");
        assert!(
            text.contains("case 2 (ball_diameter_mm = 70, load_n = 1000)"),
            "{text}"
        );
        assert!(
            text.contains("pitch_diameter_mm = 57.5 (default)"),
            "{text}"
        );
        let e = err("name = \"x\"\n[model]\nspeed_rpm = 600\nball_mass_kg = -1\n");
        assert_eq!(e.problems[0].at, Some((4, 1)), "{e}");
        assert!(
            e.to_string().contains("ball_mass_kg = -1 is out of range"),
            "{e}"
        );
        // Distinct problems are reported separately, at their axis.
        let e = err("name = \"x\"\n[model]\nspeed_rpm = 600\n[grid]\nload_n = [-1, -2, 5]\n");
        assert_eq!(e.problems.len(), 2, "{e}");
        assert_eq!(e.problems[1].at, Some((5, 1)), "{e}");
        assert!(
            e.to_string()
                .contains("case 1 (load_n = -2): load_n = -2 is out of range: must be >= 0"),
            "{e}"
        );
    }

    #[test]
    fn non_dividing_step_is_rejected_before_running() {
        let e = err("name = \"x\"\n[model]\nspeed_rpm = 600\n[solver]\nstep_s = 3e-6\n");
        let text = e.to_string();
        assert!(text.contains("does not divide"), "{text}");
        assert!(text.contains("t.toml:5:1"), "{text}");
    }

    #[test]
    fn step_longer_than_the_sample_period_is_rejected() {
        let e = err("name = \"x\"\n[model]\nspeed_rpm = 600\n[solver]\nstep_s = 1e-4\n");
        let text = e.to_string();
        assert!(
            text.contains("longer than the internal sample period 5e-6 s"),
            "{text}"
        );
    }

    #[test]
    fn malformed_toml_has_a_position() {
        let e = err("name = \"x\"\n[model]\nspeed_rpm = = 600\n");
        assert_eq!(e.problems[0].at.map(|a| a.0), Some(3), "{e}");
    }

    #[test]
    fn bad_names_are_rejected() {
        let e = err("name = \"../evil\"\n[model]\nspeed_rpm = 600\n");
        assert!(e.to_string().contains("must be a folder name"), "{e}");
    }

    #[test]
    fn closest_finds_typos_only() {
        assert_eq!(
            closest("speed_rp", KEYS.iter().map(|k| k.name)),
            Some("speed_rpm")
        );
        assert_eq!(closest("zzz", KEYS.iter().map(|k| k.name)), None);
    }

    #[test]
    fn hash_is_sha256() {
        assert_eq!(
            sha256_hex(b"abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }
}
