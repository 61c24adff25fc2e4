//! `sortie check`: can the vehicle fly this mission on this battery, with what margin?

use std::path::Path;
use std::process::ExitCode;

use anyhow::{Context, Result};
use serde::Serialize;
use sortie_energy::RunSummary;
use sortie_groundstation::Geodetic;
use sortie_planner::check::{
    evaluate_observed, CheckOptions, CheckResult, EffectiveLimits, Endurance, HoverPoint, Margin,
    Violation,
};
use sortie_planner::ground_plan::PlanMission;
use sortie_planner::mission::Mission;
use sortie_planner::safe_return::{analyse, ReturnOptions};
use sortie_planner::vehicle::{FlightVehicle, RotorCalibration};
use sortie_report::{write_json, OutputDir, PathFigure, Table};

use crate::interval_report::{self, IntervalOut};
use crate::mission_input::{self, PlanFlags};
use crate::progress::Bars;
use crate::return_report::{self, ReturnSummary};
use crate::{map_outputs, plots, simulate};

#[derive(Serialize)]
struct Summary<'a> {
    command: &'static str,
    mission: String,
    mission_file: String,
    vehicle: &'a str,
    vehicle_file: String,
    feasible: bool,
    endurance_mode: bool,
    flight_time_s: f64,
    mission_time_s: f64,
    path_length_m: f64,
    charge_ah: f64,
    energy_wh: f64,
    v_b_min_v: f64,
    soc_end: f64,
    i_b_max_a: f64,
    i_b_mean_a: f64,
    mass_kg: f64,
    air_density_kg_m3: f64,
    violations: Vec<Violation>,
    margins: Vec<Margin>,
    limits: EffectiveLimits,
    hover: HoverPoint,
    rotor_calibration: &'a RotorCalibration,
    endurance: Option<Endurance>,
    run: RunSummary,
    home: Option<HomeOut>,
    path_geojson: Option<&'static str>,
    point_of_no_return: Option<ReturnSummary>,
    plan: Option<PlanSummary<'a>>,
    /// The charge, end SoC and lowest voltage with the vehicle's calibrated uncertainty,
    /// or why it is unknown.
    prediction_interval: &'a IntervalOut,
}

/// Command-line arguments of `sortie check`.
pub struct Args<'a> {
    pub mission: &'a Path,
    pub flags: &'a PlanFlags,
    pub endurance: bool,
    pub out: &'a Path,
    pub profile: Option<&'a Path>,
    pub every: usize,
    pub confidence: Option<f64>,
}

