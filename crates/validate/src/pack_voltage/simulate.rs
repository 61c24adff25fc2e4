//! The pack stepped over a load ([`predict_voltage`]), from the state the log's first
//! window gives ([`initial_state`]), and the voltage metrics over row ranges.

use super::*;
use crate::m100_replay::soc_from_ocv;
use sortie_energy::{BatteryModel, BatteryState};

/// How the RC branches are taken at the first row (module docs, "The initial state").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Polarization {
    /// In steady state at the first window's current: V_S = −R_S·Ī, V_L = −R_L·Ī (the
    /// pack has carried about that current for longer than its time constants).
    Steady,
    /// At rest: V_S = V_L = 0 (the load has just been applied).
    AtRest,
    /// Charged at Ī since the recording started (t = 0 of the log's time column, t₀ at
    /// the first row): V_x = −R_x·Ī·(1 − e^{−t₀/τ_x}) for each branch, τ_x = R_x·C_x.
    /// The default: the state follows from the pack's own time constants and the time
    /// the recording has run, with no choice left.
    #[default]
    SinceRecordingStart,
}

/// How the initial state is found from the log's first window.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct InitialStateRule {
    /// Length of the first window \[s\] (at least one row).
    pub window_s: f64,
    /// The RC branches' state at the first row.
    pub polarization: Polarization,
}

impl Default for InitialStateRule {
    /// The first 0.5 s, RC branches charged since the recording started.
    fn default() -> Self {
        Self {
            window_s: 0.5,
            polarization: Polarization::SinceRecordingStart,
        }
    }
}

/// The initial state of a log under a pack, and what it came from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct InitialState {
    /// Rows of the first window.
    pub window_rows: usize,
    /// Mean measured voltage over the window, V̄ \[V\].
    pub window_voltage_v: f64,
    /// Mean current the chain draws at V̄ over the window, Ī \[A\].
    pub window_current_a: f64,
    /// SoC₀.
    pub soc: f64,
    /// SoC₀ was clamped to [0, 1] (the OCV curve does not reach the implied voltage).
    pub soc_clamped: bool,
    /// V_S at the first row \[V\].
    pub v_s: f64,
    /// V_L at the first row \[V\].
    pub v_l: f64,
}

/// Errors of a prediction over rows of a log.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct VoltageMetrics {
    /// Rows compared.
    pub rows: usize,
    /// RMSE of the predicted terminal voltage \[V\].
    pub voltage_rmse_v: f64,
    /// Mean measured voltage \[V\].
    pub mean_measured_voltage_v: f64,
    /// `voltage_rmse_v / mean_measured_voltage_v` (–).
    pub voltage_rmse_rel: f64,
    /// Mean (predicted − measured) voltage \[V\].
    pub voltage_bias_v: f64,
    /// Largest |predicted − measured| \[V\].
    pub voltage_max_abs_error_v: f64,
    /// Mean predicted battery current \[A\].
    pub mean_current_a: f64,
    /// Largest predicted battery current \[A\].
    pub max_current_a: f64,
}

/// A predicted voltage series against the measured one.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct VoltagePrediction {
    /// The log's source path.
    pub source: PathBuf,
    /// The state the run started from.
    pub initial: InitialState,
    /// Time of each row \[s\].
    pub t_s: Vec<f64>,
    /// Measured terminal voltage \[V\].
    pub v_meas_v: Vec<f64>,
    /// Predicted terminal voltage V_B,k \[V\].
    pub v_pred_v: Vec<f64>,
    /// Predicted battery current I_B,k \[A\], eq. (15).
    pub i_pred_a: Vec<f64>,
    /// Predicted state of charge SoC_k.
    pub soc: Vec<f64>,
    /// Rows whose ESC duty exceeded `duty_max` (the vehicle could not fly that row).
    pub saturated_rows: usize,
    /// The first row at which the predicted SoC is below 0 (the model's pack is empty
    /// before the log ends; the OCV is held at OCV(0) from there and the comparison goes
    /// on over the whole log, as the measured flight did).
    pub depleted_at_row: Option<usize>,
}

/// The state of `pt`'s pack at the first row of `load` by `rule` (module docs).
pub fn initial_state(
    pt: &Powertrain,
    load: &PackLoad,
    rule: &InitialStateRule,
) -> Result<(InitialState, BatteryState), PackVoltageError> {
    if !(rule.window_s.is_finite() && rule.window_s >= 0.0) {
        return Err(PackVoltageError::Options {
            field: "initial.window_s",
            reason: format!("must be a finite number ≥ 0, got {}", rule.window_s),
        });
    }
    let dt = load.inputs.dt_s();
    let rows = ((rule.window_s / dt).round() as usize).clamp(1, load.len());
    let v_bar = load.v_meas_v[..rows].iter().sum::<f64>() / rows as f64;
    let i_bar = (0..rows)
        .map(|k| {
            pt.loads(
                v_bar,
                load.inputs.omega(k),
                load.inputs.torque(k),
                load.inputs.i_aux(k).unwrap_or(pt.i_aux_a),
            )
            .i_b
        })
        .sum::<f64>()
        / rows as f64;
    let p = &pt.battery.params;
    let (v_s, v_l) = match rule.polarization {
        Polarization::Steady => (-p.rs_ohm * i_bar, -p.rl_ohm * i_bar),
        Polarization::AtRest => (0.0, 0.0),
        Polarization::SinceRecordingStart => {
            let t0 = load.t_s[0].max(0.0);
            let charged = |r: f64, c: f64| -r * i_bar * -(-t0 / (r * c)).exp_m1();
            (charged(p.rs_ohm, p.cs_f), charged(p.rl_ohm, p.cl_f))
        }
    };
    let v_oc_target = v_bar + p.r0_ohm * i_bar - v_s - v_l;
    let (soc, soc_clamped) = soc_from_ocv(pt, v_oc_target);
    let fail = |what: String| PackVoltageError::PackFailed {
        file: load.source.clone(),
        row: 0,
        what,
    };
    if !(v_oc_target.is_finite() && i_bar.is_finite()) {
        return Err(fail(format!(
            "initial state is not finite (V̄ = {v_bar} V, Ī = {i_bar} A)"
        )));
    }
    let v_oc = pt.battery.ocv.eval(soc);
    let state = BatteryState {
        soc,
        v_s,
        v_l,
        v_b: v_oc + v_s + v_l - p.r0_ohm * i_bar,
        v_oc,
        i_prev: i_bar,
    };
    let init = InitialState {
        window_rows: rows,
        window_voltage_v: v_bar,
        window_current_a: i_bar,
        soc,
        soc_clamped,
        v_s,
        v_l,
    };
    Ok((init, state))
}

