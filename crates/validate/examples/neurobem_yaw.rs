//! Study of the NeuroBEM yaw and collective error modes (issue 4, items 2–4).
//!
//! `cargo run --release -p sortie-validate --features research --example neurobem_yaw`
//!
//! Starts from the vehicle file (thrust law, geometry, roll and pitch moments kept) and
//! refits only the yaw row on the first half of every segment, pooled, for three yaw
//! torque models, each allocated exactly (a 1-D Newton solve of the yaw row):
//! - `linear`: Q_i = c·T_i (the vehicle file's model; the control);
//! - `momentum`: Q_i = κ·P_i/Ω_i of the momentum-theory rotor at its own thrust and
//!   inflow (induced + climb + profile power, [`RotorModel::evaluate`]), κ fitted;
//! - `reynolds`: Q_i = c·T_i·(1 + a_s·Ω_i), a_s per spin direction (a grid, the best on the
//!   training rows' rotor-speed error kept).
//!
//! The yaw regressors are the vehicle file's (v, 1, T·v, T, |v|·v: 11). Then, for the
//! linear model, the correlation of the yaw-mode error (Σ s_i (Ω_i − Ω̂_i)/4, % of the mean
//! speed, and its 0.4 s moving average) with heading, arena position, height, time since
//! the start of the segment, the mean rotor speed and the battery voltage; and the mean
//! collective error per segment with its recording day, the collective error's correlations,
//! and the held-out rows near the ground. `BINS=1`: also 2 s means of the yaw-mode error
//! with height, speed, voltage and position.

#![allow(clippy::needless_range_loop)]

mod common;

use sortie_dynamics::rotor::RotorModel;
use sortie_logs::neurobem::{segment_file, NeuroBemLog, STORED_SEGMENTS as SEGMENTS};
use sortie_validate::rotor_speeds::{row_state, Split, ValidationModel};

/// Roll, pitch, yaw thrust modes over rotors 1..4 (1 BR, 2 FR, 3 BL, 4 FL); the yaw row is
/// also the spin sign s_i (rotors 1, 4 clockwise).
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
    air: [[f64; 2]; 4],
    meas: [f64; 4],
    that: [f64; 4],
    psi: f64,
    pos: [f64; 3],
    time: f64,
    vbat: f64,
}

#[derive(Clone, Copy, Debug)]
enum Yaw {
    Linear,
    Momentum,
    Reynolds([f64; 2]),
}

fn lsq(x: &[Vec<f64>], y: &[f64]) -> Option<Vec<f64>> {
    // The library's SVD least squares (nalgebra), which refuses an ill-conditioned design.
    let rows: Vec<(Vec<f64>, f64)> = x.iter().cloned().zip(y.iter().copied()).collect();
    sortie_dynamics::linalg::lstsq(&rows).map(|(b, _)| b)
}

fn regressors(r: &Row) -> Vec<f64> {
    let v = r.v;
    let s = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    let t = r.t;
    vec![
        v[0],
        v[1],
        v[2],
        1.0,
        t * v[0],
        t * v[1],
        t * v[2],
        t,
        s * v[0],
        s * v[1],
        s * v[2],
    ]
}

/// Yaw "shape" q_i(T_i) of rotor k (Q_i = κ q_i).
fn shape(
    model: &ValidationModel,
    rotor: &RotorModel,
    yaw: Yaw,
    k: usize,
    t: f64,
    air: [f64; 2],
) -> f64 {
    let t = t.max(0.0);
    match yaw {
        Yaw::Linear => t,
        Yaw::Momentum => rotor
            .evaluate(t, air[0], air[1], model.env.rho_kg_m3)
            .map_or(f64::NAN, |p| p.torque_nm),
        Yaw::Reynolds(a) => {
            let w = model
                .rotor_omega_rad_s(t, air[0], air[1])
                .unwrap_or(f64::NAN);
            let a = if MODES[2][k] > 0.0 { a[0] } else { a[1] };
            t * (1.0 + a * w)
        }
    }
}

