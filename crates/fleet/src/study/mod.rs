//! Study files (`missions/fleet-*.toml`): what a fleet study samples and computes.
//!
//! ```toml
//! name = "fleet-demo"                      # optional, defaults to the file stem
//! vehicle = "vehicles/quad-4s2p.toml"      # relative to the study file
//! samples = 400                            # ≥ 1
//! seed = 42                                # any integer in 0..2^63
//! evaluate = "check"                      # "check" | "endurance" (missions),
//!                                          # "electrical" ([workload]), "optimize" (missions)
//! battery_model = "thevenin"               # or "constant" (default "thevenin")
//! sweep = "cycle"                          # how `values` lists combine: "cycle" | "grid"
//! soc_reserve = 0.2                        # check: feasible only if SoC_end ≥ this
//! max_time_s = 7200                        # endurance: time limit (default one week)
//! altitude_m = 0                           # for `temperature_c` → density (ISA pressure)
//! missions = ["survey.toml"]               # check/endurance: mission files; sample i
//!                                          #   flies missions[i % len]
//! laps = 1                                 # endurance: laps a sample must complete
//! dt_s = 0.1                               # missions: time step [s] (default: each
//!                                          #   mission's own `dt_s`)
//!
//! [workload]                               # evaluate = "electrical" only
//! mode = "endurance"                       # "check" (fly `laps` laps) | "endurance"
//! kind = "hover"                           # hover at a fixed rotor operating point …
//! hover_s = 600                            #   one lap [s]
//! dt_s = 0.1                               #   time step [s] (default 0.1)
//! rpm = 9329.2                             #   rotor speed at the vehicle's mass [rpm]
//! torque_nm = 0.021719                     #   rotor torque there [N·m]
//! # kind = "inputs"                        # … or a rotor-inputs CSV repeated as laps
//! # file = "inputs/hover-climb-60s.csv"    #   relative to the study file
//! laps = 1                                 # laps a check flies / an endurance must reach
//! reference_density_kg_m3 = 1.225          # air density the rpm/torque belong to
//!
//! [parameters]                             # each: a number, or one of
//! capacity_fade = { dist = "uniform", min = 0.0, max = 0.3 }
//! r_growth = { dist = "normal", mean = 1.3, sd = 0.2, min = 1.0, max = 2.0 }
//! soc_initial = { values = [1.0, 0.95, 0.9] }
//! i_aux_a = 0.5
//! ```
//!
//! Parameters ([`Param`]): `capacity_fade` (fraction of capacity lost, in \[0, 1)),
//! `r_growth` (factor > 0 on R0, RS and RL), `payload_kg` (≥ 0), `wind_speed_mps` (≥ 0),
//! `wind_from_deg`, `air_density_kg_m3` (> 0) or `temperature_c` (> −273.15, not both),
//! `soc_initial` (in (soc_min, 1]), `i_aux_a` (≥ 0, replaces the vehicle's I_P + I_FCS).
//!
//! Sweeps: with `sweep = "cycle"` sample i takes `values[i % len]` of every list; with
//! `sweep = "grid"` the lists form a full-factorial grid, the first list (in the order
//! of [`Param::ALL`]) varying fastest: list j takes index `(i / Π_{l<j} len_l) % len_j`,
//! so `samples = Π len` visits every combination once.
//!
//! Every error names the file and the field (`parameters.r_growth.sd`) or, for syntax,
//! the line and column.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sortie_energy::BatteryModel;
use thiserror::Error;

use super::sample::{fnv1a64, normal_cdf, truncated_normal, Stream};
use sortie_planner::vehicle::{parse_toml, LoadError, Vehicle};

mod keys;
mod param;

pub use param::{Dist, Param, ParamSpec, ValueError};

// The study's modules share one namespace: each says `use super::*`.
use keys::*;
use param::*;

