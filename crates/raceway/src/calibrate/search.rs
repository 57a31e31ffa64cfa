//! The search, knowing nothing of bearings: a Sobol design over the unit
//! cube shifted by the seed (a Cranley–Patterson rotation), and a
//! Nelder–Mead simplex kept inside the cube by a change of variables.
//! Hand-written:
//! the argmin crate's Nelder–Mead has no bounds, and the whole method is
//! some sixty lines whose every step must be reproducible bit for bit.

use crate::sweep::sample::{Rng, exp, ln, sobol_points};

/// The first `n` points of the `d`-dimensional Sobol sequence, each
/// coordinate shifted by the seed's offset modulo 1 (seed 0: no shift, the
/// sequence itself, starting at the origin), row-major.
pub fn shifted_sobol(n: usize, d: usize, seed: u64) -> Vec<Vec<f64>> {
    let points = sobol_points(n, d);
    let shift: Vec<f64> = if seed == 0 {
        vec![0.0; d]
    } else {
        let mut rng = Rng::new(seed);
        (0..d).map(|_| rng.unit()).collect()
    };
    points
        .chunks(d.max(1))
        .take(n)
        .map(|p| {
            p.iter()
                .zip(&shift)
                .map(|(x, s)| {
                    let y = x + s;
                    if y >= 1.0 { y - 1.0 } else { y }
                })
                .collect()
        })
        .collect()
}

/// What one Nelder–Mead run found.
#[derive(Clone, Debug, PartialEq)]
pub struct Minimum {
    /// The best point, unit coordinates.
    pub x: Vec<f64>,
    /// Its objective.
    pub f: f64,
    /// Evaluations spent.
    pub evaluations: usize,
}

/// Nelder–Mead (reflection 1, expansion 2, contraction ½, shrink ½) from
/// `x0` in the unit cube, the cube's bounds kept by a change of variables:
/// the simplex moves freely in z and f is evaluated at x = fold(z), z
/// reflected back into [0, 1] at each face (a triangle wave; x = z inside
/// the cube). A minimum on a face is reached without the simplex collapsing
/// onto it, as projecting trial points onto the cube does; and unlike Box's
/// x = (1 + sin z)/2 it needs no libm, so every machine takes the same
/// steps. The first simplex steps `step` along each axis. Stops after `budget` evaluations, when `stop()` says so,
/// or when the simplex spans less than `x_tol` of x in every coordinate and
/// its values differ by less than `f_tol`.
pub fn nelder_mead(
    f: &mut dyn FnMut(&[f64]) -> f64,
    x0: &[f64],
    step: f64,
    budget: usize,
    x_tol: f64,
    f_tol: f64,
    stop: &dyn Fn() -> bool,
) -> Minimum {
    let d = x0.len();
    let to_x = |z: &[f64]| -> Vec<f64> { z.iter().map(|z| fold(*z)).collect() };
    let mut evaluations = 0usize;
    let mut eval = |z: &[f64], evaluations: &mut usize| {
        *evaluations += 1;
        f(&to_x(z))
    };
    let start: Vec<f64> = x0.iter().map(|x| x.clamp(0.0, 1.0)).collect();
    let z_step = step;
    let mut simplex: Vec<(Vec<f64>, f64)> = Vec::with_capacity(d + 1);
    let f0 = eval(&start, &mut evaluations);
    simplex.push((start.clone(), f0));
    for j in 0..d {
        let mut z = start.clone();
        z[j] += if start[j] + z_step <= 1.0 {
            z_step
        } else {
            -z_step
        };
        let fz = eval(&z, &mut evaluations);
        simplex.push((z, fz));
    }
    while evaluations < budget && !stop() {
        simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
        let (best, worst) = (simplex[0].1, simplex[d].1);
        let best_x = to_x(&simplex[0].0);
        let size = simplex
            .iter()
            .map(|(z, _)| {
                to_x(z)
                    .iter()
                    .zip(&best_x)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max)
            })
            .fold(0.0, f64::max);
        if size < x_tol && (worst - best).abs() < f_tol {
            break;
        }
        let centroid: Vec<f64> = (0..d)
            .map(|j| simplex[..d].iter().map(|(z, _)| z[j]).sum::<f64>() / d as f64)
            .collect();
        let along = |t: f64| -> Vec<f64> {
            centroid
                .iter()
                .zip(&simplex[d].0)
                .map(|(c, w)| c + t * (c - w))
                .collect()
        };
        let reflected = along(1.0);
        let fr = eval(&reflected, &mut evaluations);
        if fr < simplex[0].1 {
            let expanded = along(2.0);
            let fe = eval(&expanded, &mut evaluations);
            simplex[d] = if fe < fr {
                (expanded, fe)
            } else {
                (reflected, fr)
            };
        } else if fr < simplex[d - 1].1 {
            simplex[d] = (reflected, fr);
        } else {
            let contracted = if fr < simplex[d].1 {
                along(0.5)
            } else {
                along(-0.5)
            };
            let fc = eval(&contracted, &mut evaluations);
            if fc < simplex[d].1.min(fr) {
                simplex[d] = (contracted, fc);
            } else {
                // Shrink towards the best.
                let best_z = simplex[0].0.clone();
                for vertex in simplex.iter_mut().skip(1) {
                    if evaluations >= budget {
                        break;
                    }
                    let z: Vec<f64> = best_z
                        .iter()
                        .zip(&vertex.0)
                        .map(|(b, z)| b + 0.5 * (z - b))
                        .collect();
                    let fz = eval(&z, &mut evaluations);
                    *vertex = (z, fz);
                }
            }
        }
    }
    simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
    let (z, f) = simplex.swap_remove(0);
    Minimum {
        x: to_x(&z),
        f,
        evaluations,
    }
}

