//! The layouts `FMT` messages declare, the format characters, and the multipliers `FMTU`
//! and `MULT` attach to fields.
//!
//! Format characters (ArduPilot `AP_Logger/LogStructure.h`, the table pymavlink's
//! `DFReader` decodes by): `b` i8, `B` u8, `h` i16, `H` u16, `i` i32, `I` u32, `q` i64,
//! `Q` u64, `f` f32, `d` f64, `n` char\[4\], `N` char\[16\], `Z` char\[64\], `c` i16 × 0.01,
//! `C` u16 × 0.01, `e` i32 × 0.01, `E` u32 × 0.01, `L` i32 × 1e-7 (latitude/longitude
//! \[deg\]), `M` u8 (flight mode), `a` i16\[32\]. All little-endian.

/// The type id of `FMT` itself, and its fixed length (3-byte header + 86).
pub(crate) const FMT_TYPE: u8 = 128;
/// `FMT`'s message length in bytes, header included.
pub(crate) const FMT_LENGTH: usize = 89;

/// One message type's layout, as its `FMT` declares it.
#[derive(Clone, Debug)]
pub(crate) struct Format {
    /// The type id (the third header byte of a binary message).
    pub type_id: u8,
    /// Message length in bytes, the 3-byte header included.
    pub length: usize,
    /// The message name (`BAT`, `CURR`, …).
    pub name: String,
    /// One format character per column.
    pub chars: Vec<u8>,
    /// Column names.
    pub columns: Vec<String>,
    /// Offset of each column in the payload (after the header).
    pub offsets: Vec<usize>,
    /// Per column, the multiplier `FMTU` gives (`None`: none given or not numeric).
    pub mults: Option<Vec<Option<f64>>>,
    /// The column that holds the time stamp and its unit \[µs per count\].
    pub time: Option<(usize, f64)>,
    /// The column that numbers instances (`Instance`, `Inst`, `I`, or `C` for the EKF core).
    pub instance: Option<usize>,
}

/// Size in bytes of a format character's field; `None` for an unknown character.
pub(crate) fn char_size(c: u8) -> Option<usize> {
    Some(match c {
        b'b' | b'B' | b'M' => 1,
        b'h' | b'H' | b'c' | b'C' => 2,
        b'i' | b'I' | b'f' | b'e' | b'E' | b'L' | b'n' => 4,
        b'q' | b'Q' | b'd' => 8,
        b'N' => 16,
        b'Z' | b'a' => 64,
        _ => return None,
    })
}

/// What a format character's raw integer is divided by (`c`/`C`/`e`/`E` 100, `L` 1e7;
/// dividing, as pymavlink does, gives the correctly rounded 52.0381719 where multiplying
/// by 1e-7 gives 52.038171899999995).
pub(crate) fn char_divisor(c: u8) -> f64 {
    match c {
        b'c' | b'C' | b'e' | b'E' => 100.0,
        b'L' => 1e7,
        _ => 1.0,
    }
}

/// `raw` × `mult`, as a division by 1/`mult` for a multiplier below 1 (the rounding of
/// [`char_divisor`]).
pub(crate) fn apply_mult(raw: f64, mult: f64) -> f64 {
    if mult > 0.0 && mult < 1.0 {
        raw / (1.0 / mult)
    } else {
        raw * mult
    }
}

/// Whether a format character holds text (`n`, `N`, `Z`) or an array (`a`), not a number.
pub(crate) fn is_text(c: u8) -> bool {
    matches!(c, b'n' | b'N' | b'Z' | b'a')
}

/// Whether a format character is an integer that no character scale applies to.
pub(crate) fn is_plain_integer(c: u8) -> bool {
    matches!(c, b'b' | b'B' | b'h' | b'H' | b'i' | b'I' | b'q' | b'Q')
}

/// The value of a numeric field of a binary payload, scaled by its format character;
/// `None` for text or a field outside the payload.
pub(crate) fn decode(c: u8, b: &[u8]) -> Option<f64> {
    let a = |n: usize| b.get(..n);
    let raw = match c {
        b'b' => f64::from(a(1)?[0] as i8),
        b'B' | b'M' => f64::from(a(1)?[0]),
        b'h' | b'c' => f64::from(i16::from_le_bytes(a(2)?.try_into().ok()?)),
        b'H' | b'C' => f64::from(u16::from_le_bytes(a(2)?.try_into().ok()?)),
        b'i' | b'e' | b'L' => f64::from(i32::from_le_bytes(a(4)?.try_into().ok()?)),
        b'I' | b'E' => f64::from(u32::from_le_bytes(a(4)?.try_into().ok()?)),
        b'q' => i64::from_le_bytes(a(8)?.try_into().ok()?) as f64,
        b'Q' => u64::from_le_bytes(a(8)?.try_into().ok()?) as f64,
        b'f' => f64::from(f32::from_le_bytes(a(4)?.try_into().ok()?)),
        b'd' => f64::from_le_bytes(a(8)?.try_into().ok()?),
        _ => return None,
    };
    Some(raw / char_divisor(c))
}

