//! `raceway calibrate`: the model's unknowns fitted to a rig's measured
//! features (MODEL.md §10).
//!
//! The objective is the weighted mean over the fitted rows and their
//! measured features of (ln(model/measured))² (each feature's `weight`,
//! default 1), a failed case or a model value ≤ 0 counting (ln 10⁻⁶)². One
//! evaluation runs every row as one batch of cases
//! (`Workspace::simulate_batch`). The search works in unit coordinates (one
//! per free parameter, mapped linearly or logarithmically onto its bounds):
//! a Sobol design evaluated in parallel, then Nelder–Mead from the best few
//! of its points, in parallel, then six probes per parameter at ±1 %, ±5 %
//! and ±15 % of its range around the best point: the ±5 % ones say whether
//! the data determine it, the ±1 % ones are the Jacobian of its 95 %
//! interval (MODEL.md §10), all six its profile. `sensor_gain`, a factor on
//! the signal, is not searched: for each evaluation its best value is the
//! closed-form least-squares one.
//!
//! With `cross_validate`, each fitted row (rows of the same conditions
//! together: a fold) is left out in turn and the fit made again from the
//! full fit's best point (Nelder–Mead, [`file::FitSettings::refit_budget`]),
//! predicting it: its error is the row's leave-one-out error. With
//! `[[variant]]`s, each variant is fitted (and cross-validated) alike and
//! they are ranked by their leave-one-out error (by the objective without
//! cross-validation). Variants and folds are independent searches, run on
//! the one thread pool (`par_iter`, results collected by index: the same on
//! any number of threads).
//!
//! Files: [`mod@file`] (the calibration file), [`search`] (the optimiser,
//! knowing nothing of bearings), [`output`] (the results folder).
//! Imports: `sweep` (the file's keys and `[model]`/`[solver]` validation),
//! `run` (the signal handlers), `store` (Parquet helpers), `analysis`
//! (figures), raceway-core.

pub mod file;
pub mod output;
pub mod schema;
pub mod search;

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use anyhow::Context;
use raceway_core::{CaseParams, Workspace};
use rayon::prelude::*;

use crate::calibrate::file::gain_power;
pub use crate::calibrate::file::{Calibration, FreeParam, MeasuredRow, Variant};
use crate::calibrate::search::{
    best_gain, inverse_normal_diagonal, nelder_mead, shifted_sobol, student_t_975,
};
use crate::events::{Event, Events, NoEvents};

/// The objective's value for a failed case or a model value ≤ 0:
/// (ln 10⁻⁶)².
pub fn failure_penalty() -> f64 {
    let l = crate::sweep::sample::ln(1e-6);
    l * l
}

/// Half-width of the probes that say whether the data determine a
/// parameter, unit coordinates.
pub const PROBE_STEP: f64 = 0.05;
/// Half-width of the central differences of the intervals' Jacobian,
/// unit coordinates.
pub const JACOBIAN_STEP: f64 = 0.01;
/// The final probes' offsets from the best point along each parameter, unit
/// coordinates, in the order they are made: the Jacobian's, the
/// determination's and the profile's outer pair.
pub const PROBE_OFFSETS: [f64; 6] = [
    -JACOBIAN_STEP,
    JACOBIAN_STEP,
    -PROBE_STEP,
    PROBE_STEP,
    -0.15,
    0.15,
];

/// Which stage of the search an evaluation belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    /// A point of the Sobol design.
    Global,
    /// A Nelder–Mead step from one of the best design points.
    Local,
    /// A probe around the best point.
    Probe,
    /// A Nelder–Mead step of a cross-validation refit.
    Refit,
}

impl Phase {
    /// The word in `trace.parquet`.
    pub fn as_str(self) -> &'static str {
        match self {
            Phase::Global => "sobol",
            Phase::Local => "nelder-mead",
            Phase::Probe => "probe",
            Phase::Refit => "refit",
        }
    }
}

