//! The bearing: parameters, kinematics, Hertz contacts, the defect, the
//! equations of motion (one case, and L cases in SIMD lanes) and the static
//! equilibrium that starts every case (MODEL.md §1–5).
//!
//! The crate root re-exports what a case is built from ([`crate::CaseSpec`],
//! [`crate::CaseParams`] and the types of their fields); this module's own
//! public items are for a caller who integrates the equations of motion
//! itself: the two ball models as [`crate::solve::OdeSystem`]s, the static
//! equilibrium that starts them, the absolute-tolerance scales of their
//! states, and the derived constants a [`crate::CaseParams`] carries
//! ([`Kinematics`], [`HertzConstants`]). The batch in SIMD lanes, the
//! ball-centre path tables and the lane arithmetic are internal.
//!
//! Owns the physics. May import: `crate::solve::ode` (the `OdeSystem`
//! trait it implements), `crate::error`, the private `trig` kernels.
//! Knows nothing of integrators, sampling or spectra.
//!
//! Inside, imports run one way: `kinematics`, `hertz`, `defect`, `lanes` (element-wise SIMD values) are
//! leaves;
//! `defect_path` tabulates a `defect`'s ball-centre path; `housing` (the
//! mount and the sensor's laws) is a leaf; `defect_site` places the defect
//! of a case; `invariants` (energy, momentum) reads `bearing`;
//! `params` validates a spec with them; `bearing` and `equilibrium` read
//! `params`; `batch` is `bearing` in lanes.

pub(crate) mod batch;
pub(crate) mod bearing;
pub(crate) mod defect;
pub(crate) mod defect_path;
pub(crate) mod defect_site;
pub(crate) mod equilibrium;
pub(crate) mod hertz;
pub(crate) mod housing;
mod invariants;
pub(crate) mod jitter;
pub(crate) mod kinematics;
pub(crate) mod lanes;
mod literal_tests;
pub(crate) mod massless;
pub(crate) mod params;

pub use bearing::{InertialBearing, state_scales};
pub use equilibrium::{Equilibrium, solve_static_equilibrium};
pub use hertz::HertzConstants;
pub use kinematics::Kinematics;
pub use massless::MasslessBearing;
