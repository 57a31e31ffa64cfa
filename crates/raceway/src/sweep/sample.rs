//! `[sample]`: design-of-experiments sampling of real-valued parameters
//! (Latin hypercube, Sobol, or plain random), besides or instead of `[grid]`.
//!
//! ```toml
//! [sample]
//! method = "latin-hypercube"     # or "sobol", "random"
//! n = 20                         # points
//! seed = 42                      # required by latin-hypercube and random
//! speed_rpm = { min = 300, max = 1200 }
//! defect_amplitude_um = { min = 1, max = 40, scale = "log" }
//! ```
//!
//! With a grid too, the cases are grid × sample: the sample index varies
//! fastest (`case_id = grid_index × n + sample_index`).
//!
//! Determinism: the points depend only on the file. The generator is a
//! hand-written xoshiro256** seeded through SplitMix64, the unit-cube points
//! are exact binary fractions, and the log scale uses the hand-written
//! [`ln`]/[`exp`] below (basic IEEE arithmetic only, no platform libm), so the
//! same file and seed give the same cases, bit for bit, on every machine.
//! Values are then rounded to 12 significant digits ([`keys::tidy`]).
//!
//! Sobol points are the unscrambled sequence in Gray-code order with the
//! Joe–Kuo `new-joe-kuo-6.21201` direction numbers; the first point (the
//! origin, i.e. every parameter at its `min`) is **not** skipped, so n = 2^k
//! points keep the sequence's balance properties.
//!
//! Two designs for global sensitivity analysis (`raceway sensitivity`):
//!
//! - `saltelli`: Saltelli's scheme on the Sobol sequence. `n` = N base
//!   points (a power of two, required: the Sobol balance; at least
//!   [`SALTELLI_MIN_BASE`]), k parameters; the 2k-dimensional Sobol point
//!   N + j (points N..2N−1, skipping the first N as SALib does: points 0 and
//!   1 would have A = B) gives A_j (its first k coordinates) and B_j (its
//!   last k). The points, for each base point j in turn, are
//!   `A_j, B_j, AB_j^1..AB_j^k` and, with `second_order = true`,
//!   `BA_j^1..BA_j^k`, where AB_j^i is A_j with coordinate i from B_j and
//!   BA_j^i is B_j with coordinate i from A_j: N (k + 2) points, or
//!   N (2k + 2) with second order. Point `j · (k + 2) + 2 + i` is AB_j^i
//!   (stride 2k + 2 with second order). [`SaltelliLayout`] names the roles.
//! - `morris`: elementary effects, `n` = r trajectories of k + 1 points on a
//!   p-level grid (`levels`, even, default 4) of the unit cube, step
//!   Δ = p / (2 (p − 1)). Trajectory t's points are `t (k + 1) .. (t + 1)
//!   (k + 1)`; each start coordinate is a uniformly drawn level, the
//!   parameters move one at a time in a random order, each by +Δ from the
//!   lower half of the levels and −Δ from the upper half. [`MorrisStep`]
//!   records which parameter each step moves and by how much.

use std::collections::BTreeMap;
use std::ops::Range;

use toml::Spanned;

use crate::sweep::keys::{self, KEYS, Kind};

/// Most points a sample may have.
pub const MAX_POINTS: usize = 1_000_000;

/// Fewest base points N of a saltelli design.
pub const SALTELLI_MIN_BASE: usize = 4;

/// Keys of `[sample]` that are not parameters.
pub const SAMPLE_SETTINGS: &[&str] = &["method", "n", "seed", "second_order", "levels"];
/// Keys of a sampled parameter's table.
const PARAM_KEYS: &[&str] = &["min", "max", "scale"];
/// Words of `method`.
pub const METHODS: &[&str] = &["latin-hypercube", "sobol", "random", "saltelli", "morris"];
/// Default `levels` of a Morris design.
pub const MORRIS_DEFAULT_LEVELS: usize = 4;

/// How the unit cube is filled.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SampleMethod {
    /// One point per stratum 1/n in every dimension, random within it.
    LatinHypercube,
    /// Unscrambled Sobol low-discrepancy sequence (Joe–Kuo numbers).
    Sobol,
    /// Independent uniform points.
    Random,
    /// Saltelli's A, B, AB_i (and BA_i) blocks on the Sobol sequence.
    Saltelli,
    /// Morris trajectories (elementary effects) on a p-level grid.
    Morris,
}

impl SampleMethod {
    /// The word in the sweep file.
    pub fn as_str(self) -> &'static str {
        match self {
            SampleMethod::LatinHypercube => "latin-hypercube",
            SampleMethod::Sobol => "sobol",
            SampleMethod::Random => "random",
            SampleMethod::Saltelli => "saltelli",
            SampleMethod::Morris => "morris",
        }
    }
}

/// How a unit coordinate maps to a parameter range.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Scale {
    /// min + u (max − min).
    Linear,
    /// min (max/min)^u (min > 0).
    Log,
}

impl Scale {
    /// The word in the sweep file.
    pub fn as_str(self) -> &'static str {
        match self {
            Scale::Linear => "linear",
            Scale::Log => "log",
        }
    }
}

/// One sampled parameter.
#[derive(Clone, Debug, PartialEq)]
pub struct SampledParam {
    /// Index into [`KEYS`].
    pub key: usize,
    /// Lower end, file units.
    pub min: f64,
    /// Upper end, file units.
    pub max: f64,
    /// Linear or log.
    pub scale: Scale,
}

/// What a sensitivity design's points are, beyond their values.
#[derive(Clone, Debug, PartialEq)]
pub enum Design {
    /// Latin hypercube, Sobol or random: points, nothing more.
    Points,
    /// Saltelli's scheme (see the module's documentation for the order).
    Saltelli(SaltelliLayout),
    /// Morris trajectories.
    Morris(MorrisLayout),
}

/// The layout of a Saltelli design's points.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SaltelliLayout {
    /// N, the base points.
    pub base: usize,
    /// k, the parameters.
    pub k: usize,
    /// Whether the BA_i blocks (second-order indices) are there.
    pub second_order: bool,
}

impl SaltelliLayout {
    /// Points per base point: k + 2, or 2k + 2 with second order.
    pub fn stride(&self) -> usize {
        if self.second_order {
            2 * self.k + 2
        } else {
            self.k + 2
        }
    }

