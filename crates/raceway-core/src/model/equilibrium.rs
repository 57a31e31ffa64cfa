//! Static equilibrium of the healthy bearing at t = 0 (MODEL.md §5): the
//! initial state of every case.
//!
//! With R_a = 0, e = 0 and all velocities 0, each ball's radial equation
//! K_i⟨δ_i⟩^{3/2} − K_o⟨δ_o⟩^{3/2} + F_c = 0 is monotone in u_j and is solved
//! exactly for a given ring position (safeguarded Newton on the outer
//! deflection). Since F_c > 0 presses every ball outwards, a ball clear of
//! the inner race sits against the outer race carrying only F_c (the
//! unloaded-ball rule). That reduces the
//! problem to two unknowns (x, y), solved by damped Newton with the analytic
//! Jacobian Σ k_j (cos θ_j, sin θ_j)ᵀ(cos θ_j, sin θ_j), where k_j is the
//! series stiffness dQ/dr of ball j; nalgebra does the 2×2 solves.

use std::f64::consts::PI;

use nalgebra::{Matrix2, Vector2};

use crate::error::CaseError;
use crate::model::params::{BallModel, CaseParams, Housing, RecordedBody};

/// The equilibrium state and the ball loads there.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub struct Equilibrium {
    /// Inner-ring centre, m.
    pub x_m: f64,
    /// Inner-ring centre, m (the load acts along +y).
    pub y_m: f64,
    /// Ball radial displacements u_j, m (empty for massless balls).
    pub ball_displacement_m: Vec<f64>,
    /// Inner-race contact force of each ball, N (0 for an unloaded ball).
    pub inner_load_n: Vec<f64>,
    /// Outer-race contact force of each ball, N (F_c for an unloaded
    /// inertial ball).
    pub outer_load_n: Vec<f64>,
    /// Newton iterations used.
    pub iterations: usize,
    /// Remaining ring force residual |Σ Q_j (cos θ_j, sin θ_j) − (0, W)|, N.
    pub residual_n: f64,
}

impl Equilibrium {
    /// The largest ball load (inner or outer contact), N.
    pub fn max_ball_load_n(&self) -> f64 {
        self.inner_load_n
            .iter()
            .chain(&self.outer_load_n)
            .fold(0.0f64, |m, &q| m.max(q))
    }

    /// The whole initial state of the case (MODEL.md §5, §9): this
    /// equilibrium's ring and balls; with a pedestal, shaft and housing both
    /// moved by W/k_h along +y (the mount carries the load) and the
    /// housing's [0, W/k_h, 0, 0] after the balls; with a sensor, its
    /// [x_b, y_b, 0, 0] at the recorded body.
    pub fn initial_state_of(&self, params: &CaseParams) -> Vec<f64> {
        let s = params.spec();
        let mut state = self.initial_state(s.balls);
        let mut body = (state[0], state[1]);
        if let Housing::Pedestal(p) = s.housing {
            let sag_m = if p.stiffness_n_per_m > 0.0 {
                s.load_n / p.stiffness_n_per_m
            } else {
                0.0
            };
            state[1] += sag_m;
            body = if s.signal == RecordedBody::Housing {
                (0.0, sag_m)
            } else {
                (state[0], state[1])
            };
            state.extend([0.0, sag_m, 0.0, 0.0]);
        }
        if s.sensor.is_some() {
            state.extend([body.0, body.1, 0.0, 0.0]);
        }
        state
    }

    /// The state vector [x, y, 0, 0, u…, 0…] for the given ball model.
    pub fn initial_state(&self, balls: BallModel) -> Vec<f64> {
        let mut s = vec![self.x_m, self.y_m, 0.0, 0.0];
        if balls == BallModel::Inertial {
            s.extend_from_slice(&self.ball_displacement_m);
            s.extend(std::iter::repeat_n(0.0, self.ball_displacement_m.len()));
        }
        s
    }
}

