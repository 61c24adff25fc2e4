//! Identification of the Matrice 100 parameters no datasheet gives (issue #5, item 6),
//! on a **fixed training split** and evaluated on the held-out rest.
//!
//! # The split ([`is_training`])
//! Training flights: the cruise flights whose number is ≡ 0 (mod 3) (65 of the 195
//! cruise flights of the data set: 3, 6, 9, …). Held out: every other flight. The rule
//! depends on nothing but the flight number, so it is the same in every run and for
//! every subset of files.
//!
//! # What is fitted ([`M100Params`])
//! - the **all-up mass without payload** `mass_kg` (the CMU sensor kit is not published;
//!   the payload stays at [`super::DEFAULT_PAYLOAD_KG`] on top),
//! - the **body drag area** `airframe.drag.cd_area_m2`,
//! - the **pack's series resistance** `battery.r0_ohm` (per cell, the file's level).
//!
//! # How ([`fit`])
//! Coordinate descent with golden-section line searches ([`GOLDEN_ITERATIONS`] each,
//! [`ROUNDS`] rounds) on the replay of the training flights:
//! mass and drag area minimize Σ (replay charge error)², R₀ minimizes
//! Σ (voltage RMSE / mean voltage)². A training flight whose replay fails counts 1 in
//! either sum. Only replays are used: the pre-flight prediction is never seen by the fit.

use rayon::prelude::*;
use serde::Serialize;

use super::{replay, M100Error, M100Model};
use sortie_dynamics::flatness::DragModel;
use sortie_logs::m100::M100Log;
use sortie_planner::vehicle::{FlightVehicle, Vehicle};

/// Golden-section iterations per line search (interval × 0.618 each).
pub const GOLDEN_ITERATIONS: usize = 14;
/// Rounds of the coordinate descent.
pub const ROUNDS: usize = 3;
/// Search interval of `mass_kg` [kg].
pub const MASS_RANGE_KG: [f64; 2] = [2.0, 4.5];
/// Search interval of `cd_area_m2` [m²].
pub const CD_AREA_RANGE_M2: [f64; 2] = [0.0, 0.5];
/// Search interval of `battery.r0_ohm` per cell [Ω].
pub const R0_CELL_RANGE_OHM: [f64; 2] = [0.0005, 0.03];

/// The fixed training split: flight numbers ≡ 0 (mod 3).
pub fn is_training(flight_number: u32) -> bool {
    flight_number % 3 == 0
}

/// The identified parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct M100Params {
    /// Mass without payload [kg] (vehicle `mass_kg`).
    pub mass_kg: f64,
    /// Quadratic body drag area [m²] (`airframe.drag.cd_area_m2`).
    pub cd_area_m2: f64,
    /// Series resistance per cell [Ω] (`battery.r0_ohm`, `values = "cell"`).
    pub r0_cell_ohm: f64,
}

impl M100Params {
    /// The values of `fv`'s file.
    pub fn of(fv: &FlightVehicle) -> Self {
        let cd = match fv.airframe.drag {
            DragModel::Quadratic { cd_area_m2 } => cd_area_m2,
            _ => 0.0,
        };
        Self {
            mass_kg: fv.vehicle.file.mass_kg,
            cd_area_m2: cd,
            r0_cell_ohm: fv.vehicle.file.battery.r0_ohm,
        }
    }

    /// `fv` with these values written into its file and the vehicle rebuilt (validated,
    /// rotor recalibrated).
    pub fn apply(&self, fv: &FlightVehicle) -> Result<FlightVehicle, M100Error> {
        let mut file = fv.vehicle.file.clone();
        file.mass_kg = self.mass_kg;
        file.battery.r0_ohm = self.r0_cell_ohm;
        if let Some(a) = file.airframe.as_mut() {
            a.drag = DragModel::Quadratic {
                cd_area_m2: self.cd_area_m2,
            };
        }
        let v = Vehicle::from_file(file, &fv.vehicle.path)?;
        Ok(FlightVehicle::from_vehicle(v)?)
    }
}

/// Replay figures of the training set under one parameter set.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TrainingCost {
    /// Σ (charge error)² (failed replays count 1).
    pub charge: f64,
    /// Σ (voltage RMSE / mean voltage)² (failed replays count 1).
    pub voltage: f64,
    /// Replays that failed.
    pub failed: usize,
}

