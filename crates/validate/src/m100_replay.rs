//! Replay of a logged DJI Matrice 100 flight through the whole model, compared with the
//! measured battery current and voltage (issue #5, item 3). Submodules: [`preflight`]
//! (the flight's route → a mission → `check`, item 4), [`set`] (replay and pre-flight
//! over a folder, item 5), [`fit`] (mass, drag area and R₀ on a fixed training split,
//! item 6).
//!
//! # What is replayed
//! The log is resampled on a uniform grid ([`M100Model::dt_s`], default 0.1 s) with
//! [`M100Log::resample`] (linear inside samples, never across a gap longer than
//! [`M100Model::max_gap_s`], default 1 s). On each covered grid point:
//! 1. **Kinematics**: world velocity `R(q)·v_body` from the log; world acceleration by a
//!    central difference of the resampled velocity inside its span, smoothed by a centred
//!    moving average of ±[`ACC_SMOOTH_HALF_WINDOW_S`]; body angular acceleration likewise
//!    from the logged body rates. The logged accelerometer is **not** used: at the log's
//!    ≈ 6.7 Hz it does not match the differentiated velocity horizontally, and the
//!    pre-flight prediction (which only has a trajectory) must use the same chain.
//! 2. **Air-relative velocity**: horizontal from the anemometer (its bearing and speed,
//!    see [`sortie_logs::m100`]), vertical = the vehicle's vertical velocity (no vertical
//!    wind: the FT205 is 2-D). The ambient wind handed to flatness is
//!    `v_world − v_air` at that instant ([`WindSource::Anemometer`], default), or none.
//! 3. **Flatness with the measured attitude** ([`wrench_from_measured`]): thrust
//!    `T = z_bᵀ(m(a + g e_z) − f_aero)` with quadratic body drag ½ρC_dA‖v_air‖v_air and
//!    body torques `J ω̇ + ω × Jω`; m = vehicle mass + payload.
//! 4. **Mixer** (quad-X, arm `airframe.arm_length_m`) → four rotor thrusts (a negative one is
//!    set to 0 and counted).
//! 5. **Rotor model** ([`RotorModel`] of the [`FlightVehicle`], calibrated on the APC
//!    13x4.5MR static table at the table's effective diameter 12.95 in), evaluated with the rotor's axial and in-plane
//!    airspeed in the body frame and the ISA density at the take-off altitude →
//!    rotor speed and shaft torque.
//! 6. **Electrical model** ([`Powertrain::step`], Thévenin pack) on the same grid.
//!
//! # Which part of the recording
//! The **motors-on window**: from the first to the last grid point whose measured current
//! exceeds [`M100Model::motors_on_a`] (default 5 A; the ground idle is below 2 A, flight
//! above 10 A). It includes the short spin-up before lift-off and the spin-down after
//! touch-down (both predicted as flight: the model does not know the vehicle is on the
//! ground). Ground idle before and after is not simulated and not compared.
//!
//! The electrical model starts at the window's first grid point from rest
//! (V_S = V_L = 0) with SoC₀ = OCV⁻¹(rest voltage), the rest voltage being the median
//! measured voltage of the ground-idle rows (current < 2 A) in the
//! [`REST_WINDOW_S`] before the window. A recording that starts in the air (no idle
//! rows) uses its first voltage plus R₀·I instead, flagged. A rest voltage above
//! OCV(1) gives SoC₀ = 1, flagged.
//!
//! Inside the window, grid points in a gap are still simulated (the battery state must
//! carry across) with the rotor inputs **held** at the last covered value; they are
//! never compared. All metrics use the covered grid points of the window only.
//!
//! # When the model's pack empties
//! A flight can start with a rest voltage that puts SoC₀ near 0 (flight 60: SoC₀ ≈ 0.08
//! on the datasheet vehicle) while the real pack carried on. The replay then does not
//! stop: it flags the depletion ([`ReplayDiagnostics::model_depleted`], the first grid time in
//! [`ReplayDiagnostics::model_depleted_at_s`]) and continues with the model's SoC **held at 0**
//! and so the OCV at its SoC-0 value OCV(0) (the Thévenin branches keep evolving). The
//! predicted current keeps following the logged flight (the rotor inputs do not depend
//! on the battery), so the charge and current comparisons stay meaningful over the whole
//! window; the predicted voltage past that time is the model's empty-pack voltage, lower
//! than the real one, which the voltage RMSE shows. The SoC never goes negative, and
//! nothing is extrapolated below the OCV table.

