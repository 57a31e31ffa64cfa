//! Is the response periodic? A stroboscopic Poincaré section of the inner
//! ring's state, sampled once per forcing period (1/BPFO) over the record.
//!
//! The section points are computed by the integrator itself at the exact
//! section times (RK4: a partial step from the last grid point; adaptive:
//! its dense output), so their error is the integration error. (Cubic
//! Hermite interpolation between the 5 µs internal samples was tried and
//! rejected: the ball resonances make its error about 1e-11 m, which hides
//! the difference between periodic and weakly chaotic responses.)
//!
//! A response of period p repeats every p section points. The section
//! "repeats" when every point's (y, ẏ) matches the one p later to within
//! [`period_tolerance_relative`] × the peak-to-peak y and ẏ of the ring over
//! the record. Only the load direction is compared: x (the section keeps it)
//! has a much weaker restoring stiffness, and at the default step its
//! integration error after impacts (2e-4 relative at 600 rpm, 20 µm, which
//! falls 20× with a tight adaptive run) is as large as the true
//! non-periodicity at 1200 rpm. `response_period` is the
//! smallest such p in 1..=8 for which at least two full periods fit in the
//! section, else 0 (not periodic, or periodic beyond 8, or too short a
//! record to tell).
//!
//! With an unbalance (e > 0) the shaft frequency, incommensurate with BPFO,
//! modulates the section: the flag then says whether the response is
//! periodic at the ball-pass period *to within the tolerance*; a weak
//! unbalance whose modulation stays below it still reads as period 1, and a
//! strong one reads 0 (quasi-periodic), as a once-per-revolution section
//! would not repeat either.

/// Tolerance of a repeat, relative to the ring's peak-to-peak motion over
/// the record, for RK4 at 1 µs or finer and for the adaptive method.
///
/// Measured on MODEL.md §8's cases (e = 0, the pointwise profile, 1 s
/// record, RK4 at 1 µs): the periodic responses repeat (worst of y, ẏ over
/// the record) to 5e-9 – 6e-7 at 10 µm and 1.3e-5 at 600 rpm, 20 µm
/// (impacts make the integration noisier), while the non-periodic 1200 rpm
/// responses at 20 and 40 µm differ by at least 2.0e-4 and 9.4e-5 at every
/// period 1..=8.
pub const PERIOD_TOLERANCE_RELATIVE: f64 = 4e-5;

/// The repeat tolerance at the default RK4 step of 2.5 µs (MODEL.md §6),
/// relative.
pub const PERIOD_TOLERANCE_RELATIVE_AT_2_5_US: f64 = 9.3e-5;

/// The repeat tolerance for RK4 at `step_s` (`None`: the adaptive method),
/// relative: [`PERIOD_TOLERANCE_RELATIVE`] up to 1 µs,
/// [`PERIOD_TOLERANCE_RELATIVE_AT_2_5_US`] from 2.5 µs, geometric
/// interpolation between (tol = 4e-5 · (9.3e-5 / 4e-5)^(ln(h/1 µs) / ln 2.5)).
///
/// Why it grows with the step (measured by `cargo run --release -p
/// raceway-core --example periodicity`, MODEL.md §8's cases, e = 0, the
/// pointwise profile, 1 s record): the numerical part of a periodic
/// impacting response's repeat error grows with the step (600 rpm, 20 µm:
/// 1.3e-5 at 1 µs, 8.7e-5 at 2.5 µs, about h²: the step grid falls at a
/// different phase of each impact), while the non-periodic responses' does
/// not (the smallest over periods 1..=8: 1200 rpm, 40 µm: 9.4e-5 at 1 µs,
/// 1.0e-4 at 2.5 µs; 1200 rpm, 20 µm: 2.0e-4 and 1.4e-4). At 1 µs the
/// tolerance has 2–3× on either side; at 2.5 µs the periodic and the
/// weakest non-periodic response are only 1.15× apart, and 9.3e-5 is their
/// geometric mean: the flag gives at 2.5 µs the verdicts it gives at 1 µs
/// on all of §8's cases (tested in `tests/physics.rs`), but an impacting
/// response near that level is better judged at 1 µs. Beyond 2.5 µs a
/// periodic impacting response may read 0.
pub fn period_tolerance_relative(step_s: Option<f64>) -> f64 {
    const FINE_STEP_S: f64 = 1e-6;
    const DEFAULT_STEP_S: f64 = 2.5e-6;
    match step_s {
        Some(h) if h >= DEFAULT_STEP_S => PERIOD_TOLERANCE_RELATIVE_AT_2_5_US,
        Some(h) if h > FINE_STEP_S => {
            let fraction = (h / FINE_STEP_S).ln() / (DEFAULT_STEP_S / FINE_STEP_S).ln();
            PERIOD_TOLERANCE_RELATIVE
                * (PERIOD_TOLERANCE_RELATIVE_AT_2_5_US / PERIOD_TOLERANCE_RELATIVE).powf(fraction)
        }
        _ => PERIOD_TOLERANCE_RELATIVE,
    }
}

