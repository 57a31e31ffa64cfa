//! Rolling kinematics and characteristic frequencies (MODEL.md §2).

use std::f64::consts::PI;

/// Shaft and cage speeds and the bearing's characteristic frequencies, with a
/// stationary outer ring.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub struct Kinematics {
    /// ω_s = 2π N / 60, rad/s.
    pub shaft_speed_rad_s: f64,
    /// ω_c = (ω_s/2)(1 − (d_b/D_p) cos α), rad/s.
    pub cage_speed_rad_s: f64,
    /// f_s = ω_s / 2π, Hz.
    pub shaft_hz: f64,
    /// BPFO = (n_b f_s / 2)(1 − (d_b/D_p) cos α), Hz.
    pub bpfo_hz: f64,
    /// BPFI = (n_b f_s / 2)(1 + (d_b/D_p) cos α), Hz.
    pub bpfi_hz: f64,
    /// FTF = (f_s / 2)(1 − (d_b/D_p) cos α), Hz.
    pub ftf_hz: f64,
    /// BSF = (D_p f_s / (2 d_b))(1 − ((d_b/D_p) cos α)²), Hz.
    pub bsf_hz: f64,
}

impl Kinematics {
    /// Kinematics of a bearing with `n_balls` balls of diameter
    /// `ball_diameter_m` on pitch diameter `pitch_diameter_m`, contact angle
    /// `contact_angle_rad`, shaft at `speed_rpm`.
    pub(crate) fn new(
        n_balls: usize,
        ball_diameter_m: f64,
        pitch_diameter_m: f64,
        contact_angle_rad: f64,
        speed_rpm: f64,
    ) -> Kinematics {
        let shaft_speed_rad_s = 2.0 * PI * speed_rpm / 60.0;
        let shaft_hz = speed_rpm / 60.0;
        let gamma = ball_diameter_m / pitch_diameter_m * contact_angle_rad.cos();
        let n = n_balls as f64;
        Kinematics {
            shaft_speed_rad_s,
            cage_speed_rad_s: 0.5 * shaft_speed_rad_s * (1.0 - gamma),
            shaft_hz,
            bpfo_hz: 0.5 * n * shaft_hz * (1.0 - gamma),
            bpfi_hz: 0.5 * n * shaft_hz * (1.0 + gamma),
            ftf_hz: 0.5 * shaft_hz * (1.0 - gamma),
            bsf_hz: pitch_diameter_m * shaft_hz / (2.0 * ball_diameter_m) * (1.0 - gamma * gamma),
        }
    }
}

impl Kinematics {
    /// The kinematics the balls follow with a cage slip of `slip_percent`
    /// s (MODEL.md §11): ω_c′ = ω_c (1 − s/100), FTF′ = FTF (1 − s/100),
    /// BPFO′ = n_b FTF′, BPFI′ = n_b (f_s − FTF′), BSF′ = BSF (1 − s/100)
    /// (the ball's spin relative to the cage, ω_c (D_p/d_b)(1 + γ), slips
    /// with it). With s = 0, `self` unchanged, bit for bit.
    pub(crate) fn slipped(&self, n_balls: usize, slip_percent: f64) -> Kinematics {
        if slip_percent == 0.0 {
            return *self;
        }
        let keep = 1.0 - slip_percent / 100.0;
        let n = n_balls as f64;
        let ftf_hz = self.ftf_hz * keep;
        Kinematics {
            shaft_speed_rad_s: self.shaft_speed_rad_s,
            cage_speed_rad_s: self.cage_speed_rad_s * keep,
            shaft_hz: self.shaft_hz,
            bpfo_hz: n * ftf_hz,
            bpfi_hz: n * (self.shaft_hz - ftf_hz),
            ftf_hz,
            bsf_hz: self.bsf_hz * keep,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bpfo_matches_model_md() {
        // BPFO / f_s = (7/2)(1 − 17.463/57.5), computed by hand: 2.434_034_78…
        // (MODEL.md quotes 2.43703; its Hz values are rounded to 1 mHz).
        let ratio: f64 = 3.5 * (1.0 - 17.463 / 57.5);
        assert!((ratio - 2.43703).abs() < 1e-5);
        for (rpm, printed_hz) in [
            (300.0, 12.185),
            (600.0, 24.370),
            (900.0, 36.556),
            (1200.0, 48.741),
        ] {
            let k = Kinematics::new(7, 17.463e-3, 57.5e-3, 0.0, rpm);
            assert!(
                (k.bpfo_hz - ratio * rpm / 60.0).abs() < 1e-4,
                "{rpm} rpm: {} Hz",
                k.bpfo_hz
            );
            assert!(
                (k.bpfo_hz - printed_hz).abs() <= 5e-4,
                "{rpm} rpm: {} Hz",
                k.bpfo_hz
            );
        }
    }

    #[test]
    fn frequency_identities() {
        let k = Kinematics::new(9, 12e-3, 60e-3, 0.2, 1750.0);
        // BPFO + BPFI = n_b f_s; BPFO = n_b FTF.
        assert!((k.bpfo_hz + k.bpfi_hz - 9.0 * k.shaft_hz).abs() < 1e-9);
        assert!((k.bpfo_hz - 9.0 * k.ftf_hz).abs() < 1e-9);
        assert!((k.cage_speed_rad_s / (2.0 * PI) - k.ftf_hz).abs() < 1e-9);
    }
}
