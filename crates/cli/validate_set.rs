//! `sortie validate-set DIR --vehicle FILE --out OUT`: replay and pre-flight prediction
//! of every Matrice 100 log (`.csv`, `.csv.gz`) in a folder, in parallel;
//! `OUT/flights.csv` (one row per file, unreadable ones with the reason),
//! `OUT/summary.json` (median and p90 of |charge error|, RMSE medians, the coverage of the
//! vehicle's 90 % pre-flight interval, per kind and split), plots. The identification
//! that `--fit` ran is `sortie calibrate` now (`calibrate.rs`); `--fit` says so and
//! exits 2.

use std::path::Path;
use std::process::ExitCode;

use anyhow::{bail, Context, Result};
use serde::Serialize;
use sortie_planner::vehicle::{Calibration, FlightVehicle};
use sortie_report::{write_json, OutputDir, RefLine, Series, XyFigure, PALETTE};
use sortie_validate::m100_replay::fit::is_training;
use sortie_validate::m100_replay::set::{
    climb_target, evaluate_files_observed, list_logs, FlightKind, FlightOutcome, SetStats,
};
use sortie_validate::m100_replay::M100Model;

/// Confidence of the pre-flight interval whose coverage is reported.
const COVERAGE_CONFIDENCE: f64 = 0.9;

/// The fraction of a group's flights whose measured charge lies inside the 90 %
/// pre-flight interval of the vehicle's `[calibration]` (null, with the reason, for a
/// vehicle without one).
#[derive(Serialize)]
struct Coverage {
    confidence: f64,
    /// Flights with a pre-flight prediction.
    flights: usize,
    /// Inside the interval / `flights`.
    value: Option<f64>,
    /// Why `value` is null.
    reason: Option<String>,
}

fn coverage<'a>(
    calibration: Option<&Calibration>,
    outcomes: impl Iterator<Item = &'a FlightOutcome>,
) -> Coverage {
    let pf: Vec<_> = outcomes.filter_map(|o| o.preflight.as_ref().ok()).collect();
    let Some(c) = calibration else {
        return Coverage {
            confidence: COVERAGE_CONFIDENCE,
            flights: pf.len(),
            value: None,
            reason: Some(
                "the vehicle file has no [calibration]: its prediction interval is unknown (sortie calibrate writes one)"
                    .into(),
            ),
        };
    };
    let inside = pf
        .iter()
        .filter(|p| {
            c.preflight_interval(p.charge_pred_ah, COVERAGE_CONFIDENCE)
                .is_some_and(|i| {
                    i.lower_ah.is_some_and(|lo| p.charge_meas_ah >= lo)
                        && p.charge_meas_ah <= i.upper_ah
                })
        })
        .count();
    Coverage {
        confidence: COVERAGE_CONFIDENCE,
        flights: pf.len(),
        value: (!pf.is_empty()).then(|| inside as f64 / pf.len() as f64),
        reason: pf
            .is_empty()
            .then(|| "no flight with a pre-flight prediction".into()),
    }
}

/// Statistics of one model over the groups of flights.
#[derive(Serialize)]
struct Groups {
    cruise: SetStats,
    cruise_training: SetStats,
    cruise_held_out: SetStats,
    hover: SetStats,
    /// Per split, the coverage of the 90 % pre-flight interval.
    preflight_interval_coverage: SplitCoverage,
}

#[derive(Serialize)]
struct SplitCoverage {
    cruise: Coverage,
    cruise_training: Coverage,
    cruise_held_out: Coverage,
}

fn groups(o: &[FlightOutcome], calibration: Option<&Calibration>) -> Groups {
    let cruise = || o.iter().filter(|f| f.kind == FlightKind::Cruise);
    let train = |f: &&FlightOutcome| f.number.is_some_and(is_training);
    Groups {
        cruise: SetStats::of(cruise()),
        cruise_training: SetStats::of(cruise().filter(train)),
        cruise_held_out: SetStats::of(cruise().filter(|f| !train(f))),
        hover: SetStats::of(o.iter().filter(|f| f.kind == FlightKind::Hover)),
        preflight_interval_coverage: SplitCoverage {
            cruise: coverage(calibration, cruise()),
            cruise_training: coverage(calibration, cruise().filter(train)),
            cruise_held_out: coverage(calibration, cruise().filter(|f| !train(f))),
        },
    }
}

