//! `summary.json`: what a run (or a merge) did, built from the sweep and
//! its final tables, as the typed [`Summary`] (written and read through it;
//! its JSON Schema is `raceway schema summary`).
//!
//! The file's text: the object's keys sorted, nested objects too (the
//! layout of raceway before the type, kept: [`Summary::to_json`]), two-space
//! indented. Fields a later raceway added are optional, so a summary of an
//! older folder still reads.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::SystemTime;

use anyhow::{Context, Result};
use raceway_core::FEATURE_COLUMNS;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::store::output;
use crate::store::records::Invocation;
use crate::sweep::keys::KEYS;
use crate::sweep::sample::{Design, Sample, Scale};
use crate::sweep::shard::Shard;
use crate::sweep::{Origin, Sweep};

/// The summary file's name.
pub const SUMMARY: &str = "summary.json";

/// `summary.json`: the sweep, the raceway that ran it, the case counts and
/// failures, the time it took and each feature's range over the ok cases.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Summary {
    /// The sweep's name.
    pub name: String,
    /// The sweep's free text (empty when it has none).
    #[serde(default)]
    pub description: String,
    /// The sweep file as named when the run started.
    pub sweep_file: String,
    /// sha256 of the sweep file, hex.
    pub sweep_sha256: String,
    /// raceway's version.
    pub raceway_version: String,
    /// The git commit raceway was built from.
    pub git_commit: String,
    /// When the run started (its first invocation's start, for a resumed
    /// run; the merge's start, for a merged folder), RFC 3339 UTC.
    pub started_at: String,
    /// The run's wall time, s: every invocation's (a resumed run's), or
    /// the shards' summed for a merged folder (see `wall_s_note`).
    pub wall_s: f64,
    /// What `wall_s` is, when it is not the elapsed time (a merged folder).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wall_s_note: Option<String>,
    /// Worker threads: the most any invocation used, or the shards' summed
    /// for a merged folder.
    pub threads: usize,
    /// The case counts.
    pub cases: CaseCounts,
    /// Every failed case, in case_id order.
    pub failures: Vec<CaseFailure>,
    /// Cases per second of `wall_s`.
    pub throughput_cases_per_s: f64,
    /// The peak resident memory, MiB (the most of any invocation; Linux,
    /// null elsewhere).
    #[serde(default)]
    pub peak_rss_mib: Option<f64>,
    /// The shard, when the run is one (null for the whole sweep). Absent
    /// in folders of raceway before shards.
    #[serde(default)]
    pub shard: Option<Shard>,
    /// The sweep's `[grid]` axes, in its order.
    pub axes: Vec<AxisSummary>,
    /// The sweep's `[sample]` (null when it has none).
    #[serde(default)]
    pub sample: Option<SampleSummary>,
    /// The fixed keys (neither an axis nor sampled) and their values, file
    /// units.
    pub fixed: BTreeMap<String, serde_json::Value>,
    /// What the run wrote.
    pub output: OutputSummary,
    /// Each feature column's range over the ok cases, in column order.
    pub features: Vec<FeatureSummary>,
    /// Cases a resumed run found committed (0 for a run done in one go;
    /// absent for a merged folder and in folders of raceway before resume).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub resumed_cases: Option<usize>,
    /// Each invocation of the run (a start, each resume), oldest first.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub invocations: Option<Vec<Invocation>>,
    /// The committed parts a resume found bad and set aside, with why.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub set_aside_parts: Option<Vec<String>>,
    /// The shard folders a merged folder was made of.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub merged_from: Option<Vec<ShardRun>>,
    /// How the random numbers of the signal (ball jitter, measurement
    /// noise; MODEL.md §11) are made from each case's `signal_seed`:
    /// `raceway_core::SIGNAL_GENERATOR`. Written by every run and merge
    /// (whether or not a case uses them); absent in folders of raceway
    /// before §11.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub signal_generator: Option<String>,
}

/// A run's case counts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub struct CaseCounts {
    /// Cases of the run (or shard).
    pub total: usize,
    /// Cases that ran ok.
    pub ok: usize,
    /// Cases that failed.
    pub failed: usize,
}

