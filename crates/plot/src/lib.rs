//! Learning-curve figures and Markdown tables for pilqr's reports.
//!
//! A [`Figure`] is drawn like Fig. 3 of the PILQR paper (Chebotar et al., ICML 2017): one line per
//! algorithm ([`Series`]) through its mean, in a distinct colour with a distinct marker, over a
//! translucent band of mean ± std; a legend, axis labels, a title and a light grid; optionally a
//! logarithmic y axis ([`Figure::log_y`]) and a dashed horizontal line with a legend entry
//! ([`Figure::threshold`], e.g. a task's success threshold).
//!
//! [`write_svg`] and [`write_png`] (1000 × 650 pixels; [`write_png_sized`] for another size) render the
//! whole file in memory and write it through `atomic_write::write_atomic` (a temporary file in the
//! same directory, synced, renamed over `path`, the directory synced), so a crash never leaves a
//! half-written figure behind. [`markdown_table`] formats a GitHub
//! Markdown table with padded columns.
//!
//! ## Example
//!
//! Two learning curves and a success threshold, written as an SVG into the temporary folder:
//!
//! ```
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! use plot::{write_svg, CurvePoint, Figure, Series};
//!
//! let curve = |floor: f64| {
//!     (1..=10).map(move |i| {
//!         let x = f64::from(i) * 20.0;
//!         let mean = floor + 30.0 * (-0.3 * f64::from(i)).exp();
//!         (x, mean, 0.1 * mean)
//!     })
//! };
//! let first = CurvePoint::from_samples(20.0, &[30.0, 34.0]); // mean 32, std 2
//! let fig = Figure::new("Reacher", "episodes", "final distance")
//!     .with_series(Series::from_triples("PILQR", curve(1.0)))
//!     .with_series(Series::new("PI²", vec![first]))
//!     .with_threshold(2.0, "success");
//! let path = std::env::temp_dir().join(format!("plot-doctest-{}.svg", std::process::id()));
//! write_svg(&fig, &path)?;
//! let svg = std::fs::read_to_string(&path)?;
//! std::fs::remove_file(&path)?;
//! assert!(svg.starts_with("<svg") && svg.contains("PILQR") && svg.contains("success"));
//! # Ok(())
//! # }
//! ```
//!
//! Bad input is an error ([`PlotError`]), never a panic: a figure without series, a series without
//! points or without one finite point, a negative or infinite std, a non-positive value on a log
//! axis, a non-finite threshold. Points whose `x` or `mean` is not finite are skipped (a diverged
//! run's NaN does not hide the rest of its curve); a NaN `std` draws the point without a band.
//!
//! Text is drawn with a subset of DejaVu Sans compiled into the crate (`fonts/README.md`): plotters
//! needs font metrics to lay out even an SVG, and an embedded font makes the output independent of
//! the machine's fonts.
#![forbid(unsafe_code)]
#![deny(missing_docs)]

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
use plotters::coord::Shift;
use plotters::element::{DynElement, IntoDynElement};
use plotters::prelude::*;
use plotters::style::FontStyle;

/// The size of [`write_png`]'s image and of [`write_svg`]'s canvas, in pixels.
pub const DEFAULT_SIZE: (u32, u32) = (1000, 650);

/// The smallest and largest width or height [`write_png_sized`] accepts, in pixels.
pub const SIZE_LIMITS: (u32, u32) = (200, 8000);

/// The font family name the embedded font is registered under in plotters.
const FAMILY: &str = "sans-serif";

/// DejaVu Sans, cut down to the characters a figure needs (see `fonts/README.md`).
static FONT: &[u8] = include_bytes!("../fonts/DejaVuSans-subset.ttf");

/// One point of a learning curve: the mean over runs at `x` and its standard deviation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CurvePoint {
    /// Position on the x axis (e.g. the number of episodes so far).
    pub x: f64,
    /// Mean over runs (the line goes through it).
    pub mean: f64,
    /// Standard deviation over runs (the band is `mean ± std`); NaN draws no band at this point.
    pub std: f64,
}

impl CurvePoint {
    /// A point from its three numbers.
    pub fn new(x: f64, mean: f64, std: f64) -> Self {
        Self { x, mean, std }
    }

