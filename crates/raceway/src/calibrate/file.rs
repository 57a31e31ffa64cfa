//! The calibration file (MODEL.md §10): wire structs read by serde at the
//! boundary, then validated once into a [`Calibration`], every problem
//! collected with its line and column before anything runs.
//!
//! ```toml
//! name = "rig"
//! [model]                      # the base model, as in a sweep file
//! load_n = 1000
//! [solver]                     # as in a sweep file
//! step_s = 2.5e-6
//! [fit]
//! seed = 1                     # shifts the Sobol design (Cranley–Patterson)
//! starts = 32                  # Sobol points of the global start
//! refine = 3                   # best starts refined by Nelder–Mead
//! budget = 200                 # most evaluations of one fit
//! cross_validate = "leave-one-out"   # optional: one refit per fitted row without it
//! inner_damping_ns_per_m = { min = 100, max = 10000, scale = "log" }
//! sensor_gain = { min = 0.1, max = 10, scale = "log" }   # solved in closed form
//! [[variant]]                  # optional: alternative model forms, each fitted
//! name = "sine"
//! defect_profile = "sine"      # any [model] key that is neither free nor a condition
//! [[measured]]
//! speed_rpm = 300              # conditions: any [model] key
//! bpfo_peak_amp_ms2 = 0.0328   # measured features: any feature column
//! bpfo_peak_hz = { value = 11.9, weight = 0.5 }   # with a weight (default 1)
//! holdout = false              # true: reported, not fitted
//! ```

use std::collections::BTreeMap;

use raceway_core::FEATURE_COLUMNS;
use serde::Deserialize;
use toml::Spanned;

use crate::sweep::keys::{self, KEYS, Kind, Section, Value};
use crate::sweep::parse::{Problems, from_toml};
use crate::sweep::sample::Scale;
use crate::sweep::wire::{FileKind, LineIndex, WireTable, scalar};
use crate::sweep::{FileError, Origin, Problem, Sweep};
use crate::text::closest;

/// Keys of `[fit]` that are not free parameters (whole numbers).
pub const FIT_SETTINGS: &[&str] = &["seed", "starts", "refine", "budget"];
/// The `[fit]` key that asks for cross-validation, and its one value.
pub const CROSS_VALIDATE_KEY: &str = "cross_validate";
/// The value of [`CROSS_VALIDATE_KEY`]: leave one fitted row out per refit.
pub const LEAVE_ONE_OUT: &str = "leave-one-out";
/// Fewest fitted rows (counted as [`Calibration::folds`]) cross-validation
/// takes: with two, each refit fits one row.
pub const MIN_CROSS_VALIDATED_ROWS: usize = 3;
/// The key solved in closed form when free: a factor on the signal.
pub const GAIN_KEY: &str = "sensor_gain";
/// Most evaluations one calibration may ask for.
pub const MAX_BUDGET: usize = 100_000;

/// The file as written (boundary type).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct WireCalibration {
    name: Spanned<String>,
    description: Option<String>,
    model: Option<WireTable>,
    solver: Option<WireTable>,
    fit: Option<Spanned<WireTable>>,
    variant: Option<Vec<Spanned<WireTable>>>,
    measured: Option<Vec<Spanned<WireTable>>>,
}

/// One free parameter: searched in [0, 1] mapped to [min, max].
#[derive(Clone, Debug, PartialEq)]
pub struct FreeParam {
    /// Index into [`KEYS`].
    pub key: usize,
    /// Lower bound, file units.
    pub min: f64,
    /// Upper bound, file units.
    pub max: f64,
    /// How a unit coordinate maps to the range.
    pub scale: Scale,
}

impl FreeParam {
    /// The value at unit coordinate u ∈ [0, 1] (clamped; the ends exactly),
    /// file units: min + u (max − min), or min (max/min)^u on the log scale (the deterministic ln/exp
    /// of [`crate::sweep::sample`], so every machine gets the same values).
    pub fn value(&self, u: f64) -> f64 {
        use crate::sweep::sample::{exp, ln};
        if u <= 0.0 {
            return self.min;
        }
        if u >= 1.0 {
            return self.max;
        }
        let x = match self.scale {
            Scale::Linear => self.min + u * (self.max - self.min),
            Scale::Log => exp(ln(self.min) + u * (ln(self.max) - ln(self.min))),
        };
        x.clamp(self.min, self.max)
    }

    /// The same map at any u, not clamped (an interval's ends beyond the
    /// bounds), file units.
    pub fn value_unclamped(&self, u: f64) -> f64 {
        use crate::sweep::sample::{exp, ln};
        match self.scale {
            Scale::Linear => self.min + u * (self.max - self.min),
            Scale::Log => exp(ln(self.min) + u * (ln(self.max) - ln(self.min))),
        }
    }

    /// The key's name.
    pub fn name(&self) -> &'static str {
        KEYS[self.key].name
    }
}