/// Longest period looked for, in forcing periods.
pub const MAX_PERIOD: usize = 8;

/// Samples the section from a stream of internal samples.
#[derive(Clone, Debug)]
pub(crate) struct SectionSampler {
    start_time_s: f64,
    period_s: f64,
    /// A repeat's tolerance, relative (see [`period_tolerance_relative`]).
    tolerance_relative: f64,
    /// Section points (x, y, ẋ, ẏ).
    points: Vec<[f64; 4]>,
    /// Ring motion range over all samples: min and max of x, y, ẋ, ẏ.
    min: [f64; 4],
    max: [f64; 4],
}

impl SectionSampler {
    /// Section at t = start + k·period for k = 0, 1, …, judged with
    /// `tolerance_relative` (see [`period_tolerance_relative`]).
    pub(crate) fn new(start_time_s: f64, period_s: f64, tolerance_relative: f64) -> SectionSampler {
        SectionSampler {
            start_time_s,
            period_s,
            tolerance_relative,
            points: Vec::new(),
            min: [f64::INFINITY; 4],
            max: [f64::NEG_INFINITY; 4],
        }
    }

    /// Time of the next section point, s.
    pub(crate) fn next_time_s(&self) -> f64 {
        self.start_time_s + self.points.len() as f64 * self.period_s
    }

    /// Adds the section point (x, y, ẋ, ẏ) at [`SectionSampler::next_time_s`].
    pub(crate) fn push_point(&mut self, point: [f64; 4]) {
        self.points.push(point);
    }

    /// Widens the record's motion range with one sample (x, y, ẋ, ẏ).
    pub(crate) fn record_range(&mut self, state: [f64; 4]) {
        for ((lo, hi), v) in self.min.iter_mut().zip(&mut self.max).zip(state) {
            *lo = lo.min(v);
            *hi = hi.max(v);
        }
    }

    /// The section points so far.
    pub(crate) fn points(&self) -> &[[f64; 4]] {
        &self.points
    }

    /// The worst repeat error of the section at period `p` (in forcing
    /// periods): max over k of |y_k − y_{k+p}| / range(y) and
    /// |ẏ_k − ẏ_{k+p}| / range(ẏ), the ranges being the ring's peak-to-peak
    /// motion over the record (dimensionless). `None` when fewer than two
    /// full periods fit in the section.
    pub(crate) fn repeat_error(&self, p: usize) -> Option<f64> {
        let pts = &self.points;
        if p == 0 || pts.len() < 2 * p + 1 {
            return None;
        }
        let range_disp = (self.max[1] - self.min[1]).max(1e-15);
        let range_vel = (self.max[3] - self.min[3]).max(1e-12);
        Some((0..pts.len() - p).fold(0.0_f64, |worst, k| {
            let (a, b) = (pts[k], pts[k + p]);
            worst
                .max((a[1] - b[1]).abs() / range_disp)
                .max((a[3] - b[3]).abs() / range_vel)
        }))
    }

