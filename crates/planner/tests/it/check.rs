//! The feasibility pipeline against closed forms and independent computations.
//!
//! Vehicles come from `missions/vehicles/`; the rotor model is calibrated from the APC
//! table shipped beside them (`missions/vehicles/propellers/`), so no data folder is needed.

use std::path::{Path, PathBuf};

use approx::assert_relative_eq;
use sortie_dynamics::flatness::GRAVITY_M_S2;
use sortie_planner::check::{evaluate, evaluate_with, CheckOptions};
use sortie_planner::mission::Mission;
use sortie_planner::vehicle::FlightVehicle;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn vehicle_path(name: &str) -> PathBuf {
    repo().join("missions/vehicles").join(name)
}

/// Loads the shipped vehicle (its APC table is shipped beside it).
fn vehicle(name: &str) -> FlightVehicle {
    FlightVehicle::load(&vehicle_path(name)).unwrap_or_else(|e| panic!("{e}"))
}

/// A mission written to a temp dir, pointing at the shipped vehicle by absolute path.
fn mission(dir: &Path, body: &str) -> Mission {
    let p = dir.join("m.toml");
    let v = vehicle_path("quad-4s2p.toml");
    std::fs::write(
        &p,
        format!("vehicle = {:?}\n{body}", v.display().to_string()),
    )
    .unwrap();
    Mission::load(&p).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn hover_thrust_rotor_speed_and_flight_time() {
    let v = vehicle("quad-4s2p.toml");
    let dir = tempfile::tempdir().unwrap();
    let m = mission(
        dir.path(),
        "waypoints = [[0.0, 0.0, 5.0]]\nhover_s = 120.0\n",
    );
    let r = evaluate(&m, &v).unwrap();
    assert!(r.feasible);
    let mg = 0.752 * GRAVITY_M_S2;
    let op = v.rotor.evaluate(mg / 4.0, 0.0, 0.0, 1.225).unwrap();
    for k in [0, r.samples.len() / 2, r.samples.len() - 1] {
        let t = r.samples.rotor_thrust_n[k];
        assert_relative_eq!(t.iter().sum::<f64>(), mg, max_relative = 1e-12);
        assert_relative_eq!(r.samples.thrust_n[k], mg, max_relative = 1e-12);
        for (i, ti) in t.iter().enumerate() {
            assert_relative_eq!(*ti, mg / 4.0, max_relative = 1e-12);
            // Rotor inputs equal RotorModel::evaluate(mg/4, 0, 0, ρ) (check uses the
            // precomputed RotorKernel: the same equations, to round-off).
            assert_relative_eq!(
                r.samples.omega_rad_s[k][i],
                op.omega_rad_s,
                max_relative = 1e-13
            );
            assert_relative_eq!(
                r.samples.torque_nm[k][i],
                op.torque_nm,
                max_relative = 1e-12
            );
        }
        assert_eq!(r.samples.tilt_deg[k], 0.0);
    }
    // The rotor speed is the static C_T law: Ω = 2π √(T / (C_T ρ D⁴)).
    let d: f64 = 5.0 * 0.0254;
    let omega = 2.0
        * std::f64::consts::PI
        * (mg / 4.0 / (v.rotor.thrust_coefficient * 1.225 * d.powi(4))).sqrt();
    assert_relative_eq!(op.omega_rad_s, omega, max_relative = 1e-12);
    // Charge: constant rotor inputs → the battery current varies only through V_B, so
    // the charge lies between t·I_min and t·I_max of the trace, and the flight time to
    // empty is about C_n / I (independent estimate from the mean current).
    let s = &r.summary;
    let i_min = r.trace.i_b.iter().copied().fold(f64::INFINITY, f64::min);
    let t = s.flight_time_s;
    assert!(s.charge_ah * 3600.0 >= t * i_min * (1.0 - 1e-9));
    assert!(s.charge_ah * 3600.0 <= t * s.i_b_max_a * (1.0 + 1e-9));
    // Hover current from the motor/ESC equations by hand at V_B,0 (eq. 10–14).
    let pt = &v.vehicle.powertrain;
    let vb0 = r.trace.v_b[0];
    let i_mac = pt.motor.kf_a_per_nm * op.torque_nm + pt.motor.i0_a;
    let v_mac = op.omega_rad_s / pt.motor.kv_rad_s_per_v + i_mac * pt.motor.rm_ohm;
    let duty = v_mac / vb0;
    let i_mdc = pt.esc.phase_factor * duty * i_mac;
    let p_loss = duty * pt.esc.r_on_ohm * i_mdc * i_mdc + i_mdc * vb0 * pt.esc.half_tsw_f;
    let i_b0 = 4.0 * (i_mdc + p_loss / vb0) + pt.i_aux_a;
    assert_relative_eq!(r.trace.i_b[0], i_b0, max_relative = 1e-9);
    assert!((9.0..12.0).contains(&i_b0), "hover current {i_b0} A");
    // Endurance of the same hover: close to C_n / mean current (4 Ah at ≈ 10.5 A ≈ 23 min
    // to empty; with the 20 % reserve ≈ 0.8 of it).
    let e = evaluate_with(
        &m,
        &v,
        &CheckOptions {
            endurance: true,
            resume: None,
        },
    )
    .unwrap();
    let end = e.endurance.unwrap();
    let expected = 0.8 * 4.0 * 3600.0 / e.summary.i_b_mean_a;
    assert!(
        (end.flight_time_s / expected - 1.0).abs() < 0.02,
        "{} s vs {expected} s",
        end.flight_time_s
    );
    assert!(end.laps_completed >= 8, "{end:?}");
}

#[test]
fn a_mission_longer_than_the_pack_is_infeasible() {
    let v = vehicle("quad-4s2p.toml");
    let dir = tempfile::tempdir().unwrap();
    // 40 min hover: twice what a 4000 mAh pack gives at ≈ 10 A.
    let m = mission(
        dir.path(),
        "waypoints = [[0.0, 0.0, 5.0]]\nhover_s = 2400.0\n",
    );
    let r = evaluate(&m, &v).unwrap();
    assert!(!r.feasible);
    let names: Vec<&str> = r.violations().iter().map(|x| x.constraint).collect();
    assert!(names.contains(&"soc_reserve"), "{names:?}");
    assert!(names.contains(&"battery_voltage"), "{names:?}");
    for x in r.violations() {
        assert!(x.by > 0.0 && x.by.is_finite(), "{x:?}");
    }
}

#[test]
fn tight_turns_at_speed_with_a_low_tilt_limit_flag_tilt() {
    let v = vehicle("quad-4s2p.toml");
    let dir = tempfile::tempdir().unwrap();
    let body = "waypoints = [[0.0, 0.0, 10.0], [20.0, 0.0, 10.0], [30.0, 10.0, 10.0], [20.0, 20.0, 10.0], [0.0, 20.0, 10.0]]\n\
                cruise_speed_mps = 10.0\n[constraints]\nmax_tilt_deg = 10.0\n";
    let r = evaluate(&mission(dir.path(), body), &v).unwrap();
    assert!(!r.feasible);
    let tilt = r
        .violations()
        .into_iter()
        .find(|x| x.constraint == "tilt")
        .expect("tilt violated");
    // Worst tilt is at least atan(a/g) at the sampled acceleration there.
    let k = r.samples.t_s.iter().position(|&t| t == tilt.t_s).unwrap();
    let a = r.samples.accel_mps2[k];
    assert!(tilt.value >= (a / GRAVITY_M_S2).atan().to_degrees() - 1e-6);
    assert!(tilt.value > 10.0 && tilt.by > 0.0);
}

#[test]
fn tilt_is_bounded_by_the_acceleration_without_drag() {
    let v = vehicle("quad-4s2p.toml");
    // No drag: tan θ = a/g with a = |a| of the trajectory at every sample.
    let mut v = v;
    v.airframe.drag = sortie_dynamics::flatness::DragModel::None;
    let dir = tempfile::tempdir().unwrap();
    let body = "waypoints = [[0.0, 0.0, 10.0], [50.0, 0.0, 10.0], [50.0, 30.0, 12.0]]\n";
    let r = evaluate(&mission(dir.path(), body), &v).unwrap();
    for k in (0..r.samples.len()).step_by(97) {
        let a = r.samples.accel_mps2[k];
        // Horizontal acceleration only approximately (the climb leg has a_z): bound.
        assert!(r.samples.tilt_deg[k] <= (a / (GRAVITY_M_S2 - a)).atan().to_degrees() + 1e-9);
    }
}

#[test]
fn endurance_on_a_short_lap_counts_laps() {
    let v = vehicle("quad-4s2p.toml");
    let dir = tempfile::tempdir().unwrap();
    let body = "waypoints = [[0.0, 0.0, 10.0], [30.0, 0.0, 10.0], [30.0, 30.0, 10.0], [0.0, 30.0, 10.0], [0.0, 0.0, 10.0]]\n";
    let m = mission(dir.path(), body);
    let r = evaluate_with(
        &m,
        &v,
        &CheckOptions {
            endurance: true,
            resume: None,
        },
    )
    .unwrap();
    let e = r.endurance.unwrap();
    assert!(e.laps_completed > 1, "{e:?}");
    assert!(r.feasible);
    assert_relative_eq!(e.laps, e.flight_time_s / e.lap_time_s, max_relative = 1e-9);
    // Ends by the reserve (soc_floor = the mission's reserve) or the cut-off.
    assert!(
        ["soc_floor", "voltage_cutoff"].contains(&e.end_reason),
        "{e:?}"
    );
}

#[test]
fn evaluation_is_deterministic() {
    let v = vehicle("quad-4s2p.toml");
    let m = Mission::load(&repo().join("missions/figure8.toml")).unwrap();
    let a = evaluate(&m, &v).unwrap();
    let b = evaluate(&m, &v).unwrap();
    assert_eq!(a.samples, b.samples);
    assert_eq!(a.trace, b.trace);
    assert_eq!(a.constraints, b.constraints);
}

#[test]
fn climb_costs_more_power_than_descent() {
    let v = vehicle("quad-4s2p.toml");
    // V_⊥ > 0 in climb (air enters the disk from above): more induced power than hover.
    let dir = tempfile::tempdir().unwrap();
    let m = mission(
        dir.path(),
        "waypoints = [[0.0, 0.0, 0.0], [0.0, 0.0, 60.0]]\ncruise_speed_mps = 3.0\n",
    );
    let r = evaluate(&m, &v).unwrap();
    let k = r
        .samples
        .speed_mps
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))
        .unwrap()
        .0;
    let t = r.samples.rotor_thrust_n[k][0];
    let hover_like = v.rotor.evaluate(t, 0.0, 0.0, 1.225).unwrap();
    assert!(r.samples.torque_nm[k][0] > hover_like.torque_nm);
}

