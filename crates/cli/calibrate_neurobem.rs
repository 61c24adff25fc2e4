//! `sortie calibrate` on NeuroBEM logs: the battery pack — R0, RS, CS and the capacity —
//! identified from the measured voltage (`vbat`) by
//! [`sortie_validate::pack_voltage::fit_pack_voltage`] with its defaults (current from the
//! measured rotor speeds; RL, CL kept: docs/validation.md#neurobem-pack-voltage), fitted
//! on the first half of every log and evaluated on the second halves — or, with
//! `--train`, fitted on the whole logs it selects by their position in the order given
//! (1-based: `--train 1,3,5`, `mod:2:1`) and evaluated on the others. Writes
//! `DIR/vehicle.toml` (the given file with those `[battery]` values replaced, each
//! commented with value ± standard error and the logs) and `DIR/summary.json`.
//!
//! No `[calibration]` table: NeuroBEM logs carry no battery current, so there is no
//! measured charge to estimate a charge error from.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{bail, Context, Result};
use serde::Serialize;
use sortie_energy::Level;
use sortie_logs::neurobem::NeuroBemLog;
use sortie_planner::vehicle::{FlightVehicle, Vehicle};
use sortie_report::{write_json, OutputDir};
use sortie_validate::pack_voltage::{fit_pack_voltage, PackFit, PackFitOptions};
use sortie_validate::rotor_speeds::Split;
use toml_edit::{value, Item, Value};

use crate::calibrate::{absolute_paths, round_sig, sig, Args, TrainSpec};

/// How the held-out error is estimated by default (also in summary.json).
const HELD_OUT: &str = "fit on the first half of every log's rows, evaluated on the second \
                        halves (held out: the fit did not see them)";

/// Why there is no `[calibration]` table (stderr and summary.json).
const NO_CALIBRATION: &str = "no [calibration] table of charge errors: NeuroBEM logs carry \
                              no battery current, so there is no measured charge to estimate \
                              a charge error from";

/// One log's voltage errors under the fitted pack.
#[derive(Serialize)]
struct LogErrors {
    log: String,
    train_rows: [usize; 2],
    heldout_rows: [usize; 2],
    /// Voltage RMSE / mean measured voltage on the training (first-half) rows.
    train_voltage_rmse_rel: Option<f64>,
    /// The same on the held-out (second-half) rows.
    heldout_voltage_rmse_rel: Option<f64>,
    /// The given file's pack on the held-out rows, for comparison.
    given_pack_heldout_voltage_rmse_rel: Option<f64>,
}

#[derive(Serialize)]
struct Summary<'a> {
    command: &'static str,
    format: &'static str,
    vehicle: String,
    vehicle_written: String,
    logs: Vec<String>,
    identified: Vec<&'static str>,
    held_out: String,
    calibration_table: &'static str,
    per_log: Vec<LogErrors>,
    heldout_voltage_rmse_rel_max: Option<f64>,
    fit: &'a PackFit,
}

/// A log's short name: its file name without `merged_`, `_bemnn` and `.csv`.
fn short_name(p: &Path) -> String {
    let n = p
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let n = n.strip_suffix(".csv").unwrap_or(&n);
    let n = n.strip_suffix("_bemnn").unwrap_or(n);
    n.strip_prefix("merged_").unwrap_or(n).to_string()
}

