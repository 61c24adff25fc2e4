//! The Matrice 100 replay ([`crate::m100_replay::replay_input`]: logged trajectory and
//! attitude → flatness → mixer → rotor → Thévenin pack) fed from the neutral
//! [`FlightLog`] of a PX4 ULog or ArduPilot DataFlash log (issue #18, item 3).
//!
//! # What is taken from the log
//! - ENU position, ENU velocity and attitude (required), body rates (zeros when not
//!   logged, reported), resampled on the replay grid by linear interpolation (normalized
//!   quaternion interpolation), never across a sample gap longer than
//!   [`M100Model::max_gap_s`]. These logs carry no air data: the air-relative velocity
//!   is the ground velocity less the **steady wind the logged attitude implies** at the
//!   vehicle file's drag per unit mass ([`attitude_wind`], [`crate::drag_tilt`]: the wind
//!   at which the logged tilt balances C_dA/m·½ρ|v_a|v_a), for the replay and the
//!   pre-flight route alike; no wind where the flight does not determine one (a hover),
//!   the file has no drag area, or the model says [`WindSource::None`].
//! - One battery instance ([`choose_battery`]): its voltage and, when measured, its
//!   current (PX4 logs `current_a = −1` for "not measured": the comparison is then on the
//!   voltage only, with the predicted current driving the pack model).
//! - The motors-on window: from the first armed state to the next disarmed one (or the
//!   end of the log); without a logged armed state, from the measured current as for the
//!   Matrice 100 CSV.
//!
//! The measured consumed charge is the trapezoidal rule over the battery's own samples
//! inside the window ([`BatterySeries::charge_ah`]); the predicted one is the model's
//! current summed over the compared grid points.

use std::path::Path;

use serde::Serialize;
use sortie_dynamics::flatness::Vec3;
use sortie_logs::flight_log::{
    AttitudeSeries, BatterySeries, FlightLog, PositionSeries, RotorSpeedSeries, VelocitySeries,
};
use sortie_logs::m100::Span;

use crate::drag_tilt::flight_rows_at;
use crate::m100_replay::preflight::RouteRows;
use crate::m100_replay::{
    metrics, replay_input, soc_from_ocv, M100Error, M100Model, ReplayInput, ReplayMetrics,
    ReplayRun, ReplaySample, WindSource,
};

/// Lowest and highest plausible cell voltage at rest \[V\] (Li-ion/LiPo/LiHV): a first rest
/// voltage outside `cells × [CELL_V_MIN, CELL_V_MAX]` is not of the vehicle's pack.
pub const CELL_V_RANGE: (f64, f64) = (3.0, 4.35);

/// Whether `v` \[V\] is a plausible rest voltage of a pack of `cells` series cells.
pub fn cells_fit(v: f64, cells: u32) -> bool {
    let n = f64::from(cells);
    v >= n * CELL_V_RANGE.0 && v <= n * CELL_V_RANGE.1
}

/// Below this starting SoC by the vehicle's OCV a log is flagged: a depleted pack, or a
/// pack of fewer cells than the vehicle's (a full 3S pack at 12.6 V passes the cell-count
/// range of a 4S one, 4 × 3.0–4.35 V, as an almost empty 4S pack).
pub const LOW_START_SOC: f64 = 0.10;

