//! Single-regressor evidence for the geometry, and the frame-convention check.

use super::*;

/// A least-squares line `y ≈ slope·x + intercept` with its coefficient of determination.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LineFit {
    /// Slope.
    pub slope: f64,
    /// Intercept.
    pub intercept: f64,
    /// R² of the fit.
    pub r_squared: f64,
}

pub(super) fn line_fit(x: &[f64], y: &[f64]) -> Option<LineFit> {
    let n = x.len() as f64;
    if x.len() < 2 || x.len() != y.len() {
        return None;
    }
    let mx = x.iter().sum::<f64>() / n;
    let my = y.iter().sum::<f64>() / n;
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (a, b) in x.iter().zip(y) {
        sxy += (a - mx) * (b - my);
        sxx += (a - mx) * (a - mx);
        syy += (b - my) * (b - my);
    }
    if !(sxx > 0.0 && syy > 0.0) {
        return None;
    }
    let slope = sxy / sxx;
    let r = LineFit {
        slope,
        intercept: my - slope * mx,
        r_squared: sxy * sxy / (sxx * syy),
    };
    (r.slope.is_finite() && r.intercept.is_finite()).then_some(r)
}

/// Regression evidence for the geometry, from the *measured* rotor speeds converted to
/// thrusts with the model ([`ValidationModel::rotor_thrust_n`]) against the required body torques
/// τ = J ω̇ + ω × Jω (rotor order 1 BR, 2 FR, 3 BL, 4 FL):
/// - roll: τx ≈ |y|(T3 + T4 − T1 − T2) → the slope is the lateral lever arm |y|;
/// - pitch: τy ≈ |x|(T1 + T3 − T2 − T4) → the slope is the longitudinal lever arm |x|;
/// - yaw: τz ≈ c·(T1 + T4 − T2 − T3): a positive slope means rotors 1 and 4 turn
///   clockwise seen from above ([`NEUROBEM_SPIN`]), negative the opposite;
/// - collective: T_req ≈ k·Σ T_i, k = the factor the model's thrust is off by.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GeometryEvidence {
    /// Rows used.
    pub rows: usize,
    /// τx against (T3 + T4 − T1 − T2).
    pub roll: LineFit,
    /// τy against (T1 + T3 − T2 − T4).
    pub pitch: LineFit,
    /// τz against (T1 + T4 − T2 − T3).
    pub yaw: LineFit,
    /// Required thrust against the collective thrust at the measured speeds.
    pub collective: LineFit,
}

/// [`GeometryEvidence`] over all rows of `logs` (every `stride`-th row).
pub fn geometry_evidence(
    logs: &[&NeuroBemLog],
    model: &ValidationModel,
    stride: usize,
) -> Result<GeometryEvidence, ValidationError> {
    let stride = stride.max(1);
    let (mut xr, mut yr, mut xp, mut yp, mut xy, mut yy, mut xc, mut yc) = (
        Vec::new(),
        Vec::new(),
        Vec::new(),
        Vec::new(),
        Vec::new(),
        Vec::new(),
        Vec::new(),
        Vec::new(),
    );
    for log in logs {
        for i in (0..log.len()).step_by(stride) {
            let input = row_input(log, model, i)?;
            let air = rotor_airspeeds(model, &input);
            let w = log.mot_rad_s[i];
            let t: [f64; 4] =
                std::array::from_fn(|k| model.rotor_thrust_n(w[k], air[k][0], air[k][1]));
            xr.push(t[2] + t[3] - t[0] - t[1]);
            yr.push(input.torque_nm[0]);
            xp.push(t[0] + t[2] - t[1] - t[3]);
            yp.push(input.torque_nm[1]);
            xy.push(t[0] + t[3] - t[1] - t[2]);
            yy.push(input.torque_nm[2]);
            xc.push(t.iter().sum());
            yc.push(input.thrust_n);
        }
    }
    let deg = || ValidationError::Degenerate("geometry regression");
    Ok(GeometryEvidence {
        rows: xr.len(),
        roll: line_fit(&xr, &yr).ok_or_else(deg)?,
        pitch: line_fit(&xp, &yp).ok_or_else(deg)?,
        yaw: line_fit(&xy, &yy).ok_or_else(deg)?,
        collective: line_fit(&xc, &yc).ok_or_else(deg)?,
    })
}

/// Check of the log's frame conventions against its own positions (central differences
/// of `pos`, interior rows).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FrameCheck {
    /// RMS of ‖R·vel_body − ṗ‖ (m/s): small if R maps body → world.
    pub vel_rmse_m_s: f64,
    /// RMS of ‖Rᵀ·vel_body − ṗ‖ (m/s): the transposed (wrong) convention, for contrast.
    pub vel_rmse_transposed_m_s: f64,
    /// RMS of ‖(R·acc_body − g e_z) − p̈‖ (m/s²).
    pub acc_rmse_m_s2: f64,
    /// RMS of ‖(R·acc_body + g e_z) − p̈‖ (m/s²): the opposite gravity sign, for contrast.
    pub acc_rmse_flipped_gravity_m_s2: f64,
    /// RMS speed ‖ṗ‖ (m/s), for scale.
    pub speed_rms_m_s: f64,
}

/// [`FrameCheck`] of one log. Needs at least 3 rows.
pub fn frame_check(log: &NeuroBemLog) -> Result<FrameCheck, ValidationError> {
    let n = log.len();
    if n < 3 {
        return Err(ValidationError::EmptyRange {
            start: 1,
            end: n.saturating_sub(1),
            len: n,
        });
    }
    let (mut ev, mut evt, mut ea, mut eaf, mut sp) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for i in 1..n - 1 {
        let h = log.t[i + 1] - log.t[i - 1];
        let pd = v3::scale(v3::sub(log.pos[i + 1], log.pos[i - 1]), 1.0 / h);
        let hm = 0.5 * h;
        let pdd = v3::scale(
            v3::add(
                v3::sub(log.pos[i + 1], v3::scale(log.pos[i], 2.0)),
                log.pos[i - 1],
            ),
            1.0 / (hm * hm),
        );
        let r = row_rotation(log, i);
        let v = v3::mat_vec(&r, log.vel_body[i]);
        let vt = v3::mat_t_vec(&r, log.vel_body[i]);
        let f = v3::mat_vec(&r, log.acc_body[i]);
        let a = v3::sub(f, [0.0, 0.0, GRAVITY_M_S2]);
        let af = v3::add(f, [0.0, 0.0, GRAVITY_M_S2]);
        let sq = |x: Vec3| v3::dot(x, x);
        ev += sq(v3::sub(v, pd));
        evt += sq(v3::sub(vt, pd));
        ea += sq(v3::sub(a, pdd));
        eaf += sq(v3::sub(af, pdd));
        sp += sq(pd);
    }
    let m = (n - 2) as f64;
    Ok(FrameCheck {
        vel_rmse_m_s: (ev / m).sqrt(),
        vel_rmse_transposed_m_s: (evt / m).sqrt(),
        acc_rmse_m_s2: (ea / m).sqrt(),
        acc_rmse_flipped_gravity_m_s2: (eaf / m).sqrt(),
        speed_rms_m_s: (sp / m).sqrt(),
    })
}
