//! Speed profiles of a whole mission: the plan's geometric path, re-timed.
//!
//! [`MissionPath`] takes the path of a mission's minimum-snap plan ([`Plan`]): each
//! rest-to-rest move is re-parameterized by arc length and sampled on its own uniform
//! grid (about `N·L_i/L` intervals), the grids are joined into one [`PathGrid`] whose
//! junctions are [`PathGrid::rest_points`] (b = 0), and the plan's hovers are kept as
//! holds between the moves.
//!
//! [`MissionPath::fly`] turns a [`SpeedProfile`] on that grid into the states a flight
//! controller would follow, sampled at `t_k = k·Δt` (the mission's Δt):
//!
//! 1. per move, the time law `s(t)` of the profile (constant s̈ on every interval, the
//!    exact law of the SOCP's `b_{k+1} − b_k = 2a_kΔs_k`);
//! 2. smoothing: `s(t)` (padded with rest before and after) is filtered by four centred
//!    moving averages of width ≈ `smoothing_s/4` — a cubic B-spline kernel of support
//!    ≈ `smoothing_s`. s̈ becomes C², so jerk and snap are finite; a positive kernel
//!    never raises the largest ṡ or |s̈|; the move keeps rest at both ends and lasts
//!    `smoothing_s` longer;
//! 3. position `p_k = r(s_k)` from the plan's polynomial (arc length → trajectory time by
//!    [`Path::t_at_s`]), and v, a, jerk, snap by central differences of `p` at Δt (the
//!    chain rule through s(t), evaluated numerically; rounding error ≲ 1e-3 m/s⁴ on
//!    km-sized missions).
//!
//! [`optimize`] then runs the full nonlinear simulation ([`evaluate_states`]: flatness,
//! rotor model, the paper's electrical model eq. 1–15) as the SCP's "true charge"
//! ([`min_charge_scp`]), with the baselines on the same path: the best constant cruise
//! speed (a sweep), the time-optimal profile and the mission's own allocation.

use rayon::prelude::*;

use super::scp::{
    ChargeEval, ConvergenceReason, ScpIteration, ScpOptions, ScpStatus, VoltageLimit,
};
use super::{min_charge_scp, time_optimal, ProfileError, ProfileParams, SpeedProfile};
use crate::check::{
    evaluate_states, evaluate_with, CheckError, CheckOptions, CheckResult, EffectiveLimits, Plan,
    PlanPiece,
};
use crate::flatness::{DragModel, GRAVITY_M_S2};
use crate::mission::Mission;
use crate::progress::{Counter, NoProgress, Progress};
use crate::trajectory::{Path, PathGrid, State, Trajectory};
use crate::vehicle::FlightVehicle;

/// Default support of the smoothing kernel of [`MissionPath::fly`], s.
pub const DEFAULT_SMOOTHING_S: f64 = 0.5;
/// Fraction of the acceleration and tilt limits the profile is planned to (the
/// smoothed, simulated flight is checked against the full limits).
pub const LIMIT_FRACTION: f64 = 0.9;

#[derive(Debug, Clone)]
enum Item {
    Move {
        traj: Trajectory,
        length_m: f64,
        /// Global index of the move's first grid point.
        first: usize,
        /// Intervals of the move.
        n_int: usize,
        /// Arc length at the move's start, m.
        s0_m: f64,
    },
    Hold {
        position_m: [f64; 3],
        duration_s: f64,
    },
}

/// The geometric path of a mission's plan on a speed-profile grid (see the module docs).
#[derive(Debug, Clone)]
pub struct MissionPath {
    items: Vec<Item>,
    grid: PathGrid,
}

/// A profile flown: states at `t_k = k·Δt` and where on the grid each one is.
#[derive(Debug, Clone)]
pub struct Flight {
    /// Kinematic states, one per sample.
    pub states: Vec<State>,
    /// Duration (samples − 1)·Δt, s.
    pub duration_s: f64,
    /// Arc length along the whole path at each sample, m.
    pub s_m: Vec<f64>,
    /// Grid interval of each sample (`None` while holding).
    pub interval: Vec<Option<usize>>,
}

impl MissionPath {
    /// Grid of about `n_points` points over the moves of `plan` (at least two intervals
    /// per move). Errors if `n_points` is below `2·moves + 1`.
    pub fn new(plan: &Plan, n_points: usize) -> Result<Self, ProfileError> {
        Self::build(plan, n_points, None)
    }

    /// The path whose grid has exactly the arc lengths `s_m` (as a `profile.csv` of
    /// this mission lists them): the intervals of each move are counted from `s_m`.
    pub fn matching(plan: &Plan, s_m: &[f64]) -> Result<Self, ProfileError> {
        Self::build(plan, s_m.len(), Some(s_m))
    }

