//! Text layout: tick-label formats and widths, title size.

use super::*;

/// Tick-label formatting: as many decimals as the tick step needs.
pub(super) struct TickFmt {
    pub(super) decimals: usize,
    pub(super) step: f64,
    pub(super) sci: bool,
}

impl TickFmt {
    pub(super) fn new((lo, hi): (f64, f64), max_ticks: usize) -> Self {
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

    pub(super) fn format(&self, v: f64) -> String {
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

pub(super) fn text_width(text: &str, px: u32) -> u32 {
    (FAMILY, px)
        .into_font()
        .box_size(text)
        .map(|(w, _)| w)
        .unwrap_or(text.chars().count() as u32 * px * 6 / 10)
}

/// Widest tick label of the (approximate) ticks of `range`.
pub(super) fn tick_label_width(range: (f64, f64), fmt: &TickFmt) -> u32 {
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

pub(super) fn y_area_for(range: (f64, f64), fmt: &TickFmt) -> u32 {
    tick_label_width(range, fmt) + DESC_PX + 18
}

/// The title's font size: [`TITLE_PX`], smaller (down to 14 px) if the title would
/// be wider than the figure.
pub(super) fn title_px(title: &str, width: u32) -> u32 {
    let room = width.saturating_sub(2 * MARGIN);
    let mut px = TITLE_PX;
    while px > 14 && text_width(title, px) > room {
        px -= 1;
    }
    px
}
