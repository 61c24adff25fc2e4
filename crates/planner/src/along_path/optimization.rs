//! The minimum-charge optimization with its baselines ([`optimize`]), and a profile on a
//! given grid ([`profile_on_grid`]).

use super::*;

/// Golden-section steps of the constant-speed sweep (two speeds each).
pub(super) const GOLDEN_STEPS: usize = 4;

/// Progress stage of the constant-speed sweep (speeds flown).
pub const SWEEP_STAGE: &str = "constant-speed sweep";
/// Progress stage of the time-optimal profile (solve and flight: one unit).
pub const TIME_OPTIMAL_STAGE: &str = "time-optimal profile";
/// Progress stage of the SCP (simulated candidates, up to the iteration limit).
pub const SCP_STAGE: &str = "SCP iterations";

/// Largest `--grid` (points over the whole path) [`optimize`] accepts. Every SOCP (the
/// time-optimal one, the sweep's 20, up to 30 SCP subproblems) grows with the grid;
/// `figure8 --grid 100000` ran for more than 10 min at 2.1 GB (issue #15) and was killed.
/// 20 000 points are 40 times the default 500.
pub const MAX_GRID_POINTS: usize = 20_000;

/// Optimizes the speed profile of `mission` on `vehicle` along its plan's path (see
/// the module docs).
pub fn optimize(
    mission: &Mission,
    vehicle: &FlightVehicle,
    opts: &OptimizeOptions,
) -> Result<OptimizeResult, OptimizeError> {
    optimize_observed(mission, vehicle, opts, &NoProgress)
}

/// [`optimize`], reporting its stages to `progress`: [`TIME_OPTIMAL_STAGE`],
/// [`SWEEP_STAGE`], [`SCP_STAGE`]. No result depends on `progress`.
pub fn optimize_observed(
    mission: &Mission,
    vehicle: &FlightVehicle,
    opts: &OptimizeOptions,
    progress: &dyn Progress,
) -> Result<OptimizeResult, OptimizeError> {
    if opts.grid_points > MAX_GRID_POINTS {
        return Err(ProfileError::InvalidParams(format!(
            "grid of {} points: the limit is {MAX_GRID_POINTS}",
            opts.grid_points
        ))
        .into());
    }
    let limits = EffectiveLimits::resolve(mission, vehicle);
    let default_allocation = evaluate_with(mission, vehicle, &CheckOptions::default())?;
    let plan = Plan::build(mission, limits.planning_accel_mps2).map_err(|source| {
        CheckError::Trajectory {
            file: mission.path.clone(),
            source,
        }
    })?;
    if opts.grid_points < 2 {
        return Err(ProfileError::InvalidParams(format!(
            "grid of {} points: at least 2 are needed",
            opts.grid_points
        ))
        .into());
    }
    let params = profile_params(mission, vehicle, &limits);
    let mut path = MissionPath::new(&plan, opts.grid_points)?.with_speed_caps(mission, &plan);
    // The time-optimal profile first: flown, it says whether the grid holds the corners.
    let mut t_count = None;
    let mut fastest = None;
    let mut grid_refined = None;
    if path.has_moves() {
        t_count = Some(Counter::new(progress, TIME_OPTIMAL_STAGE, 1));
        let t = time_optimal(path.grid(), &params)?;
        let c = Simulator::new(mission, vehicle, &path, opts.smoothing_s).run(&t)?;
        let n = path.grid().s_m.len();
        let breaks = c.result.violates("acceleration");
        match opts.refine_grid_points {
            Some(m) if breaks && m > n => {
                grid_refined = Some(GridRefinement {
                    from_points: n,
                    from_spacing_m: path.grid().length_m / (n.max(2) - 1) as f64,
                });
                path = MissionPath::new(&plan, m)?.with_speed_caps(mission, &plan);
            }
            _ => fastest = Some((t, c)),
        }
    }
    let dt = mission.dt_s;
    let mut out = OptimizeResult {
        status: OptimizeStatus::NoPath,
        optimized: None,
        time_optimal: None,
        best_constant: None,
        sweep: Vec::new(),
        default_allocation,
        log: Vec::new(),
        scp_initial_charge_ah: None,
        path: path.clone(),
        limits,
        grid_refined,
    };
    let sim = Simulator::new(mission, vehicle, &path, opts.smoothing_s);
    if !path.has_moves() {
        return hover_only(&sim, opts.deadline_s, out);
    }
    let grid = path.grid();
    let (t_opt, c_topt) = match fastest {
        Some(tc) => tc,
        None => {
            let t = time_optimal(grid, &params)?;
            let c = sim.run(&t)?;
            (t, c)
        }
    };
    let socp_deadline = moves_deadline(opts, &path, &t_opt, dt)?;
    if let Some(c) = t_count {
        c.finish();
    }
    out.time_optimal = Some(c_topt.clone());
    if opts.objective == Objective::Time {
        out.status = status_of(&c_topt, OptimizeStatus::TimeOptimal);
        out.optimized = Some(c_topt);
        return Ok(out);
    }
    let (sweep, best) =
        constant_speed_sweep_observed(&sim, &params, opts.sweep_points, opts.deadline_s, progress)?;
    out.sweep = sweep;
    out.best_constant = best.clone();
    // SCP from the best constant speed (so it can only improve on it), or from the
    // time-optimal profile (under the deadline).
    let initial = match &best {
        Some((_, c)) if socp_deadline.is_none_or(|d| c.profile.total_time_s <= d) => {
            c.profile.clone()
        }
        _ => t_opt.clone(),
    };
    let scp_opts = scp_options(opts, vehicle, &limits, socp_deadline, initial);
    let (r, c) = min_charge(&sim, grid, &params, &scp_opts, progress)?;
    out.log = r.log.clone();
    out.scp_initial_charge_ah = Some(r.initial_charge_ah);
    let st = match r.status {
        ScpStatus::Converged(reason) => OptimizeStatus::Converged(reason),
        ScpStatus::MaxIterations => OptimizeStatus::MaxIterations,
        ScpStatus::InfeasibleSimulation => OptimizeStatus::MaxIterations,
    };
    out.status = status_of(&c, st);
    if let OptimizeStatus::Infeasible { detail, .. } = &mut out.status {
        let bp = &vehicle.vehicle.powertrain.battery.params;
        let usable = (bp.soc_initial - limits.soc_reserve) * (bp.capacity_as / 3600.0);
        detail.push_str(&format!(
            "; the least-charge profile found needs {:.3} Ah of the {:.3} Ah usable above \
             the reserve",
            c.result.summary.charge_ah, usable
        ));
    }
    out.optimized = Some(c);
    Ok(out)
}

