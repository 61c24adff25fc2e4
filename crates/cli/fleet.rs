//! `sortie fleet` and `sortie fleet-merge`: fleet studies, sharded and merged.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{anyhow, Result};
use sortie_fleet::study::WorkloadSpec;
use sortie_fleet::{
    ElectricalEvaluator, Evaluate, Evaluator, MissionEvaluator, Shard, Study, StudyHeader, Summary,
    Workload,
};

use crate::progress::Bars;
use crate::{inputs, slurm};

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
    // First: refuse an --out sortie did not write before any work.
    sortie_report::check_output_target(out)?;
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
    let eval = evaluator(&study, study_path)?;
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
    let stats =
        sortie_fleet::run_observed(&study, eval.as_ref(), shard, threads, &mut writer, &bars)?;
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
    sortie_report::check_output_target(out)?;
    let (path, summary) = merge(dirs, out)?;
    print_summary(&summary);
    println!("results in {}", path.display());
    Ok(ExitCode::SUCCESS)
}

/// The study's evaluator (missions planned, rotors calibrated, workload read).
fn evaluator(study: &Study, study_path: &Path) -> Result<Box<dyn Evaluator>> {
    Ok(match study.evaluate {
        Evaluate::Electrical => Box::new(ElectricalEvaluator::new(
            study,
            electrical_workload(study, study_path)?,
        )?),
        Evaluate::Check | Evaluate::Endurance | Evaluate::Optimize => {
            Box::new(MissionEvaluator::new(study)?)
        }
    })
}

/// `sortie fleet STUDY --out DIR --slurm N …`: the options after `--slurm`.
#[derive(Debug, Clone)]
pub struct SlurmArgs {
    /// Number of shards (array tasks).
    pub shards: u64,
    /// `--partition`.
    pub partition: Option<String>,
    /// `--time`.
    pub time: Option<String>,
    /// `--threads` per task.
    pub threads: Option<usize>,
    /// Write the scripts, submit nothing.
    pub dry_run: bool,
    /// Run only the shards whose folders are missing or incomplete.
    pub resume: bool,
}

