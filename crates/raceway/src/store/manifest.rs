//! The results folder's layout and its `manifest.json`: which sweep (its
//! hash and text), which raceway (version and git commit), which shard,
//! whether the run is complete, and (once it is) each final file's length
//! and checksum ([`Manifest::files`], verified by [`crate::store::integrity`]).

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{Context, Result};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::store::output::{self, PendingFile, sync_dir};
use crate::sweep::Sweep;
use crate::sweep::shard::Shard;

/// The manifest's file name.
pub const MANIFEST: &str = "manifest.json";
/// Final files of a results folder.
pub const FINAL_FILES: [&str; 5] = [
    "cases.parquet",
    "spectra.parquet",
    "waveforms.parquet",
    "poincare.parquet",
    "summary.json",
];

/// Where a results folder's run or merge is ([`Manifest::state`]),
/// written as the words `running`, `merging` and `complete`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum ManifestState {
    /// A run is running (or was stopped): its parts are under `parts/`.
    Running,
    /// `raceway merge` is writing the final files (or was stopped before
    /// it finished): written before the first final file, replaced by the
    /// complete manifest after the last.
    Merging,
    /// The run or merge finished: the final files are there, each with its
    /// record in [`Manifest::files`].
    Complete,
}

impl ManifestState {
    /// The word the manifest holds.
    pub fn as_str(self) -> &'static str {
        match self {
            ManifestState::Running => "running",
            ManifestState::Merging => "merging",
            ManifestState::Complete => "complete",
        }
    }
}

/// `manifest.json` (its JSON Schema is `raceway schema manifest`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Manifest {
    /// Layout version of the results folder.
    pub format: u32,
    /// Running, merging or complete.
    pub state: ManifestState,
    /// The sweep's name.
    pub sweep_name: String,
    /// The sweep file as named when the run started.
    pub sweep_file: String,
    /// sha256 of the sweep file.
    pub sweep_sha256: String,
    /// sha256 of what determines the cases ([`Sweep::cases_sha256`]):
    /// resume compares this, so an edit that changes no case (a comment)
    /// does not block it. Absent in folders of raceway before 0.1 issue 12
    /// (then the file's sha256 is compared).
    #[serde(default)]
    pub sweep_cases_sha256: Option<String>,
    /// The sweep file's text (so that `merge` needs no copy of it).
    pub sweep_text: String,
    /// raceway's version.
    pub raceway_version: String,
    /// The git commit raceway was built from.
    pub git_commit: String,
    /// The shard, when the run is one.
    pub shard: Option<Shard>,
    /// Cases this run (or shard) has.
    pub cases: usize,
    /// This run's id: new each time a run starts, is forced, or a merge
    /// writes the folder (kept on resume). Derived outputs (plots, report,
    /// sensitivity) record it, so that a reader can tell one made from an
    /// earlier run of the folder. Absent in folders of raceway before it.
    #[serde(default)]
    pub run_id: Option<String>,
    /// Each final file's length and xxh3-128 (file name → record), written
    /// with the complete manifest once the final files are; empty while
    /// running, and in folders of raceway before issue 23 (then only the
    /// sweep named in each Parquet file is checked).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub files: BTreeMap<String, FileRecord>,
    /// The folders a merge reads (in its [`ManifestState::Merging`] manifest, so that an
    /// unfinished merge can say how to run it again).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub merged_from: Vec<String>,
}

impl Manifest {
    /// The manifest of a run of `sweep` now; `text` is the sweep file's
    /// (recorded as [`Sweep::text_to_record`] gives it: with a `[cases]`
    /// file's rows written in).
    pub fn new(sweep: &Sweep, text: &str, shard: Option<Shard>, cases: usize) -> Manifest {
        Manifest {
            format: 1,
            state: ManifestState::Running,
            sweep_name: sweep.name().to_string(),
            sweep_file: sweep.file().to_string(),
            sweep_sha256: sweep.sha256().to_string(),
            sweep_cases_sha256: Some(sweep.cases_sha256()),
            sweep_text: sweep.text_to_record(text).to_string(),
            raceway_version: output::VERSION.into(),
            git_commit: output::GIT_COMMIT.into(),
            shard,
            cases,
            run_id: Some(new_run_id()),
            files: BTreeMap::new(),
            merged_from: Vec::new(),
        }
    }

