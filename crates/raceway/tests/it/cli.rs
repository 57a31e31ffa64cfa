//! End-to-end tests of the `raceway` binary: run it on small sweeps (short
//! records so that each case takes milliseconds) and read its Parquet and
//! JSON outputs back.

use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};

use crate::common::{raceway, stderr};
use arrow::array::{Array, AsArray, RecordBatch};
use arrow::datatypes::{DataType, Float64Type, Int64Type};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use sha2::{Digest, Sha256};

/// Fast solver settings: 0.05 s records at 5 kHz, RK4 at 5 µs.
const FAST: &str = "[solver]\nmethod = \"rk4\"\nstep_s = 5e-6\nsettle_s = 0.01\nrecord_s = 0.05\nsample_rate_hz = 5000\noversample = 4\n";

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

/// All rows of a Parquet file as one batch, its key-value metadata, and the
/// Arrow schema's field units.
struct Table {
    batch: RecordBatch,
    kv: BTreeMap<String, String>,
}

impl Table {
    fn read(path: &Path) -> Table {
        let builder = ParquetRecordBatchReaderBuilder::try_new(File::open(path).unwrap()).unwrap();
        let kv = builder
            .metadata()
            .file_metadata()
            .key_value_metadata()
            .map(|kvs| {
                kvs.iter()
                    .map(|kv| (kv.key.clone(), kv.value.clone().unwrap_or_default()))
                    .collect()
            })
            .unwrap_or_default();
        let schema = builder.schema().clone();
        let batches: Vec<RecordBatch> = builder.build().unwrap().map(Result::unwrap).collect();
        let batch = arrow::compute::concat_batches(&schema, &batches).unwrap();
        Table { batch, kv }
    }

    fn rows(&self) -> usize {
        self.batch.num_rows()
    }

    fn unit(&self, column: &str) -> Option<String> {
        let schema = self.batch.schema();
        let field = schema.field_with_name(column).unwrap();
        field.metadata().get("unit").cloned()
    }

    fn f64s(&self, column: &str) -> Vec<Option<f64>> {
        let a = self.batch.column_by_name(column).unwrap();
        assert_eq!(a.data_type(), &DataType::Float64, "{column}");
        a.as_primitive::<Float64Type>().iter().collect()
    }

    fn f64s_ok(&self, column: &str) -> Vec<f64> {
        self.f64s(column)
            .into_iter()
            .map(|v| v.unwrap_or_else(|| panic!("null in {column}")))
            .collect()
    }

    fn i64s(&self, column: &str) -> Vec<Option<i64>> {
        let a = self.batch.column_by_name(column).unwrap();
        assert_eq!(a.data_type(), &DataType::Int64, "{column}");
        a.as_primitive::<Int64Type>().iter().collect()
    }

    fn strs(&self, column: &str) -> Vec<Option<String>> {
        let a = self.batch.column_by_name(column).unwrap();
        a.as_string::<i32>()
            .iter()
            .map(|s| s.map(str::to_string))
            .collect()
    }

    /// The batch without the `wall_s` column (the only one allowed to
    /// differ between two runs).
    fn without_wall_time(&self) -> RecordBatch {
        let keep: Vec<usize> = (0..self.batch.num_columns())
            .filter(|&i| self.batch.schema().field(i).name() != "wall_s")
            .collect();
        self.batch.project(&keep).unwrap()
    }
}

