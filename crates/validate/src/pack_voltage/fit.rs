//! Identification of the pack from logged voltages ([`fit_pack_voltage`]).

use rayon::prelude::*;

use super::*;
use sortie_dynamics::linalg::{inverse_symmetric, lstsq_covariance};
use sortie_planner::vehicle::FlightVehicle;

/// Which pack values a fit adjusts (the others keep the vehicle file's).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct FreeParameters {
    /// R_0.
    pub r0_ohm: bool,
    /// R_S.
    pub rs_ohm: bool,
    /// C_S.
    pub cs_f: bool,
    /// R_L.
    pub rl_ohm: bool,
    /// C_L.
    pub cl_f: bool,
    /// The capacity (with the OCV curve's shape, it sets how fast the OCV falls with
    /// the charge drawn).
    pub capacity_mah: bool,
}

impl FreeParameters {
    /// All six.
    pub const ALL: FreeParameters = FreeParameters {
        r0_ohm: true,
        rs_ohm: true,
        cs_f: true,
        rl_ohm: true,
        cl_f: true,
        capacity_mah: true,
    };

    /// Free flags in [`PackParams::KEYS`] order.
    pub fn mask(&self) -> [bool; 6] {
        [
            self.r0_ohm,
            self.rs_ohm,
            self.cs_f,
            self.rl_ohm,
            self.cl_f,
            self.capacity_mah,
        ]
    }
}

impl Default for FreeParameters {
    /// R_0, R_S, C_S and the capacity; R_L and C_L keep the vehicle file's. On segments
    /// of 25–36 s a 74 s branch cannot be told from the OCV's decline (with all six free,
    /// C_L runs to its bound and correlates at −0.8 to −0.96 with the capacity:
    /// docs/validation.md#neurobem-pack-voltage).
    fn default() -> Self {
        Self {
            rl_ohm: false,
            cl_f: false,
            ..Self::ALL
        }
    }
}

/// How far the measured voltage is smoothed, zero-phase, against the prediction: the
/// prediction is compared as such a measurement would show it
/// ([`VoltagePrediction::in_band`]). NeuroBEM's `vbat` holds almost nothing on time scales
/// below ≈ 50 ms (its RMS less its ±20 ms average is 0.1–1.2 mV per segment, the
/// prediction's 5–65 mV: the data set filters its channels, and the voltage's
/// cross-correlation with the power peaks at zero lag), so the prediction's fast content
/// — the current's, from the logged rotor speeds and their derivative — is no error of
/// the pack's and no pack could match it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MeasurementSmoothing {
    /// Identified with the pack: each half-width of [`SMOOTHING_GRID_ROWS`] is fitted and
    /// the one with the least training RMSE kept (the training rows decide, the held-out
    /// rows are not seen).
    Identified,
    /// A given half-width \[rows\] (0: the prediction as it is).
    Rows(usize),
}

/// The half-widths \[rows\] [`MeasurementSmoothing::Identified`] chooses from (at 400 Hz:
/// 0 to ±300 ms).
pub const SMOOTHING_GRID_ROWS: [usize; 9] = [0, 5, 10, 20, 30, 40, 60, 80, 120];

/// How [`fit_pack_voltage`] runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PackFitOptions {
    /// Training and held-out rows.
    pub split: Split,
    /// Which rotor speeds drive the current.
    pub current: CurrentSource,
    /// Which pack values are fitted.
    pub free: FreeParameters,
    /// How every log's initial state is found.
    pub initial: InitialStateRule,
    /// Most Levenberg–Marquardt iterations.
    pub max_iterations: usize,
    /// Air density of the rotor model [kg/m³].
    pub rho_kg_m3: f64,
    /// How far the measurement is smoothed against the prediction.
    pub measurement_smoothing: MeasurementSmoothing,
}

