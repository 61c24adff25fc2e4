//! Validation of flatness + mixer + rotor model against NeuroBEM flights.
//!
//! - Synthetic self-consistency: a log generated forward from a known trajectory through
//!   flatness, the aero moment, the mixer and the rotor law is validated back → zero
//!   error (chain wiring, frames, quaternion order, gravity sign, spins).
//! - The six stored NeuroBEM segments through the vehicle file
//!   `missions/vehicles/neurobem-quad.toml` (its coefficients fitted on the FIRST HALF of
//!   every segment, `examples/validate_neurobem.rs`), checked on the held-out SECOND
//!   HALF: `tests/recorded/neurobem.rs` (root package), which needs the data folder.

use std::path::PathBuf;

use sortie_dynamics::flatness::{flat_to_state, v3, DragModel, FlatState, GRAVITY_M_S2};
use sortie_dynamics::mixer::NEUROBEM_SPIN;
use sortie_dynamics::rotor::RotorModel;
use sortie_logs::neurobem::NeuroBemLog;
use sortie_validate::rotor_speeds::{
    fit, frame_check, metrics_rows, validate_log, AeroMoment, FitOptions, InflowThrust,
    MomentTerms, Split, ValidationModel,
};

// ---- Coefficients of the synthetic truth (the first pooled fit; any values would do). ----
const DIAMETER_M: f64 = 0.127;
const RHO_KG_M3: f64 = 1.225;
const CT0: f64 = 0.18587;
const CT_PER_J: f64 = -0.3092;
const CT_PER_MU2: f64 = -0.0172;
const ROTOR_XY_M: [f64; 2] = [0.0459, 0.0821];
const TORQUE_TO_THRUST_M: f64 = 0.02812;
const AERO_K: [[f64; 3]; 3] = [
    [-0.00067, 0.01450, 0.00006],
    [-0.01298, -0.00007, 0.00075],
    [-0.00082, 0.00497, -0.00129],
];
const AERO_TAU0_NM: [f64; 3] = [0.00479, -0.00423, 0.00415];

fn shipped_model() -> ValidationModel {
    let rotor = RotorModel::new(DIAMETER_M, CT0, 1.15, 0.01).expect("rotor");
    let mut m = ValidationModel::neurobem(
        rotor,
        ROTOR_XY_M,
        NEUROBEM_SPIN,
        TORQUE_TO_THRUST_M,
        DragModel::None,
        RHO_KG_M3,
    )
    .expect("model");
    m.inflow = InflowThrust {
        ct_per_j: CT_PER_J,
        ct_per_mu2: CT_PER_MU2,
        induced: true,
    };
    m.aero_moment = AeroMoment {
        nm_per_m_s: AERO_K,
        offset_nm: AERO_TAU0_NM,
        ..AeroMoment::NONE
    };
    m
}

/// Flat state of a tilted, climbing, yawing circle (analytic derivatives).
fn circle(t: f64) -> FlatState {
    let (r, w, h, a, wz) = (3.0, 1.1, 2.0, 0.6, 0.7);
    let (s, c) = (w * t).sin_cos();
    let (sz, cz) = (wz * t).sin_cos();
    let w2 = w * w;
    let w3 = w2 * w;
    let w4 = w3 * w;
    FlatState {
        pos_m: [r * c, r * s, h + a * sz],
        vel_m_s: [-r * w * s, r * w * c, a * wz * cz],
        acc_m_s2: [-r * w2 * c, -r * w2 * s, -a * wz * wz * sz],
        jerk_m_s3: [r * w3 * s, -r * w3 * c, -a * wz.powi(3) * cz],
        snap_m_s4: [r * w4 * c, r * w4 * s, a * wz.powi(4) * sz],
        yaw_rad: 0.4 * (0.9 * t).sin(),
        yaw_rate_rad_s: 0.36 * (0.9 * t).cos(),
        yaw_acc_rad_s2: -0.324 * (0.9 * t).sin(),
    }
}