/// Per-rotor thrusts of row `r`: roll and pitch modes from the linear mixer, the yaw mode
/// u solving κ Σ s_i q_i(T_i(u)) = τ_z − τ_aero,z by Newton (difference slope).
fn allocate(
    model: &ValidationModel,
    rotor: &RotorModel,
    yaw: Yaw,
    r: &Row,
    kappa: f64,
    c_lin: f64,
    yaw_aero: &[f64],
) -> [f64; 4] {
    let [x, y] = model.rotor_xy_m();
    let ur = r.tau[0] / y;
    let up = r.tau[1] / x;
    let g = regressors(r);
    let tz = r.tau[2] - g.iter().zip(yaw_aero).map(|(a, b)| a * b).sum::<f64>();
    let thr = |u: f64| -> [f64; 4] {
        std::array::from_fn(|k| {
            0.25 * (r.t + MODES[0][k] * ur + MODES[1][k] * up + MODES[2][k] * u)
        })
    };
    let f = |u: f64| -> f64 {
        let t = thr(u);
        kappa
            * (0..4)
                .map(|k| MODES[2][k] * shape(model, rotor, yaw, k, t[k], r.air[k]))
                .sum::<f64>()
            - tz
    };
    let mut u = tz / c_lin;
    if !matches!(yaw, Yaw::Linear) {
        for _ in 0..6 {
            let h = 1e-4;
            let f0 = f(u);
            let d = (f(u + h) - f0) / h;
            if !(d.abs() > 0.0 && f0.is_finite()) {
                break;
            }
            let step = f0 / d;
            u -= step;
            if step.abs() < 1e-9 {
                break;
            }
        }
    } else {
        u = tz / kappa;
    }
    thr(u)
}

struct Fitted {
    kappa: f64,
    yaw_aero: Vec<f64>,
}

fn fit_yaw(model: &ValidationModel, rotor: &RotorModel, yaw: Yaw, rows: &[Row]) -> Option<Fitted> {
    let tr: Vec<&Row> = rows.iter().filter(|r| r.train).collect();
    let x: Vec<Vec<f64>> = tr
        .iter()
        .map(|r| {
            let mut x = vec![r.tau[2]];
            x.extend(regressors(r));
            x
        })
        .collect();
    let y: Vec<f64> = tr
        .iter()
        .map(|r| {
            (0..4)
                .map(|k| MODES[2][k] * shape(model, rotor, yaw, k, r.that[k], r.air[k]))
                .sum()
        })
        .collect();
    let b = lsq(&x, &y)?;
    let kappa = 1.0 / b[0];
    Some(Fitted {
        kappa,
        yaw_aero: b[1..].iter().map(|v| -kappa * v).collect(),
    })
}

/// Per-row predicted speeds.
fn predict(
    model: &ValidationModel,
    rotor: &RotorModel,
    yaw: Yaw,
    f: &Fitted,
    c_lin: f64,
    r: &Row,
) -> [f64; 4] {
    let t = allocate(model, rotor, yaw, r, f.kappa, c_lin, &f.yaw_aero);
    std::array::from_fn(|k| {
        model
            .rotor_omega_rad_s(t[k].max(0.0), r.air[k][0], r.air[k][1])
            .unwrap_or(f64::NAN)
    })
}

/// (train, held-out) pooled rmse_rel and held-out per segment (%).
fn score(
    model: &ValidationModel,
    rotor: &RotorModel,
    yaw: Yaw,
    f: &Fitted,
    c_lin: f64,
    rows: &[Row],
) -> (f64, f64, [f64; 6], [f64; 6]) {
    let mut sq = [[0.0; 6]; 2];
    let mut ms = [[0.0; 6]; 2];
    let mut n = [[0.0; 6]; 2];
    for r in rows {
        let w = predict(model, rotor, yaw, f, c_lin, r);
        let h = usize::from(!r.train);
        for k in 0..4 {
            sq[h][r.seg] += (w[k] - r.meas[k]).powi(2);
            ms[h][r.seg] += r.meas[k];
            n[h][r.seg] += 1.0;
        }
    }
    let pooled = |h: usize| {
        let s: f64 = sq[h].iter().sum();
        let m: f64 = ms[h].iter().sum();
        let c: f64 = n[h].iter().sum();
        100.0 * (s / c).sqrt() / (m / c)
    };
    let per = |h: usize| -> [f64; 6] {
        std::array::from_fn(|s| 100.0 * (sq[h][s] / n[h][s]).sqrt() / (ms[h][s] / n[h][s]))
    };
    (pooled(0), pooled(1), per(0), per(1))
}

