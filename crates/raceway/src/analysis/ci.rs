//! A diff report in the forms CI systems show (`raceway diff --format
//! junit|markdown`, and GitHub Actions' job summary and annotations):
//!
//! - [`junit`]: JUnit XML (the Jenkins xunit schema, `junit-10.xsd`, that
//!   GitLab, Jenkins and Azure read): one test case per compared column
//!   (`status`, `error`, every feature and solver statistic) and one per
//!   case that appeared or vanished; a failure carries the column's worst
//!   case, both values and the tolerance.
//! - [`markdown`]: a summary line and a table of the columns that moved,
//!   worst first, at most [`MARKDOWN_ROWS`] rows and then a count (GitHub's
//!   `$GITHUB_STEP_SUMMARY`, a merge-request comment).
//! - [`github_annotations`]: `::error` workflow commands, one per moved
//!   column (at most [`ANNOTATIONS`], GitHub shows no more per step).
//!
//! Plain functions of a [`DiffReport`]: they print nothing and write no
//! file (the command line does both).

use std::fmt::Write as _;

use crate::analysis::diff::{DiffReport, Moved, compared_columns};

/// Most rows of the Markdown table of moved columns (then a count).
pub const MARKDOWN_ROWS: usize = 20;
/// Most cases listed under appeared / vanished in Markdown (then a count).
pub const MARKDOWN_CASES: usize = 10;
/// Most `::error` annotations printed (GitHub shows ten per step).
pub const ANNOTATIONS: usize = 10;

/// One column that moved: its moved values, the worst first.
#[derive(Debug)]
struct ColumnMoves<'r> {
    column: &'r str,
    /// Moved values of the column, largest relative change first (words
    /// and nulls, which have none, after the numbers, in case order).
    moves: Vec<&'r Moved>,
}

impl ColumnMoves<'_> {
    fn worst(&self) -> &Moved {
        self.moves[0]
    }
}

/// Every column that moved, worst column first (by its largest relative
/// change; a column whose words or nulls moved counts as the worst).
fn columns(r: &DiffReport) -> Vec<ColumnMoves<'_>> {
    let mut out: Vec<ColumnMoves<'_>> = Vec::new();
    for m in &r.moved {
        match out.iter_mut().find(|c| c.column == m.column) {
            Some(c) => c.moves.push(m),
            None => out.push(ColumnMoves {
                column: &m.column,
                moves: vec![m],
            }),
        }
    }
    let severity = |m: &Moved| m.rel.unwrap_or(f64::INFINITY);
    for c in &mut out {
        c.moves.sort_by(|a, b| severity(b).total_cmp(&severity(a)));
    }
    out.sort_by(|a, b| severity(b.worst()).total_cmp(&severity(a.worst())));
    out
}

/// "baseline 1.2e0, new 1.3e0 (rel 8.3e-2, rtol 1e-9)": one moved value.
fn values(m: &Moved) -> String {
    let mut s = format!("baseline {}, new {}", m.baseline, m.new);
    match (m.rel, m.rtol) {
        (Some(rel), Some(rtol)) => {
            let _ = write!(s, " (rel diff {rel:.3e} > rtol {rtol:e})");
        }
        (None, Some(rtol)) => {
            let _ = write!(s, " (rtol {rtol:e})");
        }
        (_, None) => s.push_str(" (compared exactly)"),
    }
    for (k, a, b) in &m.ignored {
        let _ = write!(s, "; {k} {a} -> {b}");
    }
    s
}

/// One line saying what moved ("2 of 36 columns moved beyond tolerance
/// (in 4 of 8 matched cases), 1 case appeared, 0 vanished") or that nothing
/// did ("12 cases matched, every column within rtol 1e-9, atol 1e-12").
pub fn summary_line(r: &DiffReport) -> String {
    if r.same() {
        return format!(
            "{} matched, every column within rtol {:e}, atol {:e}",
            crate::text::count(r.matched, "case", "cases"),
            r.tol.rtol,
            r.tol.atol
        );
    }
    let cols = columns(r);
    let mut cases: Vec<&str> = r.moved.iter().map(|m| m.case.as_str()).collect();
    cases.sort_unstable();
    cases.dedup();
    format!(
        "{} of {} columns moved beyond tolerance (in {} of {} matched cases), {} appeared, {} vanished",
        cols.len(),
        compared_columns().len() + 2,
        cases.len(),
        r.matched,
        crate::text::count(r.appeared.len(), "case", "cases"),
        r.vanished.len()
    )
}

