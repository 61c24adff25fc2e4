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
//! DataFlash ([`TrainingLog::Flight`]: [`crate::log_replay`], no wind known; the
//! pre-flight route read off the log's replay grid by
//! [`crate::log_replay::route_rows`]). Each needs the battery current measured.

use rayon::prelude::*;
use serde::Serialize;

use std::path::{Path, PathBuf};

use crate::drag_tilt::{flight_rows, DragFit, FlightRows};
use crate::log_replay::{kinematic_spans, replay_flight_log, route_rows, LogReplay};
use crate::m100_replay::preflight::{preflight, preflight_rows};
use crate::m100_replay::{replay, M100Error, M100Model, WindSource};
use crate::rest::{rest_fit, RestColumns, RestFit, RestSeries};
use sortie_dynamics::flatness::DragModel;
use sortie_dynamics::line_search::golden_section;
use sortie_energy::ocv::Level;
use sortie_logs::flight_log::{BatterySeries, FlightLog};
use sortie_logs::m100::M100Log;
use sortie_planner::progress::Progress;
use sortie_planner::vehicle::{CalibrationMethod, FlightVehicle, Vehicle};

/// One training flight's log, by format.
#[derive(Debug, Clone)]
pub enum TrainingLog {
    /// A Matrice 100 delivery-data-set CSV log (replayed with its anemometer's wind).
    M100(Box<M100Log>),
    /// Any other log behind the neutral [`FlightLog`] (PX4 ULog, ArduPilot DataFlash):
    /// replayed by [`replay_flight_log`] against its battery `battery` (an instance of
    /// `log.batteries` with measured current), read from `source`. No wind is known.
    Flight {
        /// The log.
        log: Box<FlightLog>,
        /// Its file.
        source: PathBuf,
        /// The battery instance compared with.
        battery: u8,
    },
}

/// A training flight: its name and its log.
#[derive(Debug, Clone)]
pub struct TrainingFlight {
    /// The flight's name (file name without its ending).
    pub name: String,
    /// The log.
    pub log: TrainingLog,
}

/// A replay's or a prediction's consumed charge against the measured one.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Charges {
    pred_ah: f64,
    meas_ah: f64,
}

/// What the identification and the held-out estimate read off one replay.
#[derive(Debug, Clone, Copy, PartialEq)]
struct ReplayOutcome {
    /// (predicted − measured) / measured charge.
    charge_error_rel: f64,
    /// Voltage RMSE / mean measured voltage.
    voltage_rmse_rel: f64,
    charges: Charges,
}

impl TrainingFlight {
    /// The replay under `model`: its relative charge and voltage errors and its charges.
    fn replay_outcome(&self, model: &M100Model) -> Result<ReplayOutcome, M100Error> {
        match &self.log {
            TrainingLog::M100(l) => {
                let m = replay(l, model)?.metrics;
                Ok(ReplayOutcome {
                    charge_error_rel: m.charge_error_rel,
                    voltage_rmse_rel: m.voltage_rmse_rel,
                    charges: Charges {
                        pred_ah: m.charge_pred_ah,
                        meas_ah: m.charge_meas_ah,
                    },
                })
            }
            TrainingLog::Flight {
                log,
                source,
                battery,
            } => {
                let r = self.flight_replay((log, source, *battery), model)?;
                let (Some(e), Some(q)) = (r.charge_error_rel, r.charge_meas_ah) else {
                    return Err(self.no_charge());
                };
                Ok(ReplayOutcome {
                    charge_error_rel: e,
                    voltage_rmse_rel: r.voltage_rmse_rel,
                    charges: Charges {
                        pred_ah: r.charge_pred_ah,
                        meas_ah: q,
                    },
                })
            }
        }
    }

    /// The pre-flight prediction from the route alone against the measured charge.
    fn preflight_charges(
        &self,
        model: &M100Model,
        fv: &FlightVehicle,
    ) -> Result<Charges, M100Error> {
        let p = match &self.log {
            TrainingLog::M100(l) => preflight(l, model, fv)?.0,
            TrainingLog::Flight {
                log,
                source,
                battery,
            } => {
                let rows = route_rows(log, source, self.battery(log, *battery)?, model)?;
                preflight_rows(&rows.rows(), model, fv)?.0
            }
        };
        Ok(Charges {
            pred_ah: p.charge_pred_ah,
            meas_ah: p.charge_meas_ah,
        })
    }

