//! Tests of the APC performance-table reader: synthetic fixtures, malformed variants, and
//! the shipped copy of the paper's table. Every other real `PER3_*.dat` file is read by
//! `tests/recorded/apc.rs` (root package) from the data folder.

use std::path::{Path, PathBuf};

use approx::assert_relative_eq;
use sortie_logs::apc::{
    ApcFormat, PropTable, Source, APC_RHO_KG_M3, HP_TO_W, INLBF_TO_NM, LBF_TO_N, MPH_TO_MPS,
};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

const D_M: f64 = 4.0 * 0.0254;

/// Nominal Cp-derived torque (the fixture is too small for the scale fit).
fn cp_torque(cp: f64, rpm: f64) -> f64 {
    let n = rpm / 60.0;
    cp * APC_RHO_KG_M3 * D_M.powi(5) * n.powi(3) / (rpm * std::f64::consts::PI / 30.0)
}

#[test]
fn v2020_fixture_parses() {
    let t = PropTable::read(fixture("apc_v2020.dat")).expect("parse");
    assert_eq!(t.format, ApcFormat::V2020);
    assert_eq!(t.name, "4x2.5E-3");
    assert_eq!((t.diameter_in, t.pitch_in), (4.0, 2.5));
    assert!(!t.scales_fitted);
    let rpms: Vec<f64> = t.blocks.iter().map(|b| b.rpm).collect();
    assert_eq!(rpms, vec![1000.0, 2000.0, 4000.0]);
    assert_eq!(
        t.blocks.iter().map(|b| b.rows.len()).collect::<Vec<_>>(),
        vec![3, 4, 3]
    );
    assert_eq!(t.blocks[1].line, 14);
    let r = &t.blocks[1].rows[1];
    assert_eq!(r.line, 19);
    assert_relative_eq!(r.airspeed_mps, 1.5 * MPH_TO_MPS);
    assert_eq!((r.j, r.pe, r.ct, r.cp), (0.20, 0.2975, 0.1806, 0.1202));
    assert_eq!(r.printed.power_w, Some(0.059));
    assert_eq!(r.printed.thrust_n, Some(0.026));
    assert_eq!(r.printed.reynolds, Some(42000.0));
    assert_eq!(r.printed.mach, Some(0.10));
    assert_eq!(r.printed.thrust_per_power_g_per_w, Some(45.240));
    assert_eq!(r.printed.fom, None);
    assert_relative_eq!(r.printed.torque_from_inlbf_nm, 0.002 * INLBF_TO_NM);
    assert_relative_eq!(r.printed.thrust_from_lbf_n, 0.006 * LBF_TO_N);
    // Tiny values: Cp (4 decimals) beats PWR(W) (3 decimals) here.
    assert_eq!(r.torque_source, Source::Cp);
    assert_eq!(r.thrust_source, Source::Ct);
    assert_relative_eq!(r.torque_nm, cp_torque(0.1202, 2000.0), max_relative = 1e-12);
    assert_relative_eq!(
        r.power_w,
        r.torque_nm * 2000.0 * std::f64::consts::PI / 30.0,
        max_relative = 1e-12
    );
    // Derived values agree with the printed SI columns within their rounding.
    for b in &t.blocks {
        for r in &b.rows {
            assert!((r.power_w - r.printed.power_w.unwrap()).abs() <= 0.0005 + r.torque_hw_nm);
            assert!((r.thrust_n - r.printed.thrust_n.unwrap()).abs() <= 0.0005 + r.thrust_hw_n);
        }
    }
}

#[test]
fn legacy_fixture_parses_and_skips_nan_row() {
    let t = PropTable::read(fixture("apc_legacy2015.dat")).expect("parse");
    assert_eq!(t.format, ApcFormat::Legacy2015);
    assert_eq!(t.name, "4x2.5MR");
    assert_eq!(t.blocks.len(), 3);
    assert_eq!(t.blocks[1].rows.len(), 4);
    assert_eq!(t.skipped_rows.len(), 1);
    assert_eq!(t.skipped_rows[0].line, 19);
    assert!(t.skipped_rows[0].text.contains("-NaN"));
    let r = &t.blocks[2].rows[0];
    assert_eq!(r.line, 27);
    assert_eq!(r.printed.power_w, None);
    assert_eq!(r.printed.mach, None);
    assert_relative_eq!(r.printed.power_from_hp_w, 0.001 * HP_TO_W);
    assert_relative_eq!(r.torque_nm, cp_torque(0.14, 4000.0), max_relative = 1e-12);
}

