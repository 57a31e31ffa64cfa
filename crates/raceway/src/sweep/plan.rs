//! `raceway plan`: the expanded cases of a sweep, without running them.

use std::io::{self, Write};

use serde_json::json;

use crate::sweep::keys::{KEYS, Value};
use crate::sweep::{Origin, OutputSettings, Sweep};

/// How much memory running the plan would take, as the runner estimates it
/// (`raceway::run::memory`), shown with the plan.
#[derive(Clone, Debug)]
pub struct PlanMemory {
    /// Threads the estimate is for.
    pub threads: usize,
    /// The estimated peak, bytes.
    pub peak_bytes: u64,
    /// One worker's buffers for the largest case, bytes.
    pub workspace_bytes: u64,
    /// The run's default memory limit, bytes (None: unknown).
    pub limit_bytes: Option<u64>,
    /// The estimated CPU time of the run, s (`raceway::run::time`).
    pub cpu_s: f64,
    /// The estimated wall time on `threads` threads, s.
    pub wall_s: f64,
    /// The time estimate in words, with "(an estimate)".
    pub time_text: String,
    /// The bound `raceway run` holds the wall time to without
    /// `--allow-long`, in words, when the estimate is above it.
    pub time_bound_exceeded: Option<String>,
}

/// The plan as JSON (for machines), streamed: the header, then one line
/// per case, so that memory stays flat however many cases there are.
pub fn write_json(sweep: &Sweep, memory: &PlanMemory, out: &mut dyn Write) -> io::Result<()> {
    let parameters: serde_json::Map<String, serde_json::Value> = KEYS
        .iter()
        .enumerate()
        .map(|(i, k)| {
            let origin = match sweep.origin[i] {
                Origin::Default => "default",
                Origin::Fixed => "fixed",
                Origin::Axis => "axis",
                Origin::Sampled => "sampled",
                Origin::Cases => "cases",
            };
            let value = match sweep.origin[i] {
                Origin::Axis | Origin::Sampled | Origin::Cases => serde_json::Value::Null,
                _ => sweep.base[i].to_json(),
            };
            (
                k.name.to_string(),
                json!({ "value": value, "unit": k.unit, "origin": origin }),
            )
        })
        .collect();
    let axes: Vec<serde_json::Value> = sweep
        .axes
        .iter()
        .map(|a| {
            json!({
                "key": KEYS[a.key].name,
                "unit": KEYS[a.key].unit,
                "values": a.values.iter().map(Value::to_json).collect::<Vec<_>>(),
            })
        })
        .collect();
    let header = json!({
        "name": sweep.name,
        "description": sweep.description,
        "sweep_file": sweep.file,
        "sweep_sha256": sweep.sha256,
        "case_count": sweep.case_count,
        "axes": axes,
        "sample": sweep.sample.as_ref().map(crate::sweep::sample::Sample::to_json),
        "case_table": sweep.cases().map(|t| json!({
            "source": t.source(),
            "rows": t.rows(),
            "columns": t.columns().iter().map(|&k| KEYS[k].name).collect::<Vec<_>>(),
        })),
        "parameters": parameters,
        "output": {
            "spectra": sweep.output.spectra,
            "spectra_max_hz": sweep.output.spectra_max_hz,
            "waveforms": sweep.output.waveforms,
            "poincare": sweep.output.poincare,
        },
        "memory": {
            "threads": memory.threads,
            "peak_bytes_estimate": memory.peak_bytes,
            "workspace_bytes_per_thread": memory.workspace_bytes,
            "limit_bytes": memory.limit_bytes,
        },
        "time": {
            "threads": memory.threads,
            "cpu_s_estimate": memory.cpu_s,
            "wall_s_estimate": memory.wall_s,
            "needs_allow_long": memory.time_bound_exceeded.is_some(),
        },
        "inert_depths": crate::sweep::inert::inert_depths_json(sweep),
    });
    let header = serde_json::to_string_pretty(&header).map_err(io::Error::other)?;
    // The header without its closing brace, then "cases" last.
    let open = header
        .trim_end()
        .strip_suffix('}')
        .unwrap_or(&header)
        .trim_end();
    write!(out, "{open},\n  \"cases\": [")?;
    let varying = sweep.varying_keys();
    let names: Vec<String> = varying
        .iter()
        .map(|&k| serde_json::to_string(KEYS[k].name).map_err(io::Error::other))
        .collect::<io::Result<_>>()?;
    for id in 0..sweep.case_count {
        let values = sweep.case_values(id);
        write!(
            out,
            "{}\n    {{\"case_id\": {id}",
            if id == 0 { "" } else { "," }
        )?;
        for (name, &k) in names.iter().zip(&varying) {
            write!(out, ", {name}: {}", values[k].to_json())?;
        }
        out.write_all(b"}")?;
    }
    if sweep.case_count > 0 {
        out.write_all(b"\n  ")?;
    }
    out.write_all(b"]\n}\n")
}

