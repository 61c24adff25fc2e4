use std::path::Path;

use sortie_report::{
    decimate_min_max, empirical_cdf, histogram_bins, Band, CdfFigure, HistogramFigure, Legend,
    MarkerShape, PathFigure, PlotFiles, RefLine, Rgb, Series, TimeSeriesFigure, XyFigure,
};

/// Width and height from the PNG IHDR chunk.
fn png_size(path: &Path) -> (u32, u32) {
    let b = std::fs::read(path).unwrap();
    assert!(b.len() > 1000, "{} is suspiciously small", path.display());
    assert_eq!(&b[..8], b"\x89PNG\r\n\x1a\n");
    assert_eq!(&b[12..16], b"IHDR");
    let w = u32::from_be_bytes([b[16], b[17], b[18], b[19]]);
    let h = u32::from_be_bytes([b[20], b[21], b[22], b[23]]);
    (w, h)
}

fn check(files: &PlotFiles, size: (u32, u32), title: &str) {
    assert_eq!(png_size(&files.png), size);
    let svg = std::fs::read_to_string(&files.svg).unwrap();
    assert!(svg.starts_with("<svg"), "{}", &svg[..50.min(svg.len())]);
    assert!(svg.contains(title), "title `{title}` missing from SVG");
    assert!(svg.contains(&format!("width=\"{}\"", size.0)));
}

fn wave(n: usize) -> (Vec<f64>, Vec<f64>) {
    let t: Vec<f64> = (0..n).map(|i| i as f64 * 0.01).collect();
    let y = t.iter().map(|&s| 20.0 + 5.0 * (s * 0.7).sin()).collect();
    (t, y)
}

#[test]
fn time_series_dual_axis_with_reference_lines() {
    let dir = tempfile::tempdir().unwrap();
    let (t, i) = wave(5000);
    let soc: Vec<f64> = t.iter().map(|s| 1.0 - s / 60.0).collect();
    let files = TimeSeriesFigure::new("Current and SoC", "time [s]", "current [A]")
        .series(Series::line("battery current", t.clone(), i))
        .right_axis("state of charge [-]")
        .right_series(Series::line("SoC", t, soc).dashed())
        .right_range(0.0, 1.0)
        .reference_line(RefLine::horizontal(0.2, "reserve").on_right_axis())
        .reference_line(RefLine::vertical(30.0, "landing").color(Rgb(200, 0, 0)))
        .write(dir.path(), "current_soc")
        .unwrap();
    check(&files, (1200, 700), "Current and SoC");
    let svg = std::fs::read_to_string(&files.svg).unwrap();
    for text in [
        "reserve",
        "landing",
        "state of charge [-]",
        "battery current",
        "SoC",
    ] {
        assert!(svg.contains(text), "{text}");
    }
}

#[test]
fn xy_figure_with_diagonal_and_custom_size() {
    let dir = tempfile::tempdir().unwrap();
    let files = XyFigure::new("Predicted vs measured", "measured [rpm]", "predicted [rpm]")
        .series(Series::markers(
            "flights",
            vec![5000.0, 6000.0, 7000.0],
            vec![5100.0, 5900.0, 7200.0],
        ))
        .series(Series::line("fit", vec![5000.0, 7000.0], vec![5050.0, 7100.0]).color(Rgb(0, 0, 0)))
        .diagonal()
        .legend(Legend::LowerRight)
        .size(800, 800)
        .write(dir.path(), "pred")
        .unwrap();
    check(&files, (800, 800), "Predicted vs measured");
    assert!(std::fs::read_to_string(&files.svg)
        .unwrap()
        .contains("y = x"));
}

