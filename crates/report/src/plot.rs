//! Paper-style figures written as PNG and SVG.
//!
//! Conventions shared by every figure:
//! * white background, 1200×700 px by default, DejaVu Sans (embedded);
//! * non-finite points (NaN, ±inf) are skipped and break the line there;
//! * empty, constant and single-point data get a padded range instead of panicking;
//! * long series are decimated for drawing with [`decimate_min_max`] (peaks kept).

use std::collections::HashSet;
use std::fs;
use std::path::{Path, PathBuf};

use plotters::chart::{ChartContext, SeriesLabelPosition};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::error::{ReportError, Result};
use crate::font::{ensure_fonts, FAMILY};

const DEFAULT_SIZE: (u32, u32) = (1200, 700);
const TITLE_PX: u32 = 26;
const DESC_PX: u32 = 20;
const TICK_PX: u32 = 16;
const LEGEND_PX: u32 = 16;
const REF_PX: u32 = 15;
const MARGIN: u32 = 16;
const X_AREA: u32 = 64;
const N_X_TICKS: usize = 10;
const N_Y_TICKS: usize = 8;

/// An sRGB colour.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Rgb(pub u8, pub u8, pub u8);

impl Rgb {
    fn c(self) -> RGBColor {
        RGBColor(self.0, self.1, self.2)
    }
}

/// Default series colours, in order (the "Tableau 10" palette).
pub const PALETTE: [Rgb; 10] = [
    Rgb(31, 119, 180),
    Rgb(255, 127, 14),
    Rgb(44, 160, 44),
    Rgb(214, 39, 40),
    Rgb(148, 103, 189),
    Rgb(140, 86, 75),
    Rgb(227, 119, 194),
    Rgb(127, 127, 127),
    Rgb(188, 189, 34),
    Rgb(23, 190, 207),
];

const REF_GREY: Rgb = Rgb(80, 80, 80);
const GRID: RGBColor = RGBColor(222, 222, 222);

/// Where the legend goes. `Auto` picks the corner covering the fewest data points.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Legend {
    /// The corner with the least data under it (ties: upper right first).
    #[default]
    Auto,
    /// Upper left corner.
    UpperLeft,
    /// Upper right corner.
    UpperRight,
    /// Lower left corner.
    LowerLeft,
    /// Lower right corner.
    LowerRight,
    /// No legend.
    Hidden,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Mark {
    Line,
    Markers,
}

/// The shape of the markers of a [`Series::markers`] series.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum MarkerShape {
    /// A filled circle (the default).
    #[default]
    Circle,
    /// A filled upward triangle.
    Triangle,
    /// A filled square.
    Square,
    /// A diagonal cross.
    Cross,
}

/// One data series: a label, x and y values, and how to draw them.
///
/// `xs` and `ys` must have the same length (checked when the figure is written).
#[derive(Clone, Debug, PartialEq)]
pub struct Series {
    label: String,
    xs: Vec<f64>,
    ys: Vec<f64>,
    color: Option<Rgb>,
    dashed: bool,
    mark: Mark,
    width: Option<u32>,
    shape: MarkerShape,
}

impl Series {
    /// A solid line through the points, in order.
    pub fn line(
        label: impl Into<String>,
        xs: impl Into<Vec<f64>>,
        ys: impl Into<Vec<f64>>,
    ) -> Self {
        Series {
            label: label.into(),
            xs: xs.into(),
            ys: ys.into(),
            color: None,
            dashed: false,
            mark: Mark::Line,
            width: None,
            shape: MarkerShape::Circle,
        }
    }

    /// Unconnected filled circles (scatter plot).
    pub fn markers(
        label: impl Into<String>,
        xs: impl Into<Vec<f64>>,
        ys: impl Into<Vec<f64>>,
    ) -> Self {
        Series {
            mark: Mark::Markers,
            ..Series::line(label, xs, ys)
        }
    }

    /// Uses this colour instead of the next palette colour.
    pub fn color(mut self, color: Rgb) -> Self {
        self.color = Some(color);
        self
    }

    /// Draws the line dashed (no effect on markers).
    pub fn dashed(mut self) -> Self {
        self.dashed = true;
        self
    }

    /// Line width in pixels (default 2, or 1 for noisy data), e.g. 3 for the main
    /// result among baselines. No effect on markers.
    pub fn width(mut self, px: u32) -> Self {
        self.width = Some(px.clamp(1, 8));
        self
    }

    /// Marker shape (default [`MarkerShape::Circle`]; no effect on lines).
    pub fn shape(mut self, shape: MarkerShape) -> Self {
        self.shape = shape;
        self
    }

    fn check(&self) -> Result<()> {
        if self.xs.len() != self.ys.len() {
            return Err(ReportError::InvalidPlot(format!(
                "series `{}` has {} x values but {} y values",
                self.label,
                self.xs.len(),
                self.ys.len()
            )));
        }
        Ok(())
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum RefKind {
    Left,
    Right,
    Vertical,
}

/// A dashed reference line with a text label, e.g. a "cutoff 13.2 V" voltage.
#[derive(Clone, Debug, PartialEq)]
pub struct RefLine {
    value: f64,
    label: String,
    kind: RefKind,
    color: Option<Rgb>,
}

impl RefLine {
    /// A horizontal line at `y = value` on the left axis.
    pub fn horizontal(value: f64, label: impl Into<String>) -> Self {
        RefLine {
            value,
            label: label.into(),
            kind: RefKind::Left,
            color: None,
        }
    }

    /// A vertical line at `x = value`.
    pub fn vertical(value: f64, label: impl Into<String>) -> Self {
        RefLine {
            kind: RefKind::Vertical,
            ..RefLine::horizontal(value, label)
        }
    }

    /// Measures a horizontal line on the right axis (dual-axis time series only;
    /// ignored, with the line on the left axis, if there is no right axis).
    pub fn on_right_axis(mut self) -> Self {
        if self.kind == RefKind::Left {
            self.kind = RefKind::Right;
        }
        self
    }

    /// Line and label colour (default dark grey).
    pub fn color(mut self, color: Rgb) -> Self {
        self.color = Some(color);
        self
    }
}

/// A shaded interval of x spanning the whole plot height, e.g. where a limit is
/// violated. Bands with the same label share one legend entry.
#[derive(Clone, Debug, PartialEq)]
pub struct Band {
    lo: f64,
    hi: f64,
    label: String,
    color: Option<Rgb>,
}

impl Band {
    /// The interval `lo ≤ x ≤ hi` (the ends may come in either order).
    pub fn x(lo: f64, hi: f64, label: impl Into<String>) -> Self {
        Band {
            lo: lo.min(hi),
            hi: lo.max(hi),
            label: label.into(),
            color: None,
        }
    }

    /// Fill colour (drawn translucent; default red).
    pub fn color(mut self, color: Rgb) -> Self {
        self.color = Some(color);
        self
    }
}

const BAND_RED: Rgb = Rgb(214, 39, 40);

/// The two files written for one figure.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PlotFiles {
    /// `<dir>/<stem>.png`.
    pub png: PathBuf,
    /// `<dir>/<stem>.svg`.
    pub svg: PathBuf,
}

// ---------------------------------------------------------------------------
// Numeric helpers.

/// Reduces a polyline to what is visible at `buckets` pixel columns, keeping peaks.
///
/// Consecutive points falling into the same column of `x_range` (split into
/// `buckets` equal columns) are replaced by the first, minimum-y, maximum-y and
/// last point of that run, in their original order (the "M4" scheme). The global
/// minimum and maximum of `ys` are therefore always kept, and the drawn line is
/// pixel-identical. Works for non-monotonic `xs` too (runs are consecutive).
/// Points with a non-finite coordinate are dropped; extra values of the longer
/// input are ignored.
pub fn decimate_min_max(
    xs: &[f64],
    ys: &[f64],
    x_range: (f64, f64),
    buckets: usize,
) -> Vec<(f64, f64)> {
    let n = xs.len().min(ys.len());
    let (lo, hi) = x_range;
    let span = hi - lo;
    let scale = if span > 0.0 && span.is_finite() && buckets > 0 {
        buckets as f64 / span
    } else {
        0.0
    };
    let col = |x: f64| ((x - lo) * scale).floor() as i64;
    let ok = |i: usize| xs[i].is_finite() && ys[i].is_finite();
    let mut out = Vec::new();
    let mut i = 0;
    while i < n {
        if !ok(i) {
            i += 1;
            continue;
        }
        let c = col(xs[i]);
        let (first, mut imin, mut imax, mut last) = (i, i, i, i);
        let mut j = i + 1;
        while j < n {
            if ok(j) {
                if col(xs[j]) != c {
                    break;
                }
                if ys[j] < ys[imin] {
                    imin = j;
                }
                if ys[j] > ys[imax] {
                    imax = j;
                }
                last = j;
            }
            j += 1;
        }
        let mut idx = [first, imin, imax, last];
        idx.sort_unstable();
        let mut prev = usize::MAX;
        for k in idx {
            if k != prev {
                out.push((xs[k], ys[k]));
                prev = k;
            }
        }
        i = j;
    }
    out
}

/// One histogram bin `[lo, hi)` (the last bin includes `hi`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bin {
    /// Lower edge.
    pub lo: f64,
    /// Upper edge.
    pub hi: f64,
    /// Number of values in the bin.
    pub count: u64,
}

