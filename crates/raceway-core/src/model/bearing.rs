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

use std::cell::Cell;
use std::f64::consts::PI;

use crate::model::defect::Defect;
use crate::model::params::{BallModel, CaseParams, MAX_BALLS};
use crate::solve::ode::OdeSystem;

/// Index of ẍ in the state derivative (and of ẋ in the state).
pub const X_ACCEL: usize = 2;
/// Index of ÿ in the state derivative (and of ẏ in the state).
pub const Y_ACCEL: usize = 3;

/// What both ball models share: geometry of the ball set, the defect and
/// the inner-ring forcing.
#[derive(Clone, Debug)]
pub struct BearingCommon {
    /// cos(θ_d + 2π(j−1)/n_b): ball j's direction at t = 0 (structure of
    /// arrays, so that the per-ball passes vectorise).
    pub(crate) ball_cos0: Vec<f64>,
    /// sin(θ_d + 2π(j−1)/n_b).
    pub(crate) ball_sin0: Vec<f64>,
    /// 2π(j−1)/n_b, rad: ball j's angle from the defect centre at t = 0.
    pub(crate) ball_offset_rad: Vec<f64>,
    /// ω_c, rad/s: the rate of every ball angle.
    pub(crate) cage_speed_rad_s: f64,
    /// ω_s, rad/s.
    pub(crate) shaft_speed_rad_s: f64,
    /// F_u = M e ω_s², N.
    pub(crate) unbalance_force_n: f64,
    /// W, N (along +y).
    pub(crate) load_n: f64,
    /// m_s, kg.
    pub(crate) shaft_mass_kg: f64,
    /// c_s, N·s/m.
    pub(crate) inner_damping_ns_per_m: f64,
    pub(crate) defect: Defect,
    /// The last evaluation time and its (sin, cos) of ω_c t and ω_s t:
    /// RK4 evaluates twice at t + h/2 and Dormand–Prince twice at t + h, so
    /// a one-entry cache saves a quarter (a sixth) of the trig.
    pub(crate) trig_cache: Cell<(f64, [f64; 4])>,
}

impl BearingCommon {
    fn new(params: &CaseParams) -> BearingCommon {
        let s = params.spec();
        let n = s.n_balls;
        let ball_offset_rad: Vec<f64> = (0..n).map(|j| 2.0 * PI * j as f64 / n as f64).collect();
        let theta0 = |j: usize| s.defect_center_rad + ball_offset_rad[j];
        BearingCommon {
            ball_cos0: (0..n).map(|j| theta0(j).cos()).collect(),
            ball_sin0: (0..n).map(|j| theta0(j).sin()).collect(),
            ball_offset_rad,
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
            trig_cache: Cell::new((f64::NAN, [0.0; 4])),
        }
    }

    /// [sin ω_c t, cos ω_c t, sin ω_s t, cos ω_s t], from the one-entry cache
    /// when `t_s` repeats.
    #[inline(always)]
    fn trig_at(&self, t_s: f64) -> [f64; 4] {
        let (t_cached, values) = self.trig_cache.get();
        if t_cached == t_s {
            return values;
        }
        let (sc, cc) = crate::trig::sin_cos(self.cage_speed_rad_s * t_s);
        let (ss, cs) = crate::trig::sin_cos(self.shaft_speed_rad_s * t_s);
        let values = [sc, cc, ss, cs];
        self.trig_cache.set((t_s, values));
        values
    }

    /// Number of balls.
    pub fn n_balls(&self) -> usize {
        self.ball_offset_rad.len()
    }

