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
//! Parameters ([`Param`]): `capacity_fade` (fraction of capacity lost, in [0, 1)),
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
use crate::vehicle::{parse_toml, LoadError, Vehicle};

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

/// A sampled parameter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Param {
    /// Fraction of the pack capacity lost to ageing, in [0, 1).
    CapacityFade,
    /// Internal-resistance growth factor multiplying R0, RS and RL (> 0).
    RGrowth,
    /// Payload mass added to the vehicle [kg] (≥ 0).
    PayloadKg,
    /// Wind speed [m/s] (≥ 0).
    WindSpeedMps,
    /// Wind direction [deg]: where the wind blows from, clockwise from true north
    /// (meteorological; the missions' `environment.wind_from_deg`).
    WindFromDeg,
    /// Air density [kg/m³] (> 0).
    AirDensityKgM3,
    /// Air temperature [°C] (> −273.15); density at the study's `altitude_m`.
    TemperatureC,
    /// Initial state of charge, in (soc_min, 1].
    SocInitial,
    /// Auxiliary current I_P + I_FCS [A] (≥ 0).
    IAuxA,
}

impl Param {
    /// Every parameter, in the canonical column order.
    pub const ALL: [Param; 9] = [
        Param::CapacityFade,
        Param::RGrowth,
        Param::PayloadKg,
        Param::WindSpeedMps,
        Param::WindFromDeg,
        Param::AirDensityKgM3,
        Param::TemperatureC,
        Param::SocInitial,
        Param::IAuxA,
    ];

    /// The key in `[parameters]` and the column name.
    pub fn name(self) -> &'static str {
        match self {
            Param::CapacityFade => "capacity_fade",
            Param::RGrowth => "r_growth",
            Param::PayloadKg => "payload_kg",
            Param::WindSpeedMps => "wind_speed_mps",
            Param::WindFromDeg => "wind_from_deg",
            Param::AirDensityKgM3 => "air_density_kg_m3",
            Param::TemperatureC => "temperature_c",
            Param::SocInitial => "soc_initial",
            Param::IAuxA => "i_aux_a",
        }
    }

    /// A label with units for plots.
    pub fn label(self) -> &'static str {
        match self {
            Param::CapacityFade => "capacity fade [-]",
            Param::RGrowth => "internal-resistance growth [-]",
            Param::PayloadKg => "payload [kg]",
            Param::WindSpeedMps => "wind speed [m/s]",
            Param::WindFromDeg => "wind from [deg clockwise from north]",
            Param::AirDensityKgM3 => "air density [kg/m³]",
            Param::TemperatureC => "temperature [°C]",
            Param::SocInitial => "initial SoC [-]",
            Param::IAuxA => "auxiliary current [A]",
        }
    }

    /// Position in [`Param::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }

    /// Parses a `[parameters]` key.
    pub fn from_name(name: &str) -> Option<Param> {
        Param::ALL.into_iter().find(|p| p.name() == name)
    }

    /// The key of the parameter's random stream: its name, except `wind_from_deg`,
    /// which keeps the stream of its former name `wind_dir_deg` so that a study
    /// samples the same directions as before the rename.
    pub fn stream_key(self) -> &'static str {
        match self {
            Param::WindFromDeg => "wind_dir_deg",
            p => p.name(),
        }
    }

    /// Checks that `v` is a possible value; the reason if not.
    fn check(self, v: f64, soc_min: f64) -> Result<(), String> {
        if !v.is_finite() {
            return Err(format!("must be finite, got {v}"));
        }
        let ok = match self {
            Param::CapacityFade => (0.0..1.0).contains(&v),
            Param::RGrowth | Param::AirDensityKgM3 => v > 0.0,
            Param::PayloadKg | Param::WindSpeedMps | Param::IAuxA => v >= 0.0,
            Param::WindFromDeg => true,
            Param::TemperatureC => v > -273.15,
            Param::SocInitial => v > soc_min && v <= 1.0,
        };
        if ok {
            return Ok(());
        }
        let want = match self {
            Param::CapacityFade => "in [0, 1)".to_string(),
            Param::RGrowth | Param::AirDensityKgM3 => "positive".to_string(),
            Param::PayloadKg | Param::WindSpeedMps | Param::IAuxA => "≥ 0".to_string(),
            Param::WindFromDeg => "finite".to_string(),
            Param::TemperatureC => "above −273.15 °C".to_string(),
            Param::SocInitial => format!("in (soc_min = {soc_min}, 1]"),
        };
        Err(format!("must be {want}, got {v}"))
    }
}

