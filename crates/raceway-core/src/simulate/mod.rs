//! One case, end to end: validate the solver settings, find the static
//! equilibrium, integrate (settle, then record at q·f_sr), band-limit and
//! decimate, and extract the features (MODEL.md §5–7).
//!
//! The choice of ball model and integrator is made once, here, and the hot
//! loop is a monomorphised generic function (push the `if` up).

use realfft::RealFftPlanner;
use rustfft::FftPlanner;

use crate::error::CaseError;
use crate::model::batch::{InertialBatch, LANES};
use crate::model::bearing::{
    ContactObserver, InertialBearing, MasslessBearing, X_ACCEL, Y_ACCEL, state_scales,
};
use crate::model::equilibrium::{self, Equilibrium};
use crate::model::params::{BallModel, CaseParams};
use crate::signal::features::{Features, spectral_features, time_stats};
use crate::signal::poincare::{Periodicity, SectionSampler};
use crate::signal::sampling::Decimator;
use crate::signal::spectrum::SpectrumPlan;
use crate::solve::integrate::{AdaptiveError, Dopri5, Rk4, Tolerances};
use crate::solve::ode::OdeSystem;

/// The integration method and its accuracy setting.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Method {
    /// Classical RK4 at a fixed step that divides 1/(q f_sr).
    Rk4 {
        /// Step, s.
        step_s: f64,
    },
    /// Dormand–Prince 5(4) with dense output. The absolute tolerance of each
    /// state component is rtol × its scale (1 µm for displacements, 1 mm/s
    /// for velocities; see [`crate::model::bearing::state_scales`]).
    Adaptive {
        /// Relative tolerance.
        rtol: f64,
    },
}

impl Method {
    /// The name used in sweep files and output columns.
    pub fn name(&self) -> &'static str {
        match self {
            Method::Rk4 { .. } => "rk4",
            Method::Adaptive { .. } => "adaptive",
        }
    }
}

/// Integration and recording settings (MODEL.md §6).
#[derive(Clone, Debug, PartialEq)]
pub struct SolverConfig {
    /// Integrator.
    pub method: Method,
    /// Simulated time integrated and discarded before the record, s.
    pub settle_s: f64,
    /// Length of the record, s.
    pub record_s: f64,
    /// Recorded sample rate f_sr, Hz.
    pub sample_rate_hz: f64,
    /// Internal oversampling factor q (anti-aliasing).
    pub oversample: usize,
    /// Return the recorded signals in [`CaseResult::signals`].
    pub keep_signals: bool,
    /// Return the spectra in [`CaseResult::spectrum`].
    pub keep_spectrum: bool,
}

impl SolverConfig {
    /// MODEL.md §6: RK4 at 1 µs, 0.1 s settle, 1 s record at 20 kHz, q = 10.
    pub fn contract_defaults() -> SolverConfig {
        SolverConfig {
            method: Method::Rk4 { step_s: 1e-6 },
            settle_s: 0.1,
            record_s: 1.0,
            sample_rate_hz: 20_000.0,
            oversample: 10,
            keep_signals: false,
            keep_spectrum: false,
        }
    }

    /// N = round(record_s × f_sr).
    pub fn record_len(&self) -> usize {
        (self.record_s * self.sample_rate_hz).round() as usize
    }

    /// The internal sample period 1/(q f_sr), s.
    pub fn internal_period_s(&self) -> f64 {
        1.0 / (self.oversample as f64 * self.sample_rate_hz)
    }

    /// Checks these settings for `params` without running anything: the
    /// ranges of every setting and, for RK4, that the step divides the
    /// internal sample period (the error names the nearest steps that do,
    /// or the largest valid step and the stability limit). The same checks
    /// run at the start of [`simulate`]; a runner calls this to reject a
    /// sweep before any case runs.
    pub fn check(&self, params: &CaseParams) -> Result<(), CaseError> {
        self.validate()?;
        if let Method::Rk4 { step_s } = self.method {
            let eq = equilibrium::solve(params)?;
            steps_per_period(
                step_s,
                self.internal_period_s(),
                stability_limit_s(params, &eq),
            )?;
        }
        Ok(())
    }

    /// The name of the setting an error of [`SolverConfig::check`] is about
    /// (as spelled in sweep files), if any.
    pub fn error_setting(error: &CaseError) -> Option<&'static str> {
        match error {
            CaseError::Solver { field, .. } => Some(field),
            CaseError::StepDoesNotDivide { .. } | CaseError::StepExceedsSamplePeriod { .. } => {
                Some("step_s")
            }
            _ => None,
        }
    }

    fn validate(&self) -> Result<(), CaseError> {
        let bad = |field: &'static str, value: f64, requirement: &str| CaseError::Solver {
            field,
            value,
            requirement: requirement.to_string(),
        };
        if !(self.sample_rate_hz.is_finite() && self.sample_rate_hz > 0.0) {
            return Err(bad("sample_rate_hz", self.sample_rate_hz, "must be > 0"));
        }
        if !(self.record_s.is_finite() && self.record_s > 0.0) {
            return Err(bad("record_s", self.record_s, "must be > 0"));
        }
        if self.record_len() < 64 {
            return Err(bad(
                "record_s",
                self.record_s,
                "record_s × sample_rate_hz must give at least 64 samples",
            ));
        }
        if self.record_len() > 50_000_000 {
            return Err(bad(
                "record_s",
                self.record_s,
                "at most 5e7 recorded samples",
            ));
        }
        if !(self.settle_s.is_finite() && self.settle_s >= 0.0) {
            return Err(bad("settle_s", self.settle_s, "must be >= 0"));
        }
        if self.oversample == 0 || self.oversample > 1000 {
            return Err(bad(
                "oversample",
                self.oversample as f64,
                "must be in 1..=1000",
            ));
        }
        match self.method {
            Method::Rk4 { step_s } => {
                if !(step_s.is_finite() && step_s > 0.0) {
                    return Err(bad("step_s", step_s, "must be > 0"));
                }
            }
            Method::Adaptive { rtol } => {
                if !(rtol.is_finite() && (1e-14..=1e-1).contains(&rtol)) {
                    return Err(bad("rtol", rtol, "must be in [1e-14, 0.1]"));
                }
            }
        }
        Ok(())
    }
}

