//! Sweep-level benchmark of `raceway`:
//! `cargo bench -p raceway --bench sweep` (add `-- --quick` for one repeat
//! and a 2 000-case memory sweep instead of 20 000).
//!
//! Prints, as medians over repeated runs:
//! - the wall time of a `raceway run` process on a one-case sweep at the
//!   defaults (the paper's case at 1200 rpm, RK4 2.5 µs, 1 s record);
//! - throughput (cases/s) of a 64-case sweep at the default solver
//!   settings (8 speeds × 8 loads) and of `sweeps/doe-example.toml`, on 1
//!   thread and on all threads, and the parallel efficiency (speed-up /
//!   threads);
//! - the peak resident memory (`peak_rss_mib` of summary.json) of a
//!   200-, a 20 000- and a 40 000-case sweep with short records, which must
//!   not grow with the case count.
//!
//! The throughput runs call the library ([`raceway::run::run`]) in this
//! process; the memory runs start the binary, one process each, since a
//! process's peak resident memory only grows.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

const BINARY: &str = env!("CARGO_BIN_EXE_raceway");

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Runs `sweep` into `out` in this process; returns the wall time, s.
fn run_in_process(sweep: &Path, out: &Path, threads: usize) -> f64 {
    let _ = std::fs::remove_dir_all(out);
    let (sweep, text) = raceway::sweep::load_with_text(sweep).expect("a valid sweep");
    let mut opts = raceway::run::RunOptions::new(out, text);
    opts.threads = threads;
    let start = Instant::now();
    let report = raceway::run::run(&sweep, &opts).expect("raceway runs");
    let wall = start.elapsed().as_secs_f64();
    assert_eq!(report.failed, 0, "cases failed in {}", out.display());
    wall
}

/// Runs `sweep` into `out` in a `raceway` process of its own; returns the
/// wall time, s, and the summary.
fn run(sweep: &Path, out: &Path, threads: usize) -> (f64, serde_json::Value) {
    let _ = std::fs::remove_dir_all(out);
    let start = Instant::now();
    let status = Command::new(BINARY)
        .arg("run")
        .arg(sweep)
        .arg("--out")
        .arg(out)
        .arg("--threads")
        .arg(threads.to_string())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .status()
        .expect("raceway runs");
    let wall = start.elapsed().as_secs_f64();
    assert!(
        status.success(),
        "raceway run {} failed: {status}",
        sweep.display()
    );
    let summary = std::fs::read_to_string(out.join("summary.json")).expect("summary.json");
    (wall, serde_json::from_str(&summary).expect("valid JSON"))
}

fn memory_sweep(dir: &Path, name: &str, speeds: usize, loads: usize, amplitudes: usize) -> PathBuf {
    let path = dir.join(format!("{name}.toml"));
    let text = format!(
        "name = \"{name}\"\n\
         [grid]\n\
         speed_rpm = {{ start = 300, stop = 1500, num = {speeds} }}\n\
         load_n = {{ start = 500, stop = 1500, num = {loads} }}\n\
         defect_amplitude_um = {{ start = 0, stop = 20, num = {amplitudes} }}\n\
         [solver]\n\
         method = \"rk4\"\nstep_s = 1e-6\nsettle_s = 0.005\nrecord_s = 0.01\n\
         [output]\nspectra = true\nspectra_max_hz = 2000\n"
    );
    std::fs::write(&path, text).expect("write sweep");
    path
}

fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    let repeats = if quick { 1 } else { 3 };
    let all_threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let dir = tempfile::tempdir().expect("temp dir");
    let doe = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../sweeps/doe-example.toml");

    let one = dir.path().join("one-case.toml");
    std::fs::write(&one, "name = \"one-case\"\n[model]\nspeed_rpm = 1200\n").expect("write");
    let walls: Vec<f64> = (0..repeats.max(3))
        .map(|_| run(&one, &dir.path().join("one"), 1).0)
        .collect();
    println!(
        "## One case: `raceway run` on a one-case sweep at the defaults, whole process, median of {}\n\n{:.1} ms\n",
        walls.len(),
        median(walls) * 1e3
    );

    let default_64 = dir.path().join("default-64.toml");
    std::fs::write(
        &default_64,
        "name = \"default-64\"\n[grid]\n\
         speed_rpm = { start = 300, stop = 1350, num = 8 }\n\
         load_n = { start = 500, stop = 2250, num = 8 }\n",
    )
    .expect("write");
    for (label, sweep, cases) in [
        (
            "a 64-case sweep at the default solver settings",
            &default_64,
            64.0,
        ),
        ("sweeps/doe-example.toml (36 cases)", &doe, 36.0),
    ] {
        println!("## Sweep throughput: {label}, median of {repeats}\n");
        println!("| threads | wall s | cases/s | ms per case-thread |");
        println!("|---|---|---|---|");
        let mut rate = Vec::new();
        for threads in [1, all_threads] {
            let walls: Vec<f64> = (0..repeats)
                .map(|_| run_in_process(sweep, &dir.path().join("tp"), threads))
                .collect();
            let wall = median(walls);
            rate.push(cases / wall);
            println!(
                "| {threads} | {wall:.2} | {:.2} | {:.1} |",
                cases / wall,
                wall * 1e3 * threads as f64 / cases
            );
        }
        println!(
            "\nparallel efficiency on {all_threads} threads: {:.1} %\n",
            100.0 * rate[1] / rate[0] / all_threads as f64
        );
    }

    // Full: 200, 20 000 and 40 000 cases (the last shows the plateau:
    // the final spectra file buffers one row group of at most 262 144 rows,
    // which 20 000 cases of 21 bins already fill).
    let sizes: Vec<(&str, (usize, usize, usize))> = if quick {
        vec![("mem-200", (10, 5, 4)), ("mem-big", (20, 10, 10))]
    } else {
        vec![
            ("mem-200", (10, 5, 4)),
            ("mem-big", (50, 20, 20)),
            ("mem-bigger", (100, 20, 20)),
        ]
    };
    println!(
        "## Peak resident memory (short records: 0.01 s at 20 kHz, spectra on), {all_threads} threads\n"
    );
    println!("| cases | wall s | peak RSS MiB |");
    println!("|---|---|---|");
    for (name, (s, l, a)) in sizes {
        let sweep = memory_sweep(dir.path(), name, s, l, a);
        let (wall, summary) = run(&sweep, &dir.path().join(name), all_threads);
        let peak = summary["peak_rss_mib"].as_f64().unwrap_or(f64::NAN);
        println!("| {} | {wall:.1} | {peak:.1} |", s * l * a);
    }
}
