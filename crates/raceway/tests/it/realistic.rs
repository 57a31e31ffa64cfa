//! Realistic signals (MODEL.md §11, issue 26): the keys `cage_slip_percent`,
//! `ball_jitter_percent`, `noise_rms_ms2` and `signal_seed` through the CLI:
//! bad values refused with the key's words and nothing written; their
//! columns and the generator in the results; one jittered, noisy, slipping
//! case bitwise the same alone, in a batch at another lane, in a merged
//! 2-shard run, and after an interrupted run is resumed; two seeds differ.

use crate::common;

use std::path::Path;
use std::process::{Command, Stdio};

use arrow::array::{Array, AsArray, BooleanArray, RecordBatch};
use arrow::datatypes::{DataType, Float64Type, Int64Type};

use common::*;

/// Short records, every long table (the signal itself in waveforms).
const SOLVER_OUTPUT: &str = "[solver]\nmethod = \"rk4\"\nstep_s = 5e-6\nsettle_s = 0.02\n\
record_s = 0.05\nsample_rate_hz = 5000\noversample = 4\n\
[output]\nspectra = true\nspectra_max_hz = 1000\nwaveforms = true\npoincare = true\n";

/// The case: slip 1 %, jitter 1 %, noise 0.05 m/s², seed 3, at 1000 N.
const CASE_KEYS: &str = "speed_rpm = 600\ndefect_amplitude_um = 10\ncage_slip_percent = 1\n\
ball_jitter_percent = 1\nnoise_rms_ms2 = 0.05\n";

/// The case alone.
fn alone() -> String {
    format!("name = \"alone\"\n[model]\n{CASE_KEYS}load_n = 1000\nsignal_seed = 3\n{SOLVER_OUTPUT}")
}

/// The case as one of 8: four seeds times two loads.
fn batch() -> String {
    format!(
        "name = \"batch\"\n[model]\n{CASE_KEYS}[grid]\nsignal_seed = [1, 3, 4, 7]\n\
         load_n = [800, 1000]\n{SOLVER_OUTPUT}"
    )
}

fn run_ok(dir: &Path, args: &[&str], env: &[(&str, &str)]) {
    let o = raceway_env(dir, args, env);
    assert!(o.status.success(), "{args:?}: {}", stderr(&o));
}

/// The case_id of the case with `signal_seed` and `load_n` in `dir`.
fn case_id_of(dir: &Path, seed: i64, load_n: f64) -> i64 {
    let b = read(&dir.join("cases.parquet"));
    let seeds = b.column_by_name("signal_seed").unwrap();
    let seeds = seeds.as_primitive::<Int64Type>();
    let loads = b.column_by_name("load_n").unwrap();
    let loads = loads.as_primitive::<Float64Type>();
    let ids = b.column_by_name("case_id").unwrap();
    let ids = ids.as_primitive::<Int64Type>();
    let rows: Vec<usize> = (0..b.num_rows())
        .filter(|&r| seeds.value(r) == seed && loads.value(r) == load_n)
        .collect();
    assert_eq!(rows.len(), 1, "one case of seed {seed} at {load_n} N");
    ids.value(rows[0])
}

/// The rows of `file` in `dir` of case `id`, without the columns `drop`
/// and the file's metadata.
fn rows_of(dir: &Path, file: &str, id: i64, drop: &[&str]) -> RecordBatch {
    let b = read(&dir.join(file));
    let ids = b.column_by_name("case_id").unwrap();
    let mask: BooleanArray = ids
        .as_primitive::<Int64Type>()
        .iter()
        .map(|v| Some(v == Some(id)))
        .collect();
    let b = arrow::compute::filter_record_batch(&b, &mask).unwrap();
    let keep: Vec<usize> = (0..b.num_columns())
        .filter(|&i| !drop.contains(&b.schema().field(i).name().as_str()))
        .collect();
    without_file_metadata(b.project(&keep).unwrap())
}

/// Everything the results hold of case `id` in `dir`: its cases.parquet
/// row (every key and feature column, not case_id or wall_s), its
/// spectrum, its waveform and its Poincaré points.
fn everything_of(dir: &Path, id: i64) -> Vec<RecordBatch> {
    let mut out = vec![rows_of(dir, "cases.parquet", id, &["case_id", "wall_s"])];
    for long in ["spectra.parquet", "waveforms.parquet", "poincare.parquet"] {
        let rows = rows_of(dir, long, id, &["case_id"]);
        assert!(rows.num_rows() > 0, "{long} has rows of case {id}");
        out.push(rows);
    }
    out
}

