//! The library's entry points, called directly (no subprocess): a sweep
//! file loaded and validated, run into a results folder, read back, and
//! compared with a second run.

use raceway::analysis::diff::{self, Tolerances};
use raceway::run::{self, RunOptions};
use raceway::{store, sweep};

const SWEEP: &str = "name = \"lib\"\n[model]\nload_n = 1000\n[grid]\nspeed_rpm = [600, 1200]\n\
defect_amplitude_um = [0, 10]\n[solver]\nmethod = \"rk4\"\nstep_s = 5e-6\nsettle_s = 0.01\n\
record_s = 0.05\nsample_rate_hz = 5000\noversample = 4\n[output]\nspectra = true\n";

#[test]
fn a_sweep_loads_runs_reads_back_and_diffs_identical() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("lib.toml");
    std::fs::write(&path, SWEEP).unwrap();
    let (sweep, text) = sweep::load_with_text(&path).unwrap();
    assert_eq!(sweep.case_count(), 4);
    assert_eq!(text, SWEEP);
    assert_eq!(sweep::load(&path).unwrap().sha256(), sweep.sha256());

    let mut folders = Vec::new();
    for name in ["a", "b"] {
        let out = dir.path().join(name);
        let mut opts = RunOptions::new(&out, text.clone());
        opts.threads = 2;
        let report = run::run(&sweep, &opts).unwrap();
        assert_eq!((report.total, report.failed), (4, 0));
        assert!(report.interrupted.is_none());
        assert!(report.files.iter().any(|f| f.ends_with("cases.parquet")));
        folders.push(out);
    }
    // A finished folder is not run again: the report comes from its summary.
    let again = run::run(&sweep, &RunOptions::new(&folders[0], text.clone())).unwrap();
    assert_eq!((again.total, again.failed), (4, 0));

    let results = store::read(&folders[0]).unwrap();
    assert_eq!(results.len(), 4);
    assert_eq!(results.ids, [0, 1, 2, 3]);
    assert!((0..results.len()).all(|r| results.ok(r)));
    assert_eq!(results.varying, ["speed_rpm", "defect_amplitude_um"]);
    let spectra = store::folder::read_spectra(&folders[0]).unwrap().unwrap();
    assert_eq!(spectra.len(), 4);

    let tol = Tolerances::new(diff::DEFAULT_RTOL, diff::DEFAULT_ATOL, &[]).unwrap();
    let report = diff::diff(&folders[0], &folders[1], tol, &[]).unwrap();
    assert!(report.same(), "{}", diff::text(&report));
}

#[test]
fn invalid_sweeps_are_errors_that_name_the_file() {
    let e = sweep::Sweep::parse("bad.toml", "name = \"x\"\n[model]\nspeed_rp = 600\n").unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("invalid sweep file bad.toml"), "{msg}");
    assert!(msg.contains("did you mean `speed_rpm`?"), "{msg}");
    let e = sweep::load("no/such/sweep.toml".as_ref()).unwrap_err();
    assert!(
        format!("{e:#}").contains("reading sweep file no/such/sweep.toml"),
        "{e:#}"
    );
}

#[test]
fn the_entry_points_fail_with_typed_errors() {
    use raceway::Error;
    // An invalid sweep: its problems and places, as data.
    let Err(Error::InvalidFile(e)) =
        sweep::Sweep::parse("bad.toml", "name = \"x\"\n[model]\nspeed_rp = 600\n")
    else {
        panic!("not an invalid file");
    };
    assert_eq!(
        (e.kind, e.file.as_str()),
        (sweep::FileKind::Sweep, "bad.toml")
    );
    assert_eq!(e.problems.len(), 1);
    assert_eq!(e.problems[0].at.map(|(line, _)| line), Some(3));
    // A missing file: the I/O error with its path and what was done.
    let Err(Error::Io { action, path, .. }) = sweep::load("no/such/sweep.toml".as_ref()) else {
        panic!("not an I/O error");
    };
    assert_eq!(
        (action.as_str(), path.as_path()),
        (
            "reading sweep file",
            std::path::Path::new("no/such/sweep.toml")
        )
    );
    // A run into a folder another writer holds: the folder and its
    // holder's pid, through run::run's resume session and claim.
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("held");
    std::fs::create_dir(&out).unwrap();
    let lock = raceway::store::lock::FolderLock::acquire(&out).unwrap();
    let s = sweep::Sweep::parse("lib.toml", SWEEP).unwrap();
    match run::run(&s, &RunOptions::new(&out, SWEEP)) {
        Err(Error::FolderInUse { dir, pid, .. }) => {
            assert_eq!((dir, pid), (out.clone(), Some(std::process::id())));
        }
        other => panic!("{other:?}"),
    }
    drop(lock);
    // An argument out of range.
    let Err(Error::InvalidArgument { argument, message }) =
        run::shard::parse("4/4", None, &|_| None)
    else {
        panic!("not an invalid argument");
    };
    assert_eq!(argument, "--shard");
    assert!(message.contains("out of range"), "{message}");
    // Reading a folder that is not a results folder: a typed refusal or
    // damage, not a string.
    assert!(matches!(
        store::read(dir.path()),
        Err(Error::Damaged { .. })
    ));
}

