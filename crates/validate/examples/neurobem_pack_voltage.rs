//! Terminal voltage under load on the six stored NeuroBEM segments, and the pack fit
//! (docs/validation.md#neurobem-pack-voltage).
//!
//! `cargo run --release -p sortie-validate --features research --example neurobem_pack_voltage`
//!
//! Prints: the vehicle file's pack per segment (measured and chain speeds, both initial
//! polarizations); study (a), the pack fitted on the first halves of all six segments
//! and every second half held out; study (b), fitted on three whole segments and the
//! other three held out; the fitted values with their standard errors and correlations.

mod common;

use sortie_logs::neurobem::STORED_SEGMENTS as SEGMENTS;
use sortie_validate::pack_voltage::{
    fit_pack_loads, predict_voltage, CurrentSource, FreeParameters, InitialStateRule, PackFit,
    PackFitOptions, PackLoad, Polarization,
};

type Error = Box<dyn std::error::Error>;

fn main() -> Result<(), Error> {
    let Some((logs, fv, model)) = common::neurobem_pack_study()? else {
        return Ok(());
    };
    let pt = &fv.vehicle.powertrain;
    let free = free_from_env();
    for current in [CurrentSource::MeasuredSpeeds, CurrentSource::ChainSpeeds] {
        let loads: Vec<PackLoad> = logs
            .iter()
            .map(|l| PackLoad::from_log(l, &model, current))
            .collect::<Result<_, _>>()?;
        println!("\n=== current from {} ===", current.name());
        for polarization in polarizations() {
            let rule = InitialStateRule {
                polarization,
                ..InitialStateRule::default()
            };
            println!("-- vehicle file's pack, initial RC {polarization:?}");
            for ((id, name), load) in SEGMENTS.iter().zip(&loads) {
                let p = predict_voltage(pt, load, &rule)?;
                let (a, b) = load.halves();
                let (all, h1, h2) = (p.metrics(0..load.len())?, p.metrics(a)?, p.metrics(b)?);
                println!(
                    "{id} {name:13} SoC0 {:.3}{} I0 {:5.1} A mean I {:5.1} A max {:5.1} A | rmse_rel all {:.2} % first {:.2} % second {:.2} % bias {:+.3} V",
                    p.initial.soc,
                    if p.initial.soc_clamped { "*" } else { " " },
                    p.initial.window_current_a,
                    all.mean_current_a,
                    all.max_current_a,
                    100.0 * all.voltage_rmse_rel,
                    100.0 * h1.voltage_rmse_rel,
                    100.0 * h2.voltage_rmse_rel,
                    all.voltage_bias_v
                );
            }
            for (label, split) in common::pack_studies() {
                let opts = PackFitOptions {
                    split,
                    current,
                    free,
                    initial: rule,
                    ..PackFitOptions::default()
                };
                match fit_pack_loads(&loads, pt, &opts) {
                    Ok(fit) => print_fit(label, &fit),
                    Err(e) => println!("-- {label}: {e}"),
                }
            }
        }
    }
    Ok(())
}

/// `PACK_INIT=steady,at_rest,since` (default all three).
fn polarizations() -> Vec<Polarization> {
    let s = std::env::var("PACK_INIT").unwrap_or_else(|_| "steady,at_rest,since".into());
    s.split(',')
        .filter_map(|x| match x.trim() {
            "steady" => Some(Polarization::Steady),
            "at_rest" => Some(Polarization::AtRest),
            "since" => Some(Polarization::SinceRecordingStart),
            _ => None,
        })
        .collect()
}

/// `PACK_FREE=r0,rs,cs,rl,cl,cap` (default all).
fn free_from_env() -> FreeParameters {
    let Ok(s) = std::env::var("PACK_FREE") else {
        return FreeParameters::default();
    };
    let has = |k: &str| s.split(',').any(|x| x.trim() == k);
    FreeParameters {
        r0_ohm: has("r0"),
        rs_ohm: has("rs"),
        cs_f: has("cs"),
        rl_ohm: has("rl"),
        cl_f: has("cl"),
        capacity_mah: has("cap"),
    }
}

fn print_fit(label: &str, fit: &PackFit) {
    println!(
        "-- {label}: {} iterations (converged {}), train RMSE {:.4} V over {} rows, SE inflation ×{:.1}, \
         vbat smoothing ±{} rows identified (train RMSE by half-width: {})",
        fit.iterations,
        fit.converged,
        fit.train_rmse_v,
        fit.train_rows,
        fit.std_error_inflation,
        fit.measurement_smoothing_rows,
        fit.train_rmse_by_smoothing
            .iter()
            .map(|(h, r)| format!("±{h} {r:.4} V"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    for p in &fit.parameters {
        match p.std_error {
            Some(se) => println!(
                "   {:13} {:10.5} ± {:9.5} (start {}){}",
                p.key,
                p.value,
                se,
                p.start,
                if p.at_bound { " AT BOUND" } else { "" }
            ),
            None => println!(
                "   {:13} {:10.5} ({})",
                p.key,
                p.value,
                if p.at_bound { "AT BOUND" } else { "fixed" }
            ),
        }
    }
    println!(
        "   tau_s {:.2} s, tau_l {:.1} s",
        fit.time_constants_s[0], fit.time_constants_s[1]
    );
    for row in &fit.correlation {
        let r: Vec<String> = row
            .iter()
            .map(|x| x.map_or("  –  ".into(), |x| format!("{x:+.2}")))
            .collect();
        println!("   corr [{}]", r.join(" "));
    }
    for (l, (id, name)) in fit.logs.iter().zip(SEGMENTS.iter()) {
        let f = |m: &Option<sortie_validate::pack_voltage::VoltageMetrics>| {
            m.map(|m| format!("{:.2} %", 100.0 * m.voltage_rmse_rel))
                .unwrap_or_else(|| "  –   ".into())
        };
        println!(
            "   {id} {name:13} SoC0 {:.3} train {} held-out {} (vehicle pack {})",
            l.initial.soc,
            f(&l.train),
            f(&l.heldout),
            f(&l.vehicle_heldout)
        );
    }
}
