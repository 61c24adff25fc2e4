//! `[autopilot]`: how the vehicle's flight controller flies the legs a mission does not
//! time itself — the return to home (RTL), take-off and landing, and the legs of a
//! ground-station plan that names no speed. Every key is optional; the defaults mirror
//! the stock PX4 and ArduPilot Copter parameters named on each constant.

use serde::{Deserialize, Serialize};
use sortie_energy::ParamError;

/// Height above home the return climbs to if it is lower \[m\]: 30 m, between ArduPilot
/// Copter's `RTL_ALT` (1500 cm) and PX4's `RTL_RETURN_ALT` (60 m), at PX4's
/// `RTL_DESCEND_ALT` (30 m).
pub const DEFAULT_RETURN_ALTITUDE_M: f64 = 30.0;
/// Horizontal speed of the return [m/s]: 5 m/s, PX4's `MPC_XY_CRUISE` (the speed of
/// Return mode) and ArduPilot's `WPNAV_SPEED` (500 cm/s; `RTL_SPEED` = 0 means it).
pub const DEFAULT_RETURN_SPEED_MPS: f64 = 5.0;
/// Climb speed of vertical legs [m/s]: 2.5 m/s, ArduPilot's `WPNAV_SPEED_UP`
/// (250 cm/s); PX4's `MPC_Z_V_AUTO_UP` is 3 m/s.
pub const DEFAULT_CLIMB_SPEED_MPS: f64 = 2.5;
/// Descent speed of vertical legs [m/s]: 1.5 m/s, ArduPilot's `WPNAV_SPEED_DN`
/// (150 cm/s) and PX4's `MPC_Z_V_AUTO_DN` (1.5 m/s).
pub const DEFAULT_DESCENT_SPEED_MPS: f64 = 1.5;
/// Horizontal speed of a plan's legs when the plan names none [m/s]: 5 m/s, PX4's
/// `MPC_XY_CRUISE` and ArduPilot's `WPNAV_SPEED` (500 cm/s).
pub const DEFAULT_CRUISE_SPEED_MPS: f64 = 5.0;

/// `[autopilot]` as written: each key optional (absent: the default constant above).
#[derive(Debug, Clone, Copy, PartialEq, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct AutopilotConfig {
    /// Height above home an RTL climbs to if lower \[m\] (PX4 `RTL_RETURN_ALT`,
    /// ArduPilot `RTL_ALT`); default [`DEFAULT_RETURN_ALTITUDE_M`].
    pub return_altitude_m: Option<f64>,
    /// Horizontal speed home [m/s] (ArduPilot `RTL_SPEED`); default
    /// [`DEFAULT_RETURN_SPEED_MPS`].
    pub return_speed_mps: Option<f64>,
    /// Climb speed of vertical legs (take-off, the RTL climb) [m/s]; default
    /// [`DEFAULT_CLIMB_SPEED_MPS`].
    pub climb_speed_mps: Option<f64>,
    /// Descent speed of vertical legs (landing) [m/s]; default
    /// [`DEFAULT_DESCENT_SPEED_MPS`].
    pub descent_speed_mps: Option<f64>,
    /// Horizontal speed of a ground-station plan's legs when it names none [m/s];
    /// default [`DEFAULT_CRUISE_SPEED_MPS`].
    pub cruise_speed_mps: Option<f64>,
}

/// Which keys of [`Autopilot`] the vehicle file gave (`false`: the default).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct AutopilotFromFile {
    /// `return_altitude_m` was in the file.
    pub return_altitude_m: bool,
    /// `return_speed_mps` was in the file.
    pub return_speed_mps: bool,
    /// `climb_speed_mps` was in the file.
    pub climb_speed_mps: bool,
    /// `descent_speed_mps` was in the file.
    pub descent_speed_mps: bool,
    /// `cruise_speed_mps` was in the file.
    pub cruise_speed_mps: bool,
}

/// The autopilot's speeds and return altitude, validated, defaults filled in.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Autopilot {
    /// Height above home an RTL climbs to if lower \[m\].
    pub return_altitude_m: f64,
    /// Horizontal speed of the return [m/s].
    pub return_speed_mps: f64,
    /// Climb speed of vertical legs [m/s].
    pub climb_speed_mps: f64,
    /// Descent speed of vertical legs [m/s].
    pub descent_speed_mps: f64,
    /// Horizontal speed of a plan's legs that name none [m/s].
    pub cruise_speed_mps: f64,
    /// Which of these the vehicle file gave.
    pub from_file: AutopilotFromFile,
}

impl Default for Autopilot {
    /// Every default (a vehicle file without `[autopilot]`).
    fn default() -> Self {
        Self {
            return_altitude_m: DEFAULT_RETURN_ALTITUDE_M,
            return_speed_mps: DEFAULT_RETURN_SPEED_MPS,
            climb_speed_mps: DEFAULT_CLIMB_SPEED_MPS,
            descent_speed_mps: DEFAULT_DESCENT_SPEED_MPS,
            cruise_speed_mps: DEFAULT_CRUISE_SPEED_MPS,
            from_file: AutopilotFromFile::default(),
        }
    }
}

impl Autopilot {
    /// The keys of `c` over the defaults; refuses a value that is not finite and > 0,
    /// naming the key (`autopilot.return_speed_mps`).
    pub fn from_config(c: &AutopilotConfig) -> Result<Self, ParamError> {
        let d = Self::default();
        let pick = |name: &str, v: Option<f64>, default: f64| -> Result<f64, ParamError> {
            match v {
                None => Ok(default),
                Some(x) if x.is_finite() && x > 0.0 => Ok(x),
                Some(x) => Err(ParamError::new(
                    format!("autopilot.{name}"),
                    format!("must be positive and finite, got {x}"),
                )),
            }
        };
        Ok(Self {
            return_altitude_m: pick(
                "return_altitude_m",
                c.return_altitude_m,
                d.return_altitude_m,
            )?,
            return_speed_mps: pick("return_speed_mps", c.return_speed_mps, d.return_speed_mps)?,
            climb_speed_mps: pick("climb_speed_mps", c.climb_speed_mps, d.climb_speed_mps)?,
            descent_speed_mps: pick(
                "descent_speed_mps",
                c.descent_speed_mps,
                d.descent_speed_mps,
            )?,
            cruise_speed_mps: pick("cruise_speed_mps", c.cruise_speed_mps, d.cruise_speed_mps)?,
            from_file: AutopilotFromFile {
                return_altitude_m: c.return_altitude_m.is_some(),
                return_speed_mps: c.return_speed_mps.is_some(),
                climb_speed_mps: c.climb_speed_mps.is_some(),
                descent_speed_mps: c.descent_speed_mps.is_some(),
                cruise_speed_mps: c.cruise_speed_mps.is_some(),
            },
        })
    }
}
