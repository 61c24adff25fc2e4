//! Integration tests of `sortie-report` through its public API, in one test binary.
//! `out_dir_exit.rs` is a binary of its own: it acts on every temporary folder of the process.

mod out_dir;
mod plots;
mod writers;
