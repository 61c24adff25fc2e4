//! Momentum-theory rotor model: induced velocity, power, bucket, robustness.

#![allow(clippy::needless_range_loop)] // matrix-index loops read like the math

use proptest::prelude::*;
use sortie_dynamics::atmosphere::air_density_kg_m3;
use sortie_dynamics::rotor::{
    fast_ln, glauert_induced_velocity_mps, glauert_induced_velocity_warm_mps, InflowThrust,
    RotorKernel, RotorModel,
};

const RHO: f64 = 1.225;
const D_M: f64 = 5.0 * 0.0254;

/// Nominal 5-inch rotor close to the APC 5x3.7E calibration (see rotor_calibration.rs).
fn nominal() -> RotorModel {
    RotorModel::new(D_M, 0.25, 1.15, 0.009).expect("valid")
}

fn glauert_residual(m: &RotorModel, t: f64, vp: f64, vq: f64, rho: f64) -> f64 {
    let vi = m.induced_velocity_mps(t, vp, vq, rho);
    let vh2 = t / (2.0 * rho * m.disk_area_m2());
    (vi * vq.hypot(vp + vi) - vh2).abs() / vh2
}

#[test]
fn hover_induced_velocity_is_momentum_value() {
    let m = nominal();
    for t in [0.1, 1.84, 5.0, 28.0] {
        let vi = m.induced_velocity_mps(t, 0.0, 0.0, RHO);
        let vh = (t / (2.0 * RHO * m.disk_area_m2())).sqrt();
        assert!((vi / vh - 1.0).abs() < 1e-13, "{vi} vs {vh}");
    }
}

#[test]
fn axial_climb_matches_closed_form() {
    let m = nominal();
    let t = 1.84;
    let vh2 = t / (2.0 * RHO * m.disk_area_m2());
    for vc in [0.5, 3.0, 10.0] {
        let vi = m.induced_velocity_mps(t, vc, 0.0, RHO);
        let closed = -vc / 2.0 + (vc * vc / 4.0 + vh2).sqrt();
        assert!((vi / closed - 1.0).abs() < 1e-12);
    }
}

#[test]
fn glauert_equation_holds_in_forward_flight_climb_and_descent() {
    let m = nominal();
    for t in [0.05, 1.84, 8.0, 25.0] {
        for vp in [-15.0, -8.0, -3.0, -1.0, 0.0, 0.7, 2.0, 6.0] {
            for vq in [0.0, 0.5, 3.0, 10.0, 25.0] {
                let r = glauert_residual(&m, t, vp, vq, RHO);
                assert!(r < 1e-10, "T={t} Vperp={vp} Vpar={vq}: residual {r}");
            }
        }
    }
}

#[test]
fn forward_flight_reduces_induced_velocity() {
    let m = nominal();
    let vh = m.induced_velocity_mps(1.84, 0.0, 0.0, RHO);
    let mut last = vh;
    for v in [2.0, 5.0, 10.0, 20.0] {
        let vi = m.induced_velocity_mps(1.84, 0.0, v, RHO);
        assert!(vi < last);
        last = vi;
    }
    // High-speed limit v_i → T/(2ρAV).
    let v = 40.0;
    let vi = m.induced_velocity_mps(1.84, 0.0, v, RHO);
    assert!((vi / (1.84 / (2.0 * RHO * m.disk_area_m2() * v)) - 1.0).abs() < 2e-3);
}

#[test]
fn power_torque_speed_are_consistent() {
    let m = nominal();
    let op = m.evaluate(1.84, 0.0, 0.0, RHO).expect("valid");
    assert!((op.torque_nm * op.omega_rad_s / op.power_w - 1.0).abs() < 1e-14);
    assert!((op.rpm - op.omega_rad_s * 60.0 / (2.0 * std::f64::consts::PI)).abs() < 1e-9);
    // T = C_T ρ n² D⁴ recovered.
    assert!((m.thrust_from_omega_n(op.omega_rad_s, RHO) / 1.84 - 1.0).abs() < 1e-14);
    // Hover power = κ T v_h + ρA(ΩR)³σC_d0/8.
    let vh = (1.84 / (2.0 * RHO * m.disk_area_m2())).sqrt();
    let tip = op.omega_rad_s * m.radius_m();
    let p = 1.15 * 1.84 * vh + RHO * m.disk_area_m2() * tip.powi(3) * 0.009 / 8.0;
    assert!((op.power_w / p - 1.0).abs() < 1e-14);
    // Thinner air: more rpm, more power for the same thrust.
    let rho_hot_high = air_density_kg_m3(2000.0, 30.0).expect("valid");
    let op2 = m.evaluate(1.84, 0.0, 0.0, rho_hot_high).expect("valid");
    assert!(op2.omega_rad_s > op.omega_rad_s && op2.power_w > op.power_w);
}

