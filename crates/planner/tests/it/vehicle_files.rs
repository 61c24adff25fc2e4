//! The shipped vehicle files load, match Table I, and bad ones are refused with the
//! file and the line or field.

use std::path::{Path, PathBuf};

use sortie_dynamics::mixer::AeroMoment;
use sortie_planner::vehicle::{FlightVehicle, LoadError, Vehicle};

fn vehicles() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../missions/vehicles")
}

#[test]
fn paper_quad_is_table_one() {
    let v = Vehicle::load(&vehicles().join("paper-quad.toml")).unwrap();
    let pt = &v.powertrain;
    let b = &pt.battery.params;
    assert_eq!((b.cells_series, b.cells_parallel), (4, 2));
    assert_eq!(b.capacity_as, 4000.0 * 3.6);
    assert_eq!(
        (b.r0_ohm, b.rs_ohm, b.cs_f, b.rl_ohm, b.cl_f),
        (0.020, 0.010, 2500.0, 0.010, 7400.0)
    );
    assert_eq!(b.v_nominal_v, 14.8);
    assert_eq!(pt.motor.kf_a_per_nm, 272.2);
    assert_eq!(pt.motor.rm_ohm, 0.05);
    assert_eq!(pt.esc.r_on_ohm, 0.0036);
    assert!((pt.esc.half_tsw_f - 0.5 * 87e-9 * 16e3).abs() < 1e-18);
    assert_eq!(pt.i_aux_a, 0.0);
    assert_eq!(v.file.mass_kg, 0.752);
    // OCV at SoC 0 is 4 × 2.7 V.
    assert!((pt.battery.ocv.eval(0.0) - 10.8).abs() < 1e-12);
    assert!(!pt.battery.ocv.is_monotone());
}

#[test]
fn quad_4s2p_has_a_monotone_measured_ocv() {
    let v = Vehicle::load(&vehicles().join("quad-4s2p.toml")).unwrap();
    let ocv = &v.powertrain.battery.ocv;
    assert!(ocv.is_monotone());
    assert!((ocv.eval(1.0) - 4.0 * 4.163).abs() < 1e-9);
    assert!((ocv.eval(0.5) - 4.0 * 3.6615).abs() < 0.01);
    assert_eq!(v.powertrain.battery.params.v_cutoff_v, Some(4.0 * 3.3));
}

fn load_text(text: &str) -> LoadError {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("v.toml");
    std::fs::write(&p, text).unwrap();
    Vehicle::load(&p).unwrap_err()
}

#[test]
fn bad_vehicle_files_are_refused_with_file_and_line_or_field() {
    let good = std::fs::read_to_string(vehicles().join("paper-quad.toml")).unwrap();
    // Negative capacity: a field error.
    let e = load_text(&good.replace("capacity_mah = 4000.0", "capacity_mah = -4000.0"));
    assert!(e.to_string().contains("battery.capacity_mah"), "{e}");
    // The non-monotone polynomial without its opt-in.
    let e = load_text(&good.replace("allow_non_monotone = true", ""));
    assert!(
        e.to_string().contains("battery.ocv") && e.to_string().contains("allow_non_monotone"),
        "{e}"
    );
    // K_F that disagrees with K_V.
    let e = load_text(&good.replace("kf_a_per_nm = 272.2", "kf_a_per_nm = 250.0"));
    assert!(e.to_string().contains("motor.kf_a_per_nm"), "{e}");
    // Syntax error: reported with its line.
    let e = load_text(&good.replace("r0_ohm = 0.020", "r0_ohm = = 0.020"));
    let line = good.lines().position(|l| l.starts_with("r0_ohm")).unwrap() + 1;
    match &e {
        LoadError::Syntax { line: l, .. } => assert_eq!(*l, line, "{e}"),
        other => panic!("expected a syntax error, got {other}"),
    }
    // Unknown key, wrong type, missing key.
    let e = load_text(&good.replace("r0_ohm = 0.020", "r0_ohm = 0.020\nr9_ohm = 1.0"));
    assert!(
        matches!(e, LoadError::Syntax { .. }) && e.to_string().contains("r9_ohm"),
        "{e}"
    );
    let e = load_text(&good.replace("r0_ohm = 0.020", "r0_ohm = \"low\""));
    assert!(matches!(e, LoadError::Syntax { .. }), "{e}");
    let e = load_text(&good.replace("r0_ohm = 0.020", ""));
    assert!(e.to_string().contains("r0_ohm"), "{e}");
    // SoC outside [0, 1].
    let e = load_text(&good.replace("soc_initial = 1.0", "soc_initial = 1.5"));
    assert!(e.to_string().contains("battery.soc_initial"), "{e}");
}

