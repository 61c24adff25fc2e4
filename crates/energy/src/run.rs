//! The run loop: inputs, stop conditions, per-step trace, summary and energy breakdown.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::battery::{BatteryModel, BatteryState, Discrete};
use crate::error::InputError;
use crate::esc::Branch;
use crate::ocv::{estrin8, horner, unit, Kernel};
use crate::powertrain::{Powertrain, StepLoads, MAX_ROTORS};

mod lanes;

/// Rotor inputs on a uniform time grid, stored row-major (`step * rotors + rotor`).
#[derive(Debug, Clone, PartialEq)]
pub struct RotorInputs {
    dt_s: f64,
    rotors: usize,
    omega_rad_s: Vec<f64>,
    torque_nm: Vec<f64>,
    i_aux_a: Option<Vec<f64>>,
}

/// The number of whole rows of `rotors` values in row-major speeds and torques, or the
/// [`InputError::Length`] that [`RotorInputs::new`] and [`Runner::feed`] give.
fn whole_rows(omega_rad_s: &[f64], torque_nm: &[f64], rotors: usize) -> Result<usize, InputError> {
    if omega_rad_s.len() % rotors != 0 {
        return Err(InputError::Length {
            what: "rotor speeds",
            expected: omega_rad_s.len() / rotors * rotors,
            found: omega_rad_s.len(),
        });
    }
    if torque_nm.len() != omega_rad_s.len() {
        return Err(InputError::Length {
            what: "rotor torques",
            expected: omega_rad_s.len(),
            found: torque_nm.len(),
        });
    }
    Ok(omega_rad_s.len() / rotors)
}

/// The first speed, else torque, that is not finite and ≥ 0, as an
/// [`InputError::BadValue`] naming its step (counted from `step0`) and rotor.
fn first_bad_value(
    omega_rad_s: &[f64],
    torque_nm: &[f64],
    rotors: usize,
    step0: usize,
) -> Option<InputError> {
    let bad = |v: &[f64], what: &str| {
        v.iter()
            .position(|x| !(x.is_finite() && *x >= 0.0))
            .map(|j| InputError::BadValue {
                step: step0 + j / rotors,
                what: format!("rotor {} {what}", j % rotors + 1),
                value: v[j],
                expected: "a finite number ≥ 0",
            })
    };
    bad(omega_rad_s, "speed").or_else(|| bad(torque_nm, "torque"))
}

impl RotorInputs {
    /// Checks and wraps the inputs: Δt > 0, equal lengths, finite non-negative speeds
    /// [rad/s] and torques [N·m], finite non-negative auxiliary currents [A] if given
    /// (one per step, replacing the vehicle's constant I_P + I_FCS).
    pub fn new(
        dt_s: f64,
        rotors: usize,
        omega_rad_s: Vec<f64>,
        torque_nm: Vec<f64>,
        i_aux_a: Option<Vec<f64>>,
    ) -> Result<Self, InputError> {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return Err(InputError::BadTimeStep(dt_s));
        }
        if rotors == 0 || omega_rad_s.is_empty() {
            return Err(InputError::Empty);
        }
        let steps = whole_rows(&omega_rad_s, &torque_nm, rotors)?;
        if let Some(e) = first_bad_value(&omega_rad_s, &torque_nm, rotors, 0) {
            return Err(e);
        }
        if let Some(aux) = &i_aux_a {
            if aux.len() != steps {
                return Err(InputError::Length {
                    what: "auxiliary currents",
                    expected: steps,
                    found: aux.len(),
                });
            }
            if let Some(k) = aux.iter().position(|x| !(x.is_finite() && *x >= 0.0)) {
                return Err(InputError::BadValue {
                    step: k,
                    what: "auxiliary current".into(),
                    value: aux[k],
                    expected: "a finite number ≥ 0",
                });
            }
        }
        Ok(Self {
            dt_s,
            rotors,
            omega_rad_s,
            torque_nm,
            i_aux_a,
        })
    }

    /// [`Self::new`] without auxiliary currents, for long generated inputs (the
    /// planner's `check`): the same checks, refusals and errors, but the values are
    /// tested in one branch-free pass that the compiler vectorises; the search for the
    /// offending value (to name its step and rotor) runs only when that pass fails.
    pub fn from_rows(
        dt_s: f64,
        rotors: usize,
        omega_rad_s: Vec<f64>,
        torque_nm: Vec<f64>,
    ) -> Result<Self, InputError> {
        Self::take_rows_if(dt_s, rotors, omega_rad_s, torque_nm, |omega, torque| {
            all_finite_non_negative(omega) && all_finite_non_negative(torque)
        })
    }

    /// [`Self::from_rows`] with the value test already made by the caller while it wrote
    /// the rows (e.g. in parallel, while they were in cache): `check` must have seen every
    /// value of `omega_rad_s` and `torque_nm`. When it did and all passed, the rows are
    /// taken without a second pass; otherwise (a refused value, or a count that does not
    /// match) [`Self::new`] finds and names the offending step and rotor, exactly as
    /// `from_rows` would. The same inputs, refusals and errors as `from_rows`.
    pub fn from_rows_checked(
        dt_s: f64,
        rotors: usize,
        omega_rad_s: Vec<f64>,
        torque_nm: Vec<f64>,
        check: RowCheck,
    ) -> Result<Self, InputError> {
        Self::take_rows_if(dt_s, rotors, omega_rad_s, torque_nm, |omega, torque| {
            check.passed(omega.len() + torque.len())
        })
    }

    /// The rows as they are when Δt, the lengths and `values_ok` pass; otherwise
    /// [`Self::new`] finds and names what is refused.
    fn take_rows_if(
        dt_s: f64,
        rotors: usize,
        omega_rad_s: Vec<f64>,
        torque_nm: Vec<f64>,
        values_ok: impl FnOnce(&[f64], &[f64]) -> bool,
    ) -> Result<Self, InputError> {
        let lengths_ok = rotors > 0
            && !omega_rad_s.is_empty()
            && omega_rad_s.len() % rotors == 0
            && torque_nm.len() == omega_rad_s.len();
        if dt_s.is_finite() && dt_s > 0.0 && lengths_ok && values_ok(&omega_rad_s, &torque_nm) {
            return Ok(Self {
                dt_s,
                rotors,
                omega_rad_s,
                torque_nm,
                i_aux_a: None,
            });
        }
        // Something is refused: `new` finds and names it.
        Self::new(dt_s, rotors, omega_rad_s, torque_nm, None)
    }

    /// Δt [s].
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }
    /// Number of rotors per step.
    pub fn rotors(&self) -> usize {
        self.rotors
    }
    /// Number of steps.
    pub fn len(&self) -> usize {
        self.omega_rad_s.len() / self.rotors
    }
    /// Always false: empty inputs are refused at construction.
    pub fn is_empty(&self) -> bool {
        false
    }
    /// Rotor speeds of step `k` [rad/s].
    #[inline(always)]
    pub fn omega(&self, k: usize) -> &[f64] {
        &self.omega_rad_s[k * self.rotors..(k + 1) * self.rotors]
    }
    /// Rotor torques of step `k` [N·m].
    #[inline(always)]
    pub fn torque(&self, k: usize) -> &[f64] {
        &self.torque_nm[k * self.rotors..(k + 1) * self.rotors]
    }
    /// Auxiliary current of step `k` if the inputs carry it.
    #[inline(always)]
    pub fn i_aux(&self, k: usize) -> Option<f64> {
        self.i_aux_a.as_ref().map(|a| a[k])
    }
}

/// Whether every value is finite and ≥ 0 (0 ≤ x ≤ f64::MAX; NaN fails both), without an
/// early exit so that the loop vectorises.
/// The value test of [`RotorInputs::from_rows`] (finite and ≥ 0: Ω and Q of eq. 9–11),
/// made value by value by whoever writes the rows, and the count of values it saw; see
/// [`RotorInputs::from_rows_checked`]. Checks of disjoint parts combine with
/// [`Self::and`] (order free).
#[derive(Debug, Clone, Copy)]
pub struct RowCheck {
    good: u64,
    seen: usize,
}

