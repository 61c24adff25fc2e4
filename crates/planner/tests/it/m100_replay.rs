//! The datasheet-only Matrice 100 vehicle file `m100.toml` loads with the planner's
//! loader. Its replay on the recorded flights (and the bound actually reached) is in
//! `tests/recorded/m100.rs` (root package).

use std::path::PathBuf;

fn vehicle() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../missions/vehicles/m100.toml")
}

#[test]
fn m100_vehicle_file_loads_with_the_existing_loader() {
    let vehicle = vehicle();
    let v = sortie_planner::vehicle::Vehicle::load(&vehicle).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(v.file.rotors, 4);
    assert_eq!(v.powertrain.battery.params.cells_series, 6);
    assert!((v.powertrain.battery.params.capacity_as - 4.5 * 3600.0).abs() < 1e-6);
    // 6 × 4.20 V full, 6 × 3.27 V empty.
    assert!((v.powertrain.battery.ocv.eval(1.0) - 25.2).abs() < 1e-9);
    assert!((v.powertrain.battery.ocv.eval(0.0) - 19.62).abs() < 1e-9);
}
