//! Conserved quantities of the inertial model, for the conservation tests
//! (MODEL.md §5, §9): energy and linear momentum.

use crate::model::bearing::InertialBearing;

impl InertialBearing {
    /// Total mechanical energy of the undamped, unforced system (J):
    /// ½m_s(ẋ²+ẏ²) + ½m_b Σ v_r,j² + Σ(2/5)(K_i⟨δ_i⟩^{5/2} + K_o⟨δ_o⟩^{5/2}) − W y − F_c Σu_j,
    /// with a pedestal also ½m_h(ẋ_h²+ẏ_h²) + ½k_h(x_h²+y_h²), where
    /// v_r,j = ẋ_h cos θ_j + ẏ_h sin θ_j + u̇_j is ball j's radial velocity
    /// (the balls are radial degrees of freedom only). Conserved only when
    /// every damping is 0, F_u = 0 and the cage is held still.
    pub fn energy_j(&self, t_s: f64, y: &[f64]) -> f64 {
        let n = self.common.n_balls();
        let c = &self.common;
        let (mut cos_t, mut sin_t) = (vec![0.0; n], vec![0.0; n]);
        let (mut depth, mut inner) = (vec![0.0; n], vec![0.0; n]);
        c.ball_geometry(t_s, &mut cos_t, &mut sin_t, &mut depth, Some(&mut inner));
        let (h0, _, _) = c.layout(2 * n);
        let (xh, yh, vxh, vyh) = match c.housing {
            Some(_) => (y[h0], y[h0 + 1], y[h0 + 2], y[h0 + 3]),
            None => (0.0, 0.0, 0.0, 0.0),
        };
        let (u, v) = y[4..4 + 2 * n].split_at(n);
        let mut e = 0.5 * c.shaft_mass_kg * (y[2] * y[2] + y[3] * y[3]) - c.load_n * y[1];
        if let Some(h) = &c.housing {
            e += 0.5 * h.mass_kg * (vxh * vxh + vyh * vyh)
                + 0.5 * h.stiffness_n_per_m * (xh * xh + yh * yh);
        }
        for j in 0..n {
            let (ct, st) = (cos_t[j], sin_t[j]);
            let r = (y[0] - xh) * ct + (y[1] - yh) * st;
            let di = r - u[j] - self.quarter_clearance_m - inner[j];
            let d_o = u[j] - self.quarter_clearance_m - depth[j];
            let p = |k: f64, d: f64| {
                if d > 0.0 {
                    0.4 * k * d * d * d.sqrt()
                } else {
                    0.0
                }
            };
            let v_radial = vxh * ct + vyh * st + v[j];
            e += 0.5 * self.ball_mass_kg * v_radial * v_radial
                + p(self.inner_k, di)
                + p(self.outer_k, d_o)
                - self.centrifugal_force_n * u[j];
        }
        e
    }

    /// Linear momentum of ring, housing and balls (N·s), x and y:
    /// m_s ẋ + m_h ẋ_h + Σ_j m_b (ẋ_h cos θ_j + ẏ_h sin θ_j + u̇_j) cos θ_j,
    /// and its y twin with sin θ_j. Conserved with no mount stiffness, no
    /// external force (W = F_u = 0), no damping to the ground (c_h = 0) and
    /// the cage held still.
    pub fn momentum_ns(&self, t_s: f64, y: &[f64]) -> (f64, f64) {
        let n = self.common.n_balls();
        let c = &self.common;
        let (mut cos_t, mut sin_t) = (vec![0.0; n], vec![0.0; n]);
        let mut depth = vec![0.0; n];
        c.ball_geometry(t_s, &mut cos_t, &mut sin_t, &mut depth, None);
        let (h0, _, _) = c.layout(2 * n);
        let (vxh, vyh, mh) = match &c.housing {
            Some(h) => (y[h0 + 2], y[h0 + 3], h.mass_kg),
            None => (0.0, 0.0, 0.0),
        };
        let mut px = c.shaft_mass_kg * y[2] + mh * vxh;
        let mut py = c.shaft_mass_kg * y[3] + mh * vyh;
        for j in 0..n {
            let v_radial = vxh * cos_t[j] + vyh * sin_t[j] + y[4 + n + j];
            px += self.ball_mass_kg * v_radial * cos_t[j];
            py += self.ball_mass_kg * v_radial * sin_t[j];
        }
        (px, py)
    }
}
