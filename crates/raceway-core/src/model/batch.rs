//! Several cases of one shape integrated together, one case per SIMD lane.
//!
//! [`BearingBatch`] is L copies of one ball model (MODEL.md §5), inertial
//! or massless, each with its own parameters (speed, load, defect, masses,
//! …) but the same ball count (any, up to [`MAX_BALLS`]) and state layout
//! (a pedestal, a sensor), as one [`OdeSystem`] of
//! dimension L·(4 + 2n_b) (inertial) or L·4 (massless), + 4 per lane with a
//! pedestal, + 4 with a sensor. Its state is lane-minor: component i of
//! lane l is `y[i·L + l]`, so that every pass (ball angles, contacts, the
//! ring, the integrator's vector updates) works on L neighbouring values
//! and the compiler turns it into SIMD.
//!
//! Invariant: each lane does exactly the arithmetic of the scalar
//! [`InertialBearing`] or [`MasslessBearing`] on that case (same operations
//! in the same order), so a batched case is bitwise the case run alone. The
//! integrators know nothing of this: the generic
//! [`crate::solve::integrate::Rk4`] steps the batch as one system.

use std::cell::{Cell, RefCell};

use crate::model::bearing::{BearingCommon, ContactObserver, InertialBearing};
use crate::model::defect::DefectProfile;
use crate::model::defect_path::ContactDepth;
use crate::model::lanes::{V, sin_cos_small};
use crate::model::massless::MasslessBearing;
use crate::model::params::{BallModel, CaseParams, MAX_BALLS};
use crate::solve::ode::OdeSystem;

/// A jittered batch's cached (cos ε_j, sin ε_j): the time, then per ball
/// the lanes' cosines and their sines.
type JitterCache<const L: usize> = (f64, Vec<[f64; L]>, Vec<[f64; L]>);

/// Ball j's directions (cos θ_j, sin θ_j) turned by its jitter offset,
/// from the cached (cos ε, sin ε) of every ball: the lone model's
/// `jitter::rotate`, lane by lane.
#[inline(always)]
fn turn<const L: usize>(cache: &JitterCache<L>, j: usize, ct: V<L>, st: V<L>) -> (V<L>, V<L>) {
    let (ce, se) = (V(cache.1[j]), V(cache.2[j]));
    (ct * ce - st * se, st * ce + ct * se)
}

/// One lane's own (scalar) model: what the recording loop asks of a lane
/// alone (the divergence guard, the Poincaré section's partial steps), by
/// delegation, off the hot path.
#[derive(Clone, Debug)]
pub(crate) enum LaneModel {
    Inertial(InertialBearing),
    Massless(MasslessBearing),
}

impl LaneModel {
    /// The model of `params`, as its `balls` says.
    pub(crate) fn new(params: &CaseParams) -> LaneModel {
        match params.spec().balls {
            BallModel::Inertial => LaneModel::Inertial(InertialBearing::new(params)),
            BallModel::Massless => LaneModel::Massless(MasslessBearing::new(params)),
        }
    }

    /// Shared geometry and forcing.
    pub(crate) fn common(&self) -> &BearingCommon {
        match self {
            LaneModel::Inertial(m) => &m.common,
            LaneModel::Massless(m) => &m.common,
        }
    }

    /// Draws the lane's ball jitter for a run of `duration_s` (MODEL.md §11).
    pub(crate) fn set_ball_jitter(&mut self, params: &CaseParams, duration_s: f64) {
        match self {
            LaneModel::Inertial(m) => m.common.set_ball_jitter(params, duration_s),
            LaneModel::Massless(m) => m.common.set_ball_jitter(params, duration_s),
        }
    }

    /// The ball model.
    pub(crate) fn balls(&self) -> BallModel {
        match self {
            LaneModel::Inertial(_) => BallModel::Inertial,
            LaneModel::Massless(_) => BallModel::Massless,
        }
    }
}

impl From<InertialBearing> for LaneModel {
    fn from(m: InertialBearing) -> LaneModel {
        LaneModel::Inertial(m)
    }
}

impl From<MasslessBearing> for LaneModel {
    fn from(m: MasslessBearing) -> LaneModel {
        LaneModel::Massless(m)
    }
}

impl OdeSystem for LaneModel {
    fn dim(&self) -> usize {
        match self {
            LaneModel::Inertial(m) => m.dim(),
            LaneModel::Massless(m) => m.dim(),
        }
    }

    fn rhs(&self, t_s: f64, y: &[f64], dy: &mut [f64]) {
        match self {
            LaneModel::Inertial(m) => m.rhs(t_s, y, dy),
            LaneModel::Massless(m) => m.rhs(t_s, y, dy),
        }
    }
}

impl ContactObserver for LaneModel {
    fn rhs_and_max_contact_force_n(&self, t_s: f64, y: &[f64], dy: &mut [f64]) -> f64 {
        match self {
            LaneModel::Inertial(m) => m.rhs_and_max_contact_force_n(t_s, y, dy),
            LaneModel::Massless(m) => m.rhs_and_max_contact_force_n(t_s, y, dy),
        }
    }

    fn max_displacement_m(&self, y: &[f64]) -> f64 {
        match self {
            LaneModel::Inertial(m) => m.max_displacement_m(y),
            LaneModel::Massless(m) => m.max_displacement_m(y),
        }
    }

    fn signal_index(&self) -> (usize, usize) {
        match self {
            LaneModel::Inertial(m) => m.signal_index(),
            LaneModel::Massless(m) => m.signal_index(),
        }
    }

    fn sensor_gain(&self) -> f64 {
        self.common().sensor_gain
    }
}

/// How a lane's defect depth is found (fixed per case).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum LaneDefect {
    /// R_a = 0.
    Healthy,
    /// A race defect, the raw sine profile (the vectorised path).
    Sine,
    /// A race defect, the raw dent profile.
    Dent,
    /// A race defect, the raw flat profile.
    Flat,
    /// A race defect seen through its ball-centre path table.
    Table,
    /// A defect on ball 1: the lane's own scalar code.
    OnBall,
}