#[test]
fn bad_signal_keys_are_refused_with_their_range_and_nothing_is_written() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let bad: &[(&str, &[&str])] = &[
        (
            "cage_slip_percent = 10",
            &["cage_slip_percent = 10 is out of range", "[0, 10)"],
        ),
        (
            "cage_slip_percent = 12",
            &["cage_slip_percent = 12 is out of range", "[0, 10)"],
        ),
        (
            "noise_rms_ms2 = -1",
            &["noise_rms_ms2 = -1 is out of range", "must be >= 0"],
        ),
        (
            "signal_seed = 1.5",
            &["`signal_seed` must be a whole number >= 0", "`1.5`"],
        ),
        (
            "signal_seed = -1",
            &["`signal_seed` must be a whole number >= 0", "`-1`"],
        ),
        (
            "ball_jitter_percent = 10\ndefect_arc_deg = 20",
            &[
                "defect_arc_deg = 20 is out of range: with ball_jitter_percent",
                "use a smaller defect_arc_deg or a smaller ball_jitter_percent",
            ],
        ),
    ];
    for (keys, words) in bad {
        let text = format!(
            "name = \"bad\"\n[model]\nspeed_rpm = 600\ndefect_amplitude_um = 10\n{keys}\n{SOLVER_OUTPUT}"
        );
        write(dir, "bad.toml", &text);
        let o = raceway(dir, &["run", "bad.toml", "--out", "o"]);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{keys}: {err}");
        assert!(
            err.contains("bad.toml:5:") || err.contains("bad.toml:6:"),
            "{keys}: placed by line: {err}"
        );
        for w in *words {
            assert!(err.contains(w), "{keys}: no {w:?} in {err}");
        }
        assert!(!dir.join("o").exists(), "{keys}: no output folder");
        assert!(!dir.join("results").exists(), "{keys}: nothing written");
    }
    // As a grid axis: the value placed and named the same way.
    let text = format!(
        "name = \"bad\"\n[model]\nspeed_rpm = 600\n[grid]\ncage_slip_percent = [0, 12]\n{SOLVER_OUTPUT}"
    );
    write(dir, "bad.toml", &text);
    let o = raceway(dir, &["run", "bad.toml", "--out", "o"]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("cage_slip_percent = 12 is out of range") && err.contains("[0, 10)"),
        "{err}"
    );
    assert!(!dir.join("o").exists(), "no output folder");
}

#[test]
fn the_signal_keys_are_columns_and_the_summary_names_the_generator() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    write(dir, "alone.toml", &alone());
    run_ok(dir, &["run", "alone.toml", "--out", "a"], &[]);
    let b = read(&dir.join("a/cases.parquet"));
    for (name, want) in [
        ("cage_slip_percent", 1.0),
        ("ball_jitter_percent", 1.0),
        ("noise_rms_ms2", 0.05),
    ] {
        let c = b.column_by_name(name).unwrap();
        assert_eq!(c.data_type(), &DataType::Float64, "{name}");
        assert_eq!(c.as_primitive::<Float64Type>().value(0), want, "{name}");
    }
    let seed = b.column_by_name("signal_seed").unwrap();
    assert_eq!(seed.data_type(), &DataType::Int64, "a whole-number column");
    assert_eq!(seed.as_primitive::<Int64Type>().value(0), 3);
    assert_eq!(seed.null_count(), 0);

    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("a/summary.json")).unwrap())
            .unwrap();
    assert_eq!(
        summary["signal_generator"].as_str(),
        Some(raceway_core::SIGNAL_GENERATOR),
        "{summary}"
    );
    assert_eq!(summary["fixed"]["signal_seed"], 3, "{summary}");

    // A seed axis: the sweep charts draw the spread over the seeds (a band
    // and a mean line, against load_n: the seeds are not the x axis), not a
    // line per seed.
    write(dir, "batch.toml", &batch());
    run_ok(dir, &["run", "batch.toml", "--out", "b"], &[]);
    run_ok(
        dir,
        &[
            "plot",
            "b",
            "--format",
            "svg",
            "--features",
            "rms_ms2",
            "--out",
            "svg",
        ],
        &[],
    );
    let svg = std::fs::read_to_string(dir.join("svg/sweep-rms_ms2.svg")).unwrap();
    assert!(
        svg.contains("mean and min–max over 4 seeds") && svg.contains("over 4 signal seeds"),
        "{svg}"
    );
    assert_eq!(svg.matches("<polygon").count(), 1, "one band: {svg}");
    assert!(svg.contains("load_n (N)"), "x is load_n: {svg}");
}

