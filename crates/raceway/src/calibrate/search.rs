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
    let mut simplex = Simplex::around(f, x0, step);
    while simplex.evaluations < budget && !stop() {
        simplex.sort();
        if simplex.converged(x_tol, f_tol) {
            break;
        }
        simplex.step(budget);
    }
    simplex.sort();
    let (z, f) = simplex.vertices.swap_remove(0);
    Minimum {
        x: unfold(&z),
        f,
        evaluations: simplex.evaluations,
    }
}

/// The points of z at which f is evaluated: each coordinate folded into
/// the unit cube.
fn unfold(z: &[f64]) -> Vec<f64> {
    z.iter().map(|z| fold(*z)).collect()
}

/// A Nelder–Mead simplex in z: d + 1 vertices with their values, and the
/// evaluations spent.
struct Simplex<'f> {
    f: &'f mut dyn FnMut(&[f64]) -> f64,
    vertices: Vec<(Vec<f64>, f64)>,
    evaluations: usize,
}

impl<'f> Simplex<'f> {
    /// The first simplex: `x0` clamped into the cube, and one vertex
    /// `step` along each axis (back, where that would leave the cube).
    fn around(f: &'f mut dyn FnMut(&[f64]) -> f64, x0: &[f64], step: f64) -> Simplex<'f> {
        let d = x0.len();
        let mut simplex = Simplex {
            f,
            vertices: Vec::with_capacity(d + 1),
            evaluations: 0,
        };
        let start: Vec<f64> = x0.iter().map(|x| x.clamp(0.0, 1.0)).collect();
        let f0 = simplex.eval(&start);
        simplex.vertices.push((start.clone(), f0));
        for j in 0..d {
            let mut z = start.clone();
            z[j] += if start[j] + step <= 1.0 { step } else { -step };
            let fz = simplex.eval(&z);
            simplex.vertices.push((z, fz));
        }
        simplex
    }

    /// f at the folded `z`, counted.
    fn eval(&mut self, z: &[f64]) -> f64 {
        self.evaluations += 1;
        (self.f)(&unfold(z))
    }

    /// The vertices from best to worst.
    fn sort(&mut self) {
        self.vertices.sort_by(|a, b| a.1.total_cmp(&b.1));
    }

    /// The (sorted) simplex spans less than `x_tol` of x in every
    /// coordinate and its values differ by less than `f_tol`.
    fn converged(&self, x_tol: f64, f_tol: f64) -> bool {
        let d = self.vertices.len() - 1;
        let (best, worst) = (self.vertices[0].1, self.vertices[d].1);
        let best_x = unfold(&self.vertices[0].0);
        let size = self
            .vertices
            .iter()
            .map(|(z, _)| {
                unfold(z)
                    .iter()
                    .zip(&best_x)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max)
            })
            .fold(0.0, f64::max);
        size < x_tol && (worst - best).abs() < f_tol
    }

    /// One step of the (sorted) simplex: the worst vertex reflected through
    /// the others' centroid, expanded, or contracted; else the simplex
    /// shrunk towards the best (within `budget` evaluations).
    fn step(&mut self, budget: usize) {
        let d = self.vertices.len() - 1;
        let centroid: Vec<f64> = (0..d)
            .map(|j| self.vertices[..d].iter().map(|(z, _)| z[j]).sum::<f64>() / d as f64)
            .collect();
        let worst = self.vertices[d].0.clone();
        let along = |t: f64| -> Vec<f64> {
            centroid
                .iter()
                .zip(&worst)
                .map(|(c, w)| c + t * (c - w))
                .collect()
        };
        let reflected = along(1.0);
        let fr = self.eval(&reflected);
        if fr < self.vertices[0].1 {
            let expanded = along(2.0);
            let fe = self.eval(&expanded);
            self.vertices[d] = if fe < fr {
                (expanded, fe)
            } else {
                (reflected, fr)
            };
        } else if fr < self.vertices[d - 1].1 {
            self.vertices[d] = (reflected, fr);
        } else {
            let contracted = if fr < self.vertices[d].1 {
                along(0.5)
            } else {
                along(-0.5)
            };
            let fc = self.eval(&contracted);
            if fc < self.vertices[d].1.min(fr) {
                self.vertices[d] = (contracted, fc);
            } else {
                self.shrink(budget);
            }
        }
    }

