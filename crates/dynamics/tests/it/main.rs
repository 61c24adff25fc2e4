//! Integration tests of `sortie-dynamics` through its public API, in one test binary.

mod flatness;
mod flatness_mixer;
mod rotor_calibration;
mod rotor_lanes;
mod rotor_model;
