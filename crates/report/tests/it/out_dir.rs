use std::fs;

use std::path::Path;

use sortie_report::{check_output_target, OutputDir, ReportError, MANIFEST, MARKER};

fn entries(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[test]
fn dropped_without_commit_leaves_nothing() {
    let root = tempfile::tempdir().unwrap();
    let final_path = root.path().join("results");
    {
        let out = OutputDir::create(&final_path).unwrap();
        assert!(out.path().is_dir());
        assert_ne!(out.path(), final_path);
        assert_eq!(out.path().parent(), Some(root.path()));
        fs::write(out.join("a.csv"), "x\n1\n").unwrap();
        fs::create_dir(out.join("sub")).unwrap();
        fs::write(out.join("sub/b.txt"), "b").unwrap();
    }
    assert!(
        entries(root.path()).is_empty(),
        "{:?}",
        entries(root.path())
    );
}

#[test]
fn commit_creates_missing_parents_and_folder() {
    let root = tempfile::tempdir().unwrap();
    let final_path = root.path().join("deep/er/results");
    let out = OutputDir::create(&final_path).unwrap();
    fs::write(out.join("a.csv"), "x\n").unwrap();
    let p = out.commit().unwrap();
    assert_eq!(p, final_path);
    assert_eq!(entries(&final_path), [MANIFEST, "a.csv"]);
    assert_eq!(entries(&root.path().join("deep/er")), ["results"]);
}

/// Commits a folder holding `files` (relative paths; parents created) and returns it.
fn sortie_results(final_path: &Path, files: &[&str]) -> std::path::PathBuf {
    let out = OutputDir::create(final_path).unwrap();
    for f in files {
        let p = out.join(f);
        fs::create_dir_all(p.parent().unwrap()).unwrap();
        fs::write(p, f.as_bytes()).unwrap();
    }
    out.commit().unwrap()
}

fn manifest(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&fs::read_to_string(dir.join(MANIFEST)).unwrap()).unwrap()
}

#[test]
fn commit_writes_a_manifest_of_every_entry_and_no_marker() {
    let root = tempfile::tempdir().unwrap();
    let final_path = root.path().join("results");
    sortie_results(&final_path, &["b.csv", "a.json", "sub/c.txt"]);
    let m = manifest(&final_path);
    assert_eq!(m["tool"], "sortie");
    assert_eq!(m["version"], env!("CARGO_PKG_VERSION"));
    assert_eq!(
        m["files"],
        serde_json::json!(["a.json", "b.csv", "sub/", "sub/c.txt"])
    );
    assert_eq!(entries(&final_path), [MANIFEST, "a.json", "b.csv", "sub"]);
    assert!(!final_path.join(MARKER).exists());
}

#[test]
fn commit_replaces_its_own_earlier_results() {
    let root = tempfile::tempdir().unwrap();
    let final_path = root.path().join("results");
    sortie_results(&final_path, &["old.csv", "old_sub/b.txt"]);
    // The user may delete some of sortie's files: still sortie's folder.
    fs::remove_file(final_path.join("old.csv")).unwrap();

    let out = OutputDir::create(&final_path).unwrap();
    fs::write(out.join("new.csv"), "new").unwrap();
    // The old results are untouched until commit.
    assert_eq!(entries(&final_path), [MANIFEST, "old_sub"]);
    out.commit().unwrap();

    assert_eq!(entries(&final_path), [MANIFEST, "new.csv"]);
    assert_eq!(
        fs::read_to_string(final_path.join("new.csv")).unwrap(),
        "new"
    );
    // No temporary or moved-aside siblings remain.
    assert_eq!(entries(root.path()), ["results"]);
}

#[test]
fn an_empty_folder_is_replaced() {
    let root = tempfile::tempdir().unwrap();
    let final_path = root.path().join("results");
    fs::create_dir(&final_path).unwrap();
    sortie_results(&final_path, &["a.csv"]);
    assert_eq!(entries(&final_path), [MANIFEST, "a.csv"]);
    assert_eq!(entries(root.path()), ["results"]);
}