/// L bearings of the same ball model, ball count and state layout
/// (housing, sensor) as one system, of any ball count up to
/// [`MAX_BALLS`]: the per-ball arrays are inline at that capacity (one
/// storage for every batch; the loops read the first n_b entries, so the
/// capacity costs no work, and one type keeps a single set of recording
/// loops: a second capacity as a const generic doubled them and the core
/// crate's build time).
#[derive(Clone, Debug)]
pub(crate) struct BearingBatch<const L: usize> {
    lanes: [LaneModel; L],
    n_balls: usize,
    /// The lanes' balls are massless (all or none): 2 DOF, no ball states.
    massless: bool,
    /// Whether the lanes have a pedestal (all or none).
    housing: bool,
    /// Whether the lanes have a sensor resonance (all or none).
    sensor: bool,
    /// Whether the lanes' balls jitter (all or none, MODEL.md §11): their
    /// knots are each lane's own (`BearingCommon::jitter`).
    jitter: bool,
    /// cos, sin of each ball's direction at t = 0, per ball per lane (the
    /// first n_b entries).
    ball_cos0: [[f64; L]; MAX_BALLS],
    ball_sin0: [[f64; L]; MAX_BALLS],
    /// j as a float, in every lane, per ball.
    ball_index: [[f64; L]; MAX_BALLS],
    defect: [LaneDefect; L],
    /// The depth goes to the inner contact (an inner-ring defect).
    defect_on_inner: [bool; L],
    /// R_a per lane, m.
    defect_amplitude_m: [f64; L],
    /// The range of φ where the depth may be non-zero: [0, θ_arc) for the
    /// raw profile, the table's range for a path.
    defect_phi_lo_rad: [f64; L],
    defect_phi_hi_rad: [f64; L],
    /// The profile's sine argument per unit φ (see `Defect`).
    defect_wavenumber_per_rad: [f64; L],
    /// θ_arc/2 per lane, rad.
    defect_half_arc_rad: [f64; L],
    /// Ω per lane, rad/s: ω_c (outer race) or ω_c − ω_s (inner ring).
    defect_rate_rad_s: [f64; L],
    cage_speed_rad_s: [f64; L],
    shaft_speed_rad_s: [f64; L],
    unbalance_force_n: [f64; L],
    load_n: [f64; L],
    shaft_mass_kg: [f64; L],
    inner_damping_ns_per_m: [f64; L],
    inner_k: [f64; L],
    outer_k: [f64; L],
    quarter_clearance_m: [f64; L],
    ball_mass_kg: [f64; L],
    ball_damping_ns_per_m: [f64; L],
    centrifugal_force_n: [f64; L],
    /// Massless lanes: the series Hertz constant K and G_r/2 (zeros for
    /// inertial lanes, whose constants above are zeros for massless ones).
    series_k: [f64; L],
    half_clearance_m: [f64; L],
    /// Pedestal per lane (zeros without one).
    housing_inv_mass_per_kg: [f64; L],
    housing_stiffness_n_per_m: [f64; L],
    /// W/k_h per lane, m (0 without a pedestal).
    housing_static_y_m: [f64; L],
    housing_damping_ns_per_m: [f64; L],
    /// Sensor per lane (zeros without one).
    sensor_omega_sq_per_s2: [f64; L],
    sensor_two_zeta_omega_per_s: [f64; L],
    /// The sensor's body per lane: 0 (ring) or the housing's index.
    sensor_body_index: [usize; L],
    /// The last evaluation time and [sin ω_c t, cos ω_c t, sin ω_s t, cos ω_s t]
    /// per lane (all lanes share the time).
    trig_cache: Cell<(f64, [[f64; L]; 4])>,
    /// A jittered batch's (cos ε_j, sin ε_j) per ball and lane at the last
    /// evaluation time (RK4 evaluates each time twice): the time, then the
    /// cosines and sines, ball-major.
    jitter_cache: RefCell<JitterCache<L>>,
}

