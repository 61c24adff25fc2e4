//! Differential flatness against closed forms (hover, level circles) and against finite
//! differences of its own attitude (exactness of the analytic rates and accelerations).

#![allow(clippy::needless_range_loop)] // matrix-index loops read like the math

use approx::assert_relative_eq;
use sortie_dynamics::flatness::{
    flat_to_state, flat_to_state_jet, quaternion_from_rotation, rotation_from_quaternion, v3,
    wrench_from_measured, Airframe, DragModel, Environment, FlatOutput, FlatState, FlatnessError,
    Mat3, Vec3, GRAVITY_M_S2,
};

const G: f64 = GRAVITY_M_S2;

fn airframe(drag: DragModel) -> Airframe {
    Airframe::neurobem(drag)
}

fn col(r: &Mat3, j: usize) -> Vec3 {
    v3::column(r, j)
}

fn assert_vec_eq(a: Vec3, b: Vec3, eps: f64) {
    for i in 0..3 {
        assert!((a[i] - b[i]).abs() <= eps, "{a:?} vs {b:?} (component {i})");
    }
}

fn assert_orthonormal(r: &Mat3) {
    for i in 0..3 {
        for j in 0..3 {
            let d = v3::dot(col(r, i), col(r, j));
            let e = if i == j { 1.0 } else { 0.0 };
            assert!((d - e).abs() < 1e-12, "R not orthonormal: {r:?}");
        }
    }
    // right-handed
    assert_vec_eq(v3::cross(col(r, 0), col(r, 1)), col(r, 2), 1e-12);
}

#[test]
fn hover_is_level_with_weight_thrust_and_no_rates() {
    let af = airframe(DragModel::Quadratic { cd_area_m2: 0.01 });
    let yaw = 0.7;
    let s = FlatState {
        pos_m: [1.0, 2.0, 3.0],
        yaw_rad: yaw,
        ..Default::default()
    };
    let out = flat_to_state(&s, &af, &Environment::default()).expect("hover is regular");
    assert_relative_eq!(out.thrust_n, af.mass_kg * G, max_relative = 1e-14);
    assert_vec_eq(out.z_b, [0.0, 0.0, 1.0], 1e-15);
    assert_vec_eq(col(&out.rotation, 0), [yaw.cos(), yaw.sin(), 0.0], 1e-15);
    assert_vec_eq(out.body_rates_rad_s, [0.0; 3], 1e-15);
    assert_vec_eq(out.body_ang_acc_rad_s2, [0.0; 3], 1e-15);
    assert_vec_eq(out.torque_nm, [0.0; 3], 1e-15);
    let q = out.quaternion_wxyz;
    let expect = [(yaw / 2.0).cos(), 0.0, 0.0, (yaw / 2.0).sin()];
    for i in 0..4 {
        assert!((q[i] - expect[i]).abs() < 1e-15, "{q:?}");
    }
}

/// Level circle of radius r at speed v, angular rate w = v/r, centred at the origin.
fn circle(r: f64, v: f64, t: f64, yaw_follows_velocity: bool, yaw_const: f64) -> FlatState {
    let w = v / r;
    let (s, c) = (w * t).sin_cos();
    let (yaw, yaw_rate) = if yaw_follows_velocity {
        (w * t + std::f64::consts::FRAC_PI_2, w)
    } else {
        (yaw_const, 0.0)
    };
    FlatState {
        pos_m: [r * c, r * s, 2.0],
        vel_m_s: [-r * w * s, r * w * c, 0.0],
        acc_m_s2: [-r * w * w * c, -r * w * w * s, 0.0],
        jerk_m_s3: [r * w.powi(3) * s, -r * w.powi(3) * c, 0.0],
        snap_m_s4: [r * w.powi(4) * c, r * w.powi(4) * s, 0.0],
        yaw_rad: yaw,
        yaw_rate_rad_s: yaw_rate,
        yaw_acc_rad_s2: 0.0,
    }
}

fn tilt_rad(out: &FlatOutput) -> f64 {
    out.z_b[2].clamp(-1.0, 1.0).acos()
}

