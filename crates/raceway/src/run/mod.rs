//! Running a sweep: cases in parallel on a rayon pool, results streamed to
//! disk in `case_id` order.
//!
//! Scheduling: each worker (one per pool thread, each with its own solver
//! [`Workspace`] so FFT plans are reused) takes the next batch of the
//! schedule (see [`batches`]: [`LANES`] consecutive cases, fewer in the
//! tail) from a shared counter and runs it with
//! [`Workspace::simulate_batch`] (fixed-step cases share SIMD lanes), so
//! cases start in id order and a worker that finishes early starts the next
//! batch at once: there is no barrier, and uneven case lengths do not idle
//! cores. Finished cases go through a channel to the writer (the
//! calling thread), which keeps a reorder buffer and appends rows in `case_id`
//! order. A worker does not start a case more than [`reorder_window`] ids
//! ahead of the oldest unwritten one, which bounds the buffer (memory stays
//! flat however many cases the sweep has); it waits only in the rare case
//! where one case runs for longer than that many others together.

pub mod shard;

use std::collections::BTreeMap;
use std::io::IsTerminal;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant, SystemTime};

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use raceway_core::batch::LANES;
use raceway_core::simulate::Workspace;

use crate::store::output::{self, Outcome};
use crate::store::parts::{self, Mode, Session};
use crate::store::{assemble, manifest, results, summary};
use crate::sweep::Sweep;

/// How often the plain (non-terminal) progress log prints a line.
const LOG_EVERY: Duration = Duration::from_secs(10);

/// Most cases a worker may be ahead of the oldest unwritten one.
pub fn reorder_window(threads: usize) -> usize {
    (16 * threads).max(64)
}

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
}

/// What a run did.
#[derive(Clone, Debug)]
pub struct RunReport {
    /// Cases run.
    pub total: usize,
    /// Cases that failed.
    pub failed: usize,
    /// Wall time, s.
    pub wall_s: f64,
    /// Files written.
    pub files: Vec<PathBuf>,
    /// Stopped by this signal, with this many cases committed.
    pub interrupted: Option<(i32, usize)>,
}

/// Runs consecutive cases on this thread's workspace: the cases with the
/// same solver settings (all of them, unless a solver key is an axis) go
/// through [`Workspace::simulate_batch`], which runs fixed-step cases
/// several at a time in SIMD lanes (bitwise the results of running them one
/// by one); each case's `wall_s` is then an equal share of its group's wall
/// time. A panic in the solver fails the cases of its group (and gets a
/// fresh workspace) instead of the sweep.
fn run_batch(sweep: &Sweep, ids: &[usize], ws: &mut Workspace) -> Vec<Outcome> {
    let mut outcomes: Vec<Option<Outcome>> = ids.iter().map(|_| None).collect();
    let mut groups: Vec<(
        raceway_core::SolverConfig,
        Vec<(usize, raceway_core::CaseParams)>,
    )> = Vec::new();
    for (slot, &id) in ids.iter().enumerate() {
        let start = Instant::now();
        match sweep.case(id) {
            Err(problem) => {
                outcomes[slot] = Some(Outcome {
                    id,
                    wall_s: start.elapsed().as_secs_f64(),
                    result: Err(problem.to_string()),
                })
            }
            Ok(case) => match groups.iter_mut().find(|(c, _)| *c == case.config) {
                Some((_, group)) => group.push((slot, case.params)),
                None => groups.push((case.config, vec![(slot, case.params)])),
            },
        }
    }
    for (config, group) in groups {
        let start = Instant::now();
        let params: Vec<&raceway_core::CaseParams> = group.iter().map(|(_, p)| p).collect();
        let results = catch_unwind(AssertUnwindSafe(|| ws.simulate_batch(&params, &config)));
        let share_s = start.elapsed().as_secs_f64() / group.len() as f64;
        let results: Vec<Result<raceway_core::CaseResult, String>> = match results {
            Ok(results) => results
                .into_iter()
                .map(|result| {
                    result
                        .map(|mut r| {
                            if let Some(s) = &mut r.spectrum {
                                output::truncate_spectrum(s, sweep.output.spectra_max_hz);
                            }
                            r
                        })
                        .map_err(|e| e.to_string())
                })
                .collect(),
            Err(panic) => {
                *ws = Workspace::new();
                let what = panic_text(&*panic);
                group
                    .iter()
                    .map(|_| Err(format!("internal error: the solver panicked: {what}")))
                    .collect()
            }
        };
        for ((slot, _), result) in group.iter().zip(results) {
            outcomes[*slot] = Some(Outcome {
                id: ids[*slot],
                wall_s: share_s,
                result,
            });
        }
    }
    outcomes
        .into_iter()
        .map(|o| o.expect("every case has an outcome"))
        .collect()
}