/// A NUL-padded text field as a string (bytes after the first NUL dropped, non-UTF-8
/// replaced).
pub(crate) fn text(b: &[u8]) -> String {
    let end = b.iter().position(|&c| c == 0).unwrap_or(b.len());
    String::from_utf8_lossy(&b[..end]).trim().to_string()
}

/// Why an `FMT` (binary message or text line) does not declare a usable layout.
#[derive(Debug, PartialEq, thiserror::Error)]
pub(crate) enum FmtError {
    /// The name is empty or not letters, digits and `_`.
    #[error("FMT of type {type_id}: name `{name}` is not a message name (letters and digits)")]
    Name { type_id: u8, name: String },
    /// A format character outside ArduPilot's table.
    #[error(
        "FMT of `{name}`: unknown format character `{}` (expected one of \
         bBhHiIqQfdnNZcCeELMa)",
        .character.escape_default()
    )]
    Character { name: String, character: char },
    /// The declared message length is not the header plus the fields' sizes.
    #[error(
        "FMT of `{name}`: length {length} does not match its format `{format}` \
         (3 header bytes + {payload})"
    )]
    Length {
        name: String,
        length: usize,
        format: String,
        payload: usize,
    },
    /// More column names than format characters.
    #[error("FMT of `{name}`: {columns} columns for {characters} format characters")]
    Columns {
        name: String,
        columns: usize,
        characters: usize,
    },
    /// An `FMT` that redefines `FMT` itself with another length.
    #[error("FMT redefines FMT with length {0} (expected {FMT_LENGTH})")]
    RedefinesFmt(usize),
    /// A text `FMT` line with fewer than its five fields.
    #[error("FMT line with {0} fields: expected `FMT, type, length, name, format, columns`")]
    LineFields(usize),
    /// A text `FMT` line whose type is not a number 0–255.
    #[error("FMT type `{0}`: expected a number 0–255")]
    LineType(String),
    /// A text `FMT` line whose length is not a number.
    #[error("FMT length `{0}`: expected a number of bytes")]
    LineLength(String),
}

impl Format {
    /// A layout from the fields of an `FMT`; the error says what is wrong with it.
    pub fn new(
        type_id: u8,
        length: usize,
        name: &str,
        chars: &str,
        columns: &str,
    ) -> Result<Format, FmtError> {
        let name = name.trim();
        if name.is_empty() || !name.bytes().all(|c| c.is_ascii_alphanumeric() || c == b'_') {
            return Err(FmtError::Name {
                type_id,
                name: name.to_string(),
            });
        }
        let chars: Vec<u8> = chars.trim().bytes().collect();
        let columns: Vec<String> = columns
            .split(',')
            .map(|c| c.trim().to_string())
            .filter(|c| !c.is_empty())
            .collect();
        let mut offsets = Vec::with_capacity(chars.len());
        let mut at = 0;
        for &c in &chars {
            let size = char_size(c).ok_or_else(|| FmtError::Character {
                name: name.to_string(),
                character: char::from(c),
            })?;
            offsets.push(at);
            at += size;
        }
        if 3 + at != length {
            return Err(FmtError::Length {
                name: name.to_string(),
                length,
                format: String::from_utf8_lossy(&chars).into_owned(),
                payload: at,
            });
        }
        if columns.len() > chars.len() {
            return Err(FmtError::Columns {
                name: name.to_string(),
                columns: columns.len(),
                characters: chars.len(),
            });
        }
        // Fewer names than characters (ArduCopter 3.1's own `FMT` names 4 of its 5):
        // the last fields are unnamed.
        let mut columns = columns;
        columns.resize(chars.len(), String::new());
        let col = |n: &str| columns.iter().position(|c| c == n);
        // Old GPS messages carry the GPS time of week as `TimeMS` and the system time as `T`.
        let time = match (col("TimeUS"), col("TimeMS"), col("T"), col("Week")) {
            (Some(k), _, _, _) => Some((k, 1.0)),
            (None, _, Some(k), Some(_)) => Some((k, 1e3)),
            (None, Some(k), _, _) => Some((k, 1e3)),
            _ => None,
        };
        let instance = ["Instance", "Inst", "I", "C"].iter().find_map(|n| col(n));
        Ok(Format {
            type_id,
            length,
            name: name.to_string(),
            chars,
            columns,
            offsets,
            mults: None,
            time,
            instance,
        })
    }

