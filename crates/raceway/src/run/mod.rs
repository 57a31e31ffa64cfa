//! Running a sweep: cases in parallel on a rayon pool, results streamed to
//! disk in `case_id` order, committed in parts and assembled at the end.
//!
//! Owns the schedule (`schedule`), the workers (`worker`), stopping,
//! and choosing this process's shard ([`shard`]). It prints nothing: what
//! happens goes to the caller's sink ([`RunOptions::events`], see
//! [`crate::events`]), which the CLI words and draws as a progress bar.
//! Imports: [`crate::store`] (where the results go), [`crate::sweep`] (what
//! to run), [`crate::events`] and [`crate::text`]; never [`crate::analysis`].
//!
//! Scheduling: each worker (one per pool thread, each with its own solver
//! [`Workspace`] so FFT plans are reused) takes the next batch of the
//! schedule (see `schedule::batches`: `raceway_core::lanes()` consecutive cases, fewer in the
//! tail) from a shared counter and runs it with
//! [`Workspace::simulate_batch`] (fixed-step cases share SIMD lanes), so
//! cases start in id order and a worker that finishes early starts the next
//! batch at once: there is no barrier, and uneven case lengths do not idle
//! cores. Finished cases go through a channel to the writer (the
//! calling thread), which keeps a reorder buffer and appends rows in `case_id`
//! order. A worker does not start a case more than `reorder_window` ids
//! ahead of the oldest unwritten one, which bounds the buffer (memory stays
//! flat however many cases the sweep has); it waits only in the rare case
//! where one case runs for longer than that many others together.
//!
//! Stopping: the caller's stop flag ([`RunOptions::stop`]; the CLI's
//! SIGINT/SIGTERM handlers set it) is answered within [`STOP_POLL`]: the
//! writer tells what stops ([`Event::Stopping`]), no new case starts, and each
//! worker's [`Workspace`] polls the same flag inside the integration, so a
//! case in flight ends within a few thousand steps
//! ([`raceway_core::CaseError::Stopped`]); it is neither committed nor
//! failed, and runs again on resume. Everything finished is committed. A
//! stop during the final assembly rolls it back
//! (`store::assemble::assemble_unless_stopped`): the final files it wrote are
//! removed, the parts and the running manifest stay, and the same command
//! assembles again.

pub mod memory;
mod schedule;
pub mod shard;
mod simulate;
pub mod time;
mod worker;

pub use simulate::{SimulateOptions, simulate};

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant, SystemTime};

use anyhow::{Context, Result};
use raceway_core::Workspace;

use crate::events::{Event, Events, NoEvents, Note, RunStarted};
use crate::run::schedule::{Schedule, batches, reorder_window};
use crate::run::worker::run_batch;
use crate::store::output::Outcome;
use crate::store::parts::{self, Mode, PartWriter, Session};
use crate::store::{assemble, manifest, summary};
use crate::sweep::Sweep;

/// What `raceway run` was asked to do. Built with [`RunOptions::new`] and
/// its setters: `RunOptions::new(out, text).threads(2).events(sink)`.
#[derive(Clone)]
#[non_exhaustive]
pub struct RunOptions {
    /// Results folder.
    pub out_dir: PathBuf,
    /// Worker threads.
    pub threads: usize,
    /// The sweep file's text (recorded in the manifest).
    pub sweep_text: String,
    /// What to do with an existing results folder.
    pub mode: Mode,
    /// Run only this shard.
    pub shard: Option<crate::sweep::shard::Shard>,
    /// Refuse to start when the estimated peak memory is above this many
    /// bytes (None: [`memory::default_limit_bytes`]).
    pub max_memory_bytes: Option<u64>,
    /// Stop when this flag is set (within [`STOP_POLL`]): finished cases
    /// are committed, the cases in flight end early and run again on
    /// resume, a final assembly is rolled back; the report says
    /// `interrupted`. `run` installs no signal handler: the CLI sets this
    /// flag from SIGINT and SIGTERM. None: never stopped.
    pub stop: Option<Arc<AtomicBool>>,
    /// Run even when the estimated run time is above [`time::MAX_WALL_S`].
    pub allow_long: bool,
    /// Where the run's events go ([`crate::events`]); [`NoEvents`] by
    /// default. The run prints nothing itself.
    pub events: Arc<dyn Events>,
}