#[test]
fn path_histogram_and_cdf_figures() {
    let dir = tempfile::tempdir().unwrap();
    let n = 2000;
    let xs: Vec<f64> = (0..n).map(|k| (k as f64 * 0.01).cos() * 50.0).collect();
    let ys: Vec<f64> = (0..n).map(|k| (k as f64 * 0.01).sin() * 30.0).collect();
    let c: Vec<f64> = (0..n).map(|k| 20.0 + (k % 100) as f64 * 0.1).collect();
    let files = PathFigure::new("Path from above", "x [m]", "y [m]", "battery current [A]")
        .path(xs.clone(), ys.clone(), c.clone())
        .write(dir.path(), "path")
        .unwrap();
    check(&files, (1200, 700), "Path from above");
    assert!(std::fs::read_to_string(&files.svg)
        .unwrap()
        .contains("battery current [A]"));
    let files = PathFigure::new("Side view", "x [m]", "z [m]", "current [A]")
        .path(xs, ys, c)
        .equal_aspect(false)
        .value_range(0.0, 40.0)
        .write(dir.path(), "path_side")
        .unwrap();
    check(&files, (1200, 700), "Side view");

    let times: Vec<f64> = (0..500)
        .map(|k| 12.0 + ((k * 37) % 100) as f64 / 25.0)
        .collect();
    let files = HistogramFigure::new("Flight time histogram", "flight time [min]", times.clone())
        .bins(12)
        .reference_line(RefLine::vertical(13.0, "mission"))
        .write(dir.path(), "hist")
        .unwrap();
    check(&files, (1200, 700), "Flight time histogram");
    let files = CdfFigure::new("Flight time CDF", "flight time [min]")
        .sample("nominal", &times)
        .sample("cold", &times.iter().map(|t| t - 1.0).collect::<Vec<_>>())
        .write(dir.path(), "cdf")
        .unwrap();
    check(&files, (1200, 700), "Flight time CDF");
}

#[test]
fn degenerate_inputs_do_not_panic() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cases: Vec<(&str, Vec<f64>, Vec<f64>)> = vec![
        ("empty", vec![], vec![]),
        ("one point", vec![3.0], vec![7.0]),
        ("constant", vec![0.0, 1.0, 2.0], vec![5.0; 3]),
        ("zero", vec![0.0; 3], vec![0.0; 3]),
        ("all nan", vec![f64::NAN; 4], vec![f64::NAN; 4]),
        (
            "gaps",
            vec![0.0, 1.0, f64::NAN, 3.0, 4.0, f64::INFINITY],
            vec![1.0, f64::NAN, 2.0, 3.0, -1.0, 2.0],
        ),
        ("huge", vec![0.0, 1.0], vec![1e300, -1e300]),
        ("tiny", vec![0.0, 1e-12], vec![1e-15, 2e-15]),
    ];
    for (k, (name, xs, ys)) in cases.into_iter().enumerate() {
        let title = format!("case {name}");
        let f = TimeSeriesFigure::new(&title, "t [s]", "y [-]")
            .series(Series::line(name, xs.clone(), ys.clone()))
            .right_series(Series::line("r", xs.clone(), ys.clone()))
            .reference_line(RefLine::horizontal(0.5, "ref"))
            .write(d, &format!("ts{k}"))
            .unwrap();
        check(&f, (1200, 700), &title);
        let f = XyFigure::new(&title, "x", "y")
            .series(Series::markers(name, xs.clone(), ys.clone()))
            .diagonal()
            .write(d, &format!("xy{k}"))
            .unwrap();
        check(&f, (1200, 700), &title);
        let vals = ys.clone();
        let f = PathFigure::new(&title, "x", "y", "c")
            .path(xs.clone(), ys.clone(), vals)
            .write(d, &format!("path{k}"))
            .unwrap();
        check(&f, (1200, 700), &title);
        let f = HistogramFigure::new(&title, "x", ys.clone())
            .write(d, &format!("hist{k}"))
            .unwrap();
        check(&f, (1200, 700), &title);
        let f = CdfFigure::new(&title, "x")
            .sample(name, &ys)
            .write(d, &format!("cdf{k}"))
            .unwrap();
        check(&f, (1200, 700), &title);
    }
    // An empty figure with no series at all.
    let f = TimeSeriesFigure::new("nothing", "t", "y")
        .write(d, "nothing")
        .unwrap();
    check(&f, (1200, 700), "nothing");
}

