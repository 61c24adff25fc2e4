//! `sortie calibrate`: the vehicle parameters no datasheet gives, identified from a
//! user's own flight logs, with a k-fold estimate of the calibrated vehicle's pre-flight
//! prediction error (issue #18, item 4).
//!
//! # What is identified ([`Param`])
//! - first, from the logs' rest segments with the motors off ([`crate::rest`], unless
//!   [`CalibrateOptions::rest`] is false): `loads.i_fcs_a`, the avionics current, and
//!   where enough flights rest at both ends the `[battery.ocv]` curve — identified on each
//!   fit's own training flights, before the parameters below;
//! - `mass_kg`, the all-up mass without payload — only when the mass is unknown
//!   ([`CalibrateOptions::mass_known`] false);
//! - `motor.i0_a`, the motor's no-load current — only when the mass is known: the one
//!   term of the electrical model (eq. 10–11) that adds power independent of thrust, so
//!   it lumps every loss the rotor, motor and ESC models miss (the propulsive-power
//!   term). Mass and no-load current trade off in hover, and on the Matrice 100 flights
//!   forward flight does not tell them apart (their correlation from the Jacobian is
//!   −0.9999 when both are free; each standard error was ±2.6 kg and ±6 A when the drag
//!   area was fitted to the charge too, correlation −0.9997), so one
//!   of the two is identified and the other enters the Jacobian only, to report the
//!   correlation ([`CalibrateOptions::probe`], [`Fit::correlation`]);
//! - `airframe.drag.cd_area_m2`, the quadratic body drag area — not from the charge but
//!   from the logged attitude in flight ([`crate::drag_tilt`]: the tilt against the
//!   airspeed gives the drag per unit mass, the area is that times the identified mass
//!   plus the payload), since a replay takes the logged attitude and hardly depends on
//!   it; kept at the file's value when fewer than two flights fly forward;
//! - `battery.r0_ohm`, the pack's series resistance, and with
//!   [`CalibrateOptions::rc_branch`] the short RC branch `battery.rs_ohm`,
//!   `battery.cs_f` (paper eq. 1–4), from the voltage's response to the current steps
//!   (take-off, climb, cruise, descent), at the file's level (cell or pack). The branch is
//!   off by default: on the Matrice 100 flights it moves the training voltage cost by
//!   2 % and R₀ and R_S come out ±100 % each (only their sum is determined). The long
//!   branch (`rl_ohm`, `cl_f`) is kept: on the NeuroBEM logs freeing it sends `cl_f` to
//!   its bound, correlated −0.8…−0.96 with the capacity.
//!
//! # How ([`identify`])
//! Coordinate descent with golden-section line searches over ranges set by the given file
//! ([`SearchRanges`]; [`CalibrateOptions::rounds`] rounds of
//! [`CalibrateOptions::golden_iterations`] each) on the replay of the training flights
//! ([`crate::m100_replay::replay`]): mass or no-load current minimise
//! Σ (replay charge error)², R₀, R_S and C_S minimise Σ (voltage RMSE / mean voltage)²; the
//! drag area follows the mass in closed form after each search. A
//! flight whose replay fails counts 1 in either sum. The uncertainty is the linearised
//! least-squares one at the optimum, per objective: one-sided differences give the
//! Jacobian J of the per-flight residuals, σ² = Σr²/(n − p), Cov = σ²(JᵀJ)⁻¹
//! ([`Uncertainty`]); the residuals are treated as independent, so it is a lower bound
//! on the real spread. The drag area's is the jackknife's over flights ([`crate::drag_tilt`]).
//!
//! # The error estimate ([`calibrate`])
//! k-fold cross-validation over the flights ([`CalibrateOptions::folds`], default 5:
//! flight i of the sorted list in fold i mod k): the fit is repeated on each k − 1 folds,
//! from the same starting values, and the held-out fold's flights are predicted by the
//! pre-flight check from their route alone ([`crate::m100_replay::preflight`]) and
//! replayed. Why k-fold and not leave-one-flight-out: one fit replays every training
//! flight a few hundred times (≈ 1 min for 67 flights on two cores), so 67 refits would
//! take an hour; with k = 5 each fit still sees 80 % of the flights (`--folds` equal to
//! the number of flights is leave-one-flight-out, and says so). The held-out
//! relative errors (measured − predicted) / predicted, one per flight, become the
//! vehicle file's `[calibration]` table.
//!
//! # Formats
//! The Matrice 100 CSV logs ([`TrainingLog::M100`], replayed with their anemometer's
//! wind) and every format behind `sortie_logs::FlightLog` — PX4 ULog, ArduPilot
//! DataFlash ([`TrainingLog::Flight`]: [`crate::log_replay`]; the pre-flight route read
//! off the log's replay grid by [`crate::log_replay::route_rows`]). These carry no air
//! data: each training flight is replayed in the steady wind the drag fit reads off its
//! attitude ([`Fit::wind_per_flight`], fixed through the search), each held-out flight's
//! replay and route fly in the wind its attitude implies at the fold's drag area
//! ([`crate::log_replay::attitude_wind`]). Each needs the battery current measured.

