//! Mission-file validation: every refusal names the file and the line or field.

use std::path::{Path, PathBuf};

use sortie_planner::mission::Mission;
use sortie_planner::vehicle::LoadError;

fn vehicle() -> String {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../missions/vehicles/quad-4s2p.toml")
        .display()
        .to_string()
}

fn load(dir: &Path, body: &str) -> Result<Mission, LoadError> {
    let p = dir.join("bad.toml");
    std::fs::write(&p, body).unwrap();
    Mission::load(&p)
}

fn field_of(e: &LoadError) -> &str {
    match e {
        LoadError::Param { error, .. } => &error.field,
        other => panic!("expected a field error, got {other}"),
    }
}

#[test]
fn refusals_name_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let v = vehicle();
    let cases = [
        (format!("vehicle = {v:?}\nwaypoints = []\n"), "waypoints"),
        (
            format!("vehicle = {v:?}\nwaypoints = [[0.0, 0.0, nan]]\nhover_s = 1.0\n"),
            "waypoints[0]",
        ),
        (
            format!("vehicle = {v:?}\nwaypoints = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 0.0, 0.0]]\n"),
            "waypoints[2]",
        ),
        (
            "vehicle = \"nowhere/none.toml\"\nwaypoints = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]\n".into(),
            "vehicle",
        ),
        (
            format!("vehicle = {v:?}\nwaypoints = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]\ncruise_speed_mps = -1.0\n"),
            "cruise_speed_mps",
        ),
        (
            format!("vehicle = {v:?}\nwaypoints = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]\n[constraints]\nmax_tilt_deg = 90.0\n"),
            "constraints.max_tilt_deg",
        ),
        (
            format!("vehicle = {v:?}\nwaypoints = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]\n[constraints]\nsoc_reserve = 1.0\n"),
            "constraints.soc_reserve",
        ),
        (
            format!("vehicle = {v:?}\nwaypoints = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]\n[constraints]\nmax_speed_mps = -3.0\n"),
            "constraints.max_speed_mps",
        ),
        (
            format!("vehicle = {v:?}\nwaypoints = [[0.0, 0.0, 0.0]]\n"),
            "hover_s",
        ),
        (
            format!("vehicle = {v:?}\nwaypoints = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]\nleg_speeds_mps = [1.0, 2.0]\n"),
            "leg_speeds_mps",
        ),
        (
            format!("vehicle = {v:?}\nwaypoints = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]\nstops = [{{ waypoint = 1, hold_s = 3.0 }}]\n"),
            "stops[0].waypoint",
        ),
        (
            format!("vehicle = {v:?}\nwaypoints = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]\n[environment]\naltitude_m = 100.0\nair_density_kg_m3 = 1.2\n"),
            "environment.air_density_kg_m3",
        ),
    ];
    for (body, field) in cases {
        let e = load(dir.path(), &body).expect_err(&body);
        assert_eq!(field_of(&e), field, "{body}\n→ {e}");
        let msg = e.to_string();
        assert!(msg.contains("bad.toml"), "{msg}");
    }
}

#[test]
fn syntax_errors_give_the_line() {
    let dir = tempfile::tempdir().unwrap();
    let body = format!(
        "vehicle = {:?}\nwaypoints = [[0.0, 0.0, 0.0]]\nhover_s = = 3\n",
        vehicle()
    );
    match load(dir.path(), &body) {
        Err(LoadError::Syntax { line, file, .. }) => {
            assert_eq!(line, 3);
            assert!(file.ends_with("bad.toml"));
        }
        other => panic!("{other:?}"),
    }
    // Unknown keys are refused with their line too.
    let body = format!(
        "vehicle = {:?}\nwaypoints = [[0.0, 0.0, 0.0]]\nhover_s = 3.0\ncruise_sped_mps = 3.0\n",
        vehicle()
    );
    match load(dir.path(), &body) {
        Err(LoadError::Syntax { line, .. }) => assert_eq!(line, 4),
        other => panic!("{other:?}"),
    }
}

#[test]
fn density_from_altitude_and_temperature() {
    let dir = tempfile::tempdir().unwrap();
    let body = format!(
        "vehicle = {:?}\nwaypoints = [[0.0, 0.0, 0.0]]\nhover_s = 3.0\n[environment]\naltitude_m = 0.0\ntemperature_c = 15.0\nwind_speed_mps = 5.0\nwind_from_deg = 180.0\n",
        vehicle()
    );
    let m = load(dir.path(), &body).unwrap();
    // ISA sea level: 101 325 Pa / (287.05 J/(kg·K) · 288.15 K) = 1.225 kg/m³.
    assert!((m.environment.rho_kg_m3 - 1.225).abs() < 1e-3);
    // 5 m/s from the south: the air moves north, exactly.
    assert_eq!(m.environment.wind_m_s, [0.0, 5.0, 0.0]);
    assert_eq!(m.dt_s, 0.01);
}

#[test]
fn sharp_corners_become_rest_points() {
    let dir = tempfile::tempdir().unwrap();
    let body = format!(
        "vehicle = {:?}\nwaypoints = [[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [20.0, 1.0, 0.0], [20.0, 11.0, 0.0]]\nhover_s = 5.0\n",
        vehicle()
    );
    let m = load(dir.path(), &body).unwrap();
    // 5.7° at waypoint 1 (flown through), ≈ 84° at waypoint 2 (a stop), then the end.
    assert_eq!(m.rest_points(), vec![(2, 0.0), (3, 5.0)]);
}
