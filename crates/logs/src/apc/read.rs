//! The reader of the file's text: the column names, numbers with their printed precision,
//! raw rows and blocks, the checks of each line, and the table assembled from them.

use super::*;

/// Column names, in file order, for error messages.
pub(super) const COLUMNS: [&str; 15] = [
    "V(mph)",
    "J",
    "Pe",
    "Ct",
    "Cp",
    "PWR(Hp)",
    "Torque(In-Lbf)",
    "Thrust(Lbf)",
    "PWR(W)",
    "Torque(N-m)",
    "Thrust(N)",
    "THR/PWR(g/W)",
    "Mach",
    "Reyn",
    "FOM",
];

/// A printed number and the half-width of its printing rounding.
#[derive(Debug, Clone, Copy)]
pub(super) struct Num {
    /// The value.
    pub(super) v: f64,
    /// Half a unit in its last printed digit.
    pub(super) hw: f64,
}

/// A data row as read: its line, how many columns it printed, and the numbers.
pub(super) struct RawRow {
    /// 1-based line in the file.
    pub(super) line: usize,
    /// Columns printed.
    pub(super) n: usize,
    /// The numbers, in [`COLUMNS`] order.
    pub(super) f: [Num; 15],
}

/// A `PROP RPM =` block as read.
pub(super) struct RawBlock {
    /// `PROP RPM =`.
    pub(super) rpm: f64,
    /// 1-based line of that header.
    pub(super) line: usize,
    /// Its data rows.
    pub(super) rows: Vec<RawRow>,
}

/// The table from the blocks as read: the title's diameter and pitch, the layout, the
/// fitted coefficient scales, SI rows; static thrust must increase with rpm.
pub(super) fn assemble(
    file: &Path,
    title_line: usize,
    title: String,
    blocks: &[RawBlock],
    skipped: Vec<SkippedRow>,
    ncols: Option<usize>,
) -> Result<PropTable, DataError> {
    let (diameter_in, pitch_in) = parse_title(&title).ok_or_else(|| {
        DataError::at(
            file,
            title_line,
            format!(
                "expected a title like `5x3.7E-3` (diameter x pitch in inches), found `{title}`"
            ),
        )
    })?;
    let ncols = ncols.unwrap_or(8);
    let format = if ncols == 8 {
        ApcFormat::Legacy2015
    } else {
        ApcFormat::V2020
    };

    let (ct_scale, cp_scale, scales_fitted) = fit_scales(blocks, diameter_in * IN_TO_M);
    let mut out_blocks = Vec::with_capacity(blocks.len());
    for b in blocks {
        let rows = b
            .rows
            .iter()
            .map(|r| build_row(r, b.rpm, ct_scale, cp_scale))
            .collect();
        out_blocks.push(RpmBlock {
            rpm: b.rpm,
            line: b.line,
            rows,
        });
    }
    // Static thrust must increase with rpm, so that thrust can be an interpolation variable.
    for w in out_blocks.windows(2) {
        let (a, b) = (&w[0].rows[0], &w[1].rows[0]);
        if b.thrust_n <= a.thrust_n {
            return Err(DataError::at(
                file,
                b.line,
                format!(
                    "static thrust not increasing with rpm: {} N at {} rpm follows {} N \
                     at {} rpm",
                    b.thrust_n, w[1].rpm, a.thrust_n, w[0].rpm
                ),
            ));
        }
    }
    Ok(PropTable {
        source: file.to_path_buf(),
        name: title,
        diameter_in,
        pitch_in,
        format,
        blocks: out_blocks,
        skipped_rows: skipped,
        ct_scale,
        cp_scale,
        scales_fitted,
    })
}

