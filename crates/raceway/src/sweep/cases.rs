//! `[cases]`: an explicit list of conditions, one row per case, read from a
//! CSV or Parquet file, from `[[cases.row]]` tables in the sweep file, or
//! given in memory ([`CaseTable::from_batches`], for the Python package).
//!
//! ```toml
//! [cases]
//! file = "conditions.csv"        # relative to the sweep file's folder; or .parquet
//! ```
//!
//! Every column is a sweep key, in the key's unit (the names of
//! `cases.parquet`'s key columns and of `[model]`); each row is one case,
//! combined with the `[model]` and `[solver]` keys fixed in the file, and
//! times a `[grid]` when there is one (the row varies fastest:
//! `case_id = grid_index × rows + row_index`, as a `[sample]`'s points).
//! The cases' order is the table's.
//!
//! A cell is read like the same value written in `[model]` (a number for
//! a real key, a whole number for a count, a word for a choice), and
//! checked against the key's whole range (not only raceway's ceilings), so
//! a bad cell is named by its row and column before any case runs. An
//! empty cell (a null) is an error: every row gives every column a value
//! (a key that some rows leave at its default is two tables, or its
//! default written out). Rows are counted from 1, the header not counted;
//! a CSV row's line in the file is said too.
//!
//! Identity: the rows are part of the sweep. [`Sweep::cases_sha256`] hashes
//! them (the same table gives the same hash from a CSV, a Parquet file,
//! inline rows or memory), and a run records a text of the sweep with the
//! rows written in (`row = [ … ]` in place of `file = …`;
//! [`Sweep::text_to_record`]), so `merge`, `sensitivity` and a resume's
//! message read the table the run ran, not a file that may have changed
//! or moved since. [`Sweep::sha256`] is that text's.
//!
//! [`Sweep::cases_sha256`]: crate::sweep::Sweep::cases_sha256
//! [`Sweep::sha256`]: crate::sweep::Sweep::sha256
//! [`Sweep::text_to_record`]: crate::sweep::Sweep::text_to_record

use std::fmt::Write as _;
use std::ops::Range;
use std::path::{Path, PathBuf};

use arrow::array::{Array, AsArray, RecordBatch};
use arrow::datatypes::{DataType, Float64Type, Int64Type};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use sha2::Digest;
use toml::Spanned;

use crate::error::{FileError, FileKind, Problem};
use crate::sweep::keys::{self, KEYS, Key, Kind, Value};
use crate::sweep::sample::SpanProblem;
use crate::sweep::wire::{WireCases, WireTable, scalar};
use crate::text::closest;

/// Most rows one `[cases]` table may have.
pub const MAX_ROWS: usize = 1_000_000;
/// Problems of one table reported before "and N more".
const MAX_TABLE_PROBLEMS: usize = 10;

/// Where a table's rows are, for messages.
#[derive(Clone, Debug)]
enum RowPlaces {
    /// Only their numbers (Parquet, memory).
    Numbered,
    /// A CSV file: each row's line.
    Lines(Vec<u64>),
    /// `[[cases.row]]` in the sweep file: each cell's span (row-major).
    Spans(Vec<Range<usize>>),
}

/// A table of conditions given in memory (not read from the sweep file),
/// or read from a `[cases]` section: each column a sweep key, each row one
/// case, every cell already checked against its key.
#[derive(Clone, Debug)]
pub struct CaseTable {
    /// What the table is called in messages ("conditions.csv", "cases").
    source: String,
    /// The columns' keys (indices into [`KEYS`]), in the table's order.
    columns: Vec<usize>,
    /// The cells, row-major: row r's value of column c at `r × columns + c`.
    cells: Vec<Value>,
    /// Number of rows.
    rows: usize,
    /// Where the rows are.
    places: RowPlaces,
}

impl CaseTable {
    /// The table given as Arrow `batches` (as Arrow gives them: a pyarrow
    /// table's, a Parquet file's), named `source` in messages ("cases" gives
    /// "cases row 3, column speed_rpm: …"). Columns are sweep keys in the
    /// keys' units: numbers (Float64/32/16, any integer type) for real and
    /// count keys, text (Utf8, LargeUtf8, Utf8View, or a dictionary of
    /// them) for words. Every problem (an unknown or repeated column, a
    /// column of the wrong type, a null, a value out of range, a fraction
    /// for a count, an unknown word, no rows) is an
    /// [`Error::InvalidFile`](crate::error::Error::InvalidFile) naming
    /// `source`, the row and the column.
    pub fn from_batches(source: &str, batches: &[RecordBatch]) -> crate::error::Result<CaseTable> {
        table_from_batches(source, batches).map_err(|list| {
            crate::error::Error::InvalidFile(FileError::new(
                FileKind::Sweep,
                source,
                list.into_iter()
                    .map(|message| Problem { at: None, message })
                    .collect(),
            ))
        })
    }