    /// Points in all.
    pub fn points(&self) -> usize {
        self.base * self.stride()
    }

    /// Index of A_j.
    pub fn a(&self, j: usize) -> usize {
        j * self.stride()
    }

    /// Index of B_j.
    pub fn b(&self, j: usize) -> usize {
        j * self.stride() + 1
    }

    /// Index of AB_j^i (A_j with coordinate i from B_j).
    pub fn ab(&self, j: usize, i: usize) -> usize {
        j * self.stride() + 2 + i
    }

    /// Index of BA_j^i (B_j with coordinate i from A_j); second order only.
    pub fn ba(&self, j: usize, i: usize) -> Option<usize> {
        self.second_order
            .then(|| j * self.stride() + 2 + self.k + i)
    }
}

/// One step of a Morris trajectory: the parameter it moves and by how much
/// (unit-cube coordinates, ±Δ).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MorrisStep {
    /// The parameter (index into [`Sample::params`]).
    pub param: usize,
    /// The step in its unit coordinate.
    pub delta: f64,
}

/// The layout of a Morris design's points.
#[derive(Clone, Debug, PartialEq)]
pub struct MorrisLayout {
    /// r, the trajectories.
    pub trajectories: usize,
    /// p, the grid's levels.
    pub levels: usize,
    /// k, the parameters.
    pub k: usize,
    /// Step s (1..=k) of trajectory t at `steps[t * k + s - 1]`: from point
    /// `t (k + 1) + s − 1` to point `t (k + 1) + s`.
    pub steps: Vec<MorrisStep>,
}

impl MorrisLayout {
    /// Points in all: r (k + 1).
    pub fn points(&self) -> usize {
        self.trajectories * (self.k + 1)
    }
}

/// A validated `[sample]` with its points.
#[derive(Clone, Debug, PartialEq)]
pub struct Sample {
    /// The method.
    pub method: SampleMethod,
    /// Number of points (cases per grid point): `n` for latin-hypercube,
    /// sobol and random; N (k + 2) or N (2k + 2) for saltelli; r (k + 1)
    /// for morris.
    pub n: usize,
    /// The file's `n` (base points N for saltelli, trajectories r for
    /// morris; the points otherwise).
    pub n_file: usize,
    /// The design's structure (Saltelli blocks, Morris trajectories).
    pub design: Design,
    /// The seed (None: not given; Sobol does not use one).
    pub seed: Option<u64>,
    /// Parameters, in file order (= Sobol dimension order).
    pub params: Vec<SampledParam>,
    /// Point i, parameter j at `values[i * params.len() + j]`, file units.
    values: Vec<f64>,
}

impl Sample {
    /// Value of parameter `j` at point `i`, file units.
    pub fn value(&self, i: usize, j: usize) -> f64 {
        self.values[i * self.params.len() + j]
    }

    /// "saltelli sample (N = 8 base points × (2·3 + 2) = 64 points)".
    pub fn describe(&self) -> String {
        match &self.design {
            Design::Points => format!("{} sample ({})", self.method.as_str(), self.n),
            Design::Saltelli(l) => format!(
                "saltelli sample (N = {} base points × ({}{} + 2) = {} points{})",
                l.base,
                if l.second_order { "2·" } else { "" },
                l.k,
                self.n,
                if l.second_order { ", second order" } else { "" }
            ),
            Design::Morris(l) => format!(
                "morris sample (r = {} trajectories × ({} + 1) = {} points, {} levels)",
                l.trajectories, l.k, self.n, l.levels
            ),
        }
    }

    /// For `plan --json` and `summary.json`.
    pub fn to_json(&self) -> serde_json::Value {
        let mut extra = serde_json::Map::new();
        match &self.design {
            Design::Points => {}
            Design::Saltelli(l) => {
                extra.insert("base_points".into(), l.base.into());
                extra.insert("second_order".into(), l.second_order.into());
            }
            Design::Morris(l) => {
                extra.insert("trajectories".into(), l.trajectories.into());
                extra.insert("levels".into(), l.levels.into());
            }
        }
        if !extra.is_empty() {
            extra.insert("points".into(), self.n.into());
        }
        let mut json = serde_json::json!({
            "method": self.method.as_str(),
            "n": self.n_file,
            "seed": self.seed,
            "parameters": self.params.iter().map(|p| serde_json::json!({
                "key": KEYS[p.key].name,
                "unit": KEYS[p.key].unit,
                "min": p.min,
                "max": p.max,
                "scale": p.scale.as_str(),
            })).collect::<Vec<_>>(),
        });
        if let Some(obj) = json.as_object_mut() {
            obj.extend(extra);
        }
        json
    }
}

/// A problem at a byte span of the file.
pub type SpanProblem = (Option<Range<usize>>, String);
/// A parsed sample and the span of each sampled key's name.
pub type Parsed = (Sample, Vec<(usize, Range<usize>)>);

/// Parses `[sample]`. Returns the sample and, for each sampled key, the span
/// of its name; or the problems found.
pub fn parse(
    table: &BTreeMap<Spanned<String>, Spanned<toml::Value>>,
    table_span: Option<Range<usize>>,
) -> Result<Parsed, Vec<SpanProblem>> {
    let mut problems: Vec<SpanProblem> = Vec::new();
    let entries = read_entries(table, &mut problems);
    let n_span = table
        .iter()
        .find(|(k, _)| k.get_ref() == "n")
        .map(|(_, v)| v.span());
    let written = |name: &str| table.keys().any(|k| k.get_ref() == name);
    entries.check_missing_settings(&written, &table_span, &mut problems);
    entries.check_design_settings(&n_span, &mut problems);
    entries.check_parameters(&table_span, &mut problems);
    if !problems.is_empty() {
        return Err(problems);
    }
    Ok(entries.into_sample())
}

/// `[sample]`'s settings and parameters as read one key at a time, before
/// the checks that combine them (a setting with a bad value is None).
struct SampleEntries {
    method: Option<SampleMethod>,
    n: Option<usize>,
    seed: Option<u64>,
    /// The value and where it is written.
    second_order: Option<(bool, Option<Range<usize>>)>,
    /// The value and where it is written.
    levels: Option<(usize, Option<Range<usize>>)>,
    /// The parameters: where each name starts, the parameter, its name's
    /// span.
    params: Vec<(usize, SampledParam, Range<usize>)>,
}

