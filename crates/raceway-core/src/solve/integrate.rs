//! Explicit Runge–Kutta integrators, generic over [`OdeSystem`] and knowing
//! nothing of bearings (MODEL.md §6).
//!
//! - [`Rk4`]: the classical fixed-step fourth-order method.
//! - [`Dopri5`]: Dormand–Prince 5(4) with error control, FSAL and the
//!   fourth-order continuous extension (dense output) of Hairer, Nørsett &
//!   Wanner, *Solving ODEs I*, II.5–6.
//!
//! Both count their work in [`IntegratorStats`]. Neither allocates per step.

use thiserror::Error;

use crate::solve::ode::OdeSystem;

/// Work counters of an integration.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[non_exhaustive]
pub struct IntegratorStats {
    /// Accepted steps.
    pub steps: u64,
    /// Rejected steps (adaptive only).
    pub rejected_steps: u64,
    /// Right-hand-side evaluations.
    pub rhs_evals: u64,
}

impl std::ops::Add for IntegratorStats {
    type Output = IntegratorStats;
    /// The work of two integrations together.
    fn add(self, other: IntegratorStats) -> IntegratorStats {
        IntegratorStats {
            steps: self.steps + other.steps,
            rejected_steps: self.rejected_steps + other.rejected_steps,
            rhs_evals: self.rhs_evals + other.rhs_evals,
        }
    }
}

/// Workspace of the classical RK4 method:
/// y_{n+1} = y_n + h/6 (k1 + 2k2 + 2k3 + k4).
#[derive(Clone, Debug)]
pub struct Rk4 {
    k1: Vec<f64>,
    k2: Vec<f64>,
    k3: Vec<f64>,
    k4: Vec<f64>,
    stage: Vec<f64>,
    /// Work done so far.
    pub stats: IntegratorStats,
}

impl Rk4 {
    /// A workspace for systems of dimension `dim`.
    pub fn new(dim: usize) -> Rk4 {
        Rk4 {
            k1: vec![0.0; dim],
            k2: vec![0.0; dim],
            k3: vec![0.0; dim],
            k4: vec![0.0; dim],
            stage: vec![0.0; dim],
            stats: IntegratorStats::default(),
        }
    }

    /// One step of size `step_s` from (t_s, y), updating `y` in place.
    #[inline(always)]
    pub fn step<S: OdeSystem + ?Sized>(
        &mut self,
        system: &S,
        t_s: f64,
        y: &mut [f64],
        step_s: f64,
    ) {
        system.rhs(t_s, y, &mut self.k1);
        self.stats.rhs_evals += 1;
        self.step_from_derivative(system, t_s, y, step_s);
    }

    /// Where the caller may put f(t_s, y) before [`Rk4::step_from_derivative`]
    /// (k1), when it has evaluated it anyway (an observer at a sample time).
    pub fn derivative_mut(&mut self) -> &mut [f64] {
        &mut self.k1
    }

    /// One step from (t_s, y) whose k1 = f(t_s, y) is already in
    /// [`Rk4::derivative_mut`]: three evaluations instead of four, and the
    /// same arithmetic as [`Rk4::step`].
    #[inline(always)]
    pub fn step_from_derivative<S: OdeSystem + ?Sized>(
        &mut self,
        system: &S,
        t_s: f64,
        y: &mut [f64],
        step_s: f64,
    ) {
        let h = step_s;
        let half = 0.5 * h;
        for ((s, &yi), &k) in self.stage.iter_mut().zip(y.iter()).zip(&self.k1) {
            *s = yi + half * k;
        }
        system.rhs(t_s + half, &self.stage, &mut self.k2);
        for ((s, &yi), &k) in self.stage.iter_mut().zip(y.iter()).zip(&self.k2) {
            *s = yi + half * k;
        }
        system.rhs(t_s + half, &self.stage, &mut self.k3);
        for ((s, &yi), &k) in self.stage.iter_mut().zip(y.iter()).zip(&self.k3) {
            *s = yi + h * k;
        }
        system.rhs(t_s + h, &self.stage, &mut self.k4);
        let sixth = h / 6.0;
        for ((((yi, &a), &b), &c), &d) in y
            .iter_mut()
            .zip(&self.k1)
            .zip(&self.k2)
            .zip(&self.k3)
            .zip(&self.k4)
        {
            *yi += sixth * (a + 2.0 * (b + c) + d);
        }
        self.stats.steps += 1;
        self.stats.rhs_evals += 3;
    }

