//! The defect (MODEL.md §4): where it is ([`DefectLocation`]), its shape
//! ([`DefectProfile`], the profile w(φ) of [`Defect`]), and what a contact
//! sees of it ([`DefectPath`]: the raw profile, or the ball-centre path that
//! [`crate::model::defect_path`] tabulates from it). A leaf: imports nothing
//! of the model.

use std::f64::consts::{PI, TAU};

/// Shape of the material removed (MODEL.md §4). w ≥ 0 is material removed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum DefectProfile {
    /// w = R_a sin(2π n_w φ / θ_arc) inside the arc (the paper's profile):
    /// zero-mean waviness.
    Sine,
    /// w = R_a sin²(π n_w φ / θ_arc): n_w smooth dimples of depth R_a,
    /// material removed only.
    Dent,
    /// A flat-bottomed spall: w = R_a inside the arc.
    Flat,
}

impl DefectProfile {
    /// Every profile, in the order they were added (the default first).
    pub const ALL: [DefectProfile; 3] = [
        DefectProfile::Sine,
        DefectProfile::Flat,
        DefectProfile::Dent,
    ];

    /// The profile spelled `name` (as in [`DefectProfile::as_str`]).
    pub fn from_name(name: &str) -> Option<DefectProfile> {
        DefectProfile::ALL.into_iter().find(|p| p.as_str() == name)
    }

    /// The spelling used in sweep files and output columns.
    pub const fn as_str(self) -> &'static str {
        match self {
            DefectProfile::Sine => "sine",
            DefectProfile::Dent => "dent",
            DefectProfile::Flat => "flat",
        }
    }
}

/// Which surface carries the defect (MODEL.md §4).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum DefectLocation {
    /// Fixed on the outer race; balls pass it at BPFO.
    Outer,
    /// On the inner ring, turning with the shaft; balls meet it at BPFI and
    /// it passes the load zone once a shaft turn (sidebands at ±f_s).
    Inner,
    /// On ball 1, spinning at 2π BSF relative to the cage: it strikes the
    /// outer and the inner race in turn (2 × BSF), modulated at FTF.
    Ball,
}

impl DefectLocation {
    /// Every location, default first.
    pub const ALL: [DefectLocation; 3] = [
        DefectLocation::Outer,
        DefectLocation::Inner,
        DefectLocation::Ball,
    ];

    /// The location spelled `name` (as in [`DefectLocation::as_str`]).
    pub fn from_name(name: &str) -> Option<DefectLocation> {
        DefectLocation::ALL.into_iter().find(|p| p.as_str() == name)
    }

    /// The spelling used in sweep files and output columns.
    pub const fn as_str(self) -> &'static str {
        match self {
            DefectLocation::Outer => "outer",
            DefectLocation::Inner => "inner",
            DefectLocation::Ball => "ball",
        }
    }
}

/// What depth a contact sees (MODEL.md §4).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum DefectPath {
    /// The rolling ball's centre path: the lower envelope of the profile
    /// under the ball's relative curvature (the default).
    Ball,
    /// The paper's literal w(θ_j).
    Pointwise,
}

impl DefectPath {
    /// Every path, default first.
    pub const ALL: [DefectPath; 2] = [DefectPath::Ball, DefectPath::Pointwise];

    /// The path spelled `name` (as in [`DefectPath::as_str`]).
    pub fn from_name(name: &str) -> Option<DefectPath> {
        DefectPath::ALL.into_iter().find(|p| p.as_str() == name)
    }

    /// The spelling used in sweep files and output columns.
    pub const fn as_str(self) -> &'static str {
        match self {
            DefectPath::Ball => "ball",
            DefectPath::Pointwise => "pointwise",
        }
    }
}

/// The removed-material profile w(φ), m, with φ the angle from the
/// defect's leading edge about the centre of the body that carries it.
///
/// For 0 ≤ φ < θ_arc: `sine` gives w = R_a sin(2π n_w φ / θ_arc), `dent`
/// w = R_a sin²(π n_w φ / θ_arc), `flat` w = R_a; w = 0 outside the arc.
/// Positive w is material removed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Defect {
    pub(crate) profile: DefectProfile,
    pub(crate) amplitude_m: f64,
    pub(crate) arc_rad: f64,
    /// 2π n_w / θ_arc, rad⁻¹ (sine), or π n_w / θ_arc (dent): the argument
    /// of the profile's sine is this times φ.
    pub(crate) wavenumber_per_rad: f64,
}

impl Defect {
    /// A defect of `profile` with amplitude R_a (`amplitude_m`), arc
    /// `arc_rad` (0 < θ_arc ≤ 2π/3 in practice) and `waves` n_w.
    pub(crate) fn new(
        profile: DefectProfile,
        amplitude_m: f64,
        arc_rad: f64,
        waves: f64,
    ) -> Defect {
        let wavenumber_per_rad = match profile {
            DefectProfile::Dent => PI * waves / arc_rad,
            DefectProfile::Sine | DefectProfile::Flat => 2.0 * PI * waves / arc_rad,
        };
        Defect {
            profile,
            amplitude_m,
            arc_rad,
            wavenumber_per_rad,
        }
    }

    /// True for a healthy surface (R_a = 0).
    pub(crate) fn is_healthy(&self) -> bool {
        self.amplitude_m == 0.0
    }

    /// The profile's period in φ, rad: 2π/k (`sine`), π/k (`dent`, a
    /// sine squared), the arc (`flat`).
    pub(crate) fn period_rad(&self) -> f64 {
        match self.profile {
            DefectProfile::Sine => TAU / self.wavenumber_per_rad,
            DefectProfile::Dent => PI / self.wavenumber_per_rad,
            DefectProfile::Flat => self.arc_rad,
        }
    }