#[test]
fn every_shipped_mission_loads_and_evaluates_without_nan() {
    let v = vehicle("quad-4s2p.toml");
    let dir = repo().join("missions");
    let mut n = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        let is_study = p
            .file_name()
            .is_some_and(|n| n.to_string_lossy().starts_with("fleet-"));
        if p.extension().is_some_and(|x| x == "toml") && !is_study {
            let m = Mission::load(&p).unwrap_or_else(|e| panic!("{e}"));
            // The default quad, or the Matrice 100 of the windy out-and-back.
            let vname = m.vehicle_path.file_name().unwrap().to_string_lossy();
            assert!(
                ["quad-4s2p.toml", "m100.toml"].contains(&vname.as_ref()),
                "{vname}"
            );
            let r = evaluate(&m, &v).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            for c in &r.constraints {
                assert!(c.value.is_finite() && c.limit.is_finite() && c.margin.is_finite());
            }
            assert!(r
                .samples
                .omega_rad_s
                .iter()
                .flatten()
                .all(|x| x.is_finite()));
            n += 1;
        }
    }
    assert!(n >= 5);
}

#[test]
fn vehicle_calibration_error_is_kept_and_small() {
    let v = vehicle("neurobem-quad.toml");
    let c = &v.calibration;
    assert!(c.max_abs_rel_power_err.unwrap() < 0.03);
    assert!(c.n_points >= 20);
    assert_eq!(v.airframe.inertia_kg_m2, [0.0025, 0.0021, 0.0043]);
    assert_eq!(v.airframe.mass_kg, 0.752);
}