/// Asserts that `err` is a refusal naming `path` and `needle`.
fn assert_refused(err: ReportError, path: &Path, needle: &str) {
    let msg = err.to_string();
    assert!(
        matches!(err, ReportError::OutputRefused { .. }),
        "not a refusal: {msg}"
    );
    assert!(msg.contains(&path.display().to_string()), "{msg}");
    assert!(msg.contains(needle), "expected {needle:?} in: {msg}");
    assert!(msg.contains("choose another --out"), "{msg}");
}

#[test]
fn a_folder_sortie_did_not_write_is_refused_and_kept_byte_for_byte() {
    let root = tempfile::tempdir().unwrap();
    let final_path = root.path().join("thesis");
    fs::create_dir_all(final_path.join("figures")).unwrap();
    let bytes: Vec<u8> = (0..=255u8).cycle().take(10_000).collect();
    fs::write(final_path.join("thesis.tex"), &bytes).unwrap();
    fs::write(final_path.join("figures/f1.pdf"), b"%PDF").unwrap();

    assert_refused(
        check_output_target(&final_path).unwrap_err(),
        &final_path,
        "first entry: `figures`",
    );
    assert_refused(
        OutputDir::create(&final_path).unwrap_err(),
        &final_path,
        "first entry: `figures`",
    );
    assert_eq!(fs::read(final_path.join("thesis.tex")).unwrap(), bytes);
    assert_eq!(
        fs::read(final_path.join("figures/f1.pdf")).unwrap(),
        b"%PDF"
    );
    assert_eq!(entries(root.path()), ["thesis"]);
}

#[test]
fn a_file_added_to_sorties_results_is_refused() {
    let root = tempfile::tempdir().unwrap();
    let final_path = root.path().join("results");
    sortie_results(&final_path, &["a.csv", "sub/b.csv"]);
    fs::write(final_path.join("sub/notes.txt"), "mine").unwrap();
    assert_refused(
        OutputDir::create(&final_path).unwrap_err(),
        &final_path,
        "`sub/notes.txt` is not in its",
    );
    assert_eq!(
        fs::read_to_string(final_path.join("sub/notes.txt")).unwrap(),
        "mine"
    );
    // A folder added counts too.
    fs::remove_file(final_path.join("sub/notes.txt")).unwrap();
    fs::create_dir(final_path.join("drafts")).unwrap();
    assert_refused(
        OutputDir::create(&final_path).unwrap_err(),
        &final_path,
        "`drafts/`",
    );
    assert_eq!(entries(root.path()), ["results"]);
}

#[test]
fn a_manifest_of_another_tool_or_garbage_is_refused() {
    let root = tempfile::tempdir().unwrap();
    let final_path = root.path().join("results");
    fs::create_dir(&final_path).unwrap();
    fs::write(
        final_path.join(MANIFEST),
        r#"{"tool":"other","version":"1","command":"x","files":[]}"#,
    )
    .unwrap();
    assert_refused(
        OutputDir::create(&final_path).unwrap_err(),
        &final_path,
        "names the tool \"other\"",
    );
    fs::write(final_path.join(MANIFEST), "not json").unwrap();
    assert_refused(
        OutputDir::create(&final_path).unwrap_err(),
        &final_path,
        "is not one sortie writes",
    );
    assert_eq!(entries(&final_path), [MANIFEST]);
}

#[cfg(unix)]
#[test]
fn a_symbolic_link_is_refused_even_to_an_empty_folder() {
    let root = tempfile::tempdir().unwrap();
    let target = root.path().join("elsewhere");
    fs::create_dir(&target).unwrap();
    let link = root.path().join("results");
    std::os::unix::fs::symlink(&target, &link).unwrap();
    assert_refused(
        OutputDir::create(&link).unwrap_err(),
        &link,
        "symbolic link",
    );
    assert!(fs::symlink_metadata(&link)
        .unwrap()
        .file_type()
        .is_symlink());
    assert!(entries(&target).is_empty());
}

