//! # sortie-planner
//!
//! Vehicles and missions, minimum-snap trajectories, differential flatness, the
//! momentum-theory rotor model, speed profiles and the feasibility verdict; the data
//! readers (APC propeller tables, NeuroBEM logs, Matrice 100 delivery logs) the rotor
//! model is tied to, and the replay of a Matrice 100 flight (`sortie_validate::m100_replay`); the point
//! of no return along a checked mission ([`safe_return`]).
#![warn(missing_docs)]

pub mod along_path;
pub mod check;
pub mod envelope;
pub mod ground_plan;
pub mod mission;
pub mod progress;
pub mod safe_return;
pub mod speed_residual;
pub mod toml_file;
pub mod vehicle;
