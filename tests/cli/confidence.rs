//! `sortie check --confidence`: the prediction interval of a calibrated vehicle in
//! summary.json and on stdout, the verdict at the confidence, and the refusals (no
//! calibration, not a probability, an endurance run) with exit 2 and nothing written.

use crate::common;

use std::path::{Path, PathBuf};

/// quad-4s2p with a `[calibration]` of `errors` and a 15-minute hover on it (SoC end
/// ≈ 0.33 at the point prediction, reserve 0.2), in `dir`; returns the mission.
fn calibrated_hover(dir: &Path, errors: &[f64]) -> PathBuf {
    let list: Vec<String> = errors.iter().map(|e| e.to_string()).collect();
    let text = common::shipped_vehicle_text("quad-4s2p.toml");
    std::fs::write(
        dir.join("v.toml"),
        format!(
            "{text}\n[calibration]\nmethod = \"leave-one-flight-out\"\nflights = {}\n\
             source = \"cli test\"\npreflight_charge_error_rel = [{}]\n",
            errors.len(),
            list.join(", ")
        ),
    )
    .unwrap();
    let m = dir.join("hover.toml");
    std::fs::write(
        &m,
        "vehicle = \"v.toml\"\nwaypoints = [[0, 0, 2]]\nhover_s = 900.0\n",
    )
    .unwrap();
    m
}

fn check(mission: &Path, out: &Path, extra: &[&str]) -> std::process::Output {
    let (m, o) = (mission.to_str().unwrap(), out.to_str().unwrap());
    let mut args = vec!["check", m, "--out", o];
    args.extend_from_slice(extra);
    common::sortie(&args)
}

#[test]
fn a_calibrated_vehicle_reports_its_interval_and_judges_at_the_confidence() {
    let dir = tempfile::tempdir().unwrap();
    // Errors of ±2 %: the reserve holds at the default 90 %.
    let narrow: Vec<f64> = (0..10).map(|k| -0.02 + 0.004 * k as f64).collect();
    let m = calibrated_hover(dir.path(), &narrow);
    let out = dir.path().join("narrow");
    let o = check(&m, &out, &[]);
    assert_eq!(o.status.code(), Some(0), "{}", common::stderr(&o));
    let s = common::read_json(&out.join("summary.json"));
    let i = &s["prediction_interval"];
    assert_eq!(i["known"], true);
    assert_eq!(i["confidence"], 0.9);
    assert_eq!(i["errors"], 10);
    let q = s["charge_ah"].as_f64().unwrap();
    let (lo, hi) = (
        i["lower"]["charge_ah"].as_f64().unwrap(),
        i["upper"]["charge_ah"].as_f64().unwrap(),
    );
    assert!(lo < q && q < hi && hi < 1.03 * q, "{lo} {q} {hi}");
    assert!(common::stdout(&o).contains("interval 90 % prediction"));
    // Errors up to +36 %: the same point prediction, but not the reserve at 90 % …
    let wide: Vec<f64> = (0..10).map(|k| 0.04 * k as f64).collect();
    let dir2 = tempfile::tempdir().unwrap();
    let m2 = calibrated_hover(dir2.path(), &wide);
    let out2 = dir2.path().join("wide");
    let o = check(&m2, &out2, &[]);
    assert_eq!(o.status.code(), Some(1), "{}", common::stderr(&o));
    let s2 = common::read_json(&out2.join("summary.json"));
    assert_eq!(s2["feasible"], false);
    assert_eq!(s2["violations"].as_array().unwrap().len(), 0);
    assert_eq!(s2["prediction_interval"]["reserve_holds"], false);
    assert!(common::stdout(&o).starts_with("INFEASIBLE"));
    // … while at 20 % (the error quantile +4.8 %) it does.
    let out3 = dir2.path().join("wide-20");
    let o = check(&m2, &out3, &["--confidence", "0.2"]);
    assert_eq!(o.status.code(), Some(0), "{}", common::stderr(&o));
}

#[test]
fn an_uncalibrated_vehicle_says_its_interval_is_unknown() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("r");
    let o = check(&common::root().join("missions/hover-5min.toml"), &out, &[]);
    assert_eq!(o.status.code(), Some(0), "{}", common::stderr(&o));
    let s = common::read_json(&out.join("summary.json"));
    assert_eq!(s["prediction_interval"]["known"], false);
    let why = s["prediction_interval"]["reason"].as_str().unwrap();
    assert!(
        why.contains("quad-4s2p.toml") && why.contains("[calibration]"),
        "{why}"
    );
    assert!(common::stdout(&o).contains("interval unknown"));
}

#[test]
fn confidence_refusals_exit_2_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let hover = common::root().join("missions/hover-5min.toml");
    let out = dir.path().join("r");
    let o = check(&hover, &out, &["--confidence", "0.9"]);
    common::assert_input_error(
        &o,
        "quad-4s2p.toml: the vehicle file has no [calibration]",
        &out,
    );
    let m = calibrated_hover(dir.path(), &[0.0, 0.01, 0.02, 0.03, 0.04]);
    for bad in ["1.5", "0", "-0.1", "NaN"] {
        let o = check(&m, &out, &[&format!("--confidence={bad}")]);
        common::assert_input_error(&o, "expected a probability strictly between 0 and 1", &out);
    }
    let o = check(&m, &out, &["--confidence", "0.9", "--endurance"]);
    common::assert_input_error(&o, "has no prediction interval", &out);
}