    /// What the table is called in messages.
    pub fn source(&self) -> &str {
        &self.source
    }

    /// The columns' keys (indices into [`KEYS`]), in the table's order.
    pub fn columns(&self) -> &[usize] {
        &self.columns
    }

    /// Number of rows (cases, before a `[grid]` multiplies them).
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Row `row`'s value (0-based) of column `column` (0-based, in
    /// [`CaseTable::columns`] order), in the key's unit.
    pub fn value(&self, row: usize, column: usize) -> &Value {
        &self.cells[row * self.columns.len() + column]
    }

    /// `conditions.csv row 3 (line 4)`, `[cases] row 3`, `cases row 3`:
    /// row `row` (0-based) as messages name it.
    pub fn row_name(&self, row: usize) -> String {
        match &self.places {
            RowPlaces::Numbered => format!("{} row {}", self.source, row + 1),
            RowPlaces::Lines(lines) => {
                format!("{} row {} (line {})", self.source, row + 1, lines[row])
            }
            RowPlaces::Spans(_) => format!("[cases] row {}", row + 1),
        }
    }

    /// Where the cell of row `row`, column `column` is in the sweep file
    /// (inline rows only).
    pub(crate) fn cell_span(&self, row: usize, column: usize) -> Option<Range<usize>> {
        match &self.places {
            RowPlaces::Spans(spans) => spans.get(row * self.columns.len() + column).cloned(),
            _ => None,
        }
    }

    /// Where column `column` is first set in the sweep file (inline rows
    /// only: the first row's key).
    pub(crate) fn column_span(&self, column: usize) -> Option<Range<usize>> {
        self.cell_span(0, column)
    }

    /// The column of key `key`, if the table has one.
    pub fn column_of(&self, key: usize) -> Option<usize> {
        self.columns.iter().position(|&k| k == key)
    }

    /// The table as a TOML `row = [ … ]` key (one inline table per row,
    /// values in `{:?}` form, which round-trips every f64), valid in a
    /// `[cases]` table and in an inline one; `note` is its first comment.
    pub(crate) fn toml_rows(&self, note: &str) -> String {
        let mut t = format!("row = [ # {note}\n");
        for r in 0..self.rows {
            t.push_str("  {");
            for (c, &key) in self.columns.iter().enumerate() {
                let sep = if c == 0 { " " } else { ", " };
                let _ = match self.value(r, c) {
                    Value::Real(x) => write!(t, "{sep}{} = {x:?}", KEYS[key].name),
                    Value::Count(n) => write!(t, "{sep}{} = {n}", KEYS[key].name),
                    Value::Choice(w) => write!(t, "{sep}{} = \"{w}\"", KEYS[key].name),
                    // Never in a table: an empty cell is an error.
                    Value::Absent => Ok(()),
                };
            }
            t.push_str(" },\n");
        }
        t.push(']');
        t
    }

    /// The first row (0-based) that repeats an earlier one, and that one:
    /// a case is deterministic, so a repeated row would run the same case
    /// twice (and make two cases with the same parameters, which `diff`
    /// cannot tell apart).
    fn first_repeat(&self) -> Option<(usize, usize)> {
        use std::hash::{Hash, Hasher};
        let width = self.columns.len();
        let row = |r: usize| &self.cells[r * width..(r + 1) * width];
        let mut seen: std::collections::HashMap<u64, Vec<usize>> =
            std::collections::HashMap::with_capacity(self.rows);
        for r in 0..self.rows {
            let mut h = std::collections::hash_map::DefaultHasher::new();
            for v in row(r) {
                match v {
                    Value::Real(x) => (0u8, (x + 0.0).to_bits()).hash(&mut h),
                    Value::Count(n) => (1u8, *n).hash(&mut h),
                    Value::Choice(w) => (2u8, w).hash(&mut h),
                    Value::Absent => 3u8.hash(&mut h),
                }
            }
            let same = seen.entry(h.finish()).or_default();
            if let Some(&earlier) = same.iter().find(|&&e| row(e) == row(r)) {
                return Some((r, earlier));
            }
            same.push(r);
        }
        None
    }

    /// The problem of a repeated row, if there is one (its row, 0-based).
    fn repeat_problem(&self) -> Option<(usize, String)> {
        self.first_repeat().map(|(r, earlier)| {
            (
                r,
                format!(
                    "{} repeats {}: give each condition once (a case is deterministic: a \
                     repeated row would run the same case twice)",
                    self.row_name(r),
                    self.row_name(earlier)
                ),
            )
        })
    }

