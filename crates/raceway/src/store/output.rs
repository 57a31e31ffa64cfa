//! The results folder: `cases.parquet`, `spectra.parquet` and `summary.json`.
//!
//! Parquet files are streamed (rows are appended in `case_id` order as cases
//! finish and flushed in row groups, so memory does not grow with the sweep),
//! compressed with zstd, and carry the sweep name, file hash and raceway
//! version in their key-value metadata. Every numeric column's unit is in its
//! Arrow field metadata under "unit". Each file is written under a temporary
//! name in the destination folder and renamed into place only when complete.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{Context, Result};
use arrow::array::{ArrayRef, Float64Builder, Int64Builder, StringBuilder};
use arrow::datatypes::{DataType, Field, Schema, SchemaRef};
use arrow::record_batch::RecordBatch;
use parquet::arrow::ArrowWriter;
use parquet::basic::{Compression, ZstdLevel};
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;
use raceway_core::{CaseResult, FEATURE_COLUMNS, SpectrumOutput};

use crate::sweep::Sweep;
use crate::sweep::keys::{KEYS, Kind, Value};

/// Rows of `cases.parquet` buffered before they are handed to the writer.
const CASE_BATCH_ROWS: usize = 256;
/// Rows per row group of `cases.parquet`.
const CASE_ROW_GROUP_ROWS: usize = 4096;
/// Rows of `spectra.parquet` buffered before they are handed to the writer.
const SPECTRA_BATCH_ROWS: usize = 65_536;
/// Rows per row group of `spectra.parquet`.
const SPECTRA_ROW_GROUP_ROWS: usize = 262_144;
/// Rows of `waveforms.parquet` / `poincare.parquet` buffered per batch.
const LONG_BATCH_ROWS: usize = 65_536;
/// Rows per row group of `waveforms.parquet` / `poincare.parquet`.
const LONG_ROW_GROUP_ROWS: usize = 262_144;

/// The version and commit this binary was built from.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");
/// `git rev-parse HEAD` at build time, or "unknown".
pub const GIT_COMMIT: &str = env!("RACEWAY_GIT_COMMIT");

/// What one case produced, as the writer needs it.
#[derive(Debug)]
pub struct Outcome {
    /// The case.
    pub id: usize,
    /// Wall time of the case, s.
    pub wall_s: f64,
    /// The result, or why the case failed (formatted only where
    /// `cases.parquet`'s `error` column and summary.json's failures are
    /// written).
    pub result: Result<CaseResult, CaseFailure>,
}

/// Why one case failed, as data.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum CaseFailure {
    /// The case's parameters are invalid (found when it was built).
    #[error("{0}")]
    Invalid(crate::sweep::CaseProblem),
    /// The core's error: the integration diverged, the defect found no
    /// contact, …
    #[error("{0}")]
    Case(raceway_core::CaseError),
    /// The solver panicked (its message); the other cases ran on.
    #[error("internal error: the solver panicked: {0}")]
    Panicked(String),
}

/// How every temporary file's name ends.
pub const TEMP_SUFFIX: &str = ".partial";

/// Removes the temporaries (`.*.partial`) a killed process left in `dir`;
/// call it only while holding the folder's lock.
pub fn remove_stale_temporaries(dir: &Path) -> Result<()> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Ok(());
    };
    for e in entries.flatten() {
        let name = e.file_name();
        let name = name.to_string_lossy();
        if name.starts_with('.') && name.ends_with(TEMP_SUFFIX) {
            remove_if_exists(&e.path())?;
        }
    }
    Ok(())
}

/// A file written under a temporary name and renamed into place by
/// [`PendingFile::commit`]; dropped uncommitted, the temporary is removed.
#[derive(Debug)]
pub struct PendingFile {
    tmp: PathBuf,
    dest: PathBuf,
    done: bool,
}

