//! How much of the NeuroBEM held-out voltage RMSE is content the measurement cannot hold
//! (docs/validation.md#neurobem-pack-voltage, "Bandwidth"): the measured `vbat` is a
//! smooth signal (NeuroBEM filters its channels, zero-phase: its cross-correlation with
//! the power peaks at zero lag), while the predicted voltage carries the fast content of
//! the current (the logged rotor speeds and their derivative). Prints, per segment, the
//! RMS of each signal less its centred moving average over ±h rows (2.5 ms each) — what
//! either holds on time scales below that window — and the held-out RMSE of study (a)'s
//! fit (the product's `fit_pack_loads`, compared raw) with the prediction so smoothed.
//! The product identifies the window with the pack from the training rows
//! (`MeasurementSmoothing::Identified`).
//!
//! `cargo run --release -p sortie-validate --features research --example neurobem_pack_bandwidth`

mod common;

use sortie_validate::m100_replay::centred_mean;
use sortie_validate::pack_voltage::{
    fit_pack_loads, predict_voltage, CurrentSource, MeasurementSmoothing, PackFitOptions, PackLoad,
};

type Error = Box<dyn std::error::Error>;

/// Half-widths of the centred moving average \[rows\].
const HALF_WIDTHS: [usize; 5] = [0, 2, 4, 8, 20];

/// RMS of `x` less its ±`half` average \[mV\].
fn fast_content_mv(x: &[f64], half: usize) -> f64 {
    let s = centred_mean(x, half);
    let e: f64 = x.iter().zip(&s).map(|(a, b)| (a - b).powi(2)).sum();
    1000.0 * (e / x.len() as f64).sqrt()
}

fn main() -> Result<(), Error> {
    let Some((logs, fv, model)) = common::neurobem_pack_study()? else {
        return Ok(());
    };
    let pt = &fv.vehicle.powertrain;
    let loads: Vec<PackLoad> = logs
        .iter()
        .map(|l| PackLoad::from_log(l, &model, CurrentSource::MeasuredSpeeds))
        .collect::<Result<_, _>>()?;
    // The raw comparison: the product now identifies the smoothing with the pack
    // (`MeasurementSmoothing::Identified`); this example shows why.
    let opts = PackFitOptions {
        measurement_smoothing: MeasurementSmoothing::Rows(0),
        ..PackFitOptions::default()
    };
    let fitted = fit_pack_loads(&loads, pt, &opts)?.pack.apply(pt)?;
    println!("study (a): fitted on the first halves; ±h in rows of 2.5 ms");
    for (log, load) in logs.iter().zip(&loads) {
        let p = predict_voltage(&fitted, load, &opts.initial)?;
        let (_, held) = load.halves();
        let mean = p.v_meas_v[held.clone()].iter().sum::<f64>() / held.len() as f64;
        let name = log.source.file_name().unwrap_or_default().to_string_lossy();
        println!("{name}");
        let mut fast = String::from("  fast content, measured / predicted [mV]:");
        let mut rmse = String::from("  held-out RMSE, prediction smoothed:");
        for h in HALF_WIDTHS {
            let s = centred_mean(&p.v_pred_v, h);
            let e: f64 = held.clone().map(|i| (s[i] - p.v_meas_v[i]).powi(2)).sum();
            rmse += &format!(
                "  ±{h}: {:.3} %",
                100.0 * (e / held.len() as f64).sqrt() / mean
            );
            if h > 0 {
                fast += &format!(
                    "  ±{h}: {:.2} / {:.2}",
                    fast_content_mv(&p.v_meas_v, h),
                    fast_content_mv(&p.v_pred_v, h)
                );
            }
        }
        println!("{fast}\n{rmse}");
    }
    Ok(())
}
