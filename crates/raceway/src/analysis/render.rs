//! Figures as data ([`Figure`]: series, markers, axes) and their rendering
//! by plotters as PNG or SVG; PNG text uses the DejaVu Sans font compiled
//! into the binary, so no system font is needed. Knows nothing of results
//! folders.

use std::sync::Once;

use anyhow::{Context, Result};
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::FontStyle;

/// Width and height of every figure, px.
pub const FIGURE_SIZE: (u32, u32) = (1000, 600);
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
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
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
    /// Which family of lines it marks (its colour and label row).
    pub kind: MarkerKind,
}

/// The families of marked lines.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MarkerKind {
    /// The defect location's line and its harmonics (BPFO, BPFI, 2 × BSF).
    Defect,
    /// The shaft line.
    Shaft,
    /// A load-zone sideband of a defect line (± f_s, ± FTF).
    Sideband,
}

impl MarkerKind {
    fn index(self) -> usize {
        match self {
            MarkerKind::Defect => 0,
            MarkerKind::Shaft => 1,
            MarkerKind::Sideband => 2,
        }
    }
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
const MARKER_COLORS: [RGBColor; 3] = [
    RGBColor(200, 30, 30),
    RGBColor(20, 140, 20),
    RGBColor(30, 90, 200),
];

/// Most legend entries drawn.
const MAX_LEGEND: usize = 12;

/// "10⁻³" for integer exponents, else a short number.
pub(crate) fn pow10_label(v: f64) -> String {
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

/// A chart of data coordinates on a backend `DB`.
type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// A plotters drawing error as the caller's.
fn drawing_error<E: std::error::Error + Send + Sync>(e: DrawingAreaErrorKind<E>) -> anyhow::Error {
    anyhow::anyhow!("drawing: {e}")
}

/// A figure's axes: the plotted coordinates (log10 of the data on a log
/// axis) and their ranges.
struct FigureAxes {
    x_log: bool,
    y_log: bool,
    x0: f64,
    x1: f64,
    y0: f64,
    y1: f64,
}

impl FigureAxes {
    /// The ranges of `fig`'s axes: x from the figure or from every
    /// plottable point; y from the plottable points within the x range.
    fn new(fig: &Figure) -> FigureAxes {
        let axes = FigureAxes {
            x_log: fig.x_log,
            y_log: fig.y_log,
            x0: 0.0,
            x1: 0.0,
            y0: 0.0,
            y1: 0.0,
        };
        let points = || {
            fig.series
                .iter()
                .flat_map(|s| s.points.iter())
                .filter(|(x, y)| axes.keep(*x, *y))
        };
        let (x0, x1) = match fig.x_range {
            Some((a, b)) => (axes.tx(a), axes.tx(b)),
            None => span(points().map(|(x, _)| axes.tx(*x)), fig.x_log),
        };
        let ys = points()
            .filter(|(x, _)| fig.x_range.is_none() || (axes.tx(*x) >= x0 && axes.tx(*x) <= x1))
            .map(|(_, y)| axes.ty(*y));
        let (y0, y1) = span(ys, fig.y_log);
        FigureAxes {
            x0,
            x1,
            y0,
            y1,
            ..axes
        }
    }

    /// x in plotted coordinates.
    fn tx(&self, x: f64) -> f64 {
        if self.x_log { x.log10() } else { x }
    }

    /// y in plotted coordinates.
    fn ty(&self, y: f64) -> f64 {
        if self.y_log { y.log10() } else { y }
    }

    /// The point can be plotted: finite, and > 0 on a log axis.
    fn keep(&self, x: f64, y: f64) -> bool {
        x.is_finite() && y.is_finite() && (!self.x_log || x > 0.0) && (!self.y_log || y > 0.0)
    }

    /// The grid, the tick labels (powers of ten on a log axis) and the
    /// axis labels.
    fn draw_mesh<'a, DB: DrawingBackend + 'a>(
        &self,
        chart: &mut Chart<'a, DB>,
        fig: &Figure,
    ) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        let x_fmt = |v: &f64| {
            if self.x_log {
                pow10_label(*v)
            } else {
                short_number(*v)
            }
        };
        let y_fmt = |v: &f64| {
            if self.y_log {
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
            .x_labels(if self.x_log {
                decades(self.x0, self.x1)
            } else {
                10
            })
            .y_labels(if self.y_log {
                decades(self.y0, self.y1)
            } else {
                8
            })
            .x_label_formatter(&x_fmt)
            .y_label_formatter(&y_fmt)
            .label_style((FONT, 15))
            .axis_desc_style((FONT, 17))
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(drawing_error)
    }

    /// The markers within the x range, dashed, each family in its colour;
    /// a label closer than 4.5 % of the range to the previous one of its
    /// family is left out.
    fn draw_markers<'a, DB: DrawingBackend + 'a>(
        &self,
        chart: &mut Chart<'a, DB>,
        fig: &Figure,
    ) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        let (x0, x1, y0, y1) = (self.x0, self.x1, self.y0, self.y1);
        // Labels closer than this to the previous one of their kind are left out.
        let min_gap = 0.045 * (x1 - x0);
        let mut last_label = [f64::NEG_INFINITY; 3];
        for m in &fig.markers {
            let x = self.tx(m.x);
            if !(x0..=x1).contains(&x) {
                continue;
            }
            let kind = m.kind.index();
            let label = if !m.label.is_empty() && x - last_label[kind] >= min_gap {
                last_label[kind] = x;
                m.label.clone()
            } else {
                String::new()
            };
            // Shaft labels sit below the defect's, sideband labels below those.
            let label_y = y1 - (y1 - y0) * 0.045 * kind as f64;
            let color = MARKER_COLORS[kind];
            chart
                .draw_series(DashedLineSeries::new(
                    [(x, y0), (x, y1)],
                    6,
                    4,
                    color.mix(0.7).stroke_width(1),
                ))
                .map_err(drawing_error)?;
            if label.is_empty() {
                continue;
            }
            chart
                .draw_series(std::iter::once(Text::new(
                    label,
                    (x, label_y),
                    (FONT, 13).into_font().color(&color),
                )))
                .map_err(drawing_error)?;
        }
        Ok(())
    }

    /// Every series in its palette colour and style, the first
    /// [`MAX_LEGEND`] labelled ones with a legend entry; how many have one.
    fn draw_series<'a, DB: DrawingBackend + 'a>(
        &self,
        chart: &mut Chart<'a, DB>,
        fig: &Figure,
    ) -> Result<usize>
    where
        DB::ErrorType: 'static,
    {
        let mut legend = 0;
        for (i, s) in fig.series.iter().enumerate() {
            let color = PALETTE[i % PALETTE.len()];
            let pts: Vec<(f64, f64)> = s
                .points
                .iter()
                .filter(|(x, y)| self.keep(*x, *y))
                .map(|(x, y)| (self.tx(*x), self.ty(*y)))
                .filter(|(x, _)| *x >= self.x0 && *x <= self.x1)
                .collect();
            let anno = match s.style {
                Style::Line => chart
                    .draw_series(LineSeries::new(pts, color.stroke_width(1)))
                    .map_err(drawing_error)?,
                Style::LinePoints => {
                    chart
                        .draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))
                        .map_err(drawing_error)?;
                    chart
                        .draw_series(pts.iter().map(|p| Circle::new(*p, 4, color.filled())))
                        .map_err(drawing_error)?
                }
                Style::Points => chart
                    .draw_series(pts.iter().map(|p| Circle::new(*p, 4, color.filled())))
                    .map_err(drawing_error)?,
                Style::Dots => chart
                    .draw_series(pts.iter().map(|p| Circle::new(*p, 2, color.filled())))
                    .map_err(drawing_error)?,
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
        Ok(legend)
    }
}

/// The legend box, at the upper right.
fn draw_legend<'a, DB: DrawingBackend + 'a>(chart: &mut Chart<'a, DB>) -> Result<()>
where
    DB::ErrorType: 'static,
{
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(180, 180, 180))
        .label_font((FONT, 14))
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(drawing_error)
}

/// Draws `fig` on `root`.
pub fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, fig: &Figure) -> Result<()>
where
    DB::ErrorType: 'static,
{
    register_font();
    root.fill(&WHITE).map_err(|e| anyhow::anyhow!("{e}"))?;
    let axes = FigureAxes::new(fig);
    let mut chart = ChartBuilder::on(root)
        .caption(&fig.title, (FONT, 22))
        .margin(14)
        .x_label_area_size(50)
        .y_label_area_size(80)
        .build_cartesian_2d(axes.x0..axes.x1, axes.y0..axes.y1)
        .map_err(drawing_error)?;
    axes.draw_mesh(&mut chart, fig)?;
    axes.draw_markers(&mut chart, fig)?;
    if axes.draw_series(&mut chart, fig)? > 0 {
        draw_legend(&mut chart)?;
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
    encode_png(&rgb, size)
}

/// PNG bytes of an RGB buffer.
fn encode_png(rgb: &[u8], size: (u32, u32)) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, size.0, size.1);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header().context("encoding PNG")?;
        w.write_image_data(rgb).context("encoding PNG")?;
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

/// One bar: its value and its interval (whisker), data units.
pub type Bar = (f64, Option<(f64, f64)>);

/// One group of bars (e.g. the first-order indices), one bar per category.
#[derive(Clone, Debug, PartialEq)]
pub struct BarGroup {
    /// Legend text.
    pub label: String,
    /// Per category: the bar (None: no bar).
    pub bars: Vec<Option<Bar>>,
}

/// A grouped bar chart with interval whiskers, as data.
#[derive(Clone, Debug, PartialEq)]
pub struct BarChart {
    /// Title.
    pub title: String,
    /// y-axis label.
    pub y_label: String,
    /// The categories along x (e.g. parameters).
    pub categories: Vec<String>,
    /// The groups, side by side within each category.
    pub groups: Vec<BarGroup>,
}

/// Draws `chart` on `root`.
pub fn draw_bars<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, chart: &BarChart) -> Result<()>
where
    DB::ErrorType: 'static,
{
    register_font();
    root.fill(&WHITE).map_err(|e| anyhow::anyhow!("{e}"))?;
    let n = chart.categories.len().max(1);
    let (y0, y1) = bar_range(chart);
    let mut c = ChartBuilder::on(root)
        .caption(&chart.title, (FONT, 22))
        .margin(14)
        .x_label_area_size(60)
        .y_label_area_size(80)
        .build_cartesian_2d(-0.5..(n as f64 - 0.5), y0..y1)
        .map_err(drawing_error)?;
    let y_fmt = |v: &f64| short_number(*v);
    c.configure_mesh()
        .disable_x_mesh()
        .x_labels(0)
        .y_desc(chart.y_label.as_str())
        .y_labels(8)
        .y_label_formatter(&y_fmt)
        .label_style((FONT, 15))
        .axis_desc_style((FONT, 17))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(drawing_error)?;
    let width = 0.8 / chart.groups.len().max(1) as f64;
    for (g, group) in chart.groups.iter().enumerate() {
        draw_bar_group(&mut c, g, group, width)?;
    }
    c.draw_series(std::iter::once(PathElement::new(
        vec![(-0.5, 0.0), (n as f64 - 0.5, 0.0)],
        BLACK.stroke_width(1),
    )))
    .map_err(drawing_error)?;
    draw_category_names(root, &c, chart, y0)?;
    if !chart.groups.is_empty() {
        draw_legend(&mut c)?;
    }
    root.present().map_err(|e| anyhow::anyhow!("{e}"))?;
    Ok(())
}

