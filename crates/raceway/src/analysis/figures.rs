//! The figures of a results folder, as data: per case the amplitude
//! spectrum (the harmonics of the defect location's line, BPFO, BPFI or
//! 2 × BSF, with their load-zone sidebands, and the shaft line marked), the
//! squared-envelope spectrum (the same lines) and three periods of that
//! line of the recorded signal; for the
//! sweep, each feature against one parameter (one line per value of a
//! second) and the bifurcation diagram (the stroboscopic section's y values
//! against a parameter).

use std::collections::HashMap;

use anyhow::{Result, bail};

use crate::analysis::render::{
    Figure, LegendEntry, LegendGroup, Marker, MarkerKind, Series, Style,
};
use crate::store::folder::{CaseSpectrum, Results};

/// The features charted by default.
pub const DEFAULT_FEATURES: &[&str] = &[
    "bpfo_peak_amp_ms2",
    "rms_ms2",
    "env_bpfo_amp_ms2sq",
    "kurtosis",
];
/// A case's defect location as its `defect_location` column spells it
/// ("outer" when the column is absent: results written before there was a
/// choice).
fn defect_location(results: &Results, row: usize) -> String {
    match results.text("defect_location", row).as_str() {
        "-" => "outer".into(),
        other => other.into(),
    }
}

/// The fundamental of the lines a case's defect location makes (MODEL.md
/// §7), Hz, and its name: BPFO (outer race), BPFI (inner ring), 2 × BSF
/// (ball).
fn defect_line(results: &Results, row: usize) -> Option<(f64, &'static str)> {
    let (column, factor, name) = match defect_location(results, row).as_str() {
        "inner" => ("bpfi_hz", 1.0, "BPFI"),
        "ball" => ("bsf_hz", 2.0, "2×BSF"),
        _ => ("bpfo_hz", 1.0, "BPFO"),
    };
    results
        .num(column, row)
        .map(|f| factor * f)
        .filter(|f| *f > 0.0)
        .map(|f| (f, name))
}

/// The markers of a case's defect location up to `max_hz`: the harmonics
/// k f_d of its line (MODEL.md §7: BPFO, BPFI or 2 × BSF), and for the
/// defects that turn through the load zone their sidebands k f_d ± f_m
/// (f_m = f_s for the inner ring, FTF for a ball); with `shaft`, the shaft
/// line too.
fn defect_markers(results: &Results, row: usize, max_hz: f64, shaft: bool) -> Vec<Marker> {
    let mut out = Vec::new();
    let location = defect_location(results, row);
    if let Some((fd, name)) = defect_line(results, row) {
        let (modulation_hz, modulation_name) = match location.as_str() {
            "inner" => (results.num("shaft_hz", row), "f_s"),
            "ball" => (results.num("ftf_hz", row), "FTF"),
            _ => (None, ""),
        };
        let mut k = 1;
        while k as f64 * fd <= max_hz && k <= 40 {
            let x = k as f64 * fd;
            out.push(Marker {
                x,
                label: if k == 1 {
                    name.into()
                } else if k <= 5 {
                    format!("{k}×")
                } else {
                    String::new()
                },
                kind: MarkerKind::Defect,
            });
            if let Some(fm) = modulation_hz.filter(|f| *f > 0.0) {
                // One label for the pair (they are too close for two).
                for sign in [-1.0, 1.0] {
                    out.push(Marker {
                        x: x + sign * fm,
                        label: if k == 1 && sign < 0.0 {
                            format!("±{modulation_name}")
                        } else {
                            String::new()
                        },
                        kind: MarkerKind::Sideband,
                    });
                }
            }
            k += 1;
        }
    }
    if shaft && let Some(fs) = results.num("shaft_hz", row).filter(|f| *f > 0.0) {
        out.push(Marker {
            x: fs,
            label: "f_s".into(),
            kind: MarkerKind::Shaft,
        });
    }
    out
}

/// What the recorded signal is (MODEL.md §9), for axis labels: the inner
/// ring or the housing, through the sensor when it has a resonance.
fn signal_label(results: &Results, row: usize) -> String {
    let body = match results.text("signal", row).as_str() {
        "housing" => "housing",
        _ => "inner-ring",
    };
    match results.num("sensor_resonance_hz", row).filter(|f| *f > 0.0) {
        Some(f) => format!("{body} acceleration through a {f:.0} Hz sensor (m/s²)"),
        None => format!("{body} acceleration ÿ (m/s²)"),
    }
}

