//! Fleet-study benchmarks (issue #7): samples per second of the demo study
//! (`missions/fleet-demo.toml`, mission checks) on 1 and 2 threads — the speed-up should
//! be at least 1.8× on 2 cores — and vehicle steps per second per core inside a study;
//! and the electrical study (`missions/fleet-electrical.toml`) on one thread, batched in
//! lockstep lanes (`ElectricalEvaluator::evaluate_batch`, `sortie_energy::run_batch`)
//! against one sample at a time (`fleet/electrical/one_by_one`, the scalar `run`).
//!
//! `cargo bench --bench fleet` (needs the APC table in `SORTIE_DATA_DIR`). Each iteration
//! runs one quarter of the demo (shard 1/4, 75 samples) through `fleet::run` on a rayon
//! pool of the given size, rows discarded (the writers are the CLI's; `time sortie fleet`
//! measures them too).

use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use sortie_fleet::{
    self as fleet, ElectricalEvaluator, EvalError, Evaluator, FleetError, MissionEvaluator,
    SampleOutcome, SampleParams, SampleRow, Shard, Sink, Study, Workload,
};

/// The `simulate` inputs reader of the CLI (the electrical study's workload file).
#[path = "../crates/cli/inputs.rs"]
#[allow(dead_code)]
mod inputs;

/// Counts rows and drops them.
struct Discard(u64);

impl Sink for Discard {
    fn rows(&mut self, rows: &[SampleRow]) -> Result<(), FleetError> {
        self.0 += rows.len() as u64;
        Ok(())
    }
}

fn demo() -> Option<(Study, MissionEvaluator)> {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let study = Study::load(&root.join("missions/fleet-demo.toml"))
        .map_err(|e| eprintln!("SKIP: fleet bench: {e}"))
        .ok()?;
    let eval = MissionEvaluator::new(&study)
        .map_err(|e| eprintln!("SKIP: fleet bench needs SORTIE_DATA_DIR: {e}"))
        .ok()?;
    Some((study, eval))
}

fn run(study: &Study, eval: &MissionEvaluator, shard: Shard, threads: usize) -> fleet::RunStats {
    let mut sink = Discard(0);
    fleet::run(study, eval, shard, threads, &mut sink, &|_| {}).expect("the demo runs")
}

fn samples_per_second(c: &mut Criterion) {
    let Some((study, eval)) = demo() else { return };
    let shard = Shard::new(1, 4).expect("valid shard");
    let n = shard.count(study.samples);
    let mut g = c.benchmark_group("fleet/demo_samples");
    g.throughput(Throughput::Elements(n));
    for threads in [1usize, 2] {
        g.bench_function(format!("threads_{threads}"), |b| {
            b.iter(|| run(&study, &eval, shard, threads))
        });
    }
    g.finish();
}

fn vehicle_steps_per_second(c: &mut Criterion) {
    let Some((study, eval)) = demo() else { return };
    let shard = Shard::new(1, 4).expect("valid shard");
    let steps = run(&study, &eval, shard, 1).vehicle_steps;
    let mut g = c.benchmark_group("fleet/demo_vehicle_steps");
    // One thread: the figure is vehicle steps per second per core.
    g.throughput(Throughput::Elements(steps));
    g.bench_function("per_core", |b| b.iter(|| run(&study, &eval, shard, 1)));
    g.finish();
}

/// An evaluator that forwards only [`Evaluator::evaluate`]: the fleet runner's batches
/// then go one sample at a time through the scalar run.
struct OneByOne<'a>(&'a ElectricalEvaluator);

impl Evaluator for OneByOne<'_> {
    fn evaluate(&self, p: &SampleParams) -> Result<SampleOutcome, EvalError> {
        self.0.evaluate(p)
    }
}

fn electrical() -> Option<(Study, ElectricalEvaluator)> {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let study = Study::load(&root.join("missions/fleet-electrical.toml"))
        .map_err(|e| eprintln!("SKIP: electrical fleet bench: {e}"))
        .ok()?;
    let Some(fleet::study::WorkloadSpec::Inputs { file }) = &study.workload else {
        eprintln!("SKIP: fleet-electrical.toml has no inputs workload");
        return None;
    };
    let pt = &study.vehicle.powertrain;
    let inputs = inputs::read(file, pt.rotors, &study.vehicle.file.loads)
        .map_err(|e| eprintln!("SKIP: electrical fleet bench: {e}"))
        .ok()?;
    let name = file.file_name()?.to_string_lossy().into_owned();
    let eval = ElectricalEvaluator::new(&study, Workload::from_inputs(inputs, &name))
        .map_err(|e| eprintln!("SKIP: electrical fleet bench: {e}"))
        .ok()?;
    Some((study, eval))
}

/// The whole electrical study (400 samples) on one thread, batched and one by one.
fn electrical_samples(c: &mut Criterion) {
    let Some((study, eval)) = electrical() else {
        return;
    };
    let whole = Shard::new(1, 1).expect("valid shard");
    let mut g = c.benchmark_group("fleet/electrical");
    g.throughput(Throughput::Elements(study.samples));
    let fly = |e: &dyn Evaluator| {
        let mut sink = Discard(0);
        fleet::run(&study, e, whole, 1, &mut sink, &|_| {}).expect("the study runs")
    };
    // The two paths give the same rows (run_batch's lanes are bit-identical to `run`).
    let (mut a, mut b) = (Vec::new(), Vec::new());
    fleet::run(&study, &eval, whole, 1, &mut a, &|_| {}).expect("runs");
    fleet::run(&study, &OneByOne(&eval), whole, 1, &mut b, &|_| {}).expect("runs");
    assert!(a == b, "batched and one-by-one rows differ");
    g.bench_function("batched", |bch| bch.iter(|| fly(&eval)));
    g.bench_function("one_by_one", |bch| bch.iter(|| fly(&OneByOne(&eval))));
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .without_plots()
        .sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(8));
    targets = samples_per_second, vehicle_steps_per_second, electrical_samples
}
criterion_main!(benches);