/// The y range of a bar chart: every bar and whisker, and 0; padded by
/// 6 % above (and below, when a value is negative).
fn bar_range(chart: &BarChart) -> (f64, f64) {
    let values = chart
        .groups
        .iter()
        .flat_map(|g| g.bars.iter().flatten())
        .flat_map(|(v, ci)| {
            [Some(*v), ci.map(|c| c.0), ci.map(|c| c.1)]
                .into_iter()
                .flatten()
        });
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((0.0f64, 0.0f64), |(a, b), v| (a.min(v), b.max(v)));
    let hi = if hi <= lo { lo + 1.0 } else { hi };
    let pad = 0.06 * (hi - lo);
    (lo - if lo < 0.0 { pad } else { 0.0 }, hi + pad)
}

/// Group `g`'s bars (each `width` wide, side by side within each
/// category) with their whiskers, and its legend entry.
fn draw_bar_group<'a, DB: DrawingBackend + 'a>(
    c: &mut Chart<'a, DB>,
    g: usize,
    group: &BarGroup,
    width: f64,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let color = PALETTE[g % PALETTE.len()];
    let left = |i: usize| i as f64 - 0.4 + g as f64 * width;
    let anno = c
        .draw_series(group.bars.iter().enumerate().filter_map(|(i, b)| {
            let (v, _) = (*b)?;
            v.is_finite().then(|| {
                Rectangle::new(
                    [(left(i) + 0.1 * width, 0.0), (left(i) + 0.9 * width, v)],
                    color.mix(0.8).filled(),
                )
            })
        }))
        .map_err(drawing_error)?;
    anno.label(group.label.as_str()).legend(move |(x, y)| {
        Rectangle::new([(x, y - 5), (x + 16, y + 5)], color.mix(0.8).filled())
    });
    for (i, b) in group.bars.iter().enumerate() {
        let Some((_, Some((a, b)))) = *b else {
            continue;
        };
        if !(a.is_finite() && b.is_finite()) {
            continue;
        }
        let x = left(i) + 0.5 * width;
        let cap = 0.15 * width;
        let black = BLACK.stroke_width(2);
        c.draw_series([
            PathElement::new(vec![(x, a), (x, b)], black),
            PathElement::new(vec![(x - cap, a), (x + cap, a)], black),
            PathElement::new(vec![(x - cap, b), (x + cap, b)], black),
        ])
        .map_err(drawing_error)?;
    }
    Ok(())
}

