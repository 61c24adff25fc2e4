//! Which physically-motivated regressors explain the NeuroBEM rotor-speed residual?
//!
//! `cargo run --release -p sortie-validate --features research --example neurobem_regressors`
//!
//! Starts from the vehicle file's thrust law and geometry *without* its aerodynamic
//! moment and, for sets of regressors, fits on the first half of every segment (pooled)
//! and reports the rotor-speed RMSE (relative to the mean measured speed) on the training
//! and the held-out halves. Every regressor is computed from the logged state (no
//! measured rotor data) except `DA`, a diagnostic.
//!
//! Moment, per torque mode (the measured thrust mode u_a = Σ±T̂_i against the rigid-body
//! torque τ_a plus v, 1 — "base", the previous vehicle file — and):
//! `TV` T·v (blade flapping / rotor drag), `T1` T (CG offset, C_T spread), `VV` |v|·v
//! (quadratic), `W` body rates (rate damping), `SP` v_x², v_y², `PR` product of the other
//! two torques, `CV` τ_a·|v|², τ_a·T (lever / yaw ratio varying with speed and thrust),
//! `HV` other torques × v_x, v_y (rotor H-force moments), `DA` Σ±ω̇_i of the measured
//! rotors (rotor inertia), `DT` torque rate, `VB` battery voltage, `YQ` the yaw mode in
//! Ω² instead of thrust.
//!
//! Collective (measured collective thrust minus the required one): `t` T (C_T0 rescale),
//! `z` |v|·v_z (body drag along z_b), `p` T^1.5 (C_T depending on rotor speed), `r` dT/dt
//! (dynamic inflow), `d` Σω̇_i (measured, diagnostic), `a` T·V_⊥ and V_⊥|V_⊥| (axial
//! inflow), `q` T·|v|², `b` battery voltage.
//!
//! Also prints, for "base" and "TV T1 VV", the held-out error split into collective, roll,
//! pitch and yaw modes, their per-segment means, and their low-pass parts. `PERM=1`: the
//! base fit for every permutation of the logged motor columns instead.

#![allow(clippy::needless_range_loop)]

mod common;

use sortie_logs::neurobem::{segment_file, NeuroBemLog, STORED_SEGMENTS as SEGMENTS};
use sortie_validate::rotor_speeds::{row_state, AeroMoment, Split, ValidationModel};

const MODES: [[f64; 4]; 3] = [
    [-1.0, -1.0, 1.0, 1.0],
    [1.0, -1.0, 1.0, -1.0],
    [1.0, -1.0, -1.0, 1.0],
];

#[derive(Clone, Copy)]
struct Row {
    seg: usize,
    train: bool,
    t: f64,
    tau: [f64; 3],
    v: [f64; 3],
    w: [f64; 3],
    air: [[f64; 2]; 4],
    meas: [f64; 4],
    that: [f64; 4],
    dmot: [f64; 4],
    tdot: f64,
    taudot: [f64; 3],
    vbat: f64,
}

/// Least squares `y ≈ X β`.
fn lsq(x: &[Vec<f64>], y: &[f64]) -> Option<Vec<f64>> {
    // The library's SVD least squares (nalgebra), which refuses an ill-conditioned design.
    let rows: Vec<(Vec<f64>, f64)> = x.iter().cloned().zip(y.iter().copied()).collect();
    sortie_dynamics::linalg::lstsq(&rows).map(|(b, _)| b)
}

fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

fn mode_features(r: &Row, axis: usize, set: &str) -> Vec<f64> {
    let mut f = vec![r.tau[axis], r.v[0], r.v[1], r.v[2], 1.0];
    let s = norm(r.v);
    if set.contains("TV") {
        f.extend([r.t * r.v[0], r.t * r.v[1], r.t * r.v[2]]);
    }
    if set.contains("T1") {
        f.push(r.t);
    }
    if set.contains("W") {
        f.extend(r.w);
    }
    if set.contains("VV") {
        f.extend([s * r.v[0], s * r.v[1], s * r.v[2]]);
    }
    if set.contains("DM") {
        f.push((0..4).map(|k| MODES[2][k] * r.dmot[k]).sum());
    }
    if set.contains("DA") {
        f.push((0..4).map(|k| MODES[axis][k] * r.dmot[k]).sum());
    }
    if set.contains("DT") {
        f.push(r.taudot[axis]);
    }
    if set.contains("VB") {
        f.extend([r.vbat, r.vbat * r.t]);
    }
    if set.contains("HV") {
        let (b, c) = ((axis + 1) % 3, (axis + 2) % 3);
        f.extend([
            r.tau[b] * r.v[0],
            r.tau[b] * r.v[1],
            r.tau[c] * r.v[0],
            r.tau[c] * r.v[1],
        ]);
    }
    if set.contains("PR") {
        let (b, c) = ((axis + 1) % 3, (axis + 2) % 3);
        f.push(r.tau[b] * r.tau[c] * 100.0);
    }
    if set.contains("CV") {
        f.extend([r.tau[axis] * s * s, r.tau[axis] * r.t]);
    }
    if set.contains("SP") {
        // In-plane speed squared times the velocity direction components (even terms).
        f.extend([r.v[0] * r.v[0], r.v[1] * r.v[1]]);
    }
    f
}

