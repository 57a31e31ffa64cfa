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
    /// A shaded band (e.g. a min–max range): `points` run along its lower
    /// edge left to right and back along its upper edge, one closed
    /// polygon filled lightly in the series' colour, drawn under the
    /// lines.
    Band,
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
    /// Its colour, an index into the palette (None: its position among
    /// the figure's series), so one key's value keeps one colour.
    pub colour: Option<usize>,
    /// Its line dash and marker shape, for a second key (0: solid line,
    /// circles; 1: dashed, triangles; 2: dotted, squares; 3: long dashes,
    /// crosses; cycling).
    pub variant: usize,
}

impl Series {
    /// A series drawn `style`, coloured by its position, solid with
    /// circles.
    pub fn new(label: Option<String>, points: Vec<(f64, f64)>, style: Style) -> Series {
        Series {
            label,
            points,
            style,
            colour: None,
            variant: 0,
        }
    }
}

/// One line of a legend: a swatch and its text.
#[derive(Clone, Debug, PartialEq)]
pub struct LegendEntry {
    /// Text.
    pub label: String,
    /// Palette index of the swatch (None: grey, for an entry that says
    /// only a line style or marker).
    pub colour: Option<usize>,
    /// Dash and marker variant (see [`Series::variant`]; None: solid, no
    /// marker shown beyond the style's).
    pub variant: Option<usize>,
    /// How the swatch is drawn (None: a filled box, a bar).
    pub style: Option<Style>,
}

/// A titled block of legend entries, e.g. "colour: defect_location" and
/// its values.
#[derive(Clone, Debug, PartialEq)]
pub struct LegendGroup {
    /// Heading (None: none).
    pub title: Option<String>,
    /// The entries.
    pub entries: Vec<LegendEntry>,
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
    /// The legend, drawn right of the plotting area (empty: one entry per
    /// labelled series, the first [`MAX_LEGEND`]).
    pub legend: Vec<LegendGroup>,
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

/// Most legend entries drawn from series labels.
pub const MAX_LEGEND: usize = 12;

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

    /// Every series in its colour (its own or its position's), its
    /// variant's dash and marker shape and its style.
    fn draw_series<'a, DB: DrawingBackend + 'a>(
        &self,
        chart: &mut Chart<'a, DB>,
        fig: &Figure,
    ) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        // Bands first, so that every line and marker lies on top of them.
        let bands = fig
            .series
            .iter()
            .enumerate()
            .filter(|(_, s)| s.style == Style::Band);
        let others = fig
            .series
            .iter()
            .enumerate()
            .filter(|(_, s)| s.style != Style::Band);
        for (i, s) in bands.chain(others) {
            let color = PALETTE[s.colour.unwrap_or(i) % PALETTE.len()];
            let pts: Vec<(f64, f64)> = s
                .points
                .iter()
                .filter(|(x, y)| self.keep(*x, *y))
                .map(|(x, y)| (self.tx(*x), self.ty(*y)))
                .filter(|(x, _)| *x >= self.x0 && *x <= self.x1)
                .collect();
            match s.style {
                Style::Line => draw_line(chart, &pts, s.variant, color.stroke_width(1))?,
                Style::LinePoints => {
                    draw_line(chart, &pts, s.variant, color.stroke_width(2))?;
                    draw_marks(chart, &pts, 4, s.variant, color)?;
                }
                Style::Points => draw_marks(chart, &pts, 4, s.variant, color)?,
                Style::Dots => {
                    let size = if s.variant == 0 { 2 } else { 3 };
                    draw_marks(chart, &pts, size, s.variant, color)?
                }
                Style::Band => {
                    if pts.len() >= 3 {
                        chart
                            .draw_series(std::iter::once(Polygon::new(
                                pts,
                                color.mix(BAND_OPACITY).filled(),
                            )))
                            .map_err(drawing_error)?;
                    }
                }
            }
        }
        Ok(())
    }
}

/// The opacity of a [`Style::Band`]'s fill.
const BAND_OPACITY: f64 = 0.22;

