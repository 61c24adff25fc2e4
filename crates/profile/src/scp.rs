//! Minimum-charge speed profile by sequential convex programming.
//!
//! Consumed charge `Q = ∫ I_B dt = Σ_k ∫ I dt` is not convex in (a, b). Around the
//! current profile b̄ the caller's nonlinear simulation supplies, per interval k, the
//! battery current `I_k` at the interval's mean speed `v̄_k = (v̄_k + v̄_{k+1})/2` and its
//! derivative `∂I/∂b` at `b = v̄_k²` (e.g. from the rotor model's level-flight power
//! curve). The SCP fits the convex local current model
//!
//! ```text
//! I_k(v) ≈ α_k + β_k v³,   α_k, β_k ≥ 0,
//! β_k = (2/3) ∂I/∂b / v̄_k,   α_k = I_k − (2/3) b̄ ∂I/∂b     (value and slope matched)
//! ```
//!
//! — "hover-like" plus "parasitic" power, the shape of a rotorcraft power curve above
//! its bucket speed. Its charge `α_k ∫dt + β_k ∫v³dt = α_k Δt_k + β_k ∫ b ds` is, with
//! the time epigraph of [`super::KinematicSocp`] (`Δt_k ≤ 2Δs d_k`) and the trapezoid
//! `∫ b ds ≈ Δs (b_k + b_{k+1})/2`, **linear** in (b, d):
//!
//! ```text
//! Q_model = Σ_k α_k·2Δs·d_k + β_k·Δs·(b_k + b_{k+1})/2      (A·s)
//! ```
//!
//! so each subproblem is an SOCP: the kinematic limits, the optional deadline
//! `Σ 2Δs d_k ≤ T_max`, and a trust region `|b_k − b̄_k| ≤ δ`. Where `∂I/∂b < 0` (below
//! the bucket speed) β is clamped to 0 and α = I_k (value matched; the slope comes from
//! the time term alone); where α would be negative, α = 0 and β = I_k / v̄_k³.
//!
//! Acceptance is judged by the **true** simulated charge (Lipp & Boyd's SCP with a
//! trust region; cf. Mao, Szmuk & Açıkmeşe 2016 for trust-region SCP): a candidate is
//! accepted if it is feasible for the simulation's non-convex constraints (V_B ≥
//! V_cutoff, reserve) and lowers the charge, or, while the current profile is
//! infeasible, if it is feasible or raises the minimum terminal voltage. δ doubles after
//! a good step (actual/predicted > 0.75 with the trust region active), halves after a
//! poor (< 0.25) or rejected one. Convergence: an accepted step with relative charge
//! change < `rel_tol`; the model predicts a decrease < `rel_tol`·Q/100; or δ falls below
//! `min_trust_fraction`·max b̄.

use super::time_opt::{time_optimal, KinematicSocp};
use super::{ProfileError, ProfileParams, SpeedProfile};
use sortie_trajectory::PathGrid;

/// What the caller's nonlinear simulation reports for one profile.
#[derive(Debug, Clone, PartialEq)]
pub struct ChargeEval {
    /// Consumed charge of the full simulation, Ah.
    pub charge_ah: f64,
    /// Whether the simulation's non-convex constraints (V_B ≥ V_cutoff at every
    /// sample, landing reserve) hold.
    pub feasible: bool,
    /// Minimum terminal voltage, V (drives acceptance while infeasible; NaN if unknown).
    pub v_b_min_v: f64,
    /// Battery current at each interval's mean speed, A (N values).
    pub interval_current_a: Vec<f64>,
    /// ∂I/∂b at each interval's mean speed, A/(m²/s²) (N values).
    pub interval_dcurrent_db: Vec<f64>,
    /// Lowest simulated terminal voltage within each interval, V (N values), or empty
    /// when the caller has no voltage constraint to linearize.
    pub interval_v_b_min_v: Vec<f64>,
    /// How far the simulation is from feasible (≥ 0, 0 when feasible; e.g. volts below
    /// the cut-off plus the reserve shortfall in Ah): while the current profile is
    /// infeasible a candidate is accepted if it lowers this.
    pub violation: f64,
}

/// Options of [`min_charge_scp`].
#[derive(Debug, Clone, PartialEq)]
pub struct ScpOptions {
    /// Maximum SCP iterations (subproblem solves).
    pub max_iterations: usize,
    /// Initial trust radius δ₀ as a fraction of max b̄.
    pub initial_trust_fraction: f64,
    /// Stop when δ < this fraction of max b̄.
    pub min_trust_fraction: f64,
    /// Relative charge change for convergence (default 1e-4). Convergence is linear
    /// when the true current curve departs from α + βv³, so the stopping point can lie
    /// ~10·rel_tol·Q above the optimum; use 1e-6 for tight comparisons.
    pub rel_tol: f64,
    /// Optional deadline on the total time, s.
    pub deadline_s: Option<f64>,
    /// Starting profile (default: the time-optimal profile).
    pub initial: Option<SpeedProfile>,
    /// Linearized terminal-voltage constraint of each subproblem (needs
    /// [`ChargeEval::interval_v_b_min_v`]).
    pub voltage: Option<VoltageLimit>,
    /// Linearized bound on the total consumed charge (the landing reserve), Ah.
    pub charge_limit_ah: Option<f64>,
}

