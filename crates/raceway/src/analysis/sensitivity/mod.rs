//! `raceway sensitivity RESULTS`: global sensitivity indices of a results
//! folder whose sweep is a Saltelli or Morris design (`[sample] method =
//! "saltelli"` or `"morris"`, see [`crate::sweep::sample`]).
//!
//! The design is read from the folder itself: the manifest carries the
//! sweep file's text, which is parsed again, so the sampler's documented
//! point order maps each `case_id` to its role (A_j, B_j, AB_j^i, BA_j^i;
//! or trajectory t, step s). Nothing else of the run is needed, so a folder
//! merged from shards gives the same indices as one run.
//!
//! A base point (or trajectory) is used for a feature only when every one
//! of its cases is in the folder, ok, and has a finite value of the
//! feature; the others are left out, and said so with their count. The
//! estimators are in [`estimate`] (no bearings, no files); [`output`]
//! writes `sensitivity.json`, `sensitivity.parquet` and the bar charts.

pub mod estimate;
pub mod output;

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use anyhow::Context;
use raceway_core::FEATURE_COLUMNS;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Refusal};
use crate::store::folder::Results;
use crate::store::manifest::Manifest;
use crate::sweep::Sweep;
use crate::sweep::keys::{KEYS, Value};
use crate::sweep::sample::{Design, MorrisLayout, SaltelliLayout, Sample};

use estimate::{Blocks, pairs};

/// `return Err(`[`Error::InvalidArgument`]`)` of the option `arg`, the message `format!`ted.
macro_rules! invalid {
    ($arg:expr; $($fmt:tt)*) => {
        return Err(Error::invalid_argument($arg, format!($($fmt)*)))
    };
}

/// `return Err(`[`Error::Refused`]`)` of the folder `dir` for `reason`,
/// the message `format!`ted.
macro_rules! refuse {
    ($dir:expr, $reason:expr; $($arg:tt)*) => {
        return Err(Error::refused($dir, $reason, format!($($arg)*)))
    };
}

/// The features analysed when none is named: the BPFO line, the envelope
/// line, kurtosis and rms.
pub const DEFAULT_FEATURES: [&str; 4] = [
    "bpfo_peak_amp_ms2",
    "env_bpfo_amp_ms2sq",
    "kurtosis",
    "rms_ms2",
];
/// Bootstrap resamples when not given.
pub const DEFAULT_BOOTSTRAP: usize = 1000;
/// The intervals' confidence level.
pub const CONFIDENCE: f64 = 0.95;
/// The bootstrap's seed when not given.
pub const DEFAULT_SEED: u64 = 0;

/// The most memory the bootstrap may hold: its replicates (8 bytes per
/// resample and index of a feature), bytes.
pub const MAX_BOOTSTRAP_BYTES: u64 = 1 << 30;
/// The longest the bootstrap may take by its estimate, s.
pub const MAX_BOOTSTRAP_S: f64 = 600.0;
/// Estimated CPU time per term of a resample (one base point's outputs in
/// one index), ns: a round figure for a few floating-point operations and
/// a random read (not calibrated; the memory bound is the one that binds
/// for the shipped designs).
const NS_PER_TERM: f64 = 1.0;
/// The bootstrap's estimate is told when it is above this, s.
const SAY_BOOTSTRAP_AFTER_S: f64 = 2.0;

/// What the bootstrap of `features` features of a design will hold and
/// take: (bytes, seconds), from `rounds` resamples of `groups` base points
/// (trajectories), `indices` indices per feature with an interval and
/// `terms` terms per base point and resample.
fn bootstrap_cost(
    rounds: usize,
    groups: usize,
    indices: usize,
    terms: usize,
    features: usize,
) -> (u64, f64) {
    // The replicates, one column per index, and the sorted copy of one.
    let bytes = (rounds as u64)
        .saturating_mul(indices as u64 + 1)
        .saturating_mul(8)
        .saturating_add(groups as u64 * 8);
    let seconds =
        rounds as f64 * groups as f64 * terms as f64 * features as f64 * NS_PER_TERM / 1e9;
    (bytes, seconds)
}