    /// `n_steps` steps of `step_s` from `t0_s`; step i starts at t0 + i·h
    /// (computed as a product, so times do not drift).
    pub fn advance<S: OdeSystem + ?Sized>(
        &mut self,
        system: &S,
        t0_s: f64,
        y: &mut [f64],
        step_s: f64,
        n_steps: u64,
    ) {
        for i in 0..n_steps {
            self.step(system, t0_s + i as f64 * step_s, y, step_s);
        }
    }
}

/// Relative and absolute tolerances of the adaptive pair: the local error
/// of component i must satisfy |err_i| ≤ atol_i + rtol·max(|y_i|, |y_i,new|)
/// in the RMS norm.
#[derive(Clone, Debug, PartialEq)]
pub struct Tolerances {
    /// Relative tolerance.
    pub rtol: f64,
    /// Absolute tolerance per component (same length as the state).
    pub atol: Vec<f64>,
}

/// Why the adaptive integrator stopped, from [`Dopri5::step`].
#[derive(Clone, Copy, Debug, Error, PartialEq)]
#[non_exhaustive]
pub enum AdaptiveError {
    /// The step fell below the smallest allowed without meeting the
    /// tolerance (or the state stayed non-finite).
    #[error(
        "the step fell to {step_s:e} s at t = {time_s:.6} s without meeting the tolerance \
         (a state that is diverging or not finite does this too)"
    )]
    StepSizeUnderflow {
        /// Time of the failure, s.
        time_s: f64,
        /// The step, s.
        step_s: f64,
    },
    /// More than the allowed number of steps.
    #[error("exceeded {max_steps} steps at t = {time_s:.6} s")]
    TooManySteps {
        /// Time reached, s.
        time_s: f64,
        /// The limit.
        max_steps: u64,
    },
}

// Dormand–Prince 5(4) tableau.
const C2: f64 = 1.0 / 5.0;
const C3: f64 = 3.0 / 10.0;
const C4: f64 = 4.0 / 5.0;
const C5: f64 = 8.0 / 9.0;
const A21: f64 = 1.0 / 5.0;
const A31: f64 = 3.0 / 40.0;
const A32: f64 = 9.0 / 40.0;
const A41: f64 = 44.0 / 45.0;
const A42: f64 = -56.0 / 15.0;
const A43: f64 = 32.0 / 9.0;
const A51: f64 = 19372.0 / 6561.0;
const A52: f64 = -25360.0 / 2187.0;
const A53: f64 = 64448.0 / 6561.0;
const A54: f64 = -212.0 / 729.0;
const A61: f64 = 9017.0 / 3168.0;
const A62: f64 = -355.0 / 33.0;
const A63: f64 = 46732.0 / 5247.0;
const A64: f64 = 49.0 / 176.0;
const A65: f64 = -5103.0 / 18656.0;
const A71: f64 = 35.0 / 384.0;
const A73: f64 = 500.0 / 1113.0;
const A74: f64 = 125.0 / 192.0;
const A75: f64 = -2187.0 / 6784.0;
const A76: f64 = 11.0 / 84.0;
// Error coefficients b − b̂.
const E1: f64 = 71.0 / 57600.0;
const E3: f64 = -71.0 / 16695.0;
const E4: f64 = 71.0 / 1920.0;
const E5: f64 = -17253.0 / 339200.0;
const E6: f64 = 22.0 / 525.0;
const E7: f64 = -1.0 / 40.0;
// Dense output (Hairer's contd5).
const D1: f64 = -12715105075.0 / 11282082432.0;
const D3: f64 = 87487479700.0 / 32700410799.0;
const D4: f64 = -10690763975.0 / 1880347072.0;
const D5: f64 = 701980252875.0 / 199316789632.0;
const D6: f64 = -1453857185.0 / 822651844.0;
const D7: f64 = 69997945.0 / 29380423.0;