/// One measured row.
#[derive(Clone, Debug, PartialEq)]
pub struct MeasuredRow {
    /// 1-based line of its `[[measured]]` header, for messages.
    pub line: usize,
    /// The conditions: (key index, value), file units.
    pub conditions: Vec<(usize, Value)>,
    /// The measured features: (index into [`FEATURE_COLUMNS`], value).
    pub features: Vec<(usize, f64)>,
    /// Each feature's weight in the objective (> 0, default 1), in the
    /// order of `features`.
    pub weights: Vec<f64>,
    /// Reported, not fitted.
    pub holdout: bool,
}

/// One `[[variant]]`: an alternative setting of `[model]` keys (word or
/// fixed keys, neither free nor a row's condition), fitted with the same
/// rows and free parameters as every other variant.
#[derive(Clone, Debug, PartialEq)]
pub struct Variant {
    /// Its `name`.
    pub name: String,
    /// 1-based line of its `[[variant]]` header.
    pub line: usize,
    /// The keys it sets: (key index, value), file units, in file order.
    pub settings: Vec<(usize, Value)>,
}

/// `[fit]`'s search settings.
#[derive(Clone, Debug, PartialEq)]
pub struct FitSettings {
    /// Shift of the Sobol design.
    pub seed: u64,
    /// Sobol points of the global start.
    pub starts: usize,
    /// Best starts refined by Nelder–Mead.
    pub refine: usize,
    /// Most evaluations of one fit (global, refinement and the final
    /// probes); each cross-validation refit has its own
    /// ([`FitSettings::refit_budget`]).
    pub budget: usize,
    /// `cross_validate = "leave-one-out"` (or `--cross-validate`).
    pub cross_validate: bool,
}

impl FitSettings {
    /// The budget of one cross-validation refit: Nelder–Mead from the full
    /// fit's best point, with the budget the full fit's refinements had
    /// (`budget` less the design and the final probes of `params` searched
    /// parameters).
    pub fn refit_budget(&self, params: usize) -> usize {
        self.budget
            .saturating_sub(self.starts + probes_per_fit(params))
            .max(params + 2)
    }
}

/// The final probes of one fit with `params` searched parameters: six per
/// parameter (at ±1 %, ±5 % and ±15 % of its range: the Jacobian of the
/// intervals, whether the data determine it, its profile).
pub fn probes_per_fit(params: usize) -> usize {
    6 * params
}

/// A validated calibration.
#[derive(Clone, Debug)]
pub struct Calibration {
    /// The base model and solver, validated as a sweep (its one case).
    pub base: Sweep,
    /// The searched parameters, in file order.
    pub params: Vec<FreeParam>,
    /// `sensor_gain`, when free: solved in closed form.
    pub gain: Option<FreeParam>,
    /// The measured rows, in file order.
    pub rows: Vec<MeasuredRow>,
    /// The search settings.
    pub fit: FitSettings,
    /// The `[[variant]]`s, in file order (empty: the base alone).
    pub variants: Vec<Variant>,
    /// Which variant [`Calibration::row_values`] applies (None: the base
    /// alone); set by [`Calibration::variant`].
    pub active_variant: Option<usize>,
}

/// The power of the signal's gain g in a feature (MODEL.md §7, §9): 1 for
/// amplitudes (m/s²), 2 for squared-envelope lines, 0 for frequencies and
/// ratios.
pub fn gain_power(feature: usize) -> i32 {
    match FEATURE_COLUMNS[feature].1 {
        "m/s^2" => 1,
        "(m/s^2)^2" => 2,
        _ => 0,
    }
}

fn number(v: &toml::Value) -> Option<f64> {
    match v {
        toml::Value::Integer(i) => Some(*i as f64),
        toml::Value::Float(x) => Some(*x),
        _ => None,
    }
}

