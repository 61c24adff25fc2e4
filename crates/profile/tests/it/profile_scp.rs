//! Minimum-charge SCP on a synthetic current model with a known max-range speed.

use sortie_profile::{
    constant_speed_profile, min_charge_scp, straight_line, ChargeEval, ProfileError, ProfileParams,
    ScpOptions, ScpStatus, SpeedProfile,
};

/// Battery current at level speed v: constant + induced (momentum theory, forward
/// flight) + parasitic, A. Not of the SCP's α + βv³ form.
fn current_a(v: f64) -> f64 {
    let vh: f64 = 5.0;
    let vi = ((-v * v + (v.powi(4) + 4.0 * vh.powi(4)).sqrt()) / 2.0).sqrt();
    6.0 + 2.0 * vi + 0.003 * v.powi(3)
}

fn simulate(p: &SpeedProfile) -> Result<ChargeEval, ProfileError> {
    let vbar = p.interval_speeds_mps();
    let dt = p.interval_times_s();
    let charge = vbar
        .iter()
        .zip(&dt)
        .map(|(&v, &t)| current_a(v) * t)
        .sum::<f64>()
        / 3600.0;
    let di: Vec<f64> = vbar
        .iter()
        .map(|&v| {
            let h = 1e-4 * v.max(1e-3);
            let d = (current_a(v + h) - current_a((v - h).max(0.0))) / (v + h - (v - h).max(0.0));
            d / (2.0 * v.max(1e-3))
        })
        .collect();
    Ok(ChargeEval {
        charge_ah: charge,
        feasible: true,
        v_b_min_v: f64::NAN,
        interval_current_a: vbar.iter().map(|&v| current_a(v)).collect(),
        interval_dcurrent_db: di,
        interval_v_b_min_v: vec![],
        violation: 0.0,
    })
}

/// Max-range speed: minimizer of I(v)/v (golden section).
fn max_range_speed() -> f64 {
    let f = |v: f64| current_a(v) / v;
    let (mut a, mut b) = (1.0, 40.0);
    let g = 0.5 * (5f64.sqrt() - 1.0);
    for _ in 0..200 {
        let c = b - g * (b - a);
        let d = a + g * (b - a);
        if f(c) < f(d) {
            b = d;
        } else {
            a = c;
        }
    }
    0.5 * (a + b)
}

#[test]
fn straight_leg_cruises_at_max_range_speed() {
    let v_star = max_range_speed();
    let path = straight_line([0.0; 3], [1.0, 0.0, 0.0], 3000.0, 301).unwrap();
    let params = ProfileParams {
        v_max_mps: Some(30.0),
        a_max_mps2: Some(2.0),
        ..ProfileParams::new(1.0)
    };
    // Convergence is linear (the α + βv³ model's curvature differs from the induced
    // term's): the default rel_tol 1e-4 stops ~1e-5 above the optimum, so tighten it.
    let opts = ScpOptions {
        rel_tol: 1e-6,
        ..ScpOptions::default()
    };
    let t0 = std::time::Instant::now();
    let res = min_charge_scp(&path, &params, &opts, &simulate).unwrap();
    println!(
        "SCP wall time {:.1} ms (debug build)",
        1e3 * t0.elapsed().as_secs_f64()
    );
    for it in &res.log {
        println!(
            "it {:2}: Q = {:.6} Ah (model {:.6}), δ = {:.3}, accepted {}, ratio {:.3}",
            it.iteration, it.charge_ah, it.model_charge_ah, it.trust_radius, it.accepted, it.ratio
        );
    }
    println!("status {:?}, v* = {v_star:.4}", res.status);
    assert!(
        matches!(res.status, ScpStatus::Converged(_)),
        "{:?}",
        res.status
    );
    let v_mid = res.profile.v_mps[150];
    println!("cruise {v_mid:.4} m/s vs max-range {v_star:.4} m/s");
    assert!(
        (v_mid - v_star).abs() / v_star < 0.01,
        "{v_mid} vs {v_star}"
    );
    // At most the best constant cruise speed's charge (sweep).
    let best_const = (20..=300)
        .map(|i| 0.1 * i as f64)
        .filter_map(|v| constant_speed_profile(&path, v, 2.0).ok())
        .map(|p| simulate(&p).map(|e| e.charge_ah).unwrap_or(f64::INFINITY))
        .fold(f64::INFINITY, f64::min);
    println!(
        "SCP {:.6} Ah vs best constant {best_const:.6} Ah",
        res.eval.charge_ah
    );
    assert!(res.eval.charge_ah <= best_const * (1.0 + 1e-6));
    assert!(res.eval.charge_ah < res.initial_charge_ah);
}

#[test]
fn scp_deadline_below_time_optimal_is_infeasible() {
    let path = straight_line([0.0; 3], [1.0, 0.0, 0.0], 100.0, 101).unwrap();
    let params = ProfileParams {
        v_max_mps: Some(10.0),
        a_max_mps2: Some(2.0),
        ..ProfileParams::new(1.0)
    };
    let opts = ScpOptions {
        deadline_s: Some(12.0),
        initial: Some(constant_speed_profile(&path, 3.0, 2.0).unwrap()),
        ..ScpOptions::default()
    };
    let e = min_charge_scp(&path, &params, &opts, &simulate).unwrap_err();
    assert!(e.to_string().contains("deadline"), "{e}");
    // A reachable deadline is met.
    let opts = ScpOptions {
        deadline_s: Some(20.0),
        ..opts
    };
    let res = min_charge_scp(&path, &params, &opts, &simulate).unwrap();
    assert!(
        res.profile.total_time_s <= 20.0 * (1.0 + 1e-4),
        "{}",
        res.profile.total_time_s
    );
}
