//! The solver settings of a case (MODEL.md §6) and the checks made on them
//! before anything integrates: ranges, the step dividing the internal sample
//! period, and the RK4 stability estimate at the equilibrium.

use crate::error::CaseError;
use crate::model::equilibrium::{Equilibrium, solve_static_equilibrium};
use crate::model::params::{BallModel, CaseParams};

/// The integration method and its accuracy setting.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Method {
    /// Classical RK4 at a fixed step that divides 1/(q f_sr).
    Rk4 {
        /// Step, s.
        step_s: f64,
    },
    /// Dormand–Prince 5(4) with dense output. The absolute tolerance of each
    /// state component is rtol × its scale (1 µm for displacements, 1 mm/s
    /// for velocities; see [`crate::model::bearing::state_scales`]).
    Adaptive {
        /// Relative tolerance.
        rtol: f64,
    },
}

impl Method {
    /// The name used in sweep files and output columns.
    pub fn name(&self) -> &'static str {
        match self {
            Method::Rk4 { .. } => "rk4",
            Method::Adaptive { .. } => "adaptive",
        }
    }
}

/// Integration and recording settings (MODEL.md §6): start from
/// [`SolverConfig::contract_defaults`] and change fields (the struct is
/// `#[non_exhaustive]`, so a setting added later keeps its default).
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub struct SolverConfig {
    /// Integrator.
    pub method: Method,
    /// Simulated time integrated and discarded before the record, s.
    pub settle_s: f64,
    /// Length of the record, s.
    pub record_s: f64,
    /// Recorded sample rate f_sr, Hz.
    pub sample_rate_hz: f64,
    /// Internal oversampling factor q (anti-aliasing).
    pub oversample: usize,
    /// Return the recorded signals in [`crate::CaseResult::signals`].
    pub keep_signals: bool,
    /// Return the spectra in [`crate::CaseResult::spectrum`].
    pub keep_spectrum: bool,
}

impl SolverConfig {
    /// MODEL.md §6: RK4 at 2.5 µs (the cheapest step that holds rms,
    /// kurtosis and the envelope line to 1e-4 at 300 and 1200 rpm), 0.1 s
    /// settle, 1 s record at 20 kHz, q = 10.
    pub fn contract_defaults() -> SolverConfig {
        SolverConfig {
            method: Method::Rk4 { step_s: 2.5e-6 },
            settle_s: 0.1,
            record_s: 1.0,
            sample_rate_hz: 20_000.0,
            oversample: 10,
            keep_signals: false,
            keep_spectrum: false,
        }
    }

    /// N = round(record_s × f_sr).
    pub fn record_len(&self) -> usize {
        (self.record_s * self.sample_rate_hz).round() as usize
    }

    /// Bytes a worker's [`crate::Workspace`] holds while it runs one batch
    /// of cases with these settings (for a memory estimate before a sweep
    /// runs). With N = [`SolverConfig::record_len`] and q N internal samples:
    /// each case of the batch (L = [`crate::lanes`] for RK4, which is batched;
    /// 1 for the adaptive method) records ÿ and ẍ at q N samples (16 q N
    /// bytes each), and the decimator's real FFT of length q N holds its
    /// input and half-spectrum (16 q N); the inverse of length N, the
    /// recorded ÿ and ẍ, and the spectrum plan (window, input, squared
    /// signal, analytic signal and scratch, two half-length spectra) hold
    /// about 96 N. So (L + 1) · 16 q N + 96 N; measured peak RSS grows by
    /// 81 bytes per internal sample per thread with L = 4 (BENCHMARKS.md),
    /// against 80 here.
    pub fn workspace_bytes(&self) -> u64 {
        let n = self.record_len() as u64;
        let internal = n * self.oversample as u64;
        let lanes = match self.method {
            Method::Rk4 { .. } => crate::lanes() as u64,
            Method::Adaptive { .. } => 1,
        };
        16 * internal * (lanes + 1) + 96 * n
    }

    /// Bytes the [`crate::CaseResult`] of one case holds beyond its fixed
    /// part: the spectra (two half-length f64 vectors, 8 N bytes) when kept,
    /// the signals (ÿ and ẍ, 16 N) when kept, and the Poincaré section
    /// (one point per BPFO period, far fewer than N / 64: bounded by N / 8
    /// bytes).
    pub fn result_bytes(&self) -> u64 {
        let n = self.record_len() as u64;
        let spectra = if self.keep_spectrum { 8 * (n + 2) } else { 0 };
        let signals = if self.keep_signals { 16 * n } else { 0 };
        1024 + spectra + signals + n / 8
    }

