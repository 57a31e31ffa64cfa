//! Runs one case and prints its features: `cargo run --release -p raceway-core --example one_case -- RPM AMP_UM [rk4 STEP | adaptive RTOL] [OVERSAMPLE] [E_UM]`.
use raceway_core::{CaseParams, CaseSpec, FEATURE_COLUMNS, Method, SolverConfig};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let rpm: f64 = args.first().map_or(1200.0, |s| s.parse().unwrap());
    let amp_um: f64 = args.get(1).map_or(10.0, |s| s.parse().unwrap());
    let mut config = SolverConfig::contract_defaults();
    if let (Some(m), Some(v)) = (args.get(2), args.get(3)) {
        let v: f64 = v.parse().unwrap();
        config.method = if m == "rk4" {
            Method::Rk4 { step_s: v }
        } else {
            Method::Adaptive { rtol: v }
        };
    }
    if let Some(r) = std::env::var_os("RECORD_S") {
        config.record_s = r.to_str().unwrap().parse().unwrap();
        config.settle_s = config.record_s / 10.0;
    }
    if let Some(q) = args.get(4) {
        config.oversample = q.parse().unwrap();
    }
    let mut spec = CaseSpec::paper_table1(rpm);
    spec.defect_amplitude_m = amp_um * 1e-6;
    if let Some(e) = args.get(5) {
        spec.unbalance_eccentricity_m = e.parse::<f64>().unwrap() * 1e-6;
    }
    let params = CaseParams::new(spec).unwrap();
    config.keep_spectrum = true;
    let t = std::time::Instant::now();
    match raceway_core::simulate(&params, &config) {
        Ok(r) => {
            for ((name, unit), v) in FEATURE_COLUMNS.iter().zip(r.features.values()) {
                println!("{name:24} {v:>14.6e} {unit}");
            }
            let sp = r.spectrum.as_ref().unwrap();
            let n = 2 * (sp.amp_ms2.len() - 1);
            let third = raceway_core::signal::spectrum::find_peak(
                &sp.amp_ms2,
                n,
                config.sample_rate_hz,
                r.features.bpfo_hz / 3.0,
                0.02,
            );
            println!(
                "line at BPFO/3: {:.4e} m/s^2 at {:.3} Hz",
                third.amp, third.freq_hz
            );
            if std::env::var_os("SECTION").is_some() {
                let base = r.section_y_um[0];
                let d: Vec<String> = r
                    .section_y_um
                    .iter()
                    .map(|y| format!("{:.2e}", y - base))
                    .collect();
                println!("section y - y0 (um): {}", d.join(" "));
            }
            println!("{:?}", r.stats);
            println!("{:?}", r.equilibrium);
        }
        Err(e) => println!("error: {e}"),
    }
    println!("wall {:.3} s", t.elapsed().as_secs_f64());
}
