//! `sortie validate`: a logged flight through the model, compared with what was measured.
//! The log's format is recognised from its first bytes: a NeuroBEM log (rotor speeds
//! measured: flatness + rotor model against them) or a Matrice 100 delivery log (battery
//! current and voltage measured: the whole chain against them), or a PX4 ULog / ArduPilot
//! DataFlash log (the same chain through the neutral flight log: [`validate_log`]).

use std::path::Path;
use std::process::ExitCode;

use anyhow::{anyhow, bail, Context, Result};
use serde::Serialize;
use sortie_dynamics::mixer::QuadXCorner;
use sortie_logs::m100::M100Log;
use sortie_logs::neurobem::NeuroBemLog;
use sortie_planner::speed_residual::SpeedResidual;
use sortie_planner::vehicle::FlightVehicle;
use sortie_report::{write_json, OutputDir, RefLine, Series, TimeSeriesFigure, XyFigure, PALETTE};
use sortie_validate::m100_replay::{
    replay as m100_replay, M100Model, ReplayDiagnostics, ReplayMetrics,
};
use sortie_validate::rotor_speeds::{
    fit, validate_log_split_with, FitOptions, FitReport, RotorValidation, Split, ValidationError,
    ValidationMetrics, ValidationModel,
};

use crate::log_kind::{self, LogKind};
use crate::simulate::file_name;

#[path = "validate_log.rs"]
pub(crate) mod validate_log;
#[path = "validate_voltage.rs"]
mod voltage;
use voltage::{PackVoltageSummary, VoltageRuns, WithVoltage};

fn sniff(path: &Path) -> Result<LogKind> {
    match log_kind::sniff(path)? {
        Some(k) => Ok(k),
        None => bail!(
            "{}:1: unrecognised log header: expected a NeuroBEM log (columns `t`, …, `mot 1`..`mot 4`) \
             or a Matrice 100 log (columns `time`, `battery_voltage`, `battery_current`, …), \
             a PX4 ULog or an ArduPilot DataFlash log",
            path.display()
        ),
    }
}

pub fn run_cmd(log: &Path, vehicle: &Path, out: &Path) -> Result<ExitCode> {
    // First: refuse an --out sortie did not write before reading the log.
    let dir = OutputDir::create(out).with_context(|| format!("cannot create {}", out.display()))?;
    match sniff(log)? {
        LogKind::NeuroBem => neurobem(log, vehicle, dir),
        LogKind::M100 => m100(log, vehicle, dir),
        LogKind::Autopilot => validate_log::run(log, vehicle, dir),
    }
}

/// NeuroBEM: a rotor-speed RMSE above this fraction of the mean measured speed means the
/// log is not of this vehicle (the shipped vehicle file: ≈ 1.5 %; a doubled mass: ≈ 40 %).
const ROTOR_SPEED_MISMATCH_REL: f64 = 0.25;

/// Matrice 100: a mean measured current outside [1/F, F] × the model's mean current means
/// the log is not of this vehicle (the datasheet `m100.toml` under-predicts by ≈ 1.7×).
pub(crate) const CURRENT_MISMATCH_FACTOR: f64 = 2.0;

/// Matrice 100: more saturated steps than this fraction of the compared ones means the
/// vehicle cannot fly what was logged.
const SATURATED_MISMATCH_FRACTION: f64 = 0.1;

/// Prints the reasons the log does not match the vehicle loudly on stderr and returns
/// the exit code: 0 when there are none, 1 otherwise.
pub(crate) fn verdict(mismatch: &[String]) -> ExitCode {
    if mismatch.is_empty() {
        return ExitCode::SUCCESS;
    }
    for m in mismatch {
        eprintln!("WARNING: the log does not match the vehicle: {m}");
    }
    eprintln!(
        "exit 1: the comparison is not a validation of this vehicle (`mismatch` in summary.json); \
         check that --vehicle is the vehicle that flew --log"
    );
    ExitCode::from(1)
}

