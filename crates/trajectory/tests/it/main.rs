//! Integration tests of `sortie-trajectory` through its public API, in one test binary.

mod trajectory;
