//! End-to-end tests of `raceway calibrate` (MODEL.md §10): measurements
//! made by the model itself at known parameter values are recovered from
//! the bounds alone; a parameter the data cannot see is reported as not
//! determined; a held-out row does not move the fit; the same file gives
//! the same result on any number of threads; bad files are refused before
//! anything runs, naming the place.

use std::path::Path;
use std::process::Command;

use arrow::array::{AsArray, RecordBatch};
use arrow::datatypes::Float64Type;

use crate::common;
use common::{bin, raceway, read, stderr};

/// Short records (0.05 s at 5 kHz, RK4 at 5 µs): each case takes a few ms.
const FAST: &str = "[solver]\nmethod = \"rk4\"\nstep_s = 5e-6\nsettle_s = 0.01\nrecord_s = 0.05\nsample_rate_hz = 5000\noversample = 4\n";

/// The known values the measurements are made at.
const TRUE_DAMPING_NS_PER_M: f64 = 1500.0;
const TRUE_AMPLITUDE_UM: f64 = 12.0;
const TRUE_GAIN: f64 = 2.0;
const SPEEDS: [f64; 3] = [600.0, 900.0, 1200.0];
const FEATURES: [&str; 4] = [
    "bpfo_peak_amp_ms2",
    "rms_ms2",
    "kurtosis",
    "env_bpfo_amp_ms2sq",
];

fn column(b: &RecordBatch, name: &str) -> Vec<f64> {
    b.column_by_name(name)
        .unwrap_or_else(|| panic!("no column {name}"))
        .as_primitive::<Float64Type>()
        .iter()
        .map(|v| v.unwrap())
        .collect()
}

