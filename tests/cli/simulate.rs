//! `sortie simulate` end to end: outputs, refusals with exit 2, no half-written folder.

use crate::common;

use common::*;

const VEHICLE: &str = "missions/vehicles/quad-4s2p.toml";
const INPUTS: &str = "missions/inputs/hover-climb-60s.csv";

#[test]
fn simulate_writes_timeseries_summary_and_plots() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("sim");
    let o = sortie(&[
        "simulate",
        "--vehicle",
        VEHICLE,
        "--inputs",
        INPUTS,
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    for f in [
        "timeseries.csv",
        "summary.json",
        "current.png",
        "current.svg",
        "voltage.png",
        "voltage.svg",
        "soc.png",
        "soc.svg",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let s = read_json(&out.join("summary.json"));
    for k in [
        "flight_time_s",
        "i_b_max_a",
        "i_b_mean_a",
        "charge_ah",
        "energy_wh",
        "v_b_min_v",
        "end_reason",
        "saturated_steps",
        "breakdown",
    ] {
        assert!(s.get(k).is_some(), "summary lacks {k}");
    }
    assert_eq!(s["end_reason"], "inputs_exhausted");
    assert_eq!(s["flight_time_s"].as_f64().unwrap(), 60.0);
    // Independent check of the charge: the trapezoid-free sum Σ I_B·Δt over the CSV.
    let text = std::fs::read_to_string(out.join("timeseries.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    for col in [
        "t_s", "soc", "v_b", "i_b", "v_oc", "v_s", "v_l", "duty_1", "duty_4", "i_eps_1", "i_eps_4",
    ] {
        assert!(header.contains(&col), "missing column {col}");
    }
    let ib = header.iter().position(|h| *h == "i_b").unwrap();
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 3000);
    let charge: f64 = rows.iter().map(|r| r[ib] * 0.02).sum::<f64>() / 3600.0;
    let reported = s["charge_ah"].as_f64().unwrap();
    assert!(
        (charge - reported).abs() < 1e-9 * reported,
        "{charge} vs {reported}"
    );
    // Hover of a 0.752 kg quad on this pack draws roughly 9–11 A.
    let mean = s["i_b_mean_a"].as_f64().unwrap();
    assert!((8.0..12.0).contains(&mean), "{mean}");
}

#[test]
fn simulate_is_deterministic_and_repeat_runs_to_empty() {
    let tmp = tempfile::tempdir().unwrap();
    let a = tmp.path().join("a");
    let b = tmp.path().join("b");
    for out in [&a, &b] {
        let o = sortie(&[
            "simulate",
            "--vehicle",
            VEHICLE,
            "--inputs",
            INPUTS,
            "--battery",
            "constant",
            "--repeat-until-empty",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    for f in ["summary.json", "timeseries.csv", "soc.svg", "current.png"] {
        assert_eq!(
            std::fs::read(a.join(f)).unwrap(),
            std::fs::read(b.join(f)).unwrap(),
            "{f} differs"
        );
    }
    let s = read_json(&a.join("summary.json"));
    // The vehicle's cut-off does not apply to a constant 14.8 V: the pack empties.
    assert_eq!(s["end_reason"], "soc_floor");
    assert!(s["laps"].as_f64().unwrap() > 10.0);
    assert_eq!(s["v_b_min_v"].as_f64().unwrap(), 14.8);
}

fn write(dir: &std::path::Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.to_str().unwrap().to_string()
}

#[test]
fn bad_inputs_exit_2_naming_file_and_line() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("never");
    let o_str = out.to_str().unwrap();
    let h = "t_s,rpm_1,rpm_2,rpm_3,rpm_4,torque_nm_1,torque_nm_2,torque_nm_3,torque_nm_4\n";
    let row = |t: f64| format!("{t},9000,9000,9000,9000,0.02,0.02,0.02,0.02\n");
    let cases = [
        ("nonuniform.csv", format!("{h}{}{}{}", row(0.0), row(0.01), row(0.03)), "nonuniform.csv:4"),
        ("missing.csv", "t_s,rpm_1,rpm_2,rpm_3,torque_nm_1,torque_nm_2,torque_nm_3,torque_nm_4\n0,1,1,1,0,0,0,0\n".to_string(), "rpm_4"),
        ("short.csv", format!("{h}{}0.01,9000,9000\n", row(0.0)), "short.csv:3"),
        ("nan.csv", format!("{h}{}0.01,9000,NaN,9000,9000,0.02,0.02,0.02,0.02\n", row(0.0)), "nan.csv:3"),
        ("word.csv", format!("{h}{}0.01,9000,fast,9000,9000,0.02,0.02,0.02,0.02\n", row(0.0)), "word.csv:3"),
        ("negative.csv", format!("{h}{}0.01,9000,9000,9000,9000,0.02,-0.02,0.02,0.02\n", row(0.0)), "negative.csv:3"),
        ("backwards.csv", format!("{h}{}{}", row(0.1), row(0.0)), "backwards.csv:3"),
        ("extra.csv", "t_s,rpm_1,rpm_2,rpm_3,rpm_4,rpm_5,torque_nm_1,torque_nm_2,torque_nm_3,torque_nm_4\n".to_string(), "rpm_5"),
        ("empty.csv", h.to_string(), "no data rows"),
    ];
    for (name, text, needle) in cases {
        let p = write(tmp.path(), name, &text);
        let o = sortie(&[
            "simulate",
            "--vehicle",
            VEHICLE,
            "--inputs",
            &p,
            "--out",
            o_str,
        ]);
        assert_input_error(&o, needle, &out);
    }
    // A missing inputs file and a missing vehicle file.
    let o = sortie(&[
        "simulate",
        "--vehicle",
        VEHICLE,
        "--inputs",
        "no/such.csv",
        "--out",
        o_str,
    ]);
    assert_input_error(&o, "no/such.csv", &out);
    let o = sortie(&[
        "simulate",
        "--vehicle",
        "no/such.toml",
        "--inputs",
        INPUTS,
        "--out",
        o_str,
    ]);
    assert_input_error(&o, "no/such.toml", &out);
}

#[test]
fn bad_vehicles_exit_2_naming_the_field() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("never");
    let good = std::fs::read_to_string(root().join(VEHICLE)).unwrap();
    let cases = [
        (
            "capacity_mah = 4000.0",
            "capacity_mah = -4000.0",
            "battery.capacity_mah",
        ),
        ("r0_ohm = 0.020", "r0_ohm = 0.0", "battery.r0_ohm"),
        ("cs_f = 2500.0", "cs_f = -1.0", "battery.cs_f"),
        (
            "soc_initial = 1.0",
            "soc_initial = 1.2",
            "battery.soc_initial",
        ),
        (
            "kf_a_per_nm = 272.2",
            "kf_a_per_nm = 260.0",
            "motor.kf_a_per_nm",
        ),
        ("v = [2.7470, 3.1079", "v = [2.7470, 2.1079", "battery.ocv"),
        ("r0_ohm = 0.020", "r0_ohm = [0.020", "v.toml:"),
    ];
    for (from, to, needle) in cases {
        assert!(good.contains(from), "{from}");
        let p = write(tmp.path(), "v.toml", &good.replace(from, to));
        let o = sortie(&[
            "simulate",
            "--vehicle",
            &p,
            "--inputs",
            INPUTS,
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_input_error(&o, needle, &out);
    }
}
