//! `raceway`: batch parameter sweeps of the ball-bearing vibration model.
//!
//! `raceway run [SWEEP.toml]` validates a sweep file, runs its cases in
//! parallel and writes `cases.parquet`, `spectra.parquet` and `summary.json`
//! to `results/<name>/`; with no file it runs the paper's speed sweep, which
//! is compiled in. `raceway plan SWEEP.toml` lists the cases without running.
//! `raceway plot DIR` draws a results folder's figures and `raceway report
//! DIR` writes its self-contained report.html.

pub mod analysis;
pub mod cli;
#[cfg(test)]
mod fuzz_tests;
pub mod run;
pub mod store;
pub mod sweep;
pub mod text;
