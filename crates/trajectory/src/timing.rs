//! Time allocation: trapezoidal rest-to-rest timing, per-segment and per-move allocation,
//! and the fit of segment times to the speed and acceleration limits.

use super::eval::FALLING;
use super::*;

/// Initial time allocation with a uniform speed limit: see
/// [`allocate_times_per_segment`].
pub fn allocate_times(
    waypoints: &[[f64; 3]],
    v_max_mps: f64,
    a_max_mps2: f64,
) -> Result<Vec<f64>, TrajectoryError> {
    check_limit("v_max_mps", v_max_mps)?;
    let n = waypoints.len().saturating_sub(1);
    allocate_times_per_segment(waypoints, &vec![v_max_mps; n], a_max_mps2)
}

/// Trapezoid velocity-profile time of a rest-to-rest move of `d_m` metres.
pub(super) fn trapezoid_time_s(d_m: f64, v_max_mps: f64, a_max_mps2: f64) -> f64 {
    if d_m >= v_max_mps * v_max_mps / a_max_mps2 {
        d_m / v_max_mps + v_max_mps / a_max_mps2
    } else {
        2.0 * (d_m / a_max_mps2).sqrt()
    }
}

/// Validates an allocation request (waypoints, one positive speed cap per segment, a
/// positive acceleration) and returns the number of segments.
pub(super) fn check_allocation(
    waypoints: &[[f64; 3]],
    v_max_mps: &[f64],
    a_max_mps2: f64,
) -> Result<usize, TrajectoryError> {
    check_waypoints(waypoints)?;
    let n = waypoints.len() - 1;
    if v_max_mps.len() != n {
        return Err(TrajectoryError::LengthMismatch {
            expected: n,
            got: v_max_mps.len(),
        });
    }
    check_limit("a_max_mps2", a_max_mps2)?;
    for &v in v_max_mps {
        check_limit("v_max_mps", v)?;
    }
    Ok(n)
}

/// Initial segment times for [`min_snap`]: per segment the time of a
/// rest-to-rest trapezoidal (or, for short segments, triangular) velocity
/// profile over the straight-line distance with that segment's speed limit
/// `v_max_mps[i]` and the acceleration limit, multiplied by
/// [`TIME_ALLOCATION_FACTOR`] (1.5), since minimum-snap polynomials peak
/// above the trapezoid's cruise speed. Refine with [`fit_to_limits`].
pub fn allocate_times_per_segment(
    waypoints: &[[f64; 3]],
    v_max_mps: &[f64],
    a_max_mps2: f64,
) -> Result<Vec<f64>, TrajectoryError> {
    check_allocation(waypoints, v_max_mps, a_max_mps2)?;
    Ok(waypoints
        .windows(2)
        .zip(v_max_mps)
        .map(|(w, &v)| {
            let d = norm([w[1][0] - w[0][0], w[1][1] - w[0][1], w[1][2] - w[0][2]]);
            TIME_ALLOCATION_FACTOR * trapezoid_time_s(d, v, a_max_mps2)
        })
        .collect())
}

/// Time of a straight stretch of `d_m` entered at `u0_mps` and left at `u1_mps`, with
/// cruise cap `v_cap_mps` and acceleration `a_mps2` (accelerate, cruise, decelerate; the
/// entry and exit speeds must be reachable from each other: |u1² − u0²| ≤ 2·a·d).
pub(super) fn stretch_time_s(
    d_m: f64,
    u0_mps: f64,
    u1_mps: f64,
    v_cap_mps: f64,
    a_mps2: f64,
) -> f64 {
    let peak = v_cap_mps.min(((u0_mps * u0_mps + u1_mps * u1_mps) / 2.0 + a_mps2 * d_m).sqrt());
    let ramps_m = (2.0 * peak * peak - u0_mps * u0_mps - u1_mps * u1_mps) / (2.0 * a_mps2);
    (peak - u0_mps) / a_mps2 + (peak - u1_mps) / a_mps2 + (d_m - ramps_m).max(0.0) / peak
}