    /// The mean and population standard deviation (divided by n, so one run gives 0) of the finite
    /// `values` at `x`; with no finite value the mean is NaN and the point is skipped when drawn.
    pub fn from_samples(x: f64, values: &[f64]) -> Self {
        let finite = || values.iter().copied().filter(|v| v.is_finite());
        let n = finite().count();
        if n == 0 {
            return Self::new(x, f64::NAN, f64::NAN);
        }
        let mean = finite().sum::<f64>() / n as f64;
        let var = finite().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n as f64;
        Self::new(x, mean, var.sqrt())
    }
}

/// One learning curve: x (e.g. episodes so far), mean, and std (band mean ± std), for one algorithm.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// The algorithm's name, shown in the legend.
    pub name: String,
    /// The curve's points, in any order (they are drawn sorted by `x`).
    pub points: Vec<CurvePoint>,
}

impl Series {
    /// A series from its name and points.
    pub fn new(name: impl Into<String>, points: Vec<CurvePoint>) -> Self {
        Self {
            name: name.into(),
            points,
        }
    }

    /// A series from `(x, mean, std)` triples.
    pub fn from_triples(
        name: impl Into<String>,
        triples: impl IntoIterator<Item = (f64, f64, f64)>,
    ) -> Self {
        Self::new(
            name,
            triples
                .into_iter()
                .map(|(x, mean, std)| CurvePoint::new(x, mean, std))
                .collect(),
        )
    }
}

/// A whole figure: title, axis labels, the curves, the y scale and an optional threshold line.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Figure {
    /// The title above the plot (empty: none).
    pub title: String,
    /// The x axis label (empty: none).
    pub x_label: String,
    /// The y axis label (empty: none).
    pub y_label: String,
    /// The curves, drawn in this order with the colours and markers of [`STYLE_COUNT`] styles.
    pub series: Vec<Series>,
    /// A logarithmic y axis (every mean must then be positive; bands reaching zero or below are cut
    /// at the bottom of the plot).
    pub log_y: bool,
    /// An optional horizontal dashed line at this y value, with its legend label (empty: no entry).
    pub threshold: Option<(f64, String)>,
}

impl Figure {
    /// An empty figure with a title and axis labels (add series with [`Figure::with_series`]).
    pub fn new(
        title: impl Into<String>,
        x_label: impl Into<String>,
        y_label: impl Into<String>,
    ) -> Self {
        Self {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            ..Self::default()
        }
    }

    /// The figure with one more series.
    pub fn with_series(mut self, series: Series) -> Self {
        self.series.push(series);
        self
    }

    /// The figure with a logarithmic (`true`) or linear y axis.
    pub fn with_log_y(mut self, log_y: bool) -> Self {
        self.log_y = log_y;
        self
    }

    /// The figure with a dashed horizontal line at `y`, labelled `label` in the legend.
    pub fn with_threshold(mut self, y: f64, label: impl Into<String>) -> Self {
        self.threshold = Some((y, label.into()));
        self
    }
}

/// What is wrong with a [`Figure`] (the `problem` of [`PlotError::InvalidFigure`]).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FigureProblem {
    /// The figure has no series.
    #[error("the figure has no series")]
    NoSeries,
    /// A series has no points.
    #[error("series \"{name}\" has no points")]
    EmptySeries {
        /// The series' name.
        name: String,
    },
    /// Every point of a series has a non-finite `x` or `mean`.
    #[error("series \"{name}\" has no point with a finite x and mean")]
    NoFinitePoints {
        /// The series' name.
        name: String,
    },
    /// A point's std is negative or infinite.
    #[error("series \"{series}\" at x = {x}: std {std} is not a finite non-negative number")]
    InvalidStd {
        /// The series' name.
        series: String,
        /// The point's x.
        x: f64,
        /// The offending std.
        std: f64,
    },
    /// A mean is zero or negative on a logarithmic y axis.
    #[error("series \"{series}\" at x = {x}: mean {mean} cannot be drawn on a logarithmic y axis")]
    NonPositiveOnLogAxis {
        /// The series' name.
        series: String,
        /// The point's x.
        x: f64,
        /// The offending mean.
        mean: f64,
    },
    /// The threshold is not finite, or not positive on a logarithmic y axis.
    #[error("threshold {value} cannot be drawn{}", if *.log_y { " on a logarithmic y axis" } else { "" })]
    InvalidThreshold {
        /// The threshold's value.
        value: f64,
        /// Whether the y axis is logarithmic.
        log_y: bool,
    },
    /// The data span no usable axis range (overflow to infinity, or a span too small for ticks).
    #[error("no usable {axis} axis range from {lo} to {hi}")]
    AxisRange {
        /// `"x"` or `"y"`.
        axis: &'static str,
        /// The range's lower end.
        lo: f64,
        /// The range's upper end.
        hi: f64,
    },
    /// A requested image size is outside [`SIZE_LIMITS`].
    #[error("image size {width} × {height} is outside {min}..={max} pixels per side", min = SIZE_LIMITS.0, max = SIZE_LIMITS.1)]
    ImageSize {
        /// The requested width.
        width: u32,
        /// The requested height.
        height: u32,
    },
}