impl Default for PackFitOptions {
    /// First halves for training, measured speeds, [`FreeParameters::default`], the default initial
    /// rule, 200 iterations, ρ = 1.225 kg/m³ (as `sortie validate`), the measurement's
    /// smoothing identified.
    fn default() -> Self {
        Self {
            split: Split::FirstFraction {
                train_fraction: 0.5,
            },
            current: CurrentSource::MeasuredSpeeds,
            free: FreeParameters::default(),
            initial: InitialStateRule::default(),
            max_iterations: 200,
            rho_kg_m3: 1.225,
            measurement_smoothing: MeasurementSmoothing::Identified,
        }
    }
}

/// One pack value after a fit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FittedParameter {
    /// Vehicle-file key (`battery.<key>`).
    pub key: &'static str,
    /// The value (the vehicle file's when not fitted).
    pub value: f64,
    /// Its standard error (None when not fitted, at a bound, or not identifiable: a
    /// singular covariance), see [`PackFit::std_error_inflation`].
    pub std_error: Option<f64>,
    /// The vehicle file's value the fit started from.
    pub start: f64,
    /// Whether the fit stopped at the bound of `BOUND_FACTOR` × the start.
    pub at_bound: bool,
}

/// A value may move by at most this factor from the vehicle file's either way.
pub const BOUND_FACTOR: f64 = 1000.0;

/// Training and held-out errors of one log under the fitted pack, and under the
/// vehicle file's pack for comparison.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PackFitLog {
    /// The log's source path.
    pub source: PathBuf,
    /// Training rows.
    pub train_rows: Range<usize>,
    /// Held-out rows.
    pub heldout_rows: Range<usize>,
    /// The initial state under the fitted pack.
    pub initial: InitialState,
    /// Fitted pack, training rows (None if there are none).
    pub train: Option<VoltageMetrics>,
    /// Fitted pack, held-out rows (None if there are none).
    pub heldout: Option<VoltageMetrics>,
    /// The vehicle file's pack on the held-out rows (None if there are none), compared
    /// in the same band.
    pub vehicle_heldout: Option<VoltageMetrics>,
}

/// The result of [`fit_pack_voltage`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PackFit {
    /// The fitted pack values.
    pub pack: PackParams,
    /// R_S·C_S and R_L·C_L of the fitted pack \[s\].
    pub time_constants_s: [f64; 2],
    /// Every value in [`PackParams::KEYS`] order, with its uncertainty.
    pub parameters: Vec<FittedParameter>,
    /// Correlation matrix of the fitted values' estimates (free values only, in
    /// [`PackParams::KEYS`] order; None for a value at a bound or when the covariance
    /// is singular): near ±1 means two values trade off and only a combination of them
    /// is determined.
    pub correlation: Vec<Vec<Option<f64>>>,
    /// Levenberg–Marquardt iterations taken.
    pub iterations: usize,
    /// Whether the fit converged (relative cost decrease below 1e-10 or no further
    /// decrease) before `max_iterations`.
    pub converged: bool,
    /// Training rows over all logs.
    pub train_rows: usize,
    /// Voltage RMSE over all training rows \[V\].
    pub train_rmse_v: f64,
    /// The factor by which the standard errors are wider than independent residuals
    /// would give: √τ, τ the integrated autocorrelation time of the training residuals
    /// in rows (a 400 Hz filtered voltage is far from independent sample to sample).
    pub std_error_inflation: f64,
    /// Which rotor speeds drove the current.
    pub current: CurrentSource,
    /// The split.
    pub split: Split,
    /// The initial-state rule.
    pub initial: InitialStateRule,
    /// Every log's errors, the prediction compared as the smoothed measurement shows it.
    pub logs: Vec<PackFitLog>,
    /// The measurement's smoothing half-width the comparison used \[rows\]
    /// ([`MeasurementSmoothing`]).
    pub measurement_smoothing_rows: usize,
    /// Every half-width tried \[rows\] with its training RMSE \[V\] (one with
    /// [`MeasurementSmoothing::Rows`]).
    pub train_rmse_by_smoothing: Vec<(usize, f64)>,
}

