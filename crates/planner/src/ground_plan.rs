//! Ground-station plans flown as missions (docs/planner.md#ground-station-plans).
//!
//! A QGroundControl `.plan` or a `QGC WPL 110` file, read by `sortie-groundstation` into a
//! geodetic [`Route`], carries where to fly and at what horizontal speed, but no vehicle
//! and no weather. [`PlanMission::build`] turns it into a [`Mission`] as the vehicle's
//! autopilot would fly it ([`Autopilot`], the vehicle file's `[autopilot]` table):
//!
//! - waypoints in local ENU about the plan's home (z = height above home); consecutive
//!   route points closer than [`MERGE_M`] become one waypoint (their holds add up);
//! - a hold (WAYPOINT hold time, LOITER_TIME) at an inner waypoint is a stop, at the last
//!   one the final hover;
//! - each leg's speed limit is the largest along-leg speed whose horizontal part is at
//!   most the commanded horizontal speed and whose vertical part at most the climb or
//!   descent speed ([`leg_speed_limit`]); the commanded horizontal speed is the plan's
//!   DO_CHANGE_SPEED, else the settings' `cruise_speed_mps`, else the plan's own default
//!   (QGroundControl's `hoverSpeed`), else the autopilot's `cruise_speed_mps`;
//! - RETURN_TO_LAUNCH flies the autopilot's return ([`return_path`]): climb to the return
//!   altitude, home at the return speed, descend;
//! - the heading follows the velocity (PX4's and ArduPilot's default: nose towards the
//!   next waypoint); sharp corners are stops as in every mission.
//!
//! The density, unless the settings give one, is ISA at the home altitude.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sortie_energy::ParamError;
use sortie_groundstation::{Geodetic, GroundPlan, PlanError, Route, RouteEnd};
use thiserror::Error;

use crate::mission::{
    BatteryChoice, ConstraintsConfig, EnvironmentConfig, HomeConfig, LegSpeedCap, Mission,
    MissionFile, StopConfig, YawMode,
};
use crate::safe_return::{leg_speed_limit, return_path};
use crate::vehicle::{Autopilot, FlightVehicle, LoadError};

/// Route points closer than this \[m\] are flown as one waypoint.
pub const MERGE_M: f64 = 0.05;

/// What a plan does not carry: from a TOML file that names the plan (`plan = "…"`), or
/// from the command line. Keys as in mission files (missions/README.md).
#[derive(Debug, Clone, Default, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct PlanSettings {
    /// Free text shown in reports.
    pub description: Option<String>,
    /// The plan, relative to the settings file (settings files only).
    pub plan: Option<String>,
    /// Vehicle file, relative to the settings file or absolute.
    pub vehicle: Option<String>,
    /// Terrain height above mean sea level \[m\], assumed flat: needed by items in a
    /// terrain-relative frame (MAV_FRAME 10, 11).
    pub terrain_alt_m: Option<f64>,
    /// Horizontal speed of the legs the plan gives none [m/s].
    pub cruise_speed_mps: Option<f64>,
    /// Payload mass \[kg\] added to the vehicle's.
    #[serde(default)]
    pub payload_mass_kg: f64,
    /// Payload current \[A\]; default the vehicle's.
    pub i_payload_a: Option<f64>,
    /// Flight-controller current \[A\]; default the vehicle's.
    pub i_fcs_a: Option<f64>,
    /// Time step \[s\]; default 0.01.
    pub dt_s: Option<f64>,
    /// `thevenin` (default) or `constant`.
    #[serde(default)]
    pub battery_model: BatteryChoice,
    /// Turn angle above which an inner waypoint becomes a stop \[deg\]; default 60.
    pub corner_stop_deg: Option<f64>,
    /// What the verdict checks.
    #[serde(default)]
    pub constraints: ConstraintsConfig,
    /// Air and wind; the density defaults to ISA at the plan's home altitude.
    #[serde(default)]
    pub environment: EnvironmentConfig,
}

