//! `sortie fleet --slurm N`: a fleet study as a Slurm job array of shards and a merge
//! job that depends on it.
//!
//! Everything lives in a work folder beside the results folder, `DIR.work/`:
//!
//! ```text
//! DIR.work/work.json       what was written and submitted (marks the folder as sortie's)
//! DIR.work/array.sbatch    array task K runs `sortie fleet STUDY --shard K/N --out shards/K`
//! DIR.work/merge.sbatch    checks every shards/K/shard.json, then `sortie fleet-merge … --out DIR`
//! DIR.work/submit.sh       the two `sbatch` calls (what `sortie fleet --slurm` runs itself)
//! DIR.work/shards/K/       shard K's results folder (written atomically: complete or absent)
//! DIR.work/logs/           shard-K.out, merge.out
//! ```
//!
//! Slurm array ids are the shard numbers (`--array=1-N`), so `$SLURM_ARRAY_TASK_ID` is K.
//! The scripts name the sortie binary, the study and every folder by absolute path, so
//! they run from any compute node that sees the same file system.
//!
//! This module writes the scripts and calls `sbatch`/`squeue`/`scancel`; which shards
//! are complete is decided by the caller (`fleet.rs`), which knows the study.

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{anyhow, Context, Result};
use serde::{Deserialize, Serialize};

/// The format tag of `work.json`.
pub const WORK_FORMAT: &str = "sortie-fleet-work/1";

/// What `work.json` records.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Eq)]
pub struct WorkFile {
    /// [`WORK_FORMAT`].
    pub format: String,
    /// The study file (absolute).
    pub study: PathBuf,
    /// The merged results folder (absolute).
    pub out: PathBuf,
    /// Number of shards.
    pub shards: u64,
    /// The shards the last submission ran (all of them, or the missing ones on `--resume`).
    pub submitted_shards: Vec<u64>,
    /// The array job id of the last submission (none on a dry run, or when no shard ran).
    pub array_job: Option<u64>,
    /// The merge job id of the last submission (none on a dry run).
    pub merge_job: Option<u64>,
}

/// Everything the job scripts need.
#[derive(Debug, Clone)]
pub struct Jobs {
    /// The sortie binary (absolute).
    pub sortie: PathBuf,
    /// The study file (absolute).
    pub study: PathBuf,
    /// The merged results folder (absolute).
    pub out: PathBuf,
    /// The work folder (absolute), see [`work_dir`].
    pub work: PathBuf,
    /// The study's name (the job names are made from it).
    pub name: String,
    /// Number of shards N.
    pub n: u64,
    /// The shards to run (increasing, each in 1..=N; all of them unless resuming).
    pub run: Vec<u64>,
    /// `--partition`.
    pub partition: Option<String>,
    /// `--time`.
    pub time: Option<String>,
    /// `--threads` (then also `--cpus-per-task`); default: `$SLURM_CPUS_PER_TASK` or 1.
    pub threads: Option<usize>,
    /// `SORTIE_DATA_DIR` to export in the jobs (the submitting shell's, made absolute).
    pub data_dir: Option<PathBuf>,
}

/// The work folder of the results folder `out`: `out` with `.work` appended, beside it.
pub fn work_dir(out: &Path) -> PathBuf {
    let mut name = out.file_name().unwrap_or_default().to_os_string();
    name.push(".work");
    out.with_file_name(name)
}

/// A shard's folder in the work folder.
pub fn shard_dir(work: &Path, k: u64) -> PathBuf {
    work.join("shards").join(k.to_string())
}

/// `s` as one word for `sh`/`bash`: single-quoted, with `'` written as `'\''`.
pub fn sh_quote(s: &str) -> String {
    if !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "/._-+=:,@".contains(c))
    {
        return s.to_string();
    }
    format!("'{}'", s.replace('\'', r"'\''"))
}

fn q(p: &Path) -> String {
    sh_quote(&p.to_string_lossy())
}

