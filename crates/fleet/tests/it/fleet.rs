//! Fleet studies through the library: determinism across threads and shards (rows), the
//! closed forms, sampling, validation, and the mission evaluators (wind, payload). The
//! byte-level checks of the result folders are the CLI's (tests/cli/fleet.rs).

use std::fs;
use std::path::{Path, PathBuf};

use sortie_fleet::study::WorkloadSpec;
use sortie_fleet::{
    self as fleet, ElectricalEvaluator, Evaluator, MissionEvaluator, Param, SampleParams,
    SampleRow, Shard, Study, StudyHeader, Workload,
};

/// The shipped vehicle; its APC table is shipped beside it (no data folder needed).
fn vehicle() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../missions/vehicles/quad-4s2p.toml")
}

/// Writes a study (with `vehicle = ` prepended) into `dir` and loads it.
fn study_in(dir: &Path, name: &str, body: &str) -> Result<Study, fleet::StudyError> {
    let path = dir.join(name);
    let text = format!("vehicle = {:?}\n{body}", vehicle().display().to_string());
    fs::write(&path, text).unwrap();
    Study::load(&path)
}

fn evaluator(study: &Study) -> ElectricalEvaluator {
    let spec = study.workload.as_ref().unwrap();
    let w = Workload::from_spec(spec, study.vehicle.powertrain.rotors)
        .unwrap()
        .unwrap();
    ElectricalEvaluator::new(study, w).unwrap()
}

fn rows(study: &Study) -> Vec<SampleRow> {
    let eval = evaluator(study);
    let mut out = Vec::new();
    fleet::run(study, &eval, Shard::WHOLE, 2, &mut out, &|_| {}).unwrap();
    out
}

const HOVER: &str = r#"
[workload]
kind = "hover"
hover_s = 300
dt_s = 1.0
rpm = 9329.2
torque_nm = 0.021719
"#;

/// [`HOVER`] flown once as a check (`mode = "check"`).
const HOVER_CHECK: &str = r#"
[workload]
kind = "hover"
mode = "check"
hover_s = 300
dt_s = 1.0
rpm = 9329.2
torque_nm = 0.021719
"#;

fn mixed_study(dir: &Path) -> Study {
    let body = format!(
        r#"
samples = 47
seed = 7
evaluate = "electrical"
soc_reserve = 0.3
{HOVER_CHECK}
[parameters]
capacity_fade = {{ dist = "uniform", min = 0.0, max = 0.6 }}
r_growth = {{ dist = "normal", mean = 1.5, sd = 0.5, min = 1.0, max = 3.0 }}
soc_initial = {{ values = [1.0, 0.8, 0.6] }}
i_aux_a = 0.5
wind_speed_mps = {{ dist = "uniform", min = 0, max = 10 }}
payload_kg = {{ dist = "uniform", min = 0, max = 0.3 }}
temperature_c = {{ dist = "normal", mean = 15, sd = 10, min = -20, max = 40 }}
"#
    );
    study_in(dir, "mixed.toml", &body).unwrap()
}

fn run_rows(study: &Study, eval: &dyn Evaluator, shard: Shard, threads: usize) -> Vec<SampleRow> {
    let mut out = Vec::new();
    fleet::run(study, eval, shard, threads, &mut out, &|_| {}).unwrap();
    out
}

#[test]
fn rows_do_not_depend_on_threads_or_shards() {
    let tmp = tempfile::tempdir().unwrap();
    let study = mixed_study(tmp.path());
    let eval = evaluator(&study);
    let whole = run_rows(&study, &eval, Shard::WHOLE, 1);
    assert_eq!(whole, run_rows(&study, &eval, Shard::WHOLE, 2));
    let mut merged: Vec<SampleRow> = (1..=3)
        .flat_map(|k| run_rows(&study, &eval, Shard::new(k, 3).unwrap(), 2))
        .collect();
    merged.sort_by_key(|r| r.index);
    assert_eq!(whole, merged);
    let feasible = whole.iter().filter(|r| r.outcome.feasible).count();
    assert!(feasible > 0 && feasible < 47, "{feasible}");
}

