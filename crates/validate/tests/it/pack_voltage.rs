//! The pack-voltage validation and fit (`sortie_validate::pack_voltage`) against closed
//! forms and against synthetic logs of a known pack. The six real NeuroBEM segments:
//! `tests/recorded/neurobem_voltage.rs` (root package), which needs the data folder.

use std::path::{Path, PathBuf};

use sortie_energy::{Powertrain, RotorInputs};
use sortie_planner::vehicle::Vehicle;
use sortie_validate::pack_voltage::{
    fit_pack_loads, predict_voltage, FreeParameters, InitialStateRule, MeasurementSmoothing,
    PackFitOptions, PackLoad, PackParams, PackVoltageError, Polarization, SMOOTHING_GRID_ROWS,
};
use sortie_validate::rotor_speeds::Split;

/// The NeuroBEM vehicle file's powertrain (4S, CALCE cell OCV table, Table I pack).
fn powertrain() -> Powertrain {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    Vehicle::load(&root.join("missions/vehicles/neurobem-quad.toml"))
        .expect("vehicle file")
        .powertrain
}

/// Starts from the first row alone, the RC branches at rest (t₀ = 0 below).
const FIRST_ROW_AT_REST: InitialStateRule = InitialStateRule {
    window_s: 0.0,
    polarization: Polarization::AtRest,
};

/// A constant-current step of `i_a` at row `k_step` (no rotor load: zero speeds and
/// torques draw nothing, so the battery current is the auxiliary current exactly): the
/// predicted voltage is the closed-form response of eq. (1)–(4),
/// `V(t) = OCV(SoC₀ − I t/C) − R₀ I − R_S I (1 − e^{−t/τ_S}) − R_L I (1 − e^{−t/τ_L})`,
/// t counted from the step (the zero-order hold is exact at the samples).
#[test]
fn constant_current_step_follows_the_rc_exponentials() {
    let pt = powertrain();
    let p = pt.battery.params;
    let (dt, n, k_step, i_a) = (0.01, 6000, 100, 20.0);
    let aux: Vec<f64> = (0..n).map(|k| if k < k_step { 0.0 } else { i_a }).collect();
    let inputs = RotorInputs::new(dt, 4, vec![0.0; 4 * n], vec![0.0; 4 * n], Some(aux)).unwrap();
    let soc0 = 0.8;
    let v0 = pt.battery.ocv.eval(soc0);
    let t: Vec<f64> = (0..n).map(|k| k as f64 * dt).collect();
    let load = PackLoad::new(PathBuf::from("step"), t, vec![v0; n], inputs).unwrap();
    let pred = predict_voltage(&pt, &load, &FIRST_ROW_AT_REST).unwrap();
    assert!(
        (pred.initial.soc - soc0).abs() < 1e-9,
        "{}",
        pred.initial.soc
    );
    assert!(!pred.initial.soc_clamped);
    let (tau_s, tau_l) = (p.rs_ohm * p.cs_f, p.rl_ohm * p.cl_f);
    let mut worst: f64 = 0.0;
    for k in 0..n {
        let want = if k <= k_step {
            // Rest, and the step's own row: V_B,k sees I_B,k−1 = 0.
            v0
        } else {
            let m = (k - k_step) as f64;
            let t = m * dt;
            let soc = pred.initial.soc - i_a * t / p.capacity_as;
            pt.battery.ocv.eval(soc)
                - p.r0_ohm * i_a
                - p.rs_ohm * i_a * (1.0 - (-t / tau_s).exp())
                - p.rl_ohm * i_a * (1.0 - (-t / tau_l).exp())
        };
        worst = worst.max((pred.v_pred_v[k] - want).abs());
        assert!((pred.i_pred_a[k] - load.inputs.i_aux(k).unwrap()).abs() < 1e-12);
    }
    assert!(
        worst < 1e-9,
        "largest deviation from the closed form: {worst} V"
    );
    // The step's instant drop is R₀·I; the branches and the OCV add under 1 % of it in
    // the first 10 ms, and the rest of the 60 s sag.
    let drop = pred.v_pred_v[k_step] - pred.v_pred_v[k_step + 1];
    let rest = drop - p.r0_ohm * i_a;
    assert!(rest > 0.0 && rest < 0.01 * p.r0_ohm * i_a, "{drop} V");
    // Metrics: measured held at v0, so the RMSE is the sag's RMS (an independent sum).
    let m = pred.metrics(0..n).unwrap();
    let rms = (pred.v_pred_v.iter().map(|v| (v - v0).powi(2)).sum::<f64>() / n as f64).sqrt();
    assert!((m.voltage_rmse_v - rms).abs() < 1e-12);
    assert!((m.voltage_rmse_rel - rms / v0).abs() < 1e-12);
    assert!((m.mean_current_a - i_a * (n - k_step) as f64 / n as f64).abs() < 1e-9);
}