/// Initial segment times for [`min_snap`] through the waypoints of one rest-to-rest
/// move: the waypoint arrival times of a single trapezoidal speed profile along the
/// polyline, from rest at the first waypoint to rest at the last, capped per segment by
/// `v_max_mps[i]` (at a waypoint, by the lower of its two segments' caps, the speeds
/// reachable with `a_max_mps2` found by a forward and a backward pass). Unlike
/// [`allocate_times_per_segment`], which brings each segment to rest, the inner waypoints
/// are passed at speed, so a long leg split into pieces is flown as one leg. The times
/// are not inflated: [`fit_to_limits`] scales them to the limits.
pub fn allocate_times_along_move(
    waypoints: &[[f64; 3]],
    v_max_mps: &[f64],
    a_max_mps2: f64,
) -> Result<Vec<f64>, TrajectoryError> {
    let n = check_allocation(waypoints, v_max_mps, a_max_mps2)?;
    let d: Vec<f64> = waypoints
        .windows(2)
        .map(|w| norm([w[1][0] - w[0][0], w[1][1] - w[0][1], w[1][2] - w[0][2]]))
        .collect();
    // Speed at each waypoint: rest at the ends, the lower neighbouring cap inside, then
    // what the acceleration allows from either end.
    let mut u = vec![0.0; n + 1];
    for i in 1..n {
        u[i] = v_max_mps[i - 1].min(v_max_mps[i]);
    }
    for i in 1..=n {
        u[i] = u[i].min((u[i - 1] * u[i - 1] + 2.0 * a_max_mps2 * d[i - 1]).sqrt());
    }
    for i in (0..n).rev() {
        u[i] = u[i].min((u[i + 1] * u[i + 1] + 2.0 * a_max_mps2 * d[i]).sqrt());
    }
    Ok((0..n)
        .map(|i| stretch_time_s(d[i], u[i], u[i + 1], v_max_mps[i], a_max_mps2))
        .collect())
}

/// Options for [`fit_to_limits`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitOptions {
    /// Per-segment rebalancing iterations (default 8).
    pub max_iterations: usize,
    /// Samples per segment (uniform in τ, endpoints included) used to
    /// measure the maximum speed and acceleration (default 64).
    pub samples_per_segment: usize,
}

impl Default for FitOptions {
    fn default() -> Self {
        FitOptions {
            max_iterations: 8,
            samples_per_segment: 64,
        }
    }
}

/// Result of [`fit_to_limits`].
#[derive(Debug, Clone)]
pub struct FittedTrajectory {
    /// The fitted minimum-snap trajectory.
    pub trajectory: Trajectory,
    /// Its segment times, s.
    pub segment_times_s: Vec<f64>,
    /// Largest sampled `max(‖v‖/v_max_i, sqrt(‖a‖/a_max))` over segments
    /// (≤ 1 up to rounding).
    pub max_ratio: f64,
}

/// Per-segment limit ratio `r_i = max over samples of max(‖v‖/v_max_i,
/// sqrt(‖a‖/a_max))`: scaling segment time by `r_i` would make it tight.
pub(super) fn limit_ratios(
    traj: &Trajectory,
    v_max_mps: &[f64],
    a_max_mps2: f64,
    samples: usize,
) -> Vec<f64> {
    let n = samples.max(2);
    // Derivative polynomials of one expansion, per axis: v(x)·T = Σ dv[n] xⁿ,
    // a(x)·T² = Σ da[n] xⁿ.
    let derivs = |cs: &[[f64; N_COEFFS]; 3]| {
        let mut dv = [[0.0; N_COEFFS - 1]; 3];
        let mut da = [[0.0; N_COEFFS - 2]; 3];
        for k in 0..3 {
            for i in 0..N_COEFFS - 1 {
                dv[k][i] = FALLING[1][i + 1] * cs[k][i + 1];
            }
            for i in 0..N_COEFFS - 2 {
                da[k][i] = FALLING[2][i + 2] * cs[k][i + 2];
            }
        }
        (dv, da)
    };
    // Sample points τ_k = k/(n − 1), expanded about the nearer end as `eval` does:
    // x = τ for τ ≤ ½ (the first `split` samples), x = τ − 1 after.
    let taus: Vec<f64> = (0..n).map(|k| k as f64 / (n - 1) as f64).collect();
    let split = taus.partition_point(|&t| t <= 0.5);
    let xs: Vec<f64> = taus
        .iter()
        .map(|&t| if t <= 0.5 { t } else { t - 1.0 })
        .collect();
    let mut sv = vec![0.0; n];
    let mut sa = vec![0.0; n];
    (0..traj.segments.len())
        .map(|i| {
            let seg = &traj.segments[i];
            let inv_t = 1.0 / seg.duration_s;
            sv.fill(0.0);
            sa.fill(0.0);
            // Σ over axes of (T·v)² and (T²·a)², sample by sample (a loop the compiler
            // can vectorize over samples).
            for (range, (dv, da)) in [
                (0..split, derivs(&seg.coeffs)),
                (split..n, derivs(&seg.coeffs_end)),
            ] {
                for ax in 0..3 {
                    let p = &dv[ax];
                    let q = &da[ax];
                    for ((v2, a2), &x) in sv[range.clone()]
                        .iter_mut()
                        .zip(sa[range.clone()].iter_mut())
                        .zip(&xs[range.clone()])
                    {
                        let v = (((((p[6] * x + p[5]) * x + p[4]) * x + p[3]) * x + p[2]) * x
                            + p[1])
                            * x
                            + p[0];
                        let a = ((((q[5] * x + q[4]) * x + q[3]) * x + q[2]) * x + q[1]) * x + q[0];
                        *v2 += v * v;
                        *a2 += a * a;
                    }
                }
            }
            // max ‖v‖ and max ‖a‖ first (sqrt and scaling by a positive constant are
            // monotone, so the ratio is the same as the maximum of the per-sample
            // ratios).
            let v2 = sv.iter().copied().fold(0.0, f64::max);
            let a2 = sa.iter().copied().fold(0.0, f64::max);
            let v_max = v2.sqrt() * inv_t;
            let a_max = a2.sqrt() * (inv_t * inv_t);
            (v_max / v_max_mps[i]).max((a_max / a_max_mps2).sqrt())
        })
        .collect()
}

