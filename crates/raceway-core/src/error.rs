//! Structured errors of the solver crate.

use std::fmt;

use thiserror::Error;

/// Displays a quantity with at most 5 significant digits in scientific
/// notation, trailing zeros trimmed (1.6666666666666669e-6 → 1.6667e-6,
/// 1.25e-6 → 1.25e-6), for messages.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Short(pub(crate) f64);

impl fmt::Display for Short {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if !self.0.is_finite() || self.0 == 0.0 {
            return write!(f, "{}", self.0);
        }
        let s = format!("{:.4e}", self.0);
        let (mantissa, exponent) = s.split_once('e').expect("scientific format has an e");
        let mantissa = if mantissa.contains('.') {
            mantissa.trim_end_matches('0').trim_end_matches('.')
        } else {
            mantissa
        };
        write!(f, "{mantissa}e{exponent}")
    }
}

/// A step to suggest, s: every digit it needs to be read back as the very
/// same f64 (so that a suggested step passes the check it came from), and
/// "1/N s" when it is the reciprocal of a whole number, as the divisors of
/// 1/(q f_sr) are for integer rates.
#[derive(Clone, Copy, Debug)]
pub(crate) struct StepValue(pub(crate) f64);

impl fmt::Display for StepValue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        // `{:e}` without a precision writes the shortest round-trip digits.
        write!(f, "{:e} s", self.0)?;
        let n = (1.0 / self.0).round();
        if self.0 > 0.0 && (1.0..1e15).contains(&n) && (1.0 / self.0 - n).abs() <= 1e-9 * n {
            write!(f, " (1/{n:.0} s)")?;
        }
        Ok(())
    }
}

/// A parameter outside its physical range, from [`crate::CaseParams::new`].
#[derive(Clone, Debug, Error, PartialEq)]
#[non_exhaustive]
pub enum ParamError {
    /// The value is NaN or infinite.
    #[error("{field} = {value} is not a finite number")]
    NotFinite {
        /// Field name as spelled in the spec struct.
        field: &'static str,
        /// The offending value.
        value: f64,
    },
    /// The value violates a bound.
    #[error("{field} = {value} is out of range: {requirement}{note}")]
    OutOfRange {
        /// Field name as spelled in the spec struct.
        field: &'static str,
        /// The offending value, in the field's SI unit.
        value: f64,
        /// The bound, with its values in SI units (so that a caller can
        /// state it in its own units).
        requirement: Requirement,
        /// Why, in words (" (0 is a healthy bearing)"), or "".
        note: &'static str,
    },
    /// The value of one setting needs another setting that is not there.
    #[error("{field} conflicts with {other}: {requirement}")]
    Conflict {
        /// Field name as spelled in the spec struct.
        field: &'static str,
        /// The field it needs or contradicts.
        other: &'static str,
        /// What is needed, in words.
        requirement: String,
    },
}

/// What a parameter must satisfy. Bounds are in the SI unit of the field
/// they bound (radians for angles). The runner states them in its own
/// units; [`Requirement`]'s `Display` states them in SI.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum Requirement {
    /// value > bound.
    Above(f64),
    /// value >= bound.
    AtLeast(f64),
    /// value <= bound.
    AtMost(f64),
    /// value in the interval from `low` to `high`, ends included when closed.
    Within {
        /// Lower end.
        low: f64,
        /// Upper end.
        high: f64,
        /// Whether `low` itself is allowed.
        low_closed: bool,
        /// Whether `high` itself is allowed.
        high_closed: bool,
    },
    /// value > the value of another field of the same unit.
    Exceeds {
        /// The other field, as spelled in the spec struct.
        other: &'static str,
        /// Its value, SI.
        other_value: f64,
    },
    /// n_b balls of diameter d_b fit on the pitch circle: n_b d_b < π D_p
    /// (the value is n_b).
    BallsFit {
        /// d_b, m.
        ball_diameter_m: f64,
        /// D_p, m.
        pitch_diameter_m: f64,
    },
    /// With the ball-centre path, the defect arc widened by the path's
    /// margins must be no wider than the ball spacing 2π/n_b.
    ArcWithPathMargins {
        /// The widened arc, rad.
        window_rad: f64,
        /// 2π/n_b, rad.
        spacing_rad: f64,
    },
    /// With ball jitter (MODEL.md §11), the defect's window (the arc, plus
    /// the ball path's margins with `defect_path = "ball"`) widened by six
    /// jitter standard deviations (two neighbours each up to 3 σ_θ) must be
    /// no wider than the ball spacing, so that one ball at a time meets it.
    ArcWithJitter {
        /// The widened window, rad.
        window_rad: f64,
        /// 2π/n_b, rad.
        spacing_rad: f64,
    },
}

impl fmt::Display for Requirement {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Requirement::Above(b) => write!(f, "must be > {b}"),
            Requirement::AtLeast(b) => write!(f, "must be >= {b}"),
            Requirement::AtMost(b) => write!(f, "must be <= {b}"),
            Requirement::Within {
                low,
                high,
                low_closed,
                high_closed,
            } => write!(
                f,
                "must be in {}{low}, {high}{}",
                if *low_closed { '[' } else { '(' },
                if *high_closed { ']' } else { ')' }
            ),
            Requirement::Exceeds { other, other_value } => {
                write!(f, "must exceed {other} = {other_value}")
            }
            Requirement::BallsFit {
                ball_diameter_m,
                pitch_diameter_m,
            } => write!(
                f,
                "balls of {ball_diameter_m} m do not fit on a pitch circle of {pitch_diameter_m} m \
                 (need n_b d_b < π D_p)"
            ),
            Requirement::ArcWithPathMargins {
                window_rad,
                spacing_rad,
            } => write!(
                f,
                "with defect_path = \"ball\" the arc plus the ball path's margins \
                 ({window_rad:.4} rad) must be no wider than the ball spacing \
                 2π/n_b = {spacing_rad:.4} rad: use a smaller arc or defect_path = \"pointwise\""
            ),
            Requirement::ArcWithJitter {
                window_rad,
                spacing_rad,
            } => write!(
                f,
                "with ball jitter the defect's window plus six jitter deviations \
                 ({window_rad:.4} rad) must be no wider than the ball spacing \
                 2π/n_b = {spacing_rad:.4} rad: use a smaller arc or less jitter"
            ),
        }
    }
}

