//! Hooks for this crate's own benchmarks and profiling examples
//! (`benches/core.rs`, `examples/rhs_loop.rs`): they time the batch's
//! evaluation, which is internal. Not part of the API: hidden from the
//! docs, and free to change.

use crate::model::batch::{BearingBatch, LaneModel};
use crate::model::equilibrium::solve_static_equilibrium;
use crate::model::params::CaseParams;
use crate::solve::ode::OdeSystem;

/// `cases` in the `L` lanes of one batch, the system the batched recording
/// loop steps (component i of lane l at `y[i·L + l]`), and its state with
/// each lane at its case's static equilibrium.
///
/// # Panics
///
/// When the cases cannot share a batch (different ball models, ball counts,
/// pedestal or sensor), or an equilibrium does not converge.
pub fn batch_at_equilibrium<const L: usize>(
    cases: [&CaseParams; L],
) -> (impl OdeSystem + std::fmt::Debug, Vec<f64>) {
    let batch = BearingBatch::new(cases.map(LaneModel::new))
        .expect("cases of one ball model, ball count, pedestal and sensor");
    let mut y = vec![0.0; batch.dim()];
    for (l, params) in cases.into_iter().enumerate() {
        let eq = solve_static_equilibrium(params).expect("the equilibrium converges");
        batch.insert_lane(&mut y, l, &eq.initial_state_of(params));
    }
    (batch, y)
}
