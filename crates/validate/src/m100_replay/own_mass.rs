//! The replay with each flight's payload estimated from its own climb (issue #18, item 4:
//! "if you estimate each flight's mass from its own take-off hover for the replay, say so
//! and report both").
//!
//! The delivery flights do not hover after take-off: they climb straight to cruise
//! altitude at ≈ 3 m/s, near hover thrust. The **climb window** ([`climb_window`]) runs
//! from lift-off (the first row [`LIFTOFF_HEIGHT_M`] above the take-off point) to the
//! first row at [`CLIMB_TOP_FRACTION`] of the flight's largest height, at most
//! [`CLIMB_MAX_S`]. The payload is the one at which the replay's relative charge error
//! over that window, (predicted − measured)/measured, equals a target
//! ([`payload_from_climb_to`]: the secant method on the payload, [`SECANT_STEPS`] steps
//! from 0 and 0.5 kg, clamped to [`PAYLOAD_RANGE_KG`]). The whole flight is then
//! replayed with it.
//!
//! The target is what the model gets wrong about climbs in general: `validate-set` takes
//! the median climb error of the training flights at the model's own payload
//! ([`super::set::climb_target`]), so that only a flight's departure from the typical
//! climb is read as its payload. With a target of 0 ([`payload_from_climb`]) the climb's
//! model error is read as payload too: on the Matrice 100 flights the model over-predicts
//! the climb by a median 2–4 % (depending on the vehicle file), the payloads come out
//! light and the rest of the flight is under-predicted by a median 5–7 %.
//!
//! This is **not** a prediction from the route: the climb is part of the compared window
//! (≈ 15–25 % of its charge), so the figure it gives is partly fitted to the flight
//! itself. It tells how much of the replay's scatter the unknown per-flight payload
//! (0/250/500 g, not in the data) explains.

use serde::Serialize;

use super::{replay, M100Error, M100Model, M100Replay};
use sortie_logs::m100::M100Log;

/// Height above the take-off point at which the vehicle has lifted off \[m\].
pub const LIFTOFF_HEIGHT_M: f64 = 2.0;
/// The climb window ends at this fraction of the flight's largest height.
pub const CLIMB_TOP_FRACTION: f64 = 0.8;
/// The climb window is at most this long \[s\].
pub const CLIMB_MAX_S: f64 = 30.0;
/// Shortest climb window the payload is estimated from \[s\].
pub const CLIMB_MIN_S: f64 = 5.0;
/// Secant steps on the payload.
pub const SECANT_STEPS: usize = 4;
/// Range of the estimated payload \[kg\] (on top of the vehicle's `mass_kg`).
pub const PAYLOAD_RANGE_KG: [f64; 2] = [-1.0, 1.5];

/// The replay with the flight's own climb payload.
#[derive(Debug, Clone, Serialize)]
pub struct OwnMassReplay {
    /// Climb window [s since the recording started].
    pub climb_window_s: (f64, f64),
    /// Estimated payload \[kg\] (on top of `mass_kg`).
    pub payload_kg: f64,
    /// The estimate hit [`PAYLOAD_RANGE_KG`].
    pub payload_clamped: bool,
    /// The replay of the whole flight with that payload.
    pub replay: M100Replay,
}

/// The climb window of `log` (module docs), or an error naming the log.
pub fn climb_window(log: &M100Log) -> Result<(f64, f64), M100Error> {
    let fail = |message: String| M100Error::Log {
        file: log.source.clone(),
        message,
    };
    let z0 = log.pos_enu_m.first().map(|p| p[2]).unwrap_or(0.0);
    let h_max = log.pos_enu_m.iter().map(|p| p[2] - z0).fold(0.0, f64::max);
    let lift = log
        .pos_enu_m
        .iter()
        .position(|p| p[2] - z0 > LIFTOFF_HEIGHT_M)
        .ok_or_else(|| fail(format!("no lift-off ({LIFTOFF_HEIGHT_M} m above take-off)")))?;
    let top = (lift..log.len())
        .find(|&i| log.pos_enu_m[i][2] - z0 >= CLIMB_TOP_FRACTION * h_max)
        .unwrap_or(log.len() - 1);
    let (t0, t1) = (log.t_s[lift], log.t_s[top].min(log.t_s[lift] + CLIMB_MAX_S));
    if t1 - t0 < CLIMB_MIN_S {
        return Err(fail(format!(
            "the climb lasts {:.1} s, shorter than {CLIMB_MIN_S} s: no payload estimate",
            t1 - t0
        )));
    }
    Ok((t0, t1))
}

/// (predicted − measured) / measured charge of `r` over the grid points in `w`.
fn window_charge_error(r: &M100Replay, w: (f64, f64)) -> Option<f64> {
    let (mut p, mut m) = (0.0, 0.0);
    for s in r.series.iter().filter(|s| s.t_s >= w.0 && s.t_s <= w.1) {
        p += s.i_pred_a;
        m += s.i_meas_a;
    }
    (m > 0.0).then(|| (p - m) / m)
}

/// The relative charge error of `r` (a replay of `log`) over `log`'s climb window.
pub fn climb_charge_error(log: &M100Log, r: &M100Replay) -> Result<f64, M100Error> {
    let w = climb_window(log)?;
    window_charge_error(r, w).ok_or_else(|| M100Error::Log {
        file: log.source.clone(),
        message: "no measured current in the climb window".into(),
    })
}

/// The payload of `log` from its climb and the replay with it (module docs).
pub fn payload_from_climb(log: &M100Log, model: &M100Model) -> Result<OwnMassReplay, M100Error> {
    payload_from_climb_to(log, model, 0.0)
}

/// The payload at which `log`'s climb has the relative charge error `target`.
pub fn payload_from_climb_to(
    log: &M100Log,
    model: &M100Model,
    target: f64,
) -> Result<OwnMassReplay, M100Error> {
    let w = climb_window(log)?;
    let run = |p: f64| -> Result<(M100Replay, f64), M100Error> {
        let mut m = model.clone();
        m.payload_kg = p;
        let r = replay(log, &m)?;
        let e = climb_charge_error(log, &r)? - target;
        Ok((r, e))
    };
    let (mut p0, mut p1) = (0.0, 0.5);
    let (_, mut e0) = run(p0)?;
    let (mut best, mut e1) = run(p1)?;
    let mut clamped = false;
    for _ in 0..SECANT_STEPS {
        if (e1 - e0).abs() < 1e-12 || e1.abs() < 1e-4 {
            break;
        }
        let next = p1 - e1 * (p1 - p0) / (e1 - e0);
        let c = next.clamp(PAYLOAD_RANGE_KG[0], PAYLOAD_RANGE_KG[1]);
        clamped = c != next;
        (p0, e0) = (p1, e1);
        p1 = c;
        let (r, e) = run(p1)?;
        (best, e1) = (r, e);
        if clamped {
            break;
        }
    }
    Ok(OwnMassReplay {
        climb_window_s: w,
        payload_kg: p1,
        payload_clamped: clamped,
        replay: best,
    })
}
