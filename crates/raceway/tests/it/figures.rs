//! Figures a person can read, measured on the SVG render writes: every
//! text's box (its extent estimated from the font size and the character
//! count) lies inside the image, and no data point (a vertex of a line, a
//! marker's centre, a bar's corner: anything drawn before the legend's box)
//! lies under the legend. For every figure kind of the shipped sweeps:
//! case spectra, envelopes and waveforms, sweep charts and bifurcation
//! diagrams of each sweep in `sweeps/` (run short), the sensitivity bar
//! charts of `sensitivity-example.toml` (N = 8) and the calibration
//! figure of `paper-calibration-speed.toml` (a small budget).

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use raceway::analysis::plot::{self, PlotOptions};
use raceway::analysis::render::{self, FIGURE_SIZE, Format};
use raceway::analysis::sensitivity;
use raceway::run::{self, RunOptions};

/// Short records.
const SOLVER: &str = "\n[solver]\nmethod = \"rk4\"\nstep_s = 5e-6\nsettle_s = 0.01\n\
record_s = 0.05\nsample_rate_hz = 5000\noversample = 4\n";

/// Every long table the figures need.
const OUTPUT: &str =
    "[output]\nspectra = true\nspectra_max_hz = 1000\nwaveforms = true\npoincare = true\n";

/// Average advance of a DejaVu Sans character, in em (wider than its
/// lower-case letters', so the estimate errs on the wide side).
const CHAR_EM: f64 = 0.62;

/// The shipped file `name` with its `[solver]` and `[output]` tables
/// replaced by [`SOLVER`] and [`OUTPUT`] (a calibration file has no
/// `[output]`), and `replace`'s pairs applied.
fn shortened(name: &str, replace: &[(&str, &str)]) -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../sweeps")
        .join(name);
    let mut text = std::fs::read_to_string(path).unwrap();
    for (from, to) in replace {
        assert!(text.contains(from), "{name} has no `{from}`");
        text = text.replace(from, to);
    }
    let mut out = String::new();
    let mut skipping = false;
    for line in text.lines() {
        if line.starts_with('[') {
            skipping = line == "[solver]" || line == "[output]";
        }
        if !skipping {
            out.push_str(line);
            out.push('\n');
        }
    }
    let output = if text.contains("[fit]") { "" } else { OUTPUT };
    out + SOLVER + output
}

/// Runs `text` into `dir/name`; the folder.
fn run_short(dir: &Path, name: &str, text: &str) -> PathBuf {
    let file = dir.join(format!("{name}.toml"));
    std::fs::write(&file, text).unwrap();
    let (sweep, text) = raceway::sweep::load_with_text(&file).unwrap();
    let out = dir.join(name);
    run::run(&sweep, &RunOptions::new(&out, text).threads(2)).unwrap();
    out
}

/// A number attribute of `node`.
fn num(node: &roxmltree::Node, name: &str) -> f64 {
    node.attribute(name)
        .unwrap_or_else(|| panic!("no {name} on {node:?}"))
        .parse()
        .unwrap()
}

/// (x0, y0, x1, y1) of a text element: its width from the character count,
/// its height from the font size, placed by its anchor and `dy`; turned
/// for a `rotate(270, …)`.
fn text_box(node: &roxmltree::Node) -> (f64, f64, f64, f64) {
    let text: String = node.text().unwrap_or("").trim().to_string();
    let size = num(node, "font-size");
    let (x, y) = (num(node, "x"), num(node, "y"));
    let width = text.chars().count() as f64 * CHAR_EM * size;
    let (along0, along1) = match node.attribute("text-anchor") {
        Some("middle") => (-width / 2.0, width / 2.0),
        Some("end") => (-width, 0.0),
        _ => (0.0, width),
    };
    let (across0, across1) = match node.attribute("dy") {
        Some("0.76em") => (0.0, 1.2 * size),
        Some("-0.5ex") => (-size, 0.3 * size),
        _ => (-0.9 * size, 0.3 * size),
    };
    if node
        .attribute("transform")
        .is_some_and(|t| t.starts_with("rotate(270"))
    {
        (x + across0, y - along1, x + across1, y - along0)
    } else {
        (x + along0, y + across0, x + along1, y + across1)
    }
}

