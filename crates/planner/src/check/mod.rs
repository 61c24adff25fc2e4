//! The pre-flight feasibility check (docs/planner.md#feasibility-verdict): mission → minimum-snap trajectory
//! → differential flatness → mixer → momentum-theory rotors → the electrical model →
//! verdict.
//!
//! Per sample k (Δt = the mission's `dt_s`):
//! 1. p, v, a, j, snap from the piecewise minimum-snap plan (Mellinger & Kumar 2011,
//!    Richter–Bry–Roy closed form; times from one trapezoid per rest-to-rest move, its
//!    ramps at [`RAMP_ACCEL_FRACTION`] of the planning acceleration
//!    ([`allocate_times_along_move`](sortie_trajectory::allocate_times_along_move)) refined by [`fit_to_limits`](sortie_trajectory::fit_to_limits)); rest at the start,
//!    at every stop and at the end;
//! 2. yaw ψ, ψ̇, ψ̈ (constant, or along the horizontal velocity);
//! 3. [`flat_to_state`](sortie_dynamics::flatness::flat_to_state): thrust T, attitude R, body rates ω and torques τ, with the
//!    mission's wind and density (mass = vehicle + payload);
//! 4. [`Mixer::allocate_in_air`](sortie_dynamics::mixer::Mixer::allocate_in_air): rotor thrusts T_i for the thrust and the rigid-body
//!    torque minus the vehicle's aerodynamic moment (none unless the vehicle file has
//!    `[airframe.aero_moment]`); a negative T_i is an infeasible wrench: a violation; the
//!    rotor is then fed T_i = 0, never NaN;
//! 5. per rotor the airspeed of its hub relative to the air, body frame,
//!    `u_i = Rᵀ(v − w) + ω × r_i`: V_⊥ = u_i·e_z (positive when the air enters the disk
//!    from above, as in climb, the sign convention of
//!    [`RotorModel::evaluate`](sortie_dynamics::rotor::RotorModel::evaluate)), and
//!    V_∥ = ‖(u_i,x, u_i,y)‖;
//! 6. `RotorModel::evaluate` → rotor speed Ω_i and shaft torque Q_i = P_i/Ω_i.
//!
//! The stages, one module each, a value flowing down from one to the next:
//! `plan` (the plan and its states, step 1) → `states` (yaw and the series read off
//! the states, step 2) → `chain` (steps 3–6 per sample) → `electrical` (the
//! electrical run, fed while the chain goes on) → `constraints` → `verdict`
//! ([`CheckResult`]). [`CheckWorkspace`] keeps their buffers from one check to the next.
//!
//! Steps 1–6 run in parallel (rayon workers claim fixed chunks in order; results are
//! combined in chunk order: deterministic); the same tasks write the energy model's
//! row-major inputs and the per-sample series of the states. The electrical model
//! (paper eq. 1–15) is fed those rows chunk by chunk while the chain goes on
//! ([`Runner`](sortie_energy::Runner), bit-identical to one [`sortie_energy::run()`]): whichever worker finishes a
//! chunk and finds the run free advances it over every finished chunk in order, and its
//! observer records the [`ScalarTrace`](sortie_energy::ScalarTrace) columns, each rotor's duty and branch current
//! and the rotor thrust limit block by block. Endurance runs (a repeated lap) take the
//! plain path: [`sortie_energy::run()`] after the chain, then [`Trace::branch_columns`].
//! The constraints on the trace are then evaluated while a second task evaluates the
//! kinematic constraints (`rayon::join`; neither side reads the other's results, so the
//! outputs are those of a sequential evaluation, bit for bit). Neglected: rotor inertia
//! (motor acceleration torque), rotor–rotor and ground interference, payload inertia.

mod chain;
mod constraints;
mod electrical;
mod interval;
mod plan;
mod states;
mod verdict;
mod workspace;

use sortie_energy::{
    BatteryState, EndReason, InputError, ParamError, RotorInputs, RowCheck, RunSummary, Trace,
};
use thiserror::Error;