/// Splits the finite `values` into `bins` equal-width bins spanning their range.
///
/// Returns no bins for no finite values; constant data get one bin centred on
/// the value. `bins == 0` is treated as 1.
pub fn histogram_bins(values: &[f64], bins: usize) -> Vec<Bin> {
    let Some((lo, hi)) = extent(values.iter().copied()) else {
        return Vec::new();
    };
    if hi <= lo {
        let d = pad_of_constant(lo) / 2.0;
        return vec![Bin {
            lo: lo - d,
            hi: hi + d,
            count: values.iter().filter(|v| v.is_finite()).count() as u64,
        }];
    }
    let bins = bins.max(1);
    let width = (hi - lo) / bins as f64;
    let mut counts = vec![0u64; bins];
    for &v in values.iter().filter(|v| v.is_finite()) {
        let k = (((v - lo) / width).floor() as usize).min(bins - 1);
        counts[k] += 1;
    }
    counts
        .into_iter()
        .enumerate()
        .map(|(k, count)| Bin {
            lo: lo + width * k as f64,
            hi: if k + 1 == bins {
                hi
            } else {
                lo + width * (k + 1) as f64
            },
            count,
        })
        .collect()
}

/// The empirical CDF of the finite `values`: sorted values and `P(X <= x) = (i+1)/n`.
pub fn empirical_cdf(values: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let mut xs: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
    xs.sort_by(f64::total_cmp);
    let n = xs.len() as f64;
    let ps = (1..=xs.len()).map(|i| i as f64 / n).collect();
    (xs, ps)
}

fn extent(it: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    it.filter(|v| v.is_finite()).fold(None, |acc, v| match acc {
        None => Some((v, v)),
        Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
    })
}

fn merge(a: Option<(f64, f64)>, b: Option<(f64, f64)>) -> Option<(f64, f64)> {
    match (a, b) {
        (Some(a), Some(b)) => Some((a.0.min(b.0), a.1.max(b.1))),
        (a, None) => a,
        (None, b) => b,
    }
}

fn pad_of_constant(v: f64) -> f64 {
    if v == 0.0 {
        1.0
    } else {
        v.abs() * 0.1
    }
}

/// A drawable range: padded by `frac` of the span, never empty or degenerate.
fn padded(ext: Option<(f64, f64)>, frac: f64) -> (f64, f64) {
    match ext {
        None => (0.0, 1.0),
        Some((lo, hi)) => {
            let span = hi - lo;
            if !(span.is_finite()) {
                (f64::MIN / 4.0, f64::MAX / 4.0)
            } else if span <= 1e-12 * lo.abs().max(hi.abs()) || span == 0.0 {
                let d = pad_of_constant(lo) / 2.0;
                (lo - d, hi + d)
            } else {
                (lo - span * frac, hi + span * frac)
            }
        }
    }
}

fn check_range(r: Option<(f64, f64)>, what: &str) -> Result<()> {
    if let Some((lo, hi)) = r {
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err(ReportError::InvalidPlot(format!(
                "{what} range ({lo}, {hi}) must be finite with min < max"
            )));
        }
    }
    Ok(())
}

/// Tick-label formatting: as many decimals as the tick step needs.
struct TickFmt {
    decimals: usize,
    step: f64,
    sci: bool,
}

impl TickFmt {
    fn new((lo, hi): (f64, f64), max_ticks: usize) -> Self {
        let span = hi - lo;
        let mut step = 10f64.powf(span.log10().ceil() + 1.0);
        // Mirror plotters: the smallest 1-2-5 step giving at most `max_ticks` ticks.
        let mut best = step;
        for _ in 0..60 {
            let count = (hi / step).floor() - (lo / step).ceil() + 1.0;
            if count > max_ticks as f64 || !step.is_finite() || step <= 0.0 {
                break;
            }
            best = step;
            let mant = step / 10f64.powf(step.log10().floor());
            step = if (mant - 2.0).abs() < 0.5 {
                step / 2.0
            } else if (mant - 5.0).abs() < 0.5 {
                step * 0.4
            } else {
                step / 2.0
            };
        }
        let mag = lo.abs().max(hi.abs());
        let sci = mag >= 1e6 || (mag > 0.0 && mag < 1e-3);
        let decimals = if best >= 1.0 || !best.is_finite() {
            0
        } else {
            (-best.log10() - 1e-9).ceil().max(0.0) as usize
        };
        TickFmt {
            decimals,
            step: best,
            sci,
        }
    }

    fn format(&self, v: f64) -> String {
        if self.sci {
            let mag = v.abs().max(f64::MIN_POSITIVE);
            let d = ((mag.log10().floor() - self.step.log10().floor()).max(0.0) as usize).min(4);
            return format!("{v:.d$e}");
        }
        let mut d = self.decimals;
        for _ in 0..3 {
            let s = format!("{v:.d$}");
            match s.parse::<f64>() {
                Ok(p) if (p - v).abs() <= self.step.abs() * 1e-6 => break,
                _ => d += 1,
            }
        }
        let s = format!("{v:.d$}");
        if s.starts_with('-') && s[1..].chars().all(|c| c == '0' || c == '.') {
            s[1..].to_string()
        } else {
            s
        }
    }
}

fn text_width(text: &str, px: u32) -> u32 {
    (FAMILY, px)
        .into_font()
        .box_size(text)
        .map(|(w, _)| w)
        .unwrap_or(text.chars().count() as u32 * px * 6 / 10)
}

/// Widest tick label of the (approximate) ticks of `range`.
fn tick_label_width(range: (f64, f64), fmt: &TickFmt) -> u32 {
    let (lo, hi) = range;
    let mut w = 0;
    let step = fmt.step;
    if step > 0.0 && step.is_finite() {
        let mut k = (lo / step).ceil();
        let end = (hi / step).floor();
        let mut guard = 0;
        while k <= end && guard < 64 {
            w = w.max(text_width(&fmt.format(k * step), TICK_PX));
            k += 1.0;
            guard += 1;
        }
    }
    w.max(text_width(&fmt.format(lo), TICK_PX))
        .max(text_width(&fmt.format(hi), TICK_PX))
}

fn y_area_for(range: (f64, f64), fmt: &TickFmt) -> u32 {
    tick_label_width(range, fmt) + DESC_PX + 18
}

/// The title's font size: [`TITLE_PX`], smaller (down to 14 px) if the title would
/// be wider than the figure.
fn title_px(title: &str, width: u32) -> u32 {
    let room = width.saturating_sub(2 * MARGIN);
    let mut px = TITLE_PX;
    while px > 14 && text_width(title, px) > room {
        px -= 1;
    }
    px
}

trait Ds<T> {
    fn ds(self) -> std::result::Result<T, String>;
}

impl<T, E: std::fmt::Display> Ds<T> for std::result::Result<T, E> {
    fn ds(self) -> std::result::Result<T, String> {
        self.map_err(|e| e.to_string())
    }
}

type DResult = std::result::Result<(), String>;
type Range = Option<(f64, f64)>;

trait Render {
    fn size(&self) -> (u32, u32);
    fn render<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DResult;
}

fn write_both<R: Render>(fig: &R, dir: &Path, stem: &str) -> Result<PlotFiles> {
    if stem.is_empty() || stem.contains(['/', '\\']) {
        return Err(ReportError::InvalidPlot(format!(
            "file stem `{stem}` must be a non-empty file name without path separators"
        )));
    }
    ensure_fonts()?;
    fs::create_dir_all(dir).map_err(|e| ReportError::io("creating folder", dir, e))?;
    let png = dir.join(format!("{stem}.png"));
    let svg = dir.join(format!("{stem}.svg"));
    let (w, h) = fig.size();
    if w < 200 || h < 150 {
        return Err(ReportError::InvalidPlot(format!(
            "figure size {w}x{h} is too small (minimum 200x150)"
        )));
    }
    let draw_err = |path: &Path| {
        let path = path.to_path_buf();
        move |message: String| ReportError::Draw { path, message }
    };
    {
        let root = BitMapBackend::new(&png, (w, h)).into_drawing_area();
        fig.render(&root).map_err(draw_err(&png))?;
        root.present().ds().map_err(draw_err(&png))?;
    }
    {
        let root = SVGBackend::new(&svg, (w, h)).into_drawing_area();
        fig.render(&root).map_err(draw_err(&svg))?;
        root.present().ds().map_err(draw_err(&svg))?;
    }
    Ok(PlotFiles { png, svg })
}

// ---------------------------------------------------------------------------
// The shared x–y renderer.

type Chart2d<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

struct Layer {
    label: String,
    color: RGBColor,
    dashed: bool,
    mark: Mark,
    shape: MarkerShape,
    width: u32,
    runs: Vec<Vec<(f64, f64)>>,
}

impl Layer {
    /// A layer that only reserves a legend entry (for sizing and placing the legend).
    fn legend_only(label: &str) -> Self {
        Layer {
            label: label.to_string(),
            color: BLACK,
            dashed: false,
            mark: Mark::Markers,
            shape: MarkerShape::Circle,
            width: 1,
            runs: Vec::new(),
        }
    }
}

/// One histogram sample's bars, drawn side by side with the other groups' in each bin.
struct BarGroup {
    label: String,
    color: Rgb,
    bins: Vec<Bin>,
}

struct XySpec<'a> {
    title: &'a str,
    x_label: &'a str,
    y_label: &'a str,
    left: &'a [Series],
    right: Option<(&'a str, &'a [Series])>,
    refs: &'a [RefLine],
    bands: &'a [Band],
    note: Option<&'a str>,
    bars: &'a [BarGroup],
    diagonal: bool,
    legend: Legend,
    x: (f64, f64),
    y: (f64, f64),
    y2: (f64, f64),
    size: (u32, u32),
}

