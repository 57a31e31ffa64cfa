//! Durable progress and resume.
//!
//! While a sweep runs, finished cases are committed in small parts under
//! `<results>/parts/`: each part is a `cases` Parquet file (the commit
//! marker) and, with spectra, a `spectra` one, written under a temporary name,
//! fsync'd, renamed (spectra first, cases last) and the folder fsync'd.
//! `<results>/manifest.json` names the sweep (its hash and text), the raceway
//! version and git commit, the shard, and whether the run is complete.
//!
//! When every case is committed, [`assemble`] writes `cases.parquet`,
//! `spectra.parquet` and `summary.json` from the parts (in `case_id` order,
//! the values copied as written), marks the manifest complete and removes the
//! parts. `raceway merge` uses the same assembly with shard folders as the
//! sources. A killed run loses at most the cases of its uncommitted part.

use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant, SystemTime};

use anyhow::{Context, Result, bail};
use arrow::array::{Array, AsArray, RecordBatch};
use arrow::datatypes::Int64Type;
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_reader::{ParquetRecordBatchReader, ParquetRecordBatchReaderBuilder};
use raceway_core::FEATURE_COLUMNS;
use serde::{Deserialize, Serialize};

use crate::store::output::{
    self, FeatureRange, FinishedTables, LongTable, Outcome, PendingFile, ResultsWriter,
};
use crate::store::results::{self, Col};
use crate::sweep::shard::Shard;
use crate::sweep::Sweep;

/// The manifest's file name.
pub const MANIFEST: &str = "manifest.json";
/// The folder of committed parts.
pub const PARTS: &str = "parts";
/// Cases per part (override with RACEWAY_PART_CASES).
const PART_CASES: usize = 32;
/// Longest time a finished case waits uncommitted.
const PART_INTERVAL: Duration = Duration::from_secs(5);

/// `manifest.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// Layout version of the results folder.
    pub format: u32,
    /// "running" or "complete".
    pub state: String,
    /// The sweep's name.
    pub sweep_name: String,
    /// The sweep file as named when the run started.
    pub sweep_file: String,
    /// sha256 of the sweep file.
    pub sweep_sha256: String,
    /// The sweep file's text (so that `merge` needs no copy of it).
    pub sweep_text: String,
    /// raceway's version.
    pub raceway_version: String,
    /// The git commit raceway was built from.
    pub git_commit: String,
    /// The shard, when the run is one.
    pub shard: Option<Shard>,
    /// Cases this run (or shard) has.
    pub cases: usize,
}

impl Manifest {
    /// The manifest of a run of `sweep` now.
    pub fn new(sweep: &Sweep, text: &str, shard: Option<Shard>, cases: usize) -> Manifest {
        Manifest {
            format: 1,
            state: "running".into(),
            sweep_name: sweep.name.clone(),
            sweep_file: sweep.file.clone(),
            sweep_sha256: sweep.sha256.clone(),
            sweep_text: text.to_string(),
            raceway_version: output::VERSION.into(),
            git_commit: output::GIT_COMMIT.into(),
            shard,
            cases,
        }
    }

    /// Reads `dir/manifest.json` (None when absent).
    pub fn read(dir: &Path) -> Result<Option<Manifest>> {
        let path = dir.join(MANIFEST);
        match std::fs::read_to_string(&path) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(e).with_context(|| format!("reading {}", path.display())),
            Ok(text) => serde_json::from_str(&text)
                .map(Some)
                .with_context(|| format!("{}: not a raceway manifest", path.display())),
        }
    }

    /// Writes `dir/manifest.json` durably.
    pub fn write(&self, dir: &Path) -> Result<()> {
        let (pending, mut f) = PendingFile::create(dir, MANIFEST)?;
        serde_json::to_writer_pretty(&mut f, self).context("writing manifest.json")?;
        f.sync_all().context("writing manifest.json")?;
        drop(f);
        pending.commit()?;
        sync_dir(dir)
    }

    /// What differs between this (on disk) and `now`, one line each.
    pub fn differences(&self, now: &Manifest) -> Vec<String> {
        let mut d = Vec::new();
        if self.sweep_sha256 != now.sweep_sha256 {
            d.push(format!(
                "the sweep file changed: sha256 {} ({}) when the run started, {} ({}) now",
                short(&self.sweep_sha256),
                self.sweep_file,
                short(&now.sweep_sha256),
                now.sweep_file
            ));
        }
        if self.raceway_version != now.raceway_version {
            d.push(format!(
                "raceway version {} started the run, this is {}",
                self.raceway_version, now.raceway_version
            ));
        }
        if self.git_commit != now.git_commit {
            d.push(format!(
                "raceway built from commit {} started the run, this one is from {}",
                short(&self.git_commit),
                short(&now.git_commit)
            ));
        }
        if self.shard != now.shard {
            let s = |x: &Option<Shard>| {
                x.map_or("the whole sweep".to_string(), |s| format!("shard {s}"))
            };
            d.push(format!(
                "the run was {}, this is {}",
                s(&self.shard),
                s(&now.shard)
            ));
        }
        d
    }
}