/// Dormand–Prince 5(4) with step-size control, FSAL and dense output.
///
/// Use: [`Dopri5::new`], then [`Dopri5::step`] repeatedly; after each
/// accepted step, [`Dopri5::interpolate`] evaluates the solution anywhere in
/// [`Dopri5::t_prev`], [`Dopri5::t`].
#[derive(Clone, Debug)]
pub struct Dopri5 {
    tol: Tolerances,
    t: f64,
    t_prev: f64,
    h: f64,
    h_max: f64,
    h_min: f64,
    max_steps: u64,
    y: Vec<f64>,
    y_new: Vec<f64>,
    stage: Vec<f64>,
    k: [Vec<f64>; 7],
    dense: [Vec<f64>; 5],
    /// Previous accepted error norm for the PI controller.
    err_prev: f64,
    /// Work done so far.
    pub stats: IntegratorStats,
}

impl Dopri5 {
    /// Starts at (t0, y0) with initial step `h0_s`, at most `h_max_s`.
    pub fn new<S: OdeSystem + ?Sized>(
        system: &S,
        t0_s: f64,
        y0: &[f64],
        tol: Tolerances,
        h0_s: f64,
        h_max_s: f64,
        max_steps: u64,
    ) -> Dopri5 {
        let n = y0.len();
        assert_eq!(tol.atol.len(), n, "one atol per state component");
        let z = || vec![0.0; n];
        let mut s = Dopri5 {
            tol,
            t: t0_s,
            t_prev: t0_s,
            h: h0_s.min(h_max_s),
            h_max: h_max_s,
            h_min: 1e-14 * (1.0 + t0_s.abs()),
            max_steps,
            y: y0.to_vec(),
            y_new: z(),
            stage: z(),
            k: [z(), z(), z(), z(), z(), z(), z()],
            dense: [y0.to_vec(), z(), z(), z(), z()],
            err_prev: 1e-4,
            stats: IntegratorStats::default(),
        };
        system.rhs(t0_s, y0, &mut s.k[0]);
        s.stats.rhs_evals += 1;
        s
    }

    /// Current time (end of the last accepted step), s.
    pub fn t(&self) -> f64 {
        self.t
    }

    /// Start of the last accepted step, s.
    pub fn t_prev(&self) -> f64 {
        self.t_prev
    }

    /// Current state.
    pub fn y(&self) -> &[f64] {
        &self.y
    }

    /// The step size the controller proposes next, s.
    pub fn proposed_step_s(&self) -> f64 {
        self.h
    }

    /// stage = y + h Σ_j a_j k_j over the first `N` stages, with the
    /// coefficient array fixed at compile time so the loop unrolls.
    #[inline(always)]
    fn stage_sum<const N: usize>(&mut self, a: [f64; N], h: f64) {
        let ha: [f64; N] = a.map(|c| h * c);
        let k: [&[f64]; N] = std::array::from_fn(|j| self.k[j].as_slice());
        let len = self.y.len();
        let (stage, y) = (&mut self.stage[..len], &self.y[..len]);
        for i in 0..len {
            let mut acc = 0.0;
            for j in 0..N {
                acc += ha[j] * k[j][i];
            }
            stage[i] = y[i] + acc;
        }
    }