use serde::Serialize;
use sortie_energy::{BatteryModel, BatteryState, Powertrain};
use thiserror::Error;

use sortie_dynamics::flatness::{
    rotation_from_quaternion, v3, wrench_from_measured, Airframe, DragModel, Environment,
    FlatnessError, Vec3,
};
use sortie_dynamics::mixer::{Mixer, MixerError};
use sortie_dynamics::rotor::{RotorError, RotorModel};
use sortie_logs::m100::{M100Log, Span, DEFAULT_MAX_GAP_S};
use sortie_logs::DataError;
use sortie_planner::vehicle::{FlightVehicle, LoadError, Vehicle};

pub mod fit;
pub mod own_mass;
pub mod preflight;
pub mod set;

/// Loads a vehicle file as a [`FlightVehicle`]; an APC table that is not beside the
/// vehicle file is taken from `data_dir/apc_propellers/` when it is there (else as
/// [`sortie_planner::vehicle::resolve_apc_table`] says).
pub fn load_flight_vehicle(
    vehicle_path: &std::path::Path,
    data_dir: &std::path::Path,
) -> Result<FlightVehicle, M100Error> {
    let mut vehicle = Vehicle::load(vehicle_path)?;
    if let Some(p) = vehicle.file.propeller.as_mut() {
        if let Some(name) = p.apc_table.as_ref() {
            let in_data = data_dir.join("apc_propellers").join(name);
            let beside = sortie_planner::vehicle::relative_to(vehicle_path, name);
            if !std::path::Path::new(name).is_absolute() && !beside.is_file() && in_data.is_file() {
                p.apc_table = Some(in_data.to_string_lossy().into_owned());
            }
        }
    }
    Ok(FlightVehicle::from_vehicle(vehicle)?)
}

/// Payload mass used when the flight's payload is unknown \[kg\]: the mean of the data
/// set's design values {0, 250, 500} g (parameters.csv is not available).
pub const DEFAULT_PAYLOAD_KG: f64 = 0.25;
/// Half-width of the moving average applied to differentiated signals \[s\].
pub const ACC_SMOOTH_HALF_WINDOW_S: f64 = 0.5;
/// How far before the motors-on window the rest voltage is taken from \[s\].
pub const REST_WINDOW_S: f64 = 5.0;

