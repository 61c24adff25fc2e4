//! ArduPilot DataFlash logs, binary (`.bin`) and text (`.log`), read into a [`FlightLog`]
//! by our own reader of the documented format (`AP_Logger`; pymavlink's `DFReader` is
//! the reference it is checked against). Why not the `ardupilot-binlog` crate: it panics
//! on some corrupt input and reads a truncated file as complete.
//!
//! `FMT` messages (type 128) declare every other message's layout ([`format`]); `FMTU`
//! and `MULT` attach multipliers to fields where the firmware writes them. Fields are
//! looked up by their `FMT` column names, so every firmware generation's layout reads:
//! - batteries: `BAT` (`Instance`/`Inst`), `BAT2`, `CURR`, `CURR2`: `Volt` \[V\], `Curr`
//!   \[A\]; old `CURR` messages without `FMTU` log both as integers in hundredths (`h`
//!   1532 = 15.32 V). A pack whose `BATT_MONITOR` (`BATTn_MONITOR`) parameter is 3
//!   (analog, voltage only), or whose current is never above 0 A, has no measured
//!   current; an instance that never logs a
//!   voltage above 0 V is not monitored (old firmwares write `CURR` with zeros when
//!   `BATT_MONITOR` = 0) and is left out;
//! - position: `POS` `Lat`, `Lng` \[deg\], `Alt` \[m AMSL\] (else `GPS` with a 3-D fix)
//!   → ENU about the EKF origin (`ORGN` type 0; else the first position sample);
//! - velocity: `XKF1`/`NKF1` `VN, VE, VD` (core 0) → ENU; else `GPS` `Spd`, `GCrs`, `VZ`;
//! - attitude: `ATT` `Roll, Pitch, Yaw` \[deg\] (ZYX, FRD → NED) → FLU → ENU quaternion;
//! - body rates: `IMU` (instance 0) `GyrX, GyrY, GyrZ` FRD \[rad/s\] → FLU;
//! - rotor speeds: `ESC` `RPM` per `Instance` (older `ESC1`…`ESC8`); motor outputs:
//!   `RCOU` `C1`… (older `Chan1`…) \[µs PWM\];
//! - air data: `BARO` (instance 0) `Press` \[Pa\], `Temp` \[°C\], `Alt` \[m\];
//! - segments: `ARM` `ArmState`, else `EV` events 10 armed / 11 disarmed; `EV` 18 land
//!   complete / 28 not landed. Both are written at a change, so the state before the first
//!   one is taken as its opposite.
//!
//! Time is each message's `TimeUS` \[µs\] or `TimeMS` \[ms\] (old `GPS`: `T`); `EV`
//! without a time field takes the latest stamp before it. The log's duration is that of
//! `IMU` ([`collect::DURATION_MESSAGE`]), else of the message with most samples.
//!
//! A binary file that ends inside a message is read up to that message, whose byte is
//! [`FlightLog::cut_at_byte`] (loggers stop mid-message when the power goes; of the 110
//! non-empty 2014–2015 copter logs of `erlerobot/logs`, 28 end so), unless nothing but
//! `FMT` messages came before it. A message without a header or an `FMT`, an `FMT` of a
//! message sortie reads whose length does not match its format, or a text line that is
//! not a declared message with its number of fields is an error naming the byte offset
//! (binary) or the line; such an `FMT` of a message sortie does not read skips that
//! message type ([`FlightLog::skipped`]).

mod binary;
pub(crate) mod collect;
mod format;
mod text;

use std::path::Path;

use crate::flight_log::{FlightLog, LogFormat, SkippedMessages};
use crate::DataError;

pub use collect::DURATION_MESSAGE;

/// Whether `bytes` begin like a binary DataFlash log: a message header `A3 95` and the
/// `FMT` type 128.
pub fn is_bin(bytes: &[u8]) -> bool {
    bytes.starts_with(&[0xA3, 0x95, 0x80])
}

/// Whether `bytes` look like a DataFlash text log: an `FMT, <type>, …` line among the
/// first 64 lines.
pub fn is_text(bytes: &[u8]) -> bool {
    text::looks_like_text_log(bytes)
}

/// Parses a binary DataFlash log; `source` names it in errors.
pub fn parse_bin(bytes: &[u8], source: &Path) -> Result<FlightLog, DataError> {
    if !is_bin(bytes) {
        return Err(DataError::whole(
            source,
            "not an ArduPilot DataFlash binary log: it does not begin with the header \
             A3 95 of an FMT message (type 128)",
        ));
    }
    let mut c = collect::Collector::default();
    let done = binary::decode(bytes, &mut c)
        .map_err(|e| DataError::at_offset(source, e.offset, e.why.to_string()))?;
    Ok(FlightLog {
        cut_at_byte: done.cut_at_byte,
        // A bad FMT of a type that never appears costs nothing.
        skipped: done
            .skipped
            .into_iter()
            .filter(|(_, count, _)| *count > 0)
            .map(|(name, count, why)| SkippedMessages { name, count, why })
            .collect(),
        ..c.finish(LogFormat::ArdupilotBin)
    })
}

/// Parses a DataFlash text log; `source` names it in errors.
pub fn parse_text(text: &str, source: &Path) -> Result<FlightLog, DataError> {
    let mut c = collect::Collector::default();
    text::decode(text, &mut c).map_err(|e| DataError::at(source, e.line, e.why.to_string()))?;
    Ok(c.finish(LogFormat::ArdupilotLog))
}
