//! The ball-centre path (MODEL.md §4, `defect_path = "ball"`): the depth a
//! contact sees is the lower envelope of the profile under the ball's
//! relative curvature,
//!
//!   w_eff(s) = min over s′ of [ w(s′) + (s − s′)² / (2 r_eff) ],
//!
//! with s = ρ φ the arc length on the defective surface (ρ its radius) and
//! s′ over the arc and the undamaged surface (w = 0) around it. It depends
//! on the geometry alone, so [`PathTable`] computes it once per case on a
//! uniform grid of φ (an exact 1-D lower envelope of parabolas,
//! Felzenszwalb–Huttenlocher, O(n)), keeping at each grid point the parabola
//! that is lowest there, and the hot loop evaluates the lower of the two
//! parabolas of its cell at the exact φ. [`ContactDepth`] is what a contact of the model holds: that
//! table or the raw profile.
//!
//! Imports [`crate::model::defect`] only.

use std::f64::consts::TAU;

use crate::model::defect::Defect;

/// Default grid step of a path table, in arc length on the defective
/// surface, m. Where the ball follows the profile, the two parabolas of a
/// cell stand at most h²/(8 r_eff) above it (4e-11 m at r_eff = 11.4 mm,
/// 4e-6 of a 10 µm defect); where it bridges, the parabolas are exact.
/// Halving it moves the features of the paper's case by the amounts
/// `tests/physics.rs::the_path_table_is_fine_enough` bounds.
pub(crate) const PATH_TABLE_STEP_M: f64 = 2e-6;

/// Fewest grid points per period of a wavy profile: where the waves are
/// short (a ball's surface), the step is finer than [`PATH_TABLE_STEP_M`]
/// (see [`crate::model::params::path_table_step_m`]).
pub(crate) const PATH_TABLE_POINTS_PER_WAVE: f64 = 500.0;

/// Fewest grid points across a `flat` spall.
pub(crate) const PATH_TABLE_POINTS_PER_SPALL: f64 = 1000.0;

/// Largest number of grid intervals across the arc (a 120° spall on a
/// 100 mm race at the default step needs about 52 000).
const MAX_TABLE_INTERVALS: usize = 1 << 17;

/// w_eff(φ) on a uniform grid φ_k = φ_lo + k Δφ, k = 0..=n, m, with the
/// arc's edges φ = 0 and φ = θ_arc among the points. Outside [φ_lo, φ_hi)
/// the depth is 0: the range is the arc widened on each side by
/// √(2 r_eff max(0, −w_min)) of arc length (how far proud material lifts
/// the ball before and after it) plus two grid steps.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct PathTable {
    defect: Defect,
    /// θ_arc/2, rad: φ = α + θ_arc/2.
    pub(crate) half_arc_rad: f64,
    phi_lo_rad: f64,
    phi_hi_rad: f64,
    inv_step_per_rad: f64,
    /// w_eff at the n + 1 grid points, m.
    values_m: Vec<f64>,
    /// w_j / c at each grid point (the parabolas' vertex heights, scaled).
    scaled: Vec<f64>,
    /// The grid index j of the parabola that is lowest at each grid point.
    active: Vec<u32>,
    /// c = (ρ Δφ)² / (2 r_eff), m: one grid step's parabola rise.
    c_m: f64,
}

