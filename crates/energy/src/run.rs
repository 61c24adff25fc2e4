//! The run loop: inputs, stop conditions, per-step trace, summary and energy breakdown.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::battery::{BatteryModel, BatteryState, Discrete};
use crate::error::InputError;
use crate::esc::Branch;
use crate::ocv::{estrin8, horner, unit, Kernel};
use crate::powertrain::{Powertrain, StepLoads, MAX_ROTORS};

mod lockstep;
mod observer;
mod options;
mod pack;
mod rotor_inputs;
mod run_summary;
mod runner;
mod step_loop;
mod sums;

pub use observer::{BlockRecord, Observer, ScalarTrace, StepRecord, Trace};
pub use options::{EndReason, RunOptions, DEFAULT_REPEAT_LIMIT_S};
pub use rotor_inputs::{RotorInputs, RowCheck};
pub use run_summary::{EnergyBreakdown, RunSummary};
pub use runner::Runner;

// The run's modules share one namespace: each says `use super::*`.
use options::*;
use pack::*;
use rotor_inputs::*;
use step_loop::*;
use sums::*;

/// Runs the model over `inputs` until a stop condition (docs/model.md#the-run):
/// SoC ≤ floor, V_B < cut-off, V_B ≤ 0, inputs exhausted (no repeat), time limit.
/// Allocates nothing per step; `obs` sees every step.
pub fn run<O: Observer>(
    pt: &Powertrain,
    inputs: &RotorInputs,
    opts: &RunOptions,
    obs: &mut O,
) -> Result<RunSummary, InputError> {
    if inputs.rotors() != pt.rotors {
        return Err(InputError::RotorCount {
            expected: pt.rotors,
            found: inputs.rotors(),
        });
    }
    opts.check()?;
    // Common rotor counts get a loop of known length (fully unrolled); others the
    // general one. The arithmetic is the same.
    Ok(match pt.rotors {
        4 => run_n::<O, 4>(pt, inputs, opts, obs),
        6 => run_n::<O, 6>(pt, inputs, opts, obs),
        8 => run_n::<O, 8>(pt, inputs, opts, obs),
        _ => run_n::<O, 0>(pt, inputs, opts, obs),
    })
}

/// One independent run of a batch.
#[derive(Debug, Clone, Copy)]
pub struct Job<'a> {
    /// The vehicle.
    pub powertrain: &'a Powertrain,
    /// Its inputs.
    pub inputs: &'a RotorInputs,
    /// How to run it.
    pub options: RunOptions,
}

/// Evaluates many independent runs in parallel with rayon (summaries only, in the
/// order of `jobs`; the result does not depend on the thread count).
///
/// Quadrotor jobs whose pack is the constant baseline, or Thévenin with a grid OCV
/// table or a polynomial of degree ≤ 7 (the shipped vehicles), are run four at a time
/// on each thread in lockstep SIMD lanes (see `run/lockstep.rs`; AVX when the CPU has
/// it, SSE2 otherwise), which gives more vehicle-steps per second per core than one
/// run alone. Every summary is bit-for-bit the one [`run`] gives for that job alone;
/// other jobs (other rotor counts, other OCV forms, refused options) simply call
/// [`run`].
pub fn run_batch(jobs: &[Job<'_>]) -> Vec<Result<RunSummary, InputError>> {
    // Jobs per lane group: enough to keep the lanes full while runs of different
    // lengths end, small enough to spread a batch over the threads.
    const GROUP: usize = 4 * lockstep::L;
    let mut classes: Vec<Vec<usize>> = vec![Vec::new(); lockstep::Class::ALL.len()];
    let mut units: Vec<(Option<lockstep::Class>, Vec<usize>)> = Vec::new();
    for (i, j) in jobs.iter().enumerate() {
        match lockstep::Class::of(j) {
            Some(c) => {
                let g = lockstep::Class::ALL
                    .iter()
                    .position(|&x| x == c)
                    .unwrap_or(0);
                classes[g].push(i);
            }
            None => units.push((None, vec![i])),
        }
    }
    for (c, idx) in lockstep::Class::ALL.iter().zip(&classes) {
        for chunk in idx.chunks(GROUP) {
            // A lone run gains nothing from the lanes.
            let c = (chunk.len() > 1).then_some(*c);
            units.push((c, chunk.to_vec()));
        }
    }
    let done: Vec<Vec<(usize, Result<RunSummary, InputError>)>> = units
        .par_iter()
        .map(|(c, idx)| match c {
            Some(c) => lockstep::run_group(*c, jobs, idx)
                .into_iter()
                .map(|(i, s)| (i, Ok(s)))
                .collect(),
            None => idx
                .iter()
                .map(|&i| {
                    let j = &jobs[i];
                    (i, run(j.powertrain, j.inputs, &j.options, &mut ()))
                })
                .collect(),
        })
        .collect();
    let mut out: Vec<Option<Result<RunSummary, InputError>>> = vec![None; jobs.len()];
    for (i, r) in done.into_iter().flatten() {
        out[i] = Some(r);
    }
    debug_assert!(out.iter().all(Option::is_some));
    out.into_iter().flatten().collect()
}
