//! Equations of motion of the bearing (MODEL.md §5) as [`OdeSystem`]s.
//!
//! Two systems, chosen once per case (push the `if` up): [`InertialBearing`]
//! (2 + n_b degrees of freedom, the default) and [`MasslessBearing`] (2 DOF,
//! series Hertz stiffness). Both share [`BearingCommon`], the ball angles and
//! the inner-ring forcing.
//!
//! State layout (SI): `[x, y, ẋ, ẏ]` followed, for the inertial model, by
//! `[u_1 … u_n]` and `[u̇_1 … u̇_n]`; x, y locate the inner-ring centre, u_j is
//! ball j's radial displacement outwards from its centred position.

use std::f64::consts::PI;

use crate::defect::Defect;
use crate::ode::OdeSystem;
use crate::params::{BallModel, CaseParams};

/// Index of ẍ in the state derivative (and of ẋ in the state).
pub const X_ACCEL: usize = 2;
/// Index of ÿ in the state derivative (and of ẏ in the state).
pub const Y_ACCEL: usize = 3;

/// What both ball models share: geometry of the ball set, the defect and
/// the inner-ring forcing.
#[derive(Clone, Debug)]
pub struct BearingCommon {
    /// (cos, sin, angle) of 2π(j−1)/n_b: ball j's angle from the defect
    /// centre at t = 0.
    ball_offsets: Vec<(f64, f64, f64)>,
    /// (cos θ_d, sin θ_d).
    defect_center: (f64, f64),
    /// ω_c, rad/s: the rate of every ball angle.
    cage_speed_rad_s: f64,
    /// ω_s, rad/s.
    shaft_speed_rad_s: f64,
    /// F_u = M e ω_s², N.
    unbalance_force_n: f64,
    /// W, N (along +y).
    load_n: f64,
    /// m_s, kg.
    shaft_mass_kg: f64,
    /// c_s, N·s/m.
    inner_damping_ns_per_m: f64,
    defect: Defect,
}

impl BearingCommon {
    fn new(params: &CaseParams) -> BearingCommon {
        let s = params.spec();
        let n = s.n_balls;
        let ball_offsets = (0..n)
            .map(|j| {
                let a = 2.0 * PI * j as f64 / n as f64;
                (a.cos(), a.sin(), a)
            })
            .collect();
        BearingCommon {
            ball_offsets,
            defect_center: (s.defect_center_rad.cos(), s.defect_center_rad.sin()),
            cage_speed_rad_s: params.kinematics().cage_speed_rad_s,
            shaft_speed_rad_s: params.kinematics().shaft_speed_rad_s,
            unbalance_force_n: params.unbalance_force_n(),
            load_n: s.load_n,
            shaft_mass_kg: s.shaft_mass_kg,
            inner_damping_ns_per_m: s.inner_damping_ns_per_m,
            defect: Defect::new(
                s.defect_profile,
                s.defect_amplitude_m,
                s.defect_arc_rad,
                s.defect_waves,
            ),
        }
    }

    /// Number of balls.
    pub fn n_balls(&self) -> usize {
        self.ball_offsets.len()
    }

    /// (cos ω_c t, sin ω_c t, ω_c t): one trig call per evaluation; each
    /// ball's angle is then a rotation of its precomputed offset.
    #[inline]
    fn cage_rotation(&self, t_s: f64) -> (f64, f64, f64) {
        let angle = self.cage_speed_rad_s * t_s;
        let (s, c) = crate::trig::sin_cos(angle);
        (c, s, angle)
    }

