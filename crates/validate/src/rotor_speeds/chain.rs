//! The chain per log row (module docs of [`super`]) and its metrics over row ranges.

use super::*;

/// Summary errors of one validation run (no time series), serializable for
/// `summary.json`. See the module docs for the exact definitions.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ValidationMetrics {
    /// Rows evaluated.
    pub rows: usize,
    /// RMSE of the predicted rotor speeds over all four rotors and rows (rad/s).
    pub rotor_speed_rmse_rad_s: f64,
    /// The same per rotor 1..4 (rad/s).
    pub rotor_speed_rmse_per_rotor_rad_s: [f64; 4],
    /// Mean (predicted − measured) rotor speed over all samples (rad/s).
    pub rotor_speed_bias_rad_s: f64,
    /// Mean measured rotor speed over all samples (rad/s).
    pub mean_measured_rad_s: f64,
    /// `rotor_speed_rmse_rad_s / mean_measured_rad_s` (–).
    pub rotor_speed_rmse_rel: f64,
    /// RMSE of the collective thrust at the measured speeds against the required thrust (N).
    pub thrust_rmse_n: f64,
    /// Mean required collective thrust (N) (= mean m·acc_z with no drag model).
    pub mean_thrust_required_n: f64,
    /// `thrust_rmse_n / mean_thrust_required_n` (–).
    pub thrust_rmse_rel: f64,
    /// Rotor samples whose allocated thrust was negative and clamped to 0.
    pub clamped_samples: usize,
    /// With a learned speed residual: rows with an input outside its training rows'
    /// range ([`SpeedResidual::outside_training_range`]), where it extrapolates (0
    /// without one).
    #[serde(default)]
    pub residual_rows_outside_training_range: usize,
}

/// Result of [`validate_log`]: the metrics and the time series behind them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RotorValidation {
    /// The log's source path.
    pub source: PathBuf,
    /// The metrics.
    pub metrics: ValidationMetrics,
    /// Time of each evaluated row (s).
    pub t_s: Vec<f64>,
    /// Measured rotor speeds (rad/s), rotors 1..4.
    pub measured_rad_s: Vec<[f64; 4]>,
    /// Predicted rotor speeds (rad/s), rotors 1..4.
    pub predicted_rad_s: Vec<[f64; 4]>,
    /// Required collective thrust T_req (N).
    pub thrust_required_n: Vec<f64>,
    /// Collective thrust of the rotor model at the measured speeds (N).
    pub thrust_at_measured_n: Vec<f64>,
}

/// The required wrench of one log row and the rotors' body-frame air velocity inputs.
#[derive(Debug, Clone, Copy)]
pub(crate) struct RowInput {
    pub(crate) thrust_n: f64,
    pub(crate) torque_nm: Vec3,
    pub(crate) vel_body_m_s: Vec3,
    pub(crate) rates_rad_s: Vec3,
    /// The world up axis in the body frame (row 2 of R).
    pub(crate) up_body: Vec3,
}

pub(super) fn row_rotation(log: &NeuroBemLog, i: usize) -> Mat3 {
    rotation_from_quaternion(log.quat_wxyz(i))
}

pub(crate) fn row_input(
    log: &NeuroBemLog,
    model: &ValidationModel,
    i: usize,
) -> Result<RowInput, ValidationError> {
    let r = row_rotation(log, i);
    let vel_body = log.vel_body[i];
    let vel = v3::mat_vec(&r, vel_body);
    let mut acc = v3::mat_vec(&r, log.acc_body[i]);
    acc[2] -= GRAVITY_M_S2;
    let w = wrench_from_measured(
        &model.airframe,
        &model.env,
        vel,
        acc,
        &r,
        log.ang_vel[i],
        log.ang_acc[i],
    )
    .map_err(|source| ValidationError::Flatness { row: i, source })?;
    // Air velocity in the body frame (wind is world-frame).
    let air_body = v3::mat_t_vec(&r, v3::sub(vel, model.env.wind_m_s));
    Ok(RowInput {
        thrust_n: w.thrust_n,
        torque_nm: v3::sub(
            w.torque_nm,
            model.aero_moment.moment_at_nm(w.thrust_n, air_body),
        ),
        vel_body_m_s: air_body,
        rates_rad_s: log.ang_vel[i],
        up_body: r[2],
    })
}

