//! Minimum-snap trajectories through waypoints.
//!
//! Piecewise 7th-degree polynomials per axis and segment through waypoints
//! `p_0 .. p_M` (world ENU, metres), at rest at both ends (v = a = j = 0),
//! minimizing the snap cost `J = ∫ ‖p⁽⁴⁾(t)‖² dt` (Mellinger & Kumar,
//! "Minimum snap trajectory generation and control for quadrotors", ICRA 2011).
//!
//! The optimum is found with the unconstrained closed form of Richter, Bry &
//! Roy ("Polynomial trajectory planning for aggressive quadrotor flight in
//! dense indoor environments", ISRR 2013): every segment is parameterized by
//! its endpoint derivatives (position, velocity, acceleration, jerk at both
//! ends fully determine the 8 coefficients); the known ones (waypoint
//! positions, rest end conditions) are fixed and one symmetric positive
//! definite linear system is solved for the free inner-waypoint derivatives
//! `(v, a, j)`. The matrix is the same for x, y and z, so it is factored once
//! (banded Cholesky: the matrix is block-tridiagonal with half-bandwidth 5, so
//! the cost grows linearly with the number of waypoints and needs no symbolic
//! analysis) and solved for three right-hand sides. The optimum is
//! continuous up to the 6th derivative at inner waypoints.
//!
//! Conditioning: each segment polynomial lives in normalized time
//! `τ = (t − t_i)/T_i ∈ [0, 1]` and the reduced system is symmetrically
//! equilibrated by its diagonal before factoring, so segment times from
//! sub-second to hundreds of seconds solve accurately together.
//!
//! Also here: time allocation ([`allocate_times`], [`fit_to_limits`]),
//! evaluation ([`Trajectory::eval`], [`Trajectory::sample`]), arc length
//! ([`Trajectory::arc_length_table`]), the arc-length parameterized [`Path`]
//! and the uniform-in-arc-length [`PathGrid`] used by the speed-profile
//! optimizer.

use crate::simd::{Lanes, F4};
use thiserror::Error;

/// Number of polynomial coefficients per segment and axis (7th degree).
pub const N_COEFFS: usize = 8;

/// Multiplier applied to the trapezoidal-profile segment times in
/// [`allocate_times`].
///
/// A rest-to-rest minimum-snap segment peaks at `35/16 ≈ 2.19` times its mean
/// speed, whereas a long trapezoid cruises at about its mean speed, so the raw
/// trapezoid time is optimistic; inner segments of a multi-waypoint mission
/// fly through their waypoints and need less. 1.5 is a compromise initial
/// guess; [`fit_to_limits`] then corrects it against sampled limits.
pub const TIME_ALLOCATION_FACTOR: f64 = 1.5;

/// Errors from building or fitting a minimum-snap trajectory.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum TrajectoryError {
    /// Fewer than two waypoints (a single waypoint is a hover, handled by the
    /// caller).
    #[error("need at least 2 waypoints, got {count}")]
    TooFewWaypoints {
        /// Number of waypoints given.
        count: usize,
    },
    /// `segment_times_s.len()` is not `waypoints.len() − 1` (or a
    /// per-segment limit slice has the wrong length).
    #[error("expected {expected} per-segment values, got {got}")]
    LengthMismatch {
        /// Expected length (number of segments).
        expected: usize,
        /// Length given.
        got: usize,
    },
    /// A waypoint coordinate is NaN or infinite.
    #[error("waypoint {index} has a non-finite coordinate")]
    NonFiniteWaypoint {
        /// Waypoint index.
        index: usize,
    },
    /// A segment time is NaN, infinite, zero or negative.
    #[error("segment {index} has invalid duration {value_s} s (must be finite and > 0)")]
    InvalidSegmentTime {
        /// Segment index.
        index: usize,
        /// The offending duration in seconds.
        value_s: f64,
    },
    /// Waypoint `index` coincides with waypoint `index − 1` (a zero-length
    /// segment cannot be flown at rest-free inner conditions).
    #[error("waypoint {index} is identical to waypoint {}", index.saturating_sub(1))]
    DuplicateWaypoint {
        /// Index of the second of the two identical waypoints.
        index: usize,
    },
    /// A kinematic limit is NaN, infinite, zero or negative.
    #[error("invalid limit {name} = {value} (must be finite and > 0)")]
    InvalidLimit {
        /// Name of the limit.
        name: &'static str,
        /// The offending value.
        value: f64,
    },
    /// The reduced Richter–Bry–Roy system was not positive definite.
    #[error("minimum-snap system is singular or not positive definite")]
    SingularSystem,
}

/// Kinematic state at one instant: position `p` (m), velocity `v` (m/s),
/// acceleration `a` (m/s²), jerk `j` (m/s³) and snap `s` (m/s⁴), world ENU.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct State {
    /// Position, m.
    pub p: [f64; 3],
    /// Velocity, m/s.
    pub v: [f64; 3],
    /// Acceleration, m/s².
    pub a: [f64; 3],
    /// Jerk, m/s³.
    pub j: [f64; 3],
    /// Snap, m/s⁴.
    pub s: [f64; 3],
}

/// One polynomial segment of a minimum-snap [`Trajectory`].
///
/// Per axis `k`, `p_k(t) = Σ_n coeffs[k][n] · τⁿ` with normalized time
/// `τ = (t − t_start)/duration_s ∈ [0, 1]` (so the coefficients are in metres;
/// a time derivative of order `m` carries a factor `duration_s^−m`).
///
/// The same polynomial is also stored expanded about the segment end,
/// `p_k(t) = Σ_n coeffs_end[k][n] · (τ − 1)ⁿ`; evaluation uses the expansion
/// about the nearer end, so waypoints and the endpoint derivatives are
/// reproduced to rounding even when the polynomial has large excursions.
#[derive(Debug, Clone, PartialEq)]
pub struct Segment {
    /// Segment duration `T_i`, s.
    pub duration_s: f64,
    /// Coefficients per axis (x, y, z) in ascending powers of τ, m.
    pub coeffs: [[f64; N_COEFFS]; 3],
    /// Coefficients per axis in ascending powers of (τ − 1), m.
    pub coeffs_end: [[f64; N_COEFFS]; 3],
}

