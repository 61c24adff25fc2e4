//! Readers for the measured and published data sortie is checked against.
//!
//! - [`apc`]: APC propeller performance files (`PER3_*.dat`, both the v2020 14-column
//!   and the older 2015 8-column layout), converted to SI.
//! - [`neurobem`]: NeuroBEM 400 Hz flight logs (`merged_*_bemnn.csv` with 41 columns, or
//!   the 29-column "processed" files), read by column name.
//! - [`m100`]: DJI Matrice 100 delivery-flight logs (Rodrigues et al. 2021), plain or
//!   gzip, converted to local ENU, with a gap-aware resampler.
//! - [`ulog`]: PX4 ULog flight logs (`.ulg`, recognised by their magic bytes) read into the
//!   autopilot-neutral [`flight_log::FlightLog`]: topics, battery voltage and current per
//!   instance, local position and velocity (ENU), attitude, body rates, ESC speeds, motor
//!   outputs, air data, armed and landed states, dropouts.
//! - [`dataflash`]: ArduPilot DataFlash logs, binary `.bin` and text `.log`, into the same
//!   [`flight_log::FlightLog`] (fields found by their `FMT` labels).
//! - [`read_flight_log`]: any of these, and the Matrice 100 and NeuroBEM CSVs
//!   ([`m100::M100Log::to_flight_log`], [`neurobem::NeuroBemLog::to_flight_log`]), the
//!   format recognised from the content.
//!
//! Every reader refuses malformed input with a [`DataError`] naming the file, the
//! 1-based line (or, for a binary log, the byte offset of the record) and what was
//! expected.
#![warn(missing_docs)]

pub mod apc;
mod csv_lines;
pub mod dataflash;
mod error;
pub mod flight_log;
pub mod m100;
pub mod neurobem;
pub mod ulog;

pub use error::DataError;

use std::path::PathBuf;

/// Reads a flight log, its format recognised from its content, not its name: PX4 ULog
/// (magic bytes), ArduPilot DataFlash binary (`A3 95 80`) or text (`FMT, …` lines),
/// Matrice 100 CSV (plain or gzip; its header's column names), NeuroBEM CSV (its header).
/// Anything else, an empty file too, is refused naming the file and the formats that are
/// read.
pub fn read_flight_log(path: &std::path::Path) -> Result<flight_log::FlightLog, DataError> {
    let bytes = std::fs::read(path).map_err(|e| DataError::io(path, e))?;
    if bytes.is_empty() {
        return Err(DataError::whole(path, "the file is empty (0 bytes)"));
    }
    if ulog::is_ulog(&bytes) {
        return ulog::parse(&bytes, path);
    }
    if dataflash::is_bin(&bytes) {
        return dataflash::parse_bin(&bytes, path);
    }
    if bytes.starts_with(&[0x1f, 0x8b]) {
        // gzip: of the formats read, only Matrice 100 recordings come compressed.
        return m100::M100Log::read(path).map(|l| l.to_flight_log());
    }
    let header = csv_header(&bytes);
    if m100::REQUIRED_COLUMNS.iter().all(|c| header.contains(c)) {
        return m100::M100Log::read(path).map(|l| l.to_flight_log());
    }
    if neurobem::REQUIRED_COLUMNS
        .iter()
        .all(|c| header.contains(c))
    {
        return neurobem::NeuroBemLog::read(path).map(|l| l.to_flight_log());
    }
    if dataflash::is_text(&bytes) {
        let text = std::str::from_utf8(&bytes).map_err(|e| {
            DataError::at_offset(
                path,
                e.valid_up_to() as u64,
                "a DataFlash text log that is not UTF-8 text here",
            )
        })?;
        return dataflash::parse_text(text, path);
    }
    Err(DataError::whole(
        path,
        "not a flight log sortie can read: not a PX4 ULog (magic \"ULog\" 01 12 35), an \
         ArduPilot DataFlash log (binary: A3 95 80; text: `FMT, 128, …` lines), a Matrice \
         100 CSV or a NeuroBEM CSV (their header's column names); formats are recognised \
         from the content, not the file name",
    ))
}

/// The column names of a CSV's first line (empty when it is not text).
fn csv_header(bytes: &[u8]) -> Vec<&str> {
    let end = bytes
        .iter()
        .position(|&b| b == b'\n')
        .unwrap_or(bytes.len());
    std::str::from_utf8(&bytes[..end])
        .map(|h| {
            h.trim_start_matches('\u{feff}')
                .split(',')
                .map(str::trim)
                .collect()
        })
        .unwrap_or_default()
}

/// Environment variable naming the data folder.
pub const DATA_DIR_ENV: &str = "SORTIE_DATA_DIR";

/// `$SORTIE_DATA_DIR` names something that is not a folder.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{DATA_DIR_ENV}={}: not a folder (set {DATA_DIR_ENV} to the data folder, or unset it)", path.display())]
pub struct DataDirError {
    /// The path the variable names.
    pub path: PathBuf,
}

/// The data folder the user named with `$SORTIE_DATA_DIR`: `Ok(None)` when the variable is
/// unset or empty, `Ok(Some(dir))` when it names a folder, and an error naming the variable
/// and the path when it names anything else. There is no default: the tool never looks
/// for a data folder the user did not name.
pub fn configured_data_dir() -> Result<Option<PathBuf>, DataDirError> {
    match std::env::var_os(DATA_DIR_ENV) {
        Some(dir) if !dir.is_empty() => {
            let path = PathBuf::from(dir);
            if path.is_dir() {
                Ok(Some(path))
            } else {
                Err(DataDirError { path })
            }
        }
        _ => Ok(None),
    }
}

/// For examples and studies run from a checkout: `$SORTIE_DATA_DIR` if set, otherwise
/// `<repo_root>/../shared/data`. The `sortie` tool does not use it (see
/// [`configured_data_dir`]).
///
/// Nothing is checked; the folder may not exist.
pub fn data_dir(repo_root: &std::path::Path) -> PathBuf {
    match std::env::var_os(DATA_DIR_ENV) {
        Some(dir) if !dir.is_empty() => PathBuf::from(dir),
        _ => repo_root.join("..").join("shared").join("data"),
    }
}
