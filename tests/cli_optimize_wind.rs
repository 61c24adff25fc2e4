//! `sortie optimize` on the shipped windy out-and-back (missions/windy-out-and-back.toml):
//! the optimized profile beats the best constant speed by a clear margin, with SCP
//! iterations, and flies the headwind leg faster than the tailwind leg; outputs only
//! under temp dirs.

mod common;

use common::{apc_available, read_json, sortie, stderr};

#[test]
fn optimize_beats_the_best_constant_speed_on_the_windy_out_and_back() {
    if !apc_available() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("opt");
    let o = sortie(&[
        "optimize",
        "missions/windy-out-and-back.toml",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let s = read_json(&out.join("summary.json"));
    let q_opt = s["charge_ah"].as_f64().unwrap();
    let q_const = s["baseline_charge_ah"].as_f64().unwrap();
    assert_eq!(s["feasible"].as_bool(), Some(true));
    assert_eq!(s["baseline_feasible"].as_bool(), Some(true));
    assert!(
        s["iterations"].as_u64().unwrap() >= 1,
        "{}",
        s["iterations"]
    );
    // A clear margin: at least 1 % less charge than the best constant speed.
    assert!(
        q_opt < 0.99 * q_const,
        "optimized {q_opt} Ah vs best constant {q_const} Ah"
    );
    // Why: into the wind (x increasing, the first half of the path) the profile is
    // faster than with the wind behind.
    let csv = std::fs::read_to_string(out.join("profile.csv")).unwrap();
    let mut lines = csv.lines().filter(|l| !l.starts_with('#'));
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let is = header.iter().position(|h| *h == "s_m").unwrap();
    let iv = header.iter().position(|h| *h == "v_mps").unwrap();
    let rows: Vec<(f64, f64)> = lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f[is].parse().unwrap(), f[iv].parse().unwrap())
        })
        .collect();
    // Climb 30 m, 1500 m out, 1500 m back, descend 30 m: the middle of each leg.
    let speed_at = |s: f64| {
        rows.iter()
            .min_by(|a, b| (a.0 - s).abs().total_cmp(&(b.0 - s).abs()))
            .unwrap()
            .1
    };
    let (v_out, v_back) = (speed_at(30.0 + 750.0), speed_at(30.0 + 1500.0 + 750.0));
    assert!(v_out > v_back + 0.5, "out {v_out} m/s, back {v_back} m/s");
}