/// Calibrates the pack of `a.vehicle` from the NeuroBEM logs `paths`.
pub fn run_cmd(a: Args, paths: &[PathBuf]) -> Result<ExitCode> {
    if a.mass_unknown {
        bail!(
            "--mass-unknown applies to logs with a battery current; NeuroBEM logs identify the \
             pack only"
        );
    }
    let split = match a.train {
        None => None,
        Some(t) => {
            let spec = TrainSpec::parse(t)?;
            let train: Vec<usize> = (0..paths.len())
                .filter(|&i| spec.takes(u32::try_from(i + 1).ok()))
                .collect();
            if train.is_empty() || train.len() == paths.len() {
                bail!(
                    "--train {t:?} selects {} of the {} NeuroBEM logs (by position, 1-based, in \
                     the order given): at least one must train and one be held out",
                    train.len(),
                    paths.len()
                );
            }
            Some(train)
        }
    };
    let outdir =
        OutputDir::create(a.out).with_context(|| format!("cannot create {}", a.out.display()))?;
    let fv = FlightVehicle::load(a.vehicle)?;
    let logs = paths
        .iter()
        .map(NeuroBemLog::read)
        .collect::<Result<Vec<_>, _>>()?;
    let names: Vec<String> = paths.iter().map(|p| short_name(p)).collect();
    let mut opts = PackFitOptions::default();
    let held_out = match &split {
        None => HELD_OUT.to_string(),
        Some(train) => {
            opts.split = Split::Logs {
                train: train.clone(),
            };
            let pick = |keep: bool| -> Vec<&str> {
                (0..names.len())
                    .filter(|i| train.contains(i) == keep)
                    .map(|i| names[i].as_str())
                    .collect()
            };
            format!(
                "fit on the whole logs {} (--train {}), evaluated on the logs held out: {}",
                pick(true).join(", "),
                a.train.unwrap_or_default(),
                pick(false).join(", ")
            )
        }
    };
    let free: Vec<&'static str> = sortie_validate::pack_voltage::PackParams::KEYS
        .into_iter()
        .zip(opts.free.mask())
        .filter_map(|(k, f)| f.then_some(k))
        .collect();
    eprintln!(
        "calibrate: {} NeuroBEM logs: identifying battery {} from the measured voltage; {held_out}",
        logs.len(),
        free.join(", ")
    );
    eprintln!("calibrate: {NO_CALIBRATION}");
    let refs: Vec<&NeuroBemLog> = logs.iter().collect();
    let fit = fit_pack_voltage(&refs, &fv, &opts)?;
    let fitted_on = match &split {
        None => format!("the first halves of {} NeuroBEM logs", names.len()),
        Some(train) => format!("{} whole NeuroBEM logs", train.len()),
    };
    let trained: Vec<String> = (0..names.len())
        .filter(|i| split.as_ref().is_none_or(|t| t.contains(i)))
        .map(|i| names[i].clone())
        .collect();
    let text = vehicle_toml(&fv, &fit, a, &fitted_on, &trained)?;
    let written = outdir.join("vehicle.toml");
    std::fs::write(&written, &text)?;
    // The file must load as it is.
    FlightVehicle::from_vehicle(Vehicle::load(&written)?).with_context(|| {
        format!(
            "{}: the written vehicle file does not load",
            written.display()
        )
    })?;
    let rel = |m: &Option<sortie_validate::pack_voltage::VoltageMetrics>| {
        m.as_ref().map(|m| m.voltage_rmse_rel)
    };
    let per_log: Vec<LogErrors> = fit
        .logs
        .iter()
        .zip(&names)
        .map(|(l, n)| LogErrors {
            log: n.clone(),
            train_rows: [l.train_rows.start, l.train_rows.end],
            heldout_rows: [l.heldout_rows.start, l.heldout_rows.end],
            train_voltage_rmse_rel: rel(&l.train),
            heldout_voltage_rmse_rel: rel(&l.heldout),
            given_pack_heldout_voltage_rmse_rel: rel(&l.vehicle_heldout),
        })
        .collect();
    let summary = Summary {
        command: "calibrate",
        format: "neurobem",
        vehicle: a.vehicle.display().to_string(),
        vehicle_written: "vehicle.toml".into(),
        logs: paths.iter().map(|p| p.display().to_string()).collect(),
        identified: free,
        held_out,
        calibration_table: NO_CALIBRATION,
        heldout_voltage_rmse_rel_max: per_log
            .iter()
            .filter_map(|l| l.heldout_voltage_rmse_rel)
            .reduce(f64::max),
        per_log,
        fit: &fit,
    };
    write_json(outdir.join("summary.json"), &summary)?;
    let path = outdir.commit()?;
    for p in fit
        .parameters
        .iter()
        .filter(|p| summary.identified.contains(&p.key))
    {
        outln!(
            "  battery.{:<13} {} ± {} (pack){}",
            p.key,
            sig(p.value),
            p.std_error.map_or("–".into(), sig),
            if p.at_bound {
                " (at its search bound)"
            } else {
                ""
            }
        );
    }
    outln!(
        "  the measured voltage is compared with the prediction averaged over ±{} rows \
         (±{:.0} ms: the smoothing of the logged vbat, identified with the pack)",
        fit.measurement_smoothing_rows,
        1000.0 * fit.measurement_smoothing_rows as f64 * logs.first().map_or(0.0, |l| l.dt)
    );
    for l in &summary.per_log {
        let pct = |v: Option<f64>| v.map_or("–".into(), |x| format!("{:.2} %", 100.0 * x));
        outln!(
            "  {:<26} voltage RMSE train {}, held-out {}",
            l.log,
            pct(l.train_voltage_rmse_rel),
            pct(l.heldout_voltage_rmse_rel)
        );
    }
    outln!("results in {}", path.display());
    Ok(ExitCode::SUCCESS)
}