impl std::fmt::Debug for RunOptions {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RunOptions")
            .field("out_dir", &self.out_dir)
            .field("threads", &self.threads)
            .field("mode", &self.mode)
            .field("shard", &self.shard)
            .field("max_memory_bytes", &self.max_memory_bytes)
            .field("stop", &self.stop)
            .field("allow_long", &self.allow_long)
            .finish_non_exhaustive()
    }
}

impl RunOptions {
    /// Run the whole sweep into `out_dir` on every core, resuming a partial
    /// run there (the default of `raceway run`); `sweep_text` is the sweep
    /// file's text, recorded in the manifest. No events, no stop flag.
    pub fn new(out_dir: impl Into<PathBuf>, sweep_text: impl Into<String>) -> RunOptions {
        RunOptions {
            out_dir: out_dir.into(),
            threads: default_threads(),
            sweep_text: sweep_text.into(),
            mode: Mode::Default,
            shard: None,
            max_memory_bytes: None,
            stop: None,
            allow_long: false,
            events: Arc::new(NoEvents),
        }
    }

    /// Worker threads (at least 1 is used).
    pub fn threads(mut self, threads: usize) -> RunOptions {
        self.threads = threads;
        self
    }

    /// What to do with an existing results folder.
    pub fn mode(mut self, mode: Mode) -> RunOptions {
        self.mode = mode;
        self
    }

    /// Run only this shard (None: every case).
    pub fn shard(mut self, shard: Option<crate::sweep::shard::Shard>) -> RunOptions {
        self.shard = shard;
        self
    }

    /// The peak-memory bound, bytes (None: the default bound).
    pub fn max_memory_bytes(mut self, bytes: Option<u64>) -> RunOptions {
        self.max_memory_bytes = bytes;
        self
    }

    /// Stop when `stop` is set ([`RunOptions::stop`]).
    pub fn stop(mut self, stop: Arc<AtomicBool>) -> RunOptions {
        self.stop = Some(stop);
        self
    }

    /// Run even beyond the run-time bound ([`RunOptions::allow_long`]).
    pub fn allow_long(mut self, allow_long: bool) -> RunOptions {
        self.allow_long = allow_long;
        self
    }

    /// Send the run's events to `events`.
    pub fn events(mut self, events: Arc<dyn Events>) -> RunOptions {
        self.events = events;
        self
    }
}

/// What `plan` says of running `sweep` on `threads` threads: the
/// peak-memory and run-time estimates, and the bounds they are held to
/// (the command line's `plan` and the Python package's `raceway.plan`).
pub fn plan_memory(sweep: &Sweep, threads: usize) -> crate::sweep::plan::PlanMemory {
    let estimate = memory::estimate(sweep, threads);
    let time = time::estimate(sweep, sweep.case_count(), threads);
    crate::sweep::plan::PlanMemory {
        threads: estimate.threads,
        peak_bytes: estimate.peak_bytes,
        workspace_bytes: estimate.workspace_bytes,
        limit_bytes: memory::default_limit_bytes(),
        cpu_s: time.cpu_s,
        wall_s: time.wall_s,
        time_text: time.describe(),
        time_bound_exceeded: time
            .too_long()
            .then(|| time::fmt_duration(time::MAX_WALL_S)),
    }
}

/// The worker threads a run takes when none are asked for: every core
/// (1 where the count cannot be read).
pub fn default_threads() -> usize {
    std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)
}

/// The results folder a run writes when none is given: `results/<name>`
/// under the current folder, and `results/<name>/shard-K-of-N` for a shard.
pub fn default_out_dir(sweep: &Sweep, shard: Option<crate::sweep::shard::Shard>) -> PathBuf {
    let dir = PathBuf::from("results").join(sweep.name());
    match shard {
        Some(s) => dir.join(format!("shard-{}-of-{}", s.index, s.count)),
        None => dir,
    }
}

