//! Two additions to the pack-voltage chain tried on the six stored NeuroBEM segments
//! (docs/validation.md#neurobem-pack-voltage, "Rotor inertia and pack heating"):
//!
//! 1. **Rotor inertia** (in sortie): the shaft torque of the measured-speed load is the
//!    aerodynamic torque plus J·dΩ/dt of the logged `dmot`. Studies (a), (b), (b′)
//!    refitted with the product's fit for several J around the vehicle file's assumed
//!    value, to show how much the figures depend on it.
//! 2. **A lumped thermal pack** (not in sortie: the paper leaves thermal effects out, and
//!    the logs carry no pack temperature): the resistances fall as the pack warms,
//!    R(ΔT) = R·e^{−α·ΔT}, with ΔT from the heat of the pack's resistors,
//!    C_th·dΔT/dt = I²R₀ + V_S²/R_S + V_L²/R_L (no cooling over 25–36 s), with
//!    α = E_a/(R·T²), E_a = 25 kJ/mol at 298 K, and C_th = 200 J/K (a 200 g LiPo at
//!    1 kJ/(kg·K)) assumed; the same four pack values refitted (Nelder–Mead on the
//!    training RMSE, from the vehicle file's pack) with R₀ alone or every resistance
//!    warming, and with α fitted as well. The step is sortie's
//!    (`BatteryState::advance_thevenin` with the resistances of the step scaled).
//!
//! `cargo run --release -p sortie-validate --features research --example neurobem_pack_thermal`

mod common;

use std::ops::Range;

use sortie_energy::Powertrain;
use sortie_logs::neurobem::STORED_SEGMENTS as SEGMENTS;
use sortie_validate::pack_voltage::{
    fit_pack_loads, initial_state, CurrentSource, InitialStateRule, MeasurementSmoothing,
    PackFitOptions, PackLoad, PackParams,
};
use sortie_validate::rotor_speeds::ValidationModel;

type Error = Box<dyn std::error::Error>;

/// Gas constant [J/(mol·K)].
const R_GAS: f64 = 8.314;

fn main() -> Result<(), Error> {
    let Some((logs, fv, model)) = common::neurobem_pack_study()? else {
        return Ok(());
    };
    let pt = &fv.vehicle.powertrain;
    let loads_at = |j: f64| -> Result<Vec<PackLoad>, Error> {
        let m = ValidationModel {
            rotor_inertia_kg_m2: j,
            ..model
        };
        Ok(logs
            .iter()
            .map(|l| PackLoad::from_log(l, &m, CurrentSource::MeasuredSpeeds))
            .collect::<Result<_, _>>()?)
    };

    println!(
        "== 1. rotor inertia J (vehicle file: {:.2e} kg·m²)",
        model.rotor_inertia_kg_m2
    );
    for j in [0.0, 2e-6, model.rotor_inertia_kg_m2, 6e-6] {
        let loads = loads_at(j)?;
        for (full, split) in common::pack_studies() {
            let label = full.split(' ').next().unwrap_or(full);
            // Compared raw, as these tables were measured (before the product compared
            // the prediction as the smoothed vbat shows it).
            let opts = PackFitOptions {
                split,
                measurement_smoothing: MeasurementSmoothing::Rows(0),
                ..PackFitOptions::default()
            };
            let fit = fit_pack_loads(&loads, pt, &opts)?;
            let held: Vec<Option<f64>> = fit
                .logs
                .iter()
                .map(|l| l.heldout.map(|m| m.voltage_rmse_rel))
                .collect();
            println!(
                "J {j:.1e} {label:4} train {:.4} V | held out {}",
                fit.train_rmse_v,
                percents(&held)
            );
        }
    }

    println!("\n== 2. lumped thermal pack (J of the vehicle file)");
    let loads = loads_at(model.rotor_inertia_kg_m2)?;
    let alpha = 25_000.0 / (R_GAS * 298.0 * 298.0);
    let heat_capacity = 200.0;
    println!("alpha {alpha:.4} /K, C_th {heat_capacity} J/K");
    for ((id, name), (log, load)) in SEGMENTS.iter().zip(logs.iter().zip(&loads)) {
        let j = model.rotor_inertia_kg_m2;
        let (mut lo, mut hi, mut p_max) = (f64::MAX, 0.0_f64, 0.0_f64);
        for (w, dw) in log.mot_rad_s.iter().zip(&log.dmot_rad_s2) {
            for r in 0..4 {
                lo = lo.min(w[r]);
                hi = hi.max(w[r]);
                p_max = p_max.max(j * w[r] * dw[r]);
            }
        }
        let (_, heat) = predict(pt, load, None).ok_or("prediction failed")?;
        println!(
            "{id} {name:13} {:4.1} s, rotor speeds {lo:4.0}-{hi:4.0} rad/s, largest J·Ω·dΩ/dt {p_max:5.1} W; \
             heat in the shipped pack's resistors {:.2} kJ ({:.1} K at C_th)",
            load.t_s[load.len() - 1] - load.t_s[0],
            heat / 1000.0,
            heat / heat_capacity
        );
    }
    for (full, split) in common::pack_studies() {
        let label = full.split(' ').next().unwrap_or(full);
        let ranges: Vec<(Range<usize>, Range<usize>)> = loads
            .iter()
            .enumerate()
            .map(|(i, l)| split.ranges(i, l.len()))
            .collect::<Result<_, _>>()?;
        for (variant, thermal, fit_alpha) in [
            ("isothermal", None, false),
            ("R0 warms", Some((alpha, heat_capacity, false)), false),
            ("all R warm", Some((alpha, heat_capacity, true)), false),
            ("R0, α fitted", Some((alpha, heat_capacity, false)), true),
        ] {
            let x = fit_thermal(pt, &loads, &ranges, thermal, fit_alpha);
            let thermal = thermal.map(|(a, c, all)| (a * x[4].exp(), c, all));
            let fitted = with_pack(pt, &x).ok_or("fitted pack refused")?;
            let held: Vec<Option<f64>> = loads
                .iter()
                .zip(&ranges)
                .map(|(l, (_, h))| {
                    (!h.is_empty()).then(|| {
                        let (v, _) = predict(&fitted, l, thermal).expect("prediction");
                        rmse(&v, &l.v_meas_v, h.clone()) / mean(&l.v_meas_v[h.clone()])
                    })
                })
                .collect();
            println!(
                "{label:4} {variant:12} train {:.4} V  R0 {:.5} RS {:.5} CS {:6.1} cap {:4.0} α {:.4} /K | held out {}",
                objective(pt, &loads, &ranges, thermal, &x),
                x[0].exp(),
                x[1].exp(),
                x[2].exp(),
                x[3].exp(),
                thermal.map_or(0.0, |t| t.0),
                percents(&held)
            );
        }
    }
    Ok(())
}

