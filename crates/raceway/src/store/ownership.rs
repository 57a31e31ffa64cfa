//! What raceway owns on disk, so that it never touches a file it did not
//! write.
//!
//! - Every writing command claims its output folder with [`claim`] before
//!   it creates anything: the folder must be new, empty (raceway's own
//!   debris, [`LOCK_FILE`] and `.*.partial` temporaries, counts as empty),
//!   or carry the marker of a folder of its kind that raceway wrote (a
//!   results folder's `manifest.json`, a plots folder's `plots.json`, …:
//!   [`FolderKind`]). Any other folder is refused naming what is in it,
//!   `--force` included. The check runs before the lock is taken (a refused
//!   folder is not even given a `.raceway.lock`) and again under it.
//! - A command that fails before it wrote anything leaves no folder behind:
//!   a [`Claim`] dropped removes the folders it created if they hold nothing
//!   (but its lock, which goes first).
//! - `--force` removes only what raceway wrote ([`remove_raceway_outputs`]):
//!   the final files, the manifest, `parts/`, `set-aside/`, a raceway
//!   `report.html`, `sensitivity.json`/`.parquet`, and in `plots/` the
//!   figures its record ([`PlotsRecord`]) names; never a file beside them.
//! - Derived outputs say which run they were made from (the manifest's
//!   `run_id`, [`new_run_id`]): `plots/plots.json`, report.html's
//!   [`REPORT_RUN_META`], sensitivity.json's `run_id`, a calibration's
//!   [`CalibrationSet`].

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use crate::error::{Error, NotOwned, Refusal};
use serde::{Deserialize, Serialize};

use crate::store::lock::{FolderLock, LOCK_FILE};
use crate::store::manifest::{FINAL_FILES, Manifest};
use crate::store::output::{self, PendingFile, TEMP_SUFFIX, remove_if_exists};

/// Entries named in a refusal before "and N more".
const LISTED_ENTRIES: usize = 4;

/// A kind of folder raceway writes, and how to tell one it wrote.
#[derive(Clone, Copy, Debug)]
pub struct FolderKind {
    /// What the folder is, in a message: "a raceway results folder".
    pub what: &'static str,
    /// Whether `dir` (which exists and holds more than raceway's debris)
    /// carries this kind's marker.
    pub is_ours: fn(&Path) -> bool,
}

/// A results folder of `run` or `merge`: its `manifest.json` reads as
/// raceway's.
pub const RESULTS: FolderKind = FolderKind {
    what: "a raceway results folder",
    is_ours: is_results_folder,
};

/// A figures folder of `plot` (and `sensitivity`'s charts): its
/// [`PLOTS_RECORD`] reads, or it is the `plots/` of a results folder (as
/// raceway before the record wrote it).
pub const PLOTS: FolderKind = FolderKind {
    what: "a raceway plots folder",
    is_ours: is_plots_folder,
};

/// Whether `dir` holds a raceway results folder's manifest.
pub fn is_results_folder(dir: &Path) -> bool {
    matches!(Manifest::read(dir), Ok(Some(_)))
}

fn is_plots_folder(dir: &Path) -> bool {
    if matches!(PlotsRecord::read(dir), Ok(Some(_))) {
        return true;
    }
    dir.file_name().is_some_and(|n| n == PLOTS_DIR)
        && dir
            .parent()
            .map(|p| {
                if p.as_os_str().is_empty() {
                    Path::new(".")
                } else {
                    p
                }
            })
            .is_some_and(is_results_folder)
}

pub use crate::store::manifest::new_run_id;

/// Whether `name` is raceway's own debris in a folder: its lock file or a
/// temporary of [`PendingFile`].
fn is_debris(name: &str) -> bool {
    name == LOCK_FILE || (name.starts_with('.') && name.ends_with(TEMP_SUFFIX))
}

