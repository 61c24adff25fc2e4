//! The pre-flight feasibility check (docs/planner.md#feasibility-verdict): mission → minimum-snap trajectory
//! → differential flatness → mixer → momentum-theory rotors → the electrical model →
//! verdict.
//!
//! Per sample k (Δt = the mission's `dt_s`):
//! 1. p, v, a, j, snap from the piecewise minimum-snap plan (Mellinger & Kumar 2011,
//!    Richter–Bry–Roy closed form; segment times from [`allocate_times_per_segment`]
//!    refined by [`fit_to_limits`](crate::trajectory::fit_to_limits)); rest at the start,
//!    at every stop and at the end;
//! 2. yaw ψ, ψ̇, ψ̈ (constant, or along the horizontal velocity);
//! 3. [`flat_to_state`]: thrust T, attitude R, body rates ω and torques τ, with the
//!    mission's wind and density (mass = vehicle + payload);
//! 4. [`Mixer::allocate_in_air`]: rotor thrusts T_i for the thrust and the rigid-body
//!    torque minus the vehicle's aerodynamic moment (none unless the vehicle file has
//!    `[airframe.aero_moment]`); a negative T_i is an infeasible wrench: a violation; the
//!    rotor is then fed T_i = 0, never NaN;
//! 5. per rotor the airspeed of its hub relative to the air, body frame,
//!    `u_i = Rᵀ(v − w) + ω × r_i`: V_⊥ = u_i·e_z (positive when the air enters the disk
//!    from above, as in climb, the sign convention of [`RotorModel::evaluate`]), and
//!    V_∥ = ‖(u_i,x, u_i,y)‖;
//! 6. [`RotorModel::evaluate`] → rotor speed Ω_i and shaft torque Q_i = P_i/Ω_i.
//!
//! Steps 1–6 run in parallel (rayon workers claim fixed chunks in order; results are
//! combined in chunk order: deterministic); the same tasks write the energy model's
//! row-major inputs and the per-sample series of the states. The electrical model
//! (paper eq. 1–15) is fed those rows chunk by chunk while the chain goes on
//! ([`Runner`], bit-identical to one [`sortie_energy::run()`]): whichever worker finishes a
//! chunk and finds the run free advances it over every finished chunk in order, and its
//! observer records the [`ScalarTrace`] columns, each rotor's duty and branch current
//! and the rotor thrust limit block by block. Endurance runs (a repeated lap) take the
//! plain path: [`sortie_energy::run()`] after the chain, then [`Trace::branch_columns`].
//! The constraints on the trace are then evaluated while a second task evaluates the
//! kinematic constraints (`rayon::join`; neither side reads the other's results, so the
//! outputs are those of a sequential evaluation, bit for bit). Neglected: rotor inertia
//! (motor acceleration torque), rotor–rotor and ground interference, payload inertia.

use std::mem::MaybeUninit;

use rayon::prelude::*;
use serde::Serialize;
use sortie_energy::{
    run, BlockRecord, EndReason, InputError, Observer, ParamError, Powertrain, RotorInputs,
    RowCheck, RunOptions, RunSummary, Runner, ScalarTrace, StepRecord, Trace,
};
use thiserror::Error;

use crate::flatness::{
    check_airframe_env, flat_core, v3, Airframe, Environment, FlatCore, FlatState, FlatnessError,
    Vec3, GRAVITY_M_S2,
};
use crate::lanes::{flat_core_x4, YawTrig, L};
use crate::mission::PLANNING_ACCEL_FRACTION;
use crate::mission::{Mission, YawMode, DEFAULT_SOC_RESERVE, DEFAULT_V_CUTOFF_CELL_V};
use crate::mixer::Mixer;
use crate::progress::{Counter, NoProgress, Progress};
use crate::rotor::{RotorKernel, RotorModel};
use crate::trajectory::{
    allocate_times_along_move, fit_to_limits_trajectory, FitOptions, State, Trajectory,
    TrajectoryError,
};
use crate::vehicle::{FlightVehicle, LoadError, RotorCalibration};

/// Below this horizontal speed [m/s] `along_velocity` yaw holds its last heading.
pub const YAW_MIN_SPEED_MPS: f64 = 0.5;
/// Relative tolerance on the speed and acceleration limits: the trajectory fit meets
/// them exactly only on its own samples (64 per segment).
pub const KINEMATIC_TOLERANCE: f64 = 1e-3;
/// Samples per rayon task of the flatness + rotor chain.
const CHUNK: usize = 2048;

/// Errors of a check: inputs that cannot be combined (naming the file and field), or a
/// model failure.
#[derive(Debug, Error)]
pub enum CheckError {
    /// A mission or vehicle value that cannot be used (names file and field).
    #[error(transparent)]
    Input(#[from] LoadError),
    /// The trajectory could not be built from the mission's waypoints.
    #[error("{file}: field `waypoints`: {source}")]
    Trajectory {
        /// The mission file.
        file: std::path::PathBuf,
        /// Why.
        source: TrajectoryError,
    },
    /// The electrical model refused the generated inputs.
    #[error("electrical model: {0}")]
    Energy(#[from] InputError),
    /// The flight model failed on a sample (should not happen for validated inputs).
    #[error("flight model at t = {t_s:.3} s: {reason}")]
    Model {
        /// Time of the sample [s].
        t_s: f64,
        /// What failed.
        reason: String,
    },
}

/// The limits a check applies, after mission overrides and vehicle defaults.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EffectiveLimits {
    /// Pack cut-off voltage [V].
    pub v_cutoff_v: f64,
    /// SoC reserve at landing.
    pub soc_reserve: f64,
    /// Largest ESC duty.
    pub duty_max: f64,
    /// Largest tilt [deg].
    pub max_tilt_deg: f64,
    /// Largest ground speed [m/s].
    pub max_speed_mps: f64,
    /// Largest acceleration [m/s²].
    pub max_accel_mps2: f64,
    /// Acceleration the trajectory was planned to [m/s²].
    pub planning_accel_mps2: f64,
}

impl EffectiveLimits {
    /// Mission `[constraints]` over the vehicle's `[limits]`, battery cut-off and ESC.
    pub fn resolve(mission: &Mission, vehicle: &FlightVehicle) -> Self {
        let c = &mission.file.constraints;
        let l = &vehicle.limits;
        let pt = &vehicle.vehicle.powertrain;
        let ns = f64::from(pt.battery.params.cells_series);
        let max_accel = c.max_accel_mps2.unwrap_or(l.max_accel_mps2);
        Self {
            v_cutoff_v: c
                .v_cutoff_cell_v
                .map(|v| v * ns)
                .or(pt.battery.params.v_cutoff_v)
                .unwrap_or(DEFAULT_V_CUTOFF_CELL_V * ns),
            soc_reserve: c.soc_reserve.unwrap_or(DEFAULT_SOC_RESERVE),
            duty_max: c.duty_max.unwrap_or(pt.esc.duty_max),
            max_tilt_deg: c.max_tilt_deg.unwrap_or(l.max_tilt_deg),
            max_speed_mps: c.max_speed_mps.unwrap_or(l.max_speed_mps),
            max_accel_mps2: max_accel,
            planning_accel_mps2: mission
                .file
                .accel_mps2
                .unwrap_or(PLANNING_ACCEL_FRACTION * max_accel),
        }
    }
}

/// One piece of the flight plan.
#[derive(Debug, Clone)]
enum Piece {
    /// A rest-to-rest minimum-snap trajectory.
    Move(Trajectory),
    /// Hover at a point.
    Hold([f64; 3], f64),
}

impl Piece {
    fn duration_s(&self) -> f64 {
        match self {
            Piece::Move(t) => t.duration(),
            Piece::Hold(_, d) => *d,
        }
    }
}

/// Splits every leg longer than `max(SUBDIVIDE_MIN_M, v·SUBDIVIDE_S)` into equal straight
/// sub-segments, so that the minimum-snap polynomial can cruise along it at nearly
/// constant speed (a single rest-to-rest 7th-degree segment peaks at 35/16 of its mean
/// speed, so it would fly a long leg at less than half the cruise speed; with pieces of
/// much more than two seconds of cruise the polynomial still ripples by 10–20 % about
/// the cruise speed between its knots).
fn subdivide(wp: &[[f64; 3]], speeds: &[f64]) -> (Vec<[f64; 3]>, Vec<f64>) {
    let mut w = vec![wp[0]];
    let mut v = Vec::new();
    for (leg, &speed) in wp.windows(2).zip(speeds) {
        let d = v3::norm(v3::sub(leg[1], leg[0]));
        let max_len = SUBDIVIDE_MIN_M.max(speed * SUBDIVIDE_S);
        let parts = ((d / max_len).ceil() as usize).clamp(1, 10_000);
        for p in 1..=parts {
            let f = p as f64 / parts as f64;
            w.push(if p == parts {
                leg[1]
            } else {
                std::array::from_fn(|k| leg[0][k] + f * (leg[1][k] - leg[0][k]))
            });
            v.push(speed);
        }
    }
    (w, v)
}

/// Cruise time of the longest sub-segment [`subdivide`] makes [s].
pub const SUBDIVIDE_S: f64 = 2.0;

/// Shortest sub-segment [`subdivide`] makes [m].
pub const SUBDIVIDE_MIN_M: f64 = 10.0;

/// One piece of a [`Plan`] (see [`Plan::pieces`]).
#[derive(Debug, Clone, Copy)]
pub enum PlanPiece<'a> {
    /// A rest-to-rest minimum-snap move.
    Move(&'a Trajectory),
    /// A hover at `position_m` for `duration_s`.
    Hold {
        /// Where [m].
        position_m: [f64; 3],
        /// How long [s].
        duration_s: f64,
    },
}

/// The flight plan: minimum-snap moves between rest points, with hovers at the stops and
/// at the end.
#[derive(Debug, Clone)]
pub struct Plan {
    pieces: Vec<Piece>,
    starts_s: Vec<f64>,
    duration_s: f64,
}

impl Plan {
    /// Builds the plan of `mission` with speed limits per leg and the planning
    /// acceleration `accel_mps2`.
    pub fn build(mission: &Mission, accel_mps2: f64) -> Result<Self, TrajectoryError> {
        let wp = &mission.file.waypoints;
        // (start, end, hold at end) per rest-to-rest move.
        let mut spans = Vec::new();
        let mut start = 0usize;
        for (idx, hold) in mission.rest_points() {
            spans.push((start, idx, hold));
            start = idx;
        }
        // The moves are independent: fitted in parallel, kept in order.
        let moves: Vec<Option<Trajectory>> = spans
            .par_iter()
            .map(|&(start, idx, _)| {
                if idx <= start {
                    return Ok(None);
                }
                let (w, v) = subdivide(&wp[start..=idx], &mission.leg_speeds_mps[start..idx]);
                let t0 = allocate_times_along_move(&w, &v, accel_mps2)?;
                // The trajectory alone: its limit ratio is not used here.
                let (traj, _) =
                    fit_to_limits_trajectory(&w, &t0, &v, accel_mps2, &FitOptions::default())?;
                Ok(Some(traj))
            })
            .collect::<Result<_, TrajectoryError>>()?;
        let mut pieces = Vec::new();
        for (&(_, idx, hold), mv) in spans.iter().zip(moves) {
            if let Some(t) = mv {
                pieces.push(Piece::Move(t));
            }
            if hold > 0.0 {
                pieces.push(Piece::Hold(wp[idx], hold));
            }
        }
        let mut starts_s = Vec::with_capacity(pieces.len());
        let mut t = 0.0;
        for p in &pieces {
            starts_s.push(t);
            t += p.duration_s();
        }
        Ok(Self {
            pieces,
            starts_s,
            duration_s: t,
        })
    }