fn coll_features(r: &Row, set: &str) -> Vec<f64> {
    let mut f = Vec::new();
    if set.contains('t') {
        f.push(r.t);
    }
    if set.contains('z') {
        f.push(norm(r.v) * r.v[2]);
    }
    if set.contains('p') {
        f.push(r.t.max(0.0).powf(1.5));
    }
    if set.contains('m') {
        f.push(r.t * (r.v[0] * r.v[0] + r.v[1] * r.v[1]));
    }
    if set.contains('d') {
        f.push(r.dmot.iter().sum());
    }
    if set.contains('r') {
        f.push(r.tdot);
    }
    if set.contains('b') {
        f.extend([r.vbat, r.vbat * r.t]);
    }
    if set.contains('a') {
        let vp = r.air.iter().map(|a| a[0]).sum::<f64>() / 4.0;
        f.extend([r.t * vp, vp * vp.abs()]);
    }
    if set.contains('q') {
        f.push(r.t * norm(r.v).powi(2));
    }
    if set.contains('c') {
        f.push(1.0);
    }
    f
}

type Error = Box<dyn std::error::Error>;

/// The moment regressor sets (module docs), alone or combined.
const MODE_SETS: [&str; 20] = [
    "base",
    "TV",
    "T1",
    "VV",
    "W",
    "SP",
    "PR",
    "CV",
    "HV",
    "DA",
    "DT",
    "VB",
    "YQ",
    "TV T1",
    "TV T1 VV",
    "TV T1 VV W",
    "TV T1 VV DA",
    "TV T1 VV DT",
    "TV T1 VV HV",
    "TV T1 VV VB",
];

/// The collective regressor sets (module docs; `-` none).
const COLL_SETS: [&str; 10] = ["-", "t", "tz", "tp", "tzp", "tr", "td", "ta", "tq", "tb"];

fn main() -> Result<(), Error> {
    let Some((dir, mut model)) = common::neurobem_study()? else {
        return Ok(());
    };
    model.aero_moment = AeroMoment::NONE;
    let mut rows = Vec::new();
    for (si, (seg, _)) in SEGMENTS.iter().enumerate() {
        let log = NeuroBemLog::read(segment_file(&dir, seg))?;
        rows.extend(segment_rows(&log, si, &model)?);
    }
    if std::env::var("PERM").is_ok() {
        return print_motor_permutations(&rows, &model);
    }
    let train: Vec<&Row> = rows.iter().filter(|r| r.train).collect();
    println!("rows {} (train {})", rows.len(), train.len());
    for cs in COLL_SETS {
        for ms in MODE_SETS {
            if cs != "-" && ms != "base" && ms != "TV T1 VV" {
                continue;
            }
            let fit = Fit::on(&train, ms, cs)?;
            let ev = Evaluation::of(&rows, &model, &fit, ms, cs)?;
            print_fit(ms, cs, fit.params, &ev);
            if cs == "-" && (ms == "base" || ms == "TV T1 VV") {
                print_heldout_modes(&ev);
                print_mean_mode_residuals(&rows, &ev);
                print_smoothed_modes(&rows, &ev);
                println!("   mode coefs: {:.5?}; coll {:.5?}", fit.coefs, fit.coll);
            }
        }
    }
    Ok(())
}

