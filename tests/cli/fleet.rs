//! `sortie fleet` and `sortie fleet-merge` end to end, through the real binary.

use crate::common;

use std::fs;
use std::path::{Path, PathBuf};
use std::process::Output;

use common::{listing, sortie};

fn missions() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("missions")
}

/// A small mission study on the shipped survey and delivery missions (coarse Δt keeps
/// the debug-build test quick), in `dir`.
fn mission_study(dir: &Path, extra_top: &str, extra_params: &str) -> PathBuf {
    let m = missions();
    let text = format!(
        r#"name = "small-missions"
vehicle = {:?}
missions = [{:?}, {:?}]
samples = 7
seed = 3
evaluate = "check"
dt_s = 0.25
{extra_top}
[parameters]
capacity_fade = {{ dist = "uniform", min = 0.0, max = 0.4 }}
wind_speed_mps = {{ dist = "uniform", min = 0.0, max = 10.0 }}
wind_from_deg = {{ dist = "uniform", min = 0, max = 360 }}
payload_kg = {{ dist = "uniform", min = 0.0, max = 0.3 }}
{extra_params}
"#,
        m.join("vehicles/quad-4s2p.toml").display().to_string(),
        m.join("survey.toml").display().to_string(),
        m.join("delivery.toml").display().to_string(),
    );
    let p = dir.join("small-missions.toml");
    fs::write(&p, text).unwrap();
    p
}

/// A small study on the shipped inputs file (60 s laps), in `dir`.
fn small_study(dir: &Path, extra: &str) -> PathBuf {
    let m = missions();
    let text = format!(
        r#"name = "small"
vehicle = {:?}
samples = 13
seed = 11
evaluate = "electrical"
max_time_s = 240
[workload]
kind = "inputs"
mode = "endurance"
file = {:?}
laps = 3
[parameters]
capacity_fade = {{ dist = "uniform", min = 0.0, max = 0.95 }}
r_growth = {{ dist = "normal", mean = 1.5, sd = 0.5, min = 1.0, max = 4.0 }}
wind_from_deg = {{ dist = "uniform", min = 0, max = 360 }}
{extra}
"#,
        m.join("vehicles/quad-4s2p.toml").display().to_string(),
        m.join("inputs/hover-climb-60s.csv").display().to_string(),
    );
    let p = dir.join("small.toml");
    fs::write(&p, text).unwrap();
    p
}

