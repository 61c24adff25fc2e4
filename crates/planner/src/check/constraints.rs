//! Stage 5 of the check: the constraints, each judged over the flight — the limits that
//! apply ([`EffectiveLimits`]), the kinematic scan over the samples and the scan of the
//! electrical trace — as one [`ConstraintResult`] each.

use serde::Serialize;
use sortie_energy::{EndReason, RunSummary, Trace};

use super::KINEMATIC_TOLERANCE;
use crate::mission::{
    Mission, DEFAULT_SOC_RESERVE, DEFAULT_V_CUTOFF_CELL_V, PLANNING_ACCEL_FRACTION,
};
use crate::vehicle::FlightVehicle;
use sortie_dynamics::flatness::Vec3;
use sortie_trajectory::State;

/// The limits a check applies, after mission overrides and vehicle defaults.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EffectiveLimits {
    /// Pack cut-off voltage \[V\].
    pub v_cutoff_v: f64,
    /// SoC reserve at landing.
    pub soc_reserve: f64,
    /// Largest ESC duty.
    pub duty_max: f64,
    /// Largest tilt \[deg\].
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

/// Outcome of `--endurance`: the mission flown as a lap until a stop condition.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Endurance {
    /// Whole laps completed.
    pub laps_completed: u64,
    /// Laps flown, fractional.
    pub laps: f64,
    /// Flight time until the stop \[s\].
    pub flight_time_s: f64,
    /// What stopped it: `soc_floor` (the reserve), `voltage_cutoff`, `voltage_collapse`,
    /// `esc_saturation`, `rotor_thrust_max`, `time_limit`, `no_discharge`.
    pub end_reason: &'static str,
    /// Duration of one lap \[s\].
    pub lap_time_s: f64,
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
    /// Where the worst value occurs \[s\].
    pub t_s: f64,
    /// Where the worst value occurs \[m\].
    pub position_m: Vec3,
    /// Whether it holds.
    pub satisfied: bool,
    /// First time the constraint is violated \[s\].
    pub first_violation_t_s: Option<f64>,
    /// Steps (or samples) in violation.
    pub violating_steps: u64,
}

/// The per-sample inputs of the constraint evaluators: t_k = k·Δt (the same values as
/// [`Samples::t_s`]), positions from the states, and the chain's outputs.
#[derive(Clone, Copy)]
pub(super) struct SampleView<'a> {
    states: &'a [State],
    outs: Outs<'a>,
    dt: f64,
}

impl<'a> SampleView<'a> {
    /// The view of `states` (at t_k = k·`dt`) and the chain's rotor thrusts and
    /// attitude flags for them.
    pub(super) fn new(
        states: &'a [State],
        rotor_thrust_n: &'a [[f64; 4]],
        attitude_ok: &'a [bool],
        dt: f64,
    ) -> Self {
        Self {
            states,
            outs: Outs {
                rotor_thrust_n,
                attitude_ok,
            },
            dt,
        }
    }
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

/// The constraints that need only the samples (no electrical trace): the rotor thrust
/// floor, tilt, speed and acceleration, in that order.
pub(super) fn kinematic(
    samples: SampleView<'_>,
    tilt_deg: &[f64],
    speed_mps: &[f64],
    accel_mps2: &[f64],
    limits: &EffectiveLimits,
) -> [ConstraintResult; 4] {
    let ks = KinematicScan { samples };
    [
        ks.rotor_thrust_min(),
        ks.kinematic("tilt", "deg", tilt_deg, limits.max_tilt_deg, 0.0),
        ks.kinematic(
            "speed",
            "m/s",
            speed_mps,
            limits.max_speed_mps,
            KINEMATIC_TOLERANCE,
        ),
        ks.kinematic(
            "acceleration",
            "m/s²",
            accel_mps2,
            limits.max_accel_mps2,
            KINEMATIC_TOLERANCE,
        ),
    ]
}

/// The constraints on the electrical trace of a one-pass check: battery voltage, SoC
/// reserve, mission complete (of a lap of `lap_n` samples), ESC duty and the rotor thrust
/// ceiling, in that order (the last one scanned while the others are).
pub(super) fn electrical(
    ctx: &Ctx<'_>,
    summary: &RunSummary,
    lap_n: usize,
) -> Vec<ConstraintResult> {
    let (first, thrust) = rayon::join(
        || {
            [
                ctx.battery_voltage(summary),
                ctx.soc_reserve(summary),
                ctx.mission_complete(summary, lap_n),
                ctx.esc_duty(),
            ]
        },
        || ctx.rotor_thrust_max(),
    );
    let mut constraints = Vec::with_capacity(5);
    constraints.extend(first);
    constraints.push(thrust);
    constraints
}

/// An endurance run's outcome (laps of `lap_n` samples until the run's own stop or the
/// first saturation) and its `endurance_laps` constraint (at least one lap).
pub(super) fn endurance(
    ctx: &Ctx<'_>,
    summary: &RunSummary,
    lap_n: usize,
    dt: f64,
) -> (Endurance, ConstraintResult) {
    let trace = ctx.trace;
    let hard = ctx.first_saturation();
    let end_k = hard.map_or(trace.len(), |(k, _)| k);
    let laps = end_k as f64 / lap_n as f64;
    let laps_completed = (end_k / lap_n) as u64;
    let end_reason = match hard {
        Some((_, why)) => why,
        None => summary.end_reason.name(),
    };
    let endurance = Endurance {
        laps_completed,
        laps,
        flight_time_s: end_k as f64 * dt,
        end_reason,
        lap_time_s: lap_n as f64 * dt,
    };
    let pos = |k: usize| ctx.samples.states[trace.input_row.get(k).copied().unwrap_or(0)].p;
    let ok = laps_completed >= 1;
    let laps_constraint = ConstraintResult {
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
    };
    (endurance, laps_constraint)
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
pub(super) struct Ctx<'a> {
    /// The samples.
    pub(super) samples: SampleView<'a>,
    /// The electrical run's trace.
    pub(super) trace: &'a Trace,
    /// Largest rotor thrust the ESC can hold at each step [N].
    pub(super) thrust_max_n: &'a [f64],
    /// The limits applied.
    pub(super) limits: &'a EffectiveLimits,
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
