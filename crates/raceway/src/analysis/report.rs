//! `raceway report`: a self-contained `report.html` of a results folder.
//!
//! One file, no network: the figures are PNGs (rendered with the embedded
//! font) inlined as `data:` URIs, and the table is sorted by a few lines of
//! inline JavaScript. Sections: the sweep's summary, a sortable table of the
//! cases with their key features (each case id links to the case's
//! figures), the sweep charts and bifurcation diagram, and each case's
//! amplitude spectrum, squared-envelope spectrum and waveform excerpt.

use std::collections::HashMap;
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::Path;

use anyhow::{Context, Result};

use crate::error::NotOwned;

use crate::analysis::figures;
use crate::analysis::render::{self, FIGURE_SIZE};
use crate::store::folder::{self, Results};
use crate::store::ownership;
use crate::store::summary::SampleSummary;

/// Cases whose figures are inlined (the table lists every case): about
/// 0.3 MB of PNG per case keeps the file under ~30 MB.
pub const MAX_CASE_FIGURES: usize = 100;

/// Parameters shown in the table whether they vary or not.
const TABLE_PARAMETERS: &[&str] = &["defect_location"];

/// Features shown in the table.
const TABLE_FEATURES: &[&str] = &[
    "response_period",
    "bpfo_peak_hz",
    "bpfo_peak_amp_ms2",
    "rms_ms2",
    "kurtosis",
    "crest_factor",
    "env_bpfo_amp_ms2sq",
    "env_bpfi_amp_ms2sq",
    "env_bsf2_amp_ms2sq",
    "poincare_spread_um",
    "max_contact_force_n",
];

/// Escapes text for HTML.
pub fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// Standard base64 with padding.
pub fn base64(bytes: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for chunk in bytes.chunks(3) {
        let b = [
            chunk[0],
            chunk.get(1).copied().unwrap_or(0),
            chunk.get(2).copied().unwrap_or(0),
        ];
        let n = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
        out.push(A[(n >> 18) as usize & 63] as char);
        out.push(A[(n >> 12) as usize & 63] as char);
        out.push(if chunk.len() > 1 {
            A[(n >> 6) as usize & 63] as char
        } else {
            '='
        });
        out.push(if chunk.len() > 2 {
            A[n as usize & 63] as char
        } else {
            '='
        });
    }
    out
}

/// The sensitivity section: the bar charts of `sensitivity.json` when
/// `raceway sensitivity` wrote one, else (for a Saltelli or Morris design)
/// the indices computed with the defaults; nothing for other sweeps.
fn sensitivity_section(dir: &Path, h: &mut String) -> Result<()> {
    use crate::analysis::sensitivity;
    // A sensitivity.json of another run (the folder was run again since,
    // or of another sweep) is stale: said, and the indices computed again.
    let manifest = crate::store::manifest::Manifest::read(dir).ok().flatten();
    let mut stale = String::new();
    let written = match sensitivity::output::read(dir)? {
        Some(a)
            if manifest.as_ref().is_some_and(|m| {
                m.sweep_sha256 != a.sweep_sha256 || (m.run_id.is_some() && m.run_id != a.run_id)
            }) =>
        {
            let why = format!(
                "{} was made from another run of this folder (run {}; the folder holds run {} now)",
                dir.join(sensitivity::output::JSON_FILE).display(),
                a.run_id.as_deref().unwrap_or("of an older raceway"),
                manifest
                    .as_ref()
                    .and_then(|m| m.run_id.as_deref())
                    .unwrap_or("?"),
            );
            crate::events::ProcessSink::note(crate::events::Note::StaleSensitivity {
                dir,
                why: &why,
            });
            stale = format!("{}: left out; ", esc(&why));
            None
        }
        other => other,
    };
    let (analysis, origin) = match written {
        Some(a) => (
            a,
            "from sensitivity.json, as <code>raceway sensitivity</code> wrote it".to_string(),
        ),
        None => match computed_indices(dir, h, &stale)? {
            Some(computed) => computed,
            None => return Ok(()),
        },
    };
    sensitivity_charts(h, &analysis, &origin)
}

