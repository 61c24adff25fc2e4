//! What the pack is asked to deliver: the rotor speeds and torques of every log row
//! ([`PackLoad`]), from the measured or the chain's rotor speeds ([`CurrentSource`]).

use super::*;
use crate::rotor_speeds::{rotor_airspeeds, rotor_thrusts, row_input};
use sortie_dynamics::rotor::shaft_torque_nm;

/// Which rotor speeds drive the current (module docs, step 1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CurrentSource {
    /// The logged rotor speeds `mot 1..4`, with the rotor model's torque at the thrust
    /// they give plus J·dΩ/dt of the logged acceleration `dmot 1..4`
    /// ([`sortie_dynamics::rotor::shaft_torque_nm`], J the vehicle file's
    /// `propeller.rotor_inertia_kg_m2`, default 0).
    #[default]
    MeasuredSpeeds,
    /// The rotor-speed chain's predicted speeds (flatness → mixer → rotor model, no
    /// learned residual) and their aerodynamic torques — what `check` draws (no
    /// inertia torque).
    ChainSpeeds,
}

impl CurrentSource {
    /// snake_case name as written in summaries.
    pub fn name(self) -> &'static str {
        match self {
            CurrentSource::MeasuredSpeeds => "measured_speeds",
            CurrentSource::ChainSpeeds => "chain_speeds",
        }
    }
}

/// One log as the pack sees it: the rotor inputs of every row and the measured
/// terminal voltage of that row.
#[derive(Debug, Clone, PartialEq)]
pub struct PackLoad {
    /// The log's source path.
    pub source: PathBuf,
    /// Time of each row \[s\].
    pub t_s: Vec<f64>,
    /// Measured terminal voltage of each row \[V\].
    pub v_meas_v: Vec<f64>,
    /// Rotor speeds and torques of each row, at the log's Δt.
    pub inputs: RotorInputs,
    /// Rotor samples whose mixer thrust was negative and clamped to 0
    /// ([`CurrentSource::ChainSpeeds`] only).
    pub clamped_samples: usize,
}

impl PackLoad {
    /// A load from its parts: one time, one measured voltage (positive, finite) per row of
    /// `inputs`. For synthetic tests and for loads built from other logs.
    pub fn new(
        source: PathBuf,
        t_s: Vec<f64>,
        v_meas_v: Vec<f64>,
        inputs: RotorInputs,
    ) -> Result<Self, PackVoltageError> {
        let bad = |row: usize, message: String| PackVoltageError::Log {
            file: source.clone(),
            row,
            message,
        };
        if t_s.len() != inputs.len() || v_meas_v.len() != inputs.len() {
            return Err(bad(
                0,
                format!(
                    "{} times and {} voltages for {} rows of rotor inputs",
                    t_s.len(),
                    v_meas_v.len(),
                    inputs.len()
                ),
            ));
        }
        if let Some(row) = v_meas_v.iter().position(|v| !(v.is_finite() && *v > 0.0)) {
            return Err(bad(
                row,
                format!(
                    "measured voltage `vbat` = {} V: expected a positive number",
                    v_meas_v[row]
                ),
            ));
        }
        Ok(Self {
            source,
            t_s,
            v_meas_v,
            inputs,
            clamped_samples: 0,
        })
    }

    /// The load of a NeuroBEM log under the rotor-speed chain `model` (module docs,
    /// step 1). Errors name the log and the row.
    pub fn from_log(
        log: &NeuroBemLog,
        model: &ValidationModel,
        current: CurrentSource,
    ) -> Result<Self, PackVoltageError> {
        let n = log.len();
        let rotor = model.effective_rotor();
        let rho = model.env.rho_kg_m3;
        let chain = |source| PackVoltageError::Chain {
            file: log.source.clone(),
            source,
        };
        let mut omega = Vec::with_capacity(4 * n);
        let mut torque = Vec::with_capacity(4 * n);
        let mut clamped_samples = 0;
        for i in 0..n {
            let input = row_input(log, model, i).map_err(chain)?;
            let air = rotor_airspeeds(model, &input);
            let thrusts = match current {
                CurrentSource::MeasuredSpeeds => std::array::from_fn(|k| {
                    model.rotor_thrust_n(log.mot_rad_s[i][k], air[k][0], air[k][1])
                }),
                CurrentSource::ChainSpeeds => {
                    let (t, clamped) = rotor_thrusts(model, &input);
                    clamped_samples += clamped;
                    t
                }
            };
            for k in 0..4 {
                let op = operating_point(&rotor, thrusts[k], air[k], rho)
                    .map_err(|source| chain(ValidationError::Rotor { row: i, source }))?;
                let (w, q) = match current {
                    CurrentSource::MeasuredSpeeds => (
                        log.mot_rad_s[i][k],
                        shaft_torque_nm(
                            op.torque_nm,
                            model.rotor_inertia_kg_m2,
                            log.dmot_rad_s2[i][k],
                        ),
                    ),
                    CurrentSource::ChainSpeeds => (op.omega_rad_s, op.torque_nm),
                };
                omega.push(w);
                torque.push(q);
            }
        }
        let inputs = RotorInputs::new(log.dt, 4, omega, torque, None).map_err(|source| {
            PackVoltageError::Inputs {
                file: log.source.clone(),
                source,
            }
        })?;
        let mut load = Self::new(
            log.source.clone(),
            log.t.clone(),
            log.vbat_v.clone(),
            inputs,
        )?;
        load.clamped_samples = clamped_samples;
        Ok(load)
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.t_s.len()
    }

    /// Always false: a load has rows.
    pub fn is_empty(&self) -> bool {
        self.t_s.is_empty()
    }

    /// The rows `0..cut` and `cut..len` of the log's halves (`cut = len / 2`, as the
    /// rotor-speed halves of `sortie validate`).
    pub fn halves(&self) -> (Range<usize>, Range<usize>) {
        let cut = self.len() / 2;
        (0..cut, cut..self.len())
    }
}

/// The rotor model's operating point at `thrust_n` with hub airspeed `air` = (V_⊥, V_∥).
fn operating_point(
    rotor: &RotorModel,
    thrust_n: f64,
    air: [f64; 2],
    rho: f64,
) -> Result<sortie_dynamics::rotor::RotorOperatingPoint, sortie_dynamics::rotor::RotorError> {
    rotor.evaluate(thrust_n, air[0], air[1], rho)
}
