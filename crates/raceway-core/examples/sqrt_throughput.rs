//! The square root's throughput per f64 at 256 and 512 bits: the Hertz law
//! ⟨δ⟩^{3/2} = δ√δ takes 14 of them per case-evaluation of the paper's
//! bearing (7 balls, two contacts), the floor under a batched case's cost.
//! `cargo run --release -p raceway-core --example sqrt_throughput`.
use std::time::Instant;

/// n rounds of L independent δ√δ, accumulated (the square roots are off
/// the loop-carried chains, so their throughput bounds the loop).
#[inline(always)]
fn rounds<const L: usize>(n: usize) -> f64 {
    let mut x = [0.0f64; L];
    for (i, v) in x.iter_mut().enumerate() {
        *v = 1.0 + i as f64 * 1e-3;
    }
    let mut acc = [0.0f64; L];
    for _ in 0..n {
        for l in 0..L {
            let d = x[l];
            acc[l] += d * d.sqrt();
            x[l] = d + 1e-9;
        }
    }
    acc.iter().sum()
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn zmm(n: usize) -> f64 {
    rounds::<8>(n) + rounds::<8>(n)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn ymm(n: usize) -> f64 {
    rounds::<4>(n) + rounds::<4>(n)
}

#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code)]
fn main() {
    let n = 50_000_000;
    let per = |s: f64, lanes: f64| s * 1e9 / (2.0 * n as f64 * lanes);
    for _ in 0..3 {
        if std::arch::is_x86_feature_detected!("avx512f") {
            let t = Instant::now();
            // SAFETY: AVX-512F was just detected.
            let a = unsafe { zmm(n) };
            println!(
                "512-bit: {:.2} ns per square root ({a:.3e})",
                per(t.elapsed().as_secs_f64(), 8.0)
            );
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            let t = Instant::now();
            // SAFETY: AVX2 was just detected.
            let b = unsafe { ymm(n) };
            println!(
                "256-bit: {:.2} ns per square root ({b:.3e})",
                per(t.elapsed().as_secs_f64(), 4.0)
            );
        }
    }
}

#[cfg(not(target_arch = "x86_64"))]
fn main() {
    println!("x86-64 only");
}