/// Refuses a bootstrap above [`MAX_BOOTSTRAP_BYTES`] or
/// [`MAX_BOOTSTRAP_S`] by its estimate, with the figures and the largest
/// `--bootstrap` that fits; tells the estimate of a long one
/// ([`crate::events::Note::BootstrapAhead`]).
fn check_bootstrap(
    rounds: usize,
    (groups, what): (usize, &str),
    indices: usize,
    terms: usize,
    features: usize,
) -> crate::error::Result<()> {
    let (bytes, seconds) = bootstrap_cost(rounds, groups, indices, terms, features);
    if bytes > MAX_BOOTSTRAP_BYTES || seconds > MAX_BOOTSTRAP_S {
        // What one more resample adds (the resample itself is fixed).
        let per_round = (indices as u64 + 1) * 8;
        let (_, one_s) = bootstrap_cost(1, groups, indices, terms, features);
        let by_memory = MAX_BOOTSTRAP_BYTES.saturating_sub(groups as u64 * 8) / per_round;
        let by_time = (MAX_BOOTSTRAP_S / one_s.max(1e-300)) as u64;
        let fits = by_memory.min(by_time);
        invalid!(
            "--bootstrap";
            "--bootstrap {rounds}: the intervals would hold about {} of resampled indices \
             ({rounds} resamples × ({} + a sorted copy) × 8 bytes) and take about {} (an \
             estimate: {} × {groups} \
             {}), more than the bound of {} and {}; nothing was written. To fix it, take \
             --bootstrap {fits} or fewer (1000 to 10 000 resamples read a 95 % interval to \
             2 or 3 digits), or fewer --feature columns",
            crate::text::fmt_bytes(bytes),
            crate::text::count(indices, "index", "indices"),
            crate::text::fmt_duration(seconds),
            crate::text::count(features, "feature", "features"),
            what,
            crate::text::fmt_bytes(MAX_BOOTSTRAP_BYTES),
            crate::text::fmt_duration(MAX_BOOTSTRAP_S),
        );
    }
    if seconds > SAY_BOOTSTRAP_AFTER_S {
        crate::events::ProcessSink::note(crate::events::Note::BootstrapAhead {
            resamples: rounds,
            features,
            seconds,
            bytes,
        });
    }
    Ok(())
}

/// What `raceway sensitivity` is asked.
#[derive(Clone, Debug)]
pub struct Options {
    /// The results folder.
    pub dir: PathBuf,
    /// The features (empty: [`DEFAULT_FEATURES`]).
    pub features: Vec<String>,
    /// Bootstrap resamples (0: no intervals).
    pub bootstrap: usize,
    /// The bootstrap's seed.
    pub seed: u64,
}

/// One index of one feature, as written to `sensitivity.json` and
/// `sensitivity.parquet`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct IndexRow {
    /// The parameter (sweep key).
    pub parameter: String,
    /// The second parameter of a second-order index.
    pub parameter_2: Option<String>,
    /// `S1`, `ST`, `S2` (Sobol) or `mu`, `mu_star`, `sigma` (Morris).
    pub kind: String,
    /// The estimate (None: not defined, e.g. the feature does not vary).
    pub value: Option<f64>,
    /// Lower bound of the bootstrap interval.
    pub ci_low: Option<f64>,
    /// Upper bound.
    pub ci_high: Option<f64>,
}

/// The indices of one feature.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FeatureIndices {
    /// The feature column.
    pub feature: String,
    /// Its unit.
    pub unit: String,
    /// Base points (or trajectories) used.
    pub groups_used: usize,
    /// Base points (or trajectories) left out (a case failed, missing, or
    /// its value not finite).
    pub groups_excluded: usize,
    /// Bootstrap resamples left out of the intervals (Saltelli: a resample
    /// with no variance).
    #[serde(default)]
    pub bootstrap_dropped: usize,
    /// Why there are no indices, when there are none.
    pub note: Option<String>,
    /// The indices.
    pub indices: Vec<IndexRow>,
}

/// `sensitivity.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Sensitivity {
    /// The sweep's name.
    pub sweep_name: String,
    /// sha256 of the sweep file.
    pub sweep_sha256: String,
    /// The run the indices were computed from (the results folder's
    /// manifest `run_id`): a reader that finds another run's file knows it
    /// is stale. Absent in files of raceway before run ids.
    #[serde(default)]
    pub run_id: Option<String>,
    /// `saltelli` or `morris`.
    pub method: String,
    /// The sample's settings (`summary.json`'s `sample`).
    pub design: serde_json::Value,
    /// The parameters, in the design's order.
    pub parameters: Vec<String>,
    /// Bootstrap resamples (0: no intervals).
    pub bootstrap: usize,
    /// The intervals' confidence level.
    pub confidence: f64,
    /// The bootstrap's seed.
    pub seed: u64,
    /// Cases of the design.
    pub cases: usize,
    /// Of those, failed.
    pub failed_cases: usize,
    /// Of those, not in the folder.
    pub missing_cases: usize,
    /// Base points (Saltelli) or trajectories (Morris).
    pub groups: usize,
    /// Per feature.
    pub features: Vec<FeatureIndices>,
    /// Warnings (left-out cases), one line each.
    pub warnings: Vec<String>,
}