/// "case 7: what" and, on a second line, the case's varying keys
/// (render wraps or cuts it; the report's caption has it whole).
fn case_title(results: &Results, row: usize, what: &str) -> String {
    let d = results.describe(row);
    if d.is_empty() {
        format!("case {}: {what}", results.ids[row])
    } else {
        format!("case {}: {what}\n{d}", results.ids[row])
    }
}

/// The amplitude spectrum of one case, 0..spectra_max_hz.
pub fn spectrum_figure(results: &Results, row: usize, s: &CaseSpectrum, log: bool) -> Figure {
    let max_hz = s.freq_hz.last().copied().unwrap_or(1.0);
    Figure {
        title: case_title(results, row, "amplitude spectrum of ÿ"),
        x_label: "frequency (Hz)".into(),
        y_label: "amplitude (m/s²)".into(),
        x_log: false,
        y_log: log,
        x_range: Some((0.0, max_hz)),
        series: vec![Series::new(
            None,
            s.freq_hz
                .iter()
                .zip(&s.amp_ms2)
                .map(|(f, a)| (*f, *a))
                .collect(),
            Style::Line,
        )],
        markers: defect_markers(results, row, max_hz, true),
        legend: Vec::new(),
    }
}

/// The squared-envelope spectrum of one case, the lines of its defect
/// location marked.
pub fn envelope_figure(results: &Results, row: usize, s: &CaseSpectrum, log: bool) -> Figure {
    let top = s.freq_hz.last().copied().unwrap_or(1.0);
    // Up to 10 harmonics of the defect's line (the envelope's content).
    let max_hz = defect_line(results, row).map_or(top, |(f, _)| (10.5 * f).min(top));
    Figure {
        title: case_title(results, row, "squared-envelope spectrum"),
        x_label: "frequency (Hz)".into(),
        y_label: "squared-envelope amplitude ((m/s²)²)".into(),
        x_log: false,
        y_log: log,
        x_range: Some((0.0, max_hz)),
        series: vec![Series::new(
            None,
            s.freq_hz
                .iter()
                .zip(&s.env_amp_ms2sq)
                .skip(1) // the DC bin is the mean square
                .map(|(f, a)| (*f, *a))
                .collect(),
            Style::Line,
        )],
        markers: defect_markers(results, row, max_hz, false),
        legend: Vec::new(),
    }
}

/// Three periods of the defect's line (BPFO, BPFI or 2 × BSF) of the
/// recorded signal from the start of the record.
pub fn waveform_figure(results: &Results, row: usize, t: &[f64], a: &[f64]) -> Figure {
    let t0 = t.first().copied().unwrap_or(0.0);
    let line = defect_line(results, row);
    let len = line.map_or(f64::INFINITY, |(f, _)| 3.0 / f);
    let what = match line {
        Some((_, name)) => format!("ÿ over three {name} periods"),
        None => "ÿ".into(),
    };
    Figure {
        title: case_title(results, row, &what),
        x_label: "time from record start (ms)".into(),
        y_label: signal_label(results, row),
        x_log: false,
        y_log: false,
        x_range: None,
        series: vec![Series::new(
            None,
            t.iter()
                .zip(a)
                .take_while(|(ti, _)| **ti - t0 <= len)
                .map(|(ti, ai)| ((ti - t0) * 1e3, *ai))
                .collect(),
            Style::Line,
        )],
        markers: Vec::new(),
        legend: Vec::new(),
    }
}

/// Chosen x axis and line grouping of the sweep charts.
#[derive(Clone, Debug)]
pub struct SweepLayout {
    /// x axis key.
    pub x: String,
    /// One line per value of this key (None: one line).
    pub by: Option<String>,
}

