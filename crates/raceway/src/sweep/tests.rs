//! Tests of the sweep file format: parsing, validation and expansion.

use crate::sweep::keys::{self, KEYS, Value};
use crate::sweep::parse::sha256_hex;
use crate::sweep::{FileError, Origin, Sweep};
use crate::text::closest;

fn parse(text: &str) -> crate::error::Result<Sweep> {
    Sweep::parse("t.toml", text)
}

fn err(text: &str) -> FileError {
    match parse(text).expect_err("should be invalid") {
        crate::error::Error::InvalidFile(e) => e,
        other => panic!("not an invalid file: {other}"),
    }
}

fn reals(sweep: &Sweep, axis: usize) -> Vec<f64> {
    sweep.axes[axis]
        .values
        .iter()
        .map(|v| match v {
            Value::Real(x) => *x,
            Value::Count(n) => *n as f64,
            other => panic!("{other:?}"),
        })
        .collect()
}

#[test]
fn grid_is_the_cartesian_product_last_axis_fastest() {
    let s = parse(
        "name = \"g\"\n[grid]\nspeed_rpm = [300, 600, 900]\nload_n = { start = 500, stop = 2000, num = 4 }\nballs = [\"inertial\", \"massless\"]\n",
    )
    .unwrap();
    assert_eq!(s.case_count, 24);
    assert_eq!(reals(&s, 1), vec![500.0, 1000.0, 1500.0, 2000.0]);
    let speed = keys::index("speed_rpm").unwrap();
    let load = keys::index("load_n").unwrap();
    let balls = keys::index("balls").unwrap();
    let v0 = s.case_values(0);
    assert_eq!(v0[speed], Value::Real(300.0));
    assert_eq!(v0[load], Value::Real(500.0));
    assert_eq!(v0[balls], Value::Choice("inertial"));
    let v1 = s.case_values(1);
    assert_eq!(v1[balls], Value::Choice("massless"));
    assert_eq!(v1[load], Value::Real(500.0));
    let v2 = s.case_values(2);
    assert_eq!(v2[load], Value::Real(1000.0));
    let last = s.case_values(23);
    assert_eq!(last[speed], Value::Real(900.0));
    assert_eq!(last[load], Value::Real(2000.0));
    assert_eq!(last[balls], Value::Choice("massless"));
    // Every combination exactly once.
    let mut seen = std::collections::BTreeSet::new();
    for id in 0..s.case_count {
        let v = s.case_values(id);
        seen.insert(format!("{} {} {}", v[speed], v[load], v[balls]));
    }
    assert_eq!(seen.len(), 24);
}

#[test]
fn axes_follow_file_order_not_key_order() {
    let s = parse("name = \"g\"\n[grid]\nload_n = [1, 2]\nspeed_rpm = [300, 600]\n").unwrap();
    assert_eq!(KEYS[s.axes[0].key].name, "load_n");
    assert_eq!(KEYS[s.axes[1].key].name, "speed_rpm");
}

#[test]
fn step_ranges_include_the_stop_and_are_tidy() {
    let s = parse(
        "name = \"g\"\n[model]\nspeed_rpm = 600\n[grid]\ndefect_amplitude_um = { start = 0, stop = 1, step = 0.1 }\n",
    )
    .unwrap();
    let v = reals(&s, 0);
    assert_eq!(v.len(), 11);
    assert_eq!(v[3], 0.3);
    assert_eq!(v[10], 1.0);
    let s = parse(
        "name = \"g\"\n[model]\nspeed_rpm = 600\n[grid]\nn_balls = { start = 6, stop = 9, step = 1 }\n",
    )
    .unwrap();
    assert_eq!(
        s.axes[0].values,
        (6..=9).map(Value::Count).collect::<Vec<_>>()
    );
}

const SAMPLED: &str = "name = \"s\"\n[grid]\nspeed_rpm = [600, 1200]\n[sample]\nmethod = \"latin-hypercube\"\nn = 4\nseed = 3\nload_n = { min = 500, max = 2000 }\ndefect_amplitude_um = { min = 1, max = 40, scale = \"log\" }\n";

