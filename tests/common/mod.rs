//! Helpers for end-to-end tests through the real `sortie` binary.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The repository root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The data folder (`SORTIE_DATA_DIR`, default `<repo>/../shared/data`), or `None` with a
/// printed `SKIP:` line when it is absent.
pub fn data_dir(test: &str) -> Option<PathBuf> {
    let d = std::env::var_os("SORTIE_DATA_DIR")
        .filter(|v| !v.is_empty())
        .map(PathBuf::from)
        .unwrap_or_else(|| root().join("../shared/data"));
    if d.is_dir() {
        Some(d)
    } else {
        eprintln!("SKIP: {test}: SORTIE_DATA_DIR not found ({})", d.display());
        None
    }
}

/// Whether the APC table the rotor model is calibrated to is in the data folder; prints a
/// `SKIP:` line when it is not.
pub fn apc_available() -> bool {
    data_dir("APC table").is_some_and(|d| {
        let ok = d.join("apc_propellers/PER3_5x37E-3.dat").is_file();
        if !ok {
            eprintln!("SKIP: APC table not found under {}", d.display());
        }
        ok
    })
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
