//! QGroundControl `.plan` files (JSON, `fileType` "Plan", `mission.version` 2): the reader
//! and the writer that puts new DO_CHANGE_SPEED items in.
//!
//! Keys and versions follow QGroundControl's own loaders (`MissionController`,
//! `MissionItem::load`, `SurveyComplexItem::load`, `CorridorScanComplexItem::_loadWorker`,
//! `StructureScanComplexItem::load`, `TransectStyleComplexItem::_load`):
//! - a SimpleItem has `command`, `frame`, `params` (7 values, null for unset) and an
//!   optional `doJumpId`; the older layout has `coordinate` [lat, lon, alt] with either
//!   `param1`…`param4` or a 4-value `params` (type `SimpleItem` or the older `missionItem`);
//! - a `survey` ComplexItem of version 4 or 5 and a `CorridorScan` of version 2 keep their
//!   expanded mission items in `TransectStyleComplexItem.Items` (inner version 1 or 2;
//!   none means 1). Surveys of versions 2 and 3 have none (QGC rebuilds them), and a
//!   `StructureScan` (version 3) never saves them: both are refused, as is any other
//!   version or complex type.

use std::collections::HashMap;
use std::path::Path;

use crate::build::Slots;
use crate::items::{ItemList, RawItem};
use crate::json::Json;
use crate::{commands, Geodetic, ItemRef, PlanError};

/// MAV_TYPEs QGroundControl counts as multirotors (`QGCMAVLink::vehicleClass`): quadrotor,
/// coaxial, helicopter, hexarotor, octorotor, tricopter.
const MULTIROTOR_TYPES: [i64; 6] = [2, 3, 4, 13, 14, 15];

/// How the file writes an item's parameters.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Layout {
    /// `params`: 7 values (current QGroundControl).
    Params7,
    /// `params`: 4 values, and `coordinate`.
    Params4,
    /// `param1`…`param4`, and `coordinate` (the oldest layout).
    ParamKeys,
}

/// One top-level item as the writer needs it.
#[derive(Debug, Clone)]
struct Top {
    /// Its doJumpId; for a complex item, that of its first expanded item.
    jump_id: Option<i64>,
    /// A DO_JUMP whose target is this doJumpId.
    jump_target: Option<i64>,
}

/// What is kept of a .plan to write it back.
#[derive(Debug, Clone)]
pub(crate) struct Doc {
    root: Json,
    tops: Vec<Top>,
    layout: Layout,
    max_jump_id: i64,
    /// doJumpId → top-level index, for top-level items and the first item of a complex item.
    top_of_id: HashMap<i64, usize>,
}

fn field(path: &Path, field: &str, expected: impl Into<String>) -> PlanError {
    PlanError::Field {
        path: path.to_path_buf(),
        field: field.to_string(),
        expected: expected.into(),
    }
}

fn got(v: Option<&Json>) -> String {
    v.map_or_else(|| "nothing (the key is missing)".into(), Json::kind)
}