/// Work counters of a case.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SolverStats {
    /// Accepted integrator steps.
    pub steps: u64,
    /// Rejected steps (adaptive only).
    pub rejected_steps: u64,
    /// Right-hand-side evaluations: the integrator's plus one per internal
    /// sample (the recorded acceleration is evaluated from the equations).
    pub rhs_evals: u64,
}

/// The static equilibrium that started the case.
#[derive(Clone, Debug, PartialEq)]
pub struct EquilibriumSummary {
    /// Inner-ring x, µm.
    pub x_um: f64,
    /// Inner-ring y (along the load), µm.
    pub y_um: f64,
    /// Largest ball load, N.
    pub max_ball_load_n: f64,
    /// Newton iterations.
    pub iterations: usize,
}

/// The recorded (anti-aliased, decimated) signals.
#[derive(Clone, Debug, PartialEq)]
pub struct RecordedSignals {
    /// f_sr, Hz.
    pub sample_rate_hz: f64,
    /// Simulated time of the first sample, s.
    pub start_time_s: f64,
    /// Inner-ring ẍ, m/s².
    pub accel_x_ms2: Vec<f64>,
    /// Inner-ring ÿ (the vibration signal), m/s².
    pub accel_y_ms2: Vec<f64>,
}

/// The amplitude and squared-envelope spectra of ÿ, bins k = 0..=N/2.
#[derive(Clone, Debug, PartialEq)]
pub struct SpectrumOutput {
    /// Bin spacing f_sr / N, Hz: f_k = k × bin_hz.
    pub bin_hz: f64,
    /// Hann amplitude spectrum A_k, m/s².
    pub amp_ms2: Vec<f64>,
    /// Squared-envelope spectrum, (m/s²)².
    pub env_amp_ms2sq: Vec<f64>,
}

/// Everything one case produces.
#[derive(Clone, Debug, PartialEq)]
pub struct CaseResult {
    /// The features (MODEL.md §7).
    pub features: Features,
    /// Work done.
    pub stats: SolverStats,
    /// The starting equilibrium.
    pub equilibrium: EquilibriumSummary,
    /// The stroboscopic Poincaré section: inner-ring y at each BPFO period
    /// of the record, µm (for bifurcation diagrams).
    pub section_y_um: Vec<f64>,
    /// Present when [`SolverConfig::keep_signals`].
    pub signals: Option<RecordedSignals>,
    /// Present when [`SolverConfig::keep_spectrum`].
    pub spectrum: Option<SpectrumOutput>,
}

/// Reusable FFT plans and buffers: one per thread, reused across cases, so
/// that a sweep plans each transform length once.
pub struct Workspace {
    real_planner: RealFftPlanner<f64>,
    complex_planner: FftPlanner<f64>,
    decimator: Option<Decimator>,
    spectrum: Option<SpectrumPlan>,
    internal_y: Vec<f64>,
    internal_x: Vec<f64>,
    recorded_y: Vec<f64>,
    recorded_x: Vec<f64>,
    /// Internal buffers (ÿ, ẍ) of each lane of a batch.
    lane_buffers: Vec<(Vec<f64>, Vec<f64>)>,
    simd: Simd,
}

/// Which instructions batched cases may use.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Simd {
    /// The widest this CPU has (AVX2 on x86-64 when present).
    Best,
    /// The build's baseline only (SSE2 on x86-64), for comparisons.
    Baseline,
}

impl std::fmt::Debug for Workspace {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Workspace").finish_non_exhaustive()
    }
}

/// Runs one case with a fresh [`Workspace`]. A sweep should keep one
/// workspace per thread and call [`Workspace::simulate`].
pub fn simulate(params: &CaseParams, config: &SolverConfig) -> Result<CaseResult, CaseError> {
    Workspace::new().simulate(params, config)
}

/// What the recording loop hands back.
struct Recording {
    stats: SolverStats,
    periodicity: Periodicity,
    section_y_um: Vec<f64>,
    max_contact_force_n: f64,
}

/// RK4 stability boundary on the imaginary axis, |hλ| ≤ 2√2.
const RK4_STABILITY_RADIUS: f64 = 2.828;

/// Largest physically meaningful displacement: a tenth of the ball diameter.
fn displacement_bound_m(params: &CaseParams) -> f64 {
    0.1 * params.spec().ball_diameter_m
}

/// Estimate of RK4's largest stable step for the stiffness at the
/// equilibrium: 2√2/ω_max with ω_max² the largest of (k_i + k_o)/m_b over
/// the balls (inertial) and Σ k_j / m_s for the ring, k = dQ/dδ = 1.5 K^{2/3} Q^{1/3}.
fn stability_limit_s(params: &CaseParams, eq: &Equilibrium) -> f64 {
    let s = params.spec();
    let h = params.hertz();
    let k = |kk: f64, q: f64| 1.5 * kk.powf(2.0 / 3.0) * q.max(0.0).cbrt();
    let mut omega_sq_max = 0.0f64;
    let mut ring_k = 0.0;
    for (&qi, &qo) in eq.inner_load_n.iter().zip(&eq.outer_load_n) {
        match s.balls {
            BallModel::Inertial => {
                let (ki, ko) = (k(h.inner_n_per_m15, qi), k(h.outer_n_per_m15, qo));
                omega_sq_max = omega_sq_max.max((ki + ko) / s.ball_mass_kg);
                if ki + ko > 0.0 {
                    ring_k += ki * ko / (ki + ko);
                }
            }
            BallModel::Massless => ring_k += k(h.series_n_per_m15, qi),
        }
    }
    omega_sq_max = omega_sq_max.max(ring_k / s.shaft_mass_kg);
    if omega_sq_max == 0.0 {
        // No contact at equilibrium (no load): estimate from one ball
        // carrying its centrifugal force or 1 N, whichever is larger.
        let q = params.centrifugal_force_n().max(1.0);
        let stiff = match s.balls {
            BallModel::Inertial => {
                (k(h.inner_n_per_m15, q) + k(h.outer_n_per_m15, q)) / s.ball_mass_kg
            }
            BallModel::Massless => k(h.series_n_per_m15, q) / s.shaft_mass_kg,
        };
        omega_sq_max = stiff;
    }
    if omega_sq_max > 0.0 {
        RK4_STABILITY_RADIUS / omega_sq_max.sqrt()
    } else {
        f64::INFINITY
    }
}

