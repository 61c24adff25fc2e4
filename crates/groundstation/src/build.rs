//! From a file's items to the route the vehicle flies: the commands' meaning, frames and
//! altitudes, DO_JUMP expansion and the speed slots.

use std::collections::{BTreeSet, HashMap};
use std::path::Path;

use crate::commands::{self, Class};
use crate::geodesy::{horizontal_m, local_m};
use crate::items::{ItemList, RawItem};
use crate::{
    Geodetic, IgnoredItem, ItemRef, PlanError, PointKind, ReadOptions, Route, RouteEnd, RoutePoint,
};

/// The largest number of route points a plan may expand to (DO_JUMP loops included).
pub const MAX_ROUTE_POINTS: usize = 10_000;
/// The largest number of items executed while expanding DO_JUMP loops (loops of items that
/// add no point count here).
const MAX_STEPS: usize = 1_000_000;
/// Points closer than this (m) to the previous one are merged into it (its hold time grows).
const MERGE_M: f64 = 0.01;
/// A TAKEOFF whose lat/lon lie farther than this (m) from where the vehicle stands adds a
/// waypoint there after the climb.
const TAKEOFF_OFFSET_M: f64 = 1.0;

/// What the writers need besides the route.
#[derive(Debug, Clone, Default)]
pub(crate) struct Slots {
    /// Top-level index of the item before which slot `s` sits, increasing.
    pub tops: Vec<usize>,
    /// Top-level DO_CHANGE_SPEED items of type 0/1, which the writers remove.
    pub removable: Vec<usize>,
    /// Complex items holding a DO_CHANGE_SPEED of type 0/1 (speeds cannot be written there).
    pub complex_with_speed: Vec<usize>,
}

/// A flight item's resolved target.
#[derive(Debug, Clone, Copy)]
struct Target {
    /// `None`: latitude and longitude 0 = where the vehicle is.
    at: Option<(f64, f64)>,
    /// Altitude AMSL (m); `None` for LAND, which descends to the ground.
    alt_m: Option<f64>,
}

pub(crate) fn build(
    path: &Path,
    mission: ItemList,
    opts: &ReadOptions,
) -> Result<(Route, Slots), PlanError> {
    let ItemList {
        home,
        items,
        default_speed_mps,
        mut notes,
    } = mission;
    let mut read = Read {
        ignored: Vec::new(),
        slots: Slots::default(),
        airspeed_noted: false,
    };
    let targets = items
        .iter()
        .map(|it| read.item(path, it, home, opts, &mut notes))
        .collect::<Result<Vec<_>, _>>()?;
    if !targets.iter().any(Option::is_some) {
        return Err(PlanError::Field {
            path: path.to_path_buf(),
            field: "mission items".into(),
            expected: format!(
                "at least one flight item (TAKEOFF, WAYPOINT, LOITER_TIME, LAND or a complex \
                 item); found {} item(s), none of which flies",
                items.len()
            ),
        });
    }
    check_home(path, home)?;
    let (run, end) = expand(path, &items, &targets, home, &mut notes)?;
    if run.points.len() < 2 {
        return Err(PlanError::Field {
            path: path.to_path_buf(),
            field: "mission items".into(),
            expected: "a flight that leaves home; every flight item stays at home on the ground"
                .into(),
        });
    }
    if let Some(first) = run.implicit_climb {
        notes.insert(
            0,
            format!(
                "no TAKEOFF before the first position item ({}): the route climbs vertically at \
                 home to its altitude first",
                first
            ),
        );
    }
    let Read {
        ignored, mut slots, ..
    } = read;
    // Slots: the top-level items that end a horizontal leg, in file order.
    let used: BTreeSet<usize> = run.points.iter().filter_map(|p| p.top).collect();
    slots.tops = used.into_iter().collect();
    let slot_of: HashMap<usize, usize> = slots
        .tops
        .iter()
        .enumerate()
        .map(|(s, &t)| (t, s))
        .collect();
    let points = run
        .points
        .into_iter()
        .map(|p| RoutePoint {
            enu_m: local_m(p.position, home),
            position: p.position,
            kind: p.kind,
            hold_s: p.hold_s,
            speed_mps: p.top.and(p.speed),
            slot: p.top.map(|t| slot_of[&t]),
            item: p.item,
        })
        .collect();
    let route = Route {
        home,
        points,
        end,
        default_speed_mps,
        ignored,
        notes,
        slots: slots.tops.len(),
    };
    Ok((route, slots))
}