    /// The canonical text of the table's content (columns, then each row),
    /// for [`crate::sweep::Sweep::cases_sha256`]: not its source or places.
    pub(crate) fn write_canonical(&self, t: &mut dyn std::fmt::Write) -> std::fmt::Result {
        write!(t, "cases rows {} columns", self.rows)?;
        for &k in &self.columns {
            write!(t, " {}", KEYS[k].name)?;
        }
        writeln!(t)?;
        for r in 0..self.rows {
            write!(t, "row")?;
            for c in 0..self.columns.len() {
                write!(t, " {:?}", self.value(r, c))?;
            }
            writeln!(t)?;
        }
        Ok(())
    }
}

/// Problems of one table, at most [`MAX_TABLE_PROBLEMS`] kept, the rest
/// counted.
struct TableProblems {
    list: Vec<SpanProblem>,
    more: usize,
}

impl TableProblems {
    fn new() -> TableProblems {
        TableProblems {
            list: Vec::new(),
            more: 0,
        }
    }

    fn push(&mut self, span: Option<Range<usize>>, message: String) {
        if self.list.len() < MAX_TABLE_PROBLEMS {
            self.list.push((span, message));
        } else {
            self.more += 1;
        }
    }

    fn is_empty(&self) -> bool {
        self.list.is_empty()
    }

    /// The problems, the count of those not kept on the last one.
    fn finish(mut self, source: &str) -> Vec<SpanProblem> {
        if self.more > 0
            && let Some((_, last)) = self.list.last_mut()
        {
            let _ = write!(last, "; ... and {} more problems in {source}", self.more);
        }
        self.list
    }
}

/// `x` within `key`'s whole range (the solver's bounds as well as raceway's
/// ceilings: what every case would reject whatever the other keys are).
fn check_bounds(key: &Key, x: f64) -> Result<(), String> {
    key.check_range(x)?;
    key.check_whole_range(x)
}

/// One cell of key `key`, written as the TOML value `v`: read as in
/// `[model]` ([`scalar`]), then checked against the key's whole range.
fn cell(key: &Key, v: &toml::Value) -> Result<Value, String> {
    let value = scalar(key, v)?;
    match value {
        Value::Real(x) => check_bounds(key, x)?,
        Value::Count(n) => check_bounds(key, n as f64)?,
        _ => {}
    }
    Ok(value)
}

/// The message of an empty cell.
fn empty_cell(place: &str) -> String {
    format!(
        "{place} is empty: every row gives every column a value (write the value; a key \
         left at its [model] value or default in every row is no column)"
    )
}

/// The columns named `names` (a header): each a sweep key, once; the
/// problems of those that are not.
fn header_keys(source: &str, names: &[&str], problems: &mut TableProblems) -> Vec<usize> {
    let mut columns = Vec::with_capacity(names.len());
    for (c, name) in names.iter().enumerate() {
        let name = name.trim();
        let Some(k) = keys::index(name) else {
            let hint = if name.starts_with("__index_level_") {
                " (pandas' index: write the table with index=False)".to_string()
            } else {
                match closest(name, KEYS.iter().map(|k| k.name)) {
                    Some(c) => format!("; did you mean `{c}`?"),
                    None => "; every column is a sweep key (see `raceway init` or \
                             sweeps/README.md for the keys)"
                        .to_string(),
                }
            };
            problems.push(
                None,
                format!("{source} column {}: unknown column `{name}`{hint}", c + 1),
            );
            continue;
        };
        if columns.contains(&k) {
            problems.push(
                None,
                format!("{source}: column `{name}` appears twice: give each key one column"),
            );
            continue;
        }
        columns.push(k);
    }
    if names.is_empty() {
        problems.push(
            None,
            format!("{source} has no columns: each column is a sweep key"),
        );
    }
    columns
}

/// The problem of a table with no rows, or too many.
fn row_count_problem(source: &str, rows: usize) -> Option<String> {
    if rows == 0 {
        Some(format!(
            "{source} has no rows: a [cases] table needs at least one (each row is a case)"
        ))
    } else if rows > MAX_ROWS {
        Some(format!(
            "{source} has {rows} rows, at most {MAX_ROWS} allowed: split it into several sweeps"
        ))
    } else {
        None
    }
}

/// A column's cells as TOML values, by what its Arrow type holds.
enum ArrowColumn {
    Ints(arrow::array::Int64Array),
    Floats(arrow::array::Float64Array),
    Words(arrow::array::StringArray),
}