    /// The error for a merge into `dir` that did not finish (its manifest
    /// says [`ManifestState::Merging`]), with the command that finishes it.
    pub fn unfinished_merge(&self, dir: &Path) -> crate::error::Error {
        let inputs = if self.merged_from.is_empty() {
            "SHARD_DIR...".to_string()
        } else {
            self.merged_from.join(" ")
        };
        let message = format!(
            "{} holds an unfinished merge of sweep {} (raceway merge stopped before it wrote \
             the complete manifest; its files are not to be trusted): run the same merge again, \
             `raceway merge {inputs} --out {}`",
            dir.display(),
            self.sweep_name,
            dir.display()
        );
        crate::error::Error::refused(dir, crate::error::Refusal::UnfinishedMerge, message)
    }

    /// Refuses a folder whose run or merge is not finished (its manifest
    /// says running or merging): the readers (diff, plot, report,
    /// sensitivity, merge) see only whole runs.
    pub fn require_complete(dir: &Path) -> crate::error::Result<()> {
        if let Ok(Some(m)) = Manifest::read(dir)
            && m.state == ManifestState::Merging
        {
            return Err(m.unfinished_merge(dir));
        }
        if let Ok(Some(m)) = Manifest::read(dir)
            && m.state != ManifestState::Complete
        {
            let message = format!(
                "{} holds an unfinished run of sweep {} ({} cases): finish it first with \
                 `raceway run {} --out {} --resume` (or wait for the running one)",
                dir.display(),
                m.sweep_name,
                m.cases,
                m.sweep_file,
                dir.display()
            );
            return Err(crate::error::Error::refused(
                dir,
                crate::error::Refusal::UnfinishedRun,
                message,
            ));
        }
        Ok(())
    }

    /// manifest.json's JSON Schema (`raceway schema manifest`).
    pub fn json_schema() -> serde_json::Value {
        crate::store::summary::titled_schema(
            schemars::schema_for!(Manifest).to_value(),
            "raceway-manifest.schema.json",
            "raceway manifest.json",
            "Which sweep and raceway a results folder is of, whether its run is complete, and \
             each final file's length and checksum (manifest.json of a results folder)",
        )
    }

    /// Reads `dir/manifest.json` (None when absent).
    pub fn read(dir: &Path) -> Result<Option<Manifest>> {
        crate::store::output::read_json_if_exists(&dir.join(MANIFEST), "manifest")
    }

    /// Writes `dir/manifest.json` durably.
    pub fn write(&self, dir: &Path) -> Result<()> {
        let (pending, mut f) = PendingFile::create(dir, MANIFEST)?;
        crate::store::output::write_json(&mut f, self, crate::store::output::JsonLayout::Pretty)
            .context("writing manifest.json")?;
        f.sync_all().context("writing manifest.json")?;
        drop(f);
        pending.commit()?;
        sync_dir(dir)
    }

    /// Whether `other` has the same cases: the cases' hash when both
    /// record it ([`Sweep::cases_sha256`]), else the sweep file's.
    fn same_cases(&self, other: &Manifest) -> bool {
        match (&self.sweep_cases_sha256, &other.sweep_cases_sha256) {
            (Some(x), Some(y)) => x == y,
            _ => self.sweep_sha256 == other.sweep_sha256,
        }
    }