    fn build(plan: &Plan, n_points: usize, s_given: Option<&[f64]>) -> Result<Self, ProfileError> {
        let pieces = plan.pieces();
        let moves: Vec<(&Trajectory, f64)> = pieces
            .iter()
            .filter_map(|p| match p {
                PlanPiece::Move(t) => Some((*t, Path::new(t, 256).length_m())),
                PlanPiece::Hold { .. } => None,
            })
            .collect();
        let total: f64 = moves.iter().map(|m| m.1).sum();
        let mut grid = PathGrid {
            length_m: total,
            s_m: Vec::new(),
            t_s: Vec::new(),
            r_m: Vec::new(),
            tangent: Vec::new(),
            curvature_per_m: Vec::new(),
            rest_points: Vec::new(),
        };
        let mut items = Vec::new();
        if moves.is_empty() {
            for p in &pieces {
                if let PlanPiece::Hold {
                    position_m,
                    duration_s,
                } = *p
                {
                    items.push(Item::Hold {
                        position_m,
                        duration_s,
                    });
                }
            }
            return Ok(Self { items, grid });
        }
        let need = 2 * moves.len() + 1;
        if n_points < need {
            return Err(ProfileError::InvalidParams(format!(
                "grid of {n_points} points is too coarse: the path has {} moves and needs at \
                 least {need} points (two intervals per move)",
                moves.len()
            )));
        }
        if !(total.is_finite() && total > 0.0) {
            return Err(ProfileError::InvalidPath(format!("path length {total} m")));
        }
        let n_int_total = (n_points - 1) as f64;
        let mut s0 = 0.0;
        for p in &pieces {
            match *p {
                PlanPiece::Hold {
                    position_m,
                    duration_s,
                } => items.push(Item::Hold {
                    position_m,
                    duration_s,
                }),
                PlanPiece::Move(traj) => {
                    let path = Path::new(traj, 256);
                    let len = path.length_m();
                    let n_int = match s_given {
                        None => ((n_int_total * len / total).round() as usize).max(2),
                        Some(sg) => {
                            let tol = 1e-6 * total.max(1.0);
                            sg.iter()
                                .filter(|&&x| x > s0 + tol && x < s0 + len - tol)
                                .count()
                                + 1
                        }
                    };
                    let ds = len / n_int as f64;
                    let first = if grid.s_m.is_empty() {
                        0
                    } else {
                        grid.s_m.len() - 1
                    };
                    for j in 0..=n_int {
                        let sl = if j == n_int { len } else { j as f64 * ds };
                        let pt = path.point_with_rest_offset(sl, 0.5 * ds);
                        if j == 0 && first > 0 {
                            // The junction: the outgoing move's geometry, at rest.
                            grid.tangent[first] = pt.tangent;
                            grid.curvature_per_m[first] = pt.curvature_per_m;
                            grid.rest_points.push(first);
                            continue;
                        }
                        grid.s_m.push(if j == n_int { s0 + len } else { s0 + sl });
                        grid.t_s.push(pt.t_s);
                        grid.r_m.push(pt.r_m);
                        grid.tangent.push(pt.tangent);
                        grid.curvature_per_m.push(pt.curvature_per_m);
                    }
                    items.push(Item::Move {
                        traj: traj.clone(),
                        length_m: len,
                        first,
                        n_int,
                        s0_m: s0,
                    });
                    s0 += len;
                }
            }
        }
        grid.length_m = s0;
        super::validate_path(&grid)?;
        Ok(Self { items, grid })
    }

    /// The speed-profile grid (empty when the mission has no move, e.g. a hover).
    pub fn grid(&self) -> &PathGrid {
        &self.grid
    }

    /// Whether the mission moves at all.
    pub fn has_moves(&self) -> bool {
        self.items.iter().any(|i| matches!(i, Item::Move { .. }))
    }

    /// Number of rest-to-rest moves.
    pub fn n_moves(&self) -> usize {
        self.items
            .iter()
            .filter(|i| matches!(i, Item::Move { .. }))
            .count()
    }

    /// Time of a flight with moves of `move_times_s` (unsmoothed) as [`Self::fly`]
    /// samples it: the moves rounded up to whole steps plus the smoothing, the holds
    /// rounded to whole steps, s.
    pub fn flight_time_s(&self, move_times_s: &[f64], dt_s: f64, smoothing_s: f64) -> f64 {
        let r2 = 2 * 4 * smoothing_half(smoothing_s, dt_s);
        let mut k = 0usize;
        let mut steps = 0usize;
        for it in &self.items {
            match it {
                Item::Move { .. } => {
                    let t = move_times_s.get(k).copied().unwrap_or(0.0);
                    steps += (t / dt_s - 1e-9).ceil().max(1.0) as usize + r2;
                    k += 1;
                }
                Item::Hold { duration_s, .. } => steps += (duration_s / dt_s).round() as usize,
            }
        }
        steps as f64 * dt_s
    }

    /// Unsmoothed time of each move under `prof`, s.
    pub fn move_times_s(&self, prof: &SpeedProfile) -> Vec<f64> {
        self.items
            .iter()
            .filter_map(|it| match it {
                Item::Move { first, n_int, .. } => Some(prof.t_s[first + n_int] - prof.t_s[*first]),
                Item::Hold { .. } => None,
            })
            .collect()
    }

    /// Upper bound of the time the holds, smoothing and step rounding add to the moves'
    /// own time, s.
    pub fn overhead_s(&self, dt_s: f64, smoothing_s: f64) -> f64 {
        let zeros = vec![0.0; self.n_moves()];
        self.flight_time_s(&zeros, dt_s, smoothing_s)
    }

