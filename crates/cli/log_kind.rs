//! What kind of log a file holds, recognised from its first bytes — shared by `validate`
//! and `calibrate`.

use std::io::Read;
use std::path::Path;

use anyhow::{bail, Context, Result};
use sortie_logs::flight_log::FlightLog;

/// File endings of PX4 and ArduPilot logs (any case), by which a folder's logs are found
/// beside its CSV logs.
pub const AUTOPILOT_ENDINGS: [&str; 3] = [".ulg", ".bin", ".log"];

/// Whether `path`'s name ends in one of [`AUTOPILOT_ENDINGS`], in any case.
pub fn has_autopilot_ending(path: &Path) -> bool {
    let n = path.to_string_lossy().to_lowercase();
    AUTOPILOT_ENDINGS.iter().any(|e| n.ends_with(e))
}

/// The log families the commands read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LogKind {
    /// A NeuroBEM 400 Hz CSV (`mot 1`..`mot 4` columns).
    NeuroBem,
    /// A Matrice 100 delivery-data-set CSV, plain or gzip.
    M100,
    /// PX4 ULog or ArduPilot DataFlash (binary or text).
    Autopilot,
}

/// The kind of `path`, `None` when its first bytes are none of them.
pub fn sniff(path: &Path) -> Result<Option<LogKind>> {
    let mut head = [0u8; 4096];
    let n = std::fs::File::open(path)
        .and_then(|mut f| f.read(&mut head))
        .with_context(|| format!("{}: cannot read", path.display()))?;
    let head = &head[..n];
    if n == 0 {
        bail!("{}: the file is empty (0 bytes)", path.display());
    }
    if sortie_logs::ulog::is_ulog(head)
        || sortie_logs::dataflash::is_bin(head)
        || sortie_logs::dataflash::is_text(head)
    {
        return Ok(Some(LogKind::Autopilot));
    }
    if head.starts_with(&[0x1f, 0x8b]) {
        return Ok(Some(LogKind::M100)); // the M100 set is the one shipped gzipped
    }
    let text = String::from_utf8_lossy(head);
    let first = text.lines().next().unwrap_or("");
    Ok(if first.contains("mot 1") {
        Some(LogKind::NeuroBem)
    } else if first.contains("battery_current") {
        Some(LogKind::M100)
    } else {
        None
    })
}

/// Reads a flight log ([`sortie_logs::read_flight_log`]) and says on stderr what of it
/// could not be read: where the file is cut ([`FlightLog::cut_at_byte`]) and the
/// message types skipped ([`FlightLog::skipped`]). Every command that reads PX4 or
/// ArduPilot logs reads them through here.
pub fn read_flight_log(path: &Path) -> Result<FlightLog> {
    let log = sortie_logs::read_flight_log(path)?;
    if log.topics.is_empty() {
        bail!(
            "{}: holds no data messages, only its header and definitions (a log cut short \
             before the flight, or a logger that never started): nothing to read",
            path.display()
        );
    }
    if let Some(at) = log.cut_at_byte {
        eprintln!(
            "note: {}: the file ends inside the message at byte {at}: read up to it, the \
             rest is missing (a logger stopped mid-message, or the file is cut short)",
            path.display()
        );
    }
    for s in &log.skipped {
        eprintln!(
            "note: {}: {} `{}` message{} skipped ({})",
            path.display(),
            s.count,
            s.name,
            if s.count == 1 { "" } else { "s" },
            s.why
        );
    }
    Ok(log)
}
