//! The observer seam, through the library (no subprocess of the binary): a
//! sweep run with a recording sink hears every event and writes nothing to
//! stderr, and a stop flag set from the sink stops the run resumably.
//!
//! The runs happen in a child process (this test binary run again on this
//! one test, with [`CHILD`] set), so that the parent can see the child's
//! stderr: the library must leave it empty.

use crate::common;

use std::path::Path;
use std::process::Command;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use raceway::events::{Event, Events, Note};
use raceway::run::{self, RunOptions};
use raceway::store::parts::Mode;
use raceway::sweep::Sweep;

/// Set in the child: do the runs.
const CHILD: &str = "RACEWAY_EVENTS_TEST_CHILD";

/// What the sink keeps of an event: its kind and its numbers.
#[derive(Clone, Debug, PartialEq)]
enum Heard {
    RunStarted { cases: usize, committed: usize },
    CaseDone { id: usize, ok: bool },
    PartCommitted { cases: usize },
    Stopping,
    CasesEnded { done: usize },
    AssemblyStarted,
    AssemblyFinished { cases: usize },
    RunStopped { committed: usize },
    Resuming { committed: usize },
    Other,
}

/// Records every event; sets `stop` once `stop_after_parts` parts are committed.
struct Recorder {
    heard: Mutex<Vec<Heard>>,
    stop: Arc<AtomicBool>,
    stop_after_parts: Option<usize>,
}

impl Recorder {
    fn new(stop: &Arc<AtomicBool>, stop_after_parts: Option<usize>) -> Arc<Recorder> {
        Arc::new(Recorder {
            heard: Mutex::new(Vec::new()),
            stop: Arc::clone(stop),
            stop_after_parts,
        })
    }

    fn heard(&self) -> Vec<Heard> {
        self.heard.lock().unwrap().clone()
    }
}

impl Events for Recorder {
    fn event(&self, event: &Event<'_>) {
        let heard = match event {
            Event::RunStarted(r) => Heard::RunStarted {
                cases: r.cases_to_run,
                committed: r.already_committed,
            },
            Event::CaseDone {
                case_id, result, ..
            } => Heard::CaseDone {
                id: *case_id,
                ok: result.is_ok(),
            },
            Event::PartCommitted { part, cases, path } => {
                assert!(path.exists(), "{}", path.display());
                if Some(*part) == self.stop_after_parts {
                    self.stop.store(true, Ordering::Relaxed);
                }
                Heard::PartCommitted { cases: *cases }
            }
            Event::Stopping { .. } => Heard::Stopping,
            Event::CasesEnded { done, .. } => Heard::CasesEnded { done: *done },
            Event::AssemblyStarted { .. } => Heard::AssemblyStarted,
            Event::AssemblyFinished { cases, .. } => Heard::AssemblyFinished { cases: *cases },
            Event::RunStopped { committed, .. } => Heard::RunStopped {
                committed: *committed,
            },
            Event::Note(Note::Resuming { committed, .. }) => Heard::Resuming {
                committed: *committed,
            },
            _ => Heard::Other,
        };
        self.heard.lock().unwrap().push(heard);
    }
}

fn options(out: &Path, stop: &Arc<AtomicBool>, sink: Arc<Recorder>) -> RunOptions {
    RunOptions::new(out, common::SWEEP)
        .threads(1)
        .stop(Arc::clone(stop))
        .events(sink)
}

