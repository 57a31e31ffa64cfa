//! Progress display: a bar on a terminal, periodic lines otherwise.

use std::io::IsTerminal;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressStyle};

/// How often the plain (non-terminal) progress log prints a line.
const LOG_EVERY: Duration = Duration::from_secs(10);

/// Progress display: a bar on a terminal, periodic lines otherwise.
pub(super) enum Progress {
    Bar(ProgressBar),
    Log {
        total: usize,
        start: Instant,
        last: Instant,
    },
}

impl Progress {
    pub(super) fn new(total: usize) -> Progress {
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

    pub(super) fn update(&mut self, done: usize, failed: usize, force: bool) {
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
                say!(
                    "raceway: {done}/{total} cases done, {failed} failed, {rate:.2} cases/s, {elapsed:.0} s elapsed, ETA {eta}"
                );
            }
        }
    }

    /// Prints a line on stderr (above the bar on a terminal).
    pub(super) fn say(&self, line: &str) {
        match self {
            Progress::Bar(bar) => bar.suspend(|| say!("{line}")),
            Progress::Log { .. } => say!("{line}"),
        }
    }

    pub(super) fn finish(&self) {
        if let Progress::Bar(bar) = self {
            bar.finish();
        }
    }
}
