//! Start-up shared by the NeuroBEM study examples (`mod common;`; not an example itself).

use std::path::{Path, PathBuf};

use sortie_logs::data_dir;
use sortie_planner::vehicle::FlightVehicle;
use sortie_validate::rotor_speeds::ValidationModel;

/// The stored segments' folder (`$SORTIE_DATA_DIR/neurobem_segments`) and the chain of
/// the shipped `missions/vehicles/neurobem-quad.toml` at sea-level density
/// ([`ValidationModel::from_vehicle`]); `None`, after a `SKIP:` line, when the data folder
/// is missing.
pub fn neurobem_study() -> Result<Option<(PathBuf, ValidationModel)>, Box<dyn std::error::Error>> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let dir = data_dir(&root).join("neurobem_segments");
    if !dir.is_dir() {
        println!("SKIP: {} not found (set SORTIE_DATA_DIR)", dir.display());
        return Ok(None);
    }
    let fv = FlightVehicle::load(&root.join("missions/vehicles/neurobem-quad.toml"))?;
    Ok(Some((dir, ValidationModel::from_vehicle(&fv, 1.225)?)))
}
