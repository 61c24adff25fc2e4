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

/// A folder of PX4 or ArduPilot logs (any case of ending: `LOG_3.ULG` off a FAT card) is
/// refused with what to run instead: validate-set reads Matrice 100 CSV logs; a folder
/// with neither says only that no CSV logs are there.
#[test]
fn a_folder_of_autopilot_logs_is_pointed_to_calibrate() {
    let tmp = tempfile::tempdir().unwrap();
    let logs = tmp.path().join("logs");
    std::fs::create_dir(&logs).unwrap();
    std::fs::write(logs.join("LOG_3.ULG"), b"not read").unwrap();
    let out = tmp.path().join("out");
    let run = || {
        sortie(&[
            "validate-set",
            logs.to_str().unwrap(),
            "--vehicle",
            "missions/vehicles/m100.toml",
            "--out",
            out.to_str().unwrap(),
        ])
    };
    let o = run();
    assert_input_error(&o, "validate-set reads Matrice 100 CSV logs", &out);
    assert!(common::stderr(&o).contains("sortie calibrate"));
    std::fs::remove_file(logs.join("LOG_3.ULG")).unwrap();
    std::fs::write(logs.join("notes.txt"), b"x").unwrap();
    let o = run();
    assert_input_error(&o, "no .csv or .csv.gz logs in the folder", &out);
    assert!(!common::stderr(&o).contains("validate-set reads"));
}