/// One ball's response to the ring's radial approach r: (Q_i, Q_o, u, dQ_i/dr).
#[derive(Clone, Copy, Debug)]
struct BallResponse {
    inner_n: f64,
    outer_n: f64,
    displacement_m: f64,
    stiffness_n_per_m: f64,
    /// The ball's potential V(r) with dV/dr = Q_i (its contacts' Hertz
    /// energy less the work of F_c), J: the ring's equilibrium minimises
    /// Σ V_j − W y, which is convex since every Q_j(r) is non-decreasing.
    potential_j: f64,
}

#[derive(Clone, Copy, Debug)]
enum BallLaw {
    /// Inertial ball: K_i, K_o, G_r/4, F_c.
    Inertial {
        ki: f64,
        ko: f64,
        quarter_clearance_m: f64,
        centrifugal_n: f64,
    },
    /// Massless ball: K (series), G_r/2.
    Massless { k: f64, half_clearance_m: f64 },
}

impl BallLaw {
    fn response(self, r_m: f64) -> BallResponse {
        match self {
            BallLaw::Massless {
                k,
                half_clearance_m,
            } => {
                let d = r_m - half_clearance_m;
                if d > 0.0 {
                    BallResponse {
                        inner_n: k * d * d.sqrt(),
                        outer_n: k * d * d.sqrt(),
                        displacement_m: 0.0,
                        stiffness_n_per_m: 1.5 * k * d.sqrt(),
                        potential_j: 0.4 * k * d * d * d.sqrt(),
                    }
                } else {
                    BallResponse {
                        inner_n: 0.0,
                        outer_n: 0.0,
                        displacement_m: 0.0,
                        stiffness_n_per_m: 0.0,
                        potential_j: 0.0,
                    }
                }
            }
            BallLaw::Inertial {
                ki,
                ko,
                quarter_clearance_m,
                centrifugal_n,
            } => {
                // Total approach shared by the two contacts: δ_i + δ_o = s.
                let s = r_m - 2.0 * quarter_clearance_m;
                let free_outer = (centrifugal_n / ko).powf(2.0 / 3.0);
                if s <= free_outer {
                    // Clear of the inner race: Q_o = F_c.
                    return BallResponse {
                        inner_n: 0.0,
                        outer_n: centrifugal_n,
                        displacement_m: quarter_clearance_m + free_outer,
                        stiffness_n_per_m: 0.0,
                        potential_j: 0.4 * ko * free_outer.powf(2.5)
                            - centrifugal_n * (quarter_clearance_m + free_outer),
                    };
                }
                // Solve h(δ_o) = K_i (s − δ_o)^{3/2} − K_o δ_o^{3/2} + F_c = 0,
                // decreasing on [free_outer, s]: safeguarded Newton.
                let h = |d: f64| ki * (s - d).max(0.0).powf(1.5) - ko * d.powf(1.5) + centrifugal_n;
                let (mut lo, mut hi) = (free_outer, s);
                // Start from the equal-share guess of the series law.
                let mut d = s * ki.powf(2.0 / 3.0) / (ki.powf(2.0 / 3.0) + ko.powf(2.0 / 3.0));
                d = d.clamp(lo, hi);
                for _ in 0..200 {
                    let hv = h(d);
                    if hv > 0.0 {
                        lo = d;
                    } else {
                        hi = d;
                    }
                    let dh = -1.5 * ki * (s - d).max(0.0).sqrt() - 1.5 * ko * d.sqrt();
                    let mut next = d - hv / dh;
                    if !(next > lo && next < hi) {
                        next = 0.5 * (lo + hi);
                    }
                    if (next - d).abs() <= 1e-15 * s {
                        d = next;
                        break;
                    }
                    d = next;
                }
                let di = s - d;
                let kin = 1.5 * ki * di.sqrt();
                let kout = 1.5 * ko * d.sqrt();
                BallResponse {
                    inner_n: ki * di * di.sqrt(),
                    outer_n: ko * d * d.sqrt(),
                    displacement_m: quarter_clearance_m + d,
                    stiffness_n_per_m: kin * kout / (kin + kout),
                    potential_j: 0.4 * ki * di * di * di.sqrt() + 0.4 * ko * d * d * d.sqrt()
                        - centrifugal_n * (quarter_clearance_m + d),
                }
            }
        }
    }
}