/// Why a replay that starts at `soc_initial` from `rest_voltage_v` is suspect (below
/// [`LOW_START_SOC`]), naming the SoC a pack of one cell fewer would start at; `None`
/// when it is not.
pub fn low_start_reason(
    model: &M100Model,
    rest_voltage_v: f64,
    soc_initial: f64,
) -> Option<String> {
    if soc_initial >= LOW_START_SOC {
        return None;
    }
    let n = model.powertrain.battery.params.cells_series;
    let fewer = if n > 1 {
        let v = rest_voltage_v * f64::from(n) / f64::from(n - 1);
        let (soc, clamped) = soc_from_ocv(&model.powertrain, v);
        let per_cell = rest_voltage_v / f64::from(n - 1);
        if !cells_fit(rest_voltage_v, n - 1) {
            format!(
                "; nor does a pack of {} cells fit ({per_cell:.2} V a cell)",
                n - 1
            )
        } else if clamped {
            format!(
                "; a pack of {} cells would be above its OCV curve's top ({per_cell:.2} V a \
                 cell): full, or charged higher than the vehicle's cells",
                n - 1
            )
        } else {
            format!("; a pack of {} cells would start at SoC {soc:.2}", n - 1)
        }
    } else {
        String::new()
    };
    Some(format!(
        "the pack starts at SoC {soc_initial:.2} by the vehicle's OCV (rest voltage \
         {rest_voltage_v:.2} V over {n} cells): a depleted pack or fewer cells than the \
         vehicle's{fewer}"
    ))
}

/// Whether battery `b` of `log` can be a pack of `cells` series cells: its first voltage
/// fits ([`cells_fit`]) and the cell count the log declares for it
/// ([`FlightLog::declared_cells`]), if any, is `cells`.
pub fn battery_fits(log: &FlightLog, b: &BatterySeries, cells: u32) -> bool {
    b.voltage_v.first().is_some_and(|&v| cells_fit(v, cells))
        && log
            .declared_cells(b.instance)
            .is_none_or(|(_, n)| n == cells)
}

/// The battery to compare with: the first instance (by instance number) that fits the
/// vehicle's `cells` ([`battery_fits`]), preferring one with measured current; if none
/// fits, the first with measured current (or the first), which the caller flags.
pub fn choose_battery(log: &FlightLog, cells: u32) -> Option<&BatterySeries> {
    let fits = |b: &&BatterySeries| battery_fits(log, b, cells);
    let measured = |b: &&BatterySeries| b.current_measured();
    let bs = &log.batteries;
    bs.iter()
        .filter(fits)
        .find(measured)
        .or_else(|| bs.iter().find(fits))
        .or_else(|| bs.iter().find(measured))
        .or_else(|| bs.first())
}

/// The motors-on window \[s\] from the logged armed state: the first armed state to the
/// next disarmed one, else the end of the log; `None` without an armed state.
pub fn armed_window(log: &FlightLog) -> Option<(f64, f64)> {
    let on = log.armed.iter().find(|t| t.state)?;
    let off = log
        .armed
        .iter()
        .find(|t| !t.state && t.t_s > on.t_s)
        .map_or(log.duration_s, |t| t.t_s);
    Some((on.t_s, off))
}

/// The comparison of a [`FlightLog`] replay (see the module docs).
#[derive(Debug, Clone, Serialize)]
pub struct LogReplay {
    /// The battery instance compared with.
    pub battery_instance: u8,
    /// Whether that battery's current is measured (else voltage only).
    pub current_measured: bool,
    /// Whether the log has body rates (else zeros were used).
    pub body_rates_logged: bool,
    /// Where the window came from: `armed` or `current_threshold`.
    pub window_source: &'static str,
    /// RMS of predicted − measured current \[A\] (`None`: current not measured).
    pub current_rmse_a: Option<f64>,
    /// `current_rmse_a` / mean measured current.
    pub current_rmse_rel: Option<f64>,
    /// RMS of predicted − measured terminal voltage \[V\].
    pub voltage_rmse_v: f64,
    /// `voltage_rmse_v` / mean measured voltage.
    pub voltage_rmse_rel: f64,
    /// Measured consumed charge over the window (trapezoid over the battery's samples) \[Ah\].
    pub charge_meas_ah: Option<f64>,
    /// Measured consumed charge over the whole log (as `sortie inspect` reports) \[Ah\].
    pub charge_meas_whole_log_ah: Option<f64>,
    /// The charge the autopilot itself counted over the window (PX4 `discharged_mah`,
    /// ArduPilot `CurrTot`: [`BatterySeries::autopilot_charge_ah`]) \[Ah\], where logged:
    /// the cross-check of `charge_meas_ah` on a sparsely logged current.
    pub charge_autopilot_ah: Option<f64>,
    /// Predicted consumed charge over the compared grid points \[Ah\].
    pub charge_pred_ah: f64,
    /// (predicted − measured) / measured consumed charge over the window.
    pub charge_error_rel: Option<f64>,
    /// Mean measured current over the compared points \[A\].
    pub mean_current_meas_a: Option<f64>,
    /// Mean predicted current over the compared points \[A\].
    pub mean_current_pred_a: f64,
    /// The grid metrics when the current is measured.
    pub metrics: Option<ReplayMetrics>,
    /// Predicted against logged rotor speeds (ESC telemetry), where the log has them.
    pub rotor_speeds: Option<RotorSpeedComparison>,
    /// The steady wind (East, North) \[m/s\] the replay flew in ([`attitude_wind`]);
    /// `None`: none (air-relative velocity = ground velocity).
    pub replay_wind_en_mps: Option<[f64; 2]>,
    /// The replay itself (window, SoC₀, diagnostics, series).
    #[serde(skip)]
    pub run: ReplayRun,
}

