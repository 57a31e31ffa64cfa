//! The sweep file as written: the wire structs serde reads at the boundary,
//! and the readers of one value, one grid axis and serde's own messages
//! (each problem as text, placed by the caller).

use std::collections::BTreeMap;
use std::ops::Range;

use serde::Deserialize;
use toml::Spanned;

use crate::sweep::keys::{self, KEYS, Kind, Value};
use crate::text::closest;

/// Most values one axis may have.
pub const MAX_AXIS_LEN: usize = 1_000_000;
/// Top-level keys of a sweep file.
const TOP_KEYS: &[&str] = &[
    "name",
    "description",
    "model",
    "grid",
    "sample",
    "cases",
    "solver",
    "output",
];
/// Top-level keys of a calibration file (`raceway calibrate`).
const CALIBRATION_TOP_KEYS: &[&str] =
    &["name", "description", "model", "solver", "fit", "measured"];
/// Keys of `[cases]`.
pub const CASES_KEYS: &[&str] = &["file", "row"];
/// Keys of `[output]`.
const OUTPUT_KEYS: &[&str] = &["spectra", "spectra_max_hz", "waveforms", "poincare"];
/// Keys of a range axis.
const RANGE_KEYS: &[&str] = &["start", "stop", "num", "step"];

/// Which file format a TOML text is read as: the words of its messages
/// (its own tables, and what to run when it is the other format).
pub(crate) use crate::error::FileKind;

impl FileKind {
    /// The tables and keys allowed at the top level.
    fn top_keys(self) -> &'static [&'static str] {
        match self {
            FileKind::Sweep => TOP_KEYS,
            FileKind::Calibration => CALIBRATION_TOP_KEYS,
        }
    }
}

pub(crate) type WireTable = BTreeMap<Spanned<String>, Spanned<toml::Value>>;

/// The file as written (boundary type; validated into [`Sweep`]).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct WireSweep {
    pub(super) name: Spanned<String>,
    pub(super) description: Option<String>,
    pub(super) model: Option<WireTable>,
    pub(super) grid: Option<WireTable>,
    pub(super) sample: Option<Spanned<WireTable>>,
    pub(super) cases: Option<Spanned<WireCases>>,
    pub(super) solver: Option<WireTable>,
    pub(super) output: Option<WireOutput>,
}

/// `[cases]` as written (boundary type; read into a `CaseTable`).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct WireCases {
    pub(crate) file: Option<Spanned<String>>,
    pub(crate) row: Option<Vec<Spanned<WireTable>>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct WireOutput {
    pub(super) spectra: Option<bool>,
    pub(super) spectra_max_hz: Option<Spanned<f64>>,
    pub(super) waveforms: Option<bool>,
    pub(super) poincare: Option<bool>,
}

/// Byte offset to line and column.
#[derive(Clone, Debug)]
pub(crate) struct LineIndex {
    starts: Vec<usize>,
    text: String,
}

impl LineIndex {
    pub(crate) fn new(text: &str) -> LineIndex {
        let mut starts = vec![0];
        starts.extend(text.match_indices('\n').map(|(i, _)| i + 1));
        LineIndex {
            starts,
            text: text.to_string(),
        }
    }