#[allow(clippy::too_many_arguments)]
fn xy_ranges(
    left: &[Series],
    right: &[Series],
    refs: &[RefLine],
    bars: &[Bin],
    diagonal: bool,
    x_pad: f64,
    fixed: (Range, Range, Range),
    has_right: bool,
) -> ((f64, f64), (f64, f64), (f64, f64)) {
    let xs = |ss: &[Series]| {
        ss.iter()
            .fold(None, |a, s| merge(a, extent(s.xs.iter().copied())))
    };
    let ys = |ss: &[Series]| {
        ss.iter()
            .fold(None, |a, s| merge(a, extent(s.ys.iter().copied())))
    };
    let refs_of = |k: RefKind| extent(refs.iter().filter(|r| r.kind == k).map(|r| r.value));
    let mut ex = merge(merge(xs(left), xs(right)), refs_of(RefKind::Vertical));
    let mut ey = merge(ys(left), refs_of(RefKind::Left));
    let ey2 = merge(ys(right), refs_of(RefKind::Right));
    if !has_right {
        ey = merge(ey, refs_of(RefKind::Right));
    }
    if !bars.is_empty() {
        ex = merge(ex, extent(bars.iter().flat_map(|b| [b.lo, b.hi])));
        let top = bars.iter().map(|b| b.count).max().unwrap_or(0) as f64;
        ey = merge(ey, Some((0.0, top.max(1.0))));
    }
    if diagonal {
        let u = merge(ex, ey);
        ex = u;
        ey = u;
    }
    let pad_y = |e: Option<(f64, f64)>| padded(e, 0.05);
    let mut x = fixed.0.unwrap_or_else(|| padded(ex, x_pad));
    let mut y = fixed.1.unwrap_or_else(|| {
        if bars.is_empty() {
            pad_y(ey)
        } else {
            let (lo, hi) = pad_y(ey);
            (lo.max(0.0), hi)
        }
    });
    if diagonal && fixed.0.is_none() && fixed.1.is_none() {
        x = padded(ex, 0.04);
        y = x;
    }
    let y2 = fixed.2.unwrap_or_else(|| pad_y(ey2));
    (x, y, y2)
}

fn split_finite(xs: &[f64], ys: &[f64]) -> Vec<(usize, usize)> {
    let mut runs = Vec::new();
    let mut start = None;
    for i in 0..xs.len().min(ys.len()) {
        let ok = xs[i].is_finite() && ys[i].is_finite();
        match (ok, start) {
            (true, None) => start = Some(i),
            (false, Some(s)) => {
                runs.push((s, i));
                start = None;
            }
            _ => {}
        }
    }
    if let Some(s) = start {
        runs.push((s, xs.len().min(ys.len())));
    }
    runs
}

/// Clips a polyline to the box `x × y`, splitting it where it leaves the box.
fn clip_polyline(run: &[(f64, f64)], x: (f64, f64), y: (f64, f64)) -> Vec<Vec<(f64, f64)>> {
    let inside = |p: &(f64, f64)| p.0 >= x.0 && p.0 <= x.1 && p.1 >= y.0 && p.1 <= y.1;
    if run.iter().all(inside) {
        return vec![run.to_vec()];
    }
    let mut out: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut cur: Vec<(f64, f64)> = Vec::new();
    if run.len() == 1 {
        return if inside(&run[0]) {
            vec![run.to_vec()]
        } else {
            vec![]
        };
    }
    for w in run.windows(2) {
        let (p, q) = (w[0], w[1]);
        // Liang–Barsky.
        let (dx, dy) = (q.0 - p.0, q.1 - p.1);
        let mut t0: f64 = 0.0;
        let mut t1: f64 = 1.0;
        let mut visible = true;
        for (pk, qk) in [
            (-dx, p.0 - x.0),
            (dx, x.1 - p.0),
            (-dy, p.1 - y.0),
            (dy, y.1 - p.1),
        ] {
            if pk == 0.0 {
                if qk < 0.0 {
                    visible = false;
                    break;
                }
            } else {
                let r = qk / pk;
                if pk < 0.0 {
                    t0 = t0.max(r);
                } else {
                    t1 = t1.min(r);
                }
            }
        }
        if !visible || t0 > t1 {
            if cur.len() >= 2 {
                out.push(std::mem::take(&mut cur));
            }
            cur.clear();
            continue;
        }
        let a = (p.0 + t0 * dx, p.1 + t0 * dy);
        let b = (p.0 + t1 * dx, p.1 + t1 * dy);
        if t0 > 0.0 || cur.is_empty() {
            if cur.len() >= 2 {
                out.push(std::mem::take(&mut cur));
            }
            cur.clear();
            cur.push(a);
        }
        cur.push(b);
        if t1 < 1.0 {
            out.push(std::mem::take(&mut cur));
        }
    }
    if cur.len() >= 2 {
        out.push(cur);
    }
    out
}

/// Splits a polyline at turns sharper than 90° (in pixel space): plotters'
/// wide-line rasteriser draws long spikes at near-reversals.
fn split_sharp(run: Vec<(f64, f64)>, sx: f64, sy: f64) -> Vec<Vec<(f64, f64)>> {
    if run.len() < 3 {
        return vec![run];
    }
    let mut out = Vec::new();
    let mut cur = vec![run[0]];
    for i in 1..run.len() {
        cur.push(run[i]);
        if i + 1 < run.len() {
            let a = (
                (run[i].0 - run[i - 1].0) * sx,
                (run[i].1 - run[i - 1].1) * sy,
            );
            let b = (
                (run[i + 1].0 - run[i].0) * sx,
                (run[i + 1].1 - run[i].1) * sy,
            );
            if a.0 * b.0 + a.1 * b.1 < 0.0 {
                out.push(std::mem::replace(&mut cur, vec![run[i]]));
            }
        }
    }
    if cur.len() >= 2 {
        out.push(cur);
    }
    out
}

fn dedupe_pixels(
    pts: impl Iterator<Item = (f64, f64)>,
    x: (f64, f64),
    y: (f64, f64),
    (pw, ph): (u32, u32),
) -> Vec<(f64, f64)> {
    let sx = pw as f64 / (x.1 - x.0);
    let sy = ph as f64 / (y.1 - y.0);
    let mut seen = HashSet::new();
    pts.filter(|(a, b)| {
        let key = (
            ((a - x.0) * sx).floor() as i64,
            ((b - y.0) * sy).floor() as i64,
        );
        seen.insert(key)
    })
    .collect()
}

fn legend_position(
    legend: Legend,
    layers: &[Layer],
    x: (f64, f64),
    y: (f64, f64),
    (pw, ph): (u32, u32),
) -> Option<SeriesLabelPosition> {
    let labelled: Vec<&Layer> = layers.iter().filter(|l| !l.label.is_empty()).collect();
    if labelled.is_empty() {
        return None;
    }
    let pos = match legend {
        Legend::Hidden => return None,
        Legend::UpperLeft => SeriesLabelPosition::UpperLeft,
        Legend::UpperRight => SeriesLabelPosition::UpperRight,
        Legend::LowerLeft => SeriesLabelPosition::LowerLeft,
        Legend::LowerRight => SeriesLabelPosition::LowerRight,
        Legend::Auto => {
            let bw = labelled
                .iter()
                .map(|l| text_width(&l.label, LEGEND_PX))
                .max()
                .unwrap_or(0) as f64
                + 70.0;
            let bh = labelled.len() as f64 * 24.0 + 30.0;
            let fw = (bw / pw.max(1) as f64).min(1.0);
            let fh = (bh / ph.max(1) as f64).min(1.0);
            // Corners first, then edge middles; ties keep this order.
            // (position, horizontal 0/1/2 = left/middle/right, vertical 0/1/2 = bottom/middle/top)
            let corners = [
                (SeriesLabelPosition::UpperRight, 2, 2),
                (SeriesLabelPosition::UpperLeft, 0, 2),
                (SeriesLabelPosition::LowerRight, 2, 0),
                (SeriesLabelPosition::LowerLeft, 0, 0),
                (SeriesLabelPosition::UpperMiddle, 1, 2),
                (SeriesLabelPosition::LowerMiddle, 1, 0),
                (SeriesLabelPosition::MiddleRight, 2, 1),
                (SeriesLabelPosition::MiddleLeft, 0, 1),
            ];
            let within = |t: f64, where_: u8, f: f64| match where_ {
                0 => t <= f,
                1 => (t - 0.5).abs() <= f / 2.0,
                _ => t >= 1.0 - f,
            };
            let mut best = (usize::MAX, SeriesLabelPosition::UpperRight);
            for (p, hx, vy) in corners {
                let mut n = 0;
                let mut hit = |a: f64, b: f64| {
                    let u = (a - x.0) / (x.1 - x.0);
                    let v = (b - y.0) / (y.1 - y.0);
                    if within(u, hx, fw)
                        && within(v, vy, fh)
                        && (0.0..=1.0).contains(&u)
                        && (0.0..=1.0).contains(&v)
                    {
                        n += 1;
                    }
                };
                for l in layers {
                    for run in &l.runs {
                        for (k, &(a, b)) in run.iter().enumerate() {
                            hit(a, b);
                            // Long segments count along their length (every ~8 px).
                            if l.mark == Mark::Line && k + 1 < run.len() {
                                let (c, d) = run[k + 1];
                                let len = ((c - a) / (x.1 - x.0) * pw as f64)
                                    .hypot((d - b) / (y.1 - y.0) * ph as f64);
                                let steps = ((len / 8.0) as usize).min(1000);
                                for j in 1..steps {
                                    let t = j as f64 / steps as f64;
                                    hit(a + (c - a) * t, b + (d - b) * t);
                                }
                            }
                        }
                    }
                }
                if n < best.0 {
                    best = (n, p);
                }
            }
            best.1
        }
    };
    Some(pos)
}

