//! `deploy/k8s/`: the Indexed Job manifest, rendered by `deploy/k8s/render.sh`, checked
//! against the Kubernetes Job schema's required fields and types (batch/v1; no live
//! cluster is available here), and its containers' commands run here as the kubelet
//! would run them (`/bin/sh -c`, the manifest's env, `JOB_COMPLETION_INDEX` = 0..N−1):
//! the merge of the shards they write equals a one-machine run, byte for byte.

use crate::common;

use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use yaml_rust2::{Yaml, YamlLoader};

fn render(args: &[&str]) -> Output {
    Command::new("bash")
        .arg(common::root().join("deploy/k8s/render.sh"))
        .args(args)
        .output()
        .unwrap()
}

fn render_docs(args: &[&str]) -> Vec<Yaml> {
    let o = render(args);
    assert!(o.status.success(), "render.sh: {}", common::stderr(&o));
    YamlLoader::load_from_str(&common::stdout(&o)).expect("the manifest is YAML")
}

/// An RFC 1123 DNS label (container, volume, port names): ≤ 63 characters.
fn dns_label(s: &str) -> bool {
    !s.is_empty()
        && s.len() <= 63
        && s.bytes()
            .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'-')
        && !s.starts_with('-')
        && !s.ends_with('-')
}

/// An RFC 1123 DNS subdomain (object names): ≤ 253 characters of dot-separated labels.
fn dns_subdomain(s: &str) -> bool {
    s.len() <= 253 && s.split('.').all(dns_label)
}

/// The problems of `doc` as a Kubernetes batch/v1 Job: the schema's required fields, the
/// types the API server insists on (strings where it wants strings, integers where it
/// wants integers), and the Job controller's rules (restartPolicy, Indexed completions).
fn job_problems(doc: &Yaml) -> Vec<String> {
    let mut p = Vec::new();
    let mut need = |ok: bool, what: &str| {
        if !ok {
            p.push(what.to_string());
        }
    };
    need(
        doc["apiVersion"].as_str() == Some("batch/v1"),
        "apiVersion: batch/v1",
    );
    need(doc["kind"].as_str() == Some("Job"), "kind: Job");
    let name = doc["metadata"]["name"].as_str().unwrap_or("");
    // The Job controller labels pods with the job name: ≤ 63 characters.
    need(dns_label(name), "metadata.name: a DNS label");
    for (where_, labels) in [
        ("metadata.labels", &doc["metadata"]["labels"]),
        (
            "template labels",
            &doc["spec"]["template"]["metadata"]["labels"],
        ),
    ] {
        if let Some(h) = labels.as_hash() {
            for (k, v) in h {
                need(
                    k.as_str().is_some() && v.as_str().is_some(),
                    &format!("{where_}: string keys and values"),
                );
            }
        }
    }
    let spec = &doc["spec"];
    need(spec.as_hash().is_some(), "spec");
    for key in ["completions", "parallelism", "backoffLimit"] {
        let v = &spec[key];
        need(
            v.is_badvalue() || v.as_i64().is_some_and(|n| n >= 0),
            &format!("spec.{key}: a whole number ≥ 0"),
        );
    }
    match &spec["completionMode"] {
        Yaml::BadValue => {}
        m if m.as_str() == Some("NonIndexed") => {}
        m if m.as_str() == Some("Indexed") => {
            // Indexed Jobs must say how many indexes there are.
            need(
                spec["completions"].as_i64().is_some_and(|n| n >= 1),
                "spec.completions: required (≥ 1) with completionMode Indexed",
            );
        }
        _ => need(false, "spec.completionMode: Indexed or NonIndexed"),
    }
    let pod = &spec["template"]["spec"];
    need(
        matches!(pod["restartPolicy"].as_str(), Some("Never" | "OnFailure")),
        "spec.template.spec.restartPolicy: Never or OnFailure for a Job",
    );
    let volumes: Vec<&str> = pod["volumes"]
        .as_vec()
        .map(|v| v.iter().filter_map(|v| v["name"].as_str()).collect())
        .unwrap_or_default();
    if let Some(vs) = pod["volumes"].as_vec() {
        for v in vs {
            need(
                dns_label(v["name"].as_str().unwrap_or("")),
                "volumes[].name",
            );
            if !v["persistentVolumeClaim"].is_badvalue() {
                need(
                    v["persistentVolumeClaim"]["claimName"]
                        .as_str()
                        .is_some_and(dns_subdomain),
                    "volumes[].persistentVolumeClaim.claimName",
                );
            }
        }
    }
    let containers = pod["containers"].as_vec();
    need(
        containers.is_some_and(|c| !c.is_empty()),
        "spec.template.spec.containers: at least one",
    );
    for c in containers.into_iter().flatten() {
        need(
            dns_label(c["name"].as_str().unwrap_or("")),
            "containers[].name",
        );
        need(
            c["image"].as_str().is_some_and(|s| !s.is_empty()),
            "containers[].image",
        );
        for key in ["command", "args"] {
            if let Some(v) = c[key].as_vec() {
                need(
                    v.iter().all(|s| s.as_str().is_some()),
                    &format!("containers[].{key}: strings"),
                );
            }
        }
        for e in c["env"].as_vec().into_iter().flatten() {
            need(
                e["name"].as_str().is_some_and(|s| !s.is_empty()),
                "env[].name",
            );
            need(
                e["value"].is_badvalue() || e["value"].as_str().is_some(),
                "env[].value: a string",
            );
        }
        for kind in ["requests", "limits"] {
            if let Some(h) = c["resources"][kind].as_hash() {
                for v in h.values() {
                    need(v.as_str().is_some(), "resources: quantities as strings");
                }
            }
        }
        for m in c["volumeMounts"].as_vec().into_iter().flatten() {
            let n = m["name"].as_str().unwrap_or("");
            need(
                volumes.contains(&n),
                "volumeMounts[].name: a volume of the pod",
            );
            need(
                m["mountPath"].as_str().is_some_and(|s| s.starts_with('/')),
                "volumeMounts[].mountPath: absolute",
            );
        }
    }
    p
}