/// The step m = P/h must be a whole number (to 1e-9 relative).
fn steps_per_period(step_s: f64, period_s: f64, stability_limit_s: f64) -> Result<u64, CaseError> {
    let ratio = period_s / step_s;
    let m = ratio.round();
    if m >= 1.0 && (ratio - m).abs() <= 1e-9 * ratio {
        return Ok(m as u64);
    }
    if ratio < 1.0 {
        return Err(CaseError::StepExceedsSamplePeriod {
            step_s,
            sample_period_s: period_s,
            stability_limit_s,
        });
    }
    Err(CaseError::StepDoesNotDivide {
        step_s,
        sample_period_s: period_s,
        nearest_below_s: period_s / ratio.ceil(),
        nearest_above_s: period_s / ratio.floor(),
    })
}

/// What a case needs before integration: the equilibrium (its start), the
/// step check, the divergence guard and the recording plan.
struct Prepared {
    eq: Equilibrium,
    y0: Vec<f64>,
    steps_per_sample: Option<u64>,
    guard: Guard,
    plan: RecordPlan,
}

/// Validates the settings, solves the static equilibrium and plans the
/// recording; a non-dividing step is rejected before any integration.
fn prepare(params: &CaseParams, config: &SolverConfig) -> Result<Prepared, CaseError> {
    config.validate()?;
    let period_s = config.internal_period_s();
    // The equilibrium is cheap (microseconds) and gives the stability
    // estimate.
    let eq = equilibrium::solve(params)?;
    let stability_limit_s = stability_limit_s(params, &eq);
    let steps_per_sample = match config.method {
        Method::Rk4 { step_s } => Some(steps_per_period(step_s, period_s, stability_limit_s)?),
        Method::Adaptive { .. } => None,
    };
    let y0 = eq.initial_state(params.spec().balls);
    let internal_len = config.record_len() * config.oversample;
    let settle_periods = (config.settle_s / period_s - 1e-9).ceil().max(0.0) as u64;
    let guard = Guard {
        adaptive: matches!(config.method, Method::Adaptive { .. }),
        bound_m: displacement_bound_m(params),
        stability_limit_s,
        period_s,
    };
    let plan = RecordPlan {
        section_period_s: 1.0 / params.kinematics().bpfo_hz,
        settle_periods,
        period_s,
        internal_len,
    };
    Ok(Prepared {
        eq,
        y0,
        steps_per_sample,
        guard,
        plan,
    })
}

impl Default for Workspace {
    fn default() -> Self {
        Workspace::new()
    }
}

impl Workspace {
    /// An empty workspace; plans are made on first use for each length.
    pub fn new() -> Workspace {
        Workspace {
            real_planner: RealFftPlanner::new(),
            complex_planner: FftPlanner::new(),
            decimator: None,
            spectrum: None,
            internal_y: Vec::new(),
            internal_x: Vec::new(),
            recorded_y: Vec::new(),
            recorded_x: Vec::new(),
            lane_buffers: Vec::new(),
            simd: Simd::Best,
        }
    }

    /// Restricts the instructions batched cases may use (the default is
    /// [`Simd::Best`]); results are the same either way.
    pub fn set_simd(&mut self, simd: Simd) {
        self.simd = simd;
    }

    /// Runs one case (see the module docs), reusing plans and buffers.
    pub fn simulate(
        &mut self,
        params: &CaseParams,
        config: &SolverConfig,
    ) -> Result<CaseResult, CaseError> {
        let prepared = prepare(params, config)?;
        let recording = self.record_one(params, config, &prepared)?;
        Ok(self.finish(params, config, &prepared, recording))
    }

    /// Runs several cases with one solver configuration and returns their
    /// results in order: each exactly as [`Workspace::simulate`] would
    /// (bitwise the same features), but fixed-step cases of the inertial
    /// model with the same ball count go through the integrator
    /// [`LANES`] (or, for a remainder, two) at a time, one per SIMD lane
    /// ([`crate::model::batch`]), which is
    /// several times cheaper per case. Whatever cannot be batched (the
    /// adaptive method, massless balls, a short group) runs one by one.
    pub fn simulate_batch(
        &mut self,
        cases: &[&CaseParams],
        config: &SolverConfig,
    ) -> Vec<Result<CaseResult, CaseError>> {
        let mut out: Vec<Option<Result<CaseResult, CaseError>>> = vec![None; cases.len()];
        let mut prepared: Vec<Option<Prepared>> = Vec::with_capacity(cases.len());
        for (slot, params) in out.iter_mut().zip(cases) {
            match prepare(params, config) {
                Ok(p) => prepared.push(Some(p)),
                Err(e) => {
                    *slot = Some(Err(e));
                    prepared.push(None);
                }
            }
        }
        // Batchable cases, grouped by ball count, in case order.
        let mut groups: Vec<(usize, Vec<usize>)> = Vec::new();
        let mut single: Vec<usize> = Vec::new();
        for (i, p) in prepared.iter().enumerate() {
            let Some(p) = p else { continue };
            let spec = cases[i].spec();
            let batchable = p.steps_per_sample.is_some()
                && spec.balls == BallModel::Inertial
                && spec.n_balls <= crate::model::bearing::SMALL_BALLS;
            if !batchable {
                single.push(i);
                continue;
            }
            match groups.iter_mut().find(|(n, _)| *n == spec.n_balls) {
                Some((_, ids)) => ids.push(i),
                None => groups.push((spec.n_balls, vec![i])),
            }
        }
        for (_, ids) in groups {
            let mut chunks = ids.chunks_exact(LANES);
            for chunk in &mut chunks {
                self.record_lanes::<LANES>(chunk, cases, config, &prepared, &mut out);
            }
            // A remainder of two or three: two lanes (half a register, still
            // cheaper per case than one at a time), then at most one alone.
            let mut pairs = chunks.remainder().chunks_exact(2);
            for pair in &mut pairs {
                self.record_lanes::<2>(pair, cases, config, &prepared, &mut out);
            }
            single.extend_from_slice(pairs.remainder());
        }
        for i in single {
            let p = prepared[i].as_ref().expect("prepared");
            out[i] = Some(
                self.record_one(cases[i], config, p)
                    .map(|r| self.finish(cases[i], config, p, r)),
            );
        }
        out.into_iter()
            .map(|r| r.expect("every case has a result"))
            .collect()
    }

