//! `raceway plot`: figures of a results folder, as PNG or SVG.
//!
//! Per case: the amplitude spectrum (BPFO harmonics and the shaft line
//! marked), the squared-envelope spectrum (BPFO harmonics marked) and, when
//! the run kept waveforms, three BPFO periods of ÿ. For the sweep: each chosen
//! feature against one parameter, one line per value of a second, and the
//! bifurcation diagram (the stroboscopic section's y values against a
//! parameter). Figures are described as data ([`Figure`]) and rendered by
//! plotters; PNG text uses the DejaVu Sans font compiled into the binary, so
//! no system font is needed.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Once;

use anyhow::{Context, Result, bail};
use arrow::array::{Array, AsArray, RecordBatch};
use arrow::datatypes::{DataType, Float64Type, Int64Type};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::FontStyle;

use crate::sweep::keys::{self, KEYS};

/// Width and height of every figure, px.
pub const FIGURE_SIZE: (u32, u32) = (1000, 600);
/// The features charted by default.
pub const DEFAULT_FEATURES: &[&str] = &[
    "bpfo_peak_amp_ms2",
    "rms_ms2",
    "env_bpfo_amp_ms2sq",
    "kurtosis",
];
/// Font family the embedded font is registered under.
const FONT: &str = "sans-serif";
static FONT_BYTES: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");
static REGISTER: Once = Once::new();

fn register_font() {
    REGISTER.call_once(|| {
        // The bytes are a valid TrueType font, compiled in.
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, FONT_BYTES);
    });
}

/// PNG or SVG.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    /// Raster, with the embedded font.
    Png,
    /// Vector.
    Svg,
}

impl Format {
    /// File extension.
    pub fn ext(self) -> &'static str {
        match self {
            Format::Png => "png",
            Format::Svg => "svg",
        }
    }
}

/// How a series is drawn.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Style {
    /// Connected line.
    Line,
    /// Line with markers.
    LinePoints,
    /// Markers only.
    Points,
    /// Small dots (many points).
    Dots,
}

/// One series of a figure.
#[derive(Clone, Debug)]
pub struct Series {
    /// Legend text (None: no legend entry).
    pub label: Option<String>,
    /// (x, y) in data units.
    pub points: Vec<(f64, f64)>,
    /// How it is drawn.
    pub style: Style,
}

/// A marked frequency.
#[derive(Clone, Debug)]
pub struct Marker {
    /// Position, x units.
    pub x: f64,
    /// Text at the top.
    pub label: String,
    /// 0: BPFO family, 1: shaft.
    pub kind: usize,
}

/// A figure as data.
#[derive(Clone, Debug)]
pub struct Figure {
    /// Title.
    pub title: String,
    /// x-axis label, with unit.
    pub x_label: String,
    /// y-axis label, with unit.
    pub y_label: String,
    /// Logarithmic x axis.
    pub x_log: bool,
    /// Logarithmic y axis.
    pub y_log: bool,
    /// x range, data units (None: from the data).
    pub x_range: Option<(f64, f64)>,
    /// The series.
    pub series: Vec<Series>,
    /// Vertical markers.
    pub markers: Vec<Marker>,
}

const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];
const MARKER_COLORS: [RGBColor; 2] = [RGBColor(200, 30, 30), RGBColor(20, 140, 20)];

/// Most legend entries drawn.
const MAX_LEGEND: usize = 12;

/// "10⁻³" for integer exponents, else a short number.
fn pow10_label(v: f64) -> String {
    if (v - v.round()).abs() < 1e-9 {
        let k = v.round() as i64;
        let sup: String = k
            .to_string()
            .chars()
            .map(|c| match c {
                '-' => '⁻',
                '0' => '⁰',
                '1' => '¹',
                '2' => '²',
                '3' => '³',
                '4' => '⁴',
                '5' => '⁵',
                '6' => '⁶',
                '7' => '⁷',
                '8' => '⁸',
                _ => '⁹',
            })
            .collect();
        format!("10{sup}")
    } else {
        short_number(10f64.powf(v))
    }
}

/// A compact tick label.
fn short_number(x: f64) -> String {
    let a = x.abs();
    if a == 0.0 {
        "0".into()
    } else if !(1e-3..1e5).contains(&a) {
        format!("{x:.1e}")
    } else {
        let s = format!("{x:.4}");
        let s = s.trim_end_matches('0').trim_end_matches('.');
        s.to_string()
    }
}