fn panic_text(panic: &(dyn std::any::Any + Send)) -> String {
    panic
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| panic.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "unknown panic".into())
}

/// The batches of a run of `total` cases on `threads` threads, as
/// (start, end) positions in the to-do list: full batches of [`LANES`],
/// then the tail (what is left of a whole round of `LANES × threads`) split
/// into one near-equal batch per thread, so that the last cases spread
/// over every thread instead of leaving one to finish alone.
fn batches(total: usize, threads: usize) -> Vec<(usize, usize)> {
    let round = LANES * threads.max(1);
    let tail = total % round;
    let full = total - tail;
    let mut out: Vec<(usize, usize)> = (0..full / LANES)
        .map(|b| (b * LANES, (b + 1) * LANES))
        .collect();
    let parts = threads.max(1).min(tail);
    let mut start = full;
    for p in 0..parts {
        let size = tail / parts + usize::from(p < tail % parts);
        out.push((start, start + size));
        start += size;
    }
    out
}

/// Progress display: a bar on a terminal, periodic lines otherwise.
enum Progress {
    Bar(ProgressBar),
    Log {
        total: usize,
        start: Instant,
        last: Instant,
    },
}

impl Progress {
    fn new(total: usize) -> Progress {
        if std::io::stderr().is_terminal() {
            let bar = ProgressBar::new(total as u64);
            let style = ProgressStyle::with_template(
                "{elapsed_precise} [{bar:30}] {pos}/{len} cases  {per_sec}  ETA {eta}  {msg}",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> ");
            bar.set_style(style);
            bar.set_message("0 failed");
            bar.enable_steady_tick(Duration::from_millis(500));
            Progress::Bar(bar)
        } else {
            let now = Instant::now();
            Progress::Log {
                total,
                start: now,
                last: now,
            }
        }
    }

    fn update(&mut self, done: usize, failed: usize, force: bool) {
        match self {
            Progress::Bar(bar) => {
                bar.set_position(done as u64);
                bar.set_message(format!("{failed} failed"));
            }
            Progress::Log { total, start, last } => {
                if !force && last.elapsed() < LOG_EVERY {
                    return;
                }
                *last = Instant::now();
                let elapsed = start.elapsed().as_secs_f64();
                let rate = done as f64 / elapsed.max(1e-9);
                let eta = if done > 0 {
                    format!("{:.0} s", (*total - done) as f64 / rate)
                } else {
                    "?".into()
                };
                eprintln!(
                    "raceway: {done}/{total} cases done, {failed} failed, {rate:.2} cases/s, {elapsed:.0} s elapsed, ETA {eta}"
                );
            }
        }
    }

    fn finish(&self) {
        if let Progress::Bar(bar) = self {
            bar.finish();
        }
    }
}

/// Shared scheduling state of the workers and the writer.
struct Schedule {
    /// (start, end) positions in the to-do list, in the order handed out.
    batches: Vec<(usize, usize)>,
    /// The next batch to hand out.
    next: AtomicUsize,
    abort: AtomicBool,
    written: Mutex<usize>,
    advanced: Condvar,
    window: usize,
}

impl Schedule {
    /// Blocks until case `id` is inside the reorder window (or the run is
    /// aborted); false when aborted.
    fn wait_for_window(&self, id: usize) -> bool {
        let mut written = self.written.lock().unwrap_or_else(|e| e.into_inner());
        while id >= *written + self.window && !self.abort.load(Ordering::Relaxed) {
            written = self
                .advanced
                .wait(written)
                .unwrap_or_else(|e| e.into_inner());
        }
        !self.abort.load(Ordering::Relaxed)
    }

    fn set_written(&self, n: usize) {
        *self.written.lock().unwrap_or_else(|e| e.into_inner()) = n;
        self.advanced.notify_all();
    }

