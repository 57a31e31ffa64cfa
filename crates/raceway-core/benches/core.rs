//! Criterion benchmarks of the solver's hot paths:
//! `cargo bench -p raceway-core` (medians are what criterion reports as the
//! middle of its estimate interval).

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use raceway_core::bench_support::batch_at_equilibrium;
use raceway_core::model::{InertialBearing, MasslessBearing, solve_static_equilibrium};
use raceway_core::signal::features::spectral_features;
use raceway_core::signal::spectrum::SpectrumPlan;
use raceway_core::solve::{OdeSystem, Rk4};
use raceway_core::{BallModel, CaseParams, CaseSpec, SolverConfig, simulate};
use realfft::RealFftPlanner;
use rustfft::FftPlanner;

fn default_params() -> CaseParams {
    CaseParams::new(CaseSpec::paper_table1(1200.0)).unwrap()
}

fn rhs(c: &mut Criterion) {
    let params = default_params();
    let eq = solve_static_equilibrium(&params).unwrap();
    let inertial = InertialBearing::new(&params);
    let y = eq.initial_state(BallModel::Inertial);
    let mut dy = vec![0.0; y.len()];
    // A time inside the defect for ball 1 so the profile is evaluated.
    c.bench_function("rhs/inertial_7_balls", |b| {
        b.iter(|| inertial.rhs(black_box(1.3e-4), black_box(&y), black_box(&mut dy)))
    });
    c.bench_function("rhs/inertial_7_balls_none_in_defect", |b| {
        b.iter(|| inertial.rhs(black_box(5e-3), black_box(&y), black_box(&mut dy)))
    });
    let mut massless_spec = CaseSpec::paper_table1(1200.0);
    massless_spec.balls = BallModel::Massless;
    let mp = CaseParams::new(massless_spec).unwrap();
    let massless = MasslessBearing::new(&mp);
    let ym = solve_static_equilibrium(&mp)
        .unwrap()
        .initial_state(BallModel::Massless);
    let mut dym = [0.0; 4];
    c.bench_function("rhs/massless_7_balls", |b| {
        b.iter(|| massless.rhs(black_box(1.3e-4), black_box(&ym), black_box(&mut dym)))
    });
    // A new time at every call, so the per-call trig (cached for a
    // repeated time, as RK4's two mid-step stages are) is paid each time.
    let mut t_s = 0.0;
    c.bench_function("rhs/inertial_7_balls_new_time", |b| {
        b.iter(|| {
            t_s += 1.1e-7;
            inertial.rhs(black_box(t_s), black_box(&y), black_box(&mut dy))
        })
    });
    // Four cases in the lanes of one batch (speed, load, defect differ):
    // the figure is per batch call; divide by 4 for the cost per case.
    let lane_params: Vec<CaseParams> = [
        (1200.0, 1000.0),
        (300.0, 500.0),
        (900.0, 2000.0),
        (600.0, 1500.0),
    ]
    .iter()
    .map(|&(rpm, load_n)| {
        let mut spec = CaseSpec::paper_table1(rpm);
        spec.load_n = load_n;
        CaseParams::new(spec).unwrap()
    })
    .collect();
    let (batch, mut yb) = batch_at_equilibrium::<4>(std::array::from_fn(|l| &lane_params[l]));
    let mut dyb = vec![0.0; batch.dim()];
    c.bench_function("rhs/batch_of_4_inertial_7_balls_new_time", |b| {
        b.iter(|| {
            t_s += 1.1e-7;
            batch.rhs(black_box(t_s), black_box(&yb), black_box(&mut dyb))
        })
    });
    let mut rkb = Rk4::new(batch.dim());
    c.bench_function("rk4_step/batch_of_4_inertial_7_balls", |b| {
        b.iter(|| {
            t_s += 1e-6;
            rkb.step(&batch, black_box(t_s), black_box(&mut yb), 1e-6)
        })
    });
    let mut rk = Rk4::new(y.len());
    let mut state = y.clone();
    c.bench_function("rk4_step/inertial_7_balls", |b| {
        b.iter(|| {
            t_s += 1e-6;
            rk.step(&inertial, black_box(t_s), black_box(&mut state), 1e-6)
        })
    });
}

fn features(c: &mut Criterion) {
    let params = default_params();
    let n = 20_000;
    let fs = 20_000.0;
    let signal: Vec<f64> = (0..n)
        .map(|i| {
            let t = i as f64 / fs;
            (1.0 + 0.3 * (2.0 * std::f64::consts::PI * 48.7 * t).cos())
                * (2.0 * std::f64::consts::PI * 2600.0 * t).sin()
        })
        .collect();
    let mut plan = SpectrumPlan::new(n, &mut RealFftPlanner::new(), &mut FftPlanner::new());
    c.bench_function("features/20000_samples", |b| {
        b.iter(|| spectral_features(&mut plan, black_box(&signal), fs, params.kinematics()))
    });
}

fn full_case(c: &mut Criterion) {
    let params = default_params();
    let config = SolverConfig::contract_defaults();
    let mut group = c.benchmark_group("case");
    group.sample_size(10);
    group.bench_function("default_rk4_2.5us_1.1s_simulated", |b| {
        b.iter(|| simulate(black_box(&params), &config).unwrap())
    });
    group.finish();
}

criterion_group!(benches, rhs, features, full_case);
criterion_main!(benches);