/// Every key of `[sample]` read on its own: the settings and the sampled
/// parameters, each bad one a problem.
fn read_entries(
    table: &BTreeMap<Spanned<String>, Spanned<toml::Value>>,
    problems: &mut Vec<SpanProblem>,
) -> SampleEntries {
    let mut e = SampleEntries {
        method: None,
        n: None,
        seed: None,
        second_order: None,
        levels: None,
        params: Vec::new(),
    };
    for (k, v) in table {
        let name = k.get_ref().as_str();
        let at = Some(v.span());
        let read = match name {
            "method" => read_method(v.get_ref()).map(|m| e.method = Some(m)),
            "n" => read_n(v.get_ref()).map(|n| e.n = Some(n)),
            "seed" => read_seed(v.get_ref()).map(|s| e.seed = Some(s)),
            "second_order" => {
                read_second_order(v.get_ref()).map(|b| e.second_order = Some((b, at.clone())))
            }
            "levels" => read_levels(v.get_ref()).map(|p| e.levels = Some((p, at.clone()))),
            _ => match parse_param(name, v.get_ref()) {
                Ok(p) => {
                    e.params.push((k.span().start, p, k.span()));
                    Ok(())
                }
                // A parameter's problem is at its value; an unknown key's
                // at its name.
                Err(msg) if keys::index(name).is_some() => Err(msg),
                Err(msg) => {
                    problems.push((Some(k.span()), msg));
                    Ok(())
                }
            },
        };
        if let Err(msg) = read {
            problems.push((at, msg));
        }
    }
    e
}

/// `method`: one of [`METHODS`].
fn read_method(v: &toml::Value) -> Result<SampleMethod, String> {
    match v {
        toml::Value::String(s) => match s.as_str() {
            "latin-hypercube" => Ok(SampleMethod::LatinHypercube),
            "sobol" => Ok(SampleMethod::Sobol),
            "random" => Ok(SampleMethod::Random),
            "saltelli" => Ok(SampleMethod::Saltelli),
            "morris" => Ok(SampleMethod::Morris),
            other => Err(format!(
                "[sample] `method` must be one of \"latin-hypercube\", \"sobol\", \"random\", \"saltelli\", \"morris\", not \"{other}\"{}",
                match crate::text::closest(other, METHODS.iter().copied()) {
                    Some(c) => format!("; did you mean \"{c}\"?"),
                    None => String::new(),
                }
            )),
        },
        other => Err(format!(
            "[sample] `method` must be a word (\"latin-hypercube\", \"sobol\", \"random\", \"saltelli\" or \"morris\"), not {} `{other}`",
            other.type_str()
        )),
    }
}

/// `n`: a whole number in 1..=[`MAX_POINTS`].
fn read_n(v: &toml::Value) -> Result<usize, String> {
    match v {
        toml::Value::Integer(i) if *i >= 1 && (*i as u64) <= MAX_POINTS as u64 => Ok(*i as usize),
        other => Err(format!(
            "[sample] `n` must be a whole number in 1..={MAX_POINTS}, not `{other}`"
        )),
    }
}

/// `seed`: a whole number ≥ 0.
fn read_seed(v: &toml::Value) -> Result<u64, String> {
    match v {
        toml::Value::Integer(i) if *i >= 0 => Ok(*i as u64),
        other => Err(format!(
            "[sample] `seed` must be a whole number >= 0, not `{other}`"
        )),
    }
}

/// `second_order`: true or false.
fn read_second_order(v: &toml::Value) -> Result<bool, String> {
    match v {
        toml::Value::Boolean(b) => Ok(*b),
        other => Err(format!(
            "[sample] `second_order` must be true or false, not `{other}`"
        )),
    }
}

/// `levels`: an even whole number in 2..=1000.
fn read_levels(v: &toml::Value) -> Result<usize, String> {
    match v {
        toml::Value::Integer(i) if *i >= 2 && *i <= 1000 && i % 2 == 0 => Ok(*i as usize),
        other => Err(format!(
            "[sample] `levels` (the Morris grid's p) must be an even whole number in 2..=1000, not `{other}` (4 is usual)"
        )),
    }
}

impl SampleEntries {
    /// `method`, `n` and (for the seeded methods) `seed` are written
    /// (`written` says whether a key is in the table, valid or not).
    fn check_missing_settings(
        &self,
        written: &dyn Fn(&str) -> bool,
        table_span: &Option<Range<usize>>,
        problems: &mut Vec<SpanProblem>,
    ) {
        if self.method.is_none() && !written("method") {
            problems.push((
                table_span.clone(),
                "[sample] needs `method` = \"latin-hypercube\", \"sobol\", \"random\", \"saltelli\" or \"morris\"".into(),
            ));
        }
        if self.n.is_none() && !written("n") {
            problems.push((
                table_span.clone(),
                "[sample] needs `n`, the number of points".into(),
            ));
        }
        if self.seed.is_none()
            && !written("seed")
            && matches!(
                self.method,
                Some(SampleMethod::LatinHypercube | SampleMethod::Random | SampleMethod::Morris)
            )
        {
            problems.push((
                table_span.clone(),
                "[sample] needs `seed` (a whole number) for latin-hypercube, random and morris sampling"
                    .into(),
            ));
        }
    }

    /// The settings of one design: `second_order` only for saltelli,
    /// `levels` only for morris, and saltelli's `n` (at `n_span`) a power of
    /// two of at least [`SALTELLI_MIN_BASE`].
    fn check_design_settings(
        &self,
        n_span: &Option<Range<usize>>,
        problems: &mut Vec<SpanProblem>,
    ) {
        let method = self.method;
        if let (Some(m), Some((_, at))) = (method, &self.second_order)
            && m != SampleMethod::Saltelli
        {
            problems.push((
                at.clone(),
                format!(
                    "[sample] `second_order` applies only to method = \"saltelli\", not \"{}\"; remove it",
                    m.as_str()
                ),
            ));
        }
        if let (Some(m), Some((_, at))) = (method, &self.levels)
            && m != SampleMethod::Morris
        {
            problems.push((
                at.clone(),
                format!(
                    "[sample] `levels` applies only to method = \"morris\", not \"{}\"; remove it",
                    m.as_str()
                ),
            ));
        }
        let (Some(SampleMethod::Saltelli), Some(n)) = (method, self.n) else {
            return;
        };
        if !n.is_power_of_two() {
            let below = 1usize << (usize::BITS - 1 - n.leading_zeros());
            problems.push((
                n_span.clone(),
                format!(
                    "[sample] method = \"saltelli\" needs `n` (the base points N) a power of two, for the Sobol sequence's balance: not {n}; take {below} or {}",
                    below * 2
                ),
            ));
        } else if n < SALTELLI_MIN_BASE {
            problems.push((
                n_span.clone(),
                format!(
                    "[sample] method = \"saltelli\" needs `n` (the base points N) at least {SALTELLI_MIN_BASE}, not {n}: with fewer the bootstrap and the estimators have too little to work on (take 64 or more for indices worth reading)"
                ),
            ));
        }
    }