fn corr(x: &[f64], y: &[f64]) -> f64 {
    let n = x.len() as f64;
    let mx = x.iter().sum::<f64>() / n;
    let my = y.iter().sum::<f64>() / n;
    let (mut a, mut b, mut c) = (0.0, 0.0, 0.0);
    for (p, q) in x.iter().zip(y) {
        a += (p - mx) * (q - my);
        b += (p - mx).powi(2);
        c += (q - my).powi(2);
    }
    a / (b * c).sqrt()
}

type Error = Box<dyn std::error::Error>;

fn main() -> Result<(), Error> {
    let Some((dir, shipped)) = common::neurobem_study()? else {
        return Ok(());
    };
    let mut model = shipped;
    // Yaw row of the moment refitted below; roll and pitch kept.
    model.aero_moment.nm_per_m_s[2] = [0.0; 3];
    model.aero_moment.offset_nm[2] = 0.0;
    model.aero_moment.nm_per_n_m_s[2] = [0.0; 3];
    model.aero_moment.nm_per_n[2] = 0.0;
    model.aero_moment.nm_per_m2_s2[2] = [0.0; 3];
    let rotor = model.effective_rotor();
    let c_lin = shipped.mixer.torque_to_thrust_m();
    let mut rows = Vec::new();
    for (si, (seg, _)) in SEGMENTS.iter().enumerate() {
        let log = NeuroBemLog::read(segment_file(&dir, seg))?;
        rows.extend(segment_rows(&log, si, &model)?);
    }
    let study = Study {
        model,
        rotor,
        c_lin,
    };
    let lin = print_yaw_models(&study, &rows)?;
    // Diagnostics of the linear model's yaw and collective modes.
    let halves = print_yaw_mode_correlations(&study, &lin, &rows);
    print_collective_correlations(&halves);
    print_near_ground(&study, &lin, &rows);
    print_collective_by_day(&halves);
    Ok(())
}

/// The study rows of segment `si` of `log` (its first half the training rows).
fn segment_rows(log: &NeuroBemLog, si: usize, model: &ValidationModel) -> Result<Vec<Row>, Error> {
    let split = Split::FirstFraction {
        train_fraction: 0.5,
    };
    let (tr, _) = split.ranges(si, log.len())?;
    let mut rows = Vec::with_capacity(log.len());
    for i in 0..log.len() {
        let st = row_state(log, model, i)?;
        let meas = log.mot_rad_s[i];
        let that = std::array::from_fn(|k| {
            model.rotor_thrust_n(meas[k], st.rotor_air_m_s[k][0], st.rotor_air_m_s[k][1])
        });
        let [w, x, y, z] = log.quat_wxyz(i);
        rows.push(Row {
            seg: si,
            train: tr.contains(&i),
            t: st.thrust_n,
            tau: st.torque_nm,
            v: st.vel_body_m_s,
            air: st.rotor_air_m_s,
            meas,
            that,
            psi: (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z)),
            pos: log.pos[i],
            time: log.t[i] - log.t[0],
            vbat: log.vbat_v[i],
        });
    }
    Ok(rows)
}

/// The chain the yaw models are fitted in: the vehicle file's without its yaw moment row,
/// its effective rotor and its linear yaw torque ratio.
struct Study {
    model: ValidationModel,
    rotor: RotorModel,
    c_lin: f64,
}

impl Study {
    fn fit(&self, yaw: Yaw, rows: &[Row]) -> Option<Fitted> {
        fit_yaw(&self.model, &self.rotor, yaw, rows)
    }

    fn score(&self, yaw: Yaw, f: &Fitted, rows: &[Row]) -> (f64, f64, [f64; 6], [f64; 6]) {
        score(&self.model, &self.rotor, yaw, f, self.c_lin, rows)
    }