    /// Total duration [s].
    pub fn duration_s(&self) -> f64 {
        self.duration_s
    }

    /// State at `t_s` (clamped to the plan).
    pub fn eval(&self, t_s: f64) -> State {
        let i = self
            .starts_s
            .partition_point(|&s| s <= t_s)
            .saturating_sub(1)
            .min(self.pieces.len().saturating_sub(1));
        match self.pieces.get(i) {
            Some(Piece::Move(traj)) => traj.eval(t_s - self.starts_s[i]),
            Some(Piece::Hold(p, _)) => State {
                p: *p,
                ..State::default()
            },
            None => State::default(),
        }
    }

    /// The plan's pieces in flight order, for callers that re-time its path (the speed
    /// profile optimizer): each rest-to-rest move and each hover.
    pub fn pieces(&self) -> Vec<PlanPiece<'_>> {
        self.pieces
            .iter()
            .map(|p| match p {
                Piece::Move(t) => PlanPiece::Move(t),
                Piece::Hold(pos, d) => PlanPiece::Hold {
                    position_m: *pos,
                    duration_s: *d,
                },
            })
            .collect()
    }

    /// States at t_k = k·`dt_s`, k = `k0`..`k0 + n` (the same values as [`Self::eval`]
    /// at those times), walking the pieces forward instead of searching per sample.
    pub fn states(&self, dt_s: f64, k0: usize, n: usize) -> Vec<State> {
        let mut out = Vec::with_capacity(n);
        let mut k = k0;
        let end = k0 + n;
        while k < end {
            let t = k as f64 * dt_s;
            let i = self
                .starts_s
                .partition_point(|&s| s <= t)
                .saturating_sub(1)
                .min(self.pieces.len().saturating_sub(1));
            // Samples of this piece: up to the next piece's start (exclusive).
            let mut m = k + 1;
            if let Some(&next) = self.starts_s.get(i + 1) {
                while m < end && ((m as f64) * dt_s) < next {
                    m += 1;
                }
            } else {
                m = end;
            }
            match self.pieces.get(i) {
                Some(Piece::Move(traj)) => {
                    let s0 = self.starts_s[i];
                    // t_k − s0 exactly as `eval` computes it.
                    traj.eval_times_into((k..m).map(|j| j as f64 * dt_s - s0), &mut out);
                }
                Some(Piece::Hold(p, _)) => out.extend((k..m).map(|_| State {
                    p: *p,
                    ..State::default()
                })),
                None => out.extend((k..m).map(|_| State::default())),
            }
            k = m;
        }
        out
    }

    /// State at t_k = k·`dt_s` (the value of [`Self::states`] for that k), with the
    /// piece and segment searches started from `hint`, the position of the previous
    /// call (for increasing k a forward walk), which it updates.
    #[inline(always)]
    pub fn state_at_step(&self, dt_s: f64, k: usize, hint: &mut StepHint) -> State {
        if self.pieces.is_empty() {
            return State::default();
        }
        let t = k as f64 * dt_s;
        let last = self.pieces.len() - 1;
        // The piece `partition_point(|&s| s <= t) − 1` (clamped) finds.
        let i = match hint.piece {
            Some(i) if i <= last && self.starts_s[i] <= t => {
                let mut i = i;
                while i < last && self.starts_s[i + 1] <= t {
                    i += 1;
                }
                i
            }
            _ => self
                .starts_s
                .partition_point(|&s| s <= t)
                .saturating_sub(1)
                .min(last),
        };
        if hint.piece != Some(i) {
            hint.piece = Some(i);
            hint.segment = None;
        }
        match self.pieces.get(i) {
            // t_k − s0 exactly as `eval` computes it.
            Some(Piece::Move(traj)) => traj.eval_hinted(t - self.starts_s[i], &mut hint.segment),
            Some(Piece::Hold(p, _)) => State {
                p: *p,
                ..State::default()
            },
            None => State::default(),
        }
    }

    /// Writes the states at t_k = k·`dt_s`, k = `k0`..`k0 + out.len()`, into `out` (the
    /// values of [`Self::state_at_step`]; every element is written), walking the pieces
    /// forward. Compiled for AVX when the CPU has it (the three axes' polynomials on
    /// packed lanes; no FMA, so the same bits).
    pub fn states_into(&self, dt_s: f64, k0: usize, out: &mut [MaybeUninit<State>]) {
        #[cfg(target_arch = "x86_64")]
        {
            if crate::simd::avx() {
                // SAFETY: the CPU has AVX, checked just above.
                return unsafe { self.states_into_avx(dt_s, k0, out) };
            }
        }
        self.states_into_lanes(dt_s, k0, out);
    }

    /// [`Self::states_into_lanes`] compiled with AVX enabled.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    fn states_into_avx(&self, dt_s: f64, k0: usize, out: &mut [MaybeUninit<State>]) {
        self.states_into_lanes(dt_s, k0, out);
    }

    #[inline(always)]
    fn states_into_lanes(&self, dt_s: f64, k0: usize, out: &mut [MaybeUninit<State>]) {
        let mut hint = StepHint::default();
        for (i, o) in out.iter_mut().enumerate() {
            o.write(self.state_at_step(dt_s, k0 + i, &mut hint));
        }
    }

    /// Number of steps of Δt = `dt_s` covering the plan: t_k = k·Δt, k = 0..n−1, the
    /// last one at or just before the end.
    pub fn steps(&self, dt_s: f64) -> usize {
        (self.duration_s / dt_s + 1e-9).floor() as usize + 1
    }
}

/// Where [`Plan::state_at_step`] found the previous step: a start for the next search.
#[derive(Debug, Clone, Copy, Default)]
pub struct StepHint {
    piece: Option<usize>,
    segment: Option<usize>,
}

/// The flight, per sample (one lap): what the flatness and rotor chain computed.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Samples {
    /// t_k [s].
    pub t_s: Vec<f64>,
    /// Position [m], world ENU.
    pub position_m: Vec<Vec3>,
    /// Ground speed ‖v‖ [m/s].
    pub speed_mps: Vec<f64>,
    /// ‖a‖ [m/s²].
    pub accel_mps2: Vec<f64>,
    /// Tilt of the thrust axis from vertical [deg].
    pub tilt_deg: Vec<f64>,
    /// Collective thrust T [N].
    pub thrust_n: Vec<f64>,
    /// Rotor thrusts from the mixer [N] (negative = infeasible wrench).
    pub rotor_thrust_n: Vec<[f64; 4]>,
    /// Rotor speeds Ω [rad/s].
    pub omega_rad_s: Vec<[f64; 4]>,
    /// Rotor shaft torques Q [N·m].
    pub torque_nm: Vec<[f64; 4]>,
    /// Whether flatness found an attitude (false: free fall or heading singularity).
    pub attitude_ok: Vec<bool>,
}

impl Samples {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.t_s.len()
    }
    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.t_s.is_empty()
    }
}

/// One constraint of the verdict, evaluated over the flight.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ConstraintResult {
    /// Name (`battery_voltage`, `soc_reserve`, `esc_duty`, `rotor_thrust_max`,
    /// `rotor_thrust_min`, `tilt`, `speed`, `acceleration`, `mission_complete`,
    /// `endurance_laps`).
    pub constraint: &'static str,
    /// Unit of value and limit.
    pub unit: &'static str,
    /// `max` (value ≤ limit) or `min` (value ≥ limit).
    pub sense: &'static str,
    /// The worst value over the flight.
    pub value: f64,
    /// The limit, at the worst point.
    pub limit: f64,
    /// Signed margin in the constraint's sense (negative = violated by that much).
    pub margin: f64,
    /// Where the worst value occurs [s].
    pub t_s: f64,
    /// Where the worst value occurs [m].
    pub position_m: Vec3,
    /// Whether it holds.
    pub satisfied: bool,
    /// First time the constraint is violated [s].
    pub first_violation_t_s: Option<f64>,
    /// Steps (or samples) in violation.
    pub violating_steps: u64,
}

/// A violated constraint, as `summary.json` lists it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Violation {
    /// Which constraint.
    pub constraint: &'static str,
    /// Time of the worst violation [s].
    pub t_s: f64,
    /// Position of the worst violation [m].
    pub position_m: Vec3,
    /// The value there.
    pub value: f64,
    /// The limit there.
    pub limit: f64,
    /// By how much it is exceeded (> 0, in `unit`).
    pub by: f64,
    /// Unit.
    pub unit: &'static str,
    /// First time in violation [s].
    pub first_t_s: Option<f64>,
    /// Steps in violation.
    pub steps: u64,
}

/// A satisfied constraint and its margin.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Margin {
    /// Which constraint.
    pub constraint: &'static str,
    /// Worst value.
    pub value: f64,
    /// Limit.
    pub limit: f64,
    /// Margin (≥ 0, in `unit`).
    pub margin: f64,
    /// Margin relative to |limit|, for upper limits and the cut-off voltage (`null`
    /// otherwise).
    pub margin_rel: Option<f64>,
    /// Unit.
    pub unit: &'static str,
    /// Where the margin is smallest [s].
    pub t_s: f64,
    /// Where the margin is smallest [m].
    pub position_m: Vec3,
}

/// Outcome of `--endurance`: the mission flown as a lap until a stop condition.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Endurance {
    /// Whole laps completed.
    pub laps_completed: u64,
    /// Laps flown, fractional.
    pub laps: f64,
    /// Flight time until the stop [s].
    pub flight_time_s: f64,
    /// What stopped it: `soc_floor` (the reserve), `voltage_cutoff`, `voltage_collapse`,
    /// `esc_saturation`, `rotor_thrust_max`, `time_limit`, `no_discharge`.
    pub end_reason: &'static str,
    /// Duration of one lap [s].
    pub lap_time_s: f64,
}