impl PendingFile {
    /// Creates `dir/.name.PID.partial` for the eventual `dir/name` (named
    /// by this process's id, so that no two processes ever share a
    /// temporary, even outside the folder lock).
    pub fn create(dir: &Path, name: &str) -> Result<(PendingFile, File)> {
        let tmp = dir.join(format!(".{name}.{}{TEMP_SUFFIX}", std::process::id()));
        let dest = dir.join(name);
        let file = File::create(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
        Ok((
            PendingFile {
                tmp,
                dest,
                done: false,
            },
            file,
        ))
    }

    /// The temporary's path (the file as written so far).
    pub fn temporary_path(&self) -> &Path {
        &self.tmp
    }

    /// Renames the temporary to its final name.
    pub fn commit(mut self) -> Result<PathBuf> {
        std::fs::rename(&self.tmp, &self.dest).with_context(|| {
            format!("renaming {} to {}", self.tmp.display(), self.dest.display())
        })?;
        self.done = true;
        Ok(self.dest.clone())
    }
}

impl Drop for PendingFile {
    fn drop(&mut self) {
        if !self.done {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Writes `dir/name` atomically and durably: `write` fills a
/// [`PendingFile`], which is synced to disk and renamed into place; a failed
/// write leaves the old file (if any) and no temporary. Returns the path.
/// The caller syncs `dir` ([`sync_dir`]) once its files are all written.
pub fn write_durably(
    dir: &Path,
    name: &str,
    write: impl FnOnce(&mut File) -> Result<()>,
) -> Result<PathBuf> {
    let (pending, mut f) = PendingFile::create(dir, name)?;
    write(&mut f)
        .and_then(|()| Ok(f.sync_all()?))
        .with_context(|| format!("writing {}", dir.join(name).display()))?;
    drop(f);
    pending.commit()
}

/// How [`write_json`] lays the JSON out.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JsonLayout {
    /// One line, no trailing newline.
    Compact,
    /// Indented, ending in a newline.
    Pretty,
}

/// Reads the JSON file at `path` into a `T` (None when it is absent); a
/// file that does not parse is "PATH: not a raceway WHAT".
pub fn read_json_if_exists<T: serde::de::DeserializeOwned>(
    path: &Path,
    what: &str,
) -> Result<Option<T>> {
    match std::fs::read_to_string(path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(e).with_context(|| format!("reading {}", path.display())),
        Ok(text) => serde_json::from_str(&text)
            .map(Some)
            .with_context(|| format!("{}: not a raceway {what}", path.display())),
    }
}

/// Serialises `value` into `f` through a buffer, flushed before it
/// returns (the caller syncs): serde_json writes token by token, and
/// unbuffered that was one `write` call per token (1 849 for a one-case
/// summary.json).
pub fn write_json(f: &mut File, value: &impl serde::Serialize, layout: JsonLayout) -> Result<()> {
    use std::io::Write;
    let mut w = std::io::BufWriter::new(f);
    match layout {
        JsonLayout::Compact => serde_json::to_writer(&mut w, value)?,
        JsonLayout::Pretty => {
            serde_json::to_writer_pretty(&mut w, value)?;
            w.write_all(b"\n")?;
        }
    }
    w.flush()?;
    Ok(())
}

/// Writes one record batch as the Parquet file `dir/name` with `props`,
/// atomically and durably ([`write_durably`]).
pub fn write_parquet_batch(
    dir: &Path,
    name: &str,
    batch: &RecordBatch,
    props: WriterProperties,
) -> Result<PathBuf> {
    write_durably(dir, name, |f| {
        let mut w = ArrowWriter::try_new(f.try_clone()?, batch.schema(), Some(props))?;
        w.write(batch)?;
        w.close()?;
        Ok(())
    })
}

/// Feeds the bytes of the file at `path` to `consume`, in order, in
/// blocks of 1 MiB; returns the file's length, bytes.
pub fn for_each_block(path: &Path, mut consume: impl FnMut(&[u8])) -> Result<u64> {
    use std::io::Read;
    let mut f = File::open(path).with_context(|| format!("opening {}", path.display()))?;
    let mut buf = vec![0u8; 1 << 20];
    let mut bytes = 0u64;
    loop {
        let n = f
            .read(&mut buf)
            .with_context(|| format!("reading {}", path.display()))?;
        if n == 0 {
            return Ok(bytes);
        }
        consume(&buf[..n]);
        bytes += n as u64;
    }
}

/// sha256 of the file at `path`, lower-case hex.
pub fn file_sha256(path: &Path) -> Result<String> {
    use sha2::{Digest, Sha256};
    let mut h = Sha256::new();
    for_each_block(path, |block| h.update(block))?;
    Ok(crate::sweep::parse::hex(&h.finalize()))
}

/// fsyncs a folder so that renames in it are durable.
pub fn sync_dir(dir: &Path) -> Result<()> {
    File::open(dir)
        .and_then(|f| f.sync_all())
        .with_context(|| format!("syncing folder {}", dir.display()))
}

/// Removes `path`; a missing file is not an error.
pub fn remove_if_exists(path: &Path) -> Result<()> {
    match std::fs::remove_file(path) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
            Err(e).with_context(|| format!("removing {}", path.display()))
        }
        _ => Ok(()),
    }
}

fn unit_field(name: &str, data_type: DataType, nullable: bool, unit: &str) -> Field {
    let field = Field::new(name, data_type, nullable);
    if unit.is_empty() {
        field
    } else {
        field.with_metadata([("unit", unit)])
    }
}

/// Writer properties of a raceway table (zstd, row groups, metadata, and
/// raceway as the footer's `created_by`: a file another writer rewrote
/// names that writer instead, see [`crate::store::integrity`]).
pub fn properties(sweep: &Sweep, table: &str, row_group_rows: usize) -> Result<WriterProperties> {
    let kv = |k: &str, v: &str| KeyValue::new(format!("raceway.{k}"), v.to_string());
    Ok(WriterProperties::builder()
        .set_created_by(created_by())
        .set_compression(Compression::ZSTD(ZstdLevel::try_new(3)?))
        .set_max_row_group_row_count(Some(row_group_rows))
        .set_key_value_metadata(Some(vec![
            kv("table", table),
            kv("sweep_name", sweep.name()),
            kv("sweep_sha256", sweep.sha256()),
            kv("sweep_cases_sha256", &sweep.cases_sha256()),
            kv("version", VERSION),
            kv("git_commit", GIT_COMMIT),
        ]))
        .build())
}

enum Column {
    F64(Float64Builder),
    I64(Int64Builder),
    Str(StringBuilder),
}

impl Column {
    fn finish(&mut self) -> ArrayRef {
        match self {
            Column::F64(b) => Arc::new(b.finish()),
            Column::I64(b) => Arc::new(b.finish()),
            Column::Str(b) => Arc::new(b.finish()),
        }
    }

