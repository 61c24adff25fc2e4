//! Integration tests of `sortie-profile` through its public API, in one test binary.

mod profile_scp;
mod profile_time_optimal;