fn unit_suffix(unit: &str) -> String {
    match unit {
        "" | "1" => String::new(),
        u => format!(" {u}"),
    }
}

/// The plan as text, streamed: header, parameters, and a table of the
/// cases, one line each (the column widths come from the axes' values and
/// the sample's points, so no row is held).
pub fn write_text(sweep: &Sweep, memory: &PlanMemory, w: &mut dyn Write) -> io::Result<()> {
    let mut out = header_text(sweep);
    out.push_str("\nparameters:\n");
    for i in 0..KEYS.len() {
        out.push_str(&parameter_line(sweep, i));
    }
    if let Some(s) = &sweep.sample {
        out.push_str(&sample_line(sweep, s));
    }
    out.push_str(&output_line(&sweep.output));
    out.push_str(&memory_line(memory));
    // Under the memory line's blank line: the time, then a blank line.
    out.pop();
    out.push_str(&time_line(memory));
    let table = CaseTable::new(sweep);
    out.push_str(&table.line(&table.header));
    w.write_all(out.as_bytes())?;
    table.write_rows(sweep, w)
}

/// "sweep NAME (FILE)", the description, the sha256 and the case count
/// with its factors.
fn header_text(sweep: &Sweep) -> String {
    let mut out = format!("sweep {} ({})\n", sweep.name, sweep.file);
    if !sweep.description.is_empty() {
        out.push_str(&format!("  {}\n", sweep.description));
    }
    out.push_str(&format!("  sha256 {}\n", sweep.sha256));
    let mut dims: Vec<String> = sweep
        .axes
        .iter()
        .map(|a| format!("{} ({})", KEYS[a.key].name, a.values.len()))
        .collect();
    if let Some(s) = &sweep.sample {
        dims.push(s.describe());
    }
    if let Some(t) = sweep.cases() {
        dims.push(format!("{} ({} rows)", t.source(), t.rows()));
    }
    out.push_str(&format!(
        "{} case{}{}\n",
        sweep.case_count,
        if sweep.case_count == 1 { "" } else { "s" },
        if dims.is_empty() {
            String::new()
        } else {
            format!(" = {}", dims.join(" × "))
        }
    ));
    out
}

/// Key `i`'s line of the parameter list: its name, value (or its axis'
/// length, or its sampled range), where it comes from, and what it is.
fn parameter_line(sweep: &Sweep, i: usize) -> String {
    let k = &KEYS[i];
    let width = KEYS.iter().map(|k| k.name.len()).max().unwrap_or(0);
    let line = || sweep.line_of(i).unwrap_or(0);
    let (value, origin) = match sweep.origin[i] {
        Origin::Axis => {
            let n = sweep
                .axes
                .iter()
                .find(|a| a.key == i)
                .map_or(0, |a| a.values.len());
            (format!("{n} values"), format!("axis, line {}", line()))
        }
        Origin::Fixed => (
            format!("{}{}", sweep.base[i], unit_suffix(k.unit)),
            format!("fixed, line {}", line()),
        ),
        Origin::Default => (
            format!("{}{}", sweep.base[i], unit_suffix(k.unit)),
            "default".to_string(),
        ),
        Origin::Sampled => (sampled_range(sweep, i), format!("sampled, line {}", line())),
        Origin::Cases => (
            format!("{} rows", sweep.cases().map_or(0, |t| t.rows())),
            match sweep.line_of(i) {
                Some(l) => format!("[cases], line {l}"),
                None => "[cases]".to_string(),
            },
        ),
    };
    format!(
        "  {:width$}  {value:<16}  {origin:<16}  {}\n",
        k.name, k.doc
    )
}