impl<const L: usize> BearingBatch<L> {
    /// The batch of `lanes`, or `None` when they cannot share one: different
    /// ball models, ball counts or state layouts (a pedestal, a sensor).
    pub(crate) fn new(lanes: [LaneModel; L]) -> Option<BearingBatch<L>> {
        let first = lanes[0].common();
        let balls = lanes[0].balls();
        let n_balls = first.n_balls();
        let housing = first.housing.is_some();
        let sensor = first.sensor.is_some();
        let jitter = first.jitter.is_some();
        if lanes.iter().any(|m| {
            m.balls() != balls
                || m.common().n_balls() != n_balls
                || m.common().housing.is_some() != housing
                || m.common().sensor.is_some() != sensor
                || m.common().jitter.is_some() != jitter
        }) {
            return None;
        }
        let massless = balls == BallModel::Massless;
        let per_lane = |f: &dyn Fn(&BearingCommon) -> f64| -> [f64; L] {
            std::array::from_fn(|l| f(lanes[l].common()))
        };
        let inertial = |f: &dyn Fn(&InertialBearing) -> f64| -> [f64; L] {
            std::array::from_fn(|l| match &lanes[l] {
                LaneModel::Inertial(m) => f(m),
                LaneModel::Massless(_) => 0.0,
            })
        };
        let per_ball = |f: &dyn Fn(&BearingCommon, usize) -> f64| -> [[f64; L]; MAX_BALLS] {
            let mut out = [[0.0; L]; MAX_BALLS];
            for (j, ball) in out.iter_mut().enumerate().take(n_balls) {
                *ball = std::array::from_fn(|l| f(lanes[l].common(), j));
            }
            out
        };
        let ball_cos0 = per_ball(&|c, j| c.ball_cos0[j]);
        let ball_sin0 = per_ball(&|c, j| c.ball_sin0[j]);
        let ball_index = per_ball(&|_, j| j as f64);
        // The race defect's one contact depth, if any.
        let race_depth = |m: &LaneModel| -> Option<ContactDepth> {
            let site = &m.common().defect;
            match site.location {
                crate::model::defect::DefectLocation::Ball => None,
                _ => site.outer.clone().or_else(|| site.inner.clone()),
            }
        };
        let defect: [LaneDefect; L] = std::array::from_fn(|l| {
            let site = &lanes[l].common().defect;
            if site.is_healthy() {
                return LaneDefect::Healthy;
            }
            match race_depth(&lanes[l]) {
                None => LaneDefect::OnBall,
                Some(ContactDepth::Path(_)) => LaneDefect::Table,
                Some(ContactDepth::Pointwise(d)) => match d.profile {
                    DefectProfile::Sine => LaneDefect::Sine,
                    DefectProfile::Dent => LaneDefect::Dent,
                    DefectProfile::Flat => LaneDefect::Flat,
                },
            }
        });
        let range = |l: usize| -> (f64, f64) {
            match race_depth(&lanes[l]) {
                Some(ContactDepth::Path(t)) => t.phi_range_rad(),
                Some(ContactDepth::Pointwise(d)) => (0.0, d.arc_rad),
                None => (0.0, 0.0),
            }
        };
        let profile_value = |l: usize, f: &dyn Fn(&crate::model::defect::Defect) -> f64| {
            race_depth(&lanes[l]).map_or(0.0, |c| f(c.defect()))
        };
        let (h0, _, _) = first.layout(if massless { 0 } else { 2 * n_balls });
        let housing_value = |f: &dyn Fn(&crate::model::housing::HousingMount) -> f64| {
            per_lane(&|c| c.housing.as_ref().map_or(0.0, f))
        };
        let sensor_value = |f: &dyn Fn(&crate::model::housing::SensorDynamics) -> f64| {
            per_lane(&|c| c.sensor.as_ref().map_or(0.0, f))
        };
        let massless_value = |f: &dyn Fn(&MasslessBearing) -> f64| -> [f64; L] {
            std::array::from_fn(|l| match &lanes[l] {
                LaneModel::Massless(m) => f(m),
                LaneModel::Inertial(_) => 0.0,
            })
        };
        Some(BearingBatch {
            n_balls,
            massless,
            housing,
            sensor,
            jitter,
            ball_cos0,
            ball_sin0,
            ball_index,
            defect,
            defect_on_inner: std::array::from_fn(|l| {
                let site = &lanes[l].common().defect;
                site.location == crate::model::defect::DefectLocation::Inner
            }),
            defect_amplitude_m: std::array::from_fn(|l| profile_value(l, &|d| d.amplitude_m)),
            defect_phi_lo_rad: std::array::from_fn(|l| range(l).0),
            defect_phi_hi_rad: std::array::from_fn(|l| range(l).1),
            defect_wavenumber_per_rad: std::array::from_fn(|l| {
                profile_value(l, &|d| d.wavenumber_per_rad)
            }),
            defect_half_arc_rad: std::array::from_fn(|l| profile_value(l, &|d| 0.5 * d.arc_rad)),
            defect_rate_rad_s: per_lane(&|c| c.defect.rate_rad_s),
            cage_speed_rad_s: per_lane(&|c| c.cage_speed_rad_s),
            shaft_speed_rad_s: per_lane(&|c| c.shaft_speed_rad_s),
            unbalance_force_n: per_lane(&|c| c.unbalance_force_n),
            load_n: per_lane(&|c| c.load_n),
            shaft_mass_kg: per_lane(&|c| c.shaft_mass_kg),
            inner_damping_ns_per_m: per_lane(&|c| c.inner_damping_ns_per_m),
            inner_k: inertial(&|m| m.inner_k),
            outer_k: inertial(&|m| m.outer_k),
            quarter_clearance_m: inertial(&|m| m.quarter_clearance_m),
            ball_mass_kg: inertial(&|m| m.ball_mass_kg),
            ball_damping_ns_per_m: inertial(&|m| m.ball_damping_ns_per_m),
            centrifugal_force_n: inertial(&|m| m.centrifugal_force_n),
            series_k: massless_value(&|m| m.series_k),
            half_clearance_m: massless_value(&|m| m.half_clearance_m),
            housing_inv_mass_per_kg: housing_value(&|h| h.inv_mass_per_kg),
            housing_stiffness_n_per_m: housing_value(&|h| h.stiffness_n_per_m),
            housing_static_y_m: per_lane(&|c| {
                c.housing
                    .as_ref()
                    .map_or(0.0, |h| h.static_deflection_m(c.load_n))
            }),
            housing_damping_ns_per_m: housing_value(&|h| h.damping_ns_per_m),
            sensor_omega_sq_per_s2: sensor_value(&|s| s.omega_sq_per_s2),
            sensor_two_zeta_omega_per_s: sensor_value(&|s| s.two_zeta_omega_per_s),
            sensor_body_index: std::array::from_fn(|l| {
                if lanes[l].common().record_housing {
                    h0
                } else {
                    0
                }
            }),
            trig_cache: Cell::new((f64::NAN, [[0.0; L]; 4])),
            jitter_cache: RefCell::new((
                f64::NAN,
                vec![[0.0; L]; n_balls],
                vec![[0.0; L]; n_balls],
            )),
            lanes,
        })
    }

    /// Lane `l`'s own (scalar) model.
    pub(crate) fn lane(&self, l: usize) -> &LaneModel {
        &self.lanes[l]
    }

    /// Dimension of one lane's state: 4 (+ 2n_b with inertial balls), + 4
    /// with a pedestal, + 4 with a sensor.
    pub(crate) fn lane_dim(&self) -> usize {
        self.lanes[0].dim()
    }

    /// Each lane's indices (x, y) of the recorded signal in its derivative.
    pub(crate) fn signal_index(&self) -> [(usize, usize); L] {
        std::array::from_fn(|l| self.lanes[l].signal_index())
    }

    /// Copies lane `l` of the batch state `y` into `out` (length [`Self::lane_dim`]).
    pub(crate) fn extract_lane(&self, y: &[f64], l: usize, out: &mut [f64]) {
        for (o, chunk) in out.iter_mut().zip(y.chunks_exact(L)) {
            *o = chunk[l];
        }
    }

    /// Writes `state` (one lane's) into lane `l` of the batch state `y`.
    pub(crate) fn insert_lane(&self, y: &mut [f64], l: usize, state: &[f64]) {
        for (chunk, &s) in y.chunks_exact_mut(L).zip(state) {
            chunk[l] = s;
        }
    }

