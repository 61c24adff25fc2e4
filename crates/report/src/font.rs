//! Embedded font registration (DejaVu Sans, see `assets/LICENSE-DejaVu.txt`).

use std::sync::OnceLock;

use plotters::style::FontStyle;

use crate::error::{FontError, Result};

/// DejaVu Sans, vendored so no system font library is needed at run time.
static DEJAVU_SANS: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// Family name used by every figure; the font is registered under it.
pub(crate) const FAMILY: &str = "sans-serif";

static REGISTERED: OnceLock<Result<(), FontError>> = OnceLock::new();

/// Registers the embedded font with plotters exactly once.
pub(crate) fn ensure_fonts() -> Result<()> {
    REGISTERED
        .get_or_init(|| {
            plotters::style::register_font(FAMILY, FontStyle::Normal, DEJAVU_SANS)
                .map_err(|_| FontError)
        })
        .clone()
        .map_err(Into::into)
}