/// Dash and gap of each line variant, px (0: solid).
const DASHES: [(u32, u32); 4] = [(0, 0), (9, 5), (2, 4), (16, 5)];

/// A line through `pts` in `variant`'s dash.
fn draw_line<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    pts: &[(f64, f64)],
    variant: usize,
    style: ShapeStyle,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    match DASHES[variant % DASHES.len()] {
        (0, _) => chart
            .draw_series(LineSeries::new(pts.iter().copied(), style))
            .map(|_| ())
            .map_err(drawing_error),
        (dash, gap) => chart
            .draw_series(DashedLineSeries::new(pts.iter().copied(), dash, gap, style))
            .map(|_| ())
            .map_err(drawing_error),
    }
}

/// Markers of `variant`'s shape (circle, triangle, square, cross) at
/// `pts`, `size` px.
fn draw_marks<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    pts: &[(f64, f64)],
    size: i32,
    variant: usize,
    color: RGBColor,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let fill = color.filled();
    let it = pts.iter().copied();
    let drawn = match variant % 4 {
        0 => chart
            .draw_series(it.map(|p| Circle::new(p, size, fill)))
            .map(|_| ()),
        1 => chart
            .draw_series(it.map(|p| TriangleMarker::new(p, size + 1, fill)))
            .map(|_| ()),
        2 => chart
            .draw_series(it.map(|p| {
                EmptyElement::at(p) + Rectangle::new([(-size, -size), (size, size)], fill)
            }))
            .map(|_| ()),
        _ => chart
            .draw_series(it.map(|p| Cross::new(p, size, color.stroke_width(2))))
            .map(|_| ()),
    };
    drawn.map_err(drawing_error)
}

/// The same markers as [`draw_marks`], one, on a pixel area.
fn draw_mark_px<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    p: (i32, i32),
    variant: usize,
    color: RGBColor,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let fill = color.filled();
    let drawn = match variant % 4 {
        0 => area.draw(&Circle::new(p, 4, fill)),
        1 => area.draw(&TriangleMarker::new(p, 5, fill)),
        2 => area.draw(&Rectangle::new(
            [(p.0 - 4, p.1 - 4), (p.0 + 4, p.1 + 4)],
            fill,
        )),
        _ => area.draw(&Cross::new(p, 4, color.stroke_width(2))),
    };
    drawn.map_err(drawing_error)
}

/// Title font size, px.
const TITLE_SIZE: u32 = 20;
/// Legend font size, px.
const LEGEND_SIZE: u32 = 14;
/// Height of a legend row, px.
const LEGEND_ROW: i32 = 20;
/// Width of a legend swatch and its gap to the text, px.
const SWATCH: i32 = 34;
/// The legend box's border colour (its `<rect>` in SVG).
pub const LEGEND_BORDER: RGBColor = RGBColor(180, 180, 180);
/// Lines of a title at most.
const TITLE_LINES: usize = 2;

/// Width of `text` at font size `size`, px: the embedded font's, or, when
/// wider, 0.62 em a character at the size the SVG backend writes (size /
/// 1.24), so that text fits a viewer's font of wider letters too.
fn text_width<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, text: &str, size: u32) -> u32 {
    let font = (FONT, size).into_font();
    let rough = (text.chars().count() as f64 * 0.62 * size as f64 / 1.24).ceil() as u32;
    area.estimate_text_size(text, &TextStyle::from(font))
        .map_or(rough, |(w, _)| w.max(rough))
}

/// `text` cut to fit `max_px` with an ellipsis.
fn fit<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    text: &str,
    size: u32,
    max_px: u32,
) -> String {
    if text_width(area, text, size) <= max_px {
        return text.to_string();
    }
    let chars: Vec<char> = text.chars().collect();
    let mut n = chars.len();
    while n > 1 {
        n -= 1;
        let cut: String = chars[..n].iter().collect::<String>().trim_end().to_string() + "…";
        if text_width(area, &cut, size) <= max_px {
            return cut;
        }
    }
    "…".into()
}

