//! Gauss–Newton refinement of the fitted coefficients on the training rows' rotor-speed
//! residual ([`FitOptions::speed_gauss_newton_iterations`]).

use super::*;

/// The coefficients [`speed_gauss_newton`] refines, in its parameter order: C_T0; k_J,
/// k_μ (with `fit_inflow`); |x|, |y|, c (with `fit_geometry`); then per moment axis the
/// [`AeroMoment`] terms in [`moment_regressors`] order (with `fit_aero_moment`).
pub(super) fn gn_params(model: &ValidationModel, opts: &FitOptions) -> Vec<f64> {
    let mut p = vec![model.rotor.thrust_coefficient];
    if opts.fit_inflow {
        p.extend([model.inflow.ct_per_j, model.inflow.ct_per_mu2]);
    }
    if opts.fit_geometry {
        let [x, y] = model.rotor_xy_m();
        p.extend([x, y, model.mixer.torque_to_thrust_m()]);
    }
    if opts.fit_aero_moment {
        let am = &model.aero_moment;
        let t = opts.moment_terms;
        for a in 0..3 {
            p.extend(am.nm_per_m_s[a]);
            p.push(am.offset_nm[a]);
            if t.thrust_velocity {
                p.extend(am.nm_per_n_m_s[a]);
            }
            if t.thrust {
                p.push(am.nm_per_n[a]);
            }
            if t.quadratic {
                p.extend(am.nm_per_m2_s2[a]);
            }
        }
    }
    p
}

/// Number of leading parameters of [`gn_params`] that enter the chain nonlinearly (thrust
/// law, geometry); the moment coefficients after them enter linearly through the mixer.
pub(super) fn gn_nonlinear_count(opts: &FitOptions) -> usize {
    1 + 2 * usize::from(opts.fit_inflow) + 3 * usize::from(opts.fit_geometry)
}

/// `model` with the parameters `p` ([`gn_params`] order); None if they are not physical
/// (C_T0 ≤ 0, a lever ≤ 0, a singular mixer).
pub(super) fn gn_apply(
    model: &ValidationModel,
    opts: &FitOptions,
    p: &[f64],
) -> Option<ValidationModel> {
    let mut m = *model;
    if !(p.iter().all(|v| v.is_finite()) && p[0] > 0.0) {
        return None;
    }
    m.rotor.thrust_coefficient = p[0];
    let mut j = 1;
    if opts.fit_inflow {
        m.inflow.ct_per_j = p[j];
        m.inflow.ct_per_mu2 = p[j + 1];
        j += 2;
    }
    if opts.fit_geometry {
        if p[j + 2] <= 0.0 {
            return None;
        }
        m = m
            .with_geometry([p[j], p[j + 1]], m.spins(), p[j + 2])
            .ok()?;
        j += 3;
    }
    if opts.fit_aero_moment {
        let t = opts.moment_terms;
        let am = &mut m.aero_moment;
        for a in 0..3 {
            am.nm_per_m_s[a] = [p[j], p[j + 1], p[j + 2]];
            am.offset_nm[a] = p[j + 3];
            j += 4;
            if t.thrust_velocity {
                am.nm_per_n_m_s[a] = [p[j], p[j + 1], p[j + 2]];
                j += 3;
            }
            if t.thrust {
                am.nm_per_n[a] = p[j];
                j += 1;
            }
            if t.quadratic {
                am.nm_per_m2_s2[a] = [p[j], p[j + 1], p[j + 2]];
                j += 3;
            }
        }
    }
    Some(m)
}

/// Predicted rotor speeds of every fit row under `model` (rows carry the rigid-body
/// torque only; `model`'s aero moment is subtracted here), the rotor thrusts they come
/// from, and the slope dΩ/dT_i at them (0 for a clamped rotor). None if a rotor solve
/// fails.
#[allow(clippy::type_complexity)]
pub(super) fn gn_predict(
    rows: &[FitRow],
    model: &ValidationModel,
    with_slope: bool,
) -> Option<(Vec<[f64; 4]>, Vec<[f64; 4]>)> {
    let mut omega = Vec::with_capacity(rows.len());
    let mut slope = Vec::with_capacity(if with_slope { rows.len() } else { 0 });
    for r in rows {
        let tau = v3::sub(
            r.input.torque_nm,
            model
                .aero_moment
                .moment_at_nm(r.input.thrust_n, r.input.vel_body_m_s),
        );
        let t = model.mixer.allocate(r.input.thrust_n, tau);
        let air = rotor_airspeeds(model, &r.input);
        let mut w = [0.0; 4];
        let mut d = [0.0; 4];
        for k in 0..4 {
            let tk = t[k].max(0.0);
            w[k] = model.rotor_omega_rad_s(tk, air[k][0], air[k][1]).ok()?;
            if with_slope && t[k] > 0.0 {
                let h = 1e-5 * tk.max(0.01);
                let w2 = model.rotor_omega_rad_s(tk + h, air[k][0], air[k][1]).ok()?;
                d[k] = (w2 - w[k]) / h;
            }
        }
        omega.push(w);
        if with_slope {
            slope.push(d);
        }
    }
    Some((omega, slope))
}

