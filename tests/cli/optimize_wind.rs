//! `sortie optimize` on the shipped windy out-and-back (missions/windy-out-and-back.toml):
//! the optimized profile beats the best constant speed by a clear margin, with SCP
//! iterations, and flies a higher airspeed into the wind than with it; outputs only
//! under temp dirs.

use crate::common;

use common::{read_json, sortie, stderr};

#[test]
fn optimize_beats_the_best_constant_speed_on_the_windy_out_and_back() {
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
    // Why: into the 7 m/s wind (x increasing, the first half of the path) the profile
    // flies a higher airspeed than with the wind behind (least charge per ground km:
    // min P(v_a)/(v_a − w) moves to higher airspeeds into a headwind).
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
    let (air_out, air_back) = (v_out + 7.0, v_back - 7.0);
    assert!(
        air_out > air_back + 1.0,
        "airspeed out {air_out} m/s, back {air_back} m/s"
    );
}
