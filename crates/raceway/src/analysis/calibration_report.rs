//! `raceway report` of a calibration folder (`raceway calibrate`'s
//! output): the fit's summary, its parameters (fitted value, bounds,
//! whether the data determine it), every measured row's errors, and the
//! measured-against-model figure, inlined. Read from `calibration.json` and
//! `calibration.png` alone (data, not the calibrate module).

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Context;

use crate::analysis::report::{STYLE, base64, check_target, esc, run_meta, write_html};
use crate::store::ownership::{self, CalibrationSet};

fn num(v: &serde_json::Value) -> String {
    match v.as_f64() {
        Some(x) => crate::sweep::keys::fmt_real(x),
        None if v.is_null() => "-".into(),
        None => v.to_string(),
    }
}

/// Whether `dir` is a calibration folder.
pub fn is_calibration(dir: &Path) -> bool {
    (dir.join("calibration.json").is_file() || dir.join(ownership::CALIBRATION_SET).is_file())
        && !dir.join("summary.json").is_file()
}

/// The calibration's run id, after checking that the folder's files are one
/// complete set ([`CalibrationSet::verify`]): an incomplete set (the
/// calibration stopped while writing) or a file of another calibration
/// (calibration.png of an earlier run beside new data) is refused, naming
/// it. A folder of raceway before the set has none to check (None).
fn verified_run(dir: &Path, json: &serde_json::Value) -> crate::error::Result<Option<String>> {
    let Some(set) = CalibrationSet::read(dir)? else {
        return Ok(None);
    };
    set.verify(dir)?;
    if json["run_id"].as_str() != Some(set.run_id.as_str()) {
        let message = format!(
            "{} is not of the calibration its {} records (run {}, the file says {}): run \
             `raceway calibrate {} --out {}` again",
            dir.join("calibration.json").display(),
            ownership::CALIBRATION_SET,
            set.run_id,
            json["run_id"].as_str().unwrap_or("none"),
            set.file,
            dir.display()
        );
        return Err(crate::error::Error::damaged(
            dir.join("calibration.json"),
            message,
        ));
    }
    Ok(Some(set.run_id))
}

/// The report's HTML.
pub fn html(dir: &Path) -> crate::error::Result<String> {
    if let Some(set) = CalibrationSet::read(dir)?
        && set.state != "complete"
    {
        set.verify(dir)?; // says what is wrong and how to fix it
    }
    let path = dir.join("calibration.json");
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let j: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    let run_id = verified_run(dir, &j)?;
    let name = j["name"].as_str().unwrap_or("calibration");
    let mut h = String::new();
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n{1}<title>raceway calibration: {0}</title>\n<style>{STYLE}</style>\n</head>\n<body>\n<h1>raceway calibration: {0}</h1>\n",
        esc(name),
        run_meta(run_id.as_deref())
    );
    h.push_str("<h2 id=\"summary\">Summary</h2>\n<dl>\n");
    let mut dd = |k: &str, v: String| {
        let _ = writeln!(h, "<dt>{}</dt><dd>{}</dd>", esc(k), esc(&v));
    };
    dd("objective", num(&j["objective"]));
    dd(
        "definition",
        j["objective_definition"].as_str().unwrap_or("").into(),
    );
    dd(
        "mean |error| of the fitted rows",
        format!("{} %", num(&j["mean_abs_error_percent_fitted"])),
    );
    dd(
        "mean |error| of the held-out rows",
        format!("{} %", num(&j["mean_abs_error_percent_holdout"])),
    );
    dd(
        "evaluations",
        format!(
            "{} ({} cases) in {} s, {} evaluations/s{}",
            num(&j["evaluations"]),
            num(&j["cases_run"]),
            num(&j["wall_s"]),
            num(&j["evaluations_per_s"]),
            if j["interrupted"] == true {
                "; interrupted"
            } else {
                ""
            }
        ),
    );
    for (k, label) in [
        ("file", "calibration file"),
        ("file_sha256", "file sha256"),
        ("raceway_version", "raceway version"),
        ("git_commit", "git commit"),
    ] {
        dd(label, j[k].as_str().unwrap_or("-").into());
    }
    h.push_str("</dl>\n");

    h.push_str("<h2 id=\"parameters\">Fitted parameters</h2>\n<table>\n<thead><tr><th>parameter</th><th>value</th><th>min</th><th>max</th><th>scale</th><th>determined by the data</th><th>objective rise at ±5 % of the range</th></tr></thead>\n<tbody>\n");
    for p in j["parameters"].as_array().into_iter().flatten() {
        let _ = writeln!(
            h,
            "<tr><td class=\"text\">{} ({})</td><td>{}</td><td>{}</td><td>{}</td><td class=\"text\">{}</td><td class=\"text\">{}</td><td>{}</td></tr>",
            esc(p["key"].as_str().unwrap_or("")),
            esc(p["unit"].as_str().unwrap_or("")),
            num(&p["value"]),
            num(&p["min"]),
            num(&p["max"]),
            esc(p["scale"].as_str().unwrap_or("")),
            match p["determined"].as_bool() {
                Some(true) => "yes",
                Some(false) => "no",
                None => "-",
            },
            num(&p["objective_rise_at_5_percent"]),
        );
    }
    if let Some(g) = j["sensor_gain"].as_object() {
        let _ = writeln!(
            h,
            "<tr><td class=\"text\">sensor_gain (1)</td><td>{}</td><td>{}</td><td>{}</td><td class=\"text\">log</td><td class=\"text\">closed form</td><td>-</td></tr>",
            num(&g["value"]),
            num(&g["min"]),
            num(&g["max"])
        );
    }
    h.push_str("</tbody>\n</table>\n");

    h.push_str("<h2 id=\"rows\">Measured rows</h2>\n<table>\n<thead><tr><th>line</th><th>conditions</th><th>held out</th><th>feature</th><th>measured</th><th>model</th><th>error %</th></tr></thead>\n<tbody>\n");
    for row in j["rows"].as_array().into_iter().flatten() {
        let conditions: Vec<String> = row["conditions"]
            .as_object()
            .into_iter()
            .flatten()
            .map(|(k, v)| format!("{k} = {}", num(v)))
            .collect();
        for f in row["features"].as_array().into_iter().flatten() {
            let _ = writeln!(
                h,
                "<tr><td>{}</td><td class=\"text\">{}</td><td class=\"text\">{}</td><td class=\"text\">{} ({})</td><td>{}</td><td>{}</td><td>{}</td></tr>",
                num(&row["line"]),
                esc(&conditions.join(", ")),
                if row["holdout"] == true { "yes" } else { "no" },
                esc(f["feature"].as_str().unwrap_or("")),
                esc(f["unit"].as_str().unwrap_or("")),
                num(&f["measured"]),
                num(&f["model"]),
                num(&f["error_percent"]),
            );
        }
    }
    h.push_str("</tbody>\n</table>\n");

    let png = dir.join("calibration.png");
    if let Ok(bytes) = std::fs::read(&png) {
        let _ = writeln!(
            h,
            "<h2 id=\"figure\">Measured against model</h2>\n<img width=\"1000\" height=\"600\" alt=\"measured against model\" src=\"data:image/png;base64,{}\">",
            base64(&bytes)
        );
    }
    h.push_str("</body>\n</html>\n");
    Ok(h)
}

/// Writes the calibration report of `dir` to `out` (atomically).
pub fn write(dir: &Path, out: &Path) -> crate::error::Result<()> {
    check_target(dir, out)?;
    Ok(write_html(&html(dir)?, out)?)
}
