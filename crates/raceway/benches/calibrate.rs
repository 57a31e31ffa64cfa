//! Calibration benchmark: `cargo bench -p raceway --bench calibrate`.
//!
//! Runs `sweeps/paper-calibration.toml` (its shipped budget) in this
//! process on 1 thread and on all threads, and prints the wall time,
//! evaluations per second and cases per second (each evaluation runs the
//! file's four measured rows as one batch of four cases, one per SIMD
//! lane), the objective and the fitted values. The fit is the same on any
//! thread count (tested in `tests/it/calibrate.rs`).

use std::path::Path;
use std::sync::atomic::AtomicBool;

use raceway::calibrate::{self, CalibrateOptions};

fn main() {
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../sweeps/paper-calibration.toml");
    let (cal, _) = calibrate::load(&file).expect("the shipped calibration is valid");
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    println!(
        "## Calibration: sweeps/paper-calibration.toml (budget {})",
        cal.fit.budget
    );
    println!();
    println!("| threads | wall s | evaluations | evaluations/s | cases/s | objective |");
    println!("|---|---|---|---|---|---|");
    let mut last = None;
    for threads in [1, cores] {
        let stop = AtomicBool::new(false);
        let outcome = calibrate::calibrate(&cal, &CalibrateOptions::new(threads), &stop)
            .expect("the calibration runs");
        let n = outcome.evaluations();
        println!(
            "| {threads} | {:.1} | {n} | {:.1} | {:.1} | {:.4e} |",
            outcome.wall_s,
            n as f64 / outcome.wall_s,
            (n * cal.rows.len()) as f64 / outcome.wall_s,
            outcome.fit().best().objective
        );
        last = Some(outcome);
    }
    let outcome = last.expect("one run");
    println!();
    for (p, x) in cal
        .params
        .iter()
        .zip(calibrate::output::fitted_values(&cal, &outcome))
    {
        println!("{} = {x:.6e}", p.name());
    }
    if let Some(g) = outcome.fit().best().gain {
        println!("sensor_gain = {g:.6e} (closed form)");
    }
}