impl Calibration {
    /// Parses and validates the calibration file `text`, named `file`.
    pub fn parse(file: &str, text: &str) -> Result<Calibration, FileError> {
        let lines = LineIndex::new(text);
        let fail = |problems: Vec<Problem>| FileError {
            kind: FileKind::Calibration,
            file: file.to_string(),
            problems,
        };
        let wire: WireCalibration =
            from_toml(text, &lines, file, FileKind::Calibration).map_err(|p| fail(vec![p]))?;
        let mut problems = Problems::new(&lines);
        let rows_wire = wire.measured.unwrap_or_default();
        if rows_wire.is_empty() {
            problems.push(
                None,
                "no `[[measured]]` rows: add at least one with its conditions and a measured feature"
                    .into(),
            );
        }
        let model = model_with_shared_conditions(wire.model.unwrap_or_default(), &rows_wire);
        let base = Sweep::from_model_and_solver(
            file,
            text,
            wire.name,
            wire.description,
            Some(model),
            wire.solver,
        );
        let base = match base {
            Ok(b) => Some(b),
            Err(e) => {
                add_base_problems(e, &mut problems);
                None
            }
        };
        let mut free = FreeParams::new();
        match &wire.fit {
            None => problems.push(
                None,
                "no `[fit]`: name the free parameters there, e.g. `inner_damping_ns_per_m = { min = 100, max = 10000, scale = \"log\" }`"
                    .into(),
            ),
            Some(fit) => {
                for (k, v) in fit.get_ref() {
                    free.check_entry(k, v, base.as_ref(), &mut problems);
                }
            }
        }
        let fit = free.settings(wire.fit.as_ref().map(|f| f.span()), &mut problems);
        let rows: Vec<MeasuredRow> = rows_wire
            .iter()
            .map(|row| measured_row(row, &free.free, &lines, &mut problems))
            .collect();
        check_rows_fit_something(&rows, free.gain.as_ref(), &mut problems);
        let variants: Vec<Variant> = wire
            .variant
            .unwrap_or_default()
            .iter()
            .map(|v| variant(v, &free.free, &rows, &lines, &mut problems))
            .collect();
        check_variant_names(&variants, &mut problems);
        if problems.list.is_empty()
            && let Some(base) = base
        {
            let cal = Calibration {
                base,
                params: free.params,
                gain: free.gain,
                rows,
                fit,
                variants,
                active_variant: None,
            };
            if cal.fit.cross_validate
                && let Err(message) = cal.check_cross_validation()
            {
                problems.push(free.cross_validate_span.clone(), message);
            }
            if cal.variants.is_empty() {
                cal.check_rows_physics(&mut problems);
            } else {
                for v in 0..cal.variants.len() {
                    cal.variant(v).check_rows_physics(&mut problems);
                }
            }
            if problems.list.is_empty() {
                return Ok(cal);
            }
        }
        Err(fail(problems.into_sorted()))
    }

    /// This calibration with variant `v` applied (its settings over the
    /// base's `[model]`).
    pub fn variant(&self, v: usize) -> Calibration {
        let mut cal = self.clone();
        cal.active_variant = Some(v);
        cal
    }

    /// The name of the applied variant, if any.
    pub fn variant_name(&self) -> Option<&str> {
        self.active_variant.map(|v| self.variants[v].name.as_str())
    }

    /// This calibration with the rows `rows` held out (a cross-validation
    /// refit's).
    pub fn without_rows(&self, rows: &[usize]) -> Calibration {
        let mut cal = self.clone();
        for &r in rows {
            cal.rows[r].holdout = true;
        }
        cal
    }

    /// The cross-validation's folds: the fitted rows grouped by their
    /// conditions (rows that share every condition and differ only in
    /// their features count as one row, MODEL.md §10), each group's rows
    /// in file order, the groups in order of their first row.
    pub fn folds(&self) -> Vec<Vec<usize>> {
        let mut folds: Vec<Vec<usize>> = Vec::new();
        for (r, row) in self.rows.iter().enumerate().filter(|(_, row)| !row.holdout) {
            let same = |other: &MeasuredRow| {
                other.conditions.len() == row.conditions.len()
                    && row.conditions.iter().all(|c| other.conditions.contains(c))
            };
            match folds.iter_mut().find(|f| same(&self.rows[f[0]])) {
                Some(f) => f.push(r),
                None => folds.push(vec![r]),
            }
        }
        folds
    }

    /// Whether the fitted rows are enough to cross-validate (at least
    /// [`MIN_CROSS_VALIDATED_ROWS`] folds), or the message.
    pub fn check_cross_validation(&self) -> Result<(), String> {
        let n = self.folds().len();
        if n < MIN_CROSS_VALIDATED_ROWS {
            return Err(format!(
                "leave-one-out cross-validation needs at least {MIN_CROSS_VALIDATED_ROWS} fitted rows \
                 with distinct conditions, not {n}: add rows, mark fewer `holdout`, or remove \
                 `{CROSS_VALIDATE_KEY}`"
            ));
        }
        Ok(())
    }

    /// Turns cross-validation on (the command line's `--cross-validate`),
    /// or says why the rows cannot be cross-validated.
    pub fn with_cross_validation(mut self) -> crate::error::Result<Calibration> {
        self.check_cross_validation().map_err(|m| {
            crate::error::Error::invalid_argument(
                "--cross-validate",
                format!("--cross-validate: {m}"),
            )
        })?;
        self.fit.cross_validate = true;
        Ok(self)
    }

    /// Every row's physics at the centre and the corners of the bounds,
    /// so that no evaluation fails on a bad combination: the first
    /// failure of each row is a problem.
    fn check_rows_physics(&self, problems: &mut Problems<'_>) {
        let d = self.params.len();
        let mut points = vec![vec![0.5; d]];
        for j in 0..d {
            for u in [0.0, 1.0] {
                let mut p = vec![0.5; d];
                p[j] = u;
                points.push(p);
            }
        }
        for (r, row) in self.rows.iter().enumerate() {
            if let Some(e) = points
                .iter()
                .find_map(|p| self.case_params(r, p, 1.0).err())
            {
                let variant = match self.active_variant {
                    Some(v) => format!(
                        " with the [[variant]] `{}` (line {})",
                        self.variants[v].name, self.variants[v].line
                    ),
                    None => String::new(),
                };
                problems.push(
                    None,
                    format!("the [[measured]] row at line {}{variant}: {e}", row.line),
                );
            }
        }
    }

