//! Calibration of the rotor model to a static thrust and power table (an APC file): the
//! thrust coefficient, the two-parameter momentum fit and the profile-power polynomial by
//! Lawson's minimax least squares, with the report of the errors at each point.

use super::*;

impl RotorModel {
    /// Calibrate C_T, κ(T) and σC_d0 to static propeller data measured at density
    /// `rho_kg_m3`, using the points whose thrust lies in `thrust_range_n` = [lo, hi] N.
    ///
    /// 1. C_T: least squares of T_i against ρ n_i² D⁴ (closed form).
    /// 2. Pure momentum theory, as docs/planner.md#calibration-to-the-apc-table states it: in hover
    ///    `P = κ T v_h + ρA(ΩR)³ σC_d0/8` is linear in (κ, σC_d0); solved in closed form
    ///    (2×2 normal equations, relative residuals, measured Ω). Reported in
    ///    [`CalibrationReport::momentum_only`]. On APC tables it is ill-conditioned (both
    ///    regressors scale ≈ n³) and can give κ < 1.
    /// 3. κ₀ = the step-2 κ if it is physical (1 ≤ κ ≤ 2, σC_d0 > 0), else
    ///    [`KAPPA_PRIOR`]. With κ₀ fixed, (σC_d0, κ₁, κ₂) are fitted — linear in them — to
    ///    the relative power error with Ω from the fitted C_T as [`Self::evaluate`] uses
    ///    it, minimizing the *maximum* relative error (Lawson's iteratively reweighted
    ///    least squares, each step a closed-form 3×3 solve). T_ref = geometric mean of
    ///    the thrusts used.
    ///
    /// The report's errors come from calling [`Self::evaluate`] at each point.
    pub fn calibrate(
        points: &[StaticPoint],
        diameter_m: f64,
        rho_kg_m3: f64,
        thrust_range_n: [f64; 2],
    ) -> Result<(RotorModel, CalibrationReport), RotorError> {
        Self::calibrate_impl(points, diameter_m, rho_kg_m3, thrust_range_n, None)
    }

    /// [`Self::calibrate`] with the static thrust coefficient C_T *given* (step 1
    /// skipped), e.g. identified from logged rotor speeds of a vehicle whose propeller
    /// differs from the table's: κ(T) and σC_d0 are then fitted so that the power at a
    /// given *thrust* matches the table, with Ω from the given C_T.
    pub fn calibrate_with_thrust_coefficient(
        points: &[StaticPoint],
        diameter_m: f64,
        rho_kg_m3: f64,
        thrust_range_n: [f64; 2],
        thrust_coefficient: f64,
    ) -> Result<(RotorModel, CalibrationReport), RotorError> {
        if !(thrust_coefficient.is_finite() && thrust_coefficient > 0.0) {
            return Err(RotorError::InvalidParameter {
                name: "thrust_coefficient",
                value: thrust_coefficient,
            });
        }
        Self::calibrate_impl(
            points,
            diameter_m,
            rho_kg_m3,
            thrust_range_n,
            Some(thrust_coefficient),
        )
    }

