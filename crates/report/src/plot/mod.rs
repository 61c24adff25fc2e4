//! Paper-style figures written as PNG and SVG.
//!
//! Conventions shared by every figure:
//! * white background, 1200×700 px by default, DejaVu Sans (embedded);
//! * non-finite points (NaN, ±inf) are skipped and break the line there;
//! * empty, constant and single-point data get a padded range instead of panicking;
//! * long series are decimated for drawing with [`decimate_min_max`] (peaks kept).

use std::collections::HashSet;
use std::fs;
use std::path::{Path, PathBuf};

use plotters::chart::{ChartContext, SeriesLabelPosition};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::error::{DrawError, ReportError, Result};
use crate::font::{ensure_fonts, FAMILY};

mod distribution;
mod draw;
mod geometry;
mod layout;
mod numeric;
mod path_figure;
mod style;
mod time_series;
mod xy;

pub use distribution::{CdfFigure, HistogramFigure};
pub use numeric::{decimate_min_max, empirical_cdf, histogram_bins, Bin};
pub use path_figure::PathFigure;
pub use style::{Band, Legend, MarkerShape, PlotFiles, RefLine, Rgb, Series, PALETTE};
pub use time_series::{TimeSeriesFigure, XyFigure};

// The figure modules share one namespace: each says `use super::*`.
use draw::*;
use geometry::*;
use layout::*;
use numeric::*;
use style::*;
use xy::*;

const DEFAULT_SIZE: (u32, u32) = (1200, 700);
const TITLE_PX: u32 = 26;
const DESC_PX: u32 = 20;
const TICK_PX: u32 = 16;
const LEGEND_PX: u32 = 16;
const REF_PX: u32 = 15;
const MARGIN: u32 = 16;
const X_AREA: u32 = 64;
const N_X_TICKS: usize = 10;
const N_Y_TICKS: usize = 8;

/// Turns plotters' backend-generic errors into a [`DrawError`] (its message).
trait Ds<T> {
    fn ds(self) -> std::result::Result<T, DrawError>;
}

impl<T, E: std::fmt::Display> Ds<T> for std::result::Result<T, E> {
    fn ds(self) -> std::result::Result<T, DrawError> {
        self.map_err(|e| DrawError(e.to_string()))
    }
}

type DResult = std::result::Result<(), DrawError>;
type Range = Option<(f64, f64)>;

trait Render {
    fn size(&self) -> (u32, u32);
    fn render<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DResult;
}

fn write_both<R: Render>(fig: &R, dir: &Path, stem: &str) -> Result<PlotFiles> {
    if stem.is_empty() || stem.contains(['/', '\\']) {
        return Err(ReportError::InvalidPlot(format!(
            "file stem `{stem}` must be a non-empty file name without path separators"
        )));
    }
    ensure_fonts()?;
    fs::create_dir_all(dir).map_err(|e| ReportError::io("creating folder", dir, e))?;
    let png = dir.join(format!("{stem}.png"));
    let svg = dir.join(format!("{stem}.svg"));
    let (w, h) = fig.size();
    if w < 200 || h < 150 {
        return Err(ReportError::InvalidPlot(format!(
            "figure size {w}x{h} is too small (minimum 200x150)"
        )));
    }
    let draw_err = |path: &Path| {
        let path = path.to_path_buf();
        move |source: DrawError| ReportError::Draw { path, source }
    };
    {
        let root = BitMapBackend::new(&png, (w, h)).into_drawing_area();
        fig.render(&root).map_err(draw_err(&png))?;
        root.present().ds().map_err(draw_err(&png))?;
    }
    {
        let root = SVGBackend::new(&svg, (w, h)).into_drawing_area();
        fig.render(&root).map_err(draw_err(&svg))?;
        root.present().ds().map_err(draw_err(&svg))?;
    }
    Ok(PlotFiles { png, svg })
}