    /// Every key's value for row `row` at unit point `unit` (one coordinate
    /// per searched parameter) with the signal's gain `gain`, file units.
    pub fn row_values(&self, row: usize, unit: &[f64], gain: f64) -> Vec<Value> {
        let mut values = self.base.case_values(0);
        if let Some(v) = self.active_variant {
            for (i, x) in &self.variants[v].settings {
                values[*i] = x.clone();
            }
        }
        for (i, v) in &self.rows[row].conditions {
            values[*i] = v.clone();
        }
        for (p, u) in self.params.iter().zip(unit) {
            values[p.key] = Value::Real(p.value(*u));
        }
        if let Some(g) = &self.gain {
            values[g.key] = Value::Real(gain);
        }
        keys::blank_inapplicable(&mut values);
        values
    }

    /// The validated case of row `row` at unit point `unit` with gain
    /// `gain`, or the core's message.
    pub fn case_params(
        &self,
        row: usize,
        unit: &[f64],
        gain: f64,
    ) -> Result<(raceway_core::CaseParams, raceway_core::SolverConfig), String> {
        let values = self.row_values(row, unit, gain);
        let (spec, config) = keys::assemble(&values, false);
        let params = raceway_core::CaseParams::new(spec).map_err(|e| e.to_string())?;
        config.check(&params).map_err(|e| e.to_string())?;
        Ok((params, config))
    }
}

/// `[model]` with the conditions every row sets standing in for the
/// base's missing ones (speed_rpm has no default): the first row's value,
/// placed there.
fn model_with_shared_conditions(
    mut model: WireTable,
    rows_wire: &[Spanned<WireTable>],
) -> WireTable {
    let Some(first) = rows_wire.first() else {
        return model;
    };
    for (k, v) in first.get_ref() {
        let Some(i) = keys::index(k.get_ref()) else {
            continue;
        };
        let everywhere = rows_wire
            .iter()
            .all(|r| r.get_ref().keys().any(|rk| rk.get_ref() == k.get_ref()));
        let in_model = model.keys().any(|mk| mk.get_ref() == k.get_ref());
        if KEYS[i].section == Section::Model && everywhere && !in_model {
            model.insert(k.clone(), v.clone());
        }
    }
    model
}

/// The base sweep's problems as the calibration file's, in its words.
fn add_base_problems(e: FileError, problems: &mut Problems<'_>) {
    for mut p in e.problems {
        // The base is one case: "case 0: " says nothing here.
        if let Some(rest) = p.message.strip_prefix("case 0: ") {
            p.message = rest.to_string();
        }
        // In the calibration file's words (it has no [grid]).
        if p.message.starts_with("`speed_rpm` has no default") {
            p.message = "`speed_rpm` has no default: set it in [model] or in every \
                         [[measured]] row"
                .into();
        }
        let order = p.at.map_or(usize::MAX, |(l, c)| l * 10_000 + c.min(9_999));
        problems.list.push((order, p));
    }
}

/// What `[fit]` says: its search settings as written, the searched
/// parameters, the gain, and which keys are free (valid or not, so that a
/// row does not also set one).
struct FreeParams {
    settings: BTreeMap<&'static str, u64>,
    cross_validate: bool,
    cross_validate_span: Option<std::ops::Range<usize>>,
    params: Vec<FreeParam>,
    gain: Option<FreeParam>,
    free: Vec<bool>,
}

impl FreeParams {
    fn new() -> FreeParams {
        FreeParams {
            settings: BTreeMap::new(),
            cross_validate: false,
            cross_validate_span: None,
            params: Vec::new(),
            gain: None,
            free: vec![false; KEYS.len()],
        }
    }

