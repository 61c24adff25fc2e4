//! Flatness + mixer + rotor model against the NeuroBEM flights (docs/validation.md#neurobem-rotor-speeds, "Check
//! against real flights").
//!
//! # The chain, per log row
//! 1. Attitude R (body → world) from the logged quaternion, converted from the log's
//!    (x, y, z, w) order to (w, x, y, z) for [`rotation_from_quaternion`] (which
//!    renormalizes it: the logged |q| is off 1 by up to 5.5e-3).
//! 2. World velocity `v = R · vel_body`; world kinematic acceleration
//!    `a = R · acc_body − g e_z` (`acc_body` is the body-frame specific force including
//!    gravity, ≈ (0, 0, +9.8) m/s² in hover). [`frame_check`] verifies both conventions
//!    against the logged positions.
//! 3. [`wrench_from_measured`] with the logged body rates and angular acceleration →
//!    required collective thrust T_req and body torque τ. With [`DragModel::None`],
//!    `T_req = m · acc_body_z` exactly.
//! 4. Mixer ([`Mixer::allocate`]) → per-rotor thrusts T_i; a negative T_i (wrench not
//!    achievable) is clamped to 0 and counted in [`ValidationMetrics::clamped_samples`].
//! 5. Rotor model ([`RotorModel::evaluate`]) with the rotor's own air velocity
//!    `v_body + ω × r_i` (no wind is logged → wind 0): V_⊥ its z_b component (positive
//!    into the disk), V_∥ its in-plane magnitude → predicted rotor speed Ω_i.
//!
//! # Metrics (exact definitions)
//! Over N rows and the four rotors (4N samples), with measured speeds Ω̂_ij (`mot 1..4`)
//! and predicted Ω_ij:
//! - `rotor_speed_rmse_rad_s = √( Σ_ij (Ω_ij − Ω̂_ij)² / 4N )`;
//!   `rotor_speed_rmse_rel = rotor_speed_rmse_rad_s / mean_ij(Ω̂_ij)`.
//! - `thrust_rmse_rel`: the collective thrust the rotor model gives at the *measured*
//!   speeds, `T̂_j = Σ_i thrust_from_omega(Ω̂_ij)` (static `C_T ρ n² D⁴`), against the
//!   required collective thrust `T_req,j` of step 3 (= m·acc_z with no drag model):
//!   `thrust_rmse_n = √( Σ_j (T̂_j − T_req,j)² / N )`,
//!   `thrust_rmse_rel = thrust_rmse_n / mean_j(T_req,j)`.
//!
//! # Beyond the planner's rotor model
//! Two extensions, both off by default ([`InflowThrust::STATIC`], [`AeroMoment::NONE`]:
//! then the chain is exactly flatness → mixer → [`RotorModel::evaluate`]):
//! - [`InflowThrust`]: the thrust coefficient depends on the inflow through the disk
//!   (blade-element form); `evaluate` takes Ω from the static C_T only.
//! - [`AeroMoment`]: a body moment linear in the body velocity (rotor flapping / wake
//!   interaction), optionally with thrust × velocity, thrust and |v|·v terms
//!   ([`MomentTerms`]); the NeuroBEM rotor-speed differences show it clearly.
//!
//! # Fitting
//! [`fit`] identifies C_T0, the airspeed terms, the rotor positions |x|, |y|, the yaw
//! ratio c, the spin pattern and the aero moment by linear least squares on the
//! *training* rows of a [`Split`] only (collective thrust against the measured speeds;
//! each torque mode of the measured speeds against the rigid-body torque and the body
//! velocity), refines C_T0 on the rotor-speed error, and reports the errors on the
//! training and the held-out rows separately. [`geometry_evidence`] gives simpler
//! single-regressor evidence; [`frame_check`] checks the frame conventions.

use std::ops::Range;
use std::path::PathBuf;

use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::residual::{self, SpeedResidual};
use crate::data::neurobem::NeuroBemLog;
use crate::flatness::{
    rotation_from_quaternion, v3, wrench_from_measured, Airframe, DragModel, Environment,
    FlatnessError, Mat3, Vec3, GRAVITY_M_S2,
};
pub use crate::mixer::AeroMoment;
use crate::mixer::{
    Mixer, MixerError, RotorPlacement, SpinDirection, NEUROBEM_ORDER, NEUROBEM_SPIN,
};
pub use crate::rotor::InflowThrust;
use crate::rotor::{RotorError, RotorModel};
use crate::vehicle::FlightVehicle;

