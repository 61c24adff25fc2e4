//! Mission Planner / ArduPilot `QGC WPL 110` text files: the reader and the writer.
//!
//! After the header line, one row per item, tab- or space-separated: index, current,
//! frame, command, param1…param4, latitude, longitude, altitude, autocontinue (mavlink.io,
//! "File Formats"). Row 0 is home (altitude AMSL, whatever its frame says); the rows'
//! indices must count 0, 1, 2, … because a DO_JUMP names its target by that number. The
//! writer emits tab-separated rows (QGroundControl's reader splits on tabs), keeps every
//! field's text as it was, renumbers the rows and remaps each DO_JUMP's target.

use std::collections::HashMap;
use std::path::Path;

use crate::build::Slots;
use crate::items::{ItemList, RawItem};
use crate::{commands, Geodetic, ItemRef, PlanError};

const FIELDS: usize = 12;

/// One row as the file has it.
#[derive(Debug, Clone)]
struct Row {
    fields: Vec<String>,
    command: u16,
    /// A DO_JUMP's target row.
    jump_target: Option<usize>,
}

/// What is kept of a WPL file to write it back.
#[derive(Debug, Clone)]
pub(crate) struct Doc {
    header: String,
    rows: Vec<Row>,
    newline: &'static str,
}

fn field_err(path: &Path, line: usize, expected: impl Into<String>) -> PlanError {
    PlanError::Field {
        path: path.to_path_buf(),
        field: format!("line {line}"),
        expected: expected.into(),
    }
}

pub(crate) fn read(path: &Path, text: &str) -> Result<(ItemList, Doc), PlanError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let newline = if text.contains("\r\n") { "\r\n" } else { "\n" };
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim_end_matches('\r')))
        .filter(|(_, l)| !l.trim().is_empty());
    let (hline, header) = lines
        .next()
        .ok_or_else(|| field_err(path, 1, "the header `QGC WPL 110`, got an empty file"))?;
    let words: Vec<&str> = header.split_whitespace().collect();
    if words != ["QGC", "WPL", "110"] {
        return Err(field_err(
            path,
            hline,
            format!("the header `QGC WPL 110`, got {:?}", header.trim()),
        ));
    }
    let mut rows = Vec::new();
    let mut items = Vec::new();
    let mut home = None;
    for (line, text) in lines {
        let fields: Vec<&str> = text.split_whitespace().collect();
        let seq = rows.len();
        let at = ItemRef {
            index: seq,
            sub: None,
            line: Some(line),
        };
        let label = format!("row {seq} (line {line})");
        let err = |f: &str, e: String| PlanError::Item {
            path: path.to_path_buf(),
            item: at,
            label: label.clone(),
            field: f.to_string(),
            expected: e,
        };
        if fields.len() != FIELDS {
            return Err(err(
                "row",
                format!(
                    "{FIELDS} fields (index, current, frame, command, param1…param4, latitude, \
                     longitude, altitude, autocontinue), got {}",
                    fields.len()
                ),
            ));
        }
        if fields[0].parse::<usize>().ok() != Some(seq) {
            return Err(err(
                "index",
                format!(
                    "{seq} (rows numbered 0, 1, 2, … in order), got {:?}",
                    fields[0]
                ),
            ));
        }
        let frame = fields[2]
            .parse::<u32>()
            .map_err(|_| err("frame", format!("a MAV_FRAME number, got {:?}", fields[2])))?;
        let command = fields[3]
            .parse::<u16>()
            .map_err(|_| err("command", format!("a MAV_CMD number, got {:?}", fields[3])))?;
        const NAMES: [&str; 7] = [
            "param1",
            "param2",
            "param3",
            "param4",
            "latitude (param5)",
            "longitude (param6)",
            "altitude (param7)",
        ];
        let mut params = [0.0; 7];
        for k in 0..7 {
            let s = fields[4 + k];
            params[k] = match s.parse::<f64>() {
                Ok(v) if v.is_finite() => v,
                _ => {
                    let named = format!("{label} ({} {command})", commands::name(command));
                    return Err(PlanError::Item {
                        path: path.to_path_buf(),
                        item: at,
                        label: named,
                        field: NAMES[k].to_string(),
                        expected: format!("a finite number, got {s:?}"),
                    });
                }
            };
        }
        let jump_target = (command == commands::DO_JUMP)
            .then_some(params[0])
            .filter(|t| *t >= 0.0 && t.fract() == 0.0)
            .map(|t| t as usize);
        rows.push(Row {
            fields: fields.iter().map(|s| s.to_string()).collect(),
            command,
            jump_target,
        });
        if seq == 0 {
            let [.., lat, lon, alt] = params;
            if !((-90.0..=90.0).contains(&lat) && (-180.0..=180.0).contains(&lon)) {
                return Err(err(
                    "home latitude, longitude",
                    format!("degrees within ±90, ±180, got {lat}, {lon}"),
                ));
            }
            home = Some(Geodetic {
                lat_deg: lat,
                lon_deg: lon,
                alt_m: alt,
            });
            continue;
        }
        items.push(RawItem {
            at,
            label,
            top: seq,
            command,
            frame,
            params,
            jump_id: Some(seq as i64),
        });
    }
    let home = home.ok_or_else(|| {
        field_err(
            path,
            hline + 1,
            "row 0, the home position, after the header; the file has no rows",
        )
    })?;
    Ok((
        ItemList {
            home,
            items,
            default_speed_mps: None,
            notes: Vec::new(),
        },
        Doc {
            header: header.trim().to_string(),
            rows,
            newline,
        },
    ))
}