impl ParamError {
    /// The name of the offending field.
    pub fn field(&self) -> &'static str {
        match self {
            ParamError::NotFinite { field, .. }
            | ParamError::OutOfRange { field, .. }
            | ParamError::Conflict { field, .. } => field,
        }
    }
}

/// Why one case could not produce a result.
#[derive(Clone, Debug, Error, PartialEq)]
#[non_exhaustive]
pub enum CaseError {
    /// Invalid physical parameters.
    #[error("invalid parameter: {0}")]
    Params(#[from] ParamError),
    /// Invalid solver settings.
    #[error("invalid solver setting {field} = {value}: {requirement}")]
    Solver {
        /// Setting name as in [`crate::SolverConfig`].
        field: &'static str,
        /// The offending value.
        value: f64,
        /// What is allowed.
        requirement: String,
    },
    /// The fixed step does not divide the internal sample period 1/(q f_sr).
    #[error(
        "step_s = {} s does not divide the internal sample period {} \
         (1/(oversample × sample_rate_hz)); nearest steps that do: {} and {}",
        Short(*step_s), StepValue(*sample_period_s), StepValue(*nearest_below_s), StepValue(*nearest_above_s)
    )]
    StepDoesNotDivide {
        /// The requested step, s.
        step_s: f64,
        /// 1/(q f_sr), s.
        sample_period_s: f64,
        /// The largest dividing step below the request, s.
        nearest_below_s: f64,
        /// The smallest dividing step above the request, s.
        nearest_above_s: f64,
    },
    /// The fixed step is longer than the internal sample period.
    #[error(
        "step_s = {} s is longer than the internal sample period {} \
         (1/(oversample × sample_rate_hz)), which it must divide; the largest valid step is \
         {}, and the explicit-RK stability limit for this bearing is about {} s",
        Short(*step_s), StepValue(*sample_period_s), StepValue(*sample_period_s), Short(*stability_limit_s)
    )]
    StepExceedsSamplePeriod {
        /// The requested step, s.
        step_s: f64,
        /// 1/(q f_sr), s.
        sample_period_s: f64,
        /// Estimate of the largest stable step, s.
        stability_limit_s: f64,
    },
    /// Newton's method for the static equilibrium did not converge.
    #[error(
        "static equilibrium did not converge after {iterations} Newton iterations \
         (force residual {} N)",
        Short(*residual_n)
    )]
    Equilibrium {
        /// Iterations spent.
        iterations: usize,
        /// Remaining force residual, N.
        residual_n: f64,
    },
    /// The integration diverged (non-finite or unphysical state).
    #[error(
        "integration diverged at t = {time_s:.6} s with step {} s: {reason}; the \
         explicit-RK stability limit for this stiffness is about {} s; {advice}",
        Short(*step_s), Short(*stability_limit_s)
    )]
    Diverged {
        /// Simulated time of detection, s.
        time_s: f64,
        /// Step in use, s.
        step_s: f64,
        /// Estimate of the largest stable step, s.
        stability_limit_s: f64,
        /// A step that should work, s (fixed step: one that divides the
        /// sample period, half the limit or less).
        suggested_step_s: f64,
        /// What was seen.
        reason: String,
        /// What to change.
        advice: String,
    },
    /// The adaptive integrator could not meet its tolerance.
    #[error(
        "adaptive step size fell to {} s at t = {time_s:.6} s without meeting the \
         tolerance (a state that is diverging or not finite does this too); loosen rtol or \
         check the parameters",
        Short(*step_s)
    )]
    StepSizeUnderflow {
        /// Simulated time, s.
        time_s: f64,
        /// Step at failure, s.
        step_s: f64,
    },
    /// The adaptive integrator took more steps than allowed.
    #[error("adaptive integrator exceeded {max_steps} steps at t = {time_s:.6} s")]
    TooManySteps {
        /// The limit.
        max_steps: u64,
        /// Simulated time, s.
        time_s: f64,
    },
    /// The caller's stop flag was set while the case was integrating
    /// ([`crate::Workspace::set_stop`]): the case has no result and is not
    /// a failure (run again, it gives its result).
    #[error(
        "stopped at t = {time_s:.6} s of {end_s:.6} s simulated (a stop was asked for; \
         the case has no result)"
    )]
    Stopped {
        /// Simulated time reached, s.
        time_s: f64,
        /// The case's last sample time, s (settle and record).
        end_s: f64,
    },
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn short_trims_to_five_significant_digits() {
        assert_eq!(Short(1.6666666666666669e-6).to_string(), "1.6667e-6");
        assert_eq!(Short(1.25e-6).to_string(), "1.25e-6");
        assert_eq!(Short(5e-6).to_string(), "5e-6");
        assert_eq!(Short(-2.0e3).to_string(), "-2e3");
        assert_eq!(Short(f64::INFINITY).to_string(), "inf");
    }
}
