//! Terminal voltage under load against the NeuroBEM flights' measured battery voltage
//! (`vbat`; docs/validation.md#neurobem-pack-voltage), and the identification of the
//! pack's R0 and RC branches from such logs.
//!
//! # The chain, per log row
//! 1. Rotor speeds and shaft torques ([`PackLoad::from_log`]), from one of two sources
//!    ([`CurrentSource`]):
//!    - [`CurrentSource::MeasuredSpeeds`] (the default, and what `sortie validate`
//!      reports as `voltage_rmse_rel`): the logged speeds Ω̂ (`mot 1..4`); each rotor's
//!      thrust at Ω̂ and its hub airspeed ([`ValidationModel::rotor_thrust_n`], the same
//!      V_⊥, V_∥ as the rotor-speed chain), then the rotor model's operating point at that
//!      thrust ([`RotorModel::evaluate`]: power `κ(T)·T·(V_⊥ + v_i) + P_0`, torque P/Ω).
//!      The energy model gets Ω̂ and that torque plus the rotor's J·dΩ̂/dt from the
//!      logged `dmot` ([`sortie_dynamics::rotor::shaft_torque_nm`]; J the vehicle's
//!      `propeller.rotor_inertia_kg_m2`). The speeds are measured, so the voltage
//!      test is not also a test of the flatness → mixer → rotor-speed chain.
//!    - [`CurrentSource::ChainSpeeds`]: the rotor-speed chain's own prediction
//!      (flatness → mixer → rotor model, the physical chain without a learned residual):
//!      the operating point of each mixer thrust. What a pre-flight check would draw.
//! 2. The energy model (`sortie_energy`): motor eq. (10)–(11), ESC eq. (5)–(9),
//!    (12)–(14), battery current eq. (15) at the terminal voltage V_B,k, the Thévenin pack
//!    eq. (1)–(4) stepped by [`Powertrain::step`], one step per log row (Δt = 2.5 ms).
//!    The predicted voltage of row k is V_B,k, the voltage the ESCs see at that row.
//!
//! # The initial state
//! The segments are pieces of flights: no rest before them, and the pack has already
//! been loaded for the seconds before the first row. [`InitialStateRule`]: over the first
//! `window_s` seconds of the log, the mean measured voltage V̄ and the mean current Ī the
//! chain draws at V̄; the RC branches as [`Polarization`] says — by default charged at Ī
//! since the recording started (t = 0 of the log's clock, t₀ at the first row:
//! V_x = −R_x·Ī·(1 − e^{−t₀/τ_x}); with τ_S ≈ 1 s and τ_L = 74 s that is the short branch
//! in steady state and the long one barely started), or in steady state, or at rest;
//! then SoC₀ is where the OCV equals `V̄ + R_0·Ī − V_S − V_L` (bisection on the monotone
//! OCV; clamped to [0, 1] and flagged). The rule uses only the log's first window, and
//! the same rule starts every log of a fit, training and held out alike: no initial
//! state is fitted.
//!
//! # Metrics (exact definitions)
//! Over rows j of a range, measured V̂_j and predicted V_j:
//! `voltage_rmse_v = √(Σ (V_j − V̂_j)² / N)`, `voltage_rmse_rel = voltage_rmse_v /
//! mean_j V̂_j`, `voltage_bias_v = mean_j (V_j − V̂_j)` ([`VoltageMetrics`]).
//!
//! # Fitting
//! [`fit_pack_voltage`] identifies R_0, R_S, C_S, R_L, C_L and the capacity (any subset,
//! [`FreeParameters`]) by Levenberg–Marquardt on the voltage residual of the training rows
//! of a [`Split`], in log parameters (so every value stays positive), and reports each
//! parameter's standard error and the training and held-out errors of every log.
//! See [`fit`](fit_pack_voltage) for what the segments can and cannot tell apart.

use std::ops::Range;
use std::path::PathBuf;

use serde::{Deserialize, Serialize};
use thiserror::Error;

use sortie_dynamics::rotor::RotorModel;
use sortie_energy::battery::BatteryParams;
use sortie_energy::{InputError, ParamError, Powertrain, RotorInputs};
use sortie_logs::neurobem::NeuroBemLog;

use crate::rotor_speeds::{Split, ValidationError, ValidationModel};

mod fit;
mod load;
mod simulate;

pub(crate) use fit::integrated_time;
pub use fit::{
    fit_pack_loads, fit_pack_voltage, FittedParameter, FreeParameters, MeasurementSmoothing,
    PackFit, PackFitLog, PackFitOptions, SMOOTHING_GRID_ROWS,
};
pub use load::{CurrentSource, PackLoad};
pub use simulate::{
    initial_state, predict_voltage, InitialState, InitialStateRule, Polarization, VoltageMetrics,
    VoltagePrediction,
};

