//! Case parameters (MODEL.md §1): the raw [`CaseSpec`] a caller proposes and
//! the validated [`CaseParams`] the solver runs.
//!
//! Everything is SI, with the unit in the field name. The paper's Table 1 is
//! [`CaseSpec::paper_table1`]; there is deliberately no `Default`, so that no
//! physics hides behind `..Default::default()`.

use std::f64::consts::PI;

use crate::error::{ParamError, Requirement};
use crate::model::defect::{Defect, DefectLocation, DefectPath, DefectProfile};
use crate::model::defect_path::{
    ContactDepth, PATH_TABLE_POINTS_PER_SPALL, PATH_TABLE_POINTS_PER_WAVE, PATH_TABLE_STEP_M,
    PathTable,
};
use crate::model::hertz::HertzConstants;
use crate::model::kinematics::Kinematics;

/// Largest ball count (the parameters are validated against it).
pub const MAX_BALLS: usize = 64;

/// How the balls enter the equations of motion (MODEL.md §5).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum BallModel {
    /// Each ball has mass and a radial degree of freedom: 2 + n_b DOF.
    Inertial,
    /// Massless balls, series Hertz stiffness: the classic 2-DOF model.
    Massless,
}

impl BallModel {
    /// Every ball model, default first.
    pub const ALL: [BallModel; 2] = [BallModel::Inertial, BallModel::Massless];

    /// The model spelled `name` (as in [`BallModel::as_str`]).
    pub fn from_name(name: &str) -> Option<BallModel> {
        BallModel::ALL.into_iter().find(|b| b.as_str() == name)
    }

    /// The spelling used in sweep files and output columns.
    pub const fn as_str(self) -> &'static str {
        match self {
            BallModel::Inertial => "inertial",
            BallModel::Massless => "massless",
        }
    }
}

/// A housing of mass m_h on an isotropic mount (k_h, c_h), moving in x and
/// y (MODEL.md §9).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pedestal {
    /// m_h, kg.
    pub mass_kg: f64,
    /// k_h, N/m.
    pub stiffness_n_per_m: f64,
    /// c_h, N·s/m.
    pub damping_ns_per_m: f64,
}

impl Pedestal {
    /// MODEL.md §9's defaults: 12.6 kg on 1.51e7 N/m and 2211 N·s/m, a
    /// pedestal near 175 Hz with 8 % damping (Sawalhi and Randall's 2008
    /// model as reproduced by Mishra et al., JSV 2017).
    pub const fn model_defaults() -> Pedestal {
        Pedestal {
            mass_kg: 12.6,
            stiffness_n_per_m: 1.51e7,
            damping_ns_per_m: 2211.0,
        }
    }
}

/// What holds the outer ring (MODEL.md §9).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Housing {
    /// Rigid and fixed: §5 as written.
    Rigid,
    /// A moving housing on a mount: four more states.
    Pedestal(Pedestal),
}

impl Housing {
    /// The spelling used in sweep files and output columns.
    pub const fn as_str(&self) -> &'static str {
        match self {
            Housing::Rigid => "rigid",
            Housing::Pedestal(_) => "pedestal",
        }
    }
}

/// The body whose acceleration is recorded (MODEL.md §6, §9).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum RecordedBody {
    /// The inner ring (the default).
    InnerRing,
    /// The housing (a pedestal only).
    Housing,
}

impl RecordedBody {
    /// Every body, default first.
    pub const ALL: [RecordedBody; 2] = [RecordedBody::InnerRing, RecordedBody::Housing];

    /// The body spelled `name` (as in [`RecordedBody::as_str`]).
    pub fn from_name(name: &str) -> Option<RecordedBody> {
        RecordedBody::ALL.into_iter().find(|b| b.as_str() == name)
    }

    /// The spelling used in sweep files and output columns.
    pub const fn as_str(self) -> &'static str {
        match self {
            RecordedBody::InnerRing => "inner_ring",
            RecordedBody::Housing => "housing",
        }
    }
}

/// An accelerometer with its own resonance, mounted on the recorded body
/// without loading it (MODEL.md §9): z̈ = −ω_r² (z − y_b) − 2 ζ_r ω_r (ż − ẏ_b).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sensor {
    /// f_r = ω_r / 2π, Hz.
    pub resonance_hz: f64,
    /// ζ_r.
    pub damping_ratio: f64,
}