fn files_in(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

const GRID: &str = "name = \"grid-test\"\ndescription = \"three axes\"\n\
[model]\nball_mass_kg = 0.03\ndefect_profile = \"flat\"\n\
[grid]\nspeed_rpm = [600, 1200]\ndefect_amplitude_um = [0, 5, 10]\nload_n = { start = 500, stop = 1000, num = 2 }\n\
[output]\nspectra = true\nspectra_max_hz = 400\n";

#[test]
fn grid_sweep_rows_order_parameters_units_and_summary() {
    let tmp = tempfile::tempdir().unwrap();
    let text = format!("{GRID}{FAST}");
    write(tmp.path(), "grid.toml", &text);
    let out = raceway(tmp.path(), &["run", "grid.toml", "--threads", "2"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let dir = tmp.path().join("results/grid-test");
    assert_eq!(
        files_in(&dir),
        [
            "cases.parquet",
            "manifest.json",
            "spectra.parquet",
            "summary.json"
        ],
        "no temporary files or parts may remain"
    );

    let cases = Table::read(&dir.join("cases.parquet"));
    // Row count = product of the axis lengths.
    assert_eq!(cases.rows(), 2 * 3 * 2);
    let ids: Vec<i64> = cases
        .i64s("case_id")
        .into_iter()
        .map(Option::unwrap)
        .collect();
    assert_eq!(ids, (0..12).collect::<Vec<i64>>());
    // Expansion order: the last axis fastest; values round-trip exactly.
    let mut expect = Vec::new();
    for speed in [600.0, 1200.0] {
        for amp in [0.0, 5.0, 10.0] {
            for load in [500.0, 1000.0] {
                expect.push((speed, amp, load));
            }
        }
    }
    let got: Vec<(f64, f64, f64)> = cases
        .f64s_ok("speed_rpm")
        .into_iter()
        .zip(cases.f64s_ok("defect_amplitude_um"))
        .zip(cases.f64s_ok("load_n"))
        .map(|((s, a), l)| (s, a, l))
        .collect();
    assert_eq!(got, expect);
    // Fixed and default parameters are columns too.
    assert!(cases.f64s_ok("ball_mass_kg").iter().all(|&m| m == 0.03));
    assert!(
        cases
            .f64s_ok("pitch_diameter_mm")
            .iter()
            .all(|&d| d == 57.5)
    );
    assert!(cases.i64s("n_balls").iter().all(|&n| n == Some(7)));
    assert!(cases.i64s("oversample").iter().all(|&n| n == Some(4)));
    assert!(cases.f64s_ok("step_s").iter().all(|&h| h == 5e-6));
    assert!(cases.f64s("rtol").iter().all(Option::is_none));
    assert!(
        cases
            .strs("defect_profile")
            .iter()
            .all(|s| s.as_deref() == Some("flat"))
    );
    assert!(
        cases
            .strs("method")
            .iter()
            .all(|s| s.as_deref() == Some("rk4"))
    );
    assert!(
        cases
            .strs("status")
            .iter()
            .all(|s| s.as_deref() == Some("ok"))
    );
    assert!(cases.strs("error").iter().all(Option::is_none));
    // Features: present, physical, and unit-tagged.
    let bpfo = cases.f64s_ok("bpfo_hz");
    assert!((bpfo[0] - 2.43703 * 10.0).abs() < 1e-3, "{}", bpfo[0]);
    assert!(cases.f64s_ok("rms_ms2").iter().all(|&r| r > 0.0));
    assert!(cases.i64s("steps").iter().all(|s| s.unwrap() > 0));
    assert!(cases.f64s_ok("wall_s").iter().all(|&w| w >= 0.0));
    for (column, unit) in [
        ("speed_rpm", "rpm"),
        ("defect_amplitude_um", "um"),
        ("load_n", "N"),
        ("step_s", "s"),
        ("bpfo_peak_amp_ms2", "m/s^2"),
        ("env_bpfo_amp_ms2sq", "(m/s^2)^2"),
        ("wall_s", "s"),
    ] {
        assert_eq!(cases.unit(column).as_deref(), Some(unit), "{column}");
    }
    // File metadata: name, hash of the file, version.
    let sha = Sha256::digest(text.as_bytes())
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect::<String>();
    assert_eq!(cases.kv["raceway.sweep_name"], "grid-test");
    assert_eq!(cases.kv["raceway.sweep_sha256"], sha);
    assert_eq!(cases.kv["raceway.version"], env!("CARGO_PKG_VERSION"));

    // Spectra: long format, ok cases only, up to spectra_max_hz.
    let spectra = Table::read(&dir.join("spectra.parquet"));
    let freq = spectra.f64s_ok("freq_hz");
    let sid: Vec<i64> = spectra
        .i64s("case_id")
        .into_iter()
        .map(Option::unwrap)
        .collect();
    // 0.05 s records: 20 Hz bins, 0..=400 Hz is 21 bins per case.
    assert_eq!(spectra.rows(), 12 * 21);
    assert!(freq.iter().all(|&f| (0.0..=400.0 + 1e-9).contains(&f)));
    assert!(
        sid.windows(2).all(|w| w[0] <= w[1]),
        "spectra in case_id order"
    );
    assert_eq!(spectra.unit("amp_ms2").as_deref(), Some("m/s^2"));
    assert_eq!(spectra.kv["raceway.sweep_sha256"], sha);

    // Summary.
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["name"], "grid-test");
    assert_eq!(summary["description"], "three axes");
    assert_eq!(summary["sweep_sha256"], sha.as_str());
    assert_eq!(summary["cases"]["total"], 12);
    assert_eq!(summary["cases"]["ok"], 12);
    assert_eq!(summary["cases"]["failed"], 0);
    assert_eq!(summary["threads"], 2);
    assert_eq!(summary["axes"].as_array().unwrap().len(), 3);
    assert_eq!(summary["axes"][2]["key"], "load_n");
    assert_eq!(
        summary["axes"][2]["values"],
        serde_json::json!([500.0, 1000.0])
    );
    let rms = cases.f64s_ok("rms_ms2");
    let max_rms = rms.iter().cloned().fold(f64::MIN, f64::max);
    let features = summary["features"].as_array().unwrap();
    let rms_entry = features.iter().find(|f| f["name"] == "rms_ms2").unwrap();
    assert_eq!(rms_entry["max"], max_rms);
    assert_eq!(rms_entry["unit"], "m/s^2");
    assert_eq!(features[0]["name"], "bpfo_hz", "features in column order");
    assert!(summary["started_at"].as_str().unwrap().ends_with('Z'));
    assert!(summary["throughput_cases_per_s"].as_f64().unwrap() > 0.0);
    assert!(summary["git_commit"].as_str().is_some());
}

#[test]
fn two_runs_give_identical_values() {
    let tmp = tempfile::tempdir().unwrap();
    write(tmp.path(), "grid.toml", &format!("{GRID}{FAST}"));
    for (out, threads) in [("a", "1"), ("b", "2")] {
        let o = raceway(
            tmp.path(),
            &["run", "grid.toml", "--out", out, "--threads", threads],
        );
        assert!(o.status.success(), "{}", stderr(&o));
    }
    let a = Table::read(&tmp.path().join("a/cases.parquet"));
    let b = Table::read(&tmp.path().join("b/cases.parquet"));
    assert_eq!(a.without_wall_time(), b.without_wall_time());
    let sa = Table::read(&tmp.path().join("a/spectra.parquet"));
    let sb = Table::read(&tmp.path().join("b/spectra.parquet"));
    assert_eq!(sa.batch, sb.batch);
}

#[test]
fn a_diverging_case_fails_alone_and_the_exit_code_says_so() {
    let tmp = tempfile::tempdir().unwrap();
    // At 1 kHz and oversample 1 the internal period is 1 ms: both steps
    // divide it, but RK4 at 1 ms is far above its stability limit.
    write(
        tmp.path(),
        "diverge.toml",
        "name = \"diverge\"\n[model]\nspeed_rpm = 600\n\
         [solver]\nmethod = \"rk4\"\nsettle_s = 0.01\nrecord_s = 0.1\nsample_rate_hz = 1000\noversample = 1\n\
         [grid]\nstep_s = [1e-5, 1e-3]\nload_n = [800, 1000]\n",
    );
    let out = raceway(tmp.path(), &["run", "diverge.toml"]);
    assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
    let dir = tmp.path().join("results/diverge");
    let cases = Table::read(&dir.join("cases.parquet"));
    assert_eq!(cases.rows(), 4);
    let status: Vec<String> = cases
        .strs("status")
        .into_iter()
        .map(Option::unwrap)
        .collect();
    assert_eq!(status, ["ok", "ok", "failed", "failed"]);
    let errors = cases.strs("error");
    assert!(errors[0].is_none() && errors[1].is_none());
    let message = errors[2].as_deref().unwrap();
    assert!(message.contains("diverged"), "{message}");
    assert!(message.contains("stability limit"), "{message}");
    let rms = cases.f64s("rms_ms2");
    assert!(rms[0].is_some() && rms[1].is_some());
    assert!(
        rms[2].is_none() && rms[3].is_none(),
        "no garbage for failed cases"
    );
    assert!(cases.i64s("steps")[3].is_none());
    assert_eq!(cases.f64s_ok("step_s"), [1e-5, 1e-5, 1e-3, 1e-3]);

    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["cases"]["failed"], 2);
    assert_eq!(summary["cases"]["ok"], 2);
    assert_eq!(summary["failures"][0]["case_id"], 2);
    assert!(
        summary["failures"][0]["error"]
            .as_str()
            .unwrap()
            .contains("diverged")
    );
    // No spectra asked for: no spectra file.
    assert_eq!(
        files_in(&dir),
        ["cases.parquet", "manifest.json", "summary.json"]
    );
}

/// Runs an invalid sweep: exit status 2, the message on stderr, nothing
/// written.
fn rejected(name: &str, text: &str) -> String {
    let tmp = tempfile::tempdir().unwrap();
    write(tmp.path(), name, text);
    let out = raceway(tmp.path(), &["run", name]);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("nothing was run"), "{err}");
    assert_eq!(
        files_in(tmp.path()),
        [name],
        "nothing may be written: {err}"
    );
    // `plan` rejects it the same way.
    let out = raceway(tmp.path(), &["plan", name]);
    assert_eq!(out.status.code(), Some(2));
    err
}

