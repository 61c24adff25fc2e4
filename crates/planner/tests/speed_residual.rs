//! The learned rotor-speed residual of `missions/vehicles/neurobem-quad.toml`
//! (`[validation] speed_residual`, `validate::residual`).
//!
//! - Its evaluation here against the fitting code's own (scikit-learn's) outputs for the
//!   check rows the file carries: an independent implementation of the same networks.
//! - Issue 4's bar on the real flights: `rotor_speed_rmse_rel` ≤ 5 % on the HELD-OUT
//!   second half of every stored NeuroBEM segment (the residual, like the vehicle file's
//!   coefficients, was fitted on the first halves only). Skipped with a `SKIP:` line
//!   when the data folder is missing.
//! - Refusals at load, naming the file and the field.

use std::path::{Path, PathBuf};

use sortie_planner::data::neurobem::{segment_file, NeuroBemLog, STORED_SEGMENTS};
use sortie_planner::validate::neurobem::{
    metrics_rows, metrics_rows_with, validate_log_split_with, ValidationModel,
};
use sortie_planner::validate::residual::{SpeedResidual, N_INPUTS};
use sortie_planner::vehicle::FlightVehicle;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn residual_file() -> PathBuf {
    root().join("missions/vehicles/neurobem-quad.speed-residual.json")
}

#[test]
fn shipped_residual_matches_the_fitting_codes_outputs() {
    let r = SpeedResidual::load(&residual_file()).expect("residual file");
    assert_eq!(r.members(), 5);
    // 5 × (38·32 + 32 + 32·32 + 32 + 32·4 + 4).
    assert_eq!(
        r.parameters(),
        5 * (N_INPUTS * 32 + 32 + 32 * 32 + 32 + 32 * 4 + 4)
    );
    assert!(r.check_rows().len() >= 8);
    let mut largest = 0.0_f64;
    for (x, want) in r.check_rows() {
        let got = r.modes_rad_s(x);
        for a in 0..4 {
            assert!(
                (got[a] - want[a]).abs() <= 1e-9 * (1.0 + want[a].abs()),
                "mode {a}: {} against scikit-learn's {}",
                got[a],
                want[a]
            );
            largest = largest.max(want[a].abs());
        }
    }
    // The rows are real corrections, not zeros (tens of rad/s on 1 500 rad/s rotors).
    assert!(largest > 5.0, "largest check output {largest} rad/s");
}

fn data_dir() -> Option<PathBuf> {
    let dir = sortie_planner::data::data_dir(&root());
    if dir.join("neurobem_segments").is_dir() && dir.join("apc_propellers").is_dir() {
        Some(dir)
    } else {
        println!("SKIP: SORTIE_DATA_DIR not found ({})", dir.display());
        None
    }
}