/// Identifies the pack of `vehicle` from the measured voltage of `logs` (NeuroBEM logs
/// of this vehicle): the loads ([`PackLoad::from_log`], rotor-speed chain of
/// [`ValidationModel::from_vehicle`] at `options.rho_kg_m3`), then [`fit_pack_loads`].
pub fn fit_pack_voltage(
    logs: &[&NeuroBemLog],
    vehicle: &FlightVehicle,
    options: &PackFitOptions,
) -> Result<PackFit, PackVoltageError> {
    let model = ValidationModel::from_vehicle(vehicle, options.rho_kg_m3).map_err(|source| {
        PackVoltageError::Chain {
            file: vehicle.vehicle.path.clone(),
            source,
        }
    })?;
    let loads = logs
        .par_iter()
        .map(|log| PackLoad::from_log(log, &model, options.current))
        .collect::<Result<Vec<_>, _>>()?;
    fit_pack_loads(&loads, &vehicle.vehicle.powertrain, options)
}

/// Identifies the pack values of `pt` that `options.free` names from the measured
/// voltage of the training rows of `loads` (`options.split`; each log simulated from its
/// own first row, module docs "The initial state").
///
/// Levenberg–Marquardt on the voltage residual in the logarithms of the values (central
/// differences, step 1e-4), each value kept within `BOUND_FACTOR` of the vehicle
/// file's. The standard errors are those of the Gauss–Newton covariance
/// `σ²·τ·(JᵀJ)⁻¹` (σ² the training residual variance, τ the residuals' integrated
/// autocorrelation time in rows), mapped to the values (`value × σ_ln`).
///
/// What segments of a flight tell apart: R_0 from the voltage's instant response to
/// current steps; R_S, C_S from the recovery of the next seconds; the slower terms (R_L,
/// C_L, and the capacity through the OCV slope) only as far as the segment's length
/// separates a long time constant from a steady decline — their correlation says so.
pub fn fit_pack_loads(
    loads: &[PackLoad],
    pt: &Powertrain,
    options: &PackFitOptions,
) -> Result<PackFit, PackVoltageError> {
    let ranges = loads
        .iter()
        .enumerate()
        .map(|(i, l)| options.split.ranges(i, l.len()))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| PackVoltageError::Options {
            field: "split",
            reason: e.to_string(),
        })?;
    let widths: Vec<usize> = match options.measurement_smoothing {
        MeasurementSmoothing::Identified => SMOOTHING_GRID_ROWS.to_vec(),
        MeasurementSmoothing::Rows(h) => vec![h],
    };
    let mut tried = Vec::new();
    let mut best: Option<(Problem, Solution)> = None;
    for h in widths {
        let problem = Problem::new(loads, pt, options, &ranges, h)?;
        let solution = problem.solve()?;
        let rmse = (solution.cost / solution.residual.len() as f64).sqrt();
        tried.push((h, rmse));
        if best.as_ref().is_none_or(|(_, s)| solution.cost < s.cost) {
            best = Some((problem, solution));
        }
    }
    let (problem, solution) = best.expect("at least one half-width");
    let h = problem.smoothing;
    let pack = problem.params(&solution.theta);
    let fitted = pack.apply(pt)?;
    let logs = loads
        .par_iter()
        .zip(&ranges)
        .map(|(load, (train, heldout))| {
            let pred = predict_voltage(&fitted, load, &options.initial)?.in_band(h);
            let metric = |p: &VoltagePrediction, r: &Range<usize>| {
                (!r.is_empty()).then(|| p.metrics(r.clone())).transpose()
            };
            let vehicle_heldout = if heldout.is_empty() {
                None
            } else {
                metric(
                    &predict_voltage(pt, load, &options.initial)?.in_band(h),
                    heldout,
                )?
            };
            Ok(PackFitLog {
                source: load.source.clone(),
                train_rows: train.clone(),
                heldout_rows: heldout.clone(),
                initial: pred.initial,
                train: metric(&pred, train)?,
                heldout: metric(&pred, heldout)?,
                vehicle_heldout,
            })
        })
        .collect::<Result<Vec<_>, PackVoltageError>>()?;
    let n = solution.residual.len();
    Ok(PackFit {
        pack,
        time_constants_s: pack.time_constants_s(),
        parameters: problem.report(&solution),
        correlation: solution.correlation.clone(),
        iterations: solution.iterations,
        converged: solution.converged,
        train_rows: n,
        train_rmse_v: (solution.cost / n as f64).sqrt(),
        std_error_inflation: solution.tau.sqrt(),
        current: options.current,
        split: options.split.clone(),
        initial: options.initial,
        logs,
        measurement_smoothing_rows: h,
        train_rmse_by_smoothing: tried,
    })
}