/// Why a figure could not be written; every variant names the file that was asked for.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The figure's data cannot be drawn; no file was touched.
    #[error("cannot plot {}: {problem}", path.display())]
    InvalidFigure {
        /// The file that was asked for.
        path: PathBuf,
        /// What is wrong with the figure.
        problem: FigureProblem,
    },
    /// The path has no file name to write (e.g. it ends in `..`).
    #[error("cannot plot {}: the path has no file name", path.display())]
    InvalidPath {
        /// The file that was asked for.
        path: PathBuf,
    },
    /// The embedded font could not be registered with plotters.
    #[error("cannot plot {}: the embedded font is unusable: {message}", path.display())]
    Font {
        /// The file that was asked for.
        path: PathBuf,
        /// What plotters said.
        message: String,
    },
    /// plotters failed while drawing.
    #[error("cannot plot {}: drawing failed: {message}", path.display())]
    Render {
        /// The file that was asked for.
        path: PathBuf,
        /// What plotters said.
        message: String,
    },
    /// The PNG encoder failed.
    #[error("cannot plot {}: PNG encoding failed: {message}", path.display())]
    Encode {
        /// The file that was asked for.
        path: PathBuf,
        /// What the encoder said.
        message: String,
    },
    /// Writing the temporary file or renaming it over the target failed; the target is untouched.
    #[error("cannot write {}: {step}: {source}", path.display())]
    Write {
        /// The file that was asked for.
        path: PathBuf,
        /// The step that failed, naming the temporary file.
        step: String,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
}

impl PlotError {
    /// The file that was asked for.
    pub fn path(&self) -> &Path {
        match self {
            Self::InvalidFigure { path, .. }
            | Self::InvalidPath { path }
            | Self::Font { path, .. }
            | Self::Render { path, .. }
            | Self::Encode { path, .. }
            | Self::Write { path, .. } => path,
        }
    }
}

/// Write `fig` as an SVG file of [`DEFAULT_SIZE`] at `path`, atomically (`atomic_write`).
pub fn write_svg(fig: &Figure, path: &Path) -> Result<(), PlotError> {
    let data = prepare(fig).map_err(|problem| invalid(path, problem))?;
    register_font(path)?;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, DEFAULT_SIZE).into_drawing_area();
        draw(&root, fig, &data).map_err(|message| render_error(path, message))?;
        root.present()
            .map_err(|e| render_error(path, e.to_string()))?;
    }
    write_atomic(path, svg.as_bytes())
}

/// Write `fig` as a PNG image of [`DEFAULT_SIZE`] (1000 × 650) at `path`, atomically.
pub fn write_png(fig: &Figure, path: &Path) -> Result<(), PlotError> {
    write_png_sized(fig, path, DEFAULT_SIZE.0, DEFAULT_SIZE.1)
}

/// Write `fig` as a `width` × `height` PNG image (RGB, 8 bits) at `path`, atomically.
pub fn write_png_sized(
    fig: &Figure,
    path: &Path,
    width: u32,
    height: u32,
) -> Result<(), PlotError> {
    let ok = |v: u32| (SIZE_LIMITS.0..=SIZE_LIMITS.1).contains(&v);
    if !ok(width) || !ok(height) {
        return Err(invalid(path, FigureProblem::ImageSize { width, height }));
    }
    let data = prepare(fig).map_err(|problem| invalid(path, problem))?;
    register_font(path)?;
    let mut pixels = vec![0u8; width as usize * height as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut pixels, (width, height)).into_drawing_area();
        draw(&root, fig, &data).map_err(|message| render_error(path, message))?;
        root.present()
            .map_err(|e| render_error(path, e.to_string()))?;
    }
    let mut png_bytes = Vec::new();
    {
        let encode_error = |e: png::EncodingError| PlotError::Encode {
            path: path.to_path_buf(),
            message: e.to_string(),
        };
        let mut encoder = png::Encoder::new(&mut png_bytes, width, height);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        let mut writer = encoder.write_header().map_err(encode_error)?;
        writer.write_image_data(&pixels).map_err(encode_error)?;
        writer.finish().map_err(encode_error)?;
    }
    write_atomic(path, &png_bytes)
}