    /// The linear model's (`lin`) predicted speeds of row `r`.
    fn predict_linear(&self, lin: &Fitted, r: &Row) -> [f64; 4] {
        predict(&self.model, &self.rotor, Yaw::Linear, lin, self.c_lin, r)
    }
}

/// The three yaw torque models, each fitted on the training halves; returns the linear
/// one's fit (the diagnostics' model).
fn print_yaw_models(study: &Study, rows: &[Row]) -> Result<Fitted, Error> {
    println!("Yaw torque model (yaw row refitted on the first halves; pooled train / held-out %, held-out per segment):");
    let lin = study.fit(Yaw::Linear, rows).ok_or("singular")?;
    let s = study.score(Yaw::Linear, &lin, rows);
    println!(
        "  linear   c = {:.5} m       | {:.2} / {:.2} | {:.2?}",
        lin.kappa, s.0, s.1, s.3
    );
    let mt = study.fit(Yaw::Momentum, rows).ok_or("singular")?;
    let s = study.score(Yaw::Momentum, &mt, rows);
    println!(
        "  momentum kappa = {:.4}      | {:.2} / {:.2} | {:.2?}",
        mt.kappa, s.0, s.1, s.3
    );
    if let Some(a) = best_reynolds(study, rows) {
        let y = Yaw::Reynolds(a);
        let f = study.fit(y, rows).ok_or("singular")?;
        let s = study.score(y, &f, rows);
        println!(
            "  reynolds c = {:.5} m, a_cw = {:.1e}, a_ccw = {:.1e} s/rad (best training of a 7x7 grid) | {:.2} / {:.2} | {:.2?}",
            f.kappa, a[0], a[1], s.0, s.1, s.3
        );
    }
    Ok(lin)
}

/// The `reynolds` model's (a_cw, a_ccw) of a 7×7 grid with the smallest training error.
fn best_reynolds(study: &Study, rows: &[Row]) -> Option<[f64; 2]> {
    let mut best: Option<([f64; 2], f64)> = None;
    let grid = [-4e-4, -2e-4, -1e-4, 0.0, 1e-4, 2e-4, 4e-4];
    for a in grid {
        for b in grid {
            let y = Yaw::Reynolds([a, b]);
            let Some(f) = study.fit(y, rows) else {
                continue;
            };
            let s = study.score(y, &f, rows);
            if best.is_none_or(|bb| s.0 < bb.1) {
                best = Some(([a, b], s.0));
            }
        }
    }
    best.map(|(a, _)| a)
}

/// The linear model's errors on one half of one segment, % of the half's mean speed.
struct HalfErrors<'a> {
    seg: usize,
    train: bool,
    rows: Vec<&'a Row>,
    /// Yaw-mode error Σ s_i (Ω̂_i − Ω_i)/4 of each row.
    yaw: Vec<f64>,
    /// Collective error Σ (Ω̂_i − Ω_i)/4 of each row.
    coll: Vec<f64>,
    /// The mean collective error.
    coll_mean: f64,
}

impl<'a> HalfErrors<'a> {
    fn of(study: &Study, lin: &Fitted, rows: &'a [Row], seg: usize, train: bool) -> Self {
        let rs: Vec<&Row> = rows
            .iter()
            .filter(|r| r.seg == seg && r.train == train)
            .collect();
        let mean_w = rs
            .iter()
            .map(|r| r.meas.iter().sum::<f64>() / 4.0)
            .sum::<f64>()
            / rs.len() as f64;
        let mut ey = Vec::with_capacity(rs.len());
        let mut ecs = Vec::with_capacity(rs.len());
        let mut ec = 0.0;
        for r in &rs {
            let w = study.predict_linear(lin, r);
            let e: [f64; 4] = std::array::from_fn(|k| w[k] - r.meas[k]);
            ey.push(100.0 * (0..4).map(|k| MODES[2][k] * e[k]).sum::<f64>() / 4.0 / mean_w);
            ec += 100.0 * e.iter().sum::<f64>() / 4.0 / mean_w;
            ecs.push(100.0 * e.iter().sum::<f64>() / 4.0 / mean_w);
        }
        let coll_mean = ec / rs.len() as f64;
        HalfErrors {
            seg,
            train,
            rows: rs,
            yaw: ey,
            coll: ecs,
            coll_mean,
        }
    }

