//! `sortie validate-set` refusals through the binary (the shipped `m100.toml` and its
//! shipped APC table; no recorded flight needed). The run on copies of real Matrice 100
//! logs is in `tests/recorded/cli.rs`.

use crate::common;

use common::{assert_input_error, sortie};

#[test]
fn validate_set_refuses_bad_inputs_with_exit_2_and_no_results() {
    let tmp = tempfile::tempdir().unwrap();
    let empty = tmp.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    let out = tmp.path().join("out");
    let o = sortie(&[
        "validate-set",
        empty.to_str().unwrap(),
        "--vehicle",
        "missions/vehicles/m100.toml",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_input_error(&o, "no .csv or .csv.gz logs", &out);
    let bad = tmp.path().join("bad.toml");
    std::fs::write(&bad, "name = \"x\"\nrotors = 4\nmass_kg = -1.0\n").unwrap();
    let o = sortie(&[
        "validate-set",
        empty.to_str().unwrap(),
        "--vehicle",
        bad.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_input_error(&o, "bad.toml", &out);
}
