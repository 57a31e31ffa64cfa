//! Runs default cases (1200, 300, 900, 600 rpm, repeated) as one batch, for
//! profilers and quick timings: `cargo build --release -p raceway-core
//! --example batch_case && valgrind --tool=callgrind
//! target/release/examples/batch_case [STEP_S] [RECORD_S] [CASES] [best|avx512|avx2|baseline]
//! [N_BALLS] [inertial|massless]`. CASES = 1 times a lone case; N_BALLS (default
//! the paper's 7) and the ball model (default inertial) time the other shapes.
use raceway_core::Workspace;
use raceway_core::{BallModel, CaseParams, CaseSpec, Method, Simd, SolverConfig};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let step_s: f64 = args.first().map_or(2.5e-6, |s| s.parse().unwrap());
    let record_s: f64 = args.get(1).map_or(1.0, |s| s.parse().unwrap());
    let count: usize = args.get(2).map_or(4, |s| s.parse().unwrap());
    let simd = match args.get(3).map(String::as_str) {
        None | Some("best") => Simd::Best,
        Some("avx512") => Simd::Avx512,
        Some("avx2") => Simd::Avx2,
        Some("baseline") => Simd::Baseline,
        Some(other) => panic!("unknown level {other}: best, avx512, avx2 or baseline"),
    };
    let n_balls: Option<usize> = args.get(4).map(|s| s.parse().unwrap());
    let balls = match args.get(5).map(String::as_str) {
        None | Some("inertial") => BallModel::Inertial,
        Some("massless") => BallModel::Massless,
        Some(other) => panic!("unknown ball model {other}: inertial or massless"),
    };
    let mut config = SolverConfig::contract_defaults();
    config.method = Method::Rk4 { step_s };
    config.record_s = record_s;
    config.settle_s = record_s / 10.0;
    let cases: Vec<CaseParams> = [1200.0, 300.0, 900.0, 600.0]
        .iter()
        .cycle()
        .take(count)
        .map(|&rpm| {
            let mut spec = CaseSpec::paper_table1(rpm);
            if let Some(n) = n_balls {
                // Small balls and a narrow arc, so that many fit.
                spec.n_balls = n;
                spec.defect_arc_rad = (std::f64::consts::TAU / n as f64).min(spec.defect_arc_rad);
                spec.defect_path = raceway_core::DefectPath::Pointwise;
                if n > 10 {
                    spec.ball_diameter_m = 4e-3;
                }
            }
            spec.balls = balls;
            CaseParams::new(spec).unwrap()
        })
        .collect();
    let refs: Vec<&CaseParams> = cases.iter().collect();
    let mut ws = Workspace::new();
    ws.set_simd(simd);
    let t = std::time::Instant::now();
    let results = ws.simulate_batch(&refs, &config);
    let ms = t.elapsed().as_secs_f64() * 1e3 / refs.len() as f64;
    let mut evals = 0;
    for r in results {
        let r = r.unwrap();
        evals = r.stats.rhs_evals;
        println!("rms {:.6e} m/s^2, {:?}", r.features.rms_ms2, r.stats);
    }
    println!(
        "{ms:.1} ms per case ({:?}, {} lanes), {:.1} ns per case-evaluation",
        simd.resolve(),
        simd.lanes(),
        ms * 1e6 / evals as f64
    );
}