    /// Ball j's geometry at cage rotation `rot`: returns
    /// ((cos θ_j, sin θ_j), w(θ_j)).
    #[inline]
    fn ball(&self, offset: (f64, f64, f64), rot: (f64, f64, f64)) -> ((f64, f64), f64) {
        // α_j = 2π(j−1)/n_b + ω_c t, the angle from the defect centre.
        let ca = offset.0 * rot.0 - offset.1 * rot.1;
        let sa = offset.1 * rot.0 + offset.0 * rot.1;
        // θ_j = θ_d + α_j.
        let (cd, sd) = self.defect_center;
        let c = cd * ca - sd * sa;
        let s = sd * ca + cd * sa;
        ((c, s), self.defect.depth_at(ca, || offset.2 + rot.2))
    }

    /// Inner-ring accelerations from the summed contact force (fx, fy) on the
    /// ring: m_s ẍ = f_x − c_s ẋ + F_u cos ω_s t; m_s ÿ = f_y − c_s ẏ + W + F_u sin ω_s t.
    #[inline]
    fn ring_accel(&self, t_s: f64, fx: f64, fy: f64, vx: f64, vy: f64) -> (f64, f64) {
        let (su, cu) = crate::trig::sin_cos(self.shaft_speed_rad_s * t_s);
        let inv_m = 1.0 / self.shaft_mass_kg;
        let c = self.inner_damping_ns_per_m;
        (
            (fx - c * vx + self.unbalance_force_n * cu) * inv_m,
            (fy - c * vy + self.load_n + self.unbalance_force_n * su) * inv_m,
        )
    }

    /// Holds the ball set at the given cage speed (rad/s) instead of the
    /// kinematic ω_c. With 0 the system is autonomous (no forcing moves),
    /// which energy-conservation tests need. The centrifugal force is not
    /// changed.
    pub fn set_cage_speed_rad_s(&mut self, cage_speed_rad_s: f64) {
        self.cage_speed_rad_s = cage_speed_rad_s;
    }
}

/// ⟨δ⟩^{3/2}: δ√δ for δ > 0, else 0. Branch-free: contacts open and close
/// unpredictably, and a mispredicted branch costs more than the sqrt.
#[inline(always)]
fn pos_pow15(delta_m: f64) -> f64 {
    let d = delta_m.max(0.0);
    d * d.sqrt()
}

/// The 2 + n_b DOF model with ball inertia (MODEL.md §5).
///
/// Per ball: δ_i = r_j − u_j − G_r/4, δ_o = u_j − G_r/4 − w(θ_j),
/// m_b ü_j = K_i⟨δ_i⟩^{3/2} − K_o⟨δ_o⟩^{3/2} + m_b (D_p/2) ω_c² − c_b u̇_j.
#[derive(Clone, Debug)]
pub struct InertialBearing {
    common: BearingCommon,
    inner_k: f64,
    outer_k: f64,
    quarter_clearance_m: f64,
    ball_mass_kg: f64,
    ball_damping_ns_per_m: f64,
    centrifugal_force_n: f64,
}

/// The 2-DOF model with massless balls: δ_j = r_j − G_r/2 − w(θ_j),
/// Q_j = K⟨δ_j⟩^{3/2} with the series constant K.
#[derive(Clone, Debug)]
pub struct MasslessBearing {
    common: BearingCommon,
    series_k: f64,
    half_clearance_m: f64,
}

impl InertialBearing {
    /// The model of `params` (whose `balls` is ignored: this is the inertial model).
    pub fn new(params: &CaseParams) -> InertialBearing {
        let s = params.spec();
        InertialBearing {
            common: BearingCommon::new(params),
            inner_k: params.hertz().inner_n_per_m15,
            outer_k: params.hertz().outer_n_per_m15,
            quarter_clearance_m: 0.25 * s.radial_clearance_m,
            ball_mass_kg: s.ball_mass_kg,
            ball_damping_ns_per_m: s.ball_damping_ns_per_m,
            centrifugal_force_n: params.centrifugal_force_n(),
        }
    }

    /// Shared geometry and forcing.
    pub fn common_mut(&mut self) -> &mut BearingCommon {
        &mut self.common
    }