/// A GitHub Markdown table: a header row, a `---` separator row and one row per entry of `rows`,
/// each column padded with spaces to its widest cell (counted in characters, at least 3).
///
/// Rows shorter than the widest row are padded with empty cells (and so is the header); `|` in a
/// cell is escaped as `\|` and line breaks become spaces. No headers and no rows give `""`.
pub fn markdown_table(headers: &[&str], rows: &[Vec<String>]) -> String {
    let clean = |s: &str| {
        s.replace('|', "\\|")
            .replace("\r\n", " ")
            .replace(['\n', '\r'], " ")
    };
    let columns = rows
        .iter()
        .map(Vec::len)
        .chain([headers.len()])
        .max()
        .unwrap_or(0);
    if columns == 0 {
        return String::new();
    }
    let pad_row = |cells: Vec<String>| {
        let mut cells = cells;
        cells.resize(columns, String::new());
        cells
    };
    let header = pad_row(headers.iter().map(|h| clean(h)).collect());
    let body: Vec<Vec<String>> = rows
        .iter()
        .map(|r| pad_row(r.iter().map(|c| clean(c)).collect()))
        .collect();
    let mut widths = vec![3usize; columns];
    for row in std::iter::once(&header).chain(&body) {
        for (w, cell) in widths.iter_mut().zip(row) {
            *w = (*w).max(cell.chars().count());
        }
    }
    let line = |cells: &[String]| {
        let mut s = String::from("|");
        for (cell, w) in cells.iter().zip(&widths) {
            s.push(' ');
            s.push_str(cell);
            s.extend(std::iter::repeat_n(' ', w - cell.chars().count()));
            s.push_str(" |");
        }
        s.push('\n');
        s
    };
    let mut out = line(&header);
    out.push('|');
    for w in &widths {
        out.push(' ');
        out.extend(std::iter::repeat_n('-', *w));
        out.push_str(" |");
    }
    out.push('\n');
    for row in &body {
        out.push_str(&line(row));
    }
    out
}

// ---------------------------------------------------------------------------------------------
// Validation and layout
// ---------------------------------------------------------------------------------------------

/// How many (colour, marker) styles there are before they repeat.
pub const STYLE_COUNT: usize = 30;

/// Distinct colours (the Tableau 10 palette).
const COLOURS: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// Marker shapes, cycled alongside the colours (6 shapes × 10 colours; 6 and 10 share the factor 2,
/// so the pairs repeat after 30 series).
#[derive(Debug, Clone, Copy)]
enum Marker {
    Circle,
    Square,
    Triangle,
    Diamond,
    Cross,
    HollowCircle,
}

const MARKERS: [Marker; 6] = [
    Marker::Circle,
    Marker::Square,
    Marker::Triangle,
    Marker::Diamond,
    Marker::Cross,
    Marker::HollowCircle,
];

/// At most this many markers per series (every k-th point gets one).
const MAX_MARKERS: usize = 25;

/// A series ready to draw: sorted finite points with the band's ends.
struct Prepared {
    name: String,
    /// `(x, mean, band low, band high)`, sorted by x.
    points: Vec<(f64, f64, f64, f64)>,
}

/// A validated figure: the series and both axis ranges.
struct Layout {
    series: Vec<Prepared>,
    x: (f64, f64),
    y: (f64, f64),
}

fn invalid(path: &Path, problem: FigureProblem) -> PlotError {
    PlotError::InvalidFigure {
        path: path.to_path_buf(),
        problem,
    }
}

fn render_error(path: &Path, message: String) -> PlotError {
    PlotError::Render {
        path: path.to_path_buf(),
        message,
    }
}

