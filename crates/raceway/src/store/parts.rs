//! Durable progress and resume.
//!
//! While a sweep runs, finished cases are committed in small parts under
//! `<results>/parts/`: each part is a `cases` Parquet file (the commit
//! marker) and, with spectra, a `spectra` one, written under a temporary name,
//! fsync'd, renamed (spectra first, cases last) and the folder fsync'd. A
//! [`Session`] opens a results folder and decides: start, resume (only the
//! cases no part holds run again), or refuse. A killed run loses at most the
//! cases of its uncommitted part; when every case is committed, the parts
//! are assembled into the final files ([`crate::store::assemble`]).

use crate::store::lock::FolderLock;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant, SystemTime};

use anyhow::{Context, Result, bail};

use crate::store::manifest::{FINAL_FILES, MANIFEST, Manifest};
use crate::store::output::{
    LongTable, Outcome, ResultsWriter, remove_if_exists, remove_stale_temporaries, sync_dir,
};
use crate::store::results;
use crate::sweep::Sweep;
use crate::sweep::shard::Shard;

/// The folder of committed parts.
pub const PARTS: &str = "parts";
/// Cases per part (override with RACEWAY_PART_CASES).
const PART_CASES: usize = 32;
/// Longest time a finished case waits uncommitted.
const PART_INTERVAL: Duration = Duration::from_secs(5);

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
    /// This process's exclusive lock on the folder, held as long as the
    /// session (see [`crate::store::lock`]).
    pub lock: Option<FolderLock>,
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

impl Session {
    /// Takes the folder's lock (another writer: an error, nothing touched),
    /// then inspects `dir` and decides: start, resume, or refuse.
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
        let lock = FolderLock::acquire(dir)?;
        remove_stale_temporaries(dir)?;
        let mut session = Session::open_locked(sweep, text, dir, shard, all, mode)?;
        session.lock = Some(lock);
        Ok(session)
    }

    fn open_locked(
        sweep: &Sweep,
        text: &str,
        dir: &Path,
        shard: Option<Shard>,
        all: Vec<usize>,
        mode: Mode,
    ) -> Result<Session> {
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
                    lock: None,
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
                    lock: None,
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
            lock: None,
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
