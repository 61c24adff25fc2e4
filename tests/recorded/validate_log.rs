//! `sortie validate --log` on the recorded PX4 ULogs of `$SORTIE_DATA_DIR/px4_ulog/`
//! (SOURCE.md): the two-battery CubeOrange log against a 4S vehicle (its packs are 6S
//! and 12S: flagged), the SITL log without measured current (voltage only), and the flight
//! without a battery topic (refused); a Matrice 100 log against a 4S vehicle (flagged).

use std::path::Path;

use crate::common::{read_json, sortie, stderr, stdout};

crate::trials!(
    small_log_replays_with_inspect_charge_and_flags_the_cells,
    sitl_log_without_current_compares_the_voltage_only,
    log_without_battery_topic_is_refused_naming_the_file,
    a_matrice_100_log_against_a_4s_vehicle_is_flagged_by_its_cells,
);

/// `sortie validate` of the ULog `name` against the 4S default vehicle.
fn validate(data: &Path, name: &str, out: &Path) -> std::process::Output {
    validate_on(
        &data.join("px4_ulog").join(name),
        "missions/vehicles/quad-4s2p.toml",
        out,
    )
}

fn validate_on(log: &Path, vehicle: &str, out: &Path) -> std::process::Output {
    sortie(&[
        "validate",
        "--log",
        log.to_str().unwrap(),
        "--vehicle",
        vehicle,
        "--out",
        out.to_str().unwrap(),
    ])
}

pub fn small_log_replays_with_inspect_charge_and_flags_the_cells(data: &Path) {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("v");
    let o = validate(data, "sample_log_small.ulg", &out);
    // 23.35 V (6S) on a 4S vehicle, and 0.28 A mean against the model's ≈ 10 A: exit 1.
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let s = read_json(&out.join("summary.json"));
    assert_eq!(s["format"], "px4_ulog");
    assert_eq!(s["mismatch"], true);
    let reasons = s["mismatch_reasons"].to_string();
    assert!(reasons.contains("4 cells"), "{reasons}");
    assert!(reasons.contains("mean measured current"), "{reasons}");
    // The log itself says so: PX4's BAT1_N_CELLS (BAT2_N_CELLS = 12 for the 49.5 V pack).
    assert!(reasons.contains("BAT1_N_CELLS = 6"), "{reasons}");
    assert_eq!(s["declared_cells"], 6);
    assert_eq!(s["compared"], "current_and_voltage");
    for k in [
        "current_rmse_a",
        "voltage_rmse_v",
        "charge_meas_ah",
        "charge_pred_ah",
        "charge_meas_whole_log_ah",
        "mean_current_pred_a",
        "soc_initial",
    ] {
        let x = s[k]
            .as_f64()
            .unwrap_or_else(|| panic!("no finite {k}: {s}"));
        assert!(x.is_finite(), "{k} = {x}");
    }
    // The whole-log charge is `sortie inspect`'s for the compared battery (0: the first
    // with measured current when none fits the vehicle's cells).
    let insp = tmp.path().join("i");
    let log = data.join("px4_ulog").join("sample_log_small.ulg");
    let oi = sortie(&[
        "inspect",
        log.to_str().unwrap(),
        "--out",
        insp.to_str().unwrap(),
    ]);
    assert_eq!(oi.status.code(), Some(0), "{}", stderr(&oi));
    let i = read_json(&insp.join("summary.json"));
    let inst = s["battery_instance"].as_u64().unwrap();
    assert_eq!(inst, 0);
    let b = &i["batteries"][inst as usize];
    assert_eq!(b["instance"].as_u64(), Some(inst));
    assert_eq!(s["charge_meas_whole_log_ah"], b["charge_ah"]);
    // The armed window (log start … disarmed at 5.503 s) holds less charge than the log.
    let (w, whole) = (
        s["charge_meas_ah"].as_f64().unwrap(),
        s["charge_meas_whole_log_ah"].as_f64().unwrap(),
    );
    assert!(w > 0.0 && w < whole, "{w} vs {whole}");
    assert_eq!(s["window_source"], "armed");
    assert!(s["window_s"][1].as_f64().unwrap() <= 5.503023 + 1e-9);
    assert!(out.join("current.png").exists() && out.join("voltage.svg").exists());
}