    fn f64(&mut self, v: Option<f64>) {
        match self {
            Column::F64(b) => b.append_option(v),
            _ => unreachable!("column is not Float64"),
        }
    }

    fn i64(&mut self, v: Option<i64>) {
        match self {
            Column::I64(b) => b.append_option(v),
            _ => unreachable!("column is not Int64"),
        }
    }

    fn str(&mut self, v: Option<&str>) {
        match self {
            Column::Str(b) => b.append_option(v),
            _ => unreachable!("column is not Utf8"),
        }
    }
}

fn builder(data_type: &DataType) -> Column {
    match data_type {
        DataType::Float64 => Column::F64(Float64Builder::new()),
        DataType::Int64 => Column::I64(Int64Builder::new()),
        _ => Column::Str(StringBuilder::new()),
    }
}

/// The schema of `cases.parquet`: case_id, status, error, every key, every
/// feature, solver statistics, wall_s.
pub fn cases_schema() -> SchemaRef {
    let mut fields = vec![
        unit_field("case_id", DataType::Int64, false, "1"),
        Field::new("status", DataType::Utf8, false),
        Field::new("error", DataType::Utf8, true),
    ];
    for key in KEYS {
        // Only the method-specific settings can be absent.
        let nullable = crate::sweep::keys::may_be_absent(key.name);
        fields.push(match key.kind {
            Kind::Real => unit_field(key.name, DataType::Float64, nullable, key.unit),
            Kind::Count => unit_field(key.name, DataType::Int64, nullable, key.unit),
            Kind::Choice(_) => Field::new(key.name, DataType::Utf8, nullable),
        });
    }
    for (name, unit) in FEATURE_COLUMNS {
        fields.push(unit_field(name, DataType::Float64, true, unit));
    }
    for name in ["steps", "rejected_steps", "rhs_evals"] {
        fields.push(unit_field(name, DataType::Int64, true, "1"));
    }
    fields.push(unit_field("wall_s", DataType::Float64, false, "s"));
    Arc::new(Schema::new(fields))
}

/// The schema of `spectra.parquet`.
pub fn spectra_schema() -> SchemaRef {
    Arc::new(Schema::new(vec![
        unit_field("case_id", DataType::Int64, false, "1"),
        unit_field("freq_hz", DataType::Float64, false, "Hz"),
        unit_field("amp_ms2", DataType::Float64, false, "m/s^2"),
        unit_field("env_amp_ms2sq", DataType::Float64, false, "(m/s^2)^2"),
    ]))
}

/// The schema of `waveforms.parquet`: ÿ of each ok case over its record.
pub fn waveforms_schema() -> SchemaRef {
    Arc::new(Schema::new(vec![
        unit_field("case_id", DataType::Int64, false, "1"),
        unit_field("t_s", DataType::Float64, false, "s"),
        unit_field("accel_y_ms2", DataType::Float64, false, "m/s^2"),
    ]))
}

/// The schema of `poincare.parquet`: the stroboscopic section (inner-ring y
/// once per BPFO period over the record) of each ok case.
pub fn poincare_schema() -> SchemaRef {
    Arc::new(Schema::new(vec![
        unit_field("case_id", DataType::Int64, false, "1"),
        unit_field("k", DataType::Int64, false, "1"),
        unit_field("y_um", DataType::Float64, false, "um"),
    ]))
}

/// A streaming table: its rows go to a Parquet file in batches, or are
/// kept in memory ([`ResultsWriter::in_memory`]).
struct Table {
    schema: SchemaRef,
    columns: Vec<Column>,
    rows: usize,
    batch_rows: usize,
    sink: TableSink,
}

/// Where a [`Table`]'s batches go.
enum TableSink {
    /// A Parquet file under its temporary name.
    File {
        writer: Box<ArrowWriter<File>>,
        file: PendingFile,
    },
    /// Kept, to be concatenated into one batch at the end.
    Memory(Vec<RecordBatch>),
}

impl Table {
    fn create(
        dir: &Path,
        name: &str,
        schema: SchemaRef,
        props: WriterProperties,
        batch_rows: usize,
    ) -> Result<Table> {
        let (pending, file) = PendingFile::create(dir, name)?;
        let writer = ArrowWriter::try_new(file, schema.clone(), Some(props))
            .with_context(|| format!("starting {name}"))?;
        Ok(Table::with_sink(
            schema,
            batch_rows,
            TableSink::File {
                writer: Box::new(writer),
                file: pending,
            },
        ))
    }

