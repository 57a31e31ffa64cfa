//! `raceway schema`, `init`, `completions` and `man` end to end, and the
//! schema fixtures of `tests/schema/` (which `.ci/schema-check` also gives
//! check-jsonschema): every accepted file is accepted by the parser, every
//! rejected one is rejected with the message on its `# expect:` line.

use crate::common::{raceway, stderr};
use std::path::{Path, PathBuf};
use std::process::Output;

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn tomls(dir: &str) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(repo().join(dir))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    files
}

#[test]
fn schema_prints_the_shipped_files() {
    for (args, file) in [
        (&["schema"][..], "sweeps/raceway.schema.json"),
        (&["schema", "sweep"][..], "sweeps/raceway.schema.json"),
        (
            &["schema", "calibration"][..],
            "sweeps/raceway-calibration.schema.json",
        ),
        (
            &["schema", "summary"][..],
            "sweeps/raceway-summary.schema.json",
        ),
        (
            &["schema", "manifest"][..],
            "sweeps/raceway-manifest.schema.json",
        ),
    ] {
        let out = raceway(&repo(), args);
        assert!(out.status.success(), "{}", stderr(&out));
        let shipped = std::fs::read_to_string(repo().join(file)).unwrap();
        assert!(
            stdout(&out) == shipped,
            "{file} is not `raceway {}`'s output: regenerate it",
            args.join(" ")
        );
        let json: serde_json::Value = serde_json::from_str(&shipped).unwrap();
        assert_eq!(
            json["$schema"],
            "https://json-schema.org/draft/2020-12/schema"
        );
    }
}

#[test]
fn rejected_fixtures_are_rejected_with_their_message() {
    let mut n = 0;
    for (dir, command) in [
        ("tests/schema/rejected", "plan"),
        ("tests/schema/rejected-calibration", "calibrate"),
    ] {
        for file in tomls(dir) {
            let text = std::fs::read_to_string(&file).unwrap();
            let expect = text
                .lines()
                .find_map(|l| l.strip_prefix("# expect: "))
                .unwrap_or_else(|| panic!("{} has no `# expect:` line", file.display()));
            let tmp = tempfile::tempdir().unwrap();
            let out = raceway(tmp.path(), &[command, file.to_str().unwrap()]);
            let err = stderr(&out);
            assert_eq!(out.status.code(), Some(2), "{}: {err}", file.display());
            assert!(
                err.contains(expect),
                "{}: expected {expect:?} in:\n{err}",
                file.display()
            );
            assert_eq!(std::fs::read_dir(tmp.path()).unwrap().count(), 0);
            n += 1;
        }
    }
    assert!(n >= 10, "{n}");
}

#[test]
fn accepted_fixtures_and_shipped_sweeps_plan() {
    let mut files = tomls("tests/schema/accepted");
    files.extend(tomls("sweeps").into_iter().filter(|f| {
        !std::fs::read_to_string(f)
            .unwrap_or_default()
            .contains("\n[[measured]]")
    }));
    assert!(files.len() >= 7);
    for file in files {
        let out = raceway(&repo(), &["plan", file.to_str().unwrap()]);
        assert!(out.status.success(), "{}: {}", file.display(), stderr(&out));
    }
}

#[test]
fn init_writes_a_runnable_file_and_never_overwrites() {
    let tmp = tempfile::tempdir().unwrap();
    let out = raceway(tmp.path(), &["init"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        stdout(&out).contains("wrote sweep.toml"),
        "{}",
        stdout(&out)
    );
    let text = std::fs::read_to_string(tmp.path().join("sweep.toml")).unwrap();
    assert!(text.contains("name = \"sweep\""), "{text}");
    assert!(text.contains("\nspeed_rpm = 600\n"), "{text}");
    assert!(text.contains("\n# load_n = 1000\n"), "{text}");
    assert!(text.contains("(N; [0, 1000000]; default 1000)"), "{text}");
    let plan = raceway(tmp.path(), &["plan", "sweep.toml"]);
    assert!(plan.status.success(), "{}", stderr(&plan));
    assert!(stdout(&plan).contains("sweep sweep"), "{}", stdout(&plan));

    // Again: refused, the file untouched.
    std::fs::write(tmp.path().join("sweep.toml"), "mine").unwrap();
    let again = raceway(tmp.path(), &["init"]);
    assert_eq!(again.status.code(), Some(2));
    let err = stderr(&again);
    assert!(err.contains("sweep.toml exists"), "{err}");
    assert!(err.contains("does not overwrite"), "{err}");
    assert_eq!(
        std::fs::read_to_string(tmp.path().join("sweep.toml")).unwrap(),
        "mine"
    );

    // A name, a shipped sweep, a shipped calibration file.
    let out = raceway(tmp.path(), &["init", "rig", "--from", "paper-speed"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(stdout(&out).contains("4 cases"), "{}", stdout(&out));
    let rig = std::fs::read_to_string(tmp.path().join("rig.toml")).unwrap();
    assert!(rig.contains("name = \"rig\""), "{rig}");
    assert!(!rig.contains("#:schema"), "{rig}");
    let plan = raceway(tmp.path(), &["plan", "rig.toml"]);
    assert!(plan.status.success(), "{}", stderr(&plan));
    let out = raceway(tmp.path(), &["init", "--from", "paper-calibration"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(tmp.path().join("paper-calibration.toml").exists());
    let out = raceway(tmp.path(), &["init", "x", "--from", "paper-sped"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        stderr(&out).contains("did you mean `paper-speed`?"),
        "{}",
        stderr(&out)
    );
    let out = raceway(tmp.path(), &["init", "my sweep"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(!tmp.path().join("my sweep.toml").exists());
}

#[test]
fn completions_for_every_shell_and_the_man_page() {
    let tmp = tempfile::tempdir().unwrap();
    for shell in ["bash", "zsh", "fish", "powershell", "elvish"] {
        let out = raceway(tmp.path(), &["completions", shell]);
        assert!(out.status.success(), "{shell}: {}", stderr(&out));
        let text = stdout(&out);
        assert!(text.len() > 1000, "{shell}: {text}");
        for sub in ["plan", "calibrate", "schema", "init"] {
            assert!(text.contains(sub), "{shell} completions lack {sub}");
        }
    }
    let out = raceway(tmp.path(), &["completions", "tcsh"]);
    assert_eq!(out.status.code(), Some(2));
    let out = raceway(tmp.path(), &["man"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let man = stdout(&out);
    assert!(
        man.starts_with(".ie") || man.contains(".TH raceway"),
        "{man}"
    );
    for sub in ["run", "plan", "diff", "schema", "init", "completions"] {
        assert!(man.contains(sub), "the man page lacks {sub}");
    }
}
