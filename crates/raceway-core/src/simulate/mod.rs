//! One case, end to end: validate the solver settings, find the static
//! equilibrium, integrate (settle, then record at q·f_sr), band-limit and
//! decimate, and extract the features (MODEL.md §5–7).
//!
//! The choice of ball model and integrator is made once, here, and the hot
//! loop is a monomorphised generic function (push the `if` up).
//!
//! Owns the orchestration; may import [`crate::model`], [`crate::solve`] and
//! [`crate::signal`], none of which imports it. Inside, one way:
//! `mod.rs` ([`Workspace`], [`simulate`]) → `record` (preparing a case and
//! the recording loops) → `config` (settings and their checks) and `result`
//! (what a case hands back).

mod config;
mod record;
mod result;

use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use realfft::RealFftPlanner;
use rustfft::FftPlanner;

use crate::error::CaseError;
use crate::model::batch::{BearingBatch, LaneModel};
use crate::model::bearing::{ContactObserver, InertialBearing, state_scales};
use crate::model::equilibrium::Equilibrium;
use crate::model::massless::MasslessBearing;
use crate::model::params::{BallModel, CaseParams};
use crate::random::{NormalDeviates, Stream};
use crate::signal::features::{Features, spectral_features, time_stats};
use crate::signal::sampling::Decimator;
use crate::signal::spectrum::SpectrumPlan;
use crate::solve::integrate::Tolerances;
use crate::solve::ode::OdeSystem;

pub use config::{Method, Simd, SolverConfig};
use record::{
    Prepared, RecordJob, Recording, Sink, prepare, record_adaptive, record_rk4_batch_dispatch,
    record_rk4_dispatch,
};
pub use result::{CaseResult, EquilibriumSummary, RecordedSignals, SolverStats, SpectrumOutput};

