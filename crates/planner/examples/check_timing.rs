//! Times `check::evaluate` on a 10-minute mission at 100 Hz (60 000 samples):
//! `cargo run --release -p sortie-planner --features research --example check_timing`.
//! Start-up (loading and calibrating the vehicle) is excluded. `SORTIE_TIMING_RUNS=N`
//! sets the number of timed runs (default 20), e.g. 1 under
//! `valgrind --tool=callgrind` with `RAYON_NUM_THREADS=1`.

use std::path::PathBuf;
use std::time::Instant;

use sortie_planner::check::{evaluate, evaluate_observed_in, CheckOptions, CheckWorkspace};
use sortie_planner::mission::Mission;
use sortie_planner::progress::NoProgress;
use sortie_planner::vehicle::FlightVehicle;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // The evaluations reuse one `CheckWorkspace`, as a repeated caller does;
    // `SORTIE_FRESH_WORKSPACE=1` gives each its own (every evaluation allocates and faults
    // in its columns afresh, as one `sortie check` does).
    let fresh = std::env::var_os("SORTIE_FRESH_WORKSPACE").is_some();
    let mut ws = CheckWorkspace::new();
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let path = root.join("missions/delivery.toml");
    let mut m = Mission::load(&path)?;
    let v = FlightVehicle::load(&m.vehicle_path)?;
    // Pad the 2.5 km delivery with a final hover to exactly 10 minutes.
    let base = evaluate(&m, &v)?.mission_time_s;
    m.file.hover_s = 600.0 - base;
    let m = Mission::from_file(m.file.clone(), &path)?;
    let r = evaluate(&m, &v)?;
    println!(
        "mission {:.1} s, {} samples, feasible {}",
        r.mission_time_s,
        r.samples.len(),
        r.feasible
    );
    // SORTIE_TIMING_RUNS (default 20): fewer for callgrind.
    let runs: usize = std::env::var("SORTIE_TIMING_RUNS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20)
        .max(1);
    let mut times = Vec::new();
    for _ in 0..runs {
        if fresh {
            ws = CheckWorkspace::new();
        }
        let t0 = Instant::now();
        let r = evaluate_observed_in(&mut ws, &m, &v, &CheckOptions::default(), &NoProgress)?;
        times.push(t0.elapsed().as_secs_f64() * 1e3);
        ws.recycle(std::hint::black_box(r));
    }
    times.sort_by(f64::total_cmp);
    println!(
        "evaluate: min {:.2} ms, median {:.2} ms, max {:.2} ms ({} threads, {} workspace)",
        times[0],
        times[times.len() / 2],
        times[times.len() - 1],
        rayon::current_num_threads(),
        if fresh { "a fresh" } else { "one reused" }
    );
    Ok(())
}