    /// The battery samples with measured current, for [`crate::rest`]: time, voltage,
    /// current (the Matrice 100's offset-corrected), non-finite samples left out.
    fn rest_columns(&self) -> Option<RestColumns> {
        let mut c = RestColumns::default();
        let mut push = |t: f64, v: f64, i: f64| {
            if t.is_finite() && v.is_finite() && i.is_finite() {
                c.t_s.push(t);
                c.voltage_v.push(v);
                c.current_a.push(i);
            }
        };
        match &self.log {
            TrainingLog::M100(l) => {
                for k in 0..l.t_s.len() {
                    push(l.t_s[k], l.voltage_v[k], l.current_a[k]);
                }
            }
            TrainingLog::Flight { log, battery, .. } => {
                let b = log.batteries.iter().find(|b| b.instance == *battery)?;
                for (k, i) in b.current_a.iter().enumerate() {
                    if let Some(i) = i {
                        push(b.t_s[k], b.voltage_v[k], *i);
                    }
                }
            }
        }
        Some(c)
    }

    /// This flight's airborne rows for the drag ([`flight_rows`]) on `model`'s grid, with
    /// the anemometer's air velocity where the log has one and `model` uses it (else its
    /// wind is estimated); `None` when the log has no airborne row with position,
    /// velocity and attitude.
    fn drag_rows(&self, model: &M100Model) -> Option<FlightRows> {
        let (spans, alt_m, air) = match &self.log {
            TrainingLog::M100(l) => (
                l.resample(model.dt_s, model.max_gap_s).ok()?,
                l.origin_lon_lat_alt[2],
                model.wind == WindSource::Anemometer,
            ),
            TrainingLog::Flight {
                log,
                source,
                battery,
            } => {
                let b = self.battery(log, *battery).ok()?;
                let (spans, alt_m) = kinematic_spans(log, source, b, model).ok()?;
                (spans, alt_m, false)
            }
        };
        let rho = sortie_dynamics::atmosphere::isa_density_kg_m3(alt_m).ok()?;
        flight_rows(&spans, rho, air)
    }

    fn flight_replay(
        &self,
        (log, source, battery): (&FlightLog, &Path, u8),
        model: &M100Model,
    ) -> Result<LogReplay, M100Error> {
        replay_flight_log(log, source, self.battery(log, battery)?, model)
    }

    fn battery<'a>(
        &self,
        log: &'a FlightLog,
        instance: u8,
    ) -> Result<&'a BatterySeries, M100Error> {
        log.batteries
            .iter()
            .find(|b| b.instance == instance)
            .ok_or_else(|| M100Error::Model(format!("{}: no battery {instance}", self.name)))
    }

    fn no_charge(&self) -> M100Error {
        M100Error::Model(format!(
            "{}: no measured charge inside the motors-on window",
            self.name
        ))
    }
}

/// A vehicle-file value the calibration can identify.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Param {
    /// `mass_kg` \[kg\].
    MassKg,
    /// `motor.i0_a` \[A\].
    MotorI0A,
    /// `airframe.drag.cd_area_m2` \[m²\].
    CdAreaM2,
    /// `battery.r0_ohm` at the file's level \[Ω\].
    R0CellOhm,
    /// `battery.rs_ohm`, the short RC branch's resistance, at the file's level \[Ω\].
    RsOhm,
    /// `battery.cs_f`, the short RC branch's capacitance, at the file's level \[F\].
    CsF,
}

/// What a [`Param`] is fitted to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Objective {
    Charge,
    Voltage,
    /// The attitude in flight ([`crate::drag_tilt`]), in closed form.
    Attitude,
}