/// Rotor figures in steady hover at the mission's mass and density.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct HoverPoint {
    /// m·g/4 [N].
    pub thrust_per_rotor_n: f64,
    /// Rotor speed [rpm].
    pub rpm: f64,
    /// Shaft torque [N·m].
    pub torque_nm: f64,
    /// Shaft power per rotor [W].
    pub power_w: f64,
}

/// Everything a check found.
#[derive(Debug, Clone)]
pub struct CheckResult {
    /// All constraints hold (endurance: at least one lap and the kinematics hold).
    pub feasible: bool,
    /// The limits applied.
    pub limits: EffectiveLimits,
    /// All-up mass flown (vehicle + payload) [kg].
    pub mass_kg: f64,
    /// Air density [kg/m³].
    pub rho_kg_m3: f64,
    /// Duration of the plan (one lap) [s].
    pub mission_time_s: f64,
    /// Path length of the plan [m].
    pub path_length_m: f64,
    /// Steady hover at the mission's mass and density.
    pub hover: HoverPoint,
    /// The rotor model's provenance and fit error.
    pub calibration: RotorCalibration,
    /// The electrical run.
    pub summary: RunSummary,
    /// Every constraint, in a fixed order.
    pub constraints: Vec<ConstraintResult>,
    /// `--endurance` outcome.
    pub endurance: Option<Endurance>,
    /// One lap of the flight model.
    pub samples: Samples,
    /// The electrical trace, per step.
    pub trace: Trace,
    /// Largest rotor thrust the ESC can hold at each step's V_B [N].
    pub thrust_max_n: Vec<f64>,
}

impl CheckResult {
    /// The violated constraints.
    pub fn violations(&self) -> Vec<Violation> {
        self.constraints
            .iter()
            .filter(|c| !c.satisfied)
            .map(|c| Violation {
                constraint: c.constraint,
                t_s: c.t_s,
                position_m: c.position_m,
                value: c.value,
                limit: c.limit,
                by: -c.margin,
                unit: c.unit,
                first_t_s: c.first_violation_t_s,
                steps: c.violating_steps,
            })
            .collect()
    }

    /// The satisfied constraints with their margins.
    pub fn margins(&self) -> Vec<Margin> {
        self.constraints
            .iter()
            .filter(|c| c.satisfied)
            .map(|c| Margin {
                constraint: c.constraint,
                value: c.value,
                limit: c.limit,
                margin: c.margin,
                margin_rel: (c.limit != 0.0 && c.sense == "max"
                    || c.constraint == "battery_voltage")
                    .then(|| c.margin / c.limit.abs()),
                unit: c.unit,
                t_s: c.t_s,
                position_m: c.position_m,
            })
            .collect()
    }
}

/// Options of [`evaluate_with`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CheckOptions {
    /// Repeat the mission as a lap until the reserve, the cut-off or saturation.
    pub endurance: bool,
}

/// Checks `mission` on `vehicle` (no I/O): see the module docs.
pub fn evaluate(mission: &Mission, vehicle: &FlightVehicle) -> Result<CheckResult, CheckError> {
    evaluate_with(mission, vehicle, &CheckOptions::default())
}

/// Largest static rotor thrust the ESC can hold as a function of the available motor
/// voltage d_max·V_B: V_MAC(T) = Ω(T)/K_V + R_m·I_MAC(Q(T)) (eq. 10–11) tabulated on a
/// thrust grid and inverted (it is increasing in T).
struct ThrustLimit {
    thrust_n: Vec<f64>,
    v_mac_v: Vec<f64>,
}

impl ThrustLimit {
    fn new(rotor: &RotorModel, pt: &Powertrain, rho: f64) -> Result<Self, CheckError> {
        const N: usize = 512;
        // Far above any 0.1–10 kg vehicle's rotor: the grid's last voltage caps the
        // lookup.
        let t_hi = 200.0;
        let mut thrust_n = Vec::with_capacity(N);
        let mut v_mac_v = Vec::with_capacity(N);
        let mut v_prev = f64::NEG_INFINITY;
        for j in 0..N {
            let x = j as f64 / (N - 1) as f64;
            let t = t_hi * x * x;
            let op = rotor
                .evaluate(t, 0.0, 0.0, rho)
                .map_err(|e| CheckError::Model {
                    t_s: 0.0,
                    reason: e.to_string(),
                })?;
            let v = pt
                .motor
                .voltage_v(op.omega_rad_s, pt.motor.current_a(op.torque_nm))
                .max(v_prev);
            thrust_n.push(t);
            v_mac_v.push(v);
            v_prev = v;
        }
        Ok(Self { thrust_n, v_mac_v })
    }

    /// The thrust at available voltage `v_avail`; `hint` is the grid index found by
    /// the previous call (a walk from it instead of a binary search: V_B changes
    /// slowly from step to step). The same index as a binary search for the first
    /// grid voltage above `v_avail`, so the same value whatever the hint.
    fn at(&self, v_avail: f64, hint: &mut usize) -> f64 {
        let n = self.v_mac_v.len();
        if v_avail <= self.v_mac_v[0] {
            return 0.0;
        }
        if v_avail >= self.v_mac_v[n - 1] {
            return self.thrust_n[n - 1];
        }
        // First j with v_mac[j] > v_avail (v_mac is non-decreasing).
        let mut j = (*hint).min(n);
        while j < n && self.v_mac_v[j] <= v_avail {
            j += 1;
        }
        while j > 0 && self.v_mac_v[j - 1] > v_avail {
            j -= 1;
        }
        *hint = j;
        let j = j.clamp(1, n - 1);
        let (v0, v1) = (self.v_mac_v[j - 1], self.v_mac_v[j]);
        let (t0, t1) = (self.thrust_n[j - 1], self.thrust_n[j]);
        if v1 > v0 {
            t0 + (t1 - t0) * (v_avail - v0) / (v1 - v0)
        } else {
            t0
        }
    }
}

/// Yaw ψ, ψ̇, ψ̈ sample by sample from any sample on (so that each task of the chain
/// makes its own): constant, or along the horizontal velocity, holding the last
/// heading below [`YAW_MIN_SPEED_MPS`] (before the first such heading, the first one).
#[derive(Debug, Clone, Copy)]
struct YawGen {
    along: bool,
    psi0: f64,
    hold: f64,
}

impl YawGen {
    #[inline]
    fn h2(s: &State) -> f64 {
        s.v[0] * s.v[0] + s.v[1] * s.v[1]
    }

    /// The generator for samples `k0..` of `states`: the heading held at `k0` is that
    /// of the last sample before it fast enough to have one, else of the first.
    fn starting_at(mission: &Mission, states: &[State], k0: usize) -> Self {
        let psi0 = mission.file.yaw_deg.to_radians();
        let along = mission.file.yaw == YawMode::AlongVelocity;
        let vmin2 = YAW_MIN_SPEED_MPS * YAW_MIN_SPEED_MPS;
        let heading = |s: &State| s.v[1].atan2(s.v[0]);
        let hold = if along {
            states[..k0]
                .iter()
                .rev()
                .find(|s| Self::h2(s) >= vmin2)
                .or_else(|| states[k0..].iter().find(|s| Self::h2(s) >= vmin2))
                .map_or(psi0, heading)
        } else {
            psi0
        };
        Self { along, psi0, hold }
    }

    /// ψ, ψ̇, ψ̈ of the next sample `s`.
    #[inline]
    fn next(&mut self, s: &State) -> [f64; 3] {
        if !self.along {
            return [self.psi0, 0.0, 0.0];
        }
        let q = Self::h2(s);
        if q < YAW_MIN_SPEED_MPS * YAW_MIN_SPEED_MPS {
            return [self.hold, 0.0, 0.0];
        }
        let (vx, vy, ax, ay, jx, jy) = (s.v[0], s.v[1], s.a[0], s.a[1], s.j[0], s.j[1]);
        let psi = heading(vy, vx);
        let num = vx * ay - vy * ax;
        let dnum = vx * jy - vy * jx;
        let dq = 2.0 * (vx * ax + vy * ay);
        self.hold = psi;
        [psi, num / q, (dnum * q - num * dq) / (q * q)]
    }
}

/// `vy.atan2(vx)` without the library call on the axes, where IEEE 754 (and libm)
/// fix the value: atan2(±0, x > 0) = ±0 and atan2(±0, x < 0) = ±π (legs along the
/// x axis, as most shipped missions fly).
#[inline(always)]
fn heading(vy: f64, vx: f64) -> f64 {
    if vy == 0.0 && vx != 0.0 && vx.is_finite() {
        if vx > 0.0 {
            vy
        } else {
            std::f64::consts::PI.copysign(vy)
        }
    } else {
        vy.atan2(vx)
    }
}

/// Whether two samples have the same derivatives v, a, j, snap (the chain's inputs
/// besides yaw; position does not enter it).
#[inline]
fn same_dynamics(a: &State, b: &State) -> bool {
    a.v == b.v && a.a == b.a && a.j == b.j && a.s == b.s
}

/// The flatness, mixer and rotor chain for one sample.
struct Chain {
    airframe: Airframe,
    env: Environment,
    mixer: Mixer,
    rotor: RotorKernel,
    hubs: [[f64; 2]; 4],
}

/// Start of the next induced-velocity solve of one rotor: the previous two samples'
/// v_i, extrapolated linearly (the solve converges to the same root from any start).
#[derive(Debug, Clone, Copy, Default)]
struct Warm {
    last: f64,
    before: f64,
    /// How many of `last`, `before` are set (0, 1 or 2).
    seen: u8,
}

impl Warm {
    #[inline]
    fn guess(&self) -> Option<f64> {
        match self.seen {
            0 => None,
            1 => Some(self.last),
            _ => Some(2.0 * self.last - self.before),
        }
    }
    #[inline]
    fn push(&mut self, v: f64) {
        self.before = self.last;
        self.last = v;
        self.seen = (self.seen + 1).min(2);
    }
}

#[derive(Debug, Clone, Copy, Default)]
struct SampleOut {
    tilt_deg: f64,
    thrust_n: f64,
    rotor_thrust_n: [f64; 4],
    omega: [f64; 4],
    torque: [f64; 4],
    attitude_ok: bool,
}

