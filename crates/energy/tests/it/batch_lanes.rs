//! `run_batch` runs quadrotor jobs four at a time in lockstep SIMD lanes. Each run's
//! summary must be bit-for-bit the one `run` gives for that input alone, whatever the
//! mix of lengths, stop reasons, lap repeats, vehicles, battery models and thread
//! counts (compared through `Debug`, which prints every `f64` exactly and tells −0 from
//! +0).

use crate::common;

use common::*;
use proptest::prelude::*;
use sortie_energy::*;

/// The shipped planning default, read like `examples/steps.rs` does (the electrical
/// tables only): its measured OCV table is on a grid, the lanes' table kernel.
fn shipped(name: &str) -> Powertrain {
    let p = format!(
        "{}/../../missions/vehicles/{name}",
        env!("CARGO_MANIFEST_DIR")
    );
    let text = std::fs::read_to_string(&p).expect("shipped vehicle file");
    let t: toml::Table = toml::from_str(&text).expect("valid TOML");
    let part = |k: &str| t.get(k).cloned().expect("electrical table");
    let battery: BatteryConfig = part("battery").try_into().expect("battery");
    let motor: MotorConfig = part("motor").try_into().expect("motor");
    let esc: EscConfig = part("esc").try_into().expect("esc");
    let loads: LoadsConfig = t
        .get("loads")
        .cloned()
        .map(|v| v.try_into().expect("loads"))
        .unwrap_or_default();
    let rotors = t.get("rotors").and_then(|v| v.as_integer()).unwrap_or(4) as usize;
    Powertrain::from_config(rotors, &battery, &motor, &esc, &loads).expect("valid vehicle")
}

/// A uniform 11-knot PCHIP table (a grid table) at pack level.
fn grid_table_ocv() -> OcvConfig {
    OcvConfig::Table {
        level: Level::Pack,
        soc: (0..=10).map(|i| i as f64 / 10.0).collect(),
        v: vec![
            12.0, 13.6, 14.2, 14.6, 14.9, 15.2, 15.5, 15.8, 16.1, 16.45, 16.8,
        ],
        interpolation: ocv::Interpolation::Pchip,
        allow_non_monotone: false,
    }
}

/// A table off any grid (the scalar path).
fn search_table_ocv() -> OcvConfig {
    OcvConfig::Table {
        level: Level::Pack,
        soc: vec![0.0, 0.137, 0.52, 1.0],
        v: vec![12.0, 14.1, 15.3, 16.8],
        interpolation: ocv::Interpolation::Pchip,
        allow_non_monotone: false,
    }
}

/// The bench's kind of load, scaled: speeds and torques changing every step, an
/// optional auxiliary current per step.
fn wavy(dt: f64, steps: usize, phase: f64, scale: f64, aux: bool) -> RotorInputs {
    let mut w = Vec::with_capacity(4 * steps);
    let mut q = Vec::with_capacity(4 * steps);
    for k in 0..steps {
        for r in 0..4 {
            let x = (k as f64 * 0.003 + r as f64 + phase).sin();
            w.push(scale.sqrt() * (1150.0 + 150.0 * x));
            q.push(scale * (0.021 + 0.004 * x));
        }
    }
    let aux = aux.then(|| (0..steps).map(|k| 0.5 + 0.25 * (k % 7) as f64).collect());
    RotorInputs::new(dt, 4, w, q, aux).unwrap()
}

fn opts(pt: &Powertrain, model: BatteryModel) -> RunOptions {
    RunOptions {
        v_cutoff_v: None,
        ..RunOptions::for_vehicle(pt, model)
    }
}

/// Runs `jobs` through `run_batch` on pools of 1 and 2 threads and checks every result
/// against `run` of that job alone, bit for bit. Returns the end reasons seen.
fn check_all(jobs: &[Job<'_>]) -> Vec<Option<EndReason>> {
    let alone: Vec<String> = jobs
        .iter()
        .map(|j| format!("{:?}", run(j.powertrain, j.inputs, &j.options, &mut ())))
        .collect();
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let batch = pool.install(|| run_batch(jobs));
        assert_eq!(batch.len(), jobs.len());
        for (i, (b, a)) in batch.iter().zip(&alone).enumerate() {
            assert_eq!(&format!("{b:?}"), a, "job {i} on {threads} thread(s)");
        }
    }
    jobs.iter()
        .map(|j| {
            run(j.powertrain, j.inputs, &j.options, &mut ())
                .ok()
                .map(|s| s.end_reason)
        })
        .collect()
}