/// Errors of the validation.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ValidationError {
    /// The flatness map refused a row.
    #[error("row {row}: {source}")]
    Flatness {
        /// 0-based data row.
        row: usize,
        /// The cause.
        source: FlatnessError,
    },
    /// The rotor model refused a row.
    #[error("row {row}: {source}")]
    Rotor {
        /// 0-based data row.
        row: usize,
        /// The cause.
        source: RotorError,
    },
    /// A mixer could not be built.
    #[error("mixer: {0}")]
    Mixer(#[from] MixerError),
    /// The requested rows are empty or outside the log.
    #[error("row range {start}..{end} is empty or outside the log of {len} rows")]
    EmptyRange {
        /// Start of the range.
        start: usize,
        /// End of the range.
        end: usize,
        /// Rows in the log.
        len: usize,
    },
    /// The split leaves no training or no held-out rows, or names a missing log.
    #[error("invalid split: {0}")]
    InvalidSplit(String),
    /// The vehicle's mixer could not be built.
    #[error("vehicle: {0}")]
    Vehicle(String),
    /// A model or fit parameter is not finite / positive.
    #[error("invalid parameter `{name}` = {value}")]
    InvalidParameter {
        /// Parameter name.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// A metric came out non-finite (degenerate data, e.g. all measured speeds zero).
    #[error("metric `{0}` is not finite (degenerate data)")]
    Degenerate(&'static str),
}

/// Everything the chain needs: airframe (mass, inertia, drag), mixer (geometry, spins,
/// torque ratio), rotor model (C_T, diameter) and environment (density, wind).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ValidationModel {
    /// Rigid body and drag.
    pub airframe: Airframe,
    /// Control allocation.
    pub mixer: Mixer,
    /// Per-rotor model.
    pub rotor: RotorModel,
    /// Air density and wind (the logs carry no wind: use zero).
    pub env: Environment,
    /// Airspeed correction of the rotor's thrust–speed relation
    /// ([`InflowThrust::STATIC`]: none, the rotor model's static C_T alone).
    pub inflow: InflowThrust,
    /// Aerodynamic moment on the airframe ([`AeroMoment::NONE`]: none).
    pub aero_moment: AeroMoment,
}

/// Slope ∂C_T/∂J of an APC table's axial-flight data: least squares of C_T against J over
/// the rows with 0 ≤ J ≤ `j_max` of the blocks with rpm in `rpm_range`. The APC tables
/// are axial only, so they give no k_μ. None if fewer than 3 rows qualify.
pub fn apc_ct_per_j(
    table: &crate::data::apc::PropTable,
    rpm_range: [f64; 2],
    j_max: f64,
) -> Option<f64> {
    let pts: Vec<(f64, f64)> = table
        .blocks
        .iter()
        .filter(|b| b.rpm >= rpm_range[0] && b.rpm <= rpm_range[1])
        .flat_map(|b| b.rows.iter())
        .filter(|r| r.j >= 0.0 && r.j <= j_max && r.ct.is_finite())
        .map(|r| (r.j, r.ct))
        .collect();
    if pts.len() < 3 {
        return None;
    }
    let (x, y): (Vec<f64>, Vec<f64>) = pts.into_iter().unzip();
    line_fit(&x, &y).map(|l| l.slope)
}

impl ValidationModel {
    /// The NeuroBEM airframe ([`Airframe::neurobem`]) with a rectangular quad mixer in
    /// NeuroBEM's rotor order ([`NEUROBEM_ORDER`]: rotor i at (±x, ±y)) with
    /// `rotor_xy_m` = (|x|, |y|) (m) — (l/√2, l/√2) for a quad-X of arm length l — spins
    /// `spins`, torque-to-thrust ratio c (m), rotor model `rotor`, no wind, density
    /// `rho_kg_m3`.
    pub fn neurobem(
        rotor: RotorModel,
        rotor_xy_m: [f64; 2],
        spins: [SpinDirection; 4],
        torque_to_thrust_m: f64,
        drag: DragModel,
        rho_kg_m3: f64,
    ) -> Result<Self, ValidationError> {
        if !(rho_kg_m3.is_finite() && rho_kg_m3 > 0.0) {
            return Err(ValidationError::InvalidParameter {
                name: "rho_kg_m3",
                value: rho_kg_m3,
            });
        }
        check_xy(rotor_xy_m)?;
        let rotors = std::array::from_fn(|i| {
            let corner = NEUROBEM_ORDER[i].position_m(1.0);
            RotorPlacement {
                position_m: [
                    corner[0].signum() * rotor_xy_m[0],
                    corner[1].signum() * rotor_xy_m[1],
                ],
                spin: spins[i],
            }
        });
        Ok(Self {
            airframe: Airframe::neurobem(drag),
            mixer: Mixer::new(rotors, torque_to_thrust_m)?,
            rotor,
            env: Environment {
                wind_m_s: [0.0; 3],
                rho_kg_m3,
            },
            inflow: InflowThrust::STATIC,
            aero_moment: AeroMoment::NONE,
        })
    }

    /// The chain of a vehicle file as is: its airframe (mass, inertia, drag), its mixer
    /// ([`FlightVehicle::mixer`]: rectangular hubs, spins, yaw ratio — default the rotor's
    /// hover Q/T at `rho_kg_m3`), its aerodynamic moment, and its rotor model with its
    /// airspeed terms ([`RotorModel::inflow`]); no wind. The vehicle's rotor order must
    /// be the log's ([`NEUROBEM_ORDER`]); the caller checks that.
    pub fn from_vehicle(vehicle: &FlightVehicle, rho_kg_m3: f64) -> Result<Self, ValidationError> {
        if !(rho_kg_m3.is_finite() && rho_kg_m3 > 0.0) {
            return Err(ValidationError::InvalidParameter {
                name: "rho_kg_m3",
                value: rho_kg_m3,
            });
        }
        let hover_n = vehicle.airframe.mass_kg * GRAVITY_M_S2 / 4.0;
        let mixer = vehicle
            .mixer(hover_n, rho_kg_m3)
            .map_err(ValidationError::Vehicle)?
            .with_aero_moment(AeroMoment::NONE);
        Ok(Self {
            airframe: vehicle.airframe,
            mixer,
            rotor: vehicle.rotor,
            env: Environment {
                wind_m_s: [0.0; 3],
                rho_kg_m3,
            },
            inflow: vehicle.rotor.inflow,
            aero_moment: vehicle.aero_moment,
        })
    }

    /// The rotor model with this model's airspeed terms: [`Self::rotor`] with its
    /// [`RotorModel::inflow`] replaced by [`Self::inflow`]. All the rotor physics of the
    /// chain is [`RotorModel`]'s.
    pub fn effective_rotor(&self) -> RotorModel {
        RotorModel {
            inflow: self.inflow,
            ..self.rotor
        }
    }

    /// Inflow change V_in (m/s) of [`InflowThrust`] for a rotor producing `thrust_n`.
    fn inflow_change_mps(&self, thrust_n: f64, v_perp_mps: f64, v_par_mps: f64) -> f64 {
        self.effective_rotor().inflow_change_mps(
            thrust_n,
            v_perp_mps,
            v_par_mps,
            self.env.rho_kg_m3,
        )
    }

    /// Thrust (N) of one rotor at speed `omega_rad_s` with airspeed components
    /// `v_perp_mps` (into the disk) and `v_par_mps` (in plane):
    /// [`RotorModel::thrust_at_omega_n`] of [`Self::effective_rotor`]; never negative.
    pub fn rotor_thrust_n(&self, omega_rad_s: f64, v_perp_mps: f64, v_par_mps: f64) -> f64 {
        self.effective_rotor().thrust_at_omega_n(
            omega_rad_s,
            v_perp_mps,
            v_par_mps,
            self.env.rho_kg_m3,
        )
    }

    /// Rotor speed (rad/s) giving thrust `thrust_n` (N, ≥ 0) at the given airspeed:
    /// [`RotorModel::evaluate`]'s Ω of [`Self::effective_rotor`] (the inverse of
    /// [`Self::rotor_thrust_n`]).
    pub fn rotor_omega_rad_s(
        &self,
        thrust_n: f64,
        v_perp_mps: f64,
        v_par_mps: f64,
    ) -> Result<f64, RotorError> {
        Ok(self
            .effective_rotor()
            .evaluate(thrust_n, v_perp_mps, v_par_mps, self.env.rho_kg_m3)?
            .omega_rad_s)
    }

    /// (|x|, |y|) of rotor 1 (m): half the longitudinal and lateral rotor spacing.
    pub fn rotor_xy_m(&self) -> [f64; 2] {
        self.mixer.rotors()[0].position_m.map(f64::abs)
    }

    /// Distance of rotor 1 from the centre (m) (the arm length of a quad-X).
    pub fn arm_length_m(&self) -> f64 {
        let [x, y] = self.rotor_xy_m();
        x.hypot(y)
    }

    /// Spin directions of the four rotors.
    pub fn spins(&self) -> [SpinDirection; 4] {
        self.mixer.rotors().map(|r| r.spin)
    }

    /// This model with the rotors moved to (±x, ±y) = `rotor_xy_m` (keeping each
    /// rotor's quadrant), spins `spins` and torque ratio `torque_to_thrust_m` (other
    /// fields unchanged).
    pub fn with_geometry(
        &self,
        rotor_xy_m: [f64; 2],
        spins: [SpinDirection; 4],
        torque_to_thrust_m: f64,
    ) -> Result<Self, ValidationError> {
        check_xy(rotor_xy_m)?;
        let old = self.mixer.rotors();
        let rotors = std::array::from_fn(|i| RotorPlacement {
            position_m: [
                old[i].position_m[0].signum() * rotor_xy_m[0],
                old[i].position_m[1].signum() * rotor_xy_m[1],
            ],
            spin: spins[i],
        });
        Ok(Self {
            mixer: Mixer::new(rotors, torque_to_thrust_m)?,
            ..*self
        })
    }
}

fn check_xy(rotor_xy_m: [f64; 2]) -> Result<(), ValidationError> {
    for (name, v) in [("rotor_x_m", rotor_xy_m[0]), ("rotor_y_m", rotor_xy_m[1])] {
        if !(v.is_finite() && v > 0.0) {
            return Err(ValidationError::InvalidParameter { name, value: v });
        }
    }
    Ok(())
}

/// Summary errors of one validation run (no time series), serializable for
/// `summary.json`. See the module docs for the exact definitions.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ValidationMetrics {
    /// Rows evaluated.
    pub rows: usize,
    /// RMSE of the predicted rotor speeds over all four rotors and rows (rad/s).
    pub rotor_speed_rmse_rad_s: f64,
    /// The same per rotor 1..4 (rad/s).
    pub rotor_speed_rmse_per_rotor_rad_s: [f64; 4],
    /// Mean (predicted − measured) rotor speed over all samples (rad/s).
    pub rotor_speed_bias_rad_s: f64,
    /// Mean measured rotor speed over all samples (rad/s).
    pub mean_measured_rad_s: f64,
    /// `rotor_speed_rmse_rad_s / mean_measured_rad_s` (–).
    pub rotor_speed_rmse_rel: f64,
    /// RMSE of the collective thrust at the measured speeds against the required thrust (N).
    pub thrust_rmse_n: f64,
    /// Mean required collective thrust (N) (= mean m·acc_z with no drag model).
    pub mean_thrust_required_n: f64,
    /// `thrust_rmse_n / mean_thrust_required_n` (–).
    pub thrust_rmse_rel: f64,
    /// Rotor samples whose allocated thrust was negative and clamped to 0.
    pub clamped_samples: usize,
    /// With a learned speed residual: rows with an input outside its training rows'
    /// range ([`SpeedResidual::outside_training_range`]), where it extrapolates (0
    /// without one).
    #[serde(default)]
    pub residual_rows_outside_training_range: usize,
}

/// Result of [`validate_log`]: the metrics and the time series behind them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RotorValidation {
    /// The log's source path.
    pub source: PathBuf,
    /// The metrics.
    pub metrics: ValidationMetrics,
    /// Time of each evaluated row (s).
    pub t_s: Vec<f64>,
    /// Measured rotor speeds (rad/s), rotors 1..4.
    pub measured_rad_s: Vec<[f64; 4]>,
    /// Predicted rotor speeds (rad/s), rotors 1..4.
    pub predicted_rad_s: Vec<[f64; 4]>,
    /// Required collective thrust T_req (N).
    pub thrust_required_n: Vec<f64>,
    /// Collective thrust of the rotor model at the measured speeds (N).
    pub thrust_at_measured_n: Vec<f64>,
}

/// The required wrench of one log row and the rotors' body-frame air velocity inputs.
#[derive(Debug, Clone, Copy)]
struct RowInput {
    thrust_n: f64,
    torque_nm: Vec3,
    vel_body_m_s: Vec3,
    rates_rad_s: Vec3,
    /// The world up axis in the body frame (row 2 of R).
    up_body: Vec3,
}

