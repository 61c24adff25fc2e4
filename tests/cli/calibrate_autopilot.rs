//! `sortie calibrate` on ArduPilot DataFlash logs of a known vehicle, then `sortie check`
//! with the result: the path a PX4 or ArduPilot user takes (issue #18).
//!
//! The "flights" are `sortie check` runs of six triangle missions (4 to 14 m/s) on a
//! *true* vehicle — the shipped `quad-4s2p` made 20 % heavier, with twice its drag area
//! and 1.5 × its series resistance R₀ and short-branch R_S — written as DataFlash text logs the way ArduPilot
//! writes them (ORGN, POS in degrees and metres above sea level, NKF1 NED velocity, ATT
//! Euler angles in FRD/NED, BAT volts and amps, ESC rpm, EV armed/disarmed), with 5 s of
//! rest before arming and 4 s after disarming at the true avionics current. The
//! attitude is the one flatness gives the check's thrust: z_b ∥ m(a + g e_z) − f_drag, from the logged
//! positions' own differences (the test checks that its magnitude is the check's thrust).
//! The calibration starts from the shipped file and must find the true avionics current
//! (from the rests), the true mass, the true drag area (from the logged attitude), the pack's DC
//! resistance R₀ + R_S, and R₀, R_S, C_S each within three of its standard errors; the
//! replay of the true vehicle must give back the logged charge (the conventions are
//! right), the held-out pre-flight errors must be small (the route is read back off the
//! logs), and the written vehicle must fly a mission with a known prediction interval.
//! This tests the identification and the plumbing against a known truth, not the physics
//! (the logs come from the same model). A second test gives the flights long rests after
//! disarming and a pack larger than its file: `calibrate` must write the OCV curve that
//! the charge between the rests implies.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use sortie_energy::battery::BatteryParams;
use sortie_planner::check::{evaluate, CheckResult};
use sortie_planner::mission::Mission;
use sortie_planner::vehicle::FlightVehicle;

use crate::common::{read_json, root, shipped_vehicle_text, sortie, stderr};

const TRUE_MASS_KG: f64 = 0.9024; // 1.2 × 0.752
const TRUE_R0_OHM: f64 = 0.030; // 1.5 × 0.020 (pack)
const TRUE_CD_AREA_M2: f64 = 0.02; // 2 × 0.01
const TRUE_RS_OHM: f64 = 0.015; // 1.5 × 0.010 (pack; C_S kept at 2500 F)
/// The avionics current (the shipped file has none): drawn through every flight and alone
/// in the rests before arming and after disarming.
const TRUE_AUX_A: f64 = 0.5;
/// Rest before arming [s]; the rest after disarming is 4 s (too short for an OCV point).
const REST_BEFORE_S: f64 = 5.0;
const SPEEDS_MPS: [f64; 6] = [4.0, 6.0, 8.0, 10.0, 12.0, 14.0];
/// ENU origin of the logs: Zürich, 408 m above sea level.
const ORIGIN: (f64, f64, f64) = (47.3977, 8.5456, 408.0);

/// The shipped file with the true values in place of the given ones.
fn true_vehicle(dir: &Path) -> PathBuf {
    let mut text = shipped_vehicle_text("quad-4s2p.toml");
    for (from, to) in [
        ("mass_kg = 0.752", format!("mass_kg = {TRUE_MASS_KG}")),
        ("r0_ohm = 0.020", format!("r0_ohm = {TRUE_R0_OHM}")),
        (
            "cd_area_m2 = 0.01",
            format!("cd_area_m2 = {TRUE_CD_AREA_M2}"),
        ),
        ("rs_ohm = 0.010", format!("rs_ohm = {TRUE_RS_OHM}")),
        ("i_fcs_a = 0.0", format!("i_fcs_a = {TRUE_AUX_A}")),
    ] {
        assert!(text.contains(from), "{from}");
        text = text.replacen(from, &to, 1);
    }
    let p = dir.join("true-quad.toml");
    std::fs::write(&p, text).unwrap();
    p
}

/// A 200 m triangle at 30 m flown at `speed`, climbing at 2 m/s and descending at 1.5.
fn triangle(dir: &Path, vehicle: &Path, speed: f64) -> PathBuf {
    triangle_in_wind(dir, vehicle, speed, Wind::CALM)
}

/// A steady wind of `mps` from `from_deg` (compass, where it blows from).
#[derive(Debug, Clone, Copy)]
struct Wind {
    mps: f64,
    from_deg: f64,
}

