//! Study: the NeuroBEM fit refined by Gauss–Newton on the rotor-speed residual.
//!
//! `cargo run --release -p sortie-validate --features research --example neurobem_gauss_newton [ITER]`

use std::path::{Path, PathBuf};

use sortie_dynamics::mixer::NEUROBEM_SPIN;
use sortie_dynamics::rotor::RotorModel;
use sortie_logs::neurobem::{segment_file, NeuroBemLog, STORED_SEGMENTS as SEGMENTS};
use sortie_logs::{apc::PropTable, data_dir};
use sortie_planner::vehicle::FlightVehicle;
use sortie_validate::rotor_speeds::{fit, FitOptions, MomentTerms, Split, ValidationModel};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let dir: PathBuf = data_dir(&root);
    let seg_dir = dir.join("neurobem_segments");
    if !seg_dir.is_dir() {
        println!("SKIP: {} not found", seg_dir.display());
        return Ok(());
    }
    let iters: usize = std::env::args()
        .nth(1)
        .map(|a| a.parse())
        .transpose()?
        .unwrap_or(8);
    let logs: Vec<NeuroBemLog> = SEGMENTS
        .iter()
        .map(|(s, _)| NeuroBemLog::read(segment_file(&seg_dir, s)))
        .collect::<Result<_, _>>()?;
    let refs: Vec<&NeuroBemLog> = logs.iter().collect();
    let table = PropTable::read(dir.join("apc_propellers/PER3_5x37E-3.dat"))?;
    let rho = 1.225;
    let (rotor, _) = RotorModel::calibrate(
        &table.static_curve().rotor_points(),
        table.diameter_m(),
        rho,
        [0.3, 8.0],
    )?;
    let c_apc = rotor.torque_to_thrust_m(1.84, rho)?;
    let vehicle = FlightVehicle::load(&root.join("missions/vehicles/neurobem-quad.toml"))?;
    let d = 0.125 * std::f64::consts::FRAC_1_SQRT_2;
    let base = ValidationModel::neurobem(
        rotor,
        [d, d],
        NEUROBEM_SPIN,
        c_apc,
        vehicle.airframe.drag,
        rho,
    )?;
    for it in [0, iters] {
        let opts = FitOptions {
            moment_terms: MomentTerms::ALL,
            speed_gauss_newton_iterations: it,
            ..FitOptions::default()
        };
        let t0 = std::time::Instant::now();
        let r = fit(
            &refs,
            &base,
            Split::FirstFraction {
                train_fraction: 0.5,
            },
            &opts,
        )?;
        let per: Vec<String> = r
            .per_log
            .iter()
            .map(|l| {
                format!(
                    "{:.2}/{:.2}",
                    100.0 * l.train.map_or(f64::NAN, |m| m.rotor_speed_rmse_rel),
                    100.0 * l.heldout.map_or(f64::NAN, |m| m.rotor_speed_rmse_rel)
                )
            })
            .collect();
        println!(
            "GN {it}: train {:.2} % held-out {:.2} % | per segment train/held-out {} | history {:.2?} | {:.1} s",
            100.0 * r.train.rotor_speed_rmse_rel,
            100.0 * r.heldout.rotor_speed_rmse_rel,
            per.join(" "),
            r.gauss_newton_rmse_rad_s,
            t0.elapsed().as_secs_f64()
        );
        println!(
            "  C_T0 {:.5} k_J {:.4} k_mu {:.4} xy {:.4?} c {:.5}",
            r.thrust_coefficient,
            r.inflow.ct_per_j,
            r.inflow.ct_per_mu2,
            r.rotor_xy_m,
            r.torque_to_thrust_m
        );
    }
    Ok(())
}
