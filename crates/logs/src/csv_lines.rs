//! The line structure the CSV logs share (Matrice 100, NeuroBEM): a header line of
//! column names (a UTF-8 byte-order mark allowed) and data lines after it, blank lines
//! only at the end. Each reader maps the columns and parses the fields itself.

use std::path::Path;
use std::str::Lines;

use crate::DataError;

/// The header line of `lines` (the byte-order mark removed); an empty first line or
/// file is refused at line 1.
pub(crate) fn header<'a>(lines: &mut Lines<'a>, file: &Path) -> Result<&'a str, DataError> {
    lines
        .next()
        .map(|h| h.trim_start_matches('\u{feff}'))
        .filter(|h| !h.trim().is_empty())
        .ok_or_else(|| {
            DataError::at(
                file,
                1,
                "empty file: expected a header line of column names",
            )
        })
}

/// The data lines after the header with their 1-based line numbers, trailing blank lines
/// left out; a blank line followed by more data is refused at the blank line.
pub(crate) fn data_lines<'a>(
    lines: Lines<'a>,
    file: &'a Path,
) -> impl Iterator<Item = Result<(usize, &'a str), DataError>> + 'a {
    let mut blank_at: Option<usize> = None;
    lines.enumerate().filter_map(move |(idx, line)| {
        let ln = idx + 2;
        if line.trim().is_empty() {
            blank_at.get_or_insert(ln);
            return None;
        }
        Some(match blank_at {
            Some(b) => Err(DataError::at(file, b, "blank line inside the data")),
            None => Ok((ln, line)),
        })
    })
}
