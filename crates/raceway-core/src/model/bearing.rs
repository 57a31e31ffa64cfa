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

use crate::model::defect::DefectLocation;
use crate::model::defect_site::{DefectHit, DefectSite};
use crate::model::housing::{HousingMount, SensorDynamics};
use crate::model::jitter::{BallJitter, rotate};
use crate::model::lanes::{V, sin_cos_small};
use crate::model::params::{BallModel, CaseParams, Housing, MAX_BALLS, RecordedBody};
use crate::solve::ode::OdeSystem;

/// What both ball models share: geometry of the ball set, the defect and
/// the inner-ring forcing.
#[derive(Clone, Debug)]
pub(crate) struct BearingCommon {
    /// cos(θ_d + 2π(j−1)/n_b): ball j's direction at t = 0 (structure of
    /// arrays, so that the per-ball passes vectorise), then zeros up to a
    /// multiple of [`BALL_CHUNK`] (the padding lanes of the ball passes).
    pub(crate) ball_cos0: Vec<f64>,
    /// sin(θ_d + 2π(j−1)/n_b), padded as `ball_cos0`.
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
    pub(crate) defect: DefectSite,
    /// The moving housing, when there is one (MODEL.md §9).
    pub(crate) housing: Option<HousingMount>,
    /// The mounted accelerometer's resonance, when modelled.
    pub(crate) sensor: Option<SensorDynamics>,
    /// The recorded body: false the inner ring, true the housing.
    pub(crate) record_housing: bool,
    /// The factor on the recorded signal.
    pub(crate) sensor_gain: f64,
    /// The balls' jitter knots (MODEL.md §11), when the case has jitter:
    /// set with the run's duration by `set_ball_jitter`.
    pub(crate) jitter: Option<BallJitter>,
    /// The last evaluation time and its (sin, cos) of ω_c t and ω_s t:
    /// RK4 evaluates twice at t + h/2 and Dormand–Prince twice at t + h, so
    /// a one-entry cache saves a quarter (a sixth) of the trig.
    pub(crate) trig_cache: Cell<(f64, [f64; 4])>,
}

impl BearingCommon {
    pub(crate) fn new(params: &CaseParams) -> BearingCommon {
        let s = params.spec();
        let n = s.n_balls;
        let ball_offset_rad: Vec<f64> = (0..n).map(|j| 2.0 * PI * j as f64 / n as f64).collect();
        let theta0 = |j: usize| s.defect_center_rad + ball_offset_rad[j];
        let padded = n.div_ceil(BALL_CHUNK) * BALL_CHUNK;
        let padded_table = |f: fn(f64) -> f64| -> Vec<f64> {
            (0..padded)
                .map(|j| if j < n { f(theta0(j)) } else { 0.0 })
                .collect()
        };
        BearingCommon {
            ball_cos0: padded_table(f64::cos),
            ball_sin0: padded_table(f64::sin),
            ball_offset_rad,
            cage_speed_rad_s: params.ball_kinematics().cage_speed_rad_s,
            shaft_speed_rad_s: params.ball_kinematics().shaft_speed_rad_s,
            unbalance_force_n: params.unbalance_force_n(),
            load_n: s.load_n,
            shaft_mass_kg: s.shaft_mass_kg,
            inner_damping_ns_per_m: s.inner_damping_ns_per_m,
            defect: DefectSite::new(params),
            housing: match s.housing {
                Housing::Rigid => None,
                Housing::Pedestal(p) => Some(HousingMount {
                    inv_mass_per_kg: 1.0 / p.mass_kg,
                    mass_kg: p.mass_kg,
                    stiffness_n_per_m: p.stiffness_n_per_m,
                    damping_ns_per_m: p.damping_ns_per_m,
                }),
            },
            sensor: s.sensor.map(|r| {
                let omega = std::f64::consts::TAU * r.resonance_hz;
                SensorDynamics {
                    omega_sq_per_s2: omega * omega,
                    two_zeta_omega_per_s: 2.0 * r.damping_ratio * omega,
                }
            }),
            record_housing: s.signal == RecordedBody::Housing,
            sensor_gain: s.sensor_gain,
            jitter: None,
            trig_cache: Cell::new((f64::NAN, [0.0; 4])),
        }
    }

