//! `sortie fleet --slurm N` end to end, through the real binary: the job scripts it
//! writes, run by hand as Slurm would run them, merge to the bytes of a one-machine run;
//! the merge job names a missing shard; `--resume` runs only the missing ones; the
//! submission chains the merge job after the array (with a stand-in `sbatch`). The real
//! Slurm run is `deploy/slurm/test-local.sh`.

use crate::common;

use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use common::{listing, stderr, stdout};

const SORTIE: &str = env!("CARGO_BIN_EXE_sortie");

/// A small electrical study on the shipped inputs file (no data folder needed), in `dir`.
fn small_study(dir: &Path, seed: u64) -> PathBuf {
    let m = common::root().join("missions");
    let text = format!(
        r#"name = "small"
vehicle = {:?}
samples = 11
seed = {seed}
evaluate = "electrical"
max_time_s = 120
[workload]
kind = "inputs"
mode = "endurance"
file = {:?}
laps = 2
[parameters]
capacity_fade = {{ dist = "uniform", min = 0.0, max = 0.9 }}
r_growth = {{ dist = "normal", mean = 1.5, sd = 0.5, min = 1.0, max = 4.0 }}
"#,
        m.join("vehicles/quad-4s2p.toml").display().to_string(),
        m.join("inputs/hover-climb-60s.csv").display().to_string(),
    );
    let p = dir.join(format!("small-{seed}.toml"));
    fs::write(&p, text).unwrap();
    p
}

/// A folder of stand-ins for `sbatch`, `squeue` and `scancel`: each appends its
/// arguments to `calls.log`; `sbatch --parsable` prints 101;cluster, then 102, ….
fn fake_slurm(dir: &Path) -> PathBuf {
    let bin = dir.join("fakebin");
    fs::create_dir_all(&bin).unwrap();
    let log = dir.join("calls.log");
    let script = |name: &str, body: &str| {
        let p = bin.join(name);
        fs::write(
            &p,
            format!(
                "#!/bin/sh\nPATH=/usr/bin:/bin\necho \"{name} $*\" >> '{}'\n{body}\n",
                log.display()
            ),
        )
        .unwrap();
        use std::os::unix::fs::PermissionsExt;
        fs::set_permissions(&p, fs::Permissions::from_mode(0o755)).unwrap();
    };
    let counter = dir.join("next-id");
    fs::write(&counter, "101").unwrap();
    script(
        "sbatch",
        &format!(
            "id=$(cat '{c}'); echo $((id + 1)) > '{c}'\n\
             if [ \"$id\" = 101 ]; then echo \"$id;cluster\"; else echo \"$id\"; fi",
            c = counter.display()
        ),
    );
    script("squeue", "exit 0");
    script("scancel", "exit 0");
    bin
}

/// Runs sortie with `args` and PATH = `path`.
fn sortie_with_path(args: &[&str], path: &str) -> Output {
    Command::new(SORTIE)
        .args(args)
        .env("PATH", path)
        .current_dir(common::root())
        .output()
        .unwrap()
}

fn ok(o: &Output) {
    assert!(
        o.status.success(),
        "exit {:?}\nstdout: {}\nstderr: {}",
        o.status.code(),
        stdout(o),
        stderr(o)
    );
}

/// Runs a job script with bash, as Slurm would (with `SLURM_ARRAY_TASK_ID` for a task).
fn run_job(script: &Path, task: Option<u64>) -> Output {
    let mut c = Command::new("bash");
    c.arg(script).env_remove("SLURM_ARRAY_TASK_ID");
    if let Some(k) = task {
        c.env("SLURM_ARRAY_TASK_ID", k.to_string());
    }
    c.output().unwrap()
}

/// `#SBATCH --key=value` lines of a script, as (key, value).
fn directives(script: &str) -> Vec<(String, String)> {
    script
        .lines()
        .filter_map(|l| l.strip_prefix("#SBATCH --"))
        .map(|d| {
            let (k, v) = d.split_once('=').unwrap_or((d, ""));
            (k.to_string(), v.to_string())
        })
        .collect()
}