#[test]
fn bad_inputs_are_errors_not_panics() {
    let dir = tempfile::tempdir().unwrap();
    let err = TimeSeriesFigure::new("t", "x", "y")
        .series(Series::line("short", vec![1.0, 2.0], vec![1.0]))
        .write(dir.path(), "bad")
        .unwrap_err()
        .to_string();
    assert!(err.contains("short") && err.contains("2 x values"), "{err}");
    assert!(PathFigure::new("p", "x", "y", "c")
        .path(vec![1.0], vec![1.0, 2.0], vec![1.0])
        .write(dir.path(), "bad")
        .is_err());
    assert!(XyFigure::new("t", "x", "y")
        .y_range(1.0, 1.0)
        .write(dir.path(), "bad")
        .is_err());
    assert!(XyFigure::new("t", "x", "y")
        .write(dir.path(), "a/b")
        .is_err());
    assert!(XyFigure::new("t", "x", "y")
        .size(10, 10)
        .write(dir.path(), "small")
        .is_err());
}

#[test]
fn output_is_deterministic() {
    let a = tempfile::tempdir().unwrap();
    let b = tempfile::tempdir().unwrap();
    let (t, y) = wave(3000);
    let fig = TimeSeriesFigure::new("Det", "t [s]", "y")
        .series(Series::line("y", t.clone(), y.clone()))
        .reference_line(RefLine::horizontal(21.0, "cutoff 21"));
    let fa = fig.write(a.path(), "f").unwrap();
    let fb = fig.write(b.path(), "f").unwrap();
    assert_eq!(
        std::fs::read(&fa.svg).unwrap(),
        std::fs::read(&fb.svg).unwrap()
    );
    assert_eq!(
        std::fs::read(&fa.png).unwrap(),
        std::fs::read(&fb.png).unwrap()
    );
    let p = PathFigure::new("P", "x", "y", "c").path(t.clone(), y.clone(), y);
    let pa = p.write(a.path(), "p").unwrap();
    let pb = p.write(b.path(), "p").unwrap();
    assert_eq!(
        std::fs::read(&pa.svg).unwrap(),
        std::fs::read(&pb.svg).unwrap()
    );
    assert_eq!(
        std::fs::read(&pa.png).unwrap(),
        std::fs::read(&pb.png).unwrap()
    );
}

/// xorshift, deterministic noise.
fn noise(n: usize) -> Vec<f64> {
    let mut s = 0x9e37_79b9_7f4a_7c15u64;
    (0..n)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        })
        .collect()
}

#[test]
fn decimation_keeps_global_min_and_max_and_order() {
    for &(n, buckets) in &[
        (1usize, 10usize),
        (2, 1),
        (1000, 7),
        (100_000, 1000),
        (10, 1000),
    ] {
        let xs: Vec<f64> = (0..n).map(|i| i as f64).collect();
        let mut ys = noise(n);
        if n > 10 {
            ys[n / 3] = 10.0; // a lone spike
            ys[2 * n / 3] = -10.0;
        }
        let out = decimate_min_max(&xs, &ys, (0.0, n as f64), buckets);
        let max = ys.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let min = ys.iter().cloned().fold(f64::INFINITY, f64::min);
        assert!(out.iter().any(|p| p.1 == max), "n={n}");
        assert!(out.iter().any(|p| p.1 == min), "n={n}");
        assert!(
            out.len() <= 4 * (buckets + 1) && out.len() <= n,
            "n={n} -> {}",
            out.len()
        );
        assert!(out.windows(2).all(|w| w[0].0 < w[1].0), "order kept");
        assert_eq!(
            out.first().map(|p| p.0),
            xs.first().copied(),
            "first point kept"
        );
        assert_eq!(
            out.last().map(|p| p.0),
            xs.last().copied(),
            "last point kept"
        );
    }
    // Non-finite points are dropped, everything else works.
    let out = decimate_min_max(
        &[0.0, f64::NAN, 2.0],
        &[1.0, 2.0, f64::INFINITY],
        (0.0, 2.0),
        2,
    );
    assert_eq!(out, vec![(0.0, 1.0)]);
    assert!(decimate_min_max(&[], &[], (0.0, 1.0), 10).is_empty());
    // Degenerate range: everything in one bucket.
    let out = decimate_min_max(
        &[1.0, 1.0, 1.0, 1.0, 1.0],
        &[3.0, 1.0, 5.0, 2.0, 4.0],
        (1.0, 1.0),
        10,
    );
    assert_eq!(out, vec![(1.0, 3.0), (1.0, 1.0), (1.0, 5.0), (1.0, 4.0)]);
}

