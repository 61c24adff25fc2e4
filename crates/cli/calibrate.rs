//! `sortie calibrate LOG_OR_DIR… --vehicle V --out DIR`: identifies what a datasheet does
//! not give from the user's own flights (`sortie_validate::calibrate`) and writes
//! `DIR/vehicle.toml` — the given vehicle file with each identified value replaced and
//! commented (fit, standard error, flights), its file paths made absolute, and a
//! `[calibration]` table of the k-fold held-out pre-flight errors — and `DIR/summary.json`.
//! Progress goes to stderr, a line per stage (and a bar on a terminal).
//!
//! Logs: PX4 ULog and ArduPilot DataFlash (`.ulg`, `.bin`, `.log`: replayed through
//! `sortie_validate::log_replay`, payload 0 — the mass identified is all-up — and each
//! needs a battery with measured current that fits the vehicle's cells, a route and a
//! starting SoC above `LOW_START_SOC`), Matrice 100 CSV (`.csv`, `.csv.gz`) or NeuroBEM
//! CSV (the pack only: [`crate::calibrate_neurobem`]), recognised from the content, one
//! format at a time; a folder gives its logs. Training flights: all given, or `--train`
//! (`all`, `mod:M:R` = numbers ≡ R mod M, or a list of numbers and ranges `3,6,10-20`,
//! by the file name without its ending). Fewer than [`MIN_CALIBRATION_ERRORS`] held-out
//! pre-flight errors write no `[calibration]` table (said on stderr).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{bail, Context, Result};
use serde::Serialize;
use sortie_logs::m100::M100Log;
use sortie_planner::progress::Progress;
use sortie_planner::vehicle::{CalibrationMethod, FlightVehicle, Vehicle, MIN_CALIBRATION_ERRORS};
use sortie_report::{write_json, OutputDir};

use crate::log_kind::{self, LogKind};
use sortie_energy::ocv::Interpolation;
use sortie_validate::calibrate::{
    calibrate, CalibrateOptions, CalibrationRun, Param, TrainingFlight, TrainingLog,
};
use sortie_validate::m100_replay::set::{flight_name, list_logs, percentile};
use sortie_validate::m100_replay::M100Model;
use sortie_validate::rest::{interpolation_like, RestFit};
use toml_edit::{value, Array, DocumentMut, Item, Table, Value};

/// What `calibrate` was given.
#[derive(Clone, Copy)]
pub struct Args<'a> {
    pub logs: &'a [PathBuf],
    pub vehicle: &'a Path,
    pub out: &'a Path,
    pub train: Option<&'a str>,
    pub mass_unknown: bool,
    pub folds: usize,
    pub rc_branch: bool,
    /// Identify the auxiliary current and the OCV curve from the logs' rest segments.
    pub rest: bool,
}

impl Args<'_> {
    /// The given vehicle file as an editable TOML document (comments and layout kept).
    pub(crate) fn given_document(&self) -> Result<DocumentMut> {
        let src = std::fs::read_to_string(self.vehicle)
            .with_context(|| format!("{}: cannot read", self.vehicle.display()))?;
        src.parse()
            .with_context(|| format!("{}: not TOML", self.vehicle.display()))
    }

    /// `LOGS… --vehicle V[ --train SPEC]`: the command's arguments as given, for the
    /// written file's header.
    pub(crate) fn logs_and_vehicle(&self) -> String {
        let logs: Vec<String> = self.logs.iter().map(|p| p.display().to_string()).collect();
        format!(
            "{} --vehicle {}{}",
            logs.join(" "),
            self.vehicle.display(),
            self.train
                .map_or(String::new(), |t| format!(" --train {t}"))
        )
    }
}

/// Which flight numbers train (`--train`).
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum TrainSpec {
    All,
    Mod { m: u32, r: u32 },
    List(Vec<(u32, u32)>),
}