fn directive(script: &str, key: &str) -> Option<String> {
    directives(script)
        .into_iter()
        .find(|(k, _)| k == key)
        .map(|(_, v)| v)
}

#[test]
fn dry_run_writes_the_scripts_and_submits_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let study = small_study(tmp.path(), 5);
    let bin = fake_slurm(tmp.path());
    let out = tmp.path().join("res");
    let o = sortie_with_path(
        &[
            "fleet",
            study.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--slurm",
            "3",
            "--partition",
            "short",
            "--time",
            "0:10:00",
            "--dry-run",
        ],
        bin.to_str().unwrap(),
    );
    ok(&o);
    assert!(
        !tmp.path().join("calls.log").exists(),
        "a dry run calls no Slurm command"
    );
    assert!(
        stdout(&o).contains("shards to run 1-3 of 3"),
        "{}",
        stdout(&o)
    );
    assert!(!out.exists(), "nothing merged yet");
    let work = tmp.path().join("res.work");
    let array = fs::read_to_string(work.join("array.sbatch")).unwrap();
    assert_eq!(directive(&array, "array").as_deref(), Some("1-3"));
    assert_eq!(directive(&array, "partition").as_deref(), Some("short"));
    assert_eq!(directive(&array, "time").as_deref(), Some("0:10:00"));
    assert_eq!(
        directive(&array, "output"),
        Some(format!("{}/logs/shard-%a.out", work.display()))
    );
    let study_abs = fs::canonicalize(&study).unwrap();
    let sortie_abs = fs::canonicalize(SORTIE).unwrap();
    assert!(
        array.contains(&format!(
            "exec {} fleet {} --shard \"$k/3\" --out {}/shards/\"$k\"",
            sortie_abs.display(),
            study_abs.display(),
            work.display()
        )),
        "{array}"
    );
    let merge = fs::read_to_string(work.join("merge.sbatch")).unwrap();
    assert_eq!(directive(&merge, "array"), None);
    assert!(merge.contains(&format!(
        "fleet-merge \"${{dirs[@]}}\" --out {}",
        out.display()
    )));
    let submit = fs::read_to_string(work.join("submit.sh")).unwrap();
    assert!(
        submit.contains(&format!(
            "--dependency=afterok:\"$array\" {}/merge.sbatch",
            work.display()
        )),
        "{submit}"
    );
    let w = common::read_json(&work.join("work.json"));
    assert_eq!(w["shards"], 3);
    assert_eq!(w["array_job"], serde_json::Value::Null);
}

