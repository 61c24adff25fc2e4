//! The training flights of a calibration, by format (module docs of [`super`],
//! "Formats"): what the identification and the held-out estimate read off each — its
//! replay, its pre-flight prediction, its rest segments and its rows for the drag.

use std::path::{Path, PathBuf};

use crate::drag_tilt::{flight_rows_at, FlightRows};
use crate::log_replay::{kinematic_spans, replay_flight_log, route_rows, LogReplay};
use crate::m100_replay::preflight::{preflight, preflight_rows};
use crate::m100_replay::{replay, M100Error, M100Model, WindSource};
use crate::rest::RestColumns;
use sortie_logs::flight_log::{BatterySeries, FlightLog};
use sortie_logs::m100::M100Log;
use sortie_planner::vehicle::FlightVehicle;

/// One training flight's log, by format.
#[derive(Debug, Clone)]
pub enum TrainingLog {
    /// A Matrice 100 delivery-data-set CSV log (replayed with its anemometer's wind).
    M100(Box<M100Log>),
    /// Any other log behind the neutral [`FlightLog`] (PX4 ULog, ArduPilot DataFlash):
    /// replayed by [`replay_flight_log`] against its battery `battery` (an instance of
    /// `log.batteries` with measured current), read from `source`, in the steady wind
    /// its attitude implies ([`crate::log_replay::attitude_wind`]).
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
pub(super) struct Charges {
    pub(super) pred_ah: f64,
    pub(super) meas_ah: f64,
}

/// What the identification and the held-out estimate read off one replay.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct ReplayOutcome {
    /// (predicted − measured) / measured charge.
    pub(super) charge_error_rel: f64,
    /// Voltage RMSE / mean measured voltage.
    pub(super) voltage_rmse_rel: f64,
    /// The charges compared.
    pub(super) charges: Charges,
}

impl TrainingFlight {
    /// The replay under `model`: its relative charge and voltage errors and its charges.
    pub(super) fn replay_outcome(&self, model: &M100Model) -> Result<ReplayOutcome, M100Error> {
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
    pub(super) fn preflight_charges(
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
    pub(super) fn rest_columns(&self) -> Option<RestColumns> {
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
    /// wind is estimated; [`flight_rows_at`]); `None` when the log has no airborne row with position,
    /// velocity and attitude.
    pub(super) fn drag_rows(&self, model: &M100Model) -> Option<FlightRows> {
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
        flight_rows_at(&spans, alt_m, air)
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
