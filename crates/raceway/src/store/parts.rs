//! Durable progress and resume.
//!
//! While a sweep runs, finished cases are committed in small parts under
//! `<results>/parts/`: each part is a `cases` Parquet file (the commit
//! marker) and, with spectra, a `spectra` one, written under a temporary name,
//! fsync'd, renamed (spectra first, cases last) and the folder fsync'd. A
//! `Session` opens a results folder and decides: start, resume (only the
//! cases no part holds run again), or refuse. A killed run loses at most the
//! cases of its uncommitted part; when every case is committed, the parts
//! are assembled into the final files ([`crate::store::assemble`]).

use crate::events::{Event, Events, Note};
use crate::store::ownership::{self, Claim};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant, SystemTime};

use anyhow::{Context, Result, bail};

use crate::error::Refusal;
use crate::store::manifest::{FINAL_FILES, MANIFEST, Manifest, ManifestState};
use crate::store::output::{
    LongTable, Outcome, PendingFile, ResultsWriter, file_sha256, remove_if_exists, sync_dir,
};
use crate::store::records::PartChecksums;
use crate::store::results;
use crate::sweep::Sweep;
use crate::sweep::shard::Shard;

/// `return Err(`[`crate::error::Error::Refused`]`)` of the folder `dir` for
/// `reason`, the message `format!`ted.
macro_rules! refuse {
    ($dir:expr, $reason:expr; $($arg:tt)*) => {
        return Err(crate::error::Error::refused($dir, $reason, format!($($arg)*)))
    };
}

/// The folder of committed parts.
pub const PARTS: &str = ownership::PARTS_DIR;
/// Cases per part (override with RACEWAY_PART_CASES).
const PART_CASES: usize = 32;
/// Where bad committed parts are moved on resume.
pub const SET_ASIDE: &str = ownership::SET_ASIDE_DIR;
/// How a part's checksum record (file name → sha256, JSON) is named:
/// `part-…{CHECKSUMS_SUFFIX}`, written just before its cases file.
const CHECKSUMS_SUFFIX: &str = ".sha256.json";

/// The last component of `path`, as text.
fn file_name(path: &Path) -> String {
    path.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// How the invocation records in `parts/` are named.
const INVOCATION_PREFIX: &str = "invocation-";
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
pub(crate) struct Session {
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
    /// This process's claim on the folder (its exclusive lock, see
    /// [`crate::store::lock`], and the folders it created), held as long
    /// as the session.
    pub lock: Option<Claim>,
    /// The earlier invocations of this run (a resumed run's), oldest first.
    pub earlier: Vec<Invocation>,
    /// The committed parts found bad and set aside, with why.
    pub set_aside: Vec<String>,
}

/// One source of committed cases: a cases file, its long-table files, its ids.
#[derive(Clone, Debug)]
pub(crate) struct Source {
    /// cases Parquet.
    pub cases: PathBuf,
    /// The long tables' Parquet files, indexed by [`LongTable::index`]
    /// (present when the sweep writes that table).
    pub long: [Option<PathBuf>; 3],
    /// case ids in row order.
    pub ids: Vec<i64>,
}

impl Session {
    /// Claims the folder ([`ownership::claim`]: new, empty or a raceway
    /// results folder; another writer: an error, nothing touched), then
    /// inspects `dir` and decides: start, resume, or refuse. Refused after
    /// the claim created the folder, it leaves no folder. What it finds
    /// (a resume, a part set aside, …) goes to `events` as a [`Note`].
    pub(crate) fn open(
        sweep: &Sweep,
        text: &str,
        dir: &Path,
        shard: Option<Shard>,
        all: Vec<usize>,
        mode: Mode,
        events: &dyn Events,
    ) -> crate::error::Result<Session> {
        let claim = ownership::claim(dir, &ownership::RESULTS)?;
        let now = Manifest::new(sweep, text, shard, all.len());
        let opening = Opening {
            sweep,
            dir,
            mode,
            events,
        };
        let mut session = opening.open_locked(now, all)?;
        session.lock = Some(claim);
        Ok(session)
    }
}

/// What [`Session::open`] decides with, under the folder's lock.
struct Opening<'o> {
    sweep: &'o Sweep,
    dir: &'o Path,
    mode: Mode,
    events: &'o dyn Events,
}

