//! `raceway sensitivity` end to end: a tiny Saltelli design on the bearing
//! (short records), an input the feature does not use gets indices whose
//! interval holds 0, a design merged from shards or resumed after an
//! interruption gives the same indices, a
//! shard alone is reported as missing cases, a Morris design ranks the
//! unused input last, and a design that is not one is refused clearly.

use crate::common;

use common::*;
use serde_json::Value;

/// Short records (as the shard tests'): the kinematic BPFO depends on the
/// speed only (MODEL.md §2: BPFO = n_b/2 · f_s (1 − d_b/D_p cos α)), so
/// `load_n` and `rotor_mass_kg` do not enter `bpfo_hz` at all. With no
/// unbalance (`unbalance_eccentricity_um = 0`) the rotor mass enters
/// nothing the solver computes (it appears only in the unbalance force
/// M e ω², exactly 0): the simulated features are bit-identical across it.
const SOLVER: &str = "[solver]\nmethod = \"rk4\"\nstep_s = 5e-6\nsettle_s = 0.01\n\
record_s = 0.05\nsample_rate_hz = 5000\noversample = 4\n";

fn saltelli(second_order: bool) -> String {
    format!(
        "name = \"sa\"\n[model]\ndefect_amplitude_um = 10\nunbalance_eccentricity_um = 0\n[sample]\nmethod = \"saltelli\"\n\
n = 32\nsecond_order = {second_order}\nspeed_rpm = {{ min = 600, max = 1200 }}\n\
load_n = {{ min = 500, max = 1500 }}\nrotor_mass_kg = {{ min = 1, max = 5 }}\n{SOLVER}"
    )
}

fn sensitivity_json(dir: &std::path::Path, results: &str) -> Value {
    let o = raceway(
        dir,
        &[
            "sensitivity",
            results,
            "--feature",
            "bpfo_hz,kurtosis,rms_ms2",
            "--bootstrap",
            "200",
            "--json",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    serde_json::from_slice(&o.stdout).unwrap()
}

fn index<'a>(s: &'a Value, feature: &str, parameter: &str, kind: &str) -> &'a Value {
    let f = s["features"]
        .as_array()
        .unwrap()
        .iter()
        .find(|f| f["feature"] == feature)
        .unwrap_or_else(|| panic!("no feature {feature}"));
    f["indices"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["parameter"] == parameter && r["kind"] == kind && r["parameter_2"].is_null())
        .unwrap_or_else(|| panic!("no {kind} of {parameter}"))
}

fn interval(r: &Value) -> (f64, f64, f64) {
    (
        r["value"].as_f64().unwrap(),
        r["ci_low"].as_f64().unwrap(),
        r["ci_high"].as_f64().unwrap(),
    )
}