#[test]
fn every_run_of_a_mixed_batch_is_bit_identical_to_running_it_alone() {
    let quad = shipped("quad-4s2p.toml"); // measured OCV on a grid
    let paper = shipped("paper-quad.toml"); // Table I polynomial
    let grid = powertrain(grid_table_ocv());
    let linear = powertrain(linear_ocv());
    let search = powertrain(search_table_ocv());
    let hexa = Powertrain::from_config(
        6,
        &battery_cfg(linear_ocv()),
        &motor_cfg(),
        &esc_cfg(),
        &LoadsConfig::default(),
    )
    .unwrap();
    let dt = 0.0025;
    // Lengths around the block size (32) and lap wraps inside blocks.
    let lens = [1usize, 2, 5, 31, 32, 33, 63, 64, 65, 97, 500, 1500];
    let ins: Vec<RotorInputs> = lens
        .iter()
        .enumerate()
        .map(|(i, &n)| wavy(dt, n, i as f64 * 0.37, 0.8 + 0.15 * i as f64, i % 3 == 1))
        .collect();
    let heavy = wavy(dt, 40, 0.3, 6.0, true);
    let collapse = aux_only(0.01, vec![2000.0; 10]);
    let idle = aux_only(dt, vec![0.0; 45]);
    let hexa_in = RotorInputs::new(dt, 6, vec![1100.0; 6 * 50], vec![0.02; 6 * 50], None).unwrap();

    let mut jobs: Vec<Job> = Vec::new();
    for (v, pt) in [&quad, &paper, &grid, &linear, &search].iter().enumerate() {
        for model in [BatteryModel::Thevenin, BatteryModel::Constant] {
            for (i, inp) in ins.iter().enumerate() {
                let mut o = opts(pt, model);
                match (i + v) % 6 {
                    // Single pass to the end of the inputs.
                    0 | 1 => {}
                    // Laps to a time limit (not a multiple of the lap).
                    2 => {
                        o.repeat = true;
                        o.max_time_s = Some(dt * (3.0 * inp.len() as f64 + 7.0));
                    }
                    // Laps to the SoC floor.
                    3 => {
                        o.repeat = true;
                        o.soc_min = 0.995 - 0.001 * i as f64;
                    }
                    // Laps to a voltage cut-off (Thévenin sags; constant never cuts).
                    4 => {
                        o.repeat = true;
                        o.v_cutoff_v = Some(pt.battery.initial_state(model, 1.0).v_b - 0.4);
                        o.max_time_s = Some(30.0);
                    }
                    _ => {
                        o.max_time_s = Some(dt * (inp.len() as f64 / 2.0).ceil());
                    }
                }
                jobs.push(Job {
                    powertrain: pt,
                    inputs: inp,
                    options: o,
                });
            }
            jobs.push(Job {
                powertrain: pt,
                inputs: &heavy,
                options: RunOptions {
                    repeat: true,
                    soc_min: 0.9,
                    ..opts(pt, model)
                },
            });
            jobs.push(Job {
                powertrain: pt,
                inputs: &idle,
                options: RunOptions {
                    repeat: true,
                    ..opts(pt, model)
                },
            });
        }
    }
    jobs.push(Job {
        powertrain: &linear,
        inputs: &collapse,
        options: opts(&linear, BatteryModel::Thevenin),
    });
    // The scalar path inside the same batch: six rotors, and refusals.
    jobs.push(Job {
        powertrain: &hexa,
        inputs: &hexa_in,
        options: opts(&hexa, BatteryModel::Thevenin),
    });
    jobs.push(Job {
        powertrain: &quad,
        inputs: &hexa_in,
        options: opts(&quad, BatteryModel::Thevenin),
    });
    jobs.push(Job {
        powertrain: &quad,
        inputs: &ins[3],
        options: RunOptions {
            soc_min: 1.0,
            ..opts(&quad, BatteryModel::Thevenin)
        },
    });
    let ends = check_all(&jobs);
    // The batch covers every way a run can end, and the refusals.
    for e in [
        EndReason::SocFloor,
        EndReason::VoltageCutoff,
        EndReason::VoltageCollapse,
        EndReason::InputsExhausted,
        EndReason::TimeLimit,
        EndReason::NoDischarge,
    ] {
        assert!(ends.contains(&Some(e)), "no run ended with {e:?}");
    }
    assert_eq!(ends.iter().filter(|e| e.is_none()).count(), 2);
    // And runs of every lane class are long enough to fill many blocks.
    assert!(jobs.len() > 100);
}