mod flights;
mod identify;

pub use flights::{TrainingFlight, TrainingLog};
pub use identify::{
    identify, CalibrateOptions, Cost, Fit, Param, SearchRanges, Uncertainty, VehicleValues,
};

use rayon::prelude::*;
use serde::Serialize;

use crate::m100_replay::{M100Error, M100Model};
use crate::rest::{rest_fit, RestColumns, RestFit, RestSeries};
use flights::Charges;
use sortie_planner::progress::Progress;
use sortie_planner::vehicle::{CalibrationMethod, FlightVehicle, Vehicle};

/// One flight's held-out errors, (measured − predicted) / predicted.
#[derive(Debug, Clone, Serialize)]
pub struct HeldOut {
    /// The flight.
    pub flight: String,
    /// Its fold (0-based).
    pub fold: usize,
    /// The pre-flight prediction's relative error, or why there is none.
    pub preflight_error_rel: Result<f64, String>,
    /// The replay's relative error, or why there is none.
    pub replay_error_rel: Result<f64, String>,
}

/// One fold's fit.
#[derive(Debug, Clone, Serialize)]
pub struct FoldFit {
    /// The fold (0-based).
    pub fold: usize,
    /// The flights held out.
    pub held_out: Vec<String>,
    /// The values fitted without them.
    pub fitted: VehicleValues,
}

/// The result of [`calibrate`].
#[derive(Debug, Clone, Serialize)]
pub struct CalibrationRun {
    /// What the rest segments of every flight gave (None: not asked for); what it
    /// identified is in the vehicle the fit started from.
    pub rest: Option<RestFit>,
    /// The fit on every flight: the values written to the vehicle file.
    pub fit: Fit,
    /// How the errors were made.
    pub method: CalibrationMethod,
    /// The fold fits.
    pub folds: Vec<FoldFit>,
    /// Per flight, its held-out errors.
    pub held_out: Vec<HeldOut>,
}

impl CalibrationRun {
    /// The held-out pre-flight errors that exist, in flight order.
    pub fn preflight_errors(&self) -> Vec<f64> {
        self.held_out
            .iter()
            .filter_map(|h| h.preflight_error_rel.as_ref().ok().copied())
            .collect()
    }

    /// The held-out replay errors that exist, in flight order.
    pub fn replay_errors(&self) -> Vec<f64> {
        self.held_out
            .iter()
            .filter_map(|h| h.replay_error_rel.as_ref().ok().copied())
            .collect()
    }
}