/// Refused for a finished folder: the way out.
const RESUME_HINT: &str = "use --force to start over in it (the finished results are deleted), or --out DIR for another folder";

impl Opening<'_> {
    fn note(&self, note: Note<'_>) {
        self.events.event(&Event::Note(note));
    }

    /// Start, resume or refuse, by what the folder holds (`now`: this
    /// run's manifest).
    fn open_locked(&self, now: Manifest, all: Vec<usize>) -> crate::error::Result<Session> {
        let dir = self.dir;
        let old = match Manifest::read(dir) {
            Ok(m) => m,
            Err(e) if self.mode == Mode::Force => {
                self.note(Note::UnreadableManifestIgnored { error: &*e });
                None
            }
            Err(e) => return Err(e.context("use --force to start over in this folder").into()),
        };
        if self.mode == Mode::Force {
            return self.start_over(now, all);
        }
        let parts_dir = dir.join(PARTS);
        if let Some(m) = &old
            && m.state == ManifestState::Complete
            && parts_dir.exists()
        {
            // Killed after completing, before the parts were removed.
            std::fs::remove_dir_all(&parts_dir)
                .with_context(|| format!("removing {}", parts_dir.display()))?;
        }
        if let Some(m) = &old
            && m.state == ManifestState::Merging
        {
            return Err(m.unfinished_merge(dir));
        }
        match old {
            Some(m) if m.state == ManifestState::Complete => self.open_finished(m, &now, all),
            None if FINAL_FILES.iter().any(|f| dir.join(f).exists()) => refuse!(
                dir, Refusal::EarlierResults;
                "{} holds the results of an earlier run; raceway does not overwrite them: {RESUME_HINT}",
                dir.display()
            ),
            None if self.mode == Mode::Resume => refuse!(
                dir, Refusal::NothingToResume;
                "--resume: {} holds no partial run to resume (no {MANIFEST})",
                dir.display()
            ),
            None => Ok(Session::start(dir, now, all)?),
            Some(m) => self.resume(m, now, all),
        }
    }

    /// `Mode::Force`: the new run's manifest first (not complete), then
    /// only what raceway wrote goes (derived outputs too); a file of the
    /// user's beside them stays.
    fn start_over(&self, now: Manifest, all: Vec<usize>) -> crate::error::Result<Session> {
        now.write(self.dir)?;
        if ownership::remove_raceway_outputs(self.dir)? {
            self.note(Note::EarlierRunDiscarded { dir: self.dir });
        }
        Ok(Session::start(self.dir, now, all)?)
    }

    /// The folder holds a finished run (`m`): of this sweep and whole,
    /// nothing to do (an error with `--resume`); else refused.
    fn open_finished(
        &self,
        m: Manifest,
        now: &Manifest,
        all: Vec<usize>,
    ) -> crate::error::Result<Session> {
        let dir = self.dir;
        let differences = m.differences(now);
        if !differences.is_empty() {
            refuse!(
                dir, Refusal::FinishedRunDiffers { differences: differences.clone() };
                "{} holds a finished run of sweep {} ({} cases) that differs from this one:\n  - {}\n\
                 raceway does not overwrite it: {RESUME_HINT}",
                dir.display(),
                m.sweep_name,
                m.cases,
                differences.join("\n  - ")
            );
        }
        // "Nothing to do" only for a folder whose files are all
        // there and as the run wrote them.
        crate::store::integrity::verify_folder_noting(dir, &m, self.events).map_err(|e| {
            e.in_context(format!(
                "{} holds the finished run of this sweep, but not whole",
                dir.display()
            ))
        })?;
        if self.mode == Mode::Resume {
            refuse!(
                dir, Refusal::NothingToResume;
                "--resume: {} holds the finished run of this sweep ({} cases): there is \
                 nothing to resume (its files are whole; --force runs it again)",
                dir.display(),
                m.cases
            );
        }
        self.note(Note::AlreadyFinished {
            dir,
            cases: m.cases,
        });
        Ok(Session::empty(dir, m, all, Vec::new(), true))
    }

    /// The folder holds a partial run (`m`): resumed when it is this
    /// run's (its cases; the sweep file's text may differ), else refused.
    fn resume(&self, m: Manifest, now: Manifest, all: Vec<usize>) -> crate::error::Result<Session> {
        let dir = self.dir;
        let diffs = m.differences(&now);
        if !diffs.is_empty() {
            refuse!(
                dir, Refusal::PartialRunDiffers { differences: diffs.clone() };
                "{} holds a partial run that this command cannot resume:\n  - {}\n\
                 run the same sweep file with the same raceway to resume it, or use --force to start over",
                dir.display(),
                diffs.join("\n  - ")
            );
        }
        let m = if m.sweep_sha256 == now.sweep_sha256 {
            m
        } else {
            // The same run resumed: its id stays.
            let now = Manifest {
                run_id: m.run_id.clone(),
                ..now
            };
            self.note(Note::SweepTextChanged {
                file_then: &m.sweep_file,
                file_now: &now.sweep_file,
            });
            now.write(dir)?;
            now
        };
        let mut s = Session::empty(dir, m, all, Vec::new(), false);
        s.scan(self.sweep, self.events)?;
        self.note(Note::Resuming {
            dir,
            committed: s.committed,
            total: s.all.len(),
        });
        Ok(s)
    }
}

