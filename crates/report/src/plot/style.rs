//! What a figure is drawn with: colours, series, reference lines, bands, legends.

use super::*;

/// An sRGB colour.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Rgb(pub u8, pub u8, pub u8);

impl Rgb {
    pub(super) fn c(self) -> RGBColor {
        RGBColor(self.0, self.1, self.2)
    }
}

/// Default series colours, in order (the "Tableau 10" palette).
pub const PALETTE: [Rgb; 10] = [
    Rgb(31, 119, 180),
    Rgb(255, 127, 14),
    Rgb(44, 160, 44),
    Rgb(214, 39, 40),
    Rgb(148, 103, 189),
    Rgb(140, 86, 75),
    Rgb(227, 119, 194),
    Rgb(127, 127, 127),
    Rgb(188, 189, 34),
    Rgb(23, 190, 207),
];

pub(super) const REF_GREY: Rgb = Rgb(80, 80, 80);
pub(super) const GRID: RGBColor = RGBColor(222, 222, 222);

/// Where the legend goes. `Auto` picks the corner covering the fewest data points.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Legend {
    /// The corner with the least data under it (ties: upper right first).
    #[default]
    Auto,
    /// Upper left corner.
    UpperLeft,
    /// Upper right corner.
    UpperRight,
    /// Lower left corner.
    LowerLeft,
    /// Lower right corner.
    LowerRight,
    /// No legend.
    Hidden,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Mark {
    Line,
    Markers,
}

/// The shape of the markers of a [`Series::markers`] series.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum MarkerShape {
    /// A filled circle (the default).
    #[default]
    Circle,
    /// A filled upward triangle.
    Triangle,
    /// A filled square.
    Square,
    /// A diagonal cross.
    Cross,
}

/// One data series: a label, x and y values, and how to draw them.
///
/// `xs` and `ys` must have the same length (checked when the figure is written).
#[derive(Clone, Debug, PartialEq)]
pub struct Series {
    pub(super) label: String,
    pub(super) xs: Vec<f64>,
    pub(super) ys: Vec<f64>,
    pub(super) color: Option<Rgb>,
    pub(super) dashed: bool,
    pub(super) mark: Mark,
    pub(super) width: Option<u32>,
    pub(super) shape: MarkerShape,
}

impl Series {
    /// A solid line through the points, in order.
    pub fn line(
        label: impl Into<String>,
        xs: impl Into<Vec<f64>>,
        ys: impl Into<Vec<f64>>,
    ) -> Self {
        Series {
            label: label.into(),
            xs: xs.into(),
            ys: ys.into(),
            color: None,
            dashed: false,
            mark: Mark::Line,
            width: None,
            shape: MarkerShape::Circle,
        }
    }

    /// Unconnected filled circles (scatter plot).
    pub fn markers(
        label: impl Into<String>,
        xs: impl Into<Vec<f64>>,
        ys: impl Into<Vec<f64>>,
    ) -> Self {
        Series {
            mark: Mark::Markers,
            ..Series::line(label, xs, ys)
        }
    }

    /// Uses this colour instead of the next palette colour.
    pub fn color(mut self, color: Rgb) -> Self {
        self.color = Some(color);
        self
    }

    /// Draws the line dashed (no effect on markers).
    pub fn dashed(mut self) -> Self {
        self.dashed = true;
        self
    }

    /// Line width in pixels (default 2, or 1 for noisy data), e.g. 3 for the main
    /// result among baselines. No effect on markers.
    pub fn width(mut self, px: u32) -> Self {
        self.width = Some(px.clamp(1, 8));
        self
    }

    /// Marker shape (default [`MarkerShape::Circle`]; no effect on lines).
    pub fn shape(mut self, shape: MarkerShape) -> Self {
        self.shape = shape;
        self
    }

    pub(super) fn check(&self) -> Result<()> {
        if self.xs.len() != self.ys.len() {
            return Err(ReportError::InvalidPlot(format!(
                "series `{}` has {} x values but {} y values",
                self.label,
                self.xs.len(),
                self.ys.len()
            )));
        }
        Ok(())
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum RefKind {
    Left,
    Right,
    Vertical,
}

/// A dashed reference line with a text label, e.g. a "cutoff 13.2 V" voltage.
#[derive(Clone, Debug, PartialEq)]
pub struct RefLine {
    pub(super) value: f64,
    pub(super) label: String,
    pub(super) kind: RefKind,
    pub(super) color: Option<Rgb>,
}

impl RefLine {
    /// A horizontal line at `y = value` on the left axis.
    pub fn horizontal(value: f64, label: impl Into<String>) -> Self {
        RefLine {
            value,
            label: label.into(),
            kind: RefKind::Left,
            color: None,
        }
    }

    /// A vertical line at `x = value`.
    pub fn vertical(value: f64, label: impl Into<String>) -> Self {
        RefLine {
            kind: RefKind::Vertical,
            ..RefLine::horizontal(value, label)
        }
    }

    /// Measures a horizontal line on the right axis (dual-axis time series only;
    /// ignored, with the line on the left axis, if there is no right axis).
    pub fn on_right_axis(mut self) -> Self {
        if self.kind == RefKind::Left {
            self.kind = RefKind::Right;
        }
        self
    }

    /// Line and label colour (default dark grey).
    pub fn color(mut self, color: Rgb) -> Self {
        self.color = Some(color);
        self
    }
}

/// A shaded interval of x spanning the whole plot height, e.g. where a limit is
/// violated. Bands with the same label share one legend entry.
#[derive(Clone, Debug, PartialEq)]
pub struct Band {
    pub(super) lo: f64,
    pub(super) hi: f64,
    pub(super) label: String,
    pub(super) color: Option<Rgb>,
}

impl Band {
    /// The interval `lo ≤ x ≤ hi` (the ends may come in either order).
    pub fn x(lo: f64, hi: f64, label: impl Into<String>) -> Self {
        Band {
            lo: lo.min(hi),
            hi: lo.max(hi),
            label: label.into(),
            color: None,
        }
    }

    /// Fill colour (drawn translucent; default red).
    pub fn color(mut self, color: Rgb) -> Self {
        self.color = Some(color);
        self
    }
}

pub(super) const BAND_RED: Rgb = Rgb(214, 39, 40);

/// The two files written for one figure.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PlotFiles {
    /// `<dir>/<stem>.png`.
    pub png: PathBuf,
    /// `<dir>/<stem>.svg`.
    pub svg: PathBuf,
}