/// The parameters of one case, as proposed (not yet validated). SI units.
///
/// Built from [`CaseSpec::paper_table1`] (MODEL.md §1's values) and changed
/// field by field; it is `#[non_exhaustive]`, so that a field the model
/// gains later keeps its MODEL.md default in every caller's specs until the
/// caller sets it. [`CaseParams::new`] validates it.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub struct CaseSpec {
    /// Number of balls n_b.
    pub n_balls: usize,
    /// Ball diameter d_b, m.
    pub ball_diameter_m: f64,
    /// Pitch diameter D_p, m.
    pub pitch_diameter_m: f64,
    /// Contact angle α, rad.
    pub contact_angle_rad: f64,
    /// Mass of one ball m_b, kg.
    pub ball_mass_kg: f64,
    /// Moving mass of the inner ring m_s, kg (paper eq. 20; a fixed default,
    /// not re-derived from m_b).
    pub shaft_mass_kg: f64,
    /// Rotor mass M carrying the unbalance, kg (enters only F_u = M e ω_s²).
    pub rotor_mass_kg: f64,
    /// Radial load W along +y, N.
    pub load_n: f64,
    /// Inner groove curvature ratio f_i = r_i / d_b (> 0.5).
    pub groove_curvature_inner: f64,
    /// Outer groove curvature ratio f_o = r_o / d_b (> 0.5).
    pub groove_curvature_outer: f64,
    /// Young's modulus E, Pa.
    pub youngs_modulus_pa: f64,
    /// Poisson ratio ν.
    pub poisson_ratio: f64,
    /// Radial internal clearance G_r (total diametral play), m.
    pub radial_clearance_m: f64,
    /// Inner-ring damping c_s, N·s/m.
    pub inner_damping_ns_per_m: f64,
    /// Ball radial damping c_b, N·s/m.
    pub ball_damping_ns_per_m: f64,
    /// Unbalance eccentricity e, m.
    pub unbalance_eccentricity_m: f64,
    /// Shaft speed N, rpm.
    pub speed_rpm: f64,
    /// Defect amplitude R_a, m (0 = healthy bearing).
    pub defect_amplitude_m: f64,
    /// Angular extent of the defect θ_arc, rad.
    pub defect_arc_rad: f64,
    /// Number of sine waves n_w in the arc.
    pub defect_waves: f64,
    /// Angle of the defect centre θ_d from +x towards +y, rad.
    pub defect_center_rad: f64,
    /// Defect shape.
    pub defect_profile: DefectProfile,
    /// Which surface carries the defect.
    pub defect_location: DefectLocation,
    /// What depth a contact sees: the ball-centre path or the raw profile.
    pub defect_path: DefectPath,
    /// Ball model.
    pub balls: BallModel,
    /// What holds the outer ring.
    pub housing: Housing,
    /// The body whose acceleration is the signal.
    pub signal: RecordedBody,
    /// A mounted accelerometer's resonance, if modelled.
    pub sensor: Option<Sensor>,
    /// A factor on the recorded signal (a transducer's sensitivity).
    pub sensor_gain: f64,
    /// s, %: the cage turns at ω_c′ = ω_c (1 − s/100) (MODEL.md §11); in
    /// [0, 10).
    pub cage_slip_percent: f64,
    /// σ, % of the ball spacing 2π/n_b: each ball's angle wanders by a
    /// piecewise-linear offset with knots once a cage turn (MODEL.md §11);
    /// in [0, 10].
    pub ball_jitter_percent: f64,
    /// σ_n, in the recorded signal's units (m/s² times `sensor_gain`): white
    /// Gaussian noise added to each recorded sample (MODEL.md §11); ≥ 0.
    pub noise_rms_ms2: f64,
    /// The seed of the case's random numbers (jitter and noise): they are a
    /// function of it alone (MODEL.md §11).
    pub signal_seed: u64,
}

