//! Open-circuit voltage as a function of state of charge, `V_OC(SoC)` (paper §II.B).
//!
//! Two forms: the paper's 7th-degree polynomial (Table I), which as printed is *not*
//! monotone and so needs an explicit opt-in, and a measured table interpolated
//! monotonically (PCHIP after Fritsch & Carlson 1980, or linear).

use serde::{Deserialize, Serialize};

use crate::error::ParamError;

/// Whether a value is stated for one cell or for the whole pack.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Level {
    /// One cell; scaled to the pack by its series/parallel topology.
    Cell,
    /// The whole pack, used as is.
    Pack,
}

/// Interpolation between the points of an OCV table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Interpolation {
    /// Piecewise-cubic Hermite with Fritsch–Carlson slopes: smooth, and monotone
    /// wherever the data are.
    #[default]
    Pchip,
    /// Piecewise linear.
    Linear,
}

/// OCV curve as written in a vehicle file (`[battery.ocv]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum OcvConfig {
    /// `V_OC(s) = Σ c_j s^(n−j)`, coefficients highest power first (Table I's `{v_i}`).
    Polynomial {
        /// Cell or pack level.
        level: Level,
        /// Coefficients, highest power first.
        coefficients_high_first: Vec<f64>,
        /// Accept a curve that is not monotone on [0, 1] (needed for Table I's).
        #[serde(default)]
        allow_non_monotone: bool,
    },
    /// Measured points `(soc, v)`, `soc` strictly increasing from 0 to 1.
    Table {
        /// Cell or pack level.
        level: Level,
        /// State of charge, strictly increasing, first 0 and last 1.
        soc: Vec<f64>,
        /// Open-circuit voltage at each `soc` \[V\].
        v: Vec<f64>,
        /// Interpolation between points.
        #[serde(default)]
        interpolation: Interpolation,
        /// Accept a table whose voltages are not non-decreasing.
        #[serde(default)]
        allow_non_monotone: bool,
    },
}

/// A validated OCV curve, already scaled to pack level.
#[derive(Debug, Clone, PartialEq)]
pub enum Ocv {
    /// Polynomial, coefficients highest power first, pack level.
    Polynomial(Vec<f64>),
    /// Table with precomputed Hermite slopes, pack level.
    Table(OcvTable),
}

/// Monotone piecewise-cubic (or linear) table, stored as one cubic per interval in
/// powers of (s − s_i), with a bucket index over [0, 1] so that a lookup costs no
/// search and no division.
#[derive(Debug, Clone, PartialEq)]
pub struct OcvTable {
    x: Vec<f64>,
    y: Vec<f64>,
    /// `[c0, c1, c2, c3]` per interval: `V = c0 + c1·dx + c2·dx² + c3·dx³`.
    coef: Vec<[f64; 4]>,
    /// For bucket b covering [b/B, (b+1)/B): the interval that contains b/B.
    bucket: Vec<u32>,
    /// M > 0 when every knot is a multiple of 1/M (M ≤ 4096): `coef` then holds one
    /// cubic per grid cell (M + 1 of them), re-expanded exactly from its interval's
    /// cubic about the cell centre and in the cell variable (see `eval_grid`).
    grid_m: f64,
}

/// Buckets of the table index over [0, 1].
const BUCKETS: usize = 1024;

/// Points used to check a polynomial for monotonicity on [0, 1].
const MONOTONE_CHECK_POINTS: usize = 10_000;

