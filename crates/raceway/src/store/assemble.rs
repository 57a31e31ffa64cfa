//! Assembly: the final `cases.parquet`, long tables and `summary.json` of a
//! results folder, streamed in `case_id` order from sources that together
//! hold every case exactly once (a run's committed parts, or the shard
//! folders `raceway merge` is given), the values copied as written.
//!
//! `assemble_unless_stopped` looks at a stop flag between the tables
//! (and between chunks of one): a stopped assembly removes what it wrote
//! (its temporaries, or the final files it had renamed into place) and
//! nothing else, so the folder is as it was before, parts and manifest
//! included, and assembles again later.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use arrow::array::{Array, AsArray, RecordBatch};
use arrow::datatypes::{Int64Type, SchemaRef};
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_reader::ParquetRecordBatchReader;
use raceway_core::FEATURE_COLUMNS;

use crate::events::{Event, Events, NoEvents};
use crate::store::integrity::FileRecord;
use crate::store::output::{
    self, FeatureRange, FinishedTables, LongTable, PendingFile, remove_if_exists, sync_dir,
};
use crate::store::parts::Source;
use crate::store::results::{self, Col};
use crate::sweep::Sweep;

/// Compact text of a list of ids: "3, 5-9, 12".
pub fn id_ranges(ids: &[i64]) -> String {
    let mut out: Vec<String> = Vec::new();
    let mut i = 0;
    while i < ids.len() {
        let mut j = i;
        while j + 1 < ids.len() && ids[j + 1] == ids[j] + 1 {
            j += 1;
        }
        out.push(if i == j {
            ids[i].to_string()
        } else {
            format!("{}-{}", ids[i], ids[j])
        });
        i = j + 1;
        if out.len() >= 20 && i < ids.len() {
            out.push(format!("... ({} more)", ids.len() - i));
            break;
        }
    }
    out.join(", ")
}

/// Streams the rows of a long table (spectra, waveforms, Poincaré points)
/// of sorted case ids from one source.
struct SpectraStream {
    table: LongTable,
    schema: SchemaRef,
    path: PathBuf,
    reader: ParquetRecordBatchReader,
    batch: Option<RecordBatch>,
    offset: usize,
}

impl SpectraStream {
    fn open(path: &Path, table: LongTable) -> Result<SpectraStream> {
        results::guard_reader(path, || Self::open_unguarded(path, table))
    }

    fn open_unguarded(path: &Path, table: LongTable) -> Result<SpectraStream> {
        let builder = results::open_parquet(path)?;
        results::check_fields(path, builder.schema(), &table.schema(), table.name())?;
        let reader = builder
            .with_batch_size(8192)
            .build()
            .map_err(|e| results::parquet_error(path, &e, true))?;
        Ok(SpectraStream {
            table,
            schema: table.schema(),
            path: path.to_path_buf(),
            reader,
            batch: None,
            offset: 0,
        })
    }

    /// The rows of case `id` (which must be the next case in the file).
    fn take(&mut self, id: i64, out: &mut Vec<RecordBatch>) -> Result<()> {
        loop {
            let need_batch = self
                .batch
                .as_ref()
                .is_none_or(|b| self.offset >= b.num_rows());
            if need_batch {
                let path = self.path.clone();
                let next = results::guard_reader(&path, || Ok(self.reader.next()))?;
                match next {
                    None => return Ok(()),
                    Some(b) => {
                        let b = b.map_err(|e| results::arrow_error(&path, &e))?;
                        self.batch = Some(results::conform(
                            &path,
                            &b,
                            &self.schema,
                            self.table.name(),
                        )?);
                        self.offset = 0;
                        continue;
                    }
                }
            }
            let Some(b) = &self.batch else { return Ok(()) };
            let ids = b
                .column_by_name("case_id")
                .and_then(|c| c.as_primitive_opt::<Int64Type>())
                .with_context(|| format!("{}: case_id unreadable", self.path.display()))?;
            let start = self.offset;
            let mut end = start;
            while end < ids.len() && ids.value(end) == id {
                end += 1;
            }
            if end == start {
                if ids.value(start) < id {
                    bail!(
                        "{}: {} rows of case {} are out of order or belong to no case",
                        self.path.display(),
                        self.table.name(),
                        ids.value(start)
                    );
                }
                return Ok(());
            }
            out.push(b.slice(start, end - start));
            self.offset = end;
            if end < ids.len() {
                return Ok(());
            }
        }
    }
}