/// The mean rotor speed of the model against the log's ESC telemetry: at each compared
/// grid point where every logged ESC has a sample on both sides (no gap longer than the
/// model's `max_gap_s`), the mean of the four predicted speeds against the mean of the
/// logged ones — the mean, so that the ESC numbering need not match the vehicle file's
/// rotor order.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RotorSpeedComparison {
    /// ESC instances logged.
    pub escs: usize,
    /// Grid points compared.
    pub points: usize,
    /// Mean logged rotor speed over those points [rad/s].
    pub mean_meas_rad_s: f64,
    /// Mean predicted rotor speed over those points [rad/s].
    pub mean_pred_rad_s: f64,
    /// RMS of predicted − logged mean rotor speed [rad/s].
    pub rmse_rad_s: f64,
    /// `rmse_rad_s` / `mean_meas_rad_s`.
    pub rmse_rel: f64,
    /// The compared points: (time \[s\], predicted mean, logged mean [rad/s]).
    #[serde(skip)]
    pub series: Vec<(f64, f64, f64)>,
}

/// [`RotorSpeedComparison`] of the replay `series` against `escs`; `None` without ESC
/// telemetry or without a grid point all ESCs cover.
fn compare_rotor_speeds(
    series: &[ReplaySample],
    escs: &[RotorSpeedSeries],
    max_gap: f64,
) -> Option<RotorSpeedComparison> {
    let escs: Vec<&RotorSpeedSeries> = escs.iter().filter(|e| !e.t_s.is_empty()).collect();
    if escs.is_empty() {
        return None;
    }
    let grid = Grid { dt: 0.0, max_gap };
    let (mut n, mut sm, mut sp, mut d2) = (0usize, 0.0, 0.0, 0.0);
    let mut points = Vec::new();
    for x in series {
        let meas: Option<f64> = escs
            .iter()
            .map(|e| {
                let (a, b, w) = grid.bracket(&e.t_s, x.t_s)?;
                Some(lerp(e.omega_rad_s[a], e.omega_rad_s[b], w))
            })
            .sum::<Option<f64>>()
            .map(|s| s / escs.len() as f64);
        if let Some(m) = meas.filter(|m| m.is_finite()) {
            n += 1;
            sm += m;
            sp += x.omega_mean_pred_rad_s;
            d2 += (x.omega_mean_pred_rad_s - m).powi(2);
            points.push((x.t_s, x.omega_mean_pred_rad_s, m));
        }
    }
    if n == 0 || sm <= 0.0 {
        return None;
    }
    let nf = n as f64;
    let rmse = (d2 / nf).sqrt();
    Some(RotorSpeedComparison {
        escs: escs.len(),
        points: n,
        mean_meas_rad_s: sm / nf,
        mean_pred_rad_s: sp / nf,
        rmse_rad_s: rmse,
        rmse_rel: rmse / (sm / nf),
        series: points,
    })
}