impl TrainSpec {
    pub(crate) fn parse(s: &str) -> Result<Self> {
        let bad = || {
            anyhow::anyhow!(
                "--train {s:?}: expected `all`, `mod:M:R` (numbers ≡ R mod M) or a list like `3,6,10-20`"
            )
        };
        if s == "all" {
            return Ok(Self::All);
        }
        if let Some(rest) = s.strip_prefix("mod:") {
            let (m, r) = rest.split_once(':').ok_or_else(bad)?;
            let (m, r): (u32, u32) = (m.parse().map_err(|_| bad())?, r.parse().map_err(|_| bad())?);
            if m == 0 || r >= m {
                return Err(bad());
            }
            return Ok(Self::Mod { m, r });
        }
        let mut v = Vec::new();
        for part in s.split(',') {
            let (a, b) = part.split_once('-').unwrap_or((part, part));
            let (a, b): (u32, u32) = (
                a.trim().parse().map_err(|_| bad())?,
                b.trim().parse().map_err(|_| bad())?,
            );
            if a > b {
                return Err(bad());
            }
            v.push((a, b));
        }
        Ok(Self::List(v))
    }

    pub(crate) fn takes(&self, number: Option<u32>) -> bool {
        match (self, number) {
            (Self::All, _) => true,
            (Self::Mod { m, r }, Some(n)) => n % m == *r,
            (Self::List(v), Some(n)) => v.iter().any(|(a, b)| (*a..=*b).contains(&n)),
            (_, None) => false,
        }
    }
}

/// Prints each new stage on stderr and forwards the counts to the bars.
struct StageLines<'a> {
    bars: &'a crate::progress::Bars,
    last: std::sync::Mutex<String>,
}

impl Progress for StageLines<'_> {
    fn update(&self, stage: &str, done: u64, total: u64) {
        if let Ok(mut last) = self.last.lock() {
            if *last != stage {
                eprintln!("calibrate: {stage} ({total} replays of the training set) …");
                *last = stage.to_string();
            }
        }
        self.bars.update(stage, done, total);
    }
}

#[derive(Serialize)]
struct Summary<'a> {
    command: &'static str,
    vehicle: String,
    vehicle_written: String,
    logs: Vec<String>,
    train: String,
    mass_known: bool,
    /// Flights given but not used, and why.
    skipped: Vec<(String, String)>,
    options: CalibrateOptions,
    run: &'a CalibrationRun,
    held_out_preflight_abs_error_median: Option<f64>,
    held_out_replay_abs_error_median: Option<f64>,
}

/// What kind of log a file holds (recognised from its first bytes, as `validate` does).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum LogFormat {
    M100,
    NeuroBem,
    Autopilot,
}

impl LogFormat {
    fn label(self) -> &'static str {
        match self {
            Self::M100 => "Matrice 100",
            Self::NeuroBem => "NeuroBEM",
            Self::Autopilot => "PX4/ArduPilot",
        }
    }
}

/// The format of `path` for calibration, `None` when it is no log.
fn sniff(path: &Path) -> Result<Option<LogFormat>> {
    Ok(log_kind::sniff(path)?.map(|k| match k {
        LogKind::M100 => LogFormat::M100,
        LogKind::NeuroBem => LogFormat::NeuroBem,
        LogKind::Autopilot => LogFormat::Autopilot,
    }))
}

/// A log's flight name: its file name without the log ending (`12.csv.gz` → `12`,
/// `log_3.ulg` → `log_3`); `--train` selects by it when it is a number.
fn log_name(path: &Path) -> String {
    let n = flight_name(path);
    log_kind::AUTOPILOT_ENDINGS
        .iter()
        .find_map(|e| {
            n.strip_suffix(e)
                .or_else(|| n.strip_suffix(&e.to_uppercase()))
        })
        .map_or(n.clone(), str::to_owned)
}

/// The logs of folder `dir`: its CSV logs ([`list_logs`]) and its PX4/ArduPilot logs,
/// sorted by name.
fn folder_logs(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut v = list_logs(dir)?;
    let mut other: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("{}: cannot read the folder", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file() && log_kind::has_autopilot_ending(p))
        .collect();
    other.sort();
    v.extend(other);
    Ok(v)
}

