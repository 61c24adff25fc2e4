//! Prints the route read off one Matrice 100 log and its pre-flight prediction.
//!
//! ```text
//! cargo run --release -p sortie-validate --features research --example m100_preflight -- FLIGHT.csv[.gz]
//! ```

use sortie_logs::data_dir;
use sortie_logs::m100::M100Log;
use sortie_validate::m100_replay::preflight::{extract_route, preflight};
use sortie_validate::m100_replay::{load_flight_vehicle, M100Model};
use std::path::PathBuf;

fn main() {
    let Some(path) = std::env::args().nth(1) else {
        eprintln!("usage: m100_preflight LOG");
        std::process::exit(2);
    };
    let repo = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let vehicle = std::env::args()
        .nth(2)
        .filter(|a| !a.starts_with("--"))
        .map(PathBuf::from)
        .unwrap_or_else(|| repo.join("missions/vehicles/m100.toml"));
    let run = || -> Result<(), Box<dyn std::error::Error>> {
        let fv = load_flight_vehicle(&vehicle, &data_dir(&repo))?;
        let model = M100Model::from_flight_vehicle(&fv)?;
        let log = M100Log::read(&path)?;
        let route = extract_route(&log, &model)?;
        println!("{route:#?}");
        let (p, r) = preflight(&log, &model, &fv)?;
        println!(
            "mission {:.1} s (measured window {:.1} s), path {:.0} m; charge predicted {:.4} Ah, measured {:.4} Ah ({:+.1} %), mean I pred {:.2} A",
            p.mission_time_s,
            p.route.window_duration_s,
            r.path_length_m,
            p.charge_pred_ah,
            p.charge_meas_ah,
            100.0 * p.charge_error_rel,
            r.summary.i_b_mean_a
        );
        if std::env::args().any(|a| a == "--samples") {
            let s = &r.samples;
            let step = (2.0_f64 / (s.t_s[1] - s.t_s[0])).round() as usize;
            for k in (0..s.len()).step_by(step.max(1)) {
                println!(
                    "  t {:6.1} s  p ({:7.1}, {:7.1}, {:6.1}) m  |v| {:5.2} m/s",
                    s.t_s[k],
                    s.position_m[k][0],
                    s.position_m[k][1],
                    s.position_m[k][2],
                    s.speed_mps[k]
                );
            }
        }
        Ok(())
    };
    if let Err(e) = run() {
        eprintln!("error: {e}");
        std::process::exit(2);
    }
}
