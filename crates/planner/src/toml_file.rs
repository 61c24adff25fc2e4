//! TOML input files (vehicles, missions, studies): reading and parsing with errors that
//! name the file and the line, column or field ([`LoadError`]).

use std::path::{Path, PathBuf};

use serde::Deserialize;
use sortie_energy::ParamError;
use thiserror::Error;

use sortie_logs::DataError;

/// A file that could not be loaded: names the file and the line or field.
#[derive(Debug, Error)]
pub enum LoadError {
    /// The file could not be read.
    #[error("{file}: cannot read: {source}")]
    Io {
        /// The file.
        file: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// TOML syntax or a key of the wrong type, unknown or missing.
    #[error("{file}:{line}:{column}: {message}")]
    Syntax {
        /// The file.
        file: PathBuf,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// What the parser expected.
        message: String,
    },
    /// A value that parses but is not physically possible.
    #[error("{file}: field `{}`: {}", .error.field, .error.reason)]
    Param {
        /// The file.
        file: PathBuf,
        /// The field and the reason.
        error: ParamError,
    },
    /// A data file the vehicle refers to (the APC table) could not be read.
    #[error("{0}")]
    Data(#[from] DataError),
}

impl LoadError {
    /// A parameter error for `file`.
    pub fn param(file: &Path, error: ParamError) -> Self {
        LoadError::Param {
            file: file.to_path_buf(),
            error,
        }
    }
}

/// Reads `path` and deserializes it as TOML, mapping errors to file, line and column.
pub fn read_toml<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<T, LoadError> {
    let text = std::fs::read_to_string(path).map_err(|source| LoadError::Io {
        file: path.to_path_buf(),
        source,
    })?;
    parse_toml(&text, path)
}

/// Deserializes TOML `text` that came from `path`.
pub fn parse_toml<T: for<'de> Deserialize<'de>>(text: &str, path: &Path) -> Result<T, LoadError> {
    toml::from_str(text).map_err(|e| {
        let (line, column) = e.span().map(|s| line_col(text, s.start)).unwrap_or((1, 1));
        LoadError::Syntax {
            file: path.to_path_buf(),
            line,
            column,
            message: e.message().trim().to_string(),
        }
    })
}

/// 1-based line and column of byte `offset` in `text`.
pub fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, column)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_and_column_of_an_offset() {
        assert_eq!(line_col("ab\ncd\nef", 0), (1, 1));
        assert_eq!(line_col("ab\ncd\nef", 4), (2, 2));
        assert_eq!(line_col("ab\ncd\nef", 6), (3, 1));
    }
}
