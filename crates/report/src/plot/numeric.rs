//! Numeric helpers: decimation, histogram bins, empirical CDF, data ranges.

use super::*;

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

pub(super) fn extent(it: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    it.filter(|v| v.is_finite()).fold(None, |acc, v| match acc {
        None => Some((v, v)),
        Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
    })
}

pub(super) fn merge(a: Option<(f64, f64)>, b: Option<(f64, f64)>) -> Option<(f64, f64)> {
    match (a, b) {
        (Some(a), Some(b)) => Some((a.0.min(b.0), a.1.max(b.1))),
        (a, None) => a,
        (None, b) => b,
    }
}

pub(super) fn pad_of_constant(v: f64) -> f64 {
    if v == 0.0 {
        1.0
    } else {
        v.abs() * 0.1
    }
}

/// A drawable range: padded by `frac` of the span, never empty or degenerate.
pub(super) fn padded(ext: Option<(f64, f64)>, frac: f64) -> (f64, f64) {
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

pub(super) fn check_range(r: Option<(f64, f64)>, what: &str) -> Result<()> {
    if let Some((lo, hi)) = r {
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err(ReportError::InvalidPlot(format!(
                "{what} range ({lo}, {hi}) must be finite with min < max"
            )));
        }
    }
    Ok(())
}