/// One evaluation of the objective.
#[derive(Clone, Debug)]
pub struct Evaluation {
    /// Stage of the search.
    pub phase: Phase,
    /// For a local step, which refined start (0-based).
    pub start: Option<usize>,
    /// The point, unit coordinates.
    pub unit: Vec<f64>,
    /// The closed-form gain, when it is free.
    pub gain: Option<f64>,
    /// The objective.
    pub objective: f64,
    /// Per row, the model's value of each measured feature (None: the
    /// case failed), in the row's feature order, with the gain applied.
    pub model: Vec<Vec<Option<f64>>>,
    /// Per row, why its case failed (None: it ran).
    pub errors: Vec<Option<String>>,
}

/// Whether the data determine one free parameter.
#[derive(Clone, Debug)]
pub struct Determination {
    /// min(J(x* + δ e_j), J(x* − δ e_j)) − J(x*), δ = [`PROBE_STEP`] (only
    /// the side inside the bounds when x* is on one).
    pub objective_rise: f64,
    /// The rise is above [`determined_threshold`] and the parameter's
    /// interval, when there are degrees of freedom for one, is determined.
    pub determined: bool,
}

/// A rise of the objective that says a parameter matters: 1e-3 of the
/// best objective, and at least 1e-10.
pub fn determined_threshold(best: f64) -> f64 {
    (1e-3 * best).max(1e-10)
}

/// What an interval of MODEL.md §10 says of one free parameter.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum IntervalStatus {
    /// The 95 % interval is within a span of the bounds' width.
    Determined,
    /// JᵀJ is singular in the parameter: the data do not move with it, or
    /// move with it as with another.
    Singular,
    /// The interval is wider than the bounds.
    WiderThanBounds,
    /// No more fitted residuals than free parameters (m ≤ p).
    NoDegreesOfFreedom,
    /// A case failed at a point of the Jacobian.
    CaseFailed,
}

impl IntervalStatus {
    /// The word in calibration.json.
    pub fn as_str(self) -> &'static str {
        match self {
            IntervalStatus::Determined => "determined",
            IntervalStatus::Singular => "singular",
            IntervalStatus::WiderThanBounds => "wider than the bounds",
            IntervalStatus::NoDegreesOfFreedom => "no degrees of freedom",
            IntervalStatus::CaseFailed => "a case failed",
        }
    }
}

/// One free parameter's 95 % interval (MODEL.md §10), file units.
#[derive(Clone, Debug, PartialEq)]
pub struct Interval {
    /// Lower end (None unless determined).
    pub low: Option<f64>,
    /// Upper end (None unless determined).
    pub high: Option<f64>,
    /// What the interval says.
    pub status: IntervalStatus,
}

/// The parameter intervals of a fit (MODEL.md §10): with m fitted
/// residuals r_i = √w_i ln(model_i/measured_i) and p free parameters (the
/// searched ones in unit coordinates, and ln g for a free gain),
/// s² = Σ r_i²/(m − p), J the m × p Jacobian of r by central differences
/// at ±[`JACOBIAN_STEP`] (the gain held at its fitted value; ∂r/∂ln g =
/// √w_i times the feature's power of the gain), covariance s² (JᵀJ)⁻¹,
/// half-width t(0.975; m − p) σ_j.
#[derive(Clone, Debug, PartialEq)]
pub struct Intervals {
    /// m.
    pub residuals: usize,
    /// p.
    pub parameters: usize,
    /// s (None when m ≤ p).
    pub residual_sd: Option<f64>,
    /// t(0.975; m − p) (None when m ≤ p).
    pub t_quantile: Option<f64>,
    /// Per searched parameter.
    pub params: Vec<Interval>,
    /// The gain's, when it is free.
    pub gain: Option<Interval>,
}

/// One cross-validation refit: a fold's rows left out, fitted again.
#[derive(Clone, Debug)]
pub struct Fold {
    /// The rows left out (indices into the calibration's rows).
    pub rows: Vec<usize>,
    /// Every evaluation of the refit, in order.
    pub trace: Vec<Evaluation>,
    /// Index into `trace` of its best evaluation, whose model values of
    /// `rows` are their predictions.
    pub best: usize,
}