/// The least-squares problem: the training rows of every log, the free values.
struct Problem<'a> {
    loads: &'a [PackLoad],
    pt: &'a Powertrain,
    options: &'a PackFitOptions,
    train: Vec<Range<usize>>,
    start: [f64; 6],
    /// Indices (into [`PackParams::KEYS`]) of the free values.
    free: Vec<usize>,
    /// The measurement's smoothing half-width \[rows\] the prediction is compared at.
    smoothing: usize,
}

/// Where Levenberg–Marquardt ended.
struct Solution {
    theta: Vec<f64>,
    residual: Vec<f64>,
    cost: f64,
    iterations: usize,
    converged: bool,
    tau: f64,
    std_ln: Vec<Option<f64>>,
    correlation: Vec<Vec<Option<f64>>>,
}

/// Central-difference step in the logarithm of a value.
const FD_STEP: f64 = 1e-4;

impl<'a> Problem<'a> {
    fn new(
        loads: &'a [PackLoad],
        pt: &'a Powertrain,
        options: &'a PackFitOptions,
        ranges: &[(Range<usize>, Range<usize>)],
        smoothing: usize,
    ) -> Result<Self, PackVoltageError> {
        let free: Vec<usize> = (0..6).filter(|&k| options.free.mask()[k]).collect();
        let train: Vec<Range<usize>> = ranges.iter().map(|r| r.0.clone()).collect();
        let rows: usize = train.iter().map(|r| r.len()).sum();
        if free.is_empty() {
            return Err(PackVoltageError::Options {
                field: "free",
                reason: "no pack value is free".into(),
            });
        }
        if rows <= 10 * free.len() {
            return Err(PackVoltageError::Fit(format!(
                "{rows} training rows for {} free values",
                free.len()
            )));
        }
        Ok(Self {
            loads,
            pt,
            options,
            train,
            start: PackParams::of(pt).to_array(),
            free,
            smoothing,
        })
    }

    /// The pack of the free values' logarithms `theta`.
    fn params(&self, theta: &[f64]) -> PackParams {
        let mut a = self.start;
        for (&k, &t) in self.free.iter().zip(theta) {
            a[k] = t.exp();
        }
        PackParams::from_array(a)
    }

    /// The bounds of `theta[j]`.
    fn bounds(&self, j: usize) -> (f64, f64) {
        let c = self.start[self.free[j]].ln();
        (c - BOUND_FACTOR.ln(), c + BOUND_FACTOR.ln())
    }

    /// Predicted − measured voltage over the training rows of every log, in log order.
    fn residual(&self, theta: &[f64]) -> Result<Vec<f64>, PackVoltageError> {
        let pt = self.params(theta).apply(self.pt)?;
        let parts = self
            .loads
            .par_iter()
            .zip(&self.train)
            .filter(|(_, r)| !r.is_empty())
            .map(|(load, rows)| {
                let p = predict_voltage(&pt, load, &self.options.initial)?.in_band(self.smoothing);
                Ok(rows
                    .clone()
                    .map(|j| p.v_pred_v[j] - p.v_meas_v[j])
                    .collect::<Vec<f64>>())
            })
            .collect::<Result<Vec<_>, PackVoltageError>>()?;
        Ok(parts.concat())
    }