#[test]
fn fixture_static_curve_and_interpolation() {
    let t = PropTable::read(fixture("apc_v2020.dat")).expect("parse");
    let s = t.static_curve();
    assert_eq!(s.len(), 3);
    let p = s.points();
    assert_eq!(p[0].rpm, 1000.0);
    assert_eq!(p[2].ct, 0.24);
    // Table points are reproduced exactly.
    for q in p {
        assert_eq!(s.torque_at_thrust(q.thrust_n), q.torque_nm);
        assert_eq!(s.rpm_at_thrust(q.thrust_n), q.rpm);
        assert_eq!(s.thrust_at_rpm(q.rpm), q.thrust_n);
        assert_eq!(s.torque_at_rpm(q.rpm), q.torque_nm);
    }
    // Linear in thrust between points.
    let mid = 0.5 * (p[1].thrust_n + p[2].thrust_n);
    assert_relative_eq!(
        s.torque_at_thrust(mid),
        0.5 * (p[1].torque_nm + p[2].torque_nm),
        max_relative = 1e-12
    );
    // Outside: checked is None, plain extends with constant coefficients.
    assert_eq!(s.checked_torque_at_thrust(p[2].thrust_n * 1.1), None);
    assert_eq!(s.checked_torque_at_thrust(p[0].thrust_n * 0.5), None);
    assert_relative_eq!(
        s.torque_at_thrust(p[0].thrust_n * 0.5),
        0.5 * p[0].torque_nm,
        max_relative = 1e-12
    );
    assert_relative_eq!(
        s.thrust_at_rpm(8000.0),
        4.0 * p[2].thrust_n,
        max_relative = 1e-12
    );
    assert_eq!(s.torque_at_thrust(0.0), 0.0);
    assert_eq!(s.torque_at_thrust(-1.0), 0.0);

    // Bilinear: exact at points, None outside the table.
    for b in &t.blocks {
        for r in &b.rows {
            let q = t.interpolate(b.rpm, r.airspeed_mps).expect("inside");
            assert_eq!(
                (q.thrust_n, q.torque_nm, q.power_w),
                (r.thrust_n, r.torque_nm, r.power_w)
            );
        }
    }
    assert!(t.interpolate(999.0, 0.0).is_none());
    assert!(t.interpolate(4001.0, 0.0).is_none());
    // 2 mph is inside the 1000 rpm block (0..2) and the 2000 rpm block (0..4.5).
    let v = 2.0 * MPH_TO_MPS;
    let a = t.blocks[0].at_airspeed(v).expect("in block 0");
    let b = t.blocks[1].at_airspeed(v).expect("in block 1");
    let q = t.interpolate(1250.0, v).expect("inside");
    assert_relative_eq!(
        q.thrust_n,
        0.75 * a.thrust_n + 0.25 * b.thrust_n,
        max_relative = 1e-12
    );
    // 3 mph is outside the 1000 rpm block's airspeed range.
    assert!(t.interpolate(1500.0, 3.0 * MPH_TO_MPS).is_none());
    assert!(t.interpolate(2000.0, 3.0 * MPH_TO_MPS).is_some());
}

/// Replaces 1-based line `line` of `text` (or deletes it if `new` is None).
fn edit(text: &str, line: usize, new: Option<&str>) -> String {
    let mut out = String::new();
    for (i, l) in text.lines().enumerate() {
        if i + 1 == line {
            if let Some(n) = new {
                out.push_str(n);
                out.push('\n');
            }
        } else {
            out.push_str(l);
            out.push('\n');
        }
    }
    out
}

fn expect_err(text: &str, line: Option<usize>, needle: &str) {
    let e = PropTable::parse(text, "bad.dat").expect_err("must be refused");
    assert_eq!(e.line, line, "wrong line in `{e}`");
    assert_eq!(e.file, PathBuf::from("bad.dat"));
    assert!(e.to_string().contains(needle), "`{e}` lacks `{needle}`");
    if let Some(l) = line {
        assert!(e.to_string().starts_with(&format!("bad.dat:{l}: ")), "{e}");
    }
}