    fn in_memory(schema: SchemaRef) -> Table {
        Table::with_sink(schema, LONG_BATCH_ROWS, TableSink::Memory(Vec::new()))
    }

    fn with_sink(schema: SchemaRef, batch_rows: usize, sink: TableSink) -> Table {
        let columns = schema
            .fields()
            .iter()
            .map(|f| builder(f.data_type()))
            .collect();
        Table {
            schema,
            columns,
            rows: 0,
            batch_rows,
            sink,
        }
    }

    fn end_row(&mut self) -> Result<()> {
        self.rows += 1;
        if self.rows >= self.batch_rows {
            self.flush()?;
        }
        Ok(())
    }

    fn flush(&mut self) -> Result<()> {
        if self.rows == 0 {
            return Ok(());
        }
        let arrays: Vec<ArrayRef> = self.columns.iter_mut().map(Column::finish).collect();
        let batch = RecordBatch::try_new(self.schema.clone(), arrays)?;
        match &mut self.sink {
            TableSink::File { writer, .. } => writer.write(&batch)?,
            TableSink::Memory(batches) => batches.push(batch),
        }
        self.rows = 0;
        Ok(())
    }

    /// The file, complete under its temporary name (a table kept in memory
    /// is an internal error here).
    fn finish(mut self) -> Result<PendingFile> {
        self.flush()?;
        match self.sink {
            TableSink::File { writer, file } => {
                writer.into_inner()?.sync_all()?;
                Ok(file)
            }
            TableSink::Memory(_) => {
                anyhow::bail!("internal error: an in-memory table finished as a file")
            }
        }
    }

