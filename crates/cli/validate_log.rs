//! `sortie validate` on a PX4 ULog or ArduPilot DataFlash log: the log read into the
//! neutral flight log, replayed through the vehicle's whole chain
//! ([`sortie_validate::log_replay`]) and compared with the measured battery current
//! (when measured) and voltage.

use std::path::Path;
use std::process::ExitCode;

use crate::validate::ValidateHead;
use anyhow::{anyhow, bail, Result};
use serde::Serialize;
use sortie_planner::vehicle::FlightVehicle;
use sortie_report::{write_json, OutputDir, RefLine, Series, TimeSeriesFigure, PALETTE};
use sortie_validate::log_replay::{choose_battery, replay_flight_log, LogReplay, CELL_V_RANGE};
use sortie_validate::m100_replay::{M100Model, ReplayDiagnostics};

use super::{verdict, CURRENT_MISMATCH_FACTOR};
use crate::simulate::file_name;

#[derive(Serialize)]
struct Summary<'a> {
    #[serde(flatten)]
    head: ValidateHead,
    /// What was compared: `current_and_voltage`, or `voltage_only` when the log's battery
    /// current is not measured (PX4 `current_a = -1`).
    compared: &'static str,
    /// The payload assumed \[kg\]: 0, the vehicle file's `mass_kg` is taken as all-up.
    payload_kg: f64,
    /// The battery's first logged voltage \[V\], checked against the vehicle's cells.
    first_voltage_v: f64,
    /// The cell count the autopilot was told (PX4 `BAT1_N_CELLS`), when the log says.
    declared_cells: Option<u32>,
    /// The capacity the autopilot was told \[mAh\], when the log says.
    declared_capacity_mah: Option<f64>,
    /// Where the file is cut inside a message: compared up to there (`null`: whole).
    log_cut_at_byte: Option<u64>,
    /// The body drag area the logged attitude implies (`sortie_validate::drag_tilt`, the
    /// ground velocity less the steady wind read off it as airspeed), beside the vehicle
    /// file's; `null` without forward
    /// flight. A replay takes the logged attitude and barely depends on the file's drag
    /// area; a pre-flight check tilts by it.
    drag_from_attitude: Option<DragReading>,
    #[serde(flatten)]
    replay: &'a LogReplay,
    #[serde(flatten)]
    diagnostics: ReplayDiagnostics,
}

/// The drag area read off one log's attitude, beside the vehicle file's.
#[derive(Serialize)]
pub(crate) struct DragReading {
    /// The drag per unit mass k \[m²/kg\].
    k_m2_per_kg: f64,
    /// k × (the vehicle file's mass + the payload assumed) \[m²\].
    cd_area_m2: f64,
    /// The vehicle file's quadratic drag area \[m²\] (as the replay takes it; 0 for none).
    file_cd_area_m2: f64,
    /// Airborne rows read.
    rows: usize,
    /// The airspeed used: the ground velocity less the flight's steady wind, measured
    /// (`ground_speed_less_anemometer_mean_wind`) or, without air data, read off the same
    /// attitude (`ground_speed_less_attitude_wind`).
    airspeed: &'static str,
    /// That wind (East, North) \[m/s\]; `null` with an anemometer.
    wind_en_mps: Option<[f64; 2]>,
    /// Its standard error at that slope (`sortie_validate::drag_tilt::SteadyWind`) \[m/s\];
    /// above `MAX_WIND_STD_ERROR_MPS` (0.5) the flight does not determine it, and the
    /// slope read with it is no better determined.
    wind_std_error_mps: Option<f64>,
}

impl DragReading {
    /// What the attitude of a log's `spans` (origin altitude `alt_m`; `air`: through the
    /// anemometer's mean wind) implies for the vehicle flown as `model` says
    /// (`sortie_validate::drag_tilt`); `None` without forward flight.
    pub(crate) fn of(
        spans: &[sortie_logs::m100::Span],
        alt_m: f64,
        air: bool,
        model: &M100Model,
    ) -> Option<Self> {
        let rows = sortie_validate::drag_tilt::flight_rows_at(spans, alt_m, air)?;
        let (k, winds) = sortie_validate::drag_tilt::solve(std::slice::from_ref(&rows))?;
        let w = winds[0];
        let se = (!air).then(|| rows.wind_std_error_mps(k, w));
        Some(Self {
            k_m2_per_kg: k,
            cd_area_m2: k * (model.mass_kg + model.payload_kg),
            file_cd_area_m2: model.cd_area_m2,
            rows: rows.len(),
            airspeed: if air {
                "ground_speed_less_anemometer_mean_wind"
            } else {
                "ground_speed_less_attitude_wind"
            },
            wind_en_mps: (!air).then_some(w),
            wind_std_error_mps: se,
        })
    }