/// A long straight leg is flown as one leg: accelerate, cruise, decelerate. The plan's
/// duration is close to the trapezoid's d/v + v/a (minimum snap rounds the corners of
/// the trapezoid, so it takes a little longer, never less), and between the ramps the
/// speed stays near the cruise speed — no stop at the points where the leg is split.
#[test]
fn long_straight_leg_is_flown_at_cruise_speed_without_stops() {
    use sortie_planner::check::Plan;
    let dir = tempfile::tempdir().unwrap();
    for (d, v, a) in [(200.0, 10.0, 4.0), (1000.0, 12.0, 3.0), (200.0, 10.0, 1.0)] {
        let m = mission(
            dir.path(),
            &format!(
                "waypoints = [[0.0, 0.0, 10.0], [{d}, 0.0, 10.0]]\ncruise_speed_mps = {v}\n\
                 accel_mps2 = {a}\n"
            ),
        );
        let plan = Plan::build(&m, a).unwrap();
        let trapezoid = d / v + v / a;
        let t = plan.duration_s();
        assert!(
            t >= trapezoid && t <= 1.25 * trapezoid,
            "{d} m at {v} m/s, a = {a}: planned {t:.2} s, trapezoid {trapezoid:.2} s"
        );
        // Between the ramps (v/a after the start, v/a before the end, plus slack for
        // the rounded trapezoid) the speed stays within 20 % of cruise.
        let ramp = 2.0 * v / a;
        let mut k = 0;
        loop {
            let tk = ramp + 0.05 * k as f64;
            if tk > t - ramp {
                break;
            }
            let s = plan.eval(tk);
            let speed = s.v.iter().map(|c| c * c).sum::<f64>().sqrt();
            assert!(
                speed > 0.8 * v && speed < 1.05 * v,
                "{d} m at {v} m/s: speed {speed:.2} m/s at t = {tk:.2} s"
            );
            k += 1;
        }
    }
}