#[test]
fn level_circle_yaw_along_velocity() {
    let af = airframe(DragModel::None);
    let (r, v) = (3.0, 4.0);
    let w = v / r;
    for t in [0.0, 0.4, 1.3, 2.9] {
        let s = circle(r, v, t, true, 0.0);
        let out = flat_to_state(&s, &af, &Environment::default()).expect("regular");
        let centripetal = v * v / r;
        assert_relative_eq!(tilt_rad(&out).tan(), centripetal / G, max_relative = 1e-12);
        assert_relative_eq!(
            out.thrust_n,
            af.mass_kg * G.hypot(centripetal),
            max_relative = 1e-13
        );
        assert_relative_eq!(out.thrust_rate_n_s, 0.0, epsilon = 1e-12);
        // x_b horizontal, along the velocity.
        let vhat = v3::scale(s.vel_m_s, 1.0 / v);
        assert_vec_eq(col(&out.rotation, 0), vhat, 1e-13);
        // The frame turns rigidly about the vertical at w = v/r:
        // ω_body = w Rᵀ e_z (so r = w cos θ, q = w (y_b·e_z), p = 0), ‖ω‖ = v/r.
        let expect = v3::scale(v3::mat_t_vec(&out.rotation, [0.0, 0.0, 1.0]), w);
        assert_vec_eq(out.body_rates_rad_s, expect, 1e-13);
        assert_relative_eq!(v3::norm(out.body_rates_rad_s), w, max_relative = 1e-13);
        assert_relative_eq!(
            out.body_rates_rad_s[2],
            w * tilt_rad(&out).cos(),
            max_relative = 1e-13
        );
        // Steady turn: no angular acceleration, torque is the gyroscopic ω × Jω only.
        assert_vec_eq(out.body_ang_acc_rad_s2, [0.0; 3], 1e-12);
        let jw = v3::mul_elem(af.inertia_kg_m2, out.body_rates_rad_s);
        assert_vec_eq(out.torque_nm, v3::cross(out.body_rates_rad_s, jw), 1e-15);
        assert_orthonormal(&out.rotation);
    }
}

#[test]
fn level_circle_constant_yaw() {
    let af = airframe(DragModel::None);
    let (r, v) = (5.0, 6.0);
    for t in [0.0, 0.7, 2.2] {
        let s = circle(r, v, t, false, 0.4);
        let out = flat_to_state(&s, &af, &Environment::default()).expect("regular");
        let centripetal = v * v / r;
        assert_relative_eq!(tilt_rad(&out).tan(), centripetal / G, max_relative = 1e-12);
        assert_relative_eq!(
            out.thrust_n,
            af.mass_kg * G.hypot(centripetal),
            max_relative = 1e-13
        );
        // Thrust axis tilted toward the centre.
        let horizontal = [out.z_b[0], out.z_b[1], 0.0];
        let inward = v3::scale(s.pos_m, -1.0);
        assert_relative_eq!(
            v3::dot(horizontal, [inward[0], inward[1], 0.0]) / (v3::norm(horizontal) * r),
            1.0,
            max_relative = 1e-12
        );
        // Heading kept: y_b ⊥ x_c.
        assert!(v3::dot(col(&out.rotation, 1), [0.4f64.cos(), 0.4f64.sin(), 0.0]).abs() < 1e-14);
        // z_b circles the vertical at w: ż_b = w e_z × z_b, and ż_b = q x_b − p y_b.
        let w = v / r;
        let zdot = v3::scale(v3::cross([0.0, 0.0, 1.0], out.z_b), w);
        let [p, q, _] = out.body_rates_rad_s;
        let zdot_rates = v3::sub(
            v3::scale(col(&out.rotation, 0), q),
            v3::scale(col(&out.rotation, 1), p),
        );
        assert_vec_eq(zdot_rates, zdot, 1e-12);
    }
}

// ---------------------------------------------------------------------------------------
// Exactness against finite differences on a generic polynomial trajectory.

#[derive(Clone, Copy)]
struct PolyTraj {
    c: [[f64; 7]; 3],
    yaw: [f64; 4],
}

