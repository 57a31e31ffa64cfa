//! `[cases]`: a sweep of explicit conditions from a CSV or Parquet file
//! runs its rows in order, plans, shards, merges, diffs and resumes; a
//! changed table is refused on resume; sensitivity refuses it; a bad row is
//! refused naming the file, the row and the column, with nothing written.

use crate::common;

use std::path::Path;
use std::sync::Arc;

use arrow::array::{
    ArrayRef, AsArray, DictionaryArray, Float64Array, Int32Array, LargeStringArray, RecordBatch,
};
use arrow::datatypes::{Float64Type, Int8Type};

use common::*;

/// Short cases: the solver of [`SWEEP`].
const SOLVER: &str = "[solver]\nmethod = \"rk4\"\nstep_s = 5e-6\nsettle_s = 0.01\n\
                      record_s = 0.05\nsample_rate_hz = 5000\noversample = 4\n";

fn sweep_of(table: &str) -> String {
    format!("name = \"c\"\n[model]\nload_n = 1000\n[cases]\nfile = \"{table}\"\n{SOLVER}")
}

fn speeds(dir: &Path) -> Vec<f64> {
    let b = read(&dir.join("cases.parquet"));
    let speed = b.column_by_name("speed_rpm").unwrap();
    speed.as_primitive::<Float64Type>().values().to_vec()
}

fn write_parquet(path: &Path, batch: &RecordBatch) {
    let file = std::fs::File::create(path).unwrap();
    let mut w = parquet::arrow::ArrowWriter::try_new(file, batch.schema(), None).unwrap();
    w.write(batch).unwrap();
    w.close().unwrap();
}

