//! `sortie envelope` end to end through the real binary, against `sortie check` of a
//! hover mission (an independent path through the binary); outputs only under temp dirs.

use crate::common;

use common::{assert_input_error, read_json, root, sortie, stderr};

/// The first step's battery current of `check` on a hover mission for `vehicle`.
fn check_hover_current(dir: &std::path::Path, vehicle: &str, body_extra: &str) -> f64 {
    let mission = dir.join("hover.toml");
    std::fs::write(
        &mission,
        format!(
            "vehicle = {:?}\nwaypoints = [[0.0, 0.0, 10.0]]\nhover_s = 5.0\n{body_extra}",
            root().join(vehicle)
        ),
    )
    .unwrap();
    let out = dir.join("check");
    let o = sortie(&[
        "check",
        mission.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let csv = std::fs::read_to_string(out.join("timeseries.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let row: Vec<&str> = lines.next().unwrap().split(',').collect();
    let k = header.iter().position(|h| *h == "i_b").unwrap();
    row[k].parse().unwrap()
}

#[test]
fn hover_current_equals_check_of_a_hover_mission() {
    let dir = tempfile::tempdir().unwrap();
    for (vehicle, extra, args) in [
        ("missions/vehicles/quad-4s2p.toml", "", vec![]),
        (
            "missions/vehicles/m100.toml",
            "payload_mass_kg = 0.5\n[environment]\naltitude_m = 1500.0\n",
            vec!["--payload-kg", "0.5", "--altitude-m", "1500"],
        ),
    ] {
        let i_check = check_hover_current(dir.path(), vehicle, extra);
        let out = dir.path().join("env");
        let _ = std::fs::remove_dir_all(&out);
        let mut a = vec!["envelope", vehicle, "--out", out.to_str().unwrap()];
        a.extend(args.iter());
        let o = sortie(&a);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        let s = read_json(&out.join("summary.json"));
        let payloads = s["payloads"].as_array().unwrap();
        let want = if extra.is_empty() { 0.0 } else { 0.5 };
        let p = payloads
            .iter()
            .find(|p| p["payload_kg"].as_f64() == Some(want))
            .unwrap();
        let i_env = p["hover"]["i_b_full_a"].as_f64().unwrap();
        assert!(
            (i_env - i_check).abs() <= 1e-6 * i_check,
            "{vehicle}: envelope {i_env} A vs check {i_check} A"
        );
        for f in [
            "envelope.csv",
            "charge_per_km.png",
            "charge_per_km.svg",
            "current.png",
        ] {
            assert!(out.join(f).is_file(), "{f}");
        }
    }
}

#[test]
fn m100_max_range_speed_lies_inside_its_speed_limit() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("m100");
    let o = sortie(&[
        "envelope",
        "missions/vehicles/m100.toml",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let s = read_json(&out.join("summary.json"));
    let limit = s["limits"]["max_speed_mps"].as_f64().unwrap();
    let p = s["payloads"].as_array().unwrap();
    // Payload 0 and the vehicle's limits.max_payload_kg.
    assert_eq!(p.len(), 2);
    assert_eq!(p[1]["payload_kg"].as_f64(), s["max_payload_kg"].as_f64());
    for q in p {
        let r = &q["max_range"];
        let v = r["speed_mps"].as_f64().unwrap();
        assert!(v > 0.0 && v < limit, "{v} vs {limit}");
        assert_eq!(r["inside_speed_range"].as_bool(), Some(true));
        // Charge per km at the maximum-range speed is below the charge per km at the
        // maximum-endurance speed (and the endurance there is shorter).
        let e = &q["max_endurance"];
        assert!(e["endurance_s"].as_f64() >= r["endurance_s"].as_f64());
        assert!(r["range_m"].as_f64() >= e["range_m"].as_f64());
    }
    // The heavier vehicle flies less far.
    assert!(p[1]["max_range"]["range_m"].as_f64() < p[0]["max_range"]["range_m"].as_f64());
    // The CSV has one row per payload and sweep speed, and no NaN.
    let csv = std::fs::read_to_string(out.join("envelope.csv")).unwrap();
    assert!(!csv.to_lowercase().contains("nan"));
    let rows = csv.lines().count() - 1;
    let n = (limit / 0.5).floor() as usize + 1 + usize::from(limit % 0.5 != 0.0);
    assert_eq!(rows, 2 * n);
}

#[test]
fn bad_vehicle_file_is_an_input_error() {
    let dir = tempfile::tempdir().unwrap();
    let v = dir.path().join("bad.toml");
    std::fs::write(&v, "name = \"x\"\nrotors = 4\nmass_kg = -1.0\n").unwrap();
    let out = dir.path().join("out");
    let o = sortie(&[
        "envelope",
        v.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_input_error(&o, "bad.toml", &out);
    let o = sortie(&[
        "envelope",
        dir.path().join("missing.toml").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_input_error(&o, "missing.toml", &out);
}

#[test]
fn payload_beyond_the_limit_names_the_flag() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    for (p, needle) in [
        ("--payload-kg=5", "max_payload_kg"),
        ("--payload-kg=-1", "≥ 0"),
    ] {
        let o = sortie(&[
            "envelope",
            "missions/vehicles/m100.toml",
            p,
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_input_error(&o, "--payload-kg", &out);
        assert!(stderr(&o).contains(needle), "{}", stderr(&o));
    }
    let o = sortie(&[
        "envelope",
        "missions/vehicles/m100.toml",
        "--altitude-m",
        "90000",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_input_error(&o, "--altitude-m", &out);
}