impl CaseCounts {
    /// `total` cases of which `failed` failed.
    pub fn new(total: usize, failed: usize) -> CaseCounts {
        CaseCounts {
            total,
            ok: total - failed,
            failed,
        }
    }
}

/// One failed case.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub struct CaseFailure {
    /// Its case_id.
    pub case_id: usize,
    /// Why it failed (cases.parquet's `error`).
    pub error: String,
}

/// One `[grid]` axis.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct AxisSummary {
    /// The key.
    pub key: String,
    /// Its unit (empty for a word or a count).
    pub unit: String,
    /// Its values, file units (numbers, or words for a choice).
    pub values: Vec<serde_json::Value>,
}

/// The sweep's `[sample]` (also sensitivity.json's `design`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct SampleSummary {
    /// The method: latin-hypercube, sobol, random, saltelli or morris.
    pub method: String,
    /// The file's `n` (base points for saltelli, trajectories for morris,
    /// the points otherwise).
    pub n: usize,
    /// The seed (null when the file gives none).
    #[serde(default)]
    pub seed: Option<u64>,
    /// The sampled parameters, in file order.
    pub parameters: Vec<SampledParameter>,
    /// Saltelli: base points N.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub base_points: Option<usize>,
    /// Saltelli: whether the second-order blocks are there.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub second_order: Option<bool>,
    /// Morris: trajectories r.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trajectories: Option<usize>,
    /// Morris: grid levels p.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub levels: Option<usize>,
    /// Saltelli and Morris: the points the design has.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub points: Option<usize>,
}

/// One sampled parameter.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct SampledParameter {
    /// The key.
    pub key: String,
    /// Its unit.
    pub unit: String,
    /// Lower end, file units.
    pub min: f64,
    /// Upper end, file units.
    pub max: f64,
    /// How a unit coordinate maps to the range.
    #[serde(default)]
    pub scale: ParameterScale,
}

/// How a sampled parameter's unit coordinate maps to its range.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum ParameterScale {
    /// min + u (max − min).
    #[default]
    Linear,
    /// min (max/min)^u.
    Log,
}

impl From<Scale> for ParameterScale {
    fn from(scale: Scale) -> ParameterScale {
        match scale {
            Scale::Linear => ParameterScale::Linear,
            Scale::Log => ParameterScale::Log,
        }
    }
}

impl ParameterScale {
    /// The word in the sweep file.
    pub fn as_str(self) -> &'static str {
        match self {
            ParameterScale::Linear => "linear",
            ParameterScale::Log => "log",
        }
    }
}

/// The sweep's `[output]` and the files the run wrote.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct OutputSummary {
    /// Whether spectra.parquet was written.
    pub spectra: bool,
    /// The highest frequency in spectra.parquet, Hz (null: every bin).
    #[serde(default)]
    pub spectra_max_hz: Option<f64>,
    /// Whether waveforms.parquet was written.
    #[serde(default)]
    pub waveforms: bool,
    /// Whether poincare.parquet was written.
    #[serde(default)]
    pub poincare: bool,
    /// The final files, in the order they are listed.
    #[serde(default)]
    pub files: Vec<String>,
}

/// One feature column's unit and range.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct FeatureSummary {
    /// The column.
    pub name: String,
    /// Its unit.
    pub unit: String,
    /// Smallest finite value over the ok cases (null when there is none).
    pub min: Option<f64>,
    /// Largest finite value over the ok cases (null when there is none).
    pub max: Option<f64>,
}

/// One shard folder of a merged folder, from its summary.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct ShardRun {
    /// The shard folder, as `raceway merge` was given it.
    pub dir: String,
    /// Its shard (null when it was a whole run).
    #[serde(default)]
    pub shard: Option<Shard>,
    /// Its case counts.
    pub cases: CaseCounts,
    /// Its wall time, s.
    pub wall_s: f64,
    /// Its worker threads.
    pub threads: usize,
    /// When it started, RFC 3339 UTC.
    pub started_at: String,
}