    /// The Jacobian's columns at `theta` (central differences).
    fn jacobian(&self, theta: &[f64]) -> Result<Vec<Vec<f64>>, PackVoltageError> {
        (0..theta.len())
            .map(|j| {
                let mut up = theta.to_vec();
                let mut down = theta.to_vec();
                up[j] += FD_STEP;
                down[j] -= FD_STEP;
                let (ru, rd) = (self.residual(&up)?, self.residual(&down)?);
                Ok(ru
                    .iter()
                    .zip(&rd)
                    .map(|(a, b)| (a - b) / (2.0 * FD_STEP))
                    .collect())
            })
            .collect()
    }

    /// Levenberg–Marquardt from the vehicle file's values; then the covariance.
    fn solve(&self) -> Result<Solution, PackVoltageError> {
        let p = self.free.len();
        let mut theta: Vec<f64> = self.free.iter().map(|&k| self.start[k].ln()).collect();
        let mut r = self.residual(&theta)?;
        let mut cost = sum_sq(&r);
        let mut lambda = 1e-3;
        let (mut iterations, mut converged) = (0, false);
        while iterations < self.options.max_iterations && !converged {
            iterations += 1;
            let jac = self.jacobian(&theta)?;
            let (a, g) = normal_equations(&jac, &r);
            let mut accepted = false;
            while lambda < 1e10 {
                let mut damped = a.clone();
                for (i, row) in damped.iter_mut().enumerate() {
                    row[i] += lambda * a[i][i];
                }
                let Some(inv) = inverse_symmetric(&damped) else {
                    lambda *= 4.0;
                    continue;
                };
                let trial: Vec<f64> = (0..p)
                    .map(|i| {
                        let step: f64 = (0..p).map(|k| -inv[i][k] * g[k]).sum();
                        let (lo, hi) = self.bounds(i);
                        (theta[i] + step).clamp(lo, hi)
                    })
                    .collect();
                // A trial pack that collapses or empties on a log is a rejected step.
                let trial_cost = self.residual(&trial).map(|rt| (sum_sq(&rt), rt));
                match trial_cost {
                    Ok((c, rt)) if c < cost => {
                        converged = cost - c <= 1e-10 * cost;
                        theta = trial;
                        r = rt;
                        cost = c;
                        lambda = (lambda / 3.0).max(1e-12);
                        accepted = true;
                        break;
                    }
                    _ => lambda *= 4.0,
                }
            }
            if !accepted {
                converged = true; // no step decreases the cost: a minimum
            }
        }
        let tau = self.autocorrelation_time(&r);
        let (std_ln, correlation) = self.covariance(&theta, cost, tau)?;
        Ok(Solution {
            theta,
            residual: r,
            cost,
            iterations,
            converged,
            tau,
            std_ln,
            correlation,
        })
    }