fn percents(v: &[Option<f64>]) -> String {
    v.iter()
        .map(|x| x.map_or("train".to_string(), |r| format!("{:.2} %", 100.0 * r)))
        .collect::<Vec<_>>()
        .join(", ")
}

/// `pt` with R₀, R_S, C_S and the capacity e^x[0..4].
fn with_pack(pt: &Powertrain, x: &[f64]) -> Option<Powertrain> {
    let mut p = PackParams::of(pt);
    p.r0_ohm = x[0].exp();
    p.rs_ohm = x[1].exp();
    p.cs_f = x[2].exp();
    p.capacity_mah = x[3].exp();
    p.apply(pt).ok()
}

/// The terminal voltage of every row of `load` and the heat of the pack's resistors
/// Σ (I²R₀ + V_S²/R_S + V_L²/R_L)·Δt \[J\] (sortie's initial state and step; with
/// `thermal` = (α, C_th, all resistances) the step's resistances scaled by e^{−α·ΔT},
/// ΔT = heat / C_th).
fn predict(
    pt: &Powertrain,
    load: &PackLoad,
    thermal: Option<(f64, f64, bool)>,
) -> Option<(Vec<f64>, f64)> {
    let (_, mut st) = initial_state(pt, load, &InitialStateRule::default()).ok()?;
    let dt = load.inputs.dt_s();
    let base = pt.battery.discretize(dt);
    let p = &pt.battery.params;
    let mut heat = 0.0;
    let mut v = Vec::with_capacity(load.len());
    for k in 0..load.len() {
        if !(st.v_b.is_finite() && st.v_b > 0.0) {
            return None;
        }
        v.push(st.v_b);
        let aux = load.inputs.i_aux(k).unwrap_or(pt.i_aux_a);
        let i = pt
            .loads(st.v_b, load.inputs.omega(k), load.inputs.torque(k), aux)
            .i_b;
        let (f, g) = match thermal {
            Some((alpha, heat_capacity, all)) => {
                let f = (-alpha * heat / heat_capacity).exp();
                (f, if all { f } else { 1.0 })
            }
            None => (1.0, 1.0),
        };
        let mut d = base;
        d.r0 *= f;
        d.b_s *= g;
        d.b_l *= g;
        heat +=
            (i * i * d.r0 + st.v_s * st.v_s / (p.rs_ohm * g) + st.v_l * st.v_l / (p.rl_ohm * g))
                * dt;
        st.advance_thevenin(&d, &pt.battery.ocv, i);
    }
    Some((v, heat))
}