/// The log files named on the command line (folders expanded, sorted by flight number)
/// and their one format. A named file must be a log; a folder's other `.csv` files (a
/// catalogue beside the logs) are left out. Logs of both formats are refused.
fn expand(logs: &[PathBuf]) -> Result<(Vec<PathBuf>, LogFormat)> {
    let mut v: Vec<(PathBuf, LogFormat)> = Vec::new();
    for p in logs {
        if p.is_dir() {
            for f in folder_logs(p)? {
                match sniff(&f)? {
                    Some(k) => v.push((f, k)),
                    None => eprintln!("calibrate: {}: not a log, left out", f.display()),
                }
            }
        } else if p.is_file() {
            let k = sniff(p)?.with_context(|| {
                format!(
                    "{}:1: unrecognised log header: expected a PX4 ULog, an ArduPilot \
                     DataFlash log (.bin or .log), a NeuroBEM log (columns `t`, …, \
                     `mot 1`..`mot 4`) or a Matrice 100 log (columns `time`, \
                     `battery_voltage`, `battery_current`, …)",
                    p.display()
                )
            })?;
            v.push((p.clone(), k));
        } else {
            bail!("{}: no such log or folder", p.display());
        }
    }
    // A log named twice (a file and its folder, say) is one flight: trained on once, and
    // never both trained on and held out.
    let mut seen = std::collections::BTreeSet::new();
    v.retain(|(p, _)| {
        let key = std::fs::canonicalize(p).unwrap_or_else(|_| p.clone());
        let first_time = seen.insert(key);
        if !first_time {
            eprintln!("calibrate: {}: given again, read once", p.display());
        }
        first_time
    });
    let Some(&(_, first)) = v.first() else {
        bail!("no logs (.csv, .csv.gz, .ulg, .bin, .log) in the given paths");
    };
    if v.iter().any(|(_, k)| *k != first) {
        let of = |k: LogFormat| {
            let files: Vec<String> = v
                .iter()
                .filter(|(_, x)| *x == k)
                .map(|(p, _)| p.display().to_string())
                .collect();
            (!files.is_empty()).then(|| format!("{} logs ({})", k.label(), files.join(", ")))
        };
        let found: Vec<String> = [LogFormat::M100, LogFormat::NeuroBem, LogFormat::Autopilot]
            .into_iter()
            .filter_map(of)
            .collect();
        bail!(
            "mixed log formats: {}; calibrate from logs of one format (one vehicle) at a time",
            found.join(" and ")
        );
    }
    Ok((v.into_iter().map(|(p, _)| p).collect(), first))
}