/// The leave-one-out cross-validation of a fit.
#[derive(Clone, Debug)]
pub struct Loo {
    /// The folds done, in fold order (a fold a stop cut short is left out).
    pub folds: Vec<Fold>,
    /// Folds in all.
    pub folds_total: usize,
    /// Mean |error| % of the left-out rows' features at their folds' fits
    /// (`loo`; None when no fold is done or none predicted).
    pub mean_abs_error_percent: Option<f64>,
}

/// One fit: of the calibration, or of one of its variants.
#[derive(Clone, Debug)]
pub struct Fit {
    /// The variant fitted (index into `Calibration::variants`; None: the
    /// base alone).
    pub variant: Option<usize>,
    /// Every evaluation of the full fit, in a deterministic order: the
    /// design, then each refined start's steps in turn, then the probes.
    pub trace: Vec<Evaluation>,
    /// Index into `trace` of the best evaluation.
    pub best: usize,
    /// Per searched parameter (empty when a stop came before the probes).
    pub determination: Vec<Determination>,
    /// The point the probes were made around (the best before them; None
    /// when a stop came first), unit coordinates.
    pub probe_centre: Option<Vec<f64>>,
    /// The intervals (None when a stop came before the probes).
    pub intervals: Option<Intervals>,
    /// The cross-validation (None without, or when a stop came first).
    pub loo: Option<Loo>,
}

impl Fit {
    /// The best evaluation.
    pub fn best(&self) -> &Evaluation {
        &self.trace[self.best]
    }

    /// Evaluations made, the refits' included.
    pub fn evaluations(&self) -> usize {
        self.trace.len()
            + self
                .loo
                .as_ref()
                .map_or(0, |l| l.folds.iter().map(|f| f.trace.len()).sum())
    }

    /// What the variants are ranked by: the leave-one-out error when there
    /// is one, else the objective.
    fn rank_key(&self) -> f64 {
        match &self.loo {
            Some(Loo {
                mean_abs_error_percent: Some(loo),
                ..
            }) => *loo,
            _ => self.best().objective,
        }
    }
}

/// What a calibration found.
#[derive(Clone, Debug)]
pub struct CalibrationOutcome {
    /// One fit per variant (in file order), or the one fit of the base.
    pub fits: Vec<Fit>,
    /// Index into `fits` of the chosen one: the lowest leave-one-out
    /// error when every fit has one, else the lowest objective (the first
    /// of equals).
    pub chosen: usize,
    /// `fits` indices from best to worst, by the same measure.
    pub ranking: Vec<usize>,
    /// Wall time, s.
    pub wall_s: f64,
    /// Stopped by a signal before the search ended.
    pub interrupted: bool,
}

impl CalibrationOutcome {
    /// The chosen fit.
    pub fn fit(&self) -> &Fit {
        &self.fits[self.chosen]
    }

    /// Evaluations made in all (every variant's, the refits' included).
    pub fn evaluations(&self) -> usize {
        self.fits.iter().map(Fit::evaluations).sum()
    }
}

/// Options of [`calibrate`].
#[derive(Clone)]
pub struct CalibrateOptions {
    /// Worker threads.
    pub threads: usize,
    /// Where the search's progress goes ([`Event::CalibrationStarted`],
    /// one [`Event::EvaluationDone`] per evaluation, from the workers,
    /// [`Event::CalibrationEnded`]); [`NoEvents`] for none. Nothing is
    /// printed or drawn.
    pub events: Arc<dyn Events>,
}

impl CalibrateOptions {
    /// On `threads` threads, telling nothing.
    pub fn new(threads: usize) -> CalibrateOptions {
        CalibrateOptions {
            threads,
            events: Arc::new(NoEvents),
        }
    }

    /// Send the search's progress to `events`.
    pub fn events(mut self, events: Arc<dyn Events>) -> CalibrateOptions {
        self.events = events;
        self
    }
}

impl std::fmt::Debug for CalibrateOptions {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CalibrateOptions")
            .field("threads", &self.threads)
            .finish_non_exhaustive()
    }
}

/// The most evaluations `cal` may make: per variant, its budget and, with
/// cross-validation, one refit budget per fold (said before it runs).
pub fn evaluation_budget(cal: &Calibration) -> usize {
    let refits = if cal.fit.cross_validate {
        cal.folds().len() * cal.fit.refit_budget(cal.params.len())
    } else {
        0
    };
    cal.variants.len().max(1) * (cal.fit.budget + refits)
}

