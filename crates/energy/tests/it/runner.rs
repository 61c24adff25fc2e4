//! `Runner`, the run fed its rows in pieces, is `run` over all the rows: for random
//! splits (pieces of any length, including empty ones and pieces that end inside a
//! 32-step block), every end reason a fed run can have, both battery models, grid and
//! polynomial OCV, 4 and 5 rotors, the summary and the whole trace are the same bits
//! (compared through `Debug`), with the step-by-step `Trace` and with `ScalarTrace`.
//! It refuses what `RotorInputs::new` and `run` refuse, with the same messages.

use crate::common;

use common::*;
use sortie_energy::*;

/// Speeds and torques for `rotors` rotors and `steps` steps, no two rows alike; the
/// torque of step k is scaled by `load`·(1 + `ramp`·k).
fn varying(rotors: usize, steps: usize, (load, ramp): (f64, f64)) -> (Vec<f64>, Vec<f64>) {
    let mut omega = Vec::with_capacity(rotors * steps);
    let mut torque = Vec::with_capacity(rotors * steps);
    for k in 0..steps {
        for i in 0..rotors {
            let x = (k as f64 * 0.011 + i as f64 * 0.9).sin();
            omega.push(900.0 + 150.0 * x);
            torque.push(load * (1.0 + ramp * k as f64) * (0.045 + 0.01 * x * x));
        }
    }
    (omega, torque)
}

/// A deterministic pseudo-random sequence (xorshift64*).
struct Rng(u64);

impl Rng {
    fn below(&mut self, n: usize) -> usize {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 33) as usize % n
    }
}

/// Splits `0..rows` into pieces: random lengths up to `max` (0 allowed).
fn split(rng: &mut Rng, rows: usize, max: usize) -> Vec<std::ops::Range<usize>> {
    let mut out = Vec::new();
    let mut a = 0;
    while a < rows {
        let b = (a + rng.below(max + 1)).min(rows);
        out.push(a..b);
        a = b;
    }
    out
}

fn powertrain_n(rotors: usize, ocv: OcvConfig) -> Powertrain {
    Powertrain::from_config(
        rotors,
        &battery_cfg(ocv),
        &motor_cfg(),
        &esc_cfg(),
        &LoadsConfig::default(),
    )
    .unwrap()
}

/// `run` over all rows against a `Runner` fed `pieces`, with observer `O`: the Debug
/// text of (summary, observer's trace).
fn both<O: Observer + Send, F: Fn() -> O, G: Fn(&O) -> String>(
    pt: &Powertrain,
    rotors: usize,
    (w, q): (&[f64], &[f64]),
    opts: &RunOptions,
    pieces: &[std::ops::Range<usize>],
    make: F,
    show: G,
) -> (String, String) {
    let inputs = RotorInputs::new(0.01, rotors, w.to_vec(), q.to_vec(), None).unwrap();
    let mut o = make();
    let s = run(pt, &inputs, opts, &mut o);
    let whole = format!("{s:?} {}", show(&o));
    let mut runner = Runner::new(pt, 0.01, rotors, w.len() / rotors, opts, make()).unwrap();
    for p in pieces {
        let (a, b) = (p.start * rotors, p.end * rotors);
        runner.feed(&w[a..b], &q[a..b]).unwrap();
    }
    assert!(runner.ended());
    let (s, o) = runner.finish().unwrap();
    let fed = format!("{:?} {}", Ok::<_, InputError>(s), show(&o));
    (whole, fed)
}

#[test]
fn fed_in_random_pieces_is_one_run_for_every_end_reason() {
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
    let steps = 3000;
    let mut reasons = std::collections::BTreeSet::new();
    for (rotors, ocv) in [(4, table_i_ocv()), (4, linear_ocv()), (5, linear_ocv())] {
        let pt = powertrain_n(rotors, ocv);
        for model in [BatteryModel::Thevenin, BatteryModel::Constant] {
            let base = RunOptions::for_vehicle(&pt, model);
            // (options, torque scale and ramp): inputs exhausted, time limit, SoC
            // floor, the cut-off, a voltage collapse (Thévenin: the demanded power
            // grows past what the pack can deliver).
            let cases = [
                (base, (1.0, 0.0)),
                (
                    RunOptions {
                        max_time_s: Some(17.37),
                        ..base
                    },
                    (1.0, 0.0),
                ),
                (
                    RunOptions {
                        soc_min: 0.9995,
                        ..base
                    },
                    (1.0, 0.0),
                ),
                (
                    RunOptions {
                        v_cutoff_v: Some(15.9),
                        ..base
                    },
                    (1.6, 0.0),
                ),
                (base, (1.0, 0.2)),
            ];
            for (opts, load) in cases {
                let (w, q) = varying(rotors, steps, load);
                for max in [1, 31, 33, 64, 700, 5000] {
                    let pieces = split(&mut rng, steps, max);
                    let (whole, fed) =
                        both(&pt, rotors, (&w, &q), &opts, &pieces, Trace::default, |t| {
                            format!("{t:?}")
                        });
                    assert_eq!(whole, fed, "{model:?} {opts:?} pieces ≤ {max}");
                    let inputs =
                        RotorInputs::new(0.01, rotors, w.clone(), q.clone(), None).unwrap();
                    let mut t = Trace::default();
                    let s = run(&pt, &inputs, &opts, &mut ScalarTrace(&mut t)).unwrap();
                    let mut t2 = Trace::default();
                    let mut runner =
                        Runner::new(&pt, 0.01, rotors, steps, &opts, ScalarTrace(&mut t2)).unwrap();
                    for p in &pieces {
                        let (a, b) = (p.start * rotors, p.end * rotors);
                        runner.feed(&w[a..b], &q[a..b]).unwrap();
                    }
                    let (s2, _) = runner.finish().unwrap();
                    assert_eq!(format!("{s:?} {t:?}"), format!("{s2:?} {t2:?}"));
                    reasons.insert(s.end_reason.name());
                }
            }
        }
    }
    assert_eq!(
        reasons.into_iter().collect::<Vec<_>>(),
        [
            "inputs_exhausted",
            "soc_floor",
            "time_limit",
            "voltage_collapse",
            "voltage_cutoff"
        ]
    );
}