pub fn run_cmd(a: Args) -> Result<ExitCode> {
    let (paths, format) = expand(a.logs)?;
    if format == LogFormat::NeuroBem {
        return crate::calibrate_neurobem::run_cmd(a, &paths);
    }
    let outdir =
        OutputDir::create(a.out).with_context(|| format!("cannot create {}", a.out.display()))?;
    let spec = TrainSpec::parse(a.train.unwrap_or("all"))?;
    let fv = FlightVehicle::load(a.vehicle)?;
    let mut template = M100Model::from_flight_vehicle(&fv)?;
    if format == LogFormat::Autopilot {
        // A user's logs carry no payload record: the mass identified is the all-up mass as
        // flown (and the no-load current is fitted at the file's mass plus nothing).
        template.payload_kg = 0.0;
    }
    let mut flights = Vec::new();
    let mut skipped = Vec::new();
    let cells = fv.vehicle.powertrain.battery.params.cells_series;
    for p in &paths {
        let name = log_name(p);
        if !spec.takes(name.parse().ok()) {
            continue;
        }
        if format == LogFormat::Autopilot {
            match autopilot_flight(p, name.clone(), cells, &template)? {
                Ok(f) => flights.push(f),
                Err(why) => skipped.push((name, why)),
            }
            continue;
        }
        let log = M100Log::read(p)?;
        // Only flights with a route train: the error estimate needs the pre-flight.
        match sortie_validate::m100_replay::preflight::extract_route(&log, &template) {
            Ok(r) if !r.corners_m.is_empty() => flights.push(TrainingFlight {
                name,
                log: TrainingLog::M100(Box::new(log)),
            }),
            Ok(_) => skipped.push((
                name,
                "no corner at cruise altitude (not a cruise flight)".into(),
            )),
            Err(e) => skipped.push((name, e.to_string())),
        }
    }
    for (n, why) in &skipped {
        eprintln!("calibrate: flight {n} skipped: {why}");
    }
    if flights.is_empty() {
        if skipped.is_empty() {
            bail!(
                "--train {}: selects none of the {} logs given",
                a.train.unwrap_or("all"),
                paths.len()
            );
        }
        bail!(
            "none of the {} logs given can train (each is named above with the reason)",
            skipped.len()
        );
    }
    let opts = CalibrateOptions {
        mass_known: !a.mass_unknown,
        rc_branch: a.rc_branch,
        rest: a.rest,
        folds: a.folds,
        ..CalibrateOptions::default()
    };
    eprintln!(
        "calibrate: {} training flights, identifying {} with {}-fold error estimate",
        flights.len(),
        opts.params()
            .iter()
            .map(|p| p.key())
            .collect::<Vec<_>>()
            .join(", "),
        opts.folds
    );
    let bars = crate::progress::Bars::stderr();
    let progress = StageLines {
        bars: &bars,
        last: std::sync::Mutex::new(String::new()),
    };
    let run = calibrate(&fv, &template, &flights, &opts, &progress)?;
    bars.finish();
    if run.fit.drag.is_none() {
        eprintln!(
            "calibrate: drag area kept at the given file's {} m²: fewer than two training \
             flights fly forward higher than {} m above their start (the attitude in forward \
             flight identifies it)",
            run.fit.fitted.cd_area_m2,
            sortie_validate::drag_tilt::MIN_HEIGHT_M
        );
    }
    let winds: Vec<String> = run
        .fit
        .wind_per_flight
        .iter()
        .filter_map(|(name, w)| {
            Some(format!(
                "{name} {}",
                crate::validate::validate_log::wind_text((*w)?)
            ))
        })
        .collect();
    if !winds.is_empty() {
        eprintln!(
            "calibrate: each flight's steady wind, read off its attitude with the drag area (its \
             replays fly in it): {}",
            winds.join("; ")
        );
    }
    let text = vehicle_toml(&fv, &run, a, &paths)?;
    std::fs::write(outdir.join("vehicle.toml"), &text)?;
    // The file must load as it is.
    let written = outdir.join("vehicle.toml");
    FlightVehicle::from_vehicle(Vehicle::load(&written)?).with_context(|| {
        format!(
            "{}: the written vehicle file does not load",
            written.display()
        )
    })?;
    let abs = |v: Vec<f64>| v.iter().map(|x| x.abs()).collect::<Vec<f64>>();
    let summary = Summary {
        command: "calibrate",
        vehicle: a.vehicle.display().to_string(),
        vehicle_written: "vehicle.toml".into(),
        logs: a.logs.iter().map(|p| p.display().to_string()).collect(),
        train: a.train.unwrap_or("all").into(),
        mass_known: opts.mass_known,
        skipped,
        options: opts,
        run: &run,
        held_out_preflight_abs_error_median: percentile(&abs(run.preflight_errors()), 0.5),
        held_out_replay_abs_error_median: percentile(&abs(run.replay_errors()), 0.5),
    };
    write_json(outdir.join("summary.json"), &summary)?;
    let path = outdir.commit()?;
    for u in &run.fit.uncertainty {
        outln!(
            "  {:<26} {:.6} ± {}{}",
            u.key,
            u.value,
            u.std_error.map_or("–".into(), |s| format!("{s:.6}")),
            if u.at_bound {
                " (at its search bound)"
            } else {
                ""
            }
        );
    }
    if let Some(r) = &run.rest {
        if let Ok(aux) = &r.aux {
            outln!(
                "  {:<26} {:.6} ± {:.6} (median current of {} rest segments)",
                "rest current [A]",
                aux.current_a,
                aux.se_a,
                aux.segments
            );
        }
        match &r.ocv {
            Ok(o) => outln!(
                "  {:<26} from {} rest pairs, {:.3}–{:.3} V per cell",
                "battery.ocv",
                o.pairs,
                o.node_v_cell[0],
                o.node_v_cell[o.node_v_cell.len() - 1]
            ),
            Err(_) => outln!("  {:<26} the given file's (stderr says why)", "battery.ocv"),
        }
    }
    let pct = |v: Option<f64>| v.map_or("–".into(), |x| format!("{:.1} %", 100.0 * x));
    outln!(
        "{} flights, {}: held-out median |ΔQ| pre-flight {}, replay {}",
        flights.len(),
        run.method,
        pct(summary.held_out_preflight_abs_error_median),
        pct(summary.held_out_replay_abs_error_median)
    );
    outln!("results in {}", path.display());
    Ok(ExitCode::SUCCESS)
}