/// The indices of a Saltelli or Morris design computed with the defaults
/// for the report, and where they are from (`stale`: why sensitivity.json
/// was left out); None for another sweep, or (said in the report) when
/// they cannot be computed.
fn computed_indices(
    dir: &Path,
    h: &mut String,
    stale: &str,
) -> Result<Option<(crate::analysis::sensitivity::Sensitivity, String)>> {
    use crate::analysis::sensitivity;
    let no_indices = |h: &mut String, why: String| {
        let _ = writeln!(
            h,
            "<h2 id=\"sensitivity\">Sensitivity</h2>\n<p class=\"note\">No indices: {}</p>",
            esc(&why)
        );
    };
    let sweep = match sensitivity::design_sweep(dir) {
        Ok(None) => return Ok(None),
        // Said, not dropped: the folder's sweep could not be read.
        Err(e) => {
            no_indices(
                h,
                format!("cannot tell whether this folder's sweep is a sensitivity design: {e:#}"),
            );
            return Ok(None);
        }
        Ok(Some(sweep)) => sweep,
    };
    let computed = sensitivity::analyse_sweep(
        &sensitivity::Options {
            dir: dir.to_path_buf(),
            features: Vec::new(),
            bootstrap: sensitivity::DEFAULT_BOOTSTRAP,
            seed: sensitivity::DEFAULT_SEED,
        },
        sweep,
    );
    match computed {
        Ok((a, _)) => Ok(Some((
            a,
            format!(
                "{stale}computed for this report with the defaults (<code>raceway sensitivity DIR</code> writes them as files, with other features and settings)"
            ),
        ))),
        // E.g. a design run times a grid: the report still goes out.
        Err(e) => {
            no_indices(h, format!("{e:#}"));
            Ok(None)
        }
    }
}

/// The sensitivity section's note and each feature's bar chart (or why it
/// has none).
fn sensitivity_charts(
    h: &mut String,
    analysis: &crate::analysis::sensitivity::Sensitivity,
    origin: &str,
) -> Result<()> {
    use crate::analysis::sensitivity;
    let _ = writeln!(
        h,
        "<h2 id=\"sensitivity\">Sensitivity</h2>\n<p class=\"note\">{} design, {} cases ({} failed, {} missing); {}; bootstrap {} ({:.0} % intervals).</p>",
        esc(&analysis.method),
        analysis.cases,
        analysis.failed_cases,
        analysis.missing_cases,
        origin,
        analysis.bootstrap,
        100.0 * analysis.confidence
    );
    for w in &analysis.warnings {
        let _ = writeln!(h, "<p class=\"note\">Warning: {}</p>", esc(w));
    }
    for f in &analysis.features {
        match &f.note {
            Some(n) => {
                let _ = writeln!(h, "<p class=\"note\">{}: {}</p>", esc(&f.feature), esc(n));
            }
            None => {
                let chart = sensitivity::output::chart(analysis, f);
                let png = render::render_bars_png(&chart, FIGURE_SIZE)?;
                let _ = writeln!(
                    h,
                    "<figure><img width=\"{}\" height=\"{}\" alt=\"{title}\" src=\"data:image/png;base64,{}\"><figcaption>{title}</figcaption></figure>",
                    FIGURE_SIZE.0,
                    FIGURE_SIZE.1,
                    base64(&png),
                    title = esc(&chart.title)
                );
            }
        }
    }
    Ok(())
}

/// A figure as an inline PNG with its whole title as the caption (the
/// image's title may be wrapped or cut to fit).
fn img(fig: &render::Figure, title: &str) -> Result<String> {
    let png = render::render_png(fig, FIGURE_SIZE)?;
    let caption = esc(&title.replace('\n', "; "));
    Ok(format!(
        "<figure><img width=\"{}\" height=\"{}\" alt=\"{caption}\" src=\"data:image/png;base64,{}\"><figcaption>{caption}</figcaption></figure>\n",
        FIGURE_SIZE.0,
        FIGURE_SIZE.1,
        base64(&png)
    ))
}

