//! Replay and pre-flight prediction over a folder of Matrice 100 logs (issue #5, item 5):
//! one [`FlightOutcome`] per file, in parallel (rayon), and the set's [`SetStats`].
//!
//! A flight's **kind** is read off its own log: `ground` (the current never exceeds the
//! motors-on threshold, or the vehicle never climbs
//! [`super::preflight::MIN_ROUTE_HEIGHT_M`]), `hover` (no corner at cruise altitude),
//! `cruise` (a climb, at least one corner at cruise altitude, a descent: the delivery
//! route; two corners for the full triangle). Unreadable files are
//! kept, with the reason ([`FlightOutcome::error`]).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use rayon::prelude::*;
use serde::Serialize;
use thiserror::Error;

use super::preflight::{extract_route, preflight, Preflight, Route};
use super::{replay, M100Error, M100Model, M100Replay};
use sortie_logs::m100::M100Log;
use sortie_logs::DataError;
use sortie_planner::progress::{Counter, NoProgress, Progress};
use sortie_planner::vehicle::FlightVehicle;

/// What a recording is (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FlightKind {
    /// Climb, at least one corner at cruise altitude, descent.
    Cruise,
    /// Airborne without a corner at cruise altitude.
    Hover,
    /// Motors never on.
    Ground,
    /// The file could not be read.
    Unreadable,
}

impl FlightKind {
    /// snake_case name.
    pub fn name(self) -> &'static str {
        match self {
            FlightKind::Cruise => "cruise",
            FlightKind::Hover => "hover",
            FlightKind::Ground => "ground",
            FlightKind::Unreadable => "unreadable",
        }
    }
}

/// Replay figures of one flight (the subset of [`M100Replay`] a table needs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ReplayRow {
    /// Measured charge over the compared grid points \[Ah\].
    pub charge_meas_ah: f64,
    /// Predicted charge over the same points \[Ah\].
    pub charge_pred_ah: f64,
    /// (predicted − measured) / measured charge.
    pub charge_error_rel: f64,
    /// (predicted − measured) / measured energy.
    pub energy_error_rel: f64,
    /// Current RMSE \[A\].
    pub current_rmse_a: f64,
    /// Current RMSE / mean measured current.
    pub current_rmse_rel: f64,
    /// Voltage RMSE \[V\].
    pub voltage_rmse_v: f64,
    /// Voltage RMSE / mean measured voltage.
    pub voltage_rmse_rel: f64,
    /// Mean measured voltage \[V\].
    pub mean_voltage_meas_v: f64,
    /// SoC₀ from the rest voltage.
    pub soc_initial: f64,
    /// SoC₀ was clamped to 1.
    pub soc_clamped: bool,
    /// Time inside gaps, not compared \[s\].
    pub gap_s: f64,
    /// When the model's pack emptied (the replay went on with SoC held at 0) \[s\].
    pub model_depleted_at_s: Option<f64>,
}

impl From<&M100Replay> for ReplayRow {
    fn from(r: &M100Replay) -> Self {
        let m = &r.metrics;
        Self {
            charge_meas_ah: m.charge_meas_ah,
            charge_pred_ah: m.charge_pred_ah,
            charge_error_rel: m.charge_error_rel,
            energy_error_rel: m.energy_error_rel,
            current_rmse_a: m.current_rmse_a,
            current_rmse_rel: m.current_rmse_rel,
            voltage_rmse_v: m.voltage_rmse_v,
            voltage_rmse_rel: m.voltage_rmse_rel,
            mean_voltage_meas_v: m.voltage_rmse_v / m.voltage_rmse_rel.max(1e-300),
            soc_initial: r.diagnostics.soc_initial,
            soc_clamped: r.diagnostics.soc_clamped,
            gap_s: r.diagnostics.gap_s,
            model_depleted_at_s: r.diagnostics.model_depleted_at_s,
        }
    }
}