    /// What differs between two shards' manifests, in merge's words: this
    /// one is shard `a`'s, `other` is shard `b`'s ("`load_n`: A says 1000,
    /// B says 500"), the shard itself not compared.
    pub fn shard_differences(&self, a: &str, other: &Manifest, b: &str) -> Vec<String> {
        let mut d = Vec::new();
        if !self.same_cases(other) {
            let sweep = |m: &Manifest| Sweep::parse_structure(&m.sweep_file, &m.sweep_text).ok();
            let changed = match (sweep(self), sweep(other)) {
                (Some(x), Some(y)) => crate::sweep::compare::changes_in(&x, &y, &|what, p, q| {
                    format!("{what}: {a} says {p}, {b} says {q}")
                }),
                _ => Vec::new(),
            };
            if changed.is_empty() {
                d.push(format!(
                    "the sweep files differ: {a} says sha256 {} ({}), {b} says {} ({})",
                    short(&self.sweep_sha256),
                    self.sweep_file,
                    short(&other.sweep_sha256),
                    other.sweep_file
                ));
            } else {
                d.extend(changed);
            }
        }
        if self.raceway_version != other.raceway_version {
            d.push(format!(
                "raceway version: {a} says {}, {b} says {}",
                self.raceway_version, other.raceway_version
            ));
        }
        if self.git_commit != other.git_commit {
            d.push(format!(
                "raceway's build commit: {a} says {}, {b} says {}",
                short(&self.git_commit),
                short(&other.git_commit)
            ));
        }
        d
    }

    /// What differs between this (on disk) and `now`, one line each.
    pub fn differences(&self, now: &Manifest) -> Vec<String> {
        let mut d = Vec::new();
        if !self.same_cases(now) {
            // Say which keys changed, from the text the run started with.
            let then = Sweep::parse_structure(&self.sweep_file, &self.sweep_text).ok();
            let current = Sweep::parse_structure(&now.sweep_file, &now.sweep_text).ok();
            let changed = match (&then, &current) {
                (Some(a), Some(b)) => crate::sweep::compare::changes(a, b),
                _ => Vec::new(),
            };
            if changed.is_empty() {
                d.push(format!(
                    "the sweep file changed: sha256 {} ({}) when the run started, {} ({}) now",
                    short(&self.sweep_sha256),
                    self.sweep_file,
                    short(&now.sweep_sha256),
                    now.sweep_file
                ));
            } else {
                d.push(format!(
                    "the sweep's cases changed since the run started ({} then, {} now): {}",
                    self.sweep_file,
                    now.sweep_file,
                    changed.join("; ")
                ));
            }
        }
        if self.raceway_version != now.raceway_version {
            d.push(format!(
                "raceway version {} started the run, this is {}",
                self.raceway_version, now.raceway_version
            ));
        }
        if self.git_commit != now.git_commit {
            d.push(format!(
                "raceway built from commit {} started the run, this one is from {}",
                short(&self.git_commit),
                short(&now.git_commit)
            ));
        }
        if self.shard != now.shard {
            let s = |x: &Option<Shard>| {
                x.map_or("the whole sweep".to_string(), |s| format!("shard {s}"))
            };
            d.push(format!(
                "the run was {}, this is {}",
                s(&self.shard),
                s(&now.shard)
            ));
        }
        d
    }
}

/// A new id for a run (a start, a `--force`, a merge, a calibration):
/// the time in ns and the process id, in hex.
pub fn new_run_id() -> String {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::SystemTime::UNIX_EPOCH)
        .map(|d| d.as_nanos())
        .unwrap_or(0);
    format!("{nanos:x}-{:x}", std::process::id())
}

fn short(s: &str) -> &str {
    &s[..s.len().min(12)]
}

/// What the manifest records of one final file.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub struct FileRecord {
    /// Its length, bytes.
    pub bytes: u64,
    /// xxh3-128 of its bytes, 32 lower-case hex digits.
    pub xxh3_128: String,
}