fn row_rotation(log: &NeuroBemLog, i: usize) -> Mat3 {
    rotation_from_quaternion(log.quat_wxyz(i))
}

fn row_input(
    log: &NeuroBemLog,
    model: &ValidationModel,
    i: usize,
) -> Result<RowInput, ValidationError> {
    let r = row_rotation(log, i);
    let vel_body = log.vel_body[i];
    let vel = v3::mat_vec(&r, vel_body);
    let mut acc = v3::mat_vec(&r, log.acc_body[i]);
    acc[2] -= GRAVITY_M_S2;
    let w = wrench_from_measured(
        &model.airframe,
        &model.env,
        vel,
        acc,
        &r,
        log.ang_vel[i],
        log.ang_acc[i],
    )
    .map_err(|source| ValidationError::Flatness { row: i, source })?;
    // Air velocity in the body frame (wind is world-frame).
    let air_body = v3::mat_t_vec(&r, v3::sub(vel, model.env.wind_m_s));
    Ok(RowInput {
        thrust_n: w.thrust_n,
        torque_nm: v3::sub(
            w.torque_nm,
            model.aero_moment.moment_at_nm(w.thrust_n, air_body),
        ),
        vel_body_m_s: air_body,
        rates_rad_s: log.ang_vel[i],
        up_body: r[2],
    })
}

/// The state of one log row as the chain sees it, before the mixer: the required
/// collective thrust and rigid-body torque (with `model`'s airframe, drag and aero
/// moment subtracted), the body-frame air velocity and the body rates. For exploring
/// regressors of the moment and thrust models (`examples/neurobem_regressors.rs`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RowState {
    /// Required collective thrust T (N).
    pub thrust_n: f64,
    /// Torque the rotors must produce (N·m), body frame.
    pub torque_nm: Vec3,
    /// Body-frame air velocity (m/s).
    pub vel_body_m_s: Vec3,
    /// Body rates (rad/s).
    pub rates_rad_s: Vec3,
    /// (V_⊥, V_∥) of each rotor's hub (m/s): `v + ω × r_i` along and across z_b.
    pub rotor_air_m_s: [[f64; 2]; 4],
}

/// [`RowState`] of row `i` of `log` under `model`.
pub fn row_state(
    log: &NeuroBemLog,
    model: &ValidationModel,
    i: usize,
) -> Result<RowState, ValidationError> {
    if i >= log.len() {
        return Err(ValidationError::EmptyRange {
            start: i,
            end: i + 1,
            len: log.len(),
        });
    }
    let input = row_input(log, model, i)?;
    Ok(RowState {
        thrust_n: input.thrust_n,
        torque_nm: input.torque_nm,
        vel_body_m_s: input.vel_body_m_s,
        rates_rad_s: input.rates_rad_s,
        rotor_air_m_s: rotor_airspeeds(model, &input),
    })
}

fn check_range(log: &NeuroBemLog, rows: &Range<usize>) -> Result<(), ValidationError> {
    if rows.start >= rows.end || rows.end > log.len() {
        return Err(ValidationError::EmptyRange {
            start: rows.start,
            end: rows.end,
            len: log.len(),
        });
    }
    Ok(())
}

/// Running sums of the metrics.
#[derive(Debug, Clone, Copy, Default)]
struct Sums {
    rows: usize,
    sq: [f64; 4],
    err: f64,
    meas: f64,
    thrust_sq: f64,
    thrust_req: f64,
    clamped: usize,
    outside: usize,
}

impl Sums {
    fn add(&mut self, o: &Sums) {
        self.rows += o.rows;
        for k in 0..4 {
            self.sq[k] += o.sq[k];
        }
        self.err += o.err;
        self.meas += o.meas;
        self.thrust_sq += o.thrust_sq;
        self.thrust_req += o.thrust_req;
        self.clamped += o.clamped;
        self.outside += o.outside;
    }

    fn metrics(&self) -> Result<ValidationMetrics, ValidationError> {
        let n = self.rows as f64;
        let samples = 4.0 * n;
        let per_rotor = self.sq.map(|s| (s / n).sqrt());
        let rmse = (self.sq.iter().sum::<f64>() / samples).sqrt();
        let mean_meas = self.meas / samples;
        let thrust_rmse = (self.thrust_sq / n).sqrt();
        let mean_thrust = self.thrust_req / n;
        let m = ValidationMetrics {
            rows: self.rows,
            rotor_speed_rmse_rad_s: rmse,
            rotor_speed_rmse_per_rotor_rad_s: per_rotor,
            rotor_speed_bias_rad_s: self.err / samples,
            mean_measured_rad_s: mean_meas,
            rotor_speed_rmse_rel: rmse / mean_meas,
            thrust_rmse_n: thrust_rmse,
            mean_thrust_required_n: mean_thrust,
            thrust_rmse_rel: thrust_rmse / mean_thrust,
            clamped_samples: self.clamped,
            residual_rows_outside_training_range: self.outside,
        };
        for (name, v) in [
            ("rotor_speed_rmse_rel", m.rotor_speed_rmse_rel),
            ("rotor_speed_bias_rad_s", m.rotor_speed_bias_rad_s),
            ("thrust_rmse_rel", m.thrust_rmse_rel),
        ] {
            if !v.is_finite() {
                return Err(ValidationError::Degenerate(name));
            }
        }
        if !(mean_meas > 0.0 && mean_thrust > 0.0) {
            return Err(ValidationError::Degenerate("mean_measured_rad_s"));
        }
        Ok(m)
    }
}

/// (V_⊥, V_∥) of each rotor: the body-frame air velocity at the hub, `v + ω × r_i`.
fn rotor_airspeeds(model: &ValidationModel, input: &RowInput) -> [[f64; 2]; 4] {
    let rotors = model.mixer.rotors();
    std::array::from_fn(|k| {
        let p = rotors[k].position_m;
        let v = v3::add(
            input.vel_body_m_s,
            v3::cross(input.rates_rad_s, [p[0], p[1], 0.0]),
        );
        [v[2], v[0].hypot(v[1])]
    })
}

/// Predicted rotor speeds for one row; returns (speeds, clamped count).
fn predict_row(
    model: &ValidationModel,
    input: &RowInput,
    air: &[[f64; 2]; 4],
    row: usize,
) -> Result<([f64; 4], usize), ValidationError> {
    let thrusts = model.mixer.allocate(input.thrust_n, input.torque_nm);
    let mut omega = [0.0; 4];
    let mut clamped = 0;
    for k in 0..4 {
        let t = if thrusts[k] < 0.0 {
            clamped += 1;
            0.0
        } else {
            thrusts[k]
        };
        omega[k] = model
            .rotor_omega_rad_s(t, air[k][0], air[k][1])
            .map_err(|source| ValidationError::Rotor { row, source })?;
    }
    Ok((omega, clamped))
}