/// The terminal-voltage constraint `V_B ≥ V_cutoff` as each SCP subproblem sees it.
///
/// Around the current profile, per interval k, `V_B ≈ V̄_k − R_eff (I_k(b) − Ī_k)` with
/// `I_k(b) − Ī_k ≈ ∂I/∂b · (b̂_k − b̄̂_k)` (b̂ = interval mean of b), i.e. the Thévenin
/// pack's response to a slow current change (R_eff = R_0 + R_s + R_l, paper eq. 2–4);
/// the drift of V_OC with the SoC is left to the trust region and the simulation's
/// acceptance test. The row is elastic (a penalized slack keeps every subproblem
/// feasible): infeasibility is judged only by the simulation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VoltageLimit {
    /// Pack cut-off voltage, V.
    pub v_cutoff_v: f64,
    /// Effective pack resistance for slow current changes, Ω.
    pub r_eff_ohm: f64,
    /// Rows are added only where the simulated V_B is within this of the cut-off, V.
    pub active_band_v: f64,
    /// Margin kept above the cut-off in the subproblem, V.
    pub margin_v: f64,
}

impl Default for ScpOptions {
    fn default() -> Self {
        Self {
            max_iterations: 40,
            initial_trust_fraction: 0.25,
            min_trust_fraction: 1e-6,
            rel_tol: 1e-4,
            deadline_s: None,
            initial: None,
            voltage: None,
            charge_limit_ah: None,
        }
    }
}

/// Why the SCP stopped with a converged profile.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ConvergenceReason {
    /// Accepted step with relative charge change below `rel_tol`.
    ChargeChange,
    /// The convex model predicts no further decrease.
    ModelStationary,
    /// The trust region collapsed.
    TrustRegion,
}

/// Outcome of [`min_charge_scp`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ScpStatus {
    /// Converged to a simulation-feasible profile.
    Converged(ConvergenceReason),
    /// Iteration limit reached; the best feasible profile so far is returned.
    MaxIterations,
    /// No simulation-feasible profile was found; the returned profile has the highest
    /// minimum terminal voltage found.
    InfeasibleSimulation,
}

/// One line of the SCP log.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScpIteration {
    /// Iteration number (1-based).
    pub iteration: usize,
    /// Simulated charge of the candidate, Ah.
    pub charge_ah: f64,
    /// Convex-model charge of the candidate, Ah.
    pub model_charge_ah: f64,
    /// Trust radius δ used, m²/s².
    pub trust_radius: f64,
    /// Whether the candidate was accepted.
    pub accepted: bool,
    /// Whether the candidate satisfies the simulation's constraints.
    pub feasible: bool,
    /// Candidate's minimum terminal voltage, V.
    pub v_b_min_v: f64,
    /// Actual / predicted charge decrease.
    pub ratio: f64,
}

/// Result of [`min_charge_scp`].
#[derive(Debug, Clone, PartialEq)]
pub struct ScpResult {
    /// The final (accepted) profile.
    pub profile: SpeedProfile,
    /// Its simulation.
    pub eval: ChargeEval,
    /// Simulated charge of the starting profile, Ah.
    pub initial_charge_ah: f64,
    /// How the SCP ended.
    pub status: ScpStatus,
    /// Iteration log.
    pub log: Vec<ScpIteration>,
}

/// Convex local current model coefficients (α_k, β_k) per interval (see module docs).
fn current_model(prof: &SpeedProfile, eval: &ChargeEval) -> Vec<(f64, f64)> {
    prof.interval_speeds_mps()
        .iter()
        .zip(
            eval.interval_current_a
                .iter()
                .zip(&eval.interval_dcurrent_db),
        )
        .map(|(&v, (&i, &di))| {
            let v = v.max(1e-6);
            let b = v * v;
            let beta = (2.0 / 3.0) * di / v;
            if beta <= 0.0 {
                (i.max(0.0), 0.0)
            } else {
                let alpha = i - (2.0 / 3.0) * b * di;
                if alpha >= 0.0 {
                    (alpha, beta)
                } else {
                    (0.0, i.max(0.0) / (b * v))
                }
            }
        })
        .collect()
}

