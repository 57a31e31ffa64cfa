//! `raceway diff BASELINE NEW`: compare two results folders for regression.
//!
//! Cases are matched by their parameters (every key column of
//! `cases.parquet`, exactly), not by `case_id`, so a reordered or extended
//! grid still lines up. For each matched pair, `status` and `error` must be
//! equal exactly, and every feature and solver statistic must agree within
//! `|a - b| <= atol + rtol * max(|a|, |b|)` (NaN equals NaN, nulls equal
//! nulls, infinities equal themselves). `wall_s` and `case_id` are not
//! compared. Exit 0: within tolerance; 1: something moved, appeared or
//! vanished; 2: the inputs cannot be compared.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Result, bail};
use raceway_core::FEATURE_COLUMNS;
use serde_json::json;

use crate::store::results::{self, Col};
use crate::sweep::keys::KEYS;

/// Default relative tolerance.
pub const DEFAULT_RTOL: f64 = 1e-9;
/// Default absolute tolerance.
pub const DEFAULT_ATOL: f64 = 1e-12;

/// Columns compared numerically: the features, then the solver statistics.
pub fn compared_columns() -> Vec<&'static str> {
    FEATURE_COLUMNS
        .iter()
        .map(|(n, _)| *n)
        .chain(["steps", "rejected_steps", "rhs_evals"])
        .collect()
}

/// Tolerances of one diff.
#[derive(Clone, Debug)]
pub struct Tolerances {
    /// Relative tolerance of every column not in `per_column`.
    pub rtol: f64,
    /// Absolute tolerance.
    pub atol: f64,
    /// Column name to relative tolerance.
    pub per_column: BTreeMap<String, f64>,
}

impl Tolerances {
    /// Parses the `--column COL=RTOL` options.
    pub fn new(rtol: f64, atol: f64, columns: &[String]) -> Result<Tolerances> {
        for (what, x) in [("--rtol", rtol), ("--atol", atol)] {
            if !(x >= 0.0 && x.is_finite()) {
                bail!("{what} must be a finite number >= 0, got {x}");
            }
        }
        let known = compared_columns();
        let mut per_column = BTreeMap::new();
        for c in columns {
            let Some((name, tol)) = c.split_once('=') else {
                bail!("--column {c}: expected COL=RTOL, e.g. kurtosis=1e-6");
            };
            if !known.contains(&name) {
                let hint = crate::text::closest(name, known.iter().copied())
                    .map(|s| format!("; did you mean `{s}`?"))
                    .unwrap_or_default();
                bail!("--column {c}: `{name}` is not a compared column{hint}");
            }
            let tol: f64 = tol
                .parse()
                .ok()
                .filter(|x: &f64| *x >= 0.0 && x.is_finite())
                .ok_or_else(|| {
                    anyhow::anyhow!("--column {c}: the tolerance must be a number >= 0")
                })?;
            per_column.insert(name.to_string(), tol);
        }
        Ok(Tolerances {
            rtol,
            atol,
            per_column,
        })
    }

    fn rtol_of(&self, column: &str) -> f64 {
        self.per_column.get(column).copied().unwrap_or(self.rtol)
    }
}

/// Whether two optional numbers agree.
pub fn close(a: Option<f64>, b: Option<f64>, rtol: f64, atol: f64) -> bool {
    match (a, b) {
        (None, None) => true,
        (Some(a), Some(b)) => {
            if a.is_nan() || b.is_nan() {
                return a.is_nan() && b.is_nan();
            }
            if a == b {
                return true;
            }
            if a.is_infinite() || b.is_infinite() {
                return false;
            }
            (a - b).abs() <= atol + rtol * a.abs().max(b.abs())
        }
        _ => false,
    }
}

/// One value that moved.
#[derive(Clone, Debug)]
pub struct Moved {
    /// The case, by its varying parameters.
    pub case: String,
    /// Column.
    pub column: String,
    /// Baseline value as text.
    pub baseline: String,
    /// New value as text.
    pub new: String,
    /// |new - baseline| (numbers only).
    pub abs: Option<f64>,
    /// abs / max(|baseline|, |new|).
    pub rel: Option<f64>,
    /// The relative tolerance applied (None for exact columns).
    pub rtol: Option<f64>,
}

/// The result of a diff.
#[derive(Clone, Debug)]
pub struct DiffReport {
    /// Baseline cases file.
    pub baseline: PathBuf,
    /// New cases file.
    pub new: PathBuf,
    /// Rows in each.
    pub baseline_cases: usize,
    /// Rows in new.
    pub new_cases: usize,
    /// Matched cases.
    pub matched: usize,
    /// Values out of tolerance.
    pub moved: Vec<Moved>,
    /// Cases only in new.
    pub appeared: Vec<String>,
    /// Cases only in the baseline.
    pub vanished: Vec<String>,
    /// The tolerances.
    pub tol: Tolerances,
}

