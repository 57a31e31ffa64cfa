//! Shards and merge: `--shard K/N` and `--shard auto` split the sweep so that
//! `raceway merge` of the shards equals a single run; merge refuses
//! incomplete, overlapping or foreign inputs and names the case_ids.

use crate::common;

use common::*;

#[test]
fn shards_merge_to_the_single_machine_run() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    write(dir, "k.toml", SWEEP);
    let o = raceway(dir, &["run", "k.toml", "--out", "clean"]);
    assert!(o.status.success(), "{}", stderr(&o));

    // Shard 0 explicitly, 1 from Slurm variables (array 1-5:2, task 3), 2
    // from a Kubernetes Indexed Job's.
    let o = raceway(dir, &["run", "k.toml", "--shard", "0/3"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let slurm = [
        ("SLURM_ARRAY_TASK_ID", "3"),
        ("SLURM_ARRAY_TASK_MIN", "1"),
        ("SLURM_ARRAY_TASK_MAX", "5"),
        ("SLURM_ARRAY_TASK_STEP", "2"),
        ("SLURM_ARRAY_TASK_COUNT", "3"),
    ];
    let o = raceway_env(dir, &["run", "k.toml", "--shard", "auto"], &slurm);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("shard 1/3"), "{}", stderr(&o));
    let o = raceway_env(
        dir,
        &["run", "k.toml", "--shard", "auto", "--shards", "3"],
        &[("JOB_COMPLETION_INDEX", "2")],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let shard = |k: usize| dir.join(format!("results/k/shard-{k}-of-3"));
    let sizes: Vec<usize> = (0..3).map(|k| case_ids(&shard(k)).len()).collect();
    assert_eq!(sizes.iter().sum::<usize>(), 60);
    // Every shard gets inertial (slow) and massless (fast) cases alike.
    for k in 0..3 {
        let b = read(&shard(k).join("cases.parquet"));
        let balls = b.column_by_name("balls").unwrap();
        let balls = arrow::array::AsArray::as_string::<i32>(balls);
        let inertial = balls.iter().filter(|s| *s == Some("inertial")).count();
        assert_eq!(inertial, 10, "shard {k}: {inertial} of 30 inertial cases");
    }

    // A missing shard: named case_ids, exit 2.
    let o = raceway(
        dir,
        &[
            "merge",
            "results/k/shard-0-of-3",
            "results/k/shard-1-of-3",
            "--out",
            "m",
        ],
    );
    assert_eq!(o.status.code(), Some(2));
    let missing = case_ids(&shard(2));
    let first = missing[0].to_string();
    assert!(
        stderr(&o).contains("20 case(s) missing: case_id"),
        "{}",
        stderr(&o)
    );
    assert!(stderr(&o).contains(&first), "{}", stderr(&o));
    assert!(!dir.join("m").exists(), "a refused merge writes nothing");
    // A shard given twice: duplicated case_ids.
    let o = raceway(
        dir,
        &[
            "merge",
            "results/k/shard-0-of-3",
            "results/k/shard-1-of-3",
            "results/k/shard-2-of-3",
            "results/k/shard-2-of-3",
            "--out",
            "m",
        ],
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("20 case(s) duplicated"),
        "{}",
        stderr(&o)
    );

    let o = raceway(
        dir,
        &[
            "merge",
            "results/k/shard-2-of-3",
            "results/k/shard-0-of-3",
            "results/k/shard-1-of-3",
            "--out",
            "m",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert_same_results(&dir.join("clean"), &dir.join("m"));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("m/summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["cases"]["total"], 60);
    assert_eq!(summary["merged_from"].as_array().unwrap().len(), 3);
    let shard_total: u64 = summary["merged_from"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["cases"]["total"].as_u64().unwrap())
        .sum();
    assert_eq!(shard_total, 60);
    // The merged folder diffs clean against the single run.
    let o = raceway(dir, &["diff", "clean", "m"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    // And is not overwritten silently.
    let o = raceway(dir, &["merge", "results/k/shard-0-of-3", "--out", "m"]);
    assert_eq!(o.status.code(), Some(2));

    // Shards of another sweep file do not merge.
    write(
        dir,
        "other.toml",
        &SWEEP.replace("load_n = 1000", "load_n = 900"),
    );
    let o = raceway(dir, &["run", "other.toml", "--shard", "0/3", "--out", "o0"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = raceway(
        dir,
        &[
            "merge",
            "results/k/shard-1-of-3",
            "results/k/shard-2-of-3",
            "o0",
            "--out",
            "m2",
        ],
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(
        // In merge's words, in the order given (not resume's "then"/"now").
        stderr(&o).contains("`load_n`: results/k/shard-1-of-3 says 1000, o0 says 900"),
        "{}",
        stderr(&o)
    );
    // Nor does an unfinished folder.
    let o = raceway_env(
        dir,
        &["run", "k.toml", "--out", "p", "--shard", "0/3"],
        &[
            ("RACEWAY_PART_CASES", "2"),
            ("RACEWAY_FAIL_COMMIT_AFTER", "1"),
        ],
    );
    assert_eq!(o.status.code(), Some(2));
    let o = raceway(
        dir,
        &[
            "merge",
            "p",
            "results/k/shard-1-of-3",
            "results/k/shard-2-of-3",
            "--out",
            "m3",
        ],
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("unfinished run"), "{}", stderr(&o));
}

#[test]
fn shard_auto_errors_are_clear() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    write(dir, "k.toml", SWEEP);
    let o = raceway(dir, &["run", "k.toml", "--shard", "auto"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("no scheduler variables"),
        "{}",
        stderr(&o)
    );
    let o = raceway_env(
        dir,
        &["run", "k.toml", "--shard", "auto"],
        &[("JOB_COMPLETION_INDEX", "1")],
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--shards N"), "{}", stderr(&o));
    let o = raceway_env(
        dir,
        &["run", "k.toml", "--shard", "auto"],
        &[("SLURM_ARRAY_TASK_ID", "1")],
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("SLURM_ARRAY_TASK_MIN"),
        "{}",
        stderr(&o)
    );
    let o = raceway(dir, &["run", "k.toml", "--shard", "3/3"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("out of range"), "{}", stderr(&o));
    assert!(
        !dir.join("results").exists(),
        "nothing is written on a shard error"
    );
}

/// Runs `raceway` with `args` in `dir`, with `env`; its exit status and stderr.
fn code_and_stderr(
    dir: &std::path::Path,
    args: &[&str],
    env: &[(&str, &str)],
) -> (Option<i32>, String) {
    let o = raceway_env(dir, args, env);
    (o.status.code(), stderr(&o))
}

#[test]
fn merge_refuses_a_shard_whose_spectra_come_from_another_sweep() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    write(dir, "design.toml", DESIGN);
    write(dir, "other.toml", OTHER_SWEEP);
    for args in [
        ["run", "design.toml", "--shard", "0/2", "--out", "s0"],
        ["run", "design.toml", "--shard", "1/2", "--out", "s1"],
        ["run", "other.toml", "--shard", "0/1", "--out", "other"],
    ] {
        let (code, err) = code_and_stderr(dir, &args, &[]);
        assert_eq!(code, Some(0), "{args:?}: {err}");
    }
    std::fs::copy(
        dir.join("other/spectra.parquet"),
        dir.join("s1/spectra.parquet"),
    )
    .unwrap();
    let (code, err) = code_and_stderr(dir, &["merge", "s0", "s1", "--out", "merged"], &[]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("s1/spectra.parquet belongs to another sweep (other, sha256")
            && err.contains("put back the file this run wrote"),
        "{err}"
    );
    assert!(!dir.join("merged/cases.parquet").exists());
}

#[test]
fn a_merge_stopped_before_its_manifest_is_refused_by_every_reader_and_done_again() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    write(dir, "design.toml", DESIGN);
    for args in [
        vec!["run", "design.toml", "--out", "clean"],
        vec!["run", "design.toml", "--shard", "0/2", "--out", "s0"],
        vec!["run", "design.toml", "--shard", "1/2", "--out", "s1"],
    ] {
        let (code, err) = code_and_stderr(dir, &args, &[]);
        assert_eq!(code, Some(0), "{args:?}: {err}");
    }
    let merge = ["merge", "s0", "s1", "--out", "merged"];
    let (code, err) = code_and_stderr(dir, &merge, &[("RACEWAY_FAIL_MERGE_BEFORE_COMMIT", "1")]);
    assert_eq!(code, Some(2), "{err}");
    // Every final file is there, but the manifest says the merge is not done.
    for f in FINAL_FILES {
        assert!(dir.join("merged").join(f).exists(), "{f}");
    }
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("merged/manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest["state"], "merging", "{manifest}");
    for args in [
        vec!["diff", "clean", "merged"],
        vec!["plot", "merged"],
        vec!["report", "merged"],
        vec!["merge", "merged", "--out", "again"],
        vec!["sensitivity", "merged", "--bootstrap", "20"],
        vec!["run", "design.toml", "--out", "merged"],
    ] {
        let (code, err) = code_and_stderr(dir, &args, &[]);
        assert_eq!(code, Some(2), "{args:?}: {err}");
        assert!(
            err.contains("merged holds an unfinished merge of sweep design")
                && err.contains("run the same merge again, `raceway merge s0 s1 --out merged`"),
            "{args:?}: {err}"
        );
    }
    // The same merge again completes it, without --force.
    let (code, err) = code_and_stderr(dir, &merge, &[]);
    assert_eq!(code, Some(0), "{err}");
    let (code, err) = code_and_stderr(dir, &["diff", "clean", "merged"], &[]);
    assert_eq!(code, Some(0), "{err}");
    let (code, err) = code_and_stderr(dir, &["sensitivity", "merged", "--bootstrap", "20"], &[]);
    assert_eq!(code, Some(0), "{err}");
    // A complete merged folder is not overwritten without --force.
    let (code, err) = code_and_stderr(dir, &merge, &[]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("already holds results"), "{err}");
}

#[test]
fn a_merge_of_one_folder_refuses_a_parameter_that_is_not_a_number() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    write(dir, "design.toml", DESIGN);
    let (code, err) = code_and_stderr(dir, &["run", "design.toml", "--out", "edited"], &[]);
    assert_eq!(code, Some(0), "{err}");
    // An analyst's tool wrote a NaN into case 3's speed.
    rewrite_parquet(&dir.join("edited/cases.parquet"), "pandas", None, |b| {
        with_column(b, "speed_rpm", |speeds| {
            let speeds =
                arrow::array::AsArray::as_primitive::<arrow::datatypes::Float64Type>(speeds);
            std::sync::Arc::new(arrow::array::Float64Array::from_iter_values(
                speeds
                    .values()
                    .iter()
                    .enumerate()
                    .map(|(i, &v)| if i == 3 { f64::NAN } else { v }),
            ))
        })
    });
    let (code, err) = code_and_stderr(dir, &["merge", "edited", "--out", "merged"], &[]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("edited/cases.parquet: case 3 has speed_rpm = NaN: a parameter is always a finite number"),
        "{err}"
    );
    assert!(!dir.join("merged/cases.parquet").exists());
}
