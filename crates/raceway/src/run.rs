//! Running a sweep: cases in parallel on a rayon pool, results streamed to
//! disk in `case_id` order.
//!
//! Scheduling: each worker (one per pool thread, each with its own solver
//! [`Workspace`] so FFT plans are reused) takes the next case id from a shared
//! counter, so cases start in id order and a worker that finishes early starts
//! the next case at once: there is no chunk barrier, and uneven case lengths
//! do not idle cores. Finished cases go through a channel to the writer (the
//! calling thread), which keeps a reorder buffer and appends rows in `case_id`
//! order. A worker does not start a case more than [`reorder_window`] ids
//! ahead of the oldest unwritten one, which bounds the buffer (memory stays
//! flat however many cases the sweep has); it waits only in the rare case
//! where one case runs for longer than that many others together.

use std::collections::BTreeMap;
use std::io::IsTerminal;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc;
use std::sync::{Condvar, Mutex};
use std::time::{Duration, Instant, SystemTime};

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use raceway_core::FEATURE_COLUMNS;
use raceway_core::simulate::Workspace;

use crate::keys::KEYS;
use crate::output::{self, Outcome, ResultsWriter};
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
}

/// Runs one case on this thread's workspace. A panic in the solver fails
/// the case (and gets a fresh workspace) instead of the sweep.
fn run_case(sweep: &Sweep, id: usize, ws: &mut Workspace) -> Outcome {
    let start = Instant::now();
    let result = match sweep.case(id) {
        Err(problem) => Err(problem.to_string()),
        Ok(case) => {
            match catch_unwind(AssertUnwindSafe(|| ws.simulate(&case.params, &case.config))) {
                Ok(Ok(mut r)) => {
                    if let Some(s) = &mut r.spectrum {
                        output::truncate_spectrum(s, sweep.output.spectra_max_hz);
                    }
                    Ok(r)
                }
                Ok(Err(e)) => Err(e.to_string()),
                Err(panic) => {
                    *ws = Workspace::new();
                    let what = panic
                        .downcast_ref::<&str>()
                        .map(|s| s.to_string())
                        .or_else(|| panic.downcast_ref::<String>().cloned())
                        .unwrap_or_else(|| "unknown panic".into());
                    Err(format!("internal error: the solver panicked: {what}"))
                }
            }
        }
    };
    Outcome {
        id,
        wall_s: start.elapsed().as_secs_f64(),
        result,
    }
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

/// Runs every case of `sweep` and writes the results folder.
pub fn run(sweep: &Sweep, opts: &RunOptions) -> Result<RunReport> {
    let dir = &opts.out_dir;
    std::fs::create_dir_all(dir)
        .with_context(|| format!("creating results folder {}", dir.display()))?;
    let started_at = SystemTime::now();
    let start = Instant::now();
    let total = sweep.case_count;
    let threads = opts.threads.max(1).min(total.max(1));
    eprintln!(
        "raceway: sweep {} ({}): {total} cases on {threads} threads -> {}",
        sweep.name,
        sweep.file,
        dir.display()
    );

    let mut writer = ResultsWriter::create(sweep, dir)?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .thread_name(|i| format!("raceway-case-{i}"))
        .build()
        .context("starting the worker threads")?;
    let schedule = Schedule {
        next: AtomicUsize::new(0),
        abort: AtomicBool::new(false),
        written: Mutex::new(0),
        advanced: Condvar::new(),
        window: reorder_window(threads),
    };
    let mut progress = Progress::new(total);

    let write_result: Result<()> = std::thread::scope(|scope| {
        let (tx, rx) = mpsc::channel::<Outcome>();
        let schedule = &schedule;
        scope.spawn(move || {
            pool.scope(|s| {
                for _ in 0..threads {
                    let tx = tx.clone();
                    s.spawn(move |_| {
                        let mut ws = Workspace::new();
                        loop {
                            let id = schedule.next.fetch_add(1, Ordering::Relaxed);
                            if id >= total || !schedule.wait_for_window(id) {
                                break;
                            }
                            if tx.send(run_case(sweep, id, &mut ws)).is_err() {
                                break;
                            }
                        }
                    });
                }
            });
            drop(tx);
        });

        let mut pending: BTreeMap<usize, Outcome> = BTreeMap::new();
        let mut done = 0usize;
        let mut failed_seen = 0usize;
        let result = (|| -> Result<()> {
            loop {
                match rx.recv_timeout(Duration::from_secs(1)) {
                    Ok(outcome) => {
                        done += 1;
                        if outcome.result.is_err() {
                            failed_seen += 1;
                        }
                        pending.insert(outcome.id, outcome);
                        let before = writer.written;
                        while let Some(o) = pending.remove(&writer.written) {
                            writer.push(&o)?;
                        }
                        if writer.written != before {
                            schedule.set_written(writer.written);
                        }
                        progress.update(done, failed_seen, done == total);
                    }
                    Err(mpsc::RecvTimeoutError::Timeout) => {
                        progress.update(done, failed_seen, false);
                    }
                    Err(mpsc::RecvTimeoutError::Disconnected) => break,
                }
            }
            anyhow::ensure!(
                writer.written == total,
                "internal error: {} of {total} cases were written",
                writer.written
            );
            Ok(())
        })();
        if result.is_err() {
            schedule.abort();
        }
        drop(rx);
        result
    });
    progress.finish();
    write_result?;

    let tables = writer.finish()?;
    let wall_s = start.elapsed().as_secs_f64();
    let summary = summary_json(sweep, started_at, wall_s, threads, &tables);
    let (summary_file, mut f) = output::PendingFile::create(dir, "summary.json")?;
    serde_json::to_writer_pretty(&mut f, &summary).context("writing summary.json")?;
    use std::io::Write;
    writeln!(f).context("writing summary.json")?;
    f.sync_all().context("writing summary.json")?;
    drop(f);

    let mut files = vec![tables.cases.commit()?];
    for (table, name) in [
        (tables.spectra, "spectra.parquet"),
        (tables.waveforms, "waveforms.parquet"),
        (tables.poincare, "poincare.parquet"),
    ] {
        match table {
            Some(s) => files.push(s.commit()?),
            None => remove_stale(&dir.join(name))?,
        }
    }
    files.push(summary_file.commit()?);
    Ok(RunReport {
        total,
        failed: tables.failed,
        wall_s,
        files,
    })
}

/// Removes a file left by an earlier run that this run does not produce.
fn remove_stale(path: &Path) -> Result<()> {
    match std::fs::remove_file(path) {
        Ok(()) => {
            eprintln!(
                "raceway: removed {} from an earlier run (this sweep does not write it)",
                path.display()
            );
            Ok(())
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(e).with_context(|| format!("removing stale {}", path.display())),
    }
}

fn summary_json(
    sweep: &Sweep,
    started_at: SystemTime,
    wall_s: f64,
    threads: usize,
    tables: &output::FinishedTables,
) -> serde_json::Value {
    use serde_json::json;
    let total = sweep.case_count;
    let axes: Vec<serde_json::Value> = sweep
        .axes
        .iter()
        .map(|a| {
            let key = &KEYS[a.key];
            json!({
                "key": key.name,
                "unit": key.unit,
                "values": a.values.iter().map(|v| v.to_json()).collect::<Vec<_>>(),
            })
        })
        .collect();
    let fixed: serde_json::Map<String, serde_json::Value> = KEYS
        .iter()
        .enumerate()
        .filter(|(i, _)| sweep.origin[*i] == crate::sweep::Origin::Fixed)
        .map(|(i, k)| (k.name.to_string(), sweep.base[i].to_json()))
        .collect();
    // A list, in column order (a JSON object would lose the order).
    let features: Vec<serde_json::Value> = FEATURE_COLUMNS
        .iter()
        .zip(&tables.ranges)
        .map(|((name, unit), range)| {
            json!({
                "name": name,
                "unit": unit,
                "min": range.as_ref().map(|r| r.min),
                "max": range.as_ref().map(|r| r.max),
            })
        })
        .collect();
    let failures: Vec<serde_json::Value> = tables
        .failures
        .iter()
        .map(|(id, msg)| json!({ "case_id": id, "error": msg }))
        .collect();
    let mut files = vec!["cases.parquet"];
    if sweep.output.spectra {
        files.push("spectra.parquet");
    }
    if sweep.output.waveforms {
        files.push("waveforms.parquet");
    }
    if sweep.output.poincare {
        files.push("poincare.parquet");
    }
    files.push("summary.json");
    json!({
        "name": sweep.name,
        "description": sweep.description,
        "sweep_file": sweep.file,
        "sweep_sha256": sweep.sha256,
        "raceway_version": output::VERSION,
        "git_commit": output::GIT_COMMIT,
        "started_at": output::rfc3339(started_at),
        "wall_s": wall_s,
        "threads": threads,
        "cases": {
            "total": total,
            "ok": total - tables.failed,
            "failed": tables.failed,
        },
        "failures": failures,
        "throughput_cases_per_s": total as f64 / wall_s.max(1e-9),
        "peak_rss_mib": peak_rss_mib(),
        "axes": axes,
        "sample": sweep.sample.as_ref().map(crate::sample::Sample::to_json),
        "fixed": fixed,
        "output": {
            "spectra": sweep.output.spectra,
            "spectra_max_hz": sweep.output.spectra_max_hz,
            "waveforms": sweep.output.waveforms,
            "poincare": sweep.output.poincare,
            "files": files,
        },
        "features": features,
    })
}

/// This process's peak resident memory so far, MiB (Linux: `VmHWM` in
/// /proc/self/status; None elsewhere), for the summary: an overnight run's
/// memory is part of its record.
fn peak_rss_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}
