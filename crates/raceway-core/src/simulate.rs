//! One case, end to end: validate the solver settings, find the static
//! equilibrium, integrate (settle, then record at q·f_sr), band-limit and
//! decimate, and extract the features (MODEL.md §5–7).
//!
//! The choice of ball model and integrator is made once, here, and the hot
//! loop is a monomorphised generic function (push the `if` up).

use realfft::RealFftPlanner;
use rustfft::FftPlanner;

use crate::equilibrium::{self, Equilibrium};
use crate::error::CaseError;
use crate::features::{Features, spectral_features, time_stats};
use crate::integrate::{AdaptiveError, Dopri5, Rk4, Tolerances};
use crate::model::{
    ContactObserver, InertialBearing, MasslessBearing, X_ACCEL, Y_ACCEL, state_scales,
};
use crate::ode::OdeSystem;
use crate::params::{BallModel, CaseParams};
use crate::poincare::{Periodicity, SectionSampler};
use crate::sampling::Decimator;
use crate::spectrum::SpectrumPlan;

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
    /// for velocities; see [`crate::model::state_scales`]).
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
        }
    }

    /// Runs one case (see the module docs), reusing plans and buffers.
    pub fn simulate(
        &mut self,
        params: &CaseParams,
        config: &SolverConfig,
    ) -> Result<CaseResult, CaseError> {
        config.validate()?;
        let period_s = config.internal_period_s();
        // The equilibrium is cheap (microseconds) and gives the stability
        // estimate; a non-dividing step is rejected before any integration.
        let eq = equilibrium::solve(params)?;
        let stability_limit_s = stability_limit_s(params, &eq);
        let steps_per_sample = match config.method {
            Method::Rk4 { step_s } => Some(steps_per_period(step_s, period_s, stability_limit_s)?),
            Method::Adaptive { .. } => None,
        };
        let spec = params.spec();
        let y0 = eq.initial_state(spec.balls);
        let n = config.record_len();
        let q = config.oversample;
        let internal_len = n * q;
        self.internal_y.resize(internal_len, 0.0);
        self.internal_x.resize(internal_len, 0.0);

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
        let job = RecordJob {
            y0: &y0,
            config,
            steps_per_sample,
            plan: &plan,
            guard: &guard,
            balls: spec.balls,
            n_balls: spec.n_balls,
        };
        let recording = match spec.balls {
            BallModel::Inertial => self.record(&InertialBearing::new(params), &job)?,
            BallModel::Massless => self.record(&MasslessBearing::new(params), &job)?,
        };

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
        Ok(CaseResult {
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
        })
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
        let mut sink = Sink {
            section: SectionSampler::new(
                plan.settle_periods as f64 * plan.period_s,
                plan.section_period_s,
            ),
            internal_y: &mut self.internal_y,
            internal_x: &mut self.internal_x,
            dy: vec![0.0; model.dim()],
            max_contact_force_n: 0.0,
            observations: 0,
        };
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
        let stats = SolverStats {
            steps: stats.steps,
            rejected_steps: stats.rejected_steps,
            rhs_evals: stats.rhs_evals + sink.observations,
        };
        let periodicity = sink.section.periodicity();
        let section_y_um = sink.section.points().iter().map(|p| p[1] * 1e6).collect();
        Ok(Recording {
            stats,
            periodicity,
            section_y_um,
            max_contact_force_n: sink.max_contact_force_n,
        })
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

impl Sink<'_> {
    /// Records sample `i` at (t, y): ÿ and ẍ from the equations of motion.
    #[inline]
    fn observe<M: ContactObserver>(&mut self, model: &M, i: usize, t_s: f64, y: &[f64]) {
        let q_max = model.rhs_and_max_contact_force_n(t_s, y, &mut self.dy);
        self.observations += 1;
        self.internal_y[i] = self.dy[Y_ACCEL];
        self.internal_x[i] = self.dy[X_ACCEL];
        self.max_contact_force_n = self.max_contact_force_n.max(q_max);
        self.section.record_range([y[0], y[1], y[2], y[3]]);
    }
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
) -> Result<crate::integrate::IntegratorStats, CaseError> {
    // The exact step that divides the period.
    let h = plan.period_s / steps_per_sample as f64;
    let mut rk = Rk4::new(model.dim());
    let mut y = y0.to_vec();
    let total = plan.settle_periods + plan.internal_len as u64;
    let record_end_s = (total - 1) as f64 * plan.period_s;
    let mut section_state = y.clone();
    for p in 0..total {
        let t = p as f64 * plan.period_s;
        guard.check(model, t, &y, h)?;
        if p >= plan.settle_periods {
            sink.observe(model, (p - plan.settle_periods) as usize, t, &y);
        }
        if p + 1 == total {
            // A section time on the very last sample.
            let t_k = sink.section.next_time_s();
            if (t_k - t).abs() <= 1e-9 * h {
                sink.section.push_point([y[0], y[1], y[2], y[3]]);
            }
            break;
        }
        let period_end_s = t + plan.period_s;
        if sink.section.next_time_s() >= period_end_s - 1e-9 * h {
            rk.advance(model, t, &mut y, h, steps_per_sample);
            continue;
        }
        // A section time falls in this period: step by step, and take a
        // partial step from the grid point before it.
        for j in 0..steps_per_sample {
            let t_j = t + j as f64 * h;
            loop {
                let t_k = sink.section.next_time_s();
                if t_k >= t_j + h - 1e-9 * h || t_k > record_end_s {
                    break;
                }
                section_state.copy_from_slice(&y);
                if t_k - t_j > 1e-9 * h {
                    rk.step(model, t_j, &mut section_state, t_k - t_j);
                }
                let s = &section_state;
                sink.section.push_point([s[0], s[1], s[2], s[3]]);
            }
            rk.step(model, t_j, &mut y, h);
        }
    }
    Ok(rk.stats)
}

fn record_adaptive<M: OdeSystem + ContactObserver>(
    model: &M,
    y0: &[f64],
    tol: Tolerances,
    plan: &RecordPlan,
    guard: &Guard,
    sink: &mut Sink<'_>,
) -> Result<crate::integrate::IntegratorStats, CaseError> {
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
