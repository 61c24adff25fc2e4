//! `sortie validate-set` end to end through the binary, on copies of a few Matrice 100
//! logs in a temporary folder (the data folder is never written). Skips with `SKIP:` when
//! `SORTIE_DATA_DIR` is missing.

mod common;

use common::{assert_input_error, data_dir, sortie, stderr};

#[test]
fn validate_set_writes_table_summary_and_plots_and_lists_unreadable_files() {
    let Some(data) = data_dir("validate_set") else {
        return;
    };
    let src = data.join("m100_delivery_energy/flights_csv");
    if !src.is_dir() {
        eprintln!("SKIP: validate_set: {} not found", src.display());
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let logs = tmp.path().join("logs");
    std::fs::create_dir(&logs).unwrap();
    for f in ["12.csv", "88.csv", "211.csv"] {
        std::fs::copy(src.join(f), logs.join(f)).unwrap();
    }
    // A truncated copy: its last row has too few fields.
    let text = std::fs::read_to_string(src.join("1.csv")).unwrap();
    let cut = &text[..text.len() / 2];
    let cut = &cut[..cut.rfind(',').unwrap()];
    std::fs::write(logs.join("999.csv"), cut).unwrap();
    let out = tmp.path().join("out");
    let o = sortie(&[
        "validate-set",
        logs.to_str().unwrap(),
        "--vehicle",
        "missions/vehicles/m100.toml",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    for f in [
        "flights.csv",
        "summary.json",
        "charge_predicted_vs_measured.png",
        "charge_predicted_vs_measured.svg",
        "charge_error_vs_speed.png",
        "charge_error_vs_wind.svg",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let table = std::fs::read_to_string(out.join("flights.csv")).unwrap();
    assert!(!table.contains("NaN") && !table.contains("inf"));
    let rows: Vec<&str> = table.lines().collect();
    assert_eq!(rows.len(), 5, "header + 4 files: {table}");
    // Sorted by flight number; the unreadable file is listed with the line it fails on.
    assert!(rows[1].starts_with("12,cruise,train,"));
    assert!(rows[2].starts_with("88,cruise,held_out,"));
    assert!(rows[3].starts_with("211,ground,"));
    assert!(rows[4].starts_with("999,unreadable,"), "{}", rows[4]);
    assert!(
        rows[4].contains("999.csv:") && rows[4].contains("fields"),
        "{}",
        rows[4]
    );
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s["files"], 4);
    assert_eq!(s["kinds"]["cruise"], 2);
    let c = &s["vehicle_file"]["cruise"];
    assert_eq!(c["flights"], 2);
    let med = c["replay_abs_charge_error"]["median"].as_f64().unwrap();
    // Datasheet values: both flights under-predicted by 30–50 %.
    assert!(med > 0.3 && med < 0.5, "{med}");
    assert!(c["preflight_abs_charge_error"]["median"]
        .as_f64()
        .unwrap()
        .is_finite());
    let problems = s["not_evaluated"].as_array().unwrap();
    assert!(problems.iter().any(|p| p["flight"] == "999"));
    assert!(problems.iter().any(|p| p["flight"] == "211"));
}

#[test]
fn validate_set_refuses_bad_inputs_with_exit_2_and_no_results() {
    let tmp = tempfile::tempdir().unwrap();
    let empty = tmp.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    let out = tmp.path().join("out");
    let o = sortie(&[
        "validate-set",
        empty.to_str().unwrap(),
        "--vehicle",
        "missions/vehicles/m100.toml",
        "--out",
        out.to_str().unwrap(),
    ]);
    if stderr(&o).contains("APC table") {
        eprintln!("SKIP: validate_set refusals: no APC tables (set SORTIE_DATA_DIR)");
        return;
    }
    assert_input_error(&o, "no .csv or .csv.gz logs", &out);
    let bad = tmp.path().join("bad.toml");
    std::fs::write(&bad, "name = \"x\"\nrotors = 4\nmass_kg = -1.0\n").unwrap();
    let o = sortie(&[
        "validate-set",
        empty.to_str().unwrap(),
        "--vehicle",
        bad.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_input_error(&o, "bad.toml", &out);
}
