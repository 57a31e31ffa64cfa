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
//! [`cli`] is the thin command line over all of it; [`text`] holds small
//! helpers every stage may use.
//!
//! Imports run one way, never back: `cli → calibrate, analysis, run → store
//! → sweep → text` (and `calibrate → analysis, store, sweep`, `analysis →
//! store, sweep`). No file imports a file that
//! imports it back, and no folder a folder that imports it back
//! (`.ci/import-cycles` checks both).
//!
//! # Library entry points
//!
//! - [`sweep::load`] (a file) or [`sweep::Sweep::parse`] (a string): a
//!   validated [`sweep::Sweep`];
//! - [`run::run`] with [`run::RunOptions::new`]: run it into a results folder;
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

/// `eprintln!` that never panics: a closed stderr (a log pipe that died,
/// `raceway run … 2>&1 | head`) must not stop a run or lose its results.
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($arg)*);
    }};
}

pub mod analysis;
pub mod calibrate;
pub mod cli;
pub mod error;
#[cfg(test)]
mod fuzz_tests;
pub mod run;
pub mod store;
pub mod sweep;
pub mod text;

pub use error::{Error, Result};