/// The keys every `validate` summary opens with.
#[derive(Serialize)]
pub(crate) struct ValidateHead {
    command: &'static str,
    format: &'static str,
    log_file: String,
    vehicle: String,
    /// The log does not match the vehicle (`mismatch_reasons`); exit code 1.
    mismatch: bool,
    /// Why (empty when it matches).
    mismatch_reasons: Vec<String>,
}

impl ValidateHead {
    /// The head of a `format` log at `log_path` against `vehicle`, flagged by `mismatch`.
    pub(crate) fn new(
        format: &'static str,
        log_path: &Path,
        vehicle: String,
        mismatch: &[String],
    ) -> Self {
        Self {
            command: "validate",
            format,
            log_file: log_path.display().to_string(),
            vehicle,
            mismatch: !mismatch.is_empty(),
            mismatch_reasons: mismatch.to_vec(),
        }
    }
}

#[derive(Serialize)]
struct NeuroBemSummary {
    #[serde(flatten)]
    head: ValidateHead,
    rows: usize,
    /// RMSE over the four rotors and all rows, divided by the mean measured speed.
    rotor_speed_rmse_rel: f64,
    /// RMSE of the collective thrust at the measured speeds against m·acc z (plus drag),
    /// divided by its mean.
    thrust_rmse_rel: f64,
    /// RMSE of the predicted terminal voltage (current from the measured rotor speeds,
    /// the vehicle file's pack) against the logged `vbat`, divided by its mean.
    voltage_rmse_rel: f64,
    /// The vehicle file's model, as is (with its learned speed residual, if it has one),
    /// with the voltage keys of `pack_voltage.measured_speeds` beside the rotor ones.
    metrics: WithVoltage,
    /// The same on the first half of the rows (the shipped NeuroBEM coefficients were
    /// fitted on the first halves of the stored segments) …
    vehicle_first_half: WithVoltage,
    /// … and on the second half (held out from that fit).
    vehicle_second_half: WithVoltage,
    /// The learned rotor-speed residual file (`[validation] speed_residual`), if any.
    speed_residual: Option<String>,
    /// With a residual: the physical chain alone (without it), whole log and halves.
    physical_chain: Option<Halves>,
    /// The same chain with C_T, its airspeed terms, the lever arms, spins, the yaw
    /// torque ratio and a linear aerodynamic moment fitted on the first half of the log,
    /// and evaluated on the held-out second half.
    fitted_on_first_half: FitReport,
    /// The measured battery voltage against the vehicle file's pack: current from the
    /// measured and from the chain's rotor speeds, and the pack fitted on the first half.
    pack_voltage: PackVoltageSummary,
}

#[derive(Serialize)]
struct Halves {
    metrics: ValidationMetrics,
    first_half: ValidationMetrics,
    second_half: ValidationMetrics,
}

fn neurobem(log_path: &Path, vehicle_path: &Path, dir: OutputDir) -> Result<ExitCode> {
    let fv = FlightVehicle::load(vehicle_path)?;
    let log = NeuroBemLog::read(log_path)?;
    check_neurobem_layout(&fv, vehicle_path)?;
    let runs = NeuroBemRuns::compute(&log, log_path, &fv, vehicle_path)?;
    let residual = fv.speed_residual.as_deref();
    let title = file_name(log_path);
    let subject = format!("{title} ({})", fv.vehicle.file.name);
    write_rotor_speed_scatter(&dir, &subject, &runs.vehicle)?;
    write_rotor_speed_time(&dir, &subject, &runs, residual.is_some())?;
    let model = ValidationModel::from_vehicle(&fv, 1.225)
        .map_err(|e| anyhow!("{}: {e}", vehicle_path.display()))?;
    let volts = VoltageRuns::compute(&log, log_path, &fv, &model, runs.cut)?;
    volts.write_plot(&dir, &subject, runs.cut)?;
    let mut mismatch = neurobem_mismatch(&runs.vehicle.metrics);
    mismatch.extend(volts.mismatch(&fv));
    let s = NeuroBemSummary::new(log_path, &fv, runs, &volts, &mismatch);
    write_json(dir.join("summary.json"), &s)?;
    let path = dir.commit()?;
    print_neurobem(&title, &s, residual);
    volts.print();
    outln!("results in {}", path.display());
    Ok(verdict(&mismatch))
}

