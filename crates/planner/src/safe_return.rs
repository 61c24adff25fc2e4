//! The point of no return: along a checked mission, whether a return to home (RTL) from
//! each point — flown by the vehicle's autopilot ([`Autopilot`]: return altitude and
//! speeds), in the mission's air and wind, from the battery state the mission reached
//! there — still lands with the reserve and above the cut-off voltage.
//!
//! Each return is a mission of its own ([`return_path`] → [`return_mission`]) judged by
//! the same check as every mission ([`crate::check`], the same physics), its electrical
//! run resumed from the state the mission's trace recorded at that step
//! ([`CheckOptions::resume`], [`Trace::state_at`](sortie_energy::Trace::state_at)).
//! [`analyse`] evaluates an even grid of points in time in parallel, then bisects the
//! latest change from safe to unsafe to about a second.
//!
//! Not modelled: braking from the mission's velocity at the point (each return starts
//! from rest there, as the check's plans do), the autopilot's turn to the home heading,
//! PX4's `RTL_DESCEND_ALT` loiter and landing slow-down (one descent at the descent
//! speed), the cone of ArduPilot's `RTL_CONE_SLOPE`.

use rayon::prelude::*;
use sortie_energy::{BatteryState, ParamError};

use crate::check::{evaluate_observed_in, CheckError, CheckOptions, CheckResult, CheckWorkspace};
use crate::mission::{Mission, MissionFile};
use crate::progress::NoProgress;
use crate::vehicle::{Autopilot, FlightVehicle, LoadError};
use sortie_dynamics::flatness::v3;

/// Legs shorter than this are not flown \[m\] (and a point this close to home, vertically
/// and horizontally, has no return).
pub const MIN_LEG_M: f64 = 0.5;

/// Names of the constraints of a return's check that make it safe or not, in the order
/// a failure is reported: it flies to the end, V_B stays at or above the cut-off, and it
/// lands with at least the reserve.
pub const SAFETY_CONSTRAINTS: [&str; 3] = ["mission_complete", "battery_voltage", "soc_reserve"];

/// The largest speed along a leg `delta_m` (world ENU, z up) [m/s] whose horizontal part
/// is at most `s_h` and whose vertical part is at most `s_v_up` climbing (Δz > 0) or
/// `s_v_down` descending: with θ the leg's angle to the horizontal,
///
/// ```text
/// s = min(s_h / cos θ, s_v / sin θ)
/// ```
///
/// (a horizontal leg: `s_h`; a vertical one: `s_v`). A zero leg gets the smallest of the
/// three.
pub fn leg_speed_limit(delta_m: [f64; 3], s_h: f64, s_v_up: f64, s_v_down: f64) -> f64 {
    let h = delta_m[0].hypot(delta_m[1]);
    let v = delta_m[2].abs();
    let s_v = if delta_m[2] > 0.0 { s_v_up } else { s_v_down };
    if h == 0.0 && v == 0.0 {
        return s_h.min(s_v_up).min(s_v_down);
    }
    let len = h.hypot(v);
    let by_h = if h > 0.0 {
        s_h * len / h
    } else {
        f64::INFINITY
    };
    let by_v = if v > 0.0 {
        s_v * len / v
    } else {
        f64::INFINITY
    };
    by_h.min(by_v)
}

/// The route of a return to home from `from_m` to `home_m` (world ENU \[m\]): the points
/// with the speed limit of the leg ending at each ([`leg_speed_limit`] with the
/// autopilot's return, climb and descent speeds); the first point is `from_m` itself
/// (speed 0: no leg ends there).
///
/// As PX4's Return mode and ArduPilot's RTL fly it: climb vertically to
/// `home_z + return_altitude_m` if below it, fly horizontally to above home at that
/// height (or at the current height if higher), descend vertically onto home. Legs
/// shorter than [`MIN_LEG_M`] are not flown; a point within [`MIN_LEG_M`] of home
/// horizontally descends straight down (PX4's `RTL_MIN_DIST` behaviour, with
/// [`MIN_LEG_M`]); a point at home on the ground has an empty return.
pub fn return_path(from_m: [f64; 3], home_m: [f64; 3], ap: &Autopilot) -> Vec<([f64; 3], f64)> {
    let speed = |a: [f64; 3], b: [f64; 3]| {
        leg_speed_limit(
            v3::sub(b, a),
            ap.return_speed_mps,
            ap.climb_speed_mps,
            ap.descent_speed_mps,
        )
    };
    let mut path = vec![(from_m, 0.0)];
    let mut push = |p: [f64; 3]| {
        let last = path[path.len() - 1].0;
        if v3::norm(v3::sub(p, last)) >= MIN_LEG_M {
            path.push((p, speed(last, p)));
        }
    };
    let horizontal = (home_m[0] - from_m[0]).hypot(home_m[1] - from_m[1]);
    if horizontal >= MIN_LEG_M {
        let top = home_m[2] + ap.return_altitude_m;
        let cruise_z = if from_m[2] < top - MIN_LEG_M {
            top
        } else {
            from_m[2]
        };
        push([from_m[0], from_m[1], cruise_z]);
        push([home_m[0], home_m[1], cruise_z]);
    }
    push(home_m);
    if path.len() < 2 {
        path.clear();
    }
    path
}