impl SpectraStream {
    /// Fails when rows are left once the source's last case is taken: a
    /// long table holding a case its cases file does not (`ids`) is not
    /// that folder's.
    fn require_exhausted(&mut self, ids: &[i64]) -> Result<()> {
        // Every case of the source is taken: load what follows, if anything
        // (no row has an id below i64::MIN, so nothing is taken).
        self.take(i64::MIN, &mut Vec::new())?;
        let left = match &self.batch {
            Some(b) if self.offset < b.num_rows() => b.slice(self.offset, 1),
            _ => return Ok(()),
        };
        if left.num_rows() == 0 {
            return Ok(());
        }
        let id = results::case_ids(&self.path, &left)?
            .first()
            .copied()
            .unwrap_or(-1);
        bail!(
            "{}: holds {} rows of case {id}, which is not one of its folder's cases ({}): it is \
             not this folder's {} file; put back the one its run wrote, or run that shard again",
            self.path.display(),
            self.table.name(),
            id_ranges(&{
                let mut sorted = ids.to_vec();
                sorted.sort_unstable();
                sorted
            }),
            self.table.name()
        )
    }
}

/// What the assembly wrote.
#[derive(Debug)]
pub struct Assembled {
    /// Final files.
    pub files: Vec<PathBuf>,
    /// Each final file's length and xxh3-128 by name, for
    /// [`crate::store::manifest::Manifest::files`].
    pub records: BTreeMap<String, FileRecord>,
    /// Cases written.
    pub total: usize,
    /// Failed cases.
    pub failed: usize,
}

/// Checks that `have` (sorted case ids) holds each id of `expected` exactly
/// once; the error names missing, duplicated and foreign case_ids.
pub(crate) fn check_coverage(have: &[i64], expected: &[usize]) -> Result<()> {
    let mut dup: Vec<i64> = have
        .windows(2)
        .filter(|w| w[0] == w[1])
        .map(|w| w[0])
        .collect();
    dup.dedup();
    let have_set: std::collections::BTreeSet<i64> = have.iter().copied().collect();
    let want: std::collections::BTreeSet<i64> = expected.iter().map(|&i| i as i64).collect();
    let missing: Vec<i64> = want.difference(&have_set).copied().collect();
    let extra: Vec<i64> = have_set.difference(&want).copied().collect();
    let mut problems = Vec::new();
    if !missing.is_empty() {
        problems.push(format!(
            "{} case(s) missing: case_id {}",
            missing.len(),
            id_ranges(&missing)
        ));
    }
    if !dup.is_empty() {
        problems.push(format!(
            "{} case(s) duplicated: case_id {}",
            dup.len(),
            id_ranges(&dup)
        ));
    }
    if !extra.is_empty() {
        problems.push(format!(
            "{} case(s) not in the sweep: case_id {}",
            extra.len(),
            id_ranges(&extra)
        ));
    }
    if !problems.is_empty() {
        bail!(
            "the results do not cover the sweep exactly once:\n  - {}",
            problems.join("\n  - ")
        );
    }

    Ok(())
}

/// How an [`assemble_unless_stopped`] ended.
#[derive(Debug)]
pub(crate) enum Assembly {
    /// Every final file is written.
    Done(Assembled),
    /// The stop flag was set: the files this assembly wrote are removed.
    Stopped,
}

/// Writes `dir/cases.parquet`, `spectra.parquet` and `summary.json` from the
/// sources, which together must hold each id of `expected` exactly once.
/// `summary` builds the summary from the final tables.
pub(crate) fn assemble(
    sweep: &Sweep,
    dir: &Path,
    sources: &[Source],
    expected: &[usize],
    summary: &dyn Fn(&FinishedTables) -> serde_json::Value,
) -> Result<Assembled> {
    let never = AtomicBool::new(false);
    match assemble_unless_stopped(sweep, dir, sources, expected, summary, &never, &NoEvents)? {
        Assembly::Done(a) => Ok(a),
        Assembly::Stopped => bail!("internal error: an assembly without a stop flag stopped"),
    }
}

/// The test hook RACEWAY_ASSEMBLY_PAUSE=STAGE (`cases`: after the cases
/// table is written, before the long tables; `renamed`: after the final
/// files are renamed into place, before the last look at the flag): tells
/// so ([`Event::AssemblyPaused`]) and waits there until `stop` is set (at
/// most 60 s), so that a test can land a signal inside the assembly.
fn pause_for_tests(stage: &str, stop: &AtomicBool, events: &dyn Events) {
    if std::env::var("RACEWAY_ASSEMBLY_PAUSE").is_ok_and(|v| v == stage) {
        events.event(&Event::AssemblyPaused { stage });
        let start = Instant::now();
        while !stop.load(Ordering::Relaxed) && start.elapsed() < Duration::from_secs(60) {
            std::thread::sleep(Duration::from_millis(5));
        }
    }
}