impl Default for RowCheck {
    fn default() -> Self {
        Self { good: 1, seen: 0 }
    }
}

impl RowCheck {
    /// Tests one value (branch-free).
    #[inline(always)]
    pub fn see(&mut self, x: f64) {
        self.good &= u64::from(x >= 0.0) & u64::from(x <= f64::MAX);
        self.seen += 1;
    }

    /// Both checks (of disjoint sets of values).
    pub fn and(self, other: Self) -> Self {
        Self {
            good: self.good & other.good,
            seen: self.seen + other.seen,
        }
    }

    /// Whether exactly `count` values were seen and all passed.
    pub fn passed(&self, count: usize) -> bool {
        self.good == 1 && self.seen == count
    }
}

fn all_finite_non_negative(v: &[f64]) -> bool {
    v.chunks(256).all(|c| {
        let mut good = 1u64;
        for &x in c {
            good &= u64::from(x >= 0.0) & u64::from(x <= f64::MAX);
        }
        good == 1
    })
}

/// Why a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EndReason {
    /// SoC reached the floor.
    SocFloor,
    /// Terminal voltage fell below the cut-off.
    VoltageCutoff,
    /// Terminal voltage collapsed to ≤ 0: the pack cannot deliver the demanded power.
    VoltageCollapse,
    /// The inputs ran out (no repeat).
    InputsExhausted,
    /// The time limit was reached.
    TimeLimit,
    /// A whole lap drew no charge, so repeating would never end.
    NoDischarge,
}

impl EndReason {
    /// snake_case name as written in summaries.
    pub fn name(self) -> &'static str {
        match self {
            EndReason::SocFloor => "soc_floor",
            EndReason::VoltageCutoff => "voltage_cutoff",
            EndReason::VoltageCollapse => "voltage_collapse",
            EndReason::InputsExhausted => "inputs_exhausted",
            EndReason::TimeLimit => "time_limit",
            EndReason::NoDischarge => "no_discharge",
        }
    }
}

/// How a run is carried out and when it stops.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunOptions {
    /// Battery model.
    pub model: BatteryModel,
    /// Repeat the inputs as a closed lap until another stop condition.
    pub repeat: bool,
    /// Stop after this much simulated time [s]. A repeating run without one stops after
    /// [`DEFAULT_REPEAT_LIMIT_S`].
    pub max_time_s: Option<f64>,
    /// SoC_0.
    pub soc_initial: f64,
    /// SoC floor.
    pub soc_min: f64,
    /// Pack cut-off voltage [V].
    pub v_cutoff_v: Option<f64>,
}

/// Time limit of a repeating run that names none: one week of flight.
pub const DEFAULT_REPEAT_LIMIT_S: f64 = 7.0 * 24.0 * 3600.0;

impl RunOptions {
    /// Options from the vehicle's battery configuration: its SoC_0, floor and cut-off,
    /// no repeat, no time limit.
    pub fn for_vehicle(pt: &Powertrain, model: BatteryModel) -> Self {
        let p = &pt.battery.params;
        Self {
            model,
            repeat: false,
            max_time_s: None,
            soc_initial: p.soc_initial,
            soc_min: p.soc_min,
            v_cutoff_v: p.v_cutoff_v,
        }
    }

    fn check(&self) -> Result<(), InputError> {
        let bad = |field, reason: String| Err(InputError::Option { field, reason });
        if !(0.0..=1.0).contains(&self.soc_initial) {
            return bad(
                "soc_initial",
                format!("must lie in [0, 1], got {}", self.soc_initial),
            );
        }
        if !(0.0..=1.0).contains(&self.soc_min) || self.soc_min >= self.soc_initial {
            return bad(
                "soc_min",
                format!("must lie in [0, soc_initial), got {}", self.soc_min),
            );
        }
        if let Some(t) = self.max_time_s {
            if !(t.is_finite() && t > 0.0) {
                return bad("max_time_s", format!("must be positive, got {t}"));
            }
        }
        if let Some(v) = self.v_cutoff_v {
            if !(v.is_finite() && v > 0.0) {
                return bad("v_cutoff_v", format!("must be positive, got {v}"));
            }
        }
        Ok(())
    }
}

/// Energy accounting of a run (docs/model.md#energy-breakdown): every term in Wh. The source side
/// `chemical = terminal + r0 + rc_short + rc_long` and the load side
/// `terminal = auxiliary + esc_conduction + esc_switching + phase_conversion +
/// motor_copper + motor_no_load + mechanical` hold to rounding error.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct EnergyBreakdown {
    /// Σ V_OC(SoC_k)·I_B,k·Δt: energy drawn from the cell chemistry.
    pub chemical_wh: f64,
    /// Σ R_0·I_B,k−1·I_B,k·Δt: series-resistance loss (the one-step lag of eq. 2).
    pub r0_wh: f64,
    /// Σ −V_S,k·I_B,k·Δt: energy into the short-term RC branch (dissipated in R_S, or
    /// still stored in C_S at the end).
    pub rc_short_wh: f64,
    /// Σ −V_L,k·I_B,k·Δt: energy into the long-term RC branch.
    pub rc_long_wh: f64,
    /// Σ V_B,k·I_B,k·Δt: energy delivered at the terminals.
    pub terminal_wh: f64,
    /// Σ V_B,k·(I_P + I_FCS)·Δt: payload and flight controller.
    pub auxiliary_wh: f64,
    /// ESC conduction loss, eq. (8).
    pub esc_conduction_wh: f64,
    /// ESC switching loss, eq. (9).
    pub esc_switching_wh: f64,
    /// (k − 1)·V_MAC·I_MAC: the extra term implied by the phase factor k of eq. (6).
    pub phase_conversion_wh: f64,
    /// Motor copper loss I_MAC²·R_m.
    pub motor_copper_wh: f64,
    /// Back-EMF power minus shaft power: no-load loss and K_F/K_V rounding.
    pub motor_no_load_wh: f64,
    /// Σ Q·ω·Δt: shaft (mechanical) output.
    pub mechanical_wh: f64,
}

impl EnergyBreakdown {
    /// `chemical − (terminal + internal losses)`: zero up to rounding.
    pub fn source_residual_wh(&self) -> f64 {
        self.chemical_wh - (self.terminal_wh + self.r0_wh + self.rc_short_wh + self.rc_long_wh)
    }
    /// `terminal − Σ load-side parts`: zero up to rounding.
    pub fn load_residual_wh(&self) -> f64 {
        self.terminal_wh
            - (self.auxiliary_wh
                + self.esc_conduction_wh
                + self.esc_switching_wh
                + self.phase_conversion_wh
                + self.motor_copper_wh
                + self.motor_no_load_wh
                + self.mechanical_wh)
    }
}

/// Summary of one run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RunSummary {
    /// Battery model used.
    pub battery_model: BatteryModel,
    /// Why the run ended.
    pub end_reason: EndReason,
    /// Steps carried out.
    pub steps: u64,
    /// Δt [s].
    pub dt_s: f64,
    /// Flight time = steps·Δt [s].
    pub flight_time_s: f64,
    /// Laps of the inputs flown (fractional).
    pub laps: f64,
    /// Steps in which some ESC needed a duty above its maximum.
    pub saturated_steps: u64,
    /// Largest battery current [A].
    pub i_b_max_a: f64,
    /// Mean battery current [A].
    pub i_b_mean_a: f64,
    /// Largest total EPS current Σ I_EPS [A] (Table II's "current").
    pub i_eps_max_a: f64,
    /// Mean total EPS current [A].
    pub i_eps_mean_a: f64,
    /// Charge drawn Σ I_B·Δt [Ah].
    pub charge_ah: f64,
    /// Energy delivered at the terminals Σ V_B·I_B·Δt [Wh].
    pub energy_wh: f64,
    /// Lowest terminal voltage over V_B,0..V_B,K, the state after the last step included [V]
    /// (never below 0: see [`RunSummary::v_b_end_v`]).
    pub v_b_min_v: f64,
    /// Terminal voltage after the last step [V]; 0 when the run ended in a
    /// [`EndReason::VoltageCollapse`] (the model's state is then ≤ 0 V, which no pack has).
    pub v_b_end_v: f64,
    /// SoC after the last step.
    pub soc_end: f64,
    /// Energy accounting.
    pub breakdown: EnergyBreakdown,
}