/// Errors of [`PlanMission::build`]: the plan, the vehicle or a setting.
#[derive(Debug, Error)]
pub enum GroundPlanError {
    /// The plan file cannot be flown (names the file and the item).
    #[error(transparent)]
    Plan(Box<PlanError>),
    /// A mission or vehicle value (names the file and the field).
    #[error(transparent)]
    Load(#[from] LoadError),
}

impl From<PlanError> for GroundPlanError {
    fn from(e: PlanError) -> Self {
        GroundPlanError::Plan(Box::new(e))
    }
}

/// Where a leg's commanded horizontal speed comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SpeedSource {
    /// A DO_CHANGE_SPEED item of the plan.
    Plan,
    /// `cruise_speed_mps` of the settings (file or `--cruise-mps`).
    Settings,
    /// The plan's own default speed (QGroundControl `hoverSpeed`).
    PlanDefault,
    /// The vehicle's `[autopilot] cruise_speed_mps`.
    Vehicle,
    /// The return to launch: the vehicle's `[autopilot]` return speed.
    Return,
}

/// One leg of the mission flown for a plan.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PlanLeg {
    /// The plan's speed slot that governs it (`None`: takeoff climb, landing, return).
    pub slot: Option<usize>,
    /// Commanded horizontal speed [m/s].
    pub horizontal_speed_mps: f64,
    /// Where that speed comes from.
    pub speed_source: SpeedSource,
    /// The leg's speed limit along it [m/s] ([`leg_speed_limit`]).
    pub limit_mps: f64,
    /// Horizontal length \[m\].
    pub horizontal_m: f64,
}

/// A ground-station plan as a mission of this vehicle.
#[derive(Debug, Clone)]
pub struct PlanMission {
    /// The mission flown.
    pub mission: Mission,
    /// The plan as read.
    pub plan: GroundPlan,
    /// For each mission waypoint, the route point it flies to (`None`: added by the
    /// return to launch).
    pub waypoint_point: Vec<Option<usize>>,
    /// For each mission leg, its speed.
    pub legs: Vec<PlanLeg>,
    /// How the plan was read and flown, for the summary.
    pub notes: Vec<String>,
}

/// The mission's waypoints as they are built, with what each leg needs.
#[derive(Default)]
struct Builder {
    waypoints: Vec<[f64; 3]>,
    holds: Vec<f64>,
    point: Vec<Option<usize>>,
    legs: Vec<PlanLeg>,
}

impl Builder {
    /// Flies to `p` (merged with the last waypoint when closer than [`MERGE_M`]).
    fn push(&mut self, p: [f64; 3], hold_s: f64, point: Option<usize>, leg: PlanLeg) {
        if let Some(last) = self.waypoints.last() {
            if dist(*last, p) < MERGE_M {
                *self.holds.last_mut().expect("a hold per waypoint") += hold_s;
                return;
            }
        }
        self.waypoints.push(p);
        self.holds.push(hold_s);
        self.point.push(point);
        self.legs.push(leg);
    }
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2) + (b[2] - a[2]).powi(2)).sqrt()
}