/// Data range of a set of values, widened when empty or flat.
fn span(values: impl Iterator<Item = f64>, log: bool) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values {
        if v.is_finite() {
            lo = lo.min(v);
            hi = hi.max(v);
        }
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if log {
        return (
            lo.floor(),
            if hi.ceil() > lo.floor() {
                hi.ceil()
            } else {
                lo.floor() + 1.0
            },
        );
    }
    if hi - lo <= 1e-12 * hi.abs().max(1e-300) {
        let pad = if hi == 0.0 { 1.0 } else { 0.05 * hi.abs() };
        return (lo - pad, hi + pad);
    }
    let pad = 0.05 * (hi - lo);
    (lo - pad, hi + pad)
}

/// Draws `fig` on `root`.
pub fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, fig: &Figure) -> Result<()>
where
    DB::ErrorType: 'static,
{
    register_font();
    let tx = |x: f64| if fig.x_log { x.log10() } else { x };
    let ty = |y: f64| if fig.y_log { y.log10() } else { y };
    let keep = |x: f64, y: f64| {
        x.is_finite() && y.is_finite() && (!fig.x_log || x > 0.0) && (!fig.y_log || y > 0.0)
    };
    root.fill(&WHITE).map_err(|e| anyhow::anyhow!("{e}"))?;
    let xs = fig
        .series
        .iter()
        .flat_map(|s| s.points.iter())
        .filter(|(x, y)| keep(*x, *y))
        .map(|(x, _)| tx(*x));
    let (x0, x1) = match fig.x_range {
        Some((a, b)) => (tx(a), tx(b)),
        None => span(xs, fig.x_log),
    };
    let ys = fig
        .series
        .iter()
        .flat_map(|s| s.points.iter())
        .filter(|(x, y)| keep(*x, *y) && (fig.x_range.is_none() || (tx(*x) >= x0 && tx(*x) <= x1)))
        .map(|(_, y)| ty(*y));
    let (y0, y1) = span(ys, fig.y_log);
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| anyhow::anyhow!("drawing: {e}");
    let mut chart = ChartBuilder::on(root)
        .caption(&fig.title, (FONT, 22))
        .margin(14)
        .x_label_area_size(50)
        .y_label_area_size(80)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(err)?;
    let x_fmt = |v: &f64| {
        if fig.x_log {
            pow10_label(*v)
        } else {
            short_number(*v)
        }
    };
    let y_fmt = |v: &f64| {
        if fig.y_log {
            pow10_label(*v)
        } else {
            short_number(*v)
        }
    };
    let decades = |a: f64, b: f64| ((b - a).round() as usize + 1).clamp(2, 12);
    chart
        .configure_mesh()
        .x_desc(fig.x_label.as_str())
        .y_desc(fig.y_label.as_str())
        .x_labels(if fig.x_log { decades(x0, x1) } else { 10 })
        .y_labels(if fig.y_log { decades(y0, y1) } else { 8 })
        .x_label_formatter(&x_fmt)
        .y_label_formatter(&y_fmt)
        .label_style((FONT, 15))
        .axis_desc_style((FONT, 17))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(err)?;

    // Labels closer than this to the previous one of their kind are left out.
    let min_gap = 0.045 * (x1 - x0);
    let mut last_label = [f64::NEG_INFINITY; 2];
    for m in &fig.markers {
        let x = tx(m.x);
        if !(x0..=x1).contains(&x) {
            continue;
        }
        let kind = m.kind.min(1);
        let label = if !m.label.is_empty() && x - last_label[kind] >= min_gap {
            last_label[kind] = x;
            m.label.clone()
        } else {
            String::new()
        };
        // Shaft labels sit below the BPFO ones.
        let label_y = y1 - (y1 - y0) * 0.045 * kind as f64;
        let color = MARKER_COLORS[kind];
        chart
            .draw_series(DashedLineSeries::new(
                [(x, y0), (x, y1)],
                6,
                4,
                color.mix(0.7).stroke_width(1),
            ))
            .map_err(err)?;
        if label.is_empty() {
            continue;
        }
        chart
            .draw_series(std::iter::once(Text::new(
                label,
                (x, label_y),
                (FONT, 13).into_font().color(&color),
            )))
            .map_err(err)?;
    }

    let mut legend = 0;
    for (i, s) in fig.series.iter().enumerate() {
        let color = PALETTE[i % PALETTE.len()];
        let pts: Vec<(f64, f64)> = s
            .points
            .iter()
            .filter(|(x, y)| keep(*x, *y))
            .map(|(x, y)| (tx(*x), ty(*y)))
            .filter(|(x, _)| *x >= x0 && *x <= x1)
            .collect();
        let anno = match s.style {
            Style::Line => chart
                .draw_series(LineSeries::new(pts, color.stroke_width(1)))
                .map_err(err)?,
            Style::LinePoints => {
                chart
                    .draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))
                    .map_err(err)?;
                chart
                    .draw_series(pts.iter().map(|p| Circle::new(*p, 4, color.filled())))
                    .map_err(err)?
            }
            Style::Points => chart
                .draw_series(pts.iter().map(|p| Circle::new(*p, 4, color.filled())))
                .map_err(err)?,
            Style::Dots => chart
                .draw_series(pts.iter().map(|p| Circle::new(*p, 2, color.filled())))
                .map_err(err)?,
        };
        if let Some(label) = &s.label
            && legend < MAX_LEGEND
        {
            legend += 1;
            anno.label(label.as_str()).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(3))
            });
        }
    }
    if legend > 0 {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(180, 180, 180))
            .label_font((FONT, 14))
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(err)?;
    }
    root.present().map_err(|e| anyhow::anyhow!("{e}"))?;
    Ok(())
}