/// What Arrow type `dt` holds for `key`: the column read as its values, or
/// why the column cannot be `key`'s.
fn arrow_column(key: &Key, array: &dyn Array) -> Result<ArrowColumn, String> {
    let dt = array.data_type();
    let text = match dt {
        DataType::Utf8 | DataType::LargeUtf8 | DataType::Utf8View => true,
        DataType::Dictionary(_, v) => {
            matches!(
                **v,
                DataType::Utf8 | DataType::LargeUtf8 | DataType::Utf8View
            )
        }
        _ => false,
    };
    let cast = |to: &DataType| {
        arrow::compute::cast(array, to).map_err(|e| format!("cannot be read as {to}: {e}"))
    };
    let wants = crate::sweep::wire::allowed(key);
    match key.kind {
        Kind::Choice(_) if text => Ok(ArrowColumn::Words(
            cast(&DataType::Utf8)?.as_string::<i32>().clone(),
        )),
        Kind::Choice(_) => Err(format!(
            "is of type {dt}, but `{}` takes a word ({wants}): write it as text",
            key.name
        )),
        _ if dt.is_integer() => Ok(ArrowColumn::Ints(
            cast(&DataType::Int64)?.as_primitive::<Int64Type>().clone(),
        )),
        _ if dt.is_floating()
            || matches!(dt, DataType::Decimal128(..) | DataType::Decimal256(..)) =>
        {
            Ok(ArrowColumn::Floats(
                cast(&DataType::Float64)?
                    .as_primitive::<Float64Type>()
                    .clone(),
            ))
        }
        _ => Err(format!(
            "is of type {dt}, but `{}` takes {wants}: write it as numbers (a float or \
             integer column)",
            key.name
        )),
    }
}

impl ArrowColumn {
    /// Row `i`'s value as TOML (None: null).
    fn get(&self, i: usize) -> Option<toml::Value> {
        match self {
            ArrowColumn::Ints(a) => a.is_valid(i).then(|| toml::Value::Integer(a.value(i))),
            ArrowColumn::Floats(a) => a.is_valid(i).then(|| toml::Value::Float(a.value(i))),
            ArrowColumn::Words(a) => a
                .is_valid(i)
                .then(|| toml::Value::String(a.value(i).to_string())),
        }
    }
}

/// [`CaseTable::from_batches`]'s reading: the table, or its problems.
pub(crate) fn table_from_batches(
    source: &str,
    batches: &[RecordBatch],
) -> Result<CaseTable, Vec<String>> {
    let mut problems = TableProblems::new();
    let Some(first) = batches.first() else {
        return Err(vec![row_count_problem(source, 0).unwrap_or_default()]);
    };
    let schema = first.schema();
    let names: Vec<&str> = schema.fields().iter().map(|f| f.name().as_str()).collect();
    let columns = header_keys(source, &names, &mut problems);
    let rows: usize = batches.iter().map(RecordBatch::num_rows).sum();
    if let Some(p) = row_count_problem(source, rows) {
        problems.push(None, p);
    }
    if !problems.is_empty() {
        return Err(strip(problems.finish(source)));
    }
    let mut cells = vec![Value::Absent; rows * columns.len()];
    let mut row0 = 0;
    for batch in batches {
        if batch.schema().fields() != schema.fields() {
            problems.push(
                None,
                format!(
                    "{source}: its batches have different columns (rows {} on): give one schema",
                    row0 + 1
                ),
            );
            break;
        }
        for (c, &key) in columns.iter().enumerate() {
            let k = &KEYS[key];
            let column = match arrow_column(k, batch.column(c).as_ref()) {
                Ok(column) => column,
                Err(e) => {
                    if row0 == 0 {
                        problems.push(None, format!("{source} column {}: {e}", k.name));
                    }
                    continue;
                }
            };
            for i in 0..batch.num_rows() {
                let place = || format!("{source} row {}, column {}", row0 + i + 1, k.name);
                match column.get(i).map(|v| cell(k, &v)) {
                    None => problems.push(None, empty_cell(&place())),
                    Some(Err(e)) => problems.push(None, format!("{}: {e}", place())),
                    Some(Ok(v)) => cells[(row0 + i) * columns.len() + c] = v,
                }
            }
        }
        row0 += batch.num_rows();
    }
    if !problems.is_empty() {
        return Err(strip(problems.finish(source)));
    }
    let table = CaseTable {
        source: source.to_string(),
        columns,
        cells,
        rows,
        places: RowPlaces::Numbered,
    };
    if let Some((_, p)) = table.repeat_problem() {
        return Err(vec![p]);
    }
    Ok(table)
}

/// The messages of placeless problems.
fn strip(list: Vec<SpanProblem>) -> Vec<String> {
    list.into_iter().map(|(_, m)| m).collect()
}

/// A CSV cell of key `key` as TOML: a word for a choice; a whole number,
/// a number, or else the text (which [`scalar`] refuses, in its words) for
/// a numeric key.
fn csv_cell(key: &Key, text: &str) -> toml::Value {
    if let Kind::Choice(_) = key.kind {
        return toml::Value::String(text.to_string());
    }
    if let Ok(i) = text.parse::<i64>() {
        return toml::Value::Integer(i);
    }
    match text.parse::<f64>() {
        Ok(x) => toml::Value::Float(x),
        Err(_) => toml::Value::String(text.to_string()),
    }
}