/// What an observer sees of step k: the state the step starts from (its ESCs see
/// `state.v_b` = V_B,k), the loads it draws, and each branch.
#[derive(Debug, Clone, Copy)]
pub struct StepRecord<'a> {
    /// Step index k.
    pub k: u64,
    /// t_k = k·Δt [s].
    pub t_s: f64,
    /// Index of the input row used (k modulo the lap length).
    pub input_row: usize,
    /// Battery state at step k.
    pub state: &'a BatteryState,
    /// Totals drawn in step k.
    pub loads: &'a StepLoads,
    /// Per-branch values (empty unless the observer asks for them).
    pub branches: &'a [Branch],
}

/// Receives every step of a run. `()` is the no-op observer of summary-only runs.
pub trait Observer {
    /// Whether [`StepRecord::branches`] should be filled.
    const WANTS_BRANCHES: bool;
    /// Whether the run also hands the steps over in blocks ([`Observer::block`]).
    const BLOCKS: bool = false;
    /// Called once per step, before the battery advances.
    fn step(&mut self, rec: &StepRecord<'_>);
    /// Called with consecutive blocks of steps (at most 32 each, in order, together
    /// covering every step of the run exactly once) when [`Observer::BLOCKS`] is set:
    /// the scalar values [`Observer::step`] sees, in columns. The run buffers them for
    /// its sums anyway, so a recorder that copies blocks keeps its stores out of the
    /// step loop's dependency chain.
    #[inline(always)]
    fn block(&mut self, _rec: &BlockRecord<'_>) {}
}

/// Steps `k0..k0 + len` of a run in columns, as [`Observer::block`] sees them: the same
/// values as the [`StepRecord`]s of these steps (state at step k before the battery
/// advances, loads drawn in step k).
#[derive(Debug, Clone, Copy)]
pub struct BlockRecord<'a> {
    /// Index of the block's first step.
    pub k0: u64,
    /// Δt [s]: t_k = k·Δt.
    pub dt_s: f64,
    /// Input row of each step.
    pub input_row: &'a [usize],
    /// SoC_k.
    pub soc: &'a [f64],
    /// V_B,k [V].
    pub v_b: &'a [f64],
    /// I_B,k [A], eq. (15).
    pub i_b: &'a [f64],
    /// V_OC(SoC_k) [V].
    pub v_oc: &'a [f64],
    /// V_S,k [V].
    pub v_s: &'a [f64],
    /// V_L,k [V].
    pub v_l: &'a [f64],
    /// Σ I_EPS,k [A].
    pub i_eps_total: &'a [f64],
    /// Whether step k saturated.
    pub saturated: &'a [bool],
}

impl BlockRecord<'_> {
    /// Steps in the block.
    pub fn len(&self) -> usize {
        self.v_b.len()
    }
    /// Whether the block has no step (never the case for a block a run hands over).
    pub fn is_empty(&self) -> bool {
        self.v_b.is_empty()
    }
}

impl Observer for () {
    const WANTS_BRANCHES: bool = false;
    #[inline(always)]
    fn step(&mut self, _: &StepRecord<'_>) {}
}

/// A per-step trace in columns, as `simulate` writes it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Trace {
    /// t_k [s].
    pub t_s: Vec<f64>,
    /// Input row of each step.
    pub input_row: Vec<usize>,
    /// SoC_k.
    pub soc: Vec<f64>,
    /// V_B,k [V].
    pub v_b: Vec<f64>,
    /// I_B,k [A].
    pub i_b: Vec<f64>,
    /// V_OC(SoC_k) [V].
    pub v_oc: Vec<f64>,
    /// V_S,k [V].
    pub v_s: Vec<f64>,
    /// V_L,k [V].
    pub v_l: Vec<f64>,
    /// Σ I_EPS,k [A].
    pub i_eps_total: Vec<f64>,
    /// Duty per rotor, `duty[i][k]`.
    pub duty: Vec<Vec<f64>>,
    /// Branch current per rotor, `i_eps[i][k]` [A].
    pub i_eps: Vec<Vec<f64>>,
    /// Whether step k saturated.
    pub saturated: Vec<bool>,
}

impl Trace {
    /// An empty trace for `rotors` branches with room for `capacity` steps.
    pub fn with_capacity(rotors: usize, capacity: usize) -> Self {
        let col = || Vec::with_capacity(capacity);
        Self {
            t_s: col(),
            input_row: Vec::with_capacity(capacity),
            soc: col(),
            v_b: col(),
            i_b: col(),
            v_oc: col(),
            v_s: col(),
            v_l: col(),
            i_eps_total: col(),
            duty: (0..rotors).map(|_| col()).collect(),
            i_eps: (0..rotors).map(|_| col()).collect(),
            saturated: Vec::with_capacity(capacity),
        }
    }
    /// Number of steps recorded.
    pub fn len(&self) -> usize {
        self.t_s.len()
    }
    /// Whether no step was recorded.
    pub fn is_empty(&self) -> bool {
        self.t_s.is_empty()
    }
}

impl Trace {
    /// Appends one step's scalar columns (everything but the per-branch `duty`, `i_eps`).
    #[inline(always)]
    fn push_scalars(&mut self, r: &StepRecord<'_>) {
        self.t_s.push(r.t_s);
        self.input_row.push(r.input_row);
        self.soc.push(r.state.soc);
        self.v_b.push(r.state.v_b);
        self.i_b.push(r.loads.i_b);
        self.v_oc.push(r.state.v_oc);
        self.v_s.push(r.state.v_s);
        self.v_l.push(r.state.v_l);
        self.i_eps_total.push(r.loads.i_eps);
        self.saturated.push(r.loads.saturated);
    }
}

impl Observer for Trace {
    const WANTS_BRANCHES: bool = true;
    fn step(&mut self, r: &StepRecord<'_>) {
        self.push_scalars(r);
        if self.duty.len() < r.branches.len() {
            self.duty.resize_with(r.branches.len(), Vec::new);
            self.i_eps.resize_with(r.branches.len(), Vec::new);
        }
        for ((b, d), e) in r.branches.iter().zip(&mut self.duty).zip(&mut self.i_eps) {
            d.push(b.duty);
            e.push(b.i_eps_a);
        }
    }
}

/// Records a [`Trace`] without its per-branch columns (`duty`, `i_eps`), which
/// [`Trace::fill_branches`] computes afterwards from the recorded V_B,k and the inputs,
/// in parallel and with the same values: the step loop then neither evaluates the
/// branches (eq. 5–14 per rotor) nor writes them. The scalar columns are copied from
/// the run's 32-step blocks ([`Observer::block`]), not pushed step by step: the same
/// values, t_k = k·Δt computed as the step loop computes it.
#[derive(Debug)]
pub struct ScalarTrace<'a>(pub &'a mut Trace);

impl Observer for ScalarTrace<'_> {
    const WANTS_BRANCHES: bool = false;
    const BLOCKS: bool = true;
    #[inline(always)]
    fn step(&mut self, _: &StepRecord<'_>) {}
    #[inline(always)]
    fn block(&mut self, b: &BlockRecord<'_>) {
        self.0.push_block(b);
    }
}

impl Trace {
    /// Appends a block's scalar columns (everything but `duty`, `i_eps`).
    fn push_block(&mut self, b: &BlockRecord<'_>) {
        let dt = b.dt_s;
        self.t_s
            .extend((b.k0..b.k0 + b.len() as u64).map(|k| k as f64 * dt));
        self.input_row.extend_from_slice(b.input_row);
        self.soc.extend_from_slice(b.soc);
        self.v_b.extend_from_slice(b.v_b);
        self.i_b.extend_from_slice(b.i_b);
        self.v_oc.extend_from_slice(b.v_oc);
        self.v_s.extend_from_slice(b.v_s);
        self.v_l.extend_from_slice(b.v_l);
        self.i_eps_total.extend_from_slice(b.i_eps_total);
        self.saturated.extend_from_slice(b.saturated);
    }
}