/// The training flight of the PX4/ArduPilot log `path`, or why it cannot train: its
/// battery (the instance whose first voltage fits `cells` and whose current is measured)
/// and a route the pre-flight prediction can fly (the error estimate needs it). An
/// unreadable log is an error (exit 2).
fn autopilot_flight(
    path: &Path,
    name: String,
    cells: u32,
    template: &M100Model,
) -> Result<std::result::Result<TrainingFlight, String>> {
    use sortie_validate::log_replay::{battery_fits, choose_battery, low_start_reason, route_rows};
    let log = crate::log_kind::read_flight_log(path)?;
    let Some(b) = choose_battery(&log, cells)
        .filter(|b| b.current_measured() && battery_fits(&log, b, cells))
    else {
        let seen: Vec<String> = log
            .batteries
            .iter()
            .map(|b| {
                format!(
                    "battery {} starts at {:.2} V, current {}{}",
                    b.instance,
                    b.voltage_v.first().copied().unwrap_or(f64::NAN),
                    if b.current_measured() {
                        "measured"
                    } else {
                        "not measured"
                    },
                    log.declared_cells(b.instance)
                        .map_or(String::new(), |(k, n)| format!(", {k} = {n}"))
                )
            })
            .collect();
        return Ok(Err(format!(
            "no battery with measured current whose cell count and voltage fit the vehicle's \
             {cells} cells ({})",
            if seen.is_empty() {
                "no battery topic".into()
            } else {
                seen.join("; ")
            }
        )));
    };
    let rows = match route_rows(&log, path, b, template) {
        Ok(r) => r,
        Err(e) => return Ok(Err(e.to_string())),
    };
    match sortie_validate::m100_replay::preflight::extract_route_rows(&rows.rows(), template) {
        Err(e) => return Ok(Err(e.to_string())),
        Ok(route) => {
            if let Some(why) = low_start_reason(template, route.rest_voltage_v, route.soc_initial) {
                return Ok(Err(why));
            }
        }
    }
    let battery = b.instance;
    Ok(Ok(TrainingFlight {
        name,
        log: TrainingLog::Flight {
            log: Box::new(log),
            source: path.to_path_buf(),
            battery,
        },
    }))
}

