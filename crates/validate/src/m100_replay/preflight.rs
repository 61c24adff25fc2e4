//! Pre-flight prediction of a Matrice 100 delivery flight from its route alone (issue #5,
//! item 4): what a pre-flight check would have been told before take-off.
//!
//! # What is read off the log ([`extract_route`])
//! Only the route and the settings an operator gives the autopilot:
//! - the **motors-on window** (first to last row whose current exceeds the model's
//!   `motors_on_a`), its first row's position = the **take-off point**, its last row's =
//!   the **landing point**;
//! - the **cruise altitude**: the median height of the rows higher than
//!   [`CRUISE_HEIGHT_FRACTION`] of the largest height above the take-off point;
//! - the **corners**: the vertices of the horizontal path of those cruise rows,
//!   simplified by Ramer–Douglas–Peucker with tolerance [`CORNER_TOLERANCE_M`] (the
//!   triangle's two far corners; the first and last vertex are the tops of the climb and
//!   the descent), keeping only vertices where the path turns by at least
//!   [`CORNER_MIN_TURN_DEG`];
//! - the **cruise speed**: the 90th percentile of the horizontal ground speed over the
//!   cruise rows (the commanded speed: the data set's clusters are 4.07, 6.02, 7.99, 9.91,
//!   11.69 m/s for 4…12 m/s commands);
//! - the **climb and descent rates**: the time-weighted mean vertical speed of the rows
//!   climbing (descending) faster than 0.2 m/s before (after) the cruise rows, i.e. the
//!   autopilot's vertical-speed setting including its slow final descent;
//! - the **wind**: the mean over the airborne rows of `v_ground − v_air` (anemometer),
//!   horizontal, used as the mission's constant wind;
//! - the **air density**: ISA at the take-off altitude; the **initial SoC**: OCV⁻¹ of the
//!   rest voltage before the window (as the replay).
//!
//! # The mission ([`mission_from_route`])
//! Waypoints: take-off point → above it at cruise altitude → the corners → above the
//! landing point → landing point; per-leg speed limits climb rate, cruise speed …,
//! descent rate; the planner's default corner stops (> 60° turns come to rest, as the
//! M100 does at the triangle's corners); payload = the model's payload; Δt =
//! [`PREFLIGHT_DT_S`]. [`sortie_planner::check::evaluate`] then flies it through minimum snap,
//! flatness, the rotor model and the electrical model (paper eq. 1–15).
//!
//! # What is compared
//! The predicted consumed charge (`summary.charge_ah` of the check) against the measured
//! charge ∫I dt over the whole motors-on window of the log (trapezoid on the rows,
//! across gaps too: a gap is a missing sample, not a missing discharge).

use std::path::Path;

use serde::Serialize;

use super::{soc_from_ocv, M100Error, M100Model, REST_WINDOW_S};
use sortie_dynamics::flatness::Vec3;
use sortie_logs::m100::M100Log;
use sortie_planner::check::{evaluate, CheckResult};
use sortie_planner::mission::{EnvironmentConfig, Mission, MissionFile};
use sortie_planner::vehicle::FlightVehicle;

/// Rows higher than this fraction of the largest height above take-off are cruise rows.
pub const CRUISE_HEIGHT_FRACTION: f64 = 0.8;
/// Ramer–Douglas–Peucker tolerance of the corner detection \[m\] (GNSS ±2 m RMS).
pub const CORNER_TOLERANCE_M: f64 = 8.0;
/// A vertex of the simplified path is a corner only if the path turns there by at least
/// this \[deg\] (the triangle's corners turn by > 90°).
pub const CORNER_MIN_TURN_DEG: f64 = 45.0;
/// Corners closer than this to the previous waypoint are dropped \[m\].
pub const MIN_LEG_M: f64 = 5.0;
/// Height above the take-off point under which the vehicle counts as on the ground \[m\].
pub const GROUND_HEIGHT_M: f64 = 1.5;
/// A recording that never climbs higher than this above its take-off point has no
/// route (a ground test) \[m\].
pub const MIN_ROUTE_HEIGHT_M: f64 = 5.0;
/// Time step of the pre-flight check \[s\].
pub const PREFLIGHT_DT_S: f64 = 0.05;