/// The return along `path` (from [`return_path`], at least two points) as a mission:
/// `mission`'s vehicle, payload, loads, Δt, battery model, constraints, environment,
/// acceleration, yaw and corner stops, with these waypoints and leg speeds, no stops and
/// no hover; validated as every mission is ([`Mission::from_file`], errors name
/// `mission`'s file).
pub fn return_mission(mission: &Mission, path: &[([f64; 3], f64)]) -> Result<Mission, LoadError> {
    if path.len() < 2 {
        let e = ParamError::new(
            "waypoints",
            format!(
                "a return needs at least two points, got {} (no return from home)",
                path.len()
            ),
        );
        return Err(LoadError::param(&mission.path, e));
    }
    let file = MissionFile {
        description: Some(format!(
            "return to home from {:?}",
            path[0].0.map(|x| (x * 10.0).round() / 10.0)
        )),
        waypoints: path.iter().map(|p| p.0).collect(),
        leg_speeds_mps: Some(path[1..].iter().map(|p| p.1).collect()),
        hover_s: 0.0,
        stops: Vec::new(),
        ..mission.file.clone()
    };
    Mission::from_file(file, &mission.path)
}

/// How [`analyse`] samples the mission: the points of its even grid in time and the
/// resolution its bisection stops at. Built validated ([`ReturnOptions::new`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReturnOptions {
    grid: usize,
    resolution_s: f64,
}

impl Default for ReturnOptions {
    /// 40 grid points and 1 s: at most 40 + ⌈log₂(T/39 s)⌉ returns for a flight of T
    /// seconds (46 for 40 minutes).
    fn default() -> Self {
        Self {
            grid: 40,
            resolution_s: 1.0,
        }
    }
}

impl ReturnOptions {
    /// `grid` points (≥ 2: the first and the last flown step included) and a bisection
    /// down to `resolution_s` (finite, > 0) \[s\].
    pub fn new(grid: usize, resolution_s: f64) -> Result<Self, ParamError> {
        if grid < 2 {
            return Err(ParamError::new(
                "grid",
                format!("needs at least 2 points (the first and last step), got {grid}"),
            ));
        }
        if !(resolution_s.is_finite() && resolution_s > 0.0) {
            return Err(ParamError::new(
                "resolution_s",
                format!("must be positive and finite, got {resolution_s}"),
            ));
        }
        Ok(Self { grid, resolution_s })
    }
    /// Points of the even grid in time.
    pub fn grid(&self) -> usize {
        self.grid
    }
    /// Where the bisection stops \[s\].
    pub fn resolution_s(&self) -> f64 {
        self.resolution_s
    }
}

/// One point of the mission and the return from it.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ReturnPoint {
    /// Step of the mission's electrical trace (= sample).
    pub step: usize,
    /// Time into the mission \[s\].
    pub t_s: f64,
    /// Position \[m\], world ENU.
    pub position_m: [f64; 3],
    /// Distance flown along the mission's path to here \[m\].
    pub distance_m: f64,
    /// SoC when the return starts.
    pub soc_start: f64,
    /// Terminal voltage when the return starts \[V\].
    pub v_b_start_v: f64,
    /// SoC where the return ends: at landing, or where the battery stopped it.
    pub soc_landing: f64,
    /// Lowest terminal voltage of the return, its start and end included \[V\].
    pub v_b_min_v: f64,
    /// Duration of the return as flown \[s\] (0: no return needed).
    pub return_time_s: f64,
    /// Charge the return draws \[Ah\].
    pub charge_ah: f64,
    /// The return's [`SAFETY_CONSTRAINTS`] all hold.
    pub safe: bool,
    /// The first of them that fails and by how much (`None` when safe).
    pub reason: Option<String>,
}