pub(crate) fn read(path: &Path, text: &str) -> Result<(ItemList, Doc), PlanError> {
    let root: Json = serde_json::from_str(text).map_err(|e| PlanError::Json {
        path: path.to_path_buf(),
        line: e.line(),
        column: e.column(),
        message: e.to_string(),
    })?;
    if !matches!(root, Json::Object(_)) {
        return Err(field(
            path,
            "(file)",
            format!("a JSON object, got {}", root.kind()),
        ));
    }
    match root.get("fileType").and_then(Json::as_str) {
        Some("Plan") => {}
        _ => {
            return Err(field(
                path,
                "fileType",
                format!("\"Plan\", got {}", got(root.get("fileType"))),
            ))
        }
    }
    let mission = root
        .get("mission")
        .filter(|m| matches!(m, Json::Object(_)))
        .ok_or_else(|| {
            field(
                path,
                "mission",
                format!("an object, got {}", got(root.get("mission"))),
            )
        })?;
    match mission.get("version").and_then(Json::as_i64) {
        Some(2) => {}
        _ => {
            return Err(field(
                path,
                "mission.version",
                format!(
                    "2 (the QGroundControl plan format read here), got {}",
                    got(mission.get("version"))
                ),
            ))
        }
    }
    let home = home(path, mission)?;
    let mut notes = Vec::new();
    let default_speed_mps = default_speed(mission, &mut notes);
    let list = mission
        .get("items")
        .and_then(Json::as_array)
        .ok_or_else(|| {
            field(
                path,
                "mission.items",
                format!("an array, got {}", got(mission.get("items"))),
            )
        })?;

    let mut items = Vec::new();
    let mut tops = Vec::with_capacity(list.len());
    let mut layout = None;
    let mut top_of_id = HashMap::new();
    let mut max_jump_id = 0i64;
    for (index, v) in list.iter().enumerate() {
        let base = format!("mission.items[{index}]");
        let at = ItemRef {
            index,
            sub: None,
            line: None,
        };
        match v.get("type").and_then(Json::as_str) {
            Some("ComplexItem") => {
                let inner = complex(path, v, index, &base)?;
                let first = inner.first().and_then(|i| i.jump_id);
                for (k, it) in inner.iter().enumerate() {
                    if let Some(id) = it.jump_id {
                        max_jump_id = max_jump_id.max(id);
                        if k == 0 {
                            top_of_id.entry(id).or_insert(index);
                        }
                    }
                }
                tops.push(Top {
                    jump_id: first,
                    jump_target: None,
                });
                items.extend(inner);
            }
            _ => {
                let (it, l) = simple(path, v, at, index, &base)?;
                layout.get_or_insert(l);
                if let Some(id) = it.jump_id {
                    max_jump_id = max_jump_id.max(id);
                    top_of_id.entry(id).or_insert(index);
                }
                let jump_target = (it.command == commands::DO_JUMP)
                    .then(|| it.params[0])
                    .filter(|t| t.is_finite() && t.fract() == 0.0)
                    .map(|t| t as i64);
                tops.push(Top {
                    jump_id: it.jump_id,
                    jump_target,
                });
                items.push(it);
            }
        }
    }
    let doc = Doc {
        root: root.clone(), // `mission` borrows `root` until here
        tops,
        layout: layout.unwrap_or(Layout::Params7),
        max_jump_id,
        top_of_id,
    };
    Ok((
        ItemList {
            home,
            items,
            default_speed_mps,
            notes,
        },
        doc,
    ))
}

fn home(path: &Path, mission: &Json) -> Result<Geodetic, PlanError> {
    let v = mission.get("plannedHomePosition");
    let nums: Option<Vec<f64>> = v
        .and_then(Json::as_array)
        .filter(|a| a.len() == 3)
        .and_then(|a| a.iter().map(Json::as_f64).collect());
    match nums.as_deref() {
        Some(&[lat, lon, alt])
            if (-90.0..=90.0).contains(&lat) && (-180.0..=180.0).contains(&lon) =>
        {
            Ok(Geodetic {
                lat_deg: lat,
                lon_deg: lon,
                alt_m: alt,
            })
        }
        _ => Err(field(
            path,
            "mission.plannedHomePosition",
            format!(
                "[latitude (°, −90…90), longitude (°, −180…180), altitude AMSL (m)], got {}",
                got(v)
            ),
        )),
    }
}

/// `hoverSpeed` for a multirotor `vehicleType` (or none given), else `cruiseSpeed`.
fn default_speed(mission: &Json, notes: &mut Vec<String>) -> Option<f64> {
    let vt = mission.get("vehicleType").and_then(Json::as_i64);
    let (key, why) = match vt {
        Some(t) if MULTIROTOR_TYPES.contains(&t) => ("hoverSpeed", None),
        None => (
            "hoverSpeed",
            Some("the plan gives no vehicleType: it is taken as a multirotor".to_string()),
        ),
        Some(t) => (
            "cruiseSpeed",
            Some(format!(
                "vehicleType {t} is not a multirotor in QGroundControl's classes: its \
                 cruiseSpeed is the plan's default speed"
            )),
        ),
    };
    notes.extend(why);
    let v = mission.get(key).and_then(Json::as_f64);
    match v {
        Some(s) if s > 0.0 => Some(s),
        _ => {
            notes.push(format!(
                "mission.{key} is missing or not > 0: the plan has no default speed"
            ));
            None
        }
    }
}