impl PathTable {
    /// The path of a ball over `defect` on a surface of radius
    /// `surface_radius_m` (ρ) for a contact of relative radius of curvature
    /// `relative_radius_m` (r_eff) in the rolling direction, on a grid of
    /// about `step_m` of arc length.
    pub(crate) fn new(
        defect: Defect,
        surface_radius_m: f64,
        relative_radius_m: f64,
        step_m: f64,
    ) -> PathTable {
        // The grid has the arc's two edges as points (n_arc intervals of
        // Δφ between them), so no interpolation straddles a jump of the
        // profile; at an edge the sample is the lower of its two one-sided
        // values (the envelope of a step is that of its lower side).
        let arc_intervals = ((defect.arc_rad * surface_radius_m / step_m).ceil() as usize)
            .clamp(16, MAX_TABLE_INTERVALS);
        let step_rad = defect.arc_rad / arc_intervals as f64;
        let margin_rad = Self::margin_rad(&defect, surface_radius_m, relative_radius_m);
        let margin_intervals = (margin_rad / step_rad).ceil() as usize + 2;
        let intervals = arc_intervals + 2 * margin_intervals;
        let phi_lo_rad = -(margin_intervals as f64) * step_rad;
        let phi_hi_rad = defect.arc_rad + margin_intervals as f64 * step_rad;
        let sample = |k: usize| {
            let phi = (k as f64 - margin_intervals as f64) * step_rad;
            if k == margin_intervals {
                defect.formula_at(0.0).min(0.0)
            } else if k == margin_intervals + arc_intervals {
                defect.formula_at(defect.arc_rad).min(0.0)
            } else {
                defect.depth_at_phi(phi)
            }
        };
        // w_eff_k = c · min_j (w_j / c + (k − j)²), c = (ρ Δφ)² / (2 r_eff).
        let c = (surface_radius_m * step_rad).powi(2) / (2.0 * relative_radius_m);
        let scaled: Vec<f64> = (0..=intervals).map(|k| sample(k) / c).collect();
        let (envelope, active) = lower_envelope_of_parabolas(&scaled);
        let values_m = envelope.into_iter().map(|v| v * c).collect();
        PathTable {
            defect,
            half_arc_rad: 0.5 * defect.arc_rad,
            phi_lo_rad,
            phi_hi_rad,
            inv_step_per_rad: 1.0 / step_rad,
            values_m,
            scaled,
            active: active.into_iter().map(|p| p as u32).collect(),
            c_m: c,
        }
    }

    /// √(2 r_eff max(0, −w_min)) / ρ, rad: how far beyond the arc the path
    /// can differ from 0.
    pub(crate) fn margin_rad(
        defect: &Defect,
        surface_radius_m: f64,
        relative_radius_m: f64,
    ) -> f64 {
        (2.0 * relative_radius_m * (-defect.min_depth_m()).max(0.0)).sqrt() / surface_radius_m
    }

    /// The profile this table was made from.
    pub(crate) fn defect(&self) -> &Defect {
        &self.defect
    }

    /// The range [φ_lo, φ_hi) outside which the depth is 0, rad.
    pub(crate) fn phi_range_rad(&self) -> (f64, f64) {
        (self.phi_lo_rad, self.phi_hi_rad)
    }

    /// The deepest point of the profile on the grid and of the ball's path
    /// over it (w and w_eff, m, into the surface; 0 when none is below it).
    pub(crate) fn deepest_m(&self) -> (f64, f64) {
        let profile = self.scaled.iter().fold(0.0f64, |m, &v| m.max(v * self.c_m));
        let path = self.values_m.iter().fold(0.0f64, |m, &v| m.max(v));
        (profile, path)
    }

    /// The grid values, m, at φ_k = φ_lo + k (φ_hi − φ_lo)/n.
    #[cfg(test)]
    pub(crate) fn values_m(&self) -> &[f64] {
        &self.values_m
    }

    /// w_eff at φ (from the leading edge), m, 0 outside [φ_lo, φ_hi): the
    /// lower of the two parabolas that are lowest at the grid points around
    /// φ, evaluated at φ itself. That is the envelope of the grid-sampled
    /// profile exactly wherever no third parabola is lowest inside the cell;
    /// in particular it keeps the kinks where the ball bridges a trough
    /// (linear interpolation would cut them, an error of the order of the
    /// step: 1e-3 of the features at a 2 µm step, measured).
    #[inline(always)]
    pub(crate) fn depth_at_phi(&self, phi_rad: f64) -> f64 {
        if !(self.phi_lo_rad..self.phi_hi_rad).contains(&phi_rad) {
            return 0.0;
        }
        let x = (phi_rad - self.phi_lo_rad) * self.inv_step_per_rad;
        // x ≥ 0 here, so the truncation is a floor; the clamp keeps k + 1
        // inside the table when rounding puts x on the last point.
        let k = (x as usize).min(self.values_m.len() - 2);
        let (pa, pb) = (self.active[k] as usize, self.active[k + 1] as usize);
        let (da, db) = (x - pa as f64, x - pb as f64);
        let ea = self.scaled[pa] + da * da;
        let eb = self.scaled[pb] + db * db;
        self.c_m * if ea < eb { ea } else { eb }
    }
}

