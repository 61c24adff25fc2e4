//! The battery figures every command draws: current, voltage and SoC versus time.

use std::path::Path;

use anyhow::Result;
use sortie_energy::Trace;
use sortie_report::{Band, RefLine, Rgb, Series, TimeSeriesFigure, PALETTE};

/// One run to draw, with its legend label.
pub struct Run<'a> {
    pub label: &'a str,
    pub trace: &'a Trace,
}

/// The limits drawn on the battery figures (and shaded where the main run breaks them).
#[derive(Clone, Copy, Debug, Default)]
pub struct Limits {
    /// Pack cut-off voltage \[V\].
    pub cutoff_v: Option<f64>,
    /// SoC reserve at landing, as a fraction (as `summary.json` reports SoC).
    pub soc_reserve: Option<f64>,
    /// Time of the last point of safe return \[s\], when a later return is unsafe.
    pub last_safe_return_s: Option<f64>,
}

/// Colour of the main result (the first run), drawn last and thicker.
pub const MAIN: Rgb = PALETTE[0];
/// Colours of the other runs, in order.
const OTHERS: [Rgb; 3] = [PALETTE[1], PALETTE[2], PALETTE[4]];
/// Colour of the open-circuit voltage.
const V_OC: Rgb = PALETTE[7];
/// Shading of the intervals where a limit is broken.
pub const VIOLATION: Rgb = Rgb(214, 39, 40);
/// Colours of the violation marks on the path figures, in order (clear of viridis).
pub const MARKS: [Rgb; 4] = [VIOLATION, PALETTE[1], PALETTE[6], PALETTE[5]];
/// Colour of the last point of safe return (line and mark).
pub const LAST_SAFE_RETURN: Rgb = Rgb(0, 0, 0);

/// A figure title: what is drawn, then the subject (e.g. `delivery-far (quad-4s2p)`).
pub fn title(what: &str, subject: &str) -> String {
    if subject.is_empty() {
        what.to_string()
    } else {
        format!("{what} — {subject}")
    }
}

/// A constraint's readable name (`battery_voltage` → "battery voltage below cut-off").
pub fn constraint_name(key: &str) -> String {
    match key {
        "battery_voltage" => "battery voltage below cut-off".into(),
        "soc_reserve" => "SoC below reserve".into(),
        "esc_duty" => "ESC duty above limit".into(),
        "rotor_thrust_max" => "rotor thrust above its maximum".into(),
        "rotor_thrust_min" => "rotor thrust below its minimum".into(),
        "tilt" => "tilt above limit".into(),
        "speed" => "speed above limit".into(),
        "acceleration" => "acceleration above limit".into(),
        "mission_complete" => "mission not completed".into(),
        "endurance_laps" => "too few laps".into(),
        other => other.replace('_', " "),
    }
}

/// The intervals `[t_first, t_after_last]` of consecutive steps where `bad(value)`.
pub fn intervals(t_s: &[f64], values: &[f64], bad: impl Fn(f64) -> bool) -> Vec<(f64, f64)> {
    let n = t_s.len().min(values.len());
    let mut out = Vec::new();
    let mut start = None;
    // A final `false` closes an interval still open at the end.
    let flags = values[..n]
        .iter()
        .map(|&v| bad(v))
        .chain(std::iter::once(false));
    for (k, here) in flags.enumerate() {
        match (here, start) {
            (true, None) => start = Some(k),
            (false, Some(s)) => {
                // The interval lasts until the next step begins (or the last step).
                let end = t_s.get(k).copied().unwrap_or(t_s[n - 1]);
                out.push((t_s[s], end));
                start = None;
            }
            _ => {}
        }
    }
    out
}

fn style(k: usize, n: usize, s: Series) -> Series {
    if k == 0 {
        let s = s.color(MAIN);
        if n > 1 {
            s.width(3)
        } else {
            s
        }
    } else {
        s.color(OTHERS[(k - 1) % OTHERS.len()])
    }
}

/// `what` for a single run, `what, label` when several runs are compared.
fn label(run: &Run<'_>, n: usize, what: &str) -> String {
    if run.label.is_empty() {
        what.to_string()
    } else if n == 1 {
        format!("{what} ({})", run.label)
    } else {
        format!("{what}, {}", run.label)
    }
}

