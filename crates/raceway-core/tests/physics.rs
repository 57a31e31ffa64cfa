//! Physics validation of the solver against analytic results and the
//! contract's reference figures (MODEL.md §5–8). Each test can fail.

use raceway_core::model::{InertialBearing, solve_static_equilibrium, state_scales};
use raceway_core::signal::spectrum::find_peak;
use raceway_core::solve::{Dopri5, OdeSystem, Rk4, Tolerances};
use raceway_core::{
    BallModel, CaseError, CaseParams, CaseSpec, DefectPath, Method, SolverConfig, Workspace,
    simulate,
};

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

/// The healthy, unforced bearing of the defaults (R_a = 0, e = 0).
fn healthy_spec(rpm: f64) -> CaseSpec {
    let mut s = CaseSpec::paper_table1(rpm);
    s.defect_amplitude_m = 0.0;
    s.unbalance_eccentricity_m = 0.0;
    s
}

/// A healthy bearing with its cage held still, displaced from equilibrium
/// by `dy_m` along the load: a smooth autonomous test problem.
fn still_cage_problem(spec: CaseSpec, dy_m: f64) -> (InertialBearing, Vec<f64>) {
    let params = CaseParams::new(spec).unwrap();
    let eq = solve_static_equilibrium(&params).unwrap();
    let mut model = InertialBearing::new(&params);
    model.set_cage_speed_rad_s(0.0);
    let mut y0 = eq.initial_state(BallModel::Inertial);
    y0[1] += dy_m;
    (model, y0)
}

fn rk4_final_state(model: &InertialBearing, y0: &[f64], step_s: f64, duration_s: f64) -> Vec<f64> {
    let n = (duration_s / step_s).round() as u64;
    let mut rk = Rk4::new(model.dim());
    let mut y = y0.to_vec();
    rk.advance(model, 0.0, &mut y, step_s, n);
    y
}

#[test]
fn rk4_is_fourth_order_on_the_healthy_bearing() {
    let (model, y0) = still_cage_problem(healthy_spec(1200.0), 0.2e-6);
    let duration = 2e-3;
    let reference = rk4_final_state(&model, &y0, 0.125e-6, duration);
    let error = |h: f64| {
        let y = rk4_final_state(&model, &y0, h, duration);
        // Error of the ring position, m.
        (y[0] - reference[0]).hypot(y[1] - reference[1])
    };
    let (e2, e1) = (error(2e-6), error(1e-6));
    let ratio = e2 / e1;
    assert!(
        (ratio - 16.0).abs() <= 3.0,
        "error ratio {ratio} ({e2:e} / {e1:e})"
    );
}

#[test]
fn adaptive_pair_meets_its_tolerance_against_a_tighter_run() {
    let (model, y0) = still_cage_problem(healthy_spec(1200.0), 0.5e-6);
    let scales = state_scales(&CaseParams::new(healthy_spec(1200.0)).unwrap());
    let run = |rtol: f64| {
        let tol = Tolerances {
            rtol,
            atol: scales.iter().map(|s| s * rtol).collect(),
        };
        let mut s = Dopri5::new(&model, 0.0, &y0, tol, 1e-7, 1e-4, 10_000_000);
        let t_end = 5e-3;
        while s.t() < t_end {
            s.step(&model).unwrap();
        }
        let mut y = vec![0.0; y0.len()];
        s.interpolate(t_end, &mut y);
        (y, s.stats)
    };
    let (reference, _) = run(1e-12);
    let amplitude_m = 0.5e-6;
    let mut previous_error = f64::INFINITY;
    for rtol in [1e-5, 1e-7, 1e-9] {
        let (y, stats) = run(rtol);
        // Global error of the ring position, relative to the oscillation
        // amplitude, must be within the requested relative tolerance.
        let err = (y[0] - reference[0]).hypot(y[1] - reference[1]) / amplitude_m;
        assert!(
            err < rtol,
            "rtol {rtol}: relative ring error {err:e} ({stats:?})"
        );
        assert!(
            err < previous_error,
            "tightening rtol must reduce the error"
        );
        previous_error = err;
    }
}

/// The largest |E(t) − E(0)| of RK4 at `step_s` from `y0` over `duration_s`
/// (every 50th step and the last), J.
fn energy_drift_j(model: &InertialBearing, y0: &[f64], step_s: f64, duration_s: f64) -> f64 {
    let e0 = model.energy_j(0.0, y0);
    let n = (duration_s / step_s).round() as u64;
    let mut rk = Rk4::new(model.dim());
    let mut y = y0.to_vec();
    let mut worst = 0.0f64;
    for i in 0..n {
        rk.step(model, i as f64 * step_s, &mut y, step_s);
        if i % 50 == 0 {
            worst = worst.max((model.energy_j(0.0, &y) - e0).abs());
        }
    }
    worst.max((model.energy_j(0.0, &y) - e0).abs())
}

#[test]
fn undamped_still_cage_conserves_energy_to_fourth_order() {
    let mut spec = healthy_spec(1200.0);
    spec.inner_damping_ns_per_m = 0.0;
    spec.ball_damping_ns_per_m = 0.0;
    let (model, y_eq) = still_cage_problem(spec.clone(), 0.0);
    let (_, y0) = still_cage_problem(spec, 1.0e-6);
    let e_eq = model.energy_j(0.0, &y_eq);
    let e0 = model.energy_j(0.0, &y0);
    let oscillation_energy = e0 - e_eq;
    assert!(oscillation_energy > 0.0);
    let drift = |h: f64| energy_drift_j(&model, &y0, h, 0.1);
    let (d1, d05) = (drift(1e-6), drift(0.5e-6));
    assert!(
        d1 < 1e-3 * oscillation_energy,
        "drift {d1:e} J of {oscillation_energy:e} J"
    );
    assert!(
        d1 / d05 >= 16.0,
        "halving the step cut the drift only {}x",
        d1 / d05
    );
}

/// The paper's case with its literal profile (`defect_path = "pointwise"`):
/// MODEL.md §8's statements (periodicity, the folded ball resonances) are
/// about that model.
fn default_case(rpm: f64, amplitude_um: f64, eccentricity_um: f64) -> CaseParams {
    let mut s = CaseSpec::paper_table1(rpm);
    s.defect_path = DefectPath::Pointwise;
    s.defect_amplitude_m = amplitude_um * 1e-6;
    s.unbalance_eccentricity_m = eccentricity_um * 1e-6;
    CaseParams::new(s).unwrap()
}

