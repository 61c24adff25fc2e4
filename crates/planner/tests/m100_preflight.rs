//! Pre-flight prediction and identification for the Matrice 100 delivery flights.
//! Tests needing the data read `SORTIE_DATA_DIR` (default `../shared/data`) and print
//! `SKIP:` when it is missing.

use sortie_planner::data::m100::M100Log;
use sortie_planner::m100::fit::is_training;
use sortie_planner::m100::preflight::{extract_route, mission_from_route, preflight, rdp};
use sortie_planner::m100::set::{evaluate_files, list_logs, percentile, FlightKind};
use sortie_planner::m100::{load_flight_vehicle, M100Model};
use std::path::PathBuf;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn data() -> Option<PathBuf> {
    let d = match std::env::var_os("SORTIE_DATA_DIR") {
        Some(d) if !d.is_empty() => PathBuf::from(d),
        _ => root().join("../shared/data"),
    };
    if d.join("m100_delivery_energy/flights_csv").is_dir() && d.join("apc_propellers").is_dir() {
        Some(d)
    } else {
        println!(
            "SKIP: {} has no m100_delivery_energy (set SORTIE_DATA_DIR)",
            d.display()
        );
        None
    }
}

/// The data set's own per-recording figures (flight_summary.csv), by column name.
fn summary_value(data: &std::path::Path, flight: u32, column: &str) -> f64 {
    let text = std::fs::read_to_string(data.join("m100_delivery_energy/flight_summary.csv"))
        .expect("flight_summary.csv");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let c = header.iter().position(|h| *h == column).expect(column);
    for l in lines {
        let f: Vec<&str> = l.split(',').collect();
        if f[0] == flight.to_string() {
            return f[c].parse().unwrap();
        }
    }
    panic!("flight {flight} not in flight_summary.csv")
}

#[test]
fn rdp_keeps_the_corners_of_a_noisy_triangle() {
    // A triangle (0,0) → (100,0) → (50,80) → (0,0), 1 m points, ±1 m zig-zag noise.
    let corners: [[f64; 2]; 4] = [[0.0, 0.0], [100.0, 0.0], [50.0, 80.0], [0.0, 0.0]];
    let mut p = Vec::new();
    for w in corners.windows(2) {
        let (a, b) = (w[0], w[1]);
        let len: f64 = (b[0] - a[0]).hypot(b[1] - a[1]);
        let n = len.round() as usize;
        for i in 0..n {
            let f = i as f64 / n as f64;
            let noise = if i % 2 == 0 { 1.0 } else { -1.0 };
            p.push([
                a[0] + f * (b[0] - a[0]) + noise,
                a[1] + f * (b[1] - a[1]) - noise,
            ]);
        }
    }
    p.push([0.0, 0.0]);
    let keep = rdp(&p, 5.0);
    assert_eq!(keep.len(), 4, "{keep:?}");
    for (k, c) in keep.iter().zip(&corners) {
        let q = p[*k];
        assert!((q[0] - c[0]).hypot(q[1] - c[1]) < 3.0, "{q:?} vs {c:?}");
    }
}

#[test]
fn route_of_flight_88_matches_the_data_set_design_and_its_own_summary() {
    let Some(data) = data() else { return };
    let vehicle = root().join("missions/vehicles/m100.toml");
    let fv = load_flight_vehicle(&vehicle, &data).unwrap_or_else(|e| panic!("{e}"));
    let model = M100Model::from_flight_vehicle(&fv).unwrap();
    let log = M100Log::read(data.join("m100_delivery_energy/flights_csv/88.csv")).unwrap();
    let r = extract_route(&log, &model).unwrap_or_else(|e| panic!("{e}"));
    // Design values of the data set: 8 m/s, 100 m (flight_summary infers 8 / 100).
    assert_eq!(summary_value(&data, 88, "inferred_speed_cmd_mps"), 8.0);
    assert!(
        (r.cruise_speed_mps - 8.0).abs() < 0.3,
        "{}",
        r.cruise_speed_mps
    );
    // The largest height above the first row (flight_summary's max_rel_alt_m) bounds
    // the cruise height from above, within the GNSS vertical noise.
    let max_rel = summary_value(&data, 88, "max_rel_alt_m");
    assert!(r.cruise_height_m < max_rel + 2.0 && r.cruise_height_m > 0.9 * max_rel);
    // A triangle: two corners, each more than 100 m from the take-off point.
    assert_eq!(r.corners_m.len(), 2, "{:?}", r.corners_m);
    for c in &r.corners_m {
        assert!((c[0] - r.takeoff_m[0]).hypot(c[1] - r.takeoff_m[1]) > 100.0);
    }
    // Measured charge over the motors-on window against the whole recording's raw ∫I dt
    // (flight_summary.csv): they differ by the sensor-offset correction (0.15 A over the
    // ≈ 163 s window, +0.007 Ah) and the ground idle outside the window (≈ 40 s at
    // < 0.4 A, −0.005 Ah at most).
    let whole = summary_value(&data, 88, "charge_ah");
    assert!(
        (r.charge_meas_ah - whole).abs() < 0.01,
        "{} vs {whole}",
        r.charge_meas_ah
    );
    assert!(r.climb_rate_mps > 1.0 && r.climb_rate_mps < 5.0);
    assert!(r.descent_rate_mps > 0.5 && r.descent_rate_mps < 5.0);
    // The mission: take-off, above it, two corners, above landing, landing.
    let m = mission_from_route(&r, &vehicle, model.payload_kg, &log.source).unwrap();
    assert_eq!(m.file.waypoints.len(), 6);
    let (p, check) = preflight(&log, &model, &fv).unwrap_or_else(|e| panic!("{e}"));
    // The plan cannot be faster than its path at the cruise speed limit.
    assert!(p.mission_time_s > check.path_length_m / r.cruise_speed_mps.max(r.climb_rate_mps));
    assert!(p.charge_pred_ah.is_finite() && p.charge_pred_ah > 0.0);
}

