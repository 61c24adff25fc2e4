//! Speed-profile benchmarks (issue #6): one time-optimal SOCP on 500 grid points
//! (target < 25 ms) and the whole minimum-charge SCP on 500 points (target < 1 s).
//!
//! `cargo bench --bench optimize`

use criterion::{criterion_group, criterion_main, Criterion};
use sortie_dynamics::flatness::GRAVITY_M_S2;
use sortie_planner::along_path::{optimize, OptimizeOptions};
use sortie_planner::mission::Mission;
use sortie_planner::vehicle::FlightVehicle;
use sortie_profile::{
    min_charge_scp, straight_line, time_optimal_with, ChargeEval, ProfileError, ProfileParams,
    ScpOptions, SpeedProfile,
};
use sortie_trajectory::{allocate_times, min_snap, PathGrid};
use std::path::PathBuf;

/// The profile_timing example's 3-D path (five waypoints, turns and climbs).
fn path_500() -> PathGrid {
    let wps = [
        [0.0, 0.0, 5.0],
        [60.0, 0.0, 5.0],
        [60.0, 40.0, 12.0],
        [0.0, 40.0, 8.0],
        [-20.0, 10.0, 5.0],
    ];
    let times = allocate_times(&wps, 10.0, 3.0).expect("valid waypoints");
    let traj = min_snap(&wps, &times).expect("solves");
    PathGrid::new(&traj, 500)
}

fn params() -> ProfileParams {
    ProfileParams {
        v_max_mps: Some(15.0),
        a_max_mps2: Some(5.0),
        tilt_max_rad: Some(35f64.to_radians()),
        thrust_max_n: Some(2.0 * 0.752 * GRAVITY_M_S2),
        drag_kg_per_m: 0.5 * 1.225 * 0.02,
        ..ProfileParams::new(0.752)
    }
}

fn socp(c: &mut Criterion) {
    let grid = path_500();
    let p = params();
    c.bench_function("optimize/time_optimal_socp_500", |b| {
        b.iter(|| time_optimal_with(&grid, &p).expect("solves"))
    });
}

/// Synthetic battery current at level speed v (hover-like + induced + parasitic), A.
fn current_a(v: f64) -> f64 {
    let vh: f64 = 5.0;
    let vi = ((-v * v + (v.powi(4) + 4.0 * vh.powi(4)).sqrt()) / 2.0).sqrt();
    6.0 + 2.0 * vi + 0.003 * v.powi(3)
}

fn synthetic(p: &SpeedProfile) -> Result<ChargeEval, ProfileError> {
    let vbar = p.interval_speeds_mps();
    let dt = p.interval_times_s();
    let charge = vbar
        .iter()
        .zip(&dt)
        .map(|(&v, &t)| current_a(v) * t)
        .sum::<f64>()
        / 3600.0;
    let di = vbar
        .iter()
        .map(|&v| {
            let v = v.max(1e-3);
            let h = 1e-4 * v;
            (current_a(v + h) - current_a(v - h)) / (2.0 * h) / (2.0 * v)
        })
        .collect();
    Ok(ChargeEval {
        charge_ah: charge,
        feasible: true,
        v_b_min_v: f64::NAN,
        interval_current_a: vbar.iter().map(|&v| current_a(v)).collect(),
        interval_dcurrent_db: di,
        interval_v_b_min_v: vec![],
        violation: 0.0,
    })
}

fn scp(c: &mut Criterion) {
    let path = straight_line([0.0; 3], [1.0, 0.0, 0.0], 2000.0, 500).expect("path");
    let p = ProfileParams {
        v_max_mps: Some(30.0),
        a_max_mps2: Some(3.0),
        ..ProfileParams::new(1.0)
    };
    let mut g = c.benchmark_group("optimize");
    g.sample_size(10);
    g.bench_function("min_charge_scp_500_synthetic", |b| {
        b.iter(|| min_charge_scp(&path, &p, &ScpOptions::default(), &synthetic).expect("scp"))
    });
    // The whole `optimize` of the shipped figure-8 lap (full simulation as the SCP's
    // true charge, sweep and baselines included). Needs the APC table.
    let repo = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    if let Ok(m) = Mission::load(&repo.join("missions/figure8.toml")) {
        if let Ok(v) = FlightVehicle::load(&m.vehicle_path) {
            let o = OptimizeOptions::default();
            g.bench_function("optimize_figure8_500", |b| {
                b.iter(|| optimize(&m, &v, &o).expect("optimize"))
            });
        } else {
            println!("SKIP optimize_figure8_500: APC table not found (SORTIE_DATA_DIR)");
        }
    }
    g.finish();
}

criterion_group!(benches, socp, scp);
criterion_main!(benches);