/// Piecewise 7th-degree polynomial trajectory (minimum snap, Mellinger &
/// Kumar 2011, solved in the closed form of Richter, Bry & Roy 2013).
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    segments: Vec<Segment>,
    /// Start time of each segment plus the total duration at the end
    /// (`len = segments.len() + 1`), s.
    knots_s: Vec<f64>,
}

/// Inverse of the map from τ-domain coefficients `c` to endpoint derivatives
/// `[q(0), q'(0), q''(0), q'''(0), q(1), q'(1), q''(1), q'''(1)]` (derivatives
/// with respect to τ). Exact rationals.
const HERMITE_INV: [[f64; 8]; 8] = [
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
const SLOT_ORDER: [i32; 8] = [0, 1, 2, 3, 0, 1, 2, 3];

/// Snap-cost Gram matrix of the τ-monomials: `Q[k][l] = ∫₀¹ (τᵏ)⁽⁴⁾ (τˡ)⁽⁴⁾ dτ`.
fn snap_gram() -> [[f64; 8]; 8] {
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
fn endpoint_hessian() -> [[f64; 8]; 8] {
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
fn coeffs_from_endpoint_derivs(d: &[f64; 8], t_s: f64) -> [f64; 8] {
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

fn check_waypoints(waypoints: &[[f64; 3]]) -> Result<(), TrajectoryError> {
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

fn check_times(n_segments: usize, segment_times_s: &[f64]) -> Result<(), TrajectoryError> {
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

fn check_limit(name: &'static str, value: f64) -> Result<(), TrajectoryError> {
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
const BAND: usize = 5;

/// In-place Cholesky factorization of a symmetric positive-definite band
/// matrix stored as `band[r][d] = A[r][r − d]`: afterwards
/// `band[r][d] = L[r][r − d]`. Errors when a pivot is not positive.
fn banded_cholesky(band: &mut [[f64; BAND + 1]]) -> Result<(), TrajectoryError> {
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
fn banded_solve(band: &[[f64; BAND + 1]], b: &mut [[f64; 3]]) {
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

/// `FALLING[m][n] = n!/(n − m)!` (0 for n < m): factor of the m-th
/// derivative of xⁿ.
const FALLING: [[f64; N_COEFFS]; 5] = {
    let mut f = [[0.0; N_COEFFS]; 5];
    let mut m = 0;
    while m < 5 {
        let mut n = m;
        while n < N_COEFFS {
            let mut v = 1.0;
            let mut k = 0;
            while k < m {
                v *= (n - k) as f64;
                k += 1;
            }
            f[m][n] = v;
            n += 1;
        }
        m += 1;
    }
    f
};

/// Taylor coefficients of order 0..=4 of `Σ c_n xⁿ` about `x`: the value and
/// the first four derivatives divided by m! (repeated synthetic division, Horner).
/// The reference of [`taylor5_x3`], which the evaluation uses.
#[cfg(test)]
fn taylor5(c: &[f64; N_COEFFS], x: f64) -> [f64; 5] {
    let mut b = *c;
    let mut d = [0.0; 5];
    for (m, dm) in d.iter_mut().enumerate() {
        for n in (m + 1..N_COEFFS).rev() {
            b[n - 1] += x * b[n];
        }
        *dm = b[m];
    }
    d
}

/// [`taylor5`] of the three axes at once, on four [`F4`] lanes (x, y, z and an idle
/// one): per lane the same multiplications and additions in the same order (no FMA), so
/// `taylor5_x3(c, x)[m][k]` is bit-for-bit `taylor5(&c[k], x)[m]`. Compiled for AVX where
/// the CPU has it ([`crate::simd::avx`]), the same code either way.
#[inline(always)]
fn taylor5_x3(c: &[[f64; N_COEFFS]; 3], x: f64) -> [[f64; 4]; 5] {
    #[cfg(target_arch = "x86_64")]
    {
        if crate::simd::avx() {
            // SAFETY: the CPU has AVX, checked just above.
            return unsafe { taylor5_x3_avx(c, x) };
        }
    }
    taylor5_x3_lanes(c, x)
}

/// [`taylor5_x3_lanes`] compiled with AVX enabled.
///
/// # Safety
/// The CPU must support AVX.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
#[inline]
unsafe fn taylor5_x3_avx(c: &[[f64; N_COEFFS]; 3], x: f64) -> [[f64; 4]; 5] {
    taylor5_x3_lanes(c, x)
}

/// The body of [`taylor5_x3`]: repeated synthetic division on lanes.
#[inline(always)]
fn taylor5_x3_lanes(c: &[[f64; N_COEFFS]; 3], x: f64) -> [[f64; 4]; 5] {
    let xv = F4::splat(x);
    let mut b: [F4; N_COEFFS] = std::array::from_fn(|n| F4::new([c[0][n], c[1][n], c[2][n], 0.0]));
    let mut d = [[0.0; 4]; 5];
    for (m, dm) in d.iter_mut().enumerate() {
        for n in (m + 1..N_COEFFS).rev() {
            b[n - 1] = b[n - 1] + xv * b[n];
        }
        *dm = b[m].to_array();
    }
    d
}

impl Trajectory {
    /// Builds a trajectory from the derivatives at every waypoint:
    /// `derivs[w][axis] = [p (m), v (m/s), a (m/s²), j (m/s³)]` and the
    /// segment durations (s). Each segment is the unique 7th-degree Hermite
    /// interpolant of its endpoint derivatives (the parameterization of
    /// Richter, Bry & Roy 2013). [`min_snap`] is this with the optimal
    /// derivatives; this constructor is useful to build comparison
    /// trajectories (e.g. to check optimality).
    ///
    /// Errors: fewer than 2 waypoints, length mismatch, non-finite values,
    /// invalid times.
    pub fn from_waypoint_derivatives(
        derivs: &[[[f64; 4]; 3]],
        segment_times_s: &[f64],
    ) -> Result<Trajectory, TrajectoryError> {
        if derivs.len() < 2 {
            return Err(TrajectoryError::TooFewWaypoints {
                count: derivs.len(),
            });
        }
        for (index, d) in derivs.iter().enumerate() {
            if d.iter().flatten().any(|x| !x.is_finite()) {
                return Err(TrajectoryError::NonFiniteWaypoint { index });
            }
        }
        check_times(derivs.len() - 1, segment_times_s)?;
        Ok(Self::from_waypoint_derivatives_unchecked(
            derivs,
            segment_times_s,
        ))
    }

    fn from_waypoint_derivatives_unchecked(
        derivs: &[[[f64; 4]; 3]],
        segment_times_s: &[f64],
    ) -> Trajectory {
        let mut segments = Vec::with_capacity(segment_times_s.len());
        let mut knots_s = Vec::with_capacity(segment_times_s.len() + 1);
        let mut t0 = 0.0;
        knots_s.push(t0);
        for (i, &t_s) in segment_times_s.iter().enumerate() {
            let mut coeffs = [[0.0; N_COEFFS]; 3];
            let mut coeffs_end = [[0.0; N_COEFFS]; 3];
            for k in 0..3 {
                let a = derivs[i][k];
                let b = derivs[i + 1][k];
                let d = [a[0], a[1], a[2], a[3], b[0], b[1], b[2], b[3]];
                coeffs[k] = coeffs_from_endpoint_derivs(&d, t_s);
                // Mirrored segment r(u) = q(1 − u): derivatives flip sign with
                // odd order and the ends swap; then (τ − 1)ⁿ = (−u)ⁿ.
                let m = [b[0], -b[1], b[2], -b[3], a[0], -a[1], a[2], -a[3]];
                let r = coeffs_from_endpoint_derivs(&m, t_s);
                for n in 0..N_COEFFS {
                    coeffs_end[k][n] = if n % 2 == 0 { r[n] } else { -r[n] };
                }
            }
            segments.push(Segment {
                duration_s: t_s,
                coeffs,
                coeffs_end,
            });
            t0 += t_s;
            knots_s.push(t0);
        }
        Trajectory { segments, knots_s }
    }

    /// The polynomial segments (durations and normalized-time coefficients).
    pub fn segments(&self) -> &[Segment] {
        &self.segments
    }

    /// Segment durations, s.
    pub fn segment_times_s(&self) -> Vec<f64> {
        self.segments.iter().map(|s| s.duration_s).collect()
    }

    /// Times at which the trajectory passes the waypoints (segment
    /// boundaries), s; `len = segments + 1`, first 0, last [`Self::duration`].
    pub fn waypoint_times_s(&self) -> &[f64] {
        &self.knots_s
    }

    /// Total duration, s.
    pub fn duration(&self) -> f64 {
        *self.knots_s.last().unwrap_or(&0.0)
    }

    /// Index of the segment containing `t_s` (clamped to `[0, duration]`;
    /// a boundary time belongs to the later segment, the final time to the
    /// last segment).
    pub fn segment_index(&self, t_s: f64) -> usize {
        let n = self.segments.len();
        // First knot strictly greater than t, minus one.
        let k = self.knots_s[1..n].partition_point(|&kt| kt <= t_s);
        k.min(n - 1)
    }

    #[inline(always)]
    fn eval_in_segment(&self, i: usize, t_s: f64) -> State {
        let seg = &self.segments[i];
        let t = seg.duration_s;
        let tau = ((t_s - self.knots_s[i]) / t).clamp(0.0, 1.0);
        let inv_t = 1.0 / t;
        let inv2 = inv_t * inv_t;
        // Factorials of the Taylor coefficients times T^−m.
        let scale = [inv_t, 2.0 * inv2, 6.0 * inv2 * inv_t, 24.0 * inv2 * inv2];
        let mut st = State::default();
        let (cs, x) = if tau <= 0.5 {
            (&seg.coeffs, tau)
        } else {
            (&seg.coeffs_end, tau - 1.0)
        };
        let d = taylor5_x3(cs, x);
        #[allow(clippy::needless_range_loop)]
        for k in 0..3 {
            st.p[k] = d[0][k];
            st.v[k] = d[1][k] * scale[0];
            st.a[k] = d[2][k] * scale[1];
            st.j[k] = d[3][k] * scale[2];
            st.s[k] = d[4][k] * scale[3];
        }
        st
    }

    /// States at `t_k = t0_s + k·dt_s`, `k = 0..n`; see [`Self::eval_times_into`].
    pub fn eval_sequence(&self, t0_s: f64, dt_s: f64, n: usize) -> Vec<State> {
        let mut out = Vec::with_capacity(n);
        self.eval_times_into((0..n).map(|k| t0_s + k as f64 * dt_s), &mut out);
        out
    }

    /// Appends to `out` the states at `times_s`, each clamped to `[0, duration]`
    /// (NaN as 0): the same values as [`Self::eval`] at those times, found by
    /// walking the segments forward while the times increase (a search only when
    /// they go back).
    pub fn eval_times_into(&self, times_s: impl IntoIterator<Item = f64>, out: &mut Vec<State>) {
        let mut seg = None;
        for raw in times_s {
            out.push(self.eval_hinted(raw, &mut seg));
        }
    }

    /// State at `t_s` (clamped to `[0, duration]`, NaN as 0): the same value as
    /// [`Self::eval`], with the segment search started from `seg`, the segment of the
    /// previous call (a forward walk when the time has not gone back; `None`: a
    /// search), which it updates.
    #[inline(always)]
    pub fn eval_hinted(&self, t_s: f64, seg: &mut Option<usize>) -> State {
        let t = if t_s.is_nan() {
            0.0
        } else {
            t_s.clamp(0.0, self.duration())
        };
        let n_seg = self.segments.len();
        // Same segment as `segment_index` (a boundary belongs to the later one).
        let i = match *seg {
            Some(i) if i < n_seg && self.knots_s[i] <= t => {
                let mut i = i;
                while i + 1 < n_seg && self.knots_s[i + 1] <= t {
                    i += 1;
                }
                i
            }
            _ => self.segment_index(t),
        };
        *seg = Some(i);
        self.eval_in_segment(i, t)
    }

    /// State (p, v, a, j, snap) at time `t_s`, clamped to `[0, duration]`.
    /// NaN evaluates as t = 0.
    pub fn eval(&self, t_s: f64) -> State {
        let t = if t_s.is_nan() {
            0.0
        } else {
            t_s.clamp(0.0, self.duration())
        };
        self.eval_in_segment(self.segment_index(t), t)
    }

    /// State evaluated from the left at waypoint boundary `w` (end of segment
    /// `w − 1`) and from the right (start of segment `w`); for inner waypoints
    /// only (`1 ≤ w < segments`). Used to check continuity.
    pub fn eval_at_waypoint_sides(&self, w: usize) -> Option<(State, State)> {
        if w == 0 || w >= self.segments.len() {
            return None;
        }
        let t = self.knots_s[w];
        Some((self.eval_in_segment(w - 1, t), self.eval_in_segment(w, t)))
    }

    /// Sample times for [`Self::sample`]: `k·dt_s` for `k = 0, 1, …` while
    /// `≤ duration`, plus the final time if it is not already (within
    /// `1e-9·dt_s`) the last sample. A non-finite or non-positive `dt_s`
    /// yields just `[0, duration]`.
    pub fn sample_times_s(&self, dt_s: f64) -> Vec<f64> {
        let dur = self.duration();
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return vec![0.0, dur];
        }
        let n = (dur / dt_s + 1e-9).floor() as usize + 1;
        let mut ts: Vec<f64> = (0..n).map(|k| (k as f64 * dt_s).min(dur)).collect();
        if let Some(&last) = ts.last() {
            if dur - last > 1e-9 * dt_s {
                ts.push(dur);
            }
        }
        ts
    }

    /// States at [`Self::sample_times_s`]`(dt_s)`. Walks the segments
    /// monotonically (no search, no allocation beyond the output).
    pub fn sample(&self, dt_s: f64) -> Vec<State> {
        let dur = self.duration();
        let n_seg = self.segments.len();
        let mut out = Vec::new();
        let push = |out: &mut Vec<State>, seg: &mut usize, t: f64| {
            while *seg + 1 < n_seg && self.knots_s[*seg + 1] <= t {
                *seg += 1;
            }
            out.push(self.eval_in_segment(*seg, t));
        };
        let mut seg = 0;
        if !(dt_s.is_finite() && dt_s > 0.0) {
            push(&mut out, &mut seg, 0.0);
            push(&mut out, &mut seg, dur);
            return out;
        }
        let n = (dur / dt_s + 1e-9).floor() as usize + 1;
        out.reserve(n + 1);
        let mut last = 0.0;
        for k in 0..n {
            last = (k as f64 * dt_s).min(dur);
            push(&mut out, &mut seg, last);
        }
        if dur - last > 1e-9 * dt_s {
            push(&mut out, &mut seg, dur);
        }
        out
    }

    /// Snap cost `J = ∫ ‖p⁽⁴⁾(t)‖² dt` (m²/s⁷), the objective of Mellinger &
    /// Kumar (2011), evaluated exactly from the coefficients:
    /// `J = Σ_i T_i⁻⁷ cᵢᵀ Q cᵢ`.
    pub fn snap_cost(&self) -> f64 {
        let q = snap_gram();
        self.segments
            .iter()
            .map(|seg| {
                let mut j = 0.0;
                for c in &seg.coeffs {
                    for k in 4..8 {
                        for l in 4..8 {
                            j += c[k] * q[k][l] * c[l];
                        }
                    }
                }
                j / seg.duration_s.powi(7)
            })
            .sum()
    }

    /// Speed ‖v(t)‖ within segment `i`, m/s.
    fn speed_mps(&self, i: usize, t_s: f64) -> f64 {
        norm(self.eval_in_segment(i, t_s).v)
    }

    /// `∫_{a}^{b} ‖v‖ dt` within segment `i` by 8-point Gauss–Legendre.
    fn gl_length(&self, i: usize, a_s: f64, b_s: f64) -> f64 {
        let half = 0.5 * (b_s - a_s);
        let mid = 0.5 * (a_s + b_s);
        GL8.iter()
            .map(|&(x, w)| {
                w * (self.speed_mps(i, mid - half * x) + self.speed_mps(i, mid + half * x))
            })
            .sum::<f64>()
            * half
    }

    /// Arc-length table `t ↔ s` with about `n_intervals` sub-intervals in
    /// total (at least one per segment, distributed by duration, always
    /// including the segment boundaries), each integrated with 8-point
    /// Gauss–Legendre quadrature of the speed ‖v(t)‖.
    pub fn arc_length_table(&self, n_intervals: usize) -> ArcLengthTable {
        let dur = self.duration();
        let n_target = n_intervals.max(self.segments.len()) as f64;
        let mut t_s = vec![0.0];
        let mut s_m = vec![0.0];
        let mut seg_of = Vec::new();
        let mut s_acc = 0.0;
        for (i, seg) in self.segments.iter().enumerate() {
            let n_sub = ((n_target * seg.duration_s / dur).round() as usize).max(1);
            let t0 = self.knots_s[i];
            for k in 0..n_sub {
                let a = t0 + seg.duration_s * k as f64 / n_sub as f64;
                let b = if k + 1 == n_sub {
                    self.knots_s[i + 1]
                } else {
                    t0 + seg.duration_s * (k + 1) as f64 / n_sub as f64
                };
                s_acc += self.gl_length(i, a, b);
                t_s.push(b);
                s_m.push(s_acc);
                seg_of.push(i);
            }
        }
        ArcLengthTable {
            t_s,
            s_m,
            seg_of_interval: seg_of,
        }
    }
}

/// 8-point Gauss–Legendre nodes (positive half) and weights on [−1, 1].
const GL8: [(f64, f64); 4] = [
    (0.183_434_642_495_649_8, 0.362_683_783_378_362),
    (0.525_532_409_916_329, 0.313_706_645_877_887_3),
    (0.796_666_477_413_626_7, 0.222_381_034_453_374_5),
    (0.960_289_856_497_536_3, 0.101_228_536_290_376_3),
];

#[inline]
fn norm(x: [f64; 3]) -> f64 {
    (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt()
}

#[inline]
fn dot(x: [f64; 3], y: [f64; 3]) -> f64 {
    x[0] * y[0] + x[1] * y[1] + x[2] * y[2]
}

/// Monotone table of time `t_s[k]` ↔ arc length `s_m[k]` along a
/// [`Trajectory`] (Gauss–Legendre per sub-interval); `t_s[0] = s_m[0] = 0`,
/// last entries are the duration and total length.
#[derive(Debug, Clone, PartialEq)]
pub struct ArcLengthTable {
    /// Knot times, s (strictly increasing).
    pub t_s: Vec<f64>,
    /// Arc length at each knot, m (non-decreasing).
    pub s_m: Vec<f64>,
    /// Segment index of each interval `[t_s[k], t_s[k+1]]`.
    seg_of_interval: Vec<usize>,
}

impl ArcLengthTable {
    /// Total path length S, m.
    pub fn total_m(&self) -> f64 {
        *self.s_m.last().unwrap_or(&0.0)
    }
}

/// Geometric path `r(s)` of a [`Trajectory`], parameterized by arc length `s`
/// (m) by inverse interpolation of an [`ArcLengthTable`]: the table brackets
/// `s`, then a safeguarded Newton iteration on `s(t) = s_k + ∫ ‖v‖ dt`
/// (Gauss–Legendre) finds `t(s)` to ~1e-12 relative.
#[derive(Debug, Clone)]
pub struct Path<'a> {
    traj: &'a Trajectory,
    table: ArcLengthTable,
}

/// Geometry of a [`Path`] at one arc length.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathPoint {
    /// Arc length s, m.
    pub s_m: f64,
    /// Trajectory time at s, s.
    pub t_s: f64,
    /// Position r(s), m.
    pub r_m: [f64; 3],
    /// Unit tangent r′(s) = v/‖v‖.
    pub tangent: [f64; 3],
    /// Curvature vector r″(s) = (a − (a·r′) r′)/‖v‖², 1/m.
    pub curvature_per_m: [f64; 3],
}

impl<'a> Path<'a> {
    /// Path of `traj` with an arc-length table of `n_intervals` Gauss–Legendre
    /// sub-intervals (at least 16 per segment are used).
    pub fn new(traj: &'a Trajectory, n_intervals: usize) -> Path<'a> {
        let n = n_intervals.max(16 * traj.segments.len());
        Path {
            traj,
            table: traj.arc_length_table(n),
        }
    }

    /// The underlying arc-length table.
    pub fn table(&self) -> &ArcLengthTable {
        &self.table
    }

    /// Total length S, m.
    pub fn length_m(&self) -> f64 {
        self.table.total_m()
    }

    /// Trajectory time at arc length `s_m` (clamped to `[0, S]`), s.
    pub fn t_at_s(&self, s_m: f64) -> f64 {
        let tab = &self.table;
        let total = tab.total_m();
        let s = if s_m.is_nan() {
            0.0
        } else {
            s_m.clamp(0.0, total)
        };
        if s <= 0.0 {
            return 0.0;
        }
        if s >= total {
            return self.traj.duration();
        }
        // Interval k with s_m[k] <= s < s_m[k+1].
        let n_int = tab.seg_of_interval.len();
        let k = (tab.s_m.partition_point(|&x| x <= s).saturating_sub(1)).min(n_int - 1);
        let (ta, tb) = (tab.t_s[k], tab.t_s[k + 1]);
        let (sa, sb) = (tab.s_m[k], tab.s_m[k + 1]);
        if sb <= sa {
            return ta;
        }
        let i = tab.seg_of_interval[k];
        let target = s - sa;
        let (mut lo, mut hi) = (ta, tb);
        let mut t = ta + (tb - ta) * (target / (sb - sa));
        for _ in 0..50 {
            let f = self.traj.gl_length(i, ta, t) - target;
            if f.abs() <= 1e-13 * total.max(1e-300) {
                break;
            }
            if f > 0.0 {
                hi = t;
            } else {
                lo = t;
            }
            let fp = self.traj.speed_mps(i, t);
            let newton = t - f / fp;
            t = if fp > 0.0 && newton > lo && newton < hi {
                newton
            } else {
                0.5 * (lo + hi)
            };
            if hi - lo <= 1e-15 * tb.abs().max(1.0) {
                break;
            }
        }
        t
    }

    /// Position r(s), m.
    pub fn position_m(&self, s_m: f64) -> [f64; 3] {
        self.traj.eval(self.t_at_s(s_m)).p
    }

    /// Full geometry at arc length `s_m`. Where the vehicle is at rest
    /// (‖v‖ ≈ 0: the mission start and end), the tangent is the limit, the
    /// direction of the first non-vanishing derivative (a, j or snap; sign
    /// flipped for odd derivative offsets at the end), and the curvature —
    /// which for a rest point generally diverges like `s^(−3/4)` — is
    /// evaluated `rest_offset_m` inside the path instead.
    pub fn point_with_rest_offset(&self, s_m: f64, rest_offset_m: f64) -> PathPoint {
        let t = self.t_at_s(s_m);
        let st = self.traj.eval(t);
        let total = self.length_m();
        let s = s_m.clamp(0.0, total);
        let mut pt = PathPoint {
            s_m: s,
            t_s: t,
            r_m: st.p,
            tangent: [0.0; 3],
            curvature_per_m: [0.0; 3],
        };
        let dur = self.traj.duration();
        let v_scale = total / dur.max(1e-300);
        let speed = norm(st.v);
        if speed > 1e-9 * v_scale {
            pt.tangent = st.v.map(|x| x / speed);
            pt.curvature_per_m = curvature(&st);
            return pt;
        }
        // Rest point: tangent from the first non-vanishing derivative.
        let at_end = t >= 0.5 * dur;
        let higher = [st.a, st.j, st.s];
        let mut tangent = None;
        for (n, d) in higher.iter().enumerate() {
            let nd = norm(*d);
            // derivative order n + 2; scale ~ v_scale / dur^(n+1)
            if nd > 1e-9 * v_scale / dur.powi(n as i32 + 1) {
                // v ≈ d (t − t0)^(n+1)/(n+1)!: on the left of t0 the sign is (−1)^(n+1).
                let sign = if at_end && n % 2 == 0 { -1.0 } else { 1.0 };
                tangent = Some(d.map(|x| sign * x / nd));
                break;
            }
        }
        let off = rest_offset_m.abs().max(1e-9 * total);
        let s_in = if at_end { s - off } else { s + off }.clamp(0.0, total);
        let st_in = self.traj.eval(self.t_at_s(s_in));
        let sp_in = norm(st_in.v);
        pt.tangent = tangent.unwrap_or_else(|| {
            // Fallback: direction of motion just inside.
            if sp_in > 0.0 {
                st_in.v.map(|x| x / sp_in)
            } else {
                [0.0; 3]
            }
        });
        if sp_in > 0.0 {
            pt.curvature_per_m = curvature(&st_in);
        }
        pt
    }

    /// [`Self::point_with_rest_offset`] with a rest offset of `S/1000`.
    pub fn point(&self, s_m: f64) -> PathPoint {
        self.point_with_rest_offset(s_m, 1e-3 * self.length_m())
    }
}

/// Curvature vector r″(s) = (a − (a·T) T)/‖v‖², T = v/‖v‖.
fn curvature(st: &State) -> [f64; 3] {
    let v2 = dot(st.v, st.v);
    let sp = v2.sqrt();
    let tan = st.v.map(|x| x / sp);
    let at = dot(st.a, tan);
    [
        (st.a[0] - at * tan[0]) / v2,
        (st.a[1] - at * tan[1]) / v2,
        (st.a[2] - at * tan[2]) / v2,
    ]
}

/// The geometric path of a trajectory sampled uniformly in arc length, for
/// the speed-profile optimizer: `s_k = k·S/(n−1)`, position `r(s_k)`, unit
/// tangent `r′(s_k) = v/‖v‖` and curvature vector
/// `r″(s_k) = (a − (a·r′)r′)/‖v‖²` (second derivative w.r.t. arc length).
///
/// At rest points (the first and last grid points, and any inner point with
/// ‖v‖ ≈ 0) the tangent is the limit direction of the first non-vanishing
/// derivative, and the curvature is evaluated half a grid spacing inside
/// (the exact limit is generally infinite, `∝ s^(−3/4)`; the speed there is
/// zero so lateral acceleration `κ v²` is unaffected).
#[derive(Debug, Clone, PartialEq)]
pub struct PathGrid {
    /// Total path length S, m.
    pub length_m: f64,
    /// Arc length of each grid point, m.
    pub s_m: Vec<f64>,
    /// Trajectory time at each grid point, s.
    pub t_s: Vec<f64>,
    /// Position r(s_k), m.
    pub r_m: Vec<[f64; 3]>,
    /// Unit tangent r′(s_k).
    pub tangent: Vec<[f64; 3]>,
    /// Curvature vector r″(s_k), 1/m.
    pub curvature_per_m: Vec<[f64; 3]>,
    /// Inner grid points (0 < k < n−1, increasing) where the vehicle must be at rest:
    /// the junctions of a path made of rest-to-rest moves (stops, sharp corners). Empty
    /// for a single move. The end points' speeds are set by the profile parameters.
    pub rest_points: Vec<usize>,
}

impl PathGrid {
    /// Samples `traj`'s path at `n_points` (at least 2) points uniform in arc
    /// length (see the type docs for the rest-point convention).
    pub fn new(traj: &Trajectory, n_points: usize) -> PathGrid {
        let n = n_points.max(2);
        let path = Path::new(traj, 4 * n);
        let total = path.length_m();
        let ds = total / (n - 1) as f64;
        let mut g = PathGrid {
            length_m: total,
            s_m: Vec::with_capacity(n),
            t_s: Vec::with_capacity(n),
            r_m: Vec::with_capacity(n),
            tangent: Vec::with_capacity(n),
            curvature_per_m: Vec::with_capacity(n),
            rest_points: Vec::new(),
        };
        for k in 0..n {
            let s = if k + 1 == n { total } else { k as f64 * ds };
            let pt = path.point_with_rest_offset(s, 0.5 * ds);
            g.s_m.push(pt.s_m);
            g.t_s.push(pt.t_s);
            g.r_m.push(pt.r_m);
            g.tangent.push(pt.tangent);
            g.curvature_per_m.push(pt.curvature_per_m);
        }
        g
    }
}

/// Initial time allocation with a uniform speed limit: see
/// [`allocate_times_per_segment`].
pub fn allocate_times(
    waypoints: &[[f64; 3]],
    v_max_mps: f64,
    a_max_mps2: f64,
) -> Result<Vec<f64>, TrajectoryError> {
    check_limit("v_max_mps", v_max_mps)?;
    let n = waypoints.len().saturating_sub(1);
    allocate_times_per_segment(waypoints, &vec![v_max_mps; n], a_max_mps2)
}

/// Trapezoid velocity-profile time of a rest-to-rest move of `d_m` metres.
fn trapezoid_time_s(d_m: f64, v_max_mps: f64, a_max_mps2: f64) -> f64 {
    if d_m >= v_max_mps * v_max_mps / a_max_mps2 {
        d_m / v_max_mps + v_max_mps / a_max_mps2
    } else {
        2.0 * (d_m / a_max_mps2).sqrt()
    }
}

/// Validates an allocation request (waypoints, one positive speed cap per segment, a
/// positive acceleration) and returns the number of segments.
fn check_allocation(
    waypoints: &[[f64; 3]],
    v_max_mps: &[f64],
    a_max_mps2: f64,
) -> Result<usize, TrajectoryError> {
    check_waypoints(waypoints)?;
    let n = waypoints.len() - 1;
    if v_max_mps.len() != n {
        return Err(TrajectoryError::LengthMismatch {
            expected: n,
            got: v_max_mps.len(),
        });
    }
    check_limit("a_max_mps2", a_max_mps2)?;
    for &v in v_max_mps {
        check_limit("v_max_mps", v)?;
    }
    Ok(n)
}

/// Initial segment times for [`min_snap`]: per segment the time of a
/// rest-to-rest trapezoidal (or, for short segments, triangular) velocity
/// profile over the straight-line distance with that segment's speed limit
/// `v_max_mps[i]` and the acceleration limit, multiplied by
/// [`TIME_ALLOCATION_FACTOR`] (1.5), since minimum-snap polynomials peak
/// above the trapezoid's cruise speed. Refine with [`fit_to_limits`].
pub fn allocate_times_per_segment(
    waypoints: &[[f64; 3]],
    v_max_mps: &[f64],
    a_max_mps2: f64,
) -> Result<Vec<f64>, TrajectoryError> {
    check_allocation(waypoints, v_max_mps, a_max_mps2)?;
    Ok(waypoints
        .windows(2)
        .zip(v_max_mps)
        .map(|(w, &v)| {
            let d = norm([w[1][0] - w[0][0], w[1][1] - w[0][1], w[1][2] - w[0][2]]);
            TIME_ALLOCATION_FACTOR * trapezoid_time_s(d, v, a_max_mps2)
        })
        .collect())
}

/// Time of a straight stretch of `d_m` entered at `u0_mps` and left at `u1_mps`, with
/// cruise cap `v_cap_mps` and acceleration `a_mps2` (accelerate, cruise, decelerate; the
/// entry and exit speeds must be reachable from each other: |u1² − u0²| ≤ 2·a·d).
fn stretch_time_s(d_m: f64, u0_mps: f64, u1_mps: f64, v_cap_mps: f64, a_mps2: f64) -> f64 {
    let peak = v_cap_mps.min(((u0_mps * u0_mps + u1_mps * u1_mps) / 2.0 + a_mps2 * d_m).sqrt());
    let ramps_m = (2.0 * peak * peak - u0_mps * u0_mps - u1_mps * u1_mps) / (2.0 * a_mps2);
    (peak - u0_mps) / a_mps2 + (peak - u1_mps) / a_mps2 + (d_m - ramps_m).max(0.0) / peak
}

/// Initial segment times for [`min_snap`] through the waypoints of one rest-to-rest
/// move: the waypoint arrival times of a single trapezoidal speed profile along the
/// polyline, from rest at the first waypoint to rest at the last, capped per segment by
/// `v_max_mps[i]` (at a waypoint, by the lower of its two segments' caps, the speeds
/// reachable with `a_max_mps2` found by a forward and a backward pass). Unlike
/// [`allocate_times_per_segment`], which brings each segment to rest, the inner waypoints
/// are passed at speed, so a long leg split into pieces is flown as one leg. The times
/// are not inflated: [`fit_to_limits`] scales them to the limits.
pub fn allocate_times_along_move(
    waypoints: &[[f64; 3]],
    v_max_mps: &[f64],
    a_max_mps2: f64,
) -> Result<Vec<f64>, TrajectoryError> {
    let n = check_allocation(waypoints, v_max_mps, a_max_mps2)?;
    let d: Vec<f64> = waypoints
        .windows(2)
        .map(|w| norm([w[1][0] - w[0][0], w[1][1] - w[0][1], w[1][2] - w[0][2]]))
        .collect();
    // Speed at each waypoint: rest at the ends, the lower neighbouring cap inside, then
    // what the acceleration allows from either end.
    let mut u = vec![0.0; n + 1];
    for i in 1..n {
        u[i] = v_max_mps[i - 1].min(v_max_mps[i]);
    }
    for i in 1..=n {
        u[i] = u[i].min((u[i - 1] * u[i - 1] + 2.0 * a_max_mps2 * d[i - 1]).sqrt());
    }
    for i in (0..n).rev() {
        u[i] = u[i].min((u[i + 1] * u[i + 1] + 2.0 * a_max_mps2 * d[i]).sqrt());
    }
    Ok((0..n)
        .map(|i| stretch_time_s(d[i], u[i], u[i + 1], v_max_mps[i], a_max_mps2))
        .collect())
}

/// Options for [`fit_to_limits`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitOptions {
    /// Per-segment rebalancing iterations (default 8).
    pub max_iterations: usize,
    /// Samples per segment (uniform in τ, endpoints included) used to
    /// measure the maximum speed and acceleration (default 64).
    pub samples_per_segment: usize,
}

impl Default for FitOptions {
    fn default() -> Self {
        FitOptions {
            max_iterations: 8,
            samples_per_segment: 64,
        }
    }
}

/// Result of [`fit_to_limits`].
#[derive(Debug, Clone)]
pub struct FittedTrajectory {
    /// The fitted minimum-snap trajectory.
    pub trajectory: Trajectory,
    /// Its segment times, s.
    pub segment_times_s: Vec<f64>,
    /// Largest sampled `max(‖v‖/v_max_i, sqrt(‖a‖/a_max))` over segments
    /// (≤ 1 up to rounding).
    pub max_ratio: f64,
}

/// Per-segment limit ratio `r_i = max over samples of max(‖v‖/v_max_i,
/// sqrt(‖a‖/a_max))`: scaling segment time by `r_i` would make it tight.
fn limit_ratios(traj: &Trajectory, v_max_mps: &[f64], a_max_mps2: f64, samples: usize) -> Vec<f64> {
    let n = samples.max(2);
    // Derivative polynomials of one expansion, per axis: v(x)·T = Σ dv[n] xⁿ,
    // a(x)·T² = Σ da[n] xⁿ.
    let derivs = |cs: &[[f64; N_COEFFS]; 3]| {
        let mut dv = [[0.0; N_COEFFS - 1]; 3];
        let mut da = [[0.0; N_COEFFS - 2]; 3];
        for k in 0..3 {
            for i in 0..N_COEFFS - 1 {
                dv[k][i] = FALLING[1][i + 1] * cs[k][i + 1];
            }
            for i in 0..N_COEFFS - 2 {
                da[k][i] = FALLING[2][i + 2] * cs[k][i + 2];
            }
        }
        (dv, da)
    };
    // Sample points τ_k = k/(n − 1), expanded about the nearer end as `eval` does:
    // x = τ for τ ≤ ½ (the first `split` samples), x = τ − 1 after.
    let taus: Vec<f64> = (0..n).map(|k| k as f64 / (n - 1) as f64).collect();
    let split = taus.partition_point(|&t| t <= 0.5);
    let xs: Vec<f64> = taus
        .iter()
        .map(|&t| if t <= 0.5 { t } else { t - 1.0 })
        .collect();
    let mut sv = vec![0.0; n];
    let mut sa = vec![0.0; n];
    (0..traj.segments.len())
        .map(|i| {
            let seg = &traj.segments[i];
            let inv_t = 1.0 / seg.duration_s;
            sv.fill(0.0);
            sa.fill(0.0);
            // Σ over axes of (T·v)² and (T²·a)², sample by sample (a loop the compiler
            // can vectorize over samples).
            for (range, (dv, da)) in [
                (0..split, derivs(&seg.coeffs)),
                (split..n, derivs(&seg.coeffs_end)),
            ] {
                for ax in 0..3 {
                    let p = &dv[ax];
                    let q = &da[ax];
                    for ((v2, a2), &x) in sv[range.clone()]
                        .iter_mut()
                        .zip(sa[range.clone()].iter_mut())
                        .zip(&xs[range.clone()])
                    {
                        let v = (((((p[6] * x + p[5]) * x + p[4]) * x + p[3]) * x + p[2]) * x
                            + p[1])
                            * x
                            + p[0];
                        let a = ((((q[5] * x + q[4]) * x + q[3]) * x + q[2]) * x + q[1]) * x + q[0];
                        *v2 += v * v;
                        *a2 += a * a;
                    }
                }
            }
            // max ‖v‖ and max ‖a‖ first (sqrt and scaling by a positive constant are
            // monotone, so the ratio is the same as the maximum of the per-sample
            // ratios).
            let v2 = sv.iter().copied().fold(0.0, f64::max);
            let a2 = sa.iter().copied().fold(0.0, f64::max);
            let v_max = v2.sqrt() * inv_t;
            let a_max = a2.sqrt() * (inv_t * inv_t);
            (v_max / v_max_mps[i]).max((a_max / a_max_mps2).sqrt())
        })
        .collect()
}

/// Re-times a minimum-snap trajectory so that its sampled speed stays within
/// the per-segment limits `v_max_mps[i]` and its acceleration within
/// `a_max_mps2`, starting from `initial_times_s` (e.g. [`allocate_times`]).
///
/// Iteration: compute the per-segment ratio `r_i = max(‖v‖/v_max_i,
/// sqrt(‖a‖/a_max))` on samples and rescale each segment time by
/// `clamp(r_i, 0.5, 2)^0.7` (damped, both directions: violated segments are
/// stretched, slack ones shrunk), for `max_iterations` rounds. After every
/// round the candidate is made feasible exactly by a *uniform* time scaling
/// by `max_i r_i` — scaling all times by `c` maps the min-snap solution to
/// `p(t/c)` (speeds `/c`, accelerations `/c²`), so this is exact on the
/// samples — and the feasible candidate with the shortest total time is
/// returned. Limits are guaranteed only on the samples.
pub fn fit_to_limits(
    waypoints: &[[f64; 3]],
    initial_times_s: &[f64],
    v_max_mps: &[f64],
    a_max_mps2: f64,
    options: &FitOptions,
) -> Result<FittedTrajectory, TrajectoryError> {
    let (trajectory, segment_times_s) =
        fit_to_limits_trajectory(waypoints, initial_times_s, v_max_mps, a_max_mps2, options)?;
    let r = limit_ratios(
        &trajectory,
        v_max_mps,
        a_max_mps2,
        options.samples_per_segment,
    );
    let max_ratio = r.into_iter().fold(0.0, f64::max);
    Ok(FittedTrajectory {
        trajectory,
        segment_times_s,
        max_ratio,
    })
}

/// [`fit_to_limits`] without the final sampling of the fitted trajectory's limit ratio
/// (its `max_ratio`): the same trajectory and segment times, with the same refusals, for
/// callers that use only those (the planner's `Plan::build`, on `check`'s critical path).
pub fn fit_to_limits_trajectory(
    waypoints: &[[f64; 3]],
    initial_times_s: &[f64],
    v_max_mps: &[f64],
    a_max_mps2: f64,
    options: &FitOptions,
) -> Result<(Trajectory, Vec<f64>), TrajectoryError> {
    check_waypoints(waypoints)?;
    let n = waypoints.len() - 1;
    check_times(n, initial_times_s)?;
    if v_max_mps.len() != n {
        return Err(TrajectoryError::LengthMismatch {
            expected: n,
            got: v_max_mps.len(),
        });
    }
    check_limit("a_max_mps2", a_max_mps2)?;
    for &v in v_max_mps {
        check_limit("v_max_mps", v)?;
    }
    let mut times = initial_times_s.to_vec();
    let mut best: Option<(f64, Vec<f64>)> = None;
    for iter in 0..=options.max_iterations {
        let traj = min_snap(waypoints, &times)?;
        let r = limit_ratios(&traj, v_max_mps, a_max_mps2, options.samples_per_segment);
        let r_max = r.iter().copied().fold(0.0, f64::max);
        if !(r_max.is_finite() && r_max > 0.0) {
            return Err(TrajectoryError::SingularSystem);
        }
        let total = traj.duration() * r_max;
        if best.as_ref().is_none_or(|(bt, _)| total < *bt) {
            best = Some((total, times.iter().map(|t| t * r_max).collect()));
        }
        if iter == options.max_iterations {
            break;
        }
        for (t, ri) in times.iter_mut().zip(&r) {
            *t *= ri.clamp(0.5, 2.0).powf(0.7);
        }
    }
    let times = best.map(|(_, t)| t).unwrap_or(times);
    let trajectory = min_snap(waypoints, &times)?;
    Ok((trajectory, times))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axis_lanes_equal_the_scalar_taylor_expansion_bit_for_bit() {
        // Coefficients of mixed signs and magnitudes, at points across [−1, 1].
        let mut c = [[0.0; N_COEFFS]; 3];
        for (k, ck) in c.iter_mut().enumerate() {
            for (n, cn) in ck.iter_mut().enumerate() {
                let i = (k * N_COEFFS + n) as f64;
                *cn = (i * 0.7310585786).sin() * 10f64.powi((n as i32 % 5) - 2);
            }
        }
        for i in 0..=200 {
            let x = -1.0 + i as f64 / 100.0 + 1e-7 * (i as f64).cos();
            let lanes = taylor5_x3(&c, x);
            for (k, ck) in c.iter().enumerate() {
                let d = taylor5(ck, x);
                for m in 0..5 {
                    assert_eq!(
                        lanes[m][k].to_bits(),
                        d[m].to_bits(),
                        "x {x}, axis {k}, m {m}"
                    );
                }
            }
        }
    }
}