/// Refuses a vehicle that is not a quad-X in NeuroBEM's rotor order (1 back-right,
/// 2 front-right, 3 back-left, 4 front-left).
fn check_neurobem_layout(fv: &FlightVehicle, vehicle_path: &Path) -> Result<()> {
    if fv.vehicle.powertrain.rotors != 4 {
        bail!(
            "{}: field `rotors`: a NeuroBEM log has 4 rotors",
            vehicle_path.display()
        );
    }
    let order = [
        QuadXCorner::BackRight,
        QuadXCorner::FrontRight,
        QuadXCorner::BackLeft,
        QuadXCorner::FrontLeft,
    ];
    if fv.rotor_order != order {
        bail!(
            "{}: field `airframe.rotor_order`: a NeuroBEM log is in the order back_right, front_right, back_left, front_left",
            vehicle_path.display()
        );
    }
    Ok(())
}

/// The NeuroBEM log through the vehicle file's chain, with and without its learned
/// residual, and the chain refitted on the log's first half.
struct NeuroBemRuns {
    /// The vehicle file's model as is, whole log.
    vehicle: RotorValidation,
    /// The same on the first and the second half of the rows.
    halves: (ValidationMetrics, ValidationMetrics),
    /// With a residual: the physical chain alone, whole log and halves.
    physical: Option<(RotorValidation, ValidationMetrics, ValidationMetrics)>,
    /// The chain fitted on the first half, evaluated on the second.
    fitted: FitReport,
    /// The first row of the second half.
    cut: usize,
}

impl NeuroBemRuns {
    fn compute(
        log: &NeuroBemLog,
        log_path: &Path,
        fv: &FlightVehicle,
        vehicle_path: &Path,
    ) -> Result<NeuroBemRuns> {
        let rho = 1.225;
        // The vehicle file's chain as is: rotor (with its airspeed terms), mixer (geometry,
        // spins, yaw ratio) and aerodynamic moment.
        let model = ValidationModel::from_vehicle(fv, rho)
            .map_err(|e| anyhow!("{}: {e}", vehicle_path.display()))?;
        let residual = fv.speed_residual.as_deref();
        let at_log = |e: ValidationError| anyhow!("{}: {e}", log_path.display());
        // The halves: the shipped NeuroBEM fits trained on the first, held out the second.
        let cut = log.len() / 2;
        let (vehicle, first, second) =
            validate_log_split_with(log, &model, residual, cut).map_err(at_log)?;
        // Without the residual: the physical chain alone, for comparison.
        let physical = match residual {
            None => None,
            Some(_) => Some(validate_log_split_with(log, &model, None, cut).map_err(at_log)?),
        };
        let fitted = fit(
            &[log],
            &model,
            Split::FirstFraction {
                train_fraction: 0.5,
            },
            &FitOptions::default(),
        )
        .map_err(|e| anyhow!("{}: fit: {e}", log_path.display()))?;
        Ok(NeuroBemRuns {
            vehicle,
            halves: (first, second),
            physical,
            fitted,
            cut,
        })
    }
}

/// `rotor_speed_scatter`: predicted against measured rotor speed, every 8th row of each
/// rotor (2 ms rows).
fn write_rotor_speed_scatter(dir: &OutputDir, subject: &str, v: &RotorValidation) -> Result<()> {
    let mut fig = XyFigure::new(
        format!("Rotor speed, predicted against measured — {subject}"),
        "measured rotor speed [rad/s]",
        "predicted rotor speed [rad/s]",
    )
    .diagonal();
    for i in 0..4 {
        let (m, p): (Vec<f64>, Vec<f64>) = v
            .measured_rad_s
            .iter()
            .zip(&v.predicted_rad_s)
            .step_by(8)
            .map(|(m, p)| (m[i], p[i]))
            .unzip();
        fig = fig.series(Series::markers(format!("rotor {}", i + 1), m, p).color(PALETTE[i]));
    }
    fig.write(dir.path(), "rotor_speed_scatter")?;
    Ok(())
}

