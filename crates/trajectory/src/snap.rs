//! The minimum-snap solve: Hermite parameterization of each segment, the reduced system
//! of the free inner-waypoint derivatives and its banded Cholesky factorization.

use super::*;

/// Inverse of the map from τ-domain coefficients `c` to endpoint derivatives
/// `[q(0), q'(0), q''(0), q'''(0), q(1), q'(1), q''(1), q'''(1)]` (derivatives
/// with respect to τ). Exact rationals.
pub(super) const HERMITE_INV: [[f64; 8]; 8] = [
    [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [0.0, 0.0, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0],
    [0.0, 0.0, 0.0, 1.0 / 6.0, 0.0, 0.0, 0.0, 0.0],
    [-35.0, -20.0, -5.0, -2.0 / 3.0, 35.0, -15.0, 2.5, -1.0 / 6.0],
    [84.0, 45.0, 10.0, 1.0, -84.0, 39.0, -7.0, 0.5],
    [-70.0, -36.0, -7.5, -2.0 / 3.0, 70.0, -34.0, 6.5, -0.5],
    [20.0, 10.0, 2.0, 1.0 / 6.0, -20.0, 10.0, -2.0, 1.0 / 6.0],
];

/// Derivative order of each endpoint-derivative slot.
pub(super) const SLOT_ORDER: [i32; 8] = [0, 1, 2, 3, 0, 1, 2, 3];

/// Snap-cost Gram matrix of the τ-monomials: `Q[k][l] = ∫₀¹ (τᵏ)⁽⁴⁾ (τˡ)⁽⁴⁾ dτ`.
pub(super) fn snap_gram() -> [[f64; 8]; 8] {
    let mut q = [[0.0; 8]; 8];
    let ff = |k: usize| (k * (k - 1) * (k - 2) * (k - 3)) as f64;
    for (k, row) in q.iter_mut().enumerate().skip(4) {
        for (l, e) in row.iter_mut().enumerate().skip(4) {
            *e = ff(k) * ff(l) / (k + l - 7) as f64;
        }
    }
    q
}

/// Snap cost in terms of τ-domain endpoint derivatives:
/// `H = A⁻ᵀ Q A⁻¹`, so that `∫₀¹ (q⁗)² dτ = dτᵀ H dτ`.
pub(super) fn endpoint_hessian() -> [[f64; 8]; 8] {
    let q = snap_gram();
    // QA = Q · A⁻¹
    let mut qa = [[0.0; 8]; 8];
    for r in 0..8 {
        for c in 0..8 {
            qa[r][c] = (0..8).map(|k| q[r][k] * HERMITE_INV[k][c]).sum();
        }
    }
    let mut h = [[0.0; 8]; 8];
    for r in 0..8 {
        for c in 0..8 {
            h[r][c] = (0..8).map(|k| HERMITE_INV[k][r] * qa[k][c]).sum();
        }
    }
    h
}

/// τ-domain coefficients from time-domain endpoint derivatives
/// `[p0, v0, a0, j0, p1, v1, a1, j1]` of a segment of duration `t_s`.
/// Computed relative to `p0` (then `p0` is added to the constant term) so
/// that large absolute positions do not cancel in the higher coefficients.
pub(super) fn coeffs_from_endpoint_derivs(d: &[f64; 8], t_s: f64) -> [f64; 8] {
    let pow = [1.0, t_s, t_s * t_s, t_s * t_s * t_s];
    let mut dt = [0.0; 8];
    for m in 0..8 {
        dt[m] = d[m] * pow[SLOT_ORDER[m] as usize];
    }
    let p0 = d[0];
    dt[0] = 0.0;
    dt[4] = d[4] - p0;
    let mut c = [0.0; 8];
    for (n, cn) in c.iter_mut().enumerate() {
        *cn = (0..8).map(|m| HERMITE_INV[n][m] * dt[m]).sum();
    }
    c[0] += p0;
    c
}

pub(super) fn check_waypoints(waypoints: &[[f64; 3]]) -> Result<(), TrajectoryError> {
    if waypoints.len() < 2 {
        return Err(TrajectoryError::TooFewWaypoints {
            count: waypoints.len(),
        });
    }
    for (index, w) in waypoints.iter().enumerate() {
        if w.iter().any(|x| !x.is_finite()) {
            return Err(TrajectoryError::NonFiniteWaypoint { index });
        }
        if index > 0 && *w == waypoints[index - 1] {
            return Err(TrajectoryError::DuplicateWaypoint { index });
        }
    }
    Ok(())
}

pub(super) fn check_times(
    n_segments: usize,
    segment_times_s: &[f64],
) -> Result<(), TrajectoryError> {
    if segment_times_s.len() != n_segments {
        return Err(TrajectoryError::LengthMismatch {
            expected: n_segments,
            got: segment_times_s.len(),
        });
    }
    for (index, &t) in segment_times_s.iter().enumerate() {
        if !(t.is_finite() && t > 0.0) {
            return Err(TrajectoryError::InvalidSegmentTime { index, value_s: t });
        }
    }
    Ok(())
}

pub(super) fn check_limit(name: &'static str, value: f64) -> Result<(), TrajectoryError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(TrajectoryError::InvalidLimit { name, value })
    }
}

