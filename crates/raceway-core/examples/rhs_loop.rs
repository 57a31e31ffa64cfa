//! Evaluates the right-hand side in a loop, for profilers:
//! `cargo build --release -p raceway-core --example rhs_loop && valgrind --tool=callgrind target/release/examples/rhs_loop [N] [batch]`.
//! With `batch`, each call evaluates a batch of LANES cases (the figure
//! printed is per case).
use std::hint::black_box;

use raceway_core::bench_support::batch_at_equilibrium;
use raceway_core::model::{InertialBearing, solve_static_equilibrium};
use raceway_core::solve::OdeSystem;
use raceway_core::{BallModel, CaseParams, CaseSpec};

/// Cases per batch call (an AVX2 register's width).
const LANES: usize = 4;

fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .map_or(1_000_000, |s| s.parse().unwrap());
    let batched = std::env::args().nth(2).as_deref() == Some("batch");
    let params = CaseParams::new(CaseSpec::paper_table1(1200.0)).unwrap();
    let eq = solve_static_equilibrium(&params).unwrap();
    let y = eq.initial_state(BallModel::Inertial);
    let t0 = std::time::Instant::now();
    let (per_case, last) = if batched {
        let (batch, yb) = batch_at_equilibrium::<LANES>([&params; LANES]);
        let mut dyb = vec![0.0; batch.dim()];
        for i in 0..n / LANES {
            batch.rhs(
                black_box(i as f64 * 1e-6),
                black_box(&yb),
                black_box(&mut dyb),
            );
        }
        (n / LANES * LANES, dyb[3 * LANES])
    } else {
        let model = InertialBearing::new(&params);
        let mut dy = vec![0.0; y.len()];
        for i in 0..n {
            model.rhs(
                black_box(i as f64 * 1e-6),
                black_box(&y),
                black_box(&mut dy),
            );
        }
        (n, dy[3])
    };
    let dt = t0.elapsed().as_secs_f64();
    println!(
        "{:.1} ns per case-rhs over {per_case} ({last})",
        dt / per_case as f64 * 1e9
    );
}
