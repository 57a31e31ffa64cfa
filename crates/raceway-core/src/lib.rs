//! raceway-core: the physics of a deep-groove ball bearing with a distributed
//! outer-race defect, the integrators that solve it, and the spectral features
//! that a vibration analyst reads.
//!
//! This crate does no I/O: it takes parameters and returns results. The
//! contract it implements is `shared/MODEL.md` of the project; each module
//! cites the section it implements.
//!
//! Entry point: [`simulate`] (one case), with [`CaseParams`] (validated
//! physics, built from a [`CaseSpec`]) and [`SolverConfig`].

pub mod batch;
pub mod defect;
pub mod equilibrium;
pub mod error;
pub mod features;
pub mod hertz;
pub mod integrate;
pub mod kinematics;
pub mod model;
pub mod ode;
pub mod params;
pub mod poincare;
pub mod sampling;
pub mod simulate;
pub mod spectrum;
#[cfg(test)]
mod test_util;
mod trig;

pub use error::{CaseError, ParamError};
pub use features::{FEATURE_COLUMNS, Features};
pub use params::{BallModel, CaseParams, CaseSpec, DefectProfile};
pub use simulate::{
    CaseResult, EquilibriumSummary, Method, RecordedSignals, Simd, SolverConfig, SolverStats,
    SpectrumOutput, simulate,
};
