//! How a run is made and why it ends: [`RunOptions`], [`EndReason`], the time limit.

use super::*;

/// Why a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EndReason {
    /// SoC reached the floor.
    SocFloor,
    /// Terminal voltage fell below the cut-off.
    VoltageCutoff,
    /// Terminal voltage collapsed to ≤ 0: the pack cannot deliver the demanded power.
    VoltageCollapse,
    /// The inputs ran out (no repeat).
    InputsExhausted,
    /// The time limit was reached.
    TimeLimit,
    /// A whole lap drew no charge, so repeating would never end.
    NoDischarge,
}

impl EndReason {
    /// snake_case name as written in summaries.
    pub fn name(self) -> &'static str {
        match self {
            EndReason::SocFloor => "soc_floor",
            EndReason::VoltageCutoff => "voltage_cutoff",
            EndReason::VoltageCollapse => "voltage_collapse",
            EndReason::InputsExhausted => "inputs_exhausted",
            EndReason::TimeLimit => "time_limit",
            EndReason::NoDischarge => "no_discharge",
        }
    }
}

/// How a run is carried out and when it stops.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunOptions {
    /// Battery model.
    pub model: BatteryModel,
    /// Repeat the inputs as a closed lap until another stop condition.
    pub repeat: bool,
    /// Stop after this much simulated time \[s\]. A repeating run without one stops after
    /// [`DEFAULT_REPEAT_LIMIT_S`].
    pub max_time_s: Option<f64>,
    /// SoC_0 (ignored when [`RunOptions::resume`] is set: the run then starts from that
    /// state's SoC).
    pub soc_initial: f64,
    /// SoC floor.
    pub soc_min: f64,
    /// Pack cut-off voltage \[V\].
    pub v_cutoff_v: Option<f64>,
    /// Resume a run from this battery state instead of the pack's initial state
    /// ([`crate::Battery::initial_state`] at `soc_initial`): SoC, V_S, V_L, V_B, V_OC and
    /// I_B,k−1 exactly as given, e.g. the state a [`crate::Trace`] recorded at some step
    /// ([`crate::Trace::state_at`]), so that a run over the remaining rows continues that
    /// run bit for bit. `soc_initial` is then ignored. The state must be one of this
    /// pack under this model (the constant model keeps the given V_B throughout).
    /// `None`: start at rest (the usual case).
    pub resume: Option<BatteryState>,
}

/// Time limit of a repeating run that names none: one week of flight.
pub const DEFAULT_REPEAT_LIMIT_S: f64 = 7.0 * 24.0 * 3600.0;

impl RunOptions {
    /// Options from the vehicle's battery configuration: its SoC_0, floor and cut-off,
    /// no repeat, no time limit.
    pub fn for_vehicle(pt: &Powertrain, model: BatteryModel) -> Self {
        let p = &pt.battery.params;
        Self {
            model,
            repeat: false,
            max_time_s: None,
            soc_initial: p.soc_initial,
            soc_min: p.soc_min,
            v_cutoff_v: p.v_cutoff_v,
            resume: None,
        }
    }

    /// The state the run starts from: [`RunOptions::resume`], else the pack's initial
    /// state at `soc_initial` under the run's model.
    pub fn start_state(&self, pt: &Powertrain) -> BatteryState {
        match self.resume {
            Some(st) => st,
            None => pt.battery.initial_state(self.model, self.soc_initial),
        }
    }

    pub(super) fn check(&self) -> Result<(), InputError> {
        let bad = |field, reason: String| Err(InputError::Option { field, reason });
        let soc0 = match &self.resume {
            None => {
                if !(0.0..=1.0).contains(&self.soc_initial) {
                    return bad(
                        "soc_initial",
                        format!("must lie in [0, 1], got {}", self.soc_initial),
                    );
                }
                self.soc_initial
            }
            Some(st) => {
                check_resume(st)?;
                st.soc
            }
        };
        if !(0.0..=1.0).contains(&self.soc_min) || self.soc_min >= soc0 {
            let upper = match self.resume {
                Some(_) => format!("resume.soc = {soc0}"),
                None => "soc_initial".to_owned(),
            };
            return bad(
                "soc_min",
                format!("must lie in [0, {upper}), got {}", self.soc_min),
            );
        }
        if let Some(t) = self.max_time_s {
            if !(t.is_finite() && t > 0.0) {
                return bad("max_time_s", format!("must be positive, got {t}"));
            }
        }
        if let Some(v) = self.v_cutoff_v {
            if !(v.is_finite() && v > 0.0) {
                return bad("v_cutoff_v", format!("must be positive, got {v}"));
            }
        }
        Ok(())
    }
}

/// Refuses a resumed state that no run could have reached: a value that is not
/// finite, SoC outside [0, 1], V_B or V_OC not positive.
fn check_resume(st: &BatteryState) -> Result<(), InputError> {
    let bad = |field, reason: String| Err(InputError::Option { field, reason });
    let fields = [
        ("resume.soc", st.soc),
        ("resume.v_s", st.v_s),
        ("resume.v_l", st.v_l),
        ("resume.v_b", st.v_b),
        ("resume.v_oc", st.v_oc),
        ("resume.i_prev", st.i_prev),
    ];
    if let Some((field, v)) = fields.iter().find(|(_, v)| !v.is_finite()) {
        return bad(field, format!("must be finite, got {v}"));
    }
    if !(0.0..=1.0).contains(&st.soc) {
        return bad("resume.soc", format!("must lie in [0, 1], got {}", st.soc));
    }
    for (field, v) in [("resume.v_b", st.v_b), ("resume.v_oc", st.v_oc)] {
        if v <= 0.0 {
            return bad(field, format!("must be positive, got {v} V"));
        }
    }
    Ok(())
}

/// Steps after which a run with `opts` and step `dt` [s] stops for its time limit
/// (`u64::MAX`: none).
pub(super) fn step_limit(opts: &RunOptions, dt: f64) -> u64 {
    let time_limit = opts
        .max_time_s
        .or(opts.repeat.then_some(DEFAULT_REPEAT_LIMIT_S));
    match time_limit {
        Some(t) => ((t / dt) * (1.0 + 1e-12)).floor().max(1.0) as u64,
        None => u64::MAX,
    }
}