/// Errors of the replay.
#[derive(Debug, Error)]
pub enum M100Error {
    /// A data file could not be read.
    #[error(transparent)]
    Data(#[from] DataError),
    /// The vehicle file could not be loaded.
    #[error(transparent)]
    Vehicle(#[from] LoadError),
    /// Rotor-model calibration or evaluation failed.
    #[error("rotor model: {0}")]
    Rotor(#[from] RotorError),
    /// Mixer construction failed.
    #[error("mixer: {0}")]
    Mixer(#[from] MixerError),
    /// The vehicle is not suitable (e.g. not a quadrotor).
    #[error("{0}")]
    Model(String),
    /// The log cannot be replayed; names the file.
    #[error("{file}: {message}")]
    Log {
        /// The log.
        file: std::path::PathBuf,
        /// Why.
        message: String,
    },
}

/// Where the ambient wind used by flatness comes from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum WindSource {
    /// The log's air data: the on-board anemometer's horizontal air-relative velocity at
    /// each instant; for a log without air data (PX4, ArduPilot:
    /// [`crate::log_replay::attitude_wind`]) the steady wind its attitude implies.
    #[default]
    Anemometer,
    /// No wind: air-relative velocity = ground velocity.
    None,
    /// A steady horizontal wind (East, North) \[m/s\]: air-relative velocity = ground
    /// velocity − wind.
    Steady([f64; 2]),
}

/// The Matrice 100 as the replay sees it: the vehicle file's powertrain, airframe
/// (`mass_kg`, `[airframe]`: inertia, arm length, quadratic drag area) and calibrated
/// rotor ([`FlightVehicle`]), plus the payload and the replay settings.
#[derive(Debug, Clone)]
pub struct M100Model {
    /// The electrical model (from the vehicle file).
    pub powertrain: Powertrain,
    /// Mass without payload \[kg\] (vehicle file `mass_kg`).
    pub mass_kg: f64,
    /// Payload \[kg\] (default [`DEFAULT_PAYLOAD_KG`]).
    pub payload_kg: f64,
    /// Inertia [kg·m²] (`airframe.inertia_kg_m2`).
    pub inertia_kg_m2: Vec3,
    /// Drag area \[m²\] (`airframe.drag.cd_area_m2`).
    pub cd_area_m2: f64,
    /// Arm length \[m\] (`airframe.arm_length_m`).
    pub arm_length_m: f64,
    /// Calibrated rotor model.
    pub rotor: RotorModel,
    /// Max relative static-power error of the calibration.
    pub rotor_fit_max_rel_err: f64,
    /// Wind source.
    pub wind: WindSource,
    /// Grid step \[s\].
    pub dt_s: f64,
    /// Longest interpolated interval \[s\].
    pub max_gap_s: f64,
    /// Current above which the motors are on \[A\].
    pub motors_on_a: f64,
}

impl M100Model {
    /// Builds the replay model of a flight vehicle: it must be a quadrotor with
    /// quadratic (or no) body drag.
    pub fn from_flight_vehicle(fv: &FlightVehicle) -> Result<Self, M100Error> {
        let path = &fv.vehicle.path;
        if fv.vehicle.file.rotors != 4 {
            return Err(M100Error::Model(format!(
                "{}: field `rotors`: the M100 replay needs a quadrotor, the file has {}",
                path.display(),
                fv.vehicle.file.rotors
            )));
        }
        let cd_area_m2 = match fv.airframe.drag {
            DragModel::Quadratic { cd_area_m2 } => cd_area_m2,
            DragModel::None => 0.0,
            DragModel::LinearRotorDrag { .. } => {
                return Err(M100Error::Model(format!(
                    "{}: field `airframe.drag.kind`: the M100 replay needs `quadratic` or `none`",
                    path.display()
                )))
            }
        };
        Ok(Self {
            powertrain: fv.vehicle.powertrain.clone(),
            mass_kg: fv.airframe.mass_kg,
            payload_kg: DEFAULT_PAYLOAD_KG,
            inertia_kg_m2: fv.airframe.inertia_kg_m2,
            cd_area_m2,
            arm_length_m: fv.arm_length_m,
            rotor: fv.rotor,
            rotor_fit_max_rel_err: fv.calibration.max_abs_rel_power_err.unwrap_or(0.0),
            wind: WindSource::Anemometer,
            dt_s: 0.1,
            max_gap_s: DEFAULT_MAX_GAP_S,
            motors_on_a: 5.0,
        })
    }

    /// Loads `vehicle_path` as a [`FlightVehicle`] and builds the replay model. The APC
    /// table is taken from `data_dir/apc_propellers/` when it is there, else where
    /// [`sortie_planner::vehicle::resolve_apc_table`] finds it.
    pub fn load(
        vehicle_path: &std::path::Path,
        data_dir: &std::path::Path,
    ) -> Result<Self, M100Error> {
        Self::from_flight_vehicle(&load_flight_vehicle(vehicle_path, data_dir)?)
    }

    fn airframe(&self) -> Airframe {
        Airframe {
            mass_kg: self.mass_kg + self.payload_kg,
            inertia_kg_m2: self.inertia_kg_m2,
            drag: DragModel::Quadratic {
                cd_area_m2: self.cd_area_m2,
            },
        }
    }
}

/// One compared grid point.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ReplaySample {
    /// Time since the recording started \[s\].
    pub t_s: f64,
    /// Predicted battery current \[A\].
    pub i_pred_a: f64,
    /// Measured (offset-corrected) battery current \[A\].
    pub i_meas_a: f64,
    /// Predicted terminal voltage \[V\].
    pub v_pred_v: f64,
    /// Measured terminal voltage \[V\].
    pub v_meas_v: f64,
    /// Predicted collective thrust \[N\].
    pub thrust_n: f64,
    /// Mean of the four predicted rotor speeds [rad/s].
    pub omega_mean_pred_rad_s: f64,
}

/// Comparison metrics over the compared grid points (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ReplayMetrics {
    /// RMS of predicted − measured current \[A\].
    pub current_rmse_a: f64,
    /// `current_rmse_a` / mean measured current.
    pub current_rmse_rel: f64,
    /// RMS of predicted − measured voltage \[V\].
    pub voltage_rmse_v: f64,
    /// `voltage_rmse_v` / mean measured voltage.
    pub voltage_rmse_rel: f64,
    /// (predicted − measured consumed charge) / measured.
    pub charge_error_rel: f64,
    /// (predicted − measured terminal energy) / measured.
    pub energy_error_rel: f64,
    /// Measured consumed charge \[Ah\].
    pub charge_meas_ah: f64,
    /// Predicted consumed charge \[Ah\].
    pub charge_pred_ah: f64,
    /// Measured energy \[Wh\].
    pub energy_meas_wh: f64,
    /// Predicted energy \[Wh\].
    pub energy_pred_wh: f64,
    /// Mean measured current \[A\].
    pub mean_current_meas_a: f64,
    /// Mean predicted current \[A\].
    pub mean_current_pred_a: f64,
}

/// What a replay found besides its series and metrics: the window, the initial state and
/// the steps the model clamped (the same fields in every replay's summary).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ReplayDiagnostics {
    /// Motors-on window \[s\].
    pub window_s: (f64, f64),
    /// Compared time \[s\] (covered grid points × dt).
    pub compared_s: f64,
    /// Window time not compared because of gaps \[s\].
    pub gap_s: f64,
    /// Rest voltage SoC₀ was taken from \[V\].
    pub rest_voltage_v: f64,
    /// Initial SoC.
    pub soc_initial: f64,
    /// SoC₀ clamped to 1 (rest voltage above OCV(1)).
    pub soc_clamped: bool,
    /// SoC₀ from a loaded voltage (no ground idle before the window).
    pub soc_from_loaded_voltage: bool,
    /// Grid points where a rotor thrust came out negative and was set to 0.
    pub clamped_rotor_steps: usize,
    /// Grid points with ESC saturation.
    pub saturated_steps: usize,
    /// Air density used [kg/m³].
    pub rho_kg_m3: f64,
    /// The model's SoC reached 0 inside the window (module docs: it is then held at 0
    /// and the replay goes on to the end of the log).
    pub model_depleted: bool,
    /// Time since the recording started at which the model's SoC reached 0 \[s\].
    pub model_depleted_at_s: Option<f64>,
}