    /// [sin ω_c t, cos ω_c t, sin ω_s t, cos ω_s t] per lane, from the
    /// one-entry cache when `t_s` repeats.
    #[inline(always)]
    fn trig_at(&self, t_s: f64) -> [[f64; L]; 4] {
        let (t_cached, values) = self.trig_cache.get();
        if t_cached == t_s {
            return values;
        }
        let (sc, cc) =
            crate::trig::sin_cos_lanes(std::array::from_fn(|l| self.cage_speed_rad_s[l] * t_s));
        let (ss, cs) =
            crate::trig::sin_cos_lanes(std::array::from_fn(|l| self.shaft_speed_rad_s[l] * t_s));
        let values = [sc, cc, ss, cs];
        self.trig_cache.set((t_s, values));
        values
    }

    /// Per lane: the index (as a float) of the one ball that can meet the
    /// defect at `t_s`, and the depths its outer and inner contacts see, m
    /// (0 where it is outside the defect or the bearing is healthy). The
    /// arithmetic of [`crate::model::bearing::BearingCommon::defect_depth`],
    /// lane by lane: the ball index and angle of a race defect in floats
    /// (the integer remainder done exactly) for every lane at once, the
    /// sines of the raw profiles vectorised, a path table or a ball defect
    /// looked up by the lane's own scalar code.
    #[inline(always)]
    fn defect_depths(&self, t_s: f64) -> ([f64; L], [f64; L], [f64; L]) {
        use std::f64::consts::TAU;
        let n = V::splat(self.n_balls as f64);
        let spacing = V::splat(TAU / self.n_balls as f64);
        let angle = V(self.defect_rate_rad_s) * V::splat(t_s);
        let j = (-angle).div(spacing).round_small();
        // j mod n: with j = n m + r, (j − (n − 1)/2)/n rounds to m.
        let half_n = V::splat((self.n_balls as f64 - 1.0) * 0.5);
        let mut ball = j - n * (j - half_n).div(n).round_small();
        let a = V::splat(TAU) * ball;
        let a = a.div(n) + angle;
        // With jitter, the ball's own offset, as `defect_depth` adds it.
        let a = if self.jitter {
            a + V(std::array::from_fn(|l| {
                let jitter = self.lanes[l].common().jitter.as_ref();
                jitter.map_or(0.0, |j| j.offset_rad(t_s, ball.0[l] as usize))
            }))
        } else {
            a
        };
        let a = a - V::splat(TAU) * a.div(V::splat(TAU)).round_small();
        let phi = a + V(self.defect_half_arc_rad);
        let mut inside = [false; L];
        let mut any_wave = false;
        for (l, inside) in inside.iter_mut().enumerate() {
            *inside = matches!(
                self.defect[l],
                LaneDefect::Sine | LaneDefect::Dent | LaneDefect::Flat | LaneDefect::Table
            ) && phi.0[l] >= self.defect_phi_lo_rad[l]
                && phi.0[l] < self.defect_phi_hi_rad[l];
            any_wave |= *inside && matches!(self.defect[l], LaneDefect::Sine | LaneDefect::Dent);
        }
        let mut depth = [0.0; L];
        let mut outer = [0.0; L];
        let mut inner = [0.0; L];
        let wave_sin = if any_wave {
            crate::trig::sin_cos_lanes::<L>((V(self.defect_wavenumber_per_rad) * phi).0).0
        } else {
            [0.0; L]
        };
        for l in 0..L {
            match self.defect[l] {
                LaneDefect::Healthy => {}
                LaneDefect::OnBall => {
                    let hit = self.lanes[l].common().defect.ball_defect_depths(t_s);
                    ball.0[l] = hit.ball as f64;
                    outer[l] = hit.outer_m;
                    inner[l] = hit.inner_m;
                    continue;
                }
                _ if !inside[l] => {}
                LaneDefect::Sine => depth[l] = self.defect_amplitude_m[l] * wave_sin[l],
                LaneDefect::Dent => {
                    depth[l] = self.defect_amplitude_m[l] * (wave_sin[l] * wave_sin[l])
                }
                LaneDefect::Flat => depth[l] = self.defect_amplitude_m[l],
                LaneDefect::Table => {
                    let site = &self.lanes[l].common().defect;
                    let table = match site.outer.as_ref().or(site.inner.as_ref()) {
                        Some(ContactDepth::Path(t)) => t,
                        _ => unreachable!("a Table lane has a path table"),
                    };
                    depth[l] = table.depth_at_phi(phi.0[l]);
                }
            }
            if self.defect_on_inner[l] {
                inner[l] = depth[l];
            } else {
                outer[l] = depth[l];
            }
        }
        (ball.0, outer, inner)
    }