/// The state of one log row as the chain sees it, before the mixer: the required
/// collective thrust and rigid-body torque (with `model`'s airframe, drag and aero
/// moment subtracted), the body-frame air velocity and the body rates. For exploring
/// regressors of the moment and thrust models (`examples/neurobem_regressors.rs`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RowState {
    /// Required collective thrust T (N).
    pub thrust_n: f64,
    /// Torque the rotors must produce (N·m), body frame.
    pub torque_nm: Vec3,
    /// Body-frame air velocity (m/s).
    pub vel_body_m_s: Vec3,
    /// Body rates (rad/s).
    pub rates_rad_s: Vec3,
    /// (V_⊥, V_∥) of each rotor's hub (m/s): `v + ω × r_i` along and across z_b.
    pub rotor_air_m_s: [[f64; 2]; 4],
}

/// [`RowState`] of row `i` of `log` under `model`.
pub fn row_state(
    log: &NeuroBemLog,
    model: &ValidationModel,
    i: usize,
) -> Result<RowState, ValidationError> {
    if i >= log.len() {
        return Err(ValidationError::EmptyRange {
            start: i,
            end: i + 1,
            len: log.len(),
        });
    }
    let input = row_input(log, model, i)?;
    Ok(RowState {
        thrust_n: input.thrust_n,
        torque_nm: input.torque_nm,
        vel_body_m_s: input.vel_body_m_s,
        rates_rad_s: input.rates_rad_s,
        rotor_air_m_s: rotor_airspeeds(model, &input),
    })
}

pub(super) fn check_range(log: &NeuroBemLog, rows: &Range<usize>) -> Result<(), ValidationError> {
    if rows.start >= rows.end || rows.end > log.len() {
        return Err(ValidationError::EmptyRange {
            start: rows.start,
            end: rows.end,
            len: log.len(),
        });
    }
    Ok(())
}

/// Running sums of the metrics.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Sums {
    pub(super) rows: usize,
    pub(super) sq: [f64; 4],
    pub(super) err: f64,
    pub(super) meas: f64,
    pub(super) thrust_sq: f64,
    pub(super) thrust_req: f64,
    pub(super) clamped: usize,
    pub(super) outside: usize,
}

impl Sums {
    pub(super) fn add(&mut self, o: &Sums) {
        self.rows += o.rows;
        for k in 0..4 {
            self.sq[k] += o.sq[k];
        }
        self.err += o.err;
        self.meas += o.meas;
        self.thrust_sq += o.thrust_sq;
        self.thrust_req += o.thrust_req;
        self.clamped += o.clamped;
        self.outside += o.outside;
    }

    pub(super) fn metrics(&self) -> Result<ValidationMetrics, ValidationError> {
        let n = self.rows as f64;
        let samples = 4.0 * n;
        let per_rotor = self.sq.map(|s| (s / n).sqrt());
        let rmse = (self.sq.iter().sum::<f64>() / samples).sqrt();
        let mean_meas = self.meas / samples;
        let thrust_rmse = (self.thrust_sq / n).sqrt();
        let mean_thrust = self.thrust_req / n;
        let m = ValidationMetrics {
            rows: self.rows,
            rotor_speed_rmse_rad_s: rmse,
            rotor_speed_rmse_per_rotor_rad_s: per_rotor,
            rotor_speed_bias_rad_s: self.err / samples,
            mean_measured_rad_s: mean_meas,
            rotor_speed_rmse_rel: rmse / mean_meas,
            thrust_rmse_n: thrust_rmse,
            mean_thrust_required_n: mean_thrust,
            thrust_rmse_rel: thrust_rmse / mean_thrust,
            clamped_samples: self.clamped,
            residual_rows_outside_training_range: self.outside,
        };
        for (name, v) in [
            ("rotor_speed_rmse_rel", m.rotor_speed_rmse_rel),
            ("rotor_speed_bias_rad_s", m.rotor_speed_bias_rad_s),
            ("thrust_rmse_rel", m.thrust_rmse_rel),
        ] {
            if !v.is_finite() {
                return Err(ValidationError::Degenerate(name));
            }
        }
        if !(mean_meas > 0.0 && mean_thrust > 0.0) {
            return Err(ValidationError::Degenerate("mean_measured_rad_s"));
        }
        Ok(m)
    }
}

