//! `read_flight_log` recognises every format from the content (whatever the file is
//! called); the Matrice 100 and NeuroBEM CSVs behind the same `FlightLog`, figures by
//! hand from the fixtures' rows; mutated CSVs refused naming the file, never a panic.

use std::path::PathBuf;

use proptest::prelude::*;
use sortie_logs::flight_log::{LogFormat, SegmentSource};

use crate::dataflash_reader::reads_or_names_the_file;

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

#[test]
fn every_format_is_recognised_under_any_name() {
    let dir = tempfile::tempdir().unwrap();
    for (name, format) in [
        ("ardupilot_copter.bin", LogFormat::ArdupilotBin),
        ("ardupilot_copter.log", LogFormat::ArdupilotLog),
        ("m100_small.csv", LogFormat::M100Csv),
        ("neurobem_small.csv", LogFormat::NeurobemCsv),
    ] {
        let renamed = dir.path().join("flight.dat");
        std::fs::copy(fixture(name), &renamed).unwrap();
        let log = sortie_logs::read_flight_log(&renamed).unwrap();
        assert_eq!(log.format, format, "{name}");
    }
    let other = dir.path().join("notes.csv");
    std::fs::write(&other, "a,b,c\n1,2,3\n").unwrap();
    let e = sortie_logs::read_flight_log(&other)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("not a flight log sortie can read") && e.contains("DataFlash"),
        "{e}"
    );
}

/// `m100_small.csv`: battery_current 0.1, 1.1, 3.1, 4.1, 6.1, 20.1, 21.1, 23.1 A at
/// t = 0, 0.1, 0.3, 0.4, 0.6, 2.0, 2.1, 2.3 s; the sensor offset −0.15 A adds 0.15 A.
#[test]
fn m100_csv_as_a_flight_log() {
    let log = sortie_logs::read_flight_log(&fixture("m100_small.csv")).unwrap();
    assert_eq!(log.format.name(), "m100_csv");
    assert!((log.duration_s - 2.3).abs() < 1e-12);
    let b = &log.batteries[0];
    let t = [0.0, 0.1, 0.3, 0.4, 0.6, 2.0, 2.1, 2.3];
    let i = [0.1, 1.1, 3.1, 4.1, 6.1, 20.1, 21.1, 23.1].map(|i| i + 0.15);
    let mut q = 0.0;
    for k in 1..t.len() {
        q += 0.5 * (i[k - 1] + i[k]) * (t[k] - t[k - 1]);
    }
    assert!((b.charge_ah().unwrap() - q / 3600.0).abs() < 1e-12);
    assert_eq!(b.v_max_v(), Some(24.0));
    // Motors on above 5 A: from the row at 0.6 s (6.25 A).
    assert_eq!(
        log.segment_source,
        SegmentSource::CurrentThreshold { current_a: 5.0 }
    );
    let armed: Vec<(f64, bool)> = log.armed.iter().map(|t| (t.t_s, t.state)).collect();
    assert_eq!(armed, [(0.0, false), (0.6, true)]);
    // Origin: the first row's longitude −79.78, latitude 40.458, 270 m.
    let o = log.origin().unwrap();
    assert_eq!((o.lon_deg, o.lat_deg, o.alt_m), (-79.78, 40.458, 270.0));
    assert_eq!(log.position.as_ref().unwrap().enu_m[0], [0.0, 0.0, 0.0]);
    // Yaw 90° (quaternion z = w = √½), body velocity (1, 0, 0.5) → world (0, 1, 0.5).
    let v = log.velocity.as_ref().unwrap().enu_m_s[0];
    for (a, b) in v.iter().zip([0.0, 1.0, 0.5]) {
        assert!((a - b).abs() < 1e-12, "{v:?}");
    }
    assert_eq!(
        log.body_rates.as_ref().unwrap().flu_rad_s[0],
        [0.01, 0.02, 0.03]
    );
    assert_eq!(
        log.air_data
            .as_ref()
            .unwrap()
            .airspeed_m_s
            .as_ref()
            .unwrap()[0],
        2.0
    );
}

/// `neurobem_small.csv`: 400 Hz rows from t = 10 s, `vbat` 162 = 16.2 V, rotor speeds
/// 1100–1130 rad/s (all four above 100 rad/s: motors on throughout).
#[test]
fn neurobem_csv_as_a_flight_log() {
    let log = sortie_logs::read_flight_log(&fixture("neurobem_small.csv")).unwrap();
    assert_eq!(log.format.name(), "neurobem_csv");
    let b = &log.batteries[0];
    assert_eq!(b.voltage_v[0], 16.2);
    assert!(!b.current_measured());
    assert_eq!(b.t_s[0], 0.0);
    assert!((b.t_s[1] - 0.0025).abs() < 1e-12);
    assert_eq!(log.rotor_speeds.len(), 4);
    let first: Vec<f64> = log.rotor_speeds.iter().map(|r| r.omega_rad_s[0]).collect();
    assert_eq!(first, [1100.0, 1110.0, 1120.0, 1130.0]);
    assert_eq!(log.armed.len(), 1);
    assert!(log.armed[0].state);
    assert_eq!(log.origin(), None);
    // Identity attitude on the first row: world velocity = body velocity.
    assert_eq!(
        log.velocity.as_ref().unwrap().enu_m_s[0],
        [0.14, 0.15, 0.16]
    );
}

/// Flip, insert and cut bytes of a text file (kept to printable ASCII so that the
/// mutations reach the CSV readers rather than the UTF-8 check).
fn mutate_text(orig: &[u8], flips: &[(usize, u8)], cut: Option<usize>) -> Vec<u8> {
    let mut m = orig.to_vec();
    for &(pos, c) in flips {
        let k = pos % m.len();
        m[k] = c;
    }
    if let Some(c) = cut {
        m.truncate(c % (m.len() + 1));
    }
    m
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 128, ..ProptestConfig::default() })]

    #[test]
    fn mutated_csvs_never_panic(
        flips in prop::collection::vec((any::<usize>(), prop::sample::select(b",.-0123456789eEnN \n".to_vec())), 0..6),
        cut in prop::option::of(any::<usize>()),
    ) {
        for name in ["m100_small.csv", "neurobem_small.csv"] {
            let orig = std::fs::read(fixture(name)).unwrap();
            reads_or_names_the_file(&mutate_text(&orig, &flips, cut), name);
        }
    }
}