/// `s` escaped for the inside of a `"…"` string of bash.
fn dq_escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        if "\\\"$`".contains(c) {
            out.push('\\');
        }
        out.push(c);
    }
    out
}

/// Shard numbers as a Slurm `--array` list: runs of consecutive numbers as `a-b`
/// (`[1, 2, 3, 5, 7, 8]` → `1-3,5,7-8`).
pub fn array_list(ks: &[u64]) -> String {
    let mut parts = Vec::new();
    let mut i = 0;
    while i < ks.len() {
        let mut j = i;
        while j + 1 < ks.len() && ks[j + 1] == ks[j] + 1 {
            j += 1;
        }
        parts.push(if j == i {
            ks[i].to_string()
        } else {
            format!("{}-{}", ks[i], ks[j])
        });
        i = j + 1;
    }
    parts.join(",")
}

/// A job name Slurm and shells take as it is: the study name with anything but
/// `[A-Za-z0-9._-]` replaced by `_`.
fn job_name(name: &str) -> String {
    let s: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "._-".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect();
    format!("sortie-{s}")
}

/// Checks a `--partition` value (a comma-separated list of partition names).
pub fn check_partition(p: &str) -> Result<()> {
    if p.is_empty()
        || !p
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "._-,".contains(c))
    {
        return Err(anyhow!(
            "--partition: {p:?}: expected partition names (letters, digits, `._-`, \
             comma-separated)"
        ));
    }
    Ok(())
}

/// Checks a `--time` value (Slurm's forms: `minutes`, `MM:SS`, `HH:MM:SS`, `D-HH`,
/// `D-HH:MM`, `D-HH:MM:SS`).
pub fn check_time(t: &str) -> Result<()> {
    let (days, clock) = match t.split_once('-') {
        Some((d, c)) => (Some(d), c),
        None => (None, t),
    };
    let num = |s: &str| !s.is_empty() && s.len() <= 6 && s.bytes().all(|b| b.is_ascii_digit());
    let fields: Vec<&str> = clock.split(':').collect();
    let ok = days.is_none_or(num) && fields.len() <= 3 && fields.iter().all(|f| num(f));
    if !ok {
        return Err(anyhow!(
            "--time: {t:?}: expected a Slurm time limit (minutes, MM:SS, HH:MM:SS, D-HH, \
             D-HH:MM or D-HH:MM:SS)"
        ));
    }
    Ok(())
}

/// Refuses a folder path that an `#SBATCH --output=` line cannot carry as it is
/// (whitespace, quotes, `%`, `\`, control characters), naming `what`.
pub fn check_sbatch_path(p: &Path, what: &str) -> Result<()> {
    let s = p.to_string_lossy();
    if let Some(c) = s
        .chars()
        .find(|c| c.is_whitespace() || c.is_control() || "'\"%\\".contains(*c))
    {
        return Err(anyhow!(
            "{what}: {}: the path holds {c:?}, which Slurm's #SBATCH lines cannot carry; \
             choose a folder whose path has no whitespace, quotes, `%` or `\\`",
            p.display()
        ));
    }
    Ok(())
}

impl Jobs {
    fn sbatch_common(&self, s: &mut String) {
        if let Some(p) = &self.partition {
            s.push_str(&format!("#SBATCH --partition={p}\n"));
        }
        if let Some(t) = &self.time {
            s.push_str(&format!("#SBATCH --time={t}\n"));
        }
    }

    fn export_data_dir(&self, s: &mut String) {
        if let Some(d) = &self.data_dir {
            s.push_str(&format!("export SORTIE_DATA_DIR={}\n", q(d)));
        }
    }

    /// The command that resubmits the missing shards and a new merge job.
    pub fn resume_command(&self) -> String {
        let mut c = format!(
            "{} fleet {} --out {} --slurm {}",
            q(&self.sortie),
            q(&self.study),
            q(&self.out),
            self.n
        );
        if let Some(p) = &self.partition {
            c.push_str(&format!(" --partition {p}"));
        }
        if let Some(t) = &self.time {
            c.push_str(&format!(" --time {t}"));
        }
        if let Some(t) = self.threads {
            c.push_str(&format!(" --threads {t}"));
        }
        c.push_str(" --resume");
        c
    }

