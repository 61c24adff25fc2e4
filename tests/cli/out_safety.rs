//! `--out` never destroys a folder sortie did not write, for every command that takes it:
//! a user's folder is refused (exit 2) and kept byte for byte, an empty folder is filled,
//! sortie's own earlier results are replaced, results with a file added are refused;
//! leftovers of a killed run are removed only when they are sortie's and for the same
//! folder; SIGINT/SIGTERM remove the temporary folder and leave `--out` as it was.

use crate::common;

use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use common::*;

const MANIFEST: &str = ".sortie-manifest.json";
const MARKER: &str = ".sortie-temporary";

fn run(args: &[String]) -> Output {
    let a: Vec<&str> = args.iter().map(String::as_str).collect();
    sortie(&a)
}

fn s(p: &Path) -> String {
    p.to_str().unwrap().to_string()
}

/// Every file under `dir` with its bytes, in path order.
fn snapshot(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut v = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let bytes = fs::read(&p).unwrap();
                v.push((p, bytes));
            }
        }
    }
    v.sort();
    v
}

/// No `.NAME.tmp-*` or `.NAME.old-*` sibling of `out` remains.
fn assert_no_temporaries(out: &Path) {
    let name = out.file_name().unwrap().to_string_lossy().into_owned();
    for e in fs::read_dir(out.parent().unwrap()).unwrap() {
        let n = e.unwrap().file_name().to_string_lossy().into_owned();
        assert!(
            !n.starts_with(&format!(".{name}.tmp-")) && !n.starts_with(&format!(".{name}.old-")),
            "leftover {n}"
        );
    }
}

