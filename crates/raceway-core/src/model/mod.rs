//! The bearing: parameters, kinematics, Hertz contacts, the defect, the
//! equations of motion (one case, and L cases in SIMD lanes) and the static
//! equilibrium that starts every case (MODEL.md §1–5).
//!
//! Owns the physics. May import: [`crate::solve::ode`] (the `OdeSystem`
//! trait it implements), [`crate::error`], the private `trig` kernels.
//! Knows nothing of integrators, sampling or spectra.
//!
//! Inside, imports run one way: `kinematics`, `hertz`, `defect`, `lanes` (element-wise SIMD values) are
//! leaves;
//! `defect_path` tabulates a `defect`'s ball-centre path; `housing` (the
//! mount and the sensor's laws) is a leaf; `defect_site` places the defect
//! of a case; `invariants` (energy, momentum) reads `bearing`;
//! `params` validates a spec with them; `bearing` and `equilibrium` read
//! `params`; `batch` is `bearing` in lanes.

pub mod batch;
pub mod bearing;
pub mod defect;
pub mod defect_path;
pub(crate) mod defect_site;
pub mod equilibrium;
pub mod hertz;
pub mod housing;
mod invariants;
pub mod kinematics;
pub(crate) mod lanes;
mod literal_tests;
pub mod massless;
pub mod params;

pub use bearing::{
    BearingCommon, ContactObserver, InertialBearing, X_ACCEL, Y_ACCEL, state_scales,
};
pub use massless::MasslessBearing;