/// The sweep a results folder was run from, parsed again from its manifest.
pub fn folder_sweep(dir: &Path) -> crate::error::Result<Sweep> {
    let m = Manifest::read(dir)?.with_context(|| {
        format!(
            "{} has no manifest.json: is it a results folder of `raceway run`?",
            dir.display()
        )
    })?;
    recorded_sweep(dir, &m)
}

/// The sweep the manifest `m` of the folder `dir` records.
fn recorded_sweep(dir: &Path, m: &Manifest) -> crate::error::Result<Sweep> {
    Sweep::parse(&m.sweep_file, &m.sweep_text)
        .map_err(|e| e.in_context(format!("parsing the sweep recorded in {}", dir.display())))
}

/// The folder's sweep when it is a Saltelli or Morris design (None when it
/// is not, or the folder has no manifest; an error when its manifest or the
/// sweep in it cannot be read), for [`analyse_sweep`].
pub fn design_sweep(dir: &Path) -> crate::error::Result<Option<Sweep>> {
    let Some(m) = Manifest::read(dir)? else {
        return Ok(None);
    };
    let sweep = recorded_sweep(dir, &m)?;
    let is_design = sweep
        .sample()
        .as_ref()
        .is_some_and(|s| !matches!(s.design, Design::Points));
    Ok(is_design.then_some(sweep))
}

/// The design's error for a sweep that is not one.
fn not_a_design(dir: &Path, sweep: &Sweep) -> Error {
    let fix = "`[sample] method = \"saltelli\"` \
               (Sobol indices; N base points, N × (k + 2) cases, or N × (2k + 2) with \
               `second_order = true`) or `method = \"morris\"` (elementary effects, r × (k + 1) cases)";
    let message = match &sweep.sample() {
        None if sweep.cases().is_some() => format!(
            "{} holds sweep {}, a [cases] table of conditions with no [sample]: sensitivity \
             indices need a design sampled for them; to fix it, sample {fix}, and run it",
            dir.display(),
            sweep.name()
        ),
        None => format!(
            "{} holds sweep {}, a grid with no [sample]: sensitivity indices need a design \
             sampled for them; to fix it, sample {fix}, and run it",
            dir.display(),
            sweep.name()
        ),
        Some(s) => format!(
            "{} holds sweep {}, sampled with method = \"{}\": its points are not a \
             sensitivity design; to fix it, sample {fix}, keeping the same parameters and \
             ranges, and run it",
            dir.display(),
            sweep.name(),
            s.method.as_str()
        ),
    };
    Error::refused(dir, Refusal::NotADesign, message)
}

/// Analyses the folder (nothing is written); also gives the folder's sweep,
/// parsed from its manifest.
pub fn analyse(opts: &Options) -> crate::error::Result<(Sensitivity, Sweep)> {
    analyse_sweep(opts, folder_sweep(&opts.dir)?)
}

/// [`analyse`] with the folder's sweep already parsed (from
/// [`design_sweep`]), so that it is not parsed again.
pub fn analyse_sweep(opts: &Options, sweep: Sweep) -> crate::error::Result<(Sensitivity, Sweep)> {
    let dir = &opts.dir;
    let sample = design_of(dir, &sweep)?;
    let results = crate::store::read(dir)?;
    let features = chosen_features(opts, &results)?;
    let parameters: Vec<String> = sample
        .params
        .iter()
        .map(|p| KEYS[p.key].name.to_string())
        .collect();
    // The bootstrap is bounded before anything is computed.
    bound_bootstrap(opts, sample, features.len())?;
    require_design_values(dir, &sweep, sample, &results, &parameters)?;
    let rows: HashMap<usize, usize> = results
        .ids
        .iter()
        .enumerate()
        .map(|(row, &id)| (id, row))
        .collect();
    let row_of = |id: usize| rows.get(&id).copied();
    let failed_cases = (0..sample.n)
        .filter(|&id| row_of(id).is_some_and(|r| !results.ok(r)))
        .count();
    let missing_cases = (0..sample.n).filter(|&id| row_of(id).is_none()).count();
    let (groups, per_feature): (usize, Vec<FeatureIndices>) = match &sample.design {
        Design::Saltelli(layout) => (
            layout.base,
            features
                .iter()
                .map(|f| saltelli_feature(&results, &row_of, layout, &parameters, f, opts))
                .collect(),
        ),
        Design::Morris(layout) => (
            layout.trajectories,
            features
                .iter()
                .map(|f| morris_feature(&results, &row_of, layout, &parameters, f, opts))
                .collect(),
        ),
        Design::Points => unreachable!("refused above"),
    };
    let warnings = warnings_of(
        sample,
        opts,
        groups,
        (failed_cases, missing_cases),
        &per_feature,
    );
    let sensitivity = Sensitivity {
        sweep_name: sweep.name().to_string(),
        sweep_sha256: sweep.sha256().to_string(),
        run_id: Manifest::read(dir).ok().flatten().and_then(|m| m.run_id),
        method: sample.method.as_str().to_string(),
        design: sample.to_json(),
        parameters,
        bootstrap: opts.bootstrap,
        confidence: CONFIDENCE,
        seed: opts.seed,
        cases: sample.n,
        failed_cases,
        missing_cases,
        groups,
        features: per_feature,
        warnings,
    };
    Ok((sensitivity, sweep))
}

