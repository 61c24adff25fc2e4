//! Line figures: quantities against time ([`TimeSeriesFigure`]) and against each other
//! ([`XyFigure`]).

use super::*;

/// Quantities against time, optionally with a second y axis on the right.
///
/// ```no_run
/// # use sortie_report::*;
/// # fn main() -> Result<()> {
/// let t = vec![0.0, 1.0, 2.0];
/// TimeSeriesFigure::new("Battery current and SoC", "time [s]", "current [A]")
///     .series(Series::line("battery current", t.clone(), vec![20.0, 22.0, 21.0]))
///     .right_axis("state of charge [-]")
///     .right_series(Series::line("SoC", t, vec![1.0, 0.99, 0.98]).dashed())
///     .reference_line(RefLine::horizontal(0.2, "SoC reserve 20 %").on_right_axis())
///     .write("results".as_ref(), "current_soc")?;
/// # Ok(()) }
/// ```
#[derive(Clone, Debug)]
pub struct TimeSeriesFigure {
    pub(super) title: String,
    pub(super) x_label: String,
    pub(super) y_label: String,
    pub(super) series: Vec<Series>,
    pub(super) right_label: Option<String>,
    pub(super) right: Vec<Series>,
    pub(super) refs: Vec<RefLine>,
    pub(super) bands: Vec<Band>,
    pub(super) note: Option<String>,
    pub(super) legend: Legend,
    pub(super) x_range: Option<(f64, f64)>,
    pub(super) y_range: Option<(f64, f64)>,
    pub(super) right_range: Option<(f64, f64)>,
    pub(super) size: (u32, u32),
}

impl TimeSeriesFigure {
    /// A figure with a title and axis labels (put units in the labels, e.g. `"time [s]"`).
    pub fn new(
        title: impl Into<String>,
        x_label: impl Into<String>,
        y_label: impl Into<String>,
    ) -> Self {
        TimeSeriesFigure {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            series: Vec::new(),
            right_label: None,
            right: Vec::new(),
            refs: Vec::new(),
            bands: Vec::new(),
            note: None,
            legend: Legend::Auto,
            x_range: None,
            y_range: None,
            right_range: None,
            size: DEFAULT_SIZE,
        }
    }

    /// Adds a series on the left axis.
    pub fn series(mut self, s: Series) -> Self {
        self.series.push(s);
        self
    }

    /// Enables the right axis with this label.
    pub fn right_axis(mut self, label: impl Into<String>) -> Self {
        self.right_label = Some(label.into());
        self
    }

    /// Adds a series on the right axis (enabling it, unlabelled, if needed).
    pub fn right_series(mut self, s: Series) -> Self {
        if self.right_label.is_none() {
            self.right_label = Some(String::new());
        }
        self.right.push(s);
        self
    }

    /// Adds a dashed reference line.
    pub fn reference_line(mut self, r: RefLine) -> Self {
        self.refs.push(r);
        self
    }

    /// Legend placement (default [`Legend::Auto`]).
    pub fn legend(mut self, legend: Legend) -> Self {
        self.legend = legend;
        self
    }

    /// Fixes the x range instead of fitting the data.
    pub fn x_range(mut self, min: f64, max: f64) -> Self {
        self.x_range = Some((min, max));
        self
    }

    /// Fixes the left y range.
    pub fn y_range(mut self, min: f64, max: f64) -> Self {
        self.y_range = Some((min, max));
        self
    }

    /// Shades an interval of time (e.g. where a limit is violated).
    pub fn band(mut self, b: Band) -> Self {
        self.bands.push(b);
        self
    }

    /// A boxed note at the top centre of the plot (e.g. why there is nothing to draw);
    /// lines split at `\n`.
    pub fn note(mut self, text: impl Into<String>) -> Self {
        self.note = Some(text.into());
        self
    }

    /// Fixes the right y range (e.g. `0.0, 1.0` for a state of charge).
    pub fn right_range(mut self, min: f64, max: f64) -> Self {
        self.right_range = Some((min, max));
        self
    }

    /// Image size in pixels (default 1200×700).
    pub fn size(mut self, width: u32, height: u32) -> Self {
        self.size = (width, height);
        self
    }