use crate::mission::Mission;
use crate::progress::{Counter, NoProgress, Progress};
use crate::vehicle::{FlightVehicle, LoadError};
use sortie_dynamics::flatness::{v3, Airframe, GRAVITY_M_S2};
use sortie_trajectory::{State, TrajectoryError};

pub use constraints::{ConstraintResult, EffectiveLimits, Endurance};
pub use electrical::ENDURANCE_STAGE;
pub use interval::{
    prediction_interval, IntervalEnd, IntervalUnknown, PredictionInterval, DEFAULT_CONFIDENCE,
};
pub use plan::{Plan, PlanPiece, StepHint, RAMP_ACCEL_FRACTION, SUBDIVIDE_MIN_M, SUBDIVIDE_S};
pub use verdict::{CheckResult, HoverPoint, Margin, Samples, Violation};
pub use workspace::CheckWorkspace;

use chain::{Chain, Rows};
use constraints::{Ctx, SampleView};
use electrical::{FedColumns, FedRun, RunSpec, Setup, PERMILLE};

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
    /// An analysis that does not apply to this check, e.g. the point of no return
    /// ([`crate::safe_return::analyse`]) of an endurance check.
    #[error("{0}")]
    NotApplicable(String),
    /// The flight model failed on a sample (should not happen for validated inputs).
    #[error("flight model at t = {t_s:.3} s: {reason}")]
    Model {
        /// Time of the sample \[s\].
        t_s: f64,
        /// What failed.
        reason: String,
    },
}

/// Options of [`evaluate_with`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CheckOptions {
    /// Repeat the mission as a lap until the reserve, the cut-off or saturation.
    pub endurance: bool,
    /// Fly the mission from this battery state instead of the vehicle's initial state
    /// ([`RunOptions::resume`](sortie_energy::RunOptions::resume): its SoC replaces the
    /// vehicle's `soc_initial`), e.g. the state another check's trace reached
    /// ([`Trace::state_at`]): the return to home of [`crate::safe_return`]. `None`: the
    /// vehicle's initial state at rest.
    pub resume: Option<BatteryState>,
}

/// Longest plan [`evaluate_with`] accepts, in samples (t_k = k·Δt): 2²⁷ ≈ 1.3·10⁸, e.g.
/// 15.5 days of flight at the default Δt = 0.01 s or 37 h at 1 ms. Within it memory stays
/// bounded by where the battery is done, not by the plan (see [`evaluate_with`]); a plan
/// the battery outlasts allocates its whole flight (about 0.6 kB a sample).
pub const MAX_PLAN_SAMPLES: usize = 1 << 27;

/// Longest plan [`evaluate_with`] accepts \[s\]: 48 h, far beyond any battery flight.
pub const MAX_PLAN_DURATION_S: f64 = 48.0 * 3600.0;

/// Samples of the first part of a long plan that [`evaluate_with`] flies before the rest
/// (2¹⁷ = 131 072, 21.8 min at Δt = 0.01 s); each further try doubles it.
pub const FIRST_WINDOW_SAMPLES: usize = 1 << 17;

/// Checks `mission` on `vehicle` (no I/O): see the module docs.
pub fn evaluate(mission: &Mission, vehicle: &FlightVehicle) -> Result<CheckResult, CheckError> {
    evaluate_with(mission, vehicle, &CheckOptions::default())
}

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
    evaluate_observed_in(&mut CheckWorkspace::new(), mission, vehicle, opts, progress)
}