/// What the first pass over the items collects besides their targets.
struct Read {
    ignored: Vec<IgnoredItem>,
    slots: Slots,
    airspeed_noted: bool,
}

impl Read {
    /// Checks one item in file order and returns its target if it flies somewhere.
    fn item(
        &mut self,
        path: &Path,
        it: &RawItem,
        home: Geodetic,
        opts: &ReadOptions,
        notes: &mut Vec<String>,
    ) -> Result<Option<Target>, PlanError> {
        match commands::class(it.command) {
            Class::Refused => return Err(refused(path, it)),
            Class::Ignored => {
                if it.command == commands::DO_SET_HOME {
                    notes.push(format!(
                        "{}: DO_SET_HOME is ignored: the route keeps the plan's home",
                        it.named()
                    ));
                }
                self.ignored.push(IgnoredItem {
                    item: it.at,
                    command: it.command,
                    name: commands::name(it.command),
                });
            }
            Class::Position => {
                hold_time(path, it)?;
                let target = resolve(path, it, home, opts, notes)?;
                if it.command == commands::NAV_SPLINE_WAYPOINT {
                    notes.push(format!(
                        "{}: a spline waypoint is flown as a waypoint (straight legs through \
                         the same point)",
                        it.named()
                    ));
                }
                return Ok(Some(target));
            }
            Class::Speed => self.speed(path, it, notes)?,
            Class::Jump => jump_count(path, it)?,
            Class::Delay => {
                let d = it.params[0];
                if !(d.is_finite() && d >= 0.0) {
                    return Err(it.error(
                        path,
                        "param1 (delay, s)",
                        format!(
                            "a delay ≥ 0 s (−1, a time of day, is not supported), got {}",
                            show(d)
                        ),
                    ));
                }
            }
            Class::Return => {}
        }
        Ok(None)
    }

    /// A DO_CHANGE_SPEED: its type and speed checked, where a speed can be written noted.
    fn speed(
        &mut self,
        path: &Path,
        it: &RawItem,
        notes: &mut Vec<String>,
    ) -> Result<(), PlanError> {
        let kind = speed_type(path, it)?;
        if !it.params[1].is_finite() {
            return Err(it.error(
                path,
                "param2 (speed, m/s)",
                "a number (−1 or ≤ 0 = no change)",
            ));
        }
        let slots = &mut self.slots;
        if kind <= 1 {
            if it.at.sub.is_none() {
                slots.removable.push(it.top);
            } else if slots.complex_with_speed.last() != Some(&it.top) {
                slots.complex_with_speed.push(it.top);
            }
        }
        if kind == 0 && !self.airspeed_noted {
            self.airspeed_noted = true;
            notes.push(format!(
                "{}: DO_CHANGE_SPEED of speed type 0 (airspeed) is taken as ground speed",
                it.named()
            ));
        }
        if kind >= 2 {
            notes.push(format!(
                "{}: DO_CHANGE_SPEED of speed type {} ({} speed) is not used: climb and \
                 descent rates come from the vehicle",
                it.named(),
                kind,
                if kind == 2 { "climb" } else { "descent" }
            ));
        }
        Ok(())
    }
}

/// A DO_JUMP's repeat count: a whole number ≥ 0 (−1, forever, is refused).
fn jump_count(path: &Path, it: &RawItem) -> Result<(), PlanError> {
    let repeat = it.params[1];
    if repeat == -1.0 {
        return Err(it.error(
            path,
            "param2 (repeat count)",
            "a finite count: −1 repeats forever and the flight never ends",
        ));
    }
    if !(repeat.is_finite() && repeat >= 0.0 && repeat.fract() == 0.0) {
        return Err(it.error(
            path,
            "param2 (repeat count)",
            format!("a whole number ≥ 0, got {}", show(repeat)),
        ));
    }
    Ok(())
}

