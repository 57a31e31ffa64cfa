//! Spectra of a sampled signal (MODEL.md §7): the Hann amplitude spectrum,
//! the squared-envelope spectrum and line search. Everything takes
//! `(&[f64], sample_rate_hz)`; nothing here knows of bearings.
//!
//! FFTs are planned once per record length in a [`SpectrumPlan`] and run
//! with `process_with_scratch` on its buffers: computing a spectrum
//! allocates nothing.

use std::f64::consts::PI;
use std::sync::Arc;

use realfft::{RealFftPlanner, RealToComplex};
use rustfft::num_complex::Complex64;
use rustfft::{Fft, FftPlanner};

/// Lower edge of the envelope band, Hz.
pub const ENVELOPE_BAND_LOW_HZ: f64 = 500.0;
/// Upper edge of the envelope band, Hz (further limited to 0.45 f_sr).
pub const ENVELOPE_BAND_HIGH_HZ: f64 = 9000.0;

/// Reusable FFT plans and buffers for records of one length N.
pub struct SpectrumPlan {
    n: usize,
    r2c: Arc<dyn RealToComplex<f64>>,
    inverse: Arc<dyn Fft<f64>>,
    window: Vec<f64>,
    window_sum: f64,
    real_in: Vec<f64>,
    squared: Vec<f64>,
    bins: Vec<Complex64>,
    analytic: Vec<Complex64>,
    r2c_scratch: Vec<Complex64>,
    c2c_scratch: Vec<Complex64>,
    amplitude: Vec<f64>,
    envelope: Vec<f64>,
}

impl std::fmt::Debug for SpectrumPlan {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SpectrumPlan")
            .field("n", &self.n)
            .finish_non_exhaustive()
    }
}

impl SpectrumPlan {
    /// Plans for records of `n` samples (n ≥ 4), reusing the planners' caches.
    pub fn new(
        n: usize,
        real_planner: &mut RealFftPlanner<f64>,
        complex_planner: &mut FftPlanner<f64>,
    ) -> SpectrumPlan {
        assert!(n >= 4, "a spectrum needs at least 4 samples");
        let r2c = real_planner.plan_fft_forward(n);
        let inverse = complex_planner.plan_fft_inverse(n);
        // Periodic Hann window w_n = sin²(πn/N).
        let window: Vec<f64> = (0..n)
            .map(|i| (PI * i as f64 / n as f64).sin().powi(2))
            .collect();
        let window_sum = window.iter().sum();
        let nb = n / 2 + 1;
        SpectrumPlan {
            n,
            real_in: r2c.make_input_vec(),
            squared: vec![0.0; n],
            bins: r2c.make_output_vec(),
            r2c_scratch: r2c.make_scratch_vec(),
            c2c_scratch: vec![Complex64::default(); inverse.get_inplace_scratch_len()],
            analytic: vec![Complex64::default(); n],
            amplitude: vec![0.0; nb],
            envelope: vec![0.0; nb],
            r2c,
            inverse,
            window,
            window_sum,
        }
    }

    /// Record length N.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Always false (N ≥ 4).
    pub fn is_empty(&self) -> bool {
        false
    }

    /// The last amplitude spectrum: A_k for k = 0..=N/2 at f_k = k f_sr / N.
    pub fn amplitude(&self) -> &[f64] {
        &self.amplitude
    }

    /// The last squared-envelope spectrum, same bins, (unit²).
    pub fn envelope(&self) -> &[f64] {
        &self.envelope
    }

    /// Hann amplitude spectrum of `signal` with its mean removed:
    /// A_k = 2 |Σ_n w_n (a_n − ā) e^{−2πikn/N}| / Σ_n w_n. Result in
    /// [`SpectrumPlan::amplitude`].
    pub fn amplitude_spectrum(&mut self, signal: &[f64]) {
        assert_eq!(signal.len(), self.n);
        let mean = signal.iter().sum::<f64>() / self.n as f64;
        hann_amplitude(
            signal,
            mean,
            &self.window,
            self.window_sum,
            &*self.r2c,
            &mut self.real_in,
            &mut self.bins,
            &mut self.r2c_scratch,
            &mut self.amplitude,
        );
    }