/// The CSV file `bytes` (a header row of sweep keys, then one row per
/// case), named `source` in messages.
pub(crate) fn table_from_csv(source: &str, bytes: &[u8]) -> Result<CaseTable, Vec<String>> {
    let mut problems = TableProblems::new();
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(true)
        .trim(csv::Trim::All)
        .from_reader(bytes);
    let header: Vec<String> = match reader.headers() {
        Ok(h) => h
            .iter()
            .map(|s| s.trim_start_matches('\u{feff}').to_string())
            .collect(),
        Err(e) => return Err(vec![format!("{source}: {}", csv_error(&e))]),
    };
    if header.iter().all(String::is_empty) {
        return Err(vec![format!(
            "{source} has no header row: its first line names the columns (sweep keys, \
             e.g. speed_rpm,load_n)"
        )]);
    }
    let names: Vec<&str> = header.iter().map(String::as_str).collect();
    let columns = header_keys(source, &names, &mut problems);
    if !problems.is_empty() {
        return Err(strip(problems.finish(source)));
    }
    let mut cells = Vec::new();
    let mut lines = Vec::new();
    for (r, record) in reader.records().enumerate() {
        let record = match record {
            Ok(record) => record,
            Err(e) => {
                problems.push(None, format!("{source} row {}: {}", r + 1, csv_error(&e)));
                break;
            }
        };
        let line = record.position().map_or(0, csv::Position::line);
        if lines.len() == MAX_ROWS {
            problems.push(
                None,
                format!(
                    "{source} has more than {MAX_ROWS} rows (row {} is on line {line}), at \
                     most {MAX_ROWS} allowed: split it into several sweeps",
                    r + 1
                ),
            );
            break;
        }
        lines.push(line);
        for (c, &key) in columns.iter().enumerate() {
            let k = &KEYS[key];
            let text = record.get(c).unwrap_or("");
            let place = || format!("{source} row {} (line {line}), column {}", r + 1, k.name);
            if text.is_empty() {
                problems.push(None, empty_cell(&place()));
                cells.push(Value::Absent);
                continue;
            }
            match cell(k, &csv_cell(k, text)) {
                Ok(v) => cells.push(v),
                Err(e) => {
                    problems.push(None, format!("{}: {e}", place()));
                    cells.push(Value::Absent);
                }
            }
        }
    }
    if problems.is_empty()
        && let Some(p) = row_count_problem(source, lines.len())
    {
        problems.push(None, p);
    }
    if !problems.is_empty() {
        return Err(strip(problems.finish(source)));
    }
    let table = CaseTable {
        source: source.to_string(),
        columns,
        rows: lines.len(),
        cells,
        places: RowPlaces::Lines(lines),
    };
    if let Some((_, p)) = table.repeat_problem() {
        return Err(vec![p]);
    }
    Ok(table)
}

/// A CSV reader's error in the file's words (its line, not its byte).
fn csv_error(e: &csv::Error) -> String {
    match e.kind() {
        csv::ErrorKind::UnequalLengths {
            pos,
            expected_len,
            len,
        } => format!(
            "{}{len} fields, but the header has {expected_len}: every row has one field per column",
            pos.as_ref()
                .map_or(String::new(), |p| format!("line {}: ", p.line()))
        ),
        csv::ErrorKind::Utf8 { pos, .. } => format!(
            "{}is not UTF-8 text: save the file as UTF-8",
            pos.as_ref()
                .map_or(String::new(), |p| format!("line {}: ", p.line()))
        ),
        _ => e.to_string(),
    }
}

/// The Parquet file at `path`, named `source` in messages: its batches
/// read by [`table_from_batches`] (so a file and a table in memory are read
/// by the same code).
fn table_from_parquet(source: &str, path: &Path) -> Result<CaseTable, Vec<String>> {
    let bad =
        |e: &dyn std::fmt::Display| vec![format!("{source} is not a Parquet file that reads: {e}")];
    let file = std::fs::File::open(path).map_err(|e| bad(&e))?;
    let reader = ParquetRecordBatchReaderBuilder::try_new(file)
        .map_err(|e| bad(&e))?
        .build()
        .map_err(|e| bad(&e))?;
    let batches: Vec<RecordBatch> = reader.collect::<Result<_, _>>().map_err(|e| bad(&e))?;
    table_from_batches(source, &batches)
}

