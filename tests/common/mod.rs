//! Helpers for end-to-end tests through the real `sortie` binary.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The repository root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Where the tests look for the data folder when `SORTIE_DATA_DIR` is unset:
/// `<repo>/../shared/data` (the tool itself has no default).
pub fn default_data_dir() -> PathBuf {
    root().join("../shared/data")
}

/// The recorded data sets (NeuroBEM, Matrice 100, every APC table) for the tests of
/// `tests/recorded/`: `Ok(Some(dir))` from `SORTIE_DATA_DIR`, or from
/// [`default_data_dir`] when the variable is unset and that folder exists; `Ok(None)` when
/// unset and absent (those tests are then ignored and counted once); an error naming the
/// variable and the path when it is set but not a folder (never a silent skip).
///
/// Tests anywhere else need no data folder: the shipped vehicles' APC tables are in
/// `missions/vehicles/propellers/` ([`shipped_apc_table`]).
pub fn recorded_data() -> Result<Option<PathBuf>, String> {
    match sortie_logs::configured_data_dir() {
        Err(e) => Err(e.to_string()),
        Ok(Some(dir)) => Ok(Some(dir)),
        Ok(None) => {
            let dir = default_data_dir();
            Ok(dir.is_dir().then_some(dir))
        }
    }
}

/// A shipped APC table, e.g. `shipped_apc_table("PER3_5x37E-3.dat")`, by absolute path
/// (for vehicle files a test writes elsewhere).
pub fn shipped_apc_table(name: &str) -> PathBuf {
    root().join("missions/vehicles/propellers").join(name)
}

/// Runs `sortie` with `args` from the repository root.
pub fn sortie(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_sortie"))
        .args(args)
        .current_dir(root())
        .output()
        .expect("the sortie binary runs")
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

pub fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// Asserts exit code 2, a message naming `needle`, no panic, and no results folder.
pub fn assert_input_error(o: &Output, needle: &str, out: &Path) {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(2), "stderr: {err}");
    assert!(err.contains(needle), "expected {needle:?} in: {err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(!out.exists(), "no half-written {}", out.display());
    if let Some(parent) = out.parent() {
        if let Ok(entries) = std::fs::read_dir(parent) {
            for e in entries.flatten() {
                let name = e.file_name().to_string_lossy().into_owned();
                assert!(!name.contains(".tmp-"), "leftover temporary folder {name}");
            }
        }
    }
}

pub fn read_json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

/// The recorded data folder for a test outside `tests/recorded/` that needs a real log for
/// its second half (its first half, a refusal, runs everywhere). A `SORTIE_DATA_DIR` set to
/// a missing folder fails the test; without any data folder the rest is skipped with a
/// `SKIP:` line (not counted in `tests/recorded/`'s total).
pub fn data_dir(test: &str) -> Option<PathBuf> {
    match recorded_data() {
        Err(e) => panic!("{test}: {e}"),
        Ok(Some(d)) => Some(d),
        Ok(None) => {
            eprintln!("SKIP: {test}: the rest needs the recorded data");
            None
        }
    }
}

/// The text of a shipped vehicle file, with its `propellers/…` table named by absolute path,
/// for a modified copy that a test writes elsewhere.
pub fn shipped_vehicle_text(name: &str) -> String {
    let vdir = root().join("missions/vehicles");
    let text = std::fs::read_to_string(vdir.join(name)).unwrap();
    text.replace(
        "apc_table = \"propellers/",
        &format!("apc_table = \"{}/", vdir.join("propellers").display()),
    )
}

/// Every file of a folder (not recursive), sorted by name, with its bytes: for comparing
/// two results folders byte for byte (the manifest included).
pub fn listing(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            (
                e.file_name().to_string_lossy().into_owned(),
                std::fs::read(e.path()).unwrap(),
            )
        })
        .collect();
    v.sort();
    v
}