fn ok(o: &Output) {
    assert!(
        o.status.success(),
        "exit {:?}\nstdout: {}\nstderr: {}",
        o.status.code(),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn whole_run_equals_merged_shards_and_thread_count_does_not_matter() {
    let tmp = tempfile::tempdir().unwrap();
    let study = small_study(tmp.path(), "");
    let s = study.to_str().unwrap();
    let t = |n: &str| tmp.path().join(n).to_string_lossy().into_owned();
    let o = sortie(&["fleet", s, "--out", &t("w1"), "--threads", "1"]);
    ok(&o);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("`wind_from_deg`") && stderr.contains("not applied"),
        "{stderr}"
    );
    assert!(
        !stderr.contains('\r'),
        "no progress bar when stderr is not a terminal"
    );
    ok(&sortie(&["fleet", s, "--out", &t("w2"), "--threads", "2"]));
    for k in 1..=3 {
        ok(&sortie(&[
            "fleet",
            s,
            "--out",
            &t(&format!("s{k}")),
            "--shard",
            &format!("{k}/3"),
        ]));
    }
    ok(&sortie(&[
        "fleet-merge",
        &t("s2"),
        &t("s3"),
        &t("s1"),
        "--out",
        &t("m"),
    ]));
    let w1 = listing(&tmp.path().join("w1"));
    assert_eq!(
        w1,
        listing(&tmp.path().join("w2")),
        "1 and 2 threads differ"
    );
    let m = listing(&tmp.path().join("m"));
    assert_eq!(
        w1.iter().map(|f| &f.0).collect::<Vec<_>>(),
        m.iter().map(|f| &f.0).collect::<Vec<_>>()
    );
    for ((name, a), (_, b)) in w1.iter().zip(&m) {
        assert!(a == b, "{name}: whole run and merge differ");
    }
    let summary: serde_json::Value =
        serde_json::from_slice(&fs::read(tmp.path().join("w1/summary.json")).unwrap()).unwrap();
    assert_eq!(summary["rows"], 13);
    let lo = summary["feasible"]["ci95_lo"].as_f64().unwrap();
    let hi = summary["feasible"]["ci95_hi"].as_f64().unwrap();
    let f = summary["feasible"]["fraction"].as_f64().unwrap();
    assert!(lo <= f && f <= hi);
    let csv = fs::read_to_string(tmp.path().join("w1/samples.csv")).unwrap();
    assert!(csv.starts_with(
        "sample,capacity_fade,r_growth,wind_from_deg,mission,feasible,flight_time_s,charge_ah,\
         v_b_min_v,soc_end,laps,end_reason,failed\n"
    ));
    assert_eq!(csv.lines().count(), 14);
}

#[test]
fn bad_study_files_exit_2_naming_the_field() {
    let tmp = tempfile::tempdir().unwrap();
    let cases = [
        ("r_growth_bad = 1", "parameters.r_growth_bad"),
        (
            "payload_kg = { dist = \"normal\", mean = 0.1, sd = -1, min = 0, max = 1 }",
            "parameters.payload_kg.sd",
        ),
        (
            "soc_initial = { dist = \"uniform\", min = 0.9, max = 0.5 }",
            "parameters.soc_initial.min",
        ),
        (
            "i_aux_a = { dist = \"lognormal\" }",
            "parameters.i_aux_a.dist",
        ),
    ];
    for (extra, field) in cases {
        let study = small_study(tmp.path(), extra);
        let out = tmp.path().join("out");
        let o = sortie(&[
            "fleet",
            study.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{extra}: {err}");
        assert!(err.contains(&format!("`{field}`")), "{extra}: {err}");
        assert!(err.contains("small.toml"), "{err}");
        assert!(!out.exists());
    }
    let study = small_study(tmp.path(), "");
    let text = fs::read_to_string(&study)
        .unwrap()
        .replace("samples = 13", "samples = 0");
    fs::write(&study, text).unwrap();
    let o = sortie(&["fleet", study.to_str().unwrap(), "--out", "/nonexistent/x"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("`samples`"));
    let study = small_study(tmp.path(), "");
    let o = sortie(&[
        "fleet",
        study.to_str().unwrap(),
        "--out",
        "x",
        "--shard",
        "4/3",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--shard"));
}

#[test]
fn merge_with_a_missing_shard_exits_2() {
    let tmp = tempfile::tempdir().unwrap();
    let study = small_study(tmp.path(), "");
    let s1 = tmp.path().join("s1");
    ok(&sortie(&[
        "fleet",
        study.to_str().unwrap(),
        "--out",
        s1.to_str().unwrap(),
        "--shard",
        "1/2",
    ]));
    let m = tmp.path().join("m");
    let o = sortie(&[
        "fleet-merge",
        s1.to_str().unwrap(),
        "--out",
        m.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("shard 2/2 is missing"));
    assert!(!m.exists());
}

#[test]
fn the_demo_study_runs() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("demo");
    // One shard of eight keeps the debug-build test quick; the study is the shipped one.
    ok(&sortie(&[
        "fleet",
        missions().join("fleet-demo.toml").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--shard",
        "1/8",
    ]));
    let summary: serde_json::Value =
        serde_json::from_slice(&fs::read(out.join("summary.json")).unwrap()).unwrap();
    assert!(summary["rows"].as_u64().unwrap() > 10);
    assert!(out.join("flight_time_hist.png").exists());
    assert!(out.join("samples.parquet").exists());
}

/// Runs `study` whole on 1 and 2 threads and as `n` shards merged; asserts identical
/// folders and returns the whole run's folder.
fn assert_deterministic(tmp: &Path, study: &Path, n: u32) -> PathBuf {
    let s = study.to_str().unwrap();
    let t = |name: &str| tmp.join(name).to_string_lossy().into_owned();
    ok(&sortie(&["fleet", s, "--out", &t("w1"), "--threads", "1"]));
    ok(&sortie(&["fleet", s, "--out", &t("w2"), "--threads", "2"]));
    let mut shards = Vec::new();
    for k in (1..=n).rev() {
        ok(&sortie(&[
            "fleet",
            s,
            "--out",
            &t(&format!("s{k}")),
            "--shard",
            &format!("{k}/{n}"),
            "--threads",
            "2",
        ]));
        shards.push(t(&format!("s{k}")));
    }
    let mut args = vec!["fleet-merge".to_string()];
    args.extend(shards);
    args.extend(["--out".to_string(), t("m")]);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    ok(&sortie(&args));
    let w1 = listing(&tmp.join("w1"));
    assert_eq!(w1, listing(&tmp.join("w2")), "1 and 2 threads differ");
    let m = listing(&tmp.join("m"));
    assert_eq!(
        w1.iter().map(|f| &f.0).collect::<Vec<_>>(),
        m.iter().map(|f| &f.0).collect::<Vec<_>>()
    );
    for ((name, a), (_, b)) in w1.iter().zip(&m) {
        assert!(a == b, "{name}: whole run and merge differ");
    }
    tmp.join("w1")
}

#[test]
fn mission_study_is_deterministic_across_threads_and_shards() {
    let tmp = tempfile::tempdir().unwrap();
    let study = mission_study(tmp.path(), "", "");
    let dir = assert_deterministic(tmp.path(), &study, 3);
    let csv = fs::read_to_string(dir.join("samples.csv")).unwrap();
    let rows: Vec<Vec<&str>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    assert_eq!(rows.len(), 7);
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    for (i, r) in rows.iter().enumerate() {
        let want = if i % 2 == 0 {
            "survey.toml"
        } else {
            "delivery.toml"
        };
        assert_eq!(r[col("mission")], want);
        let feasible = r[col("feasible")] == "true";
        assert_eq!(feasible, r[col("failed")] == "none", "{r:?}");
    }
    let summary: serde_json::Value =
        serde_json::from_slice(&fs::read(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["study"]["evaluate"], "check");
    assert_eq!(summary["by_mission"]["survey.toml"]["of"], 4);
    assert_eq!(summary["by_mission"]["delivery.toml"]["of"], 3);
    // Every declared parameter is applied by the mission evaluator.
    for p in summary["study"]["parameters"].as_array().unwrap() {
        assert!(p["not_applied"].is_null(), "{p}");
    }
}

#[test]
fn bad_mission_study_files_exit_2_naming_the_field() {
    let tmp = tempfile::tempdir().unwrap();
    let study = mission_study(tmp.path(), "", "");
    let text = fs::read_to_string(&study).unwrap();
    let cases = [
        (
            text.replace("survey.toml", "no-such-mission.toml"),
            "missions[0]",
        ),
        (
            text.replace("evaluate = \"check\"", "evaluate = \"checks\""),
            "evaluate",
        ),
        (
            text.replace(
                "evaluate = \"check\"",
                "evaluate = \"optimize\"\noptimize_grid = 1",
            ),
            "optimize_grid",
        ),
        (
            text.replace(
                "payload_kg = { dist = \"uniform\", min = 0.0, max = 0.3 }",
                "payload_kg = { dist = \"uniform\", min = 0.0 }",
            ),
            "parameters.payload_kg.max",
        ),
        (
            text.replace("max = 10.0", "max = -1.0"),
            "parameters.wind_speed_mps.max",
        ),
    ];
    for (i, (body, field)) in cases.iter().enumerate() {
        let path = tmp.path().join(format!("bad{i}.toml"));
        fs::write(&path, body).unwrap();
        let out = tmp.path().join("out");
        let o = sortie(&[
            "fleet",
            path.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "case {i}: {err}");
        assert!(err.contains(&format!("`{field}`")), "case {i}: {err}");
        assert!(err.contains(&format!("bad{i}.toml")), "case {i}: {err}");
        assert!(!err.contains("panicked"), "{err}");
        assert!(!out.exists());
    }
    assert!(String::from_utf8_lossy(
        &sortie(&[
            "fleet",
            tmp.path().join("bad2.toml").to_str().unwrap(),
            "--out",
            "x"
        ])
        .stderr
    )
    .contains("[20, 5000] grid points"));
}

#[test]
fn merge_refuses_repeated_and_foreign_shards() {
    let tmp = tempfile::tempdir().unwrap();
    let study = small_study(tmp.path(), "");
    let t = |n: &str| tmp.path().join(n).to_string_lossy().into_owned();
    let s = study.to_str().unwrap();
    ok(&sortie(&["fleet", s, "--out", &t("s1"), "--shard", "1/2"]));
    let o = sortie(&["fleet-merge", &t("s1"), &t("s1"), "--out", &t("m")]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("given twice"));
    let other = tmp.path().join("other");
    fs::create_dir(&other).unwrap();
    let text = fs::read_to_string(&study)
        .unwrap()
        .replace("seed = 11", "seed = 12");
    let o_study = other.join("small.toml");
    fs::write(&o_study, text).unwrap();
    ok(&sortie(&[
        "fleet",
        o_study.to_str().unwrap(),
        "--out",
        &t("o2"),
        "--shard",
        "2/2",
    ]));
    let o = sortie(&["fleet-merge", &t("s1"), &t("o2"), "--out", &t("m")]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("different study"));
    assert!(!tmp.path().join("m").exists());
}

#[test]
fn parquet_reads_back_with_the_csv_values() {
    use arrow_array::{Array, BooleanArray, Float64Array, Int64Array, StringArray};
    use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;

    let tmp = tempfile::tempdir().unwrap();
    let study = small_study(tmp.path(), "");
    let dir = tmp.path().join("out");
    ok(&sortie(&[
        "fleet",
        study.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
    ]));
    let csv = fs::read_to_string(dir.join("samples.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 13);
    let file = fs::File::open(dir.join("samples.parquet")).unwrap();
    let reader = ParquetRecordBatchReaderBuilder::try_new(file)
        .unwrap()
        .build()
        .unwrap();
    let mut r = 0;
    for batch in reader {
        let batch = batch.unwrap();
        let names: Vec<String> = batch
            .schema()
            .fields()
            .iter()
            .map(|f| f.name().clone())
            .collect();
        assert_eq!(names, header);
        for i in 0..batch.num_rows() {
            for (j, col) in batch.columns().iter().enumerate() {
                let cell = rows[r + i][j];
                let any = col.as_any();
                if let Some(a) = any.downcast_ref::<Int64Array>() {
                    assert_eq!(a.value(i).to_string(), cell);
                } else if let Some(a) = any.downcast_ref::<Float64Array>() {
                    assert_eq!(a.value(i), cell.parse::<f64>().unwrap(), "{}", header[j]);
                } else if let Some(a) = any.downcast_ref::<BooleanArray>() {
                    assert_eq!(a.value(i).to_string(), cell);
                } else if let Some(a) = any.downcast_ref::<StringArray>() {
                    assert_eq!(a.value(i), cell);
                } else {
                    panic!("unexpected column type {:?}", col.data_type());
                }
                assert_eq!(col.null_count(), 0);
            }
        }
        r += batch.num_rows();
    }
    assert_eq!(r, 13);
}