/// The route of a flight as read off its log (see the module docs).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Route {
    /// Motors-on window \[s\].
    pub window_s: (f64, f64),
    /// Take-off point, ENU about the log's first row \[m\].
    pub takeoff_m: Vec3,
    /// Landing point \[m\].
    pub landing_m: Vec3,
    /// Corners at cruise altitude, in flight order (not the points above take-off and
    /// landing) \[m\].
    pub corners_m: Vec<Vec3>,
    /// Cruise altitude, ENU z \[m\].
    pub cruise_z_m: f64,
    /// Cruise altitude above the take-off point \[m\].
    pub cruise_height_m: f64,
    /// Commanded cruise speed [m/s] (90th percentile of the cruise ground speed).
    pub cruise_speed_mps: f64,
    /// Mean climb rate [m/s].
    pub climb_rate_mps: f64,
    /// Mean descent rate [m/s] (positive).
    pub descent_rate_mps: f64,
    /// Mean ambient wind over the airborne rows, world ENU (z = 0) [m/s].
    pub wind_mps: Vec3,
    /// Take-off altitude as logged \[m\] (ISA density is taken there).
    pub takeoff_altitude_m: f64,
    /// Rest voltage before the window \[V\].
    pub rest_voltage_v: f64,
    /// SoC₀ = OCV⁻¹(rest voltage).
    pub soc_initial: f64,
    /// Measured consumed charge over the motors-on window \[Ah\].
    pub charge_meas_ah: f64,
    /// Measured duration of the motors-on window \[s\].
    pub window_duration_s: f64,
    /// The recording starts with the motors on (no ground idle): the plan starts at rest
    /// at the first row, SoC₀ from its voltage plus R₀·I.
    pub starts_in_air: bool,
}

/// The pre-flight prediction of one flight against what was measured.
#[derive(Debug, Clone, Serialize)]
pub struct Preflight {
    /// The route the mission was built from.
    pub route: Route,
    /// Planned mission time \[s\].
    pub mission_time_s: f64,
    /// Predicted consumed charge \[Ah\].
    pub charge_pred_ah: f64,
    /// Measured consumed charge over the motors-on window \[Ah\].
    pub charge_meas_ah: f64,
    /// (predicted − measured) / measured charge.
    pub charge_error_rel: f64,
    /// Predicted smallest terminal voltage \[V\].
    pub v_min_pred_v: f64,
    /// The check's verdict (cut-off, reserve, duty, thrust, tilt, speed, acceleration).
    pub feasible: bool,
}

/// The rows a route is read from: one time base, every series sampled on it (the
/// Matrice 100 CSV's own rows, or a [`sortie_logs::flight_log::FlightLog`] resampled by
/// [`crate::log_replay::route_rows`]).
#[derive(Debug, Clone, Copy)]
pub struct RouteRows<'a> {
    /// The log's file, for messages.
    pub source: &'a Path,
    /// Time \[s\].
    pub t_s: &'a [f64],
    /// Position, ENU about the log's origin \[m\].
    pub pos_enu_m: &'a [Vec3],
    /// Ground velocity, ENU [m/s].
    pub vel_world_m_s: &'a [Vec3],
    /// Measured battery current \[A\].
    pub current_a: &'a [f64],
    /// Measured battery voltage \[V\].
    pub voltage_v: &'a [f64],
    /// Horizontal air-relative velocity, east and north [m/s], where an anemometer was
    /// logged (else the route's wind is zero).
    pub air_vel_en_m_s: Option<&'a [[f64; 2]]>,
    /// Altitude of the ENU origin \[m\].
    pub origin_alt_m: f64,
}

