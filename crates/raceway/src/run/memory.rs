//! The peak memory a run will need, estimated before it starts, and the
//! limit it is held to (`--max-memory`).
//!
//! Peak ≈ base + threads × (one batch's workspace) + (cases in flight) ×
//! (one finished case): each worker holds one [`Workspace`] sized for the
//! largest case (`SolverConfig::workspace_bytes`), and finished cases wait
//! for the writer in the reorder buffer, at most the reorder window plus
//! one batch per thread (`SolverConfig::result_bytes`). The base covers the
//! binary, thread stacks and the Parquet writers' row groups; what grows
//! with the case count (the run's lists of case ids, 24 bytes per case, and
//! the sample's points, 8 bytes per point and parameter) is counted too.
//!
//! [`Workspace`]: raceway_core::Workspace

use crate::error::{Error, Result};
use crate::run::schedule::reorder_window;
use crate::sweep::Sweep;
use crate::text::{count, fmt_bytes};

/// The binary, stacks, and the Parquet writers' buffered row groups, bytes.
const BASE_BYTES: u64 = 16 << 20;
/// What a run holds per case of the sweep, bytes: its lists of case ids
/// (every case of the run, the cases still to do, and a shard's split of
/// the costs: 8 bytes per case each). They grow with the case count (80
/// MB each at 10⁷ cases), so the estimate counts them.
const PER_CASE_BYTES: u64 = 24;
/// Share of the machine's memory a run may plan to use by default.
const DEFAULT_SHARE: f64 = 0.75;

/// A run's estimated peak memory and its parts, bytes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MemoryEstimate {
    /// Worker threads the estimate is for.
    pub threads: usize,
    /// One worker's buffers for the sweep's largest case.
    pub workspace_bytes: u64,
    /// One finished case waiting to be written.
    pub result_bytes: u64,
    /// Finished cases that may wait at once.
    pub results_in_flight: u64,
    /// The whole estimate.
    pub peak_bytes: u64,
}

/// The estimated peak memory of running `sweep` on `threads` threads.
pub fn estimate(sweep: &Sweep, threads: usize) -> MemoryEstimate {
    let threads = threads.max(1).min(sweep.case_count().max(1));
    let results_in_flight =
        (reorder_window(threads) + threads * raceway_core::lanes()).min(sweep.case_count()) as u64;
    let workspace_bytes = sweep.memory().workspace_bytes;
    let result_bytes = sweep.memory().result_bytes;
    // The sample's points are held for the whole run (8 bytes per point
    // and parameter), the case lists per case.
    let sample_bytes = sweep.sample().map_or(0, |s| {
        (s.n as u64).saturating_mul(s.params.len() as u64 * 8)
    });
    // A [cases] table is held too: about 24 bytes a cell (a value and its
    // place), and the rows again in the recorded text (about 24 bytes a cell).
    let table_bytes = sweep.cases().map_or(0, |t| {
        (t.rows() as u64).saturating_mul(t.columns().len() as u64 * 48)
    });
    let per_case = (sweep.case_count() as u64).saturating_mul(PER_CASE_BYTES);
    let peak_bytes = BASE_BYTES
        .saturating_add(per_case)
        .saturating_add(sample_bytes)
        .saturating_add(table_bytes)
        .saturating_add(workspace_bytes.saturating_mul(threads as u64))
        .saturating_add(result_bytes.saturating_mul(results_in_flight));
    MemoryEstimate {
        threads,
        workspace_bytes,
        result_bytes,
        results_in_flight,
        peak_bytes,
    }
}

/// The default limit: `DEFAULT_SHARE` (75 %) of the machine's memory (the
/// smaller of the physical memory and a cgroup limit, on Linux); None where
/// neither can be read.
pub fn default_limit_bytes() -> Option<u64> {
    let total = physical_memory_bytes();
    let cgroup = cgroup_limit_bytes();
    let machine = match (total, cgroup) {
        (Some(t), Some(c)) => t.min(c),
        (t, c) => t.or(c)?,
    };
    Some((machine as f64 * DEFAULT_SHARE) as u64)
}

/// `MemTotal` of /proc/meminfo, bytes.
fn physical_memory_bytes() -> Option<u64> {
    Some(crate::store::summary::proc_kib("/proc/meminfo", "MemTotal")? * 1024)
}