    /// Flies `prof` (on [`Self::grid`]) at steps of `dt_s` (see the module docs).
    pub fn fly(
        &self,
        prof: &SpeedProfile,
        dt_s: f64,
        smoothing_s: f64,
    ) -> Result<Flight, ProfileError> {
        if !(dt_s.is_finite() && dt_s > 0.0 && smoothing_s.is_finite() && smoothing_s >= 0.0) {
            return Err(ProfileError::InvalidParams(format!(
                "time step {dt_s} s, smoothing {smoothing_s} s"
            )));
        }
        if self.has_moves() && prof.s_m.len() != self.grid.s_m.len() {
            return Err(ProfileError::InvalidParams(format!(
                "profile has {} points, the path grid {}",
                prof.s_m.len(),
                self.grid.s_m.len()
            )));
        }
        let r = smoothing_half(smoothing_s, dt_s);
        let mut p_all: Vec<[f64; 3]> = Vec::new();
        let mut s_all: Vec<f64> = Vec::new();
        let mut iv_all: Vec<Option<usize>> = Vec::new();
        let mut last = None;
        for it in &self.items {
            match it {
                Item::Hold {
                    position_m,
                    duration_s,
                } => {
                    let n = (duration_s / dt_s).round() as usize;
                    let s = s_all.last().copied().unwrap_or(0.0);
                    for _ in 0..n {
                        p_all.push(*position_m);
                        s_all.push(s);
                        iv_all.push(None);
                    }
                    last = Some((*position_m, s, None));
                }
                Item::Move {
                    traj,
                    length_m,
                    first,
                    n_int,
                    s0_m,
                } => {
                    let (first, n_int) = (*first, *n_int);
                    let s_loc: Vec<f64> = self.grid.s_m[first..=first + n_int]
                        .iter()
                        .map(|s| s - s0_m)
                        .collect();
                    let mut b = prof.b[first..=first + n_int].to_vec();
                    b[0] = 0.0;
                    b[n_int] = 0.0;
                    let law = TimeLaw::new(&s_loc, &b, first)?;
                    let ss = law.smoothed(dt_s, r, *length_m);
                    let path = Path::new(traj, 4 * n_int.max(64));
                    let body = &ss[..ss.len() - 1];
                    let pos: Vec<[f64; 3]> = body
                        .par_iter()
                        .with_min_len(512)
                        .map(|&s| traj.eval(path.t_at_s(s)).p)
                        .collect();
                    p_all.extend(pos);
                    for &s in body {
                        let j = s_loc.partition_point(|&x| x <= s).clamp(1, n_int) - 1;
                        s_all.push(s0_m + s);
                        iv_all.push(Some(first + j));
                    }
                    let end = traj.eval(traj.duration()).p;
                    last = Some((end, s0_m + length_m, Some(first + n_int - 1)));
                }
            }
        }
        if let Some((p, s, iv)) = last {
            p_all.push(p);
            s_all.push(s);
            iv_all.push(iv);
        }
        let n = p_all.len();
        if n == 0 {
            return Err(ProfileError::InvalidPath(
                "the mission has no samples".into(),
            ));
        }
        let p0 = p_all[0];
        let rel: Vec<[f64; 3]> = p_all
            .iter()
            .map(|p| [p[0] - p0[0], p[1] - p0[1], p[2] - p0[2]])
            .collect();
        let at = |k: isize| rel[k.clamp(0, n as isize - 1) as usize];
        let h = dt_s;
        let states = (0..n)
            .map(|k| {
                let k = k as isize;
                let (m2, m1, c, p1, p2) = (at(k - 2), at(k - 1), at(k), at(k + 1), at(k + 2));
                let f = |g: &dyn Fn(usize) -> f64| -> [f64; 3] { [g(0), g(1), g(2)] };
                State {
                    p: p_all[k as usize],
                    v: f(&|i| (p1[i] - m1[i]) / (2.0 * h)),
                    a: f(&|i| (p1[i] - 2.0 * c[i] + m1[i]) / (h * h)),
                    j: f(&|i| (p2[i] - 2.0 * p1[i] + 2.0 * m1[i] - m2[i]) / (2.0 * h * h * h)),
                    s: f(&|i| {
                        (p2[i] - 4.0 * p1[i] + 6.0 * c[i] - 4.0 * m1[i] + m2[i]) / (h * h * h * h)
                    }),
                }
            })
            .collect();
        Ok(Flight {
            states,
            duration_s: (n - 1) as f64 * dt_s,
            s_m: s_all,
            interval: iv_all,
        })
    }
}

/// Half-width r (samples) of each of the four moving averages (width 2r+1) for a kernel
/// support of about `smoothing_s`.
fn smoothing_half(smoothing_s: f64, dt_s: f64) -> usize {
    ((smoothing_s / (4.0 * dt_s) - 1.0) / 2.0).round().max(0.0) as usize
}

/// The time law s(t) of a profile with constant s̈ per interval, on one move.
struct TimeLaw {
    s: Vec<f64>,
    v: Vec<f64>,
    a: Vec<f64>,
    t: Vec<f64>,
}

impl TimeLaw {
    fn new(s: &[f64], b: &[f64], first: usize) -> Result<Self, ProfileError> {
        let n = s.len();
        let v: Vec<f64> = b.iter().map(|x| x.max(0.0).sqrt()).collect();
        let mut t = vec![0.0];
        let mut a = Vec::with_capacity(n - 1);
        for k in 0..n - 1 {
            let ds = s[k + 1] - s[k];
            let vs = v[k] + v[k + 1];
            if vs <= 0.0 {
                return Err(ProfileError::Stationary {
                    interval: first + k,
                });
            }
            a.push((v[k + 1] * v[k + 1] - v[k] * v[k]) / (2.0 * ds));
            t.push(t[k] + 2.0 * ds / vs);
        }
        Ok(Self {
            s: s.to_vec(),
            v,
            a,
            t,
        })
    }

    fn at(&self, t: f64) -> f64 {
        let n = self.t.len();
        if t <= 0.0 {
            return 0.0;
        }
        if t >= self.t[n - 1] {
            return self.s[n - 1];
        }
        let k = self.t.partition_point(|&x| x <= t).clamp(1, n - 1) - 1;
        let tau = t - self.t[k];
        (self.s[k] + self.v[k] * tau + 0.5 * self.a[k] * tau * tau).clamp(self.s[k], self.s[k + 1])
    }