    /// [`Workspace::record_batch`] of the L cases `ids` (indices into
    /// `cases` and `prepared`), their results into `out`.
    fn record_lanes<const L: usize>(
        &mut self,
        ids: &[usize],
        cases: &[&CaseParams],
        config: &SolverConfig,
        prepared: &[Option<Prepared>],
        out: &mut [Option<Result<CaseResult, CaseError>>],
    ) {
        let results = self.record_batch::<L>(
            std::array::from_fn(|l| cases[ids[l]]),
            config,
            std::array::from_fn(|l| prepared[ids[l]].as_ref().expect("prepared")),
        );
        for (&i, result) in ids.iter().zip(results) {
            out[i] = Some(result);
        }
    }

    /// Records one case into `internal_y`, `internal_x`.
    fn record_one(
        &mut self,
        params: &CaseParams,
        config: &SolverConfig,
        prepared: &Prepared,
    ) -> Result<Recording, CaseError> {
        let internal_len = prepared.plan.internal_len;
        self.internal_y.resize(internal_len, 0.0);
        self.internal_x.resize(internal_len, 0.0);
        let spec = params.spec();
        let job = RecordJob {
            y0: &prepared.y0,
            config,
            steps_per_sample: prepared.steps_per_sample,
            plan: &prepared.plan,
            guard: &prepared.guard,
            balls: spec.balls,
            n_balls: spec.n_balls,
        };
        match spec.balls {
            BallModel::Inertial => self.record(&InertialBearing::new(params), &job),
            BallModel::Massless => self.record(&MasslessBearing::new(params), &job),
        }
    }

    /// Records L fixed-step inertial cases of one ball count
    /// together, then finishes each.
    fn record_batch<const L: usize>(
        &mut self,
        params: [&CaseParams; L],
        config: &SolverConfig,
        preps: [&Prepared; L],
    ) -> [Result<CaseResult, CaseError>; L] {
        let internal_len = preps[0].plan.internal_len;
        self.lane_buffers
            .resize_with(L, || (Vec::new(), Vec::new()));
        for (by, bx) in &mut self.lane_buffers {
            by.resize(internal_len, 0.0);
            bx.resize(internal_len, 0.0);
        }
        let batch =
            InertialBatch::<L>::new(std::array::from_fn(|l| InertialBearing::new(params[l])))
                .expect("one ball count, within the stack buffers");
        let steps_per_sample = preps[0].steps_per_sample.expect("fixed step");
        let recordings = {
            let mut sinks: Vec<Sink<'_>> = self
                .lane_buffers
                .iter_mut()
                .zip(preps)
                .map(|((by, bx), p)| Sink::new(&p.plan, by, bx, batch.lane_dim()))
                .collect();
            let stats =
                record_rk4_batch_dispatch(self.simd, &batch, preps, steps_per_sample, &mut sinks);
            let mut sinks = sinks.into_iter();
            stats.map(|st| {
                let sink = sinks.next().expect("one sink per lane");
                st.map(|st| sink.into_recording(st))
            })
        };
        let mut results = recordings.into_iter().enumerate().map(|(l, rec)| {
            rec.map(|rec| {
                std::mem::swap(&mut self.internal_y, &mut self.lane_buffers[l].0);
                std::mem::swap(&mut self.internal_x, &mut self.lane_buffers[l].1);
                let r = self.finish(params[l], config, preps[l], rec);
                std::mem::swap(&mut self.internal_y, &mut self.lane_buffers[l].0);
                std::mem::swap(&mut self.internal_x, &mut self.lane_buffers[l].1);
                r
            })
        });
        std::array::from_fn(|_| results.next().expect("one result per lane"))
    }