impl PolyTraj {
    fn eval(c: &[f64], t: f64, k: usize) -> f64 {
        // k-th derivative of Σ c_i t^i.
        let mut s = 0.0;
        for (i, ci) in c.iter().enumerate().skip(k) {
            let mut f = 1.0;
            for m in 0..k {
                f *= (i - m) as f64;
            }
            s += ci * f * t.powi((i - k) as i32);
        }
        s
    }
    fn state(&self, t: f64) -> FlatState {
        let d = |k: usize| -> Vec3 { std::array::from_fn(|ax| Self::eval(&self.c[ax], t, k)) };
        FlatState {
            pos_m: d(0),
            vel_m_s: d(1),
            acc_m_s2: d(2),
            jerk_m_s3: d(3),
            snap_m_s4: d(4),
            yaw_rad: Self::eval(&self.yaw, t, 0),
            yaw_rate_rad_s: Self::eval(&self.yaw, t, 1),
            yaw_acc_rad_s2: Self::eval(&self.yaw, t, 2),
        }
    }
}

fn traj() -> PolyTraj {
    PolyTraj {
        c: [
            [0.1, 1.2, 0.8, -0.9, 0.35, -0.05, 0.004],
            [-0.3, -0.7, 1.1, 0.4, -0.3, 0.06, -0.003],
            [1.0, 0.2, 0.9, -0.5, 0.12, 0.02, -0.004],
        ],
        yaw: [0.2, 0.9, -0.6, 0.15],
    }
}

/// Body rates from a central difference of the attitude: [ω]× ≈ Rᵀ (R(t+h) − R(t−h)) / 2h.
fn fd_rates(f: &dyn Fn(f64) -> FlatOutput, t: f64, h: f64) -> Vec3 {
    let r0 = f(t).rotation;
    let (rp, rm) = (f(t + h).rotation, f(t - h).rotation);
    let mut rd = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            rd[i][j] = (rp[i][j] - rm[i][j]) / (2.0 * h);
        }
    }
    // (RᵀṘ)_{ij} = col_i(R)·col_j(Ṙ)
    let m = |i: usize, j: usize| v3::dot(col(&r0, i), col(&rd, j));
    [
        0.5 * (m(2, 1) - m(1, 2)),
        0.5 * (m(0, 2) - m(2, 0)),
        0.5 * (m(1, 0) - m(0, 1)),
    ]
}

fn check_against_fd(drag: DragModel, wind: Vec3) {
    let af = airframe(drag);
    let env = Environment {
        wind_m_s: wind,
        rho_kg_m3: 1.2,
    };
    let tr = traj();
    let f = |t: f64| flat_to_state(&tr.state(t), &af, &env).expect("regular trajectory");
    let h = 1e-5;
    for t in [0.3, 1.1, 2.4, 3.7] {
        let out = f(t);
        assert_orthonormal(&out.rotation);
        let fd_w = fd_rates(&f, t, h);
        assert_vec_eq(out.body_rates_rad_s, fd_w, 1e-7 * (1.0 + v3::norm(fd_w)));
        let (wp, wm) = (f(t + h).body_rates_rad_s, f(t - h).body_rates_rad_s);
        let fd_wd = v3::scale(v3::sub(wp, wm), 0.5 / h);
        assert_vec_eq(
            out.body_ang_acc_rad_s2,
            fd_wd,
            1e-6 * (1.0 + v3::norm(fd_wd)),
        );
        let fd_tdot = (f(t + h).thrust_n - f(t - h).thrust_n) / (2.0 * h);
        assert!((out.thrust_rate_n_s - fd_tdot).abs() < 1e-6 * (1.0 + fd_tdot.abs()));
        // The measured-attitude path reproduces thrust and torque exactly.
        let s = tr.state(t);
        let m = wrench_from_measured(
            &af,
            &env,
            s.vel_m_s,
            s.acc_m_s2,
            &out.rotation,
            out.body_rates_rad_s,
            out.body_ang_acc_rad_s2,
        )
        .expect("finite");
        assert_relative_eq!(m.thrust_n, out.thrust_n, max_relative = 1e-12);
        assert_vec_eq(m.torque_nm, out.torque_nm, 1e-14);
        // Newton: T z_b + f_aero − m g e_z = m a, with f_aero at the derived attitude.
        let f_aero = sortie_dynamics::flatness::aero_force_n(
            &af,
            env.rho_kg_m3,
            v3::sub(s.vel_m_s, wind),
            &out.rotation,
        );
        let mut lhs = v3::add(v3::scale(out.z_b, out.thrust_n), f_aero);
        lhs[2] -= af.mass_kg * G;
        assert_vec_eq(lhs, v3::scale(s.acc_m_s2, af.mass_kg), 1e-12);
    }
}

