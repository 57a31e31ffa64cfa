//! End-to-end checks of the input gaps of issue 12 (Reliability II, point 5):
//! what the command line says, and the exit status, for inputs that used to
//! slip through or read badly.

mod common;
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
