//! `raceway diff BASELINE NEW`: compare two results folders for regression.
//!
//! Cases are matched by their parameters (every key column of
//! `cases.parquet`, exactly, except the keys given to `--ignore`), not by
//! `case_id`, so a reordered or extended grid still lines up, and two runs
//! that differ in one setting (`--ignore step_s`) pair case by case, the
//! ignored keys' values shown side by side. For each matched pair, `status`
//! and `error` must be equal exactly, and every feature and solver statistic
//! must agree within `|a - b| <= atol + rtol * max(|a|, |b|)` (NaN equals NaN
//! and a missing value, since pandas writes NaN as null; nulls equal nulls;
//! infinities equal themselves). `wall_s` and `case_id` are not compared.
//! Exit 0: within tolerance; 1: something moved, appeared or vanished; 2:
//! the inputs cannot be compared.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use raceway_core::FEATURE_COLUMNS;
use serde_json::json;

use crate::error::{Error, Result};
use crate::store::results::{self, Col};
use crate::sweep::keys::KEYS;

/// `return Err(`[`Error::InvalidArgument`]`)` of the option `arg`, the message `format!`ted.
macro_rules! invalid {
    ($arg:expr; $($fmt:tt)*) => {
        return Err(Error::invalid_argument($arg, format!($($fmt)*)))
    };
}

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
                invalid!(what; "{what} must be a finite number >= 0, got {x}");
            }
        }
        let known = compared_columns();
        let mut per_column = BTreeMap::new();
        for c in columns {
            let Some((name, tol)) = c.split_once('=') else {
                invalid!("--column"; "--column {c}: expected COL=RTOL, e.g. kurtosis=1e-6");
            };
            if !known.contains(&name) {
                let hint = crate::text::closest(name, known.iter().copied())
                    .map(|s| format!("; did you mean `{s}`?"))
                    .unwrap_or_default();
                invalid!("--column"; "--column {c}: `{name}` is not a compared column{hint}");
            }
            let Some(tol) = tol
                .parse()
                .ok()
                .filter(|x: &f64| *x >= 0.0 && x.is_finite())
            else {
                invalid!("--column"; "--column {c}: the tolerance must be a number >= 0");
            };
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

/// The keys given to `--ignore`, as indices into [`KEYS`]: each must be a
/// parameter (a sweep key), named once.
pub fn ignored_keys(names: &[String]) -> Result<Vec<usize>> {
    let mut out = Vec::new();
    for name in names {
        let Some(k) = KEYS.iter().position(|k| k.name == name.as_str()) else {
            let hint = if compared_columns().contains(&name.as_str()) {
                format!("; it is a compared column: loosen its tolerance with --column {name}=RTOL")
            } else {
                crate::text::closest(name, KEYS.iter().map(|k| k.name))
                    .map(|s| format!("; did you mean `{s}`?"))
                    .unwrap_or_default()
            };
            invalid!(
                "--ignore";
                "--ignore {name}: `{name}` is not a parameter (a sweep key such as step_s or speed_rpm){hint}"
            );
        };
        if out.contains(&k) {
            invalid!("--ignore"; "--ignore {name}: given twice");
        }
        out.push(k);
    }
    Ok(out)
}

/// Whether two optional numbers agree (a missing value equals NaN: pandas
/// writes NaN as null).
pub fn close(a: Option<f64>, b: Option<f64>, rtol: f64, atol: f64) -> bool {
    match (a, b) {
        (None, None) => true,
        (None, Some(x)) | (Some(x), None) => x.is_nan(),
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
    /// The ignored keys' values of the pair: (key, baseline, new).
    pub ignored: Vec<(String, String, String)>,
}

/// The values an ignored key takes on each side.
#[derive(Clone, Debug)]
pub struct Ignored {
    /// The key.
    pub key: String,
    /// Its unit.
    pub unit: String,
    /// Its distinct values in the baseline, as text, first-seen order.
    pub baseline: Vec<String>,
    /// Its distinct values in new.
    pub new: Vec<String>,
}

/// One column that moved, over all matched cases.
#[derive(Clone, Debug)]
pub struct ColumnMoved {
    /// The column.
    pub column: String,
    /// How many matched cases it moved in.
    pub cases: usize,
    /// Its largest relative change (None when only nulls or words moved).
    pub max_rel: Option<f64>,
    /// The case of that change.
    pub max_rel_case: String,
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
    /// Keys left out of the matching, with their values.
    pub ignored: Vec<Ignored>,
    /// Rows that share their matching parameters with another row of the
    /// same side (once ignored keys are set aside), paired in case order.
    pub ambiguous: usize,
}

impl DiffReport {
    /// True when nothing moved, appeared or vanished.
    pub fn same(&self) -> bool {
        self.moved.is_empty() && self.appeared.is_empty() && self.vanished.is_empty()
    }

    /// Each column that moved, with its largest relative change, in the
    /// order of the compared columns.
    pub fn columns_moved(&self) -> Vec<ColumnMoved> {
        let mut out: Vec<ColumnMoved> = Vec::new();
        for m in &self.moved {
            let c = match out.iter_mut().find(|c| c.column == m.column) {
                Some(c) => c,
                None => {
                    out.push(ColumnMoved {
                        column: m.column.clone(),
                        cases: 0,
                        max_rel: None,
                        max_rel_case: m.case.clone(),
                    });
                    out.last_mut().expect("just pushed")
                }
            };
            c.cases += 1;
            if let Some(r) = m.rel
                && c.max_rel.is_none_or(|x| r > x)
            {
                c.max_rel = Some(r);
                c.max_rel_case = m.case.clone();
            }
        }
        out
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
        crate::store::integrity::check_folder(path)?;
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
        params: KEYS
            .iter()
            .map(|k| get(k.name))
            .collect::<anyhow::Result<_>>()?,
        status: get("status")?,
        error: get("error")?,
        values: compared_columns()
            .iter()
            .map(|c| get(c))
            .collect::<anyhow::Result<_>>()?,
        path,
    })
}

/// Parameter key of each row: the exact text of every parameter not in
/// `ignore`, plus an occurrence number so that repeated parameter sets pair
/// up in order; and how many rows repeat an earlier row's parameters.
fn row_keys(s: &Side, ignore: &[usize]) -> (Vec<String>, usize) {
    let mut seen: BTreeMap<String, usize> = BTreeMap::new();
    let mut repeats = 0;
    let keys = (0..s.rows)
        .map(|i| {
            let base: Vec<String> = (0..s.params.len())
                .filter(|k| !ignore.contains(k))
                .map(|k| s.params[k].text(i))
                .collect();
            let base = base.join("\u{1f}");
            let n = seen.entry(base.clone()).or_insert(0);
            *n += 1;
            if *n > 1 {
                repeats += 1;
            }
            format!("{base}\u{1f}#{n}")
        })
        .collect();
    (keys, repeats)
}

/// The distinct values of column `c`, first-seen order.
fn distinct(c: &Col, rows: usize) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for i in 0..rows {
        let v = c.text(i);
        if !out.contains(&v) {
            out.push(v);
        }
    }
    out
}