/// z reflected into [0, 1]: z itself inside, 2 − z on (1, 2], and so on
/// with period 2 (exact: `rem_euclid` is IEEE remainder arithmetic).
fn fold(z: f64) -> f64 {
    let t = z.rem_euclid(2.0);
    if t <= 1.0 { t } else { 2.0 - t }
}

/// The signal gain that minimises Σ (ln(g^p m) − ln y)² over the fitted
/// entries (p: the feature's power of the gain, m the model at g = 1, y
/// the measurement; entries with m ≤ 0 or p = 0 do not depend on g):
/// ln g = Σ p (ln y − ln m) / Σ p², clamped to [ln g_min, ln g_max] (the
/// objective is a parabola in ln g, so the clamp is the bounded optimum),
/// with the deterministic ln/exp of [`crate::sweep::sample`].
/// None when no entry depends on g.
pub fn best_gain(entries: &[(i32, f64, f64)], min: f64, max: f64) -> Option<f64> {
    let (mut num, mut den) = (0.0, 0.0);
    for &(p, model, measured) in entries {
        if p == 0 || !(model > 0.0 && model.is_finite()) {
            continue;
        }
        let p = f64::from(p);
        num += p * (ln(measured) - ln(model));
        den += p * p;
    }
    (den > 0.0).then(|| exp(num / den).clamp(min, max))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nelder_mead_finds_a_quadratic_minimum_inside_the_cube() {
        let target = [0.3, 0.7, 0.55];
        let mut f = |x: &[f64]| {
            x.iter()
                .zip(&target)
                .enumerate()
                .map(|(i, (a, b))| (i + 1) as f64 * (a - b).powi(2))
                .sum()
        };
        let m = nelder_mead(&mut f, &[0.9, 0.1, 0.2], 0.1, 2000, 1e-9, 1e-16, &|| false);
        for (x, t) in m.x.iter().zip(&target) {
            assert!((x - t).abs() < 1e-6, "{:?}", m.x);
        }
        assert!(m.f < 1e-12 && m.evaluations <= 2000, "{m:?}");
    }

    #[test]
    fn nelder_mead_stays_in_the_cube_and_finds_a_minimum_on_its_face() {
        // The unconstrained minimum is at x = 1.4: the bounded one is x = 1.
        let f = |x: &[f64]| (x[0] - 1.4).powi(2) + (x[1] - 0.2).powi(2);
        let mut outside = false;
        let mut g = |x: &[f64]| {
            outside |= x.iter().any(|v| !(0.0..=1.0).contains(v));
            f(x)
        };
        let m = nelder_mead(&mut g, &[0.5, 0.5], 0.1, 1000, 1e-9, 1e-16, &|| false);
        assert!(!outside);
        assert!(
            (m.x[0] - 1.0).abs() < 1e-6 && (m.x[1] - 0.2).abs() < 1e-6,
            "{m:?}"
        );
    }

    #[test]
    fn nelder_mead_keeps_to_its_budget_and_its_stop() {
        let mut calls = 0;
        let mut f = |x: &[f64]| {
            calls += 1;
            x[0].sin() + x[1].cos()
        };
        let m = nelder_mead(&mut f, &[0.5, 0.5], 0.1, 17, 0.0, 0.0, &|| false);
        assert!(m.evaluations <= 17 + 2, "{m:?}");
        assert_eq!(calls, m.evaluations);
        let m = nelder_mead(&mut |x| x[0], &[0.5, 0.5], 0.1, 1000, 0.0, 0.0, &|| true);
        assert_eq!(m.evaluations, 3, "the first simplex only");
    }

    #[test]
    fn the_best_gain_is_the_closed_form_least_squares_one() {
        // Model at g = 1 is exactly measured / 3 (amplitude) and / 9
        // (squared): g = 3. A frequency entry (p = 0) is ignored.
        let entries = [
            (1, 0.1, 0.3),
            (2, 0.02, 0.18),
            (0, 50.0, 49.0),
            (1, 2.0, 6.0),
        ];
        let g = best_gain(&entries, 0.01, 100.0).unwrap();
        assert!((g - 3.0).abs() < 1e-12, "{g}");
        assert_eq!(best_gain(&entries, 0.01, 2.0), Some(2.0), "clamped");
        assert_eq!(best_gain(&[(0, 1.0, 2.0)], 0.1, 10.0), None);
    }

    #[test]
    fn the_shifted_design_is_the_sobol_sequence_moved_and_wrapped() {
        let plain = shifted_sobol(8, 2, 0);
        assert_eq!(plain[0], vec![0.0, 0.0]);
        assert_eq!(plain[1], vec![0.5, 0.5]);
        let shifted = shifted_sobol(8, 2, 7);
        // plain[0] is the origin, so shifted[0] is the shift itself.
        let shift = shifted[0].clone();
        assert!(shift.iter().any(|s| *s > 0.0));
        for (p, s) in plain.iter().zip(&shifted) {
            for ((a, b), t) in p.iter().zip(s).zip(&shift) {
                assert!((0.0..1.0).contains(b));
                assert!(((b - a).rem_euclid(1.0) - t).abs() < 1e-12, "{p:?} {s:?}");
            }
        }
        assert_eq!(shifted, shifted_sobol(8, 2, 7), "deterministic");
    }
}
