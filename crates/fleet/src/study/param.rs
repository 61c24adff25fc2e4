//! The sampled parameters: [`Param`], their distributions ([`Dist`]) and the checks of
//! their values.

use super::*;

/// A sampled parameter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Param {
    /// Fraction of the pack capacity lost to ageing, in [0, 1).
    CapacityFade,
    /// Internal-resistance growth factor multiplying R0, RS and RL (> 0).
    RGrowth,
    /// Payload mass added to the vehicle \[kg\] (≥ 0).
    PayloadKg,
    /// Wind speed [m/s] (≥ 0).
    WindSpeedMps,
    /// Wind direction \[deg\]: where the wind blows from, clockwise from true north
    /// (meteorological; the missions' `environment.wind_from_deg`).
    WindFromDeg,
    /// Air density [kg/m³] (> 0).
    AirDensityKgM3,
    /// Air temperature [°C] (> −273.15); density at the study's `altitude_m`.
    TemperatureC,
    /// Initial state of charge, in (soc_min, 1].
    SocInitial,
    /// Auxiliary current I_P + I_FCS \[A\] (≥ 0).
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
    pub(super) fn check(self, v: f64, soc_min: f64) -> Result<(), ValueError> {
        if !v.is_finite() {
            return Err(ValueError {
                want: "finite".to_string(),
                got: v,
            });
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
        Err(ValueError { want, got: v })
    }
}

/// A parameter value outside its possible range: `must be {want}, got {got}`.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("must be {want}, got {got}")]
pub struct ValueError {
    /// What the value must be ("positive", "in [0, 1)", …).
    pub want: String,
    /// The value given.
    pub got: f64,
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

pub(super) fn number(v: &toml::Value) -> Option<f64> {
    match v {
        toml::Value::Float(x) => Some(*x),
        toml::Value::Integer(i) => Some(*i as f64),
        _ => None,
    }
}

pub(super) fn dist(
    param: Param,
    value: &toml::Value,
    soc_min: f64,
    field: FieldErr<'_>,
) -> Result<Dist, StudyError> {
    let name = format!("parameters.{}", param.name());
    let sub = |k: &str| format!("{name}.{k}");
    let check = |f: &str, v: f64| param.check(v, soc_min).map_err(|r| field(f, r.to_string()));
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