#[test]
fn rk4_and_adaptive_agree_on_the_default_case() {
    let params = default_case(1200.0, 10.0, 10.0);
    let rk4 = simulate(&params, &SolverConfig::contract_defaults()).unwrap();
    let mut cfg = SolverConfig::contract_defaults();
    cfg.method = Method::Adaptive { rtol: 1e-10 };
    let dp = simulate(&params, &cfg).unwrap();
    let (a, b) = (&rk4.features, &dp.features);
    assert!(
        rel(a.rms_ms2, b.rms_ms2) < 1e-4,
        "rms {} vs {}",
        a.rms_ms2,
        b.rms_ms2
    );
    assert!(
        rel(a.kurtosis, b.kurtosis) < 1e-4,
        "kurtosis {} vs {}",
        a.kurtosis,
        b.kurtosis
    );
    assert!(
        rel(a.env_bpfo_amp_ms2sq, b.env_bpfo_amp_ms2sq) < 1e-4,
        "envelope {} vs {}",
        a.env_bpfo_amp_ms2sq,
        b.env_bpfo_amp_ms2sq
    );
    assert!(dp.stats.rejected_steps > 0 && dp.stats.steps > 0);
    assert_eq!(rk4.stats.rejected_steps, 0);
}

#[test]
fn healthy_bearing_shows_only_the_varying_compliance_line() {
    let cfg = SolverConfig::contract_defaults();
    let healthy = simulate(&default_case(1200.0, 0.0, 0.0), &cfg)
        .unwrap()
        .features;
    let defect = simulate(&default_case(1200.0, 10.0, 0.0), &cfg)
        .unwrap()
        .features;
    // Varying-compliance vibration: about 0.01 m/s² at BPFO.
    assert!(
        (0.005..0.02).contains(&healthy.bpfo_peak_amp_ms2),
        "healthy BPFO line {} m/s²",
        healthy.bpfo_peak_amp_ms2
    );
    assert!(rel(healthy.bpfo_peak_hz, healthy.bpfo_hz) < 0.002);
    // No unbalance, no shaft line.
    assert!(healthy.shaft_peak_amp_ms2 < 1e-3 * healthy.bpfo_peak_amp_ms2);
    assert!(
        healthy.rms_ms2 * 1000.0 < defect.rms_ms2,
        "{} vs {}",
        healthy.rms_ms2,
        defect.rms_ms2
    );
    assert!(
        healthy.env_bpfo_amp_ms2sq * 1000.0 < defect.env_bpfo_amp_ms2sq,
        "{} vs {}",
        healthy.env_bpfo_amp_ms2sq,
        defect.env_bpfo_amp_ms2sq
    );
}

#[test]
fn anti_aliasing_removes_the_false_lines() {
    let params = default_case(1200.0, 10.0, 10.0);
    let run = |q: usize| {
        let mut cfg = SolverConfig::contract_defaults();
        cfg.oversample = q;
        cfg.keep_spectrum = true;
        let r = simulate(&params, &cfg).unwrap();
        let sp = r.spectrum.unwrap();
        let n = cfg.record_len();
        let false_line = find_peak(
            &sp.amp_ms2,
            n,
            cfg.sample_rate_hz,
            r.features.bpfo_hz / 3.0,
            0.02,
        );
        (false_line.amp, r.features.bpfo_peak_amp_ms2)
    };
    let (aliased, bpfo_aliased) = run(1);
    let (clean, bpfo_clean) = run(10);
    assert!(
        (1.2..1.6).contains(&aliased),
        "q = 1: false line {aliased} m/s²"
    );
    assert!(clean < 1e-3, "q = 10: false line {clean} m/s²");
    // The true line moves little: 3.4 % at the default 2.5 µs (what folds
    // onto it at q = 1 is content up to the step's own Nyquist rate, so it
    // depends on the step; under 2 % at 1 µs).
    assert!(
        rel(bpfo_aliased, bpfo_clean) < 0.05,
        "BPFO line {bpfo_aliased} vs {bpfo_clean}"
    );
}

#[test]
fn paper_step_diverges_with_a_clear_error() {
    let params = default_case(1200.0, 10.0, 10.0);
    let mut cfg = SolverConfig::contract_defaults();
    cfg.method = Method::Rk4 { step_s: 1e-3 };
    cfg.sample_rate_hz = 1000.0;
    cfg.oversample = 1;
    let err = simulate(&params, &cfg).unwrap_err();
    match &err {
        CaseError::Diverged {
            step_s,
            stability_limit_s,
            ..
        } => {
            assert_eq!(*step_s, 1e-3);
            assert!(
                (5e-6..1e-4).contains(stability_limit_s),
                "limit {stability_limit_s}"
            );
        }
        other => panic!("expected divergence, got {other:?}"),
    }
    let msg = err.to_string();
    assert!(
        msg.contains("stability limit") && msg.contains("diverged"),
        "{msg}"
    );
}

/// The steps the error suggests pass the check they came from, read back
/// from the message as a user would copy them (at audio rates whose sample
/// period is not a short decimal: 25 600, 44 100 and 48 000 Hz; the
/// five-digit suggestions they used to get were refused), and the message
/// gives them as 1/N s too.
#[test]
fn the_suggested_steps_are_accepted() {
    let params = default_case(600.0, 10.0, 10.0);
    for rate_hz in [25_600.0, 44_100.0, 48_000.0] {
        let mut cfg = SolverConfig::contract_defaults();
        cfg.sample_rate_hz = rate_hz;
        cfg.record_s = 0.01;
        cfg.settle_s = 0.001;
        cfg.method = Method::Rk4 { step_s: 1e-6 };
        let err = match cfg.check(&params) {
            Err(e @ CaseError::StepDoesNotDivide { .. }) => e.to_string(),
            other => panic!("{rate_hz} Hz: {other:?}"),
        };
        let tail = err.split("nearest steps that do: ").nth(1).unwrap();
        let suggested: Vec<f64> = tail
            .split(" and ")
            .map(|part| part.split(" s").next().unwrap().parse().unwrap())
            .collect();
        assert_eq!(suggested.len(), 2, "{err}");
        assert!(err.contains("(1/"), "{err}");
        for step_s in suggested {
            cfg.method = Method::Rk4 { step_s };
            assert!(
                cfg.check(&params).is_ok(),
                "{rate_hz} Hz: {step_s} from `{err}`"
            );
        }
    }
}

