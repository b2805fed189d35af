//! A small plotting layer on top of `plotters`: line/point figures with linear or log axes,
//! a filled-region picture for stability regions, and film strips / animated GIFs.
//!
//! Everything writes atomically (to a temporary file in the same directory, then a rename),
//! so a report directory never holds half-written pictures.
//!
//! Text needs a font. The machines this runs on may have no system fonts at all, so the
//! DejaVu Sans font (assets/fonts/DejaVuSans.ttf, licence next to it) is compiled into the
//! binary and registered with plotters' `ab_glyph` text renderer before the first drawing.
//!
//! ```no_run
//! use pbm_testbed::plot::{Figure, Series};
//! let mut fig = Figure::new("Convergence of explicit Euler", "step h [s]", "max position error [m]");
//! fig.x_log = true;
//! fig.y_log = true;
//! fig.series.push(Series::line_and_points("measured", vec![(1e-3, 2e-3), (1e-2, 2e-2)]));
//! fig.series.push(Series::dashed("slope 1", vec![(1e-3, 1e-3), (1e-2, 1e-2)]));
//! fig.save(std::path::Path::new("reports/convergence")).unwrap(); // convergence.png + .svg
//! ```

use std::fs;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::OnceLock;

use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::element::{DashedPathElement, Drawable, PointCollection};
use plotters::prelude::*;

use crate::error::{PbmError, Result};

/// A colour, red-green-blue, 0–255 each.
pub use plotters::style::RGBColor as Rgb;

/// Size in pixels of the PNG written by [`Figure::save`] and [`RegionPlot::save`].
pub const FIGURE_SIZE: (u32, u32) = (1024, 768);

/// The font family name under which the embedded font is registered.
const FONT: &str = "sans-serif";
/// The embedded font: DejaVu Sans 2.37 (Bitstream Vera licence, see assets/fonts/).
const FONT_BYTES: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

const TITLE_SIZE: u32 = 30;
const AXIS_TITLE_SIZE: u32 = 22;
const TICK_LABEL_SIZE: u32 = 18;
const LEGEND_SIZE: u32 = 18;
const CAPTION_SIZE: u32 = 18;
/// Height in pixels of the caption band at the top of every [`Canvas`].
const CAPTION_BAND: u32 = 28;

const LINE_WIDTH: u32 = 2;
const MARKER_RADIUS: u32 = 4;
const GRID_MAJOR: Rgb = Rgb(205, 205, 205);
const GRID_MINOR: Rgb = Rgb(238, 238, 238);
const REGION_FILL: Rgb = Rgb(190, 215, 238);

/// The fixed series palette (Okabe–Ito colours, readable by colour-blind readers, plus two).
/// Series `i` of a figure always gets `PALETTE[i % PALETTE.len()]`.
pub const PALETTE: [Rgb; 9] = [
    Rgb(0, 114, 178),   // blue
    Rgb(213, 94, 0),    // vermillion
    Rgb(0, 158, 115),   // bluish green
    Rgb(204, 121, 167), // reddish purple
    Rgb(230, 159, 0),   // orange
    Rgb(86, 180, 233),  // sky blue
    Rgb(0, 0, 0),       // black
    Rgb(140, 86, 75),   // brown
    Rgb(127, 127, 127), // grey
];

/// The colour of series number `i` (deterministic, cycles through [`PALETTE`]).
pub fn palette(i: usize) -> Rgb {
    PALETTE[i % PALETTE.len()]
}

// ---------------------------------------------------------------------------------------------
// Figures
// ---------------------------------------------------------------------------------------------

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SeriesStyle {
    /// A solid line through the points, in order.
    Line,
    /// A filled circle at each point.
    Points,
    /// A solid line with a circle at each point.
    LineAndPoints,
    /// A dashed line, e.g. for a reference slope.
    Dashed,
}

/// One labelled set of `(x, y)` points.
///
/// Non-finite points (and, on a log axis, non-positive ones) are skipped; a line is broken
/// where a point is skipped rather than drawn across the gap.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// The legend text; an empty label keeps the series out of the legend.
    pub label: String,
    pub points: Vec<(f64, f64)>,
    pub style: SeriesStyle,
}

impl Series {
    pub fn new(label: impl Into<String>, points: Vec<(f64, f64)>, style: SeriesStyle) -> Self {
        Series { label: label.into(), points, style }
    }
    pub fn line(label: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Series::new(label, points, SeriesStyle::Line)
    }
    pub fn points(label: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Series::new(label, points, SeriesStyle::Points)
    }
    pub fn line_and_points(label: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Series::new(label, points, SeriesStyle::LineAndPoints)
    }
    pub fn dashed(label: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Series::new(label, points, SeriesStyle::Dashed)
    }
}

/// Which corner of the plotting area holds the legend box.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LegendPosition {
    /// The corner where the legend hides the least data (ties: upper right, upper left,
    /// lower right, lower left).
    #[default]
    Auto,
    UpperLeft,
    UpperRight,
    LowerLeft,
    LowerRight,
}

/// A 2-D figure: several series on linear or logarithmic axes.
///
/// Build it with [`Figure::new`], set the fields, then [`Figure::save`].
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    pub title: String,
    /// The x-axis title, with its unit, e.g. `"step h [s]"`.
    pub x_label: String,
    /// The y-axis title, with its unit, e.g. `"energy drift [J]"`.
    pub y_label: String,
    pub x_log: bool,
    pub y_log: bool,
    pub series: Vec<Series>,
    /// `None`: fit the data, with a small margin.
    pub x_range: Option<(f64, f64)>,
    /// `None`: fit the data, with a small margin.
    pub y_range: Option<(f64, f64)>,
    pub legend: LegendPosition,
}

impl Figure {
    /// An empty figure with linear axes, automatic ranges and an automatically placed legend.
    pub fn new(title: impl Into<String>, x_label: impl Into<String>, y_label: impl Into<String>) -> Self {
        Figure {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            x_log: false,
            y_log: false,
            series: Vec::new(),
            x_range: None,
            y_range: None,
            legend: LegendPosition::default(),
        }
    }

    /// Writes `<path>.png` (1024×768) and `<path>.svg`; `path` is given without extension
    /// (`reports/convergence` gives `reports/convergence.png` and `reports/convergence.svg`).
    /// Missing parent directories are created.
    pub fn save(&self, path_without_extension: &Path) -> Result<()> {
        let chart = self.chart()?;
        save_chart(&chart, path_without_extension)
    }

    /// Decides ranges and ticks and turns the series into drawable pieces.
    fn chart(&self) -> Result<Chart<'_>> {
        let x = Axis::new("x range", self.x_range, self.x_log, self.usable_points().map(|p| p.0))?;
        let y = Axis::new("y range", self.y_range, self.y_log, self.usable_points().map(|p| p.1))?;
        let series = self.series.iter().enumerate().map(|(i, s)| Prepared::new(s, palette(i), &x, &y)).collect();
        Ok(Chart {
            title: &self.title,
            x_label: &self.x_label,
            y_label: &self.y_label,
            x,
            y,
            series,
            legend: self.legend,
            cells: Vec::new(),
            cell_label: "",
            zero_axes: false,
        })
    }

    /// All points that can be shown on this figure's axes (they decide the automatic ranges).
    fn usable_points(&self) -> impl Iterator<Item = (f64, f64)> + '_ {
        self.series
            .iter()
            .flat_map(|s| s.points.iter().copied())
            .filter(|&(x, y)| to_plot_space(x, self.x_log).is_some() && to_plot_space(y, self.y_log).is_some())
    }
}

