//! Integrity of a finished results folder: every final file checked
//! against the folder's `manifest.json` before a reader trusts it.
//!
//! Two checks, both for every reader (`plot`, `report`, `diff`,
//! `sensitivity`, `merge`'s inputs, and `run` on a finished folder):
//!
//! - **The sweep**: each Parquet file carries the sweep's sha256 in its
//!   key-value metadata (`raceway.sweep_sha256`); one that names another
//!   sweep than the manifest is refused, whoever rewrote it (a `spectra.parquet`
//!   copied from another run would otherwise be read as this run's).
//! - **The bytes**: the manifest records each final file's length and
//!   xxh3-128 ([`Manifest::files`], written when the run's or the merge's
//!   assembly writes the files). A file that no longer matches is damage
//!   (named, refused, with the fix) when raceway still is its writer (the
//!   Parquet footer's `created_by`, [`created_by`]); a file another writer
//!   rewrote on purpose (pyarrow, polars, pandas, DuckDB: their own
//!   `created_by`) is read as a rewritten copy, with a note
//!   ([`Note::FileRewritten`]).
//!   `summary.json` has no writer of its own: a changed one is damage.
//!
//! Folders written before the checksums (a manifest without `files`) get
//! the sweep check only; a folder without a manifest (e.g. the committed
//! golden copy) is read as it is.
//!
//! Each file is verified once per process (keyed by its path, length and
//! modification time), so a reader that opens a folder's tables one by one
//! hashes each file once. So its notes are the process's too: a reader
//! (`store::read`, `diff`, `merge`, …) sends them to the process's sink
//! ([`crate::events::set_process_sink`]; none: they are dropped); a run
//! sends them to its own sink (`verify_folder_noting`).

use std::collections::{BTreeMap, HashSet};
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::SystemTime;

use anyhow::Result;

/// `return Err(`[`crate::error::Error::Damaged`]`)` of the file `path`, the message `format!`ted.
macro_rules! damaged {
    ($path:expr; $($arg:tt)*) => {
        return Err(crate::error::Error::damaged($path, format!($($arg)*)))
    };
}

use crate::events::{Event, Events, Note, ProcessSink};
pub use crate::store::manifest::FileRecord;
use crate::store::manifest::{FINAL_FILES, Manifest};
pub use crate::store::output::{CREATED_BY_PREFIX, created_by};
use crate::store::results;

/// "1 234 567": a byte count as people read it.
fn grouped(n: u64) -> String {
    let digits = n.to_string();
    let mut out = String::new();
    for (i, c) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i).is_multiple_of(3) {
            out.push(' ');
        }
        out.push(c);
    }
    out
}

/// What a Parquet file's footer says of its writer and sweep.
struct Footer {
    created_by: Option<String>,
    sweep_sha256: Option<String>,
    sweep_name: Option<String>,
}

/// The footer of the Parquet file at `path` (None when it does not read).
fn footer(path: &Path) -> Option<Footer> {
    use parquet::file::reader::{FileReader, SerializedFileReader};
    let read = || -> Result<Footer> {
        let f = File::open(path)?;
        let reader = SerializedFileReader::new(f)?;
        let meta = reader.metadata().file_metadata();
        let kv = |key: &str| {
            meta.key_value_metadata()
                .and_then(|kvs| kvs.iter().find(|kv| kv.key == key))
                .and_then(|kv| kv.value.clone())
        };
        Ok(Footer {
            created_by: meta.created_by().map(str::to_string),
            sweep_sha256: kv("raceway.sweep_sha256"),
            sweep_name: kv("raceway.sweep_name"),
        })
    };
    results::guard_reader(path, read).ok()
}

/// Files verified in this process: (path, length, modification time).
static VERIFIED: Mutex<Option<HashSet<(PathBuf, u64, SystemTime)>>> = Mutex::new(None);

fn verified_key(path: &Path) -> Option<(PathBuf, u64, SystemTime)> {
    let meta = std::fs::metadata(path).ok()?;
    Some((path.to_path_buf(), meta.len(), meta.modified().ok()?))
}

fn already_verified(key: &Option<(PathBuf, u64, SystemTime)>) -> bool {
    let Some(key) = key else { return false };
    VERIFIED
        .lock()
        .map(|set| set.as_ref().is_some_and(|s| s.contains(key)))
        .unwrap_or(false)
}

fn remember_verified(key: Option<(PathBuf, u64, SystemTime)>) {
    if let (Some(key), Ok(mut set)) = (key, VERIFIED.lock()) {
        set.get_or_insert_with(HashSet::new).insert(key);
    }
}

/// The records of the final files present in `dir` (after an assembly
/// wrote them), for [`Manifest::files`].
pub fn record_final_files(dir: &Path) -> Result<BTreeMap<String, FileRecord>> {
    let mut files = BTreeMap::new();
    for name in FINAL_FILES {
        let path = dir.join(name);
        if path.exists() {
            files.insert(name.to_string(), FileRecord::of(&path)?);
        }
    }
    Ok(files)
}

/// Checks the results folder `dir` for a reader: a folder without a
/// manifest is read as it is; an unfinished one (a run or a merge) is
/// refused with the fix ([`Manifest::require_complete`]); a finished one
/// has every final file verified ([`verify_folder`]).
pub fn check_folder(dir: &Path) -> crate::error::Result<()> {
    Manifest::require_complete(dir)?;
    match Manifest::read(dir) {
        Ok(Some(m)) => verify_folder(dir, &m),
        _ => Ok(()),
    }
}

