//! The observer seam: what a run tells its caller while it works, as data.
//!
//! The library prints nothing, draws nothing and installs no signal
//! handler. What a user may want to see (the run's plan, each case done,
//! each part committed, the assembly, a stop, and the notes and warnings of
//! the store) goes to an [`Events`] sink as an [`Event`]; the command line's
//! sink words them on the terminal and draws the progress bar, a library user's
//! may record them, forward them to Python, or ignore them ([`NoEvents`]).
//! ripgrep's `Sink` is the model.
//!
//! One method taking a `#[non_exhaustive]` enum rather than one method per
//! event: a sink matches the events it cares about and ends with `_ => {}`,
//! new events are added without breaking it, and a recording sink (a test,
//! a Python bridge) stores one type. Events borrow their data (paths, case
//! ids, a case's result): a sink copies what it keeps.
//!
//! A run takes its sink in its options ([`crate::run::RunOptions::events`]),
//! a calibration in [`crate::calibrate::CalibrateOptions::events`]. The
//! readers of finished folders (`store::read`, diff, plot, report,
//! sensitivity, merge) take no options to carry one: their few notes (a
//! file rewritten by another tool, a stale sensitivity.json, a long
//! bootstrap ahead) go to the process's sink ([`set_process_sink`]), as
//! the integrity check they come from is done once per process.
//!
//! A leaf: it names nothing of the crate, so every stage may import it.

use std::path::Path;
use std::sync::{Arc, RwLock};