const DEMO: [&str; 10] = [
    "--image",
    "registry.example/sortie:0.1",
    "--study",
    "/work/study/fleet-demo.toml",
    "--shards",
    "16",
    "--parallelism",
    "4",
    "--pvc",
    "sortie-work",
];

#[test]
fn the_manifest_is_an_indexed_job_and_a_merge_job() {
    let docs = render_docs(&DEMO);
    assert_eq!(docs.len(), 2);
    for d in &docs {
        assert_eq!(job_problems(d), Vec::<String>::new(), "{d:?}");
    }
    let (shards, merge) = (&docs[0], &docs[1]);
    assert_eq!(
        shards["metadata"]["name"].as_str(),
        Some("fleet-demo-shards")
    );
    assert_eq!(
        shards["metadata"]["labels"]["sortie.dev/step"].as_str(),
        Some("shards")
    );
    assert_eq!(shards["spec"]["completionMode"].as_str(), Some("Indexed"));
    assert_eq!(shards["spec"]["completions"].as_i64(), Some(16));
    assert_eq!(shards["spec"]["parallelism"].as_i64(), Some(4));
    assert_eq!(merge["metadata"]["name"].as_str(), Some("fleet-demo-merge"));
    assert_eq!(
        merge["metadata"]["labels"]["sortie.dev/step"].as_str(),
        Some("merge")
    );
    assert_eq!(merge["spec"]["completions"].as_i64(), Some(1));
    assert_eq!(merge["spec"]["backoffLimit"].as_i64(), Some(0));
    for d in &docs {
        let pod = &d["spec"]["template"]["spec"];
        assert_eq!(
            pod["volumes"][0]["persistentVolumeClaim"]["claimName"].as_str(),
            Some("sortie-work")
        );
        assert_eq!(
            pod["containers"][0]["volumeMounts"][0]["mountPath"].as_str(),
            Some("/work")
        );
        assert_eq!(
            pod["containers"][0]["image"].as_str(),
            Some("registry.example/sortie:0.1")
        );
    }
}

