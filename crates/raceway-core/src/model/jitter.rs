//! Ball jitter (MODEL.md §11): ball j's angle is θ_j(t) + ε_j(t), with ε_j
//! piecewise linear between knots t_k = k T_c′ (T_c′ = 2π/ω_c′, the slipped
//! cage period; t = 0 the start of the settle), ε_j(t_0) = 0 and
//! ε_j(t_k) = σ_θ z_{j,k} for k ≥ 1, σ_θ = (σ/100)(2π/n_b), z_{j,k} standard
//! normal deviates clipped to [−3, 3]. The knots are drawn once per case,
//! before integrating (knot by knot, ball by ball, from the case's
//! `signal_seed`); the loop only interpolates.

use crate::model::lanes::BALL_CHUNK;
use crate::model::params::CaseParams;
use crate::random::{NormalDeviates, Stream};

/// A case's jitter knots.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct BallJitter {
    /// 1/T_c′, knots per second.
    knots_per_s: f64,
    /// The last segment's index (the knot count less 2): a time past the
    /// last knot extrapolates the last segment.
    last_segment: usize,
    /// Entries per knot: n_b rounded up to a multiple of [`BALL_CHUNK`], so
    /// that the lone case's ball passes load whole passes (padding zeros).
    stride: usize,
    /// ε_j(t_k), rad, at `k * stride + j`.
    offsets_rad: Vec<f64>,
}

impl BallJitter {
    /// The knots of `params` for a run of `duration_s` (settle and record)
    /// from t = 0; `None` without jitter (σ = 0).
    pub(crate) fn new(params: &CaseParams, duration_s: f64) -> Option<BallJitter> {
        let s = params.spec();
        if s.ball_jitter_percent == 0.0 {
            return None;
        }
        let n = s.n_balls;
        let sigma_rad = s.ball_jitter_percent / 100.0 * (std::f64::consts::TAU / n as f64);
        let cage_period_s = std::f64::consts::TAU / params.ball_kinematics().cage_speed_rad_s;
        // Knots 0 ..= K − 1 cover [0, duration] with one to spare (the
        // integrator's last stages may look a step past the end).
        let knots = (duration_s / cage_period_s).ceil() as usize + 2;
        let stride = n.div_ceil(BALL_CHUNK) * BALL_CHUNK;
        let mut offsets_rad = vec![0.0; knots * stride];
        let mut deviates = NormalDeviates::new(s.signal_seed, Stream::Jitter);
        for k in 1..knots {
            for j in 0..n {
                offsets_rad[k * stride + j] = sigma_rad * deviates.next().clamp(-3.0, 3.0);
            }
        }
        Some(BallJitter {
            knots_per_s: 1.0 / cage_period_s,
            last_segment: knots - 2,
            stride,
            offsets_rad,
        })
    }

    /// The segment of `t_s` and the fraction into it: u = t/T_c′,
    /// k = ⌊u⌋ (at most the last segment), f = u − k.
    #[inline(always)]
    pub(crate) fn segment(&self, t_s: f64) -> (usize, f64) {
        let u = t_s * self.knots_per_s;
        let k = (u.max(0.0) as usize).min(self.last_segment);
        (k, u - k as f64)
    }

    /// The knot values at the ends of segment `k`, padded per
    /// [`BALL_CHUNK`].
    #[inline(always)]
    pub(crate) fn knots(&self, k: usize) -> (&[f64], &[f64]) {
        let at = k * self.stride;
        (
            &self.offsets_rad[at..at + self.stride],
            &self.offsets_rad[at + self.stride..at + 2 * self.stride],
        )
    }

    /// ε_j at fraction `f` of a segment with knot values `e0`, `e1`:
    /// e0 + f (e1 − e0), rad.
    #[inline(always)]
    pub(crate) fn interpolate(e0: f64, e1: f64, f: f64) -> f64 {
        e0 + f * (e1 - e0)
    }

    /// ε_j(t), rad.
    #[inline(always)]
    pub(crate) fn offset_rad(&self, t_s: f64, j: usize) -> f64 {
        let (k, f) = self.segment(t_s);
        let (e0, e1) = self.knots(k);
        Self::interpolate(e0[j], e1[j], f)
    }
}

/// (cos, sin) of θ + ε from (cos θ, sin θ) and (cos ε, sin ε): the
/// rotation c cos ε − s sin ε, s cos ε + c sin ε (element-wise, the same
/// operations for a lone ball and a lane).
#[inline(always)]
pub(crate) fn rotate(c: f64, s: f64, ce: f64, se: f64) -> (f64, f64) {
    (c * ce - s * se, s * ce + c * se)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::params::CaseSpec;

    fn jittered(sigma: f64, seed: u64) -> CaseParams {
        let mut s = CaseSpec::paper_table1(1200.0);
        s.ball_jitter_percent = sigma;
        s.signal_seed = seed;
        CaseParams::new(s).expect("valid")
    }

    #[test]
    fn knots_start_at_zero_and_have_the_stated_spread() {
        let p = jittered(2.0, 5);
        let j = BallJitter::new(&p, 100.0).expect("jitter");
        let n = p.spec().n_balls;
        let sigma_rad = 0.02 * std::f64::consts::TAU / n as f64;
        assert!(j.knots(0).0.iter().all(|&e| e == 0.0));
        let all: Vec<f64> = (1..=j.last_segment + 1)
            .flat_map(|k| {
                let at = k * j.stride;
                j.offsets_rad[at..at + n].to_vec()
            })
            .collect();
        let rms = (all.iter().map(|e| e * e).sum::<f64>() / all.len() as f64).sqrt();
        // About 5600 deviates: the rms within 4 % (its standard error is
        // 1/√(2N) = 0.9 %), and none beyond 3 σ_θ (the clip).
        assert!((rms / sigma_rad - 1.0).abs() < 0.04, "{rms} vs {sigma_rad}");
        assert!(all.iter().all(|e| e.abs() <= 3.0 * sigma_rad));
        assert!(
            j.offsets_rad
                .chunks(j.stride)
                .all(|row| row[n..].iter().all(|&e| e == 0.0))
        );
    }

    #[test]
    fn the_offset_is_linear_between_knots_and_hits_them() {
        let p = jittered(1.0, 1);
        let j = BallJitter::new(&p, 1.0).expect("jitter");
        let period = 1.0 / j.knots_per_s;
        let (e0, e1) = j.knots(2);
        let (a, b) = (e0[3], e1[3]);
        assert_eq!(j.offset_rad(2.0 * period, 3), a);
        let mid = j.offset_rad(2.5 * period, 3);
        assert!((mid - 0.5 * (a + b)).abs() < 1e-15);
        // Past the last knot: the last segment, extrapolated.
        let far = j.offset_rad(1e3, 0);
        assert!(far.is_finite());
    }

    #[test]
    fn no_jitter_no_table_and_the_seed_decides() {
        assert!(BallJitter::new(&jittered(0.0, 3), 1.0).is_none());
        let a = BallJitter::new(&jittered(1.0, 3), 1.0);
        assert_eq!(a, BallJitter::new(&jittered(1.0, 3), 1.0));
        assert_ne!(a, BallJitter::new(&jittered(1.0, 4), 1.0));
    }
}
