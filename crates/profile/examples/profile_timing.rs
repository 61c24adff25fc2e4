//! Times one time-optimal SOCP on 500 grid points (issue #6 budget: < 25 ms).
//!
//! `cargo run -p sortie-profile --release --features research --example profile_timing`

use sortie_dynamics::flatness::GRAVITY_M_S2;
use sortie_profile::{time_optimal_with, EvaluationPoints, KinematicSocp, ProfileParams};
use sortie_trajectory::{allocate_times, min_snap, PathGrid};
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let wps = [
        [0.0, 0.0, 5.0],
        [60.0, 0.0, 5.0],
        [60.0, 40.0, 12.0],
        [0.0, 40.0, 8.0],
        [-20.0, 10.0, 5.0],
    ];
    let times = allocate_times(&wps, 10.0, 3.0)?;
    let traj = min_snap(&wps, &times)?;
    let params = ProfileParams {
        v_max_mps: Some(15.0),
        a_max_mps2: Some(5.0),
        tilt_max_rad: Some(35f64.to_radians()),
        thrust_max_n: Some(2.0 * 0.752 * GRAVITY_M_S2),
        drag_kg_per_m: 0.5 * 1.225 * 0.02,
        ..ProfileParams::new(0.752)
    };
    if std::env::var_os("PROFILE_VERBOSE").is_some() {
        let mut p = params;
        p.solver.verbose = true;
        let grid = PathGrid::new(&traj, 500);
        time_optimal_with(&grid, &p)?;
    }
    for (n, ev) in [
        (100, EvaluationPoints::IntervalStarts),
        (250, EvaluationPoints::IntervalStarts),
        (500, EvaluationPoints::IntervalStarts),
        (500, EvaluationPoints::IntervalEnds),
        (1000, EvaluationPoints::IntervalStarts),
    ] {
        let params = ProfileParams {
            evaluation: ev,
            ..params
        };
        let grid = PathGrid::new(&traj, n);
        let reps = 20;
        let mut best = f64::INFINITY;
        let mut best_build = f64::INFINITY;
        let mut out = None;
        for _ in 0..reps {
            let t0 = Instant::now();
            let k = KinematicSocp::new(&grid, &params)?;
            best_build = best_build.min(t0.elapsed().as_secs_f64());
            drop(k);
            let t0 = Instant::now();
            let r = time_optimal_with(&grid, &params)?;
            best = best.min(t0.elapsed().as_secs_f64());
            out = Some(r);
        }
        if let Some((prof, sol)) = out {
            println!(
                "{ev:?}: N = {n:5} points: best of {reps}: {:7.2} ms total (assembly {:.2} ms, \
                 Clarabel {:.2} ms, {} IPM iterations), T = {:.3} s over {:.1} m",
                1e3 * best,
                1e3 * best_build,
                1e3 * sol.solve_time_s,
                sol.iterations,
                prof.total_time_s,
                grid.length_m
            );
        }
    }
    Ok(())
}
