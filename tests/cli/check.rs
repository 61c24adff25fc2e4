//! `sortie check` end to end through the real binary; outputs only under temp dirs.

use crate::common;

use std::path::{Path, PathBuf};
use std::process::Output;

use common::root as repo;

fn check(args: &[&str]) -> Output {
    let mut all = vec!["check"];
    all.extend_from_slice(args);
    common::sortie(&all)
}

fn write_mission(dir: &Path, body: &str) -> PathBuf {
    let p = dir.join("mission.toml");
    let v = repo().join("missions/vehicles/quad-4s2p.toml");
    std::fs::write(
        &p,
        format!("vehicle = {:?}\n{body}", v.display().to_string()),
    )
    .unwrap();
    p
}

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

#[test]
fn feasible_mission_writes_everything_and_exits_0() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("res");
    let o = check(&["missions/figure8.toml", "--out", out.to_str().unwrap()]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(stdout.starts_with("FEASIBLE"), "{stdout}");
    for f in [
        "summary.json",
        "timeseries.csv",
        "soc.png",
        "current.png",
        "voltage.png",
        "path_top.png",
        "path_side.png",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let s = summary(&out);
    assert_eq!(s["feasible"], true);
    for k in [
        "flight_time_s",
        "charge_ah",
        "energy_wh",
        "v_b_min_v",
        "soc_end",
    ] {
        assert!(s[k].as_f64().is_some_and(f64::is_finite), "{k}");
    }
    assert!(s["violations"].as_array().unwrap().is_empty());
    assert!(!s["margins"].as_array().unwrap().is_empty());
    assert!(
        s["rotor_calibration"]["max_abs_rel_power_err"]
            .as_f64()
            .unwrap()
            < 0.03
    );
    let csv = std::fs::read_to_string(out.join("timeseries.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    for c in [
        "t_s",
        "soc",
        "v_b",
        "i_b",
        "duty_1",
        "x_m",
        "y_m",
        "z_m",
        "speed_mps",
        "thrust_n",
        "rpm_1",
        "rpm_4",
        "tilt_deg",
    ] {
        assert!(header.split(',').any(|h| h == c), "column {c} in {header}");
    }
}

#[test]
fn infeasible_mission_exits_1_with_violations() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("res");
    let o = check(&["missions/delivery-far.toml", "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stdout).starts_with("INFEASIBLE"));
    let s = summary(&out);
    assert_eq!(s["feasible"], false);
    let v = s["violations"].as_array().unwrap();
    assert!(v.iter().any(|x| x["constraint"] == "soc_reserve"));
    for x in v {
        for k in ["t_s", "value", "limit", "by"] {
            assert!(x[k].as_f64().is_some_and(f64::is_finite), "{k}");
        }
        assert_eq!(x["position_m"].as_array().unwrap().len(), 3);
    }
}

#[test]
fn bad_missions_exit_2_naming_file_and_field() {
    let tmp = tempfile::tempdir().unwrap();
    let cases = [
        (
            "waypoints = [[0.0, 0.0, 0.0]]\nhover_s = = 2\n",
            "mission.toml:3",
        ),
        ("waypoints = []\n", "`waypoints`"),
        (
            "waypoints = [[0.0, nan, 0.0]]\nhover_s = 2.0\n",
            "`waypoints[0]`",
        ),
        (
            "waypoints = [[0.0, 0.0, 0.0], [5.0, 0.0, 0.0]]\n[constraints]\nmax_tilt_deg = 95.0\n",
            "`constraints.max_tilt_deg`",
        ),
        (
            "waypoints = [[0.0, 0.0, 0.0], [5.0, 0.0, 0.0]]\n[constraints]\nsoc_reserve = -0.1\n",
            "`constraints.soc_reserve`",
        ),
        (
            "waypoints = [[0.0, 0.0, 0.0], [5.0, 0.0, 0.0]]\ncruise_speed_mps = -2.0\n",
            "`cruise_speed_mps`",
        ),
    ];
    for (body, needle) in cases {
        let m = write_mission(tmp.path(), body);
        let out = tmp.path().join("never");
        let o = check(&[m.to_str().unwrap(), "--out", out.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{body}: {err}");
        assert!(
            err.contains("mission.toml") && err.contains(needle),
            "{body}: {err}"
        );
        assert!(!out.exists(), "no results folder on an input error");
    }
    // A missing vehicle file.
    let m = tmp.path().join("novehicle.toml");
    std::fs::write(
        &m,
        "vehicle = \"gone.toml\"\nwaypoints = [[0.0, 0.0, 0.0]]\nhover_s = 1.0\n",
    )
    .unwrap();
    let o = check(&[
        m.to_str().unwrap(),
        "--out",
        tmp.path().join("x").to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        err.contains("novehicle.toml") && err.contains("`vehicle`") && err.contains("gone.toml"),
        "{err}"
    );
    // A missing mission file.
    let o = check(&[
        "no/such/mission.toml",
        "--out",
        tmp.path().join("y").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("no/such/mission.toml"));
}

#[test]
fn a_missing_apc_table_names_the_file_and_the_variable() {
    let tmp = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(repo().join("missions/vehicles/quad-4s2p.toml")).unwrap();
    let v = tmp.path().join("v.toml");
    std::fs::write(&v, text.replace("PER3_5x37E-3.dat", "PER3_nothere.dat")).unwrap();
    let m = tmp.path().join("m.toml");
    std::fs::write(
        &m,
        "vehicle = \"v.toml\"\nwaypoints = [[0.0, 0.0, 1.0]]\nhover_s = 1.0\n",
    )
    .unwrap();
    let o = check(&[
        m.to_str().unwrap(),
        "--out",
        tmp.path().join("r").to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        err.contains("v.toml")
            && err.contains("propeller.apc_table")
            && err.contains("PER3_nothere.dat")
            && err.contains("SORTIE_DATA_DIR"),
        "{err}"
    );
}

#[test]
fn endurance_reports_laps() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("res");
    let o = check(&[
        "missions/figure8.toml",
        "--endurance",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let s = summary(&out);
    let laps = s["endurance"]["laps_completed"].as_u64().unwrap();
    assert!(laps > 1, "{laps}");
    assert!(String::from_utf8_lossy(&o.stdout).contains("full laps"));
}

#[test]
fn two_runs_give_identical_summary_bytes() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    for d in [&a, &b] {
        let o = check(&["missions/inspection.toml", "--out", d.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(0));
    }
    let read = |d: &Path, f: &str| std::fs::read(d.join(f)).unwrap();
    assert_eq!(read(&a, "summary.json"), read(&b, "summary.json"));
    assert_eq!(read(&a, "timeseries.csv"), read(&b, "timeseries.csv"));
}

/// `sortie check` on `mission` with `SORTIE_DATA_DIR` set to `data` (or removed).
fn check_with_data_dir(data: Option<&Path>, mission: &Path, out: &Path) -> Output {
    let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_sortie"));
    c.args([
        "check",
        mission.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ])
    .current_dir(repo());
    match data {
        Some(d) => c.env("SORTIE_DATA_DIR", d),
        None => c.env_remove("SORTIE_DATA_DIR"),
    };
    c.output().expect("the sortie binary runs")
}

#[test]
fn a_data_dir_that_is_not_a_folder_exits_2_naming_the_variable_and_the_path() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("r");
    let gone = tmp.path().join("no-such-data");
    // The shipped mission needs no data folder, but a wrong one is still refused.
    let o = check_with_data_dir(Some(&gone), &repo().join("missions/survey.toml"), &out);
    common::assert_input_error(&o, "SORTIE_DATA_DIR", &out);
    assert!(
        common::stderr(&o).contains(gone.to_str().unwrap()),
        "{}",
        common::stderr(&o)
    );
    // A file is not a folder either.
    let file = tmp.path().join("a-file");
    std::fs::write(&file, "").unwrap();
    let o = check_with_data_dir(Some(&file), &repo().join("missions/survey.toml"), &out);
    common::assert_input_error(&o, "a-file", &out);
}

#[test]
fn the_apc_table_is_looked_up_beside_the_vehicle_then_in_the_data_dir_only() {
    let tmp = tempfile::tempdir().unwrap();
    let shipped = common::shipped_apc_table("PER3_5x37E-3.dat");
    // A data folder of our own holding a copy of the table, and a vehicle in another
    // folder naming the table by its bare file name.
    let data = tmp.path().join("data");
    std::fs::create_dir_all(data.join("apc_propellers")).unwrap();
    std::fs::copy(&shipped, data.join("apc_propellers/PER3_5x37E-3.dat")).unwrap();
    let vdir = tmp.path().join("vehicles");
    std::fs::create_dir(&vdir).unwrap();
    let text = std::fs::read_to_string(repo().join("missions/vehicles/quad-4s2p.toml")).unwrap();
    let bare = text.replace(
        "apc_table = \"propellers/PER3_5x37E-3.dat\"",
        "apc_table = \"PER3_5x37E-3.dat\"",
    );
    assert_ne!(bare, text, "test edit did not apply");
    std::fs::write(vdir.join("v.toml"), &bare).unwrap();
    let m = vdir.join("m.toml");
    std::fs::write(
        &m,
        "vehicle = \"v.toml\"\nwaypoints = [[0.0, 0.0, 1.0], [5.0, 0.0, 1.0]]\nhover_s = 1.0\n",
    )
    .unwrap();
    let table_of = |out: &Path| {
        let s = summary(out);
        PathBuf::from(s["rotor_calibration"]["apc_table"].as_str().unwrap())
    };
    // Not beside the vehicle and no SORTIE_DATA_DIR: refused, naming where it looked
    // and that the variable is not set (no default data folder).
    let out = tmp.path().join("r0");
    let o = check_with_data_dir(None, &m, &out);
    common::assert_input_error(&o, "SORTIE_DATA_DIR is not set", &out);
    assert!(common::stderr(&o).contains("propeller.apc_table"));
    // In $SORTIE_DATA_DIR/apc_propellers/.
    let out1 = tmp.path().join("r1");
    let o = check_with_data_dir(Some(&data), &m, &out1);
    assert_eq!(o.status.code(), Some(0), "{}", common::stderr(&o));
    assert_eq!(
        table_of(&out1),
        data.join("apc_propellers/PER3_5x37E-3.dat")
    );
    // A copy beside the vehicle wins over the data folder.
    std::fs::copy(&shipped, vdir.join("PER3_5x37E-3.dat")).unwrap();
    let out2 = tmp.path().join("r2");
    let o = check_with_data_dir(Some(&data), &m, &out2);
    assert_eq!(o.status.code(), Some(0), "{}", common::stderr(&o));
    assert_eq!(table_of(&out2), vdir.join("PER3_5x37E-3.dat"));
    // Same table bytes, same calibration and results: the summaries differ only in
    // the table's path.
    let (mut a, mut b) = (summary(&out1), summary(&out2));
    a["rotor_calibration"]["apc_table"] = serde_json::Value::Null;
    b["rotor_calibration"]["apc_table"] = serde_json::Value::Null;
    assert_eq!(a, b);
    assert_eq!(
        std::fs::read(out1.join("timeseries.csv")).unwrap(),
        std::fs::read(out2.join("timeseries.csv")).unwrap()
    );
}
