//! Integration tests of `sortie-planner` through its public API, in one test binary.
//! Fixtures are in `tests/fixtures/`.

mod autopilot_keys;
mod calibration_keys;
mod check;
mod check_fed;
mod check_workspace;
mod envelope;
mod kernel_paths;
mod m100_replay;
mod mission_files;
mod safe_return;
mod speed_residual;
mod vehicle_files;
