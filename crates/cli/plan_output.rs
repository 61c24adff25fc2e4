//! `optimize` on a ground-station plan: the optimized speed profile flown as per-leg
//! speeds, written back as `optimized.plan` / `optimized.waypoints`.
//!
//! The continuous profile becomes one horizontal speed per leg: the largest horizontal
//! speed the optimized flight reaches on that leg (between its passes through the leg's
//! two waypoints) — what an autopilot's cruise speed on the leg means. A slot of the plan
//! (one DO_CHANGE_SPEED place; a survey is one slot for all its legs) takes the
//! horizontal-length-weighted mean of its legs. The plan written is then read back and
//! checked like any plan; one pass of per-slot refinement (each slot's speed ×0.9 and
//! ×1.1, kept when the check uses less charge and is no less feasible) follows. No speed
//! sortie writes is above the vehicle's (or the mission's) speed limit. If the
//! per-leg plan still uses more charge than the original, the original plan is written
//! back unchanged, byte for byte: `sortie check optimized.plan` never uses more charge
//! than the plan given.

use anyhow::{Context, Result};
use serde::Serialize;
use sortie_groundstation as groundstation;
use sortie_planner::along_path::Candidate;
use sortie_planner::check::{evaluate, CheckResult, EffectiveLimits};
use sortie_planner::ground_plan::PlanMission;

use crate::mission_input::Loaded;

/// Most slots refined one by one (each costs two checks).
pub const MAX_REFINED_SLOTS: usize = 24;
/// Slowest horizontal speed written [m/s].
const MIN_SLOT_SPEED_MPS: f64 = 0.5;
/// The factors each slot's speed is tried at in the refinement.
const REFINE_FACTORS: [f64; 2] = [0.9, 1.1];

/// The summary's `plan_output` block.
#[derive(Serialize)]
pub struct PlanOutput {
    /// The file written into the results folder.
    pub file: &'static str,
    /// The horizontal speed written for each slot [m/s].
    pub slot_speeds_mps: Vec<f64>,
    /// The horizontal speed the original plan flies each slot at [m/s].
    pub original_slot_speeds_mps: Vec<f64>,
    /// The per-leg speeds taken from the optimized profile, before the refinement [m/s].
    pub profile_slot_speeds_mps: Vec<f64>,
    /// Charge of the original plan, as `sortie check` flies it \[Ah\].
    pub original_charge_ah: f64,
    /// Charge of the written plan, as `sortie check` flies it \[Ah\].
    pub written_charge_ah: f64,
    /// Charge of the continuous optimized profile \[Ah\] (a flight controller following the
    /// profile itself, not per-leg speeds).
    pub profile_charge_ah: f64,
    /// Whether the written plan is feasible.
    pub written_feasible: bool,
    /// Whether the written plan uses less charge than the original.
    pub improved: bool,
    /// How the speeds were chosen.
    pub method: &'static str,
}

/// A candidate set of slot speeds, checked.
struct Tried {
    speeds: Vec<f64>,
    text: String,
    result: CheckResult,
}