    /// s at steps of `dt` from rest (s = 0) to rest (s = L), smoothed by four moving
    /// averages of half-width `r`: `ceil(T/dt) + 8r + 1` values, first 0, last L.
    fn smoothed(&self, dt: f64, r: usize, len: f64) -> Vec<f64> {
        let total = self.t[self.t.len() - 1];
        let n_t = (total / dt - 1e-9).ceil().max(1.0) as usize;
        let pad = 4 * r;
        let m = n_t + 2 * pad + 1;
        let mut x: Vec<f64> = (0..m)
            .map(|i| self.at((i as f64 - pad as f64) * dt))
            .collect();
        if r > 0 {
            let w = 2 * r + 1;
            let mut y = vec![0.0; m];
            for _ in 0..4 {
                // Centred moving average with constant extension at both ends.
                let get = |i: isize| x[i.clamp(0, m as isize - 1) as usize];
                let mut acc: f64 = (-(r as isize)..=r as isize).map(get).sum();
                for (i, yi) in y.iter_mut().enumerate() {
                    *yi = acc / w as f64;
                    let i = i as isize;
                    acc += get(i + r as isize + 1) - get(i - r as isize);
                }
                std::mem::swap(&mut x, &mut y);
            }
        }
        x[0] = 0.0;
        x[m - 1] = len;
        for v in x.iter_mut() {
            *v = v.clamp(0.0, len);
        }
        x
    }
}

/// What to optimize.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Objective {
    /// Least consumed charge (the SCP).
    Charge,
    /// Least time (one SOCP).
    Time,
}

/// Options of [`optimize`].
#[derive(Debug, Clone, PartialEq)]
pub struct OptimizeOptions {
    /// What to minimize.
    pub objective: Objective,
    /// Total flight time limit (holds included), s.
    pub deadline_s: Option<f64>,
    /// Grid points over the whole path.
    pub grid_points: usize,
    /// Smoothing kernel support, s (see [`MissionPath::fly`]).
    pub smoothing_s: f64,
    /// Speeds of the constant-speed sweep (evenly from 2 m/s to the speed limit, then
    /// a golden-section refinement around the best).
    pub sweep_points: usize,
    /// SCP iteration limit.
    pub max_iterations: usize,
    /// SCP relative charge tolerance.
    pub rel_tol: f64,
}

impl Default for OptimizeOptions {
    fn default() -> Self {
        Self {
            objective: Objective::Charge,
            deadline_s: None,
            grid_points: 500,
            smoothing_s: DEFAULT_SMOOTHING_S,
            sweep_points: 12,
            max_iterations: 30,
            rel_tol: 1e-4,
        }
    }
}

/// Errors of [`optimize`].
#[derive(Debug, thiserror::Error)]
pub enum OptimizeError {
    /// A bad request or a programme that cannot be solved.
    #[error("{0}")]
    Profile(#[from] ProfileError),
    /// The simulation refused its inputs.
    #[error(transparent)]
    Check(#[from] CheckError),
    /// A request that cannot be met (e.g. a deadline shorter than the time-optimal
    /// flight).
    #[error("{0}")]
    Request(String),
}

/// A profile and its full simulation.
#[derive(Debug, Clone)]
pub struct Candidate {
    /// The speed profile on the path grid.
    pub profile: SpeedProfile,
    /// The flight flown.
    pub flight: Flight,
    /// The full simulation of that flight.
    pub result: CheckResult,
}

/// How [`optimize`] ended.
#[derive(Debug, Clone, PartialEq)]
pub enum OptimizeStatus {
    /// The SCP converged to a flyable profile.
    Converged(ConvergenceReason),
    /// The SCP's iteration limit; the best flyable profile found is returned.
    MaxIterations,
    /// The time-optimal profile (objective `time`).
    TimeOptimal,
    /// Nothing to optimize (the mission does not move).
    NoPath,
    /// No flyable profile was found: the constraint, where, and why.
    Infeasible {
        /// The violated constraint of the simulation.
        constraint: String,
        /// When (first violation, or the worst point), s.
        t_s: f64,
        /// Where, m.
        position_m: [f64; 3],
        /// Explanation.
        detail: String,
    },
}

impl OptimizeStatus {
    /// Short name for summaries.
    pub fn name(&self) -> String {
        match self {
            Self::Converged(r) => format!("converged ({})", reason_name(*r)),
            Self::MaxIterations => "max_iterations".into(),
            Self::TimeOptimal => "time_optimal".into(),
            Self::NoPath => "no_path".into(),
            Self::Infeasible { .. } => "infeasible".into(),
        }
    }
}

fn reason_name(r: ConvergenceReason) -> &'static str {
    match r {
        ConvergenceReason::ChargeChange => "charge change below tolerance",
        ConvergenceReason::ModelStationary => "model predicts no decrease",
        ConvergenceReason::TrustRegion => "trust region collapsed",
    }
}

/// The best constant cruise speed and its flight, if any profile met the request.
pub type BestConstant = Option<(f64, Candidate)>;

/// One speed of the constant-cruise sweep.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct SweepPoint {
    /// Cruise speed cap, m/s.
    pub speed_mps: f64,
    /// Simulated charge, Ah.
    pub charge_ah: f64,
    /// Simulated flight time, s.
    pub flight_time_s: f64,
    /// Whether the simulation's constraints all hold.
    pub feasible: bool,
}

/// Everything [`optimize`] found.
#[derive(Debug, Clone)]
pub struct OptimizeResult {
    /// How it ended.
    pub status: OptimizeStatus,
    /// The optimized profile (or, when infeasible, the least-violating one found).
    pub optimized: Option<Candidate>,
    /// Time-optimal profile.
    pub time_optimal: Option<Candidate>,
    /// Best constant cruise speed and its profile.
    pub best_constant: Option<(f64, Candidate)>,
    /// The sweep behind it.
    pub sweep: Vec<SweepPoint>,
    /// The mission's own plan (`check`'s default allocation).
    pub default_allocation: CheckResult,
    /// SCP log.
    pub log: Vec<ScpIteration>,
    /// Charge of the SCP's starting profile, Ah.
    pub scp_initial_charge_ah: Option<f64>,
    /// The path.
    pub path: MissionPath,
    /// The limits the simulation applied.
    pub limits: EffectiveLimits,
}