#[test]
fn sample_cases_are_grid_times_sample_sample_fastest() {
    let s = parse(SAMPLED).unwrap();
    assert_eq!(s.case_count, 8);
    let speed = keys::index("speed_rpm").unwrap();
    let load = keys::index("load_n").unwrap();
    let amp = keys::index("defect_amplitude_um").unwrap();
    assert_eq!(s.origin[load], Origin::Sampled);
    assert_eq!(s.varying_keys(), vec![speed, load, amp]);
    let real = |v: &Value| match v {
        Value::Real(x) => *x,
        other => panic!("{other:?}"),
    };
    let mut strata = std::collections::BTreeSet::new();
    for id in 0..8 {
        let v = s.case_values(id);
        assert_eq!(real(&v[speed]), if id < 4 { 600.0 } else { 1200.0 });
        // The same sample under each grid point.
        assert_eq!(v[load], s.case_values(id % 4)[load]);
        let l = real(&v[load]);
        let a = real(&v[amp]);
        assert!(
            (500.0..2000.0).contains(&l) && (1.0..40.0).contains(&a),
            "{l} {a}"
        );
        if id < 4 {
            // Latin hypercube in load: one point per quarter of the range.
            strata.insert(((l - 500.0) / 1500.0 * 4.0) as usize);
        }
    }
    assert_eq!(strata.len(), 4);
    assert!(
        s.describe_case(5).contains("load_n = "),
        "{}",
        s.describe_case(5)
    );
    // Same file, same cases; another seed, other cases.
    let again = parse(SAMPLED).unwrap();
    for id in 0..8 {
        assert_eq!(s.case_values(id), again.case_values(id));
    }
    let other = parse(&SAMPLED.replace("seed = 3", "seed = 4")).unwrap();
    assert_ne!(s.case_values(0), other.case_values(0));
}

#[test]
fn shipped_latin_hypercube_gives_pinned_cases() {
    // The same file gives these values on every machine (PRNG,
    // permutations, log mapping and rounding are all raceway's own): a
    // change here changes the cases of every sampled sweep.
    let s = parse(include_str!("../../../../sweeps/doe-lhs.toml")).unwrap();
    let keys = ["speed_rpm", "defect_amplitude_um", "load_n"].map(|k| keys::index(k).unwrap());
    let expect = [
        [310.682229598, 11.921563066, 1400.78476706],
        [752.410488872, 3.42994831438, 598.446863697],
        [955.465907847, 1.22710843068, 1930.82328032],
    ];
    for (id, row) in expect.iter().enumerate() {
        let v = s.case_values(id);
        for (k, x) in keys.iter().zip(row) {
            assert_eq!(v[*k], Value::Real(*x), "case {id} {}", KEYS[*k].name);
        }
    }
}

#[test]
fn sample_without_grid_and_sobol_without_seed() {
    let s = parse(
        "name = \"s\"\n[sample]\nmethod = \"sobol\"\nn = 4\nspeed_rpm = { min = 300, max = 1200 }\n",
    )
    .unwrap();
    assert_eq!(s.case_count, 4);
    let speed = keys::index("speed_rpm").unwrap();
    let got: Vec<Value> = (0..4).map(|id| s.case_values(id)[speed].clone()).collect();
    // Sobol dimension 1: 0, 1/2, 3/4, 1/4 of the range.
    assert_eq!(got, [300.0, 750.0, 975.0, 525.0].map(Value::Real).to_vec());
}

#[test]
fn sample_problems_are_explained() {
    let e = err(
        "name = \"x\"\n[model]\nspeed_rpm = 600\n[sample]\nmethod = \"random\"\nn = 3\nseed = 1\nspeed_rpm = { min = 1, max = 2 }\n",
    );
    assert!(
        e.to_string()
            .contains("fixed in [model] (line 3) and also sampled"),
        "{e}"
    );
    assert_eq!(e.problems[0].at, Some((8, 1)), "{e}");
    let e = err(
        "name = \"x\"\n[sample]\nmethod = \"random\"\nn = 3\nspeed_rpm = { min = 1, max = 2 }\n",
    );
    assert!(e.to_string().contains("needs `seed`"), "{e}");
    let e = err(
        "name = \"x\"\n[sample]\nmethod = \"lhs\"\nn = 3\nseed = 1\nspeed_rpm = { min = 1, max = 2, scale = \"log\" }\ndefect_amplitude_um = { min = 0, max = 2, scale = \"log\" }\nmethod_x = 1\n",
    );
    let text = e.to_string();
    assert!(text.contains("`method` must be one of"), "{text}");
    assert!(text.contains("needs min > 0"), "{text}");
    assert!(
        text.contains("unknown key `method_x` in [sample]"),
        "{text}"
    );
    // A sampled value the physics rejects is caught before running.
    let e = err(
        "name = \"x\"\n[sample]\nmethod = \"sobol\"\nn = 2\nspeed_rpm = { min = 600, max = 700 }\nball_diameter_mm = { min = 10, max = 80 }\n",
    );
    assert!(
        e.to_string()
            .contains("case 1 (speed_rpm = 650, ball_diameter_mm = 45)"),
        "{e}"
    );
}