impl Chain {
    fn sample(
        &self,
        t_s: f64,
        st: &State,
        yaw: [f64; 3],
        warm: &mut [Warm; 4],
    ) -> Result<SampleOut, CheckError> {
        let fs = FlatState {
            pos_m: st.p,
            vel_m_s: st.v,
            acc_m_s2: st.a,
            jerk_m_s3: st.j,
            snap_m_s4: st.s,
            yaw_rad: yaw[0],
            yaw_rate_rad_s: yaw[1],
            yaw_acc_rad_s2: yaw[2],
        };
        let model_err = |reason: String| CheckError::Model { t_s, reason };
        let finite = |v: Vec3| v.iter().all(|x| x.is_finite());
        let all_finite = finite(st.v)
            && finite(st.a)
            && finite(st.j)
            && finite(st.s)
            && yaw.iter().all(|x| x.is_finite());
        if !all_finite {
            return Err(model_err(FlatnessError::NonFinite.to_string()));
        }
        let out = match flat_core(&fs, &self.airframe, &self.env) {
            Ok(o) => o,
            Err(FlatnessError::FreeFall { thrust_n }) => {
                // No attitude can produce this acceleration: an infeasible wrench.
                return Ok(SampleOut {
                    tilt_deg: 0.0,
                    thrust_n,
                    rotor_thrust_n: [0.25 * thrust_n.min(0.0); 4],
                    attitude_ok: false,
                    ..SampleOut::default()
                });
            }
            Err(FlatnessError::HeadingSingular { .. }) => {
                return Ok(SampleOut {
                    tilt_deg: 90.0,
                    attitude_ok: false,
                    ..SampleOut::default()
                });
            }
            Err(e) => return Err(model_err(e.to_string())),
        };
        let v_air = v3::sub(st.v, self.env.wind_m_s);
        let u_body = v3::mat_t_vec(&out.rotation, v_air);
        let thrusts = self
            .mixer
            .allocate_in_air(out.thrust_n, out.torque_nm, u_body);
        let w = out.body_rates_rad_s;
        let mut o = SampleOut {
            tilt_deg: out.rotation[2][2].clamp(-1.0, 1.0).acos().to_degrees(),
            thrust_n: out.thrust_n,
            rotor_thrust_n: thrusts,
            attitude_ok: true,
            ..SampleOut::default()
        };
        for (i, (hub, &t_i)) in self.hubs.iter().zip(&thrusts).enumerate() {
            let r = [hub[0], hub[1], 0.0];
            let u = v3::add(u_body, v3::cross(w, r));
            let v_par = (u[0] * u[0] + u[1] * u[1]).sqrt();
            if !(u[2].is_finite() && v_par.is_finite() && t_i.is_finite()) {
                return Err(model_err(format!(
                    "rotor {}: non-finite thrust or airspeed",
                    i + 1
                )));
            }
            let (omega, torque, v_i) =
                self.rotor
                    .omega_torque_induced(t_i.max(0.0), u[2], v_par, warm[i].guess());
            warm[i].push(v_i);
            o.omega[i] = omega;
            o.torque[i] = torque;
        }
        Ok(o)
    }
}

/// One task's share of the chain's output columns (samples `k0..k0 + len`), not yet
/// initialised: [`Chain::chunk`] writes every element (or fails).
struct ChainCols<'a> {
    tilt: &'a mut [MaybeUninit<f64>],
    thrust: &'a mut [MaybeUninit<f64>],
    rotor_thrust: &'a mut [MaybeUninit<[f64; 4]>],
    omega: &'a mut [MaybeUninit<[f64; 4]>],
    torque: &'a mut [MaybeUninit<[f64; 4]>],
    attitude_ok: &'a mut [MaybeUninit<bool>],
    /// Ω and Q again, row-major (the energy model's inputs).
    omega_rows: &'a mut [MaybeUninit<f64>],
    torque_rows: &'a mut [MaybeUninit<f64>],
    /// The energy model's value test of the rows written so far
    /// ([`RotorInputs::from_rows_checked`]), made here in parallel instead of in a
    /// serial pass before the run.
    rows_check: RowCheck,
}

impl ChainCols<'_> {
    #[inline(always)]
    fn put(&mut self, i: usize, o: &SampleOut) {
        self.tilt[i].write(o.tilt_deg);
        self.thrust[i].write(o.thrust_n);
        self.rotor_thrust[i].write(o.rotor_thrust_n);
        self.omega[i].write(o.omega);
        self.torque[i].write(o.torque);
        self.attitude_ok[i].write(o.attitude_ok);
        for r in 0..4 {
            self.omega_rows[4 * i + r].write(o.omega[r]);
            self.torque_rows[4 * i + r].write(o.torque[r]);
        }
        for r in 0..4 {
            self.rows_check.see(o.omega[r]);
        }
        for r in 0..4 {
            self.rows_check.see(o.torque[r]);
        }
    }
}

impl Chain {
    /// Steps 4–6 of [`Self::sample`] after the flatness map `out` (already known to be
    /// regular for `st`), with the four rotor solves on lanes
    /// ([`RotorKernel::omega_torque_induced_x4`]): the same operations as the scalar
    /// loop, so the same output bit for bit.
    #[inline(always)]
    fn finish(
        &self,
        t_s: f64,
        st: &State,
        out: &FlatCore,
        warm: &mut [Warm; 4],
    ) -> Result<SampleOut, CheckError> {
        let v_air = v3::sub(st.v, self.env.wind_m_s);
        let u_body = v3::mat_t_vec(&out.rotation, v_air);
        let thrusts = self
            .mixer
            .allocate_in_air(out.thrust_n, out.torque_nm, u_body);
        let w = out.body_rates_rad_s;
        let mut v_perp = [0.0; 4];
        let mut v_par = [0.0; 4];
        for (i, hub) in self.hubs.iter().enumerate() {
            let r = [hub[0], hub[1], 0.0];
            let u = v3::add(u_body, v3::cross(w, r));
            v_perp[i] = u[2];
            v_par[i] = (u[0] * u[0] + u[1] * u[1]).sqrt();
        }
        for i in 0..4 {
            if !(v_perp[i].is_finite() && v_par[i].is_finite() && thrusts[i].is_finite()) {
                return Err(CheckError::Model {
                    t_s,
                    reason: format!("rotor {}: non-finite thrust or airspeed", i + 1),
                });
            }
        }
        let (omega, torque, v_i) = self.rotor.omega_torque_induced_x4(
            thrusts.map(|t| t.max(0.0)),
            v_perp,
            v_par,
            [
                warm[0].guess(),
                warm[1].guess(),
                warm[2].guess(),
                warm[3].guess(),
            ],
        );
        for (wm, &v) in warm.iter_mut().zip(&v_i) {
            wm.push(v);
        }
        Ok(SampleOut {
            tilt_deg: out.rotation[2][2].clamp(-1.0, 1.0).acos().to_degrees(),
            thrust_n: out.thrust_n,
            rotor_thrust_n: thrusts,
            omega,
            torque,
            attitude_ok: true,
        })
    }

    /// The chain for samples `k0..k0 + len` (one task's chunk), in order: a sample whose
    /// derivatives and yaw equal its predecessor's in the chunk reuses its output; the
    /// others go through the flatness map four at a time ([`flat_core_x4`]), then
    /// through [`Self::finish`] in sample order (the rotors' warm starts follow the
    /// samples); a sample the lanes cannot take goes through [`Self::sample`].
    fn chunk(
        &self,
        states: &[State],
        yaw0: YawGen,
        k0: usize,
        dt: f64,
        cols: ChainCols<'_>,
    ) -> Result<RowCheck, CheckError> {
        #[cfg(target_arch = "x86_64")]
        {
            if crate::simd::avx() {
                // SAFETY: the CPU has AVX, checked just above.
                return unsafe { self.chunk_avx(states, yaw0, k0, dt, cols) };
            }
        }
        self.chunk_lanes(states, yaw0, k0, dt, cols)
    }

    /// [`Self::chunk_lanes`] compiled with AVX enabled (4-lane packed arithmetic; no
    /// FMA, so the same results as without).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    fn chunk_avx(
        &self,
        states: &[State],
        yaw0: YawGen,
        k0: usize,
        dt: f64,
        cols: ChainCols<'_>,
    ) -> Result<RowCheck, CheckError> {
        self.chunk_lanes(states, yaw0, k0, dt, cols)
    }

    #[inline(always)]
    fn chunk_lanes(
        &self,
        states: &[State],
        yaw0: YawGen,
        k0: usize,
        dt: f64,
        mut cols: ChainCols<'_>,
    ) -> Result<RowCheck, CheckError> {
        let len = cols.tilt.len();
        /// Samples per block: the flatness of a block's new samples is evaluated
        /// first (four at a time), then the block's outputs in order.
        const B: usize = 64;
        let flat = |k: usize, yaw: [f64; 3]| FlatState {
            pos_m: states[k].p,
            vel_m_s: states[k].v,
            acc_m_s2: states[k].a,
            jerk_m_s3: states[k].j,
            snap_m_s4: states[k].s,
            yaw_rad: yaw[0],
            yaw_rate_rad_s: yaw[1],
            yaw_acc_rad_s2: yaw[2],
        };
        let mut yaw_gen = yaw0;
        let mut yaw_prev = [0.0; 3];
        let mut last = SampleOut::default();
        // Induced velocities of the chunk's previous sample: the start of the next
        // solve (same root to 1e-13; chunks are fixed, so results do not depend on
        // the number of threads).
        let mut warm = [Warm::default(); 4];
        // sin/cos of the last yaw (most samples repeat it).
        let mut trig = YawTrig::default();
        let end = k0 + len;
        let mut k = k0;
        while k < end {
            let stop = (k + B).min(end);
            let mut idx = [0usize; B];
            let mut yaws = [[0.0; 3]; B];
            let mut nn = 0;
            for j in k..stop {
                let yaw = yaw_gen.next(&states[j]);
                if j == k0 || !(same_dynamics(&states[j - 1], &states[j]) && yaw_prev == yaw) {
                    idx[nn] = j;
                    yaws[nn] = yaw;
                    nn += 1;
                }
                yaw_prev = yaw;
            }
            let mut cores: [Option<FlatCore>; B] = [None; B];
            for g in (0..nn).step_by(L) {
                let at = |l: usize| {
                    let i = (g + l).min(nn - 1);
                    flat(idx[i], yaws[i])
                };
                let fs: [FlatState; L] = [at(0), at(1), at(2), at(3)];
                let r = flat_core_x4(&fs, &self.airframe, &self.env, &mut trig);
                for (l, c) in r.into_iter().enumerate() {
                    if g + l < nn {
                        cores[g + l] = c;
                    }
                }
            }
            let mut c = 0;
            for (j, st) in states.iter().enumerate().take(stop).skip(k) {
                let o = if c < nn && idx[c] == j {
                    let t_s = j as f64 * dt;
                    let o = match &cores[c] {
                        Some(core) => self.finish(t_s, st, core, &mut warm)?,
                        None => self.sample(t_s, st, yaws[c], &mut warm)?,
                    };
                    c += 1;
                    o
                } else {
                    // Same inputs as the previous sample (j > k0 here).
                    last
                };
                cols.put(j - k0, &o);
                last = o;
            }
            k = stop;
        }
        Ok(cols.rows_check)
    }
}