#[test]
fn malformed_toml_is_rejected_with_its_position() {
    let err = rejected(
        "broken.toml",
        "name = \"broken\"\n[model]\nspeed_rpm = 600 rpm\nload_n = 1000\n",
    );
    assert!(err.contains("broken.toml:3:"), "{err}");
}

#[test]
fn misspelled_key_is_rejected_with_a_suggestion() {
    // The same file .ci/schema-check gives check-jsonschema.
    let err = rejected(
        "typo.toml",
        include_str!("../../../../tests/schema/rejected/misspelled-key.toml"),
    );
    assert!(err.contains("typo.toml:4:1"), "{err}");
    assert!(
        err.contains("unknown key `defect_amplitud_um` in [model]"),
        "{err}"
    );
    assert!(err.contains("did you mean `defect_amplitude_um`?"), "{err}");
}

#[test]
fn physically_invalid_values_are_rejected_naming_case_and_parameter() {
    let err = rejected(
        "bad.toml",
        &format!(
            "name = \"bad\"\n[model]\nspeed_rpm = 600\n[grid]\nload_n = [1000, -5]\nradial_clearance_um = [12]\n{FAST}"
        ),
    );
    assert!(err.contains("bad.toml:5:1"), "{err}");
    assert!(
        err.contains("case 1 (load_n = -5, radial_clearance_um = 12)"),
        "{err}"
    );
    assert!(
        err.contains("load_n = -5 is out of range: must be >= 0"),
        "{err}"
    );
}