pub fn run_cmd(a: Args<'_>) -> Result<ExitCode> {
    simulate::check_every(a.every)?;
    // First: refuse an --out sortie did not write before any work.
    let dir =
        OutputDir::create(a.out).with_context(|| format!("cannot create {}", a.out.display()))?;
    let input = mission_input::load(a.mission, a.flags)?;
    let home = input.home();
    let (mission, vehicle) = (&input.mission, &input.vehicle);
    let endurance = a.endurance;
    interval_report::refuse_early(a.confidence, vehicle, endurance)?;
    let bars = Bars::stderr();
    let opts = CheckOptions {
        endurance,
        ..Default::default()
    };
    let r = match a.profile {
        None => evaluate_observed(mission, vehicle, &opts, &bars)?,
        Some(p) => fly_profile(mission, vehicle, endurance, p)?,
    };
    bars.finish();
    // The returns home (not for an endurance lap, which never means to come back).
    let returns = if endurance {
        None
    } else {
        eprintln!("point of no return: evaluating returns home along the mission…");
        Some(analyse(
            mission,
            vehicle,
            &r,
            mission.file.waypoints[0],
            &ReturnOptions::default(),
        )?)
    };

    let interval = interval_report::compute(mission, vehicle, &r, a.confidence)?;
    // The verdict: the point prediction's constraints and, for a calibrated vehicle, the
    // reserve and the cut-off at the confidence.
    let feasible = r.feasible && interval.feasible();
    timeseries(&r, a.every)?.write_csv(dir.join("timeseries.csv"))?;
    if let Some(ret) = &returns {
        return_report::table(ret, home)?.write_csv(dir.join("returns.csv"))?;
    }
    let path_geojson = match home {
        Some(h) => {
            map_outputs::path(
                &mission.name(),
                &r,
                h,
                &mission.file.waypoints,
                returns.as_ref(),
            )
            .write(dir.join("path.geojson"))?;
            Some("path.geojson")
        }
        None => None,
    };
    let s = &r.summary;
    let (flight_time_s, soc_end) = match &r.endurance {
        Some(e) => (
            e.flight_time_s,
            soc_at(&r, (e.flight_time_s / s.dt_s).round() as usize),
        ),
        None => (s.flight_time_s, s.soc_end),
    };
    write_json(
        dir.join("summary.json"),
        &Summary {
            command: "check",
            mission: mission.name(),
            mission_file: a.mission.display().to_string(),
            vehicle: &vehicle.vehicle.file.name,
            vehicle_file: mission.vehicle_path.display().to_string(),
            feasible,
            endurance_mode: endurance,
            flight_time_s,
            mission_time_s: r.mission_time_s,
            path_length_m: r.path_length_m,
            charge_ah: s.charge_ah,
            energy_wh: s.energy_wh,
            v_b_min_v: s.v_b_min_v,
            soc_end,
            i_b_max_a: s.i_b_max_a,
            i_b_mean_a: s.i_b_mean_a,
            mass_kg: r.mass_kg,
            air_density_kg_m3: r.rho_kg_m3,
            violations: r.violations(),
            margins: r.margins(),
            limits: r.limits,
            hover: r.hover,
            rotor_calibration: &r.calibration,
            endurance: r.endurance,
            run: *s,
            home: home.map(HomeOut::of),
            path_geojson,
            point_of_no_return: returns
                .as_ref()
                .map(|ret| return_report::summary(ret, &vehicle.autopilot, home)),
            plan: input.plan.as_ref().map(plan_summary),
            prediction_interval: &interval,
        },
    )?;
    let title = format!("{} ({})", mission.name(), vehicle.vehicle.file.name);
    let last_safe = returns.as_ref().and_then(|x| x.last_safe.as_ref());
    plots::battery(
        dir.path(),
        &title,
        &[plots::Run {
            label: "",
            trace: &r.trace,
        }],
        plots::Limits {
            cutoff_v: Some(r.limits.v_cutoff_v),
            soc_reserve: Some(r.limits.soc_reserve),
            last_safe_return_s: returns
                .as_ref()
                .filter(|x| !x.all_safe)
                .and_then(|x| x.last_safe.as_ref().map(|p| p.t_s)),
        },
    )?;
    let pnr = returns
        .as_ref()
        .filter(|x| !x.all_safe)
        .and_then(|_| last_safe.map(|p| p.step));
    path_plots(dir.path(), &title, &r, pnr)?;
    let path = dir.commit()?;
    print_verdict(mission, vehicle, &r, feasible, flight_time_s, soc_end);
    interval.print();
    if let Some(ret) = &returns {
        let stopped = r.violates("mission_complete").then_some(flight_time_s);
        return_report::print(ret, home, stopped);
    }
    if let Some(p) = &input.plan {
        print_plan(p);
    }
    match path_geojson {
        Some(f) => outln!("  map      {f}: the flown path in lon/lat (any map viewer)"),
        None => outln!(
            "  map      path.geojson not written: the mission gives no [home] position \
             (lat_deg, lon_deg, alt_m)"
        ),
    }
    outln!("results in {}", path.display());
    if !feasible {
        let mut why = r.violated();
        if r.feasible {
            why.push("the confidence test (reserve or cut-off at the given confidence)");
        }
        eprintln!(
            "WARNING: INFEASIBLE: {} (summary.json: violations, confidence)",
            if why.is_empty() {
                "see summary.json".to_string()
            } else {
                why.join(", ")
            }
        );
    }
    Ok(if feasible {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

/// The summary's `plan` block: what was read from a ground-station plan and how it was
/// flown.
#[derive(Serialize)]
struct PlanSummary<'a> {
    file: String,
    format: &'static str,
    home: HomeOut,
    route_points: usize,
    ignored_items: Vec<IgnoredOut>,
    notes: &'a [String],
    legs: &'a [sortie_planner::ground_plan::PlanLeg],
}

/// Where the mission's origin lies on the earth.
#[derive(Serialize)]
struct HomeOut {
    lat_deg: f64,
    lon_deg: f64,
    alt_amsl_m: f64,
}

impl HomeOut {
    fn of(g: Geodetic) -> Self {
        Self {
            lat_deg: g.lat_deg,
            lon_deg: g.lon_deg,
            alt_amsl_m: g.alt_m,
        }
    }
}

#[derive(Serialize)]
struct IgnoredOut {
    item: usize,
    command: u16,
    name: &'static str,
}

fn plan_summary(p: &PlanMission) -> PlanSummary<'_> {
    PlanSummary {
        file: p.plan.path.display().to_string(),
        format: match p.plan.format {
            sortie_groundstation::PlanFormat::QgcPlan => "qgroundcontrol_plan",
            sortie_groundstation::PlanFormat::Wpl => "qgc_wpl_110",
        },
        home: HomeOut::of(p.home()),
        route_points: p.plan.route.points.len(),
        ignored_items: p
            .plan
            .route
            .ignored
            .iter()
            .map(|i| IgnoredOut {
                item: i.item.index,
                command: i.command,
                name: i.name,
            })
            .collect(),
        notes: &p.notes,
        legs: &p.legs,
    }
}

/// The plan's lines on stdout: what was ignored and how it was read.
fn print_plan(p: &PlanMission) {
    let ignored = &p.plan.route.ignored;
    if !ignored.is_empty() {
        // A complex item (a survey) repeats its camera commands per transect: each named
        // once, with how often.
        let mut names: Vec<(String, usize)> = Vec::new();
        for i in ignored {
            let n = format!("item {} {} ({})", i.item.index, i.name, i.command);
            match names.iter_mut().find(|(m, _)| *m == n) {
                Some((_, k)) => *k += 1,
                None => names.push((n, 1)),
            }
        }
        let names: Vec<String> = names
            .into_iter()
            .map(|(n, k)| if k > 1 { format!("{n} ×{k}") } else { n })
            .collect();
        outln!("  plan     ignored (no flight): {}", names.join(", "));
    }
    for n in &p.notes {
        outln!("  plan     {n}");
    }
}

/// `--profile`: the speed profile of a `profile.csv` (columns `s_m`, `v_mps`; written
/// by `sortie optimize`) flown along the mission's path, as `optimize` flies it.
fn fly_profile(
    mission: &Mission,
    vehicle: &FlightVehicle,
    endurance: bool,
    csv_path: &Path,
) -> Result<CheckResult> {
    use sortie_planner::along_path::{profile_on_grid, MissionPath, DEFAULT_SMOOTHING_S};
    use sortie_planner::check::Plan;
    let (s_m, v_mps) = read_profile_csv(csv_path)?;
    let limits = EffectiveLimits::resolve(mission, vehicle);
    let plan = Plan::build(mission, limits.planning_accel_mps2)
        .map_err(|e| anyhow::anyhow!("{}: field `waypoints`: {e}", mission.path.display()))?;
    let bad = |e: sortie_profile::ProfileError| anyhow::anyhow!("{}: {e}", csv_path.display());
    let path = MissionPath::matching(&plan, &s_m).map_err(bad)?;
    let prof = profile_on_grid(&path, &s_m, &v_mps).map_err(bad)?;
    let flight = path
        .fly(&prof, mission.dt_s, DEFAULT_SMOOTHING_S)
        .map_err(bad)?;
    Ok(sortie_planner::check::evaluate_states(
        mission,
        vehicle,
        &CheckOptions {
            endurance,
            ..Default::default()
        },
        &flight.states,
        flight.duration_s,
    )?)
}

/// Columns `s_m` and `v_mps` of a profile CSV; errors name the file and the line.
fn read_profile_csv(path: &Path) -> Result<(Vec<f64>, Vec<f64>)> {
    let mut rd = csv::ReaderBuilder::new()
        .comment(Some(b'#'))
        .trim(csv::Trim::All)
        .from_path(path)
        .with_context(|| format!("cannot read {}", path.display()))?;
    let headers = rd
        .headers()
        .with_context(|| format!("{}: line 1: no header", path.display()))?
        .clone();
    let col = |name: &str| {
        headers
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| anyhow::anyhow!("{}: line 1: no column `{name}`", path.display()))
    };
    let (is, iv) = (col("s_m")?, col("v_mps")?);
    let (mut s, mut v) = (Vec::new(), Vec::new());
    for rec in rd.records() {
        let rec = rec.with_context(|| format!("{}: malformed row", path.display()))?;
        let line = rec.position().map_or(0, |p| p.line());
        let num = |i: usize, name: &str| -> Result<f64> {
            let txt = rec.get(i).unwrap_or("");
            match txt.parse::<f64>() {
                Ok(x) if x.is_finite() => Ok(x),
                _ => anyhow::bail!(
                    "{}: line {line}: field `{name}`: {txt:?} is not a finite number",
                    path.display()
                ),
            }
        };
        s.push(num(is, "s_m")?);
        v.push(num(iv, "v_mps")?);
    }
    if s.len() < 2 {
        anyhow::bail!(
            "{}: {} profile rows (need at least 2)",
            path.display(),
            s.len()
        );
    }
    Ok((s, v))
}