/// The study rows of segment `si` of `log` (its first half the training rows), with the
/// thrust and torque rates by central differences over ±4 rows.
fn segment_rows(log: &NeuroBemLog, si: usize, model: &ValidationModel) -> Result<Vec<Row>, Error> {
    let split = Split::FirstFraction {
        train_fraction: 0.5,
    };
    let (tr, _) = split.ranges(si, log.len())?;
    let states: Vec<_> = (0..log.len())
        .map(|i| row_state(log, model, i))
        .collect::<Result<_, _>>()?;
    let h = 4;
    let mut rows = Vec::with_capacity(log.len());
    for i in 0..log.len() {
        let st = states[i];
        let (a, b) = (i.saturating_sub(h), (i + h).min(log.len() - 1));
        let dt = log.t[b] - log.t[a];
        let tdot = (states[b].thrust_n - states[a].thrust_n) / dt;
        let taudot: [f64; 3] =
            std::array::from_fn(|k| (states[b].torque_nm[k] - states[a].torque_nm[k]) / dt);
        let meas = log.mot_rad_s[i];
        let that = std::array::from_fn(|k| {
            model.rotor_thrust_n(meas[k], st.rotor_air_m_s[k][0], st.rotor_air_m_s[k][1])
        });
        rows.push(Row {
            seg: si,
            train: tr.contains(&i),
            t: st.thrust_n,
            tau: st.torque_nm,
            v: st.vel_body_m_s,
            w: st.rates_rad_s,
            air: st.rotor_air_m_s,
            meas,
            that,
            dmot: log.dmot_rad_s2[i],
            tdot,
            taudot,
            vbat: log.vbat_v[i],
        });
    }
    Ok(rows)
}

/// `PERM=1`: the base fit for every permutation of the logged motor columns.
fn print_motor_permutations(rows: &[Row], model: &ValidationModel) -> Result<(), Error> {
    let mut perms = Vec::new();
    for a in 0..4 {
        for b in 0..4 {
            for c in 0..4 {
                for d in 0..4 {
                    let p = [a, b, c, d];
                    let mut q = p;
                    q.sort();
                    if q == [0, 1, 2, 3] {
                        perms.push(p);
                    }
                }
            }
        }
    }
    for p in perms {
        let pr: Vec<Row> = rows
            .iter()
            .map(|r| Row {
                meas: p.map(|k| r.meas[k]),
                that: p.map(|k| r.that[k]),
                dmot: p.map(|k| r.dmot[k]),
                ..*r
            })
            .collect();
        let tr: Vec<&Row> = pr.iter().filter(|r| r.train).collect();
        let mut line = format!("perm {p:?}:");
        let mut coefs = Vec::new();
        for axis in 0..3 {
            let x: Vec<Vec<f64>> = tr.iter().map(|r| mode_features(r, axis, "base")).collect();
            let y: Vec<f64> = tr
                .iter()
                .map(|r| (0..4).map(|k| MODES[axis][k] * r.that[k]).sum())
                .collect();
            coefs.push(lsq(&x, &y).ok_or("singular")?);
        }
        let (mut sq, mut ms, mut n) = (0.0, 0.0, 0.0);
        for r in pr.iter().filter(|r| !r.train) {
            let u: [f64; 3] = std::array::from_fn(|a| dot(&mode_features(r, a, "base"), &coefs[a]));
            for k in 0..4 {
                let ti = 0.25 * (r.t + (0..3).map(|a| MODES[a][k] * u[a]).sum::<f64>());
                let w = model.rotor_omega_rad_s(ti.max(0.0), r.air[k][0], r.air[k][1])?;
                sq += (w - r.meas[k]).powi(2);
                ms += r.meas[k];
                n += 1.0;
            }
        }
        line += &format!(
            " held {:.2} % levers {:.4} {:.4} {:.5}",
            100.0 * (sq / n).sqrt() / (ms / n),
            1.0 / coefs[0][0],
            1.0 / coefs[1][0],
            1.0 / coefs[2][0]
        );
        println!("{line}");
    }
    Ok(())
}

/// Σ x_j b_j.
fn dot(x: &[f64], b: &[f64]) -> f64 {
    x.iter().zip(b).map(|(x, b)| x * b).sum()
}

/// The collective, roll, pitch and yaw modes of a per-rotor error `e`: Σ e_i / 4 and
/// Σ ±e_i / 4.
fn modes_of(e: &[f64; 4]) -> [f64; 4] {
    let mut m = [e.iter().sum::<f64>() / 4.0, 0.0, 0.0, 0.0];
    for ax in 0..3 {
        m[ax + 1] = (0..4).map(|k| MODES[ax][k] * e[k]).sum::<f64>() / 4.0;
    }
    m
}

/// The moment and collective coefficients of one pair of regressor sets.
struct Fit {
    /// Per torque mode (roll, pitch, yaw).
    coefs: Vec<Vec<f64>>,
    /// Of the collective correction (empty for `-`).
    coll: Vec<f64>,
    /// The number of coefficients.
    params: usize,
}

