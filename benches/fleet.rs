//! Fleet-study benchmarks (issue #7): samples per second of the demo study
//! (`missions/fleet-demo.toml`, mission checks) on 1 and 2 threads — the speed-up should
//! be at least 1.8× on 2 cores — and vehicle steps per second per core inside a study.
//!
//! `cargo bench --bench fleet` (needs the APC table in `SORTIE_DATA_DIR`). Each iteration
//! runs one quarter of the demo (shard 1/4, 75 samples) through `fleet::run` on a rayon
//! pool of the given size, rows discarded (the writers are the CLI's; `time sortie fleet`
//! measures them too).

use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use sortie_planner::fleet::{self, FleetError, MissionEvaluator, SampleRow, Shard, Sink, Study};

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

/// Start-up: glibc keeps freed memory for reuse, as in the `sortie` binary
/// (`sortie_planner::memory`); runs before the other targets.
fn start_up(_: &mut Criterion) {
    sortie_planner::memory::retain_freed_memory();
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .without_plots()
        .sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(8));
    targets = start_up, samples_per_second, vehicle_steps_per_second
}
criterion_main!(benches);
