//! The per-sample computation: the [`Evaluator`] trait, and the built-in electrical
//! evaluator that flies a hover or a rotor-inputs workload through the energy model.

use std::borrow::Cow;

use sortie_energy::battery::BatteryParams;
use sortie_energy::{
    run, run_batch, EndReason, InputError, Job, Powertrain, RotorInputs, RunOptions, RunSummary,
};
use thiserror::Error;

use super::study::{Compute, Evaluate, Param, SampleParams, Study, StudyError, WorkloadSpec};
use sortie_dynamics::atmosphere::air_density_kg_m3;
use sortie_planner::check::CheckWorkspace;

/// What one sample yields: the result columns of `samples.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct SampleOutcome {
    /// The mission flown (its file name), or the workload's name.
    pub mission: Cow<'static, str>,
    /// The feasibility verdict (see [`ElectricalEvaluator`] and
    /// [`super::MissionEvaluator`] for the rules).
    pub feasible: bool,
    /// Flight time \[s\].
    pub flight_time_s: f64,
    /// Charge drawn \[Ah\].
    pub charge_ah: f64,
    /// Lowest terminal voltage \[V\].
    pub v_b_min_v: f64,
    /// State of charge at the end [-].
    pub soc_end: f64,
    /// Flight time in laps of the mission or workload [-] (≤ 1 for a check).
    pub laps: f64,
    /// Why the flight ended: a snake_case token (e.g. `voltage_cutoff`).
    pub end_reason: Cow<'static, str>,
    /// The first constraint that failed (a snake_case token), `none` when feasible.
    pub failed: Cow<'static, str>,
    /// Energy-model steps this sample took (not written to the outputs: for throughput
    /// figures only).
    pub steps: u64,
}

/// A sample that could not be evaluated.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("sample {sample}: {message}")]
pub struct EvalError {
    /// The sample index.
    pub sample: u64,
    /// What went wrong.
    pub message: String,
}

/// A built-in workload that cannot be made.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum WorkloadError {
    /// The workload's rotor inputs were refused by the electrical model.
    #[error(transparent)]
    Inputs(#[from] InputError),
    /// The spec names a workload that is read from a file, not built in
    /// ([`Workload::from_spec`] gives `None` for it; a caller that still needs one says so).
    #[error("no built-in workload")]
    NotBuiltIn,
}

/// The per-sample computation of a study. It must be a pure function of the sampled
/// parameters (it is called from many threads, in any order).
///
/// Closures `Fn(&SampleParams) -> Result<SampleOutcome, EvalError>` are evaluators that
/// apply every parameter.
pub trait Evaluator: Sync {
    /// Evaluates one sample.
    fn evaluate(&self, params: &SampleParams) -> Result<SampleOutcome, EvalError>;

    /// Evaluates a batch of samples (one result per sample, in order; each the value of
    /// [`Self::evaluate`] for it), with the check buffers `ws` that the calling worker
    /// keeps from one batch to the next. The default evaluates the samples one by one.
    fn evaluate_batch(
        &self,
        params: &[SampleParams],
        ws: &mut CheckWorkspace,
    ) -> Vec<Result<SampleOutcome, EvalError>> {
        let _ = ws;
        params.iter().map(|p| self.evaluate(p)).collect()
    }

    /// The declared parameters this evaluator samples but cannot apply (they are still
    /// written to the outputs, and listed in `summary.json` as not applied).
    fn not_applied(&self) -> Vec<(Param, String)> {
        Vec::new()
    }

    /// A one-line description of the computation, for `summary.json`.
    fn describe(&self) -> String {
        "custom evaluator".into()
    }
}

impl<F> Evaluator for F
where
    F: Fn(&SampleParams) -> Result<SampleOutcome, EvalError> + Sync,
{
    fn evaluate(&self, params: &SampleParams) -> Result<SampleOutcome, EvalError> {
        self(params)
    }
}

/// One lap of the built-in workload: rotor inputs at the vehicle's mass and the
/// reference air density.
#[derive(Debug, Clone, PartialEq)]
pub struct Workload {
    /// One lap of rotor inputs.
    pub inputs: RotorInputs,
    /// Duration of one lap \[s\].
    pub lap_s: f64,
    /// What it is, for summaries (`hover 600 s`, `inputs hover-climb-60s.csv`).
    pub description: String,
    /// Its short name, the `mission` column (`hover`, `hover-climb-60s.csv`).
    pub name: String,
}