impl OcvConfig {
    /// Validates the curve and scales it to a pack of `series` cells in series.
    ///
    /// Refuses: empty or non-finite coefficients; tables whose `soc` is not strictly
    /// increasing from 0 to 1, whose lengths differ or whose voltages are not positive;
    /// any curve that is not monotone non-decreasing on [0, 1] without
    /// `allow_non_monotone = true`; any curve that goes non-positive on [0, 1].
    pub fn build(&self, series: u32, field: &str) -> Result<Ocv, ParamError> {
        let scale = |level: Level| match level {
            Level::Cell => f64::from(series),
            Level::Pack => 1.0,
        };
        let ocv = match self {
            OcvConfig::Polynomial {
                level,
                coefficients_high_first: c,
                ..
            } => {
                let f = format!("{field}.coefficients_high_first");
                if c.is_empty() {
                    return Err(ParamError::new(f, "needs at least one coefficient"));
                }
                if let Some(i) = c.iter().position(|v| !v.is_finite()) {
                    return Err(ParamError::new(
                        format!("{f}[{i}]"),
                        "coefficient must be finite",
                    ));
                }
                let s = scale(*level);
                Ocv::Polynomial(c.iter().map(|v| v * s).collect())
            }
            OcvConfig::Table {
                level,
                soc,
                v,
                interpolation,
                ..
            } => {
                if soc.len() != v.len() {
                    return Err(ParamError::new(
                        format!("{field}.v"),
                        format!("has {} values but soc has {}", v.len(), soc.len()),
                    ));
                }
                if soc.len() < 2 {
                    return Err(ParamError::new(
                        format!("{field}.soc"),
                        "needs at least two points",
                    ));
                }
                for (i, w) in soc.windows(2).enumerate() {
                    if w[1].partial_cmp(&w[0]) != Some(std::cmp::Ordering::Greater) {
                        return Err(ParamError::new(
                            format!("{field}.soc[{}]", i + 1),
                            format!("must be strictly increasing, got {} after {}", w[1], w[0]),
                        ));
                    }
                }
                if soc[0] != 0.0 || soc[soc.len() - 1] != 1.0 {
                    return Err(ParamError::new(
                        format!("{field}.soc"),
                        format!(
                            "must span [0, 1] exactly, got [{}, {}]",
                            soc[0],
                            soc[soc.len() - 1]
                        ),
                    ));
                }
                if let Some(i) = v.iter().position(|x| !(x.is_finite() && *x > 0.0)) {
                    return Err(ParamError::new(
                        format!("{field}.v[{i}]"),
                        format!("voltage must be positive and finite, got {}", v[i]),
                    ));
                }
                let s = scale(*level);
                let y: Vec<f64> = v.iter().map(|x| x * s).collect();
                Ocv::Table(OcvTable::new(
                    soc.clone(),
                    y,
                    *interpolation == Interpolation::Linear,
                ))
            }
        };
        let allow = match self {
            OcvConfig::Polynomial {
                allow_non_monotone, ..
            }
            | OcvConfig::Table {
                allow_non_monotone, ..
            } => *allow_non_monotone,
        };
        if let Some((s, v)) = ocv.first_non_positive() {
            return Err(ParamError::new(
                field,
                format!("open-circuit voltage must stay positive on [0, 1]; it is {v:.4} V at SoC {s:.4}"),
            ));
        }
        if !allow {
            if let Some((s, drop)) = ocv.first_decrease() {
                return Err(ParamError::new(
                    field,
                    format!(
                        "open-circuit voltage must not decrease with SoC, but it falls by {drop:.4} V just above SoC {s:.4}; \
                         set allow_non_monotone = true to use it anyway (e.g. to reproduce the paper's Table I)"
                    ),
                ));
            }
        }
        Ok(ocv)
    }
}

impl Ocv {
    /// `V_OC(soc)` at pack level. `soc` must lie in [0, 1]; the run loop never calls it
    /// outside (reaching the SoC floor is a stop condition). Values outside are clamped.
    #[inline(always)]
    pub fn eval(&self, soc: f64) -> f64 {
        let s = unit(soc);
        match self {
            Ocv::Polynomial(c) => match low_first8(c) {
                Some(p) => estrin8(&p, s),
                None => horner(c, s),
            },
            Ocv::Table(t) => t.eval(s),
        }
    }