    pub(crate) fn at(&self, offset: usize) -> (usize, usize) {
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
pub(super) fn allowed(key: &keys::Key) -> String {
    match key.kind {
        Kind::Real if key.unit == "1" => "a number".into(),
        Kind::Real => format!("a number in {}", key.unit),
        Kind::Count => "a whole number >= 0".into(),
        Kind::Choice(words) => format!("one of {}", crate::text::quoted(words)),
    }
}

/// Reads one scalar value of `key`.
pub(crate) fn scalar(key: &keys::Key, v: &toml::Value) -> Result<Value, String> {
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
                key.check_range(x)?;
                Ok(Value::Real(x))
            } else {
                Err(format!("`{}` must be a finite number, not {x}", key.name))
            }
        }
        Kind::Count => match v {
            toml::Value::Integer(i) if *i >= 0 => {
                key.check_range(*i as f64)?;
                Ok(Value::Count(*i as u64))
            }
            toml::Value::Float(x) if *x >= 0.0 && x.fract() == 0.0 && *x < 1e15 => {
                key.check_range(*x)?;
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

/// Reads a grid axis: a list, `{start, stop, num}` or `{start, stop, step}`,
/// each value once (a repeated value would run the same cases twice).
pub(super) fn axis_values(key: &keys::Key, v: &toml::Value) -> Result<Vec<Value>, String> {
    let values = axis_values_as_written(key, v)?;
    match first_repeat(&values) {
        None => Ok(values),
        Some((value, times)) => Err(format!(
            "`{}` lists {value} {} in [grid]: each value once (duplicates would run the same \
             case twice)",
            key.name,
            match times {
                2 => "twice".to_string(),
                n => format!("{n} times"),
            }
        )),
    }
}

/// The first value of `values` (in list order) that occurs more than once,
/// and how often it occurs (0 and -0 are the same value).
fn first_repeat(values: &[Value]) -> Option<(Value, usize)> {
    #[derive(Clone, Copy, Hash, PartialEq, Eq)]
    enum Seen {
        Real(u64),
        Count(u64),
        Word(&'static str),
        Absent,
    }
    let seen = |v: &Value| match v {
        Value::Real(x) => Seen::Real((x + 0.0).to_bits()),
        Value::Count(n) => Seen::Count(*n),
        Value::Choice(w) => Seen::Word(w),
        Value::Absent => Seen::Absent,
    };
    let mut set = std::collections::HashSet::with_capacity(values.len());
    let repeated = values.iter().find(|v| !set.insert(seen(v)))?;
    let same: Vec<&Value> = values
        .iter()
        .filter(|v| seen(v) == seen(repeated))
        .collect();
    Some((same[0].clone(), same.len()))
}

/// The forms a grid axis may take, for messages.
const AXIS_FORMS: &str = "a list of values, { start, stop, num } or { start, stop, step }";

/// [`axis_values`] before the check for repeated values.
fn axis_values_as_written(key: &keys::Key, v: &toml::Value) -> Result<Vec<Value>, String> {
    match v {
        toml::Value::Array(items) => list_axis(key, items),
        toml::Value::Table(t) => range_axis(key, t),
        other => Err(format!(
            "grid axis `{}` must be {AXIS_FORMS}, not {} `{other}`; to fix one value write it in {}",
            key.name,
            other.type_str(),
            key.section.table()
        )),
    }
}

/// A list axis: 1..=[`MAX_AXIS_LEN`] values of `key`.
fn list_axis(key: &keys::Key, items: &[toml::Value]) -> Result<Vec<Value>, String> {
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

/// A range axis, `{ start, stop, num }` or `{ start, stop, step }`, of a
/// numeric key: its values, each in the key's range.
fn range_axis(key: &keys::Key, t: &toml::Table) -> Result<Vec<Value>, String> {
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
                "grid axis `{}`: unknown range key `{k}`{}; a range is {AXIS_FORMS}",
                key.name,
                did_you_mean(k, RANGE_KEYS.iter().copied())
            ));
        }
    }
    let start = range_number(key, t, "start")?;
    let stop = range_number(key, t, "stop")?;
    let (Some(start), Some(stop)) = (start, stop) else {
        return Err(format!(
            "grid axis `{}`: a range needs both `start` and `stop`; it is {AXIS_FORMS}",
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
                "grid axis `{}`: a range needs `num` or `step`; it is {AXIS_FORMS}",
                key.name
            ));
        }
        (Some(num), None) => num_range(key, num, start, stop)?,
        (None, Some(step)) => step_range(key, step, start, stop)?,
    };
    if let Some(e) = reals.iter().find_map(|&x| key.check_range(x).err()) {
        return Err(format!("grid axis `{}`: the range gives {e}", key.name));
    }
    range_values(key, reals)
}

