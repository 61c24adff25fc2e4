//! `sortie replay`: the paper's Table II and Figure 3 from a NeuroBEM log and an APC
//! propeller table (docs/model.md#reproducing-table-ii).

use std::path::Path;
use std::process::ExitCode;

use anyhow::{Context, Result};
use serde::Serialize;
use sortie_energy::{run, BatteryModel, Observer, RunOptions, RunSummary, StepRecord};
use sortie_logs::apc::PropTable;
use sortie_logs::neurobem::NeuroBemLog;
use sortie_planner::vehicle::{parse_toml, Vehicle};
use sortie_report::{
    write_json, Legend, OutputDir, RefLine, Series, TimeSeriesFigure, XyFigure, PALETTE,
};
use sortie_validate::replay::inputs_from_log;

use crate::simulate::file_name;

/// The shipped Table I vehicle, used when `--vehicle` is not given.
const PAPER_QUAD: &str = include_str!("../../missions/vehicles/paper-quad.toml");

/// Figures of one lap of the log.
#[derive(Debug, Clone, Serialize)]
pub struct Lap {
    /// 1-based lap number.
    lap: usize,
    /// Whether the lap was flown to its end.
    complete: bool,
    t_start_s: f64,
    t_end_s: f64,
    soc_start: f64,
    soc_end: f64,
    i_eps_mean_a: f64,
    i_eps_max_a: f64,
    charge_ah: f64,
    v_b_min_v: f64,
}

/// Keeps what the figures need (t, total EPS current, SoC, V_B) and per-lap figures.
#[derive(Default)]
struct Recorder {
    t_s: Vec<f64>,
    i_eps: Vec<f64>,
    soc: Vec<f64>,
    v_b: Vec<f64>,
    laps: Vec<Lap>,
    lap_steps: u64,
    lap_sum_i_eps: f64,
    lap_sum_i_b: f64,
    dt: f64,
}

impl Recorder {
    fn with_capacity(n: usize, dt: f64) -> Self {
        Self {
            t_s: Vec::with_capacity(n),
            i_eps: Vec::with_capacity(n),
            soc: Vec::with_capacity(n),
            v_b: Vec::with_capacity(n),
            dt,
            ..Self::default()
        }
    }

    fn close_lap(&mut self, complete: bool, t_end: f64, soc_end: f64) {
        if self.lap_steps == 0 {
            return;
        }
        if let Some(l) = self.laps.last_mut() {
            l.complete = complete;
            l.t_end_s = t_end;
            l.soc_end = soc_end;
            l.i_eps_mean_a = self.lap_sum_i_eps / self.lap_steps as f64;
            l.charge_ah = self.lap_sum_i_b * self.dt / 3600.0;
        }
        self.lap_steps = 0;
        self.lap_sum_i_eps = 0.0;
        self.lap_sum_i_b = 0.0;
    }
}

impl Observer for Recorder {
    const WANTS_BRANCHES: bool = false;
    fn step(&mut self, r: &StepRecord<'_>) {
        if r.input_row == 0 {
            self.close_lap(true, r.t_s, r.state.soc);
            self.laps.push(Lap {
                lap: self.laps.len() + 1,
                complete: false,
                t_start_s: r.t_s,
                t_end_s: r.t_s,
                soc_start: r.state.soc,
                soc_end: r.state.soc,
                i_eps_mean_a: 0.0,
                i_eps_max_a: 0.0,
                charge_ah: 0.0,
                v_b_min_v: r.state.v_b,
            });
        }
        if let Some(l) = self.laps.last_mut() {
            l.i_eps_max_a = l.i_eps_max_a.max(r.loads.i_eps);
            l.v_b_min_v = l.v_b_min_v.min(r.state.v_b);
        }
        self.lap_steps += 1;
        self.lap_sum_i_eps += r.loads.i_eps;
        self.lap_sum_i_b += r.loads.i_b;
        self.t_s.push(r.t_s);
        self.i_eps.push(r.loads.i_eps);
        self.soc.push(r.state.soc);
        self.v_b.push(r.state.v_b);
    }
}