/// The column count of a block's header line `s` (line `ln`): 8 (2015 layout), 14 or 15
/// (v2020), the same in every block (`prev`).
pub(super) fn header_columns(
    s: &str,
    ln: usize,
    prev: Option<usize>,
    file: &Path,
) -> Result<usize, DataError> {
    if !is_header(s) {
        return Err(DataError::at(
            file,
            ln,
            format!(
                "expected the column header line `V J Pe Ct Cp PWR ...` after `PROP RPM =`, \
                 found `{s}`"
            ),
        ));
    }
    let n = s.split_whitespace().count();
    if !matches!(n, 8 | 14 | 15) {
        return Err(DataError::at(
            file,
            ln,
            format!("expected a header of 8, 14 or 15 columns, found {n}"),
        ));
    }
    if let Some(prev) = prev {
        if prev != n {
            return Err(DataError::at(
                file,
                ln,
                format!("header has {n} columns, earlier blocks have {prev}"),
            ));
        }
    }
    Ok(n)
}

/// The numbers of data row `s` (line `ln`), which must have `want` columns.
pub(super) fn data_row(s: &str, ln: usize, want: usize, file: &Path) -> Result<RawRow, DataError> {
    let mut f = [Num { v: 0.0, hw: 0.0 }; 15];
    let mut n = 0;
    for tok in s.split_whitespace() {
        if n < 15 {
            f[n] = match parse_num(tok) {
                Some(x) => x,
                None if n < want => {
                    return Err(DataError::at(
                        file,
                        ln,
                        format!(
                            "column {} (`{}`): expected a number, found `{tok}`",
                            n + 1,
                            COLUMNS[n]
                        ),
                    ))
                }
                None => Num { v: 0.0, hw: 0.0 },
            };
        }
        n += 1;
    }
    if n != want {
        return Err(DataError::at(
            file,
            ln,
            format!("expected {want} columns, found {n}"),
        ));
    }
    Ok(RawRow { line: ln, n, f })
}

/// Appends `row` to the current block: the static row (V = 0) first, then increasing
/// airspeed.
pub(super) fn push_row(
    block: Option<&mut RawBlock>,
    row: RawRow,
    file: &Path,
) -> Result<(), DataError> {
    let ln = row.line;
    let v = row.f[0].v;
    let Some(b) = block else {
        return Err(DataError::at(file, ln, "data row outside a block"));
    };
    match b.rows.last() {
        None if v != 0.0 => {
            return Err(DataError::at(
                file,
                ln,
                format!(
                    "expected the static row (V = 0) first in the block, \
                     found V = {v}"
                ),
            ))
        }
        Some(prev) if v <= prev.f[0].v => {
            return Err(DataError::at(
                file,
                ln,
                format!(
                    "airspeed not increasing: V = {v} mph follows {} (line {})",
                    prev.f[0].v, prev.line
                ),
            ))
        }
        _ => {}
    }
    b.rows.push(row);
    Ok(())
}

pub(super) fn parse_num(tok: &str) -> Option<Num> {
    let v: f64 = tok.parse().ok()?;
    if !v.is_finite() {
        return None;
    }
    let hw = if tok.contains(['e', 'E']) {
        v.abs() * 5e-7
    } else {
        match tok.find('.') {
            Some(p) => 0.5 * 10f64.powi(-((tok.len() - p - 1) as i32)),
            None => 0.5,
        }
    };
    Some(Num { v, hw })
}

/// Parses the title token, e.g. `5x3.7E-3` → (5, 3.7), `9.5x5MR` → (9.5, 5).
pub(super) fn parse_title(tok: &str) -> Option<(f64, f64)> {
    let (d, rest) = tok.split_once(['x', 'X'])?;
    let d: f64 = d.parse().ok()?;
    let end = rest
        .find(|c: char| !(c.is_ascii_digit() || c == '.'))
        .unwrap_or(rest.len());
    let p: f64 = rest[..end].parse().ok()?;
    (d > 0.0 && p.is_finite()).then_some((d, p))
}

pub(super) fn is_header(s: &str) -> bool {
    let mut it = s.split_whitespace();
    it.next() == Some("V") && it.next() == Some("J")
}
