//! # sortie-energy
//!
//! The electrical energy model of a multirotor, after Honcharenko & Yesilevskyi,
//! "An Analytical Model of Quadrotor Electrical Energy Consumption" (the seed paper),
//! with the corrections in [docs/model.md](../../docs/model.md#corrections-to-the-printed-paper):
//!
//! - [`battery`]: second-order Thévenin pack, eq. (1)–(4), exact zero-order hold; and
//!   the constant-voltage baseline;
//! - [`ocv`]: V_OC(SoC) as Table I's polynomial (opt-in: it is not monotone) or as a
//!   measured table with monotone interpolation;
//! - [`motor`]: two-constant BLDC model, eq. (10)–(11);
//! - [`esc`]: duty cycle, AC→DC current and conduction/switching losses, eq. (5)–(9),
//!   (12)–(14);
//! - [`powertrain`]: N branches plus payload and flight-controller currents, eq. (15),
//!   and the one-step update of §III.A;
//! - [`run`](mod@run): stop conditions, trace, summary, energy breakdown and a rayon batch.
//!
//! Pure: no I/O, no allocation per step, `f64` in SI inside (and no `mul_add`: without a
//! target FMA it is a library call, ten times slower than the multiply-add it replaces);
//! inputs are rotor speeds
//! [rad/s] and shaft torques [N·m].
#![warn(missing_docs)]

pub mod battery;
pub mod error;
pub mod esc;
pub mod motor;
pub mod ocv;
pub mod params;
pub mod powertrain;
pub mod run;

pub use battery::{Battery, BatteryModel, BatteryState};
pub use error::{InputError, ParamError};
pub use esc::Branch;
pub use ocv::{Level, Ocv, OcvConfig};
pub use params::{BatteryConfig, EscConfig, LoadsConfig, MotorConfig};
pub use powertrain::{Powertrain, StepLoads, MAX_ROTORS};
pub use run::{
    run, run_batch, BlockRecord, EndReason, EnergyBreakdown, Job, Observer, RotorInputs, RowCheck,
    RunOptions, RunSummary, Runner, ScalarTrace, StepRecord, Trace,
};