/// The cost of `params` on `logs` (replay with `template`'s settings: payload, wind, Δt).
pub fn cost(
    params: &M100Params,
    fv: &FlightVehicle,
    template: &M100Model,
    logs: &[M100Log],
) -> Result<TrainingCost, M100Error> {
    let model = model_with(params, fv, template)?.1;
    let per: Vec<Option<(f64, f64)>> = logs
        .par_iter()
        .map(|log| {
            replay(log, &model).ok().map(|r| {
                (
                    r.metrics.charge_error_rel.powi(2),
                    r.metrics.voltage_rmse_rel.powi(2),
                )
            })
        })
        .collect();
    let mut c = TrainingCost {
        charge: 0.0,
        voltage: 0.0,
        failed: 0,
    };
    for p in per {
        match p {
            Some((q, v)) => {
                c.charge += q;
                c.voltage += v;
            }
            None => {
                c.charge += 1.0;
                c.voltage += 1.0;
                c.failed += 1;
            }
        }
    }
    Ok(c)
}

/// The flight vehicle and replay model of `params`, with `template`'s replay settings.
pub fn model_with(
    params: &M100Params,
    fv: &FlightVehicle,
    template: &M100Model,
) -> Result<(FlightVehicle, M100Model), M100Error> {
    let fv = params.apply(fv)?;
    let mut m = M100Model::from_flight_vehicle(&fv)?;
    m.payload_kg = template.payload_kg;
    m.wind = template.wind;
    m.dt_s = template.dt_s;
    m.max_gap_s = template.max_gap_s;
    m.motors_on_a = template.motors_on_a;
    Ok((fv, m))
}

/// Golden-section minimum of `f` on [a, b] after `iters` iterations (the best point
/// evaluated).
fn golden(
    mut a: f64,
    mut b: f64,
    iters: usize,
    mut f: impl FnMut(f64) -> Result<f64, M100Error>,
) -> Result<f64, M100Error> {
    let g = 0.5 * (5f64.sqrt() - 1.0);
    let mut x1 = b - g * (b - a);
    let mut x2 = a + g * (b - a);
    let (mut f1, mut f2) = (f(x1)?, f(x2)?);
    for _ in 0..iters {
        if f1 <= f2 {
            b = x2;
            x2 = x1;
            f2 = f1;
            x1 = b - g * (b - a);
            f1 = f(x1)?;
        } else {
            a = x1;
            x1 = x2;
            f1 = f2;
            x2 = a + g * (b - a);
            f2 = f(x2)?;
        }
    }
    Ok(if f1 <= f2 { x1 } else { x2 })
}

/// The result of [`fit`].
#[derive(Debug, Clone, Serialize)]
pub struct FitReport {
    /// The split rule, in words.
    pub split: &'static str,
    /// The training flights' numbers.
    pub training_flights: Vec<u32>,
    /// The starting (datasheet) values.
    pub initial: M100Params,
    /// The fitted values.
    pub fitted: M100Params,
    /// Training cost before.
    pub cost_initial: TrainingCost,
    /// Training cost after.
    pub cost_fitted: TrainingCost,
    /// Replays run.
    pub evaluations: usize,
}

/// Fits [`M100Params`] on the training `logs` (module docs), starting from `fv`'s values.
pub fn fit(
    fv: &FlightVehicle,
    template: &M100Model,
    logs: &[M100Log],
    training_flights: Vec<u32>,
) -> Result<FitReport, M100Error> {
    let initial = M100Params::of(fv);
    let cost_initial = cost(&initial, fv, template, logs)?;
    let mut p = initial;
    let mut evaluations = 1;
    for _ in 0..ROUNDS {
        p.mass_kg = golden(MASS_RANGE_KG[0], MASS_RANGE_KG[1], GOLDEN_ITERATIONS, |x| {
            evaluations += 1;
            Ok(cost(&M100Params { mass_kg: x, ..p }, fv, template, logs)?.charge)
        })?;
        p.cd_area_m2 = golden(
            CD_AREA_RANGE_M2[0],
            CD_AREA_RANGE_M2[1],
            GOLDEN_ITERATIONS,
            |x| {
                evaluations += 1;
                Ok(cost(&M100Params { cd_area_m2: x, ..p }, fv, template, logs)?.charge)
            },
        )?;
        p.r0_cell_ohm = golden(
            R0_CELL_RANGE_OHM[0],
            R0_CELL_RANGE_OHM[1],
            GOLDEN_ITERATIONS,
            |x| {
                evaluations += 1;
                Ok(cost(
                    &M100Params {
                        r0_cell_ohm: x,
                        ..p
                    },
                    fv,
                    template,
                    logs,
                )?
                .voltage)
            },
        )?;
    }
    let cost_fitted = cost(&p, fv, template, logs)?;
    Ok(FitReport {
        split: "training = cruise flights whose number is ≡ 0 (mod 3); held out = the rest",
        training_flights,
        initial,
        fitted: p,
        cost_initial,
        cost_fitted,
        evaluations: evaluations + 1,
    })
}
