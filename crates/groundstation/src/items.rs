//! What both readers hand to the route builder: home and the items in file order, complex
//! items flattened into their expanded items.

use crate::{commands, Geodetic, ItemRef, PlanError};
use std::path::Path;

/// One mission item as the file gives it.
#[derive(Debug, Clone)]
pub(crate) struct RawItem {
    /// Where it is in the file.
    pub at: ItemRef,
    /// The item named for messages: index, line or doJumpId.
    pub label: String,
    /// The top-level item it belongs to (itself, or the complex item holding it): the place
    /// where a speed slot sits.
    pub top: usize,
    /// The MAV_CMD number.
    pub command: u16,
    /// The MAV_FRAME number.
    pub frame: u32,
    /// param1…param4, x (latitude), y (longitude), z (altitude); NaN where the file has null.
    pub params: [f64; 7],
    /// What a DO_JUMP's param1 names it by: the doJumpId (.plan) or the sequence number (WPL).
    pub jump_id: Option<i64>,
}

impl RawItem {
    /// The label with the command appended, for messages.
    pub fn named(&self) -> String {
        format!(
            "{} ({} {})",
            self.label,
            commands::name(self.command),
            self.command
        )
    }

    /// A refusal of `field` of this item.
    pub fn error(&self, path: &Path, field: &str, expected: impl Into<String>) -> PlanError {
        PlanError::Item {
            path: path.to_path_buf(),
            item: self.at,
            label: self.named(),
            field: field.to_string(),
            expected: expected.into(),
        }
    }
}

/// A file's mission, ready for the route builder.
#[derive(Debug, Clone)]
pub(crate) struct ItemList {
    pub home: Geodetic,
    pub items: Vec<RawItem>,
    pub default_speed_mps: Option<f64>,
    /// Remarks from the reader (default speed choice, …).
    pub notes: Vec<String>,
}