impl CaseSpec {
    /// MODEL.md §1 (the paper's Table 1 and the contract's completions) at
    /// `speed_rpm`.
    pub fn paper_table1(speed_rpm: f64) -> CaseSpec {
        CaseSpec {
            n_balls: 7,
            ball_diameter_m: 17.463e-3,
            pitch_diameter_m: 57.5e-3,
            contact_angle_rad: 0.0,
            ball_mass_kg: 0.0293,
            shaft_mass_kg: 0.2093,
            rotor_mass_kg: 3.0,
            load_n: 1000.0,
            groove_curvature_inner: 0.52,
            groove_curvature_outer: 0.52,
            youngs_modulus_pa: 208e9,
            poisson_ratio: 0.3,
            radial_clearance_m: 12e-6,
            inner_damping_ns_per_m: 200.0,
            ball_damping_ns_per_m: 50.0,
            unbalance_eccentricity_m: 10e-6,
            speed_rpm,
            defect_amplitude_m: 10e-6,
            defect_arc_rad: 15f64.to_radians(),
            defect_waves: 8.0,
            defect_center_rad: 90f64.to_radians(),
            defect_profile: DefectProfile::Sine,
            defect_location: DefectLocation::Outer,
            defect_path: DefectPath::Ball,
            balls: BallModel::Inertial,
            housing: Housing::Rigid,
            signal: RecordedBody::InnerRing,
            sensor: None,
            sensor_gain: 1.0,
            cage_slip_percent: 0.0,
            ball_jitter_percent: 0.0,
            noise_rms_ms2: 0.0,
            signal_seed: 0,
        }
    }
}

/// Validated case parameters with the derived constants the model needs.
#[derive(Clone, Debug, PartialEq)]
pub struct CaseParams {
    spec: CaseSpec,
    hertz: HertzConstants,
    kinematics: Kinematics,
    /// What the balls follow: `kinematics` with the cage slip (MODEL.md §11).
    ball_kinematics: Kinematics,
    /// Factor on the ball-centre path tables' grid step (1 by default;
    /// convergence checks halve it).
    path_table_step_scale: f64,
}

/// A Hertzian contact of a ball: with the outer race or the inner ring.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Contact {
    /// The ball on the outer race.
    Outer,
    /// The ball on the inner ring.
    Inner,
}

impl Contact {
    /// "outer" or "inner".
    pub fn as_str(self) -> &'static str {
        match self {
            Contact::Outer => "outer",
            Contact::Inner => "inner",
        }
    }
}

/// How deep a defect is and how deep a contact's ball path sinks into it
/// ([`CaseParams::defect_depths_felt`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DefectDepthFelt {
    /// The contact.
    pub contact: Contact,
    /// The profile's deepest point, m (R_a for a flat spall).
    pub depth_m: f64,
    /// The ball path's deepest point, m (≤ `depth_m`).
    pub felt_m: f64,
}

/// `Ok` when `value` is finite and `ok`; otherwise the error naming
/// `field`, its value and the `requirement` it breaks (with `note`).
fn check(
    field: &'static str,
    value: f64,
    ok: bool,
    requirement: Requirement,
    note: &'static str,
) -> Result<(), ParamError> {
    if !value.is_finite() {
        return Err(ParamError::NotFinite { field, value });
    }
    if ok {
        Ok(())
    } else {
        Err(ParamError::OutOfRange {
            field,
            value,
            requirement,
            note,
        })
    }
}

/// [`check`] of value > 0.
fn positive(field: &'static str, value: f64, note: &'static str) -> Result<(), ParamError> {
    check(field, value, value > 0.0, Requirement::Above(0.0), note)
}

/// [`check`] of value >= 0.
fn non_negative(field: &'static str, value: f64, note: &'static str) -> Result<(), ParamError> {
    check(field, value, value >= 0.0, Requirement::AtLeast(0.0), note)
}