/// A NeuroBEM log generated forward from the flat trajectory with `model`.
fn synthetic_log(model: &ValidationModel, n: usize) -> NeuroBemLog {
    let dt = 0.0025;
    let mut log = NeuroBemLog {
        source: PathBuf::from("synthetic"),
        t: Vec::new(),
        dt,
        ang_acc: Vec::new(),
        ang_vel: Vec::new(),
        quat: Vec::new(),
        acc_body: Vec::new(),
        vel_body: Vec::new(),
        pos: Vec::new(),
        mot_rad_s: Vec::new(),
        dmot_rad_s2: Vec::new(),
        vbat_v: Vec::new(),
        extra_names: Vec::new(),
        extra: Vec::new(),
    };
    for k in 0..n {
        let t = k as f64 * dt;
        let fs = circle(t);
        let out = flat_to_state(&fs, &model.airframe, &model.env).expect("flatness");
        let r = out.rotation;
        let mut f = fs.acc_m_s2;
        f[2] += GRAVITY_M_S2;
        let acc_body = v3::mat_t_vec(&r, f);
        let vel_body = v3::mat_t_vec(&r, fs.vel_m_s);
        // Rotors produce the rigid-body torque minus the aerodynamic moment.
        let tau = v3::sub(
            out.torque_nm,
            model.aero_moment.moment_at_nm(out.thrust_n, vel_body),
        );
        let thrusts = model.mixer.allocate(out.thrust_n, tau);
        let rotors = model.mixer.rotors();
        let omega: [f64; 4] = std::array::from_fn(|i| {
            assert!(thrusts[i] > 0.0, "synthetic wrench must be achievable");
            let p = rotors[i].position_m;
            let v = v3::add(vel_body, v3::cross(out.body_rates_rad_s, [p[0], p[1], 0.0]));
            model
                .rotor_omega_rad_s(thrusts[i], v[2], v[0].hypot(v[1]))
                .expect("rotor")
        });
        let [w, x, y, z] = out.quaternion_wxyz;
        log.t.push(t);
        log.ang_acc.push(out.body_ang_acc_rad_s2);
        log.ang_vel.push(out.body_rates_rad_s);
        log.quat.push([x, y, z, w]);
        log.acc_body.push(acc_body);
        log.vel_body.push(vel_body);
        log.pos.push(fs.pos_m);
        log.mot_rad_s.push(omega);
        log.dmot_rad_s2.push([0.0; 4]);
        log.vbat_v.push(16.0);
    }
    log
}

#[test]
fn synthetic_log_validates_back_to_zero_error() {
    // Static rotor law (RotorModel::evaluate) and a non-trivial law with aero moment.
    let mut full = shipped_model();
    full.aero_moment.offset_nm = [0.0; 3];
    let plain = {
        let mut m = full;
        m.inflow = InflowThrust::STATIC;
        m.aero_moment = AeroMoment::NONE;
        m
    };
    for (name, model) in [("static", plain), ("inflow+aero", full)] {
        let log = synthetic_log(&model, 2000);
        let v = validate_log(&log, &model).expect("validate");
        let m = v.metrics;
        println!("{name}: {m:?}");
        assert_eq!(m.rows, 2000);
        assert_eq!(m.clamped_samples, 0);
        assert!(m.rotor_speed_rmse_rel < 1e-9, "{name}: {m:?}");
        // Thrust at the measured speeds: exact for the static law, fixed-point
        // iteration (v_i(T)) otherwise.
        assert!(m.thrust_rmse_rel < 1e-6, "{name}: {m:?}");
        // The frames are those of a real log.
        let f = frame_check(&log).expect("frame check");
        assert!(f.vel_rmse_m_s < 1e-3, "{f:?}");
        assert!(f.vel_rmse_transposed_m_s > 0.1, "{f:?}");
        assert!(f.acc_rmse_m_s2 < 1e-2, "{f:?}");
        // A wrong spin pattern or wrong geometry must show.
        let wrong = model
            .with_geometry(
                model.rotor_xy_m(),
                NEUROBEM_SPIN.map(|s| match s {
                    sortie_dynamics::mixer::SpinDirection::Cw => {
                        sortie_dynamics::mixer::SpinDirection::Ccw
                    }
                    sortie_dynamics::mixer::SpinDirection::Ccw => {
                        sortie_dynamics::mixer::SpinDirection::Cw
                    }
                }),
                model.mixer.torque_to_thrust_m(),
            )
            .expect("model");
        let e = validate_log(&log, &wrong).expect("validate").metrics;
        assert!(e.rotor_speed_rmse_rel > 1e-3, "{name}: flipped spins {e:?}");
    }
}