#[test]
fn no_axes_is_one_case() {
    let s = parse("name = \"one\"\n[model]\nspeed_rpm = 600\n").unwrap();
    assert_eq!(s.case_count, 1);
    assert_eq!(s.describe_case(0), "case 0");
}

#[test]
fn fixed_values_and_defaults_fill_every_key() {
    let s =
        parse("name = \"f\"\n[model]\nspeed_rpm = 600\nload_n = 1500\n[solver]\nrecord_s = 0.5\n")
            .unwrap();
    let v = s.case_values(0);
    assert_eq!(v[keys::index("load_n").unwrap()], Value::Real(1500.0));
    assert_eq!(v[keys::index("record_s").unwrap()], Value::Real(0.5));
    assert_eq!(v[keys::index("n_balls").unwrap()], Value::Count(7));
    assert_eq!(v[keys::index("method").unwrap()], Value::Choice("rk4"));
    assert_eq!(v[keys::index("rtol").unwrap()], Value::Absent);
    assert_eq!(s.origin[keys::index("load_n").unwrap()], Origin::Fixed);
    assert_eq!(
        s.origin[keys::index("ball_mass_kg").unwrap()],
        Origin::Default
    );
}

#[test]
fn misspelled_keys_get_a_suggestion_and_a_position() {
    let e = err("name = \"x\"\n[model]\nspeed_rpm = 600\n[grid]\nload_nn = [1, 2]\n");
    assert_eq!(e.problems.len(), 1);
    assert_eq!(e.problems[0].at, Some((5, 1)));
    assert!(
        e.problems[0].message.contains("did you mean `load_n`"),
        "{e}"
    );
    // A misspelled speed_rpm gives one error, not also "speed_rpm missing".
    let e = err("name = \"x\"\n[grid]\nsped_rpm = [1, 2]\n");
    assert_eq!(e.problems.len(), 1, "{e}");
    assert!(e.to_string().contains("did you mean `speed_rpm`"), "{e}");
    let e = err("name = \"x\"\n[model]\nspeed_rpm = 600\nball_diameter_m = 17\n");
    assert!(e.problems[0].message.contains("`ball_diameter_mm`"), "{e}");
    let e = err("name = \"x\"\n[grd]\nspeed_rpm = [1]\n");
    assert!(e.to_string().contains("did you mean `grid`"), "{e}");
    assert_eq!(e.problems[0].at.map(|a| a.0), Some(2));
    let e =
        err("name = \"x\"\n[model]\nspeed_rpm = 600\n[output]\nspectra = true\nspectra_max = 5\n");
    assert!(
        e.to_string().contains("did you mean `spectra_max_hz`"),
        "{e}"
    );
}

#[test]
fn values_are_type_checked() {
    let e =
        err("name = \"x\"\n[model]\nspeed_rpm = \"fast\"\nballs = \"inertal\"\nn_balls = 7.5\n");
    assert_eq!(e.problems.len(), 3, "{e}");
    let text = e.to_string();
    assert!(
        text.contains("t.toml:3:13: `speed_rpm` must be a number in rpm"),
        "{text}"
    );
    assert!(text.contains("did you mean \"inertial\""), "{text}");
    assert!(text.contains("`n_balls` must be a whole number"), "{text}");
}

#[test]
fn a_key_is_fixed_or_an_axis_not_both() {
    let e = err("name = \"x\"\n[model]\nspeed_rpm = 600\n[grid]\nspeed_rpm = [1, 2]\n");
    assert!(
        e.to_string()
            .contains("fixed in [model] (line 3) and also a grid axis"),
        "{e}"
    );
}

#[test]
fn wrong_section_and_list_in_fixed_table() {
    let e = err("name = \"x\"\n[model]\nspeed_rpm = [600, 900]\nstep_s = 1e-6\n");
    let text = e.to_string();
    assert!(text.contains("make it an axis in [grid]"), "{text}");
    assert!(text.contains("`step_s` belongs in [solver]"), "{text}");
}

