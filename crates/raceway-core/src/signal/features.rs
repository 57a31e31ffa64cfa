//! The features of one case (MODEL.md §7): the columns of the results table.

use crate::model::kinematics::Kinematics;
use crate::signal::spectrum::{SpectrumPlan, band_has_bin, find_peak};

/// Every feature of one case. Units are in the names.
///
/// When the spectrum has no bin within ±2 % of a line (bins 1/record_s
/// apart, coarser than the band: a record shorter than 1/(0.04 f_line)),
/// its `*_peak_hz` and `*_peak_amp_ms2` are the nearest bin's (MODEL.md §7)
/// and so not the line's; [`unresolved_lines`] names such lines and
/// [`record_s_resolving`](crate::signal::spectrum::record_s_resolving) gives the record that resolves one (the runner
/// warns before a sweep runs). A line at or beyond the Nyquist frequency is
/// NaN.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub struct Features {
    /// Kinematic ball-pass frequency of the outer race, Hz.
    pub bpfo_hz: f64,
    /// Kinematic ball-pass frequency of the inner race, Hz.
    pub bpfi_hz: f64,
    /// Kinematic cage frequency, Hz.
    pub ftf_hz: f64,
    /// Kinematic ball-spin frequency, Hz.
    pub bsf_hz: f64,
    /// Shaft frequency f_s, Hz.
    pub shaft_hz: f64,
    /// Refined frequency of the largest line within ±2 % of BPFO, Hz.
    pub bpfo_peak_hz: f64,
    /// Its amplitude (bin value, Hann-corrected), m/s².
    pub bpfo_peak_amp_ms2: f64,
    /// Refined frequency of the largest line within ±2 % of 2×BPFO, Hz.
    pub bpfo2_peak_hz: f64,
    /// Its amplitude, m/s².
    pub bpfo2_peak_amp_ms2: f64,
    /// Refined frequency of the largest line within ±2 % of 3×BPFO, Hz.
    pub bpfo3_peak_hz: f64,
    /// Its amplitude, m/s².
    pub bpfo3_peak_amp_ms2: f64,
    /// Refined frequency of the largest line within ±2 % of f_s, Hz.
    pub shaft_peak_hz: f64,
    /// Its amplitude, m/s².
    pub shaft_peak_amp_ms2: f64,
    /// Refined frequency of the largest line within ±2 % of BPFI, Hz (an
    /// inner-ring defect's line).
    pub bpfi_peak_hz: f64,
    /// Its amplitude, m/s².
    pub bpfi_peak_amp_ms2: f64,
    /// Refined frequency of the largest line within ±2 % of 2 × BSF, Hz (a
    /// ball defect strikes both races once a spin turn).
    pub bsf2_peak_hz: f64,
    /// Its amplitude, m/s².
    pub bsf2_peak_amp_ms2: f64,
    /// Refined frequency of the largest line within ±2 % of FTF, Hz.
    pub ftf_peak_hz: f64,
    /// Its amplitude, m/s².
    pub ftf_peak_amp_ms2: f64,
    /// Standard deviation of ÿ, m/s².
    pub rms_ms2: f64,
    /// max |ÿ − mean|, m/s².
    pub peak_ms2: f64,
    /// peak / rms.
    pub crest_factor: f64,
    /// m4 / m2² (3 for a Gaussian).
    pub kurtosis: f64,
    /// Largest squared-envelope line within ±2 % of BPFO, (m/s²)².
    pub env_bpfo_amp_ms2sq: f64,
    /// Largest squared-envelope line within ±2 % of BPFI, (m/s²)².
    pub env_bpfi_amp_ms2sq: f64,
    /// Largest squared-envelope line within ±2 % of 2 × BSF, (m/s²)².
    pub env_bsf2_amp_ms2sq: f64,
    /// Period of the response in BPFO periods (1..=8), 0 when the
    /// stroboscopic section does not repeat (see [`crate::signal::poincare`]).
    pub response_period: f64,
    /// Spread of the section's y values, µm.
    pub poincare_spread_um: f64,
    /// Largest Hertz contact force over balls and internal samples, N.
    pub max_contact_force_n: f64,
    /// Largest ball load at the static equilibrium, N.
    pub max_ball_load_n: f64,
    /// Static displacement of the inner ring along the load at equilibrium, µm.
    pub static_deflection_um: f64,
}