/// A case's place: (case_id, source, row in the source).
type Placed = (i64, usize, usize);

/// [`assemble`], looking at `stop` before it starts, between chunks of
/// rows, between the tables and once after the final files are renamed:
/// once it is set, the temporaries are dropped (removed), or the final
/// files this assembly renamed into place are removed (and the folder
/// synced), and [`Assembly::Stopped`] is returned. The parts, the
/// manifest and every other file stay as they were. `events` hears of the
/// test hook's pause only.
pub(crate) fn assemble_unless_stopped(
    sweep: &Sweep,
    dir: &Path,
    sources: &[Source],
    expected: &[usize],
    summary: &dyn Fn(&FinishedTables) -> serde_json::Value,
    stop: &AtomicBool,
    events: &dyn Events,
) -> Result<Assembly> {
    let stopped = || stop.load(Ordering::Relaxed);
    if stopped() {
        return Ok(Assembly::Stopped);
    }
    let mut order: Vec<Placed> = sources
        .iter()
        .enumerate()
        .flat_map(|(si, s)| s.ids.iter().enumerate().map(move |(r, &id)| (id, si, r)))
        .collect();
    order.sort_unstable();
    {
        let have: Vec<i64> = order.iter().map(|o| o.0).collect();
        check_coverage(&have, expected)?;
    }
    // Each source's last case id: it is closed once that is written.
    let last: Vec<Option<i64>> = sources
        .iter()
        .map(|s| s.ids.iter().max().copied())
        .collect();
    let Some((cases_file, stats)) = write_cases(sweep, dir, sources, &order, &last, stop)? else {
        return Ok(Assembly::Stopped);
    };
    pause_for_tests("cases", stop, events);

    let mut long_files: [Option<PendingFile>; 3] = [None, None, None];
    for t in LongTable::ALL.into_iter().filter(|t| t.enabled(sweep)) {
        if stopped() {
            return Ok(Assembly::Stopped);
        }
        match write_long(sweep, dir, sources, &order, &last, t, stop)? {
            Some(f) => long_files[t.index()] = Some(f),
            None => return Ok(Assembly::Stopped),
        }
    }

    let [spectra_file, waveforms_file, poincare_file] = long_files;
    let finished = FinishedTables {
        cases: cases_file,
        spectra: spectra_file,
        waveforms: waveforms_file,
        poincare: poincare_file,
        failed: stats.0,
        failures: stats.1,
        ranges: stats.2,
        ids: Vec::new(),
    };
    let summary = summary(&finished);
    let (summary_file, mut f) = PendingFile::create(dir, "summary.json")?;
    crate::store::output::write_json(&mut f, &summary, crate::store::output::JsonLayout::Pretty)
        .context("writing summary.json")?;
    f.sync_all().context("writing summary.json")?;
    drop(f);
    if stopped() {
        return Ok(Assembly::Stopped);
    }
    let failed = finished.failed;
    let (files, records) = commit_final_files(dir, finished, summary_file)?;
    pause_for_tests("renamed", stop, events);
    if stopped() {
        for f in &files {
            remove_if_exists(f)?;
        }
        sync_dir(dir)?;
        return Ok(Assembly::Stopped);
    }
    Ok(Assembly::Done(Assembled {
        files,
        records,
        total: order.len(),
        failed,
    }))
}