#[test]
fn bad_ranges_are_explained() {
    for (range, expect) in [
        ("{ start = 1, stop = 2 }", "needs `num` or `step`"),
        ("{ start = 1, stop = 2, num = 3, step = 1 }", "not both"),
        ("{ start = 1, stop = 2, nm = 3 }", "did you mean `num`"),
        ("{ start = 2, stop = 1, step = 1 }", "does not lead"),
        ("{ start = 1, stop = 2, num = 0 }", "`num` must be"),
        ("[]", "empty list"),
        ("600", "to fix one value write it in [model]"),
    ] {
        let e = err(&format!("name = \"x\"\n[grid]\nspeed_rpm = {range}\n"));
        assert!(e.to_string().contains(expect), "{range}: {e}");
        assert_eq!(e.problems[0].at.map(|a| a.0), Some(3), "{range}");
    }
}

#[test]
fn speed_is_required_and_method_settings_must_apply() {
    let e = err("name = \"x\"\n");
    assert!(e.to_string().contains("`speed_rpm` has no default"), "{e}");
    let e = err(
        "name = \"x\"\n[model]\nspeed_rpm = 600\n[solver]\nmethod = \"adaptive\"\nstep_s = 1e-6\n",
    );
    assert!(
        e.to_string()
            .contains("`step_s` applies only to method = \"rk4\""),
        "{e}"
    );
    let e = err("name = \"x\"\n[model]\nspeed_rpm = 600\n[solver]\nrtol = 1e-6\n");
    assert!(
        e.to_string()
            .contains("`rtol` applies only to method = \"adaptive\""),
        "{e}"
    );
    // With method as an axis both may be given; each case uses its own.
    let s = parse(
        "name = \"x\"\n[model]\nspeed_rpm = 600\n[solver]\nstep_s = 5e-7\nrtol = 1e-7\n[grid]\nmethod = [\"rk4\", \"adaptive\"]\n",
    )
    .unwrap();
    assert_eq!(
        s.case_values(0)[keys::index("rtol").unwrap()],
        Value::Absent
    );
    assert_eq!(
        s.case_values(1)[keys::index("step_s").unwrap()],
        Value::Absent
    );
    assert_eq!(
        s.case_values(1)[keys::index("rtol").unwrap()],
        Value::Real(1e-7)
    );
}

#[test]
fn invalid_physics_names_case_parameter_and_line() {
    let e = err(
        "name = \"x\"\n[model]\nspeed_rpm = 600\n[grid]\nball_diameter_mm = [17.463, 70]\nload_n = [1000, 2000]\n",
    );
    let text = e.to_string();
    // Cases 2 and 3 have 70 mm balls, which exceed the default pitch:
    // one problem, reported once with its first case and a count.
    assert_eq!(e.problems.len(), 1, "{text}");
    assert!(text.contains("(and 1 more case)"), "{text}");
    // The offending pitch is a default: the place is the balls' axis.
    assert_eq!(e.problems[0].at, Some((5, 1)), "{text}");
    assert!(
        text.contains("case 2 (ball_diameter_mm = 70, load_n = 1000)"),
        "{text}"
    );
    assert!(
        text.contains("pitch_diameter_mm = 57.5 (default)"),
        "{text}"
    );
    let e = err("name = \"x\"\n[model]\nspeed_rpm = 600\nball_mass_kg = -1\n");
    assert_eq!(e.problems[0].at, Some((4, 1)), "{e}");
    assert!(
        e.to_string().contains("ball_mass_kg = -1 is out of range"),
        "{e}"
    );
    // Distinct problems are reported separately, at their axis.
    let e = err("name = \"x\"\n[model]\nspeed_rpm = 600\n[grid]\nload_n = [-1, -2, 5]\n");
    assert_eq!(e.problems.len(), 2, "{e}");
    assert_eq!(e.problems[1].at, Some((5, 1)), "{e}");
    assert!(
        e.to_string()
            .contains("case 1 (load_n = -2): load_n = -2 is out of range: must be >= 0"),
        "{e}"
    );
}

