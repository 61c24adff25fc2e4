//! Start-up shared by the NeuroBEM study examples (`mod common;`; not an example itself).
//! Each example uses part of it.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

use sortie_logs::data_dir;
use sortie_logs::neurobem::{segment_file, NeuroBemLog, STORED_SEGMENTS};
use sortie_planner::vehicle::FlightVehicle;
use sortie_validate::rotor_speeds::{Split, ValidationModel};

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

/// The six stored segments read, the shipped vehicle and its chain
/// ([`neurobem_study`]); `None`, after a `SKIP:` line, when the data folder is missing.
#[allow(clippy::type_complexity)]
pub fn neurobem_pack_study(
) -> Result<Option<(Vec<NeuroBemLog>, FlightVehicle, ValidationModel)>, Box<dyn std::error::Error>>
{
    let Some((dir, model)) = neurobem_study()? else {
        return Ok(None);
    };
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let fv = FlightVehicle::load(&root.join("missions/vehicles/neurobem-quad.toml"))?;
    let logs = STORED_SEGMENTS
        .iter()
        .map(|(id, _)| NeuroBemLog::read(segment_file(&dir, id)))
        .collect::<Result<_, _>>()?;
    Ok(Some((logs, fv, model)))
}

/// The pack-voltage studies of docs/validation.md#neurobem-pack-voltage: (a) the first
/// halves against the second; (b) three segments — one of each flight family's pair, and
/// the slow and the fastest apart — against the other three; (b′) the swap.
pub fn pack_studies() -> [(&'static str, Split); 3] {
    [
        (
            "(a) fitted on the first halves",
            Split::FirstFraction {
                train_fraction: 0.5,
            },
        ),
        (
            "(b) fitted on segments 0, 2, 4",
            Split::Logs {
                train: vec![0, 2, 4],
            },
        ),
        (
            "(b') fitted on segments 1, 3, 5",
            Split::Logs {
                train: vec![1, 3, 5],
            },
        ),
    ]
}