    /// The rows kept in memory, as one batch.
    fn finish_in_memory(mut self) -> Result<RecordBatch> {
        self.flush()?;
        match self.sink {
            TableSink::Memory(batches) => {
                Ok(arrow::compute::concat_batches(&self.schema, &batches)?)
            }
            TableSink::File { .. } => {
                anyhow::bail!("internal error: a file table finished in memory")
            }
        }
    }
}

/// Feature min/max over ok cases.
#[derive(Clone, Debug)]
pub struct FeatureRange {
    /// Smallest finite value.
    pub min: f64,
    /// Largest finite value.
    pub max: f64,
}

/// The writers of one run, fed in `case_id` order.
pub struct ResultsWriter<'a> {
    sweep: &'a Sweep,
    cases: Table,
    spectra: Option<Table>,
    waveforms: Option<Table>,
    poincare: Option<Table>,
    /// Count of cases written.
    pub written: usize,
    /// Count of failed cases written.
    pub failed: usize,
    /// Every failure: case_id and message.
    pub failures: Vec<(usize, String)>,
    /// Per-feature range over ok cases, [`FEATURE_COLUMNS`] order.
    pub ranges: Vec<Option<FeatureRange>>,
    /// The case ids written, in order.
    pub ids: Vec<usize>,
}

impl std::fmt::Debug for ResultsWriter<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ResultsWriter")
            .field("written", &self.written)
            .finish_non_exhaustive()
    }
}

/// The long tables keyed by `case_id` that a results folder may hold
/// beside `cases.parquet`; each is written, committed in parts, assembled
/// and merged the same way.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LongTable {
    /// `spectra.parquet`.
    Spectra,
    /// `waveforms.parquet`.
    Waveforms,
    /// `poincare.parquet`.
    Poincare,
}

impl LongTable {
    /// Every long table.
    pub const ALL: [LongTable; 3] = [
        LongTable::Spectra,
        LongTable::Waveforms,
        LongTable::Poincare,
    ];

    /// The table's name ("spectra", …), also its part-file infix.
    pub fn name(self) -> &'static str {
        match self {
            LongTable::Spectra => "spectra",
            LongTable::Waveforms => "waveforms",
            LongTable::Poincare => "poincare",
        }
    }

    /// The final file name ("spectra.parquet", …).
    pub fn file(self) -> &'static str {
        match self {
            LongTable::Spectra => "spectra.parquet",
            LongTable::Waveforms => "waveforms.parquet",
            LongTable::Poincare => "poincare.parquet",
        }
    }

    /// Its Arrow schema.
    pub fn schema(self) -> SchemaRef {
        match self {
            LongTable::Spectra => spectra_schema(),
            LongTable::Waveforms => waveforms_schema(),
            LongTable::Poincare => poincare_schema(),
        }
    }

    /// Whether `sweep` writes it.
    pub fn enabled(self, sweep: &Sweep) -> bool {
        match self {
            LongTable::Spectra => sweep.output().spectra,
            LongTable::Waveforms => sweep.output().waveforms,
            LongTable::Poincare => sweep.output().poincare,
        }
    }

    /// Position in [`LongTable::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }
}

impl FinishedTables {
    /// Takes the pending file of one long table, if it was written.
    pub fn take(&mut self, table: LongTable) -> Option<PendingFile> {
        match table {
            LongTable::Spectra => self.spectra.take(),
            LongTable::Waveforms => self.waveforms.take(),
            LongTable::Poincare => self.poincare.take(),
        }
    }
}