#[test]
fn analytic_rates_match_finite_differences_no_drag() {
    check_against_fd(DragModel::None, [0.0; 3]);
}

#[test]
fn analytic_rates_match_finite_differences_quadratic_drag_with_wind() {
    check_against_fd(DragModel::Quadratic { cd_area_m2: 0.02 }, [2.0, -1.0, 0.3]);
}

#[test]
fn analytic_rates_match_finite_differences_linear_rotor_drag() {
    check_against_fd(
        DragModel::LinearRotorDrag {
            dx: 0.4,
            dy: 0.25,
            dz: 0.05,
        },
        [1.0, 0.5, 0.0],
    );
}

#[test]
fn rates_match_closed_forms_without_drag() {
    let af = airframe(DragModel::None);
    let tr = traj();
    for t in [0.5, 1.7, 3.1] {
        let s = tr.state(t);
        let out = flat_to_state(&s, &af, &Environment::default()).expect("regular");
        let (xb, yb, zb) = (col(&out.rotation, 0), col(&out.rotation, 1), out.z_b);
        // h = (m/T)(j − (z_b·j) z_b), p = −h·y_b, q = h·x_b (Mellinger & Kumar).
        let j = s.jerk_m_s3;
        let hv = v3::scale(
            v3::sub(j, v3::scale(zb, v3::dot(zb, j))),
            af.mass_kg / out.thrust_n,
        );
        let [p, q, r] = out.body_rates_rad_s;
        assert_relative_eq!(p, -v3::dot(hv, yb), epsilon = 1e-12);
        assert_relative_eq!(q, v3::dot(hv, xb), epsilon = 1e-12);
        // Exact yaw map from d/dt (y_b·x_c) = 0.
        let (sn, cs) = s.yaw_rad.sin_cos();
        let (xc, yc) = ([cs, sn, 0.0], [-sn, cs, 0.0]);
        let r_exact = (p * v3::dot(zb, xc) + s.yaw_rate_rad_s * v3::dot(yb, yc)) / v3::dot(xb, xc);
        assert_relative_eq!(r, r_exact, epsilon = 1e-12);
    }
}

#[test]
fn free_fall_and_heading_singularity_are_errors_not_nan() {
    let af = airframe(DragModel::None);
    let env = Environment::default();
    let s = FlatState {
        acc_m_s2: [0.0, 0.0, -G],
        ..Default::default()
    };
    assert!(matches!(
        flat_to_state(&s, &af, &env),
        Err(FlatnessError::FreeFall { .. })
    ));
    // Thrust axis along +x_w with yaw 0: z_b ∥ x_c.
    let s = FlatState {
        acc_m_s2: [G, 0.0, -G],
        jerk_m_s3: [0.1, 0.2, 0.3],
        ..Default::default()
    };
    assert!(matches!(
        flat_to_state(&s, &af, &env),
        Err(FlatnessError::HeadingSingular { .. })
    ));
    let s = FlatState {
        vel_m_s: [f64::NAN, 0.0, 0.0],
        ..Default::default()
    };
    assert_eq!(flat_to_state(&s, &af, &env), Err(FlatnessError::NonFinite));
    let bad = Airframe {
        mass_kg: -1.0,
        ..af
    };
    assert_eq!(
        flat_to_state(&FlatState::default(), &bad, &env),
        Err(FlatnessError::InvalidAirframe)
    );
}