/// The flag the recording loops poll when the workspace has none: never set.
static NEVER_STOP: AtomicBool = AtomicBool::new(false);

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
    /// The caller's stop flag ([`Workspace::set_stop`]).
    stop: Option<Arc<AtomicBool>>,
    /// Cases recorded in SIMD lanes so far (the tests check the grouping).
    #[cfg(test)]
    batched_cases: usize,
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
            stop: None,
            #[cfg(test)]
            batched_cases: 0,
        }
    }

    /// Restricts the instructions the recording loops may use, and so the
    /// batch width (the default is [`Simd::Best`]); results are bitwise the
    /// same at every level.
    pub fn set_simd(&mut self, simd: Simd) {
        self.simd = simd;
    }

    /// Gives the workspace a stop flag: once it is set, a case integrating
    /// (in the settle or the record, one case, a batch or adaptive) ends
    /// within a few thousand steps (about a millisecond at the default
    /// settings) with [`CaseError::Stopped`], and so does every case
    /// started after; a lane of a batch that had already failed keeps its
    /// own error. Cases that finished are unaffected: the results of the
    /// others do not change whether a flag is given or not.
    pub fn set_stop(&mut self, stop: Arc<AtomicBool>) {
        self.stop = Some(stop);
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
    /// (bitwise the same features), but every fixed-step case shares a
    /// batch with the others of its shape: the same ball model (inertial or
    /// massless), ball count (any, up to [`crate::MAX_BALLS`]) and state
    /// layout (a pedestal, a sensor); cases that differ in anything else
    /// (speed, load, defect, masses, the pedestal's or sensor's constants,
    /// the recorded body, …) share one. Each batch goes through the
    /// integrator [`Simd::lanes`] at a time (8 with AVX-512F, 4 with AVX2,
    /// 2 on the baseline; a remainder in halves), one per SIMD lane
    /// (bitwise the scalar model's operations in each lane), which is
    /// several times cheaper per case.
    /// Only adaptive-method cases and the last case of an odd-sized group
    /// run one by one.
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
        // Batchable cases, grouped by shape, in case order.
        // What the lanes of a batch share: the ball model, the ball count
        // (the state's layout; any count fits the batch's ball arrays),
        // a pedestal, a sensor, whether the balls jitter (MODEL.md §11: a
        // case without jitter keeps the loop without it, bit for bit).
        type Shape = (BallModel, usize, bool, bool, bool);
        let mut groups: Vec<(Shape, Vec<usize>)> = Vec::new();
        let mut single: Vec<usize> = Vec::new();
        for (i, p) in prepared.iter().enumerate() {
            let Some(p) = p else { continue };
            let spec = cases[i].spec();
            // Every fixed-step case can share a batch (the adaptive method
            // steps each case at its own times).
            if p.steps_per_sample.is_none() {
                single.push(i);
                continue;
            }
            // Lanes of a batch share the ball model and state layout.
            let shape = (
                spec.balls,
                spec.n_balls,
                spec.housing != crate::model::params::Housing::Rigid,
                spec.sensor.is_some(),
                spec.ball_jitter_percent != 0.0,
            );
            match groups.iter_mut().find(|(s, _)| *s == shape) {
                Some((_, ids)) => ids.push(i),
                None => groups.push((shape, vec![i])),
            }
        }
        // Full batches of the level's width, then the remainder in halves
        // (a part-filled register is still cheaper per case than one case
        // at a time), then at most one case alone.
        let width = self.simd.lanes();
        for (_, ids) in groups {
            let mut rest = &ids[..];
            for lanes in [8, 4, 2] {
                if lanes > width {
                    continue;
                }
                let mut chunks = rest.chunks_exact(lanes);
                for chunk in &mut chunks {
                    match lanes {
                        8 => self.record_lanes::<8>(chunk, cases, config, &prepared, &mut out),
                        4 => self.record_lanes::<4>(chunk, cases, config, &prepared, &mut out),
                        _ => self.record_lanes::<2>(chunk, cases, config, &prepared, &mut out),
                    }
                }
                rest = chunks.remainder();
            }
            single.extend_from_slice(rest);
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
        #[cfg(test)]
        {
            self.batched_cases += L;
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
            params,
        };
        let duration_s = prepared.plan.duration_s();
        match spec.balls {
            BallModel::Inertial => {
                let mut model = InertialBearing::new(params);
                model.common.set_ball_jitter(params, duration_s);
                self.record(&model, &job)
            }
            BallModel::Massless => {
                let mut model = MasslessBearing::new(params);
                model.common.set_ball_jitter(params, duration_s);
                self.record(&model, &job)
            }
        }
    }

    /// Records L fixed-step cases of one ball model, ball count and state
    /// layout together, then finishes each.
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
        let batch = BearingBatch::<L>::new(std::array::from_fn(|l| {
            let mut model = LaneModel::new(params[l]);
            model.set_ball_jitter(params[l], preps[l].plan.duration_s());
            model
        }))
        .expect("one ball model, ball count, state layout and jitter");
        let recordings = self.record_lanes_of(&batch, preps);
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

    /// Records the lanes of `batch` into `lane_buffers`.
    fn record_lanes_of<const L: usize>(
        &mut self,
        batch: &BearingBatch<L>,
        preps: [&Prepared; L],
    ) -> [Result<Recording, CaseError>; L] {
        let steps_per_sample = preps[0].steps_per_sample.expect("fixed step");
        let mut sinks: Vec<Sink<'_>> = self
            .lane_buffers
            .iter_mut()
            .zip(preps)
            .enumerate()
            .map(|(l, ((by, bx), p))| {
                let gain = batch.lane(l).sensor_gain();
                Sink::new(&p.plan, by, bx, batch.lane_dim(), gain)
            })
            .collect();
        let stop = self.stop.as_deref().unwrap_or(&NEVER_STOP);
        let stats =
            record_rk4_batch_dispatch(self.simd, batch, preps, steps_per_sample, &mut sinks, stop);
        let mut sinks = sinks.into_iter();
        stats.map(|st| {
            let sink = sinks.next().expect("one sink per lane");
            st.map(|st| sink.into_recording(st))
        })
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
        self.decimate(config);
        self.add_noise(params, config);
        let features = self.features(params, config, eq, &recording);
        let plan = self.spectrum.as_ref().expect("planned by the features");
        let spectrum = config.keep_spectrum.then(|| SpectrumOutput {
            bin_hz: config.sample_rate_hz / n as f64,
            amp_ms2: plan.amplitude().to_vec(),
            env_amp_ms2sq: plan.envelope().to_vec(),
        });
        let signals = config.keep_signals.then(|| RecordedSignals {
            sample_rate_hz: config.sample_rate_hz,
            start_time_s: prepared.plan.settle_periods as f64 * prepared.plan.period_s,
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
            section_repeat_errors: recording.periodicity.repeat_errors,
            signals,
            spectrum,
        }
    }

    /// Anti-aliases and decimates `internal_y` into `recorded_y` (and
    /// `internal_x` into `recorded_x` when the signals are kept), planning
    /// the decimator for this length.
    fn decimate(&mut self, config: &SolverConfig) {
        let n = config.record_len();
        let q = config.oversample;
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
    }

    /// Adds the case's measurement noise (MODEL.md §11) to the decimated
    /// `recorded_y` (and `recorded_x` when the signals are kept): white
    /// Gaussian, σ_n `noise_rms_ms2` in the recorded signal's units, each
    /// component from its own stream of the case's `signal_seed`, sample
    /// by sample. Nothing without noise.
    fn add_noise(&mut self, params: &CaseParams, config: &SolverConfig) {
        let spec = params.spec();
        let sigma = spec.noise_rms_ms2;
        if sigma == 0.0 {
            return;
        }
        let add = |samples: &mut [f64], stream| {
            let mut deviates = NormalDeviates::new(spec.signal_seed, stream);
            for x in samples {
                *x += sigma * deviates.next();
            }
        };
        add(&mut self.recorded_y, Stream::NoiseY);
        if config.keep_signals {
            add(&mut self.recorded_x, Stream::NoiseX);
        }
    }

    /// The features row of the decimated `recorded_y` (MODEL.md §7), with
    /// the recording's periodicity and largest contact force and the
    /// equilibrium `eq`'s; the spectra stay in the spectrum plan.
    fn features(
        &mut self,
        params: &CaseParams,
        config: &SolverConfig,
        eq: &Equilibrium,
        recording: &Recording,
    ) -> Features {
        let n = config.record_len();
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
        let [l1, l2, l3, ls, li, lb, lc] = spectral.lines;
        let [env_o, env_i, env_b] = spectral.env_amp;
        Features {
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
            bpfi_peak_hz: li.0,
            bpfi_peak_amp_ms2: li.1,
            bsf2_peak_hz: lb.0,
            bsf2_peak_amp_ms2: lb.1,
            ftf_peak_hz: lc.0,
            ftf_peak_amp_ms2: lc.1,
            rms_ms2: ts.rms,
            peak_ms2: ts.peak,
            crest_factor: ts.crest_factor,
            kurtosis: ts.kurtosis,
            env_bpfo_amp_ms2sq: env_o,
            env_bpfi_amp_ms2sq: env_i,
            env_bsf2_amp_ms2sq: env_b,
            response_period: f64::from(recording.periodicity.response_period),
            poincare_spread_um: recording.periodicity.poincare_spread_um,
            max_contact_force_n: recording.max_contact_force_n,
            max_ball_load_n: eq.max_ball_load_n(),
            static_deflection_um: eq.y_m * 1e6,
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
            params,
        } = *job;
        let mut sink = Sink::new(
            plan,
            &mut self.internal_y,
            &mut self.internal_x,
            model.dim(),
            model.sensor_gain(),
        );
        let stop = self.stop.as_deref().unwrap_or(&NEVER_STOP);
        let stats = match (config.method, steps_per_sample) {
            (Method::Rk4 { .. }, Some(m)) => {
                record_rk4_dispatch(self.simd, model, y0, m, plan, guard, &mut sink, stop)?
            }
            (Method::Adaptive { rtol }, _) => {
                let atol = state_scales(params).into_iter().map(|s| s * rtol).collect();
                let tol = Tolerances { rtol, atol };
                record_adaptive(model, y0, tol, plan, guard, &mut sink, stop)?
            }
            (Method::Rk4 { .. }, None) => unreachable!("RK4 steps are checked before recording"),
        };
        Ok(sink.into_recording(stats))
    }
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
                for ((name, _), (x, y)) in crate::signal::features::FEATURE_COLUMNS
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

    /// MODEL.md §11: cases with slip, jitter and noise are bitwise the
    /// same alone and batched on every instruction set, whatever their
    /// lane (the same case at lanes 0 and 5, among cases of other seeds,
    /// slips, locations, a pedestal with a sensor, a massless group); the
    /// jittered cases are grouped apart from plain ones (which keep their
    /// loop); the seed changes the signal, and a plain case's result is
    /// untouched by its seed.
    #[test]
    fn realistic_cases_are_bitwise_alone_and_in_any_lane() {
        use crate::model::defect::DefectLocation;
        use crate::model::params::{Housing, Pedestal, RecordedBody, Sensor};
        let real = |rpm: f64, seed: u64, f: &dyn Fn(&mut CaseSpec)| {
            let mut s = CaseSpec::paper_table1(rpm);
            s.cage_slip_percent = 1.0;
            s.ball_jitter_percent = 1.5;
            s.noise_rms_ms2 = 0.05;
            s.signal_seed = seed;
            f(&mut s);
            CaseParams::new(s).unwrap()
        };
        let same = |_: &mut CaseSpec| {};
        let inner = |s: &mut CaseSpec| s.defect_location = DefectLocation::Inner;
        let ball = |s: &mut CaseSpec| s.defect_location = DefectLocation::Ball;
        let mounted = |s: &mut CaseSpec| {
            s.housing = Housing::Pedestal(Pedestal::model_defaults());
            s.signal = RecordedBody::Housing;
            s.sensor = Some(Sensor {
                resonance_hz: 3000.0,
                damping_ratio: 0.05,
            });
        };
        let massless = |s: &mut CaseSpec| s.balls = BallModel::Massless;
        let target = real(1200.0, 3, &same);
        let cases = [
            target.clone(),
            real(1200.0, 4, &same),
            real(900.0, 3, &inner),
            real(600.0, 9, &ball),
            case(1200.0, 10.0, 1000.0),
            target.clone(),
            real(1500.0, 1, &|s| s.cage_slip_percent = 2.0),
            real(1000.0, 2, &|s| s.ball_jitter_percent = 0.5),
            real(1200.0, 3, &mounted),
            real(800.0, 5, &mounted),
            real(1200.0, 3, &massless),
            real(700.0, 6, &massless),
        ];
        let refs: Vec<&CaseParams> = cases.iter().collect();
        let config = short_config();
        let mut ws = Workspace::new();
        ws.set_simd(Simd::Baseline);
        let alone: Vec<_> = cases.iter().map(|p| ws.simulate(p, &config)).collect();
        assert_same(&alone[0], &alone[5], "the same case twice");
        let (a, b) = (alone[0].as_ref().unwrap(), alone[1].as_ref().unwrap());
        assert_ne!(a.features.rms_ms2, b.features.rms_ms2, "seeds 3 and 4");
        for simd in Simd::available() {
            let mut ws = Workspace::new();
            ws.set_simd(simd);
            for (i, (a, b)) in alone
                .iter()
                .zip(&ws.simulate_batch(&refs, &config))
                .enumerate()
            {
                assert_same(a, b, &format!("case {i} batched with {simd:?}"));
            }
            // The plain case runs alone (its group has one case).
            assert_eq!(ws.batched_cases, 10, "cases in lanes with {simd:?}");
        }
        let mut seeded = CaseSpec::paper_table1(1200.0);
        seeded.signal_seed = 77;
        let plain = CaseParams::new(CaseSpec::paper_table1(1200.0)).unwrap();
        let plain = ws.simulate(&plain, &config);
        assert_same(
            &plain,
            &ws.simulate(&CaseParams::new(seeded).unwrap(), &config),
            "a seed without jitter or noise",
        );
    }

    /// Batched cases are bitwise the cases run alone, on every instruction
    /// set this CPU has (each with its own width: 8, 4, 2 lanes, and the
    /// remainder in halves), for lanes that differ in speed, defect, load
    /// and profile, with a massless case, a nine-ball case and a case that
    /// cannot start; a case alone is bitwise the same on every set.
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
            // Enough seven-ball rigid cases for 8 + 4 + 2 + 1 (AVX-512),
            // 4 + 4 + 4 + 2 + 1 (AVX2), 2 × 7 + 1 (baseline).
            case(450.0, 10.0, 1000.0),
            case(750.0, 15.0, 1200.0),
            case(1050.0, 0.0, 700.0),
            case(1350.0, 25.0, 1000.0),
            case(1500.0, 10.0, 3000.0),
            case(1650.0, 5.0, 900.0),
            case(1800.0, 30.0, 1000.0),
            case(2000.0, 10.0, 400.0),
            case(350.0, 20.0, 1000.0),
        ];
        let refs: Vec<&CaseParams> = cases.iter().collect();
        let config = short_config();
        let alone_on = |simd: Simd| -> Vec<_> {
            let mut ws = Workspace::new();
            ws.set_simd(simd);
            cases.iter().map(|p| ws.simulate(p, &config)).collect()
        };
        let alone = alone_on(Simd::Baseline);
        let levels = Simd::available();
        assert_eq!(levels.last(), Some(&Simd::Baseline));
        for simd in levels {
            for (i, (a, b)) in alone.iter().zip(&alone_on(simd)).enumerate() {
                assert_same(a, b, &format!("case {i} alone with {simd:?}"));
            }
            let mut ws = Workspace::new();
            ws.set_simd(simd);
            let batched = ws.simulate_batch(&refs, &config);
            // Fifteen seven-ball rigid cases: all but one in lanes.
            assert_eq!(ws.batched_cases, 14, "cases in lanes with {simd:?}");
            for (i, (a, b)) in alone.iter().zip(&batched).enumerate() {
                assert_same(
                    a,
                    b,
                    &format!("case {i} with {simd:?} ({} lanes)", simd.lanes()),
                );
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

    /// A case of `balls` with `n_balls` balls (small ones and a narrow arc
    /// when many, so that they fit) and the given defect.
    fn shaped(
        balls: BallModel,
        n_balls: usize,
        rpm: f64,
        amp_um: f64,
        load_n: f64,
        location: crate::model::defect::DefectLocation,
        profile: DefectProfile,
    ) -> CaseSpec {
        let mut spec = CaseSpec::paper_table1(rpm);
        spec.balls = balls;
        spec.n_balls = n_balls;
        spec.defect_amplitude_m = amp_um * 1e-6;
        spec.load_n = load_n;
        spec.defect_location = location;
        spec.defect_profile = profile;
        if n_balls > 7 {
            spec.ball_diameter_m = 4e-3;
            spec.defect_arc_rad = spec
                .defect_arc_rad
                .min(0.5 * std::f64::consts::TAU / n_balls as f64);
        }
        spec
    }

    /// The cases of `massless_and_many_ball_batches_are_bitwise_their_cases_run_alone`:
    /// massless groups (rigid, on a pedestal with a sensor, nine balls on a
    /// pedestal), inertial groups of 20, 40 (on a pedestal with a sensor) and
    /// 17 balls, massless 40, and six default cases, with every defect
    /// location and profile.
    fn many_shapes() -> Vec<CaseSpec> {
        use crate::model::defect::DefectLocation::{Ball, Inner, Outer};
        use crate::model::params::{Housing, Pedestal, RecordedBody, Sensor};
        use BallModel::{Inertial, Massless};
        use DefectProfile::{Dent, Flat, Sine};
        let mix = [
            (1200.0, 10.0, 1000.0, Outer, Sine),
            (300.0, 0.0, 500.0, Outer, Sine),
            (700.0, 20.0, 1500.0, Inner, Flat),
            (900.0, 15.0, 2000.0, Ball, Dent),
            (2500.0, 5.0, 800.0, Inner, Sine),
            (600.0, 10.0, 1200.0, Ball, Sine),
            (1500.0, 30.0, 1000.0, Outer, Flat),
            (450.0, 8.0, 700.0, Outer, Dent),
            (1800.0, 12.0, 900.0, Inner, Dent),
            (1050.0, 0.0, 1000.0, Inner, Sine),
            (1350.0, 25.0, 3000.0, Ball, Flat),
            (750.0, 10.0, 400.0, Outer, Sine),
            (2000.0, 6.0, 1100.0, Inner, Flat),
            (350.0, 20.0, 600.0, Ball, Sine),
            (1650.0, 10.0, 1000.0, Outer, Sine),
        ];
        let group = |balls: BallModel, n_balls: usize, count: usize| -> Vec<CaseSpec> {
            mix.iter()
                .cycle()
                .skip(n_balls)
                .take(count)
                .map(|&(rpm, amp, load, location, profile)| {
                    shaped(balls, n_balls, rpm, amp, load, location, profile)
                })
                .collect()
        };
        let on_pedestal = |mut specs: Vec<CaseSpec>, sensor: bool| -> Vec<CaseSpec> {
            for (l, s) in specs.iter_mut().enumerate() {
                let mut p = Pedestal::model_defaults();
                p.mass_kg *= 1.0 + 0.5 * l as f64;
                s.housing = Housing::Pedestal(p);
                s.signal = RecordedBody::ALL[l % 2];
                s.sensor = sensor.then_some(Sensor {
                    resonance_hz: 4000.0 + 500.0 * l as f64,
                    damping_ratio: 0.05,
                });
                s.sensor_gain = 1.0 + 0.25 * l as f64;
            }
            specs
        };
        // 15 = 8 + 4 + 2 + 1 (AVX-512), 4 + 4 + 4 + 2 + 1 (AVX2), 2 × 7 + 1
        // (baseline); 14 without the one alone; 7 = 4 + 2 + 1 or 2 × 3 + 1.
        let mut specs = group(Massless, 7, 15);
        specs.extend(on_pedestal(group(Massless, 7, 7), true));
        specs.extend(on_pedestal(group(Massless, 9, 3), false));
        specs.extend(group(Inertial, 20, 14));
        specs.extend(group(Massless, 40, 3));
        specs.extend(on_pedestal(group(Inertial, 40, 2), true));
        specs.extend(group(Inertial, 17, 5));
        // Default cases (the paper's seven inertial balls) at other speeds.
        specs.extend((0..6).map(|k| CaseSpec::paper_table1(400.0 + 310.0 * k as f64)));
        specs
    }

    /// Massless cases (rigid, on a pedestal, with a sensor), cases of 17,
    /// 20 and 40 balls and default cases, interleaved in one call, form
    /// batches of 8, 4 and 2 (as wide as each instruction set goes, the
    /// remainder in halves; only an odd group's last case runs alone), and
    /// each is bitwise the case run alone, for outer, inner, ball and no
    /// defect, on every instruction set this CPU has.
    #[test]
    fn massless_and_many_ball_batches_are_bitwise_their_cases_run_alone() {
        let mut specs = many_shapes();
        // The groups of odd size (massless 7 rigid, 7 on a pedestal, 9 and
        // 40; 17 balls) each leave one case alone.
        let alone_count = 5;
        // Interleaved, so that the grouping (not the order) makes the batches.
        specs.sort_by(|a, b| a.speed_rpm.total_cmp(&b.speed_rpm));
        let cases: Vec<CaseParams> = specs
            .into_iter()
            .map(|s| CaseParams::new(s).unwrap())
            .collect();
        let refs: Vec<&CaseParams> = cases.iter().collect();
        let config = short_config();
        let mut ws = Workspace::new();
        ws.set_simd(Simd::Baseline);
        let alone: Vec<_> = cases.iter().map(|p| ws.simulate(p, &config)).collect();
        let ok = alone.iter().filter(|r| r.is_ok()).count();
        assert_eq!(ok, alone.len(), "every case runs");
        for simd in Simd::available() {
            let mut ws = Workspace::new();
            ws.set_simd(simd);
            for (i, (a, p)) in alone.iter().zip(&cases).enumerate() {
                assert_same(
                    a,
                    &ws.simulate(p, &config),
                    &format!("case {i} alone, {simd:?}"),
                );
            }
            let batched = ws.simulate_batch(&refs, &config);
            assert_eq!(
                ws.batched_cases,
                cases.len() - alone_count,
                "cases in lanes with {simd:?}"
            );
            for (i, (a, b)) in alone.iter().zip(&batched).enumerate() {
                let s = cases[i].spec();
                let what = format!(
                    "case {i} ({:?}, {} balls, {:?} {:?}) with {simd:?} ({} lanes)",
                    s.balls,
                    s.n_balls,
                    s.housing,
                    s.defect_location,
                    simd.lanes()
                );
                assert_same(a, b, &what);
            }
        }
    }

    /// Asserts that every result is [`CaseError::Stopped`], at `at` (None:
    /// anywhere strictly inside the case, after its start and before
    /// `before_s`), with the case's end `end_s`.
    fn assert_stopped(
        results: &[Result<CaseResult, CaseError>],
        at: Option<f64>,
        before_s: f64,
        end_s: f64,
        what: &str,
    ) {
        assert!(!results.is_empty(), "{what}");
        for (i, r) in results.iter().enumerate() {
            match r {
                Err(CaseError::Stopped { time_s, end_s: e }) => {
                    assert!(
                        (e - end_s).abs() < 1e-9 * end_s,
                        "{what}, case {i}: end {e} vs {end_s}"
                    );
                    match at {
                        Some(t) => assert_eq!(*time_s, t, "{what}, case {i}"),
                        None => assert!(
                            *time_s > 0.0 && *time_s < before_s,
                            "{what}, case {i}: stopped at {time_s} s"
                        ),
                    }
                }
                other => panic!(
                    "{what}, case {i}: {:?}, not stopped",
                    other.as_ref().map(|_| "a result")
                ),
            }
        }
    }

    /// The last sample time of a case run with `config`, s.
    fn end_s(config: &SolverConfig) -> f64 {
        let period_s = config.internal_period_s();
        let settle = (config.settle_s / period_s - 1e-9).ceil();
        (settle + (config.record_len() * config.oversample) as f64 - 1.0) * period_s
    }

    /// A stop flag set before the cases start stops each at t = 0, alone
    /// (RK4 and adaptive) and in lanes, on every instruction set; cleared,
    /// the same workspace gives exactly the results of one without a flag.
    #[test]
    fn a_stop_set_before_integrating_stops_one_case_a_batch_and_an_adaptive_case() {
        let config = short_config();
        let adaptive = SolverConfig {
            method: Method::Adaptive { rtol: 1e-5 },
            ..short_config()
        };
        let cases = [
            case(1200.0, 10.0, 1000.0),
            case(600.0, 10.0, 800.0),
            case(900.0, 20.0, 1500.0),
            case(300.0, 5.0, 500.0),
            case(1500.0, 10.0, 1000.0),
        ];
        let refs: Vec<&CaseParams> = cases.iter().collect();
        let clean = Workspace::new().simulate_batch(&refs, &config);
        for simd in Simd::available() {
            let stop = Arc::new(AtomicBool::new(true));
            let mut ws = Workspace::new();
            ws.set_simd(simd);
            ws.set_stop(Arc::clone(&stop));
            let what = format!("{simd:?}");
            let end = end_s(&config);
            assert_stopped(
                &[ws.simulate(&cases[0], &config)],
                Some(0.0),
                0.0,
                end,
                &what,
            );
            let batched = ws.simulate_batch(&refs, &config);
            assert_eq!(ws.batched_cases, 4, "{what}: cases in lanes");
            assert_stopped(&batched, Some(0.0), 0.0, end, &format!("{what}, batch"));
            let lone = ws.simulate(&cases[1], &adaptive);
            let end = end_s(&adaptive);
            assert_stopped(&[lone], Some(0.0), 0.0, end, &format!("{what}, adaptive"));
            stop.store(false, std::sync::atomic::Ordering::Relaxed);
            for (i, (a, b)) in clean
                .iter()
                .zip(&ws.simulate_batch(&refs, &config))
                .enumerate()
            {
                assert_same(a, b, &format!("{what}: case {i} after the flag is cleared"));
            }
        }
    }

    /// A stop flag set while long cases integrate (20 s of settle, seconds
    /// of work) ends them within milliseconds, mid-settle, with the time
    /// reached: one case in the settle and in the record, four in lanes,
    /// one adaptive case.
    #[test]
    fn a_stop_set_while_integrating_ends_the_cases_where_they_are() {
        let long_settle = SolverConfig {
            settle_s: 20.0,
            ..short_config()
        };
        let long_record = SolverConfig {
            settle_s: 0.01,
            record_s: 10.0,
            sample_rate_hz: 5000.0,
            oversample: 4,
            ..short_config()
        };
        let adaptive = SolverConfig {
            method: Method::Adaptive { rtol: 1e-5 },
            ..long_settle.clone()
        };
        let cases = [
            case(1200.0, 10.0, 1000.0),
            case(600.0, 10.0, 800.0),
            case(900.0, 20.0, 1500.0),
            case(300.0, 5.0, 500.0),
        ];
        let refs: Vec<&CaseParams> = cases.iter().collect();
        type Run<'a> = Box<dyn Fn(&mut Workspace) -> Vec<Result<CaseResult, CaseError>> + 'a>;
        let runs: [(&str, &SolverConfig, f64, f64, Run<'_>); 4] = [
            (
                "one case, settle",
                &long_settle,
                0.0,
                long_settle.settle_s,
                Box::new(|ws| vec![ws.simulate(&cases[0], &long_settle)]),
            ),
            (
                "one case, record",
                &long_record,
                long_record.settle_s,
                end_s(&long_record),
                Box::new(|ws| vec![ws.simulate(&cases[0], &long_record)]),
            ),
            (
                "four in lanes",
                &long_settle,
                0.0,
                long_settle.settle_s,
                Box::new(|ws| ws.simulate_batch(&refs, &long_settle)),
            ),
            (
                "adaptive",
                &adaptive,
                0.0,
                adaptive.settle_s,
                Box::new(|ws| vec![ws.simulate(&cases[1], &adaptive)]),
            ),
        ];
        for (what, config, after_s, before_s, run) in runs {
            let stop = Arc::new(AtomicBool::new(false));
            let mut ws = Workspace::new();
            ws.set_stop(Arc::clone(&stop));
            let setter = {
                let stop = Arc::clone(&stop);
                std::thread::spawn(move || {
                    std::thread::sleep(std::time::Duration::from_millis(40));
                    stop.store(true, std::sync::atomic::Ordering::Relaxed);
                })
            };
            let start = std::time::Instant::now();
            let results = run(&mut ws);
            let took = start.elapsed();
            setter.join().unwrap();
            assert_stopped(&results, None, before_s, end_s(config), what);
            for r in &results {
                if let Err(CaseError::Stopped { time_s, .. }) = r {
                    assert!(*time_s > after_s, "{what}: stopped at {time_s} s");
                }
            }
            assert!(took.as_secs_f64() < 2.0, "{what}: took {took:?}");
        }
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
