//! Evaluates the right-hand side in a loop, for profilers:
//! `cargo build --release -p raceway-core --example rhs_loop && valgrind --tool=callgrind target/release/examples/rhs_loop`.
use std::hint::black_box;

use raceway_core::equilibrium;
use raceway_core::model::InertialBearing;
use raceway_core::ode::OdeSystem;
use raceway_core::{BallModel, CaseParams, CaseSpec};

fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .map_or(1_000_000, |s| s.parse().unwrap());
    let params = CaseParams::new(CaseSpec::paper_table1(1200.0)).unwrap();
    let eq = equilibrium::solve(&params).unwrap();
    let model = InertialBearing::new(&params);
    let y = eq.initial_state(BallModel::Inertial);
    let mut dy = vec![0.0; y.len()];
    let t0 = std::time::Instant::now();
    for i in 0..n {
        model.rhs(
            black_box(i as f64 * 1e-6),
            black_box(&y),
            black_box(&mut dy),
        );
    }
    let dt = t0.elapsed().as_secs_f64();
    println!("{:.1} ns per rhs ({})", dt / n as f64 * 1e9, dy[3]);
}
