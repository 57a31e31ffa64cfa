//! `raceway`: batch parameter sweeps of the ball-bearing vibration model.
//!
//! `raceway run [SWEEP.toml]` validates a sweep file, runs its cases in
//! parallel and writes `cases.parquet`, `spectra.parquet` and `summary.json`
//! to `results/<name>/`; with no file it runs the paper's speed sweep, which
//! is compiled in. `raceway plan SWEEP.toml` lists the cases without running.
//! `raceway plot DIR` draws a results folder's figures and `raceway report
//! DIR` writes its self-contained report.html. `raceway calibrate FILE` fits
//! the model's unknowns to a rig's measured features ([`calibrate`]).
//!
//! # The data flow, one folder per stage
//!
//! A sweep file becomes cases ([`sweep`]); cases become results, committed
//! in parts ([`run`]); parts become the tables of a results folder
//! ([`store`]); the tables feed diff, plot and report ([`analysis`]).
//! [`events`] is the observer seam: what a run tells its caller, as data
//! (the library prints nothing, draws nothing and installs no signal
//! handler); [`text`] holds small helpers every stage may use. The command
//! line is the `raceway` binary (`src/main.rs`, `src/cli.rs`, behind the
//! default feature `cli`): a library user builds with
//! `default-features = false` and compiles none of the command line's
//! crates (argument parsing, progress bars, signal handling).
//!
//! Imports run one way, never back: `calibrate, analysis, run → store →
//! sweep → text` (and `calibrate → analysis, store, sweep`, `analysis →
//! store, sweep`; every stage may import the leaf `events`). No file
//! imports a file that imports it back, and no folder a folder that
//! imports it back (`.ci/import-cycles` checks both).
//!
//! # Library entry points
//!
//! - [`sweep::load`] (a file) or [`sweep::Sweep::parse`] (a string): a
//!   validated [`sweep::Sweep`];
//! - [`run::run`] with [`run::RunOptions::new`]: run it into a results
//!   folder (its events to a sink of yours: [`run::RunOptions::events`]);
//! - [`store::read`]: read a results folder back;
//! - [`analysis::diff::diff`]: compare two results folders.
//!
//! ```no_run
//! # fn main() -> anyhow::Result<()> {
//! let (sweep, text) = raceway::sweep::load_with_text("sweeps/doe-example.toml".as_ref())?;
//! let report = raceway::run::run(&sweep, &raceway::run::RunOptions::new("results/doe", text))?;
//! let results = raceway::store::read("results/doe".as_ref())?;
//! assert_eq!(results.len(), report.total);
//! # Ok(())
//! # }
//! ```

pub mod analysis;
pub mod calibrate;
pub mod events;
#[cfg(test)]
mod fuzz_tests;
pub mod run;
pub mod store;
pub mod sweep;
pub mod text;
