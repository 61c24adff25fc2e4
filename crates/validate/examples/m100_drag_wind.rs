//! The Matrice 100 flights read as a PX4 or ArduPilot log would be, without their
//! anemometer (docs/validation.md, "The drag area comes from the attitude"): the drag per
//! unit mass and each flight's steady wind read off the attitude
//! (`sortie_validate::drag_tilt`), against the same read through the anemometer's mean
//! wind per flight; and the held-out pre-flight predictions of `m100-fitted.toml` with the
//! route flown in the anemometer's mean wind (as `validate-set`), in calm air, and in the
//! wind the attitude implies at the file's drag area (as for an autopilot log).
//!
//! `cargo run --release -p sortie-validate --features research --example m100_drag_wind`

use std::path::PathBuf;

use sortie_logs::data_dir;
use sortie_logs::m100::M100Log;
use sortie_validate::drag_tilt::{fit, flight_rows_at};
use sortie_validate::m100_replay::preflight::preflight;
use sortie_validate::m100_replay::{load_flight_vehicle, M100Model};

type Error = Box<dyn std::error::Error>;

/// Median and 90th percentile.
fn spread(mut v: Vec<f64>) -> (f64, f64) {
    v.sort_by(f64::total_cmp);
    let at = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
    (at(0.5), at(0.9))
}

fn distance(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

fn main() -> Result<(), Error> {
    let repo = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let dir = data_dir(&repo).join("m100_delivery_energy/flights_gz");
    if !dir.is_dir() {
        eprintln!("SKIP: {} is missing", dir.display());
        return Ok(());
    }
    let vehicle = repo.join("missions/vehicles/m100-fitted.toml");
    let fv = load_flight_vehicle(&vehicle, &data_dir(&repo))?;
    let model = M100Model::from_flight_vehicle(&fv)?;
    let k_file = model.cd_area_m2 / (model.mass_kg + model.payload_kg);
    let mut logs: Vec<(u32, M100Log)> = Vec::new();
    for e in std::fs::read_dir(&dir)? {
        let p = e?.path();
        let name = p
            .file_name()
            .unwrap_or_default()
            .to_string_lossy()
            .to_string();
        let Some(n) = name.strip_suffix(".csv.gz").and_then(|n| n.parse().ok()) else {
            continue;
        };
        logs.push((n, M100Log::read(&p)?));
    }
    logs.sort_by_key(|(n, _)| *n);
    eprintln!("{} logs read", logs.len());

    // 1. The slope and the winds, with and without the anemometer.
    let (mut ground, mut measured, mut mean_wind, mut numbers) = (vec![], vec![], vec![], vec![]);
    for (n, log) in &logs {
        let spans = log.resample(model.dt_s, model.max_gap_s)?;
        let alt = log.origin_lon_lat_alt[2];
        let (Some(g), Some(m)) = (
            flight_rows_at(&spans, alt, false),
            flight_rows_at(&spans, alt, true),
        ) else {
            continue;
        };
        // The anemometer's mean wind over the rows 5 m above the start.
        let z0 = spans[0].pos_enu_m[0][2];
        let (mut w, mut rows) = ([0.0; 2], 0.0);
        for s in &spans {
            for i in 0..s.len() {
                if s.pos_enu_m[i][2] - z0 >= 5.0 {
                    w[0] += s.vel_world_m_s[i][0] - s.air_vel_en_m_s[i][0];
                    w[1] += s.vel_world_m_s[i][1] - s.air_vel_en_m_s[i][1];
                    rows += 1.0;
                }
            }
        }
        ground.push(g);
        measured.push(m);
        mean_wind.push([w[0] / rows, w[1] / rows]);
        numbers.push(*n);
    }
    let with = fit(&measured).ok_or("no fit through the anemometer's winds")?;
    let without = fit(&ground).ok_or("no fit without the anemometer")?;
    println!(
        "{} flights: drag per unit mass through the anemometer's mean winds {:.4} ± {:.4} \
         m²/kg; read without it (winds off the attitude) {:.4} ± {:.4} m²/kg",
        ground.len(),
        with.k_m2_per_kg,
        with.std_error_m2_per_kg,
        without.k_m2_per_kg,
        without.std_error_m2_per_kg
    );
    let off: Vec<f64> = without
        .winds_en_mps
        .iter()
        .zip(&mean_wind)
        .map(|(a, b)| distance(*a, *b))
        .collect();
    println!(
        "winds off the attitude against the anemometer's means: median {:.2}, p90 {:.2} m/s \
         (the anemometer's own |w|: median {:.2} m/s)",
        spread(off.clone()).0,
        spread(off).1,
        spread(mean_wind.iter().map(|w| w[0].hypot(w[1])).collect()).0
    );
    let (mut a, mut b) = (vec![], vec![]);
    for i in 1..numbers.len() {
        if numbers[i] == numbers[i - 1] + 1 {
            a.push(distance(mean_wind[i], mean_wind[i - 1]));
            b.push(distance(
                without.winds_en_mps[i],
                without.winds_en_mps[i - 1],
            ));
        }
    }
    println!(
        "{} pairs of consecutive flights: the wind changes by a median {:.2} m/s \
         (anemometer), {:.2} m/s (attitude)",
        a.len(),
        spread(a).0,
        spread(b).0
    );

    // 2. The held-out pre-flight predictions in three winds.
    let mut errors: [Vec<f64>; 3] = [vec![], vec![], vec![]];
    let (mut determined, mut compared) = (0, 0);
    for (n, log) in &logs {
        if n % 3 == 0 {
            continue;
        }
        let Ok((anemometer, _)) = preflight(log, &model, &fv) else {
            continue;
        };
        let with_wind = |w: [f64; 2]| {
            let mut l = log.clone();
            for (air, v) in l.air_vel_en_m_s.iter_mut().zip(&log.vel_world_m_s) {
                *air = [v[0] - w[0], v[1] - w[1]];
            }
            l
        };
        let spans = log.resample(model.dt_s, model.max_gap_s)?;
        let read = flight_rows_at(&spans, log.origin_lon_lat_alt[2], false)
            .and_then(|r| r.steady_wind(k_file))
            .filter(|w| w.determined());
        determined += usize::from(read.is_some());
        let (Ok((calm, _)), Ok((attitude, _))) = (
            preflight(&with_wind([0.0; 2]), &model, &fv),
            preflight(&with_wind(read.map_or([0.0; 2], |w| w.en_mps)), &model, &fv),
        ) else {
            continue;
        };
        compared += 1;
        for (e, p) in errors.iter_mut().zip([anemometer, calm, attitude]) {
            e.push(p.charge_error_rel);
        }
    }
    println!(
        "held-out pre-flight, {compared} flights ({determined} with a wind determined by \
         the attitude at the file's {k_file:.4} m²/kg):"
    );
    for (label, e) in ["anemometer's mean wind", "calm", "attitude's wind"]
        .iter()
        .zip(errors)
    {
        let signed = spread(e.clone()).0;
        let (median, p90) = spread(e.iter().map(|x| x.abs()).collect());
        println!(
            "  {label:24} median |ΔQ| {:.1} %, p90 {:.1} %, signed {:+.1} %",
            100.0 * median,
            100.0 * p90,
            100.0 * signed
        );
    }
    Ok(())
}