impl<'a> ResultsWriter<'a> {
    /// Opens temporaries for `dir/cases_name` and, for each long table the
    /// sweep writes, `dir/long_name(table)`.
    pub fn create_named(
        sweep: &'a Sweep,
        dir: &Path,
        cases_name: &str,
        long_name: &dyn Fn(LongTable) -> String,
    ) -> Result<ResultsWriter<'a>> {
        let cases = Table::create(
            dir,
            cases_name,
            cases_schema(),
            properties(sweep, "cases", CASE_ROW_GROUP_ROWS)?,
            CASE_BATCH_ROWS,
        )?;
        let spectra = if sweep.output().spectra {
            Some(Table::create(
                dir,
                &long_name(LongTable::Spectra),
                spectra_schema(),
                properties(sweep, "spectra", SPECTRA_ROW_GROUP_ROWS)?,
                SPECTRA_BATCH_ROWS,
            )?)
        } else {
            None
        };
        let long =
            |on: bool, name: &str, table: &str, schema: SchemaRef| -> Result<Option<Table>> {
                if !on {
                    return Ok(None);
                }
                Ok(Some(Table::create(
                    dir,
                    name,
                    schema,
                    properties(sweep, table, LONG_ROW_GROUP_ROWS)?,
                    LONG_BATCH_ROWS,
                )?))
            };
        let waveforms = long(
            sweep.output().waveforms,
            &long_name(LongTable::Waveforms),
            "waveforms",
            waveforms_schema(),
        )?;
        let poincare = long(
            sweep.output().poincare,
            &long_name(LongTable::Poincare),
            "poincare",
            poincare_schema(),
        )?;
        Ok(ResultsWriter {
            sweep,
            cases,
            spectra,
            waveforms,
            poincare,
            written: 0,
            failed: 0,
            failures: Vec::new(),
            ranges: vec![None; FEATURE_COLUMNS.len()],
            ids: Vec::new(),
        })
    }

    /// A writer that keeps every table in memory instead of writing files
    /// ([`crate::run::simulate`]): the same rows, columns and units as the
    /// files would hold, returned by [`ResultsWriter::finish_in_memory`].
    pub fn in_memory(sweep: &'a Sweep) -> ResultsWriter<'a> {
        let long = |table: LongTable| {
            table
                .enabled(sweep)
                .then(|| Table::in_memory(table.schema()))
        };
        ResultsWriter {
            sweep,
            cases: Table::in_memory(cases_schema()),
            spectra: long(LongTable::Spectra),
            waveforms: long(LongTable::Waveforms),
            poincare: long(LongTable::Poincare),
            written: 0,
            failed: 0,
            failures: Vec::new(),
            ranges: vec![None; FEATURE_COLUMNS.len()],
            ids: Vec::new(),
        }
    }

    /// Appends one case (callers keep `case_id` order).
    pub fn push(&mut self, outcome: &Outcome) -> Result<()> {
        self.ids.push(outcome.id);
        let values = self.sweep.case_values(outcome.id);
        let mut cols = self.cases.columns.iter_mut();
        let mut next = || {
            cols.next()
                .unwrap_or_else(|| unreachable!("schema mismatch"))
        };
        next().i64(Some(outcome.id as i64));
        match &outcome.result {
            Ok(_) => {
                next().str(Some("ok"));
                next().str(None);
            }
            Err(failure) => {
                next().str(Some("failed"));
                next().str(Some(&failure.to_string()));
            }
        }
        for v in &values {
            let col = next();
            match v {
                Value::Real(x) => col.f64(Some(*x)),
                Value::Count(n) => col.i64(Some(i64::try_from(*n).unwrap_or(i64::MAX))),
                Value::Choice(s) => col.str(Some(s)),
                Value::Absent => match col {
                    Column::F64(_) => col.f64(None),
                    Column::I64(_) => col.i64(None),
                    Column::Str(_) => col.str(None),
                },
            }
        }
        match &outcome.result {
            Ok(r) => {
                for (i, x) in r.features.values().iter().enumerate() {
                    next().f64(Some(*x));
                    if x.is_finite() {
                        let range = self.ranges[i].get_or_insert(FeatureRange { min: *x, max: *x });
                        range.min = range.min.min(*x);
                        range.max = range.max.max(*x);
                    }
                }
                next().i64(Some(r.stats.steps as i64));
                next().i64(Some(r.stats.rejected_steps as i64));
                next().i64(Some(r.stats.rhs_evals as i64));
            }
            Err(failure) => {
                for _ in 0..FEATURE_COLUMNS.len() + 3 {
                    let col = next();
                    match col {
                        Column::F64(_) => col.f64(None),
                        _ => col.i64(None),
                    }
                }
                self.failed += 1;
                self.failures.push((outcome.id, failure.to_string()));
            }
        }
        next().f64(Some(outcome.wall_s));
        self.cases.end_row()?;

        if let (Some(table), Ok(r)) = (&mut self.spectra, &outcome.result)
            && let Some(s) = &r.spectrum
        {
            write_spectrum(table, outcome.id, s)?;
        }
        if let (Some(table), Ok(r)) = (&mut self.waveforms, &outcome.result)
            && let Some(sig) = &r.signals
        {
            for (k, a) in sig.accel_y_ms2.iter().enumerate() {
                let c = &mut table.columns;
                c[0].i64(Some(outcome.id as i64));
                c[1].f64(Some(sig.start_time_s + k as f64 / sig.sample_rate_hz));
                c[2].f64(Some(*a));
                table.end_row()?;
            }
        }
        if let (Some(table), Ok(r)) = (&mut self.poincare, &outcome.result) {
            for (k, y) in r.section_y_um.iter().enumerate() {
                let c = &mut table.columns;
                c[0].i64(Some(outcome.id as i64));
                c[1].i64(Some(k as i64));
                c[2].f64(Some(*y));
                table.end_row()?;
            }
        }
        self.written += 1;
        Ok(())
    }

    /// Finishes the Parquet files (still under their temporary names).
    pub fn finish(self) -> Result<FinishedTables> {
        let cases = self.cases.finish()?;
        let spectra = self.spectra.map(Table::finish).transpose()?;
        let waveforms = self.waveforms.map(Table::finish).transpose()?;
        let poincare = self.poincare.map(Table::finish).transpose()?;
        Ok(FinishedTables {
            cases,
            spectra,
            waveforms,
            poincare,
            failed: self.failed,
            failures: self.failures,
            ranges: self.ranges,
            ids: self.ids,
        })
    }
}

