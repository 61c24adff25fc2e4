//! The learned rotor-speed residual of `missions/vehicles/neurobem-quad.toml`
//! (`[validation] speed_residual`, `speed_residual`).
//!
//! - Its evaluation here against the fitting code's own (scikit-learn's) outputs for the
//!   check rows the file carries: an independent implementation of the same networks.
//! - Issue 4's bar on the real flights: `rotor_speed_rmse_rel` ≤ 5 % on the HELD-OUT
//!   second half of every stored NeuroBEM segment (the residual, like the vehicle file's
//!   coefficients, was fitted on the first halves only): `tests/recorded/neurobem.rs`
//!   (root package), on the recorded flights.
//! - Refusals at load, naming the file and the field.

use std::path::{Path, PathBuf};

use sortie_planner::speed_residual::{SpeedResidual, N_INPUTS};
use sortie_planner::vehicle::FlightVehicle;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn residual_file() -> PathBuf {
    root().join("missions/vehicles/neurobem-quad.speed-residual.json")
}

#[test]
fn shipped_residual_matches_the_fitting_codes_outputs() {
    let r = SpeedResidual::load(&residual_file()).expect("residual file");
    assert_eq!(r.members(), 5);
    // 5 × (38·32 + 32 + 32·32 + 32 + 32·4 + 4).
    assert_eq!(
        r.parameters(),
        5 * (N_INPUTS * 32 + 32 + 32 * 32 + 32 + 32 * 4 + 4)
    );
    assert!(r.check_rows().len() >= 8);
    let mut largest = 0.0_f64;
    for (x, want) in r.check_rows() {
        let got = r.modes_rad_s(x);
        for a in 0..4 {
            assert!(
                (got[a] - want[a]).abs() <= 1e-9 * (1.0 + want[a].abs()),
                "mode {a}: {} against scikit-learn's {}",
                got[a],
                want[a]
            );
            largest = largest.max(want[a].abs());
        }
    }
    // The rows are real corrections, not zeros (tens of rad/s on 1 500 rad/s rotors).
    assert!(largest > 5.0, "largest check output {largest} rad/s");
}

#[test]
fn bad_residual_references_are_refused_naming_the_file_and_field() {
    let tmp = tempfile::tempdir().unwrap();
    let src = std::fs::read_to_string(root().join("missions/vehicles/neurobem-quad.toml"))
        .unwrap()
        // The shipped APC table by an absolute path, so the copy finds it.
        .replace(
            "apc_table = \"propellers/PER3_5x37E-3.dat\"",
            &format!(
                "apc_table = {:?}",
                root()
                    .join("missions/vehicles/propellers/PER3_5x37E-3.dat")
                    .display()
                    .to_string()
            ),
        );
    assert!(src.contains("apc_table = \"/"), "test edit did not apply");
    let write = |name: &str, text: &str| {
        let p = tmp.path().join(name);
        std::fs::write(&p, text).unwrap();
        p
    };
    // A residual file that is not there.
    let p = write(
        "v1.toml",
        &src.replace("neurobem-quad.speed-residual.json", "gone.json"),
    );
    let e = FlightVehicle::load(&p).unwrap_err().to_string();
    assert!(
        e.contains("v1.toml") && e.contains("validation.speed_residual") && e.contains("gone.json"),
        "{e}"
    );
    // A residual file cut short: the error names it and the line.
    let full = std::fs::read_to_string(residual_file()).unwrap();
    write("cut.json", &full[..full.len() / 2]);
    let p = write(
        "v2.toml",
        &src.replace("neurobem-quad.speed-residual.json", "cut.json"),
    );
    let e = FlightVehicle::load(&p).unwrap_err().to_string();
    assert!(e.contains("cut.json:1:"), "{e}");
    // A residual whose first layer does not take the 38 features.
    let narrow = full.replacen("\"weights\":[[", "\"weights\":[[0.0,", 1);
    write("narrow.json", &narrow);
    let p = write(
        "v3.toml",
        &src.replace("neurobem-quad.speed-residual.json", "narrow.json"),
    );
    let e = FlightVehicle::load(&p).unwrap_err().to_string();
    assert!(
        e.contains("narrow.json")
            && e.contains("members[0].layers[0].weights")
            && e.contains("expected 38"),
        "{e}"
    );
    // An unknown key in [validation].
    let p = write(
        "v4.toml",
        &src.replace("speed_residual =", "speed_residuals ="),
    );
    let e = FlightVehicle::load(&p).unwrap_err().to_string();
    assert!(
        e.contains("v4.toml") && e.contains("speed_residuals"),
        "{e}"
    );
}