/// The calibrated vehicle file: `fv`'s file with the identified values replaced and
/// commented, its paths absolute, and the `[calibration]` table.
fn vehicle_toml(
    fv: &FlightVehicle,
    run: &CalibrationRun,
    a: Args,
    paths: &[PathBuf],
) -> Result<String> {
    let mut doc = a.given_document()?;
    let fit = &run.fit;
    let flights = fit.flights.len();
    let name = format!("{}-calibrated", fv.vehicle.file.name);
    doc["name"] = value(name);
    for u in &fit.uncertainty {
        let before = fit.initial.get(u.param);
        let se = u
            .std_error
            .map_or("not determined".into(), |s| format!("± {}", sig(s)));
        let how = match (u.param, &fit.drag) {
            (Param::R0CellOhm | Param::RsOhm | Param::CsF, _) => {
                format!("(1σ, linearised), voltage RMSE fit on {flights} flights")
            }
            (Param::CdAreaM2, Some(d)) => format!(
                "(1σ, jackknife over flights), from the attitude in flight: {} m²/kg × {} kg \
                 (mass_kg + the logs' payload), {} airborne rows of {} flights",
                sig(d.k_m2_per_kg),
                sig(u.value / d.k_m2_per_kg),
                d.rows,
                d.flights
            ),
            _ => format!("(1σ, linearised), replay charge fit on {flights} flights"),
        };
        let note = format!(
            " # CALIBRATED: {} {se} {how}{}; given {}",
            sig(u.value),
            if u.at_bound {
                ", AT ITS SEARCH BOUND"
            } else {
                ""
            },
            sig(before)
        );
        let mut v = Value::from(round_sig(u.value));
        v.decor_mut().set_suffix(note);
        let item = Item::Value(v);
        match u.param {
            Param::MassKg => doc["mass_kg"] = item,
            Param::MotorI0A => doc["motor"]["i0_a"] = item,
            Param::CdAreaM2 => doc["airframe"]["drag"]["cd_area_m2"] = item,
            Param::R0CellOhm => doc["battery"]["r0_ohm"] = item,
            Param::RsOhm => doc["battery"]["rs_ohm"] = item,
            Param::CsF => doc["battery"]["cs_f"] = item,
        }
    }
    if let Some(rest) = &run.rest {
        write_rests(&mut doc, fv, rest);
    }
    absolute_paths(&mut doc, fv, a.vehicle)?;
    doc.remove("calibration");
    let errors = run.preflight_errors();
    if errors.len() < MIN_CALIBRATION_ERRORS {
        // Too few held-out errors for an interval: the file says nothing about one, and
        // `check` reports its interval as unknown.
        eprintln!(
            "calibrate: {} held-out pre-flight errors, {MIN_CALIBRATION_ERRORS} needed for a \
             prediction interval: no [calibration] table written (check will say its interval \
             is unknown); calibrate on more flights for one",
            errors.len()
        );
    } else {
        doc.insert(
            "calibration",
            Item::Table(calibration_table(run, a, paths, &errors)),
        );
    }
    let header = format!(
        "# CALIBRATED by `sortie calibrate` from {} ({flights} training flights, train = {}, mass {}):\n\
         #   sortie calibrate {}{} --folds {}{}{}\n\
         # Values marked CALIBRATED below were identified; every other value and comment is\n\
         # the given file's. Fold fits and per-flight errors: summary.json beside this file.\n",
        a.vehicle.display(),
        a.train.unwrap_or("all"),
        if a.mass_unknown { "identified" } else { "known (kept)" },
        a.logs_and_vehicle(),
        if a.mass_unknown { " --mass-unknown" } else { "" },
        a.folds,
        if a.rc_branch { " --rc-branch" } else { "" },
        if a.rest { "" } else { " --no-rest" },
    );
    Ok(format!("{header}{doc}"))
}

/// The `[calibration]` table of `run`'s held-out pre-flight `errors` (at least
/// [`MIN_CALIBRATION_ERRORS`]) and replay errors.
fn calibration_table(run: &CalibrationRun, a: Args, paths: &[PathBuf], errors: &[f64]) -> Table {
    let flights = run.fit.flights.len();
    let mut t = Table::new();
    t["method"] = value(run.method.to_string());
    t["flights"] = value(flights as i64);
    t["source"] = value(format!(
        "sortie calibrate: {} {}-fold held-out errors of {} training flights ({}) from {}",
        errors.len(),
        match run.method {
            CalibrationMethod::KFold { k } => k,
            CalibrationMethod::LeaveOneFlightOut => flights,
        },
        flights,
        a.train.unwrap_or("all"),
        paths
            .iter()
            .filter_map(|p| p.parent())
            .map(|p| p.display().to_string())
            .collect::<std::collections::BTreeSet<_>>()
            .into_iter()
            .collect::<Vec<_>>()
            .join(", ")
    ));
    t["preflight_charge_error_rel"] = Item::Value(Value::Array(wrapped(errors)));
    let replay = run.replay_errors();
    if replay.len() >= MIN_CALIBRATION_ERRORS {
        t["replay_charge_error_rel"] = Item::Value(Value::Array(wrapped(&replay)));
    }
    t.decor_mut().set_prefix(
        "\n# Held-out relative errors of consumed charge, (measured − predicted) / predicted,\n\
         # one per training flight, each from a fit that did not see it (written by\n\
         # `sortie calibrate`; `check` reads its prediction interval from them).\n",
    );
    t
}