impl Fit {
    /// Fits the moment set `ms` (each torque mode's measured thrust mode) and the
    /// collective set `cs` (measured minus required collective thrust) on `train`.
    fn on(train: &[&Row], ms: &str, cs: &str) -> Result<Fit, Error> {
        let mut coefs = Vec::new();
        let mut params = 0;
        for axis in 0..3 {
            let x: Vec<Vec<f64>> = train.iter().map(|r| mode_features(r, axis, ms)).collect();
            let yq = ms.contains("YQ") && axis == 2;
            let y: Vec<f64> = train
                .iter()
                .map(|r| {
                    (0..4)
                        .map(|k| {
                            MODES[axis][k]
                                * if yq {
                                    r.meas[k] * r.meas[k] * 1e-5
                                } else {
                                    r.that[k]
                                }
                        })
                        .sum()
                })
                .collect();
            let b = lsq(&x, &y).ok_or("singular mode fit")?;
            params += b.len();
            coefs.push(b);
        }
        let coll = if cs == "-" {
            Vec::new()
        } else {
            let x: Vec<Vec<f64>> = train.iter().map(|r| coll_features(r, cs)).collect();
            let y: Vec<f64> = train
                .iter()
                .map(|r| r.that.iter().sum::<f64>() - r.t)
                .collect();
            lsq(&x, &y).ok_or("singular coll fit")?
        };
        params += coll.len();
        Ok(Fit {
            coefs,
            coll,
            params,
        })
    }
}

/// A fit's rotor-speed errors on every row and their sums.
struct Evaluation {
    /// [sq, meas, n, -] per segment × (train, held-out): index 2·seg + held.
    sums: [[f64; 4]; 12],
    /// Per segment: held-out squared collective, roll, pitch, yaw mode errors (× 4).
    modes_sq: [[f64; 4]; 6],
    /// Per row: predicted minus measured rotor speed.
    evec: Vec<[f64; 4]>,
}

impl Evaluation {
    /// `fit` (of the sets `ms`, `cs`) on every row of `rows`.
    fn of(
        rows: &[Row],
        model: &ValidationModel,
        fit: &Fit,
        ms: &str,
        cs: &str,
    ) -> Result<Evaluation, Error> {
        let mut ev = Evaluation {
            sums: [[0.0_f64; 4]; 12],
            modes_sq: [[0.0_f64; 4]; 6],
            evec: Vec::with_capacity(rows.len()),
        };
        for r in rows {
            let w = predicted_speeds(r, model, fit, ms, cs)?;
            let e: [f64; 4] = std::array::from_fn(|k| w[k] - r.meas[k]);
            ev.evec.push(e);
            let idx = 2 * r.seg + usize::from(!r.train);
            ev.sums[idx][0] += e.iter().map(|x| x * x).sum::<f64>();
            ev.sums[idx][1] += r.meas.iter().sum::<f64>();
            ev.sums[idx][2] += 4.0;
            if !r.train {
                for (q, m) in modes_of(&e).iter().enumerate() {
                    ev.modes_sq[r.seg][q] += 4.0 * m * m;
                }
            }
        }
        Ok(ev)
    }

    /// rms / mean of one entry of `sums`.
    fn rel(s: &[f64; 4]) -> f64 {
        (s[0] / s[2]).sqrt() / (s[1] / s[2])
    }

    /// Pooled over the segments: the training (`held` 0) or held-out (1) rows.
    fn pooled(&self, held: usize) -> f64 {
        let mut t = [0.0; 4];
        for s in 0..6 {
            for j in 0..3 {
                t[j] += self.sums[2 * s + held][j];
            }
        }
        Self::rel(&t)
    }
}

/// The rotor speeds of row `r` under `fit`: its thrust modes allocated over the rotors
/// and each rotor's thrust through the rotor model; with `YQ`, the yaw mode is then
/// replaced in Ω² space.
fn predicted_speeds(
    r: &Row,
    model: &ValidationModel,
    fit: &Fit,
    ms: &str,
    cs: &str,
) -> Result<[f64; 4], Error> {
    let u: [f64; 3] = std::array::from_fn(|a| dot(&mode_features(r, a, ms), &fit.coefs[a]));
    let dc = dot(&coll_features(r, cs), &fit.coll);
    let tc = r.t + dc;
    let yq = ms.contains("YQ");
    let na = if yq { 2 } else { 3 };
    let mut w0 = [0.0; 4];
    for k in 0..4 {
        let ti = 0.25 * (tc + (0..na).map(|a| MODES[a][k] * u[a]).sum::<f64>());
        w0[k] = model.rotor_omega_rad_s(ti.max(0.0), r.air[k][0], r.air[k][1])?;
    }
    if yq {
        // Yaw mode in Ω² space, keeping the other Ω² modes of w0.
        let q: [f64; 4] = std::array::from_fn(|k| w0[k] * w0[k] * 1e-5);
        let cur: f64 = (0..4).map(|k| MODES[2][k] * q[k]).sum();
        for k in 0..4 {
            let qk = q[k] + 0.25 * MODES[2][k] * (u[2] - cur);
            w0[k] = (qk.max(0.0) / 1e-5).sqrt();
        }
    }
    Ok(w0)
}