fn rmse(v: &[f64], m: &[f64], rows: Range<usize>) -> f64 {
    let n = rows.len() as f64;
    (rows.map(|j| (v[j] - m[j]).powi(2)).sum::<f64>() / n).sqrt()
}

fn mean(x: &[f64]) -> f64 {
    x.iter().sum::<f64>() / x.len() as f64
}

/// Training RMSE [V] over every log's training rows.
fn objective(
    pt: &Powertrain,
    loads: &[PackLoad],
    ranges: &[(Range<usize>, Range<usize>)],
    thermal: Option<(f64, f64, bool)>,
    x: &[f64],
) -> f64 {
    let Some(fitted) = with_pack(pt, x) else {
        return f64::INFINITY;
    };
    let (mut sq, mut n) = (0.0, 0usize);
    for (l, (train, _)) in loads.iter().zip(ranges) {
        if train.is_empty() {
            continue;
        }
        let Some((v, _)) = predict(&fitted, l, thermal) else {
            return f64::INFINITY;
        };
        sq += train
            .clone()
            .map(|j| (v[j] - l.v_meas_v[j]).powi(2))
            .sum::<f64>();
        n += train.len();
    }
    (sq / n as f64).sqrt()
}

/// Nelder–Mead on ln R₀, ln R_S, ln C_S, ln capacity from the vehicle file's pack (two
/// rounds of 250 iterations, the second restarted with smaller steps), and with
/// `fit_alpha` on ln(α/α₀) too; x\[4\] is that log-ratio (0 when α is not fitted).
fn fit_thermal(
    pt: &Powertrain,
    loads: &[PackLoad],
    ranges: &[(Range<usize>, Range<usize>)],
    thermal: Option<(f64, f64, bool)>,
    fit_alpha: bool,
) -> Vec<f64> {
    let p = PackParams::of(pt);
    let f = |x: &[f64]| {
        let t = thermal.map(|(a, c, all)| (a * x.get(4).map_or(1.0, |l| l.exp()), c, all));
        objective(pt, loads, ranges, t, x)
    };
    let mut x0 = vec![
        p.r0_ohm.ln(),
        p.rs_ohm.ln(),
        p.cs_f.ln(),
        p.capacity_mah.ln(),
    ];
    let mut steps = vec![0.2, 0.3, 0.5, 0.2];
    if fit_alpha {
        x0.push(0.0);
        steps.push(0.5);
    }
    let x = nelder_mead(&f, &x0, &steps, 250);
    let small: Vec<f64> = steps.iter().map(|h| h / 4.0).collect();
    let mut x = nelder_mead(&f, &x, &small, 250);
    x.resize(5, 0.0);
    x
}

/// The standard Nelder–Mead simplex (reflection 1, expansion 2, contraction ½, shrink ½).
fn nelder_mead(f: &dyn Fn(&[f64]) -> f64, x0: &[f64], step: &[f64], iters: usize) -> Vec<f64> {
    let n = x0.len();
    let mut s: Vec<Vec<f64>> = vec![x0.to_vec()];
    for (i, h) in step.iter().enumerate() {
        let mut x = x0.to_vec();
        x[i] += h;
        s.push(x);
    }
    let mut fs: Vec<f64> = s.iter().map(|x| f(x)).collect();
    for _ in 0..iters {
        let mut idx: Vec<usize> = (0..=n).collect();
        idx.sort_by(|&a, &b| fs[a].total_cmp(&fs[b]));
        s = idx.iter().map(|&i| s[i].clone()).collect();
        fs = idx.iter().map(|&i| fs[i]).collect();
        let c: Vec<f64> = (0..n)
            .map(|d| s[..n].iter().map(|x| x[d]).sum::<f64>() / n as f64)
            .collect();
        let along = |t: f64| -> Vec<f64> { (0..n).map(|d| c[d] + t * (s[n][d] - c[d])).collect() };
        let (xr, fr) = {
            let x = along(-1.0);
            let y = f(&x);
            (x, y)
        };
        if fr < fs[0] {
            let xe = along(-2.0);
            let fe = f(&xe);
            (s[n], fs[n]) = if fe < fr { (xe, fe) } else { (xr, fr) };
        } else if fr < fs[n - 1] {
            (s[n], fs[n]) = (xr, fr);
        } else {
            let xc = along(0.5);
            let fc = f(&xc);
            if fc < fs[n] {
                (s[n], fs[n]) = (xc, fc);
            } else {
                for i in 1..=n {
                    s[i] = (0..n)
                        .map(|d| s[0][d] + 0.5 * (s[i][d] - s[0][d]))
                        .collect();
                    fs[i] = f(&s[i]);
                }
            }
        }
    }
    let best = (0..=n)
        .min_by(|&a, &b| fs[a].total_cmp(&fs[b]))
        .unwrap_or(0);
    s[best].clone()
}