    fn half(&self) -> &'static str {
        if self.train {
            "train"
        } else {
            "held"
        }
    }
}

/// The linear model's yaw-mode error per segment and half, its correlations with
/// heading, position, time, mean speed and voltage (and of its 0.4 s moving average);
/// `BINS=1`: its 2 s means too. Returns the halves' errors, segment by segment, the
/// training half first.
fn print_yaw_mode_correlations<'a>(
    study: &Study,
    lin: &Fitted,
    rows: &'a [Row],
) -> Vec<HalfErrors<'a>> {
    println!("\nYaw-mode error of the linear model (sum s_i (W_i - W^_i)/4, % of the segment's mean speed): correlation r");
    println!("  {:13} {:>6} | {:>6} {:>6} {:>6} {:>6} {:>6} {:>6} {:>6} {:>6} | same, 0.4 s moving average", "segment", "half", "sin psi", "cos psi", "x", "y", "z", "time", "mean W", "vbat");
    let mut halves = Vec::new();
    for (si, (_, name)) in SEGMENTS.iter().enumerate() {
        for half in [true, false] {
            let h = HalfErrors::of(study, lin, rows, si, half);
            print_yaw_mode_half(name, &h);
            halves.push(h);
        }
    }
    halves
}

/// One line of [`print_yaw_mode_correlations`] (after its bins, with `BINS=1`).
fn print_yaw_mode_half(name: &str, h: &HalfErrors) {
    let (rs, ey) = (&h.rows, &h.yaw);
    let w = 100; // ±0.2 s at 400 Hz
    let ma: Vec<f64> = (0..ey.len())
        .map(|i| {
            let (a, b) = (i.saturating_sub(w), (i + w + 1).min(ey.len()));
            ey[a..b].iter().sum::<f64>() / (b - a) as f64
        })
        .collect();
    let feats: [Vec<f64>; 8] = [
        rs.iter().map(|r| r.psi.sin()).collect(),
        rs.iter().map(|r| r.psi.cos()).collect(),
        rs.iter().map(|r| r.pos[0]).collect(),
        rs.iter().map(|r| r.pos[1]).collect(),
        rs.iter().map(|r| r.pos[2]).collect(),
        rs.iter().map(|r| r.time).collect(),
        rs.iter()
            .map(|r| r.meas.iter().sum::<f64>() / 4.0)
            .collect(),
        rs.iter().map(|r| r.vbat).collect(),
    ];
    let c1: Vec<String> = feats
        .iter()
        .map(|f| format!("{:+.2}", corr(f, ey)))
        .collect();
    let c2: Vec<String> = feats
        .iter()
        .map(|f| format!("{:+.2}", corr(f, &ma)))
        .collect();
    let rms = (ey.iter().map(|e| e * e).sum::<f64>() / ey.len() as f64).sqrt();
    if std::env::var("BINS").is_ok() {
        print_yaw_mode_bins(h);
    }
    println!(
        "  {name:13} {:>6} rms {rms:.2} % | {} | {}",
        h.half(),
        c1.join(" "),
        c2.join(" ")
    );
}

/// `BINS=1`: 2 s means of the yaw-mode error, height, mean speed, voltage and position.
fn print_yaw_mode_bins(h: &HalfErrors) {
    let (rs, ey) = (&h.rows, &h.yaw);
    for c in (0..ey.len()).step_by(800) {
        let e = (c + 800).min(ey.len());
        let m =
            |f: &dyn Fn(&Row) -> f64| rs[c..e].iter().map(|r| f(r)).sum::<f64>() / (e - c) as f64;
        println!(
            "    bin t {:6.1} s: yaw err {:+.2} %  z {:.2} m  W {:.0}  vbat {:.2}  x {:+.2} y {:+.2}",
            rs[c].time,
            ey[c..e].iter().sum::<f64>() / (e - c) as f64,
            m(&|r| r.pos[2]),
            m(&|r| r.meas.iter().sum::<f64>() / 4.0),
            m(&|r| r.vbat),
            m(&|r| r.pos[0]),
            m(&|r| r.pos[1])
        );
    }
}