/// Runs every row of `cal` at unit point `unit` as one batch and scores it.
pub fn evaluate(cal: &Calibration, ws: &mut Workspace, unit: &[f64], phase: Phase) -> Evaluation {
    let mut cases: Vec<Option<CaseParams>> = Vec::with_capacity(cal.rows.len());
    let mut errors: Vec<Option<String>> = vec![None; cal.rows.len()];
    let mut config = None;
    for (r, error) in errors.iter_mut().enumerate() {
        match cal.case_params(r, unit, 1.0) {
            Ok((p, c)) => {
                cases.push(Some(p));
                config.get_or_insert(c);
            }
            Err(e) => {
                *error = Some(e);
                cases.push(None);
            }
        }
    }
    let refs: Vec<&CaseParams> = cases.iter().flatten().collect();
    let results = match &config {
        Some(config) => ws.simulate_batch(&refs, config),
        None => Vec::new(),
    };
    let mut results = results.into_iter();
    // Per row, the features at gain 1.
    let raw: Vec<Option<[f64; 31]>> = cases
        .iter()
        .zip(errors.iter_mut())
        .map(|(c, error)| {
            c.as_ref().and_then(|_| match results.next() {
                Some(Ok(r)) => Some(r.features.values()),
                Some(Err(e)) => {
                    *error = Some(e.to_string());
                    None
                }
                None => None,
            })
        })
        .collect();
    let gain = cal.gain.as_ref().map(|g| {
        let entries: Vec<(i32, f64, f64, f64)> = cal
            .rows
            .iter()
            .zip(&raw)
            .filter(|(row, _)| !row.holdout)
            .flat_map(|(row, f)| {
                row.features
                    .iter()
                    .zip(&row.weights)
                    .filter_map(move |(&(k, measured), &w)| {
                        f.map(|f| (gain_power(k), f[k], measured, w))
                    })
            })
            .collect();
        best_gain(&entries, g.min, g.max).unwrap_or_else(|| 1f64.clamp(g.min, g.max))
    });
    let model: Vec<Vec<Option<f64>>> = cal
        .rows
        .iter()
        .zip(&raw)
        .map(|(row, f)| {
            row.features
                .iter()
                .map(|&(k, _)| {
                    f.map(|f| match gain {
                        Some(g) => f[k] * g.powi(gain_power(k)),
                        None => f[k],
                    })
                })
                .collect()
        })
        .collect();
    let objective = objective(cal, &model);
    Evaluation {
        phase,
        start: None,
        unit: unit.to_vec(),
        gain,
        objective,
        model,
        errors,
    }
}

/// MODEL.md §10: the weighted mean over fitted rows and features of
/// (ln(model/measured))², Σ w r² / Σ w (each feature's weight w, default
/// 1), (ln 10⁻⁶)² for a failed case or a model ≤ 0 (the logarithms by the
/// deterministic `sweep::sample::ln`, so every machine scores alike).
pub fn objective(cal: &Calibration, model: &[Vec<Option<f64>>]) -> f64 {
    let (mut sum, mut total_weight) = (0.0, 0.0);
    for (row, values) in cal.rows.iter().zip(model) {
        if row.holdout {
            continue;
        }
        for ((&(_, measured), m), &w) in row.features.iter().zip(values).zip(&row.weights) {
            sum += w * match m {
                Some(m) if *m > 0.0 && m.is_finite() => {
                    let r = crate::sweep::sample::ln(*m) - crate::sweep::sample::ln(measured);
                    r * r
                }
                _ => failure_penalty(),
            };
            total_weight += w;
        }
    }
    if total_weight > 0.0 {
        sum / total_weight
    } else {
        0.0
    }
}