/// Executes the items from the first, DO_JUMP loops expanded, into the flown points;
/// notes the items after the end that are not flown.
fn expand(
    path: &Path,
    items: &[RawItem],
    targets: &[Option<Target>],
    home: Geodetic,
    notes: &mut Vec<String>,
) -> Result<(Run, RouteEnd), PlanError> {
    let jump_index = jump_targets(path, items)?;
    let mut run = Run::new(home);
    let mut jumps_left: HashMap<usize, u64> = HashMap::new();
    let mut pc = 0usize;
    let mut steps = 0usize;
    let mut last_jump: Option<usize> = None;
    let mut end = RouteEnd::InAir;
    while pc < items.len() {
        steps += 1;
        let it = &items[pc];
        if steps > MAX_STEPS || run.points.len() > MAX_ROUTE_POINTS {
            // The item that made the route too long, or the loop that repeats it.
            let culprit = last_jump.map_or(it, |j| &items[j]);
            return Err(culprit.error(
                path,
                "DO_JUMP expansion",
                format!(
                    "at most {MAX_ROUTE_POINTS} route points and {MAX_STEPS} executed items \
                     once loops are expanded; this loop goes beyond"
                ),
            ));
        }
        match commands::class(it.command) {
            Class::Position => {
                let target = targets[pc].unwrap_or(Target {
                    at: None,
                    alt_m: None,
                });
                if run.fly(path, it, target)? {
                    end = RouteEnd::Land;
                    pc += 1;
                    break;
                }
            }
            Class::Return => {
                end = RouteEnd::ReturnToLaunch;
                pc += 1;
                break;
            }
            Class::Delay => run.hold(it.params[0]),
            Class::Speed => {
                let kind = speed_type(path, it)?;
                let v = it.params[1];
                if kind <= 1 && v > 0.0 {
                    run.speed = Some(v);
                }
            }
            Class::Jump => {
                let left = jumps_left
                    .entry(pc)
                    .or_insert(it.params[1].clamp(0.0, u64::MAX as f64) as u64);
                if *left > 0 {
                    *left -= 1;
                    last_jump = Some(pc);
                    pc = jump_index[&pc];
                    continue;
                }
            }
            Class::Ignored | Class::Refused => {}
        }
        pc += 1;
    }
    if run.points.len() > MAX_ROUTE_POINTS {
        let culprit = last_jump.map_or(&items[pc.min(items.len() - 1)], |j| &items[j]);
        return Err(culprit.error(
            path,
            "DO_JUMP expansion",
            format!("at most {MAX_ROUTE_POINTS} route points once loops are expanded"),
        ));
    }
    if let Some(rest) = items.get(pc) {
        if end != RouteEnd::InAir {
            notes.push(format!(
                "the items from {} on are not flown: the mission ends before them",
                rest.named()
            ));
        }
    }
    Ok((run, end))
}

fn show(v: f64) -> String {
    if v.is_nan() {
        "null".into()
    } else {
        format!("{v}")
    }
}

fn refused(path: &Path, it: &RawItem) -> PlanError {
    if it.command == commands::NAV_LOITER_UNLIM {
        it.error(
            path,
            "command",
            "an item with an end: LOITER_UNLIM (17) loiters forever, so the flight has no \
             duration; use LOITER_TIME (19) with a hold time",
        )
    } else {
        it.error(
            path,
            "command",
            "a NAV command this reader flies: WAYPOINT 16, SPLINE_WAYPOINT 82, LOITER_TIME 19, \
             TAKEOFF 22, LAND 21, RETURN_TO_LAUNCH 20, NAV_DELAY 93 (LOITER_UNLIM 17 is refused)",
        )
    }
}

fn speed_type(path: &Path, it: &RawItem) -> Result<u8, PlanError> {
    let t = it.params[0];
    if t == 0.0 || t == 1.0 || t == 2.0 || t == 3.0 {
        Ok(t as u8)
    } else {
        Err(it.error(
            path,
            "param1 (speed type)",
            format!(
                "0 (airspeed), 1 (ground speed), 2 (climb) or 3 (descent), got {}",
                show(t)
            ),
        ))
    }
}

/// The hold time (param1) of a WAYPOINT or LOITER_TIME: a time ≥ 0 s (null = 0 for a
/// waypoint).
fn hold_time(path: &Path, it: &RawItem) -> Result<(), PlanError> {
    let hold = it.params[0];
    let (field, ok) = match it.command {
        commands::NAV_LOITER_TIME => ("param1 (loiter time, s)", hold.is_finite() && hold >= 0.0),
        commands::NAV_WAYPOINT | commands::NAV_SPLINE_WAYPOINT => (
            "param1 (hold time, s)",
            hold.is_nan() || (hold.is_finite() && hold >= 0.0),
        ),
        _ => return Ok(()),
    };
    if ok {
        Ok(())
    } else {
        Err(it.error(path, field, format!("a time ≥ 0 s, got {}", show(hold))))
    }
}