/// `sortie fleet STUDY --out DIR --slurm N`: checks the study as a run would (so a bad
/// file fails here, not on the compute nodes), writes the job scripts into `DIR.work/`
/// and submits the array and the merge job (see `slurm.rs`).
pub fn slurm_cmd(study_path: &Path, out: &Path, args: &SlurmArgs) -> Result<ExitCode> {
    let n = args.shards;
    if n == 0 {
        return Err(anyhow!("--slurm: the number of shards must be at least 1"));
    }
    if args.threads == Some(0) {
        return Err(anyhow!("--threads: must be at least 1"));
    }
    if let Some(p) = &args.partition {
        slurm::check_partition(p)?;
    }
    if let Some(t) = &args.time {
        slurm::check_time(t)?;
    }
    let study = Study::load(study_path)?;
    if n > study.samples {
        return Err(anyhow!(
            "--slurm {n}: more shards than the study's {} samples ({})",
            study.samples,
            study_path.display()
        ));
    }
    let header = StudyHeader::new(&study, evaluator(&study, study_path)?.as_ref());
    let absolute = |p: &Path, what: &str| {
        std::path::absolute(p).map_err(|e| anyhow!("{what}: {}: {e}", p.display()))
    };
    let study_abs =
        std::fs::canonicalize(study_path).map_err(|e| anyhow!("{}: {e}", study_path.display()))?;
    let out_abs = absolute(out, "--out")?;
    if out_abs.file_name().is_none() {
        return Err(anyhow!(
            "--out: {}: the path must end in a folder name",
            out.display()
        ));
    }
    let work = slurm::work_dir(&out_abs);
    slurm::check_sbatch_path(&work, "--out")?;
    let sortie = std::env::current_exe()
        .map_err(|e| anyhow!("cannot find the sortie binary's own path: {e}"))?;
    let data_dir = match std::env::var_os(sortie_logs::DATA_DIR_ENV) {
        Some(d) if !d.is_empty() => Some(absolute(Path::new(&d), "SORTIE_DATA_DIR")?),
        _ => None,
    };
    let previous = slurm::read_work_file(&work)?;
    if !args.dry_run {
        if let Some(id) = previous.as_ref().and_then(|w| w.array_job) {
            if slurm::job_active(id) {
                return Err(anyhow!(
                    "{}: array job {id} of the last submission is still pending or                      running (squeue); wait for it, or `scancel {id}`, before submitting again",
                    work.display()
                ));
            }
        }
    }
    let run: Vec<u64> = (1..=n)
        .filter(|&k| !(args.resume && shard_complete(&work, k, n, &header)))
        .collect();
    for sub in ["shards", "logs"] {
        let d = work.join(sub);
        std::fs::create_dir_all(&d).map_err(|e| anyhow!("creating {}: {e}", d.display()))?;
    }
    let jobs = slurm::Jobs {
        sortie,
        study: study_abs.clone(),
        out: out_abs.clone(),
        work: work.clone(),
        name: study.name.clone(),
        n,
        run,
        partition: args.partition.clone(),
        time: args.time.clone(),
        threads: args.threads,
        data_dir,
    };
    let array = work.join("array.sbatch");
    let merge = work.join("merge.sbatch");
    let submit = work.join("submit.sh");
    if jobs.run.is_empty() {
        // Nothing to run: no array script (an empty --array is not valid).
        match std::fs::remove_file(&array) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(anyhow!("removing {}: {e}", array.display())),
        }
    } else {
        write_script(&array, &jobs.array_script())?;
    }
    write_script(&merge, &jobs.merge_script())?;
    write_script(&submit, &jobs.submit_script())?;
    let mut record = slurm::WorkFile {
        format: slurm::WORK_FORMAT.into(),
        study: study_abs,
        out: out_abs.clone(),
        shards: n,
        submitted_shards: jobs.run.clone(),
        array_job: None,
        merge_job: None,
    };
    let list = if jobs.run.is_empty() {
        "none".to_string()
    } else {
        slurm::array_list(&jobs.run)
    };
    println!(
        "{}: shards to run {list} of {n}; scripts in {}",
        study.name,
        work.display()
    );
    if args.dry_run {
        slurm::write_work_file(&work, &record)?;
        println!(
            "dry run: nothing submitted; submit with `bash {}`",
            submit.display()
        );
        return Ok(ExitCode::SUCCESS);
    }
    if let Some(old) = previous.as_ref().and_then(|w| w.merge_job) {
        // A merge job behind a failed array can never run; the new one replaces it.
        slurm::scancel_quietly(old);
    }
    let mut merge_args = Vec::new();
    if !jobs.run.is_empty() {
        let id = slurm::sbatch(&[], &array)?;
        record.array_job = Some(id);
        slurm::write_work_file(&work, &record)?;
        println!(
            "array job {id}: shards {list} of {n} (logs {})",
            work.join("logs").join("shard-K.out").display()
        );
        merge_args.push(format!("--dependency=afterok:{id}"));
    }
    let id = slurm::sbatch(&merge_args, &merge)?;
    record.merge_job = Some(id);
    slurm::write_work_file(&work, &record)?;
    println!(
        "merge job {id}{}: results in {} (log {})",
        record
            .array_job
            .map_or(String::new(), |a| format!(" after array job {a}")),
        out_abs.display(),
        work.join("logs").join("merge.out").display()
    );
    Ok(ExitCode::SUCCESS)
}

/// Whether `shards/K` of the work folder holds shard K/N of this very study, complete
/// (a `shard.json` — written last — of the same study header, with all the shard's rows).
fn shard_complete(work: &Path, k: u64, n: u64, header: &StudyHeader) -> bool {
    let Ok(f) = output::read_shard_file(&slurm::shard_dir(work, k)) else {
        return false;
    };
    f.study == *header && f.shard == Shard { k, n } && f.rows == f.shard.count(header.samples)
}

/// Writes a job script, executable.
fn write_script(path: &Path, text: &str) -> Result<()> {
    std::fs::write(path, text).map_err(|e| anyhow!("writing {}: {e}", path.display()))?;
    #[cfg(unix)]
    use std::os::unix::fs::PermissionsExt;
    #[cfg(unix)]
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o755))
        .map_err(|e| anyhow!("making {} executable: {e}", path.display()))?;
    Ok(())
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
            .unwrap_or(Err(sortie_fleet::WorkloadError::NotBuiltIn))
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
    let ranked = s
        .influence
        .iter()
        .find(|i| i.spearman_flight_time != 0.0 || i.spearman_feasible != 0.0);
    if let Some(i) = ranked {
        println!(
            "most influential: {} (Spearman ρ with flight time {:.3})",
            i.parameter, i.spearman_flight_time
        );
    } else if s.influence.is_empty() {
        println!("most influential: none (no sampled parameter varies)");
    } else {
        println!(
            "most influential: none (no sampled parameter changes flight time or feasibility)"
        );
    }
}