/// `doc`'s file paths made absolute: relative to the given file they would not resolve
/// from DIR.
pub(crate) fn absolute_paths(
    doc: &mut DocumentMut,
    fv: &FlightVehicle,
    given: &Path,
) -> Result<()> {
    let absolute = |p: &Path| -> Result<String> {
        Ok(std::fs::canonicalize(p)
            .with_context(|| format!("{}: cannot resolve", p.display()))?
            .display()
            .to_string())
    };
    if let Some(t) = &fv.calibration.apc_table {
        doc["propeller"]["apc_table"] = value(absolute(t)?);
    }
    if let Some(r) = &fv.vehicle.file.validation.speed_residual {
        let full = sortie_planner::vehicle::relative_to(given, r);
        doc["validation"]["speed_residual"] = value(absolute(&full)?);
    }
    Ok(())
}

/// The auxiliary current and the OCV curve of `rest` written into `doc` where they were
/// identified, each commented with its fit; the reason on stderr where not.
fn write_rests(doc: &mut DocumentMut, fv: &FlightVehicle, rest: &RestFit) {
    let loads = &fv.vehicle.file.loads;
    match &rest.aux {
        Ok(aux) => {
            let mut v = Value::from(aux.i_fcs_a(loads.i_payload_a));
            v.decor_mut().set_suffix(format!(
                " # CALIBRATED: median rest current {} ± {} A (motors off, below {} A) of {} rest \
                 segments on {} flights, less i_payload_a; given {}",
                sig(aux.current_a),
                sig(aux.se_a),
                sortie_validate::rest::REST_CURRENT_A,
                aux.segments,
                rest.flights.len(),
                sig(loads.i_fcs_a)
            ));
            doc["loads"]["i_fcs_a"] = Item::Value(v);
        }
        Err(why) => eprintln!("calibrate: auxiliary current kept: {why}"),
    }
    match &rest.ocv {
        Ok(o) => {
            let mut t = Table::new();
            let nodes: Vec<String> = o
                .node_v_cell
                .iter()
                .zip(o.node_soc.iter().zip(&o.node_soc_se))
                .zip(&o.given_soc)
                .map(|((u, (s, se)), g)| format!("{u:.3} V: {s:.3} ± {se:.3} (given {g:.3})"))
                .collect();
            t.decor_mut().set_prefix(format!(
                "\n# CALIBRATED from {} rest pairs (before take-off, after landing; the after-rest \
                 voltage corrected by the\n# RC branches' relaxation): SoC at rest voltage per cell, \
                 anchored at the top node —\n#   {}\n# Residual RMS {:.4} SoC. Below {:.3} V and above \
                 {:.3} V per cell, the given curve's shape.\n",
                o.pairs,
                nodes.join(",\n#   "),
                o.residual_rms_soc,
                o.node_v_cell[0],
                o.node_v_cell[o.node_v_cell.len() - 1],
            ));
            let interpolation = interpolation_like(&fv.vehicle.file.battery.ocv);
            t["kind"] = value("table");
            t["level"] = value("cell");
            t["interpolation"] = value(match interpolation {
                Interpolation::Pchip => "pchip",
                Interpolation::Linear => "linear",
            });
            t["soc"] = Item::Value(Value::Array(wrapped(&o.table_soc)));
            t["v"] = Item::Value(Value::Array(wrapped(&o.table_v_cell)));
            doc["battery"]["ocv"] = Item::Table(t);
        }
        Err(why) => eprintln!("calibrate: OCV curve kept: {why}"),
    }
}

/// `x` to four significant digits, as text.
pub(crate) fn sig(x: f64) -> String {
    format!("{}", round_sig(x))
}