impl Workload {
    /// A hover lap: `hover_s` seconds at `rpm` and `torque_nm` on each of `rotors`
    /// rotors, one input row of Δt = `dt_s` repeated (the run loop repeats it).
    pub fn hover(
        hover_s: f64,
        dt_s: f64,
        rpm: f64,
        torque_nm: f64,
        rotors: usize,
    ) -> Result<Self, WorkloadError> {
        let omega = rpm * std::f64::consts::PI / 30.0;
        let inputs = RotorInputs::new(
            dt_s,
            rotors,
            vec![omega; rotors],
            vec![torque_nm; rotors],
            None,
        )?;
        Ok(Self {
            inputs,
            lap_s: hover_s,
            description: format!("hover {hover_s} s at {rpm} rpm, {torque_nm} N·m"),
            name: "hover".into(),
        })
    }

    /// The hover workload of a study (`None` for an inputs workload, which the caller
    /// reads with its CSV reader and passes to [`Workload::from_inputs`]).
    pub fn from_spec(spec: &WorkloadSpec, rotors: usize) -> Option<Result<Self, WorkloadError>> {
        match spec {
            WorkloadSpec::Hover {
                hover_s,
                dt_s,
                rpm,
                torque_nm,
            } => Some(Self::hover(*hover_s, *dt_s, *rpm, *torque_nm, rotors)),
            WorkloadSpec::Inputs { .. } => None,
        }
    }

    /// A lap of recorded or synthetic rotor inputs.
    pub fn from_inputs(inputs: RotorInputs, name: &str) -> Self {
        let lap_s = inputs.len() as f64 * inputs.dt_s();
        Self {
            inputs,
            lap_s,
            description: format!("inputs {name}"),
            name: name.to_string(),
        }
    }
}

/// The built-in evaluator: the electrical model flying the study's workload.
///
/// Per sample, on a copy of the vehicle's powertrain:
/// * `capacity_fade` f: capacity × (1 − f);
/// * `r_growth` g: R0, RS and RL × g;
/// * `soc_initial`, `i_aux_a` replace the vehicle's values (`i_aux_a` only when the
///   inputs carry no auxiliary-current column — otherwise it is reported not applied);
/// * `payload_kg` and `air_density_kg_m3` / `temperature_c` scale the rotor inputs at
///   constant thrust and torque coefficients: with mass ratio k_m = (m + payload)/m and
///   density ratio k_ρ = ρ/ρ_ref, every rotor speed × √(k_m/k_ρ) and torque × k_m
///   (thrust ∝ ρω² follows the weight, torque ∝ ρω²; shaft power ∝ m^1.5/√ρ as momentum
///   theory has it);
/// * `wind_speed_mps`, `wind_from_deg`: not applied (a hover or a replayed input has no
///   airspeed model) — reported in [`Evaluator::not_applied`].
///
/// `workload.mode = "check"`: fly `laps` laps; feasible if they are completed (no battery
/// stop) with SoC_end ≥ `soc_reserve`. `mode = "endurance"`: repeat laps until a battery
/// stop (or `max_time_s`); feasible if the flight time reaches `laps` laps.
#[derive(Debug, Clone)]
pub struct ElectricalEvaluator {
    powertrain: Powertrain,
    workload: Workload,
    compute: Compute,
    options: RunOptions,
    laps: u32,
    soc_reserve: f64,
    mass_kg: f64,
    reference_density_kg_m3: f64,
    altitude_m: f64,
    declared: Vec<Param>,
}