/// A study file that cannot be used: names the file and the field.
#[derive(Debug, Error)]
pub enum StudyError {
    /// The study file itself could not be read or parsed (names file and line).
    #[error(transparent)]
    Load(#[from] LoadError),
    /// A field with an impossible value.
    #[error("{file}: field `{field}`: {reason}")]
    Field {
        /// The study file.
        file: PathBuf,
        /// Dotted field path, e.g. `parameters.r_growth.sd`.
        field: String,
        /// What is wrong and what was expected.
        reason: String,
    },
}

impl StudyError {
    /// The field named by this error, if it is a field error.
    pub fn field(&self) -> Option<&str> {
        match self {
            StudyError::Field { field, .. } => Some(field),
            StudyError::Load(_) => None,
        }
    }
}

/// Default grid of an `evaluate = "optimize"` sample's speed profile: coarser than
/// `sortie optimize`'s 500, so that a study of many samples stays affordable.
pub const DEFAULT_OPTIMIZE_GRID: usize = 100;

/// Which evaluator computes the samples (the study key `evaluate`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Evaluate {
    /// Each sample checks one mission (docs/planner.md#feasibility-verdict) with its parameters applied.
    Check,
    /// Each sample flies one mission as laps until a battery stop (`CheckOptions {
    /// endurance: true }`).
    Endurance,
    /// The electrical model alone on the `[workload]` (hover or rotor-inputs laps).
    Electrical,
    /// Each sample optimizes one mission's speed profile for least charge (`sortie
    /// optimize`, on a grid of `optimize_grid` points) with its parameters applied, and
    /// reports the optimized flight.
    Optimize,
}

impl Evaluate {
    /// snake_case name.
    pub fn name(self) -> &'static str {
        match self {
            Evaluate::Check => "check",
            Evaluate::Endurance => "endurance",
            Evaluate::Electrical => "electrical",
            Evaluate::Optimize => "optimize",
        }
    }
}

/// What each sample computes: one pass or laps until a battery stop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Compute {
    /// One pass of the workload (`laps` laps) and a feasibility verdict.
    Check,
    /// The workload repeated as laps until a battery stop: the endurance.
    Endurance,
}

impl Compute {
    /// snake_case name.
    pub fn name(self) -> &'static str {
        match self {
            Compute::Check => "check",
            Compute::Endurance => "endurance",
        }
    }
}

/// How `values` lists of several parameters combine (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Sweep {
    /// Sample i takes `values[i % len]` of every list.
    #[default]
    Cycle,
    /// Full-factorial grid, the first list varying fastest.
    Grid,
}

/// The built-in electrical workload.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum WorkloadSpec {
    /// Hover at a fixed rotor operating point.
    Hover {
        /// One lap \[s\].
        hover_s: f64,
        /// Time step \[s\].
        dt_s: f64,
        /// Rotor speed at the vehicle's mass and the reference density \[rpm\].
        rpm: f64,
        /// Rotor torque there [N·m].
        torque_nm: f64,
    },
    /// A rotor-inputs CSV (`simulate`'s format), one lap per pass.
    Inputs {
        /// The CSV, resolved against the study file's folder.
        file: PathBuf,
    },
}