fn draw_layers<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart2d<'a, DB>,
    layers: &[Layer],
) -> DResult {
    for layer in layers {
        let style = layer.color.stroke_width(layer.width);
        let mut labelled = false;
        let runs: Vec<&Vec<(f64, f64)>> = layer.runs.iter().collect();
        let empty: Vec<(f64, f64)> = Vec::new();
        let runs = if runs.is_empty() { vec![&empty] } else { runs };
        for run in runs {
            let c = layer.color;
            let anno = match (layer.mark, layer.dashed) {
                (Mark::Markers, _) => match layer.shape {
                    MarkerShape::Circle => chart
                        .draw_series(run.iter().map(|&p| Circle::new(p, 3, c.filled())))
                        .ds()?,
                    MarkerShape::Triangle => chart
                        .draw_series(run.iter().map(|&p| TriangleMarker::new(p, 5, c.filled())))
                        .ds()?,
                    MarkerShape::Square => chart
                        .draw_series(run.iter().map(|&p| {
                            EmptyElement::at(p) + Rectangle::new([(-3, -3), (3, 3)], c.filled())
                        }))
                        .ds()?,
                    MarkerShape::Cross => chart
                        .draw_series(run.iter().map(|&p| Cross::new(p, 4, c.stroke_width(2))))
                        .ds()?,
                },
                (Mark::Line, true) => chart
                    .draw_series(DashedLineSeries::new(run.iter().copied(), 9, 6, style))
                    .ds()?,
                (Mark::Line, false) => chart
                    .draw_series(LineSeries::new(run.iter().copied(), style))
                    .ds()?,
            };
            if !labelled && !layer.label.is_empty() {
                labelled = true;
                anno.label(layer.label.clone());
                let shape = layer.shape;
                match (layer.mark, layer.dashed) {
                    (Mark::Markers, _) => match shape {
                        MarkerShape::Circle => {
                            anno.legend(move |(x, y)| Circle::new((x + 12, y), 4, c.filled()));
                        }
                        MarkerShape::Triangle => {
                            anno.legend(move |(x, y)| {
                                TriangleMarker::new((x + 12, y), 6, c.filled())
                            });
                        }
                        MarkerShape::Square => {
                            anno.legend(move |(x, y)| {
                                Rectangle::new([(x + 8, y - 4), (x + 16, y + 4)], c.filled())
                            });
                        }
                        MarkerShape::Cross => {
                            anno.legend(move |(x, y)| {
                                Cross::new((x + 12, y), 5, c.stroke_width(2))
                            });
                        }
                    },
                    (Mark::Line, true) => {
                        anno.legend(move |(x, y)| {
                            EmptyElement::at((x, y))
                                + PathElement::new(vec![(0, 0), (8, 0)], c.stroke_width(2))
                                + PathElement::new(vec![(14, 0), (24, 0)], c.stroke_width(2))
                        });
                    }
                    (Mark::Line, false) => {
                        anno.legend(move |(x, y)| {
                            PathElement::new(vec![(x, y), (x + 24, y)], c.stroke_width(2))
                        });
                    }
                }
            }
        }
    }
    Ok(())
}

struct RefDraw {
    horizontal: bool,
    value: f64,
    label: String,
    color: RGBColor,
}

fn draw_refs<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart2d<'a, DB>,
    refs: &[RefDraw],
    x: (f64, f64),
    y: (f64, f64),
    labels: bool,
) -> DResult {
    for r in refs {
        if labels {
            if r.label.is_empty() {
                continue;
            }
            let font = (FAMILY, REF_PX).into_font().color(&r.color);
            let el = if r.horizontal {
                let near_top = (r.value - y.0) / (y.1 - y.0) > 0.93;
                let (dy, vpos) = if near_top {
                    (4, VPos::Top)
                } else {
                    (-4, VPos::Bottom)
                };
                let xpos = x.0 + (x.1 - x.0) * 0.01;
                EmptyElement::at((xpos, r.value))
                    + Text::new(
                        r.label.clone(),
                        (0, dy),
                        font.pos(Pos::new(HPos::Left, vpos)),
                    )
            } else {
                let ypos = y.1 - (y.1 - y.0) * 0.02;
                EmptyElement::at((r.value, ypos))
                    + Text::new(
                        r.label.clone(),
                        (5, 0),
                        font.pos(Pos::new(HPos::Left, VPos::Top)),
                    )
            };
            let (tw, th) = (FAMILY, REF_PX)
                .into_font()
                .box_size(&r.label)
                .unwrap_or((r.label.len() as u32 * 8, REF_PX));
            let (tw, th) = (tw as i32, th as i32);
            let bg = if r.horizontal {
                let near_top = (r.value - y.0) / (y.1 - y.0) > 0.93;
                let xpos = x.0 + (x.1 - x.0) * 0.01;
                let (top, bottom) = if near_top { (3, 6 + th) } else { (-6 - th, -3) };
                EmptyElement::at((xpos, r.value))
                    + Rectangle::new([(-2, top), (tw + 3, bottom)], WHITE.mix(0.8).filled())
            } else {
                let ypos = y.1 - (y.1 - y.0) * 0.02;
                EmptyElement::at((r.value, ypos))
                    + Rectangle::new([(3, -1), (tw + 8, th + 2)], WHITE.mix(0.8).filled())
            };
            chart.plotting_area().draw(&bg).ds()?;
            chart.plotting_area().draw(&el).ds()?;
        } else {
            let pts = if r.horizontal {
                vec![(x.0, r.value), (x.1, r.value)]
            } else {
                vec![(r.value, y.0), (r.value, y.1)]
            };
            chart
                .draw_series(DashedLineSeries::new(pts, 7, 5, r.color.stroke_width(2)))
                .ds()?;
        }
    }
    Ok(())
}

/// Translucent vertical bands, under everything else; the first band of each label
/// gets the legend entry.
fn draw_bands<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart2d<'a, DB>,
    bands: &[Band],
    x: (f64, f64),
    y: (f64, f64),
) -> DResult {
    let mut seen = HashSet::new();
    for b in bands {
        let (lo, hi) = (b.lo.max(x.0), b.hi.min(x.1));
        if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
            continue;
        }
        let c = b.color.unwrap_or(BAND_RED).c();
        let anno = chart
            .draw_series([Rectangle::new([(lo, y.1), (hi, y.0)], c.mix(0.18).filled())])
            .ds()?;
        if !b.label.is_empty() && seen.insert(b.label.as_str()) {
            anno.label(b.label.clone()).legend(move |(px, py)| {
                Rectangle::new([(px + 2, py - 7), (px + 22, py + 7)], c.mix(0.3).filled())
            });
        }
    }
    Ok(())
}

/// A boxed note at the top centre of the plotting area (lines split at `\n`).
fn draw_note<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart2d<'a, DB>,
    note: &str,
    x: (f64, f64),
    y: (f64, f64),
) -> DResult {
    let lines: Vec<&str> = note.lines().collect();
    let line_h = DESC_PX as i32 + 6;
    let w = lines
        .iter()
        .map(|l| text_width(l, DESC_PX))
        .max()
        .unwrap_or(0) as i32;
    let h = line_h * lines.len() as i32;
    // Top centre, clear of the frame.
    let (hw, hh) = (w / 2 + 14, h / 2 + 10);
    let centre = ((x.0 + x.1) / 2.0, y.1);
    let down = hh + 14;
    let area = chart.plotting_area();
    area.draw(
        &(EmptyElement::at(centre)
            + Rectangle::new([(-hw, down - hh), (hw, down + hh)], WHITE.filled())
            + Rectangle::new(
                [(-hw, down - hh), (hw, down + hh)],
                RGBColor(120, 120, 120).stroke_width(1),
            )),
    )
    .ds()?;
    for (k, line) in lines.iter().enumerate() {
        let dy = down - h / 2 + line_h * k as i32 + line_h / 2;
        area.draw(
            &(EmptyElement::at(centre)
                + Text::new(
                    line.to_string(),
                    (0, dy),
                    (FAMILY, DESC_PX)
                        .into_font()
                        .color(&BLACK)
                        .pos(Pos::new(HPos::Center, VPos::Center)),
                )),
        )
        .ds()?;
    }
    Ok(())
}

fn draw_mesh<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart2d<'a, DB>,
    x_label: &str,
    y_label: &str,
    xf: &TickFmt,
    yf: &TickFmt,
) -> DResult {
    let xfmt = |v: &f64| xf.format(*v);
    let yfmt = |v: &f64| yf.format(*v);
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .x_labels(N_X_TICKS)
        .y_labels(N_Y_TICKS)
        .x_label_formatter(&xfmt)
        .y_label_formatter(&yfmt)
        .label_style((FAMILY, TICK_PX).into_font())
        .axis_desc_style((FAMILY, DESC_PX).into_font())
        .bold_line_style(GRID.stroke_width(1))
        .light_line_style(TRANSPARENT)
        .axis_style(BLACK.stroke_width(1))
        .draw()
        .ds()
}

fn draw_frame<'a, DB: DrawingBackend + 'a>(
    chart: &Chart2d<'a, DB>,
    x: (f64, f64),
    y: (f64, f64),
) -> DResult {
    chart
        .plotting_area()
        .draw(&Rectangle::new(
            [(x.0, y.1), (x.1, y.0)],
            BLACK.stroke_width(1),
        ))
        .ds()
}

fn draw_legend<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart2d<'a, DB>,
    pos: Option<SeriesLabelPosition>,
) -> DResult {
    if let Some(pos) = pos {
        chart
            .configure_series_labels()
            .position(pos)
            .margin(12)
            .legend_area_size(30)
            .label_font((FAMILY, LEGEND_PX).into_font())
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(120, 120, 120))
            .draw()
            .ds()?;
    }
    Ok(())
}