/// What [`Summary::of_run`] needs of a run beyond its sweep and tables.
#[derive(Debug)]
pub struct RunRecord<'a> {
    /// The run's earlier invocations (a resumed run's), oldest first.
    pub earlier: &'a [Invocation],
    /// This invocation.
    pub this: &'a Invocation,
    /// The cases of the run (or its shard).
    pub total: usize,
    /// The shard, when the run is one.
    pub shard: Option<Shard>,
    /// Cases found committed when this invocation started.
    pub resumed_cases: usize,
    /// The parts found bad and set aside.
    pub set_aside_parts: &'a [String],
}

impl Summary {
    /// The summary of `sweep` run in `wall_s` on `threads` threads from
    /// `started_at`, counting the whole sweep's cases, with this process's
    /// peak memory; [`Summary::set_counts`] sets a shard's.
    pub fn of_sweep(
        sweep: &Sweep,
        started_at: SystemTime,
        wall_s: f64,
        threads: usize,
        tables: &output::FinishedTables,
    ) -> Summary {
        let mut summary = Summary {
            name: sweep.name().to_string(),
            description: sweep.description().to_string(),
            sweep_file: sweep.file().to_string(),
            sweep_sha256: sweep.sha256().to_string(),
            raceway_version: output::VERSION.into(),
            git_commit: output::GIT_COMMIT.into(),
            started_at: output::rfc3339(started_at),
            wall_s,
            wall_s_note: None,
            threads,
            cases: CaseCounts::new(0, 0),
            failures: tables
                .failures
                .iter()
                .map(|(case_id, error)| CaseFailure {
                    case_id: *case_id,
                    error: error.clone(),
                })
                .collect(),
            throughput_cases_per_s: 0.0,
            peak_rss_mib: peak_rss_mib(),
            shard: None,
            axes: axes(sweep),
            sample: sweep.sample().map(SampleSummary::of),
            fixed: KEYS
                .iter()
                .enumerate()
                .filter(|(i, _)| sweep.origin()[*i] == Origin::Fixed)
                .map(|(i, k)| (k.name.to_string(), sweep.base()[i].to_json()))
                .collect(),
            output: OutputSummary::of(sweep),
            features: features(tables),
            resumed_cases: None,
            invocations: None,
            set_aside_parts: None,
            merged_from: None,
            signal_generator: Some(raceway_core::SIGNAL_GENERATOR.to_string()),
        };
        summary.set_counts(sweep.case_count(), tables.failed, wall_s, None);
        summary
    }

    /// The summary of a run (or shard) that `record` describes: its whole
    /// time (every invocation's), the most threads and memory any used,
    /// its first start.
    pub fn of_run(
        sweep: &Sweep,
        started_at: SystemTime,
        tables: &output::FinishedTables,
        record: &RunRecord<'_>,
    ) -> Summary {
        let invocations: Vec<&Invocation> = record.earlier.iter().chain([record.this]).collect();
        let wall_s: f64 = invocations.iter().map(|i| i.wall_s).sum();
        let threads = invocations
            .iter()
            .map(|i| i.threads)
            .max()
            .unwrap_or(record.this.threads);
        let mut s = Summary::of_sweep(sweep, started_at, wall_s, threads, tables);
        s.set_counts(record.total, tables.failed, wall_s, record.shard);
        s.resumed_cases = Some(record.resumed_cases);
        if let Some(first) = record.earlier.first() {
            s.started_at = first.started_at.clone();
        }
        s.peak_rss_mib = invocations
            .iter()
            .filter_map(|i| i.peak_rss_mib)
            .fold(None, |m: Option<f64>, x| Some(m.map_or(x, |m| m.max(x))));
        s.invocations = Some(invocations.iter().map(|&i| i.clone()).collect());
        s.set_aside_parts = Some(record.set_aside_parts.to_vec());
        s
    }

