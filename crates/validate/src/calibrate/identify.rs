//! The identification of one training set ([`identify`], module docs of [`super`],
//! "How"): the values it may change, their search ranges, the training cost, the
//! coordinate descent and the standard errors.

use rayon::prelude::*;
use serde::Serialize;

use super::flights::TrainingFlight;
use crate::drag_tilt::{DragFit, FlightRows};
use crate::m100_replay::{M100Error, M100Model, WindSource};
use sortie_dynamics::flatness::DragModel;
use sortie_dynamics::line_search::golden_section;
use sortie_energy::ocv::Level;
use sortie_planner::progress::Progress;
use sortie_planner::vehicle::{FlightVehicle, Vehicle};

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

    /// What a line search fits it to; `None` for the drag area, set in closed form from
    /// the attitude in flight ([`crate::drag_tilt`]).
    fn objective(self) -> Option<Objective> {
        match self {
            Param::R0CellOhm | Param::RsOhm | Param::CsF => Some(Objective::Voltage),
            Param::MassKg | Param::MotorI0A => Some(Objective::Charge),
            Param::CdAreaM2 => None,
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

    /// Whether `x` sits at an end of `p`'s range (within 0.1 % of its width).
    fn at_bound(&self, p: Param, x: f64) -> bool {
        let [a, b] = self.get(p);
        x - a < 1e-3 * (b - a) || b - x < 1e-3 * (b - a)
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
    pub(super) fn model(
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

impl Cost {
    /// The sum that `o` minimises.
    fn total(&self, o: Objective) -> f64 {
        match o {
            Objective::Charge => self.charge,
            Objective::Voltage => self.voltage,
        }
    }

    /// The per-flight residuals of `o`.
    fn residuals(&self, o: Objective) -> &[f64] {
        match o {
            Objective::Charge => &self.charge_residuals,
            Objective::Voltage => &self.voltage_residuals,
        }
    }
}

/// The cost of `values` on `flights` (replays in parallel, summed in flight order), each
/// flight replayed in its `winds` entry where it has one ([`WindSource::Steady`]).
fn cost(
    values: &VehicleValues,
    fv: &FlightVehicle,
    template: &M100Model,
    flights: &[&TrainingFlight],
    winds: &[Option<[f64; 2]>],
) -> Result<Cost, M100Error> {
    let model = values.model(fv, template)?.1;
    let per: Vec<Option<(f64, f64)>> = flights
        .par_iter()
        .zip(winds)
        .map(|(f, w)| {
            let steady;
            let m = match w {
                Some(w) => {
                    steady = M100Model {
                        wind: WindSource::Steady(*w),
                        ..model.clone()
                    };
                    &steady
                }
                None => &model,
            };
            f.replay_outcome(m)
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
    /// Each flight's steady wind (East, North) \[m/s\] read off its attitude with the drag
    /// ([`crate::drag_tilt::solve`]), which its replays fly in (`None`: the log's air
    /// data or no airborne rows; left out of the summary when no flight has one).
    #[serde(skip_serializing_if = "no_wind")]
    pub wind_per_flight: Vec<(String, Option<[f64; 2]>)>,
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
    // Each flight's wind as the fit found it — the replays fly in it, whatever the trial
    // values (`None`: air data, no airborne rows, or no fit) — and its own slope there.
    let mut found = drag.iter().flat_map(|d| d.winds_en_mps.iter());
    let (winds, own_k): (Vec<Option<[f64; 2]>>, Vec<Option<f64>>) = rows
        .iter()
        .map(|r| match r {
            Some(r) => {
                let w = found.next().copied().unwrap_or([0.0; 2]);
                (
                    (!r.air_relative() && drag.is_some()).then_some(w),
                    r.sums(w).k(),
                )
            }
            None => (None, None),
        })
        .unzip();
    let name = |i: usize| flights[i].name.clone();
    let drag_per_flight = own_k
        .iter()
        .enumerate()
        .map(|(i, k)| (name(i), *k))
        .collect();
    let wind_per_flight = winds
        .iter()
        .enumerate()
        .map(|(i, w)| (name(i), *w))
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
    // The line-searched values, with what each is fitted to.
    let searched: Vec<(Param, Objective)> = params
        .iter()
        .filter_map(|&p| Some((p, p.objective()?)))
        .collect();
    let per_search = opts.golden_iterations as u64 + 2;
    let mut tick = Tick {
        progress,
        stage,
        done: 0,
        total: 3 + opts.rounds as u64 * searched.len() as u64 * per_search + searched.len() as u64,
    };
    let initial = VehicleValues::of(fv);
    let cost = |v: &VehicleValues| cost(v, fv, template, flights, &winds);
    let cost_initial = cost(&initial)?;
    tick.tick();
    let mut v = initial;
    let mut evaluations = 1;
    for _ in 0..opts.rounds {
        for &(p, o) in &searched {
            let [a, b] = ranges.get(p);
            let found = golden_section(a, b, opts.golden_iterations, |x| {
                evaluations += 1;
                tick.tick();
                let c = cost(&v.with(p, x))?;
                Ok::<_, M100Error>(Some((c.total(o), ())))
            })?;
            if let Some((x, _, ())) = found {
                v = v.with(p, x);
            }
            // The drag area in closed form, at the mass found so far.
            if let Some(x) = drag_area(&v) {
                v = v.with(Param::CdAreaM2, x);
            }
        }
    }
    let cost_fitted = cost(&v)?;
    tick.tick();
    // Jacobians of the residuals by one-sided differences (inward at the upper bound).
    let mut jac: Vec<(Param, Vec<f64>)> = Vec::new();
    let probe = opts.probe();
    for &(p, o) in searched
        .iter()
        .chain(probe.objective().map(|o| (probe, o)).iter())
    {
        let [_, b] = ranges.get(p);
        let step = ranges.step(p);
        let h = if v.get(p) + step > b { -step } else { step };
        let c = cost(&v.with(p, v.get(p) + h))?;
        evaluations += 1;
        tick.tick();
        let (r1, r0) = (c.residuals(o), cost_fitted.residuals(o));
        jac.push((p, r1.iter().zip(r0).map(|(a, b)| (a - b) / h).collect()));
    }
    let (probe, fitted_jac) = jac.split_last().expect("the probe's column");
    let (mut unc, _) = uncertainty(&v, &ranges, fitted_jac, &cost_fitted);
    if let Some(d) = &drag {
        // C_dA = k·m: the jackknife error of k at the fitted mass.
        // In `params` order: after the line-searched values that come before it.
        let at = params.iter().take_while(|&&p| p != Param::CdAreaM2).count();
        unc.insert(
            at,
            Uncertainty {
                param: Param::CdAreaM2,
                key: Param::CdAreaM2.key(),
                value: v.cd_area_m2,
                std_error: Some(d.std_error_m2_per_kg * (v.mass_kg + template.payload_kg)),
                at_bound: ranges.at_bound(Param::CdAreaM2, v.cd_area_m2),
            },
        );
    }
    let mut with_probe: Vec<(Param, Vec<f64>)> = fitted_jac
        .iter()
        .filter(|(p, _)| p.objective() == Some(Objective::Charge))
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
        wind_per_flight,
        evaluations: evaluations + 1,
    })
}

/// Whether no flight of `winds` has a wind (a summary without the list).
fn no_wind(winds: &[(String, Option<[f64; 2]>)]) -> bool {
    winds.iter().all(|(_, w)| w.is_none())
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
        jac.iter()
            .filter(|(p, _)| p.objective() == Some(o))
            .collect()
    };
    let (charge, voltage) = (group(Objective::Charge), group(Objective::Voltage));
    let cov_charge = covariance(&charge, fitted.charge);
    let cov_voltage = covariance(&voltage, fitted.voltage);
    let mut out = Vec::new();
    for (p, _) in jac {
        let (members, cov) = match p.objective() {
            Some(Objective::Charge) => (&charge, &cov_charge),
            Some(Objective::Voltage) => (&voltage, &cov_voltage),
            // Not fitted by a line search: reported by [`identify`] itself.
            None => continue,
        };
        let i = members.iter().position(|(q, _)| q == p);
        let se = i.zip(cov.as_ref()).map(|(i, c)| c[i][i].max(0.0).sqrt());
        let x = v.get(*p);
        out.push(Uncertainty {
            param: *p,
            key: p.key(),
            value: x,
            std_error: se,
            at_bound: ranges.at_bound(*p, x),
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