#[test]
fn samples_depend_on_seed_and_index_only() {
    let tmp = tempfile::tempdir().unwrap();
    let study = mixed_study(tmp.path());
    let all = rows(&study);
    let eval = evaluator(&study);
    let mut part = Vec::new();
    let shard = Shard::new(2, 5).unwrap();
    fleet::run(&study, &eval, shard, 1, &mut part, &|_| {}).unwrap();
    assert_eq!(part.len() as u64, shard.count(47));
    for r in &part {
        assert_eq!(r, &all[r.index as usize]);
    }
    // Adding a parameter leaves the others' values alone.
    let body = fs::read_to_string(tmp.path().join("mixed.toml"))
        .unwrap()
        .replace(
            "i_aux_a = 0.5",
            "i_aux_a = { dist = \"uniform\", min = 0, max = 1 }",
        );
    fs::write(tmp.path().join("mixed2.toml"), body).unwrap();
    let s2 = Study::load(&tmp.path().join("mixed2.toml")).unwrap();
    for i in [0u64, 5, 46] {
        let a = study.sample(i);
        let b = s2.sample(i);
        for p in [fleet::Param::CapacityFade, fleet::Param::RGrowth] {
            assert_eq!(a.get(p), b.get(p));
        }
    }
}

#[test]
fn capacity_fade_sweep_matches_the_constant_voltage_closed_form() {
    let tmp = tempfile::tempdir().unwrap();
    let study = study_in(
        tmp.path(),
        "fade.toml",
        &format!(
            r#"
samples = 6
seed = 1
evaluate = "electrical"
battery_model = "constant"
{HOVER}
[parameters]
capacity_fade = {{ values = [0.0, 0.1, 0.2, 0.35, 0.5, 0.8] }}
"#
        ),
    )
    .unwrap();
    let rows = rows(&study);
    // Constant terminal voltage → constant current I, so the flight time is
    // C·(1 − fade)·(SoC_0 − SoC_min)/I, to within one time step.
    let pt = &study.vehicle.powertrain;
    let p = &pt.battery.params;
    let omega = 9329.2 * std::f64::consts::PI / 30.0;
    let l = pt.loads(p.v_nominal_v, &[omega; 4], &[0.021719; 4], pt.i_aux_a);
    let dt = 1.0;
    for r in &rows {
        let fade = r.params.get(fleet::Param::CapacityFade).unwrap();
        let closed = p.capacity_as * (1.0 - fade) * (p.soc_initial - p.soc_min) / l.i_b;
        let t = r.outcome.flight_time_s;
        assert!(
            (t - closed).abs() <= dt,
            "fade {fade}: flight {t} s, closed form {closed} s"
        );
        assert_eq!(r.outcome.end_reason, "soc_floor");
    }
    let t0 = rows[0].outcome.flight_time_s;
    for r in &rows {
        let fade = r.params.get(fleet::Param::CapacityFade).unwrap();
        assert!((r.outcome.flight_time_s - t0 * (1.0 - fade)).abs() <= 2.0 * dt);
    }
}

#[test]
fn thevenin_flight_time_falls_monotonically_with_resistance_growth() {
    let tmp = tempfile::tempdir().unwrap();
    let study = study_in(
        tmp.path(),
        "rg.toml",
        &format!(
            r#"
samples = 8
seed = 1
evaluate = "electrical"
{HOVER}
[parameters]
r_growth = {{ values = [1.0, 1.25, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0] }}
"#
        ),
    )
    .unwrap();
    let rows = rows(&study);
    for w in rows.windows(2) {
        assert!(
            w[1].outcome.flight_time_s < w[0].outcome.flight_time_s,
            "r_growth {:?} → {} s, then {:?} → {} s",
            w[0].params.get(fleet::Param::RGrowth),
            w[0].outcome.flight_time_s,
            w[1].params.get(fleet::Param::RGrowth),
            w[1].outcome.flight_time_s
        );
    }
}