    /// The summary of the folder merged from the shard folders `shards`
    /// (each with its summary) from `started_at`: their cases, their wall
    /// times and threads summed.
    pub fn of_merge(
        sweep: &Sweep,
        started_at: SystemTime,
        tables: &output::FinishedTables,
        shards: &[(&Path, &Summary)],
    ) -> Summary {
        let wall_s: f64 = shards.iter().map(|(_, s)| s.wall_s).sum();
        let threads: usize = shards.iter().map(|(_, s)| s.threads).sum();
        let mut s = Summary::of_sweep(sweep, started_at, wall_s, threads, tables);
        s.merged_from = Some(
            shards
                .iter()
                .map(|(dir, s)| ShardRun {
                    dir: dir.display().to_string(),
                    shard: s.shard,
                    cases: s.cases,
                    wall_s: s.wall_s,
                    threads: s.threads,
                    started_at: s.started_at.clone(),
                })
                .collect(),
        );
        s.wall_s_note =
            Some("sum of the shards' wall times (machine time, not elapsed time)".into());
        s
    }

    /// Sets the case counts, throughput and shard (a shard's or a resumed
    /// run's counts, where [`Summary::of_sweep`] counts the whole sweep).
    pub fn set_counts(&mut self, total: usize, failed: usize, wall_s: f64, shard: Option<Shard>) {
        self.cases = CaseCounts::new(total, failed);
        self.throughput_cases_per_s = total as f64 / wall_s.max(1e-9);
        self.shard = shard;
    }

    /// The summary as the file holds it: every object's keys sorted (the
    /// text of raceway before this type).
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::to_value(self).unwrap_or_default()
    }

    /// Reads `dir/summary.json`.
    pub fn read(dir: &Path) -> Result<Summary> {
        let path = dir.join(SUMMARY);
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("reading {}", path.display()))?;
        Summary::parse(&text).with_context(|| format!("{}", path.display()))
    }

    /// Reads a summary from its text ("not JSON", or what does not fit).
    pub fn parse(text: &str) -> Result<Summary> {
        serde_json::from_str(text).map_err(|e| match e.classify() {
            serde_json::error::Category::Data => {
                anyhow::anyhow!("not a raceway summary.json: {e}")
            }
            _ => anyhow::anyhow!("not JSON: {e}"),
        })
    }

    /// summary.json's JSON Schema (`raceway schema summary`).
    pub fn json_schema() -> serde_json::Value {
        titled_schema(
            schemars::schema_for!(Summary).to_value(),
            "raceway-summary.schema.json",
            "raceway summary.json",
            "What a raceway run or merge did (summary.json of a results folder)",
        )
    }
}

/// A generated schema with its `$id`, title and description, as the
/// shipped copy beside the sweep schema (`sweeps/NAME`) holds it.
pub(crate) fn titled_schema(
    mut schema: serde_json::Value,
    name: &str,
    title: &str,
    what: &str,
) -> serde_json::Value {
    if let Some(o) = schema.as_object_mut() {
        o.insert(
            "$id".into(),
            format!("https://raceway.invalid/{name}").into(),
        );
        o.insert("title".into(), title.into());
        o.insert(
            "description".into(),
            format!(
                "{what}, generated by `raceway schema` (raceway {}).",
                env!("CARGO_PKG_VERSION")
            )
            .into(),
        );
    }
    schema
}

fn axes(sweep: &Sweep) -> Vec<AxisSummary> {
    sweep
        .axes()
        .iter()
        .map(|a| {
            let key = &KEYS[a.key];
            AxisSummary {
                key: key.name.into(),
                unit: key.unit.into(),
                values: a.values.iter().map(|v| v.to_json()).collect(),
            }
        })
        .collect()
}

/// Each feature's range, in column order (a list: an object would lose
/// the order).
fn features(tables: &output::FinishedTables) -> Vec<FeatureSummary> {
    FEATURE_COLUMNS
        .iter()
        .zip(&tables.ranges)
        .map(|((name, unit), range)| FeatureSummary {
            name: (*name).into(),
            unit: (*unit).into(),
            min: range.as_ref().map(|r| r.min),
            max: range.as_ref().map(|r| r.max),
        })
        .collect()
}

