//! Speed profiles along a fixed path as conic programmes.
//!
//! Following Verscheure, Demeulenaere, Swevers, De Schutter & Diehl, "Time-optimal path
//! tracking for robots: a convex optimization approach", IEEE TAC 54(10), 2009, the
//! path `r(s)` is fixed and the speed profile is described on a uniform arc-length grid
//! `s_0..s_N` (Δs = S/N) by
//!
//! * `b_k = ṡ²(s_k) ≥ 0`, k = 0..N, and
//! * `a_k = s̈` on interval `[s_k, s_{k+1}]`, k = 0..N−1, piecewise constant, so that
//!   `b_{k+1} − b_k = 2 a_k Δs` (exact for constant `s̈`).
//!
//! Velocity is `r′√b`, acceleration `r′a + r″b`, and with drag along the path
//! (`−½ρC_dA‖v‖v = −D b r′`, D = ½ρC_dA) the thrust vector
//! `t = m(r′a + r″b + g e_z) + D b r′` is affine in (a, b). Speed, acceleration, tilt and
//! thrust limits are therefore linear or second-order-cone constraints, and the travel
//! time `T = Σ_k 2Δs/(√b_k + √b_{k+1})` (exact for constant `s̈` on each interval) is
//! convex and SOC-representable (Verscheure et al. 2009, §IV; Lipp & Boyd, "Minimum-time
//! speed optimisation over a fixed path", Int. J. Control 87(6), 2014, §3).
//! See [`time_optimal`] for the exact formulation.
//!
//! * [`socp`]: a small SOCP builder over Clarabel ([`SocpProblem`], [`solve_socp`]).
//! * [`time_optimal`]: the time-optimal profile as one SOCP, and the shared kinematic
//!   programme ([`KinematicSocp`]) the minimum-charge SCP builds on.
//! * [`scp`]: the minimum-charge sequential convex programme ([`min_charge_scp`]).
//! * [`constant_speed_profile`], [`profile_from_speeds`]: baselines.
//! * `sortie_planner::along_path`: a mission's plan path re-timed by a profile, flown through the full
//!   simulation; `along_path::optimize` (`sortie optimize`).
#![warn(missing_docs)]

pub mod scp;
pub mod socp;
mod time_opt;

pub use scp::{
    min_charge_scp, ChargeEval, ConvergenceReason, ScpIteration, ScpOptions, ScpResult, ScpStatus,
    VoltageLimit,
};
pub use socp::{solve_socp, AffineExpr, RowTag, SocpProblem, Solution, SolveOptions, SolveQuality};
pub use time_opt::{time_optimal, time_optimal_with, KinematicSocp};

use sortie_dynamics::flatness::DragModel;
use sortie_trajectory::PathGrid;
use thiserror::Error;

/// A constraint family of the speed-profile programmes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ConstraintKind {
    /// `b_k ≤ v_max²`.
    Speed,
    /// `‖r′a + r″b‖ ≤ a_max`.
    Acceleration,
    /// `‖t_xy‖ ≤ tan θ_max · t_z`.
    Tilt,
    /// `‖t‖ ≤ T_max`.
    Thrust,
    /// `t_z ≥ 0` (no inverted flight).
    ThrustUpward,
    /// Prescribed speed at the start or end.
    BoundarySpeed,
    /// Total time `T ≤ T_deadline`.
    Deadline,
    /// `|b − b̄| ≤ δ` of an SCP subproblem.
    TrustRegion,
    /// `b_{k+1} − b_k = 2 a_k Δs` (structural).
    Dynamics,
    /// `c_k ≤ √b_k`, `d_k ≥ 1/(c_k + c_{k+1})` (structural).
    TimeEpigraph,
    /// A constraint added by a caller of the builder.
    Custom(&'static str),
    /// The nonlinear simulation's constraints (terminal voltage, reserve) failed.
    Simulation,
    /// Not identified.
    Unknown,
}