#[test]
fn fit_recovers_synthetic_coefficients() {
    let truth = {
        let mut m = shipped_model();
        m.aero_moment.offset_nm = [0.0; 3];
        m
    };
    let log = synthetic_log(&truth, 4000);
    // Start from a wrong model: APC-like C_T, 45° arms, APC c, no airspeed terms.
    let rotor = RotorModel::new(DIAMETER_M, 0.24, 1.15, 0.01).expect("rotor");
    let base = ValidationModel::neurobem(
        rotor,
        [0.09, 0.09],
        NEUROBEM_SPIN,
        0.012,
        DragModel::None,
        RHO_KG_M3,
    )
    .expect("model");
    let r = fit(
        &[&log],
        &base,
        Split::FirstFraction {
            train_fraction: 0.5,
        },
        &FitOptions::default(),
    )
    .expect("fit");
    println!(
        "{:?} {:?} {:?}",
        r.thrust_regression, r.rotor_xy_m, r.heldout
    );
    assert!((r.thrust_coefficient / CT0 - 1.0).abs() < 1e-3);
    assert!((r.rotor_xy_m[0] / ROTOR_XY_M[0] - 1.0).abs() < 1e-3);
    assert!((r.rotor_xy_m[1] / ROTOR_XY_M[1] - 1.0).abs() < 1e-3);
    assert!((r.torque_to_thrust_m / TORQUE_TO_THRUST_M - 1.0).abs() < 1e-3);
    assert_eq!(r.spins, NEUROBEM_SPIN);
    assert!(r.heldout.rotor_speed_rmse_rel < 1e-4, "{:?}", r.heldout);
}

/// A synthetic flight through a model with every aerodynamic-moment term: the fit with
/// [`MomentTerms::ALL`] must recover the coefficients it was generated with (a linear
/// least-squares problem with an exact solution) and predict the held-out half exactly;
/// the fit without the new terms must not.
#[test]
fn fit_recovers_thrust_velocity_and_quadratic_moment_terms() {
    let truth = {
        let mut m = shipped_model();
        m.aero_moment = AeroMoment {
            nm_per_m_s: AERO_K,
            offset_nm: [0.0; 3],
            nm_per_n_m_s: [
                [0.0, 0.0006, 0.0],
                [-0.0008, 0.0, 0.0002],
                [0.0, 0.0003, -0.0002],
            ],
            nm_per_n: [0.0, -0.0012, 0.0],
            nm_per_m2_s2: [
                [0.0002, 0.0, 0.0],
                [0.0008, -0.0001, 0.0],
                [0.0, 0.0, 0.0003],
            ],
        };
        m
    };
    let log = synthetic_log(&truth, 4000);
    let split = Split::FirstFraction {
        train_fraction: 0.5,
    };
    let all = FitOptions {
        moment_terms: MomentTerms::ALL,
        ..FitOptions::default()
    };
    let r = fit(&[&log], &truth, split.clone(), &all).expect("fit");
    println!("{:?} {:?}", r.aero_moment, r.heldout);
    assert!(r.heldout.rotor_speed_rmse_rel < 1e-4, "{:?}", r.heldout);
    let (a, t) = (r.aero_moment, truth.aero_moment);
    for i in 0..3 {
        for j in 0..3 {
            assert!(
                (a.nm_per_n_m_s[i][j] - t.nm_per_n_m_s[i][j]).abs() < 2e-5,
                "{a:?}"
            );
        }
    }
    let plain = fit(&[&log], &truth, split, &FitOptions::default()).expect("fit");
    assert!(
        plain.heldout.rotor_speed_rmse_rel > 10.0 * r.heldout.rotor_speed_rmse_rel,
        "{:?}",
        plain.heldout
    );
}