/// The cgroup v2 (`memory.max`) or v1 (`memory.limit_in_bytes`) limit of
/// this process, bytes; None when unlimited or unreadable.
fn cgroup_limit_bytes() -> Option<u64> {
    [
        "/sys/fs/cgroup/memory.max",
        "/sys/fs/cgroup/memory/memory.limit_in_bytes",
    ]
    .iter()
    .filter_map(|p| std::fs::read_to_string(p).ok())
    .filter_map(|s| s.trim().parse::<u64>().ok())
    // v1 reports "unlimited" as a huge number.
    .find(|&b| b < (1 << 60))
}

/// Parses a size: bytes, or a number with K, M, G or T (powers of 1024;
/// "KiB", "MB", "g" alike), e.g. "512M", "1.5G", "2GiB".
pub fn parse_size(text: &str) -> Result<u64> {
    parse_size_message(text).map_err(|message| Error::invalid_argument("--max-memory", message))
}

/// [`parse_size`], the error as its message.
fn parse_size_message(text: &str) -> Result<u64, String> {
    let t = text.trim();
    let split = t
        .find(|c: char| !(c.is_ascii_digit() || c == '.'))
        .unwrap_or(t.len());
    let (number, unit) = t.split_at(split);
    let number: f64 = number
        .parse()
        .map_err(|_| format!("`{text}` is not a size (e.g. 8G, 512M, 2GiB, 1000000)"))?;
    let unit = unit.trim().to_ascii_lowercase();
    let scale: u64 = match unit.trim_end_matches("ib").trim_end_matches('b') {
        "" => 1,
        "k" => 1 << 10,
        "m" => 1 << 20,
        "g" => 1 << 30,
        "t" => 1 << 40,
        _ => {
            return Err(format!(
                "`{text}`: unknown unit `{unit}` (use K, M, G or T, powers of 1024)"
            ));
        }
    };
    let bytes = number * scale as f64;
    if bytes < 1.0 {
        return Err(format!("`{text}` is less than one byte"));
    }
    if bytes >= 1.8e19 {
        return Err(format!("`{text}` is too large (at most 16E: 2^64 bytes)"));
    }
    if scale == 1 && bytes.fract() != 0.0 {
        return Err(format!(
            "`{text}`: a number of bytes is whole (or give a unit: 1.5G)"
        ));
    }
    Ok(bytes as u64)
}