/// Check the figure and compute what is drawn.
fn prepare(fig: &Figure) -> Result<Layout, FigureProblem> {
    if fig.series.is_empty() {
        return Err(FigureProblem::NoSeries);
    }
    if let Some((value, _)) = &fig.threshold {
        if !value.is_finite() || (fig.log_y && *value <= 0.0) {
            return Err(FigureProblem::InvalidThreshold {
                value: *value,
                log_y: fig.log_y,
            });
        }
    }
    let mut series = Vec::with_capacity(fig.series.len());
    for s in &fig.series {
        if s.points.is_empty() {
            return Err(FigureProblem::EmptySeries {
                name: s.name.clone(),
            });
        }
        let mut points = Vec::with_capacity(s.points.len());
        for p in &s.points {
            if !p.x.is_finite() || !p.mean.is_finite() {
                continue;
            }
            let std = if p.std.is_nan() { 0.0 } else { p.std };
            if !std.is_finite() || std < 0.0 {
                return Err(FigureProblem::InvalidStd {
                    series: s.name.clone(),
                    x: p.x,
                    std: p.std,
                });
            }
            if fig.log_y && p.mean <= 0.0 {
                return Err(FigureProblem::NonPositiveOnLogAxis {
                    series: s.name.clone(),
                    x: p.x,
                    mean: p.mean,
                });
            }
            points.push((p.x, p.mean, p.mean - std, p.mean + std));
        }
        if points.is_empty() {
            return Err(FigureProblem::NoFinitePoints {
                name: s.name.clone(),
            });
        }
        points.sort_by(|a, b| a.0.total_cmp(&b.0));
        series.push(Prepared {
            name: s.name.clone(),
            points,
        });
    }

    let all = || series.iter().flat_map(|s| s.points.iter());
    let (x_lo, x_hi) = min_max(all().map(|p| p.0));
    let x = pad_linear(x_lo, x_hi, 0.02);
    check_range("x", x, false)?;

    let threshold = fig.threshold.as_ref().map(|(v, _)| *v);
    let y = if fig.log_y {
        // Every mean is positive here; band ends at or below zero do not widen the range.
        let values = all()
            .flat_map(|p| [p.1, p.2, p.3])
            .filter(|v| *v > 0.0)
            .chain(threshold);
        let (lo, hi) = min_max(values);
        pad_log(lo, hi, 0.04)
    } else {
        let values = all().flat_map(|p| [p.2, p.3]).chain(threshold);
        let (lo, hi) = min_max(values);
        pad_linear(lo, hi, 0.05)
    };
    check_range("y", y, fig.log_y)?;
    if fig.log_y {
        for s in &mut series {
            for p in &mut s.points {
                p.2 = p.2.max(y.0);
            }
        }
    }
    Ok(Layout { series, x, y })
}

fn min_max(values: impl Iterator<Item = f64>) -> (f64, f64) {
    values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    })
}

/// Widen `[lo, hi]` by `frac` of its span on each side; a (near-)empty span gets ±5% of its centre
/// (±0.5 around zero).
fn pad_linear(lo: f64, hi: f64, frac: f64) -> (f64, f64) {
    let span = hi - lo;
    let mid = 0.5 * (lo + hi);
    if span <= mid.abs() * 1e-9 {
        let pad = if mid == 0.0 { 0.5 } else { mid.abs() * 0.05 };
        (mid - pad, mid + pad)
    } else {
        (lo - span * frac, hi + span * frac)
    }
}

/// Widen `[lo, hi]` (both positive) by `frac` of its span in log space; a (near-)empty span gets a
/// factor 1.5 each way.
fn pad_log(lo: f64, hi: f64, frac: f64) -> (f64, f64) {
    let ratio = hi / lo;
    if ratio.is_nan() || ratio <= 1.0 + 1e-9 {
        (lo / 1.5, hi * 1.5)
    } else {
        let f = ratio.powf(frac);
        (lo / f, hi * f)
    }
}

/// A range plotters can draw: finite ends, a finite span not too small for tick placement, and
/// positive ends on a log axis.
fn check_range(axis: &'static str, (lo, hi): (f64, f64), log: bool) -> Result<(), FigureProblem> {
    let ok = if log {
        lo > 0.0 && hi.is_finite() && (hi / lo).is_finite() && hi / lo > 1.0 && lo > 1e-300
    } else {
        lo.is_finite() && hi.is_finite() && (hi - lo).is_finite() && hi - lo > 1e-250
    };
    if ok {
        Ok(())
    } else {
        Err(FigureProblem::AxisRange { axis, lo, hi })
    }
}