    /// Anti-aliases and decimates the recording in `internal_y`,
    /// `internal_x`, and extracts the features.
    fn finish(
        &mut self,
        params: &CaseParams,
        config: &SolverConfig,
        prepared: &Prepared,
        recording: Recording,
    ) -> CaseResult {
        let eq = &prepared.eq;
        let n = config.record_len();
        let q = config.oversample;
        let settle_periods = prepared.plan.settle_periods;
        let period_s = prepared.plan.period_s;
        // Anti-alias and decimate.
        if self
            .decimator
            .as_ref()
            .is_none_or(|d| d.record_len() != n || d.oversample() != q)
        {
            self.decimator = Some(Decimator::new(n, q, &mut self.real_planner));
        }
        let decimator = self.decimator.as_mut().expect("just built");
        self.recorded_y.resize(n, 0.0);
        decimator.decimate(&self.internal_y, &mut self.recorded_y);
        if config.keep_signals {
            self.recorded_x.resize(n, 0.0);
            decimator.decimate(&self.internal_x, &mut self.recorded_x);
        }

        // Features.
        if self.spectrum.as_ref().is_none_or(|p| p.len() != n) {
            self.spectrum = Some(SpectrumPlan::new(
                n,
                &mut self.real_planner,
                &mut self.complex_planner,
            ));
        }
        let plan = self.spectrum.as_mut().expect("just built");
        let kin = params.kinematics();
        let spectral = spectral_features(plan, &self.recorded_y, config.sample_rate_hz, kin);
        let ts = time_stats(&self.recorded_y);
        let [l1, l2, l3, ls] = spectral.lines;
        let features = Features {
            bpfo_hz: kin.bpfo_hz,
            bpfi_hz: kin.bpfi_hz,
            ftf_hz: kin.ftf_hz,
            bsf_hz: kin.bsf_hz,
            shaft_hz: kin.shaft_hz,
            bpfo_peak_hz: l1.0,
            bpfo_peak_amp_ms2: l1.1,
            bpfo2_peak_hz: l2.0,
            bpfo2_peak_amp_ms2: l2.1,
            bpfo3_peak_hz: l3.0,
            bpfo3_peak_amp_ms2: l3.1,
            shaft_peak_hz: ls.0,
            shaft_peak_amp_ms2: ls.1,
            rms_ms2: ts.rms,
            peak_ms2: ts.peak,
            crest_factor: ts.crest_factor,
            kurtosis: ts.kurtosis,
            env_bpfo_amp_ms2sq: spectral.env_bpfo_amp,
            response_period: f64::from(recording.periodicity.response_period),
            poincare_spread_um: recording.periodicity.poincare_spread_um,
            max_contact_force_n: recording.max_contact_force_n,
            max_ball_load_n: eq.max_ball_load_n(),
            static_deflection_um: eq.y_m * 1e6,
        };
        let spectrum = config.keep_spectrum.then(|| SpectrumOutput {
            bin_hz: config.sample_rate_hz / n as f64,
            amp_ms2: plan.amplitude().to_vec(),
            env_amp_ms2sq: plan.envelope().to_vec(),
        });
        let signals = config.keep_signals.then(|| RecordedSignals {
            sample_rate_hz: config.sample_rate_hz,
            start_time_s: settle_periods as f64 * period_s,
            accel_x_ms2: self.recorded_x.clone(),
            accel_y_ms2: self.recorded_y.clone(),
        });
        CaseResult {
            features,
            stats: recording.stats,
            equilibrium: EquilibriumSummary {
                x_um: eq.x_m * 1e6,
                y_um: eq.y_m * 1e6,
                max_ball_load_n: eq.max_ball_load_n(),
                iterations: eq.iterations,
            },
            section_y_um: recording.section_y_um,
            signals,
            spectrum,
        }
    }

    fn record<M: OdeSystem + ContactObserver>(
        &mut self,
        model: &M,
        job: &RecordJob<'_>,
    ) -> Result<Recording, CaseError> {
        let RecordJob {
            y0,
            config,
            steps_per_sample,
            plan,
            guard,
            balls,
            n_balls,
        } = *job;
        let mut sink = Sink::new(
            plan,
            &mut self.internal_y,
            &mut self.internal_x,
            model.dim(),
        );
        let stats = match (config.method, steps_per_sample) {
            (Method::Rk4 { .. }, Some(m)) => record_rk4(model, y0, m, plan, guard, &mut sink)?,
            (Method::Adaptive { rtol }, _) => {
                let atol = state_scales(balls, n_balls)
                    .into_iter()
                    .map(|s| s * rtol)
                    .collect();
                record_adaptive(model, y0, Tolerances { rtol, atol }, plan, guard, &mut sink)?
            }
            (Method::Rk4 { .. }, None) => unreachable!("RK4 steps are checked before recording"),
        };
        Ok(sink.into_recording(stats))
    }
}

/// Where the internal samples go.
struct Sink<'a> {
    section: SectionSampler,
    internal_y: &'a mut [f64],
    internal_x: &'a mut [f64],
    dy: Vec<f64>,
    max_contact_force_n: f64,
    observations: u64,
}

impl<'a> Sink<'a> {
    /// An empty sink for `plan` writing into the internal buffers.
    fn new(
        plan: &RecordPlan,
        internal_y: &'a mut [f64],
        internal_x: &'a mut [f64],
        dim: usize,
    ) -> Sink<'a> {
        Sink {
            section: SectionSampler::new(
                plan.settle_periods as f64 * plan.period_s,
                plan.section_period_s,
            ),
            internal_y,
            internal_x,
            dy: vec![0.0; dim],
            max_contact_force_n: 0.0,
            observations: 0,
        }
    }

    /// Records sample `i` at (t, y): ÿ and ẍ from the equations of motion.
    #[inline]
    fn observe<M: ContactObserver>(&mut self, model: &M, i: usize, t_s: f64, y: &[f64]) {
        let q_max = model.rhs_and_max_contact_force_n(t_s, y, &mut self.dy);
        let (ax, ay) = (self.dy[X_ACCEL], self.dy[Y_ACCEL]);
        self.record_observation(i, ax, ay, q_max, [y[0], y[1], y[2], y[3]]);
    }

    /// Records sample `i` from an evaluation already made: the ring's ẍ, ÿ,
    /// the largest contact force and the ring state (x, y, ẋ, ẏ).
    #[inline]
    fn record_observation(
        &mut self,
        i: usize,
        accel_x_ms2: f64,
        accel_y_ms2: f64,
        q_max: f64,
        ring: [f64; 4],
    ) {
        self.observations += 1;
        self.internal_y[i] = accel_y_ms2;
        self.internal_x[i] = accel_x_ms2;
        self.max_contact_force_n = self.max_contact_force_n.max(q_max);
        self.section.record_range(ring);
    }

    /// Adds the Poincaré section points whose times fall in the RK4 step
    /// `step` (and inside the record), each from a partial step of
    /// `partial` from the step's start state, which `start` writes into
    /// `state`.
    fn section_points_in_step<S: OdeSystem + ?Sized>(
        &mut self,
        system: &S,
        partial: &mut Rk4,
        step: StepWindow,
        state: &mut [f64],
        start: impl Fn(&mut [f64]),
    ) {
        let StepWindow {
            t_j,
            h,
            record_end_s,
        } = step;
        loop {
            let t_k = self.section.next_time_s();
            if t_k >= t_j + h - 1e-9 * h || t_k > record_end_s {
                break;
            }
            start(state);
            if t_k - t_j > 1e-9 * h {
                partial.step(system, t_j, state, t_k - t_j);
            }
            self.section
                .push_point([state[0], state[1], state[2], state[3]]);
        }
    }

    /// Adds a section point at the very last sample time `t_s` when one
    /// is due there; `ring` is (x, y, ẋ, ẏ) at that time.
    fn section_point_at_end(&mut self, t_s: f64, h: f64, ring: [f64; 4]) {
        if (self.section.next_time_s() - t_s).abs() <= 1e-9 * h {
            self.section.push_point(ring);
        }
    }

    /// The recording, with the integrator's statistics.
    fn into_recording(self, stats: crate::solve::integrate::IntegratorStats) -> Recording {
        let periodicity = self.section.periodicity();
        let section_y_um = self.section.points().iter().map(|p| p[1] * 1e6).collect();
        Recording {
            stats: SolverStats {
                steps: stats.steps,
                rejected_steps: stats.rejected_steps,
                rhs_evals: stats.rhs_evals + self.observations,
            },
            periodicity,
            section_y_um,
            max_contact_force_n: self.max_contact_force_n,
        }
    }
}

