//! The Matrice 100 log reader: fixtures (plain, gzip, broken variants), the ENU
//! conversion against a hand computation, the gap-aware resampler. Every stored
//! recording is read by `tests/recorded/m100.rs` (root package).

use sortie_logs::m100::{enu_from_geodetic, M100Log, CURRENT_OFFSET_A, WGS84_A_M, WGS84_F};
use std::io::Write;
use std::path::PathBuf;

fn fixture() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/m100_small.csv")
}

fn broken(edit: impl Fn(&mut Vec<String>)) -> String {
    let text = std::fs::read_to_string(fixture()).expect("fixture");
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    edit(&mut lines);
    lines.join("\n") + "\n"
}

#[test]
fn reads_the_plain_fixture_in_si_and_enu() {
    let log = M100Log::read(fixture()).expect("read");
    assert_eq!(log.len(), 8);
    assert_eq!(log.t_s[5], 2.0);
    // Origin at the first row.
    assert_eq!(log.pos_enu_m[0], [0.0, 0.0, 0.0]);
    assert!((log.pos_enu_m[5][2] - 1.0).abs() < 1e-3, "up = Δalt");
    // Quaternion (x, y, z, w) in the file → (w, x, y, z), a 90° yaw: body x → North.
    let q = log.quat_wxyz[0];
    assert!((q[0] - q[3]).abs() < 1e-12 && q[1] == 0.0);
    let v = log.vel_world_m_s[0];
    assert!(v[0].abs() < 1e-12 && (v[1] - 1.0).abs() < 1e-12 && (v[2] - 0.5).abs() < 1e-12);
    // Anemometer: 2 m/s toward bearing 90° = East.
    let a = log.air_vel_en_m_s[0];
    assert!((a[0] - 2.0).abs() < 1e-12 && a[1].abs() < 1e-12);
    // Current: positive = discharge, offset removed.
    assert!((log.current_a[0] - (0.1 - CURRENT_OFFSET_A)).abs() < 1e-12);
    assert!((log.max_gap_s() - 1.4).abs() < 1e-9);
    assert_eq!(log.gaps(1.0), vec![(0.6, 2.0)]);
}

#[test]
fn gzip_reads_the_same_as_plain() {
    let text = std::fs::read(fixture()).expect("fixture");
    let dir = tempfile::tempdir().expect("tempdir");
    // A name without `.gz`: the format is recognized from the bytes.
    let path = dir.path().join("m100_small.bin");
    let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::best());
    enc.write_all(&text).expect("gzip");
    std::fs::write(&path, enc.finish().expect("gzip")).expect("write");
    let gz = M100Log::read(&path).expect("read gz");
    let plain = M100Log::read(fixture()).expect("read plain");
    assert_eq!(gz.t_s, plain.t_s);
    assert_eq!(gz.pos_enu_m, plain.pos_enu_m);
    assert_eq!(gz.current_a, plain.current_a);
}

#[test]
fn broken_files_name_the_line() {
    let cases: Vec<(String, &str, &str)> = vec![
        (
            broken(|l| {
                let s = l[3].clone();
                l[3] = s[..s.len() / 2].to_string();
            }),
            ":4:",
            "fields",
        ),
        (
            broken(|l| l[0] = l[0].replace("battery_current", "current")),
            ":1:",
            "battery_current",
        ),
        (
            broken(|l| l[5] = l[5].replacen("2.0", "abc", 1)),
            ":6:",
            "expected a finite number",
        ),
        (
            broken(|l| l[7] = l[7].replacen("2.1", "0.5", 1)),
            ":8:",
            "does not increase",
        ),
        (
            broken(|l| l[2] = l[2].replacen("0.1", "nan", 1)),
            ":3:",
            "finite",
        ),
        (broken(|l| l.truncate(1)), "", "no data rows"),
        (String::new(), ":1:", "empty file"),
    ];
    for (text, loc, what) in cases {
        let e = M100Log::parse(&text, "flight.csv").expect_err("must fail");
        let msg = e.to_string();
        assert!(msg.starts_with("flight.csv"), "{msg}");
        assert!(msg.contains(loc) && msg.contains(what), "{msg}");
    }
}

#[test]
fn enu_matches_a_hand_computation() {
    // Meridian and prime-vertical radii of curvature at φ0 (WGS-84):
    // north = M·Δφ, east = N·cos φ0·Δλ, to first order; over ~100 m the second-order
    // terms are < 1 mm.
    let (lon0, lat0, h0): (f64, f64, f64) = (-79.78, 40.458, 270.0);
    let e2 = WGS84_F * (2.0 - WGS84_F);
    let s = lat0.to_radians().sin();
    let n_rad = WGS84_A_M / (1.0 - e2 * s * s).sqrt();
    let m_rad = WGS84_A_M * (1.0 - e2) / (1.0 - e2 * s * s).powf(1.5);
    let d = 0.001_f64;
    let north = enu_from_geodetic([lon0, lat0, h0], [lon0, lat0 + d, h0]);
    let expect_n = (m_rad + h0) * d.to_radians();
    assert!(
        (north[1] - expect_n).abs() < 0.01,
        "{north:?} vs {expect_n}"
    );
    assert!(north[0].abs() < 1e-6);
    let east = enu_from_geodetic([lon0, lat0, h0], [lon0 + d, lat0, h0]);
    let expect_e = (n_rad + h0) * lat0.to_radians().cos() * d.to_radians();
    assert!((east[0] - expect_e).abs() < 0.01, "{east:?} vs {expect_e}");
    // Earth curvature: a point 85 m east at the same height lies ≈ d²/2R below the plane.
    assert!((east[2] + expect_e * expect_e / (2.0 * n_rad)).abs() < 1e-3);
    let up = enu_from_geodetic([lon0, lat0, h0], [lon0, lat0, h0 + 10.0]);
    assert!((up[2] - 10.0).abs() < 1e-6 && up[0].abs() < 1e-6 && up[1].abs() < 1e-6);
    // ~111 m per millidegree of latitude.
    assert!((north[1] - 111.04).abs() < 0.1);
}

#[test]
fn resampling_never_bridges_a_gap() {
    let log = M100Log::read(fixture()).expect("read");
    let spans = log.resample(0.1, 1.0).expect("resample");
    assert_eq!(spans.len(), 2, "the 1.4 s gap splits the recording");
    let (a, b) = (&spans[0], &spans[1]);
    assert_eq!((a.k0, a.len()), (0, 7)); // 0.0 .. 0.6
    assert_eq!((b.k0, b.len()), (20, 4)); // 2.0 .. 2.3
    for s in &spans {
        for &t in &s.t_s {
            assert!(
                !(t > 0.6 + 1e-9 && t < 2.0 - 1e-9),
                "grid point {t} inside the gap"
            );
        }
    }
    // Linear inside samples: current is 0.1 + 10 t (+0.15 offset) in the fixture.
    for s in &spans {
        for (t, i) in s.t_s.iter().zip(&s.current_a) {
            assert!((i - (0.25 + 10.0 * t)).abs() < 1e-9, "t {t}: {i}");
        }
    }
    // A larger threshold bridges it.
    assert_eq!(log.resample(0.1, 2.0).expect("resample").len(), 1);
    assert!(log.resample(0.0, 1.0).is_err());
}