/// The entries of `dir` that are not raceway's debris, sorted, folders
/// with a trailing `/`.
fn entries(dir: &Path) -> crate::error::Result<Vec<String>> {
    let mut names = Vec::new();
    let unlisted = |e| Error::io("listing", dir, e);
    for e in std::fs::read_dir(dir).map_err(unlisted)? {
        let e = e.map_err(unlisted)?;
        let name = e.file_name().to_string_lossy().into_owned();
        if is_debris(&name) {
            continue;
        }
        let folder = e.file_type().is_ok_and(|t| t.is_dir());
        names.push(if folder { format!("{name}/") } else { name });
    }
    names.sort();
    Ok(names)
}

/// "parts/, notes.txt and 3 more".
fn listing(names: &[String]) -> String {
    let shown = names.len().min(LISTED_ENTRIES);
    let mut s = names[..shown].join(", ");
    if names.len() > shown {
        s.push_str(&format!(" and {} more", names.len() - shown));
    }
    s
}

/// Refuses `dir` unless raceway may write into it as a `kind` folder: it
/// does not exist, holds nothing but raceway's debris, or carries the
/// kind's marker. Touches nothing.
pub fn check(dir: &Path, kind: &FolderKind) -> crate::error::Result<()> {
    let meta = match std::fs::metadata(dir) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(Error::io("reading", dir, e)),
        Ok(m) => m,
    };
    let refuse = |refusal| Error::NotOwned {
        path: dir.to_path_buf(),
        refusal,
    };
    if !meta.is_dir() {
        return Err(refuse(NotOwned::NotAFolder));
    }
    let names = entries(dir)?;
    if names.is_empty() || (kind.is_ours)(dir) {
        return Ok(());
    }
    Err(refuse(NotOwned::NotEmpty {
        kind: kind.what,
        entries: listing(&names),
    }))
}

/// An output folder claimed by a writing command: checked, created if it
/// was not there, locked. Dropped, it releases the lock and removes the
/// folders it created if they are still empty (a command that failed before
/// writing anything leaves nothing).
#[derive(Debug)]
pub struct Claim {
    dir: PathBuf,
    /// The folders this claim created, deepest first.
    created: Vec<PathBuf>,
    lock: Option<FolderLock>,
}

impl Claim {
    /// The claimed folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Whether this claim created the folder.
    pub fn created(&self) -> bool {
        !self.created.is_empty()
    }
}

impl Drop for Claim {
    fn drop(&mut self) {
        drop(self.lock.take());
        // `remove_dir` removes only an empty folder: one a command wrote
        // into (or anyone else did) stays.
        for d in &self.created {
            if std::fs::remove_dir(d).is_err() {
                break;
            }
        }
    }
}

/// Claims `dir` for a writing command of `kind`: [`check`], create it (and
/// its missing parents), take its [`FolderLock`], [`check`] again under the
/// lock (another process may have written it in between), remove a killed
/// process's temporaries.
pub fn claim(dir: &Path, kind: &FolderKind) -> crate::error::Result<Claim> {
    check(dir, kind)?;
    let mut created = Vec::new();
    let mut up = Some(dir);
    while let Some(d) = up.filter(|d| !d.as_os_str().is_empty() && !d.exists()) {
        created.push(d.to_path_buf());
        up = d.parent();
    }
    std::fs::create_dir_all(dir).map_err(|e| Error::io("creating", dir, e))?;
    let mut claim = Claim {
        dir: dir.to_path_buf(),
        created,
        lock: None,
    };
    claim.lock = Some(FolderLock::acquire(dir)?);
    check(dir, kind)?;
    output::remove_stale_temporaries(dir)?;
    Ok(claim)
}

/// The folder of a running run's committed parts (`store::parts`).
pub const PARTS_DIR: &str = "parts";
/// Where bad committed parts are moved on resume (`store::parts`).
pub const SET_ASIDE_DIR: &str = "set-aside";
/// The figures folder's name in a results folder.
pub const PLOTS_DIR: &str = "plots";
/// The record of the figures raceway wrote in a plots folder.
pub const PLOTS_RECORD: &str = "plots.json";
/// `report.html`'s marker: `<meta name="raceway-run" content="RUN_ID">`.
pub const REPORT_RUN_META: &str = "raceway-run";
/// The derived files of a results folder other than plots and report.
const DERIVED_FILES: [&str; 2] = ["sensitivity.json", "sensitivity.parquet"];
/// The report's default name in a results folder.
pub const REPORT_FILE: &str = "report.html";