#[test]
fn scripts_run_by_hand_merge_to_the_one_machine_bytes_and_resume_runs_only_missing_shards() {
    let tmp = tempfile::tempdir().unwrap();
    let study = small_study(tmp.path(), 5);
    let s = study.to_str().unwrap();
    let out = tmp.path().join("res");
    let work = tmp.path().join("res.work");
    let path = std::env::var("PATH").unwrap_or_default();
    ok(&sortie_with_path(
        &[
            "fleet",
            s,
            "--out",
            out.to_str().unwrap(),
            "--slurm",
            "3",
            "--dry-run",
        ],
        &path,
    ));
    // A task run outside Slurm refuses, naming the variable.
    let o = run_job(&work.join("array.sbatch"), None);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("SLURM_ARRAY_TASK_ID"), "{}", stderr(&o));
    for k in [1, 3] {
        ok(&run_job(&work.join("array.sbatch"), Some(k)));
    }
    // Shard 2 "failed": the merge job fails naming it, and writes nothing.
    let o = run_job(&work.join("merge.sbatch"), None);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(err.contains("error: shard 2/3 is missing"), "{err}");
    assert!(
        !err.contains("shard 1/3") && !err.contains("shard 3/3"),
        "{err}"
    );
    assert!(err.contains("--slurm 3 --resume"), "{err}");
    assert!(!out.exists());

    // --resume lists only the missing shard.
    let o = sortie_with_path(
        &[
            "fleet",
            s,
            "--out",
            out.to_str().unwrap(),
            "--slurm",
            "3",
            "--resume",
            "--dry-run",
        ],
        &path,
    );
    ok(&o);
    assert!(
        stdout(&o).contains("shards to run 2 of 3"),
        "{}",
        stdout(&o)
    );
    let array = fs::read_to_string(work.join("array.sbatch")).unwrap();
    assert_eq!(directive(&array, "array").as_deref(), Some("2"));
    ok(&run_job(&work.join("array.sbatch"), Some(2)));
    ok(&run_job(&work.join("merge.sbatch"), None));

    // The merged folder is, file for file, the one-machine run of the study.
    let whole = tmp.path().join("whole");
    ok(&sortie_with_path(
        &[
            "fleet",
            s,
            "--out",
            whole.to_str().unwrap(),
            "--threads",
            "2",
        ],
        &path,
    ));
    let a = listing(&whole);
    let b = listing(&out);
    assert_eq!(
        a.iter().map(|f| &f.0).collect::<Vec<_>>(),
        b.iter().map(|f| &f.0).collect::<Vec<_>>()
    );
    for ((name, x), (_, y)) in a.iter().zip(&b) {
        assert!(
            x == y,
            "{name}: the Slurm merge and the one-machine run differ"
        );
    }

    // A shard of another study (other seed) in place of shard 3 is not complete for
    // this one; with all three complete, --resume runs no shard, only the merge.
    let other = small_study(tmp.path(), 6);
    let shard3 = work.join("shards/3");
    ok(&sortie_with_path(
        &[
            "fleet",
            other.to_str().unwrap(),
            "--out",
            shard3.to_str().unwrap(),
            "--shard",
            "3/3",
        ],
        &path,
    ));
    let o = sortie_with_path(
        &[
            "fleet",
            s,
            "--out",
            out.to_str().unwrap(),
            "--slurm",
            "3",
            "--resume",
            "--dry-run",
        ],
        &path,
    );
    ok(&o);
    assert!(
        stdout(&o).contains("shards to run 3 of 3"),
        "{}",
        stdout(&o)
    );
    ok(&run_job(&work.join("array.sbatch"), Some(3)));
    let o = sortie_with_path(
        &[
            "fleet",
            s,
            "--out",
            out.to_str().unwrap(),
            "--slurm",
            "3",
            "--resume",
            "--dry-run",
        ],
        &path,
    );
    ok(&o);
    assert!(
        stdout(&o).contains("shards to run none of 3"),
        "{}",
        stdout(&o)
    );
    assert!(!work.join("array.sbatch").exists());
    assert!(!fs::read_to_string(work.join("submit.sh"))
        .unwrap()
        .contains("array"));
}