/// Profile limits from the mission's effective limits (acceleration and tilt at
/// [`LIMIT_FRACTION`]); drag from a quadratic drag model.
pub fn profile_params(
    mission: &Mission,
    vehicle: &FlightVehicle,
    limits: &EffectiveLimits,
) -> ProfileParams {
    let mass = vehicle.airframe.mass_kg + mission.file.payload_mass_kg;
    let rho = mission.environment.rho_kg_m3;
    let drag = match vehicle.airframe.drag {
        DragModel::Quadratic { cd_area_m2 } => 0.5 * rho * cd_area_m2,
        _ => 0.0,
    };
    ProfileParams {
        drag_kg_per_m: drag,
        v_max_mps: Some(limits.max_speed_mps * (1.0 - 1e-4)),
        a_max_mps2: Some(limits.max_accel_mps2 * LIMIT_FRACTION),
        tilt_max_rad: Some((limits.max_tilt_deg * LIMIT_FRACTION).to_radians()),
        ..ProfileParams::new(mass)
    }
}

/// Flies profiles through the full simulation.
pub struct Simulator<'a> {
    /// The mission.
    pub mission: &'a Mission,
    /// The vehicle.
    pub vehicle: &'a FlightVehicle,
    /// The path.
    pub path: &'a MissionPath,
    /// Smoothing kernel support, s.
    pub smoothing_s: f64,
    mass_kg: f64,
    cd_area_m2: f64,
}

impl<'a> Simulator<'a> {
    /// A simulator of `mission` on `vehicle` along `path`.
    pub fn new(
        mission: &'a Mission,
        vehicle: &'a FlightVehicle,
        path: &'a MissionPath,
        smoothing_s: f64,
    ) -> Self {
        Self {
            mission,
            vehicle,
            path,
            smoothing_s,
            mass_kg: vehicle.airframe.mass_kg + mission.file.payload_mass_kg,
            cd_area_m2: match vehicle.airframe.drag {
                DragModel::Quadratic { cd_area_m2 } => cd_area_m2,
                _ => 0.0,
            },
        }
    }

    /// Flies `prof` and simulates it ([`evaluate_states`]).
    pub fn run(&self, prof: &SpeedProfile) -> Result<Candidate, OptimizeError> {
        let flight = self.path.fly(prof, self.mission.dt_s, self.smoothing_s)?;
        let result = evaluate_states(
            self.mission,
            self.vehicle,
            &CheckOptions::default(),
            &flight.states,
            flight.duration_s,
        )?;
        Ok(Candidate {
            profile: prof.clone(),
            flight,
            result,
        })
    }

    /// Shaft power of steady flight along unit direction `dir` at ground speed `v`
    /// (the rotor model's level-flight power at the airspeed, plus the climb power
    /// m g v_z), W; floored at a fifth of the hover power.
    fn power_w(&self, v: f64, dir: [f64; 3]) -> f64 {
        let env = &self.mission.environment;
        let w = env.wind_m_s;
        let air = [v * dir[0] - w[0], v * dir[1] - w[1], v * dir[2] - w[2]];
        let va = (air[0] * air[0] + air[1] * air[1] + air[2] * air[2]).sqrt();
        let level = |va: f64| {
            self.vehicle
                .rotor
                .level_flight_power_w(self.mass_kg, self.cd_area_m2, env.rho_kg_m3, va, 4)
                .unwrap_or(f64::NAN)
        };
        let p = level(va) + self.mass_kg * GRAVITY_M_S2 * v * dir[2];
        p.max(0.2 * level(0.0))
    }

    /// The SCP's view of a simulated candidate: charge, feasibility, and per interval
    /// the mean simulated battery current, its slope ∂I/∂b from the power curve
    /// (`I · (∂P/∂b)/P`, the electrical efficiency and voltage held at their simulated
    /// values) and the lowest terminal voltage.
    pub fn charge_eval(&self, c: &Candidate) -> ChargeEval {
        let n_int = c.profile.s_m.len() - 1;
        let tr = &c.result.trace;
        let mut sum = vec![0.0; n_int];
        let mut cnt = vec![0usize; n_int];
        let mut vmin = vec![f64::INFINITY; n_int];
        for k in 0..tr.len() {
            let row = tr.input_row[k];
            if let Some(Some(j)) = c.flight.interval.get(row) {
                sum[*j] += tr.i_b[k];
                cnt[*j] += 1;
                vmin[*j] = vmin[*j].min(tr.v_b[k]);
            }
        }
        // Intervals without a sample (finer than v·Δt) take the previous interval's
        // value (the first one's for a leading gap).
        let fill = |x: &mut [f64], have: &dyn Fn(usize) -> bool, dflt: f64| {
            let first = (0..x.len()).find(|&j| have(j));
            let mut lastv = first.map_or(dflt, |j| x[j]);
            for (j, xj) in x.iter_mut().enumerate() {
                if have(j) {
                    lastv = *xj;
                } else {
                    *xj = lastv;
                }
            }
        };
        let mut cur: Vec<f64> = (0..n_int)
            .map(|j| {
                if cnt[j] > 0 {
                    sum[j] / cnt[j] as f64
                } else {
                    f64::NAN
                }
            })
            .collect();
        let s = &c.result.summary;
        fill(&mut cur, &|j| cnt[j] > 0, s.i_b_mean_a);
        fill(&mut vmin, &|j| cnt[j] > 0, s.v_b_min_v);
        let vbar = c.profile.interval_speeds_mps();
        let grid = self.path.grid();
        let di: Vec<f64> = (0..n_int)
            .map(|j| {
                let dir = grid.tangent[j];
                let v = vbar[j].max(0.05);
                let h = 1e-3 * v.max(0.1);
                let p = self.power_w(v, dir);
                let dp_dv = (self.power_w(v + h, dir) - self.power_w(v - h, dir)) / (2.0 * h);
                let r = cur[j] * dp_dv / (2.0 * v) / p;
                if r.is_finite() {
                    r
                } else {
                    0.0
                }
            })
            .collect();
        let violation = c
            .result
            .constraints
            .iter()
            .filter(|x| !x.satisfied)
            .map(|x| (-x.margin).max(0.0) / x.limit.abs().max(1e-3))
            .sum::<f64>()
            + if c.result.feasible { 0.0 } else { 1e-9 };
        ChargeEval {
            charge_ah: s.charge_ah,
            feasible: c.result.feasible,
            v_b_min_v: s.v_b_min_v,
            interval_current_a: cur,
            interval_dcurrent_db: di,
            interval_v_b_min_v: vmin,
            violation,
        }
    }
}

