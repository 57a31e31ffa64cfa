//! The seam between models and integrators.

/// A first-order ODE system ẏ = f(t, y).
///
/// Implementations must not allocate in [`OdeSystem::rhs`]: it is called
/// millions of times per case.
pub trait OdeSystem {
    /// Number of state components.
    fn dim(&self) -> usize;

    /// Writes f(t, y) into `dy`. `y.len() == dy.len() == self.dim()`.
    fn rhs(&self, t_s: f64, y: &[f64], dy: &mut [f64]);
}