/// The features of row `i` for a [`SpeedResidual`] ([`residual::INPUTS`]), from the row's
/// chain input, hub air velocities and the physical chain's predicted speeds.
fn residual_features(
    log: &NeuroBemLog,
    i: usize,
    input: &RowInput,
    air: &[[f64; 2]; 4],
    pred: &[f64; 4],
) -> [f64; residual::N_INPUTS] {
    let v = input.vel_body_m_s;
    let pm = residual::modes_of(pred);
    let mut x = [0.0; residual::N_INPUTS];
    let parts: [&[f64]; 13] = [
        &v,
        &[input.thrust_n],
        &input.torque_nm,
        &input.rates_rad_s,
        &log.ang_acc[i],
        &log.acc_body[i],
        &input.up_body,
        &[log.pos[i][2]],
        &air.map(|a| a[0]),
        &air.map(|a| a[1]),
        pred,
        &[
            (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt(),
            v[0] * v[1],
        ],
        &pm,
    ];
    let mut k = 0;
    for p in parts {
        x[k..k + p.len()].copy_from_slice(p);
        k += p.len();
    }
    debug_assert_eq!(k, residual::N_INPUTS);
    x
}

/// The [`SpeedResidual`] features of row `i` of `log` under `model`, with `pred` the
/// physical chain's predicted speeds of that row ([`validate_log`]): what `sortie
/// validate` feeds the residual, and what `examples/neurobem_export.rs` writes for
/// fitting it.
pub fn residual_inputs(
    log: &NeuroBemLog,
    model: &ValidationModel,
    i: usize,
    pred: &[f64; 4],
) -> Result<[f64; residual::N_INPUTS], ValidationError> {
    if i >= log.len() {
        return Err(ValidationError::EmptyRange {
            start: i,
            end: i + 1,
            len: log.len(),
        });
    }
    let input = row_input(log, model, i)?;
    let air = rotor_airspeeds(model, &input);
    Ok(residual_features(log, i, &input, &air, pred))
}

fn run(
    log: &NeuroBemLog,
    model: &ValidationModel,
    residual: Option<&SpeedResidual>,
    rows: Range<usize>,
    mut series: Option<&mut RotorValidation>,
) -> Result<Sums, ValidationError> {
    check_range(log, &rows)?;
    let mut s = Sums::default();
    for i in rows {
        let input = row_input(log, model, i)?;
        let air = rotor_airspeeds(model, &input);
        let (mut pred, clamped) = predict_row(model, &input, &air, i)?;
        if let Some(r) = residual {
            let x = residual_features(log, i, &input, &air, &pred);
            s.outside += usize::from(r.outside_training_range(&x).is_some());
            let c = r.correction_rad_s(&x);
            for k in 0..4 {
                pred[k] += c[k];
            }
        }
        let meas = log.mot_rad_s[i];
        let mut thrust_meas = 0.0;
        for k in 0..4 {
            let e = pred[k] - meas[k];
            s.sq[k] += e * e;
            s.err += e;
            s.meas += meas[k];
            thrust_meas += model.rotor_thrust_n(meas[k], air[k][0], air[k][1]);
        }
        let et = thrust_meas - input.thrust_n;
        s.thrust_sq += et * et;
        s.thrust_req += input.thrust_n;
        s.clamped += clamped;
        s.rows += 1;
        if let Some(out) = series.as_deref_mut() {
            out.t_s.push(log.t[i]);
            out.measured_rad_s.push(meas);
            out.predicted_rad_s.push(pred);
            out.thrust_required_n.push(input.thrust_n);
            out.thrust_at_measured_n.push(thrust_meas);
        }
    }
    Ok(s)
}

/// Runs the chain (module docs) on rows `rows` of `log` and compares with the measured
/// rotor speeds; returns the metrics and the time series.
pub fn validate_log_rows(
    log: &NeuroBemLog,
    model: &ValidationModel,
    rows: Range<usize>,
) -> Result<RotorValidation, ValidationError> {
    validate_log_rows_with(log, model, None, rows)
}

/// [`validate_log_rows`] with a learned rotor-speed residual added to the chain's
/// predicted speeds ([`SpeedResidual`]; `None`: the physical chain alone).
pub fn validate_log_rows_with(
    log: &NeuroBemLog,
    model: &ValidationModel,
    residual: Option<&SpeedResidual>,
    rows: Range<usize>,
) -> Result<RotorValidation, ValidationError> {
    let mut out = RotorValidation::empty(log, rows.len());
    let sums = run(log, model, residual, rows, Some(&mut out))?;
    out.metrics = sums.metrics()?;
    Ok(out)
}

/// [`validate_log_rows_with`] over the whole log, with the metrics of its rows `0..cut`
/// and `cut..len` from the same pass (0 < `cut` < len; `sortie validate` reports the
/// halves the shipped NeuroBEM fits were trained and held out on).
pub fn validate_log_split_with(
    log: &NeuroBemLog,
    model: &ValidationModel,
    residual: Option<&SpeedResidual>,
    cut: usize,
) -> Result<(RotorValidation, ValidationMetrics, ValidationMetrics), ValidationError> {
    let mut out = RotorValidation::empty(log, log.len());
    let first = run(log, model, residual, 0..cut, Some(&mut out))?;
    let second = run(log, model, residual, cut..log.len(), Some(&mut out))?;
    let mut all = first;
    all.add(&second);
    out.metrics = all.metrics()?;
    Ok((out, first.metrics()?, second.metrics()?))
}

impl RotorValidation {
    /// No rows yet, room for `n`.
    fn empty(log: &NeuroBemLog, n: usize) -> Self {
        Self {
            source: log.source.clone(),
            metrics: ValidationMetrics::default(),
            t_s: Vec::with_capacity(n),
            measured_rad_s: Vec::with_capacity(n),
            predicted_rad_s: Vec::with_capacity(n),
            thrust_required_n: Vec::with_capacity(n),
            thrust_at_measured_n: Vec::with_capacity(n),
        }
    }
}

/// [`validate_log_rows`] over the whole log.
pub fn validate_log(
    log: &NeuroBemLog,
    model: &ValidationModel,
) -> Result<RotorValidation, ValidationError> {
    validate_log_rows(log, model, 0..log.len())
}

/// Metrics only (no time series) over rows `rows` of `log`.
pub fn metrics_rows(
    log: &NeuroBemLog,
    model: &ValidationModel,
    rows: Range<usize>,
) -> Result<ValidationMetrics, ValidationError> {
    metrics_rows_with(log, model, None, rows)
}

/// [`metrics_rows`] with a learned rotor-speed residual ([`validate_log_rows_with`]).
pub fn metrics_rows_with(
    log: &NeuroBemLog,
    model: &ValidationModel,
    residual: Option<&SpeedResidual>,
    rows: Range<usize>,
) -> Result<ValidationMetrics, ValidationError> {
    run(log, model, residual, rows, None)?.metrics()
}

// ---------------------------------------------------------------------------------------
// Fitting.

/// Which rows the coefficients are fitted on; the rest is held out.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Split {
    /// Train on the first `train_fraction` (0 < f < 1) of the rows of every log, hold out
    /// the rest.
    FirstFraction {
        /// Fraction of each log used for training.
        train_fraction: f64,
    },
    /// Train on the logs with these indices (into the `logs` slice), hold out the others.
    Logs {
        /// Indices of the training logs.
        train: Vec<usize>,
    },
}

impl Split {
    /// (training rows, held-out rows) of log number `index` with `len` rows.
    pub fn ranges(
        &self,
        index: usize,
        len: usize,
    ) -> Result<(Range<usize>, Range<usize>), ValidationError> {
        match self {
            Split::FirstFraction { train_fraction } => {
                let f = *train_fraction;
                if !(f > 0.0 && f < 1.0) {
                    return Err(ValidationError::InvalidSplit(format!(
                        "train_fraction {f} must be in (0, 1)"
                    )));
                }
                let cut = ((len as f64) * f).round() as usize;
                let cut = cut.clamp(1, len.saturating_sub(1));
                Ok((0..cut, cut..len))
            }
            Split::Logs { train } => {
                if train.contains(&index) {
                    Ok((0..len, len..len))
                } else {
                    Ok((0..0, 0..len))
                }
            }
        }
    }
}

/// What [`fit`] adjusts (C_T0 always).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FitOptions {
    /// Fit the airspeed terms k_J, k_μ of [`InflowThrust`] (else keep the base's).
    pub fit_inflow: bool,
    /// When fitting them: whether the inflow includes the induced-velocity change
    /// ([`InflowThrust::induced`]).
    pub induced_inflow: bool,
    /// Fit the rotor positions |x|, |y|, the yaw ratio c and the spin pattern (else keep
    /// the base's).
    pub fit_geometry: bool,
    /// Fit the [`AeroMoment`] (else keep the base's).
    pub fit_aero_moment: bool,
    /// Refine C_T0 by a 1-D minimization of the training rotor-speed error after the
    /// linear fits (else keep the thrust-regression value).
    pub refine_thrust_coefficient: bool,
    /// Use every `stride`-th training row (1 = all); the reported errors use all rows.
    pub stride: usize,
    /// Which terms of the [`AeroMoment`] beyond `K v + τ_0` are fitted (with
    /// `fit_aero_moment`); default none.
    #[serde(default)]
    pub moment_terms: MomentTerms,
    /// Gauss–Newton iterations on the rotor-speed residual of the training rows after the
    /// linear fits (0 = none): every fitted coefficient (thrust law, geometry, moment)
    /// refined jointly in the metric's own space, see [`fit`] step 4.
    #[serde(default)]
    pub speed_gauss_newton_iterations: usize,
}

/// Optional terms of the fitted [`AeroMoment`] (each adds three regressors per torque
/// axis, except `thrust` which adds one).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct MomentTerms {
    /// T·v: blade flapping / rotor-drag moment (`nm_per_n_m_s`).
    pub thrust_velocity: bool,
    /// T: CG offset, rotor-to-rotor C_T spread (`nm_per_n`).
    pub thrust: bool,
    /// |v|·v: quadratic moment (`nm_per_m2_s2`).
    pub quadratic: bool,
}

impl MomentTerms {
    /// All three.
    pub const ALL: MomentTerms = MomentTerms {
        thrust_velocity: true,
        thrust: true,
        quadratic: true,
    };

    /// Number of regressors per torque axis these terms add.
    pub fn regressors_per_axis(&self) -> usize {
        3 * usize::from(self.thrust_velocity)
            + usize::from(self.thrust)
            + 3 * usize::from(self.quadratic)
    }
}

