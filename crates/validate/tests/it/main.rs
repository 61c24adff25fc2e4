//! Integration tests of `sortie-validate` through its public API, in one test binary.

mod log_replay;
mod m100_preflight;
mod pack_voltage;
mod validate_neurobem;