fn short(s: &str) -> &str {
    &s[..s.len().min(12)]
}

/// fsyncs a folder so that renames in it are durable.
pub fn sync_dir(dir: &Path) -> Result<()> {
    File::open(dir)
        .and_then(|f| f.sync_all())
        .with_context(|| format!("syncing folder {}", dir.display()))
}

/// How `raceway run` treats an existing results folder.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// Resume a partial run, start a fresh one, refuse a finished one.
    Default,
    /// `--resume`: a partial run must be there.
    Resume,
    /// `--force`: start over, whatever is there.
    Force,
}

/// Final files of a results folder.
pub const FINAL_FILES: [&str; 5] = [
    "cases.parquet",
    "spectra.parquet",
    "waveforms.parquet",
    "poincare.parquet",
    "summary.json",
];

/// A run's session in its results folder: what is committed, what is left.
#[derive(Debug)]
pub struct Session {
    /// The results folder.
    pub dir: PathBuf,
    /// The manifest.
    pub manifest: Manifest,
    /// Committed parts.
    pub parts: Vec<Source>,
    /// Cases already committed.
    pub committed: usize,
    /// Case ids still to run, ascending.
    pub todo: Vec<usize>,
    /// Every case id of the run, ascending.
    pub all: Vec<usize>,
    /// The folder already holds this run, finished.
    pub finished: bool,
}

/// One source of committed cases: a cases file, its long-table files, its ids.
#[derive(Clone, Debug)]
pub struct Source {
    /// cases Parquet.
    pub cases: PathBuf,
    /// The long tables' Parquet files, indexed by [`LongTable::index`]
    /// (present when the sweep writes that table).
    pub long: [Option<PathBuf>; 3],
    /// case ids in row order.
    pub ids: Vec<i64>,
}

fn remove_if_exists(path: &Path) -> Result<()> {
    match std::fs::remove_file(path) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
            Err(e).with_context(|| format!("removing {}", path.display()))
        }
        _ => Ok(()),
    }
}

