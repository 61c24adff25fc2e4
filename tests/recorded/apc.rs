//! The APC reader on every real `PER3_*.dat` of `$SORTIE_DATA_DIR/apc_propellers/` (the
//! two tables the vehicles use are shipped and tested in `crates/logs/tests/it/data_apc.rs`).

use std::path::{Path, PathBuf};

use approx::assert_relative_eq;
use sortie_logs::apc::{ApcFormat, PropTable, APC_RHO_KG_M3, HP_TO_W, INLBF_TO_NM, LBF_TO_N};

crate::trials!(
    real_files_all_parse_and_si_matches_imperial,
    real_bilinear_reproduces_table_points,
    real_oddities,
);

fn real_files(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .expect("read apc dir")
        .map(|e| e.expect("dir entry").path())
        .filter(|p| {
            let n = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
            n.starts_with("PER3_") && n.ends_with(".dat")
        })
        .collect();
    v.sort();
    v
}

pub fn real_files_all_parse_and_si_matches_imperial(data: &Path) {
    let dir = data.join("apc_propellers");
    let files = real_files(&dir);
    let mut ratios = Vec::new();
    let mut p_ratios = Vec::new();
    let mut q_ratios = Vec::new();
    assert!(files.len() >= 22, "found {} PER3 files", files.len());
    for f in &files {
        let t = PropTable::read(f).unwrap_or_else(|e| panic!("{e}"));
        assert!(t.scales_fitted, "{}", f.display());
        assert!(t.blocks.len() >= 13);
        let name = f.file_name().and_then(|n| n.to_str()).unwrap_or("");
        // The fitted ρD⁴ and ρD⁵ against ρ = 0.002378 slug/ft³ and the title diameter
        // (12.95 in for the two 13-inch files).
        let d = if name.starts_with("PER3_13x") {
            12.95 * 0.0254
        } else {
            t.diameter_m()
        };
        let kt = t.ct_scale / (APC_RHO_KG_M3 * d.powi(4));
        let kp = t.cp_scale / (APC_RHO_KG_M3 * d.powi(5));
        println!(
            "{name}: ct_scale/(rho D^4) = {kt:.5}, cp_scale/(rho D^5) = {kp:.5}, D_eff = {:.3} in",
            t.effective_diameter_m() / 0.0254
        );
        assert!((kt - 1.0).abs() < 3e-4, "{name}: {kt}");
        assert!((kp - 1.0).abs() < 1e-3, "{name}: {kp}");
        for b in &t.blocks {
            let omega = b.omega_rad_s();
            for r in &b.rows {
                let p = &r.printed;
                // Derived torque and thrust agree with every printed column within rounding.
                let tq_tol = r.torque_hw_nm + 0.0005 * INLBF_TO_NM * 1.0001 + 1e-12;
                assert!(
                    (r.torque_nm - p.torque_from_inlbf_nm).abs() <= tq_tol * 1.02,
                    "{name}:{}: torque {} vs in-lbf {}",
                    r.line,
                    r.torque_nm,
                    p.torque_from_inlbf_nm
                );
                // + 1e-4 relative: APC's printed Thrust(N) uses 4.448 N/lbf (see below).
                let th_tol = r.thrust_hw_n + 0.0005 * LBF_TO_N + 1e-4 * r.thrust_n.abs() + 1e-12;
                assert!(
                    (r.thrust_n - p.thrust_from_lbf_n).abs() <= th_tol * 1.02,
                    "{name}:{}: thrust {} vs lbf {}",
                    r.line,
                    r.thrust_n,
                    p.thrust_from_lbf_n
                );
                assert!((r.power_w - r.torque_nm * omega).abs() <= 1e-9 * r.power_w.abs().max(1.0));
                if t.format == ApcFormat::V2020 {
                    // Independent check of the unit conversions: imperial × factor vs SI columns.
                    let (w, nm, n) = (
                        p.power_w.expect("W"),
                        p.torque_nm.expect("Nm"),
                        p.thrust_n.expect("N"),
                    );
                    // 10 % slack: APC rounds from internal values, one row (10x4.5MRF-RH
                    // line 628) is 2.5 % past the strict bound.
                    let tol = 1.1;
                    assert!((p.power_from_hp_w - w).abs() <= (0.0005 * HP_TO_W + 0.0005) * tol);
                    assert!(
                        (p.torque_from_inlbf_nm - nm).abs()
                            <= (0.0005 * INLBF_TO_NM + 0.0005) * tol
                    );
                    // APC converts with 4.448 N/lbf, not 4.4482216: allow that systematic.
                    let apc = p.thrust_from_lbf_n * 4.448 / LBF_TO_N;
                    assert!((apc - n).abs() <= (0.0005 * 4.448 + 0.0005) * tol);
                    if p.thrust_from_lbf_n > 10.0 {
                        ratios.push(n / p.thrust_from_lbf_n);
                    }
                    if p.power_from_hp_w > 200.0 {
                        p_ratios.push(w / p.power_from_hp_w);
                    }
                    if p.torque_from_inlbf_nm > 0.3 {
                        q_ratios.push(nm / p.torque_from_inlbf_nm);
                    }
                    assert!((r.power_w - w).abs() <= (r.torque_hw_nm * omega + 0.0005) * 1.02);
                    assert!((r.thrust_n - n).abs() <= (r.thrust_hw_n + 0.0005) * 1.02);
                }
            }
        }
    }
    // The printed SI thrust is lbf × 4.448 (median ratio over rows above 10 N), 5e-5 below
    // the exact factor; everything else converts with the exact factors within rounding.
    ratios.sort_by(f64::total_cmp);
    let med = ratios[ratios.len() / 2];
    assert!(
        (med * LBF_TO_N - 4.448).abs() < 1.5e-4,
        "median N/lbf {med}"
    );
    for (what, mut r) in [("W/Hp", p_ratios), ("Nm/inlbf", q_ratios)] {
        r.sort_by(f64::total_cmp);
        let med = r[r.len() / 2];
        assert!(
            r.len() > 100 && (med - 1.0).abs() < 2e-4,
            "{what}: {} rows, median {med}",
            r.len()
        );
    }
}