/// Writes the final `cases.parquet` (a temporary) from the sources, in
/// case_id order, with its failures and feature ranges; None (the
/// temporary removed) when `stop` is set between chunks.
///
/// Streamed: a source (a part or a shard) is read when its first case
/// comes and dropped once its last is written, and rows go to the file a
/// chunk at a time, so memory holds a few sources and one chunk however
/// many cases the sweep has. (A long run commits thousands of small parts;
/// holding all of them, or the whole table, made the peak grow with the
/// case count.)
fn write_cases(
    sweep: &Sweep,
    dir: &Path,
    sources: &[Source],
    order: &[Placed],
    last: &[Option<i64>],
    stop: &AtomicBool,
) -> Result<Option<(PendingFile, Stats)>> {
    const CHUNK_ROWS: usize = 2048;
    const MAX_OPEN: usize = 64;
    let schema = output::cases_schema();
    let (cases_file, f) = PendingFile::create(dir, "cases.parquet")?;
    let mut w = ArrowWriter::try_new(
        f,
        schema.clone(),
        Some(output::properties(sweep, "cases", 4096)?),
    )?;
    let mut open: BTreeMap<usize, RecordBatch> = BTreeMap::new();
    let mut chunk: Vec<(usize, usize)> = Vec::with_capacity(CHUNK_ROWS);
    let mut stats: Stats = (0, Vec::new(), vec![None; FEATURE_COLUMNS.len()]);
    for (k, &(id, si, r)) in order.iter().enumerate() {
        if let std::collections::btree_map::Entry::Vacant(e) = open.entry(si) {
            e.insert(read_source_cases(&sources[si], &schema)?);
        }
        chunk.push((si, r));
        if chunk.len() >= CHUNK_ROWS || open.len() >= MAX_OPEN || k + 1 == order.len() {
            let keys: Vec<usize> = open.keys().copied().collect();
            let indices: Vec<(usize, usize)> = chunk
                .iter()
                .map(|&(si, r)| (keys.binary_search(&si).expect("open source"), r))
                .collect();
            let mut columns = Vec::with_capacity(schema.fields().len());
            for c in 0..schema.fields().len() {
                let arrays: Vec<&dyn Array> = open.values().map(|b| b.column(c).as_ref()).collect();
                columns.push(arrow::compute::interleave(&arrays, &indices)?);
            }
            let rows = RecordBatch::try_new(schema.clone(), columns)
                .context("assembling cases.parquet")?;
            w.write(&rows).context("writing cases.parquet")?;
            merge_stats(&mut stats, stats_of(&rows));
            chunk.clear();
            if stop.load(Ordering::Relaxed) {
                return Ok(None);
            }
            // Every case up to `id` is written: sources that end there are done.
            open.retain(|&si, _| last[si].is_some_and(|l| l > id));
        }
    }
    w.into_inner()
        .context("writing cases.parquet")?
        .sync_all()
        .context("writing cases.parquet")?;
    Ok(Some((cases_file, stats)))
}

/// A source's cases file, read and checked (its ids as recorded), with
/// raceway's columns in `schema`'s order.
fn read_source_cases(source: &Source, schema: &SchemaRef) -> Result<RecordBatch> {
    let path = &source.cases;
    let t = results::read_cases(path)?;
    if t.ids != source.ids {
        bail!(
            "{}: its case ids changed while the results were assembled",
            path.display()
        );
    }
    let columns = schema
        .fields()
        .iter()
        .map(|f| t.file.batch.column_by_name(f.name()).cloned())
        .collect::<Option<Vec<_>>>()
        .context("internal error: a checked column vanished")?;
    RecordBatch::try_new(schema.clone(), columns)
        .with_context(|| format!("{}: columns of the wrong type", path.display()))
}

/// Records each final file's length and checksum, from the file as
/// written (for the manifest that commits the folder: see
/// `store::integrity`), then renames them into place (removing a long
/// table this run does not write) and syncs the folder.
fn commit_final_files(
    dir: &Path,
    mut finished: FinishedTables,
    summary_file: PendingFile,
) -> Result<(Vec<PathBuf>, BTreeMap<String, FileRecord>)> {
    let mut records = BTreeMap::new();
    let mut record = |name: &str, pending: &PendingFile| -> Result<()> {
        records.insert(
            name.to_string(),
            FileRecord::of(pending.temporary_path())
                .with_context(|| format!("checksumming {name}"))?,
        );
        Ok(())
    };
    record("cases.parquet", &finished.cases)?;
    record("summary.json", &summary_file)?;
    let mut files = Vec::new();
    for t in LongTable::ALL {
        match finished.take(t) {
            Some(s) => {
                record(t.file(), &s)?;
                files.push(s.commit()?);
            }
            None => remove_if_exists(&dir.join(t.file()))?,
        }
    }
    files.insert(0, finished.cases.commit()?);
    files.push(summary_file.commit()?);
    sync_dir(dir)?;
    Ok((files, records))
}