impl ResultsWriter<'_> {
    /// The tables of a writer made by [`ResultsWriter::in_memory`].
    pub fn finish_in_memory(self) -> Result<Tables> {
        let batch = |t: Option<Table>| t.map(Table::finish_in_memory).transpose();
        Ok(Tables {
            cases: self.cases.finish_in_memory()?,
            spectra: batch(self.spectra)?,
            waveforms: batch(self.waveforms)?,
            poincare: batch(self.poincare)?,
            failed: self.failed,
            interrupted: false,
        })
    }
}

fn write_spectrum(table: &mut Table, id: usize, s: &SpectrumOutput) -> Result<()> {
    for (k, (a, e)) in s.amp_ms2.iter().zip(&s.env_amp_ms2sq).enumerate() {
        let c = &mut table.columns;
        c[0].i64(Some(id as i64));
        c[1].f64(Some(k as f64 * s.bin_hz));
        c[2].f64(Some(*a));
        c[3].f64(Some(*e));
        table.end_row()?;
    }
    Ok(())
}

/// Completed tables awaiting their rename, and what the summary needs.
#[derive(Debug)]
pub struct FinishedTables {
    /// `cases.parquet`.
    pub cases: PendingFile,
    /// `spectra.parquet`, when asked for.
    pub spectra: Option<PendingFile>,
    /// `waveforms.parquet`, when asked for.
    pub waveforms: Option<PendingFile>,
    /// `poincare.parquet`, when asked for.
    pub poincare: Option<PendingFile>,
    /// Count of failed cases.
    pub failed: usize,
    /// case_id and message of each failure.
    pub failures: Vec<(usize, String)>,
    /// Per-feature range over ok cases.
    pub ranges: Vec<Option<FeatureRange>>,
    /// The case ids written, in order.
    pub ids: Vec<usize>,
}

/// Keeps the bins of `s` at or below `max_hz`.
pub fn truncate_spectrum(s: &mut SpectrumOutput, max_hz: Option<f64>) {
    if let Some(max_hz) = max_hz {
        let keep = ((max_hz / s.bin_hz) * (1.0 + 1e-12)).floor() as usize + 1;
        s.amp_ms2.truncate(keep);
        s.env_amp_ms2sq.truncate(keep);
    }
}

/// Formats a time as RFC 3339 UTC, e.g. "2024-05-06T07:08:09Z".
pub fn rfc3339(t: std::time::SystemTime) -> String {
    let secs = t
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs() as i64)
        .unwrap_or(0);
    let days = secs.div_euclid(86_400);
    let rem = secs.rem_euclid(86_400);
    // Civil date from days since 1970-01-01 (H. Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        rem / 60 % 60,
        rem % 60
    )
}