/// Pick the plot corner with the fewest points for the legend (ties: upper right first).
fn legend_position(layout: &Layout, log_y: bool) -> SeriesLabelPosition {
    let fx = |x: f64| (x - layout.x.0) / (layout.x.1 - layout.x.0);
    let fy = |y: f64| {
        if log_y {
            (y.ln() - layout.y.0.ln()) / (layout.y.1.ln() - layout.y.0.ln())
        } else {
            (y - layout.y.0) / (layout.y.1 - layout.y.0)
        }
    };
    // (position, right half?, upper half?)
    let corners = [
        (SeriesLabelPosition::UpperRight, true, true),
        (SeriesLabelPosition::UpperLeft, false, true),
        (SeriesLabelPosition::LowerRight, true, false),
        (SeriesLabelPosition::LowerLeft, false, false),
    ];
    let mut best = (usize::MAX, SeriesLabelPosition::UpperRight);
    for (pos, right, upper) in corners {
        let mut count = 0usize;
        for s in &layout.series {
            for p in &s.points {
                let (u, v) = (fx(p.0), fy(p.1));
                let in_x = if right { u >= 0.6 } else { u <= 0.4 };
                let in_y = if upper { v >= 0.6 } else { v <= 0.4 };
                count += usize::from(in_x && in_y);
            }
        }
        if count < best.0 {
            best = (count, pos);
        }
    }
    best.1
}

/// A compact tick label: integers plainly, others with at most 4 decimals, very large or small
/// magnitudes in scientific notation.
fn tick_label(v: f64) -> String {
    let a = v.abs();
    if a == 0.0 {
        return "0".to_string();
    }
    if !(1e-3..1e6).contains(&a) {
        let s = format!("{v:.2e}");
        // "1.50e-5" → "1.5e-5", "1.00e7" → "1e7"
        return match s.split_once('e') {
            Some((m, e)) => {
                let m = if m.contains('.') {
                    m.trim_end_matches('0').trim_end_matches('.')
                } else {
                    m
                };
                format!("{m}e{e}")
            }
            None => s,
        };
    }
    let s = format!("{v:.4}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".to_string()
    } else {
        s.to_string()
    }
}

/// Tick marks for a logarithmic axis over `[lo, hi]` (both positive): labelled ("bold") ticks at
/// powers of ten, or at 1-2-5 or 1…9 times them when that gives too few (at least 4 if possible, at
/// most about 12), falling back to evenly spaced ticks within less than a decade; grid ("light")
/// lines at 1…9 times each power of ten (powers alone over many decades).
fn log_ticks(lo: f64, hi: f64) -> (Vec<f64>, Vec<f64>) {
    let k_lo = lo.log10().floor() as i32;
    let k_hi = hi.log10().ceil() as i32;
    let within = |mantissas: &[f64], every: i32| {
        let mut ticks = Vec::new();
        for k in (k_lo..=k_hi).filter(|k| (k - k_lo) % every == 0) {
            for m in mantissas {
                let v = m * 10f64.powi(k);
                if v >= lo * (1.0 - 1e-12) && v <= hi * (1.0 + 1e-12) {
                    ticks.push(v);
                }
            }
        }
        ticks
    };
    let all_nine = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0];
    let decades = k_hi - k_lo;
    let light = if decades <= 8 {
        within(&all_nine, 1)
    } else {
        within(&[1.0], 1)
    };
    let every = (decades / 10).max(1);
    let mut bold = within(&[1.0], every);
    for mantissas in [&[1.0, 2.0, 5.0][..], &all_nine[..]] {
        if bold.len() >= 4 {
            break;
        }
        let denser = within(mantissas, 1);
        if denser.len() > 14 {
            break;
        }
        bold = denser;
    }
    if bold.len() < 3 {
        bold = linear_ticks(lo, hi);
    }
    (bold, light)
}

/// About five evenly spaced ticks at 1-2-5 steps inside `[lo, hi]`.
fn linear_ticks(lo: f64, hi: f64) -> Vec<f64> {
    let raw = (hi - lo) / 5.0;
    let base = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * base)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * base);
    let first = (lo / step).ceil() as i64;
    let last = (hi / step).floor() as i64;
    (first..=last.min(first + 20))
        .map(|i| i as f64 * step)
        .collect()
}

// ---------------------------------------------------------------------------------------------
// Drawing
// ---------------------------------------------------------------------------------------------

fn register_font(path: &Path) -> Result<(), PlotError> {
    static REGISTERED: OnceLock<Result<(), String>> = OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            plotters::style::register_font(FAMILY, FontStyle::Normal, FONT)
                .map_err(|_| "DejaVu Sans subset did not parse as a TrueType font".to_string())
        })
        .clone()
        .map_err(|message| PlotError::Font {
            path: path.to_path_buf(),
            message,
        })
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    fig: &Figure,
    layout: &Layout,
) -> Result<(), String> {
    let (y0, y1) = layout.y;
    if fig.log_y {
        let (bold, light) = log_ticks(y0, y1);
        let spec = (y0..y1)
            .log_scale()
            .with_key_points(bold)
            .with_light_points(light);
        draw_chart(root, fig, layout, spec)
    } else {
        draw_chart(root, fig, layout, y0..y1)
    }
}