/// Reads one SimpleItem.
fn simple(
    path: &Path,
    v: &Json,
    at: ItemRef,
    top: usize,
    base: &str,
) -> Result<(RawItem, Layout), PlanError> {
    let jump_id = v.get("doJumpId").and_then(Json::as_i64);
    let label = match jump_id {
        Some(id) => format!("{base} (doJumpId {id})"),
        None => base.to_string(),
    };
    let mut it = RawItem {
        at,
        label,
        top,
        command: 0,
        frame: 0,
        params: [f64::NAN; 7],
        jump_id,
    };
    let err = |it: &RawItem, f: &str, e: String| PlanError::Item {
        path: path.to_path_buf(),
        item: at,
        label: it.label.clone(),
        field: f.to_string(),
        expected: e,
    };
    match v.get("type").and_then(Json::as_str) {
        Some("SimpleItem") | Some("missionItem") => {}
        _ => {
            return Err(err(
                &it,
                "type",
                format!(
                    "\"SimpleItem\" or \"ComplexItem\", got {}",
                    got(v.get("type"))
                ),
            ))
        }
    }
    it.command = match v.get("command").and_then(Json::as_i64) {
        Some(c) if (0..=u16::MAX as i64).contains(&c) => c as u16,
        _ => {
            return Err(err(
                &it,
                "command",
                format!("a MAV_CMD number, got {}", got(v.get("command"))),
            ))
        }
    };
    it.frame = match v.get("frame").and_then(Json::as_i64) {
        Some(f) if (0..=u32::MAX as i64).contains(&f) => f as u32,
        _ => {
            return Err(it.error(
                path,
                "frame",
                format!("a MAV_FRAME number, got {}", got(v.get("frame"))),
            ))
        }
    };
    let num = |x: &Json, name: &str, it: &RawItem| -> Result<f64, PlanError> {
        match x {
            Json::Null => Ok(f64::NAN),
            Json::Number(n) => Ok(n.as_f64().unwrap_or(f64::NAN)),
            other => Err(it.error(
                path,
                name,
                format!("a number or null, got {}", other.kind()),
            )),
        }
    };
    let layout =
        match v.get("params") {
            Some(Json::Array(p)) if p.len() == 7 => {
                for (k, x) in p.iter().enumerate() {
                    it.params[k] = num(x, &format!("params[{k}]"), &it)?;
                }
                Layout::Params7
            }
            Some(Json::Array(p)) if p.len() == 4 => {
                for (k, x) in p.iter().enumerate() {
                    it.params[k] = num(x, &format!("params[{k}]"), &it)?;
                }
                Layout::Params4
            }
            Some(other) => {
                return Err(it.error(
                    path,
                    "params",
                    format!(
                        "an array of 7 values (or 4 with a \"coordinate\"), got {}",
                        other.kind()
                    ),
                ))
            }
            None => {
                for k in 0..4 {
                    let key = format!("param{}", k + 1);
                    match v.get(&key) {
                        Some(x) => it.params[k] = num(x, &key, &it)?,
                        None => return Err(it.error(
                            path,
                            &key,
                            "a number (the item has neither \"params\" nor \"param1\"…\"param4\")",
                        )),
                    }
                }
                Layout::ParamKeys
            }
        };
    if layout != Layout::Params7 {
        match v.get("coordinate") {
            Some(Json::Array(c)) if c.len() == 3 => {
                for (k, x) in c.iter().enumerate() {
                    it.params[4 + k] = num(x, &format!("coordinate[{k}]"), &it)?;
                }
            }
            other => {
                return Err(it.error(
                    path,
                    "coordinate",
                    format!("[latitude, longitude, altitude], got {}", got(other)),
                ))
            }
        }
    }
    Ok((it, layout))
}