/// Everything known about one recording.
#[derive(Debug, Clone, Serialize)]
pub struct FlightOutcome {
    /// The file.
    pub path: PathBuf,
    /// The file name without `.csv` / `.csv.gz`.
    pub flight: String,
    /// The flight number, when the name is one.
    pub number: Option<u32>,
    /// Its kind.
    pub kind: FlightKind,
    /// Its route (cruise and hover flights with a take-off).
    pub route: Option<Route>,
    /// Replay figures, or why there are none.
    pub replay: Result<ReplayRow, FlightError>,
    /// Pre-flight figures, or why there are none.
    pub preflight: Result<Preflight, FlightError>,
    /// The replay's relative charge error over the flight's climb window
    /// ([`super::own_mass::climb_charge_error`]) at the model's payload; `None` without a
    /// replay or a climb window.
    pub climb_error_rel: Option<f64>,
    /// The replay with the payload estimated from the flight's own climb
    /// ([`super::own_mass`], at the set's [`climb_target`]), and that payload \[kg\]; not
    /// a prediction from the route.
    pub replay_own_mass: Result<(f64, ReplayRow), FlightError>,
}

/// Why one flight has no replay or no pre-flight figure: the replay's error, shared
/// (cheap to clone) so that an unreadable file can give both the same reason. Serializes
/// as its message.
#[derive(Debug, Clone, Error)]
#[error(transparent)]
pub struct FlightError(Arc<M100Error>);

impl From<M100Error> for FlightError {
    fn from(e: M100Error) -> Self {
        Self(Arc::new(e))
    }
}

impl FlightError {
    /// The underlying error.
    pub fn error(&self) -> &M100Error {
        &self.0
    }
}