    /// One entry `k` = `v` of `[fit]`: a search setting or a free
    /// parameter (`base`: the base sweep, when it is valid).
    fn check_entry(
        &mut self,
        k: &Spanned<String>,
        v: &Spanned<toml::Value>,
        base: Option<&Sweep>,
        problems: &mut Problems<'_>,
    ) {
        let name = k.get_ref().as_str();
        if name == CROSS_VALIDATE_KEY {
            self.cross_validate_span = Some(v.span());
            match v.get_ref() {
                toml::Value::String(s) if s == LEAVE_ONE_OUT => self.cross_validate = true,
                other => problems.push(
                    Some(v.span()),
                    format!(
                        "`{CROSS_VALIDATE_KEY}` in [fit] takes \"{LEAVE_ONE_OUT}\", not `{other}` \
                         (remove it for no cross-validation)"
                    ),
                ),
            }
            return;
        }
        if let Some(setting) = FIT_SETTINGS.iter().find(|s| **s == name) {
            match v.get_ref() {
                toml::Value::Integer(n) if *n >= 0 => {
                    self.settings.insert(*setting, *n as u64);
                }
                other => problems.push(
                    Some(v.span()),
                    format!("`{name}` in [fit] must be a whole number ≥ 0, not `{other}`"),
                ),
            }
            return;
        }
        let Some(i) = keys::index(name) else {
            let hint = closest(
                name,
                KEYS.iter()
                    .map(|k| k.name)
                    .chain(FIT_SETTINGS.iter().copied())
                    .chain([CROSS_VALIDATE_KEY]),
            )
            .map_or(String::new(), |c| format!("; did you mean `{c}`?"));
            problems.push(
                Some(k.span()),
                format!("unknown key `{name}` in [fit]{hint}"),
            );
            return;
        };
        let key = &KEYS[i];
        if key.section != Section::Model || key.kind != Kind::Real {
            problems.push(
                Some(k.span()),
                format!(
                    "`{name}` cannot be fitted: only real-valued [model] keys can (it is {})",
                    if key.section != Section::Model {
                        "a [solver] key"
                    } else {
                        "not a number"
                    }
                ),
            );
            return;
        }
        self.check_free_param(i, k, v, base, problems);
    }

    /// Free parameter `i` (`k` = `v`): `{ min, max, scale }` with bounds in
    /// the key's range, not also fixed in `[model]`.
    fn check_free_param(
        &mut self,
        i: usize,
        k: &Spanned<String>,
        v: &Spanned<toml::Value>,
        base: Option<&Sweep>,
        problems: &mut Problems<'_>,
    ) {
        let name = k.get_ref().as_str();
        let key = &KEYS[i];
        let toml::Value::Table(t) = v.get_ref() else {
            problems.push(
                Some(v.span()),
                format!(
                    "`{name}` in [fit] takes `{{ min = …, max = …, scale = \"log\" | \"linear\" }}`"
                ),
            );
            return;
        };
        let mut ok = true;
        for extra in t
            .keys()
            .filter(|e| !["min", "max", "scale"].contains(&e.as_str()))
        {
            problems.push(
                Some(v.span()),
                format!(
                    "unknown key `{extra}` in `{name}`: a free parameter has min, max and scale"
                ),
            );
            ok = false;
        }
        let Some((min, max, scale)) = read_bounds(name, key, t, v.span(), problems) else {
            return;
        };
        ok &= check_bounds(name, key, (min, max, scale), v.span(), problems);
        if let Some(b) = base
            && b.origin()[i] == Origin::Fixed
        {
            problems.push(
                Some(k.span()),
                format!(
                    "`{name}` is free in [fit] but also fixed in [model] (line {}): remove one",
                    b.line_of(i).unwrap_or(0)
                ),
            );
            ok = false;
        }
        self.free[i] = true;
        if ok {
            let p = FreeParam {
                key: i,
                min,
                max,
                scale,
            };
            if name == GAIN_KEY {
                self.gain = Some(p);
            } else {
                self.params.push(p);
            }
        }
    }

    /// The search settings (their defaults where `[fit]` has none),
    /// checked against each other and the free parameters (`fit_span`:
    /// where `[fit]` is).
    fn settings(
        &self,
        fit_span: Option<std::ops::Range<usize>>,
        problems: &mut Problems<'_>,
    ) -> FitSettings {
        let setting =
            |name: &str, default: u64| self.settings.get(name).copied().unwrap_or(default);
        let fit = FitSettings {
            seed: setting("seed", 0),
            starts: setting("starts", 32) as usize,
            refine: setting("refine", 3) as usize,
            budget: setting("budget", 200) as usize,
            cross_validate: self.cross_validate,
        };
        if fit_span.is_some() && self.params.is_empty() && self.gain.is_none() {
            problems.push(fit_span.clone(), "`[fit]` names no free parameter".into());
        }
        if fit.starts == 0 || fit.refine == 0 || fit.refine > fit.starts {
            problems.push(
                fit_span.clone(),
                format!(
                    "[fit] needs starts ≥ 1 and 1 ≤ refine ≤ starts (starts = {}, refine = {})",
                    fit.starts, fit.refine
                ),
            );
        }
        let probes = probes_per_fit(self.params.len());
        if fit.budget < fit.starts + probes + fit.refine || fit.budget > MAX_BUDGET {
            problems.push(
                fit_span,
                format!(
                    "[fit] budget = {} must cover the starts, one step per refined start and the {probes} final probes ({}), and be at most {MAX_BUDGET}",
                    fit.budget,
                    fit.starts + probes + fit.refine
                ),
            );
        }
        fit
    }
}