/// The electrical run of [`evaluate_states`] while it is fed chunk by chunk: the next
/// chunk to feed, and whether a chunk was refused (the run is then done again by
/// [`run`], which names the error).
struct Fed<'a, 't, 'c> {
    runner: Runner<'a, FedTrace<'a, 't, 'c>>,
    next: usize,
    failed: bool,
}

/// The rows of each finished chunk of the chain (row-major Ω and Q), once it is done.
type ChunkRows<'c> = [std::sync::OnceLock<(&'c [f64], &'c [f64])>];

/// The observer of the fed run of [`evaluate_states`]: the [`ScalarTrace`] columns, and
/// block by block what the plain path computes after the run, so that it too is done
/// while the chain goes on: each rotor's duty and branch current (the arithmetic of
/// [`Trace::branch_columns`] on the same operands: eq. 10–13 at V_B,k with 1/V_B,k) and
/// the rotor thrust limit at d_max·V_B,k ([`ThrustLimit::at`], built at the first block).
struct FedTrace<'a, 't, 'c> {
    trace: &'t mut Trace,
    rows: &'a ChunkRows<'c>,
    pt: &'a Powertrain,
    rotor: &'a RotorModel,
    rho: f64,
    duty_max: f64,
    limit: Option<Result<ThrustLimit, CheckError>>,
    hint: usize,
    /// A step whose rows were not there (never expected: the run is fed finished
    /// chunks only); the plain path is taken then.
    missing: bool,
    cols: FedColumns,
}

/// What [`FedTrace`] computes besides the trace.
struct FedColumns {
    duty: Vec<Vec<f64>>,
    i_eps: Vec<Vec<f64>>,
    thrust_max_n: Result<Vec<f64>, CheckError>,
}

impl Observer for FedTrace<'_, '_, '_> {
    const WANTS_BRANCHES: bool = false;
    const BLOCKS: bool = true;
    #[inline(always)]
    fn step(&mut self, _: &StepRecord<'_>) {}
    fn block(&mut self, b: &BlockRecord<'_>) {
        ScalarTrace(&mut *self.trace).block(b);
        let (pt, rotor, rho) = (self.pt, self.rotor, self.rho);
        let limit = self
            .limit
            .get_or_insert_with(|| ThrustLimit::new(rotor, pt, rho));
        // A block's rows are consecutive and lie in one chunk (a run that does not
        // repeat has row k at step k, and chunks are whole 32-step blocks).
        let m = b.len();
        let row0 = b.input_row.first().copied().unwrap_or(0);
        let o = 4 * (row0 % CHUNK);
        let rows = self
            .rows
            .get(row0 / CHUNK)
            .and_then(|c| c.get())
            .and_then(|&(om, tq)| Some((om.get(o..o + 4 * m)?, tq.get(o..o + 4 * m)?)));
        let consecutive = b.input_row.iter().enumerate().all(|(j, &r)| r == row0 + j);
        let (Some((om, tq)), true, true) = (rows, consecutive, m <= 32) else {
            self.missing = true;
            return;
        };
        let v_b = b.v_b;
        let mut inv = [0.0; 32];
        for (x, &v) in inv.iter_mut().zip(v_b) {
            *x = 1.0 / v;
        }
        for i in 0..4 {
            let (mut d, mut e) = ([0.0; 32], [0.0; 32]);
            for j in 0..m {
                let br = pt
                    .esc
                    .branch(&pt.motor, om[4 * j + i], tq[4 * j + i], v_b[j], inv[j]);
                d[j] = br.duty;
                e[j] = br.i_eps_a;
            }
            self.cols.duty[i].extend_from_slice(&d[..m]);
            self.cols.i_eps[i].extend_from_slice(&e[..m]);
        }
        if let (Ok(tl), Ok(t)) = (&*limit, &mut self.cols.thrust_max_n) {
            t.extend(
                v_b.iter()
                    .map(|&v| tl.at(self.duty_max * v, &mut self.hint)),
            );
        }
    }
}

/// Longest plan [`evaluate_with`] accepts, in samples (t_k = k·Δt): 2²⁷ ≈ 1.3·10⁸, e.g.
/// 15.5 days of flight at the default Δt = 0.01 s or 37 h at 1 ms. Within it memory stays
/// bounded by where the battery is done, not by the plan (see [`evaluate_with`]); a plan
/// the battery outlasts allocates its whole flight (about 0.6 kB a sample).
pub const MAX_PLAN_SAMPLES: usize = 1 << 27;

/// Longest plan [`evaluate_with`] accepts [s]: 48 h, far beyond any battery flight.
pub const MAX_PLAN_DURATION_S: f64 = 48.0 * 3600.0;

/// Samples of the first part of a long plan that [`evaluate_with`] flies before the rest
/// (2¹⁷ = 131 072, 21.8 min at Δt = 0.01 s); each further try doubles it.
pub const FIRST_WINDOW_SAMPLES: usize = 1 << 17;

/// Checks `mission` on `vehicle` with `opts` (no I/O).
///
/// A plan longer than [`FIRST_WINDOW_SAMPLES`] is flown in growing prefixes (doubling):
/// when the electrical run of a prefix ends on the battery (SoC floor, cut-off, voltage
/// collapse, saturation) before the prefix does, the whole plan's run would have ended at
/// the same step with the same bits (the run is causal), so the flight stops there and
/// the rest of the plan is never allocated; the verdict's mission-complete constraint,
/// the endurance laps and the path length still refer to the whole plan, and the other
/// constraints cover the part flown (and an `along_velocity` yaw held before the first
/// move is that of the first move within the part flown, if any). Otherwise the prefix
/// is doubled, and the last try
/// is the whole plan, evaluated exactly as a short one. Plans beyond
/// [`MAX_PLAN_DURATION_S`] or [`MAX_PLAN_SAMPLES`] are refused.
pub fn evaluate_with(
    mission: &Mission,
    vehicle: &FlightVehicle,
    opts: &CheckOptions,
) -> Result<CheckResult, CheckError> {
    evaluate_observed(mission, vehicle, opts, &NoProgress)
}

/// [`evaluate_with`], reporting the usable charge drawn by an endurance run (stage
/// [`ENDURANCE_STAGE`], in ‰ of the charge above the reserve) to `progress`.
pub fn evaluate_observed(
    mission: &Mission,
    vehicle: &FlightVehicle,
    opts: &CheckOptions,
    progress: &dyn Progress,
) -> Result<CheckResult, CheckError> {
    let limits = EffectiveLimits::resolve(mission, vehicle);
    let plan = Plan::build(mission, limits.planning_accel_mps2).map_err(|source| {
        CheckError::Trajectory {
            file: mission.path.clone(),
            source,
        }
    })?;
    let dt = mission.dt_s;
    check_plan_size(mission, plan.duration_s())?;
    let n = plan.steps(dt);
    let mut len = n.min(FIRST_WINDOW_SAMPLES);
    let mut path_length_m = None;
    loop {
        // 1: states at t_k = k·Δt, written in place (tasks of at least CHUNK samples,
        // each walking the pieces forward from its first sample's).
        let mut states: Vec<State> = Vec::with_capacity(len);
        states.spare_capacity_mut()[..len]
            .par_chunks_mut(CHUNK)
            .enumerate()
            .for_each(|(c, out)| plan.states_into(dt, c * CHUNK, out));
        // SAFETY: `states_into` wrote every element of every chunk, 0..len.
        unsafe { states.set_len(len) };
        let lap = (len < n).then(|| Prefix {
            lap_samples: n,
            path_length_m: *path_length_m.get_or_insert_with(|| plan_path_length(&plan, dt, n)),
        });
        let full = lap.is_none();
        let r = evaluate_states_impl(
            mission,
            vehicle,
            opts,
            &states,
            plan.duration_s(),
            lap,
            progress,
        )?;
        match r {
            Some(r) => return Ok(r),
            None if !full => len = (2 * len).min(n),
            None => {
                return Err(CheckError::Model {
                    t_s: 0.0,
                    reason: "the whole plan was flown as a prefix".to_owned(),
                })
            }
        }
    }
}

/// Refuses a plan beyond [`MAX_PLAN_DURATION_S`] or [`MAX_PLAN_SAMPLES`], naming the
/// mission file.
fn check_plan_size(mission: &Mission, duration_s: f64) -> Result<(), CheckError> {
    let samples = duration_s / mission.dt_s;
    let why = if duration_s > MAX_PLAN_DURATION_S {
        format!(
            "the plan lasts {duration_s:.0} s, beyond the limit of {MAX_PLAN_DURATION_S:.0} s \
             (48 h)"
        )
    } else if samples >= MAX_PLAN_SAMPLES as f64 {
        format!(
            "the plan has {samples:.0} samples at dt_s = {} s, beyond the limit of \
             {MAX_PLAN_SAMPLES} samples",
            mission.dt_s
        )
    } else {
        return Ok(());
    };
    // The hover at the end, when it makes most of the plan; else the legs and stops.
    let field = if 2.0 * mission.file.hover_s >= duration_s {
        "hover_s"
    } else {
        "waypoints"
    };
    Err(LoadError::param(&mission.path, ParamError::new(field, why)).into())
}

/// The path length of the plan's samples 0..`n`: the sum, in order, of the distances
/// between consecutive positions (the same operations as over a position column),
/// computed a chunk at a time.
fn plan_path_length(plan: &Plan, dt: f64, n: usize) -> f64 {
    let mut buf: Vec<MaybeUninit<State>> = Vec::with_capacity(CHUNK);
    let mut total = 0.0;
    let mut prev: Option<Vec3> = None;
    let mut k0 = 0;
    while k0 < n {
        let m = CHUNK.min(n - k0);
        // SAFETY: MaybeUninit needs no initialisation; `states_into` writes all m.
        unsafe { buf.set_len(m) };
        plan.states_into(dt, k0, &mut buf);
        for st in &buf {
            // SAFETY: written just above.
            let p = unsafe { st.assume_init_ref() }.p;
            if let Some(q) = prev {
                total += v3::norm(v3::sub(p, q));
            }
            prev = Some(p);
        }
        k0 += m;
    }
    total
}

/// The flight handed to [`evaluate_states_impl`] is the first part of a longer lap.
#[derive(Debug, Clone, Copy)]
struct Prefix {
    /// Samples of the whole lap.
    lap_samples: usize,
    /// Path length of the whole lap [m].
    path_length_m: f64,
}

/// The progress stage of an endurance run ([`evaluate_observed`]).
pub const ENDURANCE_STAGE: &str = "endurance (charge used, ‰)";
const PERMILLE: u64 = 1000;