impl Default for FitOptions {
    /// Everything fitted, every row; the aerodynamic moment `K v + τ_0` only
    /// ([`MomentTerms`] off).
    fn default() -> Self {
        Self {
            fit_inflow: true,
            induced_inflow: true,
            fit_geometry: true,
            fit_aero_moment: true,
            refine_thrust_coefficient: true,
            stride: 1,
            moment_terms: MomentTerms::default(),
            speed_gauss_newton_iterations: 0,
        }
    }
}

/// Errors of one log under a fitted model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LogFitErrors {
    /// The log's source path.
    pub source: PathBuf,
    /// Training rows of this log.
    pub train_rows: Range<usize>,
    /// Held-out rows of this log.
    pub heldout_rows: Range<usize>,
    /// Metrics on the training rows (None if there are none).
    pub train: Option<ValidationMetrics>,
    /// Metrics on the held-out rows (None if there are none).
    pub heldout: Option<ValidationMetrics>,
}

/// Outcome of [`fit`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitReport {
    /// The split used.
    pub split: Split,
    /// The fitted model (base model with the fitted coefficients).
    pub model: ValidationModel,
    /// Fitted static thrust coefficient C_T0 = T/(ρn²D⁴).
    pub thrust_coefficient: f64,
    /// Fitted airspeed terms.
    pub inflow: InflowThrust,
    /// The collective-thrust least squares that started the fit (C_T0, k_J, k_μ on the
    /// training rows, measured speeds against m·acc_z), before the speed refinement.
    pub thrust_regression: [f64; 3],
    /// Fitted rotor position (|x|, |y|) (m).
    pub rotor_xy_m: [f64; 2],
    /// Fitted spin directions.
    pub spins: [SpinDirection; 4],
    /// Fitted torque-to-thrust ratio c (m).
    pub torque_to_thrust_m: f64,
    /// Fitted aerodynamic moment.
    pub aero_moment: AeroMoment,
    /// R² of the three torque-mode regressions (roll, pitch, yaw) on the training rows.
    pub mode_r_squared: [f64; 3],
    /// Pooled training rotor-speed RMSE (rad/s) before the Gauss–Newton refinement and
    /// after each of its accepted steps (empty without it).
    #[serde(default)]
    pub gauss_newton_rmse_rad_s: Vec<f64>,
    /// Metrics pooled over all training rows.
    pub train: ValidationMetrics,
    /// Metrics pooled over all held-out rows.
    pub heldout: ValidationMetrics,
    /// Per-log errors.
    pub per_log: Vec<LogFitErrors>,
}

/// Per-row cache for the fit: required wrench, measured speeds.
struct FitRow {
    input: RowInput,
    meas: [f64; 4],
}

/// Training objective: sum of squared rotor-speed errors (rad²/s²) of `model`.
fn speed_sse(rows: &[FitRow], model: &ValidationModel) -> f64 {
    let mut sse = 0.0;
    for r in rows {
        let t = model.mixer.allocate(r.input.thrust_n, r.input.torque_nm);
        let air = rotor_airspeeds(model, &r.input);
        for k in 0..4 {
            match model.rotor_omega_rad_s(t[k].max(0.0), air[k][0], air[k][1]) {
                Ok(w) => sse += (w - r.meas[k]).powi(2),
                Err(_) => return f64::MAX,
            }
        }
    }
    sse
}

/// Linear least squares of the required collective thrust on the measured speeds:
/// `T_req ≈ ρD⁴ Σ_i (C_T0 n_i² + k_J (V_in,i/D) n_i + k_μ V_∥,i²/(π²D²))`, solved for
/// (C_T0, k_J, k_μ) (or C_T0 alone when `with_inflow` is false); V_in (which depends on
/// the rotor thrust when `model.inflow.induced`) is evaluated with `model`'s law.
fn thrust_regression(
    rows: &[FitRow],
    model: &ValidationModel,
    with_inflow: bool,
) -> Option<[f64; 3]> {
    let pi = std::f64::consts::PI;
    let d = model.rotor.diameter_m;
    let k = model.env.rho_kg_m3 * d.powi(4);
    let mut ata = [[0.0; 3]; 3];
    let mut atb = [0.0; 3];
    for r in rows {
        let air = rotor_airspeeds(model, &r.input);
        let mut x = [0.0; 3];
        for (w, a) in r.meas.iter().zip(&air) {
            let n = w / (2.0 * pi);
            // v_i at the thrust the current law gives at the measured speed.
            let v_in = model.inflow_change_mps(model.rotor_thrust_n(*w, a[0], a[1]), a[0], a[1]);
            x[0] += k * n * n;
            x[1] += k * v_in / d * n;
            x[2] += k * a[1] * a[1] / (pi * pi * d * d);
        }
        if !with_inflow {
            x[1] = 0.0;
            x[2] = 0.0;
        }
        for i in 0..3 {
            atb[i] += x[i] * r.input.thrust_n;
            for j in 0..3 {
                ata[i][j] += x[i] * x[j];
            }
        }
    }
    if !with_inflow {
        return (ata[0][0] > 0.0).then(|| [atb[0] / ata[0][0], 0.0, 0.0]);
    }
    crate::linalg::solve_normal(ata, atb)
}

/// Golden-section minimization of `f` on [lo, hi] (unimodal assumed), on a log scale.
fn golden(lo: f64, hi: f64, mut f: impl FnMut(f64) -> f64) -> f64 {
    let (mut a, mut b) = (lo.ln(), hi.ln());
    let g = 0.5 * (5.0_f64.sqrt() - 1.0);
    let mut x1 = b - g * (b - a);
    let mut x2 = a + g * (b - a);
    let mut f1 = f(x1.exp());
    let mut f2 = f(x2.exp());
    for _ in 0..40 {
        if f1 <= f2 {
            b = x2;
            x2 = x1;
            f2 = f1;
            x1 = b - g * (b - a);
            f1 = f(x1.exp());
        } else {
            a = x1;
            x1 = x2;
            f1 = f2;
            x2 = a + g * (b - a);
            f2 = f(x2.exp());
        }
        if (b - a).abs() < 1e-6 {
            break;
        }
    }
    (0.5 * (a + b)).exp()
}

fn flipped(spins: [SpinDirection; 4]) -> [SpinDirection; 4] {
    spins.map(|s| match s {
        SpinDirection::Cw => SpinDirection::Ccw,
        SpinDirection::Ccw => SpinDirection::Cw,
    })
}

/// Sign patterns of the roll, pitch and yaw modes over rotors 1..4 (1 BR, 2 FR, 3 BL,
/// 4 FL): τx = |y|·(T3+T4−T1−T2), τy = |x|·(T1+T3−T2−T4), τz = ±c·(T1+T4−T2−T3).
const MODES: [[f64; 4]; 3] = [
    [-1.0, -1.0, 1.0, 1.0],
    [1.0, -1.0, 1.0, -1.0],
    [1.0, -1.0, -1.0, 1.0],
];

/// Linear identification of the geometry and the aerodynamic moment: for each axis,
/// the measured thrust mode u (thrusts from the measured speeds with `model`'s thrust
/// law) regressed on the rigid-body torque and the body velocity (plus the optional
/// [`MomentTerms`] regressors T·v, T, |v|·v, with T the required collective thrust),
/// `u ≈ τ_axis/ℓ + β·v + β_0 + …` → lever ℓ (|y|, |x|, ±c) and
/// `τ_aero,axis = −ℓ (β·v + β_0 + …)`. With `fit_aero` false, u ≈ τ_axis/ℓ only.
#[allow(clippy::type_complexity)]
fn mode_regression(
    rows: &[FitRow],
    model: &ValidationModel,
    fit_aero: bool,
    terms: MomentTerms,
) -> Option<([f64; 3], AeroMoment, [f64; 3])> {
    let mut lever = [0.0; 3];
    let mut am = AeroMoment::NONE;
    let mut r2 = [0.0; 3];
    for axis in 0..3 {
        let data: Vec<(Vec<f64>, f64)> = rows
            .iter()
            .map(|r| {
                let air = rotor_airspeeds(model, &r.input);
                let u: f64 = (0..4)
                    .map(|k| MODES[axis][k] * model.rotor_thrust_n(r.meas[k], air[k][0], air[k][1]))
                    .sum();
                let mut x = vec![r.input.torque_nm[axis]];
                if fit_aero {
                    x.extend(moment_regressors(&r.input, terms));
                }
                (x, u)
            })
            .collect();
        let (b, q) = crate::linalg::lstsq(&data)?;
        let l = 1.0 / b[0];
        lever[axis] = l;
        r2[axis] = q;
        if fit_aero {
            let c: Vec<f64> = b[1..].iter().map(|x| -l * x).collect();
            am.nm_per_m_s[axis] = [c[0], c[1], c[2]];
            am.offset_nm[axis] = c[3];
            let mut j = 4;
            if terms.thrust_velocity {
                am.nm_per_n_m_s[axis] = [c[j], c[j + 1], c[j + 2]];
                j += 3;
            }
            if terms.thrust {
                am.nm_per_n[axis] = c[j];
                j += 1;
            }
            if terms.quadratic {
                am.nm_per_m2_s2[axis] = [c[j], c[j + 1], c[j + 2]];
            }
        }
    }
    (lever.iter().all(|l| l.is_finite()) && am.is_finite()).then_some((lever, am, r2))
}

