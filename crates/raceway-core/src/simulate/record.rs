//! The recording loops: settle, then integrate to each internal sample time
//! (q·f_sr) and hand the samples, contact forces and section points to a
//! [`Sink`]; one loop per method (RK4 one case, RK4 L cases in SIMD lanes,
//! adaptive with dense output), each a monomorphised generic function. The
//! divergence [`Guard`] fails a case that runs away; the stop flag
//! ([`StopPoll`]) ends one early, in the settle and the record alike.

use std::sync::atomic::{AtomicBool, Ordering};

use crate::error::CaseError;
use crate::model::batch::BearingBatch;
use crate::model::bearing::ContactObserver;
use crate::model::lanes::V;
use crate::signal::poincare::{Periodicity, SectionSampler, period_tolerance_relative};
use crate::solve::integrate::{AdaptiveError, Dopri5, IntegratorStats, Rk4, Tolerances};
use crate::solve::ode::OdeSystem;

use crate::model::equilibrium::{Equilibrium, solve_static_equilibrium};
use crate::model::params::CaseParams;

use super::config::{
    Method, Simd, SolverConfig, displacement_bound_m, stability_limit_s, steps_per_period,
};
use super::result::SolverStats;

/// How many integration steps the recording loops take between two looks
/// at the stop flag (RK4 steps; an adaptive step, of six evaluations,
/// counts four): about 1 ms of a lone default case, 0.5 ms of a batch.
pub(super) const STOP_POLL_STEPS: u64 = 4096;

/// The stop flag, looked at on the first sample period and then once every
/// `every` periods (about [`STOP_POLL_STEPS`] steps): a countdown and a
/// branch per period in the loop, the atomic load only when it runs out.
pub(super) struct StopPoll<'a> {
    flag: &'a AtomicBool,
    every: u64,
    left: u64,
}

