use std::collections::BTreeMap;

use serde::Serialize;
use sortie_report::{format_f64, write_json, Column, ReportError, Table};

const TRICKY: [f64; 16] = [
    0.0,
    -0.0,
    0.1,
    1.0 / 3.0,
    -2.5e-6,
    1e-5,
    9.999_999_999_999_999e-6,
    1e-300,
    5e-324,
    f64::MIN_POSITIVE,
    f64::MAX,
    f64::MIN,
    1e16,
    9_999_999_999_999_998.0,
    123_456_789.123_456_78,
    13.2,
];

#[test]
fn format_is_shortest_round_trip() {
    for v in TRICKY {
        let s = format_f64(v);
        let back: f64 = s.parse().unwrap();
        assert_eq!(back.to_bits(), v.to_bits(), "{v:?} -> {s}");
    }
    assert_eq!(format_f64(0.1), "0.1");
    assert_eq!(format_f64(13.2), "13.2");
    assert_eq!(format_f64(1e-300), "1e-300");
    assert_eq!(format_f64(2e20), "2e20");
    assert_eq!(format_f64(1500.0), "1500");
}

#[test]
fn csv_round_trips_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("t.csv");
    let mut t = Table::new();
    let idx: Vec<u64> = (0..TRICKY.len() as u64).collect();
    let reasons: Vec<String> = (0..TRICKY.len())
        .map(|i| match i % 3 {
            0 => String::new(),
            1 => "cutoff, voltage".to_string(),
            _ => "say \"hi\"".to_string(),
        })
        .collect();
    t.push_column("i", idx.clone())
        .unwrap()
        .push_column("v", TRICKY.to_vec())
        .unwrap()
        .push_column("neg", TRICKY.iter().map(|x| -x).collect::<Vec<f64>>())
        .unwrap()
        .push_column("end_reason", reasons.clone())
        .unwrap();
    assert_eq!(t.n_rows(), TRICKY.len());
    assert_eq!(t.n_columns(), 4);
    t.write_csv(&path).unwrap();

    let mut rd = csv::Reader::from_path(&path).unwrap();
    let header: Vec<String> = rd.headers().unwrap().iter().map(String::from).collect();
    assert_eq!(header, ["i", "v", "neg", "end_reason"]);
    let mut n = 0;
    for (row, rec) in rd.records().enumerate() {
        let rec = rec.unwrap();
        assert_eq!(rec[0].parse::<u64>().unwrap(), idx[row]);
        let v: f64 = rec[1].parse().unwrap();
        let neg: f64 = rec[2].parse().unwrap();
        assert_eq!(v.to_bits(), TRICKY[row].to_bits(), "row {row}: {}", &rec[1]);
        assert_eq!(neg.to_bits(), (-TRICKY[row]).to_bits());
        assert_eq!(&rec[3], reasons[row]);
        n += 1;
    }
    assert_eq!(n, TRICKY.len());
    // Deterministic: same table, same bytes.
    let again = dir.path().join("t2.csv");
    t.write_csv(&again).unwrap();
    assert_eq!(
        std::fs::read(&path).unwrap(),
        std::fs::read(&again).unwrap()
    );
    assert_eq!(
        std::fs::read_to_string(&path).unwrap(),
        t.to_csv_string().unwrap()
    );
}

#[test]
fn csv_refuses_nan_naming_column_and_row() {
    let mut t = Table::new();
    t.push_column("t_s", vec![0.0, 1.0, 2.0]).unwrap();
    let err = t
        .push_column("v_batt_v", vec![16.8, 16.7, f64::NAN])
        .unwrap_err();
    match &err {
        ReportError::NonFinite { column, row, value } => {
            assert_eq!(column, "v_batt_v");
            assert_eq!(*row, 2);
            assert!(value.is_nan());
        }
        other => panic!("unexpected {other:?}"),
    }
    let msg = err.to_string();
    assert!(msg.contains("v_batt_v") && msg.contains("row 2"), "{msg}");
    let err = t
        .push_column("p_w", vec![f64::NEG_INFINITY, 1.0, 2.0])
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("p_w") && err.contains("row 0") && err.contains("-inf"),
        "{err}"
    );
    // The failed pushes did not change the table.
    assert_eq!(t.n_columns(), 1);
}

