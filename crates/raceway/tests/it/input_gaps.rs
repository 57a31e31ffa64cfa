//! End-to-end checks of the input gaps of issue 12 (Reliability II, point 5):
//! what the command line says, and the exit status, for inputs that used to
//! slip through or read badly.

use crate::common;
use common::*;

/// One short case.
const ONE_CASE: &str = "name = \"one\"\n[model]\nspeed_rpm = 600\n\
[solver]\nmethod = \"rk4\"\nstep_s = 5e-6\nsettle_s = 0.01\nrecord_s = 0.05\nsample_rate_hz = 5000\noversample = 4\n";

#[test]
fn a_one_case_run_on_one_thread_says_1_case_and_1_thread() {
    let tmp = tempfile::tempdir().unwrap();
    write(tmp.path(), "one.toml", ONE_CASE);
    let out = raceway(tmp.path(), &["run", "one.toml", "--threads", "1"]);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(0), "{err}");
    assert!(err.contains("1 case to run"), "{err}");
    assert!(err.contains("on 1 thread ->"), "{err}");
    // (The progress line's "1/1 cases done" counts of the total.)
    assert!(
        !err.contains(" 1 cases") && !err.contains("1 threads"),
        "{err}"
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("raceway: 1 case (1 ok, 0 failed)"), "{text}");
}

#[test]
fn a_name_too_long_for_a_folder_is_refused_before_anything_is_written() {
    let tmp = tempfile::tempdir().unwrap();
    let name = "n".repeat(300);
    write(
        tmp.path(),
        "long.toml",
        &ONE_CASE.replace("name = \"one\"", &format!("name = \"{name}\"")),
    );
    for command in ["plan", "run"] {
        let out = raceway(tmp.path(), &[command, "long.toml"]);
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(2), "{command}: {err}");
        assert!(
            err.contains("long.toml:1:8: `name` is 300 characters long, at most 200 allowed"),
            "{command}: {err}"
        );
        assert!(!err.contains("File name too long"), "{err}");
    }
    assert!(
        !tmp.path().join("results").exists(),
        "no results/ left behind"
    );
}

#[test]
fn plot_of_a_folder_where_every_case_failed_says_so_and_exits_1() {
    let tmp = tempfile::tempdir().unwrap();
    // RK4 at 1 ms is far beyond its stability limit: both cases diverge.
    write(
        tmp.path(),
        "fail.toml",
        "name = \"fail\"\n[model]\nspeed_rpm = 600\n\
         [solver]\nmethod = \"rk4\"\nstep_s = 1e-3\nsettle_s = 0.01\nrecord_s = 0.1\nsample_rate_hz = 1000\noversample = 1\n\
         [grid]\nload_n = [800, 1000]\n",
    );
    let out = raceway(tmp.path(), &["run", "fail.toml"]);
    assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
    assert!(stderr(&out).contains("2 cases failed"), "{}", stderr(&out));
    let dir = tmp.path().join("results/fail");
    let out = raceway(tmp.path(), &["plot", "results/fail"]);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains(
            "no case in results/fail finished ok (2 failed): nothing to plot; see the failures in results/fail/summary.json"
        ),
        "{err}"
    );
    assert!(!dir.join("plots").exists(), "no blank charts");
}

// Issue 23, point 11: words that misled.

#[test]
fn plot_and_report_say_a_table_the_sweep_asked_for_is_missing_from_the_folder() {
    let tmp = tempfile::tempdir().unwrap();
    write(
        tmp.path(),
        "one.toml",
        &format!("{ONE_CASE}[output]\nspectra = true\n"),
    );
    let out = raceway(tmp.path(), &["run", "one.toml"]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    std::fs::remove_file(tmp.path().join("results/one/spectra.parquet")).unwrap();
    // The manifest lists the file: the integrity check names it first.
    for command in ["plot", "report"] {
        let out = raceway(tmp.path(), &[command, "results/one"]);
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(2), "{command}: {err}");
        assert!(
            err.contains("results/one/spectra.parquet is missing: the run wrote it ("),
            "{command}: {err}"
        );
        assert!(err.contains("with --force"), "the fix: {err}");
        assert!(!err.contains("spectra = false"), "{err}");
    }
    // A folder of a raceway before the checksums (no `files` in its
    // manifest): the sweep's [output] says the table should be there.
    let manifest_path = tmp.path().join("results/one/manifest.json");
    let mut manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&manifest_path).unwrap()).unwrap();
    manifest.as_object_mut().unwrap().remove("files");
    std::fs::write(&manifest_path, manifest.to_string()).unwrap();
    for command in ["plot", "report"] {
        let out = raceway(tmp.path(), &[command, "results/one"]);
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(2), "{command}: {err}");
        assert!(
            err.contains(
                "results/one has no spectra.parquet, but its sweep (one.toml) has \
                 `spectra = true` in [output]: the results folder is damaged or incomplete"
            ),
            "{command}: {err}"
        );
        assert!(
            err.contains("`raceway run one.toml --out results/one --force`"),
            "the fix: {err}"
        );
        assert!(!err.contains("spectra = false"), "{err}");
    }
}

