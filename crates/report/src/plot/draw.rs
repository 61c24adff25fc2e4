//! Drawing the parts of an x–y chart: layers, reference lines, bands, note, mesh, frame,
//! legend.

use super::*;

pub(super) fn draw_layers<'a, DB: DrawingBackend + 'a>(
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

pub(super) struct RefDraw {
    pub(super) horizontal: bool,
    pub(super) value: f64,
    pub(super) label: String,
    pub(super) color: RGBColor,
}

/// Whether a vertical line at `value` stands in the right 15 % of the x range `x`.
fn near_right(value: f64, x: (f64, f64)) -> bool {
    (value - x.0) / (x.1 - x.0) > 0.85
}

/// Rows of labels under the top of the plot that vertical reference lines may use.
const REF_LABEL_ROWS: usize = 3;

pub(super) fn draw_refs<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart2d<'a, DB>,
    refs: &[RefDraw],
    x: (f64, f64),
    y: (f64, f64),
    labels: bool,
) -> DResult {
    // Vertical lines' labels already drawn: per row under the top, their pixel spans.
    let mut rows: Vec<Vec<(i32, i32)>> = vec![Vec::new(); REF_LABEL_ROWS];
    for r in refs {
        if labels {
            if r.label.is_empty() {
                continue;
            }
            let (tw, th) = (FAMILY, REF_PX)
                .into_font()
                .box_size(&r.label)
                .unwrap_or((r.label.len() as u32 * 8, REF_PX));
            let (tw, th) = (tw as i32, th as i32);
            // A vertical line's label goes in the first row where it overlaps no other
            // label; a line with none free keeps no label (its line is still drawn).
            let mut row = 0;
            if !r.horizontal {
                let px = chart.plotting_area().map_coordinate(&(r.value, y.1)).0;
                let span = if near_right(r.value, x) {
                    (px - tw - 8, px - 3)
                } else {
                    (px + 3, px + tw + 8)
                };
                let free = |drawn: &Vec<(i32, i32)>| {
                    drawn.iter().all(|&(a, b)| span.1 + 2 < a || b + 2 < span.0)
                };
                let Some(k) = rows.iter().position(free) else {
                    continue;
                };
                rows[k].push(span);
                row = k as i32;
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
                // Near the right edge the label goes left of its line, inside the plot.
                let ypos = y.1 - (y.1 - y.0) * 0.02;
                let (dx, hpos) = if near_right(r.value, x) {
                    (-5, HPos::Right)
                } else {
                    (5, HPos::Left)
                };
                EmptyElement::at((r.value, ypos))
                    + Text::new(
                        r.label.clone(),
                        (dx, row * (th + 4)),
                        font.pos(Pos::new(hpos, VPos::Top)),
                    )
            };
            let bg = if r.horizontal {
                let near_top = (r.value - y.0) / (y.1 - y.0) > 0.93;
                let xpos = x.0 + (x.1 - x.0) * 0.01;
                let (top, bottom) = if near_top { (3, 6 + th) } else { (-6 - th, -3) };
                EmptyElement::at((xpos, r.value))
                    + Rectangle::new([(-2, top), (tw + 3, bottom)], WHITE.mix(0.8).filled())
            } else {
                let ypos = y.1 - (y.1 - y.0) * 0.02;
                let (left, right) = if near_right(r.value, x) {
                    (-tw - 8, -3)
                } else {
                    (3, tw + 8)
                };
                let dy = row * (th + 4);
                EmptyElement::at((r.value, ypos))
                    + Rectangle::new(
                        [(left, dy - 1), (right, dy + th + 2)],
                        WHITE.mix(0.8).filled(),
                    )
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
pub(super) fn draw_bands<'a, DB: DrawingBackend + 'a>(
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
pub(super) fn draw_note<'a, DB: DrawingBackend + 'a>(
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

pub(super) fn draw_mesh<'a, DB: DrawingBackend + 'a>(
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

pub(super) fn draw_frame<'a, DB: DrawingBackend + 'a>(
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

pub(super) fn draw_legend<'a, DB: DrawingBackend + 'a>(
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
