//! Replays Matrice 100 delivery flights through the model and prints per-flight metrics
//! with the median and 90th percentile of |charge error|.
//!
//! ```text
//! cargo run --release -p sortie-validate --features research --example m100_replay            # 21 plain CSVs
//! cargo run --release -p sortie-validate --features research --example m100_replay -- --all   # every cruise flight (gz)
//! ```
//! Options: `--no-wind` (air-relative velocity = ground velocity), `--payload KG`.

use rayon::prelude::*;
use sortie_logs::data_dir;
use sortie_logs::m100::M100Log;
use sortie_validate::m100_replay::{replay, M100Model, WindSource};
use std::path::{Path, PathBuf};
use std::time::Instant;

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let x = p * (sorted.len() - 1) as f64;
    let (i, f) = (x.floor() as usize, x - x.floor());
    let j = (i + 1).min(sorted.len() - 1);
    sorted[i] + f * (sorted[j] - sorted[i])
}

/// Flight codes and inferred types from `flight_summary.csv`.
fn summary(dir: &Path) -> Vec<(u32, String, String)> {
    let Ok(text) = std::fs::read_to_string(dir.join("flight_summary.csv")) else {
        return Vec::new();
    };
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name);
    let (Some(cf), Some(ct), Some(cs), Some(ca)) = (
        col("flight"),
        col("inferred_type"),
        col("inferred_speed_cmd_mps"),
        col("inferred_alt_cmd_m"),
    ) else {
        return Vec::new();
    };
    lines
        .filter_map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            Some((
                f.get(cf)?.parse().ok()?,
                f.get(ct)?.to_string(),
                format!("{}/{}", f.get(cs)?, f.get(ca)?),
            ))
        })
        .collect()
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let all = args.iter().any(|a| a == "--all");
    let no_wind = args.iter().any(|a| a == "--no-wind");
    let payload: Option<f64> = args
        .iter()
        .position(|a| a == "--payload")
        .and_then(|i| args.get(i + 1))
        .and_then(|s| s.parse().ok());
    let repo = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let data = data_dir(&repo);
    let m100 = data.join("m100_delivery_energy");
    let t0 = Instant::now();
    let mut model = match M100Model::load(&repo.join("missions/vehicles/m100.toml"), &data) {
        Ok(m) => m,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    };
    if no_wind {
        model.wind = WindSource::None;
    }
    if let Some(p) = payload {
        model.payload_kg = p;
    }
    println!(
        "rotor: C_T = {:.4}, calibration max |power err| = {:.1} %; payload {:.3} kg, wind {:?}",
        model.rotor.thrust_coefficient,
        100.0 * model.rotor_fit_max_rel_err,
        model.payload_kg,
        model.wind
    );
    let types = summary(&m100);
    let kind = |f: u32| {
        types
            .iter()
            .find(|t| t.0 == f)
            .map(|t| (t.1.clone(), t.2.clone()))
            .unwrap_or_else(|| ("?".into(), "?".into()))
    };
    let files: Vec<(u32, PathBuf)> = if all {
        types
            .iter()
            .filter(|t| t.1 == "cruise_route")
            .map(|t| (t.0, m100.join("flights_gz").join(format!("{}.csv.gz", t.0))))
            .collect()
    } else {
        let mut v: Vec<(u32, PathBuf)> = std::fs::read_dir(m100.join("flights_csv"))
            .map(|d| {
                d.filter_map(|e| e.ok())
                    .filter_map(|e| {
                        let p = e.path();
                        let code = p.file_stem()?.to_str()?.parse().ok()?;
                        Some((code, p))
                    })
                    .collect()
            })
            .unwrap_or_default();
        v.sort();
        v
    };
    if files.is_empty() {
        println!("SKIP: no flights under {}", m100.display());
        return;
    }
    let results: Vec<_> = files
        .par_iter()
        .map(|(code, path)| {
            let r = M100Log::read(path)
                .map_err(|e| e.to_string())
                .and_then(|log| replay(&log, &model).map_err(|e| e.to_string()));
            (*code, r)
        })
        .collect();
    let elapsed = t0.elapsed();
    println!(
        "{:>6} {:>12} {:>8} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7} {:>5} {:>5}",
        "flight",
        "type",
        "spd/alt",
        "win_s",
        "Imeas",
        "Ipred",
        "I_rmse",
        "V_rmse",
        "dQ_%",
        "dE_%",
        "soc0",
        "flag"
    );
    let mut abs_dq = Vec::new();
    let mut vr = Vec::new();
    let mut vrel = Vec::new();
    for (code, r) in &results {
        let (ty, sa) = kind(*code);
        match r {
            Ok(r) => {
                let m = &r.metrics;
                println!(
                    "{:>6} {:>12} {:>8} {:>7.1} {:>7.2} {:>7.2} {:>7.2} {:>7.3} {:>7.1} {:>7.1} {:>5.2} {:>5}",
                    code,
                    ty,
                    sa,
                    r.diagnostics.window_s.1 - r.diagnostics.window_s.0,
                    m.mean_current_meas_a,
                    m.mean_current_pred_a,
                    m.current_rmse_a,
                    m.voltage_rmse_v,
                    100.0 * m.charge_error_rel,
                    100.0 * m.energy_error_rel,
                    r.diagnostics.soc_initial,
                    format!(
                        "{}{}{}",
                        if r.diagnostics.soc_clamped { "C" } else { "" },
                        if r.diagnostics.soc_from_loaded_voltage { "L" } else { "" },
                        if r.diagnostics.gap_s > 0.0 { "G" } else { "" }
                    )
                );
                if ty == "cruise_route" {
                    abs_dq.push(m.charge_error_rel.abs());
                    vr.push(m.voltage_rmse_v);
                    vrel.push(m.voltage_rmse_rel);
                }
            }
            Err(e) => println!("{code:>6} {ty:>12} {sa:>8} error: {e}"),
        }
    }
    for v in [&mut abs_dq, &mut vr, &mut vrel] {
        v.sort_by(f64::total_cmp);
    }
    println!(
        "cruise flights: {}; |charge error| median {:.1} %, p90 {:.1} %; voltage RMSE median {:.3} V ({:.1} %), p90 {:.3} V",
        abs_dq.len(),
        100.0 * percentile(&abs_dq, 0.5),
        100.0 * percentile(&abs_dq, 0.9),
        percentile(&vr, 0.5),
        100.0 * percentile(&vrel, 0.5),
        percentile(&vr, 0.9)
    );
    println!(
        "{} files in {:.3} s (read + replay, {} threads)",
        results.len(),
        elapsed.as_secs_f64(),
        rayon::current_num_threads()
    );
}