fn check_home(path: &Path, home: Geodetic) -> Result<(), PlanError> {
    if home.lat_deg == 0.0 && home.lon_deg == 0.0 {
        return Err(PlanError::Field {
            path: path.to_path_buf(),
            field: "home position".into(),
            expected: "a home latitude and longitude; the file has 0, 0 (no home set)".into(),
        });
    }
    Ok(())
}

/// Latitude, longitude and altitude AMSL of a position item.
fn resolve(
    path: &Path,
    it: &RawItem,
    home: Geodetic,
    opts: &ReadOptions,
    notes: &mut Vec<String>,
) -> Result<Target, PlanError> {
    let [.., lat, lon, alt] = it.params;
    if !(lat.is_finite() && (-90.0..=90.0).contains(&lat)) {
        return Err(it.error(
            path,
            "latitude (param5)",
            format!("degrees in [−90, 90], got {}", show(lat)),
        ));
    }
    if !(lon.is_finite() && (-180.0..=180.0).contains(&lon)) {
        return Err(it.error(
            path,
            "longitude (param6)",
            format!("degrees in [−180, 180], got {}", show(lon)),
        ));
    }
    let here = lat == 0.0 && lon == 0.0;
    if here
        && matches!(
            it.command,
            commands::NAV_WAYPOINT | commands::NAV_SPLINE_WAYPOINT | commands::NAV_LOITER_TIME
        )
    {
        notes.push(format!(
            "{}: latitude and longitude 0 are taken as the current position",
            it.named()
        ));
    }
    let at = (!here).then_some((lat, lon));
    if it.command == commands::NAV_LAND {
        return Ok(Target { at, alt_m: None });
    }
    if !alt.is_finite() {
        return Err(it.error(
            path,
            "altitude (param7)",
            format!("metres, got {}", show(alt)),
        ));
    }
    let alt_m = match it.frame {
        0 | 5 => alt,
        3 | 6 => home.alt_m + alt,
        10 | 11 => match opts.terrain_alt_m {
            Some(t) if t.is_finite() => {
                if !notes.iter().any(|n| n.starts_with("frame 10")) {
                    notes.push(format!(
                        "frame 10/11 (above terrain) altitudes are taken above a flat terrain at \
                         {t} m AMSL (ReadOptions::terrain_alt_m)"
                    ));
                }
                t + alt
            }
            _ => {
                return Err(it.error(
                    path,
                    "frame",
                    format!(
                        "a terrain height to fly frame {} (altitude above terrain): give the \
                         terrain altitude AMSL (ReadOptions::terrain_alt_m), or use frame 0 \
                         (AMSL) or 3 (relative to home)",
                        it.frame
                    ),
                ))
            }
        },
        f => {
            return Err(it.error(
                path,
                "frame",
                format!(
                    "0 (global, AMSL), 3 (relative to home), 10 (above terrain) or their _INT \
                     variants 5, 6, 11 for an item with a position, got {f}"
                ),
            ))
        }
    };
    Ok(Target {
        at,
        alt_m: Some(alt_m),
    })
}

/// Item index of each DO_JUMP's target.
fn jump_targets(path: &Path, items: &[RawItem]) -> Result<HashMap<usize, usize>, PlanError> {
    let mut by_id: HashMap<i64, usize> = HashMap::new();
    for (i, it) in items.iter().enumerate() {
        if let Some(id) = it.jump_id {
            by_id.entry(id).or_insert(i);
        }
    }
    let mut out = HashMap::new();
    for (i, it) in items.iter().enumerate() {
        if commands::class(it.command) != Class::Jump {
            continue;
        }
        let t = it.params[0];
        let target = (t.is_finite() && t.fract() == 0.0)
            .then(|| by_id.get(&(t as i64)).copied())
            .flatten();
        match target {
            Some(j) => {
                out.insert(i, j);
            }
            None => {
                return Err(it.error(
                    path,
                    "param1 (jump target)",
                    format!(
                        "the doJumpId (.plan) or sequence number (WPL) of an item of this \
                         mission, got {}",
                        show(t)
                    ),
                ))
            }
        }
    }
    Ok(out)
}