/// Renders `fig` to PNG bytes of [`FIGURE_SIZE`] (or `size`).
pub fn render_png(fig: &Figure, size: (u32, u32)) -> Result<Vec<u8>> {
    let mut rgb = vec![0u8; size.0 as usize * size.1 as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area();
        draw(&root, fig)?;
    }
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, size.0, size.1);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header().context("encoding PNG")?;
        w.write_image_data(&rgb).context("encoding PNG")?;
    }
    Ok(out)
}

/// Renders `fig` to an SVG document.
pub fn render_svg(fig: &Figure, size: (u32, u32)) -> Result<String> {
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, size).into_drawing_area();
        draw(&root, fig)?;
    }
    Ok(out)
}

// ---------------------------------------------------------------------------
// Reading a results folder.

/// A column of `cases.parquet`, as read.
#[derive(Clone, Debug)]
pub enum Column {
    /// Numbers (Int64 columns are widened).
    Num(Vec<Option<f64>>),
    /// Words.
    Text(Vec<Option<String>>),
}

/// A results folder, read for plotting.
#[derive(Debug)]
pub struct Results {
    /// The folder.
    pub dir: PathBuf,
    /// summary.json (Null when absent).
    pub summary: serde_json::Value,
    /// case_id of each row.
    pub ids: Vec<usize>,
    /// Every column by name.
    pub columns: BTreeMap<String, Column>,
    /// Unit of each column (Arrow field metadata).
    pub units: BTreeMap<String, String>,
    /// Keys that vary between cases, in the sweep's order.
    pub varying: Vec<String>,
    /// Of those, the ones that were sampled (continuous).
    pub sampled: Vec<String>,
    /// Sampled keys on a log scale.
    pub log_sampled: Vec<String>,
}

fn read_parquet(path: &Path) -> Result<RecordBatch> {
    let file = File::open(path).with_context(|| format!("opening {}", path.display()))?;
    let builder = ParquetRecordBatchReaderBuilder::try_new(file)
        .with_context(|| format!("reading {}", path.display()))?;
    let schema = builder.schema().clone();
    let batches: Vec<RecordBatch> = builder
        .build()?
        .collect::<std::result::Result<_, _>>()
        .with_context(|| format!("reading {}", path.display()))?;
    Ok(arrow::compute::concat_batches(&schema, &batches)?)
}

fn num_column(batch: &RecordBatch, name: &str) -> Option<Vec<Option<f64>>> {
    let a = batch.column_by_name(name)?;
    match a.data_type() {
        DataType::Float64 => Some(a.as_primitive::<Float64Type>().iter().collect()),
        DataType::Int64 => Some(
            a.as_primitive::<Int64Type>()
                .iter()
                .map(|v| v.map(|x| x as f64))
                .collect(),
        ),
        _ => None,
    }
}

