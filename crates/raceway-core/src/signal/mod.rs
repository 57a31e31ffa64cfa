//! From a sampled response to what an analyst reads: anti-aliased
//! decimation, Hann and squared-envelope spectra, line search, the features
//! row, and the stroboscopic (Poincaré) section (MODEL.md §6–8).
//!
//! Spectra take `(&[f64], sample_rate_hz)` and know nothing of bearings;
//! `features` reads [`crate::model::Kinematics`] for the frequencies of the
//! lines it looks up. May import nothing else of this crate.

pub mod features;
pub mod poincare;
pub mod sampling;
pub mod spectrum;
