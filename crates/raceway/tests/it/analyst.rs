//! End-to-end tests of the analyst's tools: the stroboscopic section and
//! periodicity flag through a real run, waveforms.parquet and
//! poincare.parquet, `raceway plot` (PNG and SVG), `raceway report`, and
//! `[sample]` sweeps run through the binary.

use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};

use std::sync::OnceLock;

use crate::common::{raceway, stderr};
use arrow::array::{Array, AsArray, RecordBatch};
use arrow::datatypes::{DataType, Float64Type, Int64Type};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;

fn read(path: &Path) -> RecordBatch {
    let builder = ParquetRecordBatchReaderBuilder::try_new(File::open(path).unwrap()).unwrap();
    let schema = builder.schema().clone();
    let batches: Vec<RecordBatch> = builder.build().unwrap().map(Result::unwrap).collect();
    arrow::compute::concat_batches(&schema, &batches).unwrap()
}

fn f64s(b: &RecordBatch, col: &str) -> Vec<f64> {
    let a = b.column_by_name(col).unwrap();
    match a.data_type() {
        DataType::Float64 => a
            .as_primitive::<Float64Type>()
            .iter()
            .map(|v| v.unwrap())
            .collect(),
        DataType::Int64 => a
            .as_primitive::<Int64Type>()
            .iter()
            .map(|v| v.unwrap() as f64)
            .collect(),
        other => panic!("{col}: {other}"),
    }
}

fn unit(b: &RecordBatch, col: &str) -> Option<String> {
    b.schema()
        .field_with_name(col)
        .unwrap()
        .metadata()
        .get("unit")
        .cloned()
}

/// Speed × defect amplitude with e = 0 (MODEL.md §8's periodicity points),
/// RK4 at the contract's 1 µs step (the periodicity tolerance is set for
/// it), 0.3 s records at 5 kHz. Spectra, waveforms and sections kept. The
/// paper's literal profile (`defect_path = "pointwise"`): §8 speaks of it.
const PERIODIC: &str = "name = \"periodic\"\n\
[model]\nunbalance_eccentricity_um = 0\nload_n = 1000\ndefect_path = \"pointwise\"\n\
[grid]\nspeed_rpm = [300, 600, 900, 1200]\ndefect_amplitude_um = [0, 10, 20, 40]\n\
[solver]\nmethod = \"rk4\"\nstep_s = 1e-6\nsettle_s = 0.1\nrecord_s = 0.3\nsample_rate_hz = 5000\noversample = 20\n\
[output]\nspectra = true\nspectra_max_hz = 1000\nwaveforms = true\npoincare = true\n";

const SPEEDS: [f64; 4] = [300.0, 600.0, 900.0, 1200.0];
const AMPS: [f64; 4] = [0.0, 10.0, 20.0, 40.0];
const CASES: usize = 16;

/// The PERIODIC sweep, run once for all the tests of this file.
fn periodic_results() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let root = Path::new(env!("CARGO_TARGET_TMPDIR")).join("analyst-periodic");
        let _ = std::fs::remove_dir_all(&root);
        std::fs::create_dir_all(&root).unwrap();
        std::fs::write(root.join("periodic.toml"), PERIODIC).unwrap();
        let out = raceway(&root, &["run", "periodic.toml", "--out", "results"]);
        assert!(out.status.success(), "{}", stderr(&out));
        root.join("results")
    })
}