impl Trace {
    /// Fills `duty` and `i_eps` (one column per rotor) from the recorded `v_b` and
    /// `input_row` of a run of `pt` over `inputs` recorded with [`ScalarTrace`]: the
    /// values [`Powertrain::branches`] gives the step loop (eq. 5–14 at V_B,k), one
    /// rotor per rayon task.
    pub fn fill_branches(&mut self, pt: &Powertrain, inputs: &RotorInputs) {
        (self.duty, self.i_eps) = self.branch_columns(pt, inputs);
    }

    /// The columns [`Self::fill_branches`] stores, `(duty, i_eps)`, without touching
    /// the trace (so that a caller can compute them while it reads other columns): the
    /// [`crate::esc::Esc::branch`] arithmetic of the step loop (eq. 10–13) on the same
    /// operands, with 1/V_B computed once per step for all rotors (in parallel) and each
    /// rotor's Ω and Q read by index from the rows, one rotor per rayon task.
    pub fn branch_columns(
        &self,
        pt: &Powertrain,
        inputs: &RotorInputs,
    ) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
        let r = inputs.rotors();
        let (v_b, rows) = (&self.v_b, &self.input_row);
        let n = v_b.len().min(rows.len());
        let inv: Vec<f64> = v_b[..n]
            .par_iter()
            .with_min_len(4096)
            .map(|&v| 1.0 / v)
            .collect();
        let (om, tq) = (&inputs.omega_rad_s[..], &inputs.torque_nm[..]);
        let cols: Vec<(Vec<f64>, Vec<f64>)> = (0..r)
            .into_par_iter()
            .map(|i| {
                let mut duty = vec![0.0; n];
                let mut i_eps = vec![0.0; n];
                for ((((d, e), &v), &iv), &row) in duty
                    .iter_mut()
                    .zip(i_eps.iter_mut())
                    .zip(&v_b[..n])
                    .zip(&inv)
                    .zip(&rows[..n])
                {
                    let j = row * r + i;
                    let b = pt.esc.branch(&pt.motor, om[j], tq[j], v, iv);
                    *d = b.duty;
                    *e = b.i_eps_a;
                }
                (duty, i_eps)
            })
            .collect();
        cols.into_iter().unzip()
    }
}

/// Runs the model over `inputs` until a stop condition (docs/model.md#the-run):
/// SoC ≤ floor, V_B < cut-off, V_B ≤ 0, inputs exhausted (no repeat), time limit.
/// Allocates nothing per step; `obs` sees every step.
pub fn run<O: Observer>(
    pt: &Powertrain,
    inputs: &RotorInputs,
    opts: &RunOptions,
    obs: &mut O,
) -> Result<RunSummary, InputError> {
    if inputs.rotors() != pt.rotors {
        return Err(InputError::RotorCount {
            expected: pt.rotors,
            found: inputs.rotors(),
        });
    }
    opts.check()?;
    // Common rotor counts get a loop of known length (fully unrolled); others the
    // general one. The arithmetic is the same.
    Ok(match pt.rotors {
        4 => run_n::<O, 4>(pt, inputs, opts, obs),
        6 => run_n::<O, 6>(pt, inputs, opts, obs),
        8 => run_n::<O, 8>(pt, inputs, opts, obs),
        _ => run_n::<O, 0>(pt, inputs, opts, obs),
    })
}

/// How the pack advances in a run loop: the battery model, and for the Thévenin model
/// the OCV curve already matched to its kind, so that the loop is compiled once per
/// kind with no per-step dispatch.
trait Pack: Copy + Send {
    /// Thévenin (chemical energy Σ V_OC·I_B and the RC terms) or constant voltage.
    const THEVENIN: bool;
    /// Advances the state by one step under `i_b` (eq. 1–4, or eq. 1 alone).
    fn advance(&self, st: &mut BatteryState, d: &Discrete, i_b: f64);
}

/// The constant-voltage baseline.
#[derive(Clone, Copy)]
struct ConstantPack;

impl Pack for ConstantPack {
    const THEVENIN: bool = false;
    #[inline(always)]
    fn advance(&self, st: &mut BatteryState, d: &Discrete, i_b: f64) {
        st.advance_constant(d, i_b);
    }
}

/// The Thévenin pack with its OCV as a function of SoC (clamping to [0, 1] included).
#[derive(Clone, Copy)]
struct TheveninPack<F>(F);

impl<F: Fn(f64) -> f64 + Copy + Send> Pack for TheveninPack<F> {
    const THEVENIN: bool = true;
    #[inline(always)]
    fn advance(&self, st: &mut BatteryState, d: &Discrete, i_b: f64) {
        st.advance_thevenin_with(d, self.0, i_b);
    }
}

/// Something to do with a [`Pack`] of whatever type the vehicle and model call for.
trait WithPack<'p> {
    type Out;
    fn call<P: Pack + 'p>(self, pack: P) -> Self::Out;
}

/// Calls `f` with the pack of `pt` under `model`. The OCV closures give the same values
/// as [`crate::Ocv::eval`].
#[inline(always)]
fn with_pack<'p, W: WithPack<'p>>(pt: &'p Powertrain, model: BatteryModel, f: W) -> W::Out {
    match model {
        BatteryModel::Constant => f.call(ConstantPack),
        BatteryModel::Thevenin => match pt.battery.ocv.kernel() {
            Kernel::Grid(t) => {
                let m = t.grid_m();
                f.call(TheveninPack(move |s: f64| t.eval_grid(unit(s) * m - 0.5)))
            }
            Kernel::Search(t) => f.call(TheveninPack(move |s: f64| t.eval_search(unit(s)))),
            Kernel::Poly8(p) => f.call(TheveninPack(move |s: f64| estrin8(&p, unit(s)))),
            Kernel::Poly(c) => f.call(TheveninPack(move |s: f64| horner(c, unit(s)))),
        },
    }
}

/// The run loop for `N` rotors (`N = 0`: any number).
fn run_n<O: Observer, const N: usize>(
    pt: &Powertrain,
    inputs: &RotorInputs,
    opts: &RunOptions,
    obs: &mut O,
) -> RunSummary {
    struct Single<'a, 'o, O, const N: usize> {
        pt: &'a Powertrain,
        inputs: &'a RotorInputs,
        opts: &'a RunOptions,
        obs: &'o mut O,
    }
    impl<'p, O: Observer, const N: usize> WithPack<'p> for Single<'_, '_, O, N> {
        type Out = RunSummary;
        #[inline(always)]
        fn call<P: Pack + 'p>(self, pack: P) -> RunSummary {
            let inputs = self.inputs;
            let mut lane = Lane::new(self.pt, inputs.dt_s(), inputs.len(), self.opts, pack);
            let rows = Rows::of(inputs);
            let mut branches = [Branch::default(); MAX_ROTORS];
            let mut cur = lane.cur;
            let end = loop {
                if let Some(end) = lane.step::<O, N>(&mut cur, &rows, self.obs, &mut branches) {
                    break end;
                }
            };
            lane.cur = cur;
            lane.finish::<N, O>(end, &rows, self.obs)
        }
    }
    with_pack(
        pt,
        opts.model,
        Single::<O, N> {
            pt,
            inputs,
            opts,
            obs,
        },
    )
}

/// A run whose input rows arrive in pieces, in order ([`Runner::feed`]), e.g. while
/// they are still being computed: the same steps, stop conditions, observer calls and
/// summary as one [`run`] over all the rows (bit for bit, however they are split), and
/// the same refusals. The run may end before the last row (cut-off, collapse, floor):
/// later rows are then checked and ignored. A fed run cannot repeat its inputs, and
/// takes no per-step auxiliary currents (the vehicle's constant I_P + I_FCS).
pub struct Runner<'a, O: Observer> {
    feed: Box<dyn Feed<O> + Send + 'a>,
    obs: O,
    rotors: usize,
    rows: usize,
    fed: usize,
}

