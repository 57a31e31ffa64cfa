//! End-to-end tests of `raceway diff`: two runs of one sweep agree; a moved
//! value, a changed status, and appeared/vanished cases are reported with
//! exit 1; unreadable inputs give exit 2 with the file named.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::Output;
use std::sync::Arc;

use crate::common::raceway;
use arrow::array::{Array, ArrayRef, AsArray, Float64Array, RecordBatch};
use arrow::datatypes::Float64Type;
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;

const SWEEP: &str = "name = \"d\"\n[model]\nload_n = 1000\n[grid]\nspeed_rpm = [600, 1200]\ndefect_amplitude_um = [0, 10]\n\
[solver]\nmethod = \"rk4\"\nstep_s = 5e-6\nsettle_s = 0.01\nrecord_s = 0.05\nsample_rate_hz = 5000\noversample = 4\n";

/// Runs a sweep into `dir/out` through the library (the results are the
/// input here; `raceway diff` itself is run as a subprocess).
fn run_sweep(dir: &Path, text: &str, out: &str) -> PathBuf {
    let path = dir.join(format!("{out}.toml"));
    std::fs::write(&path, text).unwrap();
    let (sweep, text) = raceway::sweep::load_with_text(&path).unwrap();
    let out = dir.join(out);
    let report = raceway::run::run(&sweep, &raceway::run::RunOptions::new(&out, text)).unwrap();
    assert_eq!(report.failed, 0);
    out
}

fn read(path: &Path) -> RecordBatch {
    let b = ParquetRecordBatchReaderBuilder::try_new(File::open(path).unwrap()).unwrap();
    let schema = b.schema().clone();
    let batches: Vec<RecordBatch> = b.build().unwrap().map(Result::unwrap).collect();
    arrow::compute::concat_batches(&schema, &batches).unwrap()
}

fn write(path: &Path, batch: &RecordBatch) {
    let mut w = ArrowWriter::try_new(File::create(path).unwrap(), batch.schema(), None).unwrap();
    w.write(batch).unwrap();
    w.close().unwrap();
}