/// d_q = min over p of (g_p + (q − p)²), q, p = 0..n: the lower envelope of
/// the parabolas (q − p)² + g_p, exactly, in O(n) (Felzenszwalb and
/// Huttenlocher, "Distance transforms of sampled functions", 2012), and the
/// p that attains it at each q.
fn lower_envelope_of_parabolas(g: &[f64]) -> (Vec<f64>, Vec<usize>) {
    let n = g.len();
    if n == 0 {
        return (Vec::new(), Vec::new());
    }
    // vertex[k]: the parabolas of the envelope; bound[k]..bound[k+1] is
    // where parabola vertex[k] is lowest.
    let mut vertex = vec![0usize; n];
    let mut bound = vec![0.0f64; n + 1];
    let mut k = 0usize;
    bound[0] = f64::NEG_INFINITY;
    bound[1] = f64::INFINITY;
    let key = |p: usize| g[p] + (p * p) as f64;
    for q in 1..n {
        // Pop the parabolas that the new one undercuts everywhere they are
        // lowest; bound[0] = −∞ stops the loop at the first.
        let mut s;
        loop {
            let p = vertex[k];
            s = (key(q) - key(p)) / (2.0 * (q - p) as f64);
            if s > bound[k] {
                break;
            }
            k -= 1;
        }
        k += 1;
        vertex[k] = q;
        bound[k] = s;
        bound[k + 1] = f64::INFINITY;
    }
    let mut out = vec![0.0; n];
    let mut active = vec![0usize; n];
    let mut k = 0usize;
    for (q, (o, a)) in out.iter_mut().zip(active.iter_mut()).enumerate() {
        while bound[k + 1] < q as f64 {
            k += 1;
        }
        let p = vertex[k];
        let d = q as f64 - p as f64;
        *o = d * d + g[p];
        *a = p;
    }
    (out, active)
}

/// The depth one contact sees as a function of α, the contact point's
/// angle from the defect centre: the raw profile ([`crate::model::defect::DefectPath::Pointwise`])
/// or the interpolated ball-centre path ([`crate::model::defect::DefectPath::Ball`]).
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum ContactDepth {
    /// w(φ) itself.
    Pointwise(Defect),
    /// w_eff(φ), tabulated once per case.
    Path(PathTable),
}

impl ContactDepth {
    /// The depth at α (any representative; wrapped to (−π, π] here), m:
    /// φ = α + θ_arc/2, then the profile (0 outside [0, θ_arc)) or the
    /// table (0 outside its range).
    #[inline(always)]
    pub(crate) fn depth_at(&self, alpha_rad: f64) -> f64 {
        match self {
            ContactDepth::Pointwise(d) => d.depth_at(alpha_rad),
            ContactDepth::Path(t) => {
                let a = alpha_rad - TAU * crate::trig::round_small(alpha_rad / TAU);
                t.depth_at_phi(a + t.half_arc_rad)
            }
        }
    }