/// The distribution of one parameter.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "dist", rename_all = "snake_case")]
pub enum Dist {
    /// Always this value.
    Fixed {
        /// The value.
        value: f64,
    },
    /// Uniform on [min, max].
    Uniform {
        /// Lower bound.
        min: f64,
        /// Upper bound.
        max: f64,
    },
    /// Normal N(mean, sd²) truncated to [min, max].
    Normal {
        /// Mean of the untruncated normal.
        mean: f64,
        /// Standard deviation of the untruncated normal (> 0).
        sd: f64,
        /// Lower truncation bound.
        min: f64,
        /// Upper truncation bound.
        max: f64,
    },
    /// An explicit list (a sweep), combined per the study's [`Sweep`].
    Values {
        /// The values.
        values: Vec<f64>,
    },
}

impl Dist {
    /// Whether the parameter takes more than one value.
    pub fn is_varied(&self) -> bool {
        match self {
            Dist::Fixed { .. } => false,
            Dist::Uniform { min, max } | Dist::Normal { min, max, .. } => min < max,
            Dist::Values { values } => values.iter().any(|v| *v != values[0]),
        }
    }
}

/// One declared parameter.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ParamSpec {
    /// Which parameter.
    pub param: Param,
    /// Its distribution.
    #[serde(flatten)]
    pub dist: Dist,
}