#[test]
fn commit_checks_again_what_appeared_during_the_run() {
    let root = tempfile::tempdir().unwrap();
    // Absent at create, a user's folder at commit.
    let final_path = root.path().join("results");
    let out = OutputDir::create(&final_path).unwrap();
    fs::write(out.join("a.csv"), "new").unwrap();
    fs::create_dir(&final_path).unwrap();
    fs::write(final_path.join("mine.txt"), "mine").unwrap();
    assert_refused(out.commit().unwrap_err(), &final_path, "`mine.txt`");
    assert_eq!(entries(&final_path), ["mine.txt"]);
    assert_eq!(
        entries(root.path()),
        ["results"],
        "temporary folder removed"
    );

    // Sortie's results at create, a file added by the user before commit.
    let other = root.path().join("other");
    sortie_results(&other, &["a.csv"]);
    let out = OutputDir::create(&other).unwrap();
    fs::write(other.join("added.txt"), "mine").unwrap();
    assert_refused(out.commit().unwrap_err(), &other, "`added.txt`");
    assert_eq!(entries(&other), [MANIFEST, "a.csv", "added.txt"]);
    assert_eq!(entries(root.path()), ["other", "results"]);
}

/// The PID of a process that has exited (spawned and reaped here).
fn dead_pid() -> u32 {
    let mut child = std::process::Command::new("true").spawn().unwrap();
    let pid = child.id();
    child.wait().unwrap();
    pid
}

#[test]
fn leftovers_of_a_killed_run_into_the_same_folder_are_removed_and_nothing_else() {
    let root = tempfile::tempdir().unwrap();
    let dead = dead_pid();
    let mk = |name: &str, marker: bool| {
        let d = root.path().join(name);
        fs::create_dir(&d).unwrap();
        fs::write(d.join("part.csv"), "x").unwrap();
        if marker {
            fs::write(d.join(MARKER), "").unwrap();
        }
    };
    let ours_dead = format!(".results.tmp-{dead}-0");
    let no_marker = format!(".results.tmp-{dead}-1");
    let other_name = format!(".other.tmp-{dead}-0");
    let longer_name = format!(".results2.tmp-{dead}-0");
    // PID 1 always exists.
    let alive = ".results.tmp-1-0".to_string();
    mk(&ours_dead, true);
    mk(&no_marker, false);
    mk(&other_name, true);
    mk(&longer_name, true);
    mk(&alive, true);
    // A moved-aside folder of sortie's results (a manifest listing what is in it).
    let aside = format!(".results.old-{dead}-0");
    sortie_results(&root.path().join("src"), &["part.csv"]);
    fs::rename(root.path().join("src"), root.path().join(&aside)).unwrap();
    // The same, but with a user's file in it.
    let aside_foreign = format!(".results.old-{dead}-1");
    sortie_results(&root.path().join("src"), &["part.csv"]);
    fs::write(root.path().join("src/mine.txt"), "mine").unwrap();
    fs::rename(root.path().join("src"), root.path().join(&aside_foreign)).unwrap();

    sortie_results(&root.path().join("results"), &["a.csv"]);

    let mut expected = vec![
        alive,
        other_name,
        aside_foreign,
        no_marker,
        longer_name,
        "results".to_string(),
    ];
    expected.sort();
    assert_eq!(entries(root.path()), expected);
}

#[test]
fn two_dirs_for_the_same_target_do_not_collide() {
    let root = tempfile::tempdir().unwrap();
    let final_path = root.path().join("results");
    let a = OutputDir::create(&final_path).unwrap();
    let b = OutputDir::create(&final_path).unwrap();
    assert_ne!(a.path(), b.path());
    fs::write(a.join("who"), "a").unwrap();
    fs::write(b.join("who"), "b").unwrap();
    a.commit().unwrap();
    b.commit().unwrap();
    assert_eq!(fs::read_to_string(final_path.join("who")).unwrap(), "b");
    assert_eq!(entries(root.path()), ["results"]);
}

#[test]
fn refuses_to_replace_a_file() {
    let root = tempfile::tempdir().unwrap();
    let final_path = root.path().join("results");
    fs::write(&final_path, "i am a file").unwrap();
    let err = OutputDir::create(&final_path).unwrap_err().to_string();
    assert!(
        err.contains("not a folder") && err.contains("results"),
        "{err}"
    );
    assert_eq!(fs::read_to_string(&final_path).unwrap(), "i am a file");
    assert_eq!(entries(root.path()), ["results"]);
}

#[test]
fn rejects_paths_without_a_folder_name() {
    assert!(OutputDir::create("/").is_err());
    assert!(OutputDir::create("..").is_err());
}