/// `plots/plots.json`: which run the figures in the folder were made from
/// and which files raceway wrote there (`plot`'s and `sensitivity`'s).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PlotsRecord {
    /// The run the figures are of (the results folder's manifest
    /// `run_id`; None for a folder of raceway before run ids).
    pub run_id: Option<String>,
    /// The figures' file names, in the order written.
    pub files: Vec<String>,
}

impl PlotsRecord {
    /// Reads `dir/plots.json` (None when absent).
    pub fn read(dir: &Path) -> Result<Option<PlotsRecord>> {
        crate::store::output::read_json_if_exists(&dir.join(PLOTS_RECORD), "plots record")
    }

    /// The record to add the figures of run `run_id` to in `dir`: the
    /// folder's own if it is of that run; else a new one, after the
    /// figures of the other run (those its record names) are removed.
    /// Returns the record and the files removed.
    pub fn open(dir: &Path, run_id: Option<&str>) -> Result<(PlotsRecord, Vec<String>)> {
        let old = PlotsRecord::read(dir).ok().flatten();
        match old {
            Some(r) if r.run_id.as_deref() == run_id => Ok((r, Vec::new())),
            Some(r) => {
                let mut removed = Vec::new();
                for f in &r.files {
                    let p = dir.join(f);
                    if own_name(f) && p.is_file() {
                        remove_if_exists(&p)?;
                        removed.push(f.clone());
                    }
                }
                let fresh = PlotsRecord {
                    run_id: run_id.map(String::from),
                    files: Vec::new(),
                };
                fresh.write(dir)?;
                Ok((fresh, removed))
            }
            None => Ok((
                PlotsRecord {
                    run_id: run_id.map(String::from),
                    files: Vec::new(),
                },
                Vec::new(),
            )),
        }
    }

    /// Records figure `name` (before it is written: a kill between the two
    /// leaves a name with no file, never a figure nobody knows of).
    pub fn add(&mut self, dir: &Path, name: &str) -> Result<()> {
        if !self.files.iter().any(|f| f == name) {
            self.files.push(name.to_string());
            self.write(dir)?;
        }
        Ok(())
    }

    /// Writes `dir/plots.json` (atomically; not fsync'd: the figures are
    /// not either).
    pub fn write(&self, dir: &Path) -> Result<()> {
        let (pending, mut f) = PendingFile::create(dir, PLOTS_RECORD)?;
        output::write_json(&mut f, self, output::JsonLayout::Pretty)
            .with_context(|| format!("writing {}", dir.join(PLOTS_RECORD).display()))?;
        drop(f);
        pending.commit()?;
        Ok(())
    }
}

/// A plain file name (no folder part): what a record may name.
fn own_name(name: &str) -> bool {
    !name.is_empty() && !name.contains('/') && name != "." && name != ".."
}

/// Whether a figure's file name is one raceway gives (for a plots folder
/// of raceway before the record: `case-N-spectrum.png`, `sweep-*.svg`,
/// `bifurcation.png`, `sensitivity-*.png`, …).
fn raceway_figure_name(name: &str) -> bool {
    let Some(stem) = name
        .strip_suffix(".png")
        .or_else(|| name.strip_suffix(".svg"))
    else {
        return false;
    };
    if stem == "bifurcation" || stem.starts_with("sweep-") || stem.starts_with("sensitivity-") {
        return true;
    }
    stem.strip_prefix("case-")
        .and_then(|rest| rest.split_once('-'))
        .is_some_and(|(id, what)| {
            !id.is_empty()
                && id.bytes().all(|b| b.is_ascii_digit())
                && matches!(what, "spectrum" | "envelope" | "waveform")
        })
}