/// §1's geometry: the ball count (3 to [`MAX_BALLS`]), the diameters, that
/// the balls fit on the pitch circle, the contact angle.
fn check_geometry(s: &CaseSpec) -> Result<(), ParamError> {
    if s.n_balls < 3 {
        return Err(ParamError::OutOfRange {
            field: "n_balls",
            value: s.n_balls as f64,
            requirement: Requirement::AtLeast(3.0),
            note: "",
        });
    }
    if s.n_balls > MAX_BALLS {
        return Err(ParamError::OutOfRange {
            field: "n_balls",
            value: s.n_balls as f64,
            requirement: Requirement::AtMost(MAX_BALLS as f64),
            note: "",
        });
    }
    positive("ball_diameter_m", s.ball_diameter_m, "")?;
    check(
        "pitch_diameter_m",
        s.pitch_diameter_m,
        s.pitch_diameter_m > s.ball_diameter_m,
        Requirement::Exceeds {
            other: "ball_diameter_m",
            other_value: s.ball_diameter_m,
        },
        "",
    )?;
    // Balls must fit on the pitch circle: n_b d_b < π D_p.
    check(
        "n_balls",
        s.n_balls as f64,
        (s.n_balls as f64) * s.ball_diameter_m < PI * s.pitch_diameter_m,
        Requirement::BallsFit {
            ball_diameter_m: s.ball_diameter_m,
            pitch_diameter_m: s.pitch_diameter_m,
        },
        "",
    )?;
    check(
        "contact_angle_rad",
        s.contact_angle_rad,
        (0.0..PI / 2.0).contains(&s.contact_angle_rad),
        Requirement::Within {
            low: 0.0,
            high: PI / 2.0,
            low_closed: true,
            high_closed: false,
        },
        "",
    )?;
    Ok(())
}

/// The masses and the load.
fn check_masses_and_load(s: &CaseSpec) -> Result<(), ParamError> {
    positive("ball_mass_kg", s.ball_mass_kg, "")?;
    positive("shaft_mass_kg", s.shaft_mass_kg, "")?;
    positive("rotor_mass_kg", s.rotor_mass_kg, "")?;
    non_negative("load_n", s.load_n, "")?;
    Ok(())
}

/// The contacts: groove curvatures, the material, the clearance and the
/// dampings.
fn check_contacts(s: &CaseSpec) -> Result<(), ParamError> {
    check(
        "groove_curvature_inner",
        s.groove_curvature_inner,
        s.groove_curvature_inner > 0.5,
        Requirement::Above(0.5),
        " (groove radius larger than the ball radius)",
    )?;
    check(
        "groove_curvature_outer",
        s.groove_curvature_outer,
        s.groove_curvature_outer > 0.5,
        Requirement::Above(0.5),
        " (groove radius larger than the ball radius)",
    )?;
    positive("youngs_modulus_pa", s.youngs_modulus_pa, "")?;
    check(
        "poisson_ratio",
        s.poisson_ratio,
        s.poisson_ratio > -1.0 && s.poisson_ratio < 0.5,
        Requirement::Within {
            low: -1.0,
            high: 0.5,
            low_closed: false,
            high_closed: false,
        },
        "",
    )?;
    non_negative("radial_clearance_m", s.radial_clearance_m, "")?;
    non_negative("inner_damping_ns_per_m", s.inner_damping_ns_per_m, "")?;
    non_negative("ball_damping_ns_per_m", s.ball_damping_ns_per_m, "")?;
    Ok(())
}

/// The unbalance and the speed.
fn check_operation(s: &CaseSpec) -> Result<(), ParamError> {
    non_negative("unbalance_eccentricity_m", s.unbalance_eccentricity_m, "")?;
    positive("speed_rpm", s.speed_rpm, "")?;
    Ok(())
}

/// The defect's amplitude, arc (no wider than the ball spacing), waves and
/// centre.
fn check_defect(s: &CaseSpec) -> Result<(), ParamError> {
    non_negative(
        "defect_amplitude_m",
        s.defect_amplitude_m,
        " (0 is a healthy bearing)",
    )?;
    let ball_spacing_rad = ball_spacing_rad(s);
    check(
        "defect_arc_rad",
        s.defect_arc_rad,
        s.defect_arc_rad > 0.0 && s.defect_arc_rad <= ball_spacing_rad,
        Requirement::Within {
            low: 0.0,
            high: ball_spacing_rad,
            low_closed: false,
            high_closed: true,
        },
        " (no wider than the ball spacing, a full turn over n_balls)",
    )?;
    positive("defect_waves", s.defect_waves, "")?;
    if !s.defect_center_rad.is_finite() {
        return Err(ParamError::NotFinite {
            field: "defect_center_rad",
            value: s.defect_center_rad,
        });
    }
    Ok(())
}