/// The result of a replay: metrics, time series and diagnostics.
#[derive(Debug, Clone, Serialize)]
pub struct M100Replay {
    /// The log.
    pub source: std::path::PathBuf,
    /// Window, initial state, clamped steps.
    #[serde(flatten)]
    pub diagnostics: ReplayDiagnostics,
    /// Metrics.
    pub metrics: ReplayMetrics,
    /// The compared grid points, by time.
    pub series: Vec<ReplaySample>,
}

/// Centred moving average of half-width `h` samples (shrinking at the ends), by prefix
/// sums: the replay's smoothing of derived accelerations and, for the NeuroBEM pack
/// voltage, the measurement's band (`pack_voltage::VoltagePrediction::in_band`).
pub fn centred_mean(x: &[f64], h: usize) -> Vec<f64> {
    let n = x.len();
    let mut prefix = vec![0.0; n + 1];
    for i in 0..n {
        prefix[i + 1] = prefix[i] + x[i];
    }
    (0..n)
        .map(|i| {
            let a = i.saturating_sub(h);
            let b = (i + h + 1).min(n);
            (prefix[b] - prefix[a]) * (1.0 / (b - a) as f64)
        })
        .collect()
}

/// [`centred_mean`] of each component.
pub(crate) fn smooth3(x: &[Vec3], h: usize) -> Vec<Vec3> {
    let [a, b, c] = [0, 1, 2].map(|k| centred_mean(&x.iter().map(|v| v[k]).collect::<Vec<_>>(), h));
    (0..x.len()).map(|i| [a[i], b[i], c[i]]).collect()
}

/// Time derivative by central differences (one-sided at the ends) of a uniform series.
pub(crate) fn derivative3(x: &[Vec3], dt: f64) -> Vec<Vec3> {
    let n = x.len();
    if n < 2 {
        return vec![[0.0; 3]; n];
    }
    (0..n)
        .map(|i| {
            let (a, b) = (i.saturating_sub(1), (i + 1).min(n - 1));
            v3::scale(v3::sub(x[b], x[a]), 1.0 / ((b - a) as f64 * dt))
        })
        .collect()
}

/// Rotor inputs of one covered grid point.
#[derive(Clone, Copy)]
struct GridPoint {
    omega: [f64; 4],
    torque: [f64; 4],
    thrust_n: f64,
    clamped: bool,
    i_meas: f64,
    v_meas: f64,
    t: f64,
}

