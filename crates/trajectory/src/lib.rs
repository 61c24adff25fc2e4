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
#![warn(missing_docs)]

use sortie_simd::{Lanes, F4};
use thiserror::Error;

mod eval;
mod path;
mod snap;
mod timing;

pub use path::*;
pub use snap::*;
pub use timing::*;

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