/// Re-times a minimum-snap trajectory so that its sampled speed stays within
/// the per-segment limits `v_max_mps[i]` and its acceleration within
/// `a_max_mps2`, starting from `initial_times_s` (e.g. [`allocate_times`]).
///
/// Iteration: compute the per-segment ratio `r_i = max(‖v‖/v_max_i,
/// sqrt(‖a‖/a_max))` on samples and rescale each segment time by
/// `clamp(r_i, 0.5, 2)^0.7` (damped, both directions: violated segments are
/// stretched, slack ones shrunk), for `max_iterations` rounds. After every
/// round the candidate is made feasible exactly by a *uniform* time scaling
/// by `max_i r_i` — scaling all times by `c` maps the min-snap solution to
/// `p(t/c)` (speeds `/c`, accelerations `/c²`), so this is exact on the
/// samples — and the feasible candidate with the shortest total time is
/// returned. Limits are guaranteed only on the samples.
pub fn fit_to_limits(
    waypoints: &[[f64; 3]],
    initial_times_s: &[f64],
    v_max_mps: &[f64],
    a_max_mps2: f64,
    options: &FitOptions,
) -> Result<FittedTrajectory, TrajectoryError> {
    let (trajectory, segment_times_s) =
        fit_to_limits_trajectory(waypoints, initial_times_s, v_max_mps, a_max_mps2, options)?;
    let r = limit_ratios(
        &trajectory,
        v_max_mps,
        a_max_mps2,
        options.samples_per_segment,
    );
    let max_ratio = r.into_iter().fold(0.0, f64::max);
    Ok(FittedTrajectory {
        trajectory,
        segment_times_s,
        max_ratio,
    })
}

/// [`fit_to_limits`] without the final sampling of the fitted trajectory's limit ratio
/// (its `max_ratio`): the same trajectory and segment times, with the same refusals, for
/// callers that use only those (the planner's `Plan::build`, on `check`'s critical path).
pub fn fit_to_limits_trajectory(
    waypoints: &[[f64; 3]],
    initial_times_s: &[f64],
    v_max_mps: &[f64],
    a_max_mps2: f64,
    options: &FitOptions,
) -> Result<(Trajectory, Vec<f64>), TrajectoryError> {
    check_waypoints(waypoints)?;
    let n = waypoints.len() - 1;
    check_times(n, initial_times_s)?;
    if v_max_mps.len() != n {
        return Err(TrajectoryError::LengthMismatch {
            expected: n,
            got: v_max_mps.len(),
        });
    }
    check_limit("a_max_mps2", a_max_mps2)?;
    for &v in v_max_mps {
        check_limit("v_max_mps", v)?;
    }
    let mut times = initial_times_s.to_vec();
    let mut best: Option<(f64, Vec<f64>)> = None;
    for iter in 0..=options.max_iterations {
        let traj = min_snap(waypoints, &times)?;
        let r = limit_ratios(&traj, v_max_mps, a_max_mps2, options.samples_per_segment);
        let r_max = r.iter().copied().fold(0.0, f64::max);
        if !(r_max.is_finite() && r_max > 0.0) {
            return Err(TrajectoryError::SingularSystem);
        }
        let total = traj.duration() * r_max;
        if best.as_ref().is_none_or(|(bt, _)| total < *bt) {
            best = Some((total, times.iter().map(|t| t * r_max).collect()));
        }
        if iter == options.max_iterations {
            break;
        }
        for (t, ri) in times.iter_mut().zip(&r) {
            *t *= ri.clamp(0.5, 2.0).powf(0.7);
        }
    }
    let times = best.map(|(_, t)| t).unwrap_or(times);
    let trajectory = min_snap(waypoints, &times)?;
    Ok((trajectory, times))
}