/// MODEL.md §9: the pedestal's mount (stiff enough to carry a load), the
/// recorded body (the housing only with a pedestal), the sensor and its
/// gain.
fn check_housing_and_sensor(s: &CaseSpec) -> Result<(), ParamError> {
    if let Housing::Pedestal(h) = &s.housing {
        positive("housing_mass_kg", h.mass_kg, "")?;
        non_negative("housing_stiffness_n_per_m", h.stiffness_n_per_m, "")?;
        non_negative("housing_damping_ns_per_m", h.damping_ns_per_m, "")?;
        if h.stiffness_n_per_m == 0.0 && s.load_n != 0.0 {
            return Err(ParamError::OutOfRange {
                field: "housing_stiffness_n_per_m",
                value: 0.0,
                requirement: Requirement::Above(0.0),
                note: " under a load (the mount carries the load)",
            });
        }
    }
    if s.signal == RecordedBody::Housing && s.housing == Housing::Rigid {
        return Err(ParamError::Conflict {
            field: "signal",
            other: "housing",
            requirement: "signal = \"housing\" needs housing = \"pedestal\" (a rigid \
                          housing does not move)"
                .into(),
        });
    }
    if let Some(sensor) = &s.sensor {
        positive(
            "sensor_resonance_hz",
            sensor.resonance_hz,
            " (leave it out for no sensor resonance)",
        )?;
        positive("sensor_damping_ratio", sensor.damping_ratio, "")?;
    }
    positive("sensor_gain", s.sensor_gain, "")?;
    Ok(())
}

/// MODEL.md §11: the cage slip in [0, 10) %, the ball jitter in [0, 10] %,
/// the noise ≥ 0.
fn check_realism(s: &CaseSpec) -> Result<(), ParamError> {
    check(
        "cage_slip_percent",
        s.cage_slip_percent,
        (0.0..10.0).contains(&s.cage_slip_percent),
        Requirement::Within {
            low: 0.0,
            high: 10.0,
            low_closed: true,
            high_closed: false,
        },
        " (the cage turns at ω_c (1 − s/100); real cages slip 1–2 %)",
    )?;
    check(
        "ball_jitter_percent",
        s.ball_jitter_percent,
        (0.0..=10.0).contains(&s.ball_jitter_percent),
        Requirement::Within {
            low: 0.0,
            high: 10.0,
            low_closed: true,
            high_closed: true,
        },
        " (of the ball spacing)",
    )?;
    non_negative(
        "noise_rms_ms2",
        s.noise_rms_ms2,
        " (0 is a noiseless record)",
    )?;
    Ok(())
}

/// The largest jitter offset, rad: 3 σ_θ = 3 (σ/100)(2π/n_b) (the deviates
/// are clipped to ±3, MODEL.md §11).
pub(crate) fn jitter_margin_rad(s: &CaseSpec) -> f64 {
    3.0 * s.ball_jitter_percent / 100.0 * ball_spacing_rad(s)
}

/// With a race defect at most one ball may be inside the window where the
/// depth differs from 0: the arc, widened by the margins of the ball path's
/// table (`defect_path = "ball"`) and by twice the largest jitter offset
/// (two neighbours may each wander 3 σ_θ towards it, MODEL.md §11), must be
/// no wider than the ball spacing.
fn check_ball_path_window(s: &CaseSpec) -> Result<(), ParamError> {
    if s.defect_location == DefectLocation::Ball {
        return Ok(());
    }
    let spacing_rad = ball_spacing_rad(s);
    let jitter_rad = 2.0 * jitter_margin_rad(s);
    // The window, widened by the jitter, within the spacing.
    let with_jitter = |window_rad: f64| {
        if jitter_rad == 0.0 {
            return Ok(());
        }
        let window_rad = window_rad + jitter_rad;
        check(
            "defect_arc_rad",
            s.defect_arc_rad,
            window_rad <= spacing_rad,
            Requirement::ArcWithJitter {
                window_rad,
                spacing_rad,
            },
            "",
        )
    };
    if s.defect_path != DefectPath::Ball {
        return with_jitter(s.defect_arc_rad);
    }
    let (rho, r_eff) = ball_path_geometry(s, s.defect_location == DefectLocation::Outer);
    let defect = Defect::new(
        s.defect_profile,
        s.defect_amplitude_m,
        s.defect_arc_rad,
        s.defect_waves,
    );
    let window_rad = s.defect_arc_rad
        + 2.0 * (PathTable::margin_rad(&defect, rho, r_eff) + 3.0 * PATH_TABLE_STEP_M / rho);
    check(
        "defect_arc_rad",
        s.defect_arc_rad,
        window_rad <= spacing_rad,
        Requirement::ArcWithPathMargins {
            window_rad,
            spacing_rad,
        },
        "",
    )?;
    with_jitter(window_rad)
}

