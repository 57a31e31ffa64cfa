//! Work-precision table of the integrators on full cases:
//! `cargo bench -p raceway-core --bench work_precision`.
//!
//! For each method setting: the median wall time of one default case
//! (1.1 s simulated) over REPEATS runs on one thread, and the relative
//! error of `rms_ms2`, `kurtosis` and `env_bpfo_amp_ms2sq` against a tight
//! reference (RK4 at 0.25 µs). Two cases: 1200 rpm and 300 rpm, 10 µm,
//! 1000 N, the other parameters at their MODEL.md defaults.
//!
//! Then the cost of the default case against `record_s` (0.25, 0.5, 1,
//! 2 s; settle 0.1 s), which must grow linearly.
//!
//! Then the cost per case of eight fixed-step cases (`BATCH_SPEEDS_RPM`)
//! batched (`Workspace::simulate_batch`, one case per SIMD lane) at each
//! instruction set the CPU has (AVX-512F: 8 lanes, AVX2: 4, baseline: 2),
//! and one by one with the same instructions. Batched results are bitwise
//! the one-by-one results, so the error columns above hold.
//!
//! Then the cost of the signal path (MODEL.md §9), of each defect location
//! (§4) and of the other ball models, batched with the best instructions
//! at the default 2.5 µs step: the same eight speeds on a rigid housing
//! recording the inner ring, on the default pedestal recording the housing,
//! and on the pedestal through a 5 kHz sensor; an outer-race, inner-ring
//! and ball defect on the ball-centre path against the paper's literal
//! profile; massless balls (not batched: one by one either way); 10 balls.
//!
//! Arguments: `--quick` (one repeat), `batch` (only the batch table),
//! `signal` (only the signal-path table).

use std::time::Instant;

use raceway_core::{CaseParams, CaseSpec, Features, Method, Simd, SolverConfig, Workspace};

const REPEATS: usize = 3;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn run(
    ws: &mut Workspace,
    params: &CaseParams,
    method: Method,
    repeats: usize,
) -> (Features, f64, u64) {
    let mut cfg = SolverConfig::contract_defaults();
    cfg.method = method;
    let mut times = Vec::new();
    let mut out = None;
    for _ in 0..repeats {
        let t = Instant::now();
        let r = ws.simulate(params, &cfg).expect("case runs");
        times.push(t.elapsed().as_secs_f64());
        out = Some(r);
    }
    let r = out.expect("at least one repeat");
    (r.features, median(times), r.stats.rhs_evals)
}

fn main() {
    // `cargo bench` passes --bench; `cargo test --benches` would pass nothing
    // useful: accept and ignore arguments.
    let quick = std::env::args().any(|a| a == "--quick");
    let repeats = if quick { 1 } else { REPEATS };
    let methods = [
        Method::Rk4 { step_s: 0.5e-6 },
        Method::Rk4 { step_s: 1e-6 },
        Method::Rk4 { step_s: 1.25e-6 },
        Method::Rk4 { step_s: 2.5e-6 },
        Method::Adaptive { rtol: 1e-4 },
        Method::Adaptive { rtol: 1e-5 },
        Method::Adaptive { rtol: 1e-6 },
        Method::Adaptive { rtol: 1e-7 },
        Method::Adaptive { rtol: 1e-8 },
    ];
    let mut ws = Workspace::new();
    let only = |what: &str| std::env::args().any(|a| a == what);
    if !only("batch") && !only("signal") {
        tables(&mut ws, &methods, repeats);
    }
    if !only("signal") {
        batch_table(repeats);
    }
    if !only("batch") {
        signal_path_table(repeats);
    }
}

/// A change of the paper's case.
type Variant = fn(&mut CaseSpec);

