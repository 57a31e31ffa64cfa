//! Resume: SIGKILL at random points, SIGINT/SIGTERM, refusals, a full disk.

use crate::common;

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::*;

fn clean_run(dir: &Path) -> Duration {
    write(dir, "k.toml", SWEEP);
    let t = Instant::now();
    let o = raceway(dir, &["run", "k.toml", "--out", "clean"]);
    assert!(o.status.success(), "{}", stderr(&o));
    t.elapsed()
}

fn committed_parts(dir: &Path) -> usize {
    std::fs::read_dir(dir.join("parts"))
        .map(|r| {
            r.filter(|e| {
                e.as_ref()
                    .is_ok_and(|e| e.file_name().to_string_lossy().ends_with(".cases.parquet"))
            })
            .count()
        })
        .unwrap_or(0)
}

#[test]
fn sigkill_at_random_points_then_resume_gives_the_clean_run() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let t_clean = clean_run(dir).max(Duration::from_millis(30));
    let mut rng = Rng::from_time();
    eprintln!("seed {}", rng.0);
    let mut kills = 0;
    let mut finished = false;
    for attempt in 0..40 {
        let mut child = Command::new(bin())
            .args(["run", "k.toml", "--out", "r", "--threads", "2"])
            .env("RACEWAY_PART_CASES", "3")
            .current_dir(dir)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        // Anywhere in the first third of a clean run's time: during start-up,
        // mid-case, mid-part-write, during the final assembly.
        let delay = t_clean.mul_f64(rng.unit() / 3.0);
        std::thread::sleep(delay);
        if child.try_wait().unwrap().is_none() {
            child.kill().unwrap(); // SIGKILL
            kills += 1;
        }
        let out = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        eprintln!(
            "attempt {attempt}: delay {delay:?}, status {:?}",
            out.status
        );
        // Done (or killed just after it had finished: this attempt then
        // found the finished run and did nothing).
        if out.status.success() {
            finished = true;
            break;
        }
        assert!(
            out.status.code().is_none(),
            "a run either finishes or is killed, never errors: {err}"
        );
    }
    if !finished {
        // Killed after its complete manifest (before exiting), the run is
        // finished: --resume would then be an error (nothing to resume).
        let complete = std::fs::read_to_string(dir.join("r/manifest.json"))
            .is_ok_and(|t| t.contains("\"state\": \"complete\""));
        let mut args = vec!["run", "k.toml", "--out", "r"];
        if !complete {
            args.push("--resume");
        }
        let o = raceway(dir, &args);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    assert!(kills >= 2, "only {kills} kill(s) hit a running process");
    assert_same_results(&dir.join("clean"), &dir.join("r"));
    assert_eq!(
        files_in(&dir.join("r")),
        [
            "cases.parquet",
            "manifest.json",
            "spectra.parquet",
            "summary.json"
        ]
    );
    // The same command again does nothing (and overwrites nothing).
    let cases = dir.join("r/cases.parquet");
    let before = std::fs::metadata(&cases).unwrap().modified().unwrap();
    let o = raceway(dir, &["run", "k.toml", "--out", "r"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(stderr(&o).contains("nothing to do"), "{}", stderr(&o));
    assert_eq!(
        before,
        std::fs::metadata(&cases).unwrap().modified().unwrap()
    );
    assert_same_results(&dir.join("clean"), &dir.join("r"));
}

/// Starts `raceway run SWEEP --out OUT` on one thread, one case per part,
/// and returns once its first part is committed (the run still going).
fn run_until_first_part(dir: &Path, sweep: &str, out: &str) -> std::process::Child {
    let child = Command::new(bin())
        .args(["run", sweep, "--out", out, "--threads", "1"])
        .env("RACEWAY_PART_CASES", "1")
        .current_dir(dir)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut polls = 0;
    while committed_parts(&dir.join(out)) == 0 {
        polls += 1;
        assert!(polls < 60_000, "no part was ever committed");
        std::thread::sleep(Duration::from_millis(1));
    }
    child
}

fn signal_stops_and_commits(signal: &str, code: i32) {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    clean_run(dir);
    // One case per part, 1 thread: the run is long enough to be signalled
    // after its first commit.
    let child = run_until_first_part(dir, "k.toml", "r");
    let st = Command::new("kill")
        .args([&format!("-{signal}"), &child.id().to_string()])
        .status()
        .unwrap();
    assert!(st.success());
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(code), "{err}");
    // Answered at once: what stops and what is kept.
    assert!(
        err.contains("raceway: stopping: ")
            && err.contains("no new case starts")
            && err.contains("of 60 cases done are kept (committed now)")
            && err.contains("a second signal exits at once"),
        "{err}"
    );
    assert!(err.contains("stopped by signal"), "{err}");
    assert!(err.contains("raceway run k.toml --out r --resume"), "{err}");
    let parts = committed_parts(&dir.join("r"));
    assert!((1..60).contains(&parts), "{parts} parts");
    assert!(!dir.join("r/cases.parquet").exists());
    let o = raceway(dir, &["run", "k.toml", "--out", "r", "--resume"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("found a partial run"), "{}", stderr(&o));
    assert_same_results(&dir.join("clean"), &dir.join("r"));
}

#[test]
fn sigterm_stops_commits_and_says_how_to_resume() {
    signal_stops_and_commits("TERM", 143);
}

#[test]
fn sigint_stops_commits_and_says_how_to_resume() {
    signal_stops_and_commits("INT", 130);
}

/// A partial run made by failing the second part's commit (the injected
/// fault is a full disk's error).
fn partial_run(dir: &Path) {
    let o = raceway_env(
        dir,
        &["run", "k.toml", "--out", "r"],
        &[
            ("RACEWAY_PART_CASES", "4"),
            ("RACEWAY_FAIL_COMMIT_AFTER", "1"),
        ],
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("No space left on device"),
        "{}",
        stderr(&o)
    );
    assert_eq!(committed_parts(&dir.join("r")), 1);
}

#[test]
fn resume_refuses_a_changed_sweep_or_version_and_force_starts_over() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    clean_run(dir);
    let o = raceway(dir, &["run", "k.toml", "--out", "nothing", "--resume"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("no partial run"), "{}", stderr(&o));

    partial_run(dir);
    write(
        dir,
        "k.toml",
        &SWEEP.replace("load_n = 1000", "load_n = 1100"),
    );
    let o = raceway(dir, &["run", "k.toml", "--out", "r"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("`load_n`: 1000 then, 1100 now"),
        "{}",
        stderr(&o)
    );
    write(dir, "k.toml", SWEEP);

    let manifest = dir.join("r/manifest.json");
    let text = std::fs::read_to_string(&manifest).unwrap();
    let mut m: serde_json::Value = serde_json::from_str(&text).unwrap();
    m["raceway_version"] = "0.0.1".into();
    std::fs::write(&manifest, m.to_string()).unwrap();
    let o = raceway(dir, &["run", "k.toml", "--out", "r", "--resume"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("raceway version 0.0.1 started the run"),
        "{}",
        stderr(&o)
    );
    let o = raceway(dir, &["run", "k.toml", "--out", "r", "--shard", "0/2"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("this is shard 0/2"), "{}", stderr(&o));
    std::fs::write(&manifest, text).unwrap();

    // The same command resumes (and says so); the result is the clean run's.
    let o = raceway(dir, &["run", "k.toml", "--out", "r"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("found a partial run in r: 4 of 60 cases committed"),
        "{}",
        stderr(&o)
    );
    assert_same_results(&dir.join("clean"), &dir.join("r"));

    // --force starts over a finished run.
    let o = raceway(dir, &["run", "k.toml", "--out", "r", "--force"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("0 already committed"), "{}", stderr(&o));
    assert_same_results(&dir.join("clean"), &dir.join("r"));
}

/// A size-limited tmpfs, unmounted on drop.
struct Tmpfs(std::path::PathBuf);

impl Tmpfs {
    fn mount(at: &Path, size: &str) -> Tmpfs {
        std::fs::create_dir_all(at).unwrap();
        let out = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(at)
            .output()
            .expect("running mount");
        assert!(
            out.status.success(),
            "this test needs to mount a size-limited tmpfs (run as root): {}",
            String::from_utf8_lossy(&out.stderr)
        );
        Tmpfs(at.to_path_buf())
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

#[test]
fn a_full_disk_fails_clearly_and_keeps_the_committed_parts() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    clean_run(dir);
    let disk = Tmpfs::mount(&dir.join("disk"), "96k");
    let o = raceway_env(
        dir,
        &["run", "k.toml", "--out", "disk/r"],
        &[("RACEWAY_PART_CASES", "3")],
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(err.contains("No space left on device"), "{err}");
    assert!(err.contains("committing finished cases"), "{err}");
    assert!(err.contains("committed parts are kept"), "{err}");
    let parts = committed_parts(&dir.join("disk/r"));
    assert!(parts >= 1, "no part survived");
    // No temporaries are left behind.
    for f in files_in(&dir.join("disk/r/parts")) {
        assert!(!f.starts_with('.'), "temporary left: {f}");
    }
    // Moved to a disk with room, the partial run resumes to the clean result.
    let copy = Command::new("cp")
        .args(["-r", "disk/r", "r"])
        .current_dir(dir)
        .status()
        .unwrap();
    assert!(copy.success());
    drop(disk);
    let o = raceway(dir, &["run", "k.toml", "--out", "r", "--resume"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains(&format!("{} of 60 cases committed", 3 * parts)),
        "{}",
        stderr(&o)
    );
    assert_same_results(&dir.join("clean"), &dir.join("r"));
}

/// The long tables of issue 6 (waveforms, Poincaré points) go through the
/// same parts as spectra: an interrupted run resumes to the clean result,
/// and shards merge to it.
#[test]
fn waveforms_and_poincare_points_survive_resume_and_merge() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let sweep = SWEEP.replace(
        "[output]\n",
        "[output]\nwaveforms = true\npoincare = true\n",
    );
    write(dir, "w.toml", &sweep);
    let o = raceway(dir, &["run", "w.toml", "--out", "clean"]);
    assert!(o.status.success(), "{}", stderr(&o));
    // Interrupted after the first part, then resumed.
    let o = raceway_env(
        dir,
        &["run", "w.toml", "--out", "r"],
        &[
            ("RACEWAY_PART_CASES", "4"),
            ("RACEWAY_FAIL_COMMIT_AFTER", "1"),
        ],
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let o = raceway(dir, &["run", "w.toml", "--out", "r"]);
    assert!(o.status.success(), "{}", stderr(&o));
    // Two shards, merged.
    for k in ["0/2", "1/2"] {
        let out = format!("s{}", &k[..1]);
        let o = raceway(dir, &["run", "w.toml", "--out", &out, "--shard", k]);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    let o = raceway(dir, &["merge", "s0", "s1", "--out", "m"]);
    assert!(o.status.success(), "{}", stderr(&o));
    for other in ["r", "m"] {
        assert_same_results(&dir.join("clean"), &dir.join(other));
        for table in ["waveforms.parquet", "poincare.parquet"] {
            let (a, b) = (
                read(&dir.join("clean").join(table)),
                read(&dir.join(other).join(table)),
            );
            assert!(a.num_rows() > 0, "{table} is empty");
            assert_eq!(a, b, "{other}/{table} differs from the clean run");
        }
    }
}

/// One writer per results folder: while a run is going, the same command,
/// `--force`, `--resume`, a different sweep and a merge into its folder are
/// all refused at once (exit 2, naming the running process), touching
/// nothing; plot, report and diff refuse the unfinished folder saying how to
/// finish it; the run then finishes equal to a clean run, and its lock goes
/// with it.
#[test]
fn a_second_writer_is_refused_while_a_run_holds_the_folder() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    clean_run(dir);
    // Records ten times longer than the clean run's: the run lasts seconds,
    // far longer than the refused commands below take.
    write(
        dir,
        "long.toml",
        &SWEEP.replace("record_s = 0.05", "record_s = 0.5"),
    );
    let o = raceway(dir, &["run", "long.toml", "--out", "clean-long"]);
    assert!(o.status.success(), "{}", stderr(&o));
    write(
        dir,
        "other.toml",
        &SWEEP.replace("name = \"k\"", "name = \"other\""),
    );
    let child = run_until_first_part(dir, "long.toml", "r");
    let pid = child.id().to_string();
    for args in [
        vec!["run", "long.toml", "--out", "r"],
        vec!["run", "long.toml", "--out", "r", "--force"],
        vec!["run", "long.toml", "--out", "r", "--resume"],
        vec!["run", "other.toml", "--out", "r"],
        vec!["merge", "clean", "--out", "r", "--force"],
    ] {
        let o = raceway(dir, &args);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains("is in use by raceway (pid ") && err.contains(&pid),
            "{args:?}: {err}"
        );
    }
    // The readers refuse the unfinished folder and say how to finish it.
    for args in [
        vec!["plot", "r"],
        vec!["report", "r"],
        vec!["diff", "clean", "r"],
    ] {
        let o = raceway(dir, &args);
        let err = stderr(&o);
        assert_ne!(o.status.code(), Some(0), "{args:?}: {err}");
        assert!(
            err.contains("holds an unfinished run of sweep k")
                && err.contains("raceway run long.toml --out r --resume"),
            "{args:?}: {err}"
        );
    }
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_same_results(&dir.join("clean-long"), &dir.join("r"));
    assert!(!dir.join("r/.raceway.lock").exists());
}

/// Races two `raceway run` on one results folder: the second starts after
/// a random delay (up to twice the clean run's time, so it lands at
/// start-up, mid-run, during the final assembly or after it). Returns each
/// one's (status, stderr).
fn race(
    dir: &Path,
    first: &str,
    second: &str,
    t_clean: Duration,
    rng: &mut Rng,
) -> [(i32, String); 2] {
    let out = "raced";
    let _ = std::fs::remove_dir_all(dir.join(out));
    let spawn = |sweep: &str| {
        Command::new(bin())
            .args(["run", sweep, "--out", out, "--threads", "2"])
            .env("RACEWAY_PART_CASES", "4")
            .current_dir(dir)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let a = spawn(first);
    std::thread::sleep(t_clean.mul_f64(2.0 * rng.unit()));
    let b = spawn(second);
    [a, b].map(|c| {
        let o = c.wait_with_output().unwrap();
        (
            o.status.code().expect("not signalled"),
            String::from_utf8_lossy(&o.stderr).into_owned(),
        )
    })
}

#[test]
fn two_runs_raced_on_one_folder_leave_one_writer_and_a_whole_folder() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    // Every table on: the temporaries of all four are in play.
    let every_table = SWEEP.replace(
        "[output]\n",
        "[output]\nwaveforms = true\npoincare = true\n",
    );
    let other = every_table
        .replace("name = \"k\"", "name = \"other\"")
        .replace("[300, 600, 900, 1200, 1500]", "[400, 800, 1600]");
    write(dir, "k.toml", &every_table);
    write(dir, "other.toml", &other);
    let t = Instant::now();
    for (sweep, out) in [("k.toml", "clean-k"), ("other.toml", "clean-other")] {
        let o = raceway(dir, &["run", sweep, "--out", out]);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    let t_clean = (t.elapsed() / 2).max(Duration::from_millis(20));
    let mut rng = Rng::from_time();
    eprintln!("seed {}", rng.0);
    let (mut refused, mut after) = (0, 0);
    for attempt in 0..24 {
        let sweeps = if attempt % 2 == 0 {
            ["k.toml", "k.toml"]
        } else {
            ["k.toml", "other.toml"]
        };
        let outcomes = race(dir, sweeps[0], sweeps[1], t_clean, &mut rng);
        eprintln!(
            "attempt {attempt}: {sweeps:?}: {:?}",
            outcomes.each_ref().map(|o| o.0)
        );
        let in_use: Vec<bool> = outcomes
            .iter()
            .map(|(_, e)| e.contains("is in use by raceway ("))
            .collect();
        let folder = dir.join("raced");
        let winner = match in_use[..] {
            // One met the other's lock: exit 2, nothing touched; the
            // other ran the whole sweep.
            [true, false] | [false, true] => {
                let w = usize::from(in_use[0]);
                assert_eq!(outcomes[1 - w].0, 2, "{}", outcomes[1 - w].1);
                assert_eq!(outcomes[w].0, 0, "{}", outcomes[w].1);
                refused += 1;
                w
            }
            // The second came after the first had finished: the same sweep
            // finds nothing to do, another is refused for the finished folder.
            [false, false] => {
                after += 1;
                assert_eq!(outcomes[0].0, 0, "{}", outcomes[0].1);
                let err = &outcomes[1].1;
                if sweeps[1] == sweeps[0] {
                    assert_eq!(outcomes[1].0, 0, "{err}");
                    assert!(err.contains("nothing to do"), "{err}");
                } else {
                    assert_eq!(outcomes[1].0, 2, "{err}");
                    assert!(err.contains("holds a finished run of sweep k"), "{err}");
                }
                0
            }
            _ => panic!("both refused: {outcomes:?}"),
        };
        // Always one whole run, bitwise as a clean one.
        let clean = dir.join(if sweeps[winner] == "k.toml" {
            "clean-k"
        } else {
            "clean-other"
        });
        assert_same_results(&clean, &folder);
        for table in ["waveforms.parquet", "poincare.parquet"] {
            assert_eq!(
                read(&clean.join(table)),
                read(&folder.join(table)),
                "{table}"
            );
        }
        let leftovers: Vec<String> = files_in(&folder)
            .into_iter()
            .filter(|f| f.starts_with('.'))
            .collect();
        assert!(
            leftovers.is_empty(),
            "temporaries or lock left: {leftovers:?}"
        );
    }
    eprintln!("{refused} races met a live run, {after} came after it");
    assert!(refused >= 4, "only {refused} of 24 races met a live run");
}

/// Starts a run of `sweep` into `r`, SIGKILLs it once it has committed a
/// few parts, and returns the committed parts' cases files.
fn killed_after_some_parts(dir: &Path, sweep: &str) -> Vec<std::path::PathBuf> {
    killed_after_parts(dir, sweep, "r", 3)
}

/// [`killed_after_some_parts`] into `out`, after `parts` parts.
fn killed_after_parts(dir: &Path, sweep: &str, out: &str, parts: usize) -> Vec<std::path::PathBuf> {
    let mut child = run_until_first_part(dir, sweep, out);
    let mut polls = 0;
    while committed_parts(&dir.join(out)) < parts && child.try_wait().unwrap().is_none() {
        polls += 1;
        assert!(polls < 60_000, "the run never committed {parts} parts");
        std::thread::sleep(Duration::from_millis(1));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(
        !dir.join(out).join("cases.parquet").exists(),
        "killed before the end"
    );
    let mut parts: Vec<_> = std::fs::read_dir(dir.join(out).join("parts"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.to_string_lossy().ends_with(".cases.parquet"))
        .collect();
    parts.sort();
    parts
}

#[test]
fn a_comment_only_edit_resumes_and_a_changed_value_is_named() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    clean_run(dir);
    let parts = killed_after_some_parts(dir, "k.toml");
    assert!(parts.len() >= 3);
    // A changed value: refused, naming the key, both values, and the way out.
    write(
        dir,
        "k.toml",
        &SWEEP.replace("load_n = 1000", "load_n = 500"),
    );
    let o = raceway(dir, &["run", "k.toml", "--out", "r"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("`load_n`: 1000 then, 500 now"),
        "{}",
        stderr(&o)
    );
    assert!(stderr(&o).contains("--force"), "{}", stderr(&o));
    // Comments, layout and number forms change no case: resumed.
    let edited = format!(
        "# tuned for the rig\n{}",
        SWEEP
            .replace("load_n = 1000", "load_n = 1e3   # N")
            .replace("step_s = 5e-6", "step_s = 0.000005")
    );
    write(dir, "k.toml", &edited);
    let o = raceway(dir, &["run", "k.toml", "--out", "r"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("but not its cases"), "{}", stderr(&o));
    assert!(stderr(&o).contains("found a partial run"), "{}", stderr(&o));
    assert_same_results(&dir.join("clean"), &dir.join("r"));
    // The manifest now records the file as it is.
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("r/manifest.json")).unwrap())
            .unwrap();
    assert_eq!(m["sweep_text"], edited.as_str());
}

#[test]
fn a_corrupt_part_is_set_aside_and_only_its_cases_run_again() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    clean_run(dir);
    let parts = killed_after_parts(dir, "k.toml", "r", 4);
    // A part of another sweep's run, copied in under a name of this run's.
    write(
        dir,
        "other.toml",
        &SWEEP.replace("load_n = 1000", "load_n = 900"),
    );
    let foreign = killed_after_parts(dir, "other.toml", "o", 1);
    let foreign_stem = "part-0-0-000999";
    let foreign_from = foreign[0]
        .file_name()
        .unwrap()
        .to_string_lossy()
        .replace(".cases.parquet", "");
    for suffix in [".cases.parquet", ".spectra.parquet", ".sha256.json"] {
        let from = foreign[0]
            .to_string_lossy()
            .replace(".cases.parquet", suffix);
        let to = dir.join("r/parts").join(format!("{foreign_stem}{suffix}"));
        std::fs::copy(from, &to).unwrap();
        if suffix == ".sha256.json" {
            // Its checksums renamed too: only the metadata tells.
            let text = std::fs::read_to_string(&to).unwrap();
            std::fs::write(&to, text.replace(&foreign_from, foreign_stem)).unwrap();
        }
    }
    // One byte flipped in the middle of a part's cases file (it may well
    // still decode: only the checksum tells).
    let mut bytes = std::fs::read(&parts[2]).unwrap();
    let at = bytes.len() / 3;
    bytes[at] ^= 0x01;
    std::fs::write(&parts[2], bytes).unwrap();
    // One part's cases file truncated, another's spectra garbled mid-file.
    let truncated = &parts[0];
    let len = std::fs::metadata(truncated).unwrap().len();
    std::fs::OpenOptions::new()
        .write(true)
        .open(truncated)
        .unwrap()
        .set_len(len / 2)
        .unwrap();
    let spectra = std::path::PathBuf::from(
        parts[1]
            .to_string_lossy()
            .replace(".cases.parquet", ".spectra.parquet"),
    );
    let mut bytes = std::fs::read(&spectra).unwrap();
    let mid = bytes.len() / 2;
    for b in &mut bytes[mid - 64..mid + 64] {
        *b = !*b;
    }
    std::fs::write(&spectra, bytes).unwrap();
    let o = raceway(dir, &["run", "k.toml", "--out", "r"]);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    let stem = |p: &Path| {
        p.file_name()
            .unwrap()
            .to_string_lossy()
            .trim_end_matches(".cases.parquet")
            .to_string()
    };
    for p in [&parts[0], &parts[1], &parts[2]] {
        assert!(
            err.contains(&format!(
                "committed part {} is bad and was set aside",
                stem(p)
            )),
            "{err}"
        );
        assert!(
            dir.join("r/set-aside")
                .join(p.file_name().unwrap())
                .exists()
        );
    }
    assert!(err.contains("does not match its checksum"), "{err}");
    assert!(
        err.contains(&format!(
            "committed part {foreign_stem} is bad and was set aside"
        )),
        "{err}"
    );
    assert!(
        err.contains("it was written for other cases (sweep k, cases sha256 "),
        "{err}"
    );
    assert_same_results(&dir.join("clean"), &dir.join("r"));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("r/summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["set_aside_parts"].as_array().unwrap().len(), 4);
}

#[test]
fn the_summary_of_a_resumed_run_reports_the_whole_run() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    clean_run(dir);
    let t = Instant::now();
    let parts = killed_after_some_parts(dir, "k.toml");
    let first_wall_s = t.elapsed().as_secs_f64();
    let o = raceway(dir, &["run", "k.toml", "--out", "r", "--threads", "2"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("(the whole run: "), "{stdout}");
    assert!(stdout.contains(" over 2 invocations)"), "{stdout}");
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("r/summary.json")).unwrap())
            .unwrap();
    let invocations = s["invocations"].as_array().unwrap();
    assert_eq!(invocations.len(), 2, "{s}");
    assert_eq!(invocations[0]["threads"], 1);
    assert_eq!(invocations[1]["threads"], 2);
    let committed_first = invocations[0]["cases"].as_u64().unwrap() as usize;
    assert_eq!(committed_first, parts.len(), "one case per part: {s}");
    assert_eq!(
        committed_first + invocations[1]["cases"].as_u64().unwrap() as usize,
        60
    );
    let wall: f64 = invocations
        .iter()
        .map(|i| i["wall_s"].as_f64().unwrap())
        .sum();
    // (serde_json's default float parsing is not always correctly rounded:
    // compare to 1e-12, not bitwise.)
    let total = s["wall_s"].as_f64().unwrap();
    assert!((total - wall).abs() <= 1e-12 * wall, "{total} vs {wall}");
    // The first invocation's record is at its last commit: before the kill.
    assert!(invocations[0]["wall_s"].as_f64().unwrap() <= first_wall_s);
    assert_eq!(s["threads"], 2, "the most threads any invocation used");
    assert_eq!(s["started_at"], invocations[0]["started_at"]);
    let throughput = s["throughput_cases_per_s"].as_f64().unwrap();
    assert!((throughput - 60.0 / wall).abs() <= 1e-9 * throughput, "{s}");
    assert_eq!(
        s["resumed_cases"].as_u64().unwrap() as usize,
        committed_first
    );
}

/// Issue 23: a failed `run --resume` into a new path left an empty folder.
/// A command that fails before writing anything removes the folders it
/// created (and only those: an empty folder the user made stays).
#[test]
fn a_failed_resume_into_a_new_path_leaves_no_folder() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    write(dir, "k.toml", SWEEP);
    let o = raceway(dir, &["run", "k.toml", "--out", "new/r", "--resume"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("holds no partial run to resume"),
        "{}",
        stderr(&o)
    );
    assert!(!dir.join("new").exists(), "{:?}", files_in(dir));
    std::fs::create_dir(dir.join("mine")).unwrap();
    let o = raceway(dir, &["run", "k.toml", "--out", "mine", "--resume"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(dir.join("mine").is_dir() && files_in(&dir.join("mine")).is_empty());
}

/// The manifest is the folder's marker and comes first: a run stopped
/// right after its first commit is a raceway folder (its manifest is
/// there, `running`), which the next run resumes rather than refuses.
#[test]
fn a_stopped_run_leaves_a_marked_folder_that_resumes() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    write(dir, "k.toml", SWEEP);
    let o = raceway_env(
        dir,
        &["run", "k.toml", "--out", "r"],
        &[
            ("RACEWAY_PART_CASES", "4"),
            ("RACEWAY_FAIL_COMMIT_AFTER", "0"),
        ],
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("r/manifest.json")).unwrap())
            .unwrap();
    assert_eq!(m["state"], "running");
    assert!(m["run_id"].is_string());
    let o = raceway(dir, &["run", "k.toml", "--out", "r"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let done: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("r/manifest.json")).unwrap())
            .unwrap();
    assert_eq!(done["run_id"], m["run_id"], "a resumed run keeps its id");
}

#[test]
fn run_on_a_finished_folder_with_a_file_missing_or_truncated_is_an_error_naming_it() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    write(dir, "design.toml", DESIGN);
    let o = raceway(dir, &["run", "design.toml", "--out", "done"]);
    assert!(o.status.success(), "{}", stderr(&o));
    // Whole: the same command has nothing to do; --resume has nothing to resume.
    let o = raceway(dir, &["run", "design.toml", "--out", "done"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(stderr(&o).contains("nothing to do"), "{}", stderr(&o));
    let o = raceway(dir, &["run", "design.toml", "--out", "done", "--resume"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("--resume: done holds the finished run of this sweep (16 cases): there is nothing to resume"),
        "{}",
        stderr(&o)
    );
    for broken in ["deleted", "truncated"] {
        copy_folder(&dir.join("done"), &dir.join(broken));
        let cases = dir.join(broken).join("cases.parquet");
        if broken == "deleted" {
            std::fs::remove_file(&cases).unwrap();
        } else {
            let bytes = std::fs::read(&cases).unwrap();
            std::fs::write(&cases, &bytes[..bytes.len() - 100]).unwrap();
        }
        for extra in [None, Some("--resume")] {
            let mut args = vec!["run", "design.toml", "--out", broken];
            args.extend(extra);
            let o = raceway(dir, &args);
            let err = stderr(&o);
            assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
            assert!(!err.contains("nothing to do"), "{args:?}: {err}");
            let named = if broken == "deleted" {
                format!("{broken}/cases.parquet is missing: the run wrote it")
            } else {
                format!("{broken}/cases.parquet changed after the run (xxh3 recorded")
            };
            assert!(
                err.contains(&named) && err.contains("--force"),
                "{args:?}: {err}"
            );
        }
        // --force runs it again, whole.
        let o = raceway(dir, &["run", "design.toml", "--out", broken, "--force"]);
        assert!(o.status.success(), "{}", stderr(&o));
        let o = raceway(dir, &["diff", "done", broken]);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    }
}

/// A `raceway` process whose stderr is read line by line as it comes.
struct Watched {
    child: std::process::Child,
    lines: std::sync::mpsc::Receiver<String>,
    seen: Vec<String>,
}

impl Watched {
    fn spawn(dir: &Path, args: &[&str], env: &[(&str, &str)]) -> Watched {
        let mut child = Command::new(bin())
            .args(args)
            .envs(env.iter().copied())
            .current_dir(dir)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let stderr = child.stderr.take().unwrap();
        let (tx, lines) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            use std::io::BufRead;
            for line in std::io::BufReader::new(stderr).lines() {
                let Ok(line) = line else { break };
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        Watched {
            child,
            lines,
            seen: Vec::new(),
        }
    }

    /// Waits (at most 60 s) for a stderr line containing `needle`.
    fn wait_for(&mut self, needle: &str) -> String {
        let deadline = Instant::now() + Duration::from_secs(60);
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.lines.recv_timeout(left) {
                Ok(line) => {
                    self.seen.push(line.clone());
                    if line.contains(needle) {
                        return line;
                    }
                }
                Err(_) => panic!("no line with {needle:?}; stderr:\n{}", self.seen.join("\n")),
            }
        }
    }

    fn signal(&self, signal: &str) {
        let st = Command::new("kill")
            .args([&format!("-{signal}"), &self.child.id().to_string()])
            .status()
            .unwrap();
        assert!(st.success());
    }

    /// Waits for the exit: its status code and all of stderr.
    fn finish(mut self) -> (Option<i32>, String) {
        let status = self.child.wait().unwrap();
        // The reader ends when the pipe closes.
        self.seen.extend(self.lines.iter());
        (status.code(), self.seen.join("\n"))
    }
}

/// SWEEP's solver with one case at 1200 rpm, RK4 at 1 µs and `settle_s`.
fn one_case_sweep(name: &str, settle_s: f64) -> String {
    format!(
        "name = \"{name}\"\n[model]\nload_n = 1000\nspeed_rpm = 1200\ndefect_amplitude_um = 10\n\
         [solver]\nmethod = \"rk4\"\nstep_s = 1e-6\nsettle_s = {settle_s}\nrecord_s = 0.05\n\
         sample_rate_hz = 5000\noversample = 4\n[output]\nspectra = true\nspectra_max_hz = 500\n"
    )
}

fn manifest_state(dir: &Path) -> String {
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("manifest.json")).unwrap()).unwrap();
    m["state"].as_str().unwrap().to_string()
}

/// A case of 60 s simulated settle (about 20 s of work) ignored the first
/// signal for as long as it ran: now SIGINT stops it inside the
/// integration, at once, saying which case stops; nothing is committed
/// or failed, and a resume runs it again (and SIGTERM stops that one too).
#[test]
fn sigint_stops_a_long_case_inside_its_integration() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    write(dir, "long.toml", &one_case_sweep("long", 60.0));
    for (attempt, (signal, code)) in [("INT", 130), ("TERM", 143)].into_iter().enumerate() {
        let mut args = vec!["run", "long.toml", "--out", "r", "--threads", "1"];
        if attempt > 0 {
            args.push("--resume");
        }
        let mut run = Watched::spawn(dir, &args, &[]);
        run.wait_for("1 case to run");
        // Inside the integration (the start-up takes milliseconds).
        std::thread::sleep(Duration::from_millis(300));
        let t = Instant::now();
        run.signal(signal);
        let line = run.wait_for("raceway: stopping:");
        let answered = t.elapsed();
        let (status, err) = run.finish();
        let exited = t.elapsed();
        eprintln!("SIG{signal}: answered after {answered:?}, exited after {exited:?}");
        assert_eq!(status, Some(code), "{err}");
        assert!(
            exited < Duration::from_secs(5),
            "exited {exited:?} after SIG{signal}: {err}"
        );
        assert!(
            line.contains("the case in flight (case_id 0) stops and runs again on resume")
                && line.contains("0 of 1 case done are kept")
                && line.contains("a second signal exits at once"),
            "{line}"
        );
        assert!(err.contains("stopped by signal"), "{err}");
        assert!(
            err.contains("raceway run long.toml --out r --resume"),
            "{err}"
        );
        if attempt > 0 {
            assert!(
                err.contains("found a partial run in r: 0 of 1 cases committed"),
                "{err}"
            );
        }
        assert_eq!(
            committed_parts(&dir.join("r")),
            0,
            "the stopped case is not committed"
        );
        assert_eq!(manifest_state(&dir.join("r")), "running");
        assert!(!dir.join("r/cases.parquet").exists());
    }
}

/// A case stopped in flight runs again on resume, to the clean run's
/// result; the stop comes well before the case could have finished (a
/// third of a clean run of it, measured beside it).
#[test]
fn a_case_stopped_in_flight_resumes_to_the_clean_result() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    // 8 s simulated at 1 µs: about 3 s of work.
    write(dir, "m.toml", &one_case_sweep("m", 8.0));
    let clean_started = Instant::now();
    let mut clean = Command::new(bin())
        .args(["run", "m.toml", "--out", "clean", "--threads", "1"])
        .current_dir(dir)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut run = Watched::spawn(dir, &["run", "m.toml", "--out", "r", "--threads", "1"], &[]);
    run.wait_for("1 case to run");
    std::thread::sleep(Duration::from_millis(300));
    let t = Instant::now();
    run.signal("INT");
    let line = run.wait_for("raceway: stopping:");
    let (status, err) = run.finish();
    let exited = t.elapsed();
    assert!(clean.wait().unwrap().success());
    let clean_s = clean_started.elapsed();
    eprintln!("exited {exited:?} after SIGINT; the clean run took {clean_s:?}");
    assert_eq!(status, Some(130), "{err}");
    assert!(exited < Duration::from_secs(5), "{err}");
    assert!(
        exited < clean_s / 3,
        "exited {exited:?} after SIGINT, the case takes {clean_s:?}"
    );
    assert!(line.contains("the case in flight (case_id 0)"), "{line}");
    assert_eq!(committed_parts(&dir.join("r")), 0);
    let o = raceway(dir, &["run", "m.toml", "--out", "r", "--resume"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("found a partial run in r: 0 of 1 cases committed"),
        "{}",
        stderr(&o)
    );
    assert_same_results(&dir.join("clean"), &dir.join("r"));
    let o = raceway(dir, &["diff", "clean", "r"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
}

/// A signal that lands inside the final assembly (held there by the
/// RACEWAY_ASSEMBLY_PAUSE hook, at `stage`) rolls it back: exit 128 +
/// signal, the final files gone (and only those: a file of the user's
/// stays), every part and the running manifest kept, readers refuse the
/// folder; the same command then assembles it to the clean run's result.
fn signal_during_assembly(signal: &str, code: i32, stage: &str) {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    clean_run(dir);
    let mut run = Watched::spawn(
        dir,
        &["run", "k.toml", "--out", "r"],
        &[("RACEWAY_ASSEMBLY_PAUSE", stage)],
    );
    run.wait_for(&format!("the assembly waits (at {stage})"));
    std::fs::write(dir.join("r/notes.txt"), "the user's").unwrap();
    if stage == "renamed" {
        assert!(dir.join("r/cases.parquet").exists(), "renamed into place");
    }
    run.signal(signal);
    let (status, err) = run.finish();
    assert_eq!(status, Some(code), "{err}");
    assert!(err.contains("stopped during the final assembly"), "{err}");
    assert!(err.contains("all 60 cases stay committed"), "{err}");
    assert!(err.contains("raceway run k.toml --out r --resume"), "{err}");
    let r = dir.join("r");
    assert_eq!(manifest_state(&r), "running");
    assert_eq!(
        files_in(&r),
        ["manifest.json", "notes.txt", "parts"],
        "the final files and the temporaries are gone, the rest stays"
    );
    assert_eq!(committed_parts(&r), 2, "60 cases in parts of 32");
    let o = raceway(dir, &["report", "r"]);
    assert_ne!(o.status.code(), Some(0));
    assert!(
        stderr(&o).contains("holds an unfinished run"),
        "{}",
        stderr(&o)
    );
    let o = raceway(dir, &["run", "k.toml", "--out", "r"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("found a partial run in r: 60 of 60 cases committed"),
        "{}",
        stderr(&o)
    );
    assert_same_results(&dir.join("clean"), &r);
    assert_eq!(manifest_state(&r), "complete");
    assert!(r.join("notes.txt").exists());
}

#[test]
fn sigterm_during_the_assembly_rolls_it_back_and_exits_143() {
    signal_during_assembly("TERM", 143, "cases");
}

#[test]
fn sigint_after_the_final_files_are_renamed_rolls_them_back_and_exits_130() {
    signal_during_assembly("INT", 130, "renamed");
}