/// (V_⊥, V_∥) of each rotor: the body-frame air velocity at the hub, `v + ω × r_i`.
pub(crate) fn rotor_airspeeds(model: &ValidationModel, input: &RowInput) -> [[f64; 2]; 4] {
    let rotors = model.mixer.rotors();
    std::array::from_fn(|k| {
        let p = rotors[k].position_m;
        let v = v3::add(
            input.vel_body_m_s,
            v3::cross(input.rates_rad_s, [p[0], p[1], 0.0]),
        );
        [v[2], v[0].hypot(v[1])]
    })
}

/// The mixer's rotor thrusts (N) for one row, a negative one clamped to 0; returns
/// (thrusts, clamped count).
pub(crate) fn rotor_thrusts(model: &ValidationModel, input: &RowInput) -> ([f64; 4], usize) {
    let thrusts = model.mixer.allocate(input.thrust_n, input.torque_nm);
    let clamped = thrusts.iter().filter(|t| **t < 0.0).count();
    (thrusts.map(|t| if t < 0.0 { 0.0 } else { t }), clamped)
}

/// Predicted rotor speeds for one row; returns (speeds, clamped count).
pub(super) fn predict_row(
    model: &ValidationModel,
    input: &RowInput,
    air: &[[f64; 2]; 4],
    row: usize,
) -> Result<([f64; 4], usize), ValidationError> {
    let (thrusts, clamped) = rotor_thrusts(model, input);
    let mut omega = [0.0; 4];
    for k in 0..4 {
        omega[k] = model
            .rotor_omega_rad_s(thrusts[k], air[k][0], air[k][1])
            .map_err(|source| ValidationError::Rotor { row, source })?;
    }
    Ok((omega, clamped))
}

