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
//! linear guess. The factor is found by the fixed-point iteration s ← s · Q / Q(s),
//! which converges because the charge grows nearly in proportion to the torque.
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
/// Most fixed-point steps of the torque factor (it converges in 3–5).
const MAX_SCALE_STEPS: usize = 30;

/// One end of an interval: the charge and what the electrical model gives at it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct IntervalEnd {
    /// Consumed charge [Ah] (the quantile's; a depleted run drew less).
    pub charge_ah: f64,
    /// The factor on every rotor torque that makes the run draw `charge_ah`.
    pub load_factor: f64,
    /// State of charge at the end of the flight.
    pub soc_end: f64,
    /// Lowest terminal voltage V_B [V].
    pub v_b_min_v: f64,
    /// The pack emptied (or its voltage collapsed) before the flight's end: the run
    /// cannot draw `charge_ah`, which the battery does not hold.
    pub depleted: bool,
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
    /// The point prediction's consumed charge [Ah].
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
    /// At `at_confidence` the SoC stays at or above the reserve.
    pub reserve_holds: bool,
    /// At `at_confidence` V_B stays at or above the cut-off.
    pub cutoff_holds: bool,
    /// Both hold and the pack does not empty: the mission is feasible at P (the point
    /// verdict's other constraints still apply).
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
    let runs = ScaledRuns::new(mission, vehicle, result)?;
    let lower = runs.end(two.lower_ah.unwrap_or(q))?;
    let upper = runs.end(two.upper_ah)?;
    let at_confidence = runs.end(one.upper_ah)?;
    let limits: &EffectiveLimits = &result.limits;
    let reserve_holds = !at_confidence.depleted && at_confidence.soc_end >= limits.soc_reserve;
    let cutoff_holds = !at_confidence.depleted && at_confidence.v_b_min_v >= limits.v_cutoff_v;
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
        reserve_holds,
        cutoff_holds,
        feasible: reserve_holds && cutoff_holds,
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

    /// The run that draws `charge_ah`, or the one that empties the pack trying.
    fn end(&self, charge_ah: f64) -> Result<IntervalEnd, CheckError> {
        let mut factor = if self.predicted_ah > 0.0 {
            charge_ah / self.predicted_ah
        } else {
            1.0
        };
        let mut steps = 0;
        loop {
            let s = self.run(factor)?;
            steps += 1;
            let depleted = !matches!(s.end_reason, EndReason::InputsExhausted);
            let done = (s.charge_ah - charge_ah).abs() <= CHARGE_RTOL * charge_ah.max(1e-9);
            if depleted || done || s.charge_ah <= 0.0 || steps == MAX_SCALE_STEPS {
                return Ok(IntervalEnd {
                    charge_ah,
                    load_factor: factor,
                    soc_end: s.soc_end,
                    v_b_min_v: s.v_b_min_v,
                    depleted,
                });
            }
            factor *= charge_ah / s.charge_ah;
        }
    }
}