/// Errors of the pack-voltage validation and fit.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum PackVoltageError {
    /// The rotor-speed chain refused a row of a log.
    #[error("{}: {source}", file.display())]
    Chain {
        /// The log.
        file: PathBuf,
        /// The cause (names the row).
        source: ValidationError,
    },
    /// The energy model refused the rotor inputs.
    #[error("{}: rotor inputs: {source}", file.display())]
    Inputs {
        /// The log.
        file: PathBuf,
        /// The cause (names the step = row).
        source: InputError,
    },
    /// A measured voltage is not a positive finite number, or the series do not match.
    #[error("{}: row {row}: {message}", file.display())]
    Log {
        /// The log.
        file: PathBuf,
        /// 0-based data row.
        row: usize,
        /// What is wrong.
        message: String,
    },
    /// The pack could not deliver the current (V_B ≤ 0 or not finite).
    #[error("{}: row {row}: the predicted pack {what}", file.display())]
    PackFailed {
        /// The log.
        file: PathBuf,
        /// 0-based data row.
        row: usize,
        /// What happened.
        what: String,
    },
    /// A pack parameter is not physical (names the vehicle-file key).
    #[error("battery: {0}")]
    Param(#[from] ParamError),
    /// The rows asked for are empty or outside the log.
    #[error("row range {start}..{end} is empty or outside the log of {len} rows")]
    EmptyRange {
        /// Start of the range.
        start: usize,
        /// End of the range.
        end: usize,
        /// Rows in the log.
        len: usize,
    },
    /// The options are inconsistent (names the option).
    #[error("invalid option `{field}`: {reason}")]
    Options {
        /// The option.
        field: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// The fit could not proceed (no training rows, or a singular normal matrix: the
    /// free parameters are not identifiable from these rows).
    #[error("pack fit: {0}")]
    Fit(String),
}

/// The pack values a fit adjusts, at pack level in the vehicle file's units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PackParams {
    /// Series resistance R_0 \[Ω\].
    pub r0_ohm: f64,
    /// Short-term RC branch resistance R_S \[Ω\].
    pub rs_ohm: f64,
    /// Short-term RC branch capacitance C_S \[F\].
    pub cs_f: f64,
    /// Long-term RC branch resistance R_L \[Ω\].
    pub rl_ohm: f64,
    /// Long-term RC branch capacitance C_L \[F\].
    pub cl_f: f64,
    /// Capacity C_n \[mAh\].
    pub capacity_mah: f64,
}

impl PackParams {
    /// The vehicle-file keys of the values, in [`Self::to_array`] order.
    pub const KEYS: [&'static str; 6] =
        ["r0_ohm", "rs_ohm", "cs_f", "rl_ohm", "cl_f", "capacity_mah"];

    /// The pack values of `pt`.
    pub fn of(pt: &Powertrain) -> Self {
        let p = &pt.battery.params;
        Self {
            r0_ohm: p.r0_ohm,
            rs_ohm: p.rs_ohm,
            cs_f: p.cs_f,
            rl_ohm: p.rl_ohm,
            cl_f: p.cl_f,
            capacity_mah: p.capacity_as / 3.6,
        }
    }

    /// The values in [`Self::KEYS`] order.
    pub fn to_array(&self) -> [f64; 6] {
        [
            self.r0_ohm,
            self.rs_ohm,
            self.cs_f,
            self.rl_ohm,
            self.cl_f,
            self.capacity_mah,
        ]
    }

    /// From values in [`Self::KEYS`] order.
    pub fn from_array(a: [f64; 6]) -> Self {
        Self {
            r0_ohm: a[0],
            rs_ohm: a[1],
            cs_f: a[2],
            rl_ohm: a[3],
            cl_f: a[4],
            capacity_mah: a[5],
        }
    }

    /// Time constants R_S·C_S and R_L·C_L \[s\].
    pub fn time_constants_s(&self) -> [f64; 2] {
        [self.rs_ohm * self.cs_f, self.rl_ohm * self.cl_f]
    }

    /// `pt` with its pack values replaced by these (validated by
    /// [`sortie_energy::Battery::new`]: every value positive and finite).
    pub fn apply(&self, pt: &Powertrain) -> Result<Powertrain, ParamError> {
        let mut out = pt.clone();
        let params = BatteryParams {
            r0_ohm: self.r0_ohm,
            rs_ohm: self.rs_ohm,
            cs_f: self.cs_f,
            rl_ohm: self.rl_ohm,
            cl_f: self.cl_f,
            capacity_as: self.capacity_mah * 3.6,
            ..pt.battery.params
        };
        out.battery = sortie_energy::Battery::new(params, pt.battery.ocv.clone())?;
        Ok(out)
    }
}

/// Rows `rows` checked against a log of `len` rows (non-empty, inside).
pub(crate) fn check_rows(rows: &Range<usize>, len: usize) -> Result<(), PackVoltageError> {
    if rows.start >= rows.end || rows.end > len {
        return Err(PackVoltageError::EmptyRange {
            start: rows.start,
            end: rows.end,
            len,
        });
    }
    Ok(())
}