impl XySpec<'_> {
    fn layers(&self, pixels: (u32, u32)) -> Vec<Layer> {
        let mut layers = Vec::new();
        let map_right =
            |v: f64| self.y.0 + (v - self.y2.0) * (self.y.1 - self.y.0) / (self.y2.1 - self.y2.0);
        let all = self.left.iter().map(|s| (s, false)).chain(
            self.right
                .iter()
                .flat_map(|(_, ss)| ss.iter().map(|s| (s, true))),
        );
        for (k, (s, right)) in all.enumerate() {
            let color = s.color.unwrap_or(PALETTE[k % PALETTE.len()]).c();
            let ys: Vec<f64>;
            let ys_ref: &[f64] = if right {
                ys = s.ys.iter().map(|&v| map_right(v)).collect();
                &ys
            } else {
                &s.ys
            };
            let mut width = s.width.unwrap_or(2);
            let runs = match s.mark {
                Mark::Line => {
                    let runs: Vec<Vec<(f64, f64)>> = split_finite(&s.xs, ys_ref)
                        .into_iter()
                        .map(|(a, b)| {
                            decimate_min_max(&s.xs[a..b], &ys_ref[a..b], self.x, pixels.0 as usize)
                        })
                        .flat_map(|r| clip_polyline(&r, self.x, self.y))
                        .collect();
                    let sx = pixels.0 as f64 / (self.x.1 - self.x.0);
                    let sy = pixels.1 as f64 / (self.y.1 - self.y.0);
                    let ink: f64 = runs
                        .iter()
                        .flat_map(|r| r.windows(2))
                        .map(|w| ((w[1].0 - w[0].0) * sx).hypot((w[1].1 - w[0].1) * sy))
                        .sum();
                    if ink > 6.0 * pixels.0 as f64 {
                        // Noisy data (the line travels far more than the plot is
                        // wide): 1 px lines, as in print, and no wide-line joins
                        // (one pixel less than asked for an emphasised series).
                        width = s.width.map_or(1, |w| w.saturating_sub(1).max(1));
                        runs
                    } else {
                        runs.into_iter()
                            .flat_map(|r| split_sharp(r, sx, sy))
                            .collect()
                    }
                }
                Mark::Markers => vec![dedupe_pixels(
                    s.xs.iter()
                        .copied()
                        .zip(ys_ref.iter().copied())
                        .filter(|&(a, b)| {
                            a >= self.x.0 && a <= self.x.1 && b >= self.y.0 && b <= self.y.1
                        }),
                    self.x,
                    self.y,
                    pixels,
                )],
            };
            layers.push(Layer {
                label: s.label.clone(),
                color,
                dashed: s.dashed,
                mark: s.mark,
                shape: s.shape,
                width,
                runs,
            });
        }
        if self.diagonal {
            let lo = self.x.0.max(self.y.0);
            let hi = self.x.1.min(self.y.1);
            layers.push(Layer {
                label: "y = x".to_string(),
                color: RGBColor(110, 110, 110),
                dashed: true,
                mark: Mark::Line,
                shape: MarkerShape::Circle,
                width: 2,
                runs: if lo < hi {
                    vec![vec![(lo, lo), (hi, hi)]]
                } else {
                    vec![]
                },
            });
        }
        layers
    }

    fn content<'a, DB: DrawingBackend + 'a>(
        &self,
        chart: &mut Chart2d<'a, DB>,
        refs: &[RefDraw],
        layers: &[Layer],
        pos: Option<SeriesLabelPosition>,
    ) -> DResult {
        let (x, y) = (self.x, self.y);
        draw_bands(chart, self.bands, x, y)?;
        let groups = self.bars.len().max(1) as f64;
        for (g, group) in self.bars.iter().enumerate() {
            let c = group.color.c();
            let mut labelled = group.label.is_empty();
            for b in &group.bins {
                // Side by side within the bin, one slot per group.
                let w = (b.hi - b.lo) / groups;
                let (lo, hi) = (b.lo + w * g as f64, b.lo + w * (g + 1) as f64);
                let top = b.count as f64;
                let anno = chart
                    .draw_series([
                        Rectangle::new([(lo, 0.0), (hi, top)], c.mix(0.7).filled()),
                        Rectangle::new([(lo, 0.0), (hi, top)], c.stroke_width(1)),
                    ])
                    .ds()?;
                if !labelled {
                    labelled = true;
                    anno.label(group.label.clone()).legend(move |(px, py)| {
                        Rectangle::new([(px + 4, py - 6), (px + 20, py + 6)], c.mix(0.7).filled())
                    });
                }
            }
        }
        draw_refs(chart, refs, x, y, false)?;
        draw_layers(chart, layers)?;
        draw_refs(chart, refs, x, y, true)?;
        if let Some(note) = self.note {
            draw_note(chart, note, x, y)?;
        }
        draw_frame(chart, x, y)?;
        draw_legend(chart, pos)
    }

    /// The layers that place the legend: the drawn ones, the bars (as vertical
    /// strokes) and one legend-only entry per band label.
    fn legend_layers(&self, layers: Vec<Layer>) -> Vec<Layer> {
        let mut all = layers;
        for group in self.bars {
            all.push(Layer {
                label: group.label.clone(),
                color: BLACK,
                dashed: false,
                mark: Mark::Line,
                shape: MarkerShape::Circle,
                width: 1,
                runs: group
                    .bins
                    .iter()
                    .filter(|b| b.count > 0)
                    .map(|b| {
                        let mid = (b.lo + b.hi) / 2.0;
                        vec![(mid, 0.0), (mid, b.count as f64)]
                    })
                    .collect(),
            });
        }
        let mut seen = HashSet::new();
        for b in self.bands {
            if !b.label.is_empty() && seen.insert(b.label.as_str()) {
                all.push(Layer::legend_only(&b.label));
            }
        }
        all
    }

    fn ref_draws(&self) -> Vec<RefDraw> {
        let has_right = self.right.is_some();
        self.refs
            .iter()
            .map(|r| {
                let value = if r.kind == RefKind::Right && has_right {
                    self.y.0
                        + (r.value - self.y2.0) * (self.y.1 - self.y.0) / (self.y2.1 - self.y2.0)
                } else {
                    r.value
                };
                RefDraw {
                    horizontal: r.kind != RefKind::Vertical,
                    value,
                    label: r.label.clone(),
                    color: r.color.unwrap_or(REF_GREY).c(),
                }
            })
            .filter(|r| r.value.is_finite())
            .collect()
    }
}

impl Render for XySpec<'_> {
    fn size(&self) -> (u32, u32) {
        self.size
    }

    fn render<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DResult {
        root.fill(&WHITE).ds()?;
        let (x, y, y2) = (self.x, self.y, self.y2);
        let xf = TickFmt::new(x, N_X_TICKS);
        let yf = TickFmt::new(y, N_Y_TICKS);
        let y2f = TickFmt::new(y2, N_Y_TICKS);
        let mut builder = ChartBuilder::on(root);
        builder
            .caption(
                self.title,
                (FAMILY, title_px(self.title, self.size.0)).into_font(),
            )
            .margin(MARGIN)
            .margin_right(if self.right.is_some() {
                MARGIN
            } else {
                2 * MARGIN
            })
            .x_label_area_size(X_AREA)
            .y_label_area_size(y_area_for(y, &yf));
        if self.right.is_some() {
            builder.right_y_label_area_size(y_area_for(y2, &y2f));
        }
        let chart = builder.build_cartesian_2d(x.0..x.1, y.0..y.1).ds()?;
        let pixels = chart.plotting_area().dim_in_pixel();
        let layers = self.layers(pixels);
        let refs = self.ref_draws();
        let placing = self.legend_layers(self.layers(pixels));
        let pos = legend_position(self.legend, &placing, x, y, pixels);
        if let Some((label, _)) = self.right {
            // The secondary coordinate takes over the right label area, so the
            // primary mesh must be drawn after it is set up.
            let mut dual = chart.set_secondary_coord(x.0..x.1, y2.0..y2.1);
            draw_mesh(&mut dual, self.x_label, self.y_label, &xf, &yf)?;
            let y2fmt = |v: &f64| y2f.format(*v);
            dual.configure_secondary_axes()
                .y_desc(label)
                .y_labels(N_Y_TICKS)
                .y_label_formatter(&y2fmt)
                .label_style((FAMILY, TICK_PX).into_font())
                .axis_desc_style((FAMILY, DESC_PX).into_font())
                .axis_style(BLACK.stroke_width(1))
                .draw()
                .ds()?;
            self.content(&mut dual, &refs, &layers, pos)
        } else {
            let mut chart = chart;
            draw_mesh(&mut chart, self.x_label, self.y_label, &xf, &yf)?;
            self.content(&mut chart, &refs, &layers, pos)
        }
    }
}

// ---------------------------------------------------------------------------
// Public figures.

/// Quantities against time, optionally with a second y axis on the right.
///
/// ```no_run
/// # use sortie_report::*;
/// # fn main() -> Result<()> {
/// let t = vec![0.0, 1.0, 2.0];
/// TimeSeriesFigure::new("Battery current and SoC", "time [s]", "current [A]")
///     .series(Series::line("battery current", t.clone(), vec![20.0, 22.0, 21.0]))
///     .right_axis("state of charge [-]")
///     .right_series(Series::line("SoC", t, vec![1.0, 0.99, 0.98]).dashed())
///     .reference_line(RefLine::horizontal(0.2, "SoC reserve 20 %").on_right_axis())
///     .write("results".as_ref(), "current_soc")?;
/// # Ok(()) }
/// ```
#[derive(Clone, Debug)]
pub struct TimeSeriesFigure {
    title: String,
    x_label: String,
    y_label: String,
    series: Vec<Series>,
    right_label: Option<String>,
    right: Vec<Series>,
    refs: Vec<RefLine>,
    bands: Vec<Band>,
    note: Option<String>,
    legend: Legend,
    x_range: Option<(f64, f64)>,
    y_range: Option<(f64, f64)>,
    right_range: Option<(f64, f64)>,
    size: (u32, u32),
}

