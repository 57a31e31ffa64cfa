//! `raceway report` of a calibration folder (`raceway calibrate`'s
//! output): the fit's summary, its parameters (fitted value, 95 %
//! interval, bounds, whether the data determine it), the variants' ranking,
//! every measured row's errors, each left-out row's prediction, the
//! measured-against-model figure and the objective's profile along each
//! parameter, inlined. Read from `calibration.json` and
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
    // A figure is the calibration's when its set lists it (a folder of
    // raceway before the set: when it is there).
    let listed: Option<Vec<String>> =
        CalibrationSet::read(dir)?.map(|set| set.files.into_iter().map(|f| f.name).collect());
    let is_listed = |name: &str| listed.as_ref().is_none_or(|l| l.iter().any(|f| f == name));
    let mut h = String::new();
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n{1}<title>raceway calibration: {0}</title>\n<style>{STYLE}</style>\n</head>\n<body>\n<h1>raceway calibration: {0}</h1>\n",
        esc(&record.name),
        run_meta(run_id.as_deref())
    );
    summary_list(&mut h, &record);
    parameters_table(&mut h, &record);
    ranking_table(&mut h, &record);
    rows_table(&mut h, &record);
    loo_table(&mut h, &record);
    for (file, id, title) in [
        ("calibration.png", "figure", "Measured against model"),
        (
            "profile.png",
            "profile",
            "The objective along each parameter through the fit",
        ),
    ] {
        if !is_listed(file) {
            continue;
        }
        if let Ok(bytes) = std::fs::read(dir.join(file)) {
            let _ = writeln!(
                h,
                "<h2 id=\"{id}\">{title}</h2>\n<img width=\"1000\" height=\"600\" alt=\"{title}\" src=\"data:image/png;base64,{}\">",
                base64(&bytes)
            );
        }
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
    if let Some(loo) = &j.loo {
        dd(
            "leave-one-out mean |error| (loo)",
            &format!(
                "{} % ({} of {} folds, at most {} evaluations each)",
                maybe(loo.mean_abs_error_percent),
                loo.folds_done,
                loo.folds_total,
                loo.refit_budget
            ),
        );
    }
    if let Some(v) = &j.variant {
        dd("variant (chosen)", v);
    }
    if let Some(i) = &j.intervals {
        dd(
            "intervals",
            &format!(
                "95 %: {} residuals, {} free parameters, s = {}, t = {}",
                i.residuals,
                i.parameters,
                maybe(i.residual_sd),
                maybe(i.t_quantile)
            ),
        );
    }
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
    h.push_str("<h2 id=\"parameters\">Fitted parameters</h2>\n<table>\n<thead><tr><th>parameter</th><th>value</th><th>95 % interval</th><th>min</th><th>max</th><th>scale</th><th>determined by the data</th><th>objective rise at ±5 % of the range</th></tr></thead>\n<tbody>\n");
    for p in &j.parameters {
        let _ = writeln!(
            h,
            "<tr><td class=\"text\">{} ({})</td><td>{}</td><td class=\"text\">{}</td><td>{}</td><td>{}</td><td class=\"text\">{}</td><td class=\"text\">{}</td><td>{}</td></tr>",
            esc(&p.key),
            esc(&p.unit),
            fmt_real(p.value),
            esc(&interval(
                p.interval_low,
                p.interval_high,
                p.interval.as_deref()
            )),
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
            "<tr><td class=\"text\">sensor_gain (1)</td><td>{}</td><td class=\"text\">{}</td><td>{}</td><td>{}</td><td class=\"text\">log</td><td class=\"text\">closed form</td><td>-</td></tr>",
            maybe(g.value),
            esc(&interval(
                g.interval_low,
                g.interval_high,
                g.interval.as_deref()
            )),
            fmt_real(g.min),
            fmt_real(g.max)
        );
    }
    h.push_str("</tbody>\n</table>\n");
}

/// An interval as the report shows it: its ends, or why there is none.
fn interval(low: Option<f64>, high: Option<f64>, word: Option<&str>) -> String {
    match (low, high, word) {
        (Some(l), Some(h), _) => format!("[{}, {}]", fmt_real(l), fmt_real(h)),
        (_, _, Some(w)) => format!("not determined ({w})"),
        _ => "-".into(),
    }
}

/// The variants, best first: objective, fitted, held-out and loo errors.
fn ranking_table(h: &mut String, j: &CalibrationRecord) {
    let Some(ranking) = &j.ranking else {
        return;
    };
    h.push_str("<h2 id=\"ranking\">Variants, best first</h2>\n<table>\n<thead><tr><th>rank</th><th>variant</th><th>settings</th><th>objective</th><th>fitted error %</th><th>held-out error %</th><th>loo %</th><th>calibrated file</th></tr></thead>\n<tbody>\n");
    for v in ranking {
        let settings: Vec<String> = v
            .settings
            .iter()
            .map(|(k, x)| format!("{k} = {}", num(x)))
            .collect();
        let _ = writeln!(
            h,
            "<tr><td>{}</td><td class=\"text\">{}{}</td><td class=\"text\">{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td class=\"text\">{}</td></tr>",
            v.rank,
            esc(&v.variant),
            if v.chosen { " (chosen)" } else { "" },
            esc(&settings.join(", ")),
            fmt_real(v.objective),
            maybe(v.mean_abs_error_percent_fitted),
            maybe(v.mean_abs_error_percent_holdout),
            maybe(v.loo_percent),
            esc(&v.calibrated_toml),
        );
    }
    h.push_str("</tbody>\n</table>\n");
}

/// Each left-out row's features against its refit's prediction.
fn loo_table(h: &mut String, j: &CalibrationRecord) {
    let Some(loo) = &j.loo else {
        return;
    };
    h.push_str("<h2 id=\"loo\">Leave-one-out: each fitted row predicted by the fit without it</h2>\n<table>\n<thead><tr><th>lines</th><th>feature</th><th>measured</th><th>predicted</th><th>error %</th><th>refit objective</th><th>refit evaluations</th></tr></thead>\n<tbody>\n");
    for fold in &loo.folds {
        let lines: Vec<String> = fold.lines.iter().map(|l| l.to_string()).collect();
        for f in &fold.features {
            let _ = writeln!(
                h,
                "<tr><td class=\"text\">{}</td><td class=\"text\">{} ({})</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
                esc(&lines.join(", ")),
                esc(&f.feature),
                esc(&f.unit),
                fmt_real(f.measured),
                maybe(f.model),
                maybe(f.error_percent),
                fmt_real(fold.objective),
                fold.evaluations,
            );
        }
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