impl SweepLayout {
    /// `--x` / `--by`, defaulting to speed (or the first varying key) and the
    /// next varying key.
    pub fn choose(
        results: &Results,
        x: Option<&str>,
        by: Option<&str>,
    ) -> Result<Option<SweepLayout>> {
        for k in x.iter().chain(by.iter()) {
            if !results.columns.contains_key(*k) {
                bail!(
                    "no column `{k}` in cases.parquet; the varying keys are: {}",
                    results.varying.join(", ")
                );
            }
        }
        let x = match x {
            Some(x) => x.to_string(),
            // Not the signal seeds while another key varies: they are
            // replicates, drawn as their spread.
            None => match results
                .varying
                .iter()
                .find(|k| *k == "speed_rpm")
                .or_else(|| results.varying.iter().find(|k| k.as_str() != SEED_KEY))
                .or_else(|| results.varying.first())
            {
                Some(k) => k.clone(),
                None => return Ok(None),
            },
        };
        let by = match by {
            Some(b) => Some(b.to_string()),
            // A grid axis: a sampled key has a value per case, not lines;
            // the signal seeds are replicates, drawn as their spread.
            None => results
                .varying
                .iter()
                .filter(|k| **k != x && k.as_str() != SEED_KEY)
                .find(|k| !results.sampled.contains(k))
                .cloned(),
        };
        Ok(Some(SweepLayout { x, by }))
    }
}

fn spans_decades(values: impl Iterator<Item = f64>) -> bool {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    lo > 0.0 && hi / lo >= 100.0
}

/// The key whose values are replicates of one condition (MODEL.md §11).
pub const SEED_KEY: &str = "signal_seed";

/// The number of signal seeds the sweep charts draw the spread over
/// (mean and min–max) instead of a line per seed: the distinct
/// `signal_seed` values of the ok cases, when it varies, is not sampled
/// and is neither the x axis nor `--by` (None: no spread).
pub fn seeds_spread(results: &Results, layout: &SweepLayout) -> Option<usize> {
    let key = SEED_KEY.to_string();
    if !results.varying.contains(&key)
        || results.sampled.contains(&key)
        || layout.x == key
        || layout.by.as_ref() == Some(&key)
    {
        return None;
    }
    let mut seeds: Vec<String> = (0..results.len())
        .filter(|&row| results.ok(row))
        .map(|row| results.text(SEED_KEY, row))
        .collect();
    seeds.sort();
    seeds.dedup();
    (seeds.len() >= 2).then_some(seeds.len())
}

/// The keys the sweep charts draw one series per value of: `by`, and
/// the other varying grid keys when the sweep has no sample (not the
/// signal seeds when the charts draw their spread, [`seeds_spread`]).
fn grouping_keys<'a>(results: &'a Results, layout: &'a SweepLayout) -> Vec<&'a String> {
    let mut keys: Vec<&String> = layout.by.iter().collect();
    if results.sampled.is_empty() {
        let spread = seeds_spread(results, layout).is_some();
        keys.extend(results.varying.iter().filter(|k| {
            **k != layout.x && Some(*k) != layout.by.as_ref() && !(spread && *k == SEED_KEY)
        }));
    }
    keys
}

/// Each series' points (several per x: one per seed) as the spread over
/// them, per x: a [`Style::Band`] from the least to the greatest value
/// (unlabelled, in the series' colour) and the series itself through the
/// mean. Non-finite values are left out.
fn spread(series: Vec<Series>) -> Vec<Series> {
    let mut bands = Vec::new();
    let mut means = Vec::new();
    for s in series {
        // (x, mean, min, max), x ascending (the points are sorted by x).
        let mut at: Vec<(f64, f64, f64, f64, usize)> = Vec::new();
        for &(x, y) in s
            .points
            .iter()
            .filter(|(x, y)| x.is_finite() && y.is_finite())
        {
            match at.last_mut() {
                Some(last) if last.0 == x => {
                    last.1 += y;
                    last.2 = last.2.min(y);
                    last.3 = last.3.max(y);
                    last.4 += 1;
                }
                _ => at.push((x, y, y, y, 1)),
            }
        }
        let band: Vec<(f64, f64)> = at
            .iter()
            .map(|p| (p.0, p.2))
            .chain(at.iter().rev().map(|p| (p.0, p.3)))
            .collect();
        bands.push(Series {
            label: None,
            points: band,
            style: Style::Band,
            colour: s.colour,
            variant: s.variant,
        });
        means.push(Series {
            points: at.iter().map(|p| (p.0, p.1 / p.4 as f64)).collect(),
            ..s
        });
    }
    bands.extend(means);
    bands
}

/// The legend group that says what a spread chart draws.
fn spread_legend(seeds: usize) -> LegendGroup {
    LegendGroup {
        title: Some(format!("over {seeds} signal seeds")),
        entries: vec![
            LegendEntry {
                label: "mean".into(),
                colour: None,
                variant: None,
                style: Some(Style::Line),
            },
            LegendEntry {
                label: "min–max".into(),
                colour: None,
                variant: None,
                style: Some(Style::Band),
            },
        ],
    }
}