    /// Total mechanical energy of the undamped, unforced system (J):
    /// ½m_s(ẋ²+ẏ²) + ½m_b Σu̇² + Σ(2/5)(K_i⟨δ_i⟩^{5/2} + K_o⟨δ_o⟩^{5/2}) − W y − F_c Σu_j.
    /// Conserved only when c_s = c_b = 0, F_u = 0 and the cage is held still.
    pub fn energy_j(&self, t_s: f64, y: &[f64]) -> f64 {
        let n = self.common.n_balls();
        let c = &self.common;
        let rot = c.cage_rotation(t_s);
        let (u, v) = y[4..4 + 2 * n].split_at(n);
        let mut e = 0.5 * c.shaft_mass_kg * (y[2] * y[2] + y[3] * y[3]) - c.load_n * y[1];
        for (j, &offset) in c.ball_offsets.iter().enumerate() {
            let ((ct, st), w) = c.ball(offset, rot);
            let r = y[0] * ct + y[1] * st;
            let di = r - u[j] - self.quarter_clearance_m;
            let d_o = u[j] - self.quarter_clearance_m - w;
            let p = |k: f64, d: f64| {
                if d > 0.0 {
                    0.4 * k * d * d * d.sqrt()
                } else {
                    0.0
                }
            };
            e += 0.5 * self.ball_mass_kg * v[j] * v[j] + p(self.inner_k, di) + p(self.outer_k, d_o)
                - self.centrifugal_force_n * u[j];
        }
        e
    }
}

impl MasslessBearing {
    /// The model of `params` (whose `balls` is ignored: this is the massless model).
    pub fn new(params: &CaseParams) -> MasslessBearing {
        MasslessBearing {
            common: BearingCommon::new(params),
            series_k: params.hertz().series_n_per_m15,
            half_clearance_m: 0.5 * params.spec().radial_clearance_m,
        }
    }

    /// Shared geometry and forcing.
    pub fn common_mut(&mut self) -> &mut BearingCommon {
        &mut self.common
    }
}

impl InertialBearing {
    /// f(t, y) into `dy`; with `TRACK_FORCE` also the largest contact force
    /// (else 0). One body serves the integrator and the observer, chosen at
    /// compile time.
    #[inline(always)]
    fn evaluate<const TRACK_FORCE: bool>(&self, t_s: f64, y: &[f64], dy: &mut [f64]) -> f64 {
        let c = &self.common;
        let n = c.n_balls();
        let rot = c.cage_rotation(t_s);
        let (x, yy) = (y[0], y[1]);
        let (u, v) = y[4..4 + 2 * n].split_at(n);
        let (du, dv) = dy[4..4 + 2 * n].split_at_mut(n);
        let inv_mb = 1.0 / self.ball_mass_kg;
        let (mut fx, mut fy, mut q_max) = (0.0, 0.0, 0.0f64);
        for ((((&offset, &uj), &vj), duj), dvj) in c
            .ball_offsets
            .iter()
            .zip(u)
            .zip(v)
            .zip(du.iter_mut())
            .zip(dv.iter_mut())
        {
            let ((ct, st), w) = c.ball(offset, rot);
            let r = x * ct + yy * st;
            let qi = self.inner_k * pos_pow15(r - uj - self.quarter_clearance_m);
            let qo = self.outer_k * pos_pow15(uj - self.quarter_clearance_m - w);
            *duj = vj;
            *dvj = (qi - qo + self.centrifugal_force_n - self.ball_damping_ns_per_m * vj) * inv_mb;
            fx -= qi * ct;
            fy -= qi * st;
            if TRACK_FORCE {
                q_max = q_max.max(qi).max(qo);
            }
        }
        let (ax, ay) = c.ring_accel(t_s, fx, fy, y[2], y[3]);
        dy[0] = y[2];
        dy[1] = y[3];
        dy[2] = ax;
        dy[3] = ay;
        q_max
    }
}

