//! An in-memory run: a sweep's cases run exactly as [`crate::run::run`]
//! runs them (the same batches, SIMD lanes, threads and reorder window),
//! their rows kept in memory as Arrow batches instead of committed to a
//! results folder. Nothing touches the disk; the caller (the Python
//! package's `raceway.simulate`, an optimiser) gets the tables back.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::Result;

use crate::events::{Event, Events, NoEvents};
use crate::run::{CaseSink, Todo, check_limits, run_cases};
use crate::store::Tables;
use crate::store::output::{Outcome, ResultsWriter};
use crate::store::parts::Source;
use crate::sweep::Sweep;

/// What [`simulate`] was asked to do. Built with [`SimulateOptions::new`]
/// and its setters: `SimulateOptions::new().threads(2).events(sink)`.
#[derive(Clone)]
#[non_exhaustive]
pub struct SimulateOptions {
    /// Worker threads (at least 1 is used).
    pub threads: usize,
    /// Stop when this flag is set (within [`crate::run::STOP_POLL`]): the
    /// cases in flight end early, and the tables hold the cases that
    /// finished ([`Tables::interrupted`]). None: never stopped.
    pub stop: Option<Arc<AtomicBool>>,
    /// Run even when the estimated run time is above [`crate::run::time::MAX_WALL_S`].
    pub allow_long: bool,
    /// Where the run's events go ([`crate::events`]); [`NoEvents`] by
    /// default.
    pub events: Arc<dyn Events>,
}

impl std::fmt::Debug for SimulateOptions {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SimulateOptions")
            .field("threads", &self.threads)
            .field("stop", &self.stop)
            .field("allow_long", &self.allow_long)
            .finish_non_exhaustive()
    }
}

impl Default for SimulateOptions {
    fn default() -> SimulateOptions {
        SimulateOptions::new()
    }
}

impl SimulateOptions {
    /// Every core, no stop flag, no events, the run-time bound kept.
    pub fn new() -> SimulateOptions {
        SimulateOptions {
            threads: crate::run::default_threads(),
            stop: None,
            allow_long: false,
            events: Arc::new(NoEvents),
        }
    }

    /// Worker threads (at least 1 is used).
    pub fn threads(mut self, threads: usize) -> SimulateOptions {
        self.threads = threads;
        self
    }

    /// Stop when `stop` is set ([`SimulateOptions::stop`]).
    pub fn stop(mut self, stop: Arc<AtomicBool>) -> SimulateOptions {
        self.stop = Some(stop);
        self
    }

    /// Run even beyond the run-time bound ([`SimulateOptions::allow_long`]).
    pub fn allow_long(mut self, allow_long: bool) -> SimulateOptions {
        self.allow_long = allow_long;
        self
    }

    /// Send the run's events to `events`.
    pub fn events(mut self, events: Arc<dyn Events>) -> SimulateOptions {
        self.events = events;
        self
    }
}

/// The in-memory [`CaseSink`]: rows appended to a [`ResultsWriter`] that
/// keeps its tables in memory; nothing to commit.
struct InMemory<'a>(ResultsWriter<'a>);

impl CaseSink for InMemory<'_> {
    fn push(&mut self, outcome: &Outcome) -> Result<()> {
        self.0.push(outcome)
    }
    fn tick(&mut self) -> Result<()> {
        Ok(())
    }
    fn commit(&mut self) -> Result<()> {
        Ok(())
    }
    fn committed(&self) -> &[Source] {
        &[]
    }
}

/// Runs every case of `sweep` in memory, as [`crate::run::run`] would into
/// a results folder, and returns the rows the folder's tables would hold
/// (`cases.parquet`'s columns and units; the long tables the sweep's
/// `[output]` asks for), in `case_id` order. A failed case is a row with
/// its status and error, as in a sweep. The memory and run-time bounds of
/// `run` apply (the tables themselves stay in memory: mind waveforms of
/// long sweeps). Events go to [`SimulateOptions::events`]; nothing is
/// printed and nothing is written.
pub fn simulate(sweep: &Sweep, opts: &SimulateOptions) -> crate::error::Result<Tables> {
    let events: &dyn Events = &*opts.events;
    let cases = sweep.case_count();
    let threads = opts.threads.max(1).min(cases.max(1));
    let estimate = check_limits(sweep, threads, cases, None, opts.allow_long)?;
    events.event(&Event::SimulationStarted {
        cases,
        threads,
        estimated_cpu_s: estimate.cpu_s,
        estimated_wall_s: estimate.wall_s,
    });
    let ids: Vec<usize> = (0..cases).collect();
    let todo = Todo {
        ids: &ids,
        committed_before: 0,
        total: cases,
    };
    let stop: Arc<AtomicBool> = opts.stop.clone().unwrap_or_default();
    let mut sink = InMemory(ResultsWriter::in_memory(sweep));
    let written = run_cases(sweep, todo, &mut sink, threads, &stop, events)?;
    let mut tables = sink.0.finish_in_memory()?;
    tables.interrupted = written < cases && stop.load(Ordering::Relaxed);
    Ok(tables)
}