/// Minimum-snap trajectory through `waypoints` (m, world ENU) with the given
/// segment durations (s), at rest (v = a = j = 0) at both ends.
///
/// Method: Mellinger & Kumar (ICRA 2011) cost `∫‖p⁽⁴⁾‖² dt` on 7th-degree
/// segments, solved in the unconstrained closed form of Richter, Bry & Roy
/// (ISRR 2013): the free inner-waypoint velocity, acceleration and jerk are
/// the solution of one SPD system (shared by x, y, z; factored once).
///
/// Errors: fewer than 2 waypoints, non-finite waypoints, two identical
/// consecutive waypoints (naming the index), `segment_times_s.len() !=
/// waypoints.len() − 1`, non-finite or non-positive times, singular system.
pub fn min_snap(
    waypoints: &[[f64; 3]],
    segment_times_s: &[f64],
) -> Result<Trajectory, TrajectoryError> {
    check_waypoints(waypoints)?;
    let n_seg = waypoints.len() - 1;
    check_times(n_seg, segment_times_s)?;

    let n_inner = n_seg - 1;
    let n_free = 3 * n_inner;
    // Endpoint derivatives per waypoint and axis: [p, v, a, j].
    let mut derivs = vec![[[0.0_f64; 4]; 3]; waypoints.len()];
    for (d, w) in derivs.iter_mut().zip(waypoints) {
        for k in 0..3 {
            d[k][0] = w[k];
        }
    }

    if n_free > 0 {
        let h = endpoint_hessian();
        // Block-tridiagonal, half-bandwidth 5 (three free derivatives per inner
        // waypoint, coupled to the neighbours' only): the lower band is stored
        // as `band[r][d] = K[r][r − d]`, d = 0..=5.
        let mut band = vec![[0.0_f64; BAND + 1]; n_free];
        let mut rhs = vec![[0.0_f64; 3]; n_free];
        // Global free index of slot m of segment i (None if fixed).
        let free_index = |i: usize, m: usize| -> Option<usize> {
            let order = SLOT_ORDER[m] as usize;
            let w = if m < 4 { i } else { i + 1 };
            if order == 0 || w == 0 || w == n_seg {
                None
            } else {
                Some(3 * (w - 1) + order - 1)
            }
        };
        for (i, &t_s) in segment_times_s.iter().enumerate() {
            // K_mn = T^(ord m + ord n − 7) H_mn, exponent in −7..=−1.
            let inv_t = 1.0 / t_s;
            let mut pw = [0.0; 8];
            pw[0] = inv_t.powi(7);
            for e in 1..8 {
                pw[e] = pw[e - 1] * t_s;
            }
            for m in 0..8 {
                let Some(gm) = free_index(i, m) else {
                    continue;
                };
                for n in 0..8 {
                    let kmn = pw[(SLOT_ORDER[m] + SLOT_ORDER[n]) as usize] * h[m][n];
                    match free_index(i, n) {
                        Some(gn) => {
                            if gn <= gm {
                                band[gm][gm - gn] += kmn;
                            }
                        }
                        None => {
                            // Fixed slots: positions (end v = a = j are 0).
                            // Constants have no snap (K_m0 = −K_m4), so the
                            // positions enter only as the segment increment
                            // p1 − p0: no cancellation of absolute positions.
                            if n == 4 {
                                let k_dp = 0.5 * (kmn - pw[SLOT_ORDER[m] as usize] * h[m][0]);
                                for k in 0..3 {
                                    rhs[gm][k] -= k_dp * (waypoints[i + 1][k] - waypoints[i][k]);
                                }
                            }
                        }
                    }
                }
            }
        }
        // Symmetric diagonal equilibration: K̃ = D^-½ K D^-½.
        let mut scale = vec![0.0; n_free];
        for (s, b) in scale.iter_mut().zip(&band) {
            let d = b[0];
            if !(d.is_finite() && d > 0.0) {
                return Err(TrajectoryError::SingularSystem);
            }
            *s = 1.0 / d.sqrt();
        }
        for r in 0..n_free {
            for d in 0..=BAND.min(r) {
                band[r][d] *= scale[r] * scale[r - d];
            }
            for x in rhs[r].iter_mut() {
                *x *= scale[r];
            }
        }
        // Banded Cholesky K̃ = L Lᵀ in place (O(n·BAND²)), then L Lᵀ y = b̃ for
        // x, y, z at once.
        banded_cholesky(&mut band)?;
        banded_solve(&band, &mut rhs);
        for g in 0..n_free {
            let w = g / 3 + 1;
            let order = g % 3 + 1;
            for k in 0..3 {
                let x = rhs[g][k] * scale[g];
                if !x.is_finite() {
                    return Err(TrajectoryError::SingularSystem);
                }
                derivs[w][k][order] = x;
            }
        }
    }

    Ok(Trajectory::from_waypoint_derivatives_unchecked(
        &derivs,
        segment_times_s,
    ))
}