impl Wind {
    const CALM: Wind = Wind {
        mps: 0.0,
        from_deg: 270.0,
    };

    /// The velocity of the air, ENU [m/s].
    fn enu(self) -> [f64; 3] {
        let d = self.from_deg.to_radians();
        [-self.mps * d.sin(), -self.mps * d.cos(), 0.0]
    }
}

/// [`triangle`] in the steady `wind`.
fn triangle_in_wind(dir: &Path, vehicle: &Path, speed: f64, wind: Wind) -> PathBuf {
    let Wind { mps, from_deg } = wind;
    let text = format!(
        "vehicle = {vehicle:?}\n\
         waypoints = [[0.0, 0.0, 0.0], [0.0, 0.0, 30.0], [200.0, 0.0, 30.0], \
         [200.0, 200.0, 30.0], [0.0, 0.0, 30.0], [0.0, 0.0, 0.0]]\n\
         leg_speeds_mps = [2.0, {speed}, {speed}, {speed}, 1.5]\n\
         hover_s = 0.0\n\
         dt_s = 0.05\n\
         [environment]\naltitude_m = {}\nwind_speed_mps = {mps}\nwind_from_deg = {from_deg}\n",
        ORIGIN.2
    );
    let p = dir.join(format!("triangle-{speed}-{mps}-{from_deg}.toml"));
    std::fs::write(&p, text).unwrap();
    p
}

/// One flight per speed of [`SPEEDS_MPS`], in its entry of `winds`, on the vehicle
/// `truth`, written to `DIR/logs/N.log` with `rest_after_s` of rest after disarming; the
/// folder and each flight's charge [Ah].
fn write_flights(
    dir: &Path,
    truth: &Path,
    winds: &[Wind],
    rest_after_s: f64,
) -> (PathBuf, Vec<f64>) {
    let fv_true = FlightVehicle::load(truth).unwrap_or_else(|e| panic!("{e}"));
    let b = &fv_true.vehicle.powertrain.battery.params;
    let logs = dir.join("logs");
    std::fs::create_dir(&logs).unwrap();
    let mut charges = Vec::new();
    for (i, (&v, &w)) in SPEEDS_MPS.iter().zip(winds).enumerate() {
        let mission = Mission::load(&triangle_in_wind(dir, truth, v, w)).unwrap();
        let r = evaluate(&mission, &fv_true).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(r.summary.end_reason.name(), "inputs_exhausted");
        charges.push(r.summary.charge_ah);
        let log = logs.join(format!("{}.log", i + 1));
        std::fs::write(&log, dataflash_text(&r, b, rest_after_s, w.enu())).unwrap();
    }
    (logs, charges)
}

/// Degrees of latitude and longitude per metre north and east at the origin (WGS 84).
fn deg_per_m() -> (f64, f64) {
    let (a, e2) = (6_378_137.0_f64, 6.694_379_990_14e-3_f64);
    let s = ORIGIN.0.to_radians().sin();
    let w = (1.0 - e2 * s * s).sqrt();
    let meridian = a * (1.0 - e2) / (w * w * w);
    let normal = a / w;
    (
        (1.0 / meridian).to_degrees(),
        (1.0 / (normal * ORIGIN.0.to_radians().cos())).to_degrees(),
    )
}

