//! The parameter keys of a sweep file: their names (unit in the name), kinds,
//! units, defaults and conversion to the core's SI types.
//!
//! This table is the single source of truth for the sweep-file keys and the
//! parameter columns of `cases.parquet` (same names, same order). Defaults are
//! not written here: they are read from [`CaseSpec::paper_table1`] and
//! [`SolverConfig::contract_defaults`] (MODEL.md §1 and §6), converted to the
//! sweep-file units. The only defaults that the contract does not give are
//! `rtol` (raceway's choice, [`DEFAULT_RTOL`]) and `speed_rpm` (none: every
//! sweep must set it).

use raceway_core::{
    BallModel, CaseSpec, DefectLocation, DefectPath, DefectProfile, Housing, Method, Pedestal,
    RecordedBody, Sensor, SolverConfig,
};

/// Relative tolerance of `method = "adaptive"` when `rtol` is not given.
/// MODEL.md gives no default; 1e-8 keeps the features of periodic cases
/// within about 1e-5 of RK4 at 1 µs (BENCHMARKS.md, work-precision).
pub const DEFAULT_RTOL: f64 = 1e-8;

/// ζ_r of a sensor resonance when `sensor_damping_ratio` is not given
/// (MODEL.md §9).
pub const DEFAULT_SENSOR_DAMPING_RATIO: f64 = 0.05;

/// Which table of the sweep file a fixed key belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Section {
    /// `[model]`: the physics of MODEL.md §1.
    Model,
    /// `[solver]`: integration and recording (MODEL.md §6).
    Solver,
}

impl Section {
    /// The table name as written in the file.
    pub fn table(self) -> &'static str {
        match self {
            Section::Model => "[model]",
            Section::Solver => "[solver]",
        }
    }
}

/// The type of a key's value.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// A finite real number.
    Real,
    /// A whole number >= 0.
    Count,
    /// One of a fixed set of words.
    Choice(&'static [&'static str]),
}

/// One parameter key.
#[derive(Clone, Copy, Debug)]
pub struct Key {
    /// Name in the sweep file and the output column.
    pub name: &'static str,
    /// Table it belongs to when fixed.
    pub section: Section,
    /// Value type.
    pub kind: Kind,
    /// Unit of the value in the file and the column ("1" when dimensionless,
    /// "" for words).
    pub unit: &'static str,
    /// Field of [`CaseSpec`] it sets (for mapping the core's errors back), or
    /// "" for solver keys.
    pub spec_field: &'static str,
    /// What the key is.
    pub doc: &'static str,
    /// The lowest value the solver's validation accepts on its own (file
    /// units), whatever the other keys are; `None`: no lower bound. The
    /// parser checks it too ([`Key::check_range`]).
    pub min: Option<Bound>,
    /// The highest: the solver's, or raceway's sane ceiling for a key the
    /// solver takes any finite value of (`speed_rpm` ≤ 1e5, `load_n` ≤ 1e6,
    /// `defect_center_deg` within ±360, ...: beyond, the equilibrium or
    /// the step fails with no word of the key), checked by the parser.
    pub max: Option<Bound>,
    /// Whether `max` is raceway's ceiling (which the parser checks, the
    /// solver taking any finite value) rather than the solver's bound.
    pub ceiling: bool,
    /// Whether `min` is raceway's floor, likewise (`defect_center_deg`).
    pub floor: bool,
    /// A rule that ties the key to others (checked per case by the solver),
    /// or "".
    pub rule: &'static str,
}

/// One end of a key's range, in the key's unit. Not the parser's own check
/// (the core validates every case's physics, `CaseParams::new` and
/// `SolverConfig::check`), but what those checks reject whatever the other
/// keys are: the schema (`sweep::schema`) and `raceway init` state it, and
/// a test checks that the core rejects every value beyond it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Bound {
    /// The value itself is allowed.
    Inclusive(f64),
    /// The value itself is not.
    Exclusive(f64),
}

impl Key {
    /// Values > x.
    const fn above(mut self, x: f64) -> Key {
        self.min = Some(Bound::Exclusive(x));
        self
    }

    /// Values >= x.
    const fn at_least(mut self, x: f64) -> Key {
        self.min = Some(Bound::Inclusive(x));
        self
    }

    /// Values < x.
    const fn below(mut self, x: f64) -> Key {
        self.max = Some(Bound::Exclusive(x));
        self
    }

    /// Values <= x.
    const fn at_most(mut self, x: f64) -> Key {
        self.max = Some(Bound::Inclusive(x));
        self
    }

    /// Values <= x, raceway's ceiling: the solver takes any finite value,
    /// but beyond x its equilibrium or its step fails with no word of the
    /// key, so the parser refuses it, naming the key, the value and the
    /// range.
    const fn ceiling(mut self, x: f64) -> Key {
        self.max = Some(Bound::Inclusive(x));
        self.ceiling = true;
        self
    }