/// An error about the log `source`.
fn log_error(source: &Path, message: String) -> M100Error {
    M100Error::Log {
        file: source.to_path_buf(),
        message,
    }
}

/// The log's position, velocity and attitude; without one of them an error naming
/// `source`, what is missing and `consequence` ("no route").
fn kinematics<'a>(
    log: &'a FlightLog,
    source: &Path,
    consequence: &str,
) -> Result<(&'a PositionSeries, &'a VelocitySeries, &'a AttitudeSeries), M100Error> {
    let missing = |what: &str| log_error(source, format!("no {what} in the log: {consequence}"));
    Ok((
        log.position
            .as_ref()
            .ok_or_else(|| missing("local position"))?,
        log.velocity.as_ref().ok_or_else(|| missing("velocity"))?,
        log.attitude.as_ref().ok_or_else(|| missing("attitude"))?,
    ))
}

/// Replays `log` (read from `source`) through `model` against `battery` (one of
/// `log.batteries`). Refuses, naming `source`, a log without position, velocity or
/// attitude, or with nothing replayable inside the motors-on window.
pub fn replay_flight_log(
    log: &FlightLog,
    source: &Path,
    battery: &BatterySeries,
    model: &M100Model,
) -> Result<LogReplay, M100Error> {
    let fail = |message: String| log_error(source, message);
    let (pos, vel, att) = kinematics(log, source, "cannot replay the flight")?;
    let measured = battery.current_measured();
    let armed = armed_window(log);
    if armed.is_none() && !measured {
        return Err(fail(format!(
            "battery {}: no measured current and no armed state: no motors-on window",
            battery.instance
        )));
    }
    let mut spans = grid_spans(log, battery, model, pos, vel, att);
    let alt_m = log.origin().map_or(0.0, |o| o.alt_m);
    let wind = attitude_wind(&mut spans, alt_m, model);
    let input = ReplayInput {
        source: source.to_path_buf(),
        spans,
        alt_m,
        battery_rows: (0..battery.t_s.len())
            .map(|k| {
                let i = battery.current_a[k].unwrap_or(0.0);
                (battery.t_s[k], battery.voltage_v[k], i)
            })
            .collect(),
        window_s: armed,
    };
    let run = replay_input(&input, model)?;
    compare(run, log, battery, armed.is_some(), model, wind)
        .ok_or_else(|| fail("no measured current or voltage inside the motors-on window".into()))
}

/// The steady wind (East, North) \[m/s\] of a log without air data: with
/// [`WindSource::Anemometer`] (the default) the one its attitude implies at `model`'s drag
/// per unit mass, C_dA / (mass + payload) ([`crate::drag_tilt::FlightRows::steady_wind`]
/// on the airborne rows of `spans`, the ISA density at `alt_m`); with
/// [`WindSource::Steady`] the one given. Written into every row's air velocity (ground
/// velocity less the wind; the spans come with the ground velocity there). `None`, the
/// spans unchanged, with [`WindSource::None`], a zero drag area, or a flight that does
/// not determine a wind.
pub fn attitude_wind(spans: &mut [Span], alt_m: f64, model: &M100Model) -> Option<[f64; 2]> {
    let w = match model.wind {
        WindSource::None => return None,
        WindSource::Steady(w) => w,
        WindSource::Anemometer => {
            let k = model.cd_area_m2 / (model.mass_kg + model.payload_kg);
            let w = flight_rows_at(spans, alt_m, false)?.steady_wind(k)?;
            w.determined().then_some(w.en_mps)?
        }
    };
    for s in spans.iter_mut() {
        for (a, v) in s.air_vel_en_m_s.iter_mut().zip(&s.vel_world_m_s) {
            *a = [v[0] - w[0], v[1] - w[1]];
        }
    }
    Some(w)
}

