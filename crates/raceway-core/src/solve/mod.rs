//! Solving ẏ = f(t, y): the [`OdeSystem`] seam and the Runge–Kutta
//! integrators (MODEL.md §6).
//!
//! Owns the numerics and knows nothing of bearings. Imports nothing of this
//! crate: the models implement `OdeSystem`, and `simulate` drives the
//! integrators.

pub(crate) mod integrate;
pub(crate) mod ode;

pub use integrate::{AdaptiveError, Dopri5, IntegratorStats, Rk4, Tolerances};
pub use ode::OdeSystem;