impl Results {
    /// Reads `dir/cases.parquet` and `dir/summary.json`.
    pub fn read(dir: &Path) -> Result<Results> {
        let cases = dir.join("cases.parquet");
        if !cases.exists() {
            bail!(
                "{} has no cases.parquet: is it a results folder of `raceway run`?",
                dir.display()
            );
        }
        let batch = read_parquet(&cases)?;
        let summary = match std::fs::read_to_string(dir.join("summary.json")) {
            Ok(text) => serde_json::from_str(&text).context("reading summary.json")?,
            Err(_) => serde_json::Value::Null,
        };
        let mut columns = BTreeMap::new();
        let mut units = BTreeMap::new();
        for field in batch.schema().fields() {
            let name = field.name().clone();
            if let Some(u) = field.metadata().get("unit") {
                units.insert(name.clone(), u.clone());
            }
            let col = match field.data_type() {
                DataType::Utf8 => Column::Text(
                    batch
                        .column_by_name(&name)
                        .map(|a| {
                            a.as_string::<i32>()
                                .iter()
                                .map(|s| s.map(str::to_string))
                                .collect()
                        })
                        .unwrap_or_default(),
                ),
                _ => match num_column(&batch, &name) {
                    Some(v) => Column::Num(v),
                    None => continue,
                },
            };
            columns.insert(name, col);
        }
        let ids: Vec<usize> = match columns.get("case_id") {
            Some(Column::Num(v)) => v.iter().map(|x| x.unwrap_or(0.0) as usize).collect(),
            _ => bail!("cases.parquet has no case_id column"),
        };
        // The sweep's own order of its varying keys (axes, then sampled),
        // then any other key column that varies (e.g. merged results).
        let mut varying: Vec<String> = Vec::new();
        let mut sampled = Vec::new();
        let mut log_sampled = Vec::new();
        if let Some(axes) = summary["axes"].as_array() {
            varying.extend(
                axes.iter()
                    .filter_map(|a| a["key"].as_str().map(String::from)),
            );
        }
        if let Some(params) = summary["sample"]["parameters"].as_array() {
            for p in params {
                if let Some(k) = p["key"].as_str() {
                    varying.push(k.to_string());
                    sampled.push(k.to_string());
                    if p["scale"] == "log" {
                        log_sampled.push(k.to_string());
                    }
                }
            }
        }
        let mut results = Results {
            dir: dir.to_path_buf(),
            summary,
            ids,
            columns,
            units,
            varying,
            sampled,
            log_sampled,
        };
        for k in KEYS {
            if !results.varying.iter().any(|v| v == k.name) && results.distinct(k.name).len() > 1 {
                results.varying.push(k.name.to_string());
            }
        }
        let varying = std::mem::take(&mut results.varying);
        results.varying = varying
            .into_iter()
            .filter(|k| results.distinct(k).len() > 1)
            .collect();
        Ok(results)
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.ids.len()
    }

    /// Row of case `id`.
    pub fn row_of(&self, id: usize) -> Option<usize> {
        self.ids.iter().position(|&i| i == id)
    }

    /// Numeric value of `col` in `row`.
    pub fn num(&self, col: &str, row: usize) -> Option<f64> {
        match self.columns.get(col)? {
            Column::Num(v) => v[row],
            Column::Text(_) => None,
        }
    }

    /// `col` in `row` as display text.
    pub fn text(&self, col: &str, row: usize) -> String {
        match self.columns.get(col) {
            Some(Column::Num(v)) => v[row].map_or_else(|| "-".into(), keys::fmt_real),
            Some(Column::Text(v)) => v[row].clone().unwrap_or_else(|| "-".into()),
            None => "-".into(),
        }
    }

    /// Whether case in `row` ran ok.
    pub fn ok(&self, row: usize) -> bool {
        self.text("status", row) == "ok"
    }

    /// Distinct display values of `col`, in first-seen order.
    pub fn distinct(&self, col: &str) -> Vec<String> {
        let mut seen: Vec<String> = Vec::new();
        if !self.columns.contains_key(col) {
            return seen;
        }
        for r in 0..self.len() {
            let t = self.text(col, r);
            if !seen.contains(&t) {
                seen.push(t);
            }
        }
        seen
    }