/// Compares two results folders (or cases.parquet files), matching cases
/// on every parameter except the keys `ignore` (indices into [`KEYS`], from
/// [`ignored_keys`]).
pub fn diff(baseline: &Path, new: &Path, tol: Tolerances, ignore: &[usize]) -> Result<DiffReport> {
    let a = side(baseline)?;
    let b = side(new)?;
    let (ka, repeats_a) = row_keys(&a, ignore);
    let (kb, repeats_b) = row_keys(&b, ignore);
    let pair = Pair {
        a: &a,
        b: &b,
        varying: varying_keys(&a, &b, ignore),
        ignore,
        columns: compared_columns(),
        tol: &tol,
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
    let mut moved = Vec::new();
    let mut matched = 0;
    let mut vanished = Vec::new();
    for (i, k) in ka.iter().enumerate() {
        let Some(&j) = index_b.get(k.as_str()) else {
            vanished.push(pair.describe(&a, i));
            continue;
        };
        matched += 1;
        pair.compare(i, j, &mut moved);
    }
    let appeared = kb
        .iter()
        .enumerate()
        .filter(|(_, k)| !index_a.contains_key(k.as_str()))
        .map(|(j, _)| pair.describe(&b, j))
        .collect();
    let ignored = ignore
        .iter()
        .map(|&k| Ignored {
            key: KEYS[k].name.to_string(),
            unit: KEYS[k].unit.to_string(),
            baseline: distinct(&a.params[k], a.rows),
            new: distinct(&b.params[k], b.rows),
        })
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
        ignored,
        ambiguous: repeats_a + repeats_b,
    })
}