impl TimeSeriesFigure {
    /// A figure with a title and axis labels (put units in the labels, e.g. `"time [s]"`).
    pub fn new(
        title: impl Into<String>,
        x_label: impl Into<String>,
        y_label: impl Into<String>,
    ) -> Self {
        TimeSeriesFigure {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            series: Vec::new(),
            right_label: None,
            right: Vec::new(),
            refs: Vec::new(),
            bands: Vec::new(),
            note: None,
            legend: Legend::Auto,
            x_range: None,
            y_range: None,
            right_range: None,
            size: DEFAULT_SIZE,
        }
    }

    /// Adds a series on the left axis.
    pub fn series(mut self, s: Series) -> Self {
        self.series.push(s);
        self
    }

    /// Enables the right axis with this label.
    pub fn right_axis(mut self, label: impl Into<String>) -> Self {
        self.right_label = Some(label.into());
        self
    }

    /// Adds a series on the right axis (enabling it, unlabelled, if needed).
    pub fn right_series(mut self, s: Series) -> Self {
        if self.right_label.is_none() {
            self.right_label = Some(String::new());
        }
        self.right.push(s);
        self
    }

    /// Adds a dashed reference line.
    pub fn reference_line(mut self, r: RefLine) -> Self {
        self.refs.push(r);
        self
    }

    /// Legend placement (default [`Legend::Auto`]).
    pub fn legend(mut self, legend: Legend) -> Self {
        self.legend = legend;
        self
    }

    /// Fixes the x range instead of fitting the data.
    pub fn x_range(mut self, min: f64, max: f64) -> Self {
        self.x_range = Some((min, max));
        self
    }

    /// Fixes the left y range.
    pub fn y_range(mut self, min: f64, max: f64) -> Self {
        self.y_range = Some((min, max));
        self
    }

    /// Shades an interval of time (e.g. where a limit is violated).
    pub fn band(mut self, b: Band) -> Self {
        self.bands.push(b);
        self
    }

    /// A boxed note at the top centre of the plot (e.g. why there is nothing to draw);
    /// lines split at `\n`.
    pub fn note(mut self, text: impl Into<String>) -> Self {
        self.note = Some(text.into());
        self
    }

    /// Fixes the right y range (e.g. `0.0, 1.0` for a state of charge).
    pub fn right_range(mut self, min: f64, max: f64) -> Self {
        self.right_range = Some((min, max));
        self
    }

    /// Image size in pixels (default 1200×700).
    pub fn size(mut self, width: u32, height: u32) -> Self {
        self.size = (width, height);
        self
    }

    /// Writes `<dir>/<stem>.png` and `<dir>/<stem>.svg`.
    pub fn write(&self, dir: &Path, stem: &str) -> Result<PlotFiles> {
        for s in self.series.iter().chain(&self.right) {
            s.check()?;
        }
        check_range(self.x_range, "x")?;
        check_range(self.y_range, "y")?;
        check_range(self.right_range, "right y")?;
        let has_right = self.right_label.is_some();
        let (x, y, y2) = xy_ranges(
            &self.series,
            &self.right,
            &self.refs,
            &[],
            false,
            0.0,
            (self.x_range, self.y_range, self.right_range),
            has_right,
        );
        let spec = XySpec {
            title: &self.title,
            x_label: &self.x_label,
            y_label: &self.y_label,
            left: &self.series,
            right: self
                .right_label
                .as_deref()
                .map(|l| (l, self.right.as_slice())),
            refs: &self.refs,
            bands: &self.bands,
            note: self.note.as_deref(),
            bars: &[],
            diagonal: false,
            legend: self.legend,
            x,
            y,
            y2,
            size: self.size,
        };
        write_both(&spec, dir, stem)
    }
}

/// A generic x–y chart: lines and/or markers, optional `y = x` diagonal.
///
/// ```no_run
/// # use sortie_report::*;
/// # fn main() -> Result<()> {
/// XyFigure::new("Predicted vs measured rotor speed", "measured [rpm]", "predicted [rpm]")
///     .series(Series::markers("motor 1", vec![5000.0, 6000.0], vec![5100.0, 5900.0]))
///     .diagonal()
///     .write("results".as_ref(), "rpm_pred_vs_meas")?;
/// # Ok(()) }
/// ```
#[derive(Clone, Debug)]
pub struct XyFigure {
    title: String,
    x_label: String,
    y_label: String,
    series: Vec<Series>,
    refs: Vec<RefLine>,
    note: Option<String>,
    diagonal: bool,
    legend: Legend,
    x_range: Option<(f64, f64)>,
    y_range: Option<(f64, f64)>,
    size: (u32, u32),
}

impl XyFigure {
    /// A figure with a title and axis labels (with units).
    pub fn new(
        title: impl Into<String>,
        x_label: impl Into<String>,
        y_label: impl Into<String>,
    ) -> Self {
        XyFigure {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            series: Vec::new(),
            refs: Vec::new(),
            note: None,
            diagonal: false,
            legend: Legend::Auto,
            x_range: None,
            y_range: None,
            size: DEFAULT_SIZE,
        }
    }

    /// Adds a series.
    pub fn series(mut self, s: Series) -> Self {
        self.series.push(s);
        self
    }

    /// A boxed note at the top centre of the plot (e.g. why there is nothing to draw);
    /// lines split at `\n`.
    pub fn note(mut self, text: impl Into<String>) -> Self {
        self.note = Some(text.into());
        self
    }

    /// Draws the `y = x` diagonal and uses the same range on both axes.
    pub fn diagonal(mut self) -> Self {
        self.diagonal = true;
        self
    }

    /// Adds a dashed reference line.
    pub fn reference_line(mut self, r: RefLine) -> Self {
        self.refs.push(r);
        self
    }

    /// Legend placement (default [`Legend::Auto`]).
    pub fn legend(mut self, legend: Legend) -> Self {
        self.legend = legend;
        self
    }

    /// Fixes the x range.
    pub fn x_range(mut self, min: f64, max: f64) -> Self {
        self.x_range = Some((min, max));
        self
    }

    /// Fixes the y range.
    pub fn y_range(mut self, min: f64, max: f64) -> Self {
        self.y_range = Some((min, max));
        self
    }

    /// Image size in pixels (default 1200×700).
    pub fn size(mut self, width: u32, height: u32) -> Self {
        self.size = (width, height);
        self
    }

    /// Writes `<dir>/<stem>.png` and `<dir>/<stem>.svg`.
    pub fn write(&self, dir: &Path, stem: &str) -> Result<PlotFiles> {
        for s in &self.series {
            s.check()?;
        }
        check_range(self.x_range, "x")?;
        check_range(self.y_range, "y")?;
        let (x, y, y2) = xy_ranges(
            &self.series,
            &[],
            &self.refs,
            &[],
            self.diagonal,
            0.03,
            (self.x_range, self.y_range, None),
            false,
        );
        let spec = XySpec {
            title: &self.title,
            x_label: &self.x_label,
            y_label: &self.y_label,
            left: &self.series,
            right: None,
            refs: &self.refs,
            bands: &[],
            note: self.note.as_deref(),
            bars: &[],
            diagonal: self.diagonal,
            legend: self.legend,
            x,
            y,
            y2,
            size: self.size,
        };
        write_both(&spec, dir, stem)
    }
}

/// A histogram of a sample (e.g. flight times), with optional vertical reference lines.
///
/// Several labelled samples ([`HistogramFigure::grouped`] and [`HistogramFigure::group`])
/// share the bins and are drawn side by side within each bin, each in its colour.
#[derive(Clone, Debug)]
pub struct HistogramFigure {
    title: String,
    x_label: String,
    y_label: String,
    values: Vec<f64>,
    groups: Vec<(String, Vec<f64>)>,
    note: Option<String>,
    bins: Option<usize>,
    color: Rgb,
    refs: Vec<RefLine>,
    size: (u32, u32),
}

impl HistogramFigure {
    /// A histogram of `values` (non-finite values are ignored).
    pub fn new(
        title: impl Into<String>,
        x_label: impl Into<String>,
        values: impl Into<Vec<f64>>,
    ) -> Self {
        HistogramFigure {
            title: title.into(),
            x_label: x_label.into(),
            y_label: "count".to_string(),
            values: values.into(),
            groups: Vec::new(),
            note: None,
            bins: None,
            color: PALETTE[0],
            refs: Vec::new(),
            size: DEFAULT_SIZE,
        }
    }

    /// A histogram of labelled samples added with [`HistogramFigure::group`].
    pub fn grouped(title: impl Into<String>, x_label: impl Into<String>) -> Self {
        HistogramFigure::new(title, x_label, Vec::new())
    }

    /// Adds a labelled sample (palette colours in order, a legend entry each).
    pub fn group(mut self, label: impl Into<String>, values: impl Into<Vec<f64>>) -> Self {
        self.groups.push((label.into(), values.into()));
        self
    }

    /// Number of bins (default: `sqrt(n)` clamped to 5..=40).
    pub fn bins(mut self, bins: usize) -> Self {
        self.bins = Some(bins.max(1));
        self
    }

    /// A boxed note at the top centre of the plot; lines split at `\n`.
    pub fn note(mut self, text: impl Into<String>) -> Self {
        self.note = Some(text.into());
        self
    }

    /// The y-axis label (default `"count"`).
    pub fn y_label(mut self, label: impl Into<String>) -> Self {
        self.y_label = label.into();
        self
    }

    /// Bar colour of the unlabelled sample.
    pub fn color(mut self, color: Rgb) -> Self {
        self.color = color;
        self
    }

    /// Adds a reference line (typically [`RefLine::vertical`], e.g. the mission duration).
    pub fn reference_line(mut self, r: RefLine) -> Self {
        self.refs.push(r);
        self
    }