/// A sink of [`Event`]s. A run calls it from the thread that called the
/// library (the run's writer), never from a worker: a slow sink slows the
/// writer, not the cases. A calibration calls it from its workers too.
pub trait Events: Send + Sync {
    /// Called once per event, in the order they happen.
    fn event(&self, event: &Event<'_>);
}

/// The sink of a caller that wants no events.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoEvents;

impl Events for NoEvents {
    fn event(&self, _: &Event<'_>) {}
}

/// Where the readers' notes go ([`set_process_sink`]).
static PROCESS_SINK: RwLock<Option<Arc<dyn Events>>> = RwLock::new(None);

/// Sends the events of the library's readers (of finished folders, which
/// take no options) to `sink` from now on: [`Note::FileRewritten`],
/// [`Note::StaleSensitivity`], [`Note::BootstrapAhead`],
/// [`Note::EarlierFiguresRemoved`]. The command line sets it once, before
/// any command; a program that sets none hears nothing.
pub fn set_process_sink(sink: Arc<dyn Events>) {
    *PROCESS_SINK.write().unwrap_or_else(|e| e.into_inner()) = Some(sink);
}

/// The sink of [`set_process_sink`] (nothing when none is set).
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct ProcessSink;

impl Events for ProcessSink {
    fn event(&self, event: &Event<'_>) {
        if let Some(sink) = &*PROCESS_SINK.read().unwrap_or_else(|e| e.into_inner()) {
            sink.event(event);
        }
    }
}

impl ProcessSink {
    /// Sends `note`.
    pub(crate) fn note(note: Note<'_>) {
        ProcessSink.event(&Event::Note(note));
    }
}

/// What happened.
#[derive(Debug)]
#[non_exhaustive]
pub enum Event<'a> {
    /// The run is planned and starts: what it runs, where, on how many
    /// threads, and how long it is estimated to take.
    RunStarted(RunStarted<'a>),
    /// An in-memory run ([`crate::run::simulate`]) starts: how many cases,
    /// on how many threads, and how long it is estimated to take. Then come
    /// [`Event::CaseDone`], [`Event::Waiting`], [`Event::Stopping`] and
    /// [`Event::CasesEnded`] as in a run (no parts, no assembly).
    SimulationStarted {
        /// Cases to run.
        cases: usize,
        /// Worker threads.
        threads: usize,
        /// Estimated CPU time, s.
        estimated_cpu_s: f64,
        /// Estimated wall time on `threads` threads, s.
        estimated_wall_s: f64,
    },
    /// One case finished (in the order they finish, not in case_id order).
    CaseDone {
        /// The case.
        case_id: usize,
        /// Its result, or why it failed: a `store::output::CaseFailure`
        /// (its `Display` is the text recorded in `cases.parquet`'s
        /// `error` column; downcast it for the structured error).
        result: Result<&'a raceway_core::CaseResult, &'a (dyn std::error::Error + 'static)>,
        /// Its wall time, s.
        wall_s: f64,
        /// Cases of this invocation done so far (this one included).
        done: usize,
        /// Of those, failed.
        failed: usize,
        /// Cases this invocation runs.
        total: usize,
    },
    /// The run waits for cases; sent every [`crate::run::STOP_POLL`] or so
    /// while no case finishes, so that a display can tick.
    Waiting {
        /// Cases of this invocation done so far.
        done: usize,
        /// Of those, failed.
        failed: usize,
        /// Cases this invocation runs.
        total: usize,
    },
    /// A part of finished cases was committed (durable: a resume keeps it).
    PartCommitted {
        /// The part's number in this invocation, from 1.
        part: usize,
        /// Its cases file.
        path: &'a Path,
        /// Cases in it.
        cases: usize,
    },
    /// The stop flag was seen: no new case starts; the cases in flight end
    /// early and run again on resume; everything finished is committed.
    Stopping {
        /// The case_ids in flight.
        in_flight: &'a [i64],
        /// Cases of the run done and kept (committed before, or now).
        kept: usize,
        /// Cases of the run.
        total: usize,
    },
    /// No case is left to run or wait for (all done, or stopped): a
    /// progress display ends here.
    CasesEnded {
        /// Cases of this invocation done.
        done: usize,
        /// Of those, failed.
        failed: usize,
    },
    /// The final tables are being assembled from the committed parts.
    AssemblyStarted {
        /// The results folder.
        dir: &'a Path,
        /// Cases assembled.
        cases: usize,
    },
    /// The test hook `RACEWAY_ASSEMBLY_PAUSE` holds the assembly at
    /// `stage` until the stop flag is set (at most 60 s).
    AssemblyPaused {
        /// Where it waits (`cases`, `renamed`).
        stage: &'a str,
    },
    /// The final tables are written and the manifest says complete.
    AssemblyFinished {
        /// The results folder.
        dir: &'a Path,
        /// Cases in the tables.
        cases: usize,
        /// Of those, failed.
        failed: usize,
    },
    /// The run stopped before it finished (the stop flag); the same run
    /// resumes it.
    RunStopped {
        /// Cases committed (the whole run's).
        committed: usize,
        /// Cases of the run.
        total: usize,
        /// It stopped during the final assembly, which was rolled back (its
        /// final files removed); all `committed` stay in `parts_dir`.
        during_assembly: bool,
        /// Where the committed parts are.
        parts_dir: &'a Path,
    },
    /// A calibration starts its search.
    CalibrationStarted {
        /// At most this many evaluations.
        budget: usize,
    },
    /// A calibration evaluated one point.
    EvaluationDone {
        /// The lowest objective so far.
        best_objective: f64,
    },
    /// A calibration's fit (of one variant, or of the base) starts its
    /// leave-one-out refits (the evaluations that follow include theirs).
    CrossValidationStarted {
        /// The variant's name, when the file has variants.
        variant: Option<&'a str>,
        /// Refits to make (one per fold).
        folds: usize,
    },
    /// A calibration's search ended (its budget spent, converged, or
    /// stopped).
    CalibrationEnded,
    /// A note or a warning.
    Note(Note<'a>),
}

/// [`Event::RunStarted`]: the run's plan.
#[derive(Debug)]
#[non_exhaustive]
pub struct RunStarted<'a> {
    /// The sweep's name.
    pub sweep_name: &'a str,
    /// The sweep file, as named (a path, or the embedded sweep's name).
    pub sweep_file: &'a str,
    /// This process's shard: (index K, count N), K from 0.
    pub shard: Option<(usize, usize)>,
    /// Cases this invocation runs.
    pub cases_to_run: usize,
    /// Cases committed earlier (a resumed run's).
    pub already_committed: usize,
    /// Worker threads.
    pub threads: usize,
    /// The results folder.
    pub out_dir: &'a Path,
    /// The estimated CPU time of the cases to run, s.
    pub estimated_cpu_s: f64,
    /// The estimated wall time on `threads`, s.
    pub estimated_wall_s: f64,
}

/// A note or a warning, as data: what happened, with what it happened to.
#[derive(Debug)]
#[non_exhaustive]
pub enum Note<'a> {
    /// `Mode::Force`: the folder's manifest does not read, and is ignored
    /// (the run starts over).
    UnreadableManifestIgnored {
        /// Why it does not read.
        error: &'a (dyn std::error::Error + 'static),
    },
    /// `Mode::Force`: the earlier run's files (what raceway wrote) were
    /// removed; any other file stays.
    EarlierRunDiscarded {
        /// The results folder.
        dir: &'a Path,
    },
    /// The folder already holds the finished run of this sweep, whole:
    /// nothing is run or written.
    AlreadyFinished {
        /// The results folder.
        dir: &'a Path,
        /// Its cases.
        cases: usize,
    },
    /// The sweep file's text changed since the partial run started, but
    /// not its cases (comments, layout, number forms, the description):
    /// the run resumes.
    SweepTextChanged {
        /// The file the run started from.
        file_then: &'a str,
        /// The file now.
        file_now: &'a str,
    },
    /// A partial run is resumed: only the cases no good part holds run.
    Resuming {
        /// The results folder.
        dir: &'a Path,
        /// Cases committed.
        committed: usize,
        /// Cases of the run.
        total: usize,
    },
    /// An earlier invocation's record does not read: its wall time is
    /// missing from summary.json's whole-run figures.
    InvocationRecordUnreadable {
        /// The record.
        path: &'a Path,
    },
    /// A committed part is bad: its files were moved to `set_aside_dir`
    /// and its cases run again.
    PartSetAside {
        /// The part's name (`part-SESSION-SEQ`).
        part: &'a str,
        /// Where its files are now.
        set_aside_dir: &'a Path,
        /// What is wrong with it.
        reason: &'a str,
    },
    /// A final file was rewritten by another writer (its `created_by`)
    /// since the run: read as a rewritten copy, not as damage.
    FileRewritten {
        /// The file.
        path: &'a Path,
        /// Its writer, as its Parquet footer names it.
        writer: &'a str,
    },
    /// `report`: the folder's sensitivity.json is of another run than the
    /// folder holds now: left out, the indices computed again.
    StaleSensitivity {
        /// The results folder.
        dir: &'a Path,
        /// Why it is stale.
        why: &'a str,
    },
    /// `sensitivity`: the bootstrap ahead is long enough to be told.
    BootstrapAhead {
        /// Resamples.
        resamples: usize,
        /// Features analysed.
        features: usize,
        /// Its estimated time, s.
        seconds: f64,
        /// Its estimated memory, bytes.
        bytes: u64,
    },
    /// `sensitivity`: figures of an earlier run were removed from the
    /// plots folder (its plots.json named them).
    EarlierFiguresRemoved {
        /// How many.
        figures: usize,
        /// The plots folder.
        plots_dir: &'a Path,
    },
    /// `run`: these cases' defect is deeper than a ball's path over it
    /// sinks at one contact or both (MODEL.md §4: min(R_a, L²/(8 r_eff))
    /// for a flat spall of width L), so their results are those of the
    /// felt depth; cases that differ only in depth beyond it give
    /// identical rows.
    DefectDepthInert {
        /// The cases (of the first [`crate::sweep::inert::INERT_DEPTH_CASES`]).
        cases: &'a [usize],
        /// The depth set (the profile's deepest point), µm.
        depth_set_um: f64,
        /// Each contact whose ball path stops short of it and the depth
        /// that path reaches, µm.
        felt_um: &'a [(raceway_core::Contact, f64)],
    },
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn no_events_takes_every_event_and_a_sink_is_object_safe() {
        let sinks: [&dyn Events; 1] = [&NoEvents];
        for sink in sinks {
            sink.event(&Event::AssemblyPaused { stage: "cases" });
        }
        let text = format!("{:?}", Event::AssemblyPaused { stage: "renamed" });
        assert!(text.contains("renamed"), "{text}");
    }
}