/// Half-bandwidth of the minimum-snap system (three free derivatives per
/// inner waypoint; neighbours coupled).
pub(super) const BAND: usize = 5;

/// In-place Cholesky factorization of a symmetric positive-definite band
/// matrix stored as `band[r][d] = A[r][r − d]`: afterwards
/// `band[r][d] = L[r][r − d]`. Errors when a pivot is not positive.
pub(super) fn banded_cholesky(band: &mut [[f64; BAND + 1]]) -> Result<(), TrajectoryError> {
    let n = band.len();
    for r in 0..n {
        let lo = r.saturating_sub(BAND);
        for c in lo..=r {
            // s = A[r][c] − Σ_{k<c} L[r][k] L[c][k]
            let mut s = band[r][r - c];
            let klo = lo.max(c.saturating_sub(BAND));
            for k in klo..c {
                s -= band[r][r - k] * band[c][c - k];
            }
            if c == r {
                if !(s.is_finite() && s > 0.0) {
                    return Err(TrajectoryError::SingularSystem);
                }
                band[r][0] = s.sqrt();
            } else {
                band[r][r - c] = s / band[c][0];
            }
        }
    }
    Ok(())
}

/// Solves `L Lᵀ x = b` (three right-hand sides) with the factor of
/// [`banded_cholesky`], in place.
pub(super) fn banded_solve(band: &[[f64; BAND + 1]], b: &mut [[f64; 3]]) {
    let n = band.len();
    for r in 0..n {
        let mut s = b[r];
        for k in r.saturating_sub(BAND)..r {
            let l = band[r][r - k];
            for (sj, bj) in s.iter_mut().zip(&b[k]) {
                *sj -= l * bj;
            }
        }
        b[r] = s.map(|x| x / band[r][0]);
    }
    for r in (0..n).rev() {
        let mut s = b[r];
        for k in r + 1..(r + BAND + 1).min(n) {
            let l = band[k][k - r];
            for (sj, bj) in s.iter_mut().zip(&b[k]) {
                *sj -= l * bj;
            }
        }
        b[r] = s.map(|x| x / band[r][0]);
    }
}