/// Steps `pt`'s Thévenin pack over every row of `load` ([`Powertrain::step`]) from the
/// state [`initial_state`] gives, and records the predicted terminal voltage and current
/// of each row. A pack that collapses (V_B ≤ 0 or not finite) is an error naming the row;
/// one that empties (SoC < 0) goes on and says where
/// ([`VoltagePrediction::depleted_at_row`]).
pub fn predict_voltage(
    pt: &Powertrain,
    load: &PackLoad,
    rule: &InitialStateRule,
) -> Result<VoltagePrediction, PackVoltageError> {
    let (initial, mut st) = initial_state(pt, load, rule)?;
    let disc = pt.battery.discretize(load.inputs.dt_s());
    let n = load.len();
    let mut v_pred = Vec::with_capacity(n);
    let mut i_pred = Vec::with_capacity(n);
    let mut soc = Vec::with_capacity(n);
    let mut saturated_rows = 0;
    let mut depleted_at_row = None;
    for k in 0..n {
        let fail = |what: String| PackVoltageError::PackFailed {
            file: load.source.clone(),
            row: k,
            what,
        };
        if !(st.v_b.is_finite() && st.v_b > 0.0) {
            return Err(fail(format!(
                "collapsed: V_B = {} V (it cannot deliver the current)",
                st.v_b
            )));
        }
        if st.soc < 0.0 && depleted_at_row.is_none() {
            depleted_at_row = Some(k);
        }
        v_pred.push(st.v_b);
        soc.push(st.soc);
        let aux = load.inputs.i_aux(k).unwrap_or(pt.i_aux_a);
        let l = pt.step(
            BatteryModel::Thevenin,
            &disc,
            &mut st,
            load.inputs.omega(k),
            load.inputs.torque(k),
            aux,
        );
        if !l.i_b.is_finite() {
            return Err(fail(format!("current is not finite: {} A", l.i_b)));
        }
        saturated_rows += usize::from(l.saturated);
        i_pred.push(l.i_b);
    }
    Ok(VoltagePrediction {
        source: load.source.clone(),
        initial,
        t_s: load.t_s.clone(),
        v_meas_v: load.v_meas_v.clone(),
        v_pred_v: v_pred,
        i_pred_a: i_pred,
        soc,
        saturated_rows,
        depleted_at_row,
    })
}

impl VoltagePrediction {
    /// The prediction as a measurement smoothed zero-phase over ±`half_width_rows` rows
    /// would show it: every predicted voltage replaced by its centred moving average
    /// (fewer rows at the ends); the measured voltage, the current and the state are
    /// kept. 0 leaves it as it is. NeuroBEM's `vbat` is such a measurement
    /// ([`super::MeasurementSmoothing`]).
    pub fn in_band(mut self, half_width_rows: usize) -> Self {
        if half_width_rows > 0 {
            self.v_pred_v = crate::m100_replay::centred_mean(&self.v_pred_v, half_width_rows);
        }
        self
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.t_s.len()
    }

    /// Always false: a prediction has rows.
    pub fn is_empty(&self) -> bool {
        self.t_s.is_empty()
    }

    /// The metrics over rows `rows` (module docs).
    pub fn metrics(&self, rows: Range<usize>) -> Result<VoltageMetrics, PackVoltageError> {
        check_rows(&rows, self.len())?;
        let n = rows.len() as f64;
        let (mut sq, mut err, mut meas, mut max_err) = (0.0, 0.0, 0.0, 0.0_f64);
        let (mut cur, mut max_cur) = (0.0, 0.0_f64);
        for j in rows.clone() {
            let e = self.v_pred_v[j] - self.v_meas_v[j];
            sq += e * e;
            err += e;
            meas += self.v_meas_v[j];
            max_err = max_err.max(e.abs());
            cur += self.i_pred_a[j];
            max_cur = max_cur.max(self.i_pred_a[j]);
        }
        let rmse = (sq / n).sqrt();
        let mean_meas = meas / n;
        Ok(VoltageMetrics {
            rows: rows.len(),
            voltage_rmse_v: rmse,
            mean_measured_voltage_v: mean_meas,
            voltage_rmse_rel: rmse / mean_meas,
            voltage_bias_v: err / n,
            voltage_max_abs_error_v: max_err,
            mean_current_a: cur / n,
            max_current_a: max_cur,
        })
    }
}