#[test]
fn physics_errors_speak_the_file_keys_units_and_written_values() {
    // The core checks SI fields (pitch_diameter_m = 0.0575 must exceed
    // ball_diameter_m = 0.07); the file is told in its own keys and units.
    let e = err("name = \"x\"\n[model]\nspeed_rpm = 600\nball_diameter_mm = 70\n");
    let text = e.to_string();
    assert!(
        text.contains(
            "pitch_diameter_mm = 57.5 (default) is out of range: must exceed ball_diameter_mm = 70"
        ),
        "{text}"
    );
    assert!(!text.contains("_m ") && !text.contains("0.0575"), "{text}");
    assert_eq!(e.problems[0].at, Some((4, 1)), "{text}");
    // Bounds of angles in degrees, of lengths in the key's unit.
    let e = err("name = \"x\"\n[model]\nspeed_rpm = 600\ncontact_angle_deg = 95\n");
    assert!(
        e.to_string()
            .contains("contact_angle_deg = 95 is out of range: must be in [0, 90) deg"),
        "{e}"
    );
    let e = err("name = \"x\"\n[model]\nspeed_rpm = 600\ndefect_arc_deg = 60\n");
    assert!(
        e.to_string().contains(
            "defect_arc_deg = 60 is out of range: must be in (0, 51.4285714286] deg (no wider than the ball spacing"
        ),
        "{e}"
    );
    let e = err("name = \"x\"\n[model]\nspeed_rpm = 600\nn_balls = 12\nball_diameter_mm = 17\n");
    let text = e.to_string();
    assert!(
        text.contains(
            "n_balls = 12 is out of range: that many balls of ball_diameter_mm = 17 do not fit on a \
             pitch circle of pitch_diameter_mm = 57.5 (default)"
        ),
        "{text}"
    );
    let e = err("name = \"x\"\n[model]\nspeed_rpm = 600\nyoungs_modulus_gpa = -200\n");
    assert!(
        e.to_string()
            .contains("youngs_modulus_gpa = -200 is out of range: must be > 0"),
        "{e}"
    );
    let e = err("name = \"x\"\n[model]\nspeed_rpm = 600\nradial_clearance_um = -3\n");
    assert!(
        e.to_string()
            .contains("radial_clearance_um = -3 is out of range: must be >= 0"),
        "{e}"
    );
}

#[test]
fn non_dividing_step_is_rejected_before_running() {
    let e = err("name = \"x\"\n[model]\nspeed_rpm = 600\n[solver]\nstep_s = 3e-6\n");
    let text = e.to_string();
    assert!(text.contains("does not divide"), "{text}");
    assert!(text.contains("t.toml:5:1"), "{text}");
}

#[test]
fn step_longer_than_the_sample_period_is_rejected() {
    let e = err("name = \"x\"\n[model]\nspeed_rpm = 600\n[solver]\nstep_s = 1e-4\n");
    let text = e.to_string();
    assert!(
        text.contains("longer than the internal sample period 5e-6 s"),
        "{text}"
    );
}

#[test]
fn malformed_toml_has_a_position() {
    let e = err("name = \"x\"\n[model]\nspeed_rpm = = 600\n");
    assert_eq!(e.problems[0].at.map(|a| a.0), Some(3), "{e}");
}

#[test]
fn bad_names_are_rejected() {
    let e = err("name = \"../evil\"\n[model]\nspeed_rpm = 600\n");
    assert!(e.to_string().contains("must be a folder name"), "{e}");
}

#[test]
fn closest_finds_typos_only() {
    assert_eq!(
        closest("speed_rp", KEYS.iter().map(|k| k.name)),
        Some("speed_rpm")
    );
    assert_eq!(closest("zzz", KEYS.iter().map(|k| k.name)), None);
}

#[test]
fn hash_is_sha256() {
    assert_eq!(
        sha256_hex(b"abc"),
        "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
    );
}

#[test]
fn a_repeated_grid_value_is_a_problem_naming_key_and_value() {
    let e = err("name = \"g\"\n[model]\nload_n = 1000\n[grid]\nspeed_rpm = [600, 600, 900]\n");
    assert_eq!(e.problems.len(), 1, "{e}");
    assert_eq!(e.problems[0].at, Some((5, 13)), "{e}");
    assert!(
        e.to_string().contains(
            "t.toml:5:13: `speed_rpm` lists 600 twice in [grid]: each value once \
             (duplicates would run the same case twice)"
        ),
        "{e}"
    );
    let e = err(
        "name = \"g\"\n[model]\nspeed_rpm = 600\n[grid]\nballs = [\"inertial\", \"massless\", \"inertial\", \"inertial\"]\n",
    );
    assert!(
        e.to_string()
            .contains("`balls` lists \"inertial\" 3 times in [grid]"),
        "{e}"
    );
    // 0 and -0 are one value; distinct values and ranges are fine.
    assert!(
        err("name = \"g\"\n[model]\nspeed_rpm = 600\n[grid]\ndefect_amplitude_um = [0, -0.0]\n")
            .to_string()
            .contains("lists 0 twice")
    );
    parse("name = \"g\"\n[model]\nspeed_rpm = 600\n[grid]\nload_n = { start = 100, stop = 1000, num = 10 }\ndefect_amplitude_um = [0, 5, 10]\n")
        .unwrap();
}