impl<O: Observer> std::fmt::Debug for Runner<'_, O> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Runner")
            .field("rotors", &self.rotors)
            .field("rows", &self.rows)
            .field("fed", &self.fed)
            .finish_non_exhaustive()
    }
}

impl<'a, O: Observer> Runner<'a, O> {
    /// A run of `pt` over `rows` input rows of `rotors` rotors with step `dt_s`, under
    /// `opts`, seen by `obs`. Refuses what [`RotorInputs::new`] and [`run`] refuse of
    /// these (Δt, no rows, rotor count, options), and `opts.repeat`.
    pub fn new(
        pt: &'a Powertrain,
        dt_s: f64,
        rotors: usize,
        rows: usize,
        opts: &'a RunOptions,
        obs: O,
    ) -> Result<Self, InputError> {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return Err(InputError::BadTimeStep(dt_s));
        }
        if rotors == 0 || rows == 0 {
            return Err(InputError::Empty);
        }
        if rotors != pt.rotors {
            return Err(InputError::RotorCount {
                expected: pt.rotors,
                found: rotors,
            });
        }
        opts.check()?;
        if opts.repeat {
            return Err(InputError::Option {
                field: "repeat",
                reason: "a run fed in pieces cannot repeat its inputs".to_owned(),
            });
        }
        struct Make<'a, O, const N: usize> {
            pt: &'a Powertrain,
            dt: f64,
            rows: usize,
            opts: &'a RunOptions,
            obs: std::marker::PhantomData<fn(&mut O)>,
        }
        impl<'a, O: Observer, const N: usize> WithPack<'a> for Make<'a, O, N> {
            type Out = Box<dyn Feed<O> + Send + 'a>;
            fn call<P: Pack + 'a>(self, pack: P) -> Self::Out {
                Box::new(Stream::<P, N> {
                    lane: Lane::new(self.pt, self.dt, self.rows, self.opts, pack),
                    carry_om: Vec::with_capacity(BLOCK * self.pt.rotors),
                    carry_tq: Vec::with_capacity(BLOCK * self.pt.rotors),
                    summary: None,
                })
            }
        }
        fn make<'a, O: Observer, const N: usize>(
            pt: &'a Powertrain,
            dt: f64,
            rows: usize,
            opts: &'a RunOptions,
        ) -> Box<dyn Feed<O> + Send + 'a> {
            with_pack(
                pt,
                opts.model,
                Make::<O, N> {
                    pt,
                    dt,
                    rows,
                    opts,
                    obs: std::marker::PhantomData,
                },
            )
        }
        let feed = match rotors {
            4 => make::<O, 4>(pt, dt_s, rows, opts),
            6 => make::<O, 6>(pt, dt_s, rows, opts),
            8 => make::<O, 8>(pt, dt_s, rows, opts),
            _ => make::<O, 0>(pt, dt_s, rows, opts),
        };
        Ok(Self {
            feed,
            obs,
            rotors,
            rows,
            fed: 0,
        })
    }

    /// The next rows (row-major speeds [rad/s] and torques [N·m], the same number of
    /// rows in each), stepped at once. Refuses, as [`RotorInputs::new`] would name them,
    /// values that are not finite and ≥ 0 (the step counted from the run's first row),
    /// lengths that do not make whole rows, and rows beyond the announced number; a
    /// refused piece is not stepped.
    pub fn feed(&mut self, omega_rad_s: &[f64], torque_nm: &[f64]) -> Result<(), InputError> {
        let r = self.rotors;
        let m = whole_rows(omega_rad_s, torque_nm, r)?;
        if self.fed + m > self.rows {
            return Err(InputError::Length {
                what: "rotor speeds",
                expected: self.rows * r,
                found: (self.fed + m) * r,
            });
        }
        if !(all_finite_non_negative(omega_rad_s) && all_finite_non_negative(torque_nm)) {
            if let Some(e) = first_bad_value(omega_rad_s, torque_nm, r, self.fed) {
                return Err(e);
            }
        }
        let rows = Rows {
            base: self.fed,
            rotors: r,
            om: omega_rad_s,
            tq: torque_nm,
            aux: None,
        };
        self.fed += m;
        if m > 0 {
            self.feed.feed(rows, &mut self.obs);
        }
        Ok(())
    }

    /// Rows fed so far.
    pub fn fed(&self) -> usize {
        self.fed
    }

    /// Whether the run has ended (its summary is known).
    pub fn ended(&self) -> bool {
        self.feed.summary().is_some()
    }

    /// The summary and the observer, once every announced row has been fed (what
    /// [`run`] returns for these rows); before that, the rows missing as a
    /// [`InputError::Length`].
    pub fn finish(self) -> Result<(RunSummary, O), InputError> {
        match self.feed.summary() {
            Some(s) if self.fed == self.rows => Ok((s, self.obs)),
            _ => Err(InputError::Length {
                what: "rotor speeds",
                expected: self.rows * self.rotors,
                found: self.fed * self.rotors,
            }),
        }
    }
}

/// A [`Runner`]'s run loop for one pack type and rotor count.
trait Feed<O> {
    /// Steps the rows `rows` (checked, the next ones in order).
    fn feed(&mut self, rows: Rows<'_>, obs: &mut O);
    /// The summary once the run has ended.
    fn summary(&self) -> Option<RunSummary>;
}

/// The state of a [`Runner`]: the lane, and a copy of the rows of the 32-step block in
/// progress when a piece ends inside it (its flush sums the block's rows in one flat
/// pass, as [`run`] does, so they must be contiguous).
struct Stream<'a, P, const N: usize> {
    lane: Lane<'a, P>,
    carry_om: Vec<f64>,
    carry_tq: Vec<f64>,
    summary: Option<RunSummary>,
}

impl<P: Pack, const N: usize> Stream<'_, P, N> {
    /// Steps rows `inputs.base + from..inputs.base + to` with `inputs`; `true` when the
    /// run ended (its summary is then stored).
    #[inline(always)]
    fn steps<O: Observer>(&mut self, inputs: &Rows<'_>, to: usize, obs: &mut O) -> bool {
        let mut branches = [Branch::default(); MAX_ROTORS];
        let mut cur = self.lane.cur;
        let end_row = inputs.base + to;
        let mut end = None;
        while cur.row < end_row {
            if let Some(e) = self.lane.step::<O, N>(&mut cur, inputs, obs, &mut branches) {
                end = Some(e);
                break;
            }
        }
        self.lane.cur = cur;
        match end {
            Some(e) => {
                self.summary = Some(self.lane.finish::<N, O>(e, inputs, obs));
                true
            }
            None => false,
        }
    }
}

impl<P: Pack, const N: usize, O: Observer> Feed<O> for Stream<'_, P, N> {
    fn feed(&mut self, rows: Rows<'_>, obs: &mut O) {
        if self.summary.is_some() {
            return;
        }
        let r = rows.rotors;
        let m = rows.om.len() / r;
        let mut carry_om = std::mem::take(&mut self.carry_om);
        let mut carry_tq = std::mem::take(&mut self.carry_tq);
        let mut from = 0;
        if !carry_om.is_empty() {
            // The block in progress began in an earlier piece: complete it from one
            // contiguous copy of its rows.
            let held = carry_om.len() / r;
            let take = (BLOCK - held).min(m);
            carry_om.extend_from_slice(&rows.om[..take * r]);
            carry_tq.extend_from_slice(&rows.tq[..take * r]);
            let joined = Rows {
                base: rows.base - held,
                rotors: r,
                om: &carry_om,
                tq: &carry_tq,
                aux: None,
            };
            let ended = self.steps(&joined, held + take, obs);
            if ended || held + take < BLOCK {
                self.carry_om = carry_om;
                self.carry_tq = carry_tq;
                return;
            }
            carry_om.clear();
            carry_tq.clear();
            from = take;
        }
        debug_assert!(self.lane.cur.row == rows.base + from);
        if self.steps(&rows, m, obs) {
            self.carry_om = carry_om;
            self.carry_tq = carry_tq;
            return;
        }
        // Keep the rows of the block in progress for the next piece.
        let n = self.lane.acc.n;
        carry_om.extend_from_slice(&rows.om[(m - n) * r..]);
        carry_tq.extend_from_slice(&rows.tq[(m - n) * r..]);
        self.carry_om = carry_om;
        self.carry_tq = carry_tq;
    }

    fn summary(&self) -> Option<RunSummary> {
        self.summary
    }
}