/// A [`ScalarTrace`] that also reports how much of the usable charge (SoC₀ − SoC_min)
/// the run has drawn, in ‰, each time that changes (no result depends on it).
struct ChargeProgress<'t, 'c> {
    trace: ScalarTrace<'t>,
    counter: &'c Counter<'c>,
    soc0: f64,
    usable: f64,
    last: u64,
}

impl<'t, 'c> ChargeProgress<'t, 'c> {
    fn new(trace: ScalarTrace<'t>, counter: &'c Counter<'c>, soc0: f64, soc_min: f64) -> Self {
        Self {
            trace,
            counter,
            soc0,
            usable: soc0 - soc_min,
            last: 0,
        }
    }
}

impl Observer for ChargeProgress<'_, '_> {
    const WANTS_BRANCHES: bool = false;
    const BLOCKS: bool = true;
    #[inline(always)]
    fn step(&mut self, _: &StepRecord<'_>) {}
    #[inline(always)]
    fn block(&mut self, b: &BlockRecord<'_>) {
        self.trace.block(b);
        if let Some(&soc) = b.soc.last() {
            let f = (self.soc0 - soc) / self.usable * PERMILLE as f64;
            if f.is_finite() && f >= (self.last + 1) as f64 {
                self.last = (f as u64).min(PERMILLE);
                self.counter.raise_to(self.last);
            }
        }
    }
}

/// Checks `mission` on `vehicle` flown along `states`, sampled at t_k = k·Δt with the
/// mission's Δt (no I/O). This is the entry point for a timing that is not the mission's
/// own plan, e.g. an optimized speed profile; `mission_time_s` is that timing's duration.
pub fn evaluate_states(
    mission: &Mission,
    vehicle: &FlightVehicle,
    opts: &CheckOptions,
    states: &[State],
    mission_time_s: f64,
) -> Result<CheckResult, CheckError> {
    evaluate_states_impl(
        mission,
        vehicle,
        opts,
        states,
        mission_time_s,
        None,
        &NoProgress,
    )?
    .ok_or_else(|| CheckError::Model {
        t_s: 0.0,
        reason: "the flight was taken for a prefix".to_owned(),
    })
}

/// [`evaluate_states`] on the whole flight (`prefix` = `None`), or on the first part of
/// a longer one: then `None` when the electrical run reached the end of `states` (the
/// battery was not done within them), else the result of the whole flight's run, which
/// stops at the same step.
fn evaluate_states_impl(
    mission: &Mission,
    vehicle: &FlightVehicle,
    opts: &CheckOptions,
    states: &[State],
    mission_time_s: f64,
    prefix: Option<Prefix>,
    progress: &dyn Progress,
) -> Result<Option<CheckResult>, CheckError> {
    let limits = EffectiveLimits::resolve(mission, vehicle);
    let mpath = &mission.path;
    let field_err =
        |field: &str, reason: String| LoadError::param(mpath, ParamError::new(field, reason));
    let dt = mission.dt_s;
    let n = states.len();
    if n == 0 {
        return Err(field_err("waypoints", "the flight has no samples".to_owned()).into());
    }
    // Samples of the whole lap (more than `n` when `states` is its first part).
    let lap_n = prefix.map_or(n, |p| p.lap_samples.max(n));
    let env = mission.environment;
    let rho = env.rho_kg_m3;
    let mass = vehicle.airframe.mass_kg + mission.file.payload_mass_kg;
    let airframe = Airframe {
        mass_kg: mass,
        ..vehicle.airframe
    };
    let hover_t = mass * GRAVITY_M_S2 / 4.0;
    let rotor = &vehicle.rotor;
    let mixer = vehicle.mixer(hover_t, rho).map_err(|e| {
        field_err(
            "vehicle",
            format!("{}: {e}", vehicle.vehicle.path.display()),
        )
    })?;
    let hubs = std::array::from_fn(|i| mixer.rotors()[i].position_m);
    let hop = rotor
        .evaluate(hover_t, 0.0, 0.0, rho)
        .map_err(|e| CheckError::Model {
            t_s: 0.0,
            reason: e.to_string(),
        })?;

    // 2: yaw, made by each task of the chain for its samples (`YawGen`).
    // 3–6: flatness, mixer, rotors.
    check_airframe_env(&airframe, &env).map_err(|e| CheckError::Model {
        t_s: 0.0,
        reason: e.to_string(),
    })?;
    let chain = Chain {
        airframe,
        env,
        mixer,
        rotor: RotorKernel::new(rotor, rho).map_err(|e| CheckError::Model {
            t_s: 0.0,
            reason: e.to_string(),
        })?,
        hubs,
    };
    // Chunks in parallel, in order, each written in place. The chain is a pure function
    // of (v, a, j, snap, yaw) (position does not enter: no ground effect), so a sample
    // whose derivatives equal its predecessor's (hovers, rests, constant-velocity
    // cruise) reuses its output: identical results whatever the chunking.
    // The energy model's inputs (row-major, 4 per sample) are written by the same tasks;
    // the outputs stay in their chunks (no serial copy or initialisation of them).
    // The output columns are written in place by the tasks, without a serial
    // initialisation pass: each task writes every element of its share.
    let mut tilt_deg: Vec<f64> = Vec::with_capacity(n);
    let mut thrust_n: Vec<f64> = Vec::with_capacity(n);
    let mut rotor_thrust_n: Vec<[f64; 4]> = Vec::with_capacity(n);
    let mut omega_rad_s: Vec<[f64; 4]> = Vec::with_capacity(n);
    let mut torque_nm: Vec<[f64; 4]> = Vec::with_capacity(n);
    let mut attitude_ok: Vec<bool> = Vec::with_capacity(n);
    let mut omega: Vec<f64> = Vec::with_capacity(4 * n);
    let mut torque: Vec<f64> = Vec::with_capacity(4 * n);
    // The electrical model's vehicle and options, needed before the chain: the run is
    // fed chunk by chunk while the chain goes on (below).
    let mut pt = vehicle.vehicle.powertrain.clone();
    let loads = &vehicle.vehicle.file.loads;
    pt.i_aux_a = mission.file.i_payload_a.unwrap_or(loads.i_payload_a)
        + mission.file.i_fcs_a.unwrap_or(loads.i_fcs_a);
    let soc0 = vehicle.vehicle.powertrain.battery.params.soc_initial;
    let run_opts = RunOptions {
        model: mission.file.battery_model.into(),
        // A prefix is flown once: its run must end on the battery within it.
        repeat: opts.endurance && prefix.is_none(),
        max_time_s: None,
        soc_initial: soc0,
        soc_min: if opts.endurance {
            limits.soc_reserve
        } else {
            0.0
        },
        v_cutoff_v: opts.endurance.then_some(limits.v_cutoff_v),
    };
    let soc_min = run_opts.soc_min;
    // An endurance run's progress: the usable charge drawn, in ‰ (the run's own stop).
    let charge_counter = opts
        .endurance
        .then(|| Counter::new(progress, ENDURANCE_STAGE, PERMILLE));
    let mut trace = Trace::with_capacity(0, n);
    let chunks = n.div_ceil(CHUNK);
    // Chunks are claimed in order by the workers; a worker that finishes one and finds
    // the run free (`try_lock`) feeds it every finished chunk in order, so the serial
    // run follows the chain instead of starting after it. The run is the same bits as
    // one `run` over all rows however it is fed (`Runner`), and the first failing
    // sample's error is still returned (results are combined in chunk order). A run
    // that cannot be fed (an endurance run repeats its lap; options it refuses) is left
    // to `run` after the chain, which gives its errors in their usual order.
    let finished: Vec<std::sync::OnceLock<(&[f64], &[f64])>> =
        (0..chunks).map(|_| std::sync::OnceLock::new()).collect();
    let fed_trace = FedTrace {
        trace: &mut trace,
        rows: &finished,
        pt: &pt,
        rotor,
        rho,
        duty_max: limits.duty_max,
        limit: None,
        hint: 0,
        missing: false,
        cols: FedColumns {
            duty: (0..4).map(|_| Vec::with_capacity(n)).collect(),
            i_eps: (0..4).map(|_| Vec::with_capacity(n)).collect(),
            thrust_max_n: Ok(Vec::with_capacity(n)),
        },
    };
    let stream = Runner::new(&pt, dt, 4, n, &run_opts, fed_trace)
        .ok()
        .map(|r| {
            std::sync::Mutex::new(Fed {
                runner: r,
                next: 0,
                failed: false,
            })
        });
    let feed = |f: &mut Fed<'_, '_, '_>| {
        while let Some(&(om, tq)) = finished.get(f.next).and_then(|c| c.get()) {
            if !f.failed && f.runner.feed(om, tq).is_err() {
                f.failed = true;
            }
            f.next += 1;
        }
    };
    type Cols<'c> = (
        &'c mut [MaybeUninit<f64>],
        &'c mut [MaybeUninit<f64>],
        &'c mut [MaybeUninit<[f64; 4]>],
        &'c mut [MaybeUninit<[f64; 4]>],
        &'c mut [MaybeUninit<[f64; 4]>],
        &'c mut [MaybeUninit<bool>],
        &'c mut [MaybeUninit<f64>],
        &'c mut [MaybeUninit<f64>],
    );
    let work: Vec<std::sync::Mutex<Option<Cols<'_>>>> = tilt_deg.spare_capacity_mut()[..n]
        .chunks_mut(CHUNK)
        .zip(thrust_n.spare_capacity_mut()[..n].chunks_mut(CHUNK))
        .zip(rotor_thrust_n.spare_capacity_mut()[..n].chunks_mut(CHUNK))
        .zip(omega_rad_s.spare_capacity_mut()[..n].chunks_mut(CHUNK))
        .zip(torque_nm.spare_capacity_mut()[..n].chunks_mut(CHUNK))
        .zip(attitude_ok.spare_capacity_mut()[..n].chunks_mut(CHUNK))
        .zip(omega.spare_capacity_mut()[..4 * n].chunks_mut(4 * CHUNK))
        .zip(torque.spare_capacity_mut()[..4 * n].chunks_mut(4 * CHUNK))
        .map(|(((((((a, b), c), d), e), f), g), h)| {
            std::sync::Mutex::new(Some((a, b, c, d, e, f, g, h)))
        })
        .collect();
    // The per-sample series of the states (t_k, position, speed, acceleration), written
    // by the worker of each chunk right after its chain, while the chunk's states are
    // still in cache (one pass over the large states instead of four after the chain).
    let mut t_s: Vec<f64> = Vec::with_capacity(n);
    let mut position_m: Vec<Vec3> = Vec::with_capacity(n);
    let mut speed_mps: Vec<f64> = Vec::with_capacity(n);
    let mut accel_mps2: Vec<f64> = Vec::with_capacity(n);
    type KinCols<'c> = (
        &'c mut [MaybeUninit<f64>],
        &'c mut [MaybeUninit<Vec3>],
        &'c mut [MaybeUninit<f64>],
        &'c mut [MaybeUninit<f64>],
    );
    let kin_work: Vec<std::sync::Mutex<Option<KinCols<'_>>>> = t_s.spare_capacity_mut()[..n]
        .chunks_mut(CHUNK)
        .zip(position_m.spare_capacity_mut()[..n].chunks_mut(CHUNK))
        .zip(speed_mps.spare_capacity_mut()[..n].chunks_mut(CHUNK))
        .zip(accel_mps2.spare_capacity_mut()[..n].chunks_mut(CHUNK))
        .map(|(((a, b), c), d)| std::sync::Mutex::new(Some((a, b, c, d))))
        .collect();
    let results: Vec<std::sync::OnceLock<Result<RowCheck, CheckError>>> =
        (0..chunks).map(|_| std::sync::OnceLock::new()).collect();
    let claim = std::sync::atomic::AtomicUsize::new(0);
    let workers = rayon::current_num_threads().min(chunks).max(1);
    (0..workers).into_par_iter().for_each(|_| loop {
        let c = claim.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        if c >= chunks {
            break;
        }
        let taken = work[c].lock().map(|mut w| w.take()).ok().flatten();
        let Some((tilt, thrust, rotor_thrust, om, tq, ok, omr, tqr)) = taken else {
            continue;
        };
        let cols = ChainCols {
            tilt,
            thrust,
            rotor_thrust,
            omega: om,
            torque: tq,
            attitude_ok: ok,
            omega_rows: &mut *omr,
            torque_rows: &mut *tqr,
            rows_check: RowCheck::default(),
        };
        let yaw0 = YawGen::starting_at(mission, states, c * CHUNK);
        let r = chain.chunk(states, yaw0, c * CHUNK, dt, cols);
        if let Some((ts, pos, speed, accel)) =
            kin_work[c].lock().map(|mut w| w.take()).ok().flatten()
        {
            let k0 = c * CHUNK;
            for (j, st) in states[k0..k0 + ts.len()].iter().enumerate() {
                ts[j].write((k0 + j) as f64 * dt);
                pos[j].write(st.p);
                speed[j].write(v3::norm(st.v));
                accel[j].write(v3::norm(st.a));
            }
        }
        if r.is_ok() {
            if let Some(st) = &stream {
                // SAFETY: the chunk returned Ok, so it wrote every element of its rows
                // (`Chain::chunk_lanes` puts each sample of its share); the mutable
                // borrow given to it has ended, and these shared views are the only
                // ones left of this chunk until the vectors take their length.
                let rows = unsafe {
                    (
                        &*(omr as *const [MaybeUninit<f64>] as *const [f64]),
                        &*(tqr as *const [MaybeUninit<f64>] as *const [f64]),
                    )
                };
                let _ = finished[c].set(rows);
                if let Ok(mut f) = st.try_lock() {
                    feed(&mut f);
                }
            }
        }
        let _ = results[c].set(r);
    });
    drop(work);
    // Every chunk was claimed once and each claim took its kinematic columns (a lock
    // poisoned by a panic re-raises it from the join above).
    let kin_done = kin_work
        .into_iter()
        .all(|w| w.into_inner().is_ok_and(|w| w.is_none()));
    let done: Vec<Result<RowCheck, CheckError>> = results
        .into_iter()
        .map(|r| {
            r.into_inner().unwrap_or_else(|| {
                Err(CheckError::Model {
                    t_s: 0.0,
                    reason: "a chunk of the chain was not evaluated".to_owned(),
                })
            })
        })
        .collect();
    // The first failing sample's error, whatever the scheduling.
    let rows_check = done
        .into_iter()
        .try_fold(RowCheck::default(), |acc, r| r.map(|c| acc.and(c)))?;
    // The chunks no worker fed (it found the run busy), in order; the summary unless
    // the rows were refused (then `run` below gives the error).
    let streamed: Option<(RunSummary, FedColumns)> = stream.and_then(|m| {
        let mut f = m.into_inner().ok()?;
        feed(&mut f);
        if f.failed {
            return None;
        }
        let (s, obs) = f.runner.finish().ok()?;
        if obs.missing {
            return None;
        }
        let mut cols = obs.cols;
        if let Some(Err(e)) = obs.limit {
            cols.thrust_max_n = Err(e);
        }
        Some((s, cols))
    });
    drop(finished);
    if streamed.is_none() {
        trace = Trace::with_capacity(0, n);
    }
    // SAFETY: every task returned Ok, so every element 0..n (0..4n for the rows) of
    // each column was written (`Chain::chunk_lanes` puts each sample of its share).
    if !kin_done {
        return Err(CheckError::Model {
            t_s: 0.0,
            reason: "a chunk of the chain was not evaluated".to_owned(),
        });
    }
    // SAFETY (the four series of the states): every chunk's were written by its worker
    // (`kin_done`), each element of its share.
    unsafe {
        t_s.set_len(n);
        position_m.set_len(n);
        speed_mps.set_len(n);
        accel_mps2.set_len(n);
        tilt_deg.set_len(n);
        thrust_n.set_len(n);
        rotor_thrust_n.set_len(n);
        omega_rad_s.set_len(n);
        torque_nm.set_len(n);
        attitude_ok.set_len(n);
        omega.set_len(4 * n);
        torque.set_len(4 * n);
    }
    let outs = Outs {
        rotor_thrust_n: &rotor_thrust_n,
        attitude_ok: &attitude_ok,
    };
    let ctx_samples = SampleView { states, outs, dt };
    // The electrical model's results (already there when it was fed; else `run` now) and
    // the constraints on its trace, while the other task checks the kinematic
    // constraints on the per-sample series: neither
    // needs the other's results, and each side computes exactly what the sequential
    // version did, so the bytes out do not change.
    let (energy_side, (path_length_m, kinematic)) = rayon::join(
        || -> Result<_, CheckError> {
            let inputs = RotorInputs::from_rows_checked(dt, 4, omega, torque, rows_check)?;
            if opts.endurance && limits.soc_reserve >= soc0 {
                return Err(field_err(
                    "constraints.soc_reserve",
                    format!(
                        "{} is not below the vehicle's initial SoC {soc0}",
                        limits.soc_reserve
                    ),
                )
                .into());
            }
            // The per-rotor duty and branch current are computed after the run, one
            // rotor per task (the same values the step loop would have recorded), while
            // the rotor thrust limit at each step's V_B is looked up.
            // A fed run has them already (`FedTrace`).
            let mut trace = trace;
            let (summary, thrust_max_n) = match streamed {
                Some((s, cols)) => {
                    trace.duty = cols.duty;
                    trace.i_eps = cols.i_eps;
                    (s, cols.thrust_max_n?)
                }
                None => {
                    let summary = match &charge_counter {
                        Some(c) => run(
                            &pt,
                            &inputs,
                            &run_opts,
                            &mut ChargeProgress::new(ScalarTrace(&mut trace), c, soc0, soc_min),
                        )?,
                        None => run(&pt, &inputs, &run_opts, &mut ScalarTrace(&mut trace))?,
                    };
                    let (thrust_max_n, (duty, i_eps)) = rayon::join(
                        || -> Result<Vec<f64>, CheckError> {
                            let tl = ThrustLimit::new(rotor, &pt, rho)?;
                            let mut hint = 0;
                            Ok(trace
                                .v_b
                                .iter()
                                .map(|&v| tl.at(limits.duty_max * v, &mut hint))
                                .collect())
                        },
                        || trace.branch_columns(&pt, &inputs),
                    );
                    trace.duty = duty;
                    trace.i_eps = i_eps;
                    (summary, thrust_max_n?)
                }
            };
            if prefix.is_some() && summary.end_reason == EndReason::InputsExhausted {
                // The battery outlasts this prefix: the caller tries a longer one.
                return Ok(None);
            }
            if let Some(c) = &charge_counter {
                c.finish();
            }
            let ctx = Ctx {
                samples: ctx_samples,
                trace: &trace,
                thrust_max_n: &thrust_max_n,
                limits: &limits,
            };
            let mut constraints = Vec::new();
            let mut endurance = None;
            if opts.endurance {
                let hard = ctx.first_saturation();
                let end_k = hard.map_or(trace.len(), |(k, _)| k);
                let laps = end_k as f64 / lap_n as f64;
                let laps_completed = (end_k / lap_n) as u64;
                let end_reason = match hard {
                    Some((_, why)) => why,
                    None => summary.end_reason.name(),
                };
                endurance = Some(Endurance {
                    laps_completed,
                    laps,
                    flight_time_s: end_k as f64 * dt,
                    end_reason,
                    lap_time_s: lap_n as f64 * dt,
                });
                let pos = |k: usize| states[trace.input_row.get(k).copied().unwrap_or(0)].p;
                let ok = laps_completed >= 1;
                constraints.push(ConstraintResult {
                    constraint: "endurance_laps",
                    unit: "laps",
                    sense: "min",
                    value: laps,
                    limit: 1.0,
                    margin: laps - 1.0,
                    t_s: end_k as f64 * dt,
                    position_m: pos(end_k.saturating_sub(1)),
                    satisfied: ok,
                    first_violation_t_s: (!ok).then_some(end_k as f64 * dt),
                    violating_steps: u64::from(!ok),
                });
            } else {
                let (first, thrust) = rayon::join(
                    || {
                        [
                            ctx.battery_voltage(&summary),
                            ctx.soc_reserve(&summary),
                            ctx.mission_complete(&summary, lap_n),
                            ctx.esc_duty(),
                        ]
                    },
                    || ctx.rotor_thrust_max(),
                );
                constraints.extend(first);
                constraints.push(thrust);
            }
            Ok(Some((summary, trace, thrust_max_n, constraints, endurance)))
        },
        || {
            // From the compact position column (the same values as the states').
            let path_length_m: f64 = position_m
                .windows(2)
                .map(|w| v3::norm(v3::sub(w[1], w[0])))
                .sum();
            let ks = KinematicScan {
                samples: ctx_samples,
            };
            let kinematic = [
                ks.rotor_thrust_min(),
                ks.kinematic("tilt", "deg", &tilt_deg, limits.max_tilt_deg, 0.0),
                ks.kinematic(
                    "speed",
                    "m/s",
                    &speed_mps,
                    limits.max_speed_mps,
                    KINEMATIC_TOLERANCE,
                ),
                ks.kinematic(
                    "acceleration",
                    "m/s²",
                    &accel_mps2,
                    limits.max_accel_mps2,
                    KINEMATIC_TOLERANCE,
                ),
            ];
            (path_length_m, kinematic)
        },
    );
    let Some((mut summary, trace, thrust_max_n, mut constraints, endurance)) = energy_side? else {
        return Ok(None);
    };
    if prefix.is_some() {
        // Laps of the whole plan's inputs, as the whole plan's run counts them.
        summary.laps = summary.steps as f64 / lap_n as f64;
    }
    let path_length_m = prefix.map_or(path_length_m, |p| p.path_length_m);
    let samples = Samples {
        t_s,
        position_m,
        speed_mps,
        accel_mps2,
        tilt_deg,
        thrust_n,
        rotor_thrust_n,
        omega_rad_s,
        torque_nm,
        attitude_ok,
    };
    constraints.extend(kinematic);
    let feasible = constraints.iter().all(|c| c.satisfied);
    Ok(Some(CheckResult {
        feasible,
        limits,
        mass_kg: mass,
        rho_kg_m3: rho,
        mission_time_s,
        path_length_m,
        hover: HoverPoint {
            thrust_per_rotor_n: hover_t,
            rpm: hop.rpm,
            torque_nm: hop.torque_nm,
            power_w: hop.power_w,
        },
        calibration: vehicle.calibration.clone(),
        summary,
        constraints,
        endurance,
        samples,
        trace,
        thrust_max_n,
    }))
}

