//! Progress bars go to stderr only when it is a terminal: with stderr a pipe (as here),
//! a run prints its normal messages and nothing else, and its results are the same bytes
//! as the library's (the bars are drawn by the CLI from the observer's counts).

use crate::common;

use common::{sortie, stderr, stdout};

/// No bar, no cursor movement, no stage name of a bar on stderr.
fn assert_no_bar(err: &str) {
    for bad in [
        "\r",
        "\u{1b}[",
        "eta ",
        "samples  ",
        "SCP iterations",
        "sweep",
        "endurance (",
    ] {
        assert!(!err.contains(bad), "{bad:?} on stderr: {err:?}");
    }
}

#[test]
fn check_endurance_and_optimize_print_no_bar_when_stderr_is_a_pipe() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("e");
    let o = sortie(&[
        "check",
        "missions/figure8.toml",
        "--endurance",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert_eq!(stderr(&o), "", "check prints nothing on stderr");
    assert!(stdout(&o).contains("results in"));

    let out = tmp.path().join("o");
    let o = sortie(&[
        "optimize",
        "missions/figure8.toml",
        "--grid",
        "120",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(
        o.status.code() == Some(0) || o.status.code() == Some(1),
        "{}",
        stderr(&o)
    );
    assert_eq!(stderr(&o), "", "optimize prints nothing on stderr");
}

#[test]
fn fleet_prints_only_its_timing_line_on_stderr() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("f");
    let o = sortie(&[
        "fleet",
        "missions/fleet-electrical.toml",
        "--out",
        out.to_str().unwrap(),
        "--threads",
        "2",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let err = stderr(&o);
    assert_no_bar(&err);
    let lines: Vec<&str> = err
        .lines()
        .filter(|l| !l.starts_with("warning: "))
        .collect();
    assert_eq!(lines.len(), 1, "{err}");
    assert!(lines[0].starts_with("timing: "), "{err}");
}
