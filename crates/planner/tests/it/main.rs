//! Integration tests of `sortie-planner` through its public API, in one test binary.
//! Fixtures are in `tests/fixtures/`.

mod check;
mod check_fed;
mod check_workspace;
mod data_apc;
mod data_neurobem;
mod envelope;
mod flatness;
mod flatness_mixer;
mod fleet;
mod fleet_batch;
mod kernel_paths;
mod m100_preflight;
mod m100_reader;
mod m100_replay;
mod mission_files;
mod profile_scp;
mod profile_time_optimal;
mod progress_limits;
mod rotor_calibration;
mod rotor_lanes;
mod rotor_model;
mod speed_residual;
mod trajectory;
mod validate_neurobem;
mod vehicle_files;
