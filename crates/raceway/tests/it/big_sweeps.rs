//! Big sweeps speak and stay within memory: the validation reports its
//! progress, `plan` streams (text and JSON), and a run whose estimated peak
//! memory is above the limit is refused before it touches anything.

use crate::common;

use common::{raceway, raceway_env, stderr, write};

/// 20 000 cases (a 4-axis grid), validated in well under a second.
const WIDE: &str = "name = \"wide\"\n[grid]\n\
speed_rpm = [600, 700, 800, 900, 1000, 1100, 1200, 1300, 1400, 1500]\n\
load_n = [100, 200, 300, 400, 500, 600, 700, 800, 900, 1000]\n\
defect_arc_deg = [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20]\n\
radial_clearance_um = [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]\n";

#[test]
fn validation_reports_progress_and_plan_streams_every_case() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    write(dir, "wide.toml", WIDE);
    // Progress lines forced from the start (a real run waits a second).
    let o = raceway_env(
        dir,
        &["plan", "wide.toml"],
        &[("RACEWAY_PROGRESS_AFTER_MS", "0")],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(err.contains("raceway: validating 20000 cases:"), "{err}");
    assert!(err.contains("raceway: validated 20000 cases in"), "{err}");
    let text = String::from_utf8(o.stdout).unwrap();
    assert!(text.contains("memory: about "), "{text}");
    let table: Vec<&str> = text
        .lines()
        .skip_while(|l| !l.starts_with("case_id"))
        .collect();
    assert_eq!(table.len(), 1 + 20_000, "header and one row per case");
    assert_eq!(
        table[0].split_whitespace().collect::<Vec<_>>(),
        [
            "case_id",
            "speed_rpm",
            "load_n",
            "defect_arc_deg",
            "radial_clearance_um"
        ]
    );
    // Right-aligned under the widest value: every row as wide as the header.
    assert!(table.iter().all(|l| l.len() == table[0].len()), "aligned");
    assert_eq!(
        table[20_000].split_whitespace().collect::<Vec<_>>(),
        ["19999", "1500", "1000", "20", "10"]
    );

    // A validation shorter than the delay says nothing (the delay raised so
    // that a loaded machine's slow validation cannot make it speak).
    let quiet = raceway_env(
        dir,
        &["plan", "wide.toml"],
        &[("RACEWAY_PROGRESS_AFTER_MS", "600000")],
    );
    assert!(!stderr(&quiet).contains("validating"), "{}", stderr(&quiet));

    let o = raceway(dir, &["plan", "--json", "wide.toml"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let plan: serde_json::Value = serde_json::from_slice(&o.stdout).expect("valid JSON");
    let cases = plan["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 20_000);
    assert_eq!(plan["case_count"], 20_000);
    assert_eq!(
        cases[19_999],
        serde_json::json!({"case_id": 19_999, "speed_rpm": 1500.0, "load_n": 1000.0,
            "defect_arc_deg": 20.0, "radial_clearance_um": 10.0})
    );
    assert!(plan["memory"]["peak_bytes_estimate"].as_u64().unwrap() > 0);
}

#[test]
fn plan_of_a_sweep_with_no_axes_is_valid_json() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    write(
        dir,
        "one.toml",
        "name = \"one\"\n[model]\nspeed_rpm = 600\n",
    );
    let o = raceway(dir, &["plan", "--json", "one.toml"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let plan: serde_json::Value = serde_json::from_slice(&o.stdout).expect("valid JSON");
    assert_eq!(plan["cases"], serde_json::json!([{"case_id": 0}]));
}

#[test]
fn a_run_above_the_memory_limit_is_refused_before_it_touches_anything() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    // 10 s records at 20 kHz, q = 10: about 160 MB per thread.
    write(
        dir,
        "long.toml",
        "name = \"long\"\n[grid]\nspeed_rpm = [600, 900]\n[solver]\nrecord_s = 10\n",
    );
    let o = raceway(
        dir,
        &[
            "run",
            "long.toml",
            "--out",
            "r",
            "--threads",
            "2",
            "--max-memory",
            "100M",
        ],
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(err.contains("would need about"), "{err}");
    assert!(
        err.contains("more than the limit --max-memory 100 MiB"),
        "{err}"
    );
    assert!(
        err.contains("record_s"),
        "names the setting to change: {err}"
    );
    assert!(err.contains("--max-memory"), "{err}");
    assert!(!dir.join("r").exists(), "nothing was created");

    // A malformed size is refused by the argument parser.
    let o = raceway(dir, &["run", "long.toml", "--max-memory", "lots"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("not a size"), "{}", stderr(&o));
}

#[test]
fn a_closed_stderr_does_not_stop_a_run_or_a_plan() {
    use std::process::{Command, Stdio};
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    write(dir, "k.toml", common::SWEEP);
    for args in [
        vec!["run", "k.toml", "--out", "r", "--threads", "2"],
        vec!["plan", "k.toml"],
    ] {
        let mut child = Command::new(common::bin())
            .args(&args)
            // Progress lines from the start: stderr is written at once.
            .env("RACEWAY_PROGRESS_AFTER_MS", "0")
            .current_dir(dir)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        drop(child.stderr.take()); // the reader goes away: EPIPE on stderr
        let status = child.wait().unwrap();
        assert_eq!(status.code(), Some(0), "{args:?}");
    }
    assert!(dir.join("r/cases.parquet").exists());
}

/// Issue 23, point 12: `settle_s = 1e9` planned and ran with no word of
/// its cost. The plan and the run's start line state the estimated time;
/// beyond a week of wall time the run is refused without --allow-long,
/// naming the estimate, the bound and the flag; a long but ordinary run
/// (one case with settle_s = 100) is not.
#[test]
fn the_run_time_is_estimated_and_a_slip_in_settle_s_is_refused_without_allow_long() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    write(
        dir,
        "slip.toml",
        "name = \"slip\"\n[model]\nspeed_rpm = 600\n[solver]\nsettle_s = 1e9\n",
    );
    let o = raceway(dir, &["plan", "slip.toml", "--threads", "2"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("time: about 1.7 years of CPU, 1.7 years on 1 thread (an estimate); above the bound of 7.0 days: `raceway run` refuses it without --allow-long"),
        "{text}"
    );
    let o = raceway(dir, &["plan", "--json", "slip.toml"]);
    let plan: serde_json::Value = serde_json::from_slice(&o.stdout).expect("valid JSON");
    assert_eq!(plan["time"]["needs_allow_long"], true);
    assert!(plan["time"]["cpu_s_estimate"].as_f64().unwrap() > 3e7);

    let o = raceway(dir, &["run", "slip.toml", "--out", "r"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(
        err.contains("sweep slip: this run would take about 1.7 years of CPU"),
        "{err}"
    );
    for word in [
        "more than the bound of 7.0 days",
        "settle_s",
        "--allow-long",
    ] {
        assert!(err.contains(word), "{word}: {err}");
    }
    assert!(!dir.join("r").exists(), "nothing was created");

    // 100 s of settling: long, planned and not refused.
    write(
        dir,
        "settle.toml",
        "name = \"settle\"\n[model]\nspeed_rpm = 600\n[solver]\nsettle_s = 100\n",
    );
    let o = raceway(dir, &["plan", "settle.toml"]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("time: about 5.") && !text.contains("--allow-long"),
        "{text}"
    );

    // The start line of a run says its estimate.
    write(dir, "k.toml", common::SWEEP);
    let o = raceway(dir, &["run", "k.toml", "--out", "k", "--threads", "1"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("on 1 thread -> k; about ") && stderr(&o).contains("(an estimate)"),
        "{}",
        stderr(&o)
    );
}

/// `--threads 1` limits the validation too (issue 23: 198 % CPU): while a
/// big sweep validates, the process has its main thread and one worker.
#[test]
fn validation_uses_at_most_the_threads_asked_for() {
    use std::io::{BufRead, BufReader};
    use std::process::{Command, Stdio};
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    // 10⁶ cases: seconds of validation, far more than reading /proc takes.
    write(
        dir,
        "big.toml",
        "name = \"big\"\n[grid]\nspeed_rpm = { start = 600, stop = 1599, step = 1 }\n\
         load_n = { start = 100, stop = 1099, step = 1 }\n",
    );
    let mut child = Command::new(common::bin())
        .args(["plan", "big.toml", "--threads", "1"])
        .env("RACEWAY_PROGRESS_AFTER_MS", "0")
        .current_dir(dir)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stderr.take().unwrap()).lines();
    let first = lines.next().unwrap().unwrap();
    assert!(first.contains("validating 1000000 cases"), "{first}");
    let status = std::fs::read_to_string(format!("/proc/{}/status", child.id())).unwrap();
    let threads: usize = status
        .lines()
        .find_map(|l| l.strip_prefix("Threads:"))
        .unwrap()
        .trim()
        .parse()
        .unwrap();
    drop(lines);
    let _ = child.kill();
    let _ = child.wait();
    assert!(
        threads <= 2,
        "{threads} threads while validating on --threads 1"
    );
}