    /// The curve in the form a run loop evaluates once per step: the variant matched
    /// once per run, a polynomial of degree ≤ 7 copied inline. Same values as
    /// [`Ocv::eval`] at every SoC in [0, 1].
    #[inline]
    pub(crate) fn kernel(&self) -> Kernel<'_> {
        match self {
            Ocv::Polynomial(c) => match low_first8(c) {
                Some(p) => Kernel::Poly8(p),
                None => Kernel::Poly(c),
            },
            Ocv::Table(t) if t.is_grid() => Kernel::Grid(t),
            Ocv::Table(t) => Kernel::Search(t),
        }
    }

    /// Whether the curve is monotone non-decreasing on [0, 1] (checked on a fine grid
    /// for a polynomial, exactly for a table: PCHIP preserves the data's monotonicity).
    pub fn is_monotone(&self) -> bool {
        self.first_decrease().is_none()
    }

    /// First place where the curve decreases: (soc, size of the drop in volts).
    fn first_decrease(&self) -> Option<(f64, f64)> {
        match self {
            Ocv::Polynomial(_) => {
                let mut prev = self.eval(0.0);
                for i in 1..=MONOTONE_CHECK_POINTS {
                    let s = i as f64 / MONOTONE_CHECK_POINTS as f64;
                    let v = self.eval(s);
                    if v < prev - 1e-12 {
                        return Some(((i - 1) as f64 / MONOTONE_CHECK_POINTS as f64, prev - v));
                    }
                    prev = v;
                }
                None
            }
            Ocv::Table(t) => {
                t.y.windows(2)
                    .zip(&t.x)
                    .find(|(w, _)| w[1] < w[0])
                    .map(|(w, &x)| (x, w[0] - w[1]))
            }
        }
    }

    fn first_non_positive(&self) -> Option<(f64, f64)> {
        (0..=1000).map(|i| i as f64 / 1000.0).find_map(|s| {
            let v = self.eval(s);
            (!(v > 0.0 && v.is_finite())).then_some((s, v))
        })
    }
}

impl OcvTable {
    fn new(x: Vec<f64>, y: Vec<f64>, linear: bool) -> Self {
        let n = x.len();
        let h: Vec<f64> = x.windows(2).map(|w| w[1] - w[0]).collect();
        let d: Vec<f64> = y
            .windows(2)
            .zip(&h)
            .map(|(w, h)| (w[1] - w[0]) / h)
            .collect();
        let coef: Vec<[f64; 4]> = if linear {
            (0..n - 1).map(|i| [y[i], d[i], 0.0, 0.0]).collect()
        } else {
            let m = pchip_slopes(&h, &d, n);
            (0..n - 1)
                .map(|i| {
                    let (hi, di, m0, m1) = (h[i], d[i], m[i], m[i + 1]);
                    [
                        y[i],
                        m0,
                        (3.0 * di - 2.0 * m0 - m1) / hi,
                        (m0 + m1 - 2.0 * di) / (hi * hi),
                    ]
                })
                .collect()
        };
        let bucket = (0..BUCKETS)
            .map(|b| {
                let s = b as f64 / BUCKETS as f64;
                (x.partition_point(|&xi| xi <= s).saturating_sub(1)).min(n - 2) as u32
            })
            .collect();
        let (grid_m, coef) = match uniform_grid(&x) {
            Some(m) => {
                let h = 1.0 / m as f64;
                // Cells 0..M, plus cell M (centred on 1 + h/2, evaluated only at its left
                // edge s = 1) so that the rounding lookup of `eval_grid` needs no clamp.
                let cells = (0..=m)
                    .map(|k| {
                        let centre = (k as f64 + 0.5) * h;
                        let i = x.partition_point(|&xi| xi <= centre).saturating_sub(1);
                        let i = i.min(n - 2);
                        // Re-expand interval i's cubic about the cell centre (Taylor, exact
                        // for cubics), in the cell variable t = (s − centre)·M ∈ [−½, ½].
                        let [a0, a1, a2, a3] = coef[i];
                        let d = centre - x[i];
                        [
                            ((a3 * d + a2) * d + a1) * d + a0,
                            ((3.0 * a3 * d + 2.0 * a2) * d + a1) * h,
                            (3.0 * a3 * d + a2) * h * h,
                            a3 * h * h * h,
                        ]
                    })
                    .collect();
                (m as f64, cells)
            }
            None => (0.0, coef),
        };
        Self {
            x,
            y,
            coef,
            bucket,
            grid_m,
        }
    }

    /// Whether every knot lies on a grid k/M, so that [`OcvTable::eval_grid`] applies.
    #[inline(always)]
    pub(crate) fn is_grid(&self) -> bool {
        self.grid_m > 0.0
    }

    /// `M` of the grid (0 when the knots are not on one).
    #[inline(always)]
    pub(crate) fn grid_m(&self) -> f64 {
        self.grid_m
    }