// ---------------------------------------------------------------------------------------------
// Region pictures (stability regions in the complex plane)
// ---------------------------------------------------------------------------------------------

/// A picture of the set of points `(x, y)` where a predicate holds, e.g. the stability region
/// `{ z = x + iy : |R(z)| <= 1 }` of an integrator, with measured points drawn on top.
///
/// The rectangle `x_range × y_range` is cut into `resolution × resolution` cells and a cell is
/// filled when the predicate holds at its centre. Both axes are linear; the lines `x = 0` and
/// `y = 0` are drawn when they are in view.
#[derive(Debug, Clone, PartialEq)]
pub struct RegionPlot {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub x_range: (f64, f64),
    pub y_range: (f64, f64),
    /// Cells per axis (clamped to 2..=2000).
    pub resolution: usize,
    /// The legend text of the filled region (empty: not in the legend).
    pub region_label: String,
    /// Series drawn over the region.
    pub overlays: Vec<Series>,
    pub legend: LegendPosition,
}

impl RegionPlot {
    /// Writes `<path>.png` and `<path>.svg`, filling the cells where `inside(x, y)` is true.
    pub fn save(&self, path_without_extension: &Path, inside: impl Fn(f64, f64) -> bool) -> Result<()> {
        let x = Axis::new("region x range", Some(self.x_range), false, std::iter::empty())?;
        let y = Axis::new("region y range", Some(self.y_range), false, std::iter::empty())?;
        let n = self.resolution.clamp(2, 2000);
        let chart = Chart {
            title: &self.title,
            x_label: &self.x_label,
            y_label: &self.y_label,
            cells: region_cells(self.x_range, self.y_range, n, &inside),
            series: self.overlays.iter().enumerate().map(|(i, s)| Prepared::new(s, palette(i), &x, &y)).collect(),
            x,
            y,
            legend: self.legend,
            cell_label: &self.region_label,
            zero_axes: true,
        };
        save_chart(&chart, path_without_extension)
    }
}

/// Shorthand for [`RegionPlot::save`] with an automatically placed legend and the region
/// labelled "region where f holds"; see there.
#[allow(clippy::too_many_arguments)]
pub fn save_region(
    path_without_extension: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    x_range: (f64, f64),
    y_range: (f64, f64),
    resolution: usize,
    f: impl Fn(f64, f64) -> bool,
    overlays: &[Series],
) -> Result<()> {
    let plot = RegionPlot {
        title: title.to_string(),
        x_label: x_label.to_string(),
        y_label: y_label.to_string(),
        x_range,
        y_range,
        resolution,
        region_label: "region where f holds".to_string(),
        overlays: overlays.to_vec(),
        legend: LegendPosition::Auto,
    };
    plot.save(path_without_extension, f)
}

/// The filled cells as rectangles `[x0, x1, y0, y1]`. Neighbouring filled cells of a row are
/// merged into one rectangle, which keeps the SVG small.
fn region_cells(
    (x0, x1): (f64, f64),
    (y0, y1): (f64, f64),
    n: usize,
    inside: &dyn Fn(f64, f64) -> bool,
) -> Vec<[f64; 4]> {
    let dx = (x1 - x0) / n as f64;
    let dy = (y1 - y0) / n as f64;
    let mut cells = Vec::new();
    for j in 0..n {
        let y_low = y0 + j as f64 * dy;
        let y_high = y0 + (j + 1) as f64 * dy;
        let y_centre = y_low + 0.5 * dy;
        let mut run_start = None;
        // One step past the last cell closes a run that reaches the right edge.
        for i in 0..=n {
            let filled = i < n && inside(x0 + (i as f64 + 0.5) * dx, y_centre);
            match (filled, run_start) {
                (true, None) => run_start = Some(i),
                (false, Some(start)) => {
                    cells.push([x0 + start as f64 * dx, x0 + i as f64 * dx, y_low, y_high]);
                    run_start = None;
                }
                _ => {}
            }
        }
    }
    cells
}

// ---------------------------------------------------------------------------------------------
// Axes: ranges, ticks and tick labels
// ---------------------------------------------------------------------------------------------

/// A value in "plot space": itself on a linear axis, its base-10 logarithm on a log axis.
/// `None` when the value cannot be shown (not finite, or not positive on a log axis).
fn to_plot_space(v: f64, log: bool) -> Option<f64> {
    match (log, v.is_finite()) {
        (_, false) => None,
        (false, true) => Some(v),
        (true, true) if v > 0.0 => Some(v.log10()),
        (true, true) => None,
    }
}

/// One axis, with everything in plot space.
#[derive(Clone)]
struct Axis {
    lo: f64,
    hi: f64,
    log: bool,
    /// Labelled ticks (with a bold grid line).
    major: Vec<f64>,
    /// Light grid lines.
    minor: Vec<f64>,
    /// Linear axes: the spacing of the major ticks (decides how many decimals labels get).
    step: f64,
}

impl Axis {
    /// `fixed` is the user's range in data units; without one, the range fits `values` with a
    /// 5 % margin on each side.
    fn new(
        what: &'static str,
        fixed: Option<(f64, f64)>,
        log: bool,
        values: impl Iterator<Item = f64>,
    ) -> Result<Axis> {
        let (lo, hi) = match fixed {
            Some(range) => Self::checked_range(what, range, log)?,
            None => Self::fitted_range(values.filter_map(|v| to_plot_space(v, log))),
        };
        let (major, minor, step) = if log {
            let (major, minor) = log_ticks(lo, hi);
            (major, minor, 0.0)
        } else {
            let step = nice_step(hi - lo, 8.0);
            (multiples_of(step, lo, hi), multiples_of(step / 5.0, lo, hi), step)
        };
        Ok(Axis { lo, hi, log, major, minor, step })
    }

    fn checked_range(what: &'static str, (lo, hi): (f64, f64), log: bool) -> Result<(f64, f64)> {
        let invalid = |requirement| PbmError::InvalidSetting { what, requirement, value: format!("({lo}, {hi})") };
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err(invalid("finite, with low < high"));
        }
        match (to_plot_space(lo, log), to_plot_space(hi, log)) {
            (Some(lo), Some(hi)) => Ok((lo, hi)),
            _ => Err(invalid("positive on a log axis")),
        }
    }

    fn fitted_range(values: impl Iterator<Item = f64>) -> (f64, f64) {
        let (min, max) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
        if min > max {
            return (0.0, 1.0); // no data at all
        }
        // Keep the range's width finite even for values near ±f64::MAX (a blown-up simulation).
        let (min, max) = (min.max(-0.25 * f64::MAX), max.min(0.25 * f64::MAX));
        let span = max - min;
        let pad = if span > 1e-12 * max.abs().max(min.abs()) {
            0.05 * span
        } else if min == 0.0 {
            1.0
        } else {
            0.1 * min.abs() // all values (nearly) equal: show a window around them
        };
        (min - pad, max + pad)
    }

    /// The text of the tick at plot-space value `p`.
    fn label(&self, p: f64) -> String {
        if self.log {
            log_label(p)
        } else {
            linear_label(p, self.step, self.lo.abs().max(self.hi.abs()))
        }
    }
}

