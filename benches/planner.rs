//! Planner benchmarks (issue #4): minimum-snap generation for 50 waypoints (target
//! < 1 ms).
//!
//! `cargo bench --bench planner`

use criterion::{criterion_group, criterion_main, Criterion};
use sortie_planner::check::{evaluate, evaluate_observed_in, CheckOptions, CheckWorkspace};
use sortie_planner::mission::Mission;
use sortie_planner::progress::NoProgress;
use sortie_planner::vehicle::FlightVehicle;
use sortie_trajectory::{allocate_times, min_snap};

/// A 50-waypoint 3-D survey-like path: a lawn-mower pattern with altitude changes.
fn waypoints() -> Vec<[f64; 3]> {
    (0..50)
        .map(|i| {
            let row = (i / 5) as f64;
            let col = (i % 5) as f64;
            let x = if (i / 5) % 2 == 0 { col } else { 4.0 - col };
            [40.0 * x, 25.0 * row, 10.0 + 2.0 * (i % 3) as f64]
        })
        .collect()
}

fn trajectory(c: &mut Criterion) {
    let wps = waypoints();
    let times = allocate_times(&wps, 8.0, 4.0).expect("valid waypoints");
    c.bench_function("planner/min_snap_50_waypoints", |b| {
        b.iter(|| min_snap(&wps, &times).expect("solves"))
    });
    c.bench_function("planner/allocate_and_min_snap_50_waypoints", |b| {
        b.iter(|| {
            let t = allocate_times(&wps, 8.0, 4.0).expect("valid");
            min_snap(&wps, &t).expect("solves")
        })
    });
}

/// `check` of a 10-minute mission at 100 Hz after start-up (target < 20 ms): the 2.5 km
/// delivery padded with a final hover to 600 s. Needs the APC table in `SORTIE_DATA_DIR`.
fn check_10_minutes(c: &mut Criterion) {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let path = root.join("missions/delivery.toml");
    let (Ok(mut m), Ok(v)) = (
        Mission::load(&path),
        FlightVehicle::load(&root.join("missions/vehicles/quad-4s2p.toml")),
    ) else {
        eprintln!("SKIP: check bench needs the shipped mission and SORTIE_DATA_DIR");
        return;
    };
    let Ok(base) = evaluate(&m, &v) else { return };
    m.file.hover_s = 600.0 - base.mission_time_s;
    let Ok(m) = Mission::from_file(m.file.clone(), &path) else {
        return;
    };
    // As a repeated caller runs it (fleet workers, the optimizer): one workspace kept
    // across the evaluations, each result handed back.
    let mut ws = CheckWorkspace::new();
    let opts = CheckOptions::default();
    c.bench_function("planner/check_10_min_mission_100_hz", |b| {
        b.iter(|| {
            let r = evaluate_observed_in(&mut ws, &m, &v, &opts, &NoProgress).expect("evaluates");
            ws.recycle(std::hint::black_box(r));
        })
    });
    // One evaluation on its own, as `sortie check` runs it (columns allocated afresh).
    c.bench_function("planner/check_10_min_mission_100_hz_fresh", |b| {
        b.iter(|| evaluate(&m, &v).expect("evaluates"))
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().without_plots().sample_size(10);
    targets = trajectory, check_10_minutes
}
criterion_main!(benches);