/// The ball spacing 2π/n_b, rad.
fn ball_spacing_rad(s: &CaseSpec) -> f64 {
    2.0 * PI / s.n_balls as f64
}

impl CaseParams {
    /// Validates `spec` and derives the Hertz constants and kinematics.
    ///
    /// # Errors
    ///
    /// The first field out of its range, in the order of MODEL.md §1 then
    /// §4 and §9: the [`ParamError`] names the field (as spelled in
    /// [`CaseSpec`]) and the bound, in SI units.
    pub fn new(spec: CaseSpec) -> Result<CaseParams, ParamError> {
        let s = &spec;
        check_geometry(s)?;
        check_masses_and_load(s)?;
        check_contacts(s)?;
        check_operation(s)?;
        check_defect(s)?;
        check_housing_and_sensor(s)?;
        check_realism(s)?;
        check_ball_path_window(s)?;
        let hertz = HertzConstants::from_geometry(
            s.ball_diameter_m,
            s.pitch_diameter_m,
            s.contact_angle_rad,
            s.groove_curvature_inner,
            s.groove_curvature_outer,
            s.youngs_modulus_pa,
            s.poisson_ratio,
        );
        let kinematics = Kinematics::new(
            s.n_balls,
            s.ball_diameter_m,
            s.pitch_diameter_m,
            s.contact_angle_rad,
            s.speed_rpm,
        );
        let ball_kinematics = kinematics.slipped(s.n_balls, s.cage_slip_percent);
        Ok(CaseParams {
            spec,
            hertz,
            kinematics,
            ball_kinematics,
            path_table_step_scale: 1.0,
        })
    }

    /// The validated values.
    pub fn spec(&self) -> &CaseSpec {
        &self.spec
    }

    /// Hertz constants derived from the geometry (MODEL.md §3).
    pub fn hertz(&self) -> &HertzConstants {
        &self.hertz
    }

    /// Speeds and characteristic frequencies (MODEL.md §2): the kinematic
    /// values, the feature columns' and where the lines are searched.
    pub fn kinematics(&self) -> &Kinematics {
        &self.kinematics
    }

    /// What the balls follow: [`CaseParams::kinematics`] with the cage slip
    /// (MODEL.md §11; the same values without slip).
    pub fn ball_kinematics(&self) -> &Kinematics {
        &self.ball_kinematics
    }

    /// Centrifugal force on one ball, F_c = m_b (D_p/2) ω_c′², N (ω_c′ the
    /// slipped cage speed, MODEL.md §11).
    pub fn centrifugal_force_n(&self) -> f64 {
        let w = self.ball_kinematics.cage_speed_rad_s;
        self.spec.ball_mass_kg * 0.5 * self.spec.pitch_diameter_m * w * w
    }

    /// The same case with ball-centre path tables on a grid `scale` times
    /// the default step (2 µm of arc, finer where the profile is short; for
    /// convergence checks).
    pub fn with_path_table_step_scale(mut self, scale: f64) -> CaseParams {
        self.path_table_step_scale = scale;
        self
    }

    /// The profile w(φ) of the defect (MODEL.md §4).
    pub(crate) fn defect(&self) -> Defect {
        let s = &self.spec;
        Defect::new(
            s.defect_profile,
            s.defect_amplitude_m,
            s.defect_arc_rad,
            s.defect_waves,
        )
    }