/// [`evaluate_observed`] in the buffers of `ws` (the same result whatever `ws` held).
pub fn evaluate_observed_in(
    ws: &mut CheckWorkspace,
    mission: &Mission,
    vehicle: &FlightVehicle,
    opts: &CheckOptions,
    progress: &dyn Progress,
) -> Result<CheckResult, CheckError> {
    refuse_a_payload_the_rotors_cannot_lift(mission, vehicle)?;
    let limits = EffectiveLimits::resolve(mission, vehicle);
    let plan = Plan::build(mission, limits.planning_accel_mps2).map_err(|source| {
        CheckError::Trajectory {
            file: mission.path.clone(),
            source,
        }
    })?;
    let dt = mission.dt_s;
    plan::check_plan_size(mission, plan.duration_s())?;
    let n = plan.steps(dt);
    let mut len = n.min(FIRST_WINDOW_SAMPLES);
    let mut path_length_m = None;
    loop {
        plan::fill_states(&plan, dt, len, &mut ws.states);
        let lap = (len < n).then(|| Prefix {
            lap_samples: n,
            path_length_m: *path_length_m.get_or_insert_with(|| plan::path_length(&plan, dt, n)),
        });
        let full = lap.is_none();
        let states = std::mem::take(&mut ws.states);
        let flight = Flight {
            mission,
            vehicle,
            opts,
            states: &states,
            mission_time_s: plan.duration_s(),
            prefix: lap,
        };
        let r = fly(ws, &flight, progress);
        ws.states = states;
        match r? {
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

/// A payload with which the vehicle needs more thrust per rotor to hover than its
/// propeller table gives at its top speed is an input error (a mass in grams, say), named
/// on the mission's `payload_mass_kg`: every figure of a run would be the rotor model far
/// outside its table. (The vehicle alone is checked when its file is loaded; the envelope,
/// whose question is which payloads can hover, answers "cannot" instead.)
fn refuse_a_payload_the_rotors_cannot_lift(
    mission: &Mission,
    vehicle: &FlightVehicle,
) -> Result<(), CheckError> {
    let Some(t_max) = vehicle.calibration.table_max_thrust_n else {
        return Ok(());
    };
    let payload = mission.file.payload_mass_kg;
    let rotors = vehicle.vehicle.powertrain.rotors as f64;
    let hover = (vehicle.airframe.mass_kg + payload) * GRAVITY_M_S2 / rotors;
    if hover <= t_max {
        return Ok(());
    }
    Err(CheckError::Input(LoadError::param(
        &mission.path,
        sortie_energy::ParamError::new(
            "payload_mass_kg",
            format!(
                "{payload} kg on the {} kg vehicle needs {hover:.1} N per rotor to hover, more \
                 than the {t_max:.1} N its propeller table gives at its top speed: the rotors \
                 cannot lift it (a mass in grams?)",
                vehicle.airframe.mass_kg
            ),
        ),
    )))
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
    evaluate_states_in(
        &mut CheckWorkspace::new(),
        mission,
        vehicle,
        opts,
        states,
        mission_time_s,
    )
}

/// [`evaluate_states`] in the buffers of `ws` (the same result whatever `ws` held).
pub fn evaluate_states_in(
    ws: &mut CheckWorkspace,
    mission: &Mission,
    vehicle: &FlightVehicle,
    opts: &CheckOptions,
    states: &[State],
    mission_time_s: f64,
) -> Result<CheckResult, CheckError> {
    refuse_a_payload_the_rotors_cannot_lift(mission, vehicle)?;
    let flight = Flight {
        mission,
        vehicle,
        opts,
        states,
        mission_time_s,
        prefix: None,
    };
    fly(ws, &flight, &NoProgress)?.ok_or_else(|| CheckError::Model {
        t_s: 0.0,
        reason: "the flight was taken for a prefix".to_owned(),
    })
}

/// The flight handed to [`fly`] is the first part of a longer lap.
#[derive(Debug, Clone, Copy)]
struct Prefix {
    /// Samples of the whole lap.
    lap_samples: usize,
    /// Path length of the whole lap [m].
    path_length_m: f64,
}

/// What [`fly`] checks: `mission` on `vehicle` along `states` (t_k = k·Δt), a timing of
/// `mission_time_s`; the whole flight (`prefix` = `None`) or the first part of a longer one.
struct Flight<'a> {
    mission: &'a Mission,
    vehicle: &'a FlightVehicle,
    opts: &'a CheckOptions,
    states: &'a [State],
    mission_time_s: f64,
    prefix: Option<Prefix>,
}

/// The vehicle as flown: the chain (mass = vehicle + payload) and the hover point.
struct Model {
    mass_kg: f64,
    hover: HoverPoint,
    chain: Chain,
}

impl Model {
    fn new(mission: &Mission, vehicle: &FlightVehicle) -> Result<Self, CheckError> {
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
            LoadError::param(
                &mission.path,
                ParamError::new(
                    "vehicle",
                    format!("{}: {e}", vehicle.vehicle.path.display()),
                ),
            )
        })?;
        let hop = rotor
            .evaluate(hover_t, 0.0, 0.0, rho)
            .map_err(|e| CheckError::Model {
                t_s: 0.0,
                reason: e.to_string(),
            })?;
        Ok(Self {
            mass_kg: mass,
            hover: HoverPoint {
                thrust_per_rotor_n: hover_t,
                rpm: hop.rpm,
                torque_nm: hop.torque_nm,
                power_w: hop.power_w,
            },
            chain: Chain::new(airframe, env, mixer, rotor, rho)?,
        })
    }
}