/// Cost per case, batched (four speeds, one per lane) and one by one, of
/// the signal path's options and the defect locations, against the rigid
/// housing's outer-race case.
fn signal_path_table(repeats: usize) {
    use raceway_core::{DefectLocation, DefectPath};
    use raceway_core::{Housing, Pedestal, RecordedBody, Sensor};
    let variants: [(&str, Variant); 9] = [
        (
            "rigid housing, inner-ring signal (outer defect, ball path)",
            |_| {},
        ),
        ("pedestal, housing signal", |s| {
            s.housing = Housing::Pedestal(Pedestal::model_defaults());
            s.signal = RecordedBody::Housing;
        }),
        ("pedestal, housing signal, 5 kHz sensor", |s| {
            s.housing = Housing::Pedestal(Pedestal::model_defaults());
            s.signal = RecordedBody::Housing;
            s.sensor = Some(Sensor {
                resonance_hz: 5000.0,
                damping_ratio: 0.05,
            });
        }),
        ("outer defect, pointwise profile", |s| {
            s.defect_path = DefectPath::Pointwise
        }),
        ("inner-ring defect, ball path", |s| {
            s.defect_location = DefectLocation::Inner
        }),
        ("ball defect, ball path", |s| {
            s.defect_location = DefectLocation::Ball
        }),
        ("healthy", |s| s.defect_amplitude_m = 0.0),
        ("massless balls", |s| {
            s.balls = raceway_core::BallModel::Massless
        }),
        ("10 balls (the most that fit)", |s| s.n_balls = 10),
    ];
    let cfg = SolverConfig::contract_defaults();
    let cases: Vec<Vec<CaseParams>> = variants
        .iter()
        .map(|(_, change)| {
            BATCH_SPEEDS_RPM
                .iter()
                .map(|&rpm| {
                    let mut s = CaseSpec::paper_table1(rpm);
                    change(&mut s);
                    CaseParams::new(s).expect("a valid variant")
                })
                .collect()
        })
        .collect();
    // Rounds of every variant in turn, so that the machine's drift falls on
    // all of them alike; the ratios are medians of each round's ratio to the
    // first variant of the same round.
    let rounds = repeats.max(5);
    let mut ws = Workspace::new();
    let mut batched = vec![Vec::new(); variants.len()];
    let mut alone = vec![Vec::new(); variants.len()];
    for _ in 0..rounds {
        for (v, params) in cases.iter().enumerate() {
            let refs: Vec<&CaseParams> = params.iter().collect();
            let t = Instant::now();
            for r in ws.simulate_batch(&refs, &cfg) {
                r.expect("case runs");
            }
            batched[v].push(t.elapsed().as_secs_f64() * 1e3 / refs.len() as f64);
            let t = Instant::now();
            for p in &refs {
                ws.simulate(p, &cfg).expect("case runs");
            }
            alone[v].push(t.elapsed().as_secs_f64() * 1e3 / refs.len() as f64);
        }
    }
    let ratio = |times: &[Vec<f64>], v: usize| {
        median(times[v].iter().zip(&times[0]).map(|(a, b)| a / b).collect())
    };
    println!();
    println!(
        "| case (8 speeds, 300–1350 rpm; RK4 2.5 µs; median of {rounds} interleaved rounds) | batched ({} lanes), ms per case | × the first | one by one, ms per case | × the first |",
        Simd::Best.lanes()
    );
    println!("|---|---|---|---|---|");
    for (v, (name, _)) in variants.iter().enumerate() {
        println!(
            "| {name} | {:.1} | {:.2}× | {:.1} | {:.2}× |",
            median(batched[v].clone()),
            ratio(&batched, v),
            median(alone[v].clone()),
            ratio(&alone, v)
        );
    }
}

/// The eight speeds of the batch tables: one full AVX-512 batch, two AVX2
/// batches, four baseline ones.
const BATCH_SPEEDS_RPM: [f64; 8] = [1200.0, 300.0, 900.0, 600.0, 1050.0, 450.0, 750.0, 1350.0];

