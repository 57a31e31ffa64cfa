//! Running a sweep: cases in parallel on a rayon pool, results streamed to
//! disk in `case_id` order, committed in parts and assembled at the end.
//!
//! Owns the schedule ([`schedule`]), the workers ([`worker`]), the progress
//! display ([`progress`]), stopping, and choosing this process's shard
//! ([`shard`]). Imports: [`crate::store`] (where the results go),
//! [`crate::sweep`] (what to run) and [`crate::text`]; never
//! [`crate::analysis`] or [`crate::cli`].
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
//! SIGINT/SIGTERM handlers, [`signals`], set it) is answered within
//! [`STOP_POLL`]: the writer says what stops, no new case starts, and each
//! worker's [`Workspace`] polls the same flag inside the integration, so a
//! case in flight ends within a few thousand steps
//! ([`raceway_core::CaseError::Stopped`]); it is neither committed nor
//! failed, and runs again on resume. Everything finished is committed. A
//! stop during the final assembly rolls it back
//! ([`assemble::assemble_unless_stopped`]): the final files it wrote are
//! removed, the parts and the running manifest stay, and the same command
//! assembles again.

pub mod memory;
mod progress;
mod schedule;
pub mod shard;
pub mod time;
mod worker;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant, SystemTime};

use anyhow::{Context, Result};
use raceway_core::Workspace;

use crate::run::progress::Progress;
use crate::run::schedule::{Schedule, batches, reorder_window};
use crate::run::worker::run_batch;
use crate::store::output::Outcome;
use crate::store::parts::{self, Mode, Session};
use crate::store::{assemble, manifest, results, summary};
use crate::sweep::Sweep;

/// What `raceway run` was asked to do.
#[derive(Clone, Debug)]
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
    /// flag from SIGINT and SIGTERM ([`signals`]). None: never stopped.
    pub stop: Option<Arc<AtomicBool>>,
    /// Run even when the estimated run time is above [`time::MAX_WALL_S`].
    pub allow_long: bool,
}

impl RunOptions {
    /// Run the whole sweep into `out_dir` on every core, resuming a partial
    /// run there (the default of `raceway run`); `sweep_text` is the sweep
    /// file's text, recorded in the manifest.
    pub fn new(out_dir: impl Into<PathBuf>, sweep_text: impl Into<String>) -> RunOptions {
        RunOptions {
            out_dir: out_dir.into(),
            threads: std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get),
            sweep_text: sweep_text.into(),
            mode: Mode::Default,
            shard: None,
            max_memory_bytes: None,
            stop: None,
            allow_long: false,
        }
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

/// Registers SIGINT and SIGTERM: the first sets the returned flag (and
/// records which signal came); a second one exits at once (128 + signal).
/// For the CLI: the library installs no handler.
pub(crate) fn signals() -> Result<(Arc<AtomicBool>, Arc<AtomicUsize>)> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    let stop = Arc::new(AtomicBool::new(false));
    let which = Arc::new(AtomicUsize::new(0));
    for sig in [SIGINT, SIGTERM] {
        signal_hook::flag::register_conditional_shutdown(sig, 128 + sig, Arc::clone(&stop))
            .context("installing the signal handlers")?;
        signal_hook::flag::register(sig, Arc::clone(&stop))
            .context("installing the signal handlers")?;
        signal_hook::flag::register_usize(sig, Arc::clone(&which), sig as usize)
            .context("installing the signal handlers")?;
    }
    Ok((stop, which))
}

