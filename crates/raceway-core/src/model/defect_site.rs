//! Where a case's defect is and what each contact of the ball that meets
//! it sees (MODEL.md §4): the rate that moves it past the balls, and the
//! outer and inner contacts' depths (raw profile or ball-centre path).

use crate::model::defect::DefectLocation;
use crate::model::defect_path::ContactDepth;
use crate::model::params::CaseParams;

/// Where the defect is and what each contact sees of it (MODEL.md §4),
/// fixed for a case.
#[derive(Clone, Debug)]
pub(crate) struct DefectSite {
    pub(crate) location: DefectLocation,
    /// The rate of the angle that moves the defect past the balls, rad/s:
    /// ω_c (outer), ω_c − ω_s (inner), ω_b = 2π BSF (ball, the spin of
    /// ball 1 relative to the cage).
    pub(crate) rate_rad_s: f64,
    /// θ_d, rad: for a ball defect ψ(t) = θ_d + ω_b t.
    pub(crate) phase_rad: f64,
    /// The outer contact's depth, when the defect is on it.
    pub(crate) outer: Option<ContactDepth>,
    /// The inner contact's depth, when the defect is on it.
    pub(crate) inner: Option<ContactDepth>,
}

/// The ball that meets the defect and the depth each of its contacts sees.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct DefectHit {
    pub(crate) ball: usize,
    pub(crate) outer_m: f64,
    pub(crate) inner_m: f64,
}

impl DefectSite {
    pub(crate) fn new(params: &CaseParams) -> DefectSite {
        let s = params.spec();
        let k = params.ball_kinematics();
        let (outer, inner) = params.contact_depths();
        DefectSite {
            location: s.defect_location,
            rate_rad_s: match s.defect_location {
                DefectLocation::Outer => k.cage_speed_rad_s,
                DefectLocation::Inner => k.cage_speed_rad_s - k.shaft_speed_rad_s,
                DefectLocation::Ball => std::f64::consts::TAU * k.bsf_hz,
            },
            phase_rad: s.defect_center_rad,
            outer,
            inner,
        }
    }

    /// True for a healthy bearing (R_a = 0): no contact sees anything.
    #[inline(always)]
    pub(crate) fn is_healthy(&self) -> bool {
        self.outer.is_none() && self.inner.is_none()
    }

    /// True when the defect can touch the inner contact.
    #[inline(always)]
    pub(crate) fn has_inner(&self) -> bool {
        self.inner.is_some()
    }

    /// A defect on ball 1 (index 0): ψ = θ_d + ω_b t is the angle of its
    /// centre from the point facing the outer race; the outer contact sees
    /// it at α = ψ, the inner contact, half a turn later, at α = ψ − π.
    #[inline(always)]
    pub(crate) fn ball_defect_depths(&self, t_s: f64) -> DefectHit {
        let psi = self.phase_rad + self.rate_rad_s * t_s;
        let depth =
            |c: &Option<ContactDepth>, alpha: f64| c.as_ref().map_or(0.0, |c| c.depth_at(alpha));
        DefectHit {
            ball: 0,
            outer_m: depth(&self.outer, psi),
            inner_m: depth(&self.inner, psi - std::f64::consts::PI),
        }
    }
}