/// The point of no return of a mission.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ReturnAnalysis {
    /// Every point evaluated (grid and bisection), in step order.
    pub points: Vec<ReturnPoint>,
    /// The safe side of the latest change from safe to unsafe along the mission (the
    /// point of no return, to the bisection's resolution); the last flown step when every
    /// point is safe; `None` when no point before the first unsafe one is safe.
    pub last_safe: Option<ReturnPoint>,
    /// Every evaluated point is safe.
    pub all_safe: bool,
    /// The unsafe point right after `last_safe` (the first point when `last_safe` is
    /// `None`); `None` when every point is safe.
    pub first_unsafe: Option<ReturnPoint>,
}

/// The point of no return of `mission` on `vehicle`, whose check gave `result`, home at
/// `home_m` (world ENU \[m\]; usually the first waypoint): see the module docs. Returns
/// from the steps 0..`result.trace.len()` (the part flown): `opts.grid()` points evenly
/// in time, the first and the last step included, evaluated in parallel (results in
/// step order whatever the thread count); then, between the latest safe grid point
/// followed by an unsafe one, a bisection to `opts.resolution_s()`. Each return is a
/// whole check ([`CheckOptions::resume`] at the state the trace recorded there), so the
/// cost is that of ≲ 50 checks of a return. An endurance (lap) check is refused
/// ([`CheckError::NotApplicable`]): its laps have no end to return from.
pub fn analyse(
    mission: &Mission,
    vehicle: &FlightVehicle,
    result: &CheckResult,
    home_m: [f64; 3],
    opts: &ReturnOptions,
) -> Result<ReturnAnalysis, CheckError> {
    if result.endurance.is_some() {
        return Err(CheckError::NotApplicable(
            "the point of no return is not analysed for an endurance (lap) check".to_owned(),
        ));
    }
    if let Some(k) = home_m.iter().position(|x| !x.is_finite()) {
        return Err(CheckError::NotApplicable(format!(
            "home position: coordinate {} is {}",
            ["x", "y", "z"][k],
            home_m[k]
        )));
    }
    let along = Along::new(mission, vehicle, result, home_m)?;
    let n = along.steps();
    let grid = grid_steps(n, opts.grid);
    let mut points: Vec<ReturnPoint> = grid
        .par_iter()
        .map_init(CheckWorkspace::new, |ws, &k| along.point(ws, k))
        .collect::<Result<_, _>>()?;
    // The latest safe grid point followed by an unsafe one.
    let change = (0..points.len().saturating_sub(1))
        .rev()
        .find(|&i| points[i].safe && !points[i + 1].safe);
    let (mut last_safe, mut first_unsafe) = match change {
        Some(i) => (Some(points[i].clone()), Some(points[i + 1].clone())),
        None if points.iter().all(|p| p.safe) => (points.last().cloned(), None),
        None => (None, points.iter().find(|p| !p.safe).cloned()),
    };
    if let (Some(lo), Some(hi)) = (&mut last_safe, &mut first_unsafe) {
        let tol = ((opts.resolution_s / mission.dt_s).round() as usize).max(1);
        let mut ws = CheckWorkspace::new();
        while hi.step - lo.step > tol {
            let mid = lo.step + (hi.step - lo.step) / 2;
            let p = along.point(&mut ws, mid)?;
            points.push(p.clone());
            if p.safe {
                *lo = p;
            } else {
                *hi = p;
            }
        }
    }
    points.sort_by_key(|p| p.step);
    Ok(ReturnAnalysis {
        all_safe: points.iter().all(|p| p.safe),
        points,
        last_safe,
        first_unsafe,
    })
}

/// `grid` steps evenly spread over 0..`n` (the first and the last included, no repeats).
fn grid_steps(n: usize, grid: usize) -> Vec<usize> {
    if n <= 1 {
        return vec![0];
    }
    let mut v: Vec<usize> = (0..grid)
        .map(|i| ((i as f64 * (n - 1) as f64) / (grid - 1) as f64).round() as usize)
        .collect();
    v.dedup();
    v
}