/// Runs the cases of `sweep` that its results folder does not hold yet
/// (every case, or one shard's), committing them in parts, and assembles the
/// results folder when all are done.
pub fn run(sweep: &Sweep, opts: &RunOptions) -> Result<RunReport> {
    let dir = &opts.out_dir;
    let all: Vec<usize> = match opts.shard {
        Some(s) => crate::sweep::shard::ids(sweep, s),
        None => (0..sweep.case_count()).collect(),
    };
    // The memory check comes first: a refused run touches nothing.
    let estimate = memory::estimate(sweep, opts.threads.min(all.len().max(1)));
    let limit = opts.max_memory_bytes.or_else(memory::default_limit_bytes);
    if let Some(limit) = limit {
        memory::check(sweep, &estimate, limit, opts.max_memory_bytes.is_some())?;
    }
    // So is the time check: a slip such as settle_s = 1e9 is refused.
    time::check(
        sweep,
        &time::estimate(sweep, all.len(), opts.threads),
        opts.allow_long,
    )?;
    let session = Session::open(sweep, &opts.sweep_text, dir, opts.shard, all, opts.mode)?;
    if session.finished {
        return finished_report(dir, session.all.len());
    }
    let started_at = SystemTime::now();
    let start = Instant::now();
    let todo = &session.todo;
    let total = todo.len();
    let threads = opts.threads.max(1).min(total.max(1));
    let shard_note = opts
        .shard
        .map(|s| format!(", shard {s}"))
        .unwrap_or_default();
    say!(
        "raceway: sweep {} ({}{shard_note}): {} to run ({} already committed) on {} -> {}; {}",
        sweep.name(),
        sweep.file(),
        crate::text::count(total, "case", "cases"),
        session.committed,
        crate::text::count(threads, "thread", "threads"),
        dir.display(),
        time::estimate(sweep, total, threads).describe()
    );

    let stop: Arc<AtomicBool> = opts.stop.clone().unwrap_or_default();
    let mut writer = session.part_writer(sweep, threads);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .thread_name(|i| format!("raceway-case-{i}"))
        .build()
        .context("starting the worker threads")?;
    let schedule = Schedule {
        batches: batches(total, threads, raceway_core::lanes()),
        next: AtomicUsize::new(0),
        abort: AtomicBool::new(false),
        written: Mutex::new(0),
        advanced: Condvar::new(),
        window: reorder_window(threads),
        running: Mutex::new(Vec::new()),
        stopped: Mutex::new(Vec::new()),
    };
    let mut progress = Progress::new(total);

    let write_result: Result<usize> = std::thread::scope(|scope| {
        let (tx, rx) = mpsc::channel::<Outcome>();
        let schedule = &schedule;
        let stop = &stop;
        scope.spawn(move || {
            pool.scope(|s| {
                for _ in 0..threads {
                    let tx = tx.clone();
                    s.spawn(move |_| {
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
                    });
                }
            });
            drop(tx);
        });

        let mut pending: BTreeMap<usize, Outcome> = BTreeMap::new();
        let mut written = 0usize;
        let mut done = 0usize;
        let mut failed_seen = 0usize;
        let mut told = false;
        // Answered at once: what stops, what is kept. Workers waiting for
        // the reorder window are woken to stop.
        let tell = |done: usize, progress: &Progress| {
            schedule.abort();
            let in_flight: Vec<i64> = schedule
                .in_flight()
                .into_iter()
                .map(|at| todo[at] as i64)
                .collect();
            progress.say(&stop_message(
                &in_flight,
                session.committed + done,
                session.all.len(),
            ));
        };
        let result = (|| -> Result<usize> {
            loop {
                if !told && stop.load(Ordering::Relaxed) {
                    told = true;
                    tell(done, &progress);
                }
                match rx.recv_timeout(STOP_POLL) {
                    Ok(outcome) => {
                        done += 1;
                        if outcome.result.is_err() {
                            failed_seen += 1;
                        }
                        pending.insert(outcome.id, outcome);
                        let before = written;
                        while written < total
                            && let Some(o) = pending.remove(&todo[written])
                        {
                            writer.push(&o)?;
                            written += 1;
                        }
                        if written != before {
                            schedule.set_written(written);
                        }
                        writer.tick()?;
                        progress.update(done, failed_seen, done == total);
                    }
                    Err(mpsc::RecvTimeoutError::Timeout) => {
                        writer.tick()?;
                        progress.update(done, failed_seen, false);
                    }
                    Err(mpsc::RecvTimeoutError::Disconnected) => {
                        // The cases in flight stopped before the next look.
                        if !told && stop.load(Ordering::Relaxed) {
                            tell(done, &progress);
                        }
                        break;
                    }
                }
            }
            // Stopped by a signal: keep the cases that finished out of order
            // too (ascending, so each part stays in case_id order).
            for o in std::mem::take(&mut pending).into_values() {
                writer.push(&o)?;
                written += 1;
            }
            writer.commit()?;
            anyhow::ensure!(
                written == total || stop.load(Ordering::Relaxed),
                "internal error: {written} of {total} cases were written"
            );
            Ok(written)
        })();
        if result.is_err() {
            schedule.abort();
        }
        drop(rx);
        result
    });
    progress.finish();
    let written = write_result?;
    let committed = session.committed + written;

    let stopped = |committed: usize| RunReport {
        total: session.all.len(),
        failed: 0,
        wall_s: start.elapsed().as_secs_f64(),
        earlier: (0.0, 0),
        files: Vec::new(),
        interrupted: Some(committed),
    };
    if stop.load(Ordering::Relaxed) && written < total {
        return Ok(stopped(committed));
    }

    let mut sources = session.parts.clone();
    sources.extend(writer.committed.iter().cloned());
    let resumed = session.committed;
    let shard = opts.shard;
    let summary = |tables: &crate::store::output::FinishedTables| {
        // The whole run's figures: every invocation's wall time (a resumed
        // run's earlier ones from their records), the most threads any used.
        let this = writer.invocation();
        let invocations: Vec<&parts::Invocation> = session.earlier.iter().chain([&this]).collect();
        let wall_s: f64 = invocations.iter().map(|i| i.wall_s).sum();
        let max_threads = invocations
            .iter()
            .map(|i| i.threads)
            .max()
            .unwrap_or(threads);
        let mut s = summary::summary_json(sweep, started_at, wall_s, max_threads, tables);
        summary::adjust_summary(&mut s, session.all.len(), tables.failed, wall_s, shard);
        if let Some(o) = s.as_object_mut() {
            o.insert("resumed_cases".into(), resumed.into());
            if let Some(first) = session.earlier.first() {
                o.insert("started_at".into(), first.started_at.clone().into());
            }
            let peak = invocations
                .iter()
                .filter_map(|i| i.peak_rss_mib)
                .fold(None, |m: Option<f64>, x| Some(m.map_or(x, |m| m.max(x))));
            o.insert("peak_rss_mib".into(), peak.into());
            o.insert(
                "invocations".into(),
                serde_json::to_value(&invocations).unwrap_or_default(),
            );
            o.insert("set_aside_parts".into(), session.set_aside.clone().into());
        }
        s
    };
    let assembly =
        assemble::assemble_unless_stopped(sweep, dir, &sources, &session.all, &summary, &stop)
            .with_context(|| {
                format!(
                    "assembling the final results in {} (the committed parts are kept: \
                     fix the cause, e.g. free disk space, and run the same command again)",
                    dir.display()
                )
            })?;
    let assembled = match assembly {
        assemble::Assembly::Done(a) => a,
        assemble::Assembly::Stopped => {
            say!(
                "raceway: stopped during the final assembly: the final files it had written \
                 are removed; all {} stay committed in {}, which the same command assembles again",
                crate::text::count(committed, "case", "cases"),
                dir.join(parts::PARTS).display()
            );
            return Ok(stopped(committed));
        }
    };
    let mut manifest = session.manifest.clone();
    manifest.state = crate::store::manifest::COMPLETE.into();
    manifest.files = assembled.records.clone();
    manifest.write(dir)?;
    let parts = dir.join(parts::PARTS);
    std::fs::remove_dir_all(&parts).with_context(|| format!("removing {}", parts.display()))?;
    Ok(RunReport {
        total: assembled.total,
        failed: assembled.failed,
        wall_s: start.elapsed().as_secs_f64(),
        earlier: (
            session.earlier.iter().map(|i| i.wall_s).sum(),
            session.earlier.len(),
        ),
        files: assembled.files,
        interrupted: None,
    })
}

