//! The verdict with the vehicle's calibrated uncertainty: a prediction interval of the
//! consumed charge, the end SoC and the lowest terminal voltage, and whether the reserve
//! and the cut-off hold at a confidence P.
//!
//! The charge interval is read off the vehicle's held-out pre-flight errors
//! (`[calibration]`, [`crate::vehicle::Calibration`]: Q = Q̂ (1 + e), e the errors' empirical quantiles).
//! The end SoC and the lowest voltage at an end of that interval come from the electrical
//! model itself (paper eq. 1–15), run again on the check's rotor rows with every rotor
//! torque scaled by one factor `s`, found so that the run draws exactly that charge: a
//! mission that needs more charge than predicted draws it as more current, which sags
//! the terminal voltage further (eq. 2–4) — the voltage bound is the model's, not a
//! linear guess. The factor is bracketed and found by false position (the charge grows
//! monotonically, nearly in proportion, with the torque). The auxiliary and no-load
//! currents do not scale: an end below what they alone draw is flagged, as is one the
//! pack does not hold.
//!
//! The re-runs start from the vehicle's initial state of charge: `prediction_interval`
//! is for a check flown from it (not a resumed one, e.g. a return home of
//! [`crate::safe_return`]).
//!
//! A vehicle without `[calibration]` has no interval ([`IntervalUnknown`]): nothing is
//! invented.

use serde::Serialize;
use sortie_energy::{run, EndReason, RotorInputs, RunOptions, RunSummary};

use super::constraints::EffectiveLimits;
use super::electrical::Setup;
use super::{CheckError, CheckOptions, CheckResult};
use crate::mission::Mission;
use crate::vehicle::FlightVehicle;

/// Confidence of `check`'s interval and verdict when none is asked for (`--confidence`).
pub const DEFAULT_CONFIDENCE: f64 = 0.9;

/// Relative tolerance on the charge an interval run draws.
const CHARGE_RTOL: f64 = 1e-6;
/// Most runs of each phase of the torque factor's search (bracketing, then false
/// position, which converges in a handful).
const MAX_SCALE_STEPS: usize = 60;

/// One end of an interval: the charge and what the electrical model gives at it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct IntervalEnd {
    /// The charge the errors' quantile asks for, Q̂ (1 + q) \[Ah\].
    pub target_charge_ah: f64,
    /// The charge the run drew \[Ah\]: the target, except when the pack empties first
    /// (`depleted`) or the target is below what the fixed loads alone draw
    /// (`below_fixed_loads`).
    pub charge_ah: f64,
    /// The factor on every rotor torque of the run.
    pub load_factor: f64,
    /// State of charge at the end of the run.
    pub soc_end: f64,
    /// Lowest terminal voltage V_B \[V\].
    pub v_b_min_v: f64,
    /// Steps whose demanded duty the ESCs could not give.
    pub saturated_steps: u64,
    /// The pack emptied (or its voltage collapsed) before the flight's end: the battery
    /// does not hold the target charge.
    pub depleted: bool,
    /// Even with no rotor torque the auxiliary and no-load currents draw more than the
    /// target: the error quantile is below what this vehicle can err on this mission,
    /// and the end is the zero-torque run's.
    pub below_fixed_loads: bool,
}

/// The prediction interval of a check and its verdict at the confidence.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PredictionInterval {
    /// Confidence P of the interval and of the verdict.
    pub confidence: f64,
    /// How the vehicle's errors were made, e.g. `leave-one-flight-out`.
    pub method: String,
    /// Flights the errors come from.
    pub flights: usize,
    /// Held-out errors the quantiles are read from.
    pub errors: usize,
    /// Free text of the vehicle's `[calibration] source`.
    pub source: String,
    /// The point prediction's consumed charge \[Ah\].
    pub predicted_charge_ah: f64,
    /// The two-sided interval's low-charge end (quantile (1 − P)/2 of the errors).
    pub lower: IntervalEnd,
    /// The two-sided interval's high-charge end (quantile (1 + P)/2).
    pub upper: IntervalEnd,
    /// The one-sided bound the verdict uses (quantile P): the charge stays below it with
    /// probability P.
    pub at_confidence: IntervalEnd,
    /// A quantile asked for lies beyond the errors' extremes: too few flights for this
    /// confidence, the interval is narrower than P says.
    pub clamped: bool,
    /// The confidence the one-sided bound really has: P, or n/(n + 1) for n errors when
    /// P asks beyond the largest (the largest quantile definition 6 reaches).
    pub supported_confidence: f64,
    /// At `at_confidence` the SoC stays at or above the reserve.
    pub reserve_holds: bool,
    /// At `at_confidence` V_B stays at or above the cut-off.
    pub cutoff_holds: bool,
    /// Both hold, the pack does not empty and the ESCs do not saturate: the mission is
    /// feasible at P (the point verdict's other constraints still apply).
    pub feasible: bool,
}