/// Series of (x, value) for ok cases, one per value of `by` (and of the
/// other varying grid keys when the sweep has no sample), with their
/// legend: the first key's values told by colour and the second's by
/// line dash and marker, each value said once; with three keys or more,
/// one colour and one combined entry per series. Drawn as dots
/// (`dots`), markers (a sample) or lines with markers.
fn grouped(
    results: &Results,
    layout: &SweepLayout,
    dots: bool,
    value: impl Fn(usize) -> Vec<f64>,
) -> (Vec<Series>, Vec<LegendGroup>) {
    let continuous = !results.sampled.is_empty();
    let style = match (dots, continuous) {
        (true, _) => Style::Dots,
        (false, true) => Style::Points,
        (false, false) => Style::LinePoints,
    };
    let others = grouping_keys(results, layout);
    // Per key, its values in order of appearance.
    let mut values: Vec<Vec<String>> = vec![Vec::new(); others.len()];
    // Per series: its value index per key, and its points.
    type Group = (Vec<usize>, Vec<(f64, f64)>);
    let mut groups: Vec<Group> = Vec::new();
    for row in 0..results.len() {
        if !results.ok(row) {
            continue;
        }
        let Some(x) = results.num(&layout.x, row) else {
            continue;
        };
        let key: Vec<usize> = others
            .iter()
            .zip(values.iter_mut())
            .map(|(k, seen)| {
                let v = results.text(k, row);
                seen.iter().position(|s| *s == v).unwrap_or_else(|| {
                    seen.push(v);
                    seen.len() - 1
                })
            })
            .collect();
        let i = match groups.iter().position(|(k, _)| *k == key) {
            Some(i) => i,
            None => {
                groups.push((key, Vec::new()));
                groups.len() - 1
            }
        };
        for y in value(row) {
            groups[i].1.push((x, y));
        }
    }
    let two_keys = others.len() <= 2;
    let series: Vec<Series> = groups
        .into_iter()
        .enumerate()
        .map(|(i, (key, mut points))| {
            points.sort_by(|a, b| a.0.total_cmp(&b.0));
            let label = others
                .iter()
                .zip(&key)
                .map(|(k, v)| {
                    format!(
                        "{k} = {}",
                        values[others.iter().position(|o| o == k).unwrap_or(0)][*v]
                    )
                })
                .collect::<Vec<_>>()
                .join(", ");
            Series {
                label: (!label.is_empty()).then_some(label),
                points,
                style,
                colour: Some(if two_keys {
                    key.first().copied().unwrap_or(0)
                } else {
                    i
                }),
                variant: if two_keys {
                    key.get(1).copied().unwrap_or(0)
                } else {
                    0
                },
            }
        })
        .collect();
    let legend = if !two_keys || others.is_empty() {
        Vec::new()
    } else {
        let mut legend = vec![LegendGroup {
            title: Some(format!("colour: {}", others[0])),
            entries: values[0]
                .iter()
                .enumerate()
                .map(|(c, v)| LegendEntry {
                    label: v.clone(),
                    colour: Some(c),
                    variant: None,
                    style: Some(style),
                })
                .collect(),
        }];
        if let Some(second) = others.get(1) {
            let how = if continuous {
                "marker"
            } else {
                "line and marker"
            };
            legend.push(LegendGroup {
                title: Some(format!("{how}: {second}")),
                entries: values[1]
                    .iter()
                    .enumerate()
                    .map(|(d, v)| LegendEntry {
                        label: v.clone(),
                        colour: None,
                        variant: Some(d),
                        style: Some(style),
                    })
                    .collect(),
            });
        }
        legend
    };
    (series, legend)
}

/// ", by a and b" of the grouping keys (empty: none).
fn by_text(results: &Results, layout: &SweepLayout) -> String {
    let keys: Vec<&str> = grouping_keys(results, layout)
        .iter()
        .map(|k| k.as_str())
        .collect();
    match keys.as_slice() {
        [] => String::new(),
        [one] => format!(", by {one}"),
        [rest @ .., last] => format!(", by {} and {last}", rest.join(", ")),
    }
}

