//! A fast `sin_cos` for the hot loop.
//!
//! The right-hand side needs (sin, cos) of ω_c t and ω_s t at every
//! evaluation; libm's `sincos` costs about 14 ns each on the reference
//! machine, a quarter of the whole evaluation. This is fdlibm's algorithm
//! without its huge-argument path: Cody–Waite reduction by π/2 in three
//! parts (exact for |x| < 2^19·π/2), then the fdlibm minimax kernels on
//! [−π/4, π/4]. Arguments beyond [`FAST_LIMIT`] fall back to libm. The error
//! is within a few ulp of the correctly rounded result (tested against libm).

/// Largest |x| handled by the fast path.
pub(crate) const FAST_LIMIT: f64 = 1.0e5;

#[allow(clippy::excessive_precision)]
const PIO2_1: f64 = 1.570_796_326_734_125_614_17e+00;
#[allow(clippy::excessive_precision)]
const PIO2_2: f64 = 6.077_100_506_303_965_976_60e-11;
#[allow(clippy::excessive_precision)]
const PIO2_2T: f64 = 2.022_266_248_795_950_631_54e-21;
const INV_PIO2: f64 = std::f64::consts::FRAC_2_PI;

#[allow(clippy::excessive_precision)]
const S1: f64 = -1.666_666_666_666_663_243_48e-01;
#[allow(clippy::excessive_precision)]
const S2: f64 = 8.333_333_333_322_489_461_24e-03;
#[allow(clippy::excessive_precision)]
const S3: f64 = -1.984_126_982_985_794_931_34e-04;
#[allow(clippy::excessive_precision)]
const S4: f64 = 2.755_731_370_707_006_767_89e-06;
#[allow(clippy::excessive_precision)]
const S5: f64 = -2.505_076_025_340_686_341_95e-08;
#[allow(clippy::excessive_precision)]
const S6: f64 = 1.589_690_995_211_550_102_21e-10;

#[allow(clippy::excessive_precision)]
const C1: f64 = 4.166_666_666_666_660_190_37e-02;
#[allow(clippy::excessive_precision)]
const C2: f64 = -1.388_888_888_887_410_957_49e-03;
#[allow(clippy::excessive_precision)]
const C3: f64 = 2.480_158_728_947_672_941_78e-05;
#[allow(clippy::excessive_precision)]
const C4: f64 = -2.755_731_435_139_066_330_35e-07;
#[allow(clippy::excessive_precision)]
const C5: f64 = 2.087_572_321_298_174_827_90e-09;
#[allow(clippy::excessive_precision)]
const C6: f64 = -1.135_964_755_778_819_482_65e-11;

/// 1.5 × 2^52: adding it to |x| < 2^51 leaves x rounded to an integer in
/// the low mantissa bits.
const ROUNDING_MAGIC: f64 = 6_755_399_441_055_744.0;

/// x rounded to a nearest whole number (ties to even), for |x| < 2^51.
/// `f64::round` is a libm call on the x86-64 baseline (no SSE4.1
/// `roundsd`), about 50 instructions, and `as i64` a saturating
/// conversion; this is two additions.
#[inline(always)]
pub(crate) fn round_small(x: f64) -> f64 {
    (x + ROUNDING_MAGIC) - ROUNDING_MAGIC
}

/// (sin x, cos x).
#[inline]
pub(crate) fn sin_cos(x: f64) -> (f64, f64) {
    if x.is_nan() || x.abs() >= FAST_LIMIT {
        return x.sin_cos();
    }
    let Reduced { shifted, s, c, .. } = reduce(x);
    // k mod 4 from the low mantissa bits (two's complement-like for k < 0).
    match shifted.to_bits() & 3 {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    }
}

/// (sin x, cos x) of each lane, bitwise the scalar [`sin_cos`] of each:
/// the same reduction and kernels, with the quadrant chosen by selects
/// instead of a `match`, so that the lanes vectorise. Lanes outside the
/// fast range, or NaN, send the whole call to the scalar path.
#[inline(always)]
pub(crate) fn sin_cos_lanes<const L: usize>(x: [f64; L]) -> ([f64; L], [f64; L]) {
    let mut out_s = [0.0; L];
    let mut out_c = [0.0; L];
    if x.iter().any(|v| v.is_nan() || v.abs() >= FAST_LIMIT) {
        for ((s, c), &v) in out_s.iter_mut().zip(&mut out_c).zip(&x) {
            (*s, *c) = sin_cos(v);
        }
        return (out_s, out_c);
    }
    for ((os, oc), &x) in out_s.iter_mut().zip(&mut out_c).zip(&x) {
        let Reduced { k, s, c, .. } = reduce(x);
        // k mod 4 as a float: with k = 4m + q, (k − 1.5)/4 = m + (q − 1.5)/4
        // rounds to m (no ties), so q = k − 4m exactly; the same quadrant
        // as the scalar path's low mantissa bits, without 64-bit integer
        // compares (which SSE2 lacks).
        let quadrant = k - 4.0 * round_small((k - 1.5) * 0.25);
        // Quadrants 0..3 give (s, c), (c, −s), (−s, −c), (−c, s).
        let odd = (quadrant == 1.0) | (quadrant == 3.0);
        let (a, b) = if odd { (c, s) } else { (s, c) };
        *os = if quadrant >= 2.0 { -a } else { a };
        *oc = if (quadrant == 1.0) | (quadrant == 2.0) {
            -b
        } else {
            b
        };
    }
    (out_s, out_c)
}

