//! Documented limits (exit 2 with the limit in the message), the long hover that stops
//! where the battery is done, and `--timeseries-every N`.

use crate::common;

use std::path::{Path, PathBuf};

use common::{assert_input_error, read_json, sortie, stderr};

/// A mission file in `dir` that flies the shipped 4S2P quad (absolute vehicle path).
fn write_mission(dir: &Path, name: &str, body: &str) -> PathBuf {
    let v = common::root().join("missions/vehicles/quad-4s2p.toml");
    let p = dir.join(name);
    std::fs::write(
        &p,
        format!("vehicle = {:?}\n{body}", v.display().to_string()),
    )
    .unwrap();
    p
}

fn check(mission: &Path, out: &Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec![
        "check",
        mission.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    sortie(&args)
}

/// The CSV's lines (header first).
fn lines(p: &Path) -> Vec<String> {
    std::fs::read_to_string(p)
        .unwrap()
        .lines()
        .map(str::to_owned)
        .collect()
}

#[test]
fn a_grid_beyond_the_limit_is_refused_with_the_limit() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("res");
    let o = sortie(&[
        "optimize",
        "missions/figure8.toml",
        "--out",
        out.to_str().unwrap(),
        "--grid",
        "20001",
    ]);
    assert_input_error(&o, "20000", &out);
    assert!(stderr(&o).contains("--grid 20001"), "{}", stderr(&o));
}

#[test]
fn a_plan_beyond_48_h_is_refused_with_the_limit() {
    let tmp = tempfile::tempdir().unwrap();
    let m = write_mission(
        tmp.path(),
        "long.toml",
        "waypoints = [[0.0, 0.0, 2.0]]\nhover_s = 172900.0\n",
    );
    let out = tmp.path().join("res");
    let o = check(&m, &out, &[]);
    assert_input_error(&o, "172800 s", &out);
    let err = stderr(&o);
    assert!(
        err.contains("long.toml") && err.contains("hover_s"),
        "{err}"
    );
    // Just inside the limit the plan is accepted (and stops where the battery does).
    let m = write_mission(
        tmp.path(),
        "ok.toml",
        "waypoints = [[0.0, 0.0, 2.0]]\nhover_s = 172000.0\n",
    );
    let o = check(&m, &out, &[]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
}

#[test]
fn timeseries_every_zero_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("res");
    let o = sortie(&[
        "check",
        "missions/hover-5min.toml",
        "--out",
        out.to_str().unwrap(),
        "--timeseries-every",
        "0",
    ]);
    assert_input_error(&o, "--timeseries-every 0", &out);
}

/// A 100 000 s hover ends where the pack does: the same flight, bit for bit, as a hover
/// that lasts just beyond that point (evaluated whole), with the columns of the flown
/// part only.
#[test]
fn a_100000_s_hover_stops_where_the_battery_is_done() {
    let tmp = tempfile::tempdir().unwrap();
    let long = write_mission(
        tmp.path(),
        "long.toml",
        "waypoints = [[0.0, 0.0, 2.0]]\nhover_s = 100000.0\n",
    );
    let out_long = tmp.path().join("long");
    let o = check(&long, &out_long, &[]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let s = read_json(&out_long.join("summary.json"));
    let end = s["run"]["end_reason"].as_str().unwrap().to_owned();
    assert!(
        ["soc_floor", "voltage_collapse"].contains(&end.as_str()),
        "{end}"
    );
    let t_end = s["flight_time_s"].as_f64().unwrap();
    assert!(t_end > 300.0 && t_end < 5000.0, "{t_end}");
    assert_eq!(s["mission_time_s"].as_f64().unwrap(), 100000.0);
    let v: Vec<&str> = s["violations"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v["constraint"].as_str().unwrap())
        .collect();
    assert!(v.contains(&"mission_complete"), "{v:?}");

    // The same hover, 100 s longer than the flight: short enough to be flown whole.
    let short = write_mission(
        tmp.path(),
        "short.toml",
        &format!(
            "waypoints = [[0.0, 0.0, 2.0]]\nhover_s = {}\n",
            (t_end + 100.0).round()
        ),
    );
    let out_short = tmp.path().join("short");
    let o = check(&short, &out_short, &[]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let r = read_json(&out_short.join("summary.json"));
    // `laps` is the share of the plan flown, and the two plans differ in length.
    let (mut run_long, mut run_short) = (s["run"].clone(), r["run"].clone());
    run_long["laps"] = serde_json::Value::Null;
    run_short["laps"] = serde_json::Value::Null;
    assert_eq!(run_long, run_short, "the electrical runs differ");
    for k in [
        "flight_time_s",
        "charge_ah",
        "energy_wh",
        "v_b_min_v",
        "soc_end",
    ] {
        assert_eq!(s[k], r[k], "{k}");
    }
    assert_eq!(
        std::fs::read(out_long.join("timeseries.csv")).unwrap(),
        std::fs::read(out_short.join("timeseries.csv")).unwrap()
    );
    // Closed form: ran to the SoC floor at 0, the charge drawn is the pack's initial
    // charge (to one step's worth); a voltage collapse ends it earlier.
    let cap_ah = 4.0; // quad-4s2p.toml: capacity_mah = 4000 (pack), soc_initial = 1
    let q = s["charge_ah"].as_f64().unwrap();
    if end == "soc_floor" {
        assert!((q - cap_ah).abs() < 0.01 * cap_ah, "{q} Ah vs {cap_ah} Ah");
    } else {
        assert!(q < cap_ah, "{q}");
    }
}

#[test]
fn timeseries_every_n_keeps_rows_0_n_2n_and_the_last() {
    let tmp = tempfile::tempdir().unwrap();
    let m = common::root().join("missions/figure8.toml");
    let run = |name: &str, extra: &[&str]| {
        let out = tmp.path().join(name);
        let o = check(&m, &out, extra);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        out
    };
    let all = run("all", &[]);
    let one = run("one", &["--timeseries-every", "1"]);
    let ten = run("ten", &["--timeseries-every", "10"]);
    let ts = |d: &Path| std::fs::read(d.join("timeseries.csv")).unwrap();
    assert_eq!(ts(&all), ts(&one), "N = 1 writes the default bytes");
    for d in [&one, &ten] {
        assert_eq!(
            std::fs::read(all.join("summary.json")).unwrap(),
            std::fs::read(d.join("summary.json")).unwrap(),
            "the summary does not depend on N"
        );
    }
    let full = lines(&all.join("timeseries.csv"));
    let thin = lines(&ten.join("timeseries.csv"));
    let rows = full.len() - 1;
    let mut want = vec![full[0].clone()];
    want.extend((0..rows).step_by(10).map(|k| full[k + 1].clone()));
    if (rows - 1) % 10 != 0 {
        want.push(full[rows].clone());
    }
    assert!(rows > 100);
    assert_eq!(thin.len(), want.len());
    assert_eq!(thin, want);
}
