//! `check` feeds the electrical run chunk by chunk while the chain is still running
//! (`sortie_energy::Runner`, with the duty, branch currents and thrust limit computed
//! block by block). Its summary and whole trace must be those of one plain `run` with
//! the step-by-step `Trace` (branches evaluated in the step loop) over the same rows,
//! and the whole result the same on one thread and on two.
//!
//! Vehicles come from `missions/vehicles/`; the rotor model is calibrated from the APC
//! table shipped beside them (`missions/vehicles/propellers/`), so no data folder is needed.

use std::path::PathBuf;

use sortie_energy::{run, RotorInputs, RunOptions, Trace};
use sortie_planner::check::{evaluate, CheckResult};
use sortie_planner::mission::Mission;
use sortie_planner::vehicle::FlightVehicle;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The shipped mission and its vehicle (whose APC table is shipped beside it).
fn load(name: &str) -> (Mission, FlightVehicle) {
    let m = Mission::load(&repo().join("missions").join(name)).unwrap_or_else(|e| panic!("{e}"));
    let v = FlightVehicle::load(&m.vehicle_path).unwrap_or_else(|e| panic!("{e}"));
    (m, v)
}

fn on_threads(t: usize, m: &Mission, v: &FlightVehicle) -> CheckResult {
    rayon::ThreadPoolBuilder::new()
        .num_threads(t)
        .build()
        .unwrap()
        .install(|| evaluate(m, v).unwrap())
}

#[test]
fn the_fed_run_is_one_plain_run_with_the_step_by_step_trace() {
    // Over 2 048 samples (several chunks) each; delivery-far crosses the cut-off.
    for name in ["survey.toml", "delivery-far.toml", "hover-5min.toml"] {
        let (m, v) = load(name);
        let one = on_threads(1, &m, &v);
        let two = on_threads(2, &m, &v);
        assert_eq!(format!("{one:?}"), format!("{two:?}"), "{name}");
        let rows = |c: &[[f64; 4]]| c.iter().flatten().copied().collect::<Vec<f64>>();
        let inputs = RotorInputs::new(
            m.dt_s,
            4,
            rows(&one.samples.omega_rad_s),
            rows(&one.samples.torque_nm),
            None,
        )
        .unwrap();
        let mut pt = v.vehicle.powertrain.clone();
        let loads = &v.vehicle.file.loads;
        pt.i_aux_a = m.file.i_payload_a.unwrap_or(loads.i_payload_a)
            + m.file.i_fcs_a.unwrap_or(loads.i_fcs_a);
        let opts = RunOptions {
            soc_min: 0.0,
            v_cutoff_v: None,
            ..RunOptions::for_vehicle(&pt, m.file.battery_model.into())
        };
        let mut trace = Trace::default();
        let summary = run(&pt, &inputs, &opts, &mut trace).unwrap();
        assert!(inputs.len() > 3 * 2048, "{name}: {}", inputs.len());
        assert_eq!(summary, one.summary, "{name}");
        // PartialEq on f64 columns: bit-identical values (none is NaN).
        assert_eq!(trace, one.trace, "{name}");
        assert_eq!(one.thrust_max_n.len(), trace.len());
        assert!(one.thrust_max_n.iter().all(|t| t.is_finite() && *t > 0.0));
    }
}