#[test]
fn truncated_normal_stays_in_bounds_with_the_right_mean() {
    let tmp = tempfile::tempdir().unwrap();
    let study = study_in(
        tmp.path(),
        "tn.toml",
        &format!(
            r#"
samples = 20000
seed = 3
evaluate = "electrical"
{HOVER}
[parameters]
r_growth = {{ dist = "normal", mean = 1.5, sd = 0.4, min = 1.0, max = 2.0 }}
payload_kg = {{ dist = "normal", mean = 0.0, sd = 0.1, min = 0.0, max = 0.5 }}
"#
        ),
    )
    .unwrap();
    let n = study.samples;
    let (mut s1, mut s2) = (0.0, 0.0);
    for i in 0..n {
        let p = study.sample(i);
        let g = p.get(fleet::Param::RGrowth).unwrap();
        let m = p.get(fleet::Param::PayloadKg).unwrap();
        assert!((1.0..=2.0).contains(&g) && (0.0..=0.5).contains(&m));
        s1 += g;
        s2 += m;
    }
    // Symmetric window → the mean; half-normal → sd·√(2/π).
    assert!((s1 / n as f64 - 1.5).abs() < 0.01, "{}", s1 / n as f64);
    let half = 0.1 * (2.0 / std::f64::consts::PI).sqrt();
    assert!((s2 / n as f64 - half).abs() < 0.002, "{}", s2 / n as f64);
}

#[test]
fn grid_sweep_visits_every_combination() {
    let tmp = tempfile::tempdir().unwrap();
    let study = study_in(
        tmp.path(),
        "grid.toml",
        &format!(
            r#"
samples = 6
seed = 3
evaluate = "electrical"
sweep = "grid"
{HOVER}
[parameters]
capacity_fade = {{ values = [0.0, 0.1] }}
soc_initial = {{ values = [1.0, 0.9, 0.8] }}
"#
        ),
    )
    .unwrap();
    let mut seen: Vec<(u64, u64)> = (0..6)
        .map(|i| {
            let p = study.sample(i);
            (
                (p.get(fleet::Param::CapacityFade).unwrap() * 10.0).round() as u64,
                (p.get(fleet::Param::SocInitial).unwrap() * 10.0).round() as u64,
            )
        })
        .collect();
    assert_eq!(seen[0], (0, 10));
    assert_eq!(seen[1], (1, 10));
    seen.sort_unstable();
    seen.dedup();
    assert_eq!(seen.len(), 6);
}