    /// [sin ω_c t, cos ω_c t, sin ω_s t, cos ω_s t], from the one-entry cache
    /// when `t_s` repeats.
    #[inline(always)]
    pub(crate) fn trig_at(&self, t_s: f64) -> [f64; 4] {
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

    /// The largest displacement the divergence guard bounds, m: the ring's
    /// components relative to the housing (what the contacts deform by),
    /// the balls' radial ones (`balls`), and the housing's relative to its
    /// static position (0, W/k_h). On a soft mount the housing and the ring
    /// sit W/k_h from the origin (1.7 mm at 1000 N and 5.8e5 N/m) without
    /// anything diverging.
    pub(crate) fn guard_displacement_m(&self, y: &[f64], balls: &[f64], ball_states: usize) -> f64 {
        // In four lanes, then across them: f64::max ignores NaN and is
        // otherwise exact, so the order does not change the result.
        let (chunks, rest) = balls.as_chunks::<4>();
        let mut lanes = V::<4>::splat(0.0);
        for c in chunks {
            lanes = lanes.max(V(*c).abs());
        }
        let largest = rest
            .iter()
            .chain(&lanes.0)
            .fold(0.0f64, |m, v| m.max(v.abs()));
        match &self.housing {
            None => largest.max(y[0].abs()).max(y[1].abs()),
            Some(h) => {
                let (h0, _, _) = self.layout(ball_states);
                let (x_h, y_h) = (y[h0], y[h0 + 1]);
                largest
                    .max((y[0] - x_h).abs())
                    .max((y[1] - y_h).abs())
                    .max(x_h.abs())
                    .max((y_h - h.static_deflection_m(self.load_n)).abs())
            }
        }
    }

    /// Draws the case's ball jitter (MODEL.md §11) for a run of
    /// `duration_s` from t = 0 (none without jitter).
    pub(crate) fn set_ball_jitter(&mut self, params: &CaseParams, duration_s: f64) {
        self.jitter = BallJitter::new(params, duration_s);
    }

    /// Number of balls.
    pub(crate) fn n_balls(&self) -> usize {
        self.ball_offset_rad.len()
    }

    /// Ball directions and defect depths at `t_s`: for j < n_b,
    /// (cos θ_j, sin θ_j) into `cos_out`, `sin_out`, the outer contact's
    /// w_o,j into `outer_depth_out` and, when given, the inner contact's
    /// w_i,j into `inner_depth_out` (slices of length n_b).
    ///
    /// θ_j = θ_d + 2π(j−1)/n_b + ω_c t (+ ε_j(t) with jitter): one `sin_cos`
    /// of ω_c t per call, then each ball's direction is a rotation of its
    /// precomputed one (then by ε_j). The defect is evaluated only for the
    /// one ball that can meet it.
    #[inline(always)]
    pub(crate) fn ball_geometry(
        &self,
        t_s: f64,
        cos_out: &mut [f64],
        sin_out: &mut [f64],
        outer_depth_out: &mut [f64],
        inner_depth_out: Option<&mut [f64]>,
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
        if let Some(jitter) = &self.jitter {
            let (k, f) = jitter.segment(t_s);
            let (e0, e1) = jitter.knots(k);
            for (j, (c, s)) in cos_out.iter_mut().zip(sin_out.iter_mut()).enumerate() {
                let e = BallJitter::interpolate(e0[j], e1[j], f);
                let (se, ce) = sin_cos_small(V([e]));
                (*c, *s) = rotate(*c, *s, ce.0[0], se.0[0]);
            }
        }
        outer_depth_out.fill(0.0);
        let hit = self.defect_depth(t_s);
        if let Some(inner) = inner_depth_out {
            inner.fill(0.0);
            if let Some(h) = hit {
                inner[h.ball] = h.inner_m;
            }
        }
        if let Some(h) = hit {
            outer_depth_out[h.ball] = h.outer_m;
        }
    }

    /// The one ball that can meet the defect at `t_s` and the depths its
    /// outer and inner contacts see, m; `None` for a healthy bearing.
    #[inline(always)]
    pub(crate) fn defect_depth(&self, t_s: f64) -> Option<DefectHit> {
        let site = &self.defect;
        match site.location {
            _ if site.is_healthy() => None,
            DefectLocation::Outer | DefectLocation::Inner => {
                // The arc is no wider than the ball spacing (validated), so
                // at most one ball is inside it: the one whose angle from
                // the defect centre, α_j = 2π j/n_b + Ω t, is nearest 0, with
                // Ω = ω_c (outer race) or ω_c − ω_s (inner ring). With
                // jitter, that ball's own offset moves it (no other ball
                // can reach the arc: the window leaves room for 3 σ_θ each).
                let angle = site.rate_rad_s * t_s;
                let n = self.ball_offset_rad.len();
                let spacing = std::f64::consts::TAU / n as f64;
                let j = (crate::trig::round_small(-angle / spacing) as i64).rem_euclid(n as i64)
                    as usize;
                let alpha = self.ball_offset_rad[j] + angle;
                let alpha = match &self.jitter {
                    Some(jitter) => alpha + jitter.offset_rad(t_s, j),
                    None => alpha,
                };
                Some(match (&site.outer, &site.inner) {
                    (Some(outer), _) => DefectHit {
                        ball: j,
                        outer_m: outer.depth_at(alpha),
                        inner_m: 0.0,
                    },
                    (None, Some(inner)) => DefectHit {
                        ball: j,
                        outer_m: 0.0,
                        inner_m: inner.depth_at(alpha),
                    },
                    (None, None) => unreachable!("a race defect is on one contact"),
                })
            }
            DefectLocation::Ball => Some(site.ball_defect_depths(t_s)),
        }
    }

    /// Inner-ring accelerations from the summed contact force (fx, fy) on the
    /// ring: m_s ẍ = f_x − c_s ẋ + F_u cos ω_s t; m_s ÿ = f_y − c_s ẏ + W + F_u sin ω_s t.
    #[inline]
    pub(crate) fn ring_accel(&self, t_s: f64, fx: f64, fy: f64, vx: f64, vy: f64) -> (f64, f64) {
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
    pub(crate) fn set_cage_speed_rad_s(&mut self, cage_speed_rad_s: f64) {
        self.cage_speed_rad_s = cage_speed_rad_s;
        self.defect.rate_rad_s = match self.defect.location {
            DefectLocation::Outer => cage_speed_rad_s,
            DefectLocation::Inner => cage_speed_rad_s - self.shaft_speed_rad_s,
            DefectLocation::Ball => self.defect.rate_rad_s,
        };
        self.trig_cache.set((f64::NAN, [0.0; 4]));
    }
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

    /// Holds the ball set at `cage_speed_rad_s` instead of the kinematic
    /// ω_c. With 0 the system is autonomous (no forcing moves), which the
    /// energy- and momentum-conservation tests need (with no damping, no
    /// unbalance and, for momentum, no mount stiffness or load). The
    /// centrifugal force is not changed.
    pub fn set_cage_speed_rad_s(&mut self, cage_speed_rad_s: f64) {
        self.common.set_cage_speed_rad_s(cage_speed_rad_s);
    }
}

/// Stack-buffer capacity of the common path: bearings of up to 16 balls
/// (nearly all deep-groove sizes) use 16-element buffers, larger ones 64.
/// Zeroing 64-element buffers costs a quarter of an evaluation, measured.
pub(crate) const SMALL_BALLS: usize = 16;

pub(crate) use crate::model::lanes::BALL_CHUNK;

/// Lane l's offset in a pass: the ball index within the pass, as f64.
const CHUNK_LANE: [f64; BALL_CHUNK] = [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0];

/// One evaluation's per-ball scratch on the stack for the massless model
/// (the inertial one works in ball passes, without it): directions, defect
/// depths and the contact force components on the ring. `ICAP` is `CAP`
/// when the defect can touch the inner contact, else 0: a buffer a case
/// does not need has no length and costs nothing.
pub(crate) struct BallFrame<const CAP: usize, const ICAP: usize> {
    pub(crate) n: usize,
    pub(crate) cos_t: [f64; CAP],
    pub(crate) sin_t: [f64; CAP],
    pub(crate) depth: [f64; CAP],
    pub(crate) inner_depth: [f64; ICAP],
    pub(crate) fx: [f64; CAP],
    pub(crate) fy: [f64; CAP],
}

impl<const CAP: usize, const ICAP: usize> BallFrame<CAP, ICAP> {
    /// Empty scratch for `n` balls.
    #[inline(always)]
    pub(crate) fn new(n: usize) -> Self {
        BallFrame {
            n,
            cos_t: [0.0; CAP],
            sin_t: [0.0; CAP],
            depth: [0.0; CAP],
            inner_depth: [0.0; ICAP],
            fx: [0.0; CAP],
            fy: [0.0; CAP],
        }
    }

    /// Fills in the ball directions and defect depths at `t_s`.
    #[inline(always)]
    pub(crate) fn fill(&mut self, common: &BearingCommon, t_s: f64) {
        let n = self.n;
        let inner = if ICAP > 0 {
            Some(&mut self.inner_depth[..n])
        } else {
            None
        };
        common.ball_geometry(
            t_s,
            &mut self.cos_t[..n],
            &mut self.sin_t[..n],
            &mut self.depth[..n],
            inner,
        );
    }

    /// Sums the ball forces −Σ Q_j (cos θ_j, sin θ_j) on the ring and writes
    /// the ring's part of the derivative: (ẋ, ẏ, ẍ, ÿ). With a housing at
    /// state index `h0` the ring's damping acts on the velocity relative to
    /// it. Returns Σ Q_j (cos θ_j, sin θ_j), the force on the outer ring of a
    /// massless-ball bearing.
    #[inline(always)]
    pub(crate) fn finish_ring(
        &self,
        common: &BearingCommon,
        t_s: f64,
        y: &[f64],
        dy: &mut [f64],
        h0: Option<usize>,
    ) -> (f64, f64) {
        let sx = self.fx[..self.n].iter().sum::<f64>();
        let sy = self.fy[..self.n].iter().sum::<f64>();
        let (vx, vy) = match h0 {
            Some(h0) => (y[2] - y[h0 + 2], y[3] - y[h0 + 3]),
            None => (y[2], y[3]),
        };
        let (ax, ay) = common.ring_accel(t_s, -sx, -sy, vx, vy);
        dy[0] = y[2];
        dy[1] = y[3];
        dy[2] = ax;
        dy[3] = ay;
        (sx, sy)
    }
}

impl BearingCommon {
    /// The housing's part of the derivative at state index `h0`, from the
    /// bearing's force (fx, fy) on it (MODEL.md §9):
    /// m_h ẍ_h = f_x + c_s (ẋ − ẋ_h) − k_h x_h − c_h ẋ_h (y likewise).
    /// Returns (ẍ_h, ÿ_h).
    #[inline(always)]
    pub(crate) fn finish_housing(
        &self,
        mount: &HousingMount,
        h0: usize,
        fx: f64,
        fy: f64,
        y: &[f64],
        dy: &mut [f64],
    ) -> (f64, f64) {
        let c = self.inner_damping_ns_per_m;
        let ax = mount.accel(fx, c * (y[2] - y[h0 + 2]), y[h0], y[h0 + 2]);
        let ay = mount.accel(fy, c * (y[3] - y[h0 + 3]), y[h0 + 1], y[h0 + 3]);
        dy[h0] = y[h0 + 2];
        dy[h0 + 1] = y[h0 + 3];
        dy[h0 + 2] = ax;
        dy[h0 + 3] = ay;
        (ax, ay)
    }

    /// The sensor's part of the derivative at state index `s0`: z̈ from the
    /// recorded body at state index `body` (0: the inner ring; the
    /// housing's index), x and y.
    #[inline(always)]
    pub(crate) fn finish_sensor(&self, s0: usize, h0: usize, y: &[f64], dy: &mut [f64]) {
        if let Some(sensor) = &self.sensor {
            let b = if self.record_housing { h0 } else { 0 };
            dy[s0] = y[s0 + 2];
            dy[s0 + 1] = y[s0 + 3];
            dy[s0 + 2] = sensor.accel(y[s0], y[s0 + 2], y[b], y[b + 2]);
            dy[s0 + 3] = sensor.accel(y[s0 + 1], y[s0 + 3], y[b + 1], y[b + 3]);
        }
    }

    /// State layout after the ring and `ball_states` ball components:
    /// (h0, s0, dim), the housing's and the sensor's first index (each
    /// [x, y, ẋ, ẏ] when present) and the dimension.
    #[inline(always)]
    pub(crate) fn layout(&self, ball_states: usize) -> (usize, usize, usize) {
        let h0 = 4 + ball_states;
        let s0 = h0 + if self.housing.is_some() { 4 } else { 0 };
        let dim = s0 + if self.sensor.is_some() { 4 } else { 0 };
        (h0, s0, dim)
    }

    /// Indices in the derivative of the recorded signal's x and y (before
    /// [`BearingCommon::sensor_gain`]): the sensor's z̈ when there is one,
    /// else the recorded body's acceleration.
    pub(crate) fn signal_index(&self, ball_states: usize) -> (usize, usize) {
        let (h0, s0, _) = self.layout(ball_states);
        let first = if self.sensor.is_some() {
            s0
        } else if self.record_housing {
            h0
        } else {
            0
        };
        (first + 2, first + 3)
    }
}

/// A ball model whose evaluation is monomorphised on the case's shape: the
/// ball buffers' capacity `CAP`, the inner-contact depths (`ICAP` > 0) and
/// the pedestal (`HCAP` > 0).
pub(crate) trait ShapedModel {
    /// Whether [`ShapedModel::evaluate`] uses the capacity `CAP` (per-ball
    /// stack buffers); a model that does not is built at the small one only.
    const BALL_BUFFERS: bool;

    /// Shared geometry and forcing.
    fn common(&self) -> &BearingCommon;

    /// f(t, y) into `dy`; with `TRACK_FORCE` also the largest contact force.
    fn evaluate<const TRACK_FORCE: bool, const CAP: usize, const ICAP: usize, const HCAP: usize>(
        &self,
        t_s: f64,
        y: &[f64],
        dy: &mut [f64],
    ) -> f64;
}

/// [`ShapedModel::evaluate`] for the case's ball count, defect and housing
/// (one predictable branch per call). The paper's shape (up to 16 balls, a
/// defect off the inner contact, a rigid housing) is inlined into the
/// integrator; the other shapes are one call away, so that each integrator
/// holds one copy of the contact loop, not eight.
#[inline(always)]
pub(crate) fn dispatch<M: ShapedModel, const TRACK_FORCE: bool>(
    model: &M,
    t_s: f64,
    y: &[f64],
    dy: &mut [f64],
) -> f64 {
    let c = model.common();
    let small = !M::BALL_BUFFERS || c.n_balls() <= SMALL_BALLS;
    if small && !c.defect.has_inner() && c.housing.is_none() {
        model.evaluate::<TRACK_FORCE, SMALL_BALLS, 0, 0>(t_s, y, dy)
    } else {
        dispatch_other::<M, TRACK_FORCE>(model, t_s, y, dy)
    }
}

/// The shapes other than the paper's, out of line.
#[inline(never)]
fn dispatch_other<M: ShapedModel, const TRACK_FORCE: bool>(
    model: &M,
    t_s: f64,
    y: &[f64],
    dy: &mut [f64],
) -> f64 {
    const S: usize = SMALL_BALLS;
    const L: usize = MAX_BALLS;
    let c = model.common();
    let small = !M::BALL_BUFFERS || c.n_balls() <= S;
    match (small, c.defect.has_inner(), c.housing.is_some()) {
        (true, false, false) => model.evaluate::<TRACK_FORCE, S, 0, 0>(t_s, y, dy),
        (true, true, false) => model.evaluate::<TRACK_FORCE, S, S, 0>(t_s, y, dy),
        (true, false, true) => model.evaluate::<TRACK_FORCE, S, 0, S>(t_s, y, dy),
        (true, true, true) => model.evaluate::<TRACK_FORCE, S, S, S>(t_s, y, dy),
        (false, false, false) => model.evaluate::<TRACK_FORCE, L, 0, 0>(t_s, y, dy),
        (false, true, false) => model.evaluate::<TRACK_FORCE, L, L, 0>(t_s, y, dy),
        (false, false, true) => model.evaluate::<TRACK_FORCE, L, 0, L>(t_s, y, dy),
        (false, true, true) => model.evaluate::<TRACK_FORCE, L, L, L>(t_s, y, dy),
    }
}

impl ShapedModel for InertialBearing {
    /// The ball passes need no buffers: one build serves any ball count.
    const BALL_BUFFERS: bool = false;

    fn common(&self) -> &BearingCommon {
        &self.common
    }

    /// f(t, y) into `dy`; with `TRACK_FORCE` also the largest contact force
    /// (else 0). One body serves the integrator and the observer, chosen at
    /// compile time, as are the inner-contact depths (`ICAP` > 0) and the
    /// pedestal (`HCAP` > 0); `CAP` is not used (the balls need no buffer,
    /// and [`dispatch`] builds this at the small capacity only).
    ///
    /// The balls go in passes of [`BALL_CHUNK`] lanes (ball `base + l` in
    /// lane l), each operation one fixed-length loop that vectorises at the
    /// instruction set's width: θ_j's rotation, δ_i, δ_o, the Hertz roots.
    /// Then, ball by ball in order, what reads u̇_j (kept out of the lanes:
    /// the state's u̇ block may end mid-pass) and the sequential sums. Each
    /// value is the scalar model's operations in the scalar model's order,
    /// so the result is bitwise that of the per-ball loop (and of a lane of
    /// [`crate::model::batch::BearingBatch`]). A padding lane (past n_b)
    /// has cos θ = sin θ = 0 and whatever u its window holds; nothing of it
    /// is stored or summed.
    ///
    /// With a pedestal (MODEL.md §9) r_j uses the ring's position relative
    /// to the housing, the ball damping's reaction and Q_o act on the
    /// housing, and each ball's radial acceleration loses the housing's
    /// component along it: ü_j −= ẍ_h cos θ_j + ÿ_h sin θ_j.
    #[inline(always)]
    fn evaluate<const TRACK_FORCE: bool, const CAP: usize, const ICAP: usize, const HCAP: usize>(
        &self,
        t_s: f64,
        y: &[f64],
        dy: &mut [f64],
    ) -> f64 {
        let [sr, cr, _, _] = self.common.trig_at(t_s);
        let sums = self.ball_passes::<TRACK_FORCE, ICAP, HCAP>(t_s, [sr, cr], y, dy);
        self.finish_ring_housing_and_sensor::<HCAP>(t_s, [sr, cr], &sums, y, dy);
        sums.max_contact_force_n
    }
}

/// What the ball passes of [`InertialBearing`]'s evaluation sum, each in
/// ball order (as the scalar model's sums).
#[derive(Clone, Copy, Debug)]
struct BallSums {
    /// Σ Q_i,j cos θ_j (the ring feels its negative), N.
    ring_x_n: f64,
    /// Σ Q_i,j sin θ_j, N.
    ring_y_n: f64,
    /// Σ (Q_o,j + c_b u̇_j) cos θ_j, the force on the housing (a pedestal
    /// only; else −0), N.
    housing_x_n: f64,
    /// Σ (Q_o,j + c_b u̇_j) sin θ_j, N.
    housing_y_n: f64,
    /// The largest contact force (`TRACK_FORCE` only; else 0), N.
    max_contact_force_n: f64,
}

impl InertialBearing {
    /// The ball passes of [`ShapedModel::evaluate`] at `t_s`, with
    /// `[sin, cos]` of ω_c t in `cage_sin_cos`: each ball's u̇ and ü into
    /// `dy` (before the pedestal's share of ü) and the sums.
    #[inline(always)]
    fn ball_passes<const TRACK_FORCE: bool, const ICAP: usize, const HCAP: usize>(
        &self,
        t_s: f64,
        cage_sin_cos: [f64; 2],
        y: &[f64],
        dy: &mut [f64],
    ) -> BallSums {
        type B = V<BALL_CHUNK>;
        let c = &self.common;
        let n = c.n_balls();
        let h0 = 4 + 2 * n;
        let [sr, cr] = cage_sin_cos;
        // The one ball that can meet the defect and its contacts' depths;
        // every other ball's depth is +0 (as a zeroed buffer's).
        let (hit_ball, hit_outer_m, hit_inner_m) = match c.defect_depth(t_s) {
            Some(h) => (h.ball as f64, h.outer_m, h.inner_m),
            None => (-1.0, 0.0, 0.0),
        };
        let (x, yy) = if HCAP > 0 {
            (y[0] - y[h0], y[1] - y[h0 + 1])
        } else {
            (y[0], y[1])
        };
        let inv_mb = 1.0 / self.ball_mass_kg;
        let cb = self.ball_damping_ns_per_m;
        let (xv, yv, crv, srv) = (B::splat(x), B::splat(yy), B::splat(cr), B::splat(sr));
        let (ki, ko, g4) = (
            B::splat(self.inner_k),
            B::splat(self.outer_k),
            B::splat(self.quarter_clearance_m),
        );
        let fc = B::splat(self.centrifugal_force_n);
        let (hit_v, hit_outer, hit_inner) = (
            B::splat(hit_ball),
            B::splat(hit_outer_m),
            B::splat(hit_inner_m),
        );
        // −0.0 is the identity of IEEE addition, as in the scalar `sum`.
        let (mut sx, mut sy, mut hx, mut hy) = (-0.0f64, -0.0f64, -0.0f64, -0.0f64);
        let mut q_max = 0.0f64;
        let jitter = c.jitter.as_ref().map(|jitter| {
            let (k, f) = jitter.segment(t_s);
            let (e0, e1) = jitter.knots(k);
            (e0, e1, B::splat(f))
        });
        let state_v = &y[4 + n..4 + 2 * n];
        let (du, dv) = dy[4..4 + 2 * n].split_at_mut(n);
        du.copy_from_slice(state_v);
        for pass in 0..n.div_ceil(BALL_CHUNK) {
            let base = pass * BALL_CHUNK;
            let m = (n - base).min(BALL_CHUNK);
            let ball = V(CHUNK_LANE) + B::splat(base as f64);
            let c0 = B::load(&c.ball_cos0[base..]);
            let s0 = B::load(&c.ball_sin0[base..]);
            let ct = c0 * crv - s0 * srv;
            let st = s0 * crv + c0 * srv;
            let (ct, st) = match jitter {
                Some((e0, e1, f)) => jitter_pass(ct, st, &e0[base..], &e1[base..], f),
                None => (ct, st),
            };
            // u's window from the state: past n_b it reads u̇ (or zeros at
            // the state's end), for padding lanes only.
            let uj = B::load_padded(&y[4 + base..]);
            let wo = hit_outer.where_equal(ball, hit_v);
            let di = xv * ct + yv * st - uj - g4;
            let di = if ICAP > 0 {
                di - hit_inner.where_equal(ball, hit_v)
            } else {
                di
            };
            let qi = ki * di.pos_pow15();
            let qo = ko * (uj - g4 - wo).pos_pow15();
            let net = qi - qo + fc;
            let (fx, fy) = (qi * ct, qi * st);
            let (v_pass, dv_pass) = (&state_v[base..base + m], &mut dv[base..base + m]);
            for l in 0..m {
                let vj = v_pass[l];
                dv_pass[l] = (net.0[l] - cb * vj) * inv_mb;
                sx += fx.0[l];
                sy += fy.0[l];
                if HCAP > 0 {
                    let on_housing = qo.0[l] + cb * vj;
                    hx += on_housing * ct.0[l];
                    hy += on_housing * st.0[l];
                }
                if TRACK_FORCE {
                    q_max = q_max.max(qi.0[l]).max(qo.0[l]);
                }
            }
        }
        BallSums {
            ring_x_n: sx,
            ring_y_n: sy,
            housing_x_n: hx,
            housing_y_n: hy,
            max_contact_force_n: q_max,
        }
    }

    /// The ring's, the housing's (with each ball's share of its
    /// acceleration) and the sensor's parts of the derivative at `t_s` from
    /// the ball passes' `sums`.
    #[inline(always)]
    fn finish_ring_housing_and_sensor<const HCAP: usize>(
        &self,
        t_s: f64,
        cage_sin_cos: [f64; 2],
        sums: &BallSums,
        y: &[f64],
        dy: &mut [f64],
    ) {
        let c = &self.common;
        let n = c.n_balls();
        let h0 = 4 + 2 * n;
        let [sr, cr] = cage_sin_cos;
        let (sx, sy) = (sums.ring_x_n, sums.ring_y_n);
        let (vx, vy) = if HCAP > 0 {
            (y[2] - y[h0 + 2], y[3] - y[h0 + 3])
        } else {
            (y[2], y[3])
        };
        let (ax, ay) = c.ring_accel(t_s, -sx, -sy, vx, vy);
        dy[0] = y[2];
        dy[1] = y[3];
        dy[2] = ax;
        dy[3] = ay;
        if HCAP > 0 {
            let mount = c.housing.as_ref().expect("HCAP > 0 only with a housing");
            let (ax_h, ay_h) =
                c.finish_housing(mount, h0, sums.housing_x_n, sums.housing_y_n, y, dy);
            let dv = &mut dy[4 + n..4 + 2 * n];
            let jitter = c.jitter.as_ref().map(|jitter| {
                let (k, f) = jitter.segment(t_s);
                let (e0, e1) = jitter.knots(k);
                (e0, e1, f)
            });
            for (j, ((d, &c0), &s0)) in dv
                .iter_mut()
                .zip(&c.ball_cos0)
                .zip(&c.ball_sin0)
                .enumerate()
            {
                let (ct, st) = (c0 * cr - s0 * sr, s0 * cr + c0 * sr);
                let (ct, st) = match jitter {
                    Some((e0, e1, f)) => {
                        let e = BallJitter::interpolate(e0[j], e1[j], f);
                        let (se, ce) = sin_cos_small(V([e]));
                        rotate(ct, st, ce.0[0], se.0[0])
                    }
                    None => (ct, st),
                };
                *d -= ax_h * ct + ay_h * st;
            }
            c.finish_sensor(h0 + 4, h0, y, dy);
        } else {
            c.finish_sensor(h0, h0, y, dy);
        }
    }
}

/// One pass's directions turned by the balls' jitter offsets: ε = e0 +
/// f (e1 − e0) from the segment's knot values (`e0`, `e1` from the pass's
/// first ball), then (cos, sin) of θ + ε by [`rotate`], lane by lane.
#[inline(always)]
fn jitter_pass(
    ct: V<BALL_CHUNK>,
    st: V<BALL_CHUNK>,
    e0: &[f64],
    e1: &[f64],
    f: V<BALL_CHUNK>,
) -> (V<BALL_CHUNK>, V<BALL_CHUNK>) {
    let (e0, e1) = (V::<BALL_CHUNK>::load(e0), V::<BALL_CHUNK>::load(e1));
    let (se, ce) = sin_cos_small(e0 + f * (e1 - e0));
    (ct * ce - st * se, st * ce + ct * se)
}

impl OdeSystem for InertialBearing {
    fn dim(&self) -> usize {
        self.common.layout(2 * self.common.n_balls()).2
    }

    #[inline(always)]
    fn rhs(&self, t_s: f64, y: &[f64], dy: &mut [f64]) {
        dispatch::<Self, false>(self, t_s, y, dy);
    }
}

/// Observables beyond the state derivative.
pub(crate) trait ContactObserver: OdeSystem {
    /// Writes f(t, y) into `dy` (as [`OdeSystem::rhs`]) and returns the
    /// largest Hertz contact force over all balls and both races, N.
    fn rhs_and_max_contact_force_n(&self, t_s: f64, y: &[f64], dy: &mut [f64]) -> f64;

    /// Largest |displacement| component of the state, m (the ring relative
    /// to the housing, the balls, the housing relative to its static
    /// position): the divergence guard compares it with a physical bound.
    fn max_displacement_m(&self, y: &[f64]) -> f64;

    /// Indices in the derivative of the recorded signal's x and y
    /// components (MODEL.md §6, §9), before the sensor gain.
    fn signal_index(&self) -> (usize, usize);

    /// The factor on the recorded signal (MODEL.md §9).
    fn sensor_gain(&self) -> f64;
}

impl ContactObserver for InertialBearing {
    #[inline(always)]
    fn rhs_and_max_contact_force_n(&self, t_s: f64, y: &[f64], dy: &mut [f64]) -> f64 {
        dispatch::<Self, true>(self, t_s, y, dy)
    }

    fn max_displacement_m(&self, y: &[f64]) -> f64 {
        let n = self.common.n_balls();
        self.common.guard_displacement_m(y, &y[4..4 + n], 2 * n)
    }

    fn signal_index(&self) -> (usize, usize) {
        self.common.signal_index(2 * self.common.n_balls())
    }

    fn sensor_gain(&self) -> f64 {
        self.common.sensor_gain
    }
}

/// Absolute-tolerance scales of each state component for adaptive error
/// control: 1 µm for displacements, 1 mm/s for velocities. The adaptive
/// integrator uses atol_i = rtol × scale_i.
pub fn state_scales(params: &CaseParams) -> Vec<f64> {
    const DISPLACEMENT_SCALE_M: f64 = 1e-6;
    const VELOCITY_SCALE_M_S: f64 = 1e-3;
    let s = params.spec();
    let pair = [
        DISPLACEMENT_SCALE_M,
        DISPLACEMENT_SCALE_M,
        VELOCITY_SCALE_M_S,
        VELOCITY_SCALE_M_S,
    ];
    let mut scales = pair.to_vec();
    if s.balls == BallModel::Inertial {
        scales.extend(std::iter::repeat_n(DISPLACEMENT_SCALE_M, s.n_balls));
        scales.extend(std::iter::repeat_n(VELOCITY_SCALE_M_S, s.n_balls));
    }
    if s.housing != Housing::Rigid {
        scales.extend(pair);
    }
    if s.sensor.is_some() {
        scales.extend(pair);
    }
    scales
}