/// plotters draws an axis through this trait: a linear map of plot-space values to pixels,
/// and our own tick positions (plotters' defaults do not suit log axes drawn in plot space).
impl Ranged for Axis {
    type FormatOption = DefaultFormatting; // replaced by `Axis::label` in `draw_chart`
    type ValueType = f64;

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        RangedCoordf64::from(self.lo..self.hi).map(value, limit)
    }

    fn key_points<Hint: KeyPointHint>(&self, hint: Hint) -> Vec<f64> {
        if hint.weight().allow_light_points() {
            self.minor.clone()
        } else {
            self.major.clone()
        }
    }

    fn range(&self) -> std::ops::Range<f64> {
        self.lo..self.hi
    }
}

/// A "nice" tick spacing (1, 2 or 5 times a power of ten) giving about `target` ticks.
fn nice_step(span: f64, target: f64) -> f64 {
    let raw = span / target;
    let magnitude = 10f64.powf(raw.log10().floor());
    let mantissa = raw / magnitude;
    let nice = if mantissa < 1.5 {
        1.0
    } else if mantissa < 3.5 {
        2.0
    } else if mantissa < 7.5 {
        5.0
    } else {
        10.0
    };
    nice * magnitude
}

/// All integer multiples of `step` in `[lo, hi]`.
fn multiples_of(step: f64, lo: f64, hi: f64) -> Vec<f64> {
    let first = (lo / step - 1e-9).ceil() as i64;
    let last = (hi / step + 1e-9).floor() as i64;
    (first..=last).map(|i| i as f64 * step).collect()
}

/// Linear tick label: as many decimals as the tick spacing needs; scientific notation for
/// very large or very small axes.
fn linear_label(v: f64, step: f64, max_abs: f64) -> String {
    if v.abs() < 1e-6 * step {
        return "0".to_string();
    }
    let step_exponent = step.log10().floor();
    if !(1e-3..1e5).contains(&max_abs) {
        let digits = (v.abs().log10().floor() - step_exponent).max(0.0) as usize;
        format!("{v:.digits$e}")
    } else {
        let decimals = (-step_exponent).max(0.0) as usize;
        format!("{v:.decimals$}")
    }
}

/// Log tick label for plot-space value `p` (= log10 of the value): `1e-3`, `2e-3`, …
fn log_label(p: f64) -> String {
    let v = 10f64.powf(p);
    let mantissa = v / 10f64.powf(v.log10().floor());
    if (mantissa - mantissa.round()).abs() < 1e-6 {
        format!("{v:.0e}")
    } else {
        format!("{v:.2e}")
    }
}

/// Ticks of a log axis spanning plot-space `[lo, hi]`: labelled decades when the axis spans
/// several, otherwise labelled 1-2-5 (or 1…9) multiples; light lines at the 2…9 multiples.
fn log_ticks(lo: f64, hi: f64) -> (Vec<f64>, Vec<f64>) {
    let eps = 1e-9;
    let first = ((lo - eps).floor() as i32).max(-330);
    let last = ((hi + eps).ceil() as i32).min(330);
    let in_view = |p: &f64| *p >= lo - eps && *p <= hi + eps;
    let multiples = |mantissas: &[f64]| -> Vec<f64> {
        (first..=last)
            .flat_map(|k| mantissas.iter().map(move |m| (m * 10f64.powi(k)).log10()))
            .filter(in_view)
            .collect()
    };
    let all_digits = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0];
    let decades: Vec<f64> = (first..=last).map(f64::from).filter(in_view).collect();
    if decades.len() >= 3 {
        // Label at most about ten decades; show the 2…9 lines only when they are not too dense.
        let stride = decades.len().div_ceil(10) as i64;
        let major = decades.iter().copied().filter(|p| (p.round() as i64).rem_euclid(stride) == 0).collect();
        let minor = if stride == 1 { multiples(&all_digits) } else { decades };
        return (major, minor);
    }
    let mut major = multiples(&[1.0, 2.0, 5.0]);
    if major.len() < 3 {
        major = multiples(&all_digits);
    }
    if major.len() < 2 {
        // Less than a factor of ~2 in view: linear ticks in data units.
        let (a, b) = (10f64.powf(lo), 10f64.powf(hi));
        major = multiples_of(nice_step(b - a, 5.0), a, b).into_iter().filter(|v| *v > 0.0).map(f64::log10).collect();
    }
    (major, multiples(&all_digits))
}

// ---------------------------------------------------------------------------------------------
// Drawing a chart (shared by figures and region pictures, for both PNG and SVG)
// ---------------------------------------------------------------------------------------------

/// Everything needed to draw one chart, already in plot space.
struct Chart<'a> {
    title: &'a str,
    x_label: &'a str,
    y_label: &'a str,
    x: Axis,
    y: Axis,
    series: Vec<Prepared>,
    legend: LegendPosition,
    /// Filled rectangles `[x0, x1, y0, y1]` drawn under everything else (region pictures).
    cells: Vec<[f64; 4]>,
    cell_label: &'a str,
    /// Draw the lines x = 0 and y = 0.
    zero_axes: bool,
}

/// A series in plot space, cut to the visible box.
struct Prepared {
    label: String,
    style: SeriesStyle,
    colour: Rgb,
    /// Connected pieces of the line.
    runs: Vec<Vec<(f64, f64)>>,
    /// The visible points, for markers.
    dots: Vec<(f64, f64)>,
}

impl Prepared {
    fn new(series: &Series, colour: Rgb, x: &Axis, y: &Axis) -> Prepared {
        let visible = (x.lo, x.hi, y.lo, y.hi);
        let plotted: Vec<Option<(f64, f64)>> = series
            .points
            .iter()
            .map(|&(px, py)| Some((to_plot_space(px, x.log)?, to_plot_space(py, y.log)?)))
            .collect();

        let mut runs = Vec::new();
        let mut run: Vec<(f64, f64)> = Vec::new();
        for pair in plotted.windows(2) {
            let cut = match (pair[0], pair[1]) {
                (Some(a), Some(b)) => clip_segment(a, b, visible),
                _ => None, // a skipped point breaks the line
            };
            match cut {
                Some(seg) => {
                    if seg.start_cut || run.is_empty() {
                        finish_run(&mut runs, &mut run);
                        run.push(seg.start);
                    }
                    run.push(seg.end);
                    if seg.end_cut {
                        finish_run(&mut runs, &mut run);
                    }
                }
                None => finish_run(&mut runs, &mut run),
            }
        }
        finish_run(&mut runs, &mut run);

        let eps_x = 1e-9 * (x.hi - x.lo);
        let eps_y = 1e-9 * (y.hi - y.lo);
        let dots = plotted
            .into_iter()
            .flatten()
            .filter(|&(px, py)| px >= x.lo - eps_x && px <= x.hi + eps_x && py >= y.lo - eps_y && py <= y.hi + eps_y)
            .collect();
        Prepared { label: series.label.clone(), style: series.style, colour, runs, dots }
    }
}

fn finish_run(runs: &mut Vec<Vec<(f64, f64)>>, run: &mut Vec<(f64, f64)>) {
    if run.len() >= 2 {
        runs.push(std::mem::take(run));
    } else {
        run.clear();
    }
}

/// The visible part of a segment, and whether either end had to be cut off.
struct Clipped {
    start: (f64, f64),
    end: (f64, f64),
    start_cut: bool,
    end_cut: bool,
}