#[test]
fn refuses_what_run_and_the_inputs_refuse() {
    let pt = powertrain(linear_ocv());
    let opts = RunOptions::for_vehicle(&pt, BatteryModel::Thevenin);
    let (w, q) = varying(4, 200, (1.0, 0.0));
    // Bad values in any piece: the error RotorInputs::new gives for the whole series.
    for bad in [f64::NAN, f64::INFINITY, -1.0] {
        for (j, torque) in [(0, false), (333, true), (799, false)] {
            let (mut w, mut q) = (w.clone(), q.clone());
            if torque {
                q[j] = bad;
            } else {
                w[j] = bad;
            }
            let want = RotorInputs::new(0.01, 4, w.clone(), q.clone(), None)
                .unwrap_err()
                .to_string();
            let mut runner = Runner::new(&pt, 0.01, 4, 200, &opts, ()).unwrap();
            let mut got = None;
            for p in [0..37, 37..100, 100..200] {
                if let Err(e) = runner.feed(&w[p.start * 4..p.end * 4], &q[p.start * 4..p.end * 4])
                {
                    got = Some(e.to_string());
                    break;
                }
            }
            assert_eq!(got.as_deref(), Some(want.as_str()));
            // Not all rows were stepped: no summary.
            assert!(runner.finish().is_err());
        }
    }
    // What run refuses of the options and the vehicle, with run's messages.
    let inputs = RotorInputs::new(0.01, 4, w.clone(), q.clone(), None).unwrap();
    for o in [
        RunOptions {
            soc_initial: 1.5,
            ..opts
        },
        RunOptions {
            soc_min: 1.0,
            ..opts
        },
        RunOptions {
            v_cutoff_v: Some(f64::NAN),
            ..opts
        },
    ] {
        let want = run(&pt, &inputs, &o, &mut ()).unwrap_err().to_string();
        let got = Runner::new(&pt, 0.01, 4, 200, &o, ())
            .unwrap_err()
            .to_string();
        assert_eq!(got, want);
    }
    let pt6 = powertrain_n(6, linear_ocv());
    let want = run(&pt6, &inputs, &opts, &mut ()).unwrap_err().to_string();
    assert_eq!(
        Runner::new(&pt6, 0.01, 4, 200, &opts, ())
            .unwrap_err()
            .to_string(),
        want
    );
    for (dt, rows) in [(0.0, 200), (f64::NAN, 200), (0.01, 0)] {
        let want = RotorInputs::new(dt, 4, vec![1.0; rows * 4], vec![0.0; rows * 4], None)
            .unwrap_err()
            .to_string();
        assert_eq!(
            Runner::new(&pt, dt, 4, rows, &opts, ())
                .unwrap_err()
                .to_string(),
            want
        );
    }
    // A repeating run cannot be fed.
    let e = Runner::new(
        &pt,
        0.01,
        4,
        200,
        &RunOptions {
            repeat: true,
            ..opts
        },
        (),
    )
    .unwrap_err();
    assert!(
        matches!(
            e,
            InputError::Option {
                field: "repeat",
                ..
            }
        ),
        "{e}"
    );
    // Lengths: partial rows, unequal columns, more rows than announced.
    let mut runner = Runner::new(&pt, 0.01, 4, 200, &opts, ()).unwrap();
    assert!(runner.feed(&w[..6], &q[..6]).is_err());
    assert!(runner.feed(&w[..8], &q[..4]).is_err());
    runner.feed(&w, &q).unwrap();
    assert!(runner.feed(&w[..4], &q[..4]).is_err());
    let (s, ()) = runner.finish().unwrap();
    assert_eq!(s, run(&pt, &inputs, &opts, &mut ()).unwrap());
}