    /// The line `validate` prints.
    pub(crate) fn line(&self) -> String {
        let air = match self.wind_en_mps {
            Some(w) => format!(
                "the ground speed less a steady wind of {} as airspeed{}",
                wind_text(w),
                match self.wind_std_error_mps {
                    Some(se) if se <= sortie_validate::drag_tilt::MAX_WIND_STD_ERROR_MPS =>
                        format!(", ± {se:.1} m/s"),
                    Some(se) => format!(
                        ", ± {se:.1} m/s: this flight does not determine its wind, nor this area"
                    ),
                    None => ": this flight does not determine its wind, nor this area".into(),
                }
            ),
            None => "the ground speed less the anemometer's mean wind as airspeed".into(),
        };
        format!(
            "  drag area from the logged attitude ≈ {:.4} m² ({} airborne rows, {air}); the \
             vehicle file's {:.4} m²",
            self.cd_area_m2, self.rows, self.file_cd_area_m2
        )
    }
}

/// A steady wind (East, North) [m/s] as a pilot reads it: "4.0 m/s from 270° (east +4.0,
/// north +0.0)", the direction it blows from, clockwise from north.
pub(crate) fn wind_text(w: [f64; 2]) -> String {
    // Rounded first, so that a wind from just west of north reads 000°, not 360°.
    let from = (-w[0]).atan2(-w[1]).to_degrees().round().rem_euclid(360.0);
    format!(
        "{:.1} m/s from {from:03.0}° (east {:+.1}, north {:+.1})",
        w[0].hypot(w[1]),
        w[0],
        w[1]
    )
}

/// A declared capacity further than this fraction from the vehicle's is noted on stderr.
const CAPACITY_NOTE_FRACTION: f64 = 0.25;