#[test]
fn quaternion_round_trip_including_half_turns() {
    let qs = [
        [1.0, 0.0, 0.0, 0.0],
        [0.0, 1.0, 0.0, 0.0],
        [0.0, 0.0, 1.0, 0.0],
        [0.0, 0.0, 0.0, 1.0],
        [0.5, -0.5, 0.5, 0.5],
        [0.1, 0.7, -0.3, 0.2],
        [0.9, 0.05, 0.1, -0.2],
    ];
    for q in qs {
        let n = q.iter().map(|x: &f64| x * x).sum::<f64>().sqrt();
        let q = q.map(|x| x / n);
        let r = rotation_from_quaternion(q);
        assert_orthonormal(&r);
        let q2 = quaternion_from_rotation(&r);
        let sign = if q[0] < 0.0 { -1.0 } else { 1.0 };
        for i in 0..4 {
            assert!((q2[i] - sign * q[i]).abs() < 1e-14, "{q:?} -> {q2:?}");
        }
        assert!(q2[0] >= 0.0);
    }
}

/// Deterministic uniform numbers in [−1, 1) (64-bit LCG, Knuth's constants).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        ((self.0 >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }
    fn vec(&mut self, scale: f64) -> Vec3 {
        [
            scale * self.next(),
            scale * self.next(),
            scale * self.next(),
        ]
    }
}

/// The closed-form flatness map against the independent scalar-jet evaluation of the
/// same construction, at random states and all three drag models: thrust, Ṫ, attitude,
/// rates, angular acceleration and torques agree to 1e-9 (relative to the size of each
/// quantity, floor 1).
#[test]
fn closed_form_matches_jet_evaluation_at_random_states() {
    let mut rng = Lcg(0x5eed_2026);
    let drags = [
        DragModel::None,
        DragModel::Quadratic { cd_area_m2: 0.02 },
        DragModel::LinearRotorDrag {
            dx: 0.3,
            dy: 0.25,
            dz: 0.05,
        },
    ];
    let close = |a: f64, b: f64, what: &str| {
        let tol = 1e-9 * a.abs().max(b.abs()).max(1.0);
        assert!((a - b).abs() <= tol, "{what}: closed form {a} vs jets {b}");
    };
    let mut compared = 0;
    for i in 0..3000 {
        let drag = drags[i % 3];
        let af = Airframe {
            mass_kg: 0.5 + 1.5 * (rng.next() + 1.0),
            inertia_kg_m2: [0.003, 0.0025, 0.005],
            drag,
        };
        let env = Environment {
            wind_m_s: rng.vec(6.0),
            rho_kg_m3: 1.1 + 0.1 * rng.next(),
        };
        let s = FlatState {
            pos_m: rng.vec(100.0),
            vel_m_s: rng.vec(15.0),
            acc_m_s2: rng.vec(8.0),
            jerk_m_s3: rng.vec(20.0),
            snap_m_s4: rng.vec(80.0),
            yaw_rad: 3.2 * rng.next(),
            yaw_rate_rad_s: 2.0 * rng.next(),
            yaw_acc_rad_s2: 5.0 * rng.next(),
        };
        let (a, b) = match (
            flat_to_state(&s, &af, &env),
            flat_to_state_jet(&s, &af, &env),
        ) {
            (Ok(a), Ok(b)) => (a, b),
            (Err(a), Err(b)) => {
                assert_eq!(
                    std::mem::discriminant(&a),
                    std::mem::discriminant(&b),
                    "{a:?} vs {b:?}"
                );
                continue;
            }
            (a, b) => panic!("closed form {a:?} vs jets {b:?}"),
        };
        compared += 1;
        close(a.thrust_n, b.thrust_n, "thrust");
        close(a.thrust_rate_n_s, b.thrust_rate_n_s, "thrust rate");
        for r in 0..3 {
            for c in 0..3 {
                close(a.rotation[r][c], b.rotation[r][c], "rotation");
            }
            close(a.body_rates_rad_s[r], b.body_rates_rad_s[r], "rates");
            close(
                a.body_ang_acc_rad_s2[r],
                b.body_ang_acc_rad_s2[r],
                "ang acc",
            );
            close(a.torque_nm[r], b.torque_nm[r], "torque");
        }
        for q in 0..4 {
            close(a.quaternion_wxyz[q], b.quaternion_wxyz[q], "quaternion");
        }
    }
    assert!(compared > 2900, "only {compared} regular states");
}