    /// Every vertex but the best moved halfway towards it (as long as the
    /// budget lasts).
    fn shrink(&mut self, budget: usize) {
        let best_z = self.vertices[0].0.clone();
        for v in 1..self.vertices.len() {
            if self.evaluations >= budget {
                break;
            }
            let z: Vec<f64> = best_z
                .iter()
                .zip(&self.vertices[v].0)
                .map(|(b, z)| b + 0.5 * (z - b))
                .collect();
            let fz = self.eval(&z);
            self.vertices[v] = (z, fz);
        }
    }
}

/// z reflected into [0, 1]: z itself inside, 2 − z on (1, 2], and so on
/// with period 2 (exact: `rem_euclid` is IEEE remainder arithmetic).
fn fold(z: f64) -> f64 {
    let t = z.rem_euclid(2.0);
    if t <= 1.0 { t } else { 2.0 - t }
}

/// The signal gain that minimises Σ w (ln(g^p m) − ln y)² over the fitted
/// entries (p: the feature's power of the gain, m the model at g = 1, y
/// the measurement, w its weight; entries with m ≤ 0 or p = 0 do not
/// depend on g): ln g = Σ w p (ln y − ln m) / Σ w p², clamped to
/// [ln g_min, ln g_max] (the objective is a parabola in ln g, so the clamp
/// is the bounded optimum), with the deterministic ln/exp of
/// [`crate::sweep::sample`]. Entries are `(p, m, y, w)`. None when no
/// entry depends on g.
pub fn best_gain(entries: &[(i32, f64, f64, f64)], min: f64, max: f64) -> Option<f64> {
    let (mut num, mut den) = (0.0, 0.0);
    for &(p, model, measured, w) in entries {
        if p == 0 || !(model > 0.0 && model.is_finite()) {
            continue;
        }
        let p = f64::from(p);
        num += w * p * (ln(measured) - ln(model));
        den += w * p * p;
    }
    (den > 0.0).then(|| exp(num / den).clamp(min, max))
}

/// The diagonal of (JᵀJ)⁻¹ for the m × p Jacobian `jacobian` (row-major,
/// `p` columns), per column: None where the column is zero (its parameter
/// moves no residual: (JᵀJ) singular in it) or where the other columns'
/// JᵀJ is singular (a Cholesky pivot ≤ 1e-12 of its diagonal: columns
/// that move the residuals alike). A zero column is left out of the
/// others' solve (it is independent of them).
pub fn inverse_normal_diagonal(jacobian: &[f64], p: usize) -> Vec<Option<f64>> {
    let m = jacobian.len().checked_div(p).unwrap_or(0);
    let col_norm = |j: usize| (0..m).map(|i| jacobian[i * p + j].powi(2)).sum::<f64>();
    let largest = (0..p).map(col_norm).fold(0.0, f64::max);
    let kept: Vec<usize> = (0..p)
        .filter(|&j| {
            let n = col_norm(j);
            n.is_finite() && n > 1e-24 * largest && n > 0.0
        })
        .collect();
    let q = kept.len();
    let mut out = vec![None; p];
    if q == 0 {
        return out;
    }
    // A = JᵀJ over the kept columns, then its Cholesky factor L (A = L Lᵀ).
    let mut a = vec![0.0; q * q];
    for (x, &jx) in kept.iter().enumerate() {
        for (y, &jy) in kept.iter().enumerate() {
            a[x * q + y] = (0..m)
                .map(|i| jacobian[i * p + jx] * jacobian[i * p + jy])
                .sum();
        }
    }
    let mut l = vec![0.0; q * q];
    for x in 0..q {
        for y in 0..=x {
            let s: f64 = (0..y).map(|k| l[x * q + k] * l[y * q + k]).sum();
            if x == y {
                let pivot = a[x * q + x] - s;
                if pivot.is_nan() || pivot <= 1e-12 * a[x * q + x] {
                    return out;
                }
                l[x * q + x] = pivot.sqrt();
            } else {
                l[x * q + y] = (a[x * q + y] - s) / l[y * q + y];
            }
        }
    }
    // (A⁻¹)_jj = ‖L⁻¹ e_j‖²: solve L v = e_j.
    for (x, &j) in kept.iter().enumerate() {
        let mut v = vec![0.0; q];
        for r in 0..q {
            let rhs = if r == x { 1.0 } else { 0.0 };
            let s: f64 = (0..r).map(|k| l[r * q + k] * v[k]).sum();
            v[r] = (rhs - s) / l[r * q + r];
        }
        out[j] = Some(v.iter().map(|x| x * x).sum());
    }
    out
}