/// `num` values from `start` to `stop`, both ends included (the last one
/// exactly `stop`).
fn num_range(
    key: &keys::Key,
    num: &toml::Value,
    start: f64,
    stop: f64,
) -> Result<Vec<f64>, String> {
    let num = match num {
        toml::Value::Integer(n) if *n >= 1 && *n as usize <= MAX_AXIS_LEN => *n as usize,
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
    Ok((0..num)
        .map(|i| {
            if i + 1 == num {
                stop
            } else {
                keys::tidy(start + (stop - start) * i as f64 / (num - 1) as f64)
            }
        })
        .collect())
}

/// The values from `start` by `step` up to `stop` (included when a step
/// lands on it, within rounding).
fn step_range(key: &keys::Key, step: f64, start: f64, stop: f64) -> Result<Vec<f64>, String> {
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
    Ok((0..count as usize)
        .map(|i| keys::tidy(start + step * i as f64))
        .collect())
}

/// A range's numbers as `key`'s values: whole numbers for a count.
fn range_values(key: &keys::Key, reals: Vec<f64>) -> Result<Vec<Value>, String> {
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

/// toml's message for the problem at `span` of `text`, in the file's words:
/// a whole number beyond i64 is "a number too large", a duplicate key is
/// named, and an unknown field gets a suggestion ([`explain_unknown_field`]).
pub(crate) fn explain_toml_error(
    message: &str,
    text: &str,
    span: Option<Range<usize>>,
    file: &str,
    kind: FileKind,
) -> String {
    let place = ErrorPlace::new(text, span);
    if message.contains("as i128") || message.contains("too large") {
        return place.number_too_large(message);
    }
    if message.starts_with("duplicate key") {
        return place.duplicate_key(message);
    }
    explain_unknown_field(message, file, kind)
}

/// The key set on a line (`key = value`), if it is one.
fn key_of_line(line: &str) -> Option<String> {
    line.split_once('=')
        .map(|(k, _)| k.trim().trim_matches('"').to_string())
        .filter(|k| !k.is_empty() && !k.starts_with('['))
}

/// Where in the file a problem toml reports is: what is written there, the
/// line it is on, and the table that line is in.
struct ErrorPlace<'t> {
    text: &'t str,
    /// The text of the problem's span, trimmed ("" without one).
    written: &'t str,
    /// Byte offset of the span's start (0 without one).
    start: usize,
    /// Byte offset of the start of its line.
    line_start: usize,
    /// Its line.
    line: &'t str,
    /// "in [model]", "in [[measured]]" or "at the top level".
    table_words: String,
    /// The 0-based line after the table's header (for an array of tables,
    /// this row's).
    table_first_line: usize,
}

impl<'t> ErrorPlace<'t> {
    fn new(text: &'t str, span: Option<Range<usize>>) -> ErrorPlace<'t> {
        let span = span.filter(|s| s.start <= s.end && s.end <= text.len());
        let written = span
            .as_ref()
            .and_then(|s| text.get(s.clone()))
            .map(str::trim)
            .unwrap_or("");
        // The key of the line the problem is on, and the table it is in.
        let start = span.as_ref().map_or(0, |s| s.start);
        let line_start = text[..start].rfind('\n').map_or(0, |i| i + 1);
        let line = text[line_start..].lines().next().unwrap_or("");
        // The header of the table the line is in (`[model]`, `[[measured]]`)
        // and where that table (for an array of tables, this row) begins.
        let header_line = text[..line_start]
            .lines()
            .enumerate()
            .filter(|(_, l)| l.trim().starts_with('['))
            .last();
        let table = header_line.map(|(_, l)| {
            let l = l.trim();
            let close = if l.starts_with("[[") { "]]" } else { "]" };
            l.find(close)
                .map_or(l.to_string(), |end| l[..end + close.len()].to_string())
        });
        let table_words = table
            .as_ref()
            .map_or("at the top level".to_string(), |t| format!("in {t}"));
        ErrorPlace {
            text,
            written,
            start,
            line_start,
            line,
            table_words,
            table_first_line: header_line.map_or(0, |(i, _)| i + 1),
        }
    }

    /// A whole number beyond i64: the number, and what its key allows.
    fn number_too_large(&self, message: &str) -> String {
        let number = message
            .split('`')
            .nth(1)
            .filter(|n| {
                n.trim_start_matches(['-', '+'])
                    .starts_with(|c: char| c.is_ascii_digit())
            })
            .unwrap_or(self.written)
            .to_string();
        let key = key_of_line(self.line);
        let what = match &key {
            Some(k) => format!("`{k}`: {number}"),
            None => number,
        };
        // What the key itself allows, when it is known.
        let allowed = match key.as_deref() {
            Some("seed") => format!(
                "; `seed` {} takes a whole number in 0..={}",
                self.table_words,
                i64::MAX
            ),
            Some(k) => keys::index(k).map_or(String::new(), |i| {
                let key = &KEYS[i];
                let unit = match key.unit {
                    "" | "1" => String::new(),
                    u => format!(" {u}"),
                };
                format!("; `{k}` allows {}{unit}", key.range_text())
            }),
            None => String::new(),
        };
        format!(
            "{what} is a number too large: a whole number must lie within ±{} (write a \
             smaller value){allowed}",
            i64::MAX
        )
    }

    /// A table or a key written twice: which, and where it was first.
    fn duplicate_key(&self, message: &str) -> String {
        let (text, written) = (self.text, self.written);
        let header = written.starts_with('[') || text[..self.start].trim_end().ends_with('[');
        let name = if header {
            written
                .trim_matches(|c| c == '[' || c == ']')
                .trim()
                .to_string()
        } else {
            written
                .split(['=', ' ', '\t'])
                .next()
                .unwrap_or(written)
                .trim_matches('"')
                .to_string()
        };
        if name.is_empty() {
            return message.to_string();
        }
        if header {
            return format!(
                "table [{name}] appears twice: write each table once, with all its keys"
            );
        }
        // Where it was set first: an earlier line of the same table (of
        // the same row, for an array of tables such as [[measured]]).
        let first = text[..self.line_start]
            .lines()
            .enumerate()
            .skip(self.table_first_line)
            .find(|(_, l)| key_of_line(l.trim()).as_deref() == Some(name.as_str()))
            .map(|(i, _)| i + 1);
        let earlier = first.map_or(String::new(), |l| format!(" (first on line {l})"));
        format!(
            "`{name}` is set twice {}{earlier}: set each key once (remove one)",
            self.table_words
        )
    }
}

/// Adds a suggestion to serde's "unknown field" messages, in the words of
/// the file's format `kind`: a table of the other format says which
/// format the file is and what to run (`raceway run`, `raceway calibrate`),
/// and the suggestion is never the word itself.
pub(crate) fn explain_unknown_field(message: &str, file: &str, kind: FileKind) -> String {
    let Some(rest) = message.split("unknown field `").nth(1) else {
        return message.to_string();
    };
    let Some(field) = rest.split('`').next() else {
        return message.to_string();
    };
    if let Some(i) = keys::index(field) {
        return match kind {
            FileKind::Sweep => format!(
                "`{field}` is a parameter: fix it in {} or make it an axis in [grid]",
                KEYS[i].section.table()
            ),
            FileKind::Calibration => format!(
                "`{field}` is a parameter: fix it in {}, set it in a [[measured]] row or free \
                 it in [fit]",
                KEYS[i].section.table()
            ),
        };
    }
    match (kind, field) {
        (FileKind::Sweep, "fit" | "measured") => {
            return format!(
                "this is a calibration file (it has [fit] or [[measured]]), not a sweep file: \
                 run it with `raceway calibrate {file}`"
            );
        }
        (FileKind::Calibration, "grid" | "sample" | "cases" | "output") => {
            return format!(
                "this is a sweep file (it has [{field}]), not a calibration file: run it with \
                 `raceway run {file}` (a calibration file has [fit] and [[measured]] rows \
                 instead; see sweeps/README.md, \"Calibration\")"
            );
        }
        _ => {}
    }
    let head = message.split(", expected").next().unwrap_or(message);
    let top = kind.top_keys();
    let nested: &[&str] = match kind {
        FileKind::Sweep => OUTPUT_KEYS,
        FileKind::Calibration => &[],
    };
    let cases: &[&str] = match kind {
        FileKind::Sweep => CASES_KEYS,
        FileKind::Calibration => &[],
    };
    let candidates = top
        .iter()
        .chain(nested)
        .chain(cases)
        .copied()
        .filter(|c| *c != field);
    match closest(field, candidates) {
        Some(c) => format!("{head}; did you mean `{c}`?"),
        None if nested.is_empty() => {
            format!("{head}; allowed at the top level: {}", top.join(", "))
        }
        None => format!(
            "{head}; allowed at the top level: {}; in [output]: {}; in [cases]: {}",
            top.join(", "),
            nested.join(", "),
            cases.join(", ")
        ),
    }
}