/// A copy of `batch` with `column` of row `row` multiplied by `factor`.
fn scaled(batch: &RecordBatch, column: &str, row: usize, factor: f64) -> RecordBatch {
    let idx = batch.schema().index_of(column).unwrap();
    let mut cols: Vec<ArrayRef> = batch.columns().to_vec();
    let old = cols[idx].as_primitive::<Float64Type>();
    let new: Float64Array = (0..old.len())
        .map(|i| {
            old.is_valid(i)
                .then(|| old.value(i) * if i == row { factor } else { 1.0 })
        })
        .collect();
    cols[idx] = Arc::new(new);
    RecordBatch::try_new(batch.schema(), cols).unwrap()
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

#[test]
fn diff_reports_moves_tolerances_and_membership() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let a = run_sweep(dir, SWEEP, "a");
    let b = run_sweep(dir, SWEEP, "b");
    let o = raceway(dir, &["diff", "a", "b"]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    assert!(text(&o).contains("4 matched"), "{}", text(&o));

    // Move one kurtosis by 1e-6 relative: out of the default tolerance,
    // within a per-column one.
    let batch = read(&b.join("cases.parquet"));
    write(
        &b.join("cases.parquet"),
        &scaled(&batch, "kurtosis", 3, 1.0 + 1e-6),
    );
    let o = raceway(dir, &["diff", "a", "b"]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let t = text(&o);
    assert!(t.contains("1 value(s) moved"), "{t}");
    assert!(t.contains("kurtosis"), "{t}");
    assert!(t.contains("speed_rpm=1200 defect_amplitude_um=10"), "{t}");
    let o = raceway(dir, &["diff", "a", "b", "--column", "kurtosis=1e-5"]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let o = raceway(dir, &["diff", "a", "b", "--json"]);
    assert_eq!(o.status.code(), Some(1));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(j["moved"][0]["column"], "kurtosis");
    assert_eq!(j["same"], false);

    // A status change is reported exactly, whatever the tolerances.
    let batch_a = read(&a.join("cases.parquet"));
    let idx = batch_a.schema().index_of("status").unwrap();
    let mut cols: Vec<ArrayRef> = batch_a.columns().to_vec();
    let status: arrow::array::StringArray = (0..batch_a.num_rows())
        .map(|i| Some(if i == 1 { "failed" } else { "ok" }))
        .collect();
    cols[idx] = Arc::new(status);
    write(
        &b.join("cases.parquet"),
        &RecordBatch::try_new(batch_a.schema(), cols).unwrap(),
    );
    let o = raceway(dir, &["diff", "a", "b", "--rtol", "1", "--json"]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(j["moved"][0]["column"], "status", "{j}");
    assert_eq!(j["moved"][0]["baseline"], "ok");
    assert_eq!(j["moved"][0]["new"], "failed");

    // A grid with one more speed and one fewer: matched by parameters, not
    // by case_id (1200 rpm moves from id 2..3 to id 0..1).
    let c = run_sweep(dir, &SWEEP.replace("[600, 1200]", "[1200, 1800]"), "c");
    let o = raceway(dir, &["diff", "a", "c", "--json"]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(j["matched"], 2);
    assert_eq!(j["moved"].as_array().unwrap().len(), 0, "{j}");
    assert_eq!(j["appeared"].as_array().unwrap().len(), 2);
    assert!(j["vanished"][0].as_str().unwrap().contains("speed_rpm=600"));
    drop(c);

    // Unreadable inputs: exit 2, the file named.
    std::fs::write(dir.join("junk.parquet"), b"not parquet").unwrap();
    let o = raceway(dir, &["diff", "a", "junk.parquet"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("junk.parquet"), "{}", text(&o));
    let bytes = std::fs::read(a.join("cases.parquet")).unwrap();
    std::fs::write(dir.join("cut.parquet"), &bytes[..bytes.len() / 2]).unwrap();
    let o = raceway(dir, &["diff", "cut.parquet", "a"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("cut.parquet"), "{}", text(&o));
    let foreign = batch.project(&[0, 1]).unwrap();
    write(&dir.join("foreign.parquet"), &foreign);
    let o = raceway(dir, &["diff", "a", "foreign.parquet"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        text(&o).contains("not a raceway cases table"),
        "{}",
        text(&o)
    );
}

#[test]
fn diff_ignoring_the_step_pairs_two_runs_at_two_steps() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    run_sweep(dir, SWEEP, "coarse");
    run_sweep(
        dir,
        &SWEEP.replace("step_s = 5e-6", "step_s = 2.5e-6"),
        "fine",
    );

    // Matched on every parameter, the two runs share no case.
    let o = raceway(dir, &["diff", "coarse", "fine", "--json"]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(j["matched"], 0);
    assert_eq!(j["appeared"].as_array().unwrap().len(), 4);

    // With the step set aside, every case pairs; what moved is named with
    // its largest relative change, and the steps are shown side by side.
    let o = raceway(
        dir,
        &["diff", "coarse", "fine", "--ignore", "step_s", "--json"],
    );
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(j["matched"], 4, "{j}");
    assert!(j["appeared"].as_array().unwrap().is_empty());
    assert!(j["vanished"].as_array().unwrap().is_empty());
    assert_eq!(j["ignored"][0]["key"], "step_s");
    assert_eq!(j["ignored"][0]["baseline"], serde_json::json!(["5e-6"]));
    assert_eq!(j["ignored"][0]["new"], serde_json::json!(["2.5e-6"]));
    let columns = j["columns_moved"].as_array().unwrap();
    // Halving the step doubles the steps taken: that column moves in every case.
    let steps = columns.iter().find(|c| c["column"] == "steps").unwrap();
    assert_eq!(steps["cases"], 4);
    assert!(
        (steps["max_rel_diff"].as_f64().unwrap() - 0.5).abs() < 1e-3,
        "{steps}"
    );
    for c in columns {
        assert!(c["max_rel_diff"].as_f64().is_some_and(|x| x > 1e-9), "{c}");
    }
    let moved = j["moved"].as_array().unwrap();
    assert!(
        moved
            .iter()
            .all(|m| m["ignored"]["step_s"] == serde_json::json!(["5e-6", "2.5e-6"])),
        "{j}"
    );

    // "Did halving the step move a feature beyond 1e-4?" is one command: the
    // solver statistics are loosened, the features held to 1e-4.
    let o = raceway(
        dir,
        &[
            "diff",
            "coarse",
            "fine",
            "--ignore",
            "step_s",
            "--rtol",
            "1e-4",
            "--column",
            "steps=1",
            "--column",
            "rhs_evals=1",
        ],
    );
    let t = text(&o);
    assert!(
        t.contains("ignored when matching: step_s [s]: baseline 5e-6, new 2.5e-6"),
        "{t}"
    );
    let features_moved = moved
        .iter()
        .filter(|m| !["steps", "rhs_evals"].contains(&m["column"].as_str().unwrap()))
        .any(|m| m["rel_diff"].as_f64().is_some_and(|r| r > 1e-4));
    assert_eq!(
        o.status.code(),
        Some(if features_moved { 1 } else { 0 }),
        "{t}"
    );

    // A key that is not a parameter is an error naming the fix.
    let o = raceway(dir, &["diff", "coarse", "fine", "--ignore", "kurtosis"]);
    assert_eq!(o.status.code(), Some(2));
    let t = text(&o);
    assert!(
        t.contains("`kurtosis` is not a parameter") && t.contains("--column kurtosis=RTOL"),
        "{t}"
    );
    let o = raceway(dir, &["diff", "coarse", "fine", "--ignore", "step"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("did you mean `step_s`?"), "{}", text(&o));
}

/// `--ignore` takes one key per occurrence (repeatable) or a
/// comma-separated list, and never swallows the folders after it, in any
/// argument order (issue 23, point 4: `diff --ignore step_s A B` said the
/// folders were missing).
#[test]
fn diff_ignore_works_in_every_argument_order() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    run_sweep(dir, SWEEP, "coarse");
    run_sweep(
        dir,
        &SWEEP
            .replace("step_s = 5e-6", "step_s = 2.5e-6")
            .replace("record_s = 0.05", "record_s = 0.06"),
        "fine",
    );
    let ignored = |args: &[&str]| -> Vec<String> {
        let mut all = vec!["diff", "--json"];
        all.extend_from_slice(args);
        let o = raceway(dir, &all);
        assert!(
            matches!(o.status.code(), Some(0 | 1)),
            "{args:?}: {}",
            text(&o)
        );
        let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(j["matched"], 4, "{args:?}: every case pairs: {j}");
        j["ignored"]
            .as_array()
            .unwrap()
            .iter()
            .map(|k| k["key"].as_str().unwrap().to_string())
            .collect()
    };
    let both = ["step_s", "record_s"];
    for args in [
        &[
            "--ignore", "step_s", "--ignore", "record_s", "coarse", "fine",
        ][..],
        &["--ignore", "step_s,record_s", "coarse", "fine"],
        &[
            "coarse", "--ignore", "step_s", "fine", "--ignore", "record_s",
        ],
        &["coarse", "fine", "--ignore", "step_s,record_s"],
        &["coarse", "--ignore=step_s,record_s", "fine"],
    ] {
        assert_eq!(ignored(args), both, "{args:?}");
    }
    // One key ignored before the folders: the record still differs, so
    // nothing pairs, but the folders are read (not taken for keys).
    let o = raceway(dir, &["diff", "--ignore", "step_s", "coarse", "fine"]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(text(&o).contains("step_s"), "{}", text(&o));
}

/// `raceway diff` in `dir` with GITHUB_ACTIONS and GITHUB_STEP_SUMMARY
/// set as given (and removed otherwise, whatever the test's environment).
fn diff_in_ci(dir: &Path, args: &[&str], github: Option<&Path>) -> Output {
    let mut c = std::process::Command::new(crate::common::bin());
    c.arg("diff").args(args).current_dir(dir);
    c.env_remove("GITHUB_ACTIONS")
        .env_remove("GITHUB_STEP_SUMMARY");
    if let Some(summary) = github {
        c.env("GITHUB_ACTIONS", "true")
            .env("GITHUB_STEP_SUMMARY", summary);
    }
    c.output().unwrap()
}

/// The test cases of a JUnit report: (classname, name, failure message).
fn junit_cases(
    xml: &str,
) -> (
    roxmltree::Document<'_>,
    Vec<(String, String, Option<String>)>,
) {
    let doc = roxmltree::Document::parse(xml).unwrap();
    let cases = doc
        .descendants()
        .filter(|n| n.has_tag_name("testcase"))
        .map(|n| {
            let failure = n
                .children()
                .find(|c| c.has_tag_name("failure"))
                .map(|f| f.attribute("message").unwrap().to_string());
            (
                n.attribute("classname").unwrap().to_string(),
                n.attribute("name").unwrap().to_string(),
                failure,
            )
        })
        .collect();
    (doc, cases)
}

/// The rows of every table in a Markdown text (cells as plain text), the
/// header row first, as pulldown-cmark parses them with tables on.
fn markdown_tables(md: &str) -> Vec<Vec<Vec<String>>> {
    use pulldown_cmark::{Event, Options, Parser, Tag, TagEnd};
    let mut tables = Vec::new();
    let mut row: Vec<String> = Vec::new();
    for event in Parser::new_ext(md, Options::ENABLE_TABLES) {
        match event {
            Event::Start(Tag::Table(_)) => tables.push(Vec::new()),
            Event::Start(Tag::TableCell) => row.push(String::new()),
            Event::Text(t) | Event::Code(t) => {
                if let Some(cell) = row.last_mut() {
                    cell.push_str(&t);
                }
            }
            Event::End(TagEnd::TableHead | TagEnd::TableRow) => {
                let t: &mut Vec<Vec<String>> = tables.last_mut().unwrap();
                t.push(std::mem::take(&mut row));
            }
            _ => {}
        }
    }
    tables
}

#[test]
fn diff_speaks_junit_markdown_and_github_for_ci_pages() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    run_sweep(dir, SWEEP, "a");
    let b = run_sweep(dir, SWEEP, "b");
    let compared = 2 + raceway::analysis::diff::compared_columns().len();
    assert_eq!(compared, 36);

    // The same pair: every compared column a passing test case.
    let o = diff_in_ci(dir, &["a", "b", "--format", "junit"], None);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let xml = String::from_utf8(o.stdout).unwrap();
    let (doc, cases) = junit_cases(&xml);
    assert_eq!(doc.root_element().tag_name().name(), "testsuites");
    assert_eq!(doc.root_element().attribute("failures"), Some("0"));
    assert_eq!(cases.len(), compared);
    assert!(cases.iter().all(|c| c.2.is_none()));
    assert!(cases.iter().any(|c| c.1 == "bpfo_peak_amp_ms2"));

    // Two columns moved in one case, and one case appeared, one vanished.
    let batch = read(&b.join("cases.parquet"));
    let moved = scaled(
        &scaled(&batch, "kurtosis", 3, 1.0 + 1e-6),
        "rms_ms2",
        3,
        1.5,
    );
    write(&b.join("cases.parquet"), &moved);
    let o = diff_in_ci(dir, &["a", "b", "--format", "junit"], None);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let xml = String::from_utf8(o.stdout).unwrap();
    let (doc, cases) = junit_cases(&xml);
    assert_eq!(doc.root_element().attribute("failures"), Some("2"), "{xml}");
    let mut failed: Vec<&str> = cases
        .iter()
        .filter(|c| c.2.is_some())
        .map(|c| c.1.as_str())
        .collect();
    failed.sort_unstable();
    assert_eq!(failed, ["kurtosis", "rms_ms2"]);
    let rms = cases.iter().find(|c| c.1 == "rms_ms2").unwrap();
    let message = rms.2.as_deref().unwrap();
    for needle in [
        "worst: speed_rpm=1200 defect_amplitude_um=10",
        "baseline ",
        "new ",
        "rtol 1e-9",
    ] {
        assert!(message.contains(needle), "{needle:?} in {message}");
    }
    let c = run_sweep(dir, &SWEEP.replace("[600, 1200]", "[1200, 1800]"), "c");
    let o = diff_in_ci(dir, &["a", "c", "--format", "junit"], None);
    let (_, cases) = junit_cases(std::str::from_utf8(&o.stdout).unwrap());
    let count = |class: &str| {
        cases
            .iter()
            .filter(|c| c.0 == class && c.2.is_some())
            .count()
    };
    assert_eq!(
        (
            count("raceway.diff.appeared"),
            count("raceway.diff.vanished")
        ),
        (2, 2)
    );
    assert_eq!(cases.len(), compared + 4);
    drop(c);

    // Markdown: a summary line and a table of the moved columns, worst first.
    let o = diff_in_ci(dir, &["a", "b", "--format", "markdown"], None);
    assert_eq!(o.status.code(), Some(1));
    let md = String::from_utf8(o.stdout).unwrap();
    assert!(
        md.contains("2 of 36 columns moved beyond tolerance (in 1 of 4 matched cases)"),
        "{md}"
    );
    let tables = markdown_tables(&md);
    assert_eq!(tables.len(), 1, "{md}");
    assert_eq!(tables[0][0][0], "column");
    let columns: Vec<&str> = tables[0][1..].iter().map(|r| r[0].as_str()).collect();
    assert_eq!(columns, ["rms_ms2", "kurtosis"], "{md}");
    assert_eq!(tables[0][1][1], "1");

    // --json and --format json are one; they cannot be given together.
    let j1 = diff_in_ci(dir, &["a", "b", "--json"], None).stdout;
    assert_eq!(
        j1,
        diff_in_ci(dir, &["a", "b", "--format", "json"], None).stdout
    );
    let o = diff_in_ci(dir, &["a", "b", "--json", "--format", "junit"], None);
    assert_eq!(o.status.code(), Some(2));

    // GitHub Actions: the text report, the job summary appended, ::error lines.
    let summary = dir.join("step-summary.md");
    std::fs::write(&summary, "earlier step\n").unwrap();
    let o = diff_in_ci(dir, &["a", "b"], Some(&summary));
    assert_eq!(o.status.code(), Some(1));
    let out = String::from_utf8(o.stdout).unwrap();
    assert!(out.contains("result: DIFFERENT"), "{out}");
    let errors: Vec<&str> = out.lines().filter(|l| l.starts_with("::error")).collect();
    assert_eq!(errors.len(), 2, "{out}");
    assert!(errors[0].starts_with("::error title=raceway diff::rms_ms2 moved in 1 case"));
    let written = std::fs::read_to_string(&summary).unwrap();
    assert!(
        written.starts_with("earlier step\n### raceway diff: DIFFERENT"),
        "{written}"
    );
    assert_eq!(markdown_tables(&written).len(), 1);
    // An explicit format is what it says: no summary, no annotations.
    std::fs::remove_file(&summary).unwrap();
    let o = diff_in_ci(dir, &["a", "b", "--format", "junit"], Some(&summary));
    assert!(!String::from_utf8(o.stdout).unwrap().contains("::error"));
    assert!(!summary.exists());
    // Outside GitHub Actions: nothing but the report.
    let o = diff_in_ci(dir, &["a", "b"], None);
    assert!(!String::from_utf8(o.stdout).unwrap().contains("::error"));
    assert!(!summary.exists());
}