/// Solves the static equilibrium of the healthy bearing of `params` at
/// t = 0 (ball j at θ_d + 2π(j−1)/n_b), with e = 0.
///
/// # Errors
///
/// [`CaseError::Equilibrium`] when Newton's method does not converge (no
/// descent direction, or 500 iterations).
pub fn solve_static_equilibrium(params: &CaseParams) -> Result<Equilibrium, CaseError> {
    let ring = Ring::of(params);
    let (p, f, iterations) = ring.minimise(params)?;
    let s = params.spec();
    let responses: Vec<BallResponse> = ring
        .angles
        .iter()
        .map(|&(c, sn)| ring.law.response(p.x * c + p.y * sn))
        .collect();
    let ball_displacement_m = match s.balls {
        BallModel::Inertial => responses.iter().map(|b| b.displacement_m).collect(),
        BallModel::Massless => Vec::new(),
    };
    Ok(Equilibrium {
        x_m: p.x,
        y_m: p.y,
        ball_displacement_m,
        inner_load_n: responses.iter().map(|b| b.inner_n).collect(),
        outer_load_n: responses.iter().map(|b| b.outer_n).collect(),
        iterations,
        residual_n: f.norm(),
    })
}

/// Newton's iterations at most.
const MAX_ITERATIONS: usize = 500;

/// The relative residual accepted when the absolute test is below
/// round-off (see [`Ring::accepted_n`]).
const ROUND_OFF_TOLERANCE: f64 = 1e-9;

/// The ring's equilibrium problem: the minimum of the convex potential
/// Π(p) = Σ V_j(p·e_j) − W p_y, whose gradient is the force residual
/// F(p) = Σ Q_j e_j − (0, W) and whose Hessian is H = Σ k_j e_j e_jᵀ.
struct Ring {
    law: BallLaw,
    /// (cos θ_j, sin θ_j) of each ball at t = 0.
    angles: Vec<(f64, f64)>,
    /// (0, W), N.
    load: Vector2<f64>,
    /// max(W, F_c, 1e-9), N: what the residual is measured against.
    force_scale_n: f64,
    /// 1e-13 of the force scale, N: the residual accepted.
    tolerance_n: f64,
}

/// A point of the descent: the ring position p and Π, F, H there.
#[derive(Clone, Copy)]
struct Point {
    p: Vector2<f64>,
    pi: f64,
    f: Vector2<f64>,
    hess: Matrix2<f64>,
}

impl Ring {
    /// The problem of `params`' ball law, ball angles and load.
    fn of(params: &CaseParams) -> Ring {
        let s = params.spec();
        let law = match s.balls {
            BallModel::Inertial => BallLaw::Inertial {
                ki: params.hertz().inner_n_per_m15,
                ko: params.hertz().outer_n_per_m15,
                quarter_clearance_m: 0.25 * s.radial_clearance_m,
                centrifugal_n: params.centrifugal_force_n(),
            },
            BallModel::Massless => BallLaw::Massless {
                k: params.hertz().series_n_per_m15,
                half_clearance_m: 0.5 * s.radial_clearance_m,
            },
        };
        let angles = (0..s.n_balls)
            .map(|j| {
                let a = s.defect_center_rad + 2.0 * PI * j as f64 / s.n_balls as f64;
                (a.cos(), a.sin())
            })
            .collect();
        let force_scale_n = s.load_n.max(params.centrifugal_force_n()).max(1e-9);
        Ring {
            law,
            angles,
            load: Vector2::new(0.0, s.load_n),
            force_scale_n,
            tolerance_n: 1e-13 * force_scale_n,
        }
    }

    /// Π, F and H at the ring position `p`.
    fn evaluate(&self, p: Vector2<f64>) -> Point {
        let mut pi = -self.load.dot(&p);
        let mut f = -self.load;
        let mut hess = Matrix2::zeros();
        for &(c, sn) in &self.angles {
            let e = Vector2::new(c, sn);
            let b = self.law.response(p.dot(&e));
            pi += b.potential_j;
            f += b.inner_n * e;
            hess += b.stiffness_n_per_m * e * e.transpose();
        }
        Point { p, pi, f, hess }
    }