    /// Image size in pixels (default 1200×700).
    pub fn size(mut self, width: u32, height: u32) -> Self {
        self.size = (width, height);
        self
    }

    /// Writes `<dir>/<stem>.png` and `<dir>/<stem>.svg`.
    pub fn write(&self, dir: &Path, stem: &str) -> Result<PlotFiles> {
        let mut samples: Vec<(&str, &[f64], Rgb)> = Vec::new();
        if !self.values.is_empty() || self.groups.is_empty() {
            samples.push(("", &self.values, self.color));
        }
        for (k, (label, values)) in self.groups.iter().enumerate() {
            samples.push((label, values, PALETTE[k % PALETTE.len()]));
        }
        let all: Vec<f64> = samples
            .iter()
            .flat_map(|(_, v, _)| v.iter().copied())
            .collect();
        let n = all.iter().filter(|v| v.is_finite()).count();
        let bins = self
            .bins
            .unwrap_or_else(|| ((n as f64).sqrt().ceil() as usize).clamp(5, 40));
        let edges = histogram_bins(&all, bins);
        let groups: Vec<BarGroup> = samples
            .iter()
            .map(|&(label, values, color)| BarGroup {
                label: label.to_string(),
                color,
                bins: if samples.len() == 1 {
                    edges.clone()
                } else {
                    rebin(&edges, values)
                },
            })
            .collect();
        let flat: Vec<Bin> = groups.iter().flat_map(|g| g.bins.clone()).collect();
        let (x, y, y2) = xy_ranges(
            &[],
            &[],
            &self.refs,
            &flat,
            false,
            0.02,
            (None, None, None),
            false,
        );
        let labelled = groups.iter().any(|g| !g.label.is_empty());
        let spec = XySpec {
            title: &self.title,
            x_label: &self.x_label,
            y_label: &self.y_label,
            left: &[],
            right: None,
            refs: &self.refs,
            bands: &[],
            note: self.note.as_deref(),
            bars: &groups,
            diagonal: false,
            legend: if labelled {
                Legend::Auto
            } else {
                Legend::Hidden
            },
            x,
            y,
            y2,
            size: self.size,
        };
        write_both(&spec, dir, stem)
    }
}

/// Counts the finite `values` into the bins `edges` (as [`histogram_bins`] does: the
/// last bin includes its upper edge).
fn rebin(edges: &[Bin], values: &[f64]) -> Vec<Bin> {
    let mut out: Vec<Bin> = edges.iter().map(|b| Bin { count: 0, ..*b }).collect();
    let Some(last) = out.len().checked_sub(1) else {
        return out;
    };
    for &v in values.iter().filter(|v| v.is_finite()) {
        let k = out.partition_point(|b| b.hi <= v).min(last);
        out[k].count += 1;
    }
    out
}

/// Empirical CDFs of one or more samples, drawn as step functions.
#[derive(Clone, Debug)]
pub struct CdfFigure {
    title: String,
    x_label: String,
    y_label: String,
    samples: Vec<Series>,
    refs: Vec<RefLine>,
    legend: Legend,
    size: (u32, u32),
}

impl CdfFigure {
    /// A CDF figure; the y label defaults to `"cumulative probability [-]"`.
    pub fn new(title: impl Into<String>, x_label: impl Into<String>) -> Self {
        CdfFigure {
            title: title.into(),
            x_label: x_label.into(),
            y_label: "cumulative probability [-]".to_string(),
            samples: Vec::new(),
            refs: Vec::new(),
            legend: Legend::Auto,
            size: DEFAULT_SIZE,
        }
    }

    /// Adds the empirical CDF of `values` (non-finite values are ignored).
    pub fn sample(mut self, label: impl Into<String>, values: &[f64]) -> Self {
        let (xs, ps) = empirical_cdf(values);
        let mut sx = Vec::with_capacity(2 * xs.len());
        let mut sy = Vec::with_capacity(2 * xs.len());
        let mut prev = 0.0;
        for (x, p) in xs.into_iter().zip(ps) {
            sx.push(x);
            sy.push(prev);
            sx.push(x);
            sy.push(p);
            prev = p;
        }
        self.samples.push(Series::line(label, sx, sy));
        self
    }

    /// The y-axis label.
    pub fn y_label(mut self, label: impl Into<String>) -> Self {
        self.y_label = label.into();
        self
    }

    /// Adds a reference line (e.g. a vertical mission duration, or `P = 0.05`).
    pub fn reference_line(mut self, r: RefLine) -> Self {
        self.refs.push(r);
        self
    }

    /// Legend placement (default [`Legend::Auto`]).
    pub fn legend(mut self, legend: Legend) -> Self {
        self.legend = legend;
        self
    }

    /// Image size in pixels (default 1200×700).
    pub fn size(mut self, width: u32, height: u32) -> Self {
        self.size = (width, height);
        self
    }

    /// Writes `<dir>/<stem>.png` and `<dir>/<stem>.svg`.
    pub fn write(&self, dir: &Path, stem: &str) -> Result<PlotFiles> {
        let (x, _, y2) = xy_ranges(
            &self.samples,
            &[],
            &self.refs,
            &[],
            false,
            0.03,
            (None, None, None),
            false,
        );
        let spec = XySpec {
            title: &self.title,
            x_label: &self.x_label,
            y_label: &self.y_label,
            left: &self.samples,
            right: None,
            refs: &self.refs,
            bands: &[],
            note: None,
            bars: &[],
            diagonal: false,
            legend: self.legend,
            x,
            y: (-0.02, 1.02),
            y2,
            size: self.size,
        };
        write_both(&spec, dir, stem)
    }
}

// ---------------------------------------------------------------------------
// Path coloured by a scalar.

/// Viridis, truncated before its palest yellow so lines stay visible on white.
const CMAP: [(f64, Rgb); 8] = [
    (0.0, Rgb(68, 1, 84)),
    (0.14, Rgb(71, 44, 122)),
    (0.28, Rgb(59, 81, 139)),
    (0.42, Rgb(44, 113, 142)),
    (0.57, Rgb(33, 144, 141)),
    (0.71, Rgb(39, 173, 129)),
    (0.85, Rgb(92, 200, 99)),
    (1.0, Rgb(170, 220, 50)),
];

fn colormap(t: f64) -> RGBColor {
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    for w in CMAP.windows(2) {
        let ((t0, a), (t1, b)) = (w[0], w[1]);
        if t <= t1 {
            let u = (t - t0) / (t1 - t0);
            let mix = |p: u8, q: u8| (p as f64 + (q as f64 - p as f64) * u).round() as u8;
            return RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2));
        }
    }
    CMAP[CMAP.len() - 1].1.c()
}

/// A 2-D path (e.g. x–y seen from above) coloured by a scalar, with a colour bar.
///
/// Axes use equal scale by default (one metre is as long on x as on y).
///
/// ```no_run
/// # use sortie_report::*;
/// # fn main() -> Result<()> {
/// PathFigure::new("Path coloured by battery current", "x [m]", "y [m]", "battery current [A]")
///     .path(vec![0.0, 10.0, 10.0], vec![0.0, 0.0, 5.0], vec![18.0, 25.0, 21.0])
///     .write("results".as_ref(), "path_xy")?;
/// # Ok(()) }
/// ```
#[derive(Clone, Debug)]
pub struct PathFigure {
    title: String,
    x_label: String,
    y_label: String,
    color_label: String,
    xs: Vec<f64>,
    ys: Vec<f64>,
    values: Vec<f64>,
    marks: Vec<(String, f64, f64, Rgb)>,
    equal_aspect: bool,
    value_range: Option<(f64, f64)>,
    size: (u32, u32),
}

impl PathFigure {
    /// A path figure with title, axis labels and colour-bar label (with units).
    pub fn new(
        title: impl Into<String>,
        x_label: impl Into<String>,
        y_label: impl Into<String>,
        color_label: impl Into<String>,
    ) -> Self {
        PathFigure {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            color_label: color_label.into(),
            xs: Vec::new(),
            ys: Vec::new(),
            values: Vec::new(),
            marks: Vec::new(),
            equal_aspect: true,
            value_range: None,
            size: DEFAULT_SIZE,
        }
    }

    /// The path points and the scalar at each point (all three the same length).
    pub fn path(
        mut self,
        xs: impl Into<Vec<f64>>,
        ys: impl Into<Vec<f64>>,
        values: impl Into<Vec<f64>>,
    ) -> Self {
        self.xs = xs.into();
        self.ys = ys.into();
        self.values = values.into();
        self
    }

    /// Marks a point with a labelled cross (e.g. where a limit is first violated);
    /// marks with the same label share one legend entry.
    pub fn mark(mut self, label: impl Into<String>, x: f64, y: f64, color: Rgb) -> Self {
        self.marks.push((label.into(), x, y, color));
        self
    }

    /// Equal axis scale (default `true`).
    pub fn equal_aspect(mut self, on: bool) -> Self {
        self.equal_aspect = on;
        self
    }

    /// Fixes the colour-bar range (values outside are clamped to the end colours).
    pub fn value_range(mut self, min: f64, max: f64) -> Self {
        self.value_range = Some((min, max));
        self
    }

    /// Image size in pixels (default 1200×700).
    pub fn size(mut self, width: u32, height: u32) -> Self {
        self.size = (width, height);
        self
    }

    /// Writes `<dir>/<stem>.png` and `<dir>/<stem>.svg`.
    pub fn write(&self, dir: &Path, stem: &str) -> Result<PlotFiles> {
        if self.xs.len() != self.ys.len() || self.xs.len() != self.values.len() {
            return Err(ReportError::InvalidPlot(format!(
                "path `{}` has {} x, {} y and {} colour values; they must be equally long",
                self.title,
                self.xs.len(),
                self.ys.len(),
                self.values.len()
            )));
        }
        check_range(self.value_range, "colour")?;
        write_both(self, dir, stem)
    }
}

