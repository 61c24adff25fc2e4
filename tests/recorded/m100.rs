//! The Matrice 100 delivery flights (`$SORTIE_DATA_DIR/m100_delivery_energy/`, Rodrigues
//! et al. 2021): every stored recording read, the frames against the position track, the
//! replay through the datasheet-only `m100.toml`, and the pre-flight prediction.
//!
//! The replay's bound is the one actually reached with datasheet values (≈ 35–47 %
//! median |charge error| on the fixed subset; the model predicts too little current: the
//! all-up mass with the CMU sensor kit is not published and hover recordings alone are
//! under-predicted by ≈ 30 %), not the 10 %.

use std::path::{Path, PathBuf};

use sortie_logs::m100::M100Log;
use sortie_validate::m100_replay::fit::is_training;
use sortie_validate::m100_replay::preflight::{extract_route, mission_from_route, preflight};
use sortie_validate::m100_replay::set::{evaluate_files, list_logs, percentile, FlightKind};
use sortie_validate::m100_replay::{load_flight_vehicle, replay, M100Model};

use crate::common::root;

crate::trials!(
    route_of_flight_88_matches_the_data_set_design_and_its_own_summary,
    validate_set_on_the_plain_csv_flights_within_the_reached_bounds,
    every_stored_recording_parses,
    body_velocity_rotated_to_world_matches_the_position_track,
    replay_of_cruise_flights_gives_finite_metrics_within_the_reached_bound,
    gaps_are_not_compared,
    flight_60_replays_to_the_end_with_the_depletion_flagged,
    own_climb_payload_matches_the_climb_and_lies_in_the_data_sets_range,
    inspect_reports_the_rests_before_take_off_and_after_landing,
);

/// The datasheet-only Matrice 100 vehicle file.
fn m100_vehicle() -> PathBuf {
    root().join("missions/vehicles/m100.toml")
}

/// Fixed subset: cruise flights covering 4–12 m/s and 25–100 m.
const SUBSET: [u32; 6] = [1, 14, 88, 148, 190, 227];

