//! The fixed training split of the Matrice 100 delivery flights (issue #5, item 6) and
//! the line search the identification uses ([`crate::calibrate`], `sortie calibrate`).
//!
//! # The split ([`is_training`])
//! Training flights: the cruise flights whose number is ≡ 0 (mod 3) (67 of the 196
//! cruise flights of the data set: 3, 6, 9, …). Held out: every other flight. The rule
//! depends on nothing but the flight number, so it is the same in every run and for
//! every subset of files.

use super::M100Error;

/// The fixed training split: flight numbers ≡ 0 (mod 3).
pub fn is_training(flight_number: u32) -> bool {
    flight_number % 3 == 0
}

/// Golden-section minimum of `f` on [a, b] after `iters` iterations (the best point
/// evaluated).
pub fn golden(
    mut a: f64,
    mut b: f64,
    iters: usize,
    mut f: impl FnMut(f64) -> Result<f64, M100Error>,
) -> Result<f64, M100Error> {
    let g = 0.5 * (5f64.sqrt() - 1.0);
    let mut x1 = b - g * (b - a);
    let mut x2 = a + g * (b - a);
    let (mut f1, mut f2) = (f(x1)?, f(x2)?);
    for _ in 0..iters {
        if f1 <= f2 {
            b = x2;
            x2 = x1;
            f2 = f1;
            x1 = b - g * (b - a);
            f1 = f(x1)?;
        } else {
            a = x1;
            x1 = x2;
            f1 = f2;
            x2 = a + g * (b - a);
            f2 = f(x2)?;
        }
    }
    Ok(if f1 <= f2 { x1 } else { x2 })
}
