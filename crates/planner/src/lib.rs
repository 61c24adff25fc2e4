//! # sortie-planner
//!
//! Vehicles and missions, minimum-snap trajectories, differential flatness, the
//! momentum-theory rotor model, speed profiles and the feasibility verdict; the data
//! readers (APC propeller tables, NeuroBEM logs, Matrice 100 delivery logs) the rotor
//! model is tied to, and the replay of a Matrice 100 flight ([`m100_replay`]).
#![warn(missing_docs)]

pub mod atmosphere;
pub mod check;
pub mod data;
pub mod envelope;
pub mod flatness;
pub mod fleet;
mod lanes;
pub mod linalg;
pub mod m100_replay;
pub mod mission;
pub mod mixer;
pub mod profile;
pub mod progress;
pub mod replay;
pub mod rotor;
pub mod simd;
pub mod speed_residual;
pub mod toml_file;
pub mod trajectory;
pub mod validate;
pub mod vehicle;