fn better(a: &Candidate, b: &Candidate, sim: &Simulator<'_>) -> bool {
    match (a.result.feasible, b.result.feasible) {
        (true, false) => true,
        (false, true) => false,
        (true, true) => a.result.summary.charge_ah < b.result.summary.charge_ah,
        (false, false) => sim.charge_eval(a).violation < sim.charge_eval(b).violation,
    }
}

/// The best constant cruise speed: the time-optimal profile under a speed cap v (so
/// accelerations, turns and the tilt limit are respected) for `n_speeds` speeds evenly
/// from 2 m/s to the speed limit, then four golden-section steps around the best;
/// "best" = least charge among the flyable, else the least violation.
pub fn constant_speed_sweep(
    sim: &Simulator<'_>,
    params: &ProfileParams,
    n_speeds: usize,
    deadline_s: Option<f64>,
) -> Result<(Vec<SweepPoint>, BestConstant), OptimizeError> {
    constant_speed_sweep_observed(sim, params, n_speeds, deadline_s, &NoProgress)
}

/// [`constant_speed_sweep`], reporting the speeds flown to `progress` (stage
/// [`SWEEP_STAGE`]; the total counts the golden-section steps, skipped when no speed is
/// flyable).
pub fn constant_speed_sweep_observed(
    sim: &Simulator<'_>,
    params: &ProfileParams,
    n_speeds: usize,
    deadline_s: Option<f64>,
    progress: &dyn Progress,
) -> Result<(Vec<SweepPoint>, BestConstant), OptimizeError> {
    let count = Counter::new(
        progress,
        SWEEP_STAGE,
        (n_speeds.max(2) + 2 * GOLDEN_STEPS) as u64,
    );
    let vmax = params.v_max_mps.unwrap_or(15.0);
    let grid = sim.path.grid();
    let mut pts = Vec::new();
    let mut best: Option<(f64, Candidate)> = None;
    // Speeds are flown in parallel (rayon), results kept in speed order: deterministic.
    let fly = |v: f64| -> Result<Candidate, OptimizeError> {
        let p = ProfileParams {
            v_max_mps: Some(v),
            ..*params
        };
        let prof = time_optimal(grid, &p)?;
        let c = sim.run(&prof);
        count.add(1);
        c
    };
    let take = |vs: &[f64],
                pts: &mut Vec<SweepPoint>,
                best: &mut Option<(f64, Candidate)>|
     -> Result<Vec<SweepPoint>, OptimizeError> {
        let cs: Vec<Candidate> = vs.par_iter().map(|&v| fly(v)).collect::<Result<_, _>>()?;
        let mut new = Vec::with_capacity(vs.len());
        for (&v, c) in vs.iter().zip(cs) {
            let ft = c.result.summary.flight_time_s;
            let meets = deadline_s.is_none_or(|d| ft <= d);
            let sp = SweepPoint {
                speed_mps: v,
                charge_ah: c.result.summary.charge_ah,
                flight_time_s: ft,
                feasible: c.result.feasible,
            };
            pts.push(sp);
            new.push(sp);
            if meets && best.as_ref().is_none_or(|(_, b)| better(&c, b, sim)) {
                *best = Some((v, c));
            }
        }
        Ok(new)
    };
    let v_lo = 2.0f64.min(vmax);
    let n = n_speeds.max(2);
    let step = (vmax - v_lo) / (n - 1) as f64;
    let speeds: Vec<f64> = (0..n)
        .map(|i| {
            if i + 1 == n {
                vmax
            } else {
                v_lo + i as f64 * step
            }
        })
        .collect();
    take(&speeds, &mut pts, &mut best)?;
    if let Some(vb) = best.as_ref().map(|(v, _)| *v) {
        let (mut lo, mut hi) = ((vb - step).max(1.0), (vb + step).min(vmax));
        let g = 0.5 * (5f64.sqrt() - 1.0);
        for _ in 0..GOLDEN_STEPS {
            let c1 = hi - g * (hi - lo);
            let c2 = lo + g * (hi - lo);
            let q = take(&[c1, c2], &mut pts, &mut best)?;
            let key = |p: SweepPoint| {
                if p.feasible {
                    p.charge_ah
                } else {
                    f64::INFINITY
                }
            };
            if key(q[0]) <= key(q[1]) {
                hi = c2;
            } else {
                lo = c1;
            }
        }
    }
    count.finish();
    pts.sort_by(|a, b| a.speed_mps.total_cmp(&b.speed_mps));
    Ok((pts, best))
}