impl ElectricalEvaluator {
    /// The evaluator of `study` on `workload`. Refuses studies other than
    /// `evaluate = "electrical"` (missions are evaluated by [`super::MissionEvaluator`]),
    /// naming the field.
    pub fn new(study: &Study, workload: Workload) -> Result<Self, StudyError> {
        if study.evaluate != Evaluate::Electrical {
            return Err(StudyError::Field {
                file: study.path.clone(),
                field: "evaluate".into(),
                reason: format!(
                    "{:?} studies fly missions (MissionEvaluator), not a [workload]",
                    study.evaluate.name()
                ),
            });
        }
        let pt = &study.vehicle.powertrain;
        let mut options = RunOptions::for_vehicle(pt, study.battery_model);
        options.repeat = true;
        options.max_time_s = match study.compute {
            Compute::Check => Some(f64::from(study.laps) * workload.lap_s),
            _ => study.max_time_s,
        };
        Ok(Self {
            powertrain: pt.clone(),
            workload,
            compute: study.compute,
            options,
            laps: study.laps,
            soc_reserve: study.soc_reserve,
            mass_kg: study.vehicle.file.mass_kg,
            reference_density_kg_m3: study.reference_density_kg_m3,
            altitude_m: study.altitude_m,
            declared: study.parameters.iter().map(|p| p.param).collect(),
        })
    }

    /// The workload.
    pub fn workload(&self) -> &Workload {
        &self.workload
    }

    fn scaled_inputs(&self, k_omega: f64, k_torque: f64) -> Result<RotorInputs, InputError> {
        let w = &self.workload.inputs;
        let n = w.len();
        let mut omega = Vec::with_capacity(n * w.rotors());
        let mut torque = Vec::with_capacity(n * w.rotors());
        for k in 0..n {
            omega.extend(w.omega(k).iter().map(|x| x * k_omega));
            torque.extend(w.torque(k).iter().map(|x| x * k_torque));
        }
        let aux = w
            .i_aux(0)
            .map(|_| (0..n).filter_map(|k| w.i_aux(k)).collect());
        RotorInputs::new(w.dt_s(), w.rotors(), omega, torque, aux)
    }

    /// Sample `p`'s run: the aged powertrain with its loads, the options, and the rotor
    /// inputs scaled to its payload and air density (`None`: the workload's own).
    fn prepare(&self, p: &SampleParams) -> Result<Prepared, EvalError> {
        let err = |message: String| EvalError {
            sample: p.index,
            message,
        };
        let mut pt = self.powertrain.clone();
        age_battery(&mut pt.battery.params, p);
        if let Some(i) = p.get(Param::IAuxA) {
            pt.i_aux_a = i;
        }
        let mut options = self.options;
        if let Some(s) = p.get(Param::SocInitial) {
            options.soc_initial = s;
        }
        let rho = match (p.get(Param::AirDensityKgM3), p.get(Param::TemperatureC)) {
            (Some(r), _) => r,
            (None, Some(t)) => air_density_kg_m3(self.altitude_m, t)
                .map_err(|e| err(format!("temperature_c = {t}: {e}")))?,
            (None, None) => self.reference_density_kg_m3,
        };
        let k_m = (self.mass_kg + p.get(Param::PayloadKg).unwrap_or(0.0)) / self.mass_kg;
        let k_rho = rho / self.reference_density_kg_m3;
        let scaled = if k_m == 1.0 && k_rho == 1.0 {
            None
        } else {
            Some(
                self.scaled_inputs((k_m / k_rho).sqrt(), k_m)
                    .map_err(|e| err(e.to_string()))?,
            )
        };
        Ok(Prepared {
            powertrain: pt,
            options,
            scaled,
        })
    }

    /// The outcome of sample `p`'s run `s` (or the error that refused it).
    fn outcome(
        &self,
        p: &SampleParams,
        s: Result<RunSummary, InputError>,
    ) -> Result<SampleOutcome, EvalError> {
        let s = s.map_err(|e| EvalError {
            sample: p.index,
            message: e.to_string(),
        })?;
        let required_s = f64::from(self.laps) * self.workload.lap_s;
        let (feasible, failed) = match self.compute {
            Compute::Check if s.end_reason != EndReason::TimeLimit => (false, s.end_reason.name()),
            Compute::Check if s.soc_end < self.soc_reserve => (false, "soc_reserve"),
            Compute::Check => (true, "none"),
            Compute::Endurance if s.flight_time_s >= required_s - 0.5 * s.dt_s => (true, "none"),
            Compute::Endurance => (false, "endurance_laps"),
        };
        Ok(SampleOutcome {
            mission: Cow::Owned(self.workload.name.clone()),
            feasible,
            laps: s.flight_time_s / self.workload.lap_s,
            failed: Cow::Borrowed(failed),
            steps: s.steps,
            flight_time_s: s.flight_time_s,
            charge_ah: s.charge_ah,
            v_b_min_v: s.v_b_min_v,
            soc_end: s.soc_end,
            end_reason: Cow::Borrowed(s.end_reason.name()),
        })
    }
}