#[test]
fn a_name_too_long_for_a_folder_is_a_problem() {
    let name = "a".repeat(300);
    let e = err(&format!("name = \"{name}\"\n[model]\nspeed_rpm = 600\n"));
    assert_eq!(e.problems[0].at, Some((1, 8)), "{e}");
    assert!(
        e.to_string()
            .contains("`name` is 300 characters long, at most 200 allowed"),
        "{e}"
    );
    assert!(e.to_string().contains("shorten it"), "{e}");
    let name = "b".repeat(200);
    parse(&format!("name = \"{name}\"\n[model]\nspeed_rpm = 600\n")).unwrap();
}

#[test]
fn a_whole_number_beyond_i64_is_a_number_too_large() {
    let e = err("name = \"g\"\n[model]\nspeed_rpm = 600\nload_n = 99999999999999999999\n");
    let text = e.to_string();
    assert!(
        text.contains("t.toml:4:10: `load_n`: 99999999999999999999 is a number too large"),
        "{text}"
    );
    assert!(!text.contains("i128"), "{text}");
}

#[test]
fn a_duplicate_key_or_table_is_named() {
    // toml says only "duplicate key"; the key comes from the file.
    let e = err("name = \"g\"\n[model]\nspeed_rpm = 600\nload_n = 100\nload_n = 200\n");
    assert!(
        e.to_string().contains(
            "t.toml:5:1: `load_n` is set twice in [model] (first on line 4): set each key once"
        ),
        "{e}"
    );
    let e = err("name = \"g\"\nname = \"h\"\n[model]\nspeed_rpm = 600\n");
    assert!(
        e.to_string()
            .contains("t.toml:2:1: `name` is set twice at the top level (first on line 1)"),
        "{e}"
    );
    let e = err("name = \"g\"\n[model]\nspeed_rpm = 600\n[model]\nload_n = 200\n");
    assert!(
        e.to_string()
            .contains("t.toml:4:2: table [model] appears twice"),
        "{e}"
    );
}

#[test]
fn too_many_cases_are_counted_exactly_with_the_sample() {
    let loads: Vec<String> = (1..=11).map(|i| (100 * i).to_string()).collect();
    let e = err(&format!(
        "name = \"h\"\n[model]\nspeed_rpm = 600\n[grid]\nload_n = [{}]\n[sample]\n\
         method = \"latin-hypercube\"\nn = 1000000\nseed = 1\nunbalance_eccentricity_um = {{ min = 0, max = 10 }}\n",
        loads.join(", ")
    ));
    assert!(
        e.to_string().contains(
            "the sweep has 11000000 cases (load_n (11) × a latin-hypercube sample (1000000)), at most 10000000 allowed"
        ),
        "{e}"
    );
}

#[test]
fn the_structure_alone_leaves_the_cases_unchecked_and_parse_checks_them() {
    let text = "name = \"s\"\n[model]\nspeed_rpm = 600\n[grid]\nload_n = [100, -5]\n";
    // The keys are valid: the structure is a sweep, its cases not looked at.
    let structure = Sweep::parse_structure("t.toml", text).unwrap();
    assert_eq!(structure.case_count(), 2);
    assert_eq!(structure.memory(), crate::sweep::CaseMemory::default());
    assert_eq!(structure.work().total, 0.0);
    // Parsing validates every case: the second one's load is out of range.
    let e = err(text);
    assert_eq!(e.problems.len(), 1, "{e}");
    assert!(
        e.problems[0]
            .message
            .starts_with("case 1 (load_n = -5): load_n = -5 is out of range"),
        "{e}"
    );
    // A valid sweep's cases are validated: their memory and work are known.
    let valid =
        parse("name = \"s\"\n[model]\nspeed_rpm = 600\n[grid]\nload_n = [100, 500]\n").unwrap();
    assert!(valid.memory().workspace_bytes > 0 && valid.memory().result_bytes > 0);
    assert!(valid.work().total > 0.0 && valid.work().largest > 0.0);
    assert_eq!(structure.sha256(), sha256_hex(text.as_bytes()));
}

/// `[cases]` sweeps: order, identity, contradictions, places.
mod cases {
    use std::sync::Arc;

    use arrow::array::{ArrayRef, Float64Array, RecordBatch};

    use crate::error::Problem;
    use crate::sweep::cases::table_from_csv;
    use crate::sweep::keys::{self, Value};
    use crate::sweep::{CaseTable, Sweep};

    const HEAD: &str = "name = \"t\"\n[model]\nload_n = 500\n";

    fn problems(e: crate::error::Error) -> Vec<Problem> {
        match e {
            crate::error::Error::InvalidFile(f) => f.problems,
            other => panic!("{other}"),
        }
    }