impl<'a> RouteRows<'a> {
    /// The rows of a Matrice 100 CSV log.
    pub fn of_m100(log: &'a M100Log) -> Self {
        Self {
            source: &log.source,
            t_s: &log.t_s,
            pos_enu_m: &log.pos_enu_m,
            vel_world_m_s: &log.vel_world_m_s,
            current_a: &log.current_a,
            voltage_v: &log.voltage_v,
            air_vel_en_m_s: Some(&log.air_vel_en_m_s),
            origin_alt_m: log.origin_lon_lat_alt[2],
        }
    }
}

fn percentile(mut v: Vec<f64>, p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    let x = p * (v.len().saturating_sub(1)) as f64;
    let (i, f) = (x.floor() as usize, x - x.floor());
    let j = (i + 1).min(v.len() - 1);
    v[i] + f * (v[j] - v[i])
}

/// Indices of the Ramer–Douglas–Peucker simplification of the 2-D polyline `p` with
/// tolerance `eps` (first and last point always kept), in order.
pub fn rdp(p: &[[f64; 2]], eps: f64) -> Vec<usize> {
    if p.len() < 3 {
        return (0..p.len()).collect();
    }
    let mut keep = vec![false; p.len()];
    keep[0] = true;
    keep[p.len() - 1] = true;
    let mut stack = vec![(0usize, p.len() - 1)];
    while let Some((a, b)) = stack.pop() {
        if b <= a + 1 {
            continue;
        }
        let (ax, ay) = (p[a][0], p[a][1]);
        let (dx, dy) = (p[b][0] - ax, p[b][1] - ay);
        let len = dx.hypot(dy);
        let (mut best, mut dmax) = (a, 0.0);
        for (i, q) in p.iter().enumerate().take(b).skip(a + 1) {
            let d = if len > 1e-9 {
                ((q[0] - ax) * dy - (q[1] - ay) * dx).abs() / len
            } else {
                (q[0] - ax).hypot(q[1] - ay)
            };
            if d > dmax {
                dmax = d;
                best = i;
            }
        }
        if dmax > eps {
            keep[best] = true;
            stack.push((a, best));
            stack.push((best, b));
        }
    }
    (0..p.len()).filter(|&i| keep[i]).collect()
}

/// Reads the route off `log` (module docs). Errors name the log: no motors-on window, no
/// climb. A recording that starts in the air is planned from its first row, flagged.
pub fn extract_route(log: &M100Log, model: &M100Model) -> Result<Route, M100Error> {
    extract_route_rows(&RouteRows::of_m100(log), model)
}

/// [`extract_route`] of any flight's [`RouteRows`].
pub fn extract_route_rows(log: &RouteRows, model: &M100Model) -> Result<Route, M100Error> {
    let (first, last) = motors_on_window(log, model)?;
    let t = &log.t_s;
    let (rest_v, starts_in_air) = rest_voltage_v(log, model, first);
    let (soc0, _) = soc_from_ocv(&model.powertrain, rest_v);
    if soc0 <= 0.0 {
        return Err(log_error(
            log,
            format!("pre-flight: rest voltage {rest_v:.3} V is at or below OCV(0)"),
        ));
    }
    let p = &log.pos_enu_m;
    let takeoff = p[first];
    let landing = p[last];
    let z0 = takeoff[2];
    let h_max = (first..=last).map(|k| p[k][2] - z0).fold(0.0, f64::max);
    if h_max < MIN_ROUTE_HEIGHT_M {
        return Err(log_error(
            log,
            format!("pre-flight: the vehicle never climbs more than {h_max:.1} m: no route"),
        ));
    }
    let cruise: Vec<usize> = (first..=last)
        .filter(|&k| p[k][2] - z0 > CRUISE_HEIGHT_FRACTION * h_max)
        .collect();
    let (c0, c1) = (cruise[0], cruise[cruise.len() - 1]);
    let cruise_z = percentile(cruise.iter().map(|&k| p[k][2]).collect(), 0.5);
    let hs: Vec<f64> = cruise
        .iter()
        .map(|&k| log.vel_world_m_s[k][0].hypot(log.vel_world_m_s[k][1]))
        .collect();
    let cruise_speed = percentile(hs, 0.9);
    let xy: Vec<[f64; 2]> = cruise.iter().map(|&k| [p[k][0], p[k][1]]).collect();
    let corners = cruise_corners(&xy, takeoff, landing, cruise_z);
    Ok(Route {
        window_s: (t[first], t[last]),
        takeoff_m: takeoff,
        landing_m: landing,
        corners_m: corners,
        cruise_z_m: cruise_z,
        cruise_height_m: cruise_z - z0,
        cruise_speed_mps: cruise_speed,
        climb_rate_mps: mean_vertical_rate(log, first..c0, 1.0),
        descent_rate_mps: mean_vertical_rate(log, c1..last, -1.0),
        wind_mps: mean_wind_mps(log, first, last, z0),
        takeoff_altitude_m: log.origin_alt_m + z0,
        rest_voltage_v: rest_v,
        soc_initial: soc0,
        charge_meas_ah: measured_charge_as(log, first, last) / 3600.0,
        window_duration_s: t[last] - t[first],
        starts_in_air,
    })
}