#[derive(Serialize)]
struct ModelResult {
    #[serde(flatten)]
    summary: RunSummary,
    laps: Vec<Lap>,
}

#[derive(Serialize)]
struct Summary {
    command: &'static str,
    log_file: String,
    prop_file: String,
    vehicle: String,
    mass_kg: f64,
    log_rows: usize,
    log_duration_s: f64,
    k_t_n_per_rad2_s2: f64,
    mean_thrust_n: f64,
    rpm_min: f64,
    rpm_max: f64,
    constant: ModelResult,
    thevenin: ModelResult,
}

pub struct Args<'a> {
    pub log: &'a Path,
    pub prop: &'a Path,
    pub vehicle: Option<&'a Path>,
    pub mass_kg: Option<f64>,
    pub out: &'a Path,
}

pub fn run_cmd(a: Args<'_>) -> Result<ExitCode> {
    // First: refuse an --out sortie did not write before reading the (large) inputs.
    let dir =
        OutputDir::create(a.out).with_context(|| format!("cannot create {}", a.out.display()))?;
    let vehicle = match a.vehicle {
        Some(p) => Vehicle::load(p)?,
        None => {
            let p = Path::new("<built-in paper-quad.toml>");
            Vehicle::from_file(parse_toml(PAPER_QUAD, p)?, p)?
        }
    };
    let mass = match a.mass_kg {
        Some(m) if m.is_finite() && m > 0.0 => m,
        Some(m) => anyhow::bail!("--mass-kg: must be a positive mass in kg, got {m}"),
        None => vehicle.file.mass_kg,
    };
    if vehicle.powertrain.rotors != 4 {
        anyhow::bail!(
            "{}: field `rotors`: a NeuroBEM log has 4 rotors, the vehicle has {}",
            vehicle.path.display(),
            vehicle.powertrain.rotors
        );
    }
    let log = NeuroBemLog::read(a.log)?;
    let prop = PropTable::read(a.prop)?;
    let curve = prop.static_curve();
    let li = inputs_from_log(&log, &curve, mass)?;
    let pt = &vehicle.powertrain;
    let opts = |model| RunOptions {
        repeat: true,
        ..RunOptions::for_vehicle(pt, model)
    };
    // Room for one lap; the vectors grow (amortized) over the laps that follow.
    let cap = li.inputs.len();
    let go = |model: BatteryModel| -> Result<(RunSummary, Recorder)> {
        let mut rec = Recorder::with_capacity(cap, log.dt);
        let s = run(pt, &li.inputs, &opts(model), &mut rec)
            .with_context(|| format!("{}", a.log.display()))?;
        rec.close_lap(false, s.flight_time_s, s.soc_end);
        if let Some(l) = rec.laps.last_mut() {
            // A run that stops exactly at a lap's end has flown that lap whole.
            l.complete = s.steps % li.inputs.len() as u64 == 0;
        }
        Ok((s, rec))
    };
    let (c, t) = rayon::join(|| go(BatteryModel::Constant), || go(BatteryModel::Thevenin));
    let ((sc, rc), (st, rt)) = (c?, t?);

    let title = file_name(a.log);
    let subject = format!("{title} ({})", vehicle.file.name);
    figures(dir.path(), &subject, (&rc, &rt), pt, &curve, li.rpm_range)?;
    let summary = Summary {
        command: "replay",
        log_file: a.log.display().to_string(),
        prop_file: a.prop.display().to_string(),
        vehicle: vehicle.file.name.clone(),
        mass_kg: mass,
        log_rows: log.len(),
        log_duration_s: log.len() as f64 * log.dt,
        k_t_n_per_rad2_s2: li.k_t_n_per_rad2_s2,
        mean_thrust_n: li.mean_thrust_n,
        rpm_min: li.rpm_range.0,
        rpm_max: li.rpm_range.1,
        constant: ModelResult {
            summary: sc,
            laps: rc.laps,
        },
        thevenin: ModelResult {
            summary: st,
            laps: rt.laps,
        },
    };
    write_json(dir.join("summary.json"), &summary)?;
    let path = dir.commit()?;
    print_table(&title, &sc, &st);
    outln!("results in {}", path.display());
    Ok(ExitCode::SUCCESS)
}