/// Runs the calibration: per variant (or the base alone), the design, the
/// refinements and the probes, then the cross-validation's refits (see the
/// module's documentation); the variants ranked. `stop` is polled between
/// evaluations; when it is set the search ends with what it has (the
/// folds done kept, a fold cut short left out).
pub fn calibrate(
    cal: &Calibration,
    opts: &CalibrateOptions,
    stop: &AtomicBool,
) -> crate::error::Result<CalibrationOutcome> {
    let start_time = Instant::now();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.threads.max(1))
        .build()
        .context("starting the worker threads")?;
    let events = &*opts.events;
    events.event(&Event::CalibrationStarted {
        budget: evaluation_budget(cal),
    });
    let best_so_far = Mutex::new(f64::INFINITY);
    // The best objective of the full fits (a refit's is of fewer rows).
    let note = |e: &Evaluation| {
        let mut best = best_so_far.lock().unwrap_or_else(|p| p.into_inner());
        if e.phase != Phase::Refit && e.objective < *best {
            *best = e.objective;
        }
        events.event(&Event::EvaluationDone {
            best_objective: *best,
        });
    };
    let forms: Vec<Calibration> = if cal.variants.is_empty() {
        vec![cal.clone()]
    } else {
        (0..cal.variants.len()).map(|v| cal.variant(v)).collect()
    };
    let fits: Vec<Option<Fit>> = pool.install(|| {
        forms
            .par_iter()
            .map(|form| {
                let search = Search {
                    cal: form,
                    pool: &pool,
                    note: &note,
                    events,
                    stop,
                };
                search.fit()
            })
            .collect()
    });
    events.event(&Event::CalibrationEnded);
    let fits: Vec<Fit> = fits.into_iter().flatten().collect();
    if fits.is_empty() {
        return Err(anyhow::anyhow!("no evaluation finished").into());
    }
    let mut ranking: Vec<usize> = (0..fits.len()).collect();
    let by_loo = fits.iter().all(|f| {
        f.loo
            .as_ref()
            .is_some_and(|l| l.mean_abs_error_percent.is_some())
    });
    let key = |f: &Fit| {
        if by_loo {
            f.rank_key()
        } else {
            f.best().objective
        }
    };
    ranking.sort_by(|&a, &b| key(&fits[a]).total_cmp(&key(&fits[b])));
    Ok(CalibrationOutcome {
        chosen: ranking[0],
        ranking,
        fits,
        wall_s: start_time.elapsed().as_secs_f64(),
        interrupted: stop.load(Ordering::Relaxed),
    })
}

/// The search's stages of one fit, each evaluating in parallel on `pool`
/// and telling `note` of every evaluation; `stop` polled between
/// evaluations.
struct Search<'a> {
    cal: &'a Calibration,
    pool: &'a rayon::ThreadPool,
    note: &'a (dyn Fn(&Evaluation) + Sync),
    events: &'a dyn Events,
    stop: &'a AtomicBool,
}