impl Session {
    fn start(dir: &Path, manifest: Manifest, all: Vec<usize>) -> Result<Session> {
        // The manifest first: it marks the folder as raceway's, so a kill
        // never leaves an unmarked one (which the next run would refuse).
        manifest.write(dir)?;
        let parts = dir.join(PARTS);
        std::fs::create_dir_all(&parts).with_context(|| format!("creating {}", parts.display()))?;
        sync_dir(dir)?;
        Ok(Session::empty(dir, manifest, all.clone(), all, false))
    }

    /// A session of `dir` with nothing committed or scanned yet (and no
    /// lock: [`Session::open`] adds it).
    fn empty(
        dir: &Path,
        manifest: Manifest,
        all: Vec<usize>,
        todo: Vec<usize>,
        finished: bool,
    ) -> Session {
        Session {
            dir: dir.to_path_buf(),
            manifest,
            parts: Vec::new(),
            committed: 0,
            todo,
            all,
            finished,
            lock: None,
            earlier: Vec::new(),
            set_aside: Vec::new(),
        }
    }

    /// Reads the committed parts, verifying each (every file decoded, its
    /// cases this run's and committed once): a bad part is set aside (moved
    /// to `DIR/set-aside/`, and said) and its cases run again. Removes
    /// temporaries and orphans of a killed run; reads the earlier
    /// invocations' records.
    fn scan(&mut self, sweep: &Sweep, events: &dyn Events) -> Result<()> {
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
        let wanted: BTreeSet<i64> = self.all.iter().map(|&id| id as i64).collect();
        let mut seen: BTreeMap<i64, PathBuf> = BTreeMap::new();
        for name in &names {
            let path = parts_dir.join(name);
            if name.starts_with('.') {
                remove_if_exists(&path)?; // an uncommitted temporary
                continue;
            }
            if name.starts_with(INVOCATION_PREFIX) && name.ends_with(".json") {
                // A record that does not read is only a lost figure: say so.
                match std::fs::read_to_string(&path)
                    .ok()
                    .and_then(|t| serde_json::from_str::<Invocation>(&t).ok())
                {
                    Some(inv) => self.earlier.push(inv),
                    None => events.event(&Event::Note(Note::InvocationRecordUnreadable {
                        path: &path,
                    })),
                }
                continue;
            }
            if let Some(stem) = LongTable::ALL
                .iter()
                .map(|t| format!(".{}.parquet", t.name()))
                .chain([CHECKSUMS_SUFFIX.to_string()])
                .find_map(|suffix| name.strip_suffix(&suffix))
            {
                if !names.iter().any(|n| n == &format!("{stem}.cases.parquet")) {
                    remove_if_exists(&path)?; // killed between the renames
                }
                continue;
            }
            let Some(stem) = name.strip_suffix(".cases.parquet") else {
                continue;
            };
            let expected = self.manifest.sweep_cases_sha256.as_deref();
            match verify_part(sweep, expected, &parts_dir, stem, &wanted, &seen) {
                Ok(source) => {
                    for &id in &source.ids {
                        seen.insert(id, source.cases.clone());
                    }
                    self.parts.push(source);
                }
                Err(why) => self.set_aside(stem, &names, &format!("{why:#}"), events)?,
            }
        }
        for inv in &mut self.earlier {
            let prefix = format!("part-{}-", inv.session);
            inv.cases = self
                .parts
                .iter()
                .filter(|p| {
                    p.cases
                        .file_name()
                        .is_some_and(|n| n.to_string_lossy().starts_with(&prefix))
                })
                .map(|p| p.ids.len())
                .sum();
        }
        self.earlier.sort_by(|a, b| a.started_at.cmp(&b.started_at));
        self.committed = seen.len();
        self.todo = self
            .all
            .iter()
            .copied()
            .filter(|id| !seen.contains_key(&(*id as i64)))
            .collect();
        Ok(())
    }