#[test]
fn a_key_both_fixed_and_an_axis_is_rejected() {
    let err = rejected(
        "both.toml",
        "name = \"both\"\n[model]\nspeed_rpm = 600\n[grid]\nspeed_rpm = [600, 900]\n",
    );
    assert!(err.contains("both.toml:5:1"), "{err}");
    assert!(err.contains("either fixed or an axis"), "{err}");
}

#[test]
fn plan_lists_the_cases_without_running() {
    let tmp = tempfile::tempdir().unwrap();
    write(tmp.path(), "grid.toml", &format!("{GRID}{FAST}"));
    let out = raceway(tmp.path(), &["plan", "grid.toml", "--json"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let plan: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(plan["case_count"], 12);
    let cases = plan["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 12);
    assert_eq!(
        cases[1],
        serde_json::json!({"case_id": 1, "speed_rpm": 600.0, "defect_amplitude_um": 0.0, "load_n": 1000.0})
    );
    assert_eq!(plan["parameters"]["ball_mass_kg"]["origin"], "fixed");
    assert_eq!(plan["parameters"]["n_balls"]["origin"], "default");
    assert_eq!(plan["parameters"]["n_balls"]["value"], 7);
    let out = raceway(tmp.path(), &["plan", "grid.toml"]);
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        text.contains("12 cases = speed_rpm (2) × defect_amplitude_um (3) × load_n (2)"),
        "{text}"
    );
    assert_eq!(files_in(tmp.path()), ["grid.toml"], "plan writes nothing");
}

#[test]
fn a_rerun_without_spectra_removes_the_old_spectra_file() {
    let tmp = tempfile::tempdir().unwrap();
    write(tmp.path(), "grid.toml", &format!("{GRID}{FAST}"));
    assert!(
        raceway(tmp.path(), &["run", "grid.toml", "--out", "r"])
            .status
            .success()
    );
    let no_spectra = format!("{GRID}{FAST}").replace("spectra = true\nspectra_max_hz = 400\n", "");
    write(tmp.path(), "grid.toml", &no_spectra);
    // A finished run is never overwritten silently...
    let out = raceway(tmp.path(), &["run", "grid.toml", "--out", "r"]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("holds a finished run"),
        "{}",
        stderr(&out)
    );
    // ...only with --force.
    let out = raceway(tmp.path(), &["run", "grid.toml", "--out", "r", "--force"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(
        files_in(&tmp.path().join("r")),
        ["cases.parquet", "manifest.json", "summary.json"]
    );
}

#[test]
fn no_argument_run_is_the_embedded_paper_sweep_from_an_empty_directory() {
    let tmp = tempfile::tempdir().unwrap();
    let out = raceway(tmp.path(), &["run"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("results/paper-speed/cases.parquet"),
        "{stdout}"
    );
    let dir = tmp.path().join("results/paper-speed");
    let cases = Table::read(&dir.join("cases.parquet"));
    assert_eq!(cases.f64s_ok("speed_rpm"), [300.0, 600.0, 900.0, 1200.0]);
    assert!(
        cases
            .strs("status")
            .iter()
            .all(|s| s.as_deref() == Some("ok"))
    );
    // The defect line sits at BPFO (MODEL.md §8): within the ±2 % band.
    let bpfo = cases.f64s_ok("bpfo_hz");
    let peak = cases.f64s_ok("bpfo_peak_hz");
    for (b, p) in bpfo.iter().zip(&peak) {
        assert!((p - b).abs() <= 0.02 * b, "peak {p} vs BPFO {b}");
    }
    let spectra = Table::read(&dir.join("spectra.parquet"));
    assert!(spectra.f64s_ok("freq_hz").iter().all(|&f| f <= 1000.0));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["name"], "paper-speed");
    assert_eq!(summary["cases"]["ok"], 4);
}

#[test]
fn uneven_cases_are_written_in_case_id_order() {
    // Case 0 records 160 to 400 times longer than the 99 others: they finish
    // first and wait in the reorder buffer, whose window (64 cases ahead at
    // 2 threads) then also holds the workers back until case 0 is written.
    // (Each value once: 64, 65, ... 162 samples.)
    let tmp = tempfile::tempdir().unwrap();
    let mut records = vec!["5.12".to_string()];
    records.extend((0..99).map(|k| format!("{:.4}", 0.0128 + 0.0002 * k as f64)));
    write(
        tmp.path(),
        "uneven.toml",
        &format!(
            "name = \"uneven\"\n[model]\nspeed_rpm = 900\n\
             [solver]\nstep_s = 5e-6\nsettle_s = 0.001\nsample_rate_hz = 5000\noversample = 4\n\
             [grid]\nrecord_s = [{}]\n",
            records.join(", ")
        ),
    );
    let out = raceway(tmp.path(), &["run", "uneven.toml", "--threads", "2"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let cases = Table::read(&tmp.path().join("results/uneven/cases.parquet"));
    assert_eq!(cases.rows(), 100);
    let ids: Vec<i64> = cases
        .i64s("case_id")
        .into_iter()
        .map(Option::unwrap)
        .collect();
    assert_eq!(ids, (0..100).collect::<Vec<i64>>());
    let record = cases.f64s_ok("record_s");
    assert_eq!(record[0], 5.12);
    assert!(record[1..].iter().all(|&r| (0.0128..0.033).contains(&r)));
    // Each row carries its own case's work: the long case took ~100x the steps.
    let steps: Vec<i64> = cases
        .i64s("steps")
        .into_iter()
        .map(Option::unwrap)
        .collect();
    assert!(steps[0] > 50 * steps[99], "{} vs {}", steps[0], steps[99]);
}

/// MODEL.md §9: settings that need another name both keys, before anything
/// runs, and nothing is written: a housing key or the housing signal on a
/// rigid housing (fixed, or a grid value), the sensor's damping without a
/// resonance, a ball path with an arc too wide for it.
#[test]
fn settings_that_need_another_name_both_keys() {
    let cases: [(&str, &[&str]); 6] = [
        (
            "housing = \"rigid\"\nhousing_mass_kg = 12\n",
            &["housing_mass_kg", "housing = \"pedestal\"", "c.toml:5:1"],
        ),
        (
            "housing_stiffness_n_per_m = 2e7\n",
            &["housing_stiffness_n_per_m", "housing = \"pedestal\""],
        ),
        (
            "signal = \"housing\"\n",
            &[
                "signal = \"housing\"",
                "housing = \"pedestal\"",
                "c.toml:4:1",
            ],
        ),
        (
            "signal = \"housing\"\n[grid]\nhousing = [\"rigid\", \"pedestal\"]\n",
            &["signal", "housing"],
        ),
        (
            "sensor_damping_ratio = 0.05\n",
            &["sensor_damping_ratio", "sensor_resonance_hz"],
        ),
        (
            "defect_arc_deg = 50\n",
            &["defect_arc", "defect_path = \"pointwise\""],
        ),
    ];
    for (model, needles) in cases {
        let text = format!("name = \"c\"\n[model]\nspeed_rpm = 600\n{model}{FAST}");
        let err = rejected("c.toml", &text);
        for needle in needles {
            assert!(err.contains(needle), "{model}: no `{needle}` in\n{err}");
        }
    }
}

/// Two short cases with spectra: the smallest sweep that has case figures.
const SMALL: &str = "name = \"small\"\n[grid]\nspeed_rpm = [600, 1200]\n\
[output]\nspectra = true\nspectra_max_hz = 400\n";

/// A user's project folder: `proj/parts/bracket.step` and `proj/notes.txt`.
fn users_project(dir: &Path) -> PathBuf {
    let proj = dir.join("proj");
    std::fs::create_dir_all(proj.join("parts")).unwrap();
    std::fs::write(proj.join("parts/bracket.step"), "x").unwrap();
    std::fs::write(proj.join("notes.txt"), "mine").unwrap();
    proj
}

/// Issue 23: `raceway run --out proj` into a user's folder adopted it and
/// removed `proj/parts/` at the end. Now a non-empty folder that is not a
/// raceway results folder is refused (exit 2) naming what it holds, with
/// `--force` too and for `--out .`, and nothing in it changes (not even a
/// lock file). An empty folder, or one with only raceway's debris, is fine.
#[test]
fn run_refuses_a_users_folder_and_leaves_it_untouched() {
    let tmp = tempfile::tempdir().unwrap();
    write(tmp.path(), "small.toml", &format!("{SMALL}{FAST}"));
    let proj = users_project(tmp.path());
    for args in [
        vec!["run", "small.toml", "--out", "proj"],
        vec!["run", "small.toml", "--out", "proj", "--force"],
        vec!["run", "small.toml", "--out", "proj", "--resume"],
    ] {
        let out = raceway(tmp.path(), &args);
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains(
                "proj is not empty and is not a raceway results folder (it holds notes.txt, parts/): \
                 raceway writes only into a new or empty folder, or one it wrote; give another --out \
                 (nothing was changed)"
            ),
            "{args:?}: {err}"
        );
        assert_eq!(files_in(&proj), ["notes.txt", "parts"], "{args:?}");
        assert_eq!(files_in(&proj.join("parts")), ["bracket.step"], "{args:?}");
    }
    // `--out .` in the project folder.
    std::fs::copy(tmp.path().join("small.toml"), proj.join("small.toml")).unwrap();
    let out = raceway(&proj, &["run", "small.toml", "--out", "."]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(stderr(&out).contains(". is not empty and is not a raceway results folder (it holds notes.txt, parts/, small.toml)"), "{}", stderr(&out));
    assert_eq!(files_in(&proj.join("parts")), ["bracket.step"]);
    // Many entries: a few named, the rest counted.
    for i in 0..6 {
        std::fs::write(proj.join(format!("f{i}.txt")), "x").unwrap();
    }
    let out = raceway(&proj, &["run", "small.toml", "--out", "."]);
    assert!(
        stderr(&out).contains("(it holds f0.txt, f1.txt, f2.txt, f3.txt and 5 more)"),
        "{}",
        stderr(&out)
    );
    // An empty folder, and one holding only a stale lock file, are taken.
    std::fs::create_dir_all(tmp.path().join("empty")).unwrap();
    std::fs::write(tmp.path().join("empty/.raceway.lock"), "pid 1").unwrap();
    let out = raceway(tmp.path(), &["run", "small.toml", "--out", "empty"]);
    assert!(out.status.success(), "{}", stderr(&out));
}

/// Every command that writes a folder refuses a user's non-empty one:
/// merge --out, calibrate --out, sensitivity --out and plot --out, and
/// report --out refuses to replace a file raceway did not write. Nothing in
/// the folder changes.
#[test]
fn every_writing_command_refuses_a_users_folder() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    write(dir, "small.toml", &format!("{SMALL}{FAST}"));
    let out = raceway(dir, &["run", "small.toml", "--out", "r"]);
    assert!(out.status.success(), "{}", stderr(&out));
    write(
        dir,
        "cal.toml",
        &format!(
            "name = \"c\"\n{FAST}[fit]\nstarts = 2\nrefine = 1\nbudget = 10\n\
             inner_damping_ns_per_m = {{ min = 300, max = 8000 }}\n\
             [[measured]]\nspeed_rpm = 600\nrms_ms2 = 20\n"
        ),
    );
    let proj = users_project(dir);
    let refusal = "proj is not empty and is not a raceway";
    for (args, what) in [
        (vec!["merge", "r", "--out", "proj"], "results folder"),
        (
            vec!["merge", "r", "--out", "proj", "--force"],
            "results folder",
        ),
        (
            vec!["calibrate", "cal.toml", "--out", "proj"],
            "calibration folder",
        ),
        (
            vec!["sensitivity", "r", "--out", "proj"],
            "results or sensitivity folder",
        ),
        (vec!["plot", "r", "--out", "proj"], "plots folder"),
    ] {
        let out = raceway(dir, &args);
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains(&format!("{refusal} {what} (it holds notes.txt, parts/)"))
                && err.contains("give another --out (nothing was changed)"),
            "{args:?}: {err}"
        );
        assert_eq!(files_in(&proj), ["notes.txt", "parts"], "{args:?}");
    }
    // report --out over a user's file, or onto a folder.
    for (target, says) in [
        (
            "proj/notes.txt",
            "proj/notes.txt exists and is not a report raceway wrote",
        ),
        (
            "proj",
            "proj is a folder: --out takes the report's file name",
        ),
    ] {
        let out = raceway(dir, &["report", "r", "--out", target]);
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(2), "{target}: {err}");
        assert!(err.contains(says), "{target}: {err}");
    }
    assert_eq!(
        std::fs::read_to_string(proj.join("notes.txt")).unwrap(),
        "mine"
    );
    assert_eq!(files_in(&proj), ["notes.txt", "parts"]);
    // A report raceway wrote is replaced; a new file is written.
    for _ in 0..2 {
        let out = raceway(dir, &["report", "r", "--out", "mine.html"]);
        assert!(out.status.success(), "{}", stderr(&out));
    }
    let html = std::fs::read_to_string(dir.join("mine.html")).unwrap();
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("r/manifest.json")).unwrap())
            .unwrap();
    let run_id = manifest["run_id"].as_str().expect("the manifest's run_id");
    assert!(
        html.contains(&format!("<meta name=\"raceway-run\" content=\"{run_id}\">")),
        "the report names its run"
    );
}

/// The old run's derived outputs (report.html, plots/ figures,
/// sensitivity files) of a results folder, and a user's files beside them.
fn derived_outputs_and_users_files(dir: &Path, results: &str) {
    let r = dir.join(results);
    for args in [
        vec!["plot", results],
        vec!["report", results],
        vec!["sensitivity", results],
    ] {
        let out = raceway(dir, &args);
        assert!(out.status.success(), "{args:?}: {}", stderr(&out));
    }
    assert!(r.join("report.html").exists() && r.join("sensitivity.json").exists());
    assert!(r.join("sensitivity.parquet").exists());
    assert!(r.join("plots/case-3-spectrum.png").exists());
    assert!(
        files_in(&r.join("plots"))
            .iter()
            .any(|f| f.starts_with("sensitivity-")),
        "{:?}",
        files_in(&r.join("plots"))
    );
    std::fs::write(r.join("notes.txt"), "mine").unwrap();
    std::fs::write(r.join("plots/mine.png"), "mine").unwrap();
}

/// After a forced rerun, the folder holds the new run's files and the
/// user's, no file of the old run.
fn only_the_new_run_and_the_users_files(r: &Path) {
    assert_eq!(
        files_in(r),
        [
            "cases.parquet",
            "manifest.json",
            "notes.txt",
            "plots",
            "spectra.parquet",
            "summary.json"
        ]
    );
    assert_eq!(files_in(&r.join("plots")), ["mine.png"]);
    assert_eq!(
        std::fs::read_to_string(r.join("notes.txt")).unwrap(),
        "mine"
    );
}

/// A Saltelli design of 2 inputs and 4 base points: 16 short cases.
const DESIGN: &str = "name = \"design\"\n[model]\nunbalance_eccentricity_um = 0\n\
[sample]\nmethod = \"saltelli\"\nn = 4\nspeed_rpm = { min = 600, max = 1200 }\n\
load_n = { min = 500, max = 1500 }\n[output]\nspectra = true\nspectra_max_hz = 400\n";

/// Issue 23: `run --force` and `merge --force` left the old run's
/// report.html, plots/ and sensitivity files, so the report showed cases
/// that no longer existed. Now --force removes everything raceway wrote
/// there, derived outputs included, and nothing else.
#[test]
fn force_removes_every_file_of_the_old_run_and_only_those() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    write(dir, "design.toml", &format!("{DESIGN}{FAST}"));
    write(dir, "small.toml", &format!("{SMALL}{FAST}"));
    let out = raceway(dir, &["run", "design.toml", "--out", "r"]);
    assert!(out.status.success(), "{}", stderr(&out));
    derived_outputs_and_users_files(dir, "r");
    let out = raceway(dir, &["run", "small.toml", "--out", "r", "--force"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("--force: discarded the earlier run in r"),
        "{}",
        stderr(&out)
    );
    only_the_new_run_and_the_users_files(&dir.join("r"));

    // merge --force likewise.
    let out = raceway(dir, &["run", "design.toml", "--out", "d"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let out = raceway(dir, &["merge", "d", "--out", "m"]);
    assert!(out.status.success(), "{}", stderr(&out));
    derived_outputs_and_users_files(dir, "m");
    let out = raceway(dir, &["merge", "r", "--out", "m", "--force"]);
    assert!(out.status.success(), "{}", stderr(&out));
    only_the_new_run_and_the_users_files(&dir.join("m"));
}

/// A derived output of another run is stale: `report` of a folder whose
/// sensitivity.json was made from an earlier run (here put back from a
/// copy) says so and computes the indices again instead of showing it;
/// `plot --out` into a folder of another run's figures removes those
/// (its plots.json names them) before writing, and says so.
#[test]
fn stale_derived_outputs_are_said_and_made_again() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    write(dir, "design.toml", &format!("{DESIGN}{FAST}"));
    write(dir, "small.toml", &format!("{SMALL}{FAST}"));
    let out = raceway(dir, &["run", "design.toml", "--out", "r"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let out = raceway(dir, &["sensitivity", "r"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let old = std::fs::read(dir.join("r/sensitivity.json")).unwrap();
    let out = raceway(dir, &["run", "design.toml", "--out", "r", "--force"]);
    assert!(out.status.success(), "{}", stderr(&out));
    std::fs::write(dir.join("r/sensitivity.json"), old).unwrap();
    let out = raceway(dir, &["report", "r"]);
    let err = stderr(&out);
    assert!(out.status.success(), "{err}");
    assert!(
        err.contains("r/sensitivity.json was made from another run of this folder")
            && err.contains("the indices are computed again"),
        "{err}"
    );
    let html = std::fs::read_to_string(dir.join("r/report.html")).unwrap();
    assert!(
        !html.contains("from sensitivity.json, as"),
        "the stale file is not shown"
    );
    assert!(html.contains("computed for this report"));

    // Re-plot into one figures folder: no case figure of the old run stays.
    let out = raceway(dir, &["plot", "r", "--out", "figs"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(dir.join("figs/case-15-spectrum.png").exists());
    std::fs::write(dir.join("figs/mine.txt"), "mine").unwrap();
    let out = raceway(dir, &["run", "small.toml", "--out", "s"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let out = raceway(dir, &["plot", "s", "--out", "figs"]);
    let err = stderr(&out);
    assert!(out.status.success(), "{err}");
    assert!(
        err.contains("figs held the figures of another run"),
        "{err}"
    );
    let left = files_in(&dir.join("figs"));
    assert!(
        !left.iter().any(|f| f.starts_with("case-")
            && !f.starts_with("case-0-")
            && !f.starts_with("case-1-")),
        "{left:?}"
    );
    assert!(
        left.contains(&"case-1-spectrum.png".to_string()) && left.contains(&"mine.txt".to_string()),
        "{left:?}"
    );
}
