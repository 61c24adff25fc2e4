//! `[calibration]` in vehicle files: absent → no interval (`None`); a table loads, its
//! errors sorted, and the interval is the prediction scaled by the error quantiles;
//! bad values and unknown keys are refused naming the file and the key or line.

use std::path::{Path, PathBuf};

use sortie_planner::vehicle::{CalibrationMethod, LoadError, Vehicle};

fn vehicles() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../missions/vehicles")
}

/// The shipped datasheet Matrice 100 with `extra` appended, in `dir`.
fn with_extra(dir: &Path, extra: &str) -> PathBuf {
    let good = std::fs::read_to_string(vehicles().join("m100.toml")).unwrap();
    let p = dir.join("v.toml");
    std::fs::write(&p, format!("{good}\n{extra}\n")).unwrap();
    p
}

#[test]
fn shipped_datasheet_vehicles_have_no_calibration() {
    for name in ["quad-4s2p.toml", "paper-quad.toml", "m100.toml"] {
        let v = Vehicle::load(&vehicles().join(name)).unwrap();
        assert!(v.calibration.is_none(), "{name}");
    }
}

#[test]
fn a_calibration_table_loads_and_gives_its_interval() {
    let dir = tempfile::tempdir().unwrap();
    // Eleven errors: h = 12 · 0.05 = 0.6 → clamped to the smallest; h = 12 · 0.75 = 9
    // → x₍₉₎ for the one-sided 75 % bound.
    let p = with_extra(
        dir.path(),
        "[calibration]\nmethod = \"k-fold:5\"\nflights = 12\nsource = \"test\"\n\
         preflight_charge_error_rel = [0.05, -0.1, 0.0, 0.1, -0.05, 0.02, 0.03, -0.02, 0.2, 0.07, -0.3]\n",
    );
    let v = Vehicle::load(&p).unwrap_or_else(|e| panic!("{e}"));
    let c = v.calibration.as_ref().unwrap();
    assert_eq!(c.method, CalibrationMethod::KFold { k: 5 });
    assert_eq!(c.flights, 12);
    assert_eq!(c.preflight_charge_error_rel[0], -0.3);
    assert_eq!(c.preflight_charge_error_rel[10], 0.2);
    // sorted: −0.3 −0.1 −0.05 −0.02 0 0.02 0.03 0.05 0.07 0.1 0.2 → x₍₉₎ = 0.07.
    let u = c.preflight_upper(3.0, 0.75).unwrap();
    assert!((u.upper_ah - 3.21).abs() < 1e-12, "{u:?}");
    let i = c.preflight_interval(3.0, 0.9).unwrap();
    assert!(i.clamped);
    assert!((i.lower_ah.unwrap() - 2.1).abs() < 1e-12 && (i.upper_ah - 3.6).abs() < 1e-12);
}

#[test]
fn bad_calibration_tables_are_refused_naming_the_file_and_key() {
    let dir = tempfile::tempdir().unwrap();
    for (extra, want) in [
        (
            "[calibration]\nmethod = \"loo\"\nflights = 5\npreflight_charge_error_rel = [0.0, 0.1, 0.2, 0.3, 0.4]",
            "calibration.method",
        ),
        (
            "[calibration]\nmethod = \"leave-one-flight-out\"\nflights = 5\npreflight_charge_error_rel = [0.0, 0.1, -1.5, 0.3, 0.4]",
            "calibration.preflight_charge_error_rel[2]",
        ),
        (
            "[calibration]\nmethod = \"leave-one-flight-out\"\nflights = 3\npreflight_charge_error_rel = [0.0, 0.1, 0.2, 0.3, 0.4]",
            "calibration.flights",
        ),
    ] {
        let p = with_extra(dir.path(), extra);
        let e = Vehicle::load(&p).unwrap_err();
        assert!(matches!(e, LoadError::Param { .. }), "{e}");
        let msg = e.to_string();
        assert!(msg.contains("v.toml") && msg.contains(want), "{msg}");
    }
    let p = with_extra(
        dir.path(),
        "[calibration]\nmethod = \"leave-one-flight-out\"\nflights = 5\npreflight_charge_error_rel = [0.0, 0.1, 0.2, 0.3, 0.4]\nbogus = 1",
    );
    let msg = Vehicle::load(&p).unwrap_err().to_string();
    assert!(msg.contains("v.toml:") && msg.contains("bogus"), "{msg}");
}