    /// Moves every file of part `stem` to `DIR/set-aside/` and tells so.
    fn set_aside(
        &mut self,
        stem: &str,
        names: &[String],
        why: &str,
        events: &dyn Events,
    ) -> Result<()> {
        let parts_dir = self.dir.join(PARTS);
        let aside = self.dir.join(SET_ASIDE);
        std::fs::create_dir_all(&aside).with_context(|| format!("creating {}", aside.display()))?;
        let prefix = format!("{stem}.");
        for name in names.iter().filter(|n| n.starts_with(&prefix)) {
            let (from, to) = (parts_dir.join(name), aside.join(name));
            std::fs::rename(&from, &to)
                .with_context(|| format!("moving {} to {}", from.display(), to.display()))?;
        }
        sync_dir(&parts_dir)?;
        events.event(&Event::Note(Note::PartSetAside {
            part: stem,
            set_aside_dir: &aside,
            reason: why,
        }));
        self.set_aside.push(format!("{stem}: {why}"));
        Ok(())
    }

    /// A writer of new parts for this session.
    /// (`threads`: this invocation's, for its record.)
    pub(crate) fn part_writer<'a>(&self, sweep: &'a Sweep, threads: usize) -> PartWriter<'a> {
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
            started: Instant::now(),
            started_at: crate::store::output::rfc3339(SystemTime::now()),
            threads,
            cases_committed: 0,
        }
    }
}

/// Checks committed part `stem`: its cases file reads and has the schema,
/// every case is this run's and in no other part, and each long table the
/// sweep writes is there, decodes, and holds only the part's cases.
fn verify_part(
    sweep: &Sweep,
    cases_sha256: Option<&str>,
    parts_dir: &Path,
    stem: &str,
    wanted: &BTreeSet<i64>,
    seen: &BTreeMap<i64, PathBuf>,
) -> Result<Source> {
    let path = parts_dir.join(format!("{stem}.cases.parquet"));
    // The checksums first: a flipped byte in a data page may still decode.
    // A run started by this raceway (its manifest has the cases' hash)
    // writes them for every part; an older run's parts have none.
    let sums_path = parts_dir.join(format!("{stem}{CHECKSUMS_SUFFIX}"));
    if sums_path.exists() || cases_sha256.is_some() {
        let text = std::fs::read_to_string(&sums_path)
            .with_context(|| format!("its checksums {} do not read", sums_path.display()))?;
        let sums: PartChecksums = serde_json::from_str(&text)
            .with_context(|| format!("its checksums {} are not JSON", sums_path.display()))?;
        let mut files = vec![format!("{stem}.cases.parquet")];
        files.extend(
            LongTable::ALL
                .into_iter()
                .filter(|t| t.enabled(sweep))
                .map(|t| format!("{stem}.{}.parquet", t.name())),
        );
        for f in files {
            let Some(want) = sums.get(&f) else {
                bail!("{f} is not in its checksums");
            };
            let p = parts_dir.join(&f);
            if !p.exists() {
                bail!("its {} is missing", p.display());
            }
            let got = file_sha256(&p)?;
            if &got != want {
                bail!(
                    "{f} does not match its checksum (sha256 {} recorded, {} now): the file changed after it was committed",
                    &want[..12.min(want.len())],
                    &got[..12]
                );
            }
        }
    }
    let cases = results::read_cases(&path)?;
    if let (Some(want), Some(got)) = (
        cases_sha256,
        cases.file.kv.get("raceway.sweep_cases_sha256"),
    ) && want != got
    {
        bail!(
            "it was written for other cases (sweep {}, cases sha256 {})",
            cases
                .file
                .kv
                .get("raceway.sweep_name")
                .map_or("?", String::as_str),
            &got[..12.min(got.len())]
        );
    }
    let mut own = BTreeSet::new();
    for &id in &cases.ids {
        if !wanted.contains(&id) {
            bail!("it holds case {id}, which this run does not have");
        }
        if let Some(other) = seen.get(&id) {
            bail!("case {id} is also committed in {}", other.display());
        }
        if !own.insert(id) {
            bail!("it holds case {id} twice");
        }
    }
    let mut long: [Option<PathBuf>; 3] = [None, None, None];
    for t in LongTable::ALL.into_iter().filter(|t| t.enabled(sweep)) {
        let long_path = parts_dir.join(format!("{stem}.{}.parquet", t.name()));
        if !long_path.exists() {
            bail!("its {} is missing", long_path.display());
        }
        let ids = results::long_table_ids(&long_path, t)?;
        if let Some(id) = ids.iter().find(|id| !own.contains(id)) {
            bail!(
                "{} holds case {id}, which its cases file does not",
                long_path.display()
            );
        }
        long[t.index()] = Some(long_path);
    }
    Ok(Source {
        cases: path,
        long,
        ids: cases.ids,
    })
}