/// Model charge (A·s) of profile `b` with coefficients `coef` on interval lengths `ds`.
fn model_charge_as(prof: &SpeedProfile, coef: &[(f64, f64)], ds: &[f64]) -> f64 {
    let dt = prof.interval_times_s();
    coef.iter()
        .enumerate()
        .map(|(k, &(al, be))| al * dt[k] + be * ds[k] * 0.5 * (prof.b[k] + prof.b[k + 1]))
        .sum()
}

fn check_eval(eval: &ChargeEval, n_int: usize) -> Result<(), ProfileError> {
    let n_v = eval.interval_v_b_min_v.len();
    if eval.interval_current_a.len() != n_int
        || eval.interval_dcurrent_db.len() != n_int
        || (n_v != 0 && n_v != n_int)
    {
        return Err(ProfileError::InvalidParams(format!(
            "charge model returned {} currents and {} derivatives for {n_int} intervals",
            eval.interval_current_a.len(),
            eval.interval_dcurrent_db.len()
        )));
    }
    let finite = eval.charge_ah.is_finite()
        && eval.interval_current_a.iter().all(|x| x.is_finite())
        && eval.interval_dcurrent_db.iter().all(|x| x.is_finite())
        && eval.interval_v_b_min_v.iter().all(|x| x.is_finite());
    if !finite {
        return Err(ProfileError::InvalidParams(
            "charge model returned non-finite values".into(),
        ));
    }
    Ok(())
}

/// Adds the elastic voltage rows and the charge bound of `options` to subproblem `k`:
/// each row gets a slack σ ≥ 0 with a penalty that makes one volt (or one per cent of
/// the charge) of violation cost as much as the whole charge.
#[allow(clippy::too_many_arguments)]
fn add_elastic_limits(
    k: &mut KinematicSocp,
    options: &ScpOptions,
    eval: &ChargeEval,
    cur: &SpeedProfile,
    charge_row: Vec<(usize, f64)>,
    q_model_cur_as: f64,
    q_scale: f64,
) {
    use super::socp::RowTag;
    use super::ConstraintKind;
    if let Some(vl) = options.voltage {
        if !eval.interval_v_b_min_v.is_empty() {
            for (j, &vmin) in eval.interval_v_b_min_v.iter().enumerate() {
                if vmin > vl.v_cutoff_v + vl.active_band_v {
                    continue;
                }
                // V̄ − R ∂I/∂b (b̂ − b̄̂) + σ ≥ V_cut + margin, b̂ = (b_j + b_{j+1})/2.
                let g = vl.r_eff_ohm * eval.interval_dcurrent_db[j] * 0.5;
                let bbar = 0.5 * (cur.b[j] + cur.b[j + 1]);
                let sl = k.problem.add_vars(1);
                k.problem.add_objective(sl, q_scale);
                k.problem.add_nonneg(
                    (&[(sl, 1.0)], 0.0),
                    RowTag::at(ConstraintKind::Custom("voltage slack"), j),
                );
                let (b0, b1) = (k.b(j), k.b(j + 1));
                k.problem.add_nonneg(
                    (
                        &[(b0, -g), (b1, -g), (sl, 1.0)],
                        vmin + 2.0 * g * bbar - vl.v_cutoff_v - vl.margin_v,
                    ),
                    RowTag::at(ConstraintKind::Custom("battery voltage"), j),
                );
            }
        }
    }
    if let Some(qmax) = options.charge_limit_ah {
        // Q_sim + (Q_model(b, d) − Q_model(b̄)) − σ ≤ Q_max.
        let sl = k.problem.add_vars(1);
        k.problem.add_objective(sl, 100.0);
        k.problem.add_nonneg(
            (&[(sl, 1.0)], 0.0),
            RowTag::global(ConstraintKind::Custom("reserve slack")),
        );
        let mut row = charge_row;
        row.push((sl, -1.0));
        let _ = q_scale;
        k.problem.add_le(
            &row,
            qmax * 3600.0 - eval.charge_ah * 3600.0 + q_model_cur_as,
            RowTag::global(ConstraintKind::Custom("landing reserve")),
        );
    }
}

