//! `sortie calibrate` on the six stored NeuroBEM segments: started from the seed paper's
//! Table I pack (not the shipped file's fitted values), it recovers the pack of
//! docs/validation.md#neurobem-pack-voltage study (a) within its standard errors, every
//! held-out second half but the fastest segment's meets the 1.5 %, the written
//! file loads and flies a shipped mission on the identified capacity, no
//! `[calibration]` table is written; `--train 1,3,5` fits on three whole segments and
//! holds out the other three, each within 1.5 % (study b); mixed Matrice 100 and NeuroBEM logs are refused.

use std::path::{Path, PathBuf};

use sortie_planner::vehicle::FlightVehicle;

use crate::common::{assert_input_error, read_json, root, sortie, stderr};

crate::trials!(
    calibrate_recovers_the_documented_pack_from_table_i,
    calibrate_on_three_segments_holds_out_the_other_three,
    calibrate_refuses_mixed_formats_naming_the_files,
);

/// Study (a) of docs/validation.md: (key, value, standard error), pack level.
const STUDY_A: [(&str, f64, f64); 4] = [
    ("r0_ohm", 0.0193, 0.0007),
    ("rs_ohm", 0.0059, 0.0009),
    ("cs_f", 139.0, 55.0),
    ("capacity_mah", 1705.0, 141.0),
];

/// The shipped NeuroBEM vehicle with Table I's pack (4000 mAh, 0.020 Ω, 0.010 Ω,
/// 2500 F) and absolute paths, written into `dir`.
fn table_i_vehicle(dir: &Path) -> PathBuf {
    let vehicles = root().join("missions/vehicles");
    let text = std::fs::read_to_string(vehicles.join("neurobem-quad.toml")).unwrap();
    let mut out = String::new();
    for line in text.lines() {
        let key = line.split('=').next().unwrap_or("").trim();
        let replaced = match key {
            "capacity_mah" => "capacity_mah = 4000.0".to_string(),
            "r0_ohm" => "r0_ohm = 0.020".to_string(),
            "rs_ohm" => "rs_ohm = 0.010".to_string(),
            "cs_f" => "cs_f = 2500.0".to_string(),
            "apc_table" | "speed_residual" => {
                let rel = line.split('"').nth(1).unwrap();
                format!("{key} = {:?}", vehicles.join(rel).display().to_string())
            }
            _ => line.to_string(),
        };
        out.push_str(&replaced);
        out.push('\n');
    }
    let p = dir.join("table-i.toml");
    std::fs::write(&p, out).unwrap();
    p
}