/// The collective-mode error of each half: rms and correlations with thrust, speed,
/// inflow and height.
fn print_collective_correlations(halves: &[HalfErrors]) {
    println!("\nCollective-mode error (sum (W_i - W^_i)/4, %): rms and correlation r with T, |v|, v_z (body), mean V_perp, |v|^2, T |v|^2, z");
    for h in halves {
        let (rs, ec) = (&h.rows, &h.coll);
        let f = |g: &dyn Fn(&Row) -> f64| -> Vec<f64> { rs.iter().map(|r| g(r)).collect() };
        let sp = |r: &Row| (r.v[0] * r.v[0] + r.v[1] * r.v[1] + r.v[2] * r.v[2]).sqrt();
        let feats: [Vec<f64>; 7] = [
            f(&|r| r.t),
            f(&|r| sp(r)),
            f(&|r| r.v[2]),
            f(&|r| r.air.iter().map(|a| a[0]).sum::<f64>() / 4.0),
            f(&|r| sp(r) * sp(r)),
            f(&|r| r.t * sp(r) * sp(r)),
            f(&|r| r.pos[2]),
        ];
        let c: Vec<String> = feats
            .iter()
            .map(|x| format!("{:+.2}", corr(x, ec)))
            .collect();
        let rms = (ec.iter().map(|e| e * e).sum::<f64>() / ec.len() as f64).sqrt();
        println!(
            "  {:13} {:>5} rms {rms:.2} % | {}",
            SEGMENTS[h.seg].1,
            h.half(),
            c.join(" ")
        );
    }
}

/// The held-out error with and without the rows near the ground (logged z < 0.5 m), and
/// those rows' mean yaw-mode error.
fn print_near_ground(study: &Study, lin: &Fitted, rows: &[Row]) {
    println!("\nNear the ground (logged height z < 0.5 m: the landings at the ends of segments 1-3, held-out halves only), linear model:");
    for (si, (_, name)) in SEGMENTS.iter().enumerate() {
        let (mut sq, mut ms, mut n, mut low, mut ylow) =
            ([0.0; 2], [0.0; 2], [0.0; 2], 0usize, 0.0);
        for r in rows.iter().filter(|r| r.seg == si && !r.train) {
            let w = study.predict_linear(lin, r);
            let g = usize::from(r.pos[2] < 0.5);
            if g == 1 {
                low += 1;
                ylow += (0..4)
                    .map(|k| MODES[2][k] * (w[k] - r.meas[k]))
                    .sum::<f64>()
                    / 4.0;
            }
            for k in 0..4 {
                sq[0] += (w[k] - r.meas[k]).powi(2);
                ms[0] += r.meas[k];
                n[0] += 1.0;
                if g == 0 {
                    sq[1] += (w[k] - r.meas[k]).powi(2);
                    ms[1] += r.meas[k];
                    n[1] += 1.0;
                }
            }
        }
        let rel = |h: usize| 100.0 * (sq[h] / n[h]).sqrt() / (ms[h] / n[h]);
        println!(
            "  {name:13} held-out {:.2} %, without the {low} rows below 0.5 m {:.2} % (their mean yaw-mode error {:+.1} rad/s)",
            rel(0),
            rel(1),
            if low > 0 { ylow / low as f64 } else { 0.0 }
        );
    }
}

/// The mean collective error of each segment's halves, with its recording day.
fn print_collective_by_day(halves: &[HalfErrors]) {
    println!("\nMean collective error (sum (W_i - W^_i)/4, % of the mean speed) by recording day:");
    let mut coll = [[0.0f64; 2]; 6];
    for h in halves {
        coll[h.seg][usize::from(!h.train)] = h.coll_mean;
    }
    for (si, (seg, name)) in SEGMENTS.iter().enumerate() {
        println!(
            "  {} {seg} {name:13} train {:+.2} % held-out {:+.2} %",
            &seg[..10],
            coll[si][0],
            coll[si][1]
        );
    }
}