    /// Takes one accepted step (retrying rejected ones), updating the dense
    /// output. Returns the accepted step size.
    pub fn step<S: OdeSystem + ?Sized>(&mut self, system: &S) -> Result<f64, AdaptiveError> {
        const SAFETY: f64 = 0.9;
        const FAC_MIN: f64 = 0.2;
        const FAC_MAX: f64 = 10.0;
        // PI controller exponents (Hairer's dopri5: α = 1/5 − 0.75β, β = 0.04).
        const BETA: f64 = 0.04;
        const ALPHA: f64 = 0.2 - 0.75 * BETA;
        let mut rejected_last = false;
        loop {
            if self.stats.steps + self.stats.rejected_steps >= self.max_steps {
                return Err(AdaptiveError::TooManySteps {
                    time_s: self.t,
                    max_steps: self.max_steps,
                });
            }
            let h = self.h;
            if h < self.h_min {
                return Err(AdaptiveError::StepSizeUnderflow {
                    time_s: self.t,
                    step_s: h,
                });
            }
            let t = self.t;
            self.stage_sum([A21], h);
            system.rhs(t + C2 * h, &self.stage, &mut self.k[1]);
            self.stage_sum([A31, A32], h);
            system.rhs(t + C3 * h, &self.stage, &mut self.k[2]);
            self.stage_sum([A41, A42, A43], h);
            system.rhs(t + C4 * h, &self.stage, &mut self.k[3]);
            self.stage_sum([A51, A52, A53, A54], h);
            system.rhs(t + C5 * h, &self.stage, &mut self.k[4]);
            self.stage_sum([A61, A62, A63, A64, A65], h);
            system.rhs(t + h, &self.stage, &mut self.k[5]);
            self.stage_sum([A71, 0.0, A73, A74, A75, A76], h);
            std::mem::swap(&mut self.stage, &mut self.y_new);
            system.rhs(t + h, &self.y_new, &mut self.k[6]);
            self.stats.rhs_evals += 6;

            let mut err_sq = 0.0;
            for i in 0..self.y.len() {
                let e = h
                    * (E1 * self.k[0][i]
                        + E3 * self.k[2][i]
                        + E4 * self.k[3][i]
                        + E5 * self.k[4][i]
                        + E6 * self.k[5][i]
                        + E7 * self.k[6][i]);
                let sc =
                    self.tol.atol[i] + self.tol.rtol * self.y[i].abs().max(self.y_new[i].abs());
                let r = e / sc;
                err_sq += r * r;
            }
            let err = (err_sq / self.y.len() as f64).sqrt();

            if err <= 1.0 && err.is_finite() {
                // Accept: build the dense output before the FSAL swap.
                for i in 0..self.y.len() {
                    let y0 = self.y[i];
                    let y1 = self.y_new[i];
                    let dy = y1 - y0;
                    let bspl = h * self.k[0][i] - dy;
                    self.dense[0][i] = y0;
                    self.dense[1][i] = dy;
                    self.dense[2][i] = bspl;
                    self.dense[3][i] = dy - h * self.k[6][i] - bspl;
                    self.dense[4][i] = h
                        * (D1 * self.k[0][i]
                            + D3 * self.k[2][i]
                            + D4 * self.k[3][i]
                            + D5 * self.k[4][i]
                            + D6 * self.k[5][i]
                            + D7 * self.k[6][i]);
                }
                std::mem::swap(&mut self.y, &mut self.y_new);
                self.k.swap(0, 6); // FSAL: k7 of this step is k1 of the next.
                self.t_prev = t;
                self.t = t + h;
                self.stats.steps += 1;
                let err_floor = err.max(1e-10);
                let mut fac = SAFETY * err_floor.powf(-ALPHA) * self.err_prev.powf(BETA);
                fac = fac.clamp(FAC_MIN, FAC_MAX);
                if rejected_last {
                    fac = fac.min(1.0);
                }
                self.err_prev = err_floor.max(1e-4);
                self.h = (h * fac).min(self.h_max);
                return Ok(h);
            }
            self.stats.rejected_steps += 1;
            rejected_last = true;
            let fac = if err.is_finite() {
                (SAFETY * err.powf(-0.2)).clamp(FAC_MIN, 1.0)
            } else {
                FAC_MIN
            };
            self.h = h * fac;
        }
    }