#[test]
fn saltelli_design_unused_input_is_zero_and_shards_merge_to_the_same_indices() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    write(dir, "sa.toml", &saltelli(false));
    // The plan states the design's case count, N × (k + 2).
    let o = raceway(dir, &["plan", "sa.toml"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let plan = String::from_utf8_lossy(&o.stdout);
    assert!(
        plan.contains("160 cases = saltelli sample (N = 32 base points × (3 + 2) = 160 points)"),
        "{plan}"
    );
    let o = raceway(dir, &["run", "sa.toml", "--out", "one"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let one = sensitivity_json(dir, "one");
    assert_eq!(one["method"], "saltelli");
    assert_eq!(one["cases"], 160);
    assert_eq!(one["failed_cases"], 0);
    for (feature, p) in [
        ("bpfo_hz", "rotor_mass_kg"),
        ("bpfo_hz", "load_n"),
        // A simulated feature: the rotor mass is not used without unbalance.
        ("rms_ms2", "rotor_mass_kg"),
        ("kurtosis", "rotor_mass_kg"),
    ] {
        for kind in ["S1", "ST"] {
            let (v, lo, hi) = interval(index(&one, feature, p, kind));
            assert!(lo <= 0.0 && 0.0 <= hi, "{feature} {p} {kind}: [{lo}, {hi}]");
            assert!(v.abs() < 1e-9, "{feature} {p} {kind}: {v}");
        }
    }
    // The speed drives BPFO alone: S1 and ST near 1, intervals far from 0.
    for kind in ["S1", "ST"] {
        let (v, lo, _) = interval(index(&one, "bpfo_hz", "speed_rpm", kind));
        assert!(
            (v - 1.0).abs() < 0.05 && lo > 0.5,
            "speed {kind} {v}, low {lo}"
        );
    }
    // The load does drive the simulated rms.
    let (st, _, _) = interval(index(&one, "rms_ms2", "load_n", "ST"));
    assert!(st > 0.01, "load ST of rms {st}");
    // The files.
    for f in [
        "one/sensitivity.json",
        "one/sensitivity.parquet",
        "one/plots/sensitivity-bpfo_hz.png",
        "one/plots/sensitivity-kurtosis.png",
    ] {
        assert!(dir.join(f).exists(), "{f}");
    }
    let table = read(&dir.join("one/sensitivity.parquet"));
    assert_eq!(
        table.num_rows(),
        3 * 3 * 2,
        "3 features × 3 parameters × (S1, ST)"
    );
    let on_disk: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("one/sensitivity.json")).unwrap())
            .unwrap();
    assert_eq!(on_disk, one);
    // Same folder, same indices (the bootstrap is seeded).
    assert_eq!(sensitivity_json(dir, "one")["features"], one["features"]);

    // Two shards merged: the same indices.
    for k in ["0/2", "1/2"] {
        let o = raceway(dir, &["run", "sa.toml", "--shard", k]);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    let o = raceway(
        dir,
        &[
            "merge",
            "results/sa/shard-0-of-2",
            "results/sa/shard-1-of-2",
            "--out",
            "merged",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let merged = sensitivity_json(dir, "merged");
    assert_eq!(merged["features"], one["features"]);
    assert_eq!(merged["missing_cases"], 0);

    // Interrupted after the first part (an injected full disk), refused
    // while unfinished, then resumed: the same indices.
    let o = raceway_env(
        dir,
        &["run", "sa.toml", "--out", "resumed"],
        &[
            ("RACEWAY_PART_CASES", "16"),
            ("RACEWAY_FAIL_COMMIT_AFTER", "1"),
        ],
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let o = raceway(dir, &["sensitivity", "resumed"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("unfinished run"), "{}", stderr(&o));
    let o = raceway(dir, &["run", "sa.toml", "--out", "resumed"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        sensitivity_json(dir, "resumed")["features"],
        one["features"]
    );

    // A shard alone: its missing cases are counted and their base points
    // left out, with a warning.
    let o = raceway(
        dir,
        &[
            "sensitivity",
            "results/sa/shard-0-of-2",
            "--feature",
            "bpfo_hz",
        ],
    );
    // No usable base point: the files are written, but the command fails
    // (exit 1, as a run with failed cases) and says why and what to do.
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("not in the folder") && stderr(&o).contains("left out"),
        "{}",
        stderr(&o)
    );
    assert!(
        stderr(&o).contains(
            "no indices of bpfo_hz: 0 of 32 base points usable (at least 2 needed): 80 cases \
             not in the folder (a lone shard? merge the shards first"
        ),
        "{}",
        stderr(&o)
    );
    let shard: Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("results/sa/shard-0-of-2/sensitivity.json")).unwrap(),
    )
    .unwrap();
    // Every case costs the same, so the split deals them in turn: shard 0
    // has the even case ids, and every base point (5 consecutive ids) has
    // a case in each shard.
    assert_eq!(shard["missing_cases"], 80);
    let f = &shard["features"][0];
    assert_eq!(f["groups_used"], 0);
    assert_eq!(f["groups_excluded"], 32);

    // The report includes the sensitivity charts.
    let o = raceway(dir, &["report", "one"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let html = std::fs::read_to_string(dir.join("one/report.html")).unwrap();
    assert!(html.contains("id=\"sensitivity\"") && html.contains("sensitivity of bpfo_hz"));

    // A folder whose sampled values are not the design this raceway
    // builds from its sweep text (here: the recorded range changed, as a
    // different design generator would place the points) is refused.
    let manifest = dir.join("one/manifest.json");
    let text = std::fs::read_to_string(&manifest).unwrap();
    assert!(text.contains("max = 1200"));
    std::fs::write(&manifest, text.replacen("max = 1200", "max = 1300", 1)).unwrap();
    let o = raceway(dir, &["sensitivity", "one", "--feature", "bpfo_hz"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(
        e.contains("has speed_rpm = ")
            && e.contains("sampled by a different raceway design generator: re-run it"),
        "{e}"
    );
}

#[test]
fn second_order_and_morris_designs() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    write(dir, "s2.toml", &saltelli(true));
    let o = raceway(dir, &["run", "s2.toml", "--out", "s2"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let s = sensitivity_json(dir, "s2");
    assert_eq!(s["cases"], 32 * 8);
    let second: Vec<&Value> = s["features"][0]["indices"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|r| r["kind"] == "S2")
        .collect();
    assert_eq!(second.len(), 3, "three pairs");
    // load × rotor mass: neither enters bpfo_hz.
    let ld = second
        .iter()
        .find(|r| r["parameter"] == "load_n" && r["parameter_2"] == "rotor_mass_kg")
        .unwrap();
    assert_eq!(ld["value"].as_f64().unwrap(), 0.0);

    let morris = format!(
        "name = \"mo\"\n[model]\ndefect_amplitude_um = 10\n[sample]\nmethod = \"morris\"\n\
n = 8\nlevels = 4\nseed = 3\nspeed_rpm = {{ min = 600, max = 1200 }}\n\
load_n = {{ min = 500, max = 1500 }}\nball_damping_ns_per_m = {{ min = 10, max = 100 }}\n{SOLVER}"
    );
    write(dir, "mo.toml", &morris);
    let o = raceway(dir, &["plan", "mo.toml"]);
    assert!(
        String::from_utf8_lossy(&o.stdout).contains(
            "32 cases = morris sample (r = 8 trajectories × (3 + 1) = 32 points, 4 levels)"
        ),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    let o = raceway(dir, &["run", "mo.toml", "--out", "mo"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let m = sensitivity_json(dir, "mo");
    assert_eq!(m["method"], "morris");
    let mu_star = |p: &str| {
        index(&m, "bpfo_hz", p, "mu_star")["value"]
            .as_f64()
            .unwrap()
    };
    assert!(mu_star("speed_rpm") > 1.0, "{}", mu_star("speed_rpm"));
    assert_eq!(mu_star("ball_damping_ns_per_m"), 0.0);
    assert_eq!(mu_star("load_n"), 0.0);
    // A bootstrap beyond its bound (issue 23: 10⁸ resamples grew to 7 GB
    // in 20 s) is refused at once, with the figures and the --bootstrap
    // that fits, and writes nothing.
    for (folder, fits) in [("s2", "--bootstrap 13421769 or fewer"), ("mo", "or fewer")] {
        let out = dir.join(format!("{folder}-big"));
        let o = raceway(
            dir,
            &[
                "sensitivity",
                folder,
                "--bootstrap",
                "100000000",
                "--out",
                out.to_str().unwrap(),
            ],
        );
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        let e = stderr(&o);
        for word in [
            "--bootstrap 100000000: the intervals would hold about ",
            "GiB of resampled indices",
            "more than the bound of 1.0 GiB and 10 min; nothing was written",
            fits,
        ] {
            assert!(e.contains(word), "{word}: {e}");
        }
        assert!(!out.join("sensitivity.json").exists(), "{e}");
    }
    // Without sensitivity.json the report computes the indices of a
    // design with the defaults.
    std::fs::remove_file(dir.join("mo/sensitivity.json")).unwrap();
    let o = raceway(dir, &["report", "mo"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let html = std::fs::read_to_string(dir.join("mo/report.html")).unwrap();
    assert!(
        html.contains("computed for this report")
            && html.contains("morris sensitivity of kurtosis"),
        "no computed sensitivity section"
    );
}

#[test]
fn designs_that_are_not_sensitivity_designs_and_bad_keys_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let lhs = format!(
        "name = \"l\"\n[sample]\nmethod = \"latin-hypercube\"\nn = 4\nseed = 1\n\
speed_rpm = {{ min = 600, max = 1200 }}\n{SOLVER}"
    );
    write(dir, "l.toml", &lhs);
    let o = raceway(dir, &["run", "l.toml", "--out", "l"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = raceway(dir, &["sensitivity", "l"]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(
        e.contains("method = \"latin-hypercube\"")
            && e.contains("method = \"saltelli\"")
            && e.contains("to fix it, sample"),
        "{e}"
    );
    assert!(!dir.join("l/sensitivity.json").exists());
    // Refused with --out a new path: the folder it created is removed.
    let o = raceway(dir, &["sensitivity", "l", "--out", "new/s"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        !dir.join("new").exists(),
        "a refused sensitivity leaves no folder"
    );

    for (sample, want) in [
        (
            "method = \"latin-hypercube\"\nn = 4\nseed = 1\nsecond_order = true",
            "`second_order` applies only to method = \"saltelli\"",
        ),
        (
            "method = \"sobol\"\nn = 4\nlevels = 4",
            "`levels` applies only to method = \"morris\"",
        ),
        (
            "method = \"morris\"\nn = 4\nseed = 1\nlevels = 1",
            "`levels` (the Morris grid's p) must be an even whole number",
        ),
        (
            "method = \"saltelli\"\nn = 48",
            "needs `n` (the base points N) a power of two",
        ),
        (
            "method = \"saltelli\"\nn = 2",
            "needs `n` (the base points N) at least 4, not 2",
        ),
        ("method = \"morris\"\nn = 4", "needs `seed`"),
    ] {
        let text = format!(
            "name = \"b\"\n[sample]\n{sample}\nspeed_rpm = {{ min = 600, max = 1200 }}\n{SOLVER}"
        );
        write(dir, "b.toml", &text);
        let o = raceway(dir, &["plan", "b.toml"]);
        assert_eq!(o.status.code(), Some(2), "{sample}");
        assert!(stderr(&o).contains(want), "{sample}: {}", stderr(&o));
    }
}