/// `log`'s position, velocity and attitude (and `battery`'s samples) on the replay grid
/// of `model`, as contiguous spans, with the log's origin altitude \[m\]: what
/// [`crate::drag_tilt`] reads. Refuses, naming `source`, a log without position,
/// velocity or attitude.
pub fn kinematic_spans(
    log: &FlightLog,
    source: &Path,
    battery: &BatterySeries,
    model: &M100Model,
) -> Result<(Vec<Span>, f64), M100Error> {
    let (pos, vel, att) = kinematics(log, source, "no attitude in flight to read")?;
    Ok((
        grid_spans(log, battery, model, pos, vel, att),
        log.origin().map_or(0.0, |o| o.alt_m),
    ))
}

/// The log's series on the replay grid (module docs), as contiguous spans.
fn grid_spans(
    log: &FlightLog,
    battery: &BatterySeries,
    model: &M100Model,
    pos: &PositionSeries,
    vel: &VelocitySeries,
    att: &AttitudeSeries,
) -> Vec<Span> {
    let grid = Grid {
        dt: model.dt_s,
        max_gap: model.max_gap_s,
    };
    let measured = battery.current_measured();
    let rates = log.body_rates.as_ref();
    let at = |t: f64| -> Option<Sample> {
        let b = grid.bracket(&battery.t_s, t)?;
        let current = if measured {
            let (i0, i1) = (battery.current_a[b.0]?, battery.current_a[b.1]?);
            lerp(i0, i1, b.2)
        } else {
            0.0
        };
        Some(Sample {
            pos: grid.vec3(&pos.t_s, &pos.enu_m, t)?,
            vel: grid.vec3(&vel.t_s, &vel.enu_m_s, t)?,
            quat: grid.quat(&att.t_s, &att.quat_wxyz, t)?,
            rates: match rates {
                Some(r) => grid.vec3(&r.t_s, &r.flu_rad_s, t)?,
                None => [0.0; 3],
            },
            voltage: lerp(battery.voltage_v[b.0], battery.voltage_v[b.1], b.2),
            current,
        })
    };
    grid.spans(log.duration_s, at)
}

/// A [`FlightLog`] on one time base, for the pre-flight route
/// ([`crate::m100_replay::preflight::extract_route_rows`]): the replay grid's points
/// (module docs), gaps left out, with the steady wind the attitude implies
/// ([`attitude_wind`]) as the route's wind.
#[derive(Debug, Clone)]
pub struct FlightRows {
    source: std::path::PathBuf,
    t_s: Vec<f64>,
    pos_enu_m: Vec<Vec3>,
    vel_world_m_s: Vec<Vec3>,
    air_vel_en_m_s: Vec<[f64; 2]>,
    current_a: Vec<f64>,
    voltage_v: Vec<f64>,
    origin_alt_m: f64,
    wind_en_mps: Option<[f64; 2]>,
}

impl FlightRows {
    /// The rows as the route extraction reads them.
    pub fn rows(&self) -> RouteRows<'_> {
        RouteRows {
            source: &self.source,
            t_s: &self.t_s,
            pos_enu_m: &self.pos_enu_m,
            vel_world_m_s: &self.vel_world_m_s,
            current_a: &self.current_a,
            voltage_v: &self.voltage_v,
            air_vel_en_m_s: self.wind_en_mps.map(|_| &self.air_vel_en_m_s[..]),
            origin_alt_m: self.origin_alt_m,
        }
    }

    /// The steady wind (East, North) \[m/s\] read off the attitude ([`attitude_wind`]);
    /// `None`: the route flies in calm air.
    pub fn wind_en_mps(&self) -> Option<[f64; 2]> {
        self.wind_en_mps
    }
}