#[test]
fn bad_study_files_name_the_field() {
    let tmp = tempfile::tempdir().unwrap();
    // (top-level keys, [parameters] lines, the field the error must name)
    let cases: &[(&str, &str, &str)] = &[
        ("samples = 0", "", "samples"),
        (
            "",
            "r_growth = { dist = \"normal\", mean = 1, sd = -0.1, min = 1, max = 2 }",
            "parameters.r_growth.sd",
        ),
        (
            "",
            "payload_kg = { dist = \"uniform\", min = 0.5, max = 0.1 }",
            "parameters.payload_kg.min",
        ),
        (
            "",
            "capacity_fade = { dist = \"uniform\", min = 0, max = 1.0 }",
            "parameters.capacity_fade.max",
        ),
        ("", "capacity_fade = 1.2", "parameters.capacity_fade"),
        (
            "",
            "capacity_fade = { dist = \"beta\", min = 0, max = 0.5 }",
            "parameters.capacity_fade.dist",
        ),
        ("", "humidity = 0.5", "parameters.humidity"),
        (
            "",
            "soc_initial = { values = [] }",
            "parameters.soc_initial.values",
        ),
        (
            "",
            "soc_initial = { values = [1.0, 1.5] }",
            "parameters.soc_initial.values[1]",
        ),
        (
            "",
            "temperature_c = 20\nair_density_kg_m3 = 1.2",
            "parameters.temperature_c",
        ),
        ("evaluate = \"optimize\"", "", "workload"),
        ("evaluate = \"simulate\"", "", "evaluate"),
        ("laps = 3", "", "laps"),
        ("missions = [\"survey.toml\"]", "", "missions"),
        ("sweep = \"zip\"", "", "sweep"),
        ("soc_reserve = 1.5", "", "soc_reserve"),
    ];
    for (i, (top, params, field)) in cases.iter().enumerate() {
        let samples = if top.starts_with("samples") {
            ""
        } else {
            "samples = 10\n"
        };
        let compute = if top.starts_with("evaluate") {
            ""
        } else {
            "evaluate = \"electrical\"\n"
        };
        let body = format!("{top}\n{samples}{compute}seed = 1\n{HOVER}\n[parameters]\n{params}\n");
        let err = study_in(tmp.path(), &format!("bad{i}.toml"), &body).unwrap_err();
        assert_eq!(err.field(), Some(*field), "case {i}: {err}");
        assert!(err.to_string().contains(&format!("bad{i}.toml")), "{err}");
    }
    let bad_hover = HOVER.replace("hover_s = 300", "hover_s = -5");
    let err = study_in(
        tmp.path(),
        "hover.toml",
        &format!("samples = 1\nseed = 1\nevaluate = \"electrical\"\n{bad_hover}"),
    )
    .unwrap_err();
    assert_eq!(err.field(), Some("workload.hover_s"), "{err}");
    // Syntax and type errors name the line.
    let err = study_in(
        tmp.path(),
        "syntax.toml",
        "samples = \"ten\"\nseed = 1\nevaluate = \"electrical\"\n",
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("syntax.toml:2:"), "{err}");
}

#[test]
fn wind_is_reported_not_applied_and_payload_costs_flight_time() {
    let tmp = tempfile::tempdir().unwrap();
    let study = mixed_study(tmp.path());
    let eval = evaluator(&study);
    let header = StudyHeader::new(&study, &eval);
    for p in &header.parameters {
        assert_eq!(
            p.not_applied.is_some(),
            p.name == "wind_speed_mps",
            "{}: {:?}",
            p.name,
            p.not_applied
        );
    }
    let s = study_in(
        tmp.path(),
        "payload.toml",
        &format!(
            "samples = 3\nseed = 1\nevaluate = \"electrical\"\n{HOVER}\n[parameters]\npayload_kg = {{ values = [0.0, 0.1, 0.2] }}\n"
        ),
    )
    .unwrap();
    let r = rows(&s);
    assert!(r[0].outcome.flight_time_s > r[1].outcome.flight_time_s);
    assert!(r[1].outcome.flight_time_s > r[2].outcome.flight_time_s);
    assert!(matches!(s.workload, Some(WorkloadSpec::Hover { .. })));
}

/// An eastward one-way leg at 10 m/s (40 m up), with `extra` mission keys.
fn east_leg(dir: &Path, name: &str, extra: &str) -> PathBuf {
    let path = dir.join(name);
    let text = format!(
        "vehicle = {:?}\nwaypoints = [[0.0, 0.0, 40.0], [800.0, 0.0, 40.0]]\n\
         cruise_speed_mps = 10.0\ndt_s = 0.05\nhover_s = 0.0\n{extra}\n",
        vehicle().display().to_string()
    );
    fs::write(&path, text).unwrap();
    path
}

/// A mission study over `missions` (file names in `dir`).
fn mission_study(dir: &Path, missions: &[&str], top: &str, params: &str) -> Study {
    let list: Vec<String> = missions.iter().map(|m| format!("{m:?}")).collect();
    let body = format!(
        "missions = [{}]\nseed = 5\n{top}\n[parameters]\n{params}\n",
        list.join(", ")
    );
    study_in(dir, "missions-study.toml", &body).unwrap()
}