#[derive(Serialize)]
struct Problem {
    flight: String,
    kind: &'static str,
    reason: String,
}

#[derive(Serialize)]
struct Summary {
    command: &'static str,
    dir: String,
    vehicle: String,
    files: usize,
    /// Files with a replay or a pre-flight figure; 0 makes the exit code 1.
    evaluated: usize,
    kinds: std::collections::BTreeMap<&'static str, usize>,
    split: &'static str,
    /// Files without a replay or a pre-flight figure, and why.
    not_evaluated: Vec<Problem>,
    /// The vehicle file as given (datasheet values for m100.toml).
    vehicle_file: Groups,
    /// The own-climb replays' target: the median relative charge error of the training
    /// cruise flights' climbs at the file's payload (`set::climb_target`); null without one.
    own_climb_target_error_rel: Option<f64>,
}

fn f(v: f64) -> String {
    format!("{v:.5}")
}

fn opt(v: Option<f64>) -> String {
    v.map(f).unwrap_or_default()
}

/// The columns of one model's figures.
fn model_cells(o: &FlightOutcome) -> Vec<String> {
    let r = o.replay.as_ref().ok();
    let p = o.preflight.as_ref().ok();
    vec![
        opt(r.map(|r| r.charge_meas_ah)),
        opt(r.map(|r| r.charge_pred_ah)),
        opt(r.map(|r| r.charge_error_rel)),
        opt(r.map(|r| r.energy_error_rel)),
        opt(p.map(|p| p.charge_pred_ah)),
        opt(p.map(|p| p.charge_error_rel)),
        opt(p.map(|p| p.mission_time_s)),
        opt(r.map(|r| r.current_rmse_a)),
        opt(r.map(|r| r.current_rmse_rel)),
        opt(r.map(|r| r.voltage_rmse_v)),
        opt(r.map(|r| r.voltage_rmse_rel)),
        opt(r.and_then(|r| r.model_depleted_at_s)),
        opt(o.climb_error_rel),
        opt(o.replay_own_mass.as_ref().ok().map(|x| x.0)),
        opt(o
            .replay_own_mass
            .as_ref()
            .ok()
            .map(|x| x.1.charge_error_rel)),
    ]
}

const MODEL_COLUMNS: [&str; 15] = [
    "replay_charge_meas_ah",
    "replay_charge_pred_ah",
    "replay_charge_error_rel",
    "replay_energy_error_rel",
    "preflight_charge_pred_ah",
    "preflight_charge_error_rel",
    "preflight_mission_time_s",
    "current_rmse_a",
    "current_rmse_rel",
    "voltage_rmse_v",
    "voltage_rmse_rel",
    "replay_model_depleted_at_s",
    "climb_charge_error_rel",
    "own_climb_payload_kg",
    "own_climb_charge_error_rel",
];