    #[test]
    fn inline_rows_are_the_cases_in_order_times_a_grid() {
        let text = format!(
            "{HEAD}[grid]\ndefect_waves = [4, 8]\n[[cases.row]]\nspeed_rpm = 600\n\
             defect_location = \"inner\"\n[[cases.row]]\ndefect_location = \"outer\"\nspeed_rpm = 900\n"
        );
        let s = Sweep::parse("t.toml", &text).unwrap();
        assert_eq!(s.case_count(), 4);
        let speed = keys::index("speed_rpm").unwrap();
        let waves = keys::index("defect_waves").unwrap();
        let loc = keys::index("defect_location").unwrap();
        assert_eq!(s.varying_keys(), vec![waves, speed, loc]);
        let v = s.case_values(1);
        assert_eq!(
            (&v[waves], &v[speed], &v[loc]),
            (
                &Value::Real(4.0),
                &Value::Real(900.0),
                &Value::Choice("outer")
            )
        );
        assert_eq!(s.case_values(2)[waves], Value::Real(8.0));
        assert_eq!(
            s.describe_case(3),
            "case 3 ([cases] row 2: defect_waves = 8, speed_rpm = 900, defect_location = \"outer\")"
        );
        assert_eq!(
            s.text_to_record(&text),
            text,
            "inline rows are recorded as written"
        );
    }

