//! Quad-X mixer: geometry of the allocation matrix and exact round trips.

#![allow(clippy::needless_range_loop)] // matrix-index loops read like the math

use proptest::prelude::*;
use sortie_dynamics::mixer::{Mixer, QuadXCorner, SpinDirection, NEUROBEM_ORDER, NEUROBEM_SPIN};

const ARM_M: f64 = 0.125;
const C_M: f64 = 0.0115;

#[test]
fn neurobem_allocation_matrix_entries() {
    let m = Mixer::neurobem(ARM_M, C_M).expect("valid");
    let d = ARM_M / 2f64.sqrt();
    // Columns: 1 back-right, 2 front-right, 3 back-left, 4 front-left.
    let expect = [
        [1.0, 1.0, 1.0, 1.0],
        [-d, -d, d, d],         // τx = y_i T_i
        [d, -d, d, -d],         // τy = −x_i T_i
        [C_M, -C_M, -C_M, C_M], // 1, 4 clockwise (+), 2, 3 counter-clockwise (−)
    ];
    for i in 0..4 {
        for j in 0..4 {
            assert!(
                (m.allocation_matrix()[i][j] - expect[i][j]).abs() < 1e-15,
                "M[{i}][{j}]"
            );
        }
    }
    assert_eq!(
        m.rotors()[1].position_m,
        QuadXCorner::FrontRight.position_m(ARM_M)
    );
}

#[test]
fn inverse_is_exact() {
    let m = Mixer::neurobem(ARM_M, C_M).expect("valid");
    let (a, b) = (m.allocation_matrix(), m.inverse_matrix());
    for i in 0..4 {
        for j in 0..4 {
            let s: f64 = (0..4).map(|k| a[i][k] * b[k][j]).sum();
            let e = if i == j { 1.0 } else { 0.0 };
            assert!((s - e).abs() < 1e-12, "(M M⁻¹)[{i}][{j}] = {s}");
        }
    }
}

#[test]
fn pure_yaw_torque_speeds_up_the_reacting_pair() {
    let m = Mixer::neurobem(ARM_M, C_M).expect("valid");
    // Positive τz (CCW yaw) comes from the CW-spinning rotors 1 and 4.
    let t = m.allocate(7.4, [0.0, 0.0, 0.01]);
    assert!(t[0] > t[1] && t[3] > t[2]);
    assert!((t[0] - t[3]).abs() < 1e-12 && (t[1] - t[2]).abs() < 1e-12);
}

#[test]
fn configurable_spins_flip_yaw_row() {
    let spins = NEUROBEM_SPIN.map(|s| match s {
        SpinDirection::Cw => SpinDirection::Ccw,
        SpinDirection::Ccw => SpinDirection::Cw,
    });
    let a = Mixer::neurobem(ARM_M, C_M).expect("valid");
    let b = Mixer::quad_x(ARM_M, NEUROBEM_ORDER, spins, C_M).expect("valid");
    for j in 0..4 {
        assert_eq!(a.allocation_matrix()[3][j], -b.allocation_matrix()[3][j]);
    }
}

proptest! {
    #[test]
    fn round_trip_thrusts(t in proptest::array::uniform4(0.0f64..12.0)) {
        let m = Mixer::neurobem(ARM_M, C_M).expect("valid");
        let (thrust, tau) = m.wrench(&t);
        let back = m.allocate(thrust, tau);
        for i in 0..4 {
            prop_assert!((back[i] - t[i]).abs() < 1e-12, "{:?} vs {:?}", back, t);
        }
    }

    #[test]
    fn round_trip_wrench(
        thrust in 0.0f64..40.0,
        tx in -0.5f64..0.5, ty in -0.5f64..0.5, tz in -0.05f64..0.05,
        arm in 0.05f64..0.5, c in 0.005f64..0.05,
    ) {
        // Some (arm, c) pairs make an allocation matrix that the conditioning check
        // refuses (`Singular`), by design: those are not round-trip cases.
        let m = Mixer::neurobem(arm, c);
        prop_assume!(m.is_ok());
        let m = m.unwrap();
        let t = m.allocate(thrust, [tx, ty, tz]);
        let (t2, tau2) = m.wrench(&t);
        prop_assert!((t2 - thrust).abs() < 1e-12);
        for (a, b) in tau2.iter().zip([tx, ty, tz]) {
            prop_assert!((a - b).abs() < 1e-12);
        }
    }
}