fn soc_at(r: &CheckResult, k: usize) -> f64 {
    r.trace.soc.get(k).copied().unwrap_or(r.summary.soc_end)
}

/// The `simulate` columns plus position, speed, thrust, rotor speeds, tilt and the
/// rotors' thrust limit; every `every`-th step and the last.
fn timeseries(r: &CheckResult, every: usize) -> Result<Table> {
    let steps = simulate::kept_rows(r.trace.len(), every);
    let mut t = simulate::timeseries_table(&r.trace, &steps)?;
    let s = &r.samples;
    let rows = &simulate::pick(&r.trace.input_row, &steps);
    let col = |f: &dyn Fn(usize) -> f64| -> Vec<f64> { rows.iter().map(|&i| f(i)).collect() };
    for (k, name) in ["x_m", "y_m", "z_m"].iter().enumerate() {
        t.push_column(*name, col(&|i| s.position_m[i][k]))?;
    }
    t.push_column("speed_mps", col(&|i| s.speed_mps[i]))?;
    t.push_column("accel_mps2", col(&|i| s.accel_mps2[i]))?;
    t.push_column("tilt_deg", col(&|i| s.tilt_deg[i]))?;
    t.push_column("thrust_n", col(&|i| s.thrust_n[i]))?;
    for j in 0..4 {
        t.push_column(
            format!("thrust_n_{}", j + 1),
            col(&|i| s.rotor_thrust_n[i][j]),
        )?;
    }
    t.push_column("thrust_max_n", simulate::pick(&r.thrust_max_n, &steps))?;
    for j in 0..4 {
        t.push_column(
            format!("rpm_{}", j + 1),
            col(&|i| s.omega_rad_s[i][j] * 60.0 / std::f64::consts::TAU),
        )?;
    }
    for j in 0..4 {
        t.push_column(format!("torque_nm_{}", j + 1), col(&|i| s.torque_nm[i][j]))?;
    }
    Ok(t)
}