/// `text` with the five XML special characters escaped (attribute-safe),
/// and the characters XML 1.0 forbids left out.
fn xml(text: &str) -> String {
    let mut s = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => s.push_str("&amp;"),
            '<' => s.push_str("&lt;"),
            '>' => s.push_str("&gt;"),
            '"' => s.push_str("&quot;"),
            '\'' => s.push_str("&apos;"),
            '\n' => s.push_str("&#10;"),
            '\t' | '\r' => s.push(' '),
            c if (c as u32) < 0x20 => {}
            c => s.push(c),
        }
    }
    s
}

/// The report as JUnit XML: a `<testsuites>` holding one `<testsuite>`
/// ("raceway diff"), whose test cases are the compared columns (class
/// `raceway.diff.columns`) and the cases that appeared or vanished
/// (classes `raceway.diff.appeared` / `raceway.diff.vanished`), each moved
/// column or changed case a `<failure>`. The suite's properties are the
/// two sides and the tolerances.
pub fn junit(r: &DiffReport) -> String {
    let moved = columns(r);
    let mut names: Vec<&str> = vec!["status", "error"];
    names.extend(compared_columns());
    let tests = names.len() + r.appeared.len() + r.vanished.len();
    let failures = moved.len() + r.appeared.len() + r.vanished.len();
    let mut s = String::from("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    let _ = writeln!(
        s,
        "<testsuites name=\"raceway diff\" tests=\"{tests}\" failures=\"{failures}\" errors=\"0\">"
    );
    let _ = writeln!(
        s,
        "  <testsuite name=\"raceway diff\" tests=\"{tests}\" failures=\"{failures}\" errors=\"0\" skipped=\"0\">"
    );
    s.push_str("    <properties>\n");
    for (name, value) in [
        ("baseline", r.baseline.display().to_string()),
        ("new", r.new.display().to_string()),
        ("baseline_cases", r.baseline_cases.to_string()),
        ("new_cases", r.new_cases.to_string()),
        ("matched", r.matched.to_string()),
        ("rtol", format!("{:e}", r.tol.rtol)),
        ("atol", format!("{:e}", r.tol.atol)),
    ] {
        let _ = writeln!(
            s,
            "      <property name=\"{name}\" value=\"{}\"/>",
            xml(&value)
        );
    }
    s.push_str("    </properties>\n");
    for name in names {
        match moved.iter().find(|c| c.column == name) {
            None => {
                let _ = writeln!(
                    s,
                    "    <testcase classname=\"raceway.diff.columns\" name=\"{name}\"/>"
                );
            }
            Some(c) => junit_failure(&mut s, c),
        }
    }
    for (class, list, side) in [
        ("appeared", &r.appeared, "only in new"),
        ("vanished", &r.vanished, "only in the baseline"),
    ] {
        for case in list {
            let _ = writeln!(
                s,
                "    <testcase classname=\"raceway.diff.{class}\" name=\"{}\">\n      \
                 <failure type=\"{class}\" message=\"{}\"/>\n    </testcase>",
                xml(case),
                xml(&format!("case {side}: {case}"))
            );
        }
    }
    s.push_str("  </testsuite>\n</testsuites>\n");
    s
}

/// A moved column's test case: the worst case in the message, every moved
/// value in the body.
fn junit_failure(s: &mut String, c: &ColumnMoves<'_>) {
    let w = c.worst();
    let message = format!(
        "{} moved in {}; worst: {}: {}",
        c.column,
        crate::text::count(c.moves.len(), "case", "cases"),
        w.case,
        values(w)
    );
    let body: Vec<String> = c
        .moves
        .iter()
        .map(|m| format!("{}: {}", m.case, values(m)))
        .collect();
    let _ = writeln!(
        s,
        "    <testcase classname=\"raceway.diff.columns\" name=\"{}\">\n      \
         <failure type=\"moved\" message=\"{}\">{}</failure>\n    </testcase>",
        xml(c.column),
        xml(&message),
        xml(&body.join("\n"))
    );
}