#[test]
fn held_out_halves_meet_five_percent_on_every_segment() {
    let Some(dir) = data_dir() else {
        return;
    };
    let v = FlightVehicle::load(&root().join("missions/vehicles/neurobem-quad.toml"))
        .expect("vehicle file");
    let r = v
        .speed_residual
        .as_deref()
        .expect("the vehicle file names its residual");
    let model = ValidationModel::from_vehicle(&v, 1.225).expect("model");
    let mut gains = Vec::new();
    for (seg, name) in STORED_SEGMENTS {
        let log =
            NeuroBemLog::read(segment_file(&dir.join("neurobem_segments"), seg)).expect("log");
        let held = log.len() / 2..log.len();
        let with = metrics_rows_with(&log, &model, Some(r), held.clone()).expect("validate");
        // The file's input range is that of the training rows, computed by the fitting
        // script from the exported features: every training row lies inside it here.
        let train = metrics_rows_with(&log, &model, Some(r), 0..log.len() / 2).expect("train");
        assert_eq!(train.residual_rows_outside_training_range, 0, "{name}");
        // `sortie validate`'s single pass gives the same halves as two separate runs.
        let (whole, first, second) =
            validate_log_split_with(&log, &model, Some(r), log.len() / 2).expect("split");
        assert_eq!((first.rows, second.rows), (train.rows, with.rows));
        for (a, b) in [(first, train), (second, with)] {
            assert!((a.rotor_speed_rmse_rel - b.rotor_speed_rmse_rel).abs() < 1e-12);
            assert_eq!(
                a.residual_rows_outside_training_range,
                b.residual_rows_outside_training_range
            );
        }
        assert_eq!(whole.predicted_rad_s.len(), log.len());
        assert!(
            with.residual_rows_outside_training_range * 10 < with.rows,
            "{name}: {} of {} held-out rows outside the training range",
            with.residual_rows_outside_training_range,
            with.rows
        );
        let without = metrics_rows(&log, &model, held).expect("validate");
        println!(
            "{name}: held-out rotor_speed_rmse_rel {:.4} with the residual, {:.4} without",
            with.rotor_speed_rmse_rel, without.rotor_speed_rmse_rel
        );
        assert!(with.rotor_speed_rmse_rel <= 0.05, "{name}: {with:?}");
        assert!(with.rotor_speed_rmse_rel.is_finite() && with.mean_measured_rad_s > 1000.0);
        gains.push(without.rotor_speed_rmse_rel - with.rotor_speed_rmse_rel);
    }
    // Where the physical chain misses the bar (Race track_1, Race track_2, Figure-8_4:
    // 5.35, 6.13, 6.60 %), the residual takes off more than a percentage point.
    for k in [1, 2, 5] {
        assert!(gains[k] > 0.01, "segment {k}: gain {}", gains[k]);
    }
}

#[test]
fn bad_residual_references_are_refused_naming_the_file_and_field() {
    let Some(_) = data_dir() else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let src = std::fs::read_to_string(root().join("missions/vehicles/neurobem-quad.toml"))
        .unwrap()
        // The APC table by an absolute path, so the copy finds it.
        .replace(
            "apc_table = \"PER3_5x37E-3.dat\"",
            &format!(
                "apc_table = {:?}",
                sortie_planner::data::data_dir(&root())
                    .join("apc_propellers/PER3_5x37E-3.dat")
                    .display()
                    .to_string()
            ),
        );
    let write = |name: &str, text: &str| {
        let p = tmp.path().join(name);
        std::fs::write(&p, text).unwrap();
        p
    };
    // A residual file that is not there.
    let p = write(
        "v1.toml",
        &src.replace("neurobem-quad.speed-residual.json", "gone.json"),
    );
    let e = FlightVehicle::load(&p).unwrap_err().to_string();
    assert!(
        e.contains("v1.toml") && e.contains("validation.speed_residual") && e.contains("gone.json"),
        "{e}"
    );
    // A residual file cut short: the error names it and the line.
    let full = std::fs::read_to_string(residual_file()).unwrap();
    write("cut.json", &full[..full.len() / 2]);
    let p = write(
        "v2.toml",
        &src.replace("neurobem-quad.speed-residual.json", "cut.json"),
    );
    let e = FlightVehicle::load(&p).unwrap_err().to_string();
    assert!(e.contains("cut.json:1:"), "{e}");
    // A residual whose first layer does not take the 38 features.
    let narrow = full.replacen("\"weights\":[[", "\"weights\":[[0.0,", 1);
    write("narrow.json", &narrow);
    let p = write(
        "v3.toml",
        &src.replace("neurobem-quad.speed-residual.json", "narrow.json"),
    );
    let e = FlightVehicle::load(&p).unwrap_err().to_string();
    assert!(
        e.contains("narrow.json")
            && e.contains("members[0].layers[0].weights")
            && e.contains("expected 38"),
        "{e}"
    );
    // An unknown key in [validation].
    let p = write(
        "v4.toml",
        &src.replace("speed_residual =", "speed_residuals ="),
    );
    let e = FlightVehicle::load(&p).unwrap_err().to_string();
    assert!(
        e.contains("v4.toml") && e.contains("speed_residuals"),
        "{e}"
    );
}