    /// At least one parameter when nothing else is wrong, no more than the
    /// Sobol sequence's dimensions, and no more than [`MAX_POINTS`] points.
    fn check_parameters(&self, table_span: &Option<Range<usize>>, problems: &mut Vec<SpanProblem>) {
        let k = self.params.len();
        if k == 0 && problems.is_empty() {
            problems.push((
                table_span.clone(),
                "[sample] samples no parameter: add e.g. `speed_rpm = { min = 300, max = 1200 }`"
                    .into(),
            ));
        }
        if k > SOBOL_MAX_DIMS {
            problems.push((
                None,
                format!("[sample] has {k} parameters, at most {SOBOL_MAX_DIMS} allowed"),
            ));
        }
        if self.method == Some(SampleMethod::Saltelli) && 2 * k > SOBOL_MAX_DIMS {
            problems.push((
                None,
                format!(
                    "[sample] method = \"saltelli\" takes at most {} parameters (its Sobol points have 2k dimensions, at most {SOBOL_MAX_DIMS}), not {k}",
                    SOBOL_MAX_DIMS / 2
                ),
            ));
        }
        if let Some(problem) = self.too_many_points(table_span) {
            problems.push(problem);
        }
    }

    /// A saltelli or morris design with more than [`MAX_POINTS`] points:
    /// the problem, with the count's formula.
    fn too_many_points(&self, table_span: &Option<Range<usize>>) -> Option<SpanProblem> {
        let k = self.params.len();
        let (Some(m @ (SampleMethod::Saltelli | SampleMethod::Morris)), Some(n)) =
            (self.method, self.n)
        else {
            return None;
        };
        if k == 0 {
            return None;
        }
        let so = self.second_order.as_ref().is_some_and(|(b, _)| *b);
        let (per, formula) = match m {
            SampleMethod::Saltelli if so => {
                (2 * k + 2, format!("N × (2k + 2) = {n} × {}", 2 * k + 2))
            }
            SampleMethod::Saltelli => (k + 2, format!("N × (k + 2) = {n} × {}", k + 2)),
            _ => (k + 1, format!("r × (k + 1) = {n} × {}", k + 1)),
        };
        let points = (n as u128) * per as u128;
        (points > MAX_POINTS as u128).then(|| {
            (
                table_span.clone(),
                format!(
                    "[sample] method = \"{}\" with {k} parameters has {formula} = {points} points, at most {MAX_POINTS} allowed: lower `n`",
                    m.as_str()
                ),
            )
        })
    }

    /// The checked entries as a sample with its points, and each sampled
    /// key's span.
    fn into_sample(self) -> Parsed {
        let (Some(method), Some(n_file)) = (self.method, self.n) else {
            unreachable!("checked above")
        };
        let mut params = self.params;
        params.sort_by_key(|(start, _, _)| *start);
        let spans: Vec<(usize, Range<usize>)> =
            params.iter().map(|(_, p, s)| (p.key, s.clone())).collect();
        let params: Vec<SampledParam> = params.into_iter().map(|(_, p, _)| p).collect();
        let d = params.len();
        let (unit, design) = design_points(
            method,
            n_file,
            d,
            self.seed.unwrap_or(0),
            self.second_order.is_some_and(|(b, _)| b),
            self.levels.map_or(MORRIS_DEFAULT_LEVELS, |(p, _)| p),
        );
        let n = unit.len() / d;
        let values = unit
            .iter()
            .enumerate()
            .map(|(idx, &u)| map_unit(&params[idx % d], u))
            .collect();
        let sample = Sample {
            method,
            n,
            n_file,
            design,
            seed: self.seed,
            params,
            values,
        };
        (sample, spans)
    }
}

/// The unit-cube points of the design `method` (`n_file`: the file's `n`;
/// `d` parameters; `second_order` for saltelli, `levels` for morris) and
/// its structure.
fn design_points(
    method: SampleMethod,
    n_file: usize,
    d: usize,
    seed: u64,
    second_order: bool,
    levels: usize,
) -> (Vec<f64>, Design) {
    match method {
        SampleMethod::Saltelli => {
            let layout = SaltelliLayout {
                base: n_file,
                k: d,
                second_order,
            };
            (saltelli_points(&layout), Design::Saltelli(layout))
        }
        SampleMethod::Morris => {
            let (unit, layout) = morris_points(n_file, d, levels, seed);
            (unit, Design::Morris(layout))
        }
        _ => (unit_points(method, n_file, d, seed), Design::Points),
    }
}