    /// Per ball and lane, (cos ε_j, sin ε_j) of the balls' jitter offsets
    /// at `t_s` (MODEL.md §11), from the one-entry cache when `t_s`
    /// repeats; `None` for a batch without jitter. ε_j = e0 + f (e1 − e0)
    /// from each lane's segment, then `sin_cos_small`: the operations of
    /// the lone model's, lane by lane.
    #[inline(always)]
    fn jitter_at(&self, t_s: f64) -> Option<std::cell::Ref<'_, JitterCache<L>>> {
        if !self.jitter {
            return None;
        }
        if self.jitter_cache.borrow().0 != t_s {
            let mut fraction = [0.0; L];
            let mut start: [&[f64]; L] = [&[]; L];
            let mut end: [&[f64]; L] = [&[]; L];
            for l in 0..L {
                let jitter = self.lanes[l].common().jitter.as_ref();
                let jitter = jitter.expect("every lane of a jittered batch jitters");
                let (k, f) = jitter.segment(t_s);
                (start[l], end[l]) = jitter.knots(k);
                fraction[l] = f;
            }
            let f = V(fraction);
            let mut cache = self.jitter_cache.borrow_mut();
            let (t_cached, cosines, sines) = &mut *cache;
            for (j, (c, s)) in cosines.iter_mut().zip(sines.iter_mut()).enumerate() {
                let e0 = V(std::array::from_fn(|l| start[l][j]));
                let e1 = V(std::array::from_fn(|l| end[l][j]));
                let (se, ce) = sin_cos_small(e0 + f * (e1 - e0));
                (*c, *s) = (ce.0, se.0);
            }
            *t_cached = t_s;
        }
        Some(self.jitter_cache.borrow())
    }

    /// f(t, y) of every lane into `dy`; with `TRACK_FORCE` also each lane's
    /// largest contact force (else zeros). The equations are those of
    /// [`InertialBearing`] and [`MasslessBearing`], lane by lane, with the
    /// same operations in the same order. Inertial:
    /// δ_i = r_j − u_j − G_r/4 (− w_i), δ_o = u_j − G_r/4 − w_o,
    /// m_b ü_j = K_i⟨δ_i⟩^{3/2} − K_o⟨δ_o⟩^{3/2} + F_c − c_b u̇_j,
    /// Q_i,j = K_i⟨δ_i⟩^{3/2}; massless: δ_j = r_j − G_r/2 (− w_i) − w_o,
    /// Q_j = K⟨δ_j⟩^{3/2}; then m_s ẍ = −Σ Q_j cos θ_j − c_s ẋ + F_u cos ω_s t,
    /// m_s ÿ = −Σ Q_j sin θ_j − c_s ẏ + W + F_u sin ω_s t; with the pedestal
    /// of MODEL.md §9 when the lanes have one, and the sensor likewise. The
    /// ball model, the pedestal and the sensor are each one predictable
    /// branch per call (all lanes share them), outside the ball loop: the
    /// inertial body inlined, the massless one out of line
    /// ([`Self::evaluate_massless`]).
    #[inline(always)]
    fn evaluate<const TRACK_FORCE: bool>(&self, t_s: f64, y: &[f64], dy: &mut [f64]) -> [f64; L] {
        if self.massless {
            self.evaluate_massless::<TRACK_FORCE>(t_s, y, dy)
        } else {
            self.evaluate_balls::<TRACK_FORCE, false>(t_s, y, dy)
        }
    }

    /// [`Self::evaluate`] of massless lanes, out of line: one copy per
    /// width, built for the baseline (an out-of-line function does not
    /// inherit the recording loop's `target_feature`; the IEEE operations,
    /// and so the results, are the same). Inlined like the inertial body,
    /// it cost the recording loops 77 % more code (and the core crate's
    /// build that much time); sharing the inertial body behind a runtime
    /// branch cost the default seven-ball batch 9 % more instructions.
    #[inline(never)]
    fn evaluate_massless<const TRACK_FORCE: bool>(
        &self,
        t_s: f64,
        y: &[f64],
        dy: &mut [f64],
    ) -> [f64; L] {
        self.evaluate_balls::<TRACK_FORCE, true>(t_s, y, dy)
    }

    /// [`Self::evaluate`] for the ball model `MASSLESS` (the equations
    /// above).
    #[inline(always)]
    fn evaluate_balls<const TRACK_FORCE: bool, const MASSLESS: bool>(
        &self,
        t_s: f64,
        y: &[f64],
        dy: &mut [f64],
    ) -> [f64; L] {
        let n = self.n_balls;
        let housing = self.housing;
        let h0 = if MASSLESS { 4 } else { 4 + 2 * n };
        let (y, _) = y.as_chunks::<L>();
        let (dy, _) = dy.as_chunks_mut::<L>();
        let [sr, cr, su, cu] = self.trig_at(t_s);
        // Per lane, the one ball that can meet the defect and the depths of
        // its contacts (0 when it is outside or the bearing is healthy).
        let (defect_ball, outer_depth, inner_depth) = self.defect_depths(t_s);
        let jitter = self.jitter_at(t_s);
        let (x, yy) = if housing {
            (V(y[0]) - V(y[h0]), V(y[1]) - V(y[h0 + 1]))
        } else {
            (V(y[0]), V(y[1]))
        };
        let (cr, sr) = (V(cr), V(sr));
        let balls = self.ball_cos0[..n]
            .iter()
            .zip(&self.ball_sin0[..n])
            .zip(&self.ball_index[..n]);
        // −0.0 is the identity of IEEE addition, as in the scalar `sum`.
        let (mut fxv, mut fyv) = (V::splat(-0.0), V::splat(-0.0));
        // The force on the housing: for inertial balls
        // Σ (Q_o + c_b u̇_j)(cos θ_j, sin θ_j), in the same pass (its own
        // sums, in ball order, as the scalar model's); for massless ones
        // Σ Q_j (cos θ_j, sin θ_j), the ring's sums.
        let (mut hxv, mut hyv) = (V::splat(-0.0), V::splat(-0.0));
        let mut q_maxv = V::splat(0.0);
        if MASSLESS {
            let (k, g2) = (V(self.series_k), V(self.half_clearance_m));
            for (j, ((c0, s0), ball)) in balls.enumerate() {
                let (c0, s0) = (V(*c0), V(*s0));
                let ct = c0 * cr - s0 * sr;
                let st = s0 * cr + c0 * sr;
                let (ct, st) = match &jitter {
                    Some(cache) => turn(cache, j, ct, st),
                    None => (ct, st),
                };
                // As for the inertial w_i: x − (+0) is x exactly, so lanes
                // whose scalar model has no such subtraction match it.
                let wi = V(inner_depth).where_equal(V(defect_ball), V(*ball));
                let wo = V(outer_depth).where_equal(V(defect_ball), V(*ball));
                let q = k * (x * ct + yy * st - g2 - wi - wo).pos_pow15();
                fxv = fxv + q * ct;
                fyv = fyv + q * st;
                if TRACK_FORCE {
                    q_maxv = q_maxv.max(q);
                }
            }
            (hxv, hyv) = (fxv, fyv);
        } else {
            let (u, v) = y[4..4 + 2 * n].split_at(n);
            let (du, dv) = dy[4..4 + 2 * n].split_at_mut(n);
            let inv_mb: [f64; L] = std::array::from_fn(|l| 1.0 / self.ball_mass_kg[l]);
            let (ki, ko, g4) = (self.inner_k, self.outer_k, self.quarter_clearance_m);
            let (fc, cb) = (self.centrifugal_force_n, self.ball_damping_ns_per_m);
            let (ki, ko, g4, fc, cb, inv_mb) = (V(ki), V(ko), V(g4), V(fc), V(cb), V(inv_mb));
            for (j, ((((((c0, s0), ball), uj), vj), duj), dvj)) in balls
                .zip(u)
                .zip(v)
                .zip(du.iter_mut())
                .zip(dv.iter_mut())
                .enumerate()
            {
                *duj = *vj;
                let (c0, s0, uj, vj) = (V(*c0), V(*s0), V(*uj), V(*vj));
                let wo = V(outer_depth).where_equal(V(defect_ball), V(*ball));
                let ct = c0 * cr - s0 * sr;
                let st = s0 * cr + c0 * sr;
                let (ct, st) = match &jitter {
                    Some(cache) => turn(cache, j, ct, st),
                    None => (ct, st),
                };
                let r = x * ct + yy * st;
                // w_i is +0 in lanes whose defect is off the inner contact, and
                // x − (+0) is x exactly: those lanes match the scalar model,
                // which has no such subtraction.
                let wi = V(inner_depth).where_equal(V(defect_ball), V(*ball));
                let qi = ki * (r - uj - g4 - wi).pos_pow15();
                let qo = ko * (uj - g4 - wo).pos_pow15();
                *dvj = ((qi - qo + fc - cb * vj) * inv_mb).0;
                fxv = fxv + qi * ct;
                fyv = fyv + qi * st;
                if housing {
                    let on_housing = qo + cb * vj;
                    hxv = hxv + on_housing * ct;
                    hyv = hyv + on_housing * st;
                }
                if TRACK_FORCE {
                    q_maxv = q_maxv.max(qi).max(qo);
                }
            }
        }
        let (vx, vy) = if housing {
            (V(y[2]) - V(y[h0 + 2]), V(y[3]) - V(y[h0 + 3]))
        } else {
            (V(y[2]), V(y[3]))
        };
        let inv_m = V::splat(1.0).div(V(self.shaft_mass_kg));
        let c = V(self.inner_damping_ns_per_m);
        let fu = V(self.unbalance_force_n);
        dy[0] = y[2];
        dy[1] = y[3];
        dy[2] = ((-fxv - c * vx + fu * V(cu)) * inv_m).0;
        dy[3] = ((-fyv - c * vy + V(self.load_n) + fu * V(su)) * inv_m).0;
        let s0 = if housing {
            // m_h ẍ_h = f_x + c_s (ẋ − ẋ_h) − k_h x_h − c_h ẋ_h, as HousingMount::accel.
            let (kh, ch) = (
                V(self.housing_stiffness_n_per_m),
                V(self.housing_damping_ns_per_m),
            );
            let inv_mh = V(self.housing_inv_mass_per_kg);
            let ax_h = (hxv + c * vx - kh * V(y[h0]) - ch * V(y[h0 + 2])) * inv_mh;
            let ay_h = (hyv + c * vy - kh * V(y[h0 + 1]) - ch * V(y[h0 + 3])) * inv_mh;
            dy[h0] = y[h0 + 2];
            dy[h0 + 1] = y[h0 + 3];
            dy[h0 + 2] = ax_h.0;
            dy[h0 + 3] = ay_h.0;
            if !MASSLESS {
                // ü_j −= ẍ_h cos θ_j + ÿ_h sin θ_j.
                for (j, ((c0, s0), dvj)) in self.ball_cos0[..n]
                    .iter()
                    .zip(&self.ball_sin0[..n])
                    .zip(dy[4 + n..4 + 2 * n].iter_mut())
                    .enumerate()
                {
                    let (c0, s0) = (V(*c0), V(*s0));
                    let ct = c0 * cr - s0 * sr;
                    let st = s0 * cr + c0 * sr;
                    let (ct, st) = match &jitter {
                        Some(cache) => turn(cache, j, ct, st),
                        None => (ct, st),
                    };
                    *dvj = (V(*dvj) - (ax_h * ct + ay_h * st)).0;
                }
            }
            h0 + 4
        } else {
            h0
        };
        if self.sensor {
            // z̈ = −ω_r² (z − y_b) − 2 ζ_r ω_r (ż − ẏ_b), as SensorDynamics::accel.
            let w2 = V(self.sensor_omega_sq_per_s2);
            let zw = V(self.sensor_two_zeta_omega_per_s);
            let body = |i: usize| V(std::array::from_fn(|l| y[self.sensor_body_index[l] + i][l]));
            dy[s0] = y[s0 + 2];
            dy[s0 + 1] = y[s0 + 3];
            dy[s0 + 2] = ((-w2) * (V(y[s0]) - body(0)) - zw * (V(y[s0 + 2]) - body(2))).0;
            dy[s0 + 3] = ((-w2) * (V(y[s0 + 1]) - body(1)) - zw * (V(y[s0 + 3]) - body(3))).0;
        }
        q_maxv.0
    }

    /// Lanes whose state may fail the divergence guard: a non-finite
    /// component, or a displacement beyond the lane's `bound_m` (the
    /// quantities of `BearingCommon::guard_displacement_m`: the ring
    /// relative to the housing, the balls, the housing relative to W/k_h).
    /// A cheap filter before the exact per-lane check.
    #[inline(always)]
    pub(crate) fn lanes_beyond(&self, y: &[f64], bound_m: [f64; L]) -> [bool; L] {
        let n = self.n_balls;
        // The balls' displacements u_j (none when massless) and the housing's index.
        let (balls, h0) = if self.massless {
            (0, 4)
        } else {
            (n, 4 + 2 * n)
        };
        let (y, _) = y.as_chunks::<L>();
        // x·0 is 0 for finite x and NaN for ±∞ and NaN.
        let mut poison = V::splat(0.0);
        for c in y {
            poison = poison + V(*c) * V::splat(0.0);
        }
        let mut largest = V::splat(0.0);
        for c in &y[4..4 + balls] {
            largest = largest.max(V(*c).abs());
        }
        if self.housing {
            let (x_h, y_h) = (V(y[h0]), V(y[h0 + 1]));
            largest = largest
                .max((V(y[0]) - x_h).abs())
                .max((V(y[1]) - y_h).abs())
                .max(x_h.abs())
                .max((y_h - V(self.housing_static_y_m)).abs());
        } else {
            largest = largest.max(V(y[0]).abs()).max(V(y[1]).abs());
        }
        std::array::from_fn(|l| poison.0[l] != 0.0 || largest.0[l] > bound_m[l])
    }

    /// f(t, y) of every lane into `dy`, and each lane's largest Hertz
    /// contact force over all balls and both races, N.
    #[inline(always)]
    pub(crate) fn rhs_and_max_contact_force_n(
        &self,
        t_s: f64,
        y: &[f64],
        dy: &mut [f64],
    ) -> [f64; L] {
        self.evaluate::<true>(t_s, y, dy)
    }
}