/// `rotor_speed_time`: rotor 1's measured and predicted speed against time (and the
/// physical chain's alone when the vehicle has a learned residual), with the start of the
/// held-out half marked.
fn write_rotor_speed_time(
    dir: &OutputDir,
    subject: &str,
    runs: &NeuroBemRuns,
    with_residual: bool,
) -> Result<()> {
    let v = &runs.vehicle;
    let col = |x: &[[f64; 4]], i: usize| x.iter().map(|r| r[i]).collect::<Vec<f64>>();
    let mut time_fig = TimeSeriesFigure::new(
        format!("Rotor 1 speed, measured and predicted — {subject}"),
        "time [s]",
        "rotor speed [rad/s]",
    )
    .series(Series::line("measured", v.t_s.clone(), col(&v.measured_rad_s, 0)).color(PALETTE[0]));
    if let Some((p, _, _)) = &runs.physical {
        time_fig = time_fig.series(
            Series::line(
                "predicted (physical chain alone)",
                p.t_s.clone(),
                col(&p.predicted_rad_s, 0),
            )
            .color(PALETTE[2]),
        );
    }
    let label = if with_residual {
        "predicted (vehicle file, with its learned residual)"
    } else {
        "predicted (vehicle file)"
    };
    time_fig
        .series(Series::line(label, v.t_s.clone(), col(&v.predicted_rad_s, 0)).color(PALETTE[3]))
        // Where the shipped NeuroBEM fits' training half ends (`vehicle_first_half`).
        .reference_line(RefLine::vertical(
            v.t_s[runs.cut],
            "second half (held out of the fits)",
        ))
        .write(dir.path(), "rotor_speed_time")?;
    Ok(())
}

/// Why the NeuroBEM log is not of this vehicle, judged from the vehicle model's `metrics`
/// (empty when it is).
fn neurobem_mismatch(metrics: &ValidationMetrics) -> Vec<String> {
    let mut mismatch = Vec::new();
    if metrics.rotor_speed_rmse_rel > ROTOR_SPEED_MISMATCH_REL {
        mismatch.push(format!(
            "rotor-speed RMSE {:.1} % of the mean measured speed (above {:.0} %)",
            100.0 * metrics.rotor_speed_rmse_rel,
            100.0 * ROTOR_SPEED_MISMATCH_REL
        ));
    }
    mismatch
}

impl NeuroBemSummary {
    fn new(
        log_path: &Path,
        fv: &FlightVehicle,
        runs: NeuroBemRuns,
        volts: &VoltageRuns,
        mismatch: &[String],
    ) -> NeuroBemSummary {
        let v = runs.vehicle;
        let [all, first, second] = &volts.measured_metrics;
        NeuroBemSummary {
            head: ValidateHead::new("neurobem", log_path, fv.vehicle.file.name.clone(), mismatch),
            rows: v.metrics.rows,
            rotor_speed_rmse_rel: v.metrics.rotor_speed_rmse_rel,
            thrust_rmse_rel: v.metrics.thrust_rmse_rel,
            voltage_rmse_rel: all.voltage_rmse_rel,
            metrics: WithVoltage::new(v.metrics, all),
            vehicle_first_half: WithVoltage::new(runs.halves.0, first),
            vehicle_second_half: WithVoltage::new(runs.halves.1, second),
            speed_residual: fv
                .speed_residual
                .as_deref()
                .map(|r| r.source.display().to_string()),
            physical_chain: runs.physical.map(|(p, first_half, second_half)| Halves {
                metrics: p.metrics,
                first_half,
                second_half,
            }),
            fitted_on_first_half: runs.fitted,
            pack_voltage: volts.summary(),
        }
    }
}