#[test]
fn a_jittered_noisy_case_is_bitwise_the_same_alone_in_a_batch_in_shards_and_after_a_resume() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    write(dir, "alone.toml", &alone());
    write(dir, "batch.toml", &batch());
    run_ok(dir, &["run", "alone.toml", "--out", "alone"], &[]);
    let reference = everything_of(&dir.join("alone"), 0);

    // In a batch of 8, at another case_id (so another lane of its batch).
    run_ok(
        dir,
        &["run", "batch.toml", "--out", "batch", "--threads", "2"],
        &[],
    );
    let id = case_id_of(&dir.join("batch"), 3, 1000.0);
    assert_ne!(id % 2, 0, "case {id}: not the first lane of a batch");
    assert_eq!(
        everything_of(&dir.join("batch"), id),
        reference,
        "in a batch"
    );

    // Two shards, merged.
    for k in ["0/2", "1/2"] {
        run_ok(dir, &["run", "batch.toml", "--shard", k], &[]);
    }
    run_ok(
        dir,
        &[
            "merge",
            "results/batch/shard-0-of-2",
            "results/batch/shard-1-of-2",
            "--out",
            "merged",
        ],
        &[],
    );
    assert_eq!(
        case_id_of(&dir.join("merged"), 3, 1000.0),
        id,
        "the same case_id"
    );
    assert_eq!(
        everything_of(&dir.join("merged"), id),
        reference,
        "in a merged 2-shard run"
    );

    // Interrupted before the case is committed (the commit of its part
    // fails: one case per part, one thread), then resumed: the case is run
    // again by the new process.
    let failed = raceway_env(
        dir,
        &["run", "batch.toml", "--out", "resumed", "--threads", "1"],
        &[
            ("RACEWAY_PART_CASES", "1"),
            ("RACEWAY_FAIL_COMMIT_AFTER", &id.to_string()),
        ],
    );
    assert_eq!(failed.status.code(), Some(2), "{}", stderr(&failed));
    assert!(!dir.join("resumed/cases.parquet").exists());
    run_ok(
        dir,
        &["run", "batch.toml", "--out", "resumed", "--resume"],
        &[],
    );
    assert_eq!(
        everything_of(&dir.join("resumed"), id),
        reference,
        "after a failed commit and a resume"
    );

    // Killed (SIGKILL) with every case committed, before the final tables,
    // then resumed: the tables are assembled from the parts.
    let mut child = Command::new(bin())
        .args(["run", "batch.toml", "--out", "killed", "--threads", "2"])
        .env("RACEWAY_ASSEMBLY_PAUSE", "cases")
        .current_dir(dir)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut pipe = std::io::BufReader::new(child.stderr.take().unwrap());
    let mut line = String::new();
    loop {
        line.clear();
        let n = std::io::BufRead::read_line(&mut pipe, &mut line).unwrap();
        assert!(n > 0, "the run ended before its assembly paused");
        if line.contains("the assembly waits") {
            break;
        }
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(
        !dir.join("killed/cases.parquet").exists(),
        "killed before the end"
    );
    run_ok(
        dir,
        &["run", "batch.toml", "--out", "killed", "--resume"],
        &[],
    );
    assert_eq!(
        everything_of(&dir.join("killed"), id),
        reference,
        "after a SIGKILL and a resume"
    );
}

#[test]
fn two_signal_seeds_give_two_signals() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    write(dir, "batch.toml", &batch());
    run_ok(dir, &["run", "batch.toml", "--out", "b"], &[]);
    let b = dir.join("b");
    let (three, four) = (case_id_of(&b, 3, 1000.0), case_id_of(&b, 4, 1000.0));
    let waveform = |id| rows_of(&b, "waveforms.parquet", id, &["case_id"]);
    assert_ne!(
        waveform(three),
        waveform(four),
        "seeds 3 and 4: other jitter and noise"
    );
    let rms = |id| {
        let r = rows_of(&b, "cases.parquet", id, &[]);
        r.column_by_name("rms_ms2")
            .unwrap()
            .as_primitive::<Float64Type>()
            .value(0)
    };
    assert_ne!(rms(three), rms(four), "seeds 3 and 4: other rms");
}
