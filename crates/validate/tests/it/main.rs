//! Integration tests of `sortie-validate` through its public API, in one test binary.

mod m100_preflight;
mod validate_neurobem;