/// `log` (read from `source`) with `battery` on the replay grid of `model`, for the
/// pre-flight route. Refuses, naming `source`, a log without position, velocity or
/// attitude, a battery without measured current (there is no measured charge to
/// predict), or a log with no grid point.
pub fn route_rows(
    log: &FlightLog,
    source: &Path,
    battery: &BatterySeries,
    model: &M100Model,
) -> Result<FlightRows, M100Error> {
    let fail = |message: String| log_error(source, message);
    let (pos, vel, att) = kinematics(log, source, "no route")?;
    if !battery.current_measured() {
        return Err(fail(format!(
            "battery {}: current not measured: no measured charge to predict",
            battery.instance
        )));
    }
    let mut spans = grid_spans(log, battery, model, pos, vel, att);
    let origin_alt_m = log.origin().map_or(0.0, |o| o.alt_m);
    let mut r = FlightRows {
        source: source.to_path_buf(),
        t_s: Vec::new(),
        pos_enu_m: Vec::new(),
        vel_world_m_s: Vec::new(),
        air_vel_en_m_s: Vec::new(),
        current_a: Vec::new(),
        voltage_v: Vec::new(),
        origin_alt_m,
        wind_en_mps: attitude_wind(&mut spans, origin_alt_m, model),
    };
    for s in spans {
        r.t_s.extend(s.t_s);
        r.pos_enu_m.extend(s.pos_enu_m);
        r.vel_world_m_s.extend(s.vel_world_m_s);
        r.air_vel_en_m_s.extend(s.air_vel_en_m_s);
        r.current_a.extend(s.current_a);
        r.voltage_v.extend(s.voltage_v);
    }
    if r.t_s.is_empty() {
        return Err(fail(
            "no time where position, velocity, attitude and battery are all logged".into(),
        ));
    }
    Ok(r)
}

/// The replay `run` of `log` against its `battery` (`armed`: the window came from the
/// logged armed state; `wind`: the steady wind it flew in); `None` without a compared point.
fn compare(
    run: ReplayRun,
    log: &FlightLog,
    battery: &BatterySeries,
    armed: bool,
    model: &M100Model,
    wind: Option<[f64; 2]>,
) -> Option<LogReplay> {
    let measured = battery.current_measured();
    let s = &run.series;
    if s.is_empty() {
        return None;
    }
    let n = s.len() as f64;
    let dv2: f64 = s.iter().map(|x| (x.v_pred_v - x.v_meas_v).powi(2)).sum();
    let v_mean = s.iter().map(|x| x.v_meas_v).sum::<f64>() / n;
    let i_pred_sum: f64 = s.iter().map(|x| x.i_pred_a).sum();
    let m = if measured {
        Some(metrics(s, model.dt_s)?)
    } else {
        None
    };
    let (w0, w1) = run.diagnostics.window_s;
    let inside: Vec<usize> = (0..battery.t_s.len())
        .filter(|&k| battery.t_s[k] >= w0 && battery.t_s[k] <= w1)
        .collect();
    let window = BatterySeries {
        instance: battery.instance,
        t_s: inside.iter().map(|&k| battery.t_s[k]).collect(),
        voltage_v: inside.iter().map(|&k| battery.voltage_v[k]).collect(),
        current_a: inside.iter().map(|&k| battery.current_a[k]).collect(),
        consumed_mah: inside
            .iter()
            .filter_map(|&k| battery.consumed_mah.get(k).copied())
            .collect(),
    };
    let charge_pred_ah = i_pred_sum * model.dt_s / 3600.0;
    let charge_meas_ah = window.charge_ah();
    Some(LogReplay {
        battery_instance: battery.instance,
        current_measured: measured,
        body_rates_logged: log.body_rates.is_some(),
        window_source: if armed { "armed" } else { "current_threshold" },
        current_rmse_a: m.map(|m| m.current_rmse_a),
        current_rmse_rel: m.map(|m| m.current_rmse_rel),
        voltage_rmse_v: (dv2 / n).sqrt(),
        voltage_rmse_rel: (dv2 / n).sqrt() / v_mean,
        charge_meas_ah,
        charge_meas_whole_log_ah: battery.charge_ah(),
        charge_autopilot_ah: window.autopilot_charge_ah(),
        charge_pred_ah,
        charge_error_rel: charge_meas_ah
            .filter(|q| *q > 0.0)
            .map(|q| (charge_pred_ah - q) / q),
        mean_current_meas_a: m.map(|m| m.mean_current_meas_a),
        mean_current_pred_a: i_pred_sum / n,
        metrics: m,
        rotor_speeds: compare_rotor_speeds(s, &log.rotor_speeds, model.max_gap_s),
        replay_wind_en_mps: wind,
        run,
    })
}