/// The check's flight of the pack `b` as an ArduPilot DataFlash text log (see the module
/// docs), with rests before arming and `rest_after_s` after disarming; `w` the mission's
/// (constant) wind, ENU [m/s], which the logged ground velocity carries and the drag does
/// not.
fn dataflash_text(r: &CheckResult, b: &BatteryParams, rest_after_s: f64, w: [f64; 3]) -> String {
    let s = &r.samples;
    let n = s.t_s.len();
    let d = |k: usize, c: usize, h: usize| {
        let (a, b) = (k.saturating_sub(h), (k + h).min(n - 1));
        (s.position_m[b][c] - s.position_m[a][c]) / (s.t_s[b] - s.t_s[a])
    };
    let vel: Vec<[f64; 3]> = (0..n)
        .map(|k| std::array::from_fn(|c| d(k, c, 1)))
        .collect();
    let mut out = String::from(
        "FMT, 128, 89, FMT, BBnNZ, Type,Length,Name,Format,Columns\n\
         FMT, 10, 24, ORGN, QBLLe, TimeUS,Type,Lat,Lng,Alt\n\
         FMT, 11, 31, POS, QLLfff, TimeUS,Lat,Lng,Alt,RelHomeAlt,RelOriginAlt\n\
         FMT, 12, 29, NKF1, QccCfff, TimeUS,Roll,Pitch,Yaw,VN,VE,VD\n\
         FMT, 13, 27, ATT, QccccCCCC, TimeUS,DesRoll,Roll,DesPitch,Pitch,DesYaw,Yaw,ErrRP,ErrYaw\n\
         FMT, 14, 23, BAT, Qfff, TimeUS,Volt,Curr,CurrTot\n\
         FMT, 15, 12, EV, QB, TimeUS,Id\n\
         FMT, 16, 16, ESC, QBf, TimeUS,Instance,RPM\n",
    );
    // Stamp 0 means "no time"; the rest before arming starts at 1 s.
    let us = |t: f64| (1e6 * (t + 1.0 + REST_BEFORE_S)).round() as u64;
    let (dlat, dlon) = deg_per_m();
    let (m, rho) = (r.mass_kg, r.rho_kg_m3);
    let cd = TRUE_CD_AREA_M2;
    writeln!(
        out,
        "ORGN, {}, 0, {}, {}, {}",
        us(0.0),
        ORIGIN.0,
        ORIGIN.1,
        ORIGIN.2
    )
    .unwrap();
    writeln!(out, "EV, {}, 10", us(0.0)).unwrap();
    let mut worst_thrust = 0.0_f64;
    for k in 0..n {
        let (p, v) = (s.position_m[k], vel[k]);
        // Acceleration from the velocities' own differences; thrust by flatness.
        let acc: [f64; 3] = std::array::from_fn(|c| {
            let (a, b) = (k.saturating_sub(1), (k + 1).min(n - 1));
            (vel[b][c] - vel[a][c]) / (s.t_s[b] - s.t_s[a])
        });
        // The drag acts on the air-relative velocity.
        let va: [f64; 3] = std::array::from_fn(|c| v[c] - w[c]);
        let speed = va.iter().map(|x| x * x).sum::<f64>().sqrt();
        let f: [f64; 3] = std::array::from_fn(|c| {
            let g = if c == 2 { 9.80665 } else { 0.0 };
            m * (acc[c] + g) + 0.5 * rho * cd * speed * va[c]
        });
        let t = f.iter().map(|x| x * x).sum::<f64>().sqrt();
        if k > 1 && k + 2 < n {
            worst_thrust = worst_thrust.max((t - s.thrust_n[k]).abs() / s.thrust_n[k]);
        }
        let (te, tn, tu) = (f[0] / t, f[1] / t, f[2] / t);
        // Yaw 0 (north): z_FRD in NED = (sθ cφ, −sφ, cθ cφ) = −thrust axis.
        let roll = te.asin().to_degrees();
        let pitch = (-tn).atan2(tu).to_degrees();
        let time = us(s.t_s[k]);
        let (lat, lon) = (ORIGIN.0 + p[1] * dlat, ORIGIN.1 + p[0] * dlon);
        let alt = ORIGIN.2 + p[2];
        writeln!(
            out,
            "POS, {time}, {lat:.9}, {lon:.9}, {alt}, {}, {}",
            p[2], p[2]
        )
        .unwrap();
        writeln!(
            out,
            "NKF1, {time}, {roll:.2}, {pitch:.2}, 0.0, {}, {}, {}",
            v[1], v[0], -v[2]
        )
        .unwrap();
        writeln!(
            out,
            "ATT, {time}, {roll:.2}, {roll:.2}, {pitch:.2}, {pitch:.2}, 0.0, 0.0, 0.0, 0.0"
        )
        .unwrap();
        // ESC telemetry in rpm, numbered as ArduPilot numbers its motors (not the file's
        // rotor order: the comparison is of the mean).
        for (e, w) in s.omega_rad_s[k].iter().rev().enumerate() {
            writeln!(
                out,
                "ESC, {time}, {e}, {}",
                w * 60.0 / std::f64::consts::TAU
            )
            .unwrap();
        }
    }
    assert!(
        worst_thrust < 0.02,
        "thrust from the positions off by {worst_thrust}"
    );
    let tr = &r.trace;
    let mut used_ah = 0.0;
    // At rest before arming: the pack relaxed, the avionics' current through R₀ only.
    let rest_v = tr.v_oc[0] - b.r0_ohm * TRUE_AUX_A;
    for j in 0..(REST_BEFORE_S / 0.2) as usize {
        let t = -REST_BEFORE_S + 0.2 * j as f64;
        writeln!(out, "BAT, {}, {rest_v}, {TRUE_AUX_A}, 0", us(t)).unwrap();
    }
    for k in 0..tr.t_s.len() {
        if k > 0 {
            used_ah += 0.5 * (tr.i_b[k] + tr.i_b[k - 1]) * (tr.t_s[k] - tr.t_s[k - 1]) / 3600.0;
        }
        let (v, i) = (tr.v_b[k], tr.i_b[k]);
        writeln!(
            out,
            "BAT, {}, {v}, {i}, {}",
            us(tr.t_s[k]),
            1000.0 * used_ah
        )
        .unwrap();
    }
    let end = tr.t_s.len() - 1;
    let t_end = tr.t_s[end];
    writeln!(out, "EV, {}, 11", us(t_end)).unwrap();
    // At rest after disarming: the RC branches relax (eq. 2–3 with the current's step
    // to the avionics' alone, in closed form).
    let (tau_s, tau_l) = (b.rs_ohm * b.cs_f, b.rl_ohm * b.cl_f);
    for j in 1..=(rest_after_s / 0.2).round() as usize {
        let dt = 0.2 * j as f64;
        let v =
            tr.v_oc[end] + tr.v_s[end] * (-dt / tau_s).exp() + tr.v_l[end] * (-dt / tau_l).exp()
                - b.r0_ohm * TRUE_AUX_A;
        writeln!(
            out,
            "BAT, {}, {v}, {TRUE_AUX_A}, {}",
            us(t_end + dt),
            1000.0 * used_ah
        )
        .unwrap();
    }
    out
}