/// `x` rounded to four significant digits.
pub(crate) fn round_sig(x: f64) -> f64 {
    if x == 0.0 || !x.is_finite() {
        return x;
    }
    let e = 3 - x.abs().log10().floor() as i32;
    let f = 10f64.powi(e);
    (x * f).round() / f
}

/// An array of `v` rounded to five decimals, eight values a line.
fn wrapped(v: &[f64]) -> Array {
    let mut a = Array::new();
    for (i, x) in v.iter().enumerate() {
        let mut val = Value::from((x * 1e5).round() / 1e5);
        val.decor_mut()
            .set_prefix(if i % 8 == 0 { "\n  " } else { " " });
        a.push_formatted(val);
    }
    a.set_trailing("\n");
    a.set_trailing_comma(true);
    a
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identified_rests_are_written_into_a_file_that_loads() {
        use sortie_energy::ocv::OcvConfig;
        use sortie_validate::rest::{AuxFit, OcvFit};
        let given = Path::new(env!("CARGO_MANIFEST_DIR")).join("missions/vehicles/quad-4s2p.toml");
        let fv = FlightVehicle::from_vehicle(Vehicle::load(&given).unwrap()).unwrap();
        let a = Args {
            logs: &[],
            vehicle: &given,
            out: Path::new("unused"),
            train: None,
            mass_unknown: false,
            folds: 5,
            rc_branch: false,
            rest: true,
        };
        let mut doc = a.given_document().unwrap();
        let ocv = OcvFit {
            pairs: 9,
            node_v_cell: vec![3.7, 3.95, 4.2],
            node_soc: vec![0.2, 0.55, 1.0],
            node_soc_se: vec![0.01, 0.005, 0.0],
            given_soc: vec![0.25, 0.6, 1.0],
            residual_rms_soc: 0.004,
            table_soc: vec![0.0, 0.1, 0.2, 0.55, 1.0],
            table_v_cell: vec![3.3, 3.6, 3.7, 3.95, 4.2],
        };
        let rest = RestFit {
            flights: vec![],
            aux: Ok(AuxFit {
                segments: 12,
                current_a: 0.35,
                se_a: 0.02,
            }),
            ocv: Ok(ocv.clone()),
        };
        write_rests(&mut doc, &fv, &rest);
        absolute_paths(&mut doc, &fv, &given).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("vehicle.toml");
        std::fs::write(&path, doc.to_string()).unwrap();
        let v = Vehicle::load(&path).unwrap();
        let want_fcs = 0.35 - fv.vehicle.file.loads.i_payload_a;
        assert!((v.file.loads.i_fcs_a - want_fcs).abs() < 1e-9);
        let OcvConfig::Table {
            soc,
            v: volts,
            level,
            ..
        } = &v.file.battery.ocv
        else {
            panic!("a table: {:?}", v.file.battery.ocv);
        };
        assert_eq!((soc, volts), (&ocv.table_soc, &ocv.table_v_cell));
        assert_eq!(*level, sortie_energy::ocv::Level::Cell);
        // 4 cells in series: the pack curve is four times the cell table.
        assert!((v.powertrain.battery.ocv.eval(0.55) - 4.0 * 3.95).abs() < 1e-9);
        assert!(doc.to_string().contains("# CALIBRATED from 9 rest pairs"));
    }

    #[test]
    fn train_specs_parse_and_select() {
        let m = TrainSpec::parse("mod:3:0").unwrap();
        assert!(m.takes(Some(3)) && !m.takes(Some(4)) && !m.takes(None));
        let l = TrainSpec::parse("3,6,10-12").unwrap();
        assert!(l.takes(Some(11)) && l.takes(Some(6)) && !l.takes(Some(7)));
        assert!(TrainSpec::parse("all").unwrap().takes(None));
        for bad in ["mod:3:3", "mod:0:0", "5-2", "x", "mod:3"] {
            assert!(TrainSpec::parse(bad).is_err(), "{bad}");
        }
        assert_eq!(round_sig(0.0102449), 0.01024);
        assert_eq!(round_sig(3.96549), 3.965);
    }
}