/// Identifies the vehicle on all `flights` and estimates its held-out errors by
/// k-fold cross-validation (module docs). Progress goes to `progress`, one stage per fit
/// and one for the held-out predictions.
pub fn calibrate(
    fv: &FlightVehicle,
    template: &M100Model,
    flights: &[TrainingFlight],
    opts: &CalibrateOptions,
    progress: &dyn Progress,
) -> Result<CalibrationRun, M100Error> {
    let k = opts.folds;
    if k < 2 || flights.len() < k {
        return Err(M100Error::Model(format!(
            "calibrate: {} flights cannot be split into {k} folds (need at least 2 folds and one flight per fold)",
            flights.len()
        )));
    }
    let all: Vec<&TrainingFlight> = flights.iter().collect();
    let (fv_all, rest) = with_rests(fv, &all, opts.rest)?;
    let fit = identify(
        &fv_all,
        template,
        &all,
        opts,
        progress,
        "fit on all flights",
    )?;
    let mut folds = Vec::with_capacity(k);
    let mut held_out: Vec<HeldOut> = Vec::with_capacity(flights.len());
    for fold in 0..k {
        let train: Vec<&TrainingFlight> = flights
            .iter()
            .enumerate()
            .filter(|(i, _)| i % k != fold)
            .map(|(_, f)| f)
            .collect();
        let stage = format!("fold {}/{k}", fold + 1);
        // The rests of the training folds only: the held-out flights' own rests do
        // not shape the vehicle they are predicted with.
        let (fv_r, _) = with_rests(fv, &train, opts.rest)?;
        let f = identify(&fv_r, template, &train, opts, progress, &stage)?;
        let (fv_f, model_f) = f.fitted.model(&fv_r, template)?;
        let test: Vec<(usize, &TrainingFlight)> = flights
            .iter()
            .enumerate()
            .filter(|(i, _)| i % k == fold)
            .collect();
        let rows: Vec<(usize, HeldOut)> = test
            .par_iter()
            .map(|(i, t)| (*i, held_out_errors(t, fold, &model_f, &fv_f)))
            .collect();
        folds.push(FoldFit {
            fold,
            held_out: rows.iter().map(|(_, h)| h.flight.clone()).collect(),
            fitted: f.fitted,
        });
        held_out.extend(rows.into_iter().map(|(_, h)| h));
    }
    // Flight order (the folds interleave).
    let order: Vec<&str> = flights.iter().map(|f| f.name.as_str()).collect();
    held_out.sort_by_key(|h| order.iter().position(|n| *n == h.flight));
    Ok(CalibrationRun {
        rest,
        fit,
        // One flight per fold is leave-one-flight-out.
        method: if k == flights.len() {
            CalibrationMethod::LeaveOneFlightOut
        } else {
            CalibrationMethod::KFold { k }
        },
        folds,
        held_out,
    })
}

/// `fv` with the auxiliary current and the OCV curve that the rest segments of
/// `flights` give ([`crate::rest`]; each only where it was identified), and what they
/// gave; `fv` unchanged and None when `use_rests` is false (`loads.i_fcs_a` from
/// [`crate::rest::AuxFit::i_fcs_a`]).
fn with_rests(
    fv: &FlightVehicle,
    flights: &[&TrainingFlight],
    use_rests: bool,
) -> Result<(FlightVehicle, Option<RestFit>), M100Error> {
    if !use_rests {
        return Ok((fv.clone(), None));
    }
    let cols: Vec<(&str, RestColumns)> = flights
        .iter()
        .filter_map(|f| Some((f.name.as_str(), f.rest_columns()?)))
        .collect();
    let series: Vec<RestSeries> = cols.iter().map(|(n, c)| c.series(n)).collect();
    let mut fit = rest_fit(&series, &fv.vehicle.powertrain.battery);
    if fit.aux.is_err() && fit.ocv.is_err() {
        return Ok((fv.clone(), Some(fit)));
    }
    let mut file = fv.vehicle.file.clone();
    if let Ok(a) = &fit.aux {
        file.loads.i_fcs_a = a.i_fcs_a(file.loads.i_payload_a);
    }
    if let Ok(o) = &fit.ocv {
        let ocv = o.config_like(&file.battery.ocv);
        // A table the vehicle file would refuse is not written: the file's curve stays.
        match ocv.build(file.battery.cells_series, "battery.ocv") {
            Ok(_) => file.battery.ocv = ocv,
            Err(e) => fit.ocv = Err(format!("the identified table does not validate: {e}")),
        }
    }
    let v = Vehicle::from_file(file, &fv.vehicle.path)?;
    Ok((FlightVehicle::from_vehicle(v)?, Some(fit)))
}

/// The pre-flight and replay errors of `t` under a fold's vehicle.
fn held_out_errors(
    t: &TrainingFlight,
    fold: usize,
    model: &M100Model,
    fv: &FlightVehicle,
) -> HeldOut {
    let rel = |c: Charges| (c.meas_ah - c.pred_ah) / c.pred_ah;
    HeldOut {
        flight: t.name.clone(),
        fold,
        preflight_error_rel: t
            .preflight_charges(model, fv)
            .map(rel)
            .map_err(|e| e.to_string()),
        replay_error_rel: t
            .replay_outcome(model)
            .map(|o| rel(o.charges))
            .map_err(|e| e.to_string()),
    }
}