/// The moment regressors of one row, in [`AeroMoment`] order: v (3), 1, then T·v (3),
/// T, |v|·v (3) as `terms` asks.
fn moment_regressors(input: &RowInput, terms: MomentTerms) -> Vec<f64> {
    let v = input.vel_body_m_s;
    let t = input.thrust_n;
    let s = v3::norm(v);
    let mut x = vec![v[0], v[1], v[2], 1.0];
    if terms.thrust_velocity {
        x.extend([t * v[0], t * v[1], t * v[2]]);
    }
    if terms.thrust {
        x.push(t);
    }
    if terms.quadratic {
        x.extend([s * v[0], s * v[1], s * v[2]]);
    }
    x
}

/// The coefficients [`speed_gauss_newton`] refines, in its parameter order: C_T0; k_J,
/// k_μ (with `fit_inflow`); |x|, |y|, c (with `fit_geometry`); then per moment axis the
/// [`AeroMoment`] terms in [`moment_regressors`] order (with `fit_aero_moment`).
fn gn_params(model: &ValidationModel, opts: &FitOptions) -> Vec<f64> {
    let mut p = vec![model.rotor.thrust_coefficient];
    if opts.fit_inflow {
        p.extend([model.inflow.ct_per_j, model.inflow.ct_per_mu2]);
    }
    if opts.fit_geometry {
        let [x, y] = model.rotor_xy_m();
        p.extend([x, y, model.mixer.torque_to_thrust_m()]);
    }
    if opts.fit_aero_moment {
        let am = &model.aero_moment;
        let t = opts.moment_terms;
        for a in 0..3 {
            p.extend(am.nm_per_m_s[a]);
            p.push(am.offset_nm[a]);
            if t.thrust_velocity {
                p.extend(am.nm_per_n_m_s[a]);
            }
            if t.thrust {
                p.push(am.nm_per_n[a]);
            }
            if t.quadratic {
                p.extend(am.nm_per_m2_s2[a]);
            }
        }
    }
    p
}

/// Number of leading parameters of [`gn_params`] that enter the chain nonlinearly (thrust
/// law, geometry); the moment coefficients after them enter linearly through the mixer.
fn gn_nonlinear_count(opts: &FitOptions) -> usize {
    1 + 2 * usize::from(opts.fit_inflow) + 3 * usize::from(opts.fit_geometry)
}

/// `model` with the parameters `p` ([`gn_params`] order); None if they are not physical
/// (C_T0 ≤ 0, a lever ≤ 0, a singular mixer).
fn gn_apply(model: &ValidationModel, opts: &FitOptions, p: &[f64]) -> Option<ValidationModel> {
    let mut m = *model;
    if !(p.iter().all(|v| v.is_finite()) && p[0] > 0.0) {
        return None;
    }
    m.rotor.thrust_coefficient = p[0];
    let mut j = 1;
    if opts.fit_inflow {
        m.inflow.ct_per_j = p[j];
        m.inflow.ct_per_mu2 = p[j + 1];
        j += 2;
    }
    if opts.fit_geometry {
        if p[j + 2] <= 0.0 {
            return None;
        }
        m = m
            .with_geometry([p[j], p[j + 1]], m.spins(), p[j + 2])
            .ok()?;
        j += 3;
    }
    if opts.fit_aero_moment {
        let t = opts.moment_terms;
        let am = &mut m.aero_moment;
        for a in 0..3 {
            am.nm_per_m_s[a] = [p[j], p[j + 1], p[j + 2]];
            am.offset_nm[a] = p[j + 3];
            j += 4;
            if t.thrust_velocity {
                am.nm_per_n_m_s[a] = [p[j], p[j + 1], p[j + 2]];
                j += 3;
            }
            if t.thrust {
                am.nm_per_n[a] = p[j];
                j += 1;
            }
            if t.quadratic {
                am.nm_per_m2_s2[a] = [p[j], p[j + 1], p[j + 2]];
                j += 3;
            }
        }
    }
    Some(m)
}

/// Predicted rotor speeds of every fit row under `model` (rows carry the rigid-body
/// torque only; `model`'s aero moment is subtracted here), the rotor thrusts they come
/// from, and the slope dΩ/dT_i at them (0 for a clamped rotor). None if a rotor solve
/// fails.
#[allow(clippy::type_complexity)]
fn gn_predict(
    rows: &[FitRow],
    model: &ValidationModel,
    with_slope: bool,
) -> Option<(Vec<[f64; 4]>, Vec<[f64; 4]>)> {
    let mut omega = Vec::with_capacity(rows.len());
    let mut slope = Vec::with_capacity(if with_slope { rows.len() } else { 0 });
    for r in rows {
        let tau = v3::sub(
            r.input.torque_nm,
            model
                .aero_moment
                .moment_at_nm(r.input.thrust_n, r.input.vel_body_m_s),
        );
        let t = model.mixer.allocate(r.input.thrust_n, tau);
        let air = rotor_airspeeds(model, &r.input);
        let mut w = [0.0; 4];
        let mut d = [0.0; 4];
        for k in 0..4 {
            let tk = t[k].max(0.0);
            w[k] = model.rotor_omega_rad_s(tk, air[k][0], air[k][1]).ok()?;
            if with_slope && t[k] > 0.0 {
                let h = 1e-5 * tk.max(0.01);
                let w2 = model.rotor_omega_rad_s(tk + h, air[k][0], air[k][1]).ok()?;
                d[k] = (w2 - w[k]) / h;
            }
        }
        omega.push(w);
        if with_slope {
            slope.push(d);
        }
    }
    Some((omega, slope))
}

fn gn_sse(rows: &[FitRow], omega: &[[f64; 4]]) -> f64 {
    rows.iter()
        .zip(omega)
        .map(|(r, w)| (0..4).map(|k| (w[k] - r.meas[k]).powi(2)).sum::<f64>())
        .sum()
}