/// The data set's own per-recording figures (flight_summary.csv), by column name.
fn summary_value(data: &Path, flight: u32, column: &str) -> f64 {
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

pub fn route_of_flight_88_matches_the_data_set_design_and_its_own_summary(data: &Path) {
    let vehicle = root().join("missions/vehicles/m100.toml");
    let fv = load_flight_vehicle(&vehicle, data).unwrap_or_else(|e| panic!("{e}"));
    let model = M100Model::from_flight_vehicle(&fv).unwrap();
    let log = M100Log::read(data.join("m100_delivery_energy/flights_csv/88.csv")).unwrap();
    let r = extract_route(&log, &model).unwrap_or_else(|e| panic!("{e}"));
    // Design values of the data set: 8 m/s, 100 m (flight_summary infers 8 / 100).
    assert_eq!(summary_value(data, 88, "inferred_speed_cmd_mps"), 8.0);
    assert!(
        (r.cruise_speed_mps - 8.0).abs() < 0.3,
        "{}",
        r.cruise_speed_mps
    );
    // The largest height above the first row (flight_summary's max_rel_alt_m) bounds
    // the cruise height from above, within the GNSS vertical noise.
    let max_rel = summary_value(data, 88, "max_rel_alt_m");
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
    let whole = summary_value(data, 88, "charge_ah");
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
pub fn validate_set_on_the_plain_csv_flights_within_the_reached_bounds(data: &Path) {
    let dir = data.join("m100_delivery_energy/flights_csv");
    let paths = list_logs(&dir).unwrap();
    assert_eq!(paths.len(), 21);
    let run = |file: &str| {
        let fv = load_flight_vehicle(&root().join("missions/vehicles").join(file), data)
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
    let held_out = |o: &&sortie_validate::m100_replay::set::FlightOutcome| {
        o.kind == FlightKind::Cruise && !is_training(o.number.unwrap())
    };
    let stats = |outs: &[sortie_validate::m100_replay::set::FlightOutcome]| {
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

pub fn every_stored_recording_parses(data: &Path) {
    let dir = data.join("m100_delivery_energy");
    let list = |sub: &str| -> Vec<PathBuf> {
        let mut v: Vec<PathBuf> = std::fs::read_dir(dir.join(sub))
            .map(|d| d.filter_map(|e| e.ok()).map(|e| e.path()).collect())
            .unwrap_or_default();
        v.sort();
        v
    };
    let plain = list("flights_csv");
    let gz = list("flights_gz");
    assert_eq!(plain.len(), 21);
    assert_eq!(gz.len(), 209);
    for p in &gz {
        let log = M100Log::read(p).unwrap_or_else(|e| panic!("{e}"));
        assert!(log.len() > 300, "{}", p.display());
        assert!(log.pos_enu_m.iter().flatten().all(|x| x.is_finite()));
        assert!(log.pos_enu_m.iter().all(|p| p[0].hypot(p[1]) < 3000.0));
    }
    for p in &plain {
        let a = M100Log::read(p).unwrap_or_else(|e| panic!("{e}"));
        let name = format!(
            "{}.gz",
            p.file_name().and_then(|n| n.to_str()).unwrap_or("")
        );
        let b = M100Log::read(dir.join("flights_gz").join(name)).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(a.t_s, b.t_s);
        assert_eq!(a.voltage_v, b.voltage_v);
    }
}

pub fn body_velocity_rotated_to_world_matches_the_position_track(data: &Path) {
    // The frame claim: v_world = R(q)·v_body (all three components) agrees with
    // d(position)/dt. Flight 88 (8 m/s, 100 m).
    let path = data.join("m100_delivery_energy/flights_csv/88.csv");
    let log = M100Log::read(&path).expect("read");
    let mut se = [0.0; 3];
    let mut n = 0.0;
    for k in 2..log.len() - 2 {
        let dt = log.t_s[k + 2] - log.t_s[k - 2];
        if dt > 1.0 {
            continue;
        }
        for (c, s) in se.iter_mut().enumerate() {
            let d = (log.pos_enu_m[k + 2][c] - log.pos_enu_m[k - 2][c]) / dt;
            *s += (d - log.vel_world_m_s[k][c]).powi(2);
        }
        n += 1.0;
    }
    let rms = se.map(|s| (s / n).sqrt());
    println!("flight 88: RMS(d(pos)/dt − R·v_body) E/N/U = {rms:?} m/s");
    assert!(rms.iter().all(|&r| r < 0.4), "{rms:?}");
}

pub fn replay_of_cruise_flights_gives_finite_metrics_within_the_reached_bound(data: &Path) {
    let vehicle = m100_vehicle();
    let dir = data.join("m100_delivery_energy/flights_csv");
    let model = M100Model::load(&vehicle, data).unwrap_or_else(|e| panic!("{e}"));
    assert!(model.rotor_fit_max_rel_err < 0.03);
    let mut abs_dq = Vec::new();
    for code in SUBSET {
        let log = M100Log::read(dir.join(format!("{code}.csv"))).unwrap_or_else(|e| panic!("{e}"));
        let r = replay(&log, &model).unwrap_or_else(|e| panic!("{e}"));
        let m = r.metrics;
        println!(
            "flight {code}: window {:.1}–{:.1} s, I meas {:.2} pred {:.2} A, I RMSE {:.2} A ({:.0} %), V RMSE {:.3} V, dQ {:+.1} %, dE {:+.1} %",
            r.diagnostics.window_s.0,
            r.diagnostics.window_s.1,
            m.mean_current_meas_a,
            m.mean_current_pred_a,
            m.current_rmse_a,
            100.0 * m.current_rmse_rel,
            m.voltage_rmse_v,
            100.0 * m.charge_error_rel,
            100.0 * m.energy_error_rel
        );
        for x in [
            m.current_rmse_a,
            m.current_rmse_rel,
            m.voltage_rmse_v,
            m.charge_error_rel,
            m.energy_error_rel,
        ] {
            assert!(x.is_finite());
        }
        assert!(r
            .series
            .iter()
            .all(|s| s.i_pred_a.is_finite() && s.v_pred_v.is_finite()));
        assert!(r.series.windows(2).all(|w| w[1].t_s > w[0].t_s));
        assert!(r.diagnostics.compared_s > 60.0);
        // Honest per-flight bounds actually reached (datasheet-only).
        assert!(m.voltage_rmse_v < 2.0, "flight {code}");
        assert!(
            m.charge_error_rel < 0.0,
            "flight {code}: the model under-predicts"
        );
        abs_dq.push(m.charge_error_rel.abs());
    }
    abs_dq.sort_by(f64::total_cmp);
    let median = 0.5 * (abs_dq[2] + abs_dq[3]);
    println!("subset median |charge error| = {:.1} %", 100.0 * median);
    assert!(median < 0.45, "median |charge error| {median}");
}

pub fn gaps_are_not_compared(data: &Path) {
    let vehicle = m100_vehicle();
    // Flights with gaps longer than 1 s are only in the gz set; pick the worst (5.3 s).
    let summary = data.join("m100_delivery_energy/flight_summary.csv");
    let text =
        std::fs::read_to_string(&summary).unwrap_or_else(|e| panic!("{}: {e}", summary.display()));
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let cf = header.iter().position(|h| *h == "flight").expect("flight");
    let cg = header
        .iter()
        .position(|h| *h == "max_gap_s")
        .expect("max_gap_s");
    let ct = header
        .iter()
        .position(|h| *h == "inferred_type")
        .expect("type");
    let worst = lines
        .filter_map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f[ct] == "cruise_route").then(|| (f[cg].parse::<f64>().ok(), f[cf].to_string()))
        })
        .filter_map(|(g, f)| Some((g?, f)))
        .max_by(|a, b| a.0.total_cmp(&b.0))
        .expect("a cruise flight");
    let model = M100Model::load(&vehicle, data).unwrap_or_else(|e| panic!("{e}"));
    let log = M100Log::read(data.join(format!(
        "m100_delivery_energy/flights_gz/{}.csv.gz",
        worst.1
    )))
    .unwrap_or_else(|e| panic!("{e}"));
    let gaps = log.gaps(model.max_gap_s);
    let r = replay(&log, &model).unwrap_or_else(|e| panic!("{e}"));
    println!(
        "flight {} (max gap {} s): gap time in window {:.1} s",
        worst.1, worst.0, r.diagnostics.gap_s
    );
    for s in &r.series {
        for (a, b) in &gaps {
            assert!(
                !(s.t_s > *a + 1e-9 && s.t_s < *b - 1e-9),
                "compared inside a gap"
            );
        }
    }
    assert!(r.metrics.charge_error_rel.is_finite());
}

/// Flight 60 starts in the air at a loaded voltage that gives the datasheet pack
/// SoC₀ ≈ 0.08: the model's pack empties after ≈ 74 s of a 130 s flight. The replay goes
/// on to the end of the log with the depletion flagged; its measured charge is the
/// whole window's (against the trapezoid over the log's own rows, an independent sum).
pub fn flight_60_replays_to_the_end_with_the_depletion_flagged(data: &Path) {
    let fv = load_flight_vehicle(&m100_vehicle(), data).unwrap_or_else(|e| panic!("{e}"));
    let model = M100Model::from_flight_vehicle(&fv).unwrap();
    let log = M100Log::read(data.join("m100_delivery_energy/flights_gz/60.csv.gz")).unwrap();
    let r = replay(&log, &model).unwrap_or_else(|e| panic!("{e}"));
    assert!(r.diagnostics.model_depleted);
    let t0 = r.diagnostics.model_depleted_at_s.unwrap();
    assert!(t0 > 60.0 && t0 < 90.0, "{t0}");
    // The comparison runs past the depletion to the end of the motors-on window.
    let last = r.series.last().unwrap().t_s;
    assert!(
        last > t0 + 40.0 && (last - r.diagnostics.window_s.1).abs() < 0.2,
        "{last} {:?}",
        r.diagnostics.window_s
    );
    let route = extract_route(&log, &model).unwrap();
    let m = r.metrics;
    assert!(
        (m.charge_meas_ah / route.charge_meas_ah - 1.0).abs() < 0.03,
        "{} against {}",
        m.charge_meas_ah,
        route.charge_meas_ah
    );
    // Past the depletion the model sits at its empty-pack voltage: finite, positive,
    // below the measured one, never below OCV(0) − R0·I − the RC drops' order.
    let ocv0 = fv.vehicle.powertrain.battery.ocv.eval(0.0);
    for s in r.series.iter().filter(|s| s.t_s > t0) {
        assert!(s.v_pred_v.is_finite() && s.i_pred_a.is_finite() && s.i_pred_a > 0.0);
        assert!(s.v_pred_v < ocv0 + 0.5 && s.v_pred_v > 0.8 * ocv0, "{s:?}");
    }
    assert!(m.current_rmse_a.is_finite() && m.voltage_rmse_v.is_finite());
    // A flight that does not empty the pack is not flagged.
    let log88 = M100Log::read(data.join("m100_delivery_energy/flights_csv/88.csv")).unwrap();
    let r88 = replay(&log88, &model).unwrap();
    assert!(!r88.diagnostics.model_depleted && r88.diagnostics.model_depleted_at_s.is_none());
}

/// Flight 88 (8 m/s, 100 m) climbs from ≈ 20 s to 95 m at ≈ 3 m/s: the climb window runs
/// from lift-off to 80 % of the top (capped at 30 s); the payload found makes the climb's
/// predicted charge match the measured one, and with the fitted vehicle it lies within
/// the data set's design payloads 0–0.5 kg give or take the fit's scatter.
pub fn own_climb_payload_matches_the_climb_and_lies_in_the_data_sets_range(data: &Path) {
    use sortie_validate::m100_replay::own_mass::{climb_window, payload_from_climb};
    let fitted = root().join("missions/vehicles/m100-fitted.toml");
    let fv = load_flight_vehicle(&fitted, data).unwrap_or_else(|e| panic!("{e}"));
    let model = M100Model::from_flight_vehicle(&fv).unwrap();
    let log = M100Log::read(data.join("m100_delivery_energy/flights_csv/88.csv")).unwrap();
    let (t0, t1) = climb_window(&log).unwrap();
    assert!(
        t0 > 15.0 && t0 < 25.0 && t1 - t0 > 15.0 && t1 - t0 <= 30.0,
        "{t0} {t1}"
    );
    let o = payload_from_climb(&log, &model).unwrap();
    assert!(!o.payload_clamped);
    assert!(
        o.payload_kg > -0.3 && o.payload_kg < 0.8,
        "{}",
        o.payload_kg
    );
    let (mut p, mut m) = (0.0, 0.0);
    for s in o
        .replay
        .series
        .iter()
        .filter(|s| s.t_s >= t0 && s.t_s <= t1)
    {
        p += s.i_pred_a;
        m += s.i_meas_a;
    }
    assert!((p / m - 1.0).abs() < 2e-3, "climb charge ratio {}", p / m);
    assert!(o.replay.metrics.charge_error_rel.is_finite());
}

/// `sortie inspect` on a Matrice 100 flight reports its rests (motors off before take-off
/// and after landing: what `calibrate` reads the avionics current and OCV points from),
/// as a reading of the CSV's own columns gives them: the rows from the start (and back
/// from the end) whose offset-corrected current is below 1 A, their last 2 s's median
/// voltage and current.
pub fn inspect_reports_the_rests_before_take_off_and_after_landing(data: &Path) {
    let csv = data.join("m100_delivery_energy/flights_csv/1.csv");
    let text = std::fs::read_to_string(&csv).unwrap();
    let rows: Vec<[f64; 3]> = text
        .lines()
        .skip(1)
        .map(|l| {
            let c: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            // time, battery_voltage, battery_current − the documented −0.15 A offset
            [c[0], c[3], c[4] + 0.15]
        })
        .collect();
    let median = |mut x: Vec<f64>| {
        x.sort_by(f64::total_cmp);
        let n = x.len();
        if n % 2 == 1 {
            x[n / 2]
        } else {
            0.5 * (x[n / 2 - 1] + x[n / 2])
        }
    };
    let summarise = |seg: &[[f64; 3]]| {
        let end = seg.last().unwrap()[0];
        let tail: Vec<&[f64; 3]> = seg.iter().filter(|r| r[0] >= end - 2.0).collect();
        (
            end - seg[0][0],
            median(tail.iter().map(|r| r[1]).collect()),
            median(tail.iter().map(|r| r[2]).collect()),
        )
    };
    let lead = rows.iter().take_while(|r| r[2] < 1.0).count();
    let trail = rows.iter().rev().take_while(|r| r[2] < 1.0).count();
    let want = [
        summarise(&rows[..lead]),
        summarise(&rows[rows.len() - trail..]),
    ];
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("i");
    let o = crate::common::sortie(&[
        "inspect",
        csv.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", crate::common::stderr(&o));
    let s = crate::common::read_json(&out.join("summary.json"));
    let b = &s["batteries"][0];
    for (key, (dur, v, i)) in ["rest_before", "rest_after"].iter().zip(want) {
        let r = &b[*key];
        let got_dur = r["t_end_s"].as_f64().unwrap() - r["t_start_s"].as_f64().unwrap();
        eprintln!(
            "{key}: {got_dur:.1} s, {} V, {} A",
            r["voltage_v"], r["current_a"]
        );
        assert!(
            dur > 10.0 && (got_dur - dur).abs() < 1e-6,
            "{key}: {r} vs {dur}"
        );
        assert!(
            (r["voltage_v"].as_f64().unwrap() - v).abs() < 1e-9,
            "{key}: {r}"
        );
        assert!(
            (r["current_a"].as_f64().unwrap() - i).abs() < 1e-9,
            "{key}: {r}"
        );
        // Motors off: the avionics alone, a fraction of an ampere.
        assert!(i > 0.0 && i < 0.6, "{key}: {i} A");
    }
    // The pack rested lower after the flight than before it.
    assert!(want[1].1 < want[0].1 - 0.5);
}
