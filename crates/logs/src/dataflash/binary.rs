//! The binary DataFlash framing (`.bin`): every message is `A3 95 <type>` and a payload
//! whose length the type's `FMT` declares; `FMT` (type 128, 89 bytes) is the only layout
//! known in advance.

use std::collections::BTreeMap;

use super::collect::{reads, Collector, Record};
use super::format::{self, FmtError, Format, FMT_LENGTH, FMT_TYPE};

/// The two bytes every binary message begins with.
pub const HEADER: [u8; 2] = [0xA3, 0x95];

/// Why the framing stopped, and at which byte.
#[derive(Debug)]
pub(crate) struct FrameError {
    /// Byte offset of the message at fault.
    pub offset: u64,
    /// What is wrong with it.
    pub why: Why,
}

/// What is wrong with the message at a [`FrameError`]'s offset.
#[derive(Debug, thiserror::Error)]
pub(crate) enum Why {
    /// The file ends within a message's three header bytes.
    #[error(
        "truncated: the file ends inside the header of the message that starts here \
         (file length {file_length} bytes)"
    )]
    HeaderTruncated { file_length: usize },
    /// The two bytes are not `A3 95`.
    #[error("corrupt: expected a message header A3 95, found {:02X} {:02X}", .0[0], .0[1])]
    Header([u8; 2]),
    /// A type id no `FMT` declared before.
    #[error("corrupt: message type {0} has no FMT before it")]
    Undeclared(u8),
    /// The file ends within the message's declared length.
    #[error(
        "truncated: the file ends inside this `{name}` message ({length} bytes; file \
         length {file_length} bytes)"
    )]
    Truncated {
        name: String,
        length: usize,
        file_length: usize,
    },
    /// An `FMT` whose layout is refused.
    #[error("corrupt: {0}")]
    Fmt(#[from] FmtError),
}

fn err(offset: usize, why: impl Into<Why>) -> FrameError {
    FrameError {
        offset: offset as u64,
        why: why.into(),
    }
}

/// What [`decode`] read besides the messages: where the file was cut, what was skipped.
#[derive(Debug, Default)]
pub(crate) struct Decoded {
    /// The byte at which the message the file ends inside starts
    /// ([`FlightLog::cut_at_byte`](crate::flight_log::FlightLog::cut_at_byte)).
    pub cut_at_byte: Option<u64>,
    /// Types skipped for an inconsistent `FMT` (name, count, why), in order of their `FMT`.
    pub skipped: Vec<(String, usize, String)>,
}

/// A type whose `FMT` declares a length its format does not have: its messages are
/// stepped over by the declared length.
struct Skip {
    /// Index into [`Decoded::skipped`].
    entry: usize,
    length: usize,
}