/// One line per pair of sets: pooled train and held-out figures, then per segment.
fn print_fit(ms: &str, cs: &str, npar: usize, ev: &Evaluation) {
    let mut line = format!(
        "modes [{ms:14}] coll [{cs:5}] p={npar:2} | train {:.2} held {:.2} | held per seg",
        100.0 * ev.pooled(0),
        100.0 * ev.pooled(1)
    );
    for s in 0..6 {
        line += &format!(" {:.2}", 100.0 * Evaluation::rel(&ev.sums[2 * s + 1]));
    }
    line += " | train per seg";
    for s in 0..6 {
        line += &format!(" {:.2}", 100.0 * Evaluation::rel(&ev.sums[2 * s]));
    }
    println!("{line}");
}

/// The held-out error split into collective, roll, pitch and yaw modes, per segment
/// (% of the mean speed).
fn print_heldout_modes(ev: &Evaluation) {
    let mut l2 = String::from("   held-out modes (coll/roll/pitch/yaw, % of mean):");
    for s in 0..6 {
        let n = ev.sums[2 * s + 1][2];
        let mean = ev.sums[2 * s + 1][1] / n;
        l2 += &format!(
            " [{}]",
            ev.modes_sq[s]
                .iter()
                .map(|q| format!("{:.1}", 100.0 * (q / n).sqrt() / mean))
                .collect::<Vec<_>>()
                .join("/")
        );
    }
    println!("{l2}");
}

/// Per-segment mean mode residuals (training half, held-out half), % of the mean speed.
fn print_mean_mode_residuals(rows: &[Row], ev: &Evaluation) {
    let mut l4 = String::from("   mean mode residual train -> held (coll/roll/pitch/yaw):");
    for sg in 0..6 {
        let mut m = [[0.0; 4]; 2];
        let mut ms = [0.0; 2];
        for (j, r) in rows.iter().enumerate() {
            if r.seg != sg {
                continue;
            }
            let h = usize::from(!r.train);
            for (q, x) in modes_of(&ev.evec[j]).iter().enumerate() {
                m[h][q] += x;
            }
            ms[h] += r.meas.iter().sum::<f64>() / 4.0;
        }
        l4 += &format!(
            " [{}]",
            (0..4)
                .map(|q| format!(
                    "{:+.1}>{:+.1}",
                    100.0 * m[0][q] / ms[0],
                    100.0 * m[1][q] / ms[1]
                ))
                .collect::<Vec<_>>()
                .join(" ")
        );
    }
    println!("{l4}");
}

/// Low-pass part of the held-out mode residuals (centred moving averages of ±4, ±20 and
/// ±80 rows), per segment (% of the mean speed).
fn print_smoothed_modes(rows: &[Row], ev: &Evaluation) {
    for h in [4usize, 20, 80] {
        let mut l3 = format!("   smoothed +-{h} rows, held-out modes:");
        for sg in 0..6 {
            let idx: Vec<usize> = (0..rows.len())
                .filter(|&j| rows[j].seg == sg && !rows[j].train)
                .collect();
            let n = idx.len();
            let mean = idx
                .iter()
                .map(|&j| rows[j].meas.iter().sum::<f64>())
                .sum::<f64>()
                / (4.0 * n as f64);
            let mut sq = [0.0; 4];
            for p in 0..n {
                let (a, b) = (p.saturating_sub(h), (p + h + 1).min(n));
                let mut m = [0.0; 4];
                for &j in &idx[a..b] {
                    for (q, x) in modes_of(&ev.evec[j]).iter().enumerate() {
                        m[q] += x;
                    }
                }
                for q in 0..4 {
                    let v = m[q] / (b - a) as f64;
                    sq[q] += 4.0 * v * v;
                }
            }
            l3 += &format!(
                " [{}]",
                sq.iter()
                    .map(|q| format!("{:.1}", 100.0 * (q / (4.0 * n as f64)).sqrt() / mean))
                    .collect::<Vec<_>>()
                    .join("/")
            );
        }
        println!("{l3}");
    }
}