    fn calibrate_impl(
        points: &[StaticPoint],
        diameter_m: f64,
        rho_kg_m3: f64,
        thrust_range_n: [f64; 2],
        fixed_thrust_coefficient: Option<f64>,
    ) -> Result<(RotorModel, CalibrationReport), RotorError> {
        if !(diameter_m.is_finite() && diameter_m > 0.0) {
            return Err(RotorError::InvalidParameter {
                name: "diameter_m",
                value: diameter_m,
            });
        }
        if !(rho_kg_m3.is_finite() && rho_kg_m3 > 0.0) {
            return Err(RotorError::InvalidDensity { rho_kg_m3 });
        }
        let [lo, hi] = thrust_range_n;
        let used: Vec<StaticPoint> = points
            .iter()
            .copied()
            .filter(|p| {
                p.rpm.is_finite()
                    && p.rpm > 0.0
                    && p.power_w.is_finite()
                    && p.power_w > 0.0
                    && p.thrust_n.is_finite()
                    && p.thrust_n > 0.0
                    && p.thrust_n >= lo
                    && p.thrust_n <= hi
            })
            .collect();
        const NEEDED: usize = 4;
        if used.len() < NEEDED {
            return Err(RotorError::TooFewPoints {
                needed: NEEDED,
                found: used.len(),
                lo_n: lo,
                hi_n: hi,
            });
        }
        let d4 = diameter_m.powi(4);
        let radius = 0.5 * diameter_m;
        let area = PI * radius * radius;
        let n_rev_s = |p: &StaticPoint| p.rpm / 60.0;

        // 1. C_T.
        let (mut sxy, mut sxx) = (0.0, 0.0);
        for p in &used {
            let x = rho_kg_m3 * n_rev_s(p).powi(2) * d4;
            sxy += x * p.thrust_n;
            sxx += x * x;
        }
        let c_t = fixed_thrust_coefficient.unwrap_or(sxy / sxx);

        let profile_regressor = |omega: f64| rho_kg_m3 * area * (omega * radius).powi(3) / 8.0;
        let induced_regressor = |t: f64| t * (t / (2.0 * rho_kg_m3 * area)).sqrt();

        // 2. Two-parameter momentum theory with the measured Ω.
        let rows2: Vec<[f64; 2]> = used
            .iter()
            .map(|p| {
                [
                    induced_regressor(p.thrust_n) / p.power_w,
                    profile_regressor(2.0 * PI * n_rev_s(p)) / p.power_w,
                ]
            })
            .collect();
        let ones = vec![1.0; used.len()];
        let sol2 =
            least_squares::<2>(&rows2, &ones).ok_or_else(|| RotorError::CalibrationFailed {
                reason: "singular 2-parameter (kappa, sigma_cd0) system".into(),
            })?;
        let (k2_kappa, k2_sigma) = (sol2[0], sol2[1]);
        let errs2: Vec<f64> = rows2
            .iter()
            .map(|r| r[0] * k2_kappa + r[1] * k2_sigma - 1.0)
            .collect();
        let physical = (1.0..=2.0).contains(&k2_kappa) && k2_sigma > 0.0;
        let momentum_only = TwoParameterFit {
            kappa: k2_kappa,
            sigma_cd0: k2_sigma,
            physical,
            max_abs_rel_err: errs2.iter().fold(0.0_f64, |m, e| m.max(e.abs())),
            rms_rel_err: rms(&errs2),
        };

        // 3. κ₀ fixed; fit (σC_d0, κ₁, κ₂) with the model's Ω.
        let kappa0 = if physical { k2_kappa } else { KAPPA_PRIOR };
        let log_t: Vec<f64> = used.iter().map(|p| p.thrust_n.ln()).collect();
        let mean_log = log_t.iter().sum::<f64>() / log_t.len() as f64;
        let t_ref = mean_log.exp();
        let ells: Vec<f64> = log_t.iter().map(|l| l - mean_log).collect();
        let ell_min = ells.iter().fold(f64::INFINITY, |m, &x| m.min(x));
        let ell_max = ells.iter().fold(f64::NEG_INFINITY, |m, &x| m.max(x));
        let mut rows3 = Vec::with_capacity(used.len());
        let mut rhs3 = Vec::with_capacity(used.len());
        for (p, &l) in used.iter().zip(&ells) {
            let omega = 2.0 * PI * (p.thrust_n / (c_t * rho_kg_m3 * d4)).sqrt();
            let a = induced_regressor(p.thrust_n) / p.power_w;
            rows3.push([profile_regressor(omega) / p.power_w, l * a, l * l * a]);
            rhs3.push(1.0 - kappa0 * a);
        }
        let sol3 = lawson_minimax(&rows3, &rhs3)?;
        let model = RotorModel {
            diameter_m,
            thrust_coefficient: c_t,
            kappa0,
            kappa1: sol3[1],
            kappa2: sol3[2],
            kappa_ref_thrust_n: t_ref,
            kappa_log_range: [ell_min, ell_max],
            sigma_cd0: sol3[0],
            k_mu: PROFILE_POWER_K,
            inflow: InflowThrust::STATIC,
        };
        model
            .validate()
            .map_err(|e| RotorError::CalibrationFailed {
                reason: format!("fitted model is not physical: {e}"),
            })?;

        let report = calibration_report(&model, &used, rho_kg_m3, thrust_range_n, momentum_only)?;
        Ok((model, report))
    }
}

/// Lawson's iteratively reweighted least squares: the (σC_d0, κ₁, κ₂) that minimize the
/// maximum relative error of `rows3 · x = rhs3` ([`LAWSON_ITERATIONS`] reweightings, each
/// a closed-form 3×3 solve).
fn lawson_minimax(rows3: &[[f64; 3]], rhs3: &[f64]) -> Result<[f64; 3], RotorError> {
    let n = rows3.len();
    let mut weights = vec![1.0 / n as f64; n];
    let mut sol3 = [0.0; 3];
    for _ in 0..LAWSON_ITERATIONS {
        let wrows: Vec<[f64; 3]> = rows3
            .iter()
            .zip(&weights)
            .map(|(r, w)| r.map(|x| x * w.sqrt()))
            .collect();
        let wrhs: Vec<f64> = rhs3
            .iter()
            .zip(&weights)
            .map(|(y, w)| y * w.sqrt())
            .collect();
        sol3 = least_squares::<3>(&wrows, &wrhs).ok_or_else(|| RotorError::CalibrationFailed {
            reason: "singular (sigma_cd0, kappa1, kappa2) system".into(),
        })?;
        let mut total = 0.0;
        for ((r, y), w) in rows3.iter().zip(rhs3).zip(weights.iter_mut()) {
            let e = (r[0] * sol3[0] + r[1] * sol3[1] + r[2] * sol3[2] - y).abs();
            *w *= e.max(1e-12);
            total += *w;
        }
        for w in weights.iter_mut() {
            *w /= total;
        }
    }
    Ok(sol3)
}