/// [`evaluate_states`] on the whole flight (`prefix` = `None`), or on the first part of
/// a longer one: then `None` when the electrical run reached the end of `states` (the
/// battery was not done within them), else the result of the whole flight's run, which
/// stops at the same step. The stages in order: the chain (feeding the electrical run),
/// then the electrical constraints while the kinematic ones are scanned, then the verdict.
fn fly(
    ws: &mut CheckWorkspace,
    f: &Flight<'_>,
    progress: &dyn Progress,
) -> Result<Option<CheckResult>, CheckError> {
    let (mission, vehicle, states) = (f.mission, f.vehicle, f.states);
    let limits = EffectiveLimits::resolve(mission, vehicle);
    let dt = mission.dt_s;
    let n = states.len();
    if n == 0 {
        let e = ParamError::new("waypoints", "the flight has no samples".to_owned());
        return Err(LoadError::param(&mission.path, e).into());
    }
    // Samples of the whole lap (more than `n` when `states` is its first part).
    let lap_n = f.prefix.map_or(n, |p| p.lap_samples.max(n));
    let model = Model::new(mission, vehicle)?;
    let setup = Setup::new(mission, vehicle, f.opts, &limits, f.prefix.is_none());
    let spec = RunSpec {
        setup: &setup,
        rotor: &vehicle.rotor,
        rho: mission.environment.rho_kg_m3,
        duty_max: limits.duty_max,
        dt,
    };
    // An endurance run's progress: the usable charge drawn, in ‰ (the run's own stop).
    let charge = f
        .opts
        .endurance
        .then(|| Counter::new(progress, ENDURANCE_STAGE, PERMILLE));
    let mut samples = ws.samples(n);
    let mut rows = (vec![0.0; 4 * n], vec![0.0; 4 * n]);
    let mut trace = ws.trace(n);
    let (rows_check, streamed) = {
        let finished = electrical::chunk_rows(n);
        let fed = FedRun::start(spec, n, &mut trace, &finished, ws.fed_columns(n));
        let rows_check = chain::run(
            &model.chain,
            mission,
            states,
            dt,
            &mut samples,
            Rows {
                omega: &mut rows.0,
                torque: &mut rows.1,
            },
            &fed,
        )?;
        (rows_check, fed.finish())
    };
    let view = SampleView::new(states, &samples.rotor_thrust_n, &samples.attitude_ok, dt);
    // The electrical model's results (already there when it was fed; else `run` now) and
    // the constraints on its trace, while the other task checks the kinematic
    // constraints on the per-sample series: neither needs the other's results, and each
    // side computes exactly what the sequential version did, so the bytes out do not
    // change.
    let electrical_side = ElectricalSide {
        spec,
        flight: f,
        limits: &limits,
        lap_n,
        charge: charge.as_ref(),
        view,
    };
    let (energy, (path_length_m, kinematic)) = rayon::join(
        || electrical_side.judge(rows, rows_check, streamed, trace),
        || {
            // From the compact position column (the same values as the states').
            let path_length_m: f64 = samples
                .position_m
                .windows(2)
                .map(|w| v3::norm(v3::sub(w[1], w[0])))
                .sum();
            let kinematic = constraints::kinematic(
                view,
                &samples.tilt_deg,
                &samples.speed_mps,
                &samples.accel_mps2,
                &limits,
            );
            (path_length_m, kinematic)
        },
    );
    let Some((el, mut constraints, endurance)) = energy? else {
        ws.recycle_samples(samples);
        return Ok(None);
    };
    let mut summary = el.summary;
    if f.prefix.is_some() {
        // Laps of the whole plan's inputs, as the whole plan's run counts them.
        summary.laps = summary.steps as f64 / lap_n as f64;
    }
    constraints.extend(kinematic);
    let feasible = constraints.iter().all(|c| c.satisfied);
    Ok(Some(CheckResult {
        feasible,
        limits,
        mass_kg: model.mass_kg,
        rho_kg_m3: mission.environment.rho_kg_m3,
        mission_time_s: f.mission_time_s,
        path_length_m: f.prefix.map_or(path_length_m, |p| p.path_length_m),
        hover: model.hover,
        calibration: vehicle.calibration.clone(),
        summary,
        constraints,
        endurance,
        samples,
        trace: el.trace,
        thrust_max_n: el.thrust_max_n,
    }))
}