/// Rotor inputs that draw a varying power (steps of 2–6 s and a slow sine), so that the
/// current depends on the terminal voltage as in flight.
fn varying_load(rows: usize, dt: f64, phase: f64) -> RotorInputs {
    let mut omega = Vec::with_capacity(4 * rows);
    let mut torque = Vec::with_capacity(4 * rows);
    for k in 0..rows {
        let t = k as f64 * dt;
        let level = match ((t + phase) / 2.5) as usize % 4 {
            0 => 0.015,
            1 => 0.05,
            2 => 0.03,
            _ => 0.07,
        };
        let q = level * (1.0 + 0.2 * (0.7 * t).sin());
        for _ in 0..4 {
            omega.push(1500.0 + 4000.0 * q);
            torque.push(q);
        }
    }
    RotorInputs::new(dt, 4, omega, torque, None).unwrap()
}

/// A log whose "measured" voltage is `truth`'s prediction over `inputs`, self-consistent
/// with the initial-state rule (first row alone, t₀ = 0).
fn synthetic_log(name: &str, truth: &Powertrain, inputs: RotorInputs) -> PackLoad {
    let n = inputs.len();
    let t: Vec<f64> = (0..n).map(|k| k as f64 * inputs.dt_s()).collect();
    let placeholder = PackLoad::new(
        PathBuf::from(name),
        t.clone(),
        vec![16.2; n],
        inputs.clone(),
    )
    .unwrap();
    let v = predict_voltage(truth, &placeholder, &FIRST_ROW_AT_REST)
        .unwrap()
        .v_pred_v;
    assert!((v[0] - 16.2).abs() < 1e-12, "the first row is the rule's V̄");
    PackLoad::new(PathBuf::from(name), t, v, inputs).unwrap()
}

/// The synthetic logs' true pack (far from the vehicle file's) and its powertrain.
fn known_pack(pt: &Powertrain) -> (PackParams, Powertrain) {
    let truth = PackParams {
        r0_ohm: 0.031,
        rs_ohm: 0.0125,
        cs_f: 160.0,
        capacity_mah: 1500.0,
        ..PackParams::of(pt)
    };
    (truth, truth.apply(pt).unwrap())
}

/// A pack with known R₀, R_S, C_S and capacity generates two logs; fitted on the first
/// from the vehicle file's values (R₀ 0.02 Ω, R_S 0.01 Ω, C_S 2500 F, 4000 mAh), the fit
/// lands on the truth and predicts the held-out second log exactly.
#[test]
fn fit_recovers_a_known_pack_from_a_synthetic_log() {
    let pt = powertrain();
    let (truth, truth_pt) = known_pack(&pt);
    let dt = 0.01;
    let loads = vec![
        synthetic_log("train", &truth_pt, varying_load(4000, dt, 0.0)),
        synthetic_log("held-out", &truth_pt, varying_load(3000, dt, 1.3)),
    ];
    // The truth is far from the start: the vehicle pack misses these logs by > 1 %.
    let vehicle = predict_voltage(&pt, &loads[1], &FIRST_ROW_AT_REST).unwrap();
    assert!(vehicle.metrics(0..3000).unwrap().voltage_rmse_rel > 0.01);
    let opts = PackFitOptions {
        split: Split::Logs { train: vec![0] },
        initial: FIRST_ROW_AT_REST,
        ..PackFitOptions::default()
    };
    assert_eq!(
        opts.free,
        FreeParameters {
            rl_ohm: false,
            cl_f: false,
            ..FreeParameters::ALL
        }
    );
    let fit = fit_pack_loads(&loads, &pt, &opts).unwrap();
    assert!(fit.converged, "{fit:?}");
    let got = fit.pack.to_array();
    for (k, (g, w)) in got.iter().zip(truth.to_array()).enumerate() {
        assert!(
            (g - w).abs() <= 1e-4 * w,
            "{}: fitted {g}, truth {w}",
            PackParams::KEYS[k]
        );
    }
    // R_L and C_L were not free: they keep the file's values and report no error.
    for p in &fit.parameters[3..5] {
        assert!(p.std_error.is_none() && p.value == p.start, "{p:?}");
    }
    for p in fit.parameters.iter().filter(|p| p.std_error.is_some()) {
        assert!(
            p.std_error.unwrap() < 1e-3 * p.value && !p.at_bound,
            "{p:?}"
        );
    }
    assert!(fit.train_rmse_v < 1e-5, "{}", fit.train_rmse_v);
    let held = fit.logs[1].heldout.unwrap();
    assert_eq!(held.rows, 3000);
    assert!(held.voltage_rmse_rel < 1e-5, "{held:?}");
    assert!(fit.logs[1].vehicle_heldout.unwrap().voltage_rmse_rel > 0.01);
    assert!(fit.logs[0].heldout.is_none() && fit.logs[1].train.is_none());
}