/// The errors of the calibrated `model` at each used point, and the fitted coefficients.
fn calibration_report(
    model: &RotorModel,
    used: &[StaticPoint],
    rho_kg_m3: f64,
    thrust_range_n: [f64; 2],
    momentum_only: TwoParameterFit,
) -> Result<CalibrationReport, RotorError> {
    let mut per_point = Vec::with_capacity(used.len());
    for p in used {
        let op = model.evaluate(p.thrust_n, 0.0, 0.0, rho_kg_m3)?;
        per_point.push(PointError {
            rpm: p.rpm,
            thrust_n: p.thrust_n,
            power_w: p.power_w,
            model_rpm: op.rpm,
            model_power_w: op.power_w,
            rel_power_err: op.power_w / p.power_w - 1.0,
        });
    }
    let errs: Vec<f64> = per_point.iter().map(|e| e.rel_power_err).collect();
    let report = CalibrationReport {
        thrust_range_n,
        n_points: used.len(),
        thrust_coefficient: model.thrust_coefficient,
        kappa0: model.kappa0,
        kappa1: model.kappa1,
        kappa2: model.kappa2,
        kappa_ref_thrust_n: model.kappa_ref_thrust_n,
        sigma_cd0: model.sigma_cd0,
        max_abs_rel_power_err: errs.iter().fold(0.0_f64, |m, e| m.max(e.abs())),
        rms_rel_power_err: rms(&errs),
        per_point,
        momentum_only,
    };
    Ok(report)
}

/// The plain two-parameter momentum-theory fit (constant κ) of [`RotorModel::calibrate`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TwoParameterFit {
    /// κ.
    pub kappa: f64,
    /// σC_d0.
    pub sigma_cd0: f64,
    /// Whether 1 ≤ κ ≤ 2 and σC_d0 > 0.
    pub physical: bool,
    /// Max |relative power error| of this fit (measured Ω).
    pub max_abs_rel_err: f64,
    /// RMS relative power error of this fit.
    pub rms_rel_err: f64,
}

/// Per-point result of a calibration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PointError {
    /// Table rotor speed (rev/min).
    pub rpm: f64,
    /// Table thrust (N).
    pub thrust_n: f64,
    /// Table power (W).
    pub power_w: f64,
    /// Model rotor speed at the table thrust (rev/min).
    pub model_rpm: f64,
    /// Model power at the table thrust (W).
    pub model_power_w: f64,
    /// model / table − 1.
    pub rel_power_err: f64,
}

/// Outcome of [`RotorModel::calibrate`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CalibrationReport {
    /// Thrust range requested (N).
    pub thrust_range_n: [f64; 2],
    /// Number of points used.
    pub n_points: usize,
    /// Fitted C_T.
    pub thrust_coefficient: f64,
    /// κ₀.
    pub kappa0: f64,
    /// κ₁.
    pub kappa1: f64,
    /// κ₂.
    pub kappa2: f64,
    /// T_ref (N).
    pub kappa_ref_thrust_n: f64,
    /// σC_d0.
    pub sigma_cd0: f64,
    /// Max |relative power error| of the calibrated model over the points used.
    pub max_abs_rel_power_err: f64,
    /// RMS relative power error.
    pub rms_rel_power_err: f64,
    /// Per-point errors.
    pub per_point: Vec<PointError>,
    /// The pure (constant-κ) momentum-theory fit, for reference.
    pub momentum_only: TwoParameterFit,
}

pub(super) fn rms(e: &[f64]) -> f64 {
    if e.is_empty() {
        return 0.0;
    }
    (e.iter().map(|x| x * x).sum::<f64>() / e.len() as f64).sqrt()
}

/// Least squares min ‖X b − y‖ (small N) by `linalg::lstsq` (the SVD of the
/// column-scaled design matrix); None if singular or too few rows.
pub(super) fn least_squares<const N: usize>(rows: &[[f64; N]], y: &[f64]) -> Option<[f64; N]> {
    let data: Vec<(Vec<f64>, f64)> = rows
        .iter()
        .zip(y)
        .map(|(r, &yi)| (r.to_vec(), yi))
        .collect();
    let (b, _) = crate::linalg::lstsq(&data)?;
    Some(std::array::from_fn(|j| b[j]))
}