#[test]
fn sampled_wind_is_the_mission_wind_and_a_headwind_costs_charge() {
    use sortie_planner::check::{self, CheckOptions};
    use sortie_planner::mission::Mission;
    use sortie_planner::vehicle::FlightVehicle;
    let tmp = tempfile::tempdir().unwrap();
    east_leg(tmp.path(), "calm.toml", "");
    // 6 m/s from the east (90°), the north (0°) and the south (180°); calm; 15 m/s from
    // the east (a headwind) and from the west (a tailwind).
    let study = mission_study(
        tmp.path(),
        &["calm.toml"],
        "samples = 6\nevaluate = \"check\"",
        "wind_speed_mps = { values = [6.0, 6.0, 6.0, 0.0, 15.0, 15.0] }\n\
         wind_from_deg = { values = [90.0, 0.0, 180.0, 0.0, 90.0, 270.0] }",
    );
    let eval = MissionEvaluator::new(&study).unwrap();
    let rows = run_rows(&study, &eval, Shard::WHOLE, 2);
    let o: Vec<_> = rows.iter().map(|r| &r.outcome).collect();
    // The ground track and its timing are the plan's: the wind changes the power only.
    for x in &o {
        assert_eq!(x.flight_time_s, o[3].flight_time_s);
    }
    // Mirror symmetry: a crosswind from the left and from the right cost the same.
    let rel = (o[1].charge_ah - o[2].charge_ah).abs() / o[1].charge_ah;
    assert!(
        rel < 1e-9,
        "north {} south {}",
        o[1].charge_ah,
        o[2].charge_ah
    );
    // 25 m/s of airspeed against the wind, far above the minimum-power speed where
    // parasitic power grows as V³, costs more than the calm 10 m/s and than the 5 m/s
    // the same wind leaves from behind.
    assert!(
        o[4].charge_ah > 1.2 * o[3].charge_ah && o[4].charge_ah > 1.2 * o[5].charge_ah,
        "head {} calm {} tail {} Ah",
        o[4].charge_ah,
        o[3].charge_ah,
        o[5].charge_ah
    );
    assert!(o[4].v_b_min_v < o[3].v_b_min_v);
    let head = o[0];
    // The convention, independently: a mission file whose air moves west at 6 m/s (ENU
    // [-6, 0, 0]) is a wind from the east, row 0.
    let windy = east_leg(
        tmp.path(),
        "windy.toml",
        "[environment]\nwind_speed_mps = 6.0\nwind_from_deg = 90.0",
    );
    let m = Mission::load(&windy).unwrap();
    let v = FlightVehicle::from_vehicle(study.vehicle.clone()).unwrap();
    let r = check::evaluate_with(&m, &v, &CheckOptions::default()).unwrap();
    assert_eq!(r.summary.charge_ah, head.charge_ah);
    assert_eq!(r.summary.v_b_min_v, head.v_b_min_v);
    assert_eq!(r.feasible, head.feasible);
}