/// Verifies every final file of the finished folder `dir` against its
/// manifest `m`: each file the manifest lists is there; each Parquet file
/// present names `m`'s sweep (when it names one); each listed file has its
/// recorded length and xxh3-128, or else was rewritten by another writer
/// (a note to the process's sink, [`crate::events::set_process_sink`]).
/// Errors name the file and the fix.
pub fn verify_folder(dir: &Path, m: &Manifest) -> crate::error::Result<()> {
    verify_folder_noting(dir, m, &ProcessSink)
}

/// [`verify_folder`], its notes sent to `events`.
pub(crate) fn verify_folder_noting(
    dir: &Path,
    m: &Manifest,
    events: &dyn Events,
) -> crate::error::Result<()> {
    let fix = "restore it from a copy, or run the sweep again into this folder with --force";
    if !m.files.is_empty() {
        for name in m.files.keys() {
            let path = dir.join(name);
            if !path.exists() {
                damaged!(
                    &path;
                    "{} is missing: the run wrote it ({} bytes), its manifest lists it: {fix}",
                    path.display(),
                    grouped(m.files[name].bytes)
                );
            }
        }
    } else if !dir.join("cases.parquet").exists() {
        damaged!(
            dir.join("cases.parquet");
            "{} is missing: every finished run writes it: {fix}",
            dir.join("cases.parquet").display()
        );
    }
    for name in FINAL_FILES {
        let path = dir.join(name);
        if !path.exists() {
            continue;
        }
        let key = verified_key(&path);
        if already_verified(&key) {
            continue;
        }
        verify_file(&path, name, m, fix, events)?;
        remember_verified(key);
    }
    Ok(())
}

/// [`verify_folder`] of one final file `name` at `path`.
fn verify_file(
    path: &Path,
    name: &str,
    m: &Manifest,
    fix: &str,
    events: &dyn Events,
) -> crate::error::Result<()> {
    let is_parquet = name.ends_with(".parquet");
    let footer = if is_parquet { footer(path) } else { None };
    if let Some(Footer {
        sweep_sha256: Some(sha),
        sweep_name,
        ..
    }) = &footer
        && sha != &m.sweep_sha256
    {
        damaged!(
            path;
            "{} belongs to another sweep ({}, sha256 {}) than its folder's (sweep {}, sha256 {}): \
             it is not these results' file; put back the file this run wrote, or run the sweep \
             again into this folder with --force",
            path.display(),
            sweep_name.as_deref().unwrap_or("?"),
            short(sha),
            m.sweep_name,
            short(&m.sweep_sha256)
        );
    }
    if m.files.is_empty() {
        return Ok(()); // written before the checksums: the sweep check only
    }
    let Some(recorded) = m.files.get(name) else {
        damaged!(
            path;
            "{} is not one of the run's files (its manifest lists {}): it was added since the \
             run; remove it, or run the sweep again into this folder with --force",
            path.display(),
            m.files.keys().cloned().collect::<Vec<_>>().join(", ")
        );
    };
    let now = FileRecord::of(path)?;
    if &now == recorded {
        return Ok(());
    }
    if let Some(Footer {
        created_by: Some(writer),
        ..
    }) = &footer
        && !writer.starts_with(CREATED_BY_PREFIX)
    {
        events.event(&Event::Note(Note::FileRewritten { path, writer }));
        return Ok(());
    }
    damaged!(
        path;
        "{} changed after the run (xxh3 recorded {}, now {}; {} bytes recorded, {} now): it is \
         damaged; {fix}",
        path.display(),
        short(&recorded.xxh3_128),
        short(&now.xxh3_128),
        grouped(recorded.bytes),
        grouped(now.bytes)
    );
}

fn short(s: &str) -> &str {
    &s[..s.len().min(12)]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_record_is_the_length_and_the_xxh3_128_of_the_bytes() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("x.bin");
        // More than one read block, so the streaming hash is exercised.
        let bytes: Vec<u8> = (0..(3 << 20) + 17).map(|i: u32| (i * 7) as u8).collect();
        std::fs::write(&path, &bytes).unwrap();
        let r = FileRecord::of(&path).unwrap();
        assert_eq!(r.bytes, bytes.len() as u64);
        assert_eq!(
            r.xxh3_128,
            format!("{:032x}", twox_hash::XxHash3_128::oneshot(&bytes))
        );
        let mut flipped = bytes.clone();
        flipped[1 << 20] ^= 1;
        std::fs::write(&path, &flipped).unwrap();
        assert_ne!(FileRecord::of(&path).unwrap(), r);
    }

    #[test]
    fn byte_counts_are_grouped_in_thousands() {
        assert_eq!(grouped(0), "0");
        assert_eq!(grouped(999), "999");
        assert_eq!(grouped(1234), "1 234");
        assert_eq!(grouped(1_234_567), "1 234 567");
    }

    #[test]
    fn raceway_names_itself_the_writer() {
        assert!(created_by().starts_with(CREATED_BY_PREFIX));
        assert!(created_by().contains("parquet-rs"), "{}", created_by());
    }
}