/// The first answer to a stop: the cases in flight (their case_ids), that
/// they run again on resume, how many of the `total` are done (`done`:
/// committed, or finished and committed now), and that a second signal
/// exits at once.
fn stop_message(in_flight: &[i64], done: usize, total: usize) -> String {
    let flight = match in_flight.len() {
        0 => "no case is in flight".to_string(),
        1 => format!(
            "the case in flight (case_id {}) stops and runs again on resume",
            in_flight[0]
        ),
        n => format!(
            "the {n} cases in flight (case_id {}) stop and run again on resume",
            assemble::id_ranges(in_flight)
        ),
    };
    format!(
        "raceway: stopping: {flight}; no new case starts; {done} of {} done are kept \
         (committed now); a second signal exits at once",
        crate::text::count(total, "case", "cases")
    )
}

/// The report of a run found finished: its files and failure count.
fn finished_report(dir: &Path, total: usize) -> Result<RunReport> {
    let summary = results::read_summary(dir)?;
    let files = manifest::FINAL_FILES
        .iter()
        .map(|f| dir.join(f))
        .filter(|p| p.exists())
        .collect();
    Ok(RunReport {
        total,
        failed: summary["cases"]["failed"].as_u64().unwrap_or(0) as usize,
        wall_s: 0.0,
        earlier: (0.0, 0),
        files,
        interrupted: None,
    })
}