/// A point while the route is built: `top` is the slot's place (`None` for vertical legs).
struct Pt {
    position: Geodetic,
    kind: PointKind,
    hold_s: f64,
    speed: Option<f64>,
    top: Option<usize>,
    item: Option<ItemRef>,
}

/// The vehicle's state while the items are executed.
struct Run {
    home: Geodetic,
    points: Vec<Pt>,
    speed: Option<f64>,
    airborne: bool,
    implicit_climb: Option<String>,
}

impl Run {
    fn new(home: Geodetic) -> Self {
        Run {
            home,
            points: vec![Pt {
                position: home,
                kind: PointKind::Home,
                hold_s: 0.0,
                speed: None,
                top: None,
                item: None,
            }],
            speed: None,
            airborne: false,
            implicit_climb: None,
        }
    }

    fn here(&self) -> Geodetic {
        self.points.last().map_or(self.home, |p| p.position)
    }

    fn hold(&mut self, s: f64) {
        if let Some(p) = self.points.last_mut() {
            p.hold_s += s;
        }
    }

    /// Appends a point, or merges it into the previous one when they coincide.
    fn push(
        &mut self,
        position: Geodetic,
        kind: PointKind,
        hold_s: f64,
        top: Option<usize>,
        item: Option<ItemRef>,
    ) {
        let prev = self.here();
        if horizontal_m(prev, position) < MERGE_M && (position.alt_m - prev.alt_m).abs() < MERGE_M {
            self.hold(hold_s);
            return;
        }
        self.points.push(Pt {
            position,
            kind,
            hold_s,
            speed: self.speed,
            top,
            item,
        });
    }

    /// Flies one position item; `true` when it was a LAND (the flight is over).
    fn fly(&mut self, path: &Path, it: &RawItem, target: Target) -> Result<bool, PlanError> {
        let here = self.here();
        let (lat, lon) = target.at.unwrap_or((here.lat_deg, here.lon_deg));
        let top = Some(it.top);
        match it.command {
            commands::NAV_TAKEOFF => {
                let alt = target.alt_m.unwrap_or(here.alt_m);
                let climb = Geodetic { alt_m: alt, ..here };
                self.push(climb, PointKind::TakeoffClimb, 0.0, None, Some(it.at));
                self.airborne = true;
                let there = Geodetic {
                    lat_deg: lat,
                    lon_deg: lon,
                    alt_m: alt,
                };
                if horizontal_m(climb, there) > TAKEOFF_OFFSET_M {
                    self.push(there, PointKind::Waypoint, 0.0, top, Some(it.at));
                }
            }
            commands::NAV_LAND => {
                if !self.airborne {
                    return Err(it.error(
                        path,
                        "command",
                        "a TAKEOFF or a waypoint before LAND: the vehicle is still on the ground",
                    ));
                }
                let above = Geodetic {
                    lat_deg: lat,
                    lon_deg: lon,
                    alt_m: here.alt_m,
                };
                self.push(above, PointKind::Land, 0.0, top, Some(it.at));
                let ground = Geodetic {
                    alt_m: self.home.alt_m,
                    ..above
                };
                self.push(ground, PointKind::Touchdown, 0.0, None, Some(it.at));
                return Ok(true);
            }
            _ => {
                let alt = target.alt_m.unwrap_or(here.alt_m);
                if !self.airborne {
                    self.airborne = true;
                    self.implicit_climb = Some(it.named());
                    let climb = Geodetic { alt_m: alt, ..here };
                    self.push(climb, PointKind::TakeoffClimb, 0.0, None, None);
                }
                // Checked by `hold_time` before the run; null = no hold.
                let hold = if it.params[0].is_nan() {
                    0.0
                } else {
                    it.params[0]
                };
                let kind = if it.command == commands::NAV_LOITER_TIME {
                    PointKind::Loiter
                } else {
                    PointKind::Waypoint
                };
                let there = Geodetic {
                    lat_deg: lat,
                    lon_deg: lon,
                    alt_m: alt,
                };
                self.push(there, kind, hold, top, Some(it.at));
            }
        }
        Ok(false)
    }
}
