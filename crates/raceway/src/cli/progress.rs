//! The command line's sinks of the library's events: each worded on
//! stderr, a run's progress drawn (a bar on a terminal, periodic lines
//! otherwise), a calibration's bar.

use std::io::IsTerminal;
use std::path::Path;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressStyle};
use raceway::events::{Event, Events, Note, RunStarted};
use raceway::store::assemble::id_ranges;
use raceway::text::count;

/// How often the plain (non-terminal) progress log prints a line.
const LOG_EVERY: Duration = Duration::from_secs(10);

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
                say!(
                    "raceway: {done}/{total} cases done, {failed} failed, {rate:.2} cases/s, {elapsed:.0} s elapsed, ETA {eta}"
                );
            }
        }
    }

    /// Prints a line on stderr (above the bar on a terminal).
    fn say(&self, line: &str) {
        match self {
            Progress::Bar(bar) => bar.suspend(|| say!("{line}")),
            Progress::Log { .. } => say!("{line}"),
        }
    }

    fn finish(&self) {
        if let Progress::Bar(bar) = self {
            bar.finish();
        }
    }
}

/// The command line's sink: every event it shows, worded on stderr; the
/// progress display from [`Event::RunStarted`] to [`Event::CasesEnded`].
#[derive(Default)]
pub(crate) struct Stderr {
    progress: Mutex<Option<Progress>>,
}

impl Stderr {
    /// Prints `line` (above the bar while there is one).
    fn line(&self, line: &str) {
        match &*self.progress.lock().unwrap_or_else(|e| e.into_inner()) {
            Some(p) => p.say(line),
            None => say!("{line}"),
        }
    }

    fn update(&self, done: usize, failed: usize, force: bool) {
        if let Some(p) = &mut *self.progress.lock().unwrap_or_else(|e| e.into_inner()) {
            p.update(done, failed, force);
        }
    }
}

impl Events for Stderr {
    fn event(&self, event: &Event<'_>) {
        match event {
            Event::RunStarted(r) => {
                say!("{}", run_started(r));
                *self.progress.lock().unwrap_or_else(|e| e.into_inner()) =
                    Some(Progress::new(r.cases_to_run));
            }
            &Event::CaseDone {
                done,
                failed,
                total,
                ..
            } => self.update(done, failed, done == total),
            &Event::Waiting { done, failed, .. } => self.update(done, failed, false),
            &Event::Stopping {
                in_flight,
                kept,
                total,
            } => self.line(&stop_message(in_flight, kept, total)),
            Event::CasesEnded { .. } => {
                if let Some(p) = self
                    .progress
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .take()
                {
                    p.finish();
                }
            }
            Event::AssemblyPaused { stage } => self.line(&format!(
                "raceway: RACEWAY_ASSEMBLY_PAUSE: the assembly waits (at {stage}) for a stop"
            )),
            &Event::RunStopped {
                committed,
                during_assembly: true,
                parts_dir,
                ..
            } => self.line(&stopped_during_assembly(committed, parts_dir)),
            Event::Note(note) => {
                if let Some(text) = note_text(note) {
                    self.line(&text);
                }
            }
            _ => {}
        }
    }
}

/// The command line's sink of a calibration: a bar on a terminal
/// (nothing otherwise), cleared at the end.
#[derive(Default)]
pub(crate) struct CalibrationBar {
    bar: Mutex<Option<ProgressBar>>,
}

impl Events for CalibrationBar {
    fn event(&self, event: &Event<'_>) {
        let mut bar = self.bar.lock().unwrap_or_else(|e| e.into_inner());
        match event {
            &Event::CalibrationStarted { budget } => *bar = Some(calibration_bar(budget)),
            &Event::EvaluationDone { best_objective } => {
                if let Some(bar) = &*bar {
                    bar.set_message(format!("best objective {best_objective:.3e}"));
                    bar.inc(1);
                }
            }
            Event::CrossValidationStarted { variant, folds } => {
                if let Some(bar) = &*bar {
                    bar.println(format!(
                        "raceway: leave-one-out{}: {folds} refits",
                        variant.map_or(String::new(), |v| format!(" of {v}"))
                    ));
                }
            }
            Event::CalibrationEnded => {
                if let Some(bar) = bar.take() {
                    bar.finish_and_clear();
                }
            }
            _ => {}
        }
    }
}

fn calibration_bar(total: usize) -> ProgressBar {
    let bar = if std::io::stderr().is_terminal() {
        ProgressBar::new(total as u64)
    } else {
        ProgressBar::hidden()
    };
    let style = ProgressStyle::with_template(
        "{elapsed_precise} [{bar:30}] {pos}/{len} evaluations (at most)  {per_sec}  {msg}",
    )
    .unwrap_or_else(|_| ProgressStyle::default_bar())
    .progress_chars("=> ");
    bar.set_style(style);
    bar
}

/// "raceway: sweep NAME (FILE): N cases to run (M already committed) on T
/// threads -> DIR; the time estimate".
fn run_started(r: &RunStarted<'_>) -> String {
    let shard_note = r
        .shard
        .map(|(k, n)| format!(", shard {k}/{n}"))
        .unwrap_or_default();
    let estimate = raceway::run::time::TimeEstimate {
        threads: r.threads,
        cpu_s: r.estimated_cpu_s,
        wall_s: r.estimated_wall_s,
    };
    format!(
        "raceway: sweep {} ({}{shard_note}): {} to run ({} already committed) on {} -> {}; {}",
        r.sweep_name,
        r.sweep_file,
        count(r.cases_to_run, "case", "cases"),
        r.already_committed,
        count(r.threads, "thread", "threads"),
        r.out_dir.display(),
        estimate.describe()
    )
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
            id_ranges(in_flight)
        ),
    };
    format!(
        "raceway: stopping: {flight}; no new case starts; {done} of {} done are kept \
         (committed now); a second signal exits at once",
        count(total, "case", "cases")
    )
}