#[test]
fn isa_sea_level_density() {
    let rho = air_density_kg_m3(0.0, 15.0).expect("valid");
    assert!((rho / 1.225 - 1.0).abs() < 1e-3);
}

#[test]
fn level_flight_power_bucket() {
    // NeuroBEM quad: 0.752 kg, 4 rotors; body C_dA assumed 0.01 m².
    let m = nominal();
    let p = |v: f64| {
        m.level_flight_power_w(0.752, 0.01, RHO, v, 4)
            .expect("valid")
    };
    let hover = p(0.0);
    let mut best = (0.0, hover);
    for i in 1..=300 {
        let v = 0.1 * i as f64;
        let pv = p(v);
        if pv < best.1 {
            best = (v, pv);
        }
    }
    println!(
        "hover {hover:.1} W, minimum {:.1} W at {:.1} m/s, 30 m/s: {:.1} W",
        best.1,
        best.0,
        p(30.0)
    );
    assert!(p(5.0) < hover && p(7.5) < hover && p(10.0) < hover);
    assert!((4.0..=15.0).contains(&best.0), "bucket at {} m/s", best.0);
    assert!(
        p(30.0) > p(10.0) && p(30.0) > hover,
        "power rises again at high speed"
    );
}

#[test]
fn invalid_inputs_are_errors() {
    let m = nominal();
    assert!(m.evaluate(-1.0, 0.0, 0.0, RHO).is_err());
    assert!(m.evaluate(f64::NAN, 0.0, 0.0, RHO).is_err());
    assert!(m.evaluate(1.0, 0.0, 0.0, 0.0).is_err());
    assert!(m.evaluate(1.0, f64::INFINITY, 0.0, RHO).is_err());
    assert!(RotorModel::new(0.0, 0.25, 1.15, 0.009).is_err());
    assert_eq!(glauert_induced_velocity_mps(0.0, 0.01, RHO, 1.0, 1.0), 0.0);
}

proptest! {
    #[test]
    fn random_operating_points_are_finite_and_positive(
        t in 1e-3f64..40.0,
        vp in -25.0f64..25.0,
        vq in 0.0f64..35.0,
        rho in 0.6f64..1.35,
    ) {
        let m = nominal();
        let op = m.evaluate(t, vp, vq, rho).expect("valid input");
        prop_assert!(op.omega_rad_s.is_finite() && op.omega_rad_s > 0.0);
        prop_assert!(op.power_w.is_finite() && op.power_w > 0.0);
        prop_assert!(op.torque_nm.is_finite() && op.torque_nm > 0.0);
        prop_assert!(op.induced_velocity_mps.is_finite() && op.induced_velocity_mps >= 0.0);
        prop_assert!(glauert_residual(&m, t, vp, vq, rho) < 1e-10);
    }
}

#[test]
fn inflow_thrust_law_closed_form_and_inverse() {
    use sortie_dynamics::rotor::{glauert_induced_velocity_warm_mps, InflowThrust};
    // Axial form: T = ρD⁴(C_T0 n² + k_J (V_⊥/D) n + k_μ V_∥²/(π²D²)) solved by hand.
    let mut m = nominal();
    m.inflow = InflowThrust {
        ct_per_j: -0.27,
        ct_per_mu2: 0.17,
        induced: false,
    };
    let (t, vp, vq) = (2.5, 1.5, 6.0);
    let pi = std::f64::consts::PI;
    let a = 0.25 * RHO * D_M.powi(4);
    let b = -0.27 * RHO * D_M.powi(3) * vp;
    let c = 0.17 * RHO * D_M.powi(2) * vq * vq / (pi * pi) - t;
    let n = (-b + (b * b - 4.0 * a * c).sqrt()) / (2.0 * a);
    let op = m.evaluate(t, vp, vq, RHO).expect("valid");
    assert!((op.omega_rad_s / (2.0 * pi * n) - 1.0).abs() < 1e-12);
    // Induced form: thrust at the speed found is the thrust asked for.
    m.inflow.induced = true;
    for (vp, vq) in [(0.0, 0.0), (2.0, 0.0), (-1.0, 8.0), (0.5, 12.0)] {
        let op = m.evaluate(t, vp, vq, RHO).expect("valid");
        let back = m.thrust_at_omega_n(op.omega_rad_s, vp, vq, RHO);
        assert!((back / t - 1.0).abs() < 1e-6, "{vp} {vq}: {back}");
    }
    // At hover the airspeed terms vanish: the static law.
    let h = m.evaluate(t, 0.0, 0.0, RHO).expect("valid");
    assert!((h.omega_rad_s / m.omega_from_thrust_rad_s(t, RHO) - 1.0).abs() < 1e-14);
    // A warm start gives the same induced velocity.
    let area = m.disk_area_m2();
    for (vp, vq) in [(0.0, 0.0), (3.0, 2.0), (-0.5, 10.0)] {
        let cold = glauert_induced_velocity_mps(t, area, RHO, vp, vq);
        for g in [0.0, 0.3 * cold, cold, 3.0 * cold] {
            let warm = glauert_induced_velocity_warm_mps(t, area, RHO, vp, vq, Some(g));
            assert!(
                (warm / cold - 1.0).abs() < 1e-12,
                "{vp} {vq} {g}: {warm} {cold}"
            );
        }
    }
}

