//! `sortie optimize` (and `check --profile`) end to end through the real binary;
//! outputs only under temp dirs.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn sortie(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_sortie"))
        .args(args)
        .current_dir(repo())
        .output()
        .expect("run sortie")
}

fn text(o: &Output) -> String {
    format!(
        "exit {:?}\n{}\n{}",
        o.status.code(),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

fn write_mission(dir: &Path, body: &str) -> PathBuf {
    let p = dir.join("mission.toml");
    let v = repo().join("missions/vehicles/quad-4s2p.toml");
    std::fs::write(
        &p,
        format!("vehicle = {:?}\n{body}", v.display().to_string()),
    )
    .unwrap();
    p
}

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

fn num(v: &serde_json::Value, k: &str) -> f64 {
    v[k].as_f64().unwrap_or_else(|| panic!("{k} missing: {v}"))
}

/// Column `name` of a CSV written by sortie.
fn csv_column(path: &Path, name: &str) -> Vec<f64> {
    let t = std::fs::read_to_string(path).unwrap();
    let mut lines = t.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let i = head.iter().position(|h| *h == name).unwrap();
    lines
        .map(|l| l.split(',').nth(i).unwrap().parse::<f64>().unwrap())
        .collect()
}

#[test]
fn shipped_missions_beat_the_best_constant_speed_and_hold_the_voltage() {
    let tmp = tempfile::tempdir().unwrap();
    let mut names: Vec<PathBuf> = std::fs::read_dir(repo().join("missions"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .filter(|p| {
            !p.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with("fleet-"))
        })
        .collect();
    names.sort();
    assert!(names.len() >= 6, "{names:?}");
    for m in &names {
        let stem = m.file_stem().unwrap().to_string_lossy().to_string();
        let out = tmp.path().join(&stem);
        let o = sortie(&[
            "optimize",
            m.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--grid",
            "200",
        ]);
        assert_eq!(o.status.code(), Some(0), "{stem}: {}", text(&o));
        let s = summary(&out);
        assert_eq!(s["feasible"], true, "{stem}");
        let q = num(&s, "charge_ah");
        // Full simulation of the optimized profile: V_B above the cut-off at every
        // sample (the minimum over the run) and at every grid point of profile.csv.
        let cut = num(&s, "v_cutoff_v");
        assert!(num(&s, "v_b_min_v") >= cut, "{stem}: {s}");
        for v in csv_column(&out.join("profile.csv"), "v_b") {
            assert!(v >= cut, "{stem}: V_B {v} < {cut}");
        }
        if let Some(b) = s["baseline_charge_ah"].as_f64() {
            assert!(
                q <= b * (1.0 + 1e-12),
                "{stem}: optimized {q} Ah > best constant {b} Ah"
            );
            assert!(s["baseline_speed_mps"].as_f64().unwrap() > 0.0);
            assert!(num(&s, "time_optimal_charge_ah") > 0.0);
            assert!(num(&s, "time_optimal_flight_time_s") > 0.0);
            // The time-optimal profile is the fastest of all.
            assert!(
                num(&s, "time_optimal_flight_time_s") <= num(&s, "flight_time_s") + 1e-9,
                "{stem}"
            );
        }
        assert!(num(&s, "default_charge_ah") > 0.0);
        for f in [
            "profile.csv",
            "trajectory.csv",
            "speed_profile.png",
            "speed_profile.svg",
            "current.png",
            "voltage.png",
            "scp_charge.png",
        ] {
            if f.starts_with("speed") && stem.starts_with("hover") {
                continue;
            }
            assert!(out.join(f).is_file(), "{stem}: {f}");
        }
        if stem == "delivery-far" {
            // Infeasible at its nominal speeds (check), flyable optimized.
            assert_eq!(s["default_feasible"], false);
            // check --profile flies the optimized profile and reproduces its charge.
            let chk = tmp.path().join("check-far");
            let o = sortie(&[
                "check",
                m.to_str().unwrap(),
                "--profile",
                out.join("profile.csv").to_str().unwrap(),
                "--out",
                chk.to_str().unwrap(),
            ]);
            assert_eq!(o.status.code(), Some(0), "{}", text(&o));
            let c = summary(&chk);
            let qc = num(&c, "charge_ah");
            assert!((qc - q).abs() <= 1e-3 * q, "check {qc} vs optimize {q}");
        }
    }
}

#[test]
fn trajectory_csv_is_consistent_in_time() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("f8");
    let o = sortie(&[
        "optimize",
        "missions/figure8.toml",
        "--out",
        out.to_str().unwrap(),
        "--grid",
        "150",
        "--objective",
        "time",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let s = summary(&out);
    assert_eq!(s["status"], "time_optimal");
    let tr = out.join("trajectory.csv");
    let t = csv_column(&tr, "t_s");
    let x = csv_column(&tr, "x_m");
    let vx = csv_column(&tr, "vx_mps");
    assert!((t[t.len() - 1] - num(&s, "flight_time_s")).abs() < 0.011);
    // Velocity is the derivative of position: trapezoid integration of vx gives x.
    let mut xi = x[0];
    let mut worst: f64 = 0.0;
    for k in 1..t.len() {
        xi += 0.5 * (vx[k] + vx[k - 1]) * (t[k] - t[k - 1]);
        worst = worst.max((xi - x[k]).abs());
    }
    assert!(worst < 0.05, "integrated vx departs from x by {worst} m");
    // Starts and ends at rest.
    assert!(vx[0].abs() < 1e-3 && vx[vx.len() - 1].abs() < 1e-3);
}

#[test]
fn long_straight_leg_cruises_at_the_max_range_speed() {
    use sortie_planner::vehicle::FlightVehicle;
    // The rotor model's level-flight power curve, independently of the optimizer:
    // the max-range speed minimizes P(v)/v (the tangent from the origin).
    let veh = FlightVehicle::load(&repo().join("missions/vehicles/quad-4s2p.toml")).unwrap();
    let (m, cda, rho) = (0.752, 0.01, 1.225);
    let p_over_v = |v: f64| veh.rotor.level_flight_power_w(m, cda, rho, v, 4).unwrap() / v;
    let mut v_star = 1.0;
    let mut best = f64::INFINITY;
    let mut v = 1.0;
    while v < 40.0 {
        if p_over_v(v) < best {
            best = p_over_v(v);
            v_star = v;
        }
        v += 0.01;
    }
    println!("max-range speed of the power curve: {v_star:.2} m/s");
    let tmp = tempfile::tempdir().unwrap();
    let mission = write_mission(
        tmp.path(),
        "waypoints = [[0.0, 0.0, 30.0], [3000.0, 0.0, 30.0]]\n\
         cruise_speed_mps = 10.0\n\
         [constraints]\nmax_speed_mps = 40.0\nmax_tilt_deg = 60.0\n\
         [environment]\nair_density_kg_m3 = 1.225\n",
    );
    assert!(v_star < 0.8 * 40.0, "{v_star}");
    let out = tmp.path().join("res");
    let o = sortie(&[
        "optimize",
        mission.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--grid",
        "150",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o));
    let prof = out.join("profile.csv");
    let s = csv_column(&prof, "s_m");
    let vv = csv_column(&prof, "v_mps");
    let mid: Vec<f64> = s
        .iter()
        .zip(&vv)
        .filter(|(s, _)| **s > 1000.0 && **s < 2000.0)
        .map(|(_, v)| *v)
        .collect();
    let cruise = mid.iter().sum::<f64>() / mid.len() as f64;
    println!("optimized cruise speed {cruise:.2} m/s");
    assert!(
        (cruise - v_star).abs() <= 0.05 * v_star,
        "cruise {cruise} m/s vs max-range {v_star} m/s"
    );
}

#[test]
fn a_mission_no_profile_can_fly_is_infeasible_with_the_reason() {
    let tmp = tempfile::tempdir().unwrap();
    // Beyond the pack at any speed: 8 km out and back (20 Hz to keep the test short).
    let mission = write_mission(
        tmp.path(),
        "waypoints = [[0.0, 0.0, 20.0], [8000.0, 0.0, 20.0], [0.0, 0.0, 20.0]]\n\
         cruise_speed_mps = 12.0\ndt_s = 0.05\n",
    );
    let out = tmp.path().join("res");
    let o = sortie(&[
        "optimize",
        mission.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--grid",
        "60",
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.starts_with("INFEASIBLE"), "{stdout}");
    let s = summary(&out);
    assert_eq!(s["feasible"], false);
    assert_eq!(s["status"], "infeasible");
    let why = &s["infeasibility"];
    let c = why["constraint"].as_str().unwrap();
    assert!(
        ["soc_reserve", "battery_voltage", "mission_complete"].contains(&c),
        "{why}"
    );
    assert!(
        why["detail"].as_str().unwrap().contains("Ah usable"),
        "{why}"
    );
}

#[test]
fn bad_requests_exit_2_with_a_message() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("res");
    let o = sortie(&[
        "optimize",
        "missions/figure8.toml",
        "--out",
        out.to_str().unwrap(),
        "--deadline-s",
        "5",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("deadline") && err.contains("time-optimal"),
        "{err}"
    );
    assert!(!out.exists());
    for g in ["0", "1"] {
        let o = sortie(&[
            "optimize",
            "missions/figure8.toml",
            "--out",
            out.to_str().unwrap(),
            "--grid",
            g,
        ]);
        assert_eq!(o.status.code(), Some(2), "{}", text(&o));
        assert!(String::from_utf8_lossy(&o.stderr).contains("grid"));
        assert!(!out.exists());
    }
    // A profile that is not a profile.
    let bad = tmp.path().join("bad.csv");
    std::fs::write(&bad, "s_m,speed\n0,1\n").unwrap();
    let o = sortie(&[
        "check",
        "missions/figure8.toml",
        "--profile",
        bad.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("bad.csv") && err.contains("v_mps"), "{err}");
    assert!(!out.exists());
}