impl DiffReport {
    /// True when nothing moved, appeared or vanished.
    pub fn same(&self) -> bool {
        self.moved.is_empty() && self.appeared.is_empty() && self.vanished.is_empty()
    }
}

struct Side {
    path: PathBuf,
    rows: usize,
    params: Vec<Col>,
    status: Col,
    error: Col,
    values: Vec<Col>,
}

fn side(path: &Path) -> Result<Side> {
    if path.is_dir() {
        crate::store::manifest::Manifest::require_complete(path)?;
    }
    let path = results::cases_path(path);
    let cases = results::read_cases(&path)?;
    let batch = &cases.file.batch;
    let get = |name: &str| {
        results::column(batch, name)
            .ok_or_else(|| anyhow::anyhow!("{}: column `{name}` unreadable", path.display()))
    };
    Ok(Side {
        rows: batch.num_rows(),
        params: KEYS.iter().map(|k| get(k.name)).collect::<Result<_>>()?,
        status: get("status")?,
        error: get("error")?,
        values: compared_columns()
            .iter()
            .map(|c| get(c))
            .collect::<Result<_>>()?,
        path,
    })
}

/// Parameter key of each row: the exact text of every parameter, plus an
/// occurrence number so that repeated parameter sets pair up in order.
fn row_keys(s: &Side) -> Vec<String> {
    let mut seen: BTreeMap<String, usize> = BTreeMap::new();
    (0..s.rows)
        .map(|i| {
            let base: Vec<String> = s.params.iter().map(|c| c.text(i)).collect();
            let base = base.join("\u{1f}");
            let n = seen.entry(base.clone()).or_insert(0);
            *n += 1;
            format!("{base}\u{1f}#{n}")
        })
        .collect()
}

/// Compares two results folders (or cases.parquet files).
pub fn diff(baseline: &Path, new: &Path, tol: Tolerances) -> Result<DiffReport> {
    let a = side(baseline)?;
    let b = side(new)?;
    let ka = row_keys(&a);
    let kb = row_keys(&b);
    // Parameters that vary over both tables describe a case.
    let varying: Vec<usize> = (0..KEYS.len())
        .filter(|&k| {
            let mut vals = (0..a.rows)
                .map(|i| a.params[k].text(i))
                .chain((0..b.rows).map(|i| b.params[k].text(i)));
            let first = vals.next();
            vals.any(|v| Some(&v) != first.as_ref())
        })
        .collect();
    let describe = |s: &Side, i: usize| -> String {
        if varying.is_empty() {
            return format!("case {i}");
        }
        varying
            .iter()
            .map(|&k| format!("{}={}", KEYS[k].name, s.params[k].text(i)))
            .collect::<Vec<_>>()
            .join(" ")
    };
    let index_b: BTreeMap<&str, usize> = kb
        .iter()
        .enumerate()
        .map(|(i, k)| (k.as_str(), i))
        .collect();
    let index_a: BTreeMap<&str, usize> = ka
        .iter()
        .enumerate()
        .map(|(i, k)| (k.as_str(), i))
        .collect();
    let columns = compared_columns();
    let mut moved = Vec::new();
    let mut matched = 0;
    let mut vanished = Vec::new();
    for (i, k) in ka.iter().enumerate() {
        let Some(&j) = index_b.get(k.as_str()) else {
            vanished.push(describe(&a, i));
            continue;
        };
        matched += 1;
        let case = describe(&a, i);
        for (name, ca, cb) in [
            ("status", &a.status, &b.status),
            ("error", &a.error, &b.error),
        ] {
            if ca.text(i) != cb.text(j) {
                moved.push(Moved {
                    case: case.clone(),
                    column: name.into(),
                    baseline: ca.text(i),
                    new: cb.text(j),
                    abs: None,
                    rel: None,
                    rtol: None,
                });
            }
        }
        for (c, name) in columns.iter().enumerate() {
            let (x, y) = (a.values[c].number(i), b.values[c].number(j));
            let rtol = tol.rtol_of(name);
            if !close(x, y, rtol, tol.atol) {
                let (abs, rel) = match (x, y) {
                    (Some(x), Some(y)) => {
                        let d = (y - x).abs();
                        (Some(d), Some(d / x.abs().max(y.abs())))
                    }
                    _ => (None, None),
                };
                moved.push(Moved {
                    case: case.clone(),
                    column: name.to_string(),
                    baseline: a.values[c].text(i),
                    new: b.values[c].text(j),
                    abs,
                    rel,
                    rtol: Some(rtol),
                });
            }
        }
    }
    let appeared = kb
        .iter()
        .enumerate()
        .filter(|(_, k)| !index_a.contains_key(k.as_str()))
        .map(|(j, _)| describe(&b, j))
        .collect();
    Ok(DiffReport {
        baseline: a.path,
        new: b.path,
        baseline_cases: a.rows,
        new_cases: b.rows,
        matched,
        moved,
        appeared,
        vanished,
        tol,
    })
}

fn num(x: Option<f64>) -> String {
    x.map_or("-".into(), |x| format!("{x:.3e}"))
}