#[test]
fn a_sweep_file_given_to_calibrate_and_a_calibration_file_given_to_plan_say_so() {
    let tmp = tempfile::tempdir().unwrap();
    write(
        tmp.path(),
        "small.toml",
        "name = \"small\"\n[grid]\nspeed_rpm = [600, 900]\n",
    );
    let out = raceway(tmp.path(), &["calibrate", "small.toml"]);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains(
            "small.toml:2:2: this is a sweep file (it has [grid]), not a calibration file: \
             run it with `raceway run small.toml`"
        ),
        "{err}"
    );
    assert!(!err.contains("did you mean `grid`"), "{err}");

    write(
        tmp.path(),
        "cal.toml",
        "name = \"cal\"\n[fit]\nsensor_gain = { min = 0.1, max = 10 }\n\
         [[measured]]\nspeed_rpm = 600\nbpfo_peak_amp_ms2 = 0.1\n",
    );
    for command in ["plan", "run"] {
        let out = raceway(tmp.path(), &[command, "cal.toml"]);
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(2), "{command}: {err}");
        assert!(
            err.contains(
                "cal.toml:2:2: this is a calibration file (it has [fit] or [[measured]]), not a \
                 sweep file: run it with `raceway calibrate cal.toml`"
            ),
            "{command}: {err}"
        );
    }
    assert!(!tmp.path().join("results").exists());
}

#[test]
fn absurd_values_are_refused_naming_the_key_the_value_the_place_and_the_range() {
    let tmp = tempfile::tempdir().unwrap();
    for (key, line, want) in [
        (
            "speed_rpm",
            "speed_rpm = 1e308",
            "x.toml:3:13: `speed_rpm` = 1e308 is out of range: allowed (0, 100000] rpm",
        ),
        (
            "load_n",
            "load_n = 1e308",
            "x.toml:4:10: `load_n` = 1e308 is out of range: allowed [0, 1000000] N",
        ),
        (
            "defect_center_deg",
            "defect_center_deg = 1e308",
            "x.toml:4:21: `defect_center_deg` = 1e308 is out of range: allowed [-360, 360] deg",
        ),
    ] {
        let model = if key == "speed_rpm" {
            format!("{line}\n")
        } else {
            format!("speed_rpm = 600\n{line}\n")
        };
        write(
            tmp.path(),
            "x.toml",
            &format!("name = \"x\"\n[model]\n{model}"),
        );
        for command in ["plan", "run"] {
            let out = raceway(tmp.path(), &[command, "x.toml"]);
            let err = stderr(&out);
            assert_eq!(out.status.code(), Some(2), "{key} {command}: {err}");
            assert!(err.contains(want), "{key} {command}: {err}");
            assert!(
                !err.contains("did not converge") && !err.contains("e.g. step_s = 0"),
                "{err}"
            );
        }
    }
    // A sampled range beyond the key's, likewise.
    write(
        tmp.path(),
        "s.toml",
        "name = \"s\"\n[sample]\nmethod = \"random\"\nn = 4\nseed = 1\n\
         load_n = { min = 0, max = 1e308 }\n[model]\nspeed_rpm = 600\n",
    );
    let out = raceway(tmp.path(), &["plan", "s.toml"]);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("s.toml:6:10: sampled `load_n`: `max`: `load_n` = 1e308 is out of range"),
        "{err}"
    );
}

#[test]
fn a_seed_beyond_toml_integers_names_the_key_the_place_and_the_range() {
    let tmp = tempfile::tempdir().unwrap();
    write(
        tmp.path(),
        "s.toml",
        "name = \"s\"\n[model]\nspeed_rpm = 600\n[sample]\nmethod = \"random\"\nn = 4\n\
         seed = 18446744073709551615\nload_n = { min = 500, max = 1000 }\n",
    );
    let out = raceway(tmp.path(), &["plan", "s.toml"]);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("s.toml:7:8: `seed`: 18446744073709551615 is a number too large"),
        "{err}"
    );
    assert!(
        err.contains("`seed` in [sample] takes a whole number in 0..=9223372036854775807"),
        "{err}"
    );
}