#[test]
fn malformed_apc_is_refused_with_line() {
    let good = std::fs::read_to_string(fixture("apc_v2020.dat")).expect("fixture");
    // Block with no header: delete the header line of block 2 (line 16); the units line
    // (now line 16) is found where the header was expected.
    expect_err(
        &edit(&good, 16, None),
        Some(16),
        "expected the column header line",
    );
    // Header and units both missing, next block follows directly.
    let no_hdr = edit(&edit(&good, 17, Some("")), 16, Some(""));
    let no_hdr = edit(&no_hdr, 18, Some(""));
    let no_hdr = edit(&no_hdr, 19, Some(""));
    let no_hdr = edit(&no_hdr, 20, Some(""));
    let no_hdr = edit(&no_hdr, 21, Some(""));
    expect_err(&no_hdr, Some(23), "has no column header");
    // Wrong number of columns.
    expect_err(
        &edit(&good, 19, Some("   1.5  0.20  0.2975  0.1806  0.1202")),
        Some(19),
        "expected 14 columns, found 5",
    );
    // Non-number.
    let bad = good
        .lines()
        .nth(19)
        .expect("line 20")
        .replace("0.1212", "0.12x2");
    expect_err(
        &edit(&good, 20, Some(&bad)),
        Some(20),
        "column 4 (`Ct`): expected a number, found `0.12x2`",
    );
    // Block with no rows: delete rows 18..21 of block 2.
    let mut empty = good.clone();
    for _ in 0..4 {
        empty = edit(&empty, 18, None);
    }
    expect_err(&empty, Some(14), "has no data rows");
    // RPM not increasing.
    expect_err(
        &edit(&good, 23, Some("         PROP RPM =       2000")),
        Some(23),
        "RPM not increasing",
    );
    // No blocks at all.
    let preamble: String = good.lines().take(5).map(|l| format!("{l}\n")).collect();
    expect_err(&preamble, None, "no `PROP RPM =` blocks");
    // Static row not first.
    expect_err(&edit(&good, 18, None), Some(18), "static row (V = 0) first");
    // Airspeed not increasing.
    let dup = good.lines().nth(18).expect("line 19").to_string();
    expect_err(
        &edit(&good, 20, Some(&dup)),
        Some(20),
        "airspeed not increasing",
    );
    // Bad title.
    expect_err(
        &edit(&good, 1, Some("  PROPELLER")),
        Some(1),
        "expected a title",
    );
    // Missing file.
    let e = PropTable::read("/nonexistent/PER3_x.dat").expect_err("no file");
    assert!(e
        .to_string()
        .starts_with("/nonexistent/PER3_x.dat: cannot read file"));
}

/// The shipped copy of the paper's table (`missions/vehicles/propellers/`).
#[test]
fn real_5x37_static_curve() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../missions/vehicles/propellers/PER3_5x37E-3.dat");
    let t = PropTable::read(path).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(t.format, ApcFormat::V2020);
    assert_eq!((t.diameter_in, t.pitch_in), (5.0, 3.7));
    assert_eq!(t.row_count(), 35 * 30);
    let s = t.static_curve();
    assert_eq!(s.len(), 35);
    assert_eq!(s.rpm_range(), (1000.0, 35000.0));
    for p in &s.points()[..10] {
        assert!((p.ct - 0.238).abs() < 0.002, "Ct {} at {} rpm", p.ct, p.rpm);
    }
    // torque at thrust is consistent with P / Ω at every table point and between them.
    for w in s.points().windows(2) {
        for p in w {
            let omega = p.rpm * std::f64::consts::PI / 30.0;
            assert_relative_eq!(
                s.torque_at_thrust(p.thrust_n),
                p.power_w / omega,
                max_relative = 1e-12
            );
        }
        let mid_t = 0.5 * (w[0].thrust_n + w[1].thrust_n);
        let q = s.torque_at_thrust(mid_t);
        assert!(q > w[0].torque_nm && q < w[1].torque_nm);
    }
    // At 11 000 rpm: PWR(W) = 34.779 (5 figures) is the source, not the 2-figure
    // Torque(N-m) = 0.030.
    let b = t
        .blocks
        .iter()
        .find(|b| b.rpm == 11000.0)
        .expect("11k block");
    let r = &b.rows[0];
    assert_eq!(r.printed.torque_nm, Some(0.030));
    assert_eq!(r.printed.power_w, Some(34.779));
    assert_eq!(r.torque_source, Source::PowerW);
    assert_relative_eq!(r.torque_nm, r.printed.power_w.expect("W") / b.omega_rad_s());
    assert!(r.torque_hw_nm < 2e-5 * r.torque_nm);
    // Hover of the NeuroBEM quad: 0.772 kg × g / 4 per rotor is inside the table.
    let hover = 0.772 * 9.80665 / 4.0;
    let q = s.checked_torque_at_thrust(hover).expect("inside");
    let rpm = s.rpm_at_thrust(hover);
    assert!(rpm > 8000.0 && rpm < 12000.0, "{rpm}");
    assert!(q > 0.02 && q < 0.04, "{q}");
}