impl Search<'_> {
    /// The stop flag is set.
    fn stopped(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }

    /// The full fit, its probes and intervals, then its cross-validation
    /// (None: a stop came before any evaluation finished).
    fn fit(&self) -> Option<Fit> {
        let d = self.cal.params.len();
        let mut trace = self.design();
        if d > 0 && !self.stopped() {
            let refined = self.refine(&trace);
            trace.extend(refined);
        }
        let best = best_index(&trace)?;
        let mut determination = Vec::new();
        let mut intervals = None;
        let mut probe_centre = None;
        if !self.stopped() {
            probe_centre = Some(trace[best].unit.clone());
            let probed = self.probe(&trace[best]);
            determination = determination_of(&probed, &trace[best]);
            let found = intervals_of(self.cal, &trace[best], &probed, &trace[best]);
            for (d, i) in determination.iter_mut().zip(&found.params) {
                d.determined &= matches!(
                    i.status,
                    IntervalStatus::Determined | IntervalStatus::NoDegreesOfFreedom
                );
            }
            trace.extend(probed.iter().cloned());
            // A probe may have found a better point: it is reported as the
            // best, and the intervals (the Jacobian of the probes around
            // the previous best) are placed around it.
            let reported = best_index(&trace)?;
            intervals = Some(if reported == best {
                found
            } else {
                intervals_of(self.cal, &trace[best], &probed, &trace[reported])
            });
        }
        let best = best_index(&trace)?;
        let loo = (self.cal.fit.cross_validate && !self.stopped())
            .then(|| self.cross_validate(&trace[best].unit));
        Some(Fit {
            variant: self.cal.active_variant,
            trace,
            best,
            determination,
            probe_centre,
            intervals,
            loo,
        })
    }

    /// The global stage: the shifted Sobol design (one point, the empty
    /// one, without searched parameters), in design order, less the points
    /// a stop left out.
    fn design(&self) -> Vec<Evaluation> {
        let (cal, fit) = (self.cal, &self.cal.fit);
        let d = cal.params.len();
        let design = if d == 0 {
            vec![Vec::new()]
        } else {
            shifted_sobol(fit.starts, d, fit.seed)
        };
        self.pool.install(|| {
            design
                .par_iter()
                .map_init(Workspace::new, |ws, u| {
                    if self.stopped() {
                        return None;
                    }
                    let e = evaluate(cal, ws, u, Phase::Global);
                    (self.note)(&e);
                    Some(e)
                })
                .collect::<Vec<_>>()
                .into_iter()
                .flatten()
                .collect()
        })
    }

    /// The local stage: Nelder–Mead from the best `refine` design points
    /// of `trace`, the budget left (less the final probes) shared among
    /// them; each start's steps in turn.
    fn refine(&self, trace: &[Evaluation]) -> Vec<Evaluation> {
        let (cal, fit) = (self.cal, &self.cal.fit);
        let probes = file::probes_per_fit(cal.params.len());
        let mut order: Vec<usize> = (0..trace.len()).collect();
        order.sort_by(|&a, &b| trace[a].objective.total_cmp(&trace[b].objective));
        let starts: Vec<Vec<f64>> = order
            .iter()
            .take(fit.refine)
            .map(|&i| trace[i].unit.clone())
            .collect();
        let per_start = (fit.budget - trace.len() - probes) / starts.len().max(1);
        let runs: Vec<Vec<Evaluation>> = self.pool.install(|| {
            starts
                .par_iter()
                .enumerate()
                .map_init(Workspace::new, |ws, (s, x0)| {
                    let mut steps = Vec::new();
                    let mut f = |x: &[f64]| {
                        let mut e = evaluate(cal, ws, x, Phase::Local);
                        e.start = Some(s);
                        let j = e.objective;
                        (self.note)(&e);
                        steps.push(e);
                        j
                    };
                    nelder_mead(&mut f, x0, 0.1, per_start, 1e-7, 1e-14, &|| self.stopped());
                    steps
                })
                .collect()
        });
        runs.into_iter().flatten().collect()
    }

    /// The probes: per parameter, the evaluations at [`PROBE_OFFSETS`]
    /// around `best` (clamped into the cube), parameter by parameter.
    fn probe(&self, best: &Evaluation) -> Vec<Evaluation> {
        let centre = &best.unit;
        let points: Vec<Vec<f64>> = (0..self.cal.params.len())
            .flat_map(|j| {
                PROBE_OFFSETS.map(|s| {
                    let mut p = centre.clone();
                    p[j] = (p[j] + s).clamp(0.0, 1.0);
                    p
                })
            })
            .collect();
        self.pool.install(|| {
            points
                .par_iter()
                .map_init(Workspace::new, |ws, u| {
                    let e = evaluate(self.cal, ws, u, Phase::Probe);
                    (self.note)(&e);
                    e
                })
                .collect()
        })
    }

    /// Leave-one-out: per fold, a refit without its rows from `x0` (the
    /// full fit's best point), the folds in parallel.
    fn cross_validate(&self, x0: &[f64]) -> Loo {
        let folds = self.cal.folds();
        let budget = self.cal.fit.refit_budget(self.cal.params.len());
        self.events.event(&Event::CrossValidationStarted {
            variant: self.cal.variant_name(),
            folds: folds.len(),
        });
        let done: Vec<Option<Fold>> = self.pool.install(|| {
            folds
                .par_iter()
                .map_init(Workspace::new, |ws, rows| {
                    if self.stopped() {
                        return None;
                    }
                    let cal = self.cal.without_rows(rows);
                    let mut trace = Vec::new();
                    let mut f = |x: &[f64]| {
                        let e = evaluate(&cal, ws, x, Phase::Refit);
                        let j = e.objective;
                        (self.note)(&e);
                        trace.push(e);
                        j
                    };
                    if x0.is_empty() {
                        f(x0);
                    } else {
                        nelder_mead(&mut f, x0, 0.1, budget, 1e-7, 1e-14, &|| self.stopped());
                    }
                    // A refit a stop cut short is not done.
                    if self.stopped() {
                        return None;
                    }
                    let best = best_index(&trace)?;
                    Some(Fold {
                        rows: rows.clone(),
                        trace,
                        best,
                    })
                })
                .collect()
        });
        let folds_total = folds.len();
        let folds: Vec<Fold> = done.into_iter().flatten().collect();
        let errors: Vec<f64> = folds
            .iter()
            .flat_map(|f| {
                let best = &f.trace[f.best];
                f.rows.iter().flat_map(move |&r| {
                    self.cal.rows[r]
                        .features
                        .iter()
                        .zip(&best.model[r])
                        .filter_map(|((_, y), m)| m.map(|m| (100.0 * (m - y) / y).abs()))
                })
            })
            .collect();
        Loo {
            folds,
            folds_total,
            mean_abs_error_percent: (!errors.is_empty())
                .then(|| errors.iter().sum::<f64>() / errors.len() as f64),
        }
    }
}

