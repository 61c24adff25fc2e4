//! Quick timing of minimum-snap generation (no criterion):
//! `cargo run -p sortie-trajectory --release --features research --example traj_timing`.

use sortie_trajectory::{allocate_times, fit_to_limits, min_snap, FitOptions, PathGrid};
use std::hint::black_box;
use std::time::Instant;

fn mission(n: usize) -> Vec<[f64; 3]> {
    (0..n)
        .map(|k| {
            let x = k as f64;
            [
                40.0 * x + 15.0 * (0.7 * x).sin(),
                25.0 * (0.31 * x).cos() * x,
                30.0 + 10.0 * (0.5 * x).sin(),
            ]
        })
        .collect()
}

fn time_it<F: FnMut()>(label: &str, reps: usize, mut f: F) {
    f(); // warm-up
    let start = Instant::now();
    for _ in 0..reps {
        f();
    }
    let per = start.elapsed().as_secs_f64() / reps as f64;
    println!("{label:<44} {:>10.1} µs", per * 1e6);
}

fn main() {
    for &n in &[10usize, 50, 200] {
        let wps = mission(n);
        let times = match allocate_times(&wps, 12.0, 4.0) {
            Ok(t) => t,
            Err(e) => {
                eprintln!("allocation failed: {e}");
                return;
            }
        };
        time_it(&format!("min_snap, {n} waypoints"), 2000, || {
            black_box(min_snap(black_box(&wps), black_box(&times)).ok());
        });
        if n == 50 {
            let v = vec![12.0; n - 1];
            time_it("fit_to_limits (8 iterations), 50 waypoints", 20, || {
                black_box(fit_to_limits(&wps, &times, &v, 4.0, &FitOptions::default()).ok());
            });
            if let Ok(traj) = min_snap(&wps, &times) {
                time_it("eval ×10000, 50 waypoints", 100, || {
                    let d = traj.duration();
                    for k in 0..10_000 {
                        black_box(traj.eval(d * k as f64 / 10_000.0));
                    }
                });
                let n_samples = traj.sample(0.01).len();
                time_it(
                    &format!("sample(0.01 s), 50 wps, {n_samples} samples"),
                    100,
                    || {
                        black_box(traj.sample(0.01));
                    },
                );
                time_it("PathGrid::new(1000), 50 waypoints", 10, || {
                    black_box(PathGrid::new(&traj, 1000));
                });
            }
        }
    }
}
