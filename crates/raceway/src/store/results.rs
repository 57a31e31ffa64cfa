//! Reading results back: `cases.parquet` (and parts of it) checked against
//! the schema raceway writes, for `diff`, `merge` and resume.
//!
//! Every error names the file; a truncated, corrupt or foreign Parquet file
//! is an error, never a panic.
//!
//! Files rewritten by dataframe libraries are read as raceway's own: every
//! compression pandas, pyarrow, polars and DuckDB write (snappy, gzip, lz4,
//! brotli, zstd, none), any column order and row-group size, dictionary
//! encoding, and the string, integer and null types those libraries choose
//! (`large_string`, `string_view`, dictionaries of strings, narrower
//! integers, all-null columns) are conformed to raceway's schema on read
//! ([`conform`]). What the reader cannot decode at all (a codec or encoding
//! it lacks) is named as unsupported, not called corrupt.

use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use arrow::array::{Array, ArrayRef, AsArray, RecordBatch, new_null_array};
use arrow::datatypes::{DataType, Field, Float64Type, Int64Type, Schema, SchemaRef};
use arrow::error::ArrowError;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::errors::ParquetError;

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

/// Reads every row of a Parquet file.
pub fn read_parquet(path: &Path) -> Result<ParquetFile> {
    guard_reader(path, || read_parquet_unguarded(path))
}

/// The words a reader error is reported in: a codec or encoding the reader
/// lacks is "unsupported" (with the fix), anything else "corrupt" data.
fn unsupported(message: &str) -> bool {
    [
        "NYI",
        "not yet implemented",
        "not supported",
        "Disabled feature",
        "unsupported",
    ]
    .iter()
    .any(|w| message.contains(w))
}

/// The error for a failure while opening (`opening = true`) or decoding a
/// Parquet file, naming the file and telling an unsupported feature from
/// corrupt data.
pub fn reader_error(path: &Path, message: &str, opening: bool) -> anyhow::Error {
    if unsupported(message) {
        anyhow::anyhow!(
            "{}: uses a Parquet feature this raceway cannot read ({message}); rewrite it \
             with one of the compressions snappy, gzip, lz4, brotli, zstd or none \
             (e.g. pyarrow.parquet.write_table(table, path, compression=\"zstd\"))",
            path.display()
        )
    } else if opening {
        anyhow::anyhow!("{}: not a readable Parquet file: {message}", path.display())
    } else {
        anyhow::anyhow!("{}: corrupt Parquet data: {message}", path.display())
    }
}

/// [`reader_error`] of a Parquet error.
pub fn parquet_error(path: &Path, e: &ParquetError, opening: bool) -> anyhow::Error {
    reader_error(path, &e.to_string(), opening)
}

/// [`reader_error`] of an Arrow error (a batch that failed to decode).
pub fn arrow_error(path: &Path, e: &ArrowError) -> anyhow::Error {
    reader_error(path, &e.to_string(), false)
}

/// Opens a Parquet file for reading, every error naming the file.
pub fn open_parquet(path: &Path) -> Result<ParquetRecordBatchReaderBuilder<File>> {
    let file = File::open(path).with_context(|| format!("opening {}", path.display()))?;
    ParquetRecordBatchReaderBuilder::try_new(file).map_err(|e| parquet_error(path, &e, true))
}

/// Whether a column of type `have` may hold what raceway writes as `want`:
/// the same type, or a representation a dataframe library chose for it (the
/// string family and dictionaries of it for Utf8; narrower or unsigned
/// 32-bit integers for Int64, and floats, which is how pandas stores an
/// integer column with nulls: [`conform`] then requires whole values;
/// Float32 for Float64; an all-null column for any nullable type).
pub fn compatible(have: &DataType, want: &DataType) -> bool {
    use DataType as T;
    if have == want || *have == T::Null {
        return true;
    }
    let strings = |t: &DataType| matches!(t, T::Utf8 | T::LargeUtf8 | T::Utf8View);
    let integers = |t: &DataType| {
        matches!(
            t,
            T::Int8 | T::Int16 | T::Int32 | T::Int64 | T::UInt8 | T::UInt16 | T::UInt32
        )
    };
    let of = |t: &DataType, inner: &dyn Fn(&DataType) -> bool| match t {
        T::Dictionary(_, v) => inner(v),
        t => inner(t),
    };
    match want {
        T::Utf8 => of(have, &strings),
        T::Int64 => of(have, &integers) || matches!(have, T::Float32 | T::Float64),
        T::Float64 => of(have, &|t| matches!(t, T::Float32 | T::Float64)),
        _ => false,
    }
}

