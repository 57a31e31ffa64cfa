//! `raceway calibrate`: the model's unknowns fitted to a rig's measured
//! features (MODEL.md §10).
//!
//! The objective is the mean over the fitted rows and their measured
//! features of (ln(model/measured))², a failed case or a model value ≤ 0
//! counting (ln 10⁻⁶)². One evaluation runs every row as one batch of cases
//! (`Workspace::simulate_batch`). The search works in unit coordinates (one
//! per free parameter, mapped linearly or logarithmically onto its bounds):
//! a Sobol design evaluated in parallel, then Nelder–Mead from the best few
//! of its points, in parallel, then two probes per parameter at ±5 % of its
//! range around the best point, which say whether the data determine it.
//! `sensor_gain`, a factor on the signal, is not searched: for each
//! evaluation its best value is the closed-form least-squares one.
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
pub use crate::calibrate::file::{Calibration, FreeParam, MeasuredRow};
use crate::calibrate::search::{best_gain, nelder_mead, shifted_sobol};
use crate::events::{Event, Events, NoEvents};

/// The objective's value for a failed case or a model value ≤ 0:
/// (ln 10⁻⁶)².
pub fn failure_penalty() -> f64 {
    let l = crate::sweep::sample::ln(1e-6);
    l * l
}

/// Half-width of the final probes around the best point, unit coordinates.
pub const PROBE_STEP: f64 = 0.05;

/// Which stage of the search an evaluation belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    /// A point of the Sobol design.
    Global,
    /// A Nelder–Mead step from one of the best design points.
    Local,
    /// A probe around the best point.
    Probe,
}

impl Phase {
    /// The word in `trace.parquet`.
    pub fn as_str(self) -> &'static str {
        match self {
            Phase::Global => "sobol",
            Phase::Local => "nelder-mead",
            Phase::Probe => "probe",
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
    /// The rise is above [`determined_threshold`].
    pub determined: bool,
}

/// A rise of the objective that says a parameter matters: 1e-3 of the
/// best objective, and at least 1e-10.
pub fn determined_threshold(best: f64) -> f64 {
    (1e-3 * best).max(1e-10)
}

/// What a calibration found.
#[derive(Clone, Debug)]
pub struct CalibrationOutcome {
    /// Every evaluation, in a deterministic order: the design, then each
    /// refined start's steps in turn, then the probes.
    pub trace: Vec<Evaluation>,
    /// Index into `trace` of the best evaluation.
    pub best: usize,
    /// Per searched parameter.
    pub determination: Vec<Determination>,
    /// Wall time, s.
    pub wall_s: f64,
    /// Stopped by a signal before the search ended.
    pub interrupted: bool,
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
        let entries: Vec<(i32, f64, f64)> = cal
            .rows
            .iter()
            .zip(&raw)
            .filter(|(row, _)| !row.holdout)
            .flat_map(|(row, f)| {
                row.features
                    .iter()
                    .filter_map(move |&(k, measured)| f.map(|f| (gain_power(k), f[k], measured)))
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

/// MODEL.md §10: the mean over fitted rows and features of
/// (ln(model/measured))², (ln 10⁻⁶)² for a failed case or a model ≤ 0
/// (the logarithms by the deterministic `sweep::sample::ln`, so every
/// machine scores alike).
pub fn objective(cal: &Calibration, model: &[Vec<Option<f64>>]) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for (row, values) in cal.rows.iter().zip(model) {
        if row.holdout {
            continue;
        }
        for (&(_, measured), m) in row.features.iter().zip(values) {
            sum += match m {
                Some(m) if *m > 0.0 && m.is_finite() => {
                    let r = crate::sweep::sample::ln(*m) - crate::sweep::sample::ln(measured);
                    r * r
                }
                _ => failure_penalty(),
            };
            n += 1;
        }
    }
    sum / n.max(1) as f64
}

/// Runs the calibration: the design, the refinements and the probes
/// (see the module's documentation). `stop` is polled between
/// evaluations; when it is set the search ends with what it has.
pub fn calibrate(
    cal: &Calibration,
    opts: &CalibrateOptions,
    stop: &AtomicBool,
) -> crate::error::Result<CalibrationOutcome> {
    let start_time = Instant::now();
    let d = cal.params.len();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.threads.max(1))
        .build()
        .context("starting the worker threads")?;
    let total = cal.fit.budget;
    let events = &*opts.events;
    events.event(&Event::CalibrationStarted { budget: total });
    let best_so_far = Mutex::new(f64::INFINITY);
    let note = |e: &Evaluation| {
        let mut best = best_so_far.lock().unwrap_or_else(|p| p.into_inner());
        if e.objective < *best {
            *best = e.objective;
        }
        events.event(&Event::EvaluationDone {
            best_objective: *best,
        });
    };
    let search = Search {
        cal,
        pool: &pool,
        note: &note,
        stop,
    };
    let mut trace = search.design();
    if d > 0 && !search.stopped() {
        let refined = search.refine(&trace);
        trace.extend(refined);
    }
    let best = best_index(&trace).context("no evaluation finished")?;
    let mut determination = Vec::with_capacity(d);
    let interrupted = search.stopped();
    if d > 0 && !interrupted {
        let (probed, determined) = search.probe(&trace[best]);
        determination = determined;
        trace.extend(probed);
    }
    events.event(&Event::CalibrationEnded);
    // A probe may have found a better point: it is reported as the best.
    let best = best_index(&trace).context("no evaluation finished")?;
    Ok(CalibrationOutcome {
        trace,
        best,
        determination,
        wall_s: start_time.elapsed().as_secs_f64(),
        interrupted,
    })
}

/// The search's stages, each evaluating in parallel on `pool` and telling
/// `note` of every evaluation; `stop` polled between evaluations.
struct Search<'a> {
    cal: &'a Calibration,
    pool: &'a rayon::ThreadPool,
    note: &'a (dyn Fn(&Evaluation) + Sync),
    stop: &'a AtomicBool,
}

impl Search<'_> {
    /// The stop flag is set.
    fn stopped(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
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
        let probes = 2 * cal.params.len();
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

    /// The probes: does each parameter matter? Two evaluations per
    /// parameter at ±[`PROBE_STEP`] around `best` (clamped into the cube),
    /// and what they say.
    fn probe(&self, best: &Evaluation) -> (Vec<Evaluation>, Vec<Determination>) {
        let centre = &best.unit;
        let points: Vec<Vec<f64>> = (0..self.cal.params.len())
            .flat_map(|j| {
                [-PROBE_STEP, PROBE_STEP].map(|s| {
                    let mut p = centre.clone();
                    p[j] = (p[j] + s).clamp(0.0, 1.0);
                    p
                })
            })
            .collect();
        let probed: Vec<Evaluation> = self.pool.install(|| {
            points
                .par_iter()
                .map_init(Workspace::new, |ws, u| {
                    let e = evaluate(self.cal, ws, u, Phase::Probe);
                    (self.note)(&e);
                    e
                })
                .collect()
        });
        let determination = determination(&probed, centre, best.objective);
        (probed, determination)
    }
}

/// Per parameter, the rise of the objective from `j_best` at `centre` to
/// the better of its two probes in `probed` (in parameter order).
fn determination(probed: &[Evaluation], centre: &[f64], j_best: f64) -> Vec<Determination> {
    probed
        .chunks(2)
        .enumerate()
        .map(|(j, pair)| {
            // A probe clamped back onto the best point (it sits on a bound)
            // says nothing: the other side decides.
            let moved = |e: &Evaluation| e.unit[j] != centre[j];
            let rise = pair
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