/// Cuts the segment `a → b` to the box `x0..x1 × y0..y1` (Liang–Barsky). `None` when no part
/// of it is inside.
fn clip_segment(a: (f64, f64), b: (f64, f64), (x0, x1, y0, y1): (f64, f64, f64, f64)) -> Option<Clipped> {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    if !(dx.is_finite() && dy.is_finite()) {
        return None;
    }
    // The segment is a + t·(dx, dy), t in [0, 1]; each side of the box limits t from one end.
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (p, q) in [(-dx, a.0 - x0), (dx, x1 - a.0), (-dy, a.1 - y0), (dy, y1 - a.1)] {
        if p == 0.0 {
            if q < 0.0 {
                return None; // parallel to this side and outside it
            }
        } else {
            let t = q / p;
            if p < 0.0 {
                t0 = t0.max(t); // entering
            } else {
                t1 = t1.min(t); // leaving
            }
        }
    }
    if t0 > t1 {
        return None;
    }
    let at = |t: f64| (a.0 + t * dx, a.1 + t * dy);
    Some(Clipped {
        start: if t0 > 0.0 { at(t0) } else { a },
        end: if t1 < 1.0 { at(t1) } else { b },
        start_cut: t0 > 0.0,
        end_cut: t1 < 1.0,
    })
}

/// Draws the chart on any plotters backend (the bitmap one for PNG, the SVG one).
fn draw_chart<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    chart: &Chart,
) -> std::result::Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    root.fill(&WHITE)?;
    let mut builder = ChartBuilder::on(root);
    builder.margin(24).x_label_area_size(64).y_label_area_size(100);
    if !chart.title.is_empty() {
        builder.caption(chart.title, (FONT, TITLE_SIZE));
    }
    let mut ctx = builder.build_cartesian_2d(chart.x.clone(), chart.y.clone())?;

    // The filled region goes first so that the grid and the data stay visible on top of it.
    if !chart.cells.is_empty() || !chart.cell_label.is_empty() {
        let cells = chart.cells.iter().map(|c| Rectangle::new([(c[0], c[2]), (c[1], c[3])], REGION_FILL.filled()));
        let anno = ctx.draw_series(cells)?;
        if !chart.cell_label.is_empty() {
            anno.label(chart.cell_label)
                .legend(|(x, y)| Rectangle::new([(x, y - 7), (x + 28, y + 7)], REGION_FILL.filled()));
        }
    }

    let x_format = |v: &f64| chart.x.label(*v);
    let y_format = |v: &f64| chart.y.label(*v);
    ctx.configure_mesh()
        .x_desc(chart.x_label)
        .y_desc(chart.y_label)
        .x_label_formatter(&x_format)
        .y_label_formatter(&y_format)
        .label_style((FONT, TICK_LABEL_SIZE))
        .axis_desc_style((FONT, AXIS_TITLE_SIZE))
        .bold_line_style(GRID_MAJOR)
        .light_line_style(GRID_MINOR)
        .draw()?;

    if chart.zero_axes {
        let (x, y) = (&chart.x, &chart.y);
        if x.lo <= 0.0 && 0.0 <= x.hi {
            ctx.draw_series(std::iter::once(PathElement::new(vec![(0.0, y.lo), (0.0, y.hi)], BLACK)))?;
        }
        if y.lo <= 0.0 && 0.0 <= y.hi {
            ctx.draw_series(std::iter::once(PathElement::new(vec![(x.lo, 0.0), (x.hi, 0.0)], BLACK)))?;
        }
    }

    for s in &chart.series {
        let colour = s.colour;
        let line = colour.stroke_width(LINE_WIDTH);
        let paths = || s.runs.iter().map(move |run| PathElement::new(run.clone(), line));
        let dashes = || s.runs.iter().map(move |run| DashedPathElement::new(run.clone(), 10, 6, line));
        let dots = |r: u32| s.dots.iter().map(move |&p| Circle::new(p, r, colour.filled()));
        let anno = match s.style {
            SeriesStyle::Line => ctx.draw_series(paths())?,
            SeriesStyle::Dashed => ctx.draw_series(dashes())?,
            SeriesStyle::Points => ctx.draw_series(dots(MARKER_RADIUS))?,
            SeriesStyle::LineAndPoints => {
                ctx.draw_series(paths())?;
                ctx.draw_series(dots(MARKER_RADIUS - 1))?
            }
        };
        if s.label.is_empty() {
            continue; // not in the legend
        }
        // The legend shows a short sample of the series' style in front of its label.
        let anno = anno.label(s.label.as_str());
        match s.style {
            SeriesStyle::Line => anno.legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 28, y)], line)),
            SeriesStyle::Dashed => {
                anno.legend(move |(x, y)| DashedPathElement::new(vec![(x, y), (x + 28, y)], 7, 4, line))
            }
            SeriesStyle::Points => anno.legend(move |(x, y)| Circle::new((x + 14, y), MARKER_RADIUS, colour.filled())),
            SeriesStyle::LineAndPoints => anno.legend(move |(x, y)| {
                EmptyElement::at((x, y))
                    + PathElement::new(vec![(0, 0), (28, 0)], line)
                    + Circle::new((14, 0), MARKER_RADIUS - 1, colour.filled())
            }),
        };
    }

    let any_label = !chart.cell_label.is_empty() || chart.series.iter().any(|s| !s.label.is_empty());
    if any_label {
        let corner = match chart.legend {
            LegendPosition::Auto => emptiest_corner(chart),
            fixed => fixed,
        };
        let position = match corner {
            LegendPosition::Auto | LegendPosition::UpperRight => SeriesLabelPosition::UpperRight,
            LegendPosition::UpperLeft => SeriesLabelPosition::UpperLeft,
            LegendPosition::LowerLeft => SeriesLabelPosition::LowerLeft,
            LegendPosition::LowerRight => SeriesLabelPosition::LowerRight,
        };
        ctx.configure_series_labels()
            .position(position)
            .legend_area_size(36)
            .label_font((FONT, LEGEND_SIZE))
            .background_style(WHITE.mix(0.9))
            .border_style(BLACK)
            .draw()?;
    }
    Ok(())
}

