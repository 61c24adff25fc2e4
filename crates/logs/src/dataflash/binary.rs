//! The binary DataFlash framing (`.bin`): every message is `A3 95 <type>` and a payload
//! whose length the type's `FMT` declares; `FMT` (type 128, 89 bytes) is the only layout
//! known in advance.

use std::collections::BTreeMap;

use super::collect::{Collector, Record};
use super::format::{self, Format, FMT_LENGTH, FMT_TYPE};

/// The two bytes every binary message begins with.
pub const HEADER: [u8; 2] = [0xA3, 0x95];

/// Why the framing stopped, and at which byte.
#[derive(Debug)]
pub(crate) struct FrameError {
    pub offset: u64,
    pub why: String,
}

fn err(offset: usize, why: String) -> FrameError {
    FrameError {
        offset: offset as u64,
        why,
    }
}

/// Reads every message of `bytes` into `out`, in file order.
pub(crate) fn decode(bytes: &[u8], out: &mut Collector) -> Result<(), FrameError> {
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
    let mut mult_table: BTreeMap<u8, f64> = BTreeMap::new();
    let mut at = 0;
    while at < bytes.len() {
        let Some(head) = bytes.get(at..at + 3) else {
            return Err(err(
                at,
                format!(
                    "truncated: the file ends inside the header of the message that starts \
                     here (file length {} bytes)",
                    bytes.len()
                ),
            ));
        };
        if head[..2] != HEADER {
            return Err(err(
                at,
                format!(
                    "corrupt: expected a message header A3 95, found {:02X} {:02X}",
                    head[0], head[1]
                ),
            ));
        }
        let type_id = head[2];
        let Some(f) = formats[usize::from(type_id)].as_ref() else {
            return Err(err(
                at,
                format!("corrupt: message type {type_id} has no FMT before it"),
            ));
        };
        let Some(msg) = bytes.get(at..at + f.length) else {
            return Err(err(
                at,
                format!(
                    "truncated: the file ends inside this `{}` message ({} bytes; file \
                     length {} bytes)",
                    f.name,
                    f.length,
                    bytes.len()
                ),
            ));
        };
        let payload = &msg[3..];
        out.push(f, Record::Bin(payload));
        match meta_message(f, payload).map_err(|why| err(at, format!("corrupt: {why}")))? {
            Meta::Format(new) => {
                let slot = usize::from(new.type_id);
                formats[slot] = Some(new);
            }
            Meta::Mult(id, m) => {
                mult_table.insert(id, m);
            }
            Meta::Units(ty, ids) => {
                if let Some(target) = formats[usize::from(ty)].as_mut() {
                    target.set_mults(&ids, &mult_table);
                }
            }
            Meta::None => {}
        }
        at += msg.len();
    }
    Ok(())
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

fn meta_message(f: &Format, payload: &[u8]) -> Result<Meta, String> {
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
                return Err(format!("FMT redefines FMT with length {}", new.length));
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