    /// `array.sbatch`: task K (= `$SLURM_ARRAY_TASK_ID`) runs shard K/N into `shards/K`.
    pub fn array_script(&self) -> String {
        let n = self.n;
        let mut s = String::from("#!/bin/bash\n");
        s.push_str(&format!(
            "# Written by `sortie fleet --slurm {n}`: study {:?}, shard K of {n} per array \
             task K.\n# Submit with `sbatch array.sbatch` (submit.sh also queues the merge \
             job after it).\n",
            self.name
        ));
        s.push_str(&format!("#SBATCH --job-name={}\n", job_name(&self.name)));
        s.push_str(&format!("#SBATCH --array={}\n", array_list(&self.run)));
        s.push_str(&format!(
            "#SBATCH --output={}\n",
            self.work.join("logs").join("shard-%a.out").display()
        ));
        s.push_str("#SBATCH --ntasks=1\n");
        if let Some(t) = self.threads {
            s.push_str(&format!("#SBATCH --cpus-per-task={t}\n"));
        }
        self.sbatch_common(&mut s);
        s.push_str("set -euo pipefail\n");
        self.export_data_dir(&mut s);
        s.push_str(
            "k=\"${SLURM_ARRAY_TASK_ID:?runs as a Slurm array task: sbatch array.sbatch}\"\n",
        );
        let threads = match self.threads {
            Some(t) => t.to_string(),
            None => "\"${SLURM_CPUS_PER_TASK:-1}\"".to_string(),
        };
        s.push_str(&format!(
            "exec {} fleet {} --shard \"$k/{n}\" --out {}/\"$k\" --threads {threads}\n",
            q(&self.sortie),
            q(&self.study),
            q(&self.work.join("shards")),
        ));
        s
    }

    /// `merge.sbatch`: fails naming every shard whose folder is missing or incomplete
    /// (no `shard.json`), otherwise merges all N into the results folder.
    pub fn merge_script(&self) -> String {
        let n = self.n;
        let mut s = String::from("#!/bin/bash\n");
        s.push_str(&format!(
            "# Written by `sortie fleet --slurm {n}`: merges the {n} shards of study {:?}.\n\
             # Submit after the array: sbatch --dependency=afterok:<array job id> merge.sbatch\n",
            self.name
        ));
        s.push_str(&format!(
            "#SBATCH --job-name={}-merge\n",
            job_name(&self.name)
        ));
        s.push_str(&format!(
            "#SBATCH --output={}\n",
            self.work.join("logs").join("merge.out").display()
        ));
        s.push_str("#SBATCH --ntasks=1\n");
        self.sbatch_common(&mut s);
        s.push_str("set -euo pipefail\n");
        self.export_data_dir(&mut s);
        s.push_str(&format!("shards={}\n", q(&self.work.join("shards"))));
        s.push_str(&format!("n={n}\nmissing=()\ndirs=()\n"));
        s.push_str(
            "for ((k = 1; k <= n; k++)); do\n  \
               if [ -f \"$shards/$k/shard.json\" ]; then dirs+=(\"$shards/$k\"); else missing+=(\"$k\"); fi\n\
             done\n",
        );
        s.push_str(&format!(
            "if [ \"${{#missing[@]}}\" -gt 0 ]; then\n  \
               for k in \"${{missing[@]}}\"; do\n    \
                 echo \"error: shard $k/$n is missing: $shards/$k has no shard.json (see {}/shard-$k.out)\" >&2\n  \
               done\n  \
               echo \"resubmit the missing shards and a new merge job with: {}\" >&2\n  \
               exit 1\n\
             fi\n",
            dq_escape(&self.work.join("logs").to_string_lossy()),
            dq_escape(&self.resume_command()),
        ));
        s.push_str(&format!(
            "exec {} fleet-merge \"${{dirs[@]}}\" --out {}\n",
            q(&self.sortie),
            q(&self.out)
        ));
        s
    }

