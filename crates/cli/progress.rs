//! Progress bars on stderr (indicatif) for the libraries' [`Progress`] reports: one bar
//! per stage, drawn only when stderr is a terminal (hidden otherwise, so logs and pipes
//! see only the normal messages). No result depends on them.

use std::io::IsTerminal;
use std::sync::Mutex;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use sortie_planner::progress::Progress;

/// Renders [`Progress`] reports as one indicatif bar per stage on stderr.
pub struct Bars {
    visible: bool,
    current: Mutex<Option<(String, ProgressBar)>>,
}

impl Bars {
    /// Bars on stderr when it is a terminal; every report ignored otherwise.
    pub fn stderr() -> Self {
        Self {
            visible: std::io::stderr().is_terminal(),
            current: Mutex::new(None),
        }
    }

    /// Clears the last bar (call before printing the results).
    pub fn finish(&self) {
        if let Ok(mut cur) = self.current.lock() {
            if let Some((_, bar)) = cur.take() {
                bar.finish_and_clear();
            }
        }
    }
}

impl Drop for Bars {
    fn drop(&mut self) {
        self.finish();
    }
}

impl Progress for Bars {
    fn update(&self, stage: &str, done: u64, total: u64) {
        if !self.visible {
            return;
        }
        let Ok(mut cur) = self.current.lock() else {
            return;
        };
        if cur.as_ref().is_none_or(|(s, _)| s != stage) {
            if let Some((_, old)) = cur.take() {
                old.finish_and_clear();
            }
            *cur = Some((stage.to_owned(), bar(stage, total)));
        }
        if let Some((_, b)) = cur.as_ref() {
            b.set_length(total);
            b.set_position(done);
        }
    }
}

/// One bar of `total` units named `stage`, on stderr (indicatif hides it, too, when
/// stderr is not a terminal).
pub fn bar(stage: &str, total: u64) -> ProgressBar {
    if !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::stderr());
    if let Ok(style) = ProgressStyle::with_template("{msg:>28} {bar:40} {pos}/{len}  eta {eta}") {
        bar.set_style(style);
    }
    bar.set_message(stage.to_owned());
    bar
}
