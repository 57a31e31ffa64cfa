//! Shards: one of N deterministic, work-balanced parts of a sweep's case
//! list (`--shard K/N`; choosing K and N is the runner's, [`crate::run::shard`]).
//!
//! Each case gets an estimated cost (integration steps times the degrees of
//! freedom of its ball model, see [`cost`]); cases are dealt out longest
//! first, each to the shard with the least work so far (ties: the lower
//! case_id, the lower shard). The split depends only on the sweep file and
//! N, so every shard computes the same assignment independently.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use serde::{Deserialize, Serialize};

use crate::sweep::Sweep;
use crate::sweep::keys::{self, Value};

/// Shard `index` of `count` (counting from 0).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Shard {
    /// 0-based index.
    pub index: usize,
    /// Number of shards.
    pub count: usize,
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// Estimated relative cost of case `id`: integration steps (simulated time
/// over the RK4 step; for the adaptive method, one step per internal sample)
/// times the state size (2 + n_balls for inertial balls, 2 for massless ones,
/// plus the per-ball contact work of both).
pub fn cost(sweep: &Sweep, id: usize) -> f64 {
    let v = sweep.case_values(id);
    let real = |name: &str| match keys::index(name).map(|i| &v[i]) {
        Some(Value::Real(x)) => *x,
        Some(Value::Count(n)) => *n as f64,
        _ => 0.0,
    };
    let word = |name: &str| match keys::index(name).map(|i| &v[i]) {
        Some(Value::Choice(s)) => *s,
        _ => "",
    };
    let time = real("settle_s") + real("record_s");
    let steps = if word("method") == "rk4" && real("step_s") > 0.0 {
        time / real("step_s")
    } else {
        time * real("sample_rate_hz") * real("oversample").max(1.0)
    };
    let n_balls = real("n_balls");
    let per_step = if word("balls") == "massless" {
        2.0 + n_balls
    } else {
        2.0 + 3.0 * n_balls
    };
    let c = steps * per_step;
    if c.is_finite() && c > 0.0 { c } else { 1.0 }
}

/// [`cost`] of a validated case (the same units, from its parameters and
/// solver settings rather than the sweep's values).
pub fn case_cost(case: &crate::sweep::Case) -> f64 {
    use raceway_core::{BallModel, Method};
    let c = &case.config;
    let time = c.settle_s + c.record_s;
    let steps = match c.method {
        Method::Rk4 { step_s } if step_s > 0.0 => time / step_s,
        _ => time * c.sample_rate_hz * (c.oversample.max(1) as f64),
    };
    let spec = case.params.spec();
    let n_balls = spec.n_balls as f64;
    let per_step = match spec.balls {
        BallModel::Massless => 2.0 + n_balls,
        BallModel::Inertial => 2.0 + 3.0 * n_balls,
    };
    // Not clamped as `cost` is for the split: an absurd simulated time
    // stays absurd (the run-time bound refuses it).
    let cost = steps * per_step;
    if cost > 0.0 { cost } else { 1.0 }
}

/// The case ids of every shard of `count`, each list ascending.
pub fn split(sweep: &Sweep, count: usize) -> Vec<Vec<usize>> {
    let mut order: Vec<(f64, usize)> = (0..sweep.case_count)
        .map(|id| (cost(sweep, id), id))
        .collect();
    order.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    // Loads are positive floats: their bit patterns order like the values.
    let mut heap: BinaryHeap<Reverse<(u64, usize)>> =
        (0..count).map(|s| Reverse((0u64, s))).collect();
    let mut shards = vec![Vec::new(); count];
    for (c, id) in order {
        let Some(Reverse((load, s))) = heap.pop() else {
            break;
        };
        shards[s].push(id);
        heap.push(Reverse(((f64::from_bits(load) + c).to_bits(), s)));
    }
    for s in &mut shards {
        s.sort_unstable();
    }
    shards
}

/// The case ids of one shard, ascending.
pub fn ids(sweep: &Sweep, shard: Shard) -> Vec<usize> {
    split(sweep, shard.count).swap_remove(shard.index)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn split_covers_every_case_once_and_balances_slow_cases() {
        // Long inertial records are the slow ones; one axis orders them all
        // at the end of the case list.
        let text = "name = \"s\"\n[model]\nspeed_rpm = 600\n[grid]\nballs = [\"massless\", \"inertial\"]\n\
                    record_s = [0.1, 0.2, 0.4, 0.8]\ndefect_amplitude_um = [0, 5, 10]\n[solver]\nstep_s = 5e-6\n\
                    sample_rate_hz = 5000\noversample = 4\n";
        let sweep = Sweep::parse("s.toml", text).unwrap();
        for n in [1, 2, 3, 4, 7] {
            let shards = split(&sweep, n);
            let mut all: Vec<usize> = shards.concat();
            all.sort_unstable();
            assert_eq!(all, (0..sweep.case_count).collect::<Vec<_>>());
            let loads: Vec<f64> = shards
                .iter()
                .map(|s| s.iter().map(|&i| cost(&sweep, i)).sum())
                .collect();
            let max = loads.iter().copied().fold(0.0, f64::max);
            let total: f64 = loads.iter().sum();
            let biggest = (0..sweep.case_count)
                .map(|i| cost(&sweep, i))
                .fold(0.0, f64::max);
            // LPT bound: no shard exceeds the mean by more than one case.
            assert!(max <= total / n as f64 + biggest, "n={n} loads={loads:?}");
            assert_eq!(split(&sweep, n), shards, "deterministic");
        }
        assert!(
            cost(&sweep, 23) > cost(&sweep, 11),
            "inertial costs more than massless"
        );
        assert!(
            cost(&sweep, 11) > cost(&sweep, 0),
            "longer records cost more"
        );
    }
}
