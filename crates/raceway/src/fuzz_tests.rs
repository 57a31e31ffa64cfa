//! Property tests of bad input: the sweep parser and validator on arbitrary
//! and mutated files, and the results readers (`diff`, `merge`, resume) on
//! truncated, corrupted and foreign Parquet files. Never a panic; always an
//! error that names a place (file:line:col, a key, a table, or the file).

use std::path::Path;
use std::sync::Arc;

use arrow::array::{ArrayRef, Float64Array, Int64Array, RecordBatch, StringArray};
use arrow::datatypes::{DataType, Field, Schema};
use parquet::arrow::ArrowWriter;
use proptest::prelude::*;

use crate::sweep::Sweep;
use crate::sweep::keys::KEYS;

const SEEDS: [&str; 5] = [
    include_str!("../../../sweeps/paper-speed.toml"),
    include_str!("../../../sweeps/paper-defect.toml"),
    include_str!("../../../sweeps/doe-example.toml"),
    include_str!("../../../tests/clients/tiny.toml"),
    include_str!("../../../tests/golden/golden.toml"),
];

const GOLDEN_CASES: &[u8] = include_bytes!("../../../results/golden/golden/cases.parquet");

/// Parses `text`; on error, checks that every problem names a place.
fn check_parse(text: &str) -> Result<(), TestCaseError> {
    let label = "fuzz.toml";
    let result = std::panic::catch_unwind(|| Sweep::parse(label, text));
    let Ok(result) = result else {
        return Err(TestCaseError::fail(format!(
            "Sweep::parse panicked on:\n{text}"
        )));
    };
    if let Err(e) = result {
        let crate::error::Error::InvalidFile(e) = e else {
            return Err(TestCaseError::fail(format!("not an invalid file: {e}")));
        };
        prop_assert!(!e.problems.is_empty(), "an error without problems");
        let shown = e.to_string();
        prop_assert!(
            shown.starts_with("invalid sweep file fuzz.toml"),
            "{}",
            shown
        );
        for p in &e.problems {
            // Without a line and column, the problem must name its key
            // (today only a missing `speed_rpm` has no position).
            let names_key = KEYS
                .iter()
                .any(|k| p.message.contains(&format!("`{}`", k.name)));
            prop_assert!(
                p.at.is_some() || names_key,
                "a problem with no place: {:?}\nin:\n{}",
                p.message,
                text
            );
        }
    }
    Ok(())
}

/// One edit of a TOML text.
#[derive(Clone, Debug)]
enum Edit {
    DeleteLine(usize),
    DuplicateLine(usize),
    SwapLines(usize, usize),
    Truncate(usize),
    ReplaceChar(usize, char),
    InsertText(usize, String),
}

fn edit() -> impl Strategy<Value = Edit> {
    let significant = prop::sample::select(
        "=[]{}\"',.-+0123456789e\n# \tabcxyz_"
            .chars()
            .collect::<Vec<_>>(),
    );
    let snippet = prop::sample::select(vec![
        "speed_rpm = 0\n",
        "load_n = -5\n",
        "[grid]\n",
        "[model]\n",
        "n_balls = 1e30\n",
        "record_s = { start = 1, stop = 0, num = 3 }\n",
        "step_s = [1e-3, \"rk4\"]\n",
        "method = \"adaptive\"\n",
        "x = 1\n",
        "balls = [\"inertial\", \"inertial\"]\n",
        "speed_rpm = { start = 1, stop = 1e9, step = 1e-9 }\n",
        "oversample = 2.5\n",
        "spectra_max_hz = nan\n",
        "\u{feff}",
        "\"\"\"",
        "é\n",
    ]);
    prop_oneof![
        any::<usize>().prop_map(Edit::DeleteLine),
        any::<usize>().prop_map(Edit::DuplicateLine),
        (any::<usize>(), any::<usize>()).prop_map(|(a, b)| Edit::SwapLines(a, b)),
        any::<usize>().prop_map(Edit::Truncate),
        (any::<usize>(), significant).prop_map(|(i, c)| Edit::ReplaceChar(i, c)),
        (any::<usize>(), snippet).prop_map(|(i, s)| Edit::InsertText(i, s.to_string())),
    ]
}

fn apply(text: &str, e: &Edit) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let n = lines.len().max(1);
    let chars: Vec<char> = text.chars().collect();
    let m = chars.len().max(1);
    match e {
        Edit::DeleteLine(i) if !lines.is_empty() => {
            lines.remove(i % n);
        }
        Edit::DuplicateLine(i) if !lines.is_empty() => {
            let l = lines[i % n].clone();
            lines.insert(i % n, l);
        }
        Edit::SwapLines(a, b) if !lines.is_empty() => lines.swap(a % n, b % n),
        Edit::Truncate(i) => return chars[..i % m].iter().collect(),
        Edit::ReplaceChar(i, c) if !chars.is_empty() => {
            let mut cs = chars.clone();
            cs[i % m] = *c;
            return cs.into_iter().collect();
        }
        Edit::InsertText(i, s) => {
            let mut cs = chars.clone();
            let at = i % (chars.len() + 1);
            cs.splice(at..at, s.chars());
            return cs.into_iter().collect();
        }
        _ => {}
    }
    lines.join("\n")
}