/// An error about `log` itself.
fn log_error(log: &RouteRows, message: String) -> M100Error {
    M100Error::Log {
        file: log.source.to_path_buf(),
        message,
    }
}

/// The motors-on window: the first and the last row whose current exceeds the model's
/// `motors_on_a`.
fn motors_on_window(log: &RouteRows, model: &M100Model) -> Result<(usize, usize), M100Error> {
    let on = model.motors_on_a;
    match (
        log.current_a.iter().position(|&i| i > on),
        log.current_a.iter().rposition(|&i| i > on),
    ) {
        (Some(first), Some(last)) => Ok((first, last)),
        _ => Err(log_error(
            log,
            format!("pre-flight: the measured current never exceeds {on} A: no flight"),
        )),
    }
}

/// The rest voltage before the window starting at row `first` [V], and whether the
/// recording starts in the air (fewer than three idle rows before it: then the first
/// row's voltage plus R₀·I, as the replay does).
fn rest_voltage_v(log: &RouteRows, model: &M100Model, first: usize) -> (f64, bool) {
    let t_start = log.t_s[first];
    let idle: Vec<f64> = (0..first)
        .filter(|&k| log.t_s[k] >= t_start - REST_WINDOW_S && log.current_a[k] < 2.0)
        .map(|k| log.voltage_v[k])
        .collect();
    if idle.len() < 3 {
        let r0 = model.powertrain.battery.params.r0_ohm;
        (log.voltage_v[first] + r0 * log.current_a[first], true)
    } else {
        (percentile(idle, 0.5), false)
    }
}

/// Time-weighted mean vertical speed of the rows `ks` moving faster than 0.2 m/s in the
/// direction `sign` (1 up: the climb before the cruise; −1 down: the descent after it)
/// [m/s]; 1 when there are none.
fn mean_vertical_rate(log: &RouteRows, ks: std::ops::Range<usize>, sign: f64) -> f64 {
    let t = &log.t_s;
    let (mut dz, mut dt) = (0.0, 0.0);
    for k in ks {
        let vz = sign * log.vel_world_m_s[k][2];
        if vz > 0.2 && k + 1 < log.t_s.len() {
            let h = t[k + 1] - t[k];
            dz += vz * h;
            dt += h;
        }
    }
    if dt > 0.0 {
        dz / dt
    } else {
        1.0
    }
}

