//! The crate's error type.

use std::path::PathBuf;

use crate::out::{MANIFEST, TOOL};

/// Result alias for this crate.
pub type Result<T, E = ReportError> = std::result::Result<T, E>;

/// Everything that can go wrong while writing results or figures.
///
/// Messages name the file, column, row or key involved so the user can act on them.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// A file-system operation failed.
    #[error("{action} `{path}`: {source}")]
    Io {
        /// What was being done ("creating folder", "writing", ...).
        action: &'static str,
        /// The path involved.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// A table column has a different number of rows than the first column.
    #[error("column `{column}` has {found} rows but column `{first}` has {expected}; all columns of a table must have the same length")]
    LengthMismatch {
        /// The offending column.
        column: String,
        /// The first column of the table.
        first: String,
        /// Rows in the first column.
        expected: usize,
        /// Rows in the offending column.
        found: usize,
    },
    /// Two table columns share a name.
    #[error("column `{0}` appears twice in the table")]
    DuplicateColumn(String),
    /// A value that must be finite is NaN or infinite (CSV tables).
    #[error("column `{column}`, row {row} (0-based, header excluded) is {value}; only finite numbers can be written")]
    NonFinite {
        /// Column name.
        column: String,
        /// 0-based data row.
        row: usize,
        /// The offending value.
        value: f64,
    },
    /// A value that must be finite is NaN or infinite (JSON documents).
    #[error("JSON value at `{key_path}` is {value}; JSON cannot represent it (serde_json would write null)")]
    NonFiniteJson {
        /// jq-style path of the value, e.g. `.legs[3].energy_j`.
        key_path: String,
        /// The offending value.
        value: f64,
    },
    /// Serialising a value failed.
    #[error("serialising `{path}`: {message}")]
    Serialize {
        /// Output file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// Plot input is not usable (for example `xs` and `ys` of different lengths).
    #[error("invalid plot input: {0}")]
    InvalidPlot(String),
    /// The plotting library failed while drawing or encoding a figure.
    #[error("drawing `{path}`: {source}")]
    Draw {
        /// Output file.
        path: PathBuf,
        /// What went wrong.
        source: DrawError,
    },
    /// The output path holds something sortie did not write (or cannot replace): nothing
    /// was written or removed.
    #[error("refusing to write results into `{path}`: {reason}; choose another --out folder, or empty or remove this one yourself")]
    OutputRefused {
        /// The output folder given.
        path: PathBuf,
        /// Why it is refused (naming the first foreign entry, if any).
        reason: Refusal,
    },
    /// The embedded font could not be registered.
    #[error("embedded font could not be loaded: {0}")]
    Font(#[from] FontError),
}

/// The plotting library's message when drawing or encoding a figure failed (plotters'
/// errors are generic over the drawing backend, so the message is what is kept).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct DrawError(pub String);

/// The vendored font file is not one plotters can load.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("DejaVuSans.ttf is not a valid font file")]
pub struct FontError;

/// Why an output path is not one sortie may write into or replace ([`ReportError::OutputRefused`]).
#[derive(Debug, thiserror::Error)]
pub enum Refusal {
    /// The path is a symbolic link.
    #[error("it is a symbolic link (sortie never writes through or replaces one)")]
    SymbolicLink,
    /// The path is a file.
    #[error("it is a file, not a folder")]
    NotAFolder,
    /// The manifest exists but cannot be read.
    #[error("its {MANIFEST} cannot be read ({0})")]
    ManifestUnreadable(#[source] std::io::Error),
    /// The manifest is not JSON of the form sortie writes.
    #[error("its {MANIFEST} is not one sortie writes ({0})")]
    ManifestForeign(#[source] serde_json::Error),
    /// The manifest names another tool.
    #[error("its {MANIFEST} names the tool {tool:?}, not {TOOL:?}")]
    ManifestOtherTool {
        /// The tool the manifest names.
        tool: String,
    },
    /// The manifest is a folder, link or other non-regular file.
    #[error("its {MANIFEST} is not a regular file")]
    ManifestNotAFile,
    /// A non-empty folder without a manifest.
    #[error("it is not empty (first entry: `{first}`) and has no {MANIFEST}, so sortie did not write it")]
    NotEmpty {
        /// The first entry in name order.
        first: String,
    },
    /// The folder cannot be listed.
    #[error("it cannot be listed ({0})")]
    Unlistable(#[source] std::io::Error),
    /// An entry the manifest does not list.
    #[error("`{entry}` is not in its {MANIFEST}, so sortie did not write it")]
    Unlisted {
        /// The entry, relative to the folder, `/`-separated.
        entry: String,
    },
}

impl ReportError {
    pub(crate) fn io(
        action: &'static str,
        path: impl Into<PathBuf>,
        source: std::io::Error,
    ) -> Self {
        ReportError::Io {
            action,
            path: path.into(),
            source,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refusals_read_as_sentences_naming_the_manifest() {
        let r = Refusal::NotEmpty {
            first: "notes.txt".into(),
        };
        assert_eq!(
            r.to_string(),
            "it is not empty (first entry: `notes.txt`) and has no .sortie-manifest.json, so \
             sortie did not write it"
        );
        let r = Refusal::ManifestOtherTool {
            tool: "other".into(),
        };
        assert_eq!(
            r.to_string(),
            "its .sortie-manifest.json names the tool \"other\", not \"sortie\""
        );
    }
}