    /// Ball directions and defect depths at `t_s`: for j < n_b,
    /// (cos θ_j, sin θ_j) into `cos_out`, `sin_out` and w(θ_j) into
    /// `depth_out` (slices of length n_b).
    ///
    /// θ_j = θ_d + 2π(j−1)/n_b + ω_c t: one `sin_cos` of ω_c t per call, then
    /// each ball's direction is a rotation of its precomputed one. The
    /// defect is evaluated only for the one ball that can be inside its arc.
    #[inline(always)]
    fn ball_geometry(
        &self,
        t_s: f64,
        cos_out: &mut [f64],
        sin_out: &mut [f64],
        depth_out: &mut [f64],
    ) {
        let [sr, cr, _, _] = self.trig_at(t_s);
        for (((c, s), &c0), &s0) in cos_out
            .iter_mut()
            .zip(sin_out.iter_mut())
            .zip(&self.ball_cos0)
            .zip(&self.ball_sin0)
        {
            *c = c0 * cr - s0 * sr;
            *s = s0 * cr + c0 * sr;
        }
        depth_out.fill(0.0);
        if let Some((j, w)) = self.defect_depth(t_s) {
            depth_out[j] = w;
        }
    }

    /// The one ball that can be inside the defect arc at `t_s` and its
    /// depth w(θ_j), m; `None` for a healthy raceway.
    ///
    /// The arc is no wider than the ball spacing (validated), so at most
    /// one ball is inside it: the one whose angle from the defect centre,
    /// α_j = 2π j/n_b + ω_c t, is nearest 0.
    #[inline(always)]
    pub(crate) fn defect_depth(&self, t_s: f64) -> Option<(usize, f64)> {
        if self.defect.is_healthy() {
            return None;
        }
        let angle = self.cage_speed_rad_s * t_s;
        let n = self.ball_offset_rad.len();
        let spacing = std::f64::consts::TAU / n as f64;
        let j = (crate::trig::round_small(-angle / spacing) as i64).rem_euclid(n as i64) as usize;
        let w = self.defect.depth_at(self.ball_offset_rad[j] + angle);
        Some((j, w))
    }

    /// Inner-ring accelerations from the summed contact force (fx, fy) on the
    /// ring: m_s ẍ = f_x − c_s ẋ + F_u cos ω_s t; m_s ÿ = f_y − c_s ẏ + W + F_u sin ω_s t.
    #[inline]
    fn ring_accel(&self, t_s: f64, fx: f64, fy: f64, vx: f64, vy: f64) -> (f64, f64) {
        let [_, _, su, cu] = self.trig_at(t_s);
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
        self.trig_cache.set((f64::NAN, [0.0; 4]));
    }
}

/// ⟨δ⟩^{3/2}: δ√δ for δ > 0, else 0. Branch-free: contacts open and close
/// unpredictably, and a mispredicted branch costs more than the sqrt. The
/// select `δ > 0 ? δ : 0` is one `maxpd` (NaN gives 0, as `f64::max` does,
/// and so does −0, whose square-root product is +0 either way).
#[inline(always)]
pub(crate) fn pos_pow15(delta_m: f64) -> f64 {
    let d = if delta_m > 0.0 { delta_m } else { 0.0 };
    d * d.sqrt()
}