    /// Values >= x, raceway's floor (see [`Key::ceiling`]).
    const fn floor(mut self, x: f64) -> Key {
        self.min = Some(Bound::Inclusive(x));
        self.floor = true;
        self
    }

    /// A rule that ties the key to others.
    const fn rule(mut self, rule: &'static str) -> Key {
        self.rule = rule;
        self
    }

    /// Whether `x` (file units) is within the key's ceiling and floor (`Key::ceiling`;
    /// the other bounds are the solver's, checked per case with the case
    /// named); else the problem: the key, the value and the range, in the
    /// key's unit.
    pub fn check_range(&self, x: f64) -> Result<(), String> {
        let ok_low = match (self.floor, self.min) {
            (true, Some(Bound::Inclusive(a))) => x >= a,
            _ => true,
        };
        let ok_high = match (self.ceiling, self.max) {
            (true, Some(Bound::Inclusive(b))) => x <= b,
            _ => true,
        };
        if ok_low && ok_high {
            return Ok(());
        }
        Err(self.out_of_range(x))
    }

    /// Whether `x` (file units) is within the key's whole range: its
    /// ceiling and floor and the solver's bounds (what every case would
    /// reject, whatever the other keys are); else the problem, as
    /// [`Key::check_range`] words it.
    pub fn check_whole_range(&self, x: f64) -> Result<(), String> {
        let low = match self.min {
            Some(Bound::Inclusive(a)) => x >= a,
            Some(Bound::Exclusive(a)) => x > a,
            None => true,
        };
        let high = match self.max {
            Some(Bound::Inclusive(b)) => x <= b,
            Some(Bound::Exclusive(b)) => x < b,
            None => true,
        };
        if low && high {
            return Ok(());
        }
        Err(self.out_of_range(x))
    }

    /// "`key` = x is out of range: allowed [a, b] unit".
    fn out_of_range(&self, x: f64) -> String {
        let unit = match self.unit {
            "" | "1" => String::new(),
            u => format!(" {u}"),
        };
        let range = Key { rule: "", ..*self }.range_text();
        format!(
            "`{}` = {} is out of range: allowed {range}{unit}",
            self.name,
            fmt_real(x)
        )
    }

    /// The range as text: "> 0", "[0, 90)", "3..=64", "any", with the
    /// rule after it ("(0, 120]; at most 360/n_balls").
    pub fn range_text(&self) -> String {
        let n = |x: f64| fmt_real(x);
        let range = match (self.kind, self.min, self.max) {
            (Kind::Choice(_), _, _) => String::new(),
            (Kind::Count, Some(Bound::Inclusive(a)), Some(Bound::Inclusive(b))) => {
                format!("{}..={}", n(a), n(b))
            }
            (_, None, None) => "any".into(),
            (_, Some(Bound::Exclusive(a)), None) => format!("> {}", n(a)),
            (_, Some(Bound::Inclusive(a)), None) => format!(">= {}", n(a)),
            (_, None, Some(Bound::Exclusive(b))) => format!("< {}", n(b)),
            (_, None, Some(Bound::Inclusive(b))) => format!("<= {}", n(b)),
            (_, Some(a), Some(b)) => {
                let (open, a) = match a {
                    Bound::Inclusive(a) => ('[', a),
                    Bound::Exclusive(a) => ('(', a),
                };
                let (close, b) = match b {
                    Bound::Inclusive(b) => (']', b),
                    Bound::Exclusive(b) => (')', b),
                };
                format!("{open}{}, {}{close}", n(a), n(b))
            }
        };
        match (range.is_empty(), self.rule.is_empty()) {
            (_, true) => range,
            (true, false) => self.rule.to_string(),
            (false, false) => format!("{range}; {}", self.rule),
        }
    }
}

const PROFILES: &[&str] = &[
    DefectProfile::ALL[0].as_str(),
    DefectProfile::ALL[1].as_str(),
    DefectProfile::ALL[2].as_str(),
];
const LOCATIONS: &[&str] = &[
    DefectLocation::ALL[0].as_str(),
    DefectLocation::ALL[1].as_str(),
    DefectLocation::ALL[2].as_str(),
];
const PATHS: &[&str] = &[DefectPath::ALL[0].as_str(), DefectPath::ALL[1].as_str()];
const HOUSINGS: &[&str] = &[
    Housing::Rigid.as_str(),
    Housing::Pedestal(Pedestal::model_defaults()).as_str(),
];
const SIGNALS: &[&str] = &[RecordedBody::ALL[0].as_str(), RecordedBody::ALL[1].as_str()];

/// The keys that apply only to `housing = "pedestal"`.
pub const HOUSING_KEYS: [&str; 3] = [
    "housing_mass_kg",
    "housing_stiffness_n_per_m",
    "housing_damping_ns_per_m",
];
const BALLS: &[&str] = &[BallModel::ALL[0].as_str(), BallModel::ALL[1].as_str()];
const METHODS: &[&str] = &["rk4", "adaptive"];