impl SampleSummary {
    /// The summary of a sweep's `[sample]`.
    pub fn of(sample: &Sample) -> SampleSummary {
        let mut s = SampleSummary {
            method: sample.method.as_str().into(),
            n: sample.n_file,
            seed: sample.seed,
            parameters: sample
                .params
                .iter()
                .map(|p| SampledParameter {
                    key: KEYS[p.key].name.into(),
                    unit: KEYS[p.key].unit.into(),
                    min: p.min,
                    max: p.max,
                    scale: p.scale.into(),
                })
                .collect(),
            base_points: None,
            second_order: None,
            trajectories: None,
            levels: None,
            points: None,
        };
        match &sample.design {
            Design::Points => {}
            Design::Saltelli(l) => {
                s.base_points = Some(l.base);
                s.second_order = Some(l.second_order);
                s.points = Some(sample.n);
            }
            Design::Morris(l) => {
                s.trajectories = Some(l.trajectories);
                s.levels = Some(l.levels);
                s.points = Some(sample.n);
            }
        }
        s
    }

    /// As the files hold it (keys sorted).
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::to_value(self).unwrap_or_default()
    }
}

impl OutputSummary {
    /// The sweep's `[output]` and the final files it makes.
    pub fn of(sweep: &Sweep) -> OutputSummary {
        let o = &sweep.output();
        let mut files = vec!["cases.parquet"];
        if o.spectra {
            files.push("spectra.parquet");
        }
        if o.waveforms {
            files.push("waveforms.parquet");
        }
        if o.poincare {
            files.push("poincare.parquet");
        }
        files.push(SUMMARY);
        OutputSummary {
            spectra: o.spectra,
            spectra_max_hz: o.spectra_max_hz,
            waveforms: o.waveforms,
            poincare: o.poincare,
            files: files.into_iter().map(String::from).collect(),
        }
    }
}

/// This process's peak resident memory so far, MiB (Linux: `VmHWM` in
/// /proc/self/status; None elsewhere), for the summary: an overnight run's
/// memory is part of its record.
pub fn peak_rss_mib() -> Option<f64> {
    Some(proc_kib("/proc/self/status", "VmHWM")? as f64 / 1024.0)
}

