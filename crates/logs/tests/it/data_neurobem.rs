//! Tests of the NeuroBEM log reader: synthetic fixtures and broken variants. The six
//! real segments are read by `tests/recorded/neurobem.rs` (root package).

use std::path::{Path, PathBuf};

use approx::assert_relative_eq;
use sortie_logs::neurobem::NeuroBemLog;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

fn check_small(log: &NeuroBemLog) {
    assert_eq!(log.len(), 10);
    assert_relative_eq!(log.dt, 0.0025, max_relative = 1e-9);
    assert_eq!(log.t[0], 10.0);
    assert_eq!(log.t[9], 10.0225);
    assert_relative_eq!(log.duration_s(), 0.0225, max_relative = 1e-9);
    assert_eq!(log.ang_acc[0], [0.01, 0.02, 0.03]);
    assert_eq!(log.ang_vel[1], [0.041, 0.051, 0.061]);
    assert_eq!(log.quat[2], [0.0, 0.0, 0.02, 1.0]);
    assert_eq!(log.quat_wxyz(2), [1.0, 0.0, 0.0, 0.02]);
    assert_eq!(log.acc_body[3], [0.113, 0.123, 9.81]);
    assert_eq!(log.vel_body[0], [0.14, 0.15, 0.16]);
    assert_eq!(log.pos[0], [0.17, 0.18, 0.19]);
    assert_eq!(log.mot_rad_s[4], [1104.0, 1114.0, 1124.0, 1134.0]);
    assert_eq!(log.dmot_rad_s2[0], [0.24, 0.25, 0.26, 0.27]);
    assert_relative_eq!(log.vbat_v[0], 16.2, max_relative = 1e-12);
    assert_relative_eq!(log.vbat_v[9], 16.11, max_relative = 1e-12);
    assert_relative_eq!(
        log.mot_rpm(0)[0],
        1100.0 * 60.0 / (2.0 * std::f64::consts::PI),
        max_relative = 1e-12
    );
}

#[test]
fn small_fixture_parses() {
    let log = NeuroBemLog::read(fixture("neurobem_small.csv")).expect("parse");
    check_small(&log);
    assert_eq!(log.extra_names, vec!["pred force z", "resid force z"]);
    let f = log.extra_column("pred force z").expect("column");
    assert_eq!(f.len(), 10);
    assert_relative_eq!(f[1], 7.37);
    assert!(log.extra_column("nope").is_none());
}

#[test]
fn processed_29_columns_in_another_order_parse_by_name() {
    let log = NeuroBemLog::read(fixture("neurobem_processed_reordered.csv")).expect("parse");
    check_small(&log);
    assert!(log.extra_names.is_empty());
}

fn expect_err(name: &str, line: usize, needle: &str) {
    let path = fixture(name);
    let e = NeuroBemLog::read(&path).expect_err("must be refused");
    assert_eq!(e.line, Some(line), "{e}");
    assert_eq!(e.file, path);
    let s = e.to_string();
    assert!(
        s.starts_with(&format!("{}:{line}: ", path.display())),
        "{s}"
    );
    assert!(s.contains(needle), "`{s}` lacks `{needle}`");
}

#[test]
fn broken_fixtures_are_refused_with_line() {
    expect_err("neurobem_truncated.csv", 11, "expected 31 fields, found 17");
    expect_err(
        "neurobem_missing_column.csv",
        1,
        "missing required column(s): `mot 3`",
    );
    expect_err("neurobem_time_gap.csv", 8, "non-uniform time step");
    expect_err("neurobem_time_gap.csv", 8, "gap");
    expect_err("neurobem_time_backwards.csv", 6, "time not increasing");
    expect_err(
        "neurobem_header_only.csv",
        2,
        "expected at least 2 data rows, found 0",
    );
}

#[test]
fn bad_values_are_refused_with_line_and_column() {
    let text = std::fs::read_to_string(fixture("neurobem_small.csv")).expect("fixture");
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    // Non-finite value on line 5 in column 23 (`mot 3`).
    let orig = lines[4].clone();
    let mut f: Vec<&str> = orig.split(',').collect();
    f[22] = "nan";
    lines[4] = f.join(",");
    let e = NeuroBemLog::parse(&lines.join("\n"), "x.csv").expect_err("nan");
    assert_eq!(
        e.to_string(),
        "x.csv:5: column 23 (`mot 3`): non-finite value `nan`"
    );
    f[22] = "inf";
    lines[4] = f.join(",");
    let e = NeuroBemLog::parse(&lines.join("\n"), "x.csv").expect_err("inf");
    assert!(e
        .to_string()
        .starts_with("x.csv:5: column 23 (`mot 3`): non-finite"));
    f[22] = "1.2.3";
    lines[4] = f.join(",");
    let e = NeuroBemLog::parse(&lines.join("\n"), "x.csv").expect_err("garbage");
    assert_eq!(
        e.to_string(),
        "x.csv:5: column 23 (`mot 3`): expected a number, found `1.2.3`"
    );
    // Blank line in the middle, and an empty file.
    let mut l2: Vec<String> = text.lines().map(str::to_string).collect();
    l2.insert(4, String::new());
    let e = NeuroBemLog::parse(&l2.join("\n"), "x.csv").expect_err("blank");
    assert_eq!(e.line, Some(5));
    let e = NeuroBemLog::parse("", "x.csv").expect_err("empty");
    assert_eq!(e.line, Some(1));
    // Trailing blank lines and CRLF are fine.
    let crlf = text.replace('\n', "\r\n") + "\r\n\r\n";
    check_small(&NeuroBemLog::parse(&crlf, "x.csv").expect("crlf"));
}