#[test]
fn a_small_sweep_reports_the_contract_periods_and_stores_the_section() {
    let dir = periodic_results();
    let cases = read(&dir.join("cases.parquet"));
    let speed = f64s(&cases, "speed_rpm");
    let amp = f64s(&cases, "defect_amplitude_um");
    let period = f64s(&cases, "response_period");
    let spread = f64s(&cases, "poincare_spread_um");
    let mut checked = 0;
    for i in 0..CASES {
        assert_eq!((speed[i], amp[i]), (SPEEDS[i / 4], AMPS[i % 4]));
        let expect = match (speed[i], amp[i]) {
            // Healthy, and 300–1200 rpm at 10 µm, and 600 rpm at 20 µm.
            (_, 0.0) | (_, 10.0) | (600.0, 20.0) => Some(1.0),
            // 1200 rpm at 20 and 40 µm: not periodic.
            (1200.0, 20.0) | (1200.0, 40.0) => Some(0.0),
            _ => None,
        };
        if let Some(p) = expect {
            checked += 1;
            assert_eq!(
                period[i], p,
                "{} rpm, {} um: period {}, spread {} um",
                speed[i], amp[i], period[i], spread[i]
            );
        }
    }
    assert_eq!(checked, 11);

    // poincare.parquet: the section of every case, k = 0.. in order, and its
    // spread is the column in cases.parquet.
    let sec = read(&dir.join("poincare.parquet"));
    assert_eq!(unit(&sec, "y_um").as_deref(), Some("um"));
    let ids = f64s(&sec, "case_id");
    let k = f64s(&sec, "k");
    let y = f64s(&sec, "y_um");
    let bpfo = f64s(&cases, "bpfo_hz");
    for (case, (&spread, &bpfo)) in spread.iter().zip(&bpfo).enumerate() {
        let rows: Vec<usize> = (0..ids.len()).filter(|&r| ids[r] == case as f64).collect();
        // At least one section point per BPFO period of the 0.3 s record.
        assert!(
            rows.len() as f64 >= (0.3 * bpfo).floor(),
            "case {case}: {} points",
            rows.len()
        );
        assert!(rows.iter().enumerate().all(|(j, &r)| k[r] == j as f64));
        let ys: Vec<f64> = rows.iter().map(|&r| y[r]).collect();
        let s = ys.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
            - ys.iter().cloned().fold(f64::INFINITY, f64::min);
        assert!(
            (s - spread).abs() <= 1e-9 * (1.0 + spread),
            "case {case}: {s} vs {spread}"
        );
        // y in µm: the ring sits some µm down the load line.
        assert!(
            ys.iter().all(|v| v.abs() > 1.0 && v.abs() < 100.0),
            "case {case}: {ys:?}"
        );
    }
}

#[test]
fn waveforms_parquet_holds_every_sample_of_every_case() {
    let dir = periodic_results();
    let w = read(&dir.join("waveforms.parquet"));
    assert_eq!(unit(&w, "accel_y_ms2").as_deref(), Some("m/s^2"));
    assert_eq!(unit(&w, "t_s").as_deref(), Some("s"));
    let ids = f64s(&w, "case_id");
    let t = f64s(&w, "t_s");
    let per_case = (0.3 * 5000.0) as usize;
    assert_eq!(ids.len(), CASES * per_case);
    // Sample times at 1/f_sr from the end of the settling time.
    assert!((t[0] - 0.1).abs() < 1e-9, "{}", t[0]);
    assert!((t[1] - t[0] - 2e-4).abs() < 1e-12);
    // The rms of ÿ from the waveform is the rms_ms2 feature.
    let cases = read(&dir.join("cases.parquet"));
    let rms = f64s(&cases, "rms_ms2");
    let a = f64s(&w, "accel_y_ms2");
    for case in [0usize, 7, 15] {
        let xs = &a[case * per_case..(case + 1) * per_case];
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        let sd = (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / xs.len() as f64).sqrt();
        assert!(
            (sd - rms[case]).abs() <= 1e-6 * rms[case],
            "case {case}: {sd} vs {}",
            rms[case]
        );
    }
    // summary.json lists the files.
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let files = summary["output"]["files"].to_string();
    assert!(
        files.contains("waveforms.parquet") && files.contains("poincare.parquet"),
        "{files}"
    );
}