/// Why a check has no prediction interval.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct IntervalUnknown {
    /// The reason, for summary.json and stdout.
    pub reason: String,
}

/// The interval of `result` (a check of `mission` on `vehicle`) at `confidence`, or why
/// there is none: the vehicle has no `[calibration]`, or the check is an endurance run.
pub fn prediction_interval(
    mission: &Mission,
    vehicle: &FlightVehicle,
    result: &CheckResult,
    confidence: f64,
) -> Result<Result<PredictionInterval, IntervalUnknown>, CheckError> {
    let Some(cal) = &vehicle.vehicle.calibration else {
        return Ok(Err(IntervalUnknown {
            reason: format!(
                "{}: the vehicle file has no [calibration] (held-out prediction errors, \
                 written by `sortie calibrate`), so the error of this prediction is unknown",
                vehicle.vehicle.path.display()
            ),
        }));
    };
    if result.endurance.is_some() {
        return Ok(Err(IntervalUnknown {
            reason: "an endurance run flies until the battery is done: its charge is the \
                     usable charge, not a prediction with an error"
                .to_owned(),
        }));
    }
    if result.summary.end_reason != EndReason::InputsExhausted {
        return Ok(Err(IntervalUnknown {
            reason: format!(
                "the point prediction already empties the pack at t = {:.1} s ({}): the \
                 mission is infeasible whatever the error",
                result.summary.flight_time_s,
                result.summary.end_reason.name()
            ),
        }));
    }
    let q = result.summary.charge_ah;
    let (Some(two), Some(one)) = (
        cal.preflight_interval(q, confidence),
        cal.preflight_upper(q, confidence),
    ) else {
        return Err(CheckError::NotApplicable(format!(
            "confidence {confidence}: expected a number in (0, 1) and a finite charge \
             (the check drew {q} Ah)"
        )));
    };
    let Some(lower_ah) = two.lower_ah else {
        return Err(CheckError::NotApplicable(
            "a two-sided interval without its lower end".to_owned(),
        ));
    };
    let runs = ScaledRuns::new(mission, vehicle, result)?;
    let lower = runs.end(lower_ah)?;
    let upper = runs.end(two.upper_ah)?;
    let at_confidence = runs.end(one.upper_ah)?;
    let limits: &EffectiveLimits = &result.limits;
    let reserve_holds = !at_confidence.depleted && at_confidence.soc_end >= limits.soc_reserve;
    let cutoff_holds = !at_confidence.depleted && at_confidence.v_b_min_v >= limits.v_cutoff_v;
    let n = cal.preflight_charge_error_rel.len() as f64;
    let supported_confidence = if one.clamped {
        confidence.min(n / (n + 1.0))
    } else {
        confidence
    };
    Ok(Ok(PredictionInterval {
        confidence,
        method: cal.method.to_string(),
        flights: cal.flights,
        errors: cal.preflight_charge_error_rel.len(),
        source: cal.source.clone(),
        predicted_charge_ah: q,
        lower,
        upper,
        at_confidence,
        clamped: two.clamped || one.clamped,
        supported_confidence,
        reserve_holds,
        cutoff_holds,
        feasible: reserve_holds && cutoff_holds && at_confidence.saturated_steps == 0,
    }))
}

/// The check's electrical run, repeated with scaled torques.
struct ScaledRuns {
    setup: Setup,
    dt_s: f64,
    omega: Vec<f64>,
    torque: Vec<f64>,
    predicted_ah: f64,
}

