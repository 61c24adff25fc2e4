//! Polyline geometry on the plotting area: finite runs, clipping, pixel de-duplication,
//! legend placement.

use super::*;

pub(super) fn split_finite(xs: &[f64], ys: &[f64]) -> Vec<(usize, usize)> {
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
pub(super) fn clip_polyline(
    run: &[(f64, f64)],
    x: (f64, f64),
    y: (f64, f64),
) -> Vec<Vec<(f64, f64)>> {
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
pub(super) fn split_sharp(run: Vec<(f64, f64)>, sx: f64, sy: f64) -> Vec<Vec<(f64, f64)>> {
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

pub(super) fn dedupe_pixels(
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

pub(super) fn legend_position(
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
