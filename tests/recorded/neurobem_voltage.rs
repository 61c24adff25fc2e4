//! The six stored NeuroBEM segments' measured battery voltage (`vbat`) against the
//! energy model's terminal voltage (`sortie_validate::pack_voltage`): the pack fitted on
//! the first halves and on three segments, the prediction compared as the smoothed `vbat`
//! shows it (the smoothing identified with the pack), each held out part within the
//! issue's 1.5 % of the pack voltage (docs/validation.md#neurobem-pack-voltage), and
//! `sortie validate`'s voltage keys and plot.

use std::path::Path;

use sortie_logs::neurobem::{segment_file, NeuroBemLog, STORED_SEGMENTS};
use sortie_planner::vehicle::FlightVehicle;
use sortie_validate::pack_voltage::{
    fit_pack_voltage, predict_voltage, PackFit, PackFitOptions, PackLoad,
};
use sortie_validate::rotor_speeds::{Split, ValidationModel};

use crate::common::{read_json, root, sortie, stderr};

crate::trials!(
    the_shaft_torque_carries_the_logged_rotor_acceleration,
    held_out_second_halves_under_the_pack_fitted_on_the_first,
    held_out_segments_under_the_pack_fitted_on_three,
    validate_reports_the_voltage_and_flags_a_wrong_cell_count,
);

/// The bar: held-out voltage RMSE ≤ 1.5 % of the pack voltage.
const BAR: f64 = 0.015;

/// Held-out voltage_rmse_rel of study (a), second halves, as measured (release run of
/// `examples/neurobem_pack_voltage.rs`), rounded up: every segment meets the bar, the
/// fastest (Figure-8_4, peaks of 131 A) by 0.08 points (compared raw, as until
/// 2026-12-24, it read 1.55 %).
const FIRST_HALVES: [(&str, f64); 6] = [
    ("2021-02-18-17-03-20_seg_2", 0.0020), // Figure-8_1: 0.15 %
    ("2021-02-18-17-19-08_seg_2", 0.0030), // Race track_1: 0.26 %
    ("2021-02-18-17-26-00_seg_1", 0.0100), // Race track_2: 0.94 %
    ("2021-02-23-10-48-03_seg_2", 0.0010), // Figure-8_2: 0.05 %
    ("2021-02-23-11-41-38_seg_3", 0.0020), // Melon_1: 0.17 %
    ("2021-02-23-17-27-24_seg_2", 0.0145), // Figure-8_4: 1.42 %
];

/// Study (b): trained on one segment of each flight family (Figure-8_1, Race track_2,
/// Melon_1), the other three held out — the fastest among them, beyond every training
/// current — and the swap. Held-out voltage_rmse_rel as measured, rounded up.
const THREE_SEGMENTS: [Study; 2] = [
    (&[0, 2, 4], [(1, 0.0035), (3, 0.0015), (5, 0.0110)]), // 0.32, 0.10, 1.07 %
    (&[1, 3, 5], [(0, 0.0020), (2, 0.0055), (4, 0.0035)]), // 0.15, 0.49, 0.32 %
];

