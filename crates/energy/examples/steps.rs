//! Times the quadrotor step on the benchmark's synthetic 400 Hz load (the same inputs as
//! `benches/energy.rs`), for wall-clock checks and for `valgrind --tool=callgrind`
//! instruction counts, which stay repeatable on a loaded machine:
//!
//! ```text
//! cargo build --release -p sortie-energy --features research --example steps
//! target/release/examples/steps [--vehicle FILE] [--constant] [--steps N] [--reps R] [--batch J]
//! ```
//!
//! Default: `missions/vehicles/quad-4s2p.toml`, Thévenin, one single-pass run over
//! 200 000 input rows (no repeat, no voltage cut-off), like `single_run` in the bench.
//! `--batch J` runs J such jobs (input phases 0, 0.1, 0.2, … as in the bench's batch)
//! through `run_batch` on a one-thread pool (the lockstep lanes) and reports steps per
//! second of the core; `--pair` is `--batch 2`. Instructions per run-step under
//! callgrind: (Ir of `run_batch`'s callees) / (J·N).
use sortie_energy::*;

#[derive(serde::Deserialize)]
struct VehicleFile {
    rotors: usize,
    battery: BatteryConfig,
    motor: MotorConfig,
    esc: EscConfig,
    #[serde(default)]
    loads: LoadsConfig,
}

fn load(path: &str) -> Powertrain {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let table: toml::Table = toml::from_str(&text).unwrap_or_else(|e| panic!("{path}: {e}"));
    let keep = ["rotors", "battery", "motor", "esc", "loads"];
    let table: toml::Table = table
        .into_iter()
        .filter(|(k, _)| keep.contains(&k.as_str()))
        .collect();
    let v: VehicleFile = table.try_into().unwrap_or_else(|e| panic!("{path}: {e}"));
    Powertrain::from_config(v.rotors, &v.battery, &v.motor, &v.esc, &v.loads)
        .unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// The bench's load: speeds and torques around hover, changing every step.
fn inputs(steps: usize, phase: f64) -> RotorInputs {
    let mut w = Vec::with_capacity(4 * steps);
    let mut q = Vec::with_capacity(4 * steps);
    for k in 0..steps {
        for r in 0..4 {
            let x = (k as f64 * 0.003 + r as f64 + phase).sin();
            w.push(1150.0 + 150.0 * x);
            q.push(0.021 + 0.004 * x);
        }
    }
    RotorInputs::new(0.0025, 4, w, q, None).unwrap()
}

fn main() {
    let mut vehicle = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../missions/vehicles/quad-4s2p.toml"
    )
    .to_string();
    let (mut model, mut steps, mut reps, mut batch) = (BatteryModel::Thevenin, 200_000, 1, 0);
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut val = || args.next().expect("a value after the flag");
        match a.as_str() {
            "--vehicle" => vehicle = val(),
            "--constant" => model = BatteryModel::Constant,
            "--steps" => steps = val().parse().expect("--steps N"),
            "--reps" => reps = val().parse().expect("--reps R"),
            "--pair" => batch = 2,
            "--batch" => batch = val().parse().expect("--batch J"),
            other => panic!("unknown argument {other}"),
        }
    }
    let pt = load(&vehicle);
    let mut opts = RunOptions::for_vehicle(&pt, model);
    opts.v_cutoff_v = None;
    let ins: Vec<RotorInputs> = (0..batch.max(1))
        .map(|j| inputs(steps, j as f64 * 0.1))
        .collect();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("a one-thread pool");
    let jobs: Vec<Job> = ins
        .iter()
        .map(|i| Job {
            powertrain: &pt,
            inputs: i,
            options: opts,
        })
        .collect();
    let t0 = std::time::Instant::now();
    let mut total = 0u64;
    let mut last = None;
    for _ in 0..reps {
        if batch > 0 {
            for s in pool.install(|| run_batch(&jobs)) {
                let s = s.unwrap();
                total += s.steps;
                last = Some(s);
            }
        } else {
            let s = run(&pt, &ins[0], &opts, &mut ()).unwrap();
            total += s.steps;
            last = Some(s);
        }
    }
    let dt = t0.elapsed().as_secs_f64();
    let s = last.expect("at least one run");
    println!(
        "{total} steps in {dt:.3} s: {:.1} M steps/s (last run: {} steps, {:?}, energy {:.6} Wh)",
        total as f64 / dt / 1e6,
        s.steps,
        s.end_reason,
        s.energy_wh
    );
}