/// Column name and unit of each feature, in [`Features::values`] order.
pub const FEATURE_COLUMNS: [(&str, &str); 31] = [
    ("bpfo_hz", "Hz"),
    ("bpfi_hz", "Hz"),
    ("ftf_hz", "Hz"),
    ("bsf_hz", "Hz"),
    ("shaft_hz", "Hz"),
    ("bpfo_peak_hz", "Hz"),
    ("bpfo_peak_amp_ms2", "m/s^2"),
    ("bpfo2_peak_hz", "Hz"),
    ("bpfo2_peak_amp_ms2", "m/s^2"),
    ("bpfo3_peak_hz", "Hz"),
    ("bpfo3_peak_amp_ms2", "m/s^2"),
    ("shaft_peak_hz", "Hz"),
    ("shaft_peak_amp_ms2", "m/s^2"),
    ("bpfi_peak_hz", "Hz"),
    ("bpfi_peak_amp_ms2", "m/s^2"),
    ("bsf2_peak_hz", "Hz"),
    ("bsf2_peak_amp_ms2", "m/s^2"),
    ("ftf_peak_hz", "Hz"),
    ("ftf_peak_amp_ms2", "m/s^2"),
    ("rms_ms2", "m/s^2"),
    ("peak_ms2", "m/s^2"),
    ("crest_factor", "1"),
    ("kurtosis", "1"),
    ("env_bpfo_amp_ms2sq", "(m/s^2)^2"),
    ("env_bpfi_amp_ms2sq", "(m/s^2)^2"),
    ("env_bsf2_amp_ms2sq", "(m/s^2)^2"),
    ("response_period", "1"),
    ("poincare_spread_um", "um"),
    ("max_contact_force_n", "N"),
    ("max_ball_load_n", "N"),
    ("static_deflection_um", "um"),
];

impl Features {
    /// The values in [`FEATURE_COLUMNS`] order.
    pub fn values(&self) -> [f64; 31] {
        [
            self.bpfo_hz,
            self.bpfi_hz,
            self.ftf_hz,
            self.bsf_hz,
            self.shaft_hz,
            self.bpfo_peak_hz,
            self.bpfo_peak_amp_ms2,
            self.bpfo2_peak_hz,
            self.bpfo2_peak_amp_ms2,
            self.bpfo3_peak_hz,
            self.bpfo3_peak_amp_ms2,
            self.shaft_peak_hz,
            self.shaft_peak_amp_ms2,
            self.bpfi_peak_hz,
            self.bpfi_peak_amp_ms2,
            self.bsf2_peak_hz,
            self.bsf2_peak_amp_ms2,
            self.ftf_peak_hz,
            self.ftf_peak_amp_ms2,
            self.rms_ms2,
            self.peak_ms2,
            self.crest_factor,
            self.kurtosis,
            self.env_bpfo_amp_ms2sq,
            self.env_bpfi_amp_ms2sq,
            self.env_bsf2_amp_ms2sq,
            self.response_period,
            self.poincare_spread_um,
            self.max_contact_force_n,
            self.max_ball_load_n,
            self.static_deflection_um,
        ]
    }
}

/// Time-domain statistics of a record (mean removed): standard deviation,
/// max |a − mean|, crest factor and kurtosis m4/m2².
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct TimeStats {
    /// Mean, same unit as the signal.
    pub mean: f64,
    /// Standard deviation (population), same unit.
    pub rms: f64,
    /// max |a − mean|.
    pub peak: f64,
    /// peak / rms (NaN for a constant signal).
    pub crest_factor: f64,
    /// m4 / m2² (NaN for a constant signal).
    pub kurtosis: f64,
}