    #[test]
    fn a_csv_file_a_parquet_file_inline_rows_and_memory_give_the_same_cases() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(
            dir.path().join("c.csv"),
            "speed_rpm,n_balls\n600,8\n900.5,9\n",
        )
        .unwrap();
        let sweep_file = dir.path().join("s.toml").display().to_string();
        let from_csv =
            Sweep::parse(&sweep_file, &format!("{HEAD}[cases]\nfile = \"c.csv\"\n")).unwrap();
        let inline = Sweep::parse(
            "i.toml",
            &format!("{HEAD}[[cases.row]]\nspeed_rpm = 600\nn_balls = 8\n[[cases.row]]\nspeed_rpm = 900.5\nn_balls = 9\n"),
        )
        .unwrap();
        let b = RecordBatch::try_from_iter(vec![
            (
                "speed_rpm",
                Arc::new(Float64Array::from(vec![600.0, 900.5])) as ArrayRef,
            ),
            (
                "n_balls",
                Arc::new(arrow::array::Int64Array::from(vec![8, 9])),
            ),
        ])
        .unwrap();
        let table = CaseTable::from_batches("cases", std::slice::from_ref(&b)).unwrap();
        let memory = Sweep::parse_with_cases("m.toml", HEAD, table).unwrap();
        let pq = dir.path().join("c.parquet");
        let mut w = parquet::arrow::ArrowWriter::try_new(
            std::fs::File::create(&pq).unwrap(),
            b.schema(),
            None,
        )
        .unwrap();
        w.write(&b).unwrap();
        w.close().unwrap();
        let inline_table = Sweep::parse(
            &sweep_file,
            "name = \"t\"\ncases = { file = \"c.csv\" }\n[model]\nload_n = 500\n",
        )
        .unwrap();
        let from_pq = Sweep::parse(
            &sweep_file,
            &format!("{HEAD}[cases]\nfile = \"c.parquet\"\n"),
        )
        .unwrap();
        for s in [&inline, &memory, &from_pq] {
            assert_eq!(s.cases_sha256(), from_csv.cases_sha256(), "{}", s.file());
        }
        // The recorded texts read back, with no file, to the same sweep.
        for s in [&from_csv, &memory, &from_pq, &inline_table] {
            let recorded = s.text_to_record("unused");
            assert!(!recorded.contains("file ="), "{recorded}");
            let back = Sweep::parse("/nowhere/r.toml", recorded).unwrap();
            assert_eq!(back.sha256(), s.sha256());
            assert_eq!(back.cases_sha256(), s.cases_sha256());
        }
    }

    #[test]
    fn contradictions_name_both_places() {
        let p = problems(
            Sweep::parse(
                "t.toml",
                &format!("{HEAD}[[cases.row]]\nspeed_rpm = 600\nload_n = 1\n"),
            )
            .unwrap_err(),
        );
        assert_eq!(p.len(), 1, "{p:?}");
        assert_eq!(p[0].at, Some((6, 1)));
        assert!(
            p[0].message
                .contains("`load_n` is a column of [cases] and also fixed in [model] (line 3)"),
            "{p:?}"
        );
        let p = problems(
            Sweep::parse(
                "t.toml",
                &format!("{HEAD}[sample]\nmethod = \"sobol\"\nn = 4\ndefect_waves = {{ min = 1, max = 9 }}\n[[cases.row]]\nspeed_rpm = 600\n"),
            )
            .unwrap_err(),
        );
        assert!(
            p[0].message.contains("both [sample] (line 4) and [cases]")
                && p[0].message.contains("remove [sample] or [cases]"),
            "{p:?}"
        );
        let p = problems(
            Sweep::parse(
                "t.toml",
                &format!("{HEAD}[cases]\nfile = \"x.csv\"\n[[cases.row]]\nspeed_rpm = 600\n"),
            )
            .unwrap_err(),
        );
        assert!(
            p[0].message.contains("both `file` and [[cases.row]]"),
            "{p:?}"
        );
        let p = problems(Sweep::parse("t.toml", &format!("{HEAD}[cases]\n")).unwrap_err());
        assert!(p[0].message.contains("[cases] is empty"), "{p:?}");
        let table = table_from_csv("c.csv", b"speed_rpm\n600\n").unwrap();
        let p = problems(
            Sweep::parse_with_cases(
                "t.toml",
                &format!("{HEAD}[[cases.row]]\nspeed_rpm = 600\n"),
                table,
            )
            .unwrap_err(),
        );
        assert!(
            p[0].message.contains("has a [cases] section of its own"),
            "{p:?}"
        );
    }

    #[test]
    fn inline_rows_are_placed_cell_by_cell() {
        let text = format!(
            "{HEAD}[[cases.row]]\nspeed_rpm = 600\n[[cases.row]]\nspeed_rpm = -600\n[[cases.row]]\nsped_rpm = 1\n"
        );
        let p = problems(Sweep::parse("t.toml", &text).unwrap_err());
        assert_eq!(p[0].at, Some((7, 13)), "{p:?}");
        assert!(
            p[0].message.starts_with(
                "[cases] row 2: `speed_rpm` = -600 is out of range: allowed (0, 100000] rpm"
            ),
            "{p:?}"
        );
        assert!(
            p.iter().any(|q| q
                .message
                .contains("row 3: unknown key `sped_rpm`; did you mean `speed_rpm`?")),
            "{p:?}"
        );
        assert!(
            p.iter()
                .any(|q| q.message.contains("[cases] row 3 does not set `speed_rpm`")),
            "{p:?}"
        );
    }

    #[test]
    fn a_case_problem_of_a_row_names_the_row() {
        // Each value within its key's range, the pair impossible.
        let text = "name = \"t\"\n[model]\nspeed_rpm = 600\n[[cases.row]]\nball_diameter_mm = 8\n\
                    [[cases.row]]\nball_diameter_mm = 70\n";
        let p = problems(Sweep::parse("t.toml", text).unwrap_err());
        assert_eq!(p.len(), 1, "{p:?}");
        assert!(
            p[0].message
                .starts_with("case 1 ([cases] row 2: ball_diameter_mm = 70)"),
            "{p:?}"
        );
        assert_eq!(p[0].at.map(|a| a.0), Some(7), "{p:?}");
    }

    #[test]
    fn a_repeated_row_is_an_error() {
        let e = table_from_csv(
            "c.csv",
            b"speed_rpm,defect_location\n600,outer\n900,outer\n6e2,outer\n",
        )
        .err()
        .unwrap();
        assert_eq!(
            e,
            [
                "c.csv row 3 (line 4) repeats c.csv row 1 (line 2): give each condition once (a \
              case is deterministic: a repeated row would run the same case twice)"
            ]
        );
        let text =
            "name = \"t\"\n[[cases.row]]\nspeed_rpm = 600\n[[cases.row]]\nspeed_rpm = 600.0\n";
        let p = problems(Sweep::parse("t.toml", text).unwrap_err());
        assert_eq!(p[0].at, Some((5, 1)), "{p:?}");
        assert!(
            p[0].message
                .starts_with("[cases] row 2 repeats [cases] row 1"),
            "{p:?}"
        );
    }

    #[test]
    fn a_missing_file_is_named_as_written_and_as_found() {
        let p = problems(
            Sweep::parse(
                "sweeps/t.toml",
                &format!("{HEAD}[cases]\nfile = \"no.csv\"\n"),
            )
            .unwrap_err(),
        );
        assert!(
            p[0].message
                .contains("`file` = \"no.csv\": no file sweeps/no.csv"),
            "{p:?}"
        );
        assert_eq!(p[0].at, Some((5, 8)));
    }
}