    /// The index of column `name`.
    pub fn col(&self, name: &str) -> Option<usize> {
        self.columns.iter().position(|c| c == name)
    }

    /// A field's value from its decoded value (binary: raw × the format character's
    /// scale; text: as printed): where `FMTU` gives a multiplier, raw × that multiplier
    /// instead (the two agree where both exist, e.g. `c` and `B` = 1e-2).
    pub fn scaled(&self, col: usize, decoded: f64) -> f64 {
        match self
            .mults
            .as_ref()
            .and_then(|m| m.get(col).copied().flatten())
        {
            Some(m) => apply_mult(decoded * char_divisor(self.chars[col]), m),
            None => decoded,
        }
    }

    /// Attaches `FMTU`'s multiplier ids (one character per column) through the `MULT`
    /// table (id → factor; ArduPilot's fixed table for the ids no `MULT` defined).
    pub fn set_mults(&mut self, ids: &str, table: &std::collections::BTreeMap<u8, f64>) {
        let mults = self
            .chars
            .iter()
            .zip(ids.bytes().chain(std::iter::repeat(b'-')))
            .map(|(&c, id)| {
                if is_text(c) {
                    return None;
                }
                table.get(&id).copied().or_else(|| standard_mult(id))
            })
            .collect();
        self.mults = Some(mults);
    }
}

/// ArduPilot's multiplier ids (`LogStructure.h`): `0` 1, `1` 10, `2` 100, `A` 1e-1 …
/// `I` 1e-9, `!` 3.6, `/` 3600; `-` and `?` (none, unknown) give `None`.
pub(crate) fn standard_mult(id: u8) -> Option<f64> {
    Some(match id {
        b'2' => 1e2,
        b'1' => 1e1,
        b'0' => 1.0,
        b'A' => 1e-1,
        b'B' => 1e-2,
        b'C' => 1e-3,
        b'D' => 1e-4,
        b'E' => 1e-5,
        b'F' => 1e-6,
        b'G' => 1e-7,
        b'I' => 1e-9,
        b'!' => 3.6,
        b'/' => 3600.0,
        _ => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fmt_of_fmt_has_its_fixed_length() {
        let f = Format::new(128, 89, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns").unwrap();
        assert_eq!(f.offsets, [0, 1, 2, 6, 22]);
        let short = Format::new(128, 88, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns");
        assert_eq!(
            short.unwrap_err().to_string(),
            "FMT of `FMT`: length 88 does not match its format `BBnNZ` (3 header bytes + 86)"
        );
        let unknown = Format::new(1, 4, "X", "k", "A").unwrap_err();
        assert_eq!(
            unknown,
            FmtError::Character {
                name: "X".into(),
                character: 'k'
            }
        );
        let control = Format::new(1, 4, "X", "B\u{1}", "A")
            .unwrap_err()
            .to_string();
        assert!(
            control.contains("character `\\u{1}` (expected one of"),
            "{control}"
        );
        assert_eq!(
            Format::new(1, 4, "X", "B", "A,B").unwrap_err(),
            FmtError::Columns {
                name: "X".into(),
                columns: 2,
                characters: 1
            }
        );
        assert!(matches!(
            Format::new(7, 4, "B-T", "B", "A"),
            Err(FmtError::Name { type_id: 7, .. })
        ));
        let old = Format::new(128, 89, "FMT", "BBnNZ", "Type,Length,Name,Format").unwrap();
        assert_eq!(old.columns.len(), 5);
    }

    #[test]
    fn scales_of_the_format_characters() {
        assert_eq!(decode(b'c', &(-1234i16).to_le_bytes()), Some(-12.34));
        assert_eq!(decode(b'E', &1234u32.to_le_bytes()), Some(12.34));
        assert_eq!(
            decode(b'L', &520381719i32.to_le_bytes()),
            Some(52.038_171_9)
        );
        assert_eq!(decode(b'Q', &u64::MAX.to_le_bytes()), Some(u64::MAX as f64));
        assert_eq!(decode(b'f', &[0, 0]), None);
        assert_eq!(text(b"BAT\0\0"), "BAT");
    }

    #[test]
    fn fmtu_multiplier_replaces_the_character_scale() {
        let mut f = Format::new(9, 3 + 8 + 2 + 2, "CURR", "Qhc", "TimeUS,Volt,Curr").unwrap();
        f.set_mults("FBB", &Default::default());
        // `h` raw 1532 with multiplier B → 15.32; `c` already decoded 0.53 stays 0.53.
        assert!((f.scaled(1, 1532.0) - 15.32).abs() < 1e-12);
        assert!((f.scaled(2, 0.53) - 0.53).abs() < 1e-12);
        assert_eq!(f.time, Some((0, 1.0)));
    }
}