fn write_table(path: &Path, base: &[FlightOutcome]) -> Result<()> {
    let mut w = csv::Writer::from_path(path).with_context(|| format!("{}", path.display()))?;
    let mut header: Vec<String> = [
        "flight",
        "type",
        "split",
        "cruise_speed_mps",
        "cruise_height_m",
        "wind_mps",
        "window_s",
        "measured_charge_ah",
        "soc_initial",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    header.extend(MODEL_COLUMNS.iter().map(|s| s.to_string()));
    header.push("error".into());
    w.write_record(&header)?;
    for o in base {
        let rt = o.route.as_ref();
        let mut row = vec![
            o.flight.clone(),
            o.kind.name().to_string(),
            match o.number {
                Some(n) if is_training(n) => "train".into(),
                Some(_) => "held_out".into(),
                None => String::new(),
            },
            opt(rt.map(|r| r.cruise_speed_mps)),
            opt(rt.map(|r| r.cruise_height_m)),
            opt(rt.map(|r| r.wind_mps[0].hypot(r.wind_mps[1]))),
            opt(rt.map(|r| r.window_duration_s)),
            opt(rt.map(|r| r.charge_meas_ah)),
            opt(o.replay.as_ref().ok().map(|r| r.soc_initial)),
        ];
        row.extend(model_cells(o));
        row.push(o.error().unwrap_or_default().replace(['\n', '\r'], " "));
        w.write_record(&row)?;
    }
    w.flush()?;
    Ok(())
}

/// (x, y) of the cruise flights where both exist.
fn points(
    o: &[FlightOutcome],
    x: impl Fn(&FlightOutcome) -> Option<f64>,
    y: impl Fn(&FlightOutcome) -> Option<f64>,
) -> (Vec<f64>, Vec<f64>) {
    o.iter()
        .filter(|f| f.kind == FlightKind::Cruise)
        .filter_map(|f| Some((x(f)?, y(f)?)))
        .unzip()
}

/// The x value of a flight in an error plot.
type XOf = fn(&FlightOutcome) -> Option<f64>;

fn plots(dir: &Path, vehicle: &str, base: &[FlightOutcome]) -> Result<()> {
    let sets: Vec<(&str, &[FlightOutcome])> = vec![("vehicle file", base)];
    let rq = |f: &FlightOutcome| {
        f.replay
            .as_ref()
            .ok()
            .map(|r| (r.charge_meas_ah, r.charge_pred_ah))
    };
    let pq = |f: &FlightOutcome| {
        f.preflight
            .as_ref()
            .ok()
            .map(|p| (p.charge_meas_ah, p.charge_pred_ah))
    };
    let mut fig = XyFigure::new(
        format!(
            "Matrice 100 cruise flights: predicted against measured consumed charge — {vehicle}"
        ),
        "measured charge [Ah]",
        "predicted charge [Ah]",
    )
    .diagonal();
    for (k, (name, o)) in sets.iter().enumerate() {
        let (x, y) = points(o, |f| rq(f).map(|q| q.0), |f| rq(f).map(|q| q.1));
        fig = fig.series(Series::markers(format!("replay, {name}"), x, y).color(PALETTE[2 * k]));
        let (x, y) = points(o, |f| pq(f).map(|q| q.0), |f| pq(f).map(|q| q.1));
        fig = fig
            .series(Series::markers(format!("pre-flight, {name}"), x, y).color(PALETTE[2 * k + 1]));
    }
    fig.write(dir, "charge_predicted_vs_measured")?;
    let axes: [(&str, &str, &str, XOf); 2] = [
        (
            "charge_error_vs_speed",
            "cruise speed [m/s]",
            "cruise speed",
            |f| f.route.as_ref().map(|r| r.cruise_speed_mps),
        ),
        (
            "charge_error_vs_wind",
            "mean wind speed [m/s]",
            "mean wind",
            |f| f.route.as_ref().map(|r| r.wind_mps[0].hypot(r.wind_mps[1])),
        ),
    ];
    for (stem, xlabel, what, xf) in axes {
        let mut fig = XyFigure::new(
            format!("Matrice 100 cruise flights: charge error against {what} — {vehicle}"),
            xlabel,
            "charge error, predicted − measured [%]",
        )
        .reference_line(RefLine::horizontal(0.0, "no error"));
        for (k, (name, o)) in sets.iter().enumerate() {
            let (x, y) = points(o, xf, |f| {
                f.replay.as_ref().ok().map(|r| 100.0 * r.charge_error_rel)
            });
            fig =
                fig.series(Series::markers(format!("replay, {name}"), x, y).color(PALETTE[2 * k]));
            let (x, y) = points(o, xf, |f| {
                f.preflight
                    .as_ref()
                    .ok()
                    .map(|p| 100.0 * p.charge_error_rel)
            });
            fig = fig.series(
                Series::markers(format!("pre-flight, {name}"), x, y).color(PALETTE[2 * k + 1]),
            );
        }
        fig.write(dir, stem)?;
    }
    Ok(())
}

fn pct(v: Option<f64>) -> String {
    v.map_or_else(|| "–".into(), |x| format!("{:.1} %", 100.0 * x))
}

fn print_groups(name: &str, g: &Groups) {
    for (label, s) in [
        ("cruise", &g.cruise),
        ("cruise, training", &g.cruise_training),
        ("cruise, held out", &g.cruise_held_out),
    ] {
        outln!(
            "  {name:<9} {label:<17} n={:<3} |dQ| replay median {} p90 {} (own climb mass {}) · pre-flight median {} p90 {} · V RMSE median {}",
            s.flights,
            pct(s.replay_abs_charge_error.median),
            pct(s.replay_abs_charge_error.p90),
            pct(s.replay_own_mass_abs_charge_error.median),
            pct(s.preflight_abs_charge_error.median),
            pct(s.preflight_abs_charge_error.p90),
            pct(s.voltage_rmse_rel.median),
        );
    }
}

pub fn run_cmd(dir: &Path, vehicle: &Path, out: &Path, do_fit: bool) -> Result<ExitCode> {
    if do_fit {
        bail!(
            "validate-set --fit is now `sortie calibrate {} --vehicle {} --train mod:3:0 --mass-unknown --out DIR` \
             (it writes the calibrated vehicle file); then `sortie validate-set` with that file evaluates it",
            dir.display(),
            vehicle.display()
        );
    }
    // First: refuse an --out sortie did not write before reading the logs.
    let outdir =
        OutputDir::create(out).with_context(|| format!("cannot create {}", out.display()))?;
    // The APC table as the vehicle file names it (beside it, or in $SORTIE_DATA_DIR).
    let fv = FlightVehicle::load(vehicle)?;
    let model = M100Model::from_flight_vehicle(&fv)?;
    if !dir.is_dir() {
        bail!("{}: not a folder of Matrice 100 logs", dir.display());
    }
    let paths = list_logs(dir)?;
    if paths.is_empty() {
        let autopilot = std::fs::read_dir(dir)
            .map(|entries| {
                entries
                    .flatten()
                    .any(|e| crate::log_kind::has_autopilot_ending(&e.path()))
            })
            .unwrap_or(false);
        if autopilot {
            bail!(
                "{}: no .csv or .csv.gz logs in the folder: validate-set reads Matrice 100 \
                 CSV logs; for PX4 or ArduPilot logs, `sortie calibrate {} --vehicle V --out \
                 DIR` estimates the held-out error (k-fold, `[calibration]` in the file it \
                 writes) and `sortie validate --log LOG` compares one flight",
                dir.display(),
                dir.display()
            );
        }
        bail!("{}: no .csv or .csv.gz logs in the folder", dir.display());
    }
    let bars = crate::progress::Bars::stderr();
    let base = evaluate_files_observed(&paths, &model, &fv, &bars, "files");
    bars.finish();
    write_table(&outdir.join("flights.csv"), &base)?;
    plots(outdir.path(), &fv.vehicle.file.name, &base)?;
    let mut kinds = std::collections::BTreeMap::new();
    for o in &base {
        *kinds.entry(o.kind.name()).or_insert(0) += 1;
    }
    let not_evaluated = base
        .iter()
        .filter_map(|o| {
            o.error().map(|e| Problem {
                flight: o.flight.clone(),
                kind: o.kind.name(),
                reason: e,
            })
        })
        .collect();
    let summary = Summary {
        command: "validate-set",
        dir: dir.display().to_string(),
        vehicle: vehicle.display().to_string(),
        files: base.len(),
        evaluated: base
            .iter()
            .filter(|o| o.replay.is_ok() || o.preflight.is_ok())
            .count(),
        kinds,
        split: "training = cruise flights whose number is ≡ 0 (mod 3); held out = the rest",
        not_evaluated,
        vehicle_file: groups(&base, fv.vehicle.calibration.as_ref()),
        own_climb_target_error_rel: climb_target(&base),
    };
    write_json(outdir.join("summary.json"), &summary)?;
    let path = outdir.commit()?;
    outln!(
        "{} files: {}",
        summary.files,
        summary
            .kinds
            .iter()
            .map(|(k, n)| format!("{n} {k}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    for p in &summary.not_evaluated {
        outln!("  not evaluated: {} ({}): {}", p.flight, p.kind, p.reason);
    }
    print_groups("file", &summary.vehicle_file);
    let c = &summary.vehicle_file.preflight_interval_coverage;
    for (label, x) in [
        ("training", &c.cruise_training),
        ("held out", &c.cruise_held_out),
    ] {
        match (x.value, &x.reason) {
            (Some(v), _) => outln!(
                "  90 % pre-flight interval covers {:.1} % of the {} {label} cruise flights",
                100.0 * v,
                x.flights
            ),
            (None, Some(r)) => outln!("  90 % pre-flight interval, {label}: unknown ({r})"),
            (None, None) => {}
        }
    }
    outln!("results in {}", path.display());
    if summary.evaluated == 0 {
        eprintln!(
            "WARNING: none of the {} logs in {} could be evaluated (reasons in summary.json's \
             `not_evaluated` and above); exit 1: there is no result to use",
            summary.files,
            dir.display()
        );
        return Ok(ExitCode::from(1));
    }
    Ok(ExitCode::SUCCESS)
}