#[test]
fn csv_refuses_unequal_lengths_and_duplicates() {
    let mut t = Table::new();
    t.push_column("t_s", vec![0.0, 1.0, 2.0]).unwrap();
    let err = t.push_column("i_a", vec![1.0, 2.0]).unwrap_err();
    assert!(matches!(
        err,
        ReportError::LengthMismatch { ref column, expected: 3, found: 2, .. } if column == "i_a"
    ));
    assert!(err.to_string().contains("`t_s`"));
    let err = t.push_column("t_s", vec![0.0, 1.0, 2.0]).unwrap_err();
    assert!(matches!(err, ReportError::DuplicateColumn(ref c) if c == "t_s"));
    assert!(t.push_column("k", vec!["a", "b"]).is_err());
    assert!(t.push_column("k", Column::I64(vec![-1, 0, 1])).is_ok());
}

#[test]
fn empty_table_writes_empty_file() {
    assert_eq!(Table::new().to_csv_string().unwrap(), "");
    let mut t = Table::new();
    t.push_column("a", Vec::<f64>::new()).unwrap();
    assert_eq!(t.to_csv_string().unwrap(), "a\n");
}

#[derive(Serialize)]
struct Leg {
    name: String,
    energy_j: f64,
    peak: Option<f32>,
}

#[derive(Serialize)]
struct Summary {
    mission: String,
    legs: Vec<Leg>,
    by_motor: BTreeMap<String, Vec<f64>>,
    mode: Mode,
}

#[derive(Serialize)]
enum Mode {
    Hover { thrust_n: f64 },
}

fn summary() -> Summary {
    Summary {
        mission: "survey".into(),
        legs: vec![
            Leg {
                name: "a".into(),
                energy_j: 1.0,
                peak: None,
            },
            Leg {
                name: "b".into(),
                energy_j: 0.1,
                peak: Some(2.5),
            },
        ],
        by_motor: BTreeMap::from([("m1".to_string(), vec![1.0, 2.0])]),
        mode: Mode::Hover { thrust_n: 15.0 },
    }
}

#[test]
fn json_written_pretty_and_parses_back() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.json");
    write_json(&path, &summary()).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.ends_with("}\n"));
    assert!(text.contains("\n  \"legs\": ["));
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(v["legs"][1]["energy_j"], 0.1);
    assert!(v["legs"][0]["peak"].is_null());
}

#[test]
fn json_refuses_non_finite_naming_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.json");
    let mut s = summary();
    s.legs[1].energy_j = f64::NAN;
    let err = write_json(&path, &s).unwrap_err();
    assert!(
        matches!(err, ReportError::NonFiniteJson { ref key_path, .. } if key_path == ".legs[1].energy_j"),
        "{err}"
    );
    assert!(!path.exists(), "nothing written on error");

    let mut s = summary();
    s.by_motor.insert("m2".into(), vec![0.0, f64::INFINITY]);
    let err = write_json(&path, &s).unwrap_err().to_string();
    assert!(
        err.contains(".by_motor.m2[1]") && err.contains("inf"),
        "{err}"
    );

    let mut s = summary();
    s.legs[0].peak = Some(f32::NAN);
    let err = write_json(&path, &s).unwrap_err().to_string();
    assert!(err.contains(".legs[0].peak"), "{err}");

    let mut s = summary();
    s.mode = Mode::Hover { thrust_n: f64::NAN };
    let err = write_json(&path, &s).unwrap_err().to_string();
    assert!(err.contains(".mode.Hover.thrust_n"), "{err}");

    let err = write_json(&path, &f64::NAN).unwrap_err().to_string();
    assert!(err.contains("`.`"), "{err}");
}