/// A mission without moves: its hovers flown as they are, refused if longer than the
/// deadline.
fn hover_only(
    sim: &Simulator<'_>,
    deadline_s: Option<f64>,
    mut out: OptimizeResult,
) -> Result<OptimizeResult, OptimizeError> {
    let c = sim.run(&SpeedProfile {
        s_m: vec![],
        b: vec![],
        v_mps: vec![],
        a_mps2: vec![],
        t_s: vec![],
        total_time_s: 0.0,
    })?;
    if let Some(d) = deadline_s {
        if c.flight.duration_s > d {
            return Err(OptimizeError::Request(format!(
                "deadline {d} s is shorter than the mission's hover time {:.2} s",
                c.flight.duration_s
            )));
        }
    }
    out.status = status_of(&c, OptimizeStatus::NoPath);
    out.optimized = Some(c);
    Ok(out)
}

/// The deadline of the moves' SOCPs for the mission's deadline `opts.deadline_s`: the
/// moves' own time, with the holds, smoothing and one step of rounding per move kept in
/// reserve; refused when even the time-optimal profile `t_opt` cannot meet it.
fn moves_deadline(
    opts: &OptimizeOptions,
    path: &MissionPath,
    t_opt: &SpeedProfile,
    dt: f64,
) -> Result<Option<f64>, OptimizeError> {
    let overhead = path.overhead_s(dt, opts.smoothing_s);
    let t_opt_flight = path.flight_time_s(&path.move_times_s(t_opt), dt, opts.smoothing_s);
    match opts.deadline_s {
        Some(d) => {
            if !(d.is_finite() && d > 0.0) {
                return Err(OptimizeError::Request(format!("deadline {d} s")));
            }
            if d < t_opt_flight {
                return Err(OptimizeError::Request(format!(
                    "deadline {d} s is shorter than the time-optimal flight {t_opt_flight:.2} s \
                     (moves {:.2} s, holds, smoothing and step rounding {overhead:.2} s): no \
                     profile can meet it",
                    t_opt.total_time_s
                )));
            }
            // The moves' own time; one step of rounding per move kept in reserve.
            Ok(Some(d - overhead - dt * path.n_moves() as f64))
        }
        None => Ok(None),
    }
}

/// The SCP's options: `opts`' iterations and tolerance, the moves' deadline, the start
/// `initial`, the cut-off voltage row and the charge above the reserve.
fn scp_options(
    opts: &OptimizeOptions,
    vehicle: &FlightVehicle,
    limits: &EffectiveLimits,
    deadline_s: Option<f64>,
    initial: SpeedProfile,
) -> ScpOptions {
    let bp = &vehicle.vehicle.powertrain.battery.params;
    let capacity_ah = bp.capacity_as / 3600.0;
    ScpOptions {
        max_iterations: opts.max_iterations,
        rel_tol: opts.rel_tol,
        deadline_s,
        initial: Some(initial),
        voltage: Some(VoltageLimit {
            v_cutoff_v: limits.v_cutoff_v,
            r_eff_ohm: bp.r0_ohm + bp.rs_ohm + bp.rl_ohm,
            active_band_v: 1.0,
            margin_v: 0.02,
        }),
        charge_limit_ah: Some((bp.soc_initial - limits.soc_reserve) * capacity_ah * 0.999),
        ..ScpOptions::default()
    }
}