/// The legend corner that hides the least: the one whose legend-sized box holds the smallest
/// share of the data (lines sampled along their length) plus filled region.
fn emptiest_corner(chart: &Chart) -> LegendPosition {
    // A rough legend size, as a fraction of a plotting area of about 860 × 620 pixels.
    let labels: Vec<&str> = std::iter::once(chart.cell_label)
        .chain(chart.series.iter().map(|s| s.label.as_str()))
        .filter(|l| !l.is_empty())
        .collect();
    let longest = labels.iter().map(|l| l.chars().count()).max().unwrap_or(0);
    let width = ((60.0 + 10.0 * longest as f64) / 860.0).min(0.9) * (chart.x.hi - chart.x.lo);
    let height = ((20.0 + 22.0 * labels.len() as f64) / 620.0).min(0.9) * (chart.y.hi - chart.y.lo);

    let mut samples = Vec::new();
    for s in &chart.series {
        samples.extend_from_slice(&s.dots);
        for run in &s.runs {
            for pair in run.windows(2) {
                let (a, b) = (pair[0], pair[1]);
                samples.extend((0..16).map(|i| {
                    let t = i as f64 / 16.0;
                    (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1))
                }));
            }
        }
    }
    let in_cells =
        |(px, py): (f64, f64)| chart.cells.iter().any(|c| c[0] <= px && px <= c[1] && c[2] <= py && py <= c[3]);

    let (x, y) = (&chart.x, &chart.y);
    let corners = [
        (LegendPosition::UpperRight, x.hi - width, y.hi - height),
        (LegendPosition::UpperLeft, x.lo, y.hi - height),
        (LegendPosition::LowerRight, x.hi - width, y.lo),
        (LegendPosition::LowerLeft, x.lo, y.lo),
    ];
    let hidden = |&(_, x0, y0): &(LegendPosition, f64, f64)| {
        let inside = |&(px, py): &(f64, f64)| x0 <= px && px <= x0 + width && y0 <= py && py <= y0 + height;
        let data = samples.iter().filter(|p| inside(p)).count() as f64 / samples.len().max(1) as f64;
        // The filled region, probed on an 8 × 4 grid over the box.
        let grid = (0..32).map(|k| (x0 + (k % 8) as f64 / 7.0 * width, y0 + (k / 8) as f64 / 3.0 * height));
        let region = grid.filter(|&p| in_cells(p)).count() as f64 / 32.0;
        data + region
    };
    // `min_by` keeps the first of equal candidates, so ties go in the order listed above.
    corners.iter().min_by(|a, b| hidden(a).total_cmp(&hidden(b))).map_or(LegendPosition::UpperRight, |c| c.0)
}

/// Renders the chart into `<path>.png` and `<path>.svg`.
fn save_chart(chart: &Chart, path_without_extension: &Path) -> Result<()> {
    let png_path = with_added_extension(path_without_extension, "png");
    let svg_path = with_added_extension(path_without_extension, "svg");

    let pixels =
        render_rgb(FIGURE_SIZE, |root| draw_chart(root, chart)).map_err(|reason| io_error(&png_path, reason))?;
    write_png(&png_path, FIGURE_SIZE, &pixels)?;

    let svg = render_svg(FIGURE_SIZE, |root| draw_chart(root, chart)).map_err(|reason| io_error(&svg_path, reason))?;
    write_atomically(&svg_path, |tmp| fs::write(tmp, svg.as_bytes()).map_err(|e| e.to_string()))
}

/// Draws into an in-memory RGB image (3 bytes a pixel, rows top to bottom).
fn render_rgb<F, E>((w, h): (u32, u32), draw: F) -> std::result::Result<Vec<u8>, String>
where
    F: FnOnce(&DrawingArea<BitMapBackend, Shift>) -> std::result::Result<(), E>,
    E: std::fmt::Display,
{
    ensure_font()?;
    let mut pixels = vec![255u8; 3 * w as usize * h as usize];
    {
        let root = BitMapBackend::with_buffer(&mut pixels, (w, h)).into_drawing_area();
        draw(&root).map_err(|e| e.to_string())?;
        root.present().map_err(|e| e.to_string())?;
    }
    Ok(pixels)
}

/// Draws into an SVG document held in a string.
fn render_svg<F, E>((w, h): (u32, u32), draw: F) -> std::result::Result<String, String>
where
    F: FnOnce(&DrawingArea<SVGBackend, Shift>) -> std::result::Result<(), E>,
    E: std::fmt::Display,
{
    ensure_font()?;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area();
        draw(&root).map_err(|e| e.to_string())?;
        root.present().map_err(|e| e.to_string())?;
    }
    Ok(svg)
}

// ---------------------------------------------------------------------------------------------
// Film strips and animations
// ---------------------------------------------------------------------------------------------

/// An RGB picture to draw a 2-D (projected) scene into: line segments and filled circles given
/// in world coordinates, plus a caption in a band along the top.
///
/// The world rectangle `x_range × y_range` is fitted into the picture below the caption band
/// with equal scales on both axes (circles stay round), centred, y pointing up. Anything
/// outside the picture is cut off; non-finite coordinates are ignored.
#[derive(Debug, Clone, PartialEq)]
pub struct Canvas {
    width: u32,
    height: u32,
    /// 3 bytes (r, g, b) a pixel, rows from the top.
    pixels: Vec<u8>,
    /// World to pixel: `px = origin.0 + scale.0 · x`, `py = origin.1 + scale.1 · y`.
    origin: (f64, f64),
    scale: (f64, f64),
}

impl Canvas {
    /// A white canvas showing the world rectangle `x_range × y_range` (a degenerate or
    /// non-finite range is replaced by one of width 1 around its start).
    pub fn new(width: u32, height: u32, x_range: (f64, f64), y_range: (f64, f64)) -> Canvas {
        let width = width.max(1);
        let height = height.max(1);
        let fix = |(lo, hi): (f64, f64)| {
            if lo.is_finite() && hi.is_finite() && hi > lo {
                (lo, hi)
            } else if lo.is_finite() {
                (lo - 0.5, lo + 0.5)
            } else {
                (-0.5, 0.5)
            }
        };
        let ((x0, x1), (y0, y1)) = (fix(x_range), fix(y_range));
        let margin = 6.0;
        let avail_w = (f64::from(width) - 2.0 * margin).max(1.0);
        let avail_h = (f64::from(height) - f64::from(CAPTION_BAND) - 2.0 * margin).max(1.0);
        let s = (avail_w / (x1 - x0)).min(avail_h / (y1 - y0));
        let centre_px = (0.5 * f64::from(width), f64::from(CAPTION_BAND) + margin + 0.5 * avail_h);
        let centre_world = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
        Canvas {
            width,
            height,
            pixels: vec![255; 3 * width as usize * height as usize],
            origin: (centre_px.0 - s * centre_world.0, centre_px.1 + s * centre_world.1),
            scale: (s, -s),
        }
    }

    /// A canvas holding the given RGB pixels (3 bytes a pixel, rows from the top), with world
    /// coordinates equal to pixel coordinates (y down); `None` if the length does not fit.
    pub fn from_rgb(width: u32, height: u32, pixels: Vec<u8>) -> Option<Canvas> {
        (width > 0 && height > 0 && pixels.len() == 3 * width as usize * height as usize).then_some(Canvas {
            width,
            height,
            pixels,
            origin: (0.0, 0.0),
            scale: (1.0, 1.0),
        })
    }

    pub fn width(&self) -> u32 {
        self.width
    }
    pub fn height(&self) -> u32 {
        self.height
    }
    /// The RGB bytes, 3 a pixel, rows from the top.
    pub fn pixels(&self) -> &[u8] {
        &self.pixels
    }

    /// The RGB bytes, row by row from the top, for software renderers (`crate::io::render`).
    pub fn pixels_mut(&mut self) -> &mut [u8] {
        &mut self.pixels
    }

    /// Pixel position of a world point.
    pub fn to_pixel(&self, (x, y): (f64, f64)) -> (f64, f64) {
        (self.origin.0 + self.scale.0 * x, self.origin.1 + self.scale.1 * y)
    }

    /// A line segment from `a` to `b` (world coordinates), `width_px` pixels wide.
    pub fn line(&mut self, a: (f64, f64), b: (f64, f64), colour: Rgb, width_px: u32) {
        let (pa, pb) = (self.to_pixel(a), self.to_pixel(b));
        // Cut to the picture (with some slack for the line width) before rounding to pixels.
        let slack = f64::from(width_px) + 2.0;
        let view = (-slack, f64::from(self.width) + slack, -slack, f64::from(self.height) + slack);
        if let Some(seg) = clip_segment(pa, pb, view) {
            let points = vec![round_pixel(seg.start), round_pixel(seg.end)];
            self.draw(&PathElement::new(points, colour.stroke_width(width_px.max(1))));
        }
    }

