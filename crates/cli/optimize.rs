//! `sortie optimize`: the least-charge (or least-time) speed profile along a mission's
//! path, with the baselines on the same path, all through the full simulation.

use std::path::Path;
use std::process::ExitCode;

use anyhow::{bail, Context, Result};
use serde::Serialize;
use sortie_planner::along_path::{
    optimize_observed, Candidate, MissionPath, Objective, OptimizeOptions, OptimizeResult,
    OptimizeStatus, SweepPoint, MAX_GRID_POINTS,
};
use sortie_planner::check::{Violation, YAW_MIN_SPEED_MPS};
use sortie_planner::mission::{Mission, YawMode};
use sortie_report::{
    write_json, OutputDir, RefLine, Series, Table, TimeSeriesFigure, XyFigure, PALETTE,
};

use crate::plots;
use crate::progress::Bars;

/// Command-line arguments of `sortie optimize`.
pub struct Args<'a> {
    pub mission: &'a Path,
    pub flags: &'a crate::mission_input::PlanFlags,
    pub out: &'a Path,
    pub objective: Objective,
    pub deadline_s: Option<f64>,
    /// `--grid`; `None`: the optimizer's default, refined when the corners need it
    /// ([`OptimizeOptions::refine_grid_points`]).
    pub grid: Option<usize>,
    pub timeseries_every: usize,
}

#[derive(Serialize)]
struct Figures {
    charge_ah: f64,
    flight_time_s: f64,
    v_b_min_v: f64,
    soc_end: f64,
    feasible: bool,
    /// The constraints that do not hold (empty when feasible).
    violated: Vec<&'static str>,
}

impl Figures {
    fn of(r: &sortie_planner::check::CheckResult) -> Self {
        Self {
            charge_ah: r.summary.charge_ah,
            flight_time_s: r.summary.flight_time_s,
            v_b_min_v: r.summary.v_b_min_v,
            soc_end: r.summary.soc_end,
            feasible: r.feasible,
            violated: r.violated(),
        }
    }
}

#[derive(Serialize)]
struct LogLine {
    iteration: usize,
    charge_ah: f64,
    model_charge_ah: f64,
    trust_radius_m2_s2: f64,
    accepted: bool,
    feasible: bool,
    v_b_min_v: f64,
    ratio: Option<f64>,
}

#[derive(Serialize)]
struct Infeasibility {
    constraint: String,
    t_s: f64,
    position_m: [f64; 3],
    detail: String,
}

#[derive(Serialize)]
struct Summary {
    command: &'static str,
    mission: String,
    mission_file: String,
    vehicle: String,
    objective: &'static str,
    deadline_s: Option<f64>,
    grid_points: usize,
    /// The default grid's size when it was refined (its time-optimal profile broke the
    /// acceleration limit); absent when the grid is the one asked for.
    #[serde(skip_serializing_if = "Option::is_none")]
    grid_refined_from: Option<usize>,
    path_length_m: f64,
    smoothing_s: f64,
    feasible: bool,
    status: String,
    infeasibility: Option<Infeasibility>,
    charge_ah: f64,
    energy_wh: f64,
    flight_time_s: f64,
    v_b_min_v: f64,
    v_cutoff_v: f64,
    soc_end: f64,
    iterations: usize,
    scp_initial_charge_ah: Option<f64>,
    baseline_charge_ah: Option<f64>,
    baseline_speed_mps: Option<f64>,
    baseline_flight_time_s: Option<f64>,
    baseline_feasible: Option<bool>,
    time_optimal_charge_ah: Option<f64>,
    time_optimal_flight_time_s: Option<f64>,
    time_optimal_feasible: Option<bool>,
    default_charge_ah: f64,
    default_flight_time_s: f64,
    default_feasible: bool,
    optimized: Figures,
    time_optimal: Option<Figures>,
    best_constant: Option<Figures>,
    default_allocation: Figures,
    violations: Vec<Violation>,
    sweep: Vec<SweepPoint>,
    scp_log: Vec<LogLine>,
    path_geojson: Option<&'static str>,
    plan_output: Option<crate::plan_output::PlanOutput>,
}