const fn key(
    name: &'static str,
    section: Section,
    kind: Kind,
    unit: &'static str,
    spec_field: &'static str,
    doc: &'static str,
) -> Key {
    Key {
        name,
        section,
        kind,
        unit,
        spec_field,
        doc,
        min: None,
        max: None,
        ceiling: false,
        floor: false,
        rule: "",
    }
}

use Kind::{Choice, Count, Real};
use Section::{Model, Solver};

/// Every key, in output-column order.
#[rustfmt::skip]
pub const KEYS: &[Key] = &[
    key("speed_rpm", Model, Real, "rpm", "speed_rpm", "shaft speed N").above(0.0).ceiling(1e5),
    key("load_n", Model, Real, "N", "load_n", "radial load W along +y").at_least(0.0).ceiling(1e6),
    key("defect_amplitude_um", Model, Real, "um", "defect_amplitude_m", "defect amplitude R_a (0 = healthy)").at_least(0.0).ceiling(1e4),
    key("defect_arc_deg", Model, Real, "deg", "defect_arc_rad", "angular extent of the defect").above(0.0).at_most(120.0).rule("at most 360/n_balls, and with defect_path = \"ball\" the arc plus the path's margins within the ball spacing"),
    key("defect_waves", Model, Real, "1", "defect_waves", "number of sine waves in the arc").above(0.0).ceiling(1000.0),
    key("defect_center_deg", Model, Real, "deg", "defect_center_rad", "defect centre angle from +x towards +y").floor(-360.0).ceiling(360.0),
    key("defect_profile", Model, Choice(PROFILES), "", "defect_profile", "defect shape"),
    key("defect_location", Model, Choice(LOCATIONS), "", "defect_location", "surface that carries the defect"),
    key("defect_path", Model, Choice(PATHS), "", "defect_path", "what a contact sees: the ball-centre path or the raw profile"),
    key("radial_clearance_um", Model, Real, "um", "radial_clearance_m", "radial internal clearance G_r (total play)").at_least(0.0).ceiling(1e4),
    key("n_balls", Model, Count, "1", "n_balls", "number of balls").at_least(3.0).at_most(64.0).rule("n_balls × ball_diameter_mm < π × pitch_diameter_mm"),
    key("ball_diameter_mm", Model, Real, "mm", "ball_diameter_m", "ball diameter d_b").above(0.0).ceiling(1e4),
    key("pitch_diameter_mm", Model, Real, "mm", "pitch_diameter_m", "pitch diameter D_p").above(0.0).ceiling(1e4).rule("> ball_diameter_mm"),
    key("contact_angle_deg", Model, Real, "deg", "contact_angle_rad", "contact angle").at_least(0.0).below(90.0),
    key("ball_mass_kg", Model, Real, "kg", "ball_mass_kg", "mass of one ball").above(0.0).ceiling(100.0),
    key("shaft_mass_kg", Model, Real, "kg", "shaft_mass_kg", "moving mass of the inner ring m_s").above(0.0).ceiling(1e6),
    key("rotor_mass_kg", Model, Real, "kg", "rotor_mass_kg", "rotor mass carrying the unbalance").above(0.0).ceiling(1e6),
    key("unbalance_eccentricity_um", Model, Real, "um", "unbalance_eccentricity_m", "unbalance eccentricity e").at_least(0.0).ceiling(1e6),
    key("inner_damping_ns_per_m", Model, Real, "N*s/m", "inner_damping_ns_per_m", "inner-ring damping c_s").at_least(0.0).ceiling(1e9),
    key("ball_damping_ns_per_m", Model, Real, "N*s/m", "ball_damping_ns_per_m", "ball radial damping c_b").at_least(0.0).ceiling(1e9),
    key("groove_curvature_inner", Model, Real, "1", "groove_curvature_inner", "inner groove curvature ratio f_i").above(0.5).ceiling(10.0),
    key("groove_curvature_outer", Model, Real, "1", "groove_curvature_outer", "outer groove curvature ratio f_o").above(0.5).ceiling(10.0),
    key("youngs_modulus_gpa", Model, Real, "GPa", "youngs_modulus_pa", "Young's modulus E").above(0.0).ceiling(1e4),
    key("poisson_ratio", Model, Real, "1", "poisson_ratio", "Poisson ratio").above(-1.0).below(0.5),
    key("balls", Model, Choice(BALLS), "", "balls", "ball model"),
    key("housing", Model, Choice(HOUSINGS), "", "housing", "what holds the outer ring"),
    key("housing_mass_kg", Model, Real, "kg", "housing_mass_kg", "housing mass m_h (pedestal only)").above(0.0).ceiling(1e6),
    key("housing_stiffness_n_per_m", Model, Real, "N/m", "housing_stiffness_n_per_m", "mount stiffness k_h (pedestal only)").at_least(0.0).ceiling(1e13).rule("> 0 under a load"),
    key("housing_damping_ns_per_m", Model, Real, "N*s/m", "housing_damping_ns_per_m", "mount damping c_h (pedestal only)").at_least(0.0).ceiling(1e9),
    key("signal", Model, Choice(SIGNALS), "", "signal", "body whose acceleration is recorded"),
    key("sensor_resonance_hz", Model, Real, "Hz", "sensor_resonance_hz", "mounted accelerometer's resonance f_r (0 = none)").at_least(0.0).ceiling(1e7),
    key("sensor_damping_ratio", Model, Real, "1", "sensor_damping_ratio", "accelerometer damping ratio (with a resonance)").above(0.0).ceiling(100.0),
    key("sensor_gain", Model, Real, "1", "sensor_gain", "factor on the recorded signal").above(0.0).ceiling(1e12),
    key("cage_slip_percent", Model, Real, "%", "cage_slip_percent", "cage slip s: the cage turns at FTF (1 - s/100)").at_least(0.0).below(10.0),
    key("ball_jitter_percent", Model, Real, "%", "ball_jitter_percent", "ball jitter σ: each ball's place wanders by σ % of the ball spacing (knots once a cage turn)").at_least(0.0).at_most(10.0).rule("with a race defect, the arc plus six deviations within the ball spacing"),
    key("noise_rms_ms2", Model, Real, "m/s^2", "noise_rms_ms2", "white measurement noise σ_n on each recorded sample (after sensor_gain)").at_least(0.0).ceiling(1e9),
    key("signal_seed", Model, Count, "1", "signal_seed", "seed of the case's jitter and noise (an axis of seeds gives replicates)").at_least(0.0).ceiling(9007199254740991.0),
    key("method", Solver, Choice(METHODS), "", "", "integrator"),
    key("step_s", Solver, Real, "s", "", "RK4 step (rk4 only)").above(0.0).rule("dividing 1/(oversample × sample_rate_hz), below the RK4 stability limit"),
    key("rtol", Solver, Real, "1", "", "relative tolerance (adaptive only)").at_least(1e-14).at_most(0.1),
    key("settle_s", Solver, Real, "s", "", "settling time integrated and discarded").at_least(0.0).ceiling(1e10),
    key("record_s", Solver, Real, "s", "", "record length").above(0.0).rule("record_s × sample_rate_hz in 64..=5e7 samples"),
    key("sample_rate_hz", Solver, Real, "Hz", "", "recorded sample rate").above(0.0).ceiling(1e9),
    key("oversample", Solver, Count, "1", "", "internal oversampling factor q").at_least(1.0).at_most(1000.0),
];