/// Gauss–Newton on the rotor-speed residual ([`FitOptions::speed_gauss_newton_iterations`])
/// on a synthetic flight whose "measured" rotor speeds carry a ±2 % deterministic
/// disturbance, independent per rotor and row: the truth belongs to the model family, so
/// the least-squares optimum on the training rows cannot be worse than the truth there;
/// the refinement must reach it (within 0.1 %), never raise its own error, and not do
/// worse than the linear fit it starts from.
#[test]
fn gauss_newton_reaches_the_speed_least_squares_optimum() {
    let truth = {
        let mut m = shipped_model();
        m.aero_moment.nm_per_n_m_s = [
            [0.0, 0.0006, 0.0],
            [-0.0008, 0.0, 0.0002],
            [0.0, 0.0003, -0.0002],
        ];
        m.aero_moment.nm_per_n = [0.0, -0.0012, 0.0];
        m
    };
    let mut log = synthetic_log(&truth, 3000);
    for (i, w) in log.mot_rad_s.iter_mut().enumerate() {
        for (k, wk) in w.iter_mut().enumerate() {
            let u = ((i * 4 + k) as f64 * 12.9898).sin() * 43758.5453;
            *wk *= 1.0 + 0.04 * (u - u.floor() - 0.5);
        }
    }
    let split = Split::FirstFraction {
        train_fraction: 0.5,
    };
    let lin_opts = FitOptions {
        moment_terms: MomentTerms::ALL,
        ..FitOptions::default()
    };
    let gn_opts = FitOptions {
        speed_gauss_newton_iterations: 10,
        ..lin_opts
    };
    let lin = fit(&[&log], &truth, split.clone(), &lin_opts).expect("fit");
    let gn = fit(&[&log], &truth, split, &gn_opts).expect("fit");
    let true_train = metrics_rows(&log, &truth, 0..1500).expect("metrics");
    println!(
        "truth {:.6} linear {:.6} Gauss-Newton {:.6} history {:?}",
        true_train.rotor_speed_rmse_rad_s,
        lin.train.rotor_speed_rmse_rad_s,
        gn.train.rotor_speed_rmse_rad_s,
        gn.gauss_newton_rmse_rad_s
    );
    assert!(lin.gauss_newton_rmse_rad_s.is_empty());
    let h = &gn.gauss_newton_rmse_rad_s;
    assert!(h.len() >= 2, "{h:?}");
    assert!(h.windows(2).all(|p| p[1] <= p[0]), "{h:?}");
    // The history is the training error of the final model.
    assert!((h[h.len() - 1] / gn.train.rotor_speed_rmse_rad_s - 1.0).abs() < 1e-9);
    assert!(gn.train.rotor_speed_rmse_rad_s <= lin.train.rotor_speed_rmse_rad_s);
    assert!(
        gn.train.rotor_speed_rmse_rad_s <= 1.001 * true_train.rotor_speed_rmse_rad_s,
        "{} vs truth {}",
        gn.train.rotor_speed_rmse_rad_s,
        true_train.rotor_speed_rmse_rad_s
    );
    // (No held-out comparison: this short circle does not excite the 39 coefficients
    // independently, and with the disturbance both fits extrapolate the collinear
    // combinations badly to the second half; the real segments are what is held out.)
}

#[test]
fn split_and_errors() {
    let s = Split::FirstFraction {
        train_fraction: 0.5,
    };
    assert_eq!(s.ranges(0, 10).expect("ok"), (0..5, 5..10));
    let s = Split::Logs { train: vec![1] };
    assert_eq!(s.ranges(1, 10).expect("ok"), (0..10, 10..10));
    assert_eq!(s.ranges(0, 10).expect("ok"), (0..0, 0..10));
    assert!(Split::FirstFraction {
        train_fraction: 1.0
    }
    .ranges(0, 10)
    .is_err());
    let model = shipped_model();
    let log = synthetic_log(&model, 10);
    assert!(metrics_rows(&log, &model, 5..5).is_err());
    assert!(metrics_rows(&log, &model, 0..11).is_err());
    let bad = fit(
        &[&log],
        &model,
        Split::Logs { train: vec![3] },
        &FitOptions::default(),
    );
    assert!(bad.is_err());
}