    /// A filled circle of `radius_px` pixels around `centre` (world coordinates).
    pub fn disc(&mut self, centre: (f64, f64), radius_px: u32, colour: Rgb) {
        let (px, py) = self.to_pixel(centre);
        let r = f64::from(radius_px);
        let on_picture = px.is_finite()
            && py.is_finite()
            && px >= -r
            && py >= -r
            && px <= f64::from(self.width) + r
            && py <= f64::from(self.height) + r;
        if on_picture {
            self.draw(&Circle::new(round_pixel((px, py)), radius_px, colour.filled()));
        }
    }

    /// Writes `text` into the caption band at the top left.
    pub fn caption(&mut self, text: &str) -> Result<()> {
        self.text((8, 5), text, CAPTION_SIZE)
    }

    /// Writes black `text` with its top-left corner at pixel `(x, y)`.
    pub fn text(&mut self, (x, y): (i32, i32), text: &str, size: u32) -> Result<()> {
        ensure_font().map_err(|reason| io_error(Path::new("<canvas>"), reason))?;
        let style = (FONT, size).into_font().color(&BLACK);
        let (w, h) = (self.width, self.height);
        let root = BitMapBackend::with_buffer(&mut self.pixels, (w, h)).into_drawing_area();
        root.draw(&Text::new(text.to_string(), (x, y), style))
            .map_err(|e| io_error(Path::new("<canvas>"), e.to_string()))
    }

    /// Draws one element given in pixel coordinates.
    fn draw<E>(&mut self, element: &E)
    where
        for<'b> &'b E: PointCollection<'b, (i32, i32)>,
        for<'a> E: Drawable<BitMapBackend<'a>>,
    {
        let (w, h) = (self.width, self.height);
        let root = BitMapBackend::with_buffer(&mut self.pixels, (w, h)).into_drawing_area();
        // Lines and circles on an in-memory bitmap cannot fail, so there is no error to report.
        let _ = root.draw(element);
    }

    /// Places panels next to each other, left to right, separated by a thin grey line; shorter
    /// panels are padded with white at the bottom. The new canvas's world coordinates are
    /// its pixel coordinates (y pointing down), e.g. for a further caption with [`Canvas::text`].
    pub fn side_by_side(panels: &[&Canvas]) -> Canvas {
        let gap = 2;
        let width = panels.iter().map(|p| p.width).sum::<u32>() + gap * panels.len().saturating_sub(1) as u32;
        let height = panels.iter().map(|p| p.height).max().unwrap_or(1);
        let mut out = Canvas {
            width: width.max(1),
            height,
            pixels: vec![255; 3 * width.max(1) as usize * height as usize],
            origin: (0.0, 0.0),
            scale: (1.0, 1.0),
        };
        let row_bytes = 3 * out.width as usize;
        let mut x0 = 0usize;
        for (k, panel) in panels.iter().enumerate() {
            if k > 0 {
                for y in 0..height as usize {
                    for x in x0..x0 + gap as usize {
                        out.pixels[y * row_bytes + 3 * x..][..3].copy_from_slice(&[160, 160, 160]);
                    }
                }
                x0 += gap as usize;
            }
            let panel_row = 3 * panel.width as usize;
            for y in 0..panel.height as usize {
                let dst = y * row_bytes + 3 * x0;
                out.pixels[dst..dst + panel_row].copy_from_slice(&panel.pixels[y * panel_row..][..panel_row]);
            }
            x0 += panel.width as usize;
        }
        out
    }

    /// Writes the picture as a PNG file (atomically).
    pub fn save_png(&self, path: &Path) -> Result<()> {
        write_png(path, (self.width, self.height), &self.pixels)
    }
}

fn round_pixel((x, y): (f64, f64)) -> (i32, i32) {
    (x.round() as i32, y.round() as i32)
}

/// Writes an animated GIF (looping forever) frame by frame; all frames have the same size.
///
/// The frames go to a temporary file that [`GifWriter::finish`] renames to the final path; if
/// the writer is dropped without `finish`, the temporary file is removed.
pub struct GifWriter {
    path: PathBuf,
    temp_path: PathBuf,
    size: (u32, u32),
    frames: usize,
    /// plotters' bitmap backend in GIF mode: every `present` appends the current image as a frame.
    backend: Option<BitMapBackend<'static>>,
}

impl GifWriter {
    /// Starts `path` with frames of `width × height` pixels, each shown `frame_delay_ms`
    /// milliseconds (GIF stores hundredths of a second, so this is rounded to 10 ms).
    pub fn new(path: &Path, width: u32, height: u32, frame_delay_ms: u32) -> Result<GifWriter> {
        if width == 0 || height == 0 || width > u32::from(u16::MAX) || height > u32::from(u16::MAX) {
            return Err(PbmError::InvalidSetting {
                what: "GIF frame size",
                requirement: "between 1 and 65535 pixels each way",
                value: format!("{width}x{height}"),
            });
        }
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            fs::create_dir_all(dir).map_err(|e| io_error(dir, e.to_string()))?;
        }
        let temp_path = temp_sibling(path);
        let backend = BitMapBackend::gif(temp_path.clone(), (width, height), frame_delay_ms)
            .map_err(|e| io_error(path, e.to_string()))?;
        Ok(GifWriter { path: path.to_path_buf(), temp_path, size: (width, height), frames: 0, backend: Some(backend) })
    }

    /// Appends the canvas as the next frame; it must have the size given to [`GifWriter::new`].
    pub fn add_frame(&mut self, canvas: &Canvas) -> Result<()> {
        let (w, h) = self.size;
        if (canvas.width, canvas.height) != (w, h) {
            return Err(PbmError::DimensionMismatch {
                what: "GIF frame (width x height in pixels)",
                expected: (w * h) as usize,
                got: (canvas.width * canvas.height) as usize,
            });
        }
        let Some(backend) = self.backend.as_mut() else {
            return Err(io_error(&self.path, "the GIF is already finished".to_string()));
        };
        backend
            .blit_bitmap((0, 0), (w, h), &canvas.pixels)
            .and_then(|()| backend.present())
            .map_err(|e| io_error(&self.path, e.to_string()))?;
        self.frames += 1;
        Ok(())
    }

    /// The number of frames added so far.
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// Completes the file and moves it to its final path.
    pub fn finish(mut self) -> Result<()> {
        if self.frames == 0 {
            return Err(PbmError::InvalidSetting {
                what: "GIF animation",
                requirement: "at least one frame",
                value: "0 frames".to_string(),
            });
        }
        // Dropping the backend drops the GIF encoder, which writes the trailer and closes the file.
        drop(self.backend.take());
        fs::rename(&self.temp_path, &self.path).map_err(|e| {
            let _ = fs::remove_file(&self.temp_path);
            io_error(&self.path, e.to_string())
        })
    }
}

