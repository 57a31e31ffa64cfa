//! What one case hands back: features, work counters, the starting
//! equilibrium, the Poincaré section, and optionally the recorded signals and
//! spectra.

use crate::signal::features::Features;

/// Work counters of a case.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[non_exhaustive]
pub struct SolverStats {
    /// Accepted integrator steps.
    pub steps: u64,
    /// Rejected steps (adaptive only).
    pub rejected_steps: u64,
    /// Right-hand-side evaluations: the integrator's plus one per internal
    /// sample (the recorded acceleration is evaluated from the equations).
    pub rhs_evals: u64,
}

/// The static equilibrium that started the case.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub struct EquilibriumSummary {
    /// Inner-ring x, µm.
    pub x_um: f64,
    /// Inner-ring y (along the load), µm.
    pub y_um: f64,
    /// Largest ball load, N.
    pub max_ball_load_n: f64,
    /// Newton iterations.
    pub iterations: usize,
}

/// The recorded (anti-aliased, decimated) signals.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub struct RecordedSignals {
    /// f_sr, Hz.
    pub sample_rate_hz: f64,
    /// Simulated time of the first sample, s.
    pub start_time_s: f64,
    /// Inner-ring ẍ, m/s².
    pub accel_x_ms2: Vec<f64>,
    /// Inner-ring ÿ (the vibration signal), m/s².
    pub accel_y_ms2: Vec<f64>,
}

/// The amplitude and squared-envelope spectra of ÿ, bins k = 0..=N/2.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub struct SpectrumOutput {
    /// Bin spacing f_sr / N, Hz: f_k = k × bin_hz.
    pub bin_hz: f64,
    /// Hann amplitude spectrum A_k, m/s².
    pub amp_ms2: Vec<f64>,
    /// Squared-envelope spectrum, (m/s²)².
    pub env_amp_ms2sq: Vec<f64>,
}

impl SpectrumOutput {
    /// The spectra with bins `bin_hz` apart (f_k = k × bin_hz): the Hann
    /// amplitude spectrum `amp_ms2`, m/s², and the squared-envelope spectrum
    /// `env_amp_ms2sq`, (m/s²)², of the same bins.
    pub fn new(bin_hz: f64, amp_ms2: Vec<f64>, env_amp_ms2sq: Vec<f64>) -> SpectrumOutput {
        SpectrumOutput {
            bin_hz,
            amp_ms2,
            env_amp_ms2sq,
        }
    }
}

/// Everything one case produces.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub struct CaseResult {
    /// The features (MODEL.md §7).
    pub features: Features,
    /// Work done.
    pub stats: SolverStats,
    /// The starting equilibrium.
    pub equilibrium: EquilibriumSummary,
    /// The stroboscopic Poincaré section: inner-ring y at each BPFO period
    /// of the record, µm (for bifurcation diagrams).
    pub section_y_um: Vec<f64>,
    /// The section's worst repeat error at 1..=8 forcing periods, relative
    /// to the ring's peak-to-peak motion (what
    /// [`crate::signal::poincare::period_tolerance_relative`] bounds; NaN
    /// where the section is shorter than two periods).
    pub section_repeat_errors: [f64; crate::signal::poincare::MAX_PERIOD],
    /// Present when [`crate::SolverConfig::keep_signals`].
    pub signals: Option<RecordedSignals>,
    /// Present when [`crate::SolverConfig::keep_spectrum`].
    pub spectrum: Option<SpectrumOutput>,
}