/// `sortie calibrate LOGS --vehicle quad-4s2p.toml --folds 3 EXTRA… --out DIR/cal`, which
/// must succeed; the results folder.
fn calibrate_shipped(logs: &Path, dir: &Path, extra: &[&str]) -> PathBuf {
    let cal = dir.join("cal");
    let shipped = root().join("missions/vehicles/quad-4s2p.toml");
    let mut args = vec![
        "calibrate",
        logs.to_str().unwrap(),
        "--vehicle",
        shipped.to_str().unwrap(),
        "--folds",
        "3",
    ];
    args.extend_from_slice(extra);
    args.extend(["--out", cal.to_str().unwrap()]);
    let o = sortie(&args);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    cal
}

#[test]
fn calibrate_on_dataflash_logs_finds_the_true_vehicle_and_check_flies_it() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let truth = true_vehicle(dir);
    let (logs, charges) = write_flights(dir, &truth, &[Wind::CALM; 6], 4.0);

    // The replay of the true vehicle gives back the logged charge: the log's frames,
    // units and attitude are read as written.
    let out = dir.join("val");
    let o = sortie(&[
        "validate",
        "--log",
        logs.join("3.log").to_str().unwrap(),
        "--vehicle",
        truth.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v = read_json(&out.join("summary.json"));
    let e = v["charge_error_rel"]
        .as_f64()
        .unwrap_or_else(|| panic!("{v:#}"));
    assert!(e.abs() < 0.01, "true vehicle's replay: charge error {e}");
    // One log's attitude gives its drag area back (the file's, which wrote it).
    let d = &v["drag_from_attitude"];
    let cd = d["cd_area_m2"].as_f64().unwrap_or_else(|| panic!("{v:#}"));
    assert_eq!(
        d["file_cd_area_m2"].as_f64(),
        Some(TRUE_CD_AREA_M2),
        "{d:#}"
    );
    assert!(
        (cd / TRUE_CD_AREA_M2 - 1.0).abs() < 0.005,
        "one log's drag area {cd}"
    );
    let w = &v["rotor_speeds"];
    assert_eq!(w["escs"], 4, "{v:#}");
    let rel = w["rmse_rel"].as_f64().unwrap();
    eprintln!("true vehicle's replay: charge {e:+.2e}, mean rotor speed RMSE {rel:.2e}");
    assert!(rel < 0.01, "true vehicle's mean rotor speed RMSE {rel}");
    for f in [
        "rotor_speed.png",
        "rotor_speed.svg",
        "current.png",
        "voltage.png",
    ] {
        assert!(out.join(f).exists(), "{f}");
    }

    // Calibrate from the shipped file, mass unknown, three folds.
    let cal = calibrate_shipped(&logs, dir, &["--mass-unknown", "--rc-branch"]);
    let fv = FlightVehicle::load(&cal.join("vehicle.toml")).unwrap_or_else(|e| panic!("{e}"));
    let f = &fv.vehicle.file;
    let s = read_json(&cal.join("summary.json"));
    eprintln!(
        "identified mass {} kg (true {TRUE_MASS_KG}), R0 {} Ω (true {TRUE_R0_OHM}), drag area {:?}; \
         held-out pre-flight {:?}, replay {:?}",
        f.mass_kg,
        f.battery.r0_ohm,
        s["run"]["fit"]["fitted"]["cd_area_m2"],
        s["held_out_preflight_abs_error_median"],
        s["held_out_replay_abs_error_median"],
    );
    eprintln!("held-out pre-flight errors: {:?}", s["run"]["held_out"]);
    // Measured: mass −0.02 %, drag area −0.02 %, R₀ + R_S −0.9 % (R₀ +7 %, R_S −17 %: the
    // split is not determined by these steps, and the standard errors say so).
    assert!(
        (f.mass_kg / TRUE_MASS_KG - 1.0).abs() < 0.01,
        "mass {}",
        f.mass_kg
    );
    let b = &f.battery;
    let dc = b.r0_ohm + b.rs_ohm;
    assert!(
        (dc / (TRUE_R0_OHM + TRUE_RS_OHM) - 1.0).abs() < 0.03,
        "R0 + RS {dc}"
    );
    let se = |key: &str| {
        s["run"]["fit"]["uncertainty"]
            .as_array()
            .unwrap()
            .iter()
            .find(|u| u["key"] == key)
            .and_then(|u| u["std_error"].as_f64())
            .unwrap_or_else(|| panic!("{key}: no standard error"))
    };
    for (key, got, truth) in [
        ("battery.r0_ohm", b.r0_ohm, TRUE_R0_OHM),
        ("battery.rs_ohm", b.rs_ohm, TRUE_RS_OHM),
        ("battery.cs_f", b.cs_f, 2500.0),
    ] {
        let sigma = se(key);
        eprintln!("{key}: {got:.5} ± {sigma:.5} (true {truth})");
        assert!(
            (got - truth).abs() < 3.0 * sigma,
            "{key}: {got} ± {sigma}, true {truth}"
        );
    }
    // The avionics current from the twelve rests (the shipped file says 0 A); no OCV
    // point (the rests after disarming are shorter than 5 s), so the file's curve is kept.
    let rest = &s["run"]["rest"];
    assert_eq!(rest["aux"]["Ok"]["segments"], 12, "{rest:#}");
    assert!(
        (f.loads.i_fcs_a - TRUE_AUX_A).abs() < 1e-9,
        "i_fcs_a {}",
        f.loads.i_fcs_a
    );
    let why = rest["ocv"]["Err"]
        .as_str()
        .unwrap_or_else(|| panic!("{rest:#}"));
    assert!(why.starts_with("0 flights rest"), "{why}");
    // The drag area, read off the logged attitude (`sortie_validate::drag_tilt`): the
    // logs' attitude is flatness's for the true drag, so the tilt gives it back but for
    // the log's rounding (measured −0.02 %, 0.019996 m²). The jackknife's standard error
    // is the flights' disagreement, ≈ 0 on noise-free logs, so the bound is on the
    // value. (Fitted to the replays' charge, as before, it came out −11 %: a replay takes
    // the logged attitude, so its charge hardly depends on the drag area.)
    let cd = s["run"]["fit"]["fitted"]["cd_area_m2"].as_f64().unwrap();
    let sigma = se("airframe.drag.cd_area_m2");
    eprintln!("drag area {cd:.6} ± {sigma:.2e} (true {TRUE_CD_AREA_M2})");
    assert!(
        (cd / TRUE_CD_AREA_M2 - 1.0).abs() < 0.005 && sigma < 0.005 * TRUE_CD_AREA_M2,
        "drag area {cd} ± {sigma}"
    );
    let c = fv.vehicle.calibration.as_ref().expect("[calibration]");
    assert_eq!(c.flights, 6);
    assert!(
        c.preflight_charge_error_rel.iter().all(|e| e.abs() < 0.06),
        "{c:?}"
    );

    // `check` with the calibrated file: a known interval around the truth's charge.
    let mission = triangle(dir, &cal.join("vehicle.toml"), 8.0);
    let chk = dir.join("chk");
    let o = sortie(&[
        "check",
        mission.to_str().unwrap(),
        "--out",
        chk.to_str().unwrap(),
    ]);
    assert!(
        o.status.code() == Some(0) || o.status.code() == Some(1),
        "{}",
        stderr(&o)
    );
    let c = read_json(&chk.join("summary.json"));
    let pi = &c["prediction_interval"];
    assert_eq!(pi["known"], true, "{pi:#}");
    let q = c["charge_ah"].as_f64().unwrap();
    // The interval, from the held-out pre-flight errors of routes read back off the logs.
    // While the planner flew a 2 m/s climb at a mean 1.44 m/s the route read back (at the
    // logged mean rates) flew 3–5 % dearer than the planned mission and the interval sat
    // 4 % below the truth (`check::RAMP_ACCEL_FRACTION`). What is left: the held-out
    // errors are −1.1 … −2.2 % — the read-back climb rate is the logged mean over the
    // climbing rows, ramp included (the reading that fits the Matrice 100's slow
    // lift-off and final descent), below the rate these logs were planned at — so the
    // interval ends ≈ 1.1 % below the truth (0.5096–0.5157 Ah against 0.5216, point
    // 0.5213). Asserted: the point within 0.5 %, the interval's top within 2 %.
    let (lo, hi) = (
        pi["lower"]["charge_ah"].as_f64().unwrap(),
        pi["upper"]["charge_ah"].as_f64().unwrap(),
    );
    eprintln!(
        "interval {lo:.4}–{hi:.4} Ah, point {q:.4}, truth {:.4}",
        charges[2]
    );
    assert!(
        (q / charges[2] - 1.0).abs() < 0.005,
        "point {q} vs true {}",
        charges[2]
    );
    assert!(
        lo <= charges[2] && lo < hi && hi >= 0.98 * charges[2],
        "{lo}–{hi} vs true {}",
        charges[2]
    );
}

/// One triangle at 8 m/s in a 4 m/s west wind, logged with the ground velocity only (as
/// ArduPilot logs it): `validate --log` reads the drag area and the wind back off the
/// logged attitude together (`drag_from_attitude`; measured +0.2 % and 3.98 m/s), and
/// replays the flight in the wind the attitude implies at the file's drag area
/// (`replay_wind_en_mps`; measured 4.0005 m/s, charge error +0.07 %; replayed in calm air,
/// as before, +0.41 %).
#[test]
fn validate_reads_the_drag_area_and_the_wind_off_a_windy_log() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let truth = true_vehicle(dir);
    let fv_true = FlightVehicle::load(&truth).unwrap_or_else(|e| panic!("{e}"));
    let wind = Wind {
        mps: 4.0,
        from_deg: 270.0,
    };
    let mission = Mission::load(&triangle_in_wind(dir, &truth, 8.0, wind)).unwrap();
    let r = evaluate(&mission, &fv_true).unwrap_or_else(|e| panic!("{e}"));
    let log = dir.join("windy.log");
    let b = &fv_true.vehicle.powertrain.battery.params;
    std::fs::write(&log, dataflash_text(&r, b, 4.0, wind.enu())).unwrap();
    let out = dir.join("val");
    let o = sortie(&[
        "validate",
        "--log",
        log.to_str().unwrap(),
        "--vehicle",
        truth.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let d = read_json(&out.join("summary.json"))["drag_from_attitude"].clone();
    eprintln!("{d:#}");
    assert_eq!(d["airspeed"], "ground_speed_less_attitude_wind", "{d:#}");
    let cd = d["cd_area_m2"].as_f64().unwrap();
    let w = [
        d["wind_en_mps"][0].as_f64().unwrap(),
        d["wind_en_mps"][1].as_f64().unwrap(),
    ];
    assert!((cd / TRUE_CD_AREA_M2 - 1.0).abs() < 0.005, "drag area {cd}");
    assert!((w[0] - 4.0).hypot(w[1]) < 0.1, "wind {w:?}");
    let se = d["wind_std_error_mps"].as_f64().unwrap();
    assert!(se < 0.5, "the wind's standard error {se}");
    let v = read_json(&out.join("summary.json"));
    let rw = &v["replay_wind_en_mps"];
    let e = v["charge_error_rel"].as_f64().unwrap();
    eprintln!("replay wind {rw}, charge error {e:+.4}");
    assert!(
        (rw[0].as_f64().unwrap() - 4.0).hypot(rw[1].as_f64().unwrap()) < 0.05,
        "replay wind {rw}"
    );
    assert!(e.abs() < 0.002, "charge error {e}");
    // A west wind, as a pilot reads it: from 270°.
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("replayed in 4.0 m/s from 270°"), "{out}");
}

/// Six flights as in the first test, each in its own steady wind (3–5 m/s from six
/// directions), logged with the ground velocity only: `calibrate` reads each flight's wind
/// off its attitude together with the drag ([`sortie_validate::drag_tilt`]), replays each
/// flight in it, and flies each held-out flight's route read back off its log in the wind
/// its attitude implies at the fold's drag area. Measured: every wind to < 4 mm/s; the
/// held-out replays' charge errors −0.07 … +0.11 % (in calm air, as these logs were
/// replayed before, −1.6 … +1.6 %: the rotors' inflow and the body's drag at the ground
/// speed); the held-out pre-flight errors −1.0 … −2.1 %, the calm flights' −1.2 … −2.4 %
/// but for 0.2 points (what is left is the route reader's, above; in calm air they were
/// −2.5 … −0.1 %, the wind's cost and that bias cancelling on the fast flights, so the
/// bound below is the only one that holds either way).
#[test]
fn calibrate_reads_each_flights_wind_and_predicts_windy_routes() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let truth = true_vehicle(dir);
    let winds: Vec<Wind> = (0..6)
        .map(|i| Wind {
            mps: 3.0 + (i % 3) as f64,
            from_deg: 60.0 * i as f64,
        })
        .collect();
    let (logs, _) = write_flights(dir, &truth, &winds, 4.0);
    let cal = calibrate_shipped(&logs, dir, &["--mass-unknown"]);
    let s = read_json(&cal.join("summary.json"));
    let fit = &s["run"]["fit"];
    let read = fit["wind_per_flight"].as_array().unwrap();
    assert_eq!(read.len(), 6, "{read:?}");
    for (r, w) in read.iter().zip(&winds) {
        let (name, got) = (&r[0], &r[1]);
        let want = w.enu();
        let err = (got[0].as_f64().unwrap() - want[0]).hypot(got[1].as_f64().unwrap() - want[1]);
        eprintln!("flight {name}: wind {got} against {want:?}");
        assert!(err < 0.1, "flight {name}: wind {got} against {want:?}");
    }
    let fv = FlightVehicle::load(&cal.join("vehicle.toml")).unwrap_or_else(|e| panic!("{e}"));
    let f = &fv.vehicle.file;
    let cd = fit["fitted"]["cd_area_m2"].as_f64().unwrap();
    eprintln!("mass {} kg, drag area {cd}", f.mass_kg);
    assert!((cd / TRUE_CD_AREA_M2 - 1.0).abs() < 0.005, "drag area {cd}");
    assert!(
        (f.mass_kg / TRUE_MASS_KG - 1.0).abs() < 0.01,
        "mass {}",
        f.mass_kg
    );
    let held_out = |key: &str| -> Vec<f64> {
        s["run"]["held_out"]
            .as_array()
            .unwrap()
            .iter()
            .map(|h| h[key]["Ok"].as_f64().unwrap())
            .collect()
    };
    let (replay, preflight) = (
        held_out("replay_error_rel"),
        held_out("preflight_error_rel"),
    );
    eprintln!("held-out errors: replay {replay:?}, pre-flight {preflight:?}");
    assert!(replay.iter().all(|e| e.abs() < 0.003), "{replay:?}");
    assert!(preflight.iter().all(|e| e.abs() < 0.03), "{preflight:?}");
    // `check` of a windy route with the calibrated file against the truth's charge.
    let wind = Wind {
        mps: 4.0,
        from_deg: 90.0,
    };
    let fv_true = FlightVehicle::load(&truth).unwrap_or_else(|e| panic!("{e}"));
    let want = evaluate(
        &Mission::load(&triangle_in_wind(dir, &truth, 10.0, wind)).unwrap(),
        &fv_true,
    )
    .unwrap_or_else(|e| panic!("{e}"))
    .summary
    .charge_ah;
    let mission = triangle_in_wind(dir, &cal.join("vehicle.toml"), 10.0, wind);
    let got = evaluate(&Mission::load(&mission).unwrap(), &fv)
        .unwrap_or_else(|e| panic!("{e}"))
        .summary
        .charge_ah;
    eprintln!("windy check: {got:.4} Ah against the truth's {want:.4}");
    assert!((got / want - 1.0).abs() < 0.005, "{got} against {want}");
}