/// The minimum-charge SCP with the full simulation as its charge model, and the accepted
/// profile's simulation.
fn min_charge(
    sim: &Simulator<'_>,
    grid: &PathGrid,
    params: &ProfileParams,
    scp_opts: &ScpOptions,
    progress: &dyn Progress,
) -> Result<(ScpResult, Candidate), OptimizeError> {
    use std::cell::RefCell;
    let last: RefCell<Option<Candidate>> = RefCell::new(None);
    // One candidate's columns at a time: the previous candidate's are handed back to
    // the workspace before the next is simulated into it.
    let ws = RefCell::new(CheckWorkspace::new());
    let scp_count = Counter::new(progress, SCP_STAGE, scp_opts.max_iterations as u64);
    let model = |p: &SpeedProfile| -> Result<ChargeEval, ProfileError> {
        scp_count.add(1);
        let mut ws = ws.borrow_mut();
        if let Some(old) = last.borrow_mut().take() {
            ws.recycle(old.result);
        }
        let c = sim.run_in(&mut ws, p).map_err(|e| match e {
            OptimizeError::Profile(p) => p,
            other => ProfileError::InvalidParams(other.to_string()),
        })?;
        let ev = sim.charge_eval(&c);
        *last.borrow_mut() = Some(c);
        Ok(ev)
    };
    let r = min_charge_scp(grid, params, scp_opts, &model)?;
    scp_count.finish();
    // The accepted profile's simulation (re-run: the last evaluated may be a rejected
    // candidate).
    let c = match last.into_inner() {
        Some(c) if c.profile == r.profile => c,
        Some(c) => {
            let mut ws = ws.into_inner();
            ws.recycle(c.result);
            sim.run_in(&mut ws, &r.profile)?
        }
        None => sim.run(&r.profile)?,
    };
    Ok((r, c))
}

/// `ok` when `c` is flyable, else [`OptimizeStatus::Infeasible`] naming its worst
/// violated constraint.
pub(super) fn status_of(c: &Candidate, ok: OptimizeStatus) -> OptimizeStatus {
    if c.result.feasible {
        return ok;
    }
    let v = c.result.violations();
    let worst = v.iter().max_by(|a, b| {
        (a.by / a.limit.abs().max(1e-3)).total_cmp(&(b.by / b.limit.abs().max(1e-3)))
    });
    match worst {
        Some(w) => OptimizeStatus::Infeasible {
            constraint: w.constraint.to_string(),
            t_s: w.first_t_s.unwrap_or(w.t_s),
            position_m: w.position_m,
            detail: format!(
                "{} {:.3} {} against the limit {:.3} {} (by {:.3} {}) at t = {:.1} s, \
                 position ({:.1}, {:.1}, {:.1}) m, first at {}",
                w.constraint,
                w.value,
                w.unit,
                w.limit,
                w.unit,
                w.by,
                w.unit,
                w.t_s,
                w.position_m[0],
                w.position_m[1],
                w.position_m[2],
                w.first_t_s
                    .map_or_else(|| "-".to_string(), |t| format!("{t:.1} s"))
            ),
        },
        None => OptimizeStatus::Infeasible {
            constraint: "unknown".into(),
            t_s: 0.0,
            position_m: [0.0; 3],
            detail: "the simulation reports infeasible".into(),
        },
    }
}

/// Reads a profile back from `(s_m, v_mps)` rows (as `profile.csv` stores them) onto
/// `path`'s grid: the arc lengths must match the grid within 1e-6 relative.
pub fn profile_on_grid(
    path: &MissionPath,
    s_m: &[f64],
    v_mps: &[f64],
) -> Result<SpeedProfile, ProfileError> {
    let g = path.grid();
    if s_m.len() != g.s_m.len() || v_mps.len() != s_m.len() {
        return Err(ProfileError::InvalidParams(format!(
            "{} profile rows for a path grid of {} points (was the profile made for this \
             mission, with this --grid?)",
            s_m.len(),
            g.s_m.len()
        )));
    }
    let tol = 1e-6 * g.length_m.max(1.0);
    for (k, (&a, &b)) in s_m.iter().zip(&g.s_m).enumerate() {
        if (a - b).abs() > tol || (a - b).is_nan() {
            return Err(ProfileError::InvalidParams(format!(
                "row {}: s_m = {a} m but the mission's path grid has {b} m there",
                k + 1
            )));
        }
    }
    let mut b = Vec::with_capacity(v_mps.len());
    for (k, &v) in v_mps.iter().enumerate() {
        if !(v.is_finite() && v >= 0.0) {
            return Err(ProfileError::InvalidParams(format!(
                "row {}: v_mps = {v}",
                k + 1
            )));
        }
        b.push(v * v);
    }
    SpeedProfile::from_b(&g.s_m, &b)
}