/// How often the writer looks at the stop flag while it waits for cases.
pub const STOP_POLL: Duration = Duration::from_millis(50);

/// What a run did.
#[derive(Clone, Debug)]
pub struct RunReport {
    /// Cases run.
    pub total: usize,
    /// Cases that failed.
    pub failed: usize,
    /// Wall time of this invocation, s.
    pub wall_s: f64,
    /// The earlier invocations of a resumed run (their wall time, s, and
    /// how many), as in summary.json; (0, 0) for a run done in one go.
    pub earlier: (f64, usize),
    /// Files written.
    pub files: Vec<PathBuf>,
    /// Stopped by [`RunOptions::stop`] (before the end, or during the final
    /// assembly, which was rolled back), with this many cases committed.
    pub interrupted: Option<usize>,
}

/// Runs the cases of `sweep` that its results folder does not hold yet
/// (every case, or one shard's), committing them in parts, and assembles the
/// results folder when all are done. What happens goes to
/// [`RunOptions::events`]; nothing is printed.
pub fn run(sweep: &Sweep, opts: &RunOptions) -> crate::error::Result<RunReport> {
    let events: &dyn Events = &*opts.events;
    let dir = opts.out_dir.as_path();
    let all: Vec<usize> = match opts.shard {
        Some(s) => crate::sweep::shard::ids(sweep, s),
        None => (0..sweep.case_count()).collect(),
    };
    check_limits(
        sweep,
        opts.threads,
        all.len(),
        opts.max_memory_bytes,
        opts.allow_long,
    )?;
    let session = Session::open(
        sweep,
        &opts.sweep_text,
        dir,
        opts.shard,
        all,
        opts.mode,
        events,
    )?;
    if session.finished {
        return Ok(finished_report(dir, session.all.len())?);
    }
    for d in crate::sweep::inert::inert_depths(sweep).0 {
        events.event(&Event::Note(Note::DefectDepthInert {
            cases: &d.cases,
            depth_set_um: d.depth_set_um,
            felt_um: &d.felt_um,
        }));
    }
    let started_at = SystemTime::now();
    let start = Instant::now();
    let threads = opts.threads.max(1).min(session.todo.len().max(1));
    let estimate = time::estimate(sweep, session.todo.len(), threads);
    events.event(&Event::RunStarted(RunStarted {
        sweep_name: sweep.name(),
        sweep_file: sweep.file(),
        shard: opts.shard.map(|s| (s.index, s.count)),
        cases_to_run: session.todo.len(),
        already_committed: session.committed,
        threads,
        out_dir: dir,
        estimated_cpu_s: estimate.cpu_s,
        estimated_wall_s: estimate.wall_s,
    }));

    let stop: Arc<AtomicBool> = opts.stop.clone().unwrap_or_default();
    let mut writer = session.part_writer(sweep, threads);
    let todo = Todo {
        ids: &session.todo,
        committed_before: session.committed,
        total: session.all.len(),
    };
    let written = run_cases(sweep, todo, &mut writer, threads, &stop, events)?;
    let committed = session.committed + written;
    let stopped = |during_assembly: bool| {
        events.event(&Event::RunStopped {
            committed,
            total: session.all.len(),
            during_assembly,
            parts_dir: &dir.join(parts::PARTS),
        });
        RunReport {
            total: session.all.len(),
            failed: 0,
            wall_s: start.elapsed().as_secs_f64(),
            earlier: (0.0, 0),
            files: Vec::new(),
            interrupted: Some(committed),
        }
    };
    if stop.load(Ordering::Relaxed) && written < session.todo.len() {
        return Ok(stopped(false));
    }
    let finished = Finished {
        sweep,
        opts,
        session: &session,
        writer: &writer,
        started_at,
    };
    match finished.assemble(&stop, events)? {
        None => Ok(stopped(true)),
        Some(mut report) => {
            report.wall_s = start.elapsed().as_secs_f64();
            Ok(report)
        }
    }
}

