//! `raceway merge DIR... --out DIR`: one results folder from the finished
//! folders of a sweep's shards.
//!
//! Checks: every folder is a finished raceway run (a complete manifest)
//! of the same sweep file (sha256) by the same raceway (version and git
//! commit), and the folders together hold every case of the sweep exactly
//! once (missing and duplicated case_ids are named); every input file is
//! verified ([`integrity::verify_folder`]: of this sweep, as its run wrote
//! it or rewritten by another writer) and every parameter is a finite
//! number. The manifest commits the merged folder: a [`ManifestState::Merging`]
//! one is written before the first final file and the complete one, with
//! the files' checksums, after the last. The merged folder is
//! assembled like a single run's (rows in case_id order, values copied), with
//! a summary whose counts and wall time add up the shards'.

use std::path::{Path, PathBuf};
use std::time::SystemTime;

use anyhow::{Context, Result, bail};

use crate::error::{Error, Refusal};
use crate::store::assemble::{self, Assembled, check_coverage};
use crate::store::manifest::{self, Manifest, ManifestState};
use crate::store::output::LongTable;
use crate::store::ownership;
use crate::store::parts::Source;
use crate::store::summary::Summary;
use crate::store::{integrity, results};
use crate::sweep::Sweep;
use crate::sweep::keys::KEYS;

struct Input {
    dir: PathBuf,
    manifest: Manifest,
    summary: Summary,
    source: Source,
}

/// `return Err(`[`Error::Refused`]`)` of the folder `dir` for `reason`,
/// the message `format!`ted.
macro_rules! refuse {
    ($dir:expr, $reason:expr; $($arg:tt)*) => {
        return Err(Error::refused($dir, $reason, format!($($arg)*)))
    };
}

/// `return Err(`[`Error::Damaged`]`)` of the file `path`, the message `format!`ted.
macro_rules! damaged {
    ($path:expr; $($arg:tt)*) => {
        return Err(Error::damaged($path, format!($($arg)*)))
    };
}

/// The manifest of the results folder `dir`, which must have one.
fn read_manifest(dir: &Path) -> Result<Manifest> {
    Manifest::read(dir)?.with_context(|| {
        format!(
            "{} is not a raceway results folder (no {})",
            dir.display(),
            manifest::MANIFEST
        )
    })
}

fn read_input(dir: &Path, sweep: Option<&Sweep>) -> crate::error::Result<Input> {
    let manifest = read_manifest(dir)?;
    if manifest.state == ManifestState::Merging {
        return Err(manifest.unfinished_merge(dir));
    }
    if manifest.state != ManifestState::Complete {
        refuse!(
            dir, Refusal::UnfinishedRun;
            "{} holds an unfinished run ({}): finish it first with `raceway run ... --resume` on that folder",
            dir.display(),
            manifest
                .shard
                .map_or("the whole sweep".into(), |s| format!("shard {s}"))
        );
    }
    // Every file as the shard's run wrote it (or rewritten by another
    // writer), of this sweep.
    integrity::verify_folder(dir, &manifest)?;
    let summary = Summary::read(dir)?;
    let cases_path = dir.join("cases.parquet");
    let cases = results::read_cases(&cases_path)?;
    require_finite_keys(&cases_path, &cases)?;
    if let Some(sha) = cases.file.kv.get("raceway.sweep_sha256")
        && sha != &manifest.sweep_sha256
    {
        damaged!(
            &cases_path;
            "{}: written for sweep sha256 {sha}, but the folder's manifest says {}",
            cases_path.display(),
            manifest.sweep_sha256
        );
    }
    let mut long: [Option<PathBuf>; 3] = [None, None, None];
    for t in LongTable::ALL {
        if sweep.is_none_or(|s| t.enabled(s)) {
            long[t.index()] = Some(dir.join(t.file()));
        }
    }
    Ok(Input {
        dir: dir.to_path_buf(),
        source: Source {
            cases: cases_path,
            long,
            ids: cases.ids,
        },
        manifest,
        summary,
    })
}

/// Refuses a cases table with a parameter that is not a finite number
/// (NaN, ±inf: raceway never writes one, and cases are matched and merged
/// by their parameters), naming the case and the column.
fn require_finite_keys(path: &Path, cases: &results::Cases) -> crate::error::Result<()> {
    for key in KEYS {
        let Some(results::Col::F64(values)) = results::column(&cases.file.batch, key.name) else {
            continue;
        };
        if let Some((row, v)) = values
            .iter()
            .enumerate()
            .find_map(|(row, v)| v.filter(|x| !x.is_finite()).map(|x| (row, x)))
        {
            damaged!(
                path;
                "{}: case {} has {} = {v}: a parameter is always a finite number in a run's \
                 results, so the file was altered; put back the cases.parquet its run wrote, \
                 or run that folder's sweep again",
                path.display(),
                cases.ids.get(row).copied().unwrap_or(-1),
                key.name
            );
        }
    }
    Ok(())
}

/// RACEWAY_FAIL_MERGE_BEFORE_COMMIT=1 (testing only): `merge` fails after
/// writing every final file, before its complete manifest, as a kill there
/// would leave the folder.
fn merge_fault_injection() -> Result<()> {
    if std::env::var_os("RACEWAY_FAIL_MERGE_BEFORE_COMMIT").is_some_and(|v| v == "1") {
        bail!(
            "stopped before the complete manifest was written \
             [injected by RACEWAY_FAIL_MERGE_BEFORE_COMMIT]"
        );
    }
    Ok(())
}