#[test]
fn histogram_and_cdf_helpers() {
    let bins = histogram_bins(&[0.0, 1.0, 2.0, 3.0, 4.0, f64::NAN], 4);
    assert_eq!(bins.len(), 4);
    assert_eq!(
        bins.iter().map(|b| b.count).collect::<Vec<_>>(),
        [1, 1, 1, 2]
    );
    assert_eq!((bins[0].lo, bins[3].hi), (0.0, 4.0));
    let one = histogram_bins(&[5.0, 5.0], 10);
    assert_eq!(one.len(), 1);
    assert_eq!(one[0].count, 2);
    assert!(one[0].lo < 5.0 && one[0].hi > 5.0);
    assert!(histogram_bins(&[], 3).is_empty());
    let (xs, ps) = empirical_cdf(&[3.0, 1.0, f64::NAN, 2.0]);
    assert_eq!(xs, [1.0, 2.0, 3.0]);
    assert_eq!(ps, [1.0 / 3.0, 2.0 / 3.0, 1.0]);
}

#[test]
fn a_million_points_render_quickly() {
    let dir = tempfile::tempdir().unwrap();
    let n = 1_000_000;
    let t: Vec<f64> = (0..n).map(|i| i as f64 * 1e-3).collect();
    let nz = noise(n);
    let y: Vec<f64> = t
        .iter()
        .zip(&nz)
        .map(|(s, e)| 20.0 + (s * 0.01).sin() + e)
        .collect();
    let soc: Vec<f64> = t.iter().map(|s| 1.0 - s / 2000.0).collect();
    let f = TimeSeriesFigure::new("Long flight", "time [s]", "current [A]")
        .series(Series::line("current", t.clone(), y.clone()))
        .right_series(Series::line("SoC", t.clone(), soc))
        .write(dir.path(), "long")
        .unwrap();
    let p = PathFigure::new("Long path", "x [m]", "y [m]", "current [A]")
        .path(
            t.iter().map(|s| (s * 0.01).cos()).collect::<Vec<_>>(),
            t.iter().map(|s| (s * 0.01).sin()).collect::<Vec<_>>(),
            y,
        )
        .write(dir.path(), "long_path")
        .unwrap();
    check(&f, (1200, 700), "Long flight");
    check(&p, (1200, 700), "Long path");
    // SVG stays small because of decimation.
    assert!(std::fs::metadata(&f.svg).unwrap().len() < 2_000_000);
    assert!(std::fs::metadata(&p.svg).unwrap().len() < 2_000_000);
}

/// Whether the SVG has a `<text>` element reading exactly `text`.
fn has_text(svg: &str, text: &str) -> bool {
    svg.contains(&format!(">\n{text}\n</text>"))
}

fn svg_of(files: &PlotFiles) -> String {
    std::fs::read_to_string(&files.svg).unwrap()
}

fn stroke(c: Rgb) -> String {
    format!("stroke=\"#{:02X}{:02X}{:02X}\"", c.0, c.1, c.2)
}

fn fill(c: Rgb) -> String {
    format!("fill=\"#{:02X}{:02X}{:02X}\"", c.0, c.1, c.2)
}

/// The `<polyline …>` elements drawn in colour `c`, in document order.
fn polylines(svg: &str, c: Rgb) -> Vec<(usize, &str)> {
    let key = stroke(c);
    svg.match_indices("<polyline")
        .map(|(i, _)| (i, &svg[i..i + svg[i..].find("/>").unwrap()]))
        .filter(|(_, el)| el.contains(&key))
        .collect()
}

