//! `check`'s prediction interval: the charge ends are the prediction scaled by the
//! calibration errors' quantiles, the runs at them draw exactly that charge, their end
//! SoC is the Coulomb count of it (SoC = SoC₀ − Q/C, eq. 1), an error of zero gives the
//! check's own run bit for bit, more charge means less SoC and a lower voltage, and the
//! verdict at a confidence fails when the bound breaks the reserve.

use std::path::{Path, PathBuf};

use sortie_planner::check::{evaluate, prediction_interval, PredictionInterval};
use sortie_planner::mission::Mission;
use sortie_planner::vehicle::{empirical_quantile, FlightVehicle};

fn vehicles() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../missions/vehicles")
}

/// quad-4s2p.toml (its APC table by absolute path) with a `[calibration]` of `errors`,
/// and a mission of `body` flown on it, both in `dir`.
fn calibrated(dir: &Path, errors: &[f64], body: &str) -> (Mission, FlightVehicle) {
    let text = std::fs::read_to_string(vehicles().join("quad-4s2p.toml")).unwrap();
    let props = vehicles().join("propellers");
    let text = text.replace(
        "apc_table = \"propellers/",
        &format!("apc_table = \"{}/", props.display()),
    );
    let list: Vec<String> = errors.iter().map(|e| format!("{e}")).collect();
    let v = dir.join("v.toml");
    std::fs::write(
        &v,
        format!(
            "{text}\n[calibration]\nmethod = \"leave-one-flight-out\"\nflights = {}\n\
             source = \"test\"\npreflight_charge_error_rel = [{}]\n",
            errors.len(),
            list.join(", ")
        ),
    )
    .unwrap();
    let m = dir.join("m.toml");
    std::fs::write(&m, format!("vehicle = \"v.toml\"\n{body}")).unwrap();
    let mission = Mission::load(&m).unwrap_or_else(|e| panic!("{e}"));
    let vehicle = FlightVehicle::load(&v).unwrap_or_else(|e| panic!("{e}"));
    (mission, vehicle)
}

const SURVEY: &str = "waypoints = [[0, 0, 0], [0, 0, 20], [300, 0, 20], [300, 100, 20], [0, 100, 20], [0, 0, 20], [0, 0, 0]]\ncruise_speed_mps = 8.0\n";

fn interval(errors: &[f64], body: &str, p: f64) -> (PredictionInterval, f64, f64, f64) {
    let dir = tempfile::tempdir().unwrap();
    let (m, v) = calibrated(dir.path(), errors, body);
    let r = evaluate(&m, &v).unwrap_or_else(|e| panic!("{e}"));
    let i = prediction_interval(&m, &v, &r, p)
        .unwrap()
        .unwrap_or_else(|u| panic!("{}", u.reason));
    let cap_ah = v.vehicle.powertrain.battery.params.capacity_as / 3600.0;
    let soc0 = v.vehicle.powertrain.battery.params.soc_initial;
    assert_eq!(i.predicted_charge_ah, r.summary.charge_ah);
    (i, cap_ah, soc0, r.summary.v_b_min_v)
}

#[test]
fn zero_errors_give_the_checks_own_run_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let (m, v) = calibrated(dir.path(), &[0.0; 6], SURVEY);
    let r = evaluate(&m, &v).unwrap();
    let i = prediction_interval(&m, &v, &r, 0.9).unwrap().unwrap();
    for end in [i.lower, i.upper, i.at_confidence] {
        assert_eq!(end.load_factor, 1.0);
        assert_eq!(end.charge_ah, r.summary.charge_ah);
        // The same rotor rows through the same run: the same bits.
        assert_eq!(end.soc_end.to_bits(), r.summary.soc_end.to_bits());
        assert_eq!(end.v_b_min_v.to_bits(), r.summary.v_b_min_v.to_bits());
        assert!(!end.depleted);
    }
    assert!(i.feasible && r.feasible);
}

#[test]
fn the_ends_are_the_quantiles_and_draw_that_charge() {
    // Twenty errors −0.10, −0.09, …, +0.09.
    let errors: Vec<f64> = (0..20).map(|k| -0.10 + 0.01 * k as f64).collect();
    let (i, cap_ah, soc0, v_min_point) = interval(&errors, SURVEY, 0.8);
    let q = i.predicted_charge_ah;
    let mut sorted = errors.clone();
    sorted.sort_by(f64::total_cmp);
    let (lo, _) = empirical_quantile(&sorted, 0.1).unwrap();
    let (hi, _) = empirical_quantile(&sorted, 0.9).unwrap();
    let (one, _) = empirical_quantile(&sorted, 0.8).unwrap();
    // Hyndman–Fan 6 on 20 values: h = 21 p → p = 0.1: x(2.1), p = 0.9: x(18.9).
    assert!((lo - (-0.089)).abs() < 1e-12, "{lo}");
    assert!((hi - 0.079).abs() < 1e-12, "{hi}");
    assert!((i.lower.target_charge_ah - q * (1.0 + lo)).abs() < 1e-12 * q);
    assert!((i.upper.target_charge_ah - q * (1.0 + hi)).abs() < 1e-12 * q);
    assert!((i.at_confidence.target_charge_ah - q * (1.0 + one)).abs() < 1e-12 * q);
    for end in [i.lower, i.upper, i.at_confidence] {
        // The run drew the target.
        assert!((end.charge_ah - end.target_charge_ah).abs() <= 1e-6 * end.target_charge_ah);
        assert!(!end.below_fixed_loads && end.saturated_steps == 0);
        // The run drew the end's charge: its SoC is the Coulomb count of it (eq. 1).
        let soc_count = soc0 - end.charge_ah / cap_ah;
        assert!(
            (end.soc_end - soc_count).abs() < 1e-5,
            "SoC {} against the Coulomb count {soc_count}",
            end.soc_end
        );
        assert!(!end.depleted);
    }
    // More charge, more current: less SoC and a deeper sag.
    assert!(i.lower.load_factor < 1.0 && i.upper.load_factor > 1.0);
    assert!(i.upper.soc_end < i.lower.soc_end);
    assert!(i.upper.v_b_min_v < v_min_point && v_min_point < i.lower.v_b_min_v);
    assert!(!i.clamped && i.feasible);
    assert_eq!(i.supported_confidence, 0.8);
}