/// Reads a ComplexItem into its expanded items.
fn complex(path: &Path, v: &Json, index: usize, base: &str) -> Result<Vec<RawItem>, PlanError> {
    let kind = v
        .get("complexItemType")
        .and_then(Json::as_str)
        .unwrap_or("");
    let label = format!("{base} (ComplexItem {kind:?})");
    let at = ItemRef {
        index,
        sub: None,
        line: None,
    };
    let err = |f: &str, e: String| PlanError::Item {
        path: path.to_path_buf(),
        item: at,
        label: label.clone(),
        field: f.to_string(),
        expected: e,
    };
    let version = v.get("version").and_then(Json::as_i64);
    let supported: &[i64] = match kind {
        "survey" => &[4, 5],
        "CorridorScan" => &[2],
        "StructureScan" => &[3],
        _ => {
            return Err(err(
                "complexItemType",
                format!(
                    "\"survey\", \"CorridorScan\" or \"StructureScan\", got {}",
                    got(v.get("complexItemType"))
                ),
            ))
        }
    };
    if !version.is_some_and(|x| supported.contains(&x)) {
        let extra = if kind == "survey" && matches!(version, Some(2) | Some(3)) {
            "; survey versions 2 and 3 store no expanded items: open and save the plan in a \
             current QGroundControl"
        } else {
            ""
        };
        return Err(err(
            "version",
            format!(
                "{} (the {kind} version{} QGroundControl loads with its expanded items), got \
                 {}{extra}",
                supported
                    .iter()
                    .map(|x| x.to_string())
                    .collect::<Vec<_>>()
                    .join(" or "),
                if supported.len() > 1 { "s" } else { "" },
                got(v.get("version")),
            ),
        ));
    }
    if kind == "StructureScan" {
        return Err(err(
            "TransectStyleComplexItem.Items",
            "expanded mission items; QGroundControl saves a StructureScan without them (it \
             rebuilds its layers from the structure polygon on load) and sortie does not \
             rebuild them: convert the scan to waypoints in QGroundControl"
                .into(),
        ));
    }
    let tsc = v
        .get("TransectStyleComplexItem")
        .filter(|t| matches!(t, Json::Object(_)))
        .ok_or_else(|| {
            err(
                "TransectStyleComplexItem",
                format!("an object, got {}", got(v.get("TransectStyleComplexItem"))),
            )
        })?;
    let inner_version = match tsc.get("version") {
        None => Some(1),
        Some(x) => x.as_i64().map(|n| if n == 0 { 1 } else { n }),
    };
    if !matches!(inner_version, Some(1) | Some(2)) {
        return Err(err(
            "TransectStyleComplexItem.version",
            format!("1 or 2, got {}", got(tsc.get("version"))),
        ));
    }
    let list = match tsc.get("Items") {
        Some(Json::Array(a)) if !a.is_empty() => a,
        other => {
            return Err(err(
                "TransectStyleComplexItem.Items",
                format!(
                    "the expanded mission items of the {kind} (QGroundControl writes them when it \
                     saves the plan), got {}",
                    got(other)
                ),
            ))
        }
    };
    let mut out = Vec::with_capacity(list.len());
    for (sub, x) in list.iter().enumerate() {
        let b = format!("{base}.TransectStyleComplexItem.Items[{sub}]");
        let at = ItemRef {
            index,
            sub: Some(sub),
            line: None,
        };
        let (it, _) = simple(path, x, at, index, &b)?;
        out.push(it);
    }
    Ok(out)
}