/// Whether the file at `path` is a report raceway wrote: it carries
/// [`REPORT_RUN_META`] (or, `legacy`, the title raceway's reports had
/// before the marker).
pub fn is_raceway_report(path: &Path, legacy: bool) -> bool {
    use std::io::Read;
    let mut head = Vec::new();
    let read = std::fs::File::open(path).and_then(|f| f.take(4096).read_to_end(&mut head));
    if read.is_err() {
        return false;
    }
    let head = String::from_utf8_lossy(&head);
    head.starts_with("<!DOCTYPE html>")
        && (head.contains(&format!("<meta name=\"{REPORT_RUN_META}\""))
            || (legacy
                && (head.contains("<title>raceway report: ")
                    || head.contains("<title>raceway calibration: "))))
}

/// Removes the figures raceway wrote in `plots` (those its record names,
/// or for a folder without a record those named as raceway names them),
/// the record, and the folder if that leaves it empty. Returns how many
/// files went.
fn remove_figures(plots: &Path) -> Result<usize> {
    if !plots.is_dir() {
        return Ok(0);
    }
    let mut removed = 0;
    let named: Vec<String> = match PlotsRecord::read(plots) {
        Ok(Some(r)) => r.files.into_iter().filter(|f| own_name(f)).collect(),
        _ => entries(plots)?
            .into_iter()
            .filter(|n| raceway_figure_name(n))
            .collect(),
    };
    for f in named.iter().map(String::as_str).chain([PLOTS_RECORD]) {
        let p = plots.join(f);
        if p.is_file() {
            remove_if_exists(&p)?;
            removed += 1;
        }
    }
    output::remove_stale_temporaries(plots)?;
    // Only when empty: a user's file keeps the folder.
    let _ = std::fs::remove_dir(plots);
    Ok(removed)
}

/// `--force`: removes from the results folder `dir` everything raceway
/// wrote there but its manifest (the final files, `parts/`, `set-aside/`,
/// a raceway `report.html`, `sensitivity.json` and `.parquet`, the figures
/// of `plots/`) and nothing else. Call it holding the folder's [`Claim`],
/// after replacing the manifest with the new run's (not complete): the
/// folder stays marked raceway's and unfinished throughout, so a kill in
/// the middle leaves neither an unmarked folder (which the next command
/// would refuse as not raceway's) nor a `complete` manifest over missing
/// files. Returns whether anything was removed.
pub fn remove_raceway_outputs(dir: &Path) -> Result<bool> {
    let mut removed = false;
    for f in FINAL_FILES.iter().chain(&DERIVED_FILES) {
        let p = dir.join(f);
        if p.is_file() {
            remove_if_exists(&p)?;
            removed = true;
        }
    }
    let report = dir.join(REPORT_FILE);
    if report.is_file() && is_raceway_report(&report, true) {
        remove_if_exists(&report)?;
        removed = true;
    }
    for sub in [PARTS_DIR, SET_ASIDE_DIR] {
        let p = dir.join(sub);
        if p.is_dir() {
            std::fs::remove_dir_all(&p).with_context(|| format!("removing {}", p.display()))?;
            removed = true;
        }
    }
    removed |= remove_figures(&dir.join(PLOTS_DIR))? > 0;
    output::sync_dir(dir)?;
    Ok(removed)
}

/// A calibration folder's marker, `calibration-set.json`: written first
/// (`running`, no files) and last (`complete`, listing each file with its
/// sha256), so that a calibration's four files are one set: a reader
/// refuses a folder whose set is incomplete or whose file is not the one
/// the set lists.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CalibrationSet {
    /// "running" or "complete".
    pub state: String,
    /// This calibration's id (also in its calibration.json).
    pub run_id: String,
    /// The calibration file, as named.
    pub file: String,
    /// raceway's version.
    pub raceway_version: String,
    /// The set's files (name, sha256), when complete.
    pub files: Vec<SetFile>,
}

/// One file of a [`CalibrationSet`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SetFile {
    /// Its name in the folder.
    pub name: String,
    /// sha256 of its bytes.
    pub sha256: String,
}

/// The calibration folder's marker file.
pub const CALIBRATION_SET: &str = "calibration-set.json";

