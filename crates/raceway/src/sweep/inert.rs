//! Defect depths a ball cannot sink into (MODEL.md §4): on the ball-centre
//! path a contact sinks into a flat spall of width L at most L²/(8 r_eff),
//! so a deeper spall gives the same result as that depth. (Under a wavy
//! profile, `sine` or `dent`, the path is shallower than the troughs too,
//! but it still moves with R_a: not noted.) [`inert_depths`] finds
//! the cases where it happens, for `plan` and `run` to say why rows that
//! differ only in depth are identical.

use std::collections::HashMap;

use raceway_core::{Contact, DefectProfile};

use crate::sweep::Sweep;

/// Cases looked at, at most (the first ones; a defect's path costs a
/// table of some thousands of points per distinct geometry).
pub const INERT_DEPTH_CASES: usize = 4096;

/// Cases whose defect is deeper than a ball's path over it goes at one
/// contact or both.
#[derive(Clone, Debug, PartialEq)]
pub struct InertDepth {
    /// The cases, ascending.
    pub cases: Vec<usize>,
    /// The depth set (the profile's deepest point), µm.
    pub depth_set_um: f64,
    /// Each contact whose ball path stops short of it (outer first) and
    /// the depth that path reaches, µm.
    pub felt_um: Vec<(Contact, f64)>,
}

/// A depth felt below this share of the depth set is noted.
const FELT_SHARE: f64 = 0.999;

/// The inert depths among the first [`INERT_DEPTH_CASES`] cases of
/// `sweep`, one entry per depth set and depths felt (in the order first
/// met), and how many cases were looked at.
pub fn inert_depths(sweep: &Sweep) -> (Vec<InertDepth>, usize) {
    let looked = sweep.case_count().min(INERT_DEPTH_CASES);
    // The depths depend on the defect and the geometry alone.
    // Per geometry: None (every depth felt) or the depth set and the
    // contacts that fall short.
    type Short = Option<(f64, Vec<(Contact, f64)>)>;
    let mut by_geometry: HashMap<String, Short> = HashMap::new();
    let mut out: Vec<InertDepth> = Vec::new();
    for id in 0..looked {
        let Ok(case) = sweep.case(id) else { continue };
        let s = case.params.spec();
        // Only a flat bottom is out of reach as a whole: under a wavy
        // profile the path still rises and falls with R_a.
        if s.defect_profile != DefectProfile::Flat {
            continue;
        }
        let key = format!(
            "{:?}",
            (
                s.defect_location,
                s.defect_profile,
                s.defect_path,
                s.defect_amplitude_m.to_bits(),
                s.defect_arc_rad.to_bits(),
                s.defect_waves.to_bits(),
                s.ball_diameter_m.to_bits(),
                s.pitch_diameter_m.to_bits(),
            )
        );
        let found = by_geometry.entry(key).or_insert_with(|| {
            let depths = case.params.defect_depths_felt();
            let short: Vec<(Contact, f64)> = depths
                .iter()
                .filter(|d| d.felt_m < FELT_SHARE * d.depth_m)
                .map(|d| (d.contact, d.felt_m * 1e6))
                .collect();
            (!short.is_empty()).then(|| (depths[0].depth_m * 1e6, short))
        });
        let Some((set_um, felt_um)) = found else {
            continue;
        };
        match out
            .iter_mut()
            .find(|o| o.depth_set_um == *set_um && o.felt_um == *felt_um)
        {
            Some(o) => o.cases.push(id),
            None => out.push(InertDepth {
                cases: vec![id],
                depth_set_um: *set_um,
                felt_um: felt_um.clone(),
            }),
        }
    }
    (out, looked)
}

/// `plan --json`'s `inert_depths`: the cases looked at and one object per
/// [`InertDepth`].
pub fn inert_depths_json(sweep: &Sweep) -> serde_json::Value {
    let (found, looked) = inert_depths(sweep);
    serde_json::json!({
        "cases_looked_at": looked,
        "found": found
            .iter()
            .map(|d| serde_json::json!({
                "cases": d.cases,
                "depth_set_um": d.depth_set_um,
                "depth_felt_um": d
                    .felt_um
                    .iter()
                    .map(|(c, um)| (c.as_str().to_string(), serde_json::json!(um)))
                    .collect::<serde_json::Map<_, _>>(),
            }))
            .collect::<Vec<_>>(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sweep(arc_deg: f64) -> Sweep {
        let text = format!(
            "name = \"t\"\n[model]\nspeed_rpm = 600\ndefect_location = \"ball\"\ndefect_profile = \"flat\"\ndefect_arc_deg = {arc_deg}\n[grid]\ndefect_amplitude_um = [5, 10]\n"
        );
        Sweep::parse("t.toml", &text).unwrap()
    }

    #[test]
    fn a_narrow_ball_spall_is_deeper_than_either_race_can_sink() {
        let (found, looked) = inert_depths(&sweep(3.0));
        assert_eq!(looked, 2);
        // Outer contact 2.3 µm, inner 4.3 µm (MODEL.md §4), for both depths.
        assert_eq!(found.len(), 2, "{found:?}");
        for (d, set_um) in found.iter().zip([5.0, 10.0]) {
            assert_eq!(d.depth_set_um, set_um);
            assert_eq!(d.felt_um.len(), 2, "{d:?}");
            assert_eq!(
                (d.felt_um[0].0, d.felt_um[1].0),
                (Contact::Outer, Contact::Inner)
            );
            assert!((d.felt_um[0].1 - 2.3).abs() < 0.05, "{d:?}");
            assert!((d.felt_um[1].1 - 4.3).abs() < 0.05, "{d:?}");
        }
        assert!(inert_depths(&sweep(10.0)).0.is_empty());
        let wavy = "name = \"w\"\n[model]\nspeed_rpm = 600\ndefect_amplitude_um = 20\n";
        let wavy = Sweep::parse("w.toml", wavy).unwrap();
        assert!(
            inert_depths(&wavy).0.is_empty(),
            "a wavy profile is not noted"
        );
    }
}