/// Golden-section steps of the constant-speed sweep (two speeds each).
const GOLDEN_STEPS: usize = 4;

/// Progress stage of the constant-speed sweep (speeds flown).
pub const SWEEP_STAGE: &str = "constant-speed sweep";
/// Progress stage of the time-optimal profile (solve and flight: one unit).
pub const TIME_OPTIMAL_STAGE: &str = "time-optimal profile";
/// Progress stage of the SCP (simulated candidates, up to the iteration limit).
pub const SCP_STAGE: &str = "SCP iterations";

/// Largest `--grid` (points over the whole path) [`optimize`] accepts. Every SOCP (the
/// time-optimal one, the sweep's 20, up to 30 SCP subproblems) grows with the grid;
/// `figure8 --grid 100000` ran for more than 10 min at 2.1 GB (issue #15) and was killed.
/// 20 000 points are 40 times the default 500.
pub const MAX_GRID_POINTS: usize = 20_000;

/// Optimizes the speed profile of `mission` on `vehicle` along its plan's path (see
/// the module docs).
pub fn optimize(
    mission: &Mission,
    vehicle: &FlightVehicle,
    opts: &OptimizeOptions,
) -> Result<OptimizeResult, OptimizeError> {
    optimize_observed(mission, vehicle, opts, &NoProgress)
}

/// [`optimize`], reporting its stages to `progress`: [`TIME_OPTIMAL_STAGE`],
/// [`SWEEP_STAGE`], [`SCP_STAGE`]. No result depends on `progress`.
pub fn optimize_observed(
    mission: &Mission,
    vehicle: &FlightVehicle,
    opts: &OptimizeOptions,
    progress: &dyn Progress,
) -> Result<OptimizeResult, OptimizeError> {
    if opts.grid_points > MAX_GRID_POINTS {
        return Err(ProfileError::InvalidParams(format!(
            "grid of {} points: the limit is {MAX_GRID_POINTS}",
            opts.grid_points
        ))
        .into());
    }
    let limits = EffectiveLimits::resolve(mission, vehicle);
    let default_allocation = evaluate_with(mission, vehicle, &CheckOptions::default())?;
    let plan = Plan::build(mission, limits.planning_accel_mps2).map_err(|source| {
        CheckError::Trajectory {
            file: mission.path.clone(),
            source,
        }
    })?;
    if opts.grid_points < 2 {
        return Err(ProfileError::InvalidParams(format!(
            "grid of {} points: at least 2 are needed",
            opts.grid_points
        ))
        .into());
    }
    let path = MissionPath::new(&plan, opts.grid_points)?;
    let dt = mission.dt_s;
    let mut out = OptimizeResult {
        status: OptimizeStatus::NoPath,
        optimized: None,
        time_optimal: None,
        best_constant: None,
        sweep: Vec::new(),
        default_allocation,
        log: Vec::new(),
        scp_initial_charge_ah: None,
        path: path.clone(),
        limits,
    };
    let sim = Simulator::new(mission, vehicle, &path, opts.smoothing_s);
    let params = profile_params(mission, vehicle, &limits);
    if !path.has_moves() {
        let c = sim.run(&SpeedProfile {
            s_m: vec![],
            b: vec![],
            v_mps: vec![],
            a_mps2: vec![],
            t_s: vec![],
            total_time_s: 0.0,
        })?;
        if let Some(d) = opts.deadline_s {
            if c.flight.duration_s > d {
                return Err(OptimizeError::Request(format!(
                    "deadline {d} s is shorter than the mission's hover time {:.2} s",
                    c.flight.duration_s
                )));
            }
        }
        out.status = status_of(&c, OptimizeStatus::NoPath);
        out.optimized = Some(c);
        return Ok(out);
    }
    let grid = path.grid();
    // Time-optimal.
    let t_count = Counter::new(progress, TIME_OPTIMAL_STAGE, 1);
    let t_opt = time_optimal(grid, &params)?;
    let overhead = path.overhead_s(dt, opts.smoothing_s);
    let t_opt_flight = path.flight_time_s(&path.move_times_s(&t_opt), dt, opts.smoothing_s);
    let socp_deadline = match opts.deadline_s {
        Some(d) => {
            if !(d.is_finite() && d > 0.0) {
                return Err(OptimizeError::Request(format!("deadline {d} s")));
            }
            if d < t_opt_flight {
                return Err(OptimizeError::Request(format!(
                    "deadline {d} s is shorter than the time-optimal flight {t_opt_flight:.2} s \
                     (moves {:.2} s, holds, smoothing and step rounding {overhead:.2} s): no \
                     profile can meet it",
                    t_opt.total_time_s
                )));
            }
            // The moves' own time; one step of rounding per move kept in reserve.
            Some(d - overhead - dt * path.n_moves() as f64)
        }
        None => None,
    };
    let c_topt = sim.run(&t_opt)?;
    t_count.finish();
    out.time_optimal = Some(c_topt.clone());
    if opts.objective == Objective::Time {
        out.status = status_of(&c_topt, OptimizeStatus::TimeOptimal);
        out.optimized = Some(c_topt);
        return Ok(out);
    }
    let (sweep, best) =
        constant_speed_sweep_observed(&sim, &params, opts.sweep_points, opts.deadline_s, progress)?;
    out.sweep = sweep;
    out.best_constant = best.clone();
    // SCP from the best constant speed (so it can only improve on it), or from the
    // time-optimal profile (under the deadline).
    let initial = match &best {
        Some((_, c)) if socp_deadline.is_none_or(|d| c.profile.total_time_s <= d) => {
            c.profile.clone()
        }
        _ => t_opt.clone(),
    };
    let pt = &vehicle.vehicle.powertrain;
    let bp = &pt.battery.params;
    let capacity_ah = bp.capacity_as / 3600.0;
    let scp_opts = ScpOptions {
        max_iterations: opts.max_iterations,
        rel_tol: opts.rel_tol,
        deadline_s: socp_deadline,
        initial: Some(initial),
        voltage: Some(VoltageLimit {
            v_cutoff_v: limits.v_cutoff_v,
            r_eff_ohm: bp.r0_ohm + bp.rs_ohm + bp.rl_ohm,
            active_band_v: 1.0,
            margin_v: 0.02,
        }),
        charge_limit_ah: Some((bp.soc_initial - limits.soc_reserve) * capacity_ah * 0.999),
        ..ScpOptions::default()
    };
    let last: std::cell::RefCell<Option<Candidate>> = std::cell::RefCell::new(None);
    let scp_count = Counter::new(progress, SCP_STAGE, opts.max_iterations as u64);
    let model = |p: &SpeedProfile| -> Result<ChargeEval, ProfileError> {
        scp_count.add(1);
        let c = sim.run(p).map_err(|e| match e {
            OptimizeError::Profile(p) => p,
            other => ProfileError::InvalidParams(other.to_string()),
        })?;
        let ev = sim.charge_eval(&c);
        *last.borrow_mut() = Some(c);
        Ok(ev)
    };
    let r = min_charge_scp(grid, &params, &scp_opts, &model)?;
    scp_count.finish();
    out.log = r.log.clone();
    out.scp_initial_charge_ah = Some(r.initial_charge_ah);
    // The accepted profile's simulation (re-run: the last evaluated may be a rejected
    // candidate).
    let c = match last.into_inner() {
        Some(c) if c.profile == r.profile => c,
        _ => sim.run(&r.profile)?,
    };
    let st = match r.status {
        ScpStatus::Converged(reason) => OptimizeStatus::Converged(reason),
        ScpStatus::MaxIterations => OptimizeStatus::MaxIterations,
        ScpStatus::InfeasibleSimulation => OptimizeStatus::MaxIterations,
    };
    out.status = status_of(&c, st);
    if let OptimizeStatus::Infeasible { detail, .. } = &mut out.status {
        let usable = (bp.soc_initial - limits.soc_reserve) * capacity_ah;
        detail.push_str(&format!(
            "; the least-charge profile found needs {:.3} Ah of the {:.3} Ah usable above \
             the reserve",
            c.result.summary.charge_ah, usable
        ));
    }
    out.optimized = Some(c);
    Ok(out)
}

