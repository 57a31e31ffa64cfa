//! Both ball models against MODEL.md §5 written out literally, one ball at
//! a time (a test module apart, since it imports both models).

#[cfg(test)]
mod tests {
    use std::f64::consts::PI;

    use crate::model::bearing::InertialBearing;
    use crate::model::defect::{Defect, DefectPath, DefectProfile};
    use crate::model::massless::MasslessBearing;
    use crate::model::params::CaseSpec;
    use crate::model::params::{BallModel, CaseParams};
    use crate::solve::ode::OdeSystem;

    /// MODEL.md §5 written out literally, one ball at a time.
    fn literal_rhs(p: &CaseParams, t: f64, y: &[f64]) -> Vec<f64> {
        let s = p.spec();
        let n = s.n_balls;
        let h = p.hertz();
        let k = p.kinematics();
        let defect = Defect::new(
            s.defect_profile,
            s.defect_amplitude_m,
            s.defect_arc_rad,
            s.defect_waves,
        );
        let fc = s.ball_mass_kg * s.pitch_diameter_m / 2.0 * k.cage_speed_rad_s.powi(2);
        let fu = s.rotor_mass_kg * s.unbalance_eccentricity_m * k.shaft_speed_rad_s.powi(2);
        let pos = |d: f64| if d > 0.0 { d.powf(1.5) } else { 0.0 };
        let mut dy = vec![0.0; y.len()];
        let (mut fx, mut fy) = (0.0, 0.0);
        for j in 0..n {
            let theta =
                s.defect_center_rad + 2.0 * PI * j as f64 / n as f64 + k.cage_speed_rad_s * t;
            let w = defect.depth_at_angle(theta, s.defect_center_rad);
            let r = y[0] * theta.cos() + y[1] * theta.sin();
            let q = match s.balls {
                BallModel::Inertial => {
                    let u = y[4 + j];
                    let qi = h.inner_n_per_m15 * pos(r - u - s.radial_clearance_m / 4.0);
                    let qo = h.outer_n_per_m15 * pos(u - s.radial_clearance_m / 4.0 - w);
                    dy[4 + j] = y[4 + n + j];
                    dy[4 + n + j] =
                        (qi - qo + fc - s.ball_damping_ns_per_m * y[4 + n + j]) / s.ball_mass_kg;
                    qi
                }
                BallModel::Massless => h.series_n_per_m15 * pos(r - s.radial_clearance_m / 2.0 - w),
            };
            fx -= q * theta.cos();
            fy -= q * theta.sin();
        }
        let ws = k.shaft_speed_rad_s * t;
        dy[0] = y[2];
        dy[1] = y[3];
        dy[2] = (fx - s.inner_damping_ns_per_m * y[2] + fu * ws.cos()) / s.shaft_mass_kg;
        dy[3] = (fy - s.inner_damping_ns_per_m * y[3] + s.load_n + fu * ws.sin()) / s.shaft_mass_kg;
        dy
    }

    #[test]
    fn rhs_matches_the_literal_equations() {
        let mut rand = crate::test_util::uniform(0x2545_f491_4f6c_dd1du64);
        for (n, balls, profile, center_deg, alpha) in [
            (7, BallModel::Inertial, DefectProfile::Sine, 90.0, 0.0),
            (7, BallModel::Massless, DefectProfile::Sine, 30.0, 0.0),
            (9, BallModel::Inertial, DefectProfile::Flat, -45.0, 0.3),
            (20, BallModel::Inertial, DefectProfile::Sine, 200.0, 0.0),
            (40, BallModel::Massless, DefectProfile::Flat, 0.0, 0.1),
        ] {
            let mut spec = CaseSpec::paper_table1(1100.0);
            spec.n_balls = n;
            spec.balls = balls;
            spec.defect_profile = profile;
            spec.defect_center_rad = f64::to_radians(center_deg);
            spec.contact_angle_rad = alpha;
            spec.defect_arc_rad = (2.0 * PI / n as f64).min(15f64.to_radians());
            spec.defect_path = DefectPath::Pointwise;
            if n > 10 {
                spec.ball_diameter_m = 4e-3;
            }
            let params = CaseParams::new(spec).unwrap();
            let dim = match balls {
                BallModel::Inertial => 4 + 2 * n,
                BallModel::Massless => 4,
            };
            let mut dy = vec![0.0; dim];
            for _ in 0..2000 {
                let t = rand() * 0.5;
                let mut y: Vec<f64> = (0..dim).map(|_| (rand() - 0.5) * 4e-5).collect();
                y[1] += 2e-5;
                for v in &mut y[2..4] {
                    *v *= 1e3;
                }
                match balls {
                    BallModel::Inertial => InertialBearing::new(&params).rhs(t, &y, &mut dy),
                    BallModel::Massless => MasslessBearing::new(&params).rhs(t, &y, &mut dy),
                }
                let expected = literal_rhs(&params, t, &y);
                for (i, (a, b)) in dy.iter().zip(&expected).enumerate() {
                    let scale = expected.iter().fold(1.0f64, |m, v| m.max(v.abs()));
                    assert!(
                        (a - b).abs() <= 1e-9 * scale,
                        "n={n} {balls:?} t={t} component {i}: {a} vs {b}"
                    );
                }
            }
        }
    }
}