impl Doc {
    /// The file with one DO_CHANGE_SPEED row per slot and the old ones of type 0/1 removed.
    pub(crate) fn write(
        &self,
        path: &Path,
        slots: &Slots,
        speeds: &[f64],
    ) -> Result<String, PlanError> {
        let slot_at: HashMap<usize, usize> = slots
            .tops
            .iter()
            .enumerate()
            .map(|(s, &t)| (t, s))
            .collect();
        // The rows to write: Ok(original row) or Err(slot speed).
        let mut out: Vec<Result<usize, f64>> = Vec::with_capacity(self.rows.len() + speeds.len());
        let mut first_seq: Vec<Option<usize>> = vec![None; self.rows.len()];
        for (i, first) in first_seq.iter_mut().enumerate() {
            if let Some(&s) = slot_at.get(&i) {
                *first = Some(out.len());
                out.push(Err(speeds[s]));
            }
            if slots.removable.contains(&i) {
                continue;
            }
            first.get_or_insert(out.len());
            out.push(Ok(i));
        }
        let mut text = String::new();
        text.push_str(&self.header);
        text.push_str(self.newline);
        for (seq, entry) in out.iter().enumerate() {
            let fields: Vec<String> = match *entry {
                Ok(i) => {
                    let row = &self.rows[i];
                    let mut f = row.fields.clone();
                    f[0] = seq.to_string();
                    if row.command == commands::DO_JUMP {
                        if let Some(t) = row.jump_target {
                            let new = first_seq
                                .get(t..)
                                .and_then(|rest| rest.iter().flatten().next().copied())
                                .ok_or_else(|| PlanError::Write {
                                    path: path.to_path_buf(),
                                    message: format!(
                                        "the DO_JUMP of row {i} to row {t} would point past the \
                                         last row"
                                    ),
                                })?;
                            f[4] = new.to_string();
                        }
                    }
                    f
                }
                Err(speed) => [
                    seq.to_string(),
                    "0".into(),
                    "0".into(),
                    commands::DO_CHANGE_SPEED.to_string(),
                    "1".into(),
                    format!("{speed}"),
                    "-1".into(),
                    "0".into(),
                    "0".into(),
                    "0".into(),
                    "0".into(),
                    "1".into(),
                ]
                .to_vec(),
            };
            text.push_str(&fields.join("\t"));
            text.push_str(self.newline);
        }
        Ok(text)
    }
}