/// Category names under the axis (at `y0`), at each category's centre.
fn draw_category_names<'a, DB: DrawingBackend + 'a>(
    root: &DrawingArea<DB, Shift>,
    c: &Chart<'a, DB>,
    chart: &BarChart,
    y0: f64,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    for (i, name) in chart.categories.iter().enumerate() {
        let (px, py) = c.backend_coord(&(i as f64, y0));
        let style = TextStyle::from((FONT, 15).into_font()).color(&BLACK).pos(
            plotters::style::text_anchor::Pos::new(
                plotters::style::text_anchor::HPos::Center,
                plotters::style::text_anchor::VPos::Top,
            ),
        );
        root.draw(&Text::new(name.clone(), (px, py + 8), style))
            .map_err(drawing_error)?;
    }
    Ok(())
}

/// Renders a bar chart to PNG bytes of `size`.
pub fn render_bars_png(chart: &BarChart, size: (u32, u32)) -> Result<Vec<u8>> {
    let mut rgb = vec![0u8; size.0 as usize * size.1 as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area();
        draw_bars(&root, chart)?;
    }
    encode_png(&rgb, size)
}

/// Renders a bar chart to an SVG document.
pub fn render_bars_svg(chart: &BarChart, size: (u32, u32)) -> Result<String> {
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, size).into_drawing_area();
        draw_bars(&root, chart)?;
    }
    Ok(out)
}

// ---------------------------------------------------------------------------
// Reading a results folder.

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
                kind: MarkerKind::Defect,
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
    fn bar_charts_render_with_whiskers_and_names() {
        let chart = BarChart {
            title: "kurtosis".into(),
            y_label: "Sobol index".into(),
            categories: vec!["speed_rpm".into(), "load_n".into()],
            groups: vec![
                BarGroup {
                    label: "first order".into(),
                    bars: vec![Some((0.6, Some((0.5, 0.7)))), Some((-0.01, None))],
                },
                BarGroup {
                    label: "total".into(),
                    bars: vec![Some((0.8, Some((0.7, 0.9)))), None],
                },
            ],
        };
        let png = render_bars_png(&chart, (400, 300)).unwrap();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
        let svg = render_bars_svg(&chart, (400, 300)).unwrap();
        assert!(svg.contains("speed_rpm") && svg.contains("first order"));
        let empty = BarChart {
            categories: Vec::new(),
            groups: Vec::new(),
            ..chart
        };
        render_bars_png(&empty, (300, 200)).unwrap();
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
}