impl ConstraintKind {
    /// Rows that are part of every formulation (never the "reason" for infeasibility).
    pub fn is_structural(&self) -> bool {
        matches!(self, Self::Dynamics | Self::TimeEpigraph)
    }
    /// Constraints a caller asked for on top of the physical limits (named first when
    /// in an infeasibility certificate).
    pub fn is_requested(&self) -> bool {
        matches!(self, Self::Deadline | Self::Custom(_))
    }
}

impl std::fmt::Display for ConstraintKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let s = match self {
            Self::Speed => "speed limit",
            Self::Acceleration => "acceleration limit",
            Self::Tilt => "tilt limit",
            Self::Thrust => "thrust limit",
            Self::ThrustUpward => "upward thrust",
            Self::BoundarySpeed => "boundary speed",
            Self::Deadline => "deadline",
            Self::TrustRegion => "trust region",
            Self::Dynamics => "dynamics",
            Self::TimeEpigraph => "time epigraph",
            Self::Custom(name) => name,
            Self::Simulation => "simulated voltage/reserve constraint",
            Self::Unknown => "unidentified constraint",
        };
        f.write_str(s)
    }
}

/// Errors of the speed-profile programmes.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ProfileError {
    /// The path grid is unusable (too few points, non-uniform, non-finite).
    #[error("invalid path grid: {0}")]
    InvalidPath(String),
    /// A parameter is out of range.
    #[error("invalid profile parameters: {0}")]
    InvalidParams(String),
    /// The drag model is not affine in b along the path.
    #[error(
        "drag model {0} is not supported by the convex speed profile (only None and Quadratic)"
    )]
    UnsupportedDrag(String),
    /// No profile satisfies the constraints.
    #[error("infeasible: {constraint}{} — {detail}", .index.map(|k| format!(" at grid point/interval {k}")).unwrap_or_default())]
    Infeasible {
        /// The constraint family identified as the cause.
        constraint: ConstraintKind,
        /// Where (grid point or interval), if known.
        index: Option<usize>,
        /// Human-readable detail.
        detail: String,
    },
    /// The programme is unbounded: no limit bounds the speed (no limit at all, or e.g.
    /// no speed limit on a straight vertical path with only a tilt limit). Detected by
    /// Clarabel's dual-infeasibility certificate, by the absence of any limit, or by a
    /// solution with `b > UNBOUNDED_B` (the time infimum 0 is not attained).
    #[error("unbounded: no constraint bounds the speed along the path")]
    Unbounded,
    /// Clarabel stopped without a solution or certificate.
    #[error("solver failure: Clarabel status {status}")]
    SolverFailure {
        /// Clarabel's status (Debug name) or setup error.
        status: String,
    },
    /// A profile does not move along some interval (b_k = b_{k+1} = 0).
    #[error("profile is at rest over interval {interval} (b_k = b_k+1 = 0): infinite time")]
    Stationary {
        /// The interval index k.
        interval: usize,
    },
}

/// Solutions with some `b_k` above this (m²/s², i.e. 10 km/s) are reported as
/// [`ProfileError::Unbounded`].
pub const UNBOUNDED_B: f64 = 1e8;

/// Where the point-wise limits (acceleration, tilt, thrust) are evaluated; see
/// [`time_optimal`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum EvaluationPoints {
    /// `(a_k, b_k)` at every grid point k < N and `(a_{N−1}, b_N)`: N+1 evaluations
    /// (Verscheure et al. 2009).
    #[default]
    IntervalStarts,
    /// Both ends of every interval, `(a_k, b_k)` and `(a_k, b_{k+1})`: 2N evaluations,
    /// exact for the piecewise-constant-s̈ profile at the grid points.
    IntervalEnds,
}