    /// `submit.sh`: the array, then the merge job after it (`afterok`); only the merge
    /// job when no shard is to run.
    pub fn submit_script(&self) -> String {
        let mut s = String::from(
            "#!/bin/bash\n# Written by `sortie fleet --slurm`: what it submits, for a dry run \
             (bash submit.sh).\nset -euo pipefail\n",
        );
        let array = q(&self.work.join("array.sbatch"));
        let merge = q(&self.work.join("merge.sbatch"));
        if self.run.is_empty() {
            s.push_str(&format!(
                "merge=$(sbatch --parsable {merge})\necho \"merge job ${{merge%%;*}}\"\n"
            ));
        } else {
            s.push_str(&format!(
                "array=$(sbatch --parsable {array})\narray=${{array%%;*}}\n\
                 merge=$(sbatch --parsable --dependency=afterok:\"$array\" {merge})\n\
                 echo \"array job $array, merge job ${{merge%%;*}}\"\n"
            ));
        }
        s
    }
}

/// The job id in `sbatch --parsable` output (`ID` or `ID;CLUSTER`).
pub fn parse_job_id(stdout: &str) -> Result<u64> {
    let line = stdout.lines().map(str::trim).find(|l| !l.is_empty());
    let id = line.and_then(|l| l.split(';').next()).unwrap_or("");
    id.parse()
        .map_err(|_| anyhow!("sbatch --parsable printed {stdout:?}, expected a job id"))
}

/// `sbatch --parsable [ARGS] SCRIPT`, returning the job id.
pub fn sbatch(args: &[String], script: &Path) -> Result<u64> {
    let out = Command::new("sbatch")
        .arg("--parsable")
        .args(args)
        .arg(script)
        .output()
        .map_err(|e| {
            anyhow!(
                "cannot run sbatch ({e}): is Slurm's client on PATH? `--dry-run` writes the \
                 job scripts without submitting"
            )
        })?;
    if !out.status.success() {
        return Err(anyhow!(
            "sbatch {} failed ({}): {}",
            script.display(),
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        ));
    }
    parse_job_id(&String::from_utf8_lossy(&out.stdout))
}

/// Whether job `id` still has tasks pending or running, by `squeue` (a job Slurm no
/// longer knows, or no `squeue`, counts as not active).
pub fn job_active(id: u64) -> bool {
    Command::new("squeue")
        .args([
            "-h",
            "-o",
            "%i",
            "-t",
            "PENDING,RUNNING,SUSPENDED,CONFIGURING,COMPLETING",
        ])
        .arg(format!("--jobs={id}"))
        .output()
        .is_ok_and(|o| o.status.success() && !o.stdout.iter().all(u8::is_ascii_whitespace))
}

/// `scancel ID`, best effort (the job may be long gone).
pub fn scancel_quietly(id: u64) {
    let _ = Command::new("scancel").arg(id.to_string()).output();
}

/// Writes `work.json`.
pub fn write_work_file(work: &Path, file: &WorkFile) -> Result<()> {
    let path = work.join("work.json");
    let text = serde_json::to_string_pretty(file)? + "\n";
    std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))
}