/// The flown mission as the returns see it.
struct Along<'a> {
    mission: &'a Mission,
    vehicle: &'a FlightVehicle,
    result: &'a CheckResult,
    home_m: [f64; 3],
    /// Distance flown along the path to each sample [m].
    distance_m: Vec<f64>,
}

impl<'a> Along<'a> {
    fn new(
        mission: &'a Mission,
        vehicle: &'a FlightVehicle,
        result: &'a CheckResult,
        home_m: [f64; 3],
    ) -> Result<Self, CheckError> {
        let pos = &result.samples.position_m;
        if result.trace.is_empty() || pos.is_empty() {
            return Err(CheckError::NotApplicable(
                "the check's result has no flown step".to_owned(),
            ));
        }
        let mut distance_m = Vec::with_capacity(pos.len());
        let mut d = 0.0;
        distance_m.push(d);
        for w in pos.windows(2) {
            d += v3::norm(v3::sub(w[1], w[0]));
            distance_m.push(d);
        }
        Ok(Self {
            mission,
            vehicle,
            result,
            home_m,
            distance_m,
        })
    }

    /// Steps flown.
    fn steps(&self) -> usize {
        self.result.trace.len()
    }

    /// The return from step `k`, checked in `ws`.
    fn point(&self, ws: &mut CheckWorkspace, k: usize) -> Result<ReturnPoint, CheckError> {
        let tr = &self.result.trace;
        let no_state = || CheckError::Model {
            t_s: k as f64 * self.mission.dt_s,
            reason: format!("the trace has no step {k}"),
        };
        let state: BatteryState = tr.state_at(k).ok_or_else(no_state)?;
        let row = tr.input_row.get(k).copied().ok_or_else(no_state)?;
        let position_m = *self
            .result
            .samples
            .position_m
            .get(row)
            .ok_or_else(no_state)?;
        let mut p = ReturnPoint {
            step: k,
            t_s: tr.t_s[k],
            position_m,
            distance_m: self.distance_m[row],
            soc_start: state.soc,
            v_b_start_v: state.v_b,
            soc_landing: state.soc,
            v_b_min_v: state.v_b,
            return_time_s: 0.0,
            charge_ah: 0.0,
            safe: true,
            reason: None,
        };
        let path = return_path(position_m, self.home_m, self.vehicle.autopilot());
        if path.is_empty() {
            // Already home on the ground: the state itself is judged.
            let lim = &self.result.limits;
            p.reason = if state.v_b < lim.v_cutoff_v {
                Some(format!(
                    "battery_voltage: V_B {:.2} V at home is below the cut-off {:.2} V",
                    state.v_b, lim.v_cutoff_v
                ))
            } else if state.soc < lim.soc_reserve {
                Some(format!(
                    "soc_reserve: SoC {:.4} at home is below the reserve {:.4}",
                    state.soc, lim.soc_reserve
                ))
            } else {
                None
            };
            p.safe = p.reason.is_none();
            return Ok(p);
        }
        let m = return_mission(self.mission, &path)?;
        let opts = CheckOptions {
            endurance: false,
            resume: Some(state),
        };
        let r = evaluate_observed_in(ws, &m, self.vehicle, &opts, &NoProgress)?;
        let s = &r.summary;
        p.soc_landing = s.soc_end;
        p.v_b_min_v = s.v_b_min_v;
        p.return_time_s = s.flight_time_s;
        p.charge_ah = s.charge_ah;
        p.reason = SAFETY_CONSTRAINTS.iter().find_map(|name| {
            // A safety constraint the check did not report is no proof of safety.
            let Some(c) = r.constraints.iter().find(|c| c.constraint == *name) else {
                return Some(format!("{name}: not evaluated by the return's check"));
            };
            (!c.satisfied).then(|| match *name {
                "mission_complete" => format!(
                    "mission_complete: the return stops after {:.1} s of {:.1} s ({})",
                    c.value,
                    c.limit,
                    s.end_reason.name()
                ),
                "battery_voltage" => format!(
                    "battery_voltage: V_B falls to {:.2} V, below the cut-off {:.2} V",
                    c.value, c.limit
                ),
                _ => format!(
                    "soc_reserve: lands with SoC {:.4}, below the reserve {:.4}",
                    c.value, c.limit
                ),
            })
        });
        p.safe = p.reason.is_none();
        ws.recycle(r);
        Ok(p)
    }
}
