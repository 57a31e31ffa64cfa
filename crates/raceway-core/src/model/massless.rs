//! The classic 2-DOF model with massless balls (MODEL.md §5, `balls =
//! "massless"`): δ_j = r_j − G_r/2 − w_i,j − w_o,j, Q_j = K⟨δ_j⟩^{3/2} with
//! the series Hertz constant, the same inner-ring (and housing) equations as
//! the inertial model. Shares [`BearingCommon`] and the per-ball scratch of
//! [`crate::model::bearing`].

use crate::model::bearing::{BallFrame, BearingCommon, ContactObserver, ShapedModel, dispatch};
use crate::model::lanes::pos_pow15;
use crate::model::params::CaseParams;
use crate::solve::ode::OdeSystem;

/// The 2-DOF model with massless balls: δ_j = r_j − G_r/2 − w(θ_j),
/// Q_j = K⟨δ_j⟩^{3/2} with the series constant K.
#[derive(Clone, Debug)]
pub struct MasslessBearing {
    pub(crate) common: BearingCommon,
    pub(crate) series_k: f64,
    pub(crate) half_clearance_m: f64,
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
}

impl ShapedModel for MasslessBearing {
    const BALL_BUFFERS: bool = true;

    fn common(&self) -> &BearingCommon {
        &self.common
    }

    /// f(t, y) into `dy`; with `TRACK_FORCE` also the largest contact force.
    /// δ_j = r_j − G_r/2 − w_i,j − w_o,j; with a pedestal (`HCAP` > 0) r_j
    /// is relative to the housing, which carries Σ Q_j (cos θ_j, sin θ_j).
    #[inline(always)]
    fn evaluate<const TRACK_FORCE: bool, const CAP: usize, const ICAP: usize, const HCAP: usize>(
        &self,
        t_s: f64,
        y: &[f64],
        dy: &mut [f64],
    ) -> f64 {
        let c = &self.common;
        let mut frame = BallFrame::<CAP, ICAP>::new(c.n_balls());
        frame.fill(c, t_s);
        let n = frame.n;
        let h0 = 4;
        let (x, yy) = if HCAP > 0 {
            (y[0] - y[h0], y[1] - y[h0 + 1])
        } else {
            (y[0], y[1])
        };
        let (k, g2) = (self.series_k, self.half_clearance_m);
        let mut q_max = 0.0f64;
        let (cos_t, sin_t, depth) = (&frame.cos_t[..n], &frame.sin_t[..n], &frame.depth[..n]);
        let inner_depth = &frame.inner_depth[..if ICAP > 0 { n } else { 0 }];
        let (fx_j, fy_j) = (&mut frame.fx[..n], &mut frame.fy[..n]);
        for j in 0..n {
            let (ct, st) = (cos_t[j], sin_t[j]);
            let d = x * ct + yy * st - g2;
            let d = if ICAP > 0 { d - inner_depth[j] } else { d };
            let q = k * pos_pow15(d - depth[j]);
            fx_j[j] = q * ct;
            fy_j[j] = q * st;
            if TRACK_FORCE {
                q_max = q_max.max(q);
            }
        }
        if HCAP > 0 {
            let mount = c.housing.as_ref().expect("HCAP > 0 only with a housing");
            let (sx, sy) = frame.finish_ring(c, t_s, y, dy, Some(h0));
            c.finish_housing(mount, h0, sx, sy, y, dy);
            c.finish_sensor(h0 + 4, h0, y, dy);
        } else {
            frame.finish_ring(c, t_s, y, dy, None);
            c.finish_sensor(h0, h0, y, dy);
        }
        q_max
    }
}

impl OdeSystem for MasslessBearing {
    fn dim(&self) -> usize {
        self.common.layout(0).2
    }

    #[inline(always)]
    fn rhs(&self, t_s: f64, y: &[f64], dy: &mut [f64]) {
        dispatch::<Self, false>(self, t_s, y, dy);
    }
}

impl ContactObserver for MasslessBearing {
    #[inline(always)]
    fn rhs_and_max_contact_force_n(&self, t_s: f64, y: &[f64], dy: &mut [f64]) -> f64 {
        dispatch::<Self, true>(self, t_s, y, dy)
    }

    fn max_displacement_m(&self, y: &[f64]) -> f64 {
        self.common.guard_displacement_m(y, &[], 0)
    }

    fn signal_index(&self) -> (usize, usize) {
        self.common.signal_index(0)
    }

    fn sensor_gain(&self) -> f64 {
        self.common.sensor_gain
    }
}
