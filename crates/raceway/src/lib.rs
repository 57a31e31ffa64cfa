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
//! - [`store::read`]: read a results folder back ([`store::read_tables`]:
//!   its tables as Arrow batches);
//! - [`run::simulate`]: run a sweep's cases in memory, the rows a run
//!   would write returned as Arrow batches, nothing on disk;
//! - [`analysis::diff::diff`]: compare two results folders.
//!
//! Every entry point returns [`Result`]: a failure is an [`Error`] whose
//! variant says what went wrong, with its data (the file's problems and
//! places, the folder and the pid holding it, …).
//!
//! ```
//! # fn main() -> raceway::Result<()> {
//! use raceway::analysis::diff::{self, Tolerances};
//! use raceway::run::{self, RunOptions};
//!
//! // Two short cases (a tenth of a second of vibration each).
//! let text = "name = \"doc\"\n[model]\nspeed_rpm = 600\n[grid]\nload_n = [800, 1000]\n\
//!             [solver]\nmethod = \"rk4\"\nstep_s = 5e-6\nsettle_s = 0.01\nrecord_s = 0.05\n\
//!             sample_rate_hz = 5000\noversample = 4\n";
//! let sweep = raceway::sweep::Sweep::parse("doc.toml", text)?;
//! assert_eq!(sweep.case_count(), 2);
//!
//! let tmp = tempfile::tempdir().unwrap();
//! let out = tmp.path().join("doc");
//! let report = run::run(&sweep, &RunOptions::new(&out, text))?;
//! assert_eq!((report.total, report.failed), (2, 0));
//!
//! let results = raceway::store::read(&out)?;
//! assert_eq!(results.ids, [0, 1]);
//!
//! let tol = Tolerances::new(diff::DEFAULT_RTOL, diff::DEFAULT_ATOL, &[])?;
//! assert!(diff::diff(&out, &out, tol, &[])?.same());
//!
//! // A sweep file with a typo: the problem, placed, as data.
//! match raceway::sweep::Sweep::parse("typo.toml", "name = \"t\"\n[model]\nspeed_rp = 600\n") {
//!     Err(raceway::Error::InvalidFile(e)) => assert_eq!(e.problems[0].at.map(|(line, _)| line), Some(3)),
//!     other => panic!("{other:?}"),
//! }
//! # Ok(())
//! # }
//! ```
//!
//! A sweep file on disk ([`sweep::load_with_text`]) that is a Saltelli
//! design, run and analysed for its Sobol indices
//! ([`analysis::sensitivity::analyse`]):
//!
//! ```
//! # fn main() -> raceway::Result<()> {
//! use raceway::analysis::sensitivity;
//! use raceway::run::{self, RunOptions};
//!
//! let tmp = tempfile::tempdir().unwrap();
//! let file = tmp.path().join("sa.toml");
//! std::fs::write(
//!     &file,
//!     "name = \"sa\"\n[model]\ndefect_amplitude_um = 10\n\
//!      [sample]\nmethod = \"saltelli\"\nn = 8\n\
//!      speed_rpm = { min = 600, max = 1200 }\nload_n = { min = 500, max = 1500 }\n\
//!      [solver]\nmethod = \"rk4\"\nstep_s = 5e-6\nsettle_s = 0.01\nrecord_s = 0.05\n\
//!      sample_rate_hz = 5000\noversample = 4\n",
//! )
//! .unwrap();
//! let (sweep, text) = raceway::sweep::load_with_text(&file)?;
//! assert_eq!(sweep.case_count(), 8 * (2 + 2), "N (k + 2) cases");
//!
//! let out = tmp.path().join("sa");
//! run::run(&sweep, &RunOptions::new(&out, text).threads(2))?;
//! let (indices, _) = sensitivity::analyse(&sensitivity::Options {
//!     dir: out,
//!     features: vec!["bpfo_peak_amp_ms2".into()],
//!     bootstrap: 0,
//!     seed: 1,
//! })?;
//! assert_eq!(indices.parameters, ["speed_rpm", "load_n"]);
//! assert_eq!(indices.features[0].feature, "bpfo_peak_amp_ms2");
//! # Ok(())
//! # }
//! ```

#![warn(missing_docs)]

pub mod analysis;
pub mod calibrate;
pub mod error;
pub mod events;
#[cfg(test)]
mod fuzz_tests;
pub mod run;
pub mod store;
pub mod sweep;
pub mod text;

pub use error::{Error, Result};