impl Render for PathFigure {
    fn size(&self) -> (u32, u32) {
        self.size
    }

    fn render<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DResult {
        root.fill(&WHITE).ds()?;
        let area = root
            .titled(
                &self.title,
                (FAMILY, title_px(&self.title, self.size.0)).into_font(),
            )
            .ds()?;
        let (w, h) = area.dim_in_pixel();

        let ok = |i: usize| {
            self.xs[i].is_finite() && self.ys[i].is_finite() && self.values[i].is_finite()
        };
        let idx: Vec<usize> = (0..self.xs.len()).filter(|&i| ok(i)).collect();
        let mut x = padded(extent(idx.iter().map(|&i| self.xs[i])), 0.04);
        let mut y = padded(extent(idx.iter().map(|&i| self.ys[i])), 0.04);
        let v = self
            .value_range
            .unwrap_or_else(|| padded(extent(idx.iter().map(|&i| self.values[i])), 0.0));

        let vf = TickFmt::new(v, N_Y_TICKS);
        let bar_labels = y_area_for(v, &vf);
        let bar_area = 4 + 26 + bar_labels + 6;
        let (main, bar) = area.split_horizontally(w.saturating_sub(bar_area));
        let y_area = y_area_for(y, &TickFmt::new(y, N_Y_TICKS)) + 8;
        let (mw, _) = main.dim_in_pixel();
        let pw = mw.saturating_sub(3 * MARGIN + y_area).max(1) as f64;
        let ph = h.saturating_sub(2 * MARGIN + X_AREA).max(1) as f64;
        if self.equal_aspect {
            let u = ((x.1 - x.0) / pw).max((y.1 - y.0) / ph);
            let (cx, cy) = ((x.0 + x.1) / 2.0, (y.0 + y.1) / 2.0);
            x = (cx - u * pw / 2.0, cx + u * pw / 2.0);
            y = (cy - u * ph / 2.0, cy + u * ph / 2.0);
        }
        let xf = TickFmt::new(x, N_X_TICKS);
        let yf = TickFmt::new(y, N_Y_TICKS);
        let mut chart = ChartBuilder::on(&main)
            .margin(MARGIN)
            .margin_right(2 * MARGIN)
            .x_label_area_size(X_AREA)
            .y_label_area_size(y_area)
            .build_cartesian_2d(x.0..x.1, y.0..y.1)
            .ds()?;
        draw_mesh(&mut chart, &self.x_label, &self.y_label, &xf, &yf)?;

        // Polylines grouped by colour bin, thinned to >= 1 px between vertices.
        let (apw, aph) = chart.plotting_area().dim_in_pixel();
        let sx = apw as f64 / (x.1 - x.0);
        let sy = aph as f64 / (y.1 - y.0);
        const BINS: usize = 64;
        let bin_of = |val: f64| {
            let t = ((val - v.0) / (v.1 - v.0)).clamp(0.0, 1.0);
            ((t * BINS as f64) as usize).min(BINS - 1)
        };
        let mut lines: Vec<(usize, Vec<(f64, f64)>)> = Vec::new();
        let mut cur: Vec<(f64, f64)> = Vec::new();
        let mut cur_bin = 0;
        let mut pending: Option<(f64, f64)> = None;
        let flush = |cur: &mut Vec<(f64, f64)>,
                     pending: &mut Option<(f64, f64)>,
                     bin: usize,
                     lines: &mut Vec<(usize, Vec<(f64, f64)>)>| {
            if let Some(p) = pending.take() {
                cur.push(p);
            }
            if cur.len() >= 2 {
                lines.push((bin, std::mem::take(cur)));
            }
            cur.clear();
        };
        for i in 0..self.xs.len() {
            if !ok(i) {
                flush(&mut cur, &mut pending, cur_bin, &mut lines);
                continue;
            }
            let p = (self.xs[i], self.ys[i]);
            let b = bin_of(self.values[i]);
            match cur.last().copied() {
                None => {
                    cur.push(p);
                    cur_bin = b;
                }
                Some(last) => {
                    // Sub-pixel steps are invisible, whatever their colour.
                    let d = ((p.0 - last.0) * sx).hypot((p.1 - last.1) * sy);
                    if d < 1.5 {
                        pending = Some(p);
                    } else if b != cur_bin {
                        pending = None;
                        cur.push(p);
                        flush(&mut cur, &mut pending, cur_bin, &mut lines);
                        cur.push(p);
                        cur_bin = b;
                    } else {
                        cur.push(p);
                        pending = None;
                    }
                }
            }
        }
        flush(&mut cur, &mut pending, cur_bin, &mut lines);
        for (b, pts) in &lines {
            let c = colormap((*b as f64 + 0.5) / BINS as f64);
            for piece in split_sharp(pts.clone(), sx, sy) {
                chart
                    .draw_series(LineSeries::new(piece, c.stroke_width(3)))
                    .ds()?;
            }
        }
        // A lone point (or all points in one pixel) still shows up.
        if lines.is_empty() {
            if let Some(&i) = idx.first() {
                let c = colormap((bin_of(self.values[i]) as f64 + 0.5) / BINS as f64);
                chart
                    .draw_series([Circle::new((self.xs[i], self.ys[i]), 4, c.filled())])
                    .ds()?;
            }
        }
        // Violation (or other) marks, then the end and, last, the start marker: on a
        // closed path the start (a small filled dot) sits visibly inside the end ring.
        let mut markers = Vec::new();
        let mut seen = HashSet::new();
        for (label, mx, my, c) in &self.marks {
            if !(mx.is_finite() && my.is_finite()) {
                continue;
            }
            let c = c.c();
            let anno = chart
                .draw_series([
                    Cross::new((*mx, *my), 8, WHITE.stroke_width(6)),
                    Cross::new((*mx, *my), 8, c.stroke_width(3)),
                ])
                .ds()?;
            if !label.is_empty() && seen.insert(label.as_str()) {
                anno.label(label.clone())
                    .legend(move |(px, py)| Cross::new((px + 12, py), 6, c.stroke_width(3)));
                markers.push(Layer {
                    runs: vec![vec![(*mx, *my)]],
                    ..Layer::legend_only(label)
                });
            }
        }
        if let (Some(&a), Some(&b)) = (idx.first(), idx.last()) {
            let end_c = RGBColor(214, 39, 40);
            if b != a {
                let p = (self.xs[b], self.ys[b]);
                chart
                    .draw_series([
                        Circle::new(p, 10, WHITE.filled()),
                        Circle::new(p, 10, end_c.stroke_width(3)),
                    ])
                    .ds()?
                    .label("end")
                    .legend(move |(px, py)| {
                        EmptyElement::at((px + 12, py))
                            + Circle::new((0, 0), 7, WHITE.filled())
                            + Circle::new((0, 0), 7, end_c.stroke_width(3))
                    });
                markers.push(Layer {
                    runs: vec![vec![p]],
                    ..Layer::legend_only("end")
                });
            }
            let p = (self.xs[a], self.ys[a]);
            chart
                .draw_series([
                    Circle::new(p, 6, WHITE.filled()),
                    Circle::new(p, 5, BLACK.filled()),
                ])
                .ds()?
                .label("start")
                .legend(move |(px, py)| {
                    EmptyElement::at((px + 12, py))
                        + Circle::new((0, 0), 6, WHITE.filled())
                        + Circle::new((0, 0), 5, BLACK.filled())
                });
            markers.push(Layer {
                runs: vec![vec![p]],
                ..Layer::legend_only("start")
            });
        }
        draw_frame(&chart, x, y)?;
        let mut density = lines
            .iter()
            .map(|(_, pts)| Layer {
                label: String::new(),
                color: BLACK,
                dashed: false,
                mark: Mark::Line,
                shape: MarkerShape::Circle,
                width: 3,
                runs: vec![pts.clone()],
            })
            .collect::<Vec<_>>();
        density.extend(markers);
        let pos = legend_position(Legend::Auto, &density, x, y, (apw, aph));
        draw_legend(&mut chart, pos)?;

        // Colour bar aligned with the plotting area.
        let vfmt = |t: &f64| vf.format(*t);
        let mut cb = ChartBuilder::on(&bar)
            .margin_top(MARGIN)
            .margin_bottom(MARGIN + X_AREA)
            .margin_left(4)
            .margin_right(6)
            .right_y_label_area_size(bar_labels)
            .build_cartesian_2d(0.0..1.0, v.0..v.1)
            .ds()?;
        cb.configure_mesh()
            .disable_x_mesh()
            .disable_y_mesh()
            .disable_x_axis()
            .y_labels(N_Y_TICKS)
            .y_label_formatter(&vfmt)
            .y_desc(&self.color_label)
            .label_style((FAMILY, TICK_PX).into_font())
            .axis_desc_style((FAMILY, DESC_PX).into_font())
            .axis_style(BLACK.stroke_width(1))
            .draw()
            .ds()?;
        const STEPS: usize = 128;
        cb.draw_series((0..STEPS).map(|k| {
            let a = v.0 + (v.1 - v.0) * k as f64 / STEPS as f64;
            let b = v.0 + (v.1 - v.0) * (k + 1) as f64 / STEPS as f64;
            Rectangle::new(
                [(0.0, a), (1.0, b)],
                colormap((k as f64 + 0.5) / STEPS as f64).filled(),
            )
        }))
        .ds()?;
        cb.plotting_area()
            .draw(&Rectangle::new(
                [(0.0, v.1), (1.0, v.0)],
                BLACK.stroke_width(1),
            ))
            .ds()?;
        Ok(())
    }
}
