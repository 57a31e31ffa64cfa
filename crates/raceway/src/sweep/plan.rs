//! `raceway plan`: the expanded cases of a sweep, without running them.

use serde_json::json;

use crate::sweep::keys::{KEYS, Value};
use crate::sweep::{Origin, Sweep};

/// The plan as JSON (for machines).
pub fn json(sweep: &Sweep) -> serde_json::Value {
    let parameters: serde_json::Map<String, serde_json::Value> = KEYS
        .iter()
        .enumerate()
        .map(|(i, k)| {
            let origin = match sweep.origin[i] {
                Origin::Default => "default",
                Origin::Fixed => "fixed",
                Origin::Axis => "axis",
                Origin::Sampled => "sampled",
            };
            let value = match sweep.origin[i] {
                Origin::Axis | Origin::Sampled => serde_json::Value::Null,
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
    let cases: Vec<serde_json::Value> = (0..sweep.case_count)
        .map(|id| {
            let values = sweep.case_values(id);
            let mut row = serde_json::Map::new();
            row.insert("case_id".into(), json!(id));
            for k in sweep.varying_keys() {
                row.insert(KEYS[k].name.into(), values[k].to_json());
            }
            serde_json::Value::Object(row)
        })
        .collect();
    json!({
        "name": sweep.name,
        "description": sweep.description,
        "sweep_file": sweep.file,
        "sweep_sha256": sweep.sha256,
        "case_count": sweep.case_count,
        "axes": axes,
        "sample": sweep.sample.as_ref().map(crate::sweep::sample::Sample::to_json),
        "parameters": parameters,
        "output": {
            "spectra": sweep.output.spectra,
            "spectra_max_hz": sweep.output.spectra_max_hz,
        },
        "cases": cases,
    })
}

fn unit_suffix(unit: &str) -> String {
    match unit {
        "" | "1" => String::new(),
        u => format!(" {u}"),
    }
}

/// The plan as text: header, parameters, and a table of the cases.
pub fn text(sweep: &Sweep) -> String {
    let mut out = String::new();
    out.push_str(&format!("sweep {} ({})\n", sweep.name, sweep.file));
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
        dims.push(format!("{} sample ({})", s.method.as_str(), s.n));
    }
    out.push_str(&format!(
        "{} case{}{}\n\nparameters:\n",
        sweep.case_count,
        if sweep.case_count == 1 { "" } else { "s" },
        if dims.is_empty() {
            String::new()
        } else {
            format!(" = {}", dims.join(" × "))
        }
    ));
    let width = KEYS.iter().map(|k| k.name.len()).max().unwrap_or(0);
    for (i, k) in KEYS.iter().enumerate() {
        let (value, origin) = match sweep.origin[i] {
            Origin::Axis => {
                let n = sweep
                    .axes
                    .iter()
                    .find(|a| a.key == i)
                    .map_or(0, |a| a.values.len());
                (
                    format!("{n} values"),
                    format!("axis, line {}", sweep.line_of(i).unwrap_or(0)),
                )
            }
            Origin::Fixed => (
                format!("{}{}", sweep.base[i], unit_suffix(k.unit)),
                format!("fixed, line {}", sweep.line_of(i).unwrap_or(0)),
            ),
            Origin::Default => (
                format!("{}{}", sweep.base[i], unit_suffix(k.unit)),
                "default".to_string(),
            ),
            Origin::Sampled => {
                let p = sweep
                    .sample
                    .as_ref()
                    .and_then(|s| s.params.iter().find(|p| p.key == i));
                (
                    p.map_or_else(String::new, |p| {
                        format!(
                            "{}..{}{}{}",
                            crate::sweep::keys::fmt_real(p.min),
                            crate::sweep::keys::fmt_real(p.max),
                            unit_suffix(k.unit),
                            if p.scale == crate::sweep::sample::Scale::Log {
                                " log"
                            } else {
                                ""
                            }
                        )
                    }),
                    format!("sampled, line {}", sweep.line_of(i).unwrap_or(0)),
                )
            }
        };
        out.push_str(&format!(
            "  {:width$}  {value:<16}  {origin:<16}  {}\n",
            k.name, k.doc
        ));
    }
    if let Some(s) = &sweep.sample {
        out.push_str(&format!(
            "sample: {}, n = {}{}{}\n",
            s.method.as_str(),
            s.n,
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
        ));
    }
    out.push_str(&format!(
        "output: cases.parquet{}, summary.json\n\n",
        if sweep.output.spectra {
            match sweep.output.spectra_max_hz {
                Some(max) => format!(", spectra.parquet (up to {max} Hz)"),
                None => ", spectra.parquet (all bins)".to_string(),
            }
        } else {
            String::new()
        }
    ));
    // The case table.
    let mut header = vec!["case_id".to_string()];
    let varying = sweep.varying_keys();
    header.extend(varying.iter().map(|&k| KEYS[k].name.to_string()));
    let rows: Vec<Vec<String>> = (0..sweep.case_count)
        .map(|id| {
            let values = sweep.case_values(id);
            let mut row = vec![id.to_string()];
            row.extend(varying.iter().map(|&k| values[k].to_string()));
            row
        })
        .collect();
    let widths: Vec<usize> = (0..header.len())
        .map(|c| {
            rows.iter()
                .map(|r| r[c].len())
                .chain([header[c].len()])
                .max()
                .unwrap_or(0)
        })
        .collect();
    let line = |cells: &[String]| -> String {
        let cells: Vec<String> = cells
            .iter()
            .zip(&widths)
            .map(|(c, w)| format!("{c:>w$}"))
            .collect();
        format!("{}\n", cells.join("  ").trim_end())
    };
    out.push_str(&line(&header));
    for row in &rows {
        out.push_str(&line(row));
    }
    out
}