fn lerp(a: f64, b: f64, w: f64) -> f64 {
    a + (b - a) * w
}

/// One grid point read from the log.
struct Sample {
    pos: Vec3,
    vel: Vec3,
    quat: [f64; 4],
    rates: Vec3,
    voltage: f64,
    current: f64,
}

/// The replay grid: step and the longest interval interpolated across [s].
struct Grid {
    dt: f64,
    max_gap: f64,
}

impl Grid {
    /// The samples (i0, i1, weight) around `x` in the increasing times `t`; `None` outside
    /// them or across a gap longer than `max_gap` (or a non-increasing pair).
    fn bracket(&self, t: &[f64], x: f64) -> Option<(usize, usize, f64)> {
        let j = t.partition_point(|&s| s <= x);
        let i0 = j.checked_sub(1)?;
        if t[i0] == x {
            return Some((i0, i0, 0.0));
        }
        let gap = t.get(j)? - t[i0];
        (gap > 0.0 && gap <= self.max_gap).then(|| (i0, j, (x - t[i0]) / gap))
    }

    fn vec3(&self, t: &[f64], v: &[Vec3], x: f64) -> Option<Vec3> {
        let (a, b, w) = self.bracket(t, x)?;
        Some(std::array::from_fn(|c| lerp(v[a][c], v[b][c], w)))
    }

    /// Normalized linear interpolation of unit quaternions (the shorter way round).
    fn quat(&self, t: &[f64], q: &[[f64; 4]], x: f64) -> Option<[f64; 4]> {
        let (a, b, w) = self.bracket(t, x)?;
        let (qa, mut qb) = (q[a], q[b]);
        if qa.iter().zip(&qb).map(|(a, b)| a * b).sum::<f64>() < 0.0 {
            qb = qb.map(|c| -c);
        }
        let r: [f64; 4] = std::array::from_fn(|c| lerp(qa[c], qb[c], w));
        let n = r.iter().map(|c| c * c).sum::<f64>().sqrt();
        (n.is_finite() && n > 0.0).then(|| r.map(|c| c / n))
    }

    /// The grid points k·dt in [0, duration] where `at` gives a sample, as contiguous spans.
    fn spans(&self, duration_s: f64, at: impl Fn(f64) -> Option<Sample>) -> Vec<Span> {
        let mut spans: Vec<Span> = Vec::new();
        let k_end = (duration_s / self.dt).floor().max(0.0) as i64;
        let mut open = false;
        for k in 0..=k_end {
            let t = k as f64 * self.dt;
            let Some(p) = at(t) else {
                open = false;
                continue;
            };
            if !open {
                spans.push(Span {
                    dt_s: self.dt,
                    k0: k,
                    t_s: Vec::new(),
                    pos_enu_m: Vec::new(),
                    vel_world_m_s: Vec::new(),
                    quat_wxyz: Vec::new(),
                    body_rates_rad_s: Vec::new(),
                    air_vel_en_m_s: Vec::new(),
                    voltage_v: Vec::new(),
                    current_a: Vec::new(),
                });
                open = true;
            }
            let s = spans.last_mut().expect("a span was just opened");
            s.t_s.push(t);
            s.pos_enu_m.push(p.pos);
            s.vel_world_m_s.push(p.vel);
            s.quat_wxyz.push(p.quat);
            s.body_rates_rad_s.push(p.rates);
            s.air_vel_en_m_s.push([p.vel[0], p.vel[1]]);
            s.voltage_v.push(p.voltage);
            s.current_a.push(p.current);
        }
        spans
    }
}
