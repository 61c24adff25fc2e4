//! The binary on recorded flights: `sortie replay` reproducing the paper's Table II on
//! the NeuroBEM lemniscate, `sortie validate` on a NeuroBEM segment, `sortie
//! validate-set` on copies of Matrice 100 logs (in temporary folders; the data folder is
//! never written).

use std::path::Path;

use crate::common::{assert_input_error, read_json, sortie, stderr, stdout};

crate::trials!(
    lemniscate_reproduces_table_ii,
    bad_replay_inputs_exit_2_naming_file_and_line,
    neurobem_segment_writes_metrics_and_plots,
    a_good_log_with_a_bad_vehicle_exits_2_naming_it,
    validate_set_writes_table_summary_and_plots_and_lists_unreadable_files,
);

/// Table II, lemniscate row: (constant, Thévenin) max current, mean current, flight time.
const PAPER: [(f64, f64); 3] = [(12.33, 18.98), (11.67, 12.44), (1232.6, 1155.9)];

const SEGMENT: &str = "neurobem_segments/merged_2021-02-23-10-48-03_seg_2_bemnn.csv";

fn summary(dir: &Path) -> serde_json::Value {
    read_json(&dir.join("summary.json"))
}

fn validate(log: &Path, vehicle: &str, out: &Path) -> std::process::Output {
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

pub fn lemniscate_reproduces_table_ii(data: &Path) {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("replay");
    let log = data.join("neurobem_segments/merged_2021-02-23-10-48-03_seg_2_bemnn.csv");
    let prop = data.join("apc_propellers/PER3_5x37E-3.dat");
    let o = sortie(&[
        "replay",
        "--log",
        log.to_str().unwrap(),
        "--prop",
        prop.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let s = read_json(&out.join("summary.json"));
    let get = |m: &str, k: &str| s[m][k].as_f64().unwrap();
    let ours = [
        (
            get("constant", "i_eps_max_a"),
            get("thevenin", "i_eps_max_a"),
        ),
        (
            get("constant", "i_eps_mean_a"),
            get("thevenin", "i_eps_mean_a"),
        ),
        (
            get("constant", "flight_time_s"),
            get("thevenin", "flight_time_s"),
        ),
    ];
    for ((c, t), (pc, pt)) in ours.iter().zip(PAPER) {
        assert!((c / pc - 1.0).abs() <= 0.05, "constant {c} vs paper {pc}");
        assert!((t / pt - 1.0).abs() <= 0.05, "Thévenin {t} vs paper {pt}");
    }
    // Orderings: the Thévenin battery draws more (max and mean) and empties sooner.
    assert!(ours[0].1 > ours[0].0 && ours[1].1 > ours[1].0 && ours[2].1 < ours[2].0);
    for m in ["constant", "thevenin"] {
        assert_eq!(s[m]["end_reason"], "soc_floor");
        assert!(s[m]["soc_end"].as_f64().unwrap() <= 0.0);
        // Both run the log as a lap: ~29.4 s a lap, ~40 laps.
        let laps = s[m]["laps"].as_array().unwrap();
        assert!(laps.len() > 30, "{} laps", laps.len());
        assert_eq!(laps[0]["complete"], true);
        assert_eq!(laps[laps.len() - 1]["complete"], false);
    }
    // The lap figures add up to the run's charge: 4000 mAh for a run to SoC 0.
    let lap_charge: f64 = s["thevenin"]["laps"]
        .as_array()
        .unwrap()
        .iter()
        .map(|l| l["charge_ah"].as_f64().unwrap())
        .sum();
    assert!((lap_charge - get("thevenin", "charge_ah")).abs() < 1e-9);
    assert!((get("thevenin", "charge_ah") - 4.0).abs() < 1e-3);
    for f in [
        "eps_current_soc.png",
        "eps_current_soc.svg",
        "voltage.png",
        "motor_current.png",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let table = stdout(&o);
    assert!(
        table.contains("flight time, s") && table.contains("ratio %"),
        "{table}"
    );
}

pub fn bad_replay_inputs_exit_2_naming_file_and_line(data: &Path) {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("never");
    let log = data.join("neurobem_segments/merged_2021-02-23-10-48-03_seg_2_bemnn.csv");
    let prop = data.join("apc_propellers/PER3_5x37E-3.dat");
    let text = std::fs::read_to_string(&log).unwrap();
    // Truncated: the last line cut in the middle.
    let truncated: String =
        text.lines().take(101).collect::<Vec<_>>().join("\n") + "\n8.9,-1.4,0.3\n";
    let t = tmp.path().join("truncated.csv");
    std::fs::write(&t, truncated).unwrap();
    let o = sortie(&[
        "replay",
        "--log",
        t.to_str().unwrap(),
        "--prop",
        prop.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_input_error(&o, "truncated.csv:102", &out);
    // Missing column: `mot 3` renamed.
    let m = tmp.path().join("missing.csv");
    std::fs::write(&m, text.replacen("mot 3", "mot three", 1)).unwrap();
    let o = sortie(&[
        "replay",
        "--log",
        m.to_str().unwrap(),
        "--prop",
        prop.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_input_error(&o, "mot 3", &out);
    // A propeller file with a broken block: a row of the 3000 rpm block cut short.
    let ptext = std::fs::read_to_string(&prop).unwrap();
    let idx = ptext.find("PROP RPM =       3000").unwrap();
    let mut lines: Vec<String> = ptext.lines().map(str::to_string).collect();
    let block_line = ptext[..idx].matches('\n').count();
    let broken_line = block_line + 5; // 0-based index of the block's first data row
    lines[broken_line] = "         0.0        0.00      0.0000".to_string();
    let b = tmp.path().join("broken.dat");
    std::fs::write(&b, lines.join("\n")).unwrap();
    let o = sortie(&[
        "replay",
        "--log",
        log.to_str().unwrap(),
        "--prop",
        b.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_input_error(&o, &format!("broken.dat:{}", broken_line + 1), &out);
}

pub fn neurobem_segment_writes_metrics_and_plots(data: &Path) {
    let log = data.join(SEGMENT);
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("val");
    let o = validate(&log, "missions/vehicles/neurobem-quad.toml", &out);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let s = summary(&out);
    // One metric row per data line of the log, counted here independently.
    let lines = std::fs::read_to_string(&log)
        .unwrap()
        .lines()
        .skip(1)
        .filter(|l| !l.trim().is_empty())
        .count();
    assert_eq!(s["rows"].as_u64(), Some(lines as u64));
    // The fitted vehicle file predicts the measured rotor speeds of this segment to within
    // 2 % RMS (README table: 1.5 %), thrust likewise; the halves bracket the whole log.
    let w = s["rotor_speed_rmse_rel"].as_f64().unwrap();
    let t = s["thrust_rmse_rel"].as_f64().unwrap();
    assert!(w > 0.0 && w < 0.02, "rotor_speed_rmse_rel {w}");
    assert!(t > 0.0 && t < 0.03, "thrust_rmse_rel {t}");
    let h1 = s["vehicle_first_half"]["rotor_speed_rmse_rel"]
        .as_f64()
        .unwrap();
    let h2 = s["vehicle_second_half"]["rotor_speed_rmse_rel"]
        .as_f64()
        .unwrap();
    assert!(
        w <= h1.max(h2) + 1e-12 && w >= h1.min(h2) - 1e-12,
        "{h1} {w} {h2}"
    );
    // The vehicle file names its learned speed residual; the physical chain alone is
    // reported beside it, and on this segment it is as good (README table: 1.5 %).
    assert!(s["speed_residual"]
        .as_str()
        .unwrap()
        .ends_with("neurobem-quad.speed-residual.json"));
    let p = s["physical_chain"]["metrics"]["rotor_speed_rmse_rel"]
        .as_f64()
        .unwrap();
    assert!(
        p > 0.0 && p < 0.02 && (p - w).abs() > 1e-6,
        "physical {p}, with residual {w}"
    );
    for f in [
        "rotor_speed_scatter.png",
        "rotor_speed_scatter.svg",
        "rotor_speed_time.png",
        "rotor_speed_time.svg",
    ] {
        let len = std::fs::metadata(out.join(f)).map(|m| m.len()).unwrap_or(0);
        assert!(len > 1000, "{f}: {len} bytes");
    }

    // The metric discriminates: the planning vehicle, with its static APC rotor and 45°
    // frame instead of the NeuroBEM fit, is several times worse on the same log
    // (README: 12 % for the APC static model).
    let out2 = tmp.path().join("val_static");
    let o = validate(&log, "missions/vehicles/quad-4s2p.toml", &out2);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let s2 = summary(&out2);
    let w2 = s2["rotor_speed_rmse_rel"].as_f64().unwrap();
    assert!(s2["speed_residual"].is_null() && s2["physical_chain"].is_null());
    assert!(w2 > 4.0 * w && w2 > 0.06, "static {w2} against fitted {w}");
}

pub fn validate_set_writes_table_summary_and_plots_and_lists_unreadable_files(data: &Path) {
    let src = data.join("m100_delivery_energy/flights_csv");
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

/// A vehicle file that is not there, and one whose learned residual is missing, with a
/// good log: refused at load, naming the file and the field.
pub fn a_good_log_with_a_bad_vehicle_exits_2_naming_it(data: &Path) {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("val");
    let o = validate(
        &data.join(SEGMENT),
        "missions/vehicles/no_such_vehicle.toml",
        &out,
    );
    assert_input_error(&o, "no_such_vehicle.toml", &out);
    let table = crate::common::shipped_apc_table("PER3_5x37E-3.dat");
    let vehicle =
        std::fs::read_to_string(crate::common::root().join("missions/vehicles/neurobem-quad.toml"))
            .unwrap()
            .replace(
                "apc_table = \"propellers/PER3_5x37E-3.dat\"",
                &format!("apc_table = {:?}", table.display().to_string()),
            )
            .replace("neurobem-quad.speed-residual.json", "missing-residual.json");
    assert!(
        vehicle.contains("apc_table = \"/"),
        "test edit did not apply"
    );
    let v = tmp.path().join("residual_gone.toml");
    std::fs::write(&v, vehicle).unwrap();
    let o = validate(&data.join(SEGMENT), v.to_str().unwrap(), &out);
    assert_input_error(&o, "validation.speed_residual", &out);
}