/// Reads `bytes` as a cases table through the readers of diff, merge and
/// resume: Ok or an error naming the file, never a panic.
fn check_cases_bytes(dir: &Path, bytes: &[u8]) -> Result<(), TestCaseError> {
    let path = dir.join("input.parquet");
    std::fs::write(&path, bytes).map_err(|e| TestCaseError::fail(e.to_string()))?;
    let read = std::panic::catch_unwind(|| {
        crate::store::results::read_cases(&path)
            .map(|_| ())
            .map_err(crate::error::Error::from)
    });
    let diffed = std::panic::catch_unwind(|| {
        crate::analysis::diff::diff(
            &path,
            &path,
            crate::analysis::diff::Tolerances::new(0.0, 0.0, &[]).unwrap(),
            &[],
        )
        .map(|_| ())
    });
    for (what, r) in [("read_cases", read), ("diff", diffed)] {
        match r {
            Err(_) => return Err(TestCaseError::fail(format!("{what} panicked"))),
            Ok(Err(e)) => {
                let msg = format!("{:#}", anyhow::Error::from(e));
                prop_assert!(
                    msg.contains("input.parquet"),
                    "{} error names no file: {}",
                    what,
                    msg
                );
            }
            Ok(Ok(())) => {}
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_text_never_panics(text in "(?s).{0,400}") {
        check_parse(&text)?;
    }

    #[test]
    fn toml_shaped_text_never_panics(
        text in "((\\[(model|grid|solver|output)\\]|[a-z_]{1,20} = ([-0-9.e]{1,8}|\"[a-z]{0,8}\"|\\[[-0-9., ]{0,20}\\]|\\{ ?start = [0-9]{1,3}, ?stop = [0-9]{1,3}, ?(num|step) = [-0-9.]{1,4} ?\\}))\n){0,12}"
    ) {
        check_parse(&text)?;
    }

    #[test]
    fn mutated_sweep_files_never_panic(
        seed in 0..SEEDS.len(),
        edits in prop::collection::vec(edit(), 1..6),
    ) {
        let mut text = SEEDS[seed].to_string();
        for e in &edits {
            text = apply(&text, e);
        }
        check_parse(&text)?;
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 128, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn truncated_cases_files_are_errors_not_panics(cut in 0..GOLDEN_CASES.len()) {
        let dir = tempfile::tempdir().map_err(|e| TestCaseError::fail(e.to_string()))?;
        check_cases_bytes(dir.path(), &GOLDEN_CASES[..cut])?;
    }

    #[test]
    fn corrupted_cases_files_are_errors_not_panics(
        flips in prop::collection::vec((0..GOLDEN_CASES.len(), any::<u8>()), 1..8),
    ) {
        let dir = tempfile::tempdir().map_err(|e| TestCaseError::fail(e.to_string()))?;
        let mut bytes = GOLDEN_CASES.to_vec();
        for (i, b) in flips {
            bytes[i] = b;
        }
        check_cases_bytes(dir.path(), &bytes)?;
    }

    #[test]
    fn foreign_parquet_files_are_named_errors(
        keep in prop::collection::vec(any::<bool>(), 8),
        retype in any::<bool>(),
    ) {
        // A valid Parquet file with some of the cases columns, maybe of
        // other types.
        let names = ["case_id", "status", "error", "speed_rpm", "kurtosis", "rms_ms2", "steps", "x"];
        let mut fields = Vec::new();
        let mut cols: Vec<ArrayRef> = Vec::new();
        for (name, k) in names.iter().zip(&keep) {
            if !k {
                continue;
            }
            if retype || *name == "x" {
                fields.push(Field::new(*name, DataType::Utf8, true));
                cols.push(Arc::new(StringArray::from(vec![Some("1"), None])));
            } else if ["case_id", "steps"].contains(name) {
                fields.push(Field::new(*name, DataType::Int64, true));
                cols.push(Arc::new(Int64Array::from(vec![Some(0), Some(1)])));
            } else {
                fields.push(Field::new(*name, DataType::Float64, true));
                cols.push(Arc::new(Float64Array::from(vec![Some(1.0), Some(f64::NAN)])));
            }
        }
        if fields.is_empty() {
            fields.push(Field::new("y", DataType::Int64, false));
            cols.push(Arc::new(Int64Array::from(vec![1, 2])));
        }
        let batch = RecordBatch::try_new(Arc::new(Schema::new(fields)), cols)
            .map_err(|e| TestCaseError::fail(e.to_string()))?;
        let mut bytes = Vec::new();
        {
            let mut w = ArrowWriter::try_new(&mut bytes, batch.schema(), None)
                .map_err(|e| TestCaseError::fail(e.to_string()))?;
            w.write(&batch).map_err(|e| TestCaseError::fail(e.to_string()))?;
            w.close().map_err(|e| TestCaseError::fail(e.to_string()))?;
        }
        let dir = tempfile::tempdir().map_err(|e| TestCaseError::fail(e.to_string()))?;
        let path = dir.path().join("input.parquet");
        std::fs::write(&path, &bytes).map_err(|e| TestCaseError::fail(e.to_string()))?;
        let e = crate::store::results::read_cases(&path).unwrap_err();
        let msg = format!("{e:#}");
        prop_assert!(msg.contains("input.parquet") && msg.contains("not a raceway cases table"), "{}", msg);
        check_cases_bytes(dir.path(), &bytes)?;
    }
}
