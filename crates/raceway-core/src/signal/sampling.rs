//! Anti-aliased recording (MODEL.md §6): an ideal circular low-pass below
//! f_sr/2 of the signal evaluated at q·f_sr, then every q-th sample.
//!
//! With X_k the DFT of the qN internal samples, the recorded sample m is
//! y_m = (1/(qN)) Σ_{|k| < N/2} X_k e^{2πikm/N}: only the N/2 lowest bins
//! survive and the decimated signal is their inverse DFT of length N, so
//! the long inverse transform is never needed.

use std::sync::Arc;

use realfft::{ComplexToReal, RealFftPlanner, RealToComplex};
use rustfft::num_complex::Complex64;

/// Plans and buffers for decimating qN internal samples to N.
pub struct Decimator {
    internal_len: usize,
    record_len: usize,
    forward: Arc<dyn RealToComplex<f64>>,
    inverse: Arc<dyn ComplexToReal<f64>>,
    forward_in: Vec<f64>,
    forward_out: Vec<Complex64>,
    forward_scratch: Vec<Complex64>,
    inverse_in: Vec<Complex64>,
    inverse_scratch: Vec<Complex64>,
}

impl std::fmt::Debug for Decimator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Decimator")
            .field("internal_len", &self.internal_len)
            .field("record_len", &self.record_len)
            .finish_non_exhaustive()
    }
}

impl Decimator {
    /// Plans for `record_len` N recorded samples from `oversample` q × N
    /// internal ones.
    pub fn new(
        record_len: usize,
        oversample: usize,
        planner: &mut RealFftPlanner<f64>,
    ) -> Decimator {
        let internal_len = record_len * oversample;
        let forward = planner.plan_fft_forward(internal_len);
        let inverse = planner.plan_fft_inverse(record_len);
        Decimator {
            internal_len,
            record_len,
            forward_in: forward.make_input_vec(),
            forward_out: forward.make_output_vec(),
            forward_scratch: forward.make_scratch_vec(),
            inverse_in: inverse.make_input_vec(),
            inverse_scratch: inverse.make_scratch_vec(),
            forward,
            inverse,
        }
    }

    /// N, the recorded length.
    pub fn record_len(&self) -> usize {
        self.record_len
    }

    /// q, the oversampling factor.
    pub fn oversample(&self) -> usize {
        self.internal_len / self.record_len
    }

    /// Low-passes `internal` (qN samples) below f_sr/2 (bins at or above it
    /// are zeroed) and writes the N decimated samples to `recorded`.
    pub fn decimate(&mut self, internal: &[f64], recorded: &mut [f64]) {
        assert_eq!(internal.len(), self.internal_len);
        assert_eq!(recorded.len(), self.record_len);
        self.forward_in.copy_from_slice(internal);
        self.forward
            .process_with_scratch(
                &mut self.forward_in,
                &mut self.forward_out,
                &mut self.forward_scratch,
            )
            .expect("buffer lengths come from the plan");
        let n = self.record_len;
        // Bins k < N/2 survive; for even N the bin at exactly f_sr/2 is zeroed.
        let keep = n.div_ceil(2);
        let scale = 1.0 / self.internal_len as f64;
        self.inverse_in.fill(Complex64::default());
        for (d, s) in self.inverse_in[..keep].iter_mut().zip(&self.forward_out) {
            *d = s * scale;
        }
        self.inverse_in[0].im = 0.0;
        self.inverse
            .process_with_scratch(&mut self.inverse_in, recorded, &mut self.inverse_scratch)
            .expect("buffer lengths come from the plan");
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn passes_the_band_and_removes_what_would_alias() {
        // f_sr = 1000, q = 4: internal 4000 Hz. A 130 Hz line passes; a
        // 1130 Hz line (which plain decimation would fold onto 130 Hz) goes.
        let (n, q, fs) = (1000, 4, 1000.0);
        let internal: Vec<f64> = (0..n * q)
            .map(|i| {
                let t = i as f64 / (q as f64 * fs);
                (2.0 * PI * 130.0 * t).sin() + 0.7 * (2.0 * PI * 1130.0 * t).sin() + 0.2
            })
            .collect();
        let mut d = Decimator::new(n, q, &mut RealFftPlanner::new());
        let mut out = vec![0.0; n];
        d.decimate(&internal, &mut out);
        for (m, &v) in out.iter().enumerate() {
            let t = m as f64 / fs;
            let expected = (2.0 * PI * 130.0 * t).sin() + 0.2;
            assert!((v - expected).abs() < 1e-9, "sample {m}: {v} vs {expected}");
        }
    }
}