/// The electrical side of [`fly`]: the run's results and the constraints on its trace.
struct ElectricalSide<'a> {
    spec: RunSpec<'a>,
    flight: &'a Flight<'a>,
    limits: &'a EffectiveLimits,
    lap_n: usize,
    charge: Option<&'a Counter<'a>>,
    view: SampleView<'a>,
}

/// The electrical run with its constraints and, for an endurance run, its outcome.
type Judged = (
    electrical::Electrical,
    Vec<ConstraintResult>,
    Option<Endurance>,
);

impl ElectricalSide<'_> {
    /// The rotor inputs from the chain's `rows` (tested as they were written), the run
    /// (the fed one's results `streamed` when there are) and its constraints; `None` for
    /// a prefix the battery outlasts (the caller tries a longer one).
    fn judge(
        &self,
        rows: (Vec<f64>, Vec<f64>),
        rows_check: RowCheck,
        streamed: Option<(RunSummary, FedColumns)>,
        trace: Trace,
    ) -> Result<Option<Judged>, CheckError> {
        let f = self.flight;
        let dt = self.spec.dt;
        let inputs = RotorInputs::from_rows_checked(dt, 4, rows.0, rows.1, rows_check)?;
        let soc0 = self.spec.setup.soc0;
        if f.opts.endurance && self.limits.soc_reserve >= soc0 {
            let why = format!(
                "{} is not below the vehicle's initial SoC {soc0}",
                self.limits.soc_reserve
            );
            let e = ParamError::new("constraints.soc_reserve", why);
            return Err(LoadError::param(&f.mission.path, e).into());
        }
        let el = electrical::complete(self.spec, &inputs, streamed, trace, self.charge)?;
        if f.prefix.is_some() && el.summary.end_reason == EndReason::InputsExhausted {
            // The battery outlasts this prefix: the caller tries a longer one.
            return Ok(None);
        }
        if let Some(c) = self.charge {
            c.finish();
        }
        let ctx = Ctx {
            samples: self.view,
            trace: &el.trace,
            thrust_max_n: &el.thrust_max_n,
            limits: self.limits,
        };
        let (constraints, endurance) = if f.opts.endurance {
            let (e, laps) = constraints::endurance(&ctx, &el.summary, self.lap_n, dt);
            (vec![laps], Some(e))
        } else {
            (constraints::electrical(&ctx, &el.summary, self.lap_n), None)
        };
        Ok(Some((el, constraints, endurance)))
    }
}
