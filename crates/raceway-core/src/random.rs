//! The random numbers of a realistic signal (MODEL.md §11): standard normal
//! deviates that are a function of a case's `signal_seed` alone.
//!
//! The generator is ChaCha12 (`rand_chacha`, value-stable by its crate's
//! promise): its 256-bit key is the seed's eight little-endian bytes
//! followed by the tag [`KEY_TAG`], and each use draws from its own stream
//! ([`Stream`]), so that the jitter's deviates do not depend on how many
//! noise samples a record has, nor the other way round. A uniform deviate is
//! the top 53 bits of a 64-bit output; a normal deviate comes from
//! Marsaglia's polar method, whose only transcendental is `ln`, taken from
//! the pure-Rust `libm` (the platform's libm may pick an FMA variant by CPU;
//! `sqrt` and the arithmetic are IEEE-exact everywhere). So a seed gives the
//! same deviates, bit for bit, on every machine, thread, lane and shard.

use rand_chacha::ChaCha12Rng;
use rand_core::{RngCore, SeedableRng};

/// How the deviates are made, for the record of a run (`summary.json`).
pub const SIGNAL_GENERATOR: &str = "ChaCha12 (rand_chacha 0.9): key = signal_seed (u64, little-endian) + \"raceway-signal-v1\"; \
     stream 0 the ball jitter, 1 the noise of y, 2 the noise of x; uniform = top 53 bits of next_u64; \
     normal = Marsaglia's polar method with libm's ln";

/// The key's bytes after the seed.
const KEY_TAG: &[u8; 24] = b"raceway-signal-v1\0\0\0\0\0\0\0";

/// Which use a stream of deviates serves.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Stream {
    /// The balls' jitter knots, knot by knot, ball by ball.
    Jitter = 0,
    /// The noise of the recorded y component, sample by sample.
    NoiseY = 1,
    /// The noise of the recorded x component.
    NoiseX = 2,
}

/// Standard normal deviates of one seed and stream.
#[derive(Clone, Debug)]
pub(crate) struct NormalDeviates {
    rng: ChaCha12Rng,
    /// The polar method makes two deviates at a time: the second, kept.
    spare: Option<f64>,
}

impl NormalDeviates {
    /// The deviates of `seed` on `stream`.
    pub(crate) fn new(seed: u64, stream: Stream) -> NormalDeviates {
        let mut key = [0u8; 32];
        key[..8].copy_from_slice(&seed.to_le_bytes());
        key[8..].copy_from_slice(KEY_TAG);
        let mut rng = ChaCha12Rng::from_seed(key);
        rng.set_stream(stream as u64);
        NormalDeviates { rng, spare: None }
    }

    /// A uniform deviate in [−1, 1): 2 m 2⁻⁵³ − 1 with m the top 53 bits.
    fn uniform_symmetric(&mut self) -> f64 {
        let m = self.rng.next_u64() >> 11;
        (m as f64) * (2.0 / (1u64 << 53) as f64) - 1.0
    }

    /// The next standard normal deviate (Marsaglia's polar method: u, v
    /// uniform in [−1, 1) until 0 < s = u² + v² < 1; then u √(−2 ln s / s)
    /// and v √(−2 ln s / s) are two independent deviates).
    pub(crate) fn next(&mut self) -> f64 {
        if let Some(z) = self.spare.take() {
            return z;
        }
        loop {
            let u = self.uniform_symmetric();
            let v = self.uniform_symmetric();
            let s = u * u + v * v;
            if s > 0.0 && s < 1.0 {
                let f = (-2.0 * libm::log(s) / s).sqrt();
                self.spare = Some(v * f);
                return u * f;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_seed_and_stream_repeat_and_others_differ() {
        let draw = |seed, stream| {
            let mut d = NormalDeviates::new(seed, stream);
            (0..64).map(|_| d.next()).collect::<Vec<f64>>()
        };
        assert_eq!(draw(7, Stream::Jitter), draw(7, Stream::Jitter));
        assert_ne!(draw(7, Stream::Jitter), draw(8, Stream::Jitter));
        assert_ne!(draw(7, Stream::Jitter), draw(7, Stream::NoiseY));
        assert_ne!(draw(7, Stream::NoiseY), draw(7, Stream::NoiseX));
    }

    #[test]
    fn deviates_have_the_standard_normal_moments() {
        let mut d = NormalDeviates::new(1, Stream::NoiseY);
        let n = 200_000;
        let z: Vec<f64> = (0..n).map(|_| d.next()).collect();
        let mean = z.iter().sum::<f64>() / n as f64;
        let var = z.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        let kurt = z.iter().map(|x| (x - mean).powi(4)).sum::<f64>() / n as f64 / (var * var);
        // Standard errors: 1/√n = 0.0022 (mean), √(2/n) = 0.0032 (variance),
        // √(24/n) = 0.011 (kurtosis): five of each.
        assert!(mean.abs() < 0.011, "mean {mean}");
        assert!((var - 1.0).abs() < 0.016, "variance {var}");
        assert!((kurt - 3.0).abs() < 0.055, "kurtosis {kurt}");
        let beyond_2 = z.iter().filter(|x| x.abs() > 2.0).count() as f64 / n as f64;
        // P(|Z| > 2) = 0.0455; its standard error √(p(1−p)/n) = 0.00047.
        assert!((beyond_2 - 0.0455).abs() < 0.0024, "tail {beyond_2}");
    }

    #[test]
    fn the_first_deviates_of_seed_0_are_fixed() {
        // A change of generator, key or method changes every replicate a
        // user has: this pins the first deviates (computed once, and
        // checked to be plausible normal deviates by the test above).
        let mut d = NormalDeviates::new(0, Stream::Jitter);
        let first: Vec<f64> = (0..3).map(|_| d.next()).collect();
        assert_eq!(first, PINNED_SEED0_JITTER);
    }

    const PINNED_SEED0_JITTER: [f64; 3] =
        [0.8808101532094496, -1.0796368842020128, -1.3911947797442994];
}