/// Exit 2, a message naming the folder, `needle` and what to do; no panic; no temporary.
fn assert_refused(o: &Output, out: &Path, needle: &str) {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(2), "stderr: {err}");
    assert!(err.contains(&out.display().to_string()), "{err}");
    assert!(err.contains(needle), "expected {needle:?} in: {err}");
    assert!(err.contains("choose another --out"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    assert_no_temporaries(out);
}

/// A user's folder (a thesis with figures) at `out`; returns its snapshot.
fn user_folder(out: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    fs::create_dir_all(out.join("figures")).unwrap();
    let bytes: Vec<u8> = (0..=255u8).cycle().take(4096).collect();
    fs::write(out.join("thesis.tex"), &bytes).unwrap();
    fs::write(out.join("figures/plot.pdf"), b"%PDF-1.5 mine").unwrap();
    snapshot(out)
}

/// The refusal of a user's folder, which happens before any input is read (so it needs
/// no data and the other arguments need not exist).
fn refuses_a_user_folder(args: impl Fn(&str) -> Vec<String>) {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("thesis");
    let before = user_folder(&out);
    let o = run(&args(&s(&out)));
    assert_refused(&o, &out, "first entry: `figures`");
    assert_eq!(snapshot(&out), before, "the user's folder changed");
}

/// The whole cycle for one command: an empty folder is filled (`code`, `result` written,
/// listed in the manifest with the command); sortie's own results are replaced (a stale
/// `result` is rewritten); a file added by the user makes the folder refused, and neither
/// that file nor sortie's results change.
fn full_cycle(command: &str, args: impl Fn(&str) -> Vec<String>, code: i32, result: &str) {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("res");
    fs::create_dir(&out).unwrap();
    let o = run(&args(&s(&out)));
    assert_eq!(o.status.code(), Some(code), "{command}: {}", stderr(&o));
    assert!(out.join(result).is_file(), "{command}: no {result}");
    let m = read_json(&out.join(MANIFEST));
    assert_eq!(m["tool"], "sortie");
    assert!(
        m.get("command").is_none(),
        "{command}: the manifest names no command"
    );
    let files: Vec<&str> = m["files"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f.as_str().unwrap())
        .collect();
    assert!(files.contains(&result), "{files:?}");
    // Exactly what is in the folder (besides the manifest) is listed.
    let mut present: Vec<String> = snapshot(&out)
        .into_iter()
        .map(|(p, _)| p.strip_prefix(&out).unwrap().to_string_lossy().into_owned())
        .filter(|p| p != MANIFEST)
        .collect();
    present.sort();
    let mut listed_files: Vec<String> = files
        .iter()
        .filter(|f| !f.ends_with('/'))
        .map(|f| f.to_string())
        .collect();
    listed_files.sort();
    assert_eq!(present, listed_files);

    // Sortie's own results: replaced.
    fs::write(out.join(result), "stale").unwrap();
    let o = run(&args(&s(&out)));
    assert_eq!(o.status.code(), Some(code), "{command}: {}", stderr(&o));
    assert_ne!(fs::read(out.join(result)).unwrap(), b"stale");
    assert_no_temporaries(&out);

    // A file added by the user: refused, everything kept.
    fs::write(out.join("notes.txt"), "my notes").unwrap();
    let before = snapshot(&out);
    let o = run(&args(&s(&out)));
    assert_refused(&o, &out, "`notes.txt` is not in its .sortie-manifest.json");
    assert_eq!(snapshot(&out), before);
}

fn owned(v: &[&str]) -> Vec<String> {
    v.iter().map(|a| a.to_string()).collect()
}

const VEHICLE: &str = "missions/vehicles/quad-4s2p.toml";
const INPUTS: &str = "missions/inputs/hover-climb-60s.csv";

fn simulate(out: &str) -> Vec<String> {
    owned(&[
        "simulate",
        "--vehicle",
        VEHICLE,
        "--inputs",
        INPUTS,
        "--out",
        out,
    ])
}

#[test]
fn simulate_out_safety() {
    refuses_a_user_folder(simulate);
    full_cycle("simulate", simulate, 0, "summary.json");
}

#[test]
fn check_out_safety() {
    let check = |out: &str| owned(&["check", "missions/figure8.toml", "--out", out]);
    refuses_a_user_folder(check);
    full_cycle("check", check, 0, "summary.json");
}

#[test]
fn optimize_out_safety() {
    let optimize = |out: &str| {
        owned(&[
            "optimize",
            "missions/figure8.toml",
            "--grid",
            "150",
            "--objective",
            "time",
            "--out",
            out,
        ])
    };
    refuses_a_user_folder(optimize);
    full_cycle("optimize", optimize, 0, "summary.json");
}

/// A small electrical fleet study (no data needed) in `dir`, with `samples` samples.
fn study(dir: &Path, samples: u64) -> PathBuf {
    let text = format!(
        r#"name = "out-safety"
vehicle = {:?}
samples = {samples}
seed = 5
evaluate = "electrical"
max_time_s = 240
[workload]
kind = "inputs"
mode = "endurance"
file = {:?}
laps = 3
[parameters]
capacity_fade = {{ dist = "uniform", min = 0.0, max = 0.5 }}
"#,
        s(&root().join(VEHICLE)),
        s(&root().join(INPUTS)),
    );
    let p = dir.join("study.toml");
    fs::write(&p, text).unwrap();
    p
}

#[test]
fn fleet_and_fleet_merge_out_safety() {
    let tmp = tempfile::tempdir().unwrap();
    let st = s(&study(tmp.path(), 5));
    let fleet = |out: &str| owned(&["fleet", &st, "--out", out]);
    refuses_a_user_folder(fleet);
    full_cycle("fleet", fleet, 0, "samples.csv");

    let shard = tmp.path().join("shard");
    let o = run(&owned(&[
        "fleet",
        &st,
        "--shard",
        "1/1",
        "--out",
        &s(&shard),
    ]));
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let merge = |out: &str| owned(&["fleet-merge", &s(&shard), "--out", out]);
    refuses_a_user_folder(merge);
    full_cycle("fleet-merge", merge, 0, "samples.csv");
}

#[test]
fn replay_out_safety() {
    // Refused before the (absent) log and propeller files are read.
    refuses_a_user_folder(|out| {
        owned(&[
            "replay",
            "--log",
            "no-such-log.csv",
            "--prop",
            "no-such-prop.dat",
            "--out",
            out,
        ])
    });
    let Some(data) = data_dir("replay_out_safety") else {
        return;
    };
    let log = s(&data.join("neurobem_segments/merged_2021-02-23-10-48-03_seg_2_bemnn.csv"));
    let prop = s(&data.join("apc_propellers/PER3_5x37E-3.dat"));
    let replay = |out: &str| owned(&["replay", "--log", &log, "--prop", &prop, "--out", out]);
    full_cycle("replay", replay, 0, "summary.json");
}

#[test]
fn validate_out_safety() {
    refuses_a_user_folder(|out| {
        owned(&[
            "validate",
            "--log",
            "no-such-log.csv",
            "--vehicle",
            "missions/vehicles/m100.toml",
            "--out",
            out,
        ])
    });
    let Some(data) = data_dir("validate_out_safety") else {
        return;
    };
    let log = s(&data.join("m100_delivery_energy/flights_csv/88.csv"));
    let validate = |out: &str| {
        owned(&[
            "validate",
            "--log",
            &log,
            "--vehicle",
            "missions/vehicles/m100.toml",
            "--out",
            out,
        ])
    };
    full_cycle("validate", validate, 0, "summary.json");
}

#[test]
fn validate_set_out_safety() {
    refuses_a_user_folder(|out| {
        owned(&[
            "validate-set",
            "no-such-folder",
            "--vehicle",
            "missions/vehicles/m100.toml",
            "--out",
            out,
        ])
    });
    let Some(data) = data_dir("validate_set_out_safety") else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let logs = tmp.path().join("logs");
    fs::create_dir(&logs).unwrap();
    fs::copy(
        data.join("m100_delivery_energy/flights_csv/88.csv"),
        logs.join("88.csv"),
    )
    .unwrap();
    let set = |out: &str| {
        owned(&[
            "validate-set",
            &s(&logs),
            "--vehicle",
            "missions/vehicles/m100.toml",
            "--out",
            out,
        ])
    };
    full_cycle("validate-set", set, 0, "flights.csv");
}

#[test]
fn a_file_or_a_symbolic_link_as_out_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("file");
    fs::write(&file, "mine").unwrap();
    assert_refused(&run(&simulate(&s(&file))), &file, "not a folder");
    assert_eq!(fs::read(&file).unwrap(), b"mine");

    // A link to sortie's own results is still refused: the link is not sortie's.
    let real = tmp.path().join("real");
    let o = run(&simulate(&s(&real)));
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let before = snapshot(&real);
    let link = tmp.path().join("link");
    std::os::unix::fs::symlink(&real, &link).unwrap();
    assert_refused(&run(&simulate(&s(&link))), &link, "symbolic link");
    assert!(fs::symlink_metadata(&link)
        .unwrap()
        .file_type()
        .is_symlink());
    assert_eq!(snapshot(&real), before);
}