/// A calibration folder of `calibrate`: its [`CALIBRATION_SET`] reads, or
/// (raceway before the marker) its `calibration.json` is raceway's.
pub const CALIBRATION: FolderKind = FolderKind {
    what: "a raceway calibration folder",
    is_ours: is_calibration_folder,
};

fn is_calibration_folder(dir: &Path) -> bool {
    if matches!(CalibrationSet::read(dir), Ok(Some(_))) {
        return true;
    }
    std::fs::read_to_string(dir.join("calibration.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .is_some_and(|j| j["file_sha256"].is_string() && j["raceway_version"].is_string())
}

impl CalibrationSet {
    /// Reads `dir/calibration-set.json` (None when absent).
    pub fn read(dir: &Path) -> Result<Option<CalibrationSet>> {
        crate::store::output::read_json_if_exists(&dir.join(CALIBRATION_SET), "calibration set")
    }

    /// Writes `dir/calibration-set.json` durably (and syncs `dir`).
    pub fn write(&self, dir: &Path) -> Result<()> {
        output::write_durably(dir, CALIBRATION_SET, |f| {
            output::write_json(f, self, output::JsonLayout::Pretty)
        })?;
        output::sync_dir(dir)
    }

    /// Checks that the set in `dir` is complete and that each of its files
    /// is the one it lists (a file of another calibration, or changed
    /// since, is named).
    pub fn verify(&self, dir: &Path) -> crate::error::Result<()> {
        if self.state != "complete" {
            return Err(Error::refused(
                dir,
                Refusal::IncompleteCalibration,
                format!(
                    "{} holds an incomplete calibration (its {CALIBRATION_SET} says {}: the calibration \
                     was stopped or failed while writing its files): run it again with \
                     `raceway calibrate {} --out {}`",
                    dir.display(),
                    self.state,
                    self.file,
                    dir.display()
                ),
            ));
        }
        for f in &self.files {
            let p = dir.join(&f.name);
            let got = output::file_sha256(&p).with_context(|| {
                format!(
                    "{} is missing from the calibration set of {}: run the calibration again",
                    f.name,
                    dir.display()
                )
            })?;
            if got != f.sha256 {
                return Err(Error::damaged(
                    &p,
                    format!(
                        "{} is not the file of the calibration {} (run {}) recorded: it was replaced or \
                         changed since; run `raceway calibrate {} --out {}` again",
                        p.display(),
                        self.file,
                        self.run_id,
                        self.file,
                        dir.display()
                    ),
                ));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_users_folder_is_refused_naming_a_few_entries() {
        let tmp = tempfile::tempdir().unwrap();
        let proj = tmp.path().join("proj");
        std::fs::create_dir_all(proj.join("parts")).unwrap();
        for f in ["notes.txt", "a.txt", "b.txt", "c.txt"] {
            std::fs::write(proj.join(f), "x").unwrap();
        }
        let err = claim(&proj, &RESULTS).unwrap_err().to_string();
        assert!(
            err.contains("is not empty and is not a raceway results folder (it holds a.txt, b.txt, c.txt, notes.txt and 1 more)"),
            "{err}"
        );
        assert!(
            err.contains("give another --out (nothing was changed)"),
            "{err}"
        );
        assert!(!proj.join(LOCK_FILE).exists(), "refused before the lock");
    }

    #[test]
    fn debris_counts_as_empty_and_a_failed_claim_leaves_no_folder() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("a/b");
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join(LOCK_FILE), "").unwrap();
        std::fs::write(dir.join(".cases.parquet.12.partial"), "").unwrap();
        let c = claim(&dir, &RESULTS).unwrap();
        assert!(!c.created());
        assert!(!dir.join(".cases.parquet.12.partial").exists());
        drop(c);
        assert!(dir.exists(), "not created by the claim: kept");

        let new = tmp.path().join("x/y/z");
        let c = claim(&new, &RESULTS).unwrap();
        assert!(c.created() && new.join(LOCK_FILE).exists());
        drop(c);
        assert!(
            !tmp.path().join("x").exists(),
            "every folder it created, removed"
        );

        let kept = tmp.path().join("k");
        let c = claim(&kept, &RESULTS).unwrap();
        std::fs::write(kept.join("cases.parquet"), "x").unwrap();
        drop(c);
        assert!(
            kept.join("cases.parquet").exists(),
            "a written folder stays"
        );
    }

    #[test]
    fn a_file_is_not_a_folder() {
        let tmp = tempfile::tempdir().unwrap();
        let f = tmp.path().join("f");
        std::fs::write(&f, "x").unwrap();
        let err = check(&f, &RESULTS).unwrap_err().to_string();
        assert!(err.contains("is a file, not a folder"), "{err}");
    }

    #[test]
    fn force_removes_only_what_raceway_wrote() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path();
        for f in FINAL_FILES
            .iter()
            .chain(&DERIVED_FILES)
            .chain([&crate::store::manifest::MANIFEST])
        {
            std::fs::write(dir.join(f), "x").unwrap();
        }
        std::fs::write(
            dir.join(REPORT_FILE),
            format!("<!DOCTYPE html>\n<meta name=\"{REPORT_RUN_META}\" content=\"r\">"),
        )
        .unwrap();
        std::fs::create_dir_all(dir.join("parts")).unwrap();
        std::fs::write(dir.join("parts/part-1.cases.parquet"), "x").unwrap();
        let plots = dir.join(PLOTS_DIR);
        std::fs::create_dir_all(&plots).unwrap();
        for f in ["case-0-spectrum.png", "sweep-rms_ms2.png", "mine.png"] {
            std::fs::write(plots.join(f), "x").unwrap();
        }
        PlotsRecord {
            run_id: Some("r".into()),
            files: vec!["case-0-spectrum.png".into(), "sweep-rms_ms2.png".into()],
        }
        .write(&plots)
        .unwrap();
        std::fs::write(dir.join("notes.txt"), "mine").unwrap();
        assert!(remove_raceway_outputs(dir).unwrap());
        let mut left: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        left.sort();
        // The manifest stays: the caller has replaced it with the new run's.
        assert_eq!(left, ["manifest.json", "notes.txt", "plots"]);
        let plots_left: Vec<String> = std::fs::read_dir(&plots)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(plots_left, ["mine.png"]);
    }

    #[test]
    fn a_users_report_html_is_kept_by_force() {
        let tmp = tempfile::tempdir().unwrap();
        std::fs::write(tmp.path().join(REPORT_FILE), "<!DOCTYPE html><p>mine</p>").unwrap();
        remove_raceway_outputs(tmp.path()).unwrap();
        assert!(tmp.path().join(REPORT_FILE).exists());
    }

    #[test]
    fn a_plots_record_of_another_run_has_its_figures_removed() {
        let tmp = tempfile::tempdir().unwrap();
        let d = tmp.path();
        std::fs::write(d.join("case-3-spectrum.png"), "x").unwrap();
        std::fs::write(d.join("mine.png"), "x").unwrap();
        PlotsRecord {
            run_id: Some("old".into()),
            files: vec!["case-3-spectrum.png".into(), "../escape.png".into()],
        }
        .write(d)
        .unwrap();
        let (same, removed) = PlotsRecord::open(d, Some("old")).unwrap();
        assert!(removed.is_empty() && same.files.len() == 2);
        let (fresh, removed) = PlotsRecord::open(d, Some("new")).unwrap();
        assert_eq!(removed, ["case-3-spectrum.png"]);
        assert!(fresh.files.is_empty());
        assert!(d.join("mine.png").exists());
        assert_eq!(
            PlotsRecord::read(d).unwrap().unwrap().run_id.as_deref(),
            Some("new")
        );
    }

    #[test]
    fn raceway_figure_names() {
        for n in [
            "case-12-spectrum.png",
            "case-0-waveform.svg",
            "bifurcation.png",
            "sweep-kurtosis.svg",
            "sensitivity-rms_ms2.png",
        ] {
            assert!(raceway_figure_name(n), "{n}");
        }
        for n in [
            "case-x-spectrum.png",
            "case-1-photo.png",
            "holiday.png",
            "bifurcation.jpg",
        ] {
            assert!(!raceway_figure_name(n), "{n}");
        }
    }
}