/// Step 4 of [`fit`]: Gauss–Newton on the rotor-speed residual Ω_i(θ) − Ω̂_i of the
/// training rows, θ every coefficient the options fit ([`gn_params`]). The Jacobian of
/// the moment coefficients is analytic (they enter through the mixer,
/// ∂Ω_i/∂θ = −(dΩ/dT_i)·(M⁻¹)_{i,1+axis}·g, g the term's regressor), the thrust-law
/// and geometry columns are forward differences. Each step solves the linearized least
/// squares by QR and is halved until the training error falls (at most 6 halvings);
/// stops after `opts.speed_gauss_newton_iterations` steps or when no step helps.
/// Returns the refined model and the RMSE (rad/s) before and after each accepted step.
fn speed_gauss_newton(
    rows: &[FitRow],
    start: &ValidationModel,
    opts: &FitOptions,
) -> Result<(ValidationModel, Vec<f64>), ValidationError> {
    let n_samples = (4 * rows.len()) as f64;
    let nl = gn_nonlinear_count(opts);
    let mut model = *start;
    // Without a fitted moment the rows already carry the base's moment subtracted.
    let kept_moment = model.aero_moment;
    if !opts.fit_aero_moment {
        model.aero_moment = AeroMoment::NONE;
    }
    let mut p = gn_params(&model, opts);
    let np = p.len();
    let (mut omega, mut slope) =
        gn_predict(rows, &model, true).ok_or(ValidationError::Degenerate("Gauss–Newton start"))?;
    let mut sse = gn_sse(rows, &omega);
    let mut history = vec![(sse / n_samples).sqrt()];
    let terms = opts.moment_terms;
    let per_axis = 4 + terms.regressors_per_axis();
    for _ in 0..opts.speed_gauss_newton_iterations {
        // Forward-difference columns of the nonlinear parameters.
        let mut fd: Vec<Vec<[f64; 4]>> = Vec::with_capacity(nl);
        let mut steps = Vec::with_capacity(nl);
        for j in 0..nl {
            let h = 1e-6 * p[j].abs().max(1e-2);
            let mut q = p.clone();
            q[j] += h;
            let m = gn_apply(&model, opts, &q)
                .ok_or(ValidationError::Degenerate("Gauss–Newton difference step"))?;
            let (w, _) = gn_predict(rows, &m, false)
                .ok_or(ValidationError::Degenerate("Gauss–Newton difference step"))?;
            fd.push(w);
            steps.push(h);
        }
        let inv = model.mixer.inverse_matrix();
        let mut data: Vec<(Vec<f64>, f64)> = Vec::with_capacity(4 * rows.len());
        for (ri, r) in rows.iter().enumerate() {
            let g = if opts.fit_aero_moment {
                moment_regressors(&r.input, terms)
            } else {
                Vec::new()
            };
            for k in 0..4 {
                let mut x = Vec::with_capacity(np);
                for j in 0..nl {
                    x.push((fd[j][ri][k] - omega[ri][k]) / steps[j]);
                }
                if opts.fit_aero_moment {
                    for axis in 0..3 {
                        let c = -slope[ri][k] * inv[k][1 + axis];
                        x.extend(g.iter().map(|gj| c * gj));
                    }
                    debug_assert_eq!(x.len(), nl + 3 * per_axis);
                }
                data.push((x, r.meas[k] - omega[ri][k]));
            }
        }
        let (delta, _) = crate::linalg::lstsq(&data)
            .ok_or(ValidationError::Degenerate("Gauss–Newton linear step"))?;
        drop(data);
        let mut alpha = 1.0;
        let mut accepted = false;
        for _ in 0..7 {
            let q: Vec<f64> = p.iter().zip(&delta).map(|(a, d)| a + alpha * d).collect();
            if let Some(m) = gn_apply(&model, opts, &q) {
                if let Some((w, s)) = gn_predict(rows, &m, true) {
                    let e = gn_sse(rows, &w);
                    if e < sse {
                        model = m;
                        p = q;
                        omega = w;
                        slope = s;
                        sse = e;
                        accepted = true;
                        break;
                    }
                }
            }
            alpha *= 0.5;
        }
        if !accepted {
            break;
        }
        history.push((sse / n_samples).sqrt());
        if history[history.len() - 2] - history[history.len() - 1] < 1e-6 * history[0] {
            break;
        }
    }
    if !opts.fit_aero_moment {
        model.aero_moment = kept_moment;
    }
    Ok((model, history))
}

/// Multiplies axis `axis` of every term of `am` by `k`.
fn scale_axis(am: &mut AeroMoment, axis: usize, k: f64) {
    am.nm_per_m_s[axis] = am.nm_per_m_s[axis].map(|x| x * k);
    am.offset_nm[axis] *= k;
    am.nm_per_n_m_s[axis] = am.nm_per_n_m_s[axis].map(|x| x * k);
    am.nm_per_n[axis] *= k;
    am.nm_per_m2_s2[axis] = am.nm_per_m2_s2[axis].map(|x| x * k);
}

/// Fits, on the training rows of `split` only (see `opts` for what is fitted):
/// 1. Linear least squares of the required collective thrust on the measured speeds →
///    C_T0 and the airspeed terms k_J, k_μ ([`FitReport::thrust_regression`]).
/// 2. For roll, pitch and yaw: the measured thrust mode (thrusts from the measured
///    speeds with the step-1 thrust law; T3+T4−T1−T2, T1+T3−T2−T4, T1+T4−T2−T3)
///    regressed linearly on the rigid-body torque J ω̇ + ω × Jω and the body velocity:
///    the torque coefficient is 1/lever (|y|, |x|, and ±c — its sign gives the spin
///    pattern: + ⇒ rotors 1, 4 clockwise seen from above), the velocity and constant
///    coefficients give the [`AeroMoment`].
/// 3. Optionally C_T0 rescaled (golden section in [0.8, 1.25]) to minimize the training
///    rotor-speed squared error, the validation target.
///
/// Then reports training and held-out errors. The base model supplies everything else
/// (airframe, drag, density, diameter, κ, …) and whatever is not fitted.
pub fn fit(
    logs: &[&NeuroBemLog],
    base: &ValidationModel,
    split: Split,
    opts: &FitOptions,
) -> Result<FitReport, ValidationError> {
    if opts.stride == 0 {
        return Err(ValidationError::InvalidParameter {
            name: "stride",
            value: 0.0,
        });
    }
    if let Split::Logs { train } = &split {
        if let Some(bad) = train.iter().find(|&&i| i >= logs.len()) {
            return Err(ValidationError::InvalidSplit(format!(
                "training log index {bad} but only {} logs",
                logs.len()
            )));
        }
    }
    // Rows with the rigid-body torque only (the aero moment is what may be fitted).
    let mut raw = *base;
    if opts.fit_aero_moment {
        raw.aero_moment = AeroMoment::NONE;
    }
    let mut ranges = Vec::with_capacity(logs.len());
    let mut rows = Vec::new();
    for (li, log) in logs.iter().enumerate() {
        let (tr, ho) = split.ranges(li, log.len())?;
        for i in tr.clone().step_by(opts.stride) {
            rows.push(FitRow {
                input: row_input(log, &raw, i)?,
                meas: log.mot_rad_s[i],
            });
        }
        ranges.push((tr, ho));
    }
    let heldout_total: usize = ranges.iter().map(|r| r.1.len()).sum();
    if rows.is_empty() || heldout_total == 0 {
        return Err(ValidationError::InvalidSplit(
            "the split leaves no training rows or no held-out rows".into(),
        ));
    }
    // The thrust regression depends on the law through v_i(T), and both regressions on
    // the geometry through the rotors' airspeeds v + ω × r: iterate to a fixed point.
    let mut model = raw;
    let mut reg = [0.0; 3];
    let mut mode_r2 = [f64::NAN; 3];
    let outer = if opts.fit_geometry { 4 } else { 1 };
    for _ in 0..outer {
        let passes = if opts.fit_inflow && opts.induced_inflow {
            6
        } else {
            1
        };
        for _ in 0..passes {
            reg = thrust_regression(&rows, &model, opts.fit_inflow)
                .filter(|r| r[0] > 0.0)
                .ok_or(ValidationError::Degenerate("thrust regression"))?;
            model.rotor.thrust_coefficient = reg[0];
            if opts.fit_inflow {
                model.inflow = InflowThrust {
                    ct_per_j: reg[1],
                    ct_per_mu2: reg[2],
                    induced: opts.induced_inflow,
                };
            }
        }
        if !(opts.fit_geometry || opts.fit_aero_moment) {
            continue;
        }
        let (lever, am, r2) =
            mode_regression(&rows, &model, opts.fit_aero_moment, opts.moment_terms)
                .ok_or(ValidationError::Degenerate("torque-mode regression"))?;
        mode_r2 = r2;
        if opts.fit_geometry {
            if !(lever[0] > 0.0 && lever[1] > 0.0 && lever[2] != 0.0) {
                return Err(ValidationError::Degenerate(
                    "torque-mode regression gives a non-physical lever arm",
                ));
            }
            let spins = if lever[2] > 0.0 {
                NEUROBEM_SPIN
            } else {
                flipped(NEUROBEM_SPIN)
            };
            model = model.with_geometry([lever[1], lever[0]], spins, lever[2].abs())?;
        }
        if opts.fit_aero_moment {
            // Rescale to the adopted levers when the geometry is kept from the base.
            let mut am = am;
            if !opts.fit_geometry {
                let kept = [
                    model.rotor_xy_m()[1],
                    model.rotor_xy_m()[0],
                    model.mixer.torque_to_thrust_m(),
                ];
                for axis in 0..3 {
                    scale_axis(&mut am, axis, kept[axis] / lever[axis]);
                }
            }
            model.aero_moment = am;
        }
    }
    if opts.refine_thrust_coefficient {
        // Rows with the fitted aero moment subtracted.
        let fitted_rows: Vec<FitRow> = rows
            .iter()
            .map(|r| FitRow {
                input: RowInput {
                    torque_nm: v3::sub(
                        r.input.torque_nm,
                        model
                            .aero_moment
                            .moment_at_nm(r.input.thrust_n, r.input.vel_body_m_s),
                    ),
                    ..r.input
                },
                meas: r.meas,
            })
            .collect();
        let ct = model.rotor.thrust_coefficient;
        let k = golden(0.8, 1.25, |k| {
            let mut m = model;
            m.rotor.thrust_coefficient = ct * k;
            speed_sse(&fitted_rows, &m)
        });
        model.rotor.thrust_coefficient = ct * k;
    }

    let mut gn_history = Vec::new();
    if opts.speed_gauss_newton_iterations > 0 {
        let (m, h) = speed_gauss_newton(&rows, &model, opts)?;
        model = m;
        gn_history = h;
    }

    let mut train_sums = Sums::default();
    let mut held_sums = Sums::default();
    let mut per_log = Vec::with_capacity(logs.len());
    for (log, (tr, ho)) in logs.iter().zip(ranges) {
        let train = if tr.is_empty() {
            None
        } else {
            let s = run(log, &model, None, tr.clone(), None)?;
            train_sums.add(&s);
            Some(s.metrics()?)
        };
        let heldout = if ho.is_empty() {
            None
        } else {
            let s = run(log, &model, None, ho.clone(), None)?;
            held_sums.add(&s);
            Some(s.metrics()?)
        };
        per_log.push(LogFitErrors {
            source: log.source.clone(),
            train_rows: tr,
            heldout_rows: ho,
            train,
            heldout,
        });
    }
    Ok(FitReport {
        split,
        thrust_coefficient: model.rotor.thrust_coefficient,
        inflow: model.inflow,
        thrust_regression: reg,
        rotor_xy_m: model.rotor_xy_m(),
        spins: model.spins(),
        torque_to_thrust_m: model.mixer.torque_to_thrust_m(),
        aero_moment: model.aero_moment,
        mode_r_squared: mode_r2,
        gauss_newton_rmse_rad_s: gn_history,
        model,
        train: train_sums.metrics()?,
        heldout: held_sums.metrics()?,
        per_log,
    })
}

