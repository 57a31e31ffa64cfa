//! raceway-core: the physics of a deep-groove ball bearing with a distributed
//! outer-race defect, the integrators that solve it, and the spectral features
//! that a vibration analyst reads.
//!
//! This crate does no I/O: it takes parameters and returns results. The
//! contract it implements is `shared/MODEL.md` of the project; each module
//! cites the section it implements.
//!
//! Entry point: [`simulate`] (one case) or [`Workspace::simulate_batch`]
//! (cases in SIMD lanes), with [`CaseParams`] (validated physics, built from
//! a [`CaseSpec`]) and [`SolverConfig`].
//!
//! Folders by stage, imports one way (`simulate` → `model`, `solve`,
//! `signal`; `model` → `solve::ode`; `signal` → `model::kinematics`):
//! - [`model`]: the bearing (parameters, contacts, defect, equations of
//!   motion, equilibrium);
//! - [`solve`]: the ODE trait and integrators, knowing nothing of bearings;
//! - [`signal`]: sampling, spectra, features, Poincaré section;
//! - [`simulate`]: one case end to end, and batches of cases.

pub mod error;
pub mod model;
pub mod signal;
pub mod simulate;
pub mod solve;
#[cfg(test)]
mod test_util;
mod trig;

pub use error::{CaseError, ParamError, Requirement};
pub use model::batch::MAX_LANES;
pub use model::defect::DefectProfile;
pub use model::params::{BallModel, CaseParams, CaseSpec, MAX_BALLS};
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
