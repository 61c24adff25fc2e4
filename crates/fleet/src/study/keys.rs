//! The study file's keys read and checked, section by section, for [`Study::load`].

use super::*;

pub(super) type FieldErr<'a> = &'a dyn Fn(&str, String) -> StudyError;

/// The study's choices of `evaluate`, `battery_model` and `sweep`.
pub(super) fn choices(
    f: &StudyFile,
    field: FieldErr<'_>,
) -> Result<(Evaluate, BatteryModel, Sweep), StudyError> {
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
    Ok((evaluate, battery_model, sweep))
}

/// The speed-profile grid of `evaluate = "optimize"` (0 for the other evaluations, which
/// refuse the key).
pub(super) fn optimize_grid(
    evaluate: Evaluate,
    given: Option<usize>,
    field: FieldErr<'_>,
) -> Result<usize, StudyError> {
    Ok(match (evaluate, given) {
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
    })
}

/// `evaluate = "electrical"`: the `[workload]` (no missions, no top-level `laps` or
/// `dt_s`), its laps, reference density and computation.
pub(super) fn electrical_workload(
    f: &StudyFile,
    missions: &[PathBuf],
    base: &Path,
    field: FieldErr<'_>,
) -> Result<(WorkloadSpec, u32, f64, Compute), StudyError> {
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
    workload(w, base, field)
}

/// The missions a `check`, `endurance` or `optimize` study flies.
pub(super) struct MissionRuns<'a> {
    pub(super) file: &'a StudyFile,
    pub(super) evaluate: Evaluate,
    pub(super) missions: &'a [PathBuf],
}

impl MissionRuns<'_> {
    /// Refuses the electrical-only keys, loads every mission (with the study's `dt_s`)
    /// into `mission_data` and its bytes into `hash_input`; the laps and computation.
    pub(super) fn load(
        &self,
        field: FieldErr<'_>,
        hash_input: &mut Vec<u8>,
        mission_data: &mut Vec<sortie_planner::mission::Mission>,
    ) -> Result<(u32, Compute), StudyError> {
        let (f, evaluate, missions) = (self.file, self.evaluate, self.missions);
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
            let mut mission = sortie_planner::mission::Mission::load(m)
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
        Ok((laps, compute))
    }
}

/// The `[parameters]` table: every key known, each distribution valid, sorted in column
/// order; density and temperature not both; a grid of at most [`MAX_GRID`] rows.
pub(super) fn parameters(
    f: &StudyFile,
    soc_min: f64,
    sweep: Sweep,
    field: FieldErr<'_>,
) -> Result<Vec<ParamSpec>, StudyError> {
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
        let dist = dist(param, value, soc_min, field)?;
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
    Ok(parameters)
}

pub(super) fn workload(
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