/// The memory and time checks, before the folder is touched: a refused
/// run touches nothing (a slip such as settle_s = 1e9 is refused). The
/// same for [`simulate`] (no `--max-memory` there: the default bound).
/// Returns the time estimate.
fn check_limits(
    sweep: &Sweep,
    threads: usize,
    cases: usize,
    max_memory_bytes: Option<u64>,
    allow_long: bool,
) -> crate::error::Result<time::TimeEstimate> {
    let estimate = memory::estimate(sweep, threads.min(cases.max(1)));
    let limit = max_memory_bytes.or_else(memory::default_limit_bytes);
    if let Some(limit) = limit {
        memory::check(sweep, &estimate, limit, max_memory_bytes.is_some())?;
    }
    let time = time::estimate(sweep, cases, threads);
    time::check(sweep, &time, allow_long)?;
    Ok(time)
}

/// Runs the session's cases on `threads` workers and commits them in
/// case_id order (those that finished out of order too, on a stop);
/// returns how many were written. Ends with [`Event::CasesEnded`].
fn run_cases(
    sweep: &Sweep,
    todo: Todo<'_>,
    writer: &mut dyn CaseSink,
    threads: usize,
    stop: &Arc<AtomicBool>,
    events: &dyn Events,
) -> Result<usize> {
    let todo_whole = todo;
    let todo = todo.ids;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .thread_name(|i| format!("raceway-case-{i}"))
        .build()
        .context("starting the worker threads")?;
    let schedule = Schedule {
        batches: batches(todo.len(), threads, raceway_core::lanes()),
        next: AtomicUsize::new(0),
        abort: AtomicBool::new(false),
        written: Mutex::new(0),
        advanced: Condvar::new(),
        window: reorder_window(threads),
        running: Mutex::new(Vec::new()),
        stopped: Mutex::new(Vec::new()),
    };
    let mut order = InOrder {
        todo: todo_whole,
        schedule: &schedule,
        stop: stop.as_ref(),
        events,
        pending: BTreeMap::new(),
        written: 0,
        done: 0,
        failed: 0,
        told: false,
        parts_told: 0,
    };
    let result: Result<usize> = std::thread::scope(|scope| {
        let (tx, rx) = mpsc::channel::<Outcome>();
        let schedule = &schedule;
        scope.spawn(move || {
            pool.scope(|s| {
                for _ in 0..threads {
                    let tx = tx.clone();
                    s.spawn(move |_| work(sweep, todo, schedule, stop, &tx));
                }
            });
            drop(tx);
        });
        let result = order.write_all(writer, &rx);
        if result.is_err() {
            schedule.abort();
        }
        drop(rx);
        result
    });
    events.event(&Event::CasesEnded {
        done: order.done,
        failed: order.failed,
    });
    result
}

/// One worker: takes the next batch of the schedule until none is left,
/// the stop flag is set, or the writer is gone.
fn work(
    sweep: &Sweep,
    todo: &[usize],
    schedule: &Schedule,
    stop: &Arc<AtomicBool>,
    tx: &mpsc::Sender<Outcome>,
) {
    let mut ws = Workspace::new();
    ws.set_stop(Arc::clone(stop));
    loop {
        let b = schedule.next.fetch_add(1, Ordering::Relaxed);
        let Some(&(idx, end)) = schedule.batches.get(b) else {
            break;
        };
        if stop.load(Ordering::Relaxed)
            || !schedule.wait_for_window(end - 1)
            || stop.load(Ordering::Relaxed)
        {
            break;
        }
        schedule.begin((idx, end));
        let outcomes = run_batch(sweep, &todo[idx..end], &mut ws, stop);
        schedule.end((idx, end), &todo[idx..end], &outcomes);
        if outcomes.into_iter().any(|o| tx.send(o).is_err()) {
            break;
        }
    }
}

/// The cases a run's writer takes: the to-do list, ascending, within the
/// whole run (its count, and how many were committed before).
#[derive(Clone, Copy)]
struct Todo<'r> {
    ids: &'r [usize],
    committed_before: usize,
    total: usize,
}