/// A title's lines: its own lines (split at `\n`), each wrapped at
/// spaces to `max_px`; past [`TITLE_LINES`] the last is cut with an
/// ellipsis (the report's caption has the whole).
fn title_lines<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    title: &str,
    max_px: u32,
) -> Vec<String> {
    let mut lines: Vec<String> = Vec::new();
    for part in title.split('\n') {
        let mut line = String::new();
        for word in part.split(' ').filter(|w| !w.is_empty()) {
            let longer = if line.is_empty() {
                word.to_string()
            } else {
                format!("{line} {word}")
            };
            if line.is_empty() || text_width(area, &longer, TITLE_SIZE) <= max_px {
                line = longer;
            } else {
                lines.push(std::mem::take(&mut line));
                line = word.to_string();
            }
        }
        if !line.is_empty() {
            lines.push(line);
        }
    }
    if lines.len() > TITLE_LINES {
        let rest = lines[TITLE_LINES - 1..].join(" ");
        lines.truncate(TITLE_LINES - 1);
        lines.push(rest);
    }
    lines
        .into_iter()
        .map(|l| fit(area, &l, TITLE_SIZE, max_px))
        .collect()
}

/// Draws the title centred at the top of `root`; the area below it.
fn draw_title<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
) -> Result<DrawingArea<DB, Shift>>
where
    DB::ErrorType: 'static,
{
    let (w, _) = root.dim_in_pixel();
    let lines = title_lines(root, title, w.saturating_sub(60));
    let style = TextStyle::from((FONT, TITLE_SIZE).into_font())
        .color(&BLACK)
        .pos(plotters::style::text_anchor::Pos::new(
            plotters::style::text_anchor::HPos::Center,
            plotters::style::text_anchor::VPos::Top,
        ));
    let line_height = TITLE_SIZE as i32 + 6;
    for (i, line) in lines.iter().enumerate() {
        root.draw_text(line, &style, (w as i32 / 2, 10 + i as i32 * line_height))
            .map_err(drawing_error)?;
    }
    let height = 14 + lines.len() as i32 * line_height;
    Ok(root.split_vertically(height).1)
}

/// The legend of `fig`: its own, or [`series_legend`].
fn legend_of(fig: &Figure) -> Vec<LegendGroup> {
    if !fig.legend.is_empty() {
        return fig.legend.clone();
    }
    series_legend(&fig.series)
}

/// One legend entry per labelled series (at most [`MAX_LEGEND`]), as one
/// untitled group; none when no series has a label.
pub fn series_legend(series: &[Series]) -> Vec<LegendGroup> {
    let entries: Vec<LegendEntry> = series
        .iter()
        .enumerate()
        .filter_map(|(i, s)| {
            Some(LegendEntry {
                label: s.label.clone()?,
                colour: Some(s.colour.unwrap_or(i)),
                variant: Some(s.variant),
                style: Some(s.style),
            })
        })
        .take(MAX_LEGEND)
        .collect();
    if entries.is_empty() {
        Vec::new()
    } else {
        vec![LegendGroup {
            title: None,
            entries,
        }]
    }
}

/// Splits `area` into the plotting area and, when `legend` has entries,
/// a panel at its right for the legend (its width from the longest text,
/// at most 30 % of the figure; longer text is cut).
fn split_for_legend<DB: DrawingBackend>(
    area: DrawingArea<DB, Shift>,
    legend: &[LegendGroup],
) -> (DrawingArea<DB, Shift>, Option<LegendPanel<DB>>) {
    if legend.iter().all(|g| g.entries.is_empty()) {
        return (area, None);
    }
    let (w, _) = area.dim_in_pixel();
    let max_text = (w as f64 * 0.30) as u32 - SWATCH as u32 - 20;
    let widest = legend
        .iter()
        .flat_map(|g| {
            g.title
                .iter()
                .map(|t| text_width(&area, t, LEGEND_SIZE))
                .chain(
                    g.entries
                        .iter()
                        .map(|e| text_width(&area, &e.label, LEGEND_SIZE) + SWATCH as u32),
                )
                .collect::<Vec<_>>()
        })
        .max()
        .unwrap_or(0)
        .min(max_text + SWATCH as u32);
    let panel_w = widest as i32 + 28;
    let (plot, panel) = area.split_horizontally(w as i32 - panel_w);
    (plot, Some((panel, max_text)))
}

