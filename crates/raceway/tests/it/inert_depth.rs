//! A defect deeper than a ball can sink into (MODEL.md §4: on the
//! ball-centre path at most L²/(8 r_eff) into a flat spall L wide) is
//! said by `plan` (stderr, and `--json`'s `inert_depths`) and `run`
//! (stderr), naming the cases; a spall wide enough is not.

use crate::common::{raceway, stderr, write};

/// A 10 µm flat spall on ball 1, `arc_deg` wide, at two speeds.
fn sweep(arc_deg: u32) -> String {
    format!(
        "name = \"spall{arc_deg}\"\n[model]\ndefect_location = \"ball\"\ndefect_profile = \"flat\"\n\
         defect_amplitude_um = 10\ndefect_arc_deg = {arc_deg}\n[grid]\nspeed_rpm = [600, 1200]\n\
         [solver]\nmethod = \"rk4\"\nstep_s = 5e-6\nsettle_s = 0.01\nrecord_s = 0.05\n\
         sample_rate_hz = 5000\noversample = 4\n"
    )
}

#[test]
fn a_narrow_ball_spall_is_noted_by_plan_and_run_and_a_wide_one_is_not() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write(d, "narrow.toml", &sweep(3));
    write(d, "wide.toml", &sweep(10));

    // 3° on a ball is 0.46 mm: the races sink 2.3 µm (outer contact) and
    // 4.3 µm (inner) into it.
    let expected = "cases 0-1: the defect is 10 µm deep, but a ball sinks only 2.3 µm at the outer contact and 4.3 µm at the inner contact";
    let plan = raceway(d, &["plan", "narrow.toml"]);
    assert!(plan.status.success(), "{}", stderr(&plan));
    assert!(stderr(&plan).contains(expected), "{}", stderr(&plan));
    assert!(stderr(&plan).contains("defect_arc_deg"), "the fix is named");

    let json = raceway(d, &["plan", "narrow.toml", "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&json.stdout).unwrap();
    let found = &v["inert_depths"]["found"];
    assert_eq!(found.as_array().map(Vec::len), Some(1), "{v}");
    assert_eq!(found[0]["cases"], serde_json::json!([0, 1]));
    assert_eq!(found[0]["depth_set_um"], serde_json::json!(10.0));
    let outer = found[0]["depth_felt_um"]["outer"].as_f64().unwrap();
    let inner = found[0]["depth_felt_um"]["inner"].as_f64().unwrap();
    assert!(
        (outer - 2.30).abs() < 0.02 && (inner - 4.30).abs() < 0.02,
        "{v}"
    );

    let run = raceway(d, &["run", "narrow.toml", "--out", "narrow"]);
    assert!(run.status.success(), "{}", stderr(&run));
    assert!(stderr(&run).contains(expected), "{}", stderr(&run));

    // 10° is 1.53 mm: 25.8 and 48 µm, deeper than the 10 µm set.
    for args in [
        &["plan", "wide.toml"][..],
        &["run", "wide.toml", "--out", "wide"],
    ] {
        let o = raceway(d, args);
        assert!(o.status.success(), "{}", stderr(&o));
        assert!(!stderr(&o).contains("sinks only"), "{}", stderr(&o));
    }
    let json = raceway(d, &["plan", "wide.toml", "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&json.stdout).unwrap();
    assert_eq!(v["inert_depths"]["found"], serde_json::json!([]));
}