/// Checks the file schema `have` against `want` (every wanted column
/// present, by name, of a [`compatible`] type), before any row is read.
pub fn check_fields(path: &Path, have: &Schema, want: &Schema, what: &str) -> Result<()> {
    for f in want.fields() {
        match have.field_with_name(f.name()) {
            Err(_) => bail!(
                "{}: not a raceway {what} table: column `{}` is missing",
                path.display(),
                f.name()
            ),
            Ok(h) if !compatible(h.data_type(), f.data_type()) => bail!(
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

/// `batch` as exactly the schema `want` (its columns in `want`'s order,
/// with `want`'s field metadata, e.g. units; other columns dropped): each
/// column found by name and cast when a dataframe library stored it in a
/// [`compatible`] type. A null in a column raceway never leaves null is an
/// error naming the column.
pub fn conform(
    path: &Path,
    batch: &RecordBatch,
    want: &SchemaRef,
    what: &str,
) -> Result<RecordBatch> {
    check_fields(path, batch.schema().as_ref(), want, what)?;
    let columns = want
        .fields()
        .iter()
        .map(|f| conform_column(path, batch, f, what))
        .collect::<Result<Vec<ArrayRef>>>()?;
    RecordBatch::try_new(want.clone(), columns)
        .with_context(|| format!("{}: not a raceway {what} table", path.display()))
}

fn conform_column(path: &Path, batch: &RecordBatch, want: &Field, what: &str) -> Result<ArrayRef> {
    let have = batch
        .column_by_name(want.name())
        .expect("checked by check_fields");
    if !want.is_nullable() && have.null_count() > 0 && *want.data_type() == DataType::Float64 {
        // pandas writes NaN as null: a null in a float column raceway never
        // leaves null is the NaN raceway wrote.
        let floats = arrow::compute::cast(have, &DataType::Float64)?;
        let filled: arrow::array::Float64Array = floats
            .as_primitive::<Float64Type>()
            .iter()
            .map(|v| Some(v.unwrap_or(f64::NAN)))
            .collect();
        return Ok(std::sync::Arc::new(filled));
    }
    if !want.is_nullable() && have.null_count() > 0 {
        bail!(
            "{}: not a raceway {what} table: column `{}` has nulls",
            path.display(),
            want.name()
        );
    }
    if have.data_type() == want.data_type() {
        return Ok(have.clone());
    }
    if *have.data_type() == DataType::Null {
        return Ok(new_null_array(want.data_type(), have.len()));
    }
    if *want.data_type() == DataType::Int64
        && matches!(have.data_type(), DataType::Float32 | DataType::Float64)
    {
        return whole_numbers(path, have, want.name());
    }
    arrow::compute::cast(have, want.data_type()).with_context(|| {
        format!(
            "{}: column `{}` ({}) cannot be read as {}",
            path.display(),
            want.name(),
            have.data_type(),
            want.data_type()
        )
    })
}

/// A float column that stands for an integer one (pandas' integers with
/// nulls) as Int64: NaN and null are null, every other value must be whole.
fn whole_numbers(path: &Path, have: &ArrayRef, name: &str) -> Result<ArrayRef> {
    let floats = arrow::compute::cast(have, &DataType::Float64)?;
    let mut out = Vec::with_capacity(floats.len());
    for v in floats.as_primitive::<Float64Type>() {
        out.push(match v {
            None => None,
            Some(x) if x.is_nan() => None,
            Some(x) if x.fract() == 0.0 && x.abs() < 2f64.powi(53) => Some(x as i64),
            Some(x) => bail!(
                "{}: column `{name}` holds {x}, which is not a whole number (raceway writes it as Int64)",
                path.display()
            ),
        });
    }
    Ok(std::sync::Arc::new(arrow::array::Int64Array::from(out)))
}

fn read_parquet_unguarded(path: &Path) -> Result<ParquetFile> {
    let builder = open_parquet(path)?;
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
    let reader = builder.build().map_err(|e| parquet_error(path, &e, true))?;
    let mut batches = Vec::new();
    for b in reader {
        batches.push(b.map_err(|e| arrow_error(path, &e))?);
    }
    let batch = arrow::compute::concat_batches(&schema, &batches)
        .with_context(|| format!("{}: inconsistent batches", path.display()))?;
    Ok(ParquetFile { batch, kv })
}

/// Column `name` of `batch` as plain values (a batch [`conform`]ed to
/// raceway's schema).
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

/// The `case_id` column alone of the cases table at `path` (the other
/// columns are not decoded), for checking a long table's cases.
pub fn case_id_column(path: &Path) -> Result<Vec<i64>> {
    guard_reader(path, || {
        let builder = open_parquet(path)?;
        let mask = parquet::arrow::ProjectionMask::columns(
            builder.parquet_schema(),
            std::iter::once("case_id"),
        );
        let reader = builder
            .with_projection(mask)
            .build()
            .map_err(|e| parquet_error(path, &e, true))?;
        let mut ids = Vec::new();
        for b in reader {
            let b = b.map_err(|e| arrow_error(path, &e))?;
            let column = b
                .column_by_name("case_id")
                .with_context(|| format!("{}: no case_id column", path.display()))?;
            let column = arrow::compute::cast(column, &DataType::Int64)
                .with_context(|| format!("{}: case_id is not an integer", path.display()))?;
            ids.extend(column.as_primitive::<Int64Type>().iter().flatten());
        }
        Ok(ids)
    })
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

/// The key columns a later raceway added to `cases.parquet`, whose
/// default is what every case of an older table was run with (MODEL.md
/// §11: no slip, no jitter, no noise, seed 0).
pub const KEY_COLUMNS_ADDED_LATER: &[&str] = &[
    "cage_slip_percent",
    "ball_jitter_percent",
    "noise_rms_ms2",
    "signal_seed",
];

/// `batch` with each of [`KEY_COLUMNS_ADDED_LATER`] it lacks added, every
/// row the key's default (a table of raceway before the key: its cases
/// were run at that default, so the column says what they were).
fn with_later_key_columns(batch: RecordBatch) -> Result<RecordBatch> {
    use crate::sweep::keys::{KEYS, Value, defaults};
    let missing: Vec<usize> = KEYS
        .iter()
        .enumerate()
        .filter(|(_, k)| {
            KEY_COLUMNS_ADDED_LATER.contains(&k.name) && batch.column_by_name(k.name).is_none()
        })
        .map(|(i, _)| i)
        .collect();
    if missing.is_empty() {
        return Ok(batch);
    }
    let defaults = defaults();
    let rows = batch.num_rows();
    let mut fields: Vec<Field> = batch
        .schema()
        .fields()
        .iter()
        .map(|f| f.as_ref().clone())
        .collect();
    let mut columns = batch.columns().to_vec();
    for i in missing {
        let name = KEYS[i].name;
        let column: ArrayRef = match defaults[i] {
            Value::Real(x) => std::sync::Arc::new(arrow::array::Float64Array::from(vec![x; rows])),
            Value::Count(n) => std::sync::Arc::new(arrow::array::Int64Array::from(vec![
                i64::try_from(n)?;
                rows
            ])),
            ref v => bail!("the default of `{name}` is {v:?}, not a number"),
        };
        fields.push(Field::new(name, column.data_type().clone(), false));
        columns.push(column);
    }
    let schema = Schema::new(fields).with_metadata(batch.schema().metadata().clone());
    Ok(RecordBatch::try_new(std::sync::Arc::new(schema), columns)?)
}

/// Reads and checks a cases table, [`conform`]ed to raceway's schema (the
/// key columns a later raceway added filled with their defaults).
pub fn read_cases(path: &Path) -> Result<Cases> {
    let mut file = read_parquet(path)?;
    let batch = with_later_key_columns(std::mem::replace(
        &mut file.batch,
        RecordBatch::new_empty(std::sync::Arc::new(Schema::empty())),
    ))?;
    file.batch = conform(path, &batch, &output::cases_schema(), "cases")?;
    let ids = case_ids(path, &file.batch)?;
    Ok(Cases { file, ids })
}

/// Reads a long table whole, [`conform`]ed to its schema.
pub fn read_long_table(path: &Path, table: output::LongTable) -> Result<RecordBatch> {
    let file = read_parquet(path)?;
    conform(path, &file.batch, &table.schema(), table.name())
}

/// Reads every row of a long table (spectra, waveforms, poincare) batch by
/// batch, decoding each column (so that a corrupt page is found), and
/// returns the distinct case ids it holds, ascending. Memory stays at one
/// batch.
pub fn long_table_ids(path: &Path, table: output::LongTable) -> Result<Vec<i64>> {
    guard_reader(path, || {
        let builder = open_parquet(path)?;
        check_fields(path, builder.schema(), &table.schema(), table.name())?;
        let reader = builder.build().map_err(|e| parquet_error(path, &e, true))?;
        let schema = table.schema();
        let mut ids = std::collections::BTreeSet::new();
        for b in reader {
            let b = b.map_err(|e| arrow_error(path, &e))?;
            let b = conform(path, &b, &schema, table.name())?;
            ids.extend(case_ids(path, &b)?);
        }
        Ok(ids.into_iter().collect())
    })
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use arrow::array::{
        DictionaryArray, Float32Array, Float64Array, Int32Array, Int64Array, LargeStringArray,
        NullArray, StringArray, StringViewArray,
    };
    use arrow::datatypes::Int32Type;
    use parquet::arrow::ArrowWriter;
    use parquet::basic::{BrotliLevel, Compression, GzipLevel, ZstdLevel};
    use parquet::file::properties::WriterProperties;

    use super::*;

    fn want() -> SchemaRef {
        Arc::new(Schema::new(vec![
            Field::new("case_id", DataType::Int64, false),
            Field::new("status", DataType::Utf8, false),
            Field::new("error", DataType::Utf8, true),
            Field::new("kurtosis", DataType::Float64, false),
            Field::new("steps", DataType::Int64, true),
        ]))
    }

    /// The table as raceway writes it.
    fn raceway_batch() -> RecordBatch {
        RecordBatch::try_new(
            want(),
            vec![
                Arc::new(Int64Array::from(vec![0, 1, 2])),
                Arc::new(StringArray::from(vec!["ok", "failed", "ok"])),
                Arc::new(StringArray::from(vec![None::<&str>, None, None])),
                Arc::new(Float64Array::from(vec![3.0, f64::NAN, 2.5])),
                Arc::new(Int64Array::from(vec![Some(10), None, Some(12)])),
            ],
        )
        .unwrap()
    }

    #[test]
    fn a_table_before_the_signal_keys_gets_their_defaults() {
        let have = raceway_batch();
        let got = with_later_key_columns(have.clone()).unwrap();
        assert_eq!(got.num_columns(), have.num_columns() + 4);
        for name in ["cage_slip_percent", "ball_jitter_percent", "noise_rms_ms2"] {
            let c = got
                .column_by_name(name)
                .unwrap()
                .as_primitive::<Float64Type>();
            assert_eq!(c.values().to_vec(), vec![0.0; 3], "{name}");
        }
        let seed = got.column_by_name("signal_seed").unwrap();
        assert_eq!(
            seed.as_primitive::<Int64Type>().values().to_vec(),
            vec![0; 3]
        );
        // A table that has them keeps its own.
        let again = with_later_key_columns(got.clone()).unwrap();
        assert_eq!(again, got);
    }

    #[test]
    fn what_dataframe_libraries_write_conforms_to_raceway_schema() {
        // Columns reversed, strings as large_string, string_view and a
        // dictionary, integers as Int32 and as floats with NaN (pandas), an
        // all-null column of the null type, a NaN written as null.
        let status: DictionaryArray<Int32Type> = vec!["ok", "failed", "ok"].into_iter().collect();
        let have = RecordBatch::try_from_iter(vec![
            (
                "steps",
                Arc::new(Float64Array::from(vec![
                    Some(10.0),
                    Some(f64::NAN),
                    Some(12.0),
                ])) as ArrayRef,
            ),
            (
                "kurtosis",
                Arc::new(Float32Array::from(vec![Some(3.0), None, Some(2.5)])),
            ),
            ("error", Arc::new(NullArray::new(3))),
            ("status", Arc::new(status)),
            ("case_id", Arc::new(Int32Array::from(vec![0, 1, 2]))),
            (
                "extra",
                Arc::new(LargeStringArray::from(vec!["a", "b", "c"])),
            ),
        ])
        .unwrap();
        let got = conform(Path::new("x.parquet"), &have, &want(), "cases").unwrap();
        let expected = raceway_batch();
        assert_eq!(got.schema(), expected.schema());
        for c in 0..got.num_columns() {
            let (g, e) = (got.column(c), expected.column(c));
            if c == 3 {
                // NaN != NaN: compare bit patterns.
                let bits = |a: &ArrayRef| -> Vec<u64> {
                    a.as_primitive::<Float64Type>()
                        .values()
                        .iter()
                        .map(|x| x.to_bits())
                        .collect()
                };
                assert_eq!(bits(g), bits(e));
            } else {
                assert_eq!(g.as_ref(), e.as_ref(), "column {c}");
            }
        }
        let views = RecordBatch::try_from_iter(vec![(
            "status",
            Arc::new(StringViewArray::from(vec!["ok"])) as ArrayRef,
        )])
        .unwrap();
        let one = Arc::new(Schema::new(vec![Field::new(
            "status",
            DataType::Utf8,
            false,
        )]));
        let got = conform(Path::new("x"), &views, &one, "cases").unwrap();
        assert_eq!(got.column(0).as_string::<i32>().value(0), "ok");
    }

    #[test]
    fn what_cannot_stand_for_raceway_columns_is_named() {
        let path = Path::new("x.parquet");
        let one = |name: &str, t: DataType, nullable: bool| {
            Arc::new(Schema::new(vec![Field::new(name, t, nullable)]))
        };
        let fractional = RecordBatch::try_from_iter(vec![(
            "steps",
            Arc::new(Float64Array::from(vec![1.5])) as ArrayRef,
        )])
        .unwrap();
        let e = conform(
            path,
            &fractional,
            &one("steps", DataType::Int64, true),
            "cases",
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("`steps` holds 1.5, which is not a whole number"),
            "{e}"
        );
        let numbers_for_words = RecordBatch::try_from_iter(vec![(
            "status",
            Arc::new(Int64Array::from(vec![1])) as ArrayRef,
        )])
        .unwrap();
        let e = conform(
            path,
            &numbers_for_words,
            &one("status", DataType::Utf8, false),
            "cases",
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("column `status` is Int64, expected Utf8"), "{e}");
        let null_ids = RecordBatch::try_from_iter(vec![(
            "case_id",
            Arc::new(Int64Array::from(vec![None, Some(1)])) as ArrayRef,
        )])
        .unwrap();
        let e = conform(
            path,
            &null_ids,
            &one("case_id", DataType::Int64, false),
            "cases",
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("column `case_id` has nulls"), "{e}");
        let e = conform(
            path,
            &null_ids,
            &one("status", DataType::Utf8, false),
            "cases",
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("column `status` is missing"), "{e}");
    }

    #[test]
    fn every_compression_dataframe_libraries_write_is_read() {
        let dir = tempfile::tempdir().unwrap();
        for compression in [
            Compression::UNCOMPRESSED,
            Compression::SNAPPY,
            Compression::GZIP(GzipLevel::default()),
            Compression::LZ4,
            Compression::LZ4_RAW,
            Compression::BROTLI(BrotliLevel::default()),
            Compression::ZSTD(ZstdLevel::default()),
        ] {
            let path = dir.path().join(format!("{compression}.parquet"));
            let props = WriterProperties::builder()
                .set_compression(compression)
                .set_max_row_group_row_count(Some(2))
                .build();
            let mut w =
                ArrowWriter::try_new(File::create(&path).unwrap(), want(), Some(props)).unwrap();
            w.write(&raceway_batch()).unwrap();
            w.close().unwrap();
            let read = read_parquet(&path).unwrap_or_else(|e| panic!("{compression}: {e:#}"));
            let got = conform(&path, &read.batch, &want(), "cases").unwrap();
            assert_eq!(got.num_rows(), 3, "{compression}");
            assert_eq!(got.column(1), raceway_batch().column(1), "{compression}");
        }
    }

    #[test]
    fn a_codec_the_reader_lacks_is_unsupported_not_corrupt() {
        let path = Path::new("x.parquet");
        let nyi = ParquetError::NYI("The codec type LZO is not supported yet".into());
        let e = parquet_error(path, &nyi, false).to_string();
        assert!(
            e.contains("uses a Parquet feature this raceway cannot read"),
            "{e}"
        );
        assert!(e.contains("LZO") && !e.contains("corrupt"), "{e}");
        let broken = ParquetError::General("Invalid page header".into());
        let e = parquet_error(path, &broken, false).to_string();
        assert!(e.contains("corrupt Parquet data"), "{e}");
    }
}