/// The legend's panel and the widest its text may be, px.
type LegendPanel<DB> = (DrawingArea<DB, Shift>, u32);

/// The legend box at the top of `panel` (its border drawn first), each
/// group's heading and entries in it.
fn draw_legend_panel<DB: DrawingBackend>(
    panel: &DrawingArea<DB, Shift>,
    legend: &[LegendGroup],
    max_text: u32,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let (pw, _) = panel.dim_in_pixel();
    let left = 4;
    let rows: i32 = legend
        .iter()
        .map(|g| g.entries.len() as i32 + g.title.is_some() as i32)
        .sum();
    let gaps = legend.len().saturating_sub(1) as i32 * 6;
    let bottom = 14 + rows * LEGEND_ROW + gaps + 8;
    let text = TextStyle::from((FONT, LEGEND_SIZE).into_font())
        .color(&BLACK)
        .pos(plotters::style::text_anchor::Pos::new(
            plotters::style::text_anchor::HPos::Left,
            plotters::style::text_anchor::VPos::Center,
        ));
    let heading = text.color(&RGBColor(80, 80, 80));
    // The box first, then what is in it.
    panel
        .draw(&Rectangle::new(
            [(left, 14), (pw as i32 - 6, bottom)],
            LEGEND_BORDER.stroke_width(1),
        ))
        .map_err(drawing_error)?;
    let mut y = 14 + LEGEND_ROW / 2 + 4;
    for g in legend {
        if let Some(t) = &g.title {
            panel
                .draw_text(
                    &fit(panel, t, LEGEND_SIZE, max_text + SWATCH as u32),
                    &heading,
                    (left + 8, y),
                )
                .map_err(drawing_error)?;
            y += LEGEND_ROW;
        }
        for e in &g.entries {
            draw_swatch(panel, e, (left + 8, y))?;
            let label = fit(panel, &e.label, LEGEND_SIZE, max_text);
            panel
                .draw_text(&label, &text, (left + 8 + SWATCH, y))
                .map_err(drawing_error)?;
            y += LEGEND_ROW;
        }
        y += 6;
    }
    Ok(())
}

/// One entry's swatch, 26 px wide, starting at `at` (its vertical centre).
fn draw_swatch<DB: DrawingBackend>(
    panel: &DrawingArea<DB, Shift>,
    e: &LegendEntry,
    at: (i32, i32),
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let color = e
        .colour
        .map_or(RGBColor(90, 90, 90), |c| PALETTE[c % PALETTE.len()]);
    let (x, y) = at;
    let Some(style) = e.style else {
        return panel
            .draw(&Rectangle::new(
                [(x + 4, y - 6), (x + 22, y + 6)],
                color.mix(0.8).filled(),
            ))
            .map_err(drawing_error);
    };
    if style == Style::Band {
        return panel
            .draw(&Rectangle::new(
                [(x, y - 6), (x + 26, y + 6)],
                color.mix(BAND_OPACITY).filled(),
            ))
            .map_err(drawing_error);
    }
    let variant = e.variant.unwrap_or(0);
    if matches!(style, Style::Line | Style::LinePoints) {
        let line = vec![(x, y), (x + 26, y)];
        let stroke = color.stroke_width(2);
        match DASHES[variant % DASHES.len()] {
            (0, _) => panel.draw(&PathElement::new(line, stroke)),
            (dash, gap) => panel.draw(&plotters::element::DashedPathElement::new(
                line, dash, gap, stroke,
            )),
        }
        .map_err(drawing_error)?;
    }
    if matches!(style, Style::LinePoints | Style::Points | Style::Dots)
        || e.variant.is_some() && e.colour.is_none()
    {
        draw_mark_px(panel, (x + 13, y), variant, color)?;
    }
    Ok(())
}

