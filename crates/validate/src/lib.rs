//! Validation of the planner's physics against measured flights.
//!
//! - [`rotor_speeds`]: the flatness → mixer → rotor chain fed with the logged state of the
//!   NeuroBEM flights (Bauersfeld et al., RSS 2021) and compared with the measured rotor
//!   speeds; fitting of the rotor/airframe coefficients on a training split with
//!   held-out errors.
//! - [`pack_voltage`]: the measured rotor speeds (or the chain's) through the rotor
//!   model, motor, ESC and Thévenin pack against the NeuroBEM flights' measured battery
//!   voltage, and the identification of the pack's R0, RC branches and capacity from
//!   those logs ([`pack_voltage::fit_pack_voltage`], for `sortie calibrate`).
//! - [`sortie_planner::speed_residual`]: a learned rotor-speed residual (an MLP ensemble fitted
//!   outside the project) added to that chain's predicted speeds by `sortie validate`;
//!   a vehicle file names it, so it lives beside the vehicle, not here.
#![warn(missing_docs)]

pub mod calibrate;
pub mod drag_tilt;
pub mod log_replay;
pub mod m100_replay;
pub mod pack_voltage;
pub mod replay;
pub mod rest;
pub mod rotor_speeds;