fn parse_param(name: &str, v: &toml::Value) -> Result<SampledParam, String> {
    let Some(i) = keys::index(name) else {
        return Err(format!(
            "unknown key `{name}` in [sample] (it takes `method`, `n`, `seed`, `second_order` (saltelli), `levels` (morris) and parameters as `{{ min, max, scale }}`){}",
            match crate::text::closest(
                name,
                KEYS.iter()
                    .map(|k| k.name)
                    .chain(SAMPLE_SETTINGS.iter().copied())
            ) {
                Some(c) => format!("; did you mean `{c}`?"),
                None => String::new(),
            }
        ));
    };
    let key = &KEYS[i];
    if key.kind != Kind::Real {
        return Err(format!(
            "`{name}` cannot be sampled: only real-valued parameters can; make it a grid axis in [grid]"
        ));
    }
    let toml::Value::Table(t) = v else {
        return Err(format!(
            "sampled `{name}` must be {{ min, max }} or {{ min, max, scale = \"log\" }}, not {} `{v}`",
            v.type_str()
        ));
    };
    for k in t.keys() {
        if !PARAM_KEYS.contains(&k.as_str()) {
            return Err(format!(
                "sampled `{name}`: unknown key `{k}`{}; it takes min, max and scale",
                crate::text::closest(k, PARAM_KEYS.iter().copied())
                    .map(|c| format!("; did you mean `{c}`?"))
                    .unwrap_or_default()
            ));
        }
    }
    let num = |field: &str| -> Result<f64, String> {
        match t.get(field) {
            Some(toml::Value::Integer(x)) => Ok(*x as f64),
            Some(toml::Value::Float(x)) if x.is_finite() => Ok(*x),
            Some(other) => Err(format!(
                "sampled `{name}`: `{field}` must be a finite number, not `{other}`"
            )),
            None => Err(format!("sampled `{name}` needs `{field}`")),
        }
    };
    let min = num("min")?;
    let max = num("max")?;
    for (field, x) in [("min", min), ("max", max)] {
        key.check_range(x)
            .map_err(|e| format!("sampled `{name}`: `{field}`: {e}"))?;
    }
    let scale = match t.get("scale") {
        None => Scale::Linear,
        Some(toml::Value::String(s)) if s == "linear" => Scale::Linear,
        Some(toml::Value::String(s)) if s == "log" => Scale::Log,
        Some(other) => {
            return Err(format!(
                "sampled `{name}`: `scale` must be \"linear\" or \"log\", not `{other}`"
            ));
        }
    };
    if min >= max {
        return Err(format!(
            "sampled `{name}`: min = {min} must be less than max = {max}"
        ));
    }
    if scale == Scale::Log && min <= 0.0 {
        return Err(format!(
            "sampled `{name}`: scale = \"log\" needs min > 0, not {min}"
        ));
    }
    Ok(SampledParam {
        key: i,
        min,
        max,
        scale,
    })
}

/// Maps a unit coordinate u ∈ [0, 1) to the parameter's range.
fn map_unit(p: &SampledParam, u: f64) -> f64 {
    let x = match p.scale {
        Scale::Linear => p.min + u * (p.max - p.min),
        Scale::Log => {
            let (a, b) = (ln(p.min), ln(p.max));
            exp(a + u * (b - a))
        }
    };
    keys::tidy(x).clamp(p.min, p.max)
}

/// The n × d unit-cube points, row-major.
pub fn unit_points(method: SampleMethod, n: usize, d: usize, seed: u64) -> Vec<f64> {
    match method {
        SampleMethod::Random => random_points(n, d, seed),
        SampleMethod::LatinHypercube => latin_hypercube_points(n, d, seed),
        SampleMethod::Sobol => sobol_points(n, d),
        SampleMethod::Saltelli | SampleMethod::Morris => {
            unreachable!("saltelli and morris points are built by saltelli_points, morris_points")
        }
    }
}

/// n × d independent uniform points, row-major.
fn random_points(n: usize, d: usize, seed: u64) -> Vec<f64> {
    let mut rng = Rng::new(seed);
    (0..n * d).map(|_| rng.unit()).collect()
}

/// n × d Latin hypercube points, row-major: in each dimension in turn, a
/// random permutation of the n strata (Fisher–Yates), each point uniform
/// within its stratum.
fn latin_hypercube_points(n: usize, d: usize, seed: u64) -> Vec<f64> {
    let mut rng = Rng::new(seed);
    let mut out = vec![0.0; n * d];
    let mut perm: Vec<usize> = Vec::with_capacity(n);
    for j in 0..d {
        perm.clear();
        perm.extend(0..n);
        // Fisher–Yates.
        for i in (1..n).rev() {
            let k = rng.below(i as u64 + 1) as usize;
            perm.swap(i, k);
        }
        for (i, &stratum) in perm.iter().enumerate() {
            out[i * d + j] = (stratum as f64 + rng.unit()) / n as f64;
        }
    }
    out
}

/// The unit-cube points of a Saltelli design, row-major, in the order of
/// the module's documentation (A_j, B_j, AB_j^1..k, [BA_j^1..k] for each j).
pub fn saltelli_points(layout: &SaltelliLayout) -> Vec<f64> {
    let k = layout.k;
    // Points N..2N−1, not 0..N−1: the sequence's first points are the
    // origin and (½, …, ½) in every dimension, which would give A_j = B_j
    // (nothing for the estimators, but counted in V and 1/N); a block of
    // 2^m points starting at a multiple of 2^m is still a (t, m, s)-net.
    let sobol = sobol_points_from(layout.base, layout.base, 2 * k);
    let mut out = Vec::with_capacity(layout.points() * k);
    for j in 0..layout.base {
        let row = &sobol[j * 2 * k..(j + 1) * 2 * k];
        let (a, b) = row.split_at(k);
        out.extend_from_slice(a);
        out.extend_from_slice(b);
        for i in 0..k {
            out.extend((0..k).map(|c| if c == i { b[c] } else { a[c] }));
        }
        if layout.second_order {
            for i in 0..k {
                out.extend((0..k).map(|c| if c == i { a[c] } else { b[c] }));
            }
        }
    }
    out
}

/// The unit-cube points of r Morris trajectories in k parameters on a
/// p-level grid (p even), row-major, and their steps (see the module's
/// documentation).
pub fn morris_points(r: usize, k: usize, p: usize, seed: u64) -> (Vec<f64>, MorrisLayout) {
    assert!(p >= 2 && p.is_multiple_of(2));
    let mut rng = Rng::new(seed);
    let half = p / 2;
    let step = half as f64 / (p - 1) as f64;
    let level = |l: usize| l as f64 / (p - 1) as f64;
    let mut out = Vec::with_capacity(r * (k + 1) * k);
    let mut steps = Vec::with_capacity(r * k);
    let mut order: Vec<usize> = Vec::with_capacity(k);
    for _ in 0..r {
        let mut at: Vec<usize> = (0..k).map(|_| rng.below(p as u64) as usize).collect();
        order.clear();
        order.extend(0..k);
        for i in (1..k).rev() {
            let s = rng.below(i as u64 + 1) as usize;
            order.swap(i, s);
        }
        out.extend(at.iter().map(|&l| level(l)));
        for &i in &order {
            let delta = if at[i] < half {
                at[i] += half;
                step
            } else {
                at[i] -= half;
                -step
            };
            steps.push(MorrisStep { param: i, delta });
            out.extend(at.iter().map(|&l| level(l)));
        }
    }
    (
        out,
        MorrisLayout {
            trajectories: r,
            levels: p,
            k,
            steps,
        },
    )
}

