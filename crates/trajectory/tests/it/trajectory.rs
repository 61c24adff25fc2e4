//! Tests of the minimum-snap trajectory module against closed forms.

// Index loops over axes and derivative orders read like the maths.
#![allow(clippy::needless_range_loop)]

use proptest::prelude::*;
use sortie_trajectory::{
    allocate_times, allocate_times_per_segment, fit_to_limits, min_snap, FitOptions, Path,
    PathGrid, State, Trajectory, TrajectoryError,
};

fn norm(x: [f64; 3]) -> f64 {
    (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt()
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn derivs(st: &State) -> [[f64; 3]; 5] {
    [st.p, st.v, st.a, st.j, st.s]
}

/// A random-ish 6-waypoint 3-D mission with uneven segment times.
fn mission6() -> (Vec<[f64; 3]>, Vec<f64>) {
    let wps = vec![
        [0.0, 0.0, 0.0],
        [12.0, 3.0, 5.0],
        [15.0, -8.0, 12.0],
        [-4.0, -20.0, 9.0],
        [-10.0, 6.0, 30.0],
        [2.0, 14.0, 10.0],
    ];
    let times = vec![4.0, 1.7, 9.5, 3.2, 6.1];
    (wps, times)
}

/// ∫‖p⁽⁴⁾‖² dt by 8-point Gauss–Legendre on 16 sub-intervals per segment
/// (independent of `Trajectory::snap_cost`; snap² is degree 6 in t, so this
/// is exact up to rounding).
fn snap_cost_quadrature(traj: &Trajectory) -> f64 {
    const X: [f64; 4] = [
        0.183_434_642_495_649_8,
        0.525_532_409_916_329,
        0.796_666_477_413_626_7,
        0.960_289_856_497_536_3,
    ];
    const W: [f64; 4] = [
        0.362_683_783_378_362,
        0.313_706_645_877_887_3,
        0.222_381_034_453_374_5,
        0.101_228_536_290_376_3,
    ];
    let knots = traj.waypoint_times_s();
    let mut j = 0.0;
    for w in knots.windows(2) {
        let n_sub = 16;
        let h = (w[1] - w[0]) / n_sub as f64;
        for k in 0..n_sub {
            let mid = w[0] + h * (k as f64 + 0.5);
            for (x, wt) in X.iter().zip(W) {
                for sign in [-1.0, 1.0] {
                    let s = traj.eval(mid + sign * 0.5 * h * x).s;
                    j += wt * 0.5 * h * (s[0] * s[0] + s[1] * s[1] + s[2] * s[2]);
                }
            }
        }
    }
    j
}

#[test]
fn two_waypoints_match_closed_form_rest_to_rest() {
    let p0 = [1.5, -2.0, 30.0];
    let p1 = [-40.0, 25.0, 12.0];
    for &t_seg in &[0.5, 3.7, 100.0] {
        let traj = min_snap(&[p0, p1], &[t_seg]).expect("solves");
        assert_eq!(traj.duration(), t_seg);
        let dp = sub(p1, p0);
        let dist = norm(dp);
        for k in 0..=200 {
            let tau = k as f64 / 200.0;
            let st = traj.eval(tau * t_seg);
            // f(τ) = 35τ⁴ − 84τ⁵ + 70τ⁶ − 20τ⁷ and its τ-derivatives.
            let f = [
                35.0 * tau.powi(4) - 84.0 * tau.powi(5) + 70.0 * tau.powi(6) - 20.0 * tau.powi(7),
                140.0 * tau.powi(3) - 420.0 * tau.powi(4) + 420.0 * tau.powi(5)
                    - 140.0 * tau.powi(6),
                420.0 * tau.powi(2) - 1680.0 * tau.powi(3) + 2100.0 * tau.powi(4)
                    - 840.0 * tau.powi(5),
                840.0 * tau - 5040.0 * tau.powi(2) + 8400.0 * tau.powi(3) - 4200.0 * tau.powi(4),
                840.0 - 10080.0 * tau + 25200.0 * tau.powi(2) - 16800.0 * tau.powi(3),
            ];
            let got = derivs(&st);
            for (order, g) in got.iter().enumerate() {
                let tn = t_seg.powi(order as i32);
                // scale of the order-th derivative: |Δp| · 840 / Tⁿ
                let scale = dist * 840.0 / tn;
                for ax in 0..3 {
                    let expect = if order == 0 {
                        p0[ax] + dp[ax] * f[0]
                    } else {
                        dp[ax] * f[order] / tn
                    };
                    assert!(
                        (g[ax] - expect).abs() <= 1e-9 * scale,
                        "T={t_seg} τ={tau} order {order} axis {ax}: {} vs {expect}",
                        g[ax]
                    );
                }
            }
        }
    }
}

fn check_continuity(wps: &[[f64; 3]], times: &[f64], tol: f64) {
    let traj = min_snap(wps, times).expect("solves");
    for w in 1..wps.len() - 1 {
        let (l, r) = traj.eval_at_waypoint_sides(w).expect("inner");
        let (dl, dr) = (derivs(&l), derivs(&r));
        // Scale of each derivative: its largest magnitude over the two
        // adjacent segments (sampled).
        let knots = traj.waypoint_times_s();
        let mut seg_scale = [1e-300_f64; 5];
        for k in 0..=64 {
            let t = knots[w - 1] + (knots[w + 1] - knots[w - 1]) * k as f64 / 64.0;
            for (sc, d) in seg_scale.iter_mut().zip(derivs(&traj.eval(t))) {
                *sc = sc.max(norm(d));
            }
        }
        for order in 0..5 {
            let scale = seg_scale[order].max(norm(dl[order])).max(norm(dr[order]));
            let gap = norm(sub(dl[order], dr[order]));
            assert!(
                gap <= tol * scale,
                "waypoint {w} order {order}: gap {gap:e} scale {scale:e}"
            );
        }
        // Waypoint passed exactly.
        let scale = norm(wps[w]).max(1.0);
        assert!(norm(sub(l.p, wps[w])) <= 1e-12 * scale);
        assert!(norm(sub(r.p, wps[w])) <= 1e-12 * scale);
    }
}

#[test]
fn continuity_up_to_snap_at_inner_waypoints() {
    let (wps, times) = mission6();
    check_continuity(&wps, &times, 1e-9);
}

#[test]
fn continuity_with_extreme_segment_times() {
    let (wps, _) = mission6();
    check_continuity(&wps, &[0.5, 100.0, 0.5, 60.0, 2.0], 1e-9);
    check_continuity(&wps, &[100.0, 100.0, 100.0, 100.0, 100.0], 1e-9);
    check_continuity(&wps, &[0.5, 0.5, 0.5, 0.5, 0.5], 1e-9);
}

#[test]
fn end_conditions_are_rest() {
    let (wps, times) = mission6();
    let traj = min_snap(&wps, &times).expect("solves");
    let start = traj.eval(0.0);
    let end = traj.eval(traj.duration());
    assert_eq!(start.p, wps[0]);
    let pscale = 30.0;
    assert!(norm(sub(end.p, wps[5])) <= 1e-12 * pscale);
    for (order, st) in
        [(1, start), (2, start), (3, start)]
            .into_iter()
            .chain([(1, end), (2, end), (3, end)])
    {
        let d = derivs(&st)[order];
        let t_min: f64 = 1.7;
        let scale = pscale / t_min.powi(order as i32);
        assert!(norm(d) <= 1e-11 * scale, "order {order}: {d:?}");
    }
    // Clamping outside [0, T].
    assert_eq!(traj.eval(-5.0), start);
    assert_eq!(traj.eval(traj.duration() + 5.0), end);
}

#[test]
fn waypoints_are_passed_exactly() {
    let (wps, times) = mission6();
    let traj = min_snap(&wps, &times).expect("solves");
    for (w, &t) in wps.iter().zip(traj.waypoint_times_s()) {
        assert!(norm(sub(traj.eval(t).p, *w)) <= 1e-12 * 30.0);
    }
    assert_eq!(traj.segment_index(0.0), 0);
    assert_eq!(traj.segment_index(4.0), 1);
    assert_eq!(traj.segment_index(3.999), 0);
    assert_eq!(traj.segment_index(1e9), 4);
    assert_eq!(traj.segment_index(-1.0), 0);
}

#[test]
fn snap_cost_matches_quadrature() {
    let (wps, times) = mission6();
    let traj = min_snap(&wps, &times).expect("solves");
    let jq = snap_cost_quadrature(&traj);
    let ja = traj.snap_cost();
    assert!((jq - ja).abs() <= 1e-9 * ja, "{jq} vs {ja}");
}

#[test]
fn optimum_is_not_beaten_by_perturbed_derivatives() {
    let (wps, times) = mission6();
    let traj = min_snap(&wps, &times).expect("solves");
    let j_opt = snap_cost_quadrature(&traj);
    // Extract the optimal waypoint derivatives.
    let knots = traj.waypoint_times_s().to_vec();
    let base: Vec<[[f64; 4]; 3]> = knots
        .iter()
        .map(|&t| {
            let st = traj.eval(t);
            let mut d = [[0.0; 4]; 3];
            for ax in 0..3 {
                d[ax] = [st.p[ax], st.v[ax], st.a[ax], st.j[ax]];
            }
            d
        })
        .collect();
    // Rebuilding from them reproduces the optimum.
    let rebuilt = Trajectory::from_waypoint_derivatives(&base, &times).expect("valid");
    assert!((snap_cost_quadrature(&rebuilt) - j_opt).abs() <= 1e-9 * j_opt);
    // Deterministic pseudo-random perturbations of the free derivatives.
    let mut seed: u64 = 0x2545_f491_4f6c_dd1d;
    let mut rnd = || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    for trial in 0..200 {
        let eps = [1e-4, 1e-2, 1.0][trial % 3];
        let mut d = base.clone();
        for w in 1..d.len() - 1 {
            for ax in 0..3 {
                for order in 1..4 {
                    if trial % 7 == 0 && !(w == 2 && ax == 1 && order == 2) {
                        continue; // single-coordinate perturbation
                    }
                    d[w][ax][order] += eps * rnd();
                }
            }
        }
        let pert = Trajectory::from_waypoint_derivatives(&d, &times).expect("valid");
        let j = snap_cost_quadrature(&pert);
        assert!(
            j >= j_opt * (1.0 - 1e-12),
            "trial {trial}: perturbed {j} < optimum {j_opt}"
        );
    }
}

#[test]
fn time_scaling_is_exact() {
    // Uniform scaling of all segment times by c gives p(t/c).
    let (wps, times) = mission6();
    let c = 2.5;
    let a = min_snap(&wps, &times).expect("solves");
    let scaled: Vec<f64> = times.iter().map(|t| t * c).collect();
    let b = min_snap(&wps, &scaled).expect("solves");
    for k in 0..100 {
        let t = a.duration() * k as f64 / 99.0;
        let (sa, sb) = (a.eval(t), b.eval(c * t));
        assert!(norm(sub(sa.p, sb.p)) <= 1e-10 * 30.0);
        assert!(norm(sub(sa.v, sb.v.map(|x| x * c))) <= 1e-10 * 30.0);
    }
}

#[test]
fn sample_covers_duration() {
    let (wps, times) = mission6();
    let traj = min_snap(&wps, &times).expect("solves");
    let dt = 0.1;
    let samples = traj.sample(dt);
    let ts = traj.sample_times_s(dt);
    assert_eq!(samples.len(), ts.len());
    assert_eq!(*ts.last().expect("non-empty"), traj.duration());
    for (st, &t) in samples.iter().zip(&ts) {
        assert_eq!(*st, traj.eval(t));
    }
}

fn check_straight_line(wps: &[[f64; 3]], times: &[f64]) {
    let traj = min_snap(wps, times).expect("solves");
    let p0 = wps[0];
    let d_vec = sub(*wps.last().expect("non-empty"), p0);
    let d = norm(d_vec);
    let u = d_vec.map(|x| x / d);
    // Precondition for "length = distance": the 1-D motion never reverses.
    for st in traj.sample(traj.duration() / 2000.0) {
        assert!(st.v[0] * u[0] + st.v[1] * u[1] + st.v[2] * u[2] >= -1e-12);
    }
    let tab = traj.arc_length_table(64);
    assert!((tab.total_m() - d).abs() <= 1e-9 * d, "{}", tab.total_m());
    assert!(tab.s_m.windows(2).all(|w| w[1] >= w[0]));
    assert!(tab.t_s.windows(2).all(|w| w[1] > w[0]));
    // Along a line, r(s) is at distance s from the start and the tangent is u.
    let path = Path::new(&traj, 64);
    for k in 0..=50 {
        let s = d * k as f64 / 50.0;
        let r = sub(path.position_m(s), p0);
        assert!((norm(r) - s).abs() <= 1e-9 * d, "s={s}: {}", norm(r));
        let pt = path.point(s);
        let cos = pt.tangent[0] * u[0] + pt.tangent[1] * u[1] + pt.tangent[2] * u[2];
        assert!((cos - 1.0).abs() <= 1e-9, "s={s}: {:?}", pt.tangent);
        assert!(norm(pt.curvature_per_m) <= 1e-9, "s={s}");
    }
}

#[test]
fn arc_length_of_straight_line_is_distance() {
    check_straight_line(&[[1.0, 2.0, 3.0], [4.0, 6.0, 15.0]], &[3.0]);
    // Equally spaced collinear waypoints with equal times.
    let wps: Vec<[f64; 3]> = (0..6)
        .map(|k| [3.0 * k as f64, -4.0 * k as f64, 12.0 * k as f64])
        .collect();
    check_straight_line(&wps, &[2.0; 5]);
}

fn circle(radius_m: f64, n: usize) -> Vec<[f64; 3]> {
    (0..=n)
        .map(|k| {
            let th = 2.0 * std::f64::consts::PI * k as f64 / n as f64;
            [radius_m * th.cos(), radius_m * th.sin(), 5.0]
        })
        .collect()
}

#[test]
fn arc_length_and_curvature_of_circle() {
    let r = 10.0;
    let n = 72;
    let wps = circle(r, n);
    let traj = min_snap(&wps, &vec![1.0; n]).expect("solves");
    let len = traj.arc_length_table(2000).total_m();
    let circ = 2.0 * std::f64::consts::PI * r;
    assert!((len - circ).abs() <= 1e-3 * circ, "{len} vs {circ}");

    let grid = PathGrid::new(&traj, 500);
    assert_eq!(grid.s_m.len(), 500);
    assert!((grid.length_m - len).abs() <= 1e-9 * len);
    for k in 0..500 {
        let tn = norm(grid.tangent[k]);
        assert!((tn - 1.0).abs() <= 1e-12, "k={k}: |T| = {tn}");
        // curvature ⟂ tangent
        let c = grid.curvature_per_m[k];
        // (not at the rest endpoints, where κ is evaluated half a cell inside)
        let ct = c[0] * grid.tangent[k][0] + c[1] * grid.tangent[k][1] + c[2] * grid.tangent[k][2];
        if k > 0 && k < 499 {
            assert!(ct.abs() <= 1e-9 * norm(c).max(1e-3), "k={k}");
        }
        // Away from the rest points the path is very nearly the circle (with
        // equal 1 s segments the start from rest "rings" for ~10 waypoints,
        // so only the middle half is compared).
        let frac = grid.s_m[k] / grid.length_m;
        if (0.25..=0.75).contains(&frac) {
            let kappa = norm(c);
            assert!((kappa * r - 1.0).abs() <= 1e-3, "k={k}: κ={kappa}");
            let rr = grid.r_m[k];
            let rad = (rr[0] * rr[0] + rr[1] * rr[1]).sqrt();
            assert!((rad - r).abs() <= 1e-3 * r);
            // points toward the centre
            let inward = -(c[0] * rr[0] + c[1] * rr[1]) / (kappa * rad);
            assert!(inward > 0.999, "k={k}");
        }
        assert!(c.iter().all(|x| x.is_finite()));
        if k > 0 {
            assert!(grid.s_m[k] > grid.s_m[k - 1]);
            assert!(grid.t_s[k] > grid.t_s[k - 1]);
        }
    }
    // Rest endpoints: the start tangent is the limit direction, +y here.
    assert!(grid.tangent[0][1] > 0.999, "{:?}", grid.tangent[0]);
    assert!(grid.tangent[499][1] > 0.999, "{:?}", grid.tangent[499]);
}

#[test]
fn path_inverse_is_consistent() {
    let (wps, times) = mission6();
    let traj = min_snap(&wps, &times).expect("solves");
    let path = Path::new(&traj, 200);
    let tab = path.table().clone();
    let total = tab.total_m();
    for k in 0..=100 {
        let s = total * k as f64 / 100.0;
        let t = path.t_at_s(s);
        // Check s(t) with an independent fine Simpson integration.
        let n = 20_000;
        let h = t / n as f64;
        let mut acc = 0.0;
        for i in 0..=n {
            let w = if i == 0 || i == n {
                1.0
            } else if i % 2 == 1 {
                4.0
            } else {
                2.0
            };
            acc += w * norm(traj.eval(i as f64 * h).v);
        }
        let s_back = acc * h / 3.0;
        assert!((s_back - s).abs() <= 1e-7 * total, "s={s}: {s_back}");
    }
}

#[test]
fn allocate_and_fit_respect_limits() {
    let (wps, _) = mission6();
    let v_max = 6.0;
    let a_max = 3.0;
    let t0 = allocate_times(&wps, v_max, a_max).expect("valid");
    assert_eq!(t0.len(), 5);
    assert!(t0.iter().all(|t| t.is_finite() && *t > 0.0));
    let fit = fit_to_limits(&wps, &t0, &[v_max; 5], a_max, &FitOptions::default()).expect("fits");
    assert!(fit.max_ratio <= 1.0 + 1e-9);
    let mut v_peak: f64 = 0.0;
    let mut a_peak: f64 = 0.0;
    for st in fit.trajectory.sample(0.01) {
        v_peak = v_peak.max(norm(st.v));
        a_peak = a_peak.max(norm(st.a));
    }
    assert!(v_peak <= v_max * (1.0 + 1e-3), "v peak {v_peak}");
    assert!(a_peak <= a_max * (1.0 + 1e-3), "a peak {a_peak}");
    // Tight: some limit is (nearly) reached.
    assert!(v_peak >= 0.99 * v_max || a_peak >= 0.99 * a_max);
    // Not slower than uniform scaling of the initial allocation.
    let traj0 = min_snap(&wps, &t0).expect("solves");
    let mut r0: f64 = 0.0;
    for st in traj0.sample(0.01) {
        r0 = r0.max(norm(st.v) / v_max).max((norm(st.a) / a_max).sqrt());
    }
    assert!(fit.trajectory.duration() <= traj0.duration() * r0 * (1.0 + 1e-3));
}

#[test]
fn per_segment_speed_limits_are_respected() {
    let (wps, _) = mission6();
    let v_max = [8.0, 2.0, 8.0, 4.0, 8.0];
    let a_max = 4.0;
    let t0 = allocate_times_per_segment(&wps, &v_max, a_max).expect("valid");
    let fit = fit_to_limits(&wps, &t0, &v_max, a_max, &FitOptions::default()).expect("fits");
    let traj = &fit.trajectory;
    for st_t in traj.sample_times_s(0.01) {
        let st = traj.eval(st_t);
        let i = traj.segment_index(st_t);
        assert!(norm(st.v) <= v_max[i] * (1.0 + 1e-3), "t={st_t} seg {i}");
        assert!(norm(st.a) <= a_max * (1.0 + 1e-3), "t={st_t}");
    }
}

#[test]
fn errors_are_reported() {
    let p = [0.0, 0.0, 0.0];
    let q = [1.0, 0.0, 0.0];
    assert_eq!(
        min_snap(&[p], &[]).unwrap_err(),
        TrajectoryError::TooFewWaypoints { count: 1 }
    );
    assert_eq!(
        min_snap(&[p, q], &[1.0, 2.0]).unwrap_err(),
        TrajectoryError::LengthMismatch {
            expected: 1,
            got: 2
        }
    );
    assert_eq!(
        min_snap(&[p, [f64::NAN, 0.0, 0.0]], &[1.0]).unwrap_err(),
        TrajectoryError::NonFiniteWaypoint { index: 1 }
    );
    assert!(matches!(
        min_snap(&[p, q], &[0.0]).unwrap_err(),
        TrajectoryError::InvalidSegmentTime { index: 0, .. }
    ));
    assert!(matches!(
        min_snap(&[p, q, p], &[1.0, f64::INFINITY]).unwrap_err(),
        TrajectoryError::InvalidSegmentTime { index: 1, .. }
    ));
    assert_eq!(
        min_snap(&[p, q, q, p], &[1.0, 1.0, 1.0]).unwrap_err(),
        TrajectoryError::DuplicateWaypoint { index: 2 }
    );
    let msg = TrajectoryError::DuplicateWaypoint { index: 2 }.to_string();
    assert!(msg.contains('2') && msg.contains('1'), "{msg}");
    assert!(matches!(
        allocate_times(&[p, q], -1.0, 1.0).unwrap_err(),
        TrajectoryError::InvalidLimit { .. }
    ));
    assert!(matches!(
        allocate_times(&[p, q], 1.0, f64::NAN).unwrap_err(),
        TrajectoryError::InvalidLimit { .. }
    ));
}

fn waypoint_strategy() -> impl Strategy<Value = (Vec<[f64; 3]>, Vec<f64>)> {
    (2usize..12).prop_flat_map(|n| {
        (
            prop::collection::vec(prop::array::uniform3(-200.0f64..200.0), n),
            prop::collection::vec(0.5f64..100.0, n - 1),
        )
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]
    #[test]
    fn random_missions_solve_and_hit_waypoints((wps, times) in waypoint_strategy()) {
        // Skip (rare) near-coincident consecutive waypoints.
        prop_assume!(wps.windows(2).all(|w| norm(sub(w[1], w[0])) > 1e-3));
        let traj = min_snap(&wps, &times).expect("solves");
        prop_assert!((traj.duration() - times.iter().sum::<f64>()).abs() <= 1e-9 * traj.duration());
        for (w, &t) in wps.iter().zip(traj.waypoint_times_s()) {
            prop_assert!(norm(sub(traj.eval(t).p, *w)) <= 1e-9 * 200.0);
        }
        for st in traj.sample(traj.duration() / 500.0) {
            for d in derivs(&st) {
                prop_assert!(d.iter().all(|x| x.is_finite()));
            }
        }
        prop_assert!(traj.snap_cost().is_finite());
        let grid = PathGrid::new(&traj, 50);
        prop_assert!(grid.length_m.is_finite() && grid.length_m > 0.0);
        for k in 0..50 {
            prop_assert!(grid.tangent[k].iter().chain(&grid.curvature_per_m[k]).all(|x| x.is_finite()));
        }
    }
}

#[test]
fn long_mission_with_mixed_times_is_continuous() {
    // 300 waypoints on a 3-D lawnmower-ish pattern, times 0.5 s .. 100 s.
    let n = 300;
    let wps: Vec<[f64; 3]> = (0..n)
        .map(|k| {
            let x = k as f64;
            [
                30.0 * (x / 10.0).floor(),
                if (k / 10) % 2 == 0 {
                    5.0 * (x % 10.0)
                } else {
                    45.0 - 5.0 * (x % 10.0)
                },
                20.0 + 3.0 * (0.37 * x).sin(),
            ]
        })
        .collect();
    let times: Vec<f64> = (0..n - 1)
        .map(|k| [0.5, 3.0, 100.0, 1.0, 12.0][k % 5])
        .collect();
    check_continuity(&wps, &times, 1e-9);
}

#[test]
fn rest_endpoint_tangent_is_the_limit_direction() {
    let (wps, times) = mission6();
    let traj = min_snap(&wps, &times).expect("solves");
    let path = Path::new(&traj, 400);
    let total = path.length_m();
    for (s_rest, s_in) in [(0.0, 1e-4 * total), (total, total - 1e-4 * total)] {
        let t_rest = path.point(s_rest).tangent;
        let t_in = path.point(s_in).tangent;
        let cos = t_rest[0] * t_in[0] + t_rest[1] * t_in[1] + t_rest[2] * t_in[2];
        assert!(cos > 0.99, "s={s_rest}: {t_rest:?} vs {t_in:?}");
        assert!((norm(t_rest) - 1.0).abs() <= 1e-12);
    }
}

#[test]
fn translation_invariance_with_large_offsets() {
    // Far from the ENU origin the shape must not change (no cancellation
    // of absolute positions).
    let (wps, times) = mission6();
    let off = [2.0e5, -3.0e5, 1.0e3];
    let shifted: Vec<[f64; 3]> = wps
        .iter()
        .map(|w| [w[0] + off[0], w[1] + off[1], w[2] + off[2]])
        .collect();
    let a = min_snap(&wps, &times).expect("solves");
    let b = min_snap(&shifted, &times).expect("solves");
    for k in 0..=300 {
        let t = a.duration() * k as f64 / 300.0;
        let (da, db) = (derivs(&a.eval(t)), derivs(&b.eval(t)));
        let p_rel = sub(db[0], off);
        assert!(norm(sub(p_rel, da[0])) <= 1e-9 * 30.0, "t={t}");
        for order in 1..5 {
            let scale = 30.0 / 1.7_f64.powi(order as i32);
            assert!(
                norm(sub(da[order], db[order])) <= 1e-9 * scale,
                "t={t} order {order}"
            );
        }
    }
}
