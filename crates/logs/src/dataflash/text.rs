//! The text DataFlash form (`.log`, as Mission Planner and MAVProxy write it): one
//! message per line, `NAME, field, field, …`, the layouts given by `FMT, type, length,
//! name, format, column,column,…` lines. Values are printed already scaled by their
//! format characters (a latitude as degrees, a `c` field as hundredths).
//!
//! Lines before the first `FMT` line (a banner such as `ArduCopter V3.1`) are skipped;
//! after it every non-blank line must be a declared message with as many fields as its
//! `FMT` has columns (a last text column may hold commas).

use std::collections::BTreeMap;

use super::collect::{Collector, Record, TextField};
use super::format::{self, FmtError, Format, FMT_LENGTH, FMT_TYPE};

/// Why a line was refused: its 1-based number and what was wrong.
#[derive(Debug)]
pub(crate) struct LineError {
    /// 1-based line number.
    pub line: usize,
    /// What is wrong with the line.
    pub why: Why,
}

/// What is wrong with the line of a [`LineError`].
#[derive(Debug, thiserror::Error)]
pub(crate) enum Why {
    /// A message name no `FMT` line declared before.
    #[error("`{0}` is not a declared message (no FMT line before it names it)")]
    Undeclared(String),
    /// Not as many fields as the message's `FMT` has columns.
    #[error("`{name}` has {found} fields, its FMT declares {declared} ({columns})")]
    FieldCount {
        name: String,
        found: usize,
        declared: usize,
        columns: String,
    },
    /// A numeric column that does not hold a number.
    #[error("`{name}` column {column} (`{column_name}`): expected a number, found `{found}`")]
    NotANumber {
        name: String,
        column: usize,
        column_name: String,
        found: String,
    },
    /// An `FMT` line whose layout is refused.
    #[error(transparent)]
    Fmt(#[from] FmtError),
    /// No `FMT` line anywhere.
    #[error("no FMT line: not a DataFlash text log")]
    NoFmt,
}

/// Whether `text` looks like a DataFlash text log: one of its first 64 lines is an
/// `FMT, <number>, …` line.
pub(crate) fn looks_like_text_log(bytes: &[u8]) -> bool {
    let head = &bytes[..bytes.len().min(16 * 1024)];
    String::from_utf8_lossy(head).lines().take(64).any(|l| {
        let mut f = l.split(',').map(str::trim);
        f.next() == Some("FMT") && f.next().is_some_and(|t| t.parse::<u8>().is_ok())
    })
}

/// Reads every line of `text` into `out`, in file order.
pub(crate) fn decode(text: &str, out: &mut Collector) -> Result<(), LineError> {
    let mut formats: BTreeMap<String, Format> = BTreeMap::new();
    let mut names_by_type: BTreeMap<u8, String> = BTreeMap::new();
    let mut mult_table: BTreeMap<u8, f64> = BTreeMap::new();
    let fmt = Format::new(
        FMT_TYPE,
        FMT_LENGTH,
        "FMT",
        "BBnNZ",
        "Type,Length,Name,Format,Columns",
    )
    .expect("the FMT layout is valid");
    let mut started = false;
    let mut values: Vec<TextField<'_>> = Vec::new();
    for (k, raw) in text.lines().enumerate() {
        let line = k + 1;
        let fail = |why: Why| LineError { line, why };
        let l = raw.trim_start_matches('\u{feff}').trim();
        if l.is_empty() {
            continue;
        }
        let fields: Vec<&str> = l.split(',').map(str::trim).collect();
        let name = fields[0];
        if name == "FMT" {
            started = true;
            let new = fmt_line(&fields).map_err(|e| fail(e.into()))?;
            names_by_type.insert(new.type_id, new.name.clone());
            let vals = [
                TextField::Num(f64::from(new.type_id)),
                TextField::Num(new.length as f64),
                TextField::Text(fields[3]),
                TextField::Text(fields[4]),
                TextField::Text(""),
            ];
            out.push(&fmt, Record::Text(&vals));
            formats.insert(new.name.clone(), new);
            continue;
        }
        if !started {
            continue; // the banner before the first FMT
        }
        let Some(f) = formats.get(name) else {
            return Err(fail(Why::Undeclared(name.to_string())));
        };
        let n = f.columns.len();
        let mut rest: Vec<&str> = fields[1..].to_vec();
        if rest.len() > n && n > 0 && f.chars[n - 1] == b'Z' {
            // A message text with commas: the last column takes the rest of the line.
            let tail_at = l
                .match_indices(',')
                .nth(n - 1)
                .map_or(l.len(), |(i, _)| i + 1);
            rest.truncate(n - 1);
            rest.push(l[tail_at..].trim());
        }
        if rest.len() != n && !(n == 0 && rest == [""]) {
            return Err(fail(Why::FieldCount {
                name: name.to_string(),
                found: rest.len(),
                declared: n,
                columns: f.columns.join(",").trim_end_matches(',').to_string(),
            }));
        }
        values.clear();
        for (c, v) in rest.iter().enumerate().take(n) {
            let ch = f.chars[c];
            values.push(if format::is_text(ch) {
                TextField::Text(v)
            } else {
                match v.parse::<f64>() {
                    Ok(x) => TextField::Num(x),
                    // A flight mode may be printed by name.
                    Err(_) if ch == b'M' => TextField::Text(v),
                    Err(_) => {
                        return Err(fail(Why::NotANumber {
                            name: name.to_string(),
                            column: c + 1,
                            column_name: f.columns[c].clone(),
                            found: v.to_string(),
                        }))
                    }
                }
            });
        }
        out.push(f, Record::Text(&values));
        match name {
            "MULT" => {
                let id = f
                    .col("Id")
                    .and_then(|c| rest.get(c))
                    .and_then(|v| mult_id(v));
                let m = f.col("Mult").and_then(|c| rest.get(c)?.parse::<f64>().ok());
                if let (Some(id), Some(m)) = (id, m.filter(|m| m.is_finite())) {
                    mult_table.insert(id, m);
                }
            }
            "FMTU" => {
                let ty = f
                    .col("FmtType")
                    .and_then(|c| rest.get(c)?.parse::<u8>().ok());
                let ids = f.col("MultIds").and_then(|c| rest.get(c)).copied();
                if let (Some(ty), Some(ids)) = (ty, ids) {
                    if let Some(target) = names_by_type.get(&ty).and_then(|n| formats.get_mut(n)) {
                        target.set_mults(ids, &mult_table);
                    }
                }
            }
            _ => {}
        }
    }
    if !started {
        return Err(LineError {
            line: 1,
            why: Why::NoFmt,
        });
    }
    Ok(())
}

/// `FMT, type, length, name, format, columns…` → its layout.
fn fmt_line(fields: &[&str]) -> Result<Format, FmtError> {
    if fields.len() < 5 {
        return Err(FmtError::LineFields(fields.len()));
    }
    let type_id = fields[1]
        .parse::<u8>()
        .map_err(|_| FmtError::LineType(fields[1].to_string()))?;
    let length = fields[2]
        .parse::<usize>()
        .map_err(|_| FmtError::LineLength(fields[2].to_string()))?;
    Format::new(
        type_id,
        length,
        fields[3],
        fields[4],
        &fields[5..].join(","),
    )
}

/// A `MULT` id as printed: one character, or its character code.
fn mult_id(v: &str) -> Option<u8> {
    match v.as_bytes() {
        [c] => Some(*c),
        _ => v.parse::<u8>().ok(),
    }
}