#[test]
fn series_are_drawn_in_the_order_added_and_the_emphasised_one_is_wider() {
    let dir = tempfile::tempdir().unwrap();
    let s: Vec<f64> = (0..200).map(|i| i as f64).collect();
    let base: Vec<f64> = s.iter().map(|x| 5.0 + (x * 0.05).sin()).collect();
    let main: Vec<f64> = base.iter().map(|v| v + 0.01).collect(); // on top of the baseline
    let (orange, blue) = (Rgb(255, 127, 14), Rgb(31, 119, 180));
    let files = XyFigure::new("Speed along the path", "path length s [m]", "speed [m/s]")
        .series(Series::line("baseline", s.clone(), base).color(orange))
        .series(Series::line("optimized", s, main).color(blue).width(3))
        .write(dir.path(), "speed")
        .unwrap();
    let svg = svg_of(&files);
    let b = polylines(&svg, orange);
    let m = polylines(&svg, blue);
    assert!(!b.is_empty() && !m.is_empty(), "both series drawn");
    // The data lines (the first of each colour; legend swatches come at the end).
    assert!(
        m[0].0 > b[0].0,
        "optimized must be drawn after the baseline"
    );
    assert!(m[0].1.contains("stroke-width=\"3\""), "{}", m[0].1);
    assert!(b[0].1.contains("stroke-width=\"2\""), "{}", b[0].1);
    for label in ["baseline", "optimized"] {
        assert!(has_text(&svg, label), "legend entry {label}");
    }
}

#[test]
fn a_note_is_written_into_an_otherwise_empty_figure() {
    let dir = tempfile::tempdir().unwrap();
    let files = TimeSeriesFigure::new("Charge per SCP iteration", "SCP iteration", "charge [Ah]")
        .x_range(0.0, 1.0)
        .reference_line(RefLine::horizontal(2.8547, "optimized 2.8547 Ah"))
        .note("no iteration needed: converged\nthe starting profile is the result")
        .write(dir.path(), "scp")
        .unwrap();
    let svg = svg_of(&files);
    assert!(svg.contains("no iteration needed: converged"));
    assert!(svg.contains("the starting profile is the result"));
    assert!(svg.contains("optimized 2.8547 Ah"));
    // The y axis is around the reference value, not the −0.4…0.4 of a lone dot at 0.
    assert!(["2.85", "2.855", "2.86"].iter().any(|t| has_text(&svg, t)));
    assert!(!has_text(&svg, "-0.4"), "no lone-dot −0.4…0.4 axis");
}

#[test]
fn closed_path_start_marker_is_drawn_after_and_inside_the_end_marker() {
    let dir = tempfile::tempdir().unwrap();
    let n = 400;
    let a: Vec<f64> = (0..=n)
        .map(|k| k as f64 / n as f64 * std::f64::consts::TAU)
        .collect();
    let x: Vec<f64> = a.iter().map(|t| 20.0 * t.sin()).collect();
    let y: Vec<f64> = a.iter().map(|t| 10.0 * (2.0 * t).sin()).collect();
    let v: Vec<f64> = a.iter().map(|t| 10.0 + t.cos()).collect();
    let files = PathFigure::new(
        "Path from above",
        "x east [m]",
        "y north [m]",
        "current [A]",
    )
    .path(x, y, v)
    .mark(
        "battery voltage below cut-off from t = 5.0 s",
        20.0,
        0.0,
        Rgb(214, 39, 40),
    )
    .write(dir.path(), "path")
    .unwrap();
    let svg = svg_of(&files);
    let circles: Vec<&str> = svg
        .match_indices("<circle")
        .map(|(i, _)| &svg[i..i + svg[i..].find("/>").unwrap()])
        .collect();
    let end = circles
        .iter()
        .position(|c| c.contains(&stroke(Rgb(214, 39, 40))) && c.contains("r=\"10\""))
        .expect("end ring");
    let start = circles
        .iter()
        .position(|c| c.contains(&fill(Rgb(0, 0, 0))) && c.contains("r=\"5\""))
        .expect("start dot");
    assert!(
        start > end,
        "start must be drawn after (over) the end marker"
    );
    let centre = |c: &str| {
        let attr = |k: &str| {
            let i = c.find(&format!("{k}=\"")).unwrap() + k.len() + 2;
            c[i..i + c[i..].find('"').unwrap()].parse::<f64>().unwrap()
        };
        (attr("cx"), attr("cy"))
    };
    assert_eq!(centre(circles[start]), centre(circles[end]), "closed path");
    for label in [
        "start",
        "end",
        "battery voltage below cut-off from t = 5.0 s",
    ] {
        assert!(has_text(&svg, label), "legend entry {label}");
    }
}