/// Steps after which a run with `opts` and step `dt` [s] stops for its time limit
/// (`u64::MAX`: none).
fn step_limit(opts: &RunOptions, dt: f64) -> u64 {
    let time_limit = opts
        .max_time_s
        .or(opts.repeat.then_some(DEFAULT_REPEAT_LIMIT_S));
    match time_limit {
        Some(t) => ((t / dt) * (1.0 + 1e-12)).floor().max(1.0) as u64,
        None => u64::MAX,
    }
}

/// Input rows `base..base + om.len() / rotors` of a run (row-major, as in
/// [`RotorInputs`]): all of them for [`run`], one piece for [`Runner::feed`].
#[derive(Clone, Copy)]
struct Rows<'r> {
    base: usize,
    rotors: usize,
    om: &'r [f64],
    tq: &'r [f64],
    aux: Option<&'r [f64]>,
}

impl<'r> Rows<'r> {
    fn of(inputs: &'r RotorInputs) -> Self {
        Self {
            base: 0,
            rotors: inputs.rotors,
            om: &inputs.omega_rad_s,
            tq: &inputs.torque_nm,
            aux: inputs.i_aux_a.as_deref(),
        }
    }
    #[inline(always)]
    fn omega(&self, row: usize) -> &'r [f64] {
        let j = (row - self.base) * self.rotors;
        &self.om[j..j + self.rotors]
    }
    #[inline(always)]
    fn torque(&self, row: usize) -> &'r [f64] {
        let j = (row - self.base) * self.rotors;
        &self.tq[j..j + self.rotors]
    }
    #[inline(always)]
    fn i_aux(&self, row: usize) -> Option<f64> {
        self.aux.map(|a| a[row - self.base])
    }
}

/// One run in progress: its options, battery state and running sums (the input rows
/// are handed to each call).
struct Lane<'a, P> {
    pt: &'a Powertrain,
    dt: f64,
    n_in: usize,
    opts: &'a RunOptions,
    pack: P,
    disc: Discrete,
    acc: Acc,
    cur: Cursor,
    max_steps: u64,
    cutoff: f64,
}

/// What a run changes every step. The loops copy it out of the [`Lane`] into a local
/// while they run, so that it stays in registers: the lane itself is in memory (its
/// block flush is a call).
#[derive(Clone, Copy)]
struct Cursor {
    st: BatteryState,
    k: u64,
    row: usize,
    soc_at_lap_start: f64,
}

impl<'a, P: Pack> Lane<'a, P> {
    /// A run of `n_in` input rows with step `dt` [s].
    fn new(pt: &'a Powertrain, dt: f64, n_in: usize, opts: &'a RunOptions, pack: P) -> Self {
        let st = pt.battery.initial_state(opts.model, opts.soc_initial);
        let max_steps = step_limit(opts, dt);
        Self {
            pt,
            dt,
            n_in,
            opts,
            pack,
            disc: pt.battery.discretize(dt),
            acc: Acc::new(st.v_b),
            cur: Cursor {
                st,
                k: 0,
                row: 0,
                soc_at_lap_start: st.soc,
            },
            max_steps,
            cutoff: opts.v_cutoff_v.unwrap_or(f64::NEG_INFINITY),
        }
    }

    /// Step k: loads at V_B,k, the observer, the sums, the battery to k+1, and the stop
    /// conditions on the new state. `Some(reason)` when the run ends here.
    #[inline(always)]
    fn step<O: Observer, const N: usize>(
        &mut self,
        cur: &mut Cursor,
        inputs: &Rows<'_>,
        obs: &mut O,
        branches: &mut [Branch; MAX_ROTORS],
    ) -> Option<EndReason> {
        let (pt, st) = (self.pt, &mut cur.st);
        let row = cur.row;
        let (mut omega, mut torque) = (inputs.omega(row), inputs.torque(row));
        if N > 0 {
            omega = &omega[..N];
            torque = &torque[..N];
        }
        let i_aux = inputs.i_aux(row).unwrap_or(pt.i_aux_a);
        let loads = pt.loads(st.v_b, omega, torque, i_aux);
        if O::WANTS_BRANCHES {
            pt.branches(st.v_b, omega, torque, branches);
        }
        obs.step(&StepRecord {
            k: cur.k,
            t_s: cur.k as f64 * self.dt,
            input_row: row,
            state: st,
            loads: &loads,
            branches: if O::WANTS_BRANCHES {
                &branches[..pt.rotors]
            } else {
                &[]
            },
        });
        self.acc
            .add::<P, N, O>(st, &loads, i_aux, row, inputs, obs, cur.k, self.dt);
        self.pack.advance(st, &self.disc, loads.i_b);
        cur.k += 1;
        if st.soc <= self.opts.soc_min {
            return Some(EndReason::SocFloor);
        }
        if st.v_b.is_nan() || st.v_b <= 0.0 {
            return Some(EndReason::VoltageCollapse);
        }
        if st.v_b < self.cutoff {
            return Some(EndReason::VoltageCutoff);
        }
        if cur.k >= self.max_steps {
            return Some(EndReason::TimeLimit);
        }
        cur.row += 1;
        if cur.row == self.n_in {
            if !self.opts.repeat {
                return Some(EndReason::InputsExhausted);
            }
            if st.soc >= cur.soc_at_lap_start {
                return Some(EndReason::NoDischarge);
            }
            cur.soc_at_lap_start = st.soc;
            cur.row = 0;
        }
        None
    }

    /// The summary of the run ended by `end`; `inputs` holds the rows of its last
    /// (partial) block.
    fn finish<const N: usize, O: Observer>(
        &mut self,
        end: EndReason,
        inputs: &Rows<'_>,
        obs: &mut O,
    ) -> RunSummary {
        if O::BLOCKS && self.acc.n > 0 {
            let k0 = self.cur.k - self.acc.n as u64;
            self.acc.emit(obs, k0, self.dt);
        }
        self.acc.flush::<P, N>(inputs);
        let rows = RowSums::new(self.pt, &self.acc, self.cur.k);
        self.acc.finish(
            self.disc.r0,
            self.opts.model,
            end,
            self.cur.k,
            self.dt,
            self.n_in,
            &self.cur.st,
            &rows,
        )
    }
}

/// Sums over the steps of a run of the terms that depend on the inputs alone (not on the
/// battery state): shaft power, copper loss, back-EMF power, ΣV_MAC·I_MAC and the
/// auxiliary current. None of them is accumulated in the step loop: the loop's block
/// flush (see [`Acc`]) sums four raw moments of the rows it used (Σ Q·ω, Σ Q², Σ Q, Σ ω
/// over all rotors) while they are still in cache, and with I_MAC = K_F·Q + I_0
/// (eq. 10) and V_MAC = I_MAC·R_m + ω/K_V (eq. 11) every term is a combination of them:
///
/// ```text
/// Σ I_MAC² = K_F²·ΣQ² + 2·K_F·I_0·ΣQ + n·I_0²      copper = R_m·Σ I_MAC²
/// Σ (ω/K_V)·I_MAC = (K_F·ΣQω + I_0·Σω)/K_V         Σ V_MAC·I_MAC = copper + that
/// ```
#[derive(Debug, Default)]
struct RowSums {
    p_mech: f64,
    p_copper: f64,
    p_no_load: f64,
    p_conversion: f64,
    p_sw: f64,
    i_aux: f64,
}