fn stopped_during_assembly(committed: usize, parts_dir: &Path) -> String {
    format!(
        "raceway: stopped during the final assembly: the final files it had written \
         are removed; all {} stay committed in {}, which the same command assembles again",
        count(committed, "case", "cases"),
        parts_dir.display()
    )
}

/// The error and its causes joined by ": ", as anyhow's `{:#}` prints them.
fn with_causes(error: &(dyn std::error::Error + 'static)) -> String {
    let mut text = error.to_string();
    let mut cause = error.source();
    while let Some(c) = cause {
        text.push_str(&format!(": {c}"));
        cause = c.source();
    }
    text
}

/// `run`'s and `plan`'s words for cases whose defect depth a ball cannot
/// sink into (MODEL.md §4).
pub(super) fn inert_depth_text(
    cases: &[usize],
    set_um: f64,
    felt_um: &[(raceway_core::Contact, f64)],
) -> String {
    let um = |v: f64| {
        let s = format!("{v:.2}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    };
    let ids: Vec<i64> = cases.iter().map(|&c| c as i64).collect();
    let felt: Vec<String> = felt_um
        .iter()
        .map(|(c, v)| format!("{} µm at the {} contact", um(*v), c.as_str()))
        .collect();
    format!(
        "raceway: {} {}: the defect is {} µm deep, but a ball sinks only {} (the ball-centre path, \
         MODEL.md §4: at most L²/(8 r_eff) into a spall L wide), so a deeper defect gives the same \
         result there; widen the spall (defect_arc_deg) for its depth to matter",
        if cases.len() == 1 { "case" } else { "cases" },
        id_ranges(&ids),
        um(set_um),
        felt.join(" and ")
    )
}

/// A note in the command line's words (the flags it names are the CLI's);
/// None for a note it does not know.
fn note_text(note: &Note<'_>) -> Option<String> {
    Some(match note {
        Note::DefectDepthInert {
            cases,
            depth_set_um,
            felt_um,
        } => inert_depth_text(cases, *depth_set_um, felt_um),
        Note::UnreadableManifestIgnored { error } => {
            format!("raceway: --force: ignoring {}", with_causes(*error))
        }
        Note::EarlierRunDiscarded { dir } => format!(
            "raceway: --force: discarded the earlier run in {} (what raceway wrote there; \
             any other file stays)",
            dir.display()
        ),
        Note::AlreadyFinished { dir, cases } => format!(
            "raceway: {} already holds the finished run of this sweep ({cases} cases); nothing to do \
             (it is not overwritten; --force runs it again)",
            dir.display()
        ),
        Note::SweepTextChanged {
            file_then,
            file_now,
        } => format!(
            "raceway: the sweep file changed since the run started ({file_then} then, {file_now} now) but \
             not its cases (only comments, layout, number forms or the description): resuming"
        ),
        Note::Resuming {
            dir,
            committed,
            total,
        } => format!(
            "raceway: found a partial run in {}: {committed} of {total} cases committed; resuming (only the rest runs; --force starts over)",
            dir.display()
        ),
        Note::InvocationRecordUnreadable { path } => format!(
            "raceway: {} does not read: that invocation's wall time is missing from \
             summary.json's whole-run figures",
            path.display()
        ),
        Note::PartSetAside {
            part,
            set_aside_dir,
            reason,
        } => format!(
            "raceway: committed part {part} is bad and was set aside in {} (its cases run again; \
             delete the folder once you have looked): {reason}",
            set_aside_dir.display()
        ),
        Note::FileRewritten { path, writer } => format!(
            "raceway: note: {} was rewritten by {writer} since the run (its checksum is not the \
             run's): read as a rewritten copy",
            path.display()
        ),
        Note::StaleSensitivity { dir, why } => format!(
            "raceway report: {why}: it is left out and the indices are computed again for the \
             report (`raceway sensitivity {}` writes them anew)",
            dir.display()
        ),
        &Note::BootstrapAhead {
            resamples,
            features,
            seconds,
            bytes,
        } => format!(
            "raceway sensitivity: bootstrap of {resamples} resamples × {}: about {} and {} (an estimate)",
            count(features, "feature", "features"),
            raceway::text::fmt_duration(seconds),
            raceway::text::fmt_bytes(bytes)
        ),
        Note::EarlierFiguresRemoved { figures, plots_dir } => format!(
            "raceway sensitivity: removed {} of an earlier run from {} (its plots.json named them)",
            count(*figures, "figure", "figures"),
            plots_dir.display()
        ),
        _ => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stop_names_the_cases_in_flight() {
        assert_eq!(
            stop_message(&[3, 4, 5], 7, 16),
            "raceway: stopping: the 3 cases in flight (case_id 3-5) stop and run again on \
             resume; no new case starts; 7 of 16 cases done are kept (committed now); a second \
             signal exits at once"
        );
        assert!(stop_message(&[], 1, 1).contains("no case is in flight; "));
    }

    #[test]
    fn an_error_is_worded_with_its_causes() {
        let e = anyhow::anyhow!("inner").context("outer");
        assert_eq!(with_causes(&*e), format!("{e:#}"));
    }
}
