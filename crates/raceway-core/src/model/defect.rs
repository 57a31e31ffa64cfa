//! The distributed outer-race defect (MODEL.md §4): its profile names and
//! the profile w(θ). A leaf: imports nothing of the model.

use std::f64::consts::{PI, TAU};

/// Shape of the material removed from the outer raceway (MODEL.md §4).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum DefectProfile {
    /// w(θ) = R_a sin(2π n_w φ / θ_arc) inside the arc (the paper's profile).
    Sine,
    /// A flat-bottomed spall: w = R_a inside the arc.
    Flat,
}

impl DefectProfile {
    /// Every profile, in documentation order.
    pub const ALL: [DefectProfile; 2] = [DefectProfile::Sine, DefectProfile::Flat];

    /// The profile spelled `name` (as in [`DefectProfile::as_str`]).
    pub fn from_name(name: &str) -> Option<DefectProfile> {
        DefectProfile::ALL.into_iter().find(|p| p.as_str() == name)
    }

    /// The spelling used in sweep files and output columns.
    pub const fn as_str(self) -> &'static str {
        match self {
            DefectProfile::Sine => "sine",
            DefectProfile::Flat => "flat",
        }
    }
}

/// The removed-material profile w(θ) of the outer raceway, m.
///
/// With φ = (θ − θ_d + θ_arc/2) mod 2π: `sine` gives
/// w = R_a sin(2π n_w φ / θ_arc) for φ < θ_arc, `flat` gives w = R_a; both
/// are 0 outside the arc. Positive w is material removed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Defect {
    pub(crate) profile: DefectProfile,
    pub(crate) amplitude_m: f64,
    pub(crate) arc_rad: f64,
    /// 2π n_w / θ_arc, rad⁻¹ (sine profile).
    pub(crate) wavenumber_per_rad: f64,
}

impl Defect {
    /// A defect of `profile` with amplitude R_a (`amplitude_m`), arc
    /// `arc_rad` (0 < θ_arc ≤ 2π/3 in practice) and `waves` n_w.
    pub fn new(profile: DefectProfile, amplitude_m: f64, arc_rad: f64, waves: f64) -> Defect {
        Defect {
            profile,
            amplitude_m,
            arc_rad,
            wavenumber_per_rad: 2.0 * PI * waves / arc_rad,
        }
    }

    /// True for a healthy raceway (R_a = 0).
    pub fn is_healthy(&self) -> bool {
        self.amplitude_m == 0.0
    }

    /// w at an angle α from the defect centre (any representative; it is
    /// wrapped here), m: α is wrapped to (−π, π], φ = α + θ_arc/2, and the
    /// sine is the fast kernel of the hot loop.
    #[inline]
    pub fn depth_at(&self, alpha_rad: f64) -> f64 {
        let a = alpha_rad - TAU * crate::trig::round_small(alpha_rad / TAU);
        let phi = a + 0.5 * self.arc_rad;
        if !(0.0..self.arc_rad).contains(&phi) {
            return 0.0;
        }
        match self.profile {
            DefectProfile::Sine => {
                self.amplitude_m * crate::trig::sin_cos(self.wavenumber_per_rad * phi).0
            }
            DefectProfile::Flat => self.amplitude_m,
        }
    }

    /// w at angle `theta_rad` for a defect centred at `center_rad`, m. The
    /// literal formula of MODEL.md §4, for tests and plots.
    pub fn depth_at_angle(&self, theta_rad: f64, center_rad: f64) -> f64 {
        let phi = (theta_rad - center_rad + 0.5 * self.arc_rad).rem_euclid(2.0 * PI);
        if phi >= self.arc_rad {
            return 0.0;
        }
        match self.profile {
            DefectProfile::Sine => self.amplitude_m * (self.wavenumber_per_rad * phi).sin(),
            DefectProfile::Flat => self.amplitude_m,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fast_path_matches_the_literal_formula() {
        for profile in [DefectProfile::Sine, DefectProfile::Flat] {
            let d = Defect::new(profile, 10e-6, 15f64.to_radians(), 8.0);
            let center = 90f64.to_radians();
            for i in 0..20_000 {
                let theta = -7.0 + 14.0 * i as f64 / 20_000.0;
                let alpha = theta - center;
                let fast = d.depth_at(alpha + 6.0 * TAU);
                let slow = d.depth_at_angle(theta, center);
                assert!(
                    (fast - slow).abs() < 1e-15,
                    "{profile:?} θ={theta}: {fast} vs {slow}"
                );
            }
        }
    }

    #[test]
    fn sine_profile_shape() {
        let arc = 15f64.to_radians();
        let d = Defect::new(DefectProfile::Sine, 10e-6, arc, 8.0);
        // A quarter wave into the arc the depth is R_a.
        let quarter = arc / 32.0;
        let a = -0.5 * arc + quarter;
        assert!((d.depth_at(a) - 10e-6).abs() < 1e-12);
        // Just outside the arc it is zero.
        let out = 0.5 * arc + 1e-6;
        assert_eq!(d.depth_at(out), 0.0);
    }
}