/// Writes `current`, `voltage` and `soc` (PNG and SVG) into `dir`.
///
/// `runs[0]` is the main result: drawn last (on top), in [`MAIN`], thicker when there
/// are baselines. The voltage figure shades where it is below the cut-off, the SoC
/// figure (a fraction, as in `summary.json`) where it is below the reserve.
pub fn battery(dir: &Path, subject: &str, runs: &[Run<'_>], limits: Limits) -> Result<()> {
    let n = runs.len();
    // Baselines first, the main result last.
    let order: Vec<usize> = (1..n).chain((n > 0).then_some(0)).collect();

    let mut fig = TimeSeriesFigure::new(
        title("Battery current", subject),
        "time [s]",
        "battery current I_B [A]",
    );
    for &k in &order {
        let r = &runs[k];
        fig = fig.series(style(
            k,
            n,
            Series::line(label(r, n, "I_B"), r.trace.t_s.clone(), r.trace.i_b.clone()),
        ));
    }
    fig.write(dir, "current")?;

    let mut fig =
        TimeSeriesFigure::new(title("Battery voltage", subject), "time [s]", "voltage [V]");
    if let Some(r) = runs.first() {
        fig = fig.series(
            Series::line(
                label(r, n, "V_OC open circuit"),
                r.trace.t_s.clone(),
                r.trace.v_oc.clone(),
            )
            .color(V_OC)
            .dashed(),
        );
    }
    for &k in &order {
        let r = &runs[k];
        fig = fig.series(style(
            k,
            n,
            Series::line(
                label(r, n, "V_B terminal"),
                r.trace.t_s.clone(),
                r.trace.v_b.clone(),
            ),
        ));
    }
    if let Some(v) = limits.cutoff_v {
        fig = fig.reference_line(RefLine::horizontal(v, format!("cut-off {v:.2} V")));
        if let Some(r) = runs.first() {
            for (a, b) in intervals(&r.trace.t_s, &r.trace.v_b, |x| x < v) {
                fig = fig.band(Band::x(a, b, label(r, n, "V_B below cut-off")).color(VIOLATION));
            }
        }
    }
    if let Some(t) = limits.last_safe_return_s {
        fig = fig.reference_line(last_safe_line(t));
    }
    fig.write(dir, "voltage")?;

    let mut fig = TimeSeriesFigure::new(
        title("State of charge", subject),
        "time [s]",
        "state of charge [-]",
    );
    for &k in &order {
        let r = &runs[k];
        fig = fig.series(style(
            k,
            n,
            Series::line(label(r, n, "SoC"), r.trace.t_s.clone(), r.trace.soc.clone()),
        ));
    }
    if let Some(q) = limits.soc_reserve {
        fig = fig.reference_line(RefLine::horizontal(q, format!("reserve {q:.2}")));
        if let Some(r) = runs.first() {
            for (a, b) in intervals(&r.trace.t_s, &r.trace.soc, |x| x < q) {
                fig = fig.band(Band::x(a, b, label(r, n, "SoC below reserve")).color(VIOLATION));
            }
        }
    }
    if let Some(t) = limits.last_safe_return_s {
        fig = fig.reference_line(last_safe_line(t));
    }
    fig.write(dir, "soc")?;
    Ok(())
}

/// The vertical line at the last point of safe return.
fn last_safe_line(t_s: f64) -> RefLine {
    RefLine::vertical(t_s, format!("last safe return, t = {t_s:.1} s")).color(LAST_SAFE_RETURN)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn trace(t: &[f64], v_b: &[f64], soc: &[f64]) -> Trace {
        let mut tr = Trace::with_capacity(4, t.len());
        tr.t_s = t.to_vec();
        tr.v_b = v_b.to_vec();
        tr.v_oc = v_b.iter().map(|v| v + 0.5).collect();
        tr.i_b = vec![20.0; t.len()];
        tr.soc = soc.to_vec();
        tr
    }

    fn hex(c: Rgb) -> String {
        format!("#{:02X}{:02X}{:02X}", c.0, c.1, c.2)
    }

    #[test]
    fn intervals_cover_each_run_of_bad_steps_until_the_next_step() {
        let t = [0.0, 1.0, 2.0, 3.0, 4.0, 5.0];
        let v = [15.0, 13.0, 12.9, 15.0, 13.0, 12.0];
        assert_eq!(
            intervals(&t, &v, |x| x < 13.2),
            vec![(1.0, 3.0), (4.0, 5.0)]
        );
        assert!(intervals(&t, &v, |x| x < 0.0).is_empty());
    }

    #[test]
    fn the_main_run_is_drawn_last_and_violations_are_shaded() {
        let dir = tempfile::tempdir().unwrap();
        let t: Vec<f64> = (0..100).map(f64::from).collect();
        let main_v: Vec<f64> = t.iter().map(|s| 16.0 - 0.04 * s).collect(); // < 13.2 from 70 s
        let base_v: Vec<f64> = t.iter().map(|s| 16.5 - 0.02 * s).collect();
        let soc: Vec<f64> = t.iter().map(|s| 1.0 - 0.009 * s).collect(); // < 0.2 from 89 s
        let main = trace(&t, &main_v, &soc);
        let base = trace(&t, &base_v, &soc);
        battery(
            dir.path(),
            "delivery-far (quad-4s2p)",
            &[
                Run {
                    label: "optimized",
                    trace: &main,
                },
                Run {
                    label: "best constant speed",
                    trace: &base,
                },
            ],
            Limits {
                cutoff_v: Some(13.2),
                soc_reserve: Some(0.2),
                last_safe_return_s: Some(42.0),
            },
        )
        .unwrap();
        let main_c = format!("stroke=\"{}\"", hex(MAIN));
        let base_c = format!("stroke=\"{}\"", hex(OTHERS[0]));
        for stem in ["current", "voltage", "soc"] {
            let svg = std::fs::read_to_string(dir.path().join(format!("{stem}.svg"))).unwrap();
            // Series are drawn in order, then the legend: the main run's first line
            // comes after the baseline's.
            let first_main = svg.find(&main_c).expect("main run drawn");
            let first_base = svg.find(&base_c).expect("baseline drawn");
            assert!(first_main > first_base, "{stem}: main run not drawn last");
            assert!(svg.contains("delivery-far (quad-4s2p)"), "{stem}: title");
            assert!(
                !svg.contains("v_b") && !svg.contains("i_b"),
                "{stem}: raw key"
            );
        }
        let svg = std::fs::read_to_string(dir.path().join("voltage.svg")).unwrap();
        assert!(svg.contains("cut-off 13.20 V"));
        assert!(svg.contains("V_B below cut-off, optimized"));
        let svg = std::fs::read_to_string(dir.path().join("soc.svg")).unwrap();
        assert!(svg.contains("reserve 0.20"));
        assert!(svg.contains("SoC below reserve, optimized"));
        assert!(svg.contains("state of charge [-]"));
        assert!(svg.contains("last safe return, t = 42.0 s"));
    }
}