/// Every vertex or centre an element draws, px.
fn points_of(node: &roxmltree::Node) -> Vec<(f64, f64)> {
    let pairs = |s: &str| -> Vec<(f64, f64)> {
        s.split_whitespace()
            .filter_map(|p| {
                let (a, b) = p.split_once(',')?;
                Some((a.parse().ok()?, b.parse().ok()?))
            })
            .collect()
    };
    match node.tag_name().name() {
        "polyline" | "polygon" => pairs(node.attribute("points").unwrap_or("")),
        "circle" => vec![(num(node, "cx"), num(node, "cy"))],
        "line" => vec![
            (num(node, "x1"), num(node, "y1")),
            (num(node, "x2"), num(node, "y2")),
        ],
        "rect" => {
            let (x, y) = (num(node, "x"), num(node, "y"));
            let (w, h) = (num(node, "width"), num(node, "height"));
            vec![(x, y), (x + w, y + h)]
        }
        _ => Vec::new(),
    }
}

/// The legend's box: the `<rect>` in its border colour, unfilled.
fn is_legend_box(node: &roxmltree::Node) -> bool {
    let c = render::LEGEND_BORDER;
    node.has_tag_name("rect")
        && node.attribute("stroke") == Some(format!("#{:02X}{:02X}{:02X}", c.0, c.1, c.2).as_str())
}

/// The problems of one SVG figure (empty: none); `name` for the message.
fn problems(name: &str, svg: &str) -> Vec<String> {
    let doc = roxmltree::Document::parse(svg).unwrap_or_else(|e| panic!("{name}: {e}"));
    let (w, h) = (FIGURE_SIZE.0 as f64, FIGURE_SIZE.1 as f64);
    let mut out = Vec::new();
    let mut legend: Option<(f64, f64, f64, f64)> = None;
    let mut data: Vec<(f64, f64)> = Vec::new();
    for node in doc.descendants().filter(|n| n.is_element()) {
        if node.has_tag_name("text") {
            let (x0, y0, x1, y1) = text_box(&node);
            if x0 < 0.0 || y0 < 0.0 || x1 > w || y1 > h {
                out.push(format!(
                    "{name}: text {:?} at ({x0:.0}, {y0:.0})–({x1:.0}, {y1:.0}) leaves the {w}×{h} image",
                    node.text().unwrap_or("").trim()
                ));
            }
        } else if is_legend_box(&node) {
            assert!(legend.is_none(), "{name}: two legend boxes");
            let (x, y) = (num(&node, "x"), num(&node, "y"));
            let b = (x, y, x + num(&node, "width"), y + num(&node, "height"));
            if b.0 < 0.0 || b.1 < 0.0 || b.2 > w || b.3 > h {
                out.push(format!("{name}: the legend box {b:?} leaves the image"));
            }
            legend = Some(b);
        } else if legend.is_none() {
            data.extend(points_of(&node));
        }
    }
    if let Some((x0, y0, x1, y1)) = legend {
        let under: Vec<&(f64, f64)> = data
            .iter()
            .filter(|(x, y)| *x > x0 && *x < x1 && *y > y0 && *y < y1)
            .collect();
        if !under.is_empty() {
            out.push(format!(
                "{name}: {} data points under the legend box ({x0}, {y0})–({x1}, {y1}), e.g. {:?}",
                under.len(),
                under[0]
            ));
        }
    }
    out
}

/// Every figure `raceway plot` draws of `dir`, as SVG: (name, svg).
fn plotted(dir: &Path) -> Vec<(String, String)> {
    let out = dir.join("svg");
    let (files, _) = plot::plot(&PlotOptions {
        dir: dir.to_path_buf(),
        case: None,
        filter: None,
        format: Format::Svg,
        linear: false,
        x: None,
        by: None,
        features: Vec::new(),
        out: Some(out),
    })
    .unwrap();
    files
        .iter()
        .map(|f| {
            let name = format!(
                "{}/{}",
                dir.file_name().unwrap().to_string_lossy(),
                f.file_name().unwrap().to_string_lossy()
            );
            (name, std::fs::read_to_string(f).unwrap())
        })
        .collect()
}

