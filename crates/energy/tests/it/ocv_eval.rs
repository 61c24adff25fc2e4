//! The fast OCV evaluators against independent evaluations written out here: the grid
//! table's rounding lookup and centred cells against plain linear interpolation, the
//! Estrin polynomial against Horner's scheme, and a grid table against the same curve
//! off the grid (PCHIP, whose interpolant on these knots does not depend on the lookup).

use sortie_energy::ocv::Interpolation;
use sortie_energy::*;

use crate::common;

fn table(soc: Vec<f64>, v: Vec<f64>, interpolation: Interpolation) -> Ocv {
    OcvConfig::Table {
        level: Level::Pack,
        soc,
        v,
        interpolation,
        allow_non_monotone: false,
    }
    .build(1, "ocv")
    .unwrap()
}

#[test]
fn grid_table_matches_linear_interpolation_by_hand() {
    // Knots on the grid k/20 with uneven voltage steps.
    let m = 20;
    let x: Vec<f64> = (0..=m).map(|k| k as f64 / m as f64).collect();
    let y: Vec<f64> = (0..=m)
        .map(|k| 12.0 + 0.2 * k as f64 + 0.01 * (k * k % 7) as f64)
        .collect();
    let ocv = table(x.clone(), y.clone(), Interpolation::Linear);
    for i in 0..=100_000 {
        let s = i as f64 / 100_000.0;
        let k = ((s * m as f64).floor() as usize).min(m - 1);
        let want = y[k] + (y[k + 1] - y[k]) * (s - x[k]) / (x[k + 1] - x[k]);
        let got = ocv.eval(s);
        assert!((got - want).abs() < 1e-12, "s = {s}: {got} vs {want}");
    }
    // Clamped outside [0, 1].
    assert_eq!(ocv.eval(-0.3), ocv.eval(0.0));
    assert_eq!(ocv.eval(1.7), ocv.eval(1.0));
    assert!((ocv.eval(0.0) - y[0]).abs() < 1e-12);
    assert!((ocv.eval(1.0) - y[m]).abs() < 1e-12);
}

#[test]
fn grid_pchip_matches_the_same_curve_off_the_grid() {
    // The same knots once on the grid 1/10 and once with 0.5 moved by 1e-9 (off every
    // grid up to 4096, so evaluated by the search path). PCHIP is local, so away from
    // the moved knot's two intervals the curves agree to rounding.
    let y = [3.0, 3.3, 3.45, 3.5, 3.56, 3.6, 3.7, 3.85, 3.95, 4.1, 4.2];
    let on: Vec<f64> = (0..=10).map(|k| k as f64 / 10.0).collect();
    let mut off = on.clone();
    off[5] += 1e-9;
    let a = table(on, y.to_vec(), Interpolation::Pchip);
    let b = table(off, y.to_vec(), Interpolation::Pchip);
    for i in 0..=10_000 {
        let s = i as f64 / 10_000.0;
        if (0.3..=0.7).contains(&s) {
            continue;
        }
        let (va, vb) = (a.eval(s), b.eval(s));
        assert!((va - vb).abs() < 1e-12, "s = {s}: {va} vs {vb}");
    }
}

#[test]
fn polynomial_matches_horner() {
    let ocv = OcvConfig::Polynomial {
        level: Level::Cell,
        coefficients_high_first: common::TABLE_I_OCV.to_vec(),
        allow_non_monotone: true,
    }
    .build(4, "ocv")
    .unwrap();
    for i in 0..=10_000 {
        let s = i as f64 / 10_000.0;
        let horner = common::TABLE_I_OCV
            .iter()
            .fold(0.0, |acc, &c| acc * s + 4.0 * c);
        let got = ocv.eval(s);
        assert!(
            (got - horner).abs() <= 1e-12 * horner.abs(),
            "s = {s}: {got} vs {horner}"
        );
    }
}