impl ScaledRuns {
    fn new(
        mission: &Mission,
        vehicle: &FlightVehicle,
        result: &CheckResult,
    ) -> Result<Self, CheckError> {
        let opts = CheckOptions::default();
        let setup = Setup::new(mission, vehicle, &opts, &result.limits, true);
        let s = &result.samples;
        Ok(Self {
            setup,
            dt_s: mission.dt_s,
            omega: s.omega_rad_s.iter().flatten().copied().collect(),
            torque: s.torque_nm.iter().flatten().copied().collect(),
            predicted_ah: result.summary.charge_ah,
        })
    }

    fn run(&self, factor: f64) -> Result<RunSummary, CheckError> {
        let torque = self.torque.iter().map(|t| t * factor).collect();
        let inputs = RotorInputs::from_rows(self.dt_s, 4, self.omega.clone(), torque)?;
        let opts: RunOptions = self.setup.run_opts;
        Ok(run(&self.setup.pt, &inputs, &opts, &mut ())?)
    }

    /// The run that draws `target` [Ah]: the torque factor bracketed (0 draws only the
    /// fixed loads; doubled until the charge passes the target or the pack empties),
    /// then found by false position (Illinois), which keeps the bracket and converges
    /// superlinearly on this nearly linear charge(factor).
    fn end(&self, target: f64) -> Result<IntervalEnd, CheckError> {
        let end = |factor: f64, s: &RunSummary, below: bool| IntervalEnd {
            target_charge_ah: target,
            charge_ah: s.charge_ah,
            load_factor: factor,
            soc_end: s.soc_end,
            v_b_min_v: s.v_b_min_v,
            saturated_steps: s.saturated_steps,
            depleted: s.end_reason != EndReason::InputsExhausted,
            below_fixed_loads: below,
        };
        let tol = CHARGE_RTOL * target.max(1e-9);
        let zero = self.run(0.0)?;
        if zero.end_reason == EndReason::InputsExhausted && zero.charge_ah >= target - tol {
            return Ok(end(0.0, &zero, true));
        }
        // f(x) = charge(x) − target; a run that empties the pack counts as above.
        let excess = |s: &RunSummary| {
            if s.end_reason != EndReason::InputsExhausted {
                f64::INFINITY
            } else {
                s.charge_ah - target
            }
        };
        let (mut lo, mut f_lo) = (0.0, excess(&zero));
        let mut hi = if self.predicted_ah > 0.0 {
            (target / self.predicted_ah).max(1e-3)
        } else {
            1.0
        };
        let mut s_hi = self.run(hi)?;
        let mut f_hi = excess(&s_hi);
        let mut steps = 0;
        while f_hi < 0.0 {
            (lo, f_lo) = (hi, f_hi);
            hi *= 2.0;
            s_hi = self.run(hi)?;
            f_hi = excess(&s_hi);
            steps += 1;
            if steps == MAX_SCALE_STEPS {
                return Ok(end(hi, &s_hi, false));
            }
        }
        if f_hi.abs() <= tol {
            return Ok(end(hi, &s_hi, false));
        }
        let mut side = 0i8;
        for _ in 0..MAX_SCALE_STEPS {
            // False position while both ends are finite, bisection across a depletion.
            let x = if f_hi.is_finite() {
                (lo * f_hi - hi * f_lo) / (f_hi - f_lo)
            } else {
                0.5 * (lo + hi)
            };
            let s = self.run(x)?;
            let f = excess(&s);
            if f.abs() <= tol {
                return Ok(end(x, &s, false));
            }
            if f < 0.0 {
                (lo, f_lo) = (x, f);
                if side == -1 {
                    f_hi *= 0.5;
                }
                side = -1;
            } else {
                (hi, f_hi, s_hi) = (x, f, s);
                if side == 1 {
                    f_lo *= 0.5;
                }
                side = 1;
            }
        }
        // Not converged to the tolerance: the bracket's upper run, whose charge is
        // reported as drawn (the target stays beside it).
        Ok(end(hi, &s_hi, false))
    }
}