/// `ok` when `c` is flyable, else [`OptimizeStatus::Infeasible`] naming its worst
/// violated constraint.
fn status_of(c: &Candidate, ok: OptimizeStatus) -> OptimizeStatus {
    if c.result.feasible {
        return ok;
    }
    let v = c.result.violations();
    let worst = v.iter().max_by(|a, b| {
        (a.by / a.limit.abs().max(1e-3)).total_cmp(&(b.by / b.limit.abs().max(1e-3)))
    });
    match worst {
        Some(w) => OptimizeStatus::Infeasible {
            constraint: w.constraint.to_string(),
            t_s: w.first_t_s.unwrap_or(w.t_s),
            position_m: w.position_m,
            detail: format!(
                "{} {:.3} {} against the limit {:.3} {} (by {:.3} {}) at t = {:.1} s, \
                 position ({:.1}, {:.1}, {:.1}) m, first at {}",
                w.constraint,
                w.value,
                w.unit,
                w.limit,
                w.unit,
                w.by,
                w.unit,
                w.t_s,
                w.position_m[0],
                w.position_m[1],
                w.position_m[2],
                w.first_t_s
                    .map_or_else(|| "-".to_string(), |t| format!("{t:.1} s"))
            ),
        },
        None => OptimizeStatus::Infeasible {
            constraint: "unknown".into(),
            t_s: 0.0,
            position_m: [0.0; 3],
            detail: "the simulation reports infeasible".into(),
        },
    }
}

/// Reads a profile back from `(s_m, v_mps)` rows (as `profile.csv` stores them) onto
/// `path`'s grid: the arc lengths must match the grid within 1e-6 relative.
pub fn profile_on_grid(
    path: &MissionPath,
    s_m: &[f64],
    v_mps: &[f64],
) -> Result<SpeedProfile, ProfileError> {
    let g = path.grid();
    if s_m.len() != g.s_m.len() || v_mps.len() != s_m.len() {
        return Err(ProfileError::InvalidParams(format!(
            "{} profile rows for a path grid of {} points (was the profile made for this \
             mission, with this --grid?)",
            s_m.len(),
            g.s_m.len()
        )));
    }
    let tol = 1e-6 * g.length_m.max(1.0);
    for (k, (&a, &b)) in s_m.iter().zip(&g.s_m).enumerate() {
        if (a - b).abs() > tol || (a - b).is_nan() {
            return Err(ProfileError::InvalidParams(format!(
                "row {}: s_m = {a} m but the mission's path grid has {b} m there",
                k + 1
            )));
        }
    }
    let mut b = Vec::with_capacity(v_mps.len());
    for (k, &v) in v_mps.iter().enumerate() {
        if !(v.is_finite() && v >= 0.0) {
            return Err(ProfileError::InvalidParams(format!(
                "row {}: v_mps = {v}",
                k + 1
            )));
        }
        b.push(v * v);
    }
    SpeedProfile::from_b(&g.s_m, &b)
}