    /// The internal sample period 1/(q f_sr), s.
    pub fn internal_period_s(&self) -> f64 {
        1.0 / (self.oversample as f64 * self.sample_rate_hz)
    }

    /// Checks these settings for `params` without running anything: the
    /// ranges of every setting and, for RK4, that the step divides the
    /// internal sample period (the error names the nearest steps that do,
    /// or the largest valid step and the stability limit). The same checks
    /// run at the start of [`crate::simulate()`]; a runner calls this to reject a
    /// sweep before any case runs.
    pub fn check(&self, params: &CaseParams) -> Result<(), CaseError> {
        self.validate()?;
        if let Method::Rk4 { step_s } = self.method {
            let eq = solve_static_equilibrium(params)?;
            steps_per_period(
                step_s,
                self.internal_period_s(),
                stability_limit_s(params, &eq),
            )?;
        }
        Ok(())
    }

    /// The name of the setting an error of [`SolverConfig::check`] is about
    /// (as spelled in sweep files), if any.
    pub fn error_setting(error: &CaseError) -> Option<&'static str> {
        match error {
            CaseError::Solver { field, .. } => Some(field),
            CaseError::StepDoesNotDivide { .. } | CaseError::StepExceedsSamplePeriod { .. } => {
                Some("step_s")
            }
            _ => None,
        }
    }

    pub(super) fn validate(&self) -> Result<(), CaseError> {
        let bad = |field: &'static str, value: f64, requirement: &str| CaseError::Solver {
            field,
            value,
            requirement: requirement.to_string(),
        };
        if !(self.sample_rate_hz.is_finite() && self.sample_rate_hz > 0.0) {
            return Err(bad("sample_rate_hz", self.sample_rate_hz, "must be > 0"));
        }
        if !(self.record_s.is_finite() && self.record_s > 0.0) {
            return Err(bad("record_s", self.record_s, "must be > 0"));
        }
        if self.record_len() < 64 {
            return Err(bad(
                "record_s",
                self.record_s,
                "record_s × sample_rate_hz must give at least 64 samples",
            ));
        }
        if self.record_len() > 50_000_000 {
            return Err(bad(
                "record_s",
                self.record_s,
                "at most 5e7 recorded samples",
            ));
        }
        if !(self.settle_s.is_finite() && self.settle_s >= 0.0) {
            return Err(bad("settle_s", self.settle_s, "must be >= 0"));
        }
        if self.oversample == 0 || self.oversample > 1000 {
            return Err(bad(
                "oversample",
                self.oversample as f64,
                "must be in 1..=1000",
            ));
        }
        match self.method {
            Method::Rk4 { step_s } => {
                if !(step_s.is_finite() && step_s > 0.0) {
                    return Err(bad("step_s", step_s, "must be > 0"));
                }
            }
            Method::Adaptive { rtol } => {
                if !(rtol.is_finite() && (1e-14..=1e-1).contains(&rtol)) {
                    return Err(bad("rtol", rtol, "must be in [1e-14, 0.1]"));
                }
            }
        }
        Ok(())
    }
}

/// RK4 stability boundary on the imaginary axis, |hλ| ≤ 2√2.
pub(super) const RK4_STABILITY_RADIUS: f64 = 2.828;

/// Largest physically meaningful displacement: a tenth of the ball diameter.
pub(super) fn displacement_bound_m(params: &CaseParams) -> f64 {
    0.1 * params.spec().ball_diameter_m
}

/// Estimate of RK4's largest stable step for the stiffness at the
/// equilibrium: 2√2/ω_max with ω_max² the largest of (k_i + k_o)/m_b over
/// the balls (inertial) and Σ k_j / m_s for the ring, k = dQ/dδ = 1.5 K^{2/3} Q^{1/3}.
pub(super) fn stability_limit_s(params: &CaseParams, eq: &Equilibrium) -> f64 {
    let s = params.spec();
    let h = params.hertz();
    let k = |kk: f64, q: f64| 1.5 * kk.powf(2.0 / 3.0) * q.max(0.0).cbrt();
    let mut omega_sq_max = 0.0f64;
    let mut ring_k = 0.0;
    for (&qi, &qo) in eq.inner_load_n.iter().zip(&eq.outer_load_n) {
        match s.balls {
            BallModel::Inertial => {
                let (ki, ko) = (k(h.inner_n_per_m15, qi), k(h.outer_n_per_m15, qo));
                omega_sq_max = omega_sq_max.max((ki + ko) / s.ball_mass_kg);
                if ki + ko > 0.0 {
                    ring_k += ki * ko / (ki + ko);
                }
            }
            BallModel::Massless => ring_k += k(h.series_n_per_m15, qi),
        }
    }
    omega_sq_max = omega_sq_max.max(ring_k / s.shaft_mass_kg);
    if omega_sq_max == 0.0 {
        // No contact at equilibrium (no load): estimate from one ball
        // carrying its centrifugal force or 1 N, whichever is larger.
        let q = params.centrifugal_force_n().max(1.0);
        let stiff = match s.balls {
            BallModel::Inertial => {
                (k(h.inner_n_per_m15, q) + k(h.outer_n_per_m15, q)) / s.ball_mass_kg
            }
            BallModel::Massless => k(h.series_n_per_m15, q) / s.shaft_mass_kg,
        };
        omega_sq_max = stiff;
    }
    if omega_sq_max > 0.0 {
        RK4_STABILITY_RADIUS / omega_sq_max.sqrt()
    } else {
        f64::INFINITY
    }
}