/// The fixed subset: the plain-CSV flights of the data set.
#[test]
fn validate_set_on_the_plain_csv_flights_within_the_reached_bounds() {
    let Some(data) = data() else { return };
    let dir = data.join("m100_delivery_energy/flights_csv");
    let paths = list_logs(&dir).unwrap();
    assert_eq!(paths.len(), 21);
    let run = |file: &str| {
        let fv = load_flight_vehicle(&root().join("missions/vehicles").join(file), &data)
            .unwrap_or_else(|e| panic!("{e}"));
        let model = M100Model::from_flight_vehicle(&fv).unwrap();
        evaluate_files(&paths, &model, &fv)
    };
    let sheet = run("m100.toml");
    let fitted = run("m100-fitted.toml");
    // Kinds: 211, 214, 217 are the ground tests, 221 and 224 hover recordings.
    for o in &sheet {
        let expect = match o.number.unwrap() {
            211 | 214 | 217 => FlightKind::Ground,
            221 | 224 => FlightKind::Hover,
            _ => FlightKind::Cruise,
        };
        assert_eq!(o.kind, expect, "flight {}", o.flight);
    }
    let held_out = |o: &&sortie_planner::m100::set::FlightOutcome| {
        o.kind == FlightKind::Cruise && !is_training(o.number.unwrap())
    };
    let stats = |outs: &[sortie_planner::m100::set::FlightOutcome]| {
        let r: Vec<_> = outs
            .iter()
            .filter(held_out)
            .filter_map(|o| o.replay.as_ref().ok())
            .collect();
        let dq: Vec<f64> = r.iter().map(|r| r.charge_error_rel.abs()).collect();
        let vr: Vec<f64> = r.iter().map(|r| r.voltage_rmse_rel).collect();
        let pq: Vec<f64> = outs
            .iter()
            .filter(held_out)
            .filter_map(|o| o.preflight.as_ref().ok())
            .map(|p| p.charge_error_rel.abs())
            .collect();
        (
            dq.len(),
            percentile(&dq, 0.5).unwrap(),
            percentile(&vr, 0.5).unwrap(),
            percentile(&pq, 0.5).unwrap(),
        )
    };
    let (n, dq_sheet, v_sheet, pf_sheet) = stats(&sheet);
    let (_, dq_fit, v_fit, pf_fit) = stats(&fitted);
    println!(
        "{n} held-out cruise flights: datasheet |dQ| {:.1} %, V {:.1} %, pre-flight {:.1} %; fitted |dQ| {:.1} %, V {:.1} %, pre-flight {:.1} %",
        100.0 * dq_sheet,
        100.0 * v_sheet,
        100.0 * pf_sheet,
        100.0 * dq_fit,
        100.0 * v_fit,
        100.0 * pf_fit
    );
    assert!(n >= 10);
    // Datasheet-only: the model under-predicts every flight by 35–50 % (the 10 %
    // bar is NOT met; README and m100 docs say why). Bound: what the whole set reaches.
    assert!(dq_sheet > 0.30 && dq_sheet < 0.45, "{dq_sheet}");
    for o in sheet.iter().filter(|o| o.kind == FlightKind::Cruise) {
        if let Ok(r) = &o.replay {
            assert!(
                r.charge_error_rel < 0.0,
                "flight {}: under-predicted",
                o.flight
            );
        }
    }
    // Fitted on the mod-3 training flights (none of these held-out ones): the whole
    // set's held-out median is 7.9 % (the 5 % bar is NOT met: the per-flight payload,
    // 0–500 g, is unknown). On this subset: ≤ 10 %, and better than datasheet by 4×.
    assert!(dq_fit < 0.10 && dq_fit < 0.25 * dq_sheet, "{dq_fit}");
    // Voltage RMSE ≤ 2.5 % of the pack voltage (the 2 % bar is met only at the median
    // of the training flights; the held-out median over the whole set is 2.1 %).
    assert!(v_fit < 0.025 && v_fit < 0.5 * v_sheet, "{v_fit}");
    // Pre-flight: finite for every cruise flight with a take-off.
    for o in fitted.iter().filter(|o| o.kind == FlightKind::Cruise) {
        if o.number != Some(60) {
            let p = o.preflight.as_ref().unwrap_or_else(|e| panic!("{e}"));
            assert!(p.charge_error_rel.is_finite());
        }
    }
}