/// Draws `fig` on `root`: the title (wrapped, at most two lines), the
/// plotting area and, right of it, the legend.
pub fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, fig: &Figure) -> Result<()>
where
    DB::ErrorType: 'static,
{
    register_font();
    root.fill(&WHITE).map_err(|e| anyhow::anyhow!("{e}"))?;
    let axes = FigureAxes::new(fig);
    let below = draw_title(root, &fig.title)?;
    let legend = legend_of(fig);
    let (plot, panel) = split_for_legend(below, &legend);
    let mut chart = ChartBuilder::on(&plot)
        .margin(14)
        .margin_top(6)
        .x_label_area_size(50)
        .y_label_area_size(80)
        .build_cartesian_2d(axes.x0..axes.x1, axes.y0..axes.y1)
        .map_err(drawing_error)?;
    axes.draw_mesh(&mut chart, fig)?;
    axes.draw_markers(&mut chart, fig)?;
    axes.draw_series(&mut chart, fig)?;
    if let Some((panel, max_text)) = panel {
        draw_legend_panel(&panel, &legend, max_text)?;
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

/// Draws `chart` on `root`: the title (wrapped), the bars and, right of
/// them, the legend.
pub fn draw_bars<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, chart: &BarChart) -> Result<()>
where
    DB::ErrorType: 'static,
{
    register_font();
    root.fill(&WHITE).map_err(|e| anyhow::anyhow!("{e}"))?;
    let n = chart.categories.len().max(1);
    let (y0, y1) = bar_range(chart);
    let below = draw_title(root, &chart.title)?;
    let legend = vec![LegendGroup {
        title: None,
        entries: chart
            .groups
            .iter()
            .enumerate()
            .map(|(g, group)| LegendEntry {
                label: group.label.clone(),
                colour: Some(g),
                variant: None,
                style: None,
            })
            .collect(),
    }];
    let (plot, panel) = split_for_legend(below, &legend);
    let mut c = ChartBuilder::on(&plot)
        .margin(14)
        .margin_top(6)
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
    if let Some((panel, max_text)) = panel {
        draw_legend_panel(&panel, &legend, max_text)?;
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
/// category) with their whiskers.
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
    c.draw_series(group.bars.iter().enumerate().filter_map(|(i, b)| {
        let (v, _) = (*b)?;
        v.is_finite().then(|| {
            Rectangle::new(
                [(left(i) + 0.1 * width, 0.0), (left(i) + 0.9 * width, v)],
                color.mix(0.8).filled(),
            )
        })
    }))
    .map_err(drawing_error)?;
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

/// Category names under the axis (at `y0`), at each category's centre;
/// every other one a row lower when one is wider than its slot.
fn draw_category_names<'a, DB: DrawingBackend + 'a>(
    root: &DrawingArea<DB, Shift>,
    c: &Chart<'a, DB>,
    chart: &BarChart,
    y0: f64,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    // One category's slot, px; names wider than it go on two rows.
    let slot = c.backend_coord(&(1.0, y0)).0 - c.backend_coord(&(0.0, y0)).0;
    let stagger = chart
        .categories
        .iter()
        .any(|n| text_width(root, n, 15) as i32 > slot - 8);
    for (i, name) in chart.categories.iter().enumerate() {
        let (px, py) = c.backend_coord(&(i as f64, y0));
        let py = if stagger && i % 2 == 1 { py + 22 } else { py };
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
            series: vec![Series::new(Some("a line".into()), points, Style::Line)],
            markers: vec![Marker {
                x: 2.0,
                label: "BPFO".into(),
                kind: MarkerKind::Defect,
            }],
            legend: Vec::new(),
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
        let svg = render_bars_svg(&chart, (800, 400)).unwrap();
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