pub(super) fn gn_sse(rows: &[FitRow], omega: &[[f64; 4]]) -> f64 {
    rows.iter()
        .zip(omega)
        .map(|(r, w)| (0..4).map(|k| (w[k] - r.meas[k]).powi(2)).sum::<f64>())
        .sum()
}

/// Step 4 of [`fit`]: Gauss–Newton on the rotor-speed residual Ω_i(θ) − Ω̂_i of the
/// training rows, θ every coefficient the options fit ([`gn_params`]). The Jacobian of
/// the moment coefficients is analytic (they enter through the mixer,
/// ∂Ω_i/∂θ = −(dΩ/dT_i)·(M⁻¹)_{i,1+axis}·g, g the term's regressor), the thrust-law
/// and geometry columns are forward differences. Each step solves the linearized least
/// squares by QR and is halved until the training error falls (at most 6 halvings);
/// stops after `opts.speed_gauss_newton_iterations` steps or when no step helps.
/// Returns the refined model and the RMSE (rad/s) before and after each accepted step.
pub(super) fn speed_gauss_newton(
    rows: &[FitRow],
    start: &ValidationModel,
    opts: &FitOptions,
) -> Result<(ValidationModel, Vec<f64>), ValidationError> {
    let n_samples = (4 * rows.len()) as f64;
    let nl = gn_nonlinear_count(opts);
    let mut model = *start;
    // Without a fitted moment the rows already carry the base's moment subtracted.
    let kept_moment = model.aero_moment;
    if !opts.fit_aero_moment {
        model.aero_moment = AeroMoment::NONE;
    }
    let mut p = gn_params(&model, opts);
    let np = p.len();
    let (mut omega, mut slope) =
        gn_predict(rows, &model, true).ok_or(ValidationError::Degenerate("Gauss–Newton start"))?;
    let mut sse = gn_sse(rows, &omega);
    let mut history = vec![(sse / n_samples).sqrt()];
    let terms = opts.moment_terms;
    let per_axis = 4 + terms.regressors_per_axis();
    for _ in 0..opts.speed_gauss_newton_iterations {
        // Forward-difference columns of the nonlinear parameters.
        let mut fd: Vec<Vec<[f64; 4]>> = Vec::with_capacity(nl);
        let mut steps = Vec::with_capacity(nl);
        for j in 0..nl {
            let h = 1e-6 * p[j].abs().max(1e-2);
            let mut q = p.clone();
            q[j] += h;
            let m = gn_apply(&model, opts, &q)
                .ok_or(ValidationError::Degenerate("Gauss–Newton difference step"))?;
            let (w, _) = gn_predict(rows, &m, false)
                .ok_or(ValidationError::Degenerate("Gauss–Newton difference step"))?;
            fd.push(w);
            steps.push(h);
        }
        let inv = model.mixer.inverse_matrix();
        let mut data: Vec<(Vec<f64>, f64)> = Vec::with_capacity(4 * rows.len());
        for (ri, r) in rows.iter().enumerate() {
            let g = if opts.fit_aero_moment {
                moment_regressors(&r.input, terms)
            } else {
                Vec::new()
            };
            for k in 0..4 {
                let mut x = Vec::with_capacity(np);
                for j in 0..nl {
                    x.push((fd[j][ri][k] - omega[ri][k]) / steps[j]);
                }
                if opts.fit_aero_moment {
                    for axis in 0..3 {
                        let c = -slope[ri][k] * inv[k][1 + axis];
                        x.extend(g.iter().map(|gj| c * gj));
                    }
                    debug_assert_eq!(x.len(), nl + 3 * per_axis);
                }
                data.push((x, r.meas[k] - omega[ri][k]));
            }
        }
        let (delta, _) = sortie_dynamics::linalg::lstsq(&data)
            .ok_or(ValidationError::Degenerate("Gauss–Newton linear step"))?;
        drop(data);
        let mut alpha = 1.0;
        let mut accepted = false;
        for _ in 0..7 {
            let q: Vec<f64> = p.iter().zip(&delta).map(|(a, d)| a + alpha * d).collect();
            if let Some(m) = gn_apply(&model, opts, &q) {
                if let Some((w, s)) = gn_predict(rows, &m, true) {
                    let e = gn_sse(rows, &w);
                    if e < sse {
                        model = m;
                        p = q;
                        omega = w;
                        slope = s;
                        sse = e;
                        accepted = true;
                        break;
                    }
                }
            }
            alpha *= 0.5;
        }
        if !accepted {
            break;
        }
        history.push((sse / n_samples).sqrt());
        if history[history.len() - 2] - history[history.len() - 1] < 1e-6 * history[0] {
            break;
        }
    }
    if !opts.fit_aero_moment {
        model.aero_moment = kept_moment;
    }
    Ok((model, history))
}
