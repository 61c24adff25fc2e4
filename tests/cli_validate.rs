//! `sortie validate --log NEUROBEM.csv` end to end through the real binary; outputs only
//! under temp dirs.

mod common;

use std::path::Path;

use common::{assert_input_error, data_dir, sortie, stderr};

const SEGMENT: &str = "neurobem_segments/merged_2021-02-23-10-48-03_seg_2_bemnn.csv";

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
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

#[test]
fn neurobem_segment_writes_metrics_and_plots() {
    let Some(data) = data_dir("cli_validate") else {
        return;
    };
    let log = data.join(SEGMENT);
    if !log.is_file() || !data.join("apc_propellers").is_dir() {
        eprintln!(
            "SKIP: cli_validate: {} or the APC tables missing",
            log.display()
        );
        return;
    }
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

#[test]
fn bad_inputs_exit_2_naming_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("val");
    // A log that does not exist.
    let missing = tmp.path().join("no_such_log.csv");
    let o = validate(&missing, "missions/vehicles/neurobem-quad.toml", &out);
    assert_input_error(&o, "no_such_log.csv", &out);
    // A log whose header is not NeuroBEM's.
    let bad = tmp.path().join("bad_log.csv");
    std::fs::write(&bad, "a,b,c\n1,2,3\n").unwrap();
    let o = validate(&bad, "missions/vehicles/neurobem-quad.toml", &out);
    assert_input_error(&o, "bad_log.csv", &out);
    // A vehicle file that does not exist, with a good log.
    let Some(data) = data_dir("cli_validate refusals") else {
        return;
    };
    let o = validate(
        &data.join(SEGMENT),
        "missions/vehicles/no_such_vehicle.toml",
        &out,
    );
    assert_input_error(&o, "no_such_vehicle.toml", &out);
    // A vehicle whose learned residual file is missing: refused at load, naming the
    // vehicle file and the field.
    let vehicle = std::fs::read_to_string("missions/vehicles/neurobem-quad.toml")
        .unwrap()
        .replace(
            "apc_table = \"PER3_5x37E-3.dat\"",
            &format!(
                "apc_table = {:?}",
                data.join("apc_propellers/PER3_5x37E-3.dat")
                    .display()
                    .to_string()
            ),
        )
        .replace("neurobem-quad.speed-residual.json", "missing-residual.json");
    let v = tmp.path().join("residual_gone.toml");
    std::fs::write(&v, vehicle).unwrap();
    let o = validate(&data.join(SEGMENT), v.to_str().unwrap(), &out);
    assert_input_error(&o, "validation.speed_residual", &out);
}