#[test]
fn the_checker_refuses_what_the_api_server_would() {
    let good = render_docs(&DEMO).remove(0);
    type Breakage = (&'static str, fn(&mut Yaml));
    let broken: [Breakage; 6] = [
        ("spec.completions: required", |d| {
            d["spec"]
                .as_mut_hash()
                .unwrap()
                .remove(&Yaml::String("completions".into()));
        }),
        ("restartPolicy", |d| {
            d["spec"]["template"]["spec"]["restartPolicy"] = Yaml::String("Always".into());
        }),
        ("containers[].image", |d| {
            d["spec"]["template"]["spec"]["containers"][0]
                .as_mut_hash()
                .unwrap()
                .remove(&Yaml::String("image".into()));
        }),
        ("kind: Job", |d| {
            d["kind"] = Yaml::String("Deployment".into())
        }),
        ("env[].value: a string", |d| {
            d["spec"]["template"]["spec"]["containers"][0]["env"][0]["value"] = Yaml::Integer(3);
        }),
        ("volumeMounts[].name", |d| {
            d["spec"]["template"]["spec"]["containers"][0]["volumeMounts"][0]["name"] =
                Yaml::String("elsewhere".into());
        }),
    ];
    for (needle, breakit) in broken {
        let mut d = good.clone();
        breakit(&mut d);
        let p = job_problems(&d);
        assert!(p.iter().any(|m| m.contains(needle)), "{needle}: {p:?}");
    }
}

#[test]
fn bad_render_options_exit_2_naming_them() {
    let cases: [(&[&str], &str); 5] = [
        (&["--study", "/w/s.toml", "--shards", "2"], "--image"),
        (
            &["--image", "i", "--study", "rel.toml", "--shards", "2"],
            "--study",
        ),
        (
            &["--image", "i", "--study", "/w/s.toml", "--shards", "0"],
            "--shards",
        ),
        (
            &[
                "--image",
                "i",
                "--study",
                "/w/s.toml",
                "--shards",
                "2",
                "--parallelism",
                "3",
            ],
            "--parallelism",
        ),
        (
            &[
                "--image",
                "i",
                "--study",
                "/w/s.toml",
                "--shards",
                "2",
                "--name",
                "Bad_Name",
            ],
            "--name",
        ),
    ];
    for (args, needle) in cases {
        let o = render(args);
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        assert!(
            common::stderr(&o).contains(needle),
            "{args:?}: {}",
            common::stderr(&o)
        );
        assert!(o.stdout.is_empty());
    }
}

/// Runs a container of `doc` as the kubelet would: `command` + `args`, the manifest's env
/// (with `extra`), and `sortie` on PATH.
fn run_container(doc: &Yaml, bin: &Path, extra: &[(&str, String)]) -> Output {
    let c = &doc["spec"]["template"]["spec"]["containers"][0];
    let words: Vec<&str> = c["command"]
        .as_vec()
        .unwrap()
        .iter()
        .chain(c["args"].as_vec().unwrap())
        .map(|w| w.as_str().unwrap())
        .collect();
    let mut cmd = Command::new(words[0]);
    cmd.args(&words[1..])
        .env_clear()
        .env("PATH", format!("{}:/usr/bin:/bin", bin.display()));
    for e in c["env"].as_vec().unwrap() {
        cmd.env(e["name"].as_str().unwrap(), e["value"].as_str().unwrap());
    }
    for (k, v) in extra {
        cmd.env(k, v);
    }
    cmd.output().unwrap()
}

#[test]
fn the_containers_commands_shard_and_merge_to_the_one_machine_bytes() {
    let tmp = tempfile::tempdir().unwrap();
    let m = common::root().join("missions");
    let study = tmp.path().join("small.toml");
    fs::write(
        &study,
        format!(
            r#"name = "small"
vehicle = {:?}
samples = 10
seed = 9
evaluate = "electrical"
max_time_s = 120
[workload]
kind = "inputs"
mode = "endurance"
file = {:?}
laps = 2
[parameters]
capacity_fade = {{ dist = "uniform", min = 0.0, max = 0.9 }}
"#,
            m.join("vehicles/quad-4s2p.toml").display().to_string(),
            m.join("inputs/hover-climb-60s.csv").display().to_string(),
        ),
    )
    .unwrap();
    let bin = tmp.path().join("bin");
    fs::create_dir_all(&bin).unwrap();
    std::os::unix::fs::symlink(env!("CARGO_BIN_EXE_sortie"), bin.join("sortie")).unwrap();
    let out: PathBuf = tmp.path().join("results/small");
    let docs = render_docs(&[
        "--image",
        "sortie:local",
        "--study",
        study.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--data",
        // Any existing folder: the study needs no data (a missing one is an error).
        tmp.path().to_str().unwrap(),
        "--shards",
        "3",
    ]);
    let ok = |o: &Output| assert!(o.status.success(), "{}", common::stderr(o));
    for index in [0, 2] {
        ok(&run_container(
            &docs[0],
            &bin,
            &[("JOB_COMPLETION_INDEX", index.to_string())],
        ));
    }
    // Index 1 has not run: the merge fails naming shard 2 and writes nothing.
    let o = run_container(&docs[1], &bin, &[]);
    assert_eq!(o.status.code(), Some(1));
    let err = common::stderr(&o);
    assert!(err.contains("error: shard 2/3 is missing"), "{err}");
    assert!(
        !err.contains("shard 1/3") && !err.contains("shard 3/3"),
        "{err}"
    );
    assert!(!out.exists());
    ok(&run_container(
        &docs[0],
        &bin,
        &[("JOB_COMPLETION_INDEX", "1".into())],
    ));
    for k in 1..=3 {
        let f = common::read_json(&out.with_file_name(format!("small.work/shards/{k}/shard.json")));
        assert_eq!(f["shard"]["k"], k, "index {} wrote shard {k}", k - 1);
        assert_eq!(f["shard"]["n"], 3);
    }
    ok(&run_container(&docs[1], &bin, &[]));
    let whole = tmp.path().join("whole");
    ok(&Command::new(env!("CARGO_BIN_EXE_sortie"))
        .args([
            "fleet",
            study.to_str().unwrap(),
            "--out",
            whole.to_str().unwrap(),
        ])
        .output()
        .unwrap());
    let (a, b) = (common::listing(&whole), common::listing(&out));
    assert_eq!(
        a.iter().map(|f| &f.0).collect::<Vec<_>>(),
        b.iter().map(|f| &f.0).collect::<Vec<_>>()
    );
    for ((name, x), (_, y)) in a.iter().zip(&b) {
        assert!(
            x == y,
            "{name}: the Kubernetes merge and the one-machine run differ"
        );
    }
}