/// Table II's rows for one trajectory: constant, Thévenin, and constant/Thévenin in %.
fn print_table(title: &str, c: &RunSummary, t: &RunSummary) {
    outln!("{title}");
    outln!(
        "{:<18} {:>10} {:>10} {:>9}",
        "metric",
        "constant",
        "thevenin",
        "ratio %"
    );
    let row = |name: &str, a: f64, b: f64, prec: usize| {
        outln!(
            "{name:<18} {a:>10.prec$} {b:>10.prec$} {:>9.1}",
            100.0 * a / b
        );
    };
    row("max current, A", c.i_eps_max_a, t.i_eps_max_a, 2);
    row("mean current, A", c.i_eps_mean_a, t.i_eps_mean_a, 2);
    row("flight time, s", c.flight_time_s, t.flight_time_s, 1);
    outln!(
        "{:<18} {:>10} {:>10}",
        "ended by",
        c.end_reason.name(),
        t.end_reason.name()
    );
}

fn figures(
    dir: &Path,
    title: &str,
    (c, t): (&Recorder, &Recorder),
    pt: &sortie_energy::Powertrain,
    curve: &sortie_logs::apc::StaticCurve,
    rpm_range: (f64, f64),
) -> Result<()> {
    // Headroom above the current peaks: the legend sits there, over no curve (the SoC
    // is low by then at the right).
    let i_max = c
        .i_eps
        .iter()
        .chain(&t.i_eps)
        .copied()
        .filter(|v| v.is_finite())
        .fold(0.0_f64, f64::max);
    TimeSeriesFigure::new(
        format!("EPS current and state of charge — {title}"),
        "time [s]",
        "total EPS current [A]",
    )
    .y_range(0.0, (1.45 * i_max).max(1.0))
    .legend(Legend::UpperRight)
    .series(
        Series::line("current, constant battery", c.t_s.clone(), c.i_eps.clone()).color(PALETTE[0]),
    )
    .series(
        Series::line("current, Thévenin battery", t.t_s.clone(), t.i_eps.clone()).color(PALETTE[3]),
    )
    .right_axis("state of charge [-]")
    .right_series(
        Series::line("SoC, Thévenin battery", t.t_s.clone(), t.soc.clone()).color(PALETTE[2]),
    )
    .right_series(
        Series::line("SoC, constant battery", c.t_s.clone(), c.soc.clone())
            .color(PALETTE[1])
            .dashed(),
    )
    .right_range(0.0, 1.0)
    .write(dir, "eps_current_soc")?;

    TimeSeriesFigure::new(
        format!("Battery terminal voltage — {title}"),
        "time [s]",
        "terminal voltage V_B [V]",
    )
    .series(Series::line("Thévenin battery", t.t_s.clone(), t.v_b.clone()).color(PALETTE[3]))
    .series(
        Series::line("constant battery", c.t_s.clone(), c.v_b.clone())
            .color(PALETTE[0])
            .dashed(),
    )
    .write(dir, "voltage")?;

    // Figure 2's model curve: I_MAC = K_F·Q(ω) + I_0 along the propeller's static curve.
    let pts = curve.points();
    let rpm: Vec<f64> = pts.iter().map(|p| p.rpm).collect();
    let i_mac: Vec<f64> = pts
        .iter()
        .map(|p| pt.motor.current_a(p.torque_nm))
        .collect();
    XyFigure::new(
        "Motor current versus rotor speed (motor–ESC model on the APC static curve)",
        "rotor speed [rpm]",
        "motor AC current I_MAC [A]",
    )
    .series(Series::line(
        "model: I_MAC = K_F·Q_static(ω)",
        rpm.clone(),
        i_mac.clone(),
    ))
    .series(Series::markers("APC static points", rpm, i_mac))
    .reference_line(RefLine::vertical(
        rpm_range.0,
        format!(
            "log's rotor speeds {:.0}–{:.0} rpm",
            rpm_range.0, rpm_range.1
        ),
    ))
    .reference_line(RefLine::vertical(rpm_range.1, ""))
    .write(dir, "motor_current")?;
    Ok(())
}
