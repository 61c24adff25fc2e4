//! The shared x–y renderer every axis figure draws through.

use super::*;

pub(super) type Chart2d<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

pub(super) struct Layer {
    pub(super) label: String,
    pub(super) color: RGBColor,
    pub(super) dashed: bool,
    pub(super) mark: Mark,
    pub(super) shape: MarkerShape,
    pub(super) width: u32,
    pub(super) runs: Vec<Vec<(f64, f64)>>,
}

impl Layer {
    /// A layer that only reserves a legend entry (for sizing and placing the legend).
    pub(super) fn legend_only(label: &str) -> Self {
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
pub(super) struct BarGroup {
    pub(super) label: String,
    pub(super) color: Rgb,
    pub(super) bins: Vec<Bin>,
}

pub(super) struct XySpec<'a> {
    pub(super) title: &'a str,
    pub(super) x_label: &'a str,
    pub(super) y_label: &'a str,
    pub(super) left: &'a [Series],
    pub(super) right: Option<(&'a str, &'a [Series])>,
    pub(super) refs: &'a [RefLine],
    pub(super) bands: &'a [Band],
    pub(super) note: Option<&'a str>,
    pub(super) bars: &'a [BarGroup],
    pub(super) diagonal: bool,
    pub(super) legend: Legend,
    pub(super) x: (f64, f64),
    pub(super) y: (f64, f64),
    pub(super) y2: (f64, f64),
    pub(super) size: (u32, u32),
}

#[allow(clippy::too_many_arguments)]
pub(super) fn xy_ranges(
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

impl XySpec<'_> {
    pub(super) fn layers(&self, pixels: (u32, u32)) -> Vec<Layer> {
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

    pub(super) fn content<'a, DB: DrawingBackend + 'a>(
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
    pub(super) fn legend_layers(&self, layers: Vec<Layer>) -> Vec<Layer> {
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

    pub(super) fn ref_draws(&self) -> Vec<RefDraw> {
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