/// The sweep's sample when it is a Saltelli or Morris design of its own
/// (no grid axes besides it); else why not.
fn design_of<'a>(dir: &Path, sweep: &'a Sweep) -> crate::error::Result<&'a Sample> {
    let Some(sample) = sweep.sample() else {
        return Err(not_a_design(dir, sweep));
    };
    if matches!(sample.design, Design::Points) {
        return Err(not_a_design(dir, sweep));
    }
    if sweep.case_count() != sample.n {
        refuse!(
            dir, Refusal::NotADesign;
            "sweep {} has [grid] axes besides its {}: {} grid points × {} points; \
             `raceway sensitivity` takes a design without grid axes (fix the axes' keys in \
             [model], or run one sweep file per grid point)",
            sweep.name(),
            sample.describe(),
            sweep.case_count() / sample.n.max(1),
            sample.n
        );
    }
    Ok(sample)
}

/// The features asked for (the defaults when none), each once, first
/// order kept; each must be a numeric column of the folder's cases.
fn chosen_features(opts: &Options, results: &Results) -> crate::error::Result<Vec<String>> {
    let mut features: Vec<String> = if opts.features.is_empty() {
        DEFAULT_FEATURES.iter().map(|s| (*s).to_string()).collect()
    } else {
        opts.features.clone()
    };
    // `--feature a,a` (or a repeated --feature): once each, first order kept.
    let mut seen = std::collections::HashSet::new();
    features.retain(|f| seen.insert(f.clone()));
    for f in &features {
        let is_number = matches!(
            results.columns.get(f),
            Some(crate::store::folder::Column::Num(_))
        );
        if !is_number {
            invalid!(
                "--feature";
                "unknown feature `{f}`: --feature takes a numeric column of cases.parquet, \
                 e.g. one of {}{}",
                DEFAULT_FEATURES.join(", "),
                crate::text::closest(f, FEATURE_COLUMNS.iter().map(|(n, _)| *n))
                    .map(|c| format!("; did you mean `{c}`?"))
                    .unwrap_or_default()
            );
        }
    }
    Ok(features)
}

/// [`check_bootstrap`] for the design of `sample` and `features` features.
fn bound_bootstrap(opts: &Options, sample: &Sample, features: usize) -> crate::error::Result<()> {
    let (groups, indices, terms, what) = match &sample.design {
        Design::Saltelli(l) => {
            let second = if l.second_order {
                l.k * (l.k - 1) / 2
            } else {
                0
            };
            (
                l.base,
                2 * l.k + second,
                4 + 2 * l.k + second,
                "base points",
            )
        }
        Design::Morris(l) => (l.trajectories, l.k, 1 + l.k, "trajectories"),
        Design::Points => (0, 0, 0, ""),
    };
    check_bootstrap(opts.bootstrap, (groups, what), indices, terms, features)
}

/// Refuses a folder whose sampled values are not the design this raceway
/// rebuilds (the cases' roles come from it).
fn require_design_values(
    dir: &Path,
    sweep: &Sweep,
    sample: &Sample,
    results: &Results,
    parameters: &[String],
) -> crate::error::Result<()> {
    let expected = |id: usize, j: usize| match sweep.case_values(id)[sample.params[j].key] {
        Value::Real(x) => Some(x),
        _ => None,
    };
    let actual = |row: usize, name: &str| results.num(name, row);
    if let Some(m) = design_mismatch(&results.ids, sample.n, parameters, &expected, &actual) {
        refuse!(
            dir, Refusal::NotADesign;
            "{}: {m}: this folder was sampled by a different raceway design generator: \
             re-run it (`raceway run` on its sweep file, into a new folder) before \
             `raceway sensitivity` (or its cases.parquet was changed)",
            dir.display()
        );
    }
    Ok(())
}