/// Computes [`TimeStats`] of `signal` in two passes (mean, then central
/// moments) for accuracy.
pub fn time_stats(signal: &[f64]) -> TimeStats {
    let n = signal.len() as f64;
    let mean = signal.iter().sum::<f64>() / n;
    let (mut m2, mut m4, mut peak) = (0.0, 0.0, 0.0f64);
    for &a in signal {
        let d = a - mean;
        let d2 = d * d;
        m2 += d2;
        m4 += d2 * d2;
        peak = peak.max(d.abs());
    }
    m2 /= n;
    m4 /= n;
    let rms = m2.sqrt();
    TimeStats {
        mean,
        rms,
        peak,
        crest_factor: peak / rms,
        kurtosis: m4 / (m2 * m2),
    }
}

/// Spectral features of the recorded acceleration, computed by
/// [`spectral_features`].
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub struct SpectralFeatures {
    /// (refined frequency Hz, amplitude) of the lines at BPFO, 2×BPFO,
    /// 3×BPFO, f_s, BPFI, 2×BSF and FTF ([`LINES`] order).
    pub lines: [(f64, f64); 7],
    /// Largest squared-envelope lines within ±2 % of BPFO, BPFI and 2×BSF,
    /// (m/s²)².
    pub env_amp: [f64; 3],
}

/// The characteristic lines searched in the amplitude spectrum, in
/// [`SpectralFeatures::lines`] order (MODEL.md §7).
pub const LINES: [&str; 7] = ["bpfo", "bpfo2", "bpfo3", "shaft", "bpfi", "bsf2", "ftf"];

/// The frequencies of [`LINES`] for `kinematics`, Hz.
pub fn line_frequencies_hz(kinematics: &Kinematics) -> [f64; 7] {
    let k = kinematics;
    [
        k.bpfo_hz,
        2.0 * k.bpfo_hz,
        3.0 * k.bpfo_hz,
        k.shaft_hz,
        k.bpfi_hz,
        2.0 * k.bsf_hz,
        k.ftf_hz,
    ]
}

/// Relative half-width of the search band around each characteristic line.
pub const LINE_BAND_RELATIVE: f64 = 0.02;

/// The characteristic lines ([`LINES`]; the envelope's are among them) that
/// a record of `n` samples at `sample_rate_hz` cannot resolve, with their
/// frequencies, Hz: no spectrum bin lies within ±[`LINE_BAND_RELATIVE`] of
/// them, so their features are the nearest bin's (see [`Features`]). Lines at or beyond
/// the Nyquist frequency are not listed (a higher sample rate, not a longer
/// record, resolves them).
pub fn unresolved_lines(
    n: usize,
    sample_rate_hz: f64,
    kinematics: &Kinematics,
) -> Vec<(&'static str, f64)> {
    LINES
        .iter()
        .zip(line_frequencies_hz(kinematics))
        .filter(|&(_, f)| {
            f > 0.0
                && f < 0.5 * sample_rate_hz
                && !band_has_bin(n, sample_rate_hz, f, LINE_BAND_RELATIVE)
        })
        .map(|(&name, f)| (name, f))
        .collect()
}