impl Param {
    /// The dotted key in the vehicle file.
    pub fn key(self) -> &'static str {
        match self {
            Param::MassKg => "mass_kg",
            Param::MotorI0A => "motor.i0_a",
            Param::CdAreaM2 => "airframe.drag.cd_area_m2",
            Param::R0CellOhm => "battery.r0_ohm",
            Param::RsOhm => "battery.rs_ohm",
            Param::CsF => "battery.cs_f",
        }
    }

    fn objective(self) -> Objective {
        match self {
            Param::R0CellOhm | Param::RsOhm | Param::CsF => Objective::Voltage,
            Param::MassKg | Param::MotorI0A => Objective::Charge,
            Param::CdAreaM2 => Objective::Attitude,
        }
    }
}

/// The search intervals of the line searches for one vehicle file: the mass 0.4–3 × the
/// file's, the no-load current 0–5 A, the drag area 0–0.5 m², R₀ 0.5–30 mΩ and R_S
/// 0–30 mΩ per cell, C_S 200–50 000 F per cell, each at the file's level (R × N_s/N_p,
/// C × N_p/N_s for pack values) — wide enough for any multirotor's pack.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SearchRanges {
    /// `mass_kg` \[kg\].
    pub mass_kg: [f64; 2],
    /// `motor.i0_a` \[A\].
    pub i0_a: [f64; 2],
    /// `airframe.drag.cd_area_m2` \[m²\].
    pub cd_area_m2: [f64; 2],
    /// `battery.r0_ohm` at the file's level \[Ω\].
    pub r0_ohm: [f64; 2],
    /// `battery.rs_ohm` at the file's level \[Ω\].
    pub rs_ohm: [f64; 2],
    /// `battery.cs_f` at the file's level \[F\].
    pub cs_f: [f64; 2],
}

impl SearchRanges {
    /// The ranges for `fv`'s file.
    pub fn of(fv: &FlightVehicle) -> Self {
        let f = &fv.vehicle.file;
        let b = &f.battery;
        let per_cell = match b.values {
            Level::Cell => 1.0,
            Level::Pack => f64::from(b.cells_series) / f64::from(b.cells_parallel.max(1)),
        };
        Self {
            mass_kg: [0.4 * f.mass_kg, 3.0 * f.mass_kg],
            i0_a: [0.0, 5.0],
            cd_area_m2: [0.0, 0.5],
            r0_ohm: [0.0005 * per_cell, 0.03 * per_cell],
            rs_ohm: [0.0, 0.03 * per_cell],
            cs_f: [200.0 / per_cell, 50_000.0 / per_cell],
        }
    }

    /// The interval of `p`.
    pub fn get(&self, p: Param) -> [f64; 2] {
        match p {
            Param::MassKg => self.mass_kg,
            Param::MotorI0A => self.i0_a,
            Param::CdAreaM2 => self.cd_area_m2,
            Param::R0CellOhm => self.r0_ohm,
            Param::RsOhm => self.rs_ohm,
            Param::CsF => self.cs_f,
        }
    }

    /// The step of the one-sided difference of the uncertainty (1 % of the range).
    fn step(&self, p: Param) -> f64 {
        let [a, b] = self.get(p);
        0.01 * (b - a)
    }
}

/// The values a calibration may change, as in the vehicle file.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct VehicleValues {
    /// `mass_kg` \[kg\].
    pub mass_kg: f64,
    /// `motor.i0_a` \[A\].
    pub i0_a: f64,
    /// `airframe.drag.cd_area_m2` \[m²\].
    pub cd_area_m2: f64,
    /// `battery.r0_ohm` (per cell, the file's level) \[Ω\].
    pub r0_cell_ohm: f64,
    /// `battery.rs_ohm` (the file's level) \[Ω\].
    pub rs_ohm: f64,
    /// `battery.cs_f` (the file's level) \[F\].
    pub cs_f: f64,
}

impl VehicleValues {
    /// The values of `fv`'s file.
    pub fn of(fv: &FlightVehicle) -> Self {
        let f = &fv.vehicle.file;
        Self {
            mass_kg: f.mass_kg,
            i0_a: f.motor.i0_a,
            cd_area_m2: match fv.airframe.drag {
                DragModel::Quadratic { cd_area_m2 } => cd_area_m2,
                _ => 0.0,
            },
            r0_cell_ohm: f.battery.r0_ohm,
            rs_ohm: f.battery.rs_ohm,
            cs_f: f.battery.cs_f,
        }
    }