/// The analysis's warnings: the groups the failed and missing cases
/// (`left_out`: their counts) leave out, and per feature the bootstrap
/// resamples dropped and the groups left out.
fn warnings_of(
    sample: &Sample,
    opts: &Options,
    groups: usize,
    left_out: (usize, usize),
    per_feature: &[FeatureIndices],
) -> Vec<String> {
    let (failed_cases, missing_cases) = left_out;
    let mut warnings = Vec::new();
    let what = match sample.design {
        Design::Morris(_) => "trajectories",
        _ => "base points",
    };
    if failed_cases > 0 || missing_cases > 0 {
        let excluded = per_feature
            .iter()
            .map(|f| f.groups_excluded)
            .max()
            .unwrap_or(0);
        warnings.push(format!(
            "{}{}{}: the {what} that contain them are left out ({excluded} of {groups} at most, per feature below)",
            if failed_cases > 0 {
                crate::text::count(failed_cases, "failed case", "failed cases")
            } else {
                String::new()
            },
            if failed_cases > 0 && missing_cases > 0 { " and " } else { "" },
            if missing_cases > 0 {
                format!(
                    "{} not in the folder (a shard? merge the shards first)",
                    crate::text::count(missing_cases, "case", "cases")
                )
            } else {
                String::new()
            },
        ));
    }
    for f in per_feature {
        if f.bootstrap_dropped > 0 {
            warnings.push(format!(
                "{}: {} of {} bootstrap resamples dropped (no variance in the resample): the intervals are of the others",
                f.feature, f.bootstrap_dropped, opts.bootstrap
            ));
        }
        if f.groups_excluded > 0 {
            warnings.push(format!(
                "{}: {} of {groups} {what} left out (a case failed, is missing or its value is not finite)",
                f.feature, f.groups_excluded
            ));
        }
    }
    warnings
}

/// How the folder's sampled values differ from the design, if they do:
/// `ids` the folder's case_id per row, `n` the design's cases, `expected(id,
/// j)` the design's value of parameter j at case id (None: blank),
/// `actual(row, name)` the folder's. Values must match bit for bit: the
/// runner writes the design's values (already rounded by `keys::tidy`) as
/// they are.
fn design_mismatch(
    ids: &[usize],
    n: usize,
    parameters: &[String],
    expected: &dyn Fn(usize, usize) -> Option<f64>,
    actual: &dyn Fn(usize, &str) -> Option<f64>,
) -> Option<String> {
    let mut first = None;
    let mut count = 0usize;
    for (row, &id) in ids.iter().enumerate() {
        if id >= n {
            count += 1;
            first.get_or_insert_with(|| format!("case {id} is not in the design of {n} cases"));
            continue;
        }
        for (j, name) in parameters.iter().enumerate() {
            let (want, got) = (expected(id, j), actual(row, name));
            if want.map(f64::to_bits) != got.map(f64::to_bits) {
                count += 1;
                let show = |v: Option<f64>| v.map_or("nothing".to_string(), |x| x.to_string());
                first.get_or_insert_with(|| {
                    format!(
                        "case {id} has {name} = {} in cases.parquet, the design gives {}",
                        show(got),
                        show(want)
                    )
                });
                break;
            }
        }
    }
    first.map(|f| {
        if count > 1 {
            format!("{f} ({count} cases differ)")
        } else {
            f
        }
    })
}

/// The feature's value at case `id` when the case is there, ok and finite.
fn value_at(
    results: &Results,
    row_of: &dyn Fn(usize) -> Option<usize>,
    feature: &str,
    id: usize,
) -> Option<f64> {
    let row = row_of(id)?;
    if !results.ok(row) {
        return None;
    }
    results.num(feature, row).filter(|v| v.is_finite())
}

fn row(parameter: &str, kind: &str, e: Option<estimate::Estimate>) -> IndexRow {
    IndexRow {
        parameter: parameter.to_string(),
        parameter_2: None,
        kind: kind.to_string(),
        value: e.map(|e| e.value).filter(|v| v.is_finite()),
        ci_low: e.and_then(|e| e.lo),
        ci_high: e.and_then(|e| e.hi),
    }
}