impl RowSums {
    /// The terms from the input moments the run accumulated over its `steps` steps.
    fn new(pt: &Powertrain, acc: &Acc, steps: u64) -> Self {
        let [s_qw, s_qq, s_q, s_w] = acc.moments.map(|a| a[0] + a[1]);
        let cnt = (steps * pt.rotors as u64) as f64;
        let (mo, e) = (&pt.motor, &pt.esc);
        let (kf, i0) = (mo.kf_a_per_nm, mo.i0_a);
        let s_imac2 = kf * kf * s_qq + 2.0 * kf * i0 * s_q + cnt * i0 * i0;
        let p_emf = (kf * s_qw + i0 * s_w) * mo.inv_kv;
        let p_copper = mo.rm_ohm * s_imac2;
        let s_p = p_copper + p_emf;
        RowSums {
            p_mech: s_qw,
            p_copper,
            p_no_load: p_emf - s_qw,
            p_conversion: (e.phase_factor - 1.0) * s_p,
            p_sw: e.half_tsw_f * e.phase_factor * s_p,
            i_aux: acc.sums[8][0] + acc.sums[8][1],
        }
    }
}

/// Steps whose per-step values are buffered before they are summed (see [`Acc`]).
const BLOCK: usize = 32;

/// Running sums of a run, in SI (J, A·s).
///
/// The step loop only writes each step's values into a small block; every [`BLOCK`]
/// steps (and at the end) they are summed in a separate pass two steps wide. This keeps
/// a dozen accumulators out of the registers of the step loop, whose time is set by the
/// one dependency chain V_B → I_B → SoC → V_OC → V_B. The order of the additions
/// depends only on the step count, so results stay deterministic.
struct Acc {
    n: usize,
    i_b: [f64; BLOCK],
    i_eps: [f64; BLOCK],
    v_b: [f64; BLOCK],
    v_oc: [f64; BLOCK],
    v_s: [f64; BLOCK],
    v_l: [f64; BLOCK],
    i_prev: [f64; BLOCK],
    i_aux: [f64; BLOCK],
    p_cond: [f64; BLOCK],
    /// Input row of each buffered step.
    row: [usize; BLOCK],
    /// SoC and saturation of each buffered step, kept only for an observer that takes
    /// blocks ([`Observer::BLOCKS`]).
    soc: [f64; BLOCK],
    sat: [bool; BLOCK],
    saturated: u64,
    /// Sums, two lanes each: Σ I_B, Σ V_B·I_B, Σ V_OC·I_B, Σ I_B,k−1·I_B, Σ V_S·I_B,
    /// Σ V_L·I_B, Σ V_B·I_aux, Σ P_C, Σ I_aux.
    sums: [[f64; 2]; 9],
    /// Input moments Σ Q·ω, Σ Q², Σ Q, Σ ω (see [`RowSums`]), two lanes each.
    moments: [[f64; 2]; 4],
    /// Maxima of I_B and I_EPS, minimum of V_B, two lanes each.
    max_i_b: [f64; 2],
    max_i_eps: [f64; 2],
    v_b_min: [f64; 2],
}

impl Acc {
    fn new(v_b0: f64) -> Self {
        Self {
            n: 0,
            i_b: [0.0; BLOCK],
            i_eps: [0.0; BLOCK],
            v_b: [0.0; BLOCK],
            v_oc: [0.0; BLOCK],
            v_s: [0.0; BLOCK],
            v_l: [0.0; BLOCK],
            i_prev: [0.0; BLOCK],
            i_aux: [0.0; BLOCK],
            p_cond: [0.0; BLOCK],
            row: [0; BLOCK],
            soc: [0.0; BLOCK],
            sat: [false; BLOCK],
            saturated: 0,
            sums: [[0.0; 2]; 9],
            moments: [[0.0; 2]; 4],
            max_i_b: [f64::NEG_INFINITY; 2],
            max_i_eps: [f64::NEG_INFINITY; 2],
            v_b_min: [v_b0; 2],
        }
    }

    /// Records step k (its state and loads); sums the block when it is full, after
    /// handing it to `obs` if it takes blocks.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn add<P: Pack, const N: usize, O: Observer>(
        &mut self,
        st: &BatteryState,
        l: &StepLoads,
        i_aux: f64,
        row: usize,
        inputs: &Rows<'_>,
        obs: &mut O,
        k: u64,
        dt: f64,
    ) {
        let j = self.n;
        if j < BLOCK {
            if O::BLOCKS {
                self.soc[j] = st.soc;
                self.sat[j] = l.saturated;
            }
            self.row[j] = row;
            self.i_b[j] = l.i_b;
            self.i_eps[j] = l.i_eps;
            self.v_b[j] = st.v_b;
            self.v_oc[j] = st.v_oc;
            self.v_s[j] = st.v_s;
            self.v_l[j] = st.v_l;
            self.i_prev[j] = st.i_prev;
            self.i_aux[j] = i_aux;
            self.p_cond[j] = l.p_cond_w;
        }
        self.saturated += u64::from(l.saturated);
        self.n = j + 1;
        if self.n >= BLOCK {
            if O::BLOCKS {
                self.emit(obs, k + 1 - BLOCK as u64, dt);
            }
            self.flush::<P, N>(inputs);
        }
    }

    /// Hands the buffered steps, the first of which is step `k0`, to `obs`.
    #[inline(never)]
    fn emit<O: Observer>(&self, obs: &mut O, k0: u64, dt_s: f64) {
        let n = self.n.min(BLOCK);
        obs.block(&BlockRecord {
            k0,
            dt_s,
            input_row: &self.row[..n],
            soc: &self.soc[..n],
            v_b: &self.v_b[..n],
            i_b: &self.i_b[..n],
            v_oc: &self.v_oc[..n],
            v_s: &self.v_s[..n],
            v_l: &self.v_l[..n],
            i_eps_total: &self.i_eps[..n],
            saturated: &self.sat[..n],
        });
    }

    /// Sums the buffered steps into the lanes and empties the block; `N` as in
    /// [`Lane::step`]. Each sum is its own two-lane loop over the block (which the
    /// compiler vectorises). The rows the block used are still in cache, so the input
    /// moments of [`RowSums`] are taken here too.
    #[inline(never)]
    fn flush<P: Pack, const N: usize>(&mut self, inputs: &Rows<'_>) {
        self.flush_rows::<P, N>(inputs.om, inputs.tq, inputs.rotors, inputs.base);
    }

    /// [`Acc::flush`] with the inputs' speeds, torques and rotor count given directly:
    /// `om` and `tq` start at input row `base`.
    #[inline(always)]
    fn flush_rows<P: Pack, const N: usize>(
        &mut self,
        om: &[f64],
        tq: &[f64],
        rotors: usize,
        base: usize,
    ) {
        let n = self.n.min(BLOCK);
        let add = |acc: &mut [f64; 2], x: [f64; 2]| {
            acc[0] += x[0];
            acc[1] += x[1];
        };
        let (i_b, v_b) = (&self.i_b[..n], &self.v_b[..n]);
        add(&mut self.sums[0], lanes_sum(i_b));
        add(&mut self.sums[1], lanes_dot(v_b, i_b));
        if P::THEVENIN {
            add(&mut self.sums[2], lanes_dot(&self.v_oc[..n], i_b));
            add(&mut self.sums[3], lanes_dot(&self.i_prev[..n], i_b));
            add(&mut self.sums[4], lanes_dot(&self.v_s[..n], i_b));
            add(&mut self.sums[5], lanes_dot(&self.v_l[..n], i_b));
        } else {
            // Constant model: V_OC is the terminal voltage; no R_0 or RC terms.
            add(&mut self.sums[2], lanes_dot(v_b, i_b));
        }
        add(&mut self.sums[6], lanes_dot(v_b, &self.i_aux[..n]));
        add(&mut self.sums[7], lanes_sum(&self.p_cond[..n]));
        add(&mut self.sums[8], lanes_sum(&self.i_aux[..n]));
        lanes_max(&mut self.max_i_b, i_b);
        lanes_max(&mut self.max_i_eps, &self.i_eps[..n]);
        // V_B,k of the block's steps (V_B,0 is the initial minimum; the state after the
        // last step is folded in by `finish`).
        lanes_min(&mut self.v_b_min, v_b);
        // Σ Q·ω, Σ Q², Σ Q, Σ ω over the rotors of the block's rows: one flat range
        // unless the block wraps around the end of the inputs.
        let r = if N > 0 { N } else { rotors };
        let mut moments = |range: std::ops::Range<usize>| {
            let (w, q) = (&om[range.clone()], &tq[range]);
            add(&mut self.moments[0], lanes_dot(q, w));
            add(&mut self.moments[1], lanes_dot(q, q));
            add(&mut self.moments[2], lanes_sum(q));
            add(&mut self.moments[3], lanes_sum(w));
        };
        if n > 0 {
            let (first, last) = (self.row[0], self.row[n - 1]);
            if last >= first && last - first == n - 1 {
                moments((first - base) * r..(last + 1 - base) * r);
            } else {
                for &row in &self.row[..n] {
                    moments((row - base) * r..(row + 1 - base) * r);
                }
            }
        }
        self.n = 0;
    }
    #[allow(clippy::too_many_arguments)]
    fn finish(
        &self,
        r0: f64,
        model: BatteryModel,
        end: EndReason,
        steps: u64,
        dt: f64,
        n_in: usize,
        st: &BatteryState,
        rows: &RowSums,
    ) -> RunSummary {
        let n = steps as f64;
        let wh = dt / 3600.0;
        let total = |j: usize| self.sums[j][0] + self.sums[j][1];
        let (sum_i_b, e_term, e_chem) = (total(0), total(1), total(2));
        let (e_r0, e_rcs, e_rcl) = (r0 * total(3), -total(4), -total(5));
        let (e_aux, e_cond) = (total(6), total(7));
        let max_i_b = self.max_i_b[0].max(self.max_i_b[1]);
        let max_i_eps = self.max_i_eps[0].max(self.max_i_eps[1]);
        // A collapsed pack (the demanded power beyond what it can deliver) leaves the
        // model's state at a terminal voltage ≤ 0 that no pack has: reported as 0 V.
        let v_b_end = if end == EndReason::VoltageCollapse {
            st.v_b.max(0.0)
        } else {
            st.v_b
        };
        let v_b_min = self.v_b_min[0].min(self.v_b_min[1]).min(v_b_end);
        RunSummary {
            battery_model: model,
            end_reason: end,
            steps,
            dt_s: dt,
            flight_time_s: n * dt,
            laps: n / n_in as f64,
            saturated_steps: self.saturated,
            i_b_max_a: max_i_b,
            i_b_mean_a: sum_i_b / n,
            i_eps_max_a: max_i_eps,
            i_eps_mean_a: (sum_i_b - rows.i_aux) / n,
            charge_ah: sum_i_b * wh,
            energy_wh: e_term * wh,
            v_b_min_v: v_b_min,
            v_b_end_v: v_b_end,
            soc_end: st.soc,
            breakdown: EnergyBreakdown {
                chemical_wh: e_chem * wh,
                r0_wh: e_r0 * wh,
                rc_short_wh: e_rcs * wh,
                rc_long_wh: e_rcl * wh,
                terminal_wh: e_term * wh,
                auxiliary_wh: e_aux * wh,
                esc_conduction_wh: e_cond * wh,
                esc_switching_wh: rows.p_sw * wh,
                phase_conversion_wh: rows.p_conversion * wh,
                motor_copper_wh: rows.p_copper * wh,
                motor_no_load_wh: rows.p_no_load * wh,
                mechanical_wh: rows.p_mech * wh,
            },
        }
    }
}