#[test]
fn a_bound_past_the_reserve_fails_the_verdict_at_that_confidence() {
    // A 15-minute hover draws ≈ 2.7 Ah of this 4 Ah pack (SoC end ≈ 0.33, reserve 0.2
    // by default); a vehicle that needs up to +36 % more charge cannot promise the
    // reserve at 90 %.
    let hover = "waypoints = [[0, 0, 2]]\nhover_s = 900.0\n";
    let mild: Vec<f64> = (0..10).map(|k| -0.02 + 0.004 * k as f64).collect();
    let (ok, ..) = interval(&mild, hover, 0.9);
    assert!(ok.feasible && ok.at_confidence.soc_end < 0.4, "{ok:?}");
    let wide: Vec<f64> = (0..10).map(|k| 0.04 * k as f64).collect();
    let (bad, cap_ah, soc0, _) = interval(&wide, hover, 0.9);
    assert!(!bad.reserve_holds && !bad.feasible, "{bad:?}");
    assert!(bad.at_confidence.soc_end < soc0 - ok.at_confidence.charge_ah / cap_ah);
}

#[test]
fn an_uncalibrated_vehicle_has_no_interval() {
    let v = FlightVehicle::load(&vehicles().join("quad-4s2p.toml")).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let m = dir.path().join("m.toml");
    let vp = vehicles().join("quad-4s2p.toml");
    std::fs::write(
        &m,
        format!("vehicle = {:?}\n{SURVEY}", vp.display().to_string()),
    )
    .unwrap();
    let m = Mission::load(&m).unwrap();
    let r = evaluate(&m, &v).unwrap();
    let u = prediction_interval(&m, &v, &r, 0.9).unwrap().unwrap_err();
    assert!(u.reason.contains("[calibration]"), "{}", u.reason);
}

#[test]
fn an_end_below_the_fixed_loads_is_flagged_not_invented() {
    // An 8 A flight controller draws ≈ 0.67 Ah over a 5-minute hover whatever the rotors
    // do; a −95 % error asks for less than that.
    let dir = tempfile::tempdir().unwrap();
    let hover = "waypoints = [[0, 0, 2]]\nhover_s = 300.0\ni_fcs_a = 8.0\n";
    let errors = [-0.95, -0.9, -0.5, 0.0, 0.05, 0.1];
    let (m, v) = calibrated(dir.path(), &errors, hover);
    let r = evaluate(&m, &v).unwrap();
    let i = prediction_interval(&m, &v, &r, 0.5).unwrap().unwrap();
    let fixed_ah = 8.0 * 300.0 / 3600.0;
    assert!(i.lower.target_charge_ah < fixed_ah, "{i:?}");
    assert!(i.lower.below_fixed_loads && i.lower.load_factor == 0.0);
    // The zero-torque run: at least the fixed loads' charge, and its SoC is its count.
    assert!(i.lower.charge_ah >= fixed_ah, "{}", i.lower.charge_ah);
    let cap_ah = v.vehicle.powertrain.battery.params.capacity_as / 3600.0;
    assert!((i.lower.soc_end - (1.0 - i.lower.charge_ah / cap_ah)).abs() < 1e-5);
    assert!(!i.upper.below_fixed_loads);
    assert!((i.upper.charge_ah - i.upper.target_charge_ah).abs() <= 1e-6 * i.upper.charge_ah);
}

#[test]
fn a_point_prediction_that_empties_the_pack_has_no_interval() {
    let dir = tempfile::tempdir().unwrap();
    let (m, v) = calibrated(
        dir.path(),
        &[-0.1, -0.05, 0.0, 0.05, 0.1],
        "waypoints = [[0, 0, 2]]\nhover_s = 3000.0\n",
    );
    let r = evaluate(&m, &v).unwrap();
    assert!(!r.feasible);
    let u = prediction_interval(&m, &v, &r, 0.9).unwrap().unwrap_err();
    assert!(
        u.reason.contains("already empties the pack"),
        "{}",
        u.reason
    );
}

#[test]
fn too_few_errors_say_the_confidence_they_support() {
    // Five errors: definition 6 reaches at most the 5/6 quantile.
    let (i, ..) = interval(&[0.0, 0.01, 0.02, 0.03, 0.04], SURVEY, 0.9);
    assert!(i.clamped);
    assert!((i.supported_confidence - 5.0 / 6.0).abs() < 1e-12);
    let q = i.predicted_charge_ah;
    assert!((i.at_confidence.target_charge_ah - 1.04 * q).abs() < 1e-12 * q);
}