/// Where a run's writer puts finished cases, in case_id order: committed
/// parts of a results folder ([`PartWriter`]), or memory ([`simulate`]).
trait CaseSink {
    /// Appends one case.
    fn push(&mut self, outcome: &Outcome) -> Result<()>;
    /// Commits what is due (a part that waited long enough).
    fn tick(&mut self) -> Result<()>;
    /// Commits everything pushed.
    fn commit(&mut self) -> Result<()>;
    /// The parts committed so far, oldest first.
    fn committed(&self) -> &[parts::Source];
}

impl CaseSink for PartWriter<'_> {
    fn push(&mut self, outcome: &Outcome) -> Result<()> {
        PartWriter::push(self, outcome)
    }
    fn tick(&mut self) -> Result<()> {
        PartWriter::tick(self)
    }
    fn commit(&mut self) -> Result<()> {
        PartWriter::commit(self)
    }
    fn committed(&self) -> &[parts::Source] {
        &self.committed
    }
}

/// The writer's state: the reorder buffer and what it has told.
struct InOrder<'r> {
    todo: Todo<'r>,
    schedule: &'r Schedule,
    stop: &'r AtomicBool,
    events: &'r dyn Events,
    pending: BTreeMap<usize, Outcome>,
    written: usize,
    done: usize,
    failed: usize,
    /// The stop was answered.
    told: bool,
    /// Parts of the writer announced.
    parts_told: usize,
}