/// Vehicle limits and boundary conditions of the speed profile.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProfileParams {
    /// Vehicle mass m, kg.
    pub mass_kg: f64,
    /// Drag factor D = ½ρC_dA, kg/m (drag force −D‖v‖v, along the path: −D b r′).
    pub drag_kg_per_m: f64,
    /// Speed limit v_max, m/s.
    pub v_max_mps: Option<f64>,
    /// Acceleration limit a_max on ‖r′a + r″b‖, m/s².
    pub a_max_mps2: Option<f64>,
    /// Tilt limit θ_max (thrust axis from vertical), rad, in (0, π/2).
    pub tilt_max_rad: Option<f64>,
    /// Total thrust limit T_max, N.
    pub thrust_max_n: Option<f64>,
    /// Speed at s = 0, m/s (0: start at rest).
    pub v_start_mps: f64,
    /// Speed at s = S, m/s (0: end at rest).
    pub v_end_mps: f64,
    /// Where the point-wise limits are evaluated.
    pub evaluation: EvaluationPoints,
    /// Clarabel settings.
    pub solver: SolveOptions,
}

impl ProfileParams {
    /// Mass `mass_kg`, no drag, no limits, rest at both ends.
    pub fn new(mass_kg: f64) -> Self {
        Self {
            mass_kg,
            drag_kg_per_m: 0.0,
            v_max_mps: None,
            a_max_mps2: None,
            tilt_max_rad: None,
            thrust_max_n: None,
            v_start_mps: 0.0,
            v_end_mps: 0.0,
            evaluation: EvaluationPoints::default(),
            solver: SolveOptions::default(),
        }
    }

    /// Sets the drag factor from a [`DragModel`] at density `rho_kg_m3` (no wind):
    /// `Quadratic` gives D = ½ρC_dA; `LinearRotorDrag` (force ∝ √b, attitude-dependent)
    /// is not affine in b and is rejected.
    pub fn with_drag_model(
        mut self,
        drag: &DragModel,
        rho_kg_m3: f64,
    ) -> Result<Self, ProfileError> {
        self.drag_kg_per_m = match *drag {
            DragModel::None => 0.0,
            DragModel::Quadratic { cd_area_m2 } => 0.5 * rho_kg_m3 * cd_area_m2,
            DragModel::LinearRotorDrag { .. } => {
                return Err(ProfileError::UnsupportedDrag(format!("{drag:?}")))
            }
        };
        Ok(self)
    }

    /// Checks ranges (finite, positive limits, tilt in (0, π/2), boundary speeds ≥ 0).
    pub fn validate(&self) -> Result<(), ProfileError> {
        let bad = |what: &str, v: f64| Err(ProfileError::InvalidParams(format!("{what} = {v}")));
        if !(self.mass_kg.is_finite() && self.mass_kg > 0.0) {
            return bad("mass_kg", self.mass_kg);
        }
        if !(self.drag_kg_per_m.is_finite() && self.drag_kg_per_m >= 0.0) {
            return bad("drag_kg_per_m", self.drag_kg_per_m);
        }
        for (name, v) in [
            ("v_max_mps", self.v_max_mps),
            ("a_max_mps2", self.a_max_mps2),
            ("thrust_max_n", self.thrust_max_n),
        ] {
            if let Some(x) = v {
                if !(x.is_finite() && x > 0.0) {
                    return bad(name, x);
                }
            }
        }
        if let Some(th) = self.tilt_max_rad {
            if !(th.is_finite() && th > 0.0 && th < std::f64::consts::FRAC_PI_2) {
                return bad("tilt_max_rad", th);
            }
        }
        for (name, v) in [
            ("v_start_mps", self.v_start_mps),
            ("v_end_mps", self.v_end_mps),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(name, v);
            }
        }
        Ok(())
    }
}

