//! `sortie fleet` and `sortie fleet-merge`: fleet studies, sharded and merged.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{anyhow, Result};
use sortie_planner::fleet::study::WorkloadSpec;
use sortie_planner::fleet::{
    ElectricalEvaluator, Evaluate, Evaluator, MissionEvaluator, Shard, Study, StudyHeader, Summary,
    Workload,
};

use crate::inputs;
use crate::progress::Bars;

#[path = "fleet_output.rs"]
pub mod output;

use output::{merge, FleetWriter};

/// `sortie fleet STUDY --out DIR [--shard K/N] [--threads T]`.
pub fn run_cmd(
    study_path: &Path,
    out: &Path,
    shard: Option<&str>,
    threads: Option<usize>,
) -> Result<ExitCode> {
    let study = Study::load(study_path)?;
    let shard: Shard = match shard {
        Some(s) => s.parse().map_err(|e| anyhow!("--shard: {e}"))?,
        None => Shard::WHOLE,
    };
    if threads == Some(0) {
        return Err(anyhow!("--threads: must be at least 1"));
    }
    let threads = threads.unwrap_or_else(|| {
        std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)
    });
    let eval: Box<dyn Evaluator> = match study.evaluate {
        Evaluate::Electrical => Box::new(ElectricalEvaluator::new(
            &study,
            electrical_workload(&study, study_path)?,
        )?),
        Evaluate::Check | Evaluate::Endurance | Evaluate::Optimize => {
            Box::new(MissionEvaluator::new(&study)?)
        }
    };
    for (p, why) in eval.not_applied() {
        eprintln!(
            "warning: parameter `{}` is sampled and written but not applied: {why}",
            p.name()
        );
    }
    let header = StudyHeader::new(&study, eval.as_ref());
    let mut writer = FleetWriter::create(out, header, shard)?;
    let bars = Bars::stderr();
    let start = std::time::Instant::now();
    let stats = sortie_planner::fleet::run_observed(
        &study,
        eval.as_ref(),
        shard,
        threads,
        &mut writer,
        &bars,
    )?;
    let elapsed = start.elapsed().as_secs_f64();
    bars.finish();
    let (path, summary) = writer.finish()?;
    // Timing goes to stderr only: the result folder stays a function of the study.
    let secs = elapsed.max(1e-9);
    eprintln!(
        "timing: {} samples in {elapsed:.3} s on {threads} thread(s): {:.1} samples/s, \
         {} vehicle steps, {:.3e} steps/s/thread (including writing)",
        stats.samples,
        stats.samples as f64 / secs,
        stats.vehicle_steps,
        stats.vehicle_steps as f64 / secs / threads as f64
    );
    print_summary(&summary);
    println!("results in {}", path.display());
    Ok(ExitCode::SUCCESS)
}

/// `sortie fleet-merge DIR... --out DIR`.
pub fn merge_cmd(dirs: &[PathBuf], out: &Path) -> Result<ExitCode> {
    let (path, summary) = merge(dirs, out)?;
    print_summary(&summary);
    println!("results in {}", path.display());
    Ok(ExitCode::SUCCESS)
}

/// The `[workload]` of an electrical study (an inputs CSV is read here, with the CLI's
/// reader).
fn electrical_workload(study: &Study, study_path: &Path) -> Result<Workload> {
    let rotors = study.vehicle.powertrain.rotors;
    Ok(match &study.workload {
        Some(WorkloadSpec::Inputs { file }) => {
            let inputs = inputs::read(file, rotors, &study.vehicle.file.loads)?;
            Workload::from_inputs(inputs, &crate::simulate::file_name(file))
        }
        Some(spec) => Workload::from_spec(spec, rotors)
            .unwrap_or_else(|| Err("no built-in workload".into()))
            .map_err(|e| anyhow!("{}: workload: {e}", study_path.display()))?,
        None => {
            return Err(anyhow!(
                "{}: field `workload`: missing (evaluate = \"electrical\")",
                study_path.display()
            ))
        }
    })
}

fn print_summary(s: &Summary) {
    let f = &s.feasible;
    println!(
        "{} (shard {}): {} samples, feasible {}/{} = {:.4} (95 % Wilson {:.4}–{:.4})",
        s.study.name, s.shard, s.rows, f.count, f.of, f.fraction, f.ci95_lo, f.ci95_hi
    );
    if let Some(t) = &s.flight_time_s {
        println!(
            "flight time [s]: p05 {:.1}  p50 {:.1}  p95 {:.1}  (min {:.1}, max {:.1})",
            t.p05, t.p50, t.p95, t.min, t.max
        );
    }
    if let Some(v) = &s.v_b_min_v {
        println!(
            "min voltage [V]: p05 {:.3}  p50 {:.3}  p95 {:.3}",
            v.p05, v.p50, v.p95
        );
    }
    for (m, p) in &s.by_mission {
        println!(
            "  {m}: feasible {}/{} = {:.4} (95 % Wilson {:.4}–{:.4})",
            p.count, p.of, p.fraction, p.ci95_lo, p.ci95_hi
        );
    }
    if !s.failed.is_empty() {
        let f: Vec<String> = s.failed.iter().map(|(k, n)| format!("{k} {n}")).collect();
        println!("infeasible by first failed constraint: {}", f.join(", "));
    }
    if let Some(i) = s.influence.first() {
        println!(
            "most influential: {} (Spearman ρ with flight time {:.3})",
            i.parameter, i.spearman_flight_time
        );
    }
}