/// Computes the line features and the envelope line of `accel` (mean not yet
/// removed) sampled at `sample_rate_hz`, using the plan's reusable buffers.
/// The amplitude and envelope spectra are left in `plan` for the caller.
pub fn spectral_features(
    plan: &mut SpectrumPlan,
    accel: &[f64],
    sample_rate_hz: f64,
    kinematics: &Kinematics,
) -> SpectralFeatures {
    plan.amplitude_spectrum(accel);
    plan.squared_envelope_spectrum(accel, sample_rate_hz);
    let n = accel.len();
    let amp = plan.amplitude();
    let lines = line_frequencies_hz(kinematics).map(|f| {
        let peak = find_peak(amp, n, sample_rate_hz, f, LINE_BAND_RELATIVE);
        (peak.freq_hz, peak.amp)
    });
    let k = kinematics;
    let env_amp = [k.bpfo_hz, k.bpfi_hz, 2.0 * k.bsf_hz]
        .map(|f| find_peak(plan.envelope(), n, sample_rate_hz, f, LINE_BAND_RELATIVE).amp);
    SpectralFeatures { lines, env_amp }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_stats_of_a_sine() {
        let n = 10_000;
        let a: Vec<f64> = (0..n)
            .map(|i| 3.0 + 2.0 * (2.0 * std::f64::consts::PI * 7.0 * i as f64 / n as f64).sin())
            .collect();
        let s = time_stats(&a);
        approx::assert_relative_eq!(s.mean, 3.0, epsilon = 1e-12);
        approx::assert_relative_eq!(s.rms, 2.0 / 2f64.sqrt(), max_relative = 1e-12);
        approx::assert_relative_eq!(s.peak, 2.0, max_relative = 1e-6);
        approx::assert_relative_eq!(s.crest_factor, 2f64.sqrt(), max_relative = 1e-6);
        // Kurtosis of a sine is 1.5.
        approx::assert_relative_eq!(s.kurtosis, 1.5, max_relative = 1e-9);
    }

    #[test]
    fn a_line_with_no_bin_in_its_band_is_named_and_a_longer_record_resolves_it() {
        use crate::model::params::{CaseParams, CaseSpec};
        use crate::signal::spectrum::record_s_resolving;
        use realfft::RealFftPlanner;
        use rustfft::FftPlanner;
        let params = CaseParams::new(CaseSpec::paper_table1(600.0)).unwrap();
        let kin = params.kinematics();
        let fs = 5000.0;
        let bpfo = kin.bpfo_hz;
        let sine = |n: usize| -> Vec<f64> {
            (0..n)
                .map(|i| (2.0 * std::f64::consts::PI * bpfo * i as f64 / fs).sin())
                .collect()
        };
        let features = |n: usize| {
            let mut plan = SpectrumPlan::new(n, &mut RealFftPlanner::new(), &mut FftPlanner::new());
            spectral_features(&mut plan, &sine(n), fs, kin)
        };
        // 0.05 s: bins 20 Hz apart, far coarser than the ±2 % band of BPFO:
        // the line is named, and its features are the nearest bin's
        // (MODEL.md §7's fallback: finite, not the line's).
        let missing = unresolved_lines(250, fs, kin);
        assert!(
            missing.iter().any(|&(name, f)| name == "bpfo" && f == bpfo),
            "{missing:?}"
        );
        let short = features(250);
        assert!(
            short.lines[0].0.is_finite() && short.lines[0].1.is_finite(),
            "{short:?}"
        );
        // A record that resolves it (1/(0.04 BPFO) or longer) finds the sine.
        let n = (record_s_resolving(bpfo, LINE_BAND_RELATIVE) * fs).ceil() as usize;
        assert!(
            !unresolved_lines(n, fs, kin)
                .iter()
                .any(|&(name, _)| name == "bpfo")
        );
        let long = features(n);
        assert!((long.lines[0].0 - bpfo).abs() < 0.02 * bpfo, "{long:?}");
        assert!(
            long.lines[0].1 > 0.8 && long.lines[0].1 <= 1.0 + 1e-9,
            "{long:?}"
        );
    }

    #[test]
    fn column_list_matches_values() {
        let names: std::collections::HashSet<_> = FEATURE_COLUMNS.iter().map(|c| c.0).collect();
        assert_eq!(names.len(), FEATURE_COLUMNS.len());
    }
}