#[test]
fn a_csv_table_runs_in_its_order_and_a_changed_table_is_refused_on_resume() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    std::fs::create_dir(dir.join("sweeps")).unwrap();
    let csv =
        "speed_rpm,defect_amplitude_um,defect_location\n900,10,outer\n600,0,inner\n1200,5,outer\n";
    write(dir, "sweeps/c.csv", csv);
    write(dir, "sweeps/c.toml", &sweep_of("c.csv"));

    let o = raceway(dir, &["plan", "sweeps/c.toml"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let plan = String::from_utf8_lossy(&o.stdout);
    assert!(plan.contains("3 cases = c.csv (3 rows)"), "{plan}");
    let rows: Vec<&str> = plan
        .lines()
        .skip_while(|l| !l.trim_start().starts_with("case_id"))
        .skip(1)
        .collect();
    assert_eq!(rows.len(), 3, "{plan}");
    assert!(
        rows[0].contains("900") && rows[1].contains("\"inner\""),
        "{plan}"
    );

    let o = raceway(dir, &["plan", "sweeps/c.toml", "--json"]);
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(j["case_table"]["rows"], 3);
    assert_eq!(j["cases"][1]["defect_location"], "inner");
    assert_eq!(j["parameters"]["speed_rpm"]["origin"], "cases");

    // A partial run: one case committed, then a (simulated) full disk.
    let o = raceway_env(
        dir,
        &["run", "sweeps/c.toml", "--out", "r"],
        &[
            ("RACEWAY_PART_CASES", "1"),
            ("RACEWAY_FAIL_COMMIT_AFTER", "1"),
        ],
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let manifest = std::fs::read_to_string(dir.join("r/manifest.json")).unwrap();
    assert!(
        manifest.contains("the rows of c.csv (sha256 "),
        "{manifest}"
    );

    // One value changed: the run's cases changed, named by row and column.
    write(
        dir,
        "sweeps/c.csv",
        &csv.replace("600,0,inner", "650,0,inner"),
    );
    let o = raceway(dir, &["run", "sweeps/c.toml", "--out", "r"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(
        err.contains("[cases] row 2, `speed_rpm`: 600 then, 650 now"),
        "{err}"
    );

    // The same table again (the same values, written differently): the
    // run resumes and finishes, in the table's order.
    write(dir, "sweeps/c.csv", &csv.replace("900,10", "900.0, 1e1"));
    let o = raceway(dir, &["run", "sweeps/c.toml", "--out", "r"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("resum"), "{}", stderr(&o));
    assert_eq!(speeds(&dir.join("r")), [900.0, 600.0, 1200.0]);

    // Not a design: sensitivity says so.
    let o = raceway(dir, &["sensitivity", "r"]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("a [cases] table of conditions with no [sample]"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn a_parquet_table_times_a_grid_shards_merges_and_diffs_clean() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    // As pandas and polars write them: Int32, LargeUtf8, a dictionary.
    let words: DictionaryArray<Int8Type> = vec!["outer", "inner"].into_iter().collect();
    let batch = RecordBatch::try_from_iter(vec![
        (
            "speed_rpm",
            Arc::new(Int32Array::from(vec![600, 900])) as ArrayRef,
        ),
        (
            "defect_profile",
            Arc::new(LargeStringArray::from(vec!["dent", "sine"])),
        ),
        ("defect_location", Arc::new(words)),
    ])
    .unwrap();
    write_parquet(&dir.join("c.parquet"), &batch);
    let text =
        sweep_of("c.parquet").replace("[cases]", "[grid]\ndefect_amplitude_um = [5, 10]\n[cases]");
    write(dir, "c.toml", &text);
    let o = raceway(dir, &["run", "c.toml", "--out", "one"]);
    assert!(o.status.success(), "{}", stderr(&o));
    // The rows vary fastest.
    assert_eq!(speeds(&dir.join("one")), [600.0, 900.0, 600.0, 900.0]);
    for k in 0..2 {
        let shard = format!("{k}/2");
        let out = format!("s{k}");
        let o = raceway(dir, &["run", "c.toml", "--shard", &shard, "--out", &out]);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    // The shards carry their table: the file is not needed to merge.
    std::fs::remove_file(dir.join("c.parquet")).unwrap();
    let o = raceway(dir, &["merge", "s0", "s1", "--out", "m"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(cases_values(&dir.join("one")), cases_values(&dir.join("m")));
    let o = raceway(dir, &["diff", "one", "m"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));

    // Shards of another table do not merge.
    let other = RecordBatch::try_from_iter(vec![(
        "speed_rpm",
        Arc::new(Float64Array::from(vec![600.0, 950.0])) as ArrayRef,
    )])
    .unwrap();
    write_parquet(&dir.join("c.parquet"), &other);
    let o = raceway(dir, &["run", "c.toml", "--shard", "1/2", "--out", "x1"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = raceway(dir, &["merge", "s0", "x1", "--out", "bad"]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("not shards of one run"),
        "{}",
        stderr(&o)
    );
    assert!(!dir.join("bad").exists(), "a refused merge writes nothing");
}

#[test]
fn a_bad_row_is_refused_naming_file_row_and_column_and_nothing_is_written() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let refused = |table: &str, wanted: &str| {
        write(dir, "c.toml", &sweep_of(table));
        let o = raceway(dir, &["run", "c.toml", "--out", "out"]);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(
            stderr(&o).contains(wanted),
            "want {wanted:?} in:\n{}",
            stderr(&o)
        );
        assert!(!dir.join("out").exists(), "nothing written");
    };
    write(dir, "unknown.csv", "speed_rpm,lod_n\n600,1\n");
    refused(
        "unknown.csv",
        "unknown.csv column 2: unknown column `lod_n`; did you mean `load_n`?",
    );
    write(
        dir,
        "range.csv",
        "speed_rpm,defect_amplitude_um\n600,1\n900,-5\n",
    );
    refused(
        "range.csv",
        "range.csv row 2 (line 3), column defect_amplitude_um: `defect_amplitude_um` = -5 is out of range",
    );
    write(dir, "type.csv", "speed_rpm,n_balls\nfast,8\n600,8.5\n");
    refused(
        "type.csv",
        "type.csv row 1 (line 2), column speed_rpm: `speed_rpm` must be a number in rpm, not string",
    );
    refused(
        "type.csv",
        "type.csv row 2 (line 3), column n_balls: `n_balls` must be a whole number",
    );
    write(dir, "word.csv", "speed_rpm,defect_location\n600,outre\n");
    refused(
        "word.csv",
        "column defect_location: `defect_location` must be one of \"outer\"",
    );
    write(dir, "empty.csv", "speed_rpm,load_n\n600,\n");
    refused(
        "empty.csv",
        "empty.csv row 1 (line 2), column load_n is empty",
    );
    refused("none.csv", "`file` = \"none.csv\": no file none.csv");

    let text_speeds = RecordBatch::try_from_iter(vec![(
        "speed_rpm",
        Arc::new(arrow::array::StringArray::from(vec!["600"])) as ArrayRef,
    )])
    .unwrap();
    write_parquet(&dir.join("type.parquet"), &text_speeds);
    refused(
        "type.parquet",
        "type.parquet column speed_rpm: is of type Utf8, but `speed_rpm` takes a number in rpm",
    );
    let nulls = RecordBatch::try_from_iter(vec![(
        "speed_rpm",
        Arc::new(Float64Array::from(vec![Some(600.0), None, Some(1e6)])) as ArrayRef,
    )])
    .unwrap();
    write_parquet(&dir.join("nulls.parquet"), &nulls);
    refused(
        "nulls.parquet",
        "nulls.parquet row 2, column speed_rpm is empty",
    );
    refused(
        "nulls.parquet",
        "nulls.parquet row 3, column speed_rpm: `speed_rpm` = 1000000 is out of range",
    );
}

#[test]
fn init_from_the_shipped_example_writes_its_table_too() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let o = raceway(dir, &["init", "--from", "rig-conditions", "mine"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(dir.join("rig-conditions.csv").is_file());
    let o = raceway(dir, &["plan", "mine.toml"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("8 cases = rig-conditions.csv (8 rows)"));
    // A sweep file that is not written takes no table with it.
    let o = raceway(dir, &["init", "--from", "rig-conditions", "mine"]);
    assert_eq!(o.status.code(), Some(2));
    std::fs::remove_file(dir.join("rig-conditions.csv")).unwrap();
    let o = raceway(dir, &["init", "--from", "rig-conditions", "mine"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        !dir.join("rig-conditions.csv").exists(),
        "removed with the refused sweep"
    );
}

#[test]
fn a_table_in_memory_runs_the_cases_of_the_same_parquet_file_bit_for_bit() {
    use raceway::run::{self, RunOptions};
    use raceway::sweep::{CaseTable, Sweep};
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let batch = RecordBatch::try_from_iter(vec![
        (
            "speed_rpm",
            Arc::new(Float64Array::from(vec![700.0, 1100.0])) as ArrayRef,
        ),
        (
            "defect_amplitude_um",
            Arc::new(Int32Array::from(vec![3, 12])),
        ),
    ])
    .unwrap();
    write_parquet(&dir.join("c.parquet"), &batch);
    write(dir, "c.toml", &sweep_of("c.parquet"));
    let o = raceway(dir, &["run", "c.toml", "--out", "file"]);
    assert!(o.status.success(), "{}", stderr(&o));

    // The same sweep without its [cases] section, the table given in memory.
    let text = sweep_of("c.parquet").replace("[cases]\nfile = \"c.parquet\"\n", "");
    let table = CaseTable::from_batches("cases", &[batch]).unwrap();
    let sweep = Sweep::parse_with_cases("memory.toml", &text, table).unwrap();
    let out = dir.join("memory");
    run::run(&sweep, &RunOptions::new(&out, text.clone())).unwrap();
    assert_eq!(cases_values(&dir.join("file")), cases_values(&out));
    let manifest = std::fs::read_to_string(out.join("manifest.json")).unwrap();
    assert!(
        manifest.contains("the rows of cases, given in memory"),
        "{manifest}"
    );
    // The folder's recorded sweep reads back with its table.
    let o = raceway(dir, &["merge", "memory", "--out", "merged"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(cases_values(&out), cases_values(&dir.join("merged")));
}