/// Index of `name` in [`KEYS`].
pub fn index(name: &str) -> Option<usize> {
    KEYS.iter().position(|k| k.name == name)
}

/// Index of a key that must exist (a programming error otherwise).
fn idx(name: &str) -> usize {
    index(name).unwrap_or_else(|| unreachable!("no key {name}"))
}

/// The value of one key in one case.
#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    /// A real number in the key's unit.
    Real(f64),
    /// A whole number.
    Count(u64),
    /// A word from the key's choices.
    Choice(&'static str),
    /// Not applicable (`step_s` of an adaptive case, `rtol` of an RK4 case)
    /// or not given (`speed_rpm` before validation).
    Absent,
}

impl Value {
    /// As JSON, for `plan --json` and `summary.json`.
    pub fn to_json(&self) -> serde_json::Value {
        match self {
            Value::Real(x) => serde_json::json!(x),
            Value::Count(n) => serde_json::json!(n),
            Value::Choice(s) => serde_json::json!(s),
            Value::Absent => serde_json::Value::Null,
        }
    }
}

impl std::fmt::Display for Value {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Value::Real(x) => write!(f, "{}", fmt_real(*x)),
            Value::Count(n) => write!(f, "{n}"),
            Value::Choice(s) => write!(f, "\"{s}\""),
            Value::Absent => write!(f, "-"),
        }
    }
}