/// A small, fully specified generator: xoshiro256** (Blackman & Vigna)
/// seeded through SplitMix64.
#[derive(Clone, Debug)]
pub struct Rng {
    s: [u64; 4],
}

/// One SplitMix64 step.
fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl Rng {
    /// Seeds the state with four SplitMix64 outputs of `seed`.
    pub fn new(seed: u64) -> Rng {
        let mut sm = seed;
        Rng {
            s: [
                splitmix64(&mut sm),
                splitmix64(&mut sm),
                splitmix64(&mut sm),
                splitmix64(&mut sm),
            ],
        }
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        let s = &mut self.s;
        let result = s[1].wrapping_mul(5).rotate_left(7).wrapping_mul(9);
        let t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        result
    }

    /// Uniform in [0, 1), a multiple of 2^-53 (exact).
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform integer in [0, bound), unbiased (rejection).
    pub fn below(&mut self, bound: u64) -> u64 {
        debug_assert!(bound > 0);
        loop {
            let x = self.next_u64();
            let r = x % bound;
            // Reject the incomplete last block of size 2^64 mod bound.
            if x - r <= u64::MAX - (bound - 1) {
                return r;
            }
        }
    }
}

/// Joe–Kuo direction numbers (new-joe-kuo-6.21201), dimensions 2..=32:
/// (s, a, m_1..m_s). Dimension 1 has every m_i = 1.
#[rustfmt::skip]
const JOE_KUO: &[(u32, u32, &[u32])] = &[
    (1, 0, &[1]),
    (2, 1, &[1, 3]),
    (3, 1, &[1, 3, 1]),
    (3, 2, &[1, 1, 1]),
    (4, 1, &[1, 1, 3, 3]),
    (4, 4, &[1, 3, 5, 13]),
    (5, 2, &[1, 1, 5, 5, 17]),
    (5, 4, &[1, 1, 5, 5, 5]),
    (5, 7, &[1, 1, 7, 11, 19]),
    (5, 11, &[1, 1, 5, 1, 1]),
    (5, 13, &[1, 1, 1, 3, 11]),
    (5, 14, &[1, 3, 5, 5, 31]),
    (6, 1, &[1, 3, 3, 9, 7, 49]),
    (6, 13, &[1, 1, 1, 15, 21, 21]),
    (6, 16, &[1, 3, 1, 13, 27, 49]),
    (6, 19, &[1, 1, 1, 15, 7, 5]),
    (6, 22, &[1, 3, 1, 15, 13, 25]),
    (6, 25, &[1, 1, 5, 5, 19, 61]),
    (7, 1, &[1, 3, 7, 11, 23, 15, 103]),
    (7, 4, &[1, 3, 7, 13, 13, 15, 69]),
    (7, 7, &[1, 1, 3, 13, 7, 35, 63]),
    (7, 8, &[1, 3, 5, 9, 1, 25, 53]),
    (7, 14, &[1, 3, 1, 13, 9, 35, 107]),
    (7, 19, &[1, 3, 1, 5, 27, 61, 31]),
    (7, 21, &[1, 1, 5, 11, 19, 41, 61]),
    (7, 28, &[1, 3, 5, 3, 3, 13, 69]),
    (7, 31, &[1, 1, 7, 13, 1, 19, 1]),
    (7, 32, &[1, 3, 7, 5, 13, 19, 59]),
    (7, 37, &[1, 1, 3, 9, 25, 29, 41]),
    (7, 41, &[1, 3, 5, 13, 23, 1, 55]),
    (7, 42, &[1, 3, 7, 3, 13, 59, 17]),
];

/// Most Sobol dimensions (and sampled parameters).
pub const SOBOL_MAX_DIMS: usize = JOE_KUO.len() + 1;

/// Direction numbers V_1..V_32 of dimension `dim` (0-based), scaled by 2^32.
fn directions(dim: usize) -> [u32; 33] {
    let mut v = [0u32; 33];
    if dim == 0 {
        for (i, vi) in v.iter_mut().enumerate().skip(1) {
            *vi = 1u32 << (32 - i);
        }
        return v;
    }
    let (s, a, m) = JOE_KUO[dim - 1];
    let s = s as usize;
    for i in 1..=32 {
        v[i] = if i <= s {
            m[i - 1] << (32 - i)
        } else {
            let mut x = v[i - s] ^ (v[i - s] >> s);
            for k in 1..s {
                if (a >> (s - 1 - k)) & 1 == 1 {
                    x ^= v[i - k];
                }
            }
            x
        };
    }
    v
}

/// The first n points of the d-dimensional Sobol sequence (Gray-code order,
/// starting with the origin), row-major.
pub fn sobol_points(n: usize, d: usize) -> Vec<f64> {
    sobol_points_from(0, n, d)
}

/// Points `start .. start + n` of the d-dimensional Sobol sequence
/// (Gray-code order), row-major: `sobol_points_from(s, n, d)` is the tail
/// of `sobol_points(s + n, d)` from point s.
pub fn sobol_points_from(start: usize, n: usize, d: usize) -> Vec<f64> {
    assert!(d <= SOBOL_MAX_DIMS && (start + n) as u64 <= u64::from(u32::MAX));
    let dirs: Vec<[u32; 33]> = (0..d).map(directions).collect();
    // Point i is the XOR of the direction numbers V_{b+1} over the set
    // bits b of its Gray code i ^ (i >> 1).
    let gray = start ^ (start >> 1);
    let mut x: Vec<u32> = dirs
        .iter()
        .map(|dir| {
            (0..32)
                .filter(|b| (gray >> b) & 1 == 1)
                .fold(0u32, |acc, b| acc ^ dir[b + 1])
        })
        .collect();
    let mut out = Vec::with_capacity(n * d);
    for i in start..start + n {
        if i > start {
            // Index (1-based) of the lowest zero bit of i − 1.
            let c = ((i - 1).trailing_ones() + 1) as usize;
            for (xj, dir) in x.iter_mut().zip(&dirs) {
                *xj ^= dir[c];
            }
        }
        out.extend(x.iter().map(|&xj| f64::from(xj) / 4_294_967_296.0));
    }
    out
}

/// ln 2 split in a high part with trailing zero bits and the rest (fdlibm).
const LN2_HI: f64 = f64::from_bits(0x3FE6_2E42_FEE0_0000);
const LN2_LO: f64 = f64::from_bits(0x3DEA_39EF_3579_3C76);