    /// Classifies the section: the smallest p in 1..=[`MAX_PERIOD`] whose
    /// [`SectionSampler::repeat_error`] is at most the sampler's tolerance.
    pub(crate) fn periodicity(&self) -> Periodicity {
        let pts = &self.points;
        let spread_y_m = pts.iter().map(|p| p[1]).fold(f64::NEG_INFINITY, f64::max)
            - pts.iter().map(|p| p[1]).fold(f64::INFINITY, f64::min);
        // NaN where the section is too short, which no tolerance accepts.
        let repeat_errors: [f64; MAX_PERIOD] =
            std::array::from_fn(|i| self.repeat_error(i + 1).unwrap_or(f64::NAN));
        let response_period = repeat_errors
            .iter()
            .position(|&e| e <= self.tolerance_relative)
            .map_or(0, |i| i as u32 + 1);
        Periodicity {
            response_period,
            poincare_spread_um: if pts.is_empty() {
                f64::NAN
            } else {
                spread_y_m * 1e6
            },
            section_points: pts.len(),
            repeat_errors,
        }
    }
}

/// The verdict on one response.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Periodicity {
    /// 1..=8 when the section repeats with that period, 0 otherwise.
    pub(crate) response_period: u32,
    /// Spread (max − min) of the section's y values, µm.
    pub(crate) poincare_spread_um: f64,
    /// Number of section points.
    pub(crate) section_points: usize,
    /// [`SectionSampler::repeat_error`] at periods 1..=[`MAX_PERIOD`] (NaN
    /// where the section is too short): how close the response is to the
    /// tolerance.
    pub(crate) repeat_errors: [f64; MAX_PERIOD],
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    /// The section of x = y = cos(ωt) + b cos(ωt/p).
    fn section_of(period_s: f64, p: f64, b: f64, duration_s: f64) -> SectionSampler {
        let w = 2.0 * PI / period_s;
        let mut s = SectionSampler::new(0.0, period_s, PERIOD_TOLERANCE_RELATIVE);
        let f = |t: f64| (w * t).cos() + b * (w * t / p).cos();
        let df = |t: f64| -w * (w * t).sin() - b * w / p * (w * t / p).sin();
        for i in 0..10_000 {
            let t = duration_s * i as f64 / 10_000.0;
            s.record_range([f(t), f(t), df(t), df(t)]);
        }
        while s.next_time_s() <= duration_s {
            let t = s.next_time_s();
            s.push_point([f(t), f(t), df(t), df(t)]);
        }
        s
    }

    #[test]
    fn the_tolerance_grows_from_1_to_2_5_us_and_no_further() {
        assert_eq!(period_tolerance_relative(None), PERIOD_TOLERANCE_RELATIVE);
        assert_eq!(
            period_tolerance_relative(Some(0.5e-6)),
            PERIOD_TOLERANCE_RELATIVE
        );
        assert_eq!(
            period_tolerance_relative(Some(1e-6)),
            PERIOD_TOLERANCE_RELATIVE
        );
        let at_default = period_tolerance_relative(Some(2.5e-6));
        assert_eq!(at_default, PERIOD_TOLERANCE_RELATIVE_AT_2_5_US);
        assert_eq!(period_tolerance_relative(Some(5e-6)), at_default);
        // Geometric between: 1.25 µs is 24 % of the way in ln h.
        let between = period_tolerance_relative(Some(1.25e-6));
        let expected = 4e-5 * (9.3e-5_f64 / 4e-5).powf(1.25_f64.ln() / 2.5_f64.ln());
        assert!(
            (between - expected).abs() < 1e-18,
            "{between:e} vs {expected:e}"
        );
        assert!(PERIOD_TOLERANCE_RELATIVE < between && between < at_default);
    }

    #[test]
    fn period_one_two_and_incommensurate() {
        let (t, d) = (1.0 / 48.7, 2.0);
        assert_eq!(section_of(t, 1.0, 0.0, d).periodicity().response_period, 1);
        let p2 = section_of(t, 2.0, 0.3, d).periodicity();
        assert_eq!(p2.response_period, 2);
        assert!((p2.poincare_spread_um - 0.6e6).abs() < 1.0);
        let p3 = section_of(t, 3.0, 0.3, d).periodicity();
        assert_eq!(p3.response_period, 3);
        // An incommensurate modulation never repeats.
        let q = section_of(t, 2f64.sqrt() * 1.7, 0.3, d).periodicity();
        assert_eq!(q.response_period, 0);
        assert_eq!(q.section_points, (d / t).floor() as usize + 1);
    }
}
