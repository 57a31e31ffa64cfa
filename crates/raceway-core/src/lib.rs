//! raceway-core: the physics of a deep-groove ball bearing with a distributed
//! defect, the integrators that solve it, and the spectral features that a
//! vibration analyst reads.
//!
//! This crate does no I/O: it takes parameters and returns results or
//! structured errors. The contract it implements is `shared/MODEL.md` of the
//! project; each module cites the section it implements.
//!
//! # Building and running a case
//!
//! A case is a [`CaseSpec`] (raw SI values with the unit in each name, from
//! [`CaseSpec::paper_table1`] and changed field by field; its fields' types
//! are all here: [`BallModel`], [`DefectProfile`], [`DefectLocation`],
//! [`DefectPath`], [`Housing`] and [`Pedestal`], [`RecordedBody`],
//! [`Sensor`]), validated into [`CaseParams`] ([`ParamError`] names the
//! field and its bound), and run with a [`SolverConfig`] by [`simulate`]
//! (one case) or a [`Workspace`] (one per thread: [`Workspace::simulate`],
//! and [`Workspace::simulate_batch`] for cases in SIMD lanes, bitwise the
//! same results). A [`CaseResult`] carries the [`Features`] row
//! ([`FEATURE_COLUMNS`] names its columns and units); a case that cannot
//! run gives a [`CaseError`].
//!
//! ```
//! use raceway_core::{
//!     CaseParams, CaseSpec, DefectLocation, Housing, Pedestal, SolverConfig, simulate,
//! };
//!
//! // MODEL.md §1 at 1200 rpm, a 10 µm wavy defect on the outer race.
//! let mut spec = CaseSpec::paper_table1(1200.0);
//! assert_eq!(spec.defect_location, DefectLocation::Outer);
//! spec.defect_amplitude_m = 10e-6;
//! let params = CaseParams::new(spec.clone()).expect("MODEL.md's values are valid");
//!
//! // A short record (0.05 s after 0.01 s of settling) keeps this quick.
//! let mut config = SolverConfig::contract_defaults();
//! config.settle_s = 0.01;
//! config.record_s = 0.05;
//! let result = simulate(&params, &config).expect("the default case runs");
//! let features = &result.features;
//! assert_eq!(features.bpfo_hz, params.kinematics().bpfo_hz);
//! // The load presses the inner ring about 19.9 µm down (MODEL.md §5).
//! assert!((features.static_deflection_um - 19.89).abs() < 0.05);
//! assert!(features.rms_ms2 > 0.0);
//!
//! // A bad value is refused with its field and bound.
//! spec.ball_mass_kg = -1.0;
//! let error = CaseParams::new(spec.clone()).unwrap_err();
//! assert_eq!(error.field(), "ball_mass_kg");
//! assert_eq!(error.to_string(), "ball_mass_kg = -1 is out of range: must be > 0");
//!
//! // MODEL.md §9: the housing on its mount.
//! spec.ball_mass_kg = 0.0293;
//! spec.housing = Housing::Pedestal(Pedestal::model_defaults());
//! assert!(CaseParams::new(spec).is_ok());
//! ```
//!
//! # Spectra
//!
//! [`signal::spectrum`] works on any sampled signal, `(&[f64],
//! sample_rate_hz)`, and knows nothing of bearings: here a 2 m/s² sine at
//! 50 Hz, sampled at 1 kHz for 1 s, reads 2 m/s² at 50 Hz.
//!
//! ```
//! use raceway_core::signal::spectrum::{amplitude_spectrum, find_peak};
//!
//! let sample_rate_hz = 1000.0;
//! let signal: Vec<f64> = (0..1000)
//!     .map(|i| 2.0 * (std::f64::consts::TAU * 50.0 * i as f64 / sample_rate_hz).sin())
//!     .collect();
//! let (freqs_hz, amp) = amplitude_spectrum(&signal, sample_rate_hz);
//! assert_eq!(freqs_hz[50], 50.0);
//! assert!((amp[50] - 2.0).abs() < 1e-9);
//! let line = find_peak(&amp, signal.len(), sample_rate_hz, 49.5, 0.02);
//! assert_eq!(line.bin, 50);
//! assert!((line.freq_hz - 50.0).abs() < 1e-9 && (line.amp - 2.0).abs() < 1e-9);
//! ```
//!
//! # Modules
//!
//! Folders by stage, imports one way (`simulate` → `model`, `solve`,
//! `signal`; `model` → `solve`; `signal` → `model`'s kinematics). The root
//! re-exports everything a caller needs to build and run a case; the public
//! modules are for a caller who goes further:
//! - [`model`]: the equations of motion of either ball model as an
//!   [`solve::OdeSystem`], and the static equilibrium that starts them;
//! - [`solve`]: the ODE trait and the integrators, knowing nothing of
//!   bearings;
//! - [`signal`]: decimation, spectra, features and the periodicity
//!   tolerance, on plain sampled signals.
//!
//! One case end to end, the batches in SIMD lanes, the ball-centre path
//! tables and the errors live in private modules behind the re-exports.

#![warn(missing_docs, unreachable_pub)]

#[doc(hidden)]
pub mod bench_support;
mod error;
pub mod model;
mod random;
pub mod signal;
mod simulate;
pub mod solve;
#[cfg(test)]
mod test_util;
mod trig;

pub use error::{CaseError, ParamError, Requirement};
pub use model::defect::{DefectLocation, DefectPath, DefectProfile};
pub use model::params::{
    BallModel, CaseParams, CaseSpec, Contact, DefectDepthFelt, Housing, MAX_BALLS, Pedestal,
    RecordedBody, Sensor,
};
pub use random::SIGNAL_GENERATOR;
pub use signal::features::{FEATURE_COLUMNS, Features};
pub use simulate::{
    CaseResult, EquilibriumSummary, Method, RecordedSignals, Simd, SolverConfig, SolverStats,
    SpectrumOutput, Workspace, simulate,
};

/// Cases per batch on this CPU: [`Simd::lanes`] of [`Simd::Best`] (8 with
/// AVX-512F, 4 with AVX2, 2 on the baseline).
pub fn lanes() -> usize {
    Simd::Best.lanes()
}
