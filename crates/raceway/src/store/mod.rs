//! The results folder on disk: everything that writes or reads
//! `results/<name>/`.
//!
//! - [`output`]: the Parquet schemas and streaming writers of `cases`,
//!   `spectra`, `waveforms` and `poincare`; the one case result they take
//!   ([`output::Outcome`]); durable files ([`output::PendingFile`]).
//! - [`parts`]: durable progress while a sweep runs (committed parts under
//!   `parts/`) and the resume session that decides start / resume / refuse;
//!   [`records`]: the records it keeps there (invocations, part checksums);
//!   [`manifest`]: `manifest.json` and the folder's final file names.
//! - [`assemble`]: the final files from the parts (or from shard folders);
//!   [`summary`]: `summary.json`; [`merge`]: shard folders into one.
//! - [`integrity`]: every final file checked against the manifest (its
//!   sweep, its length and checksum) before a reader trusts it.
//! - [`results`]: cases tables read back and checked against the schema
//!   (diff, merge, resume); [`folder`]: a whole folder read back for
//!   analysis ([`read`]).
//! - [`ownership`]: what raceway owns on disk: the output folder claimed
//!   (new, empty, or raceway's), what `--force` removes, which run a
//!   derived output was made from.
//!
//! Imports: [`crate::sweep`] (what a folder holds follows from the sweep),
//! [`crate::events`] (its notes, as data) and [`crate::text`]; never
//! [`crate::run`] or [`crate::analysis`] (nor the command line): the runner hands the store plain data (outcomes, the
//! sweep, the shard) and gets plain data back.

use std::path::Path;

pub mod assemble;
pub mod calibration;
pub mod folder;
pub mod integrity;
pub mod lock;
pub mod manifest;
pub mod merge;
pub mod output;
pub mod ownership;
pub mod parts;
pub mod records;
pub mod results;
pub mod summary;

/// Reads the results folder `dir` back (`cases.parquet` and `summary.json`;
/// the long tables with [`folder::read_spectra`] and its siblings).
pub fn read(dir: &Path) -> crate::error::Result<folder::Results> {
    folder::Results::read(dir)
}

pub use output::Tables;

/// Reads every table of the results folder `dir` as Arrow batches, as
/// written ([`Tables::read`]).
pub fn read_tables(dir: &Path) -> crate::error::Result<Tables> {
    Tables::read(dir)
}
