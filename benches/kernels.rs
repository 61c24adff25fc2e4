//! Per-kernel benchmarks of the lane kernels (issue #16): the four-rotor Glauert solve
//! and rotor speed/torque ([`RotorKernel::omega_torque_induced_x4`]) against four
//! scalar solves, and trajectory sampling (the three axes' Taylor expansion on lanes).
//! The whole `check` pipeline is `planner/check_10_min_mission_100_hz` in
//! `benches/planner.rs`.
//!
//! `cargo bench --bench kernels`

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use sortie_dynamics::rotor::{
    glauert_induced_velocity_warm_mps, glauert_induced_velocity_x4, RotorKernel, RotorModel,
};
use sortie_trajectory::{allocate_times, min_snap};
use std::hint::black_box;

/// Rotor samples along a manoeuvre: thrust, axial and in-plane airspeed of four
/// rotors that vary slowly from sample to sample (as in `check`, which warm-starts
/// each rotor's solve from its previous sample).
fn rotor_inputs(n: usize) -> Vec<([f64; 4], [f64; 4], [f64; 4])> {
    (0..n)
        .map(|k| {
            let t = k as f64 * 0.01;
            let lane = |r: usize| {
                let p = t + r as f64 * 0.7;
                (
                    3.5 + 1.5 * (0.9 * p).sin(),
                    -1.0 + 2.5 * (0.3 * p).cos(),
                    6.0 + 5.0 * (0.2 * p).sin(),
                )
            };
            let l: [(f64, f64, f64); 4] = std::array::from_fn(lane);
            (l.map(|x| x.0), l.map(|x| x.1), l.map(|x| x.2))
        })
        .collect()
}

fn rotor(c: &mut Criterion) {
    const N: usize = 10_000;
    let inputs = rotor_inputs(N);
    let model = RotorModel::new(0.254, 0.11, 1.15, 0.012).expect("valid rotor");
    let kernel = RotorKernel::new(&model, 1.225).expect("valid density");
    let (area, rho) = (model.disk_area_m2(), 1.225);
    let mut g = c.benchmark_group("kernels/rotor");
    g.throughput(Throughput::Elements(4 * N as u64));
    g.bench_function("glauert_scalar_x4_rotors", |b| {
        b.iter(|| {
            let mut warm = [None; 4];
            let mut sum = 0.0;
            for (t, vp, vq) in &inputs {
                for r in 0..4 {
                    let v =
                        glauert_induced_velocity_warm_mps(t[r], area, rho, vp[r], vq[r], warm[r]);
                    warm[r] = Some(v);
                    sum += v;
                }
            }
            black_box(sum)
        })
    });
    g.bench_function("glauert_lanes_4_rotors", |b| {
        b.iter(|| {
            let mut warm = [None; 4];
            let mut sum = 0.0;
            for (t, vp, vq) in &inputs {
                let v = glauert_induced_velocity_x4(*t, area, rho, *vp, *vq, warm);
                warm = v.map(Some);
                sum += v[0] + v[1] + v[2] + v[3];
            }
            black_box(sum)
        })
    });
    g.bench_function("omega_torque_induced_x4", |b| {
        b.iter(|| {
            let mut warm = [None; 4];
            let mut sum = 0.0;
            for (t, vp, vq) in &inputs {
                let (w, q, v) = kernel.omega_torque_induced_x4(*t, *vp, *vq, warm);
                warm = v.map(Some);
                sum += w[0] + q[1] + v[2];
            }
            black_box(sum)
        })
    });
    g.finish();
}

fn sampling(c: &mut Criterion) {
    let wps: Vec<[f64; 3]> = (0..50)
        .map(|i| {
            let x = if (i / 5) % 2 == 0 { i % 5 } else { 4 - i % 5 } as f64;
            [40.0 * x, 25.0 * (i / 5) as f64, 10.0 + 2.0 * (i % 3) as f64]
        })
        .collect();
    let times = allocate_times(&wps, 8.0, 4.0).expect("valid waypoints");
    let traj = min_snap(&wps, &times).expect("solves");
    let n = traj.sample(0.01).len();
    let mut g = c.benchmark_group("kernels/trajectory");
    g.throughput(Throughput::Elements(n as u64));
    g.bench_function("sample_50_waypoints_100_hz", |b| {
        b.iter(|| black_box(traj.sample(0.01)))
    });
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().without_plots().sample_size(20);
    targets = rotor, sampling
}
criterion_main!(benches);