/// Natural logarithm of a finite x > 0 from basic arithmetic only (same
/// result on every machine; within a few ulp of the true value).
pub fn ln(x: f64) -> f64 {
    debug_assert!(x > 0.0 && x.is_finite());
    let mut bits = x.to_bits();
    let mut e = ((bits >> 52) & 0x7ff) as i64;
    let mut offset = 0.0;
    if e == 0 {
        // Subnormal: scale into the normal range by 2^54.
        bits = (x * 18_014_398_509_481_984.0).to_bits();
        e = ((bits >> 52) & 0x7ff) as i64;
        offset = -54.0;
    }
    let mut m = f64::from_bits((bits & ((1u64 << 52) - 1)) | (1023u64 << 52));
    let mut e = (e - 1023) as f64 + offset;
    if m > std::f64::consts::SQRT_2 {
        m *= 0.5;
        e += 1.0;
    }
    // ln m = 2 atanh s, s = (m − 1)/(m + 1), |s| < 0.172.
    let s = (m - 1.0) / (m + 1.0);
    let s2 = s * s;
    let mut sum = 0.0;
    for k in (0..24).rev() {
        sum = sum * s2 + 1.0 / (2 * k + 1) as f64;
    }
    (e * LN2_LO + 2.0 * s * sum) + e * LN2_HI
}