impl<'a> StopPoll<'a> {
    /// A poll of `flag` for a loop of `steps_per_period` steps per period.
    pub(super) fn new(flag: &'a AtomicBool, steps_per_period: u64) -> StopPoll<'a> {
        StopPoll {
            flag,
            every: (STOP_POLL_STEPS / steps_per_period.max(1)).max(1),
            left: 1,
        }
    }

    /// Counts one period: true when it is a period to look and the flag is
    /// set.
    #[inline(always)]
    pub(super) fn stopped(&mut self) -> bool {
        self.left -= 1;
        if self.left != 0 {
            return false;
        }
        self.left = self.every;
        self.flag.load(Ordering::Relaxed)
    }
}

/// What the recording loop hands back.
pub(super) struct Recording {
    pub(super) stats: SolverStats,
    pub(super) periodicity: Periodicity,
    pub(super) section_y_um: Vec<f64>,
    pub(super) max_contact_force_n: f64,
}

/// What a case needs before integration: the equilibrium (its start), the
/// step check, the divergence guard and the recording plan.
pub(super) struct Prepared {
    pub(super) eq: Equilibrium,
    pub(super) y0: Vec<f64>,
    pub(super) steps_per_sample: Option<u64>,
    pub(super) guard: Guard,
    pub(super) plan: RecordPlan,
}

/// Validates the settings, solves the static equilibrium and plans the
/// recording; a non-dividing step is rejected before any integration.
pub(super) fn prepare(params: &CaseParams, config: &SolverConfig) -> Result<Prepared, CaseError> {
    config.validate()?;
    let period_s = config.internal_period_s();
    // The equilibrium is cheap (microseconds) and gives the stability
    // estimate.
    let eq = solve_static_equilibrium(params)?;
    let stability_limit_s = stability_limit_s(params, &eq);
    let steps_per_sample = match config.method {
        Method::Rk4 { step_s } => Some(steps_per_period(step_s, period_s, stability_limit_s)?),
        Method::Adaptive { .. } => None,
    };
    let y0 = eq.initial_state_of(params);
    let internal_len = config.record_len() * config.oversample;
    let settle_periods = (config.settle_s / period_s - 1e-9).ceil().max(0.0) as u64;
    let guard = Guard {
        adaptive: matches!(config.method, Method::Adaptive { .. }),
        bound_m: displacement_bound_m(params),
        stability_limit_s,
        period_s,
    };
    let plan = RecordPlan {
        section_period_s: 1.0 / params.ball_kinematics().bpfo_hz,
        section_tolerance_relative: period_tolerance_relative(match config.method {
            Method::Rk4 { step_s } => Some(step_s),
            Method::Adaptive { .. } => None,
        }),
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

/// Where the internal samples go.
pub(super) struct Sink<'a> {
    pub(super) section: SectionSampler,
    pub(super) internal_y: &'a mut [f64],
    pub(super) internal_x: &'a mut [f64],
    pub(super) dy: Vec<f64>,
    pub(super) max_contact_force_n: f64,
    pub(super) observations: u64,
    /// The factor on the recorded signal (MODEL.md §9's sensor gain).
    pub(super) gain: f64,
}

impl<'a> Sink<'a> {
    /// An empty sink for `plan` writing into the internal buffers.
    pub(super) fn new(
        plan: &RecordPlan,
        internal_y: &'a mut [f64],
        internal_x: &'a mut [f64],
        dim: usize,
        gain: f64,
    ) -> Sink<'a> {
        Sink {
            section: SectionSampler::new(
                plan.settle_periods as f64 * plan.period_s,
                plan.section_period_s,
                plan.section_tolerance_relative,
            ),
            internal_y,
            internal_x,
            dy: vec![0.0; dim],
            max_contact_force_n: 0.0,
            observations: 0,
            gain,
        }
    }

    /// Records sample `i` at (t, y): the recorded signal's ÿ and ẍ from
    /// the equations of motion.
    #[inline]
    pub(super) fn observe<M: ContactObserver>(&mut self, model: &M, i: usize, t_s: f64, y: &[f64]) {
        let q_max = model.rhs_and_max_contact_force_n(t_s, y, &mut self.dy);
        let (ix, iy) = model.signal_index();
        let (ax, ay) = (self.dy[ix], self.dy[iy]);
        self.record_observation(i, ax, ay, q_max, [y[0], y[1], y[2], y[3]]);
    }

    /// Records sample `i` from an evaluation already made: the ring's ẍ, ÿ,
    /// the largest contact force and the ring state (x, y, ẋ, ẏ).
    #[inline]
    pub(super) fn record_observation(
        &mut self,
        i: usize,
        accel_x_ms2: f64,
        accel_y_ms2: f64,
        q_max: f64,
        ring: [f64; 4],
    ) {
        self.observations += 1;
        self.internal_y[i] = accel_y_ms2 * self.gain;
        self.internal_x[i] = accel_x_ms2 * self.gain;
        self.max_contact_force_n = self.max_contact_force_n.max(q_max);
        self.section.record_range(ring);
    }

    /// Adds the Poincaré section points whose times fall in the RK4 step
    /// `step` (and inside the record), each from a partial step of
    /// `partial` from the step's start state, which `start` writes into
    /// `state`.
    pub(super) fn section_points_in_step<S: OdeSystem + ?Sized>(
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
    pub(super) fn section_point_at_end(&mut self, t_s: f64, h: f64, ring: [f64; 4]) {
        if (self.section.next_time_s() - t_s).abs() <= 1e-9 * h {
            self.section.push_point(ring);
        }
    }

    /// The recording, with the integrator's statistics.
    pub(super) fn into_recording(self, stats: IntegratorStats) -> Recording {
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
pub(super) struct StepWindow {
    pub(super) t_j: f64,
    pub(super) h: f64,
    pub(super) record_end_s: f64,
}

/// Everything one recording needs besides the model.
#[derive(Clone, Copy)]
pub(super) struct RecordJob<'a> {
    pub(super) y0: &'a [f64],
    pub(super) config: &'a SolverConfig,
    pub(super) steps_per_sample: Option<u64>,
    pub(super) plan: &'a RecordPlan,
    pub(super) guard: &'a Guard,
    pub(super) params: &'a CaseParams,
}

pub(super) struct RecordPlan {
    /// The forcing period 1/BPFO, s: the Poincaré section's stride.
    pub(super) section_period_s: f64,
    /// The section's repeat tolerance for this method and step.
    pub(super) section_tolerance_relative: f64,
    pub(super) settle_periods: u64,
    pub(super) period_s: f64,
    pub(super) internal_len: usize,
}

impl RecordPlan {
    /// The simulated time from t = 0 to the record's end, s: the settle's
    /// and the record's internal sample periods.
    pub(super) fn duration_s(&self) -> f64 {
        (self.settle_periods as f64 + self.internal_len as f64) * self.period_s
    }
}

pub(super) struct Guard {
    pub(super) adaptive: bool,
    pub(super) bound_m: f64,
    pub(super) stability_limit_s: f64,
    pub(super) period_s: f64,
}

impl Guard {
    /// The step to suggest after a divergence at `step_s` (one that divides
    /// the sample period, half the stability limit or less) and what to
    /// change. A fixed step already at or below the suggestion is not
    /// suggested again: the parameters that make the contacts violent are.
    fn advice(&self, step_s: f64) -> (f64, String) {
        let suggested = {
            let target = 0.5 * self.stability_limit_s.min(self.period_s);
            self.period_s / (self.period_s / target).ceil()
        };
        let advice = if self.adaptive {
            "tighten rtol (the adaptive error control let the state run away)".to_string()
        } else if step_s <= suggested * (1.0 + 1e-9) {
            "the step is already at most half that limit, so a smaller one is unlikely to \
             help: check the parameters that make the contacts violent \
             (`radial_clearance_um`, `defect_amplitude_um`, `load_n`, `speed_rpm`), or try \
             method = \"adaptive\""
                .to_string()
        } else {
            format!(
                "use a step below it that divides the sample period (e.g. step_s = {}) or \
                 method = \"adaptive\"",
                crate::error::Short(suggested)
            )
        };
        (suggested, advice)
    }

    /// Fails the case when the state is non-finite or beyond the physical bound.
    pub(super) fn check<M: ContactObserver>(
        &self,
        model: &M,
        t_s: f64,
        y: &[f64],
        step_s: f64,
    ) -> Result<(), CaseError> {
        let d = model.max_displacement_m(y);
        let reason = if !all_finite(y) {
            "the state became non-finite".to_string()
        } else if d > self.bound_m {
            format!(
                "a displacement reached {:.3e} m, beyond the physical bound {:.3e} m (a tenth of the ball diameter)",
                d, self.bound_m
            )
        } else {
            return Ok(());
        };
        let (suggested, advice) = self.advice(step_s);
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

/// Whether every component of `y` is finite, in four lanes: x·0 is 0 for
/// finite x and NaN for ±∞ and NaN, and a NaN survives the sums.
#[inline(always)]
fn all_finite(y: &[f64]) -> bool {
    let (chunks, rest) = y.as_chunks::<4>();
    let mut poison = V::<4>::splat(0.0);
    for c in chunks {
        poison = poison + V(*c) * V::splat(0.0);
    }
    let p = rest.iter().chain(&poison.0).fold(0.0, |p, v| p + v * 0.0);
    p == 0.0
}

/// The RK4 recording loop of one case (inlined into each instruction set's
/// build, see [`record_rk4_dispatch`]).
#[inline(always)]
pub(super) fn record_rk4<M: OdeSystem + ContactObserver>(
    model: &M,
    y0: &[f64],
    steps_per_sample: u64,
    plan: &RecordPlan,
    guard: &Guard,
    sink: &mut Sink<'_>,
    stop: &AtomicBool,
) -> Result<IntegratorStats, CaseError> {
    // The exact step that divides the period.
    let h = plan.period_s / steps_per_sample as f64;
    let mut rk = Rk4::new(model.dim());
    // Partial steps to section times, from a copy of the state.
    let mut partial = Rk4::new(model.dim());
    let mut y = y0.to_vec();
    let total = plan.settle_periods + plan.internal_len as u64;
    let record_end_s = (total - 1) as f64 * plan.period_s;
    let mut section_state = y.clone();
    let (ix, iy) = model.signal_index();
    let mut poll = StopPoll::new(stop, steps_per_sample);
    for p in 0..total {
        let t = p as f64 * plan.period_s;
        if poll.stopped() {
            return Err(CaseError::Stopped {
                time_s: t,
                end_s: record_end_s,
            });
        }
        guard.check(model, t, &y, h)?;
        // A sample's evaluation f(t, y) is the next step's k1.
        let observed = p >= plan.settle_periods;
        if observed {
            let q_max = model.rhs_and_max_contact_force_n(t, &y, rk.derivative_mut());
            let k1 = rk.derivative_mut();
            let (ax, ay) = (k1[ix], k1[iy]);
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
pub(super) fn record_rk4_batch<const L: usize>(
    batch: &BearingBatch<L>,
    preps: [&Prepared; L],
    steps_per_sample: u64,
    sinks: &mut [Sink<'_>],
    stop: &AtomicBool,
) -> [Result<IntegratorStats, CaseError>; L] {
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
    let signal_index = batch.signal_index();
    let mut poll = StopPoll::new(stop, steps_per_sample);
    for p in 0..total {
        let t = p as f64 * plan.period_s;
        if poll.stopped() {
            // A lane that failed keeps its error (its case's result); the
            // others are stopped.
            let mut failed = failed.into_iter();
            return std::array::from_fn(|_| {
                Err(failed.next().flatten().unwrap_or(CaseError::Stopped {
                    time_s: t,
                    end_s: record_end_s,
                }))
            });
        }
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
                let (ix, iy) = signal_index[l];
                sink.record_observation(
                    i,
                    k1[ix * L + l],
                    k1[iy * L + l],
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

/// [`record_rk4_batch`] compiled for AVX2 (four lanes fill a register; it
/// also runs the two-lane batches of a CPU with AVX2).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn record_rk4_batch_avx2<const L: usize>(
    batch: &BearingBatch<L>,
    preps: [&Prepared; L],
    steps_per_sample: u64,
    sinks: &mut [Sink<'_>],
    stop: &AtomicBool,
) -> [Result<IntegratorStats, CaseError>; L] {
    record_rk4_batch(batch, preps, steps_per_sample, sinks, stop)
}

/// [`record_rk4_batch`] compiled for AVX-512F (eight lanes fill a register).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn record_rk4_batch_avx512<const L: usize>(
    batch: &BearingBatch<L>,
    preps: [&Prepared; L],
    steps_per_sample: u64,
    sinks: &mut [Sink<'_>],
    stop: &AtomicBool,
) -> [Result<IntegratorStats, CaseError>; L] {
    record_rk4_batch(batch, preps, steps_per_sample, sinks, stop)
}

/// [`record_rk4_batch`] built for `simd`'s level on this CPU (detected at
/// run time; the build targets the x86-64 baseline). Every level does the
/// same IEEE operations (no FMA contraction), so the results do not depend
/// on which runs.
///
/// Only the builds a CPU can reach are compiled: the match is on the
/// constant `L`, so each width instantiates its own arms alone. A batch is
/// at most [`Simd::lanes`] wide at the resolved level
/// ([`super::Workspace::simulate_batch`]), so eight lanes run only with
/// AVX-512F, four with AVX2 or AVX-512F, and two on any level. The AVX-512F
/// build runs only full eight-lane batches: a batch of four in it cost
/// 67–93 ms per case against 58 in the AVX2 build (`examples/batch_case
/// 2.5e-6 1.0 4 avx512|avx2`), so narrower batches take the AVX2 build. That
/// leaves four builds (AVX-512F × 8, AVX2 × 4, AVX2 × 2, baseline × 2); the
/// AVX2 × 8, baseline × 8 and baseline × 4 builds, which no CPU reached, are
/// not made.
///
/// Panics on a width the level cannot run (a batch wider than
/// [`Simd::lanes`]).
pub(super) fn record_rk4_batch_dispatch<const L: usize>(
    simd: Simd,
    batch: &BearingBatch<L>,
    preps: [&Prepared; L],
    steps_per_sample: u64,
    sinks: &mut [Sink<'_>],
    stop: &AtomicBool,
) -> [Result<IntegratorStats, CaseError>; L] {
    let level = simd.resolve();
    match L {
        // SAFETY: `resolve` returns Avx512 only when the CPU has AVX-512F.
        #[cfg(target_arch = "x86_64")]
        #[allow(unsafe_code)]
        8 if level == Simd::Avx512 => unsafe {
            record_rk4_batch_avx512(batch, preps, steps_per_sample, sinks, stop)
        },
        // SAFETY: `resolve` returns Avx2 or Avx512 only when the CPU has
        // AVX2 (AVX-512F implies it).
        #[cfg(target_arch = "x86_64")]
        #[allow(unsafe_code)]
        4 | 2 if matches!(level, Simd::Avx512 | Simd::Avx2) => unsafe {
            record_rk4_batch_avx2(batch, preps, steps_per_sample, sinks, stop)
        },
        2 => record_rk4_batch(batch, preps, steps_per_sample, sinks, stop),
        _ => unreachable!(
            "no build of the batch loop runs {L} lanes at {level:?}, which runs {}",
            level.lanes()
        ),
    }
}

/// [`record_rk4`] compiled for AVX2 (the scalar model's structure-of-arrays
/// ball loops vectorise four wide).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn record_rk4_avx2<M: OdeSystem + ContactObserver>(
    model: &M,
    y0: &[f64],
    steps_per_sample: u64,
    plan: &RecordPlan,
    guard: &Guard,
    sink: &mut Sink<'_>,
    stop: &AtomicBool,
) -> Result<IntegratorStats, CaseError> {
    record_rk4(model, y0, steps_per_sample, plan, guard, sink, stop)
}

/// [`record_rk4`] in the AVX2 build where the CPU has AVX2 and `simd`
/// allows it, else the baseline; the results do not depend on which. A lone
/// default case (`examples/batch_case 2.5e-6 1.0 1 LEVEL`, its balls in
/// passes of eight lanes) took 113 ms in the AVX2 build against 146 ms in
/// an AVX-512F build (medians of 7 interleaved runs), which is therefore
/// not made; 104.6 and 116.1 ms in the AVX2 and baseline builds in
/// BENCHMARKS.md's batch table.
#[allow(clippy::too_many_arguments)]
pub(super) fn record_rk4_dispatch<M: OdeSystem + ContactObserver>(
    simd: Simd,
    model: &M,
    y0: &[f64],
    steps_per_sample: u64,
    plan: &RecordPlan,
    guard: &Guard,
    sink: &mut Sink<'_>,
    stop: &AtomicBool,
) -> Result<IntegratorStats, CaseError> {
    match simd.resolve() {
        // SAFETY: `resolve` returns Avx2 or Avx512 only when the CPU has
        // AVX2 (AVX-512F implies it).
        #[cfg(target_arch = "x86_64")]
        #[allow(unsafe_code)]
        Simd::Avx512 | Simd::Avx2 => unsafe {
            record_rk4_avx2(model, y0, steps_per_sample, plan, guard, sink, stop)
        },
        _ => record_rk4(model, y0, steps_per_sample, plan, guard, sink, stop),
    }
}

pub(super) fn record_adaptive<M: OdeSystem + ContactObserver>(
    model: &M,
    y0: &[f64],
    tol: Tolerances,
    plan: &RecordPlan,
    guard: &Guard,
    sink: &mut Sink<'_>,
    stop: &AtomicBool,
) -> Result<IntegratorStats, CaseError> {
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
    // An adaptive step (six evaluations) counts as four RK4 steps.
    let mut poll = StopPoll::new(stop, 4);
    for p in 0..total {
        let t = p as f64 * plan.period_s;
        while solver.t() < t {
            if poll.stopped() {
                return Err(CaseError::Stopped {
                    time_s: solver.t(),
                    end_s: record_end_s,
                });
            }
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

    fn guard(stability_limit_s: f64) -> Guard {
        Guard {
            adaptive: false,
            bound_m: 1e-3,
            stability_limit_s,
            period_s: 1e-4,
        }
    }

    #[test]
    fn all_finite_finds_any_non_finite_component_wherever_it_is() {
        for len in [0, 1, 3, 4, 5, 18, 27] {
            let y: Vec<f64> = (0..len).map(|i| (i as f64 - 7.5) * 1e-4).collect();
            assert!(all_finite(&y), "len {len}");
            for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
                for at in 0..len {
                    let mut z = y.clone();
                    z[at] = bad;
                    assert!(!all_finite(&z), "len {len}, {bad} at {at}");
                }
            }
        }
        assert!(all_finite(&[f64::MAX, -f64::MAX, f64::MIN_POSITIVE, -0.0]));
    }

    #[test]
    fn a_divergence_never_suggests_the_step_in_use() {
        // Above the suggestion: the suggestion (1/40 of the period, the
        // largest dividing step up to half the limit 5e-6 s) is the advice.
        let g = guard(5e-6);
        let (suggested, advice) = g.advice(4e-6);
        assert_eq!(suggested, 2.5e-6);
        assert!(advice.contains("step_s = 2.5e-6"), "{advice}");
        // At or below it, a step is not the advice: the parameters are.
        for step_s in [2.5e-6, 1e-6, 2e-7] {
            let (_, advice) = g.advice(step_s);
            assert!(!advice.contains("step_s ="), "{step_s}: {advice}");
            assert!(
                !advice.contains(&crate::error::Short(step_s).to_string()),
                "{advice}"
            );
            assert!(advice.contains("radial_clearance_um"), "{advice}");
            assert!(advice.contains("defect_amplitude_um"), "{advice}");
        }
    }
}