    /// The value of `p`.
    pub fn get(&self, p: Param) -> f64 {
        match p {
            Param::MassKg => self.mass_kg,
            Param::MotorI0A => self.i0_a,
            Param::CdAreaM2 => self.cd_area_m2,
            Param::R0CellOhm => self.r0_cell_ohm,
            Param::RsOhm => self.rs_ohm,
            Param::CsF => self.cs_f,
        }
    }

    /// These values with `p` set to `x`.
    pub fn with(mut self, p: Param, x: f64) -> Self {
        match p {
            Param::MassKg => self.mass_kg = x,
            Param::MotorI0A => self.i0_a = x,
            Param::CdAreaM2 => self.cd_area_m2 = x,
            Param::R0CellOhm => self.r0_cell_ohm = x,
            Param::RsOhm => self.rs_ohm = x,
            Param::CsF => self.cs_f = x,
        }
        self
    }

    /// `fv` with these values written into its file and the vehicle rebuilt (validated,
    /// rotor recalibrated at the new mass).
    pub fn apply(&self, fv: &FlightVehicle) -> Result<FlightVehicle, M100Error> {
        let mut file = fv.vehicle.file.clone();
        file.mass_kg = self.mass_kg;
        file.motor.i0_a = self.i0_a;
        file.battery.r0_ohm = self.r0_cell_ohm;
        file.battery.rs_ohm = self.rs_ohm;
        file.battery.cs_f = self.cs_f;
        if let Some(a) = file.airframe.as_mut() {
            a.drag = DragModel::Quadratic {
                cd_area_m2: self.cd_area_m2,
            };
        }
        let v = Vehicle::from_file(file, &fv.vehicle.path)?;
        Ok(FlightVehicle::from_vehicle(v)?)
    }

    /// The replay model of these values, with `template`'s replay settings.
    fn model(
        &self,
        fv: &FlightVehicle,
        template: &M100Model,
    ) -> Result<(FlightVehicle, M100Model), M100Error> {
        let fv = self.apply(fv)?;
        let mut m = M100Model::from_flight_vehicle(&fv)?;
        m.payload_kg = template.payload_kg;
        m.wind = template.wind;
        m.dt_s = template.dt_s;
        m.max_gap_s = template.max_gap_s;
        m.motors_on_a = template.motors_on_a;
        Ok((fv, m))
    }
}

/// Settings of a calibration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CalibrateOptions {
    /// The vehicle file's `mass_kg` is the real mass: it is kept, not identified.
    pub mass_known: bool,
    /// Identify the short RC branch (R_S, C_S) beside R₀.
    pub rc_branch: bool,
    /// Identify the auxiliary current and the OCV curve from the logs' rest segments
    /// ([`crate::rest`]) before the fit, where they have them.
    pub rest: bool,
    /// Folds of the error estimate (≥ 2).
    pub folds: usize,
    /// Rounds of the coordinate descent.
    pub rounds: usize,
    /// Golden-section iterations per line search (interval × 0.618 each).
    pub golden_iterations: usize,
}

impl Default for CalibrateOptions {
    /// Mass unknown, R₀ only, rests used, 5 folds, 3 rounds of 14 iterations.
    fn default() -> Self {
        Self {
            mass_known: false,
            rc_branch: false,
            rest: true,
            folds: 5,
            rounds: 3,
            golden_iterations: 14,
        }
    }
}

impl CalibrateOptions {
    /// The parameters identified: mass (when unknown) or else the no-load current, the
    /// drag area, R₀, and with [`CalibrateOptions::rc_branch`] the short RC branch (R_S,
    /// C_S).
    pub fn params(&self) -> Vec<Param> {
        let power = if self.mass_known {
            Param::MotorI0A
        } else {
            Param::MassKg
        };
        let mut p = vec![power, Param::CdAreaM2, Param::R0CellOhm];
        if self.rc_branch {
            p.extend([Param::RsOhm, Param::CsF]);
        }
        p
    }

    /// The one of mass and no-load current that is not identified: it enters the
    /// Jacobian only, for [`Fit::correlation`].
    pub fn probe(&self) -> Param {
        if self.mass_known {
            Param::MassKg
        } else {
            Param::MotorI0A
        }
    }
}