    /// The residual accepted at `point`, N. A very stiff bearing
    /// (youngs_modulus_gpa = 1e9) cannot meet the tolerance: one ulp of the
    /// ring position moves the force by more. There the round-off floor
    /// ‖H‖ ε ‖p‖ (a few times over) is accepted, up to
    /// [`ROUND_OFF_TOLERANCE`] of the force scale. A bearing of ordinary
    /// stiffness has its floor below the tolerance, so its equilibrium is
    /// the one the absolute test alone gives.
    fn accepted_n(&self, point: &Point) -> f64 {
        let floor_n = 4.0 * f64::EPSILON * point.hess.trace() * point.p.norm();
        self.tolerance_n
            .max(floor_n.min(ROUND_OFF_TOLERANCE * self.force_scale_n))
    }

    /// Damped Newton from the ring position where the ball on the load line
    /// carries the whole load (the centre with no load: any position clear
    /// of the races balances): the position, its residual F and the
    /// iterations spent.
    fn minimise(
        &self,
        params: &CaseParams,
    ) -> Result<(Vector2<f64>, Vector2<f64>, usize), CaseError> {
        let s = params.spec();
        let series_k = params.hertz().series_n_per_m15;
        // A stiffness scale for steps where H is singular (fewer than two balls
        // in contact): the series stiffness of one ball carrying W.
        let stiffness_scale = 1.5 * series_k.powf(2.0 / 3.0) * self.force_scale_n.cbrt();
        let start = if s.load_n == 0.0 {
            Vector2::zeros()
        } else {
            Vector2::new(
                0.0,
                0.5 * s.radial_clearance_m + (s.load_n / series_k).powf(2.0 / 3.0),
            )
        };
        let mut point = self.evaluate(start);
        let mut iterations = 0;
        while point.f.norm() > self.accepted_n(&point) {
            let not_converged = |iterations: usize| CaseError::Equilibrium {
                iterations,
                residual_n: point.f.norm(),
            };
            if iterations == MAX_ITERATIONS {
                return Err(not_converged(iterations));
            }
            iterations += 1;
            point = self
                .descend(&point, stiffness_scale)
                .ok_or_else(|| not_converged(iterations))?;
        }
        Ok((point.p, point.f, iterations))
    }