    /// Writes `<dir>/<stem>.png` and `<dir>/<stem>.svg`.
    pub fn write(&self, dir: &Path, stem: &str) -> Result<PlotFiles> {
        for s in self.series.iter().chain(&self.right) {
            s.check()?;
        }
        check_range(self.x_range, "x")?;
        check_range(self.y_range, "y")?;
        check_range(self.right_range, "right y")?;
        let has_right = self.right_label.is_some();
        let (x, y, y2) = xy_ranges(
            &self.series,
            &self.right,
            &self.refs,
            &[],
            false,
            0.0,
            (self.x_range, self.y_range, self.right_range),
            has_right,
        );
        let spec = XySpec {
            title: &self.title,
            x_label: &self.x_label,
            y_label: &self.y_label,
            left: &self.series,
            right: self
                .right_label
                .as_deref()
                .map(|l| (l, self.right.as_slice())),
            refs: &self.refs,
            bands: &self.bands,
            note: self.note.as_deref(),
            bars: &[],
            diagonal: false,
            legend: self.legend,
            x,
            y,
            y2,
            size: self.size,
        };
        write_both(&spec, dir, stem)
    }
}

/// A generic x–y chart: lines and/or markers, optional `y = x` diagonal.
///
/// ```no_run
/// # use sortie_report::*;
/// # fn main() -> Result<()> {
/// XyFigure::new("Predicted vs measured rotor speed", "measured [rpm]", "predicted [rpm]")
///     .series(Series::markers("motor 1", vec![5000.0, 6000.0], vec![5100.0, 5900.0]))
///     .diagonal()
///     .write("results".as_ref(), "rpm_pred_vs_meas")?;
/// # Ok(()) }
/// ```
#[derive(Clone, Debug)]
pub struct XyFigure {
    pub(super) title: String,
    pub(super) x_label: String,
    pub(super) y_label: String,
    pub(super) series: Vec<Series>,
    pub(super) refs: Vec<RefLine>,
    pub(super) note: Option<String>,
    pub(super) diagonal: bool,
    pub(super) legend: Legend,
    pub(super) x_range: Option<(f64, f64)>,
    pub(super) y_range: Option<(f64, f64)>,
    pub(super) size: (u32, u32),
}

impl XyFigure {
    /// A figure with a title and axis labels (with units).
    pub fn new(
        title: impl Into<String>,
        x_label: impl Into<String>,
        y_label: impl Into<String>,
    ) -> Self {
        XyFigure {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            series: Vec::new(),
            refs: Vec::new(),
            note: None,
            diagonal: false,
            legend: Legend::Auto,
            x_range: None,
            y_range: None,
            size: DEFAULT_SIZE,
        }
    }

    /// Adds a series.
    pub fn series(mut self, s: Series) -> Self {
        self.series.push(s);
        self
    }

    /// A boxed note at the top centre of the plot (e.g. why there is nothing to draw);
    /// lines split at `\n`.
    pub fn note(mut self, text: impl Into<String>) -> Self {
        self.note = Some(text.into());
        self
    }

    /// Draws the `y = x` diagonal and uses the same range on both axes.
    pub fn diagonal(mut self) -> Self {
        self.diagonal = true;
        self
    }

    /// Adds a dashed reference line.
    pub fn reference_line(mut self, r: RefLine) -> Self {
        self.refs.push(r);
        self
    }

    /// Legend placement (default [`Legend::Auto`]).
    pub fn legend(mut self, legend: Legend) -> Self {
        self.legend = legend;
        self
    }

    /// Fixes the x range.
    pub fn x_range(mut self, min: f64, max: f64) -> Self {
        self.x_range = Some((min, max));
        self
    }

    /// Fixes the y range.
    pub fn y_range(mut self, min: f64, max: f64) -> Self {
        self.y_range = Some((min, max));
        self
    }

    /// Image size in pixels (default 1200×700).
    pub fn size(mut self, width: u32, height: u32) -> Self {
        self.size = (width, height);
        self
    }

    /// Writes `<dir>/<stem>.png` and `<dir>/<stem>.svg`.
    pub fn write(&self, dir: &Path, stem: &str) -> Result<PlotFiles> {
        for s in &self.series {
            s.check()?;
        }
        check_range(self.x_range, "x")?;
        check_range(self.y_range, "y")?;
        let (x, y, y2) = xy_ranges(
            &self.series,
            &[],
            &self.refs,
            &[],
            self.diagonal,
            0.03,
            (self.x_range, self.y_range, None),
            false,
        );
        let spec = XySpec {
            title: &self.title,
            x_label: &self.x_label,
            y_label: &self.y_label,
            left: &self.series,
            right: None,
            refs: &self.refs,
            bands: &[],
            note: self.note.as_deref(),
            bars: &[],
            diagonal: self.diagonal,
            legend: self.legend,
            x,
            y,
            y2,
            size: self.size,
        };
        write_both(&spec, dir, stem)
    }
}