fn draw_chart<DB, Y>(
    root: &DrawingArea<DB, Shift>,
    fig: &Figure,
    layout: &Layout,
    y_spec: Y,
) -> Result<(), String>
where
    DB: DrawingBackend,
    Y: AsRangedCoord<Value = f64>,
    Y::CoordDescType: ValueFormatter<f64>,
{
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(e)?;
    let (width, height) = root.dim_in_pixel();
    let scale = f64::from(width.min(height * 1000 / 650)) / 1000.0;
    let px = |v: f64| ((v * scale).round() as i32).max(1);
    let font = |size: f64| (FAMILY, (size * scale).max(6.0));

    let mut builder = ChartBuilder::on(root);
    builder
        .margin(px(20.0))
        .margin_right(px(30.0))
        .x_label_area_size(px(if fig.x_label.is_empty() { 35.0 } else { 60.0 }))
        .y_label_area_size(px(if fig.y_label.is_empty() { 60.0 } else { 85.0 }));
    if !fig.title.is_empty() {
        builder.caption(&fig.title, font(28.0));
    }
    let (x0, x1) = layout.x;
    let mut chart = builder.build_cartesian_2d(x0..x1, y_spec).map_err(e)?;

    let formatter = |v: &f64| tick_label(*v);
    let mut mesh = chart.configure_mesh();
    mesh.x_labels(10)
        .y_labels(10)
        .x_label_formatter(&formatter)
        .y_label_formatter(&formatter)
        .label_style(font(15.0))
        .axis_desc_style(font(19.0))
        .bold_line_style(BLACK.mix(0.15))
        .light_line_style(BLACK.mix(0.05));
    if !fig.x_label.is_empty() {
        mesh.x_desc(fig.x_label.as_str());
    }
    if !fig.y_label.is_empty() {
        mesh.y_desc(fig.y_label.as_str());
    }
    mesh.draw().map_err(e)?;

    // Bands first, so that every line is drawn over every band.
    for (i, s) in layout.series.iter().enumerate() {
        if s.points.iter().all(|p| p.2 == p.3) {
            continue;
        }
        let colour = COLOURS[i % COLOURS.len()];
        let outline: Vec<(f64, f64)> = s
            .points
            .iter()
            .map(|p| (p.0, p.3))
            .chain(s.points.iter().rev().map(|p| (p.0, p.2)))
            .collect();
        chart
            .draw_series(std::iter::once(Polygon::new(
                outline,
                colour.mix(0.18).filled(),
            )))
            .map_err(e)?;
    }

    // The threshold line under the curves; its legend entry comes after theirs (below).
    let threshold_style = BLACK.mix(0.75).stroke_width(px(2.0) as u32);
    if let Some((value, _)) = &fig.threshold {
        chart
            .draw_series(DashedLineSeries::new(
                vec![(x0, *value), (x1, *value)],
                px(10.0),
                px(6.0),
                threshold_style,
            ))
            .map_err(e)?;
    }

    for (i, s) in layout.series.iter().enumerate() {
        let colour = COLOURS[i % COLOURS.len()];
        let marker = MARKERS[i % MARKERS.len()];
        let line_style = colour.stroke_width(px(2.5) as u32);
        let size = px(5.0);
        let stroke = px(2.0) as u32;
        let anno = chart
            .draw_series(LineSeries::new(
                s.points.iter().map(|p| (p.0, p.1)),
                line_style,
            ))
            .map_err(e)?;
        let half = px(11.0);
        anno.label(s.name.as_str()).legend(move |(x, y)| {
            let line = PathElement::new(vec![(x, y), (x + 2 * half, y)], line_style);
            let m = marker_element::<DB>(marker, (x + half, y), size, colour, stroke);
            EmptyElement::at((0, 0)) + line + m
        });
        let stride = s.points.len().div_ceil(MAX_MARKERS);
        chart
            .draw_series(s.points.iter().step_by(stride).map(|p| {
                EmptyElement::at((p.0, p.1))
                    + marker_element::<DB>(marker, (0, 0), size, colour, stroke)
            }))
            .map_err(e)?;
    }

    if let Some((_, label)) = &fig.threshold {
        if !label.is_empty() {
            let (dash, gap) = (px(9.0), px(4.0));
            let style = threshold_style;
            chart
                .draw_series(std::iter::empty::<PathElement<(f64, f64)>>())
                .map_err(e)?
                .label(label.as_str())
                .legend(move |(x, y)| {
                    EmptyElement::at((x, y))
                        + PathElement::new(vec![(0, 0), (dash, 0)], style)
                        + PathElement::new(vec![(dash + gap, 0), (2 * dash + gap, 0)], style)
                });
        }
    }

    chart
        .configure_series_labels()
        .position(legend_position(layout, fig.log_y))
        .margin(px(12.0))
        .legend_area_size(px(32.0))
        .label_font(font(16.0))
        .background_style(WHITE.mix(0.88))
        .border_style(BLACK.mix(0.4))
        .draw()
        .map_err(e)?;
    Ok(())
}

