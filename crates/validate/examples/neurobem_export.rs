//! Per-row export of the six stored NeuroBEM segments for the nonlinear-residual study
//! (`studies/neurobem_nonlinear.py`, issue 4's rotor-speed bar).
//!
//! `cargo run --release -p sortie-validate --features research --example neurobem_export -- /tmp/nb/rows.csv`
//! (or `NB_EXPORT=/tmp/nb/rows.csv`). Never point it into the repository or the data
//! folder; the file is written to a temporary sibling and renamed into place.
//!
//! One CSV row per log row, in segment order, with:
//! - `seg` (index into `STORED_SEGMENTS`), `train` (1 on the first half by rows, the
//!   vehicle file's training rows: `Split::FirstFraction { 0.5 }`), `t_s`;
//! - features a wrench-based predictor may use — everything `sortie validate` and
//!   `sortie check` know before the rotors: body air velocity `vx vy vz` (m/s), required
//!   collective thrust `thrust_n` and rotor torques `tau_x tau_y tau_z` (N·m, after the
//!   vehicle file's aerodynamic moment), body rates `wx wy wz` (rad/s), angular
//!   acceleration `dwx dwy dwz` (rad/s²), body specific force `ax ay az` (m/s²), the
//!   world up axis in the body frame `upx upy upz` (tilt: `upz` = cos of the tilt angle),
//!   height `z_m`, and each hub's air velocity along and across the disk `vperp_1..4`,
//!   `vpar_1..4` (m/s, `v + ω × r_i`, the rotor model's inputs);
//! - `vbat_v`: the logged battery voltage, a diagnostic only (not a planning input);
//! - `pred_1..4`: the vehicle file's predicted rotor speeds (rad/s, `validate_log`);
//! - `meas_1..4`: the measured rotor speeds (rad/s), the target only.
//!
//! Not exported: anything derived from the measured speeds (NeuroBEM's residual
//! columns) and the measured rotor accelerations. Rotor order 1 BR, 2 FR, 3 BL, 4 FL.
//!
//! Prints the vehicle file's `rotor_speed_rmse_rel` of each segment's held-out half
//! recomputed from the exported columns (the README table: 4.03 5.35 6.13 1.47 3.35 6.60).

mod common;

use std::fmt::Write as _;
use std::path::PathBuf;

use sortie_logs::neurobem::{segment_file, NeuroBemLog, STORED_SEGMENTS as SEGMENTS};
use sortie_validate::rotor_speeds::{residual_inputs, validate_log, Split};

const HEADER: &str = "seg,train,t_s,vx,vy,vz,thrust_n,tau_x,tau_y,tau_z,wx,wy,wz,dwx,dwy,dwz,\
ax,ay,az,upx,upy,upz,z_m,vperp_1,vperp_2,vperp_3,vperp_4,vpar_1,vpar_2,vpar_3,vpar_4,\
vbat_v,pred_1,pred_2,pred_3,pred_4,meas_1,meas_2,meas_3,meas_4";

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out: PathBuf = match std::env::args()
        .nth(1)
        .or_else(|| std::env::var("NB_EXPORT").ok())
    {
        Some(p) => PathBuf::from(p),
        None => {
            eprintln!("usage: neurobem_export OUT.csv (or NB_EXPORT=OUT.csv)");
            std::process::exit(2);
        }
    };
    let Some((dir, model)) = common::neurobem_study()? else {
        return Ok(());
    };
    let split = Split::FirstFraction {
        train_fraction: 0.5,
    };
    let mut text = String::from(HEADER);
    text.push('\n');
    // [seg] = (Σ e², Σ Ω, n) over the held-out half, for the check.
    let mut held = [[0.0_f64; 3]; 6];
    let mut n_rows = 0usize;
    for (si, (seg, _)) in SEGMENTS.iter().enumerate() {
        let log = NeuroBemLog::read(segment_file(&dir, seg))?;
        let (tr, _) = split.ranges(si, log.len())?;
        let val = validate_log(&log, &model)?;
        for i in 0..log.len() {
            let pred = val.predicted_rad_s[i];
            // The residual's first 28 inputs (vx … vpar_4), as `sortie validate` computes
            // them; `pred_1..4` follow `vbat_v`, and the fitting script derives |v|,
            // v_x·v_y and the predicted modes itself.
            let x = residual_inputs(&log, &model, i, &pred)?;
            let mut vals: Vec<f64> = vec![log.t[i]];
            vals.extend_from_slice(&x[..28]);
            vals.push(log.vbat_v[i]);
            let meas = log.mot_rad_s[i];
            vals.extend(pred);
            vals.extend(meas);
            if let Some(bad) = vals.iter().position(|x| !x.is_finite()) {
                return Err(format!(
                    "{}: row {}: column {} is not finite",
                    log.source.display(),
                    i + 1,
                    HEADER.split(',').nth(bad + 2).unwrap_or("?")
                )
                .into());
            }
            let train = tr.contains(&i);
            write!(text, "{si},{}", u8::from(train))?;
            for x in &vals {
                write!(text, ",{x}")?;
            }
            text.push('\n');
            if !train {
                for k in 0..4 {
                    held[si][0] += (meas[k] - pred[k]).powi(2);
                    held[si][1] += meas[k];
                    held[si][2] += 1.0;
                }
            }
            n_rows += 1;
        }
    }
    if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)?;
    }
    let tmp = out.with_extension("csv.tmp");
    std::fs::write(&tmp, text)?;
    std::fs::rename(&tmp, &out)?;
    let per: Vec<String> = held
        .iter()
        .map(|q| format!("{:.2}", 100.0 * (q[0] / q[2]).sqrt() / (q[1] / q[2])))
        .collect();
    println!(
        "wrote {} ({n_rows} rows); vehicle file held-out rotor_speed_rmse_rel %: {}",
        out.display(),
        per.join(" ")
    );
    Ok(())
}