/// A speed profile on a path grid.
#[derive(Debug, Clone, PartialEq)]
pub struct SpeedProfile {
    /// Arc length of each grid point s_k, m (N+1 values).
    pub s_m: Vec<f64>,
    /// b_k = ṡ² at each grid point, m²/s².
    pub b: Vec<f64>,
    /// Speed v_k = √b_k, m/s.
    pub v_mps: Vec<f64>,
    /// Path acceleration a_k = s̈ on each interval (N values), m/s².
    pub a_mps2: Vec<f64>,
    /// Cumulative time at each grid point, s (t_0 = 0).
    pub t_s: Vec<f64>,
    /// Total time T, s.
    pub total_time_s: f64,
}

impl SpeedProfile {
    /// Profile from `b` on the grid `s_m`. Negative `b` within `1e-6·max(b, 1)`
    /// (solver tolerance) are set to 0; larger negatives are an error.
    /// `a_k = (b_{k+1} − b_k)/(2Δs)`, `Δt_k = 2Δs/(√b_k + √b_{k+1})`.
    pub fn from_b(s_m: &[f64], b: &[f64]) -> Result<Self, ProfileError> {
        let n = s_m.len();
        if n < 2 || b.len() != n {
            return Err(ProfileError::InvalidParams(format!(
                "profile needs ≥ 2 grid points and one b per point (got {n} points, {} b)",
                b.len()
            )));
        }
        let bmax = b.iter().copied().fold(0.0, f64::max);
        let mut bb = Vec::with_capacity(n);
        for (k, &x) in b.iter().enumerate() {
            if !x.is_finite() || x < -1e-6 * bmax.max(1.0) {
                return Err(ProfileError::InvalidParams(format!("b[{k}] = {x}")));
            }
            bb.push(x.max(0.0));
        }
        let v: Vec<f64> = bb.iter().map(|x| x.sqrt()).collect();
        let mut a = Vec::with_capacity(n - 1);
        let mut t = Vec::with_capacity(n);
        t.push(0.0);
        for k in 0..n - 1 {
            let ds = s_m[k + 1] - s_m[k];
            a.push((bb[k + 1] - bb[k]) / (2.0 * ds));
            let vs = v[k] + v[k + 1];
            if vs <= 0.0 {
                return Err(ProfileError::Stationary { interval: k });
            }
            t.push(t[k] + 2.0 * ds / vs);
        }
        let total = t[n - 1];
        Ok(Self {
            s_m: s_m.to_vec(),
            b: bb,
            v_mps: v,
            a_mps2: a,
            t_s: t,
            total_time_s: total,
        })
    }

    /// Interval durations Δt_k = t_{k+1} − t_k, s.
    pub fn interval_times_s(&self) -> Vec<f64> {
        self.t_s.windows(2).map(|w| w[1] - w[0]).collect()
    }

    /// Interval mean speeds v̄_k = (v_k + v_{k+1})/2 (= Δs/Δt_k), m/s.
    pub fn interval_speeds_mps(&self) -> Vec<f64> {
        self.v_mps.windows(2).map(|w| 0.5 * (w[0] + w[1])).collect()
    }
}

/// Checks that `path` is usable: ≥ 2 points, positive length, strictly increasing `s_m`
/// (the spacing may vary, e.g. piecewise uniform over the moves of a mission), all
/// fields of equal length and finite, unit tangents (1e-6), rest points inner and
/// increasing. Returns the mean spacing S/N.
pub fn validate_path(path: &PathGrid) -> Result<f64, ProfileError> {
    interval_lengths(path).map(|ds| ds.iter().sum::<f64>() / ds.len() as f64)
}