/// `[[cases.row]]` tables of the sweep file: every row sets the same keys
/// (the first row's, in its order), each cell placed in the file.
fn table_from_rows(rows: &[Spanned<WireTable>]) -> Result<CaseTable, Vec<SpanProblem>> {
    let mut problems = TableProblems::new();
    let Some(first) = rows.first() else {
        return Err(vec![(
            None,
            "[cases] has no rows: give [[cases.row]] tables, or `file`".to_string(),
        )]);
    };
    let mut first_keys: Vec<&Spanned<String>> = first.get_ref().keys().collect();
    first_keys.sort_by_key(|k| k.span().start);
    let names: Vec<&str> = first_keys.iter().map(|k| k.get_ref().as_str()).collect();
    // The unknown keys, placed where they are written.
    let mut scratch = TableProblems::new();
    let columns = header_keys("[cases]", &names, &mut scratch);
    for k in &first_keys {
        if keys::index(k.get_ref()).is_none() {
            let hint = closest(k.get_ref(), KEYS.iter().map(|k| k.name))
                .map_or(String::new(), |c| format!("; did you mean `{c}`?"));
            problems.push(
                Some(k.span()),
                format!("[cases] row 1: unknown key `{}`{hint}", k.get_ref()),
            );
        }
    }
    if let Some(p) = row_count_problem("[cases]", rows.len()) {
        problems.push(Some(first.span()), p);
    }
    if first_keys.is_empty() {
        problems.push(
            Some(first.span()),
            "[cases] row 1 sets no key: each row sets the sweep keys of its case".to_string(),
        );
    }
    let mut cells = Vec::with_capacity(rows.len() * columns.len());
    let mut spans = Vec::with_capacity(rows.len() * columns.len());
    for (r, row) in rows.iter().enumerate() {
        read_row(r, row, &columns, &mut cells, &mut spans, &mut problems);
    }
    if !problems.is_empty() {
        return Err(problems.finish("[cases]"));
    }
    let table = CaseTable {
        source: "[cases]".to_string(),
        columns,
        rows: rows.len(),
        cells,
        places: RowPlaces::Spans(spans),
    };
    if let Some((r, p)) = table.repeat_problem() {
        return Err(vec![(table.cell_span(r, 0), p)]);
    }
    Ok(table)
}

/// Row `r` of `[[cases.row]]`: its value of each column (into `cells`,
/// placed in `spans`), and a problem for a key the first row does not set.
fn read_row(
    r: usize,
    row: &Spanned<WireTable>,
    columns: &[usize],
    cells: &mut Vec<Value>,
    spans: &mut Vec<Range<usize>>,
    problems: &mut TableProblems,
) {
    let table = row.get_ref();
    for k in table.keys() {
        let known = keys::index(k.get_ref());
        if r > 0 && known.is_some_and(|i| !columns.contains(&i)) {
            problems.push(
                Some(k.span()),
                format!(
                    "[cases] row {}: `{}` is not set in row 1: every row sets the same keys",
                    r + 1,
                    k.get_ref()
                ),
            );
        } else if r > 0 && known.is_none() {
            let hint = closest(k.get_ref(), KEYS.iter().map(|k| k.name))
                .map_or(String::new(), |c| format!("; did you mean `{c}`?"));
            problems.push(
                Some(k.span()),
                format!("[cases] row {}: unknown key `{}`{hint}", r + 1, k.get_ref()),
            );
        }
    }
    for &key in columns {
        let k = &KEYS[key];
        match table.iter().find(|(name, _)| name.get_ref() == k.name) {
            None => {
                problems.push(
                    Some(row.span()),
                    format!(
                        "[cases] row {} does not set `{}` (row 1 does): every row sets the \
                         same keys",
                        r + 1,
                        k.name
                    ),
                );
                cells.push(Value::Absent);
                spans.push(row.span());
            }
            Some((name, v)) => {
                match cell(k, v.get_ref()) {
                    Ok(value) => cells.push(value),
                    Err(e) => {
                        problems.push(Some(v.span()), format!("[cases] row {}: {e}", r + 1));
                        cells.push(Value::Absent);
                    }
                }
                spans.push(name.span());
            }
        }
    }
}

/// A `[cases]` section read: the table, and the text a run records for
/// the sweep when it is not the file's own (a file's rows written in).
pub(crate) struct ReadCases {
    pub(crate) table: CaseTable,
    pub(crate) recorded_text: Option<String>,
}

/// The `[cases]` section `wire` of the sweep file `sweep_file` (its text
/// `text`): `file` (found in the sweep file's folder) or `row`s, not both;
/// the problems placed in the sweep file.
pub(crate) fn read_section(
    sweep_file: &str,
    text: &str,
    wire: &Spanned<WireCases>,
) -> Result<ReadCases, Vec<SpanProblem>> {
    let section = wire.get_ref();
    match (&section.file, &section.row) {
        (Some(file), Some(_)) => Err(vec![(
            Some(file.span()),
            "[cases] has both `file` and [[cases.row]] tables: give the table one way \
             (remove `file` or the rows)"
                .to_string(),
        )]),
        (None, None) => Err(vec![(
            Some(wire.span()),
            "[cases] is empty: give `file = \"conditions.csv\"` (or .parquet), or \
             [[cases.row]] tables"
                .to_string(),
        )]),
        (None, Some(rows)) => Ok(ReadCases {
            table: table_from_rows(rows)?,
            recorded_text: None,
        }),
        (Some(file), None) => {
            let (table, sha) = read_file(sweep_file, file)?;
            let recorded = record_file_rows(text, file, &sha, &table);
            Ok(ReadCases {
                table,
                recorded_text: Some(recorded),
            })
        }
    }
}