/// The calibrated vehicle file: the given file with the fitted `[battery]` values
/// replaced (at the file's level: pack values scaled to a cell for `values = "cell"`)
/// and commented, its paths absolute, and no `[calibration]` table.
fn vehicle_toml(
    fv: &FlightVehicle,
    fit: &PackFit,
    a: Args,
    fitted_on: &str,
    names: &[String],
) -> Result<String> {
    let mut doc = a.given_document()?;
    doc["name"] = value(format!("{}-calibrated", fv.vehicle.file.name));
    let b = &fv.vehicle.file.battery;
    let (s, p) = (f64::from(b.cells_series), f64::from(b.cells_parallel));
    // Pack value → the file's level (BatteryConfig::values: R_pack = R_cell·N_s/N_p,
    // C_pack = C_cell·N_p/N_s, Q_pack = N_p·Q_cell).
    let to_file = |key: &str| match b.values {
        Level::Pack => 1.0,
        Level::Cell => match key {
            "r0_ohm" | "rs_ohm" | "rl_ohm" => p / s,
            "cs_f" | "cl_f" => s / p,
            _ => 1.0 / p,
        },
    };
    let free = PackFitOptions::default().free.mask();
    for (fp, _) in fit.parameters.iter().zip(free).filter(|(_, f)| *f) {
        let k = to_file(fp.key);
        let se = fp
            .std_error
            .map_or("± not determined".into(), |e| format!("± {}", sig(e * k)));
        let note = format!(
            " # CALIBRATED: {} {se} (1σ), voltage fit on {fitted_on} ({}){}; given {}",
            sig(fp.value * k),
            names.join(", "),
            if fp.at_bound {
                ", AT ITS SEARCH BOUND"
            } else {
                ""
            },
            sig(fp.start * k)
        );
        let mut v = Value::from(round_sig(fp.value * k));
        v.decor_mut().set_suffix(note);
        doc["battery"][fp.key] = Item::Value(v);
    }
    absolute_paths(&mut doc, fv, a.vehicle)?;
    if doc.remove("calibration").is_some() {
        eprintln!(
            "calibrate: the given file's [calibration] table is left out: its charge errors \
             are of the pack before this calibration"
        );
    }
    let header = format!(
        "# CALIBRATED by `sortie calibrate` from {} (battery pack from the measured voltage,\n\
         # fitted on {fitted_on}):\n\
         #   sortie calibrate {}\n\
         # Values marked CALIBRATED below were identified; every other value and comment is\n\
         # the given file's. No [calibration] table: the logs carry no battery current, so\n\
         # there is no measured charge to estimate a charge error from. Per-log errors:\n\
         # summary.json beside this file.\n",
        a.vehicle.display(),
        a.logs_and_vehicle(),
    );
    Ok(format!("{header}{doc}"))
}