/// How the `created_by` of every Parquet file raceway writes begins.
pub const CREATED_BY_PREFIX: &str = "raceway ";

/// The `created_by` raceway writes into its Parquet files' footers, e.g.
/// "raceway 0.1.0 (parquet-rs version 60.2.0)": a file whose footer says
/// otherwise was rewritten by another writer.
pub fn created_by() -> String {
    format!(
        "{CREATED_BY_PREFIX}{VERSION} ({})",
        parquet::file::properties::DEFAULT_CREATED_BY
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::{Duration, UNIX_EPOCH};

    #[test]
    fn write_json_writes_the_whole_value_in_either_layout() {
        let dir = tempfile::tempdir().unwrap();
        let value = serde_json::json!({"a": [1, 2, 3], "b": {"c": "d"}, "e": 1.5});
        for (layout, text) in [
            (JsonLayout::Compact, value.to_string()),
            (JsonLayout::Pretty, format!("{:#}\n", value)),
        ] {
            let path = dir.path().join("v.json");
            let mut f = File::create(&path).unwrap();
            write_json(&mut f, &value, layout).unwrap();
            drop(f);
            assert_eq!(std::fs::read_to_string(&path).unwrap(), text, "{layout:?}");
        }
    }

    #[test]
    fn rfc3339_known_instants() {
        assert_eq!(rfc3339(UNIX_EPOCH), "1970-01-01T00:00:00Z");
        let t = UNIX_EPOCH + Duration::from_secs(951_782_400); // leap day 2000
        assert_eq!(rfc3339(t), "2000-02-29T00:00:00Z");
        let t = UNIX_EPOCH + Duration::from_secs(1_735_689_599);
        assert_eq!(rfc3339(t), "2024-12-31T23:59:59Z");
    }

    #[test]
    fn schema_has_every_key_and_feature_with_units() {
        let schema = cases_schema();
        for key in KEYS {
            let f = schema.field_with_name(key.name).unwrap();
            if !matches!(key.kind, Kind::Choice(_)) {
                assert_eq!(f.metadata().get("unit").map(String::as_str), Some(key.unit));
            }
        }
        for (name, unit) in FEATURE_COLUMNS {
            let f = schema.field_with_name(name).unwrap();
            assert_eq!(f.metadata().get("unit").map(String::as_str), Some(unit));
        }
        let names: Vec<&str> = schema.fields().iter().map(|f| f.name().as_str()).collect();
        let mut unique = names.clone();
        unique.sort_unstable();
        unique.dedup();
        assert_eq!(unique.len(), names.len(), "duplicate column names");
    }

    #[test]
    fn spectrum_truncation_keeps_bins_up_to_max() {
        let mut s = SpectrumOutput::new(2.0, vec![0.0; 100], vec![0.0; 100]);
        truncate_spectrum(&mut s, Some(10.0));
        assert_eq!(s.amp_ms2.len(), 6); // 0, 2, 4, 6, 8, 10 Hz
        assert_eq!(s.env_amp_ms2sq.len(), 6);
    }
}

/// The tables of a results folder as Arrow batches, or of an in-memory run
/// ([`crate::run::simulate`]): the columns, types and units (each field's
/// "unit" metadata) of `cases.parquet` and of the long tables.
#[derive(Clone, Debug)]
pub struct Tables {
    /// The rows of `cases.parquet`, in `case_id` order.
    pub cases: RecordBatch,
    /// The rows of `spectra.parquet`, when the sweep writes it.
    pub spectra: Option<RecordBatch>,
    /// The rows of `waveforms.parquet`, when the sweep writes it.
    pub waveforms: Option<RecordBatch>,
    /// The rows of `poincare.parquet`, when the sweep writes it.
    pub poincare: Option<RecordBatch>,
    /// Cases that failed (rows whose `status` is "failed").
    pub failed: usize,
    /// An in-memory run stopped by its stop flag before every case ran: the
    /// tables hold the cases that finished. Always false for a folder.
    pub interrupted: bool,
}
