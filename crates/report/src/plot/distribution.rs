//! Figures of a sample's distribution: [`HistogramFigure`], [`CdfFigure`].

use super::*;

/// A histogram of a sample (e.g. flight times), with optional vertical reference lines.
///
/// Several labelled samples ([`HistogramFigure::grouped`] and [`HistogramFigure::group`])
/// share the bins and are drawn side by side within each bin, each in its colour.
#[derive(Clone, Debug)]
pub struct HistogramFigure {
    pub(super) title: String,
    pub(super) x_label: String,
    pub(super) y_label: String,
    pub(super) values: Vec<f64>,
    pub(super) groups: Vec<(String, Vec<f64>)>,
    pub(super) note: Option<String>,
    pub(super) bins: Option<usize>,
    pub(super) color: Rgb,
    pub(super) refs: Vec<RefLine>,
    pub(super) size: (u32, u32),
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
pub(super) fn rebin(edges: &[Bin], values: &[f64]) -> Vec<Bin> {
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
    pub(super) title: String,
    pub(super) x_label: String,
    pub(super) y_label: String,
    pub(super) samples: Vec<Series>,
    pub(super) refs: Vec<RefLine>,
    pub(super) legend: Legend,
    pub(super) size: (u32, u32),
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
