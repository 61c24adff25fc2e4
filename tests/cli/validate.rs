//! `sortie validate --log NEUROBEM.csv` refusals through the real binary that need no
//! recorded flight; outputs only under temp dirs. The runs on real segments are in
//! `tests/recorded/cli.rs`.

use crate::common;

use std::path::Path;

use common::{assert_input_error, sortie};

fn validate(log: &Path, vehicle: &str, out: &Path) -> std::process::Output {
    sortie(&[
        "validate",
        "--log",
        log.to_str().unwrap(),
        "--vehicle",
        vehicle,
        "--out",
        out.to_str().unwrap(),
    ])
}

#[test]
fn bad_inputs_exit_2_naming_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("val");
    // A log that does not exist.
    let missing = tmp.path().join("no_such_log.csv");
    let o = validate(&missing, "missions/vehicles/neurobem-quad.toml", &out);
    assert_input_error(&o, "no_such_log.csv", &out);
    // A log whose header is not NeuroBEM's.
    let bad = tmp.path().join("bad_log.csv");
    std::fs::write(&bad, "a,b,c\n1,2,3\n").unwrap();
    let o = validate(&bad, "missions/vehicles/neurobem-quad.toml", &out);
    assert_input_error(&o, "bad_log.csv", &out);
    // A vehicle file that is not there (with a good log) is refused by
    // `a_good_log_with_a_bad_vehicle_exits_2_naming_it` in tests/recorded/cli.rs.
}