/// The built-in electrical workload.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum WorkloadSpec {
    /// Hover at a fixed rotor operating point.
    Hover {
        /// One lap [s].
        hover_s: f64,
        /// Time step [s].
        dt_s: f64,
        /// Rotor speed at the vehicle's mass and the reference density [rpm].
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
    pub mission_data: Vec<crate::mission::Mission>,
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
    /// Endurance: time limit [s], if any.
    pub max_time_s: Option<f64>,
    /// Altitude for the temperature → density conversion [m].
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
        let evaluate = match f.evaluate.as_str() {
            "check" => Evaluate::Check,
            "endurance" => Evaluate::Endurance,
            "electrical" => Evaluate::Electrical,
            "optimize" => Evaluate::Optimize,
            other => {
                return Err(field(
                    "evaluate",
                    format!(
                        "expected \"check\", \"endurance\", \"electrical\" or \
                         \"optimize\", got {other:?}"
                    ),
                ))
            }
        };
        let battery_model = match f.battery_model.as_deref() {
            None | Some("thevenin") => BatteryModel::Thevenin,
            Some("constant") => BatteryModel::Constant,
            Some(other) => {
                return Err(field(
                    "battery_model",
                    format!("expected \"thevenin\" or \"constant\", got {other:?}"),
                ))
            }
        };
        let sweep = match f.sweep.as_deref() {
            None | Some("cycle") => Sweep::Cycle,
            Some("grid") => Sweep::Grid,
            Some(other) => {
                return Err(field(
                    "sweep",
                    format!("expected \"cycle\" or \"grid\", got {other:?}"),
                ))
            }
        };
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
        let optimize_grid = match (evaluate, f.optimize_grid) {
            (Evaluate::Optimize, None) => DEFAULT_OPTIMIZE_GRID,
            (Evaluate::Optimize, Some(n)) if (20..=5000).contains(&n) => n,
            (Evaluate::Optimize, Some(n)) => {
                return Err(field(
                    "optimize_grid",
                    format!("must lie in [20, 5000] grid points, got {n}"),
                ))
            }
            (_, Some(_)) => {
                return Err(field(
                    "optimize_grid",
                    "only applies to evaluate = \"optimize\"".into(),
                ))
            }
            (_, None) => 0,
        };
        let (workload, laps, reference_density_kg_m3, compute) = if evaluate == Evaluate::Electrical
        {
            if !missions.is_empty() {
                return Err(field(
                    "missions",
                    "evaluate = \"electrical\" flies the [workload], not missions; use \
                     evaluate = \"check\" or \"endurance\" for missions"
                        .into(),
                ));
            }
            if f.laps.is_some() {
                return Err(field(
                    "laps",
                    "with evaluate = \"electrical\" give workload.laps".into(),
                ));
            }
            if f.dt_s.is_some() {
                return Err(field(
                    "dt_s",
                    "with evaluate = \"electrical\" give workload.dt_s".into(),
                ));
            }
            let w = f.workload.as_ref().ok_or_else(|| {
                field(
                    "workload",
                    "missing: evaluate = \"electrical\" needs a [workload] table".into(),
                )
            })?;
            let (spec, laps, rho, compute) = workload(w, base, &field)?;
            if let WorkloadSpec::Inputs { file } = &spec {
                hash_input.extend(std::fs::read(file).unwrap_or_default());
            }
            (Some(spec), laps, rho, compute)
        } else {
            if f.workload.is_some() {
                return Err(field(
                    "workload",
                    format!(
                        "evaluate = {:?} flies the `missions`; a [workload] belongs to \
                         evaluate = \"electrical\"",
                        evaluate.name()
                    ),
                ));
            }
            for (key, given) in [
                ("soc_reserve", f.soc_reserve.is_some()),
                ("max_time_s", f.max_time_s.is_some()),
            ] {
                if given {
                    return Err(field(
                        key,
                        "only for evaluate = \"electrical\": a mission's [constraints] and \
                         its endurance stops decide"
                            .into(),
                    ));
                }
            }
            if missions.is_empty() {
                return Err(field(
                    "missions",
                    format!(
                        "evaluate = {:?} needs at least one mission file",
                        evaluate.name()
                    ),
                ));
            }
            for (i, m) in missions.iter().enumerate() {
                let name = format!("missions[{i}]");
                if !m.is_file() {
                    return Err(field(
                        &name,
                        format!("mission file {} not found", m.display()),
                    ));
                }
                let mut mission = crate::mission::Mission::load(m)
                    .map_err(|e| field(&name, format!("cannot be used: {e}")))?;
                if let Some(dt) = f.dt_s {
                    if !(dt.is_finite() && dt > 0.0 && dt <= 1.0) {
                        return Err(field("dt_s", format!("must lie in (0, 1] s, got {dt}")));
                    }
                    mission.dt_s = dt;
                }
                hash_input.extend(std::fs::read(m).unwrap_or_default());
                mission_data.push(mission);
            }
            let laps = f.laps.unwrap_or(1);
            if laps == 0 {
                return Err(field("laps", "must be at least 1".into()));
            }
            let compute = if matches!(evaluate, Evaluate::Check | Evaluate::Optimize) {
                Compute::Check
            } else {
                Compute::Endurance
            };
            (None, laps, ISA_SEA_LEVEL_DENSITY_KG_M3, compute)
        };

        let mut parameters = Vec::new();
        for (key, value) in &f.parameters {
            if key == "wind_dir_deg" {
                return Err(field(
                    &format!("parameters.{key}"),
                    "renamed: write `wind_from_deg` (the same values: the direction the wind \
                     blows from, degrees clockwise from north)"
                        .to_string(),
                ));
            }
            let Some(param) = Param::from_name(key) else {
                let known: Vec<&str> = Param::ALL.iter().map(|p| p.name()).collect();
                return Err(field(
                    &format!("parameters.{key}"),
                    format!("unknown parameter; expected one of {}", known.join(", ")),
                ));
            };
            let dist = dist(param, value, soc_min, &field)?;
            parameters.push(ParamSpec { param, dist });
        }
        parameters.sort_by_key(|p| p.param);
        if parameters.iter().any(|p| p.param == Param::AirDensityKgM3)
            && parameters.iter().any(|p| p.param == Param::TemperatureC)
        {
            return Err(field(
                "parameters.temperature_c",
                "give air_density_kg_m3 or temperature_c, not both".into(),
            ));
        }
        if sweep == Sweep::Grid {
            let mut product: u64 = 1;
            for p in &parameters {
                if let Dist::Values { values } = &p.dist {
                    product = product.saturating_mul(values.len() as u64);
                }
            }
            if product > MAX_GRID {
                return Err(field(
                    "sweep",
                    format!("the grid has more than {MAX_GRID} combinations"),
                ));
            }
        }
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

type FieldErr<'a> = &'a dyn Fn(&str, String) -> StudyError;

fn workload(
    w: &WorkloadFile,
    base: &Path,
    field: FieldErr<'_>,
) -> Result<(WorkloadSpec, u32, f64, Compute), StudyError> {
    let compute = match w.mode.as_deref() {
        None | Some("endurance") => Compute::Endurance,
        Some("check") => Compute::Check,
        Some(other) => {
            return Err(field(
                "workload.mode",
                format!("expected \"check\" or \"endurance\", got {other:?}"),
            ))
        }
    };
    let laps = w.laps.unwrap_or(1);
    if laps == 0 {
        return Err(field("workload.laps", "must be at least 1".into()));
    }
    let rho = w
        .reference_density_kg_m3
        .unwrap_or(ISA_SEA_LEVEL_DENSITY_KG_M3);
    if !(rho.is_finite() && rho > 0.0) {
        return Err(field(
            "workload.reference_density_kg_m3",
            format!("must be positive, got {rho}"),
        ));
    }
    let only = |allowed: &[&str]| -> Result<(), StudyError> {
        let given = [
            ("hover_s", w.hover_s.is_some()),
            ("dt_s", w.dt_s.is_some()),
            ("rpm", w.rpm.is_some()),
            ("torque_nm", w.torque_nm.is_some()),
            ("file", w.file.is_some()),
        ];
        for (k, present) in given {
            if present && !allowed.contains(&k) {
                return Err(field(
                    &format!("workload.{k}"),
                    format!("not a key of kind = {:?}", w.kind),
                ));
            }
        }
        Ok(())
    };
    let spec = match w.kind.as_str() {
        "hover" => {
            only(&["hover_s", "dt_s", "rpm", "torque_nm"])?;
            let need = |k: &str, v: Option<f64>| {
                v.ok_or_else(|| {
                    field(
                        &format!("workload.{k}"),
                        "missing (kind = \"hover\")".into(),
                    )
                })
            };
            let hover_s = need("hover_s", w.hover_s)?;
            let dt_s = w.dt_s.unwrap_or(0.1);
            let rpm = need("rpm", w.rpm)?;
            let torque_nm = need("torque_nm", w.torque_nm)?;
            if !(hover_s.is_finite() && hover_s > 0.0) {
                return Err(field(
                    "workload.hover_s",
                    format!("must be positive, got {hover_s}"),
                ));
            }
            if !(dt_s.is_finite() && dt_s > 0.0 && dt_s <= hover_s) {
                return Err(field(
                    "workload.dt_s",
                    format!("must lie in (0, hover_s], got {dt_s}"),
                ));
            }
            if !(rpm.is_finite() && rpm >= 0.0) {
                return Err(field("workload.rpm", format!("must be ≥ 0, got {rpm}")));
            }
            if !(torque_nm.is_finite() && torque_nm >= 0.0) {
                return Err(field(
                    "workload.torque_nm",
                    format!("must be ≥ 0, got {torque_nm}"),
                ));
            }
            WorkloadSpec::Hover {
                hover_s,
                dt_s,
                rpm,
                torque_nm,
            }
        }
        "inputs" => {
            only(&["file"])?;
            let file = w
                .file
                .as_ref()
                .ok_or_else(|| field("workload.file", "missing (kind = \"inputs\")".into()))?;
            WorkloadSpec::Inputs {
                file: base.join(file),
            }
        }
        other => {
            return Err(field(
                "workload.kind",
                format!("expected \"hover\" or \"inputs\", got {other:?}"),
            ))
        }
    };
    Ok((spec, laps, rho, compute))
}

fn number(v: &toml::Value) -> Option<f64> {
    match v {
        toml::Value::Float(x) => Some(*x),
        toml::Value::Integer(i) => Some(*i as f64),
        _ => None,
    }
}

fn dist(
    param: Param,
    value: &toml::Value,
    soc_min: f64,
    field: FieldErr<'_>,
) -> Result<Dist, StudyError> {
    let name = format!("parameters.{}", param.name());
    let sub = |k: &str| format!("{name}.{k}");
    let check = |f: &str, v: f64| param.check(v, soc_min).map_err(|r| field(f, r));
    if let Some(x) = number(value) {
        check(&name, x)?;
        return Ok(Dist::Fixed { value: x });
    }
    let toml::Value::Table(t) = value else {
        return Err(field(
            &name,
            "expected a number or a table such as { dist = \"uniform\", min = …, max = … }".into(),
        ));
    };
    let get = |k: &str| -> Result<Option<f64>, StudyError> {
        match t.get(k) {
            None => Ok(None),
            Some(v) => number(v)
                .map(Some)
                .ok_or_else(|| field(&sub(k), format!("expected a number, got {v}"))),
        }
    };
    let need = |k: &str| -> Result<f64, StudyError> {
        get(k)?.ok_or_else(|| field(&sub(k), "missing".into()))
    };
    let allow = |keys: &[&str]| -> Result<(), StudyError> {
        match t.keys().find(|k| !keys.contains(&k.as_str())) {
            Some(k) => Err(field(&sub(k), "unknown key for this distribution".into())),
            None => Ok(()),
        }
    };
    if let Some(vs) = t.get("values") {
        allow(&["values"])?;
        let toml::Value::Array(a) = vs else {
            return Err(field(&sub("values"), "expected a list of numbers".into()));
        };
        if a.is_empty() {
            return Err(field(&sub("values"), "must not be empty".into()));
        }
        let mut values = Vec::with_capacity(a.len());
        for (i, v) in a.iter().enumerate() {
            let f = format!("{name}.values[{i}]");
            let x = number(v).ok_or_else(|| field(&f, format!("expected a number, got {v}")))?;
            check(&f, x)?;
            values.push(x);
        }
        return Ok(Dist::Values { values });
    }
    let kind = match t.get("dist") {
        Some(toml::Value::String(s)) => s.as_str(),
        Some(v) => return Err(field(&sub("dist"), format!("expected a string, got {v}"))),
        None => {
            return Err(field(
                &sub("dist"),
                "missing: give dist = \"uniform\" or \"normal\", or values = [...]".into(),
            ))
        }
    };
    let bounds = || -> Result<(f64, f64), StudyError> {
        let min = need("min")?;
        let max = need("max")?;
        check(&sub("min"), min)?;
        check(&sub("max"), max)?;
        if min > max {
            return Err(field(
                &sub("min"),
                format!("min ({min}) must not exceed max ({max})"),
            ));
        }
        Ok((min, max))
    };
    match kind {
        "uniform" => {
            allow(&["dist", "min", "max"])?;
            let (min, max) = bounds()?;
            Ok(Dist::Uniform { min, max })
        }
        "normal" => {
            allow(&["dist", "mean", "sd", "min", "max"])?;
            let mean = need("mean")?;
            let sd = need("sd")?;
            if !mean.is_finite() {
                return Err(field(&sub("mean"), format!("must be finite, got {mean}")));
            }
            if !(sd.is_finite() && sd > 0.0) {
                return Err(field(&sub("sd"), format!("must be positive, got {sd}")));
            }
            let (min, max) = bounds()?;
            let mass = normal_cdf((max - mean) / sd) - normal_cdf((min - mean) / sd);
            if min < max && mass < 1e-3 {
                return Err(field(
                    &name,
                    format!(
                        "[min, max] holds only {mass:.2e} of the normal's probability: \
                         widen it or move the mean inside"
                    ),
                ));
            }
            Ok(Dist::Normal { mean, sd, min, max })
        }
        other => Err(field(
            &sub("dist"),
            format!("unknown distribution {other:?}; expected \"uniform\" or \"normal\""),
        )),
    }
}