pub use crate::store::records::Invocation;

/// Writes finished cases into parts and commits them.
pub(crate) struct PartWriter<'a> {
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
    started: Instant,
    started_at: String,
    threads: usize,
    cases_committed: usize,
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
    pub(crate) fn push(&mut self, outcome: &Outcome) -> Result<()> {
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
    pub(crate) fn tick(&mut self) -> Result<()> {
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
    pub(crate) fn commit(&mut self) -> Result<()> {
        let Some((w, stem)) = self.current.take() else {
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
        // Long tables first, then the checksums, cases last: a part is
        // committed when its cases file is, and verified on resume by the
        // checksums (a flipped byte may still decode).
        let mut sums = PartChecksums::new();
        let mut long: [Option<PathBuf>; 3] = [None, None, None];
        for t in LongTable::ALL {
            if let Some(f) = tables.take(t) {
                let sum = file_sha256(f.temporary_path()).with_context(|| hint.clone())?;
                let path = f.commit().with_context(|| hint.clone())?;
                sums.insert(file_name(&path), sum);
                long[t.index()] = Some(path);
            }
        }
        let cases_sum = file_sha256(tables.cases.temporary_path()).with_context(|| hint.clone())?;
        sums.insert(format!("{stem}.cases.parquet"), cases_sum);
        let (pending, mut f) = PendingFile::create(&self.dir, &format!("{stem}{CHECKSUMS_SUFFIX}"))
            .with_context(|| hint.clone())?;
        crate::store::output::write_json(&mut f, &sums, crate::store::output::JsonLayout::Compact)
            .context("writing the part's checksums")?;
        f.sync_all().with_context(|| hint.clone())?;
        drop(f);
        pending.commit().with_context(|| hint.clone())?;
        let cases = tables.cases.commit().with_context(|| hint.clone())?;
        sync_dir(&self.dir).with_context(|| hint.clone())?;
        self.cases_committed += ids.len();
        self.committed.push(Source { cases, long, ids });
        self.record().with_context(|| hint.clone())
    }

    /// This invocation so far, as a resumed run will read it.
    pub(crate) fn invocation(&self) -> Invocation {
        Invocation {
            session: self.session.clone(),
            started_at: self.started_at.clone(),
            wall_s: self.started.elapsed().as_secs_f64(),
            threads: self.threads,
            cases: self.cases_committed,
            peak_rss_mib: crate::store::summary::peak_rss_mib(),
        }
    }

    /// Writes `parts/invocation-SESSION.json` (replaced at every commit;
    /// not fsync'd: a lost record costs only a figure of the summary).
    fn record(&self) -> Result<()> {
        let name = format!("{INVOCATION_PREFIX}{}.json", self.session);
        let (pending, mut f) = crate::store::output::PendingFile::create(&self.dir, &name)?;
        crate::store::output::write_json(
            &mut f,
            &self.invocation(),
            crate::store::output::JsonLayout::Compact,
        )
        .with_context(|| format!("writing {name}"))?;
        drop(f);
        pending.commit()?;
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
