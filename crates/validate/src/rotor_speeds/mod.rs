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

use sortie_dynamics::flatness::{
    rotation_from_quaternion, v3, wrench_from_measured, Airframe, DragModel, Environment,
    FlatnessError, Mat3, Vec3, GRAVITY_M_S2,
};
pub use sortie_dynamics::mixer::AeroMoment;
use sortie_dynamics::mixer::{
    Mixer, MixerError, RotorPlacement, SpinDirection, NEUROBEM_ORDER, NEUROBEM_SPIN,
};
pub use sortie_dynamics::rotor::InflowThrust;
use sortie_dynamics::rotor::{RotorError, RotorModel};
use sortie_logs::neurobem::NeuroBemLog;
use sortie_planner::speed_residual::{self, SpeedResidual};
use sortie_planner::vehicle::{FlightVehicle, VehicleMixerError};

mod chain;
mod evidence;
mod fitting;
mod gauss_newton;
mod model;

pub use chain::{
    metrics_rows, metrics_rows_with, residual_inputs, row_state, validate_log, validate_log_rows,
    validate_log_rows_with, validate_log_split_with, RotorValidation, RowState, ValidationMetrics,
};
pub use evidence::{frame_check, geometry_evidence, FrameCheck, GeometryEvidence, LineFit};
pub use fitting::{fit, FitOptions, FitReport, LogFitErrors, MomentTerms, Split};
pub use model::{apc_ct_per_j, ValidationModel};

// The chain's per-row steps, for the pack-voltage validation (`crate::pack_voltage`).
pub(crate) use chain::{rotor_airspeeds, rotor_thrusts, row_input};

// The validation's modules share one namespace: each says `use super::*`.
use chain::*;
use evidence::*;
use fitting::*;
use gauss_newton::*;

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
    Vehicle(#[from] VehicleMixerError),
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

/// The default spin pattern re-exported for callers building models: rotors 1 and 4
/// clockwise, 2 and 3 counter-clockwise seen from above.
pub const DEFAULT_SPINS: [SpinDirection; 4] = NEUROBEM_SPIN;