    /// The cubics `[c0, c1, c2, c3]` that [`OcvTable::eval_grid`] indexes (one per grid
    /// cell for a grid table): the batch lanes gather them per lane.
    #[inline(always)]
    pub(crate) fn cells(&self) -> &[[f64; 4]] {
        &self.coef
    }

    #[inline(always)]
    fn eval(&self, s: f64) -> f64 {
        if self.grid_m > 0.0 {
            self.eval_grid(s * self.grid_m - 0.5)
        } else {
            self.eval_search(s)
        }
    }

    /// Grid tables: the value at `u = s·M − ½` for s in [0, 1] (u in [−½, M − ½]).
    ///
    /// Cell k covers s in [k/M, (k+1)/M] and is one interval's cubic in the centred cell
    /// variable t = u − k ∈ [−½, ½]. k = round(u) comes from adding 1.5·2⁵² (the sum is
    /// rounded to an integer, whose low mantissa bits are k): no float→integer
    /// conversion, no floor, no multiply after it — the shortest dependency chain from
    /// SoC to V_OC. A tie (u = k + ½, a knot) may pick either neighbour; both cubics
    /// meet there.
    #[inline(always)]
    pub(crate) fn eval_grid(&self, u: f64) -> f64 {
        const MAGIC: f64 = 6_755_399_441_055_744.0; // 1.5·2⁵²
        let r = u + MAGIC;
        let k = r.to_bits().wrapping_sub(MAGIC.to_bits()) as usize;
        let t = u - (r - MAGIC);
        // k ≤ M for u in range; the `min` only keeps an out-of-range u from indexing out.
        let c = &self.coef[k.min(self.coef.len() - 1)];
        // Estrin's scheme: shorter dependency chain than Horner for a cubic.
        let t2 = t * t;
        (c[0] + c[1] * t) + t2 * (c[2] + c[3] * t)
    }

    /// Tables off a grid: bucket index, then a short forward search.
    #[inline(always)]
    pub(crate) fn eval_search(&self, s: f64) -> f64 {
        let b = ((s * BUCKETS as f64) as usize).min(BUCKETS - 1);
        let mut i = self.bucket[b] as usize;
        let last = self.coef.len() - 1;
        while i < last && s >= self.x[i + 1] {
            i += 1;
        }
        let dx = s - self.x[i];
        let c = &self.coef[i];
        let dx2 = dx * dx;
        (c[0] + c[1] * dx) + dx2 * (c[2] + c[3] * dx)
    }

    /// The table's knots `(soc, v)` at pack level.
    pub fn points(&self) -> impl Iterator<Item = (f64, f64)> + '_ {
        self.x.iter().copied().zip(self.y.iter().copied())
    }
}