impl<const L: usize> OdeSystem for BearingBatch<L> {
    fn dim(&self) -> usize {
        L * self.lane_dim()
    }

    #[inline(always)]
    fn rhs(&self, t_s: f64, y: &[f64], dy: &mut [f64]) {
        self.evaluate::<false>(t_s, y, dy);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::bearing::ContactObserver;
    use crate::model::defect::DefectProfile;
    use crate::model::params::{BallModel, CaseParams, CaseSpec};

    /// The lanes of the model-level tests (the recording's tests cover 2, 4
    /// and 8).
    const LANES: usize = 4;

    fn lane_params() -> [CaseParams; LANES] {
        let mk = |rpm: f64, amp_um: f64, load_n: f64, profile: DefectProfile, e_um: f64| {
            let mut spec = CaseSpec::paper_table1(rpm);
            spec.defect_amplitude_m = amp_um * 1e-6;
            spec.load_n = load_n;
            spec.defect_profile = profile;
            spec.unbalance_eccentricity_m = e_um * 1e-6;
            CaseParams::new(spec).unwrap()
        };
        [
            mk(1200.0, 10.0, 1000.0, DefectProfile::Sine, 10.0),
            mk(300.0, 0.0, 500.0, DefectProfile::Sine, 0.0),
            mk(900.0, 30.0, 2000.0, DefectProfile::Flat, 5.0),
            mk(5000.0, 5.0, 100.0, DefectProfile::Sine, 40.0),
        ]
    }

    #[test]
    fn each_lane_is_bitwise_the_scalar_model() {
        assert_bitwise(&lane_params(), 0x9e37_79b9_7f4a_7c15u64);
    }

    /// Every lane bitwise its scalar case, for `lanes` of one shape.
    fn assert_bitwise(params: &[CaseParams; LANES], seed: u64) {
        let lanes = std::array::from_fn(|l| LaneModel::new(&params[l]));
        let batch = BearingBatch::<LANES>::new(lanes).unwrap();
        let d = batch.lane_dim();
        let mut rand = crate::test_util::uniform(seed);
        let mut y = vec![0.0; batch.dim()];
        let mut dy = vec![0.0; batch.dim()];
        let (mut lane_y, mut lane_dy, mut from_batch) = (vec![0.0; d], vec![0.0; d], vec![0.0; d]);
        for _ in 0..3000 {
            let t = rand() * 2.0;
            for v in &mut y {
                *v = (rand() - 0.5) * 6e-5;
            }
            let q_max = batch.rhs_and_max_contact_force_n(t, &y, &mut dy);
            for (l, &q) in q_max.iter().enumerate() {
                batch.extract_lane(&y, l, &mut lane_y);
                let q0 = batch
                    .lane(l)
                    .rhs_and_max_contact_force_n(t, &lane_y, &mut lane_dy);
                batch.extract_lane(&dy, l, &mut from_batch);
                for (i, (a, b)) in from_batch.iter().zip(&lane_dy).enumerate() {
                    assert_eq!(a.to_bits(), b.to_bits(), "lane {l} component {i} at t={t}");
                }
                assert_eq!(q.to_bits(), q0.to_bits());
            }
        }
    }

    /// MODEL.md §4 and §9's options in lanes: every defect location,
    /// profile and path mixed in one batch; pedestal lanes with and without
    /// a sensor and either recorded body.
    #[test]
    fn every_defect_housing_and_sensor_option_is_bitwise_the_scalar_model() {
        assert_every_option_bitwise(BallModel::Inertial, 7);
    }

    /// The same options with massless balls (MODEL.md §5's 2-DOF model).
    #[test]
    fn massless_lanes_are_bitwise_the_scalar_model() {
        assert_every_option_bitwise(BallModel::Massless, 7);
        assert_every_option_bitwise(BallModel::Massless, 16);
    }

    /// More balls than the lone case's small buffers hold (up to
    /// `MAX_BALLS`), either ball model.
    #[test]
    fn more_than_16_balls_are_bitwise_the_scalar_model() {
        assert_every_option_bitwise(BallModel::Inertial, 17);
        assert_every_option_bitwise(BallModel::Inertial, 40);
        assert_every_option_bitwise(BallModel::Massless, 20);
        assert_every_option_bitwise(BallModel::Inertial, crate::MAX_BALLS);
    }

    /// Every defect location, profile and path, the pedestal (with and
    /// without a sensor, either recorded body) and a sensor on a rigid
    /// housing, in lanes of `balls` with `n_balls` balls (small ones and a
    /// narrow arc when many, so that they fit).
    fn assert_every_option_bitwise(balls: BallModel, n_balls: usize) {
        use crate::model::defect::{DefectLocation, DefectPath};
        use crate::model::params::{Housing, Pedestal, RecordedBody, Sensor};
        let mk = |rpm: f64,
                  amp_um: f64,
                  location: DefectLocation,
                  profile: DefectProfile,
                  path: DefectPath| {
            let mut spec = CaseSpec::paper_table1(rpm);
            spec.defect_amplitude_m = amp_um * 1e-6;
            spec.defect_location = location;
            spec.defect_profile = profile;
            spec.defect_path = path;
            spec.balls = balls;
            spec.n_balls = n_balls;
            if n_balls > 7 {
                spec.ball_diameter_m =
                    (0.8 * std::f64::consts::PI * spec.pitch_diameter_m / n_balls as f64).min(4e-3);
                spec.defect_arc_rad = spec
                    .defect_arc_rad
                    .min(0.5 * std::f64::consts::TAU / n_balls as f64);
            }
            spec
        };
        use DefectLocation::{Ball, Inner, Outer};
        use DefectPath::{Ball as Path, Pointwise};
        use DefectProfile::{Dent, Flat, Sine};
        let groups = [
            [
                mk(1200.0, 10.0, Inner, Sine, Path),
                mk(600.0, 20.0, Ball, Flat, Path),
                mk(900.0, 5.0, Outer, Dent, Pointwise),
                mk(300.0, 0.0, Inner, Dent, Pointwise),
            ],
            [
                mk(1500.0, 30.0, Ball, Sine, Pointwise),
                mk(700.0, 8.0, Inner, Flat, Pointwise),
                mk(1100.0, 12.0, Outer, Flat, Path),
                mk(800.0, 3.0, Ball, Dent, Path),
            ],
            // Outer race defects and a healthy lane: the scalar model has no
            // inner-contact depths (the lanes subtract +0).
            [
                mk(1300.0, 10.0, Outer, Sine, Path),
                mk(400.0, 0.0, Outer, Sine, Path),
                mk(2500.0, 25.0, Outer, Dent, Path),
                mk(1000.0, 15.0, Outer, Sine, Pointwise),
            ],
        ];
        let seed = 0x51ed_270b_27b4_a11d ^ ((n_balls as u64) << 8);
        for (g, specs) in groups.iter().enumerate() {
            let params = std::array::from_fn(|l| CaseParams::new(specs[l].clone()).unwrap());
            assert_bitwise(&params, seed ^ g as u64);
        }
        // Pedestal lanes: all with a sensor or none, either body recorded.
        for sensor in [
            None,
            Some(Sensor {
                resonance_hz: 5000.0,
                damping_ratio: 0.05,
            }),
        ] {
            for specs in &groups {
                let params = std::array::from_fn(|l| {
                    let mut s = specs[l].clone();
                    let mut p = Pedestal::model_defaults();
                    p.mass_kg *= 1.0 + l as f64;
                    s.housing = Housing::Pedestal(p);
                    s.signal = RecordedBody::ALL[l % 2];
                    s.sensor = sensor;
                    s.sensor_gain = 1.0 + 0.5 * l as f64;
                    CaseParams::new(s).unwrap()
                });
                assert_bitwise(&params, seed ^ 0x2545_f491_4f6c_dd1d);
            }
        }
        // A rigid housing with a sensor on the inner ring.
        let params = std::array::from_fn(|l| {
            let mut s = groups[1][l].clone();
            s.sensor = Some(Sensor {
                resonance_hz: 3000.0 + 1000.0 * l as f64,
                damping_ratio: 0.1,
            });
            CaseParams::new(s).unwrap()
        });
        assert_bitwise(&params, seed ^ 0x9e37_79b9_7f4a_7c15);
    }

    #[test]
    fn lanes_round_trip_and_shapes_must_match() {
        let params = lane_params();
        let batch = BearingBatch::<LANES>::new(std::array::from_fn(|l| LaneModel::new(&params[l])))
            .unwrap();
        let d = batch.lane_dim();
        let mut y = vec![0.0; batch.dim()];
        let state: Vec<f64> = (0..d).map(|i| i as f64).collect();
        batch.insert_lane(&mut y, 2, &state);
        assert_eq!(y[2], 0.0);
        assert_eq!(y[LANES + 2], 1.0);
        let mut back = vec![0.0; d];
        batch.extract_lane(&y, 2, &mut back);
        assert_eq!(back, state);

        let mut spec = CaseSpec::paper_table1(600.0);
        spec.n_balls = 9;
        let nine = CaseParams::new(spec).unwrap();
        let mixed =
            std::array::from_fn(|l| LaneModel::new(if l == 1 { &nine } else { &params[l] }));
        assert!(BearingBatch::<LANES>::new(mixed).is_none());

        // A pedestal lane cannot share a batch with rigid ones.
        let mut spec = CaseSpec::paper_table1(600.0);
        spec.housing = crate::model::params::Housing::Pedestal(
            crate::model::params::Pedestal::model_defaults(),
        );
        let pedestal = CaseParams::new(spec).unwrap();
        let mixed =
            std::array::from_fn(|l| LaneModel::new(if l == 3 { &pedestal } else { &params[l] }));
        assert!(BearingBatch::<LANES>::new(mixed).is_none());

        // Nor a massless lane with inertial ones.
        let mut spec = CaseSpec::paper_table1(600.0);
        spec.balls = BallModel::Massless;
        let massless = CaseParams::new(spec).unwrap();
        let mixed =
            std::array::from_fn(|l| LaneModel::new(if l == 0 { &massless } else { &params[l] }));
        assert!(BearingBatch::<LANES>::new(mixed).is_none());
        let alike = std::array::from_fn(|_| LaneModel::new(&massless));
        assert_eq!(BearingBatch::<LANES>::new(alike).unwrap().lane_dim(), 4);

        // More balls than a lone case's small buffers (16), inertial and
        // massless: the state has the ball count's layout.
        let mut spec = CaseSpec::paper_table1(600.0);
        spec.n_balls = 17;
        spec.ball_diameter_m = 4e-3;
        spec.defect_arc_rad = 10f64.to_radians();
        let many = CaseParams::new(spec.clone()).unwrap();
        let batch = BearingBatch::<LANES>::new(std::array::from_fn(|_| LaneModel::new(&many)));
        assert_eq!(batch.unwrap().lane_dim(), 4 + 2 * 17);
        spec.balls = BallModel::Massless;
        let many_massless = CaseParams::new(spec).unwrap();
        let mixed =
            std::array::from_fn(|l| LaneModel::new(if l == 2 { &many_massless } else { &many }));
        assert!(BearingBatch::<LANES>::new(mixed).is_none());
        let batch =
            BearingBatch::<LANES>::new(std::array::from_fn(|_| LaneModel::new(&many_massless)));
        assert_eq!(batch.unwrap().lane_dim(), 4);
    }
}