#[test]
fn bands_shade_intervals_with_one_legend_entry_per_label() {
    let dir = tempfile::tempdir().unwrap();
    let (t, v) = wave(3000);
    let files = TimeSeriesFigure::new("Battery voltage", "time [s]", "voltage [V]")
        .series(Series::line("V_B terminal", t, v))
        .reference_line(RefLine::horizontal(17.0, "cut-off 17.00 V"))
        .band(Band::x(5.0, 8.0, "V_B below cut-off"))
        .band(Band::x(20.0, 24.0, "V_B below cut-off"))
        .write(dir.path(), "voltage")
        .unwrap();
    let svg = svg_of(&files);
    assert_eq!(
        svg.matches(">\nV_B below cut-off\n</text>").count(),
        1,
        "one legend entry"
    );
    let red = fill(Rgb(214, 39, 40));
    // Two shaded intervals plus the legend swatch.
    let shaded = svg
        .match_indices("<rect")
        .filter(|(i, _)| svg[*i..*i + svg[*i..].find("/>").unwrap()].contains(&red))
        .count();
    assert_eq!(shaded, 3);
    // Drawn under the data: the first band comes before the series' line.
    let first_band = svg.find(&red).unwrap();
    let line = polylines(&svg, PALETTE_0)[0].0;
    assert!(first_band < line);
}

const PALETTE_0: Rgb = Rgb(31, 119, 180);

#[test]
fn grouped_histogram_and_marker_shapes_have_a_legend_entry_each() {
    let dir = tempfile::tempdir().unwrap();
    let a: Vec<f64> = (0..100).map(|i| 200.0 + i as f64).collect();
    let b: Vec<f64> = (0..60).map(|i| 500.0 + i as f64).collect();
    let files = HistogramFigure::grouped("Flight time per mission", "flight time [s]")
        .group("survey.toml", a.clone())
        .group("delivery.toml", b.clone())
        .bins(8)
        .write(dir.path(), "hist")
        .unwrap();
    let svg = svg_of(&files);
    for label in ["survey.toml", "delivery.toml"] {
        assert!(has_text(&svg, label), "legend entry {label}");
    }
    // Each group's bars in its own colour.
    assert!(svg.contains(&fill(PALETTE_0)));
    assert!(svg.contains(&fill(Rgb(255, 127, 14))));

    let files = XyFigure::new(
        "Flight time against payload",
        "payload [kg]",
        "flight time [s]",
    )
    .series(
        Series::markers("survey, feasible", vec![0.1, 0.2], vec![500.0, 490.0])
            .shape(MarkerShape::Circle),
    )
    .series(
        Series::markers("delivery, feasible", vec![0.1], vec![236.0]).shape(MarkerShape::Triangle),
    )
    .series(
        Series::markers("delivery, infeasible", vec![0.3], vec![236.0]).shape(MarkerShape::Square),
    )
    .series(Series::markers("hover, infeasible", vec![0.25], vec![300.0]).shape(MarkerShape::Cross))
    .write(dir.path(), "scatter")
    .unwrap();
    let svg = svg_of(&files);
    for label in [
        "survey, feasible",
        "delivery, feasible",
        "delivery, infeasible",
        "hover, infeasible",
    ] {
        assert!(has_text(&svg, label), "legend entry {label}");
    }
}

#[test]
fn a_long_title_is_set_smaller_to_fit_the_figure() {
    let dir = tempfile::tempdir().unwrap();
    let (t, y) = wave(100);
    let title = "Rotor 1 speed, measured and predicted — merged_2021-02-18-17-03-20_seg_2_bemnn.csv (neurobem-quad)";
    let files = TimeSeriesFigure::new(title, "time [s]", "rotor speed [rad/s]")
        .series(Series::line("measured", t, y))
        .write(dir.path(), "long")
        .unwrap();
    let svg = svg_of(&files);
    let i = svg.find(title).expect("title");
    let el = &svg[svg[..i].rfind("<text").unwrap()..i];
    let size: f64 = el
        .split("font-size=\"")
        .nth(1)
        .and_then(|r| r.split('"').next())
        .and_then(|v| v.parse().ok())
        .unwrap();
    // Plotters scales font sizes by 1/1.24 in SVG: 26 px is written as ~20.97.
    assert!(size < 26.0 / 1.24 - 0.5, "title font {size} not reduced");
    assert!(size >= 14.0 / 1.24 - 0.01);
}
