//! `remove_temporaries_for_exit` acts on every live temporary folder of the process, so
//! it has a test binary of its own (no other test's folders in flight).

use std::fs;

use sortie_report::{remove_temporaries_for_exit, OutputDir, MARKER};

#[test]
fn the_exit_cleanup_removes_live_temporaries_and_only_those() {
    let root = tempfile::tempdir().unwrap();
    let a = OutputDir::create(root.path().join("a")).unwrap();
    let b = OutputDir::create(root.path().join("b")).unwrap();
    fs::create_dir(a.join("sub")).unwrap();
    fs::write(a.join("sub/x.csv"), "x").unwrap();
    assert!(a.join(MARKER).is_file() && b.join(MARKER).is_file());
    // Earlier results and a user's file next to them stay.
    fs::write(root.path().join("notes.txt"), "mine").unwrap();
    let done = OutputDir::create(root.path().join("done")).unwrap();
    let done = done.commit().unwrap();
    {
        let _held = remove_temporaries_for_exit();
        assert!(!a.path().exists());
        assert!(!b.path().exists());
    }
    assert!(done.is_dir());
    let mut names: Vec<String> = fs::read_dir(root.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names, ["done", "notes.txt"]);
    drop((a, b)); // dropping after the cleanup is harmless
}
