//! Times the stages of `check::evaluate` on the 10-minute, 100 Hz mission of the
//! `planner/check_10_min_mission_100_hz` bench: `Plan::build`, sampling the plan, and
//! `evaluate_states` (flatness, mixer, rotors, electrical model, verdict), each the
//! minimum over `SORTIE_TIMING_RUNS` runs (default 20).
//! `cargo run --release -p sortie-planner --features research --example check_stages`

use std::path::PathBuf;
use std::time::Instant;

use sortie_energy::{run, RotorInputs, RunOptions, ScalarTrace, Trace};
use sortie_planner::check::{evaluate, evaluate_states, CheckOptions, EffectiveLimits, Plan};
use sortie_planner::mission::Mission;
use sortie_planner::vehicle::FlightVehicle;

fn min_ms(runs: usize, mut f: impl FnMut()) -> f64 {
    (0..runs)
        .map(|_| {
            let t0 = Instant::now();
            f();
            t0.elapsed().as_secs_f64() * 1e3
        })
        .fold(f64::INFINITY, f64::min)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let path = root.join("missions/delivery.toml");
    let mut m = Mission::load(&path)?;
    let v = FlightVehicle::load(&m.vehicle_path)?;
    m.file.hover_s = 600.0 - evaluate(&m, &v)?.mission_time_s;
    let m = Mission::from_file(m.file.clone(), &path)?;
    let runs: usize = std::env::var("SORTIE_TIMING_RUNS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20)
        .max(1);
    let limits = EffectiveLimits::resolve(&m, &v);
    let plan = Plan::build(&m, limits.planning_accel_mps2)?;
    let n = plan.steps(m.dt_s);
    let states = plan.states(m.dt_s, 0, n);
    let opts = CheckOptions::default();
    let t_build = min_ms(runs, || {
        std::hint::black_box(Plan::build(&m, limits.planning_accel_mps2).expect("plan"));
    });
    let t_states = min_ms(runs, || {
        std::hint::black_box(plan.states(m.dt_s, 0, n));
    });
    let t_eval_states = min_ms(runs, || {
        std::hint::black_box(
            evaluate_states(&m, &v, &opts, &states, plan.duration_s()).expect("evaluates"),
        );
    });
    let t_total = min_ms(runs, || {
        std::hint::black_box(evaluate(&m, &v).expect("evaluates"));
    });
    // The electrical run alone on the check's inputs: summary only, and with the
    // `ScalarTrace` that `check` records.
    let r = evaluate_states(&m, &v, &opts, &states, plan.duration_s()).expect("evaluates");
    let rows = |c: &[[f64; 4]]| c.iter().flatten().copied().collect::<Vec<f64>>();
    let inputs = RotorInputs::new(
        m.dt_s,
        4,
        rows(&r.samples.omega_rad_s),
        rows(&r.samples.torque_nm),
        None,
    )?;
    let mut pt = v.vehicle.powertrain.clone();
    let loads = &v.vehicle.file.loads;
    pt.i_aux_a =
        m.file.i_payload_a.unwrap_or(loads.i_payload_a) + m.file.i_fcs_a.unwrap_or(loads.i_fcs_a);
    // As `check` runs it: no repeat, floor 0, no cut-off stop.
    let run_opts = RunOptions {
        soc_min: 0.0,
        v_cutoff_v: None,
        ..RunOptions::for_vehicle(&pt, m.file.battery_model.into())
    };
    let t_run = min_ms(runs, || {
        std::hint::black_box(run(&pt, &inputs, &run_opts, &mut ()).expect("runs"));
    });
    let t_run_trace = min_ms(runs, || {
        let mut trace = Trace::with_capacity(0, n);
        std::hint::black_box(
            run(&pt, &inputs, &run_opts, &mut ScalarTrace(&mut trace)).expect("runs"),
        );
        std::hint::black_box(trace);
    });
    println!("energy run alone: {t_run:.2} ms summary only, {t_run_trace:.2} ms with ScalarTrace");
    println!(
        "{n} samples, {} threads: Plan::build {t_build:.2} ms, states (1 thread) {t_states:.2} ms, \
         evaluate_states {t_eval_states:.2} ms, evaluate {t_total:.2} ms (minimum of {runs})",
        rayon::current_num_threads()
    );
    Ok(())
}
