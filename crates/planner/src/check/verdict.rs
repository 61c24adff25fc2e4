//! Stage 6 of the check: the verdict — what a check found ([`CheckResult`]), its
//! violations and margins as `summary.json` lists them.

use serde::Serialize;
use sortie_energy::{RunSummary, Trace};

use super::constraints::{ConstraintResult, EffectiveLimits, Endurance};
use crate::vehicle::RotorCalibration;
use sortie_dynamics::flatness::Vec3;

/// The flight, per sample (one lap): what the flatness and rotor chain computed.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Samples {
    /// t_k \[s\].
    pub t_s: Vec<f64>,
    /// Position \[m\], world ENU.
    pub position_m: Vec<Vec3>,
    /// Ground speed ‖v‖ [m/s].
    pub speed_mps: Vec<f64>,
    /// ‖a‖ [m/s²].
    pub accel_mps2: Vec<f64>,
    /// Tilt of the thrust axis from vertical \[deg\].
    pub tilt_deg: Vec<f64>,
    /// Collective thrust T \[N\].
    pub thrust_n: Vec<f64>,
    /// Rotor thrusts from the mixer \[N\] (negative = infeasible wrench).
    pub rotor_thrust_n: Vec<[f64; 4]>,
    /// Rotor speeds Ω [rad/s].
    pub omega_rad_s: Vec<[f64; 4]>,
    /// Rotor shaft torques Q [N·m].
    pub torque_nm: Vec<[f64; 4]>,
    /// Whether flatness found an attitude (false: free fall or heading singularity).
    pub attitude_ok: Vec<bool>,
}

impl Samples {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.t_s.len()
    }
    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.t_s.is_empty()
    }
}

/// A violated constraint, as `summary.json` lists it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Violation {
    /// Which constraint.
    pub constraint: &'static str,
    /// Time of the worst violation \[s\].
    pub t_s: f64,
    /// Position of the worst violation \[m\].
    pub position_m: Vec3,
    /// The value there.
    pub value: f64,
    /// The limit there.
    pub limit: f64,
    /// By how much it is exceeded (> 0, in `unit`).
    pub by: f64,
    /// Unit.
    pub unit: &'static str,
    /// First time in violation \[s\].
    pub first_t_s: Option<f64>,
    /// Steps in violation.
    pub steps: u64,
}

/// A satisfied constraint and its margin.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Margin {
    /// Which constraint.
    pub constraint: &'static str,
    /// Worst value.
    pub value: f64,
    /// Limit.
    pub limit: f64,
    /// Margin (≥ 0, in `unit`).
    pub margin: f64,
    /// Margin relative to |limit|, for upper limits and the cut-off voltage (`null`
    /// otherwise).
    pub margin_rel: Option<f64>,
    /// Unit.
    pub unit: &'static str,
    /// Where the margin is smallest \[s\].
    pub t_s: f64,
    /// Where the margin is smallest \[m\].
    pub position_m: Vec3,
}

/// Rotor figures in steady hover at the mission's mass and density.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct HoverPoint {
    /// m·g/4 \[N\].
    pub thrust_per_rotor_n: f64,
    /// Rotor speed \[rpm\].
    pub rpm: f64,
    /// Shaft torque [N·m].
    pub torque_nm: f64,
    /// Shaft power per rotor \[W\].
    pub power_w: f64,
}

/// Everything a check found.
#[derive(Debug, Clone)]
pub struct CheckResult {
    /// All constraints hold (endurance: at least one lap and the kinematics hold).
    pub feasible: bool,
    /// The limits applied.
    pub limits: EffectiveLimits,
    /// All-up mass flown (vehicle + payload) \[kg\].
    pub mass_kg: f64,
    /// Air density [kg/m³].
    pub rho_kg_m3: f64,
    /// Duration of the plan (one lap) \[s\].
    pub mission_time_s: f64,
    /// Path length of the plan \[m\].
    pub path_length_m: f64,
    /// Steady hover at the mission's mass and density.
    pub hover: HoverPoint,
    /// The rotor model's provenance and fit error.
    pub calibration: RotorCalibration,
    /// The electrical run.
    pub summary: RunSummary,
    /// Every constraint, in a fixed order.
    pub constraints: Vec<ConstraintResult>,
    /// `--endurance` outcome.
    pub endurance: Option<Endurance>,
    /// One lap of the flight model.
    pub samples: Samples,
    /// The electrical trace, per step.
    pub trace: Trace,
    /// Largest rotor thrust the ESC can hold at each step's V_B \[N\].
    pub thrust_max_n: Vec<f64>,
}

impl CheckResult {
    /// The violated constraints.
    pub fn violations(&self) -> Vec<Violation> {
        self.constraints
            .iter()
            .filter(|c| !c.satisfied)
            .map(|c| Violation {
                constraint: c.constraint,
                t_s: c.t_s,
                position_m: c.position_m,
                value: c.value,
                limit: c.limit,
                by: -c.margin,
                unit: c.unit,
                first_t_s: c.first_violation_t_s,
                steps: c.violating_steps,
            })
            .collect()
    }

    /// The names of the violated constraints, in the fixed order of [`Self::constraints`].
    pub fn violated(&self) -> Vec<&'static str> {
        self.constraints
            .iter()
            .filter(|c| !c.satisfied)
            .map(|c| c.constraint)
            .collect()
    }

    /// Whether the constraint named `constraint` (e.g. `"acceleration"`) is violated.
    pub fn violates(&self, constraint: &str) -> bool {
        self.constraints
            .iter()
            .any(|c| !c.satisfied && c.constraint == constraint)
    }

    /// The satisfied constraints with their margins.
    pub fn margins(&self) -> Vec<Margin> {
        self.constraints
            .iter()
            .filter(|c| c.satisfied)
            .map(|c| Margin {
                constraint: c.constraint,
                value: c.value,
                limit: c.limit,
                margin: c.margin,
                margin_rel: (c.limit != 0.0 && c.sense == "max"
                    || c.constraint == "battery_voltage")
                    .then(|| c.margin / c.limit.abs()),
                unit: c.unit,
                t_s: c.t_s,
                position_m: c.position_m,
            })
            .collect()
    }
}