#[test]
fn submission_chains_the_merge_job_after_the_array() {
    let tmp = tempfile::tempdir().unwrap();
    let study = small_study(tmp.path(), 5);
    let bin = fake_slurm(tmp.path());
    let out = tmp.path().join("res");
    let o = sortie_with_path(
        &[
            "fleet",
            study.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--slurm",
            "4",
            "--threads",
            "2",
        ],
        bin.to_str().unwrap(),
    );
    ok(&o);
    let so = stdout(&o);
    assert!(so.contains("array job 101: shards 1-4 of 4"), "{so}");
    assert!(so.contains("merge job 102 after array job 101"), "{so}");
    let work = tmp.path().join("res.work");
    let calls = fs::read_to_string(tmp.path().join("calls.log")).unwrap();
    let lines: Vec<&str> = calls.lines().collect();
    assert_eq!(
        lines,
        [
            format!("sbatch --parsable {}/array.sbatch", work.display()),
            format!(
                "sbatch --parsable --dependency=afterok:101 {}/merge.sbatch",
                work.display()
            ),
        ],
        "{calls}"
    );
    let array = fs::read_to_string(work.join("array.sbatch")).unwrap();
    assert_eq!(directive(&array, "cpus-per-task").as_deref(), Some("2"));
    let w = common::read_json(&work.join("work.json"));
    assert_eq!(w["array_job"], 101);
    assert_eq!(w["merge_job"], 102);

    // Resubmitting asks squeue whether array job 101 is still active (the stand-in
    // says no), cancels the old merge job 102, and chains the new pair.
    let o = sortie_with_path(
        &[
            "fleet",
            study.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--slurm",
            "4",
            "--resume",
        ],
        bin.to_str().unwrap(),
    );
    ok(&o);
    let calls = fs::read_to_string(tmp.path().join("calls.log")).unwrap();
    let lines: Vec<&str> = calls.lines().skip(2).collect();
    assert!(
        lines[0].starts_with("squeue ") && lines[0].ends_with("--jobs=101"),
        "{calls}"
    );
    assert_eq!(lines[1], "scancel 102", "{calls}");
    assert_eq!(
        lines[3],
        format!(
            "sbatch --parsable --dependency=afterok:103 {}/merge.sbatch",
            work.display()
        ),
        "{calls}"
    );
}

#[test]
fn bad_slurm_options_exit_2_naming_them() {
    let tmp = tempfile::tempdir().unwrap();
    let study = small_study(tmp.path(), 5);
    let s = study.to_str().unwrap();
    let out = tmp.path().join("res");
    let o_ = out.to_str().unwrap();
    let empty = tmp.path().join("empty-path");
    fs::create_dir_all(&empty).unwrap();
    let path = std::env::var("PATH").unwrap_or_default();
    let cases: [(&[&str], &str); 6] = [
        (&["--slurm", "0", "--dry-run"], "at least 1"),
        (
            &["--slurm", "12", "--dry-run"],
            "more shards than the study's 11 samples",
        ),
        (&["--slurm", "2", "--time", "1h", "--dry-run"], "--time"),
        (
            &["--slurm", "2", "--partition", "a b", "--dry-run"],
            "--partition",
        ),
        (&["--partition", "short"], "--slurm"),
        (&["--slurm", "2", "--shard", "1/2"], "--shard"),
    ];
    for (extra, needle) in cases {
        let mut args = vec!["fleet", s, "--out", o_];
        args.extend_from_slice(extra);
        let o = sortie_with_path(&args, &path);
        assert_eq!(o.status.code(), Some(2), "{extra:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(needle), "{extra:?}: {}", stderr(&o));
        assert!(!tmp.path().join("res.work").exists(), "{extra:?}");
    }
    // No sbatch on PATH and no --dry-run: a message, exit 2.
    let o = sortie_with_path(
        &["fleet", s, "--out", o_, "--slurm", "2"],
        empty.to_str().unwrap(),
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("sbatch"), "{}", stderr(&o));
    assert!(!stderr(&o).contains("panicked"));
    // A folder at DIR.work that sortie did not write is refused and left as it was.
    let work = tmp.path().join("other.work");
    fs::create_dir_all(&work).unwrap();
    fs::write(work.join("notes.txt"), "mine").unwrap();
    let other = tmp.path().join("other");
    let o = sortie_with_path(
        &[
            "fleet",
            s,
            "--out",
            other.to_str().unwrap(),
            "--slurm",
            "2",
            "--dry-run",
        ],
        &path,
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("not written by `sortie fleet"),
        "{}",
        stderr(&o)
    );
    let names: Vec<_> = fs::read_dir(&work)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, ["notes.txt"]);
    assert_eq!(fs::read_to_string(work.join("notes.txt")).unwrap(), "mine");
}