impl Drop for GifWriter {
    fn drop(&mut self) {
        // Still holding the backend means `finish` was never reached: throw the partial file away.
        if self.backend.take().is_some() {
            let _ = fs::remove_file(&self.temp_path);
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Font and files
// ---------------------------------------------------------------------------------------------

/// Registers the embedded font with plotters, once per process.
fn ensure_font() -> std::result::Result<(), String> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| plotters::style::register_font(FONT, FontStyle::Normal, FONT_BYTES).is_ok());
    if ok {
        Ok(())
    } else {
        Err("the embedded font assets/fonts/DejaVuSans.ttf could not be loaded".to_string())
    }
}

fn io_error(path: &Path, reason: impl Into<String>) -> PbmError {
    PbmError::Io { path: path.display().to_string(), reason: reason.into() }
}

/// `reports/run.1` + `png` gives `reports/run.1.png` (unlike `Path::with_extension`, which
/// would replace the `.1`).
fn with_added_extension(path: &Path, extension: &str) -> PathBuf {
    let mut name = path.as_os_str().to_owned();
    name.push(".");
    name.push(extension);
    PathBuf::from(name)
}

/// A fresh temporary name next to `path`, keeping its extension (the PNG encoder picks the
/// format from it): `dir/.name.png.<pid>-<n>.tmp.png`.
fn temp_sibling(path: &Path) -> PathBuf {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let name = path.file_name().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let extension = path.extension().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "tmp".to_string());
    path.with_file_name(format!(".{name}.{}-{n}.tmp.{extension}", std::process::id()))
}

/// Runs `write` on a temporary file next to `path`, then renames it to `path`; on failure the
/// temporary file is removed and `path` is left as it was.
fn write_atomically(path: &Path, write: impl FnOnce(&Path) -> std::result::Result<(), String>) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        fs::create_dir_all(dir).map_err(|e| io_error(dir, e.to_string()))?;
    }
    let temp = temp_sibling(path);
    let result = write(&temp).and_then(|()| fs::rename(&temp, path).map_err(|e| e.to_string()));
    result.map_err(|reason| {
        let _ = fs::remove_file(&temp);
        io_error(path, reason)
    })
}