/// x reduced by π/2 and the kernels on the remainder.
struct Reduced {
    /// x·(2/π) plus [`ROUNDING_MAGIC`]: k in its low mantissa bits.
    shifted: f64,
    /// k = round(x·2/π).
    k: f64,
    /// sin and cos of r = x − k·π/2.
    s: f64,
    c: f64,
}

/// Cody–Waite reduction by π/2 in three parts and the fdlibm kernels on
/// [−π/4, π/4], for |x| < [`FAST_LIMIT`]; branch-free.
#[inline(always)]
fn reduce(x: f64) -> Reduced {
    let shifted = x * INV_PIO2 + ROUNDING_MAGIC;
    let k = shifted - ROUNDING_MAGIC;
    let r = ((x - k * PIO2_1) - k * PIO2_2) - k * PIO2_2T;
    let z = r * r;
    let s = r + r * z * (S1 + z * (S2 + z * (S3 + z * (S4 + z * (S5 + z * S6)))));
    let hz = 0.5 * z;
    let w = 1.0 - hz;
    let c =
        w + (((1.0 - w) - hz) + z * z * (C1 + z * (C2 + z * (C3 + z * (C4 + z * (C5 + z * C6))))));
    Reduced { shifted, k, s, c }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_small_matches_round() {
        for x in [
            0.0,
            0.49,
            0.51,
            -0.51,
            1.4,
            -2.6,
            1e6 + 0.25,
            -123_456.499_999,
            4.5e14 + 1.0,
        ] {
            assert_eq!(round_small(x), x.round(), "{x}");
        }
        // Ties go to even.
        assert_eq!(round_small(0.5), 0.0);
        assert_eq!(round_small(1.5), 2.0);
        assert_eq!(round_small(-2.5), -2.0);
    }

    #[test]
    fn matches_libm_to_a_few_ulp() {
        let mut worst: f64 = 0.0;
        let mut x = -2000.0f64;
        while x < 2000.0 {
            let (s, c) = sin_cos(x);
            let (s0, c0) = x.sin_cos();
            worst = worst.max((s - s0).abs()).max((c - c0).abs());
            x += 0.000_731_3;
        }
        assert!(worst < 4.0 * f64::EPSILON, "worst absolute error {worst:e}");
        for x in [
            0.0,
            1e-300,
            -1e-8,
            std::f64::consts::FRAC_PI_4,
            99_999.0,
            3e5,
            f64::NAN,
        ] {
            let (s, c) = sin_cos(x);
            let (s0, c0) = x.sin_cos();
            assert!(
                (s - s0).abs() <= 4e-16 * (1.0 + x.abs() * 1e-11) || (s.is_nan() && s0.is_nan())
            );
            assert!(
                (c - c0).abs() <= 4e-16 * (1.0 + x.abs() * 1e-11) || (c.is_nan() && c0.is_nan())
            );
        }
    }

    #[test]
    fn lanes_are_bitwise_the_scalar_call() {
        let mut x = -3000.0f64;
        while x < 3000.0 {
            let lanes = [x, x + 0.37, -x * 0.5 + 1e-3, x * 1.0001];
            let (s, c) = sin_cos_lanes(lanes);
            for l in 0..4 {
                let (s0, c0) = sin_cos(lanes[l]);
                assert_eq!(s[l].to_bits(), s0.to_bits(), "sin {}", lanes[l]);
                assert_eq!(c[l].to_bits(), c0.to_bits(), "cos {}", lanes[l]);
            }
            x += 0.123_457;
        }
        // One lane out of the fast range sends all to the scalar path.
        let (s, c) = sin_cos_lanes([1.0, 2e5, f64::NAN, -4.0]);
        assert_eq!((s[0], c[0]), sin_cos(1.0));
        assert_eq!((s[1], c[1]), 2e5f64.sin_cos());
        assert!(s[2].is_nan() && c[2].is_nan());
        assert_eq!((s[3], c[3]), sin_cos(-4.0));
    }
}