impl PlanMission {
    /// The mission `vehicle` (loaded from `vehicle_path`) flies for `plan` with
    /// `settings`; `settings_path` is the file the settings came from (the plan itself
    /// when they came from the command line), named in errors.
    pub fn build(
        plan: GroundPlan,
        settings: &PlanSettings,
        settings_path: &Path,
        vehicle: &FlightVehicle,
        vehicle_path: &Path,
    ) -> Result<Self, GroundPlanError> {
        let ap = &vehicle.autopilot;
        let route = &plan.route;
        let mut notes = route.notes.clone();
        let (default_speed, default_source) = default_speed(settings, route, ap);
        // The autopilot never flies faster than the vehicle's limit.
        let v_max = settings
            .constraints
            .max_speed_mps
            .unwrap_or(vehicle.limits.max_speed_mps);
        let mut capped: Vec<(usize, f64)> = Vec::new();
        let mut b = Builder::default();
        let home_leg = PlanLeg {
            slot: None,
            horizontal_speed_mps: default_speed,
            speed_source: default_source,
            limit_mps: 0.0,
            horizontal_m: 0.0,
        };
        b.push(route.points[0].enu_m, 0.0, Some(0), home_leg);
        if route.points[0].hold_s > 0.0 {
            notes.push(format!(
                "a hold of {} s on the ground at home is not flown",
                route.points[0].hold_s
            ));
            b.holds[0] = 0.0;
        }
        for (i, p) in route.points.iter().enumerate().skip(1) {
            let (s_h, source) = match p.speed_mps {
                Some(s) => (s, SpeedSource::Plan),
                None => (default_speed, default_source),
            };
            if s_h > v_max && !capped.iter().any(|c| c.1 == s_h) {
                capped.push((i, s_h));
            }
            let from = *b.waypoints.last().expect("home is the first waypoint");
            let mut leg = leg_of(from, p.enu_m, s_h.min(v_max), source, p.slot, ap);
            leg.limit_mps = leg.limit_mps.min(v_max);
            b.push(p.enu_m, p.hold_s, Some(i), leg);
        }
        for (i, s) in capped {
            notes.push(format!(
                "a speed of {s} m/s (from route point {i} on) is above the vehicle's \
                 {v_max} m/s limit: flown at {v_max} m/s"
            ));
        }
        match route.end {
            RouteEnd::Land => {}
            RouteEnd::ReturnToLaunch => {
                let from = *b.waypoints.last().expect("home is the first waypoint");
                for (p, _) in return_path(from, [0.0; 3], ap) {
                    let from = *b.waypoints.last().expect("home is the first waypoint");
                    let s_h = ap.return_speed_mps.min(v_max);
                    let mut leg = leg_of(from, p, s_h, SpeedSource::Return, None, ap);
                    leg.limit_mps = leg.limit_mps.min(v_max);
                    b.push(p, 0.0, None, leg);
                }
                notes.push(format!(
                    "RETURN_TO_LAUNCH: climb to {} m above home if lower, home at {} m/s, \
                     descend at {} m/s (vehicle [autopilot])",
                    ap.return_altitude_m, ap.return_speed_mps, ap.descent_speed_mps
                ));
            }
            RouteEnd::InAir => notes.push(
                "the plan ends in the air (no LAND or RETURN_TO_LAUNCH): the check ends at \
                 its last item, without a landing"
                    .to_owned(),
            ),
        }
        if b.waypoints.len() < 2 {
            let e = ParamError::new("mission.items", "no flight: the plan never leaves home");
            return Err(LoadError::param(&plan.path, e).into());
        }
        let file = mission_file(&b, settings, vehicle_path, route.home);
        let mut mission = Mission::from_file(file, settings_path)?;
        b.legs.remove(0);
        // Re-timed (optimize), the legs the plan gives a speed slot may go up to the
        // vehicle's limit; the take-off, landing and return keep the autopilot's speed;
        // every vertical part keeps its climb or descent speed.
        mission.leg_speed_caps = Some(
            b.legs
                .iter()
                .map(|l| LegSpeedCap {
                    horizontal_mps: match l.slot {
                        Some(_) => f64::INFINITY,
                        None => l.horizontal_speed_mps.min(v_max),
                    },
                    climb_mps: ap.climb_speed_mps,
                    descent_mps: ap.descent_speed_mps,
                })
                .collect(),
        );
        Ok(Self {
            mission,
            plan,
            waypoint_point: b.point,
            legs: b.legs,
            notes,
        })
    }

    /// Where the mission's origin lies.
    pub fn home(&self) -> Geodetic {
        self.plan.route.home
    }

