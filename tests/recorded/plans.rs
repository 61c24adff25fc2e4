//! The binary on ground-station plans from other tools (`mission_plans/`: MAVSDK's
//! QGroundControl sample plans, ArduPilot's DO_CHANGE_SPEED autotest mission; see its
//! SOURCE.md): `check` flies them, gives lat/lon back, and refuses the broken ones naming
//! the item; `optimize` on the ArduPilot mission writes a plan `check` flies on no more
//! charge. The reader's own figures (positions, leg speeds, expansions) are tested in
//! `crates/groundstation/tests/`.

use std::path::Path;

use crate::common::{assert_input_error, read_json, sortie, stderr, stdout};

crate::trials!(
    the_qgroundcontrol_sample_is_checked_with_its_home_and_ignored_items,
    the_survey_is_flown_through_its_expanded_transects,
    the_ardupilot_mission_flies_its_change_speed_legs,
    broken_plans_are_refused_naming_the_item,
    optimize_round_trips_the_ardupilot_mission,
    optimize_refines_a_grid_too_coarse_for_the_corners,
);

const VEHICLE: &str = "missions/vehicles/quad-4s2p.toml";

fn check(plan: &Path, out: &Path) -> std::process::Output {
    sortie(&[
        "check",
        plan.to_str().unwrap(),
        "--vehicle",
        VEHICLE,
        "--out",
        out.to_str().unwrap(),
    ])
}

pub fn the_qgroundcontrol_sample_is_checked_with_its_home_and_ignored_items(data: &Path) {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("sample");
    let o = check(&data.join("mission_plans/qgroundcontrol_sample.plan"), &out);
    assert_eq!(o.status.code(), Some(0), "{}{}", stdout(&o), stderr(&o));
    let s = read_json(&out.join("summary.json"));
    // plannedHomePosition [47.3977507, 8.5456075, 488.93…].
    assert!((s["home"]["lat_deg"].as_f64().unwrap() - 47.3977507).abs() < 1e-12);
    assert!((s["home"]["lon_deg"].as_f64().unwrap() - 8.5456075).abs() < 1e-12);
    let ignored = s["plan"]["ignored_items"].as_array().unwrap();
    assert!(ignored.iter().any(|i| i["command"] == 2000), "{ignored:?}");
    // Take off to 50 m, legs of 75.878, 55.893 and 75.271 m, RTL at 50 m 58.671 m home,
    // descend 50 m: 365.714 m (east/north from the lat/lon differences with the WGS-84
    // radii of curvature at the home latitude). Every corner turns by 90° or more, so
    // each is a stop and the path is the polyline.
    let len = s["path_length_m"].as_f64().unwrap();
    assert!((len / 365.714 - 1.0).abs() < 2e-3, "path {len} m");
    assert!(out.join("path.geojson").is_file());
}

pub fn the_survey_is_flown_through_its_expanded_transects(data: &Path) {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("survey");
    let o = check(
        &data.join("mission_plans/qgroundcontrol_sample_with_survey.plan"),
        &out,
    );
    assert!(matches!(o.status.code(), Some(0 | 1)), "{}", stderr(&o));
    let s = read_json(&out.join("summary.json"));
    assert!(
        s["plan"]["route_points"].as_u64().unwrap() > 8,
        "{}",
        s["plan"]
    );
}

pub fn the_ardupilot_mission_flies_its_change_speed_legs(data: &Path) {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("wpl");
    let o = check(
        &data.join("mission_plans/ardupilot_do_change_speed.waypoints"),
        &out,
    );
    assert!(matches!(o.status.code(), Some(0 | 1)), "{}", stderr(&o));
    let s = read_json(&out.join("summary.json"));
    assert_eq!(s["plan"]["format"], "qgc_wpl_110");
    // The DO_CHANGE_SPEED items (4, 15, 10, 16 m/s) set the horizontal speeds of the
    // legs after them; 16 m/s is above quad-4s2p's 15 m/s limit and flown at 15.
    let legs = s["plan"]["legs"].as_array().unwrap();
    let plan_speeds: Vec<f64> = legs
        .iter()
        .filter(|l| l["speed_source"] == "plan")
        .map(|l| l["horizontal_speed_mps"].as_f64().unwrap())
        .collect();
    // One waypoint follows each DO_CHANGE_SPEED in the file.
    assert_eq!(plan_speeds, [4.0, 15.0, 10.0, 15.0], "{legs:?}");
    let notes = s["plan"]["notes"].to_string();
    assert!(
        notes.contains("16 m/s") && notes.contains("flown at 15 m/s"),
        "the capped 16 m/s is noted: {notes}"
    );
}

pub fn broken_plans_are_refused_naming_the_item(data: &Path) {
    let tmp = tempfile::tempdir().unwrap();
    for (file, needle) in [
        (
            "qgroundcontrol_sample_with_survey_missing_items.plan",
            "survey",
        ),
        (
            "qgroundcontrol_sample_with_survey_wrong_version.plan",
            "version",
        ),
        ("qgroundcontrol_sample_with_digicam_control.plan", "flight"),
    ] {
        let out = tmp.path().join(file);
        let o = check(&data.join("mission_plans").join(file), &out);
        assert_input_error(&o, needle, &out);
        assert!(stderr(&o).contains(file), "{file}: {}", stderr(&o));
    }
}