/// A free parameter's numeric `min` and `max` and its `scale` (`t`, at
/// `span`), or the problem.
fn read_bounds(
    name: &str,
    key: &keys::Key,
    t: &toml::Table,
    span: std::ops::Range<usize>,
    problems: &mut Problems<'_>,
) -> Option<(f64, f64, Scale)> {
    let bound = |b: &str| t.get(b).and_then(number);
    let (Some(min), Some(max)) = (bound("min"), bound("max")) else {
        problems.push(
            Some(span),
            format!(
                "`{name}` in [fit] needs numeric `min` and `max` ({})",
                key.unit
            ),
        );
        return None;
    };
    let scale = match t.get("scale") {
        None => Scale::Linear,
        Some(toml::Value::String(s)) if s == "linear" => Scale::Linear,
        Some(toml::Value::String(s)) if s == "log" => Scale::Log,
        Some(other) => {
            problems.push(
                Some(span),
                format!("`scale` of `{name}` must be \"log\" or \"linear\", not `{other}`"),
            );
            return None;
        }
    };
    Some((min, max, scale))
}

/// A free parameter's bounds: finite, min below max, both in the key's
/// range, and above 0 on a log scale (false: a problem, recorded).
fn check_bounds(
    name: &str,
    key: &keys::Key,
    (min, max, scale): (f64, f64, Scale),
    span: std::ops::Range<usize>,
    problems: &mut Problems<'_>,
) -> bool {
    let mut ok = true;
    if !(min.is_finite() && max.is_finite() && min < max) {
        problems.push(
            Some(span.clone()),
            format!("`{name}`: min = {min} must be below max = {max}"),
        );
        ok = false;
    }
    for (bound, x) in [("min", min), ("max", max)] {
        if let Err(e) = key.check_range(x) {
            problems.push(
                Some(span.clone()),
                format!("`{name}` in [fit]: `{bound}`: {e}"),
            );
            ok = false;
        }
    }
    if scale == Scale::Log && min <= 0.0 {
        problems.push(
            Some(span),
            format!("`{name}`: a log scale needs min > 0, not {min} (use scale = \"linear\")"),
        );
        ok = false;
    }
    ok
}

/// One `[[measured]]` row: its conditions, measured features and holdout
/// flag (`free`: the keys free in `[fit]`, which it may not set).
fn measured_row(
    row: &Spanned<WireTable>,
    free: &[bool],
    lines: &LineIndex,
    problems: &mut Problems<'_>,
) -> MeasuredRow {
    let mut measured = MeasuredRow {
        line: lines.at(row.span().start).0,
        conditions: Vec::new(),
        features: Vec::new(),
        weights: Vec::new(),
        holdout: false,
    };
    for (k, v) in row.get_ref() {
        measured.check_entry(k, v, free, problems);
    }
    if measured.features.is_empty() {
        problems.push(
            Some(row.span()),
            "this `[[measured]]` row has no measured feature (e.g. `bpfo_peak_amp_ms2 = 0.43`)"
                .into(),
        );
    }
    measured
}

impl MeasuredRow {
    /// One entry `k` = `v` of the row: `holdout`, a measured feature or a
    /// condition.
    fn check_entry(
        &mut self,
        k: &Spanned<String>,
        v: &Spanned<toml::Value>,
        free: &[bool],
        problems: &mut Problems<'_>,
    ) {
        let name = k.get_ref().as_str();
        if name == "holdout" {
            match v.get_ref() {
                toml::Value::Boolean(b) => self.holdout = *b,
                other => problems.push(
                    Some(v.span()),
                    format!("`holdout` must be true or false, not `{other}`"),
                ),
            }
        } else if let Some(f) = FEATURE_COLUMNS.iter().position(|c| c.0 == name) {
            if let Some((x, w)) = measured_feature(name, v, problems) {
                self.features.push((f, x));
                self.weights.push(w);
            }
        } else if let Some(i) = keys::index(name) {
            self.check_condition(i, k, v, free, problems);
        } else {
            let hint = closest(
                name,
                FEATURE_COLUMNS
                    .iter()
                    .map(|c| c.0)
                    .chain(KEYS.iter().map(|k| k.name))
                    .chain(["holdout"]),
            )
            .map_or(String::new(), |c| format!("; did you mean `{c}`?"));
            problems.push(
                Some(k.span()),
                format!(
                    "unknown key `{name}` in [[measured]]: not a [model] key, a feature column or `holdout`{hint}"
                ),
            );
        }
    }

    /// Condition `i` (`k` = `v`): a `[model]` key that is not free, with a
    /// valid value.
    fn check_condition(
        &mut self,
        i: usize,
        k: &Spanned<String>,
        v: &Spanned<toml::Value>,
        free: &[bool],
        problems: &mut Problems<'_>,
    ) {
        let name = k.get_ref().as_str();
        if KEYS[i].section != Section::Model {
            problems.push(
                Some(k.span()),
                format!("`{name}` is a [solver] key: a measured row's conditions are [model] keys"),
            );
        } else if free[i] {
            problems.push(
                Some(k.span()),
                format!("`{name}` is free in [fit] and cannot be a condition too"),
            );
        } else {
            match scalar(&KEYS[i], v.get_ref()) {
                Ok(value) => self.conditions.push((i, value)),
                Err(msg) => problems.push(Some(v.span()), msg),
            }
        }
    }
}

