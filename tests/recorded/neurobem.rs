//! The six stored NeuroBEM segments (`$SORTIE_DATA_DIR/neurobem_segments/`): the reader,
//! the validation chain through `missions/vehicles/neurobem-quad.toml` on the held-out
//! second halves, and the learned speed residual's 5 % bar.

use std::path::Path;

use approx::assert_relative_eq;
use sortie_logs::neurobem::{segment_file, NeuroBemLog, STORED_SEGMENTS};
use sortie_planner::vehicle::FlightVehicle;
use sortie_validate::rotor_speeds::{
    metrics_rows, metrics_rows_with, validate_log_split_with, ValidationModel,
};

crate::trials!(
    real_segments_load,
    real_lemniscate,
    real_segments_held_out_rotor_speed_error,
    held_out_halves_meet_five_percent_on_every_segment,
);

/// The stored segments and their row counts.
const SEGMENT_ROWS: [(&str, usize); 6] = [
    ("merged_2021-02-18-17-03-20_seg_2_bemnn.csv", 14306),
    ("merged_2021-02-18-17-19-08_seg_2_bemnn.csv", 12724),
    ("merged_2021-02-18-17-26-00_seg_1_bemnn.csv", 10452),
    ("merged_2021-02-23-10-48-03_seg_2_bemnn.csv", 11749),
    ("merged_2021-02-23-11-41-38_seg_3_bemnn.csv", 11431),
    ("merged_2021-02-23-17-27-24_seg_2_bemnn.csv", 9400),
];

/// Held-out (second half) rotor_speed_rmse_rel reached per segment by the vehicle file,
/// fitted on the first halves (release run of `examples/validate_neurobem.rs`), rounded
/// up: a regression bound for the physical chain alone. It meets the 5 % on three
/// of six; with the vehicle file's learned speed residual all six meet it
/// (`tests/speed_residual.rs`; README, "Validation against real flights").
const HELD_OUT_BOUNDS: [(&str, f64); 6] = [
    ("2021-02-18-17-03-20_seg_2", 0.045), // Figure-8_1: 4.0 %
    ("2021-02-18-17-19-08_seg_2", 0.057), // Race track_1: 5.35 %
    ("2021-02-18-17-26-00_seg_1", 0.065), // Race track_2: 6.1 %
    ("2021-02-23-10-48-03_seg_2", 0.020), // Figure-8_2: 1.5 %
    ("2021-02-23-11-41-38_seg_3", 0.040), // Melon_1: 3.35 %
    ("2021-02-23-17-27-24_seg_2", 0.069), // Figure-8_4: 6.6 %
];

/// The vehicle file's model, as `sortie validate` builds it.
fn vehicle_file_model() -> ValidationModel {
    let v =
        FlightVehicle::load(&crate::common::root().join("missions/vehicles/neurobem-quad.toml"))
            .expect("vehicle file");
    ValidationModel::from_vehicle(&v, 1.225).expect("model")
}

pub fn real_segments_load(data: &Path) {
    let dir = data.join("neurobem_segments");
    for (name, rows) in SEGMENT_ROWS {
        let log = NeuroBemLog::read(dir.join(name)).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(log.len(), rows, "{name}");
        assert_relative_eq!(log.dt, 0.0025, max_relative = 1e-6);
        assert_eq!(log.extra_names.len(), 12, "{name}");
        assert!(log.extra_column("pred force z").is_some());
        assert!(log.vbat_v.iter().all(|&v| v > 13.0 && v < 17.0), "{name}");
        // Unit quaternions (as logged, not renormalised: up to 5.5e-3 off).
        let mut worst: f64 = 0.0;
        for q in &log.quat {
            let n = q.iter().map(|x| x * x).sum::<f64>().sqrt();
            worst = worst.max((n - 1.0).abs());
        }
        println!("{name}: max ||q| - 1| = {worst:.2e}");
        assert!(worst < 1e-2, "{name}: max ||q| - 1| = {worst}");
    }
}

pub fn real_lemniscate(data: &Path) {
    let dir = data.join("neurobem_segments");
    let path = dir.join("merged_2021-02-23-10-48-03_seg_2_bemnn.csv");
    let start = std::time::Instant::now();
    let log = NeuroBemLog::read(&path).unwrap_or_else(|e| panic!("{e}"));
    println!("read {} rows in {:?}", log.len(), start.elapsed());
    assert_eq!(log.len(), 11_749);
    assert_relative_eq!(log.dt, 0.0025, max_relative = 1e-6);
    assert_relative_eq!(log.duration_s(), 11_748.0 * 0.0025, max_relative = 1e-6);
    let vmean = log.vbat_v.iter().sum::<f64>() / log.len() as f64;
    assert!((vmean - 16.0).abs() < 0.3, "mean vbat {vmean}");
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for m in &log.mot_rad_s {
        for &w in m {
            lo = lo.min(w);
            hi = hi.max(w);
        }
    }
    assert!(lo > 950.0 && hi < 1300.0, "motor speeds {lo}..{hi} rad/s");
    // Hover-ish specific force: mean body z ≈ g or more.
    let az = log.acc_body.iter().map(|a| a[2]).sum::<f64>() / log.len() as f64;
    assert!(az > 9.0 && az < 12.0, "{az}");
}

pub fn real_segments_held_out_rotor_speed_error(data: &Path) {
    let dir = data.join("neurobem_segments");
    let model = vehicle_file_model();
    // The vehicle file carries the physics: rectangular hubs, airspeed terms of the
    // thrust law, aerodynamic moment, yaw ratio.
    let [x, y] = model.rotor_xy_m();
    assert!(y > 1.5 * x, "rectangular frame expected: {x} {y}");
    assert!(model.rotor.inflow.ct_per_j < 0.0 && model.inflow == model.rotor.inflow);
    assert!(!model.aero_moment.is_none());
    for (seg, bound) in HELD_OUT_BOUNDS {
        let log = NeuroBemLog::read(dir.join(format!("merged_{seg}_bemnn.csv"))).expect("log");
        let half = log.len() / 2;
        // Held-out half only; every row (the chain is cheap, reading dominates).
        let m = metrics_rows(&log, &model, half..log.len()).expect("validate");
        println!(
            "{seg}: held-out rotor_speed_rmse_rel {:.4} (bound {bound}), thrust_rmse_rel {:.4}, rows {}",
            m.rotor_speed_rmse_rel, m.thrust_rmse_rel, m.rows
        );
        assert!(m.rotor_speed_rmse_rel <= bound, "{seg}: {m:?}");
        assert!(m.thrust_rmse_rel < 0.10, "{seg}: {m:?}");
        assert!(m.rotor_speed_rmse_rel.is_finite() && m.mean_measured_rad_s > 1000.0);
    }
}

pub fn held_out_halves_meet_five_percent_on_every_segment(data: &Path) {
    let v =
        FlightVehicle::load(&crate::common::root().join("missions/vehicles/neurobem-quad.toml"))
            .expect("vehicle file");
    let r = v
        .speed_residual
        .as_deref()
        .expect("the vehicle file names its residual");
    let model = ValidationModel::from_vehicle(&v, 1.225).expect("model");
    let mut gains = Vec::new();
    for (seg, name) in STORED_SEGMENTS {
        let log =
            NeuroBemLog::read(segment_file(&data.join("neurobem_segments"), seg)).expect("log");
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