/// Shortest round-trip text of `x`, in exponent form when very small or
/// large ("1e-6", not "0.000001").
pub fn fmt_real(x: f64) -> String {
    let a = x.abs();
    if a != 0.0 && !(1e-3..1e7).contains(&a) {
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}

/// Rounds to 12 significant digits: the decimal value a person wrote, after
/// a unit conversion or a range step added its rounding error.
pub fn tidy(x: f64) -> f64 {
    if x == 0.0 || !x.is_finite() {
        return x;
    }
    format!("{x:.11e}").parse().unwrap_or(x)
}

/// The default of every key, in sweep-file units, from MODEL.md's defaults.
pub fn defaults() -> Vec<Value> {
    // speed_rpm has no default; the placeholder is overwritten below.
    let s = CaseSpec::paper_table1(f64::NAN);
    let c = SolverConfig::contract_defaults();
    let pedestal = Pedestal::model_defaults();
    let step_s = match c.method {
        Method::Rk4 { step_s } => Value::Real(step_s),
        Method::Adaptive { .. } => Value::Absent,
    };
    let method = c.method.name();
    let r = |x: f64| Value::Real(tidy(x));
    KEYS.iter()
        .map(|k| match k.name {
            "speed_rpm" => Value::Absent,
            "load_n" => r(s.load_n),
            "defect_amplitude_um" => r(s.defect_amplitude_m * 1e6),
            "defect_arc_deg" => r(s.defect_arc_rad.to_degrees()),
            "defect_waves" => r(s.defect_waves),
            "defect_center_deg" => r(s.defect_center_rad.to_degrees()),
            "defect_profile" => Value::Choice(s.defect_profile.as_str()),
            "radial_clearance_um" => r(s.radial_clearance_m * 1e6),
            "n_balls" => Value::Count(s.n_balls as u64),
            "ball_diameter_mm" => r(s.ball_diameter_m * 1e3),
            "pitch_diameter_mm" => r(s.pitch_diameter_m * 1e3),
            "contact_angle_deg" => r(s.contact_angle_rad.to_degrees()),
            "ball_mass_kg" => r(s.ball_mass_kg),
            "shaft_mass_kg" => r(s.shaft_mass_kg),
            "rotor_mass_kg" => r(s.rotor_mass_kg),
            "unbalance_eccentricity_um" => r(s.unbalance_eccentricity_m * 1e6),
            "inner_damping_ns_per_m" => r(s.inner_damping_ns_per_m),
            "ball_damping_ns_per_m" => r(s.ball_damping_ns_per_m),
            "groove_curvature_inner" => r(s.groove_curvature_inner),
            "groove_curvature_outer" => r(s.groove_curvature_outer),
            "youngs_modulus_gpa" => r(s.youngs_modulus_pa / 1e9),
            "poisson_ratio" => r(s.poisson_ratio),
            "balls" => Value::Choice(s.balls.as_str()),
            "defect_location" => Value::Choice(s.defect_location.as_str()),
            "defect_path" => Value::Choice(s.defect_path.as_str()),
            "housing" => Value::Choice(s.housing.as_str()),
            "housing_mass_kg" => r(pedestal.mass_kg),
            "housing_stiffness_n_per_m" => r(pedestal.stiffness_n_per_m),
            "housing_damping_ns_per_m" => r(pedestal.damping_ns_per_m),
            "signal" => Value::Choice(s.signal.as_str()),
            "sensor_resonance_hz" => r(s.sensor.map_or(0.0, |x| x.resonance_hz)),
            "sensor_damping_ratio" => r(DEFAULT_SENSOR_DAMPING_RATIO),
            "sensor_gain" => r(s.sensor_gain),
            "cage_slip_percent" => r(s.cage_slip_percent),
            "ball_jitter_percent" => r(s.ball_jitter_percent),
            "noise_rms_ms2" => r(s.noise_rms_ms2),
            "signal_seed" => Value::Count(s.signal_seed),
            "method" => Value::Choice(method),
            "step_s" => step_s.clone(),
            "rtol" => Value::Real(DEFAULT_RTOL),
            "settle_s" => r(c.settle_s),
            "record_s" => r(c.record_s),
            "sample_rate_hz" => r(c.sample_rate_hz),
            "oversample" => Value::Count(c.oversample as u64),
            other => unreachable!("no default for {other}"),
        })
        .collect()
}

/// Converts a value of the key `name` (file units) to the SI value of its
/// [`CaseSpec`] field (for messages).
pub fn to_si(name: &str, x: f64) -> f64 {
    match name {
        "defect_amplitude_um" | "radial_clearance_um" | "unbalance_eccentricity_um" => x / 1e6,
        "ball_diameter_mm" | "pitch_diameter_mm" => x / 1e3,
        "defect_arc_deg" | "defect_center_deg" | "contact_angle_deg" => x.to_radians(),
        "youngs_modulus_gpa" => x * 1e9,
        _ => x,
    }
}

/// Converts an SI value of the [`CaseSpec`] field set by the key `name` to
/// the key's file unit: the inverse of [`to_si`], rounded by [`tidy`].
pub fn from_si(name: &str, x: f64) -> f64 {
    tidy(match name {
        "defect_amplitude_um" | "radial_clearance_um" | "unbalance_eccentricity_um" => x * 1e6,
        "ball_diameter_mm" | "pitch_diameter_mm" => x * 1e3,
        "defect_arc_deg" | "defect_center_deg" | "contact_angle_deg" => x.to_degrees(),
        "youngs_modulus_gpa" => x / 1e9,
        _ => x,
    })
}

/// The core's parameter error stated in the sweep file's words: each field
/// named by its sweep key (unit in the name), each value as the case has it
/// in the file's unit (`written(i)` gives key `i`'s value as text, marked
/// when it is a default), each bound converted to that unit. E.g.
/// "pitch_diameter_mm = 57.5 (default) is out of range: must exceed
/// ball_diameter_mm = 70" where the core says "pitch_diameter_m = 0.0575 ...
/// must exceed ball_diameter_m = 0.07".
pub fn param_error_in_file_terms(
    e: &raceway_core::ParamError,
    written: &dyn Fn(usize) -> String,
) -> String {
    use raceway_core::{ParamError, Requirement};
    let key = |field: &str| key_of_spec_field(field);
    let name = |field: &'static str| key(field).map_or(field, |i| KEYS[i].name);
    let named = |field: &'static str| match key(field) {
        Some(i) => format!("{} = {}", KEYS[i].name, written(i)),
        None => field.to_string(),
    };
    let bound = |field: &'static str, si: f64| fmt_real(from_si(name(field), si));
    let unit = |field: &'static str| match key(field).map(|i| KEYS[i].unit) {
        Some("deg") => " deg",
        _ => "",
    };
    match e {
        ParamError::NotFinite { field, .. } => {
            format!("{} is not a finite number", named(field))
        }
        ParamError::Conflict {
            field,
            other,
            requirement,
        } => format!(
            "{} conflicts with {}: {requirement}",
            named(field),
            named(other)
        ),
        ParamError::OutOfRange {
            field,
            requirement,
            note,
            ..
        } => {
            let what = match requirement {
                Requirement::Above(b) => format!("must be > {}", bound(field, *b)),
                Requirement::AtLeast(b) => format!("must be >= {}", bound(field, *b)),
                Requirement::AtMost(b) => format!("must be <= {}", bound(field, *b)),
                Requirement::Within {
                    low,
                    high,
                    low_closed,
                    high_closed,
                } => format!(
                    "must be in {}{}, {}{}{}",
                    if *low_closed { '[' } else { '(' },
                    bound(field, *low),
                    bound(field, *high),
                    if *high_closed { ']' } else { ')' },
                    unit(field)
                ),
                Requirement::Exceeds { other, .. } => format!("must exceed {}", named(other)),
                Requirement::BallsFit { .. } => format!(
                    "that many balls of {} do not fit on a pitch circle of {} \
                     (need n_balls × ball_diameter_mm < π × pitch_diameter_mm)",
                    named("ball_diameter_m"),
                    named("pitch_diameter_m")
                ),
                Requirement::ArcWithPathMargins {
                    window_rad,
                    spacing_rad,
                } => format!(
                    "with defect_path = \"ball\" the arc plus the ball path's margins \
                     ({:.2} deg) must be no wider than the ball spacing 360/n_balls = {:.2} deg: \
                     use a smaller defect_arc_deg or defect_path = \"pointwise\"",
                    window_rad.to_degrees(),
                    spacing_rad.to_degrees()
                ),
                Requirement::ArcWithJitter {
                    window_rad,
                    spacing_rad,
                } => format!(
                    "with ball_jitter_percent the defect's window (the arc, plus the ball \
                     path's margins with defect_path = \"ball\") and six jitter deviations \
                     ({:.2} deg) must be no wider than the ball spacing 360/n_balls = {:.2} deg: \
                     use a smaller defect_arc_deg or a smaller ball_jitter_percent",
                    window_rad.to_degrees(),
                    spacing_rad.to_degrees()
                ),
                // A bound the core gains later: its own words, in SI units.
                other => other.to_string(),
            };
            format!("{} is out of range: {what}{note}", named(field))
        }
        // An error the core gains later: its own words.
        other => other.to_string(),
    }
}

