//! End-to-end tests through the `sortie` binary, one module per command or concern,
//! in one test binary (one link instead of one per file). The tests that need the
//! recorded data sets are in `tests/recorded/`, a binary with its own harness.

#[path = "../common/mod.rs"]
mod common;

mod byte_identity;
mod calibrate_autopilot;
mod check;
mod collapse;
mod confidence;
mod deploy_k8s;
mod envelope;
mod exit_codes;
mod fleet;
mod ground_plan;
mod inspect;
mod limits;
mod mission_keys;
mod optimize;
mod optimize_wind;
mod out_safety;
mod progress;
mod simulate;
mod slurm;
mod validate;
mod validate_set;