/// The aerodynamic-moment keys beyond `nm_per_m_s`/`offset_nm` default to zero: the
/// shipped planning vehicles have none, the NeuroBEM vehicle has all of them; a
/// non-finite one is refused naming `airframe.aero_moment`.
#[test]
fn aero_moment_keys_default_to_zero_and_are_validated() {
    for name in ["quad-4s2p.toml", "m100.toml"] {
        let v = FlightVehicle::load(&vehicles().join(name)).unwrap();
        assert_eq!(v.aero_moment, AeroMoment::NONE, "{name}");
    }
    let nb = FlightVehicle::load(&vehicles().join("neurobem-quad.toml")).unwrap();
    let am = nb.aero_moment;
    assert!(am.nm_per_n_m_s.iter().flatten().any(|v| *v != 0.0));
    assert!(am.nm_per_m2_s2.iter().flatten().any(|v| *v != 0.0));
    assert!(am.nm_per_n.iter().any(|v| *v != 0.0));
    let text = std::fs::read_to_string(vehicles().join("neurobem-quad.toml")).unwrap();
    let bad = text.replace("nm_per_n = [", "nm_per_n = [nan, ");
    let bad = bad.replacen("nm_per_n = [nan, -0.000061, ", "nm_per_n = [nan, ", 1);
    assert!(bad.contains("nm_per_n = [nan, "), "test edit did not apply");
    let table = vehicles().join("propellers/PER3_5x37E-3.dat");
    let bad = bad.replace(
        "apc_table = \"propellers/PER3_5x37E-3.dat\"",
        &format!("apc_table = {:?}", table.display().to_string()),
    );
    assert!(bad.contains("apc_table = \"/"), "test edit did not apply");
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("v.toml");
    std::fs::write(&p, bad).unwrap();
    let e = FlightVehicle::load(&p).unwrap_err();
    assert!(e.to_string().contains("airframe.aero_moment"), "{e}");
}

/// `propeller.rotor_inertia_kg_m2` defaults to 0 (the shipped planning vehicles), is the
/// NeuroBEM vehicle's assumed 4.1e-6 kg·m², and a negative or non-finite one is refused
/// naming the key.
#[test]
fn rotor_inertia_defaults_to_zero_and_is_validated() {
    for name in ["quad-4s2p.toml", "m100.toml"] {
        let v = FlightVehicle::load(&vehicles().join(name)).unwrap();
        assert_eq!(v.rotor_inertia_kg_m2, 0.0, "{name}");
    }
    let nb = FlightVehicle::load(&vehicles().join("neurobem-quad.toml")).unwrap();
    assert_eq!(nb.rotor_inertia_kg_m2, 4.1e-6);
    let good = std::fs::read_to_string(vehicles().join("paper-quad.toml")).unwrap();
    for bad in ["-1e-6", "nan", "inf"] {
        let text = good.replace(
            "blades = 3",
            &format!("blades = 3\nrotor_inertia_kg_m2 = {bad}"),
        );
        assert!(
            text.contains("rotor_inertia_kg_m2"),
            "test edit did not apply"
        );
        let e = load_text(&text);
        assert!(
            e.to_string().contains("propeller.rotor_inertia_kg_m2"),
            "{bad}: {e}"
        );
    }
}