/// "300..1200 rpm log": the range of sampled key `i`.
fn sampled_range(sweep: &Sweep, i: usize) -> String {
    let p = sweep
        .sample
        .as_ref()
        .and_then(|s| s.params.iter().find(|p| p.key == i));
    p.map_or_else(String::new, |p| {
        format!(
            "{}..{}{}{}",
            crate::sweep::keys::fmt_real(p.min),
            crate::sweep::keys::fmt_real(p.max),
            unit_suffix(KEYS[i].unit),
            if p.scale == crate::sweep::sample::Scale::Log {
                " log"
            } else {
                ""
            }
        )
    })
}

/// "sample: sobol, n = 16, seed = 1 (for each of the grid's 4 points)".
fn sample_line(sweep: &Sweep, s: &crate::sweep::sample::Sample) -> String {
    format!(
        "sample: {}, n = {}{}{}\n",
        s.method.as_str(),
        match &s.design {
            crate::sweep::sample::Design::Points => s.n.to_string(),
            _ => format!("{} ({})", s.n_file, s.describe()),
        },
        match s.seed {
            Some(seed) => format!(", seed = {seed}"),
            None => String::new(),
        },
        if sweep.axes.is_empty() {
            String::new()
        } else {
            format!(
                " (for each of the grid's {} points)",
                sweep.case_count / s.n.max(1)
            )
        }
    )
}

/// "output: cases.parquet, spectra.parquet (all bins), summary.json".
fn output_line(output: &OutputSettings) -> String {
    format!(
        "output: cases.parquet{}{}{}, summary.json\n",
        if output.spectra {
            match output.spectra_max_hz {
                Some(max) => format!(", spectra.parquet (up to {max} Hz)"),
                None => ", spectra.parquet (all bins)".to_string(),
            }
        } else {
            String::new()
        },
        if output.waveforms {
            ", waveforms.parquet"
        } else {
            ""
        },
        if output.poincare {
            ", poincare.parquet"
        } else {
            ""
        }
    )
}

/// "time: about 1.1 s of CPU, ...", and a blank line.
fn time_line(memory: &PlanMemory) -> String {
    format!(
        "time: {}{}\n\n",
        memory.time_text,
        match &memory.time_bound_exceeded {
            Some(bound) => format!(
                "; above the bound of {bound}: `raceway run` refuses it without --allow-long"
            ),
            None => String::new(),
        }
    )
}

/// The table of cases: `case_id` and the varying keys, each column as wide
/// as its widest value (found from the axes and the sample, not the rows).
struct CaseTable {
    varying: Vec<usize>,
    header: Vec<String>,
    widths: Vec<usize>,
}

impl CaseTable {
    fn new(sweep: &Sweep) -> CaseTable {
        let varying = sweep.varying_keys();
        let mut header = vec!["case_id".to_string()];
        header.extend(varying.iter().map(|&k| KEYS[k].name.to_string()));
        let mut widths: Vec<usize> = header.iter().map(String::len).collect();
        widths[0] = widths[0].max(sweep.case_count.saturating_sub(1).to_string().len());
        let blank = Value::Absent.to_string().len();
        for (c, &k) in varying.iter().enumerate() {
            let widest = widest_value(sweep, k);
            widths[c + 1] = widths[c + 1].max(widest.unwrap_or(0)).max(blank);
        }
        CaseTable {
            varying,
            header,
            widths,
        }
    }

    /// One line of the table: the cells right-aligned.
    fn line(&self, cells: &[String]) -> String {
        let cells: Vec<String> = cells
            .iter()
            .zip(&self.widths)
            .map(|(c, w)| format!("{c:>w$}"))
            .collect();
        format!("{}\n", cells.join("  ").trim_end())
    }

    /// Every case's line, one at a time.
    fn write_rows(&self, sweep: &Sweep, w: &mut dyn Write) -> io::Result<()> {
        let mut row = Vec::with_capacity(self.header.len());
        for id in 0..sweep.case_count {
            let values = sweep.case_values(id);
            row.clear();
            row.push(id.to_string());
            row.extend(self.varying.iter().map(|&k| values[k].to_string()));
            w.write_all(self.line(&row).as_bytes())?;
        }
        Ok(())
    }
}

