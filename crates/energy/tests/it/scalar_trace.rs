//! The planner's fast entry points give what the general ones give:
//! `RotorInputs::from_rows` and `RotorInputs::from_rows_checked` (rows tested by the
//! caller with `RowCheck` while it wrote them) accept and refuse exactly what
//! `RotorInputs::new` does, and a run recorded with `ScalarTrace` plus
//! `Trace::fill_branches` (its `Trace::branch_columns`) is bit for bit the `Trace` of the
//! same run, also when the rows wrap around in a repeated run.

use crate::common;

use common::*;
use sortie_energy::*;

/// Varying speeds and torques: 4 rotors, `steps` steps, no two rows alike.
fn varying(steps: usize) -> (Vec<f64>, Vec<f64>) {
    let mut omega = Vec::with_capacity(4 * steps);
    let mut torque = Vec::with_capacity(4 * steps);
    for k in 0..steps {
        for i in 0..4 {
            let x = (k as f64 * 0.013 + i as f64 * 0.7).sin();
            omega.push(900.0 + 150.0 * x);
            torque.push(0.045 + 0.01 * x * x);
        }
    }
    (omega, torque)
}

/// The check of `w` and `q` made in two disjoint halves, combined (as the planner's
/// tasks do).
fn check_of(w: &[f64], q: &[f64]) -> RowCheck {
    let mut a = RowCheck::default();
    let mut b = RowCheck::default();
    let h = w.len() / 2;
    w[..h].iter().chain(&q[..h]).for_each(|&x| a.see(x));
    w[h..].iter().chain(&q[h..]).for_each(|&x| b.see(x));
    b.and(a)
}

#[test]
fn from_rows_and_from_rows_checked_accept_and_refuse_like_new() {
    let (omega, torque) = varying(1000);
    let b = RotorInputs::new(0.01, 4, omega.clone(), torque.clone(), None).unwrap();
    let a = RotorInputs::from_rows(0.01, 4, omega.clone(), torque.clone()).unwrap();
    assert_eq!(a, b);
    let c = check_of(&omega, &torque);
    assert!(c.passed(8000) && !c.passed(7999));
    let a = RotorInputs::from_rows_checked(0.01, 4, omega.clone(), torque.clone(), c).unwrap();
    assert_eq!(a, b);
    // −0.0 is ≥ 0: accepted by both.
    let mut z = omega.clone();
    z[5] = -0.0;
    assert!(RotorInputs::from_rows(0.01, 4, z.clone(), torque.clone()).is_ok());
    assert!(RotorInputs::new(0.01, 4, z, torque.clone(), None).is_ok());
    // Every kind of bad value, in either column and at either end: the same error.
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, -1e-300, -5.0] {
        for j in [0, 1234, 3999] {
            for col in 0..2 {
                let (mut w, mut q) = (omega.clone(), torque.clone());
                if col == 0 {
                    w[j] = bad;
                } else {
                    q[j] = bad;
                }
                let c = check_of(&w, &q);
                assert!(!c.passed(8000), "value {bad} passed");
                let e_rows = RotorInputs::from_rows(0.01, 4, w.clone(), q.clone()).unwrap_err();
                let e_checked =
                    RotorInputs::from_rows_checked(0.01, 4, w.clone(), q.clone(), c).unwrap_err();
                // A check that did not see the values (here: none) does not vouch for
                // them either.
                let e_unseen = RotorInputs::from_rows_checked(
                    0.01,
                    4,
                    w.clone(),
                    q.clone(),
                    RowCheck::default(),
                )
                .unwrap_err();
                let e_new = RotorInputs::new(0.01, 4, w, q, None).unwrap_err();
                for e in [&e_rows, &e_checked, &e_unseen] {
                    assert_eq!(e.to_string(), e_new.to_string(), "value {bad} at {j}");
                }
                assert!(
                    e_rows.to_string().contains(&format!("step {}", j / 4)),
                    "{e_rows}"
                );
            }
        }
    }
    // Shapes and time steps.
    for (dt, w, q) in [
        (0.0, vec![1.0; 4], vec![0.0; 4]),
        (f64::NAN, vec![1.0; 4], vec![0.0; 4]),
        (0.01, vec![], vec![]),
        (0.01, vec![1.0; 6], vec![0.0; 6]),
        (0.01, vec![1.0; 8], vec![0.0; 4]),
    ] {
        let c = check_of(&w, &q);
        let e_rows = RotorInputs::from_rows(dt, 4, w.clone(), q.clone()).unwrap_err();
        let e_checked = RotorInputs::from_rows_checked(dt, 4, w.clone(), q.clone(), c).unwrap_err();
        let e_new = RotorInputs::new(dt, 4, w, q, None).unwrap_err();
        assert_eq!(e_rows.to_string(), e_new.to_string());
        assert_eq!(e_checked.to_string(), e_new.to_string());
    }
}

#[test]
fn scalar_trace_with_filled_branches_is_the_full_trace() {
    let pt = powertrain(table_i_ocv());
    let (omega, torque) = varying(5000);
    let inputs = RotorInputs::new(0.01, 4, omega, torque, None).unwrap();
    for repeat in [false, true] {
        let opts = RunOptions {
            repeat,
            max_time_s: repeat.then_some(120.0),
            ..RunOptions::for_vehicle(&pt, BatteryModel::Thevenin)
        };
        let mut full = Trace::default();
        let s_full = run(&pt, &inputs, &opts, &mut full).unwrap();
        let mut scalar = Trace::with_capacity(0, 16);
        let s_scalar = run(&pt, &inputs, &opts, &mut ScalarTrace(&mut scalar)).unwrap();
        assert!(scalar.duty.is_empty() && scalar.i_eps.is_empty());
        scalar.fill_branches(&pt, &inputs);
        assert_eq!(s_full, s_scalar);
        // Rows wrap around when repeating (12 000 steps over 5000 rows).
        assert_eq!(full.len(), if repeat { 12_000 } else { 5000 });
        // PartialEq on f64 columns: bit-identical values (none is NaN).
        assert_eq!(full, scalar);
        // And the duty is V_MAC/V_B of eq. (12), computed here independently.
        let k = full.len() - 1;
        let row = full.input_row[k];
        let q = inputs.torque(row)[2];
        let w = inputs.omega(row)[2];
        let i_mac = pt.motor.current_a(q);
        let v_mac = i_mac * pt.motor.rm_ohm + w / pt.motor.kv_rad_s_per_v;
        let d = v_mac / full.v_b[k];
        assert!(
            (scalar.duty[2][k] - d).abs() < 1e-12 * d,
            "{} {d}",
            scalar.duty[2][k]
        );
    }
}