/// Width, height and pixel statistics of a PNG: (w, h, std-dev of the
/// luminance, fraction of non-white pixels).
fn png_stats(path: &Path) -> (u32, u32, f64, f64) {
    let decoder = png::Decoder::new(std::io::BufReader::new(File::open(path).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!(info.color_type, png::ColorType::Rgb, "{}", path.display());
    let px: Vec<f64> = buf[..info.buffer_size()]
        .chunks(3)
        .map(|c| (f64::from(c[0]) + f64::from(c[1]) + f64::from(c[2])) / 3.0)
        .collect();
    let mean = px.iter().sum::<f64>() / px.len() as f64;
    let var = px.iter().map(|p| (p - mean).powi(2)).sum::<f64>() / px.len() as f64;
    let ink = px.iter().filter(|p| **p < 250.0).count() as f64 / px.len() as f64;
    (info.width, info.height, var.sqrt(), ink)
}

#[test]
fn plot_writes_every_figure_as_a_valid_non_blank_png() {
    let dir = periodic_results();
    let out_dir = dir.parent().unwrap().join("plots-png");
    let out = raceway(dir, &["plot", ".", "--out", out_dir.to_str().unwrap()]);
    assert!(out.status.success(), "{}", stderr(&out));
    let mut expect: Vec<String> = (0..CASES)
        .flat_map(|i| ["spectrum", "envelope", "waveform"].map(|k| format!("case-{i}-{k}.png")))
        .collect();
    for f in [
        "bpfo_peak_amp_ms2",
        "rms_ms2",
        "env_bpfo_amp_ms2sq",
        "kurtosis",
    ] {
        expect.push(format!("sweep-{f}.png"));
    }
    expect.push("bifurcation.png".into());
    for name in &expect {
        let path = out_dir.join(name);
        assert!(
            path.exists(),
            "{name} missing; stdout: {}",
            String::from_utf8_lossy(&out.stdout)
        );
        let (w, h, sd, ink) = png_stats(&path);
        assert_eq!((w, h), (1000, 600), "{name}");
        // Not blank: axes, text and data make a few % of the pixels dark.
        assert!(sd > 10.0, "{name}: luminance std-dev {sd}");
        assert!(
            ink > 0.01 && ink < 0.6,
            "{name}: {ink} of the pixels are inked"
        );
    }
    let mut written: Vec<String> = std::fs::read_dir(&out_dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    written.sort();
    // And the record of the figures raceway wrote there (issue 23).
    expect.push("plots.json".into());
    expect.sort();
    assert_eq!(written, expect);
}

#[test]
fn plot_where_selects_a_case_and_svg_has_its_elements() {
    let dir = periodic_results();
    let out_dir = dir.parent().unwrap().join("plots-svg");
    let out = raceway(
        dir,
        &[
            "plot",
            ".",
            "--where",
            "speed_rpm=1200,defect_amplitude_um=20",
            "--format",
            "svg",
            "--out",
            out_dir.to_str().unwrap(),
        ],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let mut written: Vec<String> = std::fs::read_dir(&out_dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    written.sort();
    assert_eq!(
        written,
        [
            "case-14-envelope.svg",
            "case-14-spectrum.svg",
            "case-14-waveform.svg",
            "plots.json"
        ]
    );
    let svg = std::fs::read_to_string(out_dir.join("case-14-spectrum.svg")).unwrap();
    assert!(svg.starts_with("<svg"), "{}", &svg[..80]);
    assert!(svg.contains("width=\"1000\"") && svg.contains("height=\"600\""));
    assert!(svg.trim_end().ends_with("</svg>"));
    // The spectrum line, marker lines, and labelled axes with units.
    assert!(svg.matches("<polyline").count() >= 1, "no polyline");
    assert!(svg.matches("<text").count() > 10);
    for label in [
        "frequency (Hz)",
        "amplitude (m/s²)",
        "BPFO",
        "f_s",
        "speed_rpm = 1200",
    ] {
        assert!(svg.contains(label), "no `{label}` in the SVG");
    }

    // An unknown key or a value no case has: exit 2 and say why.
    let out = raceway(dir, &["plot", ".", "--where", "sped_rpm=1200"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        stderr(&out).contains("did you mean `speed_rpm`"),
        "{}",
        stderr(&out)
    );
    let out = raceway(dir, &["plot", ".", "--where", "speed_rpm=1300"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        stderr(&out).contains("speed_rpm in [300, 600, 900, 1200]"),
        "{}",
        stderr(&out)
    );
}

#[test]
fn report_is_self_contained_and_lists_every_case() {
    let dir = periodic_results();
    let out_file = dir.parent().unwrap().join("report.html");
    let out = raceway(dir, &["report", ".", "--out", out_file.to_str().unwrap()]);
    assert!(out.status.success(), "{}", stderr(&out));
    let html = std::fs::read_to_string(&out_file).unwrap();
    assert!(html.starts_with("<!DOCTYPE html>"));
    // No network: no external resource of any kind.
    for bad in ["http://", "https://", "src=\"/", "src=\"http", "<link"] {
        assert!(!html.contains(bad), "report.html contains {bad}");
    }
    // Every case once in the table, each linking to its figures.
    let rows = html.matches("<tr data-case-id=").count();
    assert_eq!(rows, CASES);
    for id in 0..CASES {
        assert!(
            html.contains(&format!("<tr data-case-id=\"{id}\">")),
            "row {id}"
        );
        assert!(html.contains(&format!("href=\"#case-{id}\"")), "link {id}");
        assert!(html.contains(&format!("id=\"case-{id}\"")), "section {id}");
    }
    // Sweep charts, bifurcation, and 3 figures per case, all inlined.
    let images = html.matches("src=\"data:image/png;base64,").count();
    assert_eq!(images, 4 + 1 + 3 * CASES);
    assert!(html.contains("Bifurcation diagram"));
    assert!(html.contains("speed_rpm (rpm)") && html.contains("response_period (1)"));
}

#[test]
fn a_sampled_sweep_runs_the_planned_cases() {
    let tmp = tempfile::tempdir().unwrap();
    let text = "name = \"lhs\"\n[model]\nunbalance_eccentricity_um = 0\n\
[grid]\ndefect_amplitude_um = [5, 10]\n\
[sample]\nmethod = \"latin-hypercube\"\nn = 5\nseed = 11\nspeed_rpm = { min = 300, max = 1200 }\nload_n = { min = 200, max = 2000, scale = \"log\" }\n\
[solver]\nmethod = \"rk4\"\nstep_s = 5e-6\nsettle_s = 0.01\nrecord_s = 0.05\nsample_rate_hz = 5000\noversample = 4\n";
    std::fs::write(tmp.path().join("lhs.toml"), text).unwrap();
    let plan = raceway(tmp.path(), &["plan", "lhs.toml", "--json"]);
    assert!(plan.status.success(), "{}", stderr(&plan));
    let plan: serde_json::Value = serde_json::from_slice(&plan.stdout).unwrap();
    assert_eq!(plan["case_count"], 10);
    assert_eq!(plan["sample"]["method"], "latin-hypercube");
    assert_eq!(plan["parameters"]["speed_rpm"]["origin"], "sampled");
    let text_plan = raceway(tmp.path(), &["plan", "lhs.toml"]);
    let text_plan = String::from_utf8_lossy(&text_plan.stdout).into_owned();
    assert!(
        text_plan.contains("sample: latin-hypercube, n = 5, seed = 11"),
        "{text_plan}"
    );

    let out = raceway(tmp.path(), &["run", "lhs.toml"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let cases = read(&tmp.path().join("results/lhs/cases.parquet"));
    let mut by_key: BTreeMap<&str, Vec<f64>> = BTreeMap::new();
    for k in ["speed_rpm", "load_n", "defect_amplitude_um"] {
        by_key.insert(k, f64s(&cases, k));
    }
    for (id, row) in plan["cases"].as_array().unwrap().iter().enumerate() {
        for (k, v) in &by_key {
            assert_eq!(row[*k].as_f64().unwrap(), v[id], "case {id} {k}");
        }
    }
    // Each grid point gets the same sample; one speed per fifth of the range.
    let speed = &by_key["speed_rpm"];
    assert_eq!(speed[..5], speed[5..]);
    let mut strata: Vec<usize> = speed[..5]
        .iter()
        .map(|s| ((s - 300.0) / 900.0 * 5.0) as usize)
        .collect();
    strata.sort();
    assert_eq!(strata, [0, 1, 2, 3, 4]);
    // Log scale: one load per fifth of the log range.
    let mut strata: Vec<usize> = by_key["load_n"][..5]
        .iter()
        .map(|l| ((l / 200.0).ln() / 10f64.ln() * 5.0) as usize)
        .collect();
    strata.sort();
    assert_eq!(strata, [0, 1, 2, 3, 4]);
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(tmp.path().join("results/lhs/summary.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(summary["sample"]["seed"], 11);

    // The plots of a sampled sweep: points against the sampled speed.
    let out = raceway(
        tmp.path(),
        &["plot", "results/lhs", "--features", "rms_ms2"],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let (w, h, sd, _) = png_stats(&tmp.path().join("results/lhs/plots/sweep-rms_ms2.png"));
    assert_eq!((w, h), (1000, 600));
    assert!(sd > 10.0);
}

/// One flat 3° spall per defect location (MODEL.md §4), short records with
/// spectra: the figures mark each location's own lines.
const FAULTS: &str = "name = \"faults\"\n\
[model]\nspeed_rpm = 1200\ndefect_profile = \"flat\"\ndefect_arc_deg = 3\ndefect_amplitude_um = 20\n\
[grid]\ndefect_location = [\"outer\", \"inner\", \"ball\"]\n\
[solver]\nmethod = \"rk4\"\nstep_s = 2e-6\nsettle_s = 0.02\nrecord_s = 0.2\nsample_rate_hz = 10000\noversample = 5\n\
[output]\nspectra = true\nspectra_max_hz = 1000\nwaveforms = true\n";

#[test]
fn figures_mark_the_lines_of_each_defect_location_and_the_report_names_it() {
    let root = Path::new(env!("CARGO_TARGET_TMPDIR")).join("analyst-faults");
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(&root).unwrap();
    std::fs::write(root.join("faults.toml"), FAULTS).unwrap();
    let out = raceway(&root, &["run", "faults.toml", "--out", "results"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let dir = root.join("results");
    // (location, case id, labels its figures must carry, labels they must not).
    let expect: [(&str, usize, &[&str], &[&str]); 3] = [
        ("outer", 0, &["BPFO"], &["BPFI", "BSF", "FTF"]),
        ("inner", 1, &["BPFI", "±f_s"], &["BPFO", "BSF", "FTF"]),
        ("ball", 2, &["2×BSF", "±FTF"], &["BPFO", "BPFI"]),
    ];
    for (location, id, present, absent) in expect {
        let out_dir = root.join(format!("plots-{location}"));
        let filter = format!("defect_location={location}");
        let out = raceway(
            &dir,
            &[
                "plot",
                ".",
                "--where",
                &filter,
                "--format",
                "svg",
                "--out",
                out_dir.to_str().unwrap(),
            ],
        );
        assert!(out.status.success(), "{}", stderr(&out));
        for figure in ["spectrum", "envelope"] {
            let svg =
                std::fs::read_to_string(out_dir.join(format!("case-{id}-{figure}.svg"))).unwrap();
            for label in present {
                assert!(svg.contains(label), "{location} {figure}: no `{label}`");
            }
            for label in absent {
                assert!(
                    !svg.contains(label),
                    "{location} {figure}: `{label}` marked"
                );
            }
        }
        let svg = std::fs::read_to_string(out_dir.join(format!("case-{id}-waveform.svg"))).unwrap();
        let line = present[0];
        assert!(
            svg.contains(&format!("three {line} periods")),
            "{location} waveform title"
        );
    }
    let out_file = root.join("report.html");
    let out = raceway(&dir, &["report", ".", "--out", out_file.to_str().unwrap()]);
    assert!(out.status.success(), "{}", stderr(&out));
    let html = std::fs::read_to_string(&out_file).unwrap();
    assert!(
        html.contains("data-key=\"defect_location\""),
        "no location column"
    );
    for location in ["outer", "inner", "ball"] {
        assert!(
            html.contains(&format!("<td class=\"text\">{location}</td>")),
            "no `{location}` cell"
        );
    }
}

use crate::common;

/// Runs `raceway` with `args` in `dir`; its exit status and stderr.
fn status_and_stderr(dir: &Path, args: &[&str]) -> (Option<i32>, String) {
    let o = raceway(dir, args);
    (o.status.code(), stderr(&o))
}

/// Every reader of a finished folder, as (name, arguments) for the folder
/// `bad` (`clean` a whole copy, `sweep` its sweep file).
fn readers<'a>(sweep: &'a str, clean: &'a str, bad: &'a str) -> Vec<(&'static str, Vec<&'a str>)> {
    vec![
        ("diff", vec!["diff", clean, bad]),
        ("plot", vec!["plot", bad]),
        ("report", vec!["report", bad]),
        ("merge", vec!["merge", bad, "--out", "merged"]),
        ("run", vec!["run", sweep, "--out", bad]),
        ("sensitivity", vec!["sensitivity", bad, "--bootstrap", "20"]),
    ]
}

#[test]
fn a_flipped_byte_in_any_final_file_is_named_by_every_reader() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    common::write(dir, "design.toml", common::DESIGN);
    let (code, err) = status_and_stderr(dir, &["run", "design.toml", "--out", "clean"]);
    assert_eq!(code, Some(0), "{err}");
    // The manifest records every final file.
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("clean/manifest.json")).unwrap()).unwrap();
    for f in common::FINAL_FILES {
        let record = &manifest["files"][f];
        assert_eq!(
            record["bytes"].as_u64(),
            Some(std::fs::metadata(dir.join("clean").join(f)).unwrap().len()),
            "{f}: {manifest}"
        );
        assert_eq!(record["xxh3_128"].as_str().map(str::len), Some(32), "{f}");
    }
    // Every reader takes the whole folder.
    for (reader, args) in readers("design.toml", "clean", "clean") {
        if reader == "diff" || reader == "merge" {
            continue;
        }
        let (code, err) = status_and_stderr(dir, &args);
        assert_eq!(code, Some(0), "{reader} of the whole folder: {err}");
    }
    for f in common::FINAL_FILES {
        let bad = format!("bad-{f}");
        common::copy_folder(&dir.join("clean"), &dir.join(&bad));
        common::flip_middle_byte(&dir.join(&bad).join(f));
        for (reader, args) in readers("design.toml", "clean", &bad) {
            let (code, err) = status_and_stderr(dir, &args);
            assert_eq!(code, Some(2), "{reader} with a byte of {f} flipped: {err}");
            assert!(
                err.contains(&format!("{bad}/{f} changed after the run (xxh3 recorded"))
                    && err.contains("it is damaged; restore it")
                    && err.contains("--force"),
                "{reader} with a byte of {f} flipped: {err}"
            );
        }
        assert!(!dir.join("merged").exists() || !dir.join("merged/cases.parquet").exists());
    }
}

#[test]
fn tables_of_another_sweep_are_refused_by_plot_report_and_merge() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    common::write(dir, "design.toml", common::DESIGN);
    common::write(dir, "other.toml", common::OTHER_SWEEP);
    for (sweep, out) in [("design.toml", "clean"), ("other.toml", "other")] {
        let (code, err) = status_and_stderr(dir, &["run", sweep, "--out", out]);
        assert_eq!(code, Some(0), "{err}");
    }
    for f in [
        "cases.parquet",
        "spectra.parquet",
        "waveforms.parquet",
        "poincare.parquet",
    ] {
        let mixed = format!("mixed-{f}");
        common::copy_folder(&dir.join("clean"), &dir.join(&mixed));
        std::fs::copy(dir.join("other").join(f), dir.join(&mixed).join(f)).unwrap();
        let merged = format!("merged-{f}");
        for args in [
            vec!["plot", mixed.as_str()],
            vec!["report", mixed.as_str()],
            vec!["merge", mixed.as_str(), "--out", merged.as_str()],
        ] {
            let (code, err) = status_and_stderr(dir, &args);
            assert_eq!(code, Some(2), "{args:?}: {err}");
            assert!(
                err.contains(&format!(
                    "{mixed}/{f} belongs to another sweep (other, sha256"
                )) && err.contains("than its folder's (sweep design"),
                "{args:?}: {err}"
            );
        }
        assert!(!dir.join(&merged).join("cases.parquet").exists());
    }
}

#[test]
fn a_table_rewritten_by_another_writer_is_read_with_a_note_unless_it_is_not_the_folders() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    common::write(dir, "design.toml", common::DESIGN);
    let (code, err) = status_and_stderr(dir, &["run", "design.toml", "--out", "clean"]);
    assert_eq!(code, Some(0), "{err}");
    let sha = serde_json::from_slice::<serde_json::Value>(
        &std::fs::read(dir.join("clean/manifest.json")).unwrap(),
    )
    .unwrap()["sweep_sha256"]
        .as_str()
        .unwrap()
        .to_string();
    // Rewritten with the same rows by another writer, which drops
    // raceway's metadata (cases) or keeps it (spectra).
    common::copy_folder(&dir.join("clean"), &dir.join("rewritten"));
    common::rewrite_parquet(
        &dir.join("rewritten/cases.parquet"),
        "parquet-cpp-arrow version 18.1.0",
        None,
        |b| b,
    );
    common::rewrite_parquet(
        &dir.join("rewritten/spectra.parquet"),
        "Polars",
        Some(vec![("raceway.sweep_sha256", sha.as_str())]),
        |b| b,
    );
    for args in [
        vec!["diff", "clean", "rewritten"],
        vec!["plot", "rewritten"],
        vec!["report", "rewritten"],
        vec!["sensitivity", "rewritten", "--bootstrap", "20"],
    ] {
        let (code, err) = status_and_stderr(dir, &args);
        assert_eq!(code, Some(0), "{args:?}: {err}");
        assert!(
            err.contains(
                "rewritten/cases.parquet was rewritten by parquet-cpp-arrow version 18.1.0 since \
                 the run (its checksum is not the run's): read as a rewritten copy"
            ) && err.contains("rewritten/spectra.parquet was rewritten by Polars"),
            "{args:?}: {err}"
        );
    }
    // A rewritten copy that names another sweep is refused.
    common::copy_folder(&dir.join("clean"), &dir.join("foreign"));
    common::rewrite_parquet(
        &dir.join("foreign/spectra.parquet"),
        "DuckDB version v1.1.3",
        Some(vec![("raceway.sweep_sha256", &"0".repeat(64))]),
        |b| b,
    );
    let (code, err) = status_and_stderr(dir, &["plot", "foreign"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("foreign/spectra.parquet belongs to another sweep (?, sha256 000000000000)"),
        "{err}"
    );
    // A rewritten long table holding cases the folder does not have.
    common::copy_folder(&dir.join("clean"), &dir.join("shifted"));
    common::rewrite_parquet(&dir.join("shifted/spectra.parquet"), "Polars", None, |b| {
        common::with_column(b, "case_id", |ids| {
            let ids = ids.as_primitive::<Int64Type>();
            std::sync::Arc::new(arrow::array::Int64Array::from_iter_values(
                ids.values().iter().map(|id| id + 1000),
            ))
        })
    });
    for args in [
        vec!["plot", "shifted"],
        vec!["report", "shifted"],
        vec!["merge", "shifted", "--out", "shifted-merged"],
    ] {
        let (code, err) = status_and_stderr(dir, &args);
        assert_eq!(code, Some(2), "{args:?}: {err}");
        assert!(
            err.contains("shifted/spectra.parquet: holds spectra rows of case 1000, which"),
            "{args:?}: {err}"
        );
    }
}