/// The sweep keys a parameter error is about: the offending field's first,
/// then the fields its bound names (the other diameter, the housing).
pub fn param_error_keys(e: &raceway_core::ParamError) -> Vec<usize> {
    use raceway_core::{ParamError, Requirement};
    let others: &[&str] = match e {
        ParamError::Conflict { other, .. } => &[other],
        ParamError::OutOfRange {
            requirement: Requirement::Exceeds { other, .. },
            ..
        } => &[other],
        ParamError::OutOfRange {
            requirement: Requirement::BallsFit { .. },
            ..
        } => &["ball_diameter_m", "pitch_diameter_m"],
        _ => &[],
    };
    std::iter::once(e.field())
        .chain(others.iter().copied())
        .filter_map(key_of_spec_field)
        .collect()
}

/// The sweep key that sets the [`CaseSpec`] field `field`.
pub fn key_of_spec_field(field: &str) -> Option<usize> {
    KEYS.iter()
        .position(|k| !k.spec_field.is_empty() && k.spec_field == field)
}

/// True for the keys that [`blank_inapplicable`] may blank: their output
/// columns are nullable.
pub fn may_be_absent(name: &str) -> bool {
    matches!(name, "step_s" | "rtol" | "sensor_damping_ratio") || HOUSING_KEYS.contains(&name)
}

