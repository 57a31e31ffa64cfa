//! `summary.json`: what a run (or a merge) did, built from the sweep and
//! its final tables.

use std::time::SystemTime;

use raceway_core::FEATURE_COLUMNS;

use crate::store::output;
use crate::sweep::keys::KEYS;
use crate::sweep::sample::Sample;
use crate::sweep::shard::Shard;
use crate::sweep::{Origin, Sweep};

/// The summary of a run (before shard and resume adjustments).
pub fn summary_json(
    sweep: &Sweep,
    started_at: SystemTime,
    wall_s: f64,
    threads: usize,
    tables: &output::FinishedTables,
) -> serde_json::Value {
    use serde_json::json;
    let total = sweep.case_count();
    let axes: Vec<serde_json::Value> = sweep
        .axes()
        .iter()
        .map(|a| {
            let key = &KEYS[a.key];
            json!({
                "key": key.name,
                "unit": key.unit,
                "values": a.values.iter().map(|v| v.to_json()).collect::<Vec<_>>(),
            })
        })
        .collect();
    let fixed: serde_json::Map<String, serde_json::Value> = KEYS
        .iter()
        .enumerate()
        .filter(|(i, _)| sweep.origin()[*i] == Origin::Fixed)
        .map(|(i, k)| (k.name.to_string(), sweep.base()[i].to_json()))
        .collect();
    // A list, in column order (a JSON object would lose the order).
    let features: Vec<serde_json::Value> = FEATURE_COLUMNS
        .iter()
        .zip(&tables.ranges)
        .map(|((name, unit), range)| {
            json!({
                "name": name,
                "unit": unit,
                "min": range.as_ref().map(|r| r.min),
                "max": range.as_ref().map(|r| r.max),
            })
        })
        .collect();
    let failures: Vec<serde_json::Value> = tables
        .failures
        .iter()
        .map(|(id, msg)| json!({ "case_id": id, "error": msg }))
        .collect();
    let mut files = vec!["cases.parquet"];
    if sweep.output().spectra {
        files.push("spectra.parquet");
    }
    if sweep.output().waveforms {
        files.push("waveforms.parquet");
    }
    if sweep.output().poincare {
        files.push("poincare.parquet");
    }
    files.push("summary.json");
    json!({
        "name": sweep.name(),
        "description": sweep.description(),
        "sweep_file": sweep.file(),
        "sweep_sha256": sweep.sha256(),
        "raceway_version": output::VERSION,
        "git_commit": output::GIT_COMMIT,
        "started_at": output::rfc3339(started_at),
        "wall_s": wall_s,
        "threads": threads,
        "cases": {
            "total": total,
            "ok": total - tables.failed,
            "failed": tables.failed,
        },
        "failures": failures,
        "throughput_cases_per_s": total as f64 / wall_s.max(1e-9),
        "peak_rss_mib": peak_rss_mib(),
        "axes": axes,
        "sample": sweep.sample().map(Sample::to_json),
        "fixed": fixed,
        "output": {
            "spectra": sweep.output().spectra,
            "spectra_max_hz": sweep.output().spectra_max_hz,
            "waveforms": sweep.output().waveforms,
            "poincare": sweep.output().poincare,
            "files": files,
        },
        "features": features,
    })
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

/// Sets the case counts, throughput and shard of a summary built by
/// [`summary_json`] (which counts the whole sweep).
pub fn adjust_summary(
    s: &mut serde_json::Value,
    total: usize,
    failed: usize,
    wall_s: f64,
    shard: Option<Shard>,
) {
    if let Some(o) = s.as_object_mut() {
        o.insert(
            "cases".into(),
            serde_json::json!({ "total": total, "ok": total - failed, "failed": failed }),
        );
        o.insert(
            "throughput_cases_per_s".into(),
            (total as f64 / wall_s.max(1e-9)).into(),
        );
        o.insert(
            "shard".into(),
            shard.map_or(
                serde_json::Value::Null,
                |s| serde_json::json!({ "index": s.index, "count": s.count }),
            ),
        );
    }
}