// ---------------------------------------------------------------------------------------
// Evidence.

/// A least-squares line `y ≈ slope·x + intercept` with its coefficient of determination.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LineFit {
    /// Slope.
    pub slope: f64,
    /// Intercept.
    pub intercept: f64,
    /// R² of the fit.
    pub r_squared: f64,
}

fn line_fit(x: &[f64], y: &[f64]) -> Option<LineFit> {
    let n = x.len() as f64;
    if x.len() < 2 || x.len() != y.len() {
        return None;
    }
    let mx = x.iter().sum::<f64>() / n;
    let my = y.iter().sum::<f64>() / n;
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (a, b) in x.iter().zip(y) {
        sxy += (a - mx) * (b - my);
        sxx += (a - mx) * (a - mx);
        syy += (b - my) * (b - my);
    }
    if !(sxx > 0.0 && syy > 0.0) {
        return None;
    }
    let slope = sxy / sxx;
    let r = LineFit {
        slope,
        intercept: my - slope * mx,
        r_squared: sxy * sxy / (sxx * syy),
    };
    (r.slope.is_finite() && r.intercept.is_finite()).then_some(r)
}

/// Regression evidence for the geometry, from the *measured* rotor speeds converted to
/// thrusts with the model ([`ValidationModel::rotor_thrust_n`]) against the required body torques
/// τ = J ω̇ + ω × Jω (rotor order 1 BR, 2 FR, 3 BL, 4 FL):
/// - roll: τx ≈ |y|(T3 + T4 − T1 − T2) → the slope is the lateral lever arm |y|;
/// - pitch: τy ≈ |x|(T1 + T3 − T2 − T4) → the slope is the longitudinal lever arm |x|;
/// - yaw: τz ≈ c·(T1 + T4 − T2 − T3): a positive slope means rotors 1 and 4 turn
///   clockwise seen from above ([`NEUROBEM_SPIN`]), negative the opposite;
/// - collective: T_req ≈ k·Σ T_i, k = the factor the model's thrust is off by.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GeometryEvidence {
    /// Rows used.
    pub rows: usize,
    /// τx against (T3 + T4 − T1 − T2).
    pub roll: LineFit,
    /// τy against (T1 + T3 − T2 − T4).
    pub pitch: LineFit,
    /// τz against (T1 + T4 − T2 − T3).
    pub yaw: LineFit,
    /// Required thrust against the collective thrust at the measured speeds.
    pub collective: LineFit,
}

/// [`GeometryEvidence`] over all rows of `logs` (every `stride`-th row).
pub fn geometry_evidence(
    logs: &[&NeuroBemLog],
    model: &ValidationModel,
    stride: usize,
) -> Result<GeometryEvidence, ValidationError> {
    let stride = stride.max(1);
    let (mut xr, mut yr, mut xp, mut yp, mut xy, mut yy, mut xc, mut yc) = (
        Vec::new(),
        Vec::new(),
        Vec::new(),
        Vec::new(),
        Vec::new(),
        Vec::new(),
        Vec::new(),
        Vec::new(),
    );
    for log in logs {
        for i in (0..log.len()).step_by(stride) {
            let input = row_input(log, model, i)?;
            let air = rotor_airspeeds(model, &input);
            let w = log.mot_rad_s[i];
            let t: [f64; 4] =
                std::array::from_fn(|k| model.rotor_thrust_n(w[k], air[k][0], air[k][1]));
            xr.push(t[2] + t[3] - t[0] - t[1]);
            yr.push(input.torque_nm[0]);
            xp.push(t[0] + t[2] - t[1] - t[3]);
            yp.push(input.torque_nm[1]);
            xy.push(t[0] + t[3] - t[1] - t[2]);
            yy.push(input.torque_nm[2]);
            xc.push(t.iter().sum());
            yc.push(input.thrust_n);
        }
    }
    let deg = || ValidationError::Degenerate("geometry regression");
    Ok(GeometryEvidence {
        rows: xr.len(),
        roll: line_fit(&xr, &yr).ok_or_else(deg)?,
        pitch: line_fit(&xp, &yp).ok_or_else(deg)?,
        yaw: line_fit(&xy, &yy).ok_or_else(deg)?,
        collective: line_fit(&xc, &yc).ok_or_else(deg)?,
    })
}

/// Check of the log's frame conventions against its own positions (central differences
/// of `pos`, interior rows).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FrameCheck {
    /// RMS of ‖R·vel_body − ṗ‖ (m/s): small if R maps body → world.
    pub vel_rmse_m_s: f64,
    /// RMS of ‖Rᵀ·vel_body − ṗ‖ (m/s): the transposed (wrong) convention, for contrast.
    pub vel_rmse_transposed_m_s: f64,
    /// RMS of ‖(R·acc_body − g e_z) − p̈‖ (m/s²).
    pub acc_rmse_m_s2: f64,
    /// RMS of ‖(R·acc_body + g e_z) − p̈‖ (m/s²): the opposite gravity sign, for contrast.
    pub acc_rmse_flipped_gravity_m_s2: f64,
    /// RMS speed ‖ṗ‖ (m/s), for scale.
    pub speed_rms_m_s: f64,
}

/// [`FrameCheck`] of one log. Needs at least 3 rows.
pub fn frame_check(log: &NeuroBemLog) -> Result<FrameCheck, ValidationError> {
    let n = log.len();
    if n < 3 {
        return Err(ValidationError::EmptyRange {
            start: 1,
            end: n.saturating_sub(1),
            len: n,
        });
    }
    let (mut ev, mut evt, mut ea, mut eaf, mut sp) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for i in 1..n - 1 {
        let h = log.t[i + 1] - log.t[i - 1];
        let pd = v3::scale(v3::sub(log.pos[i + 1], log.pos[i - 1]), 1.0 / h);
        let hm = 0.5 * h;
        let pdd = v3::scale(
            v3::add(
                v3::sub(log.pos[i + 1], v3::scale(log.pos[i], 2.0)),
                log.pos[i - 1],
            ),
            1.0 / (hm * hm),
        );
        let r = row_rotation(log, i);
        let v = v3::mat_vec(&r, log.vel_body[i]);
        let vt = v3::mat_t_vec(&r, log.vel_body[i]);
        let f = v3::mat_vec(&r, log.acc_body[i]);
        let a = v3::sub(f, [0.0, 0.0, GRAVITY_M_S2]);
        let af = v3::add(f, [0.0, 0.0, GRAVITY_M_S2]);
        let sq = |x: Vec3| v3::dot(x, x);
        ev += sq(v3::sub(v, pd));
        evt += sq(v3::sub(vt, pd));
        ea += sq(v3::sub(a, pdd));
        eaf += sq(v3::sub(af, pdd));
        sp += sq(pd);
    }
    let m = (n - 2) as f64;
    Ok(FrameCheck {
        vel_rmse_m_s: (ev / m).sqrt(),
        vel_rmse_transposed_m_s: (evt / m).sqrt(),
        acc_rmse_m_s2: (ea / m).sqrt(),
        acc_rmse_flipped_gravity_m_s2: (eaf / m).sqrt(),
        speed_rms_m_s: (sp / m).sqrt(),
    })
}

/// The default spin pattern re-exported for callers building models: rotors 1 and 4
/// clockwise, 2 and 3 counter-clockwise seen from above.
pub const DEFAULT_SPINS: [SpinDirection; 4] = NEUROBEM_SPIN;