/// A marker centred on `at` (in pixels).
fn marker_element<DB: DrawingBackend>(
    marker: Marker,
    at: (i32, i32),
    size: i32,
    colour: RGBColor,
    stroke: u32,
) -> DynElement<'static, DB, (i32, i32)> {
    let (x, y) = at;
    let filled = colour.filled();
    let outline = colour.stroke_width(stroke);
    match marker {
        Marker::Circle => Circle::new(at, size, filled).into_dyn(),
        Marker::HollowCircle => Circle::new(at, size, outline).into_dyn(),
        Marker::Square => {
            let s = size * 9 / 10;
            Rectangle::new([(x - s, y - s), (x + s, y + s)], filled).into_dyn()
        }
        Marker::Triangle => {
            let s = size * 6 / 5;
            Polygon::new(
                vec![(x, y - s), (x + s, y + s * 4 / 5), (x - s, y + s * 4 / 5)],
                filled,
            )
            .into_dyn()
        }
        Marker::Diamond => {
            let s = size * 6 / 5;
            Polygon::new(vec![(x, y - s), (x + s, y), (x, y + s), (x - s, y)], filled).into_dyn()
        }
        Marker::Cross => Cross::new(at, size, outline).into_dyn(),
    }
}

// ---------------------------------------------------------------------------------------------
// Atomic write
// ---------------------------------------------------------------------------------------------

/// Writes `bytes` to `path` atomically (`atomic_write::write_atomic`); on failure `path` is
/// left as it was.
fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), PlotError> {
    if path.file_name().is_none() {
        return Err(PlotError::InvalidPath {
            path: path.to_path_buf(),
        });
    }
    atomic_write::write_atomic(path, bytes).map_err(|source| PlotError::Write {
        path: path.to_path_buf(),
        step: "writing it atomically".to_owned(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tick_labels_are_compact() {
        let labels: Vec<String> = [0.0, 50.0, -2.5, 0.1 + 0.2, 1.5e-5, 2e7, -0.0]
            .iter()
            .map(|v| tick_label(*v))
            .collect();
        assert_eq!(labels, ["0", "50", "-2.5", "0.3", "1.5e-5", "2e7", "0"]);
    }

    #[test]
    fn log_ticks_pick_a_readable_density() {
        let close = |a: &[f64], b: &[f64]| {
            a.len() == b.len()
                && a.iter()
                    .zip(b)
                    .all(|(x, y)| (x - y).abs() <= 1e-12 * y.abs())
        };
        // Six decades: powers of ten.
        let (bold, light) = log_ticks(1e-3, 1e3);
        assert!(
            close(&bold, &[1e-3, 1e-2, 0.1, 1.0, 10.0, 100.0, 1e3]),
            "{bold:?}"
        );
        assert_eq!(light.len(), 9 * 6 + 1);
        // One and a bit decades: 1-2-5.
        let (bold, _) = log_ticks(1.7, 33.0);
        assert!(close(&bold, &[2.0, 5.0, 10.0, 20.0]), "{bold:?}");
        // Within a decade: 1…9, or evenly spaced when even that is too few.
        let (bold, _) = log_ticks(2.5, 7.5);
        assert!(close(&bold, &[3.0, 4.0, 5.0, 6.0, 7.0]), "{bold:?}");
        let (bold, _) = log_ticks(3.1, 3.9);
        assert!(
            bold.len() >= 3 && bold.iter().all(|v| (3.1..=3.9).contains(v)),
            "{bold:?}"
        );
    }
}