/// Encodes RGB pixels as a PNG file, atomically.
fn write_png(path: &Path, (w, h): (u32, u32), pixels: &[u8]) -> Result<()> {
    write_atomically(path, |temp| {
        let mut backend = BitMapBackend::new(temp, (w, h));
        backend.blit_bitmap((0, 0), (w, h), pixels).map_err(|e| e.to_string())?;
        backend.present().map_err(|e| e.to_string())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A fresh empty directory under the system temp dir.
    fn temp_dir(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("pbm-plot-test-{name}-{}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        fs::create_dir_all(&dir).unwrap();
        dir
    }

    /// Whether the SVG has a `<text>` element with exactly this content (plotters writes
    /// `<text …>\ncontent\n</text>`).
    fn svg_has_text(svg: &str, text: &str) -> bool {
        svg.contains(&format!(">\n{text}\n</text>"))
    }

    fn log_log_figure(title: &str) -> Figure {
        let hs: Vec<f64> = (0..6).map(|k| 1e-4 * 10f64.powf(0.5 * k as f64)).collect();
        let mut fig = Figure::new(title, "step h [s]", "max error [m]");
        fig.x_log = true;
        fig.y_log = true;
        fig.series.push(Series::line_and_points("explicit Euler", hs.iter().map(|&h| (h, 3.0 * h)).collect()));
        fig.series.push(Series::points("RK4", hs.iter().map(|&h| (h, 50.0 * h.powi(4))).collect()));
        fig.series.push(Series::dashed("slope 2", hs.iter().map(|&h| (h, h * h)).collect()));
        // Things that must be ignored, not crash: NaN, infinity, zero and negatives on log axes.
        fig.series.push(Series::line("", vec![(f64::NAN, 1.0), (1e-3, 0.0), (-1.0, 1.0), (1e-3, f64::INFINITY)]));
        fig
    }

    /// How many nearly black pixels the image (`width` wide) has in the given rows and columns.
    fn dark_pixels(pixels: &[u8], width: u32, rows: std::ops::Range<u32>, columns: std::ops::Range<u32>) -> usize {
        let mut count = 0;
        for y in rows {
            for x in columns.clone() {
                let i = 3 * (y * width + x) as usize;
                if pixels[i..i + 3].iter().all(|&c| c < 100) {
                    count += 1;
                }
            }
        }
        count
    }

    #[test]
    fn log_log_figure_writes_png_and_svg_with_text() {
        let dir = temp_dir("loglog");
        let base = dir.join("convergence");
        log_log_figure("Convergence test").save(&base).unwrap();

        let png = fs::read(dir.join("convergence.png")).unwrap();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
        let svg = fs::read_to_string(dir.join("convergence.svg")).unwrap();
        assert!(svg_has_text(&svg, "Convergence test"), "title missing from the SVG");
        assert!(svg_has_text(&svg, "step h [s]") && svg_has_text(&svg, "max error [m]"));
        for tick in ["1e-4", "1e-3", "1e-2"] {
            assert!(svg_has_text(&svg, tick), "tick label {tick} missing");
        }
        assert!(svg_has_text(&svg, "explicit Euler") && svg_has_text(&svg, "slope 2"), "legend missing");
        // Only the two final files: no temporary leftovers.
        let mut names: Vec<String> =
            fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
        names.sort();
        assert_eq!(names, ["convergence.png", "convergence.svg"]);
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn title_is_rendered_into_the_bitmap() {
        // Same figure with and without a title: only the titled one has ink in the title band.
        let render = |title: &str| {
            let fig = log_log_figure(title);
            let chart = fig.chart().unwrap();
            render_rgb(FIGURE_SIZE, |root| draw_chart(root, &chart)).unwrap()
        };
        // The title is centred above the plotting area, which starts about 60 pixels down.
        let (rows, columns) = (0..60, 300..724);
        let with_title = dark_pixels(&render("A title in the bitmap"), FIGURE_SIZE.0, rows.clone(), columns.clone());
        let without = dark_pixels(&render(""), FIGURE_SIZE.0, rows, columns);
        assert!(with_title > 200, "only {with_title} dark pixels in the title band");
        assert_eq!(without, 0);
    }

    #[test]
    fn log_ticks_are_decades_or_simple_multiples() {
        let (major, _) = log_ticks(-4.2, -0.9);
        let labels: Vec<String> = major.iter().map(|&p| log_label(p)).collect();
        assert_eq!(labels, ["1e-4", "1e-3", "1e-2", "1e-1"]);
        let (major, _) = log_ticks(2f64.log10() - 0.01, 1.31);
        let labels: Vec<String> = major.iter().map(|&p| log_label(p)).collect();
        assert_eq!(labels, ["2e0", "5e0", "1e1", "2e1"]);
        let (major, _) = log_ticks(-30.0, 30.0);
        assert!(major.len() <= 11);
    }

    #[test]
    fn linear_labels_and_automatic_ranges() {
        assert_eq!(linear_label(0.25, 0.05, 1.0), "0.25");
        assert_eq!(linear_label(2.0, 0.5, 3.0), "2.0");
        assert_eq!(linear_label(1.0e-17, 0.5, 3.0), "0");
        assert_eq!(linear_label(1.5e6, 5e5, 2e6), "1.5e6");
        let axis = Axis::new("x", None, false, [1.0, 3.0, f64::NAN].into_iter()).unwrap();
        assert!((axis.lo - 0.9).abs() < 1e-12 && (axis.hi - 3.1).abs() < 1e-12);
        let axis = Axis::new("y", None, true, [1e-3, 1e1, 0.0, -1.0].into_iter()).unwrap();
        assert!((axis.lo - (-3.2)).abs() < 1e-12 && (axis.hi - 1.2).abs() < 1e-12);
        assert!(Axis::new("y", Some((0.0, 1.0)), true, std::iter::empty()).is_err());
        assert!(Axis::new("y", Some((1.0, 1.0)), false, std::iter::empty()).is_err());
    }

    #[test]
    fn empty_and_extreme_figures_still_render() {
        let dir = temp_dir("empty");
        Figure::new("Nothing yet", "x [-]", "y [-]").save(&dir.join("empty")).unwrap();
        let mut fig = Figure::new("Blow-up", "t [s]", "x [m]");
        fig.series
            .push(Series::line("diverging", vec![(0.0, 1.0), (1.0, -f64::MAX), (2.0, f64::MAX), (3.0, f64::NAN)]));
        fig.save(&dir.join("blowup")).unwrap();
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn clipping_keeps_lines_inside_the_box() {
        let view = (0.0, 1.0, 0.0, 1.0);
        let seg = clip_segment((-1.0, 0.5), (0.5, 0.5), view).unwrap();
        assert_eq!((seg.start, seg.end, seg.start_cut, seg.end_cut), ((0.0, 0.5), (0.5, 0.5), true, false));
        assert!(clip_segment((2.0, 2.0), (3.0, 3.0), view).is_none());
        assert!(clip_segment((0.0, 0.0), (1e308, -1e308), view).is_some());
    }

    #[test]
    fn region_plot_and_gif_are_written() {
        let dir = temp_dir("region-gif");
        // The stability region of explicit Euler, |1 + z| <= 1, with two "measured" points.
        let measured = Series::points("measured", vec![(-1.0, 0.0), (-2.0, 0.0)]);
        save_region(
            &dir.join("region"),
            "Explicit Euler stability region",
            "Re(hλ)",
            "Im(hλ)",
            (-3.0, 1.0),
            (-2.0, 2.0),
            200,
            |x, y| (1.0 + x).hypot(y) <= 1.0,
            &[measured],
        )
        .unwrap();
        let svg = fs::read_to_string(dir.join("region.svg")).unwrap();
        assert!(svg_has_text(&svg, "Explicit Euler stability region") && svg_has_text(&svg, "Re(hλ)"));
        assert!(svg.matches("<rect").count() < 1000, "cells of a row should be merged");

        let gif_path = dir.join("film.gif");
        let mut gif = GifWriter::new(&gif_path, 162, 120, 100).unwrap();
        for k in 0..3 {
            let mut left = Canvas::new(80, 120, (-1.0, 1.0), (-1.0, 1.0));
            let angle = 0.5 * k as f64;
            let tip = (angle.sin(), -angle.cos());
            left.line((0.0, 0.0), tip, palette(6), 2);
            left.disc(tip, 5, palette(0));
            left.line((f64::NAN, 0.0), (1e300, 1e300), palette(1), 3); // ignored, not a hang
            left.caption(&format!("t = {k}")).unwrap();
            let mut right = left.clone();
            right.disc((0.0, 0.0), 3, palette(1));
            let frame = Canvas::side_by_side(&[&left, &right]);
            assert_eq!((frame.width(), frame.height()), (162, 120));
            gif.add_frame(&frame).unwrap();
        }
        assert_eq!(gif.frames(), 3);
        gif.finish().unwrap();
        let bytes = fs::read(&gif_path).unwrap();
        assert_eq!(&bytes[..6], b"GIF89a");
        assert_eq!(*bytes.last().unwrap(), 0x3b, "GIF trailer missing");
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn gif_frames_must_match_and_unfinished_gifs_leave_nothing() {
        let dir = temp_dir("gif-drop");
        let path = dir.join("never.gif");
        let mut gif = GifWriter::new(&path, 40, 30, 50).unwrap();
        assert!(gif.add_frame(&Canvas::new(41, 30, (0.0, 1.0), (0.0, 1.0))).is_err());
        gif.add_frame(&Canvas::new(40, 30, (0.0, 1.0), (0.0, 1.0))).unwrap();
        drop(gif);
        assert_eq!(fs::read_dir(&dir).unwrap().count(), 0);
        fs::remove_dir_all(&dir).unwrap();
    }

    /// Not a check: writes sample pictures for a person to look at, into `$PBM_PLOT_SAMPLES`
    /// (default: the system temp dir). Run with
    /// `cargo test --release --lib plot::tests::render_samples -- --ignored`.
    #[test]
    #[ignore]
    fn render_samples() {
        let dir = std::env::var_os("PBM_PLOT_SAMPLES").map(PathBuf::from).unwrap_or_else(std::env::temp_dir);
        log_log_figure("Convergence: error against step size").save(&dir.join("plot-sample")).unwrap();

        let mut lin = Figure::new("Energy of a damped spring", "time t [s]", "total energy E [J]");
        let ts: Vec<f64> = (0..=400).map(|i| i as f64 * 0.025).collect();
        lin.series
            .push(Series::line("symplectic Euler", ts.iter().map(|&t| (t, 0.5 + 0.02 * (7.0 * t).sin())).collect()));
        lin.series.push(Series::dashed("exact", ts.iter().map(|&t| (t, 0.5 * (-0.05 * t).exp())).collect()));
        lin.series.push(Series::points(
            "implicit Euler",
            ts.iter().step_by(20).map(|&t| (t, 0.5 * (-0.12 * t).exp())).collect(),
        ));
        lin.save(&dir.join("plot-sample-linear")).unwrap();

        let measured = Series::points("measured stable", vec![(-0.5, 0.5), (-1.5, 0.2), (-1.0, -0.8)]);
        let plot = RegionPlot {
            title: "Stability region of explicit Euler".to_string(),
            x_label: "Re(hλ)".to_string(),
            y_label: "Im(hλ)".to_string(),
            x_range: (-3.0, 1.0),
            y_range: (-1.5, 1.5),
            resolution: 300,
            region_label: "|1 + hλ| ≤ 1".to_string(),
            overlays: vec![measured],
            legend: LegendPosition::Auto,
        };
        plot.save(&dir.join("plot-sample-region"), |x, y| (1.0 + x).hypot(y) <= 1.0).unwrap();

        let mut gif = GifWriter::new(&dir.join("plot-sample.gif"), 642, 320, 80).unwrap();
        for k in 0..20 {
            let angle = 0.3 * k as f64;
            let mut panels = Vec::new();
            for (name, phase) in [("explicit", 1.0), ("implicit", 0.8)] {
                let mut c = Canvas::new(320, 320, (-1.2, 1.2), (-1.2, 1.2));
                let tip = ((phase * angle).sin(), -(phase * angle).cos());
                c.line((-1.0, 0.0), (1.0, 0.0), palette(8), 1);
                c.line((0.0, 0.0), tip, palette(6), 3);
                c.disc(tip, 10, palette(0));
                c.caption(&format!("{name}: t = {:.2} s", 0.05 * k as f64)).unwrap();
                panels.push(c);
            }
            let frame = Canvas::side_by_side(&[&panels[0], &panels[1]]);
            if k == 5 {
                frame.save_png(&dir.join("plot-sample-frame.png")).unwrap();
            }
            gif.add_frame(&frame).unwrap();
        }
        gif.finish().unwrap();
    }
}