/// The width of varying key `k`'s widest value: over its axis' values, or
/// its sampled points, or its `[cases]` column.
fn widest_value(sweep: &Sweep, k: usize) -> Option<usize> {
    if let Some(axis) = sweep.axes.iter().find(|a| a.key == k) {
        axis.values.iter().map(|v| v.to_string().len()).max()
    } else if let Some((j, s)) = sweep
        .sample
        .as_ref()
        .and_then(|s| s.params.iter().position(|p| p.key == k).map(|j| (j, s)))
    {
        (0..s.n)
            .map(|point| Value::Real(s.value(point, j)).to_string().len())
            .max()
    } else if let Some((c, t)) = sweep.cases().and_then(|t| t.column_of(k).map(|c| (c, t))) {
        (0..t.rows()).map(|r| t.value(r, c).to_string().len()).max()
    } else {
        None
    }
}

/// "memory: about 410 MiB on 2 threads (limit 18 GiB)".
fn memory_line(m: &PlanMemory) -> String {
    let fmt = crate::text::fmt_bytes;
    format!(
        "memory: about {} at the peak on {} thread{} ({} per thread for the largest case){}\n\n",
        fmt(m.peak_bytes),
        m.threads,
        if m.threads == 1 { "" } else { "s" },
        fmt(m.workspace_bytes),
        match m.limit_bytes {
            Some(l) if m.peak_bytes > l => format!(
                "; above the default limit {}: `raceway run` refuses it without --max-memory",
                fmt(l)
            ),
            Some(l) => format!(", within the default limit {}", fmt(l)),
            None => String::new(),
        }
    )
}

/// Cases [`unresolved_lines_note`] looks at (the first ones).
const LINE_NOTE_CASES: usize = 4096;

/// A note when some of the first cases' records are too short to resolve a
/// characteristic line (no spectrum bin within ±2 % of it, MODEL.md §7):
/// those line features are the nearest bin's, not the line's (MODEL.md
/// §7's fallback), and the note says which, in which case, and the
/// record_s that resolves them. None when every line is resolved.
pub fn unresolved_lines_note(sweep: &Sweep) -> Option<String> {
    use raceway_core::signal::features::{LINE_BAND_RELATIVE, unresolved_lines};
    use raceway_core::signal::spectrum::record_s_resolving;
    let looked = sweep.case_count.min(LINE_NOTE_CASES);
    // The first case with unresolved lines: its id, record_s and lines.
    type First = (usize, f64, Vec<(&'static str, f64)>);
    let mut first: Option<First> = None;
    let mut cases = 0usize;
    for id in 0..looked {
        let Ok(case) = sweep.case(id) else { continue };
        let n = case.config.record_len();
        let fs = case.config.sample_rate_hz;
        let lines = unresolved_lines(n, fs, case.params.kinematics());
        if lines.is_empty() {
            continue;
        }
        cases += 1;
        if first.is_none() {
            first = Some((id, n as f64 / fs, lines));
        }
    }
    let (id, record_s, lines) = first?;
    let others = match (cases - 1, looked < sweep.case_count) {
        (0, _) => String::new(),
        (k, false) => format!(" and {}", crate::text::count(k, "other", "others")),
        (k, true) => format!(" and {k} others of the first {looked}"),
    };
    let needed_s = lines
        .iter()
        .map(|&(_, f)| record_s_resolving(f, LINE_BAND_RELATIVE))
        .fold(0.0f64, f64::max);
    Some(format!(
        "note: in case {id}{others} the spectrum's bins ({} Hz apart, record_s = {} s) are \
         coarser than the ±{} % band of {}: these lines' features are the nearest bin's \
         (MODEL.md §7), not the line's; record_s >= {} s resolves them",
        crate::sweep::keys::fmt_real(1.0 / record_s),
        crate::sweep::keys::fmt_real(record_s),
        100.0 * LINE_BAND_RELATIVE,
        lines
            .iter()
            .map(|(name, f)| format!("{name} ({} Hz)", crate::sweep::keys::fmt_real(round3(*f))))
            .collect::<Vec<_>>()
            .join(", "),
        crate::sweep::keys::fmt_real(round3_up(needed_s)),
    ))
}

/// `x` > 0 to 4 significant digits (for a note, not a value).
fn round3(x: f64) -> f64 {
    let scale = 10f64.powf(3.0 - x.log10().floor());
    (x * scale).round() / scale
}

/// `x` > 0 rounded up to 4 significant digits.
fn round3_up(x: f64) -> f64 {
    let scale = 10f64.powf(3.0 - x.log10().floor());
    (x * scale).ceil() / scale
}
