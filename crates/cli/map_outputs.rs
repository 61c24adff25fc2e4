//! `path.geojson`: the flown path of a check on the earth, for any map viewer.

use sortie_groundstation::{geodesy, Geodetic};
use sortie_planner::check::CheckResult;
use sortie_planner::safe_return::{ReturnAnalysis, ReturnPoint};
use sortie_report::{GeoPath, GeoPoint};

/// Time between the path's vertices \[s\] (the last step is always a vertex).
pub const VERTEX_EVERY_S: f64 = 1.0;

/// The flown path of `r` about `home` (the mission's origin), with per-vertex time,
/// altitude, speed, battery current, voltage and SoC; points for home, the mission's
/// waypoints and the last point of safe return.
pub fn path(
    name: &str,
    r: &CheckResult,
    home: Geodetic,
    waypoints: &[[f64; 3]],
    returns: Option<&ReturnAnalysis>,
) -> GeoPath {
    let n = r.samples.len().min(r.trace.len());
    let every = ((VERTEX_EVERY_S / r.summary.dt_s).round() as usize).max(1);
    let mut steps: Vec<usize> = (0..n).step_by(every).collect();
    if n > 0 && steps.last() != Some(&(n - 1)) {
        steps.push(n - 1);
    }
    let s = &r.samples;
    let t = &r.trace;
    let geo: Vec<Geodetic> = steps
        .iter()
        .map(|&k| geodesy::from_local(s.position_m[t.input_row[k]], home))
        .collect();
    let col = |f: &dyn Fn(usize) -> f64| -> Vec<f64> { steps.iter().map(|&k| f(k)).collect() };
    let columns = vec![
        ("time_s".to_owned(), col(&|k| t.t_s[k])),
        (
            "alt_amsl_m".to_owned(),
            geo.iter().map(|g| g.alt_m).collect(),
        ),
        (
            "height_m".to_owned(),
            col(&|k| s.position_m[t.input_row[k]][2]),
        ),
        (
            "speed_mps".to_owned(),
            col(&|k| s.speed_mps[t.input_row[k]]),
        ),
        ("current_a".to_owned(), col(&|k| t.i_b[k])),
        ("voltage_v".to_owned(), col(&|k| t.v_b[k])),
        ("soc".to_owned(), col(&|k| t.soc[k])),
    ];
    let mut properties = serde_json::Map::new();
    properties.insert(
        "vertex_every_s".into(),
        serde_json::Value::from(VERTEX_EVERY_S),
    );
    properties.insert(
        "altitudes".into(),
        serde_json::Value::from("alt_amsl_m above mean sea level; height_m above home"),
    );
    let mut points = vec![point(home, [0.0; 3], "home", None)];
    for (i, w) in waypoints.iter().enumerate() {
        points.push(point(home, *w, &format!("waypoint {i}"), None));
    }
    if let Some(a) = returns {
        if let Some(p) = &a.last_safe {
            points.push(point(home, p.position_m, "last safe return", Some(p)));
        }
        if let Some(p) = &a.first_unsafe {
            points.push(point(home, p.position_m, "first unsafe return", Some(p)));
        }
    }
    GeoPath {
        name: name.to_owned(),
        lon_deg: geo.iter().map(|g| g.lon_deg).collect(),
        lat_deg: geo.iter().map(|g| g.lat_deg).collect(),
        columns,
        properties,
        points,
    }
}

fn point(home: Geodetic, enu_m: [f64; 3], name: &str, ret: Option<&ReturnPoint>) -> GeoPoint {
    let g = geodesy::from_local(enu_m, home);
    let mut properties = serde_json::Map::new();
    properties.insert("name".into(), serde_json::Value::from(name));
    properties.insert("alt_amsl_m".into(), serde_json::Value::from(g.alt_m));
    if let Some(p) = ret {
        properties.insert("time_s".into(), serde_json::Value::from(p.t_s));
        properties.insert("distance_m".into(), serde_json::Value::from(p.distance_m));
        properties.insert("soc".into(), serde_json::Value::from(p.soc_start));
        properties.insert("soc_landing".into(), serde_json::Value::from(p.soc_landing));
    }
    GeoPoint {
        lon_deg: g.lon_deg,
        lat_deg: g.lat_deg,
        properties,
    }
}