/// Per parameter, the rise of the objective from the best evaluation to
/// the better of its two probes at ±[`PROBE_STEP`] in `probed` (six per
/// parameter, [`PROBE_OFFSETS`]' order).
fn determination_of(probed: &[Evaluation], best: &Evaluation) -> Vec<Determination> {
    let (centre, j_best) = (&best.unit, best.objective);
    probed
        .chunks(PROBE_OFFSETS.len())
        .enumerate()
        .map(|(j, probes)| {
            // A probe clamped back onto the best point (it sits on a bound)
            // says nothing: the other side decides.
            let moved = |e: &Evaluation| e.unit[j] != centre[j];
            let rise = probes[2..4]
                .iter()
                .filter(|e| moved(e))
                .map(|e| e.objective)
                .fold(f64::INFINITY, f64::min)
                - j_best;
            Determination {
                objective_rise: rise,
                determined: rise > determined_threshold(j_best),
            }
        })
        .collect()
}

/// The weighted residuals √w ln(model/measured) of the fitted features of
/// `e`, its gain replaced by `gain` (the fit's: the Jacobian holds the
/// gain), in row and feature order; None when a case failed or a model
/// value is ≤ 0.
fn residuals_at_gain(cal: &Calibration, e: &Evaluation, gain: Option<f64>) -> Option<Vec<f64>> {
    use crate::sweep::sample::ln;
    let mut out = Vec::new();
    for (row, model) in cal.rows.iter().zip(&e.model) {
        if row.holdout {
            continue;
        }
        for ((&(k, y), m), &w) in row.features.iter().zip(model).zip(&row.weights) {
            let m = m.filter(|m| *m > 0.0 && m.is_finite())?;
            let mut r = ln(m) - ln(y);
            if let (Some(g), Some(ge)) = (gain, e.gain) {
                r += f64::from(gain_power(k)) * (ln(g) - ln(ge));
            }
            out.push(w.sqrt() * r);
        }
    }
    Some(out)
}