/// The 2 + n_b DOF model with ball inertia (MODEL.md §5).
///
/// Per ball: δ_i = r_j − u_j − G_r/4, δ_o = u_j − G_r/4 − w(θ_j),
/// m_b ü_j = K_i⟨δ_i⟩^{3/2} − K_o⟨δ_o⟩^{3/2} + m_b (D_p/2) ω_c² − c_b u̇_j.
#[derive(Clone, Debug)]
pub struct InertialBearing {
    pub(crate) common: BearingCommon,
    pub(crate) inner_k: f64,
    pub(crate) outer_k: f64,
    pub(crate) quarter_clearance_m: f64,
    pub(crate) ball_mass_kg: f64,
    pub(crate) ball_damping_ns_per_m: f64,
    pub(crate) centrifugal_force_n: f64,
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
        let (mut cos_t, mut sin_t, mut depth) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        c.ball_geometry(t_s, &mut cos_t, &mut sin_t, &mut depth);
        let (u, v) = y[4..4 + 2 * n].split_at(n);
        let mut e = 0.5 * c.shaft_mass_kg * (y[2] * y[2] + y[3] * y[3]) - c.load_n * y[1];
        for j in 0..n {
            let (ct, st, w) = (cos_t[j], sin_t[j], depth[j]);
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

/// Stack-buffer capacity of the common path: bearings of up to 16 balls
/// (nearly all deep-groove sizes) use 16-element buffers, larger ones 64.
/// Zeroing 64-element buffers costs a quarter of an evaluation, measured.
pub(crate) const SMALL_BALLS: usize = 16;

/// One evaluation's per-ball scratch on the stack: directions, defect
/// depths and the contact force components on the ring.
struct BallFrame<const CAP: usize> {
    n: usize,
    cos_t: [f64; CAP],
    sin_t: [f64; CAP],
    depth: [f64; CAP],
    fx: [f64; CAP],
    fy: [f64; CAP],
}

impl<const CAP: usize> BallFrame<CAP> {
    /// Empty scratch for `n` balls.
    #[inline(always)]
    fn new(n: usize) -> Self {
        BallFrame {
            n,
            cos_t: [0.0; CAP],
            sin_t: [0.0; CAP],
            depth: [0.0; CAP],
            fx: [0.0; CAP],
            fy: [0.0; CAP],
        }
    }

    /// Fills in the ball directions and defect depths at `t_s`.
    #[inline(always)]
    fn fill(&mut self, common: &BearingCommon, t_s: f64) {
        let n = self.n;
        common.ball_geometry(
            t_s,
            &mut self.cos_t[..n],
            &mut self.sin_t[..n],
            &mut self.depth[..n],
        );
    }

    /// Sums the ball forces −Σ Q_j (cos θ_j, sin θ_j) on the ring and writes
    /// the ring's part of the derivative: (ẋ, ẏ, ẍ, ÿ).
    #[inline(always)]
    fn finish_ring(&self, common: &BearingCommon, t_s: f64, y: &[f64], dy: &mut [f64]) {
        let fx = -self.fx[..self.n].iter().sum::<f64>();
        let fy = -self.fy[..self.n].iter().sum::<f64>();
        let (ax, ay) = common.ring_accel(t_s, fx, fy, y[2], y[3]);
        dy[0] = y[2];
        dy[1] = y[3];
        dy[2] = ax;
        dy[3] = ay;
    }
}

impl InertialBearing {
    /// f(t, y) into `dy`; with `TRACK_FORCE` also the largest contact force
    /// (else 0). One body serves the integrator and the observer, chosen at
    /// compile time. Per-ball work is in passes over stack arrays, which
    /// the compiler vectorises.
    #[inline(always)]
    fn evaluate<const TRACK_FORCE: bool, const CAP: usize>(
        &self,
        t_s: f64,
        y: &[f64],
        dy: &mut [f64],
    ) -> f64 {
        let c = &self.common;
        let mut frame = BallFrame::<CAP>::new(c.n_balls());
        frame.fill(c, t_s);
        let n = frame.n;
        let (x, yy) = (y[0], y[1]);
        let (u, v) = y[4..4 + 2 * n].split_at(n);
        let (du, dv) = dy[4..4 + 2 * n].split_at_mut(n);
        let inv_mb = 1.0 / self.ball_mass_kg;
        let (ki, ko, g4) = (self.inner_k, self.outer_k, self.quarter_clearance_m);
        let (fc, cb) = (self.centrifugal_force_n, self.ball_damping_ns_per_m);
        let mut q_max = 0.0f64;
        // Equal lengths up front, so the indexed loop has no bounds checks
        // and vectorises.
        let (cos_t, sin_t, depth) = (&frame.cos_t[..n], &frame.sin_t[..n], &frame.depth[..n]);
        let (fx_j, fy_j) = (&mut frame.fx[..n], &mut frame.fy[..n]);
        let (u, v, dv) = (&u[..n], &v[..n], &mut dv[..n]);
        for j in 0..n {
            let (ct, st) = (cos_t[j], sin_t[j]);
            let r = x * ct + yy * st;
            let qi = ki * pos_pow15(r - u[j] - g4);
            let qo = ko * pos_pow15(u[j] - g4 - depth[j]);
            dv[j] = (qi - qo + fc - cb * v[j]) * inv_mb;
            fx_j[j] = qi * ct;
            fy_j[j] = qi * st;
            if TRACK_FORCE {
                q_max = q_max.max(qi).max(qo);
            }
        }
        du.copy_from_slice(v);
        frame.finish_ring(c, t_s, y, dy);
        q_max
    }
}

impl MasslessBearing {
    /// f(t, y) into `dy`; with `TRACK_FORCE` also the largest contact force.
    #[inline(always)]
    fn evaluate<const TRACK_FORCE: bool, const CAP: usize>(
        &self,
        t_s: f64,
        y: &[f64],
        dy: &mut [f64],
    ) -> f64 {
        let c = &self.common;
        let mut frame = BallFrame::<CAP>::new(c.n_balls());
        frame.fill(c, t_s);
        let n = frame.n;
        let (x, yy) = (y[0], y[1]);
        let (k, g2) = (self.series_k, self.half_clearance_m);
        let mut q_max = 0.0f64;
        let (cos_t, sin_t, depth) = (&frame.cos_t[..n], &frame.sin_t[..n], &frame.depth[..n]);
        let (fx_j, fy_j) = (&mut frame.fx[..n], &mut frame.fy[..n]);
        for j in 0..n {
            let (ct, st) = (cos_t[j], sin_t[j]);
            let q = k * pos_pow15(x * ct + yy * st - g2 - depth[j]);
            fx_j[j] = q * ct;
            fy_j[j] = q * st;
            if TRACK_FORCE {
                q_max = q_max.max(q);
            }
        }
        frame.finish_ring(c, t_s, y, dy);
        q_max
    }
}

impl OdeSystem for InertialBearing {
    fn dim(&self) -> usize {
        4 + 2 * self.common.n_balls()
    }

    fn rhs(&self, t_s: f64, y: &[f64], dy: &mut [f64]) {
        if self.common.n_balls() <= SMALL_BALLS {
            self.evaluate::<false, SMALL_BALLS>(t_s, y, dy);
        } else {
            self.evaluate::<false, MAX_BALLS>(t_s, y, dy);
        }
    }
}

impl OdeSystem for MasslessBearing {
    fn dim(&self) -> usize {
        4
    }

    fn rhs(&self, t_s: f64, y: &[f64], dy: &mut [f64]) {
        if self.common.n_balls() <= SMALL_BALLS {
            self.evaluate::<false, SMALL_BALLS>(t_s, y, dy);
        } else {
            self.evaluate::<false, MAX_BALLS>(t_s, y, dy);
        }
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
        if self.common.n_balls() <= SMALL_BALLS {
            self.evaluate::<true, SMALL_BALLS>(t_s, y, dy)
        } else {
            self.evaluate::<true, MAX_BALLS>(t_s, y, dy)
        }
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
        if self.common.n_balls() <= SMALL_BALLS {
            self.evaluate::<true, SMALL_BALLS>(t_s, y, dy)
        } else {
            self.evaluate::<true, MAX_BALLS>(t_s, y, dy)
        }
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::defect::DefectProfile;
    use crate::model::params::CaseSpec;

    /// MODEL.md §5 written out literally, one ball at a time.
    fn literal_rhs(p: &CaseParams, t: f64, y: &[f64]) -> Vec<f64> {
        let s = p.spec();
        let n = s.n_balls;
        let h = p.hertz();
        let k = p.kinematics();
        let defect = Defect::new(
            s.defect_profile,
            s.defect_amplitude_m,
            s.defect_arc_rad,
            s.defect_waves,
        );
        let fc = s.ball_mass_kg * s.pitch_diameter_m / 2.0 * k.cage_speed_rad_s.powi(2);
        let fu = s.rotor_mass_kg * s.unbalance_eccentricity_m * k.shaft_speed_rad_s.powi(2);
        let pos = |d: f64| if d > 0.0 { d.powf(1.5) } else { 0.0 };
        let mut dy = vec![0.0; y.len()];
        let (mut fx, mut fy) = (0.0, 0.0);
        for j in 0..n {
            let theta =
                s.defect_center_rad + 2.0 * PI * j as f64 / n as f64 + k.cage_speed_rad_s * t;
            let w = defect.depth_at_angle(theta, s.defect_center_rad);
            let r = y[0] * theta.cos() + y[1] * theta.sin();
            let q = match s.balls {
                BallModel::Inertial => {
                    let u = y[4 + j];
                    let qi = h.inner_n_per_m15 * pos(r - u - s.radial_clearance_m / 4.0);
                    let qo = h.outer_n_per_m15 * pos(u - s.radial_clearance_m / 4.0 - w);
                    dy[4 + j] = y[4 + n + j];
                    dy[4 + n + j] =
                        (qi - qo + fc - s.ball_damping_ns_per_m * y[4 + n + j]) / s.ball_mass_kg;
                    qi
                }
                BallModel::Massless => h.series_n_per_m15 * pos(r - s.radial_clearance_m / 2.0 - w),
            };
            fx -= q * theta.cos();
            fy -= q * theta.sin();
        }
        let ws = k.shaft_speed_rad_s * t;
        dy[0] = y[2];
        dy[1] = y[3];
        dy[2] = (fx - s.inner_damping_ns_per_m * y[2] + fu * ws.cos()) / s.shaft_mass_kg;
        dy[3] = (fy - s.inner_damping_ns_per_m * y[3] + s.load_n + fu * ws.sin()) / s.shaft_mass_kg;
        dy
    }

    #[test]
    fn rhs_matches_the_literal_equations() {
        let mut rand = crate::test_util::uniform(0x2545_f491_4f6c_dd1du64);
        for (n, balls, profile, center_deg, alpha) in [
            (7, BallModel::Inertial, DefectProfile::Sine, 90.0, 0.0),
            (7, BallModel::Massless, DefectProfile::Sine, 30.0, 0.0),
            (9, BallModel::Inertial, DefectProfile::Flat, -45.0, 0.3),
            (20, BallModel::Inertial, DefectProfile::Sine, 200.0, 0.0),
            (40, BallModel::Massless, DefectProfile::Flat, 0.0, 0.1),
        ] {
            let mut spec = CaseSpec::paper_table1(1100.0);
            spec.n_balls = n;
            spec.balls = balls;
            spec.defect_profile = profile;
            spec.defect_center_rad = f64::to_radians(center_deg);
            spec.contact_angle_rad = alpha;
            spec.defect_arc_rad = (2.0 * PI / n as f64).min(15f64.to_radians());
            if n > 10 {
                spec.ball_diameter_m = 4e-3;
            }
            let params = CaseParams::new(spec).unwrap();
            let dim = match balls {
                BallModel::Inertial => 4 + 2 * n,
                BallModel::Massless => 4,
            };
            let mut dy = vec![0.0; dim];
            for _ in 0..2000 {
                let t = rand() * 0.5;
                let mut y: Vec<f64> = (0..dim).map(|_| (rand() - 0.5) * 4e-5).collect();
                y[1] += 2e-5;
                for v in &mut y[2..4] {
                    *v *= 1e3;
                }
                match balls {
                    BallModel::Inertial => InertialBearing::new(&params).rhs(t, &y, &mut dy),
                    BallModel::Massless => MasslessBearing::new(&params).rhs(t, &y, &mut dy),
                }
                let expected = literal_rhs(&params, t, &y);
                for (i, (a, b)) in dy.iter().zip(&expected).enumerate() {
                    let scale = expected.iter().fold(1.0f64, |m, v| m.max(v.abs()));
                    assert!(
                        (a - b).abs() <= 1e-9 * scale,
                        "n={n} {balls:?} t={t} component {i}: {a} vs {b}"
                    );
                }
            }
        }
    }
}