/// Reads every message of `bytes` into `out`, in file order. A file that ends inside a
/// message after at least one flight message (not [`is_meta`]) is read up to that
/// message (its offset in [`Decoded::cut_at_byte`]); one cut before is an error. An `FMT` whose length
/// does not match its format is an error for a type the collector reads
/// ([`super::collect::reads`]) and skips that type's messages otherwise.
pub(crate) fn decode(bytes: &[u8], out: &mut Collector) -> Result<Decoded, FrameError> {
    let mut formats: Vec<Option<Format>> = vec![None; 256];
    formats[usize::from(FMT_TYPE)] = Some(
        Format::new(
            FMT_TYPE,
            FMT_LENGTH,
            "FMT",
            "BBnNZ",
            "Type,Length,Name,Format,Columns",
        )
        .expect("the FMT layout is valid"),
    );
    let mut skips: Vec<Option<Skip>> = (0..256).map(|_| None).collect();
    let mut done = Decoded::default();
    let mut data_messages = 0usize;
    let mut mult_table: BTreeMap<u8, f64> = BTreeMap::new();
    let mut at = 0;
    // The file ends inside the message at `at`: read up to it if data came before.
    let cut = |at: usize, why: Why, data_messages: usize| {
        if data_messages == 0 {
            Err(err(at, why))
        } else {
            Ok(Some(at as u64))
        }
    };
    while at < bytes.len() {
        let Some(head) = bytes.get(at..at + 3) else {
            let file_length = bytes.len();
            done.cut_at_byte = cut(at, Why::HeaderTruncated { file_length }, data_messages)?;
            break;
        };
        if head[..2] != HEADER {
            return Err(err(at, Why::Header([head[0], head[1]])));
        }
        let type_id = head[2];
        if let Some(skip) = &skips[usize::from(type_id)] {
            let (name, count, _) = &mut done.skipped[skip.entry];
            if at + skip.length > bytes.len() {
                let why = Why::Truncated {
                    name: name.clone(),
                    length: skip.length,
                    file_length: bytes.len(),
                };
                done.cut_at_byte = cut(at, why, data_messages)?;
                break;
            }
            *count += 1;
            at += skip.length;
            continue;
        }
        let Some(f) = formats[usize::from(type_id)].as_ref() else {
            return Err(err(at, Why::Undeclared(type_id)));
        };
        let Some(msg) = bytes.get(at..at + f.length) else {
            let why = Why::Truncated {
                name: f.name.clone(),
                length: f.length,
                file_length: bytes.len(),
            };
            done.cut_at_byte = cut(at, why, data_messages)?;
            break;
        };
        let payload = &msg[3..];
        out.push(f, Record::Bin(payload));
        if !is_meta(&f.name) {
            data_messages += 1;
        }
        match meta_message(f, payload) {
            Ok(Meta::Format(new)) => {
                let slot = usize::from(new.type_id);
                skips[slot] = None;
                formats[slot] = Some(new);
            }
            Ok(Meta::Mult(id, m)) => {
                mult_table.insert(id, m);
            }
            Ok(Meta::Units(ty, ids)) => {
                if let Some(target) = formats[usize::from(ty)].as_mut() {
                    target.set_mults(&ids, &mult_table);
                }
            }
            Ok(Meta::None) => {}
            // A layout that cannot be trusted, of a type nothing reads: step over it.
            Err(e @ FmtError::Length { .. })
                if f.type_id == FMT_TYPE
                    && payload[0] != FMT_TYPE
                    && usize::from(payload[1]) >= 3
                    && !reads(&format::text(&payload[2..6]))
                    && !is_meta(&format::text(&payload[2..6])) =>
            {
                let slot = usize::from(payload[0]);
                formats[slot] = None;
                skips[slot] = Some(Skip {
                    entry: done.skipped.len(),
                    length: usize::from(payload[1]),
                });
                let why = format!("byte {at}: {e}");
                done.skipped.push((format::text(&payload[2..6]), 0, why));
            }
            Err(e) => return Err(err(at, e)),
        }
        at += msg.len();
    }
    Ok(done)
}

/// Whether messages named `name` describe the log rather than the flight: layouts,
/// units, multipliers, parameters, text. A cut before any other message leaves nothing
/// to read; and their layouts are never skipped (the reader itself needs them).
fn is_meta(name: &str) -> bool {
    matches!(name, "FMT" | "FMTU" | "MULT" | "UNIT" | "PARM" | "MSG")
}

/// What a message says about other messages' layouts.
enum Meta {
    /// An `FMT`: a layout.
    Format(Format),
    /// A `MULT`: multiplier id → factor.
    Mult(u8, f64),
    /// An `FMTU`: the multiplier ids of a type's columns.
    Units(u8, String),
    None,
}

/// What message `f` says about layouts; an `FMT` that declares no usable one is an error.
fn meta_message(f: &Format, payload: &[u8]) -> Result<Meta, FmtError> {
    let num = |name: &str| {
        let k = f.col(name)?;
        format::decode(f.chars[k], payload.get(f.offsets[k]..)?)
    };
    Ok(match f.name.as_str() {
        "FMT" if f.type_id == FMT_TYPE => {
            let new = Format::new(
                payload[0],
                usize::from(payload[1]),
                &format::text(&payload[2..6]),
                &format::text(&payload[6..22]),
                &format::text(&payload[22..86]),
            )?;
            if new.type_id == FMT_TYPE && new.length != FMT_LENGTH {
                return Err(FmtError::RedefinesFmt(new.length));
            }
            Meta::Format(new)
        }
        "MULT" => match (num("Id"), num("Mult")) {
            (Some(id), Some(m)) if m.is_finite() => Meta::Mult(id as i64 as u8, m),
            _ => Meta::None,
        },
        "FMTU" => {
            let ids = f.col("MultIds").and_then(|k| {
                let o = f.offsets[k];
                Some(format::text(
                    payload.get(o..o + format::char_size(f.chars[k])?)?,
                ))
            });
            match (num("FmtType"), ids) {
                (Some(ty), Some(ids)) => Meta::Units(ty as u8, ids),
                _ => Meta::None,
            }
        }
        _ => Meta::None,
    })
}