    /// The profile behind this depth.
    pub(crate) fn defect(&self) -> &Defect {
        match self {
            ContactDepth::Pointwise(d) => d,
            ContactDepth::Path(t) => t.defect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::defect::DefectProfile;

    /// MODEL.md §1 defaults: r_b, R_o and the outer contact's r_eff.
    const BALL_RADIUS_M: f64 = 0.5 * 17.463e-3;
    const OUTER_RACE_RADIUS_M: f64 = 0.5 * (57.5e-3 + 17.463e-3);
    fn outer_r_eff_m() -> f64 {
        1.0 / (1.0 / BALL_RADIUS_M - 1.0 / OUTER_RACE_RADIUS_M)
    }
    fn arc() -> f64 {
        15f64.to_radians()
    }

    /// The brute-force min-plus convolution on the same grid.
    fn brute(g: &[f64]) -> Vec<f64> {
        (0..g.len())
            .map(|q| {
                (0..g.len())
                    .map(|p| g[p] + (q as f64 - p as f64).powi(2))
                    .fold(f64::INFINITY, f64::min)
            })
            .collect()
    }

    #[test]
    fn lower_envelope_equals_brute_force() {
        let mut rand = crate::test_util::uniform(0x1234_5678_9abc_def1);
        for n in [1usize, 2, 3, 7, 64, 300] {
            for scale in [0.01, 1.0, 100.0, 1e4] {
                let g: Vec<f64> = (0..n).map(|_| scale * (rand() - 0.5)).collect();
                let (fast, active) = lower_envelope_of_parabolas(&g);
                let slow = brute(&g);
                for (q, (a, b)) in fast.iter().zip(&slow).enumerate() {
                    assert!(
                        (a - b).abs() <= 1e-9 * (1.0 + b.abs()),
                        "n={n} q={q}: {a} vs {b}"
                    );
                    // The parabola it names attains the minimum.
                    let p = active[q];
                    let at_p = g[p] + (q as f64 - p as f64).powi(2);
                    assert!(
                        (at_p - b).abs() <= 1e-9 * (1.0 + b.abs()),
                        "n={n} q={q}: p={p}"
                    );
                }
            }
        }
    }

    /// w_eff ≤ w: at every grid point exactly, and between them within the
    /// interpolation error (below 3e-10 m, 1e-5 of these depths).
    #[test]
    fn path_never_exceeds_the_profile() {
        let r = outer_r_eff_m();
        for profile in DefectProfile::ALL {
            for amp_um in [0.5, 3.0, 10.0, 40.0] {
                let d = Defect::new(profile, amp_um * 1e-6, arc(), 8.0);
                let t = PathTable::new(d, OUTER_RACE_RADIUS_M, r, PATH_TABLE_STEP_M);
                let (lo, hi) = t.phi_range_rad();
                let n = t.values_m().len() - 1;
                for (k, &v) in t.values_m().iter().enumerate() {
                    let phi = lo + (hi - lo) * k as f64 / n as f64;
                    // Up to rounding (w/c·c, φ recomputed here): 1e-18 m.
                    assert!(
                        v <= d.depth_at_phi(phi) + 1e-18,
                        "{profile:?} {amp_um} µm k={k}"
                    );
                }
                // Between grid points the cell's two parabolas stand above
                // the profile by the order of h² κ/8, κ the ball's 1/r_eff
                // plus the profile's own curvature (≤ 2 R_a k²).
                let k_per_m = d.wavenumber_per_rad / OUTER_RACE_RADIUS_M;
                let kappa = 1.0 / r + 2.0 * d.amplitude_m * k_per_m * k_per_m;
                // The vertices of the envelope are grid points, within h/2 of
                // the continuous one: an error of order (κ/2)(h/2)² = h²κ/8,
                // measured up to 2.6 times that; bounded here by 4 times
                // (2e-10 m at most, 4e-4 of the smallest R_a tested).
                let tol = PATH_TABLE_STEP_M.powi(2) * kappa / 2.0;
                for i in 0..50_000 {
                    let phi = lo - 0.01 + (hi - lo + 0.02) * i as f64 / 50_000.0;
                    let (e, w) = (t.depth_at_phi(phi), d.depth_at_phi(phi));
                    assert!(e <= w + tol, "{profile:?} {amp_um} µm φ={phi}: {e} > {w}");
                }
            }
        }
    }

    /// A flat spall of width L lets the ball sink min(R_a, L²/(8 r_eff)).
    #[test]
    fn flat_spall_depth_is_the_ball_sag_or_the_spall_depth() {
        let r = outer_r_eff_m();
        for arc_deg in [0.5, 1.0, 2.0, 4.0, 15.0] {
            for amp_um in [1.0, 5.0, 10.0, 40.0] {
                let arc_rad = f64::to_radians(arc_deg);
                let d = Defect::new(DefectProfile::Flat, amp_um * 1e-6, arc_rad, 8.0);
                let t = PathTable::new(d, OUTER_RACE_RADIUS_M, r, PATH_TABLE_STEP_M);
                let width_m = OUTER_RACE_RADIUS_M * arc_rad;
                let expected = (amp_um * 1e-6).min(width_m * width_m / (8.0 * r));
                let deepest = t.values_m().iter().fold(0.0f64, |m, &v| m.max(v));
                let centre = t.depth_at_phi(0.5 * arc_rad);
                for got in [deepest, centre] {
                    assert!(
                        (got - expected).abs() <= 0.01 * expected,
                        "{arc_deg}° {amp_um} µm: {got} vs {expected}"
                    );
                }
            }
        }
    }

    /// R_a = 0.5 µm with the default waves: the ball follows the profile
    /// (its curvature R_a k² is 0.15 of the ball's 1/r_eff). Where it does,
    /// the envelope of MODEL.md §4 is, to second order, w_eff = w − r_eff w′²/2
    /// (s-derivative): a ball on a slope m rests r_eff m²/2 higher than its
    /// lowest point's foot. So w_eff equals w to 1 % of R_a at the troughs and
    /// crests (w′ = 0), and everywhere it equals w − r_eff w′²/2 to 1 % of R_a
    /// (away from the arc's two edges, where the slope jumps and no ball
    /// follows a kink). Note for MODEL.md: the slope term is up to
    /// r_eff R_a k²/2 = 7.5 % of R_a here, so "the path equals the raw profile
    /// to 1 %" holds at the extremes, not on the flanks.
    #[test]
    fn small_waviness_is_followed() {
        let r = outer_r_eff_m();
        let (amp_m, waves) = (0.5e-6, 8.0);
        let d = Defect::new(DefectProfile::Sine, amp_m, arc(), waves);
        let t = PathTable::new(d, OUTER_RACE_RADIUS_M, r, PATH_TABLE_STEP_M);
        // dw/ds = R_a k cos(k s), k = 2π n_w / (ρ θ_arc).
        let k_per_m = 2.0 * std::f64::consts::PI * waves / (OUTER_RACE_RADIUS_M * arc());
        let edge_rad = 3.0 * amp_m * k_per_m * r / OUTER_RACE_RADIUS_M;
        let n = 100_000;
        let mut worst_flank = 0.0f64;
        for i in 0..n {
            let phi = arc() * (i as f64 + 0.5) / n as f64;
            if phi < edge_rad || phi > arc() - edge_rad {
                continue;
            }
            let slope = amp_m * k_per_m * (k_per_m * OUTER_RACE_RADIUS_M * phi).cos();
            let expected = d.depth_at_phi(phi) - 0.5 * r * slope * slope;
            worst_flank = worst_flank.max((t.depth_at_phi(phi) - expected).abs());
        }
        assert!(
            worst_flank < 0.01 * amp_m,
            "w_eff − (w − r w′²/2) up to {worst_flank}"
        );
        // The troughs (w = R_a) and crests (w = −R_a): w_eff = w to 1 %.
        for wave in 0..8 {
            for (quarter, w) in [(1.0, amp_m), (3.0, -amp_m)] {
                let phi = arc() * (wave as f64 + 0.25 * quarter) / waves;
                let e = t.depth_at_phi(phi);
                assert!((e - w).abs() < 0.01 * amp_m, "wave {wave}: {e} vs {w}");
            }
        }
    }

    /// With the paper's defect (10 µm) the ball bridges the waves: it sinks
    /// about λ²/(8 r_eff) ≈ 16 µm into none of them, and sees far less than
    /// the profile's 10 µm troughs (MODEL.md §4).
    #[test]
    fn paper_defect_is_bridged() {
        let r = outer_r_eff_m();
        let d = Defect::new(DefectProfile::Sine, 10e-6, arc(), 8.0);
        let t = PathTable::new(d, OUTER_RACE_RADIUS_M, r, PATH_TABLE_STEP_M);
        let deepest = t.values_m().iter().fold(0.0f64, |m, &v| m.max(v));
        let lambda_m = OUTER_RACE_RADIUS_M * arc() / 8.0;
        // A trough is half a wave wide: the ball sinks at most (λ/2)²/(8 r).
        assert!(
            deepest < (0.5 * lambda_m).powi(2) / (8.0 * r) * 1.01,
            "{deepest}"
        );
        assert!(deepest > 0.0);
        // The proud crests are touched: the lowest value is −R_a.
        let highest = t.values_m().iter().fold(0.0f64, |m, &v| m.min(v));
        assert!((highest + 10e-6).abs() < 1e-9, "{highest}");
    }

    #[test]
    fn contact_depth_wraps_like_the_profile() {
        let d = Defect::new(DefectProfile::Dent, 3e-6, arc(), 8.0);
        let t = PathTable::new(d, OUTER_RACE_RADIUS_M, outer_r_eff_m(), PATH_TABLE_STEP_M);
        let c = ContactDepth::Path(t.clone());
        for i in 0..1000 {
            let alpha = -0.2 + 0.4 * i as f64 / 1000.0;
            let direct = t.depth_at_phi(alpha + 0.5 * arc());
            let wrapped = c.depth_at(alpha + 4.0 * TAU);
            assert!(
                (wrapped - direct).abs() < 1e-15,
                "α = {alpha}: {wrapped} vs {direct}"
            );
        }
    }
}