/// Replays the autopilot log `log_path` through `vehicle_path` into `dir`; exit 1 when
/// the log does not fit the vehicle (wrong cell count, mean current outside
/// [1/2, 2] × the model's).
pub(crate) fn run(log_path: &Path, vehicle_path: &Path, dir: OutputDir) -> Result<ExitCode> {
    let fv = FlightVehicle::load(vehicle_path)?;
    let mut model = M100Model::from_flight_vehicle(&fv)?;
    model.payload_kg = 0.0;
    let log = crate::log_kind::read_flight_log(log_path)?;
    let name = log.format.name();
    if log.batteries.is_empty() {
        bail!(
            "{}: no battery topic in this {name} log (PX4 `battery_status`, ArduPilot `BAT`, \
             `CURR`), or none monitored (0 V throughout): no measured voltage or current to \
             compare the model with",
            log_path.display()
        );
    }
    if log.position.is_none() {
        bail!(
            "{}: no local position in this {name} log (PX4 `vehicle_local_position`, ArduPilot \
             `POS`): the flight cannot be replayed",
            log_path.display()
        );
    }
    let cells = fv.vehicle.powertrain.battery.params.cells_series;
    let battery = choose_battery(&log, cells).expect("batteries is not empty");
    let first_v = battery.voltage_v.first().copied().unwrap_or(f64::NAN);
    let mut mismatch = Vec::new();
    let declared = log.declared_cells(battery.instance);
    if let Some((param, n)) = declared.as_ref().filter(|(_, n)| *n != cells) {
        mismatch.push(format!(
            "battery {}: the log's {param} = {n}: a {n}-cell pack, the vehicle's has {cells}",
            battery.instance
        ));
    }
    // The capacity is a note, not a mismatch: autopilots are often left at a default.
    let declared_capacity = log.declared_capacity_mah(battery.instance);
    let file_mah = fv.vehicle.powertrain.battery.params.capacity_as / 3.6;
    if let Some((param, c)) = declared_capacity
        .as_ref()
        .filter(|(_, c)| (c / file_mah - 1.0).abs() > CAPACITY_NOTE_FRACTION)
    {
        eprintln!(
            "note: {}: the log's {param} = {c:.0} mAh, the vehicle's pack {file_mah:.0} mAh",
            log_path.display()
        );
    }
    mismatch.extend(cell_mismatch(
        &format!("battery {}: first voltage", battery.instance),
        first_v,
        cells,
    ));
    let r = replay_flight_log(&log, log_path, battery, &model)
        .map_err(|e| anyhow!("{e}{}", cells_hint(&mismatch)))?;
    mismatch.extend(sortie_validate::log_replay::low_start_reason(
        &model,
        r.run.diagnostics.rest_voltage_v,
        r.run.diagnostics.soc_initial,
    ));
    if let (Some(meas), pred) = (r.mean_current_meas_a, r.mean_current_pred_a) {
        let ratio = meas / pred;
        if !(1.0 / CURRENT_MISMATCH_FACTOR..=CURRENT_MISMATCH_FACTOR).contains(&ratio) {
            mismatch.push(format!(
                "mean measured current {meas:.2} A is {ratio:.2} × the {pred:.2} A the vehicle \
                 draws for the logged flight (outside 1/{f}..{f})",
                f = CURRENT_MISMATCH_FACTOR
            ));
        }
    }
    if let Some(w) = &r.rotor_speeds {
        let ratio = w.mean_meas_rad_s / w.mean_pred_rad_s;
        if !(1.0 / CURRENT_MISMATCH_FACTOR..=CURRENT_MISMATCH_FACTOR).contains(&ratio) {
            mismatch.push(format!(
                "mean logged rotor speed {:.0} rad/s is {ratio:.2} × the {:.0} rad/s the \
                 vehicle's rotors turn for the logged flight (outside 1/{f}..{f}): other \
                 propellers, or ESCs reporting electrical rpm (the motor's pole pairs times \
                 the shaft's: set the pole count in the autopilot)",
                w.mean_meas_rad_s,
                w.mean_pred_rad_s,
                f = CURRENT_MISMATCH_FACTOR
            ));
        }
    }
    if !r.current_measured {
        eprintln!(
            "note: {}: battery {} has no measured current; comparing the voltage only",
            log_path.display(),
            r.battery_instance
        );
    }
    if let Some(t0) = r.run.diagnostics.model_depleted_at_s {
        eprintln!(
            "warning: {}: the model's pack is empty at t = {t0:.1} s (SoC₀ = {:.3} from the rest \
             voltage {:.2} V) but the logged flight goes on; the replay continues with the \
             model's SoC held at 0 (summary.json: model_depleted)",
            log_path.display(),
            r.run.diagnostics.soc_initial,
            r.run.diagnostics.rest_voltage_v
        );
    }
    let drag = sortie_validate::log_replay::kinematic_spans(&log, log_path, battery, &model)
        .ok()
        .and_then(|(spans, alt_m)| DragReading::of(&spans, alt_m, false, &model));
    let title = file_name(log_path);
    write_plots(&dir, &format!("{title} ({})", fv.vehicle.file.name), &r)?;
    let s = Summary {
        head: ValidateHead::new(
            name,
            log_path,
            vehicle_path.display().to_string(),
            &mismatch,
        ),
        compared: if r.current_measured {
            "current_and_voltage"
        } else {
            "voltage_only"
        },
        payload_kg: model.payload_kg,
        first_voltage_v: first_v,
        declared_cells: declared.map(|(_, n)| n),
        declared_capacity_mah: declared_capacity.map(|(_, c)| c),
        log_cut_at_byte: log.cut_at_byte,
        drag_from_attitude: drag,
        replay: &r,
        diagnostics: r.run.diagnostics,
    };
    write_json(dir.join("summary.json"), &s)?;
    let path = dir.commit()?;
    let pct = |x: Option<f64>| x.map_or("not measured".into(), |x| format!("{:+.1} %", 100.0 * x));
    outln!(
        "{title}: battery {}, current RMSE {}, voltage RMSE {:.3} V, charge error {}{}",
        r.battery_instance,
        r.current_rmse_a
            .map_or("not measured".into(), |x| format!("{x:.2} A")),
        r.voltage_rmse_v,
        pct(r.charge_error_rel),
        r.rotor_speeds.as_ref().map_or(String::new(), |w| format!(
            ", mean rotor speed RMSE {:.1} % ({} ESCs)",
            100.0 * w.rmse_rel,
            w.escs
        ))
    );
    if let Some(w) = r.replay_wind_en_mps {
        outln!(
            "  replayed in {}, read off the logged attitude at the vehicle file's drag area",
            wind_text(w)
        );
    }
    if let Some(d) = &s.drag_from_attitude {
        outln!("{}", d.line());
    }
    outln!("results in {}", path.display());
    Ok(verdict(&mismatch))
}

