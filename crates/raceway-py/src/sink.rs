//! The events sink of a run from Python: progress to a Python callback,
//! Ctrl-C (a pending `KeyboardInterrupt`) to the run's stop flag.
//!
//! The run calls the sink from its writer, which is the thread that called
//! the library: the Python thread that called `raceway.run`, with the GIL
//! released. Per event the sink takes the GIL briefly, asks Python whether
//! a signal is pending (`PyErr_CheckSignals`, which runs the Python signal
//! handlers: the default SIGINT handler raises `KeyboardInterrupt`), and on
//! an exception sets the stop flag and keeps the exception: the run then
//! stops as the command line does on Ctrl-C (finished cases committed,
//! resumable) and the caller raises the exception once `run` returns. The
//! run sends `Event::Waiting` every `raceway::run::STOP_POLL` while no case
//! finishes, so a signal is seen within about 50 ms.

use std::sync::Arc;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};

use pyo3::prelude::*;
use pyo3::types::PyDict;
use raceway::events::{Event, Events, Note};

/// Forwards a run's progress to a Python callback and Python's pending
/// signals to the run's stop flag.
pub struct PySink {
    /// `callback(kind: str, info: dict)`, or None (no progress shown).
    callback: Option<Py<PyAny>>,
    /// The run's stop flag.
    stop: Arc<AtomicBool>,
    /// The first exception seen (a `KeyboardInterrupt`, or the callback's).
    error: Mutex<Option<PyErr>>,
}

impl std::fmt::Debug for PySink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PySink")
            .field("stop", &self.stop)
            .finish_non_exhaustive()
    }
}

impl PySink {
    /// A sink calling `callback` (None: none) and setting `stop`.
    pub fn new(callback: Option<Py<PyAny>>, stop: Arc<AtomicBool>) -> PySink {
        PySink {
            callback,
            stop,
            error: Mutex::new(None),
        }
    }

    /// The exception that stopped the run, taken (None: none did).
    pub fn take_error(&self) -> Option<PyErr> {
        self.error.lock().unwrap_or_else(|e| e.into_inner()).take()
    }

    /// Keeps `e` (the first one only) and stops the run.
    fn fail(&self, e: PyErr) {
        let mut slot = self.error.lock().unwrap_or_else(|e| e.into_inner());
        if slot.is_none() {
            *slot = Some(e);
        }
        self.stop.store(true, Ordering::SeqCst);
    }

    /// Calls the callback with `kind` and the `info` pairs.
    fn forward(&self, py: Python<'_>, kind: &str, info: &[(&str, Info<'_>)]) -> PyResult<()> {
        let Some(callback) = &self.callback else {
            return Ok(());
        };
        let dict = PyDict::new(py);
        for (key, value) in info {
            match value {
                Info::Count(n) => dict.set_item(*key, n)?,
                Info::Seconds(s) => dict.set_item(*key, s)?,
                Info::Text(t) => dict.set_item(*key, t)?,
            }
        }
        callback.call1(py, (kind, dict))?;
        Ok(())
    }
}

/// A value of a progress event's info.
enum Info<'a> {
    /// A count.
    Count(usize),
    /// A time, s.
    Seconds(f64),
    /// A text.
    Text(std::borrow::Cow<'a, str>),
}

/// The progress callback's (kind, info) of `event`, None for an event it is
/// not told.
fn describe<'a>(event: &'a Event<'_>) -> Option<(&'static str, Vec<(&'static str, Info<'a>)>)> {
    use Info::{Count, Seconds, Text};
    let counts = |done: usize, failed: usize, total: usize| {
        vec![
            ("done", Count(done)),
            ("failed", Count(failed)),
            ("total", Count(total)),
        ]
    };
    Some(match event {
        Event::RunStarted(s) => (
            "started",
            vec![
                ("total", Count(s.cases_to_run)),
                ("already_committed", Count(s.already_committed)),
                ("threads", Count(s.threads)),
                ("estimated_wall_s", Seconds(s.estimated_wall_s)),
                ("out_dir", Text(s.out_dir.to_string_lossy())),
            ],
        ),
        Event::SimulationStarted {
            cases,
            threads,
            estimated_wall_s,
            ..
        } => (
            "started",
            vec![
                ("total", Count(*cases)),
                ("already_committed", Count(0)),
                ("threads", Count(*threads)),
                ("estimated_wall_s", Seconds(*estimated_wall_s)),
            ],
        ),
        Event::CaseDone {
            done,
            failed,
            total,
            ..
        } => ("case", counts(*done, *failed, *total)),
        Event::Waiting {
            done,
            failed,
            total,
        } => ("waiting", counts(*done, *failed, *total)),
        Event::CasesEnded { done, failed } => ("ended", counts(*done, *failed, *done)),
        Event::RunStopped {
            committed, total, ..
        } => (
            "stopped",
            vec![("committed", Count(*committed)), ("total", Count(*total))],
        ),
        Event::Note(Note::AlreadyFinished { dir, cases }) => (
            "note",
            vec![(
                "message",
                Text(
                    format!(
                        "{} already holds this finished run ({cases} cases): nothing to run",
                        dir.display()
                    )
                    .into(),
                ),
            )],
        ),
        Event::Note(Note::Resuming {
            dir,
            committed,
            total,
        }) => (
            "note",
            vec![(
                "message",
                Text(
                    format!(
                        "resuming {}: {committed} of {total} cases committed",
                        dir.display()
                    )
                    .into(),
                ),
            )],
        ),
        Event::EvaluationDone { best_objective } => (
            "evaluation",
            vec![("best_objective", Seconds(*best_objective))],
        ),
        Event::CalibrationStarted { budget } => {
            ("calibration_started", vec![("total", Count(*budget))])
        }
        _ => return None,
    })
}

impl Events for PySink {
    fn event(&self, event: &Event<'_>) {
        if self.stop.load(Ordering::SeqCst) && self.callback.is_none() {
            return;
        }
        Python::attach(|py| {
            if !self.stop.load(Ordering::SeqCst)
                && let Err(e) = py.check_signals()
            {
                self.fail(e);
            }
            if let Some((kind, info)) = describe(event)
                && let Err(e) = self.forward(py, kind, &info)
            {
                self.fail(e);
            }
        });
    }
}