pub fn run_cmd(a: Args<'_>) -> Result<ExitCode> {
    // First: refuse an --out sortie did not write before any work.
    let dir =
        OutputDir::create(a.out).with_context(|| format!("cannot create {}", a.out.display()))?;
    let input = crate::mission_input::load(a.mission, a.flags)?;
    let (mission, vehicle) = (&input.mission, &input.vehicle);
    let opts = options(&a)?;
    let bars = Bars::stderr();
    let r = optimize_observed(mission, vehicle, &opts, &bars)
        .with_context(|| format!("optimize {}", a.mission.display()))?;
    bars.finish();
    if let Some(g) = &r.grid_refined {
        eprintln!(
            "optimize: the time-optimal profile on {} grid points ({:.1} m apart) breaks the \
             acceleration limit it was built to respect when flown: the grid misses the \
             path's corners; solved on {} points (--grid sets it)",
            g.from_points,
            g.from_spacing_m,
            r.path.grid().s_m.len()
        );
    }
    let still = r
        .time_optimal
        .as_ref()
        .is_some_and(|c| c.result.violates("acceleration"));
    if still && r.grid_refined.is_some() {
        eprintln!(
            "optimize: on the refined grid too the time-optimal profile breaks the \
             acceleration limit when flown (summary.json: time_optimal.violated); a finer \
             --grid may help"
        );
    }
    let Some(opt) = &r.optimized else {
        bail!("no profile was produced");
    };
    let res = &opt.result;
    let infeasibility = infeasibility(&r.status);
    let plan_file = match &input.plan {
        Some(pm) => {
            eprintln!("optimize: turning the profile into per-leg speeds and checking the plan…");
            Some(crate::plan_output::optimized_plan(
                &input,
                pm,
                opt,
                &r.default_allocation,
            )?)
        }
        None => None,
    };
    let home = input.home();
    let mut summary = summary(&a, &input, &r, opt, &opts, infeasibility);
    if let Some((text, out)) = plan_file {
        std::fs::write(dir.join(out.file), text)
            .with_context(|| format!("writing {}", dir.join(out.file).display()))?;
        summary.plan_output = Some(out);
    }
    if let Some(h) = home {
        crate::map_outputs::path(&mission.name(), res, h, &mission.file.waypoints, None)
            .write(dir.join("path.geojson"))?;
    }
    write_json(dir.join("summary.json"), &summary)?;
    profile_table(&r.path, opt, mission.dt_s)?.write_csv(dir.join("profile.csv"))?;
    trajectory_table(mission, opt, a.timeseries_every)?.write_csv(dir.join("trajectory.csv"))?;
    let title = format!("{} ({})", mission.name(), vehicle.vehicle.file.name);
    figures(dir.path(), &title, &r, opt)?;
    let path = dir.commit()?;
    print_summary(&summary);
    outln!("results in {}", path.display());
    if !res.feasible {
        eprintln!(
            "WARNING: INFEASIBLE: {} (summary.json: violations)",
            summary
                .infeasibility
                .as_ref()
                .map_or("the optimized profile breaks a limit", |i| i
                    .detail
                    .as_str())
        );
    }
    Ok(if res.feasible {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

/// The options of `a`, its flags checked.
fn options(a: &Args<'_>) -> Result<OptimizeOptions> {
    crate::simulate::check_every(a.timeseries_every)?;
    let defaults = OptimizeOptions::default();
    let grid = a.grid.unwrap_or(defaults.grid_points);
    if grid > MAX_GRID_POINTS {
        bail!(
            "--grid {grid}: beyond the limit of {MAX_GRID_POINTS} points (the SOCPs and the \
             SCP grow with the grid; e.g. --grid 2000)"
        );
    }
    if grid < 2 {
        bail!("--grid {grid}: the path grid needs at least 2 points (e.g. --grid 500)");
    }
    if let Some(d) = a.deadline_s {
        if !(d.is_finite() && d > 0.0) {
            bail!("--deadline-s {d}: must be a positive number of seconds");
        }
    }
    Ok(OptimizeOptions {
        objective: a.objective,
        deadline_s: a.deadline_s,
        grid_points: grid,
        // The grid asked for is the grid used.
        refine_grid_points: if a.grid.is_some() {
            None
        } else {
            defaults.refine_grid_points
        },
        ..defaults
    })
}

/// The summary's `infeasibility` block of a status.
fn infeasibility(status: &OptimizeStatus) -> Option<Infeasibility> {
    match status {
        OptimizeStatus::Infeasible {
            constraint,
            t_s,
            position_m,
            detail,
        } => Some(Infeasibility {
            constraint: constraint.clone(),
            t_s: *t_s,
            position_m: *position_m,
            detail: detail.clone(),
        }),
        _ => None,
    }
}

/// The summary of the optimization `r` of `input`.
fn summary(
    a: &Args<'_>,
    input: &crate::mission_input::Loaded,
    r: &OptimizeResult,
    opt: &Candidate,
    opts: &OptimizeOptions,
    infeasibility: Option<Infeasibility>,
) -> Summary {
    let (mission, vehicle) = (&input.mission, &input.vehicle);
    let (res, s) = (&opt.result, &opt.result.summary);
    Summary {
        command: "optimize",
        mission: mission.name(),
        mission_file: a.mission.display().to_string(),
        vehicle: vehicle.vehicle.file.name.clone(),
        objective: match a.objective {
            Objective::Charge => "charge",
            Objective::Time => "time",
        },
        deadline_s: a.deadline_s,
        grid_points: r.path.grid().s_m.len(),
        grid_refined_from: r.grid_refined.map(|g| g.from_points),
        path_length_m: r.path.grid().length_m,
        smoothing_s: opts.smoothing_s,
        feasible: res.feasible,
        status: r.status.name(),
        infeasibility,
        charge_ah: s.charge_ah,
        energy_wh: s.energy_wh,
        flight_time_s: s.flight_time_s,
        v_b_min_v: s.v_b_min_v,
        v_cutoff_v: r.limits.v_cutoff_v,
        soc_end: s.soc_end,
        iterations: r.log.len(),
        scp_initial_charge_ah: r.scp_initial_charge_ah,
        baseline_charge_ah: r
            .best_constant
            .as_ref()
            .map(|b| b.1.result.summary.charge_ah),
        baseline_speed_mps: r.best_constant.as_ref().map(|b| b.0),
        baseline_flight_time_s: r
            .best_constant
            .as_ref()
            .map(|b| b.1.result.summary.flight_time_s),
        baseline_feasible: r.best_constant.as_ref().map(|b| b.1.result.feasible),
        time_optimal_charge_ah: r.time_optimal.as_ref().map(|c| c.result.summary.charge_ah),
        time_optimal_flight_time_s: r
            .time_optimal
            .as_ref()
            .map(|c| c.result.summary.flight_time_s),
        time_optimal_feasible: r.time_optimal.as_ref().map(|c| c.result.feasible),
        default_charge_ah: r.default_allocation.summary.charge_ah,
        default_flight_time_s: r.default_allocation.summary.flight_time_s,
        default_feasible: r.default_allocation.feasible,
        optimized: Figures::of(res),
        time_optimal: r.time_optimal.as_ref().map(|c| Figures::of(&c.result)),
        best_constant: r.best_constant.as_ref().map(|c| Figures::of(&c.1.result)),
        default_allocation: Figures::of(&r.default_allocation),
        violations: res.violations(),
        sweep: r.sweep.clone(),
        scp_log: r
            .log
            .iter()
            .map(|l| LogLine {
                iteration: l.iteration,
                charge_ah: l.charge_ah,
                model_charge_ah: l.model_charge_ah,
                trust_radius_m2_s2: l.trust_radius,
                accepted: l.accepted,
                feasible: l.feasible,
                v_b_min_v: l.v_b_min_v,
                ratio: l.ratio.is_finite().then_some(l.ratio),
            })
            .collect(),
        path_geojson: input.home().map(|_| "path.geojson"),
        plan_output: None,
    }
}

/// `s_m, v_mps, t_s, i_b, v_b, soc` at every grid point: the profile and, from the
/// simulation, the time the vehicle passes s and the battery there.
fn profile_table(path: &MissionPath, c: &Candidate, dt: f64) -> Result<Table> {
    let g = path.grid();
    let tr = &c.result.trace;
    let fs = &c.flight.s_m;
    let mut t = Vec::with_capacity(g.s_m.len());
    let mut ib = Vec::with_capacity(g.s_m.len());
    let mut vb = Vec::with_capacity(g.s_m.len());
    let mut soc = Vec::with_capacity(g.s_m.len());
    let last = tr.len().saturating_sub(1);
    for &s in &g.s_m {
        let k = fs
            .partition_point(|&x| x < s - 1e-9)
            .min(fs.len().saturating_sub(1));
        let step = k.min(last);
        t.push(k as f64 * dt);
        ib.push(tr.i_b.get(step).copied().unwrap_or(0.0));
        vb.push(tr.v_b.get(step).copied().unwrap_or(0.0));
        soc.push(tr.soc.get(step).copied().unwrap_or(0.0));
    }
    let mut tab = Table::new();
    tab.push_column("s_m", g.s_m.clone())?;
    tab.push_column("v_mps", c.profile.v_mps.clone())?;
    tab.push_column("t_s", t)?;
    tab.push_column("i_b", ib)?;
    tab.push_column("v_b", vb)?;
    tab.push_column("soc", soc)?;
    Ok(tab)
}

/// The flight in time, for a flight stack: t, position, velocity, acceleration, yaw;
/// every `every`-th step and the last.
fn trajectory_table(mission: &Mission, c: &Candidate, every: usize) -> Result<Table> {
    let all = &c.flight.states;
    let dt = mission.dt_s;
    let steps = crate::simulate::kept_rows(all.len(), every);
    let st = &crate::simulate::pick(all, &steps);
    let mut tab = Table::new();
    tab.push_column(
        "t_s",
        steps.iter().map(|&k| k as f64 * dt).collect::<Vec<f64>>(),
    )?;
    type Get = fn(&sortie_trajectory::State) -> f64;
    let cols: [(&str, Get); 9] = [
        ("x_m", |s| s.p[0]),
        ("y_m", |s| s.p[1]),
        ("z_m", |s| s.p[2]),
        ("vx_mps", |s| s.v[0]),
        ("vy_mps", |s| s.v[1]),
        ("vz_mps", |s| s.v[2]),
        ("ax_mps2", |s| s.a[0]),
        ("ay_mps2", |s| s.a[1]),
        ("az_mps2", |s| s.a[2]),
    ];
    for (name, f) in cols {
        tab.push_column(name, st.iter().map(f).collect::<Vec<f64>>())?;
    }
    tab.push_column("yaw_rad", crate::simulate::pick(&yaw(mission, all), &steps))?;
    Ok(tab)
}

/// Heading as `check` flies it: constant, or along the horizontal velocity (held below
/// [`YAW_MIN_SPEED_MPS`]).
fn yaw(mission: &Mission, st: &[sortie_trajectory::State]) -> Vec<f64> {
    let psi0 = mission.file.yaw_deg.to_radians();
    match mission.file.yaw {
        YawMode::Constant => vec![psi0; st.len()],
        YawMode::AlongVelocity => {
            let h = |s: &sortie_trajectory::State| s.v[0].hypot(s.v[1]);
            let mut hold = st
                .iter()
                .find(|s| h(s) >= YAW_MIN_SPEED_MPS)
                .map_or(psi0, |s| s.v[1].atan2(s.v[0]));
            st.iter()
                .map(|s| {
                    if h(s) >= YAW_MIN_SPEED_MPS {
                        hold = s.v[1].atan2(s.v[0]);
                    }
                    hold
                })
                .collect()
        }
    }
}

/// Speed vs path length (optimized and baselines), battery current/voltage/SoC vs time,
/// charge per SCP iteration. The optimized profile is drawn last, on top, in
/// [`plots::MAIN`].
fn figures(dir: &Path, title: &str, r: &OptimizeResult, opt: &Candidate) -> Result<()> {
    let g = r.path.grid();
    if !g.s_m.is_empty() {
        let mut fig = XyFigure::new(
            plots::title("Speed along the path", title),
            "path length s [m]",
            "speed [m/s]",
        );
        // The mission's own plan: speed vs distance flown.
        let smp = &r.default_allocation.samples;
        let mut d = Vec::with_capacity(smp.len());
        let mut acc = 0.0;
        for k in 0..smp.len() {
            if k > 0 {
                let (a, b) = (smp.position_m[k - 1], smp.position_m[k]);
                acc +=
                    ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2) + (b[2] - a[2]).powi(2)).sqrt();
            }
            d.push(acc);
        }
        let x_hi = d.last().copied().unwrap_or(0.0);
        let (dd, vv): (Vec<f64>, Vec<f64>) =
            sortie_report::decimate_min_max(&d, &smp.speed_mps, (0.0, x_hi.max(1e-9)), 2000)
                .into_iter()
                .unzip();
        fig = fig.series(
            Series::line("default allocation (check)", dd, vv)
                .color(PALETTE[7])
                .dashed(),
        );
        if let Some(c) = &r.time_optimal {
            fig = fig.series(
                Series::line("time-optimal", g.s_m.clone(), c.profile.v_mps.clone())
                    .color(PALETTE[2])
                    .dashed(),
            );
        }
        if let Some((v, c)) = &r.best_constant {
            fig = fig.series(
                Series::line(
                    format!("best constant cruise {v:.2} m/s"),
                    g.s_m.clone(),
                    c.profile.v_mps.clone(),
                )
                .color(PALETTE[1]),
            );
        }
        fig = fig.series(
            Series::line(
                "optimized (grid profile)",
                g.s_m.clone(),
                opt.profile.v_mps.clone(),
            )
            .color(plots::MAIN)
            .width(3),
        );
        fig.write(dir, "speed_profile")?;
    }
    let mut runs = vec![plots::Run {
        label: "optimized",
        trace: &opt.result.trace,
    }];
    if let Some((_, c)) = &r.best_constant {
        runs.push(plots::Run {
            label: "best constant speed",
            trace: &c.result.trace,
        });
    }
    plots::battery(
        dir,
        title,
        &runs,
        plots::Limits {
            cutoff_v: Some(r.limits.v_cutoff_v),
            soc_reserve: Some(r.limits.soc_reserve),
            last_safe_return_s: None,
        },
    )?;
    let mut fig = TimeSeriesFigure::new(
        plots::title("Simulated charge per SCP iteration", title),
        "SCP iteration",
        "charge [Ah]",
    );
    if !r.log.is_empty() {
        let it: Vec<f64> = r.log.iter().map(|l| l.iteration as f64).collect();
        let q: Vec<f64> = r.log.iter().map(|l| l.charge_ah).collect();
        let qm: Vec<f64> = r.log.iter().map(|l| l.model_charge_ah).collect();
        let (ia, qa): (Vec<f64>, Vec<f64>) = r
            .log
            .iter()
            .filter(|l| l.accepted)
            .map(|l| (l.iteration as f64, l.charge_ah))
            .unzip();
        fig = fig
            .series(Series::line("candidate, convex model", it.clone(), qm).dashed())
            .series(Series::line("candidate, simulated", it, q))
            .series(Series::markers("accepted", ia, qa));
    } else {
        // Nothing to draw against iterations: say why, and give the result.
        let q = opt.result.summary.charge_ah;
        let same = |b: f64| format!("{b:.4}") == format!("{q:.4}");
        let label = match &r.best_constant {
            Some((_, c)) if same(c.result.summary.charge_ah) => {
                format!("optimized {q:.4} Ah (the starting profile) = best constant speed")
            }
            _ => format!("optimized {q:.4} Ah (the starting profile)"),
        };
        fig = fig
            .x_range(0.0, 10.0)
            .reference_line(RefLine::horizontal(q, label).color(plots::MAIN))
            .note(format!(
                "no iteration needed: {}\nthe starting profile is the result, {q:.4} Ah simulated",
                r.status.name()
            ));
    }
    if let Some((_, c)) = &r.best_constant {
        let q = c.result.summary.charge_ah;
        let merged =
            r.log.is_empty() && format!("{q:.4}") == format!("{:.4}", opt.result.summary.charge_ah);
        if !merged {
            fig = fig.reference_line(RefLine::horizontal(
                q,
                format!("best constant speed {q:.4} Ah"),
            ));
        }
    }
    fig.write(dir, "scp_charge")?;
    Ok(())
}

fn print_summary(s: &Summary) {
    let verdict = if s.feasible { "FEASIBLE" } else { "INFEASIBLE" };
    outln!(
        "{verdict}: {} — {} profile, status {}",
        s.mission,
        s.objective,
        s.status
    );
    outln!(
        "  optimized      charge {:.4} Ah, flight {:.1} s, V_B min {:.3} V (cut-off {:.2} V), SoC end {:.3}, {} SCP iterations",
        s.charge_ah,
        s.flight_time_s,
        s.v_b_min_v,
        s.v_cutoff_v,
        s.soc_end,
        s.iterations
    );
    if let (Some(q), Some(v), Some(t)) = (
        s.baseline_charge_ah,
        s.baseline_speed_mps,
        s.baseline_flight_time_s,
    ) {
        outln!("  best constant  charge {q:.4} Ah at {v:.2} m/s, flight {t:.1} s");
    }
    if let (Some(q), Some(t)) = (s.time_optimal_charge_ah, s.time_optimal_flight_time_s) {
        outln!("  time-optimal   charge {q:.4} Ah, flight {t:.1} s");
    }
    outln!(
        "  default plan   charge {:.4} Ah, flight {:.1} s",
        s.default_charge_ah,
        s.default_flight_time_s
    );
    if let Some(i) = &s.infeasibility {
        outln!("  INFEASIBLE: {}", i.detail);
    }
    if let Some(p) = &s.plan_output {
        let speeds: Vec<String> = p
            .slot_speeds_mps
            .iter()
            .map(|v| format!("{v:.1}"))
            .collect();
        outln!(
            "  {}  charge {:.4} Ah as sortie check flies it (original plan {:.4} Ah, {:+.1} %); \
             speeds [{}] m/s: {}",
            p.file,
            p.written_charge_ah,
            p.original_charge_ah,
            100.0 * (p.written_charge_ah / p.original_charge_ah - 1.0),
            speeds.join(", "),
            p.method
        );
        outln!(
            "                 (the profile above follows the path freely within the \
             vehicle's and the autopilot's speeds; {} is that flown as one commanded \
             speed per leg, the figure to fly)",
            p.file
        );
    }
}
