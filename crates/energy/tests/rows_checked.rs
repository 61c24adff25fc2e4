//! The entry points for a caller that tests the rows while it writes them
//! (`RowCheck`, `RotorInputs::from_rows_checked`) accept and refuse exactly what
//! `RotorInputs::new` does, and `Trace::branch_columns_dense` gives the columns of
//! `Trace::branch_columns` bit for bit, against the full `Trace` of the same run.

mod common;

use common::*;
use sortie_energy::*;

/// Varying speeds and torques: 4 rotors, `steps` steps, no two rows alike.
fn varying(steps: usize) -> (Vec<f64>, Vec<f64>) {
    let mut omega = Vec::with_capacity(4 * steps);
    let mut torque = Vec::with_capacity(4 * steps);
    for k in 0..steps {
        for i in 0..4 {
            let x = (k as f64 * 0.017 + i as f64 * 0.9).sin();
            omega.push(880.0 + 160.0 * x);
            torque.push(0.04 + 0.012 * x * x);
        }
    }
    (omega, torque)
}

/// The check of `w` and `q` made in two disjoint halves, combined.
fn check_of(w: &[f64], q: &[f64]) -> RowCheck {
    let mut a = RowCheck::default();
    let mut b = RowCheck::default();
    let h = w.len() / 2;
    w[..h].iter().chain(&q[..h]).for_each(|&x| a.see(x));
    w[h..].iter().chain(&q[h..]).for_each(|&x| b.see(x));
    b.and(a)
}

#[test]
fn from_rows_checked_accepts_and_refuses_like_new() {
    let (omega, torque) = varying(1000);
    let c = check_of(&omega, &torque);
    assert!(c.passed(8000) && !c.passed(7999));
    let a = RotorInputs::from_rows_checked(0.01, 4, omega.clone(), torque.clone(), c).unwrap();
    let b = RotorInputs::new(0.01, 4, omega.clone(), torque.clone(), None).unwrap();
    assert_eq!(a, b);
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
                let e1 =
                    RotorInputs::from_rows_checked(0.01, 4, w.clone(), q.clone(), c).unwrap_err();
                // A check that did not see the values (here: none) does not vouch for
                // them either.
                let e0 = RotorInputs::from_rows_checked(
                    0.01,
                    4,
                    w.clone(),
                    q.clone(),
                    RowCheck::default(),
                )
                .unwrap_err();
                let e2 = RotorInputs::new(0.01, 4, w, q, None).unwrap_err();
                assert_eq!(e1.to_string(), e2.to_string(), "value {bad} at {j}");
                assert_eq!(e0.to_string(), e2.to_string(), "value {bad} at {j}");
                assert!(e1.to_string().contains(&format!("step {}", j / 4)), "{e1}");
            }
        }
    }
    for (dt, w, q) in [
        (0.0, vec![1.0; 4], vec![0.0; 4]),
        (f64::NAN, vec![1.0; 4], vec![0.0; 4]),
        (0.01, vec![], vec![]),
        (0.01, vec![1.0; 6], vec![0.0; 6]),
        (0.01, vec![1.0; 8], vec![0.0; 4]),
    ] {
        let c = check_of(&w, &q);
        let e1 = RotorInputs::from_rows_checked(dt, 4, w.clone(), q.clone(), c).unwrap_err();
        let e2 = RotorInputs::new(dt, 4, w, q, None).unwrap_err();
        assert_eq!(e1.to_string(), e2.to_string());
    }
}

#[test]
fn dense_branch_columns_are_the_full_traces() {
    let pt = powertrain(table_i_ocv());
    let (omega, torque) = varying(3000);
    let inputs = RotorInputs::new(0.01, 4, omega, torque, None).unwrap();
    for repeat in [false, true] {
        let opts = RunOptions {
            repeat,
            max_time_s: repeat.then_some(75.0),
            ..RunOptions::for_vehicle(&pt, BatteryModel::Thevenin)
        };
        let mut full = Trace::default();
        run(&pt, &inputs, &opts, &mut full).unwrap();
        let mut scalar = Trace::with_capacity(0, 16);
        run(&pt, &inputs, &opts, &mut ScalarTrace(&mut scalar)).unwrap();
        // Rows wrap around when repeating (7500 steps over 3000 rows).
        assert_eq!(full.len(), if repeat { 7500 } else { 3000 });
        let (duty, i_eps) = scalar.branch_columns_dense(&pt, &inputs);
        // PartialEq on f64 columns: bit-identical values (none is NaN).
        assert_eq!(duty, full.duty);
        assert_eq!(i_eps, full.i_eps);
        assert_eq!((duty, i_eps), scalar.branch_columns(&pt, &inputs));
    }
}