/// `check` of the shipped five-minute hover with `vehicle`: (charge [Ah], end SoC).
fn hover(vehicle: &Path, dir: &Path, name: &str) -> (f64, f64) {
    let text = std::fs::read_to_string(root().join("missions/hover-5min.toml"))
        .unwrap()
        .replace(
            "vehicle = \"vehicles/quad-4s2p.toml\"",
            &format!("vehicle = {:?}", vehicle.display().to_string()),
        );
    let m = dir.join(format!("hover-{name}.toml"));
    std::fs::write(&m, text).unwrap();
    let out = dir.join(format!("hover-{name}"));
    let o = sortie(&["check", m.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let s = read_json(&out.join("summary.json"));
    let q = s["charge_ah"].as_f64().unwrap();
    let soc = s["soc_end"].as_f64().unwrap();
    (q, soc)
}

/// `sortie calibrate` on the six NeuroBEM segments from Table I's pack (written into
/// `dir`) into `dir/out_name`, with `extra` flags: its output, results folder and the
/// given vehicle file.
fn calibrate_from_table_i(
    data: &Path,
    dir: &Path,
    out_name: &str,
    extra: &[&str],
) -> (std::process::Output, PathBuf, PathBuf) {
    let given = table_i_vehicle(dir);
    let out = dir.join(out_name);
    let segments = data.join("neurobem_segments");
    let mut args = vec![
        "calibrate",
        segments.to_str().unwrap(),
        "--vehicle",
        given.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    (sortie(&args), out, given)
}

pub fn calibrate_recovers_the_documented_pack_from_table_i(data: &Path) {
    let tmp = tempfile::tempdir().unwrap();
    let (o, out, given) = calibrate_from_table_i(data, tmp.path(), "cal", &[]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(0), "{err}");
    assert!(err.contains("no [calibration] table"), "{err}");
    // The catalogue beside the logs is not a log.
    assert!(
        err.contains("flights_catalog_mrs-BEM.csv: not a log"),
        "{err}"
    );

    let path = out.join("vehicle.toml");
    let fv = FlightVehicle::load(&path).unwrap_or_else(|e| panic!("{e}"));
    assert!(fv.vehicle.calibration.is_none(), "no [calibration] table");
    let b = &fv.vehicle.file.battery;
    let loaded = [b.r0_ohm, b.rs_ohm, b.cs_f, b.capacity_mah];
    let text = std::fs::read_to_string(&path).unwrap();
    for ((key, doc, se), got) in STUDY_A.iter().zip(loaded) {
        assert!(
            (got - doc).abs() <= *se,
            "{key}: {got} against {doc} ± {se}"
        );
        let line = text
            .lines()
            .find(|l| l.starts_with(&format!("{key} =")))
            .unwrap();
        assert!(
            line.contains("# CALIBRATED:")
                && line.contains(" ± ")
                && line.contains("6 NeuroBEM logs")
                && line.contains("2021-02-23-17-27-24_seg_2"),
            "{line}"
        );
    }
    // RL, CL keep the given file's.
    assert_eq!((b.rl_ohm, b.cl_f), (0.010, 7400.0));

    let s = read_json(&out.join("summary.json"));
    assert!(s["held_out"].as_str().unwrap().contains("second halves"));
    assert!(s["calibration_table"]
        .as_str()
        .unwrap()
        .contains("no battery current"));
    let per_log = s["per_log"].as_array().unwrap();
    assert_eq!(per_log.len(), 6);
    for l in per_log {
        let name = l["log"].as_str().unwrap();
        let h = l["heldout_voltage_rmse_rel"].as_f64().unwrap();
        let t = l["train_voltage_rmse_rel"].as_f64().unwrap();
        assert!(t > 0.0 && t < 0.015, "{name}: train {t}");
        // Held out = the second half: rows start where training rows end.
        assert_eq!(l["heldout_rows"][0], l["train_rows"][1], "{name}");
        // Every segment meets the bar (documented: the fastest, Figure-8_4, 1.42 %).
        assert!(h <= 0.015, "{name}: held-out {h}");
        // The identified pack beats Table I's on every held-out half but Race track_2
        // (documented: 0.74 % → 0.94 %).
        let given = l["given_pack_heldout_voltage_rmse_rel"].as_f64().unwrap();
        if name != "2021-02-18-17-26-00_seg_1" {
            assert!(h < given, "{name}: {h} against Table I's {given}");
        }
    }

    // A shipped mission flies on it, and its end SoC is the identified capacity's:
    // SoC_end = SoC_0 − Q / C_n (SoC_0 = 1), against Table I's 4000 mAh.
    for (vehicle, cap_ah, name) in [
        (&path, b.capacity_mah / 1000.0, "cal"),
        (&given, 4.0, "table-i"),
    ] {
        let (q, soc) = hover(vehicle, tmp.path(), name);
        assert!(q > 0.5 && q < 1.5, "{name}: {q} Ah");
        assert!(
            (soc - (1.0 - q / cap_ah)).abs() < 0.005,
            "{name}: {soc}, {q}"
        );
    }
}

pub fn calibrate_refuses_mixed_formats_naming_the_files(data: &Path) {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("cal");
    let m100 = data.join("m100_delivery_energy/flights_csv/88.csv");
    let nb = data.join("neurobem_segments/merged_2021-02-18-17-03-20_seg_2_bemnn.csv");
    let o = sortie(&[
        "calibrate",
        nb.to_str().unwrap(),
        m100.to_str().unwrap(),
        "--vehicle",
        "missions/vehicles/neurobem-quad.toml",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_input_error(&o, "mixed log formats", &out);
    let err = stderr(&o);
    assert!(
        err.contains(m100.to_str().unwrap()) && err.contains(nb.to_str().unwrap()),
        "{err}"
    );
    // A file that is neither format is named with its line.
    let catalogue = data.join("neurobem_segments/flights_catalog_mrs-BEM.csv");
    let o = sortie(&[
        "calibrate",
        catalogue.to_str().unwrap(),
        "--vehicle",
        "missions/vehicles/neurobem-quad.toml",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_input_error(
        &o,
        &format!("{}:1: unrecognised log header", catalogue.display()),
        &out,
    );
}

/// Study (b) of docs/validation.md through the command: trained on Figure-8_1, Race
/// track_2 and Melon_1 (positions 1, 3, 5 of the folder's sorted logs), held out the
/// other three whole, started from Table I's pack. Measured: Race track_1 0.32 %,
/// Figure-8_2 0.10 %, Figure-8_4 1.07 % — the 1.5 % on every held-out segment —
/// and the optimum study (b) reaches from the shipped (study a) pack, ±40 rows of
/// smoothing (at ±30 the fit from Table I stops in a worse basin, 0.0505 V against
/// 0.0384 V: each half-width is fitted from the given pack).
pub fn calibrate_on_three_segments_holds_out_the_other_three(data: &Path) {
    let tmp = tempfile::tempdir().unwrap();
    let (o, out, _) = calibrate_from_table_i(data, tmp.path(), "cal-b", &["--train", "1,3,5"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let s = read_json(&out.join("summary.json"));
    let held = s["held_out"].as_str().unwrap();
    assert!(held.contains("--train 1,3,5"), "{held}");
    let train = [
        "2021-02-18-17-03-20_seg_2",
        "2021-02-18-17-26-00_seg_1",
        "2021-02-23-11-41-38_seg_3",
    ];
    for l in s["per_log"].as_array().unwrap() {
        let name = l["log"].as_str().unwrap();
        let h = l["heldout_voltage_rmse_rel"].as_f64();
        if train.contains(&name) {
            assert!(h.is_none(), "{name} trained, yet held out: {l}");
            continue;
        }
        let h = h.unwrap_or_else(|| panic!("{name}: no held-out figure"));
        eprintln!("(b) held out {name}: {:.2} %", 100.0 * h);
        assert!(h <= 0.015, "{name}: held-out {h}");
    }
    // The optimum study (b) reaches from the shipped pack (examples/neurobem_pack_voltage:
    // ±40 rows, R₀ 0.01490 Ω, R_S 0.00807 Ω, C_S 49.79 F, 1844.7 mAh), here from Table I's.
    assert_eq!(
        s["fit"]["measurement_smoothing_rows"], 40,
        "{:#}",
        s["fit"]["train_rmse_by_smoothing"]
    );
    let fv = FlightVehicle::load(&out.join("vehicle.toml")).unwrap_or_else(|e| panic!("{e}"));
    let b = &fv.vehicle.file.battery;
    for (key, got, want) in [
        ("r0_ohm", b.r0_ohm, 0.014897),
        ("rs_ohm", b.rs_ohm, 0.0080704),
        ("cs_f", b.cs_f, 49.786),
        ("capacity_mah", b.capacity_mah, 1844.7),
    ] {
        assert!(
            (got / want - 1.0).abs() < 0.01,
            "{key}: {got} against {want}"
        );
    }
    let text = std::fs::read_to_string(out.join("vehicle.toml")).unwrap();
    assert!(text.contains("fitted on 3 whole NeuroBEM logs"), "{text}");
    assert!(text.contains("--train 1,3,5"));
    // A split with nothing held out is refused, naming the count.
    let (o, _, _) = calibrate_from_table_i(data, tmp.path(), "none", &["--train", "1-6"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("selects 6 of the 6"), "{}", stderr(&o));
}