/// Refuses a run whose estimate exceeds `limit_bytes`, saying what would
/// bring it under: fewer threads, a shorter record, or a higher limit.
pub fn check(sweep: &Sweep, est: &MemoryEstimate, limit_bytes: u64, given: bool) -> Result<()> {
    if est.peak_bytes <= limit_bytes {
        return Ok(());
    }
    let per_thread = est.workspace_bytes.max(1);
    let workers = est.workspace_bytes.saturating_mul(est.threads as u64);
    let in_flight = est.result_bytes.saturating_mul(est.results_in_flight);
    // The program, its writers, the case lists and the sample's points.
    let fixed = est
        .peak_bytes
        .saturating_sub(workers)
        .saturating_sub(in_flight);
    let room = limit_bytes.saturating_sub(fixed.saturating_add(in_flight));
    let fits_threads = room / per_thread;
    let limit_note = if given {
        format!("the limit --max-memory {}", fmt_bytes(limit_bytes))
    } else {
        format!(
            "the default limit {} ({:.0}% of this machine's memory)",
            fmt_bytes(limit_bytes),
            DEFAULT_SHARE * 100.0
        )
    };
    let mut hints = Vec::new();
    if fits_threads >= 1 && (fits_threads as usize) < est.threads {
        hints.push(format!(
            "run on fewer threads (--threads {fits_threads} fits)"
        ));
    }
    // A shorter record helps only when the records are what is big.
    if est.workspace_bytes.saturating_mul(est.threads as u64) > BASE_BYTES {
        hints.push(
            "shorten the largest records (`record_s`, `sample_rate_hz` or `oversample`, wherever \
             the sweep sets them)"
                .to_string(),
        );
    }
    hints.push(format!(
        "raise the limit (e.g. --max-memory {}G)",
        est.peak_bytes.div_ceil(1 << 30)
    ));
    let message = format!(
        "sweep {}: this run would need about {} of memory ({} for the program, its writers and the case lists, + {} × {} \
         for the largest case's record, + {} in flight × {}), more than {limit_note}; nothing was run. \
         To fit it: {}",
        sweep.name(),
        fmt_bytes(est.peak_bytes),
        fmt_bytes(fixed),
        count(est.threads, "thread", "threads"),
        fmt_bytes(est.workspace_bytes),
        count(
            est.results_in_flight as usize,
            "finished case",
            "finished cases"
        ),
        fmt_bytes(est.result_bytes),
        hints.join(", or ")
    );
    Err(Error::OverMemory {
        needed_bytes: est.peak_bytes,
        limit_bytes,
        message,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_in_powers_of_1024() {
        let parse_size = |t| parse_size(t).map_err(|e| e.to_string());
        assert_eq!(parse_size("512M"), Ok(512 << 20));
        assert_eq!(parse_size("2GiB"), Ok(2 << 30));
        assert_eq!(parse_size("1.5g"), Ok(3 << 29));
        assert_eq!(parse_size("1000"), Ok(1000));
        assert_eq!(parse_size(" 4 KB "), Ok(4096));
        assert!(parse_size("lots").unwrap_err().contains("not a size"));
        assert!(parse_size("3X").unwrap_err().contains("unknown unit"));
        assert!(parse_size("0").unwrap_err().contains("less than one byte"));
        assert!(
            parse_size("99999999999999999999G")
                .unwrap_err()
                .contains("too large")
        );
        assert!(parse_size("1.5").unwrap_err().contains("whole"));
        assert!(matches!(
            super::parse_size("3X"),
            Err(Error::InvalidArgument { argument, .. }) if argument == "--max-memory"
        ));
    }

    #[test]
    fn the_estimate_counts_every_thread_and_the_cases_in_flight() {
        let sweep = Sweep::parse("s.toml", "name = \"s\"\n[grid]\nspeed_rpm = [600, 900]\n")
            .expect("valid");
        let one = estimate(&sweep, 1);
        let two = estimate(&sweep, 2);
        assert!(one.workspace_bytes > 0 && one.result_bytes > 0);
        // Two cases: never more threads than cases.
        assert_eq!(estimate(&sweep, 8).threads, 2);
        assert_eq!(
            two.peak_bytes - one.peak_bytes,
            one.workspace_bytes
                + one.result_bytes * (two.results_in_flight - one.results_in_flight)
        );
        let err = check(&sweep, &two, two.peak_bytes - 1, true).unwrap_err();
        assert!(
            matches!(err, Error::OverMemory { needed_bytes, limit_bytes, .. }
                if needed_bytes == two.peak_bytes && limit_bytes == two.peak_bytes - 1),
            "{err}"
        );
        let err = err.to_string();
        assert!(err.contains("--max-memory"), "{err}");
        assert!(check(&sweep, &two, two.peak_bytes, true).is_ok());
    }

    #[test]
    fn the_estimate_counts_what_grows_with_the_case_count() {
        // Issue 23: 38 MB at 10⁶ cases, 200 MB at 10⁷, against an estimate
        // that did not move. The case lists and the sample's points count.
        let small = Sweep::parse_structure(
            "s.toml",
            "name = \"s\"\n[model]\nspeed_rpm = 600\n[grid]\nload_n = { start = 1, stop = 10, num = 10 }\n",
        )
        .unwrap();
        let big = Sweep::parse_structure(
            "s.toml",
            "name = \"s\"\n[model]\nspeed_rpm = 600\n[grid]\nload_n = { start = 1, stop = 1000, num = 1000 }\n\
             defect_waves = { start = 1, stop = 1000, num = 10000 }\n",
        )
        .unwrap();
        let grow = estimate(&big, 1).peak_bytes - estimate(&small, 1).peak_bytes;
        assert_eq!(
            grow,
            (big.case_count() - small.case_count()) as u64 * PER_CASE_BYTES
        );
        let sampled = Sweep::parse_structure(
            "s.toml",
            "name = \"s\"\n[model]\nspeed_rpm = 600\n[sample]\nmethod = \"sobol\"\nn = 1000\n\
             load_n = { min = 1, max = 10 }\ndefect_waves = { min = 1, max = 10 }\n",
        )
        .unwrap();
        assert_eq!(
            estimate(&sampled, 1).peak_bytes - BASE_BYTES,
            1000 * PER_CASE_BYTES + 1000 * 2 * 8
        );
    }
}