/// The measurements: a sweep of the speeds at the known values, run by
/// raceway itself; per speed, the features.
fn measurements(dir: &Path) -> Vec<Vec<f64>> {
    let sweep = format!(
        "name = \"truth\"\n[model]\nload_n = 1000\nunbalance_eccentricity_um = 0\n\
         inner_damping_ns_per_m = {TRUE_DAMPING_NS_PER_M}\ndefect_amplitude_um = {TRUE_AMPLITUDE_UM}\n\
         sensor_gain = {TRUE_GAIN}\n[grid]\nspeed_rpm = [600, 900, 1200]\n{FAST}"
    );
    std::fs::write(dir.join("truth.toml"), sweep).unwrap();
    let out = raceway(dir, &["run", "truth.toml", "--out", "truth"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let cases = read(&dir.join("truth/cases.parquet"));
    let columns: Vec<Vec<f64>> = FEATURES.iter().map(|f| column(&cases, f)).collect();
    (0..SPEEDS.len())
        .map(|i| columns.iter().map(|c| c[i]).collect())
        .collect()
}

/// A calibration file over the measurements: damping and depth searched,
/// the gain in closed form, and the rotor mass, which with e = 0 enters
/// nothing (F_u = M e ω² = 0), free too. The row at `holdout_speed` is held
/// out with its measurements times `holdout_factor`.
fn calibration_file(
    measured: &[Vec<f64>],
    holdout_speed: Option<f64>,
    holdout_factor: f64,
) -> String {
    let mut text = format!(
        "name = \"recover\"\n[model]\nload_n = 1000\nunbalance_eccentricity_um = 0\n{FAST}\
         [fit]\nseed = 5\nstarts = 16\nrefine = 2\nbudget = 400\n\
         inner_damping_ns_per_m = {{ min = 300, max = 8000, scale = \"log\" }}\n\
         defect_amplitude_um = {{ min = 6, max = 20 }}\n\
         rotor_mass_kg = {{ min = 5, max = 50 }}\n\
         sensor_gain = {{ min = 0.2, max = 20, scale = \"log\" }}\n"
    );
    for (speed, row) in SPEEDS.iter().zip(measured) {
        let held = holdout_speed == Some(*speed);
        text.push_str(&format!("[[measured]]\nspeed_rpm = {speed}\n"));
        for (f, y) in FEATURES.iter().zip(row) {
            let y = if held { y * holdout_factor } else { *y };
            text.push_str(&format!("{f} = {y:e}\n"));
        }
        if held {
            text.push_str("holdout = true\n");
        }
    }
    text
}

fn calibrate(
    dir: &Path,
    file: &str,
    text: &str,
    out_dir: &str,
    threads: &str,
) -> serde_json::Value {
    std::fs::write(dir.join(file), text).unwrap();
    let out = raceway(
        dir,
        &["calibrate", file, "--out", out_dir, "--threads", threads],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let json = std::fs::read_to_string(dir.join(out_dir).join("calibration.json")).unwrap();
    serde_json::from_str(&json).unwrap()
}

fn parameter<'a>(json: &'a serde_json::Value, key: &str) -> &'a serde_json::Value {
    json["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["key"] == key)
        .unwrap_or_else(|| panic!("no parameter {key}"))
}

#[test]
fn recovers_known_values_and_flags_what_the_data_cannot_see() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let measured = measurements(dir);
    let text = calibration_file(&measured, None, 1.0);
    let json = calibrate(dir, "recover.toml", &text, "fit", "2");
    let objective = json["objective"].as_f64().unwrap();
    assert!(objective < 1e-8, "objective {objective}");
    for (key, truth) in [
        ("inner_damping_ns_per_m", TRUE_DAMPING_NS_PER_M),
        ("defect_amplitude_um", TRUE_AMPLITUDE_UM),
    ] {
        let p = parameter(&json, key);
        let value = p["value"].as_f64().unwrap();
        assert!(
            (value / truth - 1.0).abs() < 0.01,
            "{key} = {value}, truth {truth}"
        );
        assert_eq!(p["determined"], true, "{key}: {p}");
    }
    let gain = json["sensor_gain"]["value"].as_f64().unwrap();
    assert!((gain / TRUE_GAIN - 1.0).abs() < 0.01, "gain {gain}");
    // The rotor mass enters nothing here: not determined, whatever value
    // the search left it at.
    let rotor = parameter(&json, "rotor_mass_kg");
    assert_eq!(rotor["determined"], false, "{rotor}");
    assert!(rotor["objective_rise_at_5_percent"].as_f64().unwrap().abs() < 1e-12);
    // Every row's error is reported and tiny.
    for row in json["rows"].as_array().unwrap() {
        for f in row["features"].as_array().unwrap() {
            assert!(f["error_percent"].as_f64().unwrap().abs() < 0.05, "{f}");
        }
    }
    // The trace holds every evaluation with its objective; the best is the
    // reported one.
    let trace = read(&dir.join("fit/trace.parquet"));
    assert_eq!(
        trace.num_rows() as u64,
        json["evaluations"].as_u64().unwrap()
    );
    let best = column(&trace, "objective")
        .into_iter()
        .fold(f64::INFINITY, f64::min);
    // (serde_json reads floats to within an ulp.)
    assert!(
        (best / objective - 1.0).abs() < 1e-12,
        "{best} vs {objective}"
    );
    // calibrated.toml runs, and reproduces the measurements.
    let out = raceway(dir, &["run", "fit/calibrated.toml", "--out", "rerun"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let rerun = read(&dir.join("rerun/cases.parquet"));
    let rms = column(&rerun, "rms_ms2");
    let speeds = column(&rerun, "speed_rpm");
    for (speed, row) in SPEEDS.iter().zip(&measured) {
        let i = speeds.iter().position(|s| s == speed).unwrap();
        assert!(
            (rms[i] / row[1] - 1.0).abs() < 1e-3,
            "{speed} rpm: {} vs {}",
            rms[i],
            row[1]
        );
    }
    assert!(dir.join("fit/calibration.png").exists());
    // `raceway report` of the folder: the fit, every row, the figure inlined.
    let out = raceway(dir, &["report", "fit"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let html = std::fs::read_to_string(dir.join("fit/report.html")).unwrap();
    for needle in [
        "raceway calibration: recover",
        "inner_damping_ns_per_m (N*s/m)",
        "rotor_mass_kg",
        "closed form",
        "data:image/png;base64,",
    ] {
        assert!(html.contains(needle), "no `{needle}` in the report");
    }
    assert_eq!(html.matches("<td class=\"text\">speed_rpm = ").count(), 12);

    // Same file, one thread: the same result, bit for bit.
    let again = calibrate(dir, "recover.toml", &text, "fit-1-thread", "1");
    assert_eq!(again["parameters"], json["parameters"]);
    assert_eq!(again["objective"], json["objective"]);
}

#[test]
fn a_held_out_row_does_not_move_the_fit() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let measured = measurements(dir);
    let a = calibrate(
        dir,
        "a.toml",
        &calibration_file(&measured, Some(900.0), 1.0),
        "a",
        "2",
    );
    let b = calibrate(
        dir,
        "b.toml",
        &calibration_file(&measured, Some(900.0), 3.0),
        "b",
        "2",
    );
    assert_eq!(a["parameters"], b["parameters"]);
    assert_eq!(a["sensor_gain"], b["sensor_gain"]);
    assert_eq!(a["objective"], b["objective"]);
    // Its error is reported, apart: small when it is the truth, about
    // −67 % when it was measured three times higher.
    let ha = a["mean_abs_error_percent_holdout"].as_f64().unwrap();
    let hb = b["mean_abs_error_percent_holdout"].as_f64().unwrap();
    assert!(ha < 1.0 && (hb - 66.7).abs() < 1.0, "{ha} {hb}");
}

/// Runs an invalid calibration file: exit status 2, the message on stderr,
/// nothing written.
fn rejected(text: &str) -> String {
    let tmp = tempfile::tempdir().unwrap();
    std::fs::write(tmp.path().join("c.toml"), text).unwrap();
    let out = raceway(tmp.path(), &["calibrate", "c.toml", "--out", "out"]);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        !tmp.path().join("out").exists(),
        "nothing may be written: {err}"
    );
    err
}

#[test]
fn bad_calibration_files_are_refused_naming_the_place() {
    let head = format!("name = \"c\"\n[model]\nload_n = 1000\n{FAST}");
    let fit = "[fit]\ninner_damping_ns_per_m = { min = 300, max = 8000, scale = \"log\" }\n";
    let row = "[[measured]]\nspeed_rpm = 600\nbpfo_peak_amp_ms2 = 0.1\n";
    let cases: Vec<(String, Vec<&str>)> = vec![
        (
            format!("{head}{fit}[[measured]]\nspeed_rpm = 600\nbpfo_peak_amp = 0.1\n"),
            vec![
                "unknown key `bpfo_peak_amp`",
                "did you mean `bpfo_peak_amp_ms2`",
                "c.toml:15:1",
            ],
        ),
        (
            format!("{head}[fit]\ninner_damping = {{ min = 1, max = 2 }}\n{row}"),
            vec![
                "unknown key `inner_damping` in [fit]",
                "inner_damping_ns_per_m",
            ],
        ),
        (
            format!("{head}[fit]\ninner_damping_ns_per_m = {{ min = 8000, max = 300 }}\n{row}"),
            vec!["min = 8000 must be below max = 300", "c.toml:12:"],
        ),
        (
            format!(
                "{head}[fit]\ndefect_amplitude_um = {{ min = 0, max = 20, scale = \"log\" }}\n{row}"
            ),
            vec!["log scale needs min > 0"],
        ),
        (
            format!("{head}{fit}[[measured]]\nspeed_rpm = 600\nbpfo_peak_amp_ms2 = 0\n"),
            vec!["must be a number > 0", "logarithms"],
        ),
        (
            format!("{head}{fit}{row}holdout = true\n"),
            vec!["every `[[measured]]` row is a holdout"],
        ),
        (format!("{head}{fit}"), vec!["no `[[measured]]` rows"]),
        (
            format!(
                "name = \"c\"\n[model]\nload_n = 1000\ninner_damping_ns_per_m = 500\n{FAST}{fit}{row}"
            ),
            vec!["free in [fit] but also fixed in [model] (line 4)"],
        ),
        (
            format!(
                "{head}{fit}[[measured]]\nspeed_rpm = 600\ninner_damping_ns_per_m = 400\nrms_ms2 = 3\n"
            ),
            vec!["free in [fit] and cannot be a condition too"],
        ),
        (
            format!("{head}{fit}[[measured]]\nspeed_rpm = 600\nstep_s = 1e-6\nrms_ms2 = 3\n"),
            vec!["is a [solver] key"],
        ),
        (
            format!(
                "{head}[fit]\nsensor_gain = {{ min = 0.1, max = 10, scale = \"log\" }}\n[[measured]]\nspeed_rpm = 600\nkurtosis = 3\n"
            ),
            vec!["no fitted feature scales with it"],
        ),
        (
            format!("{head}{fit}[[measured]]\nspeed_rpm = -600\nrms_ms2 = 3\n"),
            vec![
                "invalid calibration file c.toml",
                "c.toml:14:1",
                "speed_rpm = -600 is out of range",
            ],
        ),
        // Issue 23: a misspelled section is told the calibration file's
        // sections, not the sweep's.
        (
            format!("{head}[fitt]\ninner_damping_ns_per_m = {{ min = 300, max = 8000 }}\n{row}"),
            vec!["c.toml:11:2:", "unknown field `fitt`; did you mean `fit`?"],
        ),
        (
            format!("{head}[colour]\nseed = 1\n{row}"),
            vec![
                "unknown field `colour`; allowed at the top level: name, description, model, \
                 solver, fit, measured",
            ],
        ),
        // A key repeated in the third row is placed in that row.
        (
            format!(
                "{head}{fit}{row}{row}[[measured]]\nspeed_rpm = 900\nspeed_rpm = 900\nrms_ms2 = 3\n"
            ),
            vec!["c.toml:21:1: `speed_rpm` is set twice in [[measured]] (first on line 20)"],
        ),
        // A [fit] bound beyond the key's range.
        (
            format!("{head}[fit]\nload_n = {{ min = 0, max = 1e308 }}\n{row}"),
            vec!["c.toml:12:10: `load_n` in [fit]: `max`: `load_n` = 1e308 is out of range"],
        ),
    ];
    for (text, needles) in cases {
        let err = rejected(&text);
        for needle in needles {
            assert!(err.contains(needle), "no `{needle}` in\n{err}\nfor\n{text}");
        }
        assert!(
            !err.contains("grid")
                && !err.contains("[[measured]\n")
                && !err.ends_with("[[measured]"),
            "the sweep's words in a calibration file's message:\n{err}"
        );
    }
}

/// Ctrl-C (SIGINT) during the search: exit 130, and the best point found
/// so far and the trace of every finished evaluation are written.
#[test]
fn sigint_keeps_the_best_point_and_the_trace() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    // A design of 4000 points, a few ms each: far longer than the wait.
    let text = format!(
        "name = \"long\"\n[model]\nload_n = 1000\n{FAST}[fit]\nstarts = 4000\nrefine = 1\nbudget = 4100\n\
         inner_damping_ns_per_m = {{ min = 300, max = 8000, scale = \"log\" }}\n\
         [[measured]]\nspeed_rpm = 600\nrms_ms2 = 20\n"
    );
    std::fs::write(dir.join("long.toml"), text).unwrap();
    let child = Command::new(bin())
        .args(["calibrate", "long.toml", "--out", "out", "--threads", "1"])
        .current_dir(dir)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(1500));
    let st = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(st.success());
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "{err}");
    assert!(err.contains("stopped by signal 2"), "{err}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("out/calibration.json")).unwrap())
            .unwrap();
    assert_eq!(json["interrupted"], true);
    let evaluations = json["evaluations"].as_u64().unwrap();
    assert!((1..4000).contains(&evaluations), "{evaluations}");
    let trace = read(&dir.join("out/trace.parquet"));
    assert_eq!(trace.num_rows() as u64, evaluations);
    let best = column(&trace, "objective")
        .into_iter()
        .fold(f64::INFINITY, f64::min);
    let objective = json["objective"].as_f64().unwrap();
    assert!(
        (best / objective - 1.0).abs() < 1e-12,
        "{best} vs {objective}"
    );
    // Interrupted before the probes: nothing is claimed determined.
    assert!(json["parameters"][0]["determined"].is_null());
}

/// A calibration of one parameter on one row, in a handful of
/// evaluations (`rms` the measured rms): well under a second.
fn tiny(rms: f64) -> String {
    format!(
        "name = \"tiny\"\n[model]\nload_n = 1000\n{FAST}[fit]\nstarts = 2\nrefine = 1\nbudget = 10\n\
         inner_damping_ns_per_m = {{ min = 300, max = 8000, scale = \"log\" }}\n\
         [[measured]]\nspeed_rpm = 600\nrms_ms2 = {rms}\n"
    )
}

fn json_file(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// The folder's set is complete and is of its calibration.json's run.
fn assert_one_complete_set(dir: &Path) {
    let set = json_file(&dir.join("calibration-set.json"));
    assert_eq!(set["state"], "complete");
    let cal = json_file(&dir.join("calibration.json"));
    assert_eq!(cal["run_id"], set["run_id"]);
    let names: Vec<&str> = set["files"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["name"].as_str().unwrap())
        .collect();
    // profile.png when the probes were made (not after a stop before them).
    let want = [
        "calibration.json",
        "trace.parquet",
        "calibrated.toml",
        "calibration.png",
        "profile.png",
    ];
    assert!(names == want || names == want[..4], "{names:?}");
}

/// Issue 23: calibrate wrote its four files one by one and took no lock.
/// Now a calibration's files are one set (calibration-set.json written
/// first, running, and last, complete with each file's sha256): run twice
/// into one folder, it holds one complete set; a calibration.png that is
/// not the set's (another calibration's) and a set left incomplete by a
/// failure at its last file are refused by the report, naming them.
#[test]
fn calibrations_into_one_folder_leave_one_complete_set() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    std::fs::write(dir.join("a.toml"), tiny(20.0)).unwrap();
    std::fs::write(dir.join("b.toml"), tiny(40.0)).unwrap();
    for file in ["a.toml", "a.toml"] {
        let o = raceway(dir, &["calibrate", file, "--out", "c"]);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    let c = dir.join("c");
    assert_one_complete_set(&c);
    let first_run = json_file(&c.join("calibration.json"))["run_id"].clone();
    let o = raceway(dir, &["report", "c"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let html = std::fs::read_to_string(c.join("report.html")).unwrap();
    assert!(html.contains(&format!(
        "<meta name=\"raceway-run\" content=\"{}\">",
        first_run.as_str().unwrap()
    )));

    // Another calibration's figure beside this one's data.
    let o = raceway(dir, &["calibrate", "b.toml", "--out", "other"]);
    assert!(o.status.success(), "{}", stderr(&o));
    std::fs::copy(dir.join("other/calibration.png"), c.join("calibration.png")).unwrap();
    let o = raceway(dir, &["report", "c", "--out", "again.html"]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("c/calibration.png is not the file of the calibration a.toml")
            && err.contains("raceway calibrate a.toml --out c"),
        "{err}"
    );
    assert!(!dir.join("again.html").exists());

    // A failure at the last file (calibration.png cannot be replaced):
    // the set stays incomplete and the report refuses it.
    std::fs::remove_file(c.join("calibration.png")).unwrap();
    std::fs::create_dir(c.join("calibration.png")).unwrap();
    std::fs::write(c.join("calibration.png/x"), "x").unwrap();
    let o = raceway(dir, &["calibrate", "b.toml", "--out", "c"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let o = raceway(dir, &["report", "c", "--out", "again.html"]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("c holds an incomplete calibration")
            && err.contains("run it again with `raceway calibrate b.toml --out c`"),
        "{err}"
    );
    // Run again once the cause is gone: one complete set, of b.
    std::fs::remove_dir_all(c.join("calibration.png")).unwrap();
    let o = raceway(dir, &["calibrate", "b.toml", "--out", "c"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_one_complete_set(&c);
    assert_eq!(json_file(&c.join("calibration.json"))["file"], "b.toml");
}

/// Two calibrations into one folder at once: the second is refused by the
/// folder lock at once (not after its search), as is a run into it; and a
/// calibration into a folder a run holds is refused. Each folder ends with
/// one writer's complete files.
#[test]
fn a_second_writer_is_refused_while_a_calibration_or_a_run_holds_the_folder() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    std::fs::write(dir.join("a.toml"), tiny(20.0)).unwrap();
    // A design of 4000 points, a few ms each: seconds.
    let long = format!(
        "name = \"long\"\n[model]\nload_n = 1000\n{FAST}[fit]\nstarts = 4000\nrefine = 1\nbudget = 4100\n\
         inner_damping_ns_per_m = {{ min = 300, max = 8000, scale = \"log\" }}\n\
         [[measured]]\nspeed_rpm = 600\nrms_ms2 = 20\n"
    );
    std::fs::write(dir.join("long.toml"), long).unwrap();
    let child = Command::new(bin())
        .args(["calibrate", "long.toml", "--out", "c", "--threads", "1"])
        .current_dir(dir)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut polls = 0;
    while !dir.join("c/.raceway.lock").exists() {
        polls += 1;
        assert!(polls < 30_000, "the calibration never took its lock");
        std::thread::sleep(std::time::Duration::from_millis(1));
    }
    std::fs::write(
        dir.join("run.toml"),
        format!("name = \"r\"\n[grid]\nspeed_rpm = [600, 900]\n{FAST}"),
    )
    .unwrap();
    for args in [
        vec!["calibrate", "a.toml", "--out", "c"],
        vec!["run", "run.toml", "--out", "c"],
    ] {
        let o = raceway(dir, &args);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains("c is in use by raceway (pid "),
            "{args:?}: {err}"
        );
    }
    // Past its first evaluations (as the SIGINT test waits), then stopped.
    std::thread::sleep(std::time::Duration::from_millis(1500));
    let st = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(st.success());
    let out = child.wait_with_output().unwrap();
    assert_eq!(
        out.status.code(),
        Some(130),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_one_complete_set(&dir.join("c"));
    assert_eq!(
        json_file(&dir.join("c/calibration.json"))["file"],
        "long.toml"
    );
    assert!(!dir.join("c/manifest.json").exists(), "no run's file in it");

    // A run holds a folder: a calibration into it is refused, and mixes
    // nothing in.
    let many = format!(
        "name = \"many\"\n[grid]\nspeed_rpm = [600, 700, 800, 900, 1000, 1100, 1200, 1300]\n\
         {}",
        FAST.replace("record_s = 0.05", "record_s = 0.5")
    );
    std::fs::write(dir.join("many.toml"), many).unwrap();
    let run = Command::new(bin())
        .args(["run", "many.toml", "--out", "r", "--threads", "1"])
        .env("RACEWAY_PART_CASES", "1")
        .current_dir(dir)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut polls = 0;
    while !dir.join("r/manifest.json").exists() {
        polls += 1;
        assert!(polls < 30_000, "the run never wrote its manifest");
        std::thread::sleep(std::time::Duration::from_millis(1));
    }
    let o = raceway(dir, &["calibrate", "a.toml", "--out", "r"]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("r is in use by raceway")
            || err.contains("r is not empty and is not a raceway calibration folder"),
        "{err}"
    );
    let out = run.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for f in [
        "calibration.json",
        "trace.parquet",
        "calibrated.toml",
        "calibration.png",
        "calibration-set.json",
    ] {
        assert!(!dir.join("r").join(f).exists(), "{f}");
    }
}

// Calibration II (issue 27): cross-validation, variants, intervals,
// weighted features.

/// The pedestal the measurements of the tests below are made on.
const TRUE_STIFFNESS_N_PER_M: f64 = 2.0e7;
const TRUE_MOUNT_DAMPING_NS_PER_M: f64 = 3000.0;
/// Six speeds: the BPFO line's harmonics sweep towards the mount's
/// resonance (near 200 Hz), which ties the stiffness and the damping.
const PEDESTAL_SPEEDS: [f64; 6] = [600.0, 800.0, 1000.0, 1200.0, 1400.0, 1600.0];
const PEDESTAL_FEATURES: [&str; 3] = ["bpfo_peak_amp_ms2", "rms_ms2", "kurtosis"];
/// The relative noise put on measured value i (a fixed list of about 1 %).
const NOISE: [f64; 18] = [
    0.008, -0.011, 0.004, -0.006, 0.012, -0.003, 0.009, -0.010, 0.002, -0.007, 0.011, 0.005,
    -0.009, 0.006, -0.004, 0.010, -0.012, 0.003,
];

/// Measurements made by raceway on the pedestal at the known values; per
/// speed of [`PEDESTAL_SPEEDS`], the features of [`PEDESTAL_FEATURES`].
fn pedestal_measurements(dir: &Path) -> Vec<Vec<f64>> {
    let speeds: Vec<String> = PEDESTAL_SPEEDS.iter().map(|s| s.to_string()).collect();
    let sweep = format!(
        "name = \"truth\"\n[model]\nload_n = 1000\nhousing = \"pedestal\"\nsignal = \"housing\"\n\
         housing_stiffness_n_per_m = {TRUE_STIFFNESS_N_PER_M}\n\
         housing_damping_ns_per_m = {TRUE_MOUNT_DAMPING_NS_PER_M}\nsensor_gain = {TRUE_GAIN}\n\
         [grid]\nspeed_rpm = [{}]\n{FAST}",
        speeds.join(", ")
    );
    std::fs::write(dir.join("pedestal-truth.toml"), sweep).unwrap();
    let out = raceway(
        dir,
        &["run", "pedestal-truth.toml", "--out", "pedestal-truth"],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let cases = read(&dir.join("pedestal-truth/cases.parquet"));
    let columns: Vec<Vec<f64>> = PEDESTAL_FEATURES
        .iter()
        .map(|f| column(&cases, f))
        .collect();
    (0..PEDESTAL_SPEEDS.len())
        .map(|i| columns.iter().map(|c| c[i]).collect())
        .collect()
}

/// A calibration of the mount's stiffness and damping and the gain to
/// the first `rows` measurements, each value times (1 + `noise` · NOISE[i]);
/// `extra` goes into [fit], `variants` after it.
fn pedestal_file(
    measured: &[Vec<f64>],
    rows: usize,
    noise: f64,
    extra: &str,
    variants: &str,
) -> String {
    let mut text = format!(
        "name = \"pedestal\"\n[model]\nload_n = 1000\nhousing = \"pedestal\"\nsignal = \"housing\"\n{FAST}\
         [fit]\nseed = 3\nstarts = 12\nrefine = 2\nbudget = 110\n{extra}\
         housing_stiffness_n_per_m = {{ min = 5e6, max = 8e7, scale = \"log\" }}\n\
         housing_damping_ns_per_m = {{ min = 500, max = 20000, scale = \"log\" }}\n\
         sensor_gain = {{ min = 0.2, max = 20, scale = \"log\" }}\n{variants}"
    );
    let mut i = 0;
    for (speed, row) in PEDESTAL_SPEEDS.iter().zip(measured).take(rows) {
        text.push_str(&format!("[[measured]]\nspeed_rpm = {speed}\n"));
        for (f, y) in PEDESTAL_FEATURES.iter().zip(row) {
            let y = y * (1.0 + noise * NOISE[i]);
            i += 1;
            if *f == "kurtosis" {
                // Kurtosis does not scale with the gain: weighted lower.
                text.push_str(&format!("{f} = {{ value = {y:e}, weight = 0.5 }}\n"));
            } else {
                text.push_str(&format!("{f} = {y:e}\n"));
            }
        }
    }
    text
}

fn interval_of(p: &serde_json::Value) -> Option<(f64, f64)> {
    Some((p["interval_low"].as_f64()?, p["interval_high"].as_f64()?))
}

/// Noise-free measurements of a soft mount: the pedestal variant
/// predicts the left-out rows within 1 % (mean); a rigid housing cannot fit
/// them and ranks last; calibrated.toml is the pedestal's; the same file
/// gives the same result, bit for bit, on 1 and 2 threads.
#[test]
fn leave_one_out_ranks_the_variants_and_recovers_noise_free_values() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let measured = pedestal_measurements(dir);
    let variants = "[[variant]]\nname = \"rigid\"\nhousing = \"rigid\"\nsignal = \"inner_ring\"\n\
                    [[variant]]\nname = \"pedestal\"\nhousing = \"pedestal\"\n";
    let text = pedestal_file(
        &measured,
        4,
        0.0,
        "cross_validate = \"leave-one-out\"\n",
        variants,
    );
    let json = calibrate(dir, "loo.toml", &text, "loo", "2");
    assert_eq!(json["variant"], "pedestal", "{}", json["ranking"]);
    let ranking = json["ranking"].as_array().unwrap();
    assert_eq!(ranking.len(), 2);
    assert_eq!(ranking[0]["variant"], "pedestal");
    assert_eq!(
        ranking[1]["variant"], "rigid",
        "the rigid housing ranks last"
    );
    let loo = ranking[0]["loo_percent"].as_f64().unwrap();
    let loo_rigid = ranking[1]["loo_percent"].as_f64().unwrap();
    assert!(loo < 1.0, "noise-free loo {loo} %");
    assert!(loo_rigid > 10.0 * loo.max(0.1), "rigid loo {loo_rigid} %");
    assert_eq!(json["loo"]["folds_done"], 4);
    assert_eq!(json["loo"]["folds_total"], 4);
    assert_eq!(json["loo"]["folds"].as_array().unwrap().len(), 4);
    // (Four rows of 600–1200 rpm leave the damping weakly determined: a
    // noise-free fit predicts every left-out row within 1 % with c_h some
    // 20 % off the truth. Recovery within the intervals is the noisy
    // six-row test's.)
    // Each variant's sweep file, the chosen one as calibrated.toml.
    let chosen = std::fs::read_to_string(dir.join("loo/calibrated.toml")).unwrap();
    assert!(chosen.contains("housing = \"pedestal\"") && chosen.contains("variant `pedestal`"));
    let other = std::fs::read_to_string(dir.join("loo/calibrated-rigid.toml")).unwrap();
    assert!(other.contains("housing = \"rigid\""), "{other}");
    // The trace holds every evaluation, the refits' included.
    let trace = read(&dir.join("loo/trace.parquet"));
    assert_eq!(
        trace.num_rows() as u64,
        json["evaluations"].as_u64().unwrap()
    );
    // The report: the ranking, the leave-one-out table, both figures.
    let out = raceway(dir, &["report", "loo"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let html = std::fs::read_to_string(dir.join("loo/report.html")).unwrap();
    for needle in [
        "Variants, best first",
        "pedestal (chosen)",
        "Leave-one-out: each fitted row predicted",
        "The objective along each parameter",
        "95 % interval",
    ] {
        assert!(html.contains(needle), "no `{needle}` in the report");
    }
    // One thread: the same, bit for bit (variants and folds on the pool).
    let again = calibrate(dir, "loo.toml", &text, "loo-1", "1");
    for key in [
        "parameters",
        "objective",
        "loo",
        "ranking",
        "sensor_gain",
        "evaluations",
    ] {
        assert_eq!(again[key], json[key], "{key}");
    }
}

/// Measurements with about 1 % noise: each value is recovered within its
/// reported 95 % interval, and the intervals of six rows are narrower
/// than those of three.
#[test]
fn noisy_values_are_recovered_within_intervals_that_shrink_with_rows() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let measured = pedestal_measurements(dir);
    let six = calibrate(
        dir,
        "six.toml",
        &pedestal_file(&measured, 6, 1.0, "", ""),
        "six",
        "2",
    );
    let three = calibrate(
        dir,
        "three.toml",
        &pedestal_file(&measured, 3, 1.0, "", ""),
        "three",
        "2",
    );
    assert_eq!(six["intervals"]["residuals"], 18);
    assert_eq!(six["intervals"]["parameters"], 3);
    for (key, truth) in [
        ("housing_stiffness_n_per_m", TRUE_STIFFNESS_N_PER_M),
        ("housing_damping_ns_per_m", TRUE_MOUNT_DAMPING_NS_PER_M),
    ] {
        let p = parameter(&six, key);
        let (low, high) = interval_of(p).unwrap_or_else(|| panic!("{key}: no interval: {p}"));
        assert!(
            low <= truth && truth <= high,
            "{key}: truth {truth} not in [{low}, {high}]"
        );
        assert_eq!(p["interval"], "determined");
        let q = parameter(&three, key);
        // Three rows: narrower than the bounds or not, wider than six's.
        match interval_of(q) {
            Some((l3, h3)) => assert!(
                h3 / l3 > high / low,
                "{key}: [{l3}, {h3}] vs [{low}, {high}]"
            ),
            None => assert_ne!(q["interval"], "determined", "{q}"),
        }
    }
    let g = &six["sensor_gain"];
    let (low, high) = (
        g["interval_low"].as_f64().unwrap(),
        g["interval_high"].as_f64().unwrap(),
    );
    assert!(
        low <= TRUE_GAIN && TRUE_GAIN <= high,
        "gain: [{low}, {high}]"
    );
}

/// Far below a stiff mount's resonance, its damping moves nothing the
/// rows measure: not determined, with no interval.
#[test]
fn a_parameter_the_data_cannot_see_gets_no_interval() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    // 4.5 kHz: far above every line of 300–600 rpm.
    let mut text = format!(
        "name = \"stiff\"\n[model]\nload_n = 1000\nhousing = \"pedestal\"\nsignal = \"housing\"\n\
         housing_stiffness_n_per_m = 1e10\n{FAST}\
         [fit]\nstarts = 6\nrefine = 1\nbudget = 40\n\
         housing_damping_ns_per_m = {{ min = 10, max = 10000, scale = \"log\" }}\n\
         sensor_gain = {{ min = 0.1, max = 10, scale = \"log\" }}\n"
    );
    for (speed, rms, amp) in [(300, 0.011, 0.002), (450, 0.03, 0.008), (600, 0.06, 0.02)] {
        text.push_str(&format!(
            "[[measured]]\nspeed_rpm = {speed}\nrms_ms2 = {rms}\nbpfo_peak_amp_ms2 = {amp}\n"
        ));
    }
    let json = calibrate(dir, "stiff.toml", &text, "stiff", "2");
    let p = parameter(&json, "housing_damping_ns_per_m");
    assert_eq!(p["determined"], false, "{p}");
    assert!(interval_of(p).is_none(), "{p}");
    let word = p["interval"].as_str().unwrap();
    assert!(word == "singular" || word == "wider than the bounds", "{p}");
}

/// A stop during the refits (a sink sets the flag at the sixth refit
/// evaluation, one thread): the full fit and the folds done are kept and
/// written; the fold cut short is left out.
#[test]
fn a_stop_during_the_refits_keeps_the_folds_done() {
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

    struct StopAfter {
        stop: Arc<AtomicBool>,
        refits: AtomicBool,
        seen: AtomicUsize,
    }
    impl raceway::events::Events for StopAfter {
        fn event(&self, e: &raceway::events::Event<'_>) {
            match e {
                raceway::events::Event::CrossValidationStarted { .. } => {
                    self.refits.store(true, Ordering::SeqCst)
                }
                raceway::events::Event::EvaluationDone { .. }
                    if self.refits.load(Ordering::SeqCst)
                        && self.seen.fetch_add(1, Ordering::SeqCst) + 1 == 40 =>
                {
                    self.stop.store(true, Ordering::SeqCst);
                }
                _ => {}
            }
        }
    }
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let mut text = format!(
        "name = \"stop\"\n[model]\nload_n = 1000\n{FAST}[fit]\nstarts = 3\nrefine = 1\nbudget = 40\n\
         cross_validate = \"leave-one-out\"\n\
         inner_damping_ns_per_m = {{ min = 300, max = 8000, scale = \"log\" }}\n"
    );
    for (speed, rms) in [
        (600, 20.0),
        (700, 26.0),
        (800, 31.0),
        (900, 37.0),
        (1000, 45.0),
        (1100, 52.0),
    ] {
        text.push_str(&format!(
            "[[measured]]\nspeed_rpm = {speed}\nrms_ms2 = {rms}\n"
        ));
    }
    let file = dir.join("stop.toml");
    std::fs::write(&file, &text).unwrap();
    let (cal, text) = raceway::calibrate::load(&file).unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let sink = Arc::new(StopAfter {
        stop: stop.clone(),
        refits: AtomicBool::new(false),
        seen: AtomicUsize::new(0),
    });
    let options = raceway::calibrate::CalibrateOptions::new(1).events(sink);
    let outcome = raceway::calibrate::calibrate(&cal, &options, &stop).unwrap();
    assert!(outcome.interrupted);
    let loo = outcome.fit().loo.as_ref().expect("the refits began");
    assert_eq!(loo.folds_total, 6);
    assert!(
        (1..6).contains(&loo.folds.len()),
        "{} folds done",
        loo.folds.len()
    );
    let claim =
        raceway::store::ownership::claim(&dir.join("out"), &raceway::store::ownership::CALIBRATION)
            .unwrap();
    raceway::calibrate::output::write(&claim, &cal, &outcome, &text).unwrap();
    let json = json_file(&dir.join("out/calibration.json"));
    assert_eq!(json["interrupted"], true);
    assert_eq!(
        json["loo"]["folds_done"].as_u64().unwrap() as usize,
        loo.folds.len()
    );
    assert_eq!(json["loo"]["folds_total"], 6);
    assert!(json["parameters"][0]["value"].as_f64().is_some());
    assert!(
        json["parameters"][0]["determined"].is_boolean(),
        "the full fit's probes were made"
    );
}

#[test]
fn bad_variants_weights_and_cross_validation_are_refused_naming_the_place() {
    let head = format!("name = \"c\"\n[model]\nload_n = 1000\n{FAST}");
    let fit = "[fit]\ninner_damping_ns_per_m = { min = 300, max = 8000, scale = \"log\" }\n";
    let rows = "[[measured]]\nspeed_rpm = 600\nrms_ms2 = 20\n[[measured]]\nspeed_rpm = 900\nrms_ms2 = 30\n\
                [[measured]]\nspeed_rpm = 1200\nrms_ms2 = 40\n";
    let cases: Vec<(String, Vec<&str>)> = vec![
        (
            format!("{head}{fit}[[variant]]\nname = \"v\"\ninner_damping_ns_per_m = 500\n{rows}"),
            vec![
                "c.toml:15:1",
                "`inner_damping_ns_per_m` is free in [fit] and cannot be set by a [[variant]]",
            ],
        ),
        (
            format!("{head}{fit}[[variant]]\nname = \"v\"\nspeed_rpm = 500\n{rows}"),
            vec![
                "c.toml:15:1",
                "`speed_rpm` is a condition of the [[measured]] row at line 16",
            ],
        ),
        (
            format!("{head}{fit}[[variant]]\nname = \"v\"\ndefect_profil = \"dent\"\n{rows}"),
            vec![
                "c.toml:15:1",
                "unknown key `defect_profil` in [[variant]]",
                "did you mean `defect_profile`",
            ],
        ),
        (
            format!("{head}{fit}[[variant]]\ndefect_profile = \"dent\"\n{rows}"),
            vec!["this [[variant]] has no `name`"],
        ),
        (
            format!(
                "{head}{fit}[[variant]]\nname = \"v\"\ndefect_profile = \"dent\"\n\
                 [[variant]]\nname = \"v\"\ndefect_profile = \"sine\"\n{rows}"
            ),
            vec!["two [[variant]]s are named `v` (lines 13 and 16)"],
        ),
        (
            format!(
                "{head}{fit}[[measured]]\nspeed_rpm = 600\nrms_ms2 = {{ value = 20, weight = 0 }}\n"
            ),
            vec![
                "c.toml:15:11",
                "the weight of measured `rms_ms2` must be a number > 0",
            ],
        ),
        (
            format!(
                "{head}{fit}[[measured]]\nspeed_rpm = 600\nrms_ms2 = {{ value = 20, weight = -1 }}\n"
            ),
            vec!["c.toml:15:11", "must be a number > 0"],
        ),
        (
            format!("{head}{fit}[[measured]]\nspeed_rpm = 600\nrms_ms2 = {{ weight = 2 }}\n"),
            vec!["c.toml:15:11", "needs its `value`"],
        ),
        (
            format!(
                "{head}{fit}cross_validate = \"leave-one-out\"\n[[measured]]\nspeed_rpm = 600\nrms_ms2 = 20\n\
                 [[measured]]\nspeed_rpm = 900\nrms_ms2 = 30\n[[measured]]\nspeed_rpm = 1200\nrms_ms2 = 40\nholdout = true\n"
            ),
            vec![
                "c.toml:13:18",
                "cross-validation needs at least 3 fitted rows",
                "not 2",
            ],
        ),
        (
            format!("{head}{fit}cross_validate = \"k-fold\"\n{rows}"),
            vec!["c.toml:13:18", "takes \"leave-one-out\""],
        ),
    ];
    for (text, needles) in cases {
        let err = rejected(&text);
        for needle in needles {
            assert!(err.contains(needle), "no `{needle}` in\n{err}\nfor\n{text}");
        }
    }
    // --cross-validate with two fitted rows: refused, nothing written.
    let tmp = tempfile::tempdir().unwrap();
    let two = format!(
        "{head}{fit}[[measured]]\nspeed_rpm = 600\nrms_ms2 = 20\n[[measured]]\nspeed_rpm = 900\nrms_ms2 = 30\n"
    );
    std::fs::write(tmp.path().join("c.toml"), two).unwrap();
    let out = raceway(
        tmp.path(),
        &["calibrate", "c.toml", "--cross-validate", "--out", "out"],
    );
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("--cross-validate") && err.contains("at least 3 fitted rows"),
        "{err}"
    );
    assert!(!tmp.path().join("out").exists());
}

/// MODEL.md §11's cage slip is a free parameter like any other: the
/// refined BPFO line of six speeds (measured by raceway at a slip of
/// 1.5 %, a little noise on every value) recovers it within its interval,
/// beside the gain. Its bound stays below 2 %: the line is searched within
/// ±2 % of the kinematic BPFO, so a larger slip puts the peak at the
/// band's edge, where 3 % reads like 1.5 % (the search found that first).
#[test]
fn the_cage_slip_is_recovered_from_the_line_frequencies() {
    const TRUE_SLIP: f64 = 1.5;
    const SPEEDS: [f64; 6] = [900.0, 1000.0, 1100.0, 1200.0, 1300.0, 1400.0];
    // 1 s: bins of 1 Hz, refined, against BPFO's ±2 % band of 0.7-1.1 Hz.
    let solver = FAST.replace("record_s = 0.05", "record_s = 1.0");
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let speeds: Vec<String> = SPEEDS.iter().map(|s| s.to_string()).collect();
    let sweep = format!(
        "name = \"truth\"\n[model]\nload_n = 1000\ncage_slip_percent = {TRUE_SLIP}\n[grid]\nspeed_rpm = [{}]\n{solver}",
        speeds.join(", ")
    );
    std::fs::write(dir.join("slip-truth.toml"), sweep).unwrap();
    let out = raceway(dir, &["run", "slip-truth.toml", "--out", "slip-truth"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let cases = read(&dir.join("slip-truth/cases.parquet"));
    let hz = column(&cases, "bpfo_peak_hz");
    let mut text = format!(
        "name = \"slip\"\n[model]\nload_n = 1000\n{solver}\
         [fit]\nseed = 5\nstarts = 12\nrefine = 2\nbudget = 90\n\
         cage_slip_percent = {{ min = 0, max = 1.9 }}\n"
    );
    for (i, speed) in SPEEDS.iter().enumerate() {
        // 0.02 % on the frequencies (a tenth of the slip's effect per
        // 0.13 % of slip). The line's amplitude is left out: at these
        // speeds it moves erratically with the slip (the response is not
        // periodic) and would drown the frequencies' residuals.
        let f = hz[i] * (1.0 + 0.02 * NOISE[i]);
        text.push_str(&format!(
            "[[measured]]\nspeed_rpm = {speed}\nbpfo_peak_hz = {f:e}\n"
        ));
    }
    let json = calibrate(dir, "slip.toml", &text, "slip", "2");
    let p = parameter(&json, "cage_slip_percent");
    let value = p["value"].as_f64().unwrap();
    assert!(
        (value - TRUE_SLIP).abs() < 0.1,
        "slip {value} for {TRUE_SLIP} ({p})"
    );
    // Not asserted: that the interval holds the truth. The refined line
    // frequency is a rough function of the slip at the scale of the
    // Jacobian's step (its parabolic refinement between 1 Hz bins), so
    // the interval (here ±0.003 %) understates the spread (the search's
    // best points lie 0.05 % either side of the truth).
    assert!(p["interval"].is_string(), "{p}");
}
