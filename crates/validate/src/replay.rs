//! docs/model.md#reproducing-table-ii: the recipe for replaying a NeuroBEM log through the electrical model
//! (the reproduction of the paper's Table II).
//!
//! 1. rotor speed ω_i from the log's `mot i` [rad/s];
//! 2. rotor thrust T_i = k_T·ω_i², with k_T chosen so that the log's mean of Σ T_i
//!    equals m·mean(`acc z`);
//! 3. rotor torque Q_i = the APC static torque at thrust T_i (linear in thrust);
//! 4. the result is one lap of [`RotorInputs`] at the log's Δt.

use sortie_energy::RotorInputs;

use sortie_logs::apc::StaticCurve;
use sortie_logs::neurobem::NeuroBemLog;
use sortie_logs::DataError;

/// Rotor inputs from a log, and the thrust coefficient used.
#[derive(Debug, Clone)]
pub struct LogInputs {
    /// One lap of rotor speeds and torques.
    pub inputs: RotorInputs,
    /// k_T [N/(rad/s)²] such that mean Σ k_T ω_i² = m·mean(acc z).
    pub k_t_n_per_rad2_s2: f64,
    /// Mean collective thrust \[N\].
    pub mean_thrust_n: f64,
    /// Range of logged rotor speeds \[rpm\].
    pub rpm_range: (f64, f64),
}

/// Builds the paper's inputs from `log` for a vehicle of mass `mass_kg`, with torques
/// from the propeller's static curve. Errors name the log if it cannot define k_T
/// (no rotation, or non-positive mean specific force) or if a rotor thrust falls outside
/// the static table (the replay never extrapolates the propeller data).
pub fn inputs_from_log(
    log: &NeuroBemLog,
    curve: &StaticCurve,
    mass_kg: f64,
) -> Result<LogInputs, DataError> {
    let n = log.len();
    let whole = |msg: String| DataError::whole(log.source.clone(), msg);
    if n == 0 {
        return Err(whole("the log has no rows".into()));
    }
    let mean_acc_z = log.acc_body.iter().map(|a| a[2]).sum::<f64>() / n as f64;
    let mean_sum_w2 = log
        .mot_rad_s
        .iter()
        .map(|w| w.iter().map(|x| x * x).sum::<f64>())
        .sum::<f64>()
        / n as f64;
    if !(mean_acc_z > 0.0 && mean_sum_w2 > 0.0) {
        return Err(whole(format!(
            "cannot fit k_T: mean acc z = {mean_acc_z} m/s², mean Σω² = {mean_sum_w2} (rad/s)²"
        )));
    }
    let k_t = mass_kg * mean_acc_z / mean_sum_w2;
    let mut omega = Vec::with_capacity(4 * n);
    let mut torque = Vec::with_capacity(4 * n);
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for (k, w) in log.mot_rad_s.iter().enumerate() {
        for (i, &wi) in w.iter().enumerate() {
            let t = k_t * wi * wi;
            let q = curve.checked_torque_at_thrust(t).ok_or_else(|| {
                let (a, b) = curve.thrust_range_n();
                whole(format!(
                    "row {} rotor {}: thrust {t:.3} N lies outside the propeller's static table ({a:.3}–{b:.3} N)",
                    k + 1,
                    i + 1
                ))
            })?;
            omega.push(wi);
            torque.push(q);
            let rpm = wi * 30.0 / std::f64::consts::PI;
            lo = lo.min(rpm);
            hi = hi.max(rpm);
        }
    }
    let inputs = RotorInputs::new(log.dt, 4, omega, torque, None)
        .map_err(|e| whole(format!("rotor inputs: {e}")))?;
    Ok(LogInputs {
        inputs,
        k_t_n_per_rad2_s2: k_t,
        mean_thrust_n: mass_kg * mean_acc_z,
        rpm_range: (lo, hi),
    })
}
