//! What limits the NeuroBEM rotor-speed accuracy: time alignment of the measured rotor
//! speeds against the logged accelerations, and smoothing of the logged accelerations.
//!
//! `cargo run --release -p sortie-validate --features research --example neurobem_alignment`
//!
//! Uses the vehicle file `missions/vehicles/neurobem-quad.toml` as is and prints, per
//! segment, the held-out-half `rotor_speed_rmse_rel` for lags of the measured speeds and
//! for centred moving averages of the logged accelerations (linear and angular).

mod common;

use sortie_logs::neurobem::{segment_file, NeuroBemLog, STORED_SEGMENTS as SEGMENTS};
use sortie_validate::rotor_speeds::{metrics_rows, validate_log_rows};

/// Centred moving average of width 2h+1 (shrinking at the ends).
fn smooth(x: &[[f64; 3]], h: usize) -> Vec<[f64; 3]> {
    if h == 0 {
        return x.to_vec();
    }
    let n = x.len();
    (0..n)
        .map(|i| {
            let (a, b) = (i.saturating_sub(h), (i + h + 1).min(n));
            let mut s = [0.0; 3];
            for r in &x[a..b] {
                for k in 0..3 {
                    s[k] += r[k];
                }
            }
            s.map(|v| v / (b - a) as f64)
        })
        .collect()
}

/// The log with the measured speeds moved by `lag` rows (row i compared with i + lag).
fn shifted(log: &NeuroBemLog, lag: isize) -> NeuroBemLog {
    let mut l = log.clone();
    let n = log.len() as isize;
    for i in 0..n {
        let j = (i + lag).clamp(0, n - 1);
        l.mot_rad_s[i as usize] = log.mot_rad_s[j as usize];
    }
    l
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let Some((dir, model)) = common::neurobem_study()? else {
        return Ok(());
    };
    for (seg, _) in SEGMENTS {
        let log = NeuroBemLog::read(segment_file(&dir, seg))?;
        let n = log.len();
        let held = n / 2 + 50..n - 50;
        let e = |l: &NeuroBemLog| -> Result<f64, Box<dyn std::error::Error>> {
            Ok(metrics_rows(l, &model, held.clone())?.rotor_speed_rmse_rel)
        };
        let mut line = format!("{seg} dt {:.4} s | base {:.4} | lag", log.dt, e(&log)?);
        for lag in [-8, -4, -2, -1, 1, 2, 4, 8, 16] {
            line += &format!(" {lag}:{:.4}", e(&shifted(&log, lag))?);
        }
        line += " | smooth acc+angacc h";
        for h in [2, 5, 10, 20, 40] {
            let mut l = log.clone();
            l.acc_body = smooth(&log.acc_body, h);
            l.ang_acc = smooth(&log.ang_acc, h);
            line += &format!(" {h}:{:.4}", e(&l)?);
        }
        line += " | smooth angacc only h";
        for h in [5, 20] {
            let mut l = log.clone();
            l.ang_acc = smooth(&log.ang_acc, h);
            line += &format!(" {h}:{:.4}", e(&l)?);
        }
        // Split the held-out error into the collective mode (mean over the four rotors:
        // the thrust law) and the rest (differential: geometry, moment, yaw ratio), and
        // by flight speed.
        let v = validate_log_rows(&log, &model, held.clone())?;
        let (mut sc, mut sd, mut sm) = (0.0, 0.0, 0.0);
        let mut bins = [(0.0_f64, 0.0_f64, 0usize); 4];
        for (j, (p, m)) in v.predicted_rad_s.iter().zip(&v.measured_rad_s).enumerate() {
            let e: [f64; 4] = std::array::from_fn(|k| p[k] - m[k]);
            let c = e.iter().sum::<f64>() / 4.0;
            sc += 4.0 * c * c;
            sd += e.iter().map(|x| (x - c) * (x - c)).sum::<f64>();
            sm += m.iter().sum::<f64>();
            let vb = log.vel_body[held.start + j];
            let speed = (vb[0] * vb[0] + vb[1] * vb[1] + vb[2] * vb[2]).sqrt();
            let b = ((speed / 4.0) as usize).min(3);
            bins[b].0 += e.iter().map(|x| x * x).sum::<f64>();
            bins[b].1 += m.iter().sum::<f64>();
            bins[b].2 += 4;
        }
        let ns = 4.0 * v.predicted_rad_s.len() as f64;
        let mean = sm / ns;
        line += &format!(
            " | collective {:.4} differential {:.4} | by speed 0-4/4-8/8-12/12+ m/s:",
            (sc / ns).sqrt() / mean,
            (sd / ns).sqrt() / mean
        );
        for (sq, ms, n) in bins {
            if n > 0 {
                line += &format!(
                    " {:.4}({})",
                    (sq / n as f64).sqrt() / (ms / n as f64),
                    n / 4
                );
            } else {
                line += " -";
            }
        }
        println!("{line}");
    }
    Ok(())
}