impl Session {
    /// Inspects `dir` and decides: start, resume, or refuse.
    pub fn open(
        sweep: &Sweep,
        text: &str,
        dir: &Path,
        shard: Option<Shard>,
        all: Vec<usize>,
        mode: Mode,
    ) -> Result<Session> {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("creating results folder {}", dir.display()))?;
        let now = Manifest::new(sweep, text, shard, all.len());
        let old = match Manifest::read(dir) {
            Ok(m) => m,
            Err(e) if mode == Mode::Force => {
                eprintln!("raceway: --force: ignoring {e:#}");
                None
            }
            Err(e) => return Err(e.context("use --force to start over in this folder")),
        };
        let finished_files = FINAL_FILES.iter().any(|f| dir.join(f).exists());
        let parts_dir = dir.join(PARTS);
        if mode == Mode::Force {
            if old.is_some() || finished_files || parts_dir.exists() {
                eprintln!(
                    "raceway: --force: discarding the earlier run in {}",
                    dir.display()
                );
            }
            for f in FINAL_FILES {
                remove_if_exists(&dir.join(f))?;
            }
            remove_if_exists(&dir.join(MANIFEST))?;
            if parts_dir.exists() {
                std::fs::remove_dir_all(&parts_dir)
                    .with_context(|| format!("removing {}", parts_dir.display()))?;
            }
            return Session::start(dir, now, all);
        }
        let resume_hint = "use --force to start over in it (the finished results are deleted), or --out DIR for another folder";
        if let Some(m) = &old
            && m.state == "complete"
            && parts_dir.exists()
        {
            // Killed after completing, before the parts were removed.
            std::fs::remove_dir_all(&parts_dir)
                .with_context(|| format!("removing {}", parts_dir.display()))?;
        }
        match old {
            Some(m) if m.state == "complete" && m.differences(&now).is_empty() => {
                eprintln!(
                    "raceway: {} already holds the finished run of this sweep ({} cases); nothing to do \
                     (it is not overwritten; --force runs it again)",
                    dir.display(),
                    m.cases
                );
                Ok(Session {
                    dir: dir.to_path_buf(),
                    manifest: m,
                    parts: Vec::new(),
                    committed: 0,
                    todo: Vec::new(),
                    all,
                    finished: true,
                })
            }
            Some(m) if m.state == "complete" => bail!(
                "{} holds a finished run of sweep {} ({} cases) that differs from this one:\n  - {}\n\
                 raceway does not overwrite it: {resume_hint}",
                dir.display(),
                m.sweep_name,
                m.cases,
                m.differences(&now).join("\n  - ")
            ),
            None if finished_files => bail!(
                "{} holds the results of an earlier run; raceway does not overwrite them: {resume_hint}",
                dir.display()
            ),
            None if mode == Mode::Resume => bail!(
                "--resume: {} holds no partial run to resume (no {MANIFEST})",
                dir.display()
            ),
            None => Session::start(dir, now, all),
            Some(m) => {
                let diffs = m.differences(&now);
                if !diffs.is_empty() {
                    bail!(
                        "{} holds a partial run that this command cannot resume:\n  - {}\n\
                         run the same sweep file with the same raceway to resume it, or use --force to start over",
                        dir.display(),
                        diffs.join("\n  - ")
                    );
                }
                let mut s = Session {
                    dir: dir.to_path_buf(),
                    manifest: m,
                    parts: Vec::new(),
                    committed: 0,
                    todo: Vec::new(),
                    all,
                    finished: false,
                };
                s.scan(sweep)?;
                eprintln!(
                    "raceway: found a partial run in {}: {} of {} cases committed; resuming (only the rest runs; --force starts over)",
                    dir.display(),
                    s.committed,
                    s.all.len()
                );
                Ok(s)
            }
        }
    }

    fn start(dir: &Path, manifest: Manifest, all: Vec<usize>) -> Result<Session> {
        let parts = dir.join(PARTS);
        std::fs::create_dir_all(&parts).with_context(|| format!("creating {}", parts.display()))?;
        sync_dir(dir)?;
        manifest.write(dir)?;
        Ok(Session {
            dir: dir.to_path_buf(),
            manifest,
            parts: Vec::new(),
            committed: 0,
            todo: all.clone(),
            all,
            finished: false,
        })
    }

    /// Reads the committed parts; removes temporaries and orphans of a
    /// killed run.
    fn scan(&mut self, sweep: &Sweep) -> Result<()> {
        let parts_dir = self.dir.join(PARTS);
        std::fs::create_dir_all(&parts_dir)
            .with_context(|| format!("creating {}", parts_dir.display()))?;
        let mut names = Vec::new();
        for e in std::fs::read_dir(&parts_dir)
            .with_context(|| format!("listing {}", parts_dir.display()))?
        {
            let e = e.with_context(|| format!("listing {}", parts_dir.display()))?;
            names.push(e.file_name().to_string_lossy().into_owned());
        }
        names.sort();
        let mut seen: BTreeMap<i64, PathBuf> = BTreeMap::new();
        for name in &names {
            let path = parts_dir.join(name);
            if name.starts_with('.') {
                remove_if_exists(&path)?; // an uncommitted temporary
                continue;
            }
            if let Some(stem) = LongTable::ALL
                .iter()
                .find_map(|t| name.strip_suffix(&format!(".{}.parquet", t.name())))
            {
                if !names.iter().any(|n| n == &format!("{stem}.cases.parquet")) {
                    remove_if_exists(&path)?; // killed between the renames
                }
                continue;
            }
            let Some(stem) = name.strip_suffix(".cases.parquet") else {
                continue;
            };
            let cases = results::read_cases(&path).with_context(|| {
                format!(
                    "reading committed part {} (use --force to start over)",
                    path.display()
                )
            })?;
            for &id in &cases.ids {
                if let Some(other) = seen.insert(id, path.clone()) {
                    bail!(
                        "case {id} is committed twice, in {} and {} (use --force to start over)",
                        other.display(),
                        path.display()
                    );
                }
            }
            let mut long: [Option<PathBuf>; 3] = [None, None, None];
            for t in LongTable::ALL.into_iter().filter(|t| t.enabled(sweep)) {
                let long_path = parts_dir.join(format!("{stem}.{}.parquet", t.name()));
                if !long_path.exists() {
                    bail!(
                        "committed part {} has no {} (use --force to start over)",
                        path.display(),
                        long_path.display()
                    );
                }
                long[t.index()] = Some(long_path);
            }
            self.parts.push(Source {
                cases: path,
                long,
                ids: cases.ids,
            });
        }
        let wanted: std::collections::BTreeSet<usize> = self.all.iter().copied().collect();
        if let Some((&id, path)) = seen
            .iter()
            .find(|(id, _)| !wanted.contains(&(**id as usize)))
        {
            bail!(
                "committed part {} holds case {id}, which this run does not have (use --force to start over)",
                path.display()
            );
        }
        self.committed = seen.len();
        self.todo = self
            .all
            .iter()
            .copied()
            .filter(|id| !seen.contains_key(&(*id as i64)))
            .collect();
        Ok(())
    }

    /// A writer of new parts for this session.
    pub fn part_writer<'a>(&self, sweep: &'a Sweep) -> PartWriter<'a> {
        let every = std::env::var("RACEWAY_PART_CASES")
            .ok()
            .and_then(|v| v.parse().ok())
            .filter(|&n: &usize| n > 0)
            .unwrap_or(PART_CASES);
        let nanos = SystemTime::now()
            .duration_since(SystemTime::UNIX_EPOCH)
            .map(|d| d.as_nanos())
            .unwrap_or(0);
        PartWriter {
            sweep,
            dir: self.dir.join(PARTS),
            session: format!("{nanos:x}-{}", std::process::id()),
            seq: 0,
            current: None,
            count: 0,
            first_at: None,
            every,
            committed: Vec::new(),
        }
    }
}