fn saltelli_feature(
    results: &Results,
    row_of: &dyn Fn(usize) -> Option<usize>,
    layout: &SaltelliLayout,
    parameters: &[String],
    feature: &str,
    opts: &Options,
) -> FeatureIndices {
    let k = layout.k;
    let mut blocks = Blocks {
        a: Vec::new(),
        b: Vec::new(),
        ab: vec![Vec::new(); k],
        ba: if layout.second_order {
            vec![Vec::new(); k]
        } else {
            Vec::new()
        },
    };
    let mut excluded = 0;
    for j in 0..layout.base {
        let at = |id: usize| value_at(results, row_of, feature, id);
        let group = (|| {
            let a = at(layout.a(j))?;
            let b = at(layout.b(j))?;
            let ab: Option<Vec<f64>> = (0..k).map(|i| at(layout.ab(j, i))).collect();
            let ba: Option<Vec<f64>> = (0..k).filter_map(|i| layout.ba(j, i)).map(at).collect();
            Some((a, b, ab?, ba?))
        })();
        let Some((a, b, ab, ba)) = group else {
            excluded += 1;
            continue;
        };
        blocks.a.push(a);
        blocks.b.push(b);
        for (col, v) in blocks.ab.iter_mut().zip(ab) {
            col.push(v);
        }
        for (col, v) in blocks.ba.iter_mut().zip(ba) {
            col.push(v);
        }
    }
    let used = blocks.len();
    let result = if used >= 2 {
        estimate::sobol(&blocks, opts.bootstrap, CONFIDENCE, opts.seed)
    } else {
        None
    };
    let note = match (&result, used) {
        (Some(_), _) => None,
        (None, 0 | 1) => Some(format!(
            "{used} usable base point{}: no indices",
            if used == 1 { "" } else { "s" }
        )),
        (None, _) => Some("the feature does not vary over the design: no indices".into()),
    };
    let mut indices = Vec::new();
    for (i, p) in parameters.iter().enumerate() {
        indices.push(row(p, "S1", result.as_ref().map(|r| r.first[i])));
        indices.push(row(p, "ST", result.as_ref().map(|r| r.total[i])));
    }
    if layout.second_order {
        for (n, (i, j)) in pairs(k).into_iter().enumerate() {
            let mut r = row(&parameters[i], "S2", result.as_ref().map(|r| r.second[n]));
            r.parameter_2 = Some(parameters[j].clone());
            indices.push(r);
        }
    }
    FeatureIndices {
        feature: feature.to_string(),
        unit: results.units.get(feature).cloned().unwrap_or_default(),
        groups_used: used,
        groups_excluded: excluded,
        bootstrap_dropped: result.as_ref().map_or(0, |r| r.dropped),
        note,
        indices,
    }
}

fn morris_feature(
    results: &Results,
    row_of: &dyn Fn(usize) -> Option<usize>,
    layout: &MorrisLayout,
    parameters: &[String],
    feature: &str,
    opts: &Options,
) -> FeatureIndices {
    let k = layout.k;
    let mut effects = vec![Vec::new(); k];
    let mut excluded = 0;
    for t in 0..layout.trajectories {
        let first = t * (k + 1);
        let ys: Option<Vec<f64>> = (first..first + k + 1)
            .map(|id| value_at(results, row_of, feature, id))
            .collect();
        let Some(ys) = ys else {
            excluded += 1;
            continue;
        };
        for s in 1..=k {
            let step = layout.steps[t * k + s - 1];
            effects[step.param].push((ys[s] - ys[s - 1]) / step.delta);
        }
    }
    let used = layout.trajectories - excluded;
    let note = (used == 0).then(|| "no usable trajectory: no indices".to_string());
    let m = if used > 0 {
        estimate::morris(&effects, opts.bootstrap, CONFIDENCE, opts.seed)
    } else {
        Vec::new()
    };
    let mut indices = Vec::new();
    for (i, p) in parameters.iter().enumerate() {
        let e = m.get(i);
        let plain = |v: Option<f64>| {
            v.map(|value| estimate::Estimate {
                value,
                lo: None,
                hi: None,
            })
        };
        indices.push(row(p, "mu", plain(e.map(|e| e.mu))));
        indices.push(row(p, "mu_star", e.map(|e| e.mu_star)));
        indices.push(row(p, "sigma", plain(e.map(|e| e.sigma))));
    }
    FeatureIndices {
        feature: feature.to_string(),
        unit: results.units.get(feature).cloned().unwrap_or_default(),
        groups_used: used,
        groups_excluded: excluded,
        bootstrap_dropped: 0,
        note,
        indices,
    }
}

impl Sensitivity {
    /// The features that have no indices for want of usable base points
    /// (trajectories: every one has a failed or missing case, or a
    /// non-finite value), each with the reason and the fix.
    pub fn unusable_features(&self) -> Vec<(String, String)> {
        let (needed, what) = if self.method == "morris" {
            (1, "trajectories")
        } else {
            (2, "base points")
        };
        self.features
            .iter()
            .filter(|f| f.groups_used < needed)
            .map(|f| {
                let why = if self.missing_cases > 0 {
                    format!(
                        "{} not in the folder (a lone shard? merge the shards first: `raceway \
                         merge SHARD_DIRS --out DIR`)",
                        crate::text::count(self.missing_cases, "case", "cases")
                    )
                } else if self.failed_cases > 0 {
                    format!(
                        "{} (see status/error in cases.parquet)",
                        crate::text::count(self.failed_cases, "failed case", "failed cases")
                    )
                } else {
                    "its values are not finite".to_string()
                };
                (
                    f.feature.clone(),
                    format!(
                        "{} of {} {what} usable (at least {needed} needed): {why}",
                        f.groups_used, self.groups
                    ),
                )
            })
            .collect()
    }