/// The plan to write for `input` (a plan) given the optimized candidate `opt` and the
/// original plan's check `original`; returns the file's text and the summary block.
pub fn optimized_plan(
    input: &Loaded,
    pm: &PlanMission,
    opt: &Candidate,
    original: &CheckResult,
) -> Result<(String, PlanOutput)> {
    let legs = leg_max_speeds(pm, opt);
    // No slot sortie chooses is faster than the vehicle may fly: `check` would fly it at
    // the limit (and say so), the autopilot at the speed written. The floor gives way to
    // a limit below it.
    let v_max = EffectiveLimits::resolve(&pm.mission, &input.vehicle).max_speed_mps;
    let v_min = MIN_SLOT_SPEED_MPS.min(v_max);
    let from_profile: Vec<f64> = pm
        .slot_speeds(&legs)
        .into_iter()
        .map(|v| {
            if v.is_nan() {
                v_min
            } else {
                v.clamp(v_min, v_max)
            }
        })
        .collect();
    let original_speeds = pm.flown_slot_speeds();
    let mut best = try_speeds(input, pm, &from_profile)?;
    let mut method = "per-leg peak of the optimized profile";
    let slots = best.speeds.len().min(MAX_REFINED_SLOTS);
    for s in 0..slots {
        for f in REFINE_FACTORS {
            let mut v = best.speeds.clone();
            v[s] = (v[s] * f).clamp(v_min, v_max);
            if v[s] == best.speeds[s] {
                continue;
            }
            let t = try_speeds(input, pm, &v)?;
            if better(&t.result, &best.result) {
                best = t;
                method = "per-leg peak of the optimized profile, refined slot by slot";
            }
        }
    }
    if !better(&best.result, original) {
        // The user's plan as it is, byte for byte: nothing to improve, so nothing changed
        // (not even the speed items rewritten in sortie's own layout).
        best = Tried {
            text: pm.plan.text().to_string(),
            speeds: original_speeds.clone(),
            result: original.clone(),
        };
        method = "the original plan, unchanged (no per-leg speeds used less charge)";
    }
    let out = PlanOutput {
        file: match pm.plan.format {
            groundstation::PlanFormat::QgcPlan => "optimized.plan",
            groundstation::PlanFormat::Wpl => "optimized.waypoints",
        },
        slot_speeds_mps: best.speeds.clone(),
        original_slot_speeds_mps: original_speeds,
        profile_slot_speeds_mps: from_profile,
        original_charge_ah: original.summary.charge_ah,
        written_charge_ah: best.result.summary.charge_ah,
        profile_charge_ah: opt.result.summary.charge_ah,
        written_feasible: best.result.feasible,
        improved: best.result.summary.charge_ah < original.summary.charge_ah,
        method,
    };
    Ok((best.text, out))
}

/// `a` is better than `b`: no less feasible, and less charge (a feasible flight beats an
/// infeasible one).
fn better(a: &CheckResult, b: &CheckResult) -> bool {
    match (a.feasible, b.feasible) {
        (true, false) => true,
        (false, true) => false,
        _ => a.summary.charge_ah < b.summary.charge_ah,
    }
}

/// Writes `speeds` into the plan, reads the text back as a plan and checks it.
fn try_speeds(input: &Loaded, pm: &PlanMission, speeds: &[f64]) -> Result<Tried> {
    let (text, back) = pm
        .plan
        .write_and_read_back(speeds)
        .with_context(|| format!("writing the speeds into {}", pm.plan.path.display()))?;
    let again = crate::mission_input::rebuild_plan(input, back)?;
    let result = evaluate(&again.mission, &input.vehicle)?;
    Ok(Tried {
        speeds: speeds.to_vec(),
        text,
        result,
    })
}

/// The largest horizontal speed the optimized flight reaches on each mission leg.
///
/// A leg runs between the flight's passes through its two waypoints: the first sample
/// after the previous pass where the distance to the waypoint has a local minimum below
/// a tolerance (the flight passes through every waypoint of the plan it re-times).
fn leg_max_speeds(pm: &PlanMission, opt: &Candidate) -> Vec<f64> {
    let st = &opt.flight.states;
    let wp = &pm.mission.file.waypoints;
    let mut pass = vec![0usize];
    let mut k0 = 0usize;
    for w in &wp[1..] {
        let d = |k: usize| {
            let p = st[k].p;
            ((p[0] - w[0]).powi(2) + (p[1] - w[1]).powi(2) + (p[2] - w[2]).powi(2)).sqrt()
        };
        let mut best = k0;
        let mut best_d = f64::INFINITY;
        for k in k0..st.len() {
            let dk = d(k);
            if dk < best_d {
                best = k;
                best_d = dk;
            } else if best_d < 1.0 && dk > best_d + 1.0 {
                break;
            }
        }
        pass.push(best);
        k0 = best;
    }
    pass.windows(2)
        .map(|w| {
            st[w[0]..=w[1]]
                .iter()
                .map(|s| s.v[0].hypot(s.v[1]))
                .fold(0.0, f64::max)
        })
        .collect()
}