/// The OCV identification through the command: six flights of a pack 25 % larger than the
/// file says (5000 against 4000 mAh; otherwise the shipped `quad-4s2p` with the drag
/// area the logs' attitude is written with), resting 5 s
/// before arming and 10 s after disarming. Each flight starts full, so the rests pair the
/// full pack's voltage with the voltage after its charge Q; the file's capacity reads that
/// charge as Q/4000 mAh of SoC, so at a rest voltage u the identified curve must put
/// SoC 1 − (1 − s(u))·5000/4000, s(u) the true (and the file's) curve's SoC there —
/// found here by bisection on the true vehicle's OCV. Six pairs give one interval: its
/// top node is anchored at the file's SoC of the full pack's voltage (1), so the lowest
/// node is the one identified. The written file carries that curve.
#[test]
fn calibrate_identifies_the_ocv_curve_of_a_larger_pack_from_its_rests() {
    const TRUE_MAH: f64 = 5000.0;
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let mut text = shipped_vehicle_text("quad-4s2p.toml");
    for (from, to) in [
        (
            "capacity_mah = 4000.0",
            format!("capacity_mah = {TRUE_MAH}"),
        ),
        ("i_fcs_a = 0.0", format!("i_fcs_a = {TRUE_AUX_A}")),
        // The drag `dataflash_text` writes the attitude with.
        (
            "cd_area_m2 = 0.01",
            format!("cd_area_m2 = {TRUE_CD_AREA_M2}"),
        ),
    ] {
        assert!(text.contains(from), "{from}");
        text = text.replacen(from, &to, 1);
    }
    let truth = dir.join("true-pack.toml");
    std::fs::write(&truth, text).unwrap();
    let fv_true = FlightVehicle::load(&truth).unwrap_or_else(|e| panic!("{e}"));
    let (logs, _) = write_flights(dir, &truth, &[Wind::CALM; 6], 10.0);
    let cal = calibrate_shipped(&logs, dir, &[]);
    let s = read_json(&cal.join("summary.json"));
    let ocv = &s["run"]["rest"]["ocv"]["Ok"];
    assert_eq!(ocv["pairs"], 6, "{:#}", s["run"]["rest"]);
    let pack = &fv_true.vehicle.powertrain.battery.ocv;
    let true_soc = |u_cell: f64| {
        let (mut lo, mut hi) = (0.0, 1.0);
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if pack.eval(mid) < 4.0 * u_cell {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        0.5 * (lo + hi)
    };
    let nodes = ocv["node_v_cell"].as_array().unwrap();
    let socs = ocv["node_soc"].as_array().unwrap();
    let fv = FlightVehicle::load(&cal.join("vehicle.toml")).unwrap_or_else(|e| panic!("{e}"));
    let written = &fv.vehicle.powertrain.battery.ocv;
    for (u, got) in nodes.iter().zip(socs) {
        let (u, got) = (u.as_f64().unwrap(), got.as_f64().unwrap());
        let want = 1.0 - (1.0 - true_soc(u)) * TRUE_MAH / 4000.0;
        eprintln!(
            "node {u:.4} V/cell: SoC {got:.4}, expected {want:.4} (the file's curve {:.4})",
            true_soc(u)
        );
        assert!((got - want).abs() < 0.01, "{u} V: {got} against {want}");
        // The written vehicle's pack curve passes through the node.
        assert!(
            (written.eval(got) - 4.0 * u).abs() < 0.005,
            "{u} V: written OCV({got}) = {}",
            written.eval(got)
        );
    }
    // The lowest node is where the file's curve and the identified one differ most: by
    // more than twice the tolerance above (measured: 0.029; found 0.832 against the
    // expected 0.827, one interval over 3.99–4.16 V per cell), so the check could fail.
    let (u0, s0) = (nodes[0].as_f64().unwrap(), socs[0].as_f64().unwrap());
    assert!(true_soc(u0) - s0 > 0.02, "{u0}: {s0}");
    assert!(
        (fv.vehicle.file.loads.i_fcs_a - TRUE_AUX_A).abs() < 1e-9,
        "{}",
        fv.vehicle.file.loads.i_fcs_a
    );
}