#[test]
fn every_figure_of_the_shipped_sweeps_keeps_its_text_inside_and_its_data_clear_of_the_legend() {
    let tmp = tempfile::tempdir().unwrap();
    let mut figures: Vec<(String, String)> = Vec::new();
    for sweep in [
        "faults",
        "doe-example",
        "doe-lhs",
        "paper-defect",
        "paper-speed",
        "rig-pedestal",
        "realistic",
    ] {
        let dir = run_short(tmp.path(), sweep, &shortened(&format!("{sweep}.toml"), &[]));
        figures.extend(plotted(&dir));
    }
    // The kinds: case spectra, envelopes, waveforms; sweep charts; bifurcation.
    for kind in [
        "-spectrum.svg",
        "-envelope.svg",
        "-waveform.svg",
        "/sweep-",
        "bifurcation",
    ] {
        assert!(
            figures.iter().any(|(n, _)| n.contains(kind)),
            "no {kind} figure among {:?}",
            figures.iter().map(|(n, _)| n).collect::<Vec<_>>()
        );
    }
    assert!(
        figures
            .iter()
            .filter(|(_, svg)| svg.contains("#B4B4B4"))
            .count()
            >= 6,
        "the sweep charts have legends"
    );

    let sa = run_short(
        tmp.path(),
        "sensitivity-example",
        &shortened("sensitivity-example.toml", &[("n = 256", "n = 8")]),
    );
    let (indices, _) = sensitivity::analyse(&sensitivity::Options {
        dir: sa,
        features: Vec::new(),
        bootstrap: 20,
        seed: 1,
    })
    .unwrap();
    for f in indices.features.iter().filter(|f| f.note.is_none()).take(4) {
        let chart = sensitivity::output::chart(&indices, f);
        let svg = render::render_bars_svg(&chart, FIGURE_SIZE).unwrap();
        figures.push((format!("sensitivity-{}", f.feature), svg));
    }

    let cal_text = shortened(
        "paper-calibration-speed.toml",
        &[
            ("starts = 32", "starts = 3"),
            ("refine = 3", "refine = 1"),
            ("budget = 300", "budget = 16"),
        ],
    );
    let cal_file = tmp.path().join("paper-calibration-speed.toml");
    std::fs::write(&cal_file, cal_text).unwrap();
    let (cal, _) = raceway::calibrate::load(&cal_file).unwrap();
    let options =
        raceway::calibrate::CalibrateOptions::new(2).events(Arc::new(raceway::events::NoEvents));
    let outcome = raceway::calibrate::calibrate(&cal, &options, &AtomicBool::new(false)).unwrap();
    let fig = raceway::calibrate::output::figure(&cal, &outcome);
    figures.push((
        "calibration".into(),
        render::render_svg(&fig, FIGURE_SIZE).unwrap(),
    ));

    let found: Vec<String> = figures
        .iter()
        .flat_map(|(n, svg)| problems(n, svg))
        .collect();
    assert!(
        found.is_empty(),
        "{} problems:\n{}",
        found.len(),
        found.join("\n")
    );
}

#[test]
fn the_measure_sees_a_legend_on_the_data_and_a_title_off_the_image() {
    // The old layout, drawn here by hand: a title wider than the image and
    // a legend box over a line's vertex.
    let svg = "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"1000\" height=\"600\">\
        <text x=\"500\" y=\"10\" dy=\"0.76em\" text-anchor=\"middle\" font-size=\"17\">case 7 (defect_location = inner, speed_rpm = 1200, defect_amplitude_um = 20): squared-envelope spectrum</text>\
        <polyline points=\"100,500 944,100 \"/>\
        <rect x=\"620\" y=\"40\" width=\"360\" height=\"120\" fill=\"none\" stroke=\"#B4B4B4\"/>\
        <polyline points=\"630,50 650,50 \"/></svg>";
    let found = problems("hand-made", svg);
    assert_eq!(found.len(), 2, "{found:?}");
    assert!(
        found[0].contains("leaves the") && found[1].contains("1 data points under"),
        "{found:?}"
    );
}