/// Writes finished cases into parts and commits them.
pub struct PartWriter<'a> {
    sweep: &'a Sweep,
    dir: PathBuf,
    session: String,
    seq: usize,
    current: Option<(ResultsWriter<'a>, String)>,
    count: usize,
    first_at: Option<Instant>,
    every: usize,
    /// Parts committed by this writer.
    pub committed: Vec<Source>,
}

impl std::fmt::Debug for PartWriter<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PartWriter")
            .field("dir", &self.dir)
            .field("count", &self.count)
            .finish_non_exhaustive()
    }
}

impl PartWriter<'_> {
    /// Adds a finished case; commits the part when it is full.
    pub fn push(&mut self, outcome: &Outcome) -> Result<()> {
        if self.current.is_none() {
            let stem = format!("part-{}-{:06}", self.session, self.seq);
            self.seq += 1;
            let w = ResultsWriter::create_named(
                self.sweep,
                &self.dir,
                &format!("{stem}.cases.parquet"),
                &|t| format!("{stem}.{}.parquet", t.name()),
            )
            .with_context(|| self.disk_hint())?;
            self.current = Some((w, stem));
            self.first_at = Some(Instant::now());
        }
        if let Some((w, _)) = &mut self.current {
            w.push(outcome).with_context(|| self.disk_hint())?;
        }
        self.count += 1;
        if self.count >= self.every {
            self.commit()?;
        }
        Ok(())
    }

    /// Commits the part if it has waited long enough.
    pub fn tick(&mut self) -> Result<()> {
        if self.first_at.is_some_and(|t| t.elapsed() >= PART_INTERVAL) {
            self.commit()?;
        }
        Ok(())
    }

    fn disk_hint(&self) -> String {
        format!(
            "committing finished cases to {} (is the disk full or read-only? committed parts are kept; \
             free space and run the same command again to resume)",
            self.dir.display()
        )
    }

    /// Commits the current part (if any case is in it).
    pub fn commit(&mut self) -> Result<()> {
        let Some((w, _stem)) = self.current.take() else {
            return Ok(());
        };
        self.count = 0;
        self.first_at = None;
        let hint = self.disk_hint();
        if let Some(fault) = fault_injection() {
            return Err(anyhow::anyhow!("{fault}").context(hint));
        }
        let mut tables = w.finish().with_context(|| hint.clone())?;
        let ids: Vec<i64> = tables.ids.iter().map(|&i| i as i64).collect();
        // Long tables first, cases last: a part is committed when its cases file is.
        let mut long: [Option<PathBuf>; 3] = [None, None, None];
        for t in LongTable::ALL {
            if let Some(f) = tables.take(t) {
                long[t.index()] = Some(f.commit().with_context(|| hint.clone())?);
            }
        }
        let cases = tables.cases.commit().with_context(|| hint.clone())?;
        sync_dir(&self.dir).with_context(|| hint.clone())?;
        self.committed.push(Source { cases, long, ids });
        Ok(())
    }
}