    /// The speed of each of the plan's slots given a horizontal speed per mission leg
    /// (`leg_speeds_mps[i]` for leg i): each slot takes the horizontal-length-weighted mean
    /// of its legs (a slot's legs share one DO_CHANGE_SPEED); a slot none of whose legs
    /// moves horizontally keeps the speed the plan flew it at.
    pub fn slot_speeds(&self, leg_speeds_mps: &[f64]) -> Vec<f64> {
        let n = self.plan.route.slots;
        let mut sum = vec![0.0; n];
        let mut len = vec![0.0; n];
        let mut flown = vec![f64::NAN; n];
        for (leg, &v) in self.legs.iter().zip(leg_speeds_mps) {
            if let Some(s) = leg.slot.filter(|&s| s < n) {
                sum[s] += v * leg.horizontal_m;
                len[s] += leg.horizontal_m;
                if flown[s].is_nan() {
                    flown[s] = leg.horizontal_speed_mps;
                }
            }
        }
        (0..n)
            .map(|s| {
                if len[s] > 0.0 {
                    sum[s] / len[s]
                } else if flown[s].is_finite() {
                    flown[s]
                } else {
                    self.legs.first().map_or(1.0, |l| l.horizontal_speed_mps)
                }
            })
            .collect()
    }

    /// The horizontal speed the plan commands on each of its slots (what
    /// [`GroundPlan::write_with_speeds`] would write back unchanged).
    pub fn flown_slot_speeds(&self) -> Vec<f64> {
        let v: Vec<f64> = self.legs.iter().map(|l| l.horizontal_speed_mps).collect();
        self.slot_speeds(&v)
    }
}

/// The commanded horizontal speed of legs the plan sets none for, and its source.
fn default_speed(settings: &PlanSettings, route: &Route, ap: &Autopilot) -> (f64, SpeedSource) {
    if let Some(s) = settings.cruise_speed_mps {
        (s, SpeedSource::Settings)
    } else if let Some(s) = route
        .default_speed_mps
        .filter(|s| s.is_finite() && *s > 0.0)
    {
        (s, SpeedSource::PlanDefault)
    } else {
        (ap.cruise_speed_mps, SpeedSource::Vehicle)
    }
}

/// The leg from `a` to `b` at commanded horizontal speed `s_h`.
fn leg_of(
    a: [f64; 3],
    b: [f64; 3],
    s_h: f64,
    source: SpeedSource,
    slot: Option<usize>,
    ap: &Autopilot,
) -> PlanLeg {
    let d = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    PlanLeg {
        slot,
        horizontal_speed_mps: s_h,
        speed_source: source,
        limit_mps: leg_speed_limit(d, s_h, ap.climb_speed_mps, ap.descent_speed_mps),
        horizontal_m: d[0].hypot(d[1]),
    }
}

/// The mission file of the built waypoints with the settings' vehicle, loads and
/// weather.
fn mission_file(
    b: &Builder,
    settings: &PlanSettings,
    vehicle_path: &Path,
    home: Geodetic,
) -> MissionFile {
    let last = b.waypoints.len() - 1;
    let stops = (1..last)
        .filter(|&i| b.holds[i] > 0.0)
        .map(|i| StopConfig {
            waypoint: i,
            hold_s: b.holds[i],
        })
        .collect();
    let mut environment = settings.environment;
    if environment.air_density_kg_m3.is_none() && environment.altitude_m.is_none() {
        environment.altitude_m = Some(home.alt_m);
    }
    MissionFile {
        description: settings.description.clone(),
        vehicle: absolute(vehicle_path).to_string_lossy().into_owned(),
        waypoints: b.waypoints.clone(),
        cruise_speed_mps: None,
        leg_speeds_mps: Some(b.legs[1..].iter().map(|l| l.limit_mps).collect()),
        accel_mps2: None,
        hover_s: b.holds[last],
        stops,
        corner_stop_deg: settings.corner_stop_deg,
        yaw: YawMode::AlongVelocity,
        yaw_deg: 0.0,
        payload_mass_kg: settings.payload_mass_kg,
        i_payload_a: settings.i_payload_a,
        i_fcs_a: settings.i_fcs_a,
        dt_s: settings.dt_s,
        battery_model: settings.battery_model,
        constraints: settings.constraints,
        environment,
        home: Some(HomeConfig {
            lat_deg: home.lat_deg,
            lon_deg: home.lon_deg,
            alt_m: home.alt_m,
        }),
    }
}

fn absolute(p: &Path) -> PathBuf {
    std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf())
}