impl Serialize for FlightError {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl FlightOutcome {
    /// Why this flight lacks a replay or a pre-flight figure, if it does.
    pub fn error(&self) -> Option<String> {
        match (&self.replay, &self.preflight) {
            (Err(a), Err(b)) if a.to_string() == b.to_string() => Some(a.to_string()),
            (Err(a), Err(b)) => Some(format!("replay: {a}; pre-flight: {b}")),
            (Err(a), Ok(_)) => Some(format!("replay: {a}")),
            (Ok(_), Err(b)) => Some(format!("pre-flight: {b}")),
            _ => None,
        }
    }
}

/// The name of a log without its `.csv` or `.csv.gz` ending.
pub fn flight_name(path: &Path) -> String {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    name.strip_suffix(".csv.gz")
        .or_else(|| name.strip_suffix(".csv"))
        .unwrap_or(&name)
        .to_owned()
}

/// The `.csv` and `.csv.gz` files of `dir`, sorted by flight number (then name). A flight
/// present as both keeps the plain CSV.
pub fn list_logs(dir: &Path) -> Result<Vec<PathBuf>, DataError> {
    let rd = std::fs::read_dir(dir).map_err(|e| DataError::io(dir, e))?;
    let mut v: Vec<(Option<u32>, String, PathBuf)> = Vec::new();
    for e in rd {
        let e = e.map_err(|e| DataError::io(dir, e))?;
        let p = e.path();
        let n = p
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        if !(p.is_file() && (n.ends_with(".csv") || n.ends_with(".csv.gz"))) {
            continue;
        }
        let f = flight_name(&p);
        if let Some(i) = v.iter().position(|x| x.1 == f) {
            if n.ends_with(".csv") {
                v[i].2 = p;
            }
            continue;
        }
        v.push((f.parse().ok(), f, p));
    }
    v.sort_by(|a, b| (a.0.is_none(), a.0, &a.1).cmp(&(b.0.is_none(), b.0, &b.1)));
    Ok(v.into_iter().map(|x| x.2).collect())
}

/// Replay and pre-flight of one read log. Its own-climb replay needs the set's
/// [`climb_target`]: [`evaluate_files`] runs it once every flight is in; here it is left
/// as not run, and says so.
pub fn evaluate_log(
    path: &Path,
    log: &M100Log,
    model: &M100Model,
    fv: &FlightVehicle,
) -> FlightOutcome {
    let flight = flight_name(path);
    let number = flight.parse().ok();
    let full = replay(log, model);
    let climb_error_rel = full
        .as_ref()
        .ok()
        .and_then(|r| super::own_mass::climb_charge_error(log, r).ok());
    let replay = full.map(|r| ReplayRow::from(&r)).map_err(FlightError::from);
    let replay_own_mass = match &replay {
        Ok(_) => Err(FlightError::from(M100Error::Model(
            "own-climb replay not run: it needs the set's climb target (`evaluate_files`)".into(),
        ))),
        Err(e) => Err(e.clone()),
    };
    let on = log.current_a.iter().any(|&i| i > model.motors_on_a);
    let route = extract_route(log, model).map_err(FlightError::from);
    let climbs = log
        .pos_enu_m
        .iter()
        .map(|p| p[2] - log.pos_enu_m[0][2])
        .fold(0.0, f64::max)
        >= super::preflight::MIN_ROUTE_HEIGHT_M;
    let kind = match &route {
        _ if !on => FlightKind::Ground,
        Ok(r) if !r.corners_m.is_empty() => FlightKind::Cruise,
        Err(_) if !climbs && !log.current_a.first().is_some_and(|&i| i > 2.0) => FlightKind::Ground,
        _ => FlightKind::Hover,
    };
    let preflight = match &route {
        Ok(_) => preflight(log, model, fv)
            .map(|p| p.0)
            .map_err(FlightError::from),
        Err(e) => Err(e.clone()),
    };
    FlightOutcome {
        path: path.to_path_buf(),
        flight,
        number,
        kind,
        route: route.ok(),
        replay,
        preflight,
        climb_error_rel,
        replay_own_mass,
    }
}

/// The own-climb replay of `log` at `target` (`None`: no training flight gave one).
fn own_mass_replay(
    log: &M100Log,
    model: &M100Model,
    target: Option<f64>,
) -> Result<(f64, ReplayRow), FlightError> {
    let t = target.ok_or_else(|| {
        FlightError::from(M100Error::Model(
            "no climb target: no training cruise flight has a climb window".into(),
        ))
    })?;
    super::own_mass::payload_from_climb_to(log, model, t)
        .map(|o| (o.payload_kg, ReplayRow::from(&o.replay)))
        .map_err(FlightError::from)
}

/// The relative charge error the model makes, at its own payload, over the climb of a
/// typical training flight: the median of [`FlightOutcome::climb_error_rel`] over the
/// cruise flights that train ([`super::fit::is_training`]). The own-climb payload of
/// every flight is the one at which its climb has this error ([`super::own_mass`]: what
/// the model gets wrong about climbs in general is not read as the flight's payload).
/// `None` when no training cruise flight has a climb window.
pub fn climb_target(outcomes: &[FlightOutcome]) -> Option<f64> {
    let e: Vec<f64> = outcomes
        .iter()
        .filter(|o| o.kind == FlightKind::Cruise && o.number.is_some_and(super::fit::is_training))
        .filter_map(|o| o.climb_error_rel)
        .collect();
    percentile(&e, 0.5)
}

/// Reads and evaluates one file (an unreadable one becomes an outcome with the reason).
pub fn evaluate_file(path: &Path, model: &M100Model, fv: &FlightVehicle) -> FlightOutcome {
    match M100Log::read(path) {
        Ok(log) => evaluate_log(path, &log, model, fv),
        Err(e) => {
            let e = FlightError::from(M100Error::from(e));
            let flight = flight_name(path);
            FlightOutcome {
                path: path.to_path_buf(),
                number: flight.parse().ok(),
                flight,
                kind: FlightKind::Unreadable,
                route: None,
                replay: Err(e.clone()),
                climb_error_rel: None,
                replay_own_mass: Err(e.clone()),
                preflight: Err(e),
            }
        }
    }
}

/// Evaluates every file in parallel; the outcomes keep the order of `paths`.
pub fn evaluate_files(
    paths: &[PathBuf],
    model: &M100Model,
    fv: &FlightVehicle,
) -> Vec<FlightOutcome> {
    evaluate_files_observed(paths, model, fv, &NoProgress, "files")
}

/// [`evaluate_files`], reporting the files done to `progress` as stage `stage`.
pub fn evaluate_files_observed(
    paths: &[PathBuf],
    model: &M100Model,
    fv: &FlightVehicle,
    progress: &dyn Progress,
    stage: &str,
) -> Vec<FlightOutcome> {
    let count = Counter::new(progress, stage, paths.len() as u64);
    let mut out: Vec<FlightOutcome> = paths
        .par_iter()
        .map(|p| {
            let o = evaluate_file(p, model, fv);
            count.add(1);
            o
        })
        .collect();
    // Second pass: the own-climb replays at the training flights' climb error. The logs
    // are read again rather than all held in memory through the first pass.
    let target = climb_target(&out);
    let own = format!("{stage}: own-climb payloads");
    let count = Counter::new(progress, &own, out.len() as u64);
    out.par_iter_mut().for_each(|o| {
        if o.replay.is_ok() {
            o.replay_own_mass = match M100Log::read(&o.path) {
                Ok(log) => own_mass_replay(&log, model, target),
                Err(e) => Err(FlightError::from(M100Error::from(e))),
            };
        }
        count.add(1);
    });
    out
}

/// Linear-interpolation percentile (p in [0, 1]) of unsorted values; `None` if empty.
pub fn percentile(values: &[f64], p: f64) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let x = p * (v.len() - 1) as f64;
    let (i, f) = (x.floor() as usize, x - x.floor());
    let j = (i + 1).min(v.len() - 1);
    Some(v[i] + f * (v[j] - v[i]))
}

