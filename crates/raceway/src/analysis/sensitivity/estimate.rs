//! Sensitivity estimators on plain blocks of model outputs: first-order,
//! total and second-order Sobol indices of a Saltelli design, Morris
//! elementary effects, and percentile bootstrap intervals. Knows nothing of
//! bearings, sweeps or files.
//!
//! With f_A, f_B, f_AB^i, f_BA^i the outputs at the rows of the blocks
//! A, B, AB^i (A with column i from B) and BA^i (B with column i from A),
//! over the base points j in a set J (all of them, or a bootstrap
//! resample), and V the variance of f_A ∪ f_B:
//!
//! - first order (Saltelli et al. 2010): S_i = mean(f_B (f_AB^i − f_A)) / V
//! - total (Jansen 1999): S_Ti = mean((f_A − f_AB^i)²) / (2V)
//! - second order (Saltelli 2002): S_ij = mean(f_BA^i f_AB^j − f_A f_B) / V
//!   − S_i − S_j
//!
//! The outputs are centred by their mean over f_A ∪ f_B first (the indices
//! are invariant under a shift; the products are better conditioned).
//! Morris: the elementary effect of a step that moves parameter i by Δ is
//! (f(after) − f(before)) / Δ; μ is their mean, μ* the mean of their
//! absolute values and σ their standard deviation (n − 1).

use crate::sweep::sample::Rng;

/// The outputs of one feature on a Saltelli design's blocks, base point j
/// at index j of each.
#[derive(Clone, Debug, PartialEq)]
pub struct Blocks {
    /// f(A_j).
    pub a: Vec<f64>,
    /// f(B_j).
    pub b: Vec<f64>,
    /// f(AB_j^i) at `ab[i][j]`.
    pub ab: Vec<Vec<f64>>,
    /// f(BA_j^i) at `ba[i][j]` (empty without second order).
    pub ba: Vec<Vec<f64>>,
}

/// Sobol indices of one feature.
#[derive(Clone, Debug, PartialEq)]
pub struct SobolIndices {
    /// S_i.
    pub first: Vec<f64>,
    /// S_Ti.
    pub total: Vec<f64>,
    /// S_ij for i < j, in the order (0,1), (0,2), …, (1,2), … (empty
    /// without second order).
    pub second: Vec<f64>,
}

/// The pairs (i, j), i < j, in [`SobolIndices::second`]'s order.
pub fn pairs(k: usize) -> Vec<(usize, usize)> {
    (0..k)
        .flat_map(|i| (i + 1..k).map(move |j| (i, j)))
        .collect()
}

impl Blocks {
    /// The base points.
    pub fn len(&self) -> usize {
        self.a.len()
    }

    /// No base point.
    pub fn is_empty(&self) -> bool {
        self.a.is_empty()
    }

    /// The parameters.
    pub fn k(&self) -> usize {
        self.ab.len()
    }

    /// The sample variance (1/n) of f_A ∪ f_B over the base points `idx`,
    /// and their mean.
    fn mean_variance(&self, idx: &[usize]) -> (f64, f64) {
        let n = 2.0 * idx.len() as f64;
        let mean = idx.iter().map(|&j| self.a[j] + self.b[j]).sum::<f64>() / n;
        let var = idx
            .iter()
            .map(|&j| (self.a[j] - mean).powi(2) + (self.b[j] - mean).powi(2))
            .sum::<f64>()
            / n;
        (mean, var)
    }

    /// The indices over the base points `idx` (None when the output does
    /// not vary over them: V = 0).
    pub fn indices(&self, idx: &[usize], centre: f64) -> Option<SobolIndices> {
        let (_, v) = self.mean_variance(idx);
        if v.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) || idx.is_empty() {
            return None;
        }
        let n = idx.len() as f64;
        let c = |x: f64| x - centre;
        let first: Vec<f64> = self
            .ab
            .iter()
            .map(|ab| {
                idx.iter()
                    .map(|&j| c(self.b[j]) * (ab[j] - self.a[j]))
                    .sum::<f64>()
                    / n
                    / v
            })
            .collect();
        let total: Vec<f64> = self
            .ab
            .iter()
            .map(|ab| {
                idx.iter()
                    .map(|&j| (self.a[j] - ab[j]).powi(2))
                    .sum::<f64>()
                    / n
                    / (2.0 * v)
            })
            .collect();
        let second = if self.ba.is_empty() {
            Vec::new()
        } else {
            pairs(self.k())
                .into_iter()
                .map(|(i, k)| {
                    let vik = idx
                        .iter()
                        .map(|&j| c(self.ba[i][j]) * c(self.ab[k][j]) - c(self.a[j]) * c(self.b[j]))
                        .sum::<f64>()
                        / n
                        / v;
                    vik - first[i] - first[k]
                })
                .collect()
        };
        Some(SobolIndices {
            first,
            total,
            second,
        })
    }

    /// The indices over every base point, centred by their own mean.
    pub fn estimate(&self) -> Option<SobolIndices> {
        let all: Vec<usize> = (0..self.len()).collect();
        let (mean, _) = self.mean_variance(&all);
        self.indices(&all, mean)
    }
}