/// Training segments, and each held-out segment with its bound.
type Study = (&'static [usize], [(usize, f64); 3]);

fn vehicle() -> FlightVehicle {
    FlightVehicle::load(&root().join("missions/vehicles/neurobem-quad.toml")).expect("vehicle")
}

fn logs(data: &Path) -> Vec<NeuroBemLog> {
    let dir = data.join("neurobem_segments");
    STORED_SEGMENTS
        .iter()
        .map(|(id, _)| NeuroBemLog::read(segment_file(&dir, id)).expect("log"))
        .collect()
}

/// The held-out RMSE of log `i` recomputed here from the fitted pack's prediction,
/// averaged over ± the identified smoothing by a loop of this test's own (not the fit's
/// figure), checked against the fit's report.
fn held_out_rmse_rel(fit: &PackFit, log: &NeuroBemLog, fv: &FlightVehicle, i: usize) -> f64 {
    let model = ValidationModel::from_vehicle(fv, 1.225).unwrap();
    let load = PackLoad::from_log(log, &model, fit.current).unwrap();
    let pt = fit.pack.apply(&fv.vehicle.powertrain).unwrap();
    let p = predict_voltage(&pt, &load, &fit.initial).unwrap();
    let h = fit.measurement_smoothing_rows;
    let last = p.v_pred_v.len() - 1;
    let smoothed = |j: usize| {
        let (a, b) = (j.saturating_sub(h), (j + h).min(last));
        p.v_pred_v[a..=b].iter().sum::<f64>() / (b - a + 1) as f64
    };
    let rows = fit.logs[i].heldout_rows.clone();
    let n = rows.len() as f64;
    let (mut sq, mut meas) = (0.0, 0.0);
    for j in rows {
        sq += (smoothed(j) - log.vbat_v[j]).powi(2);
        meas += log.vbat_v[j];
    }
    let rel = (sq / n).sqrt() / (meas / n);
    let reported = fit.logs[i].heldout.unwrap().voltage_rmse_rel;
    assert!((rel - reported).abs() < 1e-9, "{rel} against {reported}");
    rel
}

/// The measured-speed load's shaft torque is the rotor model's aerodynamic torque plus
/// J·dΩ/dt of the logged `dmot`, never below 0; and `dmot` is dΩ/dt of `mot` in rad/s²:
/// per rotor, the least-squares slope of `dmot` on the central difference of `mot` is 1
/// within 1 % (measured: 1.0000000 — the data set's own derivative).
pub fn the_shaft_torque_carries_the_logged_rotor_acceleration(data: &Path) {
    let log = NeuroBemLog::read(segment_file(
        &data.join("neurobem_segments"),
        "2021-02-23-17-27-24_seg_2",
    ))
    .unwrap();
    let fv = vehicle();
    let j = fv.rotor_inertia_kg_m2;
    assert!(j > 1e-6 && j < 1e-5, "{j}");
    let model = ValidationModel::from_vehicle(&fv, 1.225).unwrap();
    let without = ValidationModel {
        rotor_inertia_kg_m2: 0.0,
        ..model
    };
    let current = sortie_validate::pack_voltage::CurrentSource::MeasuredSpeeds;
    let with_j = PackLoad::from_log(&log, &model, current).unwrap();
    let aero = PackLoad::from_log(&log, &without, current).unwrap();
    let mut coasting = 0;
    for k in 0..log.len() {
        for r in 0..4 {
            let q = aero.inputs.torque(k)[r] + j * log.dmot_rad_s2[k][r];
            assert_eq!(with_j.inputs.torque(k)[r], q.max(0.0), "row {k} rotor {r}");
            assert_eq!(with_j.inputs.omega(k)[r], log.mot_rad_s[k][r]);
            coasting += usize::from(q < 0.0);
        }
    }
    println!("{coasting} of {} rotor samples coast", 4 * log.len());
    for r in 0..4 {
        let (mut sxy, mut sxx) = (0.0, 0.0);
        for k in 1..log.len() - 1 {
            let dw =
                (log.mot_rad_s[k + 1][r] - log.mot_rad_s[k - 1][r]) / (log.t[k + 1] - log.t[k - 1]);
            sxy += dw * log.dmot_rad_s2[k][r];
            sxx += dw * dw;
        }
        let slope = sxy / sxx;
        println!("rotor {}: dmot = {slope:.7} × the difference of mot", r + 1);
        assert!((slope - 1.0).abs() < 0.01, "rotor {}: {slope}", r + 1);
    }
}

pub fn held_out_second_halves_under_the_pack_fitted_on_the_first(data: &Path) {
    let logs = logs(data);
    let refs: Vec<&NeuroBemLog> = logs.iter().collect();
    let fv = vehicle();
    let fit = fit_pack_voltage(&refs, &fv, &PackFitOptions::default()).expect("fit");
    assert!(fit.converged, "{} iterations", fit.iterations);
    // The smoothing of the logged vbat, identified with the pack on the training rows:
    // ±60 rows (±150 ms) measured; compared raw, the training RMSE is a third higher
    // (0.068 against 0.051 V).
    let h = fit.measurement_smoothing_rows;
    let rmse_at = |w: usize| {
        fit.train_rmse_by_smoothing
            .iter()
            .find(|(x, _)| *x == w)
            .unwrap()
            .1
    };
    println!("smoothing ±{h} rows: {:?}", fit.train_rmse_by_smoothing);
    assert!((20..=120).contains(&h), "{h}");
    assert!(
        rmse_at(0) > 1.2 * rmse_at(h),
        "{:?}",
        fit.train_rmse_by_smoothing
    );
    // The shipped pack is this fit's (the vehicle file's header): it lands within a
    // tenth of a standard error of the file's values, each determined to ≤ 40 %.
    for p in &fit.parameters {
        if let Some(se) = p.std_error {
            println!("{} = {:.5} ± {:.5} (file {})", p.key, p.value, se, p.start);
            assert!((p.value - p.start).abs() < 0.1 * se, "{p:?}");
            assert!(se < 0.4 * p.value && !p.at_bound, "{p:?}");
        }
    }
    // Physical: R0 and R_S of milliohms, τ_S of about a second, a 1–3 Ah pack.
    assert!(fit.pack.r0_ohm > 0.005 && fit.pack.r0_ohm < 0.05);
    let tau_s = fit.time_constants_s[0];
    assert!(tau_s > 0.2 && tau_s < 5.0, "{tau_s}");
    assert!(fit.pack.capacity_mah > 1000.0 && fit.pack.capacity_mah < 3000.0);
    let mut missed = Vec::new();
    for (i, (seg, bound)) in FIRST_HALVES.iter().enumerate() {
        let l = &fit.logs[i];
        assert!(l.source.to_string_lossy().contains(seg));
        assert_eq!(l.heldout_rows.end, logs[i].len());
        let rel = held_out_rmse_rel(&fit, &logs[i], &fv, i);
        let train = l.train.unwrap().voltage_rmse_rel;
        println!(
            "{seg}: held-out voltage_rmse_rel {:.3} % (train {:.3} %)",
            100.0 * rel,
            100.0 * train
        );
        assert!(rel <= *bound, "{seg}: {rel} above the measured {bound}");
        if rel > BAR {
            missed.push(*seg);
        }
    }
    // Every segment meets the bar.
    assert!(missed.is_empty(), "{missed:?}");
}

pub fn held_out_segments_under_the_pack_fitted_on_three(data: &Path) {
    let logs = logs(data);
    let refs: Vec<&NeuroBemLog> = logs.iter().collect();
    let fv = vehicle();
    for (train, held) in THREE_SEGMENTS {
        let opts = PackFitOptions {
            split: Split::Logs {
                train: train.to_vec(),
            },
            ..PackFitOptions::default()
        };
        let fit = fit_pack_voltage(&refs, &fv, &opts).expect("fit");
        assert!(fit.converged, "{train:?}: {} iterations", fit.iterations);
        for (i, bound) in held {
            let rel = held_out_rmse_rel(&fit, &logs[i], &fv, i);
            let (id, name) = STORED_SEGMENTS[i];
            println!(
                "trained on {train:?}: {id} ({name}) held out {:.3} %",
                100.0 * rel
            );
            assert!(rel <= bound, "{id}: {rel} above the measured {bound}");
            assert!(fit.logs[i].train.is_none() && fit.logs[i].heldout_rows.len() == logs[i].len());
            assert!(rel <= BAR, "{id}: {rel}");
        }
    }
}

pub fn validate_reports_the_voltage_and_flags_a_wrong_cell_count(data: &Path) {
    let log = segment_file(&data.join("neurobem_segments"), "2021-02-23-10-48-03_seg_2");
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("val");
    let run = |vehicle: &str, out: &Path| {
        sortie(&[
            "validate",
            "--log",
            log.to_str().unwrap(),
            "--vehicle",
            vehicle,
            "--out",
            out.to_str().unwrap(),
        ])
    };
    let o = run("missions/vehicles/neurobem-quad.toml", &out);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let s = read_json(&out.join("summary.json"));
    // The rotor keys are still there, the voltage keys beside them.
    assert!(s["metrics"]["rotor_speed_rmse_rel"].as_f64().unwrap() > 0.0);
    let v = s["voltage_rmse_rel"].as_f64().unwrap();
    assert_eq!(s["metrics"]["voltage_rmse_rel"].as_f64(), Some(v));
    let h1 = s["vehicle_first_half"]["voltage_rmse_rel"]
        .as_f64()
        .unwrap();
    let h2 = s["vehicle_second_half"]["voltage_rmse_rel"]
        .as_f64()
        .unwrap();
    // The slow lemniscate under the fitted pack: 0.04 % (0.4 % with Table I's pack).
    assert!(
        v > 0.0 && v < 0.001 && h1 < 0.001 && h2 < 0.001,
        "{v} {h1} {h2}"
    );
    // The same figure as the library's, from the log read independently here, at the
    // smoothing the first-half fit identified (every figure of the summary uses it).
    let fv = vehicle();
    let nb = NeuroBemLog::read(&log).unwrap();
    let model = ValidationModel::from_vehicle(&fv, 1.225).unwrap();
    let load = PackLoad::from_log(&nb, &model, Default::default()).unwrap();
    let h = s["pack_voltage"]["measurement_smoothing_rows"]
        .as_u64()
        .unwrap() as usize;
    assert_eq!(
        s["pack_voltage"]["fitted_on_first_half"]["measurement_smoothing_rows"].as_u64(),
        Some(h as u64)
    );
    let p = predict_voltage(&fv.vehicle.powertrain, &load, &Default::default())
        .unwrap()
        .in_band(h);
    let lib = p.metrics(0..p.len()).unwrap().voltage_rmse_rel;
    assert!((lib - v).abs() < 1e-12, "{lib} {v}");
    let pv = &s["pack_voltage"];
    assert_eq!(pv["current_source"], "measured_speeds");
    assert!(
        pv["chain_speeds"]["metrics"]["voltage_rmse_rel"]
            .as_f64()
            .unwrap()
            < 0.005
    );
    let fitted = pv["fitted_on_first_half"]["logs"][0]["heldout"]["voltage_rmse_rel"]
        .as_f64()
        .unwrap();
    assert!(fitted < BAR, "{fitted}");
    for f in ["pack_voltage_time.png", "pack_voltage_time.svg"] {
        let len = std::fs::metadata(out.join(f)).map(|m| m.len()).unwrap_or(0);
        assert!(len > 1000, "{f}: {len} bytes");
    }

    // The same file with a 6S pack: the measured 16.2 V is 2.7 V per cell — flagged.
    let residual = root().join("missions/vehicles/neurobem-quad.speed-residual.json");
    let text = std::fs::read_to_string(root().join("missions/vehicles/neurobem-quad.toml"))
        .unwrap()
        .replace(
            "apc_table = \"propellers/PER3_5x37E-3.dat\"",
            &format!(
                "apc_table = {:?}",
                crate::common::shipped_apc_table("PER3_5x37E-3.dat")
                    .display()
                    .to_string()
            ),
        )
        .replace(
            "\"neurobem-quad.speed-residual.json\"",
            &format!("{:?}", residual.display().to_string()),
        )
        .replace("cells_series = 4", "cells_series = 6");
    assert!(text.contains("cells_series = 6") && text.contains("apc_table = \"/"));
    let six = tmp.path().join("six-cells.toml");
    std::fs::write(&six, text).unwrap();
    let out6 = tmp.path().join("val6");
    let o = run(six.to_str().unwrap(), &out6);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("per cell"), "{}", stderr(&o));
    let s6 = read_json(&out6.join("summary.json"));
    assert_eq!(s6["mismatch"], true);
}
