//! Integration tests of `sortie-fleet` through its public API, in one test binary.

mod fleet;
mod fleet_batch;
mod progress_limits;