/// A JSON scalar as a person writes it ("600", not "600.0").
fn json_text(v: &serde_json::Value) -> String {
    match v {
        serde_json::Value::Number(n) => n
            .as_f64()
            .map_or_else(|| n.to_string(), crate::sweep::keys::fmt_real),
        serde_json::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// 4 significant digits for the table.
fn short(x: f64) -> String {
    if !x.is_finite() {
        return "NaN".into();
    }
    let a = x.abs();
    if x.fract() == 0.0 && a < 1e6 {
        return format!("{x:.0}");
    }
    if a != 0.0 && !(1e-3..1e6).contains(&a) {
        format!("{x:.3e}")
    } else {
        let digits = if a == 0.0 {
            0
        } else {
            (3 - a.log10().floor() as i32).max(0) as usize
        };
        format!("{x:.digits$}")
    }
}

pub(crate) const STYLE: &str = "body{font-family:sans-serif;margin:1.5em 2em;color:#222;background:#fff}\
h1{margin-bottom:0.2em}table{border-collapse:collapse;font-size:13px}\
th,td{border:1px solid #ccc;padding:3px 7px;text-align:right}\
th{background:#eef2f7;cursor:pointer;position:sticky;top:0}\
th[data-order=asc]::after{content:' \\25B2'}th[data-order=desc]::after{content:' \\25BC'}\
td.text{text-align:left}tr.failed{background:#fdecec}\
dl{display:grid;grid-template-columns:max-content auto;gap:2px 14px}dt{font-weight:bold}dd{margin:0}\
img{max-width:100%;height:auto;border:1px solid #ddd;margin:4px 0}figure{margin:10px 0}figcaption{color:#444;font-size:13px}\
section.case{border-top:2px solid #ccd;margin-top:1.5em}.note{color:#666}";

const SCRIPT: &str = r#"
document.querySelectorAll('table.sortable').forEach(function (table) {
  table.querySelectorAll('th').forEach(function (th, i) {
    th.addEventListener('click', function () {
      var body = table.tBodies[0];
      var rows = Array.prototype.slice.call(body.rows);
      var asc = th.dataset.order !== 'asc';
      table.querySelectorAll('th').forEach(function (h) { delete h.dataset.order; });
      th.dataset.order = asc ? 'asc' : 'desc';
      var num = th.dataset.type === 'num';
      var key = function (r) { var c = r.cells[i]; return c.dataset.v !== undefined ? c.dataset.v : c.textContent; };
      rows.sort(function (a, b) {
        var x = key(a), y = key(b), c;
        if (num) {
          var fx = parseFloat(x), fy = parseFloat(y);
          if (isNaN(fx) && isNaN(fy)) c = 0; else if (isNaN(fx)) c = 1; else if (isNaN(fy)) c = -1; else c = fx - fy;
          if (isNaN(fx) || isNaN(fy)) return c;
        } else {
          c = x.localeCompare(y);
        }
        return asc ? c : -c;
      });
      rows.forEach(function (r) { body.appendChild(r); });
    });
  });
});
// report.html?sort=COLUMN opens the table sorted by that column.
var sortBy = /[?&]sort=([^&]+)/.exec(location.search);
if (sortBy) {
  var col = decodeURIComponent(sortBy[1]);
  document.querySelectorAll('table.sortable th').forEach(function (th) {
    if (th.dataset.key === col) th.click();
  });
}
"#;

/// The report's HTML: its head, the summary, the case table, the sweep
/// charts, the sensitivity and each case's figures.
pub fn html(dir: &Path) -> crate::error::Result<String> {
    let results = Results::read(dir)?;
    crate::analysis::plot::check_long_tables(dir)?;
    let spectra = folder::read_spectra(dir)?;
    let waveforms = folder::read_waveforms(dir)?;
    let sections = folder::read_sections(dir)?;
    let mut h = String::new();
    head(&mut h, dir, &results);
    summary_section(&mut h, &results);
    case_table(&mut h, &results);
    sweep_charts(&mut h, &results, sections.as_ref())?;
    sensitivity_section(dir, &mut h)?;
    case_figures(&mut h, &results, spectra.as_ref(), waveforms.as_ref())?;
    let _ = write!(h, "<script>{SCRIPT}</script>\n</body>\n</html>\n");
    Ok(h)
}

/// The document's head (with the run's marker), its title and the sweep's
/// description.
fn head(h: &mut String, dir: &Path, results: &Results) {
    let summary = results.summary.as_ref();
    let name = summary.map_or_else(|| dir.display().to_string(), |s| s.name.clone());
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n{}<title>raceway report: {}</title>\n<style>{STYLE}</style>\n</head>\n<body>\n<h1>raceway report: {}</h1>\n",
        run_meta(
            crate::store::manifest::Manifest::read(dir)
                .ok()
                .flatten()
                .and_then(|m| m.run_id)
                .as_deref()
        ),
        esc(&name),
        esc(&name)
    );
    if let Some(d) = summary
        .map(|s| s.description.as_str())
        .filter(|d| !d.is_empty())
    {
        let _ = writeln!(h, "<p>{}</p>", esc(d));
    }
}

/// A `<dt>`/`<dd>` pair of the summary's list.
fn definition(h: &mut String, term: &str, text: &str) {
    let _ = writeln!(h, "<dt>{}</dt><dd>{}</dd>", esc(term), esc(text));
}

/// The summary: case counts, the run's record from summary.json (when
/// there is one), the sweep's axes, sample and fixed keys, the failures.
fn summary_section(h: &mut String, results: &Results) {
    let total = results.len();
    let ok = (0..total).filter(|&r| results.ok(r)).count();
    h.push_str("<h2 id=\"summary\">Summary</h2>\n<dl>\n");
    definition(
        h,
        "cases",
        &format!("{total} ({ok} ok, {} failed)", total - ok),
    );
    let Some(s) = &results.summary else {
        h.push_str("</dl>\n");
        return;
    };
    for (label, v) in [
        ("sweep file", &s.sweep_file),
        ("sweep sha256", &s.sweep_sha256),
        ("raceway version", &s.raceway_version),
        ("git commit", &s.git_commit),
        ("started at", &s.started_at),
    ] {
        definition(h, label, v);
    }
    let threads = crate::text::count(s.threads, "thread", "threads");
    definition(h, "wall time", &format!("{:.2} s on {threads}", s.wall_s));
    for a in &s.axes {
        let vals: Vec<String> = a.values.iter().map(json_text).collect();
        definition(
            h,
            &format!("axis {}", a.key),
            &format!(
                "{} {} ({} values)",
                vals.join(", "),
                folder::pretty_unit(&a.unit),
                vals.len()
            ),
        );
    }
    if let Some(sm) = &s.sample {
        definition(h, "sample", &sample_text(sm));
    }
    if !s.fixed.is_empty() {
        let fixed: Vec<String> = s
            .fixed
            .iter()
            .map(|(k, v)| format!("{k} = {}", json_text(v)))
            .collect();
        definition(h, "fixed", &fixed.join(", "));
    }
    h.push_str("</dl>\n");
    if !s.failures.is_empty() {
        h.push_str("<h3>Failures</h3>\n<ul>\n");
        for f in &s.failures {
            let _ = writeln!(h, "<li>case {}: {}</li>", f.case_id, esc(&f.error));
        }
        h.push_str("</ul>\n");
    }
}

/// "sobol, n = 64, seed = null: load_n in [100, 1000] N (linear)".
fn sample_text(sm: &SampleSummary) -> String {
    let params: Vec<String> = sm
        .parameters
        .iter()
        .map(|p| {
            format!(
                "{} in [{}, {}] {} ({})",
                p.key,
                crate::sweep::keys::fmt_real(p.min),
                crate::sweep::keys::fmt_real(p.max),
                folder::pretty_unit(&p.unit),
                p.scale.as_str()
            )
        })
        .collect();
    format!(
        "{}, n = {}, seed = {}: {}",
        sm.method,
        sm.n,
        sm.seed
            .map_or_else(|| "null".to_string(), |x| x.to_string()),
        params.join("; ")
    )
}

/// The sortable table of every case: its id (a link to its figures),
/// status, the defect location and the varying parameters, the key
/// features.
fn case_table(h: &mut String, results: &Results) {
    let _ = writeln!(
        h,
        "<h2 id=\"cases-title\">Cases</h2>\n<p class=\"note\">Click a column to sort (or open report.html?sort=COLUMN); a case id opens its figures. response_period: 1–8 when the stroboscopic section repeats, 0 when not periodic.</p>"
    );
    h.push_str("<table id=\"cases\" class=\"sortable\">\n<thead><tr><th data-type=\"num\" data-key=\"case_id\">case_id</th><th data-key=\"status\">status</th>");
    // The defect location always (it decides which lines matter), then the
    // parameters that vary.
    let parameters: Vec<&str> = TABLE_PARAMETERS
        .iter()
        .copied()
        .filter(|k| results.columns.contains_key(*k) && !results.varying.iter().any(|v| v == k))
        .chain(results.varying.iter().map(String::as_str))
        .collect();
    for k in &parameters {
        let numeric = matches!(results.columns.get(*k), Some(folder::Column::Num(_)));
        let _ = write!(
            h,
            "<th{} data-key=\"{}\">{}</th>",
            if numeric { " data-type=\"num\"" } else { "" },
            esc(k),
            if numeric {
                esc(&results.label(k))
            } else {
                esc(k)
            }
        );
    }
    let features: Vec<&str> = TABLE_FEATURES
        .iter()
        .copied()
        .filter(|f| results.columns.contains_key(*f))
        .collect();
    for f in &features {
        let _ = write!(
            h,
            "<th data-type=\"num\" data-key=\"{}\">{}</th>",
            esc(f),
            esc(&results.label(f))
        );
    }
    h.push_str("</tr></thead>\n<tbody>\n");
    for row in 0..results.len() {
        case_row(h, results, row, &parameters, &features);
    }
    h.push_str("</tbody>\n</table>\n");
}

/// Whether the case in `row` has its figures in the report.
fn with_figures(results: &Results, row: usize) -> bool {
    row < MAX_CASE_FIGURES && results.ok(row)
}

/// One row of the case table.
fn case_row(h: &mut String, results: &Results, row: usize, parameters: &[&str], features: &[&str]) {
    let id = results.ids[row];
    let status = results.text("status", row);
    let _ = write!(
        h,
        "<tr data-case-id=\"{id}\"{}><td data-v=\"{id}\">",
        if results.ok(row) {
            ""
        } else {
            " class=\"failed\""
        }
    );
    if with_figures(results, row) {
        let _ = write!(h, "<a href=\"#case-{id}\">{id}</a>");
    } else {
        let _ = write!(h, "{id}");
    }
    let _ = write!(h, "</td><td class=\"text\">{}</td>", esc(&status));
    for k in parameters.iter().chain(features.iter()).copied() {
        match results.num(k, row) {
            Some(x) => {
                let _ = write!(h, "<td data-v=\"{x:e}\">{}</td>", short(x));
            }
            None => {
                let _ = write!(h, "<td class=\"text\">{}</td>", esc(&results.text(k, row)));
            }
        }
    }
    h.push_str("</tr>\n");
}

/// The sweep charts and the bifurcation diagram (when the sweep has a
/// layout to chart).
fn sweep_charts(
    h: &mut String,
    results: &Results,
    sections: Option<&HashMap<usize, Vec<f64>>>,
) -> Result<()> {
    let Some(layout) = figures::SweepLayout::choose(results, None, None)? else {
        return Ok(());
    };
    h.push_str("<h2 id=\"sweep\">Sweep charts</h2>\n");
    for f in figures::DEFAULT_FEATURES {
        let fig = figures::sweep_figure(results, &layout, f)?;
        h.push_str(&img(&fig, &fig.title)?);
    }
    match sections {
        Some(sec) => {
            h.push_str("<h2 id=\"bifurcation\">Bifurcation diagram</h2>\n<p class=\"note\">Inner-ring y once per BPFO period over the record: one dot per case for a period-1 response, p dots for period p, a smear when not periodic.</p>\n");
            let fig = figures::bifurcation_figure(results, &layout, sec);
            h.push_str(&img(&fig, &fig.title)?);
        }
        None => h.push_str(
            "<p class=\"note\">No bifurcation diagram: the run had output.poincare = false.</p>\n",
        ),
    }
    Ok(())
}

/// Each case's spectra and waveform (the first [`MAX_CASE_FIGURES`] ok
/// cases).
fn case_figures(
    h: &mut String,
    results: &Results,
    spectra: Option<&HashMap<usize, folder::CaseSpectrum>>,
    waveforms: Option<&folder::Waveforms>,
) -> Result<()> {
    h.push_str("<h2 id=\"case-figures\">Case figures</h2>\n");
    if spectra.is_none() {
        h.push_str("<p class=\"note\">No spectra: the run had output.spectra = false.</p>\n");
    }
    if results.len() > MAX_CASE_FIGURES {
        let _ = writeln!(
            h,
            "<p class=\"note\">Figures of the first {MAX_CASE_FIGURES} cases; use <code>raceway plot DIR --case ID</code> for the others.</p>"
        );
    }
    for row in (0..results.len()).filter(|&r| with_figures(results, r)) {
        let id = results.ids[row];
        let _ = writeln!(
            h,
            "<section class=\"case\" id=\"case-{id}\">\n<h3>case {id}: {}</h3>\n<p><a href=\"#cases-title\">back to the table</a></p>",
            esc(&results.describe(row))
        );
        if let Some(sp) = spectra.and_then(|m| m.get(&id)) {
            let fig = figures::spectrum_figure(results, row, sp, true);
            h.push_str(&img(&fig, &fig.title)?);
            let fig = figures::envelope_figure(results, row, sp, true);
            h.push_str(&img(&fig, &fig.title)?);
        }
        if let Some((t, a)) = waveforms.and_then(|m| m.get(&id)) {
            let fig = figures::waveform_figure(results, row, t, a);
            h.push_str(&img(&fig, &fig.title)?);
        }
        h.push_str("</section>\n");
    }
    Ok(())
}

/// Writes the report of `dir` to `out` (atomically); `out` must not be a
/// file raceway did not write ([`check_target`]).
pub fn write(dir: &Path, out: &Path) -> crate::error::Result<()> {
    check_target(dir, out)?;
    Ok(write_html(&html(dir)?, out)?)
}

/// The report's marker, first in its `<head>`: raceway wrote the file, of
/// run `run_id` (the folder's manifest's, or the calibration's).
pub(crate) fn run_meta(run_id: Option<&str>) -> String {
    format!(
        "<meta name=\"generator\" content=\"raceway {}\">\n<meta name=\"{}\" content=\"{}\">\n",
        crate::store::output::VERSION,
        ownership::REPORT_RUN_META,
        esc(run_id.unwrap_or("unknown"))
    )
}

/// Refuses to write the report of `dir` over `out` when `out` is a folder
/// or a file raceway did not write (one without the report's marker; in
/// the default place, `DIR/report.html`, a report of raceway before the
/// marker is known by its title).
pub fn check_target(dir: &Path, out: &Path) -> crate::error::Result<()> {
    let Ok(meta) = std::fs::metadata(out) else {
        return Ok(());
    };
    let refuse = |refusal| crate::error::Error::NotOwned {
        path: out.to_path_buf(),
        refusal,
    };
    if meta.is_dir() {
        return Err(refuse(NotOwned::NotAFile {
            example: out.join(ownership::REPORT_FILE),
        }));
    }
    let default_place = out == dir.join(ownership::REPORT_FILE);
    if !ownership::is_raceway_report(out, default_place) {
        return Err(refuse(NotOwned::NotRacewaysReport));
    }
    Ok(())
}

/// Writes `text` to `out` atomically.
pub fn write_html(text: &str, out: &Path) -> Result<()> {
    let parent = match out.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let name = out
        .file_name()
        .and_then(|n| n.to_str())
        .context("the report's file name")?;
    crate::store::output::write_durably(parent, name, |f| Ok(f.write_all(text.as_bytes())?))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_matches_rfc4648_vectors() {
        for (input, expect) in [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("fooba", "Zm9vYmE="),
            ("foobar", "Zm9vYmFy"),
        ] {
            assert_eq!(base64(input.as_bytes()), expect);
        }
    }

    #[test]
    fn html_is_escaped() {
        assert_eq!(esc("a<b & \"c\">"), "a&lt;b &amp; &quot;c&quot;&gt;");
    }
}