/// The training cost of one set of values.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Cost {
    /// Σ (replay charge error)² (failed replays count 1).
    pub charge: f64,
    /// Σ (voltage RMSE / mean voltage)² (failed replays count 1).
    pub voltage: f64,
    /// Replays that failed.
    pub failed: usize,
    /// Median |replay charge error| of the flights that replayed.
    pub median_abs_charge_error: Option<f64>,
    #[serde(skip)]
    charge_residuals: Vec<f64>,
    #[serde(skip)]
    voltage_residuals: Vec<f64>,
}

/// The cost of `values` on `flights` (replays in parallel, summed in flight order).
fn cost(
    values: &VehicleValues,
    fv: &FlightVehicle,
    template: &M100Model,
    flights: &[&TrainingFlight],
) -> Result<Cost, M100Error> {
    let model = values.model(fv, template)?.1;
    let per: Vec<Option<(f64, f64)>> = flights
        .par_iter()
        .map(|f| {
            f.replay_outcome(&model)
                .ok()
                .map(|o| (o.charge_error_rel, o.voltage_rmse_rel))
        })
        .collect();
    let charge_residuals: Vec<f64> = per.iter().map(|p| p.map_or(1.0, |x| x.0)).collect();
    let voltage_residuals: Vec<f64> = per.iter().map(|p| p.map_or(1.0, |x| x.1)).collect();
    let ok: Vec<f64> = per.iter().flatten().map(|x| x.0.abs()).collect();
    Ok(Cost {
        charge: charge_residuals.iter().map(|r| r * r).sum(),
        voltage: voltage_residuals.iter().map(|r| r * r).sum(),
        failed: per.iter().filter(|p| p.is_none()).count(),
        median_abs_charge_error: crate::m100_replay::set::percentile(&ok, 0.5),
        charge_residuals,
        voltage_residuals,
    })
}

/// How well one identified value is determined.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Uncertainty {
    /// The parameter.
    pub param: Param,
    /// Its vehicle-file key.
    pub key: &'static str,
    /// The identified value.
    pub value: f64,
    /// Its linearised standard error (module docs); `None` if JᵀJ is singular.
    pub std_error: Option<f64>,
    /// The value sits at an end of its search range.
    pub at_bound: bool,
}

/// The result of [`identify`].
#[derive(Debug, Clone, Serialize)]
pub struct Fit {
    /// The flights it was fitted on.
    pub flights: Vec<String>,
    /// What was identified.
    pub params: Vec<Param>,
    /// The search intervals.
    pub ranges: SearchRanges,
    /// The starting values (the given vehicle file).
    pub initial: VehicleValues,
    /// The identified values.
    pub fitted: VehicleValues,
    /// Training cost before.
    pub cost_initial: Cost,
    /// Training cost after.
    pub cost_fitted: Cost,
    /// Each identified value with its standard error.
    pub uncertainty: Vec<Uncertainty>,
    /// The order of [`Fit::correlation`]'s rows: the charge-fitted parameters and the
    /// probe ([`CalibrateOptions::probe`]); the pack's values are left out (fitted to the
    /// voltage alone).
    pub correlation_params: Vec<Param>,
    /// Correlation matrix of the linearised fit with the probe freed as well: how well
    /// the data tell the parameters apart.
    pub correlation: Vec<Vec<Option<f64>>>,
    /// The drag per unit mass read off the attitude ([`crate::drag_tilt`]); `None`: the
    /// flights do not determine it (fewer than two with forward flight) and the file's
    /// drag area was kept.
    pub drag: Option<DragFit>,
    /// Each flight's own drag per unit mass k \[m²/kg\] (`None`: no forward flight in
    /// it), in flight order: how much the flights agree.
    pub drag_per_flight: Vec<(String, Option<f64>)>,
    /// Replays of the whole training set run.
    pub evaluations: usize,
}

/// Reports the evaluations done so far as `stage` to a [`Progress`].
struct Tick<'a> {
    progress: &'a dyn Progress,
    stage: &'a str,
    done: u64,
    total: u64,
}

impl Tick<'_> {
    fn tick(&mut self) {
        self.done = (self.done + 1).min(self.total);
        self.progress.update(self.stage, self.done, self.total);
    }
}