/// Median and 90th percentile of a set of values.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Spread {
    /// Number of values.
    pub n: usize,
    /// Median.
    pub median: Option<f64>,
    /// 90th percentile.
    pub p90: Option<f64>,
}

impl Spread {
    /// Of `values`.
    pub fn of(values: &[f64]) -> Self {
        Self {
            n: values.len(),
            median: percentile(values, 0.5),
            p90: percentile(values, 0.9),
        }
    }
}

/// Statistics of a group of flights (e.g. the cruise flights, or the held-out ones).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SetStats {
    /// Flights in the group.
    pub flights: usize,
    /// |replay charge error| (relative).
    pub replay_abs_charge_error: Spread,
    /// |pre-flight charge error| (relative).
    pub preflight_abs_charge_error: Spread,
    /// |replay charge error| with each flight's payload from its own climb (relative;
    /// [`super::own_mass`]: partly fitted to the flight).
    pub replay_own_mass_abs_charge_error: Spread,
    /// Replay current RMSE \[A\].
    pub current_rmse_a: Spread,
    /// Replay current RMSE / mean measured current.
    pub current_rmse_rel: Spread,
    /// Replay voltage RMSE \[V\].
    pub voltage_rmse_v: Spread,
    /// Replay voltage RMSE / mean measured voltage.
    pub voltage_rmse_rel: Spread,
}

impl SetStats {
    /// Statistics of the outcomes `pick` selects.
    pub fn of<'a>(outcomes: impl IntoIterator<Item = &'a FlightOutcome>) -> Self {
        let mut flights = 0;
        let (mut dq, mut pq, mut ia, mut ir, mut va, mut vr) =
            (vec![], vec![], vec![], vec![], vec![], vec![]);
        let mut oq = vec![];
        for o in outcomes {
            flights += 1;
            if let Ok(r) = &o.replay {
                dq.push(r.charge_error_rel.abs());
                ia.push(r.current_rmse_a);
                ir.push(r.current_rmse_rel);
                va.push(r.voltage_rmse_v);
                vr.push(r.voltage_rmse_rel);
            }
            if let Ok(p) = &o.preflight {
                pq.push(p.charge_error_rel.abs());
            }
            if let Ok((_, r)) = &o.replay_own_mass {
                oq.push(r.charge_error_rel.abs());
            }
        }
        Self {
            flights,
            replay_abs_charge_error: Spread::of(&dq),
            preflight_abs_charge_error: Spread::of(&pq),
            replay_own_mass_abs_charge_error: Spread::of(&oq),
            current_rmse_a: Spread::of(&ia),
            current_rmse_rel: Spread::of(&ir),
            voltage_rmse_v: Spread::of(&va),
            voltage_rmse_rel: Spread::of(&vr),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_flight_error_serializes_as_its_message_and_clones_share_it() {
        let e = FlightError::from(M100Error::Model("not a quadrotor (6 rotors)".into()));
        assert_eq!(
            serde_json::to_string(&e).unwrap(),
            "\"not a quadrotor (6 rotors)\""
        );
        let both = FlightOutcome {
            path: PathBuf::from("7.csv"),
            flight: "7".into(),
            number: Some(7),
            kind: FlightKind::Unreadable,
            route: None,
            replay: Err(e.clone()),
            climb_error_rel: None,
            replay_own_mass: Err(e.clone()),
            preflight: Err(e),
        };
        assert_eq!(both.error().as_deref(), Some("not a quadrotor (6 rotors)"));
    }
}