/// The NeuroBEM summary's figures on stdout (before `results in …`).
fn print_neurobem(title: &str, s: &NeuroBemSummary, residual: Option<&SpeedResidual>) {
    outln!("{title}: {} rows", s.rows);
    outln!(
        "  vehicle model:           rotor_speed_rmse_rel {:.2} %, thrust_rmse_rel {:.2} %",
        100.0 * s.rotor_speed_rmse_rel,
        100.0 * s.thrust_rmse_rel
    );
    outln!(
        "  vehicle model by half:   first {:.2} %, second {:.2} % (rotor_speed_rmse_rel)",
        100.0 * s.vehicle_first_half.rotor.rotor_speed_rmse_rel,
        100.0 * s.vehicle_second_half.rotor.rotor_speed_rmse_rel
    );
    if let Some(r) = residual {
        let out_rows = s.metrics.rotor.residual_rows_outside_training_range;
        outln!(
            "  learned residual:        {} ({} networks); {out_rows} of {} rows ({:.1} %) outside its training range",
            file_name(&r.source),
            r.members(),
            s.rows,
            100.0 * out_rows as f64 / s.rows as f64
        );
    }
    if let Some(p) = &s.physical_chain {
        outln!(
            "  without its residual:    rotor_speed_rmse_rel {:.2} % (first half {:.2} %, second {:.2} %)",
            100.0 * p.metrics.rotor_speed_rmse_rel,
            100.0 * p.first_half.rotor_speed_rmse_rel,
            100.0 * p.second_half.rotor_speed_rmse_rel
        );
    }
    outln!(
        "  fitted on first half:    held-out rotor_speed_rmse_rel {:.2} %, thrust_rmse_rel {:.2} %",
        100.0 * s.fitted_on_first_half.heldout.rotor_speed_rmse_rel,
        100.0 * s.fitted_on_first_half.heldout.thrust_rmse_rel
    );
}

#[derive(Serialize)]
struct M100Summary {
    #[serde(flatten)]
    head: ValidateHead,
    current_rmse_a: f64,
    current_rmse_rel: f64,
    voltage_rmse_v: f64,
    charge_error_rel: f64,
    energy_error_rel: f64,
    metrics: ReplayMetrics,
    /// Window, initial state, clamped steps (`model_depleted`: the model's pack emptied
    /// before the log ended and the replay went on with the SoC held at 0).
    #[serde(flatten)]
    diagnostics: ReplayDiagnostics,
    /// The body drag area the logged attitude implies, through the flight's mean
    /// anemometer wind (`sortie_validate::drag_tilt`), beside the vehicle file's; `null`
    /// without forward flight.
    drag_from_attitude: Option<validate_log::DragReading>,
}