/// [`validate_path`], returning every interval length Δs_k = s_{k+1} − s_k (N values).
pub fn interval_lengths(path: &PathGrid) -> Result<Vec<f64>, ProfileError> {
    let n = path.s_m.len();
    if n < 2 {
        return Err(ProfileError::InvalidPath(format!(
            "{n} grid points (need at least 2)"
        )));
    }
    if path.tangent.len() != n || path.curvature_per_m.len() != n {
        return Err(ProfileError::InvalidPath(
            "s_m, tangent and curvature_per_m differ in length".into(),
        ));
    }
    let len = path.s_m[n - 1] - path.s_m[0];
    if !(len.is_finite() && len > 0.0) {
        return Err(ProfileError::InvalidPath(format!("length {len} m")));
    }
    let mut ds = Vec::with_capacity(n - 1);
    for k in 0..n - 1 {
        let d = path.s_m[k + 1] - path.s_m[k];
        if !(d.is_finite() && d > 1e-12 * len) {
            return Err(ProfileError::InvalidPath(format!(
                "grid not strictly increasing at interval {k}: Δs = {d} m"
            )));
        }
        ds.push(d);
    }
    for k in 0..n {
        let t = path.tangent[k];
        let c = path.curvature_per_m[k];
        if !t.iter().chain(c.iter()).all(|x| x.is_finite()) {
            return Err(ProfileError::InvalidPath(format!(
                "non-finite geometry at point {k}"
            )));
        }
        let tn = (t[0] * t[0] + t[1] * t[1] + t[2] * t[2]).sqrt();
        if (tn - 1.0).abs() > 1e-6 {
            return Err(ProfileError::InvalidPath(format!(
                "tangent at point {k} has norm {tn}"
            )));
        }
    }
    if let Some(cap) = &path.speed_cap_mps {
        if cap.len() != n {
            return Err(ProfileError::InvalidPath(format!(
                "{} speed caps for {n} grid points",
                cap.len()
            )));
        }
        if let Some(k) = cap.iter().position(|v| v.is_nan() || *v <= 0.0) {
            return Err(ProfileError::InvalidPath(format!(
                "speed cap {} m/s at point {k} (must be positive; infinite: none)",
                cap[k]
            )));
        }
    }
    let mut prev = 0;
    for &k in &path.rest_points {
        if k <= prev || k >= n - 1 {
            return Err(ProfileError::InvalidPath(format!(
                "rest point {k} is not an increasing inner grid point (0 < k < {})",
                n - 1
            )));
        }
        prev = k;
    }
    Ok(ds)
}

/// A path grid from samples of a curve parameterized by arc length: `f(s)` returns
/// (r(s), r′(s), r″(s)). `t_s` is set to `s` (unit-speed parameterization).
pub fn path_from_fn(
    length_m: f64,
    n_points: usize,
    f: impl Fn(f64) -> ([f64; 3], [f64; 3], [f64; 3]),
) -> Result<PathGrid, ProfileError> {
    if n_points < 2 {
        return Err(ProfileError::InvalidPath(format!(
            "{n_points} grid points (need at least 2)"
        )));
    }
    if !(length_m.is_finite() && length_m > 0.0) {
        return Err(ProfileError::InvalidPath(format!("length {length_m} m")));
    }
    let ds = length_m / (n_points - 1) as f64;
    let mut g = PathGrid {
        length_m,
        s_m: Vec::with_capacity(n_points),
        t_s: Vec::with_capacity(n_points),
        r_m: Vec::with_capacity(n_points),
        tangent: Vec::with_capacity(n_points),
        curvature_per_m: Vec::with_capacity(n_points),
        rest_points: Vec::new(),
        speed_cap_mps: None,
    };
    for k in 0..n_points {
        let s = if k + 1 == n_points {
            length_m
        } else {
            k as f64 * ds
        };
        let (r, t, c) = f(s);
        g.s_m.push(s);
        g.t_s.push(s);
        g.r_m.push(r);
        g.tangent.push(t);
        g.curvature_per_m.push(c);
    }
    validate_path(&g)?;
    Ok(g)
}