/// Reads `work.json` if the work folder has one; refuses a folder that exists, is not
/// empty and has none (it was not written by sortie, so nothing in it is touched).
pub fn read_work_file(work: &Path) -> Result<Option<WorkFile>> {
    let path = work.join("work.json");
    match std::fs::read_to_string(&path) {
        Ok(text) => {
            let f: WorkFile =
                serde_json::from_str(&text).map_err(|e| anyhow!("{}: {e}", path.display()))?;
            if f.format != WORK_FORMAT {
                return Err(anyhow!(
                    "{}: format {:?}, expected {WORK_FORMAT:?}",
                    path.display(),
                    f.format
                ));
            }
            Ok(Some(f))
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            let empty = match std::fs::read_dir(work) {
                Ok(mut entries) => entries.next().is_none(),
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => true,
                Err(e) => return Err(anyhow!("{}: {e}", work.display())),
            };
            if empty {
                Ok(None)
            } else {
                Err(anyhow!(
                    "{}: exists and has no work.json, so it was not written by `sortie fleet \
                     --slurm`; choose another --out or move that folder away",
                    work.display()
                ))
            }
        }
        Err(e) => Err(anyhow!("{}: {e}", path.display())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn jobs(run: Vec<u64>) -> Jobs {
        Jobs {
            sortie: "/opt/sortie/bin/sortie".into(),
            study: "/home/me/study's dir/fleet.toml".into(),
            out: "/scratch/res/fleet".into(),
            work: "/scratch/res/fleet.work".into(),
            name: "fleet demo".into(),
            n: 4,
            run,
            partition: Some("short".into()),
            time: Some("0:30:00".into()),
            threads: None,
            data_dir: Some("/data/sortie".into()),
        }
    }

    /// The value of `#SBATCH --key=` in `script`.
    fn directive<'a>(script: &'a str, key: &str) -> Option<&'a str> {
        let prefix = format!("#SBATCH --{key}=");
        script.lines().find_map(|l| l.strip_prefix(prefix.as_str()))
    }

    #[test]
    fn array_lists_compress_runs() {
        assert_eq!(array_list(&[1, 2, 3, 4]), "1-4");
        assert_eq!(array_list(&[1, 2, 3, 5, 7, 8]), "1-3,5,7-8");
        assert_eq!(array_list(&[2]), "2");
        assert_eq!(array_list(&[]), "");
    }

    #[test]
    fn work_dir_is_beside_the_results_folder() {
        assert_eq!(
            work_dir(Path::new("/a/b/fleet")),
            PathBuf::from("/a/b/fleet.work")
        );
    }

    #[test]
    fn quoting_survives_a_shell() {
        for s in ["plain/path", "it's here", "a b", "$HOME", "", "x\"y"] {
            let out = Command::new("sh")
                .arg("-c")
                .arg(format!("printf %s {}", sh_quote(s)))
                .output()
                .unwrap();
            assert_eq!(String::from_utf8_lossy(&out.stdout), s);
        }
    }

    #[test]
    fn array_script_runs_shard_k_of_n_per_task() {
        let s = jobs(vec![1, 2, 3, 4]).array_script();
        assert!(s.starts_with("#!/bin/bash\n"));
        assert_eq!(directive(&s, "array"), Some("1-4"));
        assert_eq!(
            directive(&s, "output"),
            Some("/scratch/res/fleet.work/logs/shard-%a.out")
        );
        assert_eq!(directive(&s, "partition"), Some("short"));
        assert_eq!(directive(&s, "time"), Some("0:30:00"));
        assert_eq!(directive(&s, "job-name"), Some("sortie-fleet_demo"));
        assert_eq!(directive(&s, "cpus-per-task"), None);
        assert!(s.contains("export SORTIE_DATA_DIR=/data/sortie\n"));
        assert!(s.contains(
            "exec /opt/sortie/bin/sortie fleet '/home/me/study'\\''s dir/fleet.toml' \
             --shard \"$k/4\" --out /scratch/res/fleet.work/shards/\"$k\" \
             --threads \"${SLURM_CPUS_PER_TASK:-1}\"\n"
        ));
        // No directive after the first command: sbatch stops reading them there.
        let first_cmd = s.lines().position(|l| l.starts_with("set ")).unwrap();
        assert!(s.lines().skip(first_cmd).all(|l| !l.starts_with("#SBATCH")));
    }

    #[test]
    fn threads_ask_for_that_many_cpus() {
        let mut j = jobs(vec![2, 4]);
        j.threads = Some(3);
        let s = j.array_script();
        assert_eq!(directive(&s, "array"), Some("2,4"));
        assert_eq!(directive(&s, "cpus-per-task"), Some("3"));
        assert!(s.contains("--threads 3\n"));
    }

    /// Runs the merge script under bash with `sortie` replaced by `echo`.
    fn run_merge(present: &[u64]) -> std::process::Output {
        let tmp = tempfile::tempdir().unwrap();
        let mut j = jobs(vec![1, 2, 3, 4]);
        j.sortie = "/bin/echo".into();
        j.work = tmp.path().join("fleet.work");
        j.out = tmp.path().join("fleet");
        for &k in present {
            let d = shard_dir(&j.work, k);
            std::fs::create_dir_all(&d).unwrap();
            std::fs::write(d.join("shard.json"), "{}").unwrap();
        }
        let script = tmp.path().join("merge.sbatch");
        std::fs::write(&script, j.merge_script()).unwrap();
        let out = Command::new("bash").arg(&script).output().unwrap();
        drop(tmp);
        out
    }

    #[test]
    fn merge_script_names_every_missing_shard_and_fails() {
        let o = run_merge(&[1, 3]);
        assert_eq!(o.status.code(), Some(1));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains("error: shard 2/4 is missing"), "{err}");
        assert!(err.contains("error: shard 4/4 is missing"), "{err}");
        assert!(!err.contains("shard 1/4"), "{err}");
        assert!(
            err.contains("--slurm 4 --partition short --time 0:30:00 --resume"),
            "{err}"
        );
        assert!(o.stdout.is_empty(), "no merge ran");
    }

    #[test]
    fn merge_script_merges_all_shards_in_order() {
        let o = run_merge(&[1, 2, 3, 4]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let line = String::from_utf8_lossy(&o.stdout);
        let words: Vec<&str> = line.split_whitespace().collect();
        assert_eq!(words[0], "fleet-merge");
        for (k, w) in words[1..5].iter().enumerate() {
            assert!(w.ends_with(&format!("fleet.work/shards/{}", k + 1)), "{w}");
        }
        assert_eq!(words[5], "--out");
        assert!(words[6].ends_with("/fleet"));
    }

    #[test]
    fn submit_script_chains_the_merge_after_the_array() {
        let s = jobs(vec![1, 2, 3, 4]).submit_script();
        assert!(s.contains("array=$(sbatch --parsable /scratch/res/fleet.work/array.sbatch)"));
        assert!(s.contains(
            "sbatch --parsable --dependency=afterok:\"$array\" \
             /scratch/res/fleet.work/merge.sbatch"
        ));
        let s = jobs(vec![]).submit_script();
        assert!(!s.contains("array.sbatch") && !s.contains("dependency"));
    }

    #[test]
    fn parsable_output_gives_the_job_id() {
        assert_eq!(parse_job_id("1234\n").unwrap(), 1234);
        assert_eq!(parse_job_id("77;cluster-a\n").unwrap(), 77);
        assert!(parse_job_id("Submitted batch job 5\n").is_err());
        assert!(parse_job_id("").is_err());
    }

    #[test]
    fn bad_partition_time_and_paths_are_refused() {
        assert!(check_partition("short,long").is_ok());
        assert!(check_partition("a b").is_err());
        for ok in ["30", "10:00", "1:00:00", "2-12", "2-12:30", "1-0:0:0"] {
            assert!(check_time(ok).is_ok(), "{ok}");
        }
        for bad in ["", "1h", "1:2:3:4", "-5", "1-", "x-1"] {
            assert!(check_time(bad).is_err(), "{bad}");
        }
        assert!(check_sbatch_path(Path::new("/a/b.work"), "--out").is_ok());
        let e = check_sbatch_path(Path::new("/a b/x"), "--out").unwrap_err();
        assert!(e.to_string().starts_with("--out: /a b/x"), "{e}");
        assert!(check_sbatch_path(Path::new("/a%b"), "--out").is_err());
    }
}