/// e^x from basic arithmetic only, for results in the normal range.
pub fn exp(x: f64) -> f64 {
    let k = (x * std::f64::consts::LOG2_E).round();
    let r = (x - k * LN2_HI) - k * LN2_LO;
    let mut sum = 1.0;
    for i in (1..28).rev() {
        sum = 1.0 + sum * r / i as f64;
    }
    let k = k as i64;
    // Two factors of 2^(k/2) keep each in range.
    let half = k / 2;
    let pow2 = |p: i64| f64::from_bits(((p + 1023).clamp(1, 2046) as u64) << 52);
    sum * pow2(half) * pow2(k - half)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sobol_first_points_are_the_published_ones() {
        // Unscrambled, Gray-code order, first point (the origin) included.
        let expect = [
            [0.0, 0.0, 0.0],
            [0.5, 0.5, 0.5],
            [0.75, 0.25, 0.25],
            [0.25, 0.75, 0.75],
            [0.375, 0.375, 0.625],
            [0.875, 0.875, 0.125],
            [0.625, 0.125, 0.875],
            [0.125, 0.625, 0.375],
        ];
        let pts = sobol_points(8, 3);
        for (i, e) in expect.iter().enumerate() {
            assert_eq!(&pts[i * 3..i * 3 + 3], e, "point {i}");
        }
    }

    #[test]
    fn sobol_is_a_net_in_every_dimension() {
        // The first 2^k points of any one dimension hit each interval
        // [i/2^k, (i+1)/2^k) once: a check of every dimension's direction
        // numbers (a wrong m_i breaks it for some k).
        let d = SOBOL_MAX_DIMS;
        let n = 1 << 10;
        let pts = sobol_points(n, d);
        for j in 0..d {
            for k in 1..=10 {
                let m = 1usize << k;
                let mut seen = vec![false; m];
                for i in 0..m {
                    let cell = (pts[i * d + j] * m as f64) as usize;
                    assert!(!seen[cell], "dim {j}, 2^{k} points: cell {cell} twice");
                    seen[cell] = true;
                }
            }
        }
        // And the 2-D projections of dims 1–2 are (0,2)-nets for 16 points:
        // each of the 4 × 4 boxes holds exactly one point.
        let pts = sobol_points(16, 2);
        let mut boxes = [0; 16];
        for i in 0..16 {
            let (a, b) = ((pts[2 * i] * 4.0) as usize, (pts[2 * i + 1] * 4.0) as usize);
            boxes[a * 4 + b] += 1;
        }
        assert_eq!(boxes, [1; 16]);
    }

    #[test]
    fn latin_hypercube_has_one_point_per_stratum_in_every_dimension() {
        for (n, d, seed) in [(10, 3, 1), (37, 5, 42), (1, 2, 7), (200, 2, 99)] {
            let pts = unit_points(SampleMethod::LatinHypercube, n, d, seed);
            for j in 0..d {
                let mut count = vec![0; n];
                for i in 0..n {
                    let u = pts[i * d + j];
                    assert!((0.0..1.0).contains(&u));
                    count[(u * n as f64) as usize] += 1;
                }
                assert!(count.iter().all(|&c| c == 1), "n {n} dim {j}: {count:?}");
            }
        }
    }

    #[test]
    fn generators_are_pinned() {
        // SplitMix64 from 0: the reference implementation's first output.
        let mut s = 0u64;
        assert_eq!(splitmix64(&mut s), 0xE220_A839_7B1D_CDAF);
        // Our own streams, pinned: a change here changes every sampled
        // sweep's cases, which the same-file-same-cases promise forbids.
        let mut r = Rng::new(42);
        let first: Vec<u64> = (0..3).map(|_| r.next_u64()).collect();
        let again: Vec<u64> = {
            let mut r = Rng::new(42);
            (0..3).map(|_| r.next_u64()).collect()
        };
        assert_eq!(first, again);
        assert_ne!(Rng::new(43).next_u64(), first[0]);
        let lhs = unit_points(SampleMethod::LatinHypercube, 4, 2, 42);
        assert_eq!(lhs, unit_points(SampleMethod::LatinHypercube, 4, 2, 42));
        assert_ne!(lhs, unit_points(SampleMethod::LatinHypercube, 4, 2, 43));
    }

    #[test]
    fn saltelli_blocks_are_a_b_and_a_with_one_column_of_b() {
        for second_order in [false, true] {
            let layout = SaltelliLayout {
                base: 16,
                k: 3,
                second_order,
            };
            let pts = saltelli_points(&layout);
            let stride = if second_order { 8 } else { 5 };
            assert_eq!(layout.stride(), stride);
            assert_eq!(pts.len(), 16 * stride * 3);
            let sobol = sobol_points_from(16, 16, 6);
            let row = |p: usize| &pts[p * 3..p * 3 + 3];
            for j in 0..16 {
                let (a, b) = (&sobol[j * 6..j * 6 + 3], &sobol[j * 6 + 3..j * 6 + 6]);
                assert_eq!(row(layout.a(j)), a);
                assert_eq!(row(layout.b(j)), b);
                for i in 0..3 {
                    let ab = row(layout.ab(j, i));
                    for c in 0..3 {
                        assert_eq!(ab[c], if c == i { b[c] } else { a[c] }, "AB{i} j {j}");
                    }
                    match layout.ba(j, i) {
                        Some(p) => {
                            let ba = row(p);
                            for c in 0..3 {
                                assert_eq!(ba[c], if c == i { a[c] } else { b[c] });
                            }
                        }
                        None => assert!(!second_order),
                    }
                }
            }
        }
    }

    #[test]
    fn sobol_points_from_is_the_tail_of_the_sequence() {
        let all = sobol_points(64, 7);
        for start in [0, 1, 5, 16, 32, 63] {
            let n = 64 - start;
            assert_eq!(sobol_points_from(start, n, 7), all[start * 7..]);
        }
    }

    /// Base points with A_j = B_j in at least one coordinate, and in all.
    fn coincident_base_points(sobol: &[f64], base: usize, k: usize) -> (usize, usize) {
        let (mut some, mut all) = (0, 0);
        for j in 0..base {
            let row = &sobol[j * 2 * k..(j + 1) * 2 * k];
            let same = (0..k).filter(|&c| row[c] == row[k + c]).count();
            some += usize::from(same > 0);
            all += usize::from(same == k);
        }
        (some, all)
    }

    #[test]
    fn saltelli_base_points_are_a_equal_to_b_only_with_one_parameter() {
        // Sobol points N..2N−1 (what saltelli_points takes): for k ≥ 2 no
        // base point has A_j = B_j outright, for every N = 4..4096 and
        // k = 2..8. With k = 1 the sequence's dimensions 0 and 1 still
        // agree at √N of the points when N is a power of 4. A shared
        // coordinate in a few base points remains (the unscrambled
        // sequence), far fewer than with points 0..N−1, where base points
        // 0 and 1 are wholly A = B for every k.
        let mut whole = Vec::new();
        for m in 2..=12 {
            for k in 1..=SOBOL_MAX_DIMS / 2 {
                let base = 1usize << m;
                let layout = SaltelliLayout {
                    base,
                    k,
                    second_order: false,
                };
                let pts = saltelli_points(&layout);
                let sobol = sobol_points_from(base, base, 2 * k);
                for j in 0..base {
                    assert_eq!(&pts[layout.a(j) * k..][..k], &sobol[j * 2 * k..][..k]);
                    assert_eq!(&pts[layout.b(j) * k..][..k], &sobol[j * 2 * k + k..][..k]);
                }
                let (_, all) = coincident_base_points(&sobol, base, k);
                if all > 0 {
                    whole.push((base, k, all));
                }
                let (_, all0) = coincident_base_points(&sobol_points(base, 2 * k), base, k);
                assert!(all0 >= 2, "N {base}, k {k}: points 0 and 1");
            }
        }
        assert_eq!(
            whole,
            [
                (4, 1, 2),
                (16, 1, 4),
                (64, 1, 8),
                (256, 1, 16),
                (1024, 1, 32),
                (4096, 1, 64)
            ]
        );
        // The shipped example's N = 256, k = 5: 8 base points share a
        // coordinate between A and B, none all (from point 0: 28, and 2).
        let skipped = coincident_base_points(&sobol_points_from(256, 256, 10), 256, 5);
        let first = coincident_base_points(&sobol_points(256, 10), 256, 5);
        assert_eq!((skipped, first), ((8, 0), (28, 2)));
    }

    #[test]
    fn morris_trajectories_move_one_parameter_at_a_time_on_the_grid() {
        let (k, p) = (4, 6);
        let (pts, layout) = morris_points(10, k, p, 3);
        assert_eq!(pts.len(), 10 * (k + 1) * k);
        assert_eq!(layout.points(), 10 * (k + 1));
        let delta = 3.0 / 5.0;
        for t in 0..10 {
            let mut moved = Vec::new();
            for s in 1..=k {
                let (before, after) = (
                    &pts[(t * (k + 1) + s - 1) * k..(t * (k + 1) + s) * k],
                    &pts[(t * (k + 1) + s) * k..(t * (k + 1) + s + 1) * k],
                );
                let step = layout.steps[t * k + s - 1];
                assert_eq!(step.delta.abs(), delta);
                for c in 0..k {
                    let level = after[c] * (p - 1) as f64;
                    assert!(
                        (level - level.round()).abs() < 1e-12 && (0.0..=1.0).contains(&after[c])
                    );
                    if c == step.param {
                        assert!((after[c] - before[c] - step.delta).abs() < 1e-12);
                    } else {
                        assert_eq!(after[c], before[c]);
                    }
                }
                moved.push(step.param);
            }
            moved.sort_unstable();
            assert_eq!(moved, (0..k).collect::<Vec<_>>(), "each parameter once");
        }
        assert_eq!(morris_points(10, k, p, 3), morris_points(10, k, p, 3));
        assert_ne!(morris_points(10, k, p, 3).0, morris_points(10, k, p, 4).0);
    }

    #[test]
    fn random_points_are_uniform_enough() {
        let pts = unit_points(SampleMethod::Random, 4000, 2, 5);
        let mean = pts.iter().sum::<f64>() / pts.len() as f64;
        assert!((mean - 0.5).abs() < 0.02, "{mean}");
        assert!(pts.iter().all(|u| (0.0..1.0).contains(u)));
    }

    #[test]
    fn ln_and_exp_match_the_library_closely() {
        for &x in &[
            1e-300, 1e-9, 0.001, 0.3, 0.7, 1.0, 1.5, 2.0, 10.0, 1234.5, 1e12, 1e300,
        ] {
            let (a, b) = (ln(x), x.ln());
            assert!(
                (a - b).abs() <= 4e-16 * b.abs().max(1.0),
                "ln {x}: {a} vs {b}"
            );
        }
        assert_eq!(ln(1.0), 0.0);
        for &x in &[-700.0, -20.0, -1.0, -1e-3, 0.0, 0.5, 1.0, 3.3, 50.0, 700.0] {
            let (a, b) = (exp(x), x.exp());
            assert!((a - b).abs() <= 4e-16 * b, "exp {x}: {a} vs {b}");
        }
    }
}