    /// The row of `kind` for `parameter` in `feature`.
    pub fn get(&self, feature: &str, parameter: &str, kind: &str) -> Option<&IndexRow> {
        self.features
            .iter()
            .find(|f| f.feature == feature)?
            .indices
            .iter()
            .find(|r| r.parameter == parameter && r.kind == kind && r.parameter_2.is_none())
    }

    /// The text `raceway sensitivity` prints: per feature, a table of the
    /// parameters' indices with their intervals.
    pub fn text(&self) -> String {
        let mut out = format!(
            "sweep {}: {} design, {} parameters, {} cases ({} failed, {} missing); bootstrap {} ({:.0} % intervals, seed {})\n",
            self.sweep_name,
            self.method,
            self.parameters.len(),
            self.cases,
            self.failed_cases,
            self.missing_cases,
            self.bootstrap,
            100.0 * self.confidence,
            self.seed
        );
        let kinds: &[&str] = if self.method == "morris" {
            &["mu_star", "mu", "sigma"]
        } else {
            &["S1", "ST"]
        };
        let width = self
            .parameters
            .iter()
            .map(String::len)
            .max()
            .unwrap_or(9)
            .max(9);
        let cell = |r: Option<&IndexRow>| -> String {
            match r {
                Some(IndexRow {
                    value: Some(v),
                    ci_low: Some(lo),
                    ci_high: Some(hi),
                    ..
                }) => format!("{} [{}, {}]", fmt(*v), fmt(*lo), fmt(*hi)),
                Some(IndexRow { value: Some(v), .. }) => fmt(*v),
                _ => "-".into(),
            }
        };
        for f in &self.features {
            out.push_str(&format!(
                "\n{} ({}): {} of {} {} used\n",
                f.feature,
                if f.unit.is_empty() { "1" } else { &f.unit },
                f.groups_used,
                self.groups,
                if self.method == "morris" {
                    "trajectories"
                } else {
                    "base points"
                }
            ));
            if let Some(n) = &f.note {
                out.push_str(&format!("  {n}\n"));
                continue;
            }
            out.push_str(&format!("  {:width$}", "parameter"));
            for k in kinds {
                out.push_str(&format!("  {k:<28}"));
            }
            out.push('\n');
            for p in &self.parameters {
                out.push_str(&format!("  {p:width$}"));
                for k in kinds {
                    out.push_str(&format!("  {:<28}", cell(self.get(&f.feature, p, k))));
                }
                out.push('\n');
            }
            let second: Vec<&IndexRow> = f.indices.iter().filter(|r| r.kind == "S2").collect();
            if !second.is_empty() {
                out.push_str("  second order:\n");
                for r in second {
                    out.push_str(&format!(
                        "    {} × {}: {}\n",
                        r.parameter,
                        r.parameter_2.as_deref().unwrap_or(""),
                        cell(Some(r))
                    ));
                }
            }
        }
        out
    }
}

