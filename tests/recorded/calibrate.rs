//! `sortie calibrate` on Matrice 100 delivery flights: the written vehicle file loads as
//! it is and flies a shipped mission; the identification lowers the training cost of the
//! datasheet file (which under-predicts every flight by 30–50 %); the `[calibration]`
//! table holds one held-out error per flight; `validate-set` reads it back as the
//! coverage of its 90 % interval, and says "unknown" for a vehicle without one.

use std::path::Path;

use sortie_planner::vehicle::{CalibrationMethod, FlightVehicle};

use crate::common::{assert_input_error, read_json, root, sortie, stderr};

crate::trials!(
    calibrate_writes_a_vehicle_that_loads_and_flies_a_shipped_mission,
    calibrate_refuses_bad_arguments_naming_them,
    validate_set_reports_interval_coverage_or_says_it_is_unknown,
);

const FLIGHTS: [&str; 5] = ["12.csv", "88.csv", "1.csv", "14.csv", "148.csv"];

pub fn calibrate_writes_a_vehicle_that_loads_and_flies_a_shipped_mission(data: &Path) {
    let src = data.join("m100_delivery_energy/flights_csv");
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("cal");
    let mut args: Vec<String> = vec!["calibrate".into()];
    args.extend(FLIGHTS.iter().map(|f| src.join(f).display().to_string()));
    args.extend(
        [
            "--vehicle",
            "missions/vehicles/m100.toml",
            "--mass-unknown",
            "--folds",
            "2",
            "--out",
            out.to_str().unwrap(),
        ]
        .map(String::from),
    );
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    let o = sortie(&refs);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(stderr(&o).contains("calibrate: fold 2/2"), "{}", stderr(&o));
    let path = out.join("vehicle.toml");
    let fv = FlightVehicle::load(&path).unwrap_or_else(|e| panic!("{e}"));
    let c = fv.vehicle.calibration.as_ref().expect("[calibration]");
    assert_eq!(c.method, CalibrationMethod::KFold { k: 2 });
    assert_eq!((c.flights, c.preflight_charge_error_rel.len()), (5, 5));
    let text = std::fs::read_to_string(&path).unwrap();
    for key in ["mass_kg =", "r0_ohm ="] {
        let line = text.lines().find(|l| l.starts_with(key)).expect(key);
        assert!(
            line.contains("# CALIBRATED:") && line.contains("on 5 flights"),
            "{line}"
        );
    }
    // The drag area comes from the logged attitude, with the flights' jackknife error.
    let line = text
        .lines()
        .find(|l| l.starts_with("cd_area_m2 ="))
        .unwrap();
    assert!(
        line.contains("# CALIBRATED:")
            && line.contains("jackknife over flights")
            && line.contains("from the attitude in flight")
            && line.contains("of 5 flights"),
        "{line}"
    );
    // With the mass identified, the no-load current is kept (the two are confounded).
    let i0 = text.lines().find(|l| l.starts_with("i0_a =")).unwrap();
    assert!(!i0.contains("CALIBRATED"), "{i0}");
    // The datasheet file under-predicts these flights by 30–50 %; the fit removes most.
    let s = read_json(&out.join("summary.json"));
    let fit = &s["run"]["fit"];
    let before = fit["cost_initial"]["median_abs_charge_error"]
        .as_f64()
        .unwrap();
    let after = fit["cost_fitted"]["median_abs_charge_error"]
        .as_f64()
        .unwrap();
    assert!(before > 0.3 && after < 0.15, "{before} → {after}");
    assert_eq!(s["run"]["held_out"].as_array().unwrap().len(), 5);
    // Mass and no-load current trade off in hover: the fit reports their correlation
    // (the no-load current is the probe when the mass is identified).
    assert_eq!(fit["correlation_params"][0], "mass_kg");
    assert_eq!(fit["correlation_params"][1], "motor_i0_a");
    let r = fit["correlation"][0][1].as_f64().unwrap();
    assert!((-1.0 - 1e-9..-0.9).contains(&r), "{r}");
    let mass = fv.vehicle.file.mass_kg;
    assert!(mass > 3.0 && mass < 4.5, "{mass}");

    // The shipped five-minute hover with the calibrated vehicle: the heavier vehicle
    // draws ≈ (m/m₀)^1.5 the datasheet's charge (momentum-theory hover power).
    let hover = |vehicle: &Path, name: &str| {
        let text = std::fs::read_to_string(root().join("missions/hover-5min.toml"))
            .unwrap()
            .replace(
                "vehicle = \"vehicles/quad-4s2p.toml\"",
                &format!("vehicle = {:?}", vehicle.display().to_string()),
            );
        let m = tmp.path().join(format!("{name}.toml"));
        std::fs::write(&m, text).unwrap();
        let dir = tmp.path().join(name);
        let o = sortie(&["check", m.to_str().unwrap(), "--out", dir.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        read_json(&dir.join("summary.json"))["charge_ah"]
            .as_f64()
            .unwrap()
    };
    let q_cal = hover(&path, "hover-cal");
    let q_ds = hover(&root().join("missions/vehicles/m100.toml"), "hover-ds");
    let ratio = q_cal / q_ds;
    let expect = (mass / 2.655f64).powf(1.5);
    assert!(
        ratio > 1.2 && (ratio / expect - 1.0).abs() < 0.25,
        "{ratio} against {expect}"
    );
}

pub fn calibrate_refuses_bad_arguments_naming_them(data: &Path) {
    let src = data.join("m100_delivery_energy/flights_csv");
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("cal");
    let one = src.join("88.csv");
    let run = |extra: &[&str]| {
        let mut a = vec![
            "calibrate",
            one.to_str().unwrap(),
            "--vehicle",
            "missions/vehicles/m100.toml",
            "--out",
            out.to_str().unwrap(),
        ];
        a.extend_from_slice(extra);
        sortie(&a)
    };
    assert_input_error(&run(&["--train", "mod:3"]), "--train \"mod:3\"", &out);
    assert_input_error(&run(&[]), "cannot be split into 5 folds", &out);
    // validate-set --fit names the command that replaced it.
    let o = sortie(&[
        "validate-set",
        src.to_str().unwrap(),
        "--vehicle",
        "missions/vehicles/m100.toml",
        "--out",
        out.to_str().unwrap(),
        "--fit",
    ]);
    assert_input_error(&o, "sortie calibrate", &out);
}

pub fn validate_set_reports_interval_coverage_or_says_it_is_unknown(data: &Path) {
    let src = data.join("m100_delivery_energy/flights_csv");
    let tmp = tempfile::tempdir().unwrap();
    for (vehicle, calibrated) in [("m100.toml", false), ("m100-fitted.toml", true)] {
        let out = tmp.path().join(vehicle);
        let o = sortie(&[
            "validate-set",
            src.to_str().unwrap(),
            "--vehicle",
            &format!("missions/vehicles/{vehicle}"),
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        let s = read_json(&out.join("summary.json"));
        let c = &s["vehicle_file"]["preflight_interval_coverage"]["cruise_held_out"];
        assert_eq!(c["confidence"], 0.9);
        if calibrated {
            let v = c["value"].as_f64().unwrap();
            assert!(
                (0.0..=1.0).contains(&v) && c["flights"].as_u64().unwrap() > 5,
                "{c}"
            );
        } else {
            assert!(c["value"].is_null(), "{c}");
            assert!(
                c["reason"].as_str().unwrap().contains("no [calibration]"),
                "{c}"
            );
        }
    }
}