    /// Squared-envelope spectrum of `signal` sampled at `sample_rate_hz`:
    /// the spectrum of a (mean removed) band-limited to
    /// [500 Hz, min(9 kHz, 0.45 f_sr)], inverse-transformed as the analytic
    /// signal z (positive bins doubled, negative ones zero), |z|² with its
    /// mean removed, then the Hann amplitude spectrum. Result in
    /// [`SpectrumPlan::envelope`]; all NaN when the band is empty
    /// (f_sr below about 1.1 kHz): there is no envelope to read.
    pub fn squared_envelope_spectrum(&mut self, signal: &[f64], sample_rate_hz: f64) {
        assert_eq!(signal.len(), self.n);
        let n = self.n;
        let mean = signal.iter().sum::<f64>() / n as f64;
        for (d, &s) in self.real_in.iter_mut().zip(signal) {
            *d = s - mean;
        }
        self.r2c
            .process_with_scratch(&mut self.real_in, &mut self.bins, &mut self.r2c_scratch)
            .expect("buffer lengths come from the plan");
        let bin_hz = sample_rate_hz / n as f64;
        let f_hi = ENVELOPE_BAND_HIGH_HZ.min(0.45 * sample_rate_hz);
        let k_lo = (ENVELOPE_BAND_LOW_HZ / bin_hz).ceil() as usize;
        let k_hi = ((f_hi / bin_hz).floor() as usize).min(n / 2);
        self.analytic.fill(Complex64::default());
        if k_lo > k_hi {
            self.envelope.fill(f64::NAN);
            return;
        }
        let scale = 2.0 / n as f64;
        for k in k_lo..=k_hi {
            self.analytic[k] = self.bins[k] * scale;
        }
        self.inverse
            .process_with_scratch(&mut self.analytic, &mut self.c2c_scratch);
        // |z|², then its Hann spectrum.
        let mut sq_mean = 0.0;
        for (d, z) in self.squared.iter_mut().zip(&self.analytic) {
            *d = z.norm_sqr();
            sq_mean += *d;
        }
        sq_mean /= n as f64;
        hann_amplitude(
            &self.squared,
            sq_mean,
            &self.window,
            self.window_sum,
            &*self.r2c,
            &mut self.real_in,
            &mut self.bins,
            &mut self.r2c_scratch,
            &mut self.envelope,
        );
    }
}

#[allow(clippy::too_many_arguments)]
fn hann_amplitude(
    signal: &[f64],
    mean: f64,
    window: &[f64],
    window_sum: f64,
    r2c: &dyn RealToComplex<f64>,
    real_in: &mut [f64],
    bins: &mut [Complex64],
    scratch: &mut [Complex64],
    out: &mut [f64],
) {
    for ((d, &s), &w) in real_in.iter_mut().zip(signal).zip(window) {
        *d = (s - mean) * w;
    }
    r2c.process_with_scratch(real_in, bins, scratch)
        .expect("buffer lengths come from the plan");
    let scale = 2.0 / window_sum;
    for (a, b) in out.iter_mut().zip(bins.iter()) {
        *a = scale * b.norm();
    }
}

/// A spectral line found by [`find_peak`].
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct Peak {
    /// Bin index k.
    pub bin: usize,
    /// Refined frequency, Hz.
    pub freq_hz: f64,
    /// The bin's amplitude (unrefined).
    pub amp: f64,
}

/// The largest A_k with |f_k − target| ≤ `band_relative`·target (the nearest
/// bin when none lies in the band). Its frequency is refined by parabolic
/// interpolation of ln A over the three bins around it when that bin is a
/// strict local maximum (offset clamped to ±½ bin), else the bin's own
/// frequency. `n` is the record length (spectrum bins are n/2 + 1). A target
/// at or beyond the Nyquist frequency, or one whose nearest bin is DC (the
/// record is too short to resolve it), gives NaNs.
pub fn find_peak(
    amplitude: &[f64],
    n: usize,
    sample_rate_hz: f64,
    target_hz: f64,
    band_relative: f64,
) -> Peak {
    let bin_hz = sample_rate_hz / n as f64;
    let last = amplitude.len() - 1;
    if target_hz.is_nan() || target_hz <= 0.0 || target_hz >= last as f64 * bin_hz {
        return Peak {
            bin: 0,
            freq_hz: f64::NAN,
            amp: f64::NAN,
        };
    }
    let lo = ((target_hz * (1.0 - band_relative)) / bin_hz).ceil() as usize;
    let hi = (((target_hz * (1.0 + band_relative)) / bin_hz).floor() as usize).min(last);
    let best = if lo <= hi {
        let mut b = lo;
        for k in lo..=hi {
            if amplitude[k] > amplitude[b] {
                b = k;
            }
        }
        b
    } else {
        ((target_hz / bin_hz).round() as usize).min(last)
    };
    if best == 0 {
        // The target is within half a bin of DC: the record is too short
        // to resolve it.
        return Peak {
            bin: 0,
            freq_hz: f64::NAN,
            amp: f64::NAN,
        };
    }
    let amp = amplitude[best];
    let mut offset = 0.0;
    if best >= 1 && best < last {
        let (a, b, c) = (amplitude[best - 1], amplitude[best], amplitude[best + 1]);
        if b > a && b > c && a > 0.0 && c > 0.0 {
            let (la, lb, lc) = (a.ln(), b.ln(), c.ln());
            let denom = la - 2.0 * lb + lc;
            if denom != 0.0 {
                offset = (0.5 * (la - lc) / denom).clamp(-0.5, 0.5);
            }
        }
    }
    Peak {
        bin: best,
        freq_hz: (best as f64 + offset) * bin_hz,
        amp,
    }
}