    /// The lowest w over the arc, m (negative where material stands proud):
    /// −R_a for a sine of at least ¾ wave, R_a min(0, sin 2π n_w) for fewer,
    /// 0 for `dent` and `flat`.
    pub(crate) fn min_depth_m(&self) -> f64 {
        match self.profile {
            DefectProfile::Sine => {
                let waves = self.wavenumber_per_rad * self.arc_rad / (2.0 * PI);
                if waves >= 0.75 {
                    -self.amplitude_m
                } else {
                    self.amplitude_m * (2.0 * PI * waves).sin().min(0.0)
                }
            }
            DefectProfile::Dent | DefectProfile::Flat => 0.0,
        }
    }

    /// The profile's formula at φ inside the arc (0 ≤ φ < θ_arc), m, with
    /// the fast sine of the hot loop.
    #[inline(always)]
    pub(crate) fn in_arc(&self, phi_rad: f64) -> f64 {
        match self.profile {
            DefectProfile::Sine => {
                self.amplitude_m * crate::trig::sin_cos(self.wavenumber_per_rad * phi_rad).0
            }
            DefectProfile::Dent => {
                let s = crate::trig::sin_cos(self.wavenumber_per_rad * phi_rad).0;
                self.amplitude_m * (s * s)
            }
            DefectProfile::Flat => self.amplitude_m,
        }
    }

    /// w at an angle α from the defect centre (any representative; it is
    /// wrapped here), m: α is wrapped to (−π, π], φ = α + θ_arc/2, and the
    /// sine is the fast kernel of the hot loop.
    #[inline]
    pub(crate) fn depth_at(&self, alpha_rad: f64) -> f64 {
        let a = alpha_rad - TAU * crate::trig::round_small(alpha_rad / TAU);
        let phi = a + 0.5 * self.arc_rad;
        if !(0.0..self.arc_rad).contains(&phi) {
            return 0.0;
        }
        self.in_arc(phi)
    }

    /// w at φ from the leading edge (any real φ; 0 outside [0, θ_arc)), m,
    /// with libm's sine: the literal formula, for tables, tests and plots.
    pub(crate) fn depth_at_phi(&self, phi_rad: f64) -> f64 {
        if !(0.0..self.arc_rad).contains(&phi_rad) {
            return 0.0;
        }
        self.formula_at(phi_rad)
    }

    /// The profile's formula at any φ, ignoring the arc's bounds (so at
    /// φ = θ_arc it is the limit from inside), m, with libm's sine.
    pub(crate) fn formula_at(&self, phi_rad: f64) -> f64 {
        match self.profile {
            DefectProfile::Sine => self.amplitude_m * (self.wavenumber_per_rad * phi_rad).sin(),
            DefectProfile::Dent => {
                self.amplitude_m * (self.wavenumber_per_rad * phi_rad).sin().powi(2)
            }
            DefectProfile::Flat => self.amplitude_m,
        }
    }

    /// w at angle `theta_rad` for a defect centred at `center_rad`, m. The
    /// literal formula of MODEL.md §4, for the tests.
    #[cfg(test)]
    pub(crate) fn depth_at_angle(&self, theta_rad: f64, center_rad: f64) -> f64 {
        let phi = (theta_rad - center_rad + 0.5 * self.arc_rad).rem_euclid(2.0 * PI);
        self.depth_at_phi(phi)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fast_path_matches_the_literal_formula() {
        for profile in DefectProfile::ALL {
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

    /// MODEL.md §4: `dent` removes material only, n_w dimples of depth R_a.
    #[test]
    fn dent_removes_material_only_with_its_dimples_at_r_a() {
        let arc = 15f64.to_radians();
        let d = Defect::new(DefectProfile::Dent, 10e-6, arc, 8.0);
        let mut deepest = 0.0f64;
        for i in 0..100_000 {
            let phi = -0.1 * arc + 1.2 * arc * i as f64 / 100_000.0;
            let w = d.depth_at_phi(phi);
            assert!(w >= 0.0, "φ = {phi}: w = {w}");
            deepest = deepest.max(w);
        }
        assert!((deepest - 10e-6).abs() < 1e-12, "{deepest}");
        // The first dimple's bottom is half a wave (θ_arc/16) in.
        assert!((d.depth_at_phi(arc / 16.0) - 10e-6).abs() < 1e-15);
        // The dimples meet at the surface.
        assert!(d.depth_at_phi(arc / 8.0).abs() < 1e-18);
    }

    #[test]
    fn lowest_depth_matches_a_scan() {
        for profile in DefectProfile::ALL {
            for waves in [0.3, 0.6, 0.7, 0.8, 1.0, 2.5, 8.0] {
                let d = Defect::new(profile, 7e-6, 0.2, waves);
                let scanned = (0..=100_000)
                    .map(|i| d.formula_at(0.2 * i as f64 / 100_000.0))
                    .fold(0.0f64, f64::min);
                assert!(
                    (d.min_depth_m() - scanned).abs() < 1e-14,
                    "{profile:?} {waves}"
                );
            }
        }
    }

    #[test]
    fn names_round_trip() {
        for p in DefectProfile::ALL {
            assert_eq!(DefectProfile::from_name(p.as_str()), Some(p));
        }
        for l in DefectLocation::ALL {
            assert_eq!(DefectLocation::from_name(l.as_str()), Some(l));
        }
        for p in DefectPath::ALL {
            assert_eq!(DefectPath::from_name(p.as_str()), Some(p));
        }
    }
}