/// A log whose measured voltage is the truth's smoothed over ±30 rows (a centred moving
/// average, computed here), as NeuroBEM's `vbat` is smoothed: the fit identifies the
/// smoothing, 30 rows of [`SMOOTHING_GRID_ROWS`], with the pack (measured: training RMSE
/// 7.9 mV at 30 rows, 160 mV compared raw, 60–66 mV at 20 or 40). The smoothed first row
/// moves the initial state a little, so the values come back within 5 % (measured: R₀
/// −0.1 %, R_S −4.5 %, C_S +1.3 %, capacity −1.5 %), not exactly.
#[test]
fn fit_identifies_the_smoothing_of_the_measured_voltage() {
    let pt = powertrain();
    let (truth, truth_pt) = known_pack(&pt);
    let raw = synthetic_log("smoothed", &truth_pt, varying_load(4000, 0.01, 0.0));
    let half = 30;
    let n = raw.len();
    let smoothed: Vec<f64> = (0..n)
        .map(|i| {
            let (a, b) = (i.saturating_sub(half), (i + half).min(n - 1));
            raw.v_meas_v[a..=b].iter().sum::<f64>() / (b - a + 1) as f64
        })
        .collect();
    let load = PackLoad::new(
        raw.source.clone(),
        raw.t_s.clone(),
        smoothed,
        raw.inputs.clone(),
    )
    .unwrap();
    let opts = PackFitOptions {
        initial: FIRST_ROW_AT_REST,
        ..PackFitOptions::default()
    };
    assert_eq!(opts.measurement_smoothing, MeasurementSmoothing::Identified);
    assert!(SMOOTHING_GRID_ROWS.contains(&half));
    let fit = fit_pack_loads(std::slice::from_ref(&load), &pt, &opts).unwrap();
    assert_eq!(
        fit.measurement_smoothing_rows, half,
        "{:?}",
        fit.train_rmse_by_smoothing
    );
    for (k, (g, w)) in fit.pack.to_array().iter().zip(truth.to_array()).enumerate() {
        assert!(
            (g - w).abs() <= 0.05 * w,
            "{}: fitted {g}, truth {w}",
            PackParams::KEYS[k]
        );
    }
    let at = |h: usize| {
        fit.train_rmse_by_smoothing
            .iter()
            .find(|(w, _)| *w == h)
            .map(|(_, r)| *r)
            .unwrap()
    };
    assert!(
        at(half) < 0.01 && at(0) > 10.0 * at(half),
        "{:?}",
        fit.train_rmse_by_smoothing
    );
    // Given the raw comparison, the fit can only come closer by a wrong pack.
    let raw_opts = PackFitOptions {
        measurement_smoothing: MeasurementSmoothing::Rows(0),
        ..opts
    };
    let raw_fit = fit_pack_loads(std::slice::from_ref(&load), &pt, &raw_opts).unwrap();
    assert_eq!(raw_fit.measurement_smoothing_rows, 0);
    assert_eq!(raw_fit.train_rmse_by_smoothing, [(0, raw_fit.train_rmse_v)]);
    assert!(raw_fit.train_rmse_v > fit.train_rmse_v);
}

/// Bad input is refused with the row named; a fit with nothing free or no training rows
/// is refused.
#[test]
fn bad_voltages_and_empty_fits_are_refused() {
    let pt = powertrain();
    let inputs = varying_load(100, 0.01, 0.0);
    let t: Vec<f64> = (0..100).map(|k| k as f64 * 0.01).collect();
    let mut v = vec![16.0; 100];
    v[37] = 0.0;
    let e = PackLoad::new(PathBuf::from("log.csv"), t.clone(), v, inputs.clone()).unwrap_err();
    assert!(
        matches!(e, PackVoltageError::Log { row: 37, .. }) && e.to_string().contains("log.csv"),
        "{e}"
    );
    let e = PackLoad::new(
        PathBuf::from("log.csv"),
        t[..99].to_vec(),
        vec![16.0; 100],
        inputs.clone(),
    )
    .unwrap_err();
    assert!(e.to_string().contains("99 times"), "{e}");
    let load = PackLoad::new(PathBuf::from("log.csv"), t, vec![16.0; 100], inputs).unwrap();
    let none = PackFitOptions {
        free: FreeParameters {
            r0_ohm: false,
            rs_ohm: false,
            cs_f: false,
            rl_ohm: false,
            cl_f: false,
            capacity_mah: false,
        },
        ..PackFitOptions::default()
    };
    let e = fit_pack_loads(std::slice::from_ref(&load), &pt, &none).unwrap_err();
    assert!(
        matches!(e, PackVoltageError::Options { field: "free", .. }),
        "{e}"
    );
    let nobody = PackFitOptions {
        split: Split::Logs { train: vec![5] },
        ..PackFitOptions::default()
    };
    let e = fit_pack_loads(std::slice::from_ref(&load), &pt, &nobody).unwrap_err();
    assert!(matches!(e, PackVoltageError::Fit(_)), "{e}");
    // A pack that cannot carry the load collapses at a named row, never a NaN.
    let weak = PackParams {
        r0_ohm: 5.0,
        ..PackParams::of(&pt)
    }
    .apply(&pt)
    .unwrap();
    let e = predict_voltage(&weak, &load, &FIRST_ROW_AT_REST).unwrap_err();
    assert!(matches!(e, PackVoltageError::PackFailed { .. }), "{e}");
}