/// A slow vertical leg, as an autopilot climbs and descends (1.5–2.5 m/s over tens of
/// metres), is flown near its speed too: within 15 % of the trapezoid time (measured
/// 1.10×, 1.08×, 1.12×: 18.27, 29.12, 17.34 s) and, between the ramps, above 75 % of the
/// commanded speed (lowest 0.93, 0.80, 0.86). With 2 s pieces timed at the full
/// acceleration the 40 m climb planned 21.69 s (1.30×: the first piece's overshoot carried
/// along the leg, `check::RAMP_ACCEL_FRACTION`); with pieces of at least 10 m it was four
/// pieces, nearly stopped at 20 m and took 1.8× the trapezoid.
#[test]
fn slow_vertical_legs_are_flown_near_their_speed() {
    use sortie_planner::check::Plan;
    let dir = tempfile::tempdir().unwrap();
    let a = 3.8;
    for (from, to, v) in [(0.0, 40.0, 2.5), (40.0, 0.0, 1.5), (5.0, 35.0, 2.0)] {
        let m = mission(
            dir.path(),
            &format!(
                "waypoints = [[0.0, 0.0, {from}], [0.0, 0.0, {to}]]\ncruise_speed_mps = {v}\n\
                 accel_mps2 = {a}\n"
            ),
        );
        let plan = Plan::build(&m, a).unwrap();
        let d = f64::abs(to - from);
        let trapezoid = d / v + v / a;
        let t = plan.duration_s();
        eprintln!("{from} → {to} m at {v} m/s: planned {t:.2} s, trapezoid {trapezoid:.2} s");
        assert!(
            t >= trapezoid && t <= 1.15 * trapezoid,
            "{from} → {to} m at {v} m/s: planned {t:.2} s, trapezoid {trapezoid:.2} s"
        );
        // Minimum snap ramps over ≈ 3 s at 1.5 m/s (2v/a + 2 s; 2v/a + 1 s was too tight on main).
        let ramp = 2.0 * v / a + 2.0;
        let mut tk = ramp;
        let mut lowest = f64::INFINITY;
        while tk < t - ramp {
            let s = plan.eval(tk);
            let speed = s.v.iter().map(|c| c * c).sum::<f64>().sqrt();
            lowest = lowest.min(speed / v);
            assert!(
                speed > 0.75 * v && speed < 1.05 * v,
                "{from} → {to} m at {v} m/s: speed {speed:.2} m/s at t = {tk:.2} s"
            );
            tk += 0.05;
        }
        eprintln!("  lowest speed between the ramps {lowest:.3} of the command");
    }
}