/// Fits `opts.params()` on `flights` (module docs), starting from `fv`'s values.
pub fn identify(
    fv: &FlightVehicle,
    template: &M100Model,
    flights: &[&TrainingFlight],
    opts: &CalibrateOptions,
    progress: &dyn Progress,
    stage: &str,
) -> Result<Fit, M100Error> {
    let ranges = SearchRanges::of(fv);
    // The drag per unit mass from the attitude (module docs); without it the file's
    // drag area stays and is not reported as identified.
    let rows: Vec<Option<FlightRows>> = flights.par_iter().map(|f| f.drag_rows(template)).collect();
    let present: Vec<FlightRows> = rows.iter().flatten().cloned().collect();
    let drag = crate::drag_tilt::fit(&present);
    // Each flight's own slope at the wind the fit found for it.
    let mut winds = drag.iter().flat_map(|d| d.winds_en_mps.iter());
    let drag_per_flight = flights
        .iter()
        .zip(&rows)
        .map(|(f, r)| {
            let k = r.as_ref().and_then(|r| {
                let w = winds.next().copied().unwrap_or([0.0; 2]);
                r.sums(w).k()
            });
            (f.name.clone(), k)
        })
        .collect();
    let params: Vec<Param> = opts
        .params()
        .into_iter()
        .filter(|&p| p != Param::CdAreaM2 || drag.is_some())
        .collect();
    let drag_area = |v: &VehicleValues| -> Option<f64> {
        let [a, b] = ranges.cd_area_m2;
        drag.as_ref()
            .map(|d| (d.k_m2_per_kg * (v.mass_kg + template.payload_kg)).clamp(a, b))
    };
    let searched: Vec<Param> = params
        .iter()
        .copied()
        .filter(|p| p.objective() != Objective::Attitude)
        .collect();
    let per_search = opts.golden_iterations as u64 + 2;
    let mut tick = Tick {
        progress,
        stage,
        done: 0,
        total: 3 + opts.rounds as u64 * searched.len() as u64 * per_search + searched.len() as u64,
    };
    let initial = VehicleValues::of(fv);
    let cost_initial = cost(&initial, fv, template, flights)?;
    tick.tick();
    let mut v = initial;
    let mut evaluations = 1;
    for _ in 0..opts.rounds {
        for &p in &params {
            if p.objective() == Objective::Attitude {
                // Closed form, at the mass found so far.
                if let Some(x) = drag_area(&v) {
                    v = v.with(p, x);
                }
                continue;
            }
            let [a, b] = ranges.get(p);
            let searched = golden_section(a, b, opts.golden_iterations, |x| {
                evaluations += 1;
                tick.tick();
                let c = cost(&v.with(p, x), fv, template, flights)?;
                let value = match p.objective() {
                    Objective::Charge => c.charge,
                    // (An attitude parameter is set in closed form above, never searched.)
                    Objective::Voltage | Objective::Attitude => c.voltage,
                };
                Ok::<_, M100Error>(Some((value, ())))
            })?;
            if let Some((x, _, ())) = searched {
                v = v.with(p, x);
            }
        }
    }
    // The drag area at the final mass.
    if let Some(x) = drag_area(&v) {
        v = v.with(Param::CdAreaM2, x);
    }
    let cost_fitted = cost(&v, fv, template, flights)?;
    tick.tick();
    // Jacobians of the residuals by one-sided differences (inward at the upper bound).
    let mut jac: Vec<(Param, Vec<f64>)> = Vec::new();
    for &p in searched.iter().chain([opts.probe()].iter()) {
        let [_, b] = ranges.get(p);
        let step = ranges.step(p);
        let h = if v.get(p) + step > b { -step } else { step };
        let c = cost(&v.with(p, v.get(p) + h), fv, template, flights)?;
        evaluations += 1;
        tick.tick();
        let (r1, r0) = match p.objective() {
            Objective::Charge => (&c.charge_residuals, &cost_fitted.charge_residuals),
            Objective::Voltage | Objective::Attitude => {
                (&c.voltage_residuals, &cost_fitted.voltage_residuals)
            }
        };
        jac.push((p, r1.iter().zip(r0).map(|(a, b)| (a - b) / h).collect()));
    }
    let (probe, fitted_jac) = jac.split_last().expect("the probe's column");
    let (mut unc, _) = uncertainty(&v, &ranges, fitted_jac, &cost_fitted);
    if let Some(d) = &drag {
        // C_dA = k·m: the jackknife error of k at the fitted mass.
        let x = v.cd_area_m2;
        let [a, b] = ranges.cd_area_m2;
        let at = params
            .iter()
            .position(|&p| p == Param::CdAreaM2)
            .unwrap_or(unc.len());
        unc.insert(
            at.min(unc.len()),
            Uncertainty {
                param: Param::CdAreaM2,
                key: Param::CdAreaM2.key(),
                value: x,
                std_error: Some(d.std_error_m2_per_kg * (v.mass_kg + template.payload_kg)),
                at_bound: x - a < 1e-3 * (b - a) || b - x < 1e-3 * (b - a),
            },
        );
    }
    let mut with_probe: Vec<(Param, Vec<f64>)> = fitted_jac
        .iter()
        .filter(|(p, _)| p.objective() == Objective::Charge)
        .cloned()
        .collect();
    with_probe.push(probe.clone());
    let (_, correlation) = uncertainty(&v, &ranges, &with_probe, &cost_fitted);
    Ok(Fit {
        flights: flights.iter().map(|f| f.name.clone()).collect(),
        params,
        ranges,
        initial,
        fitted: v,
        cost_initial,
        cost_fitted,
        uncertainty: unc,
        correlation_params: with_probe.iter().map(|(p, _)| *p).collect(),
        correlation,
        drag,
        drag_per_flight,
        evaluations: evaluations + 1,
    })
}

