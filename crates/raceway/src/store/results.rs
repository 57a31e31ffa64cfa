//! Reading results back: `cases.parquet` (and parts of it) checked against
//! the schema raceway writes, for `diff`, `merge` and resume.
//!
//! Every error names the file; a truncated, corrupt or foreign Parquet file
//! is an error, never a panic.

use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use arrow::array::{Array, AsArray, RecordBatch};
use arrow::datatypes::{DataType, Float64Type, Int64Type, SchemaRef};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;

use crate::store::output;
use crate::text::panic_message;

/// One column of a cases table, as plain vectors.
#[derive(Clone, Debug, PartialEq)]
pub enum Col {
    /// Float64.
    F64(Vec<Option<f64>>),
    /// Int64.
    I64(Vec<Option<i64>>),
    /// Utf8.
    Str(Vec<Option<String>>),
}

impl Col {
    /// The value of row `i` as a number (None when null or a string).
    pub fn number(&self, i: usize) -> Option<f64> {
        match self {
            Col::F64(v) => v[i],
            Col::I64(v) => v[i].map(|x| x as f64),
            Col::Str(_) => None,
        }
    }

    /// The value of row `i` as exact text ("-" when null): integers and
    /// words as written, reals in shortest round-trip form.
    pub fn text(&self, i: usize) -> String {
        match self {
            Col::F64(v) => v[i].map_or("-".into(), crate::sweep::keys::fmt_real),
            Col::I64(v) => v[i].map_or("-".into(), |x| x.to_string()),
            Col::Str(v) => v[i].clone().unwrap_or_else(|| "-".into()),
        }
    }
}

/// A Parquet file read whole: its batch and raceway key-value metadata.
#[derive(Debug)]
pub struct ParquetFile {
    /// All rows.
    pub batch: RecordBatch,
    /// Key-value metadata (`raceway.sweep_sha256`, ...).
    pub kv: BTreeMap<String, String>,
}

/// Runs `f`, turning a panic inside the Parquet reader into an error that
/// names the file: the parquet crate asserts on some corrupt metadata (e.g.
/// negative column offsets) instead of returning an error.
pub fn guard_reader<T>(path: &Path, f: impl FnOnce() -> Result<T>) -> Result<T> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(panic) => {
            let what = panic_message(&*panic).unwrap_or_else(|| "unknown failure".into());
            anyhow::bail!(
                "{}: corrupt Parquet file (the reader failed: {what})",
                path.display()
            )
        }
    }
}

/// Reads `dir/summary.json`.
pub fn read_summary(dir: &Path) -> Result<serde_json::Value> {
    let summary_path = dir.join("summary.json");
    std::fs::read_to_string(&summary_path)
        .with_context(|| format!("reading {}", summary_path.display()))
        .and_then(|t| {
            serde_json::from_str(&t)
                .with_context(|| format!("{}: not JSON", summary_path.display()))
        })
}

/// Reads every row of a Parquet file.
pub fn read_parquet(path: &Path) -> Result<ParquetFile> {
    guard_reader(path, || read_parquet_unguarded(path))
}

fn read_parquet_unguarded(path: &Path) -> Result<ParquetFile> {
    let file = File::open(path).with_context(|| format!("opening {}", path.display()))?;
    let builder = ParquetRecordBatchReaderBuilder::try_new(file)
        .with_context(|| format!("{}: not a readable Parquet file", path.display()))?;
    let kv = builder
        .metadata()
        .file_metadata()
        .key_value_metadata()
        .map(|kvs| {
            kvs.iter()
                .map(|kv| (kv.key.clone(), kv.value.clone().unwrap_or_default()))
                .collect()
        })
        .unwrap_or_default();
    let schema = builder.schema().clone();
    let reader = builder
        .build()
        .with_context(|| format!("{}: not a readable Parquet file", path.display()))?;
    let mut batches = Vec::new();
    for b in reader {
        batches.push(b.with_context(|| format!("{}: corrupt Parquet data", path.display()))?);
    }
    let batch = arrow::compute::concat_batches(&schema, &batches)
        .with_context(|| format!("{}: inconsistent batches", path.display()))?;
    Ok(ParquetFile { batch, kv })
}