/// The value of the `key: N kB` line of a Linux /proc file (`status`,
/// `meminfo`), KiB; None where there is none.
pub fn proc_kib(path: &str, key: &str) -> Option<u64> {
    let text = std::fs::read_to_string(path).ok()?;
    let line = text.lines().find(|l| {
        l.strip_prefix(key)
            .is_some_and(|rest| rest.starts_with(':'))
    })?;
    line.split_whitespace().nth(1)?.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// summary.json as raceway wrote it before the type (format 1): a run,
    /// a shard, a merge, a run with failures, a sampled design.
    const TODAYS: [(&str, &str); 5] = [
        (
            "golden",
            include_str!("../../tests/fixtures/format-1/golden-summary.json"),
        ),
        (
            "shard",
            include_str!("../../tests/fixtures/format-1/shard-summary.json"),
        ),
        (
            "merged",
            include_str!("../../tests/fixtures/format-1/merged-summary.json"),
        ),
        (
            "failures",
            include_str!("../../tests/fixtures/format-1/failures-summary.json"),
        ),
        (
            "sample",
            include_str!("../../tests/fixtures/format-1/sample-summary.json"),
        ),
    ];

    fn todays(name: &str) -> Summary {
        let (_, text) = TODAYS.iter().find(|(n, _)| *n == name).unwrap();
        Summary::parse(text).unwrap_or_else(|e| panic!("{name}: {e:#}"))
    }

    #[test]
    fn todays_summaries_read_and_write_back_the_same_json() {
        for (name, text) in TODAYS {
            let summary = Summary::parse(text).unwrap_or_else(|e| panic!("{name}: {e:#}"));
            let value: serde_json::Value = serde_json::from_str(text).unwrap();
            assert_eq!(summary.to_json(), value, "{name}: the values");
            let written = serde_json::to_string_pretty(&summary.to_json()).unwrap() + "\n";
            assert!(written == text, "{name}: the text differs:\n{written}");
        }
    }

    #[test]
    fn todays_summaries_have_their_fields() {
        let golden = todays("golden");
        assert_eq!(golden.name, "golden");
        assert_eq!(golden.cases, CaseCounts::new(16, 0));
        let keys: Vec<&str> = golden.axes.iter().map(|a| a.key.as_str()).collect();
        assert_eq!(
            keys,
            ["defect_path", "balls", "defect_amplitude_um", "method"]
        );
        assert_eq!(golden.axes[2].unit, "um");
        assert_eq!(golden.features.len(), FEATURE_COLUMNS.len());
        assert_eq!(golden.features[0].name, FEATURE_COLUMNS[0].0);
        assert_eq!(golden.fixed["load_n"], 1000.0);
        assert_eq!(golden.shard, None);
        assert_eq!(golden.resumed_cases, Some(0));
        assert_eq!(golden.invocations.as_ref().map(Vec::len), Some(1));
        assert_eq!(golden.set_aside_parts, Some(Vec::new()));
        assert!(golden.sample.is_none() && golden.merged_from.is_none());
        assert_eq!(golden.output.files, ["cases.parquet", SUMMARY]);
        assert!(golden.started_at.ends_with('Z'));

        let shard = todays("shard");
        assert_eq!(shard.shard, Some(Shard { index: 0, count: 2 }));
        assert!(shard.cases.total > 0 && shard.cases.total < 16);

        let merged = todays("merged");
        let from = merged.merged_from.as_ref().unwrap();
        assert_eq!(from.len(), 2);
        assert_eq!(from.iter().map(|s| s.cases.total).sum::<usize>(), 16);
        assert_eq!(from[1].shard, Some(Shard { index: 1, count: 2 }));
        assert!(merged.wall_s_note.is_some());
        assert!(merged.invocations.is_none() && merged.resumed_cases.is_none());

        let failures = todays("failures");
        assert_eq!(failures.cases, CaseCounts::new(4, 2));
        assert_eq!(failures.failures[0].case_id, 2);
        assert!(failures.failures[0].error.contains("diverged"));

        let sample = todays("sample").sample.unwrap();
        assert_eq!(sample.method, "saltelli");
        assert_eq!(
            (sample.n, sample.base_points, sample.points),
            (4, Some(4), Some(16))
        );
        assert_eq!(sample.second_order, Some(false));
        assert_eq!(sample.parameters[1].key, "load_n");
        assert_eq!(sample.parameters[1].scale, ParameterScale::Log);
        assert_eq!(sample.parameters[0].scale, ParameterScale::Linear);
    }

    #[test]
    fn a_summary_that_does_not_fit_says_so() {
        let e = Summary::parse("{\"name\": 3}").unwrap_err();
        assert!(
            format!("{e:#}").starts_with("not a raceway summary.json"),
            "{e:#}"
        );
        let e = Summary::parse("{\"name\"").unwrap_err();
        assert!(format!("{e:#}").starts_with("not JSON"), "{e:#}");
    }

    #[test]
    fn the_shipped_schema_is_the_generated_one() {
        let shipped = include_str!("../../../../sweeps/raceway-summary.schema.json");
        assert!(
            shipped == crate::sweep::schema::to_text(&Summary::json_schema()),
            "sweeps/raceway-summary.schema.json is not `raceway schema summary`'s output: \
             regenerate it"
        );
        let schema = Summary::json_schema();
        assert_eq!(
            schema["$schema"],
            "https://json-schema.org/draft/2020-12/schema"
        );
        // Every field a run writes is a property, and the fields every
        // summary has are required.
        let golden: serde_json::Value = serde_json::from_str(TODAYS[0].1).unwrap();
        for key in golden.as_object().unwrap().keys() {
            assert!(schema["properties"].get(key).is_some(), "{key}");
        }
        let required = schema["required"].as_array().unwrap();
        for key in ["name", "cases", "features", "sweep_sha256"] {
            assert!(required.iter().any(|r| r == key), "{key}");
        }
    }
}
