//! Fleet studies (issue #7): how a fleet's endurance spreads over battery ageing,
//! payloads and weather, and what fraction of its missions stays feasible.
//!
//! * [`study`] — the study file format and its validation ([`Study::load`]);
//! * [`sample`] — the counter-based generator: sample i's parameters depend on
//!   (seed, i) alone ([`Study::sample`]);
//! * [`shard`] — `K/N` shares, dealt round-robin;
//! * [`eval`] — the per-sample computation ([`Evaluator`]; the built-in
//!   [`ElectricalEvaluator`] flies a hover or rotor-inputs workload);
//! * [`missions`] — [`MissionEvaluator`]: each sample checks (or flies as laps) one of
//!   the study's missions with its parameters applied, the plan built once per mission;
//! * [`summary`] — the header, column layout and statistics of the result folder (no
//!   I/O: the writers are the CLI's, `crates/cli/fleet_output.rs`).
//!
//! [`run`] evaluates a shard's samples in chunks of [`CHUNK`] on a rayon pool of the
//! requested size, in batches of [`BATCH`] per task ([`Evaluator::evaluate_batch`]: the
//! electrical evaluator runs them in lockstep lanes, the mission evaluator reuses the
//! worker's [`CheckWorkspace`]), and hands each chunk, in sample order, to a [`Sink`];
//! memory does not grow with the sample count beyond what the sink keeps.
#![warn(missing_docs)]

pub mod eval;
pub mod missions;
pub mod sample;
pub mod shard;
pub mod study;
pub mod summary;

use rayon::prelude::*;
use thiserror::Error;

use sortie_planner::check::CheckWorkspace;
use sortie_planner::progress::{Counter, Progress};

pub use eval::{ElectricalEvaluator, EvalError, Evaluator, SampleOutcome, Workload, WorkloadError};
pub use missions::MissionEvaluator;
pub use shard::Shard;
pub use study::{Compute, Dist, Evaluate, Param, SampleParams, Study, StudyError};
pub use summary::{StudyHeader, Summary};

/// Samples evaluated in parallel before their rows are written.
pub const CHUNK: usize = 1024;

/// Samples per task handed to [`Evaluator::evaluate_batch`]: four lockstep lanes of the
/// electrical run times four (`sortie_energy::run_batch` keeps the lanes full while runs
/// of different lengths end).
pub const BATCH: usize = 16;

/// What can go wrong while running or merging a study.
#[derive(Debug, Error)]
pub enum FleetError {
    /// A sample could not be evaluated.
    #[error(transparent)]
    Eval(#[from] EvalError),
    /// The sink refused the rows (e.g. a write failed).
    #[error(transparent)]
    Sink(Box<dyn std::error::Error + Send + Sync>),
    /// The thread pool could not be built.
    #[error("cannot start {threads} threads: {message}")]
    Threads {
        /// Threads requested.
        threads: usize,
        /// Why not.
        message: String,
    },
}

/// What [`run`] did: samples evaluated and vehicle steps of the energy model flown
/// (for throughput figures; both are deterministic).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RunStats {
    /// Samples evaluated.
    pub samples: u64,
    /// Energy-model steps over all samples (one step = the whole vehicle, all rotors).
    pub vehicle_steps: u64,
}

/// One row of `samples.csv`: the sample index, its parameters and its outcome.
#[derive(Debug, Clone, PartialEq)]
pub struct SampleRow {
    /// Sample index.
    pub index: u64,
    /// Its parameters.
    pub params: SampleParams,
    /// Its results.
    pub outcome: SampleOutcome,
}

/// Receives rows in increasing sample order, a chunk at a time.
pub trait Sink {
    /// Takes a chunk of rows (possibly empty).
    fn rows(&mut self, rows: &[SampleRow]) -> Result<(), FleetError>;
}

impl Sink for Vec<SampleRow> {
    fn rows(&mut self, rows: &[SampleRow]) -> Result<(), FleetError> {
        self.extend_from_slice(rows);
        Ok(())
    }
}

/// Runs `shard` of `study` with `eval` on `threads` threads (0 = one per core),
/// handing rows to `sink` in sample order; `progress(n)` is called (from the worker
/// threads) each time `n` more samples are evaluated. Returns the samples run and their
/// vehicle steps. The rows do not depend on `threads` or on the sharding.
pub fn run<E: Evaluator + ?Sized>(
    study: &Study,
    eval: &E,
    shard: Shard,
    threads: usize,
    sink: &mut dyn Sink,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<RunStats, FleetError> {
    /// The per-sample callback as a [`Progress`] observer.
    struct Each<'a>(&'a (dyn Fn(u64) + Sync), std::sync::atomic::AtomicU64);
    impl Progress for Each<'_> {
        fn update(&self, _: &str, done: u64, _: u64) {
            let before = self.1.swap(done, std::sync::atomic::Ordering::Relaxed);
            if done > before {
                (self.0)(done - before);
            }
        }
    }
    run_observed(
        study,
        eval,
        shard,
        threads,
        sink,
        &Each(progress, std::sync::atomic::AtomicU64::new(0)),
    )
}

/// Progress stage of a fleet run: samples evaluated.
pub const SAMPLES_STAGE: &str = "samples";

/// [`run`], reporting the samples evaluated to `progress` (stage [`SAMPLES_STAGE`], of
/// the shard's sample count).
pub fn run_observed<E: Evaluator + ?Sized>(
    study: &Study,
    eval: &E,
    shard: Shard,
    threads: usize,
    sink: &mut dyn Sink,
    progress: &dyn Progress,
) -> Result<RunStats, FleetError> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| FleetError::Threads {
            threads,
            message: e.to_string(),
        })?;
    let total = shard.count(study.samples);
    let count = Counter::new(progress, SAMPLES_STAGE, total);
    let mut done = 0u64;
    let mut vehicle_steps = 0u64;
    while done < total {
        let end = (done + CHUNK as u64).min(total);
        let rows: Vec<SampleRow> = pool.install(|| {
            let params: Vec<SampleParams> = (done..end)
                .into_par_iter()
                .map(|j| study.sample(shard.index(j)))
                .collect();
            // Batches of BATCH samples, each worker with its own check buffers.
            let outcomes: Vec<Vec<Result<SampleOutcome, EvalError>>> = params
                .par_chunks(BATCH)
                .map_init(CheckWorkspace::new, |ws, batch| {
                    let out = eval.evaluate_batch(batch, ws);
                    // One update per sample, as observers expect.
                    for _ in batch {
                        count.add(1);
                    }
                    out
                })
                .collect();
            // The first failing sample's error, whatever the scheduling.
            params
                .into_iter()
                .zip(outcomes.into_iter().flatten())
                .map(|(params, outcome)| {
                    outcome.map(|outcome| SampleRow {
                        index: params.index,
                        params,
                        outcome,
                    })
                })
                .collect::<Result<Vec<_>, EvalError>>()
        })?;
        vehicle_steps += rows.iter().map(|r| r.outcome.steps).sum::<u64>();
        sink.rows(&rows)?;
        done = end;
    }
    Ok(RunStats {
        samples: total,
        vehicle_steps,
    })
}