impl Doc {
    /// The plan with one DO_CHANGE_SPEED per slot and the old ones of type 0/1 removed.
    pub(crate) fn write(
        &self,
        path: &Path,
        slots: &Slots,
        speeds: &[f64],
    ) -> Result<String, PlanError> {
        let werr = |m: String| PlanError::Write {
            path: path.to_path_buf(),
            message: m,
        };
        let old_items = self
            .root
            .get("mission")
            .and_then(|m| m.get("items"))
            .and_then(Json::as_array)
            .ok_or_else(|| werr("the plan has lost its mission.items".into()))?;
        let slot_at: HashMap<usize, usize> = slots
            .tops
            .iter()
            .enumerate()
            .map(|(s, &t)| (t, s))
            .collect();
        let mut next_id = self
            .max_jump_id
            .checked_add(1)
            .filter(|id| id.checked_add(slots.tops.len() as i64).is_some())
            .ok_or_else(|| werr("the plan's doJumpIds leave no room for new items".into()))?;
        let mut first_id: Vec<Option<i64>> = vec![None; old_items.len()];
        let mut out: Vec<(Json, Option<usize>)> = Vec::new();
        for (i, item) in old_items.iter().enumerate() {
            if let Some(&s) = slot_at.get(&i) {
                first_id[i] = Some(next_id);
                out.push((self.speed_item(next_id, speeds[s]), None));
                next_id += 1;
            }
            if slots.removable.contains(&i) {
                continue;
            }
            if first_id[i].is_none() {
                first_id[i] = self.tops[i].jump_id;
            }
            out.push((item.clone(), Some(i)));
        }
        let mut items = Vec::with_capacity(out.len());
        for (mut item, origin) in out {
            if let Some(target) = origin.and_then(|i| self.tops[i].jump_target) {
                let t = self.top_of_id.get(&target).copied();
                let new = t.and_then(|t| first_id[t..].iter().flatten().next().copied());
                match (t, new) {
                    (None, _) => {} // a target inside a complex item: kept as it is
                    (Some(_), Some(id)) => self.set_param1(&mut item, id),
                    (Some(_), None) => {
                        return Err(werr(format!(
                            "a DO_JUMP to doJumpId {target} would point past the last item"
                        )))
                    }
                }
            }
            items.push(item);
        }
        let mut root = self.root.clone();
        let list = root
            .get_mut("mission")
            .and_then(|m| m.get_mut("items"))
            .and_then(Json::as_array_mut)
            .ok_or_else(|| werr("the plan has lost its mission.items".into()))?;
        *list = items;
        let mut text = root.to_pretty();
        text.push('\n');
        Ok(text)
    }

    /// A DO_CHANGE_SPEED (ground speed, m/s, throttle unchanged) in the file's layout.
    fn speed_item(&self, id: i64, speed: f64) -> Json {
        let n = |v: i64| Json::Number(v.into());
        let params4 = vec![n(1), Json::from_f64(speed), n(-1), n(0)];
        let coordinate = || {
            (
                "coordinate".to_string(),
                Json::Array(vec![n(0), n(0), n(0)]),
            )
        };
        let mut kv = vec![
            ("autoContinue".to_string(), Json::Bool(true)),
            ("command".to_string(), n(commands::DO_CHANGE_SPEED as i64)),
        ];
        match self.layout {
            Layout::Params7 => {
                kv.push(("doJumpId".into(), n(id)));
                kv.push(("frame".into(), n(2)));
                let mut p = params4;
                p.extend([n(0), n(0), n(0)]);
                kv.push(("params".into(), Json::Array(p)));
            }
            Layout::Params4 => {
                kv.push(coordinate());
                kv.push(("doJumpId".into(), n(id)));
                kv.push(("frame".into(), n(2)));
                kv.push(("params".into(), Json::Array(params4)));
            }
            Layout::ParamKeys => {
                kv.push(coordinate());
                kv.push(("doJumpId".into(), n(id)));
                kv.push(("frame".into(), n(2)));
                for (k, p) in params4.into_iter().enumerate() {
                    kv.push((format!("param{}", k + 1), p));
                }
            }
        }
        kv.push(("type".into(), Json::String("SimpleItem".into())));
        Json::Object(kv)
    }

    /// Sets a DO_JUMP's target (param1) in whichever layout the item has.
    fn set_param1(&self, item: &mut Json, id: i64) {
        let v = Json::Number(id.into());
        if let Some(p) = item.get_mut("params").and_then(Json::as_array_mut) {
            if let Some(first) = p.first_mut() {
                *first = v;
            }
        } else if let Some(p) = item.get_mut("param1") {
            *p = v;
        }
    }
}