/// The path from above (x–y) and from the side (distance along the path – altitude),
/// coloured by battery current; one lap.
fn path_plots(dir: &Path, title: &str, r: &CheckResult, last_safe: Option<usize>) -> Result<()> {
    let n = r.samples.len().min(r.trace.len());
    let s = &r.samples;
    let x: Vec<f64> = s.position_m[..n].iter().map(|p| p[0]).collect();
    let y: Vec<f64> = s.position_m[..n].iter().map(|p| p[1]).collect();
    let z: Vec<f64> = s.position_m[..n].iter().map(|p| p[2]).collect();
    let mut dist = Vec::with_capacity(n);
    let mut d = 0.0;
    for k in 0..n {
        if k > 0 {
            let (a, b) = (s.position_m[k - 1], s.position_m[k]);
            d += (b[0] - a[0]).hypot(b[1] - a[1]);
        }
        dist.push(d);
    }
    let i_b: Vec<f64> = r.trace.i_b[..n].to_vec();
    let (lo, hi) = i_b
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    // Each violation marked where it begins (first violating step; its row of the lap).
    let marks: Vec<(String, usize)> = r
        .violations()
        .iter()
        .filter_map(|v| {
            let t = v.first_t_s.unwrap_or(v.t_s);
            let k = r
                .trace
                .t_s
                .partition_point(|&x| x < t - 1e-9)
                .min(r.trace.len().checked_sub(1)?);
            let row = r.trace.input_row.get(k).copied()?;
            (row < n).then(|| {
                let name = plots::constraint_name(v.constraint);
                (format!("{name} from t = {t:.1} s"), row)
            })
        })
        .collect();
    let range = |mut f: PathFigure, xs: &[f64], ys: &[f64]| {
        for (k, (label, row)) in marks.iter().enumerate() {
            let c = plots::MARKS[k % plots::MARKS.len()];
            f = f.mark(label.clone(), xs[*row], ys[*row], c);
        }
        if let Some(k) = last_safe.filter(|&k| k < n) {
            let label = format!("last safe return, t = {:.1} s", r.trace.t_s[k]);
            f = f.mark(label, xs[k], ys[k], plots::LAST_SAFE_RETURN);
        }
        if hi > lo {
            f.value_range(lo, hi)
        } else {
            f.value_range(lo - 0.5, hi + 0.5)
        }
    };
    range(
        PathFigure::new(
            plots::title("Path from above", title),
            "x east [m]",
            "y north [m]",
            "battery current I_B [A]",
        )
        .path(x.clone(), y.clone(), i_b.clone()),
        &x,
        &y,
    )
    .write(dir, "path_top")?;
    range(
        PathFigure::new(
            plots::title("Path from the side", title),
            "horizontal distance flown [m]",
            "altitude z [m]",
            "battery current I_B [A]",
        )
        .equal_aspect(false)
        .path(dist.clone(), z.clone(), i_b),
        &dist,
        &z,
    )
    .write(dir, "path_side")?;
    Ok(())
}

