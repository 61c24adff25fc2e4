//! A path coloured by a scalar ([`PathFigure`]), with its colour bar.

use super::*;

/// Viridis, truncated before its palest yellow so lines stay visible on white.
pub(super) const CMAP: [(f64, Rgb); 8] = [
    (0.0, Rgb(68, 1, 84)),
    (0.14, Rgb(71, 44, 122)),
    (0.28, Rgb(59, 81, 139)),
    (0.42, Rgb(44, 113, 142)),
    (0.57, Rgb(33, 144, 141)),
    (0.71, Rgb(39, 173, 129)),
    (0.85, Rgb(92, 200, 99)),
    (1.0, Rgb(170, 220, 50)),
];

pub(super) fn colormap(t: f64) -> RGBColor {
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
    pub(super) title: String,
    pub(super) x_label: String,
    pub(super) y_label: String,
    pub(super) color_label: String,
    pub(super) xs: Vec<f64>,
    pub(super) ys: Vec<f64>,
    pub(super) values: Vec<f64>,
    pub(super) marks: Vec<(String, f64, f64, Rgb)>,
    pub(super) equal_aspect: bool,
    pub(super) value_range: Option<(f64, f64)>,
    pub(super) size: (u32, u32),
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

        let idx: Vec<usize> = (0..self.xs.len()).filter(|&i| self.drawable(i)).collect();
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
        let lines = self.colour_runs(v, sx, sy);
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
                let c = colormap((bin_of(self.values[i], v) as f64 + 0.5) / BINS as f64);
                chart
                    .draw_series([Circle::new((self.xs[i], self.ys[i]), 4, c.filled())])
                    .ds()?;
            }
        }
        let markers = self.draw_marks(&mut chart, &idx)?;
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
        self.draw_colour_bar(&bar, v, &vf, bar_labels)
    }
}

/// Colour bins of the path's polylines.
const BINS: usize = 64;

/// The colour bin of `val` in the value range `v`.
fn bin_of(val: f64, v: (f64, f64)) -> usize {
    let t = ((val - v.0) / (v.1 - v.0)).clamp(0.0, 1.0);
    ((t * BINS as f64) as usize).min(BINS - 1)
}

/// Ends the polyline `cur` (with its pending last vertex) as a line of colour bin `bin`
/// if it has two vertices or more.
fn flush_run(
    cur: &mut Vec<(f64, f64)>,
    pending: &mut Option<(f64, f64)>,
    bin: usize,
    lines: &mut Vec<(usize, Vec<(f64, f64)>)>,
) {
    if let Some(p) = pending.take() {
        cur.push(p);
    }
    if cur.len() >= 2 {
        lines.push((bin, std::mem::take(cur)));
    }
    cur.clear();
}

impl PathFigure {
    /// Point `i` has a finite position and value.
    fn drawable(&self, i: usize) -> bool {
        self.xs[i].is_finite() && self.ys[i].is_finite() && self.values[i].is_finite()
    }

    /// The path as polylines of one colour bin each (value range `v`), broken at
    /// non-finite points, with sub-pixel steps (`sx`, `sy` pixels per unit) left out.
    fn colour_runs(&self, v: (f64, f64), sx: f64, sy: f64) -> Vec<(usize, Vec<(f64, f64)>)> {
        let mut lines: Vec<(usize, Vec<(f64, f64)>)> = Vec::new();
        let mut cur: Vec<(f64, f64)> = Vec::new();
        let mut cur_bin = 0;
        let mut pending: Option<(f64, f64)> = None;
        for i in 0..self.xs.len() {
            if !self.drawable(i) {
                flush_run(&mut cur, &mut pending, cur_bin, &mut lines);
                continue;
            }
            let p = (self.xs[i], self.ys[i]);
            let b = bin_of(self.values[i], v);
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
                        flush_run(&mut cur, &mut pending, cur_bin, &mut lines);
                        cur.push(p);
                        cur_bin = b;
                    } else {
                        cur.push(p);
                        pending = None;
                    }
                }
            }
        }
        flush_run(&mut cur, &mut pending, cur_bin, &mut lines);
        lines
    }

    /// Violation (or other) marks, then the end and, last, the start marker: on a closed
    /// path the start (a small filled dot) sits visibly inside the end ring. `idx` are the
    /// drawable points. Returns their legend entries, for placing the legend.
    fn draw_marks<'a, DB: DrawingBackend + 'a>(
        &self,
        chart: &mut Chart2d<'a, DB>,
        idx: &[usize],
    ) -> std::result::Result<Vec<Layer>, DrawError> {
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
        Ok(markers)
    }

    /// The colour bar of the value range `v` (ticks `vf`, label area `bar_labels` px),
    /// aligned with the plotting area.
    fn draw_colour_bar<DB: DrawingBackend>(
        &self,
        bar: &DrawingArea<DB, Shift>,
        v: (f64, f64),
        vf: &TickFmt,
        bar_labels: u32,
    ) -> DResult {
        let vfmt = |t: &f64| vf.format(*t);
        let mut cb = ChartBuilder::on(bar)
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
