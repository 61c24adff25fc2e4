//! Calibration of the rotor model to the APC 5x3.7E static table
//! (`PER3_5x37E-3.dat`, computed by APC at ρ = 1.225 kg/m³), the copy shipped in
//! `missions/vehicles/propellers/`.

use sortie_dynamics::rotor::{RotorModel, StaticPoint};
use std::path::PathBuf;

/// Tiny ad-hoc parser of the V = 0 rows of an APC PER3 table: after each
/// "PROP RPM = N" line, the first row whose tokens are all numeric is V = 0.
/// Columns: V J Pe Ct Cp PWR(Hp) Torque(In-Lbf) Thrust(Lbf) PWR(W) Torque(N-m) Thrust(N) …
fn parse_static(text: &str) -> Vec<StaticPoint> {
    let mut out = Vec::new();
    let mut rpm: Option<f64> = None;
    for line in text.lines() {
        if let Some(rest) = line.split("PROP RPM =").nth(1) {
            rpm = rest.trim().parse().ok();
            continue;
        }
        let Some(r) = rpm else { continue };
        let nums: Option<Vec<f64>> = line.split_whitespace().map(|t| t.parse().ok()).collect();
        if let Some(nums) = nums {
            if nums.len() >= 11 && nums[0] == 0.0 {
                out.push(StaticPoint {
                    rpm: r,
                    thrust_n: nums[10],
                    power_w: nums[8],
                });
                rpm = None;
            }
        }
    }
    out
}

/// The static points of the shipped table, read by the ad-hoc parser above.
fn load() -> Vec<StaticPoint> {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../missions/vehicles/propellers/PER3_5x37E-3.dat");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    parse_static(&text)
}

fn print_report(report: &sortie_dynamics::rotor::CalibrationReport) {
    println!(
        "range {:?} N, {} points: C_T = {:.5}, kappa(T) = {:.4} + {:.5} l + {:.5} l^2 (l = ln(T/{:.3} N)), sigma*Cd0 = {:.6}",
        report.thrust_range_n,
        report.n_points,
        report.thrust_coefficient,
        report.kappa0,
        report.kappa1,
        report.kappa2,
        report.kappa_ref_thrust_n,
        report.sigma_cd0
    );
    println!(
        "  power error: max {:.2} %, RMS {:.2} %; constant-kappa momentum fit: kappa = {:.4}, sigma*Cd0 = {:.5} (physical: {}), max {:.2} %, RMS {:.2} %",
        100.0 * report.max_abs_rel_power_err,
        100.0 * report.rms_rel_power_err,
        report.momentum_only.kappa,
        report.momentum_only.sigma_cd0,
        report.momentum_only.physical,
        100.0 * report.momentum_only.max_abs_rel_err,
        100.0 * report.momentum_only.rms_rel_err
    );
    for e in &report.per_point {
        println!(
            "  {:6.0} rpm {:7.3} N {:8.2} W | model {:6.0} rpm ({:+.2} %) {:8.2} W ({:+.2} %)",
            e.rpm,
            e.thrust_n,
            e.power_w,
            e.model_rpm,
            100.0 * (e.model_rpm / e.rpm - 1.0),
            e.model_power_w,
            100.0 * e.rel_power_err
        );
    }
}

#[test]
fn apc_5x37e_static_power_within_3_percent() {
    let points = load();
    assert_eq!(
        points.len(),
        35,
        "one V = 0 row per rpm block, 1000..35000 rpm"
    );
    let diameter_m = 5.0 * 0.0254;
    // From just below NeuroBEM hover (1.84 N per rotor; the 9000 rpm row is 1.71 N) to
    // the table's maximum (35 000 rpm, 28.2 N).
    let range = [1.5, 30.0];
    let (model, report) = RotorModel::calibrate(&points, diameter_m, 1.225, range).expect("fit");
    print_report(&report);
    assert_eq!(report.n_points, 27);
    assert!(
        report.max_abs_rel_power_err < 0.03,
        "max err {}",
        report.max_abs_rel_power_err
    );
    assert!(report.rms_rel_power_err < 0.02);
    assert!((0.2..0.3).contains(&model.thrust_coefficient));
    // κ stays physical over the whole range.
    for t in [1.5, 1.84, 5.0, 10.0, 20.0, 30.0] {
        let k = model.induced_power_factor(t);
        assert!((1.0..1.5).contains(&k), "kappa({t}) = {k}");
    }
    // Every table point's rpm is reproduced within 3 % by the static C_T.
    for e in &report.per_point {
        assert!((e.model_rpm / e.rpm - 1.0).abs() < 0.03);
    }
    // The calibrated model keeps the bucket (NeuroBEM quad, C_dA 0.01 m² assumed).
    let p = |v: f64| {
        model
            .level_flight_power_w(0.752, 0.01, 1.225, v, 4)
            .expect("valid")
    };
    println!(
        "calibrated level flight: hover {:.1} W, 5 m/s {:.1} W, 10 m/s {:.1} W, 20 m/s {:.1} W, 30 m/s {:.1} W",
        p(0.0),
        p(5.0),
        p(10.0),
        p(20.0),
        p(30.0)
    );
    assert!(p(7.5) < p(0.0) && p(30.0) > p(7.5));
}

#[test]
fn apc_5x37e_hover_to_cruise_range() {
    let points = load();
    // Hover to ≈ 6× hover thrust per rotor, the range NeuroBEM's flights use.
    let (_, report) =
        RotorModel::calibrate(&points, 5.0 * 0.0254, 1.225, [1.5, 12.0]).expect("fit");
    print_report(&report);
    assert!(report.max_abs_rel_power_err < 0.03);
}

#[test]
fn too_few_points_is_an_error() {
    let points = load();
    let r = RotorModel::calibrate(&points, 5.0 * 0.0254, 1.225, [100.0, 200.0]);
    assert!(r.is_err());
}