/// A loaded, validated study.
#[derive(Debug, Clone)]
pub struct Study {
    /// The study file.
    pub path: PathBuf,
    /// Its name.
    pub name: String,
    /// The vehicle.
    pub vehicle: Vehicle,
    /// Mission files, resolved against the study's folder.
    pub missions: Vec<PathBuf>,
    /// The missions, loaded and validated (in `missions` order).
    pub mission_data: Vec<sortie_planner::mission::Mission>,
    /// Which evaluator computes the samples.
    pub evaluate: Evaluate,
    /// The built-in workload, if given.
    pub workload: Option<WorkloadSpec>,
    /// Laps a check flies and an endurance run must reach to count as feasible.
    pub laps: u32,
    /// Grid points of each sample's speed-profile optimization (`evaluate =
    /// "optimize"`; default [`DEFAULT_OPTIMIZE_GRID`]).
    pub optimize_grid: usize,
    /// Air density the workload's rotor inputs belong to [kg/m³].
    pub reference_density_kg_m3: f64,
    /// Number of samples (≥ 1).
    pub samples: u64,
    /// The seed.
    pub seed: u64,
    /// One pass (`check`) or laps until a battery stop (`endurance`): `evaluate` for
    /// mission studies, `workload.mode` for electrical ones.
    pub compute: Compute,
    /// Battery model.
    pub battery_model: BatteryModel,
    /// How `values` lists combine.
    pub sweep: Sweep,
    /// Check: feasible only if the end SoC is at least this (default: the vehicle's
    /// floor, so only the stops decide).
    pub soc_reserve: f64,
    /// Endurance: time limit \[s\], if any.
    pub max_time_s: Option<f64>,
    /// Altitude for the temperature → density conversion \[m\].
    pub altitude_m: f64,
    /// The declared parameters, in [`Param::ALL`] order.
    pub parameters: Vec<ParamSpec>,
    /// FNV-1a-64 of the study, vehicle and inputs files' bytes (hex): shards of the same
    /// study carry the same hash.
    pub hash: String,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct StudyFile {
    name: Option<String>,
    vehicle: String,
    #[serde(default)]
    missions: Vec<String>,
    workload: Option<WorkloadFile>,
    laps: Option<u32>,
    dt_s: Option<f64>,
    optimize_grid: Option<usize>,
    samples: u64,
    seed: u64,
    evaluate: String,
    battery_model: Option<String>,
    sweep: Option<String>,
    soc_reserve: Option<f64>,
    max_time_s: Option<f64>,
    altitude_m: Option<f64>,
    #[serde(default)]
    parameters: BTreeMap<String, toml::Value>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct WorkloadFile {
    kind: String,
    mode: Option<String>,
    hover_s: Option<f64>,
    dt_s: Option<f64>,
    rpm: Option<f64>,
    torque_nm: Option<f64>,
    file: Option<String>,
    laps: Option<u32>,
    reference_density_kg_m3: Option<f64>,
}

/// Air density of the ISA at sea level [kg/m³]: the default reference density.
pub const ISA_SEA_LEVEL_DENSITY_KG_M3: f64 = 1.225;

/// Most rows a grid sweep may have (guards against an overflowing product).
const MAX_GRID: u64 = 1 << 40;

impl Study {
    /// Loads and validates a study file (and its vehicle). Errors name the file and the
    /// field, or the line for syntax errors.
    pub fn load(path: &Path) -> Result<Self, StudyError> {
        let text = std::fs::read_to_string(path).map_err(|source| LoadError::Io {
            file: path.to_path_buf(),
            source,
        })?;
        let f: StudyFile = parse_toml(&text, path)?;
        let field = |field: &str, reason: String| StudyError::Field {
            file: path.to_path_buf(),
            field: field.to_string(),
            reason,
        };
        let base = path.parent().unwrap_or_else(|| Path::new("."));
        let vehicle_path = base.join(&f.vehicle);
        let vehicle = Vehicle::load(&vehicle_path)?;
        let mut hash_input = text.clone().into_bytes();
        hash_input.extend(std::fs::read(&vehicle_path).unwrap_or_default());

        if f.samples == 0 {
            return Err(field("samples", "must be at least 1".into()));
        }
        if f.seed > i64::MAX as u64 {
            return Err(field("seed", format!("must be below 2^63, got {}", f.seed)));
        }
        let (evaluate, battery_model, sweep) = choices(&f, &field)?;
        let soc_min = vehicle.powertrain.battery.params.soc_min;
        let soc_reserve = f.soc_reserve.unwrap_or(soc_min);
        if !(soc_reserve.is_finite() && (0.0..1.0).contains(&soc_reserve)) {
            return Err(field(
                "soc_reserve",
                format!("must lie in [0, 1), got {soc_reserve}"),
            ));
        }
        if let Some(t) = f.max_time_s {
            if !(t.is_finite() && t > 0.0) {
                return Err(field("max_time_s", format!("must be positive, got {t}")));
            }
        }
        let altitude_m = f.altitude_m.unwrap_or(0.0);
        if !(altitude_m.is_finite() && (-5000.0..=80_000.0).contains(&altitude_m)) {
            return Err(field(
                "altitude_m",
                format!("must lie in [-5000, 80000] m, got {altitude_m}"),
            ));
        }
        let missions: Vec<PathBuf> = f.missions.iter().map(|m| base.join(m)).collect();
        let mut mission_data = Vec::with_capacity(missions.len());
        let optimize_grid = optimize_grid(evaluate, f.optimize_grid, &field)?;
        let (workload, laps, reference_density_kg_m3, compute) = if evaluate == Evaluate::Electrical
        {
            let (spec, laps, rho, compute) = electrical_workload(&f, &missions, base, &field)?;
            if let WorkloadSpec::Inputs { file } = &spec {
                hash_input.extend(std::fs::read(file).unwrap_or_default());
            }
            (Some(spec), laps, rho, compute)
        } else {
            let runs = MissionRuns {
                file: &f,
                evaluate,
                missions: &missions,
            };
            let (laps, compute) = runs.load(&field, &mut hash_input, &mut mission_data)?;
            (None, laps, ISA_SEA_LEVEL_DENSITY_KG_M3, compute)
        };
        let parameters = parameters(&f, soc_min, sweep, &field)?;
        let name = f.name.clone().unwrap_or_else(|| {
            path.file_stem()
                .map_or_else(|| "study".into(), |s| s.to_string_lossy().into_owned())
        });
        Ok(Study {
            path: path.to_path_buf(),
            name,
            vehicle,
            missions,
            mission_data,
            evaluate,
            workload,
            laps,
            reference_density_kg_m3,
            samples: f.samples,
            seed: f.seed,
            compute,
            optimize_grid,
            battery_model,
            sweep,
            soc_reserve,
            max_time_s: f.max_time_s,
            altitude_m,
            parameters,
            hash: format!("{:016x}", fnv1a64(&hash_input)),
        })
    }

    /// The declared parameters' names, in column order.
    pub fn parameter_names(&self) -> Vec<&'static str> {
        self.parameters.iter().map(|p| p.param.name()).collect()
    }

    /// The parameters of sample `index`: a function of (seed, index) alone (see
    /// [`super::sample`]).
    pub fn sample(&self, index: u64) -> SampleParams {
        let mut values = [None; Param::ALL.len()];
        let mut stride: u64 = 1;
        for p in &self.parameters {
            let v = match &p.dist {
                Dist::Fixed { value } => *value,
                Dist::Uniform { min, max } => {
                    let u = Stream::new(self.seed, index, p.param.stream_key()).uniform();
                    (min + u * (max - min)).min(*max)
                }
                Dist::Normal { min, max, .. } if min >= max => *min,
                Dist::Normal { mean, sd, min, max } => {
                    let mut s = Stream::new(self.seed, index, p.param.stream_key());
                    truncated_normal(&mut s, *mean, *sd, *min, *max)
                }
                Dist::Values { values } => {
                    let n = values.len() as u64;
                    let j = match self.sweep {
                        Sweep::Cycle => index % n,
                        Sweep::Grid => {
                            let j = (index / stride) % n;
                            stride = stride.saturating_mul(n);
                            j
                        }
                    };
                    values[j as usize]
                }
            };
            values[p.param.index()] = Some(v);
        }
        SampleParams { index, values }
    }
}

/// The sampled parameters of one sample; `None` for a parameter the study does not
/// declare (the evaluator then uses the vehicle's value).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampleParams {
    /// The sample index.
    pub index: u64,
    values: [Option<f64>; Param::ALL.len()],
}

impl SampleParams {
    /// The value of `p`, if declared.
    pub fn get(&self, p: Param) -> Option<f64> {
        self.values[p.index()]
    }

    /// Parameters given explicitly (for example read back from a `samples.csv`).
    pub fn from_values(index: u64, values: &[(Param, f64)]) -> Self {
        let mut v = [None; Param::ALL.len()];
        for (p, x) in values {
            v[p.index()] = Some(*x);
        }
        Self { index, values: v }
    }
}