impl FileRecord {
    /// The record of the file at `path` as it is now (read in 1 MiB blocks).
    pub fn of(path: &Path) -> Result<FileRecord> {
        let mut hasher = twox_hash::XxHash3_128::new();
        let bytes = output::for_each_block(path, |block| hasher.write(block))?;
        Ok(FileRecord {
            bytes,
            xxh3_128: format!("{:032x}", hasher.finish_128()),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// manifest.json as raceway wrote it before the state's enum (format
    /// 1): a finished run, a shard, a merge, a sampled design, a stopped run.
    const TODAYS: [(&str, &str); 5] = [
        (
            "golden",
            include_str!("../../tests/fixtures/format-1/golden-manifest.json"),
        ),
        (
            "shard",
            include_str!("../../tests/fixtures/format-1/shard-manifest.json"),
        ),
        (
            "merged",
            include_str!("../../tests/fixtures/format-1/merged-manifest.json"),
        ),
        (
            "sample",
            include_str!("../../tests/fixtures/format-1/sample-manifest.json"),
        ),
        (
            "running",
            include_str!("../../tests/fixtures/format-1/running-manifest.json"),
        ),
    ];

    fn todays(name: &str) -> Manifest {
        let (_, text) = TODAYS.iter().find(|(n, _)| *n == name).unwrap();
        serde_json::from_str(text).unwrap_or_else(|e| panic!("{name}: {e}"))
    }

    #[test]
    fn todays_manifests_read_and_write_back_the_same_text() {
        for (name, text) in TODAYS {
            let m: Manifest = serde_json::from_str(text).unwrap_or_else(|e| panic!("{name}: {e}"));
            let written = serde_json::to_string_pretty(&m).unwrap() + "\n";
            assert!(written == text, "{name}: the text differs:\n{written}");
        }
    }

    #[test]
    fn todays_manifests_have_their_fields() {
        let golden = todays("golden");
        assert_eq!(golden.state, ManifestState::Complete);
        assert_eq!((golden.format, golden.cases), (1, 16));
        assert_eq!(golden.sweep_name, "golden");
        assert!(golden.sweep_text.contains("[grid]"));
        assert_eq!(golden.shard, None);
        assert!(golden.run_id.is_some() && golden.sweep_cases_sha256.is_some());
        assert!(golden.files.contains_key("cases.parquet"));
        assert!(golden.files.contains_key("summary.json"));
        assert_eq!(golden.files["summary.json"].xxh3_128.len(), 32);
        assert!(golden.merged_from.is_empty());

        let shard = todays("shard");
        assert_eq!(shard.shard, Some(Shard { index: 0, count: 2 }));
        assert_eq!(shard.state, ManifestState::Complete);
        assert_eq!(todays("merged").shard, None);
        assert_eq!(todays("merged").cases, 16);

        let running = todays("running");
        assert_eq!(running.state, ManifestState::Running);
        assert!(running.files.is_empty());
    }

    #[test]
    fn the_states_are_written_as_their_words() {
        for state in [
            ManifestState::Running,
            ManifestState::Merging,
            ManifestState::Complete,
        ] {
            let word = serde_json::to_value(state).unwrap();
            assert_eq!(word, state.as_str());
            assert_eq!(
                serde_json::from_value::<ManifestState>(word).unwrap(),
                state
            );
        }
        assert!(serde_json::from_str::<ManifestState>("\"done\"").is_err());
    }

    #[test]
    fn the_shipped_schema_is_the_generated_one() {
        let shipped = include_str!("../../../../sweeps/raceway-manifest.schema.json");
        assert!(
            shipped == crate::sweep::schema::to_text(&Manifest::json_schema()),
            "sweeps/raceway-manifest.schema.json is not `raceway schema manifest`'s output: \
             regenerate it"
        );
        let schema = Manifest::json_schema();
        let golden: serde_json::Value = serde_json::from_str(TODAYS[0].1).unwrap();
        for key in golden.as_object().unwrap().keys() {
            assert!(schema["properties"].get(key).is_some(), "{key}");
        }
    }
}