    /// "speed_rpm = 600, defect_amplitude_um = 10".
    pub fn describe(&self, row: usize) -> String {
        self.varying
            .iter()
            .map(|k| format!("{k} = {}", self.text(k, row)))
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// The unit of a column for an axis label: "speed_rpm (rpm)".
    pub fn label(&self, col: &str) -> String {
        match self.units.get(col).map(String::as_str) {
            None | Some("") | Some("1") => format!("{col} (1)"),
            Some(u) => format!("{col} ({})", pretty_unit(u)),
        }
    }

    /// Rows matching `--case` / `--where`; all rows when neither is given.
    pub fn select(&self, case: Option<usize>, filter: Option<&str>) -> Result<Vec<usize>> {
        let mut rows: Vec<usize> = (0..self.len()).collect();
        if let Some(id) = case {
            match self.row_of(id) {
                Some(r) => rows = vec![r],
                None => bail!(
                    "no case {id} in {} (case_id 0..{})",
                    self.dir.display(),
                    self.len()
                ),
            }
        }
        if let Some(filter) = filter {
            for cond in filter.split(',').map(str::trim).filter(|c| !c.is_empty()) {
                let Some((k, v)) = cond.split_once('=') else {
                    bail!(
                        "--where: `{cond}` is not KEY=VALUE (e.g. speed_rpm=1200,defect_amplitude_um=10)"
                    );
                };
                let (k, v) = (k.trim(), v.trim().trim_matches('"'));
                let Some(col) = self.columns.get(k) else {
                    bail!(
                        "--where: no column `{k}` in cases.parquet{}; the varying keys are: {}",
                        crate::text::closest(k, self.columns.keys().map(String::as_str))
                            .map(|c| format!(" (did you mean `{c}`?)"))
                            .unwrap_or_default(),
                        self.varying.join(", ")
                    );
                };
                rows.retain(|&r| match col {
                    Column::Num(vals) => match (vals[r], v.parse::<f64>()) {
                        (Some(a), Ok(b)) => (a - b).abs() <= 1e-9 * b.abs().max(1e-300),
                        _ => false,
                    },
                    Column::Text(vals) => vals[r].as_deref() == Some(v),
                });
            }
            if rows.is_empty() {
                bail!(
                    "--where {filter}: no case matches; values of the varying keys: {}",
                    self.varying
                        .iter()
                        .map(|k| {
                            let d = self.distinct(k);
                            if d.len() > 8 {
                                format!("{k} ({} values)", d.len())
                            } else {
                                format!("{k} in [{}]", d.join(", "))
                            }
                        })
                        .collect::<Vec<_>>()
                        .join("; ")
                );
            }
        }
        Ok(rows)
    }
}

/// "m/s^2" → "m/s²", "um" → "µm".
pub fn pretty_unit(u: &str) -> String {
    match u {
        "um" => "µm".into(),
        "m/s^2" => "m/s²".into(),
        "(m/s^2)^2" => "(m/s²)²".into(),
        other => other.into(),
    }
}

/// One case's spectra as stored in `spectra.parquet`.
#[derive(Clone, Debug, Default)]
pub struct CaseSpectrum {
    /// Bin frequencies, Hz.
    pub freq_hz: Vec<f64>,
    /// Amplitude spectrum, m/s².
    pub amp_ms2: Vec<f64>,
    /// Squared-envelope spectrum, (m/s²)².
    pub env_amp_ms2sq: Vec<f64>,
}

/// Reads a long table (`case_id` + numeric columns) grouped by case.
fn read_long(path: &Path, cols: &[&str]) -> Result<HashMap<usize, Vec<Vec<f64>>>> {
    let batch = read_parquet(path)?;
    let ids = num_column(&batch, "case_id").context("no case_id column")?;
    let data: Vec<Vec<Option<f64>>> = cols
        .iter()
        .map(|c| {
            num_column(&batch, c).with_context(|| format!("{}: no column {c}", path.display()))
        })
        .collect::<Result<_>>()?;
    let mut out: HashMap<usize, Vec<Vec<f64>>> = HashMap::new();
    for (r, id) in ids.iter().enumerate() {
        let entry = out
            .entry(id.unwrap_or(0.0) as usize)
            .or_insert_with(|| vec![Vec::new(); cols.len()]);
        for (j, col) in data.iter().enumerate() {
            entry[j].push(col[r].unwrap_or(f64::NAN));
        }
    }
    Ok(out)
}

/// `spectra.parquet` by case, or None when the run did not write it.
pub fn read_spectra(dir: &Path) -> Result<Option<HashMap<usize, CaseSpectrum>>> {
    let path = dir.join("spectra.parquet");
    if !path.exists() {
        return Ok(None);
    }
    let long = read_long(&path, &["freq_hz", "amp_ms2", "env_amp_ms2sq"])?;
    Ok(Some(
        long.into_iter()
            .map(|(id, mut v)| {
                let env = v.pop().unwrap_or_default();
                let amp = v.pop().unwrap_or_default();
                let freq = v.pop().unwrap_or_default();
                (
                    id,
                    CaseSpectrum {
                        freq_hz: freq,
                        amp_ms2: amp,
                        env_amp_ms2sq: env,
                    },
                )
            })
            .collect(),
    ))
}

/// Waveforms by case: (t_s, accel_y_ms2).
pub type Waveforms = HashMap<usize, (Vec<f64>, Vec<f64>)>;

/// `waveforms.parquet` by case.
pub fn read_waveforms(dir: &Path) -> Result<Option<Waveforms>> {
    let path = dir.join("waveforms.parquet");
    if !path.exists() {
        return Ok(None);
    }
    let long = read_long(&path, &["t_s", "accel_y_ms2"])?;
    Ok(Some(
        long.into_iter()
            .map(|(id, mut v)| {
                let a = v.pop().unwrap_or_default();
                let t = v.pop().unwrap_or_default();
                (id, (t, a))
            })
            .collect(),
    ))
}

/// `poincare.parquet` by case: the section's y values, µm.
pub fn read_sections(dir: &Path) -> Result<Option<HashMap<usize, Vec<f64>>>> {
    let path = dir.join("poincare.parquet");
    if !path.exists() {
        return Ok(None);
    }
    let long = read_long(&path, &["y_um"])?;
    Ok(Some(
        long.into_iter()
            .map(|(id, mut v)| (id, v.pop().unwrap_or_default()))
            .collect(),
    ))
}

// ---------------------------------------------------------------------------
// The figures.

fn harmonic_markers(results: &Results, row: usize, max_hz: f64, shaft: bool) -> Vec<Marker> {
    let mut out = Vec::new();
    if let Some(bpfo) = results.num("bpfo_hz", row).filter(|b| *b > 0.0) {
        let mut k = 1;
        while k as f64 * bpfo <= max_hz && k <= 40 {
            out.push(Marker {
                x: k as f64 * bpfo,
                label: if k == 1 {
                    "BPFO".into()
                } else if k <= 5 {
                    format!("{k}×")
                } else {
                    String::new()
                },
                kind: 0,
            });
            k += 1;
        }
    }
    if shaft && let Some(fs) = results.num("shaft_hz", row).filter(|f| *f > 0.0) {
        out.push(Marker {
            x: fs,
            label: "f_s".into(),
            kind: 1,
        });
    }
    out
}

fn case_title(results: &Results, row: usize, what: &str) -> String {
    let d = results.describe(row);
    if d.is_empty() {
        format!("case {}: {what}", results.ids[row])
    } else {
        format!("case {} ({d}): {what}", results.ids[row])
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
        series: vec![Series {
            label: None,
            points: s
                .freq_hz
                .iter()
                .zip(&s.amp_ms2)
                .map(|(f, a)| (*f, *a))
                .collect(),
            style: Style::Line,
        }],
        markers: harmonic_markers(results, row, max_hz, true),
    }
}

/// The squared-envelope spectrum of one case, BPFO harmonics marked.
pub fn envelope_figure(results: &Results, row: usize, s: &CaseSpectrum, log: bool) -> Figure {
    let top = s.freq_hz.last().copied().unwrap_or(1.0);
    // Up to 10 × BPFO (the envelope's content is at its harmonics).
    let max_hz = results
        .num("bpfo_hz", row)
        .map_or(top, |b| (10.5 * b).min(top));
    Figure {
        title: case_title(results, row, "squared-envelope spectrum"),
        x_label: "frequency (Hz)".into(),
        y_label: "squared-envelope amplitude ((m/s²)²)".into(),
        x_log: false,
        y_log: log,
        x_range: Some((0.0, max_hz)),
        series: vec![Series {
            label: None,
            points: s
                .freq_hz
                .iter()
                .zip(&s.env_amp_ms2sq)
                .skip(1) // the DC bin is the mean square
                .map(|(f, a)| (*f, *a))
                .collect(),
            style: Style::Line,
        }],
        markers: harmonic_markers(results, row, max_hz, false),
    }
}

/// Three BPFO periods of ÿ from the start of the record.
pub fn waveform_figure(results: &Results, row: usize, t: &[f64], a: &[f64]) -> Figure {
    let t0 = t.first().copied().unwrap_or(0.0);
    let len = results
        .num("bpfo_hz", row)
        .filter(|b| *b > 0.0)
        .map_or(f64::INFINITY, |b| 3.0 / b);
    Figure {
        title: case_title(results, row, "ÿ over three BPFO periods"),
        x_label: "time from record start (ms)".into(),
        y_label: "inner-ring acceleration ÿ (m/s²)".into(),
        x_log: false,
        y_log: false,
        x_range: None,
        series: vec![Series {
            label: None,
            points: t
                .iter()
                .zip(a)
                .take_while(|(ti, _)| **ti - t0 <= len)
                .map(|(ti, ai)| ((ti - t0) * 1e3, *ai))
                .collect(),
            style: Style::Line,
        }],
        markers: Vec::new(),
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
            None => match results
                .varying
                .iter()
                .find(|k| *k == "speed_rpm")
                .or_else(|| results.varying.first())
            {
                Some(k) => k.clone(),
                None => return Ok(None),
            },
        };
        let by = match by {
            Some(b) => Some(b.to_string()),
            // A grid axis: a sampled key has a value per case, not lines.
            None => results
                .varying
                .iter()
                .filter(|k| **k != x)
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

/// Series of (x, value) for ok cases, one per value of `by` (and of the
/// other varying grid keys when the sweep has no sample).
fn grouped(
    results: &Results,
    layout: &SweepLayout,
    value: impl Fn(usize) -> Vec<f64>,
) -> (Vec<Series>, bool) {
    let continuous = !results.sampled.is_empty();
    let others: Vec<&String> = if continuous {
        layout.by.iter().collect()
    } else {
        let mut o: Vec<&String> = layout.by.iter().collect();
        o.extend(
            results
                .varying
                .iter()
                .filter(|k| **k != layout.x && Some(*k) != layout.by.as_ref()),
        );
        o
    };
    let mut groups: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
    for row in 0..results.len() {
        if !results.ok(row) {
            continue;
        }
        let Some(x) = results.num(&layout.x, row) else {
            continue;
        };
        let label = others
            .iter()
            .map(|k| format!("{k} = {}", results.text(k, row)))
            .collect::<Vec<_>>()
            .join(", ");
        let i = match groups.iter().position(|(l, _)| *l == label) {
            Some(i) => i,
            None => {
                groups.push((label, Vec::new()));
                groups.len() - 1
            }
        };
        for y in value(row) {
            groups[i].1.push((x, y));
        }
    }
    let series = groups
        .into_iter()
        .map(|(label, mut points)| {
            points.sort_by(|a, b| a.0.total_cmp(&b.0));
            Series {
                label: (!label.is_empty()).then_some(label),
                points,
                style: if continuous {
                    Style::Points
                } else {
                    Style::LinePoints
                },
            }
        })
        .collect();
    (series, continuous)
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
    let (series, _) = grouped(results, layout, |row| {
        results.num(feature, row).into_iter().collect()
    });
    let ys = series.iter().flat_map(|s| s.points.iter().map(|p| p.1));
    let y_log = spans_decades(ys);
    let xs = series.iter().flat_map(|s| s.points.iter().map(|p| p.0));
    let x_log = results.log_sampled.contains(&layout.x) || spans_decades(xs);
    Ok(Figure {
        title: format!(
            "{feature} against {}{}",
            layout.x,
            layout
                .by
                .as_ref()
                .map(|b| format!(", by {b}"))
                .unwrap_or_default()
        ),
        x_label: results.label(&layout.x),
        y_label: results.label(feature),
        x_log,
        y_log,
        x_range: None,
        series,
        markers: Vec::new(),
    })
}

/// The bifurcation diagram: the section's y values against the x axis.
pub fn bifurcation_figure(
    results: &Results,
    layout: &SweepLayout,
    sections: &HashMap<usize, Vec<f64>>,
) -> Figure {
    let (mut series, _) = grouped(results, layout, |row| {
        sections.get(&results.ids[row]).cloned().unwrap_or_default()
    });
    for s in &mut series {
        s.style = Style::Dots;
    }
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
    }
}

// ---------------------------------------------------------------------------
// `raceway plot`.

/// What `raceway plot` was asked for.
#[derive(Clone, Debug)]
pub struct PlotOptions {
    /// Results folder.
    pub dir: PathBuf,
    /// `--case`.
    pub case: Option<usize>,
    /// `--where`.
    pub filter: Option<String>,
    /// PNG or SVG.
    pub format: Format,
    /// Linear amplitude axes for the spectra (default log).
    pub linear: bool,
    /// Sweep chart x axis.
    pub x: Option<String>,
    /// Sweep chart line grouping.
    pub by: Option<String>,
    /// Features to chart.
    pub features: Vec<String>,
    /// Output folder (default DIR/plots).
    pub out: Option<PathBuf>,
}

fn save(
    dir: &Path,
    name: &str,
    fig: &Figure,
    format: Format,
    files: &mut Vec<PathBuf>,
) -> Result<()> {
    use std::io::Write;
    let file_name = format!("{name}.{}", format.ext());
    let bytes = match format {
        Format::Png => render_png(fig, FIGURE_SIZE)?,
        Format::Svg => render_svg(fig, FIGURE_SIZE)?.into_bytes(),
    };
    // Written under a temporary name and renamed, like the results.
    let (pending, mut f) = crate::store::output::PendingFile::create(dir, &file_name)?;
    f.write_all(&bytes)
        .with_context(|| format!("writing {}", dir.join(&file_name).display()))?;
    drop(f);
    files.push(pending.commit()?);
    Ok(())
}

/// Writes the figures; returns the files written and notes on what was not
/// drawn (e.g. no spectra in the results).
pub fn plot(opts: &PlotOptions) -> Result<(Vec<PathBuf>, Vec<String>)> {
    let results = Results::read(&opts.dir)?;
    let out = opts.out.clone().unwrap_or_else(|| opts.dir.join("plots"));
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let selected = opts.case.is_some() || opts.filter.is_some();
    let rows = results.select(opts.case, opts.filter.as_deref())?;
    let mut files = Vec::new();
    let mut notes = Vec::new();
    let log = !opts.linear;

    let spectra = read_spectra(&opts.dir)?;
    let waveforms = read_waveforms(&opts.dir)?;
    match &spectra {
        None if selected => bail!(
            "{} has no spectra.parquet: run the sweep with `spectra = true` in [output]",
            opts.dir.display()
        ),
        None => notes.push("no spectra.parquet (output.spectra = false): no case spectra".into()),
        Some(_) => {}
    }
    for &row in &rows {
        let id = results.ids[row];
        if !results.ok(row) {
            notes.push(format!("case {id} failed: no figures"));
            continue;
        }
        if let Some(s) = spectra.as_ref().and_then(|m| m.get(&id)) {
            save(
                &out,
                &format!("case-{id}-spectrum"),
                &spectrum_figure(&results, row, s, log),
                opts.format,
                &mut files,
            )?;
            save(
                &out,
                &format!("case-{id}-envelope"),
                &envelope_figure(&results, row, s, log),
                opts.format,
                &mut files,
            )?;
        }
        if let Some((t, a)) = waveforms.as_ref().and_then(|m| m.get(&id)) {
            save(
                &out,
                &format!("case-{id}-waveform"),
                &waveform_figure(&results, row, t, a),
                opts.format,
                &mut files,
            )?;
        }
    }
    if waveforms.is_none() {
        notes.push("no waveforms.parquet (output.waveforms = false): no time waveforms".into());
    }

    // Sweep charts: only for the whole sweep (no selection), or when asked
    // for through --x.
    if !selected || opts.x.is_some() {
        match SweepLayout::choose(&results, opts.x.as_deref(), opts.by.as_deref())? {
            None => notes.push("no parameter varies: no sweep charts".into()),
            Some(layout) => {
                let features: Vec<String> = if opts.features.is_empty() {
                    DEFAULT_FEATURES.iter().map(|s| s.to_string()).collect()
                } else {
                    opts.features.clone()
                };
                for f in &features {
                    let fig = sweep_figure(&results, &layout, f)?;
                    save(&out, &format!("sweep-{f}"), &fig, opts.format, &mut files)?;
                }
                match read_sections(&opts.dir)? {
                    Some(sections) => {
                        let fig = bifurcation_figure(&results, &layout, &sections);
                        save(&out, "bifurcation", &fig, opts.format, &mut files)?;
                    }
                    None => notes.push(
                        "no poincare.parquet (output.poincare = false): no bifurcation diagram"
                            .into(),
                    ),
                }
            }
        }
    }
    Ok((files, notes))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn figure(title: &str, points: Vec<(f64, f64)>) -> Figure {
        Figure {
            title: title.into(),
            x_label: "frequency (Hz)".into(),
            y_label: "amplitude (m/s²)".into(),
            x_log: false,
            y_log: true,
            x_range: None,
            series: vec![Series {
                label: Some("a line".into()),
                points,
                style: Style::Line,
            }],
            markers: vec![Marker {
                x: 2.0,
                label: "BPFO".into(),
                kind: 0,
            }],
        }
    }

    fn rgb(fig: &Figure) -> Vec<u8> {
        let mut buf = vec![0u8; 400 * 300 * 3];
        {
            let root = BitMapBackend::with_buffer(&mut buf, (400, 300)).into_drawing_area();
            draw(&root, fig).unwrap();
        }
        buf
    }

    #[test]
    fn text_is_drawn_with_the_embedded_font() {
        let pts = vec![(1.0, 1e-3), (2.0, 1.0), (3.0, 1e-2)];
        let with = rgb(&figure("A title with text", pts.clone()));
        let without = rgb(&figure("", pts));
        let differ = with
            .chunks(3)
            .zip(without.chunks(3))
            .filter(|(a, b)| a != b)
            .count();
        // The title alone inks a few hundred pixels.
        assert!(differ > 200, "{differ} pixels differ");
    }

    #[test]
    fn empty_and_degenerate_data_still_render() {
        for pts in [vec![], vec![(1.0, 5.0)], vec![(1.0, f64::NAN), (2.0, -1.0)]] {
            let png = render_png(&figure("t", pts), (300, 200)).unwrap();
            assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
            let svg = render_svg(&figure("t", vec![(1.0, 1.0), (2.0, 3.0)]), (300, 200)).unwrap();
            assert!(svg.contains("<svg") && svg.contains("frequency (Hz)"));
        }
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