    /// What the outer and the inner contact see of the defect (MODEL.md
    /// §4): `None` for a contact the defect is not on, or a healthy bearing;
    /// else the raw profile or its ball-centre path, tabulated here (call
    /// once per case: a table is some thousands of points).
    pub(crate) fn contact_depths(&self) -> (Option<ContactDepth>, Option<ContactDepth>) {
        let s = &self.spec;
        let defect = self.defect();
        if defect.is_healthy() {
            return (None, None);
        }
        let depth = |outer_contact: bool| match s.defect_path {
            DefectPath::Pointwise => ContactDepth::Pointwise(defect),
            DefectPath::Ball => {
                let (rho, r_eff) = ball_path_geometry(s, outer_contact);
                let rho = if s.defect_location == DefectLocation::Ball {
                    0.5 * s.ball_diameter_m
                } else {
                    rho
                };
                let step_m = self.path_table_step_scale * path_table_step_m(&defect, rho);
                ContactDepth::Path(PathTable::new(defect, rho, r_eff, step_m))
            }
        };
        match s.defect_location {
            DefectLocation::Outer => (Some(depth(true)), None),
            DefectLocation::Inner => (None, Some(depth(false))),
            DefectLocation::Ball => (Some(depth(true)), Some(depth(false))),
        }
    }

    /// Per contact the defect is on (outer first), how deep it is and how
    /// deep the ball's path goes into it (MODEL.md §4: a flat spall of
    /// width L lets the ball sink min(R_a, L²/(8 r_eff)), r_eff that
    /// contact's); empty for a healthy bearing or `defect_path =
    /// "pointwise"` (the contact sees the profile itself). A depth set
    /// beyond the felt one changes nothing.
    pub fn defect_depths_felt(&self) -> Vec<DefectDepthFelt> {
        let (outer, inner) = self.contact_depths();
        [(Contact::Outer, outer), (Contact::Inner, inner)]
            .into_iter()
            .filter_map(|(contact, depth)| match depth? {
                ContactDepth::Path(table) => {
                    let (depth_m, felt_m) = table.deepest_m();
                    Some(DefectDepthFelt {
                        contact,
                        depth_m,
                        felt_m,
                    })
                }
                ContactDepth::Pointwise(_) => None,
            })
            .collect()
    }

    /// Unbalance force amplitude F_u = M e ω_s², N.
    pub fn unbalance_force_n(&self) -> f64 {
        let w = self.kinematics.shaft_speed_rad_s;
        self.spec.rotor_mass_kg * self.spec.unbalance_eccentricity_m * w * w
    }
}

/// The grid step of a path table over `defect` on a surface of radius
/// `surface_radius_m` (ρ), m of arc length: [`PATH_TABLE_STEP_M`], or finer
/// where the profile is short: min(2 µm, ρ λ / 500) for a wavy profile, λ
/// its period in φ (2π/k for `sine`, π/k for `dent`), and min(2 µm, ρ θ_arc /
/// 1000) for a `flat` spall, whose edges the ball drops off and climbs.
/// Measured (`tests/physics.rs::the_path_table_is_fine_enough`): the paper's
/// waves are 1.2 mm long on the outer race (2 µm) but 0.2 mm on a ball
/// (0.39 µm; at 2 µm a ball defect's envelope lines moved by 2e-4 on halving
/// the step); a 3° spall on the inner ring is 1.0 mm long (1.0 µm; at 2 µm
/// its weaker envelope lines moved by 1.8e-4).
pub(crate) fn path_table_step_m(defect: &Defect, surface_radius_m: f64) -> f64 {
    let points = match defect.profile {
        DefectProfile::Flat => PATH_TABLE_POINTS_PER_SPALL,
        DefectProfile::Sine | DefectProfile::Dent => PATH_TABLE_POINTS_PER_WAVE,
    };
    PATH_TABLE_STEP_M.min(surface_radius_m * defect.period_rad() / points)
}