pub fn real_bilinear_reproduces_table_points(data: &Path) {
    let dir = data.join("apc_propellers");
    for name in ["PER3_5x37E-3.dat", "PER3_13x45MR.dat", "PER3_9x45MR.dat"] {
        let t = PropTable::read(dir.join(name)).unwrap_or_else(|e| panic!("{e}"));
        for b in &t.blocks {
            for r in &b.rows {
                let q = t.interpolate(b.rpm, r.airspeed_mps).expect("table point");
                assert_eq!(
                    (q.thrust_n, q.torque_nm, q.power_w),
                    (r.thrust_n, r.torque_nm, r.power_w)
                );
            }
        }
        // Midway in rpm at V = 0 is the mean of the two static points.
        let s = t.static_curve();
        let (a, b) = (s.points()[3], s.points()[4]);
        let q = t.interpolate(0.5 * (a.rpm + b.rpm), 0.0).expect("inside");
        assert_relative_eq!(
            q.thrust_n,
            0.5 * (a.thrust_n + b.thrust_n),
            max_relative = 1e-12
        );
        assert!(t.interpolate(s.rpm_range().1 + 1.0, 0.0).is_none());
    }
}

pub fn real_oddities(data: &Path) {
    let dir = data.join("apc_propellers");
    let t = PropTable::read(dir.join("PER3_9x45MR.dat")).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(t.skipped_rows.len(), 1);
    assert_eq!(t.skipped_rows[0].line, 896);
    assert_eq!(t.format, ApcFormat::Legacy2015);
    let t = PropTable::read(dir.join("PER3_95x5MR.dat")).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!((t.diameter_in, t.pitch_in), (9.5, 5.0));
    let t = PropTable::read(dir.join("PER3_5x4E-3.dat")).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!((t.diameter_in, t.pitch_in), (5.0, 4.0));
    let t = PropTable::read(dir.join("PER3_51x50E-3.dat")).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!((t.diameter_in, t.pitch_in), (5.1, 5.0));
    let t = PropTable::read(dir.join("PER3_13x45MR.dat")).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(t.blocks[0].rpm, 2000.0);
    assert_eq!(t.format, ApcFormat::Legacy2015);
}