#[test]
fn a_mission_sample_equals_a_fresh_check_of_the_modified_mission() {
    use sortie_planner::check::{self, CheckOptions};
    use sortie_planner::mission::Mission;
    use sortie_planner::vehicle::FlightVehicle;
    let tmp = tempfile::tempdir().unwrap();
    let leg = east_leg(tmp.path(), "leg.toml", "payload_mass_kg = 0.1");
    let study = mission_study(
        tmp.path(),
        &["leg.toml"],
        "samples = 1\nevaluate = \"check\"",
        "payload_kg = 0.2\ncapacity_fade = 0.3\nr_growth = 2.0\nsoc_initial = 0.9\n\
         i_aux_a = 1.5\nair_density_kg_m3 = 1.0",
    );
    let eval = MissionEvaluator::new(&study).unwrap();
    let got = eval.evaluate(&study.sample(0)).unwrap();
    // The same flight written out by hand: a fresh plan and check.
    let mut m = Mission::load(&leg).unwrap();
    m.file.payload_mass_kg = 0.3;
    m.file.i_payload_a = Some(1.5);
    m.file.i_fcs_a = Some(0.0);
    m.environment.rho_kg_m3 = 1.0;
    let mut v = FlightVehicle::from_vehicle(study.vehicle.clone()).unwrap();
    let b = &mut v.vehicle.powertrain.battery.params;
    b.capacity_as *= 0.7;
    b.r0_ohm *= 2.0;
    b.rs_ohm *= 2.0;
    b.rl_ohm *= 2.0;
    b.soc_initial = 0.9;
    let r = check::evaluate_with(&m, &v, &CheckOptions::default()).unwrap();
    assert_eq!(got.charge_ah, r.summary.charge_ah);
    assert_eq!(got.v_b_min_v, r.summary.v_b_min_v);
    assert_eq!(got.soc_end, r.summary.soc_end);
    assert_eq!(got.feasible, r.feasible);
    assert_eq!(got.mission, "leg.toml");
}

#[test]
fn mission_endurance_scales_with_capacity_for_the_constant_voltage_baseline() {
    let tmp = tempfile::tempdir().unwrap();
    east_leg(tmp.path(), "leg.toml", "[constraints]\nsoc_reserve = 0.2");
    let study = mission_study(
        tmp.path(),
        &["leg.toml"],
        "samples = 3\nevaluate = \"endurance\"\nbattery_model = \"constant\"\nlaps = 5",
        "capacity_fade = { values = [0.0, 0.25, 0.5] }",
    );
    let eval = MissionEvaluator::new(&study).unwrap();
    let rows = run_rows(&study, &eval, Shard::WHOLE, 2);
    // Constant terminal voltage: every lap draws the same charge, so the time to use
    // C·(1 − fade)·(SoC_0 − reserve) is proportional to the capacity, to within a lap.
    let lap_s = rows[0].outcome.flight_time_s / rows[0].outcome.laps;
    let t0 = rows[0].outcome.flight_time_s;
    for r in &rows {
        let fade = r.params.get(Param::CapacityFade).unwrap();
        let t = r.outcome.flight_time_s;
        assert!(
            (t - t0 * (1.0 - fade)).abs() <= lap_s,
            "fade {fade}: {t} s vs {} s (lap {lap_s} s)",
            t0 * (1.0 - fade)
        );
        assert_eq!(r.outcome.feasible, r.outcome.laps >= 5.0, "{:?}", r.outcome);
    }
    assert!(rows[0].outcome.laps > rows[2].outcome.laps + 1.0);
}

#[test]
fn mission_rows_do_not_depend_on_threads_or_shards() {
    let tmp = tempfile::tempdir().unwrap();
    east_leg(tmp.path(), "a.toml", "");
    east_leg(tmp.path(), "b.toml", "payload_mass_kg = 0.2");
    let study = mission_study(
        tmp.path(),
        &["a.toml", "b.toml"],
        "samples = 9\nevaluate = \"check\"",
        "wind_speed_mps = { dist = \"uniform\", min = 0, max = 8 }\n\
         wind_from_deg = { dist = \"uniform\", min = 0, max = 360 }\n\
         temperature_c = { dist = \"uniform\", min = -10, max = 40 }\n\
         capacity_fade = { dist = \"uniform\", min = 0, max = 0.5 }",
    );
    let eval = MissionEvaluator::new(&study).unwrap();
    let whole = run_rows(&study, &eval, Shard::WHOLE, 1);
    assert_eq!(whole, run_rows(&study, &eval, Shard::WHOLE, 2));
    let mut merged: Vec<SampleRow> = (1..=2)
        .flat_map(|k| run_rows(&study, &eval, Shard::new(k, 2).unwrap(), 2))
        .collect();
    merged.sort_by_key(|r| r.index);
    assert_eq!(whole, merged);
    for r in &whole {
        let want = if r.index % 2 == 0 { "a.toml" } else { "b.toml" };
        assert_eq!(r.outcome.mission, want);
    }
    let p = SampleParams::from_values(0, &[]);
    assert!(eval.evaluate(&p).is_ok());
}