/// The cell-count reason appended to a replay error (a pack of another vehicle often
/// cannot start the model's pack at all).
fn cells_hint(mismatch: &[String]) -> String {
    match mismatch.first() {
        Some(m) => format!(" (the log does not match the vehicle: {m})"),
        None => String::new(),
    }
}

/// `current` (when measured), `voltage` and, with ESC telemetry, `rotor_speed`: predicted
/// and measured against time.
fn write_plots(dir: &OutputDir, subject: &str, r: &LogReplay) -> Result<()> {
    let s = &r.run.series;
    let t: Vec<f64> = s.iter().map(|x| x.t_s).collect();
    let mark = |fig: TimeSeriesFigure| match r.run.diagnostics.model_depleted_at_s {
        Some(t0) => fig.reference_line(RefLine::vertical(t0, "model pack empty (SoC 0)")),
        None => fig,
    };
    let mut current = mark(TimeSeriesFigure::new(
        format!(
            "Battery {} current, predicted and measured — {subject}",
            r.battery_instance
        ),
        "time [s]",
        "battery current [A]",
    ));
    if r.current_measured {
        current = current.series(
            Series::line(
                "measured",
                t.clone(),
                s.iter().map(|x| x.i_meas_a).collect::<Vec<f64>>(),
            )
            .color(PALETTE[0]),
        );
    }
    current
        .series(
            Series::line(
                "predicted",
                t.clone(),
                s.iter().map(|x| x.i_pred_a).collect::<Vec<f64>>(),
            )
            .color(PALETTE[3]),
        )
        .write(dir.path(), "current")?;
    mark(TimeSeriesFigure::new(
        format!(
            "Battery {} voltage, predicted and measured — {subject}",
            r.battery_instance
        ),
        "time [s]",
        "battery voltage [V]",
    ))
    .series(
        Series::line(
            "measured",
            t.clone(),
            s.iter().map(|x| x.v_meas_v).collect::<Vec<f64>>(),
        )
        .color(PALETTE[0]),
    )
    .series(
        Series::line(
            "predicted",
            t,
            s.iter().map(|x| x.v_pred_v).collect::<Vec<f64>>(),
        )
        .color(PALETTE[3]),
    )
    .write(dir.path(), "voltage")?;
    if let Some(w) = &r.rotor_speeds {
        let col = |f: fn(&(f64, f64, f64)) -> f64| w.series.iter().map(f).collect::<Vec<f64>>();
        mark(TimeSeriesFigure::new(
            format!(
                "Mean rotor speed, predicted and logged ({} ESCs) — {subject}",
                w.escs
            ),
            "time [s]",
            "mean rotor speed [rad/s]",
        ))
        .series(
            Series::line("logged (ESC telemetry)", col(|p| p.0), col(|p| p.2)).color(PALETTE[0]),
        )
        .series(Series::line("predicted", col(|p| p.0), col(|p| p.1)).color(PALETTE[3]))
        .write(dir.path(), "rotor_speed")?;
    }
    Ok(())
}

/// Why `what` (a pack voltage `v` \[V\]) does not fit a pack of `cells` series cells
/// (outside `cells` × [`CELL_V_RANGE`]); `None` when it does.
pub(crate) fn cell_mismatch(what: &str, v: f64, cells: u32) -> Option<String> {
    (!sortie_validate::log_replay::cells_fit(v, cells)).then(|| {
        format!(
            "{what} {v:.2} V is outside the vehicle's {cells} cells × [{}, {}] V",
            CELL_V_RANGE.0, CELL_V_RANGE.1
        )
    })
}