pub fn sitl_log_without_current_compares_the_voltage_only(data: &Path) {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("v");
    let o = validate(data, "sample_px4_events.ulg", &out);
    let err = stderr(&o);
    assert!(err.contains("no measured current"), "{err}");
    let s = read_json(&out.join("summary.json"));
    assert_eq!(s["compared"], "voltage_only");
    assert_eq!(s["current_measured"], false);
    assert!(s["current_rmse_a"].is_null() && s["charge_meas_ah"].is_null());
    let v = s["voltage_rmse_v"].as_f64().unwrap();
    assert!(v.is_finite() && v >= 0.0, "{v}");
    assert!(s["charge_pred_ah"].as_f64().unwrap() > 0.0);
    // Without a measured current the cell count fits (a 4S SITL pack; BAT1_N_CELLS says
    // 4), but its ESCs do not: the SITL quad's rotors turn at ≈ 3300 rpm, a fifth of
    // what the 5-inch vehicle's would for the same flight — other propellers, exit 1.
    assert_eq!(s["declared_cells"], 4);
    assert_eq!(o.status.code(), Some(1), "{err}");
    let reasons = s["mismatch_reasons"].to_string();
    assert!(reasons.contains("mean logged rotor speed"), "{reasons}");
    assert!(!reasons.contains("cells"), "{reasons}");
    assert_eq!(s["rotor_speeds"]["escs"], 4);
}

pub fn log_without_battery_topic_is_refused_naming_the_file(data: &Path) {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("v");
    let o = validate(data, "sample.ulg", &out);
    assert_eq!(o.status.code(), Some(2));
    let err = stderr(&o);
    assert!(
        err.contains("sample.ulg") && err.contains("no battery topic"),
        "{err}"
    );
    assert!(!out.join("summary.json").exists());
}

/// The Matrice 100 logs' 6S pack (23.8 V at rest) on the 4S default vehicle: flagged by
/// the cell count as the autopilot logs are (before, the replay exited 0 with a 5.9 V
/// voltage RMSE); on its own vehicle file the same log is no mismatch.
pub fn a_matrice_100_log_against_a_4s_vehicle_is_flagged_by_its_cells(data: &Path) {
    let tmp = tempfile::tempdir().unwrap();
    let log = data.join("m100_delivery_energy/flights_csv/88.csv");
    let run = |vehicle: &str, out: &Path| validate_on(&log, vehicle, out);
    let out = tmp.path().join("quad");
    let o = run("missions/vehicles/quad-4s2p.toml", &out);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let s = read_json(&out.join("summary.json"));
    let reasons = s["mismatch_reasons"].to_string();
    assert!(
        reasons.contains("rest voltage 23.79 V is outside the vehicle's 4 cells"),
        "{reasons}"
    );
    let out = tmp.path().join("m100");
    let o = run("missions/vehicles/m100.toml", &out);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let s = read_json(&out.join("summary.json"));
    assert_eq!(s["mismatch"], false);
    // The drag area its attitude implies, through its mean anemometer wind: flight 88 is
    // held out of m100-fitted.toml's training flights, whose pooled drag per unit mass is
    // 0.0334 m²/kg (its `cd_area_m2` comment); one flight agrees within 30 % (measured
    // 0.0315).
    let d = &s["drag_from_attitude"];
    assert_eq!(
        d["airspeed"], "ground_speed_less_anemometer_mean_wind",
        "{d:#}"
    );
    assert_eq!(d["file_cd_area_m2"].as_f64(), Some(0.04));
    let k = d["k_m2_per_kg"].as_f64().unwrap();
    let cd = d["cd_area_m2"].as_f64().unwrap();
    assert!((cd / (k * (2.655 + 0.25)) - 1.0).abs() < 1e-9, "{d:#}");
    assert!(
        (k / 0.0334 - 1.0).abs() < 0.3,
        "flight 88's drag per unit mass {k}"
    );
    assert!(
        stdout(&o).contains("drag area from the logged attitude"),
        "{}",
        stdout(&o)
    );
}