/// A measured feature's value and weight: `name = 0.43`, or
/// `name = { value = 0.43, weight = 2 }` (the weight > 0, default 1), or
/// the problem.
fn measured_feature(
    name: &str,
    v: &Spanned<toml::Value>,
    problems: &mut Problems<'_>,
) -> Option<(f64, f64)> {
    let (value, weight) = match v.get_ref() {
        toml::Value::Table(t) => {
            if let Some(extra) = t
                .keys()
                .find(|k| !["value", "weight"].contains(&k.as_str()))
            {
                problems.push(
                    Some(v.span()),
                    format!(
                        "unknown key `{extra}` in measured `{name}`: it takes `value` and an optional `weight`"
                    ),
                );
                return None;
            }
            let Some(value) = t.get("value") else {
                problems.push(
                    Some(v.span()),
                    format!("measured `{name}` needs its `value`: `{name} = {{ value = …, weight = 1 }}`"),
                );
                return None;
            };
            (value.clone(), t.get("weight").cloned())
        }
        other => (other.clone(), None),
    };
    let Some(x) = number(&value).filter(|x| *x > 0.0 && x.is_finite()) else {
        problems.push(
            Some(v.span()),
            format!(
                "measured `{name}` = {value} must be a number > 0 (the objective compares logarithms)"
            ),
        );
        return None;
    };
    let w = match weight {
        None => 1.0,
        Some(w) => match number(&w).filter(|w| *w > 0.0 && w.is_finite()) {
            Some(w) => w,
            None => {
                problems.push(
                    Some(v.span()),
                    format!(
                        "the weight of measured `{name}` must be a number > 0, not `{w}` (remove the feature to leave it out)"
                    ),
                );
                return None;
            }
        },
    };
    Some((x, w))
}

/// One `[[variant]]`: its `name` and the `[model]` keys it sets, none free
/// in `[fit]` (`free`) and none a condition of a row of `rows`.
fn variant(
    table: &Spanned<WireTable>,
    free: &[bool],
    rows: &[MeasuredRow],
    lines: &LineIndex,
    problems: &mut Problems<'_>,
) -> Variant {
    let mut v = Variant {
        name: String::new(),
        line: lines.at(table.span().start).0,
        settings: Vec::new(),
    };
    let mut named = false;
    for (k, value) in table.get_ref() {
        let name = k.get_ref().as_str();
        if name == "name" {
            match value.get_ref() {
                toml::Value::String(s) if !s.is_empty() => {
                    v.name = s.clone();
                    named = true;
                }
                other => problems.push(
                    Some(value.span()),
                    format!("a [[variant]]'s `name` must be a non-empty string, not `{other}`"),
                ),
            }
            continue;
        }
        let Some(i) = keys::index(name) else {
            let hint = closest(name, KEYS.iter().map(|k| k.name).chain(["name"]))
                .map_or(String::new(), |c| format!("; did you mean `{c}`?"));
            problems.push(
                Some(k.span()),
                format!("unknown key `{name}` in [[variant]]: not a [model] key or `name`{hint}"),
            );
            continue;
        };
        if KEYS[i].section != Section::Model {
            problems.push(
                Some(k.span()),
                format!("`{name}` is a [solver] key: a [[variant]] sets [model] keys"),
            );
        } else if free[i] {
            problems.push(
                Some(k.span()),
                format!(
                    "`{name}` is free in [fit] and cannot be set by a [[variant]] too: every variant fits the same free parameters"
                ),
            );
        } else if let Some(row) = rows
            .iter()
            .find(|r| r.conditions.iter().any(|(c, _)| *c == i))
        {
            problems.push(
                Some(k.span()),
                format!(
                    "`{name}` is a condition of the [[measured]] row at line {}: a [[variant]] cannot set it (a variant changes the model, not the measurement)",
                    row.line
                ),
            );
        } else {
            match scalar(&KEYS[i], value.get_ref()) {
                Ok(x) => v.settings.push((i, x)),
                Err(msg) => problems.push(Some(value.span()), msg),
            }
        }
    }
    if !named {
        problems.push(
            Some(table.span()),
            "this [[variant]] has no `name` (e.g. `name = \"dent\"`)".into(),
        );
    } else if table.get_ref().len() == 1 {
        problems.push(
            Some(table.span()),
            format!("the [[variant]] `{}` sets no [model] key", v.name),
        );
    }
    v
}

/// Every variant's name is its own.
fn check_variant_names(variants: &[Variant], problems: &mut Problems<'_>) {
    for (i, v) in variants.iter().enumerate() {
        if let Some(first) = variants[..i]
            .iter()
            .find(|w| w.name == v.name && !v.name.is_empty())
        {
            problems.push(
                None,
                format!(
                    "two [[variant]]s are named `{}` (lines {} and {}): rename one",
                    v.name, first.line, v.line
                ),
            );
        }
    }
}