/// One RK4 step of the recording: it starts at `t_j` and is `h` long; the
/// record ends at `record_end_s`.
#[derive(Clone, Copy)]
struct StepWindow {
    t_j: f64,
    h: f64,
    record_end_s: f64,
}

/// Everything one recording needs besides the model.
#[derive(Clone, Copy)]
struct RecordJob<'a> {
    y0: &'a [f64],
    config: &'a SolverConfig,
    steps_per_sample: Option<u64>,
    plan: &'a RecordPlan,
    guard: &'a Guard,
    balls: BallModel,
    n_balls: usize,
}

struct RecordPlan {
    /// The forcing period 1/BPFO, s: the Poincaré section's stride.
    section_period_s: f64,
    settle_periods: u64,
    period_s: f64,
    internal_len: usize,
}

struct Guard {
    adaptive: bool,
    bound_m: f64,
    stability_limit_s: f64,
    period_s: f64,
}

impl Guard {
    /// Fails the case when the state is non-finite or beyond the physical bound.
    fn check<M: ContactObserver>(
        &self,
        model: &M,
        t_s: f64,
        y: &[f64],
        step_s: f64,
    ) -> Result<(), CaseError> {
        let d = model.max_displacement_m(y);
        let reason = if !y.iter().all(|v| v.is_finite()) {
            "the state became non-finite".to_string()
        } else if d > self.bound_m {
            format!(
                "a displacement reached {:.3e} m, beyond the physical bound {:.3e} m (a tenth of the ball diameter)",
                d, self.bound_m
            )
        } else {
            return Ok(());
        };
        let suggested = {
            let target = 0.5 * self.stability_limit_s.min(self.period_s);
            self.period_s / (self.period_s / target).ceil()
        };
        let advice = if self.adaptive {
            "tighten rtol (the adaptive error control let the state run away)".to_string()
        } else {
            format!(
                "use a step below it that divides the sample period (e.g. step_s = {}) or \
                 method = \"adaptive\"",
                crate::error::Short(suggested)
            )
        };
        Err(CaseError::Diverged {
            time_s: t_s,
            step_s,
            stability_limit_s: self.stability_limit_s,
            suggested_step_s: suggested,
            reason,
            advice,
        })
    }
}

fn record_rk4<M: OdeSystem + ContactObserver>(
    model: &M,
    y0: &[f64],
    steps_per_sample: u64,
    plan: &RecordPlan,
    guard: &Guard,
    sink: &mut Sink<'_>,
) -> Result<crate::solve::integrate::IntegratorStats, CaseError> {
    // The exact step that divides the period.
    let h = plan.period_s / steps_per_sample as f64;
    let mut rk = Rk4::new(model.dim());
    // Partial steps to section times, from a copy of the state.
    let mut partial = Rk4::new(model.dim());
    let mut y = y0.to_vec();
    let total = plan.settle_periods + plan.internal_len as u64;
    let record_end_s = (total - 1) as f64 * plan.period_s;
    let mut section_state = y.clone();
    for p in 0..total {
        let t = p as f64 * plan.period_s;
        guard.check(model, t, &y, h)?;
        // A sample's evaluation f(t, y) is the next step's k1.
        let observed = p >= plan.settle_periods;
        if observed {
            let q_max = model.rhs_and_max_contact_force_n(t, &y, rk.derivative_mut());
            let k1 = rk.derivative_mut();
            let (ax, ay) = (k1[X_ACCEL], k1[Y_ACCEL]);
            let i = (p - plan.settle_periods) as usize;
            sink.record_observation(i, ax, ay, q_max, [y[0], y[1], y[2], y[3]]);
        }
        if p + 1 == total {
            sink.section_point_at_end(t, h, [y[0], y[1], y[2], y[3]]);
            break;
        }
        let section_here = sink.section.next_time_s() < t + plan.period_s - 1e-9 * h;
        for j in 0..steps_per_sample {
            let t_j = t + j as f64 * h;
            if section_here {
                let step = StepWindow {
                    t_j,
                    h,
                    record_end_s,
                };
                sink.section_points_in_step(model, &mut partial, step, &mut section_state, |s| {
                    s.copy_from_slice(&y)
                });
            }
            if j == 0 && observed {
                rk.step_from_derivative(model, t_j, &mut y, h);
            } else {
                rk.step(model, t_j, &mut y, h);
            }
        }
    }
    Ok(rk.stats + partial.stats)
}