pub fn optimize_round_trips_the_ardupilot_mission(data: &Path) {
    let tmp = tempfile::tempdir().unwrap();
    let opt = tmp.path().join("opt");
    let plan = data.join("mission_plans/ardupilot_do_change_speed.waypoints");
    let o = sortie(&[
        "optimize",
        plan.to_str().unwrap(),
        "--vehicle",
        VEHICLE,
        "--grid",
        "200",
        "--out",
        opt.to_str().unwrap(),
    ]);
    assert!(matches!(o.status.code(), Some(0 | 1)), "{}", stderr(&o));
    let chk = tmp.path().join("chk");
    let orig = tmp.path().join("orig");
    let o = check(&opt.join("optimized.waypoints"), &chk);
    assert!(matches!(o.status.code(), Some(0 | 1)), "{}", stderr(&o));
    let o = check(&plan, &orig);
    assert!(matches!(o.status.code(), Some(0 | 1)), "{}", stderr(&o));
    let q = |d: &Path| {
        read_json(&d.join("summary.json"))["charge_ah"]
            .as_f64()
            .unwrap()
    };
    assert!(q(&chk) <= q(&orig), "{} > {}", q(&chk), q(&orig));
}

/// The ArduPilot mission's 1.3 km path on the default 500 points (2.6 m apart) misses the
/// first corner's curvature: the time-optimal profile flown breaks the 4 m/s² limit it
/// was built for (4.43 m/s²), so did every constant speed above 5.5 m/s, and the least
/// charge found was a 5.3 m/s crawl (0.79 Ah against the plan's own 0.54 Ah; with 1 s pieces
/// above 4.1 m/s, a 4 m/s crawl, 1.02 against 0.50 Ah). `optimize`
/// says so and solves again on 2000 points; the answer then beats the plan. With the
/// grid forced to 500, nothing beats the plan and the plan written is the user's file,
/// byte for byte, with the reason of every infeasible sweep speed in summary.json.
pub fn optimize_refines_a_grid_too_coarse_for_the_corners(data: &Path) {
    let tmp = tempfile::tempdir().unwrap();
    let plan = data.join("mission_plans/ardupilot_do_change_speed.waypoints");
    let run = |out: &Path, grid: Option<&str>| {
        let mut args = vec![
            "optimize",
            plan.to_str().unwrap(),
            "--vehicle",
            VEHICLE,
            "--out",
            out.to_str().unwrap(),
        ];
        if let Some(g) = grid {
            args.extend(["--grid", g]);
        }
        let o = sortie(&args);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        (o, read_json(&out.join("summary.json")))
    };
    let (o, s) = run(&tmp.path().join("auto"), None);
    assert!(
        stderr(&o).contains("breaks the acceleration limit it was built to respect"),
        "{}",
        stderr(&o)
    );
    // 2000 points asked for (the path's grid keeps the waypoints too: ±a few).
    let n = s["grid_points"].as_u64().unwrap();
    assert!((1990..=2010).contains(&n), "{n}");
    let from = s["grid_refined_from"].as_u64().unwrap();
    assert!((495..=510).contains(&from), "{from}");
    assert_eq!(s["time_optimal"]["feasible"], true, "{}", s["time_optimal"]);
    let q = s["charge_ah"].as_f64().unwrap();
    let plan_q = s["default_charge_ah"].as_f64().unwrap();
    assert!(q < 0.85 * plan_q, "optimized {q} Ah, the plan {plan_q} Ah");
    assert_eq!(s["plan_output"]["improved"], true, "{}", s["plan_output"]);
    // No slot written faster than the vehicle's 15 m/s (the ×1.1 refinement of a 15 m/s
    // slot wrote 16.5 m/s, which `check` flew at 15 and an autopilot would fly at 16.5).
    let v_max = sortie_planner::vehicle::FlightVehicle::load(Path::new(VEHICLE))
        .unwrap()
        .limits
        .max_speed_mps;
    let written = s["plan_output"]["slot_speeds_mps"].as_array().unwrap();
    assert!(
        written.iter().all(|v| v.as_f64().unwrap() <= v_max),
        "{written:?} against {v_max} m/s"
    );

    let (_, s) = run(&tmp.path().join("coarse"), Some("500"));
    assert!(
        s.get("grid_refined_from").is_none(),
        "the grid asked for is kept"
    );
    assert_eq!(s["time_optimal"]["feasible"], false);
    assert_eq!(
        s["time_optimal"]["violated"],
        serde_json::json!(["acceleration"])
    );
    let fast = s["sweep"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|p| p["speed_mps"].as_f64().unwrap() > 6.0)
        .collect::<Vec<_>>();
    assert!(!fast.is_empty());
    for p in fast {
        assert_eq!(p["feasible"], false, "{p}");
        assert_eq!(p["violated"], serde_json::json!(["acceleration"]), "{p}");
    }
    assert_eq!(s["plan_output"]["improved"], false, "{}", s["plan_output"]);
    let written = std::fs::read(tmp.path().join("coarse/optimized.waypoints")).unwrap();
    assert_eq!(
        written,
        std::fs::read(&plan).unwrap(),
        "the user's plan, unchanged"
    );
}