/// The PID of a process that has exited (spawned and reaped here).
fn dead_pid() -> u32 {
    let mut child = Command::new("true").spawn().unwrap();
    let pid = child.id();
    child.wait().unwrap();
    pid
}

#[test]
fn leftovers_of_a_killed_run_are_removed_by_the_next_run_into_the_same_folder_only() {
    let tmp = tempfile::tempdir().unwrap();
    let dead = dead_pid();
    let mk = |name: &str, marker: bool| {
        let d = tmp.path().join(name);
        fs::create_dir(&d).unwrap();
        fs::write(d.join("timeseries.csv"), "t_s\n0\n").unwrap();
        if marker {
            fs::write(d.join(MARKER), "").unwrap();
        }
        d
    };
    let ours = mk(&format!(".res.tmp-{dead}-0"), true);
    let other = mk(&format!(".other.tmp-{dead}-0"), true);
    let unmarked = mk(&format!(".res.tmp-{dead}-1"), false);
    let out = tmp.path().join("res");
    let o = run(&simulate(&s(&out)));
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(!ours.exists(), "sortie's leftover for `res` stays");
    assert!(
        other.join(MARKER).is_file(),
        "a leftover for another folder was removed"
    );
    assert!(
        unmarked.join("timeseries.csv").is_file(),
        "an unmarked folder was removed"
    );
    assert!(out.join("summary.json").is_file());
}

/// Starts a long fleet run into `out`, waits until its temporary folder exists, sends
/// `signal`, and returns the exit status.
fn interrupt(out: &Path, study: &Path, signal: i32) -> std::process::ExitStatus {
    let mut child = Command::new(env!("CARGO_BIN_EXE_sortie"))
        .args(["fleet", &s(study), "--threads", "1", "--out", &s(out)])
        .current_dir(root())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let prefix = format!(
        ".{}.tmp-{}-",
        out.file_name().unwrap().to_string_lossy(),
        child.id()
    );
    loop {
        let found = fs::read_dir(out.parent().unwrap()).unwrap().any(|e| {
            e.unwrap()
                .file_name()
                .to_string_lossy()
                .starts_with(&prefix)
        });
        if found {
            break;
        }
        if let Some(status) = child.try_wait().unwrap() {
            panic!("the run ended ({status}) before its temporary folder was seen");
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    // SAFETY: sends a signal to our own child process.
    assert_eq!(unsafe { libc::kill(child.id() as libc::pid_t, signal) }, 0);
    child.wait().unwrap()
}

#[test]
fn sigint_and_sigterm_remove_the_temporary_folder_and_leave_out_untouched() {
    let tmp = tempfile::tempdir().unwrap();
    // Long enough never to finish before the signal: a million samples.
    let study = study(tmp.path(), 1_000_000);
    for (signal, code) in [(libc::SIGINT, 130), (libc::SIGTERM, 143)] {
        // Absent target: stays absent.
        let out = tmp.path().join(format!("absent-{signal}"));
        let status = interrupt(&out, &study, signal);
        assert_eq!(status.code(), Some(code), "{status}");
        assert!(!out.exists());
        assert_no_temporaries(&out);

        // Earlier results: kept as they were.
        let out = tmp.path().join(format!("earlier-{signal}"));
        let o = run(&simulate(&s(&out)));
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        let before = snapshot(&out);
        let status = interrupt(&out, &study, signal);
        assert_eq!(status.code(), Some(code), "{status}");
        assert_eq!(snapshot(&out), before);
        assert_no_temporaries(&out);
    }
}
