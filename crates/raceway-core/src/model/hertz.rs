//! Hertz point-contact constants from geometry (MODEL.md §3; Hamrock–Brewe
//! approximations as in Harris & Kotzalas).

use std::f64::consts::PI;

/// Load–deflection constants K of Q = K δ^{3/2}, N/m^{3/2}.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct HertzConstants {
    /// Ball–inner-race contact, N/m^1.5.
    pub inner_n_per_m15: f64,
    /// Ball–outer-race contact, N/m^1.5.
    pub outer_n_per_m15: f64,
    /// Inner and outer in series (massless ball):
    /// K = (K_i^{−2/3} + K_o^{−2/3})^{−3/2}, N/m^1.5.
    pub series_n_per_m15: f64,
}

/// K = π k E' √(2ƐR/9) / 𝔉^{3/2} for one contact with rolling-direction
/// radius `rx_m` and transverse radius `ry_m` (both of the ball–race pair),
/// reduced modulus `e_prime_pa` = E/(1 − ν²).
///
/// 1/R = 1/R_x + 1/R_y; a_r = R_y/R_x; k = 1.0339 a_r^0.636;
/// Ɛ = 1.0003 + 0.5968/a_r; 𝔉 = 1.5277 + 0.6023 ln a_r.
pub(crate) fn contact_constant(rx_m: f64, ry_m: f64, e_prime_pa: f64) -> f64 {
    let r = 1.0 / (1.0 / rx_m + 1.0 / ry_m);
    let ar = ry_m / rx_m;
    let k = 1.0339 * ar.powf(0.636);
    let eps = 1.0003 + 0.5968 / ar;
    let frak = 1.5277 + 0.6023 * ar.ln();
    PI * k * e_prime_pa * (2.0 * eps * r / 9.0).sqrt() / frak.powf(1.5)
}

impl HertzConstants {
    /// Constants of a ball of diameter `ball_diameter_m` on pitch diameter
    /// `pitch_diameter_m` with contact angle `contact_angle_rad`, groove
    /// curvature ratios f_i, f_o, steel of modulus E and Poisson ratio ν.
    ///
    /// Inner: R_x = d_b(D_p − d_b cos α)/(2 D_p); outer: R_x = d_b(D_p + d_b cos α)/(2 D_p);
    /// R_y = f d_b / (2f − 1).
    pub(crate) fn from_geometry(
        ball_diameter_m: f64,
        pitch_diameter_m: f64,
        contact_angle_rad: f64,
        groove_curvature_inner: f64,
        groove_curvature_outer: f64,
        youngs_modulus_pa: f64,
        poisson_ratio: f64,
    ) -> HertzConstants {
        let db = ball_diameter_m;
        let dp = pitch_diameter_m;
        let c = contact_angle_rad.cos();
        let e_prime = youngs_modulus_pa / (1.0 - poisson_ratio * poisson_ratio);
        let rx_inner = db * (dp - db * c) / (2.0 * dp);
        let rx_outer = db * (dp + db * c) / (2.0 * dp);
        let ry = |f: f64| f * db / (2.0 * f - 1.0);
        let ki = contact_constant(rx_inner, ry(groove_curvature_inner), e_prime);
        let ko = contact_constant(rx_outer, ry(groove_curvature_outer), e_prime);
        let series = (ki.powf(-2.0 / 3.0) + ko.powf(-2.0 / 3.0)).powf(-1.5);
        HertzConstants {
            inner_n_per_m15: ki,
            outer_n_per_m15: ko,
            series_n_per_m15: series,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_match_model_md() {
        let h = HertzConstants::from_geometry(17.463e-3, 57.5e-3, 0.0, 0.52, 0.52, 208e9, 0.3);
        let rel = |a: f64, b: f64| (a - b).abs() / b;
        assert!(
            rel(h.inner_n_per_m15, 3.801e10) < 1e-3,
            "K_i = {:e}",
            h.inner_n_per_m15
        );
        assert!(
            rel(h.outer_n_per_m15, 4.083e10) < 1e-3,
            "K_o = {:e}",
            h.outer_n_per_m15
        );
        assert!(
            rel(h.series_n_per_m15, 1.392e10) < 1e-3,
            "K = {:e}",
            h.series_n_per_m15
        );
    }

    #[test]
    fn series_deflections_add() {
        // Under the same load Q, δ = δ_i + δ_o with δ = (Q/K)^{2/3}.
        let h = HertzConstants::from_geometry(10e-3, 50e-3, 0.1, 0.515, 0.53, 200e9, 0.29);
        let q: f64 = 500.0;
        let d = |k: f64| (q / k).powf(2.0 / 3.0);
        let sum = d(h.inner_n_per_m15) + d(h.outer_n_per_m15);
        assert!((sum - d(h.series_n_per_m15)).abs() / sum < 1e-12);
    }
}