impl InOrder<'_> {
    /// Receives every outcome, writes them in case_id order, and commits.
    fn write_all(
        &mut self,
        writer: &mut dyn CaseSink,
        rx: &mpsc::Receiver<Outcome>,
    ) -> Result<usize> {
        let total = self.todo.ids.len();
        loop {
            if !self.told && self.stop.load(Ordering::Relaxed) {
                self.tell_stop();
            }
            match rx.recv_timeout(STOP_POLL) {
                Ok(outcome) => self.received(writer, outcome)?,
                Err(mpsc::RecvTimeoutError::Timeout) => {
                    writer.tick()?;
                    self.parts_committed(writer);
                    self.events.event(&Event::Waiting {
                        done: self.done,
                        failed: self.failed,
                        total,
                    });
                }
                Err(mpsc::RecvTimeoutError::Disconnected) => {
                    // The cases in flight stopped before the next look.
                    if !self.told && self.stop.load(Ordering::Relaxed) {
                        self.tell_stop();
                    }
                    break;
                }
            }
        }
        // Stopped by a signal: keep the cases that finished out of order
        // too (ascending, so each part stays in case_id order).
        for o in std::mem::take(&mut self.pending).into_values() {
            writer.push(&o)?;
            self.written += 1;
        }
        writer.commit()?;
        self.parts_committed(writer);
        let written = self.written;
        anyhow::ensure!(
            written == total || self.stop.load(Ordering::Relaxed),
            "internal error: {written} of {total} cases were written"
        );
        Ok(written)
    }

    /// One finished case: told, buffered, and written with every case
    /// it unblocks.
    fn received(&mut self, writer: &mut dyn CaseSink, outcome: Outcome) -> Result<()> {
        let todo = self.todo.ids;
        self.done += 1;
        if outcome.result.is_err() {
            self.failed += 1;
        }
        self.events.event(&Event::CaseDone {
            case_id: outcome.id,
            result: outcome
                .result
                .as_ref()
                .map_err(|e| e as &(dyn std::error::Error + 'static)),
            wall_s: outcome.wall_s,
            done: self.done,
            failed: self.failed,
            total: todo.len(),
        });
        self.pending.insert(outcome.id, outcome);
        let before = self.written;
        while self.written < todo.len()
            && let Some(o) = self.pending.remove(&todo[self.written])
        {
            writer.push(&o)?;
            self.written += 1;
        }
        if self.written != before {
            self.schedule.set_written(self.written);
        }
        writer.tick()?;
        self.parts_committed(writer);
        Ok(())
    }

    /// [`Event::PartCommitted`] for each part the writer committed since
    /// the last look.
    fn parts_committed(&mut self, writer: &dyn CaseSink) {
        for (i, part) in writer.committed().iter().enumerate().skip(self.parts_told) {
            self.events.event(&Event::PartCommitted {
                part: i + 1,
                path: &part.cases,
                cases: part.ids.len(),
            });
        }
        self.parts_told = writer.committed().len();
    }

    /// Answered at once: what stops, what is kept. Workers waiting for the
    /// reorder window are woken to stop.
    fn tell_stop(&mut self) {
        self.told = true;
        self.schedule.abort();
        let in_flight: Vec<i64> = self
            .schedule
            .in_flight()
            .into_iter()
            .map(|at| self.todo.ids[at] as i64)
            .collect();
        self.events.event(&Event::Stopping {
            in_flight: &in_flight,
            kept: self.todo.committed_before + self.done,
            total: self.todo.total,
        });
    }
}

/// A run whose cases are all committed, to be assembled.
struct Finished<'r, 'w> {
    sweep: &'r Sweep,
    opts: &'r RunOptions,
    session: &'r Session,
    writer: &'r PartWriter<'w>,
    started_at: SystemTime,
}

impl Finished<'_, '_> {
    /// Assembles the final tables, writes the complete manifest and removes
    /// the parts; None when the stop flag rolled the assembly back. (The
    /// report's `wall_s` is the caller's to set.)
    fn assemble(&self, stop: &AtomicBool, events: &dyn Events) -> Result<Option<RunReport>> {
        let (sweep, session, dir) = (self.sweep, self.session, self.opts.out_dir.as_path());
        let mut sources = session.parts.clone();
        sources.extend(self.writer.committed.iter().cloned());
        events.event(&Event::AssemblyStarted {
            dir,
            cases: session.all.len(),
        });
        let summary = |tables: &crate::store::output::FinishedTables| self.summary(tables);
        let assembly = assemble::assemble_unless_stopped(
            sweep,
            dir,
            &sources,
            &session.all,
            &summary,
            stop,
            events,
        )
        .with_context(|| {
            format!(
                "assembling the final results in {} (the committed parts are kept: \
                 fix the cause, e.g. free disk space, and run the same command again)",
                dir.display()
            )
        })?;
        let assembled = match assembly {
            assemble::Assembly::Done(a) => a,
            assemble::Assembly::Stopped => return Ok(None),
        };
        let mut manifest = session.manifest.clone();
        manifest.state = crate::store::manifest::ManifestState::Complete;
        manifest.files = assembled.records.clone();
        manifest.write(dir)?;
        let parts = dir.join(parts::PARTS);
        std::fs::remove_dir_all(&parts).with_context(|| format!("removing {}", parts.display()))?;
        events.event(&Event::AssemblyFinished {
            dir,
            cases: assembled.total,
            failed: assembled.failed,
        });
        Ok(Some(RunReport {
            total: assembled.total,
            failed: assembled.failed,
            wall_s: 0.0,
            earlier: (
                session.earlier.iter().map(|i| i.wall_s).sum(),
                session.earlier.len(),
            ),
            files: assembled.files,
            interrupted: None,
        }))
    }

    /// summary.json: the whole run's figures (every invocation's, a
    /// resumed run's earlier ones from their records).
    fn summary(&self, tables: &crate::store::output::FinishedTables) -> serde_json::Value {
        let record = summary::RunRecord {
            earlier: &self.session.earlier,
            this: &self.writer.invocation(),
            total: self.session.all.len(),
            shard: self.opts.shard,
            resumed_cases: self.session.committed,
            set_aside_parts: &self.session.set_aside,
        };
        summary::Summary::of_run(self.sweep, self.started_at, tables, &record).to_json()
    }
}

/// The report of a run found finished: its files and failure count.
fn finished_report(dir: &Path, total: usize) -> Result<RunReport> {
    let summary = summary::Summary::read(dir)?;
    let files = manifest::FINAL_FILES
        .iter()
        .map(|f| dir.join(f))
        .filter(|p| p.exists())
        .collect();
    Ok(RunReport {
        total,
        failed: summary.cases.failed,
        wall_s: 0.0,
        earlier: (0.0, 0),
        files,
        interrupted: None,
    })
}