/// A value and its interval.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Estimate {
    /// The estimate from every base point (or trajectory).
    pub value: f64,
    /// Lower bound of the bootstrap interval (None: no bootstrap).
    pub lo: Option<f64>,
    /// Upper bound.
    pub hi: Option<f64>,
}

/// Sobol indices with bootstrap intervals.
#[derive(Clone, Debug, PartialEq)]
pub struct SobolResult {
    /// S_i.
    pub first: Vec<Estimate>,
    /// S_Ti.
    pub total: Vec<Estimate>,
    /// S_ij, [`pairs`] order.
    pub second: Vec<Estimate>,
    /// Bootstrap resamples left out of the intervals: no variance (every
    /// draw the same base point, or base points with one output value).
    pub dropped: usize,
}

/// The q-quantile (0..=1) of sorted finite values, linear between order
/// statistics (NumPy's default).
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    debug_assert!(!sorted.is_empty());
    let h = q * (sorted.len() - 1) as f64;
    let lo = h.floor() as usize;
    let hi = (lo + 1).min(sorted.len() - 1);
    sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo])
}

/// Percentile interval of `level` (e.g. 0.95) of the values (non-finite
/// ones left out; None when none is finite).
pub fn percentile_interval(values: &[f64], level: f64) -> Option<(f64, f64)> {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let tail = (1.0 - level) / 2.0;
    Some((quantile(&v, tail), quantile(&v, 1.0 - tail)))
}

/// `rounds` resamples with replacement of `n` items, drawn from `seed`.
fn resamples(n: usize, rounds: usize, seed: u64) -> impl Iterator<Item = Vec<usize>> {
    let mut rng = Rng::new(seed);
    (0..rounds).map(move |_| (0..n).map(|_| rng.below(n as u64) as usize).collect())
}

/// Combines the full-sample values with their bootstrap replicates, one
/// column per value (`columns[i][round]`: 8 bytes per resample and value,
/// nothing per resample besides).
fn with_intervals(values: &[f64], columns: &[Vec<f64>], level: f64) -> Vec<Estimate> {
    values
        .iter()
        .enumerate()
        .map(|(i, &value)| {
            let bounds = match columns.get(i) {
                Some(column) if !column.is_empty() => percentile_interval(column, level),
                _ => None,
            };
            Estimate {
                value,
                lo: bounds.map(|b| b.0),
                hi: bounds.map(|b| b.1),
            }
        })
        .collect()
}

/// The Sobol indices of `blocks` with percentile bootstrap intervals of
/// `level` from `rounds` resamples of the base points (seeded; 0 rounds:
/// no intervals). None when the output does not vary.
pub fn sobol(blocks: &Blocks, rounds: usize, level: f64, seed: u64) -> Option<SobolResult> {
    let all: Vec<usize> = (0..blocks.len()).collect();
    let (centre, _) = blocks.mean_variance(&all);
    let est = blocks.indices(&all, centre)?;
    let columns = |n: usize| vec![Vec::with_capacity(rounds); n];
    let mut first = columns(est.first.len());
    let mut total = columns(est.total.len());
    let mut second = columns(est.second.len());
    let mut dropped = 0;
    let push = |cols: &mut [Vec<f64>], values: Option<&[f64]>| {
        for (i, col) in cols.iter_mut().enumerate() {
            col.push(values.map_or(f64::NAN, |v| v[i]));
        }
    };
    for idx in resamples(blocks.len(), rounds, seed) {
        // A resample with no variance (all one point) counts as NaN.
        let r = blocks.indices(&idx, centre);
        if r.is_none() {
            dropped += 1;
        }
        push(&mut first, r.as_ref().map(|r| &r.first[..]));
        push(&mut total, r.as_ref().map(|r| &r.total[..]));
        push(&mut second, r.as_ref().map(|r| &r.second[..]));
    }
    Some(SobolResult {
        first: with_intervals(&est.first, &first, level),
        total: with_intervals(&est.total, &total, level),
        second: with_intervals(&est.second, &second, level),
        dropped,
    })
}