/// What [`merge`] wrote.
#[derive(Debug)]
pub struct Merged {
    /// Shard folders merged.
    pub shards: usize,
    /// The merged folder's files and case counts.
    pub assembled: Assembled,
}

/// Merges the finished shard folders `dirs` into `out` (`force`: replace a
/// finished results folder there).
pub fn merge(dirs: &[PathBuf], out: &Path, force: bool) -> crate::error::Result<Merged> {
    let started_at = SystemTime::now();
    let Some(first) = dirs.first() else {
        return Err(Error::invalid_argument(
            "DIR",
            "no results folders to merge",
        ));
    };
    let first = first.as_path();
    let m0 = read_manifest(first)?;
    let sweep = Sweep::parse(&m0.sweep_file, &m0.sweep_text).map_err(|e| {
        e.in_context(format!(
            "{}: the sweep recorded in its manifest",
            first.display()
        ))
    })?;
    if sweep.sha256() != m0.sweep_sha256 {
        damaged!(
            first.join(manifest::MANIFEST);
            "{}: the manifest's sweep text does not match its sha256",
            first.display()
        );
    }
    let inputs = read_inputs(dirs, &m0, &sweep, out)?;
    // New, empty or a raceway results folder (checked before and under
    // the lock); a folder this created and the merge left empty goes.
    let _claim = ownership::claim(out, &ownership::RESULTS)?;
    let merging = begin_merge(dirs, out, force, &m0, &sweep)?;

    let sources: Vec<Source> = inputs.iter().map(|i| i.source.clone()).collect();
    let all: Vec<usize> = (0..sweep.case_count()).collect();
    let shards: Vec<(&Path, &Summary)> = inputs
        .iter()
        .map(|i| (i.dir.as_path(), &i.summary))
        .collect();
    let assembled = assemble::assemble(&sweep, out, &sources, &all, &|tables| {
        Summary::of_merge(&sweep, started_at, tables, &shards).to_json()
    })?;
    merge_fault_injection()?;
    let mut manifest = merging;
    manifest.state = ManifestState::Complete;
    manifest.merged_from = Vec::new();
    manifest.files = assembled.records.clone();
    manifest.write(out)?;
    Ok(Merged {
        shards: inputs.len(),
        assembled,
    })
}

/// Reads every shard folder of `dirs` (each checked against the first's
/// manifest `m0`: shards of one run) and checks that together they hold
/// every case of `sweep` once, and that `out` is none of them.
fn read_inputs(
    dirs: &[PathBuf],
    m0: &Manifest,
    sweep: &Sweep,
    out: &Path,
) -> crate::error::Result<Vec<Input>> {
    let first = dirs[0].as_path();
    let mut inputs = Vec::new();
    for dir in dirs {
        let input = read_input(dir, Some(sweep))?;
        let diffs = m0.shard_differences(
            &first.display().to_string(),
            &input.manifest,
            &dir.display().to_string(),
        );
        if !diffs.is_empty() {
            refuse!(
                dir, Refusal::CannotMerge;
                "{} and {} are not shards of one run:\n  - {}",
                first.display(),
                dir.display(),
                diffs.join("\n  - ")
            );
        }
        inputs.push(input);
    }
    for i in &inputs {
        if same_dir(&i.dir, out) {
            refuse!(out, Refusal::CannotMerge; "--out {} is one of the folders being merged", out.display());
        }
    }
    let mut have: Vec<i64> = inputs
        .iter()
        .flat_map(|i| i.source.ids.iter().copied())
        .collect();
    have.sort_unstable();
    check_coverage(&have, &(0..sweep.case_count()).collect::<Vec<_>>())?;
    Ok(inputs)
}

/// Marks the claimed folder `out` as this merge's (its [`ManifestState::Merging`]
/// manifest, returned) and removes what raceway wrote there before;
/// refuses a folder with results unless `force`, or unless it holds this
/// same merge, stopped before it finished (done again, no --force).
fn begin_merge(
    dirs: &[PathBuf],
    out: &Path,
    force: bool,
    m0: &Manifest,
    sweep: &Sweep,
) -> crate::error::Result<Manifest> {
    let mut merging = Manifest::new(sweep, &m0.sweep_text, None, sweep.case_count());
    merging.raceway_version = m0.raceway_version.clone();
    merging.git_commit = m0.git_commit.clone();
    merging.state = ManifestState::Merging;
    merging.merged_from = dirs.iter().map(|d| d.display().to_string()).collect();
    let there = Manifest::read(out).ok().flatten();
    let unfinished_same_merge = there
        .as_ref()
        .is_some_and(|m| m.state == ManifestState::Merging && m.differences(&merging).is_empty());
    let existing = there.is_some();
    if existing && !force && !unfinished_same_merge {
        refuse!(
            out, Refusal::EarlierResults;
            "{} already holds results; raceway does not overwrite them: use --force, or another --out",
            out.display()
        );
    }
    // The manifest is the commit: first the folder is marked raceway's and
    // unfinished (replacing a finished run's manifest before anything of
    // it goes), then what raceway wrote there before is removed (derived
    // outputs included; nothing else), then the final files are written,
    // then the complete manifest with their checksums; a merge killed
    // anywhere leaves either no final file or a folder every reader
    // refuses until the same merge is run again.
    merging.write(out)?;
    if force || unfinished_same_merge {
        ownership::remove_raceway_outputs(out)?;
    }
    Ok(merging)
}

fn same_dir(a: &Path, b: &Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => a == b,
    }
}