    fn abort(&self) {
        self.abort.store(true, Ordering::Relaxed);
        let _guard = self.written.lock().unwrap_or_else(|e| e.into_inner());
        self.advanced.notify_all();
    }
}

/// Registers SIGINT and SIGTERM: the first sets the returned flag (and
/// records which signal came); a second one exits at once (128 + signal).
fn signals() -> Result<(Arc<AtomicBool>, Arc<AtomicUsize>)> {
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
        None => (0..sweep.case_count).collect(),
    };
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
    eprintln!(
        "raceway: sweep {} ({}{shard_note}): {total} cases to run ({} already committed) on {threads} threads -> {}",
        sweep.name,
        sweep.file,
        session.committed,
        dir.display()
    );

    let (stop, which) = signals()?;
    let mut writer = session.part_writer(sweep);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .thread_name(|i| format!("raceway-case-{i}"))
        .build()
        .context("starting the worker threads")?;
    let schedule = Schedule {
        batches: batches(total, threads),
        next: AtomicUsize::new(0),
        abort: AtomicBool::new(false),
        written: Mutex::new(0),
        advanced: Condvar::new(),
        window: reorder_window(threads),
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
                            let outcomes = run_batch(sweep, &todo[idx..end], &mut ws);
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
        let result = (|| -> Result<usize> {
            loop {
                match rx.recv_timeout(Duration::from_secs(1)) {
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
                    Err(mpsc::RecvTimeoutError::Disconnected) => break,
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

    if stop.load(Ordering::Relaxed) && written < total {
        return Ok(RunReport {
            total: session.all.len(),
            failed: 0,
            wall_s: start.elapsed().as_secs_f64(),
            files: Vec::new(),
            interrupted: Some((which.load(Ordering::Relaxed) as i32, committed)),
        });
    }

    let mut sources = session.parts.clone();
    sources.extend(writer.committed.iter().cloned());
    let resumed = session.committed;
    let shard = opts.shard;
    let assembled = assemble::assemble(sweep, dir, &sources, &session.all, &|tables| {
        let wall_s = start.elapsed().as_secs_f64();
        let mut s = summary::summary_json(sweep, started_at, wall_s, threads, tables);
        summary::adjust_summary(&mut s, session.all.len(), tables.failed, wall_s, shard);
        if let Some(o) = s.as_object_mut() {
            o.insert("resumed_cases".into(), resumed.into());
        }
        s
    })
    .with_context(|| {
        format!(
            "assembling the final results in {} (the committed parts are kept: \
             fix the cause, e.g. free disk space, and run the same command again)",
            dir.display()
        )
    })?;
    let mut manifest = session.manifest.clone();
    manifest.state = "complete".into();
    manifest.write(dir)?;
    let parts = dir.join(parts::PARTS);
    std::fs::remove_dir_all(&parts).with_context(|| format!("removing {}", parts.display()))?;
    Ok(RunReport {
        total: assembled.total,
        failed: assembled.failed,
        wall_s: start.elapsed().as_secs_f64(),
        files: assembled.files,
        interrupted: None,
    })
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
        files,
        interrupted: None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The batches cover every position exactly once, in order; all but
    /// the tail are full; the tail has one batch per thread (or per case).
    #[test]
    fn batches_cover_the_ids_and_split_the_tail_over_the_threads() {
        for (total, threads) in [
            (0, 2),
            (1, 2),
            (7, 2),
            (36, 2),
            (37, 3),
            (1000, 8),
            (5, 16),
            (36, 1),
        ] {
            let b = batches(total, threads);
            let mut next = 0;
            for &(start, end) in &b {
                assert_eq!(start, next, "{total} on {threads}: {b:?}");
                assert!(end > start && end - start <= LANES, "{b:?}");
                next = end;
            }
            assert_eq!(next, total);
            let tail = total % (LANES * threads);
            let full = b
                .iter()
                .filter(|(s, e)| e - s == LANES && *e <= total - tail)
                .count();
            assert_eq!(full, (total - tail) / LANES);
            assert_eq!(b.len() - full, threads.min(tail));
        }
        let sizes: Vec<usize> = batches(36, 2).iter().map(|(s, e)| e - s).collect();
        assert_eq!(sizes, [4, 4, 4, 4, 4, 4, 4, 4, 2, 2]);
        let sizes: Vec<usize> = batches(41, 3).iter().map(|(s, e)| e - s).collect();
        assert_eq!(sizes, [4, 4, 4, 4, 4, 4, 4, 4, 4, 2, 2, 1]);
    }
}