/// Minimum-charge speed profile by trust-region SCP (see the module docs). `charge_model`
/// is the caller's full nonlinear simulation (flatness + rotor + electrical model) of a
/// profile; all reported numbers come from it.
pub fn min_charge_scp(
    path: &PathGrid,
    params: &ProfileParams,
    options: &ScpOptions,
    charge_model: &dyn Fn(&SpeedProfile) -> Result<ChargeEval, ProfileError>,
) -> Result<ScpResult, ProfileError> {
    let positive = |x: f64| x.is_finite() && x > 0.0;
    let ok = options.max_iterations > 0
        && positive(options.initial_trust_fraction)
        && positive(options.rel_tol)
        && positive(options.min_trust_fraction);
    if !ok {
        return Err(ProfileError::InvalidParams(format!(
            "SCP options {options:?}"
        )));
    }
    let mut cur = match &options.initial {
        Some(p) => p.clone(),
        None => time_optimal(path, params)?,
    };
    if let Some(t) = options.deadline_s {
        // A start that misses the deadline is replaced by the time-optimal profile under
        // the deadline; if even that is impossible the SOCP says so (Infeasible, Deadline).
        if cur.total_time_s > t {
            let mut k = KinematicSocp::new(path, params)?;
            k.add_deadline(t)?;
            k.add_time_objective(1.0);
            cur = k.solve(&params.solver)?.0;
        }
    }
    let n_int = path.s_m.len() - 1;
    let mut eval = charge_model(&cur)?;
    check_eval(&eval, n_int)?;
    let initial_charge_ah = eval.charge_ah;
    let b_scale = cur.b.iter().copied().fold(0.0, f64::max).max(1e-6);
    let mut delta = options.initial_trust_fraction * b_scale;
    let min_delta = options.min_trust_fraction * b_scale;
    let mut log = Vec::new();
    let mut status = ScpStatus::MaxIterations;

    for it in 1..=options.max_iterations {
        let coef = current_model(&cur, &eval);
        let mut k = KinematicSocp::new(path, params)?;
        let ds = k.interval_ds_m.clone();
        let mut charge_row = Vec::with_capacity(3 * n_int);
        for (j, &(al, be)) in coef.iter().enumerate() {
            let (d, b0, b1) = (k.d(j), k.b(j), k.b(j + 1));
            k.problem.add_objective(d, al * 2.0 * ds[j]);
            k.problem.add_objective(b0, be * 0.5 * ds[j]);
            k.problem.add_objective(b1, be * 0.5 * ds[j]);
            charge_row.extend([
                (d, al * 2.0 * ds[j]),
                (b0, be * 0.5 * ds[j]),
                (b1, be * 0.5 * ds[j]),
            ]);
        }
        let q_model_cur_as = model_charge_as(&cur, &coef, &ds);
        let q_scale = q_model_cur_as.abs().max(1.0);
        add_elastic_limits(
            &mut k,
            options,
            &eval,
            &cur,
            charge_row,
            q_model_cur_as,
            q_scale,
        );
        if let Some(t) = options.deadline_s {
            k.add_deadline(t)?;
        }
        k.add_trust_region(&cur.b, delta);
        let (cand, _sol) = k.solve(&params.solver)?;
        let q_model_cur = q_model_cur_as / 3600.0;
        let q_model_cand = model_charge_as(&cand, &coef, &ds) / 3600.0;
        let predicted = q_model_cur - q_model_cand;
        if eval.feasible && predicted <= 1e-2 * options.rel_tol * eval.charge_ah.abs() {
            status = ScpStatus::Converged(ConvergenceReason::ModelStationary);
            break;
        }
        let ev = charge_model(&cand)?;
        check_eval(&ev, n_int)?;
        let accepted = if eval.feasible {
            ev.feasible && ev.charge_ah < eval.charge_ah
        } else {
            ev.feasible || ev.violation < eval.violation
        };
        let actual = eval.charge_ah - ev.charge_ah;
        let ratio = if predicted > 0.0 {
            actual / predicted
        } else {
            f64::NAN
        };
        log.push(ScpIteration {
            iteration: it,
            charge_ah: ev.charge_ah,
            model_charge_ah: q_model_cand,
            trust_radius: delta,
            accepted,
            feasible: ev.feasible,
            v_b_min_v: ev.v_b_min_v,
            ratio,
        });
        if accepted {
            let rel = actual.abs() / eval.charge_ah.abs().max(1e-300);
            let step = cand
                .b
                .iter()
                .zip(&cur.b)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f64::max);
            let was_feasible = eval.feasible;
            cur = cand;
            eval = ev;
            if ratio > 0.75 && step >= 0.99 * delta {
                delta *= 2.0;
            } else if ratio < 0.25 {
                delta *= 0.5;
            }
            if was_feasible && eval.feasible && rel < options.rel_tol {
                status = ScpStatus::Converged(ConvergenceReason::ChargeChange);
                break;
            }
        } else {
            delta *= 0.5;
        }
        if delta < min_delta {
            status = ScpStatus::Converged(ConvergenceReason::TrustRegion);
            break;
        }
    }
    if !eval.feasible {
        status = ScpStatus::InfeasibleSimulation;
    }
    Ok(ScpResult {
        profile: cur,
        eval,
        initial_charge_ah,
        status,
        log,
    })
}