    /// The standard errors of the free values' logarithms (None: at a bound, or not
    /// identifiable) and their correlation matrix (None where undefined), from the
    /// Gauss–Newton covariance `σ²·τ·(JᵀJ)⁻¹` over the p values not at a bound, σ² the
    /// training cost over n − p rows ([`lstsq_covariance`]).
    #[allow(clippy::type_complexity)]
    fn covariance(
        &self,
        theta: &[f64],
        cost: f64,
        tau: f64,
    ) -> Result<(Vec<Option<f64>>, Vec<Vec<Option<f64>>>), PackVoltageError> {
        let p = theta.len();
        let inside: Vec<usize> = (0..p)
            .filter(|&j| {
                let (lo, hi) = self.bounds(j);
                theta[j] > lo + 1e-9 && theta[j] < hi - 1e-9
            })
            .collect();
        let mut std_ln = vec![None; p];
        let mut correlation = vec![vec![None; p]; p];
        if inside.is_empty() {
            return Ok((std_ln, correlation));
        }
        let jac = self.jacobian(theta)?;
        let cols: Vec<&[f64]> = inside.iter().map(|&j| jac[j].as_slice()).collect();
        let Some(cov) = lstsq_covariance(&cols, cost) else {
            return Ok((std_ln, correlation));
        };
        for (i, &ji) in inside.iter().enumerate() {
            std_ln[ji] = Some((tau * cov[i][i]).sqrt());
            for (k, &jk) in inside.iter().enumerate() {
                correlation[ji][jk] = Some(cov[i][k] / (cov[i][i] * cov[k][k]).sqrt());
            }
        }
        Ok((std_ln, correlation))
    }

    /// The integrated autocorrelation time (rows) of the residual `r`, pooled over the
    /// logs by rows: `τ = 1 + 2 Σ_k ρ_k`, summed while ρ_k > 0 (the initial positive
    /// sequence), per log about its mean.
    fn autocorrelation_time(&self, r: &[f64]) -> f64 {
        let mut at = 0;
        let (mut weighted, mut rows) = (0.0, 0usize);
        for range in self.train.iter().filter(|t| !t.is_empty()) {
            let e = &r[at..at + range.len()];
            at += range.len();
            weighted += integrated_time(e) * e.len() as f64;
            rows += e.len();
        }
        (weighted / rows as f64).max(1.0)
    }

    /// Every value with its uncertainty, in [`PackParams::KEYS`] order.
    fn report(&self, s: &Solution) -> Vec<FittedParameter> {
        let fitted = self.params(&s.theta).to_array();
        (0..6)
            .map(|k| {
                let j = self.free.iter().position(|&f| f == k);
                let at_bound = j.is_some_and(|j| {
                    let (lo, hi) = self.bounds(j);
                    s.theta[j] <= lo + 1e-9 || s.theta[j] >= hi - 1e-9
                });
                FittedParameter {
                    key: PackParams::KEYS[k],
                    value: fitted[k],
                    std_error: j.and_then(|j| s.std_ln[j]).map(|se| fitted[k] * se),
                    start: self.start[k],
                    at_bound,
                }
            })
            .collect()
    }
}

fn sum_sq(r: &[f64]) -> f64 {
    r.iter().map(|x| x * x).sum()
}

/// JᵀJ and Jᵀr from the Jacobian's columns.
fn normal_equations(jac: &[Vec<f64>], r: &[f64]) -> (Vec<Vec<f64>>, Vec<f64>) {
    let a = jac
        .iter()
        .map(|ci| {
            jac.iter()
                .map(|cj| ci.iter().zip(cj).map(|(x, y)| x * y).sum())
                .collect()
        })
        .collect();
    let g = jac
        .iter()
        .map(|c| c.iter().zip(r).map(|(x, y)| x * y).sum())
        .collect();
    (a, g)
}

/// `1 + 2 Σ_k ρ_k` of the series `e` about its mean, over lags k = 1, 2, … while ρ_k > 0
/// and k < len/2.
pub(crate) fn integrated_time(e: &[f64]) -> f64 {
    let n = e.len();
    if n < 4 {
        return 1.0;
    }
    let mean = e.iter().sum::<f64>() / n as f64;
    let d: Vec<f64> = e.iter().map(|x| x - mean).collect();
    let c0 = sum_sq(&d);
    if c0 <= 0.0 {
        return 1.0;
    }
    let mut tau = 1.0;
    for k in 1..n / 2 {
        let rho = d[..n - k]
            .iter()
            .zip(&d[k..])
            .map(|(a, b)| a * b)
            .sum::<f64>()
            / c0;
        if rho <= 0.0 {
            break;
        }
        tau += 2.0 * rho;
    }
    tau
}