/// Cost per case of eight fixed-step cases run batched at each instruction
/// set this CPU has (8, 4 or 2 lanes) and one by one (a lone case, with the
/// same instructions), rounds interleaved.
fn batch_table(repeats: usize) {
    let cases: Vec<CaseParams> = BATCH_SPEEDS_RPM
        .iter()
        .map(|&rpm| CaseParams::new(CaseSpec::paper_table1(rpm)).expect("defaults are valid"))
        .collect();
    let refs: Vec<&CaseParams> = cases.iter().collect();
    let rounds = repeats.max(3);
    println!();
    println!(
        "| RK4 step | instructions | lanes | batched, ms per case | one by one, ms per case | one by one ÷ batched | ns per case-evaluation, batched / one by one |"
    );
    println!("|---|---|---|---|---|---|---|");
    for step_s in [1e-6, 2.5e-6] {
        let mut cfg = SolverConfig::contract_defaults();
        cfg.method = Method::Rk4 { step_s };
        let levels = Simd::available();
        let mut batched = vec![Vec::new(); levels.len()];
        let mut alone = vec![Vec::new(); levels.len()];
        let mut evals = 0;
        for _ in 0..rounds {
            for (k, &simd) in levels.iter().enumerate() {
                let mut ws = Workspace::new();
                ws.set_simd(simd);
                let t = Instant::now();
                let r = ws.simulate_batch(&refs, &cfg);
                batched[k].push(t.elapsed().as_secs_f64() * 1e3 / refs.len() as f64);
                evals = r[0].as_ref().expect("case runs").stats.rhs_evals;
                let t = Instant::now();
                for p in &refs {
                    ws.simulate(p, &cfg).expect("case runs");
                }
                alone[k].push(t.elapsed().as_secs_f64() * 1e3 / refs.len() as f64);
            }
        }
        // Everything a case costs (integrator, sampling, features) per
        // right-hand-side evaluation.
        let ns = |ms: f64| ms * 1e6 / evals as f64;
        for (k, simd) in levels.iter().enumerate() {
            let (b, a) = (median(batched[k].clone()), median(alone[k].clone()));
            println!(
                "| {:.2} µs | {simd:?} | {} | {b:.1} | {a:.1} | {:.2}× | {:.1} / {:.1} |",
                step_s * 1e6,
                simd.lanes(),
                a / b,
                ns(b),
                ns(a)
            );
        }
    }
}

fn tables(ws: &mut Workspace, methods: &[Method], repeats: usize) {
    println!(
        "| case | method | setting | median ms | rhs evals | rel err rms | rel err kurtosis | rel err env_bpfo |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for rpm in [1200.0, 300.0] {
        let params = CaseParams::new(CaseSpec::paper_table1(rpm)).expect("defaults are valid");
        let (reference, _, _) = run(ws, &params, Method::Rk4 { step_s: 0.25e-6 }, 1);
        for &method in methods {
            let (f, secs, evals) =
                match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                    run(ws, &params, method, repeats)
                })) {
                    Ok(r) => r,
                    Err(_) => {
                        println!(
                            "| {rpm} rpm | {} | {method:?} | failed | | | | |",
                            method.name()
                        );
                        continue;
                    }
                };
            let rel = |a: f64, b: f64| ((a - b) / b).abs();
            let setting = match method {
                Method::Rk4 { step_s } => format!("step {:.2} µs", step_s * 1e6),
                Method::Adaptive { rtol } => format!("rtol {rtol:.0e}"),
            };
            println!(
                "| {rpm} rpm | {} | {setting} | {:.1} | {evals} | {:.1e} | {:.1e} | {:.1e} |",
                method.name(),
                secs * 1e3,
                rel(f.rms_ms2, reference.rms_ms2),
                rel(f.kurtosis, reference.kurtosis),
                rel(f.env_bpfo_amp_ms2sq, reference.env_bpfo_amp_ms2sq),
            );
        }
    }

    println!();
    println!("| record_s | simulated s | median ms | ms per simulated s |");
    println!("|---|---|---|---|");
    let params = CaseParams::new(CaseSpec::paper_table1(1200.0)).expect("defaults are valid");
    for record_s in [0.25, 0.5, 1.0, 2.0] {
        let mut cfg = SolverConfig::contract_defaults();
        cfg.record_s = record_s;
        let mut times = Vec::new();
        for _ in 0..repeats {
            let t = Instant::now();
            ws.simulate(&params, &cfg).expect("case runs");
            times.push(t.elapsed().as_secs_f64());
        }
        let ms = median(times) * 1e3;
        let simulated = record_s + cfg.settle_s;
        println!(
            "| {record_s} | {simulated} | {ms:.1} | {:.1} |",
            ms / simulated
        );
    }
}