/// Standard errors of each objective's parameters, from their joint linearised covariance
/// σ²(JᵀJ)⁻¹ (σ² = Σr²/(n − p) of that objective's residuals), and the correlation of the
/// charge parameters (module docs).
fn uncertainty(
    v: &VehicleValues,
    ranges: &SearchRanges,
    jac: &[(Param, Vec<f64>)],
    fitted: &Cost,
) -> (Vec<Uncertainty>, Vec<Vec<Option<f64>>>) {
    let group = |o: Objective| -> Vec<&(Param, Vec<f64>)> {
        jac.iter().filter(|(p, _)| p.objective() == o).collect()
    };
    let (charge, voltage) = (group(Objective::Charge), group(Objective::Voltage));
    let cov_charge = covariance(&charge, fitted.charge);
    let cov_voltage = covariance(&voltage, fitted.voltage);
    let mut out = Vec::new();
    for (p, _) in jac {
        let (members, cov) = match p.objective() {
            Objective::Charge => (&charge, &cov_charge),
            Objective::Voltage => (&voltage, &cov_voltage),
            // Not fitted by a line search: reported by [`identify`] itself.
            Objective::Attitude => continue,
        };
        let i = members.iter().position(|(q, _)| q == p);
        let se = i.zip(cov.as_ref()).map(|(i, c)| c[i][i].max(0.0).sqrt());
        let [a, b] = ranges.get(*p);
        let x = v.get(*p);
        out.push(Uncertainty {
            param: *p,
            key: p.key(),
            value: x,
            std_error: se,
            at_bound: x - a < 1e-3 * (b - a) || b - x < 1e-3 * (b - a),
        });
    }
    let corr = (0..charge.len())
        .map(|i| {
            (0..charge.len())
                .map(|j| {
                    let c = cov_charge.as_ref()?;
                    let d = (c[i][i] * c[j][j]).sqrt();
                    (d > 0.0).then(|| c[i][j] / d)
                })
                .collect()
        })
        .collect();
    (out, corr)
}

/// σ²(JᵀJ)⁻¹ of the Jacobian columns `cols` (one per parameter, one row per flight),
/// [`sortie_dynamics::linalg::lstsq_covariance`].
fn covariance(cols: &[&(Param, Vec<f64>)], residual_ss: f64) -> Option<Vec<Vec<f64>>> {
    let cols: Vec<&[f64]> = cols.iter().map(|c| c.1.as_slice()).collect();
    sortie_dynamics::linalg::lstsq_covariance(&cols, residual_ss)
}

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