/// The step m = P/h must be a whole number (to 1e-9 relative).
pub(super) fn steps_per_period(
    step_s: f64,
    period_s: f64,
    stability_limit_s: f64,
) -> Result<u64, CaseError> {
    let ratio = period_s / step_s;
    let m = ratio.round();
    if m >= 1.0 && (ratio - m).abs() <= 1e-9 * ratio {
        return Ok(m as u64);
    }
    if ratio < 1.0 {
        return Err(CaseError::StepExceedsSamplePeriod {
            step_s,
            sample_period_s: period_s,
            stability_limit_s,
        });
    }
    Err(CaseError::StepDoesNotDivide {
        step_s,
        sample_period_s: period_s,
        nearest_below_s: period_s / ratio.ceil(),
        nearest_above_s: period_s / ratio.floor(),
    })
}

/// Which instructions the recording loops may use. Every level does the
/// same IEEE operations in the same order (no FMA contraction), so results
/// do not depend on it; only speed and the batch width do.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum Simd {
    /// The widest this CPU has (detected at run time).
    Best,
    /// AVX-512F where the CPU has it (8 cases per batch), else the next
    /// level down.
    Avx512,
    /// AVX2 where the CPU has it (4 cases per batch), else the baseline.
    Avx2,
    /// The build's baseline only (SSE2 on x86-64; 2 cases per batch).
    Baseline,
}

impl Simd {
    /// The level that runs: the one asked for, capped by what this CPU has
    /// (never [`Simd::Best`]).
    pub fn resolve(self) -> Simd {
        #[cfg(target_arch = "x86_64")]
        {
            let avx512 = || std::arch::is_x86_feature_detected!("avx512f");
            let avx2 = || std::arch::is_x86_feature_detected!("avx2");
            match self {
                Simd::Best | Simd::Avx512 if avx512() => Simd::Avx512,
                Simd::Best | Simd::Avx512 | Simd::Avx2 if avx2() => Simd::Avx2,
                _ => Simd::Baseline,
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            let _ = self;
            Simd::Baseline
        }
    }

    /// Cases per batch at [`Simd::resolve`]'s level: one per f64 lane of a
    /// register (8 with AVX-512F, 4 with AVX2, 2 on the baseline).
    pub fn lanes(self) -> usize {
        match self.resolve() {
            Simd::Avx512 => 8,
            Simd::Avx2 => 4,
            _ => 2,
        }
    }

    /// The levels this CPU has, widest first (for tests and benchmarks).
    pub fn available() -> Vec<Simd> {
        let mut levels: Vec<Simd> = [Simd::Avx512, Simd::Avx2, Simd::Baseline]
            .map(Simd::resolve)
            .to_vec();
        levels.dedup();
        levels
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn levels_resolve_down_and_widths_follow() {
        let levels = Simd::available();
        assert_eq!(levels[0], Simd::Best.resolve());
        assert_eq!(levels.last(), Some(&Simd::Baseline));
        // Widest first, each level its own width, none twice.
        let widths: Vec<usize> = levels.iter().map(|l| l.lanes()).collect();
        assert!(
            widths.windows(2).all(|w| w[0] > w[1]),
            "{levels:?}: {widths:?}"
        );
        for level in &levels {
            assert_eq!(level.resolve(), *level);
            let expected = match level {
                Simd::Avx512 => 8,
                Simd::Avx2 => 4,
                _ => 2,
            };
            assert_eq!(level.lanes(), expected);
        }
        assert_eq!(Simd::Baseline.resolve(), Simd::Baseline);
        assert_eq!(crate::lanes(), Simd::Best.lanes());
        // Asking for more than the CPU has gives what it has.
        assert!(Simd::Avx512.lanes() <= Simd::Best.lanes());
    }
}