/// The per-sample inputs of the constraint evaluators: t_k = k·Δt (the same values as
/// [`Samples::t_s`]), positions from the states, and the chain's outputs.
#[derive(Clone, Copy)]
struct SampleView<'a> {
    states: &'a [State],
    outs: Outs<'a>,
    dt: f64,
}

/// The chain's outputs the constraint evaluators read.
#[derive(Clone, Copy)]
struct Outs<'a> {
    rotor_thrust_n: &'a [[f64; 4]],
    attitude_ok: &'a [bool],
}

impl SampleView<'_> {
    #[inline]
    fn t(&self, i: usize) -> f64 {
        i as f64 * self.dt
    }
    #[inline]
    fn pos(&self, i: usize) -> Vec3 {
        self.states[i].p
    }

    /// A constraint judged per sample (index `w.idx` is a sample).
    fn result(
        &self,
        name: &'static str,
        unit: &'static str,
        sense: &'static str,
        w: Worst,
    ) -> ConstraintResult {
        w.result(name, unit, sense, |k| self.t(k), self.pos(w.idx))
    }
}

/// The constraints that need only the samples (no electrical trace).
struct KinematicScan<'a> {
    samples: SampleView<'a>,
}

impl KinematicScan<'_> {
    fn rotor_thrust_min(&self) -> ConstraintResult {
        let mut w = Worst::new();
        let outs = self.samples.outs;
        for (i, (rt, &ok)) in outs.rotor_thrust_n.iter().zip(outs.attitude_ok).enumerate() {
            let t = rt.iter().copied().fold(f64::INFINITY, f64::min);
            // No attitude (free fall, heading singular) counts as an infeasible wrench.
            let m = if ok { t } else { t.min(0.0) };
            w.see(i, t, 0.0, m, t < 0.0 || !ok);
        }
        self.samples.result("rotor_thrust_min", "N", "min", w)
    }

    fn kinematic(
        &self,
        name: &'static str,
        unit: &'static str,
        values: &[f64],
        lim: f64,
        tol: f64,
    ) -> ConstraintResult {
        let mut w = Worst::new();
        for (i, &v) in values.iter().enumerate() {
            w.see(i, v, lim, lim - v, v > lim * (1.0 + tol));
        }
        self.samples.result(name, unit, "max", w)
    }
}