/// [`record_rk4`] for L cases at once: the same loop, lane by lane
/// where the lanes differ (the guard, the samples, the section times) and
/// batched where they do not (the steps). Each lane's result is bitwise
/// what [`record_rk4`] gives for its case alone. A lane that fails is
/// reset to its start (so that it stays finite) and ignored from then on.
#[inline(always)]
fn record_rk4_batch<const L: usize>(
    batch: &InertialBatch<L>,
    preps: [&Prepared; L],
    steps_per_sample: u64,
    sinks: &mut [Sink<'_>],
) -> [Result<crate::solve::integrate::IntegratorStats, CaseError>; L] {
    let plan = &preps[0].plan;
    let h = plan.period_s / steps_per_sample as f64;
    let d = batch.lane_dim();
    let mut rk = Rk4::new(batch.dim());
    let mut partial: [Rk4; L] = std::array::from_fn(|_| Rk4::new(d));
    let mut y = vec![0.0; batch.dim()];
    for (l, p) in preps.iter().enumerate() {
        batch.insert_lane(&mut y, l, &p.y0);
    }
    let mut failed: [Option<CaseError>; L] = std::array::from_fn(|_| None);
    let bound_m: [f64; L] = std::array::from_fn(|l| preps[l].guard.bound_m);
    let mut lane_state = vec![0.0; d];
    let mut section_state = vec![0.0; d];
    let total = plan.settle_periods + plan.internal_len as u64;
    let record_end_s = (total - 1) as f64 * plan.period_s;
    for p in 0..total {
        let t = p as f64 * plan.period_s;
        let suspect = batch.lanes_beyond(&y, bound_m);
        for l in 0..L {
            if failed[l].is_some() || !suspect[l] {
                continue;
            }
            batch.extract_lane(&y, l, &mut lane_state);
            if let Err(e) = preps[l].guard.check(batch.lane(l), t, &lane_state, h) {
                failed[l] = Some(e);
                batch.insert_lane(&mut y, l, &preps[l].y0);
            }
        }
        if failed.iter().all(Option::is_some) {
            break;
        }
        let observed = p >= plan.settle_periods;
        if observed {
            let q_max = batch.rhs_and_max_contact_force_n(t, &y, rk.derivative_mut());
            let i = (p - plan.settle_periods) as usize;
            let k1 = rk.derivative_mut();
            for (l, sink) in sinks.iter_mut().enumerate() {
                let at = |c: usize| y[c * L + l];
                sink.record_observation(
                    i,
                    k1[X_ACCEL * L + l],
                    k1[Y_ACCEL * L + l],
                    q_max[l],
                    [at(0), at(1), at(2), at(3)],
                );
            }
        }
        if p + 1 == total {
            for (l, sink) in sinks.iter_mut().enumerate() {
                let at = |c: usize| y[c * L + l];
                sink.section_point_at_end(t, h, [at(0), at(1), at(2), at(3)]);
            }
            break;
        }
        let section_here: [bool; L] = std::array::from_fn(|l| {
            failed[l].is_none() && sinks[l].section.next_time_s() < t + plan.period_s - 1e-9 * h
        });
        for j in 0..steps_per_sample {
            let t_j = t + j as f64 * h;
            for l in (0..L).filter(|&l| section_here[l]) {
                let step = StepWindow {
                    t_j,
                    h,
                    record_end_s,
                };
                sinks[l].section_points_in_step(
                    batch.lane(l),
                    &mut partial[l],
                    step,
                    &mut section_state,
                    |s| batch.extract_lane(&y, l, s),
                );
            }
            if j == 0 && observed {
                rk.step_from_derivative(batch, t_j, &mut y, h);
            } else {
                rk.step(batch, t_j, &mut y, h);
            }
        }
    }
    let mut failed = failed.into_iter();
    std::array::from_fn(|l| match failed.next().expect("one per lane") {
        Some(e) => Err(e),
        None => Ok(rk.stats + partial[l].stats),
    })
}

/// [`record_rk4_batch`] compiled for AVX2 (four lanes fill a register).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn record_rk4_batch_avx2<const L: usize>(
    batch: &InertialBatch<L>,
    preps: [&Prepared; L],
    steps_per_sample: u64,
    sinks: &mut [Sink<'_>],
) -> [Result<crate::solve::integrate::IntegratorStats, CaseError>; L] {
    record_rk4_batch(batch, preps, steps_per_sample, sinks)
}

/// [`record_rk4_batch`] with AVX2 where the CPU has it (detected at run
/// time; the build targets the x86-64 baseline) and `simd` allows it, else
/// the baseline code. Both do the same IEEE operations (no FMA
/// contraction), so the results do not depend on which runs.
fn record_rk4_batch_dispatch<const L: usize>(
    simd: Simd,
    batch: &InertialBatch<L>,
    preps: [&Prepared; L],
    steps_per_sample: u64,
    sinks: &mut [Sink<'_>],
) -> [Result<crate::solve::integrate::IntegratorStats, CaseError>; L] {
    #[cfg(target_arch = "x86_64")]
    if simd == Simd::Best && std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: `record_rk4_batch_avx2` only requires AVX2, which the
        // CPU was just found to support.
        #[allow(unsafe_code)]
        return unsafe { record_rk4_batch_avx2(batch, preps, steps_per_sample, sinks) };
    }
    let _ = simd;
    record_rk4_batch(batch, preps, steps_per_sample, sinks)
}

fn record_adaptive<M: OdeSystem + ContactObserver>(
    model: &M,
    y0: &[f64],
    tol: Tolerances,
    plan: &RecordPlan,
    guard: &Guard,
    sink: &mut Sink<'_>,
) -> Result<crate::solve::integrate::IntegratorStats, CaseError> {
    const H0_S: f64 = 1e-7;
    // Cap the step so that no defect wave (≥ ~0.1 ms at the speeds of
    // interest) can be stepped over unseen.
    const H_MAX_S: f64 = 1e-4;
    const MAX_STEPS: u64 = 200_000_000;
    let mut solver = Dopri5::new(model, 0.0, y0, tol, H0_S, H_MAX_S, MAX_STEPS);
    let mut y = y0.to_vec();
    let mut section_state = y0.to_vec();
    let total = plan.settle_periods + plan.internal_len as u64;
    let record_end_s = (total - 1) as f64 * plan.period_s;
    for p in 0..total {
        let t = p as f64 * plan.period_s;
        while solver.t() < t {
            solver.step(model).map_err(|e| match e {
                AdaptiveError::StepSizeUnderflow { time_s, step_s } => {
                    CaseError::StepSizeUnderflow { time_s, step_s }
                }
                AdaptiveError::TooManySteps { time_s, max_steps } => {
                    CaseError::TooManySteps { time_s, max_steps }
                }
            })?;
            guard.check(model, solver.t(), solver.y(), solver.t() - solver.t_prev())?;
            // Section points inside the record, from the dense output.
            loop {
                let t_k = sink.section.next_time_s();
                if t_k > solver.t() || t_k > record_end_s {
                    break;
                }
                solver.interpolate(t_k, &mut section_state);
                let s = &section_state;
                sink.section.push_point([s[0], s[1], s[2], s[3]]);
            }
        }
        if p == 0 {
            y.copy_from_slice(solver.y());
        } else {
            solver.interpolate(t, &mut y);
        }
        if p >= plan.settle_periods {
            sink.observe(model, (p - plan.settle_periods) as usize, t, &y);
        }
    }
    Ok(solver.stats)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::defect::DefectProfile;
    use crate::model::params::CaseSpec;

    fn case(rpm: f64, amp_um: f64, load_n: f64) -> CaseParams {
        let mut spec = CaseSpec::paper_table1(rpm);
        spec.defect_amplitude_m = amp_um * 1e-6;
        spec.load_n = load_n;
        CaseParams::new(spec).unwrap()
    }

    /// Panics naming the first difference between two results.
    fn assert_same(
        a: &Result<CaseResult, CaseError>,
        b: &Result<CaseResult, CaseError>,
        what: &str,
    ) {
        match (a, b) {
            (Ok(a), Ok(b)) => {
                for ((name, _), (x, y)) in crate::FEATURE_COLUMNS
                    .iter()
                    .zip(a.features.values().into_iter().zip(b.features.values()))
                {
                    assert!(x.to_bits() == y.to_bits(), "{what}: {name} {x:e} vs {y:e}");
                }
                assert_eq!(a.stats, b.stats, "{what}: stats");
                assert_eq!(a.section_y_um, b.section_y_um, "{what}: section");
                assert_eq!(a.equilibrium, b.equilibrium, "{what}: equilibrium");
                assert!(a.signals == b.signals, "{what}: signals differ");
                assert!(a.spectrum == b.spectrum, "{what}: spectra differ");
            }
            (Err(a), Err(b)) => assert_eq!(a, b, "{what}"),
            (a, b) => panic!(
                "{what}: {:?} vs {:?}",
                a.as_ref().map(|_| "ok"),
                b.as_ref().map(|_| "ok")
            ),
        }
    }

    fn short_config() -> SolverConfig {
        SolverConfig {
            method: Method::Rk4 { step_s: 2.5e-6 },
            settle_s: 0.01,
            record_s: 0.05,
            keep_signals: true,
            keep_spectrum: true,
            ..SolverConfig::contract_defaults()
        }
    }

    /// Batched cases are bitwise the cases run alone, on both instruction
    /// sets, for lanes that differ in speed, defect, load and profile, with
    /// a short tail, a massless case and a case that cannot start.
    #[test]
    fn a_batch_is_bitwise_its_cases_run_alone() {
        let mut flat = CaseSpec::paper_table1(700.0);
        flat.defect_profile = DefectProfile::Flat;
        flat.defect_amplitude_m = 20e-6;
        let mut massless = CaseSpec::paper_table1(900.0);
        massless.balls = BallModel::Massless;
        let mut nine = CaseSpec::paper_table1(1100.0);
        nine.n_balls = 9;
        let cases = [
            case(1200.0, 10.0, 1000.0),
            case(300.0, 0.0, 500.0),
            CaseParams::new(flat).unwrap(),
            CaseParams::new(massless).unwrap(),
            case(900.0, 40.0, 2000.0),
            CaseParams::new(nine).unwrap(),
            case(2500.0, 5.0, 1500.0),
            case(600.0, 10.0, 800.0),
        ];
        let refs: Vec<&CaseParams> = cases.iter().collect();
        let config = short_config();
        let alone: Vec<_> = cases.iter().map(|p| simulate(p, &config)).collect();
        for simd in [Simd::Best, Simd::Baseline] {
            let mut ws = Workspace::new();
            ws.set_simd(simd);
            let batched = ws.simulate_batch(&refs, &config);
            for (i, (a, b)) in alone.iter().zip(&batched).enumerate() {
                assert_same(a, b, &format!("case {i} with {simd:?}"));
            }
        }
        // Samples reuse k1: one evaluation per sample and three per
        // observed step, four per other step.
        let stats = alone[0].as_ref().unwrap().stats;
        let samples = (config.record_len() * config.oversample) as u64;
        let settle = (config.settle_s / config.internal_period_s()).round() as u64;
        let steps = 2 * (settle + samples - 1);
        assert!(
            stats.steps >= steps && stats.steps <= steps + 60,
            "{stats:?}"
        );
        assert_eq!(
            stats.rhs_evals,
            4 * stats.steps - (samples - 1) + samples,
            "{stats:?}"
        );
    }

    /// One lane that diverges fails alone, with the error its case gets
    /// alone; the other lanes are unaffected.
    #[test]
    fn a_diverging_lane_fails_alone() {
        // 25 µs (q = 2) is beyond RK4's stability limit at 60 kN (14 µs)
        // but not at 1 kN (27 µs).
        let config = SolverConfig {
            method: Method::Rk4 { step_s: 25e-6 },
            oversample: 2,
            ..short_config()
        };
        let cases = [
            case(1200.0, 10.0, 1000.0),
            case(1200.0, 10.0, 60_000.0),
            case(300.0, 10.0, 200.0),
            case(600.0, 10.0, 500.0),
        ];
        let alone: Vec<_> = cases.iter().map(|p| simulate(p, &config)).collect();
        let refs: Vec<&CaseParams> = cases.iter().collect();
        let batched = Workspace::new().simulate_batch(&refs, &config);
        let outcome: Vec<_> = alone.iter().map(|r| r.as_ref().err()).collect();
        assert!(
            alone
                .iter()
                .any(|r| matches!(r, Err(CaseError::Diverged { .. }))),
            "{outcome:?}"
        );
        assert!(alone.iter().any(|r| r.is_ok()), "{outcome:?}");
        for (i, (a, b)) in alone.iter().zip(&batched).enumerate() {
            assert_same(a, b, &format!("case {i}"));
        }
    }
}