/// Straight line from `start` along unit direction `dir` (normalized here) of length
/// `length_m`, sampled at `n_points`.
pub fn straight_line(
    start: [f64; 3],
    dir: [f64; 3],
    length_m: f64,
    n_points: usize,
) -> Result<PathGrid, ProfileError> {
    let dn = (dir[0] * dir[0] + dir[1] * dir[1] + dir[2] * dir[2]).sqrt();
    if !(dn.is_finite() && dn > 0.0) {
        return Err(ProfileError::InvalidPath(format!("direction {dir:?}")));
    }
    let u = dir.map(|x| x / dn);
    path_from_fn(length_m, n_points, |s| {
        (
            [
                start[0] + s * u[0],
                start[1] + s * u[1],
                start[2] + s * u[2],
            ],
            u,
            [0.0; 3],
        )
    })
}

/// Horizontal circular arc of radius `radius_m` about `center`, starting at angle 0
/// (point center + r e_x) and turning counter-clockwise through `length_m / radius_m`
/// radians (may exceed 2π). Curvature vector r″ = −(r − center)/r², magnitude 1/r.
pub fn circular_arc(
    center: [f64; 3],
    radius_m: f64,
    length_m: f64,
    n_points: usize,
) -> Result<PathGrid, ProfileError> {
    if !(radius_m.is_finite() && radius_m > 0.0) {
        return Err(ProfileError::InvalidPath(format!("radius {radius_m} m")));
    }
    path_from_fn(length_m, n_points, |s| {
        let th = s / radius_m;
        let (sn, cs) = th.sin_cos();
        (
            [
                center[0] + radius_m * cs,
                center[1] + radius_m * sn,
                center[2],
            ],
            [-sn, cs, 0.0],
            [-cs / radius_m, -sn / radius_m, 0.0],
        )
    })
}

/// Constant cruise speed `v_mps` with rest at both ends, accelerating and braking at
/// `a_max_mps2` (a trapezoid in s: `b_k = min(v², 2a s_k, 2a (S − s_k))`; a triangle
/// when `S < v²/a`). Only the tangential acceleration is limited; curvature is not
/// checked.
pub fn constant_speed_profile(
    path: &PathGrid,
    v_mps: f64,
    a_max_mps2: f64,
) -> Result<SpeedProfile, ProfileError> {
    validate_path(path)?;
    if !(v_mps.is_finite() && v_mps > 0.0) {
        return Err(ProfileError::InvalidParams(format!(
            "cruise speed {v_mps} m/s"
        )));
    }
    if !(a_max_mps2.is_finite() && a_max_mps2 > 0.0) {
        return Err(ProfileError::InvalidParams(format!(
            "acceleration {a_max_mps2} m/s²"
        )));
    }
    let s0 = path.s_m[0];
    let total = path.s_m[path.s_m.len() - 1] - s0;
    let b: Vec<f64> = path
        .s_m
        .iter()
        .map(|&s| {
            let x = s - s0;
            (v_mps * v_mps)
                .min(2.0 * a_max_mps2 * x)
                .min(2.0 * a_max_mps2 * (total - x))
                .max(0.0)
        })
        .collect();
    SpeedProfile::from_b(&path.s_m, &b)
}

/// Profile from speeds at the grid points (`v.len()` = number of grid points, v ≥ 0,
/// no interval with both ends at rest).
pub fn profile_from_speeds(path: &PathGrid, v_mps: &[f64]) -> Result<SpeedProfile, ProfileError> {
    validate_path(path)?;
    if v_mps.len() != path.s_m.len() {
        return Err(ProfileError::InvalidParams(format!(
            "{} speeds for {} grid points",
            v_mps.len(),
            path.s_m.len()
        )));
    }
    let mut b = Vec::with_capacity(v_mps.len());
    for (k, &v) in v_mps.iter().enumerate() {
        if !(v.is_finite() && v >= 0.0) {
            return Err(ProfileError::InvalidParams(format!("v[{k}] = {v}")));
        }
        b.push(v * v);
    }
    SpeedProfile::from_b(&path.s_m, &b)
}