/// The matching parameters (less `ignore`) that vary over both tables:
/// the ones that describe a case.
fn varying_keys(a: &Side, b: &Side, ignore: &[usize]) -> Vec<usize> {
    (0..KEYS.len())
        .filter(|k| !ignore.contains(k))
        .filter(|&k| {
            let mut vals = (0..a.rows)
                .map(|i| a.params[k].text(i))
                .chain((0..b.rows).map(|i| b.params[k].text(i)));
            let first = vals.next();
            vals.any(|v| Some(&v) != first.as_ref())
        })
        .collect()
}

/// The two sides of a diff and what their rows are compared by.
struct Pair<'p> {
    a: &'p Side,
    b: &'p Side,
    /// [`varying_keys`]: what names a case.
    varying: Vec<usize>,
    /// Keys left out of the match (shown beside each moved value).
    ignore: &'p [usize],
    /// The compared feature columns ([`compared_columns`]).
    columns: Vec<&'static str>,
    tol: &'p Tolerances,
}

impl Pair<'_> {
    /// Row `i` of side `s` as the report names it: its varying parameters
    /// (`case i` when none varies).
    fn describe(&self, s: &Side, i: usize) -> String {
        if self.varying.is_empty() {
            return format!("case {i}");
        }
        self.varying
            .iter()
            .map(|&k| format!("{}={}", KEYS[k].name, s.params[k].text(i)))
            .collect::<Vec<_>>()
            .join(" ")
    }

    /// Row `i` of the baseline against its match, row `j` of the new side:
    /// each differing status or error text, and each feature outside its
    /// tolerance, pushed to `moved`.
    fn compare(&self, i: usize, j: usize, moved: &mut Vec<Moved>) {
        let (a, b) = (self.a, self.b);
        let case = self.describe(a, i);
        let ignored: Vec<(String, String, String)> = self
            .ignore
            .iter()
            .map(|&k| {
                (
                    KEYS[k].name.to_string(),
                    a.params[k].text(i),
                    b.params[k].text(j),
                )
            })
            .collect();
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
                    ignored: ignored.clone(),
                });
            }
        }
        for (c, name) in self.columns.iter().enumerate() {
            let (x, y) = (a.values[c].number(i), b.values[c].number(j));
            let rtol = self.tol.rtol_of(name);
            if !close(x, y, rtol, self.tol.atol) {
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
                    ignored: ignored.clone(),
                });
            }
        }
    }
}

/// Up to six values, then how many more.
fn values_text(values: &[String]) -> String {
    const SHOWN: usize = 6;
    let mut t = values
        .iter()
        .take(SHOWN)
        .cloned()
        .collect::<Vec<_>>()
        .join(", ");
    if values.len() > SHOWN {
        t.push_str(&format!(" ... ({} more)", values.len() - SHOWN));
    }
    t
}

fn num(x: Option<f64>) -> String {
    x.map_or("-".into(), |x| format!("{x:.3e}"))
}

