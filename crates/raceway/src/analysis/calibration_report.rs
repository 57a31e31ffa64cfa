//! `raceway report` of a calibration folder (`raceway calibrate`'s
//! output): the fit's summary, its parameters (fitted value, bounds,
//! whether the data determine it), every measured row's errors, and the
//! measured-against-model figure, inlined. Read from `calibration.json` and
//! `calibration.png` alone (data, not the calibrate module).

use std::fmt::Write as _;
use std::path::Path;

use crate::analysis::report::{STYLE, base64, check_target, esc, run_meta, write_html};
use crate::store::calibration::{CALIBRATION_JSON, CalibrationRecord};
use crate::store::ownership::{self, CalibrationSet};
use crate::sweep::keys::fmt_real;

/// A condition's value as the report shows it.
fn num(v: &serde_json::Value) -> String {
    match v.as_f64() {
        Some(x) => fmt_real(x),
        None if v.is_null() => "-".into(),
        None => v.to_string(),
    }
}

/// A figure that may be missing ("-").
fn maybe(x: Option<f64>) -> String {
    x.map_or_else(|| "-".into(), fmt_real)
}

/// A count as the report shows it.
fn count(n: usize) -> String {
    fmt_real(n as f64)
}

/// Whether `dir` is a calibration folder.
pub fn is_calibration(dir: &Path) -> bool {
    (dir.join(CALIBRATION_JSON).is_file() || dir.join(ownership::CALIBRATION_SET).is_file())
        && !dir.join("summary.json").is_file()
}

/// The calibration's run id, after checking that the folder's files are one
/// complete set ([`CalibrationSet::verify`]): an incomplete set (the
/// calibration stopped while writing) or a file of another calibration
/// (calibration.png of an earlier run beside new data) is refused, naming
/// it. A folder of raceway before the set has none to check (None).
fn verified_run(dir: &Path, record: &CalibrationRecord) -> crate::error::Result<Option<String>> {
    let Some(set) = CalibrationSet::read(dir)? else {
        return Ok(None);
    };
    set.verify(dir)?;
    if record.run_id.as_deref() != Some(set.run_id.as_str()) {
        let message = format!(
            "{} is not of the calibration its {} records (run {}, the file says {}): run \
             `raceway calibrate {} --out {}` again",
            dir.join(CALIBRATION_JSON).display(),
            ownership::CALIBRATION_SET,
            set.run_id,
            record.run_id.as_deref().unwrap_or("none"),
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

/// The report's HTML: the fit's summary, the fitted parameters, the
/// measured rows and the figure.
pub fn html(dir: &Path) -> crate::error::Result<String> {
    if let Some(set) = CalibrationSet::read(dir)?
        && set.state != "complete"
    {
        set.verify(dir)?; // says what is wrong and how to fix it
    }
    let record = CalibrationRecord::read(dir)?;
    let run_id = verified_run(dir, &record)?;
    let mut h = String::new();
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n{1}<title>raceway calibration: {0}</title>\n<style>{STYLE}</style>\n</head>\n<body>\n<h1>raceway calibration: {0}</h1>\n",
        esc(&record.name),
        run_meta(run_id.as_deref())
    );
    summary_list(&mut h, &record);
    parameters_table(&mut h, &record);
    rows_table(&mut h, &record);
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

/// The fit's summary: objective, errors, the search's cost, the file and
/// the raceway that made it.
fn summary_list(h: &mut String, j: &CalibrationRecord) {
    h.push_str("<h2 id=\"summary\">Summary</h2>\n<dl>\n");
    let mut dd = |k: &str, v: &str| {
        let _ = writeln!(h, "<dt>{}</dt><dd>{}</dd>", esc(k), esc(v));
    };
    dd("objective", &fmt_real(j.objective));
    dd("definition", &j.objective_definition);
    dd(
        "mean |error| of the fitted rows",
        &format!("{} %", maybe(j.mean_abs_error_percent_fitted)),
    );
    dd(
        "mean |error| of the held-out rows",
        &format!("{} %", maybe(j.mean_abs_error_percent_holdout)),
    );
    dd(
        "evaluations",
        &format!(
            "{} ({} cases) in {} s, {} evaluations/s{}",
            count(j.evaluations),
            count(j.cases_run),
            fmt_real(j.wall_s),
            fmt_real(j.evaluations_per_s),
            if j.interrupted { "; interrupted" } else { "" }
        ),
    );
    for (label, v) in [
        ("calibration file", &j.file),
        ("file sha256", &j.file_sha256),
        ("raceway version", &j.raceway_version),
        ("git commit", &j.git_commit),
    ] {
        dd(label, v);
    }
    h.push_str("</dl>\n");
}

/// Each fitted parameter (and the sensor gain): value, bounds, scale,
/// whether the data determine it.
fn parameters_table(h: &mut String, j: &CalibrationRecord) {
    h.push_str("<h2 id=\"parameters\">Fitted parameters</h2>\n<table>\n<thead><tr><th>parameter</th><th>value</th><th>min</th><th>max</th><th>scale</th><th>determined by the data</th><th>objective rise at ±5 % of the range</th></tr></thead>\n<tbody>\n");
    for p in &j.parameters {
        let _ = writeln!(
            h,
            "<tr><td class=\"text\">{} ({})</td><td>{}</td><td>{}</td><td>{}</td><td class=\"text\">{}</td><td class=\"text\">{}</td><td>{}</td></tr>",
            esc(&p.key),
            esc(&p.unit),
            fmt_real(p.value),
            fmt_real(p.min),
            fmt_real(p.max),
            esc(p.scale.as_str()),
            match p.determined {
                Some(true) => "yes",
                Some(false) => "no",
                None => "-",
            },
            maybe(p.objective_rise_at_5_percent),
        );
    }
    if let Some(g) = &j.sensor_gain {
        let _ = writeln!(
            h,
            "<tr><td class=\"text\">sensor_gain (1)</td><td>{}</td><td>{}</td><td>{}</td><td class=\"text\">log</td><td class=\"text\">closed form</td><td>-</td></tr>",
            maybe(g.value),
            fmt_real(g.min),
            fmt_real(g.max)
        );
    }
    h.push_str("</tbody>\n</table>\n");
}

/// Every measured row's features against the model's at the fit.
fn rows_table(h: &mut String, j: &CalibrationRecord) {
    h.push_str("<h2 id=\"rows\">Measured rows</h2>\n<table>\n<thead><tr><th>line</th><th>conditions</th><th>held out</th><th>feature</th><th>measured</th><th>model</th><th>error %</th></tr></thead>\n<tbody>\n");
    for row in &j.rows {
        let conditions: Vec<String> = row
            .conditions
            .iter()
            .map(|(k, v)| format!("{k} = {}", num(v)))
            .collect();
        for f in &row.features {
            let _ = writeln!(
                h,
                "<tr><td>{}</td><td class=\"text\">{}</td><td class=\"text\">{}</td><td class=\"text\">{} ({})</td><td>{}</td><td>{}</td><td>{}</td></tr>",
                count(row.line),
                esc(&conditions.join(", ")),
                if row.holdout { "yes" } else { "no" },
                esc(&f.feature),
                esc(&f.unit),
                fmt_real(f.measured),
                maybe(f.model),
                maybe(f.error_percent),
            );
        }
    }
    h.push_str("</tbody>\n</table>\n");
}

/// Writes the calibration report of `dir` to `out` (atomically).
pub fn write(dir: &Path, out: &Path) -> crate::error::Result<()> {
    check_target(dir, out)?;
    Ok(write_html(&html(dir)?, out)?)
}