/// An [`Ocv`] prepared for a run loop (see [`Ocv::kernel`]).
#[derive(Debug, Clone, Copy)]
pub(crate) enum Kernel<'a> {
    /// Table with knots on a grid k/M: evaluated by [`OcvTable::eval_grid`].
    Grid(&'a OcvTable),
    /// Table off a grid.
    Search(&'a OcvTable),
    /// Polynomial of degree ≤ 7, coefficients lowest power first, zero-padded.
    Poly8([f64; 8]),
    /// Polynomial of higher degree, highest power first.
    Poly(&'a [f64]),
}

/// SoC clamped to [0, 1] (NaN → 0).
#[inline(always)]
pub(crate) fn unit(soc: f64) -> f64 {
    if soc > 0.0 {
        soc.min(1.0)
    } else {
        0.0
    }
}

/// Coefficients highest power first → lowest first, padded to 8; `None` above degree 7.
#[inline(always)]
fn low_first8(c: &[f64]) -> Option<[f64; 8]> {
    if c.len() > 8 {
        return None;
    }
    let mut p = [0.0; 8];
    for (pj, &cj) in p.iter_mut().zip(c.iter().rev()) {
        *pj = cj;
    }
    Some(p)
}

/// Σ p_j s^j for j < 8 by Estrin's scheme: the longest dependency chain is three
/// multiplications and three additions deep (Horner's would be seven of each).
#[inline(always)]
pub(crate) fn estrin8(p: &[f64; 8], s: f64) -> f64 {
    let s2 = s * s;
    let s4 = s2 * s2;
    let lo = (p[0] + p[1] * s) + s2 * (p[2] + p[3] * s);
    let hi = (p[4] + p[5] * s) + s2 * (p[6] + p[7] * s);
    lo + s4 * hi
}

/// Horner's scheme, coefficients highest power first.
#[inline(always)]
pub(crate) fn horner(c: &[f64], s: f64) -> f64 {
    c.iter().fold(0.0, |acc, &ci| acc * s + ci)
}

/// The smallest M ≤ 4096 such that every knot is k/M (to 1e-12), if any.
fn uniform_grid(x: &[f64]) -> Option<usize> {
    (1..=4096).find(|&m| {
        let mf = m as f64;
        x.iter()
            .all(|&xi| ((xi * mf).round() - xi * mf).abs() < 1e-9)
    })
}

/// Fritsch–Carlson slopes: weighted harmonic mean of neighbouring secants, zero at
/// local extrema, one-sided three-point formula at the ends (limited to keep shape).
fn pchip_slopes(h: &[f64], d: &[f64], n: usize) -> Vec<f64> {
    let mut m = vec![0.0; n];
    if n == 2 {
        m[0] = d[0];
        m[1] = d[0];
        return m;
    }
    for k in 1..n - 1 {
        if d[k - 1] * d[k] > 0.0 {
            let w1 = 2.0 * h[k] + h[k - 1];
            let w2 = h[k] + 2.0 * h[k - 1];
            m[k] = (w1 + w2) / (w1 / d[k - 1] + w2 / d[k]);
        }
    }
    let end = |h0: f64, h1: f64, d0: f64, d1: f64| {
        let s = ((2.0 * h0 + h1) * d0 - h0 * d1) / (h0 + h1);
        if s * d0 <= 0.0 {
            0.0
        } else if d0 * d1 <= 0.0 && s.abs() > 3.0 * d0.abs() {
            3.0 * d0
        } else {
            s
        }
    };
    m[0] = end(h[0], h[1], d[0], d[1]);
    m[n - 1] = end(h[n - 2], h[n - 3], d[n - 2], d[n - 3]);
    m
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    /// Table I's per-cell polynomial.
    pub(crate) const TABLE_I: [f64; 8] = [84.6, -349.0, 592.0, -534.0, 275.0, -80.3, 12.8, 2.7];

    fn poly(allow: bool) -> OcvConfig {
        OcvConfig::Polynomial {
            level: Level::Cell,
            coefficients_high_first: TABLE_I.to_vec(),
            allow_non_monotone: allow,
        }
    }

    #[test]
    fn table_one_polynomial_is_refused_without_opt_in() {
        let err = poly(false).build(4, "battery.ocv").unwrap_err();
        assert_eq!(err.field, "battery.ocv");
        assert!(err.reason.contains("allow_non_monotone"), "{err}");
    }

    #[test]
    fn table_one_polynomial_values_per_cell_and_pack() {
        let ocv = poly(true).build(4, "battery.ocv").unwrap();
        // Hand evaluation at s = 0 and s = 1 (sum of coefficients).
        assert_relative_eq!(ocv.eval(0.0), 4.0 * 2.7, max_relative = 1e-15);
        let sum: f64 = TABLE_I.iter().sum();
        assert_relative_eq!(ocv.eval(1.0), 4.0 * sum, max_relative = 1e-12);
        // docs/model.md#open-circuit-voltage: it peaks near 3.86 V per cell around SoC 0.85, ends at 3.80 V.
        assert!((sum - 3.80).abs() < 0.01, "{sum}");
        assert!(!ocv.is_monotone());
    }

    #[test]
    fn pchip_passes_through_knots_and_stays_monotone() {
        let soc = vec![0.0, 0.1, 0.3, 0.35, 0.8, 1.0];
        let v = vec![3.0, 3.4, 3.6, 3.6, 3.9, 4.2];
        let cfg = OcvConfig::Table {
            level: Level::Pack,
            soc: soc.clone(),
            v: v.clone(),
            interpolation: Interpolation::Pchip,
            allow_non_monotone: false,
        };
        let ocv = cfg.build(1, "ocv").unwrap();
        for (s, y) in soc.iter().zip(&v) {
            assert_relative_eq!(ocv.eval(*s), *y, max_relative = 1e-14);
        }
        let mut prev = ocv.eval(0.0);
        for i in 1..=10_000 {
            let y = ocv.eval(i as f64 / 10_000.0);
            assert!(y >= prev - 1e-14, "decrease at {i}");
            prev = y;
        }
        // Flat segment stays exactly flat (a property of Fritsch–Carlson).
        assert_relative_eq!(ocv.eval(0.325), 3.6, max_relative = 1e-14);
    }

    #[test]
    fn uniform_and_non_uniform_lookup_agree_with_linear_formula() {
        let soc: Vec<f64> = (0..=10).map(|i| i as f64 / 10.0).collect();
        let v: Vec<f64> = soc.iter().map(|s| 3.0 + s * s).collect();
        let cfg = OcvConfig::Table {
            level: Level::Cell,
            soc,
            v,
            interpolation: Interpolation::Linear,
            allow_non_monotone: false,
        };
        let ocv = cfg.build(2, "ocv").unwrap();
        // Between 0.3 (3.09) and 0.4 (3.16): at 0.35, 3.125 per cell.
        assert_relative_eq!(ocv.eval(0.35), 2.0 * 3.125, max_relative = 1e-14);
        assert_relative_eq!(ocv.eval(1.0), 2.0 * 4.0, max_relative = 1e-14);
    }

    #[test]
    fn grid_and_searched_lookups_agree() {
        // Knots on a 1/1000 grid take the exact per-cell path; moving one knot by 1e-7
        // forces the bucket search. The two curves must agree to the size of the move.
        let mk = |x2: f64| {
            OcvConfig::Table {
                level: Level::Pack,
                soc: vec![0.0, 0.013, x2, 0.5, 0.77, 1.0],
                v: vec![3.0, 3.3, 3.5, 3.7, 3.9, 4.2],
                interpolation: Interpolation::Pchip,
                allow_non_monotone: false,
            }
            .build(1, "ocv")
            .unwrap()
        };
        let (grid, searched) = (mk(0.2), mk(0.2 + 1e-7));
        if let (Ocv::Table(g), Ocv::Table(b)) = (&grid, &searched) {
            assert!(g.grid_m > 0.0 && b.grid_m == 0.0);
        }
        for i in 0..=20_000 {
            let s = i as f64 / 20_000.0;
            assert!((grid.eval(s) - searched.eval(s)).abs() < 1e-5, "at {s}");
        }
        for (s, v) in [
            (0.0, 3.0),
            (0.013, 3.3),
            (0.2, 3.5),
            (0.5, 3.7),
            (0.77, 3.9),
            (1.0, 4.2),
        ] {
            assert_relative_eq!(grid.eval(s), v, max_relative = 1e-12);
        }
    }

    #[test]
    fn bad_tables_are_refused_naming_the_field() {
        let mk = |soc: Vec<f64>, v: Vec<f64>| OcvConfig::Table {
            level: Level::Cell,
            soc,
            v,
            interpolation: Interpolation::Pchip,
            allow_non_monotone: false,
        };
        let e = mk(vec![0.0, 0.5, 0.5, 1.0], vec![3.0, 3.5, 3.6, 4.0])
            .build(1, "battery.ocv")
            .unwrap_err();
        assert_eq!(e.field, "battery.ocv.soc[2]");
        let e = mk(vec![0.0, 1.0], vec![3.0])
            .build(1, "battery.ocv")
            .unwrap_err();
        assert_eq!(e.field, "battery.ocv.v");
        let e = mk(vec![0.1, 1.0], vec![3.0, 4.0])
            .build(1, "battery.ocv")
            .unwrap_err();
        assert!(e.reason.contains("[0, 1]"));
        let e = mk(vec![0.0, 0.5, 1.0], vec![3.0, 3.8, 3.7])
            .build(1, "battery.ocv")
            .unwrap_err();
        assert!(e.reason.contains("must not decrease"));
        let e = mk(vec![0.0, 1.0], vec![-3.0, 4.0])
            .build(1, "battery.ocv")
            .unwrap_err();
        assert_eq!(e.field, "battery.ocv.v[0]");
    }
}