#[test]
fn a_full_batch_of_bench_like_runs_matches_and_keeps_its_order() {
    let quad = shipped("quad-4s2p.toml");
    let ins: Vec<RotorInputs> = (0..9)
        .map(|j| wavy(0.0025, 3000 + 17 * j, j as f64 * 0.1, 1.0, false))
        .collect();
    let jobs: Vec<Job> = ins
        .iter()
        .map(|i| Job {
            powertrain: &quad,
            inputs: i,
            options: opts(&quad, BatteryModel::Thevenin),
        })
        .collect();
    check_all(&jobs);
    // Independent check of the order: the steps are the input lengths.
    for (j, r) in run_batch(&jobs).into_iter().enumerate() {
        assert_eq!(r.unwrap().steps, 3000 + 17 * j as u64);
    }
}

#[derive(Debug, Clone)]
struct Spec {
    vehicle: usize,
    constant: bool,
    len: usize,
    phase: f64,
    scale: f64,
    aux: bool,
    repeat: bool,
    soc_min: f64,
    cutoff_drop: Option<f64>,
    max_time_steps: Option<u32>,
}

fn spec() -> impl Strategy<Value = Spec> {
    (
        (
            0usize..4,
            any::<bool>(),
            1usize..150,
            0.0..6.3f64,
            0.1..4.0f64,
        ),
        (
            any::<bool>(),
            any::<bool>(),
            prop_oneof![Just(0.0), 0.9..0.9999f64],
            prop::option::of(0.05..1.5f64),
            prop::option::of(1u32..700),
        ),
    )
        .prop_map(
            |(
                (vehicle, constant, len, phase, scale),
                (aux, repeat, soc_min, cutoff_drop, max_time_steps),
            )| Spec {
                vehicle,
                constant,
                len,
                phase,
                scale,
                aux,
                repeat,
                soc_min,
                cutoff_drop,
                max_time_steps,
            },
        )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]
    #[test]
    fn random_batches_are_bit_identical_to_single_runs(specs in prop::collection::vec(spec(), 1..14)) {
        let pts = [
            powertrain(table_i_ocv()),
            powertrain(grid_table_ocv()),
            powertrain(linear_ocv()),
            powertrain(search_table_ocv()),
        ];
        let dt = 0.0025;
        let ins: Vec<RotorInputs> = specs
            .iter()
            .map(|s| wavy(dt, s.len, s.phase, s.scale, s.aux))
            .collect();
        let jobs: Vec<Job> = specs
            .iter()
            .zip(&ins)
            .map(|(s, i)| {
                let pt = &pts[s.vehicle];
                let model = if s.constant { BatteryModel::Constant } else { BatteryModel::Thevenin };
                let mut o = opts(pt, model);
                o.repeat = s.repeat;
                o.soc_min = s.soc_min;
                o.v_cutoff_v = s.cutoff_drop.map(|d| pt.battery.initial_state(model, 1.0).v_b - d);
                // A repeating run always has a bound: its own limit or 2000 steps.
                o.max_time_s = s
                    .max_time_steps
                    .map(|n| n as f64 * dt)
                    .or(s.repeat.then_some(2000.0 * dt));
                Job { powertrain: pt, inputs: i, options: o }
            })
            .collect();
        check_all(&jobs);
    }
}