fn m100(log_path: &Path, vehicle_path: &Path, dir: OutputDir) -> Result<ExitCode> {
    // The APC table as the vehicle file names it (beside it, or in $SORTIE_DATA_DIR).
    let fv = FlightVehicle::load(vehicle_path)?;
    let model = M100Model::from_flight_vehicle(&fv)?;
    let log = M100Log::read(log_path)?;
    let r = m100_replay(&log, &model).map_err(|e| {
        // Most replay errors name the log already.
        let msg = e.to_string();
        if msg.contains(&log_path.display().to_string()) {
            anyhow!(msg)
        } else {
            anyhow!("{}: {msg}", log_path.display())
        }
    })?;
    let title = file_name(log_path);
    let subject = format!("{title} ({})", fv.vehicle.file.name);
    let t: Vec<f64> = r.series.iter().map(|s| s.t_s).collect();
    let get = |f: fn(&sortie_validate::m100_replay::ReplaySample) -> f64| {
        r.series.iter().map(f).collect::<Vec<f64>>()
    };
    if let Some(t0) = r.diagnostics.model_depleted_at_s {
        eprintln!(
            "warning: {}: the model's pack is empty at t = {t0:.1} s (SoC₀ = {:.3} from the rest \
             voltage {:.2} V) but the logged flight goes on; the replay continues to the end of \
             the log with the model's SoC held at 0 (summary.json: model_depleted)",
            log_path.display(),
            r.diagnostics.soc_initial,
            r.diagnostics.rest_voltage_v
        );
    }
    // The depletion, marked on both plots.
    let mark = |fig: TimeSeriesFigure| match r.diagnostics.model_depleted_at_s {
        Some(t0) => fig.reference_line(RefLine::vertical(t0, "model pack empty (SoC 0)")),
        None => fig,
    };
    mark(TimeSeriesFigure::new(
        format!("Battery current, predicted and measured — {subject}"),
        "time [s]",
        "battery current [A]",
    ))
    .series(Series::line("measured", t.clone(), get(|s| s.i_meas_a)).color(PALETTE[0]))
    .series(Series::line("predicted", t.clone(), get(|s| s.i_pred_a)).color(PALETTE[3]))
    .write(dir.path(), "current")?;
    mark(TimeSeriesFigure::new(
        format!("Battery voltage, predicted and measured — {subject}"),
        "time [s]",
        "battery voltage [V]",
    ))
    .series(Series::line("measured", t.clone(), get(|s| s.v_meas_v)).color(PALETTE[0]))
    .series(Series::line("predicted", t, get(|s| s.v_pred_v)).color(PALETTE[3]))
    .write(dir.path(), "voltage")?;
    let m = r.metrics;
    // The pack first, as for PX4 and ArduPilot logs: a rest voltage of another cell count.
    // (A nearly empty start is the depletion flagged above, not a mismatch: the data set
    // has such flights, e.g. flight 60 at SoC 0.08.)
    let cells = fv.vehicle.powertrain.battery.params.cells_series;
    let mut mismatch: Vec<String> =
        validate_log::cell_mismatch("rest voltage", r.diagnostics.rest_voltage_v, cells)
            .into_iter()
            .collect();
    let ratio = m.mean_current_meas_a / m.mean_current_pred_a;
    if !(1.0 / CURRENT_MISMATCH_FACTOR..=CURRENT_MISMATCH_FACTOR).contains(&ratio) {
        mismatch.push(format!(
            "mean measured current {:.2} A is {ratio:.2} × the {:.2} A the vehicle draws for the \
             logged flight (outside 1/{f}..{f})",
            m.mean_current_meas_a,
            m.mean_current_pred_a,
            f = CURRENT_MISMATCH_FACTOR
        ));
    }
    let saturated = r.diagnostics.saturated_steps as f64 / r.series.len().max(1) as f64;
    if saturated > SATURATED_MISMATCH_FRACTION {
        mismatch.push(format!(
            "{:.1} % of the compared steps saturated (above {:.0} %): the vehicle cannot fly \
             what was logged",
            100.0 * saturated,
            100.0 * SATURATED_MISMATCH_FRACTION
        ));
    }
    let s = M100Summary {
        head: ValidateHead::new(
            "m100",
            log_path,
            vehicle_path.display().to_string(),
            &mismatch,
        ),
        current_rmse_a: m.current_rmse_a,
        current_rmse_rel: m.current_rmse_rel,
        voltage_rmse_v: m.voltage_rmse_v,
        charge_error_rel: m.charge_error_rel,
        energy_error_rel: m.energy_error_rel,
        metrics: m,
        diagnostics: r.diagnostics,
        drag_from_attitude: log
            .resample(model.dt_s, model.max_gap_s)
            .ok()
            .and_then(|spans| {
                let air = model.wind == sortie_validate::m100_replay::WindSource::Anemometer;
                validate_log::DragReading::of(&spans, log.origin_lon_lat_alt[2], air, &model)
            }),
    };
    write_json(dir.join("summary.json"), &s)?;
    let path = dir.commit()?;
    outln!(
        "{title}: current RMSE {:.2} A ({:.1} %), voltage RMSE {:.3} V, charge error {:+.1} %, energy error {:+.1} %",
        s.current_rmse_a,
        100.0 * s.current_rmse_rel,
        s.voltage_rmse_v,
        100.0 * s.charge_error_rel,
        100.0 * s.energy_error_rel
    );
    if let Some(d) = &s.drag_from_attitude {
        outln!("{}", d.line());
    }
    outln!("results in {}", path.display());
    Ok(verdict(&mismatch))
}