fn fmt_pos(p: [f64; 3]) -> String {
    format!("({:.1}, {:.1}, {:.1}) m", p[0], p[1], p[2])
}

/// One screen: verdict, key figures, margins, violations.
fn print_verdict(
    mission: &Mission,
    vehicle: &FlightVehicle,
    r: &CheckResult,
    feasible: bool,
    flight_time_s: f64,
    soc_end: f64,
) {
    let s = &r.summary;
    let verdict = if feasible { "FEASIBLE" } else { "INFEASIBLE" };
    outln!(
        "{verdict}: {} on {} ({:.3} kg, ρ = {:.3} kg/m³)",
        mission.name(),
        vehicle.vehicle.file.name,
        r.mass_kg,
        r.rho_kg_m3
    );
    outln!(
        "  mission  {:.1} s planned, {:.0} m path; hover {:.2} N/rotor at {:.0} rpm",
        r.mission_time_s,
        r.path_length_m,
        r.hover.thrust_per_rotor_n,
        r.hover.rpm
    );
    if let Some(e) = &r.endurance {
        outln!(
            "  endurance {} full laps ({:.2} laps), {:.1} s, ended by {}",
            e.laps_completed,
            e.laps,
            e.flight_time_s,
            e.end_reason
        );
    }
    outln!(
        "  battery  flight {:.1} s, charge {:.3} Ah, energy {:.2} Wh, I_B max {:.2} A mean {:.2} A",
        flight_time_s,
        s.charge_ah,
        s.energy_wh,
        s.i_b_max_a,
        s.i_b_mean_a
    );
    outln!(
        "           V_B min {:.3} V (cut-off {:.2} V), SoC end {:.3} (reserve {:.2})",
        s.v_b_min_v,
        r.limits.v_cutoff_v,
        soc_end,
        r.limits.soc_reserve
    );
    if s.end_reason == sortie_energy::EndReason::VoltageCollapse {
        outln!(
            "           VOLTAGE COLLAPSE at t = {:.2} s: the pack cannot deliver the power this \
             mission demands there (the run stops; I_B max is the demand at the last step)",
            s.flight_time_s
        );
    }
    let c = &r.calibration;
    if let (Some(max), Some(rms)) = (c.max_abs_rel_power_err, c.rms_rel_power_err) {
        outln!(
            "  rotor    calibrated to {} ({} points): power error max {:.2} %, RMS {:.2} %",
            c.apc_table
                .as_deref()
                .map_or_else(String::new, simulate::file_name),
            c.n_points,
            100.0 * max,
            100.0 * rms
        );
    } else {
        outln!("  rotor    explicit coefficients (no calibration data)");
    }
    let margins = r.margins();
    if !margins.is_empty() {
        outln!("  margins");
        for m in &margins {
            outln!(
                "    {:<18} {:>10.3} {:<5} limit {:>9.3}  margin {:>9.3}{} at t = {:.1} s",
                m.constraint,
                m.value,
                m.unit,
                m.limit,
                m.margin,
                m.margin_rel
                    .map_or_else(String::new, |x| format!(" ({:.1} %)", 100.0 * x)),
                m.t_s
            );
        }
    }
    let v = r.violations();
    if !v.is_empty() {
        outln!("  VIOLATIONS");
        for x in &v {
            outln!(
                "    {:<18} {:>10.3} {:<5} limit {:>9.3}  by {:>9.3} at t = {:.1} s {} (first at {}, {} steps)",
                x.constraint,
                x.value,
                x.unit,
                x.limit,
                x.by,
                x.t_s,
                fmt_pos(x.position_m),
                x.first_t_s.map_or_else(|| "-".into(), |t| format!("{t:.1} s")),
                x.steps
            );
        }
    }
}