    /// The dense-output solution at `t_s` ∈ [t_prev, t] (fourth order).
    pub fn interpolate(&self, t_s: f64, out: &mut [f64]) {
        let h = self.t - self.t_prev;
        let theta = if h > 0.0 {
            (t_s - self.t_prev) / h
        } else {
            1.0
        };
        let theta1 = 1.0 - theta;
        let [d0, d1, d2, d3, d4] = &self.dense;
        for i in 0..out.len() {
            out[i] = d0[i] + theta * (d1[i] + theta1 * (d2[i] + theta * (d3[i] + theta1 * d4[i])));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Harmonic oscillator ẍ = −ω² x.
    struct Oscillator {
        omega: f64,
    }

    impl OdeSystem for Oscillator {
        fn dim(&self) -> usize {
            2
        }
        fn rhs(&self, _t: f64, y: &[f64], dy: &mut [f64]) {
            dy[0] = y[1];
            dy[1] = -self.omega * self.omega * y[0];
        }
    }

    #[test]
    fn rk4_is_fourth_order_on_an_oscillator() {
        let sys = Oscillator { omega: 2.0 };
        let error = |h: f64| {
            let n = (1.0 / h).round() as u64;
            let mut rk = Rk4::new(2);
            let mut y = [1.0, 0.0];
            rk.advance(&sys, 0.0, &mut y, h, n);
            (y[0] - 2f64.cos()).abs()
        };
        let ratio = error(0.02) / error(0.01);
        assert!((ratio - 16.0).abs() < 1.0, "ratio {ratio}");
    }

    #[test]
    fn dopri5_meets_tolerance_and_dense_output_is_accurate() {
        let sys = Oscillator { omega: 3.0 };
        let tol = Tolerances {
            rtol: 1e-8,
            atol: vec![1e-10; 2],
        };
        let mut s = Dopri5::new(&sys, 0.0, &[1.0, 0.0], tol, 1e-3, 1.0, 1_000_000);
        let mut out = [0.0; 2];
        let mut worst: f64 = 0.0;
        while s.t() < 5.0 {
            s.step(&sys).unwrap();
            for i in 0..4 {
                let t = s.t_prev() + (s.t() - s.t_prev()) * i as f64 / 4.0;
                s.interpolate(t, &mut out);
                worst = worst.max((out[0] - (3.0 * t).cos()).abs());
            }
        }
        assert!(worst < 1e-6, "worst interpolation error {worst}");
        assert!(s.stats.steps > 10 && s.stats.steps < 2000, "{:?}", s.stats);
        // FSAL: 6 evaluations per attempted step plus the first.
        assert_eq!(
            s.stats.rhs_evals,
            1 + 6 * (s.stats.steps + s.stats.rejected_steps)
        );
    }

    /// Each [`AdaptiveError`] carries where it happened, and reads as an
    /// error with its data in the words.
    #[test]
    fn adaptive_errors_carry_their_data_and_read_as_errors() {
        let sys = Oscillator { omega: 3.0 };
        let tol = Tolerances {
            rtol: 1e-8,
            atol: vec![1e-10; 2],
        };
        let mut s = Dopri5::new(&sys, 0.0, &[1.0, 0.0], tol, 1e-3, 1.0, 2);
        let err = loop {
            if let Err(e) = s.step(&sys) {
                break e;
            }
        };
        let t = s.t();
        assert!(t > 0.0);
        assert_eq!(
            err,
            AdaptiveError::TooManySteps {
                time_s: t,
                max_steps: 2
            }
        );
        let as_error: &dyn std::error::Error = &err;
        assert_eq!(
            as_error.to_string(),
            format!("exceeded 2 steps at t = {t:.6} s")
        );

        /// ẏ = NaN: every step is rejected until the step underflows.
        struct NotFinite;
        impl OdeSystem for NotFinite {
            fn dim(&self) -> usize {
                1
            }
            fn rhs(&self, _t: f64, _y: &[f64], dy: &mut [f64]) {
                dy[0] = f64::NAN;
            }
        }
        let tol = Tolerances {
            rtol: 1e-6,
            atol: vec![1e-6],
        };
        let mut s = Dopri5::new(&NotFinite, 0.0, &[0.0], tol, 1e-3, 1.0, 1_000_000);
        match s.step(&NotFinite) {
            Err(e @ AdaptiveError::StepSizeUnderflow { time_s, step_s }) => {
                assert_eq!(time_s, 0.0);
                assert!(step_s < 1e-14 && step_s > 0.0, "{step_s:e}");
                assert_eq!(s.stats.steps, 0);
                let text = e.to_string();
                assert!(
                    text.starts_with(&format!("the step fell to {step_s:e} s at t = 0.000000 s")),
                    "{text}"
                );
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn dopri5_rejects_and_recovers_from_a_too_large_first_step() {
        let sys = Oscillator { omega: 50.0 };
        let tol = Tolerances {
            rtol: 1e-9,
            atol: vec![1e-12; 2],
        };
        let mut s = Dopri5::new(&sys, 0.0, &[1.0, 0.0], tol, 0.5, 1.0, 1_000_000);
        while s.t() < 1.0 {
            s.step(&sys).unwrap();
        }
        assert!(s.stats.rejected_steps > 0);
        let exact = (50.0 * s.t()).cos();
        assert!((s.y()[0] - exact).abs() < 1e-6, "{} vs {exact}", s.y()[0]);
    }
}