/// Σ a_j·b_j in two lanes (even and odd j).
#[inline(always)]
fn lanes_dot(a: &[f64], b: &[f64]) -> [f64; 2] {
    let mut s = [0.0; 2];
    for (x, y) in a.chunks_exact(2).zip(b.chunks_exact(2)) {
        s[0] += x[0] * y[0];
        s[1] += x[1] * y[1];
    }
    if a.len() % 2 == 1 && b.len() == a.len() {
        let j = a.len() - 1;
        s[0] += a[j] * b[j];
    }
    s
}

/// Σ a_j in two lanes (even and odd j).
#[inline(always)]
fn lanes_sum(a: &[f64]) -> [f64; 2] {
    let mut s = [0.0; 2];
    for x in a.chunks_exact(2) {
        s[0] += x[0];
        s[1] += x[1];
    }
    if let [.., last] = a {
        if a.len() % 2 == 1 {
            s[0] += last;
        }
    }
    s
}

/// Running maximum in two lanes (NaN never replaces a value).
#[inline(always)]
fn lanes_max(m: &mut [f64; 2], a: &[f64]) {
    for x in a.chunks_exact(2) {
        m[0] = if x[0] > m[0] { x[0] } else { m[0] };
        m[1] = if x[1] > m[1] { x[1] } else { m[1] };
    }
    if let [.., last] = a {
        if a.len() % 2 == 1 && *last > m[0] {
            m[0] = *last;
        }
    }
}

/// Running minimum in two lanes (NaN never replaces a value).
#[inline(always)]
fn lanes_min(m: &mut [f64; 2], a: &[f64]) {
    for x in a.chunks_exact(2) {
        m[0] = if x[0] < m[0] { x[0] } else { m[0] };
        m[1] = if x[1] < m[1] { x[1] } else { m[1] };
    }
    if let [.., last] = a {
        if a.len() % 2 == 1 && *last < m[0] {
            m[0] = *last;
        }
    }
}

/// One independent run of a batch.
#[derive(Debug, Clone, Copy)]
pub struct Job<'a> {
    /// The vehicle.
    pub powertrain: &'a Powertrain,
    /// Its inputs.
    pub inputs: &'a RotorInputs,
    /// How to run it.
    pub options: RunOptions,
}

/// Evaluates many independent runs in parallel with rayon (summaries only, in the
/// order of `jobs`; the result does not depend on the thread count).
///
/// Quadrotor jobs whose pack is the constant baseline, or Thévenin with a grid OCV
/// table or a polynomial of degree ≤ 7 (the shipped vehicles), are run four at a time
/// on each thread in lockstep SIMD lanes (see `run/lanes.rs`; AVX when the CPU has
/// it, SSE2 otherwise), which gives more vehicle-steps per second per core than one
/// run alone. Every summary is bit-for-bit the one [`run`] gives for that job alone;
/// other jobs (other rotor counts, other OCV forms, refused options) simply call
/// [`run`].
pub fn run_batch(jobs: &[Job<'_>]) -> Vec<Result<RunSummary, InputError>> {
    // Jobs per lane group: enough to keep the lanes full while runs of different
    // lengths end, small enough to spread a batch over the threads.
    const GROUP: usize = 4 * lanes::L;
    let mut classes: Vec<Vec<usize>> = vec![Vec::new(); lanes::Class::ALL.len()];
    let mut units: Vec<(Option<lanes::Class>, Vec<usize>)> = Vec::new();
    for (i, j) in jobs.iter().enumerate() {
        match lanes::Class::of(j) {
            Some(c) => {
                let g = lanes::Class::ALL.iter().position(|&x| x == c).unwrap_or(0);
                classes[g].push(i);
            }
            None => units.push((None, vec![i])),
        }
    }
    for (c, idx) in lanes::Class::ALL.iter().zip(&classes) {
        for chunk in idx.chunks(GROUP) {
            // A lone run gains nothing from the lanes.
            let c = (chunk.len() > 1).then_some(*c);
            units.push((c, chunk.to_vec()));
        }
    }
    let done: Vec<Vec<(usize, Result<RunSummary, InputError>)>> = units
        .par_iter()
        .map(|(c, idx)| match c {
            Some(c) => lanes::run_group(*c, jobs, idx)
                .into_iter()
                .map(|(i, s)| (i, Ok(s)))
                .collect(),
            None => idx
                .iter()
                .map(|&i| {
                    let j = &jobs[i];
                    (i, run(j.powertrain, j.inputs, &j.options, &mut ()))
                })
                .collect(),
        })
        .collect();
    let mut out: Vec<Option<Result<RunSummary, InputError>>> = vec![None; jobs.len()];
    for (i, r) in done.into_iter().flatten() {
        out[i] = Some(r);
    }
    debug_assert!(out.iter().all(Option::is_some));
    out.into_iter().flatten().collect()
}