/// The rows leave something to fit: not every one a holdout, and a free
/// gain has a fitted feature that scales with it.
fn check_rows_fit_something(
    rows: &[MeasuredRow],
    gain: Option<&FreeParam>,
    problems: &mut Problems<'_>,
) {
    if !rows.is_empty() && rows.iter().all(|r| r.holdout) {
        problems.push(
            None,
            "every `[[measured]]` row is a holdout: nothing to fit".into(),
        );
    }
    if let Some(g) = gain
        && rows
            .iter()
            .filter(|r| !r.holdout)
            .all(|r| r.features.iter().all(|(f, _)| gain_power(*f) == 0))
    {
        problems.push(
            None,
            format!(
                "`{}` is free but no fitted feature scales with it (frequencies and ratios do not)",
                KEYS[g.key].name
            ),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The shipped paper calibrations validate (they are run by hand and
    /// in the benchmark, not in the tests: minutes on two cores).
    #[test]
    fn the_shipped_paper_calibrations_are_valid() {
        let text = include_str!("../../../../sweeps/paper-calibration.toml");
        let cal = Calibration::parse("paper-calibration.toml", text).unwrap();
        assert_eq!(cal.rows.len(), 7);
        assert_eq!(cal.folds().len(), 7);
        assert!(cal.rows.iter().all(|r| !r.holdout));
        assert_eq!(cal.params.len(), 2);
        assert!(cal.gain.is_some());
        assert!(cal.fit.cross_validate);
        let names: Vec<&str> = cal.variants.iter().map(|v| v.name.as_str()).collect();
        assert_eq!(names, ["sine", "dent"]);
        let text = include_str!("../../../../sweeps/paper-calibration-speed.toml");
        let cal = Calibration::parse("paper-calibration-speed.toml", text).unwrap();
        assert_eq!(cal.rows.len(), 4);
        assert_eq!(cal.rows.iter().filter(|r| r.holdout).count(), 1);
        assert!(cal.variants.is_empty() && !cal.fit.cross_validate);
    }

    /// A feature's weight: `{ value, weight }`, 1 by default; rows of the
    /// same conditions are one fold.
    #[test]
    fn weights_and_folds_are_read() {
        let text = "name = \"c\"\n[model]\nload_n = 1000\n[fit]\n\
                    inner_damping_ns_per_m = { min = 100, max = 1000 }\n\
                    [[measured]]\nspeed_rpm = 300\nrms_ms2 = { value = 2, weight = 0.25 }\nkurtosis = 3\n\
                    [[measured]]\nspeed_rpm = 300\nbpfo_peak_hz = 11.9\n\
                    [[measured]]\nspeed_rpm = 600\nrms_ms2 = 5\n";
        let cal = Calibration::parse("c.toml", text).unwrap();
        assert_eq!(cal.rows[0].features.len(), 2);
        assert_eq!(cal.rows[0].weights.len(), 2);
        assert!(cal.rows[0].weights.contains(&0.25) && cal.rows[0].weights.contains(&1.0));
        assert_eq!(cal.folds(), vec![vec![0, 1], vec![2]]);
        assert!(cal.check_cross_validation().is_err(), "two folds");
    }

    /// The base (the file's [model] and [solver]) is validated as a sweep
    /// of one case, its physics included, in the calibration's words.
    #[test]
    fn the_base_case_is_validated_with_its_physics() {
        let text = "name = \"c\"\n[model]\nball_diameter_mm = 70\n[fit]\n\
                    inner_damping_ns_per_m = { min = 100, max = 1000 }\n\
                    [[measured]]\nspeed_rpm = 300\nbpfo_peak_hz = 11.9\n";
        let e = Calibration::parse("c.toml", text).unwrap_err();
        assert_eq!(e.problems.len(), 1, "{e}");
        assert_eq!(e.problems[0].at, Some((3, 1)));
        assert_eq!(
            e.problems[0].message,
            "pitch_diameter_mm = 57.5 (default) is out of range: must exceed ball_diameter_mm = 70"
        );
        // The shared condition stands in for the base's missing speed_rpm.
        let ok = text.replace("ball_diameter_mm = 70", "ball_diameter_mm = 17");
        let cal = Calibration::parse("c.toml", &ok).unwrap();
        assert_eq!(cal.base.case_count(), 1);
        assert!(
            cal.base.memory().workspace_bytes > 0,
            "its one case was validated"
        );
    }

    #[test]
    fn a_free_parameter_maps_its_unit_coordinate_onto_its_bounds() {
        let p = FreeParam {
            key: keys::index("inner_damping_ns_per_m").unwrap(),
            min: 100.0,
            max: 10_000.0,
            scale: Scale::Log,
        };
        assert_eq!(p.value(0.0), 100.0);
        assert!((p.value(0.5) - 1000.0).abs() < 1e-9);
        assert_eq!(p.value(1.0), 10_000.0);
        assert_eq!(p.value(2.0), 10_000.0, "clamped");
        let q = FreeParam {
            scale: Scale::Linear,
            ..p
        };
        assert_eq!(q.value(0.25), 2575.0);
    }
}