/// The report as a readable table.
pub fn text(r: &DiffReport) -> String {
    let mut s = format!(
        "raceway diff: baseline {} ({}) vs new {} ({}): {} matched by parameters\n\
         tolerance: |a-b| <= atol + rtol*max(|a|,|b|), rtol {:e}, atol {:e}",
        r.baseline.display(),
        crate::text::count(r.baseline_cases, "case", "cases"),
        r.new.display(),
        crate::text::count(r.new_cases, "case", "cases"),
        r.matched,
        r.tol.rtol,
        r.tol.atol
    );
    for (c, t) in &r.tol.per_column {
        s.push_str(&format!(", {c} rtol {t:e}"));
    }
    s.push('\n');
    if !r.moved.is_empty() {
        let header = [
            "case", "column", "baseline", "new", "abs diff", "rel diff", "rtol",
        ];
        let rows: Vec<[String; 7]> = r
            .moved
            .iter()
            .map(|m| {
                [
                    m.case.clone(),
                    m.column.clone(),
                    m.baseline.clone(),
                    m.new.clone(),
                    num(m.abs),
                    num(m.rel),
                    m.rtol.map_or("exact".into(), |t| format!("{t:e}")),
                ]
            })
            .collect();
        let mut width = header.map(str::len);
        for row in &rows {
            for (w, cell) in width.iter_mut().zip(row) {
                *w = (*w).max(cell.chars().count());
            }
        }
        s.push_str(&format!(
            "\n{} value(s) moved beyond tolerance:\n",
            r.moved.len()
        ));
        let line = |cells: &[String]| {
            let mut l = String::from(" ");
            for (w, c) in width.iter().zip(cells) {
                l.push_str(&format!(" {c:<w$}"));
            }
            l.trim_end().to_string() + "\n"
        };
        s.push_str(&line(&header.map(String::from)));
        for row in &rows {
            s.push_str(&line(row));
        }
    }
    for (what, list) in [
        ("appeared (only in new)", &r.appeared),
        ("vanished (only in baseline)", &r.vanished),
    ] {
        if !list.is_empty() {
            s.push_str(&format!("\n{} case(s) {what}:\n", list.len()));
            for c in list {
                s.push_str(&format!("  {c}\n"));
            }
        }
    }
    s.push_str(if r.same() {
        "\nresult: same within tolerance\n"
    } else {
        "\nresult: DIFFERENT\n"
    });
    s
}

/// The report as JSON.
pub fn json(r: &DiffReport) -> serde_json::Value {
    let moved: Vec<serde_json::Value> = r
        .moved
        .iter()
        .map(|m| {
            json!({
                "case": m.case, "column": m.column, "baseline": m.baseline, "new": m.new,
                "abs_diff": m.abs, "rel_diff": m.rel, "rtol": m.rtol,
            })
        })
        .collect();
    json!({
        "baseline": r.baseline.display().to_string(),
        "new": r.new.display().to_string(),
        "baseline_cases": r.baseline_cases,
        "new_cases": r.new_cases,
        "matched": r.matched,
        "rtol": r.tol.rtol,
        "atol": r.tol.atol,
        "column_rtol": r.tol.per_column,
        "same": r.same(),
        "moved": moved,
        "appeared": r.appeared,
        "vanished": r.vanished,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closeness_rules() {
        assert!(close(Some(f64::NAN), Some(f64::NAN), 0.0, 0.0));
        assert!(!close(Some(f64::NAN), Some(1.0), 1.0, 1.0));
        assert!(close(None, None, 0.0, 0.0));
        assert!(!close(None, Some(0.0), 1.0, 1.0));
        assert!(close(Some(f64::INFINITY), Some(f64::INFINITY), 0.0, 0.0));
        assert!(!close(
            Some(f64::INFINITY),
            Some(f64::NEG_INFINITY),
            1.0,
            1.0
        ));
        assert!(close(Some(1.0), Some(1.0 + 1e-10), 1e-9, 0.0));
        assert!(!close(Some(1.0), Some(1.0 + 1e-8), 1e-9, 0.0));
        assert!(close(Some(0.0), Some(1e-13), 0.0, 1e-12));
    }

    #[test]
    fn column_options_are_checked() {
        let t = Tolerances::new(1e-9, 0.0, &["kurtosis=1e-3".into()]).unwrap();
        assert_eq!(t.rtol_of("kurtosis"), 1e-3);
        assert_eq!(t.rtol_of("rms_ms2"), 1e-9);
        let e = Tolerances::new(1e-9, 0.0, &["kurtosys=1".into()]).unwrap_err();
        assert!(e.to_string().contains("did you mean `kurtosis`"), "{e}");
        assert!(Tolerances::new(1e-9, 0.0, &["kurtosis".into()]).is_err());
        assert!(Tolerances::new(1e-9, 0.0, &["kurtosis=-1".into()]).is_err());
        assert!(Tolerances::new(-1.0, 0.0, &[]).is_err());
    }
}