/// `text` safe in a Markdown table cell (pipes escaped, one line).
fn cell(text: &str) -> String {
    text.replace('|', "\\|").replace('\n', " ")
}

/// The report as Markdown: a heading, the summary line, the two sides and
/// the tolerance, a table of the moved columns (worst first: column, cases
/// moved, worst case, baseline, new, rel diff, rtol), at most
/// [`MARKDOWN_ROWS`] rows and then how many more, and the cases that
/// appeared or vanished.
pub fn markdown(r: &DiffReport) -> String {
    let mut s = format!(
        "### raceway diff: {}\n\n{}\n\n",
        if r.same() { "same" } else { "DIFFERENT" },
        summary_line(r)
    );
    let _ = writeln!(
        s,
        "Baseline `{}` ({}), new `{}` ({}); tolerance `|a-b| <= atol + rtol*max(|a|,|b|)`, \
         rtol {:e}, atol {:e}.",
        r.baseline.display(),
        crate::text::count(r.baseline_cases, "case", "cases"),
        r.new.display(),
        crate::text::count(r.new_cases, "case", "cases"),
        r.tol.rtol,
        r.tol.atol
    );
    let moved = columns(r);
    if !moved.is_empty() {
        s.push_str(
            "\n| column | cases moved | worst case | baseline | new | rel diff | rtol |\n\
             |---|---:|---|---:|---:|---:|---:|\n",
        );
        for c in moved.iter().take(MARKDOWN_ROWS) {
            let w = c.worst();
            let _ = writeln!(
                s,
                "| `{}` | {} | {} | {} | {} | {} | {} |",
                cell(c.column),
                c.moves.len(),
                cell(&w.case),
                cell(&w.baseline),
                cell(&w.new),
                w.rel.map_or("-".into(), |x| format!("{x:.3e}")),
                w.rtol.map_or("exact".into(), |t| format!("{t:e}"))
            );
        }
        if moved.len() > MARKDOWN_ROWS {
            let _ = writeln!(
                s,
                "\n… and {} more (`raceway diff` prints every value).",
                crate::text::count(moved.len() - MARKDOWN_ROWS, "column", "columns")
            );
        }
    }
    for (what, list) in [
        ("appeared (only in new)", &r.appeared),
        ("vanished (only in the baseline)", &r.vanished),
    ] {
        if list.is_empty() {
            continue;
        }
        let _ = writeln!(
            s,
            "\n{} {what}:\n",
            crate::text::count(list.len(), "case", "cases")
        );
        for case in list.iter().take(MARKDOWN_CASES) {
            let _ = writeln!(s, "- {}", cell(case));
        }
        if list.len() > MARKDOWN_CASES {
            let _ = writeln!(s, "- … and {} more", list.len() - MARKDOWN_CASES);
        }
    }
    s
}

/// `text` as the data of a GitHub workflow command (`%`, CR and LF
/// escaped).
fn command_data(text: &str) -> String {
    text.replace('%', "%25")
        .replace('\r', "%0D")
        .replace('\n', "%0A")
}

/// `::error title=…::…` lines for GitHub Actions: one per moved column,
/// worst first, and one per appeared or vanished case, at most
/// [`ANNOTATIONS`] in all (the last then says how many more); none when
/// the two sides are the same.
pub fn github_annotations(r: &DiffReport) -> String {
    let mut lines: Vec<String> = columns(r)
        .iter()
        .map(|c| {
            let w = c.worst();
            format!(
                "{} moved in {}; worst: {}: {}",
                c.column,
                crate::text::count(c.moves.len(), "case", "cases"),
                w.case,
                values(w)
            )
        })
        .collect();
    lines.extend(r.appeared.iter().map(|c| format!("case only in new: {c}")));
    lines.extend(
        r.vanished
            .iter()
            .map(|c| format!("case only in the baseline: {c}")),
    );
    if lines.len() > ANNOTATIONS {
        let more = lines.len() - (ANNOTATIONS - 1);
        lines.truncate(ANNOTATIONS - 1);
        lines.push(format!(
            "… and {more} more differences (see the job summary or `raceway diff`)"
        ));
    }
    lines
        .iter()
        .map(|l| format!("::error title=raceway diff::{}\n", command_data(l)))
        .collect()
}