/// Student's t quantile t(0.975; ν), ν ≥ 1 degrees of freedom (the 95 %
/// two-sided interval's factor): tabulated to ν = 30, then the
/// Cornish–Fisher expansion in 1/ν about z = 1.959964 (error below 1e-5).
pub fn student_t_975(dof: usize) -> f64 {
    const TABLE: [f64; 30] = [
        12.706205, 4.302653, 3.182446, 2.776445, 2.570582, 2.446912, 2.364624, 2.306004, 2.262157,
        2.228139, 2.200985, 2.178813, 2.160369, 2.144787, 2.131450, 2.119905, 2.109816, 2.100922,
        2.093024, 2.085963, 2.079614, 2.073873, 2.068658, 2.063899, 2.059539, 2.055529, 2.051831,
        2.048407, 2.045230, 2.042272,
    ];
    if (1..=30).contains(&dof) {
        return TABLE[dof - 1];
    }
    let z: f64 = 1.959_963_985;
    let n = dof.max(1) as f64;
    let (z3, z5, z7) = (z.powi(3), z.powi(5), z.powi(7));
    z + (z3 + z) / (4.0 * n)
        + (5.0 * z5 + 16.0 * z3 + 3.0 * z) / (96.0 * n * n)
        + (3.0 * z7 + 19.0 * z5 + 17.0 * z3 - 15.0 * z) / (384.0 * n * n * n)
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
            (1, 0.1, 0.3, 1.0),
            (2, 0.02, 0.18, 2.0),
            (0, 50.0, 49.0, 1.0),
            (1, 2.0, 6.0, 0.5),
        ];
        let g = best_gain(&entries, 0.01, 100.0).unwrap();
        assert!((g - 3.0).abs() < 1e-12, "{g}");
        assert_eq!(best_gain(&entries, 0.01, 2.0), Some(2.0), "clamped");
        assert_eq!(best_gain(&[(0, 1.0, 2.0, 1.0)], 0.1, 10.0), None);
        // Weights pull the gain towards the heavier entry: ln g is their
        // weighted mean of ln(y/m) (here ln 2 and ln 4, weights 3 and 1).
        let g = best_gain(&[(1, 1.0, 2.0, 3.0), (1, 1.0, 4.0, 1.0)], 0.01, 100.0).unwrap();
        let want = ((3.0 * 2f64.ln() + 4f64.ln()) / 4.0).exp();
        assert!((g / want - 1.0).abs() < 1e-12, "{g} vs {want}");
    }

    #[test]
    fn the_inverse_normal_diagonal_is_that_of_a_least_squares_fit() {
        // J = [[1, 0], [1, 1], [1, 2]]: JᵀJ = [[3, 3], [3, 5]], its inverse
        // [[5/6, −1/2], [−1/2, 1/2]].
        let j = [1.0, 0.0, 1.0, 1.0, 1.0, 2.0];
        let d = inverse_normal_diagonal(&j, 2);
        assert!((d[0].unwrap() - 5.0 / 6.0).abs() < 1e-12, "{d:?}");
        assert!((d[1].unwrap() - 0.5).abs() < 1e-12, "{d:?}");
        // A zero column: that parameter None, the other as if alone.
        let j = [1.0, 0.0, 1.0, 0.0, 1.0, 0.0];
        let d = inverse_normal_diagonal(&j, 2);
        assert!(
            (d[0].unwrap() - 1.0 / 3.0).abs() < 1e-12 && d[1].is_none(),
            "{d:?}"
        );
        // Two columns alike: singular, both None.
        let j = [1.0, 2.0, 1.0, 2.0, 3.0, 6.0];
        assert_eq!(inverse_normal_diagonal(&j, 2), vec![None, None]);
    }

    #[test]
    fn the_t_quantile_is_tabulated_then_expanded() {
        assert_eq!(student_t_975(1), 12.706205);
        assert_eq!(student_t_975(30), 2.042272);
        // Published: t(0.975; 40) = 2.021075, 120: 1.979930; large ν → z.
        assert!((student_t_975(40) - 2.021075).abs() < 2e-5);
        assert!((student_t_975(120) - 1.979930).abs() < 1e-5);
        assert!((student_t_975(1_000_000) - 1.959964).abs() < 1e-5);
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