/// A feature against the layout's x axis.
pub fn sweep_figure(results: &Results, layout: &SweepLayout, feature: &str) -> Result<Figure> {
    if !results.columns.contains_key(feature) {
        bail!(
            "no feature `{feature}` in cases.parquet{}",
            crate::text::closest(
                feature,
                raceway_core::FEATURE_COLUMNS.iter().map(|(n, _)| *n)
            )
            .map(|c| format!("; did you mean `{c}`?"))
            .unwrap_or_default()
        );
    }
    let (mut series, mut legend) = grouped(results, layout, false, |row| {
        results.num(feature, row).into_iter().collect()
    });
    let seeds = seeds_spread(results, layout);
    if let Some(seeds) = seeds {
        series = spread(series);
        if legend.is_empty() {
            // The series' own labels (three grouping keys or more), then
            // what the band is.
            legend = crate::analysis::render::series_legend(&series);
        }
        legend.push(spread_legend(seeds));
    }
    let ys = series.iter().flat_map(|s| s.points.iter().map(|p| p.1));
    let y_log = spans_decades(ys);
    let xs = series.iter().flat_map(|s| s.points.iter().map(|p| p.0));
    let x_log = results.log_sampled.contains(&layout.x) || spans_decades(xs);
    Ok(Figure {
        title: format!(
            "{feature} against {}{}{}",
            layout.x,
            by_text(results, layout),
            seeds
                .map(|n| format!(": mean and min–max over {n} seeds"))
                .unwrap_or_default()
        ),
        x_label: results.label(&layout.x),
        y_label: results.label(feature),
        x_log,
        y_log,
        x_range: None,
        series,
        markers: Vec::new(),
        legend,
    })
}

/// The bifurcation diagram: the section's y values against the x axis.
pub fn bifurcation_figure(
    results: &Results,
    layout: &SweepLayout,
    sections: &HashMap<usize, Vec<f64>>,
) -> Figure {
    let (series, legend) = grouped(results, layout, true, |row| {
        sections.get(&results.ids[row]).cloned().unwrap_or_default()
    });
    let xs = series.iter().flat_map(|s| s.points.iter().map(|p| p.0));
    let x_log = results.log_sampled.contains(&layout.x) || spans_decades(xs);
    Figure {
        title: format!(
            "bifurcation diagram: stroboscopic section (once per BPFO period) against {}",
            layout.x
        ),
        x_label: results.label(&layout.x),
        y_label: "inner-ring y at the section (µm)".into(),
        x_log,
        y_log: false,
        x_range: None,
        series,
        markers: Vec::new(),
        legend,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analysis::render::pow10_label;
    use crate::store::folder::pretty_unit;

    #[test]
    fn the_spread_over_seeds_is_a_band_and_a_mean_line() {
        let points = vec![(1.0, 2.0), (1.0, 4.0), (2.0, 1.0), (2.0, 5.0), (2.0, 3.0)];
        let s = Series {
            label: Some("load_n = 1000".into()),
            points,
            style: Style::LinePoints,
            colour: Some(3),
            variant: 1,
        };
        let out = spread(vec![s]);
        assert_eq!(out.len(), 2);
        assert_eq!(out[0].style, Style::Band);
        assert_eq!(out[0].label, None);
        assert_eq!(out[0].colour, Some(3));
        // Lower edge left to right, upper edge back.
        assert_eq!(
            out[0].points,
            vec![(1.0, 2.0), (2.0, 1.0), (2.0, 5.0), (1.0, 4.0)]
        );
        assert_eq!(out[1].style, Style::LinePoints);
        assert_eq!(out[1].label.as_deref(), Some("load_n = 1000"));
        assert_eq!(out[1].points, vec![(1.0, 3.0), (2.0, 3.0)]);
        let legend = spread_legend(4);
        assert_eq!(legend.title.as_deref(), Some("over 4 signal seeds"));
    }

    #[test]
    fn log_axes_only_when_values_span_decades() {
        assert!(spans_decades([0.01, 1.0, 5.0].into_iter()));
        assert!(!spans_decades([3.0, 30.0, 200.0].into_iter()));
        assert!(
            !spans_decades([0.0, 1e-3, 10.0].into_iter()),
            "zero cannot be on a log axis"
        );
        assert_eq!(pow10_label(-3.0), "10⁻³");
        assert_eq!(pow10_label(2.0), "10²");
        assert_eq!(pretty_unit("m/s^2"), "m/s²");
    }
}