/// Blanks the keys that do not apply to the case (`step_s` for adaptive,
/// `rtol` for rk4, the housing's keys for a rigid housing, the sensor's
/// damping without a resonance), so that they read as null in the outputs.
pub fn blank_inapplicable(values: &mut [Value]) {
    match values[idx("method")] {
        Value::Choice("adaptive") => values[idx("step_s")] = Value::Absent,
        _ => values[idx("rtol")] = Value::Absent,
    }
    if values[idx("housing")] == Value::Choice("rigid") {
        for name in HOUSING_KEYS {
            values[idx(name)] = Value::Absent;
        }
    }
    if values[idx("sensor_resonance_hz")] == Value::Real(0.0) {
        values[idx("sensor_damping_ratio")] = Value::Absent;
    }
}

/// Builds the core's spec and solver settings from one case's values
/// (every key present, in [`KEYS`] order, already type-checked).
pub fn assemble(values: &[Value], keep_spectrum: bool) -> (CaseSpec, SolverConfig) {
    let real = |name: &str| match values[idx(name)] {
        Value::Real(x) => to_si(name, x),
        ref v => unreachable!("{name} is {v:?}, not a number"),
    };
    let count = |name: &str| match values[idx(name)] {
        Value::Count(n) => usize::try_from(n).unwrap_or(usize::MAX),
        ref v => unreachable!("{name} is {v:?}, not a count"),
    };
    let word = |name: &str| match values[idx(name)] {
        Value::Choice(s) => s,
        ref v => unreachable!("{name} is {v:?}, not a word"),
    };
    // Start from the contract's values so that a field the core gains later
    // keeps its MODEL.md default until it gets a key here.
    let mut spec = CaseSpec::paper_table1(real("speed_rpm"));
    spec.n_balls = count("n_balls");
    spec.ball_diameter_m = real("ball_diameter_mm");
    spec.pitch_diameter_m = real("pitch_diameter_mm");
    spec.contact_angle_rad = real("contact_angle_deg");
    spec.ball_mass_kg = real("ball_mass_kg");
    spec.shaft_mass_kg = real("shaft_mass_kg");
    spec.rotor_mass_kg = real("rotor_mass_kg");
    spec.load_n = real("load_n");
    spec.groove_curvature_inner = real("groove_curvature_inner");
    spec.groove_curvature_outer = real("groove_curvature_outer");
    spec.youngs_modulus_pa = real("youngs_modulus_gpa");
    spec.poisson_ratio = real("poisson_ratio");
    spec.radial_clearance_m = real("radial_clearance_um");
    spec.inner_damping_ns_per_m = real("inner_damping_ns_per_m");
    spec.ball_damping_ns_per_m = real("ball_damping_ns_per_m");
    spec.unbalance_eccentricity_m = real("unbalance_eccentricity_um");
    spec.defect_amplitude_m = real("defect_amplitude_um");
    spec.defect_arc_rad = real("defect_arc_deg");
    spec.defect_waves = real("defect_waves");
    spec.defect_center_rad = real("defect_center_deg");
    spec.defect_profile = DefectProfile::from_name(word("defect_profile"))
        .unwrap_or_else(|| unreachable!("defect_profile was validated against PROFILES"));
    spec.balls = BallModel::from_name(word("balls"))
        .unwrap_or_else(|| unreachable!("balls was validated against BALLS"));
    spec.defect_location = DefectLocation::from_name(word("defect_location"))
        .unwrap_or_else(|| unreachable!("defect_location was validated against LOCATIONS"));
    spec.defect_path = DefectPath::from_name(word("defect_path"))
        .unwrap_or_else(|| unreachable!("defect_path was validated against PATHS"));
    spec.housing = match word("housing") {
        "pedestal" => Housing::Pedestal(Pedestal {
            mass_kg: real("housing_mass_kg"),
            stiffness_n_per_m: real("housing_stiffness_n_per_m"),
            damping_ns_per_m: real("housing_damping_ns_per_m"),
        }),
        _ => Housing::Rigid,
    };
    spec.signal = RecordedBody::from_name(word("signal"))
        .unwrap_or_else(|| unreachable!("signal was validated against SIGNALS"));
    let resonance_hz = real("sensor_resonance_hz");
    spec.sensor = (resonance_hz != 0.0).then(|| Sensor {
        resonance_hz,
        damping_ratio: real("sensor_damping_ratio"),
    });
    spec.sensor_gain = real("sensor_gain");
    spec.cage_slip_percent = real("cage_slip_percent");
    spec.ball_jitter_percent = real("ball_jitter_percent");
    spec.noise_rms_ms2 = real("noise_rms_ms2");
    spec.signal_seed = match values[idx("signal_seed")] {
        Value::Count(n) => n,
        ref v => unreachable!("signal_seed is {v:?}, not a count"),
    };
    let mut config = SolverConfig::contract_defaults();
    config.method = match word("method") {
        "adaptive" => Method::Adaptive { rtol: real("rtol") },
        _ => Method::Rk4 {
            step_s: real("step_s"),
        },
    };
    config.settle_s = real("settle_s");
    config.record_s = real("record_s");
    config.sample_rate_hz = real("sample_rate_hz");
    config.oversample = count("oversample");
    config.keep_signals = false;
    config.keep_spectrum = keep_spectrum;
    (spec, config)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_reproduce_the_contract() {
        let mut v = defaults();
        v[idx("speed_rpm")] = Value::Real(600.0);
        let (spec, config) = assemble(&v, false);
        let paper = CaseSpec::paper_table1(600.0);
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-14 * b.abs().max(1e-300);
        assert_eq!(spec.n_balls, paper.n_balls);
        assert_eq!(spec.balls, paper.balls);
        assert_eq!(spec.defect_profile, paper.defect_profile);
        assert_eq!(spec.defect_location, paper.defect_location);
        assert_eq!(spec.defect_path, paper.defect_path);
        assert_eq!(spec.housing, paper.housing);
        assert_eq!(spec.signal, paper.signal);
        assert_eq!(spec.sensor, paper.sensor);
        assert_eq!(spec.sensor_gain, paper.sensor_gain);
        let pairs = [
            (spec.ball_diameter_m, paper.ball_diameter_m),
            (spec.pitch_diameter_m, paper.pitch_diameter_m),
            (spec.ball_mass_kg, paper.ball_mass_kg),
            (spec.shaft_mass_kg, paper.shaft_mass_kg),
            (spec.rotor_mass_kg, paper.rotor_mass_kg),
            (spec.load_n, paper.load_n),
            (spec.groove_curvature_inner, paper.groove_curvature_inner),
            (spec.groove_curvature_outer, paper.groove_curvature_outer),
            (spec.youngs_modulus_pa, paper.youngs_modulus_pa),
            (spec.poisson_ratio, paper.poisson_ratio),
            (spec.radial_clearance_m, paper.radial_clearance_m),
            (spec.inner_damping_ns_per_m, paper.inner_damping_ns_per_m),
            (spec.ball_damping_ns_per_m, paper.ball_damping_ns_per_m),
            (
                spec.unbalance_eccentricity_m,
                paper.unbalance_eccentricity_m,
            ),
            (spec.speed_rpm, paper.speed_rpm),
            (spec.defect_amplitude_m, paper.defect_amplitude_m),
            (spec.defect_arc_rad, paper.defect_arc_rad),
            (spec.defect_waves, paper.defect_waves),
            (spec.defect_center_rad, paper.defect_center_rad),
        ];
        for (i, (a, b)) in pairs.iter().enumerate() {
            assert!(close(*a, *b), "field #{i}: {a} vs {b}");
        }
        assert_eq!(spec.contact_angle_rad, 0.0);
        let c = SolverConfig::contract_defaults();
        assert_eq!(config.method, c.method);
        assert_eq!(config.settle_s, c.settle_s);
        assert_eq!(config.record_s, c.record_s);
        assert_eq!(config.sample_rate_hz, c.sample_rate_hz);
        assert_eq!(config.oversample, c.oversample);
    }

    #[test]
    fn every_spec_field_has_a_key() {
        for field in [
            "n_balls",
            "ball_diameter_m",
            "pitch_diameter_m",
            "contact_angle_rad",
            "ball_mass_kg",
            "shaft_mass_kg",
            "rotor_mass_kg",
            "load_n",
            "groove_curvature_inner",
            "groove_curvature_outer",
            "youngs_modulus_pa",
            "poisson_ratio",
            "radial_clearance_m",
            "inner_damping_ns_per_m",
            "ball_damping_ns_per_m",
            "unbalance_eccentricity_m",
            "speed_rpm",
            "defect_amplitude_m",
            "defect_arc_rad",
            "defect_waves",
            "defect_center_rad",
            "defect_profile",
            "defect_location",
            "defect_path",
            "balls",
            "housing",
            "housing_mass_kg",
            "housing_stiffness_n_per_m",
            "housing_damping_ns_per_m",
            "signal",
            "sensor_resonance_hz",
            "sensor_damping_ratio",
            "sensor_gain",
            "cage_slip_percent",
            "ball_jitter_percent",
            "noise_rms_ms2",
            "signal_seed",
        ] {
            assert!(key_of_spec_field(field).is_some(), "{field}");
        }
    }

    #[test]
    fn every_key_is_documented_in_the_sweeps_readme() {
        let readme = include_str!("../../../../sweeps/README.md");
        for k in KEYS {
            assert!(
                readme.contains(&format!("`{}`", k.name)),
                "sweeps/README.md does not document `{}`",
                k.name
            );
        }
    }

    #[test]
    fn tidy_removes_conversion_noise() {
        assert_eq!(tidy(0.1 + 0.2), 0.3);
        assert_eq!(tidy(17.463e-3 * 1e3), 17.463);
        assert_eq!(tidy(15f64.to_radians().to_degrees()), 15.0);
        assert_eq!(tidy(-2.5e-7), -2.5e-7);
    }
}