/// RACEWAY_FAIL_COMMIT_AFTER=N (testing only): the commit of part N+1 fails
/// as a full disk would.
fn fault_injection() -> Option<String> {
    use std::sync::atomic::{AtomicUsize, Ordering};
    static COMMITS: AtomicUsize = AtomicUsize::new(0);
    let limit: usize = std::env::var("RACEWAY_FAIL_COMMIT_AFTER")
        .ok()?
        .parse()
        .ok()?;
    let n = COMMITS.fetch_add(1, Ordering::Relaxed);
    (n >= limit).then(|| {
        "No space left on device (os error 28) [injected by RACEWAY_FAIL_COMMIT_AFTER]".into()
    })
}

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
        let file = File::open(path).with_context(|| format!("opening {}", path.display()))?;
        let builder = ParquetRecordBatchReaderBuilder::try_new(file)
            .with_context(|| format!("{}: not a readable Parquet file", path.display()))?;
        let schema = table.schema();
        for f in schema.fields() {
            match builder.schema().field_with_name(f.name()) {
                Ok(h) if h.data_type() == f.data_type() => {}
                _ => bail!(
                    "{}: not a raceway {} table: column `{}` missing or of the wrong type",
                    path.display(),
                    table.name(),
                    f.name()
                ),
            }
        }
        let reader = builder
            .with_batch_size(8192)
            .build()
            .with_context(|| format!("{}: not a readable Parquet file", path.display()))?;
        Ok(SpectraStream {
            table,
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
                        self.batch = Some(b.with_context(|| {
                            format!("{}: corrupt Parquet data", self.path.display())
                        })?);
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

/// What [`assemble`] wrote.
#[derive(Debug)]
pub struct Assembled {
    /// Final files.
    pub files: Vec<PathBuf>,
    /// Cases written.
    pub total: usize,
    /// Failed cases.
    pub failed: usize,
}

/// Checks that `have` (sorted case ids) holds each id of `expected` exactly
/// once; the error names missing, duplicated and foreign case_ids.
pub fn check_coverage(have: &[i64], expected: &[usize]) -> Result<()> {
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

/// Writes `dir/cases.parquet`, `spectra.parquet` and `summary.json` from the
/// sources, which together must hold each id of `expected` exactly once.
/// `summary` builds the summary from the final tables.
pub fn assemble(
    sweep: &Sweep,
    dir: &Path,
    sources: &[Source],
    expected: &[usize],
    summary: &dyn Fn(&FinishedTables) -> serde_json::Value,
) -> Result<Assembled> {
    // Every case in case_id order, streamed: a source (a part or a shard)
    // is read when its first case comes and dropped once its last is
    // written, and rows go to the file a chunk at a time, so memory holds
    // a few sources and one chunk however many cases the sweep has. (A
    // long run commits thousands of small parts; holding all of them, or
    // the whole table, made the peak grow with the case count.)
    const CHUNK_ROWS: usize = 2048;
    const MAX_OPEN: usize = 64;
    let mut order: Vec<(i64, usize, usize)> = sources
        .iter()
        .enumerate()
        .flat_map(|(si, s)| s.ids.iter().enumerate().map(move |(r, &id)| (id, si, r)))
        .collect();
    order.sort_unstable();
    {
        let have: Vec<i64> = order.iter().map(|o| o.0).collect();
        check_coverage(&have, expected)?;
    }
    let schema = output::cases_schema();
    let (cases_file, f) = PendingFile::create(dir, "cases.parquet")?;
    let mut w = ArrowWriter::try_new(
        f,
        schema.clone(),
        Some(output::properties(sweep, "cases", 4096)?),
    )?;
    // Each source's last case id: it is closed once that is written.
    let last: Vec<Option<i64>> = sources
        .iter()
        .map(|s| s.ids.iter().max().copied())
        .collect();
    let mut open: BTreeMap<usize, RecordBatch> = BTreeMap::new();
    let mut chunk: Vec<(usize, usize)> = Vec::with_capacity(CHUNK_ROWS);
    let mut stats: Stats = (0, Vec::new(), vec![None; FEATURE_COLUMNS.len()]);
    for (k, &(id, si, r)) in order.iter().enumerate() {
        if let std::collections::btree_map::Entry::Vacant(e) = open.entry(si) {
            let path = &sources[si].cases;
            let t = results::read_cases(path)?;
            if t.ids != sources[si].ids {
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
            e.insert(
                RecordBatch::try_new(schema.clone(), columns)
                    .with_context(|| format!("{}: columns of the wrong type", path.display()))?,
            );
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
            // Every case up to `id` is written: sources that end there are done.
            open.retain(|&si, _| last[si].is_some_and(|l| l > id));
        }
    }
    w.into_inner()
        .context("writing cases.parquet")?
        .sync_all()
        .context("writing cases.parquet")?;

    let mut long_files: [Option<PendingFile>; 3] = [None, None, None];
    for t in LongTable::ALL.into_iter().filter(|t| t.enabled(sweep)) {
        long_files[t.index()] = Some(write_long(sweep, dir, sources, &order, &last, t)?);
    }

    let [spectra_file, waveforms_file, poincare_file] = long_files;
    let mut finished = FinishedTables {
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
    serde_json::to_writer_pretty(&mut f, &summary).context("writing summary.json")?;
    use std::io::Write;
    writeln!(f).context("writing summary.json")?;
    f.sync_all().context("writing summary.json")?;
    drop(f);
    let mut files = Vec::new();
    for t in LongTable::ALL {
        match finished.take(t) {
            Some(s) => files.push(s.commit()?),
            None => remove_if_exists(&dir.join(t.file()))?,
        }
    }
    files.insert(0, finished.cases.commit()?);
    files.push(summary_file.commit()?);
    sync_dir(dir)?;
    Ok(Assembled {
        files,
        total: order.len(),
        failed: finished.failed,
    })
}

/// Writes `dir/<table>.parquet` from the sources' part files, in case order.
fn write_long(
    sweep: &Sweep,
    dir: &Path,
    sources: &[Source],
    order: &[(i64, usize, usize)],
    last: &[Option<i64>],
    table: LongTable,
) -> Result<PendingFile> {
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
        if last[si] == Some(id) {
            open.remove(&si);
        }
        if buf_rows >= 65_536 {
            let b = arrow::compute::concat_batches(&schema, &buf)?;
            w.write(&RecordBatch::try_new(schema.clone(), b.columns().to_vec())?)?;
            buf.clear();
            buf_rows = 0;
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
    Ok(pending)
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