/// SoC whose OCV equals `v` (bisection on the monotone OCV), clamped to [0, 1].
pub(crate) fn soc_from_ocv(pt: &Powertrain, v: f64) -> (f64, bool) {
    soc_at_ocv(&pt.battery.ocv, v)
}

/// SoC at which the pack curve `ocv` equals `v` (bisection on the monotone curve), and
/// whether it was clamped to [0, 1].
pub(crate) fn soc_at_ocv(ocv: &sortie_energy::ocv::Ocv, v: f64) -> (f64, bool) {
    if v >= ocv.eval(1.0) {
        return (1.0, true);
    }
    if v <= ocv.eval(0.0) {
        return (0.0, true);
    }
    let (mut lo, mut hi) = (0.0, 1.0);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if ocv.eval(mid) < v {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    (0.5 * (lo + hi), false)
}

/// What the replay needs from a log, whatever its format (an [`M100Log`] or a neutral
/// `FlightLog`, see [`crate::log_replay`]): the resampled spans, the take-off altitude,
/// the battery samples the rest voltage is taken from and, when the log says when the
/// motors were on, that window.
#[derive(Debug, Clone)]
pub struct ReplayInput {
    /// The log (named in errors).
    pub source: std::path::PathBuf,
    /// The log on the replay grid ([`Span::current_a`] 0 where not measured).
    pub spans: Vec<Span>,
    /// Take-off altitude above mean sea level \[m\] (air density).
    pub alt_m: f64,
    /// Battery samples (time \[s\], voltage \[V\], current \[A\], 0 where not measured).
    pub battery_rows: Vec<(f64, f64, f64)>,
    /// The motors-on window \[s\] when the log gives it; `None`: from the measured
    /// current ([`M100Model::motors_on_a`], module docs).
    pub window_s: Option<(f64, f64)>,
}

/// A replay before its metrics: the diagnostics and the compared series.
#[derive(Debug, Clone)]
pub struct ReplayRun {
    /// Window, initial state, clamped steps.
    pub diagnostics: ReplayDiagnostics,
    /// The compared grid points, by time.
    pub series: Vec<ReplaySample>,
}

/// Replays `log` through `model` and compares with the measured current and voltage
/// (module docs define the window, the initial state and the metrics).
pub fn replay(log: &M100Log, model: &M100Model) -> Result<M100Replay, M100Error> {
    let input = ReplayInput {
        source: log.source.clone(),
        spans: log.resample(model.dt_s, model.max_gap_s)?,
        alt_m: log.origin_lon_lat_alt[2],
        battery_rows: (0..log.t_s.len())
            .map(|k| (log.t_s[k], log.voltage_v[k], log.current_a[k]))
            .collect(),
        window_s: None,
    };
    let r = replay_input(&input, model)?;
    let metrics = metrics(&r.series, model.dt_s).ok_or_else(|| M100Error::Log {
        file: log.source.clone(),
        message: "the motors-on window has no measured current to compare with".into(),
    })?;
    Ok(M100Replay {
        source: log.source.clone(),
        diagnostics: r.diagnostics,
        metrics,
        series: r.series,
    })
}

/// The replay of any [`ReplayInput`] (module docs: kinematics, flatness, mixer, rotor,
/// Thévenin pack on the grid; the window, SoC₀ and the depletion rule), without metrics.
pub fn replay_input(input: &ReplayInput, model: &M100Model) -> Result<ReplayRun, M100Error> {
    let fail = |message: String| M100Error::Log {
        file: input.source.clone(),
        message,
    };
    let dt = model.dt_s;
    let airframe = model.airframe();
    let rho = sortie_dynamics::atmosphere::isa_density_kg_m3(input.alt_m)
        .map_err(|e| fail(format!("air density: {e}")))?;
    let hover_rotor_n = airframe.mass_kg * sortie_dynamics::flatness::GRAVITY_M_S2 / 4.0;
    let mixer = Mixer::neurobem(
        model.arm_length_m,
        model.rotor.torque_to_thrust_m(hover_rotor_n, rho)?,
    )?;
    let h = (ACC_SMOOTH_HALF_WINDOW_S / dt).round() as usize;

    // Rotor inputs on every covered grid point, keyed by global grid index.
    let mut points: Vec<(i64, GridPoint)> = Vec::new();
    for span in &input.spans {
        span_points(span, model, &airframe, &mixer, rho, h, &mut points)
            .map_err(|e| fail(format!("t = {:.2} s: flatness: {}", e.1, e.0)))?;
    }
    let on: Vec<usize> = points
        .iter()
        .enumerate()
        .filter(|(_, (_, p))| match input.window_s {
            Some((a, b)) => p.t >= a && p.t <= b,
            None => p.i_meas > model.motors_on_a,
        })
        .map(|(i, _)| i)
        .collect();
    let (Some(&first), Some(&last)) = (on.first(), on.last()) else {
        return Err(fail(match input.window_s {
            Some((a, b)) => format!(
                "no replayable sample (position, velocity, attitude and battery all logged) \
                 while the motors were on, {a:.2} s to {b:.2} s"
            ),
            None => format!(
                "the measured current never exceeds {} A: no motors-on window to replay",
                model.motors_on_a
            ),
        }));
    };
    let (k_start, k_end) = (points[first].0, points[last].0);
    let t_start = points[first].1.t;

    // Rest voltage: ground-idle rows in the REST_WINDOW_S before the window.
    let mut idle: Vec<f64> = input
        .battery_rows
        .iter()
        .filter(|(t, _, i)| *t < t_start && *t >= t_start - REST_WINDOW_S && *i < 2.0)
        .map(|(_, v, _)| *v)
        .collect();
    let pt = &model.powertrain;
    let (rest_v, from_loaded) = if idle.len() >= 3 {
        idle.sort_by(f64::total_cmp);
        (idle[idle.len() / 2], false)
    } else {
        let p = &points[first].1;
        (p.v_meas + pt.battery.params.r0_ohm * p.i_meas, true)
    };
    let (soc0, clamped) = soc_from_ocv(pt, rest_v);
    if soc0 <= 0.0 {
        return Err(fail(format!(
            "rest voltage {rest_v:.3} V is at or below OCV(0): cannot start the pack model"
        )));
    }

    let disc = pt.battery.discretize(dt);
    let mut st: BatteryState = pt.battery.initial_state(BatteryModel::Thevenin, soc0);
    let mut series = Vec::with_capacity(last - first + 1);
    let mut idx = first;
    let mut held = points[first].1;
    let (mut clamped_rotor_steps, mut saturated_steps) = (0usize, 0usize);
    let mut gap_steps = 0usize;
    let mut depleted_at: Option<f64> = None;
    for k in k_start..=k_end {
        let covered = idx <= last && points[idx].0 == k;
        if covered {
            held = points[idx].1;
        }
        let v_b = st.v_b;
        let loads = pt.step(
            BatteryModel::Thevenin,
            &disc,
            &mut st,
            &held.omega,
            &held.torque,
            pt.i_aux_a,
        );
        if !(loads.i_b.is_finite() && st.v_b.is_finite()) {
            return Err(fail(format!(
                "non-finite electrical state at t = {:.2} s",
                k as f64 * dt
            )));
        }
        if covered {
            saturated_steps += usize::from(loads.saturated);
            clamped_rotor_steps += usize::from(held.clamped);
            series.push(ReplaySample {
                t_s: held.t,
                i_pred_a: loads.i_b,
                i_meas_a: held.i_meas,
                v_pred_v: v_b,
                v_meas_v: held.v_meas,
                thrust_n: held.thrust_n,
                omega_mean_pred_rad_s: held.omega.iter().sum::<f64>() / 4.0,
            });
            idx += 1;
        } else {
            gap_steps += 1;
        }
        if st.soc <= 0.0 {
            // Module docs: SoC held at 0, OCV at OCV(0), the replay goes on.
            st.soc = 0.0;
            depleted_at.get_or_insert(k as f64 * dt);
        }
    }
    Ok(ReplayRun {
        diagnostics: ReplayDiagnostics {
            window_s: (t_start, points[last].1.t),
            compared_s: series.len() as f64 * dt,
            gap_s: gap_steps as f64 * dt,
            rest_voltage_v: rest_v,
            soc_initial: soc0,
            soc_clamped: clamped,
            soc_from_loaded_voltage: from_loaded,
            clamped_rotor_steps,
            saturated_steps,
            rho_kg_m3: rho,
            model_depleted: depleted_at.is_some(),
            model_depleted_at_s: depleted_at,
        },
        series,
    })
}

/// Computes the rotor inputs of every grid point of `span`. Errors carry the flatness
/// error and the time.
fn span_points(
    span: &Span,
    model: &M100Model,
    airframe: &Airframe,
    mixer: &Mixer,
    rho: f64,
    h: usize,
    out: &mut Vec<(i64, GridPoint)>,
) -> Result<(), SpanError> {
    let dt = span.dt_s;
    let acc = smooth3(&derivative3(&span.vel_world_m_s, dt), h);
    let ang_acc = smooth3(&derivative3(&span.body_rates_rad_s, dt), h);
    for i in 0..span.len() {
        let rot = rotation_from_quaternion(span.quat_wxyz[i]);
        let v = span.vel_world_m_s[i];
        let v_air = match model.wind {
            WindSource::Anemometer => [span.air_vel_en_m_s[i][0], span.air_vel_en_m_s[i][1], v[2]],
            WindSource::None => v,
            WindSource::Steady(w) => [v[0] - w[0], v[1] - w[1], v[2]],
        };
        let env = Environment {
            wind_m_s: v3::sub(v, v_air),
            rho_kg_m3: rho,
        };
        let w = wrench_from_measured(
            airframe,
            &env,
            v,
            acc[i],
            &rot,
            span.body_rates_rad_s[i],
            ang_acc[i],
        )
        .map_err(|e| SpanError(e, span.t_s[i]))?;
        let thrust = w.thrust_n.max(0.0);
        let per = mixer.allocate(thrust, w.torque_nm);
        let clamped = per.iter().any(|&t| t < 0.0) || w.thrust_n < 0.0;
        let body_air = v3::mat_t_vec(&rot, v_air);
        let v_perp = body_air[2];
        let v_par = body_air[0].hypot(body_air[1]);
        let mut omega = [0.0; 4];
        let mut torque = [0.0; 4];
        for r in 0..4 {
            let op = model
                .rotor
                .evaluate(per[r].max(0.0), v_perp, v_par, rho)
                .map_err(|_| SpanError(FlatnessError::NonFinite, span.t_s[i]))?;
            omega[r] = op.omega_rad_s;
            torque[r] = op.torque_nm.max(0.0);
        }
        out.push((
            span.k0 + i as i64,
            GridPoint {
                omega,
                torque,
                thrust_n: thrust,
                clamped,
                i_meas: span.current_a[i],
                v_meas: span.voltage_v[i],
                t: span.t_s[i],
            },
        ));
    }
    Ok(())
}

/// A flatness (or rotor) failure at a time [s].
#[derive(Debug, Clone, Copy)]
struct SpanError(FlatnessError, f64);

/// The metrics of the compared points on a grid of step `dt` [s]; `None` without a
/// positive mean measured current and energy.
pub(crate) fn metrics(s: &[ReplaySample], dt: f64) -> Option<ReplayMetrics> {
    if s.is_empty() {
        return None;
    }
    let n = s.len() as f64;
    let (mut di2, mut dv2) = (0.0, 0.0);
    let (mut qm, mut qp, mut em, mut ep, mut vm) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for x in s {
        di2 += (x.i_pred_a - x.i_meas_a).powi(2);
        dv2 += (x.v_pred_v - x.v_meas_v).powi(2);
        qm += x.i_meas_a;
        qp += x.i_pred_a;
        em += x.i_meas_a * x.v_meas_v;
        ep += x.i_pred_a * x.v_pred_v;
        vm += x.v_meas_v;
    }
    let mean_i = qm / n;
    if !(mean_i > 0.0 && em > 0.0) {
        return None;
    }
    let rmse_i = (di2 / n).sqrt();
    let rmse_v = (dv2 / n).sqrt();
    Some(ReplayMetrics {
        current_rmse_a: rmse_i,
        current_rmse_rel: rmse_i / mean_i,
        voltage_rmse_v: rmse_v,
        voltage_rmse_rel: rmse_v / (vm / n),
        charge_error_rel: (qp - qm) / qm,
        energy_error_rel: (ep - em) / em,
        charge_meas_ah: qm * dt / 3600.0,
        charge_pred_ah: qp * dt / 3600.0,
        energy_meas_wh: em * dt / 3600.0,
        energy_pred_wh: ep * dt / 3600.0,
        mean_current_meas_a: mean_i,
        mean_current_pred_a: qp / n,
    })
}
