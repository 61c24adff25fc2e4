//! Every test that needs the recorded data sets of the data folder (NeuroBEM flights,
//! Matrice 100 flights, the APC tables sortie does not ship, the PX4 ULog flights), in
//! one binary with its own harness (`harness = false`, libtest-mimic) so that the skip is
//! said once.
//!
//! The data folder is `$SORTIE_DATA_DIR`, or `<repo>/../shared/data` when the variable is
//! unset (CI sets it). When it is absent every test here is reported `ignored` with the
//! reason, and one `SKIP:` line after the run gives the count. A `SORTIE_DATA_DIR` that is
//! set but not a folder is no skip: every test fails, naming the variable and the path.
//!
//! Tests that need only the APC tables the vehicles use run everywhere else, on the copies
//! shipped in `missions/vehicles/propellers/`.

#[path = "../common/mod.rs"]
mod common;

use std::path::Path;
use std::process::ExitCode;

use libtest_mimic::{Arguments, Completion, Failed, Trial};

/// A test of this binary: its name and its body, given the data folder.
pub type Test = (&'static str, fn(&Path));

/// `pub const TESTS: &[Test]` of a module, listing its test functions.
macro_rules! trials {
    ($($f:ident),* $(,)?) => {
        /// The tests of this module.
        pub const TESTS: &[crate::Test] = &[$((stringify!($f), $f)),*];
    };
}
pub(crate) use trials;

mod apc;
mod calibrate;
mod calibrate_neurobem;
mod cli;
mod m100;
mod neurobem;
mod neurobem_voltage;
mod plans;
mod ulog;
mod validate_log;

fn main() -> ExitCode {
    let args = Arguments::from_args();
    let data = common::recorded_data();
    if let Ok(Some(dir)) = &data {
        // The binary under test sees the folder the tests read (the tool has no default).
        std::env::set_var(sortie_logs::DATA_DIR_ENV, dir);
    }
    let modules: &[(&str, &[Test])] = &[
        ("apc", apc::TESTS),
        ("calibrate", calibrate::TESTS),
        ("calibrate_neurobem", calibrate_neurobem::TESTS),
        ("cli", cli::TESTS),
        ("m100", m100::TESTS),
        ("neurobem", neurobem::TESTS),
        ("neurobem_voltage", neurobem_voltage::TESTS),
        ("plans", plans::TESTS),
        ("ulog", ulog::TESTS),
        ("validate_log", validate_log::TESTS),
    ];
    let mut trials = Vec::new();
    for &(module, tests) in modules {
        for &(name, body) in tests {
            let data = data.clone();
            trials.push(Trial::ignorable_test(
                format!("{module}::{name}"),
                move || match data {
                    Ok(Some(dir)) => {
                        body(&dir);
                        Ok(Completion::Completed)
                    }
                    Ok(None) => Ok(Completion::ignored_with("needs the recorded data")),
                    Err(e) => Err(Failed::from(e)),
                },
            ));
        }
    }
    let conclusion = libtest_mimic::run(&args, trials);
    if let Ok(None) = data {
        if conclusion.num_ignored > 0 {
            println!(
                "SKIP: {} tests need the recorded data in SORTIE_DATA_DIR (unset; {} not found) — skipped",
                conclusion.num_ignored,
                common::default_data_dir().display()
            );
        }
    }
    conclusion.exit_code()
}