#[test]
fn a_step_that_does_not_divide_the_sample_period_is_rejected_up_front() {
    let params = default_case(600.0, 10.0, 10.0);
    let mut cfg = SolverConfig::contract_defaults();
    cfg.method = Method::Rk4 { step_s: 1.3e-6 };
    match simulate(&params, &cfg).unwrap_err() {
        CaseError::StepDoesNotDivide {
            nearest_below_s,
            nearest_above_s,
            sample_period_s,
            ..
        } => {
            assert!((sample_period_s - 5e-6).abs() < 1e-15);
            assert!(
                (nearest_below_s - 1.25e-6).abs() < 1e-15,
                "{nearest_below_s}"
            );
            assert!(
                (nearest_above_s - 5e-6 / 3.0).abs() < 1e-15,
                "{nearest_above_s}"
            );
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_step_longer_than_the_sample_period_names_the_largest_valid_step_and_the_limit() {
    let params = default_case(1200.0, 10.0, 10.0);
    let mut cfg = SolverConfig::contract_defaults();
    cfg.method = Method::Rk4 { step_s: 1e-3 };
    let err = simulate(&params, &cfg).unwrap_err();
    match &err {
        CaseError::StepExceedsSamplePeriod {
            sample_period_s,
            stability_limit_s,
            ..
        } => {
            assert!((sample_period_s - 5e-6).abs() < 1e-15);
            assert!(
                (1e-5..5e-5).contains(stability_limit_s),
                "{stability_limit_s}"
            );
        }
        other => panic!("{other:?}"),
    }
    assert!(err.to_string().contains("largest valid step"), "{err}");
}

#[test]
fn low_sample_rates_give_nan_not_zero_for_what_cannot_be_measured() {
    // f_sr = 400 Hz: Nyquist 200 Hz is above 3×BPFO at 900 rpm (110 Hz) but
    // the envelope band [500 Hz, 0.45 f_sr] is empty.
    let params = default_case(900.0, 10.0, 10.0);
    let mut cfg = SolverConfig::contract_defaults();
    cfg.sample_rate_hz = 400.0;
    cfg.record_s = 0.5;
    cfg.oversample = 250; // 100 kHz internal, 10 µs period: 1 µs divides it
    let f = simulate(&params, &cfg).unwrap().features;
    assert!(f.env_bpfo_amp_ms2sq.is_nan());
    assert!(f.bpfo3_peak_amp_ms2.is_finite() && f.bpfo_peak_amp_ms2 > 0.0);
    // With oversample = 1 the ideal low-pass still runs (no shortcut).
    cfg.sample_rate_hz = 20_000.0;
    cfg.oversample = 1;
    cfg.record_s = 0.1;
    let f = simulate(&params, &cfg).unwrap().features;
    assert!(f.rms_ms2.is_finite() && f.env_bpfo_amp_ms2sq.is_finite());
}

#[test]
fn massless_model_runs_and_sees_the_defect() {
    let mut s = CaseSpec::paper_table1(900.0);
    s.balls = BallModel::Massless;
    let mut cfg = SolverConfig::contract_defaults();
    cfg.record_s = 0.25;
    let defect = simulate(&CaseParams::new(s.clone()).unwrap(), &cfg)
        .unwrap()
        .features;
    s.defect_amplitude_m = 0.0;
    let healthy = simulate(&CaseParams::new(s).unwrap(), &cfg)
        .unwrap()
        .features;
    assert!(defect.rms_ms2 > 10.0 * healthy.rms_ms2);
    assert!(defect.max_contact_force_n > healthy.max_contact_force_n);
}

/// MODEL.md §8, with e = 0: periodic at 300–1200 rpm with 10 µm and at
/// 600 rpm with 20 µm; not periodic at 1200 rpm with 20 or 40 µm. The flag
/// gives these verdicts at the default step (2.5 µs) and at 1 µs, where
/// its tolerance was first set (`poincare::period_tolerance_relative`).
#[test]
fn stroboscopic_section_separates_periodic_from_non_periodic_responses() {
    let periodic = [
        (1200.0, 0.0),
        (300.0, 10.0),
        (600.0, 10.0),
        (900.0, 10.0),
        (1200.0, 10.0),
        (600.0, 20.0),
    ];
    let non_periodic = [(1200.0, 20.0), (1200.0, 40.0)];
    let params: Vec<CaseParams> = periodic
        .iter()
        .chain(&non_periodic)
        .map(|&(rpm, amp)| default_case(rpm, amp, 0.0))
        .collect();
    let refs: Vec<&CaseParams> = params.iter().collect();
    let default_step_s = match SolverConfig::contract_defaults().method {
        Method::Rk4 { step_s } => step_s,
        Method::Adaptive { .. } => panic!("the default method is RK4"),
    };
    assert_eq!(default_step_s, 2.5e-6, "MODEL.md §6");
    for step_s in [1e-6, default_step_s] {
        let mut cfg = SolverConfig::contract_defaults();
        cfg.method = Method::Rk4 { step_s };
        let results = Workspace::new().simulate_batch(&refs, &cfg);
        for (k, (&(rpm, amp), r)) in periodic
            .iter()
            .chain(&non_periodic)
            .zip(results)
            .enumerate()
        {
            let r = r.unwrap();
            let (period, spread) = (r.features.response_period, r.features.poincare_spread_um);
            let what = format!(
                "{rpm} rpm, {amp} um, step {step_s:e} s: period {period}, spread {spread} um, \
                 repeat errors {:.1?}",
                r.section_repeat_errors
            );
            if k < periodic.len() {
                assert_eq!(period, 1.0, "{what}");
                // 2.3e-4 µm at most at 1 µs, 1.6e-3 at 2.5 µs (600 rpm, 20 µm).
                assert!(spread < 3e-3, "{what}");
            } else {
                assert_eq!(period, 0.0, "{what}");
                // 5.3e-3 µm at least, at either step.
                assert!(spread > 3e-3, "{what}");
            }
        }
    }
}

/// MODEL.md §4, §7: each defect location has its own envelope line. A flat
/// 3° spall, 20 µm deep, at 1200 rpm (e = 0, the ball-centre path): the
/// largest of the envelope lines at BPFO, BPFI and 2 × BSF is BPFO for an
/// outer-race defect, BPFI for an inner-ring one and 2 × BSF for a ball
/// one; a healthy bearing's BPFI and 2 × BSF envelope lines are far below
/// the defective ones.
#[test]
fn each_defect_location_has_its_own_envelope_line() {
    use raceway_core::DefectLocation;
    let run = |location: DefectLocation, amplitude_um: f64| {
        let f = flat_spall_envelope(location, amplitude_um).0;
        [
            f.env_bpfo_amp_ms2sq,
            f.env_bpfi_amp_ms2sq,
            f.env_bsf2_amp_ms2sq,
        ]
    };
    let largest = |e: [f64; 3]| (0..3).max_by(|&a, &b| e[a].total_cmp(&e[b])).unwrap();
    let outer = run(DefectLocation::Outer, 20.0);
    let inner = run(DefectLocation::Inner, 20.0);
    let ball = run(DefectLocation::Ball, 20.0);
    let healthy = run(DefectLocation::Outer, 0.0);
    assert_eq!(largest(outer), 0, "outer: {outer:?}");
    assert_eq!(largest(inner), 1, "inner: {inner:?}");
    assert_eq!(largest(ball), 2, "ball: {ball:?}");
    assert!(
        healthy[1] < 0.01 * inner[1],
        "healthy {healthy:?} vs inner {inner:?}"
    );
    assert!(
        healthy[2] < 0.01 * ball[2],
        "healthy {healthy:?} vs ball {ball:?}"
    );
}

/// The envelope spectrum of a flat 3° spall at 1200 rpm (e = 0, the
/// ball-centre path) at `location`, `amplitude_um` deep: (features, the
/// envelope amplitude per bin, record length, sample rate).
fn flat_spall_envelope(
    location: raceway_core::DefectLocation,
    amplitude_um: f64,
) -> (raceway_core::Features, Vec<f64>, usize, f64) {
    use raceway_core::DefectProfile;
    let mut s = CaseSpec::paper_table1(1200.0);
    s.unbalance_eccentricity_m = 0.0;
    s.defect_profile = DefectProfile::Flat;
    s.defect_arc_rad = 3f64.to_radians();
    s.defect_amplitude_m = amplitude_um * 1e-6;
    s.defect_location = location;
    let mut cfg = SolverConfig::contract_defaults();
    cfg.keep_spectrum = true;
    let r = simulate(&CaseParams::new(s).unwrap(), &cfg).unwrap();
    let env = r.spectrum.unwrap().env_amp_ms2sq;
    (r.features, env, cfg.record_len(), cfg.sample_rate_hz)
}

/// MODEL.md §7: the load zone modulates a rotating defect's impacts. An
/// inner-ring defect turns with the shaft, so its envelope has lines at
/// BPFI ± f_s; a ball defect goes round with the cage, so its envelope has
/// lines at 2 × BSF ± FTF. Each sideband is a line: the largest bin within
/// ±1.5 Hz of it (the record is 1 s: 1 Hz bins) stands at least 5 times
/// above the median of the envelope spectrum over 1–300 Hz, and a healthy
/// bearing's envelope there is below 1 % of it.
#[test]
fn rotating_defects_carry_their_modulation_sidebands() {
    use raceway_core::DefectLocation;
    let line =
        |env: &[f64], n: usize, rate: f64, f_hz: f64| find_peak(env, n, rate, f_hz, 1.5 / f_hz).amp;
    let median_1_to_300_hz = |env: &[f64], n: usize, rate: f64| {
        let bin_hz = rate / n as f64;
        let mut band: Vec<f64> = env[(1.0 / bin_hz) as usize..=(300.0 / bin_hz) as usize].to_vec();
        band.sort_by(f64::total_cmp);
        band[band.len() / 2]
    };
    let (_, healthy_env, _, _) = flat_spall_envelope(DefectLocation::Outer, 0.0);
    for location in [DefectLocation::Inner, DefectLocation::Ball] {
        let (f, env, n, rate) = flat_spall_envelope(location, 20.0);
        let (carrier_hz, modulation_hz) = match location {
            DefectLocation::Inner => (f.bpfi_hz, f.shaft_hz),
            _ => (2.0 * f.bsf_hz, f.ftf_hz),
        };
        let floor = median_1_to_300_hz(&env, n, rate);
        for side_hz in [carrier_hz - modulation_hz, carrier_hz + modulation_hz] {
            let amp = line(&env, n, rate, side_hz);
            let healthy = line(&healthy_env, n, rate, side_hz);
            eprintln!(
                "{location:?}: sideband {side_hz:.2} Hz {amp:.3e}, median {floor:.3e}, healthy {healthy:.3e}"
            );
            assert!(
                amp > 5.0 * floor,
                "{location:?} {side_hz} Hz: {amp} vs median {floor}"
            );
            assert!(
                healthy < 0.01 * amp,
                "{location:?} {side_hz} Hz: healthy {healthy} vs {amp}"
            );
        }
    }
}

/// MODEL.md §4: a `dent` (w = R_a sin², material removed only) on the outer
/// race makes a BPFO line that grows with its depth, R_a = 2.5, 5, 10 and
/// 20 µm (1200 rpm, e = 0, the ball-centre path), each at least 1.1 times
/// the one before (measured: 0.044, 0.069, 0.099, 0.122 m/s²; healthy 0.011) and all above the healthy bearing's varying-compliance
/// line.
#[test]
fn a_deeper_dent_makes_a_larger_bpfo_line() {
    use raceway_core::DefectProfile;
    let bpfo_line = |amplitude_um: f64| {
        let mut s = CaseSpec::paper_table1(1200.0);
        s.unbalance_eccentricity_m = 0.0;
        s.defect_profile = DefectProfile::Dent;
        s.defect_amplitude_m = amplitude_um * 1e-6;
        simulate(
            &CaseParams::new(s).unwrap(),
            &SolverConfig::contract_defaults(),
        )
        .unwrap()
        .features
        .bpfo_peak_amp_ms2
    };
    let lines: Vec<f64> = [0.0, 2.5, 5.0, 10.0, 20.0]
        .iter()
        .map(|&a| bpfo_line(a))
        .collect();
    eprintln!("BPFO line, healthy and R_a = 2.5, 5, 10, 20 µm: {lines:?}");
    for pair in lines.windows(2) {
        assert!(pair[1] > 1.1 * pair[0], "{lines:?}");
    }
}

/// A healthy bearing on the default pedestal with its cage held still,
/// started from `initial_state_of` (MODEL.md §9), displaced by `dy_m`.
fn still_cage_pedestal(mut spec: CaseSpec, dy_m: f64) -> (InertialBearing, Vec<f64>) {
    use raceway_core::{Housing, Pedestal};
    if spec.housing == raceway_core::Housing::Rigid {
        spec.housing = Housing::Pedestal(Pedestal::model_defaults());
    }
    let params = CaseParams::new(spec).unwrap();
    let eq = solve_static_equilibrium(&params).unwrap();
    let mut model = InertialBearing::new(&params);
    model.set_cage_speed_rad_s(0.0);
    let mut y0 = eq.initial_state_of(&params);
    y0[1] += dy_m;
    (model, y0)
}

/// MODEL.md §9's start: the housing at W/k_h, and no transient beyond 1e-6
/// of W over the first settle (0.1 s) with the cage held still (a healthy,
/// balanced bearing, so that nothing else moves it).
#[test]
fn pedestal_starts_static_with_the_housing_at_w_over_k() {
    let spec = healthy_spec(1200.0);
    let (model, y0) = still_cage_pedestal(spec.clone(), 0.0);
    let n = spec.n_balls;
    let h0 = 4 + 2 * n;
    let k_h = 1.51e7;
    assert!(
        (y0[h0 + 1] - spec.load_n / k_h).abs() < 1e-15,
        "{}",
        y0[h0 + 1]
    );
    let mut rk = Rk4::new(model.dim());
    let mut y = y0.clone();
    let step = 1e-6;
    let mut worst = 0.0f64;
    for i in 0..100_000u64 {
        rk.step(&model, i as f64 * step, &mut y, step);
        if i % 100 == 0 {
            worst = worst.max((k_h * y[h0 + 1] - spec.load_n).abs());
        }
    }
    assert!(worst < 1e-6 * spec.load_n, "mount force moved by {worst} N");
}

/// With the cage held still, W = F_u = 0 and every damping zero, the energy
/// (kinetic, Hertz, mount) is conserved as the rigid test measures it (drift
/// below 1e-3 of the oscillation energy at 1 µs); with
/// k_h = 0 too, the momentum of ring, housing and balls is conserved to
/// 1e-9 of its scale.
#[test]
fn undamped_pedestal_conserves_energy_and_free_momentum() {
    use raceway_core::{Housing, Pedestal};
    let mut spec = healthy_spec(1200.0);
    spec.load_n = 0.0;
    spec.inner_damping_ns_per_m = 0.0;
    spec.ball_damping_ns_per_m = 0.0;
    let mut pedestal = Pedestal::model_defaults();
    pedestal.damping_ns_per_m = 0.0;
    spec.housing = Housing::Pedestal(pedestal);
    // Unloaded, the balls sit on the outer race with clearance: push the
    // ring 8 µm into them so that the contacts carry load and oscillate.
    let (model, y0) = still_cage_pedestal(spec.clone(), 8.0e-6);
    let (_, y_eq) = still_cage_pedestal(spec.clone(), 0.0);
    let e0 = model.energy_j(0.0, &y0);
    let oscillation_energy = e0 - model.energy_j(0.0, &y_eq);
    assert!(oscillation_energy > 0.0);
    let drift = |h: f64| energy_drift_j(&model, &y0, h, 0.05);
    let (d1, d05) = (drift(1e-6), drift(0.5e-6));
    assert!(
        d1 < 1e-3 * oscillation_energy,
        "drift {d1:e} J of {oscillation_energy:e} J"
    );
    // Unloaded, the contacts open and close as the ring oscillates in its
    // clearance, and ⟨δ⟩^{3/2} has no second derivative at δ = 0: RK4 is of
    // second order across those instants (the rigid test, held under W, is
    // smooth and of fourth order). Halving the step still cuts the drift.
    assert!(
        d1 / d05 >= 3.0,
        "halving the step cut the drift only {}x",
        d1 / d05
    );

    // k_h = 0: no force from the ground at all.
    pedestal.stiffness_n_per_m = 0.0;
    spec.housing = Housing::Pedestal(pedestal);
    let (model, mut y) = still_cage_pedestal(spec, 8.0e-6);
    y[2] = 0.01; // and a push along x
    let (px0, py0) = model.momentum_ns(0.0, &y);
    let scale = 0.2093 * 0.01 + 0.2093 * (y[3].abs() + 1e-3);
    let mut rk = Rk4::new(model.dim());
    let mut worst = 0.0f64;
    for i in 0..20_000u64 {
        rk.step(&model, i as f64 * 1e-6, &mut y, 1e-6);
        let (px, py) = model.momentum_ns(0.0, &y);
        worst = worst.max((px - px0).abs()).max((py - py0).abs());
    }
    assert!(
        worst < 1e-9 * scale,
        "momentum moved by {worst:e} N·s (scale {scale:e})"
    );
}

/// A very stiff, heavy pedestal reproduces the rigid housing's inner-ring
/// features to 1e-3 (the default case at 1200 rpm, RK4 at 1 µs).
#[test]
fn a_stiff_heavy_pedestal_is_a_rigid_housing() {
    use raceway_core::{Housing, Pedestal};
    let rigid_spec = CaseSpec::paper_table1(1200.0);
    let mut stiff = rigid_spec.clone();
    stiff.housing = Housing::Pedestal(Pedestal {
        mass_kg: 1.0e4,
        stiffness_n_per_m: 1.0e11,
        damping_ns_per_m: 2.0e7,
    });
    let cfg = SolverConfig::contract_defaults();
    let a = simulate(&CaseParams::new(rigid_spec).unwrap(), &cfg)
        .unwrap()
        .features;
    let b = simulate(&CaseParams::new(stiff).unwrap(), &cfg)
        .unwrap()
        .features;
    for (name, x, y) in [
        ("rms_ms2", a.rms_ms2, b.rms_ms2),
        ("kurtosis", a.kurtosis, b.kurtosis),
        (
            "bpfo_peak_amp_ms2",
            a.bpfo_peak_amp_ms2,
            b.bpfo_peak_amp_ms2,
        ),
        (
            "env_bpfo_amp_ms2sq",
            a.env_bpfo_amp_ms2sq,
            b.env_bpfo_amp_ms2sq,
        ),
        (
            "max_contact_force_n",
            a.max_contact_force_n,
            b.max_contact_force_n,
        ),
    ] {
        assert!(rel(x, y) < 1e-3, "{name}: rigid {x} vs stiff pedestal {y}");
    }
}

/// The ball-centre path's table (MODEL.md §4; `path_table_step_m`: 2 µm of
/// arc for the paper's waves on the races, 0.39 µm on a ball, whose waves
/// are shorter, 1.0 µm across a 3° spall on the inner ring) against one
/// twice as fine moves no feature beyond 1e-4 (lines below 1e-3 of the rms
/// are the record's numerical floor, not features, and so are their
/// frequencies): the paper's case on the
/// outer race and on a ball at 300 and 1200 rpm, and a flat 3° spall, 20 µm
/// deep, on the inner ring.
///
/// The paper's wavy profile on the inner ring is not in this list. Its table
/// converges as the others (max |Δw_eff| 3.2e-10, 7.8e-11, 2.0e-11 m on
/// successive halvings from 2 µm, `defect_path::tests`), and RK4 is converged
/// there (5e-7 s against 2.5e-7 s: 1.3e-5 on rms), but its features move by
/// 1e-3 on every halving without shrinking: an unloaded ball rattles between
/// the races in the inner ring's pits (its radial position swings through
/// ±1.3 µm within 2 ms), and those impacts amplify a 1e-10 m difference of
/// the path into 1e-8 m of ring motion before the damping brings the two
/// runs back together (traced at 300 rpm, `dent` profile). A uniform change
/// of R_a by 1e-5 moves the same features by 5e-5 only: it is the path's
/// shape at the impacts, resolved far below any table step's reach, that the
/// features are sensitive to.
#[test]
fn the_path_table_is_fine_enough() {
    use raceway_core::{DefectLocation, DefectProfile};
    let mut worst = 0.0f64;
    for (rpm, location) in [
        (1200.0, DefectLocation::Outer),
        (300.0, DefectLocation::Outer),
        (1200.0, DefectLocation::Ball),
        (300.0, DefectLocation::Ball),
        (1200.0, DefectLocation::Inner),
        (300.0, DefectLocation::Inner),
    ] {
        let mut s = CaseSpec::paper_table1(rpm);
        s.unbalance_eccentricity_m = 0.0;
        s.defect_location = location;
        if location == DefectLocation::Inner {
            s.defect_profile = DefectProfile::Flat;
            s.defect_arc_rad = 3f64.to_radians();
            s.defect_amplitude_m = 20e-6;
        }
        let cfg = SolverConfig::contract_defaults();
        let params = CaseParams::new(s).unwrap();
        let fine = params.clone().with_path_table_step_scale(0.5);
        let fa = simulate(&params, &cfg).unwrap().features;
        let fb = simulate(&fine, &cfg).unwrap().features;
        let (a, b) = (fa.values(), fb.values());
        let columns = raceway_core::FEATURE_COLUMNS;
        let below_floor = |i: usize| {
            let floor = match columns[i].1 {
                "m/s^2" => 1e-3 * fa.rms_ms2,
                "(m/s^2)^2" => 1e-3 * fa.rms_ms2 * fa.rms_ms2,
                _ => 0.0,
            };
            a[i].abs().max(b[i].abs()) < floor
        };
        for (i, ((name, _), (x, y))) in columns.iter().zip(a.iter().zip(&b)).enumerate() {
            // A line's frequency counts when its amplitude does.
            let amplitude = name.strip_suffix("_peak_hz").and_then(|line| {
                columns
                    .iter()
                    .position(|c| c.0 == format!("{line}_peak_amp_ms2"))
            });
            if name == &"poincare_spread_um"
                || below_floor(i)
                || amplitude.is_some_and(below_floor)
                || x == y
                || (x.is_nan() && y.is_nan())
            {
                continue;
            }
            let r = rel(*x, *y);
            eprintln!("{rpm} rpm {location:?} {name}: {r:.1e}");
            worst = worst.max(r);
        }
    }
    assert!(
        worst < 1e-4,
        "a feature moved by {worst:.1e} on halving the table step"
    );
}

/// MODEL.md §9: on a soft mount the housing and the ring sit W/k_h from the
/// origin (2.5 mm at 1000 N and 4e5 N/m, beyond the guard's bound of a
/// tenth of the ball diameter) without anything diverging: the guard bounds
/// the ring relative to the housing and the housing relative to W/k_h. One
/// by one and batched.
#[test]
fn a_soft_mount_is_not_a_divergence() {
    use raceway_core::{Housing, Pedestal, RecordedBody};
    let mut s = CaseSpec::paper_table1(900.0);
    let mut mount = Pedestal::model_defaults();
    mount.stiffness_n_per_m = 4e5;
    s.housing = Housing::Pedestal(mount);
    s.signal = RecordedBody::Housing;
    let params = CaseParams::new(s).unwrap();
    let mut cfg = SolverConfig::contract_defaults();
    cfg.method = Method::Rk4 { step_s: 2.5e-6 };
    cfg.record_s = 0.2;
    let alone = simulate(&params, &cfg).unwrap();
    assert!(alone.features.rms_ms2.is_finite() && alone.features.rms_ms2 > 0.0);
    let refs = [&params, &params, &params, &params];
    for r in raceway_core::Workspace::new().simulate_batch(&refs, &cfg) {
        assert_eq!(r.unwrap().features.rms_ms2, alone.features.rms_ms2);
    }
}

// ---- MODEL.md §11: slip, jitter, noise ----

/// The paper's rig at `rpm` with a cage slip, a ball jitter and a noise.
fn realistic_spec(rpm: f64, slip: f64, jitter: f64, noise: f64, seed: u64) -> CaseSpec {
    let mut s = CaseSpec::paper_table1(rpm);
    s.cage_slip_percent = slip;
    s.ball_jitter_percent = jitter;
    s.noise_rms_ms2 = noise;
    s.signal_seed = seed;
    s
}

/// RK4 at 2.5 µs, 20 kHz, a `record_s` record after 0.1 s.
fn realistic_config(record_s: f64, keep_signals: bool) -> SolverConfig {
    let mut c = SolverConfig::contract_defaults();
    c.method = Method::Rk4 { step_s: 2.5e-6 };
    c.settle_s = 0.1;
    c.record_s = record_s;
    c.keep_signals = keep_signals;
    c.keep_spectrum = true;
    c
}

#[test]
fn a_slipping_cage_moves_every_line_where_section_11_says() {
    use raceway_core::DefectLocation;
    let slip = 1.5;
    let keep = 1.0 - slip / 100.0;
    let at = |location: DefectLocation, slip: f64| {
        let mut s = realistic_spec(1200.0, slip, 0.0, 0.0, 0);
        s.defect_location = location;
        CaseParams::new(s).unwrap()
    };
    let cases = [
        at(DefectLocation::Outer, slip),
        at(DefectLocation::Inner, slip),
        at(DefectLocation::Ball, slip),
        at(DefectLocation::Outer, 0.0),
    ];
    let refs: Vec<&CaseParams> = cases.iter().collect();
    let results = Workspace::new().simulate_batch(&refs, &realistic_config(1.0, false));
    let f: Vec<_> = results
        .iter()
        .map(|r| r.as_ref().unwrap().features.clone())
        .collect();
    let kin = cases[0].kinematics();
    let n_b = cases[0].spec().n_balls as f64;
    let ftf_slipped = kin.ftf_hz * keep;
    // The kinematic columns stay §2's.
    assert_eq!(f[0].bpfo_hz, f[3].bpfo_hz);
    let bpfo = kin.bpfo_hz * keep;
    assert!(
        rel(f[0].bpfo_peak_hz, bpfo) < 1e-3,
        "BPFO′ {} vs {bpfo}",
        f[0].bpfo_peak_hz
    );
    assert!(
        rel(f[3].bpfo_peak_hz, kin.bpfo_hz) < 1e-3,
        "no slip {}",
        f[3].bpfo_peak_hz
    );
    let bpfi = n_b * (kin.shaft_hz - ftf_slipped);
    assert!(
        rel(f[1].bpfi_peak_hz, bpfi) < 1e-3,
        "BPFI′ {} vs {bpfi}",
        f[1].bpfi_peak_hz
    );
    // FTF′: ball 1 carries the defect through the load zone once a cage
    // turn, so the squared envelope of a ball defect has its line at FTF′
    // (the raw spectrum's FTF band holds a mix of combination lines). Over
    // 20 s at 2 kHz (bins of 0.05 Hz, against a ±2 % band of 0.14 Hz).
    let mut long = realistic_config(20.0, false);
    long.sample_rate_hz = 2000.0;
    long.method = Method::Rk4 { step_s: 5e-6 };
    let envelope_ftf = |p: &CaseParams| {
        let r = simulate(p, &long).unwrap();
        let env = &r.spectrum.as_ref().unwrap().env_amp_ms2sq;
        find_peak(
            env,
            long.record_len(),
            long.sample_rate_hz,
            kin.ftf_hz,
            0.02,
        )
        .freq_hz
    };
    let ball = envelope_ftf(&cases[2]);
    let unslipped = envelope_ftf(&at(DefectLocation::Ball, 0.0));
    assert!(
        rel(unslipped, kin.ftf_hz) < 1e-3,
        "FTF {unslipped} vs {}",
        kin.ftf_hz
    );
    assert!(
        rel(ball, ftf_slipped) < 1e-3,
        "FTF′ {ball} vs {ftf_slipped}"
    );
    println!(
        "slip {slip} %: BPFO′ {:.4} Hz (expected {bpfo:.4}), BPFI′ {:.4} ({bpfi:.4}), FTF′ {:.4} ({ftf_slipped:.4})",
        f[0].bpfo_peak_hz, f[1].bpfi_peak_hz, ball
    );
}

/// The Hann-windowed DFT of `x` at `freq_hz` (complex, as (re, im)).
fn line_at(x: &[f64], sample_rate_hz: f64, freq_hz: f64) -> (f64, f64) {
    let n = x.len();
    let (mut re, mut im) = (0.0, 0.0);
    for (i, v) in x.iter().enumerate() {
        let w = 0.5 - 0.5 * (std::f64::consts::TAU * i as f64 / n as f64).cos();
        let (s, c) = (std::f64::consts::TAU * freq_hz * i as f64 / sample_rate_hz).sin_cos();
        re += w * v * c;
        im -= w * v * s;
    }
    (re, im)
}

#[test]
fn jitter_smears_the_high_harmonics_as_section_11_predicts() {
    // 32 seeds at σ = 1 %, and the same case without jitter; the complex
    // line at k × BPFO′ averaged over the seeds, over the clean line, must
    // fall within §11's factor exp(−(2π k σ_e/100)²/2) for σ_e between
    // σ/√2 and σ, widened by three standard errors of the seeds' mean.
    let sigma = 1.0;
    let seeds = 32u64;
    let record_s = 0.5;
    let mut cases: Vec<CaseParams> = (1..=seeds)
        .map(|seed| CaseParams::new(realistic_spec(1200.0, 1.0, sigma, 0.0, seed)).unwrap())
        .collect();
    cases.push(CaseParams::new(realistic_spec(1200.0, 1.0, 0.0, 0.0, 0)).unwrap());
    let refs: Vec<&CaseParams> = cases.iter().collect();
    let config = realistic_config(record_s, true);
    let results = Workspace::new().simulate_batch(&refs, &config);
    let signal = |i: usize| {
        let r = results[i].as_ref().unwrap();
        r.signals.as_ref().unwrap().accel_y_ms2.clone()
    };
    let bpfo = cases[0].ball_kinematics().bpfo_hz;
    let clean = signal(seeds as usize);
    let jittered: Vec<Vec<f64>> = (0..seeds as usize).map(signal).collect();
    println!("| k | measured | expected (σ_e = σ .. σ/√2) | 3 × standard error |");
    println!("|---|---|---|---|");
    for k in [1u32, 10, 20, 30] {
        let f = k as f64 * bpfo;
        let (cr, ci) = line_at(&clean, config.sample_rate_hz, f);
        let clean_amp = cr.hypot(ci);
        let lines: Vec<(f64, f64)> = jittered
            .iter()
            .map(|x| line_at(x, config.sample_rate_hz, f))
            .collect();
        let s = seeds as f64;
        let (mr, mi) = lines
            .iter()
            .fold((0.0, 0.0), |(a, b), (r, i)| (a + r / s, b + i / s));
        let spread = lines
            .iter()
            .map(|(r, i)| (r - mr).powi(2) + (i - mi).powi(2))
            .sum::<f64>()
            / (s - 1.0);
        let standard_error = (spread / s).sqrt() / clean_amp;
        let measured = mr.hypot(mi) / clean_amp;
        let phase = std::f64::consts::TAU * k as f64 * sigma / 100.0;
        let (low, high) = ((-phase * phase / 2.0).exp(), (-phase * phase / 4.0).exp());
        println!(
            "| {k} | {measured:.3} | {low:.3} .. {high:.3} | {:.3} |",
            3.0 * standard_error
        );
        assert!(
            measured >= low - 3.0 * standard_error && measured <= high + 3.0 * standard_error,
            "k = {k}: {measured:.3} outside [{low:.3}, {high:.3}] ± {:.3}",
            3.0 * standard_error
        );
    }
}

#[test]
fn two_percent_jitter_erases_the_high_harmonics_but_keeps_the_first_line_and_the_envelope() {
    let clean = CaseParams::new(realistic_spec(1200.0, 1.0, 0.0, 0.0, 0)).unwrap();
    let jittered = CaseParams::new(realistic_spec(1200.0, 1.0, 2.0, 0.0, 11)).unwrap();
    let config = realistic_config(1.0, false);
    let results = Workspace::new().simulate_batch(&[&clean, &jittered], &config);
    let (a, b) = (results[0].as_ref().unwrap(), results[1].as_ref().unwrap());
    let bpfo = clean.ball_kinematics().bpfo_hz;
    // Peak over median of the amplitude spectrum in ±1 % of k × BPFO′.
    let prominence = |s: &raceway_core::SpectrumOutput, k: u32| {
        let f = k as f64 * bpfo;
        let lo = ((f * 0.99) / s.bin_hz).ceil() as usize;
        let hi = ((f * 1.01) / s.bin_hz).floor() as usize;
        let mut band = s.amp_ms2[lo..=hi].to_vec();
        let peak = band.iter().cloned().fold(0.0, f64::max);
        band.sort_by(f64::total_cmp);
        peak / band[band.len() / 2]
    };
    let (sa, sb) = (a.spectrum.as_ref().unwrap(), b.spectrum.as_ref().unwrap());
    let clean_prominence: Vec<f64> = (30..=40).map(|k| prominence(sa, k)).collect();
    let jittered_prominence: Vec<f64> = (30..=40).map(|k| prominence(sb, k)).collect();
    println!(
        "harmonics 30-40, peak/median clean {clean_prominence:.1?}, σ = 2 % {jittered_prominence:.1?}"
    );
    let median = |v: &[f64]| {
        let mut v = v.to_vec();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    assert!(median(&clean_prominence) > 20.0, "{clean_prominence:?}");
    assert!(
        median(&jittered_prominence) < 5.0,
        "{jittered_prominence:?}"
    );
    let (fa, fb) = (&a.features, &b.features);
    assert!(
        rel(fb.bpfo_peak_amp_ms2, fa.bpfo_peak_amp_ms2) <= 0.10,
        "first line {} vs {}",
        fb.bpfo_peak_amp_ms2,
        fa.bpfo_peak_amp_ms2
    );
    assert!(
        rel(fb.env_bpfo_amp_ms2sq, fa.env_bpfo_amp_ms2sq) <= 0.10,
        "envelope line {} vs {}",
        fb.env_bpfo_amp_ms2sq,
        fa.env_bpfo_amp_ms2sq
    );
    // A jittered response is not periodic.
    assert_eq!(fb.response_period, 0.0, "periodicity of a jittered case");
}

#[test]
fn noise_adds_its_variance_and_a_flat_floor() {
    // The healthy bearing's rms₀ is 0.11 m/s² (the unbalance's shaft line).
    let sigma_n = 3.0;
    let healthy = |noise: f64, seed: u64| {
        let mut s = realistic_spec(1200.0, 0.0, 0.0, noise, seed);
        s.defect_amplitude_m = 0.0;
        CaseParams::new(s).unwrap()
    };
    let cases = [
        healthy(0.0, 0),
        healthy(sigma_n, 1),
        healthy(sigma_n, 2),
        healthy(sigma_n, 1),
    ];
    let refs: Vec<&CaseParams> = cases.iter().collect();
    let config = realistic_config(1.0, false);
    let results = Workspace::new().simulate_batch(&refs, &config);
    let r: Vec<_> = results.iter().map(|r| r.as_ref().unwrap()).collect();
    let rms0 = r[0].features.rms_ms2;
    assert!(rms0 < 0.1 * sigma_n, "rms₀ {rms0} is not well below σ_n");
    let excess = r[1].features.rms_ms2.powi(2) - rms0 * rms0;
    assert!(
        rel(excess, sigma_n * sigma_n) < 0.03,
        "rms² − rms₀² = {excess}"
    );
    // Hann amplitude of white noise: E A² = 4 σ² Σw²/(Σw)² = 6 σ²/N; the
    // largest of M bins exceeds √(E A² (ln M + 5)) with probability e⁻⁵.
    let n = config.record_len() as f64;
    let spectrum = r[1].spectrum.as_ref().unwrap();
    let m = spectrum.amp_ms2.len() as f64;
    let ceiling = (6.0 * sigma_n * sigma_n / n * (m.ln() + 5.0)).sqrt();
    let highest = spectrum.amp_ms2[1..].iter().cloned().fold(0.0, f64::max);
    assert!(
        highest < ceiling,
        "a line of {highest} above the noise's {ceiling}"
    );
    assert_ne!(r[1].features.rms_ms2, r[2].features.rms_ms2, "two seeds");
    assert_eq!(
        r[1].features.values(),
        r[3].features.values(),
        "one seed twice"
    );
    assert!(r[1].spectrum == r[3].spectrum);
}