/// The corners of the cruise path `xy` (flown at `cruise_z`) between `takeoff` and
/// `landing`: the vertices of its Ramer–Douglas–Peucker simplification at least
/// [`MIN_LEG_M`] from the previous one, without the shallow turns and without those too
/// close to the landing point.
fn cruise_corners(xy: &[[f64; 2]], takeoff: Vec3, landing: Vec3, cruise_z: f64) -> Vec<Vec3> {
    let keep = rdp(xy, CORNER_TOLERANCE_M);
    let mut corners: Vec<Vec3> = Vec::new();
    let mut prev = [takeoff[0], takeoff[1]];
    for &i in &keep[1..keep.len() - 1] {
        let q = xy[i];
        if (q[0] - prev[0]).hypot(q[1] - prev[1]) >= MIN_LEG_M {
            corners.push([q[0], q[1], cruise_z]);
            prev = q;
        }
    }
    drop_shallow_turns(&mut corners, takeoff, landing);
    while let Some(c) = corners.last() {
        if (c[0] - landing[0]).hypot(c[1] - landing[1]) < MIN_LEG_M {
            corners.pop();
        } else {
            break;
        }
    }
    corners
}

/// Keeps only real corners: drops the corner with the smallest turn of the path
/// `takeoff` → `corners` → `landing` while it turns by less than [`CORNER_MIN_TURN_DEG`]
/// (RDP keeps bends of a wind-blown straight leg too).
fn drop_shallow_turns(corners: &mut Vec<Vec3>, takeoff: Vec3, landing: Vec3) {
    loop {
        let mut pts: Vec<[f64; 2]> = vec![[takeoff[0], takeoff[1]]];
        pts.extend(corners.iter().map(|c| [c[0], c[1]]));
        pts.push([landing[0], landing[1]]);
        let turn = |i: usize| {
            let (a, b, c) = (pts[i - 1], pts[i], pts[i + 1]);
            let (u, v) = ([b[0] - a[0], b[1] - a[1]], [c[0] - b[0], c[1] - b[1]]);
            let cos = (u[0] * v[0] + u[1] * v[1]) / (u[0].hypot(u[1]) * v[0].hypot(v[1]));
            cos.clamp(-1.0, 1.0).acos().to_degrees()
        };
        let Some((i, a)) = (1..pts.len() - 1)
            .map(|i| (i, turn(i)))
            .min_by(|x, y| x.1.total_cmp(&y.1))
        else {
            break;
        };
        if a >= CORNER_MIN_TURN_DEG {
            break;
        }
        corners.remove(i - 1);
    }
}

/// Mean ambient wind `v_ground − v_air` over the airborne rows of the window
/// `first..=last` (higher than [`GROUND_HEIGHT_M`] above `z0`), horizontal [m/s].
fn mean_wind_mps(log: &RouteRows, first: usize, last: usize, z0: f64) -> Vec3 {
    let (mut w, mut n) = ([0.0; 2], 0usize);
    for (k, pk) in log.pos_enu_m.iter().enumerate().take(last + 1).skip(first) {
        if pk[2] - z0 > GROUND_HEIGHT_M {
            let v = log.vel_world_m_s[k];
            let Some(a) = log.air_vel_en_m_s.map(|a| a[k]) else {
                continue;
            };
            w[0] += v[0] - a[0];
            w[1] += v[1] - a[1];
            n += 1;
        }
    }
    if n > 0 {
        [w[0] / n as f64, w[1] / n as f64, 0.0]
    } else {
        [0.0; 3]
    }
}

/// Measured charge over the window `first..=last`: trapezoid over its rows [A·s].
fn measured_charge_as(log: &RouteRows, first: usize, last: usize) -> f64 {
    let (t, i) = (&log.t_s, &log.current_a);
    (first..last)
        .map(|k| 0.5 * (i[k] + i[k + 1]) * (t[k + 1] - t[k]))
        .sum()
}