/// Whether the spectrum of `n` samples at `sample_rate_hz` has a bin other
/// than DC within ±`band_relative` of `target_hz` (where [`find_peak`]
/// looks first; without one it falls back to the nearest bin, MODEL.md §7).
pub fn band_has_bin(n: usize, sample_rate_hz: f64, target_hz: f64, band_relative: f64) -> bool {
    let bin_hz = sample_rate_hz / n as f64;
    let lo = (((target_hz * (1.0 - band_relative)) / bin_hz).ceil() as usize).max(1);
    let hi = (((target_hz * (1.0 + band_relative)) / bin_hz).floor() as usize).min(n / 2);
    lo <= hi
}

/// The shortest record, s, whose spectrum has a bin within
/// ±`band_relative` of `target_hz` wherever the line falls: bins 1/record_s
/// apart no wider than the band, 1 / (2 · band_relative · target).
pub fn record_s_resolving(target_hz: f64, band_relative: f64) -> f64 {
    1.0 / (2.0 * band_relative * target_hz)
}

/// Convenience: the Hann amplitude spectrum of `signal` (allocates a plan).
/// Returns (f_k Hz, A_k) for k = 0..=N/2.
pub fn amplitude_spectrum(signal: &[f64], sample_rate_hz: f64) -> (Vec<f64>, Vec<f64>) {
    let mut plan = SpectrumPlan::new(
        signal.len(),
        &mut RealFftPlanner::new(),
        &mut FftPlanner::new(),
    );
    plan.amplitude_spectrum(signal);
    let n = signal.len();
    let freqs = (0..plan.amplitude().len())
        .map(|k| k as f64 * sample_rate_hz / n as f64)
        .collect();
    (freqs, plan.amplitude().to_vec())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sine(n: usize, fs: f64, f: f64, amp: f64, phase: f64) -> Vec<f64> {
        (0..n)
            .map(|i| amp * (2.0 * PI * f * i as f64 / fs + phase).sin())
            .collect()
    }

    /// Hann window response to a sine δ bins off the bin centre, relative to
    /// on-bin: sinc(δ)/(1 − δ²).
    fn hann_response(delta: f64) -> f64 {
        if delta == 0.0 {
            return 1.0;
        }
        let x = PI * delta;
        x.sin() / x / (1.0 - delta * delta)
    }

    #[test]
    fn sine_on_and_off_bin_amplitude_and_frequency() {
        let (n, fs) = (20_000, 20_000.0);
        let bin = fs / n as f64;
        for (f, phase) in [
            (48.0, 0.3),
            (48.5, 1.1),
            (48.25, 2.0),
            (48.1, 0.7),
            (1234.7, 0.0),
        ] {
            let x = sine(n, fs, f, 2.5, phase);
            let (_, amp) = amplitude_spectrum(&x, fs);
            let p = find_peak(&amp, n, fs, f, 0.02);
            // The amplitude is the bin's own value (MODEL.md §7): the true
            // amplitude times the Hann response at the offset, to 1.5 %...
            let delta = (f / bin - p.bin as f64).abs();
            let expected = 2.5 * hann_response(delta);
            assert!(
                (p.amp - expected).abs() / expected < 0.015,
                "f={f}: amp {} vs {expected}",
                p.amp
            );
            // ...and never below the Hann scalloping bound (−1.42 dB at ½ bin).
            assert!(p.amp >= 2.5 * 0.848, "f={f}: amp {}", p.amp);
            if delta <= 0.1 {
                assert!((p.amp - 2.5).abs() / 2.5 < 0.015, "f={f}: amp {}", p.amp);
            }
            assert!((p.freq_hz - f).abs() < 0.1 * bin, "f={f}: {}", p.freq_hz);
        }
        // On a bin the amplitude is exact.
        let x = sine(n, fs, 48.0, 2.5, 0.3);
        let (_, amp) = amplitude_spectrum(&x, fs);
        assert!((amp[48] - 2.5).abs() < 1e-9);
    }

    #[test]
    fn parseval_holds_for_the_windowed_transform() {
        let (n, fs) = (4096, 5000.0);
        let x: Vec<f64> = (0..n)
            .map(|i| {
                (0.37 * i as f64).sin()
                    + 0.5 * (1.91 * i as f64).cos()
                    + 0.1 * ((i * i) % 17) as f64
            })
            .collect();
        let mut plan = SpectrumPlan::new(n, &mut RealFftPlanner::new(), &mut FftPlanner::new());
        plan.amplitude_spectrum(&x);
        let mean = x.iter().sum::<f64>() / n as f64;
        let time_energy: f64 = x
            .iter()
            .zip(&plan.window)
            .map(|(a, w)| ((a - mean) * w).powi(2))
            .sum();
        // |X_k| = A_k Σw / 2; Σ|x|² = (1/N)(|X_0|² + 2Σ|X_k|² + |X_{N/2}|²).
        let s = plan.window_sum / 2.0;
        let a = plan.amplitude();
        let mut freq_energy = (a[0] * s).powi(2) + (a[n / 2] * s).powi(2);
        for &ak in &a[1..n / 2] {
            freq_energy += 2.0 * (ak * s).powi(2);
        }
        freq_energy /= n as f64;
        assert!((freq_energy - time_energy).abs() / time_energy < 1e-10);
        let _ = fs;
    }

    #[test]
    fn envelope_recovers_the_modulation_of_an_am_carrier() {
        // a = (1 + m cos 2π f_m t) cos 2π f_c t: |z|² has a line at f_m of
        // amplitude 2m (from (1 + m cos)² = 1 + 2m cos + …).
        let (n, fs) = (20_000, 20_000.0);
        let (fc, fm, m) = (3000.0, 48.0, 0.3);
        let x: Vec<f64> = (0..n)
            .map(|i| {
                let t = i as f64 / fs;
                (1.0 + m * (2.0 * PI * fm * t).cos()) * (2.0 * PI * fc * t).cos()
            })
            .collect();
        let mut plan = SpectrumPlan::new(n, &mut RealFftPlanner::new(), &mut FftPlanner::new());
        plan.squared_envelope_spectrum(&x, fs);
        let p = find_peak(plan.envelope(), n, fs, fm, 0.02);
        assert!((p.amp - 2.0 * m).abs() < 1e-6, "{}", p.amp);
        assert!((p.freq_hz - fm).abs() < 0.05);
    }

    #[test]
    fn a_band_has_a_bin_when_the_record_resolves_it() {
        // 1 Hz bins: 6.5 Hz ± 0.1 % holds none, 6.0 Hz ± 0.1 % holds bin 6.
        assert!(!band_has_bin(16, 16.0, 6.5, 0.001));
        assert!(band_has_bin(16, 16.0, 6.0, 0.001));
        // DC is never a line's bin; beyond Nyquist there is none.
        assert!(!band_has_bin(16, 16.0, 0.01, 0.02));
        assert!(!band_has_bin(16, 16.0, 9.0, 0.02));
        assert_eq!(record_s_resolving(25.0, 0.02), 1.0);
        // A record that long has a bin in the band wherever the line is.
        for k in 0..100 {
            let f = 25.0 + 0.173 * k as f64;
            let n = (record_s_resolving(f, 0.02) * 1000.0).ceil() as usize;
            assert!(band_has_bin(n, 1000.0, f, 0.02), "{f} Hz, {n} samples");
        }
    }

    #[test]
    fn peak_outside_band_falls_back_to_nearest_bin_and_nyquist_is_nan() {
        let amp = vec![0.0, 1.0, 5.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let p = find_peak(&amp, 16, 16.0, 6.0, 0.001);
        assert_eq!(p.bin, 6);
        assert_eq!(p.freq_hz, 6.0);
        assert!(find_peak(&amp, 16, 16.0, 9.0, 0.02).amp.is_nan());
    }
}