/// `fast_ln` against `f64::ln` over many decades: within 4e-16 absolute or 2 ulp-ish
/// relative (the κ(T) law needs far less).
#[test]
fn fast_ln_matches_std_ln() {
    let mut x = 1e-30_f64;
    while x < 1e30 {
        let r2 = std::f64::consts::SQRT_2;
        for f in [
            1.0,
            1.000_000_1,
            1.2,
            r2 * (1.0 - 1e-9),
            r2,
            r2 * (1.0 + 1e-9),
            1.7,
            1.999_999,
        ] {
            let y = x * f;
            let (a, b) = (fast_ln(y), y.ln());
            assert!(
                (a - b).abs() <= 4e-16_f64.max(4.0 * f64::EPSILON * b.abs()),
                "ln({y}) = {b}, fast {a}"
            );
        }
        x *= 3.7;
    }
    assert!(fast_ln(0.0) == f64::NEG_INFINITY);
    assert!(fast_ln(-1.0).is_nan());
    assert_eq!(fast_ln(1.0), 0.0);
}

/// The precomputed [`RotorKernel`] against [`RotorModel::evaluate`] across the
/// envelope (thrust 0–30 N, climb and descent ±12 m/s, in-plane 0–25 m/s; a κ(T) law
/// with curvature and the inflow-thrust terms): Ω, Q and v_i agree to 1e-12 relative,
/// whatever the starting value of the v_i solve.
#[test]
fn rotor_kernel_matches_evaluate_across_the_envelope() {
    let mut curved = nominal();
    curved.kappa1 = 0.04;
    curved.kappa2 = -0.01;
    curved.kappa_ref_thrust_n = 2.0;
    curved.kappa_log_range = [-2.5, 2.0];
    let mut inflow = curved;
    inflow.inflow = InflowThrust {
        ct_per_j: -0.08,
        ct_per_mu2: 0.05,
        induced: true,
    };
    for m in [nominal(), curved, inflow] {
        let k = RotorKernel::new(&m, 1.1).expect("valid");
        for ti in 0..=30 {
            let t = ti as f64;
            for vp in [-12.0, -6.0, -2.0, -0.3, 0.0, 0.4, 3.0, 12.0] {
                for vq in [0.0, 0.5, 4.0, 12.0, 25.0] {
                    let op = m.evaluate(t, vp, vq, 1.1).expect("valid");
                    for guess in [
                        None,
                        Some(0.0),
                        Some(0.9 * op.induced_velocity_mps),
                        Some(50.0),
                    ] {
                        let (w, q, vi) = k.omega_torque_induced(t, vp, vq, guess);
                        let rel = |a: f64, b: f64| (a - b).abs() / b.abs().max(1e-9);
                        assert!(rel(w, op.omega_rad_s) < 1e-12, "omega {w} vs {op:?}");
                        assert!(rel(q, op.torque_nm) < 1e-12, "torque {q} vs {op:?}");
                        assert!(
                            (vi - op.induced_velocity_mps).abs() < 1e-12 * (1.0 + vi),
                            "v_i {vi} vs {op:?} (T {t}, V_perp {vp}, V_par {vq}, {guess:?})"
                        );
                    }
                }
            }
        }
    }
}

/// The warm-started solve (linear extrapolation of the previous samples, as `check`
/// uses it) satisfies the Glauert equation to 1e-12 along a slowly varying series.
#[test]
fn warm_started_solve_satisfies_glauert_along_a_series() {
    let m = nominal();
    let area = m.disk_area_m2();
    let (mut last, mut before): (Option<f64>, Option<f64>) = (None, None);
    for k in 0..5000 {
        let x = k as f64 * 0.01;
        let t = 2.0 + 1.5 * (0.3 * x).sin();
        let vp = 3.0 * (0.11 * x).cos();
        let vq = 8.0 + 6.0 * (0.07 * x).sin();
        let guess = match (last, before) {
            (Some(a), Some(b)) => Some(2.0 * a - b),
            (a, _) => a,
        };
        let vi = glauert_induced_velocity_warm_mps(t, area, RHO, vp, vq, guess);
        let vh2 = t / (2.0 * RHO * area);
        let res = (vi * vq.hypot(vp + vi) - vh2).abs() / vh2;
        assert!(res < 1e-12, "residual {res} at step {k}");
        before = last;
        last = Some(vi);
    }
}