/// The mission of `route` (module docs) for the vehicle file `vehicle_path`, carrying
/// `payload_kg`; `name` is the mission's path in messages (e.g. the log).
pub fn mission_from_route(
    route: &Route,
    vehicle_path: &Path,
    payload_kg: f64,
    name: &Path,
) -> Result<Mission, M100Error> {
    let zc = route.cruise_z_m;
    let (a, b) = (route.takeoff_m, route.landing_m);
    let mut waypoints = vec![a, [a[0], a[1], zc]];
    waypoints.extend(route.corners_m.iter().copied());
    let above_landing = [b[0], b[1], zc];
    let last = waypoints[waypoints.len() - 1];
    if (last[0] - b[0]).hypot(last[1] - b[1]) >= MIN_LEG_M {
        waypoints.push(above_landing);
    }
    waypoints.push(b);
    let legs = waypoints.len() - 1;
    let mut speeds = vec![route.cruise_speed_mps; legs];
    speeds[0] = route.climb_rate_mps;
    speeds[legs - 1] = route.descent_rate_mps;
    let vehicle = std::fs::canonicalize(vehicle_path).unwrap_or_else(|_| vehicle_path.into());
    let file = MissionFile {
        description: Some(format!("pre-flight prediction of {}", name.display())),
        vehicle: vehicle.to_string_lossy().into_owned(),
        waypoints,
        cruise_speed_mps: Some(route.cruise_speed_mps),
        leg_speeds_mps: Some(speeds),
        accel_mps2: None,
        hover_s: 0.0,
        stops: Vec::new(),
        corner_stop_deg: None,
        yaw: Default::default(),
        yaw_deg: 0.0,
        payload_mass_kg: payload_kg,
        i_payload_a: None,
        i_fcs_a: None,
        dt_s: Some(PREFLIGHT_DT_S),
        battery_model: Default::default(),
        constraints: Default::default(),
        environment: EnvironmentConfig {
            air_density_kg_m3: None,
            altitude_m: Some(route.takeoff_altitude_m),
            temperature_c: None,
            ..Default::default()
        },
        home: None,
    };
    // The route's wind vector is set as estimated (not through the file's speed and
    // direction keys, whose degrees would round it).
    let mut mission = Mission::from_file(file, name).map_err(M100Error::from)?;
    mission.environment.wind_m_s = route.wind_mps;
    Ok(mission)
}

/// Pre-flight prediction of `log`: [`extract_route`], [`mission_from_route`] for `fv`
/// (the same vehicle as `model`, whose payload is used), the initial SoC from the rest
/// voltage, [`evaluate`]. Errors name the log.
pub fn preflight(
    log: &M100Log,
    model: &M100Model,
    fv: &FlightVehicle,
) -> Result<(Preflight, CheckResult), M100Error> {
    preflight_rows(&RouteRows::of_m100(log), model, fv)
}

/// [`preflight`] of any flight's [`RouteRows`].
pub fn preflight_rows(
    log: &RouteRows,
    model: &M100Model,
    fv: &FlightVehicle,
) -> Result<(Preflight, CheckResult), M100Error> {
    let route = extract_route_rows(log, model)?;
    let mission = mission_from_route(&route, &fv.vehicle.path, model.payload_kg, log.source)?;
    let mut fv = fv.clone();
    fv.vehicle.powertrain.battery.params.soc_initial = route.soc_initial;
    let r = evaluate(&mission, &fv).map_err(|e| M100Error::Log {
        file: log.source.to_path_buf(),
        message: format!("pre-flight check: {e}"),
    })?;
    if r.summary.end_reason.name() != "inputs_exhausted" {
        return Err(M100Error::Log {
            file: log.source.to_path_buf(),
            message: format!(
                "pre-flight check: the predicted flight ended early ({}) at {:.1} s of {:.1} s",
                r.summary.end_reason.name(),
                r.summary.flight_time_s,
                r.mission_time_s
            ),
        });
    }
    let q = r.summary.charge_ah;
    let pf = Preflight {
        mission_time_s: r.mission_time_s,
        charge_pred_ah: q,
        charge_meas_ah: route.charge_meas_ah,
        charge_error_rel: (q - route.charge_meas_ah) / route.charge_meas_ah,
        v_min_pred_v: r.summary.v_b_min_v,
        feasible: r.feasible,
        route,
    };
    Ok((pf, r))
}