/// `batch` without `wall_s` (the one column allowed to differ) and without
/// schema metadata.
fn values(batch: &arrow::array::RecordBatch) -> arrow::array::RecordBatch {
    let keep: Vec<usize> = (0..batch.num_columns())
        .filter(|&i| batch.schema().field(i).name() != "wall_s")
        .collect();
    crate::common::without_file_metadata(batch.project(&keep).unwrap())
}

#[test]
fn simulate_gives_the_rows_a_run_writes_bit_for_bit_on_any_thread_count() {
    // Half the cases fail (RK4 far above its stability limit): their rows
    // carry status and error, as in a run.
    let text = format!("{SWEEP}waveforms = true\n")
        .replace("step_s = 5e-6\n", "")
        .replace("[grid]\n", "[grid]\nstep_s = [5e-6, 5e-5]\n")
        .replace(
            "defect_amplitude_um = [0, 10]",
            "defect_amplitude_um = [10]",
        );
    let sweep = sweep::Sweep::parse("lib.toml", &text).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    run::run(&sweep, &RunOptions::new(&out, text.clone()).threads(2)).unwrap();
    let written = store::read_tables(&out).unwrap();
    assert_eq!(written.cases.num_rows(), 4);
    assert_eq!(written.failed, 2);
    let unit = |t: &arrow::array::RecordBatch, col: &str| {
        t.schema()
            .field_with_name(col)
            .unwrap()
            .metadata()
            .get("unit")
            .cloned()
    };
    assert_eq!(unit(&written.cases, "load_n").as_deref(), Some("N"));
    assert_eq!(
        unit(&written.spectra.clone().unwrap(), "freq_hz").as_deref(),
        Some("Hz")
    );
    assert!(written.poincare.is_none());

    for threads in [1, 2, 3] {
        let sim = run::simulate(&sweep, &run::SimulateOptions::new().threads(threads)).unwrap();
        assert!(!sim.interrupted);
        assert_eq!(sim.failed, written.failed);
        assert_eq!(
            values(&sim.cases),
            values(&written.cases),
            "{threads} threads"
        );
        for (a, b) in [
            (&sim.spectra, &written.spectra),
            (&sim.waveforms, &written.waveforms),
        ] {
            let (a, b) = (a.as_ref().unwrap(), b.as_ref().unwrap());
            assert!(a.num_rows() > 0);
            assert_eq!(values(a), values(b), "{threads} threads");
        }
        assert_eq!(unit(&sim.cases, "speed_rpm").as_deref(), Some("rpm"));
    }
    // Nothing on disk: the folder holds what the run wrote, and only that.
    let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert_eq!(left.len(), 1);
}

#[test]
fn simulate_tells_its_sink_and_stops_on_its_flag() {
    use raceway::events::{Event, Events};
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::{Arc, Mutex};

    #[derive(Default)]
    struct Record {
        seen: Mutex<Vec<String>>,
        stop: Arc<AtomicBool>,
    }
    impl Events for Record {
        fn event(&self, e: &Event<'_>) {
            let name = match e {
                Event::SimulationStarted { cases, .. } => format!("started {cases}"),
                Event::CaseDone { .. } => {
                    self.stop.store(true, Ordering::Relaxed);
                    "done".into()
                }
                Event::CasesEnded { .. } => "ended".into(),
                _ => return,
            };
            self.seen.lock().unwrap().push(name);
        }
    }
    let text = SWEEP.replace(
        "speed_rpm = [600, 1200]",
        "speed_rpm = [600, 700, 800, 900, 1000, 1100, 1200, 1300]",
    );
    let sweep = sweep::Sweep::parse("lib.toml", &text).unwrap();
    let sink = Arc::new(Record::default());
    let opts = run::SimulateOptions::new()
        .threads(1)
        .stop(Arc::clone(&sink.stop))
        .events(sink.clone());
    let sim = run::simulate(&sweep, &opts).unwrap();
    assert!(sim.interrupted);
    let n = sim.cases.num_rows();
    assert!((1..16).contains(&n), "{n} of 16 cases ran before the stop");
    let seen = sink.seen.lock().unwrap().clone();
    assert_eq!(seen.first().map(String::as_str), Some("started 16"));
    assert_eq!(seen.last().map(String::as_str), Some("ended"));
    assert_eq!(seen.iter().filter(|s| *s == "done").count(), n);
}
