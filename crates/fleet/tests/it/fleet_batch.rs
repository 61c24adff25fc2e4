//! Fleet's electrical evaluator runs a task's samples together through
//! `sortie_energy::run_batch` (four lockstep lanes). Every row must be the one the scalar
//! `sortie_energy::run` gives for that sample alone — computed here from the sample's
//! parameters, independently of the evaluator — on one and two threads, and the same
//! rows as an evaluator that only knows one sample at a time.

use std::path::{Path, PathBuf};

use sortie_energy::{run, RotorInputs, RunOptions};
use sortie_fleet::{
    self as fleet, ElectricalEvaluator, EvalError, Evaluator, Param, SampleOutcome, SampleParams,
    SampleRow, Shard, Study, Workload,
};

fn vehicle() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../missions/vehicles/quad-4s2p.toml")
}

/// Forwards only `evaluate`: the runner's batches then go sample by sample.
struct OneByOne<'a>(&'a ElectricalEvaluator);

impl Evaluator for OneByOne<'_> {
    fn evaluate(&self, p: &SampleParams) -> Result<SampleOutcome, EvalError> {
        self.0.evaluate(p)
    }
}

/// A hover-and-climb lap (two rotor speeds, so the lanes see varying inputs), 0.1 s.
fn lap() -> RotorInputs {
    let n = 600;
    let (mut omega, mut torque) = (Vec::new(), Vec::new());
    for k in 0..n {
        let climb = (200..260).contains(&k);
        let w = if climb { 1080.0 } else { 977.0 } + (k % 7) as f64;
        let q = if climb { 0.027 } else { 0.0217 };
        omega.extend([w, w + 1.0, w - 1.0, w]);
        torque.extend([q; 4]);
    }
    RotorInputs::new(0.1, 4, omega, torque, None).unwrap()
}

const STUDY: &str = r#"
samples = 70
seed = 7
evaluate = "electrical"
battery_model = "thevenin"

[workload]
kind = "hover"
mode = "endurance"
hover_s = 60
dt_s = 0.1
rpm = 9329.2
torque_nm = 0.021719
laps = 10
reference_density_kg_m3 = 1.225

[parameters]
capacity_fade = { dist = "uniform", min = 0.0, max = 0.35 }
r_growth = { dist = "normal", mean = 1.5, sd = 0.4, min = 1.0, max = 3.0 }
soc_initial = { dist = "uniform", min = 0.85, max = 1.0 }
i_aux_a = { dist = "uniform", min = 0.2, max = 1.5 }
payload_kg = { dist = "uniform", min = 0.0, max = 0.15 }
air_density_kg_m3 = { dist = "uniform", min = 1.0, max = 1.3 }
"#;

/// The scalar run of sample `p`, its parameters applied here by hand as the evaluator's
/// docs state them.
fn by_hand(study: &Study, inputs: &RotorInputs, p: &SampleParams) -> (f64, f64, f64, u64) {
    let mut pt = study.vehicle.powertrain.clone();
    let b = &mut pt.battery.params;
    let f = p.get(Param::CapacityFade).unwrap();
    b.capacity_as *= 1.0 - f;
    let g = p.get(Param::RGrowth).unwrap();
    b.r0_ohm *= g;
    b.rs_ohm *= g;
    b.rl_ohm *= g;
    pt.i_aux_a = p.get(Param::IAuxA).unwrap();
    let mut opts = RunOptions::for_vehicle(&study.vehicle.powertrain, study.battery_model);
    opts.repeat = true;
    opts.max_time_s = study.max_time_s;
    opts.soc_initial = p.get(Param::SocInitial).unwrap();
    let m = study.vehicle.file.mass_kg;
    let k_m = (m + p.get(Param::PayloadKg).unwrap()) / m;
    let k_rho = p.get(Param::AirDensityKgM3).unwrap() / study.reference_density_kg_m3;
    let k_w = (k_m / k_rho).sqrt();
    let n = inputs.len();
    let mut omega = Vec::new();
    let mut torque = Vec::new();
    for k in 0..n {
        omega.extend(inputs.omega(k).iter().map(|x| x * k_w));
        torque.extend(inputs.torque(k).iter().map(|x| x * k_m));
    }
    let scaled = RotorInputs::new(inputs.dt_s(), 4, omega, torque, None).unwrap();
    let s = run(&pt, &scaled, &opts, &mut ()).unwrap();
    (s.flight_time_s, s.charge_ah, s.soc_end, s.steps)
}

#[test]
fn batched_rows_are_the_scalar_runs_of_each_sample() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.toml");
    let text = format!("vehicle = {:?}\n{STUDY}", vehicle().display().to_string());
    std::fs::write(&path, text).unwrap();
    let study = Study::load(&path).unwrap_or_else(|e| panic!("{e}"));
    let inputs = lap();
    let eval = ElectricalEvaluator::new(&study, Workload::from_inputs(inputs.clone(), "lap"))
        .unwrap_or_else(|e| panic!("{e}"));
    let rows_on = |e: &dyn Evaluator, threads: usize| {
        let mut out: Vec<SampleRow> = Vec::new();
        fleet::run(&study, e, Shard::WHOLE, threads, &mut out, &|_| {}).unwrap();
        out
    };
    let batched = rows_on(&eval, 1);
    assert_eq!(
        batched.len(),
        70,
        "70 samples: four full batches of 16 and a short one"
    );
    assert_eq!(
        batched,
        rows_on(&eval, 2),
        "batched rows on 1 and 2 threads"
    );
    assert_eq!(
        batched,
        rows_on(&OneByOne(&eval), 2),
        "batched vs one at a time"
    );
    let mut stops = std::collections::BTreeSet::new();
    for r in &batched {
        let (t, q, soc, steps) = by_hand(&study, &inputs, &r.params);
        let o = &r.outcome;
        assert_eq!(o.flight_time_s.to_bits(), t.to_bits(), "sample {}", r.index);
        assert_eq!(o.charge_ah.to_bits(), q.to_bits(), "sample {}", r.index);
        assert_eq!(o.soc_end.to_bits(), soc.to_bits(), "sample {}", r.index);
        assert_eq!(o.steps, steps, "sample {}", r.index);
        assert!(o.flight_time_s > 60.0 && o.flight_time_s.is_finite());
        stops.insert(o.end_reason.to_string());
    }
    // Runs of different lengths end at different steps inside a lane group.
    let times: std::collections::BTreeSet<u64> = batched.iter().map(|r| r.outcome.steps).collect();
    assert!(times.len() > 30, "{} distinct run lengths", times.len());
    assert!(!stops.is_empty());
}