/// A compact number for the text table.
fn fmt(x: f64) -> String {
    if x != 0.0 && !(1e-3..1e4).contains(&x.abs()) {
        format!("{x:.3e}")
    } else {
        format!("{x:.4}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::store::folder::Column;
    use crate::sweep::sample::{SaltelliLayout, morris_points, saltelli_points};
    use std::collections::BTreeMap;

    #[test]
    fn a_folder_whose_sampled_values_are_not_the_design_is_found() {
        let sweep = Sweep::parse(
            "s.toml",
            "name = \"s\"\n[sample]\nmethod = \"saltelli\"\nn = 4\n\
             speed_rpm = { min = 600, max = 1200 }\nload_n = { min = 500, max = 1500 }\n",
        )
        .unwrap();
        let sample = sweep.sample().unwrap();
        let parameters = vec!["speed_rpm".to_string(), "load_n".to_string()];
        let expected = |id: usize, j: usize| match sweep.case_values(id)[sample.params[j].key] {
            Value::Real(x) => Some(x),
            _ => None,
        };
        let ids: Vec<usize> = (0..sample.n).rev().collect();
        let column = |id: usize, j: usize, tamper: Option<usize>| {
            let x = sample.value(id, j);
            if Some(id) == tamper && j == 1 {
                Some(f64::from_bits(x.to_bits() + 1))
            } else {
                Some(x)
            }
        };
        let names = |n: &str| usize::from(n == "load_n");
        let same = |row: usize, n: &str| column(ids[row], names(n), None);
        assert_eq!(
            design_mismatch(&ids, sample.n, &parameters, &expected, &same),
            None
        );
        let one_ulp = |row: usize, n: &str| column(ids[row], names(n), Some(5));
        let m = design_mismatch(&ids, sample.n, &parameters, &expected, &one_ulp).unwrap();
        assert!(m.starts_with("case 5 has load_n = "), "{m}");
        assert!(!m.contains("cases differ"), "{m}");
        let blank = |_: usize, _: &str| None;
        let m = design_mismatch(&ids, sample.n, &parameters, &expected, &blank).unwrap();
        assert!(
            m.contains("has speed_rpm = nothing") && m.contains("(16 cases differ)"),
            "{m}"
        );
        let m = design_mismatch(&[16], sample.n, &parameters, &expected, &same).unwrap();
        assert_eq!(m, "case 16 is not in the design of 16 cases");
    }

    /// A results table of `y` at the design's points, with the cases in
    /// `failed` failed (their feature null) and those in `missing` absent.
    fn results(y: &[f64], failed: &[usize], missing: &[usize]) -> Results {
        let ids: Vec<usize> = (0..y.len()).filter(|i| !missing.contains(i)).collect();
        let mut columns = BTreeMap::new();
        columns.insert(
            "status".to_string(),
            Column::Text(
                ids.iter()
                    .map(|i| Some(if failed.contains(i) { "failed" } else { "ok" }.into()))
                    .collect(),
            ),
        );
        columns.insert(
            "f".to_string(),
            Column::Num(
                ids.iter()
                    .map(|&i| (!failed.contains(&i)).then_some(y[i]))
                    .collect(),
            ),
        );
        Results {
            dir: PathBuf::new(),
            summary: None,
            ids,
            columns,
            units: BTreeMap::new(),
            varying: Vec::new(),
            sampled: Vec::new(),
            log_sampled: Vec::new(),
        }
    }

    fn opts() -> Options {
        Options {
            dir: PathBuf::new(),
            features: Vec::new(),
            bootstrap: 100,
            seed: 1,
        }
    }

    #[test]
    fn a_failed_or_missing_case_leaves_out_its_whole_base_point() {
        let layout = SaltelliLayout {
            base: 16,
            k: 2,
            second_order: true,
        };
        let y: Vec<f64> = saltelli_points(&layout)
            .chunks(2)
            .map(|u| u[0] + u[0] * u[1])
            .collect();
        let params = ["x".to_string(), "z".to_string()];
        let analyse = |failed: &[usize], missing: &[usize]| {
            let r = results(&y, failed, missing);
            let rows: HashMap<usize, usize> = r
                .ids
                .iter()
                .enumerate()
                .map(|(row, &id)| (id, row))
                .collect();
            saltelli_feature(
                &r,
                &|id| rows.get(&id).copied(),
                &layout,
                &params,
                "f",
                &opts(),
            )
        };
        let all = analyse(&[], &[]);
        assert_eq!((all.groups_used, all.groups_excluded), (16, 0));
        assert_eq!(all.indices.len(), 2 * 2 + 1);
        // Base point 3's AB^1 failed, base point 5's BA^0 is missing: both
        // points go, and the indices are those of the other 14.
        let some = analyse(&[layout.ab(3, 1)], &[layout.ba(5, 0).unwrap()]);
        assert_eq!((some.groups_used, some.groups_excluded), (14, 2));
        assert_ne!(some.indices, all.indices);
        assert!(some.note.is_none());
        // Every base point broken: no indices, and the note says why.
        let failed: Vec<usize> = (0..16).map(|j| layout.a(j)).collect();
        let none = analyse(&failed, &[]);
        assert_eq!(none.groups_used, 0);
        assert!(
            none.note
                .as_deref()
                .unwrap()
                .contains("0 usable base points")
        );
        assert!(none.indices.iter().all(|r| r.value.is_none()));
    }

    #[test]
    fn a_failed_case_leaves_out_its_morris_trajectory() {
        let (unit, layout) = morris_points(6, 2, 4, 9);
        let y: Vec<f64> = unit.chunks(2).map(|u| 3.0 * u[0]).collect();
        let r = results(&y, &[4], &[]);
        let rows: HashMap<usize, usize> = r
            .ids
            .iter()
            .enumerate()
            .map(|(row, &id)| (id, row))
            .collect();
        let params = ["x".to_string(), "z".to_string()];
        let f = morris_feature(
            &r,
            &|id| rows.get(&id).copied(),
            &layout,
            &params,
            "f",
            &opts(),
        );
        // Case 4 is trajectory 1's (3 cases per trajectory).
        assert_eq!((f.groups_used, f.groups_excluded), (5, 1));
        let mu_star = |p: &str| {
            f.indices
                .iter()
                .find(|r| r.parameter == p && r.kind == "mu_star")
                .unwrap()
                .value
                .unwrap()
        };
        assert!((mu_star("x") - 3.0).abs() < 1e-12);
        assert_eq!(mu_star("z"), 0.0);
    }
}