/// (ρ, r_eff) of MODEL.md §4 for a race defect's ball path: the race's
/// radius R_o = (D_p + d_b)/2 or R_i = (D_p − d_b)/2, and the contact's
/// relative radius in the rolling direction, 1/r_eff = 1/r_b − 1/R_o
/// (outer contact) or 1/r_b + 1/R_i (inner), m.
fn ball_path_geometry(s: &CaseSpec, outer_contact: bool) -> (f64, f64) {
    let ball_radius_m = 0.5 * s.ball_diameter_m;
    if outer_contact {
        let race_m = 0.5 * (s.pitch_diameter_m + s.ball_diameter_m);
        (race_m, 1.0 / (1.0 / ball_radius_m - 1.0 / race_m))
    } else {
        let race_m = 0.5 * (s.pitch_diameter_m - s.ball_diameter_m);
        (race_m, 1.0 / (1.0 / ball_radius_m + 1.0 / race_m))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_defaults_validate() {
        CaseParams::new(CaseSpec::paper_table1(1200.0)).unwrap();
    }

    fn rejects(mutate: impl FnOnce(&mut CaseSpec), field: &str) {
        let mut spec = CaseSpec::paper_table1(600.0);
        mutate(&mut spec);
        let err = CaseParams::new(spec).unwrap_err();
        assert_eq!(err.field(), field, "{err}");
    }

    #[test]
    fn nonsense_is_rejected_naming_the_field() {
        rejects(|s| s.ball_mass_kg = -1.0, "ball_mass_kg");
        rejects(|s| s.shaft_mass_kg = 0.0, "shaft_mass_kg");
        rejects(|s| s.rotor_mass_kg = 0.0, "rotor_mass_kg");
        rejects(|s| s.ball_diameter_m = 0.06, "pitch_diameter_m");
        rejects(|s| s.n_balls = 2, "n_balls");
        rejects(|s| s.n_balls = 20, "n_balls");
        rejects(|s| s.radial_clearance_m = -1e-6, "radial_clearance_m");
        rejects(|s| s.groove_curvature_inner = 0.5, "groove_curvature_inner");
        rejects(|s| s.groove_curvature_outer = 0.4, "groove_curvature_outer");
        rejects(|s| s.defect_arc_rad = 60f64.to_radians(), "defect_arc_rad");
        rejects(|s| s.speed_rpm = 0.0, "speed_rpm");
        rejects(|s| s.load_n = -5.0, "load_n");
        rejects(|s| s.defect_amplitude_m = -1e-6, "defect_amplitude_m");
        rejects(|s| s.poisson_ratio = 0.5, "poisson_ratio");
        rejects(|s| s.youngs_modulus_pa = f64::NAN, "youngs_modulus_pa");
    }

    #[test]
    fn error_message_names_field_and_bound() {
        let mut spec = CaseSpec::paper_table1(600.0);
        spec.ball_mass_kg = -0.01;
        let msg = CaseParams::new(spec).unwrap_err().to_string();
        assert!(msg.contains("ball_mass_kg"), "{msg}");
        assert!(msg.contains("> 0"), "{msg}");
    }

    /// Every location's path table converges: on halving the default step,
    /// the largest change of w_eff over the arc (sampled 40 000 times) is
    /// below 1e-4 of R_a, and for the smooth profiles (`sine`, `dent`) it
    /// falls by at least 2.5 on halving again (4 for the step squared; a
    /// `flat` spall's error is where an edge's parabola meets the bottom
    /// inside a cell, 4e-11 m then 2e-11 m). (MODEL.md §4; the features'
    /// convergence is `tests/physics.rs::the_path_table_is_fine_enough`.)
    #[test]
    fn path_tables_converge_as_the_step_squared() {
        use crate::model::defect::DefectLocation;
        for location in DefectLocation::ALL {
            for profile in DefectProfile::ALL {
                let mut spec = CaseSpec::paper_table1(600.0);
                spec.defect_location = location;
                spec.defect_profile = profile;
                let tables: Vec<ContactDepth> = [1.0, 0.5, 0.25]
                    .iter()
                    .map(|&scale| {
                        let p = CaseParams::new(spec.clone())
                            .unwrap()
                            .with_path_table_step_scale(scale);
                        let (outer, inner) = p.contact_depths();
                        outer.or(inner).unwrap()
                    })
                    .collect();
                let arc = spec.defect_arc_rad;
                let mut change = [0.0f64; 2];
                for k in 0..=40_000 {
                    let alpha = arc * (-0.6 + 1.2 * k as f64 / 40_000.0);
                    let w: Vec<f64> = tables.iter().map(|t| t.depth_at(alpha)).collect();
                    change[0] = change[0].max((w[0] - w[1]).abs());
                    change[1] = change[1].max((w[1] - w[2]).abs());
                }
                let what = format!("{location:?} {profile:?}: {change:?}");
                assert!(change[0] < 1e-4 * spec.defect_amplitude_m, "{what}");
                if profile != DefectProfile::Flat {
                    assert!(change[1] * 2.5 < change[0], "{what}");
                }
            }
        }
    }
}
