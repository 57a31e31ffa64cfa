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
//! [`PERIOD_TOLERANCE_RELATIVE`] × the peak-to-peak y and ẏ of the ring over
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
/// the record.
///
/// Chosen from the defaults (e = 0, RK4 at 1 µs, 1 s record): periodic
/// responses repeat (worst of y, ẏ) to 1e-8 (300 rpm, 10 µm), 6e-7
/// (1200 rpm, 10 µm) and 1.3e-5 (600 rpm, 20 µm, where impacts make the
/// integration noisier; this shrinks with the step, so it is numerical),
/// while the non-periodic 1200 rpm responses at 20 and 40 µm differ by
/// ≥ 9e-5 from one period to the next whatever the step. A much coarser step than the default can
/// push a periodic impacting response over the tolerance.
pub const PERIOD_TOLERANCE_RELATIVE: f64 = 4e-5;

/// Longest period looked for, in forcing periods.
pub const MAX_PERIOD: usize = 8;

/// Samples the section from a stream of internal samples.
#[derive(Clone, Debug)]
pub struct SectionSampler {
    start_time_s: f64,
    period_s: f64,
    /// Section points (x, y, ẋ, ẏ).
    points: Vec<[f64; 4]>,
    /// Ring motion range over all samples: min and max of x, y, ẋ, ẏ.
    min: [f64; 4],
    max: [f64; 4],
}

impl SectionSampler {
    /// Section at t = start + k·period for k = 0, 1, ….
    pub fn new(start_time_s: f64, period_s: f64) -> SectionSampler {
        SectionSampler {
            start_time_s,
            period_s,
            points: Vec::new(),
            min: [f64::INFINITY; 4],
            max: [f64::NEG_INFINITY; 4],
        }
    }

    /// Time of the next section point, s.
    pub fn next_time_s(&self) -> f64 {
        self.start_time_s + self.points.len() as f64 * self.period_s
    }

    /// Adds the section point (x, y, ẋ, ẏ) at [`SectionSampler::next_time_s`].
    pub fn push_point(&mut self, point: [f64; 4]) {
        self.points.push(point);
    }

    /// Widens the record's motion range with one sample (x, y, ẋ, ẏ).
    pub fn record_range(&mut self, state: [f64; 4]) {
        for ((lo, hi), v) in self.min.iter_mut().zip(&mut self.max).zip(state) {
            *lo = lo.min(v);
            *hi = hi.max(v);
        }
    }

    /// The section points so far.
    pub fn points(&self) -> &[[f64; 4]] {
        &self.points
    }

    /// Classifies the section.
    pub fn periodicity(&self) -> Periodicity {
        let pts = &self.points;
        let spread_y_m = pts.iter().map(|p| p[1]).fold(f64::NEG_INFINITY, f64::max)
            - pts.iter().map(|p| p[1]).fold(f64::INFINITY, f64::min);
        let range_disp = self.max[1] - self.min[1];
        let range_vel = self.max[3] - self.min[3];
        let tol_disp = PERIOD_TOLERANCE_RELATIVE * range_disp.max(1e-15);
        let tol_vel = PERIOD_TOLERANCE_RELATIVE * range_vel.max(1e-12);
        let mut response_period = 0;
        for p in 1..=MAX_PERIOD {
            if pts.len() < 2 * p + 1 {
                break;
            }
            let repeats = (0..pts.len() - p).all(|k| {
                let (a, b) = (pts[k], pts[k + p]);
                (a[1] - b[1]).abs() <= tol_disp && (a[3] - b[3]).abs() <= tol_vel
            });
            if repeats {
                response_period = p as u32;
                break;
            }
        }
        Periodicity {
            response_period,
            poincare_spread_um: if pts.is_empty() {
                f64::NAN
            } else {
                spread_y_m * 1e6
            },
            section_points: pts.len(),
        }
    }
}

/// The verdict on one response.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Periodicity {
    /// 1..=8 when the section repeats with that period, 0 otherwise.
    pub response_period: u32,
    /// Spread (max − min) of the section's y values, µm.
    pub poincare_spread_um: f64,
    /// Number of section points.
    pub section_points: usize,
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    /// The section of x = y = cos(ωt) + b cos(ωt/p).
    fn section_of(period_s: f64, p: f64, b: f64, duration_s: f64) -> SectionSampler {
        let w = 2.0 * PI / period_s;
        let mut s = SectionSampler::new(0.0, period_s);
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
