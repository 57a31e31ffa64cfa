//! The signal path beyond the bearing (MODEL.md §9): the housing's mount
//! and a mounted accelerometer's resonance, as the small laws the models
//! (scalar and batched) evaluate. A leaf: imports nothing of the model.

/// The housing's mass and mount (MODEL.md §9).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct HousingMount {
    pub(crate) mass_kg: f64,
    pub(crate) inv_mass_per_kg: f64,
    pub(crate) stiffness_n_per_m: f64,
    pub(crate) damping_ns_per_m: f64,
}

impl HousingMount {
    /// The housing's static deflection under the load W along +y, m:
    /// W/k_h (0 for a free housing, k_h = 0).
    pub(crate) fn static_deflection_m(&self, load_n: f64) -> f64 {
        if self.stiffness_n_per_m > 0.0 {
            load_n / self.stiffness_n_per_m
        } else {
            0.0
        }
    }

    /// Housing acceleration from the force `f` of the bearing on it (one
    /// axis), N: (f + c_s (v − v_h) − k_h x_h − c_h v_h) / m_h, with
    /// `ring_damping_n` = c_s (v − v_h).
    #[inline(always)]
    pub(crate) fn accel(&self, f_n: f64, ring_damping_n: f64, x_h: f64, v_h: f64) -> f64 {
        (f_n + ring_damping_n - self.stiffness_n_per_m * x_h - self.damping_ns_per_m * v_h)
            * self.inv_mass_per_kg
    }
}

/// A mounted accelerometer's resonance (MODEL.md §9).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct SensorDynamics {
    /// ω_r², s⁻².
    pub(crate) omega_sq_per_s2: f64,
    /// 2 ζ_r ω_r, s⁻¹.
    pub(crate) two_zeta_omega_per_s: f64,
}

impl SensorDynamics {
    /// z̈ = −ω_r² (z − y_b) − 2 ζ_r ω_r (ż − ẏ_b), m/s², for the sensor's
    /// (z, ż) on a body at (y_b, ẏ_b) (one axis).
    #[inline(always)]
    pub(crate) fn accel(&self, z: f64, z_dot: f64, body: f64, body_dot: f64) -> f64 {
        -self.omega_sq_per_s2 * (z - body) - self.two_zeta_omega_per_s * (z_dot - body_dot)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    /// MODEL.md §9's sensor driven by a body moving as a pure sine
    /// y_b = A sin ωt: the recorded z̈ over the body's ÿ_b is 1 ± 1 % well
    /// below f_r and 1/(2ζ_r) ± 2 % at f_r (steady state, RK4 on (z, ż)).
    #[test]
    fn sensor_resonance_passes_low_frequencies_and_amplifies_at_f_r() {
        let (f_r, zeta) = (5000.0, 0.05);
        let w_r = 2.0 * PI * f_r;
        let sensor = SensorDynamics {
            omega_sq_per_s2: w_r * w_r,
            two_zeta_omega_per_s: 2.0 * zeta * w_r,
        };
        let ratio = |f: f64| {
            let w = 2.0 * PI * f;
            let amp = 1e-6;
            let body = |t: f64| (amp * (w * t).sin(), amp * w * (w * t).cos());
            let deriv = |t: f64, z: [f64; 2]| {
                let (yb, vb) = body(t);
                [z[1], sensor.accel(z[0], z[1], yb, vb)]
            };
            let h = 1.0 / (f.max(f_r) * 400.0);
            let settle = 40.0 / (zeta * w_r) + 5.0 / f;
            let (mut t, mut z) = (0.0, [0.0, amp * w]);
            let mut peak: f64 = 0.0;
            while t < settle + 3.0 / f {
                let k1 = deriv(t, z);
                let k2 = deriv(
                    t + h / 2.0,
                    [z[0] + h / 2.0 * k1[0], z[1] + h / 2.0 * k1[1]],
                );
                let k3 = deriv(
                    t + h / 2.0,
                    [z[0] + h / 2.0 * k2[0], z[1] + h / 2.0 * k2[1]],
                );
                let k4 = deriv(t + h, [z[0] + h * k3[0], z[1] + h * k3[1]]);
                for c in 0..2 {
                    z[c] += h / 6.0 * (k1[c] + 2.0 * k2[c] + 2.0 * k3[c] + k4[c]);
                }
                t += h;
                if t > settle {
                    peak = peak.max(deriv(t, z)[1].abs());
                }
            }
            peak / (amp * w * w)
        };
        let low = ratio(f_r / 20.0);
        assert!((low - 1.0).abs() < 0.01, "well below f_r: {low}");
        let at = ratio(f_r);
        let expected = 1.0 / (2.0 * zeta);
        assert!(
            (at - expected).abs() < 0.02 * expected,
            "at f_r: {at} vs {expected}"
        );
    }
}