/// One sample's run of an [`ElectricalEvaluator`], ready for the energy model.
struct Prepared {
    powertrain: Powertrain,
    options: RunOptions,
    /// The workload's inputs scaled to the sample (`None`: unscaled).
    scaled: Option<RotorInputs>,
}

impl Prepared {
    /// The run as a [`Job`] on `workload`'s inputs (or the scaled ones).
    fn job<'a>(&'a self, workload: &'a Workload) -> Job<'a> {
        Job {
            powertrain: &self.powertrain,
            inputs: self.scaled.as_ref().unwrap_or(&workload.inputs),
            options: self.options,
        }
    }
}

impl Evaluator for ElectricalEvaluator {
    fn evaluate(&self, p: &SampleParams) -> Result<SampleOutcome, EvalError> {
        let run_one = self.prepare(p)?;
        let job = run_one.job(&self.workload);
        self.outcome(p, run(job.powertrain, job.inputs, &job.options, &mut ()))
    }

    /// The batch's runs four at a time in lockstep lanes ([`run_batch`]: each summary
    /// the one [`run()`] gives for that sample alone, bit for bit).
    fn evaluate_batch(
        &self,
        params: &[SampleParams],
        _: &mut CheckWorkspace,
    ) -> Vec<Result<SampleOutcome, EvalError>> {
        let prepared: Vec<Result<Prepared, EvalError>> =
            params.iter().map(|p| self.prepare(p)).collect();
        let jobs: Vec<Job<'_>> = prepared
            .iter()
            .filter_map(|r| r.as_ref().ok().map(|r| r.job(&self.workload)))
            .collect();
        let mut summaries = run_batch(&jobs).into_iter();
        params
            .iter()
            .zip(prepared.iter())
            .map(|(p, r)| match r {
                Ok(_) => match summaries.next() {
                    Some(s) => self.outcome(p, s),
                    None => Err(EvalError {
                        sample: p.index,
                        message: "the batched run returned no summary".into(),
                    }),
                },
                Err(e) => Err(e.clone()),
            })
            .collect()
    }

    fn not_applied(&self) -> Vec<(Param, String)> {
        let mut out = Vec::new();
        for &p in &self.declared {
            let why = match p {
                Param::WindSpeedMps | Param::WindFromDeg => Some(
                    "the hover/inputs workload has no airspeed model (evaluate = \"check\" \
                     or \"endurance\" applies it to the missions)",
                ),
                Param::IAuxA if self.workload.inputs.i_aux(0).is_some() => {
                    Some("the inputs file carries its own auxiliary-current column")
                }
                _ => None,
            };
            if let Some(why) = why {
                out.push((p, why.to_string()));
            }
        }
        out
    }

    fn describe(&self) -> String {
        let what = match self.compute {
            Compute::Check => format!("check: {} lap(s)", self.laps),
            Compute::Endurance => format!(
                "endurance: laps until a battery stop (feasible ≥ {} lap(s))",
                self.laps
            ),
        };
        format!(
            "electrical model ({}), {}; {}",
            self.options.model.name(),
            self.workload.description,
            what
        )
    }
}

/// Applies a sample's battery ageing, shared by every evaluator: `capacity_fade` f scales
/// the capacity by (1 − f), `r_growth` g scales R0, R1 (RS) and R2 (RL) by g.
pub(crate) fn age_battery(b: &mut BatteryParams, p: &SampleParams) {
    if let Some(f) = p.get(Param::CapacityFade) {
        b.capacity_as *= 1.0 - f;
    }
    if let Some(g) = p.get(Param::RGrowth) {
        b.r0_ohm *= g;
        b.rs_ohm *= g;
        b.rl_ohm *= g;
    }
}