    /// One step from `from`: Newton on the regularised Hessian (a neutral
    /// direction, e.g. x with one ball loaded on the load line, stays put);
    /// when that is no descent direction, the gradient scaled by
    /// `stiffness_scale`. Each backtracks until the potential decreases
    /// (Armijo) or, near the solution where Π is flat to round-off, the
    /// residual does. `None` when neither direction gets there.
    fn descend(&self, from: &Point, stiffness_scale: f64) -> Option<Point> {
        let f = from.f;
        let regularised = from.hess + Matrix2::identity() * (1e-8 * from.hess.trace() + 1e-300);
        let newton = regularised
            .lu()
            .solve(&(-f))
            .filter(|d| d.iter().all(|v| v.is_finite()) && d.dot(&f) < 0.0);
        let gradient = -f / stiffness_scale;
        for direction in newton.into_iter().chain(std::iter::once(gradient)) {
            let mut lambda = 1.0;
            while lambda > 1e-12 {
                let trial = self.evaluate(from.p + lambda * direction);
                if trial.pi <= from.pi + 1e-4 * lambda * f.dot(&direction)
                    || trial.f.norm() < f.norm()
                {
                    return Some(trial);
                }
                lambda *= 0.5;
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::bearing::InertialBearing;
    use crate::model::massless::MasslessBearing;
    use crate::model::params::CaseSpec;
    use crate::solve::ode::OdeSystem;

    fn healthy(rpm: f64) -> CaseSpec {
        let mut s = CaseSpec::paper_table1(rpm);
        s.defect_amplitude_m = 0.0;
        s.unbalance_eccentricity_m = 0.0;
        s
    }

    #[test]
    fn defaults_match_the_contract() {
        let params = CaseParams::new(healthy(1200.0)).unwrap();
        let eq = solve_static_equilibrium(&params).unwrap();
        // Forces balance W to 1e-9 relative: check through the equations of
        // motion themselves (all accelerations vanish).
        let model = InertialBearing::new(&params);
        let y0 = eq.initial_state(BallModel::Inertial);
        let mut dy = vec![0.0; model.dim()];
        model.rhs(0.0, &y0, &mut dy);
        let w = 1000.0;
        let m_s = 0.2093;
        assert!((dy[2] * m_s).abs() < 1e-9 * w, "x force {}", dy[2] * m_s);
        assert!((dy[3] * m_s).abs() < 1e-9 * w, "y force {}", dy[3] * m_s);
        for a in &dy[4 + 7..] {
            assert!((a * 0.0293).abs() < 1e-9 * w, "ball force {}", a * 0.0293);
        }
        let sum_y: f64 = eq
            .inner_load_n
            .iter()
            .enumerate()
            .map(|(j, q)| q * (PI / 2.0 + 2.0 * PI * j as f64 / 7.0).sin())
            .sum();
        assert!((sum_y - w).abs() < 1e-9 * w);

        let q_max = eq.inner_load_n.iter().cloned().fold(0.0, f64::max);
        assert!((q_max - 720.0).abs() < 3.0, "most loaded ball {q_max} N");
        assert!(
            (eq.y_m * 1e6 - 19.89).abs() < 0.05,
            "y = {} um",
            eq.y_m * 1e6
        );
        assert!(eq.x_m.abs() < 1e-12);
        // Unloaded balls carry only their centrifugal force, 1.61 N at 1200 rpm.
        let fc = params.centrifugal_force_n();
        assert!((fc - 1.61).abs() < 0.01, "F_c = {fc}");
        let unloaded: Vec<_> = (0..7).filter(|&j| eq.inner_load_n[j] == 0.0).collect();
        assert!(!unloaded.is_empty());
        for j in unloaded {
            assert!(
                (eq.outer_load_n[j] - fc).abs() < 1e-9,
                "ball {j}: {}",
                eq.outer_load_n[j]
            );
        }
    }

    #[test]
    fn stribeck_for_zero_clearance_massless() {
        let mut spec = healthy(600.0);
        spec.radial_clearance_m = 0.0;
        spec.balls = BallModel::Massless;
        let params = CaseParams::new(spec).unwrap();
        let eq = solve_static_equilibrium(&params).unwrap();
        let q_max = eq.inner_load_n.iter().cloned().fold(0.0, f64::max);
        let stribeck = 4.37 * 1000.0 / 7.0;
        assert!(
            (q_max - stribeck).abs() / stribeck < 0.02,
            "{q_max} vs {stribeck}"
        );
        let model = MasslessBearing::new(&params);
        let mut dy = [0.0; 4];
        model.rhs(0.0, &eq.initial_state(BallModel::Massless), &mut dy);
        assert!((dy[3] * 0.2093).abs() < 1e-9 * 1000.0);
    }

    #[test]
    fn equilibrium_off_axis_defect_centre() {
        // θ_d = 30°: the ball set is not symmetric about the load, so x ≠ 0.
        let mut spec = healthy(900.0);
        spec.defect_center_rad = 30f64.to_radians();
        let params = CaseParams::new(spec).unwrap();
        let eq = solve_static_equilibrium(&params).unwrap();
        let model = InertialBearing::new(&params);
        let mut dy = vec![0.0; model.dim()];
        model.rhs(0.0, &eq.initial_state(BallModel::Inertial), &mut dy);
        for a in &dy[2..4] {
            assert!((a * 0.2093).abs() < 1e-9 * 1000.0);
        }
    }

    #[test]
    fn zero_load_centres_the_ring() {
        let mut spec = healthy(900.0);
        spec.load_n = 0.0;
        let params = CaseParams::new(spec).unwrap();
        let eq = solve_static_equilibrium(&params).unwrap();
        assert!(eq.y_m.abs() < 1e-9 && eq.x_m.abs() < 1e-9, "{eq:?}");
    }

    /// Solves and checks the equations of motion vanish (to 1e-9 of the
    /// force scale) at the equilibrium state.
    fn check_balanced(spec: CaseSpec) -> Equilibrium {
        let label = format!(
            "W={} G_r={:e} θ_d={} n_b={} {:?} rpm={}",
            spec.load_n,
            spec.radial_clearance_m,
            spec.defect_center_rad,
            spec.n_balls,
            spec.balls,
            spec.speed_rpm
        );
        let params = CaseParams::new(spec.clone()).unwrap();
        let eq = solve_static_equilibrium(&params).unwrap_or_else(|e| panic!("{label}: {e}"));
        let scale = spec.load_n.max(params.centrifugal_force_n());
        let y0 = eq.initial_state(spec.balls);
        let mut dy = vec![0.0; y0.len()];
        match spec.balls {
            BallModel::Inertial => InertialBearing::new(&params).rhs(0.0, &y0, &mut dy),
            BallModel::Massless => MasslessBearing::new(&params).rhs(0.0, &y0, &mut dy),
        }
        let fx = dy[2] * spec.shaft_mass_kg;
        let fy = dy[3] * spec.shaft_mass_kg;
        assert!(
            fx.abs() <= 1e-9 * scale && fy.abs() <= 1e-9 * scale,
            "{label}: ring force ({fx}, {fy})"
        );
        for a in &dy[4 + spec.n_balls.min(dy.len() - 4)..] {
            assert!(
                (a * spec.ball_mass_kg).abs() <= 1e-9 * scale,
                "{label}: ball force {}",
                a * spec.ball_mass_kg
            );
        }
        eq
    }

    #[test]
    fn converges_for_a_very_stiff_modulus() {
        // youngs_modulus_gpa = 1e9: one ulp of the ring position moves the
        // force by more than 1e-13 of the load, which used to fail after
        // 500 iterations with a residual of 2e-10 N.
        for e_pa in [1e15, 1e18, 1e20] {
            for balls in [BallModel::Inertial, BallModel::Massless] {
                let mut s = healthy(600.0);
                s.youngs_modulus_pa = e_pa;
                s.balls = balls;
                let eq = check_balanced(s);
                assert!(eq.residual_n <= 1e-9 * 1000.0, "{e_pa:e}: {eq:?}");
                assert!(
                    eq.iterations < 100,
                    "{e_pa:e}: {} iterations",
                    eq.iterations
                );
            }
        }
    }

    #[test]
    fn robust_for_small_loads_large_clearances_and_few_balls() {
        for rpm in [300.0, 1200.0, 12_000.0] {
            for w in [
                0.5, 1.0, 6.0, 7.0, 10.0, 13.0, 20.0, 33.0, 52.0, 54.0, 100.0, 400.0,
            ] {
                let mut s = healthy(rpm);
                s.load_n = w;
                let eq = check_balanced(s);
                // Symmetric about the load line: no sideways drift.
                assert!(eq.x_m.abs() < 1e-9, "W={w} rpm={rpm}: x = {}", eq.x_m);
            }
        }
        for balls in [BallModel::Inertial, BallModel::Massless] {
            for center_deg in [90.0, 37.0, -90.0] {
                for clearance_um in [0.0, 30.0, 69.0, 82.0, 100.0, 150.0, 300.0] {
                    let mut s = healthy(900.0);
                    s.balls = balls;
                    s.defect_center_rad = f64::to_radians(center_deg);
                    s.radial_clearance_m = clearance_um * 1e-6;
                    let eq = check_balanced(s);
                    if center_deg == 90.0 {
                        assert!(eq.x_m.abs() < 1e-9, "x = {}", eq.x_m);
                    }
                }
            }
        }
        for n in [3, 4, 5] {
            for clearance_um in [0.0, 12.0, 29.0, 29.5, 30.0] {
                let mut s = healthy(600.0);
                s.n_balls = n;
                s.radial_clearance_m = clearance_um * 1e-6;
                s.defect_arc_rad = 10f64.to_radians();
                check_balanced(s);
            }
        }
    }
}
