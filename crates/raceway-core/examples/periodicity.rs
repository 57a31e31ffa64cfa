//! The periodicity verdict and its margin on MODEL.md §8's cases (e = 0,
//! 1000 N, RK4): `cargo run --release -p raceway-core --example periodicity -- [STEP_S ...]`.
//! Prints, per case and step, `response_period` and the section's worst
//! repeat error at one period relative to the ring's range (what
//! `PERIOD_TOLERANCE_RELATIVE` bounds), for the ball-centre path and the
//! pointwise profile.
use raceway_core::DefectPath;
use raceway_core::{CaseParams, CaseSpec, Method, SolverConfig};

fn main() {
    let mut steps: Vec<f64> = std::env::args()
        .skip(1)
        .map(|s| s.parse().expect("a step in seconds"))
        .collect();
    if steps.is_empty() {
        steps = vec![1e-6, 2.5e-6];
    }
    let cases = [
        (300.0, 10.0),
        (600.0, 10.0),
        (900.0, 10.0),
        (1200.0, 10.0),
        (600.0, 20.0),
        (1200.0, 20.0),
        (1200.0, 40.0),
    ];
    println!("path       rpm  R_a um   step us  period  spread um  repeat error at 1..=8 periods");
    for path in [DefectPath::Pointwise, DefectPath::Ball] {
        for &(rpm, amp_um) in &cases {
            for &step_s in &steps {
                let mut spec = CaseSpec::paper_table1(rpm);
                spec.defect_path = path;
                spec.defect_amplitude_m = amp_um * 1e-6;
                spec.unbalance_eccentricity_m = 0.0;
                let mut config = SolverConfig::contract_defaults();
                config.method = Method::Rk4 { step_s };
                let r = raceway_core::simulate(&CaseParams::new(spec).unwrap(), &config).unwrap();
                println!(
                    "{:9} {rpm:5} {amp_um:6} {:9.2} {:7} {:10.1e}   {}",
                    format!("{path:?}"),
                    step_s * 1e6,
                    r.features.response_period,
                    r.features.poincare_spread_um,
                    r.section_repeat_errors
                        .iter()
                        .map(|e| format!("{e:.1e}"))
                        .collect::<Vec<_>>()
                        .join(" ")
                );
                if std::env::var_os("DETAIL").is_some() {
                    let d: Vec<String> = r
                        .section_y_um
                        .windows(2)
                        .map(|w| format!("{:.1e}", (w[1] - w[0]).abs()))
                        .collect();
                    println!("  |y_k+1 - y_k| um: {}", d.join(" "));
                }
            }
        }
    }
}