impl MasslessBearing {
    /// f(t, y) into `dy`; with `TRACK_FORCE` also the largest contact force.
    #[inline(always)]
    fn evaluate<const TRACK_FORCE: bool>(&self, t_s: f64, y: &[f64], dy: &mut [f64]) -> f64 {
        let c = &self.common;
        let rot = c.cage_rotation(t_s);
        let (x, yy) = (y[0], y[1]);
        let (mut fx, mut fy, mut q_max) = (0.0, 0.0, 0.0f64);
        for &offset in &c.ball_offsets {
            let ((ct, st), w) = c.ball(offset, rot);
            let r = x * ct + yy * st;
            let q = self.series_k * pos_pow15(r - self.half_clearance_m - w);
            fx -= q * ct;
            fy -= q * st;
            if TRACK_FORCE {
                q_max = q_max.max(q);
            }
        }
        let (ax, ay) = c.ring_accel(t_s, fx, fy, y[2], y[3]);
        dy[0] = y[2];
        dy[1] = y[3];
        dy[2] = ax;
        dy[3] = ay;
        q_max
    }
}

impl OdeSystem for InertialBearing {
    fn dim(&self) -> usize {
        4 + 2 * self.common.n_balls()
    }

    fn rhs(&self, t_s: f64, y: &[f64], dy: &mut [f64]) {
        self.evaluate::<false>(t_s, y, dy);
    }
}

impl OdeSystem for MasslessBearing {
    fn dim(&self) -> usize {
        4
    }

    fn rhs(&self, t_s: f64, y: &[f64], dy: &mut [f64]) {
        self.evaluate::<false>(t_s, y, dy);
    }
}

/// Observables beyond the state derivative.
pub trait ContactObserver: OdeSystem {
    /// Writes f(t, y) into `dy` (as [`OdeSystem::rhs`]) and returns the
    /// largest Hertz contact force over all balls and both races, N.
    fn rhs_and_max_contact_force_n(&self, t_s: f64, y: &[f64], dy: &mut [f64]) -> f64;

    /// Largest |displacement| component of the state (ring and balls), m:
    /// the divergence guard compares it with a physical bound.
    fn max_displacement_m(&self, y: &[f64]) -> f64;
}

impl ContactObserver for InertialBearing {
    fn rhs_and_max_contact_force_n(&self, t_s: f64, y: &[f64], dy: &mut [f64]) -> f64 {
        self.evaluate::<true>(t_s, y, dy)
    }

    fn max_displacement_m(&self, y: &[f64]) -> f64 {
        let n = self.common.n_balls();
        y[..2]
            .iter()
            .chain(&y[4..4 + n])
            .fold(0.0f64, |m, v| m.max(v.abs()))
    }
}

impl ContactObserver for MasslessBearing {
    fn rhs_and_max_contact_force_n(&self, t_s: f64, y: &[f64], dy: &mut [f64]) -> f64 {
        self.evaluate::<true>(t_s, y, dy)
    }

    fn max_displacement_m(&self, y: &[f64]) -> f64 {
        y[0].abs().max(y[1].abs())
    }
}

/// Absolute-tolerance scales of each state component for adaptive error
/// control: 1 µm for displacements, 1 mm/s for velocities. The adaptive
/// integrator uses atol_i = rtol × scale_i.
pub fn state_scales(balls: BallModel, n_balls: usize) -> Vec<f64> {
    const DISPLACEMENT_SCALE_M: f64 = 1e-6;
    const VELOCITY_SCALE_M_S: f64 = 1e-3;
    let mut s = vec![
        DISPLACEMENT_SCALE_M,
        DISPLACEMENT_SCALE_M,
        VELOCITY_SCALE_M_S,
        VELOCITY_SCALE_M_S,
    ];
    if balls == BallModel::Inertial {
        s.extend(std::iter::repeat_n(DISPLACEMENT_SCALE_M, n_balls));
        s.extend(std::iter::repeat_n(VELOCITY_SCALE_M_S, n_balls));
    }
    s
}