/// An uninterrupted run: one case-done per case, parts of one case each
/// (RACEWAY_PART_CASES=1), then the assembly, in that order.
fn uninterrupted(sweep: &Sweep, out: &Path) {
    let stop = Arc::new(AtomicBool::new(false));
    let sink = Recorder::new(&stop, None);
    let report = run::run(sweep, &options(out, &stop, Arc::clone(&sink))).unwrap();
    assert_eq!((report.total, report.failed), (60, 0));
    assert!(report.interrupted.is_none());
    let heard = sink.heard();
    assert_eq!(
        heard[0],
        Heard::RunStarted {
            cases: 60,
            committed: 0
        }
    );
    let mut done: Vec<usize> = heard
        .iter()
        .filter_map(|h| match h {
            Heard::CaseDone { id, ok: true } => Some(*id),
            _ => None,
        })
        .collect();
    done.sort_unstable();
    assert_eq!(done, (0..60).collect::<Vec<_>>(), "one case-done per case");
    let parts = heard
        .iter()
        .filter(|h| **h == Heard::PartCommitted { cases: 1 })
        .count();
    assert_eq!(parts, 60, "{heard:?}");
    let tail: Vec<&Heard> = heard
        .iter()
        .filter(|h| {
            !matches!(
                h,
                Heard::CaseDone { .. } | Heard::PartCommitted { .. } | Heard::Other
            )
        })
        .collect();
    assert_eq!(
        tail[1..],
        [
            &Heard::CasesEnded { done: 60 },
            &Heard::AssemblyStarted,
            &Heard::AssemblyFinished { cases: 60 }
        ],
        "{heard:?}"
    );
}

/// Stopped from the sink after the first committed part, then resumed
/// with the same options (the flag cleared): the same results.
fn stopped_and_resumed(sweep: &Sweep, out: &Path) {
    let stop = Arc::new(AtomicBool::new(false));
    let sink = Recorder::new(&stop, Some(1));
    let opts = options(out, &stop, Arc::clone(&sink));
    let report = run::run(sweep, &opts).unwrap();
    let committed = report.interrupted.expect("the run is interrupted");
    assert!((1..60).contains(&committed), "{committed} committed");
    let heard = sink.heard();
    assert!(heard.contains(&Heard::Stopping), "{heard:?}");
    assert_eq!(heard.last(), Some(&Heard::RunStopped { committed }));
    assert!(!heard.contains(&Heard::AssemblyStarted), "{heard:?}");

    stop.store(false, Ordering::Relaxed);
    let resumed = Recorder::new(&stop, None);
    let report = run::run(sweep, &opts.clone().events(resumed.clone())).unwrap();
    assert_eq!((report.total, report.failed), (60, 0));
    assert!(report.interrupted.is_none());
    let heard = resumed.heard();
    assert_eq!(heard[0], Heard::Resuming { committed });
    assert_eq!(
        heard[1],
        Heard::RunStarted {
            cases: 60 - committed,
            committed
        }
    );
    let done = heard
        .iter()
        .filter(|h| matches!(h, Heard::CaseDone { .. }))
        .count();
    assert_eq!(done, 60 - committed, "only the rest runs");
    // A finished folder: nothing runs again, and the sink hears why.
    let again = Recorder::new(&stop, None);
    let opts = opts.mode(Mode::Default).events(again.clone());
    assert!(run::run(sweep, &opts).unwrap().interrupted.is_none());
    assert_eq!(again.heard(), [Heard::Other]);
}

#[test]
fn a_run_tells_its_sink_everything_prints_nothing_and_stops_resumably() {
    if std::env::var_os(CHILD).is_some() {
        let dir = tempfile::tempdir().unwrap();
        let sweep = Sweep::parse("k.toml", common::SWEEP).unwrap();
        uninterrupted(&sweep, &dir.path().join("clean"));
        stopped_and_resumed(&sweep, &dir.path().join("stopped"));
        common::assert_same_results(&dir.path().join("clean"), &dir.path().join("stopped"));
        return;
    }
    let out = Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "events::a_run_tells_its_sink_everything_prints_nothing_and_stops_resumably",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(CHILD, "1")
        .env("RACEWAY_PART_CASES", "1")
        .output()
        .unwrap();
    let (stdout, stderr) = (
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr),
    );
    assert!(out.status.success(), "{stdout}\n{stderr}");
    assert!(
        stdout.contains("1 passed"),
        "the child ran the test: {stdout}"
    );
    assert_eq!(stderr, "", "the library wrote to stderr");
}