/// What the constraint evaluators on the electrical trace look at.
struct Ctx<'a> {
    samples: SampleView<'a>,
    trace: &'a Trace,
    thrust_max_n: &'a [f64],
    limits: &'a EffectiveLimits,
}

/// Running worst value of a constraint.
#[derive(Clone, Copy)]
struct Worst {
    idx: usize,
    value: f64,
    limit: f64,
    margin: f64,
    first: Option<usize>,
    count: u64,
}

impl Worst {
    fn new() -> Self {
        Self {
            idx: 0,
            value: f64::NAN,
            limit: f64::NAN,
            margin: f64::INFINITY,
            first: None,
            count: 0,
        }
    }
    /// Sees index `i` with `value`, `limit` and signed `margin` (< −tol: violated).
    fn see(&mut self, i: usize, value: f64, limit: f64, margin: f64, violated: bool) {
        if violated {
            self.count += 1;
            self.first.get_or_insert(i);
        }
        if margin < self.margin {
            self.margin = margin;
            self.idx = i;
            self.value = value;
            self.limit = limit;
        }
    }
    /// The verdict of constraint `name`: `t` maps an index of this scan to its time,
    /// `position_m` is where the worst value was seen.
    fn result(
        self,
        name: &'static str,
        unit: &'static str,
        sense: &'static str,
        t: impl Fn(usize) -> f64,
        position_m: Vec3,
    ) -> ConstraintResult {
        ConstraintResult {
            constraint: name,
            unit,
            sense,
            value: self.value,
            limit: self.limit,
            margin: self.margin,
            t_s: t(self.idx),
            position_m,
            satisfied: self.count == 0,
            first_violation_t_s: self.first.map(t),
            violating_steps: self.count,
        }
    }
}

impl Ctx<'_> {
    fn row(&self, k: usize) -> usize {
        self.trace.input_row.get(k).copied().unwrap_or(0)
    }
    fn t_step(&self, k: usize) -> f64 {
        self.trace.t_s.get(k).copied().unwrap_or(0.0)
    }

    /// A constraint judged per electrical step (index `w.idx` is a step).
    fn result(
        &self,
        name: &'static str,
        unit: &'static str,
        sense: &'static str,
        w: Worst,
    ) -> ConstraintResult {
        w.result(
            name,
            unit,
            sense,
            |k| self.t_step(k),
            self.samples.pos(self.row(w.idx)),
        )
    }

    fn battery_voltage(&self, s: &RunSummary) -> ConstraintResult {
        let lim = self.limits.v_cutoff_v;
        let mut w = Worst::new();
        for (k, &v) in self.trace.v_b.iter().enumerate() {
            w.see(k, v, lim, v - lim, v < lim);
        }
        let mut r = self.result("battery_voltage", "V", "min", w);
        // The state after the last step is part of the flight too.
        if s.v_b_end_v - lim < r.margin {
            r.value = s.v_b_end_v;
            r.margin = s.v_b_end_v - lim;
            r.t_s = s.flight_time_s;
            r.position_m = self.end_position();
        }
        if s.v_b_end_v < lim {
            r.satisfied = false;
            r.violating_steps += 1;
            r.first_violation_t_s.get_or_insert(s.flight_time_s);
        }
        r
    }

    fn end_position(&self) -> Vec3 {
        let k = self.trace.len().saturating_sub(1);
        self.samples.pos(self.row(k))
    }

    fn soc_reserve(&self, s: &RunSummary) -> ConstraintResult {
        let lim = self.limits.soc_reserve;
        let m = s.soc_end - lim;
        let ok = m >= 0.0;
        ConstraintResult {
            constraint: "soc_reserve",
            unit: "",
            sense: "min",
            value: s.soc_end,
            limit: lim,
            margin: m,
            t_s: s.flight_time_s,
            position_m: self.end_position(),
            satisfied: ok,
            first_violation_t_s: if ok {
                None
            } else {
                self.trace
                    .soc
                    .iter()
                    .position(|&x| x < lim)
                    .map(|k| self.t_step(k))
                    .or(Some(s.flight_time_s))
            },
            violating_steps: if ok {
                0
            } else {
                self.trace.soc.iter().filter(|&&x| x < lim).count().max(1) as u64
            },
        }
    }

    fn mission_complete(&self, s: &RunSummary, n: usize) -> ConstraintResult {
        let lap = n as f64 * s.dt_s;
        let ok = s.end_reason == EndReason::InputsExhausted;
        ConstraintResult {
            constraint: "mission_complete",
            unit: "s",
            sense: "min",
            value: s.flight_time_s,
            limit: lap,
            margin: s.flight_time_s - lap,
            t_s: s.flight_time_s,
            position_m: self.end_position(),
            satisfied: ok,
            first_violation_t_s: (!ok).then_some(s.flight_time_s),
            violating_steps: if ok {
                0
            } else {
                (n as u64).saturating_sub(s.steps)
            },
        }
    }

    fn esc_duty(&self) -> ConstraintResult {
        let lim = self.limits.duty_max;
        // Largest duty per step, column by column (max is exact: the same value as a
        // fold over the rotors of each step).
        let mut d_max = vec![0.0f64; self.trace.len()];
        for col in &self.trace.duty {
            for (m, &d) in d_max.iter_mut().zip(col) {
                *m = m.max(d);
            }
        }
        let mut w = Worst::new();
        for (k, &d) in d_max.iter().enumerate() {
            w.see(k, d, lim, lim - d, d > lim);
        }
        self.result("esc_duty", "", "max", w)
    }

    fn rotor_thrust_max(&self) -> ConstraintResult {
        let mut w = Worst::new();
        for (k, &tmax) in self.thrust_max_n.iter().enumerate() {
            let t = self.samples.outs.rotor_thrust_n[self.row(k)]
                .iter()
                .copied()
                .fold(f64::NEG_INFINITY, f64::max);
            w.see(k, t, tmax, tmax - t, t > tmax);
        }
        self.result("rotor_thrust_max", "N", "max", w)
    }

    /// First step where the ESC saturates or a rotor needs more than its maximum
    /// thrust: the end of an endurance run.
    fn first_saturation(&self) -> Option<(usize, &'static str)> {
        let lim = self.limits.duty_max;
        (0..self.trace.len()).find_map(|k| {
            if self.trace.duty.iter().any(|c| c[k] > lim) {
                return Some((k, "esc_saturation"));
            }
            let t = self.samples.outs.rotor_thrust_n[self.row(k)]
                .iter()
                .copied()
                .fold(f64::NEG_INFINITY, f64::max);
            (t > self.thrust_max_n[k]).then_some((k, "rotor_thrust_max"))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::heading;

    #[test]
    fn heading_equals_atan2_bit_for_bit() {
        let xs = [
            0.0,
            -0.0,
            1e-300,
            -1e-300,
            0.3,
            -0.3,
            12.0,
            -12.0,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
        ];
        for &vy in &xs {
            for &vx in &xs {
                let (a, b) = (heading(vy, vx), vy.atan2(vx));
                assert!(
                    a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan()),
                    "atan2({vy}, {vx}): {a} vs {b}"
                );
            }
        }
    }
}