/// The intervals of MODEL.md §10 from the Jacobian probes in `probed`
/// ([`PROBE_OFFSETS`]' first pair of each parameter) around `best`, placed
/// around `reported` (`best`, or a probe that did better), see
/// [`Intervals`].
fn intervals_of(
    cal: &Calibration,
    best: &Evaluation,
    probed: &[Evaluation],
    reported: &Evaluation,
) -> Intervals {
    use crate::sweep::sample::ln;
    let searched = cal.params.len();
    let gain = best.gain.filter(|_| cal.gain.is_some());
    let p = searched + usize::from(gain.is_some());
    let centre = residuals_at_gain(cal, best, gain);
    let m = cal
        .rows
        .iter()
        .filter(|r| !r.holdout)
        .map(|r| r.features.len())
        .sum::<usize>();
    let all = |status| Interval {
        low: None,
        high: None,
        status,
    };
    let unanswered = |status| Intervals {
        residuals: m,
        parameters: p,
        residual_sd: None,
        t_quantile: None,
        params: vec![all(status); searched],
        gain: gain.map(|_| all(status)),
    };
    if m <= p {
        return unanswered(IntervalStatus::NoDegreesOfFreedom);
    }
    let Some(centre) = centre else {
        return unanswered(IntervalStatus::CaseFailed);
    };
    // J, m × p, row-major: the searched parameters' columns by central
    // differences (one-sided where a probe was clamped onto the centre),
    // then the gain's.
    let mut jacobian = vec![0.0; m * p];
    for j in 0..searched {
        let pair = &probed[j * PROBE_OFFSETS.len()..j * PROBE_OFFSETS.len() + 2];
        let side = |e: &Evaluation| -> Option<(f64, Vec<f64>)> {
            if e.unit[j] == best.unit[j] {
                Some((best.unit[j], centre.clone()))
            } else {
                Some((e.unit[j], residuals_at_gain(cal, e, gain)?))
            }
        };
        let (Some((u_minus, r_minus)), Some((u_plus, r_plus))) = (side(&pair[0]), side(&pair[1]))
        else {
            return unanswered(IntervalStatus::CaseFailed);
        };
        let h = u_plus - u_minus;
        for i in 0..m {
            jacobian[i * p + j] = (r_plus[i] - r_minus[i]) / h;
        }
    }
    if gain.is_some() {
        let mut i = 0;
        for row in cal.rows.iter().filter(|r| !r.holdout) {
            for (&(k, _), &w) in row.features.iter().zip(&row.weights) {
                jacobian[i * p + searched] = w.sqrt() * f64::from(gain_power(k));
                i += 1;
            }
        }
    }
    let dof = m - p;
    let s2 = centre.iter().map(|r| r * r).sum::<f64>() / dof as f64;
    let t = student_t_975(dof);
    let diagonal = inverse_normal_diagonal(&jacobian, p);
    let half_width = |j: usize| diagonal[j].map(|d| t * (s2 * d).sqrt());
    let params = cal
        .params
        .iter()
        .enumerate()
        .map(|(j, param)| match half_width(j) {
            None => all(IntervalStatus::Singular),
            Some(h) if h.is_nan() || 2.0 * h > 1.0 => all(IntervalStatus::WiderThanBounds),
            Some(h) => Interval {
                low: Some(param.value_unclamped(reported.unit[j] - h)),
                high: Some(param.value_unclamped(reported.unit[j] + h)),
                status: IntervalStatus::Determined,
            },
        })
        .collect();
    let gain = match (reported.gain.filter(|_| gain.is_some()), &cal.gain) {
        (Some(g), Some(bounds)) => Some(match half_width(searched) {
            None => all(IntervalStatus::Singular),
            Some(h) if h.is_nan() || 2.0 * h > ln(bounds.max) - ln(bounds.min) => {
                all(IntervalStatus::WiderThanBounds)
            }
            Some(h) => Interval {
                low: Some(g * crate::sweep::sample::exp(-h)),
                high: Some(g * crate::sweep::sample::exp(h)),
                status: IntervalStatus::Determined,
            },
        }),
        _ => None,
    };
    Intervals {
        residuals: m,
        parameters: p,
        residual_sd: Some(s2.sqrt()),
        t_quantile: Some(t),
        params,
        gain,
    }
}

fn best_index(trace: &[Evaluation]) -> Option<usize> {
    (0..trace.len()).min_by(|&a, &b| trace[a].objective.total_cmp(&trace[b].objective))
}

/// Reads and validates the calibration file at `path`, returning it and
/// its text.
pub fn load(path: &Path) -> crate::error::Result<(Calibration, String)> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| crate::error::Error::io("reading calibration file", path, e))?;
    let cal = Calibration::parse(&path.display().to_string(), &text)?;
    Ok((cal, text))
}

/// The default output folder: `results/<name>-calibration`.
pub fn default_out_dir(cal: &Calibration) -> PathBuf {
    Path::new("results").join(format!("{}-calibration", cal.base.name()))
}