/// The report as a readable table.
pub fn text(r: &DiffReport) -> String {
    let mut s = text_header(r);
    if !r.moved.is_empty() {
        text_moved(r, &mut s);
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

/// The report's first lines: the two sides, the tolerance, the keys
/// ignored when matching, and repeated rows.
fn text_header(r: &DiffReport) -> String {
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
    for ig in &r.ignored {
        let unit = if ig.unit.is_empty() || ig.unit == "1" {
            String::new()
        } else {
            format!(" [{}]", ig.unit)
        };
        s.push_str(&format!(
            "ignored when matching: {}{unit}: baseline {}, new {}\n",
            ig.key,
            values_text(&ig.baseline),
            values_text(&ig.new)
        ));
    }
    if r.ambiguous > 0 {
        s.push_str(&format!(
            "note: {} share their matching parameters with an earlier row of the same table; \
             such rows are paired in case order\n",
            crate::text::count(r.ambiguous, "row", "rows")
        ));
    }
    s
}

/// The moved values' table and the columns that moved, appended to `s`.
fn text_moved(r: &DiffReport, s: &mut String) {
    let header = [
        "case", "column", "baseline", "new", "abs diff", "rel diff", "rtol", "ignored",
    ];
    let rows: Vec<[String; 8]> = r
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
                m.ignored
                    .iter()
                    .map(|(k, a, b)| format!("{k} {a} -> {b}"))
                    .collect::<Vec<_>>()
                    .join(", "),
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
    let shown = if r.ignored.is_empty() { 7 } else { 8 };
    s.push_str(&line(&header.map(String::from)[..shown]));
    for row in &rows {
        s.push_str(&line(&row[..shown]));
    }
    s.push_str("\ncolumns that moved (largest relative change):\n");
    for c in r.columns_moved() {
        s.push_str(&format!(
            "  {}: {}, largest {} ({})\n",
            c.column,
            crate::text::count(c.cases, "case", "cases"),
            c.max_rel.map_or("-".into(), |x| format!("{x:.3e}")),
            c.max_rel_case
        ));
    }
}

/// The report as JSON.
pub fn json(r: &DiffReport) -> serde_json::Value {
    let moved: Vec<serde_json::Value> = r
        .moved
        .iter()
        .map(|m| {
            let ignored: serde_json::Map<String, serde_json::Value> = m
                .ignored
                .iter()
                .map(|(k, a, b)| (k.clone(), json!([a, b])))
                .collect();
            json!({
                "case": m.case, "column": m.column, "baseline": m.baseline, "new": m.new,
                "abs_diff": m.abs, "rel_diff": m.rel, "rtol": m.rtol, "ignored": ignored,
            })
        })
        .collect();
    let columns: Vec<serde_json::Value> = r
        .columns_moved()
        .iter()
        .map(|c| {
            json!({
                "column": c.column, "cases": c.cases,
                "max_rel_diff": c.max_rel, "max_rel_diff_case": c.max_rel_case,
            })
        })
        .collect();
    let ignored: Vec<serde_json::Value> = r
        .ignored
        .iter()
        .map(|i| json!({"key": i.key, "unit": i.unit, "baseline": i.baseline, "new": i.new}))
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
        "ignored": ignored,
        "ambiguous_rows": r.ambiguous,
        "columns_moved": columns,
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
        assert!(close(None, Some(f64::NAN), 0.0, 0.0));
        assert!(close(Some(f64::NAN), None, 0.0, 0.0));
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
    fn ignored_keys_must_be_parameters() {
        let k = ignored_keys(&["step_s".into(), "speed_rpm".into()]).unwrap();
        assert_eq!(KEYS[k[0]].name, "step_s");
        assert_eq!(KEYS[k[1]].name, "speed_rpm");
        let e = ignored_keys(&["step".into()]).unwrap_err().to_string();
        assert!(
            e.contains("not a parameter") && e.contains("`step_s`"),
            "{e}"
        );
        let e = ignored_keys(&["kurtosis".into()]).unwrap_err().to_string();
        assert!(e.contains("--column kurtosis=RTOL"), "{e}");
        assert!(ignored_keys(&["step_s".into(), "step_s".into()]).is_err());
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