/// The elementary effects of one parameter, one per trajectory.
#[derive(Clone, Debug, PartialEq)]
pub struct MorrisEffects {
    /// μ, the mean effect.
    pub mu: f64,
    /// μ*, the mean absolute effect, with its bootstrap interval.
    pub mu_star: Estimate,
    /// σ, the effects' standard deviation (NaN with one trajectory).
    pub sigma: f64,
}

/// μ, μ* and σ of each parameter from `effects[i][t]`, the effect of
/// parameter i in trajectory t; μ*'s percentile bootstrap interval of
/// `level` from `rounds` resamples of the trajectories (seeded).
pub fn morris(effects: &[Vec<f64>], rounds: usize, level: f64, seed: u64) -> Vec<MorrisEffects> {
    let r = effects.first().map_or(0, Vec::len);
    let mu_star_of = |e: &[f64], idx: &mut dyn Iterator<Item = usize>| {
        let (mut s, mut n) = (0.0, 0usize);
        for t in idx {
            s += e[t].abs();
            n += 1;
        }
        s / n as f64
    };
    // One pass over the resamples (none of them kept), μ* of every
    // parameter from each: 8 bytes per resample and parameter.
    let mut reps: Vec<Vec<f64>> = vec![Vec::with_capacity(rounds); effects.len()];
    for idx in resamples(r, rounds, seed) {
        for (e, col) in effects.iter().zip(reps.iter_mut()) {
            col.push(mu_star_of(e, &mut idx.iter().copied()));
        }
    }
    effects
        .iter()
        .zip(&reps)
        .map(|(e, reps)| {
            let n = e.len() as f64;
            let mu = e.iter().sum::<f64>() / n;
            let sigma = (e.iter().map(|x| (x - mu).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
            let value = mu_star_of(e, &mut (0..e.len()));
            let bounds = if rounds == 0 {
                None
            } else {
                percentile_interval(reps, level)
            };
            MorrisEffects {
                mu,
                mu_star: Estimate {
                    value,
                    lo: bounds.map(|b| b.0),
                    hi: bounds.map(|b| b.1),
                },
                sigma: if e.len() > 1 { sigma } else { f64::NAN },
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sweep::sample::{SaltelliLayout, morris_points, saltelli_points};
    use std::f64::consts::PI;

    /// Ishigami: sin x1 + a sin² x2 + b x3⁴ sin x1 on [−π, π]³.
    fn ishigami(x: &[f64]) -> f64 {
        let (a, b) = (7.0, 0.1);
        x[0].sin() + a * x[1].sin().powi(2) + b * x[2].powi(4) * x[0].sin()
    }

    /// The analytic indices, from the variance decomposition:
    /// V1 = (1 + b π⁴/5)²/2, V2 = a²/8, V13 = b² π⁸ (1/18 − 1/50),
    /// V = V1 + V2 + V13 (+ V3 = V12 = V23 = V123 = 0).
    fn ishigami_analytic() -> ([f64; 3], [f64; 3]) {
        let (a, b) = (7.0f64, 0.1f64);
        let pi4 = PI.powi(4);
        let v1 = (1.0 + b * pi4 / 5.0).powi(2) / 2.0;
        let v2 = a * a / 8.0;
        let v13 = b * b * PI.powi(8) * (1.0 / 18.0 - 1.0 / 50.0);
        let v = v1 + v2 + v13;
        ([v1 / v, v2 / v, 0.0], [(v1 + v13) / v, v2 / v, v13 / v])
    }

    /// The Ishigami function on a Saltelli design of N base points, as the
    /// sensitivity command builds its blocks.
    fn ishigami_blocks(n: usize, second_order: bool) -> Blocks {
        let layout = SaltelliLayout {
            base: n,
            k: 3,
            second_order,
        };
        let unit = saltelli_points(&layout);
        let y: Vec<f64> = unit
            .chunks(3)
            .map(|u| {
                let x: Vec<f64> = u.iter().map(|u| -PI + 2.0 * PI * u).collect();
                ishigami(&x)
            })
            .collect();
        Blocks {
            a: (0..n).map(|j| y[layout.a(j)]).collect(),
            b: (0..n).map(|j| y[layout.b(j)]).collect(),
            ab: (0..3)
                .map(|i| (0..n).map(|j| y[layout.ab(j, i)]).collect())
                .collect(),
            ba: if second_order {
                (0..3)
                    .map(|i| (0..n).map(|j| y[layout.ba(j, i).unwrap()]).collect())
                    .collect()
            } else {
                Vec::new()
            },
        }
    }

    #[test]
    fn ishigami_analytic_values_are_the_published_ones() {
        let (s1, st) = ishigami_analytic();
        let round = |x: f64| (x * 1e4).round() / 1e4;
        assert_eq!(s1.map(round), [0.3139, 0.4424, 0.0]);
        assert_eq!(st.map(round), [0.5576, 0.4424, 0.2437]);
    }

    #[test]
    fn ishigami_indices_are_within_their_intervals_and_002_of_the_truth() {
        let (s1, st) = ishigami_analytic();
        let blocks = ishigami_blocks(4096, true);
        let r = sobol(&blocks, 500, 0.95, 7).unwrap();
        for i in 0..3 {
            for (what, e, truth) in [("S1", r.first[i], s1[i]), ("ST", r.total[i], st[i])] {
                assert!(
                    (e.value - truth).abs() < 0.02,
                    "{what}{i}: {} vs {truth}",
                    e.value
                );
                let (lo, hi) = (e.lo.unwrap(), e.hi.unwrap());
                assert!(
                    lo <= truth && truth <= hi,
                    "{what}{i}: {truth} not in [{lo}, {hi}]"
                );
                assert!(hi - lo < 0.1, "{what}{i}: interval [{lo}, {hi}] too wide");
            }
        }
        // Second order: S13 = V13/V = ST1 − S1 (≈ 0.2437), S12 = S23 = 0.
        let s13 = st[0] - s1[0];
        for ((i, j), e, truth) in pairs(3)
            .into_iter()
            .zip(&r.second)
            .map(|(p, e)| (p, e, if p == (0, 2) { s13 } else { 0.0 }))
        {
            assert!(
                (e.value - truth).abs() < 0.03,
                "S{i}{j}: {} vs {truth}",
                e.value
            );
            assert!(e.lo.unwrap() <= truth && truth <= e.hi.unwrap(), "S{i}{j}");
        }
        // Without the BA blocks the first-order and total indices are the
        // same numbers (the A, B and AB blocks are).
        let plain = sobol(&ishigami_blocks(4096, false), 500, 0.95, 7).unwrap();
        assert_eq!(plain.first, r.first);
        assert_eq!(plain.total, r.total);
        assert!(plain.second.is_empty());
    }

    #[test]
    fn bootstrap_is_seeded_and_zero_rounds_give_no_interval() {
        let blocks = ishigami_blocks(64, false);
        assert_eq!(sobol(&blocks, 50, 0.95, 3), sobol(&blocks, 50, 0.95, 3));
        assert_ne!(sobol(&blocks, 50, 0.95, 3), sobol(&blocks, 50, 0.95, 4));
        let none = sobol(&blocks, 0, 0.95, 3).unwrap();
        assert!(none.first.iter().all(|e| e.lo.is_none() && e.hi.is_none()));
        assert_eq!(
            none.first.iter().map(|e| e.value).collect::<Vec<_>>(),
            blocks.estimate().unwrap().first
        );
    }

    #[test]
    fn an_unused_input_gets_exactly_zero_and_a_constant_output_none() {
        // f = x0 + 2 x1, x2 unused: f(AB^2) = f(A) exactly.
        let layout = SaltelliLayout {
            base: 32,
            k: 3,
            second_order: false,
        };
        let y: Vec<f64> = saltelli_points(&layout)
            .chunks(3)
            .map(|u| u[0] + 2.0 * u[1])
            .collect();
        let n = layout.base;
        let blocks = Blocks {
            a: (0..n).map(|j| y[layout.a(j)]).collect(),
            b: (0..n).map(|j| y[layout.b(j)]).collect(),
            ab: (0..3)
                .map(|i| (0..n).map(|j| y[layout.ab(j, i)]).collect())
                .collect(),
            ba: Vec::new(),
        };
        let r = sobol(&blocks, 200, 0.95, 1).unwrap();
        assert_eq!(r.first[2].value, 0.0);
        assert_eq!(r.total[2].value, 0.0);
        assert_eq!((r.total[2].lo, r.total[2].hi), (Some(0.0), Some(0.0)));
        // Linear, additive, uniform inputs: V = 1/12 + 4/12 = 5/12, so
        // S_0 = ST_0 = (1/12) / V = 1/5 and S_1 = ST_1 = 4/5 (to the
        // design's error at N = 32).
        for (i, truth) in [(0, 0.2), (1, 0.8)] {
            for (what, e) in [("S", r.first[i]), ("ST", r.total[i])] {
                assert!(
                    (e.value - truth).abs() < 0.02,
                    "{what}{i}: {e:?} vs {truth}"
                );
            }
        }
        // Same indices on every machine: the design, the sums and the
        // bootstrap are basic arithmetic (no libm), so the numbers are
        // pinned bit for bit.
        let bits: Vec<String> = [r.first[0], r.first[1], r.total[0], r.total[1]]
            .iter()
            .map(|e| format!("{:?}", (e.value, e.lo, e.hi)))
            .collect();
        assert_eq!(
            bits.join(" "),
            "(0.20267909143855561, Some(0.011775585335077844), Some(0.41324111851148315)) \
             (0.7967384973791497, Some(0.49737947092090173), Some(1.1702060369290914)) \
             (0.19801980198019803, Some(0.12747537678514673), Some(0.30411031669836913)) \
             (0.7920792079207921, Some(0.5075672095269801), Some(1.1855197809059046))"
        );
        // Two base points, the first with one output value: about a
        // quarter of the resamples draw it twice (no variance) and are
        // counted as dropped.
        let two = Blocks {
            a: vec![1.0, 0.0],
            b: vec![1.0, 3.0],
            ab: vec![vec![1.0, 2.0]],
            ba: Vec::new(),
        };
        let r = sobol(&two, 40, 0.95, 1).unwrap();
        assert!(r.dropped > 0 && r.dropped < 40, "{}", r.dropped);
        assert_eq!(sobol(&two, 0, 0.95, 1).unwrap().dropped, 0);
        let flat = Blocks {
            a: vec![1.0; 4],
            b: vec![1.0; 4],
            ab: vec![vec![1.0; 4]],
            ba: Vec::new(),
        };
        assert_eq!(sobol(&flat, 10, 0.95, 1), None);
    }

    #[test]
    fn percentiles_interpolate_like_numpy() {
        let v = [1.0, 2.0, 3.0, 4.0, 5.0];
        assert_eq!(quantile(&v, 0.0), 1.0);
        assert_eq!(quantile(&v, 0.5), 3.0);
        assert_eq!(quantile(&v, 0.25), 2.0);
        assert!((quantile(&v, 0.1) - 1.4).abs() < 1e-12);
        assert_eq!(percentile_interval(&[f64::NAN], 0.9), None);
    }

    /// Morris on f = 10 x0 + 5 x1² + x0 x2 + 0 x3 + 0 x4 (x3, x4 inert).
    #[test]
    fn morris_ranks_the_inert_inputs_last() {
        let k = 5;
        let (unit, layout) = morris_points(20, k, 4, 11);
        let f = |u: &[f64]| 10.0 * u[0] + 5.0 * u[1] * u[1] + u[0] * u[2];
        let y: Vec<f64> = unit.chunks(k).map(f).collect();
        let mut effects = vec![Vec::new(); k];
        for t in 0..layout.trajectories {
            for s in 1..=k {
                let step = layout.steps[t * k + s - 1];
                let (before, after) = (y[t * (k + 1) + s - 1], y[t * (k + 1) + s]);
                effects[step.param].push((after - before) / step.delta);
            }
        }
        assert!(effects.iter().all(|e| e.len() == 20));
        let m = morris(&effects, 200, 0.95, 5);
        let mut order: Vec<usize> = (0..k).collect();
        order.sort_by(|&a, &b| m[b].mu_star.value.total_cmp(&m[a].mu_star.value));
        assert_eq!(&order[..3], &[0, 1, 2], "{m:?}");
        for i in [3, 4] {
            assert_eq!(m[i].mu_star.value, 0.0);
            assert_eq!(m[i].sigma, 0.0);
        }
        // x0's effect is 10 + x2 (between 10 and 11), exactly linear in x0.
        assert!((10.0..=11.0).contains(&m[0].mu), "{:?}", m[0]);
        let (lo, hi) = (m[0].mu_star.lo.unwrap(), m[0].mu_star.hi.unwrap());
        assert!(lo <= m[0].mu_star.value && m[0].mu_star.value <= hi);
    }
}
