//! Helpers shared by the resume, shard, merge and calibrate tests.
#![allow(dead_code)]

use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use arrow::array::{AsArray, RecordBatch};
use arrow::datatypes::Int64Type;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;

/// 60 short cases (5 speeds x 6 amplitudes x 2 ball models) with spectra.
pub const SWEEP: &str = "name = \"k\"\n[model]\nload_n = 1000\n[grid]\n\
speed_rpm = [300, 600, 900, 1200, 1500]\ndefect_amplitude_um = [0, 5, 10, 15, 20, 25]\n\
balls = [\"inertial\", \"massless\"]\n[solver]\nmethod = \"rk4\"\nstep_s = 5e-6\nsettle_s = 0.01\n\
record_s = 0.05\nsample_rate_hz = 5000\noversample = 4\n[output]\nspectra = true\nspectra_max_hz = 500\n";

pub fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_raceway")
}

pub fn raceway(dir: &Path, args: &[&str]) -> Output {
    raceway_env(dir, args, &[])
}

pub fn raceway_env(dir: &Path, args: &[&str], env: &[(&str, &str)]) -> Output {
    Command::new(bin())
        .args(args)
        .envs(env.iter().copied())
        .current_dir(dir)
        .output()
        .expect("running raceway")
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

pub fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

pub fn read(path: &Path) -> RecordBatch {
    let b = ParquetRecordBatchReaderBuilder::try_new(File::open(path).unwrap()).unwrap();
    let schema = b.schema().clone();
    let batches: Vec<RecordBatch> = b.build().unwrap().map(Result::unwrap).collect();
    arrow::compute::concat_batches(&schema, &batches).unwrap()
}

/// The rows of cases.parquet without wall_s (the one column allowed to differ).
pub fn cases_values(dir: &Path) -> RecordBatch {
    let b = read(&dir.join("cases.parquet"));
    let keep: Vec<usize> = (0..b.num_columns())
        .filter(|&i| b.schema().field(i).name() != "wall_s")
        .collect();
    without_file_metadata(b.project(&keep).unwrap())
}

/// `b` without its schema's key-value metadata (the sweep file's sha256,
/// the commit): what a comment-only edit of the sweep file changes.
pub fn without_file_metadata(b: RecordBatch) -> RecordBatch {
    let schema = b
        .schema()
        .as_ref()
        .clone()
        .with_metadata(std::collections::HashMap::new());
    RecordBatch::try_new(std::sync::Arc::new(schema), b.columns().to_vec()).unwrap()
}

pub fn case_ids(dir: &Path) -> Vec<i64> {
    let b = read(&dir.join("cases.parquet"));
    b.column_by_name("case_id")
        .unwrap()
        .as_primitive::<Int64Type>()
        .values()
        .to_vec()
}

/// Asserts that two results folders hold the same values: same case rows
/// (case_id 0..n once each, in order), same spectra.
pub fn assert_same_results(clean: &Path, other: &Path) {
    let ids = case_ids(other);
    let n = case_ids(clean).len() as i64;
    assert_eq!(
        ids,
        (0..n).collect::<Vec<_>>(),
        "case_ids: no duplicate, none lost, in order"
    );
    assert_eq!(
        cases_values(clean),
        cases_values(other),
        "cases.parquet values"
    );
    let (a, b) = (
        without_file_metadata(read(&clean.join("spectra.parquet"))),
        without_file_metadata(read(&other.join("spectra.parquet"))),
    );
    assert!(a.num_rows() > 0);
    assert_eq!(a, b, "spectra.parquet values");
}

pub fn files_in(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

/// A small deterministic generator (splitmix64) for random kill points.
#[derive(Debug)]
pub struct Rng(pub u64);

impl Rng {
    pub fn from_time() -> Rng {
        let t = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .as_nanos() as u64;
        Rng(t ^ u64::from(std::process::id()))
    }

    pub fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// A tiny Saltelli design (N = 4 base points × (2 + 2) = 16 short cases)
/// writing every long table: every reader takes it (diff, plot, report,
/// merge, run, sensitivity), for the integrity tests.
pub const DESIGN: &str = "name = \"design\"\n[model]\ndefect_amplitude_um = 10\n\
[sample]\nmethod = \"saltelli\"\nn = 4\nspeed_rpm = { min = 600, max = 1200 }\n\
load_n = { min = 500, max = 1500 }\n\
[solver]\nmethod = \"rk4\"\nstep_s = 5e-6\nsettle_s = 0.01\nrecord_s = 0.05\n\
sample_rate_hz = 5000\noversample = 4\n\
[output]\nspectra = true\nspectra_max_hz = 500\nwaveforms = true\npoincare = true\n";

/// Another sweep (its own sha256) with every long table: its files are
/// foreign in a folder of [`DESIGN`].
pub const OTHER_SWEEP: &str = "name = \"other\"\n[model]\ndefect_amplitude_um = 10\n\
[grid]\nspeed_rpm = [600, 900, 1200]\n\
[solver]\nmethod = \"rk4\"\nstep_s = 5e-6\nsettle_s = 0.01\nrecord_s = 0.05\n\
sample_rate_hz = 5000\noversample = 4\n\
[output]\nspectra = true\nspectra_max_hz = 500\nwaveforms = true\npoincare = true\n";

/// The final files of a folder of [`DESIGN`] (it writes every table).
#[allow(unused_imports)]
pub use raceway::store::manifest::FINAL_FILES;

/// Copies the files (not the subfolders) of `from` into a new folder `to`.
pub fn copy_folder(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        if e.file_type().unwrap().is_file() {
            std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
        }
    }
}

/// Flips the low bit of the byte in the middle of the file at `path`.
pub fn flip_middle_byte(path: &Path) {
    let mut bytes = std::fs::read(path).unwrap();
    let middle = bytes.len() / 2;
    bytes[middle] ^= 1;
    std::fs::write(path, bytes).unwrap();
}

/// Rewrites the Parquet file at `path` as another writer would: the rows
/// through `change`, the footer's `created_by` set to `created_by`, and its
/// key-value metadata replaced by `metadata` (a dataframe library may keep
/// raceway's or drop it).
pub fn rewrite_parquet(
    path: &Path,
    created_by: &str,
    metadata: Option<Vec<(&str, &str)>>,
    change: impl FnOnce(RecordBatch) -> RecordBatch,
) {
    use parquet::arrow::ArrowWriter;
    use parquet::file::metadata::KeyValue;
    use parquet::file::properties::WriterProperties;
    let batch = change(read(path));
    let schema = std::sync::Arc::new(
        batch
            .schema()
            .as_ref()
            .clone()
            .with_metadata(std::collections::HashMap::new()),
    );
    let batch = RecordBatch::try_new(schema.clone(), batch.columns().to_vec()).unwrap();
    let props = WriterProperties::builder()
        .set_created_by(created_by.to_string())
        .set_key_value_metadata(metadata.map(|kvs| {
            kvs.into_iter()
                .map(|(k, v)| KeyValue::new(k.to_string(), v.to_string()))
                .collect()
        }))
        .build();
    let mut w = ArrowWriter::try_new(File::create(path).unwrap(), schema, Some(props)).unwrap();
    w.write(&batch).unwrap();
    w.close().unwrap();
}

/// `batch` with column `name` replaced by `f` of it.
pub fn with_column(
    batch: RecordBatch,
    name: &str,
    f: impl FnOnce(&arrow::array::ArrayRef) -> arrow::array::ArrayRef,
) -> RecordBatch {
    let i = batch.schema().index_of(name).unwrap();
    let mut columns = batch.columns().to_vec();
    columns[i] = f(&columns[i]);
    RecordBatch::try_new(batch.schema(), columns).unwrap()
}