/// Checks that `batch` has every column of `want` with its type.
pub fn check_schema(path: &Path, batch: &RecordBatch, want: &SchemaRef, what: &str) -> Result<()> {
    let have = batch.schema();
    for f in want.fields() {
        match have.field_with_name(f.name()) {
            Err(_) => bail!(
                "{}: not a raceway {what} table: column `{}` is missing",
                path.display(),
                f.name()
            ),
            Ok(h) if h.data_type() != f.data_type() => bail!(
                "{}: not a raceway {what} table: column `{}` is {}, expected {}",
                path.display(),
                f.name(),
                h.data_type(),
                f.data_type()
            ),
            Ok(_) => {}
        }
    }
    Ok(())
}

/// Column `name` of `batch` as plain values (the type is checked by
/// [`check_schema`]).
pub fn column(batch: &RecordBatch, name: &str) -> Option<Col> {
    let a = batch.column_by_name(name)?;
    Some(match a.data_type() {
        DataType::Float64 => Col::F64(a.as_primitive_opt::<Float64Type>()?.iter().collect()),
        DataType::Int64 => Col::I64(a.as_primitive_opt::<Int64Type>()?.iter().collect()),
        DataType::Utf8 => Col::Str(
            a.as_string_opt::<i32>()?
                .iter()
                .map(|s| s.map(str::to_string))
                .collect(),
        ),
        _ => return None,
    })
}

/// The `case_id` column of a checked cases or spectra batch.
pub fn case_ids(path: &Path, batch: &RecordBatch) -> Result<Vec<i64>> {
    let a = batch
        .column_by_name("case_id")
        .with_context(|| format!("{}: no case_id column", path.display()))?;
    let ids = a
        .as_primitive_opt::<Int64Type>()
        .with_context(|| format!("{}: case_id is not Int64", path.display()))?;
    if ids.null_count() > 0 {
        bail!("{}: null case_id", path.display());
    }
    Ok(ids.values().to_vec())
}

/// A checked cases table.
#[derive(Debug)]
pub struct Cases {
    /// The file and its rows.
    pub file: ParquetFile,
    /// Its case ids, row order.
    pub ids: Vec<i64>,
}

/// `path` itself when a file, `path/cases.parquet` when a folder.
pub fn cases_path(path: &Path) -> PathBuf {
    if path.is_dir() {
        path.join("cases.parquet")
    } else {
        path.to_path_buf()
    }
}

/// Reads and checks a cases table.
pub fn read_cases(path: &Path) -> Result<Cases> {
    let file = read_parquet(path)?;
    check_schema(path, &file.batch, &output::cases_schema(), "cases")?;
    let ids = case_ids(path, &file.batch)?;
    Ok(Cases { file, ids })
}

/// Reads every row of a long table (spectra, waveforms, poincare) batch by
/// batch, decoding each column (so that a corrupt page is found), and
/// returns the distinct case ids it holds, ascending. Memory stays at one
/// batch.
pub fn long_table_ids(path: &Path) -> Result<Vec<i64>> {
    guard_reader(path, || {
        let file = File::open(path).with_context(|| format!("opening {}", path.display()))?;
        let reader = ParquetRecordBatchReaderBuilder::try_new(file)
            .and_then(|b| b.build())
            .with_context(|| format!("{}: not a readable Parquet file", path.display()))?;
        let mut ids = std::collections::BTreeSet::new();
        for b in reader {
            let b = b.with_context(|| format!("{}: corrupt Parquet data", path.display()))?;
            ids.extend(case_ids(path, &b)?);
        }
        Ok(ids.into_iter().collect())
    })
}