/// Where `[cases] file` = `written` of the sweep file `sweep_file` is:
/// relative to the sweep file's folder (as is), unless absolute.
pub fn resolve(sweep_file: &str, written: &str) -> PathBuf {
    let folder = Path::new(sweep_file).parent().unwrap_or(Path::new(""));
    folder.join(written)
}

/// The table file `file` names (a `.csv` or `.parquet` file), read; with
/// the sha256 of its bytes.
fn read_file(
    sweep_file: &str,
    file: &Spanned<String>,
) -> Result<(CaseTable, String), Vec<SpanProblem>> {
    let written = file.get_ref();
    let path = resolve(sweep_file, written);
    let place = |list: Vec<String>| -> Vec<SpanProblem> {
        list.into_iter().map(|m| (Some(file.span()), m)).collect()
    };
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    let is_csv = match ext.as_deref() {
        Some("csv") => true,
        Some("parquet" | "pq") => false,
        _ => {
            return Err(place(vec![format!(
                "[cases] `file` = \"{written}\" must be a .csv or .parquet file"
            )]));
        }
    };
    if !path.is_file() {
        return Err(place(vec![format!(
            "[cases] `file` = \"{written}\": no file {} (the path is relative to the sweep \
             file's folder)",
            path.display()
        )]));
    }
    let bytes = std::fs::read(&path).map_err(|e| {
        place(vec![format!(
            "[cases] `file` = \"{written}\": cannot read {}: {e}",
            path.display()
        )])
    })?;
    let sha: String = sha2::Sha256::digest(&bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect();
    let table = if is_csv {
        table_from_csv(written, &bytes)
    } else {
        table_from_parquet(written, &path)
    };
    Ok((table.map_err(place)?, sha))
}

/// The sweep file `text` with its `[cases] file = …` replaced by the rows
/// of `table` (`row = [ … ]`, noting the file and its sha256): the text a
/// run records, which reads back to the same cases with no file.
fn record_file_rows(text: &str, file: &Spanned<String>, sha: &str, table: &CaseTable) -> String {
    let value = file.span();
    // The key before the value: `file`, `"file"` or `'file'`.
    let eq = text[..value.start].rfind('=').unwrap_or(value.start);
    let key_end = text[..eq].trim_end().len();
    let head = &text[..key_end];
    let start = ["\"file\"", "'file'", "file"]
        .iter()
        .find(|k| head.ends_with(**k))
        .map_or(value.start, |k| key_end - k.len());
    let note = format!(
        "the rows of {} (sha256 {sha}) as raceway read them",
        file.get_ref().escape_debug()
    );
    format!(
        "{}{}{}",
        &text[..start],
        table.toml_rows(&note),
        &text[value.end..]
    )
}

/// The sweep text `text` (which has no `[cases]`) with the in-memory
/// `table` written in as a `[cases]` section: the text a run records.
pub(crate) fn record_memory_rows(text: &str, table: &CaseTable) -> String {
    let sep = if text.is_empty() || text.ends_with('\n') {
        ""
    } else {
        "\n"
    };
    format!(
        "{text}{sep}\n[cases]\n{}\n",
        table.toml_rows(&format!(
            "the rows of {}, given in memory",
            table.source.escape_debug()
        ))
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use arrow::array::{ArrayRef, DictionaryArray, Float64Array, Int32Array, LargeStringArray};
    use arrow::datatypes::Int8Type;
    use std::sync::Arc;

    fn batch(columns: Vec<(&str, ArrayRef)>) -> RecordBatch {
        RecordBatch::try_from_iter(columns).unwrap()
    }

    #[test]
    fn arrow_columns_of_every_usual_type_read() {
        let b = |speed: f64| {
            let words: DictionaryArray<Int8Type> =
                vec!["outer", "inner", "outer"].into_iter().collect();
            batch(vec![
                (
                    "speed_rpm",
                    Arc::new(Float64Array::from(vec![speed, 900.0, 1e3])) as ArrayRef,
                ),
                ("n_balls", Arc::new(Int32Array::from(vec![8, 9, 10]))),
                ("defect_location", Arc::new(words)),
                (
                    "defect_profile",
                    Arc::new(LargeStringArray::from(vec!["sine", "dent", "flat"])),
                ),
            ])
        };
        let t = CaseTable::from_batches("cases", &[b(600.0)]).unwrap();
        assert_eq!(t.rows(), 3);
        // The batches of one table (a second one repeating all but a row
        // is refused: the repeated rows).
        let e = table_from_batches("cases", &[b(600.0), b(700.0)]).unwrap_err();
        assert!(e[0].starts_with("cases row 5 repeats cases row 2"), "{e:?}");
        let t = table_from_batches("cases", &[b(600.0), b(700.0).slice(0, 1)]).unwrap();
        assert_eq!(t.rows(), 4);
        assert_eq!(t.value(3, 0), &Value::Real(700.0));
        assert_eq!(t.value(1, 0), &Value::Real(900.0));
        assert_eq!(t.value(2, 1), &Value::Count(10));
        assert_eq!(t.value(1, 2), &Value::Choice("inner"));
        assert_eq!(t.value(2, 3), &Value::Choice("flat"));
    }

    #[test]
    fn a_decimal_column_as_duckdb_writes_it_reads_as_numbers() {
        let dec = arrow::array::Decimal128Array::from(vec![6005])
            .with_precision_and_scale(5, 1)
            .unwrap();
        let b = batch(vec![("speed_rpm", Arc::new(dec) as ArrayRef)]);
        let t = CaseTable::from_batches("cases", &[b]).unwrap();
        assert_eq!(t.value(0, 0), &Value::Real(600.5));
    }

    #[test]
    fn a_bad_arrow_cell_names_row_and_column() {
        let b = batch(vec![
            (
                "speed_rpm",
                Arc::new(Float64Array::from(vec![Some(600.0), None, Some(-1.0)])) as ArrayRef,
            ),
            (
                "defect_location",
                Arc::new(arrow::array::StringArray::from(vec![
                    "outer", "outre", "inner",
                ])),
            ),
        ]);
        let e = table_from_batches("cases", &[b]).unwrap_err();
        assert!(
            e[0].starts_with("cases row 2, column speed_rpm is empty"),
            "{e:?}"
        );
        assert!(
            e.iter().any(|m| m
                .starts_with("cases row 3, column speed_rpm: `speed_rpm` = -1 is out of range")),
            "{e:?}"
        );
        assert!(
            e.iter()
                .any(|m| m.starts_with("cases row 2, column defect_location:")
                    && m.contains("did you mean \"outer\"")),
            "{e:?}"
        );
    }

    #[test]
    fn a_text_column_for_a_number_is_named_once() {
        let b = batch(vec![(
            "load_n",
            Arc::new(arrow::array::StringArray::from(vec!["1", "2"])) as ArrayRef,
        )]);
        let e = table_from_batches("t.parquet", &[b]).unwrap_err();
        assert_eq!(e.len(), 1, "{e:?}");
        assert!(
            e[0].starts_with("t.parquet column load_n: is of type Utf8"),
            "{e:?}"
        );
    }

    #[test]
    fn csv_cells_are_read_as_in_model_and_placed_by_row_and_line() {
        let t = table_from_csv(
            "c.csv",
            b"speed_rpm, n_balls ,defect_location\n600,8,outer\n1e3,9.0,inner\n",
        )
        .unwrap();
        assert_eq!(t.rows(), 2);
        assert_eq!(t.value(1, 0), &Value::Real(1000.0));
        assert_eq!(t.value(1, 1), &Value::Count(9));
        assert_eq!(t.row_name(1), "c.csv row 2 (line 3)");
        let e = table_from_csv(
            "c.csv",
            b"speed_rpm,n_balls\n600,8\n600,2.5\n,8\n600\nx,8\n",
        )
        .unwrap_err();
        assert!(
            e[0].starts_with(
                "c.csv row 2 (line 3), column n_balls: `n_balls` must be a whole number"
            ),
            "{e:?}"
        );
        assert!(
            e[1].starts_with("c.csv row 3 (line 4), column speed_rpm is empty"),
            "{e:?}"
        );
        assert!(
            e[2].contains("row 4: line 5: 1 fields, but the header has 2"),
            "{e:?}"
        );
    }

    #[test]
    fn csv_headers_name_unknown_and_repeated_columns() {
        let e = table_from_csv("c.csv", b"spead_rpm,load_n,load_n\n600,1,1\n").unwrap_err();
        assert!(
            e[0].contains("unknown column `spead_rpm`; did you mean `speed_rpm`?"),
            "{e:?}"
        );
        assert!(e[1].contains("column `load_n` appears twice"), "{e:?}");
        let e = table_from_csv("c.csv", b"speed_rpm\n").unwrap_err();
        assert!(e[0].contains("has no rows"), "{e:?}");
    }

    #[test]
    fn rows_written_as_toml_read_back_to_the_same_table() {
        let t = table_from_csv(
            "c.csv",
            b"speed_rpm,n_balls,defect_location,step_s\n600.5,8,outer,1e-6\n",
        )
        .unwrap();
        let text = format!("[cases]\n{}\n", t.toml_rows("note"));
        let wire: toml::Table = toml::from_str(&text).unwrap();
        let rows = wire["cases"]["row"].as_array().unwrap();
        assert_eq!(rows.len(), 1);
        assert_eq!(rows[0]["step_s"].as_float(), Some(1e-6));
        assert_eq!(rows[0]["n_balls"].as_integer(), Some(8));
    }
}