/// Writes `dir/<table>.parquet` from the sources' part files, in case
/// order; None (the temporary removed) when `stop` is set between chunks.
fn write_long(
    sweep: &Sweep,
    dir: &Path,
    sources: &[Source],
    order: &[Placed],
    last: &[Option<i64>],
    table: LongTable,
    stop: &AtomicBool,
) -> Result<Option<PendingFile>> {
    let schema = table.schema();
    let (pending, f) = PendingFile::create(dir, table.file())?;
    let mut w = ArrowWriter::try_new(
        f,
        schema.clone(),
        Some(output::properties(sweep, table.name(), 262_144)?),
    )?;
    // Each source is opened when its first case comes and closed after its
    // last (`last[source]`).
    let mut open: BTreeMap<usize, SpectraStream> = BTreeMap::new();
    let mut buf: Vec<RecordBatch> = Vec::new();
    let mut buf_rows = 0;
    for &(id, si, _) in order {
        let Some(path) = &sources[si].long[table.index()] else {
            bail!(
                "{}: no {} file beside it",
                sources[si].cases.display(),
                table.name()
            );
        };
        let stream = match open.entry(si) {
            std::collections::btree_map::Entry::Occupied(e) => e.into_mut(),
            std::collections::btree_map::Entry::Vacant(e) => {
                e.insert(SpectraStream::open(path, table)?)
            }
        };
        let before = buf.len();
        stream.take(id, &mut buf)?;
        buf_rows += buf[before..]
            .iter()
            .map(RecordBatch::num_rows)
            .sum::<usize>();
        if last[si] == Some(id)
            && let Some(mut done) = open.remove(&si)
        {
            done.require_exhausted(&sources[si].ids)?;
        }
        if buf_rows >= 65_536 {
            let b = arrow::compute::concat_batches(&schema, &buf)?;
            w.write(&RecordBatch::try_new(schema.clone(), b.columns().to_vec())?)?;
            buf.clear();
            buf_rows = 0;
            if stop.load(Ordering::Relaxed) {
                return Ok(None);
            }
        }
    }
    if !buf.is_empty() {
        let b = arrow::compute::concat_batches(&schema, &buf)?;
        w.write(&RecordBatch::try_new(schema.clone(), b.columns().to_vec())?)?;
    }
    w.into_inner()
        .with_context(|| format!("writing {}", table.file()))?
        .sync_all()
        .with_context(|| format!("writing {}", table.file()))?;
    Ok(Some(pending))
}

type Stats = (usize, Vec<(usize, String)>, Vec<Option<FeatureRange>>);

/// Adds the failures and feature ranges of `more` (later cases) to `into`.
fn merge_stats(into: &mut Stats, more: Stats) {
    into.0 += more.0;
    into.1.extend(more.1);
    for (a, b) in into.2.iter_mut().zip(more.2) {
        *a = match (a.take(), b) {
            (Some(x), Some(y)) => Some(FeatureRange {
                min: x.min.min(y.min),
                max: x.max.max(y.max),
            }),
            (x, y) => x.or(y),
        };
    }
}

/// Failures and feature ranges of a cases batch.
fn stats_of(batch: &RecordBatch) -> Stats {
    let col = |n: &str| results::column(batch, n);
    let ids = match col("case_id") {
        Some(Col::I64(v)) => v,
        _ => Vec::new(),
    };
    let status = match col("status") {
        Some(Col::Str(v)) => v,
        _ => Vec::new(),
    };
    let error = match col("error") {
        Some(Col::Str(v)) => v,
        _ => Vec::new(),
    };
    let mut failures = Vec::new();
    for (i, s) in status.iter().enumerate() {
        if s.as_deref() != Some("ok") {
            let id = ids.get(i).copied().flatten().unwrap_or(-1);
            failures.push((
                id as usize,
                error.get(i).cloned().flatten().unwrap_or_default(),
            ));
        }
    }
    let ranges = FEATURE_COLUMNS
        .iter()
        .map(|(name, _)| {
            let Some(Col::F64(v)) = col(name) else {
                return None;
            };
            let mut range: Option<FeatureRange> = None;
            for (i, x) in v.iter().enumerate() {
                if let Some(x) = x
                    && x.is_finite()
                    && status.get(i).and_then(|s| s.as_deref()) == Some("ok")
                {
                    let r = range.get_or_insert(FeatureRange { min: *x, max: *x });
                    r.min = r.min.min(*x);
                    r.max = r.max.max(*x);
                }
            }
            range
        })
        .collect();
    (failures.len(), failures, ranges)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coverage_names_missing_duplicated_and_foreign_ids() {
        assert!(check_coverage(&[0, 1, 2], &[0, 1, 2]).is_ok());
        let e = check_coverage(&[0, 2, 2, 3, 9], &[0, 1, 2, 3, 4])
            .unwrap_err()
            .to_string();
        assert!(e.contains("2 case(s) missing: case_id 1, 4"), "{e}");
        assert!(e.contains("1 case(s) duplicated: case_id 2"), "{e}");
        assert!(e.contains("1 case(s) not in the sweep: case_id 9"), "{e}");
    }

    #[test]
    fn id_ranges_are_compact() {
        assert_eq!(id_ranges(&[1, 2, 3, 5, 7, 8]), "1-3, 5, 7-8");
        assert_eq!(id_ranges(&[]), "");
    }
}