#[test]
fn bad_mission_studies_name_the_field() {
    let tmp = tempfile::tempdir().unwrap();
    east_leg(tmp.path(), "leg.toml", "");
    let cases: &[(&str, &str)] = &[
        (
            "missions = [\"nope.toml\"]\nevaluate = \"check\"",
            "missions[0]",
        ),
        ("missions = []\nevaluate = \"check\"", "missions"),
        (
            "missions = [\"leg.toml\"]\nevaluate = \"optimize\"\noptimize_grid = 5",
            "optimize_grid",
        ),
        (
            "missions = [\"leg.toml\"]\nevaluate = \"check\"\noptimize_grid = 100",
            "optimize_grid",
        ),
        ("missions = [\"leg.toml\"]\nevaluate = \"chek\"", "evaluate"),
        (
            "missions = [\"leg.toml\"]\nevaluate = \"electrical\"",
            "missions",
        ),
        (
            "missions = [\"leg.toml\"]\nevaluate = \"check\"\nsoc_reserve = 0.3",
            "soc_reserve",
        ),
        (
            "missions = [\"leg.toml\"]\nevaluate = \"endurance\"\nlaps = 0",
            "laps",
        ),
        (
            "missions = [\"leg.toml\"]\nevaluate = \"check\"\ndt_s = 0",
            "dt_s",
        ),
        (
            &format!("missions = [\"leg.toml\"]\nevaluate = \"check\"\n{HOVER}"),
            "workload",
        ),
    ];
    for (i, (top, field)) in cases.iter().enumerate() {
        let err = study_in(
            tmp.path(),
            &format!("bad-mission{i}.toml"),
            &format!("samples = 2\nseed = 1\n{top}\n"),
        )
        .unwrap_err();
        assert_eq!(err.field(), Some(*field), "case {i}: {err}");
    }
    // A mission file that cannot be used names the study's field and the mission's.
    fs::write(tmp.path().join("broken.toml"), "waypoints = 3\n").unwrap();
    let err = study_in(
        tmp.path(),
        "bad-mission-x.toml",
        "samples = 2\nseed = 1\nmissions = [\"leg.toml\", \"broken.toml\"]\nevaluate = \"check\"\n",
    )
    .unwrap_err();
    assert_eq!(err.field(), Some("missions[1]"), "{err}");
    assert!(err.to_string().contains("broken.toml"), "{err}");
}

/// `evaluate = "optimize"`: delivery-far is infeasible at its nominal speeds (the
/// shipped mission's `check` verdict) and flyable with a least-charge speed profile
/// (issue #6's acceptance); a study sample of a new pack reaches the same two verdicts,
/// and the optimized flight uses less charge than the nominal one.
#[test]
fn an_optimize_sample_flies_what_the_nominal_plan_cannot() {
    let tmp = tempfile::tempdir().unwrap();
    let far = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../missions/delivery-far.toml");
    let far = far.display().to_string();
    let one = |evaluate: &str| {
        let study = mission_study(
            tmp.path(),
            &[far.as_str()],
            &format!("samples = 1\nevaluate = \"{evaluate}\"\ndt_s = 0.1"),
            "",
        );
        let eval = MissionEvaluator::new(&study).unwrap();
        eval.evaluate(&study.sample(0)).unwrap()
    };
    let nominal = one("check");
    let optimized = one("optimize");
    assert!(!nominal.feasible, "nominal plan: {}", nominal.failed);
    assert!(optimized.feasible, "optimized: failed {}", optimized.failed);
    assert_eq!(optimized.failed, "none");
    assert!(optimized.charge_ah < nominal.charge_ah);
    assert!(optimized.v_b_min_v > nominal.v_b_min_v);
}
