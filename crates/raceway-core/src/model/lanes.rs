//! L lanes of f64 as one value, with element-wise IEEE arithmetic that
//! the compiler turns into SIMD: the cases of a batch
//! ([`crate::model::batch`]) or the balls of one case
//! ([`crate::model::bearing`]). Each lane does exactly the scalar
//! operation, so lane l of a result is bitwise the scalar result on lane l
//! of the inputs. A leaf.

/// Balls per pass of the lone inertial case's ball loop: 8 lanes (one
/// AVX-512 vector, two AVX2 ones, four SSE2 ones); 7 balls fill one pass.
pub(crate) const BALL_CHUNK: usize = 8;

/// (sin x, cos x) for |x| ≤ 0.63 (the largest ball-jitter offset, 3 σ_θ at
/// σ = 10 % and n_b = 3; MODEL.md §11): the Taylor polynomials to x¹³ and
/// x¹⁴, Horner in x², within 1e-15 of libm there (the truncation, x¹⁵/15!
/// and x¹⁶/16!, is below 1e-15; the rest is rounding). Branch-free element-wise IEEE arithmetic, so that a lone ball
/// and a lane of a batch get the same bits; cheaper than a range-reduced
/// sine for these small angles.
#[inline(always)]
pub(crate) fn sin_cos_small<const L: usize>(x: V<L>) -> (V<L>, V<L>) {
    // 1/n! for n = 2 … 14.
    const F2: f64 = 1.0 / 2.0;
    const F3: f64 = 1.0 / 6.0;
    const F4: f64 = 1.0 / 24.0;
    const F5: f64 = 1.0 / 120.0;
    const F6: f64 = 1.0 / 720.0;
    const F7: f64 = 1.0 / 5040.0;
    const F8: f64 = 1.0 / 40320.0;
    const F9: f64 = 1.0 / 362880.0;
    const F10: f64 = 1.0 / 3628800.0;
    const F11: f64 = 1.0 / 39916800.0;
    const F12: f64 = 1.0 / 479001600.0;
    const F13: f64 = 1.0 / 6227020800.0;
    const F14: f64 = 1.0 / 87178291200.0;
    let c = V::<L>::splat;
    let x2 = x * x;
    let sin_poly = c(1.0)
        - x2 * (c(F3) - x2 * (c(F5) - x2 * (c(F7) - x2 * (c(F9) - x2 * (c(F11) - x2 * c(F13))))));
    let cos_poly = c(1.0)
        - x2 * (c(F2)
            - x2 * (c(F4)
                - x2 * (c(F6) - x2 * (c(F8) - x2 * (c(F10) - x2 * (c(F12) - x2 * c(F14)))))));
    (x * sin_poly, cos_poly)
}

/// ⟨δ⟩^{3/2}: δ√δ for δ > 0, else 0. Branch-free: contacts open and close
/// unpredictably, and a mispredicted branch costs more than the sqrt. The
/// select `δ > 0 ? δ : 0` is one `maxpd` (NaN gives 0, as `f64::max` does,
/// and so does −0, whose square-root product is +0 either way).
#[inline(always)]
pub(crate) fn pos_pow15(delta_m: f64) -> f64 {
    let d = if delta_m > 0.0 { delta_m } else { 0.0 };
    d * d.sqrt()
}

/// L lanes of f64 with element-wise IEEE arithmetic: each operation is one
/// short loop, which the compiler turns into SIMD instructions.
#[derive(Clone, Copy, Debug)]
pub(crate) struct V<const L: usize>(pub(crate) [f64; L]);

macro_rules! lane_op {
    ($trait:ident, $method:ident, $op:tt) => {
        impl<const L: usize> std::ops::$trait for V<L> {
            type Output = V<L>;
            #[inline(always)]
            fn $method(self, other: V<L>) -> V<L> {
                self.zip_with(other, |a, b| a $op b)
            }
        }
    };
}
lane_op!(Add, add, +);
lane_op!(Sub, sub, -);
lane_op!(Mul, mul, *);

impl<const L: usize> std::ops::Neg for V<L> {
    type Output = V<L>;
    /// IEEE negation (a sign flip, as the scalar `-x`).
    #[inline(always)]
    fn neg(self) -> V<L> {
        self.map(|x| -x)
    }
}

impl<const L: usize> V<L> {
    /// `x` in every lane.
    #[inline(always)]
    pub(crate) fn splat(x: f64) -> V<L> {
        V([x; L])
    }

    /// The first L values of `src` (at least L long).
    #[inline(always)]
    pub(crate) fn load(src: &[f64]) -> V<L> {
        V(src[..L].try_into().expect("a slice of L values"))
    }

    /// The first L values of `src`, zeros past its end when it is shorter.
    #[inline(always)]
    pub(crate) fn load_padded(src: &[f64]) -> V<L> {
        if src.len() >= L {
            return V::load(src);
        }
        let mut out = [0.0; L];
        let m = src.len().min(L);
        out[..m].copy_from_slice(&src[..m]);
        V(out)
    }

    /// `f` of each lane: one short loop, which the compiler vectorises.
    #[inline(always)]
    pub(crate) fn map(self, f: impl Fn(f64) -> f64) -> V<L> {
        let mut out = self.0;
        for o in &mut out {
            *o = f(*o);
        }
        V(out)
    }

    /// `f` of each pair of lanes.
    #[inline(always)]
    pub(crate) fn zip_with(self, other: V<L>, f: impl Fn(f64, f64) -> f64) -> V<L> {
        let mut out = self.0;
        for (o, &b) in out.iter_mut().zip(&other.0) {
            *o = f(*o, b);
        }
        V(out)
    }

    /// Element-wise division.
    #[inline(always)]
    pub(crate) fn div(self, other: V<L>) -> V<L> {
        self.zip_with(other, |a, b| a / b)
    }

    /// Element-wise [`crate::trig::round_small`].
    #[inline(always)]
    pub(crate) fn round_small(self) -> V<L> {
        self.map(crate::trig::round_small)
    }

    /// `self` where `a == b`, else 0, element-wise.
    #[inline(always)]
    pub(crate) fn where_equal(self, a: V<L>, b: V<L>) -> V<L> {
        let equal = a.zip_with(b, |a, b| if a == b { 1.0 } else { 0.0 });
        self.zip_with(equal, |v, e| if e == 1.0 { v } else { 0.0 })
    }

    /// Element-wise |x|.
    #[inline(always)]
    pub(crate) fn abs(self) -> V<L> {
        self.map(f64::abs)
    }

    /// Element-wise [`f64::max`].
    #[inline(always)]
    pub(crate) fn max(self, other: V<L>) -> V<L> {
        self.zip_with(other, f64::max)
    }

    /// Element-wise ⟨δ⟩^{3/2}, as [`pos_pow15`].
    #[inline(always)]
    pub(crate) fn pos_pow15(self) -> V<L> {
        self.map(pos_pow15)
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn small_sin_cos_match_libm_where_jitter_reaches() {
        let mut worst = 0.0f64;
        for i in -630..=630 {
            let x = i as f64 * 1e-3;
            let (s, c) = super::sin_cos_small(super::V([x]));
            worst = worst
                .max((s.0[0] - x.sin()).abs())
                .max((c.0[0] - x.cos()).abs());
        }
        assert!(worst < 1e-15, "{worst}");
        let (s, c) = super::sin_cos_small(super::V([0.0]));
        assert_eq!((s.0[0], c.0[0]), (0.0, 1.0));
    }
}