/// The features of row `i` for a [`SpeedResidual`] ([`speed_residual::INPUTS`]), from the row's
/// chain input, hub air velocities and the physical chain's predicted speeds.
pub(super) fn residual_features(
    log: &NeuroBemLog,
    i: usize,
    input: &RowInput,
    air: &[[f64; 2]; 4],
    pred: &[f64; 4],
) -> [f64; speed_residual::N_INPUTS] {
    let v = input.vel_body_m_s;
    let pm = speed_residual::modes_of(pred);
    let mut x = [0.0; speed_residual::N_INPUTS];
    let parts: [&[f64]; 13] = [
        &v,
        &[input.thrust_n],
        &input.torque_nm,
        &input.rates_rad_s,
        &log.ang_acc[i],
        &log.acc_body[i],
        &input.up_body,
        &[log.pos[i][2]],
        &air.map(|a| a[0]),
        &air.map(|a| a[1]),
        pred,
        &[
            (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt(),
            v[0] * v[1],
        ],
        &pm,
    ];
    let mut k = 0;
    for p in parts {
        x[k..k + p.len()].copy_from_slice(p);
        k += p.len();
    }
    debug_assert_eq!(k, speed_residual::N_INPUTS);
    x
}

/// The [`SpeedResidual`] features of row `i` of `log` under `model`, with `pred` the
/// physical chain's predicted speeds of that row ([`validate_log`]): what `sortie
/// validate` feeds the residual, and what `examples/neurobem_export.rs` writes for
/// fitting it.
pub fn residual_inputs(
    log: &NeuroBemLog,
    model: &ValidationModel,
    i: usize,
    pred: &[f64; 4],
) -> Result<[f64; speed_residual::N_INPUTS], ValidationError> {
    if i >= log.len() {
        return Err(ValidationError::EmptyRange {
            start: i,
            end: i + 1,
            len: log.len(),
        });
    }
    let input = row_input(log, model, i)?;
    let air = rotor_airspeeds(model, &input);
    Ok(residual_features(log, i, &input, &air, pred))
}

pub(super) fn run(
    log: &NeuroBemLog,
    model: &ValidationModel,
    residual: Option<&SpeedResidual>,
    rows: Range<usize>,
    mut series: Option<&mut RotorValidation>,
) -> Result<Sums, ValidationError> {
    check_range(log, &rows)?;
    let mut s = Sums::default();
    for i in rows {
        let input = row_input(log, model, i)?;
        let air = rotor_airspeeds(model, &input);
        let (mut pred, clamped) = predict_row(model, &input, &air, i)?;
        if let Some(r) = residual {
            let x = residual_features(log, i, &input, &air, &pred);
            s.outside += usize::from(r.outside_training_range(&x).is_some());
            let c = r.correction_rad_s(&x);
            for k in 0..4 {
                pred[k] += c[k];
            }
        }
        let meas = log.mot_rad_s[i];
        let mut thrust_meas = 0.0;
        for k in 0..4 {
            let e = pred[k] - meas[k];
            s.sq[k] += e * e;
            s.err += e;
            s.meas += meas[k];
            thrust_meas += model.rotor_thrust_n(meas[k], air[k][0], air[k][1]);
        }
        let et = thrust_meas - input.thrust_n;
        s.thrust_sq += et * et;
        s.thrust_req += input.thrust_n;
        s.clamped += clamped;
        s.rows += 1;
        if let Some(out) = series.as_deref_mut() {
            out.t_s.push(log.t[i]);
            out.measured_rad_s.push(meas);
            out.predicted_rad_s.push(pred);
            out.thrust_required_n.push(input.thrust_n);
            out.thrust_at_measured_n.push(thrust_meas);
        }
    }
    Ok(s)
}

/// Runs the chain (module docs) on rows `rows` of `log` and compares with the measured
/// rotor speeds; returns the metrics and the time series.
pub fn validate_log_rows(
    log: &NeuroBemLog,
    model: &ValidationModel,
    rows: Range<usize>,
) -> Result<RotorValidation, ValidationError> {
    validate_log_rows_with(log, model, None, rows)
}

/// [`validate_log_rows`] with a learned rotor-speed residual added to the chain's
/// predicted speeds ([`SpeedResidual`]; `None`: the physical chain alone).
pub fn validate_log_rows_with(
    log: &NeuroBemLog,
    model: &ValidationModel,
    residual: Option<&SpeedResidual>,
    rows: Range<usize>,
) -> Result<RotorValidation, ValidationError> {
    let mut out = RotorValidation::empty(log, rows.len());
    let sums = run(log, model, residual, rows, Some(&mut out))?;
    out.metrics = sums.metrics()?;
    Ok(out)
}

/// [`validate_log_rows_with`] over the whole log, with the metrics of its rows `0..cut`
/// and `cut..len` from the same pass (0 < `cut` < len; `sortie validate` reports the
/// halves the shipped NeuroBEM fits were trained and held out on).
pub fn validate_log_split_with(
    log: &NeuroBemLog,
    model: &ValidationModel,
    residual: Option<&SpeedResidual>,
    cut: usize,
) -> Result<(RotorValidation, ValidationMetrics, ValidationMetrics), ValidationError> {
    let mut out = RotorValidation::empty(log, log.len());
    let first = run(log, model, residual, 0..cut, Some(&mut out))?;
    let second = run(log, model, residual, cut..log.len(), Some(&mut out))?;
    let mut all = first;
    all.add(&second);
    out.metrics = all.metrics()?;
    Ok((out, first.metrics()?, second.metrics()?))
}

impl RotorValidation {
    /// No rows yet, room for `n`.
    pub(super) fn empty(log: &NeuroBemLog, n: usize) -> Self {
        Self {
            source: log.source.clone(),
            metrics: ValidationMetrics::default(),
            t_s: Vec::with_capacity(n),
            measured_rad_s: Vec::with_capacity(n),
            predicted_rad_s: Vec::with_capacity(n),
            thrust_required_n: Vec::with_capacity(n),
            thrust_at_measured_n: Vec::with_capacity(n),
        }
    }
}

/// [`validate_log_rows`] over the whole log.
pub fn validate_log(
    log: &NeuroBemLog,
    model: &ValidationModel,
) -> Result<RotorValidation, ValidationError> {
    validate_log_rows(log, model, 0..log.len())
}

/// Metrics only (no time series) over rows `rows` of `log`.
pub fn metrics_rows(
    log: &NeuroBemLog,
    model: &ValidationModel,
    rows: Range<usize>,
) -> Result<ValidationMetrics, ValidationError> {
    metrics_rows_with(log, model, None, rows)
}

/// [`metrics_rows`] with a learned rotor-speed residual ([`validate_log_rows_with`]).
pub fn metrics_rows_with(
    log: &NeuroBemLog,
    model: &ValidationModel,
    residual: Option<&SpeedResidual>,
    rows: Range<usize>,
) -> Result<ValidationMetrics, ValidationError> {
    run(log, model, residual, rows, None)?.metrics()
}
