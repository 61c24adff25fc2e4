//! Which printed column each SI value is taken from (a coefficient or the dimensional
//! column, by agreement within printed precision), and the coefficient scales fitted to
//! the file.

use super::*;

/// The most precise printed reference power (not from Cp), W, with its half-width.
pub(super) fn ref_power(r: &RawRow, omega: f64) -> Num {
    candidates_power(r, omega, None)
        .into_iter()
        .min_by(|a, b| a.1.hw.total_cmp(&b.1.hw))
        .map_or(
            Num {
                v: 0.0,
                hw: f64::INFINITY,
            },
            |c| c.1,
        )
}

pub(super) fn ref_thrust(r: &RawRow) -> Num {
    candidates_thrust(r, None)
        .into_iter()
        .min_by(|a, b| a.1.hw.total_cmp(&b.1.hw))
        .map_or(
            Num {
                v: 0.0,
                hw: f64::INFINITY,
            },
            |c| c.1,
        )
}

/// Power candidates in W (source, value, half-width). `cp` = Some((scale, n³)) adds Cp.
pub(super) fn candidates_power(
    r: &RawRow,
    omega: f64,
    cp: Option<(f64, f64)>,
) -> Vec<(Source, Num)> {
    let f = &r.f;
    let mut c = vec![
        (
            Source::PowerHp,
            Num {
                v: f[5].v * HP_TO_W,
                hw: f[5].hw * HP_TO_W,
            },
        ),
        (
            Source::TorqueInLbf,
            Num {
                v: f[6].v * INLBF_TO_NM * omega,
                hw: f[6].hw * INLBF_TO_NM * omega,
            },
        ),
    ];
    if r.n >= 14 {
        c.push((Source::PowerW, f[8]));
        c.push((
            Source::TorqueNm,
            Num {
                v: f[9].v * omega,
                hw: f[9].hw * omega,
            },
        ));
    }
    if let Some((scale, n3)) = cp {
        c.push((
            Source::Cp,
            Num {
                v: f[4].v * scale * n3,
                hw: f[4].hw * scale * n3,
            },
        ));
    }
    c
}

pub(super) fn candidates_thrust(r: &RawRow, ct: Option<(f64, f64)>) -> Vec<(Source, Num)> {
    let f = &r.f;
    let mut c = vec![(
        Source::ThrustLbf,
        Num {
            v: f[7].v * LBF_TO_N,
            hw: f[7].hw * LBF_TO_N,
        },
    )];
    if r.n >= 14 {
        c.push((Source::ThrustN, f[10]));
    }
    if let Some((scale, n2)) = ct {
        c.push((
            Source::Ct,
            Num {
                v: f[3].v * scale * n2,
                hw: f[3].hw * scale * n2,
            },
        ));
    }
    c
}

/// Fits ρD⁴ and ρD⁵ from the rows (see the module docs); returns (ct_scale, cp_scale, fitted).
pub(super) fn fit_scales(blocks: &[RawBlock], d_m: f64) -> (f64, f64, bool) {
    let mut kt = Vec::new();
    let mut kp = Vec::new();
    for b in blocks {
        let n = b.rpm / 60.0;
        let omega = rpm_to_rad_s(b.rpm);
        for r in &b.rows {
            let (ct, cp) = (r.f[3], r.f[4]);
            let p = ref_power(r, omega);
            if cp.v > 0.0 && p.v > 0.0 && cp.hw / cp.v + p.hw / p.v < 3e-3 {
                kp.push(p.v / (cp.v * n.powi(3)));
            }
            let t = ref_thrust(r);
            if ct.v > 0.0 && t.v > 0.0 && ct.hw / ct.v + t.hw / t.v < 3e-3 {
                kt.push(t.v / (ct.v * n * n));
            }
        }
    }
    let nominal = (APC_RHO_KG_M3 * d_m.powi(4), APC_RHO_KG_M3 * d_m.powi(5));
    if kt.len() < MIN_FIT_ROWS || kp.len() < MIN_FIT_ROWS {
        return (nominal.0, nominal.1, false);
    }
    match (median(kt), median(kp)) {
        (Some(t), Some(p)) => (t, p, true),
        _ => (nominal.0, nominal.1, false),
    }
}

pub(super) fn build_row(r: &RawRow, rpm: f64, ct_scale: f64, cp_scale: f64) -> PropRow {
    let f = &r.f;
    let n = rpm / 60.0;
    let omega = rpm_to_rad_s(rpm);
    let best = |c: Vec<(Source, Num)>| {
        c.into_iter()
            .min_by(|a, b| a.1.hw.total_cmp(&b.1.hw))
            .unwrap_or((Source::PowerHp, Num { v: 0.0, hw: 0.0 }))
    };
    let (psrc, p) = best(candidates_power(r, omega, Some((cp_scale, n.powi(3)))));
    let (tsrc, t) = best(candidates_thrust(r, Some((ct_scale, n * n))));
    let v2020 = r.n >= 14;
    let opt = |i: usize| (r.n > i).then_some(f[i].v);
    PropRow {
        line: r.line,
        airspeed_mps: f[0].v * MPH_TO_MPS,
        j: f[1].v,
        pe: f[2].v,
        ct: f[3].v,
        cp: f[4].v,
        power_w: p.v,
        torque_nm: p.v / omega,
        thrust_n: t.v,
        torque_source: psrc,
        torque_hw_nm: p.hw / omega,
        thrust_source: tsrc,
        thrust_hw_n: t.hw,
        printed: PrintedColumns {
            power_from_hp_w: f[5].v * HP_TO_W,
            torque_from_inlbf_nm: f[6].v * INLBF_TO_NM,
            thrust_from_lbf_n: f[7].v * LBF_TO_N,
            power_w: v2020.then_some(f[8].v),
            torque_nm: v2020.then_some(f[9].v),
            thrust_n: v2020.then_some(f[10].v),
            thrust_per_power_g_per_w: v2020.then_some(f[11].v),
            mach: v2020.then_some(f[12].v),
            reynolds: v2020.then_some(f[13].v),
            fom: opt(14),
        },
    }
}
